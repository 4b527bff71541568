"""Contact queries from MuJoCo: the detector's contacts and the tray's Jacobians at a
configuration, handed to :func:`cfjax.contacts.assemble`, the one path that builds the rows.

* :class:`MujocoContacts`: on the CPU, ``mj_collision`` and ``mj_jacBody``;
* :func:`mjx_contacts`: the same with MJX, a pure ``qpos -> Contacts`` to jit and vmap.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cfjax.contacts import MARGIN, Frames, assemble
from cfjax.model import Contacts
from cfjax.rotations import quat_to_mat
from cfjax.scene import Scene


class MujocoContacts:
    """Contact queries on the CPU with MuJoCo (``mj_collision``, ``mj_jacBody``).

    ``MujocoContacts(scene)(qpos) -> Contacts`` for ``qpos`` (14,) in MuJoCo order
    [arm 7, object position 3, object quaternion 4].
    """

    #: Detector contacts considered (MuJoCo reports a few per geom pair).
    MAX_DETECTED = 16

    def __init__(self, scene: Scene, n_contacts: int = 8, n_d: int = 4):
        self.scene = scene
        self.data = mujoco.MjData(scene.plant)
        verts, half, mu = scene.vertices, scene.tray_half, scene.friction
        self._assemble = jax.jit(lambda f: assemble(f, verts, half, n_contacts, mu, n_d))
        self._jacp, self._jacr = np.zeros((3, scene.plant.nv)), np.zeros((3, scene.plant.nv))

    def tray_pose(self, q):
        """The tray's position (3,) and rotation matrix (3, 3) at joints ``q`` (7,)."""
        m, d, s = self.scene.plant, self.data, self.scene
        d.qpos[:7] = q
        mujoco.mj_kinematics(m, d)
        return d.xpos[s.tray_body].copy(), d.xmat[s.tray_body].reshape(3, 3).copy()

    def __call__(self, qpos) -> Contacts:
        m, d, s = self.scene.plant, self.data, self.scene
        qpos = np.asarray(qpos, dtype=float)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacBody(m, d, self._jacp, self._jacr, s.tray_body)
        tray_pos, tray_R = d.xpos[s.tray_body].copy(), d.xmat[s.tray_body].reshape(3, 3).copy()
        obj_pos, obj_R = d.xpos[s.object_body].copy(), d.xmat[s.object_body].reshape(3, 3).copy()
        d.qpos[7:10] -= MARGIN * tray_R[:, 2]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        K = self.MAX_DETECTED
        dist, normal, pos = np.ones(K), np.tile([0.0, 0.0, 1.0], (K, 1)), np.zeros((K, 3))
        on_tray, ok = np.zeros(K, bool), np.zeros(K, bool)
        c = d.contact  # MuJoCo's contact arrays, ncon rows
        geom, c_dist = c.geom[: d.ncon], c.dist[: d.ncon]
        mine = np.flatnonzero((geom == s.object_geom).any(axis=1) & (c_dist <= 0))
        mine = mine[np.argsort(c_dist[mine], kind="stable")][:K]
        n = len(mine)
        sign = np.where(geom[mine, 1] == s.object_geom, 1.0, -1.0)  # MuJoCo's normal: geom1 → geom2
        env = np.where(sign > 0, geom[mine, 0], geom[mine, 1])
        dist[:n], normal[:n] = c_dist[mine], sign[:, None] * c.frame[mine, :3]
        pos[:n] = c.pos[mine] + 0.5 * MARGIN * tray_R[:, 2]
        on_tray[:n], ok[:n] = m.geom_bodyid[env] == s.tray_body, True
        f = Frames(obj_pos, obj_R, tray_pos, tray_R, self._jacp[:, :7].copy(), self._jacr[:, :7].copy(),
                   dist, normal, pos, on_tray, ok)
        return self._assemble(f)


def mjx_contacts(scene: Scene, n_contacts: int = 8, n_d: int = 4):
    """A pure, jit/vmap-able ``query(qpos) -> Contacts`` with MJX, equivalent to :class:`MujocoContacts`."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    verts, half, mu = scene.vertices, scene.tray_half, scene.friction
    obj_geom, tray_body = scene.object_geom, scene.tray_body
    geom_body = jnp.asarray(scene.plant.geom_bodyid)

    def query(qpos):
        d = mjx.com_pos(m, mjx.kinematics(m, mjx.make_data(m).replace(qpos=qpos)))
        tray_pos, tray_R = d.xpos[tray_body], d.xmat[tray_body]
        jacp, jacr = mjx.jac(m, d, tray_pos, tray_body)
        shifted = qpos.at[7:10].add(-MARGIN * tray_R[:, 2])
        c = mjx.collision(m, mjx.kinematics(m, d.replace(qpos=shifted)))._impl.contact
        g1, g2 = c.geom[:, 0], c.geom[:, 1]
        sign = jnp.where(g2 == obj_geom, 1.0, -1.0)
        env = jnp.where(sign > 0, g1, g2)
        # MJX's convex collider repeats a point when it finds fewer than its fixed count
        same = (jnp.abs(c.pos[:, None] - c.pos[None]).max(-1) < 1e-9) & (jnp.abs(c.dist[:, None] - c.dist[None]) < 1e-9)
        repeat = jnp.tril(same, k=-1).any(axis=1)
        f = Frames(
            obj_pos=qpos[7:10], obj_R=quat_to_mat(qpos[10:14] / jnp.linalg.norm(qpos[10:14])),
            tray_pos=tray_pos, tray_R=tray_R, tray_jacp=jacp[:7].T, tray_jacr=jacr[:7].T,
            det_dist=c.dist, det_normal=sign[:, None] * c.frame[:, 0], det_pos=c.pos + 0.5 * MARGIN * tray_R[:, 2],
            det_on_tray=geom_body[env] == tray_body,
            det_ok=((g1 == obj_geom) | (g2 == obj_geom)) & (c.dist <= 0) & ~repeat,
        )
        return assemble(f, verts, half, n_contacts, mu, n_d)

    return query
