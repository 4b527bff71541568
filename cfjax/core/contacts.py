"""Contact rows: the fixed-size (φ̃, J̃) the contact model needs, from geometry alone (pure JAX).

For each contact i (normal n_i pointing from the tray or floor to the object; tangents d_ij
spaced evenly from the tray's x axis, or the world's for the floor) the n_d rows of J̃ are
J_n − μ J_d,j of eq. (6), over v = [v_o (6, MuJoCo's free-joint order: linear world, angular
body), v_r (the robot's n joints)], with J = J_object(p_i) − J_environment(p_i): a row is positive while
the contact separates.

Where contacts come from:

* the tray's top face: every vertex of the object's collision hull (the box's corners) that lies
  over the face within ``MARGIN`` of it and in the hull's lower half along the face's normal (the
  top of an object under 2 ``MARGIN`` thick is no contact: :func:`reachable`). For a convex hull
  on a flat face this is the exact support set; collision detectors report only part of it for
  meshes (MuJoCo's multi-point CCD gave 3 of a duck's 6 base vertices, MJX's collider at most 4),
  which lets the model tip the object over an edge of the partial support.
* everything else (the floor, the tray's rim and sides): a collision detector
  (``cfjax.queries``: MuJoCo's ``mj_collision`` or ``mjx.collision``) hands its contacts to
  :func:`assemble` as :class:`Frames`. Contacts are wanted slightly before touching but MJX has
  no contact margin for meshes, so the detector runs with the object moved by ``MARGIN`` against
  the tray's normal and each distance gets ``MARGIN (n · z_tray)`` back.

A sliding object in the CF model hovers about h μ |v_t| above the surface; ``MARGIN`` keeps it in
contact up to |v_t| ≈ MARGIN / (h μ) (2.5 m/s at h = 0.02 s, μ = 0.6).

Contacts are padded to ``n_contacts``: padding rows have J̃ = 0 and φ̃ = ``model.PAD_DIST`` and
are inert in the model. When more are found, the deepest are kept and the rest counted.

:func:`face_contacts` is the tray's face alone, cheap enough for every predicted state of a
planning rollout.
"""

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core._pytree import pytree_dataclass
from cfjax.core.model import PAD_DIST, Contacts
from cfjax.core.rotations import quat_to_mat, rodrigues, skew, small_matmul

MARGIN = 0.03
#: Detector contacts with a normal this close to the tray's are face contacts (found from vertices).
FACE_COS = 0.99
#: The most face contacts a rollout keeps (a mesh's flat base can put 20 vertices on the face).
MAX_FACE_CONTACTS = 8
#: Orientations :func:`face_slots` tries (uniform, fixed seed).
SLOT_ORIENTATIONS = 4096


@pytree_dataclass
class Frames:
    """What a detector hands to :func:`assemble` (one configuration).

    Attributes:
      obj_pos (3,), obj_R (3, 3): the object's pose. tray_pos (3,), tray_R (3, 3): the tray's.
      tray_jacp, tray_jacr (3, n): the tray body's linear (at its origin) and angular Jacobians.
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


def reachable(dist):
    """(V,) which of the hull's vertices, at distances ``dist`` (V,) (m) above the tray's face,
    can touch it: those within MARGIN and in the lower half of the hull's extent along the face's
    normal. A vertex of a thin object's top counted as a contact would hold nothing and soften
    every row beside it, the model's gains scaling by row sums (``benchmarks/at_rest.py``: the
    3 cm slab)."""
    return dist <= jnp.minimum(MARGIN, 0.5 * (dist.min() + dist.max()))


def _cone_rows(n, ref, jac_rel, dist, mu, n_d):
    """One contact's rows: φ̃ (n_d,), J̃ (n_d, 6 + n), J_n (6 + n,), from its (3, 6 + n) relative Jacobian."""
    ref = jnp.where(jnp.abs(jnp.dot(ref[0], n)) < 0.9, ref[0], ref[1])
    t1 = ref - jnp.dot(ref, n) * n
    t1 = t1 / jnp.maximum(jnp.linalg.norm(t1), 1e-12)
    t2 = jnp.cross(n, t1)
    ang = 2 * jnp.pi * jnp.arange(n_d) / n_d
    d = jnp.cos(ang)[:, None] * t1 + jnp.sin(ang)[:, None] * t2  # (n_d, 3)
    Jn = n @ jac_rel
    return jnp.full((n_d,), dist), Jn[None] - mu * (d @ jac_rel), Jn


def assemble(f: Frames, verts, tray_half, n_contacts, mu, n_d) -> Contacts:
    """Padded :class:`Contacts` from tray-face vertex contacts and detector contacts.

    ``verts`` (V, 3): the object's hull in its body frame; ``tray_half`` (3,): the tray's half
    extents (m, its top face at +z); ``mu``: friction; ``n_d`` cone faces per contact.
    """
    z = f.tray_R[:, 2]
    # tray face: hull vertices over the face within the margin
    w = f.obj_pos + verts @ f.obj_R.T
    local = (w - f.tray_pos) @ f.tray_R
    v_dist = local[:, 2] - tray_half[2]
    v_ok = reachable(v_dist) & jnp.all(jnp.abs(local[:, :2]) <= tray_half[:2], axis=1)
    v_point = w - v_dist[:, None] * z
    # detector: the rest (floor, rim); undo the margin shift. A contact on the tray's underside is
    # the shift's artefact: an object under 2 MARGIN − the tray's thickness tall, moved MARGIN
    # down, comes out below the tray, and the detector pushes it on through.
    d_dist = f.det_dist + MARGIN * (f.det_normal @ z)
    face = f.det_on_tray & (f.det_normal @ z > FACE_COS)
    underside = f.det_on_tray & (f.det_normal @ z < -FACE_COS)
    d_ok = f.det_ok & ~face & ~underside & (d_dist <= MARGIN)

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
        j_tray = f.tray_jacp - skew(p - f.tray_pos) @ f.tray_jacr  # (3, n)
        return jnp.concatenate([object_jacobian(p, f.obj_pos, f.obj_R), -jnp.where(tray, j_tray, 0.0)], axis=1)

    jacs = jax.vmap(jac_rel)(point[idx], on_tray[idx])
    refs = jnp.where(on_tray[idx, None, None], f.tray_R.T[None, :2], jnp.eye(3)[None, :2])
    return cone_contacts(normal[idx], refs, jacs, dist[idx], valid, jnp.sum(ok), mu, n_d)


def object_jacobian(point, p_o, R_o):
    """(3, 6) the velocity of ``point`` (3,) fixed to the object at ``p_o`` (3,), ``R_o`` (3, 3) per
    its free-joint velocity (linear in the world, angular in its body frame)."""
    return jnp.concatenate([jnp.eye(3), -R_o @ skew(R_o.T @ (point - p_o))], axis=1)


def cone_contacts(normal, refs, jacs, dist, valid, n_found, mu, n_d) -> Contacts:
    """:class:`Contacts` of k contact slots: ``normal`` (k, 3) toward the object, ``refs`` (k, 2, 3)
    two reference directions for the first tangent (the second is used where the first is near the
    normal), ``jacs`` (k, 3, 6 + n) the point's velocity on the object minus that on the other side,
    ``dist`` (k,) (m), ``valid`` (k,) the slots that hold a contact (the others are padding),
    ``n_found`` the contacts found (may exceed k)."""
    rows = jax.vmap(_cone_rows, in_axes=(0, 0, 0, 0, None, None))
    phi, J, Jn = rows(normal, refs, jacs, dist, mu, n_d)
    return Contacts(
        phi=jnp.where(valid[:, None], phi, PAD_DIST).reshape(-1),
        J=jnp.where(valid[:, None, None], J, 0.0).reshape(-1, J.shape[-1]),
        normal=jnp.where(valid[:, None], Jn, 0.0),
        active=valid,
        n_found=n_found,
        n_d=n_d,
    )


def face_slots(verts) -> int:
    """How many of the hull's vertices ``verts`` (V, 3) (m, body frame) can touch a flat face at
    once (:func:`reachable`, over :data:`SLOT_ORIENTATIONS` orientations), at most
    :data:`MAX_FACE_CONTACTS`: a cube's 4. Fewer slots are the same contacts in smaller rows (the
    model's gains are products over every pair of rows)."""
    from scipy.spatial.transform import Rotation

    R = Rotation.random(SLOT_ORIENTATIONS, random_state=0).as_matrix()  # (N, 3, 3)
    height = R[:, 2, :] @ np.asarray(verts, float).T  # (N, V): each vertex along each orientation's vertical
    with jax.ensure_compile_time_eval():  # a size: concrete even where a plan is being traced
        touching = jax.vmap(reachable)(jnp.asarray(height - height.min(axis=1, keepdims=True)))
        return int(min(touching.sum(axis=1).max(), MAX_FACE_CONTACTS))


def face_contacts(verts, tray_half, kin, mu, n_contacts: int = MAX_FACE_CONTACTS, n_d: int = 4):
    """Contacts of the tray's top face alone, cheap enough for every step of a planning rollout.

    ``verts`` (V, 3) and ``tray_half`` (3,) as in :func:`assemble`; ``kin`` the tray's pure
    kinematics (``cfjax.robot.Robot.tray_kinematics``); ``mu`` the friction. Returns
    ``around(qpos0) -> query``: ``query(qpos) -> Contacts`` (pure, differentiable) places
    the tray by the arm's kinematics linearised at ``qpos0`` (pose and Jacobians there, moved to
    first order in the joints) and takes the object's hull vertices over the face within
    :data:`MARGIN` as contacts, as :func:`assemble` does, the ``n_contacts`` deepest kept. No
    collision detector runs: the floor and the tray's sides are not seen, and past the face's
    edges the object has no support. See ``cfjax.model.rollout``.
    """
    verts = jnp.asarray(verts)
    half = jnp.asarray(tray_half[:2])
    ang = 2 * np.pi * np.arange(n_d) / n_d
    k = min(n_contacts, len(verts))

    def around(qpos0):
        T0, jacp, jacr = kin(qpos0[:-7])  # qpos: the arm's n joints, then the object's 7

        def query(qpos):
            dq = qpos[:-7] - qpos0[:-7]
            p_t, R_t = T0[:3, 3] + (jacp * dq).sum(1), small_matmul(rodrigues((jacr * dq).sum(1)), T0[:3, :3])
            p_o = qpos[-7:-4]
            R_o = quat_to_mat(qpos[-4:] / jnp.linalg.norm(qpos[-4:]))
            w = p_o + small_matmul(verts, R_o.T)
            local = small_matmul(w - p_t, R_t)
            dist = local[:, 2] - tray_half[2]
            ok = reachable(dist) & jnp.all(jnp.abs(local[:, :2]) <= half, axis=1)
            if k < len(verts):
                _, idx = jax.lax.top_k(jnp.where(ok, -dist, -jnp.inf), k)
                w, dist, ok = w[idx], dist[idx], ok[idx]
            n = R_t[:, 2]
            d = np.cos(ang)[:, None] * R_t[:, 0] + np.sin(ang)[:, None] * R_t[:, 1]
            E = jnp.concatenate([n - mu * d, n[None]])  # (n_d + 1, 3): cone rows, then the normal
            point = w - dist[:, None] * n
            r, delta = point - p_o, point - p_t
            ang_o = small_matmul(jnp.cross(r[:, None], E[None]), R_o)  # R_oᵀ (r × e): body-frame angular part
            tray = -small_matmul(E, jacp)[None] + small_matmul(jnp.cross(E[None], delta[:, None]), jacr)
            rows = jnp.concatenate([jnp.broadcast_to(E, (k, *E.shape)), ang_o, tray], axis=-1)  # (k, n_d + 1, 6 + n)
            rows = jnp.where(ok[:, None, None], rows, 0.0)
            return Contacts(
                phi=jnp.where(ok[:, None], dist[:, None], PAD_DIST).repeat(n_d, axis=1).reshape(-1),
                J=rows[:, :n_d].reshape(-1, rows.shape[-1]), normal=rows[:, n_d], active=ok, n_found=jnp.sum(ok), n_d=n_d,
            )

        return query

    return around
