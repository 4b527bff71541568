"""Rotations: quaternions (w, x, y, z) and small matrix helpers, written with jax.numpy so they
trace and run on numpy input."""

import jax.numpy as jnp


def quat_mul(a, b):
    """Hamilton product a ⊗ b of (..., 4) quaternions."""
    aw, ax, ay, az = jnp.moveaxis(a, -1, 0)
    bw, bx, by, bz = jnp.moveaxis(b, -1, 0)
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q):
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def axis_angle(axis, angle):
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (3,)."""
    axis = jnp.asarray(axis, dtype=float)
    axis = axis / jnp.linalg.norm(axis)
    return jnp.concatenate([jnp.cos(angle / 2)[None], jnp.sin(angle / 2) * axis])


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
    return jnp.array(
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
    c = jnp.clip(jnp.abs(jnp.sum(q * q_ref, axis=-1)), 0.0, 1.0)
    return 2.0 * jnp.arccos(c)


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
