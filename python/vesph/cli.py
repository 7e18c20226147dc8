"""The ``vesph`` command."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from . import __version__, problems
from .errors import EXIT_CODES, EngineUnusable, InputError, VesphError
from .params import SCHEME_KEYS, SCHEMES, ParameterError, capped_threads, for_target, load_params, scheme_spec_overrides

#: scheme.name -> one line about it, for `vesph list` (README.md's table)
def _overrides(args) -> list:
    """The command line's parameter overrides: --set, then --dim, --scheme and --out."""
    overrides = list(args.set or [])
    if args.dim is not None:
        overrides.append(f"problem.dim={args.dim}")
    if args.scheme is not None:
        overrides.append(f"scheme.name={args.scheme}")
    if args.out is not None:
        overrides.append(f"output.dir={args.out}")
    return overrides


def _is_hdf5(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(8) == b"\x89HDF\r\n\x1a\n"
    except OSError:
        return False


def _params_for(target: str, args):
    overrides = _overrides(args)
    path = Path(target)
    if path.is_file() and _is_hdf5(path):
        # initial conditions (or a snapshot to restart from) given in place of a parameter file: run them
        # with the time and output settings the snapshot recorded, and its physics (run.restart_params)
        from .params import SCHEMA
        from .run import recorded_params

        rec = recorded_params(path)
        defaults = {k: v for k, v in rec.items() if k.partition(".")[0] in ("time", "output")
                    and k.partition(".")[2] in SCHEMA[k.partition(".")[0]] and k != "output.dir"}
        return load_params(overrides=[f"initial_conditions.file={json.dumps(str(path))}"] + overrides,
                           problem_defaults=defaults)
    if target.endswith((".yml", ".yaml")) or path.is_file():
        if not path.is_file():
            raise ParameterError(f"parameter file {target} does not exist")
        return for_target(path=path, overrides=overrides)
    if target not in problems.GENERATORS:
        raise ParameterError(f"'{target}' is neither a parameter file nor a problem "
                             f"(known: {', '.join(problems.names())})")
    return for_target(problem=target, overrides=overrides)


def _resume_params(ck: dict, args):
    """The parameters of a resumed run: the checkpoint's, with what the command line (and TARGET, when
    it is a parameter file) sets explicitly; run.merge_resume_params refuses changes to the physics."""
    from .run import merge_resume_params

    where = f"--resume {ck['path']}"
    sets = _overrides(args)
    explicit = [o.partition("=")[0].strip() for o in sets]
    target = args.target
    if target is None or (target in problems.GENERATORS and not Path(target).is_file()):
        old_name = load_params(text=ck["params_yaml"])["problem.name"] or ck["problem"]
        if target is not None and target != old_name:
            raise InputError(f"{where}: the checkpoint is of a {old_name} run, not {target}; "
                             f"leave the target out to resume it")
        new = load_params(text=ck["params_yaml"], overrides=sets)
    elif Path(target).is_file() and not _is_hdf5(Path(target)):
        new = _params_for(target, args)
        explicit += list(new.origin)
    else:
        raise InputError(f"{where}: with --resume, give no target, the run's problem or its FILE.yml, not {target}")
    return merge_resume_params(load_params(text=ck["params_yaml"]), new, explicit, where)


def cmd_run(args) -> int:
    from .run import run

    if args.checkpoint_every is not None:
        args.set = list(args.set or []) + [f"output.checkpoint_every={args.checkpoint_every}"]
    if args.checkpoint_minutes is not None:
        args.set = list(args.set or []) + [f"output.checkpoint_minutes={args.checkpoint_minutes}"]
    if args.resume:
        from .checkpoint import find_checkpoint

        ck = find_checkpoint(args.resume)
        params = _resume_params(ck, args)
        result = run(params, resume=ck, out_dir=args.out, quiet=args.quiet, overwrite=args.overwrite)
    else:
        if args.target is None:
            raise InputError("vesph run: give a problem, a FILE.yml or an HDF5 initial-conditions file "
                             "(or --resume DIR)")
        params = _params_for(args.target, args)
        result = run(params, quiet=args.quiet, overwrite=args.overwrite)
    params = result.params
    from .parallel import SIZE, is_root

    if not is_root():
        return 0
    p = result.problem
    ranks = f" on {SIZE} MPI ranks" if SIZE > 1 else ""
    print(f"{p.name}: {p.dim}-D, {len(result.arrays['masses'])} particles, scheme {params['scheme.name']}, "
          f"t = {result.time:g} in {result.steps} steps ({result.wall_seconds:.1f} s{ranks})")
    print(f"relative energy change {result.energy_drift:+.3e}")
    if result.l1:
        print(f"L1 errors over |x| < {p.window}:  rho {result.l1['rho']:.5f}  v {result.l1['v']:.5f}  "
              f"P {result.l1['p']:.5f}")
    print(f"output in {result.out_dir}/")
    return 0


def cmd_compare(args) -> int:
    import json

    from .plot import shock_tube
    from .run import run

    specs = [(s, scheme_spec_overrides(s)) for s in args.schemes.split(",")]
    out = Path(args.out or f"compare-{args.problem}")
    runs, table = {}, {}
    problem = None
    for label, sets in specs:
        a = argparse.Namespace(set=list(args.set or []) + sets + ["output.plot=false"], dim=args.dim, scheme=None,
                               out=str(out / label.replace(":", "-")))
        params = _params_for(args.problem, a)
        r = run(params, quiet=True, overwrite=True)   # compare owns its sub-directories
        problem = r.problem
        runs[label] = r.arrays
        table[label] = {"l1": r.l1, "steps": r.steps, "seconds": r.wall_seconds, "energy_drift": r.energy_drift}
        l1 = r.l1 or {}
        print(f"{label:10s} L1 rho {l1.get('rho', float('nan')):.5f}  v {l1.get('v', float('nan')):.5f}  "
              f"P {l1.get('p', float('nan')):.5f}   {r.steps} steps, {r.wall_seconds:.1f} s")
    (out / "comparison.json").write_text(json.dumps(table, indent=2))
    if problem is not None and problem.exact is not None:
        png = shock_tube(runs, problem.exact, r.time, out / f"{problem.name}-schemes.png",
                         title=f"{problem.name}, {problem.dim}-D, t = {r.time:g}", dim=problem.dim,
                         window=problem.window)
        print(f"figure: {png}")
    return 0


def cmd_validate(args) -> int:
    from .validate import validate

    schemes = tuple(args.schemes.split(",")) if args.schemes else None
    for spec in schemes or ():
        scheme_spec_overrides(spec)
    names = args.problems.split(",") if args.problems else None
    result = validate(args.out, quick=args.quick, schemes=schemes, problem_names=names)
    print(f"thresholds: {result['passed']} passed, {result['failed']} failed; report: {result['report']}")
    return 0


def cmd_bench(args) -> int:
    import json

    from . import bench

    known = bench.scheme_names()
    schemes = args.schemes.split(",") if args.schemes else known
    unknown = [s for s in schemes if s not in known]
    if unknown:
        raise ValueError(f"unknown scheme(s) {', '.join(unknown)} (known: {', '.join(known)})")
    try:
        threads = [int(t) for t in args.threads.split(",")]
    except ValueError:
        raise InputError(f"--threads must be comma-separated whole numbers, got {args.threads}") from None
    if min(threads) < 0:
        raise InputError(f"--threads must be thread counts >= 0 (0 = all cores), got {args.threads}")
    threads = list(dict.fromkeys(capped_threads(t, "--threads") for t in threads))
    if args.gravity:
        from . import bench_gravity

        if args.scaling:
            sc = bench_gravity.scaling(threads[0])
            print(json.dumps(sc, indent=2) if args.json else bench_gravity.format_scaling(sc))
            return 0
        acc = bench_gravity.accuracy(args.n or 10**5, threads[0])
        cost = bench_gravity.against_hydro(args.resolution if args.resolution != 24 else 124, threads[0])
        print(json.dumps({"accuracy": acc, "against_hydro": cost}, indent=2) if args.json
              else bench_gravity.format_report(acc, cost))
        return 0
    if args.timesteps:
        from . import bench_timesteps

        rows = [r for s in (args.schemes.split(",") if args.schemes else ["ssph"])
                for r in bench_timesteps.compare(s, args.resolution, threads[0])]
        print(json.dumps(rows, indent=2) if args.json else bench_timesteps.format_table(rows))
        return 0
    if args.ranks:
        ranks = [int(r) for r in args.ranks.split(",")]
        if min(ranks) < 1:
            raise ValueError(f"--ranks must be positive rank counts, got {args.ranks}")
        result = bench.strong_scaling(args.n or 10**5, schemes, ranks, threads[0], args.steps)
        print(json.dumps(result, indent=2) if args.json else bench.format_scaling_table(result))
        return 0
    if args.scaling:
        result = bench.scaling(schemes, args.steps, threads=threads[0])
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            for s, by_n in result.items():
                for n, sec in by_n.items():
                    print(f"{s:7s} N = {int(n):>9d}: {sec * 1e6:8.3f} us per particle update")
        return 0
    n = args.n or (10**5 if args.quick else 10**6)
    result = bench.bench(n, schemes, threads, args.steps)
    print(json.dumps(result, indent=2) if args.json else bench.format_table(result))
    return 0


def cmd_list(args) -> int:
    print("problems (vesph run PROBLEM; --dim D):")
    for name in problems.names():
        dims, about = problems.ABOUT.get(name, ((), ""))
        print(f"  {name:15s} {'/'.join(map(str, dims)) + '-D':9s} {about}")
    print("schemes (--scheme S, or scheme.name):")
    for name in SCHEME_KEYS:
        print(f"  {name:15s} {SCHEMES[name]['summary']}")
    return 0


def _positive(option: str, value) -> None:
    if value is not None and not value >= 1:
        raise InputError(f"{option} must be a positive whole number, got {value}")


def cmd_plot(args) -> int:
    from .plot import plot_snapshot

    _positive("--resolution", args.resolution)
    try:
        print(plot_snapshot(args.snapshot, field=args.field, out=args.out, view=args.view,
                            resolution=args.resolution, log=args.log))
    except FileNotFoundError as e:
        raise ValueError(str(e)) from None
    return 0


def cmd_movie(args) -> int:
    from .plot import movie

    _positive("--resolution", args.resolution)
    _positive("--fps", args.fps)
    print(movie(args.directory, field=args.field, out=args.out, view=args.view, resolution=args.resolution,
                fps=args.fps, log=args.log))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="vesph", description="Volume-element SPH",
                                     epilog="exit status: " + "; ".join(f"{k} {v.split(';')[0].split(' (')[0]}"
                                                                        for k, v in EXIT_CODES.items()))
    parser.add_argument("--version", action="version", version=f"vesph {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    ls = sub.add_parser("list", help="list the built-in problems and the schemes")
    ls.set_defaults(func=cmd_list)
    r = sub.add_parser("run", help="run a built-in problem or a parameter file")
    r.add_argument("target", nargs="?", help=f"a problem ({', '.join(problems.names())}), a FILE.yml, or an HDF5 "
                   "snapshot or initial-conditions file (run from its time with its physics); optional with --resume")
    r.add_argument("--dim", type=int, help="number of dimensions (problem.dim)")
    r.add_argument("--scheme", help="scheme name, short for --set scheme.name=S")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a parameter")
    r.add_argument("--out", help="output directory (output.dir)")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.add_argument("--checkpoint-every", type=int, metavar="STEPS", help="checkpoint every STEPS steps")
    r.add_argument("--checkpoint-minutes", type=float, metavar="M", help="checkpoint every M minutes")
    r.add_argument("--resume", metavar="DIR|FILE", help="continue the run in DIR from its newest readable "
                   "checkpoint, or from the checkpoint FILE; output.*, time.end, time.max_steps and run.threads "
                   "may change, the physics may not")
    r.add_argument("--overwrite", action="store_true", help="replace an earlier run's output in the output "
                   "directory (removed once the new run has started)")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("compare", help="run a problem with several schemes; one table and one figure")
    c.add_argument("problem", help=f"a problem ({', '.join(problems.names())}) or a FILE.yml")
    c.add_argument("--schemes", default="ssph,disph,pa:0.1,pa:0.25,volume",
                   help="comma-separated schemes; pa:ALPHA sets alpha (default: %(default)s)")
    c.add_argument("--dim", type=int)
    c.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    c.add_argument("--out", help="output directory (default compare-PROBLEM)")
    c.set_defaults(func=cmd_compare)
    v = sub.add_parser("validate", help="every scheme on the standard tests, with a report and thresholds")
    v.add_argument("--quick", action="store_true", help="low resolutions and short times")
    v.add_argument("--schemes", help="comma-separated schemes, pa:ALPHA for pa (default: each case's own: "
                   "ssph,disph,pa:0.25,volume, and for strong-shock, riemann, sedov and noh every scheme: "
                   "ssph,disph,pa:0.1,pa:0.2,pa:0.25,pa:0.5,volume)")
    v.add_argument("--problems", help="comma-separated problems, PROBLEM-Dd for one dimension, or a case's name "
                   "(riemann-1d-test3) (default: all but evrard-3d-convergence, which runs only when named)")
    v.add_argument("--out", default="validation", help="output directory (default: validation)")
    v.set_defaults(func=cmd_validate)
    b = sub.add_parser("bench", help="time steps of every scheme on a 3-D periodic box")
    b.add_argument("--n", type=int, help="particles (default 10^6; --quick: 10^5)")
    b.add_argument("--quick", action="store_true", help="10^5 particles")
    b.add_argument("--schemes", help="comma-separated cases: the schemes, and pa-iterate for pa solving for Z "
                   "every step (default: all)")
    b.add_argument("--threads", default="1,2", help="comma-separated thread counts (default 1,2)")
    b.add_argument("--steps", type=int, default=5, help="timed steps per case (default 5)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--scaling", action="store_true", help="time per update for N = 10^4 ... 10^7 (with --gravity: of "
                   "one gravity pass on Evrard spheres)")
    b.add_argument("--timesteps", action="store_true",
                   help="individual against global time steps on the 3-D Sedov blast (default scheme ssph)")
    b.add_argument("--gravity", action="store_true",
                   help="the self-gravity tree: its force errors against direct summation on a Plummer sphere of "
                   "--n particles (default 10^5) for each opening criterion, with their cost; and one gravity pass "
                   "against one disph hydro step on an Evrard sphere (--resolution lattice points per side, "
                   "default 124: 10^6 particles)")
    b.add_argument("--resolution", type=int, default=24, help="--timesteps: particles per box side (default 24); "
                   "--gravity: lattice points per side of the Evrard sphere (default 124)")
    b.add_argument("--ranks", help="comma-separated MPI rank counts, e.g. 1,2: strong scaling of one box "
                   "(default N 10^5; an MPI build and mpirun; --threads' first value per rank)")
    b.set_defaults(func=cmd_bench)
    fields = ["rho", "P", "u", "v", "vx", "vy", "vz", "V"]
    pl = sub.add_parser("plot", help="plot a snapshot: 1-D profile (with the exact solution), 2-D map, "
                        "3-D slice and projection")
    pl.add_argument("snapshot", help="a snapshot_NNNN.hdf5 file")
    pl.add_argument("--field", default="rho", choices=fields, help="quantity (default %(default)s; v is v_x in "
                    "1-D and |v| above; V is the volume element)")
    pl.add_argument("--out", help="PNG to write (default SNAPSHOT_FIELD.png beside the snapshot)")
    pl.add_argument("--view", choices=["map", "slice", "projection"], help="3-D: only the mid-plane slice or "
                    "only the projection along z (default both)")
    pl.add_argument("--resolution", type=int, default=256, help="map cells along the longer axis (default 256)")
    pl.add_argument("--log", action="store_true", help="logarithmic colour or y scale")
    pl.set_defaults(func=cmd_plot)
    mv = sub.add_parser("movie", help="animate the snapshots of an output directory (GIF)")
    mv.add_argument("directory", help="a run's output directory with snapshot_*.hdf5")
    mv.add_argument("--field", default="rho", choices=fields, help="quantity (default %(default)s)")
    mv.add_argument("--out", help="GIF to write (default DIR/movie_FIELD.gif)")
    mv.add_argument("--view", choices=["map", "slice", "projection"], help="3-D: slice (default) or projection")
    mv.add_argument("--resolution", type=int, default=200, help="map cells along the longer axis (default 200)")
    mv.add_argument("--fps", type=int, default=4, help="frames per second (default 4)")
    mv.add_argument("--log", action="store_true", help="logarithmic colour or y scale")
    mv.set_defaults(func=cmd_movie)
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            return args.func(args)
        except Exception as e:  # noqa: BLE001
            code, message = _failure(e)
            if code is None:
                raise
            print(message, file=sys.stderr)
            return code
        except KeyboardInterrupt:
            print("vesph: interrupted (SIGINT)", file=sys.stderr)
            return 130


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line, `vesph: warning: ...`, without the source line."""
    print(f"vesph: warning: {message}", file=sys.stderr if file is None else file)


def _failure(e: BaseException):
    """(exit status, one-line message) for an exception; (None, None) for a bug (a traceback)."""
    from .errors import MaxStepsReached, OutputError, RunFailed

    signame = getattr(e, "signame", None)   # RunInterrupted
    if signame is not None:
        return (143 if signame == "SIGTERM" else 130), f"vesph: stopped by {e}"
    if isinstance(e, InputError) or (isinstance(e, ValueError) and not isinstance(e, VesphError)):
        return 2, f"vesph: error: {e}"
    if isinstance(e, MaxStepsReached):
        return e.exit_code, f"vesph: stopped: {e}"
    if isinstance(e, (RunFailed, EngineUnusable)) or (isinstance(e, RuntimeError) and not isinstance(e, VesphError)):
        return getattr(e, "exit_code", 1), f"vesph: run failed: {e}"
    if isinstance(e, OutputError):
        return e.exit_code, f"vesph: output error: {e}"
    if isinstance(e, VesphError):
        return e.exit_code, f"vesph: error: {e}"
    if isinstance(e, FileNotFoundError):
        return 2, f"vesph: error: {e}"
    if isinstance(e, OSError):
        return 4, f"vesph: output error: {e}"
    return None, None


if __name__ == "__main__":
    sys.exit(main())
