"""The controller's observer: an estimate of the object's state between late, slow poses.

Every period the estimate is stepped with the command that was sent through a predictor (what the
tray does to the object between poses, velocity included): MuJoCo's physics of the scene
(``"mujoco"``: the camera's latency is replayed with the simulator's accuracy, ~0.14 ms a period)
or the CF model (``"cf"``: the planner's own model, but its 40–60 ms predictions of the duck are
off by ~3°, which the velocity estimate then amplifies). A new pose corrects the estimate where it
was at the pose's capture time: the position and orientation by ``gain`` of the difference, the
velocity by ``velocity_gain`` of the difference per second since the last pose; the correction is
carried forward to now by replaying the commands sent since. A pose further than ``jump`` from the
estimate restarts it there at rest (a knock, or the tracker re-acquiring).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cfjax.core import checks, model
from cfjax.sim.plant import Plant
from cfjax.sim.scene import Scene

PREDICTORS = ("mujoco", "cf")
#: Estimates (and the contact frames and commands of their calls) kept for replaying late poses.
HISTORY = 10


class Observer:
    """The object's state estimate, from joint readings every period and poses when they come.

    Args:
      scene: the scene. params, body: the CF model, and ``contacts(frames) -> Contacts`` of a
        call's contact frames (``MujocoContacts.from_frames``), for ``predictor="cf"``.
      predictor: ``"mujoco"`` or ``"cf"`` (see the module docstring). gain, velocity_gain: the
        corrections (1 trusts the camera fully). jump: (m, rad) see the module docstring.
    """

    def __init__(self, scene: Scene, params: model.Params, body: model.Body, contacts, predictor="mujoco", gain=1.0,
                 velocity_gain=0.5, jump=(0.03, 0.5)):
        self.predictor = checks.one_of("predictor", predictor, PREDICTORS)
        gain, velocity_gain = checks.positive("gain", gain), float(checks.finite("velocity_gain", velocity_gain, ()))
        if gain > 1 or not 0 <= velocity_gain <= 1:
            raise checks.InvalidInput(f"gain must be in (0, 1] and velocity_gain in [0, 1], got {gain} and {velocity_gain}")
        jump = checks.finite("jump", jump, (2,))
        if np.any(jump <= 0):
            raise checks.InvalidInput(f"jump must be two distances > 0 (m, rad), got {jump.tolist()}")
        self.params, self.body, self.period = params, body, scene.period
        self.gain, self.velocity_gain, self.jump = gain, velocity_gain, tuple(jump)
        self._cf_step = jax.jit(lambda p, b, x, u, frames: model.step(p, b, x, u, contacts(frames)))
        self._sim = Plant(scene, torques=False)
        self.reset()

    def reset(self):
        """Forget every pose and estimate."""
        self.pose_t = None  # capture time of the last pose used
        self._buf = []  # (t, State estimate, contact frames there, command sent) of the last calls

    def forget(self):
        """Drop the estimates (the next pose starts afresh) but keep the pose clock."""
        self._buf = []

    @property
    def estimate(self) -> model.State | None:
        """The latest estimate, or None."""
        return self._buf[-1][1] if self._buf else None

    def remember(self, t, x, frames, u):
        """Keep the estimate ``x`` of time ``t``, the contact frames there and the command ``u`` sent."""
        self._buf = (self._buf + [(t, x, frames, u)])[-HISTORY:]

    def __call__(self, t, q, dq, pose) -> model.State | None:
        """The state estimate at time ``t``.

        The estimates of the last calls are kept with the contact frames and commands of those calls.
        The newest is stepped through the predictor to ``t`` (not at all for a repeated time; over
        every period of a gap, with the command that was held); a new pose corrects the estimate of
        the call nearest its capture time (position and orientation by ``gain`` of the difference,
        velocity by ``velocity_gain`` of it per second since the previous pose), and the predictor
        replays the commands sent since then.
        """
        new = pose is not None and (self.pose_t is None or pose[0] > self.pose_t)
        if not self._buf:  # (re)start from a pose
            if not new:
                return None
            self.pose_t = pose[0]
            return model.State(q_o=np.concatenate([pose[1], pose[2]]), v_o=np.zeros(6), q_r=np.asarray(q, float), v_r=np.asarray(dq, float))
        if not new:
            return self._replay(len(self._buf) - 1, self._buf[-1][1], t, q, dq)
        if self._jumped(pose):  # knocked or re-acquired: a new start, not a correction
            self._buf = []
            return self(t, q, dq, pose)
        tp = pose[0]
        i = min(range(len(self._buf) + 1), key=lambda j: abs((self._buf[j][0] if j < len(self._buf) else t) - tp))
        if i == len(self._buf):  # captured now: correct the prediction for now
            x = self._correct(self._replay(i - 1, self._buf[-1][1], t, q, dq), pose)
        else:  # captured earlier: correct the estimate then, and replay the commands since
            self._buf[i] = (self._buf[i][0], self._correct(self._buf[i][1], pose), *self._buf[i][2:])
            x = self._replay(i, self._buf[i][1], t, q, dq)
        self.pose_t = tp
        return x

    def _jumped(self, pose) -> bool:
        """Whether ``pose`` is further than ``jump`` (m, rad) from the estimate at its capture time."""
        tp, p_m, q_m = pose
        x = min(self._buf, key=lambda e: abs(e[0] - tp))[1]
        return _jumped(x.q_o, p_m, q_m, self.jump)

    def _correct(self, x: model.State, pose) -> model.State:
        tp, p_m, q_m = pose
        dt = max(tp - self.pose_t, self.period)
        return _correct(x, p_m, q_m, self.gain, self.velocity_gain / dt)

    def _predict(self, x: model.State, u, frames) -> model.State:
        """``x`` one period later under command ``u``."""
        if self.predictor == "cf":
            return _host(self._cf_step(self.params, self.body, x, jnp.asarray(u), frames))
        self._sim.place(np.concatenate([x.q_r, x.q_o]), np.concatenate([x.v_r, x.v_o]))
        self._sim.step(u, self.period)
        return self._sim.state()

    def _replay(self, k, x, t, q, dq) -> model.State:
        """Step estimate ``x`` of call ``k`` to time ``t`` with the commands sent since, refreshing
        the kept estimates on the way; the joints are those read at each call (``q``, ``dq`` now)."""
        for j in range(k, len(self._buf)):
            t_j, _, c_j, u_j = self._buf[j]
            last = j + 1 == len(self._buf)
            t_next = t if last else self._buf[j + 1][0]
            for _ in range(_periods(t_next - t_j, self.period)):
                x = self._predict(x, u_j, c_j)
            if last:
                x = x.replace(q_r=np.asarray(q, float), v_r=np.asarray(dq, float))
            else:
                x = x.replace(q_r=self._buf[j + 1][1].q_r, v_r=self._buf[j + 1][1].v_r)
                self._buf[j + 1] = (t_next, x, *self._buf[j + 1][2:])
        return x


def _host(x: model.State) -> model.State:
    """``x`` as float64 NumPy arrays: every estimate has the same types, so the planner it is
    given compiles once, and the MuJoCo predictor steps it without a transfer per call."""
    return jax.tree.map(lambda a: np.asarray(a, float), x)


def _jumped(q_o, p_m, q_m, jump) -> bool:
    """Whether the pose (``p_m`` (3,), ``q_m`` (4,)) is further than ``jump`` (m, rad) from ``q_o`` (7,)."""
    angle = 2.0 * np.arccos(min(abs(float(np.dot(q_m, q_o[3:]))), 1.0))
    return bool(np.linalg.norm(p_m - q_o[:3]) > jump[0] or angle > jump[1])


def _correct(x: model.State, p_m, q_m, gain, rate) -> model.State:
    """``x`` corrected toward the pose (``p_m``, ``q_m``): position and orientation by ``gain`` of
    the difference, the velocity by ``rate`` (1/s) times it. NumPy and MuJoCo's quaternion
    functions, in float64: on the host, where the estimate lives, a call costs a few microseconds."""
    e_p = p_m - x.q_o[:3]
    q_o, conj, dq, turn, quat, R = np.ascontiguousarray(x.q_o[3:], float), *(np.empty(n) for n in (4, 4, 4, 4, 9))
    mujoco.mju_negQuat(conj, q_o)
    mujoco.mju_mulQuat(dq, np.ascontiguousarray(q_m, float), conj)
    e_r = 2 * (-1.0 if dq[0] < 0 else 1.0) * dq[1:]  # world-frame rotation vector (small angles)
    axis = e_r + 1e-12
    mujoco.mju_axisAngle2Quat(turn, axis / np.linalg.norm(axis), gain * np.linalg.norm(e_r))
    mujoco.mju_mulQuat(quat, turn, q_o)
    quat /= np.linalg.norm(quat)
    mujoco.mju_quat2Mat(R, quat)
    dv = rate * np.concatenate([e_p, R.reshape(3, 3).T @ e_r])
    return x.replace(q_o=np.concatenate([x.q_o[:3] + gain * e_p, quat]), v_o=x.v_o + dv)


def _periods(dt, period) -> int:
    """Control periods in ``dt`` (s): none for a repeated time, at least one otherwise."""
    return 0 if dt <= 0 else max(1, round(dt / period))
