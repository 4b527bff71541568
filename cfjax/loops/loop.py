"""The closed loop on the CPU: MuJoCo plants, a policy, the success bookkeeping, hooks.

:func:`run` is the one loop that every CPU trial goes through (``cfjax run``, the sweep's
``mujoco`` backend, the robustness study, the benchmarks). A batch of ``n`` plants advances
together; each control period the policy maps the plants' states to commands
(``policy(k, qpos (n, n_r + 7), qvel (n, n_r + 6)) -> u (n, n_r)``, n_r the robot's joints), the plants hold them for the scene's
period (clipped there, see :class:`cfjax.plant.Plant`), and each hook runs (``hook(plants)``:
a recorder, a logger). :class:`MPCPolicy` is the MPC as such a policy; the controller behind a
camera is another (``cfjax.robustness``).

By default the plants wait for each command. With ``realtime`` they do not, as a robot does not:
the plant runs on under the previous command while the policy computes, the new command takes
effect once the call is done (its measured wall time, rounded up to the plant's own steps), and
the next call starts at the first control period after that. A call longer than a period is
``late``: the control rate drops while it lasts.
"""

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import model
from cfjax.core.mpc import MPC
from cfjax.loops import devices
from cfjax.sim.plant import Plant
from cfjax.sim.queries import contact_query
from cfjax.sim.scene import Scene


def stack(trees):
    """One pytree of the (same-shaped) ``trees``, stacked along a new leading axis."""
    return jax.tree.map(lambda *x: np.stack(x), *trees)


@jax.jit
def _observe(tr, t, tasks, x):
    """The trackers after observing the batch ``x`` at step ``t``, and its running costs with a
    zero command (what is left to do)."""
    tr = jax.vmap(lambda task, tr, x: task.track(tr, t, x))(tasks, tr, x)
    return tr, jax.vmap(lambda task, x: task.running_cost(x, jnp.zeros_like(x.v_r), t))(tasks, x)


def trackers(tasks):
    """Fresh success trackers of a batch of ``tasks``, one per trial."""
    return jax.vmap(lambda task: task.tracker())(tasks)


def outcomes(tr) -> list[dict]:
    """Each trial's outcome from a batch of trackers (``cfjax.tasks``)."""
    tr = jax.device_get(tr)
    return [jax.tree.map(lambda a: a[i], tr).outcome() for i in range(len(jax.tree.leaves(tr)[0]))]


@dataclasses.dataclass
class Run:
    """What :func:`run` returns.

    Attributes:
      outcomes: one outcome dict per trial (its task's tracker's, ``cfjax.tasks``).
      cost: (k, n) the running cost with a zero command (what is left to do) at each observed step.
      policy_ms: (calls,) wall time of each policy call (ms), the first with its compilation.
      steps: control steps run. first_s: wall time of the first step (s); run_s: of the others.
      late: realtime: calls that took longer than a control period (also in each outcome).
      plan_device: the JAX device the plans ran on (:class:`MPCPolicy`), where it was one.
    """

    outcomes: list
    cost: np.ndarray
    policy_ms: np.ndarray
    steps: int
    first_s: float
    run_s: float
    late: int = 0
    plan_device: object = None


def run(scene: Scene, plants: list[Plant], policy, tasks, steps: int, hooks=(), until_done=True,
        realtime=False) -> Run:
    """Step ``plants`` under ``policy`` for at most ``steps`` control periods.

    ``tasks`` is a batch of tasks (``cfjax.tasks``, one per plant) for the success bookkeeping,
    which sees the true state before each step. With ``until_done`` (trials) a trial that is done
    (its tracker says so: succeeded or lost) gets zero commands and the loop ends when every trial is done; without,
    every step runs with the policy's commands (a long run with perturbations). ``realtime``: the
    plants do not wait for the policy (see the module docstring; one plant).
    """
    n = len(plants)
    if realtime and n != 1:
        raise ValueError(f"realtime runs one plant at a time (each trial plans alone), got {n}")
    tr = trackers(tasks)
    costs, ms, t_start, first_s = [], [], time.perf_counter(), 0.0
    dt = plants[0].model.opt.timestep
    per_period = round(scene.period / dt)
    held, pending, free_at, late = np.zeros((n, scene.robot.n)), None, 0, 0  # realtime: the command held, (substep, u) to come
    ran = 0
    for k in range(steps):
        qpos, qvel = np.stack([p.qpos for p in plants]), np.stack([p.qvel for p in plants])
        tr, c = _observe(tr, k, tasks, model.State.from_mujoco(jnp.asarray(qpos), jnp.asarray(qvel)))
        costs.append(np.asarray(c))
        done = np.asarray(tr.done) if until_done else np.zeros(n, bool)
        if done.all():
            break
        now = k * per_period
        if realtime and pending is not None and pending[0] <= now:  # a plan that landed on this period's start
            held, pending = pending[1], None
        if not realtime or now >= free_at:
            t0 = time.perf_counter()
            u = np.where(done[:, None], 0.0, np.asarray(policy(k, qpos, qvel)))
            ms.append(1000 * (time.perf_counter() - t0))
            if realtime:
                free_at = now + max(1, math.ceil(ms[-1] / 1000 / dt - 1e-9))
                pending, late = (free_at, u), late + (free_at - now > per_period)
            else:
                held = u
        if realtime and pending is not None and pending[0] < now + per_period:
            before = pending[0] - now  # substeps still under the previous command
            if before > 0:
                for p, u_i in zip(plants, held):
                    p.step(u_i, before * dt)
            held, pending = pending[1], None
            for p, u_i in zip(plants, held):
                p.step(u_i, (per_period - before) * dt)
        else:
            for p, u_i in zip(plants, held):
                p.step(u_i)
        for hook in hooks:
            hook(plants)
        ran += 1
        if k == 0:
            first_s = time.perf_counter() - t_start
    out = outcomes(tr)
    if realtime:
        out = [o | {"late": late} for o in out]
    return Run(out, np.array(costs), np.array(ms), ran, first_s, time.perf_counter() - t_start - first_s, late)


class MPCPolicy:
    """The MPC as a policy for a batch of trials: a MuJoCo contact query per plant, then one
    vmapped plan call for all, or the plan itself for one trial (on a CPU a vmap of one plans
    ~1.5× slower). ``tasks``: a batch of tasks; ``seeds``: the sampler's, one per trial.
    ``plan_device``: where the plans run (``cfjax.loops.devices``; ``auto``: the CPU for one
    trial, the accelerator for a batch); :attr:`device` is the one used."""

    def __init__(self, scene: Scene, mpc: MPC, tasks, seeds, plan_device: str = "auto"):
        self.device = devices.plan_device(plan_device, len(seeds))
        self.query = contact_query(scene)
        self.one = len(seeds) == 1
        with jax.default_device(self.device):
            keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
            if self.one:  # both compiled once per MPC, not per trial
                self.plan, self.state, self.tasks = mpc.plan, mpc.init(keys[0]), jax.tree.map(lambda a: a[0], tasks)
            else:
                self.plan, self.state, self.tasks = mpc.batched_plan, jax.vmap(mpc.init)(keys), tasks

    @property
    def plans(self):
        """(n, H, n_r) each trial's last plan (rad/s)."""
        return self.state.plan[None] if self.one else self.state.plan

    def _plan(self, k, qpos, qvel):
        k = np.int32(k)
        with jax.default_device(self.device):
            if self.one:
                u, state, info = self.plan(self.state, model.State.from_mujoco(qpos[0], qvel[0]), self.query(qpos[0]),
                                           self.tasks, k)
                return u[None], state, info
            x = model.State.from_mujoco(jnp.asarray(qpos), jnp.asarray(qvel))
            return self.plan(self.state, x, stack([self.query(q) for q in qpos]), self.tasks, k)

    def __call__(self, k, qpos, qvel):
        u, self.state, _ = self._plan(k, qpos, qvel)
        return u

    def warm_up(self, qpos, qvel):
        """Compile the plan on these states without keeping what it plans (before a realtime run)."""
        jax.block_until_ready(self._plan(0, qpos, qvel))


def start(scene: Scene, seeds) -> list[Plant]:
    """A MuJoCo plant per seed, each at the paper's start of its trial (``scene.start_qpos``)."""
    plants = [Plant(scene) for _ in seeds]
    for p, s in zip(plants, seeds):
        p.reset(scene.start_qpos(s))
    return plants


def run_trials(scene: Scene, mpc: MPC, tasks: list, seeds, steps: int, hooks=(), realtime=False,
               plan_device: str = "auto") -> Run:
    """Trials of the paper's protocol, one per (task, seed), from ``scene.start_qpos(seed)``:
    together (one batched plan a step), or with ``realtime`` one after another, each planning
    alone with its plan compiled first (see :func:`run`); ``plan_device``: see :class:`MPCPolicy`."""
    if realtime and len(seeds) > 1:
        runs = [run_trials(scene, mpc, [t], [s], steps, hooks, realtime, plan_device) for t, s in zip(tasks, seeds)]
        cost = np.full((max(len(r.cost) for r in runs), len(runs)), np.nan)
        for i, r in enumerate(runs):
            cost[: len(r.cost), i] = r.cost[:, 0]
        return Run([o for r in runs for o in r.outcomes], cost, np.concatenate([r.policy_ms for r in runs]),
                   max(r.steps for r in runs), runs[0].first_s, sum(r.first_s + r.run_s for r in runs) - runs[0].first_s,
                   sum(r.late for r in runs), runs[0].plan_device)
    plants = start(scene, seeds)
    batch = stack(tasks)
    policy = MPCPolicy(scene, mpc, batch, seeds, plan_device)
    if not realtime:
        return dataclasses.replace(run(scene, plants, policy, batch, steps, hooks), plan_device=policy.device)
    t0 = time.perf_counter()
    policy.warm_up(np.stack([p.qpos for p in plants]), np.stack([p.qvel for p in plants]))
    r = run(scene, plants, policy, batch, steps, hooks, realtime=True)
    return dataclasses.replace(r, policy_ms=np.r_[1000 * (time.perf_counter() - t0), r.policy_ms],  # the compiling call first
                               plan_device=policy.device)


@dataclasses.dataclass
class Trial:
    """One trial: its outcome (its task's tracker's fields, read as attributes: ``trial.success``,
    ``trial.reason``, ...), each plan's time (ms: the contact query and the plan, the first with
    its compilation) and the running cost with a zero command at each step."""

    outcome: dict
    plan_ms: list
    cost: list

    def __getattr__(self, key):
        if key == "outcome":  # not set yet (a copy being made)
            raise AttributeError(key)
        try:
            return self.outcome[key]
        except KeyError:
            raise AttributeError(f"a trial has no {key!r}; its outcome has {', '.join(self.outcome)}") from None

    def summary(self) -> dict:
        return self.outcome | {"plan_ms_median": float(np.median(self.plan_ms)) if self.plan_ms else None}


def run_trial(scene: Scene, task, mpc: MPC, seed: int = 0, steps: int = 500, hooks=(), realtime=False,
              plan_device: str = "auto") -> Trial:
    """One trial of ``steps`` control steps; it ends early once its task's tracker is done.
    ``hooks``: see :func:`run` (e.g. ``cfjax.render.Recorder``); ``realtime``: the plant does not
    wait for the plans (see :func:`run`); ``plan_device``: see :class:`MPCPolicy`."""
    r = run_trials(scene, mpc, [task], [seed], steps, hooks, realtime, plan_device)
    return Trial(r.outcomes[0], r.policy_ms.tolist(), r.cost[:, 0].tolist())


def simulate_model(scene: Scene, params: model.Params, body: model.Body, state: model.State, policy, steps: int):
    """The CF model as the simulator, contacts re-queried with MuJoCo at every step.

    ``policy(k, state) -> u`` (n_r,) gives step k's command. Returns the stacked states after each step.
    """
    query = contact_query(scene)
    step = jax.jit(model.step)
    traj = []
    for k in range(steps):
        u = jnp.asarray(policy(k, state), float)
        state = step(params, body, state, u, query(np.asarray(state.qpos())))
        traj.append(state)
    return jax.tree.map(lambda *x: jnp.stack(x), *traj)


def hold_arm(scene: Scene, tau: float = 0.1):
    """A policy for :func:`simulate_model` holding the arm at ``scene.q_ref`` (joint-velocity
    feedback, time constant ``tau`` s)."""
    return lambda k, state: (scene.q_ref - np.asarray(state.q_r)) / tau
