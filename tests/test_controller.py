import numpy as np
import pytest

from cfjax import robot
from cfjax.controller import Controller, Observation
from cfjax.robustness import Camera, perturbation_run, run_trial


@pytest.fixture(scope="module")
def ctrl(cube):
    return Controller(cube, "sliding", "z+90")


def _obs(scene, t=0.0, pose_t=0.0, **kw):
    qpos = scene.initial_qpos()
    fields = {"t": t, "q": qpos[:7], "dq": np.zeros(7), "pose": (pose_t, qpos[7:10], qpos[10:14])}
    return Observation(**(fields | kw))


@pytest.mark.parametrize("bad, words", [
    ({"q": np.r_[np.nan, np.zeros(6)]}, "joint positions"),
    ({"dq": np.full(7, np.inf)}, "joint velocities"),
    ({"q": robot.Q_MAX + 0.1}, "outside"),
    ({"pose": (0.0, np.zeros(3), np.array([2.0, 0, 0, 0]))}, "norm"),
    ({"pose": (0.0, np.array([np.nan, 0, 0]), np.array([1.0, 0, 0, 0]))}, "object pose"),
    ({"pose": (0.5, np.zeros(3), np.array([1.0, 0, 0, 0]))}, "after the joint reading"),
])
def test_bad_observations_get_a_zero_command_and_a_reason(cube, ctrl, bad, words):
    ctrl.reset("z+90")
    cmd = ctrl(_obs(cube, **bad))
    assert not cmd.ok and words in cmd.reason and np.all(cmd.u == 0.0)
    assert ctrl(_obs(cube)).ok  # the refused observation left nothing behind


def test_unknown_predictor_is_refused(cube):
    with pytest.raises(ValueError, match="predictor"):
        Controller(cube, "sliding", "z+90", predictor="kalman")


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
    assert ctrl.mpc.plan._cache_size() == 1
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
    from cfjax.plant import Plant
    from cfjax.robustness import BehindCamera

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
