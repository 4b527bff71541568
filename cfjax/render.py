"""Offscreen rendering of a trial as an animated GIF (MuJoCo's renderer).

Rendering needs an OpenGL backend: ``MUJOCO_GL=egl`` on a GPU machine, ``MUJOCO_GL=osmesa`` on a
CPU (Debian's ``libosmesa6``), or a display. Without one MuJoCo aborts the process rather than
raising, so check :func:`available` first.
"""

import os

UNAVAILABLE = ("rendering needs an OpenGL backend and this machine has no display: set MUJOCO_GL=egl (GPU) "
               "or MUJOCO_GL=osmesa (CPU, with Debian's libosmesa6)")


def available() -> bool:
    """Whether an offscreen (or on-screen) OpenGL backend is configured."""
    return os.environ.get("MUJOCO_GL") in ("egl", "osmesa") or bool(os.environ.get("DISPLAY"))


class Recorder:
    """Offscreen frames of a trial (every ``every``-th control step), saved as an animated GIF.

    Pass it as a hook to :func:`cfjax.loop.run_trial` (it renders the first plant); then :meth:`save`.
    """

    def __init__(self, scene, every=3):
        import mujoco

        self.renderer = mujoco.Renderer(scene.plant, 360, 480)
        self.camera = mujoco.MjvCamera()  # looking at the tray from the front, above
        self.camera.lookat[:] = scene.p_ref
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 0.75, -60.0, -35.0
        self.every, self.k, self.frames = every, 0, []

    def __call__(self, plants):
        if self.k % self.every == 0:
            self.renderer.update_scene(plants[0].data, camera=self.camera)
            self.frames.append(self.renderer.render().copy())
        self.k += 1

    def save(self, path):
        from PIL import Image

        imgs = [Image.fromarray(f) for f in self.frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=60, loop=0)
        print(f"wrote {path} ({len(imgs)} frames)")
