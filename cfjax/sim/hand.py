"""The in-hand scene: the LEAP hand palm up, one free object resting on its palm, a floor.

The hand is the robot (``cfjax.robot.Hand``): 16 joints whose position servos track
joint-velocity commands as eq. (1)'s impedance, ``K_v = kp h + c``; its bodies are
gravity-compensated, as the arm's are. Its model is MuJoCo Menagerie's, vendored with its licence
in ``cfjax/robots/leap_hand`` (collision geoms only: boxes, and a convex mesh for each fingertip).
The object is the free body; its body frame is put at its centre of mass with its principal axes,
as on the tray (``cfjax.scene``). It starts where it settles on the palm when dropped over the
palm's middle with the hand at its start.

The CF model's contacts are the palm's and the fingertips' (``HandScene.query``,
``cfjax.fingers``): pure JAX over the hand's kinematic tree, read from MuJoCo here, so that a plan
re-queries them at every predicted state. MuJoCo simulates every link's contacts.
"""

import dataclasses
import functools
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from cfjax.core import fingers
from cfjax.core.checks import InvalidInput, fraction, one_of, positive
from cfjax.core.model import KAPPA, MODELS, SCALINGS, STICK
from cfjax.core.robot import Hand, fmt
from cfjax.core.rotations import axis_angle, quat_angle, quat_mul
from cfjax.sim.scene import FRICTION, PERIOD, ObjectSpec, get_object, object_vertices, principal_frame

#: The vendored LEAP hand (MuJoCo Menagerie's ``leap_hand``, MIT licence).
LEAP_DIR = Path(__file__).resolve().parents[1] / "robots" / "leap_hand"
#: The LEAP hand's command bound (rad/s): a fingertip 0.1 m from its knuckle moves at 0.3 m/s,
#: well inside the Dynamixel servos' no-load speed.
LEAP_SPEED = 3.0
#: The LEAP hand's start (rad): the index, middle and ring fingertips 4–11 mm from the +x face of
#: the cube resting on the palm, at its mid-height, and the thumb's tip 5 mm from its −y face, no
#: other link touching it (a grid search over each finger's joints, the thumb at its limit). From
#: straight fingers, 10 cm from the cube, no plan reached for it.
LEAP_START = np.array([0.8, 0.0, 1.7, 1.0, 0.6, 0.0, 1.6, 1.4, 0.8, 0.0, 1.7, 1.0, -0.34, 1.18, 1.35, 1.88])
#: The cube on the palm: 5 cm, 0.1 kg. A 6 cm cube's diagonal, 8.5 cm, is longer than the
#: palm's 8 cm face: half turned, it overhangs.
HAND_CUBE = ObjectSpec("cube", 0.1, half_size=(0.025,) * 3)
#: Where an object is dropped onto the palm (x, y, m, world): over its flat middle, between the
#: fingers' knuckles and the thumb.
PALM_CENTRE = (-0.06, 0.04)
#: The largest object (its longest side, m) the palm holds: the palm is 10 cm by 12 cm.
MAX_OBJECT_SIZE = 0.09
#: How long (s) a dropped object settles before its pose is the start; it has settled when it
#: moved less than SETTLED_MOVE (m, rad) in the last SETTLED_S (s).
SETTLE_S, SETTLED_S, SETTLED_MOVE = 1.5, 0.2, 1e-3
#: How high (m) over the palm's highest point the object's lowest point is dropped from.
DROP = 0.005
#: Decimals to which the hull's triangles' planes are compared: n is a unit vector, d in m.
PLANE_DIGITS = 9
#: The palm's boxes whose tops are this near (m) the face the object rests on make up that face.
FACE_DEPTH = 0.003


@functools.cache
def leap_hand(mjcf: str | None = None) -> Hand:
    """The LEAP hand of the MJCF file ``mjcf`` (default: the vendored right hand): its joints,
    limits, servo gains, damping and fingertips (the geoms named ``*_tip``) as MuJoCo reads them, the command bound :data:`LEAP_SPEED`, and
    :data:`LEAP_START` as its start. A file that does not load, or that is not a hand of 16 joints
    with one position servo per joint in the joints' order, is refused."""
    path = Path(mjcf) if mjcf is not None else LEAP_DIR / "right_hand.xml"
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise InvalidInput(f"the hand model {str(path)!r} does not load: {e}") from e
    joints = tuple(m.joint(i).name for i in range(m.njnt))
    servo = (m.nu == m.njnt and np.array_equal(m.actuator_trnid[:, 0], np.arange(m.njnt))
             and np.all(m.actuator_biasprm[:, 1] == -m.actuator_gainprm[:, 0]))
    if not servo or m.njnt != len(LEAP_START):
        raise InvalidInput(f"the hand model {str(path)!r} is not a LEAP hand: it needs {len(LEAP_START)} joints with one "
                           f"position actuator each, in the joints' order ({m.njnt} joints, {m.nu} actuators)")
    tips = tuple(m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.endswith("_tip"))
    damping = m.dof_damping[m.jnt_dofadr] - m.actuator_biasprm[:, 2]  # the joint's and the servo's (biasprm: -kv)
    return Hand("leap", joints, str(path.resolve()), tips, m.jnt_range[:, 0].copy(), m.jnt_range[:, 1].copy(),
                np.full(m.njnt, LEAP_SPEED), m.actuator_gainprm[:, 0].copy(), damping, LEAP_START.copy())


@dataclasses.dataclass(frozen=True)
class HandScene:
    """The compiled in-hand scene and the constants the planner reads (the same names as
    ``cfjax.scene.Scene``'s, where they mean the same).

    Attributes:
      obj: the object. plant: the simulated MuJoCo model.
      mass: object mass (kg); inertia: (3,) principal inertia (kg m²).
      q_up: (4,) the object's start orientation; p_ref: (3,) its start position (m), settled.
      q_ref: (n,) the hand's start configuration (rad). palm_top: height (m) of the object's lowest
        point at the start: below it by ``cfjax.tasks.FELL`` the object has been dropped.
      vertices: (V, 3) the object's collision hull in its body frame. robot: the hand.
      palm: (5,) the palm's face: x_min, x_max, y_min, y_max (world, m) of its top boxes, and the
        face's height (m), ``palm_top``.
      tree: the hand's kinematic tree and fingertips (``cfjax.fingers.Tree``). planes: (F, 4) the
        object's hull's faces in its body frame (n, d: n · x + d ≤ 0 inside).
      friction: μ of the object's contacts.
      period: the control period (s). kappa: the CF model's κ. cf_model: see ``cfjax.model.MODELS``.
      stick: the sticking variant's σ (``cfjax.model``).
      scaling: how the CF model's gains are built: ``"touching"`` (``cfjax.model.SCALINGS``), so
        that the fingers near the object do not weaken the palm's support.
    """

    #: How far the offscreen camera stands from the object's start (m): the palm and the fingers in view.
    view_distance = 0.3

    obj: ObjectSpec
    plant: mujoco.MjModel
    mass: float
    inertia: np.ndarray
    q_up: np.ndarray
    p_ref: np.ndarray
    q_ref: np.ndarray
    palm_top: float
    vertices: np.ndarray
    robot: Hand
    palm: np.ndarray
    tree: fingers.Tree
    planes: np.ndarray
    friction: float = FRICTION
    period: float = PERIOD
    kappa: float = KAPPA
    cf_model: str = MODELS[0]
    stick: float = STICK
    scaling: str = "touching"

    def __post_init__(self):
        one_of("cf_model", self.cf_model, MODELS), one_of("scaling", self.scaling, SCALINGS), fraction("stick", self.stick)

    @property
    def kv(self) -> np.ndarray:
        """(n,) eq. (1)'s gains (N m s/rad): the hand's for the control period, ``robot.kv(period)``."""
        return self.robot.kv(self.period)

    @property
    def object_body(self) -> int:
        return self.plant.body("object").id

    @property
    def object_geom(self) -> int:
        return self.plant.geom("object").id

    @functools.cached_property
    def query(self):
        """The pure ``query(qpos) -> Contacts`` of the palm and the fingertips (``cfjax.fingers``)."""
        return fingers.hand_contacts(self.tree, self.vertices, self.planes, self.palm, self.friction)

    def requery(self):
        """``around(qpos0) -> query``: a plan's query at every predicted state, the same
        everywhere (:attr:`query`: the hand's kinematics are exact, not linearised)."""
        return lambda qpos0: self.query

    def initial_qpos(self, p=None, quat=None) -> np.ndarray:
        """(n + 7,) qpos: the hand at ``q_ref``, the object at ``p`` (default ``p_ref``), ``quat`` (default ``q_up``)."""
        return np.concatenate([self.q_ref, self.p_ref if p is None else p, self.q_up if quat is None else quat])

    def start_qpos(self, seed: int, pos_noise=0.005, yaw_noise_deg=5.0) -> np.ndarray:
        """(n + 7,) trial ``seed``'s start: the settled pose with uniform noise of ``pos_noise`` (m)
        on the position (x, y) and of ``yaw_noise_deg`` on the yaw."""
        rng = np.random.default_rng(seed)
        p = self.p_ref + np.r_[rng.uniform(-pos_noise, pos_noise, 2), 0.0]
        yaw = np.deg2rad(rng.uniform(-yaw_noise_deg, yaw_noise_deg))
        return self.initial_qpos(p=p, quat=np.asarray(quat_mul(axis_angle([0, 0, 1.0], yaw), self.q_up)))


def _xml(hand: Hand, obj: ObjectSpec, geom_pose, friction: float) -> str:
    """The scene's MJCF: the hand's file, its bodies gravity-compensated, with a floor, a light and
    the object (its geom placed by ``geom_pose``, (pos, quat) strings) added."""
    text = Path(hand.mjcf).read_text()
    if "</worldbody>" not in text or "</asset>" not in text:
        raise InvalidInput(f"the hand model {hand.mjcf!r} needs an <asset> and a <worldbody> section")
    body = (f'<geom name="floor" type="plane" size="1 1 0.1" rgba="0.3 0.35 0.4 1"/>'
            f'<light pos="0 0 1" dir="0 0 -1"/>'
            f'<body name="object" pos="{PALM_CENTRE[0]} {PALM_CENTRE[1]} 0.3"><freejoint name="object"/>'
            f'<geom name="object" {obj.geom_xml()} pos="{geom_pose[0]}" quat="{geom_pose[1]}" mass="{obj.mass}" '
            f'friction="{friction} 0.005 0.0001" rgba="0.9 0.5 0.1 1"/></body>')
    text = text.replace("<body ", '<body gravcomp="1" ')  # the hand's bodies, as the arm's: eq. (1) has no gravity on the robot
    text = text.replace("</worldbody>", body + "</worldbody>", 1).replace("</asset>", obj.asset_xml() + "</asset>", 1)
    return text.replace("</mujoco>", '<visual><global offwidth="640" offheight="480"/></visual></mujoco>')


def _compile(xml: str, hand: Hand, obj: ObjectSpec) -> mujoco.MjModel:
    folder = Path(hand.mjcf).parent
    assets = {p.name: p.read_bytes() for p in folder.iterdir() if p.suffix.lower() in (".obj", ".stl", ".msh")}
    try:
        return mujoco.MjModel.from_xml_string(xml, assets | obj.assets())
    except ValueError as e:
        raise InvalidInput(f"MuJoCo could not build the hand's scene for {obj.name}: {e}") from e


def settle(plant: mujoco.MjModel, qpos, seconds: float = SETTLE_S) -> np.ndarray:
    """qpos (n + 7,) after ``seconds`` of simulation from ``qpos`` at rest, the hand holding its
    joints. The object must have settled: over the last :data:`SETTLED_S` it moved less than
    :data:`SETTLED_MOVE` (m, and as many radians). Its speed is no test: the hand's stiff contacts
    (Menagerie's solref) keep a resting cube rocking at ~0.1 rad/s, a few µm."""
    d = mujoco.MjData(plant)
    d.qpos[:] = qpos
    n = plant.nu
    d.ctrl[:] = qpos[:n]
    mujoco.mj_step(plant, d, nstep=round((seconds - SETTLED_S) / plant.opt.timestep))
    before = d.qpos[n:].copy()
    mujoco.mj_step(plant, d, nstep=round(SETTLED_S / plant.opt.timestep))
    moved = max(np.linalg.norm(d.qpos[n:n + 3] - before[:3]), quat_angle(d.qpos[n + 3:], before[3:]))
    if moved > SETTLED_MOVE:
        raise InvalidInput(f"the object does not come to rest on the palm: it still moved {1000 * moved:.2g} mm (or mrad) "
                           f"in {SETTLED_S} s after {seconds - SETTLED_S} s")
    return d.qpos.copy()


def _palm_boxes(plant: mujoco.MjModel) -> np.ndarray:
    """(B, 6) the world-aligned bounds (x_min, x_max, y_min, y_max, z_min, z_max; m) of the palm's
    box geoms, those fixed to the world."""
    d = mujoco.MjData(plant)
    mujoco.mj_kinematics(plant, d)
    box = (plant.geom_type == mujoco.mjtGeom.mjGEOM_BOX) & (plant.geom_bodyid > 0) & (plant.body_weldid[plant.geom_bodyid] == 0)
    reach = np.einsum("gij,gj->gi", np.abs(d.geom_xmat[box].reshape(-1, 3, 3)), plant.geom_size[box])
    lo, hi = d.geom_xpos[box] - reach, d.geom_xpos[box] + reach
    return np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1], lo[:, 2], hi[:, 2]], axis=1)


def _palm_face(plant: mujoco.MjModel, top: float) -> np.ndarray:
    """(5,) the palm's face at height ``top`` (m): the x, y bounds of the boxes that reach within
    :data:`FACE_DEPTH` of it, and ``top``."""
    b = _palm_boxes(plant)
    b = b[b[:, 5] >= top - FACE_DEPTH]
    return np.array([b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max(), top])


def face_planes(verts) -> np.ndarray:
    """(F, 4) the faces of the convex hull of ``verts`` (V, 3): n, d with n · x + d ≤ 0 inside,
    |n| = 1; a face's triangles merged into one plane (a cube's twelve into six), since every
    fingertip's vertex is measured against every plane."""
    return np.unique(np.round(ConvexHull(verts).equations, PLANE_DIGITS), axis=0)


def _tree(plant: mujoco.MjModel, hand: Hand) -> fingers.Tree:
    """The hand's kinematic tree and fingertips from ``plant`` (every body but the world and the object)."""
    bodies = [b for b in range(1, plant.nbody) if b != plant.body("object").id]
    index = {b: i for i, b in enumerate(bodies)}
    joint = [int(plant.jnt_qposadr[plant.body_jntadr[b]]) if plant.body_jntnum[b] == 1 else -1 for b in bodies]
    if any(plant.body_jntnum[b] > 1 for b in bodies) or any(plant.jnt_type[plant.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE
                                                            for b in bodies if plant.body_jntnum[b] == 1):
        raise InvalidInput(f"the hand model {hand.mjcf!r} must turn each body by one hinge at most")
    parent = [index.get(int(plant.body_parentid[b]), -1) for b in bodies]
    above = np.zeros((len(bodies), hand.n))
    for i in range(len(bodies)):
        a = i
        while a >= 0:
            if joint[a] >= 0:
                above[i, joint[a]] = 1.0
            a = parent[a]
    jnt = [plant.body_jntadr[b] for b in bodies]
    axis = np.array([plant.jnt_axis[j] if j >= 0 else np.zeros(3) for j in jnt])
    anchor = np.array([plant.jnt_pos[j] if j >= 0 else np.zeros(3) for j in jnt])
    tips, verts = [], []
    for name in hand.tips:
        g = plant.geom(name).id
        mesh = plant.geom_dataid[g]
        v = plant.mesh_vert[plant.mesh_vertadr[mesh]:plant.mesh_vertadr[mesh] + plant.mesh_vertnum[mesh]]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, plant.geom_quat[g])
        tips.append(index[int(plant.geom_bodyid[g])]), verts.append(plant.geom_pos[g] + v @ R.reshape(3, 3).T)
    size = max(len(v) for v in verts)
    verts = np.stack([np.concatenate([v, np.repeat(v[:1], size - len(v), axis=0)]) for v in verts])
    return fingers.Tree(pos=plant.body_pos[bodies].copy(), quat=plant.body_quat[bodies].copy(), axis=axis, anchor=anchor,
                        above=above, tip_verts=verts, parent=tuple(parent), joint=tuple(joint), tip_body=tuple(tips))


def build_hand_scene(obj: ObjectSpec | str = "cube", *, mass: float | None = None, density: float | None = None,
                     scale: float = 1.0, hand: Hand | None = None, friction: float = FRICTION,
                     assets=None) -> HandScene:
    """The in-hand scene for ``obj`` on ``hand`` (default :func:`leap_hand`): ``"cube"``
    (:data:`HAND_CUBE`), or an object of ``cfjax.scene.get_object`` (a mesh path with its ``mass``
    or ``density`` and ``scale``). An object longer than :data:`MAX_OBJECT_SIZE` is refused, and
    so is one that does not come to rest on the palm."""
    hand = leap_hand() if hand is None else hand
    friction = positive("friction", friction)
    if obj == "cube":  # the hand's own cube: get_object checks the mass or density given
        get_object("cube", mass, density=density)
        side = 2 * HAND_CUBE.half_size[0]
        obj = dataclasses.replace(HAND_CUBE, mass=mass or (HAND_CUBE.mass if density is None else density * side**3))
    elif isinstance(obj, str):
        obj = get_object(obj, mass=mass, assets=assets, density=density, scale=scale)
    m0 = _compile(_xml(hand, obj, ("0 0 0", "1 0 0 0"), friction), hand, obj)
    geom_pose, mass, inertia, _ = principal_frame(m0, obj.name)
    plant = _compile(_xml(hand, obj, geom_pose, friction), hand, obj)
    verts = object_vertices(plant)
    size = float(np.ptp(verts, axis=0).max())
    if size > MAX_OBJECT_SIZE:
        raise InvalidInput(f"object {obj.name!r} is {100 * size:.1f} cm across; the palm holds objects up to "
                           f"{100 * MAX_OBJECT_SIZE:.0f} cm")
    n = hand.n
    drop = np.concatenate([hand.q_ref, [*PALM_CENTRE, _palm_boxes(plant)[:, 5].max() + DROP - verts[:, 2].min()], [1.0, 0, 0, 0]])
    rest = settle(plant, drop)
    d = mujoco.MjData(plant)
    d.qpos[:] = rest
    mujoco.mj_kinematics(plant, d)
    lowest = float((d.xpos[plant.body("object").id] + verts @ d.xmat[plant.body("object").id].reshape(3, 3).T)[:, 2].min())
    if lowest < 0.05:
        raise InvalidInput(f"object {obj.name!r} does not rest on the palm: dropped over it, it came to rest at "
                           f"{fmt(rest[n:n + 3])} m")
    return HandScene(obj, plant, mass, inertia, rest[n + 3:] / np.linalg.norm(rest[n + 3:]), rest[n:n + 3],
                     hand.q_ref.copy(), lowest, verts, hand, _palm_face(plant, lowest), _tree(plant, hand),
                     face_planes(verts), float(friction))
