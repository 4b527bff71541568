"""The MPC as a controller for a real control loop: observations in, joint-velocity commands out.

Driving a robot with it::

    ctrl = Controller(build_scene("cube"), "z+90", preset="sliding")   # compiles here, not in the loop
    while running:                                    # every ctrl.period (20 ms)
        obs = Observation(t=clock(), q=q, dq=dq,      # joint readings of this period
                          pose=latest_pose)           # (t_capture, position, quaternion) or None
        cmd = ctrl(obs)                               # ~3 ms on a laptop CPU
        robot.send_joint_velocity(cmd.u)              # hold it until the next period

Poses may come slower than the controller plans (a 40 Hz camera) and late (latency): give each its
capture time. The :class:`cfjax.observer.Observer` keeps an estimate of the object's state between
poses; a pose older than ``pose_timeout`` stops the robot (zero command) until a fresh one comes.
Poses must be captured on the joint clock: one whose time goes back by more than ``pose_timeout``
(a restarted or foreign camera clock) restarts the estimate, and the reason of each stale pose
says which clock is behind; commands resume once the poses are on the joint clock again. Calls
from several threads take turns (one lock), so a second thread never corrupts MuJoCo's data.

The controller never raises on an observation and never sends a command outside the robot's
joint-velocity limits. Bad input never reaches the planner: the command is zero, ``cmd.ok`` is
False and ``cmd.reason`` names the problem, and the controller's memory (warm start, pose history,
clock) is left as it was, for an observation of the wrong shape or type, a value that is not finite
in float32, joint positions outside the robot's limits, joint velocities beyond ``observation.DQ_MARGIN`` times
its limits, a time going backwards, a quaternion whose norm is off by more than ``quat_tol``. A
quaternion within ``quat_tol`` is renormalised and counted in ``renormalised``. A pose far from
the tray (off its sides, below it, far above it: ``observation.LOST``) means the object is lost: zero commands
until a pose near the tray comes back. A failed optimisation also gives a zero command. Everything
the controller runs is compiled in its constructor.
"""

import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks, model, observation, optimizers
from cfjax import tasks
from cfjax.core.observation import Command, Observation
from cfjax.loops import devices
from cfjax.loops.observer import Observer
from cfjax.sim.queries import MujocoContacts
from cfjax.sim.scene import Scene


class Controller:
    """Contact-implicit MPC for a real loop. See the module docstring for how to drive it.

    Args:
      scene: the scene (object, tray, arm). target: the task's goal: for ``"reorient"`` a resting
        orientation (a name in ``cfjax.resting.TARGETS`` or a quaternion; default z+90), for
        ``"carry"`` a path (``cfjax.tasks.carry``).
      preset: the planner's (one of the task's presets; None: its first): reorient's ``"auto"``
        plans each target with its move's preset, ``"reorient"`` reaches any target with one,
        ``"sliding"``, faster, only turns about the vertical.
      task: a name of ``cfjax.tasks.REGISTRY``; its clock (control steps) starts at the first
        observation after a reset.
      optimizer: one of ``cfjax.optimizers.OPTIMIZERS`` (``"mppi"``: the preset's sampler alone). seed: the sampler's PRNG seed.
      predictor, gain, velocity_gain, jump: the observer's (:class:`cfjax.observer.Observer`).
      pose_timeout: stop when the pose is older than this (s, > 0). quat_tol: the largest
        |‖q‖ − 1| renormalised rather than refused (in (0, 0.5)).
      fitted: the model's parameters from ``cfjax.identify`` (a :class:`cfjax.identify.Physical`,
        or the file ``cfjax identify --out`` wrote); poses stay those of the object's mesh frame.
      plan_device: where the plans run (``cfjax.loops.devices``; ``auto``: the CPU, where one
        trial's plan is faster than on a GPU); :attr:`device` is the one used.
      planner: overrides of the preset's planner (``cfjax.presets.PlannerPreset`` fields).
    """

    def __init__(self, scene: Scene, target=None, preset: str | None = None, optimizer: str = optimizers.DEFAULT, seed: int = 0,
                 predictor: str = "mujoco", pose_timeout: float = 0.25, gain: float = 1.0, velocity_gain: float = 0.5,
                 jump=(0.03, 0.5), quat_tol: float = 0.05, fitted=None, task: str = tasks.DEFAULT,
                 plan_device: str = "auto", **planner):
        self.device = devices.plan_device(plan_device)
        made = tasks.make_planner(scene, target, preset, optimizer, fitted, task=task, **planner)
        scene = made.scene  # the model's: the fit applied
        self.pose_timeout = checks.positive("pose_timeout", pose_timeout)
        self.quat_tol = checks.positive("quat_tol", quat_tol)
        if self.quat_tol >= 0.5:
            raise checks.InvalidInput(f"quat_tol must be < 0.5, got {quat_tol}")
        self.scene = scene
        self._query = MujocoContacts(scene)
        self._compiled = {}  # preset name -> (its planner, its jitted plan)
        self._use(made)
        self.period = scene.period
        self.observer = Observer(scene, self.mpc.params, self.mpc.body, self._query.from_frames, predictor, gain,
                                 velocity_gain, jump)
        self._zero = np.zeros(len(self.limit))  # the command that stops the arm
        self.renormalised = 0
        self._lock = threading.RLock()  # one call at a time: MuJoCo's data is not for two threads
        warm_up(self, target, seed)

    def _use(self, planner: tasks.Planner):
        """Plan with ``planner``: its preset, MPC and command bound, its plan jitted once per preset
        (kept in ``_compiled`` with the planner, for a switch back)."""
        if planner.preset.name not in self._compiled:
            mpc = planner.mpc
            self._compiled[planner.preset.name] = planner, jax.jit(
                lambda ps, x, frames, task, k: _packed(*mpc.plan_fn(ps, x, self._query.from_frames(frames), task, k)))
        self._plan = self._compiled[planner.preset.name][1]
        self.planner, self.preset, self.mpc, self.limit = planner, planner.preset, planner.mpc, np.asarray(planner.mpc.limit)

    def reset(self, target=None, seed: int = 0):
        """Start over (a new target, a fresh warm start); forgets the poses and the clock. A target
        whose move another preset plans (the ``"auto"`` preset) switches to that one's planner,
        compiled here the first time, not in the loop."""
        with self._lock, jax.default_device(self.device):
            name = self.planner.preset_of(target)
            if name == self.preset.name:
                self.planner = self.planner.retarget(target)
            elif name in self._compiled:  # planned with before: the same MPC, compiled
                self._use(self._compiled[name][0].retarget(target))
            else:
                self._use(self.planner.retarget(target))
                return warm_up(self, target, seed)  # which resets to the target again
            self.task = self.planner.task
            self._plan_state = self.mpc.init(jax.random.PRNGKey(seed))
            self._t = self._t0 = -np.inf  # the last observation's time, and the first's (the task's clock)
            self._lost = None  # why the object is lost, until a pose near the tray comes back
            self.observer.reset()

    @property
    def plan(self) -> np.ndarray:
        """(H, n) the last plan's joint velocities (rad/s); its first row was the last command."""
        return np.asarray(self._plan_state.plan)

    def prediction(self) -> model.State | None:
        """The planning model's states (stacked, H) along :attr:`plan` from :attr:`estimate`:
        what the last plan expected; None before the first plan."""
        with self._lock, jax.default_device(self.device):
            x = self.estimate
            if x is None:
                return None
            return self.mpc.predict(x, self._query(np.concatenate([x.q_r, x.q_o])), self._plan_state.plan)

    @property
    def estimate(self) -> model.State | None:
        """The state the last plan started from (the observer's estimate), or None."""
        return self.observer.estimate

    def __call__(self, obs: Observation) -> Command:
        """The command for ``obs``; calls from several threads take turns."""
        try:
            with self._lock, jax.default_device(self.device):
                return self._command(obs)
        except Exception as e:  # never raise on an observation: refuse it
            return Command(self._zero.copy(), False, f"observation refused: {type(e).__name__}: {e}")

    def _command(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        try:
            t, q, dq, pose, renormalised = observation.checked(obs, self.scene.robot, self._t, self.quat_tol, self.scene.com)
        except (ValueError, TypeError, IndexError, KeyError, OverflowError) as e:
            return Command(self._zero.copy(), False, f"observation refused: {e}")
        self._t = t
        self._t0 = t if self._t0 == -np.inf else self._t0
        self.renormalised += renormalised
        if pose is not None:
            self._lost = observation.off_tray(self._query.tray_pose(q), self.scene.tray_half, pose[1])
            if self._lost:
                self.observer.forget()
        if self._lost:
            return Command(self._zero.copy(), False, f"object lost: {self._lost}; waiting for a pose near the tray")
        pose_t = pose_t_was = self.observer.pose_t
        restarted = pose is not None and pose_t is not None and pose[0] < pose_t - self.pose_timeout
        if restarted:  # a pose clock that went back: start afresh from the poses on it
            self.observer.reset()
            pose_t = None
        latest = max([tp for tp in (pose_t, None if pose is None else pose[0]) if tp is not None], default=None)
        age = np.nan if latest is None else t - latest
        if age > self.pose_timeout:
            self.observer.forget()  # start again from the next pose
            why = f"object pose is {age:.3f} s old (pose_timeout {self.pose_timeout} s)"
            if restarted:
                why += (f"; the pose clock went back from {pose_t_was:.3f} s to {pose[0]:.3f} s: a restarted or foreign "
                        f"clock (poses must be captured on the joint clock)")
            elif pose is not None:
                why += "; a new pose, so the pose clock runs behind the joint clock: a restarted or foreign clock?"
            return Command(self._zero.copy(), False, why, pose_age=age)
        x = self.observer(t, q, dq, pose)
        if x is None:
            return Command(self._zero.copy(), False, "no object pose yet")
        age = t - self.observer.pose_t
        frames = self._query.frames(np.concatenate([x.q_r, x.q_o]))  # the estimate is on the host (NumPy)
        step = np.int32(round((t - self._t0) / self.period))  # the task's clock
        ps, out = self._plan(self._plan_state, x, frames, self.task, step)
        out = np.asarray(out)
        n = len(self._zero)
        u, cost, ok = out[:n], float(out[n]), bool(out[n + 1])
        ms = 1000 * (time.perf_counter() - t0)
        if not ok or not np.all(np.isfinite(u)):
            self.observer.remember(t, x, frames, self._zero)
            return Command(self._zero.copy(), False, "the optimizer failed (non-finite cost or plan)", cost, ms, age)
        self._plan_state = ps
        u = np.clip(u, -self.limit, self.limit)  # the robot's boundary: never a command past the limits
        self.observer.remember(t, x, frames, u)
        return Command(u, True, "", cost, ms, age)


def warm_up(ctrl: Controller, target=None, seed: int = 0):
    """Run every path of ``ctrl``'s call once (the first pose, a period without one, a late pose, a
    repeated time, a jump, a refused and a lost pose) so that nothing compiles in the loop;
    then start afresh."""
    q, p, quat = ctrl.scene.q_ref, ctrl.scene.p_ref, ctrl.scene.q_up
    h = ctrl.period
    for t, pose in ((0.0, (0.0, p, quat)), (h, None), (2 * h, (1.5 * h, p + 0.001, quat)), (2 * h, None),
                    (3 * h, (3 * h, p + 0.1, quat)), (4 * h, (4 * h, p - 1.0, quat)), (5 * h, (5 * h, p, 2 * quat))):
        ctrl.reset(target, seed)  # each from a fresh start, so that every path runs
        for k in range(int(round(t / h)) + 1):
            ctrl(Observation(t=k * h, q=q, dq=ctrl._zero, pose=(k * h, p, quat)))
        ctrl(Observation(t=t, q=q, dq=ctrl._zero, pose=pose))
    ctrl.reset(target, seed)
    ctrl.renormalised = 0


def _packed(u, plan_state, info):
    """The plan's outputs with the host's part in one array, [u (n,), cost, ok]: read back in one
    transfer where three cost ~0.2 ms after a plan on a 2-core CPU."""
    return plan_state, jnp.concatenate([u, info["cost"][None], info["ok"][None].astype(u.dtype)])
