"""Watch the controller live: MuJoCo's interactive viewer (passive mode) runs the closed loop in
real time, with the target, the plan's prediction and the contacts drawn.

The plant steps at wall-clock speed and the controller plans as it would on a robot: the plant
keeps the previous command while a plan is computed, and the new one takes effect once the plan is
done (its measured time, rounded up to plant steps). A plan longer than a control period is late;
the overlay counts them. Keys (besides the viewer's own, e.g. C and F for contact points and
forces, on from the start):

    K  knock the object (a random push and spin)     N  the next target
    R  reset                                          G  the target's ghost on / off
    Space  pause / go on                              O  the predicted object path on / off

From Python: ``view(scene)``; from the shell: ``cfjax view --object cube --target x180``.
"""

import copy
import dataclasses
import math
import os
import threading
import time

import numpy as np

from cfjax.core import checks, resting
from cfjax.loops import robustness
from cfjax.tasks import reorient
from cfjax.loops.controller import Controller, Observation
from cfjax.sim.plant import Plant
from cfjax.core.rotations import quat_angle
from cfjax.sim.scene import Scene
from cfjax.tasks.reorient import STRICT_DEG, STRICT_POS

#: The keys (GLFW codes) and what they do.
KEYS = {ord("K"): "knock", ord("N"): "next target", ord("R"): "reset", ord(" "): "pause", ord("G"): "ghost", ord("O"): "path"}
#: Colours (r, g, b, a) of the drawings.
GHOST_RGBA = (1.0, 0.0, 1.0, 0.35)
PATH_RGBA = (0.0, 1.0, 0.0, 1.0)
PATH_RADIUS = 0.006  # m; the path is drawn this far above the object's top (its centre's path, raised)
#: The viewer's contact drawings, scaled down to an object on a tray (widths relative to the model's size).
CONTACT_SCALE = {"contactwidth": 0.03, "contactheight": 0.005, "forcewidth": 0.01}


def display_problem() -> str | None:
    """Why an interactive viewer cannot open here, or None."""
    if os.environ.get("MUJOCO_GL", "glfw") != "glfw":
        return f"the viewer needs MUJOCO_GL=glfw (or unset), not {os.environ['MUJOCO_GL']!r}"
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        return ("no display (DISPLAY is not set): run it on a desktop, under a virtual display (xvfb-run cfjax view ...), "
                "or render offscreen instead: cfjax run --video trial.gif")
    return None


@dataclasses.dataclass
class Stats:
    """What one run of the viewer measured: control steps, why the last command stopped the arm
    ("" if it did not), simulated and wall seconds, late plans, knocks, and the plan times (ms)."""

    steps: int = 0
    reason: str = ""
    sim_s: float = 0.0
    wall_s: float = 0.0
    late: int = 0
    knocks: int = 0
    plan_ms: list = dataclasses.field(default_factory=list)

    @property
    def realtime_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")

    def summary(self) -> str:
        ms = f"{np.median(self.plan_ms):.1f} ms median plan" if self.plan_ms else "no plan"
        end = f"; the arm stopped at the end: {self.reason}" if self.reason else ""
        return (f"{self.steps} control steps, {self.sim_s:.1f} s simulated in {self.wall_s:.1f} s: real-time factor "
                f"{self.realtime_factor:.2f}; {self.late} late plan(s); {self.knocks} knock(s); {ms}{end}")


class Live:
    """The closed loop the viewer shows, one control period at a time (no window of its own).

    ``controller`` plans for ``scene``; ``targets`` are cycled by :meth:`next_target`.
    """

    def __init__(self, scene: Scene, controller: Controller, targets, seed: int = 0):
        self.scene, self.controller, self.targets = scene, controller, list(targets)
        self.rng = np.random.default_rng(seed)
        self.plant, self.stats = Plant(scene), Stats()
        self.show = {"ghost": True, "path": True}
        self.paused, self.target_index, self.path = False, 0, np.zeros((0, 3))
        self.radius = float(np.max(np.linalg.norm(scene.vertices, axis=1)))  # m, about the centre of mass
        self.reset()

    def reset(self):
        """Object and arm back to the start, the controller afresh, on the current target."""
        self.plant.reset(self.scene.start_qpos(int(self.rng.integers(1 << 16))))
        self.controller.reset(self.targets[self.target_index])
        self.t, self.u, self.last = 0.0, np.zeros(self.scene.robot.n), None

    def key(self, code: int):
        """Act on a key (:data:`KEYS`); other keys are the viewer's."""
        what = KEYS.get(code)
        if what == "knock":
            self.plant.reset(self.plant.qpos, robustness.push(self.plant.qvel, self.rng))
            self.stats.knocks += 1
        elif what == "next target":
            self.target_index = (self.target_index + 1) % len(self.targets)
            self.controller.reset(self.targets[self.target_index])
        elif what == "reset":
            self.reset()
        elif what == "pause":
            self.paused = not self.paused
        elif what in self.show:
            self.show[what] = not self.show[what]

    def step(self):
        """One control period: observe, plan, and step the plant, the previous command holding
        while the plan is computed. Returns the seconds simulated."""
        qpos, qvel = self.plant.qpos, self.plant.qvel
        t0 = time.perf_counter()
        cmd = self.controller(Observation(t=self.t, q=qpos[:-7], dq=qvel[:-6], pose=(self.t, qpos[-7:-4], qpos[-4:])))
        plan_s = time.perf_counter() - t0
        dt, period = self.scene.plant.opt.timestep, self.scene.period
        held = math.ceil(plan_s / dt)
        steps = max(1, round(period / dt)) * max(1, math.ceil(held * dt / period - 1e-9))
        if held * dt > period + 1e-9:
            self.stats.late += 1
        self.plant.step(self.u, held * dt)
        if steps > held:
            self.plant.step(cmd.u, (steps - held) * dt)
        self.u, self.last, self.stats.reason = cmd.u, cmd, cmd.reason
        self.stats.plan_ms.append(1000 * plan_s)
        predicted = self.controller.prediction() if cmd.ok else None
        self.path = np.zeros((0, 3)) if predicted is None else np.asarray(predicted.q_o[:, :3])
        simulated = steps * dt
        self.t += simulated
        self.stats.steps += 1
        self.stats.sim_s += simulated
        return simulated


    def texts(self) -> tuple[str, str]:
        """The overlay's two columns: labels and values."""
        task, x = self.controller.task, self.plant.state()
        c_pos = float(task.to_goal(x)[0])
        deg = float(np.degrees(quat_angle(x.q_o[3:], task.quat_ref)))
        cmd, target = self.last, self.targets[self.target_index]
        state = "paused" if self.paused else "stopped: " + cmd.reason if cmd is not None and not cmd.ok else "running"
        ok = c_pos <= STRICT_POS and deg <= STRICT_DEG
        labels = "target\nto goal\nplan\nlate plans\nstate"
        plan = f"{cmd.plan_ms:.1f} ms, predicted cost {cmd.cost:.3g}" if cmd is not None and cmd.ok else "-"
        values = (f"{target} ({reorient.move(self.scene, target)})\n{100 * c_pos:.1f} cm, {deg:.0f} deg{' (reached)' if ok else ''}\n"
                  f"{plan}\n{self.stats.late}\n{state}")
        return labels, values

    def draw(self, scn):
        """Put the ghost and the predicted path into ``scn`` (an ``mjvScene``'s user geoms)."""
        import mujoco

        scn.ngeom = 0
        m, task = self.scene.plant, self.controller.task
        if self.show["ghost"]:
            g = _object_geom(m)
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, np.asarray(task.quat_ref, float))
            geom = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(geom, int(m.geom_type[g]), m.geom_size[g], np.asarray(task.p_ref, float), mat, np.array(GHOST_RGBA))
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                geom.dataid = 2 * int(m.geom_dataid[g])
            scn.ngeom += 1
        if self.show["path"]:
            lift = np.r_[0.0, 0.0, self.radius + PATH_RADIUS]  # above the object, where it can be seen
            for p in self.path[: scn.maxgeom - scn.ngeom] + lift:
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([PATH_RADIUS, 0, 0]),
                                    p.astype(float), np.eye(3).ravel(), np.array(PATH_RGBA))
                scn.ngeom += 1


def _object_geom(m) -> int:
    """The id of the object's (first) geom: the one on the free body."""
    body = int(m.jnt_bodyid[[j for j in range(m.njnt) if m.jnt_type[j] == 0][0]])
    return int(np.flatnonzero(m.geom_bodyid == body)[0])


def view(scene: Scene, targets=None, preset: str = reorient.PRESETS[0], steps: int | None = None,
         screenshot: str | None = None, keys=None, seed: int = 0, controller: Controller | None = None,
         fitted=None, plan_device: str = "auto") -> Stats:
    """Open MuJoCo's viewer on ``scene`` and run the controller in it until the window closes (or
    after ``steps`` control steps). ``targets``: the targets the N key cycles through (default: every
    resting pose of the object at yaw 0, then z+90); ``keys``: {control step: key code} pressed
    by the program (as if typed); ``screenshot``: a PNG of the window saved at the end;
    ``controller``: one built already for ``scene`` (default: one of ``preset``, its model
    ``fitted`` as the Controller's, planning on ``plan_device``). Returns the run's :class:`Stats` (printed too)."""
    problem = display_problem()
    if problem:
        raise checks.InvalidInput(f"cfjax view: {problem}")
    if steps is not None and steps <= 0:
        raise checks.InvalidInput(f"steps must be > 0, got {steps}")
    if screenshot:
        checks.writable("screenshot", screenshot, (".png",))
    if targets is None:
        poses = resting.resting_poses(scene.vertices)
        targets = ["z+90"] + resting.targets(poses, scene.q_up, yaws_deg=(0.0,))[1:]
    controller = controller or Controller(scene, targets[0], preset=preset, seed=seed, fitted=fitted, plan_device=plan_device)
    for t in targets:  # each one the controller's preset reaches, and each planner compiled, before the window opens
        controller.reset(t)
    return _show(Live(scene, controller, targets, seed), steps, screenshot, dict(keys or {}))


def _show(live: Live, steps, screenshot, keys) -> Stats:
    import mujoco
    import mujoco.viewer

    m = copy.copy(live.scene.plant)  # the viewer's own: its drawing scales change, not the plant's
    for k, value in CONTACT_SCALE.items():
        setattr(m.vis.scale, k, value)
    before = set(threading.enumerate())
    with mujoco.viewer.launch_passive(m, live.plant.data, key_callback=live.key, show_left_ui=False, show_right_ui=False) as v:
        v.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True
        v.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = True
        v.cam.lookat[:], v.cam.distance, v.cam.azimuth, v.cam.elevation = live.scene.p_ref, 0.7, -60.0, -30.0
        start = time.perf_counter()
        while v.is_running() and (steps is None or live.stats.steps < steps):
            if live.stats.steps in keys:
                live.key(keys.pop(live.stats.steps))
            if live.paused:
                time.sleep(live.scene.period)
            else:
                with v.lock():
                    live.step()
                ahead = live.stats.sim_s - (time.perf_counter() - start)
                if ahead > 0:
                    time.sleep(ahead)  # wall-clock pace
            with v.lock():
                live.draw(v.user_scn)
            v.set_texts((None, None, *live.texts()))
            v.sync()
        live.stats.wall_s = time.perf_counter() - start
        if screenshot:
            time.sleep(0.2)  # let the last frame reach the screen
            _grab(screenshot)
    for t in set(threading.enumerate()) - before:  # the viewer's render thread: let it finish before GLFW ends
        t.join(timeout=10.0)
    print(live.stats.summary())
    return live.stats


def _grab(path):
    """Save the display's screen (where the viewer's window is) as a PNG."""
    from PIL import ImageGrab

    img = ImageGrab.grab(xdisplay=os.environ.get("DISPLAY"))
    img.crop(img.getbbox()).save(path)  # the window, not the empty screen around it
    print(f"wrote {path}")
