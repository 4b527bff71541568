import numpy as np
import pytest

from cfjax.core import robot
from cfjax.core.checks import InvalidInput
from cfjax.loops.controller import Controller, Observation
from cfjax.loops.robustness import Camera, perturbation_run, run_trial


@pytest.fixture(scope="module")
def ctrl(cube):
    return Controller(cube, "z+90", preset="sliding")


def _obs(scene, t=0.0, pose_t=0.0, **kw):
    qpos = scene.initial_qpos()
    fields = {"t": t, "q": qpos[:7], "dq": np.zeros(7), "pose": (pose_t, qpos[7:10], qpos[10:14])}
    return Observation(**(fields | kw))


@pytest.mark.parametrize("bad, words", [
    ({"q": np.r_[np.nan, np.zeros(6)]}, "joint positions"),
    ({"dq": np.full(7, np.inf)}, "joint velocities"),
    ({"q": robot.FR3.q_max + 0.1}, "outside"),
    ({"pose": (0.0, np.zeros(3), np.array([2.0, 0, 0, 0]))}, "norm"),
    ({"pose": (0.0, np.array([np.nan, 0, 0]), np.array([1.0, 0, 0, 0]))}, "object position"),
    ({"pose": (0.5, np.zeros(3), np.array([1.0, 0, 0, 0]))}, "after the joint reading"),
])
def test_bad_observations_get_a_zero_command_and_a_reason(cube, ctrl, bad, words):
    ctrl.reset("z+90")
    cmd = ctrl(_obs(cube, **bad))
    assert not cmd.ok and words in cmd.reason and np.all(cmd.u == 0.0)
    assert ctrl(_obs(cube)).ok  # the refused observation left nothing behind


def test_unknown_predictor_is_refused(cube):
    with pytest.raises(ValueError, match="predictor"):
        Controller(cube, "z+90", preset="sliding", predictor="kalman")


def test_the_controller_plans_on_the_cpu_and_refuses_a_gpu_a_cpu_host_lacks(cube, ctrl):
    assert ctrl.device.platform == "cpu"  # one trial: auto plans on the CPU
    with pytest.raises(InvalidInput, match="plan device 'gpu': JAX sees no accelerator"):
        Controller(cube, "z+90", preset="sliding", plan_device="gpu")


def test_time_going_backwards_is_refused_and_a_stale_pose_stops_the_robot(cube, ctrl):
    ctrl.reset("z+90")
    assert ctrl(_obs(cube, t=1.0, pose_t=1.0)).ok
    back = ctrl(_obs(cube, t=0.5, pose_t=0.5))
    assert not back.ok and "backwards" in back.reason
    stale = ctrl(_obs(cube, t=1.0 + 2 * ctrl.pose_timeout, pose=None))
    assert not stale.ok and "old" in stale.reason and np.all(stale.u == 0.0)


def test_small_quaternion_drift_is_renormalised_and_counted(cube, ctrl):
    ctrl.reset("z+90")
    before = ctrl.renormalised
    qpos = cube.initial_qpos()
    assert ctrl(_obs(cube, pose=(0.0, qpos[7:10], 1.01 * qpos[10:14]))).ok
    assert ctrl.renormalised == before + 1


def test_loop_with_a_noisy_late_camera_never_recompiles_and_stays_in_limits(cube, ctrl):
    out = run_trial(cube, ctrl, Camera(pos_noise=0.002, rot_noise_deg=1.0, latency=0.025, drop=0.1), "z+90", seed=0, steps=60)
    assert ctrl._plan._cache_size() == 1
    assert out["zero_commands"] <= 3  # only until the first late pose arrives
    assert len(out["plan_ms"]) >= 50 or out["success"], out["reason"]


def test_camera_rate_latency_and_drops():
    cam = Camera(rate=40.0, latency=0.025, drop=0.0)
    got = []
    for k in range(50):  # 1 s of 50 Hz control steps
        t = 0.02 * k
        cam.capture(t, np.array([t, 0, 0]), np.array([1.0, 0, 0, 0]))
        f = cam.latest(t)
        if f is not None:
            assert f[0] <= t - 0.025 + 1e-9
            got.append(f[0])
    assert 38 <= len(got) <= 41  # frames every 25 ms, taken on the 20 ms grid


def test_a_lossy_camera_delivers_about_half_of_its_frames():
    def delivered(drop):
        cam = Camera(rate=40.0, drop=drop, seed=1)
        n = 0
        for k in range(500):  # 10 s: 400 frames
            cam.capture(0.02 * k, np.zeros(3), np.array([1.0, 0, 0, 0]))
            n += cam.latest(0.02 * k) is not None
        return n

    assert 398 <= delivered(0.0) <= 401
    assert 150 < delivered(0.5) < 250


def test_perturbation_run_reports_each_knock(cube, ctrl):
    r = perturbation_run(cube, ctrl, Camera(), duration=4.0, every=2.0)
    assert [e["t"] for e in r["events"]] == [0.0, 2.0] and len(r["cost"]) == 200
    for e in r["events"]:  # recovered exactly when the criterion held, with the time it took
        assert e["recovered"] == e["reason"].startswith("success") == (e["recover_s"] is not None), e
        assert e["recover_s"] is None or 15 * ctrl.period <= e["recover_s"] <= 2.0
    assert abs(r["cost"][100] - r["cost"][99]) > 10 * abs(r["cost"][99] - r["cost"][98])  # the knock at 2 s


@pytest.mark.parametrize("predictor, bound", [("mujoco", 0.002), ("cf", 0.01)])
def test_observer_tracks_the_object_through_camera_latency(cube, ctrl, predictor, bound):
    from cfjax.sim.plant import Plant
    from cfjax.loops.robustness import BehindCamera

    ctrl.observer.predictor, errors = predictor, {}
    for latency in (0.0, 0.025):
        plant, camera = Plant(cube), Camera(rate=50.0 if latency == 0 else 40.0, latency=latency)
        plant.reset(cube.start_qpos(3))
        ctrl.reset("z+90", 3)
        err, policy = [], BehindCamera(ctrl, camera)
        for k in range(60):
            u = policy(k, plant.qpos[None], plant.qvel[None])[0]
            if ctrl.estimate is not None:
                err.append(np.linalg.norm(np.asarray(ctrl.estimate.q_o[:3]) - plant.qpos[7:10]))
            plant.step(u)
        errors[latency] = np.array(err)
    assert errors[0.0].max() < 1e-9  # a fresh exact pose every period: the estimate is the pose
    assert np.median(errors[0.025]) < bound  # 25-65 ms old poses, replayed through the predictor
    ctrl.observer.predictor = "mujoco"




def test_a_pose_correction_moves_the_estimate_by_its_gain_and_the_velocity_by_its_rate():
    from cfjax.core import model
    from cfjax.loops.observer import _correct, _jumped

    a = np.deg2rad(4.0)  # the estimate 4 degrees about z from the pose, 1 cm away in x
    x = model.State(q_o=np.r_[0.1, 0.2, 0.3, 1.0, 0, 0, 0], v_o=np.zeros(6), q_r=np.zeros(7), v_r=np.zeros(7))
    p_m, q_m = np.array([0.11, 0.2, 0.3]), np.array([np.cos(a / 2), 0, 0, np.sin(a / 2)])
    full = _correct(x, p_m, q_m, 1.0, 10.0)
    np.testing.assert_allclose(full.q_o, np.r_[p_m, q_m], atol=1e-3 * a)  # gain 1: at the pose (small-angle rotation vector)
    e_r = 2 * np.sin(a / 2)
    np.testing.assert_allclose(full.v_o, 10.0 * np.r_[0.01, 0, 0, 0, 0, e_r], atol=1e-9)  # the rate times the error, body frame
    half = _correct(x, p_m, q_m, 0.5, 0.0)
    np.testing.assert_allclose(half.q_o[:3], [0.105, 0.2, 0.3])
    assert abs(2 * np.arctan2(half.q_o[6], half.q_o[3]) - a / 2) < 1e-3 * a and not half.v_o.any()
    assert not _jumped(x.q_o, p_m, q_m, (0.03, 0.5)) and _jumped(x.q_o, p_m, q_m, (0.005, 0.5))
    assert _jumped(x.q_o, x.q_o[:3], q_m, (0.03, 0.05))  # 4 degrees beyond a 0.05 rad bound


@pytest.mark.parametrize("bad, words", [
    ({"pose": (0.0, np.zeros(3))}, "object pose must be"),
    ({"pose": {"t": 0.0, "p": np.zeros(3)}}, "object pose must be"),
    ({"pose": (None, np.zeros(3), np.array([1.0, 0, 0, 0]))}, "pose time = None is non-finite"),
    ({"t": None}, "time t = None is non-finite"),
    ({"t": "soon"}, "time t must be numeric"),
    ({"q": np.zeros(6)}, "shape (7,)"),
    ({"q": "q"}, "joint positions q must be numeric"),
    ({"dq": np.full(7, 1e39)}, "non-finite values in float32"),
    ({"dq": np.r_[1e6, np.zeros(6)]}, "beyond 1.5 times its limit"),
    ({"pose": (0.0, np.array([1e39, 0, 0]), np.array([1.0, 0, 0, 0]))}, "non-finite values in float32"),
    ({"pose": (0.0, np.zeros(3), [1.0, 0, 0])}, "shape (4,)"),
])
def test_no_observation_makes_the_controller_raise(cube, ctrl, bad, words):
    ctrl.reset("z+90")
    cmd = ctrl(_obs(cube, **bad))
    assert not cmd.ok and words in cmd.reason and np.all(cmd.u == 0.0), cmd.reason
    good = ctrl(_obs(cube))
    assert good.ok and np.all(np.isfinite(good.u)) and np.all(np.abs(good.u) <= robot.FR3.dq_max)


@pytest.mark.parametrize("offset, words", [((1.0, 0, 0), "beyond the tray's side"), ((0, 0, -0.6), "below the tray"),
                                           ((1e6, 0, 0), "beyond the tray's side")])
def test_an_object_far_from_the_tray_is_lost_until_a_pose_near_it_comes_back(cube, ctrl, offset, words):
    ctrl.reset("z+90")
    qpos = cube.initial_qpos()
    assert ctrl(_obs(cube, t=0.0, pose_t=0.0)).ok
    lost = ctrl(_obs(cube, t=0.02, pose=(0.02, qpos[7:10] + np.array(offset), qpos[10:14])))
    assert not lost.ok and "object lost" in lost.reason and words in lost.reason and np.all(lost.u == 0.0)
    still = ctrl(_obs(cube, t=0.04, pose=None))
    assert not still.ok and "object lost" in still.reason
    assert ctrl(_obs(cube, t=0.06, pose_t=0.06)).ok  # back on the tray


@pytest.mark.parametrize("kw, message", [
    ({"pose_timeout": float("nan")}, "pose_timeout"), ({"pose_timeout": -1.0}, "pose_timeout must be > 0"),
    ({"quat_tol": -0.1}, "quat_tol must be > 0"), ({"quat_tol": 0.7}, "quat_tol must be < 0.5"),
    ({"gain": float("nan")}, "gain"), ({"gain": 2.0}, "gain must be in"), ({"jump": (-1, -1)}, "jump must be two"),
    ({"jump": (0.1,)}, "jump must have shape"),
])
def test_controller_arguments_are_checked_before_anything_is_built(cube, kw, message):
    from cfjax.core.checks import InvalidInput

    with pytest.raises(InvalidInput, match=message):
        Controller(cube, "z+90", preset="sliding", **kw)


def test_repeated_and_gapped_readings_keep_a_recent_estimate(cube, ctrl):
    ctrl.reset("z+90")
    h = ctrl.period
    assert ctrl(_obs(cube, t=0.0, pose_t=0.0)).ok
    again = ctrl(_obs(cube, t=0.0, pose=None))  # the same reading twice
    assert again.ok, again.reason
    gap = ctrl(_obs(cube, t=8 * h, pose=None))  # 8 periods later, the pose still younger than pose_timeout
    assert gap.ok and gap.pose_age == pytest.approx(8 * h), gap.reason
    stale = ctrl(_obs(cube, t=20 * h, pose=None))
    assert not stale.ok and "old" in stale.reason


def test_nothing_compiles_after_construction_over_varied_calls(cube):
    """JAX's compile events, counted over 1 000 calls: a noisy, late, lossy camera, repeated and
    gapped times, knocks, a lost object and bad observations."""
    import jax

    from cfjax.sim.plant import Plant
    from cfjax.loops.robustness import BehindCamera

    ctrl = Controller(cube, "z+90", preset="sliding")
    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: compiles.append(event) if event == "/jax/core/compile/backend_compile_duration" else None)
    plant, camera = Plant(cube), Camera(pos_noise=0.002, rot_noise_deg=1.0, latency=0.025, drop=0.2, seed=4)
    plant.reset(cube.start_qpos(4))
    policy, rng, commands = BehindCamera(ctrl, camera), np.random.default_rng(0), []
    for k in range(1000):
        qpos, qvel = plant.qpos, plant.qvel
        if k % 97 == 50:  # a knock
            qpos[7:9] += rng.uniform(-0.03, 0.03, 2)
            plant.reset(qpos, qvel)
        if k % 71 == 40 and commands:  # a missed period: the next call comes after a gap
            plant.step(commands[-1])
            continue
        u = policy(k - (k % 61 == 30), plant.qpos[None], plant.qvel[None])[0]  # now and then a repeated time
        if k % 53 == 7:
            commands.append(ctrl(_obs(cube, t=(k + 0.5) * ctrl.period, dq=np.full(7, np.nan))).u)
        if k % 89 == 20:
            commands.append(ctrl(_obs(cube, t=(k + 0.5) * ctrl.period, pose=((k + 0.5) * ctrl.period, np.array([5.0, 0, 0]),
                                                                              qpos[10:14]))).u)
        commands.append(u)
        plant.step(u)
    assert compiles == [], compiles
    u = np.array(commands)
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= robot.FR3.dq_max)


def test_mismatched_friction_changes_the_friction_mujoco_uses(cube):
    import mujoco

    from cfjax.loops.robustness import mismatched

    for scale in (0.7, 1.3):
        scene = mismatched(cube, friction=scale)
        d = mujoco.MjData(scene.plant)
        d.qpos[:] = cube.initial_qpos(p=cube.p_ref - [0, 0, 0.001])
        mujoco.mj_forward(scene.plant, d)
        mus = {round(float(c.friction[0]), 6) for c in d.contact[: d.ncon]}
        assert mus == {round(0.6 * scale, 6)}, mus


def test_an_unstable_plant_warns_instead_of_writing_a_log_file(cube, tmp_path, monkeypatch):
    from cfjax.sim.plant import Plant, UnstableSimulation

    monkeypatch.chdir(tmp_path)
    plant = Plant(cube)
    qvel = np.zeros(13)
    qvel[:7] = 1e30
    plant.reset(cube.initial_qpos(), qvel)
    with pytest.warns(UnstableSimulation, match="unstable"):
        plant.step(np.zeros(7))
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_two_threads_sharing_a_controller_take_turns_for_1000_calls(cube, ctrl):
    import threading

    ctrl.reset("z+90")
    qpos, h = cube.initial_qpos(), ctrl.period
    clock, commands, errors = iter(range(10**6)), [], []
    take = threading.Lock()

    def drive():
        for _ in range(500):
            try:
                with take:  # each call with the next time, so both threads move one clock on
                    k = next(clock)
                cmd = ctrl(Observation(t=k * h, q=qpos[:7], dq=np.zeros(7), pose=(k * h, qpos[7:10], qpos[10:14])))
                commands.append(cmd)
            except BaseException as e:  # pragma: no cover - the failure this test looks for
                errors.append(e)

    threads = [threading.Thread(target=drive) for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors and len(commands) == 1000
    assert all(np.all(np.isfinite(c.u)) and np.all(np.abs(c.u) <= robot.FR3.dq_max) for c in commands)
    # a call that lost the race to the other thread's later time is refused by the clock, never a crash
    assert sum(c.ok for c in commands) >= 500
    assert all(c.ok or "backwards" in c.reason for c in commands)


def test_a_restarted_pose_clock_is_named_and_the_controller_recovers(cube, ctrl):
    ctrl.reset("z+90")
    qpos, h = cube.initial_qpos(), ctrl.period
    obs = lambda k, tp: Observation(t=k * h, q=qpos[:7], dq=np.zeros(7), pose=(tp, qpos[7:10], qpos[10:14]))
    assert all(ctrl(obs(k, k * h)).ok for k in range(100))  # poses on the joint clock, t up to 2 s
    restarted = [ctrl(obs(100 + k, k * h)) for k in range(40)]  # the camera's clock starts again at 0
    assert not any(c.ok for c in restarted[15:])
    assert all("clock" in c.reason for c in restarted[15:])
    assert any("went back" in c.reason for c in restarted)
    again = [ctrl(obs(k, k * h)) for k in range(140, 160)]  # poses on the joint clock again
    assert all(c.ok for c in again[1:]), [c.reason for c in again]


def test_a_plant_whose_centre_of_mass_moved_is_seen_by_its_mesh(cube, ctrl):
    from cfjax.core import logs
    from cfjax.loops.robustness import mismatched

    plant = mismatched(cube, com=(0.006, 0.0, 0.0))
    rec = logs.Recorder()
    camera = Camera(pos_noise=0.0, rot_noise_deg=0.0, latency=0.0, drop=0.0)
    run_trial(cube, ctrl, camera, "z+90", seed=3, steps=2, plant_scene=plant, recorder=rec)
    from cfjax.core.rotations import quat_to_mat

    start = plant.start_qpos(3)  # of the plant's body frame, at its centre of mass
    mesh = start[7:10] - np.asarray(quat_to_mat(start[10:14])) @ np.array([0.006, 0.0, 0.0])
    np.testing.assert_allclose(rec.poses[0][1][:3], mesh, atol=1e-9)  # the camera sees the mesh's frame
    assert np.linalg.norm(mesh - cube.start_qpos(3)[7:10]) < 1e-3  # where the nominal object starts, within its yaw


def test_a_reset_to_another_moves_target_switches_planner_and_compiles_it_there(cube):
    """The default preset slides with the sliding planner (a fifth of the arm's speed) and flips
    with the reorienting one (its full speed); a switch compiles in reset, not in the loop, and a
    preset switched back to is not compiled again."""
    import jax

    ctrl = Controller(cube, "z+90")
    assert ctrl.preset.name == "sliding"
    np.testing.assert_allclose(ctrl.limit, 0.2 * np.asarray(robot.FR3.dq_max), rtol=1e-6)
    ctrl.reset("x+90")
    assert (ctrl.preset.name, ctrl.planner.target) == ("flip", "x+90")
    np.testing.assert_allclose(ctrl.limit, robot.FR3.dq_max, rtol=1e-6)
    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: compiles.append(event) if event == "/jax/core/compile/backend_compile_duration" else None)
    commands = [ctrl(_obs(cube, t=k * ctrl.period, pose_t=k * ctrl.period)) for k in range(3)]
    ctrl.reset("z180")  # back to the sliding planner, compiled already
    commands += [ctrl(_obs(cube, t=k * ctrl.period, pose_t=k * ctrl.period)) for k in range(3)]
    assert compiles == [] and all(c.ok for c in commands), [c.reason for c in commands]
    assert ctrl.preset.name == "sliding" and all(np.all(np.abs(c.u) <= robot.FR3.dq_max) for c in commands)


def test_a_flip_of_an_object_nobody_tuned_is_handed_to_the_sliding_planner_once_it_lands(tmp_path, box_stl):
    """A brick's flip plans with the reorienting planner on its start face and with the sliding
    one on its target's face, both compiled at construction; each command is within its planner's
    bound, and the plan shows the planner in charge."""
    import jax

    from cfjax.sim.scene import build_scene

    brick = build_scene(str(box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.04))), mass=0.15)
    ctrl = Controller(brick, "y+90")
    first, then = ctrl.mpc.first, ctrl.mpc.then
    compiles = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: compiles.append(event) if event == "/jax/core/compile/backend_compile_duration" else None)
    start = [ctrl(_obs(brick, t=k * ctrl.period, pose_t=k * ctrl.period)) for k in range(2)]
    handed = [bool(ctrl._plan_state.handed)]
    ctrl.reset("y+90")
    landed = (brick.p_ref, np.asarray(ctrl.task.quat_ref))
    on_face = [ctrl(_obs(brick, t=k * ctrl.period, pose=(k * ctrl.period, *landed))) for k in range(2)]
    handed.append(bool(ctrl._plan_state.handed))
    assert compiles == [] and all(c.ok for c in start + on_face), [c.reason for c in start + on_face]
    assert handed == [False, True] and ctrl.plan.shape == (first.horizon, 7)
    assert np.all(ctrl.plan[then.horizon:] == 0.0) and ctrl.prediction() is not None
    assert np.all(np.abs(on_face[-1].u) <= np.asarray(then.limit) + 1e-9)
