"""The tables of ``benchmarks/RESULTS.md`` (and the README) that restate a data file, rendered from it.

A rendered table sits between ``<!-- table NAME -->`` and ``<!-- end -->``; this script replaces
each with the table :data:`TABLES` makes from its data file, so no figure is copied by hand::

    python benchmarks/tables.py            # rewrite the rendered tables
    python benchmarks/tables.py --check    # exit 1, naming them, where one is stale
"""

import argparse
import json
import re
import sys
from pathlib import Path

HERE = Path(__file__).parent
RESULTS = HERE / "RESULTS.md"
#: The documents whose rendered tables this script keeps.
DOCUMENTS = (RESULTS, HERE.parent / "README.md")
#: The paper's success per (move, object) row and flip (Tables I–II).
PAPER = {("sliding", "cube"): "98.3 %", ("sliding", "duck"): "90.0 %", ("sliding", "teapot"): "78.3 %",
         "x+90": "90 %", "x-90": "65 %", "x180": "75 %", "y+90": "85 %", "y-90": "75 %", "y180": "70 %"}


def _load(name: str) -> dict:
    """The data file ``name``; ``A+B``: A's fields, with the rows of both."""
    parts = []
    for part in name.split("+"):
        with open(HERE / "data" / part) as f:
            parts.append(json.load(f))
    return parts[0] if len(parts) == 1 else parts[0] | {"rows": [r for d in parts for r in d["rows"]]}


def _move(r: dict) -> str:
    return r.get("move", r.get("task"))  # rows written before a row named its move ``move``


def _pct(x) -> str:
    return f"{100 * x:.0f}"


def _pm(m, s, digits=3) -> str:
    return "–" if m is None else f"{m:.{digits}f} ± {s:.{digits}f}"


def _markdown(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join("---" for _ in headers) + " |"]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def reorient_rows(name: str) -> str:
    """Success / strict and Table I's precision per row of a reorientation sweep, with the paper's figure."""
    d = _load(name)
    rows = [(_move(r), r["object"], r["target"], PAPER.get(r["target"], PAPER.get((_move(r), r["object"]), "–")),
             r["trials"], f"{_pct(r['success_rate'])} / {_pct(r['success_rate_strict'])}",
             _pm(r["pos_err_mean"], r["pos_err_std"]), _pm(r["quat_err_mean"], r["quat_err_std"]),
             "–" if r["steps_mean"] is None else f"{r['steps_mean']:.0f}") for r in d["rows"]]
    return _markdown(["move", "object", "target", "the paper", "trials", "success / strict %", "‖p − p_ref‖ (m)",
                      "1 − (q·q_ref)²", "steps"], rows)


def untuned(name: str) -> str:
    """Success / strict per generated shape and target."""
    d = _load(name)
    rows = [(Path(r["object"]).stem, r["target"], r["trials"], f"{_pct(r['success_rate'])} / {_pct(r['success_rate_strict'])}",
             _pm(r["pos_err_mean"], r["pos_err_std"])) for r in d["rows"]]
    return _markdown(["shape", "target", "trials", "success / strict %", "‖p − p_ref‖ (m)"], rows)


def carry(name: str) -> str:
    """Carry's planner against the tracker per speed: success, slip and the tray's peak tilt."""
    d = _load(name)
    rows = [(r["target"], r["controller"], r["trials"], _pct(r["success_rate"]), f"{1000 * r['slip_mean']:.1f}",
             f"{1000 * r['slip_max']:.1f}", f"{r['tray_tilt_deg_mean']:.1f}") for r in d["rows"]]
    return _markdown(["path", "controller", "trials", "success %", "slip mean (mm)", "slip max (mm)", "tray's peak tilt (°)"],
                     rows)


def carry_speeds(name: str) -> str:
    """The tracker alone along the line at each duration: where a level tray lets the cube slip."""
    d = _load(name)
    from cfjax.tasks.carry import line_peak_acceleration

    peak = lambda goal: line_peak_acceleration(float(goal.split("@")[1]))
    rows = [(r["target"], f"{peak(r['target']):.1f}", r["trials"], _pct(r["success_rate"]), f"{1000 * r['slip_mean']:.1f}",
             f"{1000 * r['slip_max']:.1f}") for r in d["tracker"]]
    return _markdown(["path", "peak acceleration (m/s²)", "trials", "success %", "slip mean (mm)", "slip max (mm)"], rows)


def any_frame(name: str) -> str:
    """Per shape: its slides' and its flip's success / strict (%), ‖p − p_ref‖ of the flip (m)."""
    d = _load(name)
    shapes = {}
    for r in d["rows"]:
        shapes.setdefault(r["object"], {})[r["target"] if _move(r) == "sliding" else "flip"] = r
    cell = lambda r: "–" if r is None else f"{_pct(r['success_rate'])} / {_pct(r['success_rate_strict'])}"
    rows = [(o, cell(t.get("z+90")), cell(t.get("z180")), cell(t.get("flip")),
             "–" if "flip" not in t else _pm(t["flip"]["pos_err_mean"], t["flip"]["pos_err_std"])) for o, t in shapes.items()]
    return _markdown(["shape", "z+90", "z180", "flip (the nearest pose)", "flip ‖p − p_ref‖ (m)"], rows)


def prediction(name: str) -> str:
    """Each CF model's median 10-step error on the logged motion (mm / °), per object."""
    res = _load(name)["results"]
    labels = [k for k in next(iter(res.values())) if k != "segments"]
    rows = [(o, r["segments"], *(f"{r[k]['final_position_mm']:.2f} / {r[k]['final_orientation_deg']:.2f}" for k in labels))
            for o, r in res.items()]
    return _markdown(["object", "segments", *labels], rows)


#: Each rendered table: (how, its data file).
TABLES = {
    "protocol": (reorient_rows, "protocol_reorient_cpu_mujoco_seeds100.json"),
    "cube24": (reorient_rows, "cube24_cpu_mujoco_seeds100.json"),
    "untuned": (untuned, "untuned_cpu_mujoco_seeds100.json"),
    "carry": (carry, "carry_cpu_seeds100.json"),
    "carry_speeds": (carry_speeds, "carry_speeds_cpu_seeds0.json"),
    "any_frame": (any_frame, "any_frame_slides_cpu_seeds100.json+any_frame_flips_cpu_seeds100.json"),
    "prediction": (prediction, "prediction_cpu_seeds100.json"),
}
BLOCK = re.compile(r"^(<!-- table (\w+) -->\n)(.*?)^(<!-- end -->)$", re.S | re.M)


def render(text: str) -> tuple[str, list[str]]:
    """``text`` with every rendered table made afresh, and the names of those that changed."""
    changed = []

    def table(m):
        name = m.group(2)
        if name not in TABLES:
            raise SystemExit(f"RESULTS.md names a table {name!r} that tables.py does not make ({', '.join(TABLES)})")
        how, data = TABLES[name]
        files = " and ".join(f"`benchmarks/data/{part}`" for part in data.split("+"))
        new = f"Rendered from {files} by `benchmarks/tables.py`.\n\n{how(data)}\n"
        if new != m.group(3):
            changed.append(name)
        return m.group(1) + new + m.group(4)

    return BLOCK.sub(table, text), changed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only say whether a rendered table is stale")
    args = ap.parse_args()
    stale = False
    for doc in DOCUMENTS:
        new, changed = render(doc.read_text())
        stale |= bool(changed)
        if args.check:
            print(f"stale tables in {doc}: {', '.join(changed)} (run python benchmarks/tables.py)" if changed
                  else f"{doc}: every rendered table matches its data file")
        else:
            doc.write_text(new)
            print(f"rendered {', '.join(changed) or 'nothing new'} in {doc}")
    if args.check and stale:
        sys.exit(1)


if __name__ == "__main__":
    main()
