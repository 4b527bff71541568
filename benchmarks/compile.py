"""Compile time of the planner and of a small sweep (mjx for one object and for two compiled at
once, and the machine's default backend), cold and with the persistent cache.

    python benchmarks/compile.py [--only WORDS] [--json PATH]

Each measurement is a fresh process: ``cold`` with an empty cache folder, ``warm`` a second process
reading the cache the first one wrote, ``off`` with ``CFJAX_COMPILATION_CACHE=0``.
"""

import argparse
import os
import subprocess
import sys
import tempfile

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


def measure(code, cache_dir, enabled=True):
    env = os.environ | {"CFJAX_CACHE_DIR": cache_dir, "CFJAX_COMPILATION_CACHE": "1" if enabled else "0"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default="benchmarks/out/compile.json")
    ap.add_argument("--only", default=None, help="measure only what names these words (e.g. 'MJX sweep (first')")
    args = ap.parse_args()
    import common
    from cfjax import report, sweep

    info = common.header()
    out = {}
    default = sweep.default_backend()
    for name, code in (("planner (hybrid, first plan call)", PLAN),
                       ("MJX sweep (first chunk)", SWEEP.format(objects=["cube"], backend="mjx")),
                       ("MJX sweep, two objects compiled at once", SWEEP.format(objects=["cube", "duck"], backend="mjx")),
                       (f"sweep, default backend here ({default}; first steps)", SWEEP.format(objects=["cube"], backend=None))):
        if args.only and args.only not in name:
            continue
        with tempfile.TemporaryDirectory() as d:
            out[name] = {"off": measure(code, d, enabled=False), "cold": measure(code, d), "warm": measure(code, d)}
        print(f"{name}: off {out[name]['off']:.1f} s, cold {out[name]['cold']:.1f} s, warm {out[name]['warm']:.1f} s")
    rows = [(k, f"{v['off']:.1f}", f"{v['cold']:.1f}", f"{v['warm']:.1f}") for k, v in out.items()]
    print(report.table(["what", "cache off (s)", "cold cache (s)", "warm cache (s)"], rows))
    report.write_json(args.json, {"machine": info, "compile_s": out})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
