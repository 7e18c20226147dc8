"""Driving a run: parameters -> engine -> snapshots, errors and a plot."""

from __future__ import annotations

import json
import signal
import sys
import threading
import time as wallclock
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from . import problems
from .analysis import profile_l1, tube_fields
from .atomic import append_text, write_text
from .errors import InputError, MaxStepsReached, RunFailed
from .params import Params, capped_threads, scheme_info
from .problems.base import Problem
from .snapshot import read_snapshot, snapshot_path, write_distributed_snapshot, write_snapshot


def _engine_module():
    from . import parallel

    return parallel


def kernel_for(params: Params) -> str:
    """hydro.kernel, with 'auto' resolved to the scheme's own kernel (the engine's scheme list)."""
    k = params["hydro.kernel"]
    if k == "auto":
        return scheme_info(params["scheme.name"])["default_kernel"]
    return k


def engine_options(params: Params, dim: int) -> dict:
    """The engine's settings (``section.key`` -> value) from the parameters: every key of the
    engine's settings table (vesph._engine.settings()) and the scheme's own keys."""
    from ._engine import settings

    out = {k["name"]: params[k["name"]] for k in settings() if k["public"]}
    out.update({f"scheme.{k}": v for k, v in params.section("scheme").items() if k != "name"})
    out["run.threads"] = capped_threads(params["run.threads"])
    return out


def _as_array(name: str, a, dtype=np.float64) -> np.ndarray:
    try:
        return np.ascontiguousarray(a, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} cannot be read as an array of numbers: {e}") from None


def make_engine(problem: Problem, params: Params, check_positions: bool = True):
    """Builds the engine for `problem`; raises ValueError naming any bad input. `check_positions=False`
    skips the duplicate-position check (a sort of every position), for a checkpoint's own particles."""
    d = problem.dim
    if params["scheme.name"] == "volume" and kernel_for(params) in ("cubic", "quintic"):
        warnings.warn(f"the volume scheme with the {kernel_for(params)} B-spline kernel: Σ_j V_j W_ij = 1 can be "
                      "singular or indefinite (B-splines are not positive definite in 2-D and 3-D); "
                      "a Wendland kernel is safer", stacklevel=2)
    pos = _as_array("positions", problem.positions)
    vel = _as_array("velocities", problem.velocities)
    for name, a in (("positions", pos), ("velocities", vel)):
        if a.ndim != 2 or a.shape[1] != d:
            raise ValueError(f"{name} must have shape (N, {d}), got {a.shape}")
    if check_positions:
        _check_distinct_positions(pos)
    h = None if problem.smoothing_lengths is None else _as_array("smoothing lengths", problem.smoothing_lengths)
    engine = _engine_module().Engine(
        d, pos, vel,
        _as_array("masses", problem.masses).reshape(-1),
        _as_array("internal energies", problem.internal_energies).reshape(-1),
        [float(v) for v in problem.box_lo], [float(v) for v in problem.box_hi],
        [bool(v) for v in problem.periodic],
        h=h, settings=engine_options(params, d),
    )
    if problem.time:
        # a restart from a snapshot: the clock starts at the snapshot's time
        engine.time = float(problem.time)
    return engine


def _check_distinct_positions(pos: np.ndarray) -> None:
    """InputError naming two particles at one position (their smoothing lengths have no solution)."""
    if len(pos) < 2 or not np.all(np.isfinite(pos)):
        return                            # non-finite positions are the engine's to name
    order = np.lexsort(pos.T[::-1])
    s = pos[order]
    same = np.flatnonzero(np.all(s[1:] == s[:-1], axis=1))
    if same.size:
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        at = ", ".join(repr(float(x)) for x in pos[i])
        more = f" ({same.size} such pairs)" if same.size > 1 else ""
        raise InputError(f"particles {i} and {j} have the same position ({at}){more}: two particles at one "
                         "point make the smoothing lengths and densities undefined; remove the duplicates")


def write_engine_snapshot(path, engine, problem: Problem, params: Params, flat: dict):
    """Writes the engine's state as a snapshot, with the solver diagnostics of its last step in the
    header; `flat` is the parameters to record (Params.as_flat_dict with the kernel resolved)."""
    rep = engine.solver_report()
    ranks = getattr(engine, "ranks", 1)
    common = dict(time=engine.time, dim=problem.dim, box_lo=problem.box_lo,
                  box_hi=problem.box_hi, periodic=problem.periodic, scheme=engine.scheme, kernel=engine.kernel,
                  gamma=params["hydro.gamma"], params=flat,
                  extra_header={"Step": engine.steps, "SolverIterations": rep["solver_iterations"],
                                "SolverResidual": rep["solver_residual"], "HIterations": rep["h_iterations"]})
    if ranks > 1 and params["output.distributed"]:
        # each rank writes its own particles; rank 0 then writes the master file over them
        return write_distributed_snapshot(path, engine, engine.local_arrays(), **common)
    arrays = engine.arrays()  # every rank takes part in gathering; rank 0 writes
    if not _engine_module().is_root(engine):
        return Path(path)
    return write_snapshot(path, arrays, **common)


def problem_from_snapshot(path, params: Params) -> Problem:
    """Initial conditions from an HDF5 file in the SWIFT/GADGET layout, at the file's time
    (Header/Time; the engine starts there). Take the snapshot's recorded physics over first
    with :func:`restart_params`."""
    try:
        s = read_snapshot(path)
    except (OSError, KeyError) as e:
        raise InputError(f"initial_conditions.file {path}: cannot read it as a SWIFT/GADGET snapshot ({e})") from None
    for need in ("positions", "velocities", "masses", "internal_energies"):
        if need not in s:
            raise InputError(f"initial_conditions.file {path}: PartType0 lacks {need}")
    if "ids" in s:
        ids, counts = np.unique(np.asarray(s["ids"]), return_counts=True)
        if np.any(counts > 1):
            first = int(np.argmax(counts > 1))
            raise InputError(f"initial_conditions.file {path}: PartType0/ParticleIDs are not unique: ID {ids[first]} "
                             f"appears {counts[first]} times ({int(np.sum(counts > 1))} IDs repeated)")
    return Problem(
        name=Path(path).stem, dim=s["dim"], positions=s["positions"], velocities=s["velocities"],
        masses=s["masses"], internal_energies=s["internal_energies"], box_lo=s["box_lo"],
        box_hi=s["box_hi"], periodic=s["periodic"], gamma=params["hydro.gamma"],
        smoothing_lengths=s.get("smoothing_lengths"), time=float(s.get("time", 0.0)),
    )


#: the sections of a snapshot's recorded parameters (/Parameters) that a restart from it takes over
RESTART_SECTIONS = ("scheme", "hydro", "viscosity", "conduction")


def recorded_params(path) -> dict:
    """The parameters a vesph snapshot recorded in /Parameters, {dotted: value} ({} for files
    without them, such as GADGET/SWIFT initial conditions)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            g = f.get("Parameters")
            attrs = dict(g.attrs) if isinstance(g, h5py.Group) else {}
    except OSError as e:
        raise InputError(f"{path}: not an HDF5 file ({e})") from None
    out = {}
    for k, v in attrs.items():
        if isinstance(v, (bytes, np.bytes_)):
            v = v.decode("utf-8", "replace")
        elif isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, np.ndarray):
            continue                      # not one of the scalars write_snapshot records
        out[str(k)] = None if v == "null" else v
    return out


def restart_params(params: Params) -> Params:
    """With initial_conditions.file a vesph snapshot, `params` with the snapshot's recorded physics
    (scheme.*, hydro.*, viscosity.*) taken over; a key set explicitly (params.origin) to another
    value is an InputError naming the key, where it was set and both values."""
    from .params import SCHEMA, SCHEME_KEYS, load_params

    path = params["initial_conditions.file"]
    if not path:
        return params
    if not Path(path).is_file():
        raise InputError(f"initial_conditions.file {path}: no such file")
    rec = {k: v for k, v in recorded_params(path).items() if k.partition(".")[0] in RESTART_SECTIONS}
    scheme = rec.get("scheme.name")
    if scheme not in SCHEME_KEYS:
        return params                     # no recorded run (plain initial conditions)

    def known(k):
        sec, _, key = k.partition(".")
        return key in SCHEMA[sec] or (sec == "scheme" and key in SCHEME_KEYS[scheme])

    rec = {k: v for k, v in rec.items() if known(k)}
    for k, where in params.origin.items():
        if k.partition(".")[0] not in RESTART_SECTIONS:
            continue
        if k == "hydro.kernel" and params[k] == "auto":
            continue                      # the scheme's default kernel: the snapshot's is taken
        if k not in rec and not k.startswith("scheme."):
            continue                      # not recorded: nothing to conflict with
        mine, theirs = params[k], rec.get(k, "(no such key in its scheme)")
        if mine != theirs:
            raise InputError(f"{where}: {k} = {mine!r} conflicts with initial_conditions.file {path}, "
                             f"a snapshot of a run with {k} = {theirs!r} (leave {k} out to take the snapshot's)")
    values = {k: v for k, v in params.as_flat_dict().items() if not k.startswith("scheme.")}
    values.update(rec)
    merged = load_params(text=Params(values).to_yaml())
    return Params(merged.as_flat_dict(), params.origin)


def snapshot_index_after(t: float, t_end: float, n_out: int) -> int:
    """The first snapshot k of the schedule t_end k / n_out (k = 1 .. n_out) later than `t`;
    n_out + 1 when there is none."""
    for k in range(1, n_out + 1):
        if t_end * k / n_out > t:
            return k
    return n_out + 1


def build_problem(params: Params) -> Problem:
    """The problem named in the parameters, or the initial-conditions file."""
    if params["initial_conditions.file"]:
        return problem_from_snapshot(params["initial_conditions.file"], params)
    name = params["problem.name"]
    if not name:
        raise ValueError("no problem.name and no initial_conditions.file: nothing to run")
    return problems.make(name, params["problem.dim"], params["problem.resolution"], params["hydro.gamma"],
                         **(problems.options_of(name, params) if name in problems.SPECS else {}))


class StepLog:
    """The per-step CSV log: conserved totals, the relative energy drift, and the
    smoothing-length and scheme-solver iterations with the solver residual."""

    COLUMNS = ("step", "time", "dt", "h_iterations", "solver_iterations", "solver_residual",
               "kinetic", "internal", "potential", "energy", "energy_drift", "momentum_x", "momentum_y", "momentum_z")

    def __init__(self, path: Path, e0: float, resume_step: Optional[int] = None, enabled: bool = True):
        self.path, self.e0, self.enabled = path, e0, enabled
        if not enabled:
            return
        header = ",".join(self.COLUMNS) + "\n"
        if resume_step is not None and path.exists():
            # drop the rows of steps taken after the checkpoint we resume from (and a row cut short)
            lines = path.read_text().splitlines(keepends=True)
            kept = [header] + [l for l in lines[1:] if l.endswith("\n") and l.count(",") == len(self.COLUMNS) - 1
                               and l.split(",", 1)[0].isdigit() and int(l.split(",", 1)[0]) <= resume_step]
            write_text(path, "".join(kept))
        else:
            write_text(path, header)

    def append(self, rows: dict) -> None:
        if not self.enabled:
            return
        n = len(rows["step"])
        if n == 0:
            return
        rows = dict(rows)
        rows["energy_drift"] = [(e - self.e0) / abs(self.e0) for e in rows["energy"]]
        append_text(self.path, "".join(",".join(repr(rows[c][k]) if c in rows else "0" for c in self.COLUMNS) + "\n"
                                       for k in range(n)))


@dataclass
class RunResult:
    problem: Problem
    out_dir: Path
    arrays: dict
    time: float
    steps: int
    wall_seconds: float
    snapshots: list = field(default_factory=list)
    l1: Optional[dict] = None
    totals: Optional[dict] = None
    energy_drift: float = 0.0
    #: the parameters the run ran under (on resume: the checkpoint's, with the changes allowed)
    params: Optional[Params] = None


class RunInterrupted(Exception):
    """SIGINT or SIGTERM stopped the run after a checkpoint was written."""

    def __init__(self, signame: str, checkpoint: Path, time: float, out: Path):
        super().__init__(f"{signame} at t = {time:g}: checkpoint written to {checkpoint}; "
                         f"continue with --resume {out}")
        self.checkpoint = checkpoint
        self.signame = signame    # the CLI exits 130 for SIGINT, 143 for SIGTERM


#: the run loop's engine calls last about this long (at least one step each; see `next_pace`), and
#: steps.csv is appended after each, so a step log and a progress line are never more than about
#: PROGRESS_SECONDS old (unless one step alone takes longer)
CHUNK_SECONDS = 4.0
#: and take at most this many steps
MAX_CHUNK = 64
#: the longest wall time between two progress lines (not on a terminal, where it is 0.5 s)
PROGRESS_SECONDS = 10.0


def next_pace(pace: int, took: float, done: int, seconds: float = CHUNK_SECONDS, cap: int = MAX_CHUNK) -> int:
    """The steps of the next engine call, from the last one's: `pace` steps asked, `done` taken in
    `took` seconds. Grows by 4 at most per call (from 1, so a first slow step is seen at once), and
    is at most as many steps as take `seconds` at the last call's time per step; at least 1, at most
    `cap`. Under MPI the ranks then agree on the smallest (their measurements differ)."""
    if done <= 0:
        return max(1, min(pace, cap))
    per_step = max(took, 1e-9) / done
    return int(max(1, min(cap, pace * 4, seconds / per_step)))


class Progress:
    """One status line: simulated time, step, dt, steps per second and time left; on a terminal
    redrawn at most every 0.5 s, elsewhere a line at least every PROGRESS_SECONDS (the run loop
    calls it after every engine call, which lasts at most about CHUNK_SECONDS)."""

    def __init__(self, t_end: float, quiet: bool):
        self.t_end, self.quiet = t_end, quiet
        self.tty = sys.stderr.isatty()
        self.start = wallclock.perf_counter()
        self.t0 = None
        self.steps0 = None
        self.last = 0.0

    def update(self, engine, final: bool = False):
        if self.quiet:
            return
        now = wallclock.perf_counter()
        if self.t0 is None:
            # the first call only sets the baseline: a line now could show no rate ("0.0 steps/s")
            self.t0, self.steps0, self.start, self.last = engine.time, engine.steps, now, now
            if not final:
                return
        if not final and now - self.last < (0.5 if self.tty else PROGRESS_SECONDS - CHUNK_SECONDS):
            return
        self.last = now
        wall = max(now - self.start, 1e-9)
        width = 24
        done = (engine.time - self.t0) / max(self.t_end - self.t0, 1e-300)
        bar = "#" * int(width * min(done, 1.0))
        line = f"[{bar:<{width}}] t = {engine.time:.4g}/{self.t_end:g}  step {engine.steps}  dt = {engine.next_dt:.2e}"
        if engine.steps > self.steps0:
            line += f"  {(engine.steps - self.steps0) / wall:.1f} steps/s"
            if not final and done > 0:
                line += f"  left {wall * (1 - done) / done:.0f} s"
        print(("\r" + line) if self.tty else line, end="" if self.tty and not final else "\n",
              file=sys.stderr, flush=True)
        self.open_line = self.tty and not final

    def clear(self):
        """Ends a tty status line, so that other output starts on a line of its own."""
        if getattr(self, "open_line", False):
            print(file=sys.stderr, flush=True)
            self.open_line = False


def print_log_lines(rows: dict, every: int, e0: float, progress: Optional[Progress] = None) -> None:
    """output.log_every: one line on stdout for each step of `rows` (a drained step log) that is a
    multiple of `every`."""
    if not every:
        return
    for k, step in enumerate(rows.get("step", ())):
        if step % every:
            continue
        if progress is not None:
            progress.clear()
        drift = (rows["energy"][k] - e0) / abs(e0) if e0 else float("nan")
        print(f"step {step}  t = {rows['time'][k]:.6g}  dt = {rows['dt'][k]:.3e}  E = {rows['energy'][k]:.10g}  "
              f"drift {drift:+.3e}  h iterations {rows['h_iterations'][k]}  solver iterations "
              f"{rows['solver_iterations'][k]} (residual {rows['solver_residual'][k]:.2e})", flush=True)


# ------------------------------------------------------------------ output directories

#: the files a run writes into its output directory besides snapshots, checkpoints and its figure
RUN_FILES = ("parameters_used.yml", "steps.csv", "errors.json")


def _earlier_run_name(out: Path) -> Optional[str]:
    """The problem of the run whose parameters_used.yml is in `out` (its figure is NAME.png)."""
    import yaml

    try:
        d = yaml.safe_load((out / "parameters_used.yml").read_text(encoding="utf-8")) or {}
        name = (d.get("problem") or {}).get("name")
        ic = (d.get("initial_conditions") or {}).get("file")
    except Exception:  # noqa: BLE001 - a damaged file only loses the figure's name
        return None
    return str(name) if name else (Path(str(ic)).stem if ic else None)


def earlier_outputs(out) -> list:
    """The files of an earlier run in `out`: snapshots (with their rank files and plots), checkpoints,
    parameters_used.yml, steps.csv, errors.json and the run's figure; [] when there are none."""
    out = Path(out)
    if not out.is_dir():
        return []
    found = [out / n for n in RUN_FILES if (out / n).is_file()]
    found += sorted(out.glob("snapshot_*")) + sorted(out.glob(".snapshot_*.tmp"))
    ck = out / "checkpoints"
    if ck.is_dir():
        found += sorted(ck.glob("checkpoint_*")) + sorted(ck.glob(".checkpoint_*.tmp"))
    if found:
        name = _earlier_run_name(out)
        if name and (out / f"{name}.png").is_file():
            found.append(out / f"{name}.png")
        found += sorted(out.glob("movie_*.gif"))
    return [p for p in found if p.is_file()]


def _describe(out: Path, files: list) -> str:
    name = _earlier_run_name(out)
    snaps = sum(1 for p in files if p.suffix == ".hdf5" and p.name.startswith("snapshot_") and p.stem.count(".") == 0)
    cks = sum(1 for p in files if p.parent.name == "checkpoints" and p.stem.count(".") == 0
              and p.name.startswith("checkpoint_"))
    what = [f"{snaps} snapshot{'s' * (snaps != 1)}"] + ([f"{cks} checkpoint{'s' * (cks != 1)}"] if cks else [])
    return (f"{name}: " if name else "") + ", ".join(what)


def claim_output_dir(out, overwrite: bool) -> dict:
    """Checks `out` before a run: an InputError if it holds an earlier run's output and not
    `overwrite`, an OutputError if it cannot be written. Returns the earlier files to remove
    (with their identities) once the new run has started; see :func:`remove_earlier_outputs`."""
    from .atomic import check_writable

    out = Path(out)
    found = earlier_outputs(out)
    if found and not overwrite:
        raise InputError(f"output directory {out} holds an earlier run's output ({_describe(out, found)}); "
                         f"give --overwrite to replace it, another --out, or --resume {out} to continue it")
    check_writable(out)
    return {p: _identity(p) for p in found}


def _identity(p: Path):
    try:
        st = p.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def remove_earlier_outputs(earlier: dict) -> None:
    """Removes the earlier run's files that the new run has not rewritten since."""
    from .errors import OutputError

    for p, ident in earlier.items():
        if ident is not None and _identity(p) == ident:
            try:
                p.unlink()
            except FileNotFoundError:
                pass
            except OSError as e:
                raise OutputError(f"cannot remove {p} of the earlier run: {e.strerror or e}") from None


# ------------------------------------------------------------------ resuming

#: the solvers' tolerances and iteration limits: a resumed run may change them (they decide whether
#: and how closely the iterations converge, not what the equations are), so that a run stopped by
#: a solver that did not converge can go on with other limits
RESUME_SOLVER_KEYS = ("scheme.max_iterations", "scheme.max_sweeps", "scheme.tolerance", "hydro.h_max_iterations")
#: what a resumed run may change: where and how often it writes, how far and on how many threads it
#: runs, and the solvers' limits
RESUME_CHANGEABLE = ("output.*", "time.end", "time.max_steps", "run.threads", *RESUME_SOLVER_KEYS)


def changeable_on_resume(key: str) -> bool:
    return key.startswith("output.") or key in RESUME_CHANGEABLE


def check_resume_params(old: Params, new: Params, where: str) -> None:
    """InputError naming the first key, other than those of RESUME_CHANGEABLE, whose value in `new`
    differs from the checkpoint's `old`: the physics of a run cannot change part-way."""
    a, b = old.as_flat_dict(), new.as_flat_dict()
    for k in list(a) + [k for k in b if k not in a]:
        if changeable_on_resume(k) or a.get(k, "(unset)") == b.get(k, "(unset)"):
            continue
        set_at = new.origin.get(k)
        raise InputError(f"{where}: {k} cannot change on resume{f' ({set_at})' if set_at else ''}: the run has "
                         f"{a.get(k, '(unset)')!r}, now {b.get(k, '(unset)')!r}; only "
                         f"{', '.join(RESUME_CHANGEABLE)} can")
    if b["time.end"] <= 0:
        raise InputError(f"{where}: time.end must be positive")


def merge_resume_params(old: Params, new: Params, explicit, where: str) -> Params:
    """The checkpoint's parameters `old` with the keys in `explicit` taken from `new` (the parameters
    as given now); a change other than those of RESUME_CHANGEABLE is an InputError. A later
    time.end without a new output.snapshots keeps the spacing of the snapshots."""
    values = old.as_flat_dict()
    explicit = [k for k in explicit if k in new]
    for k in explicit:
        values[k] = new[k]
    if "time.end" in explicit and "output.snapshots" not in explicit and new["time.end"] != old["time.end"]:
        spacing = old["time.end"] / old["output.snapshots"]
        values["output.snapshots"] = max(1, int(round(new["time.end"] / spacing)))
    merged = Params(values, {**old.origin, **{k: new.origin.get(k, where) for k in explicit}})
    check_resume_params(old, merged, where)
    return merged


def resume_state(out, params: Optional[Params] = None):
    """(params, problem, engine, next snapshot, e0) from a checkpoint: `out` is a run's output
    directory (its newest readable checkpoint), a checkpoint file, or what
    :func:`vesph.checkpoint.find_checkpoint` returned. With `params` (the checkpoint's with only
    RESUME_CHANGEABLE keys changed) the run goes on under those."""
    from .checkpoint import find_checkpoint
    from .params import load_params

    ck = out if isinstance(out, dict) else find_checkpoint(out)
    old = load_params(text=ck["params_yaml"])
    if params is None:
        params = old
    else:
        check_resume_params(old, params, f"--resume {ck['path']}")
    st = ck["state"]
    # the extensive U = m u; checkpoints before the field was renamed call it "energy"
    thermal = st["thermal_energy"] if "thermal_energy" in st else st["energy"]
    exact = None
    if ck["problem"] in problems.GENERATORS and params["problem.name"] == ck["problem"]:
        exact = build_problem(params).exact
    problem = Problem(name=ck["problem"], dim=ck["dim"], positions=st["position"], velocities=st["velocity"],
                      masses=st["mass"], internal_energies=thermal / st["mass"], box_lo=ck["box_lo"],
                      box_hi=ck["box_hi"], periodic=ck["periodic"], gamma=params["hydro.gamma"],
                      smoothing_lengths=st["h"], exact=exact)
    engine = make_engine(problem, params, check_positions=False)
    engine.load_state(st)
    first = ck["next_snapshot"]
    if (params["time.end"], params["output.snapshots"]) != (old["time.end"], old["output.snapshots"]):
        if params["time.end"] < engine.time:
            raise InputError(f"--resume {ck['path']}: time.end = {params['time.end']:g} is before the "
                             f"checkpoint's t = {engine.time:g}")
        first = snapshot_index_after(engine.time, params["time.end"], params["output.snapshots"])
    return params, problem, engine, first, ck["e0"]


def failed_step(error: Exception, out: Path, engine, params: Params, **checkpoint):
    """Raises `error` again (its class) after writing a checkpoint of the engine's state, that of the
    last good step: the message (one line) adds where the checkpoint is and how to resume from it
    with other solver limits (RESUME_SOLVER_KEYS that the scheme has). The checkpoint's path is the
    error's `checkpoint` (None when it could not be written; the message then says why)."""
    from .checkpoint import write_checkpoint
    from .errors import OutputError

    what = " ".join(str(error).split())
    keys = [k for k in RESUME_SOLVER_KEYS if k in params.as_flat_dict()]
    try:
        path = write_checkpoint(out, engine, distributed=params["output.distributed"], **checkpoint)
    except OutputError as oe:
        path, message = None, f"{what}; the last good state (step {engine.steps}, t = {engine.time:g}) " \
                              f"could not be checkpointed: {oe}"
    else:
        message = (f"{what}; the last good state (step {engine.steps}, t = {engine.time:g}) is in {path}: "
                   f"continue with vesph run --resume {out}, changing " + " or ".join(f"--set {k}=..." for k in keys)
                   + " (each may change on resume)")
    try:
        again = type(error)(message)
    except Exception:  # noqa: BLE001 - an exception class that takes other arguments keeps its own message
        raise error from None
    again.checkpoint = path
    raise again from error


def run(params: Optional[Params], problem: Optional[Problem] = None, out_dir=None, quiet: bool = False,
        plot: Optional[bool] = None, resume=None, overwrite: bool = False) -> RunResult:
    """Runs to time.end, writing snapshots; returns the final state and errors.

    Everything is validated (the engine is built, the output directory written to)
    before anything is written. An output directory that holds an earlier run's
    output is refused (InputError) unless `overwrite`; its files are removed only
    once the new run has started (snapshot 0 written). With initial_conditions.file
    a vesph snapshot, the run starts at its time with its physics (restart_params).

    With `resume` (a run's output directory, a checkpoint file, or what
    :func:`vesph.checkpoint.find_checkpoint` returned), continues from that
    checkpoint; the snapshots then equal those of a run never stopped. `params`,
    if given, may differ from the checkpoint's only in RESUME_CHANGEABLE keys;
    the output goes to `out_dir`, by default the checkpoint's run directory.
    Reaching time.max_steps writes a checkpoint and raises MaxStepsReached. A step that fails
    (vesph.errors.RunFailed: a solver that does not converge, a non-physical state) leaves the
    engine at the last good step; a checkpoint of it is written and the error raised again, naming
    it and the solver limits a resume may change (`failed_step`). Snapshots and steps.csv up to
    that step stay.
    """
    from .atomic import check_writable
    from .checkpoint import find_checkpoint, write_checkpoint

    earlier, moved = {}, False
    if resume is not None:
        ck = resume if isinstance(resume, dict) else find_checkpoint(resume)
        run_dir = Path(ck["run_dir"])
        out = Path(out_dir) if out_dir is not None else run_dir
        moved = out.resolve() != run_dir.resolve()
        earlier = claim_output_dir(out, overwrite) if moved else {}
        check_writable(out)
        params, problem, engine, first, e0 = resume_state(ck, params)
        if params["output.dir"] != str(out):
            params = Params(dict(params.as_flat_dict(), **{"output.dir": str(out)}), params.origin)
    else:
        out = Path(out_dir or params["output.dir"])
        earlier = claim_output_dir(out, overwrite)
        if problem is None:
            params = restart_params(params)
            problem = build_problem(params)
        engine = make_engine(problem, params)
        e0 = engine.totals()["energy"]
        first = snapshot_index_after(engine.time, params["time.end"], params["output.snapshots"])
        if engine.time > 0 and first > params["output.snapshots"]:
            raise InputError(f"initial_conditions.file {params['initial_conditions.file']} is at t = {engine.time:g}, "
                             f"not before time.end = {params['time.end']:g}: set a later time.end")
    flat = params.as_flat_dict()
    flat["hydro.kernel"] = engine.kernel
    params_yaml = params.to_yaml()

    def snapshot(k):
        return write_engine_snapshot(snapshot_path(out, k), engine, problem, params, flat)

    t_end = params["time.end"]
    n_out = params["output.snapshots"]
    every = params["output.checkpoint_every"]
    minutes = params["output.checkpoint_minutes"]
    root = _engine_module().is_root(engine)
    # the run has started (engine built, snapshot 0 written): only now the earlier run's files go
    written = [] if resume is not None else [snapshot(first - 1)]
    if root:
        remove_earlier_outputs(earlier)
        write_text(out / "parameters_used.yml", params.to_yaml())
        if resume is not None and moved and (run_dir / "steps.csv").is_file():
            write_text(out / "steps.csv", (run_dir / "steps.csv").read_text())
    log = StepLog(out / "steps.csv", e0, resume_step=engine.steps if resume is not None else None,
                  enabled=root)
    progress = Progress(t_end, quiet or not root)
    start = wallclock.perf_counter()
    last_checkpoint = start
    checkpointed = engine.steps if resume is not None else None
    caught = []
    pace = 1               # steps per engine call (next_pace)

    def on_signal(signum, frame):
        caught.append(signal.Signals(signum).name)

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, on_signal)
    try:
        for k in range(first, n_out + 1):
            target = t_end * k / n_out
            while engine.time < target:
                remaining = params["time.max_steps"] - engine.steps
                if remaining <= 0:
                    path = write_checkpoint(out, engine, params_yaml=params_yaml, next_snapshot=k, e0=e0,
                                            problem=problem, distributed=params["output.distributed"])
                    raise MaxStepsReached(f"time.max_steps = {params['time.max_steps']} reached at t = "
                                          f"{engine.time:g} (time.end = {t_end:g}): checkpoint written to {path}; "
                                          f"continue with --resume {out} --set time.max_steps=N (N > "
                                          f"{params['time.max_steps']})")
                # chunks of steps keep checkpoints, signals, steps.csv and progress responsive
                # (about CHUNK_SECONDS each); the step sequence is the same as one advance_to(target)
                chunk = min(remaining, every - engine.steps % every if every else MAX_CHUNK, pace)
                before, clock = engine.steps, wallclock.perf_counter()
                try:
                    engine.advance_to(target, chunk)
                except RunFailed as e:
                    # the engine is back at its last good step (the failed one undone): keep it
                    failed_step(e, out, engine, params, params_yaml=params_yaml, next_snapshot=k, e0=e0,
                                problem=problem)
                finally:
                    rows = engine.drain_log()
                    log.append(rows)
                    if root:
                        print_log_lines(rows, params["output.log_every"], e0, progress)
                pace = next_pace(pace, wallclock.perf_counter() - clock, engine.steps - before)
                if getattr(engine, "ranks", 1) > 1:
                    # every rank is at the same step: they agree on the next call's length
                    pace = int(engine.gather_words(np.array([float(pace)])).min())
                progress.update(engine)
                reached = engine.time >= target
                if reached:
                    written.append(snapshot(k))
                due = (every and engine.steps % every == 0) or \
                      (minutes and wallclock.perf_counter() - last_checkpoint >= 60.0 * minutes)
                if hasattr(engine, "anywhere"):
                    # the ranks agree, so that all of them write and stop together
                    due = engine.anywhere(bool(due))
                    if engine.anywhere(bool(caught)) and not caught:
                        caught.append("SIGTERM")
                if caught or due:
                    path = write_checkpoint(out, engine, params_yaml=params_yaml,
                                            next_snapshot=k + 1 if reached else k, e0=e0, problem=problem,
                                            distributed=params["output.distributed"])
                    last_checkpoint = wallclock.perf_counter()
                    checkpointed = engine.steps
                    if caught:
                        raise RunInterrupted(caught[0], path, engine.time, out)
        if (every or minutes) and checkpointed != engine.steps:
            # a checkpoint at the end, so that the run can be extended (--resume with a later time.end)
            write_checkpoint(out, engine, params_yaml=params_yaml, next_snapshot=n_out + 1, e0=e0,
                             problem=problem, distributed=params["output.distributed"])
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)
    progress.update(engine, final=True)
    wall = wallclock.perf_counter() - start
    arrays = engine.arrays()
    totals = engine.totals()
    result = RunResult(problem=problem, out_dir=out, arrays=arrays, time=engine.time, steps=engine.steps,
                       wall_seconds=wall, snapshots=written, totals=totals,
                       energy_drift=(totals["energy"] - e0) / abs(e0), params=params)
    want_plot = params["output.plot"] if plot is None else plot
    if problem.exact is not None and root:
        from .problems.tube_metrics import seam_time, seam_warning

        f = tube_fields(arrays)
        result.l1 = profile_l1(f["x"], f, problem.exact(f["x"], engine.time), problem.window)
        seam = seam_warning(problem, engine.time)
        if seam:
            warnings.warn(seam, stacklevel=2)
        ts = seam_time(problem)
        write_text(out / "errors.json", json.dumps({"time": engine.time, "scheme": engine.scheme,
                                                     "dim": problem.dim, "l1": result.l1,
                                                     "seam_time": ts if ts < float("inf") else None,
                                                     "reference_valid": seam is None}, indent=2))
        if want_plot:
            from .plot import shock_tube

            note = f" (waves from x = ±{float(problem.box_hi[0]):g} in the window since t = {ts:.3g})" if seam else ""
            shock_tube({engine.scheme: arrays}, problem.exact, engine.time, out / f"{problem.name}.png",
                       title=f"{problem.name}, {problem.dim}-D, {engine.scheme}, t = {engine.time:g}{note}",
                       dim=problem.dim, window=problem.window)
    elif root and want_plot and written:
        # no exact profile: the final snapshot as `vesph plot` draws it (1-D profile, 2-D map, 3-D slice
        # and projection of the density)
        from .plot import plot_snapshot

        plot_snapshot(written[-1], field="rho", out=out / f"{problem.name}.png", resolution=200)
    return result
