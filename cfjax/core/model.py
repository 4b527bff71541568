"""The dynamic complementarity-free contact model, eqs. (1)–(9) of the paper, in pure JAX.

Velocities are v = [v_o (6: linear in world, angular in body frame, as MuJoCo's free joint),
v_r (the robot's n joints)]. With Q = blkdiag(M_o/h², K_v/h) and b = [τ_o + M_o v_o/h; K_v u] (eq. 3),

    β = max(−h K (J̃ Q⁻¹ b + φ̃) − D J̃ Q⁻¹ b / h, 0)              (8)
    v⁺ = Q⁻¹ b / h + Q⁻¹ J̃ᵀ β / h²                                (9)

and the pose is integrated semi-implicitly with v⁺ (quaternions on the unit sphere).

K and D. Taken literally (scalars times I) the paper's K = 0.55, D = 0.15 depend on its
implementation's units; here the gains are built from the rows' coupling A = J̃ Q⁻¹ J̃ᵀ
(:func:`contact_gains`) so that their parameters are dimensionless:

* ``"rowsum"`` (default, κ = 2, d = 0): K = κ / Σ_s |A_rs|, D = d h² / Σ_s |A_rs|. Each row's
  correction is normalised by everything that moves with it (the other rows of the same cone,
  the other contacts of the same face), so κ does not depend on the number of contacts. Since
  Σ|A_rs| over-counts the coupling, κ ≈ 2 is about dead-beat: the cube rests 0.4 mm deep.
* ``"contact"``: ``"rowsum"``'s largest Σ_s |A_rs| over a contact's n_d rows, for each of them:
  one gain per cone, so that at rest its rows' tangential impulses cancel. With a gain per row, an
  object whose contacts are not symmetric about its centre of mass creeps at rest
  (``benchmarks/at_rest.py``).
* ``"touching"``: ``"contact"``'s, the row sums taken over the rows of contacts within
  :data:`TOUCHING` (and the row itself). Many contacts near but not on the object (a hand's
  fingers within the query's margin) otherwise weaken every row they couple with: a cube resting
  on the LEAP hand's palm, with the fingers curled round it, sank 6 mm in ten steps.
* ``"diagonal"``: K = κ / A_rr, D = d h² / A_rr (each row's own effective mass).
* ``"literal"``: K = κ I, D = d I, the paper's form.

Friction (``Params.cf_model``). In the paper's model (``"paper"``) a row's friction comes only
from the difference of opposite rows' predicted gaps, so a tangential load needs a standing slip:
on a tray tilted below the friction angle the object creeps (``benchmarks/incline.py``). The
``"sticking"`` variant adds one closed-form pass after eq. (9). With F = μ J_t, each contact's
tangential Jacobian along (t1, t2) recovered from its cone rows, ℓ₁ the first pass's friction in
F's units (its impulse Fᵀ ℓ₁) and v the step's starting velocity, it takes the friction that
leaves every contact at once (1 − σ) of the slip it started the step with,

    ℓ = ℓ₁ − h² G F (v⁺ − (1 − σ) v),   G = (F Q⁻¹ Fᵀ + ε)⁻¹,

scales the contacts' ℓ together back onto their cone where it leaves it (Σ_c g(ℓ_c) ≤ Σ_c λ_n,c:
g the gauge of the rows' own cone, the pyramid MuJoCo also uses, λ_n,c the first pass's normal
impulse Σ β of contact c; a contact without load gets no friction), and adds Q⁻¹ Fᵀ (ℓ − ℓ₁) / h².
The cone is the contacts' together because a tangential load rocks the object onto its downhill
contacts within the step, which one cone per contact would cap at the uphill contacts' load: it
held the cube only to tan θ ≈ 0.6 μ. The normal impulses stay the paper's; nothing is iterated.

σ (``Params.stick``, :data:`STICK` by default; dimensionless) is the fraction of a slip taken
off per step. The slip a step's load would start (gravity on a slope, the tray's push) is
cancelled whole, so an object at rest holds below the friction angle at any σ; a slip the object
already has loses σ of itself per step inside the cone (at the cone's edge, Coulomb's μ λ_n), as
a soft contact's friction damps a slip at its time constant rather than stopping it at once. σ =
1 stops it in one step. σ = 0.3 predicts MuJoCo's protocol motion nearer than σ = 1, but at μ =
0.9 it slides 8° above the friction angle 47 % faster than Coulomb (MuJoCo: 22 %), so σ = 1 stays
(``benchmarks/prediction.py --sticks``, ``benchmarks/incline.py --stick``, RESULTS §2).
(A diagonal G, like the rows' K, left 25–40 % of a cube's slip each step: it crept.)
"""

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks
from cfjax.core._pytree import pytree_dataclass, static
from cfjax.core.rotations import quat_integrate

GRAVITY = (0.0, 0.0, -9.81)
SCALINGS = ("rowsum", "contact", "diagonal", "literal", "touching")
#: ``"touching"``: rows of contacts this near (m) count in each other's row sums.
TOUCHING = 1e-3
#: The CF models: the paper's (viscous friction) and the sticking variant.
MODELS = ("paper", "sticking")
#: The sticking pass's σ: the fraction of a contact's slip it takes off per step inside the cone
#: (a new slip is cancelled whole): 1 stops a slip in one step.
STICK = 1.0
#: Tikhonov term of the sticking pass's solve, relative to its largest diagonal entry: slip modes
#: a thousand times softer than the stiffest (the arm's own, under the object) are left alone.
SLIP_REGULARISATION = 1e-3
#: φ̃ of a padding row (m): far enough that it never acts.
PAD_DIST = 1.0
#: The contact stiffness κ of the default ``"rowsum"`` scaling: about dead-beat.
KAPPA = 2.0
#: Steps of a frozen-contact rollout unrolled into one loop iteration: a short horizon runs as
#: straight-line code, without a loop's per-step overhead.
UNROLL = 6


@pytree_dataclass
class Contacts:
    """Padded contact description (a pytree; batch it with vmap), made by ``cfjax.contacts``.

    Attributes:
      phi: (n_contacts * n_d,) φ̃: signed distance of each row's contact (m); padding rows
        :data:`PAD_DIST`.
      J: (n_contacts * n_d, 6 + n) J̃ over [v_o, v_r] (n the robot's joints); zero for padding.
      normal: (n_contacts, 6 + n) normal Jacobian J_n of each contact (zero for padding).
      active: (n_contacts,) whether a slot holds a real contact.
      n_found: contacts found within the margin (may exceed n_contacts).
      n_d: cone faces per contact.
    """

    phi: jax.Array
    J: jax.Array
    normal: jax.Array
    active: jax.Array
    n_found: jax.Array
    n_d: int = static(4)

    @property
    def n_dropped(self):
        """Contacts found but not kept (beyond the padded size)."""
        return jnp.maximum(self.n_found - self.active.shape[-1], 0)


@pytree_dataclass
class Params:
    """Model parameters.

    Attributes:
      h: time step (s), the scene's control period (:meth:`of`).
      K_v: joint velocity-impedance gain of eq. (1), N m s/rad (scalar: times I); :meth:`of`
        takes the plant's velocity-actuator gains: with h K_v ≫ the arm's inertia, eq. (1) is the
        quasi-static response of that controller. (The paper's 0.5 makes the arm yield ~1 rad/s
        under a 0.1 kg object here.)
      kappa: stiffness κ (dimensionless unless ``scaling="literal"``).
      damping: damping d (dimensionless unless ``scaling="literal"``).
      smoothing: None for the exact max; s > 0 for softplus(s x)/s (differentiable).
      scaling: how K and D are built, one of :data:`SCALINGS`.
      cf_model: the paper's model or the sticking variant, one of :data:`MODELS`.
      stick: the variant's σ, the fraction of a contact's slip it takes off per step (dimensionless).
    """

    h: float
    K_v: tuple
    kappa: float = KAPPA
    damping: float = 0.0
    smoothing: float | None = static(None)
    scaling: str = static("rowsum")
    cf_model: str = static("paper")
    stick: float = STICK

    @staticmethod
    def of(scene, **kw) -> "Params":
        """The parameters for ``scene``: its control period, its arm's gains, its contact
        stiffness, its gains' scaling, its CF model and the variant's σ; ``kw`` override."""
        return Params(**({"h": scene.period, "K_v": tuple(scene.kv), "kappa": scene.kappa, "cf_model": scene.cf_model,
                          "scaling": scene.scaling, "stick": scene.stick} | kw))


@pytree_dataclass
class Body:
    """The object's inertial data: mass (kg), principal inertia (3,) (kg m²), gravity (3,) (m/s²)."""

    mass: jax.Array
    inertia: jax.Array
    gravity: jax.Array

    @staticmethod
    def of(scene, gravity=GRAVITY) -> "Body":
        return Body(jnp.asarray(scene.mass), jnp.asarray(scene.inertia), jnp.asarray(gravity, dtype=float))

    def M(self):
        """(6,) diagonal of the object's mass matrix in free-joint coordinates."""
        return jnp.concatenate([jnp.full(3, self.mass), self.inertia])

    def tau(self, v_o):
        """(6,) non-contact generalised force: gravity and −ω × Iω (body frame)."""
        w = v_o[3:]
        return jnp.concatenate([self.mass * self.gravity, -jnp.cross(w, self.inertia * w)])


@pytree_dataclass
class State:
    """System state.

    Attributes:
      q_o: (7,) object position (m) and unit quaternion (w, x, y, z) of its centre-of-mass frame.
      v_o: (6,) object linear velocity (world, m/s) and angular velocity (body, rad/s).
      q_r: (n,) joint positions (rad) of the robot's n joints.
      v_r: (n,) joint velocities (rad/s).
    """

    q_o: jax.Array
    v_o: jax.Array
    q_r: jax.Array
    v_r: jax.Array

    @staticmethod
    def from_mujoco(qpos, qvel) -> "State":
        """From MuJoCo's qpos (n + 7: arm, object) and qvel (n + 6: arm, object)."""
        return State(q_o=qpos[..., -7:], v_o=qvel[..., -6:], q_r=qpos[..., :-7], v_r=qvel[..., :-6])

    def qpos(self):
        return jnp.concatenate([self.q_r, self.q_o], axis=-1)

    def qvel(self):
        return jnp.concatenate([self.v_r, self.v_o], axis=-1)


def _as_matrix_or_vector(x, n):
    x = jnp.asarray(x, dtype=float)
    return jnp.full(n, x) if x.ndim == 0 else x


def _apply(G, x):
    """G x for G a scalar, a diagonal (vector) or a matrix."""
    return G @ x if jnp.ndim(G) == 2 else G * x


def assemble_Q_b(M_o, tau_o, v_o, K_v, u, h):
    """Q (6 + n, 6 + n) and b (6 + n,) of eq. (3), for an arm of n joints.

    Args:
      M_o: (6, 6) or (6,) diagonal object mass matrix; tau_o: (6,) non-contact force;
      v_o: (6,) object velocity; K_v: scalar, (n,) or (n, n) impedance gain; u: (n,) joint
      velocity command (rad/s); h: time step (s).
    """
    M = jnp.asarray(M_o, dtype=float)
    M = jnp.diag(M) if M.ndim == 1 else M
    Kv = _as_matrix_or_vector(K_v, u.shape[0])
    Kv = jnp.diag(Kv) if Kv.ndim == 1 else Kv
    n_o, n_r = M.shape[0], Kv.shape[0]
    Q = jnp.zeros((n_o + n_r, n_o + n_r)).at[:n_o, :n_o].set(M / h**2).at[n_o:, n_o:].set(Kv / h)
    b = jnp.concatenate([tau_o + M @ v_o / h, Kv @ u])
    return Q, b


def _resolve(qinv, b, J, phi, h, K, D, smoothing):
    """Eqs. (8)–(9) with ``qinv(x) = Q⁻¹ x``. Returns (v⁺, β) (β (R,) impulses, N s)."""
    free = qinv(b)
    Jf = J @ free
    x = -h * _apply(K, Jf + phi) - _apply(D, Jf / h)
    beta = jax.nn.relu(x) if smoothing is None else jax.nn.softplus(smoothing * x) / smoothing
    return free / h + qinv(J.T @ beta) / h**2, beta


def next_velocity(Q, b, J, phi, *, h, K, D, smoothing=None):
    """v⁺ of eq. (9), computed literally with the K and D given.

    Args:
      Q: (n, n) matrix or (n,) diagonal; b: (n,); J: (R, n) J̃; phi: (R,) φ̃ (m); h: time step (s);
      K, D: scalars (times I), (R,) diagonals or (R, R) matrices; smoothing: None for the exact
      max, s > 0 for softplus(s x)/s.
    """
    Q = jnp.asarray(Q)
    qinv = (lambda x: x / Q) if Q.ndim == 1 else (lambda x: jnp.linalg.solve(Q, x))
    return _resolve(qinv, b, J, phi, h, K, D, smoothing)[0]


def q_diag(params: Params, body: Body, n_r: int):
    """(6 + n_r,) diagonal of Q, for an arm of ``n_r`` joints."""
    Kv = _as_matrix_or_vector(params.K_v, n_r)
    return jnp.concatenate([body.M() / params.h**2, Kv / params.h])


def contact_gains(params: Params, J, Qd, n_d: int, phi=None):
    """K and D (each (R,) diagonal, or scalars for ``"literal"``) for J̃ (R, 6 + n) of contacts of
    ``n_d`` rows each and Q's diagonal; ``"touching"`` reads the rows' φ̃ (R,) too."""
    if params.scaling == "literal":
        return jnp.asarray(params.kappa), jnp.asarray(params.damping)
    A = (J / Qd) @ J.T
    if params.scaling == "touching":  # the row sums over the rows in touch, and the row itself
        A = jnp.abs(A) * (phi <= TOUCHING)[None, :] + jnp.diag(jnp.abs(jnp.diagonal(A)) * (phi > TOUCHING))
    scale = jnp.diagonal(A) if params.scaling == "diagonal" else jnp.abs(A).sum(axis=1)
    if params.scaling in ("contact", "touching"):
        scale = jnp.repeat(scale.reshape(-1, n_d).max(axis=1), n_d)
    inv = jnp.where(scale > 0, 1.0 / jnp.where(scale > 0, scale, 1.0), 0.0)
    return params.kappa * inv, params.damping * params.h**2 * inv


def _cone_directions(n_d: int):
    """(n_d, 2) each cone row's tangent direction (cos, sin) in its contact's (t1, t2) basis
    (``cfjax.contacts``: rows J_n − μ (cos a t1 + sin a t2) J, a = 2π j / n_d)."""
    a = 2 * np.pi * np.arange(n_d) / n_d
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def _spd_inverse(A):
    """A⁻¹ of a small symmetric positive-definite (n, n) matrix by the sweep operator, one pivot
    after another: plain array operations that XLA fuses, where a LAPACK call per matrix of a
    large batch is slow on a CPU."""
    for k in range(A.shape[0]):
        d, col, row = A[k, k], A[:, k], A[k, :]
        A = (A - jnp.outer(col, row) / d).at[k, :].set(row / d).at[:, k].set(col / d).at[k, k].set(-1.0 / d)
    return -A


def sticking_gains(params: Params, contacts: Contacts, Qd):
    """The sticking pass's F (2 n_contacts, 6 + n) = μ J_t, each contact's (t1, t2) rows, and its
    gain G (2 n_contacts, 2 n_contacts) = (F Q⁻¹ Fᵀ + ε)⁻¹, for contacts with cone rows J̃ and
    normals J_n and Q's diagonal (ε: :data:`SLIP_REGULARISATION` of the largest diagonal entry;
    padding rows and columns zero)."""
    n_c, n_d = contacts.normal.shape[0], contacts.n_d
    slip = contacts.normal[:, None] - contacts.J.reshape(n_c, n_d, -1)  # μ d_j J of each row
    F = jnp.einsum("kj,cjv->ckv", np.linalg.pinv(_cone_directions(n_d)), slip).reshape(2 * n_c, -1)
    A = (F / Qd) @ F.T
    diag = jnp.diagonal(A)
    used = diag > 0
    G = _spd_inverse(A + jnp.diag(jnp.where(used, SLIP_REGULARISATION * diag.max(), 1.0)))
    return F, jnp.where(used[:, None] & used[None], G, 0.0)


def _stick(qinv, v, v0, beta, F, G, n_d, h, sigma):
    """The sticking pass after eq. (9), from the first pass's v⁺ ``v`` and the step's starting
    velocity ``v0``: (v⁺, its extra generalised impulse Fᵀ (ℓ − ℓ₁), N s)."""
    b = beta.reshape(-1, n_d)
    C = _cone_directions(n_d)
    normal, first = b.sum(axis=1), -b @ C  # λ_n and ℓ₁ per contact
    want = first - (h**2 * (G @ (F @ (v - (1 - sigma) * v0)))).reshape(-1, 2)
    # the cone's gauge (1 on its boundary): the largest projection on its facets' normals
    facets = (np.roll(C, -1, axis=0) + C) / (2 * np.cos(np.pi / n_d) ** 2)
    want = jnp.where((normal > 0)[:, None], want, 0.0)  # no load, no friction
    gauge = (jnp.max(want @ facets.T, axis=1) if n_d > 2 else jnp.abs(want[:, 0])).sum()
    over = gauge > normal.sum()  # outside the contacts' cone: scaled back onto it
    ell = want * jnp.where(over, normal.sum() / jnp.where(over, gauge, 1.0), 1.0)
    extra = F.T @ (ell - first).reshape(-1)
    return v + qinv(extra) / h**2, extra


def _gains(params, contacts, Qd):
    """What a step needs of ``contacts`` beyond J̃ and φ̃: K, D and, for the sticking variant,
    (F, G) (else None)."""
    K, D = contact_gains(params, contacts.J, Qd, contacts.n_d, contacts.phi)
    return K, D, sticking_gains(params, contacts, Qd) if params.cf_model == "sticking" else None


def step(params: Params, body: Body, state: State, u, contacts: Contacts) -> State:
    """One step of length h: the state after commanding joint velocities ``u`` (n,)."""
    return step_with_torque(params, body, state, u, contacts)[0]


def step_with_torque(params: Params, body: Body, state: State, u, contacts: Contacts):
    """:func:`step`, and the contacts' mean torque on the arm's joints over the step (n,) (N m:
    the arm's part of the contacts' impulse over h, J̃_rᵀ β / h with the paper's model, what the
    FR3 reports as its external torques)."""
    Qd = q_diag(params, body, state.v_r.shape[-1])
    x, impulse = _step(params, body, Qd, _gains(params, contacts, Qd), state, u, contacts.J, contacts.phi, contacts.n_d)
    return x, impulse[6:] / params.h


def _step(params, body, Qd, gains, state, u, J, phi, n_d):
    """One step; returns (the state after it, the contacts' generalised impulse (6 + n,), N s)."""
    h, (K, D, sticking) = params.h, gains
    qinv = lambda x: x / Qd
    b = jnp.concatenate([body.tau(state.v_o) + body.M() * state.v_o / h, Qd[6:] * h * u])
    v, beta = _resolve(qinv, b, J, phi, h, K, D, params.smoothing)
    impulse = J.T @ beta
    if sticking is not None:
        v, extra = _stick(qinv, v, jnp.concatenate([state.v_o, state.v_r]), beta, *sticking, n_d, h, params.stick)
        impulse = impulse + extra
    v_o, v_r = v[:6], v[6:]
    q_o = jnp.concatenate([state.q_o[:3] + h * v_o[:3], quat_integrate(state.q_o[3:], v_o[3:], h)])
    return State(q_o=q_o, v_o=v_o, q_r=state.q_r + h * v_r, v_r=v_r), impulse


def rollout(params: Params, body: Body, state: State, us, contacts: Contacts, update_phi: bool = False,
            requery=None):
    """Roll out commands ``us`` (H, n) from ``state`` with ``contacts`` queried there.

    By default the contacts stay frozen (the paper's planning model). With ``update_phi`` the
    distances follow the predicted motion to first order, φ_i ← φ_i + h J_n,i v⁺, while J̃ stays
    frozen. With ``requery`` (a pure ``qpos -> Contacts``, e.g. from
    ``cfjax.contacts.face_contacts``) the contacts of every later step are queried again at the
    predicted state. Returns the states after each step (stacked, H).
    """
    Qd = q_diag(params, body, state.v_r.shape[-1])
    gains = _gains(params, contacts, Qd)
    if requery is not None:
        # Recomputed in the backward pass rather than stacked: on a GPU the per-step residuals'
        # kernels cost more than the step (benchmarks/RESULTS.md §14); on a CPU it is a wash.
        @jax.checkpoint
        def f(s, u):
            c = requery(s.qpos())
            s2 = _step(params, body, Qd, _gains(params, c, Qd), s, u, c.J, c.phi, c.n_d)[0]
            return s2, s2

        first = _step(params, body, Qd, gains, state, us[0], contacts.J, contacts.phi, contacts.n_d)[0]
        _, rest = jax.lax.scan(f, first, us[1:])
        return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)

    def f(carry, u):
        s, phi = carry
        s2 = _step(params, body, Qd, gains, s, u, contacts.J, phi, contacts.n_d)[0]
        if update_phi:
            v = jnp.concatenate([s2.v_o, s2.v_r])
            phi = phi + jnp.repeat(params.h * (contacts.normal @ v), contacts.n_d)
        return (s2, phi), s2

    _, traj = jax.lax.scan(f, (state, contacts.phi), us, unroll=UNROLL)
    return traj


def check_state(state: State) -> State:
    """Validate a concrete (host) state: shapes, finite values, a unit quaternion (renormalised
    when within 1e-3). Raises :class:`cfjax.checks.InvalidInput` naming the bad value."""
    q_o = checks.finite("object pose q_o", state.q_o, (7,))
    quat = checks.unit_quaternion("object quaternion", q_o[3:])
    n = jnp.size(state.q_r)
    return State(
        q_o=jnp.concatenate([jnp.asarray(q_o[:3]), jnp.asarray(quat)]),
        v_o=jnp.asarray(checks.finite("object velocity v_o", state.v_o, (6,))),
        q_r=jnp.asarray(checks.finite("joint positions q_r", state.q_r, (n,))),
        v_r=jnp.asarray(checks.finite("joint velocities v_r", state.v_r, (n,))),
    )
