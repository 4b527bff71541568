"""Presets: the cost's weights and the planner's settings for an object, as typed data.

A :class:`Preset` pairs the weights (what to optimise) with a :class:`PlannerPreset` (how). One
preset, ``"reorient"``, reaches every resting orientation of every object: a task's route
(``cfjax.resting.route``) turns it through one move at a time, tips over an edge and yaws, so
nothing is written per target. ``"sliding"`` is the paper's faster planner for turns about the
vertical alone::

    planner = presets.make_planner(scene, "x180")                  # the default, "reorient"
    planner = presets.make_planner(scene, "z+90", preset="sliding")  # planner.task, planner.mpc

Every figure that chose these values is in ``benchmarks/RESULTS.md``.
"""

import dataclasses

import numpy as np

from cfjax import checks, identify, model, optimizers, resting, tasks
from cfjax.contacts import face_contacts, face_slots
from cfjax.mpc import MPC, tray_space_basis
from cfjax.robot import FR3

PRESETS = ("reorient", "sliding")
DEFAULT_PRESET = "reorient"
#: The target when none is given.
DEFAULT_TARGET = "z+90"
#: The paper's two protocols: sliding turns on the same face, flipping puts another face down.
MOVES = ("sliding", "flipping")
#: The targets of the paper's protocol, per move.
PROTOCOL_TARGETS = {"sliding": ("z+90", "z-90", "z180"), "flipping": ("x+90", "x-90", "x180", "y+90", "y-90", "y180")}
HORIZON_CONTACTS = ("first_order", "frozen", "face")
SAMPLING = ("joint", "tray")
#: A plan's command bound by default, as a fraction of the FR3's joint-velocity limits: the default
#: hybrid descends to IPOPT's cost, and at full speed such plans fling the object off the tray where
#: the planning model (contacts frozen over the horizon) does not see it; at a fifth they slide it
#: (``benchmarks/budget.py``, tuning seeds 0–19).
SPEED_FRACTION = 0.2


@dataclasses.dataclass(frozen=True)
class Weights:
    """The weights w1..w6 of eq. (11)."""

    position: float
    orientation: float
    joints: float
    linear_velocity: float
    angular_velocity: float
    command: float

    def as_tuple(self) -> tuple:
        return dataclasses.astuple(self)


@dataclasses.dataclass(frozen=True)
class PlannerPreset:
    """How the planner solves it: the planning model's options and an optimizer's config.

    Attributes:
      horizon: H steps of the control period.
      horizon_contacts: ``"first_order"`` (J̃ frozen, φ̃ followed to first order), ``"frozen"``
        (the paper's) or ``"face"`` (the tray's face contacts re-queried at every predicted state,
        ``cfjax.contacts.face_contacts``).
      sampling: ``"joint"`` (noise per joint) or ``"tray"`` (in the tray's task space,
        ``cfjax.mpc.tray_space_basis``, then per joint); the sampler's ``noise`` is along it.
      speed_fraction: the plan's command bound, this fraction of the robot's joint-velocity limits.
      optimizer: the optimizer's config (``cfjax.optimizers.CONFIGS``), a hybrid by default.
    """

    horizon: int = 6
    horizon_contacts: str = "first_order"
    sampling: str = "joint"
    speed_fraction: float = SPEED_FRACTION
    optimizer: object = optimizers.HybridConfig()

    def __post_init__(self):
        checks.one_of("horizon_contacts", self.horizon_contacts, HORIZON_CONTACTS)
        checks.one_of("sampling", self.sampling, SAMPLING)
        if not 0.0 < self.speed_fraction <= 1.0:
            raise checks.InvalidInput(f"speed_fraction must be in (0, 1], got {self.speed_fraction!r}")
        if not isinstance(self.optimizer, tuple(optimizers.CONFIGS.values())):
            raise checks.InvalidInput(f"optimizer must be a config of cfjax.optimizers ({', '.join(optimizers.OPTIMIZERS)}), "
                                      f"got {self.optimizer!r}")

    def optimizer_config(self, optimizer=None):
        """The config a plan runs: this preset's (None, or ``"hybrid"`` where it is a hybrid), its
        sampler alone (``"mppi"``), another by name with its defaults
        (``cfjax.optimizers.OPTIMIZERS``), or a config as given."""
        own = self.optimizer
        if optimizer is None or (optimizer == "hybrid" and isinstance(own, optimizers.HybridConfig)):
            return own
        if optimizer == "mppi" and isinstance(own, optimizers.HybridConfig):
            return own.sampler
        return optimizers.config(optimizer) if isinstance(optimizer, str) else optimizer

    def with_sampler(self, **fields) -> "PlannerPreset":
        """This planner with its hybrid's sampler's ``fields`` (``cfjax.optimizers.MPPIConfig``) set."""
        sampler = dataclasses.replace(self.optimizer.sampler, **fields)
        return dataclasses.replace(self, optimizer=dataclasses.replace(self.optimizer, sampler=sampler))

    def make(self, scene, optimizer=None) -> MPC:
        """The MPC for ``scene``, its optimizer :meth:`optimizer_config` of ``optimizer``."""
        kin = scene.robot.tray_kinematics(*scene.mount)
        face = self.horizon_contacts == "face"
        return MPC(model.Params.of(scene), model.Body.of(scene), optimizer=self.optimizer_config(optimizer).make(),
                   horizon=self.horizon, limit=tuple(self.speed_fraction * np.asarray(scene.robot.dq_max)),
                   update_phi=self.horizon_contacts == "first_order",
                   requery=face_contacts(scene.vertices, scene.tray_half, kin, scene.friction, face_slots(scene.vertices))
                   if face else None,
                   noise_basis=tray_space_basis(kin) if self.sampling == "tray" else None)


@dataclasses.dataclass(frozen=True)
class Preset:
    """Weights and a planner for one object (see the module docstring).

    Attributes:
      name: one of :data:`PRESETS`. weights: the cost's. planner: the planner's settings.
      flips: whether the planner can put another face down (targets that need it are refused otherwise).
    """

    name: str
    weights: Weights
    planner: PlannerPreset
    flips: bool = True

    def task(self, scene, target=None, weights=None) -> tasks.Task:
        """The task for ``target`` (default :data:`DEFAULT_TARGET`) from the upright start, along
        its route (``cfjax.resting.route``); ``weights`` (6,), if given, win. A target the object
        cannot rest in, or one this preset cannot reach, is refused."""
        target = DEFAULT_TARGET if target is None else target
        if not self.flips and move(scene, target) != "sliding":
            raise checks.InvalidInput(f"the {self.name!r} preset turns the object about the vertical only; target "
                                      f"{target!r} puts another face down (use the {DEFAULT_PRESET!r} preset)")
        poses = resting.resting_poses(scene.vertices)
        route = resting.route(poses, scene.q_up, _resting_target(scene, target, poses))
        return tasks.make_task(scene, target, self.weights.as_tuple() if weights is None else weights, route)

    def mpc(self, scene, optimizer=None, **planner) -> MPC:
        """The planner with ``optimizer`` (see :meth:`PlannerPreset.optimizer_config`);
        ``planner`` overrides fields of :class:`PlannerPreset`."""
        fields = {f.name for f in dataclasses.fields(PlannerPreset)}
        unknown = sorted(set(planner) - fields)
        if unknown:
            raise checks.InvalidInput(f"unknown planner setting {unknown[0]!r}; accepted: {', '.join(sorted(fields))}")
        return dataclasses.replace(self.planner, **planner).make(scene, optimizer)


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
REORIENT_PLANNER = PlannerPreset(horizon=20, horizon_contacts="face", sampling="tray", speed_fraction=1.0,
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

#: Per preset, for objects nobody tuned.
FALLBACK = {
    "reorient": Preset("reorient", REORIENT_WEIGHTS, REORIENT_PLANNER),
    "sliding": Preset("sliding", SLIDING_WEIGHTS, SLIDING_PLANNER, flips=False),
}
#: The presets that beat the fallback in the protocol (benchmarks/RESULTS.md).
TUNED = {
    # Table II's cube weights, damping v_o and ω_o
    ("sliding", "cube"): Preset("sliding", Weights(6.0, 2.0, 0.8, 0.05, 1e-3, 9e-3), SLIDING_PLANNER, flips=False),
    # ω_o damped (w5 = 1e-2, was 3e-3) and the joints firmer (w3 = 9, was 6): the duck no longer turns
    # past its target on a tilting tray and slides off it (tuning seeds 20–99: 100 % against 97.5 %;
    # seeds 0–19: 100 % both; ``benchmarks/budget.py --preset sliding --weights``)
    ("sliding", "duck"): Preset("sliding", Weights(12.0, 4.0, 9.0, 1e-4, 1e-2, 1.2e-2), SLIDING_PLANNER, flips=False),
}


def _resting_target(scene, target, poses):
    """The target's orientation (4,), checked to be one the object can rest in."""
    q = tasks.target_quaternion(scene, target)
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
    """The preset ``name`` (one of :data:`PRESETS`) for the scene's object: tuned, or the fallback;
    the reorienting planner scaled to the object (:func:`scaled`)."""
    checks.one_of("preset", name, PRESETS)
    p = TUNED.get((name, scene.obj.name), FALLBACK[name])
    return dataclasses.replace(p, planner=scaled(p.planner, scene)) if p is FALLBACK["reorient"] else p


@dataclasses.dataclass(frozen=True)
class Planner:
    """What every loop runs for one scene (``cfjax run``, sweeps, the controller, the viewer).

    Attributes:
      preset: the :class:`Preset` it came from. scene: the planning model's scene (the fit
        applied, if any; the plant keeps its own). mpc: the MPC. target: the target's word.
      task: the target's task. optimizer: the name of its optimizer (``cfjax.optimizers.CONFIGS``).
      weights: (6,) the cost's weights where they override the preset's.
    """

    preset: Preset
    scene: object
    mpc: MPC
    target: object
    task: tasks.Task
    optimizer: str = optimizers.DEFAULT
    weights: tuple | None = None

    def retarget(self, target) -> "Planner":
        """The planner of another target: its task, the same MPC (nothing compiles again)."""
        target = DEFAULT_TARGET if target is None else target
        return dataclasses.replace(self, target=target, task=self.preset.task(self.scene, target, self.weights))


def make_planner(scene, target=None, preset: str = DEFAULT_PRESET, optimizer=None, fitted=None, weights=None,
                 **planner) -> Planner:
    """The one way a :class:`Planner` is built: preset ``preset`` (:func:`get`) for ``scene`` and
    ``target`` (default :data:`DEFAULT_TARGET`), with ``optimizer`` (a name of
    ``cfjax.optimizers.OPTIMIZERS`` or a config; None: the preset's), ``planner`` overriding
    :class:`PlannerPreset` fields and ``weights`` (6,) the preset's; ``fitted``: the model's
    parameters from ``cfjax.identify`` (a :class:`cfjax.identify.Physical` or the file ``cfjax
    identify --out`` wrote, checked against the scene's object)."""
    model_scene = identify.fitted_scene(scene, fitted)
    p = get(preset, model_scene)
    weights = None if weights is None else tuple(weights)
    target = DEFAULT_TARGET if target is None else target
    name = optimizers.name_of(p.planner.optimizer_config(optimizer))
    return Planner(p, model_scene, p.mpc(model_scene, optimizer, **planner), target, p.task(model_scene, target, weights),
                   name, weights)
