"""Objects nobody tuned for: generated bricks, prisms and irregular hulls (4–15 cm, 0.05–0.3 kg),
run with the default preset and the paper's criterion and the strict one.

    python benchmarks/untuned.py [--targets z+90,z180] [--trials 10] [--seed 100] [--backend mujoco] [--json PATH]

Each shape is written as a binary STL resting on its base in the file's pose (what ``cfjax run
--object PATH`` reads), then every (shape, target) row runs as one sweep (``cfjax.sweep.run``).
The shapes come from fixed seeds, so a rerun sweeps the same objects.
"""

import argparse
import tempfile
from pathlib import Path

import common
import numpy as np
from scipy.spatial import ConvexHull

from cfjax.core import report
from cfjax.loops import sweep
from cfjax.tasks.reorient import TABLE_HEADERS, table_row


def box(x, y, z):
    """(8, 3) corners of a box of sides x, y, z (m) on the plane z = 0."""
    return np.array([[sx * x / 2, sy * y / 2, sz * z] for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 1)])


def prism(n, radius, height, phase=0.0):
    """(2n, 3) a right prism over a regular n-gon of circumradius ``radius`` (m), lying on z = 0."""
    a = phase + 2 * np.pi * np.arange(n) / n
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    return np.r_[np.c_[ring, np.zeros(n)], np.c_[ring, np.full(n, height)]]


def lying_prism(length, side):
    """(6, 3) a triangular prism of equilateral cross-section ``side`` (m), lying on a rectangular face."""
    tri = np.array([[-side / 2, 0.0], [side / 2, 0.0], [0.0, side * np.sqrt(3) / 2]])
    return np.array([[x, u, v] for x in (-length / 2, length / 2) for u, v in tri])


def irregular(seed, base_radius, height):
    """A random hull: an irregular base polygon on z = 0 and random points above it (m)."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, 2 * np.pi, 7))
    base = np.c_[base_radius * rng.uniform(0.7, 1.0, 7)[:, None] * np.c_[np.cos(a), np.sin(a)], np.zeros(7)]
    top = np.c_[rng.uniform(-0.6, 0.6, (8, 2)) * base_radius, rng.uniform(0.4, 1.0, 8) * height]
    return np.r_[base, top]


#: name: (vertices (m), mass (kg)); sizes 4–15 cm, masses 0.05–0.3 kg.
SHAPES = {
    "brick_8x5x4": (box(0.08, 0.05, 0.04), 0.15),
    "slab_12x6x3": (box(0.12, 0.06, 0.03), 0.25),
    "bar_15x5x4": (box(0.15, 0.05, 0.04), 0.3),
    "cube_4": (box(0.04, 0.04, 0.04), 0.05),
    "triangular_prism": (lying_prism(0.10, 0.06), 0.1),
    "hexagonal_prism": (prism(6, 0.035, 0.05), 0.12),
    "irregular_a": (irregular(1, 0.045, 0.06), 0.2),
    "irregular_b": (irregular(2, 0.035, 0.05), 0.08),
}


def write_stl(path: Path, vertices) -> Path:
    """A binary STL of the convex hull of ``vertices``, centred over the origin in x and y."""
    v = np.asarray(vertices, float)
    v = v - np.r_[v[:, :2].mean(0), 0.0]
    hull = ConvexHull(v)
    tris = v[hull.simplices]
    outward = np.einsum("ij,ij->i", np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), hull.equations[:, :3]) > 0
    tris[~outward] = tris[~outward][:, ::-1]  # counter-clockwise seen from outside
    data = np.zeros(len(tris), dtype=[("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    data["normal"], data["v"] = hull.equations[:, :3], tris
    path.write_bytes(b"\0" * 80 + np.uint32(len(tris)).tobytes() + data.tobytes())
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--targets", default="z+90,z180")
    ap.add_argument("--shapes", default=",".join(SHAPES), help="comma-separated names of SHAPES")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100, help="seed of each row's first trial (tune on 0-19, report on 100+)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--backend", default="mujoco")
    ap.add_argument("--preset", default="reorient")
    ap.add_argument("--json", default="benchmarks/out/untuned.json")
    args = ap.parse_args()
    info = common.header()
    folder = Path(tempfile.mkdtemp(prefix="cfjax-shapes-"))
    objects = [(str(write_stl(folder / f"{n}.stl", SHAPES[n][0])), SHAPES[n][1]) for n in args.shapes.split(",")]
    out = sweep.run("sliding", objects, args.targets.split(","), args.trials, args.steps, args.backend,
                    seed=args.seed, preset=args.preset)
    report.write_json(args.json, out | {"machine": info, "shapes": {n: SHAPES[n][1] for n in args.shapes.split(",")}})
    print(f"wrote {args.json}")
    name = lambda r: Path(r["object"]).stem  # a sweep's rows name a mesh object by its path
    print(report.table(["object", "kg", "target", *TABLE_HEADERS],
                       [(name(r), SHAPES[name(r)][1], r["target"], *table_row(r)) for r in out["rows"]]))
    strict = [o["success_strict"] for r in out["rows"] for o in r["outcomes"]]
    paper = [o["success"] for r in out["rows"] for o in r["outcomes"]]
    print(f"{len(paper)} trials, seeds {args.seed}-{args.seed + args.trials - 1}, preset {args.preset}: success "
          f"{100 * np.mean(paper):.1f} %, strict {100 * np.mean(strict):.1f} %; {out['run_s']:.0f} s stepping")


if __name__ == "__main__":
    main()
