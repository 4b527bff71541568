"""What the benchmarks share: the machine header, argument types (CF models, numbers), a resting start state, timing
with spread, the GPU's kernels per call.

Run a benchmark as ``python benchmarks/NAME.py``; this module sits beside it. Importing it
imports cfjax first, which sets XLA's CPU flags before JAX starts.
"""

import argparse
import tempfile
import time
from pathlib import Path

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import jax.numpy as jnp

from cfjax.core import checks, model, report
from cfjax.sim.queries import MujocoContacts


def header() -> dict:
    """Print and return the machine and the versions (``cfjax.report.machine``)."""
    info = report.machine()
    print(report.describe(info), flush=True)
    return info


def cf_models(text: str) -> list[str]:
    """An argparse ``type``: comma-separated names of ``cfjax.model.MODELS``, each checked."""
    names = [m for m in text.split(",") if m]
    for m in names:
        if m not in model.MODELS:
            raise argparse.ArgumentTypeError(f"unknown model {m!r}; choose from {', '.join(model.MODELS)}")
    return names


def fraction(text: str) -> float:
    """An argparse ``type``: a number in (0, 1]."""
    try:
        return checks.fraction("the value", text)
    except (checks.InvalidInput, ValueError) as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def whole(text: str) -> int:
    """An argparse ``type``: a whole number ≥ 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return int(text)


def listed(parse):
    """An argparse ``type``: comma-separated values, each read by the ``type`` ``parse``."""
    return lambda text: [parse(v) for v in text.split(",") if v] or parse("")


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


#: How many of a profile's kinds of kernel (:func:`device_profile`) it lists, the longest-running first.
TOP_KINDS = 12


def kernel_kind(name: str) -> str:
    """A kernel's kind from its name: XLA's fusions by the op they are named after (``loop_add``,
    ``input_reduce``), other kernels (``gemm_fusion_dot``, ``getrf``) by their name without its
    template arguments and numbering."""
    base = name.replace("void ", "").replace("(anonymous namespace)", "").split("<")[0].split("(")[0].split("::")[-1]
    words = base.split("_")
    if words[0] in ("loop", "input", "wrapped"):
        return "_".join(words[:2])
    while len(words) > 1 and words[-1].isdigit():
        words.pop()
    return "_".join(words)


def device_profile(fn, *args, calls=10):
    """The GPU's work per call of ``fn`` (after a warm-up call), from JAX's profiler over ``calls``
    calls: ``{"kernels": kernels launched, "busy_ms": their summed run time, "kinds": {kind:
    [kernels, ms]}}`` (the :data:`TOP_KINDS` kinds of most run time, :func:`kernel_kind`), each per
    call; None without a GPU (the profile then has no device streams)."""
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
    kinds = {}
    for e in kernels:
        kind = kernel_kind(e.name)
        n, ns = kinds.get(kind, (0, 0))
        kinds[kind] = (n + 1, ns + e.duration_ns)
    top = sorted(kinds.items(), key=lambda kv: -kv[1][1])[:TOP_KINDS]
    return {"kernels": len(kernels) / calls, "busy_ms": sum(e.duration_ns for e in kernels) / calls / 1e6,
            "kinds": {k: [n / calls, ns / calls / 1e6] for k, (n, ns) in top}}
