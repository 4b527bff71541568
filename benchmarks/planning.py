"""Planning time per control step, and mppi vs gradient vs hybrid on the same sliding trials.

    python benchmarks/planning.py [--calls 200] [--trials 5] [--steps 500] [--models paper,sticking] [--json PATH]

Part 1 times one ``MPC.plan`` call (and the MuJoCo contact query before it) from the cube at rest,
``--calls`` calls after warm-up: the sliding preset with each optimizer, and the flipping preset;
then the flipping preset's plan for a 12 × 6 × 4 cm brick nobody tuned, with and without its tilt
guard (``cfjax.tasks.reorient.TILT_WEIGHT``); with ``--models``, the cube's sliding hybrid and
reorienting plans again with each of those CF models (``cfjax.model.MODELS``), their calls in turn.
Part 2 runs the same closed-loop sliding trials (cube, three targets, seeds 0..N−1) with each
optimizer: success rates, steps to success, planning time (``--trials 0`` skips it).
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import common
import jax
import numpy as np
from tqdm import tqdm
from untuned import box, write_stl

from cfjax.core import optimizers, report
from cfjax import tasks
from cfjax.tasks import reorient
from cfjax.loops.loop import run_trial
from cfjax.sim.queries import MujocoContacts
from cfjax.sim.scene import build_scene


def _timer(scene, preset, optimizer, guard=True):
    """(one plan's timed call -> (query ms, plan ms), its row's fields, compile s) from ``scene``
    at rest; ``guard``: with the preset's tilt guard (else none)."""
    planner = tasks.make_planner(scene, preset=preset, optimizer=optimizer)
    task, mpc = planner.task, planner.mpc
    if not guard:
        task = dataclasses.replace(task, tilt_weight=0.0)
    qpos, x, _ = common.resting(scene)
    query = MujocoContacts(scene)
    state = {"ps": mpc.init(jax.random.PRNGKey(0))}
    t0 = time.perf_counter()
    jax.block_until_ready(mpc.plan(state["ps"], x, query(qpos), task))
    compile_s = time.perf_counter() - t0

    def call():
        t0 = time.perf_counter()
        c = jax.block_until_ready(query(qpos))
        t1 = time.perf_counter()
        u, state["ps"], _ = mpc.plan(state["ps"], x, c, task)
        u.block_until_ready()
        return 1000 * (t1 - t0), 1000 * (time.perf_counter() - t1)

    row = {"model": scene.cf_model, "tilt_weight": task.tilt_weight if preset == "reorient" else None, "preset": preset,
           "optimizer": optimizer, "horizon": mpc.horizon, "compile_s": compile_s}
    return call, row


def time_plans(scenes, preset, optimizer, calls, object_name="cube", guard=True):
    """One plan's time from each of ``scenes`` at rest, ``calls`` calls after warm-up, the scenes'
    calls taken in turn (so that a busy spell of the machine falls on each alike)."""
    timers = [_timer(s, preset, optimizer, guard) for s in scenes]
    times = [[] for _ in scenes]
    for _ in range(calls):
        for (call, _), t in zip(timers, times):
            t.append(call())
    rows = []
    for (_, row), t in zip(timers, times):
        q_ms, p_ms = np.array(t).T
        rows.append({"object": object_name} | row | {"query_ms": report.spread(q_ms), "plan_ms": report.spread(p_ms),
                                                       "step_ms": report.spread(q_ms + p_ms)})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--trials", type=int, default=5, help="closed-loop trials per target and optimizer")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--models", type=common.cf_models, default=["paper"], help="CF models to time the cube's hybrid plans with, comma-separated")
    ap.add_argument("--json", default="benchmarks/out/planning.json")
    args = ap.parse_args()
    models = args.models
    info = common.header()
    scene = build_scene("cube")
    grid = [("sliding", name) for name in optimizers.OPTIMIZERS] + [("reorient", "hybrid")]
    brick = build_scene(str(write_stl(Path(tempfile.mkdtemp()) / "brick_12x6x4.stl", box(0.12, 0.06, 0.04))), mass=0.2)
    timing = [r for t, o in tqdm(grid, desc="timing") for r in time_plans([scene], t, o, args.calls)]
    timing += [r for guard in (True, False) for r in time_plans([brick], "reorient", "hybrid", args.calls, "brick_12x6x4", guard)]
    if len(models) > 1:  # the models side by side, their calls in turn
        timing += [r for t in ("sliding", "reorient")
                   for r in time_plans([dataclasses.replace(scene, cf_model=m) for m in models], t, "hybrid", args.calls)]
    fmt = lambda s: f"{s['median']:.2f} [{s['p10']:.2f}, {s['p90']:.2f}]"
    print(f"\none control step, the object at rest, {args.calls} calls; ms median [p10, p90]")
    print(report.table(["object", "model", "preset", "tilt guard", "optimizer", "H", "plan", "contact query", "query + plan", "compile s"],
                       [(t["object"], t["model"], t["preset"], "-" if t["tilt_weight"] is None else f"{t['tilt_weight']:g}", t["optimizer"],
                         t["horizon"], fmt(t["plan_ms"]), fmt(t["query_ms"]), fmt(t["step_ms"]), f"{t['compile_s']:.1f}")
                        for t in timing]))

    compare, rows = {}, []
    sliding = reorient.get("sliding", scene)
    runs = [(n, tg, s) for n in optimizers.OPTIMIZERS for tg in reorient.PROTOCOL_TARGETS["sliding"] for s in range(args.trials)]
    mpcs = {n: sliding.mpc(scene, n) for n in optimizers.OPTIMIZERS}
    for n, tg, seed in tqdm(runs, desc="closed loop"):
        r = run_trial(scene, sliding.task(scene, tg), mpcs[n], seed=seed, steps=args.steps)
        compare.setdefault(n, []).append(r.summary() | {"target": tg, "seed": seed, "plan_ms": r.plan_ms[1:]})
    for n, rs in compare.items():
        steps = [r["steps"] for r in rs if r["success"]]
        ms = np.concatenate([r.pop("plan_ms") for r in rs])
        rows.append((n, f"{100 * np.mean([r['success'] for r in rs]):.0f} %", f"{100 * np.mean([r['success_strict'] for r in rs]):.0f} %",
                     f"{np.mean(steps):.0f}" if steps else "-", fmt(report.spread(ms))))
        compare[n] = {"trials": rs, "plan_ms": report.spread(ms)}
    if rows:
        print(f"\nsliding, cube, targets {', '.join(reorient.PROTOCOL_TARGETS['sliding'])}, {args.trials} seeds each, {args.steps} steps")
        print(report.table(["optimizer", "success (paper)", "success (strict)", "mean steps to success", "query + plan ms"], rows))
    report.write_json(args.json, {"machine": info, "timing": timing, "closed_loop": compare})
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
