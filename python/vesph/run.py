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
from .params import Params, capped_threads
from .problems.base import Problem
from .snapshot import read_snapshot, snapshot_path, write_distributed_snapshot, write_snapshot


def _engine_module():
    from . import parallel

    return parallel


def kernel_for(params: Params) -> str:
    """hydro.kernel, with 'auto' resolved: Wendland C2 for the volume scheme, else cubic."""
    k = params["hydro.kernel"]
    if k == "auto":
        return "wendland-c2" if params["scheme.name"] == "volume" else "cubic"
    return k


def engine_options(params: Params, dim: int) -> dict:
    """The engine's keyword arguments from the parameters."""
    balsara = params["viscosity.balsara"]
    scheme_options = {k: v for k, v in params.section("scheme").items() if k != "name"}
    return dict(
        scheme_options=scheme_options,
        eos=params["hydro.eos"],
        p_inf=params["hydro.p_inf"],
        scheme=params["scheme.name"],
        kernel=kernel_for(params),
        gamma=params["hydro.gamma"],
        eta=params["hydro.eta"],
        h_tolerance=params["hydro.h_tolerance"],
        h_max_iterations=params["hydro.h_max_iterations"],
        visc_alpha=params["viscosity.alpha"],
        visc_beta=params["viscosity.beta"],
        balsara=(dim > 1) if balsara == "auto" else balsara == "on",
        cfl=params["time.cfl"],
        dt_max=params["time.dt_max"],
        individual_steps=params["time.individual_steps"],
        limiter=params["time.limiter"],
        threads=capped_threads(params["run.threads"]),
    )


def _as_array(name: str, a, dtype=np.float64) -> np.ndarray:
    try:
        return np.ascontiguousarray(a, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} cannot be read as an array of numbers: {e}") from None


def make_engine(problem: Problem, params: Params):
    """Builds the engine for `problem`; raises ValueError naming any bad input."""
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
    h = None if problem.smoothing_lengths is None else _as_array("smoothing lengths", problem.smoothing_lengths)
    return _engine_module().Engine(
        d, pos, vel,
        _as_array("masses", problem.masses).reshape(-1),
        _as_array("internal energies", problem.internal_energies).reshape(-1),
        [float(v) for v in problem.box_lo], [float(v) for v in problem.box_hi],
        [bool(v) for v in problem.periodic],
        h=h, **engine_options(params, d),
    )


def root_of(engine) -> bool:
    """Whether this process writes the run's files (rank 0 of an MPI run, or the only process)."""
    return getattr(engine, "rank", 0) == 0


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
        from ._engine import Engine as LocalEngine

        return write_distributed_snapshot(path, engine, dict(LocalEngine.arrays(engine)), **common)
    arrays = engine.arrays()  # every rank takes part in gathering; rank 0 writes
    if getattr(engine, "rank", 0) != 0:
        return Path(path)
    return write_snapshot(path, arrays, **common)


def problem_from_snapshot(path, params: Params) -> Problem:
    """Initial conditions from an HDF5 file in the SWIFT/GADGET layout."""
    try:
        s = read_snapshot(path)
    except (OSError, KeyError) as e:
        raise ValueError(f"initial_conditions.file {path}: cannot read it as a SWIFT/GADGET snapshot ({e})") from None
    for need in ("positions", "velocities", "masses", "internal_energies"):
        if need not in s:
            raise ValueError(f"initial_conditions.file {path}: PartType0 lacks {need}")
    return Problem(
        name=Path(path).stem, dim=s["dim"], positions=s["positions"], velocities=s["velocities"],
        masses=s["masses"], internal_energies=s["internal_energies"], box_lo=s["box_lo"],
        box_hi=s["box_hi"], periodic=s["periodic"], gamma=params["hydro.gamma"],
        smoothing_lengths=s.get("smoothing_lengths"),
    )


def build_problem(params: Params) -> Problem:
    """The problem named in the parameters, or the initial-conditions file."""
    if params["initial_conditions.file"]:
        return problem_from_snapshot(params["initial_conditions.file"], params)
    name = params["problem.name"]
    if not name:
        raise ValueError("no problem.name and no initial_conditions.file: nothing to run")
    return problems.make(name, params["problem.dim"], params["problem.resolution"], params["hydro.gamma"])


class StepLog:
    """The per-step CSV log: conserved totals, the relative energy drift, and the
    smoothing-length and scheme-solver iterations with the solver residual."""

    COLUMNS = ("step", "time", "dt", "h_iterations", "solver_iterations", "solver_residual",
               "kinetic", "internal", "energy", "energy_drift", "momentum_x", "momentum_y", "momentum_z")

    def __init__(self, path: Path, e0: float, resume_step: Optional[int] = None, enabled: bool = True):
        self.path, self.e0, self.enabled = path, e0, enabled
        if not enabled:
            return
        if resume_step is not None and path.exists():
            # drop the rows of steps taken after the checkpoint we resume from
            lines = path.read_text().splitlines(keepends=True)
            kept = lines[:1] + [l for l in lines[1:] if int(l.split(",", 1)[0]) <= resume_step]
            path.write_text("".join(kept))
        else:
            path.write_text(",".join(self.COLUMNS) + "\n")

    def append(self, rows: dict) -> None:
        if not self.enabled:
            return
        n = len(rows["step"])
        if n == 0:
            return
        rows = dict(rows)
        rows["energy_drift"] = [(e - self.e0) / abs(self.e0) for e in rows["energy"]]
        with open(self.path, "a") as f:
            for k in range(n):
                f.write(",".join(repr(rows[c][k]) if c in rows else "0" for c in self.COLUMNS) + "\n")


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


class RunInterrupted(Exception):
    """SIGINT or SIGTERM stopped the run after a checkpoint was written."""

    def __init__(self, signame: str, checkpoint: Path, time: float, out: Path):
        super().__init__(f"{signame} at t = {time:g}: checkpoint written to {checkpoint}; "
                         f"continue with --resume {out}")
        self.checkpoint = checkpoint
        self.signame = signame    # the CLI exits 130 for SIGINT, 143 for SIGTERM


class Progress:
    """One status line: simulated time, step, dt, steps per second and time left."""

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
        if not final and now - self.last < (0.5 if self.tty else 30.0):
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

def resume_state(out):
    """(params, problem, engine, next snapshot, e0) from the newest checkpoint under `out`."""
    from .checkpoint import latest_checkpoint, read_checkpoint
    from .params import load_params

    ck = read_checkpoint(latest_checkpoint(out))
    params = load_params(text=ck["params_yaml"])
    st = ck["state"]
    exact = None
    if ck["problem"] in problems.GENERATORS and params["problem.name"] == ck["problem"]:
        exact = build_problem(params).exact
    problem = Problem(name=ck["problem"], dim=ck["dim"], positions=st["position"], velocities=st["velocity"],
                      masses=st["mass"], internal_energies=st["energy"] / st["mass"], box_lo=ck["box_lo"],
                      box_hi=ck["box_hi"], periodic=ck["periodic"], gamma=params["hydro.gamma"],
                      smoothing_lengths=st["h"], exact=exact)
    engine = make_engine(problem, params)
    engine.load_state(st)
    return params, problem, engine, ck["next_snapshot"], ck["e0"]


def run(params: Optional[Params], problem: Optional[Problem] = None, out_dir=None, quiet: bool = False,
        plot: Optional[bool] = None, resume=None) -> RunResult:
    """Runs to time.end, writing snapshots; returns the final state and errors.

    Everything is validated (the engine is built) before anything is written.
    With `resume` (a run's output directory), continues from its newest
    checkpoint; the snapshots then equal those of a run never stopped.
    """
    from .checkpoint import write_checkpoint

    if resume is not None:
        params, problem, engine, first, e0 = resume_state(resume)
        out = Path(resume)
    else:
        problem = problem or build_problem(params)
        engine = make_engine(problem, params)
        out = Path(out_dir or params["output.dir"])
        if root_of(engine):
            out.mkdir(parents=True, exist_ok=True)
            for stale in list(out.glob("snapshot_*.hdf5")) + list((out / "checkpoints").glob("checkpoint_*.hdf5")):
                stale.unlink()
            (out / "parameters_used.yml").write_text(params.to_yaml())
        first, e0 = 1, engine.totals()["energy"]
    flat = params.as_flat_dict()
    flat["hydro.kernel"] = engine.kernel
    params_yaml = params.to_yaml()

    def snapshot(k):
        return write_engine_snapshot(snapshot_path(out, k), engine, problem, params, flat)

    t_end = params["time.end"]
    n_out = params["output.snapshots"]
    every = params["output.checkpoint_every"]
    minutes = params["output.checkpoint_minutes"]
    root = root_of(engine)
    log = StepLog(out / "steps.csv", e0, resume_step=engine.steps if resume is not None else None,
                  enabled=root)
    progress = Progress(t_end, quiet or not root)
    start = wallclock.perf_counter()
    last_checkpoint = start
    caught = []

    def on_signal(signum, frame):
        caught.append(signal.Signals(signum).name)

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, on_signal)
    written = [] if resume is not None else [snapshot(0)]
    try:
        for k in range(first, n_out + 1):
            target = t_end * k / n_out
            while engine.time < target:
                remaining = params["time.max_steps"] - engine.steps
                if remaining <= 0:
                    raise RuntimeError(f"time.max_steps = {params['time.max_steps']} reached at t = {engine.time:g}")
                # chunks of steps keep checkpoints, signals and progress responsive; the
                # step sequence is the same as one advance_to(target)
                chunk = min(remaining, every - engine.steps % every if every else 64, 64)
                try:
                    engine.advance_to(target, chunk)
                finally:
                    rows = engine.drain_log()
                    log.append(rows)
                    if root:
                        print_log_lines(rows, params["output.log_every"], e0, progress)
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
                    if caught:
                        raise RunInterrupted(caught[0], path, engine.time, out)
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)
    progress.update(engine, final=True)
    wall = wallclock.perf_counter() - start
    arrays = engine.arrays()
    totals = engine.totals()
    result = RunResult(problem=problem, out_dir=out, arrays=arrays, time=engine.time, steps=engine.steps,
                       wall_seconds=wall, snapshots=written, totals=totals,
                       energy_drift=(totals["energy"] - e0) / abs(e0))
    want_plot = params["output.plot"] if plot is None else plot
    if problem.exact is not None and root:
        from .problems.tube_metrics import seam_time, seam_warning

        f = tube_fields(arrays)
        result.l1 = profile_l1(f["x"], f, problem.exact(f["x"], engine.time), problem.window)
        seam = seam_warning(problem, engine.time)
        if seam:
            warnings.warn(seam, stacklevel=2)
        ts = seam_time(problem)
        (out / "errors.json").write_text(json.dumps({"time": engine.time, "scheme": engine.scheme,
                                                     "dim": problem.dim, "l1": result.l1,
                                                     "seam_time": ts if ts < float("inf") else None,
                                                     "reference_valid": seam is None}, indent=2))
        if want_plot:
            from .plot import shock_tube

            note = f" (waves from x = ±1 in the window since t = {ts:.3g})" if seam else ""
            shock_tube({engine.scheme: arrays}, problem.exact, engine.time, out / f"{problem.name}.png",
                       title=f"{problem.name}, {problem.dim}-D, {engine.scheme}, t = {engine.time:g}{note}",
                       dim=problem.dim, window=problem.window)
    elif root and want_plot and written:
        # no exact profile: the final snapshot as `vesph plot` draws it (1-D profile, 2-D map, 3-D slice
        # and projection of the density)
        from .plot import plot_snapshot

        plot_snapshot(written[-1], field="rho", out=out / f"{problem.name}.png", resolution=200)
    return result
