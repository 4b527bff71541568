"""How still the CF model holds an object resting on the level tray: what its contacts get wrong.

    python benchmarks/at_rest.py [--steps 100] [--scaling rowsum] [--json PATH]

Each object (the paper's three and the generated shapes of ``untuned.py``) starts at rest upright
at the tray's centre, the arm held at ``q_ref``; the CF model steps it ``--steps`` control periods
(2 s by default) with its contacts queried from MuJoCo at every step (``cfjax.loop.simulate_model``).
A faithful model leaves it where it is: the table gives how far it moved, horizontally and
vertically (mm, at the end and the largest), and its largest speed after the first 10 steps.
``--scaling`` picks how the model's contact gains are built (``cfjax.model.SCALINGS``).
"""

import argparse
import tempfile
from pathlib import Path

import common
import jax.numpy as jnp
import numpy as np
from untuned import SHAPES, write_stl

from cfjax.loops import loop
from cfjax.core import model, report
from cfjax.sim.scene import build_scene


def drift(scene, steps: int, scaling: str) -> dict:
    """The object's motion (m, m/s) over ``steps`` periods of the CF model from rest at p_ref."""
    x = model.State.from_mujoco(jnp.asarray(scene.initial_qpos()), jnp.zeros(13))
    params = model.Params.of(scene, scaling=scaling)
    traj = loop.simulate_model(scene, params, model.Body.of(scene), x, loop.hold_arm(scene), steps)
    d = np.asarray(traj.q_o[:, :3]) - scene.p_ref
    speed = np.linalg.norm(np.asarray(traj.v_o[:, :3]), axis=1)
    return {"final_xy_m": float(np.linalg.norm(d[-1, :2])), "final_z_m": float(d[-1, 2]),
            "max_xy_m": float(np.linalg.norm(d[:, :2], axis=1).max()), "max_z_m": float(np.abs(d[:, 2]).max()),
            "max_speed_after_10_m_s": float(speed[10:].max())}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--scaling", default=model.Params.scaling, choices=model.SCALINGS)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    folder = Path(tempfile.mkdtemp(prefix="cfjax-shapes-"))
    scenes = {name: build_scene(name) for name in ("cube", "duck", "teapot")}
    scenes |= {n: build_scene(str(write_stl(folder / f"{n}.stl", v)), mass=m) for n, (v, m) in SHAPES.items()}
    rows = {name: drift(s, args.steps, args.scaling) for name, s in scenes.items()}
    mm = lambda v: f"{1000 * v:.1f}"
    print(report.table(["object", "xy at the end mm", "z at the end mm", "largest xy mm", "largest |z| mm", "largest speed m/s"],
                       [(n, mm(r["final_xy_m"]), mm(r["final_z_m"]), mm(r["max_xy_m"]), mm(r["max_z_m"]),
                         f"{r['max_speed_after_10_m_s']:.3f}") for n, r in rows.items()]))
    if args.json:
        report.write_json(args.json, {"machine": info, "steps": args.steps, "scaling": args.scaling, "objects": rows})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
