"""A hand's contacts with the object, from its kinematic tree, in pure JAX: the palm's face and each
fingertip, at any configuration (a plan re-queries them at every predicted state).

The tree is MuJoCo's (``cfjax.hand`` reads it from the model): bodies parents first, each placed
in its parent's frame and turned by at most one hinge. A fingertip is its mesh's vertices on its
body; the object is its convex hull's vertices and face planes in its body frame.

* the palm: the object's hull vertices over the palm's face, a fixed rectangle at height ``top``,
  within ``cfjax.contacts.MARGIN`` and in the hull's lower half (``cfjax.contacts.reachable``),
  the lowest kept, as many as can touch a flat face (``cfjax.contacts.face_slots``; a cube's 4):
  the exact support set, as on the tray.
* each fingertip: its vertex nearest the object, by the hull's plane distance
  ``max_f (n_f · x + d_f)`` (the distance in the face's region, less near an edge), normal along
  that face's. A fingertip is always a contact; far away its rows are inert.

Rows as everywhere (``cfjax.contacts.cone_contacts``): J = J_object(p) − J_hand(p), the hand's
part Σ_j z_j × (p − o_j) over the hinges above the fingertip.
"""

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core._pytree import pytree_dataclass, static
from cfjax.core.contacts import cone_contacts, face_slots, object_jacobian, reachable
from cfjax.core.model import Contacts
from cfjax.core.rotations import quat_to_mat, rodrigues


@pytree_dataclass
class Tree:
    """A hand's kinematic tree and fingertips (a pytree; its structure static).

    Attributes:
      parent: (B,) each body's parent's index in the tree, −1 for the world.
      joint: (B,) the index in q of the hinge that turns each body, −1 where it is welded.
      pos: (B, 3), quat: (B, 4) each body's frame in its parent's (m).
      axis: (B, 3), anchor: (B, 3) its hinge's axis and point in its own frame.
      above: (B, n) whether hinge j turns body b (it is b's or an ancestor's).
      tip_body: (T,) each fingertip's body. tip_verts: (T, V, 3) its vertices in that body's frame (m).
    """

    pos: jax.Array
    quat: jax.Array
    axis: jax.Array
    anchor: jax.Array
    above: jax.Array
    tip_verts: jax.Array
    parent: tuple = static(())
    joint: tuple = static(())
    tip_body: tuple = static(())


def forward(tree: Tree, q):
    """The bodies' world poses at joints ``q`` (n,): positions (B, 3), rotations (B, 3, 3), and
    each hinge's world axis and point, (n, 3) each, in q's order."""
    p, R, z, o = [], [], {}, {}
    for b, (parent, j) in enumerate(zip(tree.parent, tree.joint)):
        p0, R0 = (jnp.zeros(3), jnp.eye(3)) if parent < 0 else (p[parent], R[parent])
        Rb, pb = R0 @ quat_to_mat(tree.quat[b]), p0 + R0 @ tree.pos[b]
        if j >= 0:
            z[j], o[j] = Rb @ tree.axis[b], pb + Rb @ tree.anchor[b]
            turned = rodrigues(tree.axis[b] * q[j])
            pb, Rb = pb + Rb @ (tree.anchor[b] - turned @ tree.anchor[b]), Rb @ turned
        p.append(pb), R.append(Rb)
    n = len(z)
    return jnp.stack(p), jnp.stack(R), jnp.stack([z[j] for j in range(n)]), jnp.stack([o[j] for j in range(n)])


def point_jacobian(tree: Tree, axes, anchors, body: int, point):
    """(3, n) the velocity of ``point`` (3,) fixed to ``body`` per joint velocity, from
    :func:`forward`'s hinge ``axes`` and ``anchors``."""
    return (jnp.cross(axes, point - anchors) * tree.above[body][:, None]).T


def _plane_distances(tree: Tree, planes, p_b, R_b, p_o, R_o):
    """(T, V, F) each fingertip vertex's distance to each of the object's face planes (m), for
    :func:`fingertips`' poses and ``planes``: the planes brought into each fingertip's frame, not
    its vertices into the world."""
    tips = np.array(tree.tip_body)
    normals = R_o @ planes[:, :3].T  # (3, F) world
    in_tip = jnp.einsum("tij,if->tjf", R_b[tips], normals)  # (T, 3, F)
    offset = (p_b[tips] - p_o) @ normals + planes[:, 3]  # (T, F)
    return jnp.einsum("tvj,tjf->tvf", tree.tip_verts, in_tip) + offset[:, None]


def fingertips(tree: Tree, planes, p_b, R_b, p_o, R_o):
    """Each fingertip's nearest point to the object: (distance (T,) m, normal (T, 3) from the
    fingertip toward the object, contact point (T, 3)), for the bodies' poses ``p_b`` (B, 3),
    ``R_b`` (B, 3, 3) (:func:`forward`) and the object's ``p_o`` (3,), ``R_o`` (3, 3), its hull's
    faces ``planes`` (F, 4) in its body frame."""
    s = _plane_distances(tree, planes, p_b, R_b, p_o, R_o)
    v = jnp.argmin(s.max(axis=2), axis=1)  # (T,) each fingertip's nearest vertex
    s_v = jnp.take_along_axis(s, v[:, None, None], axis=1)[:, 0]  # (T, F)
    f = jnp.argmax(s_v, axis=1)  # the face it is nearest, by the hull's plane distance
    dist = jnp.take_along_axis(s_v, f[:, None], axis=1)[:, 0]
    out = planes[f, :3] @ R_o.T  # (T, 3) the faces' outward normals, world
    tips = np.array(tree.tip_body)
    vertex = jnp.take_along_axis(jnp.asarray(tree.tip_verts), v[:, None, None], axis=1)[:, 0]  # (T, 3) in its body
    x = p_b[tips] + jnp.einsum("tij,tj->ti", R_b[tips], vertex)
    return dist, -out, x - 0.5 * dist[:, None] * out


def tip_gaps(tree: Tree, planes, qpos):
    """(T,) each fingertip's distance to the object (m) at ``qpos`` (n + 7,), as :func:`hand_contacts` sees it."""
    n = qpos.shape[0] - 7
    p_b, R_b, _, _ = forward(tree, qpos[:n])
    R_o = quat_to_mat(qpos[n + 3:] / jnp.linalg.norm(qpos[n + 3:]))
    return _plane_distances(tree, planes, p_b, R_b, qpos[n:n + 3], R_o).max(axis=2).min(axis=1)


def hand_contacts(tree: Tree, verts, planes, palm, mu, n_d: int = 4):
    """A pure ``query(qpos) -> Contacts`` of the palm and the fingertips, for ``qpos`` (n + 7,)
    [hand n, object position 3, quaternion 4]: ``verts`` (V, 3) the object's hull in its body
    frame, ``planes`` (F, 4) its faces (n, d: n · x + d ≤ 0 inside, |n| = 1), ``palm`` (5,) the
    palm's face (x_min, x_max, y_min, y_max, height; m, world), ``mu`` the friction. The palm's
    ``cfjax.contacts.face_slots`` slots come first (as many as can touch a flat face), then one per
    fingertip."""
    k_palm, n_tips = face_slots(verts), len(tree.tip_body)
    verts, planes, palm = jnp.asarray(verts), jnp.asarray(planes), jnp.asarray(palm)

    def query(qpos) -> Contacts:
        n = qpos.shape[0] - 7
        p_o, R_o = qpos[n:n + 3], quat_to_mat(qpos[n + 3:] / jnp.linalg.norm(qpos[n + 3:]))
        p_b, R_b, axes, anchors = forward(tree, qpos[:n])
        # the palm's face: the hull's lowest vertices over it
        w = p_o + verts @ R_o.T
        v_dist = w[:, 2] - palm[4]
        ok = reachable(v_dist) & (w[:, 0] >= palm[0]) & (w[:, 0] <= palm[1]) & (w[:, 1] >= palm[2]) & (w[:, 1] <= palm[3])
        _, idx = jax.lax.top_k(jnp.where(ok, -v_dist, -jnp.inf), k_palm)
        palm_point = w[idx] - v_dist[idx, None] * jnp.array([0.0, 0.0, 1.0])
        palm_normal = jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0]), (k_palm, 3))
        tip_dist, tip_normal, tip_point = fingertips(tree, planes, p_b, R_b, p_o, R_o)
        point = jnp.concatenate([palm_point, tip_point])
        normal = jnp.concatenate([palm_normal, tip_normal])
        dist = jnp.concatenate([v_dist[idx], tip_dist])
        valid = jnp.concatenate([ok[idx], jnp.ones(n_tips, bool)])
        bodies = [None] * k_palm + list(tree.tip_body)

        def relative(p, body):
            j_hand = jnp.zeros((3, n)) if body is None else point_jacobian(tree, axes, anchors, body, p)
            return jnp.concatenate([object_jacobian(p, p_o, R_o), -j_hand], axis=1)

        jacs = jnp.stack([relative(point[i], b) for i, b in enumerate(bodies)])
        refs = jnp.broadcast_to(jnp.eye(3)[:2], (len(bodies), 2, 3))
        return cone_contacts(normal, refs, jacs, dist, valid, jnp.sum(ok) + n_tips, mu, n_d)

    return query
