"""Exact Riemann solver for the 1-D Euler equations of an ideal gas.

Follows Toro, *Riemann Solvers and Numerical Methods for Fluid Dynamics*
(3rd ed.), chapter 4: pressure functions f_K(p) (4.6)-(4.8), Newton-Raphson
iteration for p* (section 4.3.2), star velocity (4.9), and sampling of the
complete wave pattern (section 4.5). Primitive variables are (rho, v, p); the
equation of state is p = (gamma - 1) rho u with u the specific internal energy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["State", "StarRegion", "RiemannProblem", "riemann_sample"]

_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class State:
    """Primitive state (density rho, velocity v, pressure p) on one side of the discontinuity."""

    rho: float
    v: float
    p: float


@dataclass(frozen=True)
class StarRegion:
    """Star-region solution: p*, v*, densities each side of the contact, wave types and speeds."""

    p: float
    v: float
    rho_left: float
    rho_right: float
    left_wave: str  # "shock" or "rarefaction"
    right_wave: str
    left_speeds: tuple  # (shock speed,) or (head, tail) of the rarefaction
    right_speeds: tuple


def _check_state(s: State, side: str) -> None:
    """Raise ValueError if a state has non-finite values or non-positive density/pressure."""
    for name, val in (("density rho", s.rho), ("velocity v", s.v), ("pressure p", s.p)):
        if not math.isfinite(val):
            raise ValueError(f"{side} {name} must be finite, got {val!r}")
    if s.rho <= 0.0:
        raise ValueError(f"{side} density rho must be positive, got {s.rho!r}")
    if s.p <= 0.0:
        raise ValueError(f"{side} pressure p must be positive, got {s.p!r}")


def _pressure_function(p: float, s: State, a: float, g: float):
    """Return f_K(p) and f_K'(p) for side K; Toro (4.6)-(4.8), derivatives section 4.3.1."""
    if p > s.p:  # shock branch, with A_K = 2/((g+1) rho_K), B_K = (g-1)/(g+1) p_K (4.8)
        A = 2.0 / ((g + 1.0) * s.rho)
        B = (g - 1.0) / (g + 1.0) * s.p
        q = math.sqrt(A / (p + B))
        return (p - s.p) * q, q * (1.0 - 0.5 * (p - s.p) / (p + B))
    # rarefaction branch (isentropic)
    r = (p / s.p) ** ((g - 1.0) / (2.0 * g))
    return 2.0 * a / (g - 1.0) * (r - 1.0), (p / s.p) ** (-(g + 1.0) / (2.0 * g)) / (s.rho * a)


def _initial_guess(L: State, R: State, aL: float, aR: float, g: float) -> float:
    """Adaptive starting value for p*: PVRS, two-rarefaction or two-shock guess (Toro section 4.3.2)."""
    pmin, pmax = min(L.p, R.p), max(L.p, R.p)
    p_pv = 0.5 * (L.p + R.p) - 0.125 * (R.v - L.v) * (L.rho + R.rho) * (aL + aR)
    p_pv = max(p_pv, 0.0)
    if pmax / pmin <= 2.0 and pmin <= p_pv <= pmax:
        return p_pv
    if p_pv < pmin:  # two-rarefaction guess (exact if both waves are rarefactions)
        z = (g - 1.0) / (2.0 * g)
        num = aL + aR - 0.5 * (g - 1.0) * (R.v - L.v)
        return (num / (aL / L.p ** z + aR / R.p ** z)) ** (1.0 / z)
    # two-shock guess, evaluated at the PVRS estimate
    gL = math.sqrt(2.0 / ((g + 1.0) * L.rho) / (p_pv + (g - 1.0) / (g + 1.0) * L.p))
    gR = math.sqrt(2.0 / ((g + 1.0) * R.rho) / (p_pv + (g - 1.0) / (g + 1.0) * R.p))
    return (gL * L.p + gR * R.p - (R.v - L.v)) / (gL + gR)


class RiemannProblem:
    """Exact solution of the Riemann problem with left state for x < x0 and right state for x > x0 at t = 0."""

    TOL = 1e-12
    MAX_ITER = 200

    def __init__(self, left: State, right: State, gamma: float, x0: float = 0.0):
        """Validate the data and solve for the star region once (relative tolerance 1e-12 on p*)."""
        if not (math.isfinite(gamma) and gamma > 1.0):
            raise ValueError(f"gamma must be > 1, got {gamma!r}")
        _check_state(left, "left")
        _check_state(right, "right")
        self.left, self.right = left, right
        self.gamma, self.x0 = float(gamma), float(x0)
        g = self.gamma
        self.aL = math.sqrt(g * left.p / left.rho)
        self.aR = math.sqrt(g * right.p / right.rho)
        # pressure positivity condition, Toro section 4.3.1: vacuum if (du)_crit <= du
        du_crit = 2.0 * (self.aL + self.aR) / (g - 1.0)
        if du_crit <= right.v - left.v:
            raise ValueError(
                "initial data generate a vacuum: pressure positivity condition "
                f"violated (v_R - v_L = {right.v - left.v:g} >= {du_crit:g})")
        self.star = self._solve()

    def _solve(self) -> StarRegion:
        """Newton-Raphson for f(p) = f_L + f_R + (v_R - v_L) = 0 (Toro (4.5), section 4.3.2), then (4.9)."""
        L, R, g, aL, aR = self.left, self.right, self.gamma, self.aL, self.aR
        du = R.v - L.v
        p = _initial_guess(L, R, aL, aR, g)
        if not p > 0.0:  # guard against an underflowed or negative guess
            p = self.TOL * min(L.p, R.p)
        for _ in range(self.MAX_ITER):
            fL, dL = _pressure_function(p, L, aL, g)
            fR, dR = _pressure_function(p, R, aR, g)
            f = fL + fR + du
            if abs(f) <= 8.0 * _EPS * (abs(fL) + abs(fR) + abs(du)):
                break  # residual at round-off level (limits accuracy only near vacuum)
            p_new = p - f / (dL + dR)
            if p_new <= 0.0:  # overshoot past zero (f is concave): restart close to 0
                p_new = self.TOL * p
                if p_new == 0.0:
                    raise ValueError("p* underflows to zero: data too close to vacuum generation")
            change = 2.0 * abs(p_new - p) / (p_new + p)
            p = p_new
            if change <= self.TOL:
                break
        else:
            raise RuntimeError("Newton iteration for p* did not converge")
        fL, _ = _pressure_function(p, L, aL, g)
        fR, _ = _pressure_function(p, R, aR, g)
        v = 0.5 * (L.v + R.v) + 0.5 * (fR - fL)  # Toro (4.9)
        gm = (g - 1.0) / (g + 1.0)
        sides = []
        for s, a, sign in ((L, aL, -1.0), (R, aR, 1.0)):
            pr = p / s.p
            if p > s.p:  # shock: density and speed, Toro section 4.5.1 / 4.5.2
                rho = s.rho * (pr + gm) / (gm * pr + 1.0)
                S = s.v + sign * a * math.sqrt((g + 1.0) / (2.0 * g) * pr + (g - 1.0) / (2.0 * g))
                sides.append(("shock", rho, (S,)))
            else:  # rarefaction: isentropic density, head and tail speeds
                rho = s.rho * pr ** (1.0 / g)
                a_star = a * pr ** ((g - 1.0) / (2.0 * g))
                sides.append(("rarefaction", rho, (s.v + sign * a, v + sign * a_star)))
        (lw, rl, ls), (rw, rr, rs) = sides
        return StarRegion(p=p, v=v, rho_left=rl, rho_right=rr, left_wave=lw, right_wave=rw,
                          left_speeds=ls, right_speeds=rs)

    def _sample_side(self, s_xt, side: str):
        """Sample (rho, v, p) on one side of the contact for similarity variable s = (x-x0)/t (Toro section 4.5)."""
        g, st = self.gamma, self.star
        if side == "left":
            W, a, sign, wave, speeds, rho_s = self.left, self.aL, -1.0, st.left_wave, st.left_speeds, st.rho_left
        else:
            W, a, sign, wave, speeds, rho_s = self.right, self.aR, 1.0, st.right_wave, st.right_speeds, st.rho_right
        n = s_xt.shape
        rho = np.full(n, rho_s)
        v = np.full(n, st.v)
        p = np.full(n, st.p)
        # "outside" means beyond the outermost wave (initial state region)
        if wave == "shock":
            outside = sign * (s_xt - speeds[0]) > 0.0
            fan = np.zeros(n, dtype=bool)
        else:
            head, tail = speeds
            outside = sign * (s_xt - head) > 0.0
            fan = ~outside & (sign * (s_xt - tail) > 0.0)
        rho[outside], v[outside], p[outside] = W.rho, W.v, W.p
        if fan.any():  # inside the fan: Toro section 4.5.1 (left) / 4.5.2 (right)
            sf = s_xt[fan]
            c = 2.0 / (g + 1.0) - sign * (g - 1.0) / ((g + 1.0) * a) * (W.v - sf)
            rho[fan] = W.rho * c ** (2.0 / (g - 1.0))
            v[fan] = 2.0 / (g + 1.0) * (-sign * a + 0.5 * (g - 1.0) * W.v + sf)
            p[fan] = W.p * c ** (2.0 * g / (g - 1.0))
        return rho, v, p

    def sample(self, x, t) -> dict:
        """Return {'rho','v','p','u'} arrays at positions x and time t (t == 0 gives the initial step;
        x < x0 is left)."""
        x = np.asarray(x, dtype=float)
        t = float(t)
        if t < 0.0:
            raise ValueError(f"time t must be >= 0, got {t!r}")
        if t == 0.0:
            is_left = x < self.x0
            rho = np.where(is_left, self.left.rho, self.right.rho)
            v = np.where(is_left, self.left.v, self.right.v)
            p = np.where(is_left, self.left.p, self.right.p)
        else:
            s_xt = np.atleast_1d((x - self.x0) / t)
            rl, vl, pl = self._sample_side(s_xt, "left")
            rr, vr, pr = self._sample_side(s_xt, "right")
            is_left = s_xt <= self.star.v
            rho = np.where(is_left, rl, rr).reshape(x.shape)
            v = np.where(is_left, vl, vr).reshape(x.shape)
            p = np.where(is_left, pl, pr).reshape(x.shape)
        u = p / ((self.gamma - 1.0) * rho)
        return {"rho": rho, "v": v, "p": p, "u": u}

    def wave_speeds(self) -> tuple:
        """(slowest, fastest) signal speed of the solution: the left and right shocks, or the heads of
        the rarefactions (the outermost edges of the wave pattern)."""
        return float(self.star.left_speeds[0]), float(self.star.right_speeds[0])

    def shock_positions(self, t) -> dict:
        """Return {'left': x, 'right': x} positions of the shocks at time t, None for a rarefaction."""
        st = self.star
        pos: dict = {}
        for key, wave, speeds in (("left", st.left_wave, st.left_speeds), ("right", st.right_wave, st.right_speeds)):
            pos[key] = self.x0 + speeds[0] * float(t) if wave == "shock" else None
        return pos


def riemann_sample(left: State, right: State, gamma: float, x, t, x0: float = 0.0) -> dict:
    """Return {'rho','v','p','u'} of the exact Riemann solution at (x, t); convenience wrapper of RiemannProblem."""
    return RiemannProblem(left, right, gamma, x0).sample(x, t)
