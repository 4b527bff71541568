"""The in-hand task's weights, side by side: every combination of the options' values, each a row of
the yaws' trials, all trials in one batch, so that the grid compiles one plan (the weights are the
task's leaves, ``cfjax.tasks.in_hand``).

    python benchmarks/hand_weights.py [--targets z+90,z-90,z180] [--trials 20] [--seed 0] [--steps 300]
                                      [--position 20,30] [--orientation 4,8] [--tip-weight 10] [--json PATH]

The other weights are :data:`cfjax.tasks.in_hand.WEIGHTS`'. The plant is MuJoCo's, stepped in a
thread pool beside one batched plan call per control step (the sweep's ``threads`` backend); the
planner is the task's preset. Each row: success and strict % and falls, then the angle left to the
target at the end (median, deg). A few hundred trials take minutes on a GPU, tens of minutes on 2 CPU cores.
"""

import argparse
import dataclasses
import itertools
import time

import common
import numpy as np

from cfjax.core import report
from cfjax.loops import sweep
from cfjax.loops.loop import stack
from cfjax.sim.hand import build_hand_scene
from cfjax.tasks import in_hand, make_planner

COLUMNS = ("target", "w1 place", "w2 orientation", "tip weight", "trials", "success %", "strict %", "falls", "left (deg)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--targets", type=common.listed(str), default=["z+90", "z-90", "z180"])
    ap.add_argument("--trials", type=common.whole, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=common.whole, default=300)
    ap.add_argument("--position", type=common.listed(float), default=[in_hand.WEIGHTS.position])
    ap.add_argument("--orientation", type=common.listed(float), default=[in_hand.WEIGHTS.orientation])
    ap.add_argument("--tip-weight", type=common.listed(float), default=[in_hand.TIP_WEIGHT])
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    scene = build_hand_scene("cube")
    seeds = list(range(args.seed, args.seed + args.trials))
    grid = list(itertools.product(args.targets, args.position, args.orientation, args.tip_weight))
    tasks = []
    for target, w1, w2, tip in grid:
        weights = dataclasses.replace(in_hand.WEIGHTS, position=w1, orientation=w2)
        tasks += [in_hand.make_task(scene, target, dataclasses.astuple(weights), tip)] * len(seeds)
    print(f"{len(grid)} rows x {len(seeds)} trials (seeds {seeds[0]}–{seeds[-1]}), {args.steps} steps", flush=True)
    t0 = time.perf_counter()
    batch = sweep.compile_batch(scene, make_planner(scene, task="in_hand").mpc, stack(tasks), seeds * len(grid), args.steps,
                                plant="threads")
    compile_s = time.perf_counter() - t0
    print(f"compiled in {compile_s:.1f} s; stepping", flush=True)
    outcomes, run = sweep.step_batch(batch)
    rows, table = [], []
    for i, (target, w1, w2, tip) in enumerate(grid):
        o = outcomes[i * len(seeds):(i + 1) * len(seeds)]
        left = np.degrees(2 * np.arcsin(np.sqrt(np.clip([x["final_quat_err"] for x in o], 0.0, 1.0))))
        row = {"target": target, "position": w1, "orientation": w2, "tip_weight": tip, "trials": len(o),
               "success_rate": float(np.mean([x["success"] for x in o])),
               "success_rate_strict": float(np.mean([x["success_strict"] for x in o])),
               "falls": sum(x["reason"].startswith("fell") for x in o), "left_deg_median": float(np.median(left))}
        rows.append(row)
        table.append((target, w1, w2, tip, len(o), f"{100 * row['success_rate']:.0f}", f"{100 * row['success_rate_strict']:.0f}",
                      row["falls"], f"{row['left_deg_median']:.0f}"))
    print(report.table(COLUMNS, table))
    print(f"compile {compile_s:.1f} s, {len(outcomes)} trials stepped in {run['run_s']:.1f} s")
    if args.json:
        report.write_json(args.json, {"machine": info, "seeds": seeds, "steps": args.steps, "rows": rows,
                                      "compile_s": compile_s, "run_s": run["run_s"]})


if __name__ == "__main__":
    main()
