"""In-hand reorientation: turn the object resting on the LEAP hand's palm to a target orientation.

The cost is reorientation's (eq. 11 toward the object's start position and the target
orientation, eq. 12 at the horizon's end; ``cfjax.tasks.reorient.Reorient``), the hand's 16 joints
the robot's, and so is its success measure (the paper's criterion and the strict one; dropping the
object ends a trial). A half turn runs as two quarter turns, the way the grasp turns the object
(:data:`YAW_SENSE`), so that a plan always has a way to turn. The planner is the same MPC over
the same CF model, its palm's and fingertips' contacts queried at every control step and
re-queried at every predicted state (``cfjax.fingers``)::

    scene = cfjax.hand.build_hand_scene("cube")
    planner = cfjax.make_planner(scene, "z+90", task="in_hand")

From the shell: ``cfjax run --task in_hand --target z-90``, ``cfjax sweep --task in_hand``.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks, fingers, optimizers, resting
from cfjax.core._pytree import pytree_dataclass
from cfjax.core.model import State
from cfjax.core.presets import PlannerPreset, Preset
from cfjax.core.rotations import axis_angle, quat_mul
from cfjax.tasks import Definition
from cfjax.tasks.reorient import (ROUTE_LENGTH, TABLE_HEADERS, TERMINAL_SCALE, Reorient, Weights, parse_target, summarize,
                                  table_row, target_quaternion)

#: The hand's protocol: the yaws, and the four 90° rolls and pitches (the sweep's move words).
PROTOCOL_TARGETS = {"yaw": ("z+90", "z-90", "z180"), "roll_pitch": ("x+90", "x-90", "y+90", "y-90")}
DEFAULT_TARGET = "z+90"
#: The cost's weights (w1..w6 of eq. 11): the object's place and orientation, a weak pull of the
#: fingers back to their start (the terminal cost drops it), the command. Tuning seeds 0–19, the
#: three yaws, one GPU (``benchmarks/hand_weights.py --position 20,30,40 --orientation 6,8,12
#: --tip-weight 10,20``): w1 = 30, w2 = 8 succeeded in 50 / 95–100 / 20–40 % (z+90 / z−90 / z180,
#: two runs), w1 = 20, w2 = 6 in 30 / 90 / 30; a stronger orientation term turns the cube on where
#: the fingers stopped short, and at w2 = 12 it falls off the palm more often. At w1 = 40 the
#: fingers barely turned the cube and at 9 pushed it off (w2 = 4, seeds 0–3).
WEIGHTS = Weights(position=30.0, orientation=8.0, joints=0.1, linear_velocity=0.0, angular_velocity=1e-4, command=5e-3)
#: The fingertips' pull: what a plan pays per metre of a fingertip's gap to the object beyond
#: TIP_GAP (m). Without it a finger that a turn leaves behind is out of reach and the turn stops
#: (at 30 the fingers crowd the cube and push it off the palm).
TIP_WEIGHT, TIP_GAP = 10.0, 0.005
#: The sense in which the start grasp turns the object about the vertical: the index, middle and
#: ring fingers on its +x face and the thumb on its −y face push it clockwise seen from above
#: (−z), and a half turn goes that way, through z−90. Tuning seeds 0–9 (``cfjax sweep --task
#: in_hand --targets z+90,z180 --trials 10 --seed 0``): z180 30 % (strict 10) against 0 % heading
#: straight for it; z+90 as three quarter turns of −90° reached it in none of 10, against 1 the short way.
YAW_SENSE = -1
#: Sampling std of each of the hand's joints (rad/s).
NOISE = 1.0
#: The planner: 6 steps (0.12 s), the palm's and fingertips' contacts re-queried at every
#: predicted state (``cfjax.fingers``), 64 samples, then 3 Adam steps at 0.05, the next samples
#: around the sampler's own plan (``warm_start="sampled"``): the refined plan is executed where it
#: is better, but the samples do not follow it. Tuning seeds 0–19 (``benchmarks/hand.py --targets
#: z+90,z180,z-90,x-90 --seed 0 [--optimizers mppi]``, ``hand_tuning_*_cpu_seeds0.json``): z+90 /
#: z180 / z−90 / x−90 65 / 25 / 100 / 30 %, against 25 / 40 / 95 / 15 around the refined plan and
#: 60 / 20 / 100 / 10 with the sampler alone; at rate 0.1, z+90 40 %. Seeds 0–9 (``--samples 32
#: --adam-steps 30 --rate 0.1``): 32 samples and 30 steps no better, at 17.3 ms a plan against 40.5.
PLANNER = PlannerPreset(horizon=6, horizon_contacts="requery", sampling="joint", speed_fraction=1.0,
                        optimizer=optimizers.HybridConfig(optimizers.MPPIConfig(64, n_iters=1, noise=(NOISE,) * 16),
                                                          optimizers.GradientConfig(3, 0.05), n_starts=1,
                                                          warm_start="sampled"))


def make_task(scene, target=None, weights=None, tip_weight=None) -> "InHand":
    """The task of turning the object of the in-hand ``scene`` (``cfjax.hand.HandScene``) from its
    start to ``target`` (a name of ``cfjax.resting.TARGETS``, rotating the start about the world's
    axes, or a quaternion; default :data:`DEFAULT_TARGET`), with ``weights`` (6,; default :data:`WEIGHTS`), the fingertips' pull ``tip_weight`` (default :data:`TIP_WEIGHT`).
    A target the object cannot rest in on the palm (on an edge, say) is refused: the hand holds
    it from below and beside, and cannot keep it there. A turn about the vertical is not: the
    object rests there as it rests at its start, even where that leans on a finger."""
    tip_weight = TIP_WEIGHT if tip_weight is None else checks.finite("tip_weight", tip_weight, ())
    target = DEFAULT_TARGET if target is None else target
    w = checks.finite("weights", dataclasses.astuple(WEIGHTS) if weights is None else weights, (6,))
    ref = target_quaternion(scene, target)
    if move(scene, target) != "yaw":  # the start turned about the vertical rests as the start does
        resting.match(resting.resting_poses(scene.vertices), ref, what=f"target {target!r}")
    route = [scene.q_up, ref]  # from the start: the route policy's first move begins there
    t = parse_target(target)
    if not isinstance(t, np.ndarray):  # in quarter turns; a half turn about the vertical the grasp's way
        deg = float(t[1])
        if tuple(t[0]) == (0, 0, 1) and abs(deg) == 180:
            deg = 180.0 * YAW_SENSE
        quarter = np.sign(deg) * np.pi / 2
        route = [np.asarray(quat_mul(axis_angle(t[0], k * quarter), jnp.asarray(scene.q_up)))
                 for k in range(round(abs(deg) / 90))] + [ref]
    route += [ref] * (ROUTE_LENGTH - len(route))
    task = Reorient(
        p_ref=jnp.asarray(scene.p_ref), quat_ref=jnp.asarray(ref), q_ref=jnp.asarray(scene.q_ref),
        weights=jnp.asarray(w), terminal_scale=jnp.asarray(TERMINAL_SCALE), route=jnp.asarray(np.stack(route)),
        tray_top=jnp.asarray(scene.palm_top), base=jnp.eye(4), flange=jnp.eye(4), tilt_cos=jnp.asarray(1.0),
    )
    return InHand(task, scene.tree, jnp.asarray(scene.planes), jnp.asarray(tip_weight, float))


@pytree_dataclass
class InHand:
    """Reorientation on the hand (:class:`cfjax.tasks.reorient.Reorient`), and a pull of the
    fingertips toward the object: ``tip_weight`` per metre of each fingertip's gap beyond
    :data:`TIP_GAP` (``cfjax.fingers.tip_gaps``), so that the fingers keep within reach of it as it
    turns away from them."""

    reorient: Reorient
    tree: fingers.Tree
    planes: jax.Array
    tip_weight: jax.Array

    def heading(self, x: State, t=0) -> "InHand":
        return self.replace(reorient=self.reorient.heading(x, t))

    def _reach(self, x: State):
        return self.tip_weight * jnp.sum(jnp.maximum(fingers.tip_gaps(self.tree, self.planes, x.qpos()) - TIP_GAP, 0.0))

    def running_cost(self, x: State, u, t=0):
        return self.reorient.running_cost(x, u, t) + self._reach(x)

    def terminal_cost(self, x: State, u, t=0):
        return self.reorient.terminal_cost(x, u, t) + self.reorient.terminal_scale * self._reach(x)

    def tracker(self):
        return self.reorient.tracker()

    def track(self, tr, t, x: State):
        return self.reorient.track(tr, t, x)


PRESET = Preset("in_hand", WEIGHTS, PLANNER, lambda scene, goal, weights: make_task(scene, goal, weights))

#: The task's presets, the default first.
PRESETS = ("in_hand",)


def move(scene, target) -> str:
    """The protocol's move word of ``target``: ``"yaw"`` for a turn about the vertical, else ``"roll_pitch"``."""
    turn = quat_mul(jnp.asarray(target_quaternion(scene, target)), jnp.asarray(scene.q_up) * jnp.array([1.0, -1, -1, -1]))
    return "yaw" if np.linalg.norm(np.asarray(turn)[1:3]) < 1e-6 else "roll_pitch"  # the turn's axis is the vertical


def preset(name: str, scene) -> Preset:
    """The preset ``name`` (one of :data:`PRESETS`): the same for every object on the palm."""
    checks.one_of("preset", name, PRESETS)
    return PRESET


DEFINITION = Definition(
    name="in_hand", robot="leap", preset=preset, presets=PRESETS, protocol=PROTOCOL_TARGETS, objects={"yaw": ("cube",), "roll_pitch": ("cube",)}, goal=DEFAULT_TARGET,
    move=move, parse=parse_target, summarize=summarize, columns=TABLE_HEADERS, row=table_row,
)
