"""Batched success-rate sweeps: many trials (targets × seeds) of one object advance together.

A sweep runs one task (``cfjax.tasks``: reorient by default, carry) in four stages:
:func:`selection` (the rows: the task's move word, object, target) → :func:`make_batches` (the
trials of each object and of each preset that plans their moves, cut to ``batch_size``) → execute
each batch on a backend with its planner preset (``cfjax.presets``) → :func:`collect` (per-row
summaries). Backends:

* ``mjx``: the MJX plant (``mjx.step``), the MJX contact query, the MPC plan and the success
  bookkeeping, one pure control step (:func:`mjx_trials`) vmapped over the batch and scanned over
  chunks of steps in one jit-compiled program. Runs on CPU or GPU; with several devices the batch
  is sharded over them (``jax.sharding``). Every batch is compiled first; then, by default, all are
  stepped at once, each from a thread of its own, so that a device runs one batch's kernels while
  another's thread waits (``concurrent=False``: one after another, for a card that holds one
  batch at a time).
* ``threads``: MuJoCo's C plants, a batch stepped in a pool of threads on the host's cores
  (:class:`cfjax.plant.ThreadedPlants`), and one jit-compiled program per control step on the
  accelerator: the success bookkeeping, the contact query (MJX's on the tray, the hand's own) and
  the batch's plans. The plant needs no XLA program, so a batch compiles the plan alone.
* ``mujoco``: a CPU MuJoCo plant per trial and one vmapped plan call per step, through the CPU
  loop (:func:`cfjax.loop.run_trials`), on the same seeds as ``mjx``, for comparing the two.

Without a backend named, a sweep runs ``threads`` where JAX has an accelerator and ``mujoco`` where
it has only the CPU (:func:`default_backend`).
"""

import contextlib
import dataclasses
import sys
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from cfjax.core import checks, identify, model, optimizers, report, resting
from cfjax.loops import devices, loop, programs
from cfjax import tasks
from cfjax.core.mpc import MPC
from cfjax.sim.plant import ThreadedPlants, mjx_control_step, mjx_plant
from cfjax.sim import scenes
from cfjax.sim.queries import pure_query
from cfjax.sim.scene import OBJECTS, Scene

BACKENDS = ("mjx", "threads", "mujoco")
#: Where a sweep's batches run: in this process, or as Ray tasks (``cfjax.ray_sweep``).
EXECUTORS = ("local", "ray")
#: The target word for every resting pose of the object at four yaws (``cfjax.resting.targets``).
RESTING = "resting"
#: The move word for "the one each target needs" (its task's ``move``).
AUTO = "auto"
#: The mjx backend's caps on MJX's Newton and line-search iterations (``benchmarks/mjx_solver.py``).
MJX_SOLVER_CAPS = (10, 10)
#: XLA's options for a batch's programs: no autotuning of the GPU's kernels, whose matrices are a
#: few rows each. On an H200 the protocol compiles in 17 % less time with the same stepping time
#: (benchmarks/RESULTS.md, Section 8); a CPU has nothing to tune.
COMPILER_OPTIONS = {"xla_gpu_autotune_level": 0}
#: Batches compiled at once trace and lower one at a time: JAX lowering from several threads
#: numbers a module's private functions by what the others lowered meanwhile, so the same program
#: got another persistent-cache key in each process and the cache missed. XLA's compilation, after
#: the lowering, still runs in parallel.
_LOWERING = threading.Lock()


def default_backend() -> str:
    """``"threads"`` where JAX runs on an accelerator: the plans there, the plant on the host's
    cores, and no MJX plant to compile (``benchmarks/gpu_sweep.py``; RESULTS §8). ``"mujoco"`` on a
    CPU: there the mjx program takes about a minute to compile for one object and steps fewer
    trials a second than a MuJoCo plant per trial (``benchmarks/compile.py``; RESULTS §7–8)."""
    return "mujoco" if jax.default_backend() == "cpu" else "threads"


def selection(move: str | None = None, objects=None, targets=None, task: str = tasks.DEFAULT) -> list[tuple[str, str, str]]:
    """The (move, object, target) rows of a sweep of ``task``; ``move`` picks rows of the task's
    protocol (one of its moves or ``"all"``; None: its first) and their default targets and
    objects (the task's ``objects``). For the
    reorient task, the target :data:`RESTING` stands for every resting pose × four yaws of each
    object (see :func:`expand_resting`), and the move :data:`AUTO` leaves each row's move to its
    target (the cube's resting poses by default; see :func:`pick_moves`)."""
    kind = tasks.get(task)
    protocol = kind.protocol
    move = next(iter(protocol)) if move is None else move
    checks.one_of("move", move, (*protocol, "all", *((AUTO,) if task == "reorient" else ())))
    objects, targets = (None if v is None else _distinct(what, v) for what, v in (("object", objects), ("target", targets)))
    rows = []
    for name in protocol if move == "all" else (move,):
        objs = objects if objects is not None else list(kind.objects[name] or OBJECTS)
        tgts = targets if targets is not None else [RESTING] if name == AUTO else list(protocol[name])
        for t in tgts:
            if t != RESTING or task != "reorient":
                kind.parse(t)
        rows += [(name, o, t) for o in objs for t in tgts]
    if not rows:
        raise checks.InvalidInput("the selection is empty: give at least one object and one target")
    return rows


def _distinct(what: str, values) -> list:
    """``values`` each once, in order; a repeat would run its row's seeds twice, and is dropped
    with a warning."""
    out = list(dict.fromkeys(values))
    if len(out) < len(values):
        repeated = [v for v in out if list(values).count(v) > 1]
        warnings.warn(f"{what} {', '.join(map(str, repeated))} given more than once: each row runs once", stacklevel=3)
    return out


def expand_resting(rows, scenes) -> list[tuple[str, str, str]]:
    """``rows`` with each :data:`RESTING` target replaced by its object's resting-pose targets."""
    return [(n, o, t2) for n, o, t in rows
            for t2 in (resting.targets(resting.resting_poses(scenes[o].vertices), scenes[o].q_up) if t == RESTING else [t])]


def pick_moves(rows, scenes, kind: tasks.Definition) -> list[tuple[str, str, str]]:
    """``rows`` with each :data:`AUTO` move replaced by the one its target needs."""
    return [(kind.move(scenes[o], t) if n == AUTO else n, o, t) for n, o, t in rows]


@dataclasses.dataclass(frozen=True)
class Batch:
    """Trials that advance together: one object, its (move, target, seed) jobs and the preset
    that plans them all (None: the sweep's)."""

    object_name: str
    jobs: tuple
    preset: str | None = None


def make_batches(rows, trials: int, batch_size: int | None = None, seed: int = 0, preset_of=lambda move: None) -> list[Batch]:
    """The trials of ``rows`` (seeds ``seed``..``seed + trials − 1`` per row) grouped by object
    and by the preset that plans their move (``preset_of(move)``), each group cut into batches of
    at most ``batch_size`` trials (default: the whole group)."""
    groups = {}
    for name, obj, tgt in rows:
        groups.setdefault((obj, preset_of(name)), []).extend((name, tgt, s) for s in range(seed, seed + trials))
    return [Batch(obj, tuple(jobs[b : b + (batch_size or len(jobs))]), preset)
            for (obj, preset), jobs in groups.items() for b in range(0, len(jobs), batch_size or len(jobs))]


def mjx_trials(scene: Scene, mpc: MPC, solver_caps=MJX_SOLVER_CAPS):
    """Pure ``(init, step)`` of one trial on MJX, to vmap over a batch.

    ``init(qpos (n + 7,), seed, task) -> carry`` (the MJX data, the optimizer's state, the task's
    tracker); ``step(carry, task, t) -> carry``: observe, plan, and one control period of the
    plant (zero commands once the trial is done).
    """
    from mujoco import mjx

    m = mjx_plant(scene, solver_caps)
    query = pure_query(scene)
    plant_step = mjx_control_step(scene, m)

    def init(qpos, seed, task):
        # no mjx.forward: mjx.step recomputes everything from the state (qpos, qvel, the solver's
        # warm start), so it would only make the start program larger
        d = mjx.make_data(m).replace(qpos=qpos)
        return d, mpc.init(jax.random.PRNGKey(seed)), task.tracker()

    def step(carry, task, t):
        d, ps, tr = carry
        x = model.State.from_mujoco(d.qpos, d.qvel)
        tr = task.track(tr, t, x)
        u, ps, _ = mpc.plan_fn(ps, x, query(d.qpos), task, t)
        return plant_step(d, jnp.where(tr.done, 0.0, u)), ps, tr

    return init, step


def host_plant_trials(scene: Scene, mpc: MPC):
    """Pure ``(init, decide)`` of one trial whose plant is on the host (the ``threads`` backend), to
    vmap over a batch.

    ``init(seed, task) -> carry`` (the optimizer's state, the task's tracker); ``decide(carry, task,
    t, qpos, qvel) -> (u, carry)``: observe MuJoCo's state, query the contacts (:func:`pure_query`), plan; ``u``
    (n_r,) is zero once the trial is done.
    """
    query = pure_query(scene)

    def init(seed, task):
        return mpc.init(jax.random.PRNGKey(seed)), task.tracker()

    def decide(carry, task, t, qpos, qvel):
        ps, tr = carry
        x = model.State.from_mujoco(qpos, qvel)
        tr = task.track(tr, t, x)
        u, ps, _ = mpc.plan_fn(ps, x, query(qpos), task, t)
        return jnp.where(tr.done, 0.0, u), (ps, tr)

    return init, decide


def _shard(tree, n):
    """Put a batch (leading axis ``n``) across all devices when there are several."""
    devices = jax.devices()
    if len(devices) == 1 or n % len(devices):
        return tree
    mesh = jax.sharding.Mesh(np.array(devices), ("trials",))
    return jax.device_put(tree, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("trials")))


@dataclasses.dataclass(frozen=True)
class CompiledBatch:
    """A batch ready to step: ``advance(carry, tasks, t0, t_end) -> carry`` runs ``chunk`` control
    steps (standing still from ``t_end`` on); ``carry`` and ``tasks`` are the batch's start
    (padded to ``len(carry)`` trials, a multiple of the device count); ``n`` the real trials."""

    advance: object
    carry: tuple
    tasks: object
    n: int
    steps: int
    chunk: int


def compile_batch(scene: Scene, mpc: MPC, task_batch, seeds, steps: int, chunk: int = 25,
                  solver_caps=MJX_SOLVER_CAPS, recipe: tuple | None = None, plant: str = "mjx") -> CompiledBatch:
    """Transfer the MJX model and compile the chunked scan for ``task_batch`` (one Task per trial)
    and ``seeds``; ``plant="threads"``: the batch's decisions alone, its plant MuJoCo's on the host
    (:func:`host_plant_trials`). ``recipe``: what ``mpc`` was made from (e.g. the preset and the optimizer's
    name), so that the programs are kept across processes (``cfjax.programs``); None compiles
    them in this process only."""
    n = len(seeds)
    idx = np.r_[np.arange(n), np.full((-n) % len(jax.devices()), n - 1)]  # repeat the last trial to split evenly
    seeds = np.asarray(seeds)[idx]
    task_batch = jax.tree.map(lambda a: a[idx], task_batch)

    def compiled(fn, args, name, **jit_kwargs):
        parts = None if recipe is None else (name, scene, recipe, chunk, solver_caps)
        return programs.compile(fn, args, parts, lowering=_LOWERING, compiler_options=COMPILER_OPTIONS, **jit_kwargs)

    qpos = np.stack([scene.start_qpos(s) for s in seeds])
    if plant == "threads":
        return _threaded_batch(scene, mpc, task_batch, seeds, qpos, n, steps, chunk, compiled)
    init, step = mjx_trials(scene, mpc, solver_caps)

    def advance(carry, tasks, t0, t_end):
        def body(carry, t):
            go = lambda c: jax.vmap(step, in_axes=(0, 0, None))(c, tasks, t)
            return jax.lax.cond(t < t_end, go, lambda c: c, carry), None

        return jax.lax.scan(body, carry, t0 + jnp.arange(chunk))[0]

    start = jnp.asarray(qpos), jnp.asarray(seeds), task_batch
    carry = compiled(jax.vmap(init), start, "start")(*start)
    carry, task_batch = _shard(carry, len(idx)), _shard(task_batch, len(idx))
    same = jax.tree.map(lambda a: a.sharding, carry)  # the carry keeps its sharding from chunk to chunk
    args = carry, task_batch, np.int32(0), np.int32(steps)
    return CompiledBatch(compiled(advance, args, "advance", out_shardings=same), jax.block_until_ready(carry),
                         task_batch, n, steps, chunk)


def _threaded_batch(scene, mpc, task_batch, seeds, qpos, n, steps, chunk, compiled) -> CompiledBatch:
    """:func:`compile_batch` for the ``threads`` backend: the carry is (the plants' states (n,
    nstate), the optimizers' states, the trackers); ``advance`` runs ``chunk`` control steps, each
    one compiled call of the batch's decisions and one step of the threaded plants."""
    init, decide = host_plant_trials(scene, mpc)
    plants = ThreadedPlants(scene, qpos)
    start = jnp.asarray(seeds), task_batch
    ps, tr = compiled(jax.vmap(init), start, "start")(*start)
    args = (ps, tr), task_batch, np.int32(0), jnp.asarray(qpos), jnp.asarray(plants.qvel)
    batched = compiled(jax.vmap(decide, in_axes=(0, 0, None, 0, 0)), args, "decide")

    def advance(carry, tasks, t0, t_end):
        state, *planner = carry
        plants.state, planner = state, tuple(planner)  # the tree the decisions were compiled for
        for t in range(int(t0), min(int(t0) + chunk, int(t_end))):
            u, planner = batched(planner, tasks, np.int32(t), plants.qpos, plants.qvel)
            plants.step(np.asarray(u))
        return plants.state, *planner

    return CompiledBatch(advance, (plants.state, *jax.block_until_ready((ps, tr))), task_batch, n, steps, chunk)


def step_batch(b: CompiledBatch, progress=None, stop=None):
    """Step ``b`` in chunks until every trial is done or ``b.steps`` have run; ``progress(k)``
    after each chunk of ``k`` steps; ``stop`` (a ``threading.Event``) raises ``KeyboardInterrupt``
    between chunks. Returns (outcomes, {"run_s", "steps"})."""
    carry, done, t0 = b.carry, 0, time.perf_counter()
    while done < b.steps and not bool(jnp.all(carry[2].done)):
        if stop is not None and stop.is_set():
            raise KeyboardInterrupt
        carry = jax.block_until_ready(b.advance(carry, b.tasks, np.int32(done), np.int32(b.steps)))
        k = min(b.chunk, b.steps - done)
        done += k
        if progress:
            progress(k)
    if progress and done < b.steps:  # every trial finished early
        progress(b.steps - done)
    run_s = time.perf_counter() - t0
    return loop.outcomes(carry[2])[: b.n], {"run_s": run_s, "steps": done}


@contextlib.contextmanager
def _memory_errors(batch: int):
    """Turn device memory exhaustion (a runtime error from XLA) into a message with a size to try."""
    try:
        yield
    except Exception as e:
        if "RESOURCE_EXHAUSTED" in str(e) or "out of memory" in str(e).lower():
            raise checks.InvalidInput(f"a batch of {batch} trials does not fit in device memory; "
                                      f"try batch_size={max(1, batch // 2)} (--batch-size)") from e
        raise


def _check(backend, trials, steps, seed, solver_caps, realtime):
    """Refuse bad settings before any work; returns the solver caps to use."""
    checks.one_of("backend", backend, BACKENDS)
    if realtime and backend != "mujoco":
        raise checks.InvalidInput(f"realtime runs on the mujoco backend (a plant per trial), not {backend!r}")
    if trials <= 0 or steps <= 0:
        raise checks.InvalidInput(f"trials and steps must be > 0, got {trials} and {steps}")
    checks.seeds("seed", seed, trials)
    if solver_caps is None:
        return MJX_SOLVER_CAPS if backend == "mjx" else None
    if backend != "mjx":
        raise checks.InvalidInput(f"solver_caps {solver_caps} apply to the mjx backend only, not {backend!r}")
    if len(solver_caps) != 2 or min(solver_caps) < 1:
        raise checks.InvalidInput(f"solver_caps must be two positive iteration counts, got {solver_caps}")
    return tuple(solver_caps)


def check_batch_size(what: str, size):
    """Refuse a batch (or shard) size that is not a positive number of trials; None passes."""
    if size is not None and size <= 0:
        raise checks.InvalidInput(f"{what} must be > 0, got {size}")


def _at_once(batches, build, shown):
    """Compile every batch (a thread each), then step them all at once. Returns (outcomes,
    timings, compile_s, run_s): the two phases' wall times."""
    t0 = time.perf_counter()
    shown.phase(f"compiling {len(batches)} batches at once")
    with ThreadPoolExecutor(len(batches)) as pool:
        built = list(pool.map(build, batches))
        compile_s = time.perf_counter() - t0
        shown.phase(f"compiled in {compile_s:.1f} s; stepping every batch at once")
        stop = threading.Event()
        runs = [pool.submit(step_batch, c, shown.steps, stop) for c, _ in built]
        try:
            outs, timings = zip(*(r.result() for r in runs))
        except BaseException:
            stop.set()  # the other batches stop after their current chunk
            raise
    run_s = time.perf_counter() - t0 - compile_s
    return list(outs), [{"compile_s": c, **tm} for (_, c), tm in zip(built, timings)], compile_s, run_s


class _Progress:
    """Progress that tells the truth: a line per phase (compiling, and how long it took), then a
    bar of whole control steps (over every batch), made when stepping starts, so it gives no ETA
    before there is one. Thread-safe: batches stepped at once report from their own threads."""

    def __init__(self, total: int, what: str, enabled: bool):
        self.total, self.what, self.enabled, self.bar = total, what, enabled, None
        self.lock = threading.Lock()

    def phase(self, text: str):
        if self.enabled:
            from tqdm import tqdm

            tqdm.write(f"sweep: {text}", file=sys.stderr)

    def steps(self, k: int):
        if not self.enabled:
            return
        with self.lock:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, desc=f"stepping ({self.what})", unit="step")
            self.bar.update(k)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _in_turn(batches, one):
    """``one(batch) -> (outcomes, timing)`` for each batch in turn; the phases' times are sums."""
    outs, timings = zip(*(one(b) for b in batches))
    return list(outs), list(timings), sum(t["compile_s"] for t in timings), sum(t["run_s"] for t in timings)


def collect(batches: list[Batch], outcomes: list[list[dict]], task: str = tasks.DEFAULT) -> list[dict]:
    """Per-row summaries (the task's ``summarize``) with each trial's outcome and seed."""
    results = {}
    for b, outs in zip(batches, outcomes):
        for (n, t, s), o in zip(b.jobs, outs):
            results.setdefault((n, b.object_name, t), []).append(o | {"seed": s})
    summarize = tasks.get(task).summarize
    return [{"task": task, "move": n, "object": o, "target": t, **summarize(v), "outcomes": v}
            for (n, o, t), v in results.items()]


@dataclasses.dataclass(frozen=True)
class Settings:
    """How every trial of a sweep runs, besides its row and seed.

    Attributes:
      task: the task every row runs (``cfjax.tasks.REGISTRY``). steps: control steps per trial.
      backend: one of :data:`BACKENDS`. optimizer: one of ``cfjax.optimizers.OPTIMIZERS`` (the
        preset's own config under that name) or a config of ``cfjax.optimizers``.
      preset: the planner of every row (one of the task's ``presets``; None: its first; an
        alias of its ``by_move`` plans each row with its move's preset).
      chunk: ``mjx``: control steps per compiled call. solver_caps: ``mjx``: MJX's iteration caps
      (None for ``mujoco``). masses: ((mesh path, kg), ...). assets: the meshes' folder (None:
      ``CFJAX_ASSETS``). realtime: ``mujoco``: the plants do not wait for the plans (each trial
      plans alone; ``cfjax.loop.run``). fitted: the planner's model parameters
      (``cfjax.identify.Physical``, fitted to the sweep's one object), or None; the plants keep
      their own. scale: the unit of every mesh path (m; 0.001 for millimetres). density: the
      mass (kg/m³) of each mesh path without one in ``masses``. cf_model: the CF model that
      plans (``cfjax.model.MODELS``).
    """

    task: str = tasks.DEFAULT
    steps: int = 500
    backend: str = "mjx"
    optimizer: object = optimizers.DEFAULT
    preset: str | None = None
    chunk: int = 25
    solver_caps: tuple | None = None
    masses: tuple = ()
    assets: str | None = None
    realtime: bool = False
    fitted: identify.Physical | None = None
    scale: float = 1.0
    density: float | None = None
    cf_model: str = model.MODELS[0]

    def scenes(self, names) -> dict[str, Scene]:
        """The scene of each object name (or mesh path) in ``names``, on the task's robot."""
        kg, robot = dict(self.masses), tasks.get(self.task).robot
        mesh = lambda o: o not in OBJECTS  # a user's mesh path
        scene = lambda o: scenes.build(robot, o, mass=kg.get(o), density=self.density if mesh(o) and o not in kg else None,
                                       scale=self.scale if mesh(o) else 1.0, assets=self.assets)
        return {o: dataclasses.replace(scene(o), cf_model=self.cf_model) for o in dict.fromkeys(names)}


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A checked selection: its (move, object, target) rows, ``trials`` per row with seeds from
    ``seed``, and the settings every trial runs with (:func:`prepare`)."""

    rows: tuple
    trials: int
    seed: int
    settings: Settings

    def batches(self, batch_size: int | None = None) -> list[Batch]:
        """Its trials in batches of at most ``batch_size``, one preset each (see :func:`make_batches`)."""
        kind, preset = tasks.get(self.settings.task), self.settings.preset
        return make_batches(self.rows, self.trials, batch_size, self.seed, lambda move: kind.resolve(preset, move))


def prepare(move=None, objects=None, targets=None, trials=20, steps=500, backend=None, optimizer=optimizers.DEFAULT,
            chunk=25, assets=None, solver_caps=None, seed=0, preset=None, realtime=False, fitted=None,
            task=tasks.DEFAULT, scale=1.0, density=None, cf_model=model.MODELS[0]) -> tuple[Sweep, dict]:
    """Check a sweep before any trial runs (see :func:`run` for the arguments): every setting,
    object and target, that the preset reaches every target and that ``fitted`` was fitted to
    each object. Returns the :class:`Sweep` (its
    settings name the backend, :func:`default_backend` where none is given) and its scenes by
    object."""
    backend = default_backend() if backend is None else backend
    solver_caps = _check(backend, trials, steps, seed, solver_caps, realtime)
    kind = tasks.get(task)
    preset = kind.presets[0] if preset is None else checks.one_of("preset", preset, kind.presets)
    optimizers.check(optimizer)
    objects = None if objects is None else _distinct("object", [o if isinstance(o, str) else tuple(o) for o in objects])
    masses = dict((o, None) if isinstance(o, str) else o for o in objects or ())  # object -> kg or None
    settings = Settings(task, steps, backend, optimizer, preset, chunk, solver_caps,
                        tuple((o, m) for o, m in masses.items() if m is not None), assets, realtime,
                        scale=checks.positive("scale", scale), density=None if density is None else checks.positive("density", density),
                        cf_model=checks.one_of("model", cf_model, model.MODELS))
    rows = selection(move, None if objects is None else list(masses), targets, task)
    scenes = settings.scenes(o for _, o, _ in rows)
    if fitted is not None:  # a file is loaded against each object: it must be theirs
        for s in scenes.values():
            physical = identify.check(fitted) if isinstance(fitted, identify.Physical) else identify.load(fitted, s)
        settings = dataclasses.replace(settings, fitted=physical)
    if task == "reorient":
        rows = pick_moves(expand_resting(rows, scenes), scenes, kind)
    else:  # each row under its goal's move word
        rows = [(kind.move(scenes[o], t), o, t) for _, o, t in rows]
    for n, o, t in rows:
        kind.preset(kind.resolve(preset, n), scenes[o]).task(scenes[o], t)  # refuses what the preset cannot reach
    return Sweep(tuple(rows), trials, seed, settings), scenes


def execute(sweep: Sweep, batches: list[Batch], scenes=None, progress=True, concurrent=False):
    """Run ``batches`` of ``sweep`` here; ``scenes`` by object (built when not given).
    ``concurrent`` (``mjx``): compile every batch, then step them all at once. Returns (outcomes
    per batch, timing per batch, compile_s, run_s)."""
    st = sweep.settings
    scenes = scenes or st.scenes(b.object_name for b in batches)
    first = {}  # a target of each (object, preset): one planner each, however many batches
    for b in batches:
        first.setdefault((b.object_name, b.preset), b.jobs[0][1])
    planners = {(o, p): tasks.make_planner(scenes[o], t, preset=st.preset, optimizer=st.optimizer, fitted=st.fitted, task=st.task)
                for (o, p), t in first.items()}
    runs = lambda b: len(b.jobs) if st.realtime else 1  # realtime: a batch's trials run one after another
    shown = _Progress(sum(map(runs, batches)) * st.steps,
                      f"{sum(len(b.jobs) for b in batches)} trials, {len(batches)} batches", progress)

    rows = dict.fromkeys((b.object_name, b.preset, t) for b in batches for _, t, _ in b.jobs)
    # one route search per row, not per trial; a row that its batch's preset cannot reach is refused
    task_of = {(o, p, t): planners[o, p].preset.task(planners[o, p].scene, t) for o, p, t in rows}

    def inputs(b: Batch):
        o, p = b.object_name, b.preset
        return scenes[o], planners[o, p].mpc, [task_of[o, p, t] for _, t, _ in b.jobs], [s for _, _, s in b.jobs]

    def build(b):
        t0 = time.perf_counter()
        scene, mpc, task_list, seeds = inputs(b)
        compiled = compile_batch(scene, mpc, loop.stack(task_list), seeds, st.steps, st.chunk, st.solver_caps,
                                 recipe=(planners[b.object_name, b.preset].preset, st.optimizer, st.fitted), plant=st.backend)
        return compiled, time.perf_counter() - t0

    def on_cpu(b):
        scene, mpc, task_list, seeds = inputs(b)
        shown.phase(f"{b.object_name}, {len(b.jobs)} trials: the first step compiles the plan")
        stepped = []
        r = loop.run_trials(scene, mpc, task_list, seeds, st.steps, [lambda plants: shown.steps(1) or stepped.append(1)],
                            st.realtime)
        shown.steps(runs(b) * st.steps - len(stepped))
        return r.outcomes, {"compile_s": r.first_s, "run_s": r.run_s, "steps": r.steps}

    def in_turn(b):
        if st.backend == "mujoco":
            return on_cpu(b)
        shown.phase(f"compiling {b.object_name}, {len(b.jobs)} trials")
        compiled, c = build(b)
        shown.phase(f"compiled in {c:.1f} s")
        o, timing = step_batch(compiled, shown.steps)
        return o, timing | {"compile_s": c}

    try:
        with _memory_errors(max(len(b.jobs) for b in batches)):
            return _at_once(batches, build, shown) if concurrent else _in_turn(batches, in_turn)
    finally:
        shown.close()


def summary(sweep: Sweep, batches: list[Batch], outcomes, timings, compile_s, run_s, wall_s, **extra) -> dict:
    """The result of a sweep (see :func:`run`) from its batches' outcomes and timings; ``extra``
    joins it (e.g. ``concurrent``, or an executor's own fields)."""
    info = report.machine()
    stats = jax.devices()[0].memory_stats() or {}  # None on CPU
    st = sweep.settings
    n_trials = sum(len(b.jobs) for b in batches)
    return {"task": st.task, "rows": collect(batches, outcomes, st.task), "wall_s": wall_s, "compile_s": compile_s, "run_s": run_s,
            "batches": [{"object": b.object_name, "preset": b.preset, "trials": len(b.jobs), **tm} for b, tm in zip(batches, timings)],
            "trials_per_s": n_trials / max(run_s, 1e-9), "device": info["device"], "devices": len(jax.devices()),
            "backend": st.backend, "solver_caps": st.solver_caps, "peak_memory_bytes": stats.get("peak_bytes_in_use"),
            "steps": st.steps, "seed": sweep.seed, "optimizer": st.optimizer, "preset": st.preset, "realtime": st.realtime,
            "masses": dict(st.masses), "scale": st.scale, "density": st.density, "cf_model": st.cf_model, "fitted": None if st.fitted is None else st.fitted.as_dict(), "machine": info,
            **extra}


def table(result: dict) -> str:
    """The rows of a sweep's (or a planner's trials') ``result`` as its task's table, in text."""
    kind = tasks.get(result["task"])
    return report.table(["move", "object", "target", *kind.columns],
                        [(r["move"], r["object"], r["target"], *kind.row(r)) for r in result["rows"]])


def outcomes_table(result: dict) -> str:
    """Each trial of ``result`` in a line: its row, seed, success and reason."""
    return report.table(["move", "object", "target", "seed", "success", "outcome"],
                        [(r["move"], r["object"], r["target"], o["seed"], o["success"], o["reason"])
                         for r in result["rows"] for o in r["outcomes"]])


def trials(scene: Scene, planner: tasks.Planner, trials: int = 1, seed: int = 0, steps: int = 500,
           realtime: bool = False, hooks=(), fitted=None, backend: str = "mujoco", plan_device: str = "auto") -> dict:
    """``trials`` closed-loop trials of ``planner`` (``cfjax.make_planner``) on ``scene``, seeds
    ``seed``.. from the paper's start, batched as a sweep batches a row: on MuJoCo's plant
    (``backend="mujoco"``; ``realtime``: one after another, the plant not waiting; ``hooks``: see
    ``cfjax.loop.run``) or on MJX's, compiled as one program (``"mjx"``). Returns the result of
    :func:`run` (one row); on ``mujoco`` with each step's running cost per trial (``cost``,
    (steps, trials)), the plan times after the first (``plan_ms``) and the device they ran on
    (``plan_device``: ``cfjax.loops.devices``; ``auto``: the CPU for one trial). ``fitted``: the fit the
    planner was made with, recorded."""
    check_batch_size("trials", trials)
    solver_caps = _check(backend, trials, steps, seed, None, realtime)
    devices.check(plan_device)
    if hooks and backend != "mujoco":
        raise checks.InvalidInput(f"hooks see MuJoCo's plants: the mujoco backend, not {backend!r}")
    move = planner.kind.move(scene, planner.target)
    builtin = scene.obj.name in OBJECTS
    obj = scene.obj.name if builtin else str(scene.obj.mesh)  # what cfjax replay builds it from
    st = Settings(planner.kind.name, steps, backend, planner.optimizer, planner.asked, solver_caps=solver_caps,
                  realtime=realtime, masses=() if builtin else ((obj, scene.obj.mass),), fitted=fitted, scale=scene.obj.scale)
    sw = Sweep(((move, obj, planner.target),), trials, seed, st)
    batches, seeds = sw.batches(), list(range(seed, seed + trials))
    t0 = time.perf_counter()
    if backend != "mujoco":
        with _memory_errors(trials):
            compiled = compile_batch(scene, planner.mpc, loop.stack([planner.task] * trials), seeds, steps,
                                     solver_caps=solver_caps, plant=backend)
            compile_s = time.perf_counter() - t0
            outs, timing = step_batch(compiled)
        return summary(sw, batches, [outs], [timing | {"compile_s": compile_s}], compile_s, timing["run_s"],
                       time.perf_counter() - t0, concurrent=False, executor="local")
    r = loop.run_trials(scene, planner.mpc, [planner.task] * trials, seeds, steps, hooks, realtime, plan_device)
    timing = {"compile_s": r.first_s, "run_s": r.run_s, "steps": r.steps}
    return summary(sw, batches, [r.outcomes], [timing], r.first_s, r.run_s, time.perf_counter() - t0, concurrent=False,
                   executor="local", plan_ms=report.spread(r.policy_ms[1:]), late_plans=r.late, cost=r.cost.tolist(),
                   plan_device=devices.describe(r.plan_device))


def run(move=None, objects=None, targets=None, trials=20, steps=500, backend=None, batch_size=None,
        optimizer=optimizers.DEFAULT, chunk=25, assets=None, progress=True, solver_caps=None, concurrent=None, seed=0,
        preset=None, realtime=False, fitted=None, task=tasks.DEFAULT, scale=1.0, density=None, cf_model=model.MODELS[0]) -> dict:
    """Run a sweep of ``task`` (``cfjax.tasks.REGISTRY``) in this process; returns the result dict
    (``task``, ``rows``, ``wall_s``, ``compile_s``, ``device``, ...).

    ``move``: the rows (see :func:`selection`). ``objects``: names, mesh paths, or (mesh path, mass
    in kg) pairs; ``scale``: the mesh paths' unit (m); ``density``: the mass (kg/m³) of those
    without one. ``backend``: one of :data:`BACKENDS` (None: :func:`default_backend`). ``preset``:
    the planner for every row (one of the task's presets; None: its first); ``optimizer``: a name of
    ``cfjax.optimizers.OPTIMIZERS`` or a config of that module. Trials of one object run as one batch (at most
    ``batch_size`` trials at a time); trial i of a row uses seed ``seed + i``. A trial's outcome
    depends on its batch as well as its seed (a vmapped plan's floating-point rounding differs with
    the batch's size), so the same ``batch_size`` gives the same outcomes (``cfjax.ray_sweep``'s
    shards are such batches). ``solver_caps``: see :func:`cfjax.plant.mjx_plant` (``mjx``
    backend only; default :data:`MJX_SOLVER_CAPS`; (100, 50) gives the model's own).
    ``concurrent`` (``mjx`` backend, default True): step the compiled batches at once (see the
    module docstring). ``realtime`` (``mujoco`` backend): the plants do not wait for the plans
    (``cfjax.loop.run``); each trial plans alone, one after another. ``fitted``: the planner's
    model parameters (a ``cfjax.identify.Physical`` or the file ``cfjax identify --out`` wrote,
    fitted to the sweep's object; the plants keep their own). ``cf_model``: the CF model that plans
    (``cfjax.model.MODELS``). ``compile_s`` and ``run_s`` are the two phases' wall times (one at a time:
    the sum of the batches' own); ``wall_s`` is the whole call; ``batches`` has each batch's
    object, trials, ``compile_s``, ``run_s`` and ``steps`` run.
    """
    check_batch_size("batch size", batch_size)
    sw, scenes = prepare(move, objects, targets, trials, steps, backend, optimizer, chunk, assets, solver_caps, seed,
                         preset, realtime, fitted, task, scale, density, cf_model)
    backend = sw.settings.backend
    if concurrent and backend == "mujoco":
        raise checks.InvalidInput(f"concurrent batches need the mjx or threads backend, not {backend!r}")
    concurrent = backend != "mujoco" and concurrent is not False
    batches = sw.batches(batch_size)
    t0 = time.perf_counter()
    outs, timings, compile_s, run_s = execute(sw, batches, scenes, progress, concurrent)
    return summary(sw, batches, outs, timings, compile_s, run_s, time.perf_counter() - t0, concurrent=concurrent,
                   executor="local")
