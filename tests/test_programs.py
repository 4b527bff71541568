"""cfjax.programs: compiled programs exported once and read back without tracing."""

import json
import os
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from cfjax.loops import programs

# A function over a pytree whose static data holds an object that prints as its address, as MJX's
# trees do: the digest must not depend on where it sits in memory.
_PROGRAM = """
import json, sys
import cfjax, jax, jax.numpy as jnp
from cfjax.loops import programs
from cfjax.core._pytree import pytree_dataclass, static

class Tag:
    __slots__ = ("values",)
    def __init__(self, values): self.values = values
    def __eq__(self, other): return self.values == other.values
    def __hash__(self): return hash(self.values)

@pytree_dataclass
class Pair:
    a: jax.Array
    b: jax.Array
    tag: Tag = static(Tag((1, 2)))

traces = []
def f(p, x):
    traces.append(1)
    return Pair(p.a * 2 + x, p.b - x, p.tag)

args = (Pair(jnp.arange(3.0), jnp.ones(3)), jnp.float32(0.5))
out = programs.compile(f, args, ("f",))(*args)
print(json.dumps({"traces": len(traces), "a": out.a.tolist(), "b": out.b.tolist(), "tag": out.tag.values}))
"""


def _run(cache):
    env = os.environ | {"CFJAX_CACHE_DIR": str(cache), "CFJAX_COMPILATION_CACHE": "1"}
    res = subprocess.run([sys.executable, "-c", _PROGRAM], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_a_second_process_reads_the_program_back_without_tracing_it(tmp_path):
    first, second = _run(tmp_path), _run(tmp_path)
    assert (first["traces"], second["traces"]) == (1, 0)
    assert len(list((tmp_path / programs.FOLDER).glob("*.jaxexport"))) == 1
    for out in (first, second):
        assert out == {"traces": out["traces"], "a": [0.5, 2.5, 4.5], "b": [0.5, 0.5, 0.5], "tag": [1, 2]}


def _counting(monkeypatch, folder):
    monkeypatch.setattr(programs, "_folder", lambda: folder)
    traces = []

    def f(x, y):
        traces.append(1)
        return {"sum": x + y, "prod": x * y}

    return f, traces


def test_other_parts_or_shapes_are_other_programs_and_a_broken_file_is_exported_again(tmp_path, monkeypatch):
    f, traces = _counting(monkeypatch, tmp_path)
    args = (jnp.arange(3.0), jnp.full(3, 2.0))
    programs.compile(f, args, ("f",))
    programs.compile(f, args, ("f",))
    assert len(traces) == 1
    programs.compile(f, args, ("f", "other settings"))
    programs.compile(f, (jnp.arange(4.0), jnp.full(4, 2.0)), ("f",))
    files = sorted(tmp_path.glob("*.jaxexport"))
    assert (len(traces), len(files)) == (3, 3)
    for p in files:
        p.write_bytes(b"not a program")
    out = programs.compile(f, args, ("f",))(*args)
    assert len(traces) == 4
    np.testing.assert_allclose(out["prod"], [0.0, 2.0, 4.0])


def test_without_parts_nothing_is_kept(tmp_path, monkeypatch):
    f, _ = _counting(monkeypatch, tmp_path)
    args = (jnp.arange(3.0), jnp.ones(3))
    np.testing.assert_allclose(programs.compile(f, args, None)(*args)["sum"], [1.0, 2.0, 3.0])
    assert not list(tmp_path.iterdir())


def test_compiler_options_reach_xla(tmp_path, monkeypatch):
    f, _ = _counting(monkeypatch, tmp_path)
    args = (jnp.arange(3.0), jnp.ones(3))
    for parts in (None, ("f",)):  # compiled here, and read back
        with pytest.raises(Exception, match="no_such_option"):
            programs.compile(f, args, parts, compiler_options={"no_such_option": 1})
        compiled = programs.compile(f, args, parts, compiler_options={"xla_gpu_autotune_level": 0})
        np.testing.assert_allclose(compiled(*args)["sum"], [1.0, 2.0, 3.0])


def test_digest_tells_arrays_models_and_objects_apart_by_content(cube):
    class Tag:
        __slots__ = ("values",)

        def __init__(self, values):
            self.values = values

    assert programs.digest(Tag((1, 2))) == programs.digest(Tag((1, 2)))
    assert programs.digest(Tag((1, 2))) != programs.digest(Tag((1, 3)))
    assert programs.digest(np.zeros(3)) != programs.digest(np.zeros(3, np.float32))
    assert programs.digest(cube) == programs.digest(cube)
    other = cube.plant.__copy__()
    other.geom_friction[:] *= 2
    assert programs.digest(other) != programs.digest(cube.plant)


def test_a_program_that_cannot_be_exported_is_compiled_here_with_a_warning(tmp_path, monkeypatch):
    f, _ = _counting(monkeypatch, tmp_path)

    def refuse(*a, **k):
        raise NotImplementedError("no serialisation for this")

    monkeypatch.setattr(programs.jax.export, "export", refuse)
    args = (jnp.arange(3.0), jnp.ones(3))
    with pytest.warns(UserWarning, match="could not be kept across processes.*no serialisation for this"):
        compiled = programs.compile(f, args, ("f",))
    np.testing.assert_allclose(compiled(*args)["sum"], [1.0, 2.0, 3.0])
    assert not list(tmp_path.iterdir())
