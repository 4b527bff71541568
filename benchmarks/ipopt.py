"""IPOPT (the paper's solver, through CasADi) against cfjax's optimizers on the same MPC problem.

    pip install -e '.[casadi]'
    python benchmarks/ipopt.py [--states 60] [--loop-trials 3] [--json PATH]

The problem is the one cfjax solves every control step: the CF model (eqs. 3–9, the default K/D
built from the frozen J̃), horizon H = 6, the costs of eqs. (11)–(12), contacts frozen at the
current state, |u| within the FR3's limits. CasADi transcribes it by multiple shooting (states and
commands as variables, the model step as equality constraints) with the smooth max of the
gradient planner (softplus, sharpness 1e4), and IPOPT solves it warm-started from the previous
solution shifted by one step, as the paper's code would. States are recorded from real closed-loop
trials (cube sliding z+90 and flipping x+90). Each solver's plan is scored with cfjax's exact cost.
The cfjax solvers: the three optimizers with their defaults, 100 Adam steps, and
``optimizers.multistart`` of 40 Adam steps (rate 0.1) from 8 starts (the warm start and 7
perturbed by 0.6 rad/s).
Then a few closed-loop sliding trials are driven by IPOPT.
"""

import argparse
import dataclasses
import time

import common
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm import tqdm

from cfjax import loop, model, optimizers, presets, report, robot, tasks
from cfjax.mpc import GRADIENT_SMOOTHING, horizon_cost
from cfjax.plant import Plant
from cfjax.queries import MujocoContacts
from cfjax.scene import build_scene


class IpoptMPC:
    """The MPC problem in CasADi/IPOPT, built once with the contacts and task as parameters."""

    def __init__(self, scene, params, body, horizon=6, n_rows=32, max_iter=100):
        import casadi as ca

        self.ca, self.H, self.R = ca, horizon, n_rows
        h = params.h
        Qd = np.asarray(model.q_diag(params, body))
        m, I, g = float(body.mass), np.asarray(body.inertia), np.asarray(body.gravity)
        nx = 20  # p 3, quat 4, v_o 6, q_r 7
        X = ca.SX.sym("X", nx, horizon + 1)
        U = ca.SX.sym("U", 7, horizon)
        J = ca.SX.sym("J", n_rows, 13)
        phi, K, D = ca.SX.sym("phi", n_rows), ca.SX.sym("K", n_rows), ca.SX.sym("D", n_rows)
        x0, w = ca.SX.sym("x0", nx), ca.SX.sym("w", 6)
        p_ref, quat_ref, q_ref = ca.SX.sym("p_ref", 3), ca.SX.sym("quat_ref", 4), ca.SX.sym("q_ref", 7)
        s = GRADIENT_SMOOTHING
        softplus = lambda z: ca.fmax(s * z, 0) / s + ca.log1p(ca.exp(-ca.fabs(s * z))) / s

        def f(x, u):
            p, q, v, qr = x[0:3], x[3:7], x[7:13], x[13:20]
            wv = v[3:6]
            tau = ca.vertcat(m * g, -ca.cross(wv, I * wv))
            b = ca.vertcat(tau + Qd[:6] * h**2 * v / h, Qd[6:] * h * u)
            free = b / Qd
            Jf = ca.mtimes(J, free)
            beta = softplus(-h * K * (Jf + phi) - D * Jf / h)
            vp = free / h + ca.mtimes(J.T, beta) / (Qd * h**2)
            vo, vr = vp[:6], vp[6:]
            om = vo[3:6] * h
            th = ca.sqrt(ca.sumsqr(om) + 1e-16)
            dq = ca.vertcat(ca.cos(th / 2), ca.sin(th / 2) / th * om)
            qw, qx, qy, qz = q[0], q[1], q[2], q[3]
            aw, ax, ay, az = dq[0], dq[1], dq[2], dq[3]
            qn = ca.vertcat(qw * aw - qx * ax - qy * ay - qz * az, qw * ax + qx * aw + qy * az - qz * ay,
                            qw * ay - qx * az + qy * aw + qz * ax, qw * az + qx * ay - qy * ax + qz * aw)
            qn = qn / ca.sqrt(ca.sumsqr(qn))
            return ca.vertcat(p + h * vo[:3], qn, vo, qr + h * vr)

        def terms(x, u):
            dp, dqr = x[0:3] - p_ref, x[13:20] - q_ref
            return ca.vertcat(ca.sqrt(ca.sumsqr(dp) + 1e-12), 1 - ca.dot(x[3:7], quat_ref) ** 2,
                              ca.sqrt(ca.sumsqr(dqr) + 1e-12), ca.sumsqr(x[7:10]), ca.sumsqr(x[10:13]), ca.sumsqr(u))

        cost, g_eq = 0, [X[:, 0] - x0]
        for t in range(horizon):
            cost += ca.dot(w, terms(X[:, t], U[:, t]))
            g_eq.append(X[:, t + 1] - f(X[:, t], U[:, t]))
        wt = ca.vertcat(w[0], w[1], 0, w[3], w[4], w[5])
        cost += tasks.TERMINAL_SCALE * ca.dot(wt, terms(X[:, horizon], U[:, horizon - 1]))
        z = ca.vertcat(ca.vec(X), ca.vec(U))
        par = ca.vertcat(ca.vec(J), phi, K, D, x0, w, p_ref, quat_ref, q_ref)
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-6,
                "ipopt.warm_start_init_point": "yes", "ipopt.sb": "yes"}
        self.solver = ca.nlpsol("mpc", "ipopt", {"x": z, "p": par, "f": cost, "g": ca.vertcat(*g_eq)}, opts)
        self.nx, self.params, self.body = nx, params, body
        lim = np.tile(robot.DQ_MAX, horizon)
        self.lbz = np.r_[np.full(nx * (horizon + 1), -np.inf), -lim]
        self.ubz = np.r_[np.full(nx * (horizon + 1), np.inf), lim]
        self.warm = None

    def solve(self, x: model.State, contacts, task):
        """(plan (H, 7), seconds)."""
        Kd, Dd = model.contact_gains(self.params, contacts.J, model.q_diag(self.params, self.body))
        x0 = np.r_[np.asarray(x.q_o), np.asarray(x.v_o), np.asarray(x.q_r)]
        par = np.r_[np.asarray(contacts.J).ravel(order="F"), np.asarray(contacts.phi), np.asarray(Kd), np.asarray(Dd),
                    x0, np.asarray(task.weights), np.asarray(task.p_ref), np.asarray(task.quat_ref), np.asarray(task.q_ref)]
        if self.warm is None:
            z0 = np.r_[np.tile(x0, self.H + 1), np.zeros(7 * self.H)]
        else:  # shift the previous solution by one step
            Xp = self.warm[: self.nx * (self.H + 1)].reshape(self.H + 1, self.nx)
            Up = self.warm[self.nx * (self.H + 1):].reshape(self.H, 7)
            z0 = np.r_[np.r_[x0[None], Xp[2:], Xp[-1:]].ravel(), np.r_[Up[1:], Up[-1:]].ravel()]
        t0 = time.perf_counter()
        sol = self.solver(x0=z0, p=par, lbx=self.lbz, ubx=self.ubz, lbg=0, ubg=0)
        dt = time.perf_counter() - t0
        self.warm = np.asarray(sol["x"]).ravel()
        plan = self.warm[self.nx * (self.H + 1):].reshape(self.H, 7)
        return plan, dt


class Recording:
    """The sliding preset's MPC as a policy for one plant, keeping the (state, contacts) it planned from."""

    def __init__(self, scene, task, seed):
        self.policy = loop.MPCPolicy(scene, presets.get("sliding", scene).mpc(scene), loop.stack([task]), [seed])
        self.states = []

    def __call__(self, k, qpos, qvel):
        self.states.append((model.State.from_mujoco(jnp.asarray(qpos[0]), jnp.asarray(qvel[0])), self.policy.query(qpos[0])))
        return self.policy(k, qpos, qvel)


class IpoptPolicy:
    """IPOPT in the loop: the first command of each solve; ``ms`` the solve times."""

    def __init__(self, ipopt, scene, task):
        self.ipopt, self.task, self.ms = ipopt, task, []
        self.query = MujocoContacts(scene)
        ipopt.warm = None

    def __call__(self, k, qpos, qvel):
        x = model.State.from_mujoco(jnp.asarray(qpos[0]), jnp.asarray(qvel[0]))
        plan, dt = self.ipopt.solve(x, self.query(qpos[0]), self.task)
        self.ms.append(1000 * dt)
        return np.where(np.isfinite(plan[:1]), plan[:1], 0.0)


def one_plant_run(scene, policy, task, seed, steps, until_done=True):
    plant = Plant(scene)
    plant.reset(scene.start_qpos(seed))
    return loop.run(scene, [plant], policy, loop.stack([task]), steps, until_done=until_done)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", type=int, default=60, help="states recorded per task")
    ap.add_argument("--loop-trials", type=int, default=3)
    ap.add_argument("--loop-steps", type=int, default=300)
    ap.add_argument("--json", default="benchmarks/out/ipopt.json")
    args = ap.parse_args()
    info = common.header()
    scene = build_scene("cube")
    params, body = model.Params.of(scene), model.Body.of(scene)
    sliding = presets.get("sliding", scene)
    problems = {"sliding z+90": sliding.task(scene, "z+90"), "flipping x+90": presets.get("reorient", scene).task(scene, "x+90")}
    exact = jax.jit(lambda task, x, c, plan: horizon_cost(params, body, task, x, c, plan))
    result, rows = {"machine": info, "problems": {}}, []
    for label, task in problems.items():
        recording = Recording(scene, task, 0)
        one_plant_run(scene, recording, task, 0, args.states, until_done=False)
        states = recording.states
        per = {}
        ipopt = IpoptMPC(scene, params, body)
        costs, times = [], []
        for x, c in tqdm(states, desc=f"ipopt {label}"):
            plan, dt = ipopt.solve(x, c, task)
            costs.append(float(exact(task, x, c, jnp.asarray(plan)))), times.append(1000 * dt)
        per["ipopt"] = {"cost": costs, "ms": times}
        variants = {"mppi": {}, "gradient": {}, "hybrid": {}, "gradient, 100 steps": {"optimizer": optimizers.gradient(100)},
                    "gradient, 8 starts x 40 steps": {"optimizer": optimizers.multistart(optimizers.gradient(40, optax.adam(0.1)), 8, 0.6)}}
        for name, kw in variants.items():
            mpc = sliding.mpc(scene, name.split(",")[0], horizon_contacts="frozen")  # the paper's frozen φ̃, as IPOPT
            if kw:
                mpc = dataclasses.replace(mpc, **kw)
            ps = mpc.init(jax.random.PRNGKey(0))
            mpc.plan(ps, *states[0], task)[0].block_until_ready()
            costs, times = [], []
            for x, c in tqdm(states, desc=f"{name} {label}"):
                t0 = time.perf_counter()
                u, ps, _ = mpc.plan(ps, x, c, task)
                u.block_until_ready()
                times.append(1000 * (time.perf_counter() - t0))
                costs.append(float(exact(task, x, c, ps.plan)))
            per[name] = {"cost": costs, "ms": times}
        ip_ms = np.median(per["ipopt"]["ms"])
        for name, r in per.items():
            ms = report.spread(r["ms"])
            rows.append((label, name, f"{ms['median']:.2f}", f"{ms['p90']:.2f}", f"{np.median(r['cost']):.3f}",
                         f"{np.mean(np.array(r['cost']) <= np.array(per['ipopt']['cost']) + 1e-9) * 100:.0f} %",
                         "1.0" if name == "ipopt" else f"{ip_ms / ms['median']:.1f}"))
        result["problems"][label] = per
    print(f"\nMPC solves on {args.states} recorded states per task (H = 6), same process; cost = cfjax's exact horizon cost")
    print(report.table(["problem", "solver", "median ms", "p90 ms", "median cost", "cost ≤ IPOPT's", "IPOPT ms / this"], rows))

    ipopt = IpoptMPC(scene, params, body)
    runs = []
    for seed in tqdm(range(args.loop_trials), desc="closed loop, IPOPT"):
        policy = IpoptPolicy(ipopt, scene, problems["sliding z+90"])
        o = one_plant_run(scene, policy, problems["sliding z+90"], seed, args.loop_steps).outcomes[0]
        runs.append(o | {"ms_median": float(np.median(policy.ms))})
    result["closed_loop_ipopt"] = runs
    print(f"\nclosed loop, sliding cube z+90, IPOPT in the loop, {args.loop_trials} trials of ≤ {args.loop_steps} steps:")
    print(report.table(["seed", "success", "strict", "steps", "solve ms median", "outcome"],
                       [(i, o["success"], o["success_strict"], o["steps"] or "-", f"{o['ms_median']:.1f}", o["reason"]) for i, o in enumerate(runs)]))
    report.write_json(args.json, result)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
