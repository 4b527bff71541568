import itertools

import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import numpy as np
import pytest

from cfjax.sim.scene import asset_dir, build_scene

jax.config.update("jax_enable_x64", True)


def _assets_present():
    return (asset_dir() / "contactdb" / "rubber_duck.stl").is_file()


needs_assets = pytest.mark.skipif(not _assets_present(), reason="ContactDB meshes not found (set CFJAX_ASSETS)")


@pytest.fixture(scope="session")
def cube():
    return build_scene("cube")


@pytest.fixture(scope="session")
def duck():
    if not _assets_present():
        pytest.skip("ContactDB meshes not found (set CFJAX_ASSETS)")
    return build_scene("duck")


def write_box_stl(path, sides):
    """A binary STL (what MuJoCo reads) of a box with the given side lengths (m), centred at the origin."""
    h = np.asarray(sides, float) / 2
    tris = []
    for axis, sign in itertools.product(range(3), (-1, 1)):
        u, v = [a for a in range(3) if a != axis]
        quad = []
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            s = np.zeros(3)
            s[axis], s[u], s[v] = sign, su, sv
            quad.append(h * s)
        tris += [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
    data = np.zeros(len(tris), dtype=[("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    data["v"] = np.array(tris)
    path.write_bytes(b"\0" * 80 + np.uint32(len(tris)).tobytes() + data.tobytes())
    return path


@pytest.fixture
def box_stl():
    """``box_stl(path, sides) -> path``: writes a box mesh (see :func:`write_box_stl`)."""
    return write_box_stl
