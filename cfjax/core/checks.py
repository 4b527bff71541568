"""Input validation: every error names the bad value."""

import os
import tempfile
from pathlib import Path

import numpy as np


class InvalidInput(ValueError):
    """An argument that cfjax refuses, with the reason in the message."""


#: The largest magnitude a float32 holds: JAX's default precision.
FLOAT32_MAX = float(np.finfo(np.float32).max)
FLOAT64_MAX = float(np.finfo(np.float64).max)


def finite(name: str, x, shape: tuple | None = None, float32: bool = False) -> np.ndarray:
    """Return ``x`` as a float array, checking its shape and that it holds no NaN/inf (with
    ``float32``: nothing beyond float32's range either, which would become inf in JAX)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise InvalidInput(f"{name} must be numeric, got {x!r}") from e
    if shape is not None and a.shape != tuple(shape):
        raise InvalidInput(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    limit = FLOAT32_MAX if float32 else FLOAT64_MAX
    if not np.abs(a).max(initial=0.0) <= limit:  # one reduction; NaN fails it too
        bad = ~(np.abs(a) <= limit)
        where = " in float32" if float32 else ""
        if a.ndim == 0:
            raise InvalidInput(f"{name} = {x!r} is non-finite{where}")
        raise InvalidInput(f"{name} contains non-finite values{where} at {np.argwhere(bad)[:3].tolist()}: {a}")
    return a


def positive(name: str, x) -> float:
    """Return ``x`` as a float, checking that it is finite and > 0."""
    v = float(finite(name, x, ()))
    if v <= 0:
        raise InvalidInput(f"{name} must be > 0, got {v}")
    return v


def fraction(name: str, x) -> float:
    """Return ``x`` as a float, checking that it is in (0, 1]."""
    v = float(finite(name, x, ()))
    if not 0 < v <= 1:
        raise InvalidInput(f"{name} must be in (0, 1], got {v}")
    return v


def unit_quaternion(name: str, q, tol: float = 1e-3) -> np.ndarray:
    """Check a (4,) wxyz quaternion has unit norm within ``tol``; return it renormalised."""
    q = finite(name, q, (4,))
    n = np.linalg.norm(q)
    if abs(n - 1.0) > tol:
        raise InvalidInput(f"{name} must be a unit quaternion (w, x, y, z), got {q.tolist()} with norm {n:.6g}")
    return q / n


def one_of(name: str, value: str, accepted) -> str:
    """Check that ``value`` is one of ``accepted``; the error lists what is accepted."""
    accepted = list(accepted)
    if value not in accepted:
        raise InvalidInput(f"unknown {name} {value!r}; accepted: {', '.join(map(str, accepted))}")
    return value


#: The largest seed: JAX's and numpy's generators both take it.
MAX_SEED = 2**31 - 1


def seeds(name: str, first, count: int) -> int:
    """Check that the ``count`` seeds ``first``, ``first + 1``, ... are integers in [0, MAX_SEED]."""
    try:
        v = int(first)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInput(f"{name} must be an integer, got {first!r}") from None
    if not 0 <= v <= MAX_SEED - max(count - 1, 0):
        raise InvalidInput(f"{name} must be in [0, {MAX_SEED - max(count - 1, 0)}] for {count} trial(s), got {first}")
    return v


def writable(name: str, path, suffixes=None):
    """Check, before any work, that a file can be written at ``path`` (its folder made if needed)
    and that it ends in one of ``suffixes``; returns it as a ``Path``."""
    p = Path(path)
    if p.is_dir():
        raise InvalidInput(f"{name} {str(path)!r} is a folder; give a file name in it")
    if suffixes and p.suffix.lower() not in suffixes:
        raise InvalidInput(f"{name} {str(path)!r}: the file name must end in {' or '.join(suffixes)}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=p.parent, prefix=".cfjax-probe-")
    except OSError as e:
        raise InvalidInput(f"{name} {str(path)!r}: cannot write in {str(p.parent.resolve())!r} ({e.strerror or e})") from None
    os.close(fd)
    os.unlink(probe)
    return p
