"""cfjax: the dynamic complementarity-free contact model and contact-implicit MPC, in JAX.

Layout, from the ground up (each folder's ``__init__`` says what its modules do):

* ``core/``: the pure core, which imports no MuJoCo (the model, contacts, optimizers, the MPC,
  presets, resting poses, fitting);
* ``tasks/``: what a plan optimises and what counts as success, one file per task (``reorient``,
  ``carry``, ``in_hand``), their registry and ``make_planner``;
* ``sim/``: the MuJoCo side (the scene and its MJCF, the hand's scene, contact queries, the
  plants, rendering);
* ``robots/``: robot models shipped with their licences (the LEAP hand).
* ``loops/``: the CPU loop, batched and Ray sweeps, the real-loop controller and its observer;
* ``faces/``: the command line, the viewer, plots.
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
#:     carry = cfjax.make_planner(scene, "line@0.6", task="carry")   # any task of cfjax.TASKS
#:     result = cfjax.run(scene, planner, trials=10)       # closed-loop trials on MuJoCo's plant
#:     table = cfjax.run_sweep("all", trials=20, seed=100) # the paper's protocol, batched
#:     ctrl = cfjax.Controller(scene, "z+90")              # the MPC in a real loop
#:
#: (``cfjax.scene`` and ``cfjax.sweep`` are the modules these come from.)
_API = {
    "build_scene": ("cfjax.sim.scene", "build_scene"), "Scene": ("cfjax.sim.scene", "Scene"),
    "make_planner": ("cfjax.tasks", "make_planner"), "Planner": ("cfjax.tasks", "Planner"),
    "TASKS": ("cfjax.tasks", "REGISTRY"),
    "run": ("cfjax.loops.sweep", "trials"), "run_sweep": ("cfjax.loops.sweep", "run"),
    "Controller": ("cfjax.loops.controller", "Controller"), "Observation": ("cfjax.core.observation", "Observation"),
    "Command": ("cfjax.core.observation", "Command"),
    "resting_poses": ("cfjax.core.resting", "resting_poses"), "targets": ("cfjax.core.resting", "targets"),
    "fit": ("cfjax.core.identify", "fit"), "load_log": ("cfjax.core.logs", "load"), "Recorder": ("cfjax.core.logs", "Recorder"),
    "HybridConfig": ("cfjax.core.optimizers", "HybridConfig"), "MPPIConfig": ("cfjax.core.optimizers", "MPPIConfig"),
    "GradientConfig": ("cfjax.core.optimizers", "GradientConfig"), "NewtonConfig": ("cfjax.core.optimizers", "NewtonConfig"),
    "GaussNewtonConfig": ("cfjax.core.optimizers", "GaussNewtonConfig"),
    "MultistartConfig": ("cfjax.core.optimizers", "MultistartConfig"),
    "PlannerPreset": ("cfjax.core.presets", "PlannerPreset"),
    "InvalidInput": ("cfjax.core.checks", "InvalidInput"),
}
#: The package's folders, from the ground up: a module is also reached by its short name.
_LAYERS = ("core", "tasks", "sim", "loops", "faces")
__all__ = sorted(_API)


def __getattr__(name):
    """An API name (:data:`_API`), a folder (``cfjax.tasks``) or a module of one by its short name
    (``cfjax.model``, ``cfjax.loop``: :data:`_LAYERS`), loaded on first use: a notebook imports
    ``cfjax`` alone."""
    import importlib
    import importlib.util

    if name in _API:
        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
    else:
        where = None if name.startswith("_") else next(
            (m for m in (f"{__name__}.{name}", *(f"{__name__}.{layer}.{name}" for layer in _LAYERS))
             if importlib.util.find_spec(m) is not None), None)
        if where is None:
            raise AttributeError(f"module 'cfjax' has no attribute {name!r}")
        value = importlib.import_module(where)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
