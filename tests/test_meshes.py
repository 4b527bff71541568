"""A user's object as it comes: any frame, STL, OBJ or PLY, millimetres, a density, a rounded bottom."""

import numpy as np
import pytest
import trimesh

import cfjax
from cfjax import cli
from cfjax.core import resting
from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import quat_to_mat

WEDGE = np.array([[u, x, v] for x in (-0.05, 0.05) for u, v in ((-0.03, 0.0), (0.03, 0.0), (-0.03, 0.04))])


def turned(points, seed=0):
    q = np.random.default_rng(seed).normal(size=4)
    return points @ np.asarray(quat_to_mat(q / np.linalg.norm(q))).T


def save(points, path, scale=1.0):
    trimesh.convex.convex_hull(points * scale).export(path)
    return str(path)


def pebble(seed=1, axes=(0.045, 0.035, 0.015), n=300):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True) * np.asarray(axes)


def test_a_mesh_in_a_random_frame_starts_in_its_most_stable_pose(tmp_path):
    scene = cfjax.build_scene(save(turned(WEDGE), tmp_path / "wedge.stl"), mass=0.12)
    poses = resting.resting_poses(scene.vertices)
    assert resting.match(poses, scene.q_up) is poses[0]  # the most stable
    down = resting.body_down(scene.q_up)
    assert poses[0].normal @ down > np.cos(np.radians(1.0))  # resting on it, not tilted
    lowest = np.min(scene.vertices @ np.asarray(quat_to_mat(scene.q_up)).T, axis=0)[2] + scene.p_ref[2]
    assert lowest == pytest.approx(scene.tray_top, abs=1e-6)  # on the tray's surface
    other = cfjax.build_scene(save(turned(WEDGE), tmp_path / "wedge.stl"), mass=0.12, start=1)
    assert resting.match(poses, other.q_up) is poses[1]
    with pytest.raises(InvalidInput, match=r"start pose 9 does not exist: the object rests in poses 0–"):
        cfjax.build_scene(str(tmp_path / "wedge.stl"), mass=0.12, start=9)
    with pytest.raises(InvalidInput, match="cannot rest in start"):
        cfjax.build_scene(str(tmp_path / "wedge.stl"), mass=0.12, start="0.9238795,0.3826834,0,0")


def test_obj_and_ply_in_millimetres_give_the_stls_poses_and_mass_properties(tmp_path):
    points = turned(WEDGE, 3)
    stl = cfjax.build_scene(save(points, tmp_path / "w.stl"), density=700)
    for suffix in ("obj", "ply"):
        other = cfjax.build_scene(save(points, tmp_path / f"w.{suffix}", scale=1000), density=700, scale=0.001)
        assert other.mass == pytest.approx(stl.mass, rel=1e-6)
        np.testing.assert_allclose(other.inertia, stl.inertia, rtol=1e-5)
        np.testing.assert_allclose(other.file_com, stl.file_com, atol=1e-7)
        a, b = resting.resting_poses(stl.vertices), resting.resting_poses(other.vertices)
        assert [round(p.tip_deg, 3) for p in a] == [round(p.tip_deg, 3) for p in b]
    volume = trimesh.convex.convex_hull(points).volume
    assert stl.mass == pytest.approx(700 * volume, rel=1e-6)  # the density times the solid's volume (STL: float32)


def test_a_rounded_bottom_is_a_resting_region_where_no_facet_is_a_face(tmp_path):
    poses = resting.resting_poses(pebble() - pebble().mean(0))
    assert len(poses) == 2  # its two flat sides, not its rim
    assert {round(abs(p.normal[2])) for p in poses} == {1}
    assert all(p.tip_deg > 20 for p in poses)
    from cfjax.sim.scene import build_scene

    assert len(resting.resting_poses(build_scene("cube").vertices)) == 6  # the cube keeps its six faces
    with pytest.raises(InvalidInput, match="no stable resting face"):  # a sphere rests anywhere: no pose
        resting.resting_poses(pebble(2, (0.03, 0.03, 0.03), 400))


@pytest.mark.parametrize("write, kwargs, message", [
    (lambda p: p.write_bytes(b""), {"mass": 0.1}, "is empty"),
    (lambda p: p.write_bytes(b"\x00garbage not a mesh"), {"mass": 0.1}, "holds no surface|is not a STL mesh"),
    (lambda p: trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]]).export(p),
     {"mass": 0.1}, "is flat"),
    (lambda p: p.write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex nan 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                            "endloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 1\nvertex 1 0 0\nvertex 0 1 0\n"
                            "endloop\nendfacet\nendsolid x\n"), {"mass": 0.1}, "non-finite vertices"),
    (lambda p: save(WEDGE, p), {"mass": 0.1, "density": 700}, "a mass or a density, not both"),
    (lambda p: save(WEDGE, p), {}, "needs a mass in kg or a density"),
    (lambda p: save(WEDGE, p), {"mass": 0.1, "scale": 1000}, "1000 times too big"),
    (lambda p: save(WEDGE, p), {"mass": 0.1, "scale": -1}, "scale must be > 0"),
])
def test_bad_meshes_and_their_options_are_refused_naming_why(tmp_path, write, kwargs, message):
    path = tmp_path / "thing.stl"
    write(path)
    with pytest.raises(InvalidInput, match=message):
        cfjax.build_scene(str(path), **kwargs)


def test_the_cli_takes_a_millimetre_obj_with_a_density_and_prints_its_mass_properties(tmp_path, capsys):
    path = save(turned(WEDGE, 5), tmp_path / "wedge.obj", scale=1000)
    assert cli.main(["poses", "--object", path, "--scale", "0.001", "--density", "700"]) == 0
    out = capsys.readouterr().out
    assert "mass 0.084 kg" in out and "principal inertia" in out and "centre of mass" in out and "0 (start)" in out
    assert cli.main(["run", "--object", path, "--scale", "0.001", "--density", "700", "--start", "1", "--steps", "2",
                     "--optimizer", "mppi"]) == 0
    assert cli.main(["run", "--object", path, "--density", "700", "--steps", "2"]) == 2  # millimetres read as metres
    assert "scale it by 0.001" in capsys.readouterr().err


def test_a_sweep_takes_millimetre_meshes_with_a_density_and_its_replay_rebuilds_them(tmp_path, capsys):
    import json

    path = save(turned(WEDGE, 5), tmp_path / "wedge.obj", scale=1000)
    out, again = tmp_path / "sweep.json", tmp_path / "replay.json"
    argv = ["sweep", "--objects", path, "--scale", "0.001", "--density", "700", "--targets", "z+90", "--trials", "1",
            "--steps", "2", "--backend", "mujoco", "--optimizer", "mppi", "--json", str(out)]
    assert cli.main(argv) == 0
    doc = json.loads(out.read_text())
    assert (doc["scale"], doc["density"], doc["rows"][0]["object"]) == (0.001, 700.0, path)
    assert cli.main(["replay", str(out), "--seed", "0", "--json", str(again)]) == 0
    assert json.loads(again.read_text())["masses"][path] == pytest.approx(700 * 1.2e-4, rel=1e-5)  # rebuilt from the density
