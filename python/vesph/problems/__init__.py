"""Built-in problems: initial-condition generators with their exact solutions and metrics."""

from __future__ import annotations

import math
import os
from typing import Callable, Dict

from .base import Problem, ProblemSpec
from ..errors import InputError
from . import contact, gresho, kh, noh, sedov, selfgravity, shocktube, square, toro, tube_metrics

#: every built-in problem: its generator, parameter defaults, metrics, dimensions, one line about it
#: and (radial problems) the validation figure's reference profile
SPECS: Dict[str, ProblemSpec] = {s.name: s for s in (
    ProblemSpec("sod", shocktube.sod, shocktube.SOD_DEFAULTS, tube_metrics.sod_metrics, (1, 2, 3),
                "Sod's shock tube (1978) against the exact Riemann solution"),
    ProblemSpec("strong-shock", shocktube.strong_shock, shocktube.STRONG_SHOCK_DEFAULTS,
                tube_metrics.strong_shock_metrics, (1, 2, 3),
                "Toro's test 3, a strong shock (P = 1000 | 0.01), against the exact solution"),
    ProblemSpec("riemann", toro.make, toro.DEFAULTS, toro.metrics, (1, 2, 3),
                "Toro's five Riemann problems (problem.test = 1..5) against the exact solution",
                keys=("test",), defaults_for=toro.defaults_for),
    ProblemSpec("contact", contact.make, contact.DEFAULTS, contact.metrics, (1, 2),
                "a contact discontinuity (density 4 | 1) at rest at uniform pressure"),
    ProblemSpec("contact-moving", contact.make_moving, contact.MOVING_DEFAULTS, contact.metrics, (1, 2),
                "the same contact advected at v = 1"),
    ProblemSpec("square", square.make, square.DEFAULTS, square.metrics, (2,),
                "Saitoh & Makino's (2013) dense square at uniform pressure"),
    ProblemSpec("kh", kh.make, kh.DEFAULTS, kh.metrics, (2,),
                "the Kelvin-Helmholtz instability of McNally, Lyra & Passy (2012)"),
    ProblemSpec("sedov", sedov.make, sedov.DEFAULTS, sedov.metrics, (2, 3),
                "the Sedov-Taylor point blast against its similarity solution"),
    ProblemSpec("gresho", gresho.make, gresho.DEFAULTS, gresho.metrics, (2,),
                "the Gresho-Chan vortex, a steady rotating flow", profile=gresho.PROFILE),
    ProblemSpec("noh", noh.make, noh.DEFAULTS, noh.metrics, (2,), "Noh's implosion, cold gas streaming inwards"),
    ProblemSpec("plummer", selfgravity.plummer, selfgravity.PLUMMER_DEFAULTS, selfgravity.plummer_metrics, (3,),
                "a Plummer sphere in virial equilibrium, gravity only (collisionless)"),
    ProblemSpec("polytrope", selfgravity.polytrope, selfgravity.POLYTROPE_DEFAULTS, selfgravity.polytrope_metrics,
                (3,), "the n = 1 polytrope in hydrostatic equilibrium (Lane-Emden), self-gravitating",
                profile=selfgravity.POLYTROPE_PROFILE),
    ProblemSpec("evrard", selfgravity.evrard, selfgravity.EVRARD_DEFAULTS, selfgravity.evrard_metrics, (3,),
                "Evrard's (1988) adiabatic collapse of a cold gas sphere, rho ~ 1/r, self-gravitating",
                profile=selfgravity.EVRARD_PROFILE),
)}

#: problem name -> generator(dim, resolution, gamma) -> Problem
GENERATORS: Dict[str, Callable[..., Problem]] = {k: s.make for k, s in SPECS.items()}

#: problem-specific parameter defaults (dotted keys), applied below the user's file
DEFAULTS: Dict[str, dict] = {k: s.defaults for k, s in SPECS.items()}

#: problem name -> metrics(arrays, time, problem) -> {metric name: float}, from an engine or snapshot
#: arrays dict (positions, velocities, densities, pressures, internal_energies, masses,
#: smoothing_lengths, volumes, ids)
METRICS: Dict[str, Callable[..., dict]] = {k: s.metrics for k, s in SPECS.items()}

#: problem name -> (its dimensions, one line about it), for `vesph list`
ABOUT: Dict[str, tuple] = {k: (s.dims, s.about) for k, s in SPECS.items()}

#: rough peak memory per particle of a run: the engine's ~560 B (docs/performance.md), the
#: generator's arrays and the copies a snapshot makes
BYTES_PER_PARTICLE = 1024


def names():
    """The built-in problem names."""
    return sorted(GENERATORS)


def options_of(name: str, params) -> dict:
    """Problem `name`'s own keys (SPECS[name].keys) as `make` takes them, {key: params["problem.KEY"]}."""
    return {k: params[f"problem.{k}"] for k in SPECS[name].keys}


def defaults_for(name: str, params=None) -> dict:
    """Problem `name`'s parameter defaults (dotted keys); with `params` (a Params, or a dict of dotted
    keys) also those that follow from its own keys there (ProblemSpec.defaults_for), such as
    riemann's time.end for its problem.test."""
    spec = SPECS[name]
    out = dict(spec.defaults)
    if spec.defaults_for is not None and params is not None:
        out.update(spec.defaults_for(options_of(name, params)))
    return out


def defaults_of(name: str, params=None) -> dict:
    """As `defaults_for`, with ``problem.name`` set to `name`."""
    return dict(defaults_for(name, params), **{"problem.name": name})


def physical_memory() -> float:
    """This machine's memory in bytes (inf where the OS does not say)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def _bytes(n: float) -> str:
    for unit, size in (("TiB", 2.0**40), ("GiB", 2.0**30), ("MiB", 2.0**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1024:.3g} KiB"


def estimated_particles(name: str, dim: int, resolution: int, gamma: float, **options) -> float:
    """The particle count of problem `name` at `resolution` (0: the default), without building it:
    the counts at the default resolution r0 and at 2 r0 give the power of the resolution it grows
    with (dim for a box, 1 for a tube of fixed cross-section in lattice spacings). `options`: the
    problem's own keys (see `make`)."""
    base = GENERATORS[name](dim=dim, resolution=0, gamma=gamma, **options)
    n0 = base.info.get("resolution") if base.info else None
    if not resolution or not n0:
        return float(len(base.masses))
    double = GENERATORS[name](dim=dim, resolution=2 * n0, gamma=gamma, **options)
    power = max(1, min(dim, round(math.log2(len(double.masses) / len(base.masses)))))
    return len(base.masses) * (float(resolution) / float(n0)) ** power


def check_memory(name: str, dim: int, resolution: int, gamma: float, **options) -> None:
    """Refuses (InputError) a resolution whose particles would not fit in this machine's memory."""
    if not resolution:
        return
    n = estimated_particles(name, dim, resolution, gamma, **options)
    need, have = n * BYTES_PER_PARTICLE, physical_memory()
    if need > have:
        raise InputError(f"problem.resolution = {resolution}: {name} in {dim}-D would have about {n:.3g} particles "
                         f"and need about {_bytes(need)} of memory (~{BYTES_PER_PARTICLE} B per particle), more "
                         f"than this machine's {_bytes(have)}")


def make(name: str, dim: int, resolution: int, gamma: float, **options) -> Problem:
    """Builds the initial conditions of problem `name`; refuses (InputError) a resolution whose
    particles would not fit in memory, before allocating them. `options` are values of the problem's
    own keys (SPECS[name].keys, e.g. ``test=3`` for riemann; `options_of` reads them from Params);
    those of other problems are ignored, as problem.test is for every problem but riemann."""
    if name not in GENERATORS:
        raise ValueError(f"unknown problem '{name}' (known: {', '.join(names())})")
    unknown = set(options) - {k for s in SPECS.values() for k in s.keys}
    if unknown:
        raise TypeError(f"make: no problem takes {', '.join(sorted(unknown))} (problem keys: "
                        f"{', '.join(sorted({k for s in SPECS.values() for k in s.keys}))})")
    own = {k: v for k, v in options.items() if k in SPECS[name].keys}
    check_memory(name, dim, resolution, gamma, **own)
    return GENERATORS[name](dim=dim, resolution=resolution, gamma=gamma, **own)


def metrics(name: str, arrays: dict, time: float, problem: Problem) -> dict:
    """The metrics of problem `name` for a state (engine arrays or snapshot) at `time`."""
    if name not in METRICS:
        raise ValueError(f"no metrics for problem '{name}' (known: {', '.join(sorted(METRICS))})")
    return METRICS[name](arrays, time, problem)
