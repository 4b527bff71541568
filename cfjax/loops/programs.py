"""Compiled programs kept across processes: traced and lowered once, read back after that.

JAX's persistent cache (``cfjax/__init__.py``) spares a later process XLA's compilation, but
every process still traces and lowers a program before the cache is asked, and for a sweep's MJX
program that is most of a warm start (``benchmarks/RESULTS.md``, Section 7). :func:`compile`
exports the program (``jax.export``) to ``programs/`` in the cache folder, named by a digest of
everything it depends on; a later process with the same digest reads it back and compiles it
(a persistent-cache hit) without tracing or lowering anything. With the cache off
(``CFJAX_COMPILATION_CACHE=0``) or several devices, a program is compiled as usual.

The digest covers cfjax's own source, the JAX, jaxlib and MuJoCo versions, the device, the
arguments' structure, shapes and dtypes, and the caller's ``parts``, which must name everything
else the function closes over (:func:`digest` of a scene, the planner's settings). The files are
pickled tree structures and serialised StableHLO: read them from a cache folder of your own only.
"""

import contextlib
import dataclasses
import functools
import hashlib
import os
import pickle
import types
import warnings
from collections.abc import Callable
from pathlib import Path

import jax
import mujoco
import numpy as np

#: The folder of exported programs, inside the persistent cache's.
FOLDER = "programs"


@functools.cache
def source_digest() -> str:
    """sha256 of cfjax's Python files: a program exported by other code is not read back, and a
    sweep's shards from other code are not mixed (``cfjax.loops.ray_sweep``)."""
    root = Path(__file__).parents[1]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def digest(*parts) -> str:
    """sha256 of ``parts``: bytes as they are, arrays by dtype, shape and bytes, MuJoCo models by
    their binary (``mj_saveModel``), dataclasses field by field, functions by their qualified name
    (partials with their arguments), objects whose repr is their address by their attributes,
    anything else by ``repr``."""
    h = hashlib.sha256()

    def add(x):
        if isinstance(x, mujoco.MjModel):
            buf = np.empty(mujoco.mj_sizeModel(x), np.uint8)
            mujoco.mj_saveModel(x, None, buf)
            h.update(buf.tobytes())
        elif isinstance(x, bytes):
            h.update(x)
        elif isinstance(x, (np.ndarray, jax.Array)):
            a = np.asarray(x)
            h.update(f"{a.dtype}{a.shape}".encode() + a.tobytes())
        elif dataclasses.is_dataclass(x) and not isinstance(x, type):
            h.update(type(x).__qualname__.encode())
            for f in dataclasses.fields(x):
                h.update(f.name.encode())
                add(getattr(x, f.name))
        elif isinstance(x, functools.partial):
            add((x.func, x.args, sorted(x.keywords.items())))
        elif isinstance(x, types.FunctionType):
            h.update(f"{x.__module__}.{x.__qualname__}".encode())
        elif isinstance(x, (tuple, list)):
            h.update(f"{type(x).__name__}{len(x)}".encode())
            for v in x:
                add(v)
        elif type(x).__repr__ is object.__repr__:  # its repr is its address: digest its attributes
            h.update(type(x).__qualname__.encode())
            slots = getattr(type(x), "__slots__", ())
            add(sorted((getattr(x, "__dict__", None) or {k: getattr(x, k) for k in slots}).items()))
        else:
            h.update(repr(x).encode())

    for p in parts:
        add(p)
    return h.hexdigest()


def _nodes(tree) -> tuple:
    """A tree structure as nested (node type, its static data, children) for :func:`digest`: its
    repr can hold addresses (MJX keeps arrays in a tree's static data)."""
    data = tree.node_data()
    kind = None if data is None else (data[0].__qualname__, data[1])
    return kind, tuple(_nodes(c) for c in tree.children())


def _folder() -> Path | None:
    cache = jax.config.jax_compilation_cache_dir
    return None if cache is None or len(jax.devices()) > 1 else Path(cache) / FOLDER


def compile(fn: Callable, args: tuple, parts: tuple | None, lowering=contextlib.nullcontext(),
            compiler_options: dict | None = None, **jit_kwargs) -> Callable:
    """``jax.jit(fn, **jit_kwargs)`` compiled for ``args`` (concrete or ``jax.ShapeDtypeStruct``
    pytrees) with XLA's ``compiler_options``, exported to the cache folder under a digest of
    ``parts`` and the arguments (see the module docstring) or read back from it; ``parts=None``:
    compiled in this process only. ``lowering`` is held while tracing and lowering (a lock, where
    threads compile at once); XLA's compilation runs outside it. Returns the compiled function of
    the same arguments."""
    folder = None if parts is None else _folder()
    kept = None
    with lowering:
        if folder is not None:
            leaves, in_tree = jax.tree.flatten(args)
            avals = [str(jax.typeof(a)) for a in leaves]  # shape, dtype and weak type
            versions = (jax.__version__, jax.lib.__version__, mujoco.__version__, jax.devices()[0].device_kind)
            path = folder / f"{digest(source_digest(), versions, _nodes(in_tree), avals, *parts)}.jaxexport"
            kept = _read(path) or _export(fn, leaves, in_tree, jit_kwargs, path)
        lowered = jax.jit(fn, **jit_kwargs).lower(*args) if kept is None else jax.jit(kept[0].call).lower(*leaves)
    compiled = lowered.compile(compiler_options)
    if kept is None:
        return compiled
    return lambda *a: jax.tree.unflatten(kept[1], compiled(*jax.tree.leaves(a)))


def _read(path: Path):
    """(the exported program, its outputs' tree structure) kept at ``path``; None when there is none
    or it cannot be read (then it is exported again)."""
    try:
        out_tree, blob = pickle.loads(path.read_bytes())
        return jax.export.deserialize(blob), out_tree
    except Exception:
        return None


def _export(fn, leaves, in_tree, jit_kwargs, path: Path):
    """:func:`_read`'s pair for ``fn`` over the flat ``leaves``, written to ``path``; None, with a
    warning, where jax.export cannot serialise the program (it is then compiled as usual)."""
    out_tree = []

    def flat(*xs):
        out, tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, xs)))
        out_tree.append(tree)
        return out

    if "out_shardings" in jit_kwargs:  # one device (see _folder): every output on it
        jit_kwargs = {k: v for k, v in jit_kwargs.items() if k != "out_shardings"}
    try:
        exported = jax.export.export(jax.jit(flat, **jit_kwargs))(*leaves)
        _write(path, pickle.dumps((out_tree[0], exported.serialize())))
    except Exception as e:
        warnings.warn(f"cfjax: a program could not be kept across processes ({type(e).__name__}: {e}); it is "
                      "compiled in this process only", stacklevel=3)
        return None
    return exported, out_tree[0]


def _write(path: Path, data: bytes):
    """Write ``data`` to ``path`` whole or not at all (a crash or a second process mid-write
    leaves no half file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
