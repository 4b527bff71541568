"""MuJoCo as the plant: the arm tracks joint-velocity commands through its velocity actuators.

* :class:`Plant`: one CPU simulation, stepped one control period at a time;
* :class:`ThreadedPlants`: a batch of them stepped together in a pool of threads
  (``mujoco.rollout``), for sweeps whose plans run on an accelerator;
* :func:`mjx_plant`, :func:`mjx_control_step`: the same plant in MJX, pure, to batch with vmap.

A command is bounded here, at the plant: :class:`Plant` clips it to the robot's limits
(``Robot.ctrl``; a hand's servos take it as a target, ``Hand.ctrl``), and in MJX the arm's
actuators' ``ctrlrange`` (the same limits, ``Robot.mjcf_chain``) clamps it.
"""

import copy
import os
import warnings

import jax
import mujoco
import numpy as np

from cfjax.core.model import State
from cfjax.sim.scene import Scene


class UnstableSimulation(RuntimeWarning):
    """MuJoCo's warning that a simulation went unstable (a huge or non-finite state), raised as a
    Python warning instead of a line in ``MUJOCO_LOG.TXT`` in the working directory."""


def _warn(message: str):
    warnings.warn(f"MuJoCo: {message.strip()}", UnstableSimulation, stacklevel=2)


mujoco.set_mju_user_warning(_warn)


class Plant:
    """A MuJoCo simulation of ``scene``, stepped one control period at a time; with ``torques`` it
    keeps the arm's external torques of each step (:attr:`external_torque`), as a robot logs them."""

    def __init__(self, scene: Scene, torques: bool = True):
        self.scene = scene
        self.model = scene.plant
        self.data = mujoco.MjData(self.model)
        self.torques = torques
        #: (n,) the contacts' torque on the arm's joints, averaged over the last :meth:`step` (N m):
        #: what the FR3 reports as its external torques (kept only with ``torques``).
        self.external_torque = np.zeros(scene.robot.n)

    def reset(self, qpos, qvel=None):
        """Set the state: ``qpos`` (n + 7,), ``qvel`` (n + 6,) in MuJoCo order (the arm's n joints first)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(self.model, self.data)

    def place(self, qpos, qvel):
        """Set the state without resetting the simulation (a reset costs as much as ~7 control
        periods of stepping here); the next :meth:`step` starts from it, with the solver's warm
        start of the last. For predictors."""
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel

    def step(self, u, h: float | None = None):
        """Command joint velocities ``u`` (n,) (clipped to the robot's limits) for ``h`` seconds
        (default: the scene's control period), as the robot's actuators take them (``Robot.ctrl``)."""
        h = self.scene.period if h is None else h
        robot = self.scene.robot
        self.data.ctrl[:] = robot.ctrl(self.data.qpos[:robot.n], u, h)
        n = max(1, round(h / self.model.opt.timestep))
        if not self.torques:  # one call: a predictor's step, ~0.05 ms cheaper a period
            mujoco.mj_step(self.model, self.data, nstep=n)
            return
        arm = self.scene.robot.n
        tau = np.zeros(arm)
        for _ in range(n):
            self.substep()
            tau += self.data.qfrc_constraint[:arm]
        self.external_torque = tau / n

    def substep(self):
        """One step of MuJoCo's own timestep under the current command."""
        mujoco.mj_step(self.model, self.data)

    @property
    def qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    @property
    def qvel(self) -> np.ndarray:
        return self.data.qvel.copy()

    def state(self) -> State:
        return State.from_mujoco(self.qpos, self.qvel)


class ThreadedPlants:
    """A batch of MuJoCo simulations of ``scene``, stepped one control period at a time in a pool
    of threads (``mujoco.rollout``, MuJoCo's C code with the GIL released), as a batch of
    :class:`Plant` would be but without a Python loop per trial. The state is the array
    :attr:`state` (n, nstate), MuJoCo's full physics state (``mjSTATE_FULLPHYSICS``) per trial.

    The solver's warm start is not carried from one control period to the next (``mujoco.rollout``
    does not return it); within a period it is. ``threads``: the pool's size (default: the cores
    this process may run on)."""

    SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def __init__(self, scene: Scene, qpos, threads: int | None = None):
        from mujoco import rollout

        self.scene, self.model = scene, scene.plant
        threads = threads or len(os.sched_getaffinity(0))
        self._pool = rollout.Rollout(nthread=threads)
        self._datas = [mujoco.MjData(self.model) for _ in range(threads)]
        self._substeps = max(1, round(scene.period / self.model.opt.timestep))
        d, size = self._datas[0], mujoco.mj_stateSize(self.model, self.SPEC)
        #: (n, nstate) every trial's state.
        self.state = np.zeros((len(qpos), size))
        for i, q in enumerate(np.asarray(qpos)):  # as Plant.reset: the positions, at rest
            mujoco.mj_resetData(self.model, d)
            d.qpos[:] = q
            mujoco.mj_forward(self.model, d)
            mujoco.mj_getState(self.model, d, self.state[i], self.SPEC)
        nq, nv = self.model.nq, self.model.nv
        self._q, self._v = slice(1, 1 + nq), slice(1 + nq, 1 + nq + nv)  # after the time

    def step(self, u) -> np.ndarray:
        """Command joint velocities ``u`` (n, n_r) for one control period (clipped as
        :meth:`Plant.step` clips them); returns the new :attr:`state`."""
        robot = self.scene.robot
        ctrl = robot.ctrl(self.qpos[:, :robot.n], np.asarray(u, float), self.scene.period)
        ctrl = np.repeat(ctrl[:, None], self._substeps, axis=1)
        states, _ = self._pool.rollout(self.model, self._datas, self.state, ctrl, nstep=self._substeps)
        self.state = states[:, -1]
        return self.state

    @property
    def qpos(self) -> np.ndarray:
        """(n, nq) MuJoCo's positions of every trial."""
        return self.state[:, self._q]

    @property
    def qvel(self) -> np.ndarray:
        """(n, nv) MuJoCo's velocities of every trial."""
        return self.state[:, self._v]

    def close(self):
        """Stop the pool's threads."""
        self._pool.close()


def mjx_plant(scene: Scene, solver_caps=None):
    """The MJX model of ``scene``'s plant; ``solver_caps`` = (iterations, ls_iterations) replaces
    the model's caps on its Newton solver (100, 50). Under vmap MJX runs every line-search
    iteration up to the cap, where MuJoCo stops after a few (``benchmarks/mjx_solver.py``)."""
    from mujoco import mjx

    plant = scene.plant
    if solver_caps is not None:
        plant = copy.deepcopy(plant)
        plant.opt.iterations, plant.opt.ls_iterations = solver_caps
    return mjx.put_model(plant)


def mjx_control_step(scene: Scene, m):
    """``step(d, u) -> d``: one control period of the MJX plant ``m`` (of ``scene``) under the
    joint-velocity command ``u`` (n,) rad/s, its ``mjx.step`` calls in a ``lax.scan``."""
    from mujoco import mjx

    substeps = max(1, round(scene.period / scene.plant.opt.timestep))

    def step(d, u):
        return jax.lax.scan(lambda d, _: (mjx.step(m, d.replace(ctrl=u)), None), d, None, length=substeps)[0]

    return step
