"""The reorienting planner with smaller sampling budgets, side by side on the same trials.

    python benchmarks/budget.py [--budgets 256x2,128x1] [--targets x+90,x-90,x180,y+90,y-90,y180]
        [--objects cube] [--trials 10] [--seed 0] [--json PATH]

The sampler is nearly all of a reorienting plan's time (``benchmarks/plan_profile.py``), so its
budget (samples × iterations) sets the plan's speed. Each budget runs the same trials (MuJoCo
plant, the CPU loop, the plant waiting for each plan) with everything else the default
``reorient`` planner's. Tune on seeds 0–19; report on 100 and above.
"""

import argparse

import common
import numpy as np

from cfjax import loop, presets, report
from cfjax.scene import build_scene
from cfjax.success import TABLE_HEADERS, summarize, table_row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budgets", default="256x2,128x1", help="samples x iterations of the sampler")
    ap.add_argument("--targets", default=",".join(presets.PROTOCOL_TARGETS["flipping"]))
    ap.add_argument("--objects", default="cube")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="seed of each row's first trial (tune on 0-19, report on 100+)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    targets, rows, out = args.targets.split(","), [], []
    for name in args.objects.split(","):
        scene = build_scene(name)
        preset = presets.get("reorient", scene)
        seeds = [args.seed + i for _ in targets for i in range(args.trials)]
        task_list = [preset.task(scene, t) for t in targets for _ in range(args.trials)]
        for budget in args.budgets.split(","):
            samples, iters = (int(v) for v in budget.split("x"))
            r = loop.run_trials(scene, preset.mpc(scene, n_samples=samples, n_iters=iters), task_list, seeds, args.steps)
            for k, t in enumerate(targets):
                outcomes = r.outcomes[k * args.trials:(k + 1) * args.trials]
                row = summarize(outcomes) | {"object": scene.obj.name, "target": t, "budget": budget}
                out.append(row | {"outcomes": outcomes})
                rows.append(table_row((scene.obj.name, t, budget), row))
            print(f"{scene.obj.name} {budget}: {r.run_s:.0f} s", flush=True)
    if args.json:
        report.write_json(args.json, {"rows": out, "machine": info, "seed": args.seed, "trials": args.trials})
    print(report.table(["object", "target", "samples x iterations", *TABLE_HEADERS], rows))
    for budget in args.budgets.split(","):
        mine = [o for r in out if r["budget"] == budget for o in r["outcomes"]]
        print(f"{budget}: success {100 * np.mean([o['success'] for o in mine]):.1f} %, "
              f"strict {100 * np.mean([o['success_strict'] for o in mine]):.1f} % of {len(mine)} trials")


if __name__ == "__main__":
    main()
