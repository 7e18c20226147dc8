"""Small helpers shared by the problem generators and their metrics."""

from __future__ import annotations

import numpy as np

from .base import Problem


def lattice(lo, hi, counts) -> np.ndarray:
    """Cell-centred rectangular lattice: counts[k] points along axis k of the box [lo, hi),
    at lo + (i + 1/2) (hi - lo)/counts, so every point lies strictly inside the box."""
    lo = np.atleast_1d(np.asarray(lo, dtype=float))
    hi = np.atleast_1d(np.asarray(hi, dtype=float))
    axes = [lo[k] + (np.arange(n) + 0.5) * (hi[k] - lo[k]) / n for k, n in enumerate(counts)]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def min_image(d: np.ndarray, length) -> np.ndarray:
    """Periodic minimum-image separation(s) for period `length` (broadcasts)."""
    length = np.asarray(length, dtype=float)
    return d - length * np.round(d / length)


def volumes(arrays: dict) -> np.ndarray:
    """Particle volumes: the arrays' "volumes" if present, else m / rho."""
    if arrays.get("volumes") is not None:
        return np.asarray(arrays["volumes"], dtype=float)
    return np.asarray(arrays["masses"], dtype=float) / np.asarray(arrays["densities"], dtype=float)


def original_index(arrays: dict) -> np.ndarray:
    """Each particle's index in the initial conditions: the "ids" (0-based, the order the generator
    wrote them) if present, else the row number."""
    ids = arrays.get("ids")
    n = len(arrays["masses"])
    return np.arange(n) if ids is None else np.asarray(ids, dtype=np.int64)


def check_dim(name: str, dim: int, allowed) -> None:
    if dim not in allowed:
        raise ValueError(f"problem '{name}' is defined for dim in {tuple(allowed)}, got dim={dim}")


def u_from_p(p, rho, gamma: float) -> np.ndarray:
    """Specific internal energy of the ideal gas: u = P / ((gamma - 1) rho)."""
    return np.asarray(p, dtype=float) / ((gamma - 1.0) * np.asarray(rho, dtype=float))


def build(name, dim, positions, velocities, mass, u, lo, hi, gamma, **kw) -> Problem:
    """A Problem in a box periodic along every axis, with equal masses `mass` (or an array)."""
    positions = np.ascontiguousarray(positions, dtype=float)
    n = len(positions)
    masses = np.broadcast_to(np.asarray(mass, dtype=float), (n,)).copy()
    return Problem(
        name=name, dim=dim, positions=positions,
        velocities=np.ascontiguousarray(velocities, dtype=float),
        masses=masses, internal_energies=np.broadcast_to(np.asarray(u, dtype=float), (n,)).copy(),
        box_lo=np.asarray(lo, dtype=float).reshape(dim), box_hi=np.asarray(hi, dtype=float).reshape(dim),
        periodic=np.ones(dim, dtype=bool), gamma=gamma, **kw,
    )


def fields_from_arrays(positions: np.ndarray, rho, v, p, gamma: float, masses) -> dict:
    """An engine-like arrays dict built from given fields (for tests and for metrics of exact data)."""
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (n,)).copy()
    p = np.broadcast_to(np.asarray(p, dtype=float), (n,)).copy()
    m = np.broadcast_to(np.asarray(masses, dtype=float), (n,)).copy()
    return {
        "positions": positions, "velocities": np.asarray(v, dtype=float).reshape(positions.shape),
        "densities": rho, "pressures": p, "internal_energies": u_from_p(p, rho, gamma), "masses": m,
        "volumes": m / rho, "smoothing_lengths": 1.2348 * (m / rho) ** (1.0 / positions.shape[1]),
        "ids": np.arange(n, dtype=np.uint64),
    }


def exact_arrays(problem: Problem, t: float = 0.0) -> dict:
    """Engine-like arrays of the problem's particles carrying `problem.reference` at time t."""
    ref = problem.reference(problem.positions, t)
    return fields_from_arrays(problem.positions, ref["rho"], ref["v"], ref["p"], problem.gamma, problem.masses)
