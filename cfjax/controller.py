"""The MPC as a controller for a real control loop: observations in, joint-velocity commands out.

Driving a robot with it::

    ctrl = Controller(build_scene("cube"), "sliding", target="z+90")   # compiles here, not in the loop
    while running:                                    # at the planning rate, 1 / ctrl.period (50 Hz)
        obs = Observation(t=clock(), q=q, dq=dq,      # joint readings of this period
                          pose=latest_pose)           # (t_capture, position, quaternion) or None
        cmd = ctrl(obs)                               # ~3 ms on a laptop CPU
        robot.send_joint_velocity(cmd.u)              # hold it until the next period

Poses may come slower than the controller plans (a 40 Hz camera) and late (latency): give each its
capture time. Between poses the controller extrapolates the object from the last pose at the
velocity it estimated from the last two poses (finite differences), up to ``max_extrapolation``
seconds; a pose older than ``pose_timeout`` stops the robot (zero command) until a fresh one comes.

Bad input never reaches the planner. The command is zero, ``cmd.ok`` is False and ``cmd.reason``
names the problem, and the controller's memory (warm start, pose history, clock) is left as it was
for: a non-finite value, joint positions outside the FR3's limits, a time going backwards, a
quaternion whose norm is off by more than ``quat_tol``. A quaternion within ``quat_tol`` is
renormalised and counted in ``renormalised``. A failed optimisation also gives a zero command.
"""

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import model, robot, tasks
from cfjax.contacts import MujocoContacts
from cfjax.mpc import make_mpc
from cfjax.rotations import quat_conj, quat_integrate, quat_mul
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
      pose_timeout: stop when the pose is older than this (s). max_extrapolation: extrapolate a
        pose at most this far (s). quat_tol: the largest |‖q‖ − 1| renormalised rather than refused.
      mpc_options: passed to :func:`cfjax.mpc.make_mpc` (horizon, optimizer settings, ...).
    """

    def __init__(self, scene: Scene, task: str = "sliding", target=None, optimizer: str = "hybrid", seed: int = 0,
                 pose_timeout: float = 0.25, max_extrapolation: float = 0.1, quat_tol: float = 0.05, **mpc_options):
        self.scene, self.task_name = scene, task
        self.mpc = make_mpc(scene, task, optimizer, **mpc_options)
        self.period = self.mpc.params.h
        self.pose_timeout, self.max_extrapolation, self.quat_tol = pose_timeout, max_extrapolation, quat_tol
        self.limit = np.asarray(self.mpc.limit)
        self._query = MujocoContacts(scene)
        self.renormalised = 0
        self.reset(target, seed)
        self._warm_up()

    def reset(self, target=None, seed: int = 0):
        """Start over (a new target, a fresh warm start); forgets the poses and the clock."""
        self.task = tasks.by_name(self.task_name, self.scene, target)
        self._plan_state = self.mpc.init(jax.random.PRNGKey(seed))
        self._t = -np.inf
        self._poses = []  # the last two (t, p, quat)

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
        if pose is not None and (not self._poses or pose[0] > self._poses[-1][0]):
            self._poses = (self._poses + [pose])[-2:]
        self._t = obs.t
        if not self._poses:
            return Command(np.zeros(7), False, "no object pose yet")
        age = obs.t - self._poses[-1][0]
        if age > self.pose_timeout:
            return Command(np.zeros(7), False, f"object pose is {age:.3f} s old (pose_timeout {self.pose_timeout} s)", pose_age=age)
        p, quat, v = self._estimate(min(max(age, 0.0), self.max_extrapolation))
        x = model.State(q_o=jnp.asarray(np.r_[p, quat]), v_o=jnp.asarray(v), q_r=jnp.asarray(q), v_r=jnp.asarray(dq))
        contacts = self._query(np.r_[q, p, quat])
        u, ps, info = self.mpc.plan(self._plan_state, x, contacts, self.task)
        u, ok, cost = np.asarray(u), bool(info["ok"]), float(info["cost"])
        ms = 1000 * (time.perf_counter() - t0)
        if not ok or not np.all(np.isfinite(u)):
            return Command(np.zeros(7), False, "the optimizer failed (non-finite cost or plan)", cost, ms, age)
        self._plan_state = ps
        return Command(np.clip(u, -self.limit, self.limit), True, "", cost, ms, age)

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

    def _estimate(self, dt):
        """The object's pose extrapolated ``dt`` s past the last pose, and its velocity (6,) (linear
        world, angular body) by finite differences of the last two poses (zero with one pose)."""
        t1, p1, q1 = self._poses[-1]
        if len(self._poses) < 2:
            return p1, q1, np.zeros(6)
        t0, p0, q0 = self._poses[0]
        dq = np.asarray(quat_mul(quat_conj(jnp.asarray(q0)), jnp.asarray(q1)))
        dq = dq if dq[0] >= 0 else -dq
        w = 2 * dq[1:] / (t1 - t0)  # body-frame angular velocity (small rotations)
        v = (p1 - p0) / (t1 - t0)
        quat = np.asarray(quat_integrate(jnp.asarray(q1), jnp.asarray(w), dt))
        return p1 + v * dt, quat, np.r_[v, w]
