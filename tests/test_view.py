"""The live viewer under a virtual X display (Xvfb), when Debian's xvfb is installed."""

import os
import shutil
import subprocess

import numpy as np
import pytest

from cfjax.faces import cli

GREEN = lambda img: (img[..., 1] > 150) & (img[..., 0] < 90) & (img[..., 2] < 90)  # the predicted path
MAGENTA = lambda img: (img[..., 0] > img[..., 1] + 40) & (img[..., 2] > img[..., 1] + 40)  # the ghost's tint


@pytest.fixture(scope="module")
def display():
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (Debian: apt-get install xvfb)")
    # -displayfd: Xvfb picks a free display and writes its number once it accepts connections
    server = subprocess.Popen(["Xvfb", "-displayfd", "1", "-screen", "0", "1280x720x24"], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    number = server.stdout.readline().strip()
    yield f":{number}"
    server.terminate()
    server.wait()


#: One run of the viewer in a child process, so that its X connection ends with it (Xlib exits a
#: process whose display goes away). The run is a few steps of a 45° yaw, so that the cube has
#: barely begun to turn when the screenshot is taken and the ghost's corners stand out of it
#: however fast this machine runs; in a longer run the cube covers its ghost by an amount that
#: depends on the machine's speed.
STEPS, KNOCK = 6, 3
SESSION = f"""
import json, sys
from cfjax.faces import view
from cfjax.sim.scene import build_scene
keys = {{int(k): v for k, v in json.loads(sys.argv[2]).items()}}
stats = view.view(build_scene("cube"), ["0.9238795,0,0,0.3826834"], preset="sliding", steps={STEPS}, screenshot=sys.argv[1], keys=keys)
print(json.dumps({{"steps": stats.steps, "knocks": stats.knocks, "sim_s": stats.sim_s, "rtf": stats.realtime_factor,
                  "reason": stats.reason}}))
"""


def test_the_viewer_runs_the_loop_draws_the_ghost_and_the_path_and_takes_a_knock(display, tmp_path):
    import json
    import sys

    from PIL import Image

    env = os.environ | {"DISPLAY": display, "MUJOCO_GL": "glfw"}
    shots = {}
    for name, keys in (("drawn", {KNOCK: ord("K")}), ("hidden", {0: ord("G"), 1: ord("O"), KNOCK: ord("K")})):
        shots[name] = tmp_path / f"{name}.png"
        out = subprocess.run([sys.executable, "-c", SESSION, str(shots[name]), json.dumps(keys)], env=env,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        stats = json.loads(out.stdout.strip().splitlines()[-1])
        assert (stats["steps"], stats["knocks"], stats["reason"]) == (STEPS, 1, "")  # planning on after the knock
        assert stats["sim_s"] >= STEPS * 0.02 - 1e-9 and stats["rtf"] > 0
    drawn, hidden = (np.asarray(Image.open(shots[k]).convert("RGB")).astype(int) for k in ("drawn", "hidden"))
    assert GREEN(drawn).sum() > 20 and MAGENTA(drawn).sum() > 100  # the ghost shows where it stands out of the cube
    assert GREEN(hidden).sum() < 5 and MAGENTA(hidden).sum() < 50  # toggled off: neither is drawn


def test_without_a_display_the_viewer_says_what_to_do(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert cli.main(["view"]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and "xvfb-run" in err and "--video" in err and "Traceback" not in err
