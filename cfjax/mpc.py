"""The contact-implicit MPC: plan over the CF model with J̃ frozen at the current state."""

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp

from cfjax import checks, model, optimizers, robot, tasks
from cfjax.contacts import Contacts, face_contacts, tray_kinematics
from cfjax.optimizers import Optimizer, PlanState, Problem, hybrid
from cfjax.tasks import Task

#: Softplus sharpness of the smooth model used for gradients (in units of 1/β).
GRADIENT_SMOOTHING = 1e4


def horizon_cost(params, body, task: Task, state: model.State, contacts: Contacts, plan, update_phi=False,
                 requery=None):
    """Σ_t c(x_t, u_t) + V_T(x_H) of eq. (10) for ``plan`` (H, 7) from ``state`` (see model.rollout)."""
    traj = model.rollout(params, body, state, plan, contacts, update_phi=update_phi, requery=requery)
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
      noise_basis: a pure ``state -> (7, k)`` basis of the sampler's perturbations (see
        :func:`tray_space_basis`); None samples each joint.
      requery: ``around(qpos) -> query`` (``cfjax.contacts.face_contacts(scene)``): each plan
        re-queries the contacts at every predicted state of its rollouts with ``around`` of the
        current configuration (``update_phi`` is then unused). None: J̃ frozen.
    """

    params: model.Params
    body: model.Body
    optimizer: Optimizer = dataclasses.field(default_factory=hybrid)
    horizon: int = 6
    limit: tuple = tuple(robot.DQ_MAX)
    update_phi: bool = True
    requery: Callable | None = None
    noise_basis: Callable | None = None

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
        smooth = self.params.replace(smoothing=GRADIENT_SMOOTHING)

        def plan(ps: PlanState, state: model.State, contacts: Contacts, task: Task):
            limit = jnp.asarray(self.limit)  # made here: under a trace, one made outside would be kept as a leaked tracer
            task = task.toward(state.q_o[3:])  # a waypoint on the way, if the task has one
            requery = None if self.requery is None else self.requery(state.qpos())
            opts = {"update_phi": self.update_phi, "requery": requery}
            cost = functools.partial(horizon_cost, self.params, self.body, task, state, contacts, **opts)
            smooth_cost = functools.partial(horizon_cost, smooth, self.body, task, state, contacts, **opts)
            warm = jnp.concatenate([ps.plan[1:], ps.plan[-1:]])  # shift the last solution by one step
            basis = None if self.noise_basis is None else self.noise_basis(state)
            ps, c = self.optimizer.update(ps.replace(plan=warm), Problem(cost, smooth_cost, limit, basis))
            ok = jnp.isfinite(c) & jnp.all(jnp.isfinite(ps.plan))
            ps = ps.replace(plan=jnp.where(ok, ps.plan, 0.0))
            u = jnp.clip(ps.plan[0], -limit, limit)
            return u, ps, {"cost": c, "ok": ok}

        return plan


def tray_space_basis(scene):
    """``basis(state) -> (7, 13)``: sampling directions in the tray's task space, then per joint.

    Columns 0–5 map a twist of the tray, the linear velocity (3, m/s) of the tray's point under
    the object's centre and the angular velocity (3, rad/s), both in the world frame, to joint
    velocities (the Jacobian's pseudo-inverse at the current joints); columns 6–12 are the joints.
    Tilting about the object rather than about a wrist joint keeps a sampled tilt from throwing
    the object sideways.
    """
    kin = tray_kinematics(scene)

    def basis(state: model.State):
        T, jacp, jacr = kin(state.q_r)
        r = state.q_o[:3] - T[:3, 3]
        skew = jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        J = jnp.concatenate([jacp - skew @ jacr, jacr])  # (6, 7) twist at the object
        return jnp.concatenate([jnp.linalg.pinv(J), jnp.eye(7)], axis=1)

    return basis


def make_mpc(scene, task_name: str = "sliding", optimizer: str = "hybrid", **overrides) -> MPC:
    """The MPC for ``scene`` and a task, with the tuned planner options of ``tasks.TUNED``.

    Options (``overrides`` win over the tuned ones): ``horizon``, ``limit``;
    ``horizon_contacts``: ``"first_order"`` (J̃ frozen, φ̃ to first order), ``"frozen"`` (the
    paper's) or ``"face"`` (face contacts re-queried along the horizon,
    :func:`cfjax.contacts.face_contacts`); ``sampling``: ``"joint"`` or ``"tray"``
    (:func:`tray_space_basis`); and the sampler's ``noise``, ``knots``, ``n_samples``,
    ``n_iters``, ``temperature``.
    """
    opts = {k: v for k, v in tasks.tuned(task_name, scene.obj.name).items() if k not in tasks.TASK_KEYS} | overrides
    sampler_keys = ("noise", "knots", "n_samples", "n_iters", "temperature")
    sampling = {k: opts.pop(k) for k in sampler_keys if k in opts}
    contacts_mode = checks.one_of("horizon_contacts", opts.pop("horizon_contacts", "first_order"), ("first_order", "frozen", "face"))
    basis = checks.one_of("sampling", opts.pop("sampling", "joint"), ("joint", "tray"))
    return MPC(model.Params(), model.Body.of(scene), optimizer=optimizers.by_name(optimizer, **sampling),
               update_phi=contacts_mode == "first_order", requery=face_contacts(scene) if contacts_mode == "face" else None,
               noise_basis=tray_space_basis(scene) if basis == "tray" else None, **opts)
