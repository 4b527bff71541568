"""Objects as users give them: generated shapes saved in a random rotation, each started in its
most stable resting pose, turned z+90 and z180 and flipped onto its next resting pose.

    python benchmarks/any_frame.py [--trials 10] [--seed 100] [--json PATH]
    python benchmarks/any_frame.py --seed 0 --flips-only --horizon 17   # the planner's horizon set, not scaled
    python benchmarks/any_frame.py --seed 0 --flips-only --tilt-weight 0   # without the tilt guard
    python benchmarks/any_frame.py --seed 0 --flips-only --model sticking   # planned with the sticking CF model
    python benchmarks/any_frame.py --seed 0 --flips-only --budget 256x1+6@0.05   # another sampling budget
    python benchmarks/any_frame.py --seed 0 --flips-only --speed-fraction 0.6   # slower plans
    python benchmarks/any_frame.py --seed 0 --slides-only --preset sliding   # another preset
    python benchmarks/any_frame.py --seed 0 --flips-only --settled 3   # the handoff at another tipping speed
    python benchmarks/any_frame.py --seed 0 --flips-only --tipped-off 0   # handed back at each swing off the face
    python benchmarks/any_frame.py --seed 0 --flips-only --then-speed-fraction 0.2   # the landed object turned faster

The shapes (bricks, a wedge, prisms, irregular hulls, pebbles of 300 hull points on flattened
ellipsoids; 4–15 cm, 0.05–0.3 kg) come from fixed seeds and are written as binary STL in a random
rotation about their centre, so nothing of the file's frame says how they rest. Each (shape,
target) row runs ``cfjax.run`` with the default planner, its trials batched.
"""

import argparse
import dataclasses
import tempfile
from pathlib import Path

import common
import numpy as np
from budget import parse_budget
from untuned import SHAPES, box, irregular, prism, write_stl

import cfjax
from cfjax.core import model, report, resting
from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import quat_to_mat
from cfjax.tasks import reorient
from cfjax.tasks.reorient import TABLE_HEADERS, table_row, target_quaternion


def wedge(length, base, height):
    """(6, 3) a wedge: a right-triangle prism of ``base`` × ``height`` (m), ``length`` long."""
    tri = np.array([[-base / 2, 0.0], [base / 2, 0.0], [-base / 2, height]])
    return np.array([[u, x, v] for x in (-length / 2, length / 2) for u, v in tri])


def pebble(seed, axes, points=300):
    """(points, 3) random points on the ellipsoid of semi-axes ``axes`` (m): a pebble's hull."""
    d = np.random.default_rng(seed).normal(size=(points, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True) * np.asarray(axes)


#: name: (vertices (m), mass (kg)).
ANY_FRAME = {
    "brick_8x5x4": SHAPES["brick_8x5x4"],
    "brick_12x6x4": (box(0.12, 0.06, 0.04), 0.2),
    "wedge_10x6x4": (wedge(0.10, 0.06, 0.04), 0.12),
    "triangular_prism": SHAPES["triangular_prism"],
    "hexagonal_prism": (prism(6, 0.035, 0.05), 0.12),
    "irregular_a": SHAPES["irregular_a"],
    "irregular_b": SHAPES["irregular_b"],
    "irregular_c": (irregular(3, 0.04, 0.05), 0.15),
    "pebble_a": (pebble(1, (0.045, 0.035, 0.015)), 0.1),
    "pebble_b": (pebble(2, (0.035, 0.03, 0.012)), 0.06),
}


def rotated(vertices, seed):
    """``vertices`` turned by a random rotation (uniform over rotations) about their mean."""
    q = np.random.default_rng(seed).normal(size=4)
    c = vertices.mean(0)
    return (vertices - c) @ np.asarray(quat_to_mat(q / np.linalg.norm(q))).T + c


def next_pose_target(scene) -> str | None:
    """The target (yaw 0) of the resting pose fewest tips from the start, the most stable of
    those; None where no other pose is within a route's reach (``cfjax.resting.route``)."""
    poses = resting.resting_poses(scene.vertices)
    start = resting.match(poses, scene.q_up)
    others = [t for p, t in zip(poses, resting.targets(poses, scene.q_up, yaws_deg=(0.0,))) if p is not start]

    def tips(t):
        try:
            return len(resting.route(poses, scene.q_up, target_quaternion(scene, t)))
        except InvalidInput:  # e.g. a pebble's other side: one tip of 180°
            return np.inf

    best = min(others, key=tips, default=None)  # min keeps the first (most stable) of ties
    return None if best is None or tips(best) == np.inf else best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100, help="the first seed (tune on 0-19, report on 100-)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--shapes", default=",".join(ANY_FRAME))
    ap.add_argument("--flips-only", action="store_true", help="run the flips alone")
    ap.add_argument("--slides-only", action="store_true", help="run the slides alone")
    ap.add_argument("--preset", default=None, help="the planner's preset (cfjax.tasks.reorient.PRESETS; default: its first)")
    ap.add_argument("--horizon", type=int, default=None, help="the planner's horizon in steps (default: scaled to the object)")
    ap.add_argument("--speed-fraction", type=float, default=None, help="the plans' command bound, a fraction of the arm's limits")
    ap.add_argument("--budget", default=None, help="the planner's budget, as benchmarks/budget.py reads it (e.g. 256x2+6@0.05)")
    ap.add_argument("--tilt-weight", type=float, default=None,
                    help="the tilt guard's weight (cfjax.tasks.reorient.TILT_WEIGHT; 0: none; default: the preset's)")
    ap.add_argument("--settled", type=float, default=None,
                    help="the handoff's tipping speed, rad/s (cfjax.tasks.reorient.SETTLED; default: its value)")
    ap.add_argument("--tipped-off", type=float, default=None,
                    help="the tilt (deg) off the target's face past which a trial is handed back (cfjax.tasks.reorient.TIPPED_OFF; "
                         "0: handed on only while landed; default: its value)")
    ap.add_argument("--then-speed-fraction", type=float, default=None,
                    help="the command bound of the planner a landed flip is handed to, a fraction of the arm's limits "
                         "(default: its preset's, cfjax.tasks.reorient.LANDED_PLANNER)")
    ap.add_argument("--model", default=model.MODELS[0], choices=model.MODELS, help="the CF model that plans")
    ap.add_argument("--json", default="benchmarks/out/any_frame.json")
    args = ap.parse_args()
    if args.settled is not None:
        reorient.SETTLED = args.settled  # read where a plan is traced
    if args.tipped_off is not None:
        reorient.TIPPED_OFF = np.deg2rad(args.tipped_off)
    info = common.header()
    folder = Path(tempfile.mkdtemp(prefix="cfjax-any-frame-"))
    rows = []
    for name in args.shapes.split(","):
        vertices, kg = ANY_FRAME[name]
        path = write_stl(folder / f"{name}.stl", rotated(vertices, list(ANY_FRAME).index(name)))  # each shape its own frame
        scene = dataclasses.replace(cfjax.build_scene(str(path), mass=kg), cf_model=args.model)
        overrides = {k: v for k, v in (("horizon", args.horizon), ("speed_fraction", args.speed_fraction)) if v is not None}
        flip = next_pose_target(scene)
        for target in ([] if args.flips_only else ["z+90", "z180"]) + ([flip] if flip and not args.slides_only else []):
            aimed = cfjax.make_planner(scene, target, args.preset, **overrides)
            if args.budget:
                aimed = cfjax.make_planner(scene, target, args.preset, **(overrides | parse_budget(args.budget, aimed.preset.planner)))
            then = aimed.preset.then
            if then is not None and args.then_speed_fraction is not None:
                then = dataclasses.replace(then, speed_fraction=args.then_speed_fraction)
                aimed = dataclasses.replace(aimed, mpc=dataclasses.replace(aimed.mpc, then=then.make(scene)))
            if args.tilt_weight is not None:
                aimed = dataclasses.replace(aimed, task=aimed.task.replace(tilt_weight=args.tilt_weight))
            r = cfjax.run(scene, aimed, trials=args.trials, seed=args.seed, steps=args.steps)
            row = r["rows"][0] | {"object": name, "kg": kg, "horizon": aimed.mpc.horizon, "tilt_weight": aimed.task.tilt_weight,
                                  "settled": reorient.SETTLED, "tipped_off_deg": float(np.rad2deg(reorient.TIPPED_OFF)),
                                  "then_speed_fraction": then and then.speed_fraction,
                                  "cf_model": args.model}
            rows.append(row)
            print(report.table(["shape", "move", "target", *TABLE_HEADERS], [(name, row["move"], target, *table_row(row))]),
                  flush=True)
    for move in ("sliding", "flipping"):
        got = [o for r in rows if r["move"] == move for o in r["outcomes"]]
        if got:
            print(f"{move}: success {100 * np.mean([o['success'] for o in got]):.1f} %, strict "
                  f"{100 * np.mean([o['success_strict'] for o in got]):.1f} % of {len(got)} trials")
    report.write_json(args.json, {"task": "reorient", "rows": rows, "seed": args.seed, "machine": info})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
