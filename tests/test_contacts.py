import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from cfjax.loops import loop
from cfjax.core import model, robot
from cfjax.core.contacts import MAX_FACE_CONTACTS, face_contacts, face_slots
from cfjax.core.model import PAD_DIST
from cfjax.sim.queries import MujocoContacts, mjx_contacts
from cfjax.core.rotations import axis_angle, quat_mul
from cfjax.sim.scene import ObjectSpec, build_scene


def _tilted(scene, dz=-0.002, angle=0.05, axis=(1.0, 0.3, 0.0)):
    """The object slightly tilted and pressed into the tray: contacts of different depths."""
    q = scene.initial_qpos()
    q[9] += dz
    q[10:14] = np.asarray(quat_mul(axis_angle(axis, angle), scene.q_up))
    return q


def test_rows_signs_with_unit_velocities(cube):
    c = MujocoContacts(cube)(_tilted(cube))
    rows = np.asarray(c.J)[np.repeat(np.asarray(c.active), c.n_d)]
    assert len(rows) == 4 * c.n_d
    up = np.zeros(13)
    up[2] = 1.0  # object moving up (world z)
    np.testing.assert_allclose(rows @ up, 1.0, atol=1e-9)
    # the tray moving up: joint velocities whose tray velocity is +z (least squares through the arm)
    d = mujoco.MjData(cube.plant)
    d.qpos[:] = cube.initial_qpos()
    mujoco.mj_forward(cube.plant, d)
    jacp = np.zeros((3, cube.plant.nv))
    mujoco.mj_jac(cube.plant, d, jacp, None, d.xpos[cube.tray_body], cube.tray_body)
    jr = np.zeros((6, 7))
    jacr = np.zeros((3, cube.plant.nv))
    mujoco.mj_jacBody(cube.plant, d, jacp, jacr, cube.tray_body)
    jr[:3], jr[3:] = jacp[:, :7], jacr[:, :7]
    qdot = np.linalg.lstsq(jr, [0, 0, 1, 0, 0, 0], rcond=None)[0]
    tray_up = np.r_[np.zeros(6), qdot]
    np.testing.assert_allclose(rows @ tray_up, -1.0, atol=1e-6)


def test_normal_jacobian_matches_finite_differences_of_distance(cube):
    """J_n · dq = dφ: perturb the arm's joints and the object's position. Contacts are kept in
    order of depth, which the small perturbation does not change."""
    query = MujocoContacts(cube)
    q = _tilted(cube)
    c = query(q)
    eps = 1e-6
    for k, col in [(0, 6), (1, 7), (3, 9), (6, 12), (7, 0), (9, 2)]:  # (qpos index, velocity column)
        qp, qm = q.copy(), q.copy()
        qp[k] += eps
        qm[k] -= eps
        fd = (query(qp).phi[::4][:4] - query(qm).phi[::4][:4]) / (2 * eps)
        np.testing.assert_allclose(fd, np.asarray(c.normal)[:4, col], atol=1e-4)


def test_a_thin_object_rests_on_its_base_alone():
    """A tile 3 cm tall, moved MARGIN (3 cm) down for the detector, comes out below the 1 cm
    tray, where MuJoCo's shortest way out is down: no contact may push it that way, and its top
    (within MARGIN of the face) is no contact either. Resting, it stays put in the CF model."""
    tile = build_scene(ObjectSpec("tile", 0.05, half_size=(0.02, 0.02, 0.015)))
    c = MujocoContacts(tile)(tile.initial_qpos())
    normals = np.asarray(c.normal)[np.asarray(c.active), :3]
    assert len(normals) == 4 and np.all(normals[:, 2] > 0.99)
    x = model.State.from_mujoco(jnp.asarray(tile.initial_qpos()), jnp.zeros(13))
    traj = loop.simulate_model(tile, model.Params.of(tile), model.Body.of(tile), x, loop.hold_arm(tile), 50)
    assert np.abs(np.asarray(traj.q_o[:, :3]) - tile.p_ref).max() < 2e-3


def test_padding_and_dropping(cube):
    c = MujocoContacts(cube, n_contacts=2)(_tilted(cube))
    assert c.phi.shape == (8,) and c.J.shape == (8, 13)
    assert int(c.n_found) == 4 and int(c.n_dropped) == 2
    full = MujocoContacts(cube, n_contacts=8)(_tilted(cube))
    deepest = np.sort(np.asarray(full.phi[::4]))[:2]
    np.testing.assert_allclose(np.sort(np.asarray(c.phi[::4])), deepest)
    assert np.all(np.asarray(full.phi[16:]) == PAD_DIST) and np.all(np.asarray(full.J[16:]) == 0)


def test_no_contact_far_from_the_tray(cube):
    q = cube.initial_qpos(p=cube.p_ref + [0, 0, 0.2])
    c = MujocoContacts(cube)(q)
    assert int(c.n_found) == 0 and not np.any(np.asarray(c.active))


@pytest.mark.timeout(300)
@pytest.mark.parametrize("scene_name, rtol", [("cube", 0.02), ("duck", 0.1)])
def test_mujoco_and_mjx_agree(scene_name, rtol, request):
    """Same contacts (count, depths) and the same model prediction from either query. Mesh
    contact points come from different algorithms (MuJoCo's multi-point CCD, MJX's clipping), so
    for the duck the predicted velocities agree to 10 %."""
    scene = request.getfixturevalue(scene_name)
    ref = MujocoContacts(scene)
    query = jax.jit(jax.vmap(mjx_contacts(scene)))
    states = [_tilted(scene, dz, ang) for dz, ang in [(-0.002, 0.05), (0.004, 0.1), (-0.001, -0.08)]]
    batch = query(jnp.asarray(np.array(states)))
    params, body = model.Params.of(scene), model.Body.of(scene)
    x = model.State(q_o=None, v_o=jnp.zeros(6), q_r=None, v_r=jnp.zeros(7))
    u = jnp.asarray([0.1, -0.2, 0.1, 0.2, 0.0, 0.3, 0.0])
    for i, q in enumerate(states):
        a = ref(q)
        b = jax.tree.map(lambda v: v[i], batch)
        assert int(a.n_found) == int(b.n_found), (a.n_found, b.n_found)
        np.testing.assert_allclose(np.sort(a.phi), np.sort(b.phi), atol=5e-4)
        s = x.replace(q_o=jnp.asarray(q[7:]), q_r=jnp.asarray(q[:7]))
        va = model.step(params, body, s, u, a).v_o
        vb = model.step(params, body, s, u, b).v_o
        np.testing.assert_allclose(va, vb, atol=rtol * (1 + float(jnp.abs(va).max())))


def _sorted_rows(c):
    """(phi, J) of the active rows, in an order independent of the slot order."""
    rows = np.repeat(np.asarray(c.active), c.n_d)
    phi, J = np.asarray(c.phi)[rows], np.asarray(c.J)[rows]
    order = np.lexsort((J @ np.arange(1.0, 14.0), phi))
    return phi[order], J[order]


def test_tray_kinematics_match_mujoco(cube):
    kin, d = jax.jit(robot.FR3.tray_kinematics(*cube.mount)), mujoco.MjData(cube.plant)
    jacp, jacr = np.zeros((3, cube.plant.nv)), np.zeros((3, cube.plant.nv))
    for seed in range(3):
        d.qpos[:] = cube.initial_qpos()
        d.qpos[:7] += np.random.default_rng(seed).normal(0, 0.3, 7)
        mujoco.mj_forward(cube.plant, d)
        mujoco.mj_jacBody(cube.plant, d, jacp, jacr, cube.tray_body)
        T, jp, jr = kin(jnp.asarray(d.qpos[:7]))
        np.testing.assert_allclose(T[:3, 3], d.xpos[cube.tray_body], atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], d.xmat[cube.tray_body].reshape(3, 3), atol=1e-9)
        np.testing.assert_allclose(jp, jacp[:, :7], atol=1e-9)
        np.testing.assert_allclose(jr, jacr[:, :7], atol=1e-9)


def test_face_contacts_equal_mujoco_at_the_linearisation_point_and_follow_motion(cube):
    kin = robot.FR3.tray_kinematics(*cube.mount)
    around = face_contacts(cube.vertices, cube.tray_half, kin, cube.friction)
    q = _tilted(cube)
    q[:7] += np.random.default_rng(0).normal(0, 0.05, 7)
    for got, want in zip(_sorted_rows(around(jnp.asarray(q))(jnp.asarray(q))), _sorted_rows(MujocoContacts(cube)(q))):
        np.testing.assert_allclose(got, want, atol=1e-9)
    # the object lifted by 1 cm along the tray's normal (the arm still): every distance grows by
    # 1 cm and the rows are MuJoCo's there
    lifted = q.copy()
    lifted[7:10] += 0.01 * np.asarray(kin(jnp.asarray(q[:7]))[0][:3, 2])
    phi0, _ = _sorted_rows(around(jnp.asarray(q))(jnp.asarray(q)))
    phi1, J1 = _sorted_rows(around(jnp.asarray(q))(jnp.asarray(lifted)))
    np.testing.assert_allclose(phi1 - phi0, 0.01, atol=1e-9)
    np.testing.assert_allclose(J1, _sorted_rows(MujocoContacts(cube)(lifted))[1], atol=1e-9)


def _prism(n, radius, height):
    ring = np.c_[radius * np.cos(2 * np.pi * np.arange(n) / n), radius * np.sin(2 * np.pi * np.arange(n) / n)]
    return np.r_[np.c_[ring, np.full(n, -height / 2)], np.c_[ring, np.full(n, height / 2)]]


def test_face_slots_count_what_a_hull_can_put_on_the_face():
    # a box has at most 4 corners in its lower half; a hexagonal prism 6 on its base; a 12-gon
    # prism's base has 12, more than a rollout keeps
    assert face_slots(np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.03, 0.03) for z in (-0.02, 0.02)])) == 4
    assert face_slots(_prism(6, 0.05, 0.06)) == 6
    assert face_slots(_prism(12, 0.05, 0.04)) == MAX_FACE_CONTACTS


def test_the_cubes_four_slots_hold_every_face_contact(cube):
    kin = robot.FR3.tray_kinematics(*cube.mount)
    slots = face_slots(cube.vertices)
    few, every = (face_contacts(cube.vertices, cube.tray_half, kin, cube.friction, n) for n in (slots, len(cube.vertices)))
    assert slots == 4
    q = _tilted(cube)
    for angle in np.linspace(0.0, np.pi / 2, 7):  # turned about x from one face down to the next: 2-4 contacts
        qa = q.copy()
        qa[10:14] = np.asarray(quat_mul(jnp.asarray(q[10:14]), axis_angle(jnp.array([1.0, 0.0, 0.0]), angle)))
        a, b = few(jnp.asarray(qa))(jnp.asarray(qa)), every(jnp.asarray(qa))(jnp.asarray(qa))
        assert 2 <= int(a.n_found) == int(b.n_found) <= slots
        for got, want in zip(_sorted_rows(a), _sorted_rows(b)):
            np.testing.assert_allclose(got, want, atol=1e-12)
