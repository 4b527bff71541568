"""The MPC as a controller for a real control loop: observations in, joint-velocity commands out.

Driving a robot with it::

    ctrl = Controller(build_scene("cube"), "sliding", target="z+90")   # compiles here, not in the loop
    while running:                                    # every ctrl.period (20 ms)
        obs = Observation(t=clock(), q=q, dq=dq,      # joint readings of this period
                          pose=latest_pose)           # (t_capture, position, quaternion) or None
        cmd = ctrl(obs)                               # ~3 ms on a laptop CPU
        robot.send_joint_velocity(cmd.u)              # hold it until the next period

Poses may come slower than the controller plans (a 40 Hz camera) and late (latency): give each its
capture time. The :class:`cfjax.observer.Observer` keeps an estimate of the object's state between
poses; a pose older than ``pose_timeout`` stops the robot (zero command) until a fresh one comes.

Bad input never reaches the planner. The command is zero, ``cmd.ok`` is False and ``cmd.reason``
names the problem, and the controller's memory (warm start, pose history, clock) is left as it was
for: a non-finite value, joint positions outside the FR3's limits, a time going backwards, a
quaternion whose norm is off by more than ``quat_tol``. A quaternion within ``quat_tol`` is
renormalised and counted in ``renormalised``. A failed optimisation also gives a zero command.
The command is always within the FR3's joint-velocity limits.
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import model, presets, robot
from cfjax.observer import Observer
from cfjax.queries import MujocoContacts
from cfjax.scene import Scene


@dataclasses.dataclass(frozen=True)
class Observation:
    """What the robot and the camera report.

    Attributes:
      t: time of the joint reading (s, any monotonic clock).
      q, dq: (7,) joint positions (rad) and velocities (rad/s).
      pose: the latest object pose, ``(t_capture, position (3,) m, quaternion (4,) w-x-y-z)``, or
        None when no new one came this period (the controller keeps the last).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    pose: tuple | None = None


@dataclasses.dataclass(frozen=True)
class Command:
    """u: (7,) joint velocities (rad/s), within the FR3's limits; ok: whether u came from a plan;
    reason: why not; cost: the plan's predicted cost; plan_ms: planning time including the
    contact query; pose_age: seconds since the pose used was captured."""

    u: np.ndarray
    ok: bool
    reason: str = ""
    cost: float = float("nan")
    plan_ms: float = 0.0
    pose_age: float = float("nan")


class Controller:
    """Contact-implicit MPC for a real loop. See the module docstring for how to drive it.

    Args:
      scene: the scene (object, tray, arm). task: ``"sliding"`` or ``"flipping"``.
      target: the task's target (a name in ``cfjax.tasks.TARGETS`` or a quaternion).
      optimizer: ``"hybrid"``, ``"mppi"`` or ``"gradient"``. seed: the sampler's PRNG seed.
      predictor, gain, velocity_gain, jump: the observer's (:class:`cfjax.observer.Observer`).
      pose_timeout: stop when the pose is older than this (s). quat_tol: the largest |‖q‖ − 1|
        renormalised rather than refused.
      planner: overrides of the preset's planner (``cfjax.presets.PlannerPreset`` fields).
    """

    def __init__(self, scene: Scene, task: str = "sliding", target=None, optimizer: str = "hybrid", seed: int = 0,
                 predictor: str = "mujoco", pose_timeout: float = 0.25, gain: float = 1.0, velocity_gain: float = 0.5,
                 jump=(0.03, 0.5), quat_tol: float = 0.05, **planner):
        self.scene, self.preset = scene, presets.get(task, scene.obj.name)
        self.mpc = self.preset.mpc(scene, optimizer, **planner)
        self.period = scene.period
        self.pose_timeout, self.quat_tol = pose_timeout, quat_tol
        self.observer = Observer(scene, self.mpc.params, self.mpc.body, predictor, gain, velocity_gain, jump)
        self.limit = np.asarray(self.mpc.limit)
        self._query = MujocoContacts(scene)
        self.renormalised = 0
        self.reset(target, seed)
        self._warm_up()

    def reset(self, target=None, seed: int = 0):
        """Start over (a new target, a fresh warm start); forgets the poses and the clock."""
        self.task = self.preset.task(self.scene, target)
        self._plan_state = self.mpc.init(jax.random.PRNGKey(seed))
        self._t = -np.inf
        self.observer.reset()

    @property
    def estimate(self) -> model.State | None:
        """The state the last plan started from (the observer's estimate), or None."""
        return self.observer.estimate

    def _warm_up(self):
        """Compile the planner now, so that the first call in the loop is as fast as the others."""
        qpos = self.scene.initial_qpos()
        x = model.State.from_mujoco(jnp.asarray(qpos), jnp.zeros(13))
        jax.block_until_ready(self.mpc.plan(self._plan_state, x, self._query(qpos), self.task))

    def __call__(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        try:
            q, dq, pose = self._check(obs)
        except ValueError as e:
            return Command(np.zeros(7), False, f"observation refused: {e}")
        self._t = obs.t
        pose_t = self.observer.pose_t
        latest = max([tp for tp in (pose_t, None if pose is None else pose[0]) if tp is not None], default=None)
        age = np.nan if latest is None else obs.t - latest
        if age > self.pose_timeout:
            self.observer.forget()  # start again from the next pose
            return Command(np.zeros(7), False, f"object pose is {age:.3f} s old (pose_timeout {self.pose_timeout} s)", pose_age=age)
        x = self.observer(obs.t, q, dq, pose)
        if x is None:
            return Command(np.zeros(7), False, "no object pose yet")
        age = obs.t - self.observer.pose_t
        contacts = self._query(np.asarray(x.qpos()))
        u, ps, info = self.mpc.plan(self._plan_state, x, contacts, self.task)
        u, ok, cost = np.asarray(u), bool(info["ok"]), float(info["cost"])
        ms = 1000 * (time.perf_counter() - t0)
        if not ok or not np.all(np.isfinite(u)):
            self.observer.remember(obs.t, x, contacts, np.zeros(7))
            return Command(np.zeros(7), False, "the optimizer failed (non-finite cost or plan)", cost, ms, age)
        self._plan_state = ps
        u = np.clip(u, -self.limit, self.limit)  # the robot's boundary: never a command past the limits
        self.observer.remember(obs.t, x, contacts, u)
        return Command(u, True, "", cost, ms, age)

    def _check(self, obs: Observation):
        """Validated (q, dq, pose); raises ValueError naming the bad value."""
        t = float(obs.t)
        if not np.isfinite(t):
            raise ValueError(f"time t = {t}")
        if t < self._t:
            raise ValueError(f"time went backwards: t = {t} after {self._t}")
        q, dq = np.asarray(obs.q, float), np.asarray(obs.dq, float)
        for name, a in (("q", q), ("dq", dq)):
            if a.shape != (7,) or not np.all(np.isfinite(a)):
                raise ValueError(f"joint {'positions' if name == 'q' else 'velocities'} {name} = {a.tolist()}")
        out = (q < robot.Q_MIN - 1e-3) | (q > robot.Q_MAX + 1e-3)
        if out.any():
            j = int(np.argmax(out))
            raise ValueError(f"joint {j + 1} at {q[j]:.4f} rad is outside [{robot.Q_MIN[j]}, {robot.Q_MAX[j]}]")
        if obs.pose is None:
            return q, dq, None
        tp, p, quat = float(obs.pose[0]), np.asarray(obs.pose[1], float), np.asarray(obs.pose[2], float)
        if not np.isfinite(tp) or p.shape != (3,) or quat.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(quat))):
            raise ValueError(f"object pose (t={tp}, position={p.tolist()}, quaternion={quat.tolist()})")
        if tp > t:
            raise ValueError(f"pose captured at {tp} s, after the joint reading at {t} s")
        n = np.linalg.norm(quat)
        if abs(n - 1.0) > self.quat_tol:
            raise ValueError(f"object quaternion {quat.tolist()} has norm {n:.4f} (tolerance {self.quat_tol})")
        if abs(n - 1.0) > 1e-9:
            self.renormalised += 1
        return q, dq, (tp, p, quat / n)
