"""Tasks: what a plan optimises and what counts as success, one file per task.

A task is a pytree (a batch of trials' tasks is a batch of arrays) with, all pure and traceable:

* ``running_cost(x, u, t) -> ()``: the cost of state ``x`` (``cfjax.model.State``) under command
  ``u`` (n,) at control step ``t`` (an int32: the trial's clock, for tasks that follow a schedule);
* ``terminal_cost(x, u, t) -> ()``: the cost of a horizon's last state ``x`` (``u`` its last command);
* ``heading(x, t) -> task``: the task a plan from ``x`` at step ``t`` optimises (a route policy's
  pick of the next waypoint; a task without one returns itself);
* ``handoff(x, handed) -> (handed, task)``, only where a preset hands trials on
  (``cfjax.core.mpc.Handoff``): whether a trial at ``x``, the second planner's at the last step or
  not (``handed``), is the second planner's now, and the task that planner optimises;
* ``tracker() -> tracker`` and ``track(tracker, t, x) -> tracker``: the success measure, updated
  with the true state before each control step. A tracker is a pytree with ``done`` (a trial that
  is done gets zero commands) and, on the host, ``outcome() -> dict`` (at least ``success`` and
  ``reason``).

The planner (``cfjax.core.mpc``), both loops (``cfjax.loops.loop``, ``cfjax.loops.sweep``), the
controller and the CLI use only that protocol and the task's :class:`Definition`, found by name in
:data:`REGISTRY`. A new task is a new file with a ``DEFINITION`` and one line here.
:func:`make_planner` builds what every loop runs for a task and a scene::

    planner = cfjax.make_planner(scene, "x180")                      # reorient, its first preset
    planner = cfjax.make_planner(scene, "line@0.6", task="carry")    # planner.task, planner.mpc
"""

import dataclasses
import functools
import importlib
from collections.abc import Callable

import jax
import jax.numpy as jnp

from cfjax.core import checks, identify, optimizers
from cfjax.core.model import State
from cfjax.core.presets import Preset

#: The tasks by name: the module that defines each.
REGISTRY = {
    "reorient": "cfjax.tasks.reorient",
    "carry": "cfjax.tasks.carry",
    "in_hand": "cfjax.tasks.in_hand",
}
DEFAULT = "reorient"


#: What every task's tracker shares: a trial ends when its object falls or its state is not finite.
#: An object this far below its support's surface (the tray's, the palm's; m) has fallen off.
FELL = 0.1
RUNNING, FELL_OFF, NON_FINITE = 0, 1, 2
#: Why a trial was lost, by status.
LOST = {FELL_OFF: "fell off", NON_FINITE: "non-finite state"}


def lost(x: State, tray_top, t):
    """(status, status_step): RUNNING, FELL_OFF (the object below ``tray_top`` − FELL) or
    NON_FINITE for state ``x`` at step ``t``; the step where not RUNNING, else −1. Every task's
    tracker ends a trial so."""
    finite = jnp.all(jnp.isfinite(x.q_o)) & jnp.all(jnp.isfinite(x.v_o)) & jnp.all(jnp.isfinite(x.q_r))
    status = jnp.where(~finite, NON_FINITE, jnp.where(x.q_o[2] < tray_top - FELL, FELL_OFF, RUNNING)).astype(jnp.int32)
    return status, jnp.where(status != RUNNING, t, -1).astype(jnp.int32)


def keep_when_done(old, new):
    """``new``, or ``old`` where ``old`` was done or lost already (a tracker stops when its trial does)."""
    keep = (old.status != RUNNING) | old.done
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), old, new)


@dataclasses.dataclass(frozen=True)
class Definition:
    """A task as the planner, the sweep and the CLI find it.

    Attributes:
      name: its key in :data:`REGISTRY`.
      robot: the robot it runs on, a key of ``cfjax.sim.scenes.BUILDERS`` (``"fr3"``: the arm and
        its tray; ``"leap"``: the LEAP hand, palm up).
      preset: ``preset(name, scene) -> cfjax.presets.Preset``: the weights and planner of the
        preset ``name`` (one of ``presets`` that ``by_move`` does not alias, or one it names) for
        the scene's object.
      presets: the preset names, the default first.
      protocol: the sweep's rows: each move word and its goal words.
      objects: each move's objects by default (None: every built-in object).
      goal: the goal when none is given (a target, a path).
      move: ``move(scene, goal) -> str``: the protocol's move word of a goal.
      parse: ``parse(goal)``: refuses a goal word that is not one, before any work.
      summarize: ``summarize(outcomes) -> dict``: one row of the task's table (``trials`` and
        ``success_rate`` at least) from trial outcomes.
      columns, row: the table's headers after (move, object, goal), and ``row(summary) -> tuple``.
      by_move: presets that stand for another per move: ``{alias: {move: preset}}`` (a move it
        does not name keeps the alias's own preset).
    """

    name: str
    robot: str
    preset: Callable
    presets: tuple
    protocol: dict
    objects: dict
    goal: str
    move: Callable
    parse: Callable
    summarize: Callable
    columns: tuple
    row: Callable
    by_move: dict = dataclasses.field(default_factory=dict)

    def resolve(self, preset: str | None, move: str) -> str:
        """The preset that plans a goal of ``move`` under ``preset`` (None: the first of
        ``presets``): the one ``by_move`` names for it, else ``preset`` itself."""
        preset = self.presets[0] if preset is None else checks.one_of("preset", preset, self.presets)
        return self.by_move.get(preset, {}).get(move, preset)


def get(name: str) -> Definition:
    """The task ``name`` (one of :data:`REGISTRY`)."""
    checks.one_of("task", name, REGISTRY)
    return importlib.import_module(REGISTRY[name]).DEFINITION


@dataclasses.dataclass(frozen=True)
class Planner:
    """What every loop runs for one scene (``cfjax run``, sweeps, the controller, the viewer).

    Attributes:
      kind: the task's :class:`Definition`. preset: the :class:`Preset` it came from.
      scene: the planning model's scene (the fit applied, if any; the plant keeps its own).
      mpc: the MPC. target: the goal's word (a target orientation, a path). task: the goal's task.
      optimizer: the name of its optimizer (``cfjax.optimizers.CONFIGS``).
      weights: the cost's weights where they override the preset's.
      asked: the preset's name as asked for (an alias of ``kind.by_move`` resolves per goal).
      remake: ``remake(target) -> Planner``: this planner made again for ``target`` (what
        :meth:`retarget` returns where the goal's move needs another preset).
    """

    kind: Definition
    preset: Preset
    scene: object
    mpc: object
    target: object
    task: object
    optimizer: str = optimizers.DEFAULT
    weights: tuple | None = None
    asked: str | None = None
    remake: Callable | None = dataclasses.field(default=None, repr=False, compare=False)

    def preset_of(self, target) -> str:
        """The name of the preset that plans ``target`` (None: the task's goal): this planner's,
        unless ``asked`` is an alias of ``kind.by_move`` that names another for its move."""
        if self.asked not in self.kind.by_move:
            return self.preset.name
        return self.kind.resolve(self.asked, self.kind.move(self.scene, self.kind.goal if target is None else target))

    def retarget(self, target) -> "Planner":
        """The planner of another goal: its task and the same MPC (nothing compiles again), or,
        where the goal's move needs another preset (:meth:`preset_of`), the planner of that one."""
        target = self.kind.goal if target is None else target
        if self.preset_of(target) != self.preset.name:
            return self.remake(target)
        return dataclasses.replace(self, target=target, task=self.preset.task(self.scene, target, self.weights))


def make_planner(scene, target=None, preset: str | None = None, optimizer=None, fitted=None, weights=None,
                 task: str = DEFAULT, **planner) -> Planner:
    """The one way a :class:`Planner` is built: ``task`` (a name of ``cfjax.tasks.REGISTRY``) toward
    ``target`` (its goal word; None: the task's default) with the task's preset ``preset`` (None:
    its first) for ``scene``, with ``optimizer`` (a name of ``cfjax.optimizers.OPTIMIZERS`` or a
    config; None: the preset's), ``planner`` overriding :class:`PlannerPreset` fields and
    ``weights`` the preset's; ``fitted``: the model's parameters from ``cfjax.identify`` (a
    :class:`cfjax.identify.Physical` or the file ``cfjax identify --out`` wrote, checked against
    the scene's object). A preset that ``by_move`` aliases (the reorient task's ``"auto"``) gives
    the planner of the target's move."""
    kind = get(task)
    model_scene = identify.fitted_scene(scene, fitted)
    target = kind.goal if target is None else target
    asked = kind.presets[0] if preset is None else checks.one_of("preset", preset, kind.presets)
    p = kind.preset(kind.resolve(asked, kind.move(model_scene, target)) if asked in kind.by_move else asked, model_scene)
    weights = None if weights is None else tuple(weights)
    name = optimizers.name_of(p.planner.optimizer_config(optimizer))
    remake = functools.partial(make_planner, scene, preset=asked, optimizer=optimizer, fitted=fitted, weights=weights,
                               task=task, **planner)
    return Planner(kind, p, model_scene, p.mpc(model_scene, optimizer, **planner), target,
                   p.task(model_scene, target, weights), name, weights, asked, remake)
