"""MJX as the planning model: the same MPPI planner with full MJX physics in its rollouts.

    python benchmarks/mjx_planner.py [--samples 256,1024] [--horizon 6] [--trials 3] [--steps 300] [--json PATH]

What a user of an MJX sampling-MPC library would do: each sampled command sequence is rolled out
with ``mjx.step`` (the plant's own physics, 10 steps of 2 ms per control step of 20 ms) instead of
the CF model. Part 1 times one plan (MPPI, 2 iterations) of each model at equal sample count and
horizon, from a state of the sliding task; part 2 closes the loop on a few cube sliding trials
(MuJoCo plant, paper criterion) with each planner.
"""

import argparse

import common
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from cfjax.loops import loop
from cfjax.core import model, optimizers, report
from cfjax.tasks import reorient
from cfjax.core.mpc import MPC, trajectory_cost
from cfjax.sim.plant import Plant, mjx_control_step
from cfjax.sim.scene import build_scene


def mjx_planner(scene, n_samples, horizon, limit):
    """``plan(plan_state, qpos, qvel, task) -> (u, plan_state)``: MPPI over MJX rollouts, jit-compiled."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    step = mjx_control_step(scene, m)
    opt = optimizers.mppi(n_samples=n_samples)
    limit = jnp.asarray(limit)

    def cost(d0, task, plan):
        def control(d, u):
            d = step(d, u)
            return d, model.State.from_mujoco(d.qpos, d.qvel)

        _, traj = jax.lax.scan(control, d0, plan)
        return trajectory_cost(task, model.State.from_mujoco(d0.qpos, d0.qvel), 0, traj, plan)

    @jax.jit
    def plan(ps, qpos, qvel, task):
        d0 = mjx.forward(m, mjx.make_data(m).replace(qpos=qpos, qvel=qvel))
        c = lambda p: cost(d0, task, p)
        ps, _ = opt.update(ps.with_plan(optimizers.shift(ps.plan)), optimizers.Problem(c, c, limit))
        return ps.plan[0], ps

    return plan, opt.init


class MJXPolicy:
    """The MJX planner as a :func:`cfjax.loop.run` policy for one plant."""

    def __init__(self, plan, init, horizon, task, seed):
        self.plan, self.state, self.task = plan, init(jax.random.PRNGKey(seed), horizon), task

    def __call__(self, k, qpos, qvel):
        u, self.state = self.plan(self.state, qpos[0], qvel[0], self.task)
        return u[None]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", default="256,1024")
    ap.add_argument("--horizon", type=int, default=6)
    ap.add_argument("--calls", type=int, default=20)
    ap.add_argument("--trials", type=int, default=3, help="closed-loop trials per planner (targets z+90, z-90, z180, ...)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", default="benchmarks/out/mjx_planner.json")
    args = ap.parse_args()

    info = common.header()
    scene = build_scene("cube")
    params, body = model.Params.of(scene), model.Body.of(scene)
    sliding = reorient.get("sliding", scene)
    task = sliding.task(scene, "z+90")
    qpos, x, c = common.resting(scene)

    rows, js = [], {"machine": info, "planning": [], "closed_loop": []}
    for n in tqdm([int(s) for s in args.samples.split(",")], desc="planning time"):
        mpc = MPC(params, body, optimizer=optimizers.mppi(n_samples=n), horizon=args.horizon)
        ps = mpc.init(jax.random.PRNGKey(0))
        cf_compile, cf = common.timed(lambda: mpc.plan(ps, x, c, task)[0], repeat=args.calls)
        plan, init = mjx_planner(scene, n, args.horizon, mpc.limit)
        ps_m = init(jax.random.PRNGKey(0), args.horizon)
        mjx_compile, mj = common.timed(lambda: plan(ps_m, qpos, np.zeros(13), task)[0], repeat=max(3, args.calls // 4))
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

        def policy(name, task, seed):
            if name == "CF model":
                return loop.MPCPolicy(scene, mpc, loop.stack([task]), [seed])
            return MJXPolicy(plan, init, args.horizon, task, seed)

        targets = [reorient.PROTOCOL_TARGETS["sliding"][i % 3] for i in range(args.trials)]
        loop_rows = []
        for name in ("CF model", "MJX physics"):
            outs, ms = [], []
            for i, tgt in enumerate(tqdm(targets, desc=f"closed loop, {name}")):
                plant, task_i = Plant(scene), sliding.task(scene, tgt)
                plant.reset(scene.start_qpos(i))
                r = loop.run(scene, [plant], policy(name, task_i, i), loop.stack([task_i]), args.steps)
                outs.append(r.outcomes[0] | {"target": tgt}), ms.extend(r.policy_ms[1:])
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
