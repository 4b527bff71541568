"""Carry: the planner against a joint-space tracker of the same path, on the same trials.

``--speeds`` runs the tracker alone over a range of durations of the 40 cm line, to find where a
level tray lets the cube slip (tuning seeds). The default run: each of carry's protocol goals
(``cfjax.tasks.carry.PROTOCOL``), the planner (``cfjax.run``) and the tracker
(``cfjax.tasks.carry.tracker``) on the same seeds and starts, a table of success, slip and the
tray's peak tilt, and the planner's plan time on this machine::

    python benchmarks/carry_vs_tracker.py --seed 100 --trials 20 --json benchmarks/data/carry_cpu_seeds100.json
    python benchmarks/carry_vs_tracker.py --speeds 1.5,1.0,0.8,0.7,0.6 --seed 0 --trials 20
    python benchmarks/carry_vs_tracker.py --seed 100 --trials 20 --model sticking   # planned with the sticking CF model
"""

import argparse
import dataclasses

import common
import numpy as np

import cfjax
from cfjax.loops import loop
from cfjax.core import model, report
from cfjax.tasks import carry


def tracked(scene, goal, seeds, steps):
    """The tracker's result for ``goal`` on ``seeds``, shaped as ``cfjax.run``'s one row."""
    task = carry.preset("carry", scene).task(scene, goal)
    r = loop.run(scene, loop.start(scene, seeds), carry.tracker(scene, task), loop.stack([task] * len(seeds)), steps)
    outcomes = [o | {"seed": s} for o, s in zip(r.outcomes, seeds)]
    return {"move": "carry", "object": scene.obj.name, "target": goal, **carry.summarize(outcomes), "outcomes": outcomes}


def tilt(scene, planner, seed, steps):
    """The tray normal's lean toward +x (deg, the line's direction) of one planned trial, averaged over
    the path's first and second half: positive while it speeds up, negative while it brakes, where
    the tray leans into the acceleration."""
    leans, task = [], planner.task

    def record(plants):
        T = np.asarray(task.tray(plants[0].qpos[: scene.robot.n])[0])
        leans.append(np.degrees(np.arctan2(T[0, 2], T[2, 2])))  # the tray normal's x against its z

    loop.run_trials(scene, planner.mpc, [task], [seed], steps, hooks=[record])
    half = int(float(task.duration) / scene.period / 2)
    return float(np.mean(leans[:half])), float(np.mean(leans[half:2 * half]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="cube")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=100, help="the first seed (tune on 0-19, report on 100-)")
    ap.add_argument("--steps", type=int, default=250)
    ap.add_argument("--speeds", default=None, help="durations (s) of the line for the tracker alone, comma-separated")
    ap.add_argument("--model", default=model.MODELS[0], choices=model.MODELS, help="the CF model the planner plans with")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    scene = dataclasses.replace(cfjax.build_scene(args.object), cf_model=args.model)
    seeds = list(range(args.seed, args.seed + args.trials))
    if args.speeds:
        rows = [tracked(scene, f"line@{float(d):g}", seeds, args.steps) for d in args.speeds.split(",")]
        print(report.table(["target", *carry.COLUMNS], [(r["target"], *carry.table_row(r)) for r in rows]))
        out = {"tracker": rows, "seeds": seeds, "machine": info}
    else:
        rows, timing, leans = [], {}, {}
        for goal in carry.PROTOCOL["carry"]:
            planner = cfjax.make_planner(scene, goal, task="carry")
            r = cfjax.run(scene, planner, trials=args.trials, seed=args.seed, steps=args.steps)
            timing[goal] = cfjax.run(scene, planner, trials=1, seed=args.seed, steps=args.steps)["plan_ms"]  # one trial alone
            leans[goal] = tilt(scene, planner, args.seed, args.steps)
            rows += [r["rows"][0] | {"controller": "planner"}, tracked(scene, goal, seeds, args.steps) | {"controller": "tracker"}]
        print(report.table(["target", "controller", *carry.COLUMNS],
                           [(r["target"], r["controller"], *carry.table_row(r)) for r in rows]))
        for goal, ms in timing.items():
            print(f"plan time, {goal}: {ms['median']:.1f} ms median [p10 {ms['p10']:.1f}, p90 {ms['p90']:.1f}], "
                  f"{ms['n']} plans of one trial planning alone")
        for goal, (speeding, braking) in leans.items():
            print(f"the tray leans toward the motion, {goal}, seed {args.seed}: {speeding:+.1f}° on average while it speeds "
                  f"up, {braking:+.1f}° while it brakes")
        out = {"rows": rows, "plan_ms": timing, "lean_deg": leans, "seeds": seeds, "cf_model": args.model, "machine": info}
    if args.json:
        report.write_json(args.json, out)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
