"""A preset's planner with other optimization budgets, side by side on the same trials.

    python benchmarks/budget.py [--preset reorient] [--budgets 256x2,128x1] [--weights "W;W"]
        [--targets x+90,x-90,x180,y+90,y-90,y180] [--objects cube] [--trials 10] [--seed 0] [--realtime] [--backend mujoco|threads]
        [--json PATH]

A budget is ``SxI`` (the sampler's samples × iterations), then optionally ``~T`` (its
temperature), ``+N@R`` (the hybrid's N Adam steps at rate R after sampling; ``+Nn``: N damped
Newton steps; ``+Ng``: N damped Gauss–Newton steps; ``+0``: the sampler alone), ``*M`` (from M starts) and ``/F`` (the plan's command
bound, F times the arm's joint-velocity limits); what a budget leaves out is the preset's. The
sampler is nearly all of a reorienting plan's time (``benchmarks/plan_profile.py``), so its
budget sets the plan's speed; the refiner's sets how far a plan descends the model's cost
(``benchmarks/ipopt.py``). Each budget
runs the same trials (MuJoCo plant, the CPU loop, the plant waiting for each plan; with
``--realtime`` not waiting, each trial planning alone, as ``cfjax sweep --realtime``; with
``--backend threads`` as ``cfjax sweep`` runs them on a GPU host, the batch's plans on the card,
and the time a batch's control step takes printed) with everything else the preset's.
``--weights`` runs each budget with other cost weights too (sets of six, w1..w6 of eq. 11;
default: the preset's). Tune on seeds 0–19; report on 100 and above.
"""

import argparse
import dataclasses

import common
import numpy as np

from cfjax.core import checks, optimizers, report
from cfjax.loops import loop, sweep
from cfjax.tasks import reorient
from cfjax.sim.scene import build_scene
from cfjax.tasks.reorient import TABLE_HEADERS, summarize, table_row


#: A refiner's step count ends in one of these for Newton's steps (``cfjax.optimizers``).
NEWTON_SUFFIXES = {"n": optimizers.NewtonConfig, "g": optimizers.GaussNewtonConfig}


def parse_budget(budget: str, planner) -> dict:
    """``"SxI[~T][+N[@R]|+Nn|+Ng][*M][/F]"`` as overrides of ``planner``'s fields (a
    ``cfjax.presets.PlannerPreset`` whose optimizer is a hybrid): S samples in I iterations at
    temperature T, then N Adam steps at rate R (+0: none), Newton's (n) or Gauss-Newton's (g),
    from M starts; F the speed fraction. What a budget leaves out stays the planner's."""
    budget, _, fraction = budget.partition("/")
    budget, _, starts = budget.partition("*")
    sampling, _, refining = budget.partition("+")
    sampling, _, temperature = sampling.partition("~")
    samples, iters = (int(v) for v in sampling.split("x"))
    hybrid = planner.optimizer
    sampler = dataclasses.replace(hybrid.sampler, n_samples=samples, n_iters=iters,
                                  **({"temperature": float(temperature)} if temperature else {}))
    refiner = hybrid.refiner
    if refining:
        steps, _, rate = refining.partition("@")
        if steps[-1:] in NEWTON_SUFFIXES:  # Newton or Gauss-Newton steps
            refiner = NEWTON_SUFFIXES[steps[-1]](int(steps[:-1]))
        elif int(steps) == 0:
            refiner = None
        else:
            own = refiner.learning_rate if isinstance(refiner, optimizers.GradientConfig) else optimizers.REFINER_RATE
            refiner = optimizers.GradientConfig(int(steps), float(rate) if rate else own)
    hybrid = dataclasses.replace(hybrid, sampler=sampler, refiner=refiner, **({"n_starts": int(starts)} if starts else {}))
    return {"optimizer": hybrid} | ({"speed_fraction": float(fraction)} if fraction else {})


def parse_weights(text: str) -> tuple:
    """``"w1,..,w6"`` as six floats; anything else is refused with the text."""
    try:
        return tuple(checks.finite(f"--weights set {text!r}", text.split(","), (6,)))
    except checks.InvalidInput as e:
        raise SystemExit(str(e)) from None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="reorient", help=" | ".join(reorient.PRESETS))
    ap.add_argument("--budgets", default="256x2,128x1", help="SxI[~T][+N[@R]|+Nn|+Ng][*M][/F], comma-separated (see above)")
    ap.add_argument("--weights", default=None, help="w1,..,w6 sets, semicolon-separated (default: the preset's)")
    ap.add_argument("--targets", default=",".join(reorient.PROTOCOL_TARGETS["flipping"]))
    ap.add_argument("--objects", default="cube")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="seed of each row's first trial (tune on 0-19, report on 100+)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--realtime", action="store_true", help="the plant does not wait for the plans")
    ap.add_argument("--backend", default="mujoco", choices=("mujoco", "threads"),
                    help="mujoco: the CPU loop; threads: cfjax sweep's, the batch's plans on the accelerator (a GPU host)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.backend != "mujoco" and (args.weights or args.realtime or "/" in args.budgets):
        raise SystemExit(f"--backend {args.backend} runs budgets of the optimizer alone: no --weights, --realtime or /F")
    weight_sets = [None] if args.weights is None else [parse_weights(w) for w in args.weights.split(";")]
    info = common.header()
    targets, rows, out = args.targets.split(","), [], []
    for name in args.objects.split(","):
        scene = build_scene(name)
        preset = reorient.get(args.preset, scene)
        seeds = [args.seed + i for _ in targets for i in range(args.trials)]
        for w in weight_sets:
            task_list = [preset.task(scene, t, w) for t in targets for _ in range(args.trials)]
            label = ",".join(f"{v:g}" for v in (dataclasses.astuple(preset.weights) if w is None else w))
            for budget in args.budgets.split(","):
                overrides = parse_budget(budget, preset.planner)
                if args.backend == "mujoco":
                    r = loop.run_trials(scene, preset.mpc(scene, **overrides), task_list, seeds, args.steps, realtime=args.realtime)
                    per_row, run_s, steps = [r.outcomes[k * args.trials:(k + 1) * args.trials] for k in range(len(targets))], r.run_s, r.steps
                else:
                    r = sweep.run(sweep.AUTO, [name], targets, args.trials, args.steps, args.backend, optimizer=overrides["optimizer"],
                                  seed=args.seed, preset=args.preset, progress=False)
                    by_target = {row["target"]: row["outcomes"] for row in r["rows"]}
                    per_row, run_s, steps = [by_target[t] for t in targets], r["run_s"], r["batches"][0]["steps"]
                for t, outcomes in zip(targets, per_row):
                    row = summarize(outcomes) | {"object": scene.obj.name, "target": t, "budget": budget, "weights": label,
                                                 "run_s": run_s, "steps_run": steps}
                    out.append(row | {"outcomes": outcomes})
                    rows.append((scene.obj.name, t, budget, label, *table_row(row)))
                print(f"{scene.obj.name} {budget} w={label}: {run_s:.1f} s, {steps} steps, {1e3 * run_s / max(steps, 1):.1f} ms a step",
                      flush=True)
    if args.json:
        report.write_json(args.json, {"rows": out, "machine": info, "seed": args.seed, "trials": args.trials,
                                      "realtime": args.realtime})
    print(report.table(["object", "target", "budget", "weights", *TABLE_HEADERS], rows))
    for key in dict.fromkeys((r["budget"], r["weights"]) for r in out):
        mine = [o for r in out if (r["budget"], r["weights"]) == key for o in r["outcomes"]]
        print(f"{key[0]} w={key[1]}: success {100 * np.mean([o['success'] for o in mine]):.1f} %, "
              f"strict {100 * np.mean([o['success_strict'] for o in mine]):.1f} % of {len(mine)} trials")


if __name__ == "__main__":
    main()
