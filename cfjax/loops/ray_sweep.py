"""Sweeps on Ray: a sweep's batches as Ray tasks (shards), each written to a folder as it ends.

    cfjax sweep --move all --executor ray --shard-size 20 --shard-dir protocol.shards [--address HOST:PORT] [--resume]

A shard is one batch of :func:`cfjax.sweep.make_batches`: at most ``shard_size`` trials of one
object (rows × a seed range), run in a Ray worker by :func:`cfjax.sweep.execute`, asking for one
GPU where the cluster has GPUs and one CPU otherwise. A trial's outcome depends on the batch it
was planned in (see :func:`cfjax.sweep.run`), so shards of size S give, trial for trial, the
outcomes of ``cfjax sweep --batch-size S`` in one process.

The driver writes ``sweep.json`` (the sweep's fingerprint: selection, settings, shard size and a
digest of cfjax's source) into the folder first, then ``shard-NNNNN.json`` as each shard ends.
``resume`` skips the shards already written, once the fingerprint shows the folder holds this
sweep. A worker lost mid-shard is retried by Ray (:data:`RETRIES` times); a shard that raises is
reported with its error, and the other shards' results are kept.

Without ``address`` a local Ray is started here; with it the sweep joins that cluster, whose every
node needs the same cfjax source installed (a shard run by other source is refused), the meshes
under ``CFJAX_ASSETS`` (passed on to the workers) and any mesh path the sweep names.
"""

import dataclasses
import hashlib
import json
import logging
import os
import socket
import sys
import time
import warnings
from pathlib import Path

import jax

from cfjax.core import checks, report
from cfjax.loops import programs
from cfjax.loops import sweep as engine

#: Trials per shard by default.
SHARD_SIZE = 20
#: Ray's retries of a shard whose worker died (a task that raises is not retried).
RETRIES = 3
#: Seconds to wait for a cluster's address to answer before refusing it.
CONNECT_TIMEOUT_S = 5.0
MANIFEST = "sweep.json"


def require_ray():
    """The ``ray`` module, or a message saying how to install it."""
    try:
        import ray
    except ImportError:
        raise checks.InvalidInput("--executor ray needs Ray, an optional extra: pip install 'cfjax[ray]'") from None
    return ray


def check(shard_size=SHARD_SIZE, address=None):
    """Refuse a shard size that is not a positive number of trials, a missing Ray, or an address
    (``HOST:PORT``, ``ray://HOST:PORT`` or ``auto``) that does not answer, before any work."""
    engine.check_batch_size("shard size", shard_size)
    require_ray()
    if address is None or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise checks.InvalidInput(f"--address must be HOST:PORT, ray://HOST:PORT or auto, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        raise checks.InvalidInput(f"no Ray cluster answers at {address!r} ({e.strerror or e}); "
                                  f"start one with `ray start --head`, or leave --address out for a local one") from None


def fingerprint(sw: engine.Sweep, shard_size: int) -> dict:
    """What decides a sweep's shards and their outcomes, as JSON data (JAX's precision here too:
    the workers take it from the driver)."""
    fp = {"rows": sw.rows, "trials": sw.trials, "seed": sw.seed, "settings": dataclasses.asdict(sw.settings),
          "shard_size": shard_size, "x64": bool(jax.config.jax_enable_x64), "cfjax_source": programs.source_digest()[:16]}
    return json.loads(json.dumps(fp))


class ShardDir:
    """The folder of one sweep's shards: its fingerprint in :data:`MANIFEST`, a file per shard.

    Each shard file carries the sweep's digest (of its fingerprint), its index and its jobs (move,
    target, seed), and is checked against them when read: a file from another sweep, edited or
    damaged, is refused with its name, never merged."""

    def __init__(self, path, fp: dict, resume: bool):
        """Open ``path`` for the sweep ``fp``, refusing a folder that holds another sweep, one
        that holds this one without ``resume`` (which would be run twice), shard files without a
        manifest, or a folder that cannot be written, before any work."""
        self.path = Path(path)
        self.digest = hashlib.sha256(json.dumps(fp, sort_keys=True).encode()).hexdigest()[:16]
        manifest = self.path / MANIFEST
        checks.writable("--shard-dir", self.file(0), (".json",))  # resumed or not: before any shard runs
        if resume and not manifest.exists():
            raise checks.InvalidInput(f"--resume: {str(self.path)!r} holds no sweep (no {MANIFEST}); leave --resume out to start one")
        if manifest.exists():
            held = self._read(manifest, "a sweep's manifest")
            if not resume:
                raise checks.InvalidInput(f"{str(self.path)!r} holds a sweep's shards already: pass --resume to go on "
                                          f"with it, or give another --shard-dir")
            differ = [k for k in fp if held.get(k) != fp[k]]
            if differ:
                k = differ[0]
                raise checks.InvalidInput(f"--resume: {str(self.path)!r} holds another sweep (not the same "
                                          f"{k.replace('_', ' ')}: {_short(held.get(k))} there, {_short(fp[k])} here)")
        else:
            strays = sorted(p.name for p in self.path.glob("shard-*.json"))
            if strays:
                raise checks.InvalidInput(f"{str(self.path)!r} holds shard files ({strays[0]}, ...) but no {MANIFEST}: they "
                                          f"may be another sweep's; give an empty --shard-dir or remove them")
            report.write_json(manifest, fp)

    def file(self, i: int) -> Path:
        return self.path / f"shard-{i:05d}.json"

    def written(self, batches: list) -> dict[int, dict]:
        """The shards of ``batches`` written with results, by index (a failed shard runs again),
        each checked against its batch."""
        found = {i: self._checked(i, b) for i, b in enumerate(batches) if self.file(i).exists()}
        return {i: r for i, r in found.items() if "error" not in r}

    def write(self, i: int, batch, record: dict):
        report.write_json(self.file(i), record | self._identity(i, batch))

    def _identity(self, i: int, batch) -> dict:
        """What ties a shard's file to its sweep and batch."""
        return {"sweep": self.digest, "shard": i, "object": batch.object_name, "jobs": [list(j) for j in batch.jobs]}

    def _checked(self, i: int, batch) -> dict:
        """Shard ``i``'s record, refused with the file's name unless it is this sweep's, of this
        batch, and whole."""
        path = self.file(i)
        rec = self._read(path, "a shard's record")
        want = self._identity(i, batch)
        differ = [k for k in want if rec.get(k) != want[k]]
        if differ:
            raise checks.InvalidInput(f"{path} is not this sweep's shard {i} (its {differ[0]} is {_short(rec.get(differ[0]))}, "
                                      f"this sweep's {_short(want[differ[0]])}): remove it to run that shard again")
        if "error" in rec:
            return rec
        outcomes, timing = rec.get("outcomes"), rec.get("timing")
        if not isinstance(outcomes, list) or len(outcomes) != len(batch.jobs):
            n = len(outcomes) if isinstance(outcomes, list) else "no list of"
            raise checks.InvalidInput(f"{path} holds {n} outcomes for the shard's {len(batch.jobs)} trials: remove it to "
                                      f"run that shard again")
        fields = {"timing": dict, "wall_s": (int, float), "host": str, "device": str}
        bad = [k for k, kind in fields.items() if not isinstance(rec.get(k), kind)]
        bad += [f"timing.{k}" for k in ("compile_s", "run_s") if not bad and not isinstance(timing.get(k), (int, float))]
        bad += [f"outcomes[{j}]" for j, o in enumerate(outcomes) if not isinstance(o, dict) or "success" not in o]
        if bad:
            raise checks.InvalidInput(f"{path} is damaged ({bad[0]} is missing or of the wrong type): remove it to run "
                                      f"that shard again")
        return rec

    @staticmethod
    def _read(path: Path, what: str) -> dict:
        try:
            doc = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise checks.InvalidInput(f"{path} is not {what} ({type(e).__name__}: {e})") from None
        if not isinstance(doc, dict):
            raise checks.InvalidInput(f"{path} is not {what} (it holds a JSON {type(doc).__name__}, not an object)")
        return doc


def _short(v, n: int = 60) -> str:
    s = json.dumps(v)
    return s if len(s) <= n else s[: n - 3] + "..."


def start(address=None, num_cpus=None):
    """Join the Ray cluster at ``address``, or start a local one of ``num_cpus`` (default: every
    core); the workers get this process's ``CFJAX_ASSETS``."""
    ray = require_ray()
    env = {k: os.environ[k] for k in ("CFJAX_ASSETS",) if k in os.environ}
    try:
        with warnings.catch_warnings():  # Ray's processes fork and exec at once: JAX's threads are not copied
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
            ray.init(address=address, num_cpus=None if address else num_cpus, include_dashboard=False,
                     logging_level=logging.WARNING, runtime_env={"env_vars": env} if env else None)
    except (ConnectionError, RuntimeError) as e:
        raise checks.InvalidInput(f"Ray did not start or join {address or 'a local cluster'}: {e}") from None


def run_shard(sw: engine.Sweep, batch: engine.Batch, x64: bool) -> dict:
    """One shard, where it runs, in JAX's 64-bit precision or not (``x64``, as the driver's): its
    outcomes (one per job), timing, start (Unix time), host, process, device and source digest."""
    jax.config.update("jax_enable_x64", x64)
    started, t0 = time.time(), time.perf_counter()
    outs, timings, _, _ = engine.execute(sw, [batch], progress=False)
    return {"outcomes": outs[0], "timing": timings[0], "started": started, "wall_s": time.perf_counter() - t0,
            "host": socket.gethostname(), "pid": os.getpid(), "device": report.machine()["device"],
            "cfjax_source": programs.source_digest()[:16]}


def merge(sw: engine.Sweep, batches: list, records: dict, wall_s: float, **extra) -> dict:
    """The sweep's result (the shape of :func:`cfjax.sweep.run`'s) from its shards' records by
    index; a record with an ``error`` is listed under ``failed_shards`` and counts no trial."""
    done = sorted(i for i, r in records.items() if "error" not in r)
    timings = [records[i]["timing"] for i in done]
    failed = [{"shard": i, "object": batches[i].object_name, "trials": len(batches[i].jobs), "error": r["error"]}
              for i, r in sorted(records.items()) if "error" in r]
    devices = sorted({records[i]["device"] for i in done}) or ["none"]
    return engine.summary(sw, [batches[i] for i in done], [records[i]["outcomes"] for i in done], timings,
                          sum(t["compile_s"] for t in timings), sum(t["run_s"] for t in timings), wall_s,
                          device="; ".join(devices), executor="ray", concurrent=False, failed_shards=failed,
                          shards=[{"shard": i, "host": records[i]["host"], "wall_s": records[i]["wall_s"]} for i in done],
                          **extra)


def run(sw: engine.Sweep, shard_size: int = SHARD_SIZE, shard_dir="sweep.shards", address=None, resume=False,
        progress=True, num_cpus=None) -> dict:
    """Run ``sw`` (from :func:`cfjax.sweep.prepare`) on Ray in shards of at most ``shard_size``
    trials, each written under ``shard_dir`` as it ends (see the module docstring); ``num_cpus``
    sizes a local Ray (default: every core). Returns the merged result, with ``failed_shards``,
    ``shards`` (host and wall time of each) and ``resumed`` (shards read back, not run)."""
    check(shard_size, address)
    batches = sw.batches(shard_size)
    store = ShardDir(shard_dir, fingerprint(sw, shard_size), resume)
    records = store.written(batches)
    say = (lambda text: print(f"ray: {text}", file=sys.stderr, flush=True)) if progress else (lambda text: None)
    todo = [i for i in range(len(batches)) if i not in records]
    t0 = time.perf_counter()
    say(f"{len(batches)} shards of at most {shard_size} trials ({sum(len(b.jobs) for b in batches)} trials); "
        f"{len(records)} written already in {store.path}, {len(todo)} to run")
    if todo:
        _dispatch(sw, batches, todo, store, records, address, num_cpus, say)
    return merge(sw, batches, records, time.perf_counter() - t0, resumed=len(batches) - len(todo), shard_size=shard_size)


def _dispatch(sw, batches, todo, store, records, address, num_cpus, say):
    """Run the shards ``todo`` on Ray, each written to ``store`` and put in ``records`` as it ends."""
    ray = require_ray()
    t0, total = time.perf_counter(), sum(len(b.jobs) for b in batches)
    start(address, num_cpus)
    try:
        res = ray.cluster_resources()
        gpus = 1 if res.get("GPU", 0) >= 1 else 0
        say(f"{'joined ' + address if address else 'local Ray'}: {int(res.get('CPU', 0))} CPUs, {int(res.get('GPU', 0))} "
            f"GPUs; each shard asks for {'1 GPU' if gpus else '1 CPU'} (started in {time.perf_counter() - t0:.1f} s)")
        task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=RETRIES)(run_shard)
        x64 = bool(jax.config.jax_enable_x64)
        pending = {task.remote(sw, batches[i], x64): i for i in todo}
        trials_done = total - sum(len(batches[i].jobs) for i in todo)
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(ref)
            b = batches[i]
            try:
                rec = ray.get(ref)
            except ray.exceptions.RayError as e:
                rec = {"error": f"{type(e).__name__}: {str(e).strip().splitlines()[-1]}"}
            if "error" not in rec and rec["cfjax_source"] != programs.source_digest()[:16]:
                rec = {"error": f"the worker on {rec['host']} runs other cfjax source ({rec['cfjax_source']}, "
                                f"here {programs.source_digest()[:16]}): install the same cfjax on every node"}
            store.write(i, b, rec)
            records[i] = rec
            trials_done += len(b.jobs)
            what = (f"failed: {rec['error']}" if "error" in rec else
                    f"{rec['wall_s']:.1f} s on {rec['host']} (compile {rec['timing']['compile_s']:.1f} s)")
            say(f"shard {i + 1}/{len(batches)} ({b.object_name}, {len(b.jobs)} trials) {what}; "
                f"{trials_done}/{total} trials, {time.perf_counter() - t0:.0f} s")
    except KeyboardInterrupt:  # the shards still running end with this driver (their owner)
        print(f"ray: interrupted; {len(records)} of {len(batches)} shards are in {store.path}: --resume goes on",
              file=sys.stderr, flush=True)
        raise
    finally:
        ray.shutdown()
