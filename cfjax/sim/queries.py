"""Contact queries from MuJoCo: the detector's contacts and the tray's Jacobians at a
configuration, handed to :func:`cfjax.contacts.assemble`, the one path that builds the rows.

* :class:`MujocoContacts`: on the CPU, ``mj_collision`` and ``mj_jacBody``;
* :func:`mjx_contacts`: the same with MJX, a pure ``qpos -> Contacts`` to jit and vmap;
* :func:`pure_query`: a scene's pure query, to compile into a batch's program (an in-hand
  scene's own, the tray's MJX one);
* :func:`contact_query`: the one a scene's control step uses (an in-hand scene's own, pure).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cfjax.core.contacts import MARGIN, Frames, assemble
from cfjax.core.model import Contacts
from cfjax.core.rotations import quat_to_mat
from cfjax.sim.hand import HandScene
from cfjax.sim.scene import Scene


def kinematics_fields(n: int) -> dict:
    """The kinematics' fields of :class:`Frames` and their shapes for an arm of ``n`` joints,
    packed first in :meth:`MujocoContacts.frames`; MuJoCo's contacts follow, one row each (:data:`ROW`)."""
    return {"obj_pos": (3,), "obj_R": (3, 3), "tray_pos": (3,), "tray_R": (3, 3), "tray_jacp": (3, n), "tray_jacr": (3, n)}

#: A contact's row: distance, normal (MuJoCo's, geom1 → geom2), position, geom1, geom2.
ROW = 9


def _unpack(flat, k: int, n: int) -> dict:
    """The kinematics' fields (an arm of ``n`` joints) and ``"contacts"`` (k, ROW) of a packed
    array, as slices of it: views, for a NumPy ``flat``, to write into."""
    fields, i = {}, 0
    for name, shape in (kinematics_fields(n) | {"contacts": (k, ROW)}).items():
        n = int(np.prod(shape))
        fields[name] = flat[i:i + n].reshape(shape)
        i += n
    return fields


def _frames(kinematics: dict, dist, normal, pos, g1, g2, scene: Scene, ok=True) -> Frames:
    """:class:`Frames` from the kinematics and a detector's contacts (MuJoCo's: ``dist`` (K,),
    ``normal`` (K, 3) geom1 → geom2, ``pos`` (K, 3), geoms ``g1``, ``g2`` (K,) int), those of
    the object with a distance ≤ 0 and ``ok`` kept."""
    obj, tray = scene.object_geom, scene.tray_body
    sign = jnp.where(g2 == obj, 1.0, -1.0)  # oriented tray/floor → object
    env = jnp.where(sign > 0, g1, g2)
    return Frames(**kinematics, det_dist=dist, det_normal=sign[:, None] * normal,
                  det_pos=pos + 0.5 * MARGIN * kinematics["tray_R"][:, 2],
                  det_on_tray=jnp.asarray(scene.plant.geom_bodyid)[env] == tray,
                  det_ok=((g1 == obj) | (g2 == obj)) & (dist <= 0) & ok)


class MujocoContacts:
    """Contact queries on the CPU with MuJoCo (``mj_collision``, ``mj_jacBody``).

    ``MujocoContacts(scene)(qpos) -> Contacts`` for ``qpos`` (n + 7,) in MuJoCo order
    [arm n, object position 3, object quaternion 4]; in two halves, MuJoCo's part on the host
    (:meth:`frames`, one array) and the assembly, pure (:attr:`from_frames`), for a plan that
    fuses it.
    """

    #: Detector contacts considered (MuJoCo reports a few per geom pair); beyond, the deepest.
    MAX_DETECTED = 16

    def __init__(self, scene: Scene, n_contacts: int = 8, n_d: int = 4):
        self.scene = scene
        self.data = mujoco.MjData(scene.plant)
        self._tray, self._object = scene.tray_body, scene.object_body
        verts, half, mu, K = scene.vertices, scene.tray_half, scene.friction, self.MAX_DETECTED
        self._n = n = scene.robot.n

        def from_frames(flat) -> Contacts:
            f = _unpack(flat, K, n)
            c = f.pop("contacts")
            g1, g2 = c[:, 7].astype(int), c[:, 8].astype(int)
            return assemble(_frames(f, c[:, 0], c[:, 1:4], c[:, 4:7], g1, g2, scene), verts, half, n_contacts, mu, n_d)

        #: ``from_frames(flat) -> Contacts`` of :meth:`frames`' array: pure, to jit or to fuse.
        self.from_frames = from_frames
        self._assemble = jax.jit(from_frames)
        self._flat = np.zeros(sum(int(np.prod(s)) for s in kinematics_fields(n).values()) + K * ROW)
        self._f = _unpack(self._flat, K, n)
        self._none = np.array([1.0, 0, 0, 1, 0, 0, 0, -1, -1])  # a row of no contact
        self._jacp, self._jacr = np.zeros((3, scene.plant.nv)), np.zeros((3, scene.plant.nv))

    def tray_pose(self, q):
        """The tray's position (3,) and rotation matrix (3, 3) at joints ``q`` (n,)."""
        d = self.data
        d.qpos[:self._n] = q
        mujoco.mj_kinematics(self.scene.plant, d)
        return d.xpos[self._tray].copy(), d.xmat[self._tray].reshape(3, 3).copy()

    def __call__(self, qpos) -> Contacts:
        return self._assemble(self.frames(qpos))

    def frames(self, qpos) -> np.ndarray:
        """MuJoCo's kinematics and contacts at ``qpos`` (n + 7,), packed in one array (the
        kinematics' fields of :func:`kinematics_fields`, then MAX_DETECTED rows of :data:`ROW`): what
        :attr:`from_frames` assembles. A new array each call (a jit may still read the last)."""
        m, d, f = self.scene.plant, self.data, self._f
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacBody(m, d, self._jacp, self._jacr, self._tray)
        f["tray_pos"][:], f["tray_R"][:] = d.xpos[self._tray], d.xmat[self._tray].reshape(3, 3)
        f["obj_pos"][:], f["obj_R"][:] = d.xpos[self._object], d.xmat[self._object].reshape(3, 3)
        f["tray_jacp"][:], f["tray_jacr"][:] = self._jacp[:, :self._n], self._jacr[:, :self._n]
        d.qpos[self._n:self._n + 3] -= MARGIN * f["tray_R"][:, 2]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        c, rows, K = d.contact, f["contacts"], self.MAX_DETECTED
        pick = slice(0, d.ncon) if d.ncon <= K else np.argsort(c.dist[: d.ncon], kind="stable")[:K]
        n = min(d.ncon, K)
        rows[:] = self._none
        rows[:n, 0], rows[:n, 1:4], rows[:n, 4:7], rows[:n, 7:] = c.dist[pick], c.frame[pick, :3], c.pos[pick], c.geom[pick]
        return self._flat.copy()


def mjx_contacts(scene: Scene, n_contacts: int = 8, n_d: int = 4):
    """A pure, jit/vmap-able ``query(qpos) -> Contacts`` with MJX, equivalent to :class:`MujocoContacts`."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    verts, half, mu, n = scene.vertices, scene.tray_half, scene.friction, scene.robot.n

    on_object = jnp.asarray(scene.plant.geom_bodyid == scene.object_body)[:, None]

    def query(qpos):
        d = mjx.com_pos(m, mjx.kinematics(m, mjx.make_data(m).replace(qpos=qpos)))
        tray_pos, tray_R = d.xpos[scene.tray_body], d.xmat[scene.tray_body]
        jacp, jacr = mjx.jac(m, d, tray_pos, scene.tray_body)
        # the object moved along the tray's normal, as MujocoContacts shifts its qpos: a
        # translation moves its geoms alone, so the kinematics need not run again
        shifted = d.geom_xpos + jnp.where(on_object, -MARGIN * tray_R[:, 2], 0.0)
        c = mjx.collision(m, d.replace(geom_xpos=shifted))._impl.contact
        # MJX's convex collider repeats a point when it finds fewer than its fixed count
        same = (jnp.abs(c.pos[:, None] - c.pos[None]).max(-1) < 1e-9) & (jnp.abs(c.dist[:, None] - c.dist[None]) < 1e-9)
        repeat = jnp.tril(same, k=-1).any(axis=1)
        kinematics = dict(obj_pos=qpos[n:n + 3], obj_R=quat_to_mat(qpos[n + 3:n + 7] / jnp.linalg.norm(qpos[n + 3:n + 7])),
                          tray_pos=tray_pos, tray_R=tray_R, tray_jacp=jacp[:n].T, tray_jacr=jacr[:n].T)
        f = _frames(kinematics, c.dist, c.frame[:, 0], c.pos, c.geom[:, 0], c.geom[:, 1], scene, ok=~repeat)
        return assemble(f, verts, half, n_contacts, mu, n_d)

    return query


def pure_query(scene):
    """The scene's pure ``qpos -> Contacts``, to jit and vmap: an in-hand scene's own
    (``HandScene.query``: the hand's kinematics and the object's hull), the tray's with MJX
    (:func:`mjx_contacts`)."""
    return scene.query if isinstance(scene, HandScene) else mjx_contacts(scene)


def contact_query(scene):
    """The scene's contact query at a control step: ``qpos -> Contacts``. An in-hand scene's is its
    pure query (``HandScene.query``: the hand's kinematics and the object's hull, no detector),
    compiled; the tray's is :class:`MujocoContacts`."""
    return jax.jit(pure_query(scene)) if isinstance(scene, HandScene) else MujocoContacts(scene)
