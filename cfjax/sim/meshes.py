"""A user's mesh file read and checked: STL (binary or ASCII), OBJ or PLY, in any unit.

:func:`read` loads a file with trimesh (its vertices as written: nothing merged or reordered),
scales it, and refuses what cannot be an object before any model is built: a missing or empty
file, one that is not a mesh, non-finite vertices, a flat (zero-volume) shape, a scale that is not
a positive number. :func:`stl` gives MuJoCo the mesh as binary STL, the one form every format
becomes; :func:`volume` is what a density multiplies.
"""

from pathlib import Path

import numpy as np

from cfjax.core.checks import InvalidInput, positive

#: The mesh formats cfjax reads.
FORMATS = (".stl", ".obj", ".ply")


def read(path: Path, scale: float = 1.0):
    """The ``trimesh.Trimesh`` in ``path`` with its vertices times ``scale`` (0.001 for a file in
    millimetres). Refused, naming the file: see the module docstring."""
    import trimesh

    scale = positive("scale", scale)
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise InvalidInput(f"mesh file {str(path)!r}: cfjax reads {', '.join(FORMATS)}, not {path.suffix or 'no suffix'!r}")
    if not path.is_file():
        raise InvalidInput(f"mesh file {str(path)!r} does not exist")
    if path.stat().st_size == 0:
        raise InvalidInput(f"mesh file {str(path)!r} is empty")
    try:
        mesh = trimesh.load(path, file_type=path.suffix.lower()[1:], force="mesh", process=False)
    except Exception as e:  # trimesh raises what its parsers raise
        raise InvalidInput(f"mesh file {str(path)!r} is not a {path.suffix[1:].upper()} mesh ({type(e).__name__}: {e})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), float)
    if len(getattr(mesh, "faces", ())) == 0 or len(vertices) < 4:
        raise InvalidInput(f"mesh file {str(path)!r} holds no surface (no triangles)")
    if not np.all(np.isfinite(vertices)):
        raise InvalidInput(f"mesh file {str(path)!r} has {int(np.sum(~np.isfinite(vertices).all(1)))} non-finite vertices")
    mesh = trimesh.Trimesh(vertices * scale, np.asarray(mesh.faces), process=False)
    if _hull_volume(mesh) <= 1e-12 * np.ptp(mesh.vertices, axis=0).max() ** 3:
        raise InvalidInput(f"mesh file {str(path)!r} is flat: its convex hull has no volume")
    return mesh


def _hull_volume(mesh) -> float:
    try:
        return float(mesh.convex_hull.volume)
    except Exception:  # qhull refuses a flat point set
        return 0.0


def volume(mesh) -> float:
    """The solid's volume (m³): the mesh's own where it is watertight, else its convex hull's."""
    return float(mesh.volume) if mesh.is_watertight else _hull_volume(mesh)


def stl(mesh) -> bytes:
    """``mesh`` as binary STL."""
    return mesh.export(file_type="stl")
