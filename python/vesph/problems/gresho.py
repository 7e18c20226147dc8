"""The Gresho–Chan vortex, 2-D: a steady, rotating solution balanced by its pressure gradient.

rho = 1 everywhere in the periodic box [0, 1)^2, the vortex centred at (1/2, 1/2):

    r < 0.2:         v_phi = 5 r        P = 5 + 12.5 r^2
    0.2 <= r < 0.4:  v_phi = 2 - 5 r    P = 9 + 12.5 r^2 - 20 r + 4 ln(5 r)
    r >= 0.4:        v_phi = 0          P = 3 + 4 ln 2

gamma = 5/3 by default. Particles on a cell-centred square lattice, `resolution` per side
(default 64), equal masses 1/n^2. The vortex ends 0.1 inside the box edges.
"""

from __future__ import annotations

import numpy as np

from ._lattice import build, check_dim, lattice, min_image, u_from_p
from .base import RadialProfile

CENTRE = np.array([0.5, 0.5])
DEFAULT_RESOLUTION = 64
#: v_phi errors are averaged over particles with r < L1_RADIUS
L1_RADIUS = 0.5

DEFAULTS = {"hydro.gamma": 5.0 / 3.0, "time.end": 1.0, "problem.dim": 2, "problem.resolution": 0}


def v_phi(r) -> np.ndarray:
    """The azimuthal velocity of the steady vortex at radius r."""
    r = np.asarray(r, dtype=float)
    return np.where(r < 0.2, 5.0 * r, np.where(r < 0.4, 2.0 - 5.0 * r, 0.0))


def pressure(r) -> np.ndarray:
    """The pressure that balances v_phi: dP/dr = rho v_phi^2 / r with rho = 1."""
    r = np.asarray(r, dtype=float)
    with np.errstate(divide="ignore"):
        mid = 9.0 + 12.5 * r**2 - 20.0 * r + 4.0 * np.log(np.maximum(5.0 * r, 1e-300))
    return np.where(r < 0.2, 5.0 + 12.5 * r**2, np.where(r < 0.4, mid, 3.0 + 4.0 * np.log(2.0)))


def _polar(positions: np.ndarray):
    d = min_image(np.asarray(positions, dtype=float) - CENTRE, 1.0)
    r = np.sqrt((d**2).sum(axis=1))
    return d, r


def exact_state(positions: np.ndarray, t: float = 0.0, gamma: float = 5.0 / 3.0) -> dict:
    """The steady solution at the given positions."""
    d, r = _polar(positions)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi_hat = np.where(r[:, None] > 0, np.stack([-d[:, 1], d[:, 0]], axis=1) / r[:, None], 0.0)
    rho = np.ones(len(r))
    p = pressure(r)
    return {"rho": rho, "v": v_phi(r)[:, None] * phi_hat, "p": p, "u": u_from_p(p, rho, gamma)}


def make(dim: int = 2, resolution: int = 0, gamma: float = 5.0 / 3.0):
    """The Gresho–Chan vortex; see the module docstring."""
    check_dim("gresho", dim, (2,))
    n = resolution or DEFAULT_RESOLUTION
    if n < 8:
        raise ValueError(f"problem.resolution for gresho must be at least 8 particles per side, got {n}")
    positions = lattice([0.0, 0.0], [1.0, 1.0], [n, n])
    st = exact_state(positions, 0.0, gamma)
    return build("gresho", 2, positions, st["v"], 1.0 / n**2, st["u"], [0.0, 0.0], [1.0, 1.0], gamma,
                 reference=lambda x, t: exact_state(x, t, gamma), info={"resolution": n})


def metrics(arrays: dict, time: float, problem) -> dict:
    """vphi_l1: mean over particles with r < 0.5 of |v_phi,i - v_phi(r_i)|, with v_phi,i = (d x v_i)/r
    the azimuthal component about the box centre. vr_rms: rms radial velocity over the same particles."""
    d, r = _polar(arrays["positions"])
    v = np.asarray(arrays["velocities"], dtype=float)
    sel = (r < L1_RADIUS) & (r > 0)
    d, r, v = d[sel], r[sel], v[sel]
    vphi = (d[:, 0] * v[:, 1] - d[:, 1] * v[:, 0]) / r
    vr = (d[:, 0] * v[:, 0] + d[:, 1] * v[:, 1]) / r
    return {"vphi_l1": float(np.mean(np.abs(vphi - v_phi(r)))), "vr_rms": float(np.sqrt(np.mean(vr**2)))}


def _azimuthal_velocity(rel: np.ndarray, r: np.ndarray, arrays: dict) -> np.ndarray:
    """v_phi = (rel x v) / r of each particle at offset `rel` and radius `r` from the centre."""
    v = arrays["velocities"]
    return (-rel[:, 1] * v[:, 0] + rel[:, 0] * v[:, 1]) / np.maximum(r, 1e-12)


#: the validation figure: the particles' v_phi against the steady v_phi(r)
PROFILE = RadialProfile(r"$v_\phi$", _azimuthal_velocity, v_phi, 0.5)
