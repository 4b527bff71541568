"""The controller in a simulated real loop: noisy, late 40 Hz poses; knocks and pushes; model mismatch.

    python benchmarks/perturbations.py [--trials 10] [--duration 180] [--parts perception,perturbation,mismatch]
                                    [--predictor mujoco|cf] [--out DIR]

Every trial drives :class:`cfjax.controller.Controller` (sliding, 50 Hz) from a simulated camera
(:class:`cfjax.robustness.Camera`, 40 Hz) against the MuJoCo plant; success is the paper's
criterion on the true state (strict beside it). ``--predictor`` picks the model that steps the
controller's estimate between poses (MuJoCo's physics or the CF model).

* perception: cube and duck, the three sliding targets, with pose noise (position std per axis,
  rotation std per axis) 0, 2 mm / 1°, 5 mm / 3°, and 25 ms latency.
* perturbation: one long run each (``--duration`` s of simulated time, the cube, target z+90):
  every 6 s the object is knocked into a random pose on the tray (random yaw, within 4 cm of the
  centre), or, in a second run, pushed (0.2–0.4 m/s in the plane, up to ±4 rad/s of yaw). Reports
  the fraction recovered (the criterion met before the next perturbation) and the time to recover,
  and plots the to-goal cost over the run (the paper's Fig. 4).
* mismatch: cube sliding when the plant's friction, mass or inertia is 0.7× or 1.3× the model's.
"""

import argparse
import time
from pathlib import Path

import common
import numpy as np
from tqdm import tqdm

from cfjax.core import report
from cfjax.tasks import reorient
from cfjax.loops.controller import Controller
from cfjax.loops.robustness import Camera, mismatched, perturbation_run, run_trial
from cfjax.sim.scene import build_scene

PERCEPTION = (("none", 0.0, 0.0, 0.0), ("2 mm / 1°", 0.002, 1.0, 0.0), ("5 mm / 3°", 0.005, 3.0, 0.0),
              ("25 ms latency", 0.0, 0.0, 0.025), ("2 mm / 1° + 25 ms", 0.002, 1.0, 0.025))
MISMATCH = (("nominal", {}), ("friction 0.7x", {"friction": 0.7}), ("friction 1.3x", {"friction": 1.3}),
            ("mass 0.7x", {"mass": 0.7}), ("mass 1.3x", {"mass": 1.3}),
            ("inertia 0.7x", {"inertia": 0.7}), ("inertia 1.3x", {"inertia": 1.3}))


def trials(scene, ctrl, camera, n, steps, plant_scene=None, bar=None, first_seed=0):
    outs = []
    for target in reorient.PROTOCOL_TARGETS["sliding"]:
        for seed in range(first_seed, first_seed + n):
            outs.append(run_trial(scene, ctrl, camera, target, seed, steps, plant_scene=plant_scene))
            if bar:
                bar.update(1)
    ms = np.concatenate([o["plan_ms"][1:] for o in outs])
    return {"trials": len(outs), "success_rate": float(np.mean([o["success"] for o in outs])),
            "success_rate_strict": float(np.mean([o["success_strict"] for o in outs])),
            "plan_ms": report.spread(ms), "outcomes": [{k: v for k, v in o.items() if k != "plan_ms"} for o in outs]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=10, help="trials per target and condition")
    ap.add_argument("--seed", type=int, default=100, help="first seed of each target's trials (settings were tuned on 0-19)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--duration", type=float, default=180.0, help="simulated seconds of each perturbation run")
    ap.add_argument("--parts", default="perception,perturbation,mismatch")
    ap.add_argument("--objects", default="cube,duck", help="objects of the perception part")
    ap.add_argument("--predictor", default="mujoco", help="mujoco | cf: the controller's observer model")
    ap.add_argument("--out", default="benchmarks/out/robustness")
    args = ap.parse_args()
    info = common.header()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    parts, js = args.parts.split(","), {"machine": info}
    scenes = {o: build_scene(o) for o in args.objects.split(",")} | {"cube": build_scene("cube")}
    ctrls = {o: Controller(s, preset="sliding", predictor=args.predictor) for o, s in scenes.items()}
    js["predictor"] = args.predictor
    t0 = time.time()
    if "perception" in parts:
        rows, js["perception"] = [], []
        bar = tqdm(total=len(PERCEPTION) * len(args.objects.split(",")) * 3 * args.trials, desc="perception", unit="trial")
        for o in args.objects.split(","):
            for label, pos, rot, lat in PERCEPTION:
                r = trials(scenes[o], ctrls[o], Camera(pos_noise=pos, rot_noise_deg=rot, latency=lat), args.trials, args.steps, bar=bar, first_seed=args.seed)
                js["perception"].append({"object": o, "condition": label, **r})
                rows.append((o, label, r["trials"], f"{100 * r['success_rate']:.1f} %", f"{100 * r['success_rate_strict']:.1f} %",
                             f"{r['plan_ms']['median']:.2f}"))
        bar.close()
        print("\nsliding with a 40 Hz camera (noise std per axis, latency)")
        print(report.table(["object", "camera", "trials", "success", "strict", "plan ms"], rows))
    if "perturbation" in parts:
        rows, js["perturbation"] = [], []
        runs = {}
        for kind in ("knock", "push"):
            bar = tqdm(total=round(args.duration / scenes["cube"].period), desc={"knock": "knocks", "push": "pushes"}[kind], unit="step", unit_scale=True)
            r = perturbation_run(scenes["cube"], ctrls["cube"], Camera(), kind=kind, duration=args.duration, progress=bar.update)
            bar.close()
            ev = r["events"][1:] if kind == "knock" else r["events"]  # a knock's first event is the start
            rec = [e["recover_s"] for e in ev if e["recovered"]]
            js["perturbation"].append({"kind": kind, "events": ev, "recovered": len(rec) / len(ev), "recover_s": report.spread(rec)})
            rows.append((kind, len(ev), f"{100 * len(rec) / len(ev):.0f} %", f"{np.median(rec):.2f}" if rec else "-",
                         f"{np.percentile(rec, 90):.2f}" if rec else "-"))
            runs[kind] = r
        print(f"\nperturbations during {args.duration:.0f} s runs, cube, one every 6 s")
        print(report.table(["kind", "perturbations", "recovered", "median s to recover", "p90 s"], rows))
        _plot_runs(runs, f"{args.out}/perturbations.png")
    if "mismatch" in parts:
        rows, js["mismatch"] = [], []
        bar = tqdm(total=len(MISMATCH) * 3 * args.trials, desc="mismatch", unit="trial")
        for label, scale in MISMATCH:
            r = trials(scenes["cube"], ctrls["cube"], Camera(), args.trials, args.steps, plant_scene=mismatched(scenes["cube"], **scale), bar=bar, first_seed=args.seed)
            js["mismatch"].append({"plant": label, **r})
            rows.append((label, r["trials"], f"{100 * r['success_rate']:.1f} %", f"{100 * r['success_rate_strict']:.1f} %"))
        bar.close()
        print("\ncube sliding, plant physics scaled against the model's")
        print(report.table(["plant", "trials", "success", "strict"], rows))
    js["wall_s"] = time.time() - t0
    report.write_json(f"{args.out}/robustness.json", js)
    print(f"wrote {args.out}/robustness.json ({js['wall_s']:.0f} s)")


def _plot_runs(runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(runs), 1, figsize=(10, 2.6 * len(runs)), squeeze=False)
    for a, (kind, r) in zip(ax[:, 0], runs.items()):
        t = r["h"] * np.arange(len(r["cost"]))
        a.plot(t, r["cost"], lw=0.8)
        for e in r["events"]:
            a.axvline(e["t"], c="r" if not e["recovered"] else "0.8", lw=0.6)
        a.set(yscale="log", ylabel="to-goal cost", title=f"{kind}s every {r['every']:.0f} s (red: not recovered)")
    ax[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
