"""The paper's simulated protocol, trial after trial on the CPU: success rates and precision.

    python benchmarks/protocol.py --task sliding [--objects cube,duck,teapot] [--trials 20] [--json PATH]
    python benchmarks/protocol.py --task flipping [--targets x+90,...]

Each row (object, target) runs ``--trials`` closed-loop trials of 500 control steps against the
MuJoCo plant, seeds 0..N−1. Reported per row and per object, in the paper's layout: success by the
paper's criterion (c_pos ≤ 0.1, c_quat ≤ 0.05 for 15 steps) and by the strict one (≤ 2 cm, ≤ 10°),
Table I's precision (mean ± std of ‖p_o − p_ref‖ and 1 − (q·q_ref)² over the success window),
mean steps to success, and the planning time per step.
"""

import argparse
import time

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import numpy as np
from tqdm import tqdm

from cfjax import report, tasks
from cfjax.evaluation import TABLE_HEADERS, run_trial, summarize, table_row
from cfjax.mpc import make_mpc
from cfjax.scene import build_scene


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="sliding", choices=("sliding", "flipping"))
    ap.add_argument("--objects", default=None, help="default: cube,duck,teapot for sliding, cube for flipping")
    ap.add_argument("--targets", default=None)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--optimizer", default="hybrid")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    sliding = args.task == "sliding"
    objects = (args.objects or ("cube,duck,teapot" if sliding else "cube")).split(",")
    targets = args.targets.split(",") if args.targets else list(tasks.SLIDING_TARGETS if sliding else tasks.FLIPPING_TARGETS)
    info = report.machine()
    print(report.describe(info))
    rows, out, t_start = [], [], time.time()
    runs = [(o, tg, s) for o in objects for tg in targets for s in range(args.trials)]
    scenes = {o: build_scene(o) for o in objects}
    mpcs = {o: make_mpc(s, args.task, args.optimizer) for o, s in scenes.items()}
    results = {}
    bar = tqdm(runs, desc=f"{args.task}", unit="trial")
    for o, tg, seed in bar:
        task = tasks.by_name(args.task, scenes[o], tg)
        r = run_trial(scenes[o], task, mpcs[o], seed=seed, steps=args.steps)
        results.setdefault((o, tg), []).append(r)
        done = [x for v in results.values() for x in v]
        bar.set_postfix(success=f"{sum(x.success for x in done)}/{len(done)}")

    def summary(rs):
        ms = np.concatenate([r.plan_ms[1:] for r in rs])
        return summarize([r.summary() for r in rs]) | {"plan_ms": report.spread(ms)}

    for (o, tg), rs in results.items():
        s = summary(rs)
        out.append({"task": args.task, "object": o, "target": tg, **s,
                    "outcomes": [r.summary() | {"seed": i} for i, r in enumerate(rs)]})
        rows.append((*table_row((o, tg), s), f"{s['plan_ms']['median']:.2f}"))
    per_object = {}
    for o in objects:
        s = summary([r for (oo, _), rs in results.items() if oo == o for r in rs])
        per_object[o] = s
        rows.append((*table_row((o, "all"), s), f"{s['plan_ms']['median']:.2f}"))
    print(f"\n{args.task}, {args.trials} trials per row, {args.steps} steps, optimizer {args.optimizer}, {time.time() - t_start:.0f} s")
    print(report.table(["object", "target", *TABLE_HEADERS, "plan ms"], rows))
    all_ms = np.concatenate([r.plan_ms[1:] for rs in results.values() for r in rs])
    s = report.spread(all_ms)
    print(f"planning time per step: median {s['median']:.2f} ms, p10 {s['p10']:.2f}, p90 {s['p90']:.2f}")
    if args.json:
        report.write_json(args.json, {"machine": info, "rows": out, "objects": per_object, "plan_ms": s,
                                      "wall_s": time.time() - t_start})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
