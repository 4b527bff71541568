"""The command line: results, outputs, and every bad input refused before any work with a message
that names it (exit 2), never a traceback; a failed plot or video never loses the results."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from cfjax.faces import cli
from cfjax.sim import render

QUICK = ["--steps", "5", "--optimizer", "mppi"]


def test_cli_writes_json_and_equal_seeds_give_equal_results(tmp_path):
    paths = [tmp_path / "a.json", tmp_path / "b.json"]
    for p in paths:
        assert cli.main(["run", "--steps", "25", "--trials", "2", "--seed", "3", "--optimizer", "mppi", "--json", str(p)]) == 0
    a, b = (json.loads(p.read_text()) for p in paths)
    row, = a["rows"]
    for key in ("success_rate", "success_rate_strict", "outcomes"):
        assert key in row
    assert a["task"] == "reorient" and row["move"] == "sliding" and a["compile_s"] > 0 and "plan_ms" in a
    assert a["plan_device"] == "cpu"
    assert [t["seed"] for t in row["outcomes"]] == [3, 4]
    assert row == b["rows"][0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--object", "banana"], "accepted: cube, duck, teapot"),
        (["run", "--object", "/no/such.stl", "--mass", "0.1"], "does not exist"),
        (["run", "--mass", "-1"], "mass must be > 0"),
        (["run", "--optimizer", "adam"], "accepted: mppi"),
        (["run", "--model", "stick"], "unknown --model 'stick'; accepted: paper, sticking"),
        (["run", "--preset", "juggling"], "accepted: auto, reorient, sliding"),
        (["run", "--plan-device", "tpu"], "plan device 'tpu'; accepted: auto, cpu, gpu"),
        (["run", "--plan-device", "gpu"], "plan device 'gpu': JAX sees no accelerator here"),
        (["view", "--plan-device", "gpu"], "plan device 'gpu': JAX sees no accelerator here"),
        (["run", "--preset", "sliding", "--target", "x+90"], "about the vertical only; target 'x+90' puts another face down"),
        (["run", "--target", "0.9238795,0.3826834,0,0"], "cannot rest in target"),
        (["run", "--target", "1,2"], "accepted"),
        (["run", "--trials", "0"], "must be > 0"),
        (["run", "--seed", "-1"], "--seed must be in [0, 2147483647]"),
        (["run", "--seed", "99999999999999999999"], "--seed must be in [0, 2147483647]"),
        (["run", "--seed", "2147483647", "--trials", "2"], "--seed must be in [0, 2147483646] for 2 trial(s)"),
        (["sweep", "--seed", "-5", "--trials", "1"], "seed must be in"),
        (["run", "--json", "/proc/x.json"], "cannot write in '/proc'"),
        (["sweep", "--json", "/proc/x.json", "--trials", "1"], "cannot write in '/proc'"),
        (["run", "--json", "results.txt"], "must end in .json"),
        (["run", "--plot", "/proc/x.png"], "cannot write in '/proc'"),
        (["run", "--plot", "cost.xyz"], "must end in .png or .pdf"),
        (["run", "--video", "out.mp4"], "must end in .gif"),
        (["sweep", "--objects", "thing.stl:heavy"], "PATH:KG"),
        (["sweep", "--realtime", "--backend", "mjx", "--trials", "1"], "realtime runs on the mujoco backend (a plant per trial), not 'mjx'"),
    ],
)
def test_cli_refuses_bad_input(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_folder_given_as_json_is_refused_before_any_trial(tmp_path, capsys):
    assert cli.main(["run", "--json", str(tmp_path)] + QUICK) == 2
    out = capsys.readouterr()
    assert "is a folder" in out.err and "success" not in out.out  # refused before the first trial


def test_a_failing_plot_keeps_the_json(tmp_path, monkeypatch, capsys):
    def broken(*a, **k):
        raise RuntimeError("no space left for the figure")

    from cfjax.faces import plots

    monkeypatch.setattr(plots, "cost", broken)
    out = tmp_path / "ok.json"
    assert cli.main(["run", "--json", str(out), "--plot", str(tmp_path / "cost.png")] + QUICK) == 1
    assert json.loads(out.read_text())["rows"][0]["outcomes"]
    assert f"could not write --plot {tmp_path / 'cost.png'}" in capsys.readouterr().err


def test_one_step_reports_the_compiling_call_apart(capsys, tmp_path):
    out = tmp_path / "one.json"
    assert cli.main(["run", "--steps", "1", "--json", str(out), "--optimizer", "mppi"]) == 0
    text = capsys.readouterr().out
    assert "nan" not in text and "no plan after the first" in text and "with the plan's compilation" in text
    assert json.loads(out.read_text())["compile_s"] > 0


@pytest.mark.parametrize("side, message", [(10.0, "1000 times too big"), (5e-5, "mesh files are read in metres")])
def test_implausible_mesh_sizes_are_refused(tmp_path, box_stl, side, message, capsys):
    path = box_stl(tmp_path / "box.stl", (side, side, side))
    assert cli.main(["run", "--object", str(path), "--mass", "0.1"] + QUICK) == 2
    err = capsys.readouterr().err
    assert message in err and f"{side:.3g} m across" in err


def test_the_missing_mesh_message_says_where_the_meshes_come_from(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CFJAX_ASSETS", str(tmp_path / "nowhere"))
    assert cli.main(["run", "--object", "duck"] + QUICK) == 2
    err = capsys.readouterr().err
    assert "ContactDB" in err and "CFJAX_ASSETS" in err and str((tmp_path / "nowhere").resolve()) in err


def test_sweep_takes_a_user_mesh_with_its_mass(tmp_path, box_stl, capsys):
    path = box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.03))
    out = tmp_path / "sweep.json"
    argv = ["sweep", "--objects", f"{path}:0.12", "--targets", "z+90", "--trials", "1", "--steps", "3", "--backend", "mujoco"]
    assert cli.main(argv + ["--json", str(out)]) == 0
    row, = json.loads(out.read_text())["rows"]
    assert row["object"] == str(path) and row["trials"] == 1


def test_version_and_help_show_defaults_and_examples(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert capsys.readouterr().out.startswith("cfjax ")
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = capsys.readouterr().out
    assert "(default: 500)" in text and "examples:" in text


@pytest.mark.slow
def test_default_run_succeeds(tmp_path):
    out = tmp_path / "run.json"
    assert cli.main(["run", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["rows"][0]["success_rate"] == 1.0


def test_cli_video_and_plot(cube, tmp_path):
    plot = tmp_path / "cost.png"
    argv = ["run", "--steps", "12", "--optimizer", "mppi", "--plot", str(plot)]
    video = tmp_path / "run.gif"
    can_render = render.problem() is None
    if can_render:
        argv += ["--video", str(video)]
    assert cli.main(argv) == 0
    assert plot.stat().st_size > 1000
    if not can_render:
        pytest.skip(f"no offscreen rendering here: {render.problem()}")
    from PIL import Image

    assert Image.open(video).n_frames >= 3


@pytest.mark.parametrize("env, message", [({}, "MUJOCO_GL=osmesa"), ({"MUJOCO_GL": "bogus"}, "MUJOCO_GL='bogus' is not a backend")])
def test_cli_video_without_a_usable_backend_says_how_to_render(monkeypatch, capsys, env, message):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert cli.main(["run", "--steps", "5", "--video", "out.gif"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_a_failed_sweep_trial_is_replayed_by_one_command(tmp_path, capsys):
    sweep_json, replay_json = tmp_path / "sweep.json", tmp_path / "replay.json"
    argv = ["sweep", "--objects", "cube", "--targets", "z180", "--trials", "1", "--steps", "30", "--backend", "mujoco"]
    assert cli.main(argv + ["--json", str(sweep_json)]) == 0  # a 180° slide takes longer than 30 steps: it fails
    err = capsys.readouterr().err
    assert "sweep: cube, 1 trials: the first step compiles the plan" in err and "/30 " in err  # whole control steps
    recorded = json.loads(sweep_json.read_text())["rows"][0]["outcomes"][0]
    assert not recorded["success"]
    assert cli.main(["replay", str(sweep_json), "--json", str(replay_json)]) == 0
    out = capsys.readouterr().out
    assert "replaying sliding/cube/z180, seed 0" in out and "the same trial" in out
    replayed = json.loads(replay_json.read_text())
    trial, = replayed["rows"][0]["outcomes"]
    assert (trial["seed"], trial["success"], trial["reason"]) == (0, False, recorded["reason"])
    assert replayed["replay"]["exact"] is True and replayed["replay"]["recorded"] == recorded
    assert cli.main(["replay", str(sweep_json), "--row", "sliding/cube/z+90"]) == 2
    assert "accepted: sliding/cube/z180" in capsys.readouterr().err

    batched = json.loads(sweep_json.read_text())
    batched["batches"][0]["trials"] = 2  # as if planned beside another trial
    (tmp_path / "batched.json").write_text(json.dumps(batched))
    assert cli.main(["replay", str(tmp_path / "batched.json"), "--json", str(replay_json)]) == 0
    out = capsys.readouterr().out
    assert "planned it in a batch of 2 trials" in out and "not exact" in out and "final errors: recorded" in out
    assert json.loads(replay_json.read_text())["replay"]["exact"] is False


def _edited(path, edit):
    doc = json.loads(path.read_text())
    edit(doc)
    return doc


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["rows"][0]["outcomes"][0].pop("seed"), "rows\\[0\\].outcomes\\[0\\].seed must be a whole number, not None"),
    (lambda d: d["rows"][0].pop("outcomes"), "rows\\[0\\].outcomes is missing"),
    (lambda d: d.update(steps="40"), "'steps' must be a whole number > 0, not '40'"),
    (lambda d: d["rows"][0]["outcomes"][0].update(seed=0.5), "seed must be a whole number, not 0.5"),
    (lambda d: d.update(rows={}), "'rows' is missing or empty"),
    (lambda d: d.clear() or d.update(x=[]), "'rows' is missing or empty"),
])
def test_replay_of_an_edited_sweep_json_names_the_field(tmp_path, capsys, edit, message):
    base = {"task": "reorient", "preset": "sliding", "rows": [{"move": "sliding", "object": "cube", "target": "z+90",
                      "outcomes": [{"seed": 0, "success": False, "reason": "timeout"}]}], "steps": 3, "backend": "mujoco"}
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(base))
    path.write_text(json.dumps(_edited(path, edit)))
    assert cli.main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "Traceback" not in err, err


def test_replay_takes_an_outcome_without_a_reason(tmp_path, capsys):
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps({"task": "reorient", "preset": "sliding", "rows": [{"move": "sliding", "object": "cube", "target": "z+90",
                                          "outcomes": [{"seed": 0, "success": False}]}], "steps": 2, "backend": "mujoco"}))
    assert cli.main(["replay", str(path)]) == 0
    assert "recorded 'no reason'" in capsys.readouterr().out


def test_an_osmesa_backend_that_cannot_start_is_refused_with_the_fix(monkeypatch, capsys):
    """The renderer is probed in a subprocess; here the probe fails as it does without Debian's
    libosmesa6 (pyopengl cannot load the library)."""
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(render, "_PROBE", "raise ImportError('Unable to load OpenGL library: OSMesa: cannot open shared object file')")
    render._problem.cache_clear()
    try:
        assert cli.main(["run", "--steps", "5", "--video", "out.gif"]) == 2
    finally:
        render._problem.cache_clear()
    err = capsys.readouterr().err
    assert "could not create an OpenGL context with MUJOCO_GL=osmesa" in err and "libosmesa6" in err and "Traceback" not in err


def test_poses_lists_the_cubes_six_faces_with_their_targets(capsys):
    assert cli.main(["poses"]) == 0
    out = capsys.readouterr().out
    assert "6 resting poses" in out and out.count("45.0°") == 6 and "0 (start)" in out and "mass 0.1 kg" in out


def test_poses_draws_each_resting_pose(tmp_path, box_stl, capsys):
    if render.problem():
        pytest.skip(f"no offscreen rendering here: {render.problem()}")
    from PIL import Image

    brick, path = box_stl(tmp_path / "brick.stl", (0.09, 0.06, 0.03)), tmp_path / "poses.png"
    assert cli.main(["poses", "--object", str(brick), "--mass", "0.1", "--image", str(path)]) == 0
    img = np.asarray(Image.open(path).convert("RGB"), float)
    assert img.shape[1] == 6 * img.shape[0]  # six square pictures side by side
    tiles = np.split(img, 6, axis=1)
    differs = [np.abs(t - tiles[0]).mean() > 1.0 for t in tiles[1:]]
    assert sum(differs) >= 4  # every face but the opposite one shows the brick standing otherwise


def test_poses_refuses_a_needle(tmp_path, box_stl, capsys):
    needle = box_stl(tmp_path / "needle.stl", (0.1, 0.001, 0.001))
    assert cli.main(["poses", "--object", str(needle), "--mass", "0.01"]) == 2
    assert "no stable resting face" in capsys.readouterr().err


@pytest.mark.parametrize("target, move", [("0,0,0,1", "sliding"), ("0,1,0,0", "flipping")])
def test_the_default_preset_runs_any_target_and_the_json_names_its_move(tmp_path, target, move):
    out = tmp_path / "r.json"
    assert cli.main(["run", "--target", target, "--json", str(out)] + QUICK) == 0
    r = json.loads(out.read_text())
    assert (r["task"], r["rows"][0]["move"], r["preset"]) == ("reorient", move, "auto")


def test_json_holds_null_not_nan_respects_the_umask_and_an_overwrite_is_said(tmp_path, capsys):
    out = tmp_path / "run.json"
    out.write_text("{}")
    old = os.umask(0o022)
    try:
        assert cli.main(["run", "--steps", "1", *QUICK[2:], "--json", str(out)]) == 0
    finally:
        os.umask(old)
    assert f"--json {out} exists; it will be overwritten" in capsys.readouterr().err
    doc = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} is not standard JSON"))
    assert doc["plan_ms"]["median"] is None  # one step: no plan after the compiling one
    assert out.stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize("targets, rows", [
    ("0.7071068,0,0,0.7071068", ["0.7071068,0,0,0.7071068"]),
    ("z+90,0.7071068,0,0,0.7071068", ["z+90", "0.7071068,0,0,0.7071068"]),
    ("z+90,z+90", ["z+90"]),
])
def test_sweep_targets_take_one_quaternion_and_a_repeat_runs_once(tmp_path, capsys, targets, rows):
    out = tmp_path / "sweep.json"
    argv = ["sweep", "--objects", "cube", "--targets", targets, "--trials", "1", "--steps", "1", "--backend", "mujoco",
            "--preset", "sliding", "--json", str(out)]
    assert cli.main(argv) == 0
    doc = json.loads(out.read_text())
    assert [r["target"] for r in doc["rows"]] == rows and all(r["trials"] == 1 for r in doc["rows"])
    assert ("given more than once" in capsys.readouterr().err) == (targets == "z+90,z+90")


def test_three_numbers_are_not_a_quaternion(capsys):
    assert cli.main(["sweep", "--objects", "cube", "--targets", "z+90,0.7,0.7,0"]) == 2
    assert "3 numbers in a row (0.7,0.7,0) are not quaternions" in capsys.readouterr().err


def test_help_says_each_default_once(capsys):
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: threads with an accelerator" in text and not re.search(r"\(default[^)]*\) \(default", text)


def test_a_bad_mujoco_gl_is_refused_naming_the_values_that_work():
    env = os.environ | {"MUJOCO_GL": "bogus"}
    res = subprocess.run([sys.executable, "-m", "cfjax", "run"], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "MUJOCO_GL: bogus" in res.stderr and "egl, osmesa, glfw" in res.stderr


def test_sweep_tables_name_resting_targets_without_float_noise(capsys):
    assert cli.main(["sweep", "--move", "auto", "--objects", "cube", "--trials", "1", "--steps", "1", "--backend",
                     "mujoco"]) == 0
    out = capsys.readouterr().out
    assert "z+90" in out and "x180" in out and "e-0" not in out and "-0," not in out


def test_run_sweep_and_view_take_a_fitted_file_for_their_object(tmp_path, capsys, cube, box_stl, monkeypatch):
    from cfjax.core import identify

    values = identify.Physical.nominal(cube).as_dict() | {"friction": 0.5}
    fitted = tmp_path / "fitted.json"
    fitted.write_text(json.dumps({"object": identify.object_identity(cube.obj), "fitted": values}))
    out = tmp_path / "run.json"
    assert cli.main(["run", "--steps", "2", *QUICK[2:], "--fitted", str(fitted), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["fitted"]["friction"] == 0.5
    assert cli.main(["sweep", "--objects", "cube", "--targets", "z+90", "--trials", "1", "--steps", "2", "--backend",
                     "mujoco", "--preset", "sliding", "--fitted", str(fitted), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["fitted"]["friction"] == 0.5
    capsys.readouterr()
    brick = box_stl(tmp_path / "brick.stl", (0.06, 0.05, 0.04))
    assert cli.main(["sweep", "--objects", f"cube,{brick}:0.1", "--targets", "z+90", "--fitted", str(fitted)]) == 2
    assert "was fitted to 'cube'" in capsys.readouterr().err

    from cfjax.faces import view

    shown = {}
    monkeypatch.setattr(view, "display_problem", lambda: None)
    monkeypatch.setattr(view, "_show", lambda live, *a: shown.update(scene=live.controller.scene) or {})
    assert cli.main(["view", "--preset", "sliding", "--target", "z+90", "--fitted", str(fitted)]) == 0
    assert shown["scene"].friction == 0.5


def test_the_cf_model_a_sweep_plans_with_is_recorded_and_replayed(tmp_path):
    sweep_json, replay_json = tmp_path / "sweep.json", tmp_path / "replay.json"
    argv = ["sweep", "--objects", "cube", "--targets", "z180", "--trials", "1", "--steps", "3", "--backend", "mujoco",
            "--model", "sticking", "--json", str(sweep_json)]
    assert cli.main(argv) == 0
    assert json.loads(sweep_json.read_text())["cf_model"] == "sticking"
    assert cli.main(["replay", str(sweep_json), "--json", str(replay_json)]) == 0
    assert json.loads(replay_json.read_text())["cf_model"] == "sticking"
    assert cli.main(["run", "--steps", "2", "--optimizer", "mppi", "--json", str(replay_json)]) == 0
    assert json.loads(replay_json.read_text())["cf_model"] == "paper"
