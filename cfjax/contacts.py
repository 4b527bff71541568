"""Contact queries: the fixed-size (φ̃, J̃) the contact model needs, from MuJoCo or MJX.

For each object–tray or object–floor contact i (normal n_i pointing from the tray/floor to the
object; tangent directions d_ij spaced evenly from the tray's x axis, or the world's for the
floor) the n_d rows of J̃ are J_n − μ J_d,j of eq. (6), over the velocities
v = [v_o (6, MuJoCo's free-joint order: linear world, angular body), v_r (7 joints)], with
J = J_object(p_i) − J_environment(p_i): a row is positive while the contact separates.

Contacts are wanted slightly *before* touching (distance up to ``margin``). MJX supports no
contact margin for meshes, so both implementations do the same instead: the detector runs with
the object moved by ``margin`` against the tray's normal, and each reported distance gets
``margin·(n·z_tray)`` back (exact for contacts on the tray's face, whose normal is z_tray).
Jacobians are taken at the true configuration.

Contacts are padded to ``n_contacts``: padding rows have J̃ = 0 and φ̃ = :data:`PAD_DIST` and are
inert in the model. When more are found, the deepest are kept and the rest counted.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from cfjax._pytree import pytree_dataclass, static
from cfjax.scene import Scene

PAD_DIST = 1.0
NV = 13  # object 6 + arm 7
MARGIN = 0.03


@pytree_dataclass
class Contacts:
    """Padded contact description (a pytree; batch it with vmap).

    Attributes:
      phi: (n_contacts * n_d,) φ̃: signed distance of each row's contact (m).
      J: (n_contacts * n_d, 13) J̃ over [v_o, v_r].
      normal: (n_contacts, 13) normal Jacobian J_n of each contact (zero for padding).
      active: (n_contacts,) whether a slot holds a real contact.
      n_found: contacts the detector reported within the margin (may exceed n_contacts).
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


def _reorder(jac):
    """(…, 13) columns from MuJoCo's qvel order [arm 7, object 6] to the model's [object 6, arm 7]."""
    return jnp.concatenate([jac[..., 7:13], jac[..., 0:7]], axis=-1)


def _cone_rows(n, env_xmat, jac_rel, dist, mu, n_d):
    """One contact's rows: φ̃ (n_d,), J̃ (n_d, 13), J_n (13,), from its (3, 13) relative Jacobian."""
    x, y = env_xmat[:, 0], env_xmat[:, 1]
    ref = jnp.where(jnp.abs(jnp.dot(x, n)) < 0.9, x, y)
    t1 = ref - jnp.dot(ref, n) * n
    t1 = t1 / jnp.maximum(jnp.linalg.norm(t1), 1e-12)
    t2 = jnp.cross(n, t1)
    ang = 2 * jnp.pi * jnp.arange(n_d) / n_d
    d = jnp.cos(ang)[:, None] * t1 + jnp.sin(ang)[:, None] * t2  # (n_d, 3)
    Jn = n @ jac_rel
    return jnp.full((n_d,), dist), Jn[None] - mu * (d @ jac_rel), Jn


def _from_candidates(dist_shifted, normal, jac_rel, env_xmat, ok, tray_z, n_contacts, mu, n_d):
    """Padded :class:`Contacts` from detector candidates (shifted by the margin; see module doc).

    Args: per candidate k: ``dist_shifted`` (K,), ``normal`` (K, 3) tray/floor → object,
      ``jac_rel`` (K, 3, 13), ``env_xmat`` (K, 3, 3) orientation of the tray/floor body, ``ok`` (K,)
      whether it is an object contact within the margin; ``tray_z`` (3,).
    """
    # MJX's convex collider repeats a point when it finds fewer than its fixed count: keep one.
    same = jnp.all(jnp.abs(jac_rel[:, None] - jac_rel[None]) < 1e-9, axis=(2, 3)) & (
        jnp.abs(dist_shifted[:, None] - dist_shifted[None]) < 1e-9
    )
    earlier = jnp.tril(same & ok[None, :], k=-1).any(axis=1)
    ok = ok & ~earlier
    n_found = jnp.sum(ok)
    k = min(n_contacts, dist_shifted.shape[0])
    _, idx = jax.lax.top_k(jnp.where(ok, -dist_shifted, -jnp.inf), k)
    idx = jnp.concatenate([idx, jnp.repeat(idx[:1], n_contacts - k)])
    valid = ok[idx] & (jnp.arange(n_contacts) < k)
    n = normal[idx]
    dist = dist_shifted[idx] + MARGIN * (n @ tray_z)
    rows = jax.vmap(_cone_rows, in_axes=(0, 0, 0, 0, None, None))
    phi, J, Jn = rows(n, env_xmat[idx], jac_rel[idx], dist, mu, n_d)
    return Contacts(
        phi=jnp.where(valid[:, None], phi, PAD_DIST).reshape(-1),
        J=jnp.where(valid[:, None, None], J, 0.0).reshape(-1, NV),
        normal=jnp.where(valid[:, None], Jn, 0.0),
        active=valid,
        n_found=n_found,
        n_d=n_d,
    )


class MujocoContacts:
    """Contact queries on the CPU with MuJoCo (``mj_collision`` + ``mj_jac``).

    ``MujocoContacts(scene)(qpos) -> Contacts`` for ``qpos`` (14,) in MuJoCo order
    [arm 7, object position 3, object quaternion 4].
    """

    #: Detector candidates considered (MuJoCo reports a few per geom pair).
    MAX_CANDIDATES = 32

    def __init__(self, scene: Scene, n_contacts: int = 8, n_d: int = 4, mu: float = 0.6):
        self.scene = scene
        self.data = mujoco.MjData(scene.plant)
        self._jac = np.zeros((3, scene.plant.nv))
        self._jac_env = np.zeros((3, scene.plant.nv))
        self._finish = jax.jit(lambda *a: _from_candidates(*a, n_contacts=n_contacts, mu=mu, n_d=n_d))

    def __call__(self, qpos) -> Contacts:
        m, d, s = self.scene.plant, self.data, self.scene
        qpos = np.asarray(qpos, dtype=float)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        tray_z = d.xmat[s.tray_body].reshape(3, 3)[:, 2].copy()
        d.qpos[7:10] -= MARGIN * tray_z
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        found = []
        for c in d.contact[: d.ncon]:
            if s.object_geom in (c.geom1, c.geom2) and c.dist <= 0:
                sign = 1.0 if c.geom2 == s.object_geom else -1.0  # MuJoCo's normal: geom1 → geom2
                env = m.geom_bodyid[c.geom1 if sign > 0 else c.geom2]
                found.append((c.dist, sign * c.frame[:3], c.pos.copy(), env))
        found.sort(key=lambda f: f[0])
        K = self.MAX_CANDIDATES
        dist, normal = np.ones(K), np.tile([0.0, 0.0, 1.0], (K, 1))
        jac_rel, env_xmat = np.zeros((K, 3, NV)), np.tile(np.eye(3), (K, 1, 1))
        ok = np.zeros(K, bool)
        d.qpos[:] = qpos  # Jacobians at the true configuration
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for k, (dist_k, n, pos, env) in enumerate(found[:K]):
            point = pos + 0.5 * MARGIN * tray_z
            mujoco.mj_jac(m, d, self._jac, None, point, s.object_body)
            rel = self._jac.copy()
            if env != 0:
                mujoco.mj_jac(m, d, self._jac_env, None, point, env)
                rel -= self._jac_env
            dist[k], normal[k], jac_rel[k], env_xmat[k], ok[k] = dist_k, n, _reorder(rel), d.xmat[env].reshape(3, 3), True
        contacts = self._finish(dist, normal, jac_rel, env_xmat, ok, tray_z)
        return contacts.replace(n_found=jnp.asarray(len(found)))


def mjx_contacts(scene: Scene, n_contacts: int = 8, n_d: int = 4, mu: float = 0.6):
    """A pure, jit/vmap-able ``query(qpos) -> Contacts`` with MJX, equivalent to :class:`MujocoContacts`."""
    from mujoco import mjx

    m = mjx.put_model(scene.plant)
    obj_geom, obj_body, tray_body = scene.object_geom, scene.object_body, scene.tray_body
    geom_body = jnp.asarray(scene.plant.geom_bodyid)

    def query(qpos):
        d = mjx.com_pos(m, mjx.kinematics(m, mjx.make_data(m).replace(qpos=qpos)))
        tray_z = d.xmat[tray_body][:, 2]
        shifted = qpos.at[7:10].add(-MARGIN * tray_z)
        c = mjx.collision(m, mjx.kinematics(m, d.replace(qpos=shifted)))._impl.contact
        g1, g2 = c.geom[:, 0], c.geom[:, 1]
        ok = ((g1 == obj_geom) | (g2 == obj_geom)) & (c.dist <= 0)
        sign = jnp.where(g2 == obj_geom, 1.0, -1.0)
        env = geom_body[jnp.where(sign > 0, g1, g2)]
        normal = sign[:, None] * c.frame[:, 0]

        def jac_rel(pos, eb):
            point = pos + 0.5 * MARGIN * tray_z
            jo, _ = mjx.jac(m, d, point, obj_body)
            je, _ = mjx.jac(m, d, point, eb)
            return _reorder((jo - jnp.where(eb == 0, 0.0, je)).T)

        jacs = jax.vmap(jac_rel)(c.pos, env)
        return _from_candidates(c.dist, normal, jacs, d.xmat[env], ok, tray_z, n_contacts, mu, n_d)

    return query
