"""Input validation: every error names the bad value."""

import numpy as np


class InvalidInput(ValueError):
    """An argument that cfjax refuses, with the reason in the message."""


def finite(name: str, x, shape: tuple | None = None) -> np.ndarray:
    """Return ``x`` as a float array, checking its shape and that it holds no NaN/inf."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name} must be numeric, got {x!r}") from e
    if shape is not None and a.shape != tuple(shape):
        raise InvalidInput(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[:3].tolist()
        raise InvalidInput(f"{name} contains non-finite values at {bad}: {a}")
    return a


def positive(name: str, x) -> float:
    """Return ``x`` as a float, checking that it is finite and > 0."""
    v = float(finite(name, x, ()))
    if v <= 0:
        raise InvalidInput(f"{name} must be > 0, got {v}")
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
