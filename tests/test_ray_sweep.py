"""Sweeps on a local Ray cluster (two CPU workers): the same outcomes as in one process, a killed
worker retried, resume, and what is refused before any work."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cfjax.core import checks
from cfjax.faces import cli
from cfjax.loops import ray_sweep, sweep
from cfjax.core.checks import InvalidInput

SMALL = dict(move="sliding", objects=["cube"], targets=["z+90"], trials=4, steps=40, backend="mujoco", preset="sliding")
SHARD = 2


def trials(out) -> dict:
    """Each trial's outcome by (row, seed); a trial counted twice would fail the length check."""
    found = [((r["task"], r["object"], r["target"], o["seed"]), o) for r in out["rows"] for o in r["outcomes"]]
    assert len(dict(found)) == len(found)
    return dict(found)


@pytest.fixture(scope="module")
def in_process():
    """The in-process sweep with batches of the shards' size."""
    return trials(sweep.run(**SMALL, batch_size=SHARD, progress=False))


def test_shards_give_the_in_process_outcomes_and_resume_runs_only_what_is_missing(tmp_path, in_process):
    pytest.importorskip("ray")
    sw, _ = sweep.prepare(**SMALL)
    out = ray_sweep.run(sw, SHARD, tmp_path, num_cpus=2, progress=False)
    assert out["failed_shards"] == [] and out["resumed"] == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shard-00000.json", "shard-00001.json", ray_sweep.MANIFEST]
    assert trials(out) == in_process
    assert [r["trials"] for r in out["rows"]] == [SMALL["trials"]]

    (tmp_path / "shard-00001.json").unlink()  # as if the sweep had been stopped before its last shard
    again = ray_sweep.run(sw, SHARD, tmp_path, resume=True, num_cpus=2, progress=False)
    assert again["resumed"] == 1 and len(again["shards"]) == 2
    assert trials(again) == in_process

    other, _ = sweep.prepare(**(SMALL | {"seed": 100}))
    with pytest.raises(InvalidInput, match="another sweep \\(not the same seed: 0 there, 100 here"):
        ray_sweep.run(other, SHARD, tmp_path, resume=True)
    with pytest.raises(InvalidInput, match="holds a sweep's shards already"):
        ray_sweep.run(sw, SHARD, tmp_path)


def _kill_first_shard(stop: threading.Event) -> int | None:
    """SIGKILL the first process running a shard (Ray titles it ``ray::run_shard``); its pid."""
    while not stop.is_set():
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                title = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if title.startswith(b"ray::run_shard"):
                os.kill(int(pid), signal.SIGKILL)
                return int(pid)
        time.sleep(0.02)
    return None


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds Ray's workers in /proc")
def test_a_worker_killed_mid_shard_is_retried_and_nothing_is_lost_or_counted_twice(tmp_path, in_process):
    pytest.importorskip("ray")
    sw, _ = sweep.prepare(**SMALL)
    stop, result = threading.Event(), {}
    killer = threading.Thread(target=lambda: result.update(pid=_kill_first_shard(stop)))
    killer.start()
    try:
        out = ray_sweep.run(sw, SHARD, tmp_path, num_cpus=2, progress=False)
    finally:
        stop.set()
        killer.join()
    assert result["pid"] is not None, "no shard's worker was seen running"
    assert out["failed_shards"] == []
    assert result["pid"] not in {json.loads((tmp_path / f"shard-0000{i}.json").read_text())["pid"] for i in range(2)}
    assert trials(out) == in_process


def test_a_shard_that_fails_on_its_worker_is_reported_beside_the_others_results(tmp_path, box_stl):
    pytest.importorskip("ray")
    mesh = box_stl(tmp_path / "brick.stl", (0.06, 0.05, 0.04))
    sw, _ = sweep.prepare(**(SMALL | {"objects": ["cube", (str(mesh), 0.1)], "trials": 1, "steps": 10}))
    mesh.unlink()  # as on a node without the mesh
    out = ray_sweep.run(sw, SHARD, tmp_path / "shards", num_cpus=2, progress=False)
    assert [f["object"] for f in out["failed_shards"]] == [str(mesh)]
    assert "does not exist" in out["failed_shards"][0]["error"]
    assert [r["object"] for r in out["rows"]] == ["cube"]


def _record(n=SHARD) -> dict:
    """A shard's record of ``n`` trials, as a worker returns it."""
    return {"outcomes": [{"success": True, "success_strict": False, "steps": 10, "steps_strict": None, "pos_err": 0.01,
                          "pos_err_std": 0.0, "quat_err": 0.01, "quat_err_std": 0.0, "final_pos_err": 0.01,
                          "final_quat_err": 0.01, "reason": "success (paper criterion only)"}] * n,
            "timing": {"compile_s": 1.0, "run_s": 2.0, "steps": 40}, "wall_s": 3.0, "host": "a", "pid": 1, "device": "cpu"}


def test_a_failed_shard_is_reported_and_the_others_are_kept():
    sw, _ = sweep.prepare(**SMALL)
    batches = sw.batches(SHARD)
    out = ray_sweep.merge(sw, batches, {0: _record(), 1: {"error": "RuntimeError: boom"}}, wall_s=4.0)
    assert out["failed_shards"] == [{"shard": 1, "object": "cube", "trials": SHARD, "error": "RuntimeError: boom"}]
    assert [r["trials"] for r in out["rows"]] == [SHARD]
    assert [o["seed"] for o in out["rows"][0]["outcomes"]] == [0, 1]


@pytest.mark.parametrize("flags, message", [
    (["--executor", "ray", "--shard-size", "0"], "shard size must be > 0, got 0"),
    (["--executor", "ray", "--address", "127.0.0.1:1"], "no Ray cluster answers at '127.0.0.1:1'"),
    (["--executor", "ray", "--address", "nowhere"], "--address must be HOST:PORT"),
    (["--executor", "ray", "--batch-size", "2"], "--batch-size does not apply to --executor ray"),
    (["--shard-size", "5"], "--shard-size does not apply to --executor local"),
    (["--executor", "dask"], "unknown --executor 'dask'"),
])
def test_bad_ray_options_are_refused_before_any_work(flags, message, capsys):
    pytest.importorskip("ray")
    assert cli.main(["sweep", "--objects", "cube", "--targets", "z+90", *flags]) == 2
    assert message in capsys.readouterr().err


def test_without_ray_the_message_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert cli.main(["sweep", "--objects", "cube", "--executor", "ray"]) == 2
    assert "pip install 'cfjax[ray]'" in capsys.readouterr().err


def test_resume_refuses_a_folder_without_a_sweep_or_of_other_source(tmp_path, monkeypatch):
    sw, _ = sweep.prepare(**SMALL)
    fp = ray_sweep.fingerprint(sw, SHARD)
    with pytest.raises(InvalidInput, match="holds no sweep"):
        ray_sweep.ShardDir(tmp_path, fp, resume=True)
    ray_sweep.ShardDir(tmp_path, fp, resume=False)
    with pytest.raises(InvalidInput, match="not the same cfjax source"):
        ray_sweep.ShardDir(tmp_path, fp | {"cfjax_source": "0123456789abcdef"}, resume=True)
    assert ray_sweep.ShardDir(tmp_path, fp, resume=True).written(sw.batches(SHARD)) == {}


def test_a_sweep_interrupted_on_the_command_line_resumes_with_what_it_wrote(tmp_path):
    pytest.importorskip("ray")
    out, shards = tmp_path / "sweep.json", tmp_path / "sweep.shards"
    flags = [sys.executable, "-m", "cfjax", "sweep", "--objects", "cube", "--targets", "z+90", "--trials", "6",
             "--steps", "40", "--backend", "mujoco", "--preset", "sliding", "--executor", "ray", "--shard-size", "1",
             "--json", str(out)]
    proc = subprocess.Popen(flags, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not (shards / "shard-00000.json").exists() and not (shards / "shard-00001.json").exists():
        assert proc.poll() is None and time.monotonic() < deadline, "no shard was written"
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "--resume goes on" in err and not out.exists(), err[-3000:]
    written = {p.name for p in shards.glob("shard-*.json")}
    assert 1 <= len(written) < 6

    done = subprocess.run([*flags, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["resumed"] == len(written) and len(result["shards"]) == 6
    assert sorted(o["seed"] for o in result["rows"][0]["outcomes"]) == list(range(6))
    assert "shards resumed" in done.stdout


def _written_sweep(folder, **changes):
    """A sweep of SMALL (with ``changes``) whose two shards are written in ``folder``: (sweep, batches)."""
    sw, _ = sweep.prepare(**(SMALL | changes))
    batches = sw.batches(SHARD)
    store = ray_sweep.ShardDir(folder, ray_sweep.fingerprint(sw, SHARD), resume=False)
    for i, b in enumerate(batches):
        store.write(i, b, _record(len(b.jobs)))
    return sw, batches


def test_shard_files_without_their_manifest_are_refused_not_taken_as_written(tmp_path):
    _written_sweep(tmp_path, targets=["z180"])
    (tmp_path / ray_sweep.MANIFEST).unlink()  # another sweep's shards, its manifest gone
    sw, _ = sweep.prepare(**SMALL)
    with pytest.raises(InvalidInput, match="holds shard files .* but no sweep.json"):
        ray_sweep.run(sw, SHARD, tmp_path)
    assert not (tmp_path / ray_sweep.MANIFEST).exists()  # nothing written over them


def test_a_shard_copied_from_another_sweep_is_refused_naming_the_file(tmp_path):
    _written_sweep(tmp_path / "other", targets=["z180"])
    sw, batches = _written_sweep(tmp_path / "this")
    (tmp_path / "this" / "shard-00001.json").write_bytes((tmp_path / "other" / "shard-00001.json").read_bytes())
    store = ray_sweep.ShardDir(tmp_path / "this", ray_sweep.fingerprint(sw, SHARD), resume=True)
    with pytest.raises(InvalidInput, match="shard-00001.json is not this sweep's shard 1 \\(its sweep is"):
        store.written(batches)


@pytest.mark.parametrize("damage, message", [
    (lambda r: r | {"outcomes": []}, "holds 0 outcomes for the shard's 2 trials"),
    (lambda r: {k: v for k, v in r.items() if k != "timing"}, "timing is missing"),
    (lambda r: r | {"timing": {"compile_s": "1"}}, "timing.compile_s is missing"),
    (lambda r: [r], "holds a JSON list, not an object"),
    (lambda r: r | {"jobs": r["jobs"][:1]}, "its jobs is"),
    ("{\"outcomes\": [", "not a shard's record \\(JSONDecodeError"),
    ("", "not a shard's record \\(JSONDecodeError"),
])
def test_a_damaged_or_edited_shard_is_refused_naming_the_file(tmp_path, damage, message):
    sw, batches = _written_sweep(tmp_path)
    path = tmp_path / "shard-00000.json"
    path.write_text(damage if isinstance(damage, str) else json.dumps(damage(json.loads(path.read_text()))))
    store = ray_sweep.ShardDir(tmp_path, ray_sweep.fingerprint(sw, SHARD), resume=True)
    with pytest.raises(InvalidInput, match=f"shard-00000.json.*{message}"):
        store.written(batches)


def test_a_manifest_that_is_not_an_object_is_refused(tmp_path):
    sw, _ = _written_sweep(tmp_path)
    (tmp_path / ray_sweep.MANIFEST).write_text("[]")
    with pytest.raises(InvalidInput, match="sweep.json is not a sweep's manifest \\(it holds a JSON list"):
        ray_sweep.ShardDir(tmp_path, ray_sweep.fingerprint(sw, SHARD), resume=True)


def test_resume_into_a_folder_that_cannot_be_written_is_refused_before_any_shard(tmp_path, monkeypatch):
    sw, _ = _written_sweep(tmp_path)
    (tmp_path / "shard-00001.json").unlink()  # one shard to run

    def refuse(*args, dir=None, **kw):  # as a read-only folder is for a user who is not root
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(checks.tempfile, "mkstemp", refuse)
    started = []
    monkeypatch.setattr(ray_sweep, "start", lambda *a, **k: started.append(1))
    with pytest.raises(InvalidInput, match="--shard-dir .*cannot write in .*Permission denied"):
        ray_sweep.run(sw, SHARD, tmp_path, resume=True)
    assert not started
