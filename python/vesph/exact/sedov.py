"""The self-similar Sedov–Taylor point blast in a uniform, cold medium.

Energy E is released at the origin of a medium of density rho0 and zero
pressure; the shock is at R(t) = xi0 (E t^2 / rho0)^(1/(nu+2)) for nu = 1
(planar, the energy counts both sides), 2 (cylindrical) and 3 (spherical),
and moves at D = dR/dt = alpha R/t with alpha = 2/(nu+2).

Behind the shock, with lambda = r/R,

    v = D f(lambda),   rho = rho0 g(lambda),   P = rho0 D^2 h(lambda).

Putting these into the Euler equations with dD/dt = -(nu/2) D^2/R gives

    (f - lambda) g' + g (f' + (nu - 1) f / lambda) = 0           (mass)
    (f - lambda) f' + h'/g = (nu/2) f                              (momentum)
    (f - lambda) (h'/h - gamma g'/g) = nu                          (entropy)

solved here for (f', g', h') and integrated from the strong-shock jump
conditions f(1) = h(1) = 2/(gamma+1), g(1) = (gamma+1)/(gamma-1) inwards in
s = ln(lambda). The energy integral

    E = sigma_nu rho0 D^2 R^nu J,  J = int_0^1 (g f^2/2 + h/(gamma-1)) lambda^(nu-1) dlambda,

with sigma_nu = 2, 2 pi, 4 pi, then gives xi0 = (sigma_nu alpha^2 J)^(-1/(nu+2)).
This is a numerical integration of the similarity ODEs, not the closed form
of Sedov (1959) or Kamm & Timmes (2007); it matches the tabulated xi0 to
better than 1e-5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["SedovSolution", "sedov", "xi0"]

_SIGMA = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}


def _rhs(s, y, nu, gamma):
    """d/ds of (f, ln g, ln h, J, K) with s = ln(lambda); J (energy) and K (mass) integrate inwards
    from lambda = 1."""
    f, lg, lh, _, _ = y
    lam = math.exp(s)
    g, h = math.exp(lg), math.exp(lh)
    w = f - lam
    q = h / g
    denom = w * w - gamma * q  # (f - lambda)^2 - c^2/D^2; negative everywhere behind the shock
    fp = (0.5 * nu * f * w - q * (nu - gamma * (nu - 1) * f / lam)) / denom
    gp_over_g = -(fp + (nu - 1) * f / lam) / w
    hp_over_h = nu / w + gamma * gp_over_g
    dJ = (0.5 * g * f * f + h / (gamma - 1.0)) * lam ** (nu - 1)
    # d/ds = lambda d/dlambda; J accumulates -dJ/ds as s decreases, so dJ/ds = -lambda * integrand
    return [lam * fp, lam * gp_over_g, lam * hp_over_h, -lam * dJ, -lam * g * lam ** (nu - 1)]


@dataclass(frozen=True)
class SedovSolution:
    """The similarity profiles of one (nu, gamma), with xi0; evaluate with `profiles`."""

    nu: int
    gamma: float
    xi0: float
    lam: np.ndarray  # increasing, from lambda_min to 1
    f: np.ndarray
    g: np.ndarray
    h: np.ndarray
    #: G(lambda) = int_0^lambda g l^(nu-1) dl (the sliver below lam[0] neglected): the mass inside
    #: lambda R is sigma_nu rho0 R^nu G, and G(1) = 1/nu (the shock has swept up all it passed)
    G: np.ndarray

    def shock_radius(self, t, E: float = 1.0, rho0: float = 1.0):
        """R(t) = xi0 (E t^2 / rho0)^(1/(nu+2))."""
        return self.xi0 * (E * np.asarray(t, dtype=float) ** 2 / rho0) ** (1.0 / (self.nu + 2))

    def shock_speed(self, t, E: float = 1.0, rho0: float = 1.0):
        """D = dR/dt = 2 R / ((nu+2) t)."""
        return 2.0 * self.shock_radius(t, E, rho0) / ((self.nu + 2) * t)

    def profiles(self, r, t, E: float = 1.0, rho0: float = 1.0, p0: float = 0.0) -> dict:
        """rho, v (radial), P and u at radii r and time t > 0; the unshocked medium outside R(t)
        is (rho0, 0, p0). Below the innermost tabulated lambda the central values are held."""
        if t <= 0:
            raise ValueError(f"the Sedov solution needs t > 0, got {t}")
        r = np.abs(np.asarray(r, dtype=float))
        R = float(self.shock_radius(t, E, rho0))
        D = float(self.shock_speed(t, E, rho0))
        lam = r / R
        inside = lam < 1.0
        li = np.clip(lam[inside], self.lam[0], 1.0)
        rho = np.full(r.shape, rho0)
        v = np.zeros(r.shape)
        p = np.full(r.shape, float(p0))
        rho[inside] = rho0 * np.exp(np.interp(np.log(li), np.log(self.lam), np.log(self.g)))
        # f -> lambda/gamma at the centre: interpolate f/lambda, which stays smooth
        v[inside] = D * lam[inside] * np.interp(np.log(li), np.log(self.lam), self.f / self.lam)
        p[inside] = np.maximum(rho0 * D * D * np.interp(np.log(li), np.log(self.lam), self.h), p0)
        return {"rho": rho, "v": v, "p": p, "u": p / ((self.gamma - 1.0) * rho), "R": R}

    def mass_inside(self, r, t, E: float = 1.0, rho0: float = 1.0) -> np.ndarray:
        """Mass within radius r at time t, in units of sigma_nu (the full sphere's solid angle:
        2, 2 pi, 4 pi): rho0 R^nu G(r/R) inside the shock and rho0 r^nu / nu outside it."""
        r = np.abs(np.asarray(r, dtype=float))
        R = float(self.shock_radius(t, E, rho0))
        lam = np.minimum(r / R, 1.0)
        inside = rho0 * R**self.nu * np.interp(lam, self.lam, self.G, left=0.0)
        return np.where(r < R, inside, rho0 * r**self.nu / self.nu)

    def lagrangian_radius(self, r0, t, E: float = 1.0, rho0: float = 1.0) -> np.ndarray:
        """Where the gas initially at radius r0 is at time t: the radius enclosing the same mass."""
        r0 = np.abs(np.asarray(r0, dtype=float))
        R = float(self.shock_radius(t, E, rho0))
        G = self.G
        target = (np.minimum(r0, R) / R) ** self.nu / self.nu
        lam = np.interp(target, G, self.lam)
        return np.where(r0 < R, lam * R, r0)


@lru_cache(maxsize=32)
def sedov(nu: int, gamma: float, lam_min: float = 1e-3) -> SedovSolution:
    """The Sedov–Taylor solution for dimension nu in {1, 2, 3} and adiabatic index gamma > 1."""
    if nu not in _SIGMA:
        raise ValueError(f"the Sedov solution is for nu = 1, 2 or 3 dimensions, got {nu}")
    if not gamma > 1.0:
        raise ValueError(f"gamma must exceed 1, got {gamma}")
    from scipy.integrate import solve_ivp  # here, not at import: scipy costs the CLI ~0.3 s to start

    gp1, gm1 = gamma + 1.0, gamma - 1.0
    y0 = [2.0 / gp1, math.log(gp1 / gm1), math.log(2.0 / gp1), 0.0, 0.0]
    s_end = math.log(lam_min)
    sol = solve_ivp(_rhs, (0.0, s_end), y0, args=(nu, gamma), method="DOP853", rtol=1e-11, atol=1e-13,
                    dense_output=True)
    if not sol.success:
        raise RuntimeError(f"Sedov similarity integration failed for nu={nu}, gamma={gamma}: {sol.message}")
    J = sol.y[3, -1]
    # the remaining sliver 0 < lambda < lam_min holds only (h_c/(gamma-1)) lam_min^nu / nu of J
    J += math.exp(sol.y[2, -1]) / gm1 * lam_min**nu / nu
    alpha = 2.0 / (nu + 2.0)
    x0 = (_SIGMA[nu] * alpha * alpha * J) ** (-1.0 / (nu + 2.0))
    s = np.linspace(s_end, 0.0, 2001)
    y = sol.sol(s)
    return SedovSolution(nu=nu, gamma=float(gamma), xi0=float(x0), lam=np.exp(s), f=y[0], g=np.exp(y[1]),
                         h=np.exp(y[2]), G=y[4, 0] - y[4])


def xi0(nu: int, gamma: float) -> float:
    """The dimensionless shock-radius constant xi0(nu, gamma)."""
    return sedov(nu, float(gamma)).xi0
