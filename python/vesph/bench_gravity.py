"""`vesph bench --gravity`: the self-gravity tree's accuracy and cost.

1. **Accuracy** on a Plummer sphere (a = M = G = 1, softening gravity.softening's problem default),
   against direct summation: the median, 99th percentile and largest relative force error
   |a_tree - a_direct| / |a_direct| for each geometric opening angle θ, and for each tolerance α of
   the relative criterion (walked against the field of the geometric pass at the default θ, as a
   run's passes are walked against the last one), with the seconds per pass and the particles per
   second per core, and the net force |Σ m a| / Σ m |a| (zero for forces that come in pairs); for
   each `gravity.method` (fmm: one-sided cell-cell expansions above the groups; mutual: every node
   pair decided once for both, Dehnen's symmetric method; tree: every group walks the whole tree).
2. **Cost against hydro**: one gravity pass at the defaults, by each method, against one disph hydro
   step, on the same particles (an Evrard sphere), in one process.
3. **Scaling** (`--scaling`): one pass at the defaults on Evrard spheres of 10^4 to 10^7 particles,
   with the problems' fixed softening and with one that shrinks with the particle spacing, with its
   cost per particle, that cost over log2 N, and the terms summed per particle and per second per
   core.

A term ("interaction") is one particle pair, one node's multipole at a particle, or one node's
multipole added to a cell's expansion (the engine's counts; `_engine.gravity_field`).
"""

from __future__ import annotations

import time

import numpy as np

from . import _engine
from .problems import selfgravity

THETAS = (0.25, 0.35, 0.5, 0.7)
ALPHAS = (2.5e-4, 5e-4, 1e-3, 2e-3)
METHODS = ("fmm", "mutual", "tree")
# lattice points per side of the Evrard spheres of --scaling: 1.0e4, 1.0e5, 1.0e6, 1.0e7 particles
SCALING_RESOLUTIONS = (27, 58, 124, 268)


def defaults() -> dict:
    """The engine's gravity defaults (its settings table)."""
    return {d["name"]: d["default"] for d in _engine.settings() if d["name"].startswith("gravity.")}


def plummer_points(n: int, seed: int = 7):
    """n points of a Plummer sphere drawn at random within 99.9% of its mass, equal masses 1/n."""
    rng = np.random.default_rng(seed)
    r = selfgravity.plummer_radius(0.999 * rng.random(n) + 1e-9)
    d = rng.normal(size=(n, 3))
    return r[:, None] * d / np.sqrt((d**2).sum(axis=1))[:, None], np.full(n, 1.0 / n)


def net_force(acc: np.ndarray, m: np.ndarray) -> float:
    """|Σ m a| / Σ m |a|: the linear momentum a pass adds, relative to its scale."""
    return float(np.linalg.norm((m[:, None] * acc).sum(axis=0)) / (m * np.linalg.norm(acc, axis=1)).sum())


def _errors(acc: np.ndarray, exact: np.ndarray, m: np.ndarray) -> dict:
    e = np.sqrt(((acc - exact) ** 2).sum(axis=1) / (exact**2).sum(axis=1))
    return {"median": float(np.median(e)), "p99": float(np.percentile(e, 99)), "max": float(e.max()),
            "net_force": net_force(acc, m)}


def accuracy(n: int, threads: int) -> dict:
    """The accuracy table (see the module docstring)."""
    eps = selfgravity.SOFTENING
    d = defaults()
    x, m = plummer_points(n)
    field = dict(g=1.0, softening=eps, threads=threads)
    exact, _, t_direct, _ = _engine.gravity_field(x, m, opening_angle=0.0, **field)
    rows = []
    for method in METHODS:
        for theta in THETAS:
            acc, _, sec, terms = _engine.gravity_field(x, m, opening_angle=theta, method=method, **field)
            rows.append({"method": method, "criterion": f"geometric theta = {theta:g}", "seconds": sec,
                         "terms": terms, **_errors(acc, exact, m)})
    first, _, _, _ = _engine.gravity_field(x, m, opening_angle=d["gravity.opening_angle"],
                                           method=d["gravity.method"], **field)
    for method in METHODS:
        for alpha in ALPHAS:
            acc, _, sec, terms = _engine.gravity_field(x, m, opening_angle=d["gravity.opening_angle"],
                                                       method=method, force_accuracy=alpha, previous=first,
                                                       **field)
            rows.append({"method": method, "criterion": f"relative alpha = {alpha:g}", "seconds": sec,
                         "terms": terms, **_errors(acc, exact, m)})
    cores = threads or _cores()
    for r in rows:
        r["particles_per_s_per_core"] = n / (r["seconds"] * cores)
        r["terms_per_s_per_core"] = sum(r["terms"].values()) / (r["seconds"] * cores)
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
    first, _, t_first, _ = _engine.gravity_field(p.positions, p.masses, opening_angle=d["gravity.opening_angle"],
                                                 method=d["gravity.method"], **field)
    t_pass = {}
    for method in METHODS:
        _, _, t_pass[method], _ = _engine.gravity_field(p.positions, p.masses,
                                                        opening_angle=d["gravity.opening_angle"],
                                                        force_accuracy=d["gravity.force_accuracy"],
                                                        previous=first, method=method, **field)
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


def scaling(threads: int, resolutions=SCALING_RESOLUTIONS) -> dict:
    """One pass at the defaults (the relative criterion against the first, geometric, pass's field)
    on an Evrard sphere at each lattice resolution, with two softenings: the problems' fixed one,
    and one that shrinks with the lattice spacing (the fixed one at the default resolution), which
    keeps the number of particles within the softening the same. Per row: the pass's seconds
    (median of 3 below 10^7 particles), per particle, per particle over log2 N (relative to the
    smallest sphere's), and the terms it summed, per particle and per second per core."""
    d = defaults()
    cores = threads or _cores()
    rows = []
    for resolution in resolutions:
        p = selfgravity.evrard(resolution=resolution)
        x, m = p.positions, p.masses
        del p
        n = len(m)
        for kind, eps in (("fixed", selfgravity.SOFTENING),
                          ("scaled", selfgravity.SOFTENING * selfgravity.DEFAULT_RESOLUTION / resolution)):
            field = dict(g=1.0, softening=eps, threads=threads, method=d["gravity.method"],
                         opening_angle=d["gravity.opening_angle"])
            first, _, t_first, _ = _engine.gravity_field(x, m, **field)
            passes = [_engine.gravity_field(x, m, force_accuracy=d["gravity.force_accuracy"], previous=first,
                                            **field)[2:] for _ in range(3 if n < 5_000_000 else 1)]
            del first
            sec, terms = sorted(passes, key=lambda q: q[0])[len(passes) // 2]
            total = sum(terms.values())
            rows.append({"n": n, "resolution": resolution, "softening": kind, "epsilon": eps,
                         "first_pass": t_first, "seconds": sec, "us_per_particle": 1e6 * sec / n,
                         "terms": terms, "terms_per_particle": total / n,
                         "terms_per_s_per_core": total / (sec * cores)})
        del x, m
    for kind in ("fixed", "scaled"):
        mine = [r for r in rows if r["softening"] == kind]
        base = mine[0]["us_per_particle"] / np.log2(mine[0]["n"])
        for r in mine:
            r["per_n_log_n"] = r["us_per_particle"] / np.log2(r["n"]) / base
    return {"threads": threads, "method": d["gravity.method"], "rows": rows}


def format_scaling(sc: dict) -> str:
    lines = [f"Evrard spheres, one pass by {sc['method']} at the defaults, {sc['threads'] or 'all'} threads",
             "",
             "| N | softening | first (geometric) pass, s | pass, s | µs per particle | per N log2 N, relative | "
             "terms per particle (pairs / nodes / cells) | terms/s/core |",
             "|---|---|---|---|---|---|---|---|"]
    for kind in ("scaled", "fixed"):
        for r in (r for r in sc["rows"] if r["softening"] == kind):
            t = r["terms"]
            split = " / ".join(f"{t[k] / r['n']:.0f}" for k in ("particle_particle", "particle_node", "node_node"))
            lines.append(f"| {r['n']} | {kind} {r['epsilon']:.2g} | {r['first_pass']:.2f} | {r['seconds']:.3f} | "
                         f"{r['us_per_particle']:.2f} | {r['per_n_log_n']:.2f} | {r['terms_per_particle']:.0f} "
                         f"({split}) | {r['terms_per_s_per_core']:.3g} |")
    return "\n".join(lines)


def format_report(acc: dict, cost: dict) -> str:
    lines = [f"Plummer sphere, N = {acc['n']}, softening {acc['softening']}, {acc['threads'] or 'all'} threads; "
             f"direct summation {acc['direct_seconds']:.2f} s",
             "",
             "| method | criterion | median error | 99th percentile | largest | net force | s per pass | "
             "particles/s/core | terms/s/core |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in acc["rows"]:
        mark = " (default)" if r["default"] else ""
        lines.append(f"| {r['method']} | {r['criterion']}{mark} | {r['median']:.2e} | {r['p99']:.2e} | "
                     f"{r['max']:.2e} | {r['net_force']:.1e} | {r['seconds']:.3f} | "
                     f"{r['particles_per_s_per_core']:.3g} | {r['terms_per_s_per_core']:.3g} |")
    others = ", ".join(f"{m} {t:.3f} s" for m, t in cost["gravity_pass_by_method"].items() if m != cost["method"])
    lines += ["", f"Evrard sphere, N = {cost['n']}, {cost['threads'] or 'all'} threads: one gravity pass "
              f"{cost['gravity_pass']:.3f} s by {cost['method']} ({others}; the first, geometric, "
              f"{cost['gravity_first_pass']:.3f} s), one disph hydro step {cost['hydro_step']:.3f} s: "
              f"gravity / hydro = {cost['ratio']:.2f}"]
    return "\n".join(lines)
