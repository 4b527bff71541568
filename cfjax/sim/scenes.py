"""A task's scene, built for the robot it runs on (``cfjax.tasks.Definition.robot``)."""

from cfjax.core import checks
from cfjax.sim.hand import build_hand_scene
from cfjax.sim.scene import build_scene

#: Each robot's scene builder: ``builder(obj, mass=, density=, scale=, assets=) -> scene``.
BUILDERS = {"fr3": build_scene, "leap": build_hand_scene}


def build(robot: str, obj, **kw):
    """The scene of ``obj`` (a name or a mesh path, with ``mass`` or ``density`` and ``scale``) on
    ``robot`` (one of :data:`BUILDERS`)."""
    return BUILDERS[checks.one_of("robot", robot, BUILDERS)](obj, **kw)
