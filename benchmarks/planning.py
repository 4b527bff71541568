"""Planning time per control step, and mppi vs gradient vs hybrid on the same sliding trials.

    python benchmarks/planning.py [--trials 5] [--steps 500] [--json PATH]

Part 1 times one ``MPC.plan`` call (and the MuJoCo contact query before it) from a state of a real
sliding trial, 200 calls after warm-up. Part 2 runs the same closed-loop sliding trials (cube,
three targets, equal seeds) with each optimizer: success rates, steps to success, planning time.
"""

import argparse
import time

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from cfjax import model, optimizers, report, tasks
from cfjax.contacts import MujocoContacts
from cfjax.evaluation import run_trial
from cfjax.mpc import MPC
from cfjax.scene import build_scene

OPTS = ("mppi", "gradient", "hybrid")


def time_plan(scene, name, calls=200):
    task = tasks.sliding(scene, "z+90")
    mpc = MPC(model.Params(), model.Body.of(scene), optimizer=optimizers.by_name(name))
    query = MujocoContacts(scene)
    qpos = scene.initial_qpos()
    x = model.State.from_mujoco(jnp.asarray(qpos), jnp.zeros(13))
    ps = mpc.init(jax.random.PRNGKey(0))
    t0 = time.perf_counter()
    u, ps, _ = mpc.plan(ps, x, query(qpos), task)
    u.block_until_ready()
    compile_s = time.perf_counter() - t0
    q_ms, p_ms = [], []
    for _ in range(calls):
        t0 = time.perf_counter()
        c = query(qpos)
        jax.block_until_ready(c)
        t1 = time.perf_counter()
        u, ps, _ = mpc.plan(ps, x, c, task)
        u.block_until_ready()
        t2 = time.perf_counter()
        q_ms.append(1000 * (t1 - t0)), p_ms.append(1000 * (t2 - t1))
    return {"compile_s": compile_s, "query_ms": report.spread(q_ms), "plan_ms": report.spread(p_ms),
            "step_ms": report.spread(np.add(q_ms, p_ms))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=5, help="trials per target and optimizer")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--json", default="benchmarks/out/planning.json")
    args = ap.parse_args()
    info = report.machine()
    print(report.describe(info))
    scene = build_scene("cube")
    timing = {name: time_plan(scene, name) for name in tqdm(OPTS, desc="timing")}
    fmt = lambda s: f"{s['median']:.2f} [{s['p10']:.2f}, {s['p90']:.2f}]"
    print("\none control step, cube, H = 6, h = 0.02 s; ms median [p10, p90]")
    print(report.table(["optimizer", "plan", "contact query", "query + plan", "compile s"],
                       [(n, fmt(t["plan_ms"]), fmt(t["query_ms"]), fmt(t["step_ms"]), f"{t['compile_s']:.1f}")
                        for n, t in timing.items()]))

    compare = {}
    runs = [(n, tg, s) for n in OPTS for tg in tasks.SLIDING_TARGETS for s in range(args.trials)]
    mpcs = {n: MPC(model.Params(), model.Body.of(scene), optimizer=optimizers.by_name(n)) for n in OPTS}
    for n, tg, seed in tqdm(runs, desc="closed loop"):
        r = run_trial(scene, tasks.sliding(scene, tg), mpcs[n], seed=seed, steps=args.steps)
        compare.setdefault(n, []).append(r.summary() | {"target": tg, "seed": seed, "plan_ms": r.plan_ms[1:]})
    rows = []
    for n, rs in compare.items():
        steps = [r["steps"] for r in rs if r["success"]]
        ms = np.concatenate([r.pop("plan_ms") for r in rs])
        rows.append((n, f"{100 * np.mean([r['success'] for r in rs]):.0f} %", f"{100 * np.mean([r['success_strict'] for r in rs]):.0f} %",
                     f"{np.mean(steps):.0f}" if steps else "-", fmt(report.spread(ms))))
        compare[n] = {"trials": rs, "plan_ms": report.spread(ms)}
    print(f"\nsliding, cube, targets {', '.join(tasks.SLIDING_TARGETS)}, {args.trials} seeds each, {args.steps} steps")
    print(report.table(["optimizer", "success (paper)", "success (strict)", "mean steps to success", "plan ms"], rows))
    report.write_json(args.json, {"machine": info, "timing": timing, "closed_loop": compare})
    print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
