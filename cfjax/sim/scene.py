"""The on-palm scene: an FR3 with a flat tray on its flange, one free object, a floor.

cfjax writes the MJCF itself; users pick an object by name (``cube``, ``duck``, ``teapot``) or
give a mesh path and a mass. The object's body frame is put at its centre of mass with its
principal axes, so its mass matrix in MuJoCo's free-joint coordinates is the constant
``diag(m, m, m, I1, I2, I3)`` that the contact model uses.

The :class:`Scene` is where the setup's physical constants live (friction, the tray's size, the
arm's gains and mount, the control period): the planner and the contact queries read them there.
"""

import dataclasses
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np

from cfjax.core.robot import FR3, Robot, fmt
from cfjax.core.model import KAPPA, MODELS, SCALINGS, STICK
from cfjax.core.checks import InvalidInput, finite, fraction, one_of, positive, unit_quaternion
from cfjax.core import resting
from cfjax.core.contacts import face_contacts, face_slots
from cfjax.core.rotations import axis_angle, quat_mul, quat_to_mat
from cfjax.sim import meshes

#: The paper's reference object position (m): the cube's centre when resting at the tray's centre.
P_REF = np.array([0.1, 0.55, 0.623])
#: Side (m) of the cube: 0.1 kg with inertia m s²/6 = 2e-4 kg m² (Table II).
CUBE_SIDE = float(np.sqrt(6 * 2e-4 / 0.1))
#: Height of the tray's surface at the arm's start (m): where the paper's cube rests with its
#: centre at ``P_REF``. Every object is put on this tray.
TRAY_TOP = 0.5682277442494834
#: Tray side lengths (m) by default, and its thickness (m).
TRAY_SIZE = (0.3, 0.3)
TRAY_THICKNESS = 0.01
#: Sliding friction of every surface (tray, floor, object).
FRICTION = 0.6
#: Control period (s): how long each joint-velocity command holds.
PERIOD = 0.02
#: Vertex cap of mesh collision hulls (MJX's convex collider slows with hull size).
MAX_HULL_VERT = 32
#: The smallest object (its longest side, m) a tray can plausibly hold; the largest is the tray.
MIN_OBJECT_SIZE = 0.005

BUILTIN_MESHES = {"duck": ("contactdb/rubber_duck.stl", 0.2), "teapot": ("contactdb/teapot.stl", 0.1)}
OBJECTS = ("cube", *BUILTIN_MESHES)


def asset_dir(path: str | os.PathLike | None = None) -> Path:
    """Folder of the external meshes: ``path``, else ``$CFJAX_ASSETS``, else ``../shared/assets``.

    The last is looked for beside the source checkout and beside the working directory.
    """
    if path is not None:
        return Path(path)
    if os.environ.get("CFJAX_ASSETS"):
        return Path(os.environ["CFJAX_ASSETS"])
    for root in (Path(__file__).resolve().parents[2], Path.cwd()):
        cand = root.parent / "shared" / "assets"
        if cand.is_dir():
            return cand
    return Path("../shared/assets")


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """An object to manipulate: a box (``half_size``, m) or a mesh file (its vertices times
    ``scale`` are metres), and its mass (kg). ``hull_inertia``: its mass spread over its convex
    hull's volume, not its surface's (for a mesh that is not watertight, whose own volume is not a
    solid's)."""

    name: str
    mass: float
    half_size: tuple | None = None
    mesh: Path | None = None
    hull_inertia: bool = False
    scale: float = 1.0

    def geom_xml(self) -> str:
        if self.mesh is None:
            return f'type="box" size="{fmt(self.half_size)}"'
        return 'type="mesh" mesh="object"'

    def asset_xml(self) -> str:
        if self.mesh is None:
            return ""
        inertia = ' inertia="convex"' if self.hull_inertia else ""
        return f'<mesh name="object" file="{self._asset_name}" maxhullvert="{MAX_HULL_VERT}"{inertia}/>'

    @property
    def _asset_name(self) -> str:
        return "object.stl"

    def assets(self) -> dict[str, bytes]:
        """The mesh as binary STL, the form MuJoCo is given: a binary STL in metres as it is,
        any other file through :func:`cfjax.sim.meshes.read`."""
        if self.mesh is None:
            return {}
        data = self.mesh.read_bytes()
        binary_stl = len(data) >= 84 and len(data) == 84 + 50 * int.from_bytes(data[80:84], "little")
        if self.mesh.suffix.lower() == ".stl" and binary_stl and self.scale == 1.0:
            return {self._asset_name: data}
        return {self._asset_name: meshes.stl(meshes.read(self.mesh, self.scale))}


def get_object(name: str, mass: float | None = None, assets: str | os.PathLike | None = None,
               density: float | None = None, scale: float = 1.0) -> ObjectSpec:
    """The object ``name`` (``cube``, ``duck``, ``teapot``) or the mesh at path ``name``
    (``cfjax.sim.meshes.FORMATS``; its vertices times ``scale`` in metres), with ``mass`` (kg) or
    ``density`` (kg/m³, times the solid's volume), not both; a mesh of the user's needs one."""
    if mass is not None and density is not None:
        raise InvalidInput(f"give a mass or a density, not both (mass {mass}, density {density})")
    mass = None if mass is None else positive("mass", mass)
    density = None if density is None else positive("density", density)
    if name == "cube":
        return ObjectSpec("cube", mass or (0.1 if density is None else density * CUBE_SIDE**3), half_size=(CUBE_SIDE / 2,) * 3)
    if name in BUILTIN_MESHES:
        rel, default_mass = BUILTIN_MESHES[name]
        path = asset_dir(assets) / rel
        if not path.is_file():
            raise InvalidInput(
                f"the {name} mesh is not at {path.resolve()}. The duck and the teapot come from ContactDB and are not "
                f"part of cfjax: put {Path(rel).name} in a folder named {Path(rel).parent}/ and set CFJAX_ASSETS to the "
                f"folder above it (from Python: build_scene({name!r}, assets=FOLDER))"
            )
        mass = mass or (default_mass if density is None else density * meshes.volume(meshes.read(path)))
        return ObjectSpec(name, mass, mesh=path)
    path = Path(name)
    if path.suffix.lower() not in meshes.FORMATS:
        raise InvalidInput(f"unknown object {name!r}; accepted: {', '.join(OBJECTS)}, or a mesh PATH"
                           f"{'|'.join(meshes.FORMATS)} with --mass or --density")
    if not path.is_file():
        raise InvalidInput(f"mesh file {str(path)!r} does not exist")
    if mass is None and density is None:
        raise InvalidInput(f"a mesh object ({path}) needs a mass in kg or a density in kg/m³ (cfjax run --mass KG or "
                           f"--density KG_M3; cfjax sweep --objects PATH:KG)")
    mesh = meshes.read(path, scale)  # refuses a file that is not a solid's mesh before anything is built
    mass = mass if density is None else density * meshes.volume(mesh)
    return ObjectSpec(path.name, mass, mesh=path.resolve(), scale=scale)  # "duck.stl": not the built-in duck


@dataclasses.dataclass(frozen=True)
class Scene:
    """Compiled models and the constants the controller needs.

    Attributes:
      obj: the object.
      plant: the MuJoCo model (simulator and collision detector).
      mass: object mass (kg); inertia: (3,) principal inertia (kg m²).
      q_up: (4,) object orientation that shows the mesh as in its file (identity for the cube).
      p_ref: (3,) object centre when resting upright at the tray's centre at ``q_ref`` (m).
      q_ref: (n,) the arm's start configuration (rad), the robot's.
      tray_top: height of the tray's surface at ``q_ref`` (m).
      vertices: (V, 3) the object's collision hull in its body frame (the box's 8 corners).
      tray_half: (3,) the tray's half extents (m); its top face is at +z in its frame.
      mount: ((4, 4) the arm's base in the world, (4, 4) the tray in the flange's frame), for
        ``Robot.tray_kinematics``.
      friction: μ of every surface. kv: (n,) the arm's velocity gains (N m s/rad), the robot's.
      period: the control period (s). kappa: the CF model's contact stiffness κ. cf_model: which
        CF model plans and predicts (``cfjax.model.MODELS``): the paper's or the sticking variant.
        stick: the sticking variant's σ, the fraction of a slip it takes off per step (``cfjax.model``).
      com: (3,) where the body frame (the centre of mass the model uses) is in the mesh's frame,
        the frame poses are given in (m); nonzero after :meth:`with_physics` moves it.
      geom_pose: (pos, quat) strings placing the object's geom in its nominal body frame.
      robot: the arm (``cfjax.robot.Robot``; the FR3 by default).
      scaling: how the CF model's gains are built (``cfjax.model.SCALINGS``).

    Physics (friction, mass, inertia, κ, centre of mass) changes through :meth:`with_physics`,
    which rebuilds the plant from the same values the CF model reads.
    """

    #: How far the offscreen camera stands from the object's start (m): the tray and the arm's wrist in view.
    view_distance = 0.75

    obj: ObjectSpec
    plant: mujoco.MjModel
    mass: float
    inertia: np.ndarray
    q_up: np.ndarray
    p_ref: np.ndarray
    q_ref: np.ndarray
    tray_top: float
    vertices: np.ndarray
    tray_half: np.ndarray
    mount: tuple
    friction: float = FRICTION
    kv: np.ndarray = dataclasses.field(default_factory=lambda: FR3.kv.copy())
    period: float = PERIOD
    kappa: float = KAPPA
    cf_model: str = MODELS[0]
    stick: float = STICK
    com: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    geom_pose: tuple = ("0 0 0", "1 0 0 0")
    robot: Robot = FR3
    scaling: str = "rowsum"

    def __post_init__(self):
        """One source of truth: the plant's friction, mass and inertia must be the model's (a
        ``dataclasses.replace`` of one alone is refused; :meth:`with_physics` changes both), and a
        known CF model (``dataclasses.replace(scene, cf_model="sticking")`` picks the variant)."""
        one_of("cf_model", self.cf_model, MODELS), one_of("scaling", self.scaling, SCALINGS), fraction("stick", self.stick)
        m, g, b = self.plant, self.plant.geom("object").id, self.plant.body("object").id
        plant = {"friction": m.geom_friction[g, 0], "mass": m.body_mass[b], "inertia": np.sort(m.body_inertia[b])}
        model = {"friction": self.friction, "mass": self.mass, "inertia": np.sort(np.asarray(self.inertia, float))}
        for k in plant:
            if not np.allclose(plant[k], model[k], rtol=1e-6, atol=0.0):
                raise InvalidInput(f"the scene's {k} {np.round(model[k], 9).tolist()} is not its plant's "
                                   f"{np.round(plant[k], 9).tolist()}: change the physics with Scene.with_physics")

    def with_physics(self, *, friction=None, mass=None, inertia=None, com=None, kappa=None) -> "Scene":
        """This scene with the object's physics changed in the CF model and in the MuJoCo plant alike
        (one MJCF from these values); what is not given stays. ``friction``: μ of every surface;
        ``mass`` (kg); ``inertia`` (3,) principal moments (kg m²); ``com`` (3,): the centre of mass in
        the mesh's frame, from the nominal one (m): the body frame moves there (``Scene.com``), so
        poses of the mesh's frame are turned into it; ``kappa``: the CF model's κ. Calibration
        (``cfjax.identify.apply``) and the mismatch study (``cfjax.robustness.mismatched``) both
        come through here."""
        friction = self.friction if friction is None else positive("friction", friction)
        mass = self.mass if mass is None else positive("mass", mass)
        inertia = np.asarray(self.inertia if inertia is None else finite("inertia", inertia, (3,)), float)
        com = np.asarray(self.com if com is None else finite("com", com, (3,)), float)
        kappa = self.kappa if kappa is None else positive("kappa", kappa)
        if np.any(inertia <= 0):
            raise InvalidInput(f"inertia must be three moments > 0 (kg m²), got {inertia.tolist()}")
        moved = com - self.com  # the body frame's move, in the body frame
        geom_pos = np.array(self.geom_pose[0].split(), float) - com
        xml = _xml(self.obj, (fmt(geom_pos), self.geom_pose[1]), self.tray_top, tuple(2 * self.tray_half[:2]),
                   friction, (mass, inertia), self.robot)
        R_up = np.zeros(9)
        mujoco.mju_quat2Mat(R_up, self.q_up)
        return dataclasses.replace(self, plant=_compile(xml, self.obj), mass=float(mass), inertia=inertia,
                                   friction=float(friction), kappa=float(kappa), vertices=self.vertices - moved, com=com,
                                   p_ref=self.p_ref + R_up.reshape(3, 3) @ moved)

    def requery(self):
        """``around(qpos0) -> query``: a plan's contacts at every predicted state, the tray's face
        alone with the arm's kinematics linearised at ``qpos0`` (``cfjax.contacts.face_contacts``)."""
        kin = self.robot.tray_kinematics(*self.mount)
        return face_contacts(self.vertices, self.tray_half, kin, self.friction, face_slots(self.vertices))

    @property
    def object_body(self) -> int:
        return self.plant.body("object").id

    @property
    def tray_body(self) -> int:
        return self.plant.body("tray").id

    @property
    def object_geom(self) -> int:
        return self.plant.geom("object").id

    def initial_qpos(self, p=None, quat=None) -> np.ndarray:
        """(n + 7,) qpos: the arm at ``q_ref``, the object at ``p`` (default ``p_ref``), ``quat`` (default ``q_up``)."""
        p = self.p_ref if p is None else p
        quat = self.q_up if quat is None else quat
        return np.concatenate([self.q_ref, p, quat])

    @property
    def file_com(self) -> np.ndarray:
        """(3,) the centre of mass in the mesh file's frame (m): where the geom's pose in the body
        frame (``geom_pose``, the inertial frame's inverse) puts the body's origin."""
        pos, quat = (np.array(v.split(), float) for v in self.geom_pose)
        return -np.asarray(quat_to_mat(quat)).T @ pos

    def start_qpos(self, seed: int, pos_noise=0.01, yaw_noise_deg=5.0) -> np.ndarray:
        """(n + 7,) the paper's start of trial ``seed``: upright at ``p_ref`` with uniform noise of
        ``pos_noise`` (m) on the position (x, y) and of ``yaw_noise_deg`` on the yaw."""
        rng = np.random.default_rng(seed)
        p = self.p_ref + np.r_[rng.uniform(-pos_noise, pos_noise, 2), 0.0]
        yaw = np.deg2rad(rng.uniform(-yaw_noise_deg, yaw_noise_deg))
        quat = np.asarray(quat_mul(axis_angle([0, 0, 1.0], yaw), self.q_up))
        return self.initial_qpos(p=p, quat=quat)


def _tray_mount(tray_top: float, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Pose (pos, quat) of the tray in the flange frame that makes it level, axis-aligned with the
    base and centred under ``P_REF`` (x, y) at ``q_ref``, its top at ``tray_top``."""
    F = robot.flange_pose(robot.q_ref)
    T = np.eye(4)
    T[:3, 3] = [P_REF[0], P_REF[1], tray_top - TRAY_THICKNESS / 2]
    M = np.linalg.inv(F) @ T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, M[:3, :3].ravel())
    return M[:3, 3], quat


def _xml(obj: ObjectSpec, geom_pose=("0 0 0", "1 0 0 0"), tray_top: float = 0.5, tray_size=TRAY_SIZE,
         friction: float = FRICTION, inertial=None, robot: Robot = FR3) -> str:
    """The scene's MJCF: ``obj`` placed in its body by ``geom_pose`` (pos, quat strings), the tray's
    top at ``tray_top``, ``friction`` on every surface; ``inertial`` = (mass, (3,) principal
    inertia) written as the body's, at its origin (None: MuJoCo's from the geom and ``obj.mass``);
    the arm is ``robot``'s."""
    pos, quat = _tray_mount(tray_top, robot)
    half = (tray_size[0] / 2, tray_size[1] / 2, TRAY_THICKNESS / 2)
    tray = (
        f'<body name="tray" pos="{fmt(pos)}" quat="{fmt(quat)}" gravcomp="1">'
        f'<geom name="tray" type="box" size="{fmt(half)}" mass="0.3" rgba="0.75 0.75 0.8 1" '
        f'contype="1" conaffinity="0" friction="{friction} 0.005 0.0001"/></body>'
    )
    exact = lambda v: " ".join(repr(float(x)) for x in np.ravel(v))
    body_inertial = "" if inertial is None else \
        f'<inertial pos="0 0 0" mass="{exact(inertial[0])}" diaginertia="{exact(inertial[1])}"/>'
    world, act = robot.mjcf_chain(tray, robot.kv)
    return f"""
<mujoco model="cfjax_on_palm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"><flag multiccd="enable"/></option>
  <default>
    <default class="link"><geom type="capsule" size="0.045" contype="0" conaffinity="0" rgba="0.9 0.9 0.9 1" mass="0"/></default>
  </default>
  <asset>{obj.asset_xml()}</asset>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0.5 0.5 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.3 0.35 0.4 1" contype="1" conaffinity="0" friction="{friction} 0.005 0.0001"/>
    {world}
    <body name="object" pos="0.1 0.55 1.0">
      <freejoint name="object"/>{body_inertial}
      <geom name="object" {obj.geom_xml()} pos="{geom_pose[0]}" quat="{geom_pose[1]}" mass="{obj.mass}"
            contype="0" conaffinity="1" friction="{friction} 0.005 0.0001" rgba="0.9 0.5 0.1 1"/>
    </body>
  </worldbody>
  <actuator>{act}</actuator>
</mujoco>"""


def hull_vertices(model: mujoco.MjModel, mesh: int = 0) -> np.ndarray:
    """(n, 3) vertices of the collision hull of ``mesh`` (what MuJoCo and MJX collide with)."""
    adr = model.mesh_graphadr[mesh]
    numvert = model.mesh_graph[adr]
    ids = model.mesh_graph[adr + 2 + numvert : adr + 2 + 2 * numvert]  # after vert_edgeadr
    return model.mesh_vert[model.mesh_vertadr[mesh] + ids]


def _compile(xml: str, obj: ObjectSpec) -> mujoco.MjModel:
    what = obj.name
    try:
        return mujoco.MjModel.from_xml_string(xml, obj.assets())
    except ValueError as e:
        raise InvalidInput(f"MuJoCo could not build the scene for {what}: {e}") from e


def build_scene(obj: ObjectSpec | str = "cube", *, mass: float | None = None, density: float | None = None,
                scale: float = 1.0, start=None, assets=None, tray_size=TRAY_SIZE, tray_top: float = TRAY_TOP,
                robot: Robot = FR3) -> Scene:
    """Build the scene for ``obj`` (an :class:`ObjectSpec` or a name/path for :func:`get_object`,
    with its ``mass`` or ``density`` and ``scale``) on a tray of ``tray_size`` (x, y side lengths,
    m) whose surface is at ``tray_top`` (m) at the arm's start, carried by ``robot``
    (``cfjax.robot.Robot``). The object starts resting in ``start``: an index of
    ``cfjax.resting.resting_poses`` (``cfjax poses``) or an orientation (4,) it rests in; None, a
    user's mesh its most stable pose (:func:`start_pose`), the cube, the duck and the teapot their
    file's pose, the one their presets were tuned in. Its physics changes through
    :meth:`Scene.with_physics`."""
    tray_size = tuple(positive("tray side", v) for v in tray_size)
    tray_top = positive("tray_top", tray_top)
    if not isinstance(obj, ObjectSpec):
        obj = get_object(obj, mass=mass, assets=assets, density=density, scale=scale)
    # Pass 1: where MuJoCo puts the object's inertial frame in its body; pass 2 moves the
    # geom by the inverse so the body frame is the inertial frame.
    m0 = _compile(_xml(obj, robot=robot), obj)
    # a user's mesh; the built-in ones stay as their presets were tuned (ContactDB's teapot is open)
    open_edges = _open_edges(m0) if obj.mesh is not None and obj.name not in BUILTIN_MESHES else 0
    if open_edges and not obj.hull_inertia:
        warnings.warn(f"mesh {obj.name!r} is not watertight ({open_edges} edges bound one face only): its mass is spread "
                      f"over its convex hull's volume, which is also what it collides with", stacklevel=2)
        obj = dataclasses.replace(obj, hull_inertia=True)
        m0 = _compile(_xml(obj, robot=robot), obj)
    geom_pose, mass, inertia, iquat = principal_frame(m0, obj.name)
    extent = float(np.ptp(object_vertices(m0), axis=0).max())
    if not MIN_OBJECT_SIZE <= extent <= min(tray_size):
        unit = " A mesh in millimetres would be 1000 times too big: scale it by 0.001." if extent > min(tray_size) else ""
        raise InvalidInput(f"object {obj.name!r} is {extent:.3g} m across, where the tray is {min(tray_size):g} m and cfjax "
                           f"takes {MIN_OBJECT_SIZE:g}–{min(tray_size):g} m (mesh files are read in metres; --scale changes the unit).{unit}")
    # The start: the file's pose (iquat) or a resting pose of the hull (its vertices in the body frame).
    q_up = iquat / np.linalg.norm(iquat)
    if start is not None or (obj.mesh is not None and obj.name not in BUILTIN_MESHES):
        q_up = start_pose(resting.resting_poses(object_vertices(m0)), q_up, start)
    R_up = np.zeros(9)
    mujoco.mju_quat2Mat(R_up, q_up)
    if obj.mesh is None:
        rest = obj.half_size[2]
    else:
        # compiled vertices are in the mesh's inertial frame = the body frame after pass 2
        rest = -np.min((hull_vertices(m0) @ R_up.reshape(3, 3).T)[:, 2])
    p_ref = np.array([P_REF[0], P_REF[1], tray_top + rest])

    plant = _compile(_xml(obj, geom_pose, tray_top, tray_size, robot=robot), obj)
    tray_half = plant.geom_size[plant.geom("tray").id].copy()
    return Scene(obj, plant, mass, inertia, q_up, p_ref, robot.q_ref.copy(), float(tray_top),
                 object_vertices(plant), tray_half, _mount(plant, np.concatenate([robot.q_ref, p_ref, q_up]), robot),
                 kv=robot.kv.copy(), geom_pose=geom_pose, robot=robot)


def principal_frame(model: mujoco.MjModel, name: str):
    """Where the object's geom goes so that its body frame is its inertial frame, from ``model``
    with the geom at the body's origin: ((pos, quat) strings for the geom, its mass (kg), (3,)
    principal inertia (kg m²), (4,) the inertial frame's orientation in the file's frame). A
    degenerate mass or inertia is refused, naming the object ``name``."""
    b = model.body("object").id
    ipos, iquat = model.body_ipos[b].copy(), model.body_iquat[b].copy()
    inv_quat = iquat * np.array([1, -1, -1, -1])
    R_inv = np.zeros(9)
    mujoco.mju_quat2Mat(R_inv, inv_quat)
    mass, inertia = float(model.body_mass[b]), model.body_inertia[b].copy()
    if not (mass > 0 and np.all(inertia > 0)):
        raise InvalidInput(f"object {name!r} has degenerate mass {mass} or inertia {inertia}")
    return (fmt(-R_inv.reshape(3, 3) @ ipos), fmt(inv_quat)), mass, inertia, iquat


#: Resting poses whose tipping tilts are this close (deg) tie for the most stable.
STABLE_TIE_DEG = 1.0


def start_pose(poses: list, file_pose, start=None) -> np.ndarray:
    """The start orientation (4,): pose ``start`` of ``poses`` (an index, or an orientation that
    one of them matches, used as given); None, the most stable (the largest tipping tilt; of
    those within :data:`STABLE_TIE_DEG`, the one nearest the file's pose ``file_pose``, taken as
    it is where it rests in it)."""
    if start is None:
        best = max(p.tip_deg for p in poses)
        tied = [p for p in poses if p.tip_deg >= best - STABLE_TIE_DEG]
        down = resting.body_down(file_pose)
        pose = max(tied, key=lambda p: float(p.normal @ down))
        return np.asarray(file_pose, float) if pose.normal @ down > np.cos(np.radians(1.0)) else pose.quat
    if isinstance(start, (int, np.integer)) and not isinstance(start, bool):
        if not 0 <= start < len(poses):
            raise InvalidInput(f"start pose {start} does not exist: the object rests in poses 0–{len(poses) - 1} (cfjax poses)")
        return poses[start].quat
    q = unit_quaternion("start", [float(v) for v in start.split(",")] if isinstance(start, str) else start)
    resting.match(poses, q, what=f"start {start!r}")
    return q


def _open_edges(model: mujoco.MjModel, mesh: int = 0) -> int:
    """How many edges of ``mesh``'s faces bound one face only (0: watertight)."""
    faces = model.mesh_face[model.mesh_faceadr[mesh]: model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    return int((count == 1).sum())


def object_vertices(plant: mujoco.MjModel) -> np.ndarray:
    """(V, 3) vertices of the object's collision hull in its body frame (the box's 8 corners)."""
    g = plant.geom("object").id
    if plant.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        s = plant.geom_size[g]
        return np.array([[x, y, z] for x in (-s[0], s[0]) for y in (-s[1], s[1]) for z in (-s[2], s[2])])
    return hull_vertices(plant, plant.geom_dataid[g])


def _mount(plant: mujoco.MjModel, qpos, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(the arm's base in the world, the tray in the flange's frame), both (4, 4), from MuJoCo's
    kinematics at ``qpos``."""
    d = mujoco.MjData(plant)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(plant, d)
    pose = lambda b: np.block([[d.xmat[b].reshape(3, 3), d.xpos[b][:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    flange = pose(plant.body("flange").id)
    return flange @ np.linalg.inv(robot.flange_pose(qpos[:robot.n])), np.linalg.inv(flange) @ pose(plant.body("tray").id)
