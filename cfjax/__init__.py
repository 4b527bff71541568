"""cfjax: the dynamic complementarity-free contact model and contact-implicit MPC, in JAX.

Layout, from the ground up:

* the pure core, which imports no MuJoCo: ``rotations``, ``robot`` (an arm as data, the FR3 one
  value of it), ``model`` (eqs. 1–9 and the ``Contacts`` type), ``contacts`` (the rows of J̃ and
  φ̃ from geometry), ``tasks`` (eqs. 11–12), ``success`` (the criteria), ``optimizers`` (each with
  its config type), ``mpc`` and ``presets`` (a task and its planner per object, and
  ``make_planner``), ``logs`` (logged motion) and ``identify``
  (the model's parameters fitted to logs);
* the MuJoCo side: ``scene`` (the MJCF and the setup's constants), ``queries`` (contacts from
  MuJoCo and MJX), ``plant`` (MuJoCo and MJX as the plant);
* loops and faces: ``loop`` (the CPU closed loop), ``sweep`` (batched sweeps), ``observation``,
  ``observer`` and ``controller`` (the MPC in a real loop: what it is given and its checks, the
  object's estimate, the control step), ``programs`` (sweeps' compiled programs kept across
  processes), ``robustness``, ``render``, ``cli``.
"""

import os

# XLA's CPU fusion emitters make MJX's articulated kinematics ~500x slower (measured: a batch-64
# contact query 7.4 s with them, 12 ms without). The flag only affects the CPU backend; it must be
# set before JAX starts its backend, so import cfjax before running any JAX computation.
import importlib.util  # noqa: E402

_gpu_jax = any(importlib.util.find_spec(m) for m in ("jax_cuda13_plugin", "jax_cuda12_plugin", "jax_plugins"))
if not _gpu_jax and "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

import jax  # noqa: E402  (after the flags above)


def _enable_compilation_cache():
    """JAX's persistent compilation cache, on by default: planners and sweeps compile once per
    machine instead of once per process. ``CFJAX_COMPILATION_CACHE=0`` turns it off;
    ``CFJAX_CACHE_DIR`` moves it (default ``~/.cache/cfjax/jax``).

    Every program is kept, however short its compilation: a GPU compiles each of the few dozen
    array operations that setting up a planner or a sweep runs in 20–80 ms, which every later
    process paid again (a warm process planning its first plan took 5.6 s on an H100, 4.1 s now;
    ``benchmarks/RESULTS.md`` Section 7)."""
    if os.environ.get("CFJAX_COMPILATION_CACHE", "1") == "0" or jax.config.jax_compilation_cache_dir:
        return
    path = os.environ.get("CFJAX_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "cfjax", "jax")
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


_enable_compilation_cache()

__version__ = "0.1.0"

#: The public API, from ``import cfjax`` alone (each name loads its module on first use)::
#:
#:     scene = cfjax.build_scene("duck")                   # cube | duck | teapot | PATH.stl (mass=KG)
#:     planner = cfjax.make_planner(scene, "x+90")         # preset="sliding", optimizer="newton", fitted=FILE
#:     result = cfjax.run(scene, planner, trials=10)       # closed-loop trials on MuJoCo's plant
#:     table = cfjax.run_sweep("all", trials=20, seed=100) # the paper's protocol, batched
#:     ctrl = cfjax.Controller(scene, "z+90")              # the MPC in a real loop
#:
#: (``cfjax.scene`` and ``cfjax.sweep`` are the modules these come from.)
_API = {
    "build_scene": ("cfjax.scene", "build_scene"), "Scene": ("cfjax.scene", "Scene"),
    "make_planner": ("cfjax.presets", "make_planner"), "Planner": ("cfjax.presets", "Planner"),
    "run": ("cfjax.sweep", "trials"), "run_sweep": ("cfjax.sweep", "run"),
    "Controller": ("cfjax.controller", "Controller"), "Observation": ("cfjax.observation", "Observation"),
    "Command": ("cfjax.observation", "Command"),
    "resting_poses": ("cfjax.resting", "resting_poses"), "targets": ("cfjax.resting", "targets"),
    "fit": ("cfjax.identify", "fit"), "load_log": ("cfjax.logs", "load"), "Recorder": ("cfjax.logs", "Recorder"),
    "HybridConfig": ("cfjax.optimizers", "HybridConfig"), "MPPIConfig": ("cfjax.optimizers", "MPPIConfig"),
    "GradientConfig": ("cfjax.optimizers", "GradientConfig"), "NewtonConfig": ("cfjax.optimizers", "NewtonConfig"),
    "GaussNewtonConfig": ("cfjax.optimizers", "GaussNewtonConfig"),
    "MultistartConfig": ("cfjax.optimizers", "MultistartConfig"),
    "InvalidInput": ("cfjax.checks", "InvalidInput"),
}
__all__ = sorted(_API)


def __getattr__(name):
    """An API name (:data:`_API`), or a module of the package (``cfjax.model``, ``cfjax.robustness``),
    loaded on first use: a notebook imports ``cfjax`` alone."""
    import importlib
    import importlib.util

    if name in _API:
        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module 'cfjax' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
