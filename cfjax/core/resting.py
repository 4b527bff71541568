"""Resting poses from geometry: the faces of an object's convex hull it can rest on, on a flat tray.

A face is a resting pose when the centre of mass, projected along the face's normal, falls inside
it with room to spare: at least :data:`MIN_MARGIN` from every edge, and far enough that the object
must tilt by :data:`MIN_TIP_DEG` before it tips over (``atan(margin / height)``); and when it is a
face of the shape rather than one facet of a curved surface's hull (at least
:data:`MIN_AREA_FRACTION` of the hull's area: each facet of a 32-vertex sphere's hull is 3 %). The
yaw about the vertical is free. Pure numpy and SciPy's convex hull: the body frame is the object's inertial frame
(``cfjax.scene.Scene.vertices``), so the centre of mass is the origin.
"""

import dataclasses
import functools

import numpy as np

from cfjax.core.checks import InvalidInput
from cfjax.core.rotations import axis_angle, quat_conj, quat_mul, quat_to_mat

#: Named targets: a rotation of the initial orientation about a base-frame axis (axis, degrees).
TARGETS = {
    "z+90": ((0, 0, 1), 90.0), "z-90": ((0, 0, 1), -90.0), "z180": ((0, 0, 1), 180.0),
    "x+90": ((1, 0, 0), 90.0), "x-90": ((1, 0, 0), -90.0), "x180": ((1, 0, 0), 180.0),
    "y+90": ((0, 1, 0), 90.0), "y-90": ((0, 1, 0), -90.0), "y180": ((0, 1, 0), 180.0),
}

#: The least distance (m) from the projected centre of mass to the face's edges.
MIN_MARGIN = 0.002
#: The least tilt (deg) that tips a resting object over.
MIN_TIP_DEG = 10.0
#: The least share of the hull's surface a face must have.
MIN_AREA_FRACTION = 0.04
#: Hull facets whose normals differ by less than this (deg) are one face (a mesh's flat base is
#: often a few slightly tilted facets).
COPLANAR_DEG = 5.0
#: Hull vertices within this distance (m) of the face's plane touch the tray when it rests on it.
SUPPORT_TOL = 0.002
#: A rounded side (a pebble's bottom, a scan's) is many small facets of which none is a face by the
#: rules above, yet the object rocks on them and comes back. A support region is the facets whose
#: normals lie within this angle (deg) of a facet the object balances on; it holds the object when
#: tilting it by that whole angle, in every direction, still raises the centre of mass (the
#: region's ``tip_deg``, :func:`_tip_deg`). Measured: a flattened ellipsoid's flat sides (axes
#: 9 × 7 × 3 cm, 300 hull points) hold it to 30–42°, a 32-vertex sphere's facets to 21° and a
#: 400-point sphere's to 14°: neutral, refused. A cube's faces (90° apart) stay its only poses.
REGION_DEG = 25.0
#: The largest tip (deg) from one resting face to another that a route takes as one move (a
#: cube's tip over an edge is 90°).
MAX_TIP_DEG = 120.0
#: A yaw longer than this (deg) is turned through its midpoint: a route's moves stay clear of the
#: 180° where the orientation cost has no slope.
MAX_YAW_DEG = 100.0
#: The most tips a route takes.
MAX_TIPS = 3


@dataclasses.dataclass(frozen=True, eq=False)  # poses compare by identity
class RestingPose:
    """One face to rest on.

    Attributes:
      normal: (3,) the face's outward unit normal in the body frame (it points down when resting).
      quat: (4,) w-x-y-z body orientation that puts the face down (the least rotation from identity).
      height: the centre of mass above the surface (m).
      margin: the projected centre of mass's distance to the face's nearest edge (m).
      tip_deg: the tilt that tips it over, atan(margin / height) (deg).
      area: the face's area (m²).
    """

    normal: np.ndarray
    quat: np.ndarray
    height: float
    margin: float
    tip_deg: float
    area: float


def resting_poses(vertices) -> list[RestingPose]:
    """The resting poses of the convex hull of ``vertices`` (V, 3) (m, body frame, centre of mass at
    the origin), the most stable (largest tipping tilt) first. Raises ``InvalidInput`` when there
    is none (a sphere, a needle). Computed once per shape: a sweep asks for each row's route and
    move, 16 ms each on a 2-core CPU."""
    v = np.asarray(vertices, float)
    return list(_resting_poses(v.tobytes(), v.shape))


@functools.lru_cache(maxsize=64)
def _resting_poses(data: bytes, shape: tuple) -> tuple[RestingPose, ...]:
    from scipy.spatial import ConvexHull

    v = np.frombuffer(data).reshape(shape)
    hull = ConvexHull(v)
    normals, areas = hull.equations[:, :3], np.array([_area(v[t]) for t in hull.simplices])
    clusters = []  # facet indices whose normals are within COPLANAR_DEG of the cluster's first
    for i in np.argsort(-areas):
        c = next((c for c in clusters if normals[c[0]] @ normals[i] > np.cos(np.radians(COPLANAR_DEG))), None)
        c.append(i) if c is not None else clusters.append([i])
    poses, seen = [], set()
    for c in clusters:
        n = (areas[c, None] * normals[c]).sum(0)
        n /= np.linalg.norm(n)
        height = float(np.max(v @ n))
        support = np.flatnonzero(v @ n >= height - SUPPORT_TOL)
        if len(support) < 3 or tuple(support) in seen:
            continue
        seen.add(tuple(support))
        if (p := _pose(v[support], n, height)) is not None and p.area >= MIN_AREA_FRACTION * hull.area:
            poses.append(p)
    poses = _distinct(poses + _regions(v, hull, normals, areas, poses))
    if not poses:
        raise InvalidInput(f"the object has no stable resting face on a flat tray (none is {100 * MIN_AREA_FRACTION:g} % of "
                           f"its surface, holds its centre of mass {MIN_MARGIN * 1000:g} mm inside its edges and needs "
                           f"{MIN_TIP_DEG:g}° to tip): a sphere or a needle?")
    return tuple(sorted(poses, key=lambda p: -p.tip_deg))


#: Resting poses whose normals are this close (deg) are one pose, the most stable kept: each of a
#: nearly flat side's facet groups holds the object on its own.
SAME_POSE_DEG = 20.0


def _distinct(poses: list[RestingPose]) -> list[RestingPose]:
    """``poses`` without any within :data:`SAME_POSE_DEG` of a more stable one."""
    kept = []
    for p in sorted(poses, key=lambda p: -p.tip_deg):
        if all(p.normal @ k.normal < np.cos(np.radians(SAME_POSE_DEG)) for k in kept):
            kept.append(p)
    return kept


def _regions(v, hull, normals, areas, faces) -> list[RestingPose]:
    """The resting poses on rounded support regions (:data:`REGION_DEG`) that no face of ``faces``
    already holds. A region is seeded by a facet the object balances on (the centre of mass
    projects inside it along its normal n); it holds the object where tilting it off n in any
    direction raises the centre of mass (:func:`_tip_deg`) through REGION_DEG, the largest first."""
    found = []
    for i in np.argsort(-areas):
        n = normals[i]
        if any(p.normal @ n > np.cos(np.radians(REGION_DEG)) for p in faces + found):
            continue
        tri = v[hull.simplices[i]]
        if _pose(tri, n, float(tri[0] @ n), limits=False) is None:
            continue  # it does not balance on this facet
        members = np.flatnonzero(normals @ n > np.cos(np.radians(REGION_DEG)))
        if areas[members].sum() < MIN_AREA_FRACTION * hull.area or (tip := _tip_deg(v, n)) < REGION_DEG:
            continue
        height = float(np.max(v @ n))
        margin = height * np.tan(np.radians(tip))  # where a face's edge would be, to tip at that tilt
        if margin >= MIN_MARGIN:
            found.append(RestingPose(n, _face_down(n), height, margin, tip, float(areas[members].sum())))
    return found


def _plane_basis(n) -> tuple[np.ndarray, np.ndarray]:
    """(u, w): unit vectors (3,) that with the unit normal ``n`` make a right-handed frame."""
    u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _tip_deg(v, n, azimuths=16) -> float:
    """The least tilt (deg, to 1°) off ``n`` in any of ``azimuths`` directions at which the centre
    of mass stops rising: the height of the origin over the tray, max(v · n), is its potential."""
    u, w = _plane_basis(n)
    a = np.linspace(0, 2 * np.pi, azimuths, endpoint=False)
    t = np.radians(np.arange(1, 91))[:, None, None]
    dirs = np.cos(t) * n + np.sin(t) * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * w)  # (90, azimuths, 3)
    h = np.max(dirs @ v.T, axis=-1)  # (90, azimuths): the centre's height at each tilt
    h = np.concatenate([np.full((1, azimuths), np.max(v @ n)), h])
    falls = np.diff(h, axis=0) <= 0  # the tilt past which it rolls on by itself
    return float(np.min(np.where(falls.any(0), falls.argmax(0), 90)))


def _area(tri) -> float:
    return 0.5 * float(np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0])))


def _pose(points, n, height, limits=True) -> RestingPose | None:
    """The face with outward normal ``n`` through ``points`` at distance ``height`` from the
    centre of mass, or None when it cannot hold the object (``limits``: with MIN_MARGIN and
    MIN_TIP_DEG; else with the centre of mass anywhere inside)."""
    if height <= 0:
        return None
    u, w = _plane_basis(n)
    xy = np.c_[points @ u, points @ w]  # the face in its plane; the centre of mass projects to (0, 0)
    from scipy.spatial import ConvexHull

    try:
        poly = xy[ConvexHull(xy).vertices]  # counter-clockwise
    except Exception:  # collinear support points: an edge, not a face
        return None
    edges = np.roll(poly, -1, axis=0) - poly
    inward = np.c_[-edges[:, 1], edges[:, 0]] / np.linalg.norm(edges, axis=1)[:, None]
    margin = float(np.min(np.sum(inward * (0.0 - poly), axis=1)))  # signed distance of the origin to each edge
    tip = float(np.degrees(np.arctan2(margin, height)))
    if margin < (MIN_MARGIN if limits else 0.0) or (limits and tip < MIN_TIP_DEG):
        return None
    area = 0.5 * float(np.abs(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])))
    return RestingPose(n, _face_down(n), float(height), margin, tip, area)


def _face_down(n) -> np.ndarray:
    """The least rotation (w, x, y, z) taking the body direction ``n`` to the world's −z."""
    down = np.array([0.0, 0.0, -1.0])
    axis, c = np.cross(n, down), float(np.dot(n, down))
    if np.linalg.norm(axis) < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1.0, 0, 0])
    q = np.r_[1.0 + c, axis]
    return q / np.linalg.norm(q)


def targets(poses: list[RestingPose], q_up, yaws_deg=(0.0, 90.0, 180.0, 270.0)) -> list[str]:
    """``"w,x,y,z"`` targets for every resting pose at each yaw: from the upright orientation
    ``q_up``, the least rotation that puts the pose's face down (a tip over an edge), then a turn
    by the yaw about the vertical."""
    out, up = [], match(poses, q_up)
    R = _matrix(q_up)
    for p in poses:
        tip = np.asarray(q_up) if p is up else quat_mul(_face_down(R @ p.normal), q_up)  # upright is q_up itself
        for yaw in yaws_deg:
            q = np.asarray(quat_mul(axis_angle((0.0, 0.0, 1.0), np.radians(yaw)), tip), float)
            out.append(target_name(q / np.linalg.norm(q), q_up))
    return out


def target_name(q, q_up) -> str:
    """The target word for orientation ``q`` (4,): the name in :data:`TARGETS` that turns
    ``q_up`` there, where one does; else ``"w,x,y,z"`` rounded to 7 decimals (no ``-0``, no
    ``-4.4e-08``)."""
    for name, (axis, deg) in TARGETS.items():
        if abs(float(np.dot(np.asarray(quat_mul(axis_angle(axis, np.radians(deg)), q_up)), q))) > 1 - 1e-6:  # float32 rounding
            return name
    return ",".join(f"{round(float(c), 7) + 0.0:.7g}" for c in q)


def route(poses: list[RestingPose], q_from, q_to) -> list[np.ndarray]:
    """The orientations (4,) from ``q_from`` to ``q_to`` (both resting), each one move from the
    last: tips over an edge from resting face to resting face (each at most :data:`MAX_TIP_DEG`),
    then the yaw left about the vertical, through its midpoint when longer than
    :data:`MAX_YAW_DEG`. Of the routes of at most :data:`MAX_TIPS` tips, the one of least
    rotation (degrees of tips plus yaw). Starts with ``q_from``, ends with ``q_to``."""
    q_from, q_to = (np.asarray(q, float) / np.linalg.norm(q) for q in (q_from, q_to))
    start, goal = (poses.index(match(poses, q)) for q in (q_from, q_to))
    normals = np.array([p.normal for p in poses])
    tip_deg = np.degrees(np.arccos(np.clip(normals @ normals.T, -1.0, 1.0)))

    def paths(path):
        yield path
        if len(path) <= MAX_TIPS:
            for j in np.flatnonzero((tip_deg[path[-1]] <= MAX_TIP_DEG) & (tip_deg[path[-1]] > 0)):
                if j not in path:
                    yield from paths(path + [int(j)])

    best = None
    for path in paths([start]):
        if path[-1] != goal:
            continue
        tips = [q_from]
        for j in path[1:]:
            tips.append(np.asarray(quat_mul(_face_down(_matrix(tips[-1]) @ normals[j]), tips[-1]), float))
        yaw = _yaw_between(tips[-1], q_to)
        cost = sum(tip_deg[a, b] for a, b in zip(path, path[1:])) + abs(np.degrees(yaw))
        if best is None or cost < best[0] - 1e-6:
            mid = [np.asarray(quat_mul(axis_angle((0.0, 0.0, 1.0), yaw / 2), tips[-1]), float)]
            best = (cost, tips + (mid if abs(np.degrees(yaw)) > MAX_YAW_DEG else []) + [q_to])
    if best is None:
        raise InvalidInput(f"no route of at most {MAX_TIPS} tips of at most {MAX_TIP_DEG:g}° reaches face {goal} from face {start}")
    out = [best[1][0]]
    for q in best[1][1:]:  # a move of less than a degree is none
        if 1.0 - abs(float(q @ out[-1])) > 1e-5:
            out.append(q)
    return out if len(out) > 1 else out + [q_to]


def _yaw_between(q_a, q_b) -> float:
    """The turn (rad, in (−π, π]) about the vertical from ``q_a`` to ``q_b``, which rest on the same face."""
    rel = np.asarray(quat_mul(q_b, quat_conj(q_a)), float)
    return float(np.angle(np.exp(1j * 2 * np.arctan2(rel[3], rel[0]))))


def body_down(quat) -> np.ndarray:
    """(3,) the body-frame direction that points down (world −z) at orientation ``quat`` (w, x, y, z)."""
    return _matrix(quat).T @ np.array([0.0, 0.0, -1.0])


def _matrix(quat) -> np.ndarray:
    """(3, 3) rotation matrix of a quaternion (w, x, y, z), in float64 numpy."""
    q = np.asarray(quat, float)
    return np.asarray(quat_to_mat(q / np.linalg.norm(q)), float)


def match(poses: list[RestingPose], quat, tol_deg: float = 10.0, what: str = "that orientation") -> RestingPose:
    """The resting pose whose face is down at orientation ``quat`` (within ``tol_deg``). Raises
    ``InvalidInput`` naming ``what`` and the nearest poses when the object cannot rest so."""
    d = body_down(quat)
    angles = [float(np.degrees(np.arccos(np.clip(p.normal @ d, -1.0, 1.0)))) for p in poses]
    best = int(np.argmin(angles))
    if angles[best] <= tol_deg:
        return poses[best]
    near = sorted(range(len(poses)), key=lambda i: angles[i])[:3]
    listed = "; ".join(f"face {i} ({angles[i]:.0f}° away, target {','.join(f'{c:.4g}' for c in poses[i].quat)})" for i in near)
    raise InvalidInput(f"the object cannot rest in {what}: no face is within {tol_deg:g}° of down "
                       f"(the nearest: {listed})")
