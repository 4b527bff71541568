"""The CPU closed loop in realtime: the plant runs on while the policy computes."""

import time

import numpy as np
import pytest

from cfjax.loops import loop
from cfjax import tasks
from cfjax.sim.plant import Plant

TURN = np.r_[np.zeros(6), 1.0]  # joint 7 at 1 rad/s


class Slow:
    """A policy that takes ``seconds`` per call and commands :data:`TURN`; records when it was called."""

    def __init__(self, seconds):
        self.seconds, self.calls = seconds, []

    def __call__(self, k, qpos, qvel):
        self.calls.append(k)
        time.sleep(self.seconds)
        return TURN[None]


def _run(cube, policy, realtime, steps=12):
    plant = Plant(cube)
    plant.reset(cube.initial_qpos())
    task = tasks.make_planner(cube, "z+90", preset="sliding").task
    return loop.run(cube, [plant], policy, loop.stack([task]), steps, until_done=False, realtime=realtime), plant


def test_a_plan_slower_than_the_period_holds_the_previous_command_until_it_is_done(cube):
    slow = Slow(0.05)  # 2.5 periods of 20 ms
    r, plant = _run(cube, slow, realtime=True)
    gaps = np.diff(slow.calls)
    assert len(slow.calls) >= 2 and np.all(gaps >= 3), slow.calls  # the next plan starts once this one is done
    assert r.late == len(slow.calls)
    j0 = cube.initial_qpos()[6]
    moved = plant.qpos[6] - j0
    assert moved > 0.1  # the command took effect once its plan was done

    waiting, plant_w = _run(cube, Slow(0.05), realtime=False)
    assert waiting.late == 0
    assert plant_w.qpos[6] - j0 > moved + 0.04  # a waiting plant turns from the first step, 50 ms (0.05 rad) sooner


def test_a_plan_that_lands_on_a_period_start_takes_effect(cube):
    r, plant = _run(cube, Slow(0.0185), realtime=True)  # ~19 ms: lands on the next period's first plant step
    assert plant.qpos[6] - cube.initial_qpos()[6] > 0.1  # each command held until the next lands


def test_a_fast_policy_in_realtime_plans_every_period(cube):
    fast = Slow(0.0)
    r, _ = _run(cube, fast, realtime=True)
    assert fast.calls == list(range(12)) and r.late == 0


def test_realtime_runs_one_plant_at_a_time(cube):
    task = tasks.make_planner(cube, "z+90", preset="sliding").task
    with pytest.raises(ValueError, match="one plant at a time"):
        loop.run(cube, [Plant(cube), Plant(cube)], Slow(0.0), loop.stack([task, task]), 2, realtime=True)


def test_a_realtime_sweep_plans_each_trial_alone_and_counts_late_plans(cube):
    from cfjax.loops import sweep

    out = sweep.run("sliding", ["cube"], ["z+90"], trials=2, steps=30, backend="mujoco", preset="sliding",
                    realtime=True, progress=False)
    outs = out["rows"][0]["outcomes"]
    assert out["realtime"] and [o["seed"] for o in outs] == [0, 1]
    assert all(0 <= o["late"] <= 30 for o in outs)


def test_a_sweep_takes_an_optimizer_config_as_it_takes_its_name(cube):
    """The sliding preset's sampler given as a config plans what ``"mppi"`` (that sampler by name)
    plans; a value that is neither is refused before any trial."""
    from cfjax.core import checks
    from cfjax.loops import sweep

    run = lambda optimizer: sweep.run("sliding", ["cube"], ["z+90"], trials=2, steps=20, backend="mujoco", preset="sliding",
                                      optimizer=optimizer, progress=False)["rows"][0]["outcomes"]
    own = tasks.make_planner(cube, "z+90", preset="sliding").preset.planner.optimizer.sampler
    by_name, by_config = run("mppi"), run(own)
    assert [o["final_pos_err"] for o in by_config] == [o["final_pos_err"] for o in by_name]
    with pytest.raises(checks.InvalidInput, match="optimizer must be a name .* got 3"):
        run(3)


def test_threaded_plants_step_as_a_plant_per_trial_does(cube):
    """Three trials, 30 periods of random commands (some past the limits, which both clip): the
    pool's states match a Plant each to 1e-8, though it does not carry the solver's warm start
    from one period to the next."""
    from cfjax.sim.plant import ThreadedPlants

    q0 = np.stack([cube.start_qpos(s) for s in range(3)])
    pool = ThreadedPlants(cube, q0, threads=2)
    plants = [Plant(cube, torques=False) for _ in range(3)]
    for p, q in zip(plants, q0):
        p.reset(q)
    rng = np.random.default_rng(0)
    for _ in range(30):
        u = rng.uniform(-1.5, 1.5, (3, cube.robot.n))
        pool.step(u)
        for p, u_i in zip(plants, u):
            p.step(u_i)
    np.testing.assert_allclose(pool.qpos, np.stack([p.qpos for p in plants]), atol=1e-8)
    np.testing.assert_allclose(pool.qvel, np.stack([p.qvel for p in plants]), atol=1e-8)
    assert np.abs(pool.qpos - q0).max() > 0.1  # it moved
    pool.close()


def test_one_trial_plans_on_the_cpu_and_a_gpu_asked_of_a_cpu_host_is_refused(cube, monkeypatch):
    from cfjax.core.checks import InvalidInput
    from cfjax.loops import devices

    assert devices.plan_device("auto").platform == "cpu"
    with pytest.raises(InvalidInput, match="plan device 'gpu': JAX sees no accelerator here"):
        devices.plan_device("gpu")
    with pytest.raises(InvalidInput, match="plan device 'tpu'.*accepted: auto, cpu, gpu"):
        devices.plan_device("tpu")
    gpu = type("Device", (), {"platform": "gpu", "device_kind": "NVIDIA H100"})()
    monkeypatch.setattr(devices, "accelerators", lambda: [gpu])
    assert devices.plan_device("auto", batch=1).platform == "cpu"  # one trial: the CPU, faster there
    assert devices.plan_device("auto", batch=8) is gpu and devices.plan_device("gpu") is gpu
    assert devices.plan_device("cpu", batch=8).platform == "cpu"
    assert devices.describe(gpu) == "gpu (NVIDIA H100)"
