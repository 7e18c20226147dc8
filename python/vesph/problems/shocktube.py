"""Riemann-problem shock tubes in 1, 2 and 3 dimensions.

The tube ("sod", "strong-shock": `riemann_tube`) is -1 < x < 1 with the
interface at x = 0, periodic at x = ±1. The second interface there sends its
waves inwards; they reach the measuring window |x| < 0.5 at
tube_metrics.seam_time (t = 0.285 for Sod, 0.0134 for the strong shock,
after the default end times), and the L1 errors warn past it. `long_tube`
builds the same tube at another length ("riemann", Toro's five tests, whose
fastest seam waves need more than ±1). Particles have equal masses; the
density jump comes from the lattice spacing. In 2-D and 3-D the
cross-section is periodic and 16 left-state spacings wide, and both lattices
tile it exactly.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..exact.riemann import RiemannProblem, State
from .base import Problem

SOD_DEFAULTS = {"hydro.gamma": 1.4, "time.end": 0.2, "problem.resolution": 0}
STRONG_SHOCK_DEFAULTS = {"hydro.gamma": 1.4, "time.end": 0.012, "problem.resolution": 0}

#: particles across the left half of the tube when problem.resolution is 0
DEFAULT_RESOLUTION = {1: 400, 2: 128, 3: 64}


def _lattice(lo: float, hi: float, spacing_x: float, spacing_y: float, width: float, dim: int) -> np.ndarray:
    """A rectangular lattice filling [lo, hi) x [0, width)^(dim-1)."""
    axes = [np.arange(lo + 0.5 * spacing_x, hi, spacing_x)]
    axes += [np.arange(0.5 * spacing_y, width - 1e-12, spacing_y)] * (dim - 1)
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def _spacings(left: State, right: State, dim: int, n: int):
    """(dx_left, width, dx_right, dy_right): the left lattice is cubic with spacing 1/n; the right
    lattice has a transverse spacing that tiles the cross-section (16 left spacings) and is as close
    to cubic as that allows; its spacing along x makes the masses equal."""
    dx_left = 1.0 / n
    ratio = left.rho / right.rho
    width = 16 * dx_left
    if dim == 1:
        dy_right = 1.0
        dx_right = dx_left * ratio
    else:
        per_side = max(1, round(width / (dx_left * ratio ** (1.0 / dim))))
        dy_right = width / per_side
        dx_right = ratio * dx_left**dim / dy_right ** (dim - 1)
    return dx_left, width, dx_right, dy_right


def _tube_problem(name: str, left: State, right: State, gamma: float, dim: int, n: int, xl: np.ndarray,
                  xr: np.ndarray, lo: float, hi: float, width: float, info: Optional[dict] = None) -> Problem:
    """The Problem of a tube [lo, hi) x [0, width)^(dim-1) with the left state on the particles `xl`
    and the right state on `xr`, all of mass left.rho dx_left^dim, and the exact solution of the
    interface at x = 0 attached."""
    positions = np.concatenate([xl, xr])
    nl, nr = len(xl), len(xr)
    velocities = np.zeros_like(positions)
    velocities[:nl, 0] = left.v
    velocities[nl:, 0] = right.v
    u = np.concatenate([
        np.full(nl, left.p / ((gamma - 1.0) * left.rho)),
        np.full(nr, right.p / ((gamma - 1.0) * right.rho)),
    ])
    exact = RiemannProblem(left, right, gamma)
    return Problem(
        name=name,
        dim=dim,
        positions=positions,
        velocities=velocities,
        masses=np.full(nl + nr, left.rho * (1.0 / n) ** dim),
        internal_energies=u,
        box_lo=np.array([lo] + [0.0] * (dim - 1)),
        box_hi=np.array([hi] + [width] * (dim - 1)),
        periodic=np.ones(dim, dtype=bool),
        gamma=gamma,
        exact=lambda x, t: exact.sample(x, t),
        window=0.5,
        info=dict({"left": left, "right": right, "resolution": n, "cross_section": width, "riemann": exact},
                  **(info or {})),
    )


def _resolution(name: str, dim: int, resolution: int) -> int:
    n = resolution or DEFAULT_RESOLUTION[dim]
    if n < 2:
        raise ValueError(f"problem.resolution must be at least 2 for {name}, got {n}")
    return n


def riemann_tube(name: str, left: State, right: State, gamma: float, dim: int, resolution: int) -> Problem:
    """Equal-mass particles on two lattices whose spacings give the two densities, in the tube
    -1 < x < 1 (see `_spacings`). The right lattice fills [0, 1) whole only where 1 is a whole number
    of its spacings (Sod at a resolution that is a multiple of 8, the strong shock at any); see
    `long_tube` for a tube of any length whose lattices always meet whole at the seam.
    """
    n = _resolution(name, dim, resolution)
    dx_left, width, dx_right, dy_right = _spacings(left, right, dim, n)
    xl = _lattice(-1.0, 0.0, dx_left, dx_left, width, dim)
    xr = _lattice(0.0, 1.0, dx_right, dy_right, width, dim)
    return _tube_problem(name, left, right, gamma, dim, n, xl, xr, -1.0, 1.0, width)


def _whole_lattice(count: int, x0: float, spacing_x: float, spacing_y: float, width: float, dim: int) -> np.ndarray:
    """`count` planes x = x0 + (i + 1/2) spacing_x, each a square lattice of spacing spacing_y across
    [0, width)^(dim-1)."""
    axes = [x0 + (np.arange(count) + 0.5) * spacing_x]
    axes += [(np.arange(round(width / spacing_y)) + 0.5) * spacing_y] * (dim - 1)
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def long_tube(name: str, left: State, right: State, gamma: float, dim: int, resolution: int,
              half_length: float, info: Optional[dict] = None) -> Problem:
    """As `riemann_tube`, in a periodic tube about `half_length` long on each side of the interface.

    Each side holds a whole number of its lattice planes, at least `half_length` long: the left side
    is -L_left <= x < 0 with L_left = ceil(half_length n) / n, the right side 0 <= x < L_right with
    L_right a whole number of right spacings. The seam x = L_right = -L_left then joins the two
    lattices as the interface at x = 0 does, half a spacing of each either side of it.
    """
    if not (half_length > 0.5):
        raise ValueError(f"{name}: the tube's half-length must exceed the L1 window's 0.5, got {half_length!r}")
    n = _resolution(name, dim, resolution)
    dx_left, width, dx_right, dy_right = _spacings(left, right, dim, n)
    count_left = math.ceil(half_length / dx_left - 1e-9)
    count_right = math.ceil(half_length / dx_right - 1e-9)
    lo, hi = -count_left * dx_left, count_right * dx_right
    xl = _whole_lattice(count_left, lo, dx_left, dx_left, width, dim)
    xr = _whole_lattice(count_right, 0.0, dx_right, dy_right, width, dim)
    return _tube_problem(name, left, right, gamma, dim, n, xl, xr, lo, hi, width,
                         info=dict({"half_length": half_length}, **(info or {})))


def sod(dim: int = 1, resolution: int = 0, gamma: float = 1.4) -> Problem:
    """Sod (1978): (rho, v, P) = (1, 0, 1) | (0.125, 0, 0.1)."""
    return riemann_tube("sod", State(1.0, 0.0, 1.0), State(0.125, 0.0, 0.1), gamma, dim, resolution)


def strong_shock(dim: int = 1, resolution: int = 0, gamma: float = 1.4) -> Problem:
    """Toro's test 3: (1, 0, 1000) | (1, 0, 0.01), t = 0.012."""
    return riemann_tube("strong-shock", State(1.0, 0.0, 1000.0), State(1.0, 0.0, 0.01), gamma, dim, resolution)
