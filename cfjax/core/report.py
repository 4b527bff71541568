"""What a benchmark or a run reports: the machine, versions, summary statistics, safe JSON."""

import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np


def machine() -> dict:
    """CPU model (or GPU name), core count and library versions."""
    import jax
    import mujoco

    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    dev = jax.devices()[0]
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "device": dev.device_kind if dev.platform != "cpu" else f"cpu ({cpu})",
        "platform": dev.platform,
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
    }


def describe(machine_info: dict) -> str:
    m = machine_info
    return f"device: {m['device']} | {m['cores']} cores | jax {m['jax']} | mujoco {m['mujoco']}"


def spread(x) -> dict:
    """Median, p10, p90 and mean of ``x``."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return {"median": float("nan"), "p10": float("nan"), "p90": float("nan"), "mean": float("nan"), "n": 0}
    return {
        "median": float(np.median(x)),
        "p10": float(np.percentile(x, 10)),
        "p90": float(np.percentile(x, 90)),
        "mean": float(np.mean(x)),
        "n": int(x.size),
    }


def jsonable(obj):
    """``obj`` with arrays as lists and every NaN or infinity as None: JSON that standard parsers
    read (they reject ``NaN``)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):  # NumPy and JAX arrays and scalars
        return jsonable(obj.tolist())
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return str(obj)


def write_json(path, obj) -> None:
    """Write ``obj`` as JSON (:func:`jsonable`) atomically: an interrupted run leaves no
    half-written file. The file gets the usual mode for new files (the umask's)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(jsonable(obj), f, indent=2, allow_nan=False)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def table(headers, rows) -> str:
    """A plain fixed-width text table."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    fmt = lambda r: "  ".join(c.rjust(w) for c, w in zip(r, widths))
    return "\n".join([fmt(cells[0]), fmt(["-" * w for w in widths])] + [fmt(r) for r in cells[1:]])
