import json
import os
import subprocess
import sys

import numpy as np
import pytest

from cfjax.loops import sweep
from cfjax.loops.loop import stack
from cfjax import tasks
from cfjax.tasks import reorient
from cfjax.core.checks import InvalidInput

SMALL = dict(preset="sliding", move="sliding", objects=["cube"], targets=["z+90", "z-90"], trials=2, steps=60, progress=False)


@pytest.mark.timeout(900)
def test_mjx_and_mujoco_backends_agree():
    """Same seeds, both plants: success rates within 10 points per row."""
    a = sweep.run(backend="mjx", **SMALL)
    b = sweep.run(backend="mujoco", **SMALL)
    for ra, rb in zip(a["rows"], b["rows"]):
        assert (ra["object"], ra["target"]) == (rb["object"], rb["target"])
        assert abs(ra["success_rate"] - rb["success_rate"]) <= 0.1, (ra, rb)
    assert a["rows"][0]["success_rate"] > 0  # the short run does succeed
    assert (a["solver_caps"], b["solver_caps"]) == (sweep.MJX_SOLVER_CAPS, None)
    for key in ("rows", "wall_s", "compile_s", "device"):
        assert key in a
    for key in ("task", "object", "target", "trials", "success_rate", "success_rate_strict", "pos_err_mean", "quat_err_mean"):
        assert key in a["rows"][0]


@pytest.mark.timeout(900)
def test_threaded_plants_and_plans_give_the_outcomes_of_a_plant_per_trial():
    """The threads backend (MuJoCo's C plants in a thread pool, one compiled decision per step)
    against the mujoco backend on the same seeds: every trial ends the same way, within a few
    steps (its contact query is MJX's, in float32, where the mujoco backend's is MuJoCo's)."""
    kw = dict(SMALL, targets=["z+90", "z180"], steps=50)
    a, b = (_outcomes(sweep.run(backend=backend, **kw)) for backend in ("threads", "mujoco"))
    assert [(o["seed"], o["success"]) for o in a] == [(o["seed"], o["success"]) for o in b]
    assert {o["success"] for o in a} == {True, False}  # z+90 succeeds, z180 needs more than 50 steps
    assert all(abs(x["steps"] - y["steps"]) <= 5 for x, y in zip(a, b) if x["success"])


def test_a_threaded_batch_compiled_for_this_process_alone_steps_over_chunks(cube):
    """Without the kept programs (``recipe=None``: no cache folder) the threads backend's compiled
    decisions are called with the very tree they were compiled for, chunk after chunk."""
    planner = tasks.make_planner(cube, "z+90", preset="sliding")
    b = sweep.compile_batch(cube, planner.mpc, stack([planner.task] * 2), [0, 1], 5, chunk=2, plant="threads")
    outcomes, info = sweep.step_batch(b)
    assert info["steps"] == 5 and len(outcomes) == 2


_KEYS = ("seed", "success", "success_strict", "steps", "steps_strict", "reason")


def _outcomes(out):
    """Each trial's outcome, from a sweep's result or a list of outcomes."""
    trials = out if isinstance(out, list) else [o for r in out["rows"] for o in r["outcomes"]]
    return [{k: o[k] for k in _KEYS} for o in trials]


@pytest.mark.timeout(900)
def test_batches_stepped_at_once_give_the_outcomes_of_batches_one_at_a_time():
    """A group split by batch_size into two batches, both compiled and then stepped at once from two
    threads, gives each trial the outcome it gets with the batches one after another."""
    kw = dict(SMALL, targets=["z+90", "z180"], steps=50, batch_size=2, backend="mjx")
    runs = [sweep.run(concurrent=c, **kw) for c in (True, False)]
    assert [r["concurrent"] for r in runs] == [True, False]
    assert [(b["trials"], b["steps"]) for b in runs[0]["batches"]] == [(2, 50), (2, 50)]
    assert _outcomes(runs[0]) == _outcomes(runs[1])
    assert {o["success"] for o in _outcomes(runs[0])} == {True, False}  # z+90 succeeds, z180 needs more than 50 steps


_SHARDED = """
import json, sys
import cfjax
from cfjax.loops import sweep
from cfjax import tasks
out = sweep.run(move="sliding", objects=["cube"], targets=["z+90", "z180"], trials=2, steps=30, backend="mjx", progress=False)
print(json.dumps({"devices": out["devices"], "outcomes": [o for r in out["rows"] for o in r["outcomes"]]}))
"""


@pytest.mark.timeout(900)
def test_sharded_sweep_gives_the_same_outcomes_on_4_virtual_devices():
    """Per-trial outcomes (success by both criteria, steps, reason) are identical on 1 and 4
    devices, in float64. Trajectories are not bitwise equal: XLA compiles a different program per
    shard size, and contact dynamics amplify last-bit differences; in float32 that moved one
    trial's strict-success step by one."""
    runs = []
    for n in (1, 4):
        env = os.environ | {"XLA_FLAGS": f"--xla_force_host_platform_device_count={n} --xla_cpu_use_fusion_emitters=false",
                            "JAX_ENABLE_X64": "1"}
        res = subprocess.run([sys.executable, "-c", _SHARDED], env=env, capture_output=True, text=True, timeout=800)
        assert res.returncode == 0, res.stderr[-2000:]
        runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    assert [r["devices"] for r in runs] == [1, 4]
    assert _outcomes(runs[0]["outcomes"]) == _outcomes(runs[1]["outcomes"])


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(objects=[]), "empty"),
        (dict(objects=["banana"]), "accepted: cube"),
        (dict(targets=["z+45"]), "accepted: z\\+90"),
        (dict(trials=0), "must be > 0"),
        (dict(backend="gpu"), "accepted: mjx, threads, mujoco"),
        (dict(move="juggle"), "accepted: sliding, flipping, all, auto"),
        (dict(backend="mjx", solver_caps=(10, 0)), "two positive iteration counts, got \\(10, 0\\)"),
        (dict(backend="mujoco", solver_caps=(10, 10)), "mjx backend only"),
        (dict(backend="mujoco", concurrent=True), "need the mjx or threads backend"),
        (dict(backend="threads", solver_caps=(10, 10)), "mjx backend only"),
        (dict(seed=-1), "seed must be in \\[0, "),
    ],
)
def test_bad_selections_are_refused(kw, message):
    with pytest.raises(InvalidInput, match=message):
        sweep.run(**(dict(SMALL, targets=["z+90"]) | kw))


def test_without_a_backend_a_sweep_runs_mujoco_on_a_cpu_and_threads_on_an_accelerator(monkeypatch):
    selection = {k: v for k, v in SMALL.items() if k != "progress"}
    assert sweep.prepare(**selection)[0].settings.backend == "mujoco"  # the tests run on a CPU
    monkeypatch.setattr(sweep.jax, "default_backend", lambda: "gpu")
    settings = sweep.prepare(**selection)[0].settings
    assert settings.backend == "threads" and settings.solver_caps is None
    with pytest.raises(InvalidInput, match="realtime runs on the mujoco backend"):
        sweep.prepare(**selection, realtime=True)


def test_batches_cut_each_group_and_collect_gives_the_rows_back():
    rows = sweep.selection("all", ["cube"], ["z+90", "x+90"])
    assert rows == [("sliding", "cube", "z+90"), ("sliding", "cube", "x+90"), ("flipping", "cube", "z+90"), ("flipping", "cube", "x+90")]
    batches = sweep.make_batches(rows, trials=3, batch_size=4, seed=10)
    assert [(b.object_name, len(b.jobs)) for b in batches] == [("cube", 4)] * 3  # one object: one group, cut
    fake = [[{"success": s % 2 == 0, "success_strict": False, "steps": s, "pos_err": 0.0, "pos_err_std": 0.0, "quat_err": 0.0,
              "quat_err_std": 0.0} for _, _, s in b.jobs] for b in batches]
    out = sweep.collect(batches, fake)
    assert [(r["task"], r["move"], r["target"]) for r in out] == [("reorient", t, g) for t, _, g in rows]
    assert [[o["seed"] for o in r["outcomes"]] for r in out] == [[10, 11, 12]] * 4
    assert [r["success_rate"] for r in out] == [2 / 3, 2 / 3, 2 / 3, 2 / 3]


@pytest.mark.parametrize("preset, groups", [(None, [("sliding", 6), ("flip", 4)]), ("reorient", [("reorient", 10)])])
def test_a_sweep_batches_each_object_by_the_preset_that_plans_each_rows_move(preset, groups):
    sw, _ = sweep.prepare(objects=["cube"], targets=["z+90", "z180", "x+90", "y180", "z-90"], move="auto", trials=2, preset=preset,
                          backend="mujoco")
    assert [(b.object_name, b.preset, len(b.jobs)) for b in sw.batches()] == [("cube", p, n) for p, n in groups]
    kind = tasks.get("reorient")
    assert all(kind.resolve(preset, m) == b.preset for b in sw.batches() for m, _, _ in b.jobs)


def test_capped_mjx_solver_follows_the_default_plant():
    """MuJoCo stops its Newton solver after at most 7 iterations on these trials (RESULTS §8), so
    the mjx backend's caps (10, line search 10) leave a pushed, tilted cube's motion as it was."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx

    from cfjax.sim.plant import mjx_plant
    from cfjax.sim.scene import build_scene

    scene = build_scene("cube")
    q0 = jnp.asarray(np.stack([scene.start_qpos(i) for i in range(2)]))
    u = jnp.asarray([[0.0, 0.4, 0.0, -0.4, 0.0, 0.6, 0.3], [0.2, -0.3, 0.1, 0.3, 0.5, -0.6, 0.0]])
    finals = []
    for caps in (None, sweep.MJX_SOLVER_CAPS):
        m = mjx_plant(scene, caps)
        step = lambda d, _, m=m: (jax.vmap(lambda d, u: mjx.step(m, d.replace(ctrl=u)))(d, u), None)
        d = jax.vmap(lambda q, m=m: mjx.forward(m, mjx.make_data(m).replace(qpos=q)))(q0)
        finals.append(np.asarray(jax.jit(lambda d: jax.lax.scan(step, d, None, length=100)[0])(d).qpos))
    assert scene.plant.opt.iterations == 100  # the scene's own model is left as it was
    assert np.abs(finals[0][:, 7:10] - q0[:, 7:10]).max() > 0.005  # the cube did move
    np.testing.assert_allclose(finals[1], finals[0], atol=1e-4)


def test_the_mjx_start_needs_no_forward_pass(cube):
    """A trial starts from ``mjx.make_data`` with its qpos set, without ``mjx.forward``: the
    plant's steps recompute everything from the state, so they go exactly as from a forwarded start."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from cfjax.sim.plant import mjx_control_step, mjx_plant

    m = mjx_plant(cube, sweep.MJX_SOLVER_CAPS)
    step = jax.jit(lambda d, u: jax.lax.scan(lambda d, _: (mjx_control_step(cube, m)(d, u), d.qpos), d, None, length=3)[1])
    bare = mjx.make_data(m).replace(qpos=jnp.asarray(cube.start_qpos(1)))
    u = jnp.asarray([0.0, 0.4, 0.0, -0.4, 0.0, 0.6, 0.3])
    moved = np.asarray(step(bare, u))
    assert np.abs(moved[-1] - moved[0]).max() > 1e-3  # the arm and the cube did move
    np.testing.assert_array_equal(moved, np.asarray(step(mjx.forward(m, bare), u)))


def test_the_resting_word_sweeps_every_resting_pose_at_four_yaws(cube):
    from cfjax.core import resting

    rows = sweep.expand_resting(sweep.selection("flipping", ["cube"], [sweep.RESTING]), {"cube": cube})
    assert len(rows) == 24
    quats = np.array([reorient.target_quaternion(cube, t) for _, _, t in rows])
    canonical = [tuple(np.round(q * np.sign(q[np.flatnonzero(np.abs(q) > 1e-6)[0]]), 4)) for q in quats]  # q ~ -q
    assert len(set(canonical)) == 24  # 24 distinct orientations
    poses = resting.resting_poses(cube.vertices)
    for q in quats:  # each puts a face down
        resting.match(poses, q, tol_deg=1e-3)
    np.testing.assert_allclose(np.abs(quats[0]), np.abs(cube.q_up), atol=1e-6)  # upright, yaw 0: the start
    auto = sweep.pick_moves(sweep.expand_resting(sweep.selection("auto"), {"cube": cube}), {"cube": cube},
                            tasks.get("reorient"))
    assert [n for n, _, _ in auto] == ["sliding"] * 4 + ["flipping"] * 20  # the upright face's four yaws slide


def test_the_public_api_runs_a_planner_and_gives_the_sweeps_result_shape(tmp_path):
    import subprocess
    import sys

    import cfjax

    code = "import cfjax; print(cfjax.__all__)"
    listed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    assert all(name in listed for name in ("build_scene", "make_planner", "run", "run_sweep", "Controller"))
    scene = cfjax.build_scene("cube")
    planner = cfjax.make_planner(scene, "z+90", preset="sliding", optimizer="newton")
    assert planner.optimizer == "newton" and planner.retarget("z180").mpc is planner.mpc
    one = cfjax.run(scene, planner, trials=2, steps=3)
    many = cfjax.run_sweep(objects=["cube"], targets=["z+90"], trials=2, steps=3, backend="mujoco", preset="sliding",
                           optimizer="newton", progress=False)
    assert set(one) - set(many) == {"plan_ms", "late_plans", "cost", "plan_device"} and set(many) <= set(one)  # one shape; the plans' times, device
    assert [o["seed"] for o in one["rows"][0]["outcomes"]] == [0, 1]
    assert [(r["task"], r["move"], r["object"], r["target"]) for r in one["rows"]] == [("reorient", "sliding", "cube", "z+90")]
    assert one["rows"][0]["outcomes"] == many["rows"][0]["outcomes"]  # the same batch of the same trials


def test_the_public_run_runs_a_planner_on_the_mjx_plant_as_a_sweep_batch_does(cube):
    import cfjax

    planner = cfjax.make_planner(cube, "z+90", preset="sliding", optimizer="mppi")
    one = cfjax.run(cube, planner, trials=2, steps=3, backend="mjx")
    many = cfjax.run_sweep(objects=["cube"], targets=["z+90"], trials=2, steps=3, backend="mjx", preset="sliding",
                           optimizer="mppi", progress=False, concurrent=False)
    assert set(one) == set(many) and (one["backend"], one["solver_caps"]) == ("mjx", sweep.MJX_SOLVER_CAPS)
    assert one["rows"][0]["outcomes"] == many["rows"][0]["outcomes"]  # the same batch on the same plant
    with pytest.raises(InvalidInput, match="hooks see MuJoCo's plants"):
        cfjax.run(cube, planner, trials=1, steps=1, backend="mjx", hooks=[print])
