"""`vesph bench --timesteps`: individual time steps against a global step on
the 3-D Sedov blast.

Three runs of the same blast to t = 0.1, side by side in one process: one
global step (every particle takes the smallest step), individual steps with
the Saitoh & Makino (2009) limiter, and individual steps without it. For each
it reports the wall time, the force evaluations (particle updates), the
relative energy error at the end and the shock-radius error against the
exact solution; the speed-up is the global run's wall time over the
individual run's.
"""

from __future__ import annotations

import time

MODES = {
    "global": {"individual_steps": False},
    "individual": {"individual_steps": True, "time_limiter": True},
    "individual, no limiter": {"individual_steps": True, "time_limiter": False},
}


def sedov_case(mode: str, scheme: str, resolution: int, threads: int, t_end: float = 0.1) -> dict:
    """One run; returns its figures."""
    from . import Simulation
    from .problems import sedov

    sim = Simulation.from_problem("sedov", dim=3, resolution=resolution, scheme=scheme, threads=threads,
                                  **MODES[mode])
    e0 = sim.totals["energy"]
    t0 = time.perf_counter()
    sim.run(until=t_end)
    wall = time.perf_counter() - t0
    e1 = sim.totals["energy"]
    t = sim.engine.timings()
    m = sedov.metrics(dict(sim.particles), sim.time, sim.problem)
    return {
        "mode": mode, "scheme": scheme, "N": len(sim), "threads": threads, "seconds": wall,
        "force_passes": t["substeps"], "particle_updates": t["particle_updates"], "wakeups": t["wakeups"],
        "energy_error": (e1 - e0) / e0, "shock_radius_error": m["shock_radius_error"],
        "density_l1": m["density_l1"],
    }


def compare(scheme: str = "ssph", resolution: int = 24, threads: int = 1) -> list:
    """Every mode of `MODES`; the individual runs carry their speed-up over the global one."""
    rows = [sedov_case(mode, scheme, resolution, threads) for mode in MODES]
    ref = rows[0]
    for r in rows:
        r["speedup"] = ref["seconds"] / r["seconds"]
        r["updates_relative_to_global"] = r["particle_updates"] / ref["particle_updates"]
    return rows


def format_table(rows: list) -> str:
    r0 = rows[0]
    lines = [f"3-D Sedov blast to t = 0.1, N = {r0['N']}, {r0['threads']} thread(s)", "",
             "| scheme | time steps | wall s | speed-up | force passes | particle updates | vs global | wake-ups | "
             "energy error | shock radius error | density L1 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scheme']} | {r['mode']} | {r['seconds']:.2f} | {r['speedup']:.2f} | {r['force_passes']} | "
                     f"{r['particle_updates']} | {r['updates_relative_to_global']:.3f} | {r['wakeups']} | "
                     f"{r['energy_error']:+.2e} | {r['shock_radius_error']:+.4f} | {r['density_l1']:.4f} |")
    return "\n".join(lines)
