import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from cfjax.core import model
from cfjax.core.checks import InvalidInput
from cfjax.loops.loop import hold_arm, simulate_model
from cfjax.sim.queries import MujocoContacts
from cfjax.sim.scene import build_scene


def _state(scene, p=None, quat=None, v_o=None):
    q = scene.initial_qpos(p=p, quat=quat)
    return model.State(
        q_o=jnp.asarray(q[7:]), v_o=jnp.zeros(6) if v_o is None else jnp.asarray(v_o, float),
        q_r=jnp.asarray(q[:7]), v_r=jnp.zeros(7),
    )


_hold = hold_arm


def test_assemble_Q_b_is_eq_3():
    M = jnp.arange(1.0, 7.0)
    tau, v, u, h = jnp.ones(6), jnp.full(6, 2.0), jnp.arange(7.0), 0.01
    Q, b = model.assemble_Q_b(M, tau, v, 0.5, u, h)
    np.testing.assert_allclose(jnp.diag(Q), jnp.r_[M / h**2, jnp.full(7, 0.5 / h)])
    assert np.count_nonzero(Q - jnp.diag(jnp.diag(Q))) == 0
    np.testing.assert_allclose(b, jnp.r_[tau + M * v / h, 0.5 * u])


def test_next_velocity_gain_forms_agree():
    rng = np.random.default_rng(1)
    Q, _ = model.assemble_Q_b(jnp.full(6, 0.1), jnp.zeros(6), jnp.zeros(6), 0.5, jnp.zeros(7), 0.02)
    b, J, phi = rng.normal(size=13), rng.normal(size=(8, 13)), rng.normal(size=8) * 0.01
    kw = dict(h=0.02)
    scalar = model.next_velocity(Q, b, J, phi, K=0.3, D=0.1, **kw)
    vector = model.next_velocity(Q, b, J, phi, K=jnp.full(8, 0.3), D=jnp.full(8, 0.1), **kw)
    matrix = model.next_velocity(Q, b, J, phi, K=0.3 * jnp.eye(8), D=0.1 * jnp.eye(8), **kw)
    diag_q = model.next_velocity(jnp.diag(Q), b, J, phi, K=0.3, D=0.1, **kw)
    for v in (vector, matrix, diag_q):
        np.testing.assert_allclose(v, scalar, rtol=1e-10)
    # no active row: the free motion Q⁻¹b/h
    far = model.next_velocity(Q, b, J, jnp.full(8, 1e3), K=0.3, D=0.0, **kw)
    np.testing.assert_allclose(far, jnp.linalg.solve(Q, b) / 0.02, rtol=1e-12)


def test_free_fall_is_exact(cube):
    params, body = model.Params.of(cube), model.Body.of(cube)
    v0 = np.array([0.3, -0.2, 1.0, 0.0, 0.0, 2.0])  # spinning about a principal axis
    s = _state(cube, p=[0.5, 0.0, 2.0], v_o=v0)
    traj = simulate_model(cube, params, body, s, lambda k, x: np.zeros(7), 30)
    n, h, g = np.arange(1, 31)[:, None], params.h, np.array(model.GRAVITY)
    expected = np.array([0.5, 0.0, 2.0]) + n * h * v0[:3] + g * h**2 * n * (n + 1) / 2  # semi-implicit Euler
    np.testing.assert_allclose(traj.q_o[:, :3], expected, atol=1e-12)
    angle = np.asarray(2 * jnp.arctan2(traj.q_o[:, 6], traj.q_o[:, 3]))
    np.testing.assert_allclose(np.unwrap(angle), 2.0 * h * n[:, 0], atol=1e-9)
    np.testing.assert_allclose(jnp.linalg.norm(traj.q_o[:, 3:], axis=1), 1.0, atol=1e-12)


def test_free_flight_off_the_principal_axes_matches_mujoco():
    """A brick (three distinct moments) spinning about no principal axis, far from everything: the
    model's −ω × Iω and its quaternion update against MuJoCo's over 0.3 s, both semi-implicit Euler
    (MuJoCo's ``Euler`` integrator) at MuJoCo's 2 ms step. The rates change by ~1 rad/s, so the
    term's sign flipped or removed fails this."""
    import dataclasses

    from cfjax.sim.plant import Plant
    from cfjax.sim.scene import ObjectSpec

    brick = build_scene(ObjectSpec("brick", 0.2, half_size=(0.06, 0.03, 0.015)))
    euler = dataclasses.replace(brick, plant=copy.deepcopy(brick.plant))
    euler.plant.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    assert np.ptp(brick.inertia) > 0.5 * brick.inertia.max()  # far from isotropic
    h, n = brick.plant.opt.timestep, 150
    params, body = model.Params.of(brick, h=h), model.Body.of(brick)
    qvel = np.r_[np.zeros(7), 0.3, -0.2, 1.0, 4.0, -3.0, 6.0]  # body rates about no principal axis
    plant = Plant(euler)
    plant.reset(brick.initial_qpos(p=[0.5, 0.0, 2.0]), qvel)
    s = model.State.from_mujoco(jnp.asarray(plant.qpos), jnp.asarray(plant.qvel))
    traj = simulate_model(brick, params, body, s, lambda k, x: np.zeros(7), n)
    for _ in range(n):
        plant.step(np.zeros(7), h)
    np.testing.assert_allclose(traj.v_o[-1, 3:], plant.qvel[10:13], atol=1e-8)
    np.testing.assert_allclose(np.abs(traj.q_o[-1, 3:] @ plant.qpos[10:14]), 1.0, atol=1e-12)
    np.testing.assert_allclose(traj.q_o[-1, :3], plant.qpos[7:10], atol=1e-9)
    assert np.abs(plant.qvel[10:13] - qvel[10:13]).max() > 0.5  # the rates did change: the term matters


def test_rest_on_level_tray(cube):
    """The cube stays (the duck's figures, which are worse, are in benchmarks/incline.py)."""
    scene = cube
    s = _state(scene)
    traj = simulate_model(scene, model.Params.of(scene), model.Body.of(scene), s, _hold(scene), 100)  # 2 s
    # in the tray's frame: under load the velocity-controlled arm itself yields slowly
    rel = [_in_tray_frame(scene, np.asarray(x)) for x in np.asarray(jnp.concatenate([traj.q_r, traj.q_o], 1))]
    p0, R0 = _in_tray_frame(scene, np.asarray(s.qpos()))
    drift = np.array([np.linalg.norm(p - p0) for p, _ in rel])
    angle = np.array([np.rad2deg(np.arccos(np.clip((np.trace(R0.T @ R) - 1) / 2, -1, 1))) for _, R in rel])
    assert drift.max() < 1e-3, drift.max()
    assert angle.max() < 1.0, angle.max()


def test_one_gain_per_cone_gives_each_row_of_a_contact_its_most_coupled_rows_gain(cube):
    c = MujocoContacts(cube)(np.asarray(_state(cube).qpos()))
    Qd = model.q_diag(model.Params.of(cube), model.Body.of(cube), cube.robot.n)
    K_row, _ = model.contact_gains(model.Params.of(cube), c.J, Qd, c.n_d)
    K_cone, _ = model.contact_gains(model.Params.of(cube, scaling="contact"), c.J, Qd, c.n_d)
    K_row, K_cone = np.asarray(K_row).reshape(-1, c.n_d), np.asarray(K_cone).reshape(-1, c.n_d)
    np.testing.assert_allclose(K_cone, np.repeat(K_row.min(axis=1, keepdims=True), c.n_d, axis=1), rtol=1e-12)
    assert np.ptp(K_row[np.asarray(c.active)], axis=1).max() > 0  # rows of one contact differ per row


def test_one_gain_per_cone_stops_the_duck_creeping_at_rest(duck):
    """The duck's contacts are not symmetric about its centre of mass: with a gain per row their
    rows' tangential impulses do not cancel and it creeps on a level tray; with one per cone it stays."""
    def drift(scaling):
        traj = simulate_model(duck, model.Params.of(duck, scaling=scaling), model.Body.of(duck), _state(duck), _hold(duck), 100)
        return np.linalg.norm(np.asarray(traj.q_o[-1, :2]) - duck.p_ref[:2])

    rowsum, cone = drift("rowsum"), drift("contact")
    assert cone < 3e-3 and cone < rowsum / 5, (cone, rowsum)


@pytest.fixture(scope="module")
def long_tray():
    return build_scene("cube", tray_size=(1.6, 0.3))


def _in_tray_frame(scene, qpos):
    """Object position and rotation matrix in the tray's frame."""
    d = mujoco.MjData(scene.plant)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(scene.plant, d)
    Rt = d.xmat[scene.tray_body].reshape(3, 3)
    Ro = d.xmat[scene.object_body].reshape(3, 3)
    return Rt.T @ (d.xpos[scene.object_body] - d.xpos[scene.tray_body]), Rt.T @ Ro


def _incline_run(scene, tilt_deg, steps, substeps=1, cf_model="paper", stick=model.STICK):
    """The cube at rest on the level tray with gravity tilted about the tray's y axis by
    ``tilt_deg`` (the same as tilting the tray), the model in steps of a period / ``substeps``;
    returns its x position at each step."""
    t = np.deg2rad(tilt_deg)
    body = model.Body.of(scene, gravity=9.81 * np.array([np.sin(t), 0.0, -np.cos(t)]))
    s = _state(scene)
    params = model.Params.of(scene, h=scene.period / substeps, cf_model=cf_model, stick=stick)
    traj = simulate_model(scene, params, body, s, _hold(scene), steps)
    return np.asarray(traj.q_o[:, 0])


def _slide_acceleration(x, h):
    """Acceleration (m/s²) over the second half of positions ``x`` at steps of ``h`` s."""
    t = h * np.arange(1, len(x) + 1)
    return 2 * np.polyfit(t[len(x) // 2:], x[len(x) // 2:], 2)[0]


@pytest.mark.parametrize("tilt", [40.0, 50.0])
def test_slides_with_coulomb_acceleration_above_friction_angle(long_tray, tilt):
    """Along a vertex of the polyhedral cone (here the tray's x axis) its friction is μ exactly;
    between vertices it is μ cos(π / n_d). The slope runs along tray x. Measured over the second
    half of 0.6 s: at low speed the model's friction is viscous (see the creep benchmark), and
    a sliding object hovers h μ |v_t| above the surface, within the contact margin up to ~2.5 m/s."""
    acc = _slide_acceleration(_incline_run(long_tray, tilt, steps=30), long_tray.period)
    th = np.deg2rad(tilt)
    expected = 9.81 * (np.sin(th) - 0.6 * np.cos(th))
    assert abs(acc - expected) < 0.1 * expected, (acc, expected)


def test_in_shorter_steps_slides_with_coulomb_acceleration_near_friction_angle(long_tray):
    """At 35°, 4° over the friction angle, the model in 20 ms steps slides at almost twice Coulomb's
    acceleration (its friction viscous at low speed); in steps of 5 ms it is Coulomb's."""
    th = np.deg2rad(35.0)
    expected = 9.81 * (np.sin(th) - 0.6 * np.cos(th))
    h = long_tray.period
    coarse = _slide_acceleration(_incline_run(long_tray, 35.0, steps=30), h)
    fine = _slide_acceleration(_incline_run(long_tray, 35.0, steps=120, substeps=4), h / 4)
    assert coarse > 1.5 * expected, (coarse, expected)
    assert abs(fine - expected) < 0.05 * expected, (fine, expected)


@pytest.mark.parametrize("mu", [0.3, 0.6, 0.9])
def test_the_sticking_variant_holds_below_the_friction_angle_and_slides_at_coulomb_above(long_tray, mu):
    """7° below atan μ the sticking variant holds (≤ 1 mm/s after 0.5 s) where the paper's model
    creeps; 8° above it slides at Coulomb's acceleration within 10 %. (Closer to the angle the
    variant creeps: ``benchmarks/incline.py``.)"""
    scene, h = long_tray.with_physics(friction=mu), long_tray.period
    below, above = np.rad2deg(np.arctan(mu)) + np.array([-7.0, 8.0])
    speed = lambda x: (x[-1] - x[-2]) / h
    assert abs(speed(_incline_run(scene, below, 25, cf_model="sticking"))) <= 1e-3
    assert speed(_incline_run(scene, below, 25)) > 0.02  # the paper's model creeps
    th = np.deg2rad(above)
    expected = 9.81 * (np.sin(th) - mu * np.cos(th))
    acc = _slide_acceleration(_incline_run(scene, above, 30, cf_model="sticking"), h)
    assert abs(acc - expected) < 0.1 * expected, (acc, expected)


def test_the_sticking_pass_recovers_each_contacts_tangent_rows_and_cancels_their_slip(cube):
    """F = μ J_t: on the level tray the object's linear columns of a contact's two rows are μ t1
    and μ t2 (the tray's x and y). From rest, a step of the variant leaves the contacts' slip F v⁺
    under 1 % of the paper's step's, and the vertical velocity (the normal impulses) as it was."""
    c = MujocoContacts(cube)(cube.initial_qpos())
    params, body, x = model.Params.of(cube, cf_model="sticking"), model.Body.of(cube), _state(cube)
    F, G = model.sticking_gains(params, c, model.q_diag(params, body, cube.robot.n))
    used = np.repeat(np.asarray(c.active), 2)
    tangents = np.tile(np.eye(3)[:2], (int(c.active.sum()), 1))
    np.testing.assert_allclose(np.asarray(F)[used, :3], cube.friction * tangents, atol=1e-9)
    assert np.all(np.asarray(F)[~used] == 0) and np.all(np.asarray(G)[~used] == 0)
    slip = lambda s: np.linalg.norm(np.asarray(F) @ np.asarray(jnp.concatenate([s.v_o, s.v_r])))
    paper = model.step(model.Params.of(cube), body, x, jnp.zeros(7), c)
    sticking = model.step(params, body, x, jnp.zeros(7), c)
    assert slip(sticking) < 0.01 * slip(paper), (slip(sticking), slip(paper))
    np.testing.assert_allclose(float(sticking.v_o[2]), float(paper.v_o[2]), atol=1e-6)


@pytest.mark.parametrize("sigma", [1.0, 0.3])
def test_the_sticking_pass_takes_sigma_of_a_slip_off_per_step_and_holds_at_rest_at_any_sigma(long_tray, sigma):
    """The cube sliding at 5 cm/s on the level tray (its friction well inside the cone): a step of
    the variant leaves (1 − σ) of the contacts' slip F v, whatever the first pass took off. From
    rest on a slope 7° below atan μ it holds (≤ 1 mm/s after 0.5 s) at σ = 0.3 as at 1: a slip the
    step's own load would start is cancelled whole."""
    scene = long_tray
    c = MujocoContacts(scene)(scene.initial_qpos())
    params = model.Params.of(scene, cf_model="sticking", stick=sigma)
    body, x = model.Body.of(scene), _state(scene, v_o=[0.05, 0, 0, 0, 0, 0])
    F, _ = model.sticking_gains(params, c, model.q_diag(params, body, scene.robot.n))
    slip = lambda s: np.asarray(F) @ np.asarray(jnp.concatenate([s.v_o, s.v_r]))
    after = slip(model.step(params, body, x, jnp.zeros(7), c))
    np.testing.assert_allclose(after, (1 - sigma) * slip(x), atol=0.01 * np.abs(slip(x)).max())
    below = np.rad2deg(np.arctan(scene.friction)) - 7.0
    x_hold = _incline_run(scene, below, 25, cf_model="sticking", stick=sigma)
    assert abs(x_hold[-1] - x_hold[-2]) / scene.period <= 1e-3


def _tray_jacobian(scene, q_r):
    """(6, 7) linear and angular velocity Jacobian of the tray at joint angles ``q_r``."""
    d = mujoco.MjData(scene.plant)
    d.qpos[:] = scene.initial_qpos()
    d.qpos[:7] = q_r
    mujoco.mj_kinematics(scene.plant, d)
    mujoco.mj_comPos(scene.plant, d)
    jacp, jacr = np.zeros((3, scene.plant.nv)), np.zeros((3, scene.plant.nv))
    mujoco.mj_jacBody(scene.plant, d, jacp, jacr, scene.tray_body)
    return np.vstack([jacp[:, :7], jacr[:, :7]])


@pytest.mark.parametrize("cf_model", model.MODELS)
@pytest.mark.parametrize("accel_g, carried", [(0.2, True), (1.5, False)])
def test_tray_moved_sideways_carries_object_iff_friction_suffices(cube, accel_g, carried, cf_model):
    """Ramp the tray's velocity along y at ``accel_g`` g for 0.2 s, then hold it for 0.3 s (μ = 0.6);
    the tray keeps its orientation. Carried: the object ends moving with the tray. Not carried:
    it accelerates (median over the ramp) at most at μ g, the sticking variant at μ g within 10 %
    (its first step of slip overshoots by 17 %: the first pass's normal impulse is inflated by
    its rows' tangential part). Both CF models."""
    h, ramp, hold = cube.period, 10, 15
    v_tray = accel_g * 9.81 * h * np.r_[np.arange(1, ramp + 1), np.full(hold, ramp)]

    def policy(k, x):
        return np.linalg.lstsq(_tray_jacobian(cube, np.asarray(x.q_r)), [0, v_tray[k], 0, 0, 0, 0], rcond=None)[0]

    traj = simulate_model(cube, model.Params.of(cube, cf_model=cf_model), model.Body.of(cube), _state(cube), policy, ramp + hold)
    v_obj = np.asarray(traj.v_o[:, 1])
    if carried:
        assert abs(v_obj[-1] - v_tray[-1]) < 0.05 * v_tray[-1], (v_obj[-1], v_tray[-1])
    else:
        a_obj = np.median(np.diff(v_obj[:ramp])) / h
        assert a_obj < 1.1 * 0.6 * 9.81, a_obj
        if cf_model == "sticking":  # Coulomb's μ g, not the paper's viscous drag below it
            assert a_obj > 0.9 * 0.6 * 9.81, a_obj
        assert v_obj[ramp - 1] < 0.6 * v_tray[ramp - 1]


def test_gradient_matches_finite_differences(cube):
    params = model.Params.of(cube, smoothing=2000.0)
    body = model.Body.of(cube)
    s = _state(cube, p=cube.p_ref - [0, 0, 0.001])
    contacts = MujocoContacts(cube)(np.asarray(s.qpos()))
    target = jnp.asarray(cube.p_ref + [0.02, 0.01, 0.0])

    def cost(us):
        traj = model.rollout(params, body, s, us, contacts)
        return jnp.sum((traj.q_o[:, :3] - target) ** 2) + jnp.sum(traj.v_o**2) * 1e-3

    us = jnp.asarray(np.random.default_rng(0).normal(scale=0.2, size=(6, 7)))
    g = jax.grad(cost)(us)
    assert np.all(np.isfinite(g))
    eps = 1e-6
    fd = np.zeros(us.size)
    for i in range(us.size):
        e = jnp.zeros(us.size).at[i].set(eps).reshape(us.shape)
        fd[i] = (cost(us + e) - cost(us - e)) / (2 * eps)
    rel = np.linalg.norm(np.asarray(g).ravel() - fd) / np.linalg.norm(fd)
    assert rel <= 1e-3, rel


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("q_o", [0.1, 0.5, 0.6, 1.0, 0.2, 0.0, 0.0], "unit quaternion"),
        ("q_o", [np.nan, 0.5, 0.6, 1.0, 0.0, 0.0, 0.0], "non-finite"),
        ("v_o", [0.0, -np.inf, 0.0, 0.0, 0.0, 0.0], "non-finite"),
        ("v_r", np.zeros(6), "shape"),
    ],
)
def test_bad_states_are_refused(cube, field, value, message):
    s = _state(cube).replace(**{field: np.asarray(value)})
    with pytest.raises(InvalidInput, match=message):
        model.check_state(s)
