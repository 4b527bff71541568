"""Logged motion, the input of ``cfjax.identify``: one ``.npz`` file per run.

The format (arrays named as below; times on one clock, in s)::

    t        (N,)    time of each joint reading and command, strictly increasing
    q, dq    (N, J)  joint positions (rad) and velocities (rad/s) at t, of the robot's J joints
    u        (N, J)  the joint-velocity command sent at t[k] and held until t[k+1] (rad/s)
    pose_t   (M,)    capture time of each object pose, strictly increasing
    pose     (M, 7)  object position (m) and quaternion (w, x, y, z), of the object's mesh frame
    tau_ext  (N, J)  optional: external joint torques over [t[k], t[k+1]) (N m; the FR3 reports
                     them), the only source of the object's mass (see ``cfjax.identify``)

A :class:`Recorder` writes cfjax's own runs: give it each observation and command of a
:class:`cfjax.controller.Controller` loop.
"""

import dataclasses
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np

from cfjax.core import checks

#: Poses captured closer than this (s) after the one before are the same pose logged twice: the
#: first is kept (a camera of 1 kHz is faster than any cfjax fits to).
MIN_POSE_GAP = 1e-3
#: The arrays every log has, and the optional one.
REQUIRED = ("t", "q", "dq", "u", "pose_t", "pose")
OPTIONAL = ("tau_ext",)


@dataclasses.dataclass(frozen=True)
class Log:
    """One run's logged motion (see the module docstring for the fields); ``name`` says where it
    came from in error messages."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    pose_t: np.ndarray
    pose: np.ndarray
    tau_ext: np.ndarray | None = None
    name: str = "log"

    def __post_init__(self):
        self.check()

    def check(self):
        """Shapes, finite values, monotonic times, unit quaternions; raises
        :class:`cfjax.checks.InvalidInput` naming the array and the bad entry."""
        n = len(np.atleast_1d(self.t))
        m = len(np.atleast_1d(self.pose_t))
        j = np.shape(self.q)[1] if np.ndim(self.q) == 2 else -1  # the robot's joints, as q has them
        shapes = {"t": (n,), "q": (n, j), "dq": (n, j), "u": (n, j), "pose_t": (m,), "pose": (m, 7), "tau_ext": (n, j)}
        for key, shape in shapes.items():
            value = getattr(self, key)
            if value is not None:
                object.__setattr__(self, key, checks.finite(f"{self.name}: {key}", value, shape))
        for key in ("t", "pose_t"):
            step = np.diff(getattr(self, key))
            if np.any(step <= 0):
                k = int(np.argmax(step <= 0))
                raise checks.InvalidInput(f"{self.name}: {key} must be strictly increasing; {key}[{k + 1}] = "
                                          f"{getattr(self, key)[k + 1]!r} follows {getattr(self, key)[k]!r}")
        keep = _spaced(self.pose_t, MIN_POSE_GAP)
        if not keep.all():
            warnings.warn(f"{self.name}: {int((~keep).sum())} of {len(keep)} poses follow the one before by less than "
                          f"{MIN_POSE_GAP * 1e3:g} ms; each is taken as that pose logged twice, and the first is kept",
                          stacklevel=3)
            object.__setattr__(self, "pose_t", self.pose_t[keep])
            object.__setattr__(self, "pose", self.pose[keep])
        norm = np.linalg.norm(self.pose[:, 3:], axis=1)
        off = np.abs(norm - 1) > 1e-3
        if np.any(off):
            k = int(np.argmax(off))
            raise checks.InvalidInput(f"{self.name}: pose[{k}] has a quaternion of norm {norm[k]:.6g}; poses hold "
                                      f"(x, y, z, qw, qx, qy, qz) with a unit quaternion")
        object.__setattr__(self, "pose", np.concatenate([self.pose[:, :3], self.pose[:, 3:] / norm[:, None]], axis=1))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0


def _spaced(t, gap) -> np.ndarray:
    """(len(t),) which of the increasing times ``t`` come at least ``gap`` after the last one kept."""
    keep, last = np.ones(len(t), bool), -np.inf
    for k, tk in enumerate(t):
        keep[k] = tk - last >= gap
        last = tk if keep[k] else last
    return keep


def save(path, log: Log) -> Path:
    """Write ``log`` to ``path`` (.npz)."""
    path = checks.writable("log", path, (".npz",))
    arrays = {k: getattr(log, k) for k in REQUIRED + OPTIONAL if getattr(log, k) is not None}
    np.savez_compressed(path, **arrays)
    return path


def load(path) -> Log:
    """Read and check a log; every problem is an :class:`cfjax.checks.InvalidInput` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise checks.InvalidInput(f"log {str(path)!r} does not exist" if not path.exists() else f"log {str(path)!r} is not a file")
    if not zipfile.is_zipfile(path):  # a .npz is a zip of .npy files; np.load would take other files another way
        raise checks.InvalidInput(f"log {str(path)!r} is not a .npz file (not a zip archive of arrays: empty, truncated, "
                                  f"or another format; np.savez writes logs)")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        why = "it holds Python objects, not numeric arrays" if "allow_pickle" in str(e) else f"{type(e).__name__}: {e}"
        raise checks.InvalidInput(f"log {str(path)!r} is damaged: an array in it cannot be read ({why})") from None
    missing = [k for k in REQUIRED if k not in arrays]
    if missing:
        raise checks.InvalidInput(f"log {str(path)!r} lacks {', '.join(missing)} (it has {', '.join(sorted(arrays)) or 'nothing'}; "
                                  f"see cfjax.logs for the format)")
    return Log(**{k: arrays[k] for k in REQUIRED + OPTIONAL if k in arrays}, name=str(path))


class Recorder:
    """Collects a loop's joint readings, commands and new poses into a :class:`Log`::

        cmd = ctrl(obs); recorder.add(obs, cmd.u)         # every period
        recorder.add_torque(tau_ext)                      # optional, the same period's
        logs.save("run.npz", recorder.log())
    """

    def __init__(self):
        self.rows, self.poses, self.torques = [], [], []

    def add(self, obs, u):
        """The observation (:class:`cfjax.controller.Observation`) and the command sent for it."""
        self.rows.append((obs.t, np.asarray(obs.q, float), np.asarray(obs.dq, float), np.asarray(u, float)))
        if obs.pose is not None and (not self.poses or obs.pose[0] > self.poses[-1][0]):
            t, p, quat = obs.pose
            self.poses.append((float(t), np.concatenate([p, quat])))

    def add_torque(self, tau_ext):
        """The external joint torques (J,) over the period of the last :meth:`add`."""
        self.torques.append(np.asarray(tau_ext, float))

    def log(self, name: str = "recorded") -> Log:
        columns = list(zip(*self.rows)) or [()] * 4
        t = np.array(columns[0], float)
        q, dq, u = (np.array(c, float) if c else np.zeros((0, 0)) for c in columns[1:])
        pose_t = np.array([p[0] for p in self.poses], float)
        pose = np.array([p[1] for p in self.poses], float).reshape(-1, 7)
        tau = np.array(self.torques) if self.torques else None
        return Log(t, q, dq, u, pose_t, pose, tau, name=name)
