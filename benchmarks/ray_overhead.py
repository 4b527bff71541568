"""Sweeps on Ray, measured on a local cluster here, and what larger ones would take.

    python benchmarks/ray_overhead.py [--workers 2] [--tasks 200] [--trials 8] [--shard-size 4] [--steps 200]
        [--gpu-sweep benchmarks/data/sweep_h200_mjx_all.json] [--json PATH]

1. Ray's own cost: a local cluster's start, then a task that does nothing, ``--tasks`` times one
   after another (the round trip: medians with spread) and ``--tasks`` at once (tasks per second).
2. A sweep (the cube's sliding z+90 and z180, the sliding preset, the MuJoCo plant) in one process
   with batches of ``--shard-size``, then on Ray in shards of that size: wall times, each shard's
   compile time in its worker (a worker's first shard compiles; later ones read JAX's persistent
   cache) and whether every trial's outcome is the same; and in one process with batches twice
   as large, which plans the same trials with other rounding.
3. On paper: from a single-GPU sweep's measured throughput and compilation (``--gpu-sweep``, a
   ``cfjax sweep --json`` of a GPU run) and the per-shard costs of part 2, what 10⁵ and 10⁶ trials
   would take on 1, 8 and 64 GPUs, one shard per GPU at a time:
   ``compile + ceil(shards / GPUs) × (shard's stepping + cached compile + task overhead)``.
"""

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import common
import ray

from cfjax.loops import ray_sweep, sweep
from cfjax.core import report

SELECTION = dict(move="sliding", objects=["cube"], targets=["z+90", "z180"], backend="mujoco", preset="sliding")
TRIALS = (10**5, 10**6)
GPUS = (1, 8, 64)


def task_overhead(workers: int, n: int) -> dict:
    """Ray's start (s), a no-op task's round trip (ms) and no-op tasks per second, on a local cluster."""
    t0 = time.perf_counter()
    ray_sweep.start(num_cpus=workers)
    start_s = time.perf_counter() - t0

    @ray.remote(num_cpus=1)
    def noop(x):
        return x

    ray.get([noop.remote(i) for i in range(4 * workers)])  # the workers are up
    trips = []
    for i in range(n):
        t = time.perf_counter()
        ray.get(noop.remote(i))
        trips.append(1000 * (time.perf_counter() - t))
    t = time.perf_counter()
    ray.get([noop.remote(i) for i in range(n)])
    per_s = n / (time.perf_counter() - t)
    ray.shutdown()
    return {"start_s": start_s, "round_trip_ms": report.spread(trips), "tasks_per_s": per_s}


def sweeps(trials: int, shard: int, steps: int, workers: int) -> dict:
    """The same sweep in one process (batches of ``shard``) and on Ray (shards of ``shard``)."""
    sel = SELECTION | {"trials": trials, "steps": steps}
    t = time.perf_counter()
    local = sweep.run(**sel, batch_size=shard, progress=False)
    local_s = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        on_ray = ray_sweep.run(sweep.prepare(**sel)[0], shard, Path(d) / "shards", num_cpus=workers, progress=False)
        ray_s = time.perf_counter() - t
        records = [json.loads((Path(d) / "shards" / f"shard-{i:05d}.json").read_text()) for i in range(len(on_ray["shards"]))]
    first = {}  # worker process -> its first shard
    for i, r in sorted(enumerate(records), key=lambda ir: ir[1]["started"]):
        first.setdefault(r["pid"], i)
    cold = [r["timing"]["compile_s"] for i, r in enumerate(records) if first[r["pid"]] == i]
    warm = [r["timing"]["compile_s"] for i, r in enumerate(records) if first[r["pid"]] != i]
    key = lambda out: {(r["target"], o["seed"]): o for r in out["rows"] for o in r["outcomes"]}
    a, b = key(local), key(on_ray)
    wider = key(sweep.run(**sel, batch_size=2 * shard, progress=False))  # the same trials, planned two batches at once
    return {"selection": sel, "shard_size": shard, "local_wall_s": local_s, "ray_wall_s": ray_s,
            "local_batches": local["batches"], "ray_shards": [{**r["timing"], "wall_s": r["wall_s"], "pid": r["pid"]} for r in records],
            "compile_first_in_worker_s": report.spread(cold), "compile_cached_s": report.spread(warm),
            "shard_wall_s": report.spread([r["wall_s"] for r in records]),
            "trials": len(a), "identical": sum(a[k] == b.get(k) for k in a), "failed_shards": on_ray["failed_shards"],
            "identical_at_twice_the_batch": sum(a[k] == wider[k] for k in a),
            "final_pos_err_change_at_twice_the_batch_m": max(abs(a[k]["final_pos_err"] - wider[k]["final_pos_err"]) for k in a)}


def estimate(gpu_sweep: dict, cached_compile_s: float, overhead_s: float) -> dict:
    """Hours for each of :data:`TRIALS` on each of :data:`GPUS`, shards the size of the GPU sweep."""
    shard = sum(b["trials"] for b in gpu_sweep["batches"])  # stepped at once on one card
    per_shard = gpu_sweep["run_s"] + cached_compile_s + overhead_s
    rows = []
    for n in TRIALS:
        shards = math.ceil(n / shard)
        for g in GPUS:
            waves = math.ceil(shards / g)
            total = gpu_sweep["compile_s"] + waves * per_shard
            rows.append({"trials": n, "gpus": g, "shards": shards, "waves": waves, "hours": total / 3600,
                         "compile_share": gpu_sweep["compile_s"] / total, "efficiency": shards / (waves * g)})
    # more GPUs than this and the one cold compilation is over half the time
    half = {n: math.ceil(n / shard) * per_shard / gpu_sweep["compile_s"] for n in TRIALS}
    return {"device": gpu_sweep["device"], "shard_trials": shard, "shard_stepping_s": gpu_sweep["run_s"],
            "cold_compile_s": gpu_sweep["compile_s"], "per_shard_s": per_shard, "rows": rows,
            "gpus_where_compile_is_half": half}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--trials", type=int, default=8, help="trials per target (seeds 0..N-1)")
    ap.add_argument("--shard-size", type=int, default=4)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--gpu-sweep", default=str(Path(__file__).parent / "data" / "sweep_h200_mjx_all.json"))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    info = common.header()
    print(f"ray {ray.__version__}, {args.workers} workers", flush=True)

    over = task_overhead(args.workers, args.tasks)
    sw = sweeps(args.trials, args.shard_size, args.steps, args.workers)
    gpu = json.loads(Path(args.gpu_sweep).read_text())
    est = estimate(gpu, sw["compile_cached_s"]["median"], over["round_trip_ms"]["median"] / 1000)
    out = {"machine": info, "ray": ray.__version__, "workers": args.workers, "overhead": over, "sweep": sw,
           "estimate": est, "gpu_sweep": Path(args.gpu_sweep).name}
    if args.json:
        report.write_json(args.json, out)

    rt = over["round_trip_ms"]
    print(f"local Ray start {over['start_s']:.1f} s; a no-op task's round trip {rt['median']:.2f} ms "
          f"[p10 {rt['p10']:.2f}, p90 {rt['p90']:.2f}]; {over['tasks_per_s']:.0f} no-op tasks/s")
    print(f"sweep of {sw['trials']} trials in shards of {sw['shard_size']}: one process {sw['local_wall_s']:.1f} s, "
          f"Ray {sw['ray_wall_s']:.1f} s (its start included); identical outcomes {sw['identical']}/{sw['trials']}")
    print(f"  in one process with batches of {2 * sw['shard_size']}: {sw['identical_at_twice_the_batch']}/{sw['trials']} "
          f"outcomes identical, final position errors up to {1000 * sw['final_pos_err_change_at_twice_the_batch_m']:.2f} mm apart")
    c, w = sw["compile_first_in_worker_s"], sw["compile_cached_s"]
    print(f"  a shard's compile: first in its worker {c['median']:.2f} s, later {w['median']:.2f} s (median); "
          f"shard wall {sw['shard_wall_s']['median']:.2f} s")
    print(f"\non paper, from {est['device']} ({Path(args.gpu_sweep).name}): shards of {est['shard_trials']} trials, "
          f"{est['shard_stepping_s']:.1f} s stepping each, one cold compile of {est['cold_compile_s']:.0f} s")
    print(report.table(["trials", "GPUs", "shards", "waves", "hours", "compile share", "efficiency"],
                       [(f"{r['trials']:.0e}", r["gpus"], r["shards"], r["waves"], f"{r['hours']:.2f}",
                         f"{100 * r['compile_share']:.0f} %", f"{100 * r['efficiency']:.0f} %") for r in est["rows"]]))
    for n, g in est["gpus_where_compile_is_half"].items():
        print(f"  {n:.0e} trials: beyond {g:.0f} GPUs the cold compilation is over half the time")


if __name__ == "__main__":
    main()
