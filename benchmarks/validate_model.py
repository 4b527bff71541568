"""The CF model against MuJoCo: one-step and 10-step prediction errors under random tray motions.

    python benchmarks/validate_model.py [--objects cube,duck,teapot] [--traj 6] [--steps 60] [--json PATH]

For each object, MuJoCo (the ground truth) is driven by random smooth joint-velocity commands from
a noisy resting start; from every recorded state the CF model predicts 1 and 10 control steps
ahead (h = 0.02 s), either re-querying contacts at its own predicted states (the model as a
simulator) or with contacts frozen at the start (the MPC's planning model). Errors are object
position (mm) and orientation (deg), medians over all start states, for a grid of K/D forms.
"""

import argparse
import time

import common
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from cfjax.core import model, report
from cfjax.sim.plant import Plant
from cfjax.sim.queries import mjx_contacts
from cfjax.core.rotations import quat_angle
from cfjax.sim.scene import PERIOD, build_scene

H = PERIOD
AHEAD = 10
#: The K/D forms compared, as overrides of the scene's parameters (``model.Params.of``).
GRID = [
    ("literal (paper) K=0.55 D=0.15 Kv=0.5", dict(K_v=0.5, kappa=0.55, damping=0.15, scaling="literal")),
    ("diagonal k=0.1375 d=0", dict(kappa=0.1375, damping=0.0, scaling="diagonal")),
    ("diagonal k=0.3 d=0", dict(kappa=0.3, damping=0.0, scaling="diagonal")),
    ("rowsum k=1 d=0", dict(kappa=1.0, damping=0.0)),
    ("rowsum k=1 d=0.5", dict(kappa=1.0, damping=0.5)),
    ("rowsum k=2 d=0", dict(kappa=2.0, damping=0.0)),
    ("rowsum k=2 d=0.5", dict(kappa=2.0, damping=0.5)),
    ("rowsum k=3 d=0", dict(kappa=3.0, damping=0.0)),
    ("rowsum k=2 d=0 Kv=0.5", dict(K_v=0.5, kappa=2.0, damping=0.0)),
]


def record(scene, n_traj, steps, rng):
    """MuJoCo trajectories: qpos (n, steps+1, 14), qvel (n, steps+1, 13), u (n, steps, 7)."""
    plant = Plant(scene)
    Q, V, U = [], [], []
    for _ in range(n_traj):
        p0 = scene.p_ref + np.r_[rng.uniform(-0.03, 0.03, 2), 0.002]
        plant.reset(scene.initial_qpos(p=p0))
        amp, freq, phase = rng.uniform(0, 0.8, 7), rng.uniform(0.5, 2.0, 7), rng.uniform(0, 2 * np.pi, 7)
        qs, vs, us = [plant.qpos], [plant.qvel], []
        for t in range(steps):
            u = amp * np.sin(2 * np.pi * freq * t * H + phase)
            plant.step(u, H)
            qs.append(plant.qpos), vs.append(plant.qvel), us.append(u)
        Q.append(qs), V.append(vs), U.append(us)
    return np.array(Q), np.array(V), np.array(U)


def errors(pred: model.State, qpos_true):
    pos = 1000 * jnp.linalg.norm(pred.q_o[..., :3] - qpos_true[..., 7:10], axis=-1)
    rot = jnp.rad2deg(quat_angle(pred.q_o[..., 3:], qpos_true[..., 10:14]))
    return pos, rot


def evaluate(scene, qpos, qvel, u):
    query = mjx_contacts(scene)
    body = model.Body.of(scene)
    n, T = u.shape[:2]
    starts = [(i, t) for i in range(n) for t in range(T - AHEAD + 1)]
    ii, tt = np.array(starts).T
    x0 = model.State.from_mujoco(jnp.asarray(qpos[ii, tt]), jnp.asarray(qvel[ii, tt]))
    u_seq = jnp.asarray(np.stack([u[ii, tt + k] for k in range(AHEAD)], axis=1))  # (S, AHEAD, 7)
    target1, target10 = jnp.asarray(qpos[ii, tt + 1]), jnp.asarray(qpos[ii, tt + AHEAD])

    @jax.jit
    def predict(params, x0, u_seq):
        def requeried(x, us):
            def f(x, u):
                x = model.step(params, body, x, u, query(x.qpos()))
                return x, x
            return jax.lax.scan(f, x, us)[1]

        def frozen(x, us):
            return model.rollout(params, body, x, us, query(x.qpos()))

        re = jax.vmap(requeried)(x0, u_seq)
        fr = jax.vmap(frozen)(x0, u_seq)
        return jax.tree.map(lambda a: a[:, 0], re), jax.tree.map(lambda a: a[:, -1], re), jax.tree.map(lambda a: a[:, -1], fr)

    hold = errors(x0, target10)
    rows = [("baseline: object holds still", errors(x0, target1), hold, hold)]
    for name, kw in tqdm(GRID, desc=f"{scene.obj.name}: K/D grid", leave=False):
        one, ten, ten_frozen = predict(model.Params.of(scene, **kw), x0, u_seq)
        rows.append((name, errors(one, target1), errors(ten, target10), errors(ten_frozen, target10)))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="cube,duck,teapot")
    ap.add_argument("--traj", type=int, default=6)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="benchmarks/out/validate_model.json")
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    info = common.header()
    rng = np.random.default_rng(args.seed)
    result = {"machine": info, "h": H, "ahead": AHEAD, "objects": {}}
    med = lambda e: f"{float(jnp.median(e[0])):.1f} / {float(jnp.median(e[1])):.1f}"
    for name in args.objects.split(","):
        t0 = time.time()
        scene = build_scene(name)
        qpos, qvel, u = record(scene, args.traj, args.steps, rng)
        rows = evaluate(scene, qpos, qvel, u)
        print(f"\n{name}: {qpos.shape[0]} MuJoCo trajectories x {args.steps} steps, {time.time() - t0:.0f} s;"
              " median error position mm / orientation deg")
        table_rows, js = [], []
        for label, *errs in rows:
            table_rows.append((label, *map(med, errs)))
            js.append({"model": label, **{
                f"{key}_{what}": report.spread(e[k])
                for key, e in zip(("one_step", "ten_step", "ten_step_frozen"), errs)
                for k, what in enumerate(("pos_mm", "rot_deg"))
            }})
        print(report.table(["model", "1 step", "10 steps (re-queried)", "10 steps (frozen)"], table_rows))
        result["objects"][name] = js
    report.write_json(args.json, result)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
