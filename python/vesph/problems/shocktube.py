"""Riemann-problem shock tubes in 1, 2 and 3 dimensions.

The tube is -1 < x < 1 with the interface at x = 0, periodic at x = ±1. The
second interface there sends its waves inwards; they reach the measuring
window |x| < 0.5 at tube_metrics.seam_time (t = 0.285 for Sod, 0.0134 for
the strong shock, after the default end times), and the L1 errors warn past
it. Particles have
equal masses; the density jump comes from the lattice spacing. In 2-D and
3-D the cross-section is periodic and 16 left-state spacings wide, and
both lattices tile it exactly.
"""

from __future__ import annotations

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


def riemann_tube(name: str, left: State, right: State, gamma: float, dim: int, resolution: int) -> Problem:
    """Equal-mass particles on two lattices whose spacings give the two densities.

    The left lattice is cubic with spacing 1/resolution. The right lattice has
    a transverse spacing that tiles the cross-section (16 left spacings) and is
    as close to cubic as that allows; its spacing along x makes the masses equal.
    """
    n = resolution or DEFAULT_RESOLUTION[dim]
    if n < 2:
        raise ValueError(f"problem.resolution must be at least 2 for {name}, got {n}")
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
    xl = _lattice(-1.0, 0.0, dx_left, dx_left, width, dim)
    xr = _lattice(0.0, 1.0, dx_right, dy_right, width, dim)
    mass = left.rho * dx_left**dim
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
        masses=np.full(nl + nr, mass),
        internal_energies=u,
        box_lo=np.array([-1.0] + [0.0] * (dim - 1)),
        box_hi=np.array([1.0] + [width] * (dim - 1)),
        periodic=np.ones(dim, dtype=bool),
        gamma=gamma,
        exact=lambda x, t: exact.sample(x, t),
        window=0.5,
        info={"left": left, "right": right, "resolution": n, "cross_section": width, "riemann": exact},
    )


def sod(dim: int = 1, resolution: int = 0, gamma: float = 1.4) -> Problem:
    """Sod (1978): (rho, v, P) = (1, 0, 1) | (0.125, 0, 0.1)."""
    return riemann_tube("sod", State(1.0, 0.0, 1.0), State(0.125, 0.0, 0.1), gamma, dim, resolution)


def strong_shock(dim: int = 1, resolution: int = 0, gamma: float = 1.4) -> Problem:
    """Toro's test 3: (1, 0, 1000) | (1, 0, 0.01), t = 0.012."""
    return riemann_tube("strong-shock", State(1.0, 0.0, 1000.0), State(1.0, 0.0, 0.01), gamma, dim, resolution)
