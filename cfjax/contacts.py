"""Contact queries: the fixed-size (φ̃, J̃) the contact model needs, from MuJoCo or MJX.

For each contact i (normal n_i pointing from the tray or floor to the object; tangents d_ij
spaced evenly from the tray's x axis, or the world's for the floor) the n_d rows of J̃ are
J_n − μ J_d,j of eq. (6), over v = [v_o (6, MuJoCo's free-joint order: linear world, angular
body), v_r (7 joints)], with J = J_object(p_i) − J_environment(p_i): a row is positive while
the contact separates.

Where contacts come from:

* the tray's top face: every vertex of the object's collision hull (the box's corners) that lies
  over the face within ``MARGIN`` of it. For a convex hull on a flat face this is the exact
  support set; collision detectors report only part of it for meshes (MuJoCo's multi-point CCD
  gave 3 of a duck's 6 base vertices, MJX's collider at most 4), which lets the model tip the
  object over an edge of the partial support.
* everything else (the floor, the tray's rim and sides): the collision detector, MuJoCo's
  ``mj_collision`` or ``mjx.collision``. Contacts are wanted slightly before touching but MJX has no
  contact margin for meshes, so the detector runs with the object moved by ``MARGIN`` against the
  tray's normal and each distance gets ``MARGIN (n · z_tray)`` back.

A sliding object in the CF model hovers about h μ |v_t| above the surface; ``MARGIN`` keeps it in
contact up to |v_t| ≈ MARGIN / (h μ) (2.5 m/s at h = 0.02 s, μ = 0.6).

Contacts are padded to ``n_contacts``: padding rows have J̃ = 0 and φ̃ = :data:`PAD_DIST` and are
inert in the model. When more are found, the deepest are kept and the rest counted.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cfjax import robot
from cfjax._pytree import pytree_dataclass, static
from cfjax.rotations import quat_to_mat
from cfjax.scene import TRAY_THICKNESS, Scene, hull_vertices

PAD_DIST = 1.0
NV = 13  # object 6 + arm 7
MARGIN = 0.03
#: Detector contacts with a normal this close to the tray's are face contacts (found from vertices).
FACE_COS = 0.99


@pytree_dataclass
class Contacts:
    """Padded contact description (a pytree; batch it with vmap).

    Attributes:
      phi: (n_contacts * n_d,) φ̃: signed distance of each row's contact (m).
      J: (n_contacts * n_d, 13) J̃ over [v_o, v_r].
      normal: (n_contacts, 13) normal Jacobian J_n of each contact (zero for padding).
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


def object_vertices(scene: Scene) -> np.ndarray:
    """(V, 3) vertices of the object's collision hull in its body frame (the box's 8 corners)."""
    m, g = scene.plant, scene.object_geom
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        s = m.geom_size[g]
        return np.array([[x, y, z] for x in (-s[0], s[0]) for y in (-s[1], s[1]) for z in (-s[2], s[2])])
    return hull_vertices(m, m.geom_dataid[g])


@pytree_dataclass
class _Frames:
    """What a detector hands to :func:`_assemble` (one configuration).

    Attributes:
      obj_pos (3,), obj_R (3, 3): the object's pose. tray_pos (3,), tray_R (3, 3): the tray's.
      tray_jacp, tray_jacr (3, 7): the tray body's linear (at its origin) and angular Jacobians.
      det_dist (K,): detector distances in the shifted configuration; det_normal (K, 3) oriented
      tray/floor → object; det_pos (K, 3); det_on_tray (K,): against the tray (else the floor);
      det_ok (K,): an object contact.
    """

    obj_pos: jax.Array
    obj_R: jax.Array
    tray_pos: jax.Array
    tray_R: jax.Array
    tray_jacp: jax.Array
    tray_jacr: jax.Array
    det_dist: jax.Array
    det_normal: jax.Array
    det_pos: jax.Array
    det_on_tray: jax.Array
    det_ok: jax.Array


def _skew(r):
    return jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _cone_rows(n, ref, jac_rel, dist, mu, n_d):
    """One contact's rows: φ̃ (n_d,), J̃ (n_d, 13), J_n (13,), from its (3, 13) relative Jacobian."""
    ref = jnp.where(jnp.abs(jnp.dot(ref[0], n)) < 0.9, ref[0], ref[1])
    t1 = ref - jnp.dot(ref, n) * n
    t1 = t1 / jnp.maximum(jnp.linalg.norm(t1), 1e-12)
    t2 = jnp.cross(n, t1)
    ang = 2 * jnp.pi * jnp.arange(n_d) / n_d
    d = jnp.cos(ang)[:, None] * t1 + jnp.sin(ang)[:, None] * t2  # (n_d, 3)
    Jn = n @ jac_rel
    return jnp.full((n_d,), dist), Jn[None] - mu * (d @ jac_rel), Jn


def _assemble(f: _Frames, verts, tray_half_xy, n_contacts, mu, n_d) -> Contacts:
    """Padded :class:`Contacts` from tray-face vertex contacts and detector contacts."""
    z = f.tray_R[:, 2]
    # tray face: hull vertices over the face within the margin
    w = f.obj_pos + verts @ f.obj_R.T
    local = (w - f.tray_pos) @ f.tray_R
    v_dist = local[:, 2] - TRAY_THICKNESS / 2
    v_ok = (v_dist <= MARGIN) & jnp.all(jnp.abs(local[:, :2]) <= tray_half_xy, axis=1)
    v_point = w - v_dist[:, None] * z
    # detector: the rest (floor, rim); undo the margin shift
    d_dist = f.det_dist + MARGIN * (f.det_normal @ z)
    face = f.det_on_tray & (f.det_normal @ z > FACE_COS)
    d_ok = f.det_ok & ~face & (d_dist <= MARGIN)

    dist = jnp.concatenate([v_dist, d_dist])
    ok = jnp.concatenate([v_ok, d_ok])
    normal = jnp.concatenate([jnp.broadcast_to(z, v_point.shape), f.det_normal])
    point = jnp.concatenate([v_point, f.det_pos])
    on_tray = jnp.concatenate([jnp.ones(len(verts), bool), f.det_on_tray])

    k = min(n_contacts, dist.shape[0])
    if k == dist.shape[0]:  # room for every candidate: no need to rank them
        idx = jnp.concatenate([jnp.arange(k), jnp.zeros(n_contacts - k, int)])
    else:
        _, idx = jax.lax.top_k(jnp.where(ok, -dist, -jnp.inf), k)
        idx = jnp.concatenate([idx, jnp.repeat(idx[:1], n_contacts - k)])
    valid = ok[idx] & (jnp.arange(n_contacts) < k)

    def jac_rel(p, tray):
        r_body = f.obj_R.T @ (p - f.obj_pos)
        j_obj = jnp.concatenate([jnp.eye(3), -f.obj_R @ _skew(r_body)], axis=1)  # (3, 6)
        j_tray = f.tray_jacp - _skew(p - f.tray_pos) @ f.tray_jacr  # (3, 7)
        return jnp.concatenate([j_obj, -jnp.where(tray, j_tray, 0.0)], axis=1)

    jacs = jax.vmap(jac_rel)(point[idx], on_tray[idx])
    refs = jnp.where(on_tray[idx, None, None], f.tray_R.T[None, :2], jnp.eye(3)[None, :2])
    rows = jax.vmap(_cone_rows, in_axes=(0, 0, 0, 0, None, None))
    phi, J, Jn = rows(normal[idx], refs, jacs, dist[idx], mu, n_d)
    return Contacts(
        phi=jnp.where(valid[:, None], phi, PAD_DIST).reshape(-1),
        J=jnp.where(valid[:, None, None], J, 0.0).reshape(-1, NV),
        normal=jnp.where(valid[:, None], Jn, 0.0),
        active=valid,
        n_found=jnp.sum(ok),
        n_d=n_d,
    )


class MujocoContacts:
    """Contact queries on the CPU with MuJoCo (``mj_collision``, ``mj_jacBody``).

    ``MujocoContacts(scene)(qpos) -> Contacts`` for ``qpos`` (14,) in MuJoCo order
    [arm 7, object position 3, object quaternion 4].
    """

    #: Detector contacts considered (MuJoCo reports a few per geom pair).
    MAX_DETECTED = 16

    def __init__(self, scene: Scene, n_contacts: int = 8, n_d: int = 4, mu: float = 0.6):
        self.scene = scene
        self.data = mujoco.MjData(scene.plant)
        verts = object_vertices(scene)
        half = scene.plant.geom_size[scene.plant.geom("tray").id][:2].copy()
        self._assemble = jax.jit(lambda f: _assemble(f, verts, half, n_contacts, mu, n_d))
        self._jacp, self._jacr = np.zeros((3, scene.plant.nv)), np.zeros((3, scene.plant.nv))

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
        found = [c for c in d.contact[: d.ncon] if s.object_geom in (c.geom1, c.geom2) and c.dist <= 0]
        for k, c in enumerate(sorted(found, key=lambda c: c.dist)[:K]):
            sign = 1.0 if c.geom2 == s.object_geom else -1.0  # MuJoCo's normal: geom1 → geom2
            env = c.geom1 if sign > 0 else c.geom2
            dist[k], normal[k], pos[k] = c.dist, sign * c.frame[:3], c.pos + 0.5 * MARGIN * tray_R[:, 2]
            on_tray[k], ok[k] = m.geom_bodyid[env] == s.tray_body, True
        f = _Frames(obj_pos, obj_R, tray_pos, tray_R, self._jacp[:, :7].copy(), self._jacr[:, :7].copy(),
                    dist, normal, pos, on_tray, ok)
        return self._assemble(f)


def mjx_contacts(scene: Scene, n_contacts: int = 8, n_d: int = 4, mu: float = 0.6):
    """A pure, jit/vmap-able ``query(qpos) -> Contacts`` with MJX, equivalent to :class:`MujocoContacts`."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    verts = object_vertices(scene)
    half = scene.plant.geom_size[scene.plant.geom("tray").id][:2].copy()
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
        f = _Frames(
            obj_pos=qpos[7:10], obj_R=quat_to_mat(qpos[10:14] / jnp.linalg.norm(qpos[10:14])),
            tray_pos=tray_pos, tray_R=tray_R, tray_jacp=jacp[:7].T, tray_jacr=jacr[:7].T,
            det_dist=c.dist, det_normal=sign[:, None] * c.frame[:, 0], det_pos=c.pos + 0.5 * MARGIN * tray_R[:, 2],
            det_on_tray=geom_body[env] == tray_body,
            det_ok=((g1 == obj_geom) | (g2 == obj_geom)) & (c.dist <= 0) & ~repeat,
        )
        return _assemble(f, verts, half, n_contacts, mu, n_d)

    return query


def tray_kinematics(scene: Scene):
    """A pure ``kin(q) -> (T (4, 4), jacp (3, 7), jacr (3, 7))``: the tray's pose in the world at
    joint angles ``q`` (7,), the linear velocity Jacobian of its origin and its angular one."""
    m = scene.plant
    d = mujoco.MjData(m)
    d.qpos[:] = scene.initial_qpos()
    mujoco.mj_kinematics(m, d)
    pose = lambda b: np.block([[d.xmat[b].reshape(3, 3), d.xpos[b][:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    flange = pose(m.body("flange").id)
    W = jnp.asarray(flange @ np.linalg.inv(robot.flange_pose(scene.q_ref)))  # base → world
    flange_to_tray = jnp.asarray(np.linalg.inv(flange) @ pose(scene.tray_body))

    def kin(q):
        z, o, flange = robot.joint_axes(q, jnp)
        T = W @ flange @ flange_to_tray
        z, o = z @ W[:3, :3].T, o @ W[:3, :3].T + W[:3, 3]
        return T, jnp.cross(z, T[:3, 3] - o).T, z.T  # revolute joints: ω_k = z_k

    return kin


def _mm(a, b):
    """a @ b for small matrices as a broadcast product: under vmap, XLA's CPU backend runs tiny
    batched dots an order of magnitude slower than this."""
    return (a[..., :, None] * b).sum(-2)


def _rodrigues(w):
    """exp(skew(w)) (3, 3), smooth at w = 0."""
    th2 = w @ w
    th = jnp.sqrt(th2 + 1e-24)
    small = th2 < 1e-12
    a = jnp.where(small, 1.0 - th2 / 6, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24, (1 - jnp.cos(th)) / (th2 + 1e-24))
    K = _skew(w)
    return jnp.eye(3) + a * K + b * _mm(K, K)


def face_contacts(scene: Scene, n_contacts: int = 8, n_d: int = 4, mu: float = 0.6):
    """Contacts of the tray's top face alone, cheap enough for every step of a planning rollout.

    Returns ``around(qpos0) -> query``: ``query(qpos) -> Contacts`` (pure, differentiable) places
    the tray by the arm's kinematics linearised at ``qpos0`` (pose and Jacobians there, moved to
    first order in the joints) and takes the object's hull vertices over the face within
    :data:`MARGIN` as contacts, as :class:`MujocoContacts` does, the ``n_contacts`` deepest kept. No
    collision detector runs: the floor and the tray's sides are not seen, and past the face's
    edges the object has no support. See ``cfjax.model.rollout``.
    """
    kin = tray_kinematics(scene)
    verts = jnp.asarray(object_vertices(scene))
    half = jnp.asarray(scene.plant.geom_size[scene.plant.geom("tray").id][:2])
    ang = 2 * np.pi * np.arange(n_d) / n_d
    k = min(n_contacts, len(verts))

    def around(qpos0):
        T0, jacp, jacr = kin(qpos0[:7])

        def query(qpos):
            dq = qpos[:7] - qpos0[:7]
            p_t, R_t = T0[:3, 3] + (jacp * dq).sum(1), _mm(_rodrigues((jacr * dq).sum(1)), T0[:3, :3])
            p_o = qpos[7:10]
            R_o = quat_to_mat(qpos[10:14] / jnp.linalg.norm(qpos[10:14]))
            w = p_o + _mm(verts, R_o.T)
            local = _mm(w - p_t, R_t)
            dist = local[:, 2] - TRAY_THICKNESS / 2
            ok = (dist <= MARGIN) & jnp.all(jnp.abs(local[:, :2]) <= half, axis=1)
            if k < len(verts):
                _, idx = jax.lax.top_k(jnp.where(ok, -dist, -jnp.inf), k)
                w, dist, ok = w[idx], dist[idx], ok[idx]
            n = R_t[:, 2]
            d = np.cos(ang)[:, None] * R_t[:, 0] + np.sin(ang)[:, None] * R_t[:, 1]
            E = jnp.concatenate([n - mu * d, n[None]])  # (n_d + 1, 3): cone rows, then the normal
            point = w - dist[:, None] * n
            r, delta = point - p_o, point - p_t
            ang_o = _mm(jnp.cross(r[:, None], E[None]), R_o)  # R_oᵀ (r × e): body-frame angular part
            tray = -_mm(E, jacp)[None] + _mm(jnp.cross(E[None], delta[:, None]), jacr)
            rows = jnp.concatenate([jnp.broadcast_to(E, (k, *E.shape)), ang_o, tray], axis=-1)  # (k, n_d + 1, 13)
            rows = jnp.where(ok[:, None, None], rows, 0.0)
            return Contacts(
                phi=jnp.where(ok[:, None], dist[:, None], PAD_DIST).repeat(n_d, axis=1).reshape(-1),
                J=rows[:, :n_d].reshape(-1, NV), normal=rows[:, n_d], active=ok, n_found=jnp.sum(ok), n_d=n_d,
            )

        return query

    return around
