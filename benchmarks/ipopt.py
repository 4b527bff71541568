"""IPOPT (the paper's solver, through CasADi) against cfjax's optimizers on the same MPC problem.

    pip install -e '.[casadi]'
    python benchmarks/ipopt.py [--seeds 100,101,102] [--steps 100] [--loop-trials 3] [--json PATH]

The problem is the one the sliding preset solves every control step: the CF model (eqs. 3–9, the
default K/D built from the frozen J̃), horizon H = 6, the costs of eqs. (11)–(12), contacts frozen
at the current state, |u| within the preset's bound (``presets.SPEED_FRACTION`` of the FR3's
limits). CasADi transcribes it by multiple shooting (states and
commands as variables, the model step as equality constraints) with the smooth max of the
gradient planner (softplus, sharpness 1e4), and IPOPT solves it warm-started from the previous
solution shifted by one step, as the paper's code would. The states are every step of closed-loop
trials, one per seed: the cube sliding z+90 under the sliding preset, and flipping x+90 under the
reorienting preset (lift-off, flight and landing); every solver goes through each trial's states in
order, warm-started from its own last solution. Each solver's plan is scored with cfjax's exact
cost, divided by IPOPT's on the same state. The cfjax solvers: the default hybrid (the sliding
preset's), each of its parts alone, the hybrid from one start, each optimizer with its own
defaults, two earlier hybrids from one start (1 × 64 samples then 60 Adam steps at 0.1; 2 × 256
samples then 3 steps at 0.05) and ``optimizers.multistart`` of 40 Adam steps (rate 0.1) from 8
starts (the warm start and 7 perturbed by 0.6 rad/s). Then a few closed-loop
sliding trials are driven by IPOPT.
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

from cfjax.loops import loop
from cfjax.core import model, optimizers, report
from cfjax.tasks import reorient
from cfjax.core.mpc import GRADIENT_SMOOTHING, horizon_cost
from cfjax.sim.plant import Plant
from cfjax.sim.queries import MujocoContacts
from cfjax.sim.scene import build_scene


class IpoptMPC:
    """The MPC problem in CasADi/IPOPT, built once with the contacts and task as parameters."""

    def __init__(self, scene, params, body, limit, horizon=6, n_rows=32, max_iter=100):
        import casadi as ca

        self.ca, self.H, self.R = ca, horizon, n_rows
        h = params.h
        self.n_r = scene.robot.n
        Qd = np.asarray(model.q_diag(params, body, self.n_r))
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
        cost += reorient.TERMINAL_SCALE * ca.dot(wt, terms(X[:, horizon], U[:, horizon - 1]))
        z = ca.vertcat(ca.vec(X), ca.vec(U))
        par = ca.vertcat(ca.vec(J), phi, K, D, x0, w, p_ref, quat_ref, q_ref)
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-6,
                "ipopt.warm_start_init_point": "yes", "ipopt.sb": "yes"}
        self.solver = ca.nlpsol("mpc", "ipopt", {"x": z, "p": par, "f": cost, "g": ca.vertcat(*g_eq)}, opts)
        self.nx, self.params, self.body = nx, params, body
        lim = np.tile(np.asarray(limit), horizon)
        self.lbz = np.r_[np.full(nx * (horizon + 1), -np.inf), -lim]
        self.ubz = np.r_[np.full(nx * (horizon + 1), np.inf), lim]
        self.warm = None

    def solve(self, x: model.State, contacts, task):
        """(plan (H, 7), seconds)."""
        Kd, Dd = model.contact_gains(self.params, contacts.J, model.q_diag(self.params, self.body, self.n_r), contacts.n_d)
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
    """An MPC as the policy of one plant, keeping the (state, contacts) of every step it planned from."""

    def __init__(self, scene, mpc, task, seed):
        self.policy = loop.MPCPolicy(scene, mpc, loop.stack([task]), [seed])
        self.states = []

    def __call__(self, k, qpos, qvel):
        self.states.append((model.State.from_mujoco(jnp.asarray(qpos[0]), jnp.asarray(qvel[0])), self.policy.query(qpos[0])))
        return self.policy(k, qpos, qvel)


def record(scene, mpc, task, seeds, steps):
    """Per seed, the states of one closed-loop trial under ``mpc``: every step until it ends (both
    criteria met, or the object lost) or ``steps``."""
    trials = []
    for seed in seeds:
        recording = Recording(scene, mpc, task, seed)
        one_plant_run(scene, recording, task, seed, steps)
        trials.append(recording.states)
    return trials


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


def one_plant_run(scene, policy, task, seed, steps):
    """One trial of ``policy`` from ``scene.start_qpos(seed)``, until it ends or ``steps``."""
    plant = Plant(scene)
    plant.reset(scene.start_qpos(seed))
    return loop.run(scene, [plant], policy, loop.stack([task]), steps)


def solve_all(solve, trials):
    """``solve(warm, x, c) -> (warm, plan, ms)`` over each trial's states in order, warm-started
    within a trial (None at its start). Returns (plans, ms), one per state."""
    plans, ms = [], []
    for states in trials:
        warm = None
        for x, c in states:
            warm, plan, dt = solve(warm, x, c)
            plans.append(plan), ms.append(dt)
    return plans, ms


def ratios_table(label, per, first):
    """Rows of (problem, solver, median ms, cost / IPOPT's: median, mean, p90, first states' median, speed-up)."""
    ip_cost, ip_ms = np.array(per["ipopt"]["cost"]), np.median(per["ipopt"]["ms"])
    rows = []
    for name, r in per.items():
        ratio = np.array(r["cost"]) / ip_cost
        ms = float(np.median(r["ms"]))
        rows.append((label, name, f"{ms:.2f}", f"{np.median(ratio):.3f}", f"{ratio.mean():.3f}", f"{np.quantile(ratio, 0.9):.3f}",
                     f"{np.median(ratio[first]):.3f}", "1.0" if name == "ipopt" else f"{ip_ms / ms:.0f}"))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="100,101,102", help="the trials the states are recorded from (settings were chosen on 0,1,2)")
    ap.add_argument("--steps", type=int, default=100, help="most states recorded per trial")
    ap.add_argument("--loop-trials", type=int, default=3)
    ap.add_argument("--loop-steps", type=int, default=300)
    ap.add_argument("--json", default="benchmarks/out/ipopt.json")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    info = common.header()
    scene = build_scene("cube")
    params, body = model.Params.of(scene), model.Body.of(scene)
    sliding, flipping = reorient.get("sliding", scene), reorient.get("reorient", scene)
    problems = {"sliding z+90": (sliding.task(scene, "z+90"), sliding.mpc(scene)),
                "flipping x+90": (flipping.task(scene, "x+90"), flipping.mpc(scene))}
    exact = jax.jit(lambda task, x, c, plan: horizon_cost(params, body, task, x, c, plan))
    frozen = sliding.mpc(scene, horizon_contacts="frozen")  # the paper's frozen φ̃, as IPOPT's
    o, adam = optimizers, optax.adam
    variants = {
        "mppi, 2 x 256 (its defaults)": o.mppi(),
        f"mppi, 1 x {o.HYBRID_SAMPLES} (the hybrid's sampler)": o.mppi(o.HYBRID_SAMPLES, n_iters=1),
        "gradient, 10 steps at 0.05 (its defaults)": o.gradient(),
        f"gradient, {o.REFINER_STEPS} steps at {o.REFINER_RATE} (the hybrid's refiner, one start)": o.gradient(o.REFINER_STEPS, adam(o.REFINER_RATE)),
        f"hybrid (default): 1 x {o.HYBRID_SAMPLES}, then {o.REFINER_STEPS} steps from {o.HYBRID_STARTS} starts": None,
        f"hybrid from one start: 1 x {o.HYBRID_SAMPLES}, then {o.REFINER_STEPS} steps": o.hybrid(n_starts=1),
        "hybrid, 1 x 64, then 60 steps at 0.1 (one start)": o.hybrid(o.mppi(64, n_iters=1), o.gradient(60, adam(0.1)), n_starts=1),
        "hybrid before: 2 x 256, then 3 steps at 0.05": o.hybrid(o.mppi(), o.gradient(3), n_starts=1),
        "multistart, 8 x 40 steps at 0.1": o.multistart(o.gradient(40, adam(0.1)), 8, 0.6),
    }
    result, rows = {"machine": info, "seeds": seeds, "problems": {}}, []
    for label, (task, recorder) in problems.items():
        trials = record(scene, recorder, task, seeds, args.steps)
        tqdm.write(f"{label}: {sum(map(len, trials))} states from trials of {[len(t) for t in trials]} steps")
        first = np.concatenate([np.arange(len(t)) < 20 for t in trials])
        score = lambda plans: [float(exact(task, x, c, jnp.asarray(p))) for (x, c), p in zip((s for t in trials for s in t), plans)]
        ipopt = IpoptMPC(scene, params, body, frozen.limit)

        def ipopt_solve(warm, x, c):
            ipopt.warm = warm
            plan, dt = ipopt.solve(x, c, task)
            return ipopt.warm, plan, 1000 * dt

        plans, ms = solve_all(ipopt_solve, tqdm(trials, desc=f"ipopt {label}"))
        per = {"ipopt": {"cost": score(plans), "ms": ms}}
        for name, opt in variants.items():
            mpc = frozen if opt is None else dataclasses.replace(frozen, optimizer=opt)
            mpc.plan(mpc.init(jax.random.PRNGKey(0)), *trials[0][0], task)[0].block_until_ready()

            def solve(warm, x, c):
                ps = mpc.init(jax.random.PRNGKey(0)) if warm is None else warm
                t0 = time.perf_counter()
                u, ps, _ = mpc.plan(ps, x, c, task)
                u.block_until_ready()
                return ps, ps.plan, 1000 * (time.perf_counter() - t0)

            plans, ms = solve_all(solve, tqdm(trials, desc=f"{name} {label}"))
            per[name] = {"cost": score(plans), "ms": ms}
        rows += ratios_table(label, per, first)
        result["problems"][label] = per | {"trial_lengths": [len(t) for t in trials]}
    print(f"\nMPC solves (H = 6, contacts frozen) on every state of closed-loop trials, seeds {args.seeds}, same process;"
          " cost = cfjax's exact horizon cost, divided by IPOPT's on the same state")
    print(report.table(["problem", "solver", "median ms", "cost/IPOPT median", "mean", "p90", "first 20 steps: median",
                        "IPOPT ms / this"], rows))

    ipopt = IpoptMPC(scene, params, body, frozen.limit)
    runs = []
    for seed in tqdm(range(args.loop_trials), desc="closed loop, IPOPT"):
        policy = IpoptPolicy(ipopt, scene, problems["sliding z+90"][0])
        out = one_plant_run(scene, policy, problems["sliding z+90"][0], seed, args.loop_steps).outcomes[0]
        runs.append(out | {"ms_median": float(np.median(policy.ms))})
    result["closed_loop_ipopt"] = runs
    print(f"\nclosed loop, sliding cube z+90, IPOPT in the loop, {args.loop_trials} trials of ≤ {args.loop_steps} steps:")
    print(report.table(["seed", "success", "strict", "steps", "solve ms median", "outcome"],
                       [(i, o["success"], o["success_strict"], o["steps"] or "-", f"{o['ms_median']:.1f}", o["reason"]) for i, o in enumerate(runs)]))
    report.write_json(args.json, result)
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
