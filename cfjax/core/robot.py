"""Robots as data: an arm's kinematic chain, limits, gains and start, and the FR3 as one value;
a hand's joints, limits and servo gains (:class:`Hand`; the LEAP hand is ``cfjax.hand``'s).

A :class:`Robot` is everything cfjax reads of an arm: its modified-DH chain (the planner's
Jacobians come from it), joint and speed limits, the velocity gains of its impedance controller,
its start configuration and its MJCF. The CF model's velocity dimension is 6 + ``robot.n``. The
chain is exact; link inertias are plausible approximations and the geometry is primitive, for looks
only (the arm collides with nothing). Everything here is numpy or jax.numpy: the MuJoCo side only
places the chain in its world.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """An arm of revolute joints, and a flange that carries the tray (compared by identity).

    Attributes:
      name: its name. dh: (n, 3) modified (Craig) DH rows (a_{i-1} m, d_i m, alpha_{i-1} rad).
      flange_d: the flange's distance from the last joint's frame along its z axis (m).
      q_min, q_max: (n,) joint limits (rad). dq_max: (n,) joint-velocity limits (rad/s).
      tau_max: (n,) torque limits (N m). kv: (n,) velocity gains of its impedance (N m s/rad).
      link_mass: (n,) approximate link masses (kg). q_ref: (n,) the start configuration (rad).
    """

    name: str
    dh: tuple
    flange_d: float
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray
    kv: np.ndarray
    link_mass: tuple
    q_ref: np.ndarray

    @property
    def n(self) -> int:
        """Its joints: the command's and the arm's state's size."""
        return len(self.dh)

    def joint_axes(self, q, xp=np):
        """Joint axes and origins in the base frame at ``q`` (n,): (z (n, 3), o (n, 3)), and the
        flange pose (4, 4). Joint k turns the frames after it about z[k] through o[k].
        ``xp=jax.numpy`` gives a traceable version.

        Each modified-DH link is RotX(α) TransX(a) RotZ(θ) TransZ(d); RotZ(θ) only mixes the first
        two columns of the rotation, which keeps this cheap under ``vmap``.
        """
        R, p, z, o = xp.eye(3), xp.zeros(3), [], []
        for i, (a, d, alpha) in enumerate(self.dh):
            p = p + a * R[:, 0]
            ca, sa = np.cos(alpha), np.sin(alpha)
            R = R @ np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
            c, s = xp.cos(q[i]), xp.sin(q[i])
            R = xp.stack([c * R[:, 0] + s * R[:, 1], c * R[:, 1] - s * R[:, 0], R[:, 2]], axis=1)
            p = p + d * R[:, 2]
            z.append(R[:, 2]), o.append(p)
        p = p + self.flange_d * R[:, 2]
        T = xp.concatenate([xp.concatenate([R, p[:, None]], axis=1), xp.array([[0.0, 0.0, 0.0, 1.0]])])
        return xp.stack(z), xp.stack(o), T

    def ctrl(self, q, u, h: float) -> np.ndarray:
        """The actuators' ctrl (n,) for the joint-velocity command ``u`` (n,) (rad/s) at joints ``q``
        held ``h`` s: velocity actuators take ``u`` itself, clipped to :attr:`dq_max`."""
        return np.clip(u, -self.dq_max, self.dq_max)

    def flange_pose(self, q, xp=np) -> np.ndarray:
        """(4, 4) pose of the flange in the base frame at joint angles ``q`` (n,)."""
        return self.joint_axes(q, xp)[2]

    def tray_kinematics(self, base, flange_to_tray):
        """A pure ``kin(q) -> (T (4, 4), jacp (3, n), jacr (3, n))``: the tray's pose in the world
        at joint angles ``q`` (n,), the linear velocity Jacobian of its origin and its angular one.

        ``base`` (4, 4) is the arm's base in the world; ``flange_to_tray`` (4, 4) the tray in the
        flange's frame (``cfjax.scene.Scene.mount``).
        """
        W, F = jnp.asarray(base), jnp.asarray(flange_to_tray)

        def kin(q):
            z, o, flange = self.joint_axes(q, jnp)
            T = W @ flange @ F
            z, o = z @ W[:3, :3].T, o @ W[:3, :3].T + W[:3, 3]
            return T, jnp.cross(z, T[:3, 3] - o).T, z.T  # revolute joints: ω_k = z_k

        return kin

    def mjcf_chain(self, tray_xml: str, kv) -> tuple[str, str]:
        """MJCF for the arm: (worldbody fragment, actuator fragment).

        ``tray_xml`` is placed in the flange frame. The arm is gravity-compensated and driven by
        velocity actuators ``kv`` (n,) (N m s/rad), ctrl clipped to :attr:`dq_max`.
        """
        body, close = [], []
        for i, (a, d, alpha) in enumerate(self.dh):
            pos = (a, -d * np.sin(alpha), d * np.cos(alpha))
            quat = (np.cos(alpha / 2), np.sin(alpha / 2), 0.0, 0.0)
            m = self.link_mass[i]
            body.append(
                f'<body name="link{i + 1}" pos="{fmt(pos)}" quat="{fmt(quat)}" gravcomp="1">'
                f'<inertial pos="0 0 0" mass="{m}" diaginertia="{fmt([0.01 * m, 0.01 * m, 0.005 * m])}"/>'
                f'<joint name="joint{i + 1}" axis="0 0 1" range="{self.q_min[i]} {self.q_max[i]}" damping="0.1" armature="0.1"/>'
                f'<geom class="link" fromto="0 0 -0.06 0 0 0.06"/>'
            )
            close.append("</body>")
        flange = f'<body name="flange" pos="0 0 {self.flange_d}" gravcomp="1">{tray_xml}</body>'
        world = (
            '<body name="base"><geom class="link" type="cylinder" size="0.08 0.05" pos="0 0 0.05"/>'
            + "".join(body)
            + flange
            + "".join(close)
            + "</body>"
        )
        act = "".join(
            f'<velocity name="v{i + 1}" joint="joint{i + 1}" kv="{kv[i]}" ctrlrange="{-self.dq_max[i]} {self.dq_max[i]}" '
            f'forcerange="{-self.tau_max[i]} {self.tau_max[i]}" forcelimited="true"/>'
            for i in range(self.n)
        )
        return world, act


def fmt(v) -> str:
    """Numbers as MJCF writes them: space-separated, 10 significant digits."""
    return " ".join(f"{x:.10g}" for x in np.ravel(v))


#: The Franka Research 3, from Franka's published (modified) DH parameters and limits; the paper's
#: start configuration, where the tray is level.
FR3 = Robot(
    name="fr3",
    dh=((0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2), (0.0825, 0.0, np.pi / 2),
        (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2), (0.088, 0.0, np.pi / 2)),
    flange_d=0.107,
    q_min=np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]),
    q_max=np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]),
    dq_max=np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]),
    tau_max=np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
    kv=np.array([300.0, 300.0, 300.0, 300.0, 60.0, 60.0, 60.0]),
    link_mass=(2.74, 2.74, 2.38, 2.38, 2.74, 1.55, 0.54),
    q_ref=np.array([0.11, 1.37, 1.69, -2.02, 1.82, 1.57, 0.24]),
)


@dataclasses.dataclass(frozen=True, eq=False)
class Hand:
    """A hand of position-servoed joints whose kinematics MuJoCo computes (compared by identity).

    A finger's inertia is negligible beside its servo and damping: a joint is a first-order servo,
    ``c q̇ = kp (target − q) − τ``, that relaxes toward its target with time constant ``c / kp``. A
    joint-velocity command ``u`` held for the period ``h`` becomes the target ``q + u h / β``,
    ``β = 1 − exp(−kp h / c)`` the share of the way it relaxes in a period. Over the period the
    joint then moves by ``u h − β τ h / (kp h)``: eq. (1)'s velocity impedance, ``v = u − τ / K_v``
    with ``K_v = kp h / β`` (:meth:`kv`), and a free finger moves at ``u``.

    Attributes:
      name: its name. joints: (n,) its joints' names in MuJoCo's order. mjcf: the model file.
      tips: its fingertips' geom names: the contacts a plan can always reach for.
      q_min, q_max: (n,) joint limits (rad). dq_max: (n,) the commands' bound (rad/s).
      kp: (n,) the position servos' gains (N m/rad). damping: (n,) each joint's damping, its own
      and its servo's (N m s/rad). q_ref: (n,) the start configuration (rad).
    """

    name: str
    joints: tuple
    mjcf: str
    tips: tuple
    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    kp: np.ndarray
    damping: np.ndarray
    q_ref: np.ndarray

    @property
    def n(self) -> int:
        """Its joints: the command's and the hand's state's size."""
        return len(self.joints)

    def relaxed(self, period: float) -> np.ndarray:
        """(n,) β: the share of the way to its target a joint's servo relaxes in ``period`` s."""
        return 1.0 - np.exp(-self.kp * period / self.damping)

    def kv(self, period: float) -> np.ndarray:
        """(n,) eq. (1)'s velocity gains (N m s/rad) for commands held ``period`` s: ``kp h / β``."""
        return self.kp * period / self.relaxed(period)

    def ctrl(self, q, u, h: float) -> np.ndarray:
        """The servos' targets (n,) for the command ``u`` (n,) (rad/s, clipped to :attr:`dq_max`)
        at joints ``q`` held ``h`` s: ``q + u h / β``, within the joint limits."""
        return np.clip(q + np.clip(u, -self.dq_max, self.dq_max) * h / self.relaxed(h), self.q_min, self.q_max)
