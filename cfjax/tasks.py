"""Tasks: what the MPC optimises (eqs. 11–12), as data: references and weights, per task and object.

A :class:`Task` is a pytree, so a batch of tasks (different targets) is a batch of arrays.
"""

import jax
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

#: Weights w1..w6 of eq. (11): position, orientation, joints, ‖v_o‖², ‖ω_o‖², ‖u‖².
#: Sliding: Table II's cube weights.
SLIDING_WEIGHTS = (6.0, 2.0, 0.8, 0.0, 1e-5, 9e-3)
FLIPPING_WEIGHTS = (6.0, 4.0, 0.8, 0.0, 1e-4, 5e-3)
TERMINAL_SCALE = 25.0
#: Flipping: tray-space sampling std (see cfjax.mpc.tray_space_basis): the tray's point under the
#: object (m/s, x y z), its tilt and yaw rates (rad/s, x y z), then each joint (rad/s).
FLIP_NOISE = (0.2, 0.2, 0.2, 2.0, 2.0, 0.6) + (0.05,) * 7
#: Per (task, object) settings that beat the defaults in the sweeps of benchmarks/RESULTS.md:
#: cost weights and the 180° targets' settings here (``via_90``: turn through a 90° waypoint, two
#: flips, see Task.toward; ``half_angle_180``: the half-angle c_quat where no waypoint is used),
#: planner options in cfjax.mpc.make_mpc.
#: The duck's sliding weights are Table II's. Flipping plans over 20 steps (0.4 s: a flip's
#: launch and landing), re-queries the tray's face contacts along the horizon, and samples smooth
#: (5 knots) tray motions; it needs a firm joint term (w3 = 5) so the tray comes back level.
TUNED = {
    ("sliding", "cube"): {"weights": (6.0, 2.0, 0.8, 0.05, 1e-3, 9e-3), "via_90": True},  # Table II's, damping v_o and ω_o
    ("sliding", "duck"): {"weights": (12.0, 4.0, 6.0, 1e-4, 3e-3, 1.2e-2), "via_90": True},
    ("sliding", "teapot"): {"via_90": True},
    ("flipping", "cube"): {"weights": (6.0, 4.0, 5.0, 0.0, 1e-4, 5e-3), "half_angle_180": True, "via_90": True, "horizon": 20,
                           "horizon_contacts": "face", "sampling": "tray", "noise": FLIP_NOISE, "knots": 5,
                           # the second weight set: x+90 lands the cube about a face off centre with
                           # the first; a firmer position term and a softer joint term land it closer
                           "weights_by_target": {"x+90": (18.0, 4.0, 2.0, 0.0, 1e-4, 5e-3)}},
}
#: The keys of TUNED that are task settings; the others are planner options.
TASK_KEYS = ("weights", "weights_by_target", "half_angle_180", "via_90")
#: A plan heads for a waypoint only when passing it is cheaper than the direct turn by this much
#: (in 1 − |q·q_ref|), so that a cube resting on the waypoint's face is sent on to the target.
VIA_MARGIN = 0.05


def tuned(task_name: str, object_name: str) -> dict:
    return TUNED.get((task_name, object_name), {})


@pytree_dataclass
class Task:
    """References and weights of the cost.

    Attributes:
      p_ref: (3,) object position (m). quat_ref: (4,) object orientation. q_ref: (7,) joints (rad).
      weights: (6,) w1..w6. terminal_scale: the factor of the terminal cost (25 in the paper).
      half_angle: 0 or 1, which c_quat the planner uses: the paper's 1 − (q·q_ref)² = sin²(θ/2)
        (0), or 1 − |q·q_ref| = 1 − cos(θ/2) (1), whose slope does not vanish at 180°, so that a
        partial turn from upside down is rewarded as much as one near the goal. The success
        criterion (:meth:`to_goal`) always uses the paper's.
      waypoints: (2, 4) orientations a plan may turn through on the way (:meth:`toward`), e.g. the
        two 90° turns on the way to a 180° one; copies of ``quat_ref`` (or None) when there are none.
    """

    p_ref: jnp.ndarray
    quat_ref: jnp.ndarray
    q_ref: jnp.ndarray
    weights: jnp.ndarray
    terminal_scale: jnp.ndarray
    half_angle: jnp.ndarray = 0.0
    waypoints: jnp.ndarray = None

    def c_quat(self, quat, ref):
        """The planner's orientation cost of ``quat`` against ``ref`` (see ``half_angle``)."""
        dot = jnp.abs(jnp.sum(quat * ref))
        return jnp.where(self.half_angle > 0, 1.0 - dot, 1.0 - dot**2)

    def toward(self, quat) -> "Task":
        """The task a plan starting at orientation ``quat`` (4,) optimises. Without waypoints, this
        one. With them, the nearest waypoint where turning through it is cheaper than the direct
        turn by ``VIA_MARGIN`` (both in 1 − |q·q_ref|, which keeps its slope at 180°), else the
        target; either with the paper's c_quat. A 180° flip then runs as two 90° flips."""
        if self.waypoints is None:
            return self
        c = lambda a, b: 1.0 - jnp.abs(jnp.sum(a * b))
        direct = c(quat, self.quat_ref)
        via = jax.vmap(lambda w: c(quat, w) + c(w, self.quat_ref))(self.waypoints)
        i = jnp.argmin(via)
        has = jnp.any(jnp.abs(self.waypoints - self.quat_ref) > 1e-6)
        use = has & (via[i] < direct - VIA_MARGIN)
        return self.replace(quat_ref=jnp.where(use, self.waypoints[i], self.quat_ref),
                            half_angle=jnp.where(has, 0.0, self.half_angle))

    def terms(self, x: State, u):
        """(6,) the cost terms of eq. (11) at state ``x`` with command ``u``."""
        d = x.q_o[:3] - self.p_ref
        dq = x.q_r - self.q_ref
        return jnp.stack([
            jnp.sqrt(d @ d + 1e-12),                # c_pos: distance (m)
            self.c_quat(x.q_o[3:], self.quat_ref),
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
        """(c_pos, c_quat): the success criterion's two quantities (the paper's c_quat)."""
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


def make_task(scene, target, weights=SLIDING_WEIGHTS, half_angle=False, waypoints=None) -> Task:
    """A Task for ``scene`` and ``target``; ``waypoints``: up to 2 targets to turn through."""
    w = checks.finite("weights", weights, (6,))
    ref = target_quaternion(scene, target)
    via = [target_quaternion(scene, t) for t in waypoints or ()]
    if len(via) > 2:
        raise checks.InvalidInput(f"at most 2 waypoints, got {len(via)}")
    via = (via * 2)[:2] if via else [ref, ref]
    return Task(
        p_ref=jnp.asarray(scene.p_ref), quat_ref=jnp.asarray(ref),
        q_ref=jnp.asarray(scene.q_ref), weights=jnp.asarray(w), terminal_scale=jnp.asarray(TERMINAL_SCALE),
        half_angle=jnp.asarray(float(half_angle)), waypoints=jnp.asarray(np.stack(via)),
    )


def sliding(scene, target="z+90", weights=None) -> Task:
    """The sliding task: rotate the object about the base z axis on the tray."""
    return _tuned_task("sliding", scene, target, weights, SLIDING_WEIGHTS)


def flipping(scene, target="x+90", weights=None) -> Task:
    """The flipping task: turn the object over about the base x or y axis."""
    return _tuned_task("flipping", scene, target, weights, FLIPPING_WEIGHTS)


def _tuned_task(task_name, scene, target, weights, default_weights) -> Task:
    """make_task with the settings of TUNED for this task and object (``weights`` win)."""
    t = tuned(task_name, scene.obj.name)
    turn = parse_target(target)
    half_turn = not isinstance(turn, np.ndarray) and abs(abs(float(turn[1])) - 180.0) < 1e-9
    via = [(turn[0], 90.0), (turn[0], -90.0)] if half_turn and t.get("via_90", False) else None
    by_target = t.get("weights_by_target", {}).get(target) if isinstance(target, str) else None
    return make_task(scene, target, weights or by_target or t.get("weights", default_weights),
                     half_angle=half_turn and t.get("half_angle_180", False), waypoints=via)


def by_name(task_name: str, scene, target=None) -> Task:
    """``sliding`` or ``flipping`` for ``scene``; ``target`` defaults to z+90 / x+90."""
    checks.one_of("task", task_name, ("sliding", "flipping"))
    make = sliding if task_name == "sliding" else flipping
    return make(scene, target or ("z+90" if task_name == "sliding" else "x+90"))
