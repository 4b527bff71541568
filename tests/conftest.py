import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
import jax
import pytest

from cfjax.scene import asset_dir, build_scene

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
