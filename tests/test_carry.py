"""Carry: its path, its cost's slip term, its success rule on hand-built states, and closed loops."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cfjax
from cfjax.faces import cli
from cfjax.loops import loop
from cfjax.core import model
from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import quat_to_mat
from cfjax.tasks import carry


@pytest.fixture(scope="module")
def scene():
    return cfjax.build_scene("cube")


def task_of(scene, goal="line@1.5"):
    return carry.preset("carry", scene).task(scene, goal)


def resting_state(scene):
    qpos = scene.initial_qpos()
    return model.State.from_mujoco(jnp.asarray(qpos), jnp.zeros(scene.robot.n + 6))


def test_the_line_runs_40_cm_along_x_from_the_tray_at_rest_at_both_ends(scene):
    task = task_of(scene, "line@2")
    start = np.asarray(task.tray(jnp.asarray(scene.q_ref))[0][:3, 3])
    np.testing.assert_allclose(task.reference(0), start, atol=1e-9)
    np.testing.assert_allclose(np.asarray(task.reference(100)) - start, [carry.LINE_LENGTH, 0, 0], atol=1e-9)  # 2 s
    np.testing.assert_allclose(task.reference(500), task.reference(100), atol=1e-12)  # held at the end
    k = np.arange(101)
    x = np.array([float(task.reference(i)[0]) for i in k])
    v = np.diff(x) / scene.period
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and v.max() == pytest.approx(1.875 * carry.LINE_LENGTH / 2, rel=0.02)
    ring = task_of(scene, "circle@3").path
    np.testing.assert_allclose(ring[-1], ring[0], atol=1e-9)  # once around
    np.testing.assert_allclose(np.ptp(np.asarray(ring)[:, 1]), 2 * carry.CIRCLE_RADIUS, rtol=0.01)


@pytest.mark.parametrize("goal, message", [
    ("zigzag@1", "unknown carry path 'zigzag'"), ("line@fast", "SHAPE@SECONDS"), ("line@-1", "seconds must be > 0"),
    ((np.zeros((1, 3)), 1.0), "must be (N >= 2, 3)"), ((np.full((4, 3), np.nan), 1.0), "non-finite"), (3, "a carry path is"),
])
def test_bad_paths_are_refused_naming_them(scene, goal, message):
    with pytest.raises(InvalidInput, match=message.replace("(", r"\(").replace(")", r"\)")):
        task_of(scene, goal)


def test_a_path_given_as_points_is_resampled_from_the_trays_start(scene):
    task = task_of(scene, (np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0.0]]), 2.0))
    start = np.asarray(task.path[0])
    np.testing.assert_allclose(np.asarray(task.path[-1]) - start, [0.1, 0.1, 0], atol=1e-9)
    np.testing.assert_allclose(np.asarray(task.path[carry.PATH_POINTS // 2]) - start, [0.1, 0.0, 0], atol=5e-3)


def test_the_slip_terms_vanish_for_an_object_moving_with_the_tray(scene):
    task, x = task_of(scene), resting_state(scene)
    v_r = jax.random.normal(jax.random.PRNGKey(0), (scene.robot.n,))
    T, jacp, jacr = task.tray(x.q_r)
    w = jacr @ v_r
    carried = jnp.concatenate([jacp @ v_r + jnp.cross(w, x.q_o[:3] - T[:3, 3]), quat_to_mat(x.q_o[3:]).T @ w])
    moving = x.replace(v_r=v_r, v_o=carried)
    terms = task.terms(moving, v_r, 0)
    assert float(terms[1]) < 1e-10 and float(terms[2]) < 1e-10 and float(terms[4]) == 0.0  # no slip, no spin, no jerk
    slipping = moving.replace(v_o=carried.at[0].add(0.1))
    assert float(task.terms(slipping, v_r, 0)[1]) == pytest.approx(0.01, rel=1e-6)


def test_the_success_rule_on_hand_built_states(scene):
    still = task_of(scene, (np.zeros((2, 3)), 0.1))  # a path that stays: its end is reached at once
    x = resting_state(scene)
    deadline = int(round((0.1 + carry.GRACE) / scene.period))

    def run(states):
        tr = still.tracker()
        for k, s in enumerate(states):
            tr = still.track(tr, k, s)
        return tr, tr.outcome()

    tr, o = run([x] * (deadline + 1))
    assert bool(tr.done) and o["success"] and o["reason"] == "success" and o["slip"] < 1e-9
    moved = x.replace(q_o=x.q_o.at[0].add(1.5 * carry.SLIP_LIMIT))
    tr, o = run([x, x, moved, x])
    assert bool(tr.done) and not o["success"] and o["reason"].startswith("slipped at step 2")
    fallen = x.replace(q_o=x.q_o.at[2].add(-0.2))
    _, o = run([x, fallen])
    assert not o["success"] and o["reason"] == "fell off at step 1"
    away = task_of(scene, "line@0.1")  # its end 40 cm away, never reached by a tray that stays
    tr = away.tracker()
    for k in range(deadline + 1):
        tr = away.track(tr, k, x)
    o = tr.outcome()
    assert bool(tr.done) and not o["success"] and "not reached" in o["reason"]


def test_the_tracker_carries_the_cube_on_the_slow_line_and_lets_it_slip_on_the_fast_one(scene):
    seeds = [0]
    for goal, holds in (("line@1.5", True), ("line@0.6", False)):
        task = task_of(scene, goal)
        r = loop.run(scene, loop.start(scene, seeds), carry.tracker(scene, task), loop.stack([task]), 200)
        assert r.outcomes[0]["success"] == holds, r.outcomes[0]["reason"]


def test_the_planner_carries_the_cube_on_the_fast_line(scene):
    planner = cfjax.make_planner(scene, "line@0.6", task="carry")
    out = cfjax.run(scene, planner, trials=1, seed=0, steps=100)
    row, = out["rows"]
    assert out["task"] == "carry" and row["move"] == "carry" and row["success_rate"] == 1.0, row["outcomes"]
    assert row["tray_tilt_deg_mean"] > 1.0  # it tilted the tray into the acceleration


def test_the_cli_runs_and_sweeps_carry(tmp_path, capsys):
    run_json, sweep_json = tmp_path / "run.json", tmp_path / "sweep.json"
    assert cli.main(["run", "--task", "carry", "--target", "line@1", "--steps", "3", "--json", str(run_json)]) == 0
    assert json.loads(run_json.read_text())["rows"][0]["target"] == "line@1"
    assert cli.main(["sweep", "--task", "carry", "--trials", "1", "--steps", "3", "--backend", "mujoco",
                     "--json", str(sweep_json)]) == 0
    doc = json.loads(sweep_json.read_text())
    assert doc["task"] == "carry" and [r["target"] for r in doc["rows"]] == list(carry.PROTOCOL["carry"])
    assert "slip mean mm" in capsys.readouterr().out
    assert cli.main(["run", "--task", "carry", "--target", "x+90"]) == 2
    assert "unknown carry path 'x+90'" in capsys.readouterr().err
