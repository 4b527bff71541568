"""In-hand reorientation on the LEAP hand: the protocol's rows with each optimizer, and what the
planning model predicts of one finger's push against what MuJoCo does.

    python benchmarks/hand.py [--targets z+90,z-90,z180,x+90,x-90,y+90,y-90] [--optimizers hybrid,mppi,gradient]
                              [--objects cube,duck,cylinder,irregular] [--trials 20] [--seed 100] [--steps 300] [--json PATH]
                              [--weights W1,...,W6] [--tip-weight W] [--samples N] [--adam-steps N] [--rate R] [--horizon H]
                              [--warm-start kept|sampled] [--temperature T]

Each (target, optimizer) row runs ``--trials`` trials from seeds ``--seed`` on, batched, on the
MuJoCo plant, with the default in-hand planner (``cfjax.tasks.in_hand``) and the paper's criterion
beside the strict one; "plan ms" is the batch's plan call over its trials. One trial's plan is timed
alone first. The settings' options replace the preset's (``cfjax.tasks.in_hand``), for tuning.
The push: from the start, one finger's knuckle commanded at 2 rad/s for ten
steps, the cube's yaw and displacement in the planning model's rollout (its contacts re-queried at
every predicted state, as a plan sees them) and in MuJoCo.
"""

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import common
import jax.numpy as jnp
import numpy as np

from cfjax.core import model, report
from cfjax.core.optimizers import WARM_STARTS
from cfjax.core.presets import Preset
from cfjax.loops.loop import run_trials
from cfjax.sim import meshes
from cfjax.sim.hand import build_hand_scene
from cfjax.sim.scene import BUILTIN_MESHES, asset_dir
from cfjax.sim.plant import Plant
from cfjax.tasks import in_hand
from cfjax.tasks.reorient import TABLE_HEADERS, summarize, table_row
from untuned import irregular, prism, write_stl

#: The objects besides the cube, in the palm's size (name: (hull vertices (m), mass (kg)); the duck
#: is ContactDB's, scaled to 6 cm long).
OBJECTS = {
    "cylinder": (prism(24, 0.02, 0.05), 0.06),
    "irregular": (irregular(3, 0.025, 0.05), 0.08),
}
DUCK_LENGTH, DUCK_MASS = 0.06, 0.06

#: The pushes: (finger, its knuckle's joint index).
PUSHES = (("index", 0), ("middle", 4), ("ring", 8), ("thumb", 12))
#: Plans timed for one trial.
PLAN_CALLS = 30


def yaw_deg(quat) -> float:
    """The yaw (deg) of a quaternion (4,) near a turn about z."""
    return float(np.degrees(2 * np.arctan2(quat[3], quat[0])))


def push(scene, joint: int, speed=2.0, steps=10) -> dict:
    """The cube's yaw (deg) and displacement (mm) after commanding ``joint`` at ``speed`` (rad/s)
    for ``steps`` steps from the start: the planning model's and MuJoCo's."""
    u = np.zeros(scene.robot.n)
    u[joint] = speed
    plant = Plant(scene)
    plant.reset(scene.initial_qpos())
    x0 = plant.state()
    traj = model.rollout(model.Params.of(scene), model.Body.of(scene), x0, jnp.tile(u, (steps, 1)),
                         scene.query(jnp.asarray(plant.qpos)), requery=scene.query)
    for _ in range(steps):
        plant.step(u)
    moved = lambda q: 1000 * float(np.linalg.norm(np.asarray(q[:3]) - np.asarray(x0.q_o[:3])))
    return {"model_yaw_deg": yaw_deg(np.asarray(traj.q_o[-1, 3:])), "model_moved_mm": moved(traj.q_o[-1]),
            "mujoco_yaw_deg": yaw_deg(plant.qpos[-4:]), "mujoco_moved_mm": moved(plant.qpos[-7:])}


def object_scene(name: str):
    """The in-hand scene of ``name``: ``cube``, ``duck`` (ContactDB's, scaled) or one of :data:`OBJECTS`
    (its hull written as an STL)."""
    if name == "cube":
        return build_hand_scene("cube")
    if name == "duck":
        path = asset_dir() / BUILTIN_MESHES["duck"][0]
        length = float(np.ptp(meshes.read(path).vertices, axis=0).max())
        return build_hand_scene(str(path), mass=DUCK_MASS, scale=DUCK_LENGTH / length)
    if name not in OBJECTS:
        raise SystemExit(f"unknown object {name!r}; choose from cube, duck, {', '.join(OBJECTS)}")
    vertices, mass = OBJECTS[name]
    return build_hand_scene(str(write_stl(Path(tempfile.mkdtemp(prefix="cfjax-hand-")) / f"{name}.stl", vertices)), mass=mass)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--targets", default=",".join(t for ts in in_hand.PROTOCOL_TARGETS.values() for t in ts))
    ap.add_argument("--optimizers", default="hybrid,mppi,gradient")
    ap.add_argument("--objects", default="cube", help="cube, duck, " + ", ".join(OBJECTS))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", default="benchmarks/out/hand.json")
    ap.add_argument("--weights", type=lambda t: tuple(float(v) for v in t.split(",")), help="w1..w6 of eq. (11)")
    ap.add_argument("--tip-weight", type=float, help="the fingertips' pull (cfjax.tasks.in_hand.TIP_WEIGHT)")
    ap.add_argument("--samples", type=int, help="the sampler's samples")
    ap.add_argument("--temperature", type=float, help="the sampler's temperature")
    ap.add_argument("--adam-steps", type=int, help="the refiner's Adam steps")
    ap.add_argument("--rate", type=float, help="the refiner's learning rate")
    ap.add_argument("--horizon", type=int)
    ap.add_argument("--warm-start", choices=WARM_STARTS, help="what the hybrid's next samples are around")
    args = ap.parse_args()
    hybrid = in_hand.PLANNER.optimizer
    hybrid = dataclasses.replace(
        hybrid, warm_start=args.warm_start or hybrid.warm_start,
        sampler=dataclasses.replace(hybrid.sampler, n_samples=args.samples or hybrid.sampler.n_samples,
                                    temperature=args.temperature or hybrid.sampler.temperature),
        refiner=dataclasses.replace(hybrid.refiner, n_steps=args.adam_steps or hybrid.refiner.n_steps,
                                    learning_rate=args.rate or hybrid.refiner.learning_rate))
    planner = dataclasses.replace(in_hand.PLANNER, horizon=args.horizon or in_hand.PLANNER.horizon, optimizer=hybrid)
    preset = Preset("in_hand", in_hand.WEIGHTS, planner, lambda scene, goal, w: in_hand.make_task(scene, goal, w, args.tip_weight))
    info = common.header()
    scenes = {name: object_scene(name) for name in args.objects.split(",")}
    scene = scenes["cube"] if "cube" in scenes else build_hand_scene("cube")
    print("push: one knuckle at 2 rad/s for 10 steps from the start; the cube's yaw (deg) and move (mm)", flush=True)
    pushes = {name: push(scene, j) for name, j in PUSHES}
    print(report.table(("finger", "model yaw", "MuJoCo yaw", "model move", "MuJoCo move"),
                       [(n, f"{p['model_yaw_deg']:.1f}", f"{p['mujoco_yaw_deg']:.1f}", f"{p['model_moved_mm']:.1f}",
                         f"{p['mujoco_moved_mm']:.1f}") for n, p in pushes.items()]), flush=True)
    one = run_trials(scene, preset.mpc(scene), [preset.task(scene, "z+90", args.weights)], [args.seed], PLAN_CALLS + 1)
    plan_ms = report.spread(one.policy_ms[1:])
    print(f"one trial's plan (the contact query and the plan), {PLAN_CALLS} calls: {plan_ms['median']:.1f} ms median "
          f"(p10 {plan_ms['p10']:.1f}, p90 {plan_ms['p90']:.1f})", flush=True)
    seeds = list(range(args.seed, args.seed + args.trials))
    rows, table = {}, []
    for name, sc in (scenes.items() if seeds else ()):  # --trials 0: the push and the plan's time alone
        for target in args.targets.split(","):
            task = preset.task(sc, target, args.weights)
            for opt in args.optimizers.split(","):
                t0 = time.perf_counter()
                r = run_trials(sc, preset.mpc(sc, opt), [task] * len(seeds), seeds, args.steps)
                s = summarize(r.outcomes) | {"plan_ms": report.spread(r.policy_ms[1:] / len(seeds))}
                rows[f"{name}/{target}/{opt}" if name != "cube" else f"{target}/{opt}"] = s | {"outcomes": r.outcomes}
                table.append((name, target, opt, *table_row(s)))
                print(f"{name} {target} {opt}: {100 * s['success_rate']:.0f} % ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(report.table(("object", "target", "optimizer", *TABLE_HEADERS), table))
    report.write_json(args.json, {"machine": info, "seeds": seeds, "steps": args.steps, "pushes": pushes, "plan_ms": plan_ms,
                                  "settings": {"weights": args.weights, "tip_weight": args.tip_weight, "planner": planner},
                                  "rows": rows})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
