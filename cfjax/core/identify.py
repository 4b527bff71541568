"""Calibrate the CF model from logged motion: friction, mass, inertia, centre of mass and κ.

The fit minimises the CF model's multi-step prediction error over short segments of the logs
(``cfjax.logs``), by ``jax.grad`` and Adam::

    fit = identify.fit(scene, [logs.load("run.npz")])
    print(fit.table())
    identify.save("fitted.json", fit)
    ctrl = Controller(identify.apply(scene, identify.load("fitted.json")), "x+90")

Each segment starts from the logged state at a control step (the object's pose and velocity from
a local quadratic fit of the poses around it) and predicts ``horizon`` steps with the arm moved as
logged, so only the object's dynamics is fitted; the tray's face contacts are re-queried at every
predicted pose (``cfjax.contacts.face_contacts``, exact kinematics). The residuals are the poses
at the camera's times and, where the log has them, the external joint torques.

What the data can tell (:attr:`Fit.identifiable` says it per parameter):

* The CF object's motion under a prescribed tray is the same for any common scale of its mass and
  inertia (Q, K and β all scale with it). So the mass comes only from the torques it puts on the
  arm (``tau_ext``); without them it stays nominal and the inertia is fitted as the nominal mass
  times its fitted radii of gyration.
* Parameters are fitted in forms that keep them physical: log μ, log m, log κ, and the inertia as
  m (b + c, a + c, a + b) with log a, b, c (the mass's second moments along the principal axes),
  which keeps the triangle inequality.
* The loss is Cauchy's (:data:`ROBUST`) over whitened residuals (:data:`SIGMA`); each segment's
  start velocity is fitted with the parameters, so that a noisy start does not pass for physics.
* Uncertainty: the Laplace approximation (Gauss–Newton curvature scaled by the residuals' variance,
  the start velocities marginalised, segments taken ``horizon`` apart so that no pose counts
  twice). It counts the noise, not the model's own error against the plant: see
  ``benchmarks/RESULTS.md`` for how far the CF model's best parameters are from MuJoCo's. A parameter whose relative
  standard deviation exceeds :data:`UNIDENTIFIABLE` is reported as not identifiable from the log,
  and not fitted (kept nominal; the inertia keeps the nominal radii of gyration, so it follows a
  fitted mass); :meth:`Fit.seconds_for` says how many seconds of such motion would pin it.
"""

import dataclasses
import hashlib
import json
import time
from pathlib import Path

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax

from cfjax.core import checks, model, report
from cfjax.core.contacts import face_contacts
from cfjax.core.logs import Log
from cfjax.core.rotations import axis_angle, quat_conj, quat_mul, quat_to_mat

#: The fitted parameters, in the order of every table.
PARAMETERS = ("friction", "mass", "inertia", "com", "kappa")
#: Steps predicted per segment (0.2 s at 50 Hz).
HORIZON = 10
#: CF model steps per control period in the fit's predictions: one, the planner's model. In
#: shorter steps the model creeps less below the friction angle and slides at Coulomb's
#: acceleration just above it (``benchmarks/incline.py --substeps``), but on MuJoCo's plants the
#: fitted friction is no nearer theirs (``benchmarks/calibration.py --substeps``).
SUBSTEPS = 1
#: Half-width (s) of the window of poses that gives a segment's start pose and velocity.
WINDOW = 0.06
#: Scales of the residuals: pose position (m), orientation (rad), joint torque (N m).
SIGMA = {"position": 1e-3, "orientation": np.deg2rad(1.0), "torque": 0.05}
#: A parameter whose standard deviation over its value (or over 1 cm for the centre of mass) is
#: larger than this is not identifiable from the log.
UNIDENTIFIABLE = 0.25
#: A segment is used only while the object is within this of the tray's top face (m).
NEAR_TRAY = 0.02
#: Least motion in a log to fit anything: segments (each ``horizon`` steps).
MIN_SEGMENTS = 5
#: The unit of the fitted start-velocity corrections (m/s, rad/s), so that one learning rate suits them.
VELOCITY_UNIT = 0.1
#: The values a fit may hold (inclusive): an object a tray can carry (the FR3's payload is 3 kg),
#: and a κ within 50 times the paper's either way.
LIMITS = {"friction": (0.01, 3.0), "mass": (1e-3, 5.0), "inertia": (1e-9, 0.5), "com": (-0.1, 0.1), "kappa": (0.04, 100.0)}
#: Adam iterations that fit the segments' start velocities for a prediction error, at most.
PREDICTION_ITERATIONS = 100
#: Residuals (whitened) beyond this count less (Cauchy's loss): impacts the CF model does not
#: resolve should not pull the parameters.
ROBUST = 3.0


@dataclasses.dataclass(frozen=True)
class Physical:
    """The parameters of the CF model that describe the object and its contact.

    Attributes: friction μ; mass (kg); inertia (3,) principal moments (kg m²); com (3,) the centre
    of mass in the mesh's body frame, from the nominal one (m); kappa: the contact stiffness κ.
    """

    friction: float
    mass: float
    inertia: tuple
    com: tuple
    kappa: float

    @staticmethod
    def nominal(scene) -> "Physical":
        return Physical(float(scene.friction), float(scene.mass), tuple(map(float, scene.inertia)), (0.0, 0.0, 0.0),
                        float(model.Params.of(scene).kappa))

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


def _moments(inertia):
    """The mass's second moments (a, b, c) per unit mass from principal moments (any mass): I = b + c, ..."""
    I = jnp.asarray(inertia)
    return 0.5 * (I.sum() - 2 * I)


def _to_free(p: Physical) -> dict:
    a = np.asarray(_moments(np.asarray(p.inertia) / p.mass))
    if np.any(a <= 0):
        raise checks.InvalidInput(f"inertia {list(p.inertia)} breaks the triangle inequality (no body has it)")
    return {"friction": jnp.log(p.friction), "mass": jnp.log(p.mass), "inertia": jnp.log(jnp.asarray(a)),
            "com": jnp.asarray(p.com, float), "kappa": jnp.log(p.kappa)}


def _from_free(th: dict):
    """(μ, m, I (3,), c (3,), κ) as arrays, from the free parameters."""
    m, a = jnp.exp(th["mass"]), jnp.exp(th["inertia"])
    inertia = m * jnp.stack([a[1] + a[2], a[0] + a[2], a[0] + a[1]])
    return jnp.exp(th["friction"]), m, inertia, th["com"], jnp.exp(th["kappa"])


def _physical(th) -> Physical:
    mu, m, inertia, c, kappa = (np.asarray(x, float) for x in _from_free(th))
    return Physical(float(mu), float(m), tuple(inertia.tolist()), tuple(c.tolist()), float(kappa))


# --- segments: what one prediction starts from and is compared with ---------------------------------

def _rotvec(q):
    """Rotation vector (3,) of unit quaternion(s) (..., 4), the short way round."""
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, q[..., 1:] / np.maximum(s, 1e-12) * angle, 2 * q[..., 1:])


def _pose_at(log: Log, t: float):
    """Pose (7,) and velocity (6,: linear world, angular body) at ``t`` from a quadratic fit of
    the poses within :data:`WINDOW`; None with fewer than 4 poses there."""
    near = np.flatnonzero(np.abs(log.pose_t - t) <= WINDOW)
    if len(near) < 4:
        return None
    dt = log.pose_t[near] - t
    A = np.stack([np.ones_like(dt), dt, dt**2], axis=1)
    ref = log.pose[near[np.argmin(np.abs(dt))], 3:]
    rel = _rotvec(np.asarray(quat_mul(np.asarray(quat_conj(ref))[None], log.pose[near, 3:])))
    coef, *_ = np.linalg.lstsq(A, np.concatenate([log.pose[near, :3], rel], axis=1), rcond=None)
    r0 = coef[0, 3:]
    angle = np.linalg.norm(r0)
    quat = np.asarray(quat_mul(ref, axis_angle(r0 / angle, angle) if angle > 0 else np.array([1.0, 0, 0, 0])))
    return np.concatenate([coef[0, :3], quat]), coef[1]


@dataclasses.dataclass(frozen=True)
class Segments:
    """Stacked segments (S of them) of ``horizon`` steps; frames padded to F per segment.

    Attributes:
      pose0: (S, 7) start pose; vel0: (S, 6) start velocity; q, dq: (S, H + 1, J) the logged arm;
      tau: (S, H, J) logged torques (zeros without); has_tau: whether the log had them;
      frame_step: (S, F) the step i of each frame (between predicted states i and i + 1);
      frame_frac: (S, F) where in it (0..1); frame_pose: (S, F, 7); frame_ok: (S, F) real frames.
      seconds: the logged time the segments cover.
    """

    pose0: np.ndarray
    vel0: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    has_tau: bool
    frame_step: np.ndarray
    frame_frac: np.ndarray
    frame_pose: np.ndarray
    frame_ok: np.ndarray
    seconds: float

    def __len__(self):
        return len(self.pose0)


def segments(scene, logs, horizon: int = HORIZON) -> Segments:
    """The segments of ``logs`` (a list of :class:`cfjax.logs.Log`), ``horizon`` steps apart."""
    h = scene.period
    kin = jax.jit(scene.robot.tray_kinematics(*scene.mount))
    has_tau = all(lg.tau_ext is not None for lg in logs)
    if any(lg.tau_ext is not None for lg in logs) and not has_tau:
        missing = [lg.name for lg in logs if lg.tau_ext is None]
        raise checks.InvalidInput(f"some logs have tau_ext and {', '.join(missing)} do not: give all or none")
    if all(len(lg.pose_t) < 2 for lg in logs):
        raise checks.InvalidInput(f"the logs hold {sum(len(lg.pose_t) for lg in logs)} object pose(s) in all: nothing to fit")
    out = []
    for lg in logs:
        dt = np.diff(lg.t)
        off = np.abs(dt - h) > 0.2 * h
        if np.any(off):
            k = int(np.argmax(off))
            raise checks.InvalidInput(f"{lg.name}: the joint readings must come every control period ({h} s, within 20 %); "
                                      f"t[{k + 1}] - t[{k}] = {dt[k]:.4g} s")
        for k in range(0, len(lg.t) - horizon, horizon):
            start = _pose_at(lg, lg.t[k])
            if start is None:
                continue
            t0, t1 = lg.t[k], lg.t[k + horizon]
            inside = np.flatnonzero((lg.pose_t > t0) & (lg.pose_t <= t1))
            if len(inside) < horizon // 2:
                continue
            T = np.asarray(kin(jnp.asarray(lg.q[k]))[0])
            local = (np.concatenate([start[0][None, :3], lg.pose[inside, :3]]) - T[:3, 3]) @ T[:3, :3]
            if np.any(np.abs(local[:, :2]) > scene.tray_half[:2] + NEAR_TRAY) or np.any(local[:, 2] < scene.tray_half[2] - NEAR_TRAY) \
                    or np.any(local[:, 2] > scene.tray_half[2] + 0.3):
                continue
            s = (lg.pose_t[inside] - t0) / h
            step = np.minimum(np.floor(s).astype(int), horizon - 1)
            tau = lg.tau_ext[k:k + horizon] if has_tau else np.zeros((horizon, lg.q.shape[1]))
            out.append((start[0], start[1], lg.q[k:k + horizon + 1], lg.dq[k:k + horizon + 1], tau, step, s - step,
                        lg.pose[inside]))
    if len(out) < MIN_SEGMENTS:
        total = sum(lg.duration for lg in logs)
        raise checks.InvalidInput(f"the logs ({total:.2f} s) give {len(out)} usable segments of {horizon} steps, fewer than "
                                  f"{MIN_SEGMENTS}: a segment needs the object on the tray and poses at least every "
                                  f"{2 * h:.3g} s over it (at least 4 within {WINDOW} s of its start)")
    n_frames = max(len(o[-1]) for o in out)  # every segment's frames padded to the most any has
    pad = lambda a: np.pad(a, [(0, n_frames - len(a))] + [(0, 0)] * (a.ndim - 1))
    out = [(*o[:5], pad(o[5]), pad(o[6]), pad(o[7]), np.arange(n_frames) < len(o[7])) for o in out]
    cols = [np.stack(c) for c in zip(*out)]
    return Segments(*cols[:5], has_tau, *cols[5:], seconds=len(out) * horizon * h)


# --- the prediction and its residuals ---------------------------------------------------------------

def _substeps(n) -> int:
    """``n`` model steps per period, refused unless a positive whole number."""
    if int(n) != n or n < 1:
        raise checks.InvalidInput(f"substeps must be at least 1, got {n}")
    return int(n)


def _inputs(scene, segs: Segments, substeps: int):
    """(the segments as arrays, the scene's constants): the data of :func:`_segment`."""
    kin = scene.robot.tray_kinematics(*scene.mount)
    data = {f.name: jnp.asarray(getattr(segs, f.name)) for f in dataclasses.fields(segs)
            if isinstance(getattr(segs, f.name), np.ndarray)}
    data["tray"] = jax.jit(jax.vmap(jax.vmap(kin)))(data["q"][:, :-1])  # the arm is prescribed: once, not per iteration
    consts = {"verts": jnp.asarray(scene.vertices), "half": jnp.asarray(scene.tray_half),
              "params": model.Params.of(scene, h=scene.period / substeps), "period": jnp.asarray(scene.period),
              "substeps": jnp.zeros(substeps),  # its length is the number of model steps per period
              "torque_weight": jnp.asarray(float(segs.has_tau))}
    return data, consts


def _segment(th, dv, d, consts):
    """Whitened residuals (R_s,) of one segment (:data:`SIGMA`): poses, then torques (zero without).

    ``th``: the free parameters (:func:`_to_free`); ``dv`` (6,): the correction to the segment's
    start velocity, in :data:`VELOCITY_UNIT` (each segment's is fitted with the parameters, so
    that a noisy start does not pass for physics).
    """
    mu, m, inertia, c, kappa = _from_free(th)
    params = consts["params"].replace(kappa=kappa)
    body = model.Body(m, inertia, jnp.asarray(model.GRAVITY))
    R0, v0 = quat_to_mat(d["pose0"][3:]), d["vel0"] + VELOCITY_UNIT * dv
    x = model.State(q_o=jnp.concatenate([d["pose0"][:3] + R0 @ c, d["pose0"][3:]]),
                    v_o=jnp.concatenate([v0[:3] + jnp.cross(R0 @ v0[3:], R0 @ c), v0[3:]]),
                    q_r=d["q"][0], v_r=d["dq"][0])

    def f(x, i):
        tray = jax.tree.map(lambda a: a[i], d["tray"])
        # the tray placed by the model's arm, to first order about the logged joints at the period's start
        query = face_contacts(consts["verts"] - c, consts["half"], lambda _: tray, mu)(x.qpos())
        u = (d["q"][i + 1] - d["q"][i]) / consts["period"]  # the arm moves as logged
        substep = lambda x, _: model.step_with_torque(params, body, x, u, query(x.qpos()))
        x2, tau = jax.lax.scan(substep, x, consts["substeps"])
        return x2.replace(q_r=d["q"][i + 1], v_r=d["dq"][i + 1]), (x2.q_o, tau.mean(0))

    _, (q_o, tau) = jax.lax.scan(f, x, jnp.arange(d["q"].shape[0] - 1))
    q_o = jnp.concatenate([x.q_o[None], q_o])  # (H + 1, 7), the centre of mass's pose
    a, b, t = q_o[d["frame_step"]], q_o[d["frame_step"] + 1], d["frame_frac"][:, None]
    quat = (1 - t) * a[:, 3:] + t * b[:, 3:]
    quat = quat / jnp.linalg.norm(quat, axis=1, keepdims=True)
    R = jax.vmap(quat_to_mat)(quat)
    pos = (1 - t) * a[:, :3] + t * b[:, :3] - R @ c  # the mesh frame's origin, as the camera sees it
    dq = jax.vmap(quat_mul)(d["frame_pose"][:, 3:], jax.vmap(quat_conj)(quat))
    e_rot = 2 * jnp.where(dq[:, :1] < 0, -1.0, 1.0) * dq[:, 1:]
    ok = d["frame_ok"][:, None]
    return jnp.concatenate([jnp.where(ok, (pos - d["frame_pose"][:, :3]) / SIGMA["position"], 0.0).ravel(),
                            jnp.where(ok, e_rot / SIGMA["orientation"], 0.0).ravel(),
                            (consts["torque_weight"] * (tau - d["tau"]) / SIGMA["torque"]).ravel()])


_residuals = jax.jit(jax.vmap(_segment, in_axes=(None, 0, 0, None)))
#: Adam's direction; the rate (cosine-decayed to zero) is applied in :func:`_update`.
_ADAM = optax.scale_by_adam()


@jax.jit
def _update(z, state, rate, mask, data, consts):
    """One Adam step on ``z = (th, dv)``; ``mask`` (1. or 0. per parameter) holds the others fixed.
    The free set is data, not structure: every fit of one log shares one compilation."""

    def loss(th, dv):
        th = {k: mask[k] * v + (1 - mask[k]) * jax.lax.stop_gradient(v) for k, v in th.items()}
        r = jax.vmap(_segment, in_axes=(None, 0, 0, None))(th, dv, data, consts)
        return jnp.mean(ROBUST**2 * jnp.log1p((r / ROBUST) ** 2))

    value, grad = jax.value_and_grad(loss, argnums=(0, 1))(*z)
    upd, state = _ADAM.update(grad, state)
    return jax.tree.map(lambda p, u: p - rate * u, z, upd), state, value


def _minimise(data, consts, th, dv, free, iterations, learning_rate, progress=None):
    """Adam on (th, dv), its rate decayed to zero (cosine); returns them and the final loss."""
    mask = {k: jnp.asarray(float(k in free)) for k in th}
    z, state, value = (th, dv), _ADAM.init((th, dv)), np.nan
    for i in range(iterations):
        rate = learning_rate * 0.5 * (1 + np.cos(np.pi * i / iterations))
        z, state, value = _update(z, state, rate, mask, data, consts)
        if progress is not None and (i % 25 == 0 or i == iterations - 1):
            progress(i, float(value))
    if not np.isfinite(float(value)):
        raise checks.InvalidInput("the fit diverged (non-finite prediction error); check the log's units (m, rad, s)")
    return z[0], z[1], float(value)


def prediction_error(scene, segs: Segments, p: Physical, iterations: int = PREDICTION_ITERATIONS,
                     substeps: int = SUBSTEPS, progress=None) -> dict:
    """Median position (mm) and orientation (deg) error of the poses the segments predict with
    ``p`` in ``substeps`` model steps per period (each segment's start velocity fitted to its
    poses in ``iterations`` Adam iterations; ``progress(i, loss)`` every 25), over every pose and
    at the last step."""
    data, consts = _inputs(scene, segs, _substeps(substeps))
    th = _to_free(p)
    _, dv, _ = _minimise(data, consts, th, jnp.zeros((len(segs), 6)), (), iterations, 0.02, progress)
    r = np.asarray(_residuals(th, dv, data, consts))
    F, ok = segs.frame_ok.shape[1], segs.frame_ok
    pos = r[:, : 3 * F].reshape(len(segs), F, 3) * SIGMA["position"] * 1e3
    rot = r[:, 3 * F: 6 * F].reshape(len(segs), F, 3) * np.rad2deg(SIGMA["orientation"])
    end = (np.arange(len(segs)), ok.sum(1) - 1)
    return {"position_mm": float(np.median(np.linalg.norm(pos, axis=2)[ok])),
            "orientation_deg": float(np.median(np.linalg.norm(rot, axis=2)[ok])),
            "final_position_mm": float(np.median(np.linalg.norm(pos[end], axis=1))),
            "final_orientation_deg": float(np.median(np.linalg.norm(rot[end], axis=1)))}


@jax.jit
def _jacobians(th, dv, data, consts):
    """Per segment, the residuals' Jacobians in every parameter (a dict like ``th``) and in its start velocity."""
    seg = lambda th, dv, d: _segment(th, dv, d, consts)
    return jax.vmap(jax.jacfwd(seg, argnums=(0, 1)), in_axes=(None, 0, 0))(th, dv, data)


def _covariance(segs, data, consts, th, dv, free):
    """Laplace's covariance of the free parameters (in :func:`_to_free`'s form, flattened in
    :data:`PARAMETERS`' order), the start velocities marginalised (a Schur complement per segment)."""
    Jth, Jv = jax.device_get(_jacobians(th, dv, data, consts))
    S, R = Jv.shape[:2]
    leaves = jax.tree.leaves(Jth)  # the order ravel_pytree flattens th in
    Jg = np.concatenate([j.reshape(S, R, -1) for j in leaves], axis=2)  # (S, R_s, p)
    names = jax.tree.leaves({k: np.full(np.shape(v), k in free) for k, v in th.items()})
    keep = np.concatenate([np.ravel(n) for n in names])
    Jg, Jv = Jg[..., keep], np.asarray(Jv)  # (S, R_s, p free), (S, R_s, 6)
    r = np.asarray(_residuals(th, dv, data, consts))
    C = np.einsum("srj,srk->sjk", Jv, Jv) + 1e-9 * np.eye(6)
    B = np.einsum("srp,srj->spj", Jg, Jv)
    H = np.einsum("srp,srq->pq", Jg, Jg) - np.einsum("spj,sjk,sqk->pq", B, np.linalg.inv(C), B)
    n_res = 6 * int(segs.frame_ok.sum()) + (segs.tau.size if segs.has_tau else 0)
    dof = max(n_res - int(keep.sum()) - 6 * len(segs), 1)
    # a direction the data does not see has (almost) no curvature: a tiny ridge makes its variance
    # huge instead of a pseudo-inverse's zero
    ridge = 1e-9 * max(np.trace(H) / len(H), 1e-12) * np.eye(len(H))
    cov = np.zeros((len(keep), len(keep)))
    cov[np.ix_(keep, keep)] = float((r**2).sum()) / dof * np.linalg.inv(H + ridge)
    return cov


def _std(th, cov) -> dict:
    """Standard deviations of the physical values, by the delta method through ``_from_free``."""
    flat, unravel = jax.flatten_util.ravel_pytree(th)
    physical = lambda z: dict(zip(PARAMETERS, _from_free(unravel(z))))
    G = np.asarray(jax.jacfwd(lambda z: jax.flatten_util.ravel_pytree(physical(z))[0])(flat))
    var = np.einsum("ij,jk,ik->i", G, cov, G)
    std = jax.flatten_util.ravel_pytree(physical(flat))[1](jnp.asarray(np.sqrt(np.maximum(var, 0))))
    return {k: np.asarray(v).tolist() if np.ndim(v) else float(v) for k, v in std.items()}


# --- the fit -----------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Fit:
    """A fit's result.

    Attributes:
      nominal, fitted: :class:`Physical`; std: the fitted values' standard deviations (same
      layout, NaN where not fitted); identifiable: per parameter, True or the reason it is not;
      error_before, error_after: :func:`prediction_error` with the nominal and fitted values;
      segments, seconds: the data used; fit_s: wall time; loss: the final mean squared residual;
      object: what it was fitted to (:func:`object_identity`).
    """

    nominal: Physical
    fitted: Physical
    std: dict
    identifiable: dict
    error_before: dict
    error_after: dict
    segments: int
    seconds: float
    fit_s: float
    loss: float
    object: dict = dataclasses.field(default_factory=dict)

    def relative_std(self, name) -> float:
        """The standard deviation over the value (the centre of mass: over 1 cm, the largest)."""
        s = np.max(np.asarray(self.std[name]) / (0.01 if name == "com" else np.abs(np.asarray(getattr(self.fitted, name)))))
        return float(s)

    def seconds_for(self, name, relative=0.1) -> float:
        """Seconds of motion like this log's that would give ``name`` to ``relative`` (the std
        shrinks as one over the root of the data)."""
        return float(self.seconds * (self.relative_std(name) / relative) ** 2)

    def table(self) -> str:
        rows = []
        for name in PARAMETERS:
            v, v0 = np.atleast_1d(getattr(self.fitted, name)), np.atleast_1d(getattr(self.nominal, name))
            s = np.atleast_1d(self.std[name])
            unit = {"friction": "", "mass": "kg", "inertia": "kg m²", "com": "m", "kappa": ""}[name]
            ok = self.identifiable[name]
            note = "" if ok is True else f"  (not fitted: {ok})"
            fmt = lambda a: ", ".join(f"{x:.4g}" for x in a)
            rows.append(f"{name:>9}  {fmt(v):>30} ± {fmt(s):<28} nominal {fmt(v0)} {unit}{note}")
        b, a = self.error_before, self.error_after
        rows.append(f"prediction error over {self.segments} segments ({self.seconds:.1f} s), median over poses: "
                    f"{b['position_mm']:.2f} mm, {b['orientation_deg']:.2f}° nominal -> {a['position_mm']:.2f} mm, "
                    f"{a['orientation_deg']:.2f}° fitted; at the last step {b['final_position_mm']:.2f} -> "
                    f"{a['final_position_mm']:.2f} mm; fit {self.fit_s:.1f} s")
        return "\n".join(rows)


def fit(scene, logs, horizon: int = HORIZON, iterations: int = 300, learning_rate: float = 0.02,
        parameters=PARAMETERS, substeps: int = SUBSTEPS, progress=None, phase=None) -> Fit:
    """Fit ``parameters`` (a subset of :data:`PARAMETERS`) of the CF model for ``scene`` to ``logs``,
    its predictions made in ``substeps`` model steps per control period (:data:`SUBSTEPS`).

    Each phase runs at most ``iterations`` Adam iterations: the fit (again without what the data
    cannot tell), then the prediction errors with the nominal and fitted values (their start
    velocities fitted in ``min(iterations, PREDICTION_ITERATIONS)``). ``phase(text)`` is called as
    each phase starts and ``progress(i, loss)`` every 25 iterations of it. Returns a :class:`Fit`;
    parameters the data cannot tell are kept at their nominal values and say why in
    ``Fit.identifiable``.
    """
    for name in parameters:
        checks.one_of("parameter", name, PARAMETERS)
    if int(horizon) < 2:
        raise checks.InvalidInput(f"horizon must be at least 2 steps, got {horizon}")
    if int(iterations) < 1:
        raise checks.InvalidInput(f"iterations must be at least 1, got {iterations}")
    substeps = _substeps(substeps)
    logs = list(logs)
    if not logs:
        raise checks.InvalidInput("no logs given")
    t_start = time.perf_counter()
    phase = phase or (lambda text: None)
    phase(f"cutting the logs into segments of {horizon} steps")
    segs = segments(scene, logs, horizon)
    nominal, why = Physical.nominal(scene), {}
    if "mass" in parameters and not segs.has_tau:
        why["mass"] = ("the object's motion alone does not tell its mass (only with its inertia); it needs the "
                       "external joint torques (tau_ext in the log)")
    data, consts = _inputs(scene, segs, substeps)
    th0, dv0 = _to_free(nominal), jnp.zeros((len(segs), 6))
    while True:
        free = tuple(p for p in parameters if p not in why)
        phase(f"fitting {', '.join(free) or 'the start velocities only'} over {len(segs)} segments "
              f"({iterations} iterations; the first compiles)")
        th, dv, loss = _minimise(data, consts, th0, dv0, free, iterations, learning_rate, progress)
        nan = {p: np.full(np.shape(getattr(nominal, p)), np.nan).tolist() for p in PARAMETERS}
        if not free:
            std = nan
            break
        phase("the fit's uncertainty (the residuals' Jacobians)")
        std = _std(th, _covariance(segs, data, consts, th, dv, free))
        std = {p: std[p] if p in free else nan[p] for p in PARAMETERS}
        result = Fit(nominal, _physical(th), std, {}, {}, {}, len(segs), segs.seconds, 0.0, loss)
        vague = {p: result.relative_std(p) for p in free if result.relative_std(p) > UNIDENTIFIABLE}
        if not vague:
            break
        # what the data does not pin down is kept nominal, and the rest fitted again without it
        why |= {p: f"its standard deviation is {v:.0%} of {'1 cm' if p == 'com' else 'its value'}" for p, v in vague.items()}
    fitted, n = _physical(th), min(int(iterations), PREDICTION_ITERATIONS)
    errors = []
    for name, p in (("nominal", nominal), ("fitted", fitted)):
        phase(f"the prediction error with the {name} values ({n} iterations on the start velocities)")
        errors.append(prediction_error(scene, segs, p, n, substeps, progress))
    return Fit(nominal, fitted, std, {p: why.get(p, True) for p in PARAMETERS}, *errors,
               len(segs), segs.seconds, time.perf_counter() - t_start, loss, object_identity(scene.obj))


def model_log(scene, p: Physical, commands, noise: float = 0.0, seed: int = 0, name: str = "model",
              substeps: int = SUBSTEPS) -> Log:
    """The log the CF model itself would give with parameters ``p`` under ``commands`` (N, J)
    (rad/s, one per period, from the scene's start at rest; ``substeps`` model steps each, as the
    fit predicts), its poses every period with
    Gaussian ``noise`` (m) on their positions, and its torques: what a fit of such motion can
    recover, before logging it on a robot. The centre of mass stays at the mesh's."""
    commands, substeps = checks.finite("commands", commands), _substeps(substeps)
    if commands.ndim != 2 or commands.shape[1] != scene.robot.n:
        raise checks.InvalidInput(f"commands must have shape (N, {scene.robot.n}), got {commands.shape}")
    around = face_contacts(scene.vertices, scene.tray_half, scene.robot.tray_kinematics(*scene.mount), p.friction)
    params = model.Params.of(scene, kappa=p.kappa, h=scene.period / substeps)
    body = model.Body(jnp.asarray(p.mass), jnp.asarray(p.inertia), jnp.asarray(model.GRAVITY))

    def step(x, u):
        substep = lambda x, _: model.step_with_torque(params, body, x, u, around(x.qpos())(x.qpos()))
        x2, tau = jax.lax.scan(substep, x, None, length=substeps)
        return x2, (x, tau.mean(0))

    x0 = model.State.from_mujoco(jnp.asarray(scene.initial_qpos()), jnp.zeros(scene.robot.n + 6))
    _, (xs, tau) = jax.jit(lambda x, us: jax.lax.scan(step, x, us))(x0, jnp.asarray(commands))
    xs, tau = jax.device_get((xs, tau))
    t = scene.period * np.arange(len(commands))
    pose = np.array(xs.q_o, float)
    pose[:, :3] += noise * np.random.default_rng(seed).standard_normal((len(t), 3))
    return Log(t, xs.q_r, xs.v_r, commands, t.copy(), pose, np.asarray(tau), name=name)


# --- using it ----------------------------------------------------------------------------------------

def save(path, f: Fit) -> Path:
    """Write the fit as JSON (what :func:`load` and :func:`apply` read); values not fitted are null."""
    path = checks.writable("fit", path, (".json",))
    doc = {"object": f.object, "fitted": f.fitted.as_dict(), "nominal": f.nominal.as_dict(), "std": f.std,
           "identifiable": f.identifiable, "error_before": f.error_before, "error_after": f.error_after,
           "segments": f.segments, "seconds": f.seconds, "fit_s": f.fit_s, "loss": f.loss}
    report.write_json(path, doc)
    return path


def load(path, scene=None) -> Physical:
    """The fitted parameters of a file :func:`save` wrote, each value checked (:func:`check`);
    with ``scene``, refused unless the file's object is the scene's (its name and mesh)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        p = doc["fitted"]
        values = {k: p[k] for k in PARAMETERS}
    except FileNotFoundError:
        raise checks.InvalidInput(f"fitted parameters {str(path)!r}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as e:
        raise checks.InvalidInput(f"{str(path)!r} is not a file of fitted parameters (cfjax identify --out): {e!r}") from None
    out = check(values, str(path))
    if scene is not None:
        held, here = doc.get("object"), object_identity(scene.obj)
        if not isinstance(held, dict):
            raise checks.InvalidInput(f"{str(path)!r} does not say which object it was fitted to (a file of an older cfjax): "
                                      f"fit {here['name']} again")
        if held != here:
            what = "mesh" if held.get("name") == here["name"] else "object"
            raise checks.InvalidInput(f"{str(path)!r} was fitted to {held.get('name')!r} (mesh digest {held.get('digest')}), "
                                      f"not to this {what}, {here['name']!r} ({here['digest']})")
    return out


def object_identity(obj) -> dict:
    """What a fit was fitted to: the object's name and a digest of its mesh (the box's size)."""
    data = obj.mesh.read_bytes() if obj.mesh is not None else repr(tuple(map(float, obj.half_size))).encode()
    return {"name": obj.name, "digest": hashlib.sha256(data).hexdigest()[:16]}


def check(values, where: str = "fitted parameters") -> Physical:
    """``values`` (a :class:`Physical` or its fields by name) as a :class:`Physical`, each refused
    outside :data:`LIMITS` or of the wrong shape with ``where`` and the field named."""
    if isinstance(values, Physical):
        values = dataclasses.asdict(values)
    out = {}
    for name in PARAMETERS:
        shape = (3,) if name in ("inertia", "com") else ()
        v = checks.finite(f"{where}: {name}", values[name], shape)
        lo, hi = LIMITS[name]
        if np.any(v < lo) or np.any(v > hi):
            unit = {"friction": "", "mass": " kg", "inertia": " kg m²", "com": " m", "kappa": ""}[name]
            raise checks.InvalidInput(f"{where}: {name} {v.tolist()} is outside [{lo:g}, {hi:g}]{unit}, what cfjax takes "
                                      f"for an object on a tray")
        out[name] = tuple(v.tolist()) if shape else float(v)
    p = Physical(**out)
    _to_free(p)  # the inertia's triangle inequality
    return p


def apply(scene, p: Physical):
    """``scene`` with the parameters ``p`` (checked: :func:`check`) in the CF model and its MuJoCo
    model alike (the controller's contact queries and predictor; ``Scene.with_physics``).
    The body frame moves to the fitted centre of mass (``Scene.com``): the controller turns the
    poses it is given, of the mesh's frame, into that frame's."""
    p = check(p)
    return scene.with_physics(friction=p.friction, mass=p.mass, inertia=p.inertia, com=p.com, kappa=p.kappa)


def fitted_scene(scene, fitted):
    """``scene`` with ``fitted`` applied (:func:`apply`): None (``scene`` itself), a
    :class:`Physical`, or the path of a file :func:`save` wrote."""
    if fitted is None:
        return scene
    return apply(scene, fitted if isinstance(fitted, Physical) else load(fitted, scene))
