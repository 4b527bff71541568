"""Calibration from logged motion: the log format and its checks, a fit that recovers the CF model's
own parameters from its own motion, what the data cannot tell, and the fit in the controller."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest

from cfjax.faces import cli
from cfjax.core import identify, logs, model, robot
from cfjax.core.checks import InvalidInput
from cfjax.loops.controller import Controller, Observation
from cfjax.sim.plant import Plant
from cfjax.sim.queries import MujocoContacts

#: What the synthetic plant is: the CF model itself with these parameters.
TRUTH = dict(friction=0.4, mass=0.15, inertia_scale=(1.5, 1.65, 1.35), kappa=2.0)


def cf_log(scene, truth: identify.Physical, seconds=2.0, noise=0.0, motion=1.0, substeps=identify.SUBSTEPS):
    """A log of the CF model as the plant with ``truth``'s parameters: the arm swings about its base
    (the cube slides back and forth on the tray) and yaws the tray."""
    t = scene.period * np.arange(round(seconds / scene.period))
    u = np.zeros((len(t), 7))
    u[:, 0], u[:, 6] = motion * 1.3 * np.sin(2 * np.pi * 1.5 * t), motion * 0.5 * np.sin(2 * np.pi * 2 * t)
    return identify.model_log(scene, truth, u, noise, substeps=substeps)


@pytest.fixture(scope="module")
def truth(cube):
    return identify.Physical(TRUTH["friction"], TRUTH["mass"], tuple(cube.inertia * np.array(TRUTH["inertia_scale"])),
                             (0.0, 0.0, 0.0), TRUTH["kappa"])


@pytest.fixture(scope="module")
def log(cube, truth):
    return cf_log(cube, truth)


@pytest.fixture(scope="module")
def fit(cube, log):
    return identify.fit(cube, [log], horizon=5, iterations=150, learning_rate=0.05, parameters=("friction", "mass", "inertia"))


def test_fit_recovers_the_models_own_parameters(fit, truth, cube):
    assert fit.fitted.friction == pytest.approx(truth.friction, rel=0.05)
    assert fit.fitted.mass == pytest.approx(truth.mass, rel=0.05)
    np.testing.assert_allclose(fit.fitted.inertia[:2], truth.inertia[:2], rtol=0.2)
    assert all(fit.identifiable[p] is True for p in ("friction", "mass"))
    assert fit.fitted.com == (0.0, 0.0, 0.0) and fit.fitted.kappa == cube.kappa  # not asked for: nominal
    assert fit.error_after["final_position_mm"] < 0.25 * fit.error_before["final_position_mm"]
    assert 0 < fit.std["friction"] < 0.05 and np.isnan(fit.std["kappa"])
    assert "friction" in fit.table() and "prediction error" in fit.table()


def test_predictions_in_substeps_follow_a_log_made_in_them(cube, truth):
    """The fit's predictions in two model steps per period follow the model's own motion in two
    (noise-free), and one step per period does not."""
    fine = cf_log(cube, truth, seconds=1.2, substeps=2)
    segs = identify.segments(cube, [fine], horizon=5)
    err = {n: identify.prediction_error(cube, segs, truth, substeps=n)["final_position_mm"] for n in (1, 2)}
    assert err[2] < 0.2 * err[1], err
    with pytest.raises(InvalidInput, match="substeps must be at least 1, got 0"):
        identify.fit(cube, [fine], substeps=0)
    with pytest.raises(InvalidInput, match="substeps must be at least 1, got 1.5"):
        identify.model_log(cube, truth, np.zeros((3, 7)), substeps=1.5)


def test_without_torques_the_mass_is_reported_unidentifiable(cube, log):
    f = identify.fit(cube, [dataclasses.replace(log, tau_ext=None)], horizon=5, iterations=30, learning_rate=0.05,
                     parameters=("friction", "mass"))
    assert "tau_ext" in f.identifiable["mass"] and f.fitted.mass == pytest.approx(cube.mass)
    assert f.identifiable["friction"] is True


def test_motion_that_does_not_slide_leaves_friction_unidentifiable(cube, truth):
    still = cf_log(cube, truth, seconds=1.2, noise=0.005, motion=0.0)  # at rest, seen by a poor camera
    f = identify.fit(cube, [dataclasses.replace(still, tau_ext=None)], horizon=5, iterations=30, parameters=("friction",))
    assert isinstance(f.identifiable["friction"], str) and "standard deviation" in f.identifiable["friction"]
    assert f.fitted.friction == pytest.approx(cube.friction)  # kept nominal, not a confident wrong value


def test_saved_fit_drives_the_controller(cube, fit, tmp_path):
    path = identify.save(tmp_path / "fitted.json", fit)
    p = identify.load(path)
    assert p.friction == pytest.approx(fit.fitted.friction) and p.mass == pytest.approx(fit.fitted.mass)
    moved = dataclasses.replace(p, com=(0.004, 0.0, -0.002))
    s = identify.apply(cube, moved)
    assert (s.friction, s.mass, s.kappa) == (p.friction, p.mass, p.kappa)
    np.testing.assert_allclose(s.vertices, cube.vertices - np.array([0.004, 0.0, -0.002]))
    ctrl = Controller(cube, "z+90", preset="sliding", fitted=path)
    assert float(ctrl.mpc.body.mass) == pytest.approx(p.mass) and ctrl.scene.friction == pytest.approx(p.friction)
    q = cube.initial_qpos()
    cmd = ctrl(Observation(0.0, q[:7], np.zeros(7), (0.0, q[7:10], q[10:14])))
    assert cmd.ok and np.all(np.abs(cmd.u) <= robot.FR3.dq_max)


@pytest.mark.parametrize("text, message", [
    ("{}", "not a file of fitted parameters"),
    (json.dumps({"fitted": {"friction": -1, "mass": 1, "inertia": [1, 1, 1], "com": [0, 0, 0], "kappa": 2}}), "friction"),
    (json.dumps({"fitted": {"friction": 1, "mass": 1, "inertia": [1e-4, 1e-4, 3e-4], "com": [0, 0, 0], "kappa": 2}}), "triangle"),
])
def test_bad_fit_files_are_refused(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(InvalidInput, match=message):
        identify.load(path)


def _arrays(log):
    return {k: getattr(log, k) for k in logs.REQUIRED + logs.OPTIONAL}


@pytest.mark.parametrize("change, message", [
    (lambda a: a | {"t": a["t"][::-1].copy()}, "t must be strictly increasing"),
    (lambda a: a | {"pose_t": np.r_[a["pose_t"][:3], a["pose_t"][2], a["pose_t"][4:]]}, "pose_t must be strictly increasing"),
    (lambda a: a | {"q": np.where(np.arange(len(a["q"]))[:, None] == 5, np.nan, a["q"])}, "q contains non-finite"),
    (lambda a: a | {"u": a["u"][:-1]}, "u must have shape"),
    (lambda a: a | {"pose": a["pose"] * np.r_[1, 1, 1, 2, 2, 2, 2]}, "unit quaternion"),
    (lambda a: {k: v for k, v in a.items() if k != "dq"}, "lacks dq"),
])
def test_bad_logs_are_refused_naming_the_array(log, tmp_path, change, message):
    arrays = {k: v for k, v in change(_arrays(log)).items() if v is not None}
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InvalidInput, match=message):
        logs.load(tmp_path / "bad.npz")


def test_too_little_motion_is_refused_before_fitting(cube, log):
    short = logs.Log(*(getattr(log, k)[:8] for k in ("t", "q", "dq", "u", "pose_t", "pose", "tau_ext")))
    with pytest.raises(InvalidInput, match="usable segments"):
        identify.fit(cube, [short])
    jittery = dataclasses.replace(log, t=log.t * np.r_[1.0, np.full(len(log.t) - 1, 1.5)])
    with pytest.raises(InvalidInput, match="every control period"):
        identify.fit(cube, [jittery])


def test_a_log_without_poses_is_refused(cube, log):
    blind = logs.Log(log.t, log.q, log.dq, log.u, log.pose_t[:1], log.pose[:1], log.tau_ext)
    with pytest.raises(InvalidInput, match="1 object pose"):
        identify.fit(cube, [blind])
    assert len(logs.Recorder().log().t) == 0  # nothing recorded: an empty log, no traceback


def test_recorder_round_trip(cube, tmp_path):
    rec = logs.Recorder()
    q = cube.initial_qpos()
    for k in range(4):
        pose = (k * 0.02, q[7:10], q[10:14]) if k % 2 == 0 else None
        rec.add(Observation(k * 0.02, q[:7], np.zeros(7), pose), np.full(7, 0.1))
        rec.add_torque(np.ones(7))
    back = logs.load(logs.save(tmp_path / "run.npz", rec.log()))
    assert back.t.shape == (4,) and back.pose_t.tolist() == [0.0, 0.04] and back.tau_ext.shape == (4, 7)


def test_plant_torques_match_the_models_at_rest(cube):
    """The convention the mass rests on: MuJoCo's constraint torques on the arm and the CF model's
    J̃_rᵀβ/h agree for the cube resting on the tray."""
    plant = Plant(cube)
    plant.reset(cube.initial_qpos())
    for _ in range(20):
        plant.step(np.zeros(7))
    x, query = plant.state(), MujocoContacts(cube)
    for _ in range(5):  # the model settles to its own resting depth
        x, tau = model.step_with_torque(model.Params.of(cube), model.Body.of(cube), x, jnp.zeros(7), query(np.asarray(x.qpos())))
    np.testing.assert_allclose(np.asarray(tau), plant.external_torque, atol=0.03 * np.abs(plant.external_torque).max())
    assert np.abs(plant.external_torque).max() > 0.3  # the cube's weight, about 1 N, on the wrist


def test_cli_identify(log, tmp_path, capsys):
    path = logs.save(tmp_path / "run.npz", log)
    out = tmp_path / "fitted.json"
    assert cli.main(["identify", str(path), "--parameters", "friction", "--iterations", "20", "--horizon", "5",
                     "--out", str(out)]) == 0
    assert identify.load(out).friction > 0 and "prediction error" in capsys.readouterr().out
    assert cli.main(["identify", str(tmp_path / "missing.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["identify", str(path), "--parameters", "friction,colour"]) == 2
    assert "colour" in capsys.readouterr().err


@pytest.mark.parametrize("damage", [
    lambda b: b[: len(b) // 2],  # truncated
    lambda b: b[:200] + bytes(x ^ 0xFF for x in b[200:260]) + b[260:],  # bytes flipped
    lambda b: b"",  # empty
    lambda b: b"t,q,dq\n0.0,1,2\n",  # a text file
    "npy",  # a .npy renamed .npz
])
def test_a_corrupt_log_exits_2_naming_the_file(log, tmp_path, capsys, damage):
    good = logs.save(tmp_path / "good.npz", log)
    bad = tmp_path / "bad.npz"
    if damage == "npy":
        np.save(tmp_path / "array.npy", log.q)
        (tmp_path / "array.npy").rename(bad)
    else:
        bad.write_bytes(damage(good.read_bytes()))
    assert cli.main(["identify", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "allow_pickle" not in err and "Traceback" not in err


def test_poses_logged_twice_a_microsecond_apart_are_merged_and_the_padding_bounded(cube, log):
    twice = np.sort(np.r_[log.pose_t, log.pose_t + 1e-6])
    with pytest.warns(UserWarning, match=f"{len(log.pose_t)} of {2 * len(log.pose_t)} poses follow the one before"):
        doubled = logs.Log(log.t, log.q, log.dq, log.u, twice, np.repeat(log.pose, 2, axis=0), log.tau_ext)
    np.testing.assert_array_equal(doubled.pose_t, log.pose_t)
    a, b = identify.segments(cube, [log], 5), identify.segments(cube, [doubled], 5)
    assert a.frame_ok.shape == b.frame_ok.shape
    assert a.frame_ok.shape[1] == a.frame_ok.sum(1).max()  # padded to the most poses a segment has, no more


def test_iterations_bound_every_phase_and_each_phase_is_announced(cube, log):
    phases, calls = [], []
    identify.fit(cube, [log], horizon=5, iterations=3, parameters=("friction",), phase=phases.append,
                 progress=lambda i, loss: calls.append(i))
    assert any("prediction error with the nominal values (3 iterations" in p for p in phases)
    assert any("prediction error with the fitted values (3 iterations" in p for p in phases)
    assert max(calls) == 2 and len(calls) >= 6  # the fit and both prediction errors: iterations 0 and 2 of 3


def test_a_saved_fit_is_standard_json_and_names_its_object(cube, fit, tmp_path, box_stl):
    path = identify.save(tmp_path / "fitted.json", fit)
    doc = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"{c} is not standard JSON"))
    assert doc["std"]["com"] == [None, None, None]  # not fitted
    assert doc["object"]["name"] == "cube"
    assert identify.load(path, cube).mass == pytest.approx(fit.fitted.mass)
    from cfjax.sim.scene import build_scene

    brick = build_scene(str(box_stl(tmp_path / "cube.stl", (0.077, 0.077, 0.077))), mass=0.1)  # another cube
    with pytest.raises(InvalidInput, match="was fitted to 'cube' .*not to this object, 'cube.stl'"):
        Controller(brick, "z+90", preset="sliding", fitted=path)
    doc.pop("object")
    (tmp_path / "old.json").write_text(json.dumps(doc))
    with pytest.raises(InvalidInput, match="does not say which object"):
        identify.load(tmp_path / "old.json", cube)


@pytest.mark.parametrize("field, value, message", [
    ("inertia", [float("nan"), 1e-4, 1e-4], "inertia contains non-finite"),
    ("inertia", [float("inf"), 1e-4, 1e-4], "inertia contains non-finite"),
    ("kappa", 1e30, "kappa 1e\\+30 is outside"),
    ("inertia", [1e-4, 1e-4, 1e-4, 1e-4], "inertia must have shape \\(3,\\)"),
    ("mass", 1000.0, "mass 1000.0 is outside"),
    ("mass", 1e-9, "mass 1e-09 is outside"),
    ("friction", 1e6, "friction 1000000.0 is outside"),
])
def test_implausible_fitted_values_are_refused_naming_the_file_and_field(cube, tmp_path, field, value, message):
    values = identify.Physical.nominal(cube).as_dict() | {field: value}
    path = tmp_path / "fitted.json"
    path.write_text(json.dumps({"object": identify.object_identity(cube.obj), "fitted": values}))
    with pytest.raises(InvalidInput, match=f"{path}: {message}"):
        identify.load(path, cube)
    with pytest.raises(InvalidInput, match=message):
        identify.apply(cube, identify.Physical(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}))


def test_the_same_log_given_twice_is_used_once(log, tmp_path, capsys):
    path = logs.save(tmp_path / "run.npz", log)
    copy = tmp_path / "copy.npz"
    copy.write_bytes(path.read_bytes())
    args = ["--parameters", "friction", "--iterations", "3", "--horizon", "5"]
    assert cli.main(["identify", str(path), str(path), str(copy), *args]) == 0
    out = capsys.readouterr()
    assert out.err.count("is the same log as") == 2 and "1 log(s)" in out.out
