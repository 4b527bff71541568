import numpy as np
import pytest

from cfjax.core import resting
from cfjax.tasks import reorient
from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import axis_angle, quat_mul
from conftest import needs_assets


def _box(sides):
    h = np.asarray(sides, float) / 2
    return np.array([[x, y, z] for x in (-h[0], h[0]) for y in (-h[1], h[1]) for z in (-h[2], h[2])])


def test_a_cube_rests_on_its_six_faces_and_each_pose_puts_its_face_down():
    poses = resting.resting_poses(_box((0.1, 0.1, 0.1)))
    assert len(poses) == 6
    normals = np.array([p.normal for p in poses])
    np.testing.assert_allclose(np.abs(normals).sum(1), 1.0, atol=1e-9)  # the six axis directions
    assert len({tuple(np.round(n).astype(int)) for n in normals}) == 6
    for p in poses:
        assert p.tip_deg == pytest.approx(45.0) and p.height == pytest.approx(0.05) and p.area == pytest.approx(0.01)
        np.testing.assert_allclose(resting.body_down(p.quat), p.normal, atol=1e-9)


def test_a_brick_tips_more_easily_on_its_end():
    poses = resting.resting_poses(_box((0.16, 0.06, 0.03)))
    assert len(poses) == 6
    flat, end = poses[0], poses[-1]
    assert abs(flat.normal[2]) == pytest.approx(1.0) and abs(end.normal[0]) == pytest.approx(1.0)
    assert flat.tip_deg == pytest.approx(np.degrees(np.arctan(0.03 / 0.015))) and end.tip_deg < 20


def test_a_target_between_faces_is_refused_with_the_nearest_resting_poses():
    poses = resting.resting_poses(_box((0.1, 0.1, 0.1)))
    tilted = np.asarray(axis_angle((1.0, 0, 0), np.pi / 4))
    with pytest.raises(InvalidInput, match="cannot rest in that orientation.*45° away"):
        resting.match(poses, tilted)
    turned = np.asarray(quat_mul(axis_angle((0, 0, 1.0), 1.0), axis_angle((1.0, 0, 0), np.pi / 2)))  # a flip, then a yaw
    np.testing.assert_allclose(resting.match(poses, turned).normal, resting.body_down(turned), atol=1e-9)


def _sphere(n=32, r=0.03):
    """``n`` points spread evenly on a sphere (a Fibonacci lattice): a sphere mesh's 32-vertex hull."""
    i = np.arange(n) + 0.5
    phi, th = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    return r * np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]


@pytest.mark.parametrize("vertices", [_sphere(), _box((0.1, 0.001, 0.001))], ids=["sphere", "needle"])
def test_objects_without_a_stable_face_are_refused(vertices):
    with pytest.raises(InvalidInput, match="no stable resting face"):
        resting.resting_poses(vertices)


@needs_assets
@pytest.mark.parametrize("name", ["duck", "teapot"])
def test_the_meshes_rest_upright_and_on_other_faces(name):
    from cfjax.sim.scene import build_scene

    scene = build_scene(name)
    poses = resting.resting_poses(scene.vertices)
    assert len(poses) >= 3
    up = resting.match(poses, scene.q_up)
    assert up is poses[0]  # upright is the most stable
    assert up.height == pytest.approx(scene.p_ref[2] - scene.tray_top, abs=2e-3)


def test_a_task_for_a_target_the_object_cannot_rest_in_is_refused(cube):


    with pytest.raises(InvalidInput, match="cannot rest in target '0.9238795,0.3826834,0,0'.*nearest"):
        reorient.get("reorient", cube).task(cube, "0.9238795,0.3826834,0,0")  # 45° about x: on an edge
    reorient.get("reorient", cube).task(cube, "0.7071068,0.7071068,0,0")  # 90° about x: on a face


def test_routes_tip_face_to_face_and_halve_long_yaws(cube):

    from cfjax.core.rotations import quat_angle

    poses = resting.resting_poses(cube.vertices)
    q = lambda t: reorient.target_quaternion(cube, t)
    angles = lambda r: [round(float(np.degrees(quat_angle(a, b)))) for a, b in zip(r, r[1:])]
    assert angles(resting.route(poses, cube.q_up, q("z+90"))) == [90]  # one yaw
    assert angles(resting.route(poses, cube.q_up, q("z180"))) == [90, 90]  # through its midpoint
    assert angles(resting.route(poses, cube.q_up, q("x+90"))) == [90]  # one tip
    x180 = resting.route(poses, cube.q_up, q("x180"))
    assert angles(x180) == [90, 90]  # two tips about x, not a tip about y and a half turn
    assert resting.match(poses, x180[1]) not in (resting.match(poses, cube.q_up), resting.match(poses, q("x180")))
    flip_and_half_turn = resting.route(poses, cube.q_up, np.array([0, 0, 0.7071068, 0.7071068]))
    assert angles(flip_and_half_turn) == [90, 90, 90]  # a tip, then a half turn through its midpoint
    for route in (x180, flip_and_half_turn):
        for a in route:  # every stop rests on a face
            resting.match(poses, a, tol_deg=1e-3)
