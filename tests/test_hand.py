"""The in-hand scene: the LEAP hand as a robot, its contact query, the model on its palm, a loop."""

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from cfjax.core import fingers, model
from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import axis_angle, quat_angle, quat_mul
from cfjax.loops.loop import run_trials
from cfjax.sim.plant import Plant
from cfjax.sim.hand import HAND_CUBE, LEAP_START, build_hand_scene, face_planes, leap_hand
from cfjax.tasks import in_hand


@pytest.fixture(scope="module")
def scene():
    return build_hand_scene("cube")


def test_the_leap_hand_is_sixteen_servoed_joints_whose_gain_is_eq1s_impedance():
    hand = leap_hand()
    assert hand.n == 16 and hand.joints[0] == "if_mcp" and hand.joints[-1] == "th_ipl" and len(hand.tips) == 4
    assert np.all(hand.q_min < 0) and np.all((hand.q_min <= LEAP_START) & (LEAP_START <= hand.q_max))
    # Menagerie's kp = 3 N m/rad, the joint's damping 0.03 and the servo's 0.01 N m s/rad: it
    # relaxes with a time constant of 13 ms, 78 % of the way in 20 ms
    beta = 1 - np.exp(-3.0 * 0.02 / 0.04)
    assert np.allclose(hand.relaxed(0.02), beta) and np.allclose(hand.kv(0.02), 3.0 * 0.02 / beta)
    # the servo's target: q + u h / β, the command bounded, then the joint limits
    a = 1 / beta
    q, u = np.zeros(16), np.r_[1.0, 100.0, -100.0, np.zeros(13)]
    target = hand.ctrl(q, u, 0.02)
    assert np.allclose(target[:3], [a * 0.02, a * hand.dq_max[1] * 0.02, max(-a * hand.dq_max[2] * 0.02, hand.q_min[2])])
    assert np.allclose(hand.ctrl(hand.q_max, np.full(16, 3.0), 0.02), hand.q_max)


def test_a_free_finger_moves_at_the_commanded_speed_in_mujoco(scene):
    """The servo's lead makes eq. (1) hold: a finger touching nothing tracks u (within 10 %)."""
    p = Plant(scene)
    p.reset(np.r_[np.zeros(16), scene.p_ref, scene.q_up])  # straight fingers, far from the cube
    u = np.zeros(16)
    u[0] = 1.0
    for _ in range(10):
        p.step(u)
    assert p.qpos[0] / (10 * scene.period) == pytest.approx(1.0, rel=0.1)


def test_a_hand_model_that_does_not_load_or_is_no_leap_hand_is_refused(tmp_path):
    bad = tmp_path / "hand.xml"
    bad.write_text("<mujoco><worldbody><body><joint/><geom size='0.1'/></body></worldbody></mujoco>")
    with pytest.raises(InvalidInput, match="is not a LEAP hand: it needs 16 joints"):
        leap_hand(str(bad))
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody>")
    with pytest.raises(InvalidInput, match="does not load"):
        leap_hand(str(tmp_path / "broken.xml"))


def test_the_cube_starts_resting_on_the_palm_and_an_object_too_large_for_it_is_refused(scene, tmp_path):
    assert scene.robot.n == 16 and np.allclose(scene.q_ref, LEAP_START)
    assert np.allclose(scene.kv, scene.robot.kv(scene.period)) and scene.scaling == "touching"
    # resting upright, its centre a half side over the palm's face
    assert quat_angle(jnp.asarray(scene.q_up), jnp.array([1.0, 0, 0, 0])) < np.radians(1.0)
    assert scene.p_ref[2] - scene.palm[4] == pytest.approx(HAND_CUBE.half_size[2], abs=1e-3)
    x0, x1, y0, y1, _ = scene.palm
    a = HAND_CUBE.half_size[0]  # the cube lies within the palm's face
    assert x0 < scene.p_ref[0] - a and scene.p_ref[0] + a < x1 and y0 < scene.p_ref[1] - a < scene.p_ref[1] + a < y1
    with pytest.raises(InvalidInput, match="is 11.0 cm across; the palm holds objects up to 9 cm"):
        build_hand_scene(dataclasses.replace(HAND_CUBE, half_size=(0.055, 0.03, 0.03)))


def test_the_hands_kinematics_are_mujocos(scene):
    """The pure tree's bodies and point Jacobians against MuJoCo's at random joints."""
    m, d = scene.plant, mujoco.MjData(scene.plant)
    bodies = [b for b in range(1, m.nbody) if b != scene.object_body]
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = rng.uniform(scene.robot.q_min, scene.robot.q_max)
        d.qpos[:] = np.r_[q, scene.initial_qpos()[16:]]
        mujoco.mj_kinematics(m, d), mujoco.mj_comPos(m, d)
        p, R, axes, anchors = fingers.forward(scene.tree, jnp.asarray(q))
        assert np.allclose(p, d.xpos[bodies], atol=1e-6) and np.allclose(R, d.xmat[bodies].reshape(-1, 3, 3), atol=1e-6)
        for tip in scene.tree.tip_body:
            point = d.xpos[bodies[tip]] + np.array([0.01, -0.005, 0.02])
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jacp, None, point, bodies[tip])
            assert np.allclose(fingers.point_jacobian(scene.tree, axes, anchors, tip, jnp.asarray(point)), jacp[:, :16], atol=1e-6)


def test_a_hulls_planes_are_its_faces_once_each_and_measure_what_its_triangles_do():
    from scipy.spatial import ConvexHull

    cube = np.array(np.meshgrid(*[[-0.02, 0.02]] * 3)).reshape(3, -1).T
    planes = face_planes(cube)
    assert planes.shape == (6, 4) and np.allclose(np.abs(planes[:, :3]).sum(axis=1), 1) and np.allclose(planes[:, 3], -0.02)
    hull = np.random.default_rng(0).normal(size=(30, 3))
    points = np.random.default_rng(1).normal(size=(100, 3))
    distance = lambda p: (points @ p[:, :3].T + p[:, 3]).max(axis=1)
    assert np.allclose(distance(face_planes(hull)), distance(ConvexHull(hull).equations))


def test_the_palm_holds_the_cube_by_its_corners_and_each_fingertip_is_a_contact_at_mujocos_distance(scene):
    c = scene.query(jnp.asarray(scene.initial_qpos()))
    active, phi = np.asarray(c.active), np.asarray(c.phi).reshape(-1, c.n_d)[:, 0]
    normals = np.asarray(c.normal)
    palm, tips = slice(0, 4), slice(4, 8)  # a cube's four slots on a flat face (face_slots), then the tips
    assert active.shape == (8,) and active[palm].sum() == 4 and np.allclose(normals[palm][active[palm], :3], [0, 0, 1])  # the bottom face's corners
    assert np.all(np.abs(phi[palm][active[palm]]) < 1e-3) and np.all(normals[palm][active[palm], 6:] == 0)  # the palm is fixed
    m, d = scene.plant, mujoco.MjData(scene.plant)
    d.qpos[:] = scene.initial_qpos()
    mujoco.mj_kinematics(m, d)
    fromto = np.zeros(6)
    mujoco_gap = [mujoco.mj_geomDistance(m, d, m.geom(t).id, scene.object_geom, 0.1, fromto) for t in scene.robot.tips]
    assert active[tips].all() and np.allclose(phi[tips], mujoco_gap, atol=1e-3)
    assert np.all(np.abs(normals[tips, 6:]).max(axis=1) > 0)  # a fingertip's rows move with its joints


@pytest.mark.parametrize("scaling, holds", [("touching", True), ("rowsum", False)])
def test_the_model_holds_the_cube_on_the_palm_only_where_the_fingers_near_it_do_not_weaken_its_support(scene, scaling, holds):
    """Hand-derived: at rest under no command the cube stays put. With the row sums over every
    contact, the fingers within the margin halve the palm's gains and it sinks."""
    x0 = model.State.from_mujoco(jnp.asarray(scene.initial_qpos()), jnp.zeros(22))
    params = model.Params.of(scene, scaling=scaling)
    traj = model.rollout(params, model.Body.of(scene), x0, jnp.zeros((10, 16)), scene.query(x0.qpos()), requery=scene.query)
    sink = float(np.abs(np.asarray(traj.q_o[:, 2]) - float(x0.q_o[2])).max())
    turn = float(np.degrees(quat_angle(traj.q_o[-1, 3:], x0.q_o[3:])))
    assert (sink < 3e-3 and turn < 5.0) == holds, (sink, turn)


def test_the_planner_runs_on_the_hand_within_its_limits_and_the_object_stays_on_the_palm(scene):
    task, mpc = in_hand.PRESET.task(scene, "z+90"), in_hand.PRESET.mpc(scene)
    assert mpc.horizon == in_hand.PLANNER.horizon and len(mpc.limit) == 16
    seen = []
    r = run_trials(scene, mpc, [task], [0], 15, hooks=[lambda plants: seen.append(plants[0].data.ctrl.copy())])
    assert r.steps == 15 and r.outcomes[0]["reason"] == "timeout"
    hand = scene.robot
    ctrl = np.array(seen)
    assert np.all(ctrl >= hand.q_min - 1e-9) and np.all(ctrl <= hand.q_max + 1e-9)
    assert np.abs(np.diff(ctrl, axis=0)).max() <= 2 * hand.dq_max.max() * scene.period + 1e-9
    assert np.isfinite(r.outcomes[0]["final_pos_err"]) and r.outcomes[0]["final_pos_err"] < 0.03


def test_a_sweep_of_the_in_hand_task_turns_the_cube_90_degrees_within_100_steps():
    """Seed 6 (a tuning seed), the default planner: the paper's criterion by step 60 (1.2 s), and
    within 10° and 2 cm of the yaw for 15 steps running (the strict one) by step 100."""
    from cfjax.loops import sweep

    out = sweep.run(task="in_hand", targets=["z-90"], trials=1, seed=6, steps=100, backend="mujoco", progress=False)
    row, = out["rows"]
    assert (row["task"], row["move"], row["object"], row["target"]) == ("in_hand", "yaw", "cube", "z-90")
    trial, = row["outcomes"]
    assert trial["steps"] <= 60 and trial["success_strict"] and trial["steps_strict"] <= 100, trial


def test_the_hands_protocol_labels_each_row_and_refuses_a_target_the_palm_cannot_hold():
    from cfjax.faces import cli
    from cfjax.loops import sweep

    sw, _ = sweep.prepare(task="in_hand", move="all", trials=1, backend="mujoco")
    assert [(m, t) for m, _, t in sw.rows] == [("yaw", t) for t in ("z+90", "z-90", "z180")] + [
        ("roll_pitch", t) for t in ("x+90", "x-90", "y+90", "y-90")]
    assert {o for _, o, _ in sw.rows} == {"cube"}
    with pytest.raises(InvalidInput, match="cannot rest in target '0.9239,0.3827,0,0'"):
        sweep.prepare(task="in_hand", targets=["0.9239,0.3827,0,0"], trials=1, backend="mujoco")
    assert cli.main(["run", "--task", "in_hand", "--start", "1"]) == 2


def test_an_object_that_rests_leaning_on_the_palm_may_be_turned_about_the_vertical(scene):
    """An object settled 15° off its face (leaning on a finger, as the duck does) is not refused
    a yaw, which keeps it as it rests, and is still refused a tip onto no face."""
    leaning = dataclasses.replace(scene, q_up=np.asarray(quat_mul(axis_angle(np.array([1.0, 0, 0]), np.deg2rad(15)), scene.q_up)))
    for t in ("z+90", "z-90", "z180"):
        assert in_hand.make_task(leaning, t).reorient.route.shape[1] == 4
    with pytest.raises(InvalidInput, match="cannot rest in target 'x\\+90'"):
        in_hand.make_task(leaning, "x+90")


def test_a_half_turn_runs_through_the_quarter_turn_the_grasp_makes(scene):
    """From the start a z180 plan heads for z−90 (``in_hand.YAW_SENSE``), then for z180 once there;
    z+90 and the rolls head straight for their targets."""
    from cfjax.tasks.reorient import route_policy, target_quaternion

    q = lambda t: jnp.asarray(target_quaternion(scene, t))
    near = lambda a, b: quat_angle(a, b) < 1e-3
    route = in_hand.make_task(scene, "z180").reorient.route
    assert near(route_policy(route, jnp.asarray(scene.q_up)), q("z-90"))
    assert near(route_policy(route, q("z-90")), q("z180"))
    for t in ("z+90", "z-90", "x+90"):
        assert near(route_policy(in_hand.make_task(scene, t).reorient.route, jnp.asarray(scene.q_up)), q(t))
