"""Raw speed: CF model steps per second against ``mjx.step`` of the same scene, and the planning
time of one MPC step as the sample count and the horizon grow.

    python benchmarks/throughput.py [--batches 1,64,4096] [--samples 64,256,1024] [--horizons 4,6,16] [--json PATH] [--plot PATH]

Model: ``vmap(model.step)`` over a batch of states of the cube resting on the tray (4 contacts,
8 padded slots), each with its own contacts. MJX: ``vmap(mjx.step)`` over the same states of the
plant (timestep 0.002 s; a CF step covers h = 0.02 s, so per simulated second MJX needs 10 of its
steps: both rates are reported). Each is timed twice: one step per call (the launch overhead
included) and ``--scan`` steps inside one jit-compiled ``lax.scan`` per call (how a rollout or a
simulation uses it). Planning: one ``MPC.plan`` call of the MPPI optimizer
(2 iterations) from a sliding state. Medians of repeated calls after warm-up, in one process.
"""

import argparse

import common
import jax
import jax.numpy as jnp
from tqdm import tqdm

from cfjax.core import model, optimizers, report
from cfjax import tasks
from cfjax.tasks import reorient
from cfjax.core.mpc import MPC
from cfjax.sim.queries import mjx_contacts
from cfjax.sim.scene import build_scene


def _time(fn, *args, repeat=10):
    """(median, p10, p90) seconds of ``repeat`` calls after a first."""
    _, t = common.timed(fn, *args, repeat=repeat)
    return t["median"] / 1000, t["p10"] / 1000, t["p90"] / 1000


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", default="1,16,256,4096")
    ap.add_argument("--mjx-max", type=int, default=None, help="largest MJX batch (default: all; 256 on CPU, where larger MJX batches have deadlocked)")
    ap.add_argument("--scan", type=int, default=10, help="steps per call in the scanned timing")
    ap.add_argument("--samples", default="64,256,1024")
    ap.add_argument("--horizons", default="4,6,10,16")
    ap.add_argument("--json", default="benchmarks/out/throughput.json")
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    from mujoco import mjx

    info = common.header()
    scene = build_scene("cube")
    params, body = model.Params.of(scene), model.Body.of(scene)
    qpos0 = jnp.asarray(scene.initial_qpos())
    query = jax.jit(jax.vmap(mjx_contacts(scene)))
    mjx_cap = args.mjx_max or (256 if info["platform"] == "cpu" else 1 << 30)

    mm = mjx.put_model(scene.plant)
    cf_step = jax.jit(jax.vmap(lambda x, c: model.step(params, body, x, jnp.zeros(7), c)))
    mjx_step = jax.jit(jax.vmap(lambda d: mjx.step(mm, d)))

    def scanned(step):
        return lambda x, *a: jax.lax.scan(lambda x, _: (step(x, *a), None), x, None, length=args.scan)[0]

    cf_scan = jax.jit(jax.vmap(scanned(lambda x, c: model.step(params, body, x, jnp.zeros(7), c))))
    mjx_scan = jax.jit(jax.vmap(scanned(lambda d: mjx.step(mm, d))))
    rows, js = [], []
    for n in tqdm([int(b) for b in args.batches.split(",")], desc="batch"):
        key = jax.random.PRNGKey(n)
        qpos = qpos0 + jnp.zeros((n, 14)).at[:, 7:9].set(0.01 * jax.random.uniform(key, (n, 2), minval=-1, maxval=1))
        contacts = query(qpos)
        x = model.State.from_mujoco(qpos, jnp.zeros((n, 13)))
        cf, cfs = _time(cf_step, x, contacts), _time(cf_scan, x, contacts)
        rec = {"batch": n, "cf_s": cf, "cf_steps_per_s": n / cf[0], "cf_scan_s": cfs, "cf_scan_steps_per_s": n * args.scan / cfs[0]}
        if n <= mjx_cap:
            d = jax.vmap(lambda q: mjx.make_data(mm).replace(qpos=q))(qpos)
            mj, mjs = _time(mjx_step, d), _time(mjx_scan, d)
            rec |= {"mjx_s": mj, "mjx_steps_per_s": n / mj[0], "mjx_scan_s": mjs, "mjx_scan_steps_per_s": n * args.scan / mjs[0]}
        js.append(rec)
        for mode, key in (("1", ""), (str(args.scan), "_scan")):
            cf_rate, mj_rate = rec[f"cf{key}_steps_per_s"], rec.get(f"mjx{key}_steps_per_s")
            ratio = cf_rate / mj_rate if mj_rate else None
            rows.append((n, mode, f"{cf_rate:.3g}", f"{mj_rate:.3g}" if mj_rate else "-",
                         f"{ratio:.0f}x" if ratio else "-", f"{10 * ratio:.0f}x" if ratio else "-"))
            tqdm.write(f"batch {n}, {mode} step(s) per call: CF {rows[-1][2]}/s, mjx.step {rows[-1][3]}/s, {rows[-1][4]}")
    print(f"\nsteps per second (median of 10 calls; 1 step per call, or {args.scan} in a lax.scan)")
    print(report.table(["batch", "steps / call", "CF model", "mjx.step", "CF / MJX per step", "per simulated second"], rows))

    task = reorient.get("sliding", scene).task(scene, "z+90")
    x1 = model.State.from_mujoco(qpos0, jnp.zeros(13))
    c1 = jax.tree.map(lambda a: a[0], query(qpos0[None]))
    plan_rows, plan_js = [], []
    samples = [int(s) for s in args.samples.split(",")]
    grid = [("mppi", s, 6) for s in samples] + [("mppi", 1024, hh) for hh in map(int, args.horizons.split(",")) if hh != 6]
    grid += [("hybrid", s, 6) for s in samples if s >= 1024]
    for name, n_samples, horizon in tqdm(grid, desc="planning"):
        opt = optimizers.hybrid(optimizers.mppi(n_samples=n_samples)) if name == "hybrid" else optimizers.mppi(n_samples=n_samples)
        mpc = MPC(params, body, optimizer=opt, horizon=horizon)
        ps = mpc.init(jax.random.PRNGKey(0))
        t = _time(lambda p: mpc.plan(p, x1, c1, task)[0], ps, repeat=30)
        plan_js.append({"optimizer": name, "samples": n_samples, "horizon": horizon, "plan_s": t})
        plan_rows.append((name, n_samples, horizon, f"{1000 * t[0]:.3f}", f"{1000 * t[1]:.3f}", f"{1000 * t[2]:.3f}"))
        tqdm.write(f"plan {name}, {n_samples} samples, H = {horizon}: {plan_rows[-1][3]} ms median")
    # the cube's presets, as `cfjax run` uses them
    for name, preset, target in (("sliding preset", "sliding", "z+90"), ("reorient preset", "reorient", "x+90")):
        planner = tasks.make_planner(scene, target, preset)

        tk, mpc = planner.task, planner.mpc
        ps = mpc.init(jax.random.PRNGKey(0))
        t = _time(lambda p: mpc.plan(p, x1, c1, tk)[0], ps, repeat=30)
        plan_js.append({"optimizer": name, "samples": 256, "horizon": mpc.horizon, "plan_s": t})
        plan_rows.append((name, 256, mpc.horizon, f"{1000 * t[0]:.3f}", f"{1000 * t[1]:.3f}", f"{1000 * t[2]:.3f}"))
        print(f"plan {name}, H = {mpc.horizon}: {plan_rows[-1][3]} ms median", flush=True)
    print("\none MPC step (ms): MPPI 2 iterations; hybrid = MPPI + 3 gradient steps; defaults: cfjax.presets")
    print(report.table(["optimizer", "samples", "H", "median", "p10", "p90"], plan_rows))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
        ns = [r["batch"] for r in js]
        for key, style, what in (("", "-", "1 step / call"), ("_scan", "--", f"{args.scan} steps / call")):
            ax[0].loglog(ns, [r[f"cf{key}_steps_per_s"] for r in js], "o" + style, label=f"CF model, {what}")
            mj = [(r["batch"], r[f"mjx{key}_steps_per_s"]) for r in js if "mjx_s" in r]
            ax[0].loglog(*zip(*mj), "s" + style, label=f"mjx.step, {what}")
        ax[0].set(xlabel="batch", ylabel="steps / s", title=info["device"])
        ax[0].legend()
        for hh in sorted({p["horizon"] for p in plan_js}):
            pts = [(p["samples"], 1000 * p["plan_s"][0]) for p in plan_js if p["horizon"] == hh and p["optimizer"] == "mppi"]
            ax[1].plot(*zip(*sorted(pts)), "o-", label=f"H = {hh}")
        ax[1].set(xlabel="samples", ylabel="plan ms", xscale="log", title="one MPC step")
        ax[1].legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    report.write_json(args.json, {"machine": info, "model": js, "planning": plan_js})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
