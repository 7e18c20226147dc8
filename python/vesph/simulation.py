"""The Python API: a simulation built from numpy arrays or from a parameter file.

    import numpy as np, vesph

    x = (np.arange(400) + 0.5) / 200 - 1.0                  # 400 particles in [-1, 1)
    rho = np.where(x < 0, 1.0, 0.125)
    sim = vesph.Simulation(x[:, None], np.zeros((400, 1)), rho * 0.005,
                           np.where(x < 0, 2.5, 2.0), (-1.0, 1.0), gamma=1.4, scheme="ssph")
    sim.run(until=0.1)
    sim.particles.densities, sim.totals["energy"]
    sim.write_snapshot("out/final.hdf5")

The engine (``vesph._engine.Engine``) releases the GIL while it steps, so a
run in a Python thread leaves the interpreter free for other work.
"""

from __future__ import annotations

import difflib
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np

from . import problems
from .params import SCHEMA, SCHEME_KEYS, ParameterError, Params, for_target, load_params
from .problems.base import Problem
from .run import (build_problem, engine_options, make_engine, next_pace, problem_from_snapshot, restart_params,
                  write_engine_snapshot)

__all__ = ["Simulation", "Particles"]

#: keyword shorthands for the keys people change most: Simulation(..., gamma=1.4, scheme="ssph")
SHORTHANDS = {
    "scheme": "scheme.name",
    "gamma": "hydro.gamma",
    "kernel": "hydro.kernel",
    "eta": "hydro.eta",
    "eos": "hydro.eos",
    "p_inf": "hydro.p_inf",
    "cfl": "time.cfl",
    "dt_max": "time.dt_max",
    "individual_steps": "time.individual_steps",
    "max_steps": "time.max_steps",
    "end": "time.end",
    "threads": "run.threads",
    "balsara": "viscosity.balsara",
}


def _dotted(name: str) -> str:
    """A keyword argument's parameter: a shorthand, 'section.key', or 'section_key'."""
    if name in SHORTHANDS:
        return SHORTHANDS[name]
    if "." in name:
        return name
    for sec in sorted(SCHEMA, key=len, reverse=True):
        if name.startswith(sec + "_") and len(name) > len(sec) + 1:
            return f"{sec}.{name[len(sec) + 1:]}"
    known = sorted(SHORTHANDS) + [f"{s}_{k}" for s, ks in SCHEMA.items() for k in ks]
    known += sorted({f"scheme_{k}" for ks in SCHEME_KEYS.values() for k in ks})
    close = difflib.get_close_matches(name, known, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise ParameterError(f"keyword {name}: not a parameter; use a shorthand ({', '.join(SHORTHANDS)}), "
                         f"section_key (e.g. viscosity_alpha) or **{{'section.key': value}}{hint}")


def _yaml_value(v) -> str:
    """A Python value as the YAML text of a --set override."""
    if v is None:
        return "null"
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        return ".nan" if math.isnan(v) else repr(v)
    if isinstance(v, Path):
        v = str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return json.dumps(str(v))   # a JSON string is a YAML double-quoted scalar


def _override_strings(overrides: dict) -> list:
    return [f"{_dotted(k)}={_yaml_value(v)}" for k, v in overrides.items()]


def _params(params, sets: list) -> Params:
    """Params from None (defaults), a Params, a YAML path or a built-in problem name, then `sets`
    ("section.key=value" strings, as for ``vesph run --set``)."""
    sets = list(sets)
    if isinstance(params, Params):
        if not sets:
            return params
        values = params.as_flat_dict()
        if any(o.partition("=")[0].strip() == "scheme.name" for o in sets):
            # another scheme: the old scheme's own keys would be refused
            values = {k: v for k, v in values.items() if not k.startswith("scheme.") or k == "scheme.name"}
        new = load_params(text=Params(values).to_yaml(), overrides=sets)
        # what was set explicitly: the Params' own explicit keys and `sets` (not every key of the text)
        return Params(new.as_flat_dict(), {**params.origin,
                                           **{k: w for k, w in new.origin.items() if w.startswith("--set")}})
    if params is None:
        return for_target(overrides=sets)
    path = Path(params)
    if not path.is_file():
        name = str(params)
        if name in problems.GENERATORS:
            return for_target(problem=name, overrides=sets)
        raise ParameterError(f"parameter file {params} does not exist (and '{params}' is no built-in problem: "
                             f"{', '.join(problems.names())})")
    return for_target(path=path, overrides=sets)


def _box(box, dim: int):
    """(box_lo, box_hi) from a size (number or dim numbers) or a pair (lo, hi)."""
    def vec(v, what):
        a = np.asarray(v, dtype=float).reshape(-1)
        if a.size == 1:
            a = np.repeat(a, dim)
        if a.size != dim or not np.all(np.isfinite(a)):
            raise ValueError(f"{what} must be a finite number or {dim} numbers, got {v!r}")
        return a

    if box is None:
        raise ValueError("the box is required: a size (the box is [0, size)) or a pair (box_lo, box_hi)")
    if isinstance(box, (tuple, list)) and len(box) == 2:
        lo_is_seq = np.ndim(box[0]) > 0 or np.ndim(box[1]) > 0
        if lo_is_seq or dim == 1:
            lo, hi = vec(box[0], "box_lo"), vec(box[1], "box_hi")
            if np.any(hi <= lo):
                raise ValueError(f"box_hi must exceed box_lo on every axis, got {lo} and {hi}")
            return lo, hi
    size = vec(box, "box size")
    if np.any(size <= 0):
        raise ValueError(f"box size must be positive, got {size}")
    return np.zeros(dim), size


def _per_particle(v, n: int, what: str) -> np.ndarray:
    """A length-n array from an array or one number for every particle."""
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{what} must be one number or {n} numbers (one per particle), got shape {a.shape}")
    return a


#: Simulation.run() advances about this many seconds of steps per engine call (at least one step),
#: between which it answers Ctrl-C
CHUNK_SECONDS = 0.05


class _SigintFlag:
    """Within the block, SIGINT sets ``caught`` instead of raising KeyboardInterrupt at an arbitrary
    point; only in the main thread, and only while Python's default SIGINT handler is installed (a
    handler of your own is left alone; KeyboardInterrupt then comes as it would have)."""

    def __init__(self):
        self.caught = False
        self._previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.caught = True

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


class Particles(Mapping):
    """Read-only view of the particle arrays: ``p["densities"]`` or ``p.densities``.

    The engine hands out copies, so "without copying where possible" means: the
    arrays are fetched once per step (the first time they are asked for after
    the step) and every later access up to the next step returns the same
    read-only arrays. Use ``np.array(p.densities)`` for a copy you can change.

    Keys: positions, velocities (N, dim), accelerations, masses,
    internal_energies (specific u), densities, pressures, volumes,
    smoothing_lengths, ids, weights, smoothed_weights, sound_speeds, heating,
    neighbours.
    """

    def __init__(self, arrays: dict):
        for a in arrays.values():
            a.flags.writeable = False
        self._arrays = arrays

    def __getitem__(self, key: str) -> np.ndarray:
        return self._arrays[key]

    def __getattr__(self, key: str) -> np.ndarray:
        try:
            return self.__dict__["_arrays"][key]
        except KeyError:
            raise AttributeError(f"no particle array '{key}' (have: {', '.join(self._arrays)})") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    @property
    def n(self) -> int:
        """The number of particles."""
        return len(self._arrays["masses"])

    def __repr__(self) -> str:
        return f"<Particles: {self.n} particles; {', '.join(self._arrays)}>"


class Simulation:
    """An SPH simulation in 1, 2 or 3 dimensions.

    Parameters
    ----------
    positions, velocities : (N, dim) arrays (a 1-D array is N particles in 1-D)
    masses, internal_energies : length-N arrays (internal energies are specific, u)
    box : the box size (a number or dim numbers; the box is [0, size)), or a pair
        ``(box_lo, box_hi)`` of numbers or dim-vectors. A pair of two numbers
        means (lo, hi) in 1-D and a size in 2-D; write ``([x0, y0], [x1, y1])``
        to give corners in 2-D.
    periodic : bool or one bool per axis
    h : optional initial smoothing lengths (else from the volumes)
    dim : the dimension; inferred from ``positions.shape[1]``
    params : None (defaults), a :class:`vesph.params.Params`, a YAML parameter file
        or a built-in problem's name (for its default parameters)
    **overrides : parameters by shorthand (scheme, gamma, kernel, eta, cfl, ...), by
        ``section_key`` (``viscosity_alpha=0.5``, ``scheme_alpha=0.1``) or dotted
        (``**{"hydro.gamma": 1.4}``)
    """

    def __init__(self, positions, velocities, masses, internal_energies, box=None, periodic=True, h=None,
                 dim=None, params=None, **overrides):
        pos = np.asarray(positions, dtype=float)
        if pos.ndim == 1:
            pos = pos[:, None]
        if pos.ndim != 2 or pos.shape[1] not in (1, 2, 3):
            raise ValueError(f"positions must have shape (N, dim) with dim 1, 2 or 3, got {pos.shape}")
        dim = int(dim or pos.shape[1])
        if pos.shape[1] != dim:
            raise ValueError(f"positions have {pos.shape[1]} columns but dim = {dim}")
        vel = np.asarray(velocities, dtype=float)
        if vel.ndim == 1 and dim == 1:
            vel = vel[:, None]
        lo, hi = _box(box, dim)
        per = np.broadcast_to(np.asarray(periodic, dtype=bool), (dim,)).copy()
        p = _params(params, _override_strings(overrides))
        n = len(pos)
        problem = Problem(name=str(p["problem.name"] or "api"), dim=dim, positions=pos, velocities=vel,
                          masses=_per_particle(masses, n, "masses"),
                          internal_energies=_per_particle(internal_energies, n, "internal_energies"),
                          box_lo=lo, box_hi=hi, periodic=per, gamma=p["hydro.gamma"],
                          smoothing_lengths=None if h is None else _per_particle(h, n, "h"))
        self._setup(problem, p)
        self._from_arrays = True

    @classmethod
    def from_parameters(cls, params, overrides=(), **kw_overrides) -> "Simulation":
        """From a YAML parameter file, a Params or a built-in problem name (``"sod"``).

        ``overrides`` are ``"section.key=value"`` strings as for ``vesph run --set``;
        keyword overrides are as for the constructor. The problem (problem.name or
        initial_conditions.file) comes from the parameters.
        """
        if isinstance(overrides, str):
            overrides = (overrides,)
        p = restart_params(_params(params, list(overrides) + _override_strings(kw_overrides)))
        sim = cls.__new__(cls)
        sim._setup(build_problem(p), p)
        return sim

    @classmethod
    def from_problem(cls, name: str, dim: Optional[int] = None, resolution: Optional[int] = None,
                     **overrides) -> "Simulation":
        """A built-in problem with its default parameters: ``Simulation.from_problem("sod", dim=2)``."""
        if dim is not None:
            overrides["problem.dim"] = dim
        if resolution is not None:
            overrides["problem.resolution"] = resolution
        return cls.from_parameters(name, **overrides)

    @classmethod
    def from_snapshot(cls, path, params=None, **overrides) -> "Simulation":
        """Starts from a snapshot or a GADGET/SWIFT initial-conditions file, at its time (Header/Time).

        A vesph snapshot's recorded physics (scheme.*, hydro.*, viscosity.*) are taken over;
        setting one of them to another value is a ValueError (vesph.errors.InputError)."""
        p = _params(params, _override_strings(dict(overrides, **{"initial_conditions.file": str(path)})))
        p = restart_params(p)
        sim = cls.__new__(cls)
        sim._setup(problem_from_snapshot(path, p), p)
        return sim

    def _setup(self, problem: Problem, params: Params):
        self.params = params
        self.problem = problem
        self.engine = make_engine(problem, params)
        self._cache = None
        self._cache_key = None
        self._log = {}
        self._from_arrays = False

    # ------------------------------------------------------------------ state

    @property
    def dim(self) -> int:
        return self.engine.dim

    @property
    def time(self) -> float:
        return self.engine.time

    @property
    def steps(self) -> int:
        return self.engine.steps

    @property
    def next_dt(self) -> float:
        return self.engine.next_dt

    @property
    def scheme(self) -> str:
        return self.engine.scheme

    @property
    def kernel(self) -> str:
        return self.engine.kernel

    @property
    def box(self):
        """(box_lo, box_hi, periodic)."""
        return self.problem.box_lo, self.problem.box_hi, self.problem.periodic

    def __len__(self) -> int:
        return len(self.engine)

    @property
    def particles(self) -> Particles:
        """The particle arrays, read-only; fetched from the engine once per step."""
        key = (self.engine.steps, self.engine.time)
        if self._cache is None or self._cache_key != key:
            self._cache = Particles(dict(self.engine.arrays()))
            self._cache_key = key
        return self._cache

    @property
    def totals(self) -> dict:
        """Conserved totals: mass, momentum (array), kinetic, internal and energy."""
        t = dict(self.engine.totals())
        t["momentum"] = np.asarray(t["momentum"])
        return t

    @property
    def log(self) -> dict:
        """The per-step log of every step so far (step, time, dt, energy, ...) as arrays."""
        self._drain()
        return {k: np.asarray(v) for k, v in self._log.items()}

    def _drain(self):
        for k, v in self.engine.drain_log().items():
            self._log.setdefault(k, []).extend(v)

    def __repr__(self) -> str:
        return (f"<vesph.Simulation {self.problem.name}: {len(self)} particles, {self.dim}-D, {self.scheme}/"
                f"{self.kernel}, t = {self.time:g} after {self.steps} steps>")

    # ------------------------------------------------------------------ stepping

    @property
    def failure(self) -> Optional[str]:
        """None, or what the last failed step was: the engine undoes a step that fails (a solver that
        does not converge, a non-physical state), so the particles, ``steps`` and ``time`` stay those
        of the last good step. The Simulation can be read, written (write_snapshot) and stepped again
        from there; with the same settings the step fails the same way (the engine is deterministic)."""
        return getattr(self, "_failure", None)

    def _engine_call(self, call, *args):
        """An engine stepping call; an engine error is recorded in `failure` and raised."""
        try:
            return call(*args)
        except Exception as e:  # noqa: BLE001 - re-raised; only recorded
            self._drain()
            self._failure = (f"step {self.steps + 1} failed ({type(e).__name__}: {e}); the state is that of "
                             f"step {self.steps}, the last good one (t = {self.time:g})")
            raise
        finally:
            self._drain()

    def step(self, dt_limit: float = math.inf) -> float:
        """One step (of at most dt_limit); returns the step taken. The GIL is released meanwhile.

        If the step fails the engine's error is raised and the step is undone (`failure`)."""
        if not dt_limit > 0:
            raise ValueError(f"dt_limit must be a positive time, got {dt_limit!r}")
        return self._engine_call(self.engine.step, float(dt_limit))

    def run(self, until: Optional[float] = None, callback: Optional[Callable] = None, every: Optional[int] = None,
            interval: Optional[float] = None, max_steps: Optional[int] = None) -> "Simulation":
        """Runs to time ``until`` (default time.end), landing on it exactly.

        ``callback(sim)`` is called after every ``every`` steps, or at every multiple
        of ``interval`` in time (the run lands on those times exactly), and at the
        end; if it returns False the run stops there. ``max_steps`` (default
        time.max_steps) bounds the steps of this call; a RuntimeError says when it
        is reached first. The GIL is released while the engine steps.

        Ctrl-C (SIGINT) raises KeyboardInterrupt after the step in progress (or within about
        CHUNK_SECONDS when steps are shorter): the engine advances a few steps per call and the
        signal is looked at between calls, so the Simulation is left at a completed step and
        can go on. A failed step is undone, as for `step`, and its error raised.
        """
        until = self.params["time.end"] if until is None else float(until)
        if every is not None and (int(every) != every or every < 1):
            raise ValueError(f"every must be a positive whole number of steps, got {every!r}")
        if interval is not None and not interval > 0:
            raise ValueError(f"interval must be a positive time, got {interval!r}")
        budget = self.params["time.max_steps"] if max_steps is None else int(max_steps)
        start_steps = self.steps
        last_callback = self.steps
        t0 = self.time
        k = 1
        pace = 1            # steps per engine call: grown so that a call lasts about CHUNK_SECONDS
        with _SigintFlag() as sigint:
            while self.time < until:
                left = budget - (self.steps - start_steps)
                if left <= 0:
                    raise RuntimeError(f"max_steps = {budget} reached at t = {self.time:g} before t = {until:g}")
                target = until
                if interval is not None:
                    while t0 + k * interval <= self.time:
                        k += 1
                    target = min(until, t0 + k * interval)
                chunk = left if every is None else min(left, int(every) - (self.steps - last_callback))
                chunk = max(1, min(chunk, pace))
                before, clock = self.steps, time.perf_counter()
                self._engine_call(self.engine.advance_to, target, chunk)
                took, done = time.perf_counter() - clock, self.steps - before
                if done:
                    pace = next_pace(pace, took, done, CHUNK_SECONDS, cap=sys.maxsize)
                caught = sigint.caught
                if getattr(self.engine, "ranks", 1) > 1:
                    # the ranks agree on both, so that their calls end at the same steps and all of
                    # them stop together (every rank is at the same step here, so this lines up)
                    w = self.engine.gather_words(np.array([float(caught), float(pace)])).reshape(-1, 2)
                    caught, pace = bool(w[:, 0].max() > 0), int(w[:, 1].min())
                if caught:
                    raise KeyboardInterrupt(f"Simulation.run() stopped by SIGINT at step {self.steps}, "
                                            f"t = {self.time:g}; the state is that of a completed step, "
                                            "run() goes on from it")
                due = self.time >= until or (every is not None and self.steps - last_callback >= every) or \
                    (interval is not None and self.time >= target)
                if due:
                    last_callback = self.steps
                    if callback is not None and callback(self) is False:
                        return self
        return self

    # ------------------------------------------------------------------ output

    def write_snapshot(self, path) -> Path:
        """Writes the state as a SWIFT-layout HDF5 snapshot (vesph.snapshot.write_snapshot); after a
        failed step, that of the last good step."""
        flat = self.params.as_flat_dict()
        flat["hydro.kernel"] = self.engine.kernel
        if self._from_arrays:
            # your arrays, not a built-in problem (whose exact solution would not apply)
            flat["problem.name"] = None
        return write_engine_snapshot(path, self.engine, self.problem, self.params, flat)

    def engine_options(self) -> dict:
        """The settings the engine was built with (section.key -> value; vesph.run.engine_options)."""
        return engine_options(self.params, self.dim)
