"""What a real loop gives the controller and gets back, and the checks an observation passes.

:class:`Observation` (joint readings and the latest object pose) in, :class:`Command` out;
:func:`checked` refuses an observation it cannot use, naming the bad value, and :func:`off_tray`
says why an object pose means the object is lost. Both are pure NumPy: the controller
(``cfjax.controller``) keeps its memory untouched when they refuse.
"""

import dataclasses

import numpy as np

from cfjax.core import checks
from cfjax.core.robot import Robot
from cfjax.core.rotations import quat_to_mat

#: Joint velocity readings beyond this multiple of the robot's limits are refused.
DQ_MARGIN = 1.5
#: An object pose further than this from the tray (m: beyond its sides; below its surface; above
#: it) is an object lost.
LOST = {"side": 0.05, "below": 0.05, "above": 0.5}


@dataclasses.dataclass(frozen=True)
class Observation:
    """What the robot and the camera report.

    Attributes:
      t: time of the joint reading (s, any monotonic clock).
      q, dq: (n,) joint positions (rad) and velocities (rad/s) of the robot's n joints.
      pose: the latest object pose, ``(t_capture, position (3,) m, quaternion (4,) w-x-y-z)``, or
        None when no new one came this period (the controller keeps the last).
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    pose: tuple | None = None


@dataclasses.dataclass(frozen=True)
class Command:
    """u: (n,) joint velocities (rad/s), within the robot's limits; ok: whether u came from a plan;
    reason: why not; cost: the plan's predicted cost; plan_ms: planning time including the
    contact query; pose_age: seconds since the pose used was captured."""

    u: np.ndarray
    ok: bool
    reason: str = ""
    cost: float = float("nan")
    plan_ms: float = 0.0
    pose_age: float = float("nan")


def checked(obs: Observation, robot: Robot, last_t: float, quat_tol: float, com) -> tuple:
    """``(t, q, dq, pose, renormalised)`` of ``obs``, the pose ``(t_capture, p, quat)`` with its
    quaternion renormalised (``renormalised``: whether it had to be, within ``quat_tol``) and its
    position moved from the mesh's frame to the body's by ``com`` (3,) (a fitted centre of mass).
    Raises ValueError naming the bad value: not finite in float32, of the wrong shape, joints
    outside ``robot``'s limits or faster than :data:`DQ_MARGIN` times them, a time before
    ``last_t``, a pose captured after the joint reading, a quaternion's norm off by more than
    ``quat_tol``."""
    t = float(checks.finite("time t", obs.t, (), float32=True))
    if t < last_t:
        raise ValueError(f"time went backwards: t = {t} after {last_t}")
    q = checks.finite("joint positions q", obs.q, (robot.n,), float32=True)
    dq = checks.finite("joint velocities dq", obs.dq, (robot.n,), float32=True)
    out = (q < robot.q_min - 1e-3) | (q > robot.q_max + 1e-3)
    if out.any():
        j = int(np.argmax(out))
        raise ValueError(f"joint {j + 1} at {q[j]:.4f} rad is outside [{robot.q_min[j]}, {robot.q_max[j]}]")
    fast = np.abs(dq) > DQ_MARGIN * robot.dq_max
    if fast.any():
        j = int(np.argmax(fast))
        raise ValueError(f"joint {j + 1} velocity {dq[j]:.4g} rad/s is beyond {DQ_MARGIN} times its limit {robot.dq_max[j]}")
    if obs.pose is None:
        return t, q, dq, None, False
    if not isinstance(obs.pose, (tuple, list)) or len(obs.pose) != 3:
        raise ValueError(f"object pose must be (t_capture, position (3,), quaternion (4,)), got {obs.pose!r}")
    tp = float(checks.finite("pose time", obs.pose[0], (), float32=True))
    p = checks.finite("object position", obs.pose[1], (3,), float32=True)
    quat = checks.finite("object quaternion", obs.pose[2], (4,), float32=True)
    if tp > t:
        raise ValueError(f"pose captured at {tp} s, after the joint reading at {t} s")
    n = np.linalg.norm(quat)
    if abs(n - 1.0) > quat_tol:
        raise ValueError(f"object quaternion {quat.tolist()} has norm {n:.4f} (tolerance {quat_tol})")
    quat = quat / n
    if np.any(com):  # a fitted centre of mass: the mesh's frame to the body's
        p = p + np.asarray(quat_to_mat(quat)) @ np.asarray(com)
    return t, q, dq, (tp, p, quat), bool(abs(n - 1.0) > 1e-9)


def off_tray(tray_pose, tray_half, p) -> str | None:
    """Why the object at ``p`` (3,) is off the tray at ``tray_pose`` (position (3,), rotation
    (3, 3)) of half extents ``tray_half`` (3,), beyond :data:`LOST`; None where it is on it."""
    pos, R = tray_pose
    local = R.T @ (p - pos)
    side = np.abs(local[:2]) - tray_half[:2]
    height = local[2] - tray_half[2]
    where = f"(pose {np.round(p, 3).tolist()})"
    if side.max() > LOST["side"]:
        return f"it is {side.max():.3f} m beyond the tray's side {where}"
    if height < -LOST["below"]:
        return f"it is {-height:.3f} m below the tray's surface {where}"
    if height > LOST["above"]:
        return f"it is {height:.3f} m above the tray {where}"
    return None
