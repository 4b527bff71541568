"""Friction on an incline and rest, the CF model next to MuJoCo.

    python benchmarks/incline.py [--frictions 0.3,0.6,0.9] [--models paper,sticking] [--substeps N] [--stick S] [--json PATH]

The cube rests on the level tray (1.6 m long, so it can slide) and gravity is tilted about the
tray's y axis by θ, which is the same as tilting the tray; the arm holds q_ref. Reported per μ
and θ: the speed after 0.6 s (creep, below atan μ) and the acceleration over 0.3–0.6 s (the
slide, above), for MuJoCo and for each CF model (``cfjax.model.MODELS``, contacts re-queried
every step), with Coulomb's g (sin θ − μ cos θ). ``--substeps N``: the CF models in steps of a
period / N (as ``cfjax.identify`` predicts); ``--stick S``: the sticking variant's σ
(``cfjax.model.STICK``). Then: each object at rest on the level tray for 2 s, its drift in the
tray's frame.
"""

import argparse

import common
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from tqdm import tqdm

from cfjax.core import model, report
from cfjax.loops.loop import hold_arm, simulate_model
from cfjax.sim.plant import Plant
from cfjax.sim.scene import build_scene

TILTS = (0, 5, 10, 15, 20, 25, 35, 40, 50)
STEPS = 30


def _state(scene):
    q = scene.initial_qpos()
    return model.State(q_o=jnp.asarray(q[7:]), v_o=jnp.zeros(6), q_r=jnp.asarray(q[:7]), v_r=jnp.zeros(7))


def _gravity(tilt_deg):
    t = np.deg2rad(tilt_deg)
    return 9.81 * np.array([np.sin(t), 0.0, -np.cos(t)])


def _fit(x, h):
    t = h * np.arange(1, len(x) + 1)
    half = len(x) // 2
    return (x[-1] - x[-6]) / (5 * h), 2 * np.polyfit(t[half:], x[half:], 2)[0]


def cf_incline(scene, params, tilt):
    """(speed at the end, acceleration) of the CF model in steps of ``params.h`` over
    ``STEPS`` control periods."""
    body = model.Body.of(scene, gravity=_gravity(tilt))
    traj = simulate_model(scene, params, body, _state(scene), hold_arm(scene), round(STEPS * scene.period / params.h))
    return _fit(np.asarray(traj.q_o[:, 0]), params.h)


def mujoco_incline(scene, tilt, h):
    plant = Plant(scene)
    plant.model.opt.gravity[:] = _gravity(tilt)
    plant.reset(scene.initial_qpos())
    xs = []
    for _ in range(STEPS):
        plant.step((scene.q_ref - plant.qpos[:7]) / 0.1, h)
        xs.append(plant.qpos[7])
    plant.model.opt.gravity[:] = (0, 0, -9.81)
    return _fit(np.array(xs), h)


def _tray_frame(scene, qpos):
    d = mujoco.MjData(scene.plant)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(scene.plant, d)
    Rt = d.xmat[scene.tray_body].reshape(3, 3)
    return Rt.T @ (d.xpos[scene.object_body] - d.xpos[scene.tray_body]), Rt.T @ d.xmat[scene.object_body].reshape(3, 3)


def drift(scene, qpos_traj, qpos0):
    p0, R0 = _tray_frame(scene, qpos0)
    out = [_tray_frame(scene, q) for q in qpos_traj]
    dp = max(np.linalg.norm(p - p0) for p, _ in out)
    da = max(np.rad2deg(np.arccos(np.clip((np.trace(R0.T @ R) - 1) / 2, -1, 1))) for _, R in out)
    return 1000 * dp, da


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--substeps", type=int, default=1, help="CF model steps per control period")
    ap.add_argument("--frictions", default="0.3,0.6,0.9", help="μ of the plant and the model, comma-separated")
    ap.add_argument("--models", type=common.cf_models, default=list(model.MODELS), help="CF models, comma-separated (cfjax.model.MODELS)")
    ap.add_argument("--stick", type=common.fraction, default=model.STICK, help="the sticking variant's σ, in (0, 1]")
    ap.add_argument("--json", default="benchmarks/out/incline.json")
    args = ap.parse_args()
    if args.substeps < 1:
        ap.error(f"--substeps must be at least 1, got {args.substeps}")
    models, stick = args.models, args.stick
    try:
        frictions = [float(v) for v in args.frictions.split(",")]
    except ValueError:
        ap.error(f"--frictions must be numbers, got {args.frictions!r}")
    jax.config.update("jax_enable_x64", True)
    info = common.header()
    long_tray = build_scene("cube", tray_size=(1.6, 0.3))
    js = []
    for mu in frictions:
        scene = long_tray.with_physics(friction=mu)
        rows = []
        for tilt in tqdm(TILTS, desc=f"incline, μ = {mu}"):
            th = np.deg2rad(tilt)
            row = {"friction": mu, "tilt_deg": tilt, "coulomb_accel": max(9.81 * (np.sin(th) - mu * np.cos(th)), 0.0)}
            row["mujoco_speed"], row["mujoco_accel"] = mujoco_incline(scene, tilt, scene.period)
            for m in models:
                params = model.Params.of(scene, h=scene.period / args.substeps, cf_model=m, stick=stick)
                row[f"{m}_speed"], row[f"{m}_accel"] = cf_incline(scene, params, tilt)
            js.append(row)
            rows.append((tilt, *(f"{1000 * row[f'{m}_speed']:.1f}" for m in ("mujoco", *models)),
                         *(f"{row[f'{m}_accel']:.2f}" for m in ("mujoco", *models)), f"{row['coulomb_accel']:.2f}"))
        print(f"\ncube on a tilted tray, μ = {mu} (atan μ = {np.rad2deg(np.arctan(mu)):.1f}°): speed after {STEPS} periods "
              f"of {scene.period} s, acceleration over their second half (the CF model in steps of {scene.period / args.substeps:.4g} s)")
        print(report.table(["tilt °", *(f"{m} mm/s" for m in ("MuJoCo", *models)), *(f"{m} m/s²" for m in ("MuJoCo", *models)),
                            "Coulomb m/s²"], rows))

    rest_rows, rest = [], {}
    for name in tqdm(("cube", "duck", "teapot"), desc="rest"):
        s = build_scene(name)
        x0 = _state(s)
        plant = Plant(s)
        plant.reset(s.initial_qpos())
        qs = []
        for _ in range(100):
            plant.step((s.q_ref - plant.qpos[:7]) / 0.1, s.period)
            qs.append(plant.qpos)
        rest[name] = dict(zip(("mujoco_mm", "mujoco_deg"), drift(s, qs, s.initial_qpos())))
        for m in models:
            traj = simulate_model(s, model.Params.of(s, cf_model=m, stick=stick), model.Body.of(s), x0, hold_arm(s), 100)
            rest[name] |= dict(zip((f"{m}_mm", f"{m}_deg"), drift(s, np.asarray(jnp.concatenate([traj.q_r, traj.q_o], 1)),
                                                                  np.asarray(x0.qpos()))))
        rest_rows.append((name, *(f"{rest[name][f'{m}_mm']:.2f} / {rest[name][f'{m}_deg']:.2f}" for m in ("mujoco", *models))))
    print("\nat rest on the level tray for 2 s, largest drift in the tray's frame, mm / °")
    print(report.table(["object", "MuJoCo", *models], rest_rows))
    report.write_json(args.json, {"machine": info, "substeps": args.substeps, "stick": stick, "incline": js, "rest": rest})
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
