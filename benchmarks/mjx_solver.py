"""One control step of the sweep's ``mjx`` backend, part by part, and the MJX plant's cost
against its constraint solver's iteration caps.

    python benchmarks/mjx_solver.py [--objects cube,duck] [--batches 60,120] [--caps 100:50,10:10] [--preset sliding] [--json PATH]
    python benchmarks/mjx_solver.py --mujoco-steps 150 [--json PATH]

One control step of the sweep's ``mjx`` plant is ``substeps`` (10) ``mjx.step`` calls in a
``lax.scan``, vmapped over a batch of trials. MJX runs MuJoCo's Newton solver with the model's
``opt.iterations`` (100) and ``opt.ls_iterations`` (50) as caps; under ``vmap`` its line search
evaluates all ``ls_iterations`` points of every Newton iteration, so the caps set the cost where
MuJoCo itself stops after a few. Each cap ``ITER:LS`` is timed on the same start states (the
object resting on the tray, seeds 0..B-1) and the same random joint-velocity commands, and its
states after ``--steps`` control steps are compared with those of the first cap. Beside the plant,
the other two parts of a sweep's control step are timed on the same batch: the MJX contact query
(φ̃, J̃) and the plan of ``--preset``'s planner for the object (``cfjax.presets``), vmapped.

``--mujoco-steps N`` instead counts what MuJoCo's own solver (float64, the same caps) needs in
the plant under the default controller: Newton iterations and line-search evaluations of every
2 ms step, over N control steps of a duck z180 slide and of a cube x180 flip (seeds 0 and 1).
"""

import argparse
import time

import common
import jax
import jax.numpy as jnp
import numpy as np

from cfjax.loops import loop
from cfjax.core import model, report
from cfjax import tasks
from cfjax.sim.plant import Plant, mjx_control_step, mjx_plant
from cfjax.sim.queries import mjx_contacts
from cfjax.sim.scene import build_scene


class CountingPlant(Plant):
    """A plant that records, at each of MuJoCo's steps, its Newton iterations and the most
    line-search evaluations in one of them."""

    counts: list

    def substep(self):
        import mujoco

        super().substep()
        n = int(self.data.solver_niter[0])
        self.counts.append((n, max([self.data.solver[i].neval for i in range(min(n, mujoco.mjNSOLVER))], default=0)))


def mujoco_solver_counts(preset, obj, target, seed, steps):
    """(Newton iterations, most line-search evaluations) of every plant step of ``steps`` control
    steps under the default planner, from the protocol's start (the trial runs all the steps)."""
    scene = build_scene(obj)
    planner = tasks.make_planner(scene, target, preset)

    task, mpc = planner.task, planner.mpc
    plant = CountingPlant(scene)
    plant.counts = []
    plant.reset(scene.start_qpos(seed))
    batch = loop.stack([task])
    loop.run(scene, [plant], loop.MPCPolicy(scene, mpc, batch, [seed]), batch, steps, until_done=False)
    return np.array(plant.counts)


def mujoco_main(args, info):
    rows, out = [], []
    for task_name, obj, target in (("sliding", "duck", "z180"), ("reorient", "cube", "x180")):
        c = np.concatenate([mujoco_solver_counts(task_name, obj, target, seed, args.mujoco_steps) for seed in (0, 1)])
        pct = lambda a: [int(np.percentile(a, q)) for q in (50, 90, 99, 100)]
        out.append({"task": task_name, "object": obj, "target": target, "plant_steps": len(c),
                    "newton_iterations_p50_p90_p99_max": pct(c[:, 0]), "line_search_evals_p50_p90_p99_max": pct(c[:, 1])})
        rows.append((task_name, obj, target, len(c), *("/".join(map(str, v)) for v in list(out[-1].values())[-2:])))
    print("MuJoCo's own solver in the plant (caps 100 Newton iterations, 50 line-search), 2 seeds; p50/p90/p99/max")
    print(report.table(("task", "object", "target", "plant steps", "Newton iterations", "line-search evals"), rows))
    report.write_json(args.json, {"machine": info, "mujoco_steps": args.mujoco_steps, "rows": out})
    print(f"wrote {args.json}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="cube,duck")
    ap.add_argument("--batches", default="60,120")
    ap.add_argument("--caps", default="100:50,10:10", help="ITER:LS pairs; the first is the reference")
    ap.add_argument("--steps", type=int, default=50, help="control steps compared")
    ap.add_argument("--preset", default="sliding", help="reorient | sliding: the planner timed")
    ap.add_argument("--mujoco-steps", type=int, default=0, help="count MuJoCo's own solver iterations instead")
    ap.add_argument("--json", default="benchmarks/out/mjx_solver.json")
    args = ap.parse_args()
    from mujoco import mjx

    info = common.header()
    if args.mujoco_steps:
        return mujoco_main(args, info)
    caps = [tuple(map(int, c.split(":"))) for c in args.caps.split(",")]
    rows, out = [], []
    for obj in args.objects.split(","):
        scene = build_scene(obj)
        planner = tasks.make_planner(scene, preset=args.preset)

        task, mpc = planner.task, planner.mpc
        for batch in map(int, args.batches.split(",")):
            q0 = jnp.asarray(np.stack([scene.start_qpos(i) for i in range(batch)]))
            cmds = jnp.asarray(np.random.default_rng(1).normal(0, 0.2, (args.steps, batch, 7)), jnp.float32)
            query = jax.jit(jax.vmap(mjx_contacts(scene)))
            timed_query = common.timed(query, q0)
            contacts = query(q0)
            ps = jax.vmap(mpc.init)(jax.random.split(jax.random.PRNGKey(0), batch))
            x = model.State.from_mujoco(q0, jnp.zeros((batch, 13)))
            tb = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *jnp.shape(a))), task)
            plan = jax.jit(jax.vmap(lambda p, x, c, t: mpc.plan_fn(p, x, c, t)[0]))
            for part, (first, s) in (("contact query", timed_query), (f"plan ({args.preset})", common.timed(plan, ps, x, contacts, tb))):
                out.append({"object": obj, "batch": batch, "part": part, "ms": s, "compile_s": first})
                rows.append((obj, batch, part, f"{s['median']:.2f}", f"{s['p10']:.2f}", f"{s['p90']:.2f}", f"{first:.1f}", "-"))
                print(f"{obj}, batch {batch}, {part}: {rows[-1][3]} ms", flush=True)
            ref = None
            for it, ls in caps:
                mx = mjx_plant(scene, (it, ls))
                d = jax.jit(jax.vmap(lambda q: mjx.forward(mx, mjx.make_data(mx).replace(qpos=q))))(q0)

                control_step = jax.jit(jax.vmap(mjx_control_step(scene, mx)))

                t0 = time.perf_counter()
                jax.block_until_ready(control_step(d, cmds[0]))
                compile_s = time.perf_counter() - t0
                ts = []
                for u in cmds:
                    t0 = time.perf_counter()
                    d = jax.block_until_ready(control_step(d, u))
                    ts.append(1000 * (time.perf_counter() - t0))
                pos = np.asarray(d.qpos[:, 7:10])
                ref = pos if ref is None else ref
                dev = float(np.abs(pos - ref).max())
                s = report.spread(ts)
                out.append({"object": obj, "batch": batch, "part": f"plant {it}:{ls}", "iterations": it, "ls_iterations": ls,
                            "ms": s, "compile_s": compile_s, "max_object_pos_dev_m": dev})
                rows.append((obj, batch, f"plant {it}:{ls}", f"{s['median']:.2f}", f"{s['p10']:.2f}",
                             f"{s['p90']:.2f}", f"{compile_s:.1f}", f"{dev:.1e}"))
                print(f"{obj}, batch {batch}, caps {it}:{ls}: {rows[-1][3]} ms per control step, "
                      f"object position off the first cap's by {dev:.1e} m", flush=True)
    substeps = round(scene.period / scene.plant.opt.timestep)
    print(f"one control step, vmapped, ms: the plant ({substeps} mjx.step in a scan) per solver cap ITER:LS, the contact "
          f"query, the plan; object position after {args.steps} steps against the first cap")
    print(report.table(("object", "batch", "part", "median", "p10", "p90", "compile s", "pos dev (m)"), rows))
    report.write_json(args.json, {"machine": info, "steps": args.steps, "rows": out})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
