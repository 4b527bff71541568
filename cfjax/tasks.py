"""Tasks: what the MPC optimises (eqs. 11–12), as data: references, weights and waypoints.

A :class:`Task` is a pytree, so a batch of tasks (different targets) is a batch of arrays. Which
weights a task and object get is :mod:`cfjax.presets`'s business.
"""

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import checks
from cfjax._pytree import pytree_dataclass
from cfjax.model import State
from cfjax.rotations import axis_angle, quat_conj, quat_distance, quat_mul

#: Named targets: a rotation of the initial orientation about a base-frame axis (axis, degrees).
TARGETS = {
    "z+90": ((0, 0, 1), 90.0), "z-90": ((0, 0, 1), -90.0), "z180": ((0, 0, 1), 180.0),
    "x+90": ((1, 0, 0), 90.0), "x-90": ((1, 0, 0), -90.0), "x180": ((1, 0, 0), 180.0),
    "y+90": ((0, 1, 0), 90.0), "y-90": ((0, 1, 0), -90.0), "y180": ((0, 1, 0), 180.0),
}
SLIDING_TARGETS = ("z+90", "z-90", "z180")
FLIPPING_TARGETS = ("x+90", "x-90", "x180", "y+90", "y-90", "y180")

TERMINAL_SCALE = 25.0
#: A plan heads for a waypoint only when passing it is cheaper than the direct turn by this much
#: (in 1 − |q·q_ref|), so that a cube resting on the waypoint's face is sent on to the target.
VIA_MARGIN = 0.05


@pytree_dataclass
class Task:
    """References and weights of the cost.

    Attributes:
      p_ref: (3,) object position (m). quat_ref: (4,) object orientation. q_ref: (7,) joints (rad).
      weights: (6,) w1..w6. terminal_scale: the factor of the terminal cost (25 in the paper).
      waypoints: (2, 4) orientations a plan may turn through on the way (:meth:`toward`), e.g. the
        two 90° turns on the way to a 180° one; copies of ``quat_ref`` (or None) when there are none.
    """

    p_ref: jnp.ndarray
    quat_ref: jnp.ndarray
    q_ref: jnp.ndarray
    weights: jnp.ndarray
    terminal_scale: jnp.ndarray
    waypoints: jnp.ndarray = None

    def toward(self, quat) -> "Task":
        """The task a plan starting at orientation ``quat`` (4,) optimises. Without waypoints, this
        one. With them, the nearest waypoint where turning through it is cheaper than the direct
        turn by ``VIA_MARGIN`` (both in 1 − |q·q_ref|, which keeps its slope at 180°), else the
        target. A 180° flip then runs as two 90° flips."""
        if self.waypoints is None:
            return self
        c = lambda a, b: 1.0 - jnp.abs(jnp.sum(a * b))
        direct = c(quat, self.quat_ref)
        via = jax.vmap(lambda w: c(quat, w) + c(w, self.quat_ref))(self.waypoints)
        i = jnp.argmin(via)
        has = jnp.any(jnp.abs(self.waypoints - self.quat_ref) > 1e-6)
        use = has & (via[i] < direct - VIA_MARGIN)
        return self.replace(quat_ref=jnp.where(use, self.waypoints[i], self.quat_ref))

    def terms(self, x: State, u):
        """(6,) the cost terms of eq. (11) at state ``x`` with command ``u``."""
        d = x.q_o[:3] - self.p_ref
        dq = x.q_r - self.q_ref
        return jnp.stack([
            jnp.sqrt(d @ d + 1e-12),                # c_pos: distance (m)
            quat_distance(x.q_o[3:], self.quat_ref),  # c_quat: 1 − (q·q_ref)²
            jnp.sqrt(dq @ dq + 1e-12),              # c_joint: distance (rad)
            x.v_o[:3] @ x.v_o[:3],
            x.v_o[3:] @ x.v_o[3:],
            u @ u,
        ])

    def running_cost(self, x: State, u):
        """Eq. (11)."""
        return self.weights @ self.terms(x, u)

    def terminal_cost(self, x: State, u):
        """Eq. (12): the running terms without the joint term, times ``terminal_scale``."""
        w = self.weights.at[2].set(0.0)
        return self.terminal_scale * (w @ self.terms(x, u))

    def to_goal(self, x: State):
        """(c_pos, c_quat): the success criterion's two quantities."""
        d = x.q_o[:3] - self.p_ref
        return jnp.sqrt(d @ d + 1e-12), quat_distance(x.q_o[3:], self.quat_ref)


def parse_target(target):
    """A target as ``(axis, degrees)`` (a name in :data:`TARGETS` or such a pair) or as a unit
    quaternion (4,) (a ``"w,x,y,z"`` string or a 4-sequence). Anything else is refused."""
    if isinstance(target, str) and target in TARGETS:
        return TARGETS[target]
    if isinstance(target, str):
        try:
            values = [float(v) for v in target.split(",")]
        except ValueError:
            values = []
        if len(values) != 4:
            checks.one_of("target", target, [*TARGETS, "w,x,y,z"])
        target = values
    if len(target) == 2:
        return target
    return checks.unit_quaternion("target quaternion", target)


def target_quaternion(scene, target) -> np.ndarray:
    """The reference orientation for ``target`` (see :func:`parse_target`). Rotations rotate the
    scene's initial orientation about the base frame's axes; quaternions are used as given."""
    t = parse_target(target)
    if isinstance(t, np.ndarray):
        return t
    axis, deg = t
    return np.asarray(quat_mul(axis_angle(axis, np.deg2rad(float(deg))), jnp.asarray(scene.q_up)))


def make_task(scene, target, weights, waypoints=None) -> Task:
    """A Task for ``scene`` and ``target`` with ``weights`` (6,); ``waypoints``: up to 2 targets
    to turn through (see :meth:`Task.toward`)."""
    w = checks.finite("weights", weights, (6,))
    ref = target_quaternion(scene, target)
    via = [target_quaternion(scene, t) for t in waypoints or ()]
    if len(via) > 2:
        raise checks.InvalidInput(f"at most 2 waypoints, got {len(via)}")
    via = (via * 2)[:2] if via else [ref, ref]
    return Task(
        p_ref=jnp.asarray(scene.p_ref), quat_ref=jnp.asarray(ref),
        q_ref=jnp.asarray(scene.q_ref), weights=jnp.asarray(w), terminal_scale=jnp.asarray(TERMINAL_SCALE),
        waypoints=jnp.asarray(np.stack(via)),
    )


def half_turn_axis(scene, target):
    """The axis (3,) of ``target`` when it is a 180° turn from the scene's upright orientation,
    else None. A named target or an (axis, degrees) pair gives its own axis; a quaternion, the
    axis of its rotation from upright."""
    t = parse_target(target)
    if not isinstance(t, np.ndarray):
        return tuple(t[0]) if abs(abs(float(t[1])) - 180.0) < 1e-9 else None
    rel = np.asarray(quat_mul(jnp.asarray(t), quat_conj(jnp.asarray(scene.q_up))))
    if abs(rel[0]) > 1e-6:
        return None
    return tuple(rel[1:] / np.linalg.norm(rel[1:]))


def same_target(scene, a, b) -> bool:
    """Whether targets ``a`` and ``b`` (names, pairs or quaternions) are the same orientation."""
    qa, qb = (np.asarray(target_quaternion(scene, t), float) for t in (a, b))
    return abs(float(qa @ qb)) > 1 - 1e-6  # float32 rounding of the same target: ~1e-7
