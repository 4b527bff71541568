"""MJX as the planning model: the same MPPI planner with full MJX physics in its rollouts.

    python benchmarks/mjx_planner.py [--samples 256,1024] [--horizon 6] [--trials 3] [--steps 300] [--json PATH]

What a user of an MJX sampling-MPC library would do: each sampled command sequence is rolled out
with ``mjx.step`` (the plant's own physics, 10 steps of 2 ms per control step of 20 ms) instead of
the CF model. Part 1 times one plan (MPPI, 2 iterations) of each model at equal sample count and
horizon, from a state of the sliding task; part 2 closes the loop on a few cube sliding trials
(MuJoCo plant, paper criterion) with each planner.
"""

import argparse
import time

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from cfjax import model, optimizers, report, tasks
from cfjax.contacts import MujocoContacts
from cfjax.evaluation import Tracker, initial_qpos, outcome, track
from cfjax.mpc import MPC, trajectory_cost
from cfjax.scene import build_scene
from cfjax.sim import Plant


def mjx_planner(scene, n_samples, horizon, limit):
    """``plan(plan_state, qpos, qvel, task) -> (u, plan_state)``: MPPI over MJX rollouts, jit-compiled."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    substeps = round(model.Params().h / scene.plant.opt.timestep)
    opt = optimizers.mppi(n_samples=n_samples)
    limit = jnp.asarray(limit)

    def cost(d0, task, plan):
        def control(d, u):
            d, _ = jax.lax.scan(lambda d, _: (mjx.step(m, d.replace(ctrl=u)), None), d, None, length=substeps)
            return d, model.State.from_mujoco(d.qpos, d.qvel)

        _, traj = jax.lax.scan(control, d0, plan)
        return trajectory_cost(task, model.State.from_mujoco(d0.qpos, d0.qvel), traj, plan)

    @jax.jit
    def plan(ps, qpos, qvel, task):
        d0 = mjx.forward(m, mjx.make_data(m).replace(qpos=qpos, qvel=qvel))
        c = lambda p: cost(d0, task, p)
        warm = jnp.concatenate([ps.plan[1:], ps.plan[-1:]])
        ps, _ = opt.update(ps.replace(plan=warm), optimizers.Problem(c, c, limit))
        return jnp.clip(ps.plan[0], -limit, limit), ps

    return plan, opt.init


def _timed(fn, calls):
    ts = []
    for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(1000 * (time.perf_counter() - t0))
    return report.spread(ts)


def closed_loop(scene, planner, target, seed, steps):
    """One sliding trial with ``planner(ps, plant) -> (u, ps)``; returns the outcome and plan times (ms)."""
    plant = Plant(scene)
    plant.reset(initial_qpos(scene, np.random.default_rng(seed)))
    task = tasks.sliding(scene, target)
    tr, ms, ps = Tracker.new(), [], None
    for t in range(steps):
        x = plant.state()
        tr = track(tr, t, task, x, scene.tray_top)
        if bool(tr.done):
            break
        t0 = time.perf_counter()
        u, ps = planner(ps, plant, task, seed)
        u = np.asarray(u)
        ms.append(1000 * (time.perf_counter() - t0))
        plant.step(u, model.Params().h)
    return outcome(tr), ms


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", default="256,1024")
    ap.add_argument("--horizon", type=int, default=6)
    ap.add_argument("--calls", type=int, default=20)
    ap.add_argument("--trials", type=int, default=3, help="closed-loop trials per planner (targets z+90, z-90, z180, ...)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", default="benchmarks/out/mjx_planner.json")
    args = ap.parse_args()

    info = report.machine()
    print(report.describe(info))
    scene = build_scene("cube")
    params, body = model.Params(), model.Body.of(scene)
    task = tasks.sliding(scene, "z+90")
    query = MujocoContacts(scene)
    qpos = scene.initial_qpos()
    x = model.State.from_mujoco(jnp.asarray(qpos), jnp.zeros(13))

    rows, js = [], {"machine": info, "planning": [], "closed_loop": []}
    for n in tqdm([int(s) for s in args.samples.split(",")], desc="planning time"):
        mpc = MPC(params, body, optimizer=optimizers.mppi(n_samples=n), horizon=args.horizon)
        ps = mpc.init(jax.random.PRNGKey(0))
        c = query(qpos)
        t0 = time.perf_counter()
        jax.block_until_ready(mpc.plan(ps, x, c, task))
        cf_compile = time.perf_counter() - t0
        cf = _timed(lambda: mpc.plan(ps, x, c, task)[0], args.calls)
        plan, init = mjx_planner(scene, n, args.horizon, mpc.limit)
        ps_m = init(jax.random.PRNGKey(0), args.horizon)
        t0 = time.perf_counter()
        jax.block_until_ready(plan(ps_m, qpos, np.zeros(13), task))
        mjx_compile = time.perf_counter() - t0
        mj = _timed(lambda: plan(ps_m, qpos, np.zeros(13), task)[0], max(3, args.calls // 4))
        js["planning"].append({"samples": n, "horizon": args.horizon, "cf_ms": cf, "mjx_ms": mj,
                               "cf_compile_s": cf_compile, "mjx_compile_s": mjx_compile})
        rows.append((n, args.horizon, f"{cf['median']:.2f} [{cf['p10']:.2f}, {cf['p90']:.2f}]",
                     f"{mj['median']:.1f} [{mj['p10']:.1f}, {mj['p90']:.1f}]", f"{mj['median'] / cf['median']:.0f}x"))
    print("\none plan, MPPI 2 iterations: median [p10, p90] ms")
    print(report.table(["samples", "H", "CF model", "MJX physics", "MJX / CF"], rows))

    if args.trials:
        n = int(args.samples.split(",")[0])
        mpc = MPC(params, body, optimizer=optimizers.mppi(n_samples=n), horizon=args.horizon)
        plan, init = mjx_planner(scene, n, args.horizon, mpc.limit)

        def cf_planner(ps, plant, task, seed):
            ps = mpc.init(jax.random.PRNGKey(seed)) if ps is None else ps
            u, ps, _ = mpc.plan(ps, plant.state(), query(plant.qpos), task)
            return u, ps

        def mjx_planner_loop(ps, plant, task, seed):
            ps = init(jax.random.PRNGKey(seed), args.horizon) if ps is None else ps
            return plan(ps, plant.qpos, plant.qvel, task)

        targets = [tasks.SLIDING_TARGETS[i % 3] for i in range(args.trials)]
        loop_rows = []
        for name, planner in (("CF model", cf_planner), ("MJX physics", mjx_planner_loop)):
            outs, ms = [], []
            for i, tgt in enumerate(tqdm(targets, desc=f"closed loop, {name}")):
                o, m_ = closed_loop(scene, planner, tgt, i, args.steps)
                outs.append(o | {"target": tgt}), ms.extend(m_[1:])
            ok = [o for o in outs if o["success"]]
            sp = report.spread(ms)
            js["closed_loop"].append({"planner": name, "samples": n, "outcomes": outs, "plan_ms": sp})
            loop_rows.append((name, n, f"{len(ok)}/{len(outs)}", f"{np.mean([o['steps'] for o in ok]):.0f}" if ok else "-",
                              f"{sp['median']:.1f}"))
        print(f"\nclosed loop, cube sliding, {args.trials} trials, at most {args.steps} steps")
        print(report.table(["planner", "samples", "success", "steps", "plan ms (median)"], loop_rows))
    report.write_json(args.json, js)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
