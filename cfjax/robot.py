"""The Franka Research 3: kinematics from Franka's published (modified) DH parameters, limits, MJCF.

The chain is exact (the planner's Jacobians come from it); link inertias are plausible
approximations and the geometry is primitive, for looks only (the arm collides with nothing).
Everything here is numpy or jax.numpy: the MuJoCo side only places the chain in its world.
"""

import jax.numpy as jnp
import numpy as np

#: Modified (Craig) DH rows (a_{i-1} [m], d_i [m], alpha_{i-1} [rad]) of joints 1..7.
DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
#: Distance (m) from joint 7's frame to the flange along its z axis.
FLANGE_D = 0.107

Q_MIN = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
Q_MAX = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
#: Joint velocity limits (rad/s).
DQ_MAX = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
#: Joint torque limits (N m).
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Velocity-actuator gains (N m s/rad) of the arm's impedance controller.
KV = np.array([300.0, 300.0, 300.0, 300.0, 60.0, 60.0, 60.0])
#: Approximate link masses (kg).
LINK_MASS = (2.74, 2.74, 2.38, 2.38, 2.74, 1.55, 0.54)
#: The paper's start configuration (rad): the tray is level there.
Q_REF = np.array([0.11, 1.37, 1.69, -2.02, 1.82, 1.57, 0.24])


def joint_axes(q, xp=np):
    """Joint axes and origins in the base frame at ``q`` (7,): (z (7, 3), o (7, 3)), and the
    flange pose (4, 4). Joint k turns the frames after it about z[k] through o[k]. ``xp=jax.numpy``
    gives a traceable version.

    Each modified-DH link is RotX(α) TransX(a) RotZ(θ) TransZ(d); RotZ(θ) only mixes the first two
    columns of the rotation, which keeps this cheap under ``vmap``.
    """
    R, p, z, o = xp.eye(3), xp.zeros(3), [], []
    for i, (a, d, alpha) in enumerate(DH):
        p = p + a * R[:, 0]
        ca, sa = np.cos(alpha), np.sin(alpha)
        R = R @ np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
        c, s = xp.cos(q[i]), xp.sin(q[i])
        R = xp.stack([c * R[:, 0] + s * R[:, 1], c * R[:, 1] - s * R[:, 0], R[:, 2]], axis=1)
        p = p + d * R[:, 2]
        z.append(R[:, 2]), o.append(p)
    p = p + FLANGE_D * R[:, 2]
    T = xp.concatenate([xp.concatenate([R, p[:, None]], axis=1), xp.array([[0.0, 0.0, 0.0, 1.0]])])
    return xp.stack(z), xp.stack(o), T


def flange_pose(q, xp=np) -> np.ndarray:
    """(4, 4) pose of the flange in the base frame at joint angles ``q`` (7,)."""
    return joint_axes(q, xp)[2]


def tray_kinematics(base, flange_to_tray):
    """A pure ``kin(q) -> (T (4, 4), jacp (3, 7), jacr (3, 7))``: the tray's pose in the world at
    joint angles ``q`` (7,), the linear velocity Jacobian of its origin and its angular one.

    ``base`` (4, 4) is the arm's base in the world; ``flange_to_tray`` (4, 4) the tray in the
    flange's frame (``cfjax.scene.Scene.mount``).
    """
    W, F = jnp.asarray(base), jnp.asarray(flange_to_tray)

    def kin(q):
        z, o, flange = joint_axes(q, jnp)
        T = W @ flange @ F
        z, o = z @ W[:3, :3].T, o @ W[:3, :3].T + W[:3, 3]
        return T, jnp.cross(z, T[:3, 3] - o).T, z.T  # revolute joints: ω_k = z_k

    return kin


def _fmt(v):
    return " ".join(f"{x:.10g}" for x in np.ravel(v))


def mjcf_chain(tray_xml: str, kv: np.ndarray) -> tuple[str, str]:
    """MJCF for the arm: (worldbody fragment, actuator fragment).

    ``tray_xml`` is placed in the flange frame. The arm is gravity-compensated and driven by
    velocity actuators ``kv`` (N m s/rad), ctrl clipped to :data:`DQ_MAX`.
    """
    body, close = [], []
    for i, (a, d, alpha) in enumerate(DH):
        pos = (a, -d * np.sin(alpha), d * np.cos(alpha))
        quat = (np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0)
        m = LINK_MASS[i]
        body.append(
            f'<body name="link{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(quat)}" gravcomp="1">'
            f'<inertial pos="0 0 0" mass="{m}" diaginertia="{_fmt([0.01 * m, 0.01 * m, 0.005 * m])}"/>'
            f'<joint name="joint{i + 1}" axis="0 0 1" range="{Q_MIN[i]} {Q_MAX[i]}" damping="0.1" armature="0.1"/>'
            f'<geom class="link" fromto="0 0 -0.06 0 0 0.06"/>'
        )
        close.append("</body>")
    flange = f'<body name="flange" pos="0 0 {FLANGE_D}" gravcomp="1">{tray_xml}</body>'
    world = (
        '<body name="base"><geom class="link" type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>'
        + "".join(body)
        + flange
        + "".join(close)
        + "</body>"
    )
    act = "".join(
        f'<velocity name="v{i + 1}" joint="joint{i + 1}" kv="{kv[i]}" ctrlrange="{-DQ_MAX[i]} {DQ_MAX[i]}" '
        f'forcerange="{-TAU_MAX[i]} {TAU_MAX[i]}" forcelimited="true"/>'
        for i in range(7)
    )
    return world, act
