"""Batched success-rate sweeps: many trials (targets × seeds) of one object advance together.

Backends:

* ``mjx``: one jit-compiled ``lax.scan`` over control steps holds, for the whole batch, the MJX
  plant (``mjx.step``, ``substeps`` per control step), the MJX contact query, the MPC plan and the
  success bookkeeping, vmapped over trials. Runs on CPU or GPU; with several devices the batch is
  sharded over them (``jax.sharding``), with no change to the call.
* ``mujoco``: a CPU MuJoCo plant per trial, stepped in turn; the plans of all trials in one
  vmapped call. The same seeds as ``mjx``, for comparing the two.

The scan is run in chunks of steps so that a progress bar can move between them. The ``mjx``
batches are all compiled first, then stepped at once, each from a thread of its own (:func:`run`).
"""

import contextlib
import copy
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from cfjax import model
from cfjax.contacts import MujocoContacts, mjx_contacts
from cfjax.evaluation import Tracker, initial_qpos, outcome, track
from cfjax.mpc import MPC
from cfjax.scene import Scene
from cfjax.sim import Plant

BACKENDS = ("mjx", "mujoco")
MJX_SOLVER_CAPS = (10, 10)  # the mjx backend's Newton and line-search caps (RESULTS §8)


def _initial(scene, seeds):
    return np.stack([initial_qpos(scene, np.random.default_rng(s)) for s in seeds])


def _stack(trees):
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def _shard(tree, n):
    """Put a batch (leading axis ``n``) across all devices when there are several."""
    devices = jax.devices()
    if len(devices) == 1 or n % len(devices):
        return tree
    mesh = jax.sharding.Mesh(np.array(devices), ("trials",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("trials"))
    return jax.device_put(tree, sharding)


def mjx_plant(scene: Scene, solver_caps=None):
    """The MJX model of ``scene``'s plant; ``solver_caps`` = (iterations, ls_iterations) replaces
    the model's caps on its Newton solver (100, 50). Under vmap MJX runs every line-search
    iteration up to the cap, where MuJoCo stops after a few (RESULTS §8)."""
    from mujoco import mjx

    plant = scene.plant
    if solver_caps is not None:
        plant = copy.deepcopy(plant)
        plant.opt.iterations, plant.opt.ls_iterations = solver_caps
    return mjx.put_model(plant)


def mjx_control_step(m, substeps: int):
    """``step(d, u) -> d``: one control step of the MJX plant ``m``, ``substeps`` ``mjx.step`` calls
    under the joint-velocity command ``u`` (7,) rad/s, in a ``lax.scan``."""
    from mujoco import mjx

    def step(d, u):
        return jax.lax.scan(lambda d, _: (mjx.step(m, d.replace(ctrl=u)), None), d, None, length=substeps)[0]

    return step


def compile_mjx(scene: Scene, mpc: MPC, tasks, seeds, steps: int, chunk: int = 25, solver_caps=None):
    """Trials of ``scene`` for ``tasks`` (a batched Task, one per trial) and ``seeds``, on MJX.

    Transfers the model, compiles the scan and returns ``go(progress=None, stop=None) ->
    (outcomes, timing)``, which steps the trials in chunks of ``chunk`` control steps until all are
    done or ``steps`` have run (or ``stop``, a ``threading.Event``, is set: then it raises
    ``KeyboardInterrupt``). ``progress(k)`` is called after each chunk of ``k`` steps. ``timing``:
    ``run_s``, the stepping's wall time, and ``steps``, the control steps run.
    """
    from mujoco import mjx

    m = mjx_plant(scene, solver_caps)
    query = mjx_contacts(scene)
    plant_step = mjx_control_step(m, max(1, round(mpc.params.h / scene.plant.opt.timestep)))
    limit = jnp.asarray(mpc.limit)
    n = len(seeds)
    n_dev = len(jax.devices())
    pad = (-n) % n_dev  # repeat the last trial so the batch splits evenly over the devices
    idx = np.r_[np.arange(n), np.full(pad, n - 1)]
    qpos0 = jnp.asarray(_initial(scene, np.asarray(seeds)[idx]))
    tasks = jax.tree.map(lambda a: a[idx], tasks)

    def init(q, seed):
        d = mjx.forward(m, mjx.make_data(m).replace(qpos=q))
        return d, mpc.init(jax.random.PRNGKey(seed)), Tracker.new()

    def control_step(carry, task, t):
        d, ps, tr = carry
        x = model.State.from_mujoco(d.qpos, d.qvel)
        tr = track(tr, t, task, x, scene.tray_top)
        u, ps, _ = mpc.plan_fn(ps, x, query(d.qpos), task)
        u = jnp.where(tr.done, 0.0, jnp.clip(u, -limit, limit))
        return plant_step(d, u), ps, tr

    def advance(carry, tasks, t0, t_end):
        def body(carry, t):  # from ``t_end`` on (in the last chunk) the trials stand still
            step = lambda c: jax.vmap(control_step, in_axes=(0, 0, None))(c, tasks, t)
            return jax.lax.cond(t < t_end, step, lambda c: c, carry), None

        carry, _ = jax.lax.scan(body, carry, t0 + jnp.arange(chunk))
        return carry

    carry = jax.jit(jax.vmap(init))(qpos0, jnp.asarray(np.asarray(seeds)[idx]))
    carry, tasks = _shard(carry, len(idx)), _shard(tasks, len(idx))
    same = jax.tree.map(lambda a: a.sharding, carry)  # the carry keeps its sharding from chunk to chunk
    advance = jax.jit(advance, out_shardings=same).lower(carry, tasks, np.int32(0), np.int32(steps)).compile()
    jax.block_until_ready(carry)

    def go(progress=None, stop=None):
        nonlocal carry
        t1 = time.perf_counter()
        done = 0
        while done < steps and not bool(jnp.all(carry[2].done)):
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            carry = jax.block_until_ready(advance(carry, tasks, np.int32(done), np.int32(steps)))
            step = min(chunk, steps - done)
            done += step
            if progress:
                progress(step)
        if progress and done < steps:  # every trial finished early
            progress(steps - done)
        run_s = time.perf_counter() - t1
        trackers = jax.device_get(carry[2])
        return [outcome(jax.tree.map(lambda a: a[i], trackers)) for i in range(n)], {"run_s": run_s, "steps": done}

    return go


def run_mujoco(scene: Scene, mpc: MPC, tasks, seeds, steps: int, progress=None):
    """The same trials with a CPU MuJoCo plant per trial and one vmapped plan call per step.

    Returns (outcomes, timing): ``compile_s`` up to the first plan, ``run_s`` the rest, ``steps`` run."""
    n = len(seeds)
    plants = [Plant(scene) for _ in range(n)]
    query = MujocoContacts(scene)
    for p, q in zip(plants, _initial(scene, seeds)):
        p.reset(q)
    ps = jax.vmap(mpc.init)(jnp.stack([jax.random.PRNGKey(s) for s in seeds]))
    tr = jax.vmap(lambda _: Tracker.new())(jnp.arange(n))
    plan = jax.jit(jax.vmap(mpc.plan_fn))
    observe = jax.jit(jax.vmap(track, in_axes=(0, None, 0, 0, None)))
    t0 = time.perf_counter()
    compile_s = None
    ran = 0
    for t in range(steps):
        qpos = np.stack([p.qpos for p in plants])
        x = model.State.from_mujoco(jnp.asarray(qpos), jnp.asarray(np.stack([p.qvel for p in plants])))
        tr = observe(tr, t, tasks, x, scene.tray_top)
        done = np.asarray(tr.done)
        if done.all():
            if progress:
                progress(steps - t)
            break
        contacts = _stack([query(q) for q in qpos])
        u, ps, _ = plan(ps, x, contacts, tasks)
        u = np.asarray(u)
        if compile_s is None:
            compile_s = time.perf_counter() - t0
            t0 = time.perf_counter()
        for i, p in enumerate(plants):
            p.step(np.zeros(7) if done[i] else u[i], mpc.params.h)
        ran += 1
        if progress:
            progress(1)
    trackers = jax.device_get(tr)
    outcomes = [outcome(jax.tree.map(lambda a: a[i], trackers)) for i in range(n)]
    return outcomes, {"compile_s": compile_s or 0.0, "run_s": time.perf_counter() - t0, "steps": ran}


@contextlib.contextmanager
def _memory_errors(batch: int):
    """Turn device memory exhaustion (a runtime error from XLA) into a message with a size to try."""
    try:
        yield
    except Exception as e:
        if "RESOURCE_EXHAUSTED" in str(e) or "out of memory" in str(e).lower():
            from cfjax import checks

            raise checks.InvalidInput(f"a batch of {batch} trials does not fit in device memory; "
                                      f"try batch_size={max(1, batch // 2)} (--batch-size)") from e
        raise


def selection(task: str, objects=None, targets=None) -> list[tuple[str, str, str]]:
    """The (task, object, target) rows of a sweep; defaults follow the paper's protocol."""
    from cfjax import checks, tasks
    from cfjax.scene import OBJECTS

    checks.one_of("task", task, ("sliding", "flipping", "all"))
    rows = []
    for name in ("sliding", "flipping") if task == "all" else (task,):
        objs = objects if objects is not None else (list(OBJECTS) if name == "sliding" else ["cube"])
        tgts = targets if targets is not None else list(tasks.SLIDING_TARGETS if name == "sliding" else tasks.FLIPPING_TARGETS)
        for t in tgts:
            tasks.parse_target(t)
        rows += [(name, o, t) for o in objs for t in tgts]
    if not rows:
        raise checks.InvalidInput("the selection is empty: give at least one object and one target")
    return rows


def run(task="sliding", objects=None, targets=None, trials=20, steps=500, backend="mjx", batch_size=None,
        optimizer="hybrid", chunk=25, assets=None, progress=True, solver_caps=None, concurrent=None) -> dict:
    """Run a sweep; returns the result dict (``rows``, ``wall_s``, ``compile_s``, ``device``, ...).

    Trials of one (task, object) group run as one batch (at most ``batch_size`` trials at a time);
    trial i of a row uses seed i. ``solver_caps``: see :func:`mjx_plant` (``mjx`` backend only;
    default :data:`MJX_SOLVER_CAPS`; (100, 50) gives the model's own).

    ``concurrent`` (``mjx`` backend; default: when no ``batch_size`` is given): compile every batch,
    then step them all at once, each from a thread of its own, so that the device runs one batch's
    kernels while another's thread waits on it; ``False`` compiles and steps the batches one after
    another, as a card that holds one batch at a time needs. ``compile_s`` and ``run_s`` are the
    two phases' wall times (one at a time: the sum of the batches' own); ``wall_s`` is the whole call;
    ``batches`` has each batch's task, object, trials, ``compile_s``, ``run_s`` and ``steps`` run.
    """
    from tqdm import tqdm

    from cfjax import checks, report, tasks
    from cfjax.evaluation import summarize
    from cfjax.mpc import make_mpc
    from cfjax.scene import build_scene

    checks.one_of("backend", backend, BACKENDS)
    if trials <= 0 or steps <= 0:
        raise checks.InvalidInput(f"trials and steps must be > 0, got {trials} and {steps}")
    if batch_size is not None and batch_size <= 0:
        raise checks.InvalidInput(f"batch size must be > 0, got {batch_size}")
    if solver_caps is not None:
        if backend != "mjx":
            raise checks.InvalidInput(f"solver_caps {solver_caps} apply to the mjx backend only, not {backend!r}")
        if len(solver_caps) != 2 or min(solver_caps) < 1:
            raise checks.InvalidInput(f"solver_caps must be two positive iteration counts, got {solver_caps}")
    elif backend == "mjx":
        solver_caps = MJX_SOLVER_CAPS
    if concurrent and backend != "mjx":
        raise checks.InvalidInput(f"concurrent batches need the mjx backend, not {backend!r}")
    concurrent = backend == "mjx" and (batch_size is None if concurrent is None else concurrent)
    rows = selection(task, objects, targets)
    groups = {}
    for name, obj, tgt in rows:
        groups.setdefault((name, obj), []).append(tgt)
    scenes = {obj: build_scene(obj, assets=assets) for _, obj in groups}
    info = report.machine()
    total = len(rows) * trials * steps
    bar = tqdm(total=total, desc=f"sweep ({backend})", unit="step", unit_scale=True, disable=not progress)
    batches = []  # (task name, object name, mpc, [(target, seed)])
    for (name, obj), tgts in groups.items():
        mpc = make_mpc(scenes[obj], name, optimizer)
        jobs = [(t, s) for t in tgts for s in range(trials)]
        size = batch_size or len(jobs)
        batches += [(name, obj, mpc, jobs[b : b + size]) for b in range(0, len(jobs), size)]

    def args(name, obj, mpc, batch):
        scene = scenes[obj]
        task_batch = jax.tree.map(lambda *x: jnp.stack(x), *[tasks.by_name(name, scene, t) for t, _ in batch])
        return scene, mpc, task_batch, [s for _, s in batch], steps

    def tick(batch):
        return lambda k: bar.update(k * len(batch))

    def build(b):
        t0 = time.perf_counter()
        return compile_mjx(*args(*b), chunk, solver_caps), time.perf_counter() - t0

    t_start, compile_s, run_s, outs, timings = time.perf_counter(), 0.0, 0.0, [], []
    with _memory_errors(max(len(b[-1]) for b in batches)):
        if concurrent:
            with ThreadPoolExecutor(len(batches)) as pool:
                gos = list(pool.map(build, batches))
                compile_s = time.perf_counter() - t_start
                stop = threading.Event()
                runs = [pool.submit(go, tick(b[-1]), stop) for (go, _), b in zip(gos, batches)]
                try:
                    outs, timings = zip(*(r.result() for r in runs))
                except BaseException:
                    stop.set()  # the other batches stop after their current chunk
                    raise
                run_s = time.perf_counter() - t_start - compile_s
                timings = [{"compile_s": c, **tm} for (_, c), tm in zip(gos, timings)]
        else:
            for b in batches:
                if backend == "mjx":
                    go, c = build(b)
                    o, timing = go(tick(b[-1]))
                    timing |= {"compile_s": c}
                else:
                    o, timing = run_mujoco(*args(*b), progress=tick(b[-1]))
                outs.append(o)
                timings.append(timing)
                compile_s += timing["compile_s"]
                run_s += timing["run_s"]
    results = {}
    for (name, obj, _, batch), o in zip(batches, outs):
        for (t, s), r in zip(batch, o):
            results.setdefault((name, obj, t), []).append(r | {"seed": s})
    bar.close()
    wall_s = time.perf_counter() - t_start
    stats = jax.devices()[0].memory_stats() or {}  # None on CPU
    out_rows = [{"task": n, "object": o, "target": t, **summarize(v), "outcomes": v} for (n, o, t), v in results.items()]
    per_batch = [{"task": name, "object": obj, "trials": len(batch), **tm} for (name, obj, _, batch), tm in zip(batches, timings)]
    return {"rows": out_rows, "wall_s": wall_s, "compile_s": compile_s, "run_s": run_s, "batches": per_batch,
            "trials_per_s": len(rows) * trials / max(run_s, 1e-9), "device": info["device"],
            "devices": len(jax.devices()), "backend": backend, "solver_caps": solver_caps,
            "concurrent": concurrent, "peak_memory_bytes": stats.get("peak_bytes_in_use"), "steps": steps,
            "machine": info}
