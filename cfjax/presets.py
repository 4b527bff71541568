"""Presets: the task weights and the planner settings for each (task, object), as typed data.

A :class:`Preset` pairs a :class:`TaskPreset` (what to optimise) with a :class:`PlannerPreset`
(how), so a task and the planner tuned for it always come together::

    preset = presets.get("flipping", "cube")
    task, mpc = preset.task(scene, "x+90"), preset.mpc(scene)
    task, mpc = presets.build(scene, "flipping", "x+90")          # the same, in one call

Objects without a tuned preset get their task's fallback (:data:`FALLBACK`). Every figure that
chose these values is in ``benchmarks/RESULTS.md``.
"""

import dataclasses

from cfjax import checks, model, optimizers, resting, robot, tasks
from cfjax.contacts import face_contacts
from cfjax.mpc import MPC, tray_space_basis

TASKS = ("sliding", "flipping")
#: A task's target when none is given.
DEFAULT_TARGET = {"sliding": "z+90", "flipping": "x+90"}
#: The targets of the paper's protocol, per task.
PROTOCOL_TARGETS = {"sliding": ("z+90", "z-90", "z180"), "flipping": ("x+90", "x-90", "x180", "y+90", "y-90", "y180")}
HORIZON_CONTACTS = ("first_order", "frozen", "face")
SAMPLING = ("joint", "tray")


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
class TaskPreset:
    """What a task optimises for one object.

    Attributes:
      weights: the cost's weights.
      via_90: a 180° target is turned through the two 90° turns about its axis (waypoints, see
        ``cfjax.tasks.Task.toward``).
      weights_by_target: ((target, Weights), ...): weight sets for single targets, matched by
        orientation (a name or the same quaternion).
    """

    weights: Weights
    via_90: bool = True
    weights_by_target: tuple = ()

    def weights_for(self, scene, target) -> Weights:
        return next((w for t, w in self.weights_by_target if tasks.same_target(scene, t, target)), self.weights)

    def make(self, scene, target, weights=None) -> tasks.Task:
        """The Task for ``target`` (``weights`` (6,), if given, win). A target the object cannot
        rest in (``cfjax.resting``) is refused."""
        resting.match(resting.resting_poses(scene.vertices), tasks.target_quaternion(scene, target), what=f"target {target!r}")
        axis = tasks.half_turn_axis(scene, target) if self.via_90 else None
        via = None if axis is None else [(axis, 90.0), (axis, -90.0)]
        w = self.weights_for(scene, target).as_tuple() if weights is None else weights
        return tasks.make_task(scene, target, w, waypoints=via)


@dataclasses.dataclass(frozen=True)
class PlannerPreset:
    """How the planner solves it.

    Attributes:
      horizon: H steps of the control period.
      horizon_contacts: ``"first_order"`` (J̃ frozen, φ̃ followed to first order), ``"frozen"``
        (the paper's) or ``"face"`` (the tray's face contacts re-queried at every predicted state,
        ``cfjax.contacts.face_contacts``).
      sampling: ``"joint"`` (noise per joint) or ``"tray"`` (in the tray's task space,
        ``cfjax.mpc.tray_space_basis``, then per joint).
      noise: the sampler's std along its basis (rad/s, or m/s and rad/s for the tray's twist).
      knots: sampled perturbations interpolated between this many knots (None: white).
      n_samples, n_iters, temperature: the sampler's (``cfjax.optimizers.mppi``).
    """

    horizon: int = 6
    horizon_contacts: str = "first_order"
    sampling: str = "joint"
    noise: tuple = optimizers.NOISE
    knots: int | None = None
    n_samples: int = 256
    n_iters: int = 2
    temperature: float = 0.3

    def __post_init__(self):
        checks.one_of("horizon_contacts", self.horizon_contacts, HORIZON_CONTACTS)
        checks.one_of("sampling", self.sampling, SAMPLING)

    def make(self, scene, optimizer: str = "hybrid") -> MPC:
        """The MPC for ``scene`` with ``optimizer`` (one of ``cfjax.optimizers.OPTIMIZERS``)."""
        sampler = {k: getattr(self, k) for k in ("noise", "knots", "n_samples", "n_iters", "temperature")}
        kin = robot.tray_kinematics(*scene.mount)
        face = self.horizon_contacts == "face"
        return MPC(model.Params.of(scene), model.Body.of(scene), optimizer=optimizers.by_name(optimizer, **sampler),
                   horizon=self.horizon, update_phi=self.horizon_contacts == "first_order",
                   requery=face_contacts(scene.vertices, scene.tray_half, kin, scene.friction) if face else None,
                   noise_basis=tray_space_basis(kin) if self.sampling == "tray" else None)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A task and the planner for it (see the module docstring)."""

    task_name: str
    task_preset: TaskPreset
    planner: PlannerPreset

    def task(self, scene, target=None, weights=None) -> tasks.Task:
        """The task for ``target`` (default :data:`DEFAULT_TARGET`)."""
        return self.task_preset.make(scene, DEFAULT_TARGET[self.task_name] if target is None else target, weights)

    def mpc(self, scene, optimizer: str = "hybrid", **planner) -> MPC:
        """The planner; ``planner`` overrides fields of :class:`PlannerPreset`."""
        fields = {f.name for f in dataclasses.fields(PlannerPreset)}
        unknown = sorted(set(planner) - fields)
        if unknown:
            raise checks.InvalidInput(f"unknown planner setting {unknown[0]!r}; accepted: {', '.join(sorted(fields))}")
        return dataclasses.replace(self.planner, **planner).make(scene, optimizer)


#: Sliding: Table II's cube weights.
SLIDING_WEIGHTS = Weights(6.0, 2.0, 0.8, 0.0, 1e-5, 9e-3)
#: Flipping: the paper-style weights with a firm joint term (w3 = 5) so the tray comes back level.
FLIPPING_WEIGHTS = Weights(6.0, 4.0, 5.0, 0.0, 1e-4, 5e-3)
#: Flipping's tray-space sampling std: the tray's point under the object (m/s, x y z), its tilt
#: and yaw rates (rad/s, x y z), then each joint (rad/s).
FLIP_NOISE = (0.2, 0.2, 0.2, 2.0, 2.0, 0.6) + (0.05,) * 7
#: Flipping plans over 20 steps (0.4 s: a flip's launch and landing), re-queries the tray's face
#: contacts along the horizon and samples smooth (5 knots) tray motions.
FLIPPING_PLANNER = PlannerPreset(horizon=20, horizon_contacts="face", sampling="tray", noise=FLIP_NOISE, knots=5)

#: Per task, for objects nobody tuned.
FALLBACK = {
    "sliding": Preset("sliding", TaskPreset(SLIDING_WEIGHTS), PlannerPreset()),
    "flipping": Preset("flipping", TaskPreset(FLIPPING_WEIGHTS), FLIPPING_PLANNER),
}
#: The presets that beat the fallback in the protocol (benchmarks/RESULTS.md).
TUNED = {
    # Table II's cube weights, damping v_o and ω_o
    ("sliding", "cube"): Preset("sliding", TaskPreset(Weights(6.0, 2.0, 0.8, 0.05, 1e-3, 9e-3)), PlannerPreset()),
    ("sliding", "duck"): Preset("sliding", TaskPreset(Weights(12.0, 4.0, 6.0, 1e-4, 3e-3, 1.2e-2)), PlannerPreset()),
    # x+90 lands the cube about a face off centre with the first set; a firmer position term and
    # a softer joint term land it closer
    ("flipping", "cube"): Preset("flipping", TaskPreset(FLIPPING_WEIGHTS, weights_by_target=(
        ("x+90", Weights(18.0, 4.0, 2.0, 0.0, 1e-4, 5e-3)),)), FLIPPING_PLANNER),
}


def task_for(scene, target) -> str:
    """The task that reaches ``target`` from the upright start: ``"sliding"`` when the target rests
    on the same face (a turn about the vertical), ``"flipping"`` when another face must come down."""
    poses = resting.resting_poses(scene.vertices)
    face = resting.match(poses, tasks.target_quaternion(scene, target), what=f"target {target!r}")
    return "sliding" if face is resting.match(poses, scene.q_up) else "flipping"


def get(task_name: str, object_name: str) -> Preset:
    """The preset for ``task_name`` (one of :data:`TASKS`) and an object: tuned, or the fallback."""
    checks.one_of("task", task_name, TASKS)
    return TUNED.get((task_name, object_name), FALLBACK[task_name])


def build(scene, task_name: str | None = None, target=None, optimizer: str = "hybrid", weights=None, **planner):
    """``(task, mpc)`` for ``scene``, from one preset (:func:`get`); see :meth:`Preset.mpc`. Without
    ``task_name`` the target picks it (:func:`task_for`; no target: sliding by z+90)."""
    if task_name is None:
        task_name = "sliding" if target is None else task_for(scene, target)
    preset = get(task_name, scene.obj.name)
    return preset.task(scene, target, weights), preset.mpc(scene, optimizer, **planner)
