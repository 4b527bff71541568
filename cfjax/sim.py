"""MuJoCo as the plant: the arm tracks joint-velocity commands through its velocity actuators."""

import mujoco
import numpy as np

from cfjax import robot
from cfjax.model import State
from cfjax.scene import Scene


class Plant:
    """A MuJoCo simulation of ``scene``, stepped one control period at a time."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.model = scene.plant
        self.data = mujoco.MjData(self.model)

    def reset(self, qpos, qvel=None):
        """Set the state: ``qpos`` (14,), ``qvel`` (13,) in MuJoCo order (arm first)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(self.model, self.data)

    def step(self, u, h: float):
        """Command joint velocities ``u`` (7,) (clipped to the FR3's limits) for ``h`` seconds."""
        self.data.ctrl[:] = np.clip(u, -robot.DQ_MAX, robot.DQ_MAX)
        for _ in range(max(1, round(h / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)

    @property
    def qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    @property
    def qvel(self) -> np.ndarray:
        return self.data.qvel.copy()

    def state(self) -> State:
        return State.from_mujoco(self.qpos, self.qvel)
