"""The controller in a simulated real loop: a pose tracker with noise, latency and dropped frames,
objects knocked or pushed during a run, and plants whose physics differ from the model's.

The plant is MuJoCo; the controller (:class:`cfjax.controller.Controller`) sees only what a robot
would give it: joint readings every period and the camera's poses.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np

from cfjax.loops import loop
from cfjax.loops.controller import Controller, Observation
from cfjax.sim.plant import Plant
from cfjax.core.rotations import axis_angle, quat_mul, quat_to_mat
from cfjax.sim.scene import Scene


@dataclasses.dataclass
class Camera:
    """A simulated pose tracker.

    Frames are taken at ``rate`` Hz (at the first control step at or after each frame time, stamped
    with that step's time), with Gaussian noise of std ``pos_noise`` (m) per axis and a rotation of
    ``rot_noise_deg`` (deg, std per axis), delivered ``latency`` s later; each frame is lost with
    probability ``drop``.
    """

    rate: float = 40.0
    pos_noise: float = 0.0
    rot_noise_deg: float = 0.0
    latency: float = 0.0
    drop: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.reset(self.seed)

    def reset(self, seed: int):
        """Start a new run at t = 0 with the noise stream of ``seed``."""
        self.rng = np.random.default_rng(seed)
        self._next, self._queue = 0.0, []

    def capture(self, t, p, quat):
        """Offer the true pose at time ``t``; a frame is taken when one is due."""
        if t + 1e-9 < self._next:
            return
        self._next += 1.0 / self.rate * max(1, int((t - self._next) * self.rate) + 1)
        if self.rng.random() < self.drop:
            return
        noise = np.deg2rad(self.rot_noise_deg) * self.rng.standard_normal(3)
        angle = np.linalg.norm(noise)
        q = quat if angle == 0 else np.asarray(quat_mul(axis_angle(noise / angle, angle), quat))
        self._queue.append((t, p + self.pos_noise * self.rng.standard_normal(3), q))

    def latest(self, t):
        """The newest frame delivered by time ``t`` (``(t_capture, p, quat)``), or None."""
        ready = [f for f in self._queue if f[0] + self.latency <= t + 1e-9]
        if not ready:
            return None
        self._queue = [f for f in self._queue if f[0] + self.latency > t + 1e-9]
        return ready[-1]


def mismatched(scene: Scene, friction=1.0, mass=1.0, inertia=1.0, com=(0.0, 0.0, 0.0)) -> Scene:
    """``scene`` with its friction, the object's mass and its inertia scaled by these factors and
    its centre of mass moved by ``com`` (3,) (m, in the mesh's frame): a plant for the controller
    that keeps the nominal model (``Scene.with_physics``)."""
    return scene.with_physics(friction=friction * scene.friction, mass=mass * scene.mass,
                        inertia=inertia * np.asarray(scene.inertia), com=np.asarray(com, float) + scene.com)


class BehindCamera:
    """The controller as a :func:`cfjax.loop.run` policy (one plant): at step k (time k times the
    period) it sees the plant's joint readings and the camera's latest pose. ``refused`` counts
    its zero commands, ``plan_ms`` the planning times of the others. A ``recorder``
    (:class:`cfjax.logs.Recorder`) gets each observation and command. ``com`` (3,): where the
    plant's body frame is in the object's mesh frame (``Scene.com`` of the plant's scene): the
    camera sees the mesh, as a real one does."""

    def __init__(self, controller: Controller, camera: Camera, start: int = 0, recorder=None, com=(0.0, 0.0, 0.0)):
        self.controller, self.camera, self.start, self.recorder = controller, camera, start, recorder
        self.refused, self.plan_ms, self.com = 0, [], np.asarray(com, float)

    def __call__(self, k, qpos, qvel):
        t = (self.start + k) * self.controller.period
        quat = qpos[0, -4:]
        self.camera.capture(t, qpos[0, -7:-4] - np.asarray(quat_to_mat(quat)) @ self.com, quat)
        obs = Observation(t=t, q=qpos[0, :-7], dq=qvel[0, :-6], pose=self.camera.latest(t))
        cmd = self.controller(obs)
        if self.recorder is not None:
            self.recorder.add(obs, cmd.u)
        self.refused += not cmd.ok
        if cmd.ok:
            self.plan_ms.append(cmd.plan_ms)
        return cmd.u[None]


def run_trial(scene: Scene, controller: Controller, camera: Camera, target, seed=0, steps=500, plant_scene=None,
              recorder=None) -> dict:
    """One trial of the paper's protocol with the controller behind ``camera``; the success
    bookkeeping sees the true state. ``plant_scene`` (default ``scene``) may differ from the model
    (``mismatched``); where its centre of mass moved, the camera still sees the mesh's frame, and
    the bookkeeping measures the plant's body (at its centre of mass) against the target's
    reference moved there. A ``recorder`` (:class:`cfjax.logs.Recorder`) logs the trial with the
    plant's external torques."""
    plant_scene = plant_scene or scene
    plant = Plant(plant_scene)
    plant.reset(plant_scene.start_qpos(seed))
    controller.reset(target, seed)
    camera.reset(seed)
    policy = BehindCamera(controller, camera, recorder=recorder, com=plant_scene.com)
    task = controller.task  # its reference is of the model's body frame: moved to the plant's
    task = task.replace(p_ref=task.p_ref + quat_to_mat(task.quat_ref) @ jnp.asarray(plant_scene.com - controller.scene.com))
    hooks = () if recorder is None else (lambda plants: recorder.add_torque(plants[0].external_torque),)
    r = loop.run(scene, [plant], policy, loop.stack([task]), steps, hooks)
    return r.outcomes[0] | {"plan_ms": policy.plan_ms, "zero_commands": policy.refused}


def random_pose_on_tray(scene: Scene, rng, offset=0.04):
    """The object's position (3,) and quaternion (4,) upright at a random yaw and within
    ``offset`` (m) of the centre."""
    p = scene.p_ref + np.r_[rng.uniform(-offset, offset, 2), 0.0]
    quat = np.asarray(quat_mul(axis_angle([0, 0, 1.0], rng.uniform(-np.pi, np.pi)), scene.q_up))
    return p, quat


def push(qvel, rng) -> np.ndarray:
    """``qvel`` (n + 6,) with the object pushed: 0.2–0.4 m/s in a random direction in the plane and
    up to ±4 rad/s of yaw added."""
    qvel = np.array(qvel, float)
    a = rng.uniform(0, 2 * np.pi)
    qvel[-6:-4] += rng.uniform(0.2, 0.4) * np.array([np.cos(a), np.sin(a)])
    qvel[-1] += rng.uniform(-4.0, 4.0)
    return qvel


def perturbation_run(scene: Scene, controller: Controller, camera: Camera, kind="knock", duration=180.0,
                     every=6.0, seed=0, target=None, progress=None) -> dict:
    """A long run in which, every ``every`` seconds, the object is knocked into a random pose on
    the tray (``kind="knock"``) or pushed by a random impulse (``"push"``: 0.2–0.4 m/s in the plane
    and up to ±4 rad/s of yaw). A perturbation is recovered when the paper's criterion then holds
    for 15 steps before the next one. An object that fell off is put back at the next
    perturbation with the arm reset to its start at rest, as a person restarting the setup would:
    otherwise the arm, still chasing the lost object, would meet it with a tilted, moving tray.

    Returns the to-goal cost per step, the times of the perturbations and, per perturbation,
    whether and how fast (s) it was recovered.
    """
    rng = np.random.default_rng(seed)
    plant = Plant(scene)
    plant.reset(scene.initial_qpos())
    controller.reset(target, seed)
    camera.reset(seed)
    h, n = controller.period, round(duration / controller.period)
    per = round(every / h)
    task, costs, events, lost = loop.stack([controller.task]), [], [], False
    hooks = [lambda plants: progress(1)] if progress else []
    for start in range(0, n, per):
        qpos, qvel = plant.qpos, plant.qvel
        if lost:  # restart the setup
            qpos, qvel = scene.initial_qpos(), np.zeros_like(qvel)
        if kind == "knock" or lost:
            qpos[-7:-4], qpos[-4:] = random_pose_on_tray(scene, rng)
            qvel[-6:] = 0.0
        if kind == "push" and not lost:
            qvel = push(qvel, rng)
        plant.reset(qpos, qvel)
        r = loop.run(scene, [plant], BehindCamera(controller, camera, start), task, min(per, n - start), hooks, until_done=False)
        costs.append(r.cost[:, 0])
        o = r.outcomes[0]
        lost = "fell" in o["reason"] or "non-finite" in o["reason"]
        events.append({"recovered": bool(o["success"]), "recover_s": o["steps"] * h if o["success"] else None,
                       "reason": o["reason"], "t": len(events) * every})
    return {"cost": np.concatenate(costs), "h": h, "every": every, "kind": kind, "events": events}
