"""Optimizers over command sequences, in the style of optax: ``init`` and ``update`` over pytrees.

Each optimizer is a pair of pure functions with a state type of its own:
``init(key, horizon, n_u) -> state`` (plans of ``horizon`` commands of ``n_u`` joints); ``update(state, problem) -> (state, cost)`` improves
``state.plan`` (H, n) for ``problem``. Every state has a ``plan`` and ``with_plan(plan)``, which
is how the planner warm-starts it; whatever else it carries (a PRNG key, Adam's moments) stays
between calls, so a plan is a pure function of its inputs and jit-compiles once.

* :func:`mppi`: sampling (model predictive path integral), rollouts in parallel with ``vmap``;
* :func:`gradient`: gradient descent through the smooth model with an optax optimizer;
* :func:`newton`: damped Newton steps through the smooth model, their dampings tried side by side;
* :func:`gauss_newton`: the same with the cost's curvature alone, the rollout linearised;
* :func:`multistart`: any of them from several starts at once, the best kept;
* :func:`hybrid`: sampling, then a refiner (gradient, Newton or Gauss–Newton) from starts around
  the sampled plan.

Each has a frozen config type whose fields are its factory's arguments (:class:`MPPIConfig`,
:class:`GradientConfig`, ...; a config tree for the hybrid and multistart), picked by name from
:data:`CONFIGS`; ``config.make()`` builds the optimizer::

    opt = optimizers.config("newton", n_steps=2).make()
    opt = optimizers.HybridConfig(sampler=MPPIConfig(n_samples=64), refiner=GaussNewtonConfig()).make()
"""

import dataclasses

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from cfjax.core import checks
from cfjax.core._pytree import pytree_dataclass

#: The hybrid by default: one iteration of 16 samples, then 30 Adam steps at rate 0.1 from 4
#: starts (the sampled plan and 3 copies perturbed by 0.6 rad/s), the best kept. One descent stops
#: in the basin it starts in, and the warm start's basin is often not the best: from 4 starts the
#: plans reach IPOPT's cost state by state (``benchmarks/ipopt.py``), where one descent of 60
#: steps leaves a tenth of the states 5 % or more above it, and more samples before it do not help.
#: A plan descended that far uses the model's errors where they are large: pair it with a planning
#: speed limit (``cfjax.presets.PlannerPreset.speed_fraction``).
HYBRID_SAMPLES = 16
REFINER_STEPS = 30
REFINER_RATE = 0.1
HYBRID_STARTS = 4
START_SPREAD = 0.6
#: What a hybrid's next update samples around (see :func:`hybrid`).
WARM_STARTS = ("kept", "sampled")
#: Per-joint sampling std of the FR3 (rad/s): small on the arm's joints, large on joint 7, which turns the
#: tray in its plane (the sliding and twisting motions).
NOISE = (0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.6)


class Problem(NamedTuple):
    """cost(plan) -> scalar (exact model); smooth_cost: the same with the smooth model, for
    gradients; limit: (n,) |u| bound (rad/s); basis: (n, k) directions of the sampled
    perturbations (basis @ (σ ξ) with ξ ~ N(0, I_k), σ the sampler's ``noise`` (k,)), or None for
    the joints themselves (k = n). ``smooth_cost`` in two halves, for :func:`gauss_newton`:
    smooth_rollout(plan) -> trajectory (a pytree) and trajectory_cost(trajectory, plan) -> scalar,
    ``smooth_cost(p) = trajectory_cost(smooth_rollout(p), p)``; None where the problem has none."""

    cost: Callable
    smooth_cost: Callable
    limit: jax.Array
    basis: jax.Array | None = None
    smooth_rollout: Callable | None = None
    trajectory_cost: Callable | None = None


class Optimizer(NamedTuple):
    """init(key, horizon, n_u) -> state; update(state, problem) -> (state, exact cost of its plan).
    ``never_worse``: update never returns a plan of higher exact cost than the one it starts
    from (it compares them itself), so a caller need not evaluate the start again."""

    init: Callable
    update: Callable
    never_worse: bool = False


@pytree_dataclass
class MPPIState:
    """plan: (H, n) joint-velocity commands (rad/s); key: the sampler's PRNG key."""

    plan: jax.Array
    key: jax.Array

    def with_plan(self, plan) -> "MPPIState":
        return self.replace(plan=plan)


@pytree_dataclass
class GradientState:
    """plan: (H, n) commands (rad/s); opt_state: the optax optimizer's state (Adam's moments)."""

    plan: jax.Array
    opt_state: Any

    def with_plan(self, plan) -> "GradientState":
        return self.replace(plan=plan)


@pytree_dataclass
class HybridState:
    """The sampler's state, its plan the sampler's own (unshifted), and the refiner's, its plan the
    one kept (``plan``; what a warm start replaces)."""

    sampler: Any
    refiner: Any

    @property
    def plan(self):
        return self.refiner.plan

    def with_plan(self, plan) -> "HybridState":
        return self.replace(refiner=self.refiner.with_plan(plan))


@pytree_dataclass
class MultistartState:
    """The inner optimizer's state (its plan the best so far) and the key of the perturbed starts."""

    inner: Any
    key: jax.Array

    @property
    def plan(self):
        return self.inner.plan

    def with_plan(self, plan) -> "MultistartState":
        return self.replace(inner=self.inner.with_plan(plan))


def mppi(n_samples: int = 256, n_iters: int = 2, noise=NOISE, temperature: float = 0.3, knots: int | None = None) -> Optimizer:
    """MPPI. ``noise``: (k,) sampling std along the problem's basis (per joint by default, rad/s);
    ``temperature``: relative to the spread of sampled costs
    (weights exp(−(c − c_min) / (T (c_mean − c_min)))); ``knots``: sample the perturbations at
    this many evenly spaced steps of the horizon and interpolate linearly between them (smooth,
    sustained motions); None samples every step independently."""
    sigma = jnp.asarray(noise)

    def perturbations(key, horizon):
        if knots is None:
            return jax.random.normal(key, (n_samples, horizon, sigma.shape[0])) * sigma
        xi = jax.random.normal(key, (n_samples, knots, sigma.shape[0])) * sigma
        at = np.linspace(0, knots - 1, horizon)
        lo = np.minimum(np.floor(at).astype(int), knots - 2)
        frac = (at - lo)[None, :, None]
        return xi[:, lo] * (1 - frac) + xi[:, lo + 1] * frac

    def init(key, horizon, n_u):
        return MPPIState(plan=jnp.zeros((horizon, n_u)), key=key)

    def update(state: MPPIState, problem: Problem):
        def iteration(plan, key):
            eps = perturbations(key, plan.shape[0])
            if problem.basis is not None:
                eps = eps @ problem.basis.T
            eps = eps.at[0].set(0.0)  # keep the current plan among the samples
            samples = jnp.clip(plan + eps, -problem.limit, problem.limit)
            costs = jax.vmap(problem.cost)(samples)
            costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
            c_min = costs.min()
            scale = temperature * (jnp.mean(jnp.where(jnp.isfinite(costs), costs, c_min)) - c_min) + 1e-12
            w = jax.nn.softmax(-(costs - c_min) / scale)
            return jnp.tensordot(w, samples, axes=1), c_min

        key, *keys = jax.random.split(state.key, n_iters + 1)
        plan, _ = jax.lax.scan(iteration, state.plan, jnp.stack(keys))
        return MPPIState(plan=plan, key=key), problem.cost(plan)

    return Optimizer(init, update)


def gradient(n_steps: int = 10, optimizer: optax.GradientTransformation | None = None,
             keep_moments: bool = False) -> Optimizer:
    """Gradient descent on ``problem.smooth_cost`` (default optax.adam(0.05)), clipped to the
    limits. ``keep_moments``: carry the optax state (Adam's moments) from one update to the next
    (a receding horizon's problems are alike); by default each update starts it afresh."""
    opt = optimizer or optax.adam(0.05)

    def init(key, horizon, n_u):
        plan = jnp.zeros((horizon, n_u))
        return GradientState(plan=plan, opt_state=opt.init(plan))

    def update(state: GradientState, problem: Problem):
        def step(carry, _):
            plan, opt_state = carry
            g = jax.grad(problem.smooth_cost)(plan)
            g = jnp.where(jnp.isfinite(g), g, 0.0)
            updates, opt_state = opt.update(g, opt_state, plan)
            plan = jnp.clip(optax.apply_updates(plan, updates), -problem.limit, problem.limit)
            return (plan, opt_state), None

        start = state.opt_state if keep_moments else opt.init(state.plan)
        (plan, opt_state), _ = jax.lax.scan(step, (state.plan, start), None, length=n_steps)
        return GradientState(plan=plan, opt_state=opt_state), problem.cost(plan)

    return Optimizer(init, update)


#: Newton's dampings, in units of the Hessian's mean absolute diagonal: one step tries them all
#: at once and keeps the best by the exact cost, a line search run in parallel.
DAMPINGS = (1e-3, 1e-2, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0)


@pytree_dataclass
class NewtonState:
    """plan: (H, n) commands (rad/s)."""

    plan: jax.Array

    def with_plan(self, plan) -> "NewtonState":
        return self.replace(plan=plan)


def _checked_steps(n_steps) -> int:
    if not (isinstance(n_steps, int) and n_steps >= 1):
        raise checks.InvalidInput(f"a Newton refiner takes at least one step, got n_steps={n_steps!r}")
    return n_steps


def _damped_step(plan, g, H, lam, problem: Problem):
    """The best of ``plan`` (H, n) and its damped steps (H + λ s I) δ = −g for every λ of
    ``lam`` (s: H's mean |diagonal|), clipped to the limits, by the exact cost: (plan, its cost).
    ``g`` (n,) and ``H`` (n, n) are over the flattened plan; non-finite ones leave it as it is."""
    n = plan.size
    ok = jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(H))
    g, H = jnp.where(ok, g, 0.0), jnp.where(ok, H, 0.0)
    scale = jnp.mean(jnp.abs(jnp.diagonal(H))) + 1e-12
    deltas = jax.vmap(lambda l: jnp.linalg.solve(H + l * scale * jnp.eye(n), -g))(lam)
    cands = jnp.clip(plan + deltas.reshape(-1, *plan.shape), -problem.limit, problem.limit)
    cands = jnp.concatenate([plan[None], cands])  # the plan itself first: kept unless beaten
    costs = jax.vmap(problem.cost)(cands)
    best = jnp.argmin(jnp.where(jnp.isfinite(costs), costs, jnp.inf))
    return cands[best], costs[best]


def _stepper(step, n_steps: int) -> Optimizer:
    """An optimizer of ``n_steps`` steps ``step(plan, problem) -> (plan, cost)``, unrolled (few:
    so that a GPU fuses across them)."""

    def init(key, horizon, n_u):
        return NewtonState(plan=jnp.zeros((horizon, n_u)))

    def update(state: NewtonState, problem: Problem):
        plan = state.plan
        for _ in range(n_steps):
            plan, c = step(plan, problem)
        return NewtonState(plan=plan), c

    return Optimizer(init, update, never_worse=True)  # each step keeps its start unless beaten


def newton(n_steps: int = 1, dampings=DAMPINGS) -> Optimizer:
    """Damped Newton steps on ``problem.smooth_cost``: each solves (∇²c + λ I) δ = −∇c for every
    damping λ of ``dampings`` (times the Hessian's mean |diagonal|) side by side, clips the
    candidates to the limits and keeps the one of least exact cost, or the plan where none is
    lower. A step's sequential work is one gradient's: its Hessian is computed forward-over-reverse
    along the plan's H·n directions at once. On a GPU, which runs sequential steps one kernel after
    another, one Newton step does what several gradient steps do."""
    lam = jnp.asarray(dampings)

    def step(plan, problem: Problem):
        n = plan.size
        g, hvp = jax.linearize(jax.grad(problem.smooth_cost), plan)
        H = jax.vmap(hvp)(jnp.eye(n).reshape(n, *plan.shape)).reshape(n, n)
        return _damped_step(plan, g.ravel(), H, lam, problem)

    return _stepper(step, _checked_steps(n_steps))


def gauss_newton(n_steps: int = 1, dampings=DAMPINGS) -> Optimizer:
    """Damped Gauss–Newton steps: :func:`newton`'s, with the Hessian Jᵀ ∇²ℓ J of the trajectory's
    cost ℓ (over the states and the plan) through the smooth rollout's Jacobian J, the rollout's
    own second derivatives left out: the exact Hessian of ℓ along the linearised trajectory. J
    comes from one forward pass along the plan's H·n directions at once, where Newton's Hessian
    needs a pass forward and back and its tangents, so a GPU runs fewer kernels one after another
    (benchmarks/RESULTS.md, Section 14). Needs ``problem.smooth_rollout`` and
    ``problem.trajectory_cost``."""
    lam = jnp.asarray(dampings)

    def step(plan, problem: Problem):
        if problem.smooth_rollout is None or problem.trajectory_cost is None:
            raise checks.InvalidInput("a Gauss-Newton refiner needs a problem with smooth_rollout and trajectory_cost")
        n = plan.size
        directions = jnp.eye(n).reshape(n, *plan.shape)
        jvp = lambda t: jax.jvp(problem.smooth_rollout, (plan,), (t,))
        traj, tangents = jax.vmap(jvp, out_axes=(None, 0))(directions)
        x, unravel = ravel_pytree(traj)
        J = jnp.concatenate([jax.vmap(lambda t: ravel_pytree(t)[0])(tangents), jnp.eye(n)], axis=1)  # (n, nx + n)
        cost = lambda z: problem.trajectory_cost(unravel(z[:x.size]), z[x.size:].reshape(plan.shape))
        z = jnp.concatenate([x, plan.ravel()])
        along = lambda d: cost(z + d @ J)  # the cost on the linearised trajectory, δ (n,) from the plan
        g, hvp = jax.linearize(jax.grad(along), jnp.zeros(n))
        return _damped_step(plan, g, jax.vmap(hvp)(jnp.eye(n)), lam, problem)

    return _stepper(step, _checked_steps(n_steps))


def multistart(inner: Optimizer, n_starts: int = 8, spread: float = START_SPREAD) -> Optimizer:
    """``inner`` run in parallel (vmap) from the warm start and from ``n_starts − 1`` copies of it
    perturbed by N(0, spread²) rad/s (clipped to the limits); keeps the plan of least exact cost.
    For non-convex problems where one descent stops in a poorer local minimum."""

    def init(key, horizon, n_u):
        key, sub = jax.random.split(key)
        return MultistartState(inner.init(sub, horizon, n_u), key)

    def update(state: MultistartState, problem: Problem):
        key, sub = jax.random.split(state.key)
        plan = state.inner.plan
        noise = spread * jax.random.normal(sub, (n_starts - 1, *plan.shape))
        starts = jnp.concatenate([plan[None], jnp.clip(plan + noise, -problem.limit, problem.limit)])
        runs, costs = jax.vmap(lambda p: inner.update(state.inner.with_plan(p), problem))(starts)
        best = jnp.argmin(jnp.where(jnp.isfinite(costs), costs, jnp.inf))
        return MultistartState(jax.tree.map(lambda a: a[best], runs), key), costs[best]

    return Optimizer(init, update, never_worse=inner.never_worse)  # the first start is the warm start


def shift(plan):
    """``plan`` (H, n) a step on: its commands from the second, the last repeated (a receding
    horizon's warm start)."""
    return jnp.concatenate([plan[1:], plan[-1:]])


def hybrid(sampler: Optimizer | None = None, refiner: Optimizer | None = None, n_starts: int = HYBRID_STARTS,
           spread: float = START_SPREAD, warm_start: str = "kept") -> Optimizer:
    """Sampling, then ``refiner`` (gradient, :func:`newton` or :func:`gauss_newton` steps) from
    ``n_starts`` starts (the sampled plan and copies of it perturbed by N(0, spread²) rad/s,
    refined in parallel by :func:`multistart`; one start: the refiner alone); keeps the best
    refined plan only where it lowers the exact cost. ``warm_start``: what the next update samples
    around, one of :data:`WARM_STARTS`: ``"kept"``, the plan kept (as warm-started by its caller);
    ``"sampled"``, the sampler's own last plan a step on (:func:`shift`), so that the sampler runs
    as it would alone and the refiner improves only what is executed. By default one iteration of
    :data:`HYBRID_SAMPLES` samples, then :data:`REFINER_STEPS` Adam steps from
    :data:`HYBRID_STARTS` starts, around the plan kept."""
    checks.one_of("warm_start", warm_start, WARM_STARTS)
    sampler = sampler or mppi(HYBRID_SAMPLES, n_iters=1)
    refiner = refiner or gradient(REFINER_STEPS, optax.adam(REFINER_RATE))
    if n_starts > 1:
        refiner = multistart(refiner, n_starts, spread)

    def init(key, horizon, n_u):
        return HybridState(sampler.init(key, horizon, n_u), refiner.init(key, horizon, n_u))

    def update(state: HybridState, problem: Problem):
        if warm_start == "kept":
            start = state.plan
        else:  # the sampler's own plan a step on; zeros after an update that failed
            own = shift(state.sampler.plan)
            start = jnp.where(jnp.all(jnp.isfinite(own)), own, 0.0)
        sampled, c_sampled = sampler.update(state.sampler.with_plan(start), problem)
        refined, c_refined = refiner.update(state.refiner.with_plan(sampled.plan), problem)
        if refiner.never_worse:  # no second rollout of the sampled plan: its cost goes unused
            return HybridState(sampled, refined), c_refined
        better = c_refined < c_sampled
        plan = jnp.where(better, refined.plan, sampled.plan)
        return HybridState(sampled, refined.with_plan(plan)), jnp.minimum(c_refined, c_sampled)

    return Optimizer(init, update)


# --- configuration: a frozen dataclass per optimizer, its fields the factory's arguments ----------

def _count(name: str, value, least: int = 1) -> int:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= least):
        raise checks.InvalidInput(f"{name} must be an integer >= {least}, got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class MPPIConfig:
    """:func:`mppi`'s settings."""

    n_samples: int = 256
    n_iters: int = 2
    noise: tuple = NOISE
    temperature: float = 0.3
    knots: int | None = None

    def __post_init__(self):
        _count("n_samples", self.n_samples), _count("n_iters", self.n_iters)
        checks.positive("temperature", self.temperature)
        if self.knots is not None:
            _count("knots", self.knots, 2)

    def make(self) -> Optimizer:
        return mppi(self.n_samples, self.n_iters, self.noise, self.temperature, self.knots)


@dataclasses.dataclass(frozen=True)
class GradientConfig:
    """:func:`gradient`'s settings: ``n_steps`` Adam steps at ``learning_rate``."""

    n_steps: int = 10
    learning_rate: float = 0.05
    keep_moments: bool = False

    def __post_init__(self):
        _count("n_steps", self.n_steps), checks.positive("learning_rate", self.learning_rate)

    def make(self) -> Optimizer:
        return gradient(self.n_steps, optax.adam(self.learning_rate), self.keep_moments)


@dataclasses.dataclass(frozen=True)
class NewtonConfig:
    """:func:`newton`'s settings."""

    n_steps: int = 1
    dampings: tuple = DAMPINGS

    def __post_init__(self):
        _checked_steps(self.n_steps)

    def make(self) -> Optimizer:
        return newton(self.n_steps, self.dampings)


@dataclasses.dataclass(frozen=True)
class GaussNewtonConfig(NewtonConfig):
    """:func:`gauss_newton`'s settings."""

    def make(self) -> Optimizer:
        return gauss_newton(self.n_steps, self.dampings)


#: What refines a sampled plan: a config of these.
Refiner = GradientConfig | NewtonConfig | GaussNewtonConfig


@dataclasses.dataclass(frozen=True)
class MultistartConfig:
    """:func:`multistart`'s settings: ``inner`` (a config) from ``n_starts`` starts."""

    inner: Refiner = GradientConfig()
    n_starts: int = 8
    spread: float = START_SPREAD

    def __post_init__(self):
        _count("n_starts", self.n_starts)

    def make(self) -> Optimizer:
        return multistart(self.inner.make(), self.n_starts, self.spread)


@dataclasses.dataclass(frozen=True)
class HybridConfig:
    """:func:`hybrid`'s settings: ``sampler``, then ``refiner`` (None: the sampler alone) from
    ``n_starts`` starts, the next sampling around ``warm_start``. The defaults: see :data:`HYBRID_SAMPLES`."""

    sampler: MPPIConfig = MPPIConfig(HYBRID_SAMPLES, n_iters=1)
    refiner: Refiner | None = GradientConfig(REFINER_STEPS, REFINER_RATE)
    n_starts: int = HYBRID_STARTS
    spread: float = START_SPREAD
    warm_start: str = "kept"

    def __post_init__(self):
        _count("n_starts", self.n_starts)
        checks.one_of("warm_start", self.warm_start, WARM_STARTS)

    def make(self) -> Optimizer:
        if self.refiner is None:
            return self.sampler.make()
        return hybrid(self.sampler.make(), self.refiner.make(), self.n_starts, self.spread, self.warm_start)


#: Every optimizer's config type, by name.
CONFIGS = {"mppi": MPPIConfig, "gradient": GradientConfig, "newton": NewtonConfig, "gauss_newton": GaussNewtonConfig,
           "multistart": MultistartConfig, "hybrid": HybridConfig}
OPTIMIZERS = tuple(CONFIGS)
#: The optimizer a planner runs unless told: its preset's hybrid.
DEFAULT = "hybrid"


def name_of(cfg) -> str:
    """The name (in :data:`CONFIGS`) of the optimizer that config ``cfg`` makes."""
    return next(name for name, kind in CONFIGS.items() if type(cfg) is kind)


def check(optimizer):
    """``optimizer`` as given where it is a name of :data:`OPTIMIZERS` or a config of
    :data:`CONFIGS`; anything else is refused with its value."""
    if isinstance(optimizer, str):
        return checks.one_of("optimizer", optimizer, OPTIMIZERS)
    if not isinstance(optimizer, tuple(CONFIGS.values())):
        raise checks.InvalidInput(f"optimizer must be a name ({', '.join(OPTIMIZERS)}) or a config of "
                                  f"cfjax.optimizers, got {optimizer!r}")
    return optimizer


def config(name: str, **fields):
    """The config of optimizer ``name`` (one of :data:`OPTIMIZERS`) with ``fields`` set."""
    kind = CONFIGS[checks.one_of("optimizer", name, OPTIMIZERS)]
    known = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise checks.InvalidInput(f"unknown {name} setting {unknown[0]!r}; accepted: {', '.join(sorted(known))}")
    return kind(**fields)
