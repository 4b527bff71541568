"""Presets: a task's weights and the planner's settings, as typed data.

A :class:`Preset` pairs the weights (what to optimise) with a :class:`PlannerPreset` (how) and the
function that makes the task from a goal. Each task (``cfjax.tasks``) names its presets, and
``cfjax.make_planner`` builds a planner from one.
"""

import dataclasses
from collections.abc import Callable

import numpy as np

from cfjax.core import checks, model, optimizers
from cfjax.core.mpc import MPC, Handoff, tray_space_basis

HORIZON_CONTACTS = ("first_order", "frozen", "requery")
SAMPLING = ("joint", "tray")
#: A plan's command bound by default, as a fraction of the FR3's joint-velocity limits: the default
#: hybrid descends to IPOPT's cost, and at full speed such plans fling the object off the tray where
#: the planning model (contacts frozen over the horizon) does not see it; at a fifth they slide it
#: (``benchmarks/budget.py``, tuning seeds 0–19).
SPEED_FRACTION = 0.2


@dataclasses.dataclass(frozen=True)
class PlannerPreset:
    """How the planner solves it: the planning model's options and an optimizer's config.

    Attributes:
      horizon: H steps of the control period.
      horizon_contacts: ``"first_order"`` (J̃ frozen, φ̃ followed to first order), ``"frozen"``
        (the paper's) or ``"requery"`` (the scene's pure query at every predicted state,
        ``scene.requery()``: the tray's face contacts, ``cfjax.contacts.face_contacts``, or the
        hand's palm and fingertips, ``cfjax.fingers``).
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
        if isinstance(self.optimizer, str):
            raise checks.InvalidInput(f"optimizer must be a config of cfjax.optimizers, not the name {self.optimizer!r}")
        optimizers.check(self.optimizer)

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
        tray = self.sampling == "tray"
        return MPC(model.Params.of(scene), model.Body.of(scene), optimizer=self.optimizer_config(optimizer).make(),
                   horizon=self.horizon, limit=tuple(self.speed_fraction * np.asarray(scene.robot.dq_max)),
                   update_phi=self.horizon_contacts == "first_order",
                   requery=scene.requery() if self.horizon_contacts == "requery" else None,
                   noise_basis=tray_space_basis(scene.robot.tray_kinematics(*scene.mount)) if tray else None)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A task's weights and planner for one object.

    Attributes:
      name: its name among its task's ``presets``. weights: the cost's (a dataclass of floats).
      planner: the planner's settings. make: ``make(scene, goal, weights) -> task``, weights a tuple.
      then: the planner a trial is handed to when its task hands it on (a :class:`Handoff`; the
        task then has ``handoff``, ``cfjax.tasks``); None: ``planner`` alone.
    """

    name: str
    weights: object
    planner: PlannerPreset
    make: Callable
    then: PlannerPreset | None = None

    def task(self, scene, goal=None, weights=None):
        """The task for ``goal`` (None: the task's default); ``weights``, if given, win over the
        preset's. A goal the task refuses raises ``cfjax.checks.InvalidInput``."""
        return self.make(scene, goal, dataclasses.astuple(self.weights) if weights is None else weights)

    def mpc(self, scene, optimizer=None, **planner) -> MPC | Handoff:
        """The planner with ``optimizer`` (see :meth:`PlannerPreset.optimizer_config`);
        ``planner`` overrides fields of :class:`PlannerPreset` (the first planner's, where it
        hands off)."""
        fields = {f.name for f in dataclasses.fields(PlannerPreset)}
        unknown = sorted(set(planner) - fields)
        if unknown:
            raise checks.InvalidInput(f"unknown planner setting {unknown[0]!r}; accepted: {', '.join(sorted(fields))}")
        first = dataclasses.replace(self.planner, **planner).make(scene, optimizer)
        return first if self.then is None else Handoff(first, self.then.make(scene))
