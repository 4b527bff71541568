"""What a controller call costs beyond its plan, part by part, in a closed loop behind a camera.

    python benchmarks/controller_overhead.py [--preset sliding] [--steps 300] [--predictor mujoco] [--json PATH]

The cube slides to z+90 under ``cfjax.controller.Controller`` behind a 40 Hz camera with 30 ms
of latency (``cfjax.robustness``), the plant restarted from each seed's start when the trial
ends. Each call is timed whole and in its parts: the plan (``MPC.plan_fn`` as the controller compiled
it, the assembly of the contacts fused in), the contact query (MuJoCo's part, on the host) and the
observer (each waited for); the rest (checks, the tray's kinematics, conversions) is what remains. Medians with [p10, p90] over the calls after the first, in ms.
"""

import argparse
import time

import common
import jax
import numpy as np

from cfjax.core import report
from cfjax.loops.controller import Controller, Observation
from cfjax.loops.observer import PREDICTORS
from cfjax.sim.plant import Plant
from cfjax.tasks.reorient import PRESETS
from cfjax.loops.robustness import Camera
from cfjax.sim.scene import build_scene


class Timed:
    """``fn`` with the wall time (ms) of each call, its result waited for, in ``ms``."""

    def __init__(self, fn):
        self.fn, self.ms = fn, []

    def __call__(self, *args):
        t0 = time.perf_counter()
        out = jax.block_until_ready(self.fn(*args))
        self.ms.append(1000 * (time.perf_counter() - t0))
        return out

    def __getattr__(self, name):  # the observer's estimate, pose clock, ...
        return getattr(self.fn, name)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="sliding", help=" | ".join(PRESETS))
    ap.add_argument("--predictor", default="mujoco", help=" | ".join(PREDICTORS))
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()

    scene = build_scene("cube")
    ctrl = Controller(scene, "z+90", preset=args.preset, predictor=args.predictor)
    plan, query, observer = Timed(ctrl._plan), Timed(ctrl._query.frames), Timed(ctrl.observer)
    ctrl._plan, ctrl._query.frames, ctrl.observer = plan, query, observer  # the controller calls these
    camera, plant = Camera(latency=0.03), Plant(scene)
    calls = {"call": [], "plan": [], "contact query": [], "observer": []}  # per call that planned
    timed = {"plan": plan, "contact query": query, "observer": observer}
    seed, k = 0, 0
    for step in range(args.steps):
        if k == 0:
            plant.reset(scene.start_qpos(seed))
            ctrl.reset("z+90", seed)
            camera.reset(seed)
        t = k * scene.period
        camera.capture(t, plant.qpos[7:10], plant.qpos[10:14])
        obs = Observation(t=t, q=plant.qpos[:7], dq=plant.qvel[:7], pose=camera.latest(t))
        before = {p: len(f.ms) for p, f in timed.items()}
        t0 = time.perf_counter()
        cmd = ctrl(obs)
        ms = 1000 * (time.perf_counter() - t0)
        if len(plan.ms) > before["plan"]:
            calls["call"].append(ms)
            for p, f in timed.items():
                calls[p].append(sum(f.ms[before[p]:]))
        plant.step(cmd.u)
        k = 0 if k == 149 else k + 1  # a fresh trial every 3 s
        seed += k == 0
    c = {p: np.asarray(v[1:]) for p, v in calls.items()}  # the first call after warm-up aside
    rest = c["call"] - c["plan"] - c["contact query"] - c["observer"]
    out = {"machine": info, "preset": args.preset, "predictor": args.predictor, "calls": len(c["call"]),
           "call_ms": report.spread(c["call"]), "beyond_plan_ms": report.spread(c["call"] - c["plan"]),
           "parts_ms": {p: report.spread(c[p]) for p in timed} | {"rest": report.spread(rest)}}
    if args.json:
        report.write_json(args.json, out)

    fmt = lambda s: f"{s['median']:.3f} [{s['p10']:.3f}, {s['p90']:.3f}]"
    print(f"{args.preset} preset, {args.predictor} predictor: {out['calls']} calls that planned")
    print(report.table(["part", "ms: median [p10, p90]"],
                       [("the whole call", fmt(out["call_ms"])), ("the call beyond its plan", fmt(out["beyond_plan_ms"]))]
                       + [(p, fmt(s)) for p, s in out["parts_ms"].items()]))


if __name__ == "__main__":
    main()
