"""Self-gravitating spheres in 3-D, on open boxes (no periodic axis), with G = M = R = 1.

- ``plummer``: a Plummer (1911) sphere of scale a = 1, gravity only (``hydro.forces: false``),
  velocities drawn from its isotropic distribution function (Aarseth, Hénon & Wielen 1974). It is
  in virial equilibrium: its Lagrangian radii stay at r(f) = (f^(-2/3) - 1)^(-1/2) and 2K/|W| at 1.
- ``polytrope``: the n = 1 polytrope in hydrostatic equilibrium, from the Lane–Emden solution
  rho = rho_c sin(pi r / R) / (pi r / R), rho_c = pi M / (4 R^3), P = K rho^2 with
  K = 2 G R^2 / pi, and u = P / ((gamma - 1) rho): gamma = 2 by default (the polytrope's own index;
  any gamma gives the same equilibrium, and sets how it responds). The dynamical time
  sqrt(R^3 / G M) is 1.
- ``evrard``: Evrard's (1988) collapse: rho = M / (2 pi R^2 r) inside R, at rest, u = 0.05 G M / R,
  gamma = 5/3.

Particles: the points of a cell-centred cubic lattice, `resolution` per side of the cube around the
unit ball, that fall inside it (about (pi/6) resolution^3 of them), each moved along its radius so
that the mass inside it follows the profile (r' = M^-1(M r^3) with the lattice's r^3 as the mass
fraction inside r), equal masses. Their boxes are 4 R wide (24 a for plummer) and open: particles
may leave them.
"""

from __future__ import annotations

import math

import numpy as np

from functools import lru_cache

from .base import Problem, RadialProfile
from ._lattice import check_dim, lattice

#: the softening every problem here defaults to (Plummer-equivalent, gravity.softening)
SOFTENING = 0.01
#: the Plummer sphere's particles lie within this fraction of its mass (its profile is infinite)
PLUMMER_MASS_FRACTION = 0.99
#: the tiny specific internal energy of the collisionless Plummer particles (hydro.forces is off)
COLLISIONLESS_U = 1e-12

_GRAVITY = {"gravity.enabled": True, "gravity.G": 1.0, "gravity.softening": SOFTENING}
PLUMMER_DEFAULTS = {**_GRAVITY, "hydro.forces": False, "time.end": 5.0, "problem.dim": 3,
                    "problem.resolution": 0}
POLYTROPE_DEFAULTS = {**_GRAVITY, "hydro.gamma": 2.0, "time.end": 10.0, "problem.dim": 3,
                      "problem.resolution": 0}
EVRARD_DEFAULTS = {**_GRAVITY, "hydro.gamma": 5.0 / 3.0, "time.end": 0.8, "problem.dim": 3,
                   "problem.resolution": 0}
#: lattice points per side of the cube around the unit ball: about 10^4 particles
DEFAULT_RESOLUTION = 27
#: the Lagrangian radii the metrics follow (mass fractions)
LAGRANGIAN_FRACTIONS = (0.1, 0.5, 0.9)


def unit_ball(resolution: int) -> np.ndarray:
    """The cell-centred lattice points of [-1, 1)^3, `resolution` per side, inside the unit ball,
    in order of their radius (ties in lattice order)."""
    if resolution < 6:
        raise ValueError(f"problem.resolution for a sphere must be at least 6 lattice points per side, "
                         f"got {resolution}")
    pts = lattice([-1.0] * 3, [1.0] * 3, [resolution] * 3)
    r = np.sqrt((pts**2).sum(axis=1))
    pts = pts[r < 1.0]
    return pts[np.argsort(np.sqrt((pts**2).sum(axis=1)), kind="stable")]


def stretched(points: np.ndarray, radius_of_fraction) -> np.ndarray:
    """`points` of the unit ball (sorted by radius) moved along their radii so that the fraction
    of them inside each is the mass fraction of the profile: point k of n goes to the radius that
    holds (k + 1/2)/n of the mass, `radius_of_fraction(f)`."""
    n = len(points)
    r = np.sqrt((points**2).sum(axis=1))
    f = (np.arange(n) + 0.5) / n
    # the lattice point at the centre (odd resolutions) moves along x
    direction = np.where(r[:, None] > 0, points, [1.0, 0.0, 0.0]) / np.where(r > 0, r, 1.0)[:, None]
    return direction * np.asarray(radius_of_fraction(f))[:, None]


def _open_problem(name, positions, velocities, u, gamma, half_width, **kw) -> Problem:
    n = len(positions)
    return Problem(
        name=name, dim=3, positions=np.ascontiguousarray(positions, dtype=float),
        velocities=np.ascontiguousarray(velocities, dtype=float), masses=np.full(n, 1.0 / n),
        internal_energies=np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy(),
        box_lo=np.full(3, -half_width), box_hi=np.full(3, half_width), periodic=np.zeros(3, dtype=bool),
        gamma=gamma, **kw)


# --- Plummer -------------------------------------------------------------------------------------

def plummer_radius(f):
    """The radius holding mass fraction f of a Plummer sphere (a = M = 1): (f^(-2/3) - 1)^(-1/2)."""
    f = np.asarray(f, dtype=float)
    return (f ** (-2.0 / 3.0) - 1.0) ** -0.5


def _plummer_speeds(radii: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Speeds from the isotropic distribution function f(E) ∝ (-E)^(7/2): v = q v_esc(r) with q drawn
    from q^2 (1 - q^2)^(7/2) by rejection (Aarseth, Hénon & Wielen 1974)."""
    q = np.empty(len(radii))
    todo = np.arange(len(radii))
    g_max = 0.1  # the density's largest value is 0.092, at q^2 = 2/9
    while todo.size:
        x, y = rng.random(todo.size), g_max * rng.random(todo.size)
        ok = y < x**2 * (1.0 - x**2) ** 3.5
        q[todo[ok]] = x[ok]
        todo = todo[~ok]
    return q * math.sqrt(2.0) * (1.0 + radii**2) ** -0.25


def plummer(dim: int = 3, resolution: int = 0, gamma: float = 5.0 / 3.0, seed: int = 1):
    """A Plummer sphere in virial equilibrium; see the module docstring."""
    check_dim("plummer", dim, (3,))
    n = resolution or DEFAULT_RESOLUTION
    rng = np.random.default_rng(seed)
    pts = unit_ball(n)
    x = stretched(pts, lambda f: plummer_radius(PLUMMER_MASS_FRACTION * f))
    r = np.sqrt((x**2).sum(axis=1))
    speed = _plummer_speeds(r, rng)
    direction = rng.normal(size=(len(r), 3))
    v = speed[:, None] * direction / np.sqrt((direction**2).sum(axis=1))[:, None]
    v -= v.mean(axis=0)
    return _open_problem("plummer", x, v, COLLISIONLESS_U, gamma, 12.0,
                         info={"resolution": n, "mass_fraction": PLUMMER_MASS_FRACTION})


# --- the n = 1 polytrope -------------------------------------------------------------------------

POLYTROPE_RHO_C = math.pi / 4.0
POLYTROPE_K = 2.0 / math.pi


def polytrope_density(r):
    """rho(r) of the n = 1 polytrope with M = R = G = 1 (0 outside R)."""
    r = np.asarray(r, dtype=float)
    x = math.pi * r
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(x > 0, np.sin(x) / np.where(x > 0, x, 1.0), 1.0)
    return np.where(r < 1.0, POLYTROPE_RHO_C * s, 0.0)


def polytrope_mass_fraction(r):
    """M(<r) / M = (sin(pi r) - pi r cos(pi r)) / pi for r <= 1."""
    x = math.pi * np.minimum(np.asarray(r, dtype=float), 1.0)
    return (np.sin(x) - x * np.cos(x)) / math.pi


def polytrope_radius(f) -> np.ndarray:
    """The radius holding mass fraction f of the n = 1 polytrope."""
    from scipy.optimize import brentq  # scipy loads on use (the CLI starts without it)

    return np.array([brentq(lambda r: polytrope_mass_fraction(r) - fk, 0.0, 1.0, xtol=1e-14)
                     for fk in np.atleast_1d(f)])


def polytrope_state(positions, t: float = 0.0, gamma: float = 2.0) -> dict:
    """The static solution at the given positions."""
    r = np.sqrt((np.asarray(positions, dtype=float) ** 2).sum(axis=1))
    rho = polytrope_density(r)
    p = POLYTROPE_K * rho**2
    return {"rho": rho, "v": np.zeros((len(r), 3)), "p": p, "u": POLYTROPE_K * rho / (gamma - 1.0)}


def polytrope(dim: int = 3, resolution: int = 0, gamma: float = 2.0):
    """The n = 1 polytrope in hydrostatic equilibrium; see the module docstring."""
    check_dim("polytrope", dim, (3,))
    n = resolution or DEFAULT_RESOLUTION
    pts = unit_ball(n)
    # the inverse of the mass profile on a fine table (brentq per particle is slow at 10^5)
    table_r = np.linspace(0.0, 1.0, 20001)
    x = stretched(pts, lambda f: np.interp(f, polytrope_mass_fraction(table_r), table_r))
    u = polytrope_state(x, 0.0, gamma)["u"]
    return _open_problem("polytrope", x, np.zeros_like(x), u, gamma, 2.0,
                         reference=lambda pos, t: polytrope_state(pos, t, gamma), info={"resolution": n})


# --- Evrard --------------------------------------------------------------------------------------

EVRARD_U = 0.05


def evrard(dim: int = 3, resolution: int = 0, gamma: float = 5.0 / 3.0):
    """Evrard's collapse; see the module docstring. M(<r) = r^2, so r' = f^(1/2)."""
    check_dim("evrard", dim, (3,))
    n = resolution or DEFAULT_RESOLUTION
    x = stretched(unit_ball(n), np.sqrt)
    return _open_problem("evrard", x, np.zeros_like(x), EVRARD_U, gamma, 2.0, info={"resolution": n})


# --- metrics -------------------------------------------------------------------------------------

def _centred_radii(arrays: dict) -> np.ndarray:
    x = np.asarray(arrays["positions"], dtype=float)
    m = np.asarray(arrays["masses"], dtype=float)
    centre = (m[:, None] * x).sum(axis=0) / m.sum()
    return np.sqrt(((x - centre) ** 2).sum(axis=1))


def lagrangian_radii(arrays: dict, fractions=LAGRANGIAN_FRACTIONS) -> np.ndarray:
    """The radii about the centre of mass that hold the given fractions of the mass."""
    r = _centred_radii(arrays)
    m = np.asarray(arrays["masses"], dtype=float)
    order = np.argsort(r)
    cumulative = np.cumsum(m[order]) / m.sum()
    return np.interp(np.asarray(fractions), cumulative, r[order])


def plummer_metrics(arrays: dict, time: float, problem) -> dict:
    """Relative errors of the Lagrangian radii against the sphere's (of the particles' truncated
    profile), and the virial ratio 2K/|W| from the potentials."""
    frac = problem.info["mass_fraction"]
    got = lagrangian_radii(arrays)
    want = plummer_radius(frac * np.asarray(LAGRANGIAN_FRACTIONS))
    out = {f"lagrangian_r{int(100 * f)}_error": float(g / w - 1.0)
           for f, g, w in zip(LAGRANGIAN_FRACTIONS, got, want)}
    m = np.asarray(arrays["masses"], dtype=float)
    if "potentials" in arrays:
        v2 = (np.asarray(arrays["velocities"]) ** 2).sum(axis=1)
        w = 0.5 * (m * np.asarray(arrays["potentials"])).sum()
        out["virial_ratio"] = float((m * v2).sum() / abs(w))
    return out


def polytrope_metrics(arrays: dict, time: float, problem) -> dict:
    """Relative errors of the radius holding 90% of the mass and of the central density (the mean
    density of the innermost 1% of the mass, against the exact profile's mean at the same radii)."""
    r = _centred_radii(arrays)
    r90 = lagrangian_radii(arrays, (0.9,))[0]
    inner = np.argsort(r)[: max(8, len(r) // 100)]
    rho = np.asarray(arrays["densities"], dtype=float)[inner]
    return {"r90_error": float(r90 / polytrope_radius(0.9)[0] - 1.0),
            "central_density_error": float(rho.mean() / polytrope_density(r[inner]).mean() - 1.0)}


#: shells of the 1-D reference solution the Evrard metrics compare with (vesph.exact.evrard; issue 17
#: asks for at least 5000, and 2500 against 5000 differ by 0.5% in density at t = 0.8)
EVRARD_REFERENCE_SHELLS = 5000
#: the Evrard profiles are compared inside this radius (the sphere's initial one)
EVRARD_RADIUS = 1.0


@lru_cache(maxsize=8)
def evrard_reference(time: float, shells: int = EVRARD_REFERENCE_SHELLS):
    """The 1-D reference at `time` (profiles, energy history), computed once per process."""
    from ..exact.evrard import reference

    profiles, history = reference([time], shells)
    return profiles[0], history


def radial_velocity(rel: np.ndarray, r: np.ndarray, arrays: dict) -> np.ndarray:
    """v·r̂ of each particle, from its offset `rel` from the centre."""
    v = np.asarray(arrays["velocities"], dtype=float)
    return (v * rel).sum(axis=1) / np.where(r > 0, r, 1.0)


def evrard_metrics(arrays: dict, time: float, problem, shells: int = EVRARD_REFERENCE_SHELLS) -> dict:
    """Against the 1-D reference at the same time: the L1 errors of rho, v_r and u (mass-weighted
    mean |q_i - q_ref(r_i)| over the particles inside the initial radius, relative to the mass-weighted
    mean |q_ref| there), the relative errors of the kinetic, thermal and potential energies, and the
    angular momentum |L| relative to sum m |r| |v| (0 for the exact, radial flow)."""
    from ..exact.evrard import interpolate

    x = np.asarray(arrays["positions"], dtype=float)
    m = np.asarray(arrays["masses"], dtype=float)
    v = np.asarray(arrays["velocities"], dtype=float)
    centre = (m[:, None] * x).sum(axis=0) / m.sum()
    rel = x - centre
    r = np.sqrt((rel**2).sum(axis=1))
    profile, history = evrard_reference(float(time), shells)
    ref = interpolate(profile, r)
    inside = r < EVRARD_RADIUS
    got = {"rho": np.asarray(arrays["densities"], dtype=float), "v": radial_velocity(rel, r, arrays),
           "u": np.asarray(arrays["internal_energies"], dtype=float)}
    out = {}
    w = m[inside]
    for q in ("rho", "v", "u"):
        out[f"l1_{q}"] = float((w * np.abs(got[q][inside] - ref[q][inside])).sum()
                               / (w * np.abs(ref[q][inside])).sum())
    energies = {"kinetic": 0.5 * (m * (v**2).sum(axis=1)).sum(), "thermal": (m * got["u"]).sum()}
    if "potentials" in arrays:
        energies["potential"] = 0.5 * (m * np.asarray(arrays["potentials"], dtype=float)).sum()
    for k, e in energies.items():
        out[f"{k}_energy_error"] = float(e / np.interp(time, history["t"], history[k]) - 1.0)
    spin = (m[:, None] * np.cross(rel, v)).sum(axis=0)
    out["angular_momentum"] = float(np.sqrt((spin**2).sum()) / (m * r * np.sqrt((v**2).sum(axis=1))).sum())
    return out


def _evrard_reference_velocity(r, t):
    from ..exact.evrard import interpolate

    return interpolate(evrard_reference(float(t))[0], r)["v"]


POLYTROPE_PROFILE = RadialProfile(r"$\rho$", lambda rel, r, arrays: np.asarray(arrays["densities"]),
                                  polytrope_density, 1.2)
EVRARD_PROFILE = RadialProfile(r"$v_r$", radial_velocity, _evrard_reference_velocity, 1.2, timed=True)
