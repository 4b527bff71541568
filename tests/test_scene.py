import jax
import mujoco
import numpy as np
import pytest

from cfjax.core import robot
from cfjax.tasks import reorient
from cfjax.core.checks import InvalidInput
from cfjax.sim.scene import CUBE_SIDE, P_REF, build_scene, get_object, hull_vertices
from conftest import needs_assets


def _kin(scene, qpos):
    d = mujoco.MjData(scene.plant)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(scene.plant, d)
    return d


def test_mujoco_chain_matches_franka_dh(cube):
    rng = np.random.default_rng(0)
    flange = cube.plant.body("flange").id
    for _ in range(5):
        q = rng.uniform(robot.FR3.q_min, robot.FR3.q_max)
        d = _kin(cube, np.r_[q, P_REF, 1, 0, 0, 0])
        T = robot.FR3.flange_pose(q)
        np.testing.assert_allclose(d.xpos[flange], T[:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.xmat[flange].reshape(3, 3), T[:3, :3], atol=1e-9)


def test_tray_level_and_centred_at_q_ref(cube):
    d = _kin(cube, cube.initial_qpos())
    R = d.xmat[cube.tray_body].reshape(3, 3)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(d.xpos[cube.tray_body][:2], P_REF[:2], atol=1e-9)
    np.testing.assert_allclose(cube.p_ref, P_REF, atol=1e-12)  # the cube rests exactly at p_ref
    np.testing.assert_allclose(cube.tray_top, P_REF[2] - CUBE_SIDE / 2)


def test_cube_inertia_matches_table_ii(cube):
    assert cube.mass == pytest.approx(0.1)
    np.testing.assert_allclose(cube.inertia, 2e-4, rtol=1e-6)


def test_only_object_contacts_exist(cube):
    m = cube.plant
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in (0, cube.tray_body, cube.object_body):
            assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0, m.geom(g).name


@needs_assets
@pytest.mark.parametrize("name, mass", [("duck", 0.2), ("teapot", 0.1)])
def test_mesh_object_body_frame_is_inertial_frame(name, mass):
    s = build_scene(name)
    b = s.object_body
    assert s.mass == pytest.approx(mass)
    np.testing.assert_allclose(s.plant.body_ipos[b], 0, atol=1e-8)
    np.testing.assert_allclose(np.abs(s.plant.body_iquat[b]), [1, 0, 0, 0], atol=1e-8)
    assert len(hull_vertices(s.plant)) <= 32  # hull within MJX's comfortable size
    # resting upright at p_ref: the lowest hull vertex touches the tray
    d = _kin(s, s.initial_qpos())
    mujoco.mj_collision(s.plant, d)
    assert d.ncon == 0 or min(c.dist for c in d.contact[: d.ncon]) > -1e-6


@pytest.mark.parametrize(
    "args, message",
    [
        (("banana",), "accepted: cube, duck, teapot"),
        (("/nonexistent/thing.stl", 0.1), "does not exist"),
        (("cube", 0.0), "mass must be > 0"),
        (("cube", -1.0), "mass must be > 0"),
        (("cube", float("nan")), "non-finite"),
    ],
)
def test_bad_objects_are_refused(args, message):
    with pytest.raises(InvalidInput, match=message):
        get_object(*args)


def test_missing_asset_folder_names_the_path(tmp_path):
    with pytest.raises(InvalidInput, match=str(tmp_path)):
        get_object("duck", assets=tmp_path)


def test_mesh_needs_a_mass(tmp_path):
    f = tmp_path / "thing.stl"
    f.write_text("solid x\nendsolid x\n")
    with pytest.raises(InvalidInput, match="needs a mass"):
        get_object(str(f))


def test_unreadable_mesh_is_refused(tmp_path):
    for suffix in ("stl", "obj", "ply"):
        f = tmp_path / f"broken.{suffix}"
        f.write_bytes(b"\x00garbage")
        with pytest.raises(InvalidInput, match=f"broken.{suffix}' (holds no surface|is not a {suffix.upper()} mesh)"):
            build_scene(str(f), mass=0.1)


def _triangles(stl: bytes):
    return np.frombuffer(stl[84:], dtype=[("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def test_an_open_mesh_warns_and_takes_its_hull_for_the_mass(tmp_path, box_stl):
    from cfjax.core import resting

    tris = _triangles(box_stl(tmp_path / "box.stl", (0.06, 0.06, 0.06)).read_bytes())
    open_top = tris[~np.all(tris["v"][:, :, 2] > 0, axis=1)]  # the two triangles of the top face gone
    path = tmp_path / "cup.stl"
    path.write_bytes(b"\0" * 80 + np.uint32(len(open_top)).tobytes() + open_top.tobytes())
    with pytest.warns(UserWarning, match="'cup.stl' is not watertight .* convex hull"):
        scene = build_scene(str(path), mass=0.1)
    assert [round(p.tip_deg, 1) for p in resting.resting_poses(scene.vertices)] == [45.0] * 6
    np.testing.assert_allclose(scene.inertia, 0.1 * 0.06**2 / 6, rtol=1e-4)


def test_an_ascii_stl_is_read_as_its_binary_twin(tmp_path, box_stl):
    binary = box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.03))
    lines = ["solid brick"]
    for t in _triangles(binary.read_bytes())["v"]:
        lines += ["  facet normal 0 0 0", "    outer loop", *(f"      vertex {x:.6e} {y:.6e} {z:.6e}" for x, y, z in t),
                  "    endloop", "  endfacet"]
    ascii_stl = tmp_path / "brick_ascii.stl"
    ascii_stl.write_text("\n".join(lines + ["endsolid brick"]) + "\n")
    a, b = build_scene(str(binary), mass=0.1), build_scene(str(ascii_stl), mass=0.1)
    np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-6)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-7)


def test_a_user_mesh_named_like_a_built_in_object_is_not_taken_for_it(tmp_path, box_stl):
    scene = build_scene(str(box_stl(tmp_path / "duck.stl", (0.077, 0.077, 0.077))), mass=0.1)
    assert scene.obj.name == "duck.stl"
    assert reorient.get("sliding", scene) is reorient.FALLBACK["sliding"]


def test_changing_friction_changes_the_model_and_the_plant_alike(cube):
    import dataclasses

    from cfjax.sim.queries import MujocoContacts

    slick = cube.with_physics(friction=0.3)
    g, tray = slick.object_geom, slick.plant.geom("tray").id
    assert slick.friction == 0.3 and slick.plant.geom_friction[[g, tray], 0].tolist() == [0.3, 0.3]
    qpos = cube.initial_qpos()
    a, b = (jax.tree.leaves(MujocoContacts(s)(qpos)) for s in (cube, slick))  # the model's friction cone rows
    assert any(not np.allclose(x, y) for x, y in zip(a, b))
    with pytest.raises(InvalidInput, match="friction 0.3 is not its plant's 0.6: change the physics with Scene.with_physics"):
        dataclasses.replace(cube, friction=0.3)


def test_a_scene_picks_its_cf_model_and_refuses_an_unknown_one(cube):
    import dataclasses

    from cfjax.core import model

    assert model.Params.of(dataclasses.replace(cube, cf_model="sticking")).cf_model == "sticking"
    assert model.Params.of(cube).cf_model == "paper"
    with pytest.raises(InvalidInput, match="unknown cf_model 'stick'; accepted: paper, sticking"):
        dataclasses.replace(cube, cf_model="stick")
    assert model.Params.of(dataclasses.replace(cube, stick=0.3)).stick == 0.3
    with pytest.raises(InvalidInput, match=r"stick must be in \(0, 1\], got 1.5"):
        dataclasses.replace(cube, stick=1.5)


def test_physics_changed_once_serves_the_mismatch_study_and_calibration_alike(cube):
    from cfjax.core import identify
    from cfjax.loops.robustness import mismatched

    plant = mismatched(cube, friction=1.5, mass=1.3, inertia=0.8, com=(0.003, 0.0, 0.0))
    fitted = identify.apply(cube, identify.Physical(0.9, 1.3 * cube.mass, tuple(0.8 * cube.inertia), (0.003, 0.0, 0.0),
                                                    cube.kappa))
    for s in (plant, fitted):
        b = s.object_body
        assert s.plant.geom_friction[s.object_geom, 0] == pytest.approx(0.9) and s.friction == pytest.approx(0.9)
        assert s.plant.body_mass[b] == pytest.approx(0.13) and s.mass == pytest.approx(0.13)
        np.testing.assert_allclose(s.plant.body_inertia[b], 0.8 * cube.inertia, rtol=1e-9)
        np.testing.assert_allclose(s.vertices, cube.vertices - [0.003, 0, 0])  # the body frame at the new centre
        np.testing.assert_allclose(s.p_ref, cube.p_ref + [0.003, 0, 0])  # the mesh rests where it did


def test_every_object_rests_on_the_same_tray(cube, box_stl, tmp_path):
    from cfjax.sim.scene import TRAY_TOP

    brick = build_scene(str(box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.03))), mass=0.1)
    assert cube.tray_top == brick.tray_top == TRAY_TOP
    assert build_scene("cube", tray_top=0.4).tray_top == 0.4


def test_the_robot_is_data_and_the_models_dimension_follows_it(tmp_path):
    """An arm of six joints (the FR3 without its last): the scene, the contact query, the model,
    a plan and the controller all take their sizes from it."""
    import dataclasses

    from cfjax.core import optimizers
    from cfjax import tasks
    from cfjax.loops.controller import Controller, Observation
    from cfjax.sim.queries import MujocoContacts

    six = dataclasses.replace(robot.FR3, name="six", dh=robot.FR3.dh[:6], q_min=robot.FR3.q_min[:6],
                              q_max=robot.FR3.q_max[:6], dq_max=robot.FR3.dq_max[:6], tau_max=robot.FR3.tau_max[:6],
                              kv=robot.FR3.kv[:6], link_mass=robot.FR3.link_mass[:6], q_ref=robot.FR3.q_ref[:6])
    scene = build_scene("cube", robot=six)
    assert scene.plant.nu == 6 and scene.plant.nv == 12 and scene.initial_qpos().shape == (13,)
    contacts = MujocoContacts(scene)(scene.initial_qpos())
    assert contacts.J.shape[1] == 12 and int(contacts.n_found) == 4  # the cube on the level tray
    sampler = optimizers.MPPIConfig(64, n_iters=1, noise=(0.1,) * 6)
    planner = tasks.make_planner(scene, "z+90", "sliding", optimizer=optimizers.HybridConfig(sampler, n_starts=1))
    assert planner.mpc.init(jax.random.PRNGKey(0)).plan.shape == (6, 6)
    ctrl = Controller(scene, "z+90", preset="sliding", optimizer=optimizers.HybridConfig(sampler, n_starts=1))
    q = scene.initial_qpos()
    cmd = ctrl(Observation(0.0, q[:6], np.zeros(6), (0.0, q[6:9], q[9:13])))
    assert cmd.ok and cmd.u.shape == (6,) and np.all(np.abs(cmd.u) <= six.dq_max)
    refused = ctrl(Observation(0.02, np.zeros(7), np.zeros(7)))
    assert not refused.ok and "shape (6,)" in refused.reason
