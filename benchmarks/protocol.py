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

from cfjax import model, optimizers, report, tasks
from cfjax.evaluation import run_trial
from cfjax.mpc import MPC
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
    mpcs = {o: MPC(model.Params(), model.Body.of(s), optimizer=optimizers.by_name(args.optimizer)) for o, s in scenes.items()}
    results = {}
    bar = tqdm(runs, desc=f"{args.task}", unit="trial")
    for o, tg, seed in bar:
        task = (tasks.sliding if sliding else tasks.flipping)(scenes[o], tg)
        r = run_trial(scenes[o], task, mpcs[o], seed=seed, steps=args.steps)
        results.setdefault((o, tg), []).append(r)
        done = [x for v in results.values() for x in v]
        bar.set_postfix(success=f"{sum(x.success for x in done)}/{len(done)}")

    def summarize(rs):
        ok = [r for r in rs if r.success]
        ms = np.concatenate([r.plan_ms[1:] for r in rs])
        return {
            "trials": len(rs), "success_rate": np.mean([r.success for r in rs]),
            "success_rate_strict": np.mean([r.success_strict for r in rs]),
            "pos_err_mean": np.mean([r.pos_err for r in ok]) if ok else None,
            "pos_err_std": np.mean([r.pos_err_std for r in ok]) if ok else None,
            "quat_err_mean": np.mean([r.quat_err for r in ok]) if ok else None,
            "quat_err_std": np.mean([r.quat_err_std for r in ok]) if ok else None,
            "steps_mean": np.mean([r.steps for r in ok]) if ok else None,
            "plan_ms": report.spread(ms),
        }

    pm = lambda m, s: "-" if m is None else f"{m:.3f} ± {s:.3f}"
    for (o, tg), rs in results.items():
        s = summarize(rs)
        out.append({"task": args.task, "object": o, "target": tg, **s,
                    "outcomes": [r.summary() | {"seed": i} for i, r in enumerate(rs)]})
        rows.append((o, tg, f"{100 * s['success_rate']:.1f} %", f"{100 * s['success_rate_strict']:.1f} %",
                     pm(s["pos_err_mean"], s["pos_err_std"]), pm(s["quat_err_mean"], s["quat_err_std"]),
                     "-" if s["steps_mean"] is None else f"{s['steps_mean']:.0f}", f"{s['plan_ms']['median']:.2f}"))
    per_object = {}
    for o in objects:
        s = summarize([r for (oo, _), rs in results.items() if oo == o for r in rs])
        per_object[o] = s
        rows.append((o, "all", f"{100 * s['success_rate']:.1f} %", f"{100 * s['success_rate_strict']:.1f} %",
                     pm(s["pos_err_mean"], s["pos_err_std"]), pm(s["quat_err_mean"], s["quat_err_std"]),
                     "-" if s["steps_mean"] is None else f"{s['steps_mean']:.0f}", f"{s['plan_ms']['median']:.2f}"))
    print(f"\n{args.task}, {args.trials} trials per row, {args.steps} steps, optimizer {args.optimizer}, {time.time() - t_start:.0f} s")
    print(report.table(["object", "target", "success", "strict", "‖p−p_ref‖", "1−(q·q_ref)²", "steps", "plan ms"], rows))
    all_ms = np.concatenate([r.plan_ms[1:] for rs in results.values() for r in rs])
    s = report.spread(all_ms)
    print(f"planning time per step: median {s['median']:.2f} ms, p10 {s['p10']:.2f}, p90 {s['p90']:.2f}")
    if args.json:
        report.write_json(args.json, {"machine": info, "rows": out, "objects": per_object, "plan_ms": s,
                                      "wall_s": time.time() - t_start})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
