"""Rotations: quaternions (w, x, y, z) and small matrix helpers, written with jax.numpy so they
trace. The ones host-side geometry calls (routes, targets, resting poses: :func:`quat_mul`,
:func:`quat_conj`, :func:`axis_angle`, :func:`quat_to_mat`, :func:`quat_angle`) run in NumPy on
NumPy input: as eager JAX each operation is a device dispatch, and a GPU host spent seconds of a
sweep's start on them."""

import jax
import jax.numpy as jnp
import numpy as np


def _xp(*arrays):
    """``jax.numpy`` where any input is a JAX array (traced or on a device), else NumPy."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def quat_mul(a, b):
    """Hamilton product a ⊗ b of (..., 4) quaternions."""
    xp = _xp(a, b)
    aw, ax, ay, az = xp.moveaxis(xp.asarray(a), -1, 0)
    bw, bx, by, bz = xp.moveaxis(xp.asarray(b), -1, 0)
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q):
    return q * _xp(q).array([1.0, -1.0, -1.0, -1.0])


def axis_angle(axis, angle):
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (3,)."""
    xp = _xp(axis, angle)
    axis = xp.asarray(axis, dtype=float)
    axis = axis / xp.linalg.norm(axis)
    return xp.concatenate([xp.reshape(xp.cos(angle / 2), (1,)), xp.sin(angle / 2) * axis])


def quat_integrate(q, omega_body, dt):
    """q ⊗ exp(ω dt / 2) for a body-frame angular velocity ω (rad/s), renormalised.

    The same update as MuJoCo's ``mju_quatIntegrate`` for free joints.
    """
    theta = jnp.linalg.norm(omega_body) * dt
    # sin(θ/2)/|ω| written to stay smooth (and differentiable) at ω = 0
    half = 0.5 * dt * jnp.sinc(theta / (2 * jnp.pi))
    dq = jnp.concatenate([jnp.cos(theta / 2)[None], half * omega_body])
    out = quat_mul(q, dq)
    return out / jnp.linalg.norm(out)


def quat_to_mat(q):
    """(3, 3) rotation matrix of a unit quaternion."""
    w, x, y, z = q
    return _xp(q).array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_distance(q, q_ref):
    """1 − (q · q_ref)², the paper's orientation cost: 0 when equal, 1 at 180°."""
    return 1.0 - jnp.sum(q * q_ref, axis=-1) ** 2


def quat_angle(q, q_ref):
    """Angle (rad) of the rotation between two unit quaternions."""
    xp = _xp(q, q_ref)
    c = xp.clip(xp.abs(xp.sum(q * q_ref, axis=-1)), 0.0, 1.0)
    return 2.0 * xp.arccos(c)


def skew(r):
    """(3, 3) cross-product matrix of r (3,): skew(r) @ v = r × v."""
    return jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def small_matmul(a, b):
    """a @ b for small matrices as a broadcast product: under vmap, XLA's CPU backend runs tiny
    batched dots an order of magnitude slower than this."""
    return (a[..., :, None] * b).sum(-2)


def rodrigues(w):
    """exp(skew(w)) (3, 3): the rotation by the rotation vector w (3,), smooth at w = 0."""
    th2 = w @ w
    th = jnp.sqrt(th2 + 1e-24)
    small = th2 < 1e-12
    a = jnp.where(small, 1.0 - th2 / 6, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24, (1 - jnp.cos(th)) / (th2 + 1e-24))
    K = skew(w)
    return jnp.eye(3) + a * K + b * small_matmul(K, K)
