"""Offscreen rendering of a trial as an animated GIF (MuJoCo's renderer).

Rendering needs an OpenGL backend: ``MUJOCO_GL=egl`` on a GPU machine, ``MUJOCO_GL=osmesa`` on a
CPU (Debian's ``libosmesa6``), or a display. Without a working one MuJoCo may abort the process
rather than raise, so :func:`problem` tries it in a subprocess first.
"""

import functools
import os
import subprocess
import sys

#: The values of ``MUJOCO_GL`` that MuJoCo knows.
GL_BACKENDS = ("egl", "osmesa", "glfw")
UNAVAILABLE = ("rendering needs an OpenGL backend and this machine has no display: set MUJOCO_GL=egl (GPU) "
               "or MUJOCO_GL=osmesa (CPU, with Debian's libosmesa6)")
_PROBE = "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8)"


def problem() -> str | None:
    """Why offscreen rendering cannot work here (``MUJOCO_GL`` unset without a display, an
    unknown value, or a backend whose OpenGL context MuJoCo cannot create), or None."""
    return _problem(os.environ.get("MUJOCO_GL"), os.environ.get("DISPLAY"))


@functools.lru_cache
def _problem(gl, display) -> str | None:
    if gl is None and not display:
        return UNAVAILABLE
    if gl is not None and gl not in GL_BACKENDS:
        return f"MUJOCO_GL={gl!r} is not a backend MuJoCo knows; accepted: {', '.join(GL_BACKENDS)}"
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return f"MuJoCo's renderer did not start within 120 s (MUJOCO_GL={gl})"
    if res.returncode != 0:
        why = (res.stderr.strip().splitlines() or ["it exited with " + str(res.returncode)])[-1]
        hint = {"osmesa": "install Debian's libosmesa6", "egl": "EGL needs a GPU driver"}.get(gl, "check the display")
        return f"MuJoCo could not create an OpenGL context with MUJOCO_GL={gl} ({why}); {hint}"
    return None


def available() -> bool:
    """Whether offscreen (or on-screen) rendering works here (see :func:`problem`)."""
    return problem() is None


class Recorder:
    """Offscreen frames of a trial (every ``every``-th control step), saved as an animated GIF.

    Pass it as a hook to :func:`cfjax.loop.run_trial` (it renders the first plant); then :meth:`save`.
    """

    def __init__(self, scene, every=3):
        import mujoco

        self.renderer = mujoco.Renderer(scene.plant, 360, 480)
        self.camera = mujoco.MjvCamera()  # looking at the object's start from the front, above
        self.camera.lookat[:] = scene.p_ref
        self.camera.distance, self.camera.azimuth, self.camera.elevation = scene.view_distance, -60.0, -35.0
        self.every, self.k, self.frames = every, 0, []

    def __call__(self, plants):
        if self.k % self.every == 0:
            self.renderer.update_scene(plants[0].data, camera=self.camera)
            self.frames.append(self.renderer.render().copy())
        self.k += 1

    def save(self, path):
        """Write the frames as an animated GIF at ``path``; returns ``path``."""
        from PIL import Image

        imgs = [Image.fromarray(f) for f in self.frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=60, loop=0)
        print(f"wrote {path} ({len(imgs)} frames)")
        return path


def show(path):
    """Show the image or GIF at ``path`` in a notebook (IPython's display), or say where it is."""
    try:
        from IPython.display import Image, display
    except ImportError:
        print(f"wrote {path}")
        return
    display(Image(filename=str(path)))


def pose_sheet(scene, poses, quats, path, size=(240, 240)):
    """Save one picture per resting pose, side by side: the object resting at each orientation of
    ``quats`` (4,) on the tray at its start, labelled with the pose's index in ``poses``."""
    import mujoco
    import numpy as np
    from PIL import Image, ImageDraw

    renderer = mujoco.Renderer(scene.plant, size[1], size[0])
    camera = mujoco.MjvCamera()
    camera.lookat[:] = scene.p_ref
    camera.distance, camera.azimuth, camera.elevation = 0.45, -60.0, -30.0
    data = mujoco.MjData(scene.plant)
    tiles = []
    for i, (pose, q) in enumerate(zip(poses, quats)):
        p = np.r_[scene.p_ref[:2], scene.tray_top + pose.height]
        data.qpos[:] = scene.initial_qpos(p=p, quat=np.asarray(q, float))
        mujoco.mj_forward(scene.plant, data)
        renderer.update_scene(data, camera=camera)
        tile = Image.fromarray(renderer.render().copy())
        ImageDraw.Draw(tile).text((8, 8), f"face {i}", fill=(255, 255, 255))
        tiles.append(tile)
    sheet = Image.new("RGB", (size[0] * len(tiles), size[1]))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, (i * size[0], 0))
    sheet.save(path)
    print(f"wrote {path} ({len(tiles)} poses)")
