"""The contact-implicit MPC: plan over the CF model with J̃ frozen at the current state."""

import dataclasses
import functools

import jax
import jax.numpy as jnp

from cfjax import model, optimizers, robot, tasks
from cfjax.contacts import Contacts
from cfjax.optimizers import Optimizer, PlanState, Problem, hybrid
from cfjax.tasks import Task

#: Softplus sharpness of the smooth model used for gradients (in units of 1/β).
GRADIENT_SMOOTHING = 1e4


def horizon_cost(params, body, task: Task, state: model.State, contacts: Contacts, plan, update_phi=False):
    """Σ_t c(x_t, u_t) + V_T(x_H) of eq. (10) for ``plan`` (H, 7) from ``state``."""
    traj = model.rollout(params, body, state, plan, contacts, update_phi=update_phi)
    return trajectory_cost(task, state, traj, plan)


def trajectory_cost(task: Task, state: model.State, traj: model.State, plan):
    """Eq. (10) for the states ``traj`` (stacked, H) reached from ``state`` under ``plan`` (H, 7)."""
    prev = jax.tree.map(lambda s0, tr: jnp.concatenate([s0[None], tr[:-1]]), state, traj)
    running = jax.vmap(task.running_cost)(prev, plan).sum()
    last = jax.tree.map(lambda a: a[-1], traj)
    return running + task.terminal_cost(last, plan[-1])


@dataclasses.dataclass(frozen=True)
class MPC:
    """Receding-horizon planner.

    Attributes:
      params: the planning model. body: the object's inertia. optimizer: see cfjax.optimizers.
      horizon: H steps of ``params.h``. limit: (7,) command bound (rad/s), the FR3's by default.
      update_phi: follow contact distances to first order along the horizon, φ̃ += h J_n v⁺
        (J̃ stays frozen). On by default: with it the cube's sliding succeeds by the strict
        criterion too (benchmarks/RESULTS.md §3); ``False`` is the paper's frozen φ̃.
    """

    params: model.Params
    body: model.Body
    optimizer: Optimizer = dataclasses.field(default_factory=hybrid)
    horizon: int = 6
    limit: tuple = tuple(robot.DQ_MAX)
    update_phi: bool = True

    def init(self, key) -> PlanState:
        return self.optimizer.init(key, self.horizon)

    @functools.cached_property
    def plan(self):
        """jit-compiled :attr:`plan_fn`."""
        return jax.jit(self.plan_fn)

    @functools.cached_property
    def plan_fn(self):
        """``plan_fn(plan_state, state, contacts, task) -> (u, plan_state, info)``, pure.

        ``u`` (7,) is the first command, finite and within ``limit`` (zero if the optimizer failed);
        ``info`` holds the plan's predicted cost and ``ok``.
        """
        limit = jnp.asarray(self.limit)
        smooth = self.params.replace(smoothing=GRADIENT_SMOOTHING)

        def plan(ps: PlanState, state: model.State, contacts: Contacts, task: Task):
            cost = functools.partial(horizon_cost, self.params, self.body, task, state, contacts,
                                     update_phi=self.update_phi)
            smooth_cost = functools.partial(horizon_cost, smooth, self.body, task, state, contacts,
                                            update_phi=self.update_phi)
            warm = jnp.concatenate([ps.plan[1:], ps.plan[-1:]])  # shift the last solution by one step
            ps, c = self.optimizer.update(ps.replace(plan=warm), Problem(cost, smooth_cost, limit))
            ok = jnp.isfinite(c) & jnp.all(jnp.isfinite(ps.plan))
            ps = ps.replace(plan=jnp.where(ok, ps.plan, 0.0))
            u = jnp.clip(ps.plan[0], -limit, limit)
            return u, ps, {"cost": c, "ok": ok}

        return plan


def make_mpc(scene, task_name: str = "sliding", optimizer: str = "hybrid", **overrides) -> MPC:
    """The MPC for ``scene`` and a task, with the tuned planner options of ``tasks.TUNED``."""
    opts = {k: v for k, v in tasks.tuned(task_name, scene.obj.name).items() if k != "weights"} | overrides
    return MPC(model.Params(), model.Body.of(scene), optimizer=optimizers.by_name(optimizer), **opts)
