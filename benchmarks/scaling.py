"""The reorienting planner scaled to each object (``cfjax.tasks.reorient.scaled``) against the planner as
tuned for the cube, side by side on the same trials (MuJoCo plant, the CPU loop).

    python benchmarks/scaling.py [--objects duck,teapot,brick_8x5x4] [--targets z180,tip] [--trials 5] [--seed 0]

Objects are names, mesh paths or shapes of ``benchmarks/untuned.py``; the target ``tip`` is the
object's most stable resting pose other than upright (a flip), at yaw 0.
"""

import argparse
import tempfile
from pathlib import Path

import common
import numpy as np

from cfjax.loops import loop
from cfjax.core import report, resting
from cfjax.tasks import reorient
from cfjax.sim.scene import build_scene
from cfjax.tasks.reorient import TABLE_HEADERS, summarize, table_row


def scene_of(name, folder):
    import untuned

    if name in untuned.SHAPES:
        vertices, mass = untuned.SHAPES[name]
        return build_scene(str(untuned.write_stl(folder / f"{name}.stl", vertices)), mass=mass)
    return build_scene(name)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="duck,teapot,brick_8x5x4")
    ap.add_argument("--targets", default="z180,tip")
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0, help="seed of each row's first trial (tune on 0-19, report on 100+)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--json", default="benchmarks/out/scaling.json")
    args = ap.parse_args()
    info = common.header()
    folder, rows, out = Path(tempfile.mkdtemp(prefix="cfjax-shapes-")), [], []
    for name in args.objects.split(","):
        scene = scene_of(name, folder)
        poses = resting.resting_poses(scene.vertices)
        tip = resting.targets(poses, scene.q_up, yaws_deg=(0.0,))[1] if len(poses) > 1 else None
        targets = [tip if t == "tip" else t for t in args.targets.split(",") if t != "tip" or tip]
        preset = reorient.get("reorient", scene)
        planners = {"scaled": preset.planner, "as tuned": reorient.REORIENT_PLANNER}
        seeds = [args.seed + i for t in targets for i in range(args.trials)]
        task_list = [preset.task(scene, t) for t in targets for _ in range(args.trials)]
        for label, planner in planners.items():
            mpc = planner.make(scene)
            r = loop.run_trials(scene, mpc, task_list, seeds, args.steps)
            for k, t in enumerate(targets):
                outcomes = r.outcomes[k * args.trials:(k + 1) * args.trials]
                row = summarize(outcomes) | {"object": scene.obj.name, "target": t, "planner": label, "horizon": planner.horizon}
                out.append(row | {"outcomes": outcomes})
                rows.append((scene.obj.name, "tip" if t == tip else t, label, planner.horizon, *table_row(row)))
            print(f"{scene.obj.name} {label}: {r.run_s:.0f} s", flush=True)
    print(report.table(["object", "target", "planner", "H", *TABLE_HEADERS], rows))
    for label in ("scaled", "as tuned"):
        mine = [o for r in out if r["planner"] == label for o in r["outcomes"]]
        print(f"{label}: success {100 * np.mean([o['success'] for o in mine]):.1f} %, "
              f"strict {100 * np.mean([o['success_strict'] for o in mine]):.1f} % of {len(mine)} trials")
    report.write_json(args.json, {"rows": out, "machine": info, "seed": args.seed, "trials": args.trials})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
