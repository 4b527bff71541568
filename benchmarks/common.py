"""What the benchmarks share: the machine header, a resting start state, timing with spread.

Run a benchmark as ``python benchmarks/NAME.py``; this module sits beside it. Importing it
imports cfjax first, which sets XLA's CPU flags before JAX starts.
"""

import time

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
