"""Why flips fail: logged trials, failure modes and their shares, plots of failed trials.

    python benchmarks/flipping.py [--planners paper,default] [--trials 3] [--targets x+90,...] [--out DIR]

Planners: ``paper`` is the paper's planning model and the sliding planner (H = 6, J̃ and φ̃ frozen
at the current state, per-joint white sampling noise, the paper-style flipping weights
w = [6, 4, 0.8, 0, 1e-4, 5e-3]); ``default`` is cfjax's reorienting preset (``cfjax.presets``); the
others (:data:`VARIANTS`) each undo one of its choices, for an ablation.
Every control step logs the object's pose in the tray's frame, the tray's tilt, the plant's
object contacts, and the object pose the plan predicts H steps ahead (compared with where the
object really is H steps later). Failure modes, from the log of each failed trial:

* tilted off: the planner turned the tray past 30° with the object on it (which lowers the
  orientation cost while the object turns with the tray) until the object slid or fell off;
* thrown off: the tray stayed below 30°; the object left the face (no contact, above its resting
  height) and fell;
* slid off: the tray stayed below 30°; it fell off while in contact;
* never flipped: timeout, still more than 45° from the target;
* off target: timeout within 45° of the target but outside the success criterion.

Writes a table, a JSON and, per planner, a figure of up to 4 failed trials.
"""

import argparse
import collections
import dataclasses
import time
from pathlib import Path

import common
import numpy as np
from tqdm import tqdm

from cfjax.loops import loop
from cfjax.core import report
from cfjax.tasks import reorient
from cfjax.sim.plant import Plant
from cfjax.core.rotations import quat_angle
from cfjax.sim.scene import build_scene

PAPER_WEIGHTS = (6.0, 4.0, 0.8, 0.0, 1e-4, 5e-3)
MODES = ("success", "tilted off", "thrown off", "slid off", "never flipped", "off target")


#: Planners, each one change away from cfjax's reorienting planner (the ablation), and the paper's:
#: overrides of its ``cfjax.presets.PlannerPreset`` fields, and under "sampler" of its sampler's.
VARIANTS = {
    "default": {},
    "frozen": {"horizon_contacts": "first_order"},  # J̃ frozen along the horizon, φ̃ to first order
    "h6": {"horizon": 6},
    "white": {"sampler": {"knots": None}},  # independent noise at every step
    "joint": {"sampling": "joint", "sampler": {"noise": (0.1, 0.1, 0.1, 0.1, 0.6, 0.6, 0.6)}},  # per-joint noise
    "w3=0.8": {},  # the paper's joint weight
}
PAPER = {"horizon": 6, "horizon_contacts": "frozen", "sampling": "joint",
         "sampler": {"noise": (0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.6), "knots": None}}


def _variant(planner, changes):
    """``planner`` with ``changes`` (a value of :data:`VARIANTS`)."""
    fields = {k: v for k, v in changes.items() if k != "sampler"}
    return dataclasses.replace(planner.with_sampler(**changes.get("sampler", {})), **fields)


def planner(scene, name):
    """(MPC, make_task) of planner ``name`` (``paper`` or a key of :data:`VARIANTS`)."""
    flipping = reorient.get("reorient", scene)
    if name == "paper":
        return _variant(flipping.planner, PAPER).make(scene), lambda target: reorient.make_task(scene, target, PAPER_WEIGHTS)
    w = dataclasses.astuple(flipping.weights)
    weights = (*w[:2], 0.8, *w[3:]) if name == "w3=0.8" else None
    return _variant(flipping.planner, VARIANTS[name]).make(scene), lambda target: flipping.task(scene, target, weights)


class Logged:
    """An MPC policy for one plant that logs, per step: tray-frame object position (3), tray tilt
    (deg), angle to target (deg), object contacts, and the plan's predicted angle to target H
    steps on."""

    def __init__(self, scene, plant, mpc, task, seed):
        self.scene, self.plant, self.task, self.log = scene, plant, task, []
        self.policy = loop.MPCPolicy(scene, mpc, loop.stack([task]), [seed])
        self.predict = mpc.predict

    def __call__(self, k, qpos, qvel):
        u = self.policy(k, qpos, qvel)
        x, c = self.plant.state(), self.policy.query(qpos[0])
        pred = self.predict(x, c, self.policy.plans[0])
        d, s = self.plant.data, self.scene
        R = d.xmat[s.tray_body].reshape(3, 3)
        n_con = sum(s.object_body in (s.plant.geom_bodyid[c.geom1], s.plant.geom_bodyid[c.geom2]) for c in d.contact[: d.ncon])
        self.log.append([*(R.T @ (d.xpos[s.object_body] - d.xpos[s.tray_body])), np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))),
                         float(np.degrees(quat_angle(x.q_o[3:], self.task.quat_ref))), n_con,
                         float(np.degrees(quat_angle(pred.q_o[-1, 3:], self.task.quat_ref)))])
        return u


def logged_trial(scene, mpc, task, seed, steps):
    """A closed-loop trial with :class:`Logged`: (outcome, log (steps, 8))."""
    plant = Plant(scene)
    plant.reset(scene.start_qpos(seed))
    policy = Logged(scene, plant, mpc, task, seed)
    r = loop.run(scene, [plant], policy, loop.stack([task]), steps)
    return r.outcomes[0], np.array(policy.log)


def failure_mode(o, log, rest_height):
    if o["success"]:
        return "success"
    if "fell" in o["reason"]:
        k = int(o["reason"].rsplit("step", 1)[1]) if "step" in o["reason"] else len(log)
        if log[:k, 3].max() > 30:
            return "tilted off"
        air = (log[:k, 5] == 0) & (log[:k, 2] > rest_height + 0.01)
        return "thrown off" if air[-10:].any() else "slid off"
    return "never flipped" if log[-1, 4] > 45 else "off target"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--planners", default="paper,default")
    ap.add_argument("--targets", default=",".join(reorient.PROTOCOL_TARGETS["flipping"]))
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--out", default="benchmarks/out/flipping")
    args = ap.parse_args()
    info = common.header()
    scene = build_scene("cube")
    rest = scene.p_ref[2] - scene.tray_top + 0.005  # centre above the tray's top, plus the tray's half thickness
    out, rows, t0 = {"machine": info, "planners": {}}, [], time.time()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for name in args.planners.split(","):
        mpc, make_task = planner(scene, name)
        trials = []
        for target in tqdm(args.targets.split(","), desc=name):
            for seed in range(args.trials):
                o, log = logged_trial(scene, mpc, make_task(target), seed, args.steps)
                mode = failure_mode(o, log, rest)
                # prediction error: predicted angle to target H steps ahead vs the angle reached then
                H = mpc.horizon
                err = np.abs(log[:-H, 6] - log[H:, 4]) if len(log) > H else np.zeros(0)
                trials.append({"target": target, "seed": seed, "mode": mode, "reason": o["reason"],
                               "pred_err_deg_median": float(np.median(err)) if err.size else None, "log": log})
        counts = collections.Counter(t["mode"] for t in trials)
        errs = [t["pred_err_deg_median"] for t in trials if t["pred_err_deg_median"] is not None]
        rows.append((name, len(trials), *[f"{100 * counts[m] / len(trials):.0f} %" for m in MODES], f"{np.median(errs):.1f}"))
        out["planners"][name] = [{k: v for k, v in t.items() if k != "log"} for t in trials]
        _plot([t for t in trials if t["mode"] != "success"][:4], H, scene.period, f"{args.out}/failed_{name}.png", name)
    print(f"\nflipping failure modes, cube, {args.trials} trials per target, {time.time() - t0:.0f} s")
    print(report.table(["planner", "trials", *MODES, "pred. err (deg)"], rows))
    report.write_json(f"{args.out}/flipping.json", out)
    print(f"wrote {args.out}/flipping.json and failed_*.png")


def _plot(failed, H, h, path, name):
    if not failed:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(failed), 3, figsize=(12, 2.6 * len(failed)), squeeze=False)
    for i, t in enumerate(failed):
        log, s = t["log"], h * np.arange(len(t["log"]))
        ax[i, 0].plot(s, log[:, 4], label="angle to target (deg)")
        ax[i, 0].plot(s + h * H, log[:, 6], "--", label=f"predicted {H} steps before")
        ax[i, 0].plot(s, log[:, 3], label="tray tilt (deg)")
        ax[i, 0].set_title(f"{name}: {t['target']} seed {t['seed']}: {t['mode']}", fontsize=8)
        ax[i, 1].plot(s, 100 * log[:, 2], label="height in tray frame (cm)")
        ax[i, 1].plot(s, log[:, 5], label="object contacts")
        ax[i, 2].plot(100 * log[:, 0], 100 * log[:, 1])
        ax[i, 2].add_patch(plt.Rectangle((-15, -15), 30, 30, fill=False, ls=":"))
        ax[i, 2].set(xlabel="x on tray (cm)", ylabel="y (cm)", aspect="equal")
        for a in ax[i, :2]:
            a.legend(fontsize=6)
            a.set_xlabel("time (s)", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
