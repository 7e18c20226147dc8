"""`vesph bench`: time whole steps of every scheme on a 3-D periodic box.

Each (scheme, threads) case runs in its own subprocess so that its peak
memory is its own. Figures: seconds per step split by pass, particle updates
and neighbour interactions per second per core, bytes per particle (peak RSS
over N, and the part above the interpreter's own), and each scheme's cost
relative to disph measured in the same run. With `ranks`, the cases run under
`mpirun -n R` (an engine built with the `mpi` feature, docs/mpi.md) for a
strong-scaling table: the same box on 1, 2, ... ranks, side by side.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import numpy as np

#: settings the bench gives a case beyond its scheme's defaults: pa evolves Z between iterations
#: (its cheap mode), and pa-iterate is pa in its default mode, solving for Z every step (issue 15
#: item 3 holds it to 2x disph); every scheme the engine has is benched (vesph.params.SCHEMES)
BENCH_SETTINGS = {
    "pa": {"scheme.alpha": 0.25, "scheme.z_update": "evolve", "scheme.resync_every": 10},
    "pa-iterate": {"scheme.name": "pa", "scheme.alpha": 0.25, "scheme.z_update": "iterate"},
}


def scheme_names() -> list:
    """Every case the bench knows: each scheme the engine has, in its order, and pa-iterate after pa."""
    from .params import SCHEMES

    names = list(SCHEMES)
    return [c for s in names for c in ([s, "pa-iterate"] if s == "pa" else [s])]


def _rss_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field):
                return int(line.split()[1])
    return 0


def box(n_side: int, seed: int = 1):
    """A periodic unit cube lattice, 1% jitter, small random velocities, uniform u."""
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) + 0.5) / n_side
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = (pos + 0.01 / n_side * (rng.random(pos.shape) - 0.5)) % 1.0
    vel = 0.01 * (rng.random(pos.shape) - 0.5)
    n = len(pos)
    return pos, vel, np.full(n, 1.0 / n), np.ones(n)


def worker(scheme: str, threads: int, n_side: int, steps: int) -> dict:
    """One case, in this process (one rank of it under mpirun): returns its figures."""
    from .parallel import SIZE as ranks
    from .parallel import Engine

    base_kib = _rss_kib("VmRSS")
    pos, vel, m, u = box(n_side)
    settings = {"scheme.name": scheme, "run.threads": threads, **BENCH_SETTINGS.get(scheme, {})}
    e = Engine(3, pos, vel, m, u, [0.0] * 3, [1.0] * 3, [True] * 3, settings=settings)
    del pos, vel, m, u
    e.step()  # warm-up
    e.reset_timings()
    import time

    t0 = time.perf_counter()
    for _ in range(steps):
        e.step()
    wall = time.perf_counter() - t0
    t = e.timings()
    n = len(e)
    peak = _rss_kib("VmHWM") * 1024 * ranks  # this rank's peak, times the ranks
    cores = threads * ranks
    return {
        "scheme": scheme, "threads": threads, "ranks": ranks, "N": n, "steps": steps,
        "seconds_per_step": wall / steps,
        "passes_per_step": {k: t[k] / steps for k in ("neighbours", "volumes", "forces", "integration")},
        "solver_iterations_per_step": t["solver_iterations"] / steps,
        "neighbours_per_particle": t["interactions"] / steps / n,
        "updates_per_s_per_core": n * steps / wall / cores,
        "interactions_per_s_per_core": t["interactions"] * ranks / wall / cores,
        "bytes_per_particle": peak / n,
        "engine_bytes_per_particle": (peak - base_kib * 1024 * ranks) / n,
        "precision": "float64",
    }


def run_case(scheme, threads, n_side, steps, ranks: int = 1) -> dict:
    code = ("import json, vesph.bench as b, vesph.parallel as p\n"
            f"r = b.worker({scheme!r}, {threads}, {n_side}, {steps})\n"
            "if p.is_root(): print(json.dumps(r))")
    cmd = [sys.executable, "-c", code]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), "--bind-to", "none", *cmd]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError as e:
        raise RuntimeError(f"bench on {ranks} ranks needs mpirun on PATH ({e})") from None
    if out.returncode != 0:
        raise RuntimeError(f"bench case {scheme}/{threads} threads/{ranks} ranks failed: "
                           f"{(out.stderr or out.stdout).strip()[-800:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def strong_scaling(n: int, schemes, ranks, threads: int, steps: int) -> dict:
    """The same box on each rank count in `ranks`: {scheme: {ranks: figures}},
    with each case's speed-up over the first rank count."""
    from . import _engine

    if max(ranks) > 1 and not _engine.mpi_compiled():
        raise RuntimeError("vesph was built without MPI: pip install . -C build-args=--features=mpi (docs/mpi.md)")
    n_side = max(4, round(n ** (1.0 / 3.0)))
    out = {}
    for s in schemes:
        out[s] = {str(r): run_case(s, threads, n_side, steps, r) for r in ranks}
        base = out[s][str(ranks[0])]["seconds_per_step"]
        for r in out[s].values():
            r["speed_up"] = base / r["seconds_per_step"]
    return out


def format_scaling_table(results: dict) -> str:
    lines = [f"machine: {cpu_model()}", "",
             "| scheme | ranks | threads per rank | N | s/step | speed-up | parallel efficiency |",
             "|---|---|---|---|---|---|---|"]
    for s, by_r in results.items():
        first = int(next(iter(by_r)))
        for r, x in by_r.items():
            lines.append(f"| {s} | {r} | {x['threads']} | {x['N']} | {x['seconds_per_step']:.3f} | "
                         f"{x['speed_up']:.2f} | {x['speed_up'] * first / int(r):.2f} |")
    return "\n".join(lines)


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def bench(n: int, schemes, threads, steps: int) -> dict:
    """Runs every case; returns {scheme: {threads: figures}}."""
    n_side = max(4, round(n ** (1.0 / 3.0)))
    results = {}
    for s in schemes:
        results[s] = {}
        for t in threads:
            results[s][str(t)] = run_case(s, t, n_side, steps)
    if "disph" in results:
        for s in results:
            for t in results[s]:
                ref = results["disph"].get(t)
                if ref:
                    results[s][t]["cost_relative_to_disph"] = (results[s][t]["seconds_per_step"]
                                                               / ref["seconds_per_step"])
    return results


def scaling(schemes, steps: int, sizes=(10**4, 10**5, 10**6, 10**7), threads: int = 1) -> dict:
    """Seconds per particle update against N."""
    out = {}
    for s in schemes:
        out[s] = {}
        for n in sizes:
            r = run_case(s, threads, max(4, round(n ** (1 / 3))), steps)
            out[s][str(r["N"])] = r["seconds_per_step"] / r["N"]
    return out


def format_table(results: dict) -> str:
    lines = [f"machine: {cpu_model()}", "",
             "| scheme | threads | N | s/step | neighbours | volumes | forces | integration | solver its | "
             "updates/s/core | interactions/s/core | bytes/particle (engine) | cost vs disph |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s, by_t in results.items():
        for t, r in by_t.items():
            p = r["passes_per_step"]
            lines.append(
                f"| {s} | {t} | {r['N']} | {r['seconds_per_step']:.3f} | {p['neighbours']:.3f} | {p['volumes']:.3f} | "
                f"{p['forces']:.3f} | {p['integration']:.3f} | {r['solver_iterations_per_step']:.1f} | "
                f"{r['updates_per_s_per_core']:.3g} | {r['interactions_per_s_per_core']:.3g} | "
                f"{r['bytes_per_particle']:.0f} ({r['engine_bytes_per_particle']:.0f}) | "
                f"{r.get('cost_relative_to_disph', float('nan')):.2f} |")
    lines.append("")
    lines.append("precision: float64 throughout")
    return "\n".join(lines)
