"""Reorientation, the paper's task: turn the object on the tray to a target orientation (eqs. 11–12).

:class:`Reorient` is the cost of eq. (11) toward a reference pose, its terminal cost (eq. 12) and a
route of resting orientations (``cfjax.resting.route``) that :func:`route_policy` walks, one move
at a time. Its success measure is the paper's criterion and a strict one (:class:`Tracker`). The
presets (weights and planner per object) that reach every resting orientation are at the end, in
:data:`DEFINITION`; every figure that chose them is in ``benchmarks/RESULTS.md``::

    planner = cfjax.make_planner(scene, "x180")                     # preset "auto": the flip's planner
    planner = cfjax.make_planner(scene, "z+90", preset="reorient")  # one planner for every target
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks, optimizers, resting
from cfjax.core._pytree import pytree_dataclass, static
from cfjax.core.model import State
from cfjax.core.presets import PlannerPreset, Preset
from cfjax.core.resting import TARGETS
from cfjax.core.robot import FR3, Robot
from cfjax.core.rotations import axis_angle, quat_angle, quat_distance, quat_mul, quat_to_mat
from cfjax.tasks import LOST, RUNNING, Definition, keep_when_done, lost

#: The paper's two protocols: sliding turns on the same face, flipping puts another face down.
MOVES = ("sliding", "flipping")
#: The targets of the paper's protocol, per move.
PROTOCOL_TARGETS = {"sliding": ("z+90", "z-90", "z180"), "flipping": ("x+90", "x-90", "x180", "y+90", "y-90", "y180")}
#: The target when none is given.
DEFAULT_TARGET = "z+90"
#: The presets, the default first: "auto" plans each target with its move's preset
#: (:data:`BY_MOVE`), "reorient" reaches every resting orientation, "sliding" turns about the
#: vertical alone, in a tenth of the reorienting plan's time.
PRESETS = ("auto", "reorient", "sliding")
#: "auto": a turn about the vertical slides with the sliding preset, as fast as the paper's and as
#: often as the reorienting one; a flip runs "flip": the reorienting preset, which hands an object
#: nobody tuned to the sliding planner once it lands on its target's face (:data:`FALLBACK`)
#: (benchmarks/RESULTS.md, Sections 3, 8, 17).
BY_MOVE = {"auto": {"sliding": "sliding", "flipping": "flip"}}
TERMINAL_SCALE = 25.0
#: A task's route holds this many orientations (padded with its target).
ROUTE_LENGTH = 8
#: Within this angle (rad) of a route's orientation, a plan heads for the next one.
ARRIVED = np.deg2rad(15.0)
#: The tilt guard: a reorienting plan pays TILT_WEIGHT per unit of cos(atan μ) − cos(tilt) for
#: tilting the tray past the friction angle atan μ (31° at cfjax's μ = 0.6), where a resting object
#: starts to slide. The planning model's friction is viscous (benchmarks/RESULTS.md, Section 2): it
#: sees the object creep where it slides off, so without the guard a flip of a flat object tilts
#: the tray under it until it falls. Generated shapes in random frames, tuning seeds 0–9: flips
#: 46.2 -> 58.8 % (``benchmarks/any_frame.py --seed 0 --flips-only [--tilt-weight 0]``). The cube,
#: whose planner was tuned without it, keeps its own preset (:data:`TUNED`).
TILT_WEIGHT = 100.0
#: An object whose up direction is within LANDED (rad) of its target's and which tips at less than
#: SETTLED (rad/s, the angular velocity off the vertical) rests on the target's face: a task with
#: ``then_weights`` hands the trial on there (:meth:`Reorient.handoff`). A landing flip can pass
#: through its face fast and tip on over the far edge, which the reorienting planner, at the
#: arm's full speed, may still catch. A trial handed on stays so while the object's up is within
#: TIPPED_OFF (rad) of its target's: an object rocking on a small face would otherwise pass from
#: one planner to the other and back, at each swing (irregular_c, tuning seeds 0–19, strict 19 of
#: 20 against 13 without, both with :data:`LANDED_PLANNER`; ``benchmarks/any_frame.py --shapes
#: irregular_c --trials 20 --seed 0 --tipped-off 0``).
LANDED, SETTLED, TIPPED_OFF = np.deg2rad(10.0), 1.0, np.deg2rad(20.0)


def route_policy(route, quat):
    """The orientation (4,) a plan from orientation ``quat`` (4,) heads for along ``route`` (R, 4):
    the end of the route's current move. The current move is the last whose start is within
    ``ARRIVED`` of ``quat``, else the one ``quat`` lies nearest to (the least excess of the angles to
    its two ends over the move's own), the later on ties. A 180° flip thus runs as two 90° flips,
    switching as the first lands."""
    angle = lambda a, b: 2.0 * jnp.arccos(jnp.clip(jnp.abs(jnp.sum(a * b, -1)), 0.0, 1.0))
    to = angle(quat, route)  # (R,)
    excess = to[:-1] + to[1:] - angle(route[:-1], route[1:])
    score = jnp.where(to[:-1] < ARRIVED, -1.0, excess) - 1e-6 * jnp.arange(len(excess))
    return route[jnp.argmin(score) + 1]


@pytree_dataclass
class Reorient:
    """References and weights of the cost, and the route toward the target.

    Attributes:
      p_ref: (3,) object position (m). quat_ref: (4,) object orientation. q_ref: (n,) joints (rad).
      weights: (6,) w1..w6. terminal_scale: the factor of the terminal cost (25 in the paper).
      route: (ROUTE_LENGTH, 4) the orientations a plan turns through, one move apart (tips over an
        edge, yaws; ``cfjax.resting.route``), ending at ``quat_ref`` and padded with it.
      tray_top: the tray's surface height (m), below which the object has fallen.
      base, flange: (4, 4) the arm's mount (``cfjax.scene.Scene.mount``). robot: the arm.
      tilt_cos: cos of the friction angle, 1 / √(1 + μ²). tilt_weight: what a plan pays per unit
        of ``tilt_cos`` − cos(the tray's tilt) past it (0: nothing, and no kinematics in the cost;
        :data:`TILT_WEIGHT`).
      then_weights: (6,) the weights once the object rests on its target's face, where a preset
        hands the trial to another planner (:meth:`handoff`); None: no handoff.
    """

    p_ref: jnp.ndarray
    quat_ref: jnp.ndarray
    q_ref: jnp.ndarray
    weights: jnp.ndarray
    terminal_scale: jnp.ndarray
    route: jnp.ndarray
    tray_top: jnp.ndarray
    base: jnp.ndarray
    flange: jnp.ndarray
    tilt_cos: jnp.ndarray
    then_weights: jnp.ndarray | None = None
    robot: Robot = static(FR3)
    tilt_weight: float = static(0.0)

    def heading(self, x: State, t=0) -> "Reorient":
        """The task a plan from ``x`` optimises: toward :func:`route_policy`'s orientation."""
        return self.replace(quat_ref=route_policy(self.route, x.q_o[3:]))

    def handoff(self, x: State, handed=False):
        """(handed, task): whether the trial is handed on at ``x``: where the object has landed on
        its target's face (:data:`LANDED`, :data:`SETTLED`) or, ``handed`` on at the last step, has
        not tipped off it (:data:`TIPPED_OFF`); and the task there: ``then_weights``, no tilt guard."""
        up, up_ref = (quat_to_mat(q)[2] for q in (x.q_o[3:], self.quat_ref))  # the world's z in the object's frame
        w = x.v_o[3:]
        tipping = w - (w @ up) * up
        landed = (up @ up_ref >= np.cos(LANDED)) & (tipping @ tipping <= SETTLED**2)
        on_face = up @ up_ref >= np.cos(TIPPED_OFF)
        return landed | (handed & on_face), self.replace(weights=self.then_weights, tilt_weight=0.0)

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

    def tilt_excess(self, x: State):
        """``tilt_cos`` − cos(the tray's tilt at joints ``x.q_r``) where positive, else 0."""
        T = self.robot.tray_kinematics(self.base, self.flange)(x.q_r)[0]
        return jnp.maximum(self.tilt_cos - T[2, 2], 0.0)

    def running_cost(self, x: State, u, t=0):
        """Eq. (11), and the tilt guard (``tilt_weight``)."""
        guard = self.tilt_weight * self.tilt_excess(x) if self.tilt_weight else 0.0
        return self.weights @ self.terms(x, u) + guard

    def terminal_cost(self, x: State, u, t=0):
        """Eq. (12): the running terms without the joint term, and the tilt guard, times ``terminal_scale``."""
        w = self.weights.at[2].set(0.0)  # c_joint's weight
        guard = self.tilt_weight * self.tilt_excess(x) if self.tilt_weight else 0.0
        return self.terminal_scale * (w @ self.terms(x, u) + guard)

    def to_goal(self, x: State):
        """(c_pos, c_quat): the success criterion's two quantities."""
        d = x.q_o[:3] - self.p_ref
        return jnp.sqrt(d @ d + 1e-12), quat_distance(x.q_o[3:], self.quat_ref)

    def tracker(self) -> "Tracker":
        return Tracker.new()

    def track(self, tr: "Tracker", t, x: State) -> "Tracker":
        """``tr`` after observing the state ``x`` at control step ``t`` (before acting)."""
        t = jnp.asarray(t, jnp.int32)
        c_pos, c_quat = self.to_goal(x)
        angle = jnp.rad2deg(quat_angle(x.q_o[3:], self.quat_ref))
        ok = (c_pos <= PAPER[0]) & (c_quat <= PAPER[1])
        ok_strict = (c_pos <= STRICT_POS) & (angle <= STRICT_DEG)
        run = jnp.where(ok, tr.run + 1, 0)
        run_strict = jnp.where(ok_strict, tr.run_strict + 1, 0)
        window = jnp.where(tr.hit < 0, jnp.roll(tr.window, -1, axis=0).at[-1].set(jnp.stack([c_pos, c_quat])), tr.window)
        first = (tr.hit < 0) & (run >= HOLD_STEPS)
        hit = jnp.where(first, t, tr.hit)
        precision = jnp.where(first, jnp.concatenate([window.mean(0), window.std(0)])[jnp.array([0, 2, 1, 3])], tr.precision)
        hit_strict = jnp.where((tr.hit_strict < 0) & (run_strict >= HOLD_STEPS), t, tr.hit_strict)
        status, status_step = lost(x, self.tray_top, t)
        new = Tracker(run, run_strict, hit, hit_strict, window, precision, status, status_step, jnp.stack([c_pos, c_quat]))
        return keep_when_done(tr, new)




#: The paper's criterion: c_pos ≤ 0.1 and c_quat ≤ 0.05 for 15 consecutive steps.
PAPER = (0.1, 0.05)
#: A stricter one: ≤ 2 cm and ≤ 10°, also for 15 steps.
STRICT_POS, STRICT_DEG = 0.02, 10.0
HOLD_STEPS = 15


@pytree_dataclass
class Tracker:
    """Reorientation's success bookkeeping of one trial (a pytree; batch it with vmap).

    Attributes:
      run, run_strict: consecutive steps meeting each criterion. hit, hit_strict: the step at which
      the 15-step window completed (−1: not yet). window: (15, 2) the last (c_pos, c_quat) values.
      precision: (4,) mean and std of ‖p − p_ref‖ and of 1 − (q·q_ref)² over the first window.
      status: RUNNING, FELL_OFF or NON_FINITE; status_step: when it changed.
      final: (2,) the last (c_pos, c_quat) observed while running.
    """

    run: jax.Array
    run_strict: jax.Array
    hit: jax.Array
    hit_strict: jax.Array
    window: jax.Array
    precision: jax.Array
    status: jax.Array
    status_step: jax.Array
    final: jax.Array

    @staticmethod
    def new() -> "Tracker":
        i = lambda v: jnp.asarray(v, jnp.int32)
        return Tracker(i(0), i(0), i(-1), i(-1), jnp.zeros((HOLD_STEPS, 2)), jnp.zeros(4), i(RUNNING), i(-1), jnp.zeros(2))

    @property
    def done(self):
        return (self.status != RUNNING) | ((self.hit >= 0) & (self.hit_strict >= 0))

    def outcome(self) -> dict:
        """The trial's outcome (host): success flags, steps, Table I precision, reason."""
        tr = jax.tree.map(np.asarray, self)
        hit, hit_s = int(tr.hit), int(tr.hit_strict)
        if int(tr.status) == RUNNING:
            reason = "success" if hit >= 0 and hit_s >= 0 else ("success (paper criterion only)" if hit >= 0 else "timeout")
        else:
            reason = ("success, then " if hit >= 0 else "") + f"{LOST[int(tr.status)]} at step {int(tr.status_step)}"
        p = [float(v) for v in tr.precision]
        return {
            "success": hit >= 0, "success_strict": hit_s >= 0,
            "steps": hit + 1 if hit >= 0 else None, "steps_strict": hit_s + 1 if hit_s >= 0 else None,
            "pos_err": p[0] if hit >= 0 else None, "pos_err_std": p[1] if hit >= 0 else None,
            "quat_err": p[2] if hit >= 0 else None, "quat_err_std": p[3] if hit >= 0 else None,
            "final_pos_err": float(tr.final[0]), "final_quat_err": float(tr.final[1]),
            "reason": reason,
        }


def summarize(outcomes: list[dict]) -> dict:
    """One row of the paper's table from trial outcomes (dicts with :meth:`Tracker.outcome`'s keys)."""
    ok = [o for o in outcomes if o["success"]]
    mean = lambda key: float(np.mean([o[key] for o in ok])) if ok else None
    return {
        "trials": len(outcomes),
        "success_rate": float(np.mean([o["success"] for o in outcomes])),
        "success_rate_strict": float(np.mean([o["success_strict"] for o in outcomes])),
        "pos_err_mean": mean("pos_err"), "pos_err_std": mean("pos_err_std"),
        "quat_err_mean": mean("quat_err"), "quat_err_std": mean("quat_err_std"),
        "steps_mean": mean("steps"),
    }


TABLE_HEADERS = ("trials", "success", "strict", "‖p−p_ref‖", "1−(q·q_ref)²", "steps")


def table_row(s: dict) -> tuple:
    """A :func:`summarize` row as :data:`TABLE_HEADERS`' columns."""
    pm = lambda m, sd: "-" if m is None else f"{m:.3f} ± {sd:.3f}"
    return (s["trials"], f"{100 * s['success_rate']:.1f} %", f"{100 * s['success_rate_strict']:.1f} %",
            pm(s["pos_err_mean"], s["pos_err_std"]), pm(s["quat_err_mean"], s["quat_err_std"]),
            "-" if s["steps_mean"] is None else f"{s['steps_mean']:.0f}")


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
    return np.asarray(quat_mul(axis_angle(axis, np.deg2rad(float(deg))), np.asarray(scene.q_up)))


def make_task(scene, target, weights, route=None, tilt_weight=0.0, then_weights=None) -> Reorient:
    """A Reorient for ``scene`` and ``target`` with ``weights`` (6,); ``route``: the orientations
    (4,) to turn through on the way, ending at the target (``cfjax.resting.route``; None: straight);
    ``tilt_weight``, ``then_weights``: see :class:`Reorient`."""
    w = checks.finite("weights", weights, (6,))
    then = None if then_weights is None else jnp.asarray(checks.finite("then_weights", then_weights, (6,)))
    ref = target_quaternion(scene, target)
    route = [np.asarray(q, float) for q in route] if route is not None else [ref]
    if len(route) > ROUTE_LENGTH or abs(float(route[-1] @ ref)) < 1 - 1e-6:
        raise checks.InvalidInput(f"a route is at most {ROUTE_LENGTH} orientations ending at the target, got {len(route)}")
    route += [ref] * (ROUTE_LENGTH - len(route))
    base, flange = (jnp.asarray(m, float) for m in scene.mount)
    return Reorient(
        p_ref=jnp.asarray(scene.p_ref), quat_ref=jnp.asarray(ref),
        q_ref=jnp.asarray(scene.q_ref), weights=jnp.asarray(w), terminal_scale=jnp.asarray(TERMINAL_SCALE),
        route=jnp.asarray(np.stack(route)), tray_top=jnp.asarray(scene.tray_top),
        base=base, flange=flange, tilt_cos=jnp.asarray(1.0 / np.hypot(1.0, scene.friction)), robot=scene.robot,
        then_weights=then, tilt_weight=float(tilt_weight),
    )


def along_route(scene, target, weights, flips=True, tilt_weight=TILT_WEIGHT, then_weights=None) -> Reorient:
    """The task for ``target`` (default :data:`DEFAULT_TARGET`) from the upright start, along its
    route (``cfjax.resting.route``), with the tilt guard's ``tilt_weight`` and ``then_weights``
    (:class:`Reorient`). A target the object cannot rest in is refused, and without ``flips`` one
    that puts another face down."""
    target = DEFAULT_TARGET if target is None else target
    if not flips and move(scene, target) != "sliding":
        raise checks.InvalidInput(f"the 'sliding' preset turns the object about the vertical only; target "
                                  f"{target!r} puts another face down (use the 'reorient' preset)")
    poses = resting.resting_poses(scene.vertices)
    route = resting.route(poses, scene.q_up, _resting_target(scene, target, poses))
    return make_task(scene, target, weights, route, tilt_weight, then_weights)


@dataclasses.dataclass(frozen=True)
class Weights:
    """The weights w1..w6 of eq. (11)."""

    position: float
    orientation: float
    joints: float
    linear_velocity: float
    angular_velocity: float
    command: float


#: Sliding, for objects without weights of their own: Table II's cube weights with a firm joint
#: term (w3 = 4 where Table II has 0.8). With the weak one the tray wanders under an untuned object
#: and is left raised and tilted, the object resting 2–3 cm from its reference
#: (``benchmarks/untuned.py --preset sliding``, seeds 0–4: strict 76 %).
SLIDING_WEIGHTS = Weights(6.0, 2.0, 4.0, 0.0, 1e-5, 9e-3)
#: Reorienting: the paper-style weights with a firm joint term (w3 = 5) so the tray comes back level
#: (at w3 = 2 the cube falls in half the flips) and w1 = 9 (tuning seeds 0–19, the six flips: 99.2 %
#: against 97.5 % at w1 = 6, where x180 falls; at 12 the −x tips time out; ``benchmarks/budget.py
#: --weights``). In ``--realtime`` it keeps every flip at ≥ 90 % (benchmarks/RESULTS.md, Section 14).
REORIENT_WEIGHTS = Weights(9.0, 4.0, 5.0, 0.0, 1e-4, 5e-3)
#: Reorienting's tray-space sampling std: the tray's point under the object (m/s, x y z), its tilt
#: and yaw rates (rad/s, x y z), then each joint (rad/s).
REORIENT_NOISE = (0.2, 0.2, 0.2, 2.0, 2.0, 0.6) + (0.05,) * FR3.n
#: Reorienting plans over 20 steps (0.4 s: a flip's launch and landing), re-queries the tray's face
#: contacts along the horizon and samples smooth (5 knots) tray motions: one iteration of 64
#: samples, then 6 Adam steps from one start (each step costs what ~10 sampled rollouts cost on a
#: CPU). The refiner lands the flips: against 96 samples and 3 steps, at the same speed and success,
#: every flip lands nearer its reference (x+90 0.049 -> 0.036 m, x180 0.062 -> 0.046 m; tuning seeds
#: 0–19, ``benchmarks/budget.py``). Its launches need the arm's full speed.
REORIENT_PLANNER = PlannerPreset(horizon=20, horizon_contacts="requery", sampling="tray", speed_fraction=1.0,
                                 optimizer=optimizers.HybridConfig(
                                     optimizers.MPPIConfig(64, n_iters=1, noise=REORIENT_NOISE, knots=5),
                                     optimizers.GradientConfig(6, 0.05), n_starts=1))

#: The length (m) the reorienting planner was tuned at: the cube's pendulum length, from the edge
#: it tips over to its centre of mass (its side over √2).
TUNED_LENGTH = 0.0774597
#: Bounds of the reorienting planner's horizon when scaled to an object (steps).
HORIZON_RANGE = (10, 30)


def pendulum_length(scene) -> float:
    """The distance (m) from the upright face's nearest tipping edge to the centre of mass."""
    up = resting.match(resting.resting_poses(scene.vertices), scene.q_up)
    return float(np.hypot(up.height, up.margin))


def scaled(planner: PlannerPreset, scene) -> PlannerPreset:
    """``planner`` scaled to the object's size by Froude similarity: an object whose pendulum
    length is r tips in a time ∝ √(r/g), so the horizon scales by s = √(r / TUNED_LENGTH) (within
    HORIZON_RANGE), the tray point's sampled speed by s and its sampled rates (tilt, yaw, joints)
    by 1/s, with s to three digits: the cube gets ``planner`` as it is."""
    s = round(float(np.sqrt(pendulum_length(scene) / TUNED_LENGTH)), 3)
    noise = tuple(v * (s if i < 3 else 1 / s) for i, v in enumerate(planner.optimizer.sampler.noise))
    horizon = int(np.clip(round(planner.horizon * s), *HORIZON_RANGE))
    return dataclasses.replace(planner.with_sampler(noise=noise), horizon=horizon)


#: Sliding plans over 6 steps, the contacts' distances followed to first order: one iteration of
#: 256 samples at a low temperature, then 10 Adam steps at rate 0.2 from one start. On the tuning
#: seeds it slides as often as the hybrid's default (16 samples, then 30 steps from 4 starts), with
#: the plant waiting, in realtime and on objects nobody tuned for, in a third of the sequential
#: steps, which a GPU runs one after another; with 3 steps it lost the thin irregular hull
#: (``benchmarks/budget.py``, ``benchmarks/untuned.py``; benchmarks/RESULTS.md, Section 14).
SLIDING_PLANNER = PlannerPreset(optimizer=optimizers.HybridConfig(optimizers.MPPIConfig(256, n_iters=1, temperature=0.05),
                                                                  optimizers.GradientConfig(10, 0.2), n_starts=1))

#: Reorienting an object nobody tuned for (a user's mesh): the reorienting planner's sampler drawing
#: 256 samples in each of 2 iterations where the cube's draws 64 once, weighted at temperature 0.1
#: where the cube's is 0.3. A flat object's launch over a long edge is rare among 64 sampled tray
#: motions, and at 0.3 the rare launch is averaged away. Eight generated shapes in random frames,
#: flipped onto their nearest other pose, tuning seeds 0–19 (``benchmarks/any_frame.py --flips-only
#: --trials 20 --seed 0 [--budget 256x2~0.3+6@0.05]``): 64 × 1 at 0.3: 60.0 % (strict 48.8); 256 × 2 at 0.3: 79.4 %
#: (68.8); at 0.1: 88.1 % (79.4), the 12 cm brick 10 -> 20 of 20, irregular_b 19 -> 18. Its plans
#: take about five times the cube's (benchmarks/RESULTS.md, Section 17), which the "auto" preset
#: pays for flips alone.
UNTUNED_PLANNER = REORIENT_PLANNER.with_sampler(n_samples=256, n_iters=2, temperature=0.1)

#: The sliding planner at half its speed, for an object just landed on its target's face (the
#: "flip" preset's second planner, :data:`FALLBACK`). At the sliding planner's own speed the tray
#: bobs up and down at ±0.3 m/s as it turns the object, which throws an object resting on a small
#: face off it (irregular_c, tuning seeds 0–19, with :data:`TIPPED_OFF`: strict 19 of 20 against
#: 12; ``benchmarks/any_frame.py --shapes irregular_c --trials 20 --seed 0 --then-speed-fraction 0.2``).
LANDED_PLANNER = dataclasses.replace(SLIDING_PLANNER, speed_fraction=SLIDING_PLANNER.speed_fraction / 2)

#: The sliding preset's task: a turn about the vertical, a target that flips refused.
SLIDING_ONLY = functools.partial(along_route, flips=False, tilt_weight=0.0)
#: Any target, without the tilt guard.
UNGUARDED = functools.partial(along_route, tilt_weight=0.0)
#: Per preset, for objects nobody tuned. "flip" ("auto"'s flips) is "reorient" until the object
#: lands on its target's face, then :data:`LANDED_PLANNER` with the sliding weights: the
#: reorienting planner lands a flip but leaves the object up to 57° off its target's yaw, which
#: costs it less than moving the tray. Eight shapes' flips, tuning seeds 0–19
#: (``benchmarks/any_frame.py --flips-only --trials 20 --seed 0``): a first handoff, to the sliding
#: planner at its own speed and without :data:`TIPPED_OFF`, took strict from 79.4 to 83.8 % and
#: irregular_c from 8 to 15 of 20 (benchmarks/RESULTS.md, Section 17).
FALLBACK = {
    "reorient": Preset("reorient", REORIENT_WEIGHTS, UNTUNED_PLANNER, along_route),
    "sliding": Preset("sliding", SLIDING_WEIGHTS, SLIDING_PLANNER, SLIDING_ONLY),
    "flip": Preset("flip", REORIENT_WEIGHTS, UNTUNED_PLANNER,
                   functools.partial(along_route, then_weights=dataclasses.astuple(SLIDING_WEIGHTS)), then=LANDED_PLANNER),
}
#: The presets whose planner is the reorienting one, scaled to each object (:func:`scaled`).
REORIENTING = ("reorient", "flip")
#: The presets that beat the fallback in the protocol (benchmarks/RESULTS.md).
TUNED = {
    # the reorienting planner as tuned on the cube, without the tilt guard: its six flips on tuning
    # seeds 0–9, 60 / 60 without and 57 / 60 with it (``cfjax sweep --move flipping --trials 10 --seed 0``,
    # b018616 and 6cd98c4)
    ("reorient", "cube"): Preset("reorient", REORIENT_WEIGHTS, REORIENT_PLANNER, UNGUARDED),
    # the paper's duck and teapot: the reorienting planner as the cube's, scaled to each (their
    # other poses, 100 % on fresh seeds with it; benchmarks/RESULTS.md, Section 12)
    ("reorient", "duck"): Preset("reorient", REORIENT_WEIGHTS, REORIENT_PLANNER, along_route),
    ("reorient", "teapot"): Preset("reorient", REORIENT_WEIGHTS, REORIENT_PLANNER, along_route),
    # Table II's cube weights, damping v_o and ω_o
    ("sliding", "cube"): Preset("sliding", Weights(6.0, 2.0, 0.8, 0.05, 1e-3, 9e-3), SLIDING_PLANNER, SLIDING_ONLY),
    # ω_o damped (w5 = 1e-2, was 3e-3) and the joints firmer (w3 = 9, was 6): the duck no longer turns
    # past its target on a tilting tray and slides off it (tuning seeds 20–99: 100 % against 97.5 %;
    # seeds 0–19: 100 % both; ``benchmarks/budget.py --preset sliding --weights``)
    ("sliding", "duck"): Preset("sliding", Weights(12.0, 4.0, 9.0, 1e-4, 1e-2, 1.2e-2), SLIDING_PLANNER, SLIDING_ONLY),
}
#: The tuned objects' flips under "auto" are their reorienting preset's, without a handoff.
TUNED |= {("flip", obj): dataclasses.replace(p, name="flip") for (name, obj), p in list(TUNED.items()) if name == "reorient"}


def _resting_target(scene, target, poses):
    """The target's orientation (4,), checked to be one the object can rest in."""
    q = target_quaternion(scene, target)
    resting.match(poses, q, what=f"target {target!r}")
    return q


def move(scene, target) -> str:
    """Which of the paper's :data:`MOVES` reaches ``target`` from the upright start:
    ``"sliding"`` when it rests on the same face (a turn about the vertical), ``"flipping"`` when
    another face must come down."""
    poses = resting.resting_poses(scene.vertices)
    face = resting.match(poses, _resting_target(scene, target, poses))
    return "sliding" if face is resting.match(poses, scene.q_up) else "flipping"


def get(name: str, scene) -> Preset:
    """The preset ``name`` (one of :data:`FALLBACK`'s; an alias of :data:`BY_MOVE` resolves first,
    ``Definition.resolve``) for the scene's object: tuned, or the fallback; the reorienting planner
    scaled to the object (:func:`scaled`; the cube's is as tuned)."""
    checks.one_of("preset", name, tuple(FALLBACK))
    p = TUNED.get((name, scene.obj.name), FALLBACK[name])
    return dataclasses.replace(p, planner=scaled(p.planner, scene)) if name in REORIENTING else p


DEFINITION = Definition(
    name="reorient", robot="fr3", preset=get, presets=PRESETS, protocol=PROTOCOL_TARGETS, objects={"sliding": None, "flipping": ("cube",), "auto": ("cube",)},
    goal=DEFAULT_TARGET, move=move,
    parse=parse_target, summarize=summarize, columns=TABLE_HEADERS, row=table_row, by_move=BY_MOVE,
)
