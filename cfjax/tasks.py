"""Tasks: what the MPC optimises (eqs. 11–12), as data: references, weights and a route.

A :class:`Task` is a pytree, so a batch of tasks (different targets) is a batch of arrays. Which
weights a task and object get is :mod:`cfjax.presets`'s business.
"""

import jax.numpy as jnp
import numpy as np

from cfjax import checks
from cfjax._pytree import pytree_dataclass
from cfjax.model import State
from cfjax.rotations import axis_angle, quat_distance, quat_mul

#: Named targets: a rotation of the initial orientation about a base-frame axis (axis, degrees).
TARGETS = {
    "z+90": ((0, 0, 1), 90.0), "z-90": ((0, 0, 1), -90.0), "z180": ((0, 0, 1), 180.0),
    "x+90": ((1, 0, 0), 90.0), "x-90": ((1, 0, 0), -90.0), "x180": ((1, 0, 0), 180.0),
    "y+90": ((0, 1, 0), 90.0), "y-90": ((0, 1, 0), -90.0), "y180": ((0, 1, 0), 180.0),
}
SLIDING_TARGETS = ("z+90", "z-90", "z180")
FLIPPING_TARGETS = ("x+90", "x-90", "x180", "y+90", "y-90", "y180")

TERMINAL_SCALE = 25.0
#: A task's route holds this many orientations (padded with its target).
ROUTE_LENGTH = 8
#: Within this angle (rad) of a route's orientation, a plan heads for the next one.
ARRIVED = np.deg2rad(15.0)


@pytree_dataclass
class Task:
    """References and weights of the cost.

    Attributes:
      p_ref: (3,) object position (m). quat_ref: (4,) object orientation. q_ref: (n,) joints (rad).
      weights: (6,) w1..w6. terminal_scale: the factor of the terminal cost (25 in the paper).
      route: (ROUTE_LENGTH, 4) the orientations a plan turns through, one move apart (tips over an
        edge, yaws; ``cfjax.resting.route``), ending at ``quat_ref`` and padded with it.
    """

    p_ref: jnp.ndarray
    quat_ref: jnp.ndarray
    q_ref: jnp.ndarray
    weights: jnp.ndarray
    terminal_scale: jnp.ndarray
    route: jnp.ndarray

    def toward(self, quat) -> "Task":
        """The task a plan starting at orientation ``quat`` (4,) optimises: the one whose reference
        is the end of the route's current move. The current move is the last whose start is within
        ``ARRIVED`` of ``quat``, else the one ``quat`` lies nearest to (the least excess of the
        angles to its two ends over the move's own), the later on ties. A 180° flip thus runs as
        two 90° flips, switching as the first lands."""
        angle = lambda a, b: 2.0 * jnp.arccos(jnp.clip(jnp.abs(jnp.sum(a * b, -1)), 0.0, 1.0))
        to = angle(quat, self.route)  # (R,)
        excess = to[:-1] + to[1:] - angle(self.route[:-1], self.route[1:])
        score = jnp.where(to[:-1] < ARRIVED, -1.0, excess) - 1e-6 * jnp.arange(len(excess))
        return self.replace(quat_ref=self.route[jnp.argmin(score) + 1])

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


def make_task(scene, target, weights, route=None) -> Task:
    """A Task for ``scene`` and ``target`` with ``weights`` (6,); ``route``: the orientations (4,)
    to turn through on the way, ending at the target (``cfjax.resting.route``; None: straight)."""
    w = checks.finite("weights", weights, (6,))
    ref = target_quaternion(scene, target)
    route = [np.asarray(q, float) for q in route] if route is not None else [ref]
    if len(route) > ROUTE_LENGTH or abs(float(route[-1] @ ref)) < 1 - 1e-6:
        raise checks.InvalidInput(f"a route is at most {ROUTE_LENGTH} orientations ending at the target, got {len(route)}")
    route += [ref] * (ROUTE_LENGTH - len(route))
    return Task(
        p_ref=jnp.asarray(scene.p_ref), quat_ref=jnp.asarray(ref),
        q_ref=jnp.asarray(scene.q_ref), weights=jnp.asarray(w), terminal_scale=jnp.asarray(TERMINAL_SCALE),
        route=jnp.asarray(np.stack(route)),
    )
