"""The contact-implicit MPC: a receding-horizon plan over the CF model, one pure call per control step.

:class:`MPC` holds the planning model, the optimizer and how the contacts evolve along the
horizon; a plan optimises any task of ``cfjax.tasks``. :class:`Handoff` runs two of them in one
trial, the second once the task hands the trial on. ``cfjax.presets`` builds them for a scene.
"""

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import model
from cfjax.core._pytree import pytree_dataclass
from cfjax.core.model import Contacts
from cfjax.core.optimizers import Optimizer, Problem, hybrid, shift
from cfjax.core.robot import FR3
from cfjax.core.rotations import skew

#: Softplus sharpness of the smooth model used for gradients (in units of 1/β).
GRADIENT_SMOOTHING = 1e4


def horizon_cost(params, body, task, state: model.State, contacts: Contacts, plan, t=0, update_phi=False,
                 requery=None):
    """Σ_t c(x_t, u_t) + V_T(x_H) of eq. (10) for ``plan`` (H, n) from ``state`` at control step
    ``t`` (see model.rollout); ``task``: see ``cfjax.tasks``."""
    traj = model.rollout(params, body, state, plan, contacts, update_phi=update_phi, requery=requery)
    return trajectory_cost(task, state, t, traj, plan)


def trajectory_cost(task, state: model.State, t, traj: model.State, plan):
    """Eq. (10) for the states ``traj`` (stacked, H) reached from ``state`` at step ``t`` under ``plan`` (H, n)."""
    prev = jax.tree.map(lambda s0, tr: jnp.concatenate([s0[None], tr[:-1]]), state, traj)
    steps = t + jnp.arange(len(plan))
    running = jax.vmap(task.running_cost)(prev, plan, steps).sum()
    last = jax.tree.map(lambda a: a[-1], traj)
    return running + task.terminal_cost(last, plan[-1], t + len(plan))


class _Compiled:
    """The jit-compiled forms of a planner's ``plan_fn`` (one trial, and a vmapped batch)."""

    @functools.cached_property
    def plan(self):
        """jit-compiled :attr:`plan_fn`."""
        return jax.jit(self.plan_fn)

    @functools.cached_property
    def batched_plan(self):
        """jit-compiled :attr:`plan_fn` vmapped over a batch of trials (every argument batched but
        the control step, which they share)."""
        return jax.jit(jax.vmap(self.plan_fn, in_axes=(0, 0, 0, 0, None)))


@dataclasses.dataclass(frozen=True)
class MPC(_Compiled):
    """Receding-horizon planner.

    Attributes:
      params: the planning model. body: the object's inertia. optimizer: see cfjax.optimizers.
      horizon: H steps of ``params.h``. limit: (n,) command bound (rad/s), the FR3's by default.
      update_phi: follow contact distances to first order along the horizon, φ̃ += h J_n v⁺
        (J̃ stays frozen). On by default: with it the cube's sliding succeeds by the strict
        criterion too; ``False`` is the paper's frozen φ̃.
      noise_basis: a pure ``state -> (n, k)`` basis of the sampler's perturbations (see
        :func:`tray_space_basis`); None samples each joint.
      requery: ``around(qpos) -> query`` (``cfjax.contacts.face_contacts``): each plan re-queries
        the contacts at every predicted state of its rollouts with ``around`` of the current
        configuration (``update_phi`` is then unused). None: J̃ frozen.
    """

    params: model.Params
    body: model.Body
    optimizer: Optimizer = dataclasses.field(default_factory=hybrid)
    horizon: int = 6
    limit: tuple = tuple(FR3.dq_max)
    update_phi: bool = True
    requery: Callable | None = None
    noise_basis: Callable | None = None

    def init(self, key) -> Any:
        """The optimizer's state for a first plan (see ``cfjax.optimizers``)."""
        return self.optimizer.init(key, self.horizon, len(self.limit))

    @functools.cached_property
    def predict(self):
        """jit-compiled ``predict(state, contacts, plan) -> states`` (stacked, H): the planning
        model's rollout of ``plan`` (H, n) from ``state``, as a plan from there sees it."""

        def predict(state: model.State, contacts: Contacts, plan):
            requery = None if self.requery is None else self.requery(state.qpos())
            return model.rollout(self.params, self.body, state, plan, contacts, update_phi=self.update_phi, requery=requery)

        return jax.jit(predict)

    def problem(self, state: model.State, contacts: Contacts, task, t=0) -> Problem:
        """The optimizer's problem at ``state`` and control step ``t`` (pure): the horizon's cost of
        the task's heading from there (``cfjax.tasks``), exact and smooth, the command bound and the
        sampling basis."""
        limit = jnp.asarray(self.limit)  # made here: under a trace, one made outside would be kept as a leaked tracer
        task = task.heading(state, t)
        requery = None if self.requery is None else self.requery(state.qpos())
        opts = {"update_phi": self.update_phi, "requery": requery}
        smooth = self.params.replace(smoothing=GRADIENT_SMOOTHING)
        cost = functools.partial(horizon_cost, self.params, self.body, task, state, contacts, t=t, **opts)
        smooth_rollout = lambda plan: model.rollout(smooth, self.body, state, plan, contacts, **opts)
        traj_cost = functools.partial(trajectory_cost, task, state, t)
        smooth_cost = lambda plan: traj_cost(smooth_rollout(plan), plan)
        basis = None if self.noise_basis is None else self.noise_basis(state)
        return Problem(cost, smooth_cost, limit, basis, smooth_rollout, traj_cost)

    @functools.cached_property
    def plan_fn(self):
        """``plan_fn(opt_state, state, contacts, task, t=0) -> (u, opt_state, info)``, pure: the plan
        at control step ``t`` (an int32; the task's clock).

        ``u`` (n,) is the first command (zero if the optimizer failed), within ``limit`` as the
        optimizers keep every plan; ``info`` holds the plan's predicted cost and ``ok``.
        """

        def plan(ps, state: model.State, contacts: Contacts, task, t=0):
            ps, c = self.optimizer.update(ps.with_plan(shift(ps.plan)), self.problem(state, contacts, task, jnp.asarray(t, jnp.int32)))
            ok = jnp.isfinite(c) & jnp.all(jnp.isfinite(ps.plan))
            ps = ps.with_plan(jnp.where(ok, ps.plan, 0.0))
            return ps.plan[0], ps, {"cost": c, "ok": ok}

        return plan


@pytree_dataclass
class HandoffState:
    """A :class:`Handoff`'s state: each planner's optimizer state, and ``handed`` (bool): whether
    the last plan was the second planner's."""

    first: Any
    then: Any
    handed: jax.Array

    @property
    def plan(self):
        """(..., H, n) the last plan, of the planner that made it; the shorter one padded with zero
        commands to the longer horizon H."""
        h = max(self.first.plan.shape[-2], self.then.plan.shape[-2])
        pad = lambda p: jnp.pad(p, [(0, 0)] * (p.ndim - 2) + [(0, h - p.shape[-2]), (0, 0)])
        return jnp.where(self.handed[..., None, None], pad(self.then.plan), pad(self.first.plan))


@dataclasses.dataclass(frozen=True)
class Handoff(_Compiled):
    """Two planners in one trial: ``first`` plans until the task hands the trial on, then ``then``
    plans the task it is handed (the task's ``handoff(x, handed) -> (handed, task)``,
    ``cfjax.tasks``, told whether the last plan was the second's), each from its own warm start.
    The reorienting planner thus tips an object onto its target face and the sliding one turns it
    there. One trial runs the branch in charge; a batch (vmapped) computes both. The model
    (``params``, ``body``) is the first's, as are :attr:`horizon` and :attr:`predict`;
    :attr:`limit` bounds both."""

    first: MPC
    then: MPC

    params = property(lambda self: self.first.params)
    body = property(lambda self: self.first.body)
    horizon = property(lambda self: self.first.horizon)

    @property
    def limit(self) -> tuple:
        """(n,) the larger of the two planners' command bounds (rad/s), joint by joint."""
        return tuple(np.maximum(self.first.limit, self.then.limit))

    @property
    def predict(self):
        """The first planner's :attr:`MPC.predict` (of a plan of either)."""
        return self.first.predict

    def init(self, key) -> HandoffState:
        k1, k2 = jax.random.split(key)
        return HandoffState(self.first.init(k1), self.then.init(k2), jnp.asarray(False))

    @functools.cached_property
    def plan_fn(self):
        """As :attr:`MPC.plan_fn`, over a :class:`HandoffState`."""

        def plan(ps: HandoffState, state: model.State, contacts: Contacts, task, t=0):
            handed, then_task = task.handoff(state, ps.handed)

            def by_first():
                u, first, info = self.first.plan_fn(ps.first, state, contacts, task, t)
                return u, ps.replace(first=first, handed=jnp.asarray(False)), info

            def by_then():
                u, then, info = self.then.plan_fn(ps.then, state, contacts, then_task, t)
                return u, ps.replace(then=then, handed=jnp.asarray(True)), info

            return jax.lax.cond(handed, by_then, by_first)

        return plan


def tray_space_basis(kin):
    """``basis(state) -> (n, 6 + n)``: sampling directions in the tray's task space, then per joint.

    ``kin`` is the tray's kinematics (``cfjax.robot.Robot.tray_kinematics``). Columns 0–5 map a twist of
    the tray, the linear velocity (3, m/s) of the tray's point under the object's centre and the
    angular velocity (3, rad/s), both in the world frame, to joint velocities (the Jacobian's
    pseudo-inverse at the current joints); columns 6–12 are the joints. Tilting about the object
    rather than about a wrist joint keeps a sampled tilt from throwing the object sideways.
    """

    def basis(state: model.State):
        T, jacp, jacr = kin(state.q_r)
        r = state.q_o[:3] - T[:3, 3]
        J = jnp.concatenate([jacp - skew(r) @ jacr, jacr])  # (6, n) twist at the object
        return jnp.concatenate([jnp.linalg.pinv(J), jnp.eye(jacp.shape[1])], axis=1)

    return basis
