"""Carry: move the tray along a path with the object on it, without letting it slip (the waiter's job).

The tray's origin follows a path of positions on a schedule: a straight line of
:data:`LINE_LENGTH`, a circle of :data:`CIRCLE_RADIUS` (both with minimum-jerk timing), or points a
user gives. The object must stay on the tray where it started. The cost asks for the path and for
no slip (the object's velocity against the tray's under it), so a plan that must accelerate faster
than friction holds (μ g on a level tray) tilts the tray into the acceleration, as a waiter does.

Success: the path's end is reached (within :data:`END_TOL`) by its time plus :data:`GRACE`, the
object slips at most :data:`SLIP_LIMIT` on the tray, and it neither falls nor tips over
(:data:`TIP_DEG`). Goals are words, ``"line@1.5"`` (the line in 1.5 s) or ``"circle@3"``, or a
``(points (N, 3), seconds)`` pair of tray-origin offsets from its start::

    planner = cfjax.make_planner(scene, "line@0.6", task="carry")
    result = cfjax.run(scene, planner, trials=20, seed=100)

:func:`tracker` is the baseline without the model: a joint-space tracker of the same path, the
tray kept level.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks, optimizers
from cfjax.core._pytree import pytree_dataclass, static
from cfjax.core.model import State
from cfjax.core.presets import PlannerPreset, Preset
from cfjax.core.robot import Robot
from cfjax.core.rotations import quat_angle, quat_conj, quat_mul, quat_to_mat
from cfjax.tasks import LOST, RUNNING, Definition, keep_when_done, lost

LINE_LENGTH = 0.4  # m, along +x
CIRCLE_RADIUS = 0.1  # m, in the horizontal plane, once around
SHAPES = ("line", "circle")
#: Every path is resampled to this many points, evenly spaced in time (a batch shares its shape).
PATH_POINTS = 64
#: The goal when none is given, and the protocol's two speeds: a level tray holds the object on
#: the slow line; on the fast one (peak acceleration 6.4 m/s², above μ g = 5.9 m/s² at μ = 0.6) a
#: tray kept level lets it slip (``benchmarks/carry_vs_tracker.py``, seeds 0–19).
DEFAULT_GOAL = "line@1.5"
PROTOCOL = {"carry": ("line@1.5", "line@0.6")}
#: Success: within END_TOL (m) of the path's end by its time plus GRACE (s), a slip of at most
#: SLIP_LIMIT (m) on the tray, and the object turned on the tray by less than TIP_DEG.
END_TOL = 0.02
GRACE = 1.0
SLIP_LIMIT = 0.01
TIP_DEG = 20.0
TERMINAL_SCALE = 5.0


def min_jerk(s):
    """The minimum-jerk timing 10 s³ − 15 s⁴ + 6 s⁵ of ``s`` in [0, 1]: at rest at both ends."""
    return s**3 * (10 - 15 * s + 6 * s**2)


def line_peak_acceleration(seconds: float) -> float:
    """The line's peak acceleration (m/s²) when run in ``seconds``: 10/√3 · LINE_LENGTH / seconds²."""
    return 10 / np.sqrt(3) * LINE_LENGTH / seconds**2


def shape(name: str) -> np.ndarray:
    """(PATH_POINTS, 3) offsets (m) of the named path from its start, evenly spaced in time."""
    s = min_jerk(np.linspace(0.0, 1.0, PATH_POINTS))
    if name == "line":
        return LINE_LENGTH * s[:, None] * np.array([1.0, 0.0, 0.0])
    a = 2 * np.pi * s  # start on the circle, its centre CIRCLE_RADIUS along −x
    return CIRCLE_RADIUS * np.stack([np.cos(a) - 1.0, np.sin(a), np.zeros_like(a)], axis=1)


def parse(goal):
    """A goal as ``(offsets (PATH_POINTS, 3), seconds)``: a word ``SHAPE@SECONDS`` (a shape of
    :data:`SHAPES`) or a ``(points (N ≥ 2, 3), seconds)`` pair, resampled. Anything else is refused."""
    if isinstance(goal, str):
        name, _, sec = goal.partition("@")
        checks.one_of("carry path", name, SHAPES)
        try:
            seconds = float(sec)
        except ValueError:
            raise checks.InvalidInput(f"a carry path is SHAPE@SECONDS (e.g. line@1.5), got {goal!r}") from None
        points = shape(name)
    else:
        try:
            points, seconds = goal
        except (TypeError, ValueError):
            raise checks.InvalidInput(f"a carry path is a word (line@1.5) or (points (N, 3), seconds), got {goal!r}") from None
        points = checks.finite("carry path points", points)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
            raise checks.InvalidInput(f"carry path points must be (N >= 2, 3), got shape {points.shape}")
        at = np.linspace(0.0, 1.0, len(points))
        points = np.stack([np.interp(np.linspace(0.0, 1.0, PATH_POINTS), at, points[:, i]) for i in range(3)], axis=1)
        points = points - points[0]
    seconds = checks.positive("carry path seconds", seconds)
    return points, seconds


@pytree_dataclass
class Carry:
    """The path, the cost's weights and what the success measure needs.

    Attributes:
      path: (PATH_POINTS, 3) the tray origin's positions (world, m) at evenly spaced times over
        ``duration`` (s); held at its end after that. period: the control period (s).
      weights: (5,) of the path error (m), the slip speed², the spin², the tray's tilt (1 − cos)
        and the change of joint speed² (:class:`Weights`). base, flange: (4, 4) the arm's mount
        (``cfjax.scene.Scene.mount``). tray_top: the tray's surface height (m). robot: the arm.
    """

    path: jnp.ndarray
    duration: jnp.ndarray
    period: jnp.ndarray
    weights: jnp.ndarray
    base: jnp.ndarray
    flange: jnp.ndarray
    tray_top: jnp.ndarray
    robot: Robot = static()

    def tray(self, q_r):
        """(T (4, 4), jacp (3, n), jacr (3, n)): the tray's pose and Jacobians at joints ``q_r``."""
        return self.robot.tray_kinematics(self.base, self.flange)(q_r)

    def reference(self, t):
        """(3,) the tray origin's reference at control step ``t`` (interpolated; the end after it)."""
        i = jnp.clip(t * self.period / self.duration, 0.0, 1.0) * (PATH_POINTS - 1)
        k = jnp.minimum(jnp.floor(i).astype(jnp.int32), PATH_POINTS - 2)
        return self.path[k] + (i - k) * (self.path[k + 1] - self.path[k])

    def terms(self, x: State, u, t):
        """(5,) the cost's terms (see :class:`Weights`)."""
        T, jacp, jacr = self.tray(x.q_r)
        e = T[:3, 3] - self.reference(t)
        w_tray = jacr @ x.v_r
        slip = x.v_o[:3] - (jacp @ x.v_r + jnp.cross(w_tray, x.q_o[:3] - T[:3, 3]))
        spin = quat_to_mat(x.q_o[3:]) @ x.v_o[3:] - w_tray
        du = u - x.v_r  # the joints' change of speed this step (rad/s): jerky commands shake the object loose
        return jnp.stack([jnp.sqrt(e @ e + 1e-12), slip @ slip, spin @ spin, 1.0 - T[2, 2], du @ du])

    def heading(self, x: State, t=0) -> "Carry":
        return self

    def running_cost(self, x: State, u, t=0):
        return self.weights @ self.terms(x, u, t)

    def terminal_cost(self, x: State, u, t=0):
        return TERMINAL_SCALE * (self.weights @ self.terms(x, u, t))

    def tracker(self) -> "Tracker":
        i = lambda v: jnp.asarray(v, jnp.int32)
        return Tracker(jnp.asarray(False), jnp.zeros(3), jnp.array([1.0, 0.0, 0.0, 0.0]), jnp.zeros(4), i(-1), i(-1),
                       i(RUNNING), i(-1), jnp.asarray(self.duration / self.period + GRACE / self.period).astype(jnp.int32),
                       jnp.asarray(np.inf))

    def track(self, tr: "Tracker", t, x: State) -> "Tracker":
        """``tr`` after observing the state ``x`` at control step ``t`` (before acting)."""
        t = jnp.asarray(t, jnp.int32)
        T, _, _ = self.tray(x.q_r)
        q_tray = _quat_of(T[:3, :3])
        rel_p = T[:3, :3].T @ (x.q_o[:3] - T[:3, 3])
        rel_q = quat_mul(quat_conj(q_tray), x.q_o[3:])
        p0, q0 = jnp.where(tr.started, tr.rel_p, rel_p), jnp.where(tr.started, tr.rel_q, rel_q)
        d = rel_p - p0
        slip = jnp.sqrt(d[:2] @ d[:2])  # along the tray's surface
        worst = jnp.maximum(tr.worst, jnp.stack([slip, jnp.rad2deg(quat_angle(rel_q, q0)),
                                                 jnp.rad2deg(jnp.arccos(jnp.clip(T[2, 2], -1.0, 1.0))), 0.0]))
        end = jnp.linalg.norm(T[:3, 3] - self.path[-1])
        reached = jnp.where((tr.reached < 0) & (end <= END_TOL), t, tr.reached)
        status, status_step = lost(x, self.tray_top, t)
        slipped = jnp.where((tr.slipped < 0) & ((worst[0] > SLIP_LIMIT) | (worst[1] > TIP_DEG)), t, tr.slipped)
        new = Tracker(jnp.asarray(True), p0, q0, worst, reached, slipped, status, status_step, tr.deadline,
                      jnp.where(t >= tr.deadline, end, tr.end_err))
        return keep_when_done(tr, new)


def _quat_of(R):
    """(4,) the unit quaternion of a rotation matrix near the identity's hemisphere (w > 0)."""
    w = 0.5 * jnp.sqrt(jnp.maximum(1.0 + R[0, 0] + R[1, 1] + R[2, 2], 1e-12))
    return jnp.stack([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])


@pytree_dataclass
class Tracker:
    """Carry's success bookkeeping of one trial.

    Attributes:
      started: whether the start was seen. rel_p (3,), rel_q (4,): the object's start pose in the
      tray's frame. worst: (4,) the largest slip on the tray (m), turn on the tray (deg) and tray
      tilt (deg) so far (and a pad). reached: the step the path's end was reached (−1: not yet).
      slipped: the step the slip or turn passed its limit (−1: never). status, status_step: as
      every task's (``cfjax.tasks.lost``). deadline: the step by which the end must be
      reached. end_err: the tray's distance to the end at the deadline (m; inf before).
    """

    started: jax.Array
    rel_p: jax.Array
    rel_q: jax.Array
    worst: jax.Array
    reached: jax.Array
    slipped: jax.Array
    status: jax.Array
    status_step: jax.Array
    deadline: jax.Array
    end_err: jax.Array

    @property
    def done(self):
        """Lost, slipped, or at the deadline (a trial runs to it: a slip while braking counts)."""
        return (self.status != RUNNING) | (self.slipped >= 0) | jnp.isfinite(self.end_err)

    def outcome(self) -> dict:
        tr = jax.tree.map(np.asarray, self)
        reached, slipped, status = int(tr.reached), int(tr.slipped), int(tr.status)
        ok = status == RUNNING and slipped < 0 and 0 <= reached <= int(tr.deadline)
        if status != RUNNING:
            reason = f"{LOST[status]} at step {int(tr.status_step)}"
        elif slipped >= 0:
            what = "slipped" if tr.worst[0] > SLIP_LIMIT else "tipped"
            reason = f"{what} at step {slipped} ({1000 * tr.worst[0]:.0f} mm, {tr.worst[1]:.0f}° on the tray)"
        else:
            reason = "success" if ok else f"the path's end not reached by step {int(tr.deadline)}"
        return {"success": bool(ok), "reason": reason, "slip": float(tr.worst[0]), "turn_deg": float(tr.worst[1]),
                "tray_tilt_deg": float(tr.worst[2]), "reached_step": reached if reached >= 0 else None,
                "end_err": None if not np.isfinite(tr.end_err) else float(tr.end_err)}


def summarize(outcomes: list[dict]) -> dict:
    """One row of carry's table: success, the slip (mean and worst, m) and the tray's peak tilt (mean, deg)."""
    col = lambda k: np.array([o[k] for o in outcomes], float)
    return {"trials": len(outcomes), "success_rate": float(np.mean([o["success"] for o in outcomes])),
            "slip_mean": float(col("slip").mean()), "slip_max": float(col("slip").max()),
            "tray_tilt_deg_mean": float(col("tray_tilt_deg").mean())}


COLUMNS = ("trials", "success", "slip mean mm", "slip max mm", "tray tilt °")


def table_row(s: dict) -> tuple:
    return (s["trials"], f"{100 * s['success_rate']:.1f} %", f"{1000 * s['slip_mean']:.1f}", f"{1000 * s['slip_max']:.1f}",
            f"{s['tray_tilt_deg_mean']:.1f}")


@dataclasses.dataclass(frozen=True)
class Weights:
    """The carry cost's weights: per m of path error, per (m/s)² of slip, per (rad/s)² of spin
    against the tray, per unit of tilt (1 − cos), per (rad/s)² of the joints' change of speed in a
    step (the command against the joints' velocity)."""

    path: float
    slip: float
    spin: float
    tilt: float
    smooth: float


def make(scene, goal, weights) -> Carry:
    """The carry task of ``goal`` (see :func:`parse`; None: :data:`DEFAULT_GOAL`) from the scene's
    start, the tray's origin at ``scene.q_ref``."""
    points, seconds = parse(DEFAULT_GOAL if goal is None else goal)
    base, flange = (np.asarray(m, float) for m in scene.mount)
    start = np.asarray(scene.robot.tray_kinematics(base, flange)(jnp.asarray(scene.q_ref))[0][:3, 3])
    return Carry(jnp.asarray(start + points), jnp.asarray(seconds), jnp.asarray(scene.period),
                 jnp.asarray(checks.finite("weights", weights, (5,))), jnp.asarray(base), jnp.asarray(flange),
                 jnp.asarray(scene.tray_top), scene.robot)


#: Tuning seeds 0–3, both protocol speeds (``benchmarks/carry_vs_tracker.py``): with the change of joint speed
#: weighted 1e-3 the plans shake the object loose (0 of 4 on the slow line, slipping 10 mm); at 3
#: it stays within 5 mm, and a tilt weight of 30 (against 10) keeps the tray within 4° of level.
WEIGHTS = Weights(path=20.0, slip=50.0, spin=0.5, tilt=30.0, smooth=3.0)
#: The sampler's std in the tray's task space (``cfjax.mpc.tray_space_basis``): the tray point's
#: speed (m/s, x y z), its tilt and yaw rates (rad/s, x y z); then each joint's (rad/s). Twice
#: these, the plans' jerk slips the object on half the trials.
TRAY_NOISE, JOINT_NOISE = (0.1, 0.1, 0.03, 0.5, 0.5, 0.1), 0.02
PRESETS = ("carry",)


def preset(name: str, scene) -> Preset:
    """Carry's preset: tray-space sampling over 15 steps (0.3 s), the contacts' distances followed
    to first order, then 6 Adam steps, at the arm's full speed."""
    checks.one_of("preset", name, PRESETS)
    sampler = optimizers.MPPIConfig(64, n_iters=1, noise=TRAY_NOISE + (JOINT_NOISE,) * scene.robot.n, knots=4)
    planner = PlannerPreset(horizon=15, sampling="tray", speed_fraction=1.0,
                            optimizer=optimizers.HybridConfig(sampler, optimizers.GradientConfig(6, 0.05), n_starts=1))
    return Preset("carry", WEIGHTS, planner, make)

def tracker(scene, task: Carry, gain: float = 10.0):
    """The baseline: a policy for ``cfjax.loop.run`` that tracks the path in joint space without
    the model, the tray kept level. The joints' path is solved once (damped least squares along
    the tray's path, its orientation held); each step commands the path's joint velocity plus
    ``gain`` (1/s) times the joint error, within the arm's limits."""
    kin = scene.robot.tray_kinematics(*scene.mount)
    q = np.asarray(scene.q_ref, float)
    R0 = np.asarray(kin(jnp.asarray(q))[0])[:3, :3]
    steps = int(np.ceil((float(task.duration) + GRACE) / scene.period)) + 1
    qs = []
    for k in range(steps):
        target = np.asarray(task.reference(k))
        for _ in range(3):
            T, jp, jr = (np.asarray(a) for a in kin(jnp.asarray(q)))
            rot = 0.5 * sum(np.cross(T[:3, i], R0[:, i]) for i in range(3))
            err, J = np.r_[target - T[:3, 3], rot], np.r_[jp, jr]
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        qs.append(q.copy())
    qs = np.array(qs)
    limit = np.asarray(scene.robot.dq_max)

    def policy(k, qpos, qvel):
        i = min(k, len(qs) - 2)
        ff = (qs[i + 1] - qs[i]) / scene.period
        return np.clip(ff + gain * (qs[i] - qpos[:, : scene.robot.n]), -limit, limit)

    return policy


DEFINITION = Definition(
    name="carry", robot="fr3", preset=preset, presets=PRESETS, protocol=PROTOCOL, objects={"carry": ("cube",)}, goal=DEFAULT_GOAL,
    move=lambda scene, goal: "carry", parse=parse, summarize=summarize, columns=COLUMNS, row=table_row,
)
