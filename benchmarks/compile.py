"""Compile time of the planner and of a small sweep (mjx for one object and for two compiled at
once, and the machine's default backend), cold and with the persistent cache.

    python benchmarks/compile.py [--only WORDS] [--warm N] [--against DIR] [--json PATH]

Each measurement is a fresh process: ``cold`` with an empty cache folder, ``warm`` a later process
reading the cache the first one wrote (``--warm N``: N of them, their median and range), ``off``
with ``CFJAX_COMPILATION_CACHE=0``. ``--against DIR`` measures another cfjax as well (a folder
holding its ``cfjax`` package, e.g. from ``git archive BASE cfjax | tar -x -C DIR``), each process
of it right after this one's, so that the two are compared on one machine at one time.
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

PLAN = """
import time, cfjax, jax, jax.numpy as jnp
from cfjax import model, presets
from cfjax.queries import MujocoContacts
from cfjax.scene import build_scene
s = build_scene("cube"); q = s.initial_qpos()
x = model.State.from_mujoco(jnp.asarray(q), jnp.zeros(13)); c = MujocoContacts(s)(q)
task, mpc = presets.build(s, "z+90", "sliding"); ps = mpc.init(jax.random.PRNGKey(0))
t = time.perf_counter(); mpc.plan(ps, x, c, task)[0].block_until_ready(); print(time.perf_counter() - t)
"""
SWEEP = """
import cfjax
from cfjax import sweep
out = sweep.run(objects={objects!r}, targets=["z+90"], trials=2, steps=25, backend={backend!r}, progress=False)
print(out["compile_s"])
"""


#: The folder holding this checkout's cfjax package.
HERE = Path(__file__).resolve().parents[1]


def measure(code, cache_dir, enabled=True, source=HERE):
    """Seconds the snippet ``code`` prints, run in a fresh process with the cache folder
    ``cache_dir`` (on or off) and the ``cfjax`` of the folder ``source``."""
    env = os.environ | {"CFJAX_CACHE_DIR": cache_dir, "CFJAX_COMPILATION_CACHE": "1" if enabled else "0",
                        "PYTHONPATH": os.pathsep.join(filter(None, [str(source), os.environ.get("PYTHONPATH")]))}
    # run in the cache folder: `python -c` looks in its working folder first, which would shadow `source`
    res = subprocess.run([sys.executable, "-c", code], env=env, cwd=cache_dir, capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default="benchmarks/out/compile.json")
    ap.add_argument("--only", default=None, help="measure only what names these words (e.g. 'MJX sweep (first')")
    ap.add_argument("--warm", type=int, default=1, help="warm processes per measurement (their median is reported)")
    ap.add_argument("--against", default=None, metavar="DIR", help="another cfjax (a folder holding its package), measured in turn")
    args = ap.parse_args()
    if args.warm < 1:
        ap.error(f"--warm must be at least 1, got {args.warm}")
    if args.against is not None and not (Path(args.against) / "cfjax" / "__init__.py").is_file():
        ap.error(f"--against {args.against!r} holds no cfjax package (DIR/cfjax/__init__.py)")
    import common
    from cfjax import report, sweep

    info = common.header()
    sources = {"this": HERE} | ({} if args.against is None else {"against": Path(args.against).resolve()})
    out = {}
    default = sweep.default_backend()
    for name, code in (("planner (hybrid, first plan call)", PLAN),
                       ("MJX sweep (first chunk)", SWEEP.format(objects=["cube"], backend="mjx")),
                       ("MJX sweep, two objects compiled at once", SWEEP.format(objects=["cube", "duck"], backend="mjx")),
                       (f"sweep, default backend here ({default}; first steps)", SWEEP.format(objects=["cube"], backend=None))):
        if args.only and args.only not in name:
            continue
        with tempfile.TemporaryDirectory() as d:
            folders = {k: tempfile.mkdtemp(dir=d) for k in sources}
            runs = {k: {"off": measure(code, folders[k], False, src), "warm_s": []} for k, src in sources.items()}
            for k, src in sources.items():
                runs[k]["cold"] = measure(code, folders[k], True, src)
            for _ in range(args.warm):
                for k, src in sources.items():
                    runs[k]["warm_s"].append(measure(code, folders[k], True, src))
        for k, r in runs.items():
            r["warm"] = report.spread(r["warm_s"])["median"]
            out[name if k == "this" else f"{name} [--against]"] = r
            print(f"{name}{'' if k == 'this' else ' [--against]'}: off {r['off']:.1f} s, cold {r['cold']:.1f} s, "
                  f"warm {r['warm']:.2f} s [{min(r['warm_s']):.2f}, {max(r['warm_s']):.2f}]", flush=True)
    rows = [(k, f"{v['off']:.1f}", f"{v['cold']:.1f}", f"{v['warm']:.2f} [{min(v['warm_s']):.2f}, {max(v['warm_s']):.2f}]")
            for k, v in out.items()]
    print(report.table(["what", "cache off (s)", "cold cache (s)", "warm cache: median [min, max] (s)"], rows))
    report.write_json(args.json, {"machine": info, "args": vars(args), "compile_s": out})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
