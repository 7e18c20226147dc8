"""A 1-D spherical reference solution of Evrard's (1988) collapse: a Lagrangian finite-difference
hydro code with self-gravity and artificial viscosity.

The gas sphere (G = M = R = 1, rho = 1 / (2 pi r), at rest, u = 0.05, gamma = 5/3) is cut into N
shells of equal mass on a staggered mesh: radii and velocities at the shell boundaries (nodes), density,
pressure and specific energy in the shells. Per step (kick-drift-kick, as vesph's own integrator):

    node i (mass m_i, the mass M_i inside it):
        dv_i/dt = -4 pi r_i^2 (P_i - P_(i-1)) / m_i - G M_i / r_i^2,     P = p + q (shell i outside r_i)
    shell j (mass dm):
        de_j/dt = -P_j dV_j/dt / dm,   p_j = (gamma - 1) rho_j e_j

with vacuum outside (P = 0 beyond the last node) and the centre fixed. A step is implicit midpoint
in time (second order): the nodes move with the mean of their old and new velocities, under the
step's mean pressures P = (p^n + p^(n+1)) / 2 + q^(n+1/2), found by ITERATIONS fixed-point passes
from the current state. The force is written over the step (the node's area 4 pi (r^2 + r r' + r'^2)
/ 3, gravity G M / (r r')) so that its work is exactly the pressures' P dV and minus the change of
the nodes' potential energy -G Σ M_i m_i / r_i: the total energy (kinetic, thermal, potential) is
conserved to round-off whatever the step. The viscosity is von Neumann & Richtmyer's quadratic term with a linear one,

    q_j = rho_j (C2 dv^2 + C1 c_j |dv|)   for dv < 0,   dv = v_(j+1) - v_j - (v̄_j / r̄_j)(r_(j+1) - r_j),

on the velocity jump less its homologous part: a uniform contraction (v ∝ r, the early free fall) is
no shock and is not heated (the idea of Schulz's 1964 tensor viscosity). The time step is
C_CFL min_j (r_(j+1) - r_j) / (c_j + 2 |dv_j|), and at most C_CFL min_i (r_i / |a_i|)^(1/2).

`reference(times, shells)` returns the profiles at the requested times and the energy histories;
`convergence` compares resolutions (the reference converges: `vesph validate` reports it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GAMMA = 5.0 / 3.0
U0 = 0.05
C2, C1 = 2.0, 0.3
CFL = 0.25
#: fixed-point iterations of a step's mean pressures
ITERATIONS = 3


@dataclass
class Profiles:
    """One time of the reference: at each shell its mid-mass radius, density, specific energy and
    pressure, and the velocity there (the mean of its nodes')."""

    time: float
    r: np.ndarray
    rho: np.ndarray
    v: np.ndarray
    u: np.ndarray
    p: np.ndarray
    mass: np.ndarray  # the mass inside each shell's mid-mass radius


def _initial(shells: int):
    m = np.arange(shells + 1) / shells                 # mass inside each node
    r = np.sqrt(m)                                     # M(<r) = r^2
    return r, np.zeros(shells + 1), np.full(shells, U0)


def reference(times, shells: int = 5000, g: float = 1.0):
    """The collapse with `shells` shells: (list of Profiles at `times`, the energy history
    {t, kinetic, thermal, potential} at every step)."""
    times = sorted(float(t) for t in times)
    n = shells
    dm = 1.0 / n
    r, v, e = _initial(n)
    inside = np.arange(n + 1) * dm                     # M_i
    node_mass = np.full(n + 1, dm)
    node_mass[-1] = 0.5 * dm                            # the outer node holds the outer half shell
    node_mass[0] = 0.5 * dm                             # (fixed at the centre)

    def volumes(r):
        return 4.0 / 3.0 * math.pi * np.diff(r**3)

    def viscosity(r, v, rho, c):
        rm = 0.5 * (r[1:] + r[:-1])
        vm = 0.5 * (v[1:] + v[:-1])
        dv = np.diff(v) - vm / rm * np.diff(r)
        dv = np.where(np.diff(v) < 0, np.minimum(dv, 0.0), 0.0)
        return rho * (C2 * dv**2 + C1 * c * np.abs(dv)), dv

    def acceleration(r, r1, pressure):
        # the force of the pressures over the step r -> r1, written so that the work it does is exactly
        # the pressures' work P dV and minus the change of the potential energy: the node's area
        # 4 pi (r^2 + r r1 + r1^2) / 3 (so that area (r1 - r) = the change of the volume inside it) and
        # gravity G M / (r r1) (so that its work is -G M m (1/r - 1/r1))
        outside = np.concatenate([pressure, [0.0]])    # P of the shell outside each node; vacuum past the last
        below = np.concatenate([[0.0], pressure])
        area = 4.0 * math.pi * (r**2 + r * r1 + r1**2) / 3.0
        a = np.zeros_like(r)
        a[1:] = -area[1:] * (outside[1:] - below[1:]) / node_mass[1:] - g * inside[1:] / (r[1:] * r1[1:])
        return a

    vol = volumes(r)
    rho = dm / vol
    p = (GAMMA - 1.0) * rho * e
    c = np.sqrt(GAMMA * p / rho)
    dv = np.zeros(n)
    a = acceleration(r, r, p)
    t = 0.0
    history = {"t": [], "kinetic": [], "thermal": [], "potential": []}

    def record():
        history["t"].append(t)
        history["kinetic"].append(float(0.5 * (node_mass * v**2).sum()))
        history["thermal"].append(float(e.sum() * dm))
        history["potential"].append(float(-(g * inside[1:] * node_mass[1:] / r[1:]).sum()))

    def snapshot():
        rm = np.cbrt(0.5 * (r[1:] ** 3 + r[:-1] ** 3))
        return Profiles(t, rm, rho.copy(), 0.5 * (v[1:] + v[:-1]), e.copy(), p.copy(),
                        (np.arange(n) + 0.5) * dm)

    record()
    out = []
    for t_out in times:
        while t < t_out:
            dt = CFL * np.min(np.diff(r) / (c + 2.0 * np.abs(dv)))
            dt = min(dt, CFL * float(np.sqrt(r[1:] / np.maximum(np.abs(a[1:]), 1e-300)).min()), t_out - t)
            # the step's mean pressures P = (p^n + p^(n+1)) / 2 + q^(n+1/2) by fixed-point iteration
            # from the current ones; the last iterate moves the nodes and does exactly P dV of work
            v1, r1 = v, r + dt * v
            for _ in range(ITERATIONS):
                vol1 = volumes(r1)
                if np.any(vol1 <= 0):
                    raise RuntimeError(f"Evrard reference: shells crossed at t = {t:.4g} ({n} shells)")
                rho1 = dm / vol1
                q, dv = viscosity(0.5 * (r + r1), 0.5 * (v + v1), 0.5 * (rho + rho1), c)
                dvol = vol1 - vol
                e1 = (e - (0.5 * p + q) * dvol / dm) / (1.0 + 0.5 * (GAMMA - 1.0) * rho1 * dvol / dm)
                pressure = 0.5 * (p + (GAMMA - 1.0) * rho1 * e1) + q
                a = acceleration(r, r1, pressure)
                v1 = v + dt * a
                v1[0] = 0.0
                r1 = r + 0.5 * dt * (v + v1)
            vol1 = volumes(r1)
            if np.any(vol1 <= 0):
                raise RuntimeError(f"Evrard reference: shells crossed at t = {t:.4g} ({n} shells)")
            e = e - pressure * (vol1 - vol) / dm
            if np.any(e <= 0):
                raise RuntimeError(f"Evrard reference: negative energy at t = {t:.4g} ({n} shells)")
            r, v, vol = r1, v1, vol1
            rho = dm / vol
            p = (GAMMA - 1.0) * rho * e
            c = np.sqrt(GAMMA * p / rho)
            t += dt
            record()
        out.append(snapshot())
    return out, {k: np.asarray(val) for k, val in history.items()}


def interpolate(profile: Profiles, radii: np.ndarray) -> dict:
    """The reference's rho, v (radial), u and p at `radii` (linear in r between shell centres; the
    innermost shell's values inside it, and zero density outside the last)."""
    r = np.asarray(radii, dtype=float)
    out = {}
    for k in ("rho", "v", "u", "p"):
        vals = getattr(profile, k)
        out[k] = np.interp(r, profile.r, vals, left=vals[0], right=0.0 if k in ("rho", "p") else vals[-1])
    return out


def l1_difference(a: Profiles, b: Profiles, quantity: str, r_max: float = 1.0) -> float:
    """The mass-weighted mean |a - b| of a quantity over a's shells inside r_max, relative to the
    mass-weighted mean |a| there: how far two resolutions of the reference differ."""
    inside = a.r < r_max
    other = interpolate(b, a.r[inside])[quantity]
    mine = getattr(a, quantity)[inside]
    return float(np.abs(mine - other).mean() / np.abs(mine).mean())
