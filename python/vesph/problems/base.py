"""The data a problem generator hands to a run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np


@dataclass
class Problem:
    """Initial conditions in `dim` dimensions plus what analysis needs.

    Arrays: positions and velocities (N, dim); masses and internal_energies
    (specific u) of length N. The box is [box_lo, box_hi), periodic per axis.
    """

    name: str
    dim: int
    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    internal_energies: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    periodic: np.ndarray
    gamma: float
    smoothing_lengths: Optional[np.ndarray] = None
    #: exact(x, t) -> {'rho','v','p','u'} along x, for 1-D profile problems
    exact: Optional[Callable] = None
    #: half-width of the window |x| < window where errors are measured
    window: float = 0.5
    info: dict = field(default_factory=dict)
    #: reference(positions (N, dim), t) -> {'rho', 'v' (N, dim), 'p', 'u'} at the given positions, for
    #: problems with an exact or steady solution that is not a 1-D profile (the run driver's tube
    #: errors use `exact`, so multi-D problems leave `exact` as None and set this instead)
    reference: Optional[Callable] = None
    #: the time the initial conditions are at: 0, or a snapshot's time for a restart from it
    time: float = 0.0


@dataclass(frozen=True)
class RadialProfile:
    """A quantity against radius from the box centre, with its reference curve (the validation
    figure of a radial problem). `values(rel, r, arrays)` gives the particles' values from their
    offsets `rel` (N, dim) from the centre, radii `r` and the snapshot `arrays`; `reference(r)`
    (`reference(r, t)` when `timed`) the curve, drawn for 0 <= r <= `r_max`; `label` names the quantity on the axis."""

    label: str
    values: Callable
    reference: Callable
    r_max: float
    #: whether the reference depends on time: reference(r, t)
    timed: bool = False


@dataclass(frozen=True)
class ProblemSpec:
    """Everything vesph knows about one built-in problem."""

    name: str
    #: generator(dim, resolution, gamma) -> Problem
    make: Callable[..., Problem]
    #: parameter defaults (dotted keys), applied below the user's file
    defaults: dict
    #: metrics(arrays, time, problem) -> {metric name: float}, from an engine or snapshot arrays dict
    metrics: Callable[..., dict]
    #: the dimensions it runs in
    dims: tuple
    #: one line about it, for `vesph list`
    about: str
    #: the validation figure's radial profile against its reference (None: the density, no reference)
    profile: Optional[RadialProfile] = None
    #: its own problem.KEY parameters beyond dim and resolution, passed to `make` as keywords
    #: (("test",) for riemann); every other problem ignores them
    keys: tuple = ()
    #: defaults that follow from those keys: defaults_for({key: value}) -> {dotted: value}, over `defaults`
    defaults_for: Optional[Callable[[dict], dict]] = None
