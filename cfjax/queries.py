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
        self._tray, self._object, self._geom = scene.tray_body, scene.object_body, scene.object_geom
        self._geom_body = scene.plant.geom_bodyid
        verts, half, mu, K = scene.vertices, scene.tray_half, scene.friction, self.MAX_DETECTED
        self._assemble = jax.jit(lambda flat: assemble(Frames.from_flat(flat, K), verts, half, n_contacts, mu, n_d))
        # the frames are written in place into one array, handed to the jit in one transfer
        self._flat = np.zeros(sum(int(np.prod(shape)) for shape in Frames.shapes(K).values()))
        self._f = Frames.split(self._flat, K)
        self._jacp, self._jacr = np.zeros((3, scene.plant.nv)), np.zeros((3, scene.plant.nv))

    def tray_pose(self, q):
        """The tray's position (3,) and rotation matrix (3, 3) at joints ``q`` (7,)."""
        d = self.data
        d.qpos[:7] = q
        mujoco.mj_kinematics(self.scene.plant, d)
        return d.xpos[self._tray].copy(), d.xmat[self._tray].reshape(3, 3).copy()

    def __call__(self, qpos) -> Contacts:
        m, d, f = self.scene.plant, self.data, self._f
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacBody(m, d, self._jacp, self._jacr, self._tray)
        f["tray_pos"][:], f["tray_R"][:] = d.xpos[self._tray], d.xmat[self._tray].reshape(3, 3)
        f["obj_pos"][:], f["obj_R"][:] = d.xpos[self._object], d.xmat[self._object].reshape(3, 3)
        f["tray_jacp"][:], f["tray_jacr"][:] = self._jacp[:, :7], self._jacr[:, :7]
        z = f["tray_R"][:, 2]
        d.qpos[7:10] -= MARGIN * z
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        c = d.contact  # MuJoCo's contact arrays, ncon rows
        geom, c_dist = c.geom[: d.ncon], c.dist[: d.ncon]
        mine = np.flatnonzero((geom == self._geom).any(axis=1) & (c_dist <= 0))
        mine = mine[np.argsort(c_dist[mine], kind="stable")][: self.MAX_DETECTED]
        n = len(mine)
        sign = np.where(geom[mine, 1] == self._geom, 1.0, -1.0)  # MuJoCo's normal: geom1 → geom2
        env = np.where(sign > 0, geom[mine, 0], geom[mine, 1])
        f["det_dist"][:] = 1.0
        f["det_normal"][:] = (0.0, 0.0, 1.0)
        f["det_pos"][:], f["det_on_tray"][:], f["det_ok"][:] = 0.0, 0.0, 0.0
        f["det_dist"][:n], f["det_normal"][:n] = c_dist[mine], sign[:, None] * c.frame[mine, :3]
        f["det_pos"][:n] = c.pos[mine] + 0.5 * MARGIN * z
        f["det_on_tray"][:n], f["det_ok"][:n] = self._geom_body[env] == self._tray, 1.0
        return self._assemble(self._flat.copy())  # a copy: the jit may read it after the next call wrote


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
