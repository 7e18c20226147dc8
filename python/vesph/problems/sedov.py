"""The Sedov–Taylor point blast in 2-D and 3-D.

Energy E = 1 is released at the origin of a uniform medium rho0 = 1 with a tiny background
pressure P0 = 1e-5 (Mach ~ 450 at the shock at t = 0.1), gamma = 5/3 by default. The box is
periodic, [-0.5, 0.5)^2 in 2-D and [-0.6, 0.6)^3 in 3-D, centred on the blast: at the default end
time 0.1 the shock is at R_s = 0.365 (2-D) and 0.459 (3-D) for gamma = 5/3, and the measured
region r < 1.2 R_s still lies inside the box and away from the periodic images' shocks
(info["t_max"] is the time at which 1.2 R_s reaches the box's half-width).

Particles: a cell-centred cubic lattice, `resolution` particles per box side (default 48 in 2-D,
16 in 3-D: quick, coarse defaults; the shock front is only a few spacings wide there, and in 3-D
16 is too coarse for the shell radius to within 5%, so `vesph validate` runs 32^3), equal masses.
The blast energy goes in as internal energy, shared equally by the particles within r_dep = 2 lattice
spacings of the origin (12 particles in 2-D, 32 in 3-D at even resolutions; the origin is a lattice
cell corner): each gets E / (N_dep m) on top of the background u, as SWIFT's SedovBlast examples
inject it (uniformly into the N nearest particles). A kernel-weighted deposit (the cubic B-spline of
r / r_dep, used before) gives the hottest particles far more entropy in the volume-element schemes,
whose volumes grow with U at the smoothed pressure, and the energy they keep at the centre slows the
shell: measured at 48^2, shell radius error disph -14.1% (uniform: +7.5%), volume -7.4% (-2.6%),
ssph +3.0% (+2.8%).

The exact solution is vesph.exact.sedov (similarity ODEs integrated numerically).
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis import binned
from ..exact.sedov import sedov
from ._lattice import build, check_dim, lattice, min_image, u_from_p

E_BLAST, RHO0, P_BACKGROUND = 1.0, 1.0, 1e-5
HALF_WIDTH = {2: 0.5, 3: 0.6}
DEFAULT_RESOLUTION = {2: 48, 3: 16}
DEPOSIT_SPACINGS = 2.0
#: the density profile is compared with the exact one for r < L1_RADIUS * R_s
L1_RADIUS = 1.2
#: origins of the shell edges, in shell widths, over which the shell radius is averaged: with one
#: origin the lattice's planes alias into the shells: moving the edges by a quarter width moves the
#: radius by up to 5% of R_s at 32^3 (measured)
SHELL_ORIGINS = (0.0, 0.25, 0.5, 0.75)

DEFAULTS = {"hydro.gamma": 5.0 / 3.0, "time.end": 0.1, "problem.dim": 2, "problem.resolution": 0}


def _deposit_weight(q: np.ndarray) -> np.ndarray:
    """1 inside the deposit radius (q = r / r_dep < 1), 0 outside: an equal share each."""
    return (np.asarray(q, dtype=float) < 1.0).astype(float)


def exact_state(positions: np.ndarray, t: float, dim: int, gamma: float) -> dict:
    """The Sedov–Taylor solution at the given positions (the initial uniform medium at t = 0)."""
    pos = np.asarray(positions, dtype=float)
    r = np.sqrt((pos**2).sum(axis=1))
    if t <= 0:
        rho = np.full(len(pos), RHO0)
        p = np.full(len(pos), P_BACKGROUND)
        return {"rho": rho, "v": np.zeros_like(pos), "p": p, "u": u_from_p(p, rho, gamma)}
    prof = sedov(dim, float(gamma)).profiles(r, t, E_BLAST, RHO0, P_BACKGROUND)
    with np.errstate(invalid="ignore", divide="ignore"):
        rhat = np.where(r[:, None] > 0, pos / r[:, None], 0.0)
    return {"rho": prof["rho"], "v": prof["v"][:, None] * rhat, "p": prof["p"], "u": prof["u"]}


def make(dim: int = 2, resolution: int = 0, gamma: float = 5.0 / 3.0):
    """The Sedov–Taylor blast; see the module docstring."""
    check_dim("sedov", dim, HALF_WIDTH)
    n = resolution or DEFAULT_RESOLUTION[dim]
    if n < 8:
        raise ValueError(f"problem.resolution for sedov must be at least 8 particles per box side, got {n}")
    L = HALF_WIDTH[dim]
    dx = 2.0 * L / n
    positions = lattice([-L] * dim, [L] * dim, [n] * dim)
    mass = RHO0 * dx**dim
    r = np.sqrt((positions**2).sum(axis=1))
    w = _deposit_weight(r / (DEPOSIT_SPACINGS * dx))
    u = u_from_p(P_BACKGROUND, RHO0, gamma) + E_BLAST * w / (mass * w.sum())
    sol = sedov(dim, float(gamma))
    t_max = (L / (L1_RADIUS * sol.xi0)) ** ((dim + 2) / 2.0) * math.sqrt(RHO0 / E_BLAST)
    return build(
        "sedov", dim, positions, np.zeros_like(positions), mass, u, [-L] * dim, [L] * dim, gamma,
        reference=lambda x, t: exact_state(x, t, dim, gamma),
        info={"resolution": n, "spacing": dx, "E": E_BLAST, "rho0": RHO0, "p0": P_BACKGROUND,
              "xi0": sol.xi0, "half_width": L, "t_max": t_max, "deposit_particles": int((w > 0).sum())},
    )


def _radii(arrays: dict, problem) -> np.ndarray:
    pos = min_image(np.asarray(arrays["positions"], dtype=float), 2.0 * problem.info["half_width"])
    return np.sqrt((pos**2).sum(axis=1))


def _exact_radius(problem, t: float) -> float:
    info = problem.info
    return float(sedov(problem.dim, float(problem.gamma)).shock_radius(t, info["E"], info["rho0"]))


def radial_profile(arrays: dict, problem, t: float, bin_width=None):
    """Shells of width bin_width (default half a lattice spacing) out to min(1.5 R_s, box half-width):
    centres, the mean particle density in each, the exact density at the same particles binned the same
    way (NaN in empty shells), and R_s."""
    info = problem.info
    r = _radii(arrays, problem)
    R = _exact_radius(problem, t)
    dr = bin_width or 0.5 * info["spacing"]
    edges = np.arange(0.0, min(1.5 * R, info["half_width"]) + dr, dr)
    centres, rho_bins = binned(r, np.asarray(arrays["densities"], dtype=float), edges)
    exact = sedov(problem.dim, float(problem.gamma)).profiles(r, t, info["E"], info["rho0"], info["p0"])["rho"]
    _, exact_bins = binned(r, exact, edges)
    return centres, rho_bins, exact_bins, R


def shell_profile(arrays: dict, problem, t: float, bin_width=None, origin=0.0):
    """Shells of width bin_width (default one lattice spacing) out to min(1.5 R_s, box half-width):
    centres, the mass density of each shell (the particle mass in it over its volume, independent of
    the scheme's density estimate), the exact mass density averaged over the shell, and R_s.

    With 0 < origin < 1 the shells' edges sit at (origin + k) bin widths, behind an innermost
    shell [0, origin) bin widths."""
    info = problem.info
    nu = problem.dim
    r = _radii(arrays, problem)
    R = _exact_radius(problem, t)
    dr = bin_width or info["spacing"]
    edges = np.arange(origin * dr, min(1.5 * R, info["half_width"]) + 0.5 * dr, dr)
    if origin > 0:
        edges = np.concatenate([[0.0], edges])
    edges = edges[edges <= info["half_width"] + 1e-12]
    mass = np.histogram(r, bins=edges, weights=np.asarray(arrays["masses"], dtype=float))[0]
    vol = np.diff(edges**nu) / nu  # in units of sigma_nu, as mass_inside
    sigma = 2.0 * math.pi if nu == 2 else 4.0 * math.pi
    sol = sedov(nu, float(problem.gamma))
    exact = np.diff(sol.mass_inside(edges, t, info["E"], info["rho0"])) / vol
    return 0.5 * (edges[1:] + edges[:-1]), mass / (sigma * vol), exact, R


def _half_max_radius(c: np.ndarray, q: np.ndarray, rho0: float):
    """(outer half-maximum radius, peak radius, peak) of a radial profile; NaN where undefined."""
    ok = np.isfinite(q)
    c, q = c[ok], q[ok]
    if not len(q):  # no shell yet (a blast younger than a shell's crossing)
        return float("nan"), float("nan"), float("nan")
    k = int(np.argmax(q))
    half = 0.5 * (rho0 + q[k])
    below = np.nonzero(q[k:] < half)[0]
    if not len(below):
        return float("nan"), float(c[k]), float(q[k])
    j = k + below[0]
    r_half = c[j - 1] + (q[j - 1] - half) * (c[j] - c[j - 1]) / (q[j - 1] - q[j])
    return float(r_half), float(c[k]), float(q[k])


def _finite_mean(values) -> float:
    """The mean of the finite values (NaN if none: a blast too young to have a shell in any origin)."""
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def metrics(arrays: dict, time: float, problem, bin_width=None) -> dict:
    """Shock radius and density-profile errors; R_s = xi0 (E t^2/rho0)^(1/(nu+2)) is the exact radius.

    From the scheme's densities, averaged over the particles in shells half a lattice spacing wide:

    - shock_radius: the outer half-maximum radius, where the profile first falls below
      (rho0 + peak)/2 outside its peak (linear interpolation between shell centres);
      shock_radius_error = shock_radius / R_s - 1.
    - peak_radius (the peak shell's centre) and peak_radius_error likewise; peak_density_ratio =
      peak / ((gamma+1)/(gamma-1) rho0), well below 1 at modest resolution.
    - density_l1: mean over the non-empty shells with centre r < 1.2 R_s of |binned rho - binned exact rho|,
      the exact density evaluated at the particles' radii and binned the same way.

    From the mass density of shells one lattice spacing wide (particle mass in the shell over its
    volume; this does not depend on how a scheme estimates density, which matters for DISPH, whose
    density of cold gas next to hot gas is far from the mass density):

    - shell_shock_radius, shell_shock_radius_error: the same half-maximum estimator, averaged over
      the shell-edge origins SHELL_ORIGINS; shell_shock_radius_error_origin0 with the edges at
      whole widths only; shell_shock_radius_spread, (largest - smallest over the origins) / R_s;
      shell_shock_radius_binning_bias, the averaged estimator on the exact profile binned the
      same way, over R_s, minus 1 (what the shells' width alone does);
    - shell_density_l1: mean over shells with centre < 1.2 R_s of |shell density - exact shell average|.
    """
    if time <= 0:
        raise ValueError("the Sedov metrics need t > 0")
    rho0, g = problem.info["rho0"], problem.gamma
    c, rho, exact, R = radial_profile(arrays, problem, time, bin_width)
    r_half, r_peak, peak = _half_max_radius(c, rho, rho0)
    sel = np.isfinite(rho) & (c < L1_RADIUS * R)
    shell_width = None if bin_width is None else 2 * bin_width
    # the shells' half maximum for each origin of the shell edges, and on the exact profile
    profiles = [shell_profile(arrays, problem, time, shell_width, origin) for origin in SHELL_ORIGINS]
    halves = [_half_max_radius(c, r, rho0)[0] for c, r, _, _ in profiles]
    exact_halves = [_half_max_radius(c, e, rho0)[0] for c, _, e, _ in profiles]
    cs, rs, es, _ = profiles[0]  # edges at whole widths
    s_half = _finite_mean(halves)
    spread = float(np.nanmax(halves) - np.nanmin(halves)) / R if np.isfinite(s_half) else s_half
    ssel = cs < L1_RADIUS * R
    return {
        "shock_radius": r_half,
        "shock_radius_exact": R,
        "shock_radius_error": r_half / R - 1.0,
        "peak_radius": r_peak,
        "peak_radius_error": r_peak / R - 1.0,
        "peak_density_ratio": peak / ((g + 1.0) / (g - 1.0) * rho0),
        "density_l1": float(np.mean(np.abs(rho[sel] - exact[sel]))),
        "shell_shock_radius": s_half,
        "shell_shock_radius_error": s_half / R - 1.0,
        "shell_shock_radius_error_origin0": halves[0] / R - 1.0,
        "shell_shock_radius_spread": spread,
        "shell_shock_radius_binning_bias": _finite_mean(exact_halves) / R - 1.0,
        "shell_density_l1": float(np.mean(np.abs(rs[ssel] - es[ssel]))),
    }
