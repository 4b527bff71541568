"""Closed-loop trials: MuJoCo as the plant, the MPC in the loop, the paper's success criterion."""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import model
from cfjax.contacts import MujocoContacts
from cfjax.mpc import MPC
from cfjax.rotations import axis_angle, quat_angle, quat_mul
from cfjax.scene import Scene
from cfjax.sim import Plant
from cfjax.tasks import Task

#: The paper's criterion: c_pos ≤ 0.1 and c_quat ≤ 0.05 for 15 consecutive steps.
PAPER = (0.1, 0.05)
#: A stricter one: ≤ 2 cm and ≤ 10°.
STRICT_POS, STRICT_DEG = 0.02, 10.0
HOLD_STEPS = 15


@dataclasses.dataclass
class Trial:
    """One trial's outcome. Errors are over the first 15 successful steps (Table I's columns)."""

    success: bool
    success_strict: bool
    steps: int | None  # control steps until the success window completed
    steps_strict: int | None
    pos_err: float | None  # mean ‖p_o − p_ref‖ over the window (m)
    quat_err: float | None  # mean 1 − (q·q_ref)² over the window
    pos_err_std: float | None
    quat_err_std: float | None
    reason: str
    plan_ms: list
    cost: list  # to-goal cost (eq. 11 without the command term) per step

    def summary(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("plan_ms"), d.pop("cost")
        d["plan_ms_median"] = float(np.median(self.plan_ms)) if self.plan_ms else None
        return d


def initial_qpos(scene: Scene, rng: np.random.Generator, pos_noise=0.01, yaw_noise_deg=5.0) -> np.ndarray:
    """The paper's start with small random noise on the object's position (x, y) and yaw."""
    p = scene.p_ref + np.r_[rng.uniform(-pos_noise, pos_noise, 2), 0.0]
    yaw = np.deg2rad(rng.uniform(-yaw_noise_deg, yaw_noise_deg))
    quat = np.asarray(quat_mul(axis_angle([0, 0, 1.0], yaw), jnp.asarray(scene.q_up)))
    return scene.initial_qpos(p=p, quat=quat)


def run_trial(scene: Scene, task: Task, mpc: MPC, seed: int = 0, steps: int = 500, record=None) -> Trial:
    """Run one trial of ``steps`` control steps of length ``mpc.params.h``.

    ``record``, if given, is called as ``record(plant)`` after every step (for videos).
    """
    rng = np.random.default_rng(seed)
    plant, query = Plant(scene), MujocoContacts(scene)
    plant.reset(initial_qpos(scene, rng))
    ps = mpc.init(jax.random.PRNGKey(seed))
    h = mpc.params.h
    run, run_strict = 0, 0
    window, hit, hit_strict = [], None, None
    plan_ms, costs, reason = [], [], "timeout"
    to_goal = jax.jit(lambda x: (task.to_goal(x), task.running_cost(x, jnp.zeros(7))))
    for t in range(steps):
        qpos, qvel = plant.qpos, plant.qvel
        if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
            reason = ("success, then " if hit is not None else "") + f"non-finite plant state at step {t}"
            break
        x = model.State.from_mujoco(jnp.asarray(qpos), jnp.asarray(qvel))
        (c_pos, c_quat), c = to_goal(x)
        c_pos, c_quat = float(c_pos), float(c_quat)
        costs.append(float(c))
        if qpos[9] < scene.tray_top - 0.1:
            reason = ("success, then " if hit is not None else "") + f"fell off the tray at step {t}"
            break
        # success bookkeeping (on the state before acting)
        ok = c_pos <= PAPER[0] and c_quat <= PAPER[1]
        run = run + 1 if ok else 0
        if ok and hit is None:
            window.append((c_pos, c_quat))
            window = window[-HOLD_STEPS:]
        if run == HOLD_STEPS and hit is None:
            hit = t
        angle = np.rad2deg(float(quat_angle(x.q_o[3:], task.quat_ref)))
        run_strict = run_strict + 1 if (c_pos <= STRICT_POS and angle <= STRICT_DEG) else 0
        if run_strict == HOLD_STEPS and hit_strict is None:
            hit_strict = t
        if hit is not None and hit_strict is not None:
            reason = "success"
            break
        t0 = time.perf_counter()
        contacts = query(qpos)
        u, ps, info = mpc.plan(ps, x, contacts, task)
        u = np.asarray(u)
        plan_ms.append(1000 * (time.perf_counter() - t0))
        plant.step(u, h)
        if record is not None:
            record(plant)
    if hit is not None and reason == "timeout":
        reason = "success (paper criterion only)"
    win = np.array(window) if hit is not None else None
    return Trial(
        success=hit is not None, success_strict=hit_strict is not None,
        steps=None if hit is None else hit + 1, steps_strict=None if hit_strict is None else hit_strict + 1,
        pos_err=None if win is None else float(win[:, 0].mean()), quat_err=None if win is None else float(win[:, 1].mean()),
        pos_err_std=None if win is None else float(win[:, 0].std()), quat_err_std=None if win is None else float(win[:, 1].std()),
        reason=reason, plan_ms=plan_ms, cost=costs,
    )


def simulate_model(scene: Scene, params: model.Params, body: model.Body, state: model.State, policy, steps: int):
    """The CF model as a simulator, contacts re-queried with MuJoCo at every step.

    ``policy(k, state) -> u`` (7,) gives step k's command. Returns the stacked states after each step.
    """
    query = MujocoContacts(scene)
    step = jax.jit(model.step)
    traj = []
    for k in range(steps):
        u = jnp.asarray(policy(k, state), float)
        state = step(params, body, state, u, query(np.asarray(state.qpos())))
        traj.append(state)
    return jax.tree.map(lambda *x: jnp.stack(x), *traj)


def hold_arm(scene: Scene, tau: float = 0.1):
    """A policy holding the arm at ``scene.q_ref`` (joint-velocity feedback, time constant ``tau`` s)."""
    return lambda k, state: (scene.q_ref - np.asarray(state.q_r)) / tau
