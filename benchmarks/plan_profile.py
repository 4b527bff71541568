"""Where a plan's time goes, stage by stage, and what its sampling budget costs.

    python benchmarks/plan_profile.py [--preset reorient] [--calls 30] [--budgets 256x2,128x2,128x1,64x2] [--json PATH]

The default planner (``reorient``: hybrid, H = 20, the tray's face contacts re-queried at every
predicted state, tray-space sampling) plans the cube's x+90 flip from rest; ``--preset sliding``
its z+90 turn with the sliding planner (H = 6, contacts frozen). Each stage is jitted and timed
alone on the same problem (``MPC.problem``): the face-contact query of one state (``reorient``),
one rollout's cost, one gradient of the smooth cost, one batch of the sampler's rollouts, the
sampler (MPPI) and the refiner (Adam, Newton or Gauss–Newton steps) alone, and the whole plan. Then the whole
plan with other budgets (``benchmarks/budget.py``'s ``SxI[~T][+N[@R]|+Nn|+Ng][*M]``: samples ×
iterations, then the refiner's N Adam steps at a rate or N Newton or Gauss–Newton steps, from M starts), beside a
call of the same arguments and outputs that does no work (what calling a jitted plan costs by
itself). Medians with [p10, p90] over ``--calls`` calls after warm-up, in ms, side by side in one
run. On a GPU each stage also gets the kernels it launches per call and their summed run time
(JAX's profiler, ``common.device_profile``): a plan whose kernels run for a fraction of its wall
time is bound by launching them. Each budget's kinds of kernel that run longest follow.
"""

import argparse
import dataclasses

import common
import jax
import jax.numpy as jnp
from budget import parse_budget

from cfjax.core import optimizers, report
from cfjax.tasks import reorient
from cfjax.sim.scene import build_scene

#: The row of the budgets' table that times a call doing no work: what calling a plan costs alone.
CALL_ALONE = "the call alone (no work)"
#: The target each preset plans for.
TARGETS = {"reorient": "x+90", "sliding": "z+90"}


def stages(mpc, planner, task, x, contacts, calls) -> dict:
    """Per stage of ``mpc``'s plan (made from ``planner``, a ``cfjax.presets.PlannerPreset``, with
    the hybrid optimizer) from ``x`` (see the module docstring): ``{"ms": its spread, "gpu":
    common.device_profile's}``."""
    ps = mpc.init(jax.random.PRNGKey(0))  # the hybrid's: the sampler's state and the refiner's
    problem = lambda: mpc.problem(x, contacts, task)
    hybrid = planner.optimizer
    n_samples, sampler, refiner = hybrid.sampler.n_samples, hybrid.sampler.make(), hybrid.refiner.make()
    if hybrid.n_starts > 1:  # as the hybrid makes it
        refiner = optimizers.multistart(refiner, hybrid.n_starts, hybrid.spread)
    plans = jnp.zeros((n_samples, mpc.horizon, 7))
    fns = {
        "face contacts of one state": lambda: mpc.requery(x.qpos())(x.qpos()),
    } if mpc.requery is not None else {}
    fns |= {
        "one rollout's cost": lambda: problem().cost(ps.plan),
        "one gradient of the smooth cost": lambda: jax.grad(problem().smooth_cost)(ps.plan),
        f"{n_samples} rollouts' costs (one sampling iteration)": lambda: jax.vmap(problem().cost)(plans),
        "the sampler (MPPI) alone": lambda: sampler.update(ps.sampler, problem()),
        "the refiner alone": lambda: refiner.update(ps.refiner, problem()),
        "the whole plan": lambda: mpc.plan_fn(ps, x, contacts, task),
    }
    out = {}
    for name, f in fns.items():
        f = jax.jit(f)
        out[name] = {"ms": common.timed(f, repeat=calls)[1], "gpu": common.device_profile(f, calls=calls)}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="reorient", choices=tuple(TARGETS))
    ap.add_argument("--calls", type=int, default=30)
    ap.add_argument("--budgets", default="256x2,128x2,128x1,64x2", help="SxI[~T][+N[@R]|+Nn|+Ng][*M], as budget.py's")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    scene = build_scene("cube")
    _, x, contacts = common.resting(scene)
    preset, target = reorient.get(args.preset, scene), TARGETS[args.preset]
    task = preset.task(scene, target)
    mpc = preset.mpc(scene)
    parts = stages(mpc, preset.planner, task, x, contacts, args.calls)
    # the call alone: the plan's arguments in and outputs of its shapes out, no work between
    calls = {CALL_ALONE: (jax.jit(lambda ps, x, c, t: (ps.plan[0], ps, {"cost": x.q_o[0], "ok": True})), mpc)}
    calls |= {b: (m.plan, m) for b in args.budgets.split(",") for m in [preset.mpc(scene, **parse_budget(b, preset.planner))]}
    budgets = {}
    for b, (plan, m) in calls.items():
        ps = m.init(jax.random.PRNGKey(0))
        budgets[b] = {"ms": common.timed(plan, ps, x, contacts, task, repeat=args.calls)[1],
                      "gpu": common.device_profile(plan, ps, x, contacts, task, calls=args.calls)}
    out = {"machine": info, "preset": args.preset, "target": target, "planner": dataclasses.asdict(preset.planner), "stages": parts, "budgets": budgets}
    if args.json:
        report.write_json(args.json, out)

    fmt = lambda s: f"{s['median']:.2f} [{s['p10']:.2f}, {s['p90']:.2f}]"
    gpu = lambda g: ("-", "-") if g is None else (f"{g['kernels']:.0f}", f"{g['busy_ms']:.2f}")
    print(f"{args.preset} planner, cube, {target} from rest: H = {mpc.horizon}")
    print(report.table(["stage", "ms: median [p10, p90]", "GPU kernels per call", "their run time ms"],
                       [(k, fmt(v["ms"]), *gpu(v["gpu"])) for k, v in parts.items()]))
    print(report.table(["budget", "whole plan ms", "GPU kernels per call", "their run time ms"],
                       [(k, fmt(v["ms"]), *gpu(v["gpu"])) for k, v in budgets.items()]))
    for k, v in budgets.items():
        if v["gpu"] is not None and k != CALL_ALONE:
            print(f"\n{k}: the kinds of kernel of most run time")
            print(report.table(["kind", "kernels per call", "their run time ms"],
                               [(kind, f"{n:.0f}", f"{ms:.3f}") for kind, (n, ms) in v["gpu"]["kinds"].items()]))


if __name__ == "__main__":
    main()
