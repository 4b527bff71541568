"""The command line: ``cfjax run`` runs closed-loop trials one after another; ``cfjax sweep`` runs
a whole protocol as batches (MJX plants, or MuJoCo plants with a vmapped planner); ``cfjax
replay`` runs one trial of a sweep again; ``cfjax poses`` lists an object's resting poses; ``cfjax
view`` shows the controller live in MuJoCo's viewer; ``cfjax identify`` fits the model to logged motion.

    cfjax run                                   # cube, z+90, one trial
    cfjax run --target x180 --trials 5 --json out.json --plot cost.png
    cfjax run --task carry --target line@0.6    # carry the cube 40 cm in 0.6 s
    cfjax sweep --move all --trials 20 --json sweep.json --plot sweep.png
    cfjax replay sweep.json --video failed.gif

Every argument is checked before any work; a bad one exits with status 2 and a message that names
it. Results are written first; a plot or video that fails afterwards exits with status 1.
"""

import argparse
import dataclasses
import sys
import time
import warnings


PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")
EXAMPLES_RUN = """examples:
  cfjax run                                          turn the cube by +90 deg about z, one trial
  cfjax run --target x180 --trials 5 --json out.json --plot cost.png
  cfjax run --target 0,0,0.7071,0.7071               any resting orientation (w,x,y,z; see cfjax poses)
  cfjax run --object my.stl --mass 0.15 --target z180
  cfjax run --task carry --target circle@3 --trials 5   the tray round a 10 cm circle in 3 s"""
EXAMPLES_SWEEP = """examples:
  cfjax sweep --move all --trials 20 --json sweep.json --plot sweep.png
  cfjax sweep --objects cube,my.stl:0.15 --targets z+90,z180 --backend mujoco
  cfjax sweep --move auto --trials 10        every resting orientation of the cube (6 faces x 4 yaws)
  cfjax sweep --task carry --trials 20       carry's two speeds"""
EXAMPLES_VIEW = """keys: K knock, N next target, R reset, Space pause, G ghost, O predicted path (C, F: the viewer's contacts)
examples:
  cfjax view --object duck
  xvfb-run -s "-screen 0 1280x720x24" cfjax view --steps 200 --screenshot view.png"""
EXAMPLES_IDENTIFY = """examples:
  cfjax identify run1.npz run2.npz --out fitted.json          the cube's friction, mass, inertia, centre of mass, kappa
  cfjax identify log.npz --object my.stl --mass 0.15 --parameters friction,inertia
logs: .npz files with t, q, dq, u, pose_t, pose and optionally tau_ext (see cfjax.logs); use the fit with
Controller(scene, target, fitted="fitted.json")"""
EXAMPLES_REPLAY = """examples:
  cfjax replay sweep.json --video failed.gif                  the first failed trial, rendered
  cfjax replay sweep.json --row flipping/cube/x180 --seed 7"""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """``--help`` with each option's default (once: not where its help says it), and the examples
    as written."""

    def _get_help_string(self, action):
        return action.help if "(default" in (action.help or "") else super()._get_help_string(action)


def _parser():
    import cfjax
    from cfjax.core import identify
    from cfjax.loops import ray_sweep
    from cfjax import tasks
    from cfjax.tasks import reorient
    from cfjax.core.optimizers import DEFAULT as DEFAULT_OPTIMIZER, OPTIMIZERS

    ap = argparse.ArgumentParser(prog="cfjax", description="Contact-implicit MPC with the dynamic CF model.")
    ap.add_argument("--version", action="version", version=f"cfjax {cfjax.__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="closed-loop trials against the MuJoCo plant", epilog=EXAMPLES_RUN,
                         formatter_class=_HelpFormatter)
    _object_options(run)
    run.add_argument("--task", default=tasks.DEFAULT, help=" | ".join(tasks.REGISTRY))
    run.add_argument("--target", default=None, help="reorient: z+90 | z-90 | z180 | x+90 | ... | w,x,y,z, any resting "
                                                    "orientation (one that starts with '-' as --target=-0.5,...); carry: "
                                                    "line@SECONDS | circle@SECONDS (default: the task's, z+90 and line@1.5)")
    run.add_argument("--preset", default=None, help="reorient: auto (each target its move's: sliding's or reorient's) | "
                                                    "reorient (any target, one planner) | sliding (faster, turns about the "
                                                    "vertical only); carry: carry (default: the task's first)")
    run.add_argument("--trials", type=int, default=1)
    run.add_argument("--seed", type=int, default=0, help="seed of the first trial (trial i uses seed + i)")
    run.add_argument("--steps", type=int, default=500, help="control steps per trial")
    run.add_argument("--optimizer", default=DEFAULT_OPTIMIZER, help=" | ".join(OPTIMIZERS))
    run.add_argument("--json", default=None, help="write the results here")
    run.add_argument("--plot", default=None, help="save the to-goal cost over time (.png, .pdf, .svg, .jpg)")
    run.add_argument("--video", default=None, help="render the first trial offscreen (.gif)")
    run.add_argument("--realtime", action="store_true", help="the plant does not wait for the plan: the previous command "
                                                           "holds until it is done (its measured time)")
    _fitted_option(run)
    _model_option(run)
    _plan_device_option(run)

    sw = sub.add_parser("sweep", help="the paper's protocol, many trials at once (MJX or MuJoCo plant)", epilog=EXAMPLES_SWEEP,
                        formatter_class=_HelpFormatter)
    sw.add_argument("--task", default=tasks.DEFAULT, help=" | ".join(tasks.REGISTRY))
    sw.add_argument("--move", default=None, help="the rows: reorient: sliding | flipping | all (the paper's), or auto (each "
                                                 "target's own move; default targets: every resting pose x 4 yaws); "
                                                 "carry: carry (default: the task's first)")
    sw.add_argument("--objects", default=None,
                    help="comma-separated cube | duck | teapot | PATH.stl|.obj|.ply[:KG] (default: the move's objects)")
    sw.add_argument("--scale", type=float, default=1.0, help="the mesh paths' unit in metres (0.001 for millimetres)")
    sw.add_argument("--density", type=float, default=None, help="the mass (kg/m³) of each mesh path given without :KG")
    sw.add_argument("--targets", default=None,
                    help="comma-separated names; with quaternions, ';'-separated (z+90;0.7071,0.7071,0,0; "
                         "--targets=-0.5,... when the first starts with '-'); or "
                         "'resting': every resting pose x 4 yaws (default: the move's targets)")
    sw.add_argument("--trials", type=int, default=20, help="trials per row (seeds S..S+N-1)")
    sw.add_argument("--seed", type=int, default=0, help="seed S of each row's first trial")
    sw.add_argument("--steps", type=int, default=500)
    sw.add_argument("--backend", default=None, help="threads (MuJoCo's plants in a pool of threads, the plans on the "
                                                   "accelerator) | mjx | mujoco (default: threads with an accelerator, "
                                                   "mujoco on a CPU)")
    sw.add_argument("--batch-size", type=int, default=None, help="most trials advanced at once (default: a whole row group)")
    sw.add_argument("--optimizer", default=DEFAULT_OPTIMIZER, help=" | ".join(OPTIMIZERS))
    sw.add_argument("--preset", default=None, help="the planner of every row, one of the task's (default: its first)")
    sw.add_argument("--mjx-solver", default=None, metavar="ITER:LS",
                    help="caps on the MJX plant's Newton and line-search iterations (default: 10:10; the model's own: 100:50)")
    sw.add_argument("--realtime", action="store_true", help="mujoco: the plants do not wait for the plans; each trial "
                                                          "plans alone, one trial after another")
    sw.add_argument("--one-at-a-time", action="store_true",
                    help="mjx, threads: compile and step the batches one after another (default: all at once)")
    sw.add_argument("--executor", default="local", help="local (this process) | ray (shards as Ray tasks, each written as "
                                                       "it ends; pip install 'cfjax[ray]')")
    sw.add_argument("--address", default=None, help="ray: join the cluster at HOST:PORT (default: start a local one)")
    sw.add_argument("--shard-size", type=int, default=ray_sweep.SHARD_SIZE, help="ray: most trials per shard")
    sw.add_argument("--shard-dir", default=None, help="ray: the folder of the shards' files (default: the --json path "
                                                     "with .shards, or sweep.shards)")
    sw.add_argument("--resume", action="store_true", help="ray: skip the shards --shard-dir holds already")
    _fitted_option(sw)
    _model_option(sw)
    sw.add_argument("--json", default=None, help="write the results here")
    sw.add_argument("--plot", default=None, help="save success rates per row and the final errors (.png, .pdf, .svg, .jpg)")

    ps = sub.add_parser("poses", help="the object's resting poses on the tray, from its hull and centre of mass",
                        formatter_class=_HelpFormatter)
    _object_options(ps)
    ps.add_argument("--image", default=None, help="draw each pose resting on the tray, side by side (.png, .jpg)")

    vw = sub.add_parser("view", help="the controller live in MuJoCo's viewer, its plan drawn; knock the object by hand",
                        epilog=EXAMPLES_VIEW, formatter_class=_HelpFormatter)
    _object_options(vw)
    vw.add_argument("--target", default=None, help="the target, or several ';'-separated that N cycles through (default: "
                                                  "z+90, then every other resting pose)")
    vw.add_argument("--preset", default=reorient.PRESETS[0], help=" | ".join(reorient.PRESETS))
    vw.add_argument("--steps", type=int, default=None, help="close after this many control steps (default: when the window closes)")
    vw.add_argument("--screenshot", default=None, help="save the window as a PNG when it closes")
    _fitted_option(vw)
    _model_option(vw)
    _plan_device_option(vw)

    idf = sub.add_parser("identify", help="fit the model's friction, mass, inertia, centre of mass and kappa to logged motion",
                         epilog=EXAMPLES_IDENTIFY, formatter_class=_HelpFormatter)
    idf.add_argument("logs", nargs="+", help="logged runs (.npz, the format of cfjax.logs)")
    _object_options(idf, start=False)
    _model_option(idf)
    idf.add_argument("--parameters", default=",".join(identify.PARAMETERS), help="which to fit")
    idf.add_argument("--horizon", type=int, default=identify.HORIZON, help="steps predicted per segment")
    idf.add_argument("--iterations", type=int, default=300, help="Adam iterations")
    idf.add_argument("--out", default=None, help="write the fit here (.json), for Controller(..., fitted=PATH)")

    rp = sub.add_parser("replay", help="one trial of a sweep again, on the CPU loop (e.g. to render a failure)",
                        epilog=EXAMPLES_REPLAY, formatter_class=_HelpFormatter)
    rp.add_argument("sweep_json", help="the JSON that cfjax sweep --json wrote")
    rp.add_argument("--row", default=None, metavar="MOVE/OBJECT/TARGET", help="the trial's row (default: the first failed trial's)")
    rp.add_argument("--seed", type=int, default=None, help="the trial's seed (default: the first failed trial's in the row)")
    rp.add_argument("--json", default=None, help="write the replayed trial's results here")
    rp.add_argument("--plot", default=None, help="save its to-goal cost over time")
    rp.add_argument("--video", default=None, help="render it offscreen (.gif)")
    return ap


def _object_options(parser, start=True):
    """The object's options: which, its mass or density, the mesh's unit and (``start``) its start pose."""
    parser.add_argument("--object", default="cube", help="cube | duck | teapot | PATH.stl|.obj|.ply (with --mass or --density)")
    parser.add_argument("--mass", type=float, default=None, help="object mass (kg); a mesh path needs it or --density")
    parser.add_argument("--density", type=float, default=None, help="object density (kg/m³): the mass from the mesh's volume")
    parser.add_argument("--scale", type=float, default=1.0, help="the mesh's unit in metres (0.001 for millimetres)")
    if start:
        parser.add_argument("--start", default=None, help="the start pose: an index of cfjax poses, or w,x,y,z (default: "
                                                          "a mesh's most stable pose; the built-in objects' own)")


def _scene(args):
    """The scene of the object options (:func:`_object_options`) and the CF model (:func:`_model_option`),
    on the robot of the task (``--task``; the tray's where there is none)."""
    from cfjax import tasks
    from cfjax.core import checks, model
    from cfjax.sim import scenes

    if getattr(args, "model", None):
        checks.one_of("--model", args.model, model.MODELS)
    robot = tasks.get(getattr(args, "task", tasks.DEFAULT)).robot
    start = getattr(args, "start", None)
    start = int(start) if isinstance(start, str) and start.isdigit() else start
    if start is not None and robot != "fr3":
        raise checks.InvalidInput(f"--start picks a resting pose on the tray; the {args.task} task starts where the "
                                  "object settles on the palm")
    extra = {"start": start} if robot == "fr3" else {}
    scene = scenes.build(robot, args.object, mass=args.mass, density=getattr(args, "density", None),
                         scale=getattr(args, "scale", 1.0), **extra)
    return dataclasses.replace(scene, cf_model=args.model) if getattr(args, "model", None) else scene


def _plan_device_option(p):
    from cfjax.loops import devices

    p.add_argument("--plan-device", default=devices.PLAN_DEVICES[0], help=" | ".join(devices.PLAN_DEVICES) + " (auto: one "
                   "trial's plan on the CPU, where it is faster than on a GPU; a batch on the accelerator)")


def _model_option(parser):
    parser.add_argument("--model", default=None, help="the CF model that plans or is fitted: paper (default) | sticking "
                                                      "(static friction; benchmarks/RESULTS.md §2)")


def _fitted_option(parser):
    parser.add_argument("--fitted", default=None, metavar="FILE.json",
                        help="the model's parameters, fitted by cfjax identify --out to this object (the plant keeps its own)")


def _check_outputs(args, video=False):
    """Refuse, before any work, an output path that cannot be written or has the wrong suffix."""
    from cfjax.core import checks
    from cfjax.sim import render

    if args.json:
        _output("--json", args.json, (".json",))
    if args.plot:
        _output("--plot", args.plot, PLOT_SUFFIXES)
    if video and args.video:
        _output("--video", args.video, (".gif",))
        problem = render.problem()
        if problem:
            raise checks.InvalidInput(f"--video: {problem}")


def _output(flag, path, suffixes):
    """Refuse an output ``path`` that cannot be written (``cfjax.checks.writable``); say on stderr
    when it will replace a file."""
    from cfjax.core import checks

    if checks.writable(flag, path, suffixes).exists():
        print(f"cfjax: {flag} {path} exists; it will be overwritten", file=sys.stderr)


def _check_executor(args):
    """Refuse the sweep's options that do not apply to its executor."""
    from cfjax.core import checks
    from cfjax.loops.ray_sweep import SHARD_SIZE
    from cfjax.loops.sweep import EXECUTORS

    checks.one_of("--executor", args.executor, EXECUTORS)
    ray_only = {"--address": args.address, "--shard-dir": args.shard_dir, "--resume": args.resume,
                "--shard-size": args.shard_size != SHARD_SIZE}
    local_only = {"--batch-size": args.batch_size is not None, "--one-at-a-time": args.one_at_a_time}
    wrong = [k for k, v in (ray_only if args.executor == "local" else local_only).items() if v]
    if wrong:
        hint = " (a shard is one batch: use --shard-size)" if wrong[0] == "--batch-size" else ""
        raise checks.InvalidInput(f"{wrong[0]} does not apply to --executor {args.executor}{hint}")


def _save(out, json_path, later=()):
    """Write the results JSON first (atomically), then each ``(flag, path, write)`` of ``later``;
    a failure is reported, names where the results are, and the other outputs are still written.
    Returns whether everything was written."""
    from cfjax.core import report

    ok, where = True, "the table above"
    if json_path:
        try:
            report.write_json(json_path, out)
            print(f"wrote {json_path}")
            where = json_path
        except OSError as e:
            import tempfile

            fallback = tempfile.NamedTemporaryFile(prefix="cfjax-results-", suffix=".json", delete=False).name
            report.write_json(fallback, out)
            print(f"cfjax: could not write --json {json_path} ({e.strerror or e}); the results are in {fallback}", file=sys.stderr)
            ok, where = False, fallback
    for flag, path, write in later:
        try:
            write(path)
        except Exception as e:  # a plot or a video must never lose the results
            print(f"cfjax: could not write {flag} {path} ({type(e).__name__}: {e}); the results are in {where}", file=sys.stderr)
            ok = False
    return ok


def run(args, extra=None, after=None) -> dict:
    """``cfjax run``: ``cfjax.run`` from the command line; ``extra`` joins the results, and
    ``after(results)`` runs after the table."""
    from tqdm import tqdm

    from cfjax.core import checks, identify, optimizers, report
    from cfjax.faces import plots
    from cfjax.sim import render
    from cfjax import tasks
    from cfjax.loops import devices, sweep as engine

    kind = tasks.get(args.task)
    preset = kind.presets[0] if args.preset is None else checks.one_of("preset", args.preset, kind.presets)
    checks.one_of("optimizer", args.optimizer, optimizers.OPTIMIZERS)
    if args.trials <= 0 or args.steps <= 0:
        raise checks.InvalidInput(f"--trials and --steps must be > 0, got {args.trials} and {args.steps}")
    checks.seeds("--seed", args.seed, args.trials)
    devices.check(args.plan_device)
    _check_outputs(args, video=True)
    scene = _scene(args)
    fitted = (None if args.fitted is None else identify.check(args.fitted, "the sweep's fitted values")
              if isinstance(args.fitted, dict) else identify.load(args.fitted, scene))
    planner = tasks.make_planner(scene, args.target, preset, args.optimizer, fitted, task=args.task)
    print(report.describe(report.machine()))
    name = f"{kind.move(scene, planner.target)} {scene.obj.name} {planner.target}"
    recorder = render.Recorder(scene) if args.video else None
    runs = args.trials if args.realtime else 1  # realtime: the trials run one after another
    bar = tqdm(total=runs * args.steps, desc=f"{name}, {args.trials} trial(s), {scene.cf_model} model (the first step compiles)", unit="step")
    hooks = [lambda plants: bar.update(1)] + ([recorder] if recorder else [])
    try:
        out = engine.trials(scene, planner, args.trials, args.seed, args.steps, args.realtime, hooks, fitted,
                            plan_device=args.plan_device)
    finally:
        bar.close()
    out |= {"cf_model": scene.cf_model} | (extra or {})
    print(engine.table(out))
    print(engine.outcomes_table(out))
    ms = out["plan_ms"]
    timing = f"plan {ms['median']:.2f} ms median [p10 {ms['p10']:.2f}, p90 {ms['p90']:.2f}]" if ms["n"] else "no plan after the first"
    print(f"{timing} on {out['plan_device']}; the first step, with the plan's compilation, {out['compile_s']:.1f} s")
    if args.realtime:
        print(f"realtime: the plant ran on while each plan was computed; {out['late_plans']} plans took longer than "
              f"the {1000 * scene.period:.0f} ms period")
    if after is not None:
        after(out)
    later = []
    if args.plot:
        later.append(("--plot", args.plot, lambda p: plots.cost(out, p, scene.period)))
    if recorder:
        later.append(("--video", args.video, recorder.save))
    out["written"] = _save(out, args.json, later)
    return out


def sweep(args) -> dict:
    from cfjax.faces import plots
    from cfjax.core import model, report
    from cfjax.loops import sweep as engine

    split = lambda v: None if v is None else [x for x in v.split(",") if x]
    _check_outputs(args)
    _check_executor(args)
    info = report.machine()
    print(report.describe(info) + f" | {len(__import__('jax').devices())} device(s)")
    targets = _targets(args.targets)
    selected = dict(move=args.move, task=args.task, objects=_objects(split(args.objects)), targets=targets, trials=args.trials,
                    steps=args.steps, backend=args.backend, optimizer=args.optimizer, solver_caps=_caps(args.mjx_solver),
                    seed=args.seed, preset=args.preset, realtime=args.realtime, fitted=args.fitted, scale=args.scale,
                    density=args.density, cf_model=args.model or model.MODELS[0])
    if args.executor == "ray":
        from cfjax.loops import ray_sweep

        ray_sweep.check(args.shard_size, args.address)
        shard_dir = args.shard_dir or (f"{args.json.removesuffix('.json')}.shards" if args.json else "sweep.shards")
        out = ray_sweep.run(engine.prepare(**selected)[0], args.shard_size, shard_dir, args.address, args.resume)
    else:
        out = engine.run(**selected, batch_size=args.batch_size, concurrent=False if args.one_at_a_time else None)
    print(engine.table(out))
    print(f"{sum(r['trials'] for r in out['rows'])} trials x {args.steps} steps on {out['device']} ({out['backend']}): "
          + (f"{out['wall_s']:.1f} s wall on Ray ({out['resumed']} shards resumed); the shards' compile "
             f"{out['compile_s']:.1f} s and stepping {out['run_s']:.1f} s, summed over workers"
             if args.executor == "ray" else
             f"{out['wall_s']:.1f} s wall, of which compile {out['compile_s']:.1f} s and stepping {out['run_s']:.1f} s; "
             f"{out['trials_per_s']:.2f} trials/s after compilation"))
    if args.executor == "ray":
        walls = report.spread([s["wall_s"] for s in out["shards"]])
        print(f"  {walls['n']} shards on {len({s['host'] for s in out['shards']})} host(s), each {walls['median']:.1f} s "
              f"[p10 {walls['p10']:.1f}, p90 {walls['p90']:.1f}] in its worker")
    else:
        for b in out["batches"]:
            print(f"  {b['object']}{'' if b['preset'] is None else ', ' + b['preset']}, {b['trials']} trials: compile {b['compile_s']:.1f} s, "
                  f"{b['steps']} steps in {b['run_s']:.1f} s")
    for f in out.get("failed_shards", []):
        print(f"  shard {f['shard']} ({f['object']}, {f['trials']} trials) FAILED: {f['error']}")
    if out["peak_memory_bytes"] is not None:
        print(f"peak device memory: {out['peak_memory_bytes'] / 2**30:.2f} GiB")
    out["written"] = _save(out, args.json, [("--plot", args.plot, lambda p: plots.sweep(out, p))] if args.plot else [])
    return out


def poses(args) -> dict:
    """Print the object's mass properties and resting poses (``cfjax.resting``), each with the
    target that puts it down from the start."""
    from cfjax.core import checks, report, resting
    from cfjax.sim import render
    from cfjax.tasks import reorient

    if args.image:
        checks.writable("--image", args.image, (".png", ".jpg", ".jpeg"))
        if render.problem():
            raise checks.InvalidInput(f"--image: {render.problem()}")
    scene = _scene(args)
    found = resting.resting_poses(scene.vertices)
    up = resting.match(found, scene.q_up)
    targets = resting.targets(found, scene.q_up, yaws_deg=(0.0,))
    quats = [reorient.target_quaternion(scene, t) for t in targets]
    tips = [len(resting.route(found, scene.q_up, q)) - 1 for q in quats]
    print(f"{scene.obj.name}: mass {scene.mass:.4g} kg, principal inertia {', '.join(f'{v:.3g}' for v in scene.inertia)} "
          f"kg m², centre of mass ({', '.join(f'{1000 * v:.1f}' for v in scene.file_com)}) mm in the file's frame")
    print(f"{len(found)} resting poses on a flat tray, the most stable first (yaw free); the trials start in the one "
          f"marked (--start picks another)")
    print(report.table(
        ["face", "down (body frame)", "tips at", "margin mm", "height mm", "area cm²", "moves from the start", "--target (w,x,y,z)"],
        [(f"{i}{' (start)' if p is up else ''}", ", ".join(f"{c:+.2f}" for c in p.normal), f"{p.tip_deg:.1f}°",
          f"{1000 * p.margin:.1f}", f"{1000 * p.height:.1f}", f"{1e4 * p.area:.1f}", 0 if p is up else n, t)
         for i, (p, t, n) in enumerate(zip(found, targets, tips))]))
    draw = lambda path: render.pose_sheet(scene, found, quats, path)
    return {"poses": found, "written": _save({}, None, [("--image", args.image, draw)] if args.image else [])}


def replay(args) -> dict:
    """One trial of a sweep's JSON again, through :func:`run` (``cfjax run``'s outputs), alone on
    the CPU loop: exact only where the sweep ran it so (see :func:`_replay_note`)."""
    from cfjax.core import checks, optimizers
    from cfjax.sim.scene import OBJECTS

    sw = _sweep_record(args.sweep_json)
    rows = sw["rows"]
    names = [f"{r['move']}/{r['object']}/{r['target']}" for r in rows]
    if args.row is not None:
        checks.one_of("--row", args.row, names)
    chosen = [(n, r, o) for n, r in zip(names, rows) for o in r["outcomes"]
              if (args.row in (None, n)) and (o["seed"] == args.seed if args.seed is not None else not o["success"])]
    if not chosen:
        what = f"seed {args.seed}" if args.seed is not None else "failed trial"
        where = f"{args.sweep_json} row {args.row}" if args.row else args.sweep_json
        raise checks.InvalidInput(f"no {what} in {where}; give --row and --seed")
    name, row, recorded = chosen[0]
    obj, target = row["object"], row["target"]  # a mesh path holds "/" too
    exact, note = _replay_note(sw, obj)
    print(f"replaying {name}, seed {recorded['seed']}: the sweep ({sw.get('backend')}) recorded "
          f"{recorded.get('reason', 'no reason')!r}. {note}")
    mass = sw.get("masses", {}).get(obj)
    ns = argparse.Namespace(task=sw["task"], preset=sw["preset"], object=obj, mass=mass, target=target, trials=1,
                            scale=sw.get("scale", 1.0), density=None if mass is not None or obj in OBJECTS else sw.get("density"),
                            seed=recorded["seed"], steps=sw["steps"], optimizer=sw.get("optimizer", optimizers.DEFAULT), json=args.json,
                            plot=args.plot, video=args.video, realtime=sw.get("realtime", False), fitted=sw.get("fitted"),
                            model=sw.get("cf_model"), plan_device="auto")
    errors = lambda o: f"{o.get('final_pos_err', float('nan')):.4f} m / {o.get('final_quat_err', float('nan')):.4f}"
    out = run(ns, extra={"replay": {"sweep": args.sweep_json, "row": name, "exact": exact, "recorded": recorded}},
              after=lambda out: print(f"final errors: recorded {errors(recorded)}, replayed {errors(out['rows'][0]['outcomes'][0])}"
                                      + ("" if exact else " (not an exact replay: see above)")))
    return out


def _replay_note(sw: dict, obj: str) -> tuple[bool, str]:
    """Whether replaying one of ``obj``'s trials alone on the CPU loop repeats the sweep's, and
    what to expect where not: a trial's plans depend on the batch they were vmapped in (their
    floating-point rounding), and the MJX plant is not MuJoCo's, so the paths part and a trial
    near the success bar can turn."""
    batch = max((b["trials"] for b in sw.get("batches", []) if b.get("object") == obj), default=None)
    if sw.get("backend") == "mjx":
        return False, ("The sweep ran it on the MJX plant; this replay runs MuJoCo's, alone: the motion is alike, not "
                       "the same, and its final errors can differ by centimetres.")
    if sw.get("backend") == "threads":
        return False, ("The sweep's plans used MJX's contact query, in float32, beside MuJoCo's plant; this replay "
                       "queries MuJoCo's: the motion is alike, not the same.")
    if sw.get("realtime"):
        return False, "It ran in realtime, where the plans' own timing decides: this replay is like it, not exact."
    if batch != 1:
        size = "an unknown number of" if batch is None else f"{batch}"
        return False, (f"The sweep planned it in a batch of {size} trials; alone, its plans round differently, so the "
                       f"replay is like it, not exact: its final errors can differ by millimetres to centimetres "
                       f"(cfjax sweep --batch-size 1 records trials that replay exactly).")
    return True, "The sweep planned it alone, as this replay does: the same trial."


def _sweep_record(path) -> dict:
    """A sweep's JSON, every field that :func:`replay` reads checked; refused naming the file and
    the field."""
    import json

    from cfjax.core import checks
    from cfjax import tasks

    try:
        with open(path) as f:
            sw = json.load(f)
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise checks.InvalidInput(f"{path!r} is not a sweep's JSON ({type(e).__name__}: {e})") from None

    def need(ok, where, what):
        if not ok:
            raise checks.InvalidInput(f"{path!r} is not a sweep's JSON (cfjax sweep --json): {where} {what}")

    whole = lambda v: isinstance(v, int) and not isinstance(v, bool)
    need(isinstance(sw, dict), "it", "holds no JSON object")
    need(isinstance(sw.get("rows"), list) and sw["rows"], "'rows'", "is missing or empty")
    need(whole(sw.get("steps")) and sw["steps"] > 0, "'steps'", f"must be a whole number > 0, not {sw.get('steps')!r}")
    for i, r in enumerate(sw["rows"]):
        need(isinstance(r, dict), f"rows[{i}]", "is not an object")
        for k in ("move", "object", "target"):
            need(isinstance(r.get(k), str), f"rows[{i}].{k}", f"must be a string, not {r.get(k)!r}")
        need(isinstance(r.get("outcomes"), list), f"rows[{i}].outcomes", "is missing")
        for j, o in enumerate(r["outcomes"]):
            where = f"rows[{i}].outcomes[{j}]"
            need(isinstance(o, dict), where, "is not an object")
            need(whole(o.get("seed")), f"{where}.seed", f"must be a whole number, not {o.get('seed')!r}")
            need(isinstance(o.get("success"), bool), f"{where}.success", f"must be true or false, not {o.get('success')!r}")
    need(sw.get("task") in tasks.REGISTRY, "'task'", f"must be one of {', '.join(tasks.REGISTRY)}, not {sw.get('task')!r}")
    need(isinstance(sw.get("preset"), str), "'preset'", f"must be a preset's name, not {sw.get('preset')!r}")
    return sw


def view(args) -> dict:
    """``cfjax.view.view`` on the object, from the command line."""
    from cfjax.core import checks
    from cfjax.faces import view as live
    from cfjax.loops import devices
    from cfjax.tasks import reorient

    checks.one_of("preset", args.preset, reorient.PRESETS)
    devices.check(args.plan_device)
    if live.display_problem():
        raise checks.InvalidInput(live.display_problem())
    scene = _scene(args)
    targets = None if args.target is None else [t for t in args.target.split(";") if t]
    stats = live.view(scene, targets, args.preset, args.steps, args.screenshot, fitted=args.fitted, plan_device=args.plan_device)
    return {"stats": stats, "written": True}


def _targets(text):
    """``--targets``: ';'-separated, or comma-separated names and quaternions (each quaternion
    four numbers in a row: ``z+90,0.7071068,0,0,0.7071068`` is two targets); None stays None."""
    from cfjax.core import checks

    if text is None:
        return None
    if ";" in text:
        return [t for t in text.split(";") if t]
    out, numbers = [], []
    for token in [t for t in text.split(",") if t] + [None]:
        if token is not None and _is_number(token):
            numbers.append(token)
            continue
        if len(numbers) % 4:
            raise checks.InvalidInput(f"--targets: {len(numbers)} numbers in a row ({','.join(numbers)}) are not "
                                      f"quaternions (w,x,y,z: four numbers each)")
        out += [",".join(numbers[i:i + 4]) for i in range(0, len(numbers), 4)]
        numbers = []
        if token is not None:
            out.append(token)
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _objects(names):
    """``--objects`` entries: a name, or ``PATH:KG`` (a mesh and its mass) as (path, mass)."""
    from cfjax.core import checks

    if names is None:
        return None
    out = []
    for n in names:
        path, _, mass = n.rpartition(":")
        if not path:
            out.append(n)
            continue
        try:
            out.append((path, float(mass)))
        except ValueError:
            raise checks.InvalidInput(f"--objects entry {n!r}: give a mesh as PATH:KG, e.g. my.stl:0.15") from None
    return out


def _caps(text):
    """``"10:10"`` -> (10, 10); None stays None (the sweep checks the values)."""
    from cfjax.core import checks

    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(":"))
    except ValueError:
        raise checks.InvalidInput(f"--mjx-solver must be ITER:LS, two integers, got {text!r}") from None


def identify_(args) -> dict:
    from cfjax.core import checks, identify, logs

    parameters = [p for p in args.parameters.split(",") if p]
    for p in parameters:
        checks.one_of("--parameters entry", p, identify.PARAMETERS)
    if args.out:
        _output("--out", args.out, (".json",))
    runs = [logs.load(path) for path in _distinct_logs(args.logs)]
    scene = _scene(args)
    print(f"{len(runs)} log(s), {sum(r.duration for r in runs):.1f} s; fitting {', '.join(parameters)} of "
          f"{scene.obj.name}'s model", flush=True)
    t0 = time.perf_counter()
    phase = lambda text: print(f"{text} ({time.perf_counter() - t0:.0f} s)", flush=True)
    report = lambda i, loss: print(f"  iteration {i + 1}: loss {loss:.4g} ({time.perf_counter() - t0:.0f} s)", flush=True)
    f = identify.fit(scene, runs, horizon=args.horizon, iterations=args.iterations, parameters=parameters, progress=report,
                     phase=phase)
    print(f.table())
    for p in identify.PARAMETERS:
        if f.identifiable[p] is True and p in parameters and f.relative_std(p) > 0.1:
            print(f"{p}: about {f.seconds_for(p):.0f} s of such motion would give it to 10 %")
    if args.out:
        identify.save(args.out, f)
        print(f"wrote {args.out}")
    return {"written": True}


def _distinct_logs(paths) -> list[str]:
    """``paths`` without a log given twice (the same file, or the same bytes): counted twice, it
    would narrow the fit's uncertainty; each one dropped is said on stderr."""
    import hashlib
    from pathlib import Path

    seen, out = {}, []
    for path in paths:
        p = Path(path)
        key = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else path  # logs.load refuses the others
        if key in seen:
            print(f"cfjax: {path} is the same log as {seen[key]}; it is used once", file=sys.stderr)
            continue
        seen[key] = path
        out.append(path)
    return out


def _warning(message, category, filename, lineno, file=None, line=None):
    """A warning as one line on stderr, as the CLI's errors are (no source line)."""
    print(f"cfjax: warning: {message}", file=sys.stderr)


def main(argv=None):
    import cfjax  # noqa: F401  (XLA CPU flags before JAX starts)
    from cfjax.core.checks import InvalidInput

    try:
        import mujoco  # noqa: F401  (it reads MUJOCO_GL as it loads)
    except RuntimeError as e:
        from cfjax.sim.render import GL_BACKENDS

        print(f"cfjax: error: {e}; on this system it takes {', '.join(GL_BACKENDS)}, or leave it unset", file=sys.stderr)
        return 2
    args = _parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning
            out = {"run": run, "sweep": sweep, "replay": replay, "poses": poses, "view": view,
                   "identify": identify_}[args.command](args)
    except InvalidInput as e:
        print(f"cfjax: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cfjax: interrupted; the results JSON was not written", file=sys.stderr)
        return 130
    return 0 if out["written"] and not out.get("failed_shards") else 1


if __name__ == "__main__":
    sys.exit(main())
