"""Prediction on logged protocol motion: the paper's CF model against the sticking variant.

    python benchmarks/prediction.py [--objects cube,duck,teapot] [--seconds 20] [--seed 100]
                                    [--models paper,sticking] [--sticks 1,0.3] [--substeps 1,4] [--json PATH]

For each object, the default controller (the paper's model) runs the protocol's trials on the
MuJoCo plant behind the simulated camera of ``benchmarks/calibration.py`` (seeds ``--seed``,
``--seed`` + 1, ...; the cube slides and flips, the duck and the teapot slide) until
``--seconds`` of motion are logged. Each CF model then predicts every 10-step segment of the log
from its logged start with the arm moved as logged (``cfjax.identify.prediction_error``, the
nominal parameters): median position (mm) and orientation (°) errors over every pose and at
the segment's last step. ``--substeps``: the models in each of these numbers of steps per control
period too (``cfjax.identify.SUBSTEPS``; the planner's model takes one), and ``--sticks`` the
sticking variant with each of these σ (``cfjax.model.STICK``), all on the same segments.
"""

import argparse
import dataclasses
import time

import common
from calibration import record

from cfjax.core import identify, model, report
from cfjax.loops.controller import Controller
from cfjax.sim.scene import build_scene

#: The logged trials per object, in turn: the protocol's rows.
TARGETS = {"cube": ("z+90", "x+90", "z-90", "y-90", "z180", "x-90"), "duck": ("z+90", "z-90", "z180"),
           "teapot": ("z+90", "z-90", "z180")}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default=",".join(TARGETS))
    ap.add_argument("--seconds", type=float, default=20.0, help="logged motion per object (s)")
    ap.add_argument("--seed", type=int, default=100, help="the first logged trial's seed")
    ap.add_argument("--models", type=common.cf_models, default=list(model.MODELS), help="CF models, comma-separated")
    ap.add_argument("--substeps", type=common.listed(common.whole), default=[identify.SUBSTEPS],
                    help="model steps per period, comma-separated")
    ap.add_argument("--sticks", type=common.listed(common.fraction), default=[model.STICK],
                    help="the sticking variant's σ, comma-separated")
    ap.add_argument("--json", default="benchmarks/out/prediction.json")
    args = ap.parse_args()
    objects = args.objects.split(",")
    variants = [(m if m != "sticking" or st == model.STICK else f"sticking σ={st:g}", {"cf_model": m, "stick": st})
                for m in args.models for st in (args.sticks if m == "sticking" else [model.STICK])]
    for name in objects:
        if name not in TARGETS:
            ap.error(f"--objects: unknown object {name!r}; choose from {', '.join(TARGETS)}")
    info = common.header()
    rows, results = [], {}
    for name in objects:
        scene = build_scene(name)
        t0 = time.perf_counter()
        logs = record(scene, scene, args.seconds, args.seed, Controller(scene), TARGETS[name])
        print(f"{name}: logged {sum(len(g.t) for g in logs) * scene.period:.1f} s in {time.perf_counter() - t0:.0f} s", flush=True)
        segs = identify.segments(scene, logs)
        results[name] = {"segments": len(segs)}
        for n in args.substeps:
            for label, kw in variants:
                s = dataclasses.replace(scene, **kw)
                e = identify.prediction_error(s, segs, identify.Physical.nominal(s), substeps=n)
                results[name][label if n == identify.SUBSTEPS else f"{label}, {n} steps a period"] = e
                rows.append((name, label, n, len(segs), f"{e['final_position_mm']:.2f}", f"{e['final_orientation_deg']:.2f}",
                             f"{e['position_mm']:.2f}", f"{e['orientation_deg']:.2f}"))
                print(f"  {label}, {n} step(s) a period: 10-step error {e['final_position_mm']:.2f} mm, {e['final_orientation_deg']:.2f}°",
                      flush=True)
        report.write_json(args.json, {"machine": info, "args": vars(args), "results": results})
    print(report.table(["object", "model", "steps a period", "segments", "10-step mm", "10-step °", "every pose mm", "every pose °"], rows))
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
