"""What the benchmarks share: the machine header, a resting start state, timing with spread, the
GPU's kernels per call.

Run a benchmark as ``python benchmarks/NAME.py``; this module sits beside it. Importing it
imports cfjax first, which sets XLA's CPU flags before JAX starts.
"""

import tempfile
import time
from pathlib import Path

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import jax.numpy as jnp

from cfjax import model, report
from cfjax.queries import MujocoContacts


def header() -> dict:
    """Print and return the machine and the versions (``cfjax.report.machine``)."""
    info = report.machine()
    print(report.describe(info), flush=True)
    return info


def resting(scene):
    """(qpos (14,), state, contacts): the object at rest upright at the tray's centre."""
    qpos = scene.initial_qpos()
    return qpos, model.State.from_mujoco(jnp.asarray(qpos), jnp.zeros(13)), MujocoContacts(scene)(qpos)


def timed(fn, *args, repeat=10):
    """(seconds of the first call, with its compilation; ``report.spread`` of the next ``repeat``
    calls in ms), each call waited for."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first, ts = time.perf_counter() - t0, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(1000 * (time.perf_counter() - t0))
    return first, report.spread(ts)


def device_profile(fn, *args, calls=10):
    """The GPU's work per call of ``fn`` (after a warm-up call), from JAX's profiler over ``calls``
    calls: ``{"kernels": kernels launched, "busy_ms": their summed run time}``, each per call; None
    without a GPU (the profile then has no device streams)."""
    jax.block_until_ready(fn(*args))
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder):
            for _ in range(calls):
                jax.block_until_ready(fn(*args))
        space = jax.profiler.ProfileData.from_file(str(next(Path(folder).rglob("*.xplane.pb"))))
    kernels = [e for p in space.planes if p.name.startswith("/device:GPU") for line in p.lines
               if line.name.startswith("Stream") for e in line.events if not e.name.startswith(("Memcpy", "Memset"))]
    if not kernels:
        return None
    return {"kernels": len(kernels) / calls, "busy_ms": sum(e.duration_ns for e in kernels) / calls / 1e6}
