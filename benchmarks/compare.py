"""Two sweeps of the same seeds side by side: success per row, and the trials whose outcome differs.

    cfjax sweep --move all --backend mjx --json mjx.json
    cfjax sweep --move all --backend mujoco --json mujoco.json
    python benchmarks/compare.py mjx.json mujoco.json [--bar 0.10] [--json PATH]

Two backends (``mjx`` against ``mujoco``: every row should be within ``--bar``, 10 points), or two
versions of cfjax on one backend (``--bar 0``: every trial should have the same outcome). Rows are
matched by (move, object, target) and must hold the same trials on both sides; trials by seed,
their outcome being success, strict success and the steps to each. A side may be several sweeps,
comma-separated (``sliding.json,flipping.json``); later files' rows win.
"""

import argparse
import json
import sys

from cfjax.core import report

OUTCOME = ("success", "success_strict", "steps", "steps_strict")


def row_key(r: dict) -> tuple:
    """(move, object, target); sweeps written before rows named their move ``task``."""
    return r.get("move", r.get("task")), r["object"], r["target"]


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
        trials_b = {o["seed"]: o for o in rb["outcomes"]}
        differ = [{"seed": o["seed"], **{k: (o[k], trials_b[o["seed"]][k]) for k in OUTCOME}}
                  for o in ra["outcomes"] if any(o[k] != trials_b[o["seed"]][k] for k in OUTCOME)]
        out.append({"move": row_key(ra)[0], "object": ra["object"], "target": ra["target"], "trials": ra["trials"],
                    "a": ra["success_rate"], "b": rb["success_rate"],
                    "a_strict": ra["success_rate_strict"], "b_strict": rb["success_rate_strict"],
                    "gap": abs(ra["success_rate"] - rb["success_rate"]), "differ": differ})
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
    ap.add_argument("--bar", type=float, default=0.10, help="largest gap in success per row (fraction)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    a, b = load(args.first), load(args.second)
    rows = compare(a, b)
    pct = lambda x: f"{100 * x:.1f} %"
    print(f"first: {args.first} ({a['backend']} on {a['device']})\nsecond: {args.second} ({b['backend']} on {b['device']})")
    print(report.table(
        ["move", "object", "target", "trials", "first", "second", "gap", "strict first", "strict second", "trials differing"],
        [[r["move"], r["object"], r["target"], r["trials"], pct(r["a"]), pct(r["b"]), f"{100 * r['gap']:.1f}",
          pct(r["a_strict"]), pct(r["b_strict"]), len(r["differ"])] for r in rows]))
    for r in rows:
        for d in r["differ"]:
            print(f"  {r['move']} {r['object']} {r['target']} seed {d['seed']}: "
                  + ", ".join(f"{k} {d[k][0]} -> {d[k][1]}" for k in OUTCOME if d[k][0] != d[k][1]))
    worst = max(r["gap"] for r in rows)
    differ = sum(len(r["differ"]) for r in rows)
    print(f"largest gap {100 * worst:.1f} points (bar: {100 * args.bar:.0f}): {'met' if worst <= args.bar + 1e-9 else 'NOT met'}; "
          f"{differ} of {sum(r['trials'] for r in rows)} trials differ in outcome")
    if args.json:
        report.write_json(args.json, {"first": args.first, "second": args.second, "rows": rows, "largest_gap": worst})
    return 0 if worst <= args.bar + 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
