"""Metrics of the Riemann shock tubes ("sod", "strong-shock"): profile errors against the exact solution."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..analysis import binned, profile_l1, tube_fields
from ..exact.riemann import RiemannProblem


def _riemann(problem) -> RiemannProblem:
    rp = problem.info.get("riemann") if problem.info else None
    if rp is None:
        raise ValueError(f"problem {problem.name}: no exact Riemann solution (problem.info['riemann'])")
    return rp


def seam_speeds(left, right, gamma) -> tuple:
    """(slowest, fastest) wave speeds of the periodic seam of a tube with states `left` | `right`:
    the mirrored Riemann problem, the right state on the left of it."""
    try:
        return RiemannProblem(right, left, gamma).wave_speeds()
    except ValueError:  # the seam opens a vacuum: two rarefactions, whose heads lead
        central = RiemannProblem(left, right, gamma)
        return right.v - central.aR, left.v + central.aL


def seam_time(problem) -> float:
    """When waves from the periodic tube's second interface reach the window |x| < problem.window.

    The tube's ends x = box_lo and box_hi are one point, where the right state meets the left one:
    a second Riemann problem, the mirror image (right state on its left). Its slowest wave leaves
    box_hi towards -x and its fastest leaves box_lo towards +x; the exact solution of the central
    interface alone holds in the window until the first of them arrives. inf for a tube that is
    not periodic along x, or with no Riemann solution."""
    rp = problem.info.get("riemann") if problem.info else None
    if rp is None or not bool(np.asarray(problem.periodic).reshape(-1)[0]):
        return math.inf
    slow, fast = seam_speeds(rp.left, rp.right, rp.gamma)
    lo, hi, w = float(problem.box_lo[0]), float(problem.box_hi[0]), float(problem.window)
    t = math.inf
    if slow < 0:
        t = min(t, (hi - w) / -slow)
    if fast > 0:
        t = min(t, (-w - lo) / fast)
    return t


def seam_warning(problem, time: float):
    """A one-line warning when the L1 window at `time` already holds waves of the tube's second
    interface (see `seam_time`), else None."""
    ts = seam_time(problem)
    if time <= ts:
        return None
    return (f"{problem.name} at t = {time:g}: waves from the periodic tube's second interface (x = ±"
            f"{float(problem.box_hi[0]):g}) reach the L1 window |x| < {problem.window:g} at t = {ts:.3g}, "
            f"so the L1 errors are against the wrong reference (one interface only); keep time.end <= {ts:.3g}")


def tube_l1(arrays: dict, time: float, problem) -> dict:
    """l1_rho, l1_v, l1_p: mean over particles with |x| < problem.window of |q_i - q_exact(x_i, t)|;
    warns when waves of the tube's second interface have reached the window (`seam_warning`)."""
    message = seam_warning(problem, time)
    if message:
        warnings.warn(message, stacklevel=2)
    f = tube_fields(arrays)
    l1 = profile_l1(f["x"], f, problem.exact(f["x"], time), problem.window)
    return {"l1_rho": l1["rho"], "l1_v": l1["v"], "l1_p": l1["p"]}


def shock_position(arrays: dict, time: float, problem) -> float:
    """x of the steepest density fall (rise towards the shocked gas) between the exact contact and
    the window edge x = problem.window (beyond it lie the waves of the periodic box's second interface).

    1-D: between consecutive particles sorted by x (the midpoint of the steepest pair). 2-D/3-D: the
    density is first averaged in x-bins half the median smoothing length wide."""
    x = np.asarray(arrays["positions"], dtype=float)[:, 0]
    rho = np.asarray(arrays["densities"], dtype=float)
    x_contact = _riemann(problem).star.v * time
    right = (x > x_contact) & (x < problem.window)
    xs, rs = x[right], rho[right]
    if problem.dim > 1:
        dxb = 0.5 * float(np.median(arrays["smoothing_lengths"]))
        edges = np.arange(x_contact, xs.max() + dxb, dxb)
        xs, rs = binned(xs, rs, edges)
        ok = np.isfinite(rs)
        xs, rs = xs[ok], rs[ok]
    order = np.argsort(xs)
    xs, rs = xs[order], rs[order]
    if len(xs) < 2:
        return float("nan")
    grad = np.diff(rs) / np.maximum(np.diff(xs), 1e-300)
    k = int(np.argmin(grad))
    return float(0.5 * (xs[k] + xs[k + 1]))


#: the star regions, left and right of the contact, that `plateau_metrics` measures
PLATEAUS = ("star_left", "star_right")
#: a plateau is shrunk on each side by max(PLATEAU_FRACTION x its width, PLATEAU_SPACINGS x the
#: particle spacing of its exact density)
PLATEAU_FRACTION = 0.2
PLATEAU_SPACINGS = 4
#: a plateau with fewer particles than this gives NaN means and errors
PLATEAU_MIN_PARTICLES = 3


@dataclass(frozen=True)
class Plateau:
    """One constant region of the exact solution between two waves: its name, its extent
    lo < x < hi at time t inside the window (before shrinking), the interval measured (lo and hi
    moved inwards by `margin`), and its exact state with its sound speed."""

    name: str
    lo: float
    hi: float
    margin: float
    rho: float
    v: float
    p: float
    c: float

    @property
    def inner(self) -> tuple:
        return self.lo + self.margin, self.hi - self.margin


def plateaus(problem, time: float, masses=None) -> list:
    """The star regions of the exact Riemann solution at `time` that lie (clipped) in the window
    |x| < problem.window: star_left from the left wave's trailing edge (the shock, or the
    rarefaction's tail) to the contact, star_right from the contact to the right wave's trailing
    edge. Each is shrunk on both sides by max(PLATEAU_FRACTION x its width, PLATEAU_SPACINGS x
    (m / rho*)^(1/dim)), the particle spacing at its exact density rho* for the median mass m of
    `masses` (the fraction alone without masses): clear of the smeared waves at its ends. A region
    with no width in the window (t = 0, or outside it) is left out."""
    rp = _riemann(problem)
    st, t, w = rp.star, float(time), float(problem.window)
    if not t > 0:
        return []
    x0 = rp.x0
    edges = {"star_left": (x0 + st.left_speeds[-1] * t, x0 + st.v * t, st.rho_left),
             "star_right": (x0 + st.v * t, x0 + st.right_speeds[-1] * t, st.rho_right)}
    m = float(np.median(masses)) if masses is not None and len(masses) else None
    out = []
    for name in PLATEAUS:
        lo, hi, rho = edges[name]
        lo, hi = max(lo, -w), min(hi, w)
        if not hi > lo:
            continue
        margin = PLATEAU_FRACTION * (hi - lo)
        if m is not None:
            margin = max(margin, PLATEAU_SPACINGS * (m / rho) ** (1.0 / problem.dim))
        c = math.sqrt(rp.gamma * st.p / rho)
        out.append(Plateau(name, lo, hi, margin, rho, st.v, st.p, c))
    return out


def plateau_metrics(arrays: dict, time: float, problem) -> dict:
    """Mean rho, v_x and P over the particles of each plateau (see `plateaus`) against its exact
    state, for the regions star_left and star_right:

    - plateau_rho_REGION, plateau_v_REGION, plateau_p_REGION: the means over the particles with
      x inside the shrunk region (the scheme's densities and pressures, v the x velocity);
    - plateau_rho_error_REGION = mean / rho* - 1, plateau_p_error_REGION = mean / P* - 1 and
      plateau_v_error_REGION = (mean - v*) / max(|v*|, c*), with c* = sqrt(gamma P* / rho*) the
      region's sound speed (so that a contact at rest, v* = 0, has a defined error);
    - plateau_particles_REGION: how many particles were averaged (0 for a region not in the window);
      fewer than PLATEAU_MIN_PARTICLES give NaN means and errors;
    - plateau_particles: the smallest of those counts, and plateau_max_error: the largest absolute
      error over every region and quantity (NaN when any region in the window is NaN, or none is).

    The margins use the arrays' masses (else the problem's)."""
    f = tube_fields(arrays)
    x = np.asarray(f["x"], dtype=float)
    masses = arrays.get("masses", getattr(problem, "masses", None))
    found = {pl.name: pl for pl in plateaus(problem, time, None if masses is None else np.asarray(masses, float))}
    nan = float("nan")
    out, counts, errors = {}, [], []
    for name in PLATEAUS:
        pl = found.get(name)
        n = 0
        means = {"rho": nan, "v": nan, "p": nan}
        if pl is not None:
            a, b = pl.inner
            sel = (x > a) & (x < b)
            n = int(sel.sum())
            if n >= PLATEAU_MIN_PARTICLES:
                means = {q: float(np.mean(np.asarray(f[q], dtype=float)[sel])) for q in means}
        if pl is None:
            err = {"rho": nan, "v": nan, "p": nan}
        else:
            err = {"rho": means["rho"] / pl.rho - 1.0, "v": (means["v"] - pl.v) / max(abs(pl.v), pl.c),
                   "p": means["p"] / pl.p - 1.0}
            counts.append(n)
            errors += [abs(e) for e in err.values()]
        for q in ("rho", "v", "p"):
            out[f"plateau_{q}_{name}"] = means[q]
            out[f"plateau_{q}_error_{name}"] = err[q]
        out[f"plateau_particles_{name}"] = n
    out["plateau_particles"] = min(counts) if counts else 0
    out["plateau_max_error"] = max(errors) if errors and all(math.isfinite(e) for e in errors) else nan
    return out


def sod_metrics(arrays: dict, time: float, problem) -> dict:
    """L1 errors of rho, v_x and P over |x| < 0.5."""
    return tube_l1(arrays, time, problem)


def strong_shock_metrics(arrays: dict, time: float, problem) -> dict:
    """L1 errors as for Sod, plus shock_position (see `shock_position`), shock_position_exact
    (S t with S the exact right shock speed, 23.5175 for Toro's test 3), shock_position_error =
    measured - exact, and the plateau means and errors of `plateau_metrics`."""
    out = tube_l1(arrays, time, problem)
    star = _riemann(problem).star
    speed = float(star.right_speeds[0]) if star.right_wave == "shock" else math.nan
    xs = shock_position(arrays, time, problem)
    out.update(shock_position=xs, shock_position_exact=speed * time, shock_position_error=xs - speed * time)
    out.update(plateau_metrics(arrays, time, problem))
    return out
