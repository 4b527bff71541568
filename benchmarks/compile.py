"""Compile time of the planner and of a small sweep (mjx for one object and for two compiled at
once, and the machine's default backend), cold and with the persistent cache.

    python benchmarks/compile.py [--only WORDS] [--protocol] [--modes off,cold,warm] [--warm N]
                                 [--against DIR] [--json PATH]

Each measurement is a fresh process: ``cold`` with an empty cache folder, ``warm`` a later process
reading the cache the first one wrote (``--warm N``: N of them, their median and range), ``off``
with ``CFJAX_COMPILATION_CACHE=0``; ``--modes`` picks which (``warm`` needs ``cold``). Each gives
the compilation the snippet reports and the whole process's wall time (Python and JAX starting,
the setup, the compilation and the first steps): what a user waits for. ``--protocol`` adds the
paper's fifteen rows as one ``mjx`` sweep, 20 trials each, one control step (minutes per process
on a CPU). ``--against DIR`` measures another cfjax as well (a folder holding its ``cfjax``
package, e.g. from ``git archive BASE cfjax | tar -x -C DIR``), each process of it right after
this one's, so that the two are compared on one machine at one time.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PLAN = """
import time, cfjax, jax, jax.numpy as jnp
from cfjax.core import model, presets
from cfjax.sim.queries import MujocoContacts
from cfjax.sim.scene import build_scene
s = build_scene("cube"); q = s.initial_qpos()
x = model.State.from_mujoco(jnp.asarray(q), jnp.zeros(13)); c = MujocoContacts(s)(q)
planner = tasks.make_planner(s, "z+90", "sliding"); task, mpc = planner.task, planner.mpc; ps = mpc.init(jax.random.PRNGKey(0))
t = time.perf_counter(); mpc.plan(ps, x, c, task)[0].block_until_ready(); print(time.perf_counter() - t)
"""
SWEEP = """
import cfjax
from cfjax.loops import sweep
out = sweep.run(objects={objects!r}, targets=["z+90"], trials=2, steps=25, backend={backend!r}, progress=False)
print(out["compile_s"])
"""
PROTOCOL = """
import cfjax
from cfjax.loops import sweep
out = sweep.run(move="all", trials=20, seed=100, steps=1, backend="mjx", progress=False)
print(out["compile_s"])
"""
#: What a measurement may be; ``warm`` reads the cache its ``cold`` wrote.
MODES = ("off", "cold", "warm")


#: The folder holding this checkout's cfjax package.
HERE = Path(__file__).resolve().parents[1]


def measure(code, cache_dir, enabled=True, source=HERE):
    """(the seconds the snippet ``code`` prints, the process's wall seconds), run in a fresh
    process with the cache folder ``cache_dir`` (on or off) and the ``cfjax`` of the folder
    ``source``."""
    env = os.environ | {"CFJAX_CACHE_DIR": cache_dir, "CFJAX_COMPILATION_CACHE": "1" if enabled else "0",
                        "PYTHONPATH": os.pathsep.join(filter(None, [str(source), os.environ.get("PYTHONPATH")]))}
    # run in the cache folder: `python -c` looks in its working folder first, which would shadow `source`
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", code], env=env, cwd=cache_dir, capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1]), time.perf_counter() - t0


def _cell(m) -> str:
    """A measurement's compile and process seconds: the median, and its range over several."""
    fmt = lambda xs, med: f"{med:.1f}" if len(xs) == 1 else f"{med:.2f} [{min(xs):.2f}, {max(xs):.2f}]"
    return f"{fmt(m['compile_s'], m['compile'])} / {fmt(m['process_s'], m['process'])}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default="benchmarks/out/compile.json")
    ap.add_argument("--only", default=None, help="measure only what names these words (e.g. 'MJX sweep (first')")
    ap.add_argument("--protocol", action="store_true", help="also the paper's fifteen rows as one mjx sweep (one step)")
    ap.add_argument("--modes", default=",".join(MODES), help="which of off, cold, warm to measure")
    ap.add_argument("--warm", type=int, default=1, help="warm processes per measurement (their median is reported)")
    ap.add_argument("--against", default=None, metavar="DIR", help="another cfjax (a folder holding its package), measured in turn")
    args = ap.parse_args()
    if args.warm < 1:
        ap.error(f"--warm must be at least 1, got {args.warm}")
    modes = args.modes.split(",")
    if not set(modes) <= set(MODES) or ("warm" in modes and "cold" not in modes):
        ap.error(f"--modes takes some of {','.join(MODES)} (warm with cold), got {args.modes!r}")
    if args.against is not None and not (Path(args.against) / "cfjax" / "__init__.py").is_file():
        ap.error(f"--against {args.against!r} holds no cfjax package (DIR/cfjax/__init__.py)")
    import common
    from cfjax.core import report
    from cfjax.loops import sweep

    info = common.header()
    sources = {"this": HERE} | ({} if args.against is None else {"against": Path(args.against).resolve()})
    out = {}
    default = sweep.default_backend()
    entries = [("planner (hybrid, first plan call)", PLAN),
               ("MJX sweep (first chunk)", SWEEP.format(objects=["cube"], backend="mjx")),
               ("MJX sweep, two objects compiled at once", SWEEP.format(objects=["cube", "duck"], backend="mjx")),
               (f"sweep, default backend here ({default}; first steps)", SWEEP.format(objects=["cube"], backend=None))]
    if args.protocol:
        entries.append(("the protocol, mjx (15 rows, 300 trials; first step)", PROTOCOL))
    for name, code in entries:
        if args.only and args.only not in name:
            continue
        with tempfile.TemporaryDirectory() as d:
            folders = {k: tempfile.mkdtemp(dir=d) for k in sources}
            runs = {k: {} for k in sources}
            for mode in modes:
                for _ in range(args.warm if mode == "warm" else 1):
                    for k, src in sources.items():
                        runs[k].setdefault(mode, []).append(measure(code, folders[k], mode != "off", src))
        for k, r in runs.items():
            label = name if k == "this" else f"{name} [--against]"
            out[label] = {}
            for mode, v in r.items():
                compile_s, process_s = (list(xs) for xs in zip(*v))
                out[label][mode] = {"compile_s": compile_s, "process_s": process_s, "compile": report.spread(compile_s)["median"],
                                    "process": report.spread(process_s)["median"]}
            print(f"{label}: " + ", ".join(f"{mode} {_cell(m)}" for mode, m in out[label].items()), flush=True)
    rows = [(k, *(_cell(v[mode]) for mode in modes)) for k, v in out.items()]
    print(report.table(["what", *(f"{mode}: compile / process s" for mode in modes)], rows))
    report.write_json(args.json, {"machine": info, "args": vars(args), "compile_s": out})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
