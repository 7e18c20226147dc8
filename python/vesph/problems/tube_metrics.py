"""Metrics of the Riemann shock tubes ("sod", "strong-shock"): profile errors against the exact solution."""

from __future__ import annotations

import math
import warnings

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


def sod_metrics(arrays: dict, time: float, problem) -> dict:
    """L1 errors of rho, v_x and P over |x| < 0.5."""
    return tube_l1(arrays, time, problem)


def strong_shock_metrics(arrays: dict, time: float, problem) -> dict:
    """L1 errors as for Sod, plus shock_position (see `shock_position`), shock_position_exact
    (S t with S the exact right shock speed, 23.5175 for Toro's test 3) and shock_position_error =
    measured - exact."""
    out = tube_l1(arrays, time, problem)
    star = _riemann(problem).star
    speed = float(star.right_speeds[0]) if star.right_wave == "shock" else math.nan
    xs = shock_position(arrays, time, problem)
    out.update(shock_position=xs, shock_position_exact=speed * time, shock_position_error=xs - speed * time)
    return out
