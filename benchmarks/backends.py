"""The sweep's two backends side by side: success per row from two sweep JSONs of the same seeds.

    cfjax sweep --task all --backend mjx --json mjx.json
    cfjax sweep --task all --backend mujoco --json mujoco.json
    python benchmarks/backends.py mjx.json mujoco.json [--json PATH]

The bar (issue "Batched success-rate sweeps"): every row within 10 points between the backends.
Rows are matched by (task, object, target) and must hold the same trials on both sides. A side
may be several sweeps, comma-separated (``sliding.json,flipping.json``); later files' rows win.
"""

import argparse
import json
import sys

from cfjax import report

BAR = 0.10


def row_key(r: dict) -> tuple:
    return r["task"], r["object"], r["target"]


def compare(a: dict, b: dict) -> list[dict]:
    """Rows of sweep ``a`` against the same rows of sweep ``b`` (success fractions and their gaps)."""
    rows_b = {row_key(r): r for r in b["rows"]}
    missing = [row_key(r) for r in a["rows"] if row_key(r) not in rows_b]
    if missing:
        raise SystemExit(f"rows of the first sweep missing from the second: {missing}")
    out = []
    for ra in a["rows"]:
        rb = rows_b[row_key(ra)]
        if ra["trials"] != rb["trials"]:
            raise SystemExit(f"{row_key(ra)}: {ra['trials']} trials against {rb['trials']}")
        out.append({"task": ra["task"], "object": ra["object"], "target": ra["target"], "trials": ra["trials"],
                    "a": ra["success_rate"], "b": rb["success_rate"],
                    "a_strict": ra["success_rate_strict"], "b_strict": rb["success_rate_strict"],
                    "gap": abs(ra["success_rate"] - rb["success_rate"])})
    return out


def load(paths: str) -> dict:
    """One side: the sweeps at the comma-separated ``paths``, their rows together."""
    sweeps = []
    for path in paths.split(","):
        with open(path) as f:
            sweeps.append(json.load(f))
    rows = {row_key(r): r for sw in sweeps for r in sw["rows"]}
    return sweeps[0] | {"rows": list(rows.values())}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("first", help="sweep JSON (e.g. the mjx backend)")
    ap.add_argument("second", help="sweep JSON of the same seeds (e.g. the mujoco backend)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    a, b = load(args.first), load(args.second)
    rows = compare(a, b)
    pct = lambda x: f"{100 * x:.1f} %"
    print(f"{a['backend']} on {a['device']}  vs  {b['backend']} on {b['device']}")
    print(report.table(
        ["task", "object", "target", "trials", a["backend"], b["backend"], "gap", "strict " + a["backend"], "strict " + b["backend"]],
        [[r["task"], r["object"], r["target"], r["trials"], pct(r["a"]), pct(r["b"]), f"{100 * r['gap']:.1f}",
          pct(r["a_strict"]), pct(r["b_strict"])] for r in rows]))
    worst = max(r["gap"] for r in rows)
    print(f"largest gap {100 * worst:.1f} points (bar: {100 * BAR:.0f}): {'met' if worst <= BAR + 1e-9 else 'NOT met'}")
    if args.json:
        report.write_json(args.json, {"first": args.first, "second": args.second, "rows": rows, "largest_gap": worst})
    return 0 if worst <= BAR + 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
