"""Calibration from logged motion (``cfjax.identify``): recovery on plants whose parameters are
known to the benchmark and hidden from the fit, prediction error, and the closed loop with the
fitted model against the nominal one.

    python benchmarks/calibration.py [--object cube] [--seconds 30] [--plants 0,1,2,3,4] [--trials 5]
                                  [--parameters friction,mass,inertia,com,kappa] [--log-targets z+90,...]
                                  [--substeps N] [--model paper|sticking] [--stick S] [--json PATH]

Each plant (:data:`PLANTS`) is the scene's MuJoCo plant with its friction, mass, inertia and centre
of mass changed (``cfjax.robustness.mismatched``). Its log: the nominal controller (the default
planner) behind the simulated 40 Hz camera (1 mm / 1° noise, 25 ms latency) runs trials of
:data:`TARGETS` (or ``--log-targets``; seeds 0, 1, ...) until ``--seconds`` of motion are logged, with the plant's
external joint torques (``cfjax.logs.Recorder``). The fit sees only the log. The prediction
error is measured on a second log of the same plant (seeds 50, 51, ...), not the one fitted.
Closed loop: ``--trials`` trials per target on fresh seeds 100, 101, ... with the nominal and the
fitted model, on the same plant. ``--substeps N``: the fit predicts in N CF model steps per period
(``cfjax.identify.SUBSTEPS``), the held-out errors too. ``--model``: the CF model fitted, predicting
and in the closed loop (``cfjax.model.MODELS``), ``--stick`` the sticking variant's σ; the logs
always come from the default controller.

Beside each, the same fit of the CF model's own motion with the plant's friction, mass and
inertia (``cfjax.identify.model_log``: the arm swinging the tray for ``--seconds``, 1 mm of pose
noise): what the fit recovers where the model is right.
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import common
import numpy as np

from cfjax.core import checks, identify, logs, model, report
from cfjax.tasks import reorient
from cfjax.loops.controller import Controller
from cfjax.loops.robustness import Camera, mismatched, run_trial
from cfjax.sim.scene import build_scene

#: The hidden plants: friction μ, mass and inertia factors, centre-of-mass offset (m, body frame).
PLANTS = (
    {"friction": 0.6, "mass": 1.0, "inertia": 1.0, "com": (0.0, 0.0, 0.0)},  # the nominal plant: the model's own bias
    {"friction": 0.3, "mass": 0.6, "inertia": 1.4, "com": (0.005, 0.0, 0.0)},
    {"friction": 0.9, "mass": 1.6, "inertia": 0.6, "com": (0.0, -0.008, 0.003)},
    {"friction": 0.45, "mass": 1.25, "inertia": 1.0, "com": (0.006, 0.006, 0.0)},
    {"friction": 0.75, "mass": 0.8, "inertia": 1.6, "com": (-0.01, 0.0, 0.0)},
    # one factor at a time: friction, then mass (a denser cube: its inertia scales with it)
    {"friction": 0.3, "mass": 1.0, "inertia": 1.0, "com": (0.0, 0.0, 0.0)},
    {"friction": 0.9, "mass": 1.0, "inertia": 1.0, "com": (0.0, 0.0, 0.0)},
    {"friction": 0.6, "mass": 0.7, "inertia": 0.7, "com": (0.0, 0.0, 0.0)},
    {"friction": 0.6, "mass": 1.3, "inertia": 1.3, "com": (0.0, 0.0, 0.0)},
)
#: The logged motion: sliding and flipping.
TARGETS = ("z+90", "x+90", "z-90", "y-90", "z180", "x-90")
#: The closed loop's rows.
LOOP_TARGETS = ("z+90", "z180", "x+90", "y-90")
CAMERA = {"rate": 40.0, "pos_noise": 0.001, "rot_noise_deg": 1.0, "latency": 0.025}


def truth(scene, plant):
    return identify.Physical(plant["friction"], scene.mass * plant["mass"], tuple(scene.inertia * plant["inertia"]),
                             tuple(plant["com"]), float("nan"))


def swing(scene, seconds):
    """(N, 7) commands: the arm swings about its base (the object slides to and fro) and yaws the tray."""
    t = scene.period * np.arange(round(seconds / scene.period))
    u = np.zeros((len(t), 7))
    u[:, 0], u[:, 6] = 1.3 * np.sin(2 * np.pi * 1.5 * t), 0.5 * np.sin(2 * np.pi * 2 * t)
    return u


def model_recovery(scene, plant, seconds, iterations, substeps):
    """The fit of the CF model's own log with ``plant``'s friction, mass and inertia: relative errors."""
    p = truth(scene, plant)
    p = identify.Physical(p.friction, p.mass, p.inertia, (0.0, 0.0, 0.0), float(scene.kappa))
    log = identify.model_log(scene, p, swing(scene, seconds), noise=0.001, substeps=substeps)
    try:
        f = identify.fit(scene, [log], iterations=iterations, parameters=("friction", "mass", "inertia"), substeps=substeps)
    except checks.InvalidInput as e:  # kept as the row's result: the plant's own fit above stands
        return {"failed": str(e)}
    return {"friction": f.fitted.friction / p.friction - 1, "mass": f.fitted.mass / p.mass - 1,
            "inertia": np.asarray(f.fitted.inertia) / np.asarray(p.inertia) - 1, "fit_s": f.fit_s}


def record(scene, plant_scene, seconds, first_seed, ctrl, targets=TARGETS):
    """Logs of trials of ``targets`` in turn on ``plant_scene`` until ``seconds`` of motion."""
    out, steps, seed = [], 0, first_seed
    while steps * scene.period < seconds:
        rec = logs.Recorder()
        target = targets[(seed - first_seed) % len(targets)]
        run_trial(scene, ctrl, Camera(**CAMERA, seed=seed), target, seed, 250, plant_scene=plant_scene, recorder=rec)
        out.append(rec.log(f"seed {seed} {target}"))
        steps += len(out[-1].t)
        seed += 1
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--object", default="cube")
    ap.add_argument("--seconds", type=float, default=30.0, help="logged motion per plant (s)")
    ap.add_argument("--plants", default="0,1,2,3,4", help="indices of PLANTS (5-8: one factor changed)")
    ap.add_argument("--trials", type=int, default=5, help="closed-loop trials per target and model (0 skips it)")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--parameters", default=",".join(identify.PARAMETERS), help="which the fit may change")
    ap.add_argument("--log-targets", default=",".join(TARGETS), help="the trials logged, in turn (e.g. the slides alone)")
    ap.add_argument("--substeps", type=int, default=identify.SUBSTEPS, help="CF model steps per period in the fit")
    ap.add_argument("--model", default=model.MODELS[0], choices=model.MODELS, help="the CF model fitted")
    ap.add_argument("--stick", type=common.fraction, default=model.STICK, help="the sticking variant's σ, in (0, 1]")
    ap.add_argument("--json", default="benchmarks/out/identify.json")
    ap.add_argument("--tables", default=None, metavar="JSON", help="print the tables of a finished run's JSON, run nothing")
    args = ap.parse_args()
    if args.tables:
        results = json.loads(Path(args.tables).read_text())["results"]
        print(recovery_table(results), loop_table(results), sep="\n\n")
        return
    if args.substeps < 1:
        ap.error(f"--substeps must be at least 1, got {args.substeps}")
    info = common.header()
    logged = build_scene(args.object)  # the default controller logs
    scene = dataclasses.replace(logged, cf_model=args.model, stick=args.stick)
    log_targets = tuple(args.log_targets.split(","))
    try:
        for t in log_targets:
            reorient.get("reorient", scene).task(scene, t)  # refuses a target the object cannot rest in
    except checks.InvalidInput as e:
        ap.error(f"--log-targets: {e}")
    nominal = identify.Physical.nominal(scene)
    results = []
    for i in map(int, args.plants.split(",")):
        plant = PLANTS[i]
        plant_scene = mismatched(logged, friction=plant["friction"] / scene.friction, mass=plant["mass"],
                                 inertia=plant["inertia"], com=plant["com"])
        ctrl = Controller(logged)
        t0 = time.perf_counter()
        fit_logs = record(logged, plant_scene, args.seconds, 0, ctrl, log_targets)
        check_logs = record(logged, plant_scene, args.seconds / 2, 50, ctrl, log_targets)
        log_s = time.perf_counter() - t0
        f = identify.fit(scene, fit_logs, iterations=args.iterations, parameters=tuple(args.parameters.split(",")),
                         substeps=args.substeps)
        print(f"plant {i}: {plant}\n{f.table()}", flush=True)
        segs = identify.segments(scene, check_logs)
        err = {m: identify.prediction_error(scene, segs, p, substeps=args.substeps) for m, p in (("nominal", nominal), ("fitted", f.fitted))}
        print(f"  held-out log: 10-step position error {err['nominal']['final_position_mm']:.2f} -> "
              f"{err['fitted']['final_position_mm']:.2f} mm", flush=True)
        own = model_recovery(scene, plant, args.seconds, args.iterations, args.substeps)
        print(f"  the CF model's own motion: {_own(own)}", flush=True)
        row = {"plant": plant, "truth": truth(scene, plant).as_dict(), "fitted": f.fitted.as_dict(), "std": f.std,
               "identifiable": f.identifiable, "fit_s": f.fit_s, "log_s": log_s, "segments": f.segments,
               "seconds": f.seconds, "held_out": err, "loop": {},
               "model_plant": {k: np.asarray(v).tolist() for k, v in own.items()}}
        if args.trials:
            models = {"nominal": Controller(scene), "fitted": Controller(scene, fitted=f.fitted)}
            for target in LOOP_TARGETS:
                for name, c in models.items():
                    outs = [run_trial(scene, c, Camera(**CAMERA, seed=seed), target, seed, 500, plant_scene=plant_scene)
                            for seed in range(100, 100 + args.trials)]
                    row["loop"].setdefault(target, {})[name] = {
                        "success": float(np.mean([o["success"] for o in outs])),
                        "strict": float(np.mean([o["success_strict"] for o in outs]))}
                print(f"  closed loop {target}: " + ", ".join(f"{k} {100 * v['success']:.0f} % (strict {100 * v['strict']:.0f} %)"
                                                          for k, v in row["loop"][target].items()), flush=True)
        results.append(row)
        report.write_json(args.json, {"machine": info, "args": vars(args), "results": results})
    print(recovery_table(results), loop_table(results), sep="\n\n")


def recovery_table(results) -> str:
    """Fitted against true, per plant: relative errors of friction, mass and the inertia's worst
    moment, the centre of mass's error, the held-out 10-step error, the fit's time."""
    rows = []
    for r in results:
        t, f = r["truth"], r["fitted"]
        rel = lambda k: f[k] / t[k] - 1
        worst = np.max(np.abs(np.asarray(f["inertia"]) / np.asarray(t["inertia"]) - 1))
        e = r["held_out"]
        rows.append((_label(r),
                     f"{f['friction']:.3f} ({100 * rel('friction'):+.0f} %)",
                     f"{f['mass']:.4f} ({100 * rel('mass'):+.0f} %)", f"{100 * worst:.0f} %",
                     f"{1000 * np.linalg.norm(np.subtract(f['com'], t['com'])):.1f}",
                     f"{e['nominal']['final_position_mm']:.2f} -> {e['fitted']['final_position_mm']:.2f}", f"{r['fit_s']:.0f}",
                     _own(r.get("model_plant"))))
    return report.table(["plant (true)", "friction (error)", "mass kg (error)", "inertia: worst moment's error",
                         "com error mm", "held-out 10-step error mm", "fit s",
                         "the CF model's own motion: friction, mass, worst inertia error"], rows)


def _own(m) -> str:
    """The fit of the CF model's own motion: friction, mass and the worst inertia moment's errors."""
    if m is None:
        return "-"
    if "failed" in m:
        return f"failed: {m['failed']}"
    return f"{100 * m['friction']:+.1f} %, {100 * m['mass']:+.1f} %, {100 * np.max(np.abs(m['inertia'])):.0f} %"



def loop_table(results) -> str:
    """Closed-loop success per plant and row, nominal against fitted model: paper criterion / strict (%)."""
    rows = []
    for r in results:
        for target, models in r["loop"].items():
            cell = lambda m: f"{100 * models[m]['success']:.0f} / {100 * models[m]['strict']:.0f}"
            rows.append((_label(r), target, cell("nominal"), cell("fitted")))
    return report.table(["plant (true)", "target", "nominal model: success / strict %", "fitted model"], rows)


def _label(r) -> str:
    t = r["truth"]
    return f"μ {t['friction']:.2f}, m ×{r['plant']['mass']:.2f}, I ×{r['plant']['inertia']:.2f}, c {np.round(t['com'], 3).tolist()}"


if __name__ == "__main__":
    main()
