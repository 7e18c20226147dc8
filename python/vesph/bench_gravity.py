"""`vesph bench --gravity`: the self-gravity tree's accuracy and cost.

1. **Accuracy** on a Plummer sphere (a = M = G = 1, softening gravity.softening's problem default),
   against direct summation: the median, 99th percentile and largest relative force error
   |a_tree - a_direct| / |a_direct| for each geometric opening angle θ, and for each tolerance α of
   the relative criterion (walked against the field of the geometric pass at the default θ, as a
   run's passes are walked against the last one), with the seconds per pass and the particles per
   second per core; for each `gravity.method` (fmm: cell-cell expansions above the groups; tree:
   every group walks the whole tree).
2. **Cost against hydro**: one gravity pass at the defaults, by each method, against one disph hydro
   step, on the same particles (an Evrard sphere), in one process.
"""

from __future__ import annotations

import time

import numpy as np

from . import _engine
from .problems import selfgravity

THETAS = (0.25, 0.35, 0.5, 0.7)
ALPHAS = (2.5e-4, 5e-4, 1e-3, 2e-3)
METHODS = ("fmm", "tree")


def defaults() -> dict:
    """The engine's gravity defaults (its settings table)."""
    return {d["name"]: d["default"] for d in _engine.settings() if d["name"].startswith("gravity.")}


def plummer_points(n: int, seed: int = 7):
    """n points of a Plummer sphere drawn at random within 99.9% of its mass, equal masses 1/n."""
    rng = np.random.default_rng(seed)
    r = selfgravity.plummer_radius(0.999 * rng.random(n) + 1e-9)
    d = rng.normal(size=(n, 3))
    return r[:, None] * d / np.sqrt((d**2).sum(axis=1))[:, None], np.full(n, 1.0 / n)


def _errors(acc: np.ndarray, exact: np.ndarray) -> dict:
    e = np.sqrt(((acc - exact) ** 2).sum(axis=1) / (exact**2).sum(axis=1))
    return {"median": float(np.median(e)), "p99": float(np.percentile(e, 99)), "max": float(e.max())}


def accuracy(n: int, threads: int) -> dict:
    """The accuracy table (see the module docstring)."""
    eps = selfgravity.SOFTENING
    d = defaults()
    x, m = plummer_points(n)
    field = dict(g=1.0, softening=eps, threads=threads)
    exact, _, t_direct = _engine.gravity_field(x, m, opening_angle=0.0, **field)
    rows = []
    for method in METHODS:
        for theta in THETAS:
            acc, _, sec = _engine.gravity_field(x, m, opening_angle=theta, method=method, **field)
            rows.append({"method": method, "criterion": f"geometric theta = {theta:g}", "seconds": sec,
                         **_errors(acc, exact)})
    first, _, _ = _engine.gravity_field(x, m, opening_angle=d["gravity.opening_angle"],
                                        method=d["gravity.method"], **field)
    for method in METHODS:
        for alpha in ALPHAS:
            acc, _, sec = _engine.gravity_field(x, m, opening_angle=d["gravity.opening_angle"], method=method,
                                                force_accuracy=alpha, previous=first, **field)
            rows.append({"method": method, "criterion": f"relative alpha = {alpha:g}", "seconds": sec,
                         **_errors(acc, exact)})
    cores = threads or _cores()
    for r in rows:
        r["particles_per_s_per_core"] = n / (r["seconds"] * cores)
        r["default"] = r["method"] == d["gravity.method"] and r["criterion"] in (
            f"geometric theta = {d['gravity.opening_angle']:g}", f"relative alpha = {d['gravity.force_accuracy']:g}")
    return {"n": n, "threads": threads, "softening": eps, "direct_seconds": t_direct, "rows": rows}


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0))


def against_hydro(resolution: int, threads: int, steps: int = 2) -> dict:
    """Seconds of one gravity pass at the defaults (the relative criterion, against the first pass's
    field), by each method, and of one disph hydro step without gravity, on the Evrard sphere at
    `resolution`; the ratio is the default method's."""
    from .simulation import Simulation

    p = selfgravity.evrard(resolution=resolution)
    d = defaults()
    field = dict(g=1.0, softening=selfgravity.SOFTENING, threads=threads)
    first, _, t_first = _engine.gravity_field(p.positions, p.masses, opening_angle=d["gravity.opening_angle"],
                                              method=d["gravity.method"], **field)
    t_pass = {}
    for method in METHODS:
        _, _, t_pass[method] = _engine.gravity_field(p.positions, p.masses, opening_angle=d["gravity.opening_angle"],
                                                     force_accuracy=d["gravity.force_accuracy"], previous=first,
                                                     method=method, **field)
    sim = Simulation(p.positions, p.velocities, p.masses, p.internal_energies, box=(p.box_lo, p.box_hi),
                     periodic=False, **{"hydro.gamma": p.gamma, "scheme.name": "disph", "run.threads": threads})
    sim.step()  # the first step, unmeasured
    clock = time.perf_counter()
    for _ in range(steps):
        sim.step()
    t_hydro = (time.perf_counter() - clock) / steps
    default = t_pass[d["gravity.method"]]
    return {"n": len(p.masses), "threads": threads, "method": d["gravity.method"], "gravity_first_pass": t_first,
            "gravity_pass": default, "gravity_pass_by_method": t_pass, "hydro_step": t_hydro,
            "ratio": default / t_hydro}


def format_report(acc: dict, cost: dict) -> str:
    lines = [f"Plummer sphere, N = {acc['n']}, softening {acc['softening']}, {acc['threads'] or 'all'} threads; "
             f"direct summation {acc['direct_seconds']:.2f} s",
             "",
             "| method | criterion | median error | 99th percentile | largest | s per pass | particles/s/core |",
             "|---|---|---|---|---|---|---|"]
    for r in acc["rows"]:
        mark = " (default)" if r["default"] else ""
        lines.append(f"| {r['method']} | {r['criterion']}{mark} | {r['median']:.2e} | {r['p99']:.2e} | "
                     f"{r['max']:.2e} | {r['seconds']:.3f} | {r['particles_per_s_per_core']:.3g} |")
    others = ", ".join(f"{m} {t:.3f} s" for m, t in cost["gravity_pass_by_method"].items() if m != cost["method"])
    lines += ["", f"Evrard sphere, N = {cost['n']}, {cost['threads'] or 'all'} threads: one gravity pass "
              f"{cost['gravity_pass']:.3f} s by {cost['method']} ({others}; the first, geometric, "
              f"{cost['gravity_first_pass']:.3f} s), one disph hydro step {cost['hydro_step']:.3f} s: "
              f"gravity / hydro = {cost['ratio']:.2f}"]
    return "\n".join(lines)
