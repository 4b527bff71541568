import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cfjax import tasks
from cfjax.core import model, optimizers, presets, robot
from cfjax.tasks import reorient
from cfjax.core.checks import InvalidInput
from cfjax.loops.loop import run_trial
from cfjax.core.mpc import MPC, Handoff, horizon_cost
from cfjax.core.rotations import axis_angle, quat_mul, quat_to_mat
from cfjax.sim.plant import Plant
from cfjax.sim.queries import MujocoContacts


@pytest.fixture(scope="module")
def setup(cube):
    task = reorient.get("sliding", cube).task(cube, "z+90")
    x = model.State.from_mujoco(jnp.asarray(cube.initial_qpos()), jnp.zeros(13))
    contacts = MujocoContacts(cube)(cube.initial_qpos())
    return cube, task, x, contacts


@pytest.mark.parametrize("name", optimizers.OPTIMIZERS)
def test_each_optimizer_lowers_the_horizon_cost(setup, name):
    scene, task, x, contacts = setup
    mpc = MPC(model.Params.of(scene), model.Body.of(scene), optimizer=optimizers.config(name).make())
    ps = mpc.init(jax.random.PRNGKey(0))
    before = horizon_cost(mpc.params, mpc.body, task, x, contacts, ps.plan)
    for _ in range(5):
        u, ps, info = mpc.plan(ps, x, contacts, task)
    after = horizon_cost(mpc.params, mpc.body, task, x, contacts, ps.plan)
    assert bool(info["ok"]) and float(after) < float(before), (before, after)
    assert np.all(np.abs(np.asarray(u)) <= robot.FR3.dq_max + 1e-12)


def test_a_hybrid_of_no_refiner_steps_is_its_sampler_alone(setup):
    scene, task, x, contacts = setup
    key = jax.random.PRNGKey(0)
    alone = optimizers.HybridConfig(optimizers.MPPIConfig(32, n_iters=2), refiner=None).make()
    assert isinstance(alone.init(key, 6, 7), optimizers.MPPIState)
    plans = [MPC(model.Params.of(scene), model.Body.of(scene), optimizer=o).plan_fn(o.init(key, 6, 7), x, contacts, task)[0]
             for o in (alone, optimizers.mppi(32, 2))]
    np.testing.assert_array_equal(*plans)


def test_the_default_hybrid_is_no_worse_than_its_parts_and_beats_the_previous_default(setup):
    scene, task, x, contacts = setup

    def cost_of_one_plan(optimizer):
        mpc = MPC(model.Params.of(scene), model.Body.of(scene), optimizer=optimizer)
        return float(mpc.plan(mpc.init(jax.random.PRNGKey(0)), x, contacts, task)[2]["cost"])

    hybrid = cost_of_one_plan(optimizers.hybrid())
    sampler = cost_of_one_plan(optimizers.mppi(optimizers.HYBRID_SAMPLES, n_iters=1))  # the same samples
    one_descent = cost_of_one_plan(optimizers.hybrid(n_starts=1))  # the same samples, one start
    previous = cost_of_one_plan(optimizers.hybrid(optimizers.mppi(), optimizers.gradient(3), n_starts=1))
    assert hybrid <= sampler and hybrid <= one_descent * (1 + 1e-6) and hybrid < previous, (hybrid, sampler, one_descent, previous)


def test_a_hybrid_warm_started_from_its_samples_samples_as_its_sampler_alone_and_executes_the_better_plan(setup):
    scene, task, x, contacts = setup
    key, sampler = jax.random.PRNGKey(0), optimizers.mppi(16, 1)
    runs = {name: MPC(model.Params.of(scene), model.Body.of(scene), optimizer=o)
            for name, o in {"alone": sampler, "kept": optimizers.hybrid(sampler, optimizers.gradient(3), n_starts=1),
                            "sampled": optimizers.hybrid(sampler, optimizers.gradient(3), 1, warm_start="sampled")}.items()}
    states = {name: mpc.init(key) for name, mpc in runs.items()}
    for _ in range(3):
        plans = {}
        for name, mpc in runs.items():
            _, states[name], info = mpc.plan(states[name], x, contacts, task)
            plans[name] = states[name].plan if name == "alone" else states[name].sampler.plan
        np.testing.assert_array_equal(plans["sampled"], plans["alone"])
        problem = runs["sampled"].problem(x, contacts, task)
        assert float(problem.cost(states["sampled"].plan)) <= float(problem.cost(plans["sampled"])) * (1 + 1e-6)
    assert not np.array_equal(plans["kept"], plans["alone"])  # around the refined plan, the samples differ
    with pytest.raises(InvalidInput, match="'newest'"):
        optimizers.HybridConfig(warm_start="newest")


@pytest.mark.parametrize("refiner", ["newton", "gauss_newton", "newton from 3 starts"])
def test_a_hybrid_refined_by_newton_steps_is_no_worse_than_its_sampler_and_reports_its_plans_cost(setup, refiner):
    """Newton's steps keep their start unless beaten, so the hybrid takes their plan as it is."""
    scene, task, x, contacts = setup
    inner = optimizers.config(refiner.split()[0], n_steps=1).make()
    starts = 3 if "starts" in refiner else 1
    assert inner.never_worse and optimizers.multistart(inner, starts).never_worse and not optimizers.gradient().never_worse
    plans = {}
    for name, o in {"hybrid": optimizers.hybrid(optimizers.mppi(16, 1), inner, starts), "sampler": optimizers.mppi(16, 1)}.items():
        mpc = MPC(model.Params.of(scene), model.Body.of(scene), optimizer=o)
        _, ps, info = mpc.plan(mpc.init(jax.random.PRNGKey(0)), x, contacts, task)
        plans[name] = (float(info["cost"]), float(mpc.problem(x, contacts, task).cost(ps.plan)))
    np.testing.assert_allclose(*plans["hybrid"], rtol=1e-5)
    assert plans["hybrid"][1] <= plans["sampler"][1] * (1 + 1e-6), plans


def test_a_preset_plans_within_its_speed_fraction_and_refuses_one_out_of_range(cube):
    planner = tasks.make_planner(cube, "z+90", preset="sliding")

    task, mpc = planner.task, planner.mpc
    limit = presets.SPEED_FRACTION * robot.FR3.dq_max
    np.testing.assert_allclose(mpc.limit, limit)
    x = model.State.from_mujoco(jnp.asarray(cube.initial_qpos()), jnp.zeros(13))
    u, ps, _ = mpc.plan(mpc.init(jax.random.PRNGKey(0)), x, MujocoContacts(cube)(cube.initial_qpos()), task)
    assert np.all(np.abs(np.asarray(ps.plan)) <= limit + 1e-6)
    with pytest.raises(InvalidInput, match="speed_fraction must be in"):
        reorient.get("sliding", cube).mpc(cube, speed_fraction=1.5)
    with pytest.raises(InvalidInput, match="n_starts must be an integer >= 1, got 0"):
        optimizers.HybridConfig(n_starts=0)


def test_control_loop_never_recompiles_and_stays_within_limits(setup):
    scene, task, _, _ = setup
    mpc = MPC(model.Params.of(scene), model.Body.of(scene))
    plant, query = Plant(scene), MujocoContacts(scene)
    plant.reset(scene.start_qpos(0))
    ps = mpc.init(jax.random.PRNGKey(0))
    for t in range(200):
        x = model.State.from_mujoco(jnp.asarray(plant.qpos), jnp.asarray(plant.qvel))
        u, ps, _ = mpc.plan(ps, x, query(plant.qpos), task)
        u = np.asarray(u)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= robot.FR3.dq_max + 1e-12)
        plant.step(u)
    assert mpc.plan._cache_size() == 1


def test_plan_fn_first_traced_inside_a_jit_serves_a_second_jit(setup):
    """Nothing the planner builds on first use may hold a tracer of the trace it was built in: a
    sweep traces one MPC's plan_fn into several compiled batches."""
    scene, task, x, contacts = setup
    mpc = MPC(model.Params.of(scene), model.Body.of(scene), optimizer=optimizers.MPPIConfig().make())
    ps = mpc.init(jax.random.PRNGKey(0))
    first, second = (jax.jit(lambda ps, x: mpc.plan_fn(ps, x, contacts, task)[0]) for _ in range(2))
    np.testing.assert_array_equal(first(ps, x), second(ps, x))


def test_non_finite_state_gives_a_safe_command(setup):
    scene, task, x, contacts = setup
    mpc = MPC(model.Params.of(scene), model.Body.of(scene))
    bad = x.replace(v_o=x.v_o.at[0].set(jnp.nan))
    u, ps, info = mpc.plan(mpc.init(jax.random.PRNGKey(0)), bad, contacts, task)
    assert not bool(info["ok"]) and np.all(np.asarray(u) == 0.0) and np.all(np.isfinite(np.asarray(ps.plan)))


def test_short_sliding_trial_succeeds(cube):
    planner = tasks.make_planner(cube, "z+90", "sliding")

    task, mpc = planner.task, planner.mpc
    r = run_trial(cube, task, mpc, seed=0, steps=120)
    assert r.success, r.reason
    assert r.pos_err <= 0.1 and r.quat_err <= 0.05


def test_reorienting_planner_flips_the_cube_in_a_short_trial(cube):
    """The reorienting preset (H = 20, face contacts re-queried, tray-space sampling) turns the cube
    over about y in closed loop by the paper's criterion in two of three trials (flips take 45–70
    steps; rolling over an edge moves the cube by about its side, so the strict 2 cm is not met
    this soon). A flip is chaotic: a change in the last bits of a plan decides which trial falls."""
    planner = tasks.make_planner(cube, "y+90")

    task, mpc = planner.task, planner.mpc
    assert mpc.horizon == 20 and mpc.requery is not None and mpc.noise_basis is not None
    trials = [run_trial(cube, task, mpc, seed=seed, steps=90) for seed in range(3)]
    flipped = [r for r in trials if r.success and r.steps <= 75 and r.final_quat_err <= 0.05]
    assert len(flipped) >= 2, [r.reason for r in trials]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda s: optimizers.config("lbfgs"), "accepted: mppi, gradient, newton, gauss_newton, multistart, hybrid"),
        (lambda s: optimizers.config("newton", steps=2), "unknown newton setting 'steps'; accepted: dampings, n_steps"),
        (lambda s: presets.PlannerPreset(optimizer="adam"), "optimizer must be a config of cfjax.optimizers"),
        (lambda s: optimizers.newton(0), "at least one step, got n_steps=0"),
        (lambda s: optimizers.gauss_newton(0), "at least one step, got n_steps=0"),
        (lambda s: optimizers.GradientConfig(n_steps=-1), "n_steps must be an integer >= 1, got -1"),
        (lambda s: optimizers.NewtonConfig(n_steps=0), "at least one step, got n_steps=0"),
        (lambda s: reorient.get("juggling", s), "accepted: reorient, sliding"),
        (lambda s: reorient.get("sliding", s).mpc(s, horizn=3), "unknown planner setting 'horizn'"),
        (lambda s: presets.PlannerPreset(sampling="grid"), "accepted: joint, tray"),
        (lambda s: reorient.target_quaternion(s, "z+45"), "accepted: z\\+90"),
        (lambda s: reorient.target_quaternion(s, "1,0,0"), "accepted"),
        (lambda s: reorient.target_quaternion(s, "1,1,0,0"), "unit quaternion"),
    ],
)
def test_bad_names_are_refused_with_what_is_accepted(cube, call, message):
    with pytest.raises(InvalidInput, match=message):
        call(cube)


def test_custom_targets(cube):
    by_axis = reorient.target_quaternion(cube, ((0, 0, 1), 90))
    np.testing.assert_allclose(by_axis, reorient.target_quaternion(cube, "z+90"), atol=1e-12)
    np.testing.assert_allclose(reorient.target_quaternion(cube, "0,1,0,0"), [0, 1, 0, 0])


def test_tracker_marks_a_non_finite_state_failed_and_says_why(setup):
    scene, task, x, _ = setup
    tr = task.track(task.tracker(), 0, x)
    tr = task.track(tr, 1, x.replace(q_o=x.q_o.at[0].set(jnp.nan)))
    tr = task.track(tr, 2, x)  # nothing after the failure counts
    o = tr.outcome()
    assert not o["success"] and o["reason"] == "non-finite state at step 1"


def test_knot_sampling_is_piecewise_linear_and_tray_basis_inverts_the_jacobian(cube):
    from cfjax.core.mpc import tray_space_basis

    # with knots the sampled plan moves in straight segments: second differences vanish within them
    opt = optimizers.mppi(n_samples=8, n_iters=1, knots=3, temperature=1e9)
    problem = optimizers.Problem(lambda p: jnp.sum(p), lambda p: jnp.sum(p), jnp.full(7, 10.0))
    ps, _ = opt.update(opt.init(jax.random.PRNGKey(0), 9, 7), problem)
    d2 = np.diff(np.asarray(ps.plan), 2, axis=0)
    np.testing.assert_allclose(np.delete(d2, 3, axis=0), 0.0, atol=1e-9)
    assert np.abs(d2[3]).max() > 1e-6  # the kink at the middle knot
    # the basis's first six columns turn a twist at the object into joint velocities
    x = model.State.from_mujoco(jnp.asarray(cube.initial_qpos()), jnp.zeros(13))
    kin = robot.FR3.tray_kinematics(*cube.mount)
    B = np.asarray(tray_space_basis(kin)(x))
    T, jacp, jacr = (np.asarray(a) for a in kin(x.q_r))
    r = np.asarray(x.q_o[:3]) - T[:3, 3]
    for k in range(6):
        w = jacr @ B[:, k]
        v = jacp @ B[:, k] + np.cross(w, r)  # the velocity of the tray's point under the object
        np.testing.assert_allclose(np.r_[v, w], np.eye(6)[k], atol=1e-9)


def test_a_180_degree_flip_runs_as_two_tips_switching_as_the_first_lands(cube):
    from cfjax.core.rotations import axis_angle, quat_distance, quat_mul

    quat = lambda deg: quat_mul(axis_angle((1.0, 0, 0), np.deg2rad(deg)), jnp.asarray(cube.q_up))
    task = reorient.get("reorient", cube).task(cube, "x180")
    ref = lambda deg: reorient.route_policy(task.route, quat(deg))
    tip = [reorient.target_quaternion(cube, t) for t in ("x+90", "x-90")]
    first = next(v for v in tip if float(quat_distance(ref(0), v)) < 1e-6)  # upright: one 90° tip first
    sign = 1 if first is tip[0] else -1
    assert float(quat_distance(ref(sign * 60), first)) < 1e-6  # on the way to it
    np.testing.assert_allclose(np.abs(ref(sign * 85)), np.abs(task.quat_ref), atol=1e-6)  # landing: on to the target
    np.testing.assert_allclose(np.abs(ref(180)), np.abs(task.quat_ref), atol=1e-6)
    direct = reorient.get("reorient", cube).task(cube, "x+90")  # one move: the target throughout
    for deg in (0, 45, 90):
        np.testing.assert_allclose(reorient.route_policy(direct.route, quat(deg)), direct.quat_ref)
    # the same target given as a quaternion gets the same route
    as_quat = reorient.get("reorient", cube).task(cube, ",".join(str(v) for v in reorient.target_quaternion(cube, "x180")))
    np.testing.assert_allclose(np.abs(np.asarray(as_quat.route)), np.abs(np.asarray(task.route)), atol=1e-6)


def test_a_180_degree_slide_turns_through_90_degrees_first(cube):
    from cfjax.core.rotations import quat_distance

    task = reorient.get("sliding", cube).task(cube, "z180")
    via = [reorient.target_quaternion(cube, t) for t in ("z+90", "z-90")]
    start = reorient.route_policy(task.route, jnp.asarray(cube.q_up))
    half = next(v for v in via if float(quat_distance(start, v)) < 1e-6)
    np.testing.assert_allclose(np.abs(reorient.route_policy(task.route, jnp.asarray(half))), np.abs(task.quat_ref), atol=1e-6)  # half way: on
    plain = reorient.get("sliding", cube).task(cube, "z+90")
    np.testing.assert_allclose(reorient.route_policy(plain.route, jnp.asarray(cube.q_up)), plain.quat_ref)


def test_a_route_is_checked_and_padded_with_its_target(cube):
    route = [cube.q_up, reorient.target_quaternion(cube, "x+90")]
    task = reorient.make_task(cube, "x+90", np.ones(6), route)
    assert task.route.shape == (reorient.ROUTE_LENGTH, 4)
    np.testing.assert_allclose(task.route[2:], np.broadcast_to(task.quat_ref, (reorient.ROUTE_LENGTH - 2, 4)))
    with pytest.raises(InvalidInput, match="ending at the target"):
        reorient.make_task(cube, "x180", np.ones(6), route)
    with pytest.raises(InvalidInput, match="at most 8"):
        reorient.make_task(cube, "x+90", np.ones(6), [cube.q_up] * 8 + route[1:])


def test_a_reorienting_plan_pays_for_tilting_the_tray_past_the_friction_angle_and_a_sliding_one_does_not(cube, tmp_path, box_stl):
    from cfjax.core.model import State
    from cfjax.sim.scene import build_scene

    guarded = reorient.FALLBACK["reorient"].task(cube, "x+90")  # what an object nobody tuned gets
    kin = cube.robot.tray_kinematics(*cube.mount)
    u = jnp.zeros(cube.robot.n)

    def at(wrist):  # the cube at rest, the wrist's tilting joint turned by ``wrist`` rad
        q = jnp.asarray(cube.q_ref).at[5].add(wrist)
        x = State(jnp.concatenate([jnp.asarray(cube.p_ref), jnp.asarray(cube.q_up)]), jnp.zeros(6), q, jnp.zeros_like(q))
        return x, np.degrees(np.arccos(min(float(kin(q)[0][2, 2]), 1.0)))

    limit = np.degrees(np.arctan(cube.friction))  # the friction angle, 31° at μ = 0.6
    for wrist in (0.0, 0.2, 0.6, 0.9):  # 0°, 11°, 34°, 52° of tilt
        x, tilt = at(wrist)
        excess = max(np.cos(np.radians(limit)) - np.cos(np.radians(tilt)), 0.0)
        paid = float(guarded.running_cost(x, u) - guarded.replace(tilt_weight=0.0).running_cost(x, u))
        np.testing.assert_allclose(paid, reorient.TILT_WEIGHT * excess, rtol=1e-3, atol=1e-5)
        assert (paid > 0) == (tilt > limit)
    box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.04))
    brick = build_scene(str(tmp_path / "brick.stl"), mass=0.15)
    assert reorient.get("reorient", brick).task(brick, "z+90").tilt_weight == reorient.TILT_WEIGHT
    assert reorient.get("reorient", cube).task(cube, "x+90").tilt_weight == 0.0  # the cube's own, tuned without it
    assert reorient.get("sliding", brick).task(brick, "z+90").tilt_weight == 0.0


def test_multistart_escapes_the_local_minimum_a_single_descent_stops_in():
    # a double well per entry: minima at -1 (cost 0) and near +1 (cost 0.5 each); start at +1
    well = lambda p: jnp.sum((p**2 - 1.0) ** 2 + 0.25 * (p + 1.0))
    problem = optimizers.Problem(well, well, jnp.full(7, 3.0))
    single = optimizers.gradient(200)
    multi = optimizers.multistart(single, n_starts=64, spread=1.5)
    _, c_single = single.update(single.init(None, 2, 7).with_plan(jnp.ones((2, 7))), problem)
    state, c_multi = multi.update(multi.init(jax.random.PRNGKey(0), 2, 7).with_plan(jnp.ones((2, 7))), problem)
    assert float(c_multi) < float(c_single) - 0.5
    np.testing.assert_allclose(float(well(state.plan)), float(c_multi), rtol=1e-5)
    assert np.all(np.abs(np.asarray(state.plan)) <= 3.0)


def test_a_newton_step_lands_on_a_quadratic_minimum_and_never_returns_a_worse_plan():
    # a quadratic bowl with its minimum inside the limits: one step with the least damping lands on it
    target = jnp.linspace(-0.5, 0.5, 14).reshape(2, 7)
    bowl = lambda p: jnp.sum(jnp.arange(1.0, 15.0).reshape(2, 7) * (p - target) ** 2)
    newton = optimizers.newton(1)
    start = newton.init(None, 2, 7)
    state, c = newton.update(start, optimizers.Problem(bowl, bowl, jnp.full(7, 3.0)))
    np.testing.assert_allclose(np.asarray(state.plan), np.asarray(target), atol=1e-2 * 0.5)
    np.testing.assert_allclose(float(c), float(bowl(state.plan)), rtol=1e-6)
    # a smooth cost whose minimum is the mirror image: every candidate is worse by the exact cost, so the plan stays
    state, c = newton.update(start, optimizers.Problem(bowl, lambda p: bowl(-p), jnp.full(7, 3.0)))
    np.testing.assert_array_equal(np.asarray(state.plan), np.zeros((2, 7)))
    assert float(c) == float(bowl(jnp.zeros((2, 7))))
    # a non-finite gradient leaves the plan as it was
    state, _ = newton.update(start, optimizers.Problem(bowl, lambda p: jnp.sum(jnp.sqrt(p - 1.0)), jnp.full(7, 3.0)))
    np.testing.assert_array_equal(np.asarray(state.plan), np.zeros((2, 7)))


def test_a_gauss_newton_step_is_exact_for_a_linear_rollout_and_needs_the_rollout():
    # a linear "rollout" (states = A plan) under a quadratic cost: its Gauss-Newton Hessian is the exact one
    A = jnp.asarray(np.eye(14, 20) + 0.2 * np.random.default_rng(0).normal(size=(14, 20)))  # well conditioned
    goal = jnp.linspace(-0.3, 0.3, 20)
    rollout = lambda p: {"x": p.ravel() @ A}
    traj_cost = lambda traj, p: jnp.sum((traj["x"] - goal) ** 2) + 0.1 * jnp.sum(p**2)
    cost = lambda p: traj_cost(rollout(p), p)
    problem = optimizers.Problem(cost, cost, jnp.full(7, 3.0), None, rollout, traj_cost)
    gn = optimizers.gauss_newton(1)
    state, c = gn.update(gn.init(None, 2, 7), problem)
    H, g = jax.hessian(cost)(jnp.zeros((2, 7))).reshape(14, 14), jax.grad(cost)(jnp.zeros((2, 7))).ravel()
    exact = -jnp.linalg.solve(H, g).reshape(2, 7)  # the least damping (1e-3) lands within 1 %
    np.testing.assert_allclose(np.asarray(state.plan), np.asarray(exact), atol=1e-2 * float(jnp.abs(exact).max()))
    assert float(c) < float(cost(jnp.zeros((2, 7))))
    with pytest.raises(InvalidInput, match="needs a problem with smooth_rollout"):
        gn.update(gn.init(None, 2, 7), optimizers.Problem(cost, cost, jnp.full(7, 3.0)))


def test_one_preset_for_every_target_and_the_sliding_one_refuses_a_flip(cube):
    """The reorienting preset gives every target of the cube the same weights and planner; the
    sliding preset turns about the vertical only and says so for a target that needs a flip."""
    preset = reorient.get("reorient", cube)
    for target in (*reorient.PROTOCOL_TARGETS["sliding"], *reorient.PROTOCOL_TARGETS["flipping"]):
        np.testing.assert_allclose(preset.task(cube, target).weights, dataclasses.astuple(preset.weights))
    np.testing.assert_allclose(preset.task(cube, "x+90", weights=(1, 1, 1, 1, 1, 1)).weights, np.ones(6))
    with pytest.raises(InvalidInput, match="about the vertical only; target 'x\\+90' puts another face down"):
        reorient.get("sliding", cube).task(cube, "x+90")
    assert [reorient.move(cube, t) for t in ("z180", "x+90", "0,0,0,1", "0,1,0,0")] == ["sliding", "flipping", "sliding", "flipping"]


def test_the_auto_preset_plans_each_target_with_its_moves_preset_and_keeps_the_mpc_within_a_move(cube):
    """A slide gets the sliding preset, a flip the reorienting one; retargeting within a move keeps
    the MPC (nothing compiles again), across moves makes the other move's planner."""
    from cfjax import tasks

    slide = tasks.make_planner(cube, "z+90")
    assert (slide.asked, slide.preset.name) == ("auto", "sliding")
    assert slide.retarget("z180").mpc is slide.mpc
    flip = slide.retarget("x+90")
    assert (flip.asked, flip.preset, flip.target) == ("auto", dataclasses.replace(reorient.get("reorient", cube), name="flip"), "x+90")
    assert flip.mpc is not slide.mpc and flip.mpc.horizon == reorient.REORIENT_PLANNER.horizon
    assert flip.retarget("y-90").mpc is flip.mpc and flip.retarget("z-90").preset.name == "sliding"
    one = tasks.make_planner(cube, "z+90", preset="reorient")
    assert one.retarget("x+90").mpc is one.mpc  # one planner for every target
    kind = tasks.get("reorient")
    assert [kind.resolve(p, m) for p in (None, "reorient") for m in reorient.MOVES] == ["sliding", "flip", "reorient", "reorient"]
    with pytest.raises(InvalidInput, match="preset"):
        reorient.get("auto", cube)  # an alias, resolved per move before a preset is made


def test_a_reorient_task_hands_on_where_the_object_rests_on_its_targets_face(cube):
    """Turned about the vertical the object rests on its target's face; tipped past LANDED, or
    tipping faster than SETTLED, it does not, unless handed on at the last step and tipped less
    than TIPPED_OFF. Handed on, the task has the second weights and no tilt guard."""
    task = reorient.along_route(cube, "x+90", (9, 4, 5, 0, 1e-4, 5e-3), then_weights=(6, 2, 4, 0, 1e-5, 9e-3))
    def at(q, w=(0.0, 0.0, 0.0)):  # at rest, or turning at w (rad/s, the object's frame)
        qpos = jnp.concatenate([jnp.asarray(cube.q_ref), jnp.asarray(cube.p_ref), jnp.asarray(q)])
        return model.State.from_mujoco(qpos, jnp.zeros(13).at[10:13].set(jnp.asarray(w)))

    turn = lambda axis, deg: quat_mul(axis_angle(np.asarray(axis, float), np.deg2rad(deg)), np.asarray(task.quat_ref))
    handed = [bool(task.handoff(at(turn(axis, deg)))[0]) for axis, deg in
              (((0, 0, 1), 0), ((0, 0, 1), 120), ((1, 0, 0), 8), ((0, 1, 0), -12), ((1, 0, 0), 90))]
    assert handed == [True, True, True, False, False]
    up = np.asarray(quat_to_mat(task.quat_ref))[2]  # the world's z in the object's frame
    side = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    speeds = [(3 * up, True), (0.9 * side, True), (1.2 * side, False), (3 * up + 1.2 * side, False)]
    assert [bool(task.handoff(at(task.quat_ref, w))[0]) for w, _ in speeds] == [ok for _, ok in speeds]  # a yaw, or tipping
    kept = [bool(task.handoff(at(turn(axis, deg), w), handed=True)[0]) for axis, deg, w in
            (((1, 0, 0), 15, 3 * side), ((0, 1, 0), -19, (0, 0, 0)), ((1, 0, 0), 21, (0, 0, 0)), ((0, 1, 0), 90, (0, 0, 0)))]
    assert np.rad2deg(reorient.TIPPED_OFF) == 20.0 and kept == [True, True, False, False]  # rocking on its face, or off it
    then = task.handoff(at(task.quat_ref))[1]
    np.testing.assert_allclose(then.weights, (6, 2, 4, 0, 1e-5, 9e-3))
    assert (then.tilt_weight, task.tilt_weight) == (0.0, reorient.TILT_WEIGHT) and then.route is task.route


def test_a_handoff_plans_with_its_first_planner_until_the_task_hands_on_then_with_the_second(cube):
    """One trial and a batch: the command is the first planner's where the object is not on its
    target's face, the second's where it is, each from its own warm start; the plan shows the
    planner in charge, the shorter padded with zero commands."""
    params, body = model.Params.of(cube), model.Body.of(cube)
    first = MPC(params, body, optimizer=optimizers.mppi(8, 1), horizon=4, limit=tuple(robot.FR3.dq_max))
    then = MPC(params, body, optimizer=optimizers.mppi(8, 1), horizon=3, limit=tuple(0.2 * np.asarray(robot.FR3.dq_max)))
    both = Handoff(first, then)
    assert both.horizon == 4 and both.limit == first.limit and both.params is params
    x = model.State.from_mujoco(jnp.asarray(cube.initial_qpos()), jnp.zeros(13))
    contacts = MujocoContacts(cube)(cube.initial_qpos())
    weights = dataclasses.astuple(reorient.SLIDING_WEIGHTS)
    key, k = jax.random.PRNGKey(3), jax.random.split(jax.random.PRNGKey(3))
    for target, handed in (("z+90", True), ("x+90", False)):
        task = reorient.along_route(cube, target, weights, then_weights=weights)
        u, ps, info = both.plan(both.init(key), x, contacts, task)
        alone, i = (then, 1) if handed else (first, 0)
        u_alone, ps_alone, _ = alone.plan(alone.init(k[i]), x, contacts, task.handoff(x)[1] if handed else task)
        np.testing.assert_allclose(u, u_alone, rtol=1e-5, atol=1e-7)
        assert bool(ps.handed) == handed and bool(info["ok"]) and ps.plan.shape == (4, 7)
        np.testing.assert_allclose(ps.plan[: alone.horizon], ps_alone.plan, rtol=1e-5, atol=1e-7)
        assert not handed or np.all(np.asarray(ps.plan[3:]) == 0.0)
    tipping = x.replace(v_o=x.v_o.at[3].set(2.0))  # on the target's face, tipping at 2 rad/s: not settled
    task = reorient.along_route(cube, "z+90", weights, then_weights=weights)
    assert not bool(both.plan(both.init(key), tipping, contacts, task)[1].handed)
    u, ps, _ = both.plan(both.init(key).replace(handed=jnp.asarray(True)), tipping, contacts, task)  # handed on at the last step
    np.testing.assert_allclose(u, then.plan(then.init(k[1]), tipping, contacts, task.handoff(tipping, True)[1])[0], rtol=1e-5, atol=1e-7)
    assert bool(ps.handed)
    tasks_ = jax.tree.map(lambda *a: jnp.stack(a), *(reorient.along_route(cube, t, weights, then_weights=weights) for t in ("z+90", "x+90")))
    stack = lambda tree: jax.tree.map(lambda a: jnp.stack([a, a]), tree)
    u, ps, _ = both.batched_plan(jax.vmap(both.init)(jnp.stack([key, key])), stack(x), stack(contacts), tasks_, 0)
    assert np.asarray(ps.handed).tolist() == [True, False] and ps.plan.shape == (2, 4, 7)
    for j in range(2):
        one = both.plan(both.init(key), x, contacts, jax.tree.map(lambda a: a[j], tasks_))[0]
        np.testing.assert_allclose(u[j], one, rtol=1e-4, atol=1e-6)


def test_the_auto_preset_flips_an_object_nobody_tuned_with_a_handoff_and_the_cube_without(cube, tmp_path, box_stl):
    from cfjax.sim.scene import build_scene

    box_stl(tmp_path / "brick.stl", (0.08, 0.05, 0.04))
    brick = build_scene(str(tmp_path / "brick.stl"), mass=0.15)
    flip = tasks.make_planner(brick, "y+90")
    assert flip.preset.name == "flip" and isinstance(flip.mpc, Handoff) and flip.task.then_weights is not None
    assert flip.mpc.first.horizon == reorient.get("reorient", brick).planner.horizon
    assert not isinstance(tasks.make_planner(brick, "y+90", preset="reorient").mpc, Handoff)
    cube_flip = tasks.make_planner(cube, "x+90")
    assert cube_flip.preset.name == "flip" and isinstance(cube_flip.mpc, MPC) and cube_flip.task.then_weights is None


def test_objects_nobody_tuned_get_the_reorienting_planner_scaled_to_their_size(cube, duck, tmp_path, box_stl):
    """Froude similarity: a box of a quarter of the cube's size tips in half the time, so its plan
    is half as long, its sampled tray-point speeds halved and its sampled rates doubled. It samples
    as the untuned planner does; the paper's duck, as the cube's does."""
    from cfjax.sim.scene import CUBE_SIDE, build_scene

    box_stl(tmp_path / "small.stl", (CUBE_SIDE / 4,) * 3)
    small = build_scene(str(tmp_path / "small.stl"), mass=0.02)
    assert reorient.pendulum_length(cube) == pytest.approx(reorient.TUNED_LENGTH, rel=1e-4)
    assert reorient.get("reorient", cube).planner == reorient.REORIENT_PLANNER  # tuned at the cube's size
    p, ref = reorient.get("reorient", small).planner, reorient.UNTUNED_PLANNER
    assert p.horizon == ref.horizon // 2
    noise = lambda planner: planner.optimizer.sampler.noise
    np.testing.assert_allclose(noise(p), [v * (0.5 if i < 3 else 2.0) for i, v in enumerate(noise(ref))], rtol=1e-3)
    budget = lambda planner: (planner.optimizer.sampler.n_samples, planner.optimizer.sampler.n_iters)
    assert budget(p) == budget(ref) != budget(reorient.REORIENT_PLANNER)
    assert budget(reorient.get("reorient", duck).planner) == budget(reorient.REORIENT_PLANNER)
    for name in reorient.FALLBACK:
        assert reorient.get(name, small).weights == reorient.FALLBACK[name].weights
    assert reorient.get("sliding", small).planner.horizon_contacts == "first_order"


@pytest.mark.parametrize("name", optimizers.OPTIMIZERS)
def test_every_optimizer_is_picked_by_name_from_the_command_line(name, capsys):
    from cfjax.faces import cli

    assert cli.main(["run", "--preset", "sliding", "--steps", "2", "--optimizer", name]) == 0
    assert "success" in capsys.readouterr().out


def test_a_preset_is_a_config_tree_and_its_optimizer_is_its_hybrid(cube):
    planner = reorient.get("sliding", cube).planner
    assert isinstance(planner.optimizer, optimizers.HybridConfig)
    assert planner.optimizer_config("mppi") == planner.optimizer.sampler
    assert planner.optimizer_config("newton") == optimizers.NewtonConfig()
    assert planner.optimizer_config(None) is planner.optimizer
