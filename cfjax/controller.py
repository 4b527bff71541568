"""The MPC as a controller for a real control loop: observations in, joint-velocity commands out.

Driving a robot with it::

    ctrl = Controller(build_scene("cube"), "sliding", target="z+90")   # compiles here, not in the loop
    while running:                                    # at the planning rate, 1 / ctrl.period (50 Hz)
        obs = Observation(t=clock(), q=q, dq=dq,      # joint readings of this period
                          pose=latest_pose)           # (t_capture, position, quaternion) or None
        cmd = ctrl(obs)                               # ~3 ms on a laptop CPU
        robot.send_joint_velocity(cmd.u)              # hold it until the next period

Poses may come slower than the controller plans (a 40 Hz camera) and late (latency): give each its
capture time. The controller keeps an estimate of the object's state and, every period, steps it
with the command it sent through a predictor (what the tray does to the object between poses,
velocity included): MuJoCo's physics of the scene (``predictor="mujoco"``, the default: the
camera's latency is replayed with the simulator's accuracy, ~0.14 ms a period) or the CF model
(``"cf"``: the planner's own model, but its 40–60 ms predictions of the duck are off by ~3°,
which the velocity estimate then amplifies). A new pose corrects the estimate where it was at the
pose's capture time: the position and orientation by ``gain`` of the difference, the velocity by
``velocity_gain`` of the difference per second since the last pose; the correction is carried
forward to now. A pose older than ``pose_timeout`` stops the robot (zero command) until a fresh
one comes.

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

from cfjax import checks, model, robot, tasks
from cfjax.contacts import MujocoContacts
from cfjax.mpc import make_mpc
from cfjax.rotations import axis_angle, quat_angle, quat_conj, quat_mul, quat_to_mat
from cfjax.scene import Scene
from cfjax.sim import Plant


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
      predictor: ``"mujoco"`` or ``"cf"``, the model that steps the estimate between poses.
      pose_timeout: stop when the pose is older than this (s). gain, velocity_gain: the observer's
        corrections (see above; 1 trusts the camera fully). jump: (m, rad) a pose further than this
        from the estimate restarts the estimate there at rest (a knock, or the tracker
        re-acquiring). quat_tol: the largest |‖q‖ − 1| renormalised rather than refused.
      mpc_options: passed to :func:`cfjax.mpc.make_mpc` (horizon, optimizer settings, ...).
    """

    def __init__(self, scene: Scene, task: str = "sliding", target=None, optimizer: str = "hybrid", seed: int = 0,
                 predictor: str = "mujoco", pose_timeout: float = 0.25, gain: float = 1.0, velocity_gain: float = 0.5,
                 jump=(0.03, 0.5), quat_tol: float = 0.05, **mpc_options):
        self.scene, self.task_name = scene, task
        self.mpc = make_mpc(scene, task, optimizer, **mpc_options)
        self.period = self.mpc.params.h
        self.pose_timeout, self.gain, self.velocity_gain, self.quat_tol = pose_timeout, gain, velocity_gain, quat_tol
        self.jump = jump
        self.predictor = checks.one_of("predictor", predictor, ("mujoco", "cf"))
        self._cf_step = jax.jit(model.step)
        self._sim = Plant(scene)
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
        self._pose_t = None  # capture time of the last pose used
        self._buf = []  # (t, State estimate, contacts there, command sent) of the last calls

    @property
    def estimate(self) -> model.State | None:
        """The state the last plan started from (the observer's estimate), or None."""
        return self._buf[-1][1] if self._buf else None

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
        latest = max([tp for tp in (self._pose_t, None if pose is None else pose[0]) if tp is not None], default=None)
        age = np.nan if latest is None else obs.t - latest
        if age > self.pose_timeout:
            self._buf = []  # start again from the next pose
            return Command(np.zeros(7), False, f"object pose is {age:.3f} s old (pose_timeout {self.pose_timeout} s)", pose_age=age)
        x = self._observe(obs.t, q, dq, pose)
        if x is None:
            return Command(np.zeros(7), False, "no object pose yet")
        age = obs.t - self._pose_t
        contacts = self._query(np.asarray(x.qpos()))
        u, ps, info = self.mpc.plan(self._plan_state, x, contacts, self.task)
        u, ok, cost = np.asarray(u), bool(info["ok"]), float(info["cost"])
        ms = 1000 * (time.perf_counter() - t0)
        if not ok or not np.all(np.isfinite(u)):
            self._remember(obs.t, x, contacts, np.zeros(7))
            return Command(np.zeros(7), False, "the optimizer failed (non-finite cost or plan)", cost, ms, age)
        self._plan_state = ps
        u = np.clip(u, -self.limit, self.limit)
        self._remember(obs.t, x, contacts, u)
        return Command(u, True, "", cost, ms, age)

    def _remember(self, t, x, contacts, u):
        self._buf = (self._buf + [(t, x, contacts, u)])[-10:]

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

    def _observe(self, t, q, dq, pose) -> model.State | None:
        """The state estimate at time ``t``.

        The estimates of the last calls are kept with the contacts and commands of those calls.
        The newest is stepped through the predictor to ``t``; a new pose corrects the estimate of
        the call nearest its capture time (position and orientation by ``gain`` of the difference,
        velocity by ``velocity_gain`` of it per second since the previous pose), and the predictor
        replays the commands sent since then.
        """
        new = pose is not None and (self._pose_t is None or pose[0] > self._pose_t)
        if not self._buf or not 0.0 < t - self._buf[-1][0] < 5 * self.period:  # (re)start from a pose
            self._buf = []
            if not new:
                return None
            self._pose_t = pose[0]
            return model.State(q_o=jnp.asarray(np.r_[pose[1], pose[2]]), v_o=jnp.zeros(6), q_r=jnp.asarray(q), v_r=jnp.asarray(dq))
        if not new:
            return self._replay(len(self._buf) - 1, self._buf[-1][1], t, q, dq)
        if self._jumped(pose):  # knocked or re-acquired: a new start, not a correction
            self._buf = []
            return self._observe(t, q, dq, pose)
        tp = pose[0]
        i = min(range(len(self._buf) + 1), key=lambda j: abs((self._buf[j][0] if j < len(self._buf) else t) - tp))
        if i == len(self._buf):  # captured now: correct the prediction for now
            x = self._correct(self._replay(i - 1, self._buf[-1][1], t, q, dq), pose)
        else:  # captured earlier: correct the estimate then, and replay the commands since
            self._buf[i] = (self._buf[i][0], self._correct(self._buf[i][1], pose), *self._buf[i][2:])
            x = self._replay(i, self._buf[i][1], t, q, dq)
        self._pose_t = tp
        return x

    def _jumped(self, pose) -> bool:
        """Whether ``pose`` is further than ``jump`` (m, rad) from the estimate at its capture time."""
        tp, p_m, q_m = pose
        x = min(self._buf, key=lambda e: abs(e[0] - tp))[1]
        angle = float(quat_angle(jnp.asarray(q_m), x.q_o[3:]))
        return bool(np.linalg.norm(p_m - np.asarray(x.q_o[:3])) > self.jump[0] or angle > self.jump[1])

    def _correct(self, x: model.State, pose) -> model.State:
        tp, p_m, q_m = pose
        e_p = p_m - np.asarray(x.q_o[:3])
        dq = np.asarray(quat_mul(jnp.asarray(q_m), quat_conj(x.q_o[3:])))
        e_r = 2 * np.sign(dq[0] or 1.0) * dq[1:]  # world-frame rotation vector (small angles)
        quat = quat_mul(axis_angle(e_r + 1e-12, self.gain * np.linalg.norm(e_r)), x.q_o[3:])
        R = np.asarray(quat_to_mat(quat))
        dv = self.velocity_gain * np.r_[e_p, R.T @ e_r] / max(tp - self._pose_t, self.period)
        return x.replace(q_o=jnp.concatenate([x.q_o[:3] + self.gain * e_p, quat / jnp.linalg.norm(quat)]), v_o=x.v_o + dv)

    def _predict(self, x: model.State, u, contacts) -> model.State:
        """``x`` one period later under command ``u``."""
        if self.predictor == "cf":
            return self._cf_step(self.mpc.params, self.mpc.body, x, jnp.asarray(u), contacts)
        self._sim.reset(np.asarray(x.qpos()), np.asarray(x.qvel()))
        self._sim.step(u, self.period)
        return jax.tree.map(jnp.asarray, self._sim.state())  # JAX's dtypes, so the planner never recompiles

    def _replay(self, k, x, t, q, dq) -> model.State:
        """Step estimate ``x`` of call ``k`` to time ``t`` with the commands sent since, refreshing
        the kept estimates on the way; the joints are those read at each call (``q``, ``dq`` now)."""
        for j in range(k, len(self._buf)):
            t_j, _, c_j, u_j = self._buf[j]
            last = j + 1 == len(self._buf)
            t_next = t if last else self._buf[j + 1][0]
            for _ in range(max(1, round((t_next - t_j) / self.period))):
                x = self._predict(x, u_j, c_j)
            if last:
                x = x.replace(q_r=jnp.asarray(q), v_r=jnp.asarray(dq))
            else:
                x = x.replace(q_r=self._buf[j + 1][1].q_r, v_r=self._buf[j + 1][1].v_r)
                self._buf[j + 1] = (t_next, x, *self._buf[j + 1][2:])
        return x
