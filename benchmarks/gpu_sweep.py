"""A task's protocol (the paper's by default) as a user runs it on a GPU host, and one trial's plan
on its CPU and its GPU.

    python benchmarks/gpu_sweep.py [--task reorient|in_hand] [--backends mjx,threads] [--presets auto,reorient]
                                   [--trials 20] [--seed 100] [--steps 500] [--plan-steps 150] [--out DIR] [--json PATH]

For each backend, ``cfjax sweep --task T --move all`` (the paper's fifteen rows by default; the
hand's seven with ``--task in_hand --steps 300``), for each of ``--presets`` (default: the task's
first), runs twice in fresh processes
sharing one cache folder: ``cold`` from an empty one, ``warm`` reading what the first wrote. Each
process is timed whole (Python and JAX starting, the scenes, the compilation, the stepping): what a
user waits for. Then ``cfjax run`` plans one trial (the cube, the task's :data:`PLAN_TARGET`, the
default planner) with ``--plan-device cpu`` and with ``--plan-device gpu``, one after the other on
the same machine. The sweeps' JSON files go to ``--out``; the per-row success of each run is
printed beside the others, for parity with the MuJoCo plant on the CPU (``benchmarks/compare.py``).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common
from cfjax.core import report

#: The cube's target per task for the single-plan timing: on the tray a flip (the default planner at
#: its longest horizon), in the hand the quarter turn its grasp makes.
PLAN_TARGET = {"reorient": "x+90", "in_hand": "z-90"}


def cli(args: list[str], cache: str) -> float | None:
    """Run ``python -m cfjax ARGS`` in a fresh process with the cache folder ``cache``; its wall
    seconds, or None (its output printed) where it failed, so that the other runs still report."""
    env = os.environ | {"CFJAX_CACHE_DIR": cache}
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "cfjax", *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode:
        print(f"cfjax {' '.join(args)} failed ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}", flush=True)
        return None
    return wall


def plans(out_dir: Path, device: str, steps: int, task: str) -> list[dict]:
    """One trial's plan times under ``cfjax run --plan-device cpu`` and ``gpu``, one after the other."""
    found = []
    with tempfile.TemporaryDirectory() as cache:
        for where in ("cpu", "gpu"):
            path = out_dir / f"run_{task}_{device}_plan_{where}.json"
            wall = cli(["run", "--task", task, "--object", "cube", "--target", PLAN_TARGET[task], "--steps", str(steps),
                        "--plan-device", where, "--json", str(path)], cache)
            if wall is None:
                continue
            r = json.loads(path.read_text())
            ms = r["plan_ms"]
            found.append({"asked": where, "plan_device": r["plan_device"], "plan_ms": ms, "process_s": wall})
            print(f"cfjax run --plan-device {where} ({r['plan_device']}): plan {ms['median']:.2f} ms "
                  f"[p10 {ms['p10']:.2f}, p90 {ms['p90']:.2f}] over {ms['n']} plans; process {wall:.1f} s", flush=True)
    return found


def sweeps(backend: str, preset: str | None, args, out_dir: Path, device: str, rows: dict) -> list[dict]:
    """The protocol on ``backend`` with ``preset`` (None: the task's first) from an empty cache,
    then warm; each row's success into ``rows``."""
    found, named = [], "" if preset is None else f"_{preset}"
    with tempfile.TemporaryDirectory() as cache:
        for mode in ("cold", "warm"):
            path = out_dir / f"protocol_{args.task}{named}_{device}_{backend}_seeds{args.seed}_{mode}.json"
            wall = cli(["sweep", "--task", args.task, "--move", "all", "--trials", str(args.trials), "--seed", str(args.seed),
                        "--steps", str(args.steps), "--backend", backend, "--json", str(path),
                        *(() if preset is None else ("--preset", preset))], cache)
            if wall is None:
                return found
            r = json.loads(path.read_text())
            count = lambda key: sum(round(x[key] * x["trials"]) for x in r["rows"])
            ok, strict, n = count("success_rate"), count("success_rate_strict"), sum(x["trials"] for x in r["rows"])
            found.append({"backend": backend, "preset": r["preset"], "cache": mode, "process_s": wall, "compile_s": r["compile_s"], "run_s": r["run_s"],
                          "trials_per_s": r["trials_per_s"], "successes": ok, "strict": strict, "trials": n,
                          "batches": r["batches"], "json": str(path)})
            for x in r["rows"]:
                rows.setdefault((x["move"], x["object"], x["target"]), {})[f"{backend} {r['preset']} {mode}"] = (
                    f"{round(x['success_rate'] * x['trials'])}/{round(x['success_rate_strict'] * x['trials'])}")
            print(f"{backend}, {r['preset']}, {mode} cache: process {wall:.1f} s, compile {r['compile_s']:.1f} s, stepping {r['run_s']:.1f} s, "
                  f"{r['trials_per_s']:.1f} trials/s, {ok}/{n} (strict {strict})", flush=True)
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="reorient", choices=sorted(PLAN_TARGET))
    ap.add_argument("--backends", default="threads,mjx")
    ap.add_argument("--presets", default=None, help="comma-separated presets of the task (default: its first)")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--plan-steps", type=int, default=150, help="control steps of the single trial whose plans are timed")
    ap.add_argument("--out", default="benchmarks/out", help="folder of the sweeps' and runs' JSON files")
    ap.add_argument("--json", default="benchmarks/out/gpu_sweep.json")
    args = ap.parse_args()
    info = common.header()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    device = info["device"].replace(" ", "_").lower()
    rows, result = {}, {"machine": info, "args": vars(args)}
    result["plans"] = plans(out_dir, device, args.plan_steps, args.task)
    result["sweeps"] = []
    for backend in args.backends.split(","):
        for preset in [None] if args.presets is None else args.presets.split(","):
            result["sweeps"] += sweeps(backend, preset, args, out_dir, device, rows)
        result["rows"] = [{"row": list(k), **v} for k, v in rows.items()]
        report.write_json(args.json, result)  # each backend's figures kept as they come
    print(report.table(["plan device", "plan ms: median [p10, p90]", "process s"],
                       [(p["plan_device"], f"{p['plan_ms']['median']:.2f} [{p['plan_ms']['p10']:.2f}, {p['plan_ms']['p90']:.2f}]",
                         f"{p['process_s']:.1f}") for p in result["plans"]]))
    print(report.table(["backend", "preset", "cache", "process s", "compile s", "stepping s", "trials/s", "success / strict"],
                       [(r["backend"], r["preset"], r["cache"], f"{r['process_s']:.1f}", f"{r['compile_s']:.1f}", f"{r['run_s']:.1f}",
                         f"{r['trials_per_s']:.1f}", f"{r['successes']}/{r['trials']} ({r['strict']})") for r in result["sweeps"]]))
    columns = list(dict.fromkeys(k for v in rows.values() for k in v))
    print(report.table(["move", "object", "target", *columns], [(*k, *(v.get(c, "") for c in columns)) for k, v in rows.items()]))
    report.write_json(args.json, result)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
