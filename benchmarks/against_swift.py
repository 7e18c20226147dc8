"""vesph against SWIFT on the same box, same machine: the Python half of against-swift.sh.

Writes SWIFT initial conditions and a parameter file for the box `vesph bench` times
(vesph.bench.box: periodic unit cube lattice, 1% jitter, small random velocities, uniform u),
then runs the cases alternately (vesph, SWIFT, vesph, SWIFT, ...), each in its own process,
for `--rounds` rounds, and prints a Markdown table. See benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

PROG = "against-swift"

#: cubic spline support over smoothing length in 3-D (SWIFT's kernel_gamma, vesph's gamma_K)
KERNEL_GAMMA_3D = 1.825742

#: default pairings: vesph scheme -> SWIFT hydro build
DEFAULT_PAIRS = "disph:pressure-energy,ssph:minimal"


def fail(msg: str, code: int = 2):
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    sys.exit(code)


def swift_binary(build_root: Path, hydro: str) -> Path:
    """The `swift` binary of build `hydro` under build_root (top of the build dir, or examples/)."""
    d = build_root / hydro
    if not d.is_dir():
        fail(f"no SWIFT build directory {d} (configure one with --with-hydro={hydro}, see benchmarks/README.md)")
    for cand in (d / "swift", d / "examples" / "swift"):
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    fail(f"no swift binary in {d} (looked for {d}/swift and {d}/examples/swift: run make there)")


def vesph_settings() -> dict:
    """The defaults vesph's bench runs with, that SWIFT's parameters have to match."""
    from vesph.params import SCHEMA, scheme_value

    # one parameter file serves every pair: the family's values (disph's), where a scheme has its
    # own (viscosity.alpha: ssph's differs, which does not change the cost of a step)
    d = {sec + "." + k: scheme_value(v, v.default, "disph")
         for sec in ("hydro", "time", "viscosity") for k, v in SCHEMA[sec].items()}
    eta = d["hydro.eta"] or 1.2348  # 0 = the kernel's own: 1.2348 for the cubic spline
    return {"gamma": d["hydro.gamma"], "eta": eta, "cfl": d["time.cfl"], "alpha": d["viscosity.alpha"],
            "h_tolerance": d["hydro.h_tolerance"], "dt_max": d["time.dt_max"]}


def write_ics(path: Path, n_side: int, eta: float) -> int:
    """SWIFT initial conditions for vesph.bench.box(n_side): same positions, velocities, masses,
    internal energies, IDs (0..N-1, vesph's), and h = eta * mean spacing (what vesph converges to)."""
    import vesph.bench as vb

    pos, vel, m, u = vb.box(n_side)  # the seed vesph.bench.worker uses (its default)
    return write_swift_ics(path, pos, vel, m, u, np.full(len(pos), eta / n_side), 1.0)


def write_swift_ics(path: Path, pos, vel, m, u, h, side: float) -> int:
    """A SWIFT initial-conditions file (its singular dataset names; vesph's own snapshots use the
    plural ones) for particles in the periodic cube [0, side)^3, IDs 0..N-1. Returns N."""
    import h5py

    n = len(pos)
    with h5py.File(path, "w") as f:
        g = f.create_group("Header")
        g.attrs["BoxSize"] = np.array([side] * 3)
        g.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0, 0], dtype=np.uint64)
        g.attrs["NumPart_Total_HighWord"] = np.zeros(7, dtype=np.uint64)
        g.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0, 0], dtype=np.uint64)
        g.attrs["MassTable"] = np.zeros(7)
        g.attrs["Flag_Entropy_ICs"] = np.zeros(7, dtype=np.int32)
        g.attrs["NumFilesPerSnapshot"] = np.int32(1)
        g.attrs["Dimension"] = np.int32(3)
        g.attrs["Time"] = 0.0
        un = f.create_group("Units")
        for k in ("Unit length in cgs (U_L)", "Unit mass in cgs (U_M)", "Unit time in cgs (U_t)",
                  "Unit current in cgs (U_I)", "Unit temperature in cgs (U_T)"):
            un.attrs[k] = 1.0
        p = f.create_group("PartType0")
        p.create_dataset("Coordinates", data=np.asarray(pos, dtype=np.float64))
        for name, data in (("Velocities", vel), ("Masses", m), ("InternalEnergy", u), ("SmoothingLength", h)):
            p.create_dataset(name, data=np.asarray(data, dtype=np.float32))
        p.create_dataset("ParticleIDs", data=np.arange(n, dtype=np.uint64))
    return n


def write_params(path: Path, ics: Path, s: dict) -> float:
    """SWIFT parameters: hydro only, periodic, vesph's eta/alpha, SWIFT's default h tolerance, a CFL
    giving vesph's step (vesph: dt = C h / v_sig; SWIFT: dt = 2 gamma_K C h / v_sig), no I/O."""
    cfl = s["cfl"] / (2.0 * KERNEL_GAMMA_3D)
    path.write_text(f"""\
# written by benchmarks/against_swift.py: the box of `vesph bench`
MetaData:
  run_name: vesph-bench-box
InternalUnitSystem:
  UnitMass_in_cgs:     1
  UnitLength_in_cgs:   1
  UnitVelocity_in_cgs: 1
  UnitCurrent_in_cgs:  1
  UnitTemp_in_cgs:     1
TimeIntegration:
  time_begin: 0.
  time_end:   10.      # never reached: the run stops after -n steps
  dt_min:     1e-12
  dt_max:     1e-1
SPH:
  resolution_eta:  {s['eta']}
  h_tolerance:     1e-4     # SWIFT's default (vesph: {s['h_tolerance']:g})
  CFL_condition:   {cfl:.6g}  # = vesph time.cfl {s['cfl']} / (2 kernel_gamma)
  viscosity_alpha: {s['alpha']}
Snapshots:
  basename:   snap
  time_first: 1e6
  delta_time: 1e6
Statistics:
  time_first: 1e6
  delta_time: 1e6
Restarts:
  enable: 0
InitialConditions:
  file_name: {ics}
  periodic:  1
""")
    return cfl


def write_sedov_ics(path: Path, resolution: int, eta: float) -> tuple:
    """SWIFT initial conditions for vesph's 3-D Sedov blast (vesph.problems.sedov.make): the same
    lattice, masses and u (the blast's energy on its central particles), shifted into [0, 2L)^3;
    h = eta * spacing. Returns (N, box side)."""
    from vesph.problems import sedov

    pr = sedov.make(dim=3, resolution=resolution)
    lo, hi = np.asarray(pr.box_lo), np.asarray(pr.box_hi)
    side = float(hi[0] - lo[0])
    pos = np.asarray(pr.positions) - lo
    h = np.full(len(pos), eta * side / resolution)
    n = write_swift_ics(path, pos, pr.velocities, pr.masses, pr.internal_energies, h, side)
    return n, side


def run_vesph_sedov(scheme: str, threads: int, resolution: int, t_end: float) -> dict:
    """vesph's Sedov blast with individual steps and the limiter (vesph.bench_timesteps), in its own
    process: wall time of the run and its particle updates."""
    code = ("import json, vesph.bench_timesteps as b; "
            f"print(json.dumps(b.sedov_case('individual', {scheme!r}, {resolution}, {threads}, {t_end})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"vesph Sedov run failed: {(out.stderr or out.stdout).strip()[-600:]}", 1)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    return {"seconds": r["seconds"], "updates": r["particle_updates"], "energy_error": r["energy_error"],
            "shock_radius_error": r["shock_radius_error"]}


def swift_timesteps(cmd: list, d: Path) -> list:
    """Runs SWIFT's command `cmd` in directory `d` (its output in d/swift.log); returns the rows of
    the timesteps*.txt it wrote, or stops with SWIFT's last lines."""
    with open(d / "swift.log", "w") as log:
        rc = subprocess.run(cmd, cwd=d, stdout=log, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        tail = (d / "swift.log").read_text().strip().splitlines()[-5:]
        fail(f"SWIFT failed (rc {rc}) in {d}: " + " | ".join(tail), 1)
    ts = sorted(d.glob("timesteps*.txt"))
    if not ts:
        fail(f"SWIFT wrote no timesteps*.txt in {d}", 1)
    return parse_timesteps(ts[0])


def run_swift_sedov(binary: Path, params: Path, threads: int, workdir: Path, tag: str, extra: list) -> dict:
    """SWIFT's run of the same blast to time_end with its limiter (--limiter): the summed wall-clock
    time and updates of every step in timesteps.txt, step 0 included (vesph's run includes its first
    force evaluation too)."""
    d = workdir / tag
    d.mkdir(parents=True)
    cmd = [str(binary), "--hydro", "--limiter", f"--threads={threads}", "--no-io", *extra, str(params)]
    rows = swift_timesteps(cmd, d)
    return {"seconds": sum(r[3] for r in rows) / 1e3, "updates": sum(r[2] for r in rows), "steps": len(rows)}


def sedov_main(a, root: Path, s: dict, threads: list) -> None:
    """--sedov R: vesph (ssph, individual steps, limiter) against SWIFT SPHENIX (--limiter) on vesph's
    3-D Sedov blast at R^3 to t = 0.1, alternating; prints particle updates per second per core."""
    binary = swift_binary(root, "sphenix")
    t_end = 0.1
    work = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="vesph-vs-swift-sedov-"))
    work.mkdir(parents=True, exist_ok=True)
    ics, params = work / "sedov.hdf5", work / "sedov.yml"
    n, side = write_sedov_ics(ics, a.sedov, s["eta"])
    cfl = write_params(params, ics.resolve(), s)
    text = params.read_text().replace("time_end:   10.      # never reached: the run stops after -n steps",
                                      f"time_end:   {t_end}")
    # vesph's dt_max (inf by default) capped at the run's length, which SWIFT's time bins need
    text = text.replace("dt_max:     1e-1", f"dt_max:     {min(s['dt_max'], t_end):g}")
    params.write_text(text)
    print(f"Sedov 3-D: {a.sedov}^3 = {n} particles, box {side}, to t = {t_end}; vesph ssph (individual steps, "
          f"limiter) against SWIFT sphenix (--limiter); {a.rounds} rounds; work dir {work}", file=sys.stderr)
    rows = []
    for r in range(a.rounds):
        for t in threads:
            v = run_vesph_sedov("ssph", t, a.sedov, t_end)
            w = run_swift_sedov(binary, params, t, work, f"sedov-r{r}-t{t}", a.swift_args.split())
            ratio = (v["updates"] / v["seconds"]) / (w["updates"] / w["seconds"])
            rows.append((t, v, w, ratio))
            print(f"round {r + 1}/{a.rounds}, {t} threads: vesph {v['seconds']:.1f} s, {v['updates']} updates; "
                  f"SWIFT {w['seconds']:.1f} s, {w['updates']} updates in {w['steps']} steps; "
                  f"ratio {ratio:.2f}", file=sys.stderr, flush=True)
    print(f"Sedov 3-D, {n} particles to t = {t_end}, {a.rounds} rounds\n")
    print("| threads | vesph s | vesph updates | SWIFT s | SWIFT updates | vesph / SWIFT, updates/s/core | "
          "time to solution, SWIFT s / vesph s | vesph energy error | vesph shock radius error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for t, v, w, ratio in rows:
        print(f"| {t} | {v['seconds']:.1f} | {v['updates']} | {w['seconds']:.1f} | {w['updates']} | {ratio:.2f} | "
              f"{w['seconds'] / v['seconds']:.2f} | {v['energy_error']:.2e} | {v['shock_radius_error']:+.4f} |")
    print(f"\nSWIFT: --hydro --limiter --no-io, sphenix (its own viscosity and conduction switches), "
          f"CFL_condition {cfl:.4g}; updates: the sum of timesteps.txt's Updates over every step, wall: the sum "
          "of its wall-clock column. vesph: ssph, individual steps with the limiter, the updates and wall time "
          "of Simulation.run (vesph.bench_timesteps).")
    if not a.workdir:
        shutil.rmtree(work, ignore_errors=True)


def run_vesph(scheme: str, threads: int, n: int, steps: int) -> dict:
    """One `vesph bench` case (itself one subprocess): its JSON figures."""
    cmd = [sys.executable, "-m", "vesph.cli", "bench", "--n", str(n), "--schemes", scheme,
           "--threads", str(threads), "--steps", str(steps), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        fail(f"vesph bench failed: {' '.join(cmd)}: {(out.stderr or out.stdout).strip()[-600:]}", 1)
    r = json.loads(out.stdout)[scheme][str(threads)]
    return {"s_per_step": r["seconds_per_step"], "N": r["N"], "updates_per_step": r["N"],
            "rss_bytes": r["bytes_per_particle"] * r["N"], "engine_bytes": r["engine_bytes_per_particle"] * r["N"]}


def parse_timesteps(path: Path) -> list:
    """SWIFT's timesteps.txt: [(step, dt, updates, wall_ms, props)] per step (props & 1: a rebuild)."""
    rows = []
    for line in path.read_text().splitlines():
        f = line.split()
        if not f or f[0].startswith("#") or not f[0].isdigit():
            continue
        try:
            rows.append((int(f[0]), float(f[4]), int(f[7]), float(f[12]), int(f[13])))
        except (ValueError, IndexError):
            continue
    return rows


def run_swift(binary: Path, params: Path, threads: int, steps: int, n: int, workdir: Path, tag: str,
              extra: list) -> dict:
    """One SWIFT run in its own directory under /usr/bin/time -v. `-n S` makes SWIFT run steps 0..S+1;
    the timed ones are 1..S (step 0 is its set-up, the first density/h solve and forces, like vesph
    bench's untimed warm-up step; S+1 is not used)."""
    d = workdir / tag
    d.mkdir(parents=True)
    cmd = ["/usr/bin/time", "-v", "-o", str(d / "time.txt"), str(binary), "--hydro", f"--threads={threads}",
           "-n", str(steps), "--no-io", *extra, str(params)]
    rows = [r for r in swift_timesteps(cmd, d) if 1 <= r[0] <= steps]
    if len(rows) < steps:
        fail(f"SWIFT reported {len(rows)} of steps 1..{steps} in {d}", 1)
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", (d / "time.txt").read_text())
    wall = [r[3] / 1e3 for r in rows]
    upd = [r[2] for r in rows]
    return {"s_per_step": statistics.median(wall), "mean_step": sum(wall) / len(wall),
            "rebuilds": sum(r[4] & 1 for r in rows),
            "updates_per_step": sum(upd) / len(upd), "all_active": all(u == n for u in upd),
            "dt": rows[-1][1], "rss_bytes": int(m.group(1)) * 1024 if m else float("nan")}


def main(argv=None):
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("swift_build_dir", help="directory holding one SWIFT build per hydro scheme, "
                    "e.g. pressure-energy/ and minimal/, each with its swift binary")
    ap.add_argument("--n", type=int, default=10**6, help="particles (rounded to a cube, as vesph bench does; "
                    "default 10^6)")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts (default 1,2)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of alternating runs (default 3)")
    ap.add_argument("--steps", type=int, default=5, help="timed steps per run (default 5)")
    ap.add_argument("--pairs", default=DEFAULT_PAIRS, help=f"vesph-scheme:swift-build pairs (default {DEFAULT_PAIRS})")
    ap.add_argument("--workdir", help="where ICs and SWIFT's run directories go (default: a temporary directory, "
                    "removed at the end)")
    ap.add_argument("--sedov", type=int, default=0, metavar="R",
                    help="instead of the bench box: vesph's 3-D Sedov blast at R^3 to t = 0.1, vesph ssph with "
                    "individual steps and the limiter against SWIFT sphenix --limiter (issue 15 item 4: R = 64)")
    ap.add_argument("--swift-args", default="", help="extra arguments for every SWIFT run, e.g. '--pin'")
    a = ap.parse_args(argv)

    root = Path(a.swift_build_dir)
    if not root.is_dir():
        fail(f"SWIFT build directory {root} does not exist")
    try:
        threads = [int(t) for t in a.threads.split(",") if t]
        pairs = [tuple(p.split(":", 1)) for p in a.pairs.split(",") if p]
    except ValueError:
        fail("--threads takes integers, e.g. 1,2")
    if any(len(p) != 2 for p in pairs):
        fail("--pairs takes vesph-scheme:swift-build, e.g. disph:pressure-energy")
    if a.rounds < 1 or a.steps < 1 or a.n < 64 or not threads or min(threads) < 1:
        fail("--rounds, --steps, --threads must be >= 1 and --n >= 64")
    binaries = {} if a.sedov else {hydro: swift_binary(root, hydro) for _, hydro in pairs}
    if not os.access("/usr/bin/time", os.X_OK):
        fail("/usr/bin/time is missing (apt-get install time)")
    try:
        import h5py  # noqa: F401
        import vesph  # noqa: F401
    except ImportError as e:
        fail(f"this Python ({sys.executable}) lacks {e.name}: use the one vesph is installed in")

    s = vesph_settings()
    if abs(s["gamma"] - 5.0 / 3.0) > 1e-12:
        fail(f"vesph's hydro.gamma is {s['gamma']}, SWIFT's builds use 5/3")
    if a.sedov:
        return sedov_main(a, root, s, threads)
    n_side = max(4, round(a.n ** (1.0 / 3.0)))  # as vesph.bench.bench
    n = n_side ** 3

    work = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="vesph-vs-swift-"))
    work.mkdir(parents=True, exist_ok=True)
    ics, params = work / "box.hdf5", work / "params.yml"
    write_ics(ics, n_side, s["eta"])
    cfl = write_params(params, ics.resolve(), s)
    print(f"box: {n_side}^3 = {n} particles; eta {s['eta']}, gamma 5/3, vesph CFL {s['cfl']} "
          f"(SWIFT CFL_condition {cfl:.4g}); {a.rounds} rounds x {a.steps} timed steps; work dir {work}",
          file=sys.stderr)

    res = {}  # (scheme, hydro, threads) -> {"vesph": [...], "swift": [...]}
    for r in range(a.rounds):
        for t in threads:
            for scheme, hydro in pairs:
                key = (scheme, hydro, t)
                cell = res.setdefault(key, {"vesph": [], "swift": []})
                v = run_vesph(scheme, t, n, a.steps)
                if v["N"] != n:
                    fail(f"vesph bench ran {v['N']} particles, the SWIFT ICs hold {n}", 1)
                cell["vesph"].append(v)
                sw = run_swift(binaries[hydro], params, t, a.steps, n, work, f"r{r}-{hydro}-t{t}",
                               a.swift_args.split())
                cell["swift"].append(sw)
                print(f"round {r + 1}/{a.rounds}: {scheme} vs {hydro}, {t} threads: vesph {v['s_per_step']:.4g} "
                      f"s/step, SWIFT {sw['s_per_step']:.4g} s/step (dt {sw['dt']:.3g}"
                      f"{'' if sw['all_active'] else ', NOT all particles active'})", file=sys.stderr, flush=True)

    print(table(res, n, a, cfl, s))
    if not a.workdir:
        shutil.rmtree(work, ignore_errors=True)


def table(res: dict, n: int, a, cfl: float, s: dict) -> str:
    from vesph.bench import cpu_model

    med = statistics.median
    lines = [f"machine: {cpu_model()}, {os.cpu_count()} cores; N = {n}; {a.rounds} rounds x {a.steps} timed steps",
             "",
             "| pairing | threads | vesph s/step | SWIFT s/step | ratio (vesph/SWIFT updates/s/core) | "
             "ratio range over rounds | SWIFT mean s/step (rebuild steps) | vesph bytes/particle (engine) | "
             "SWIFT bytes/particle |",
             "|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for (scheme, hydro, t), c in res.items():
        # updates/s ratio: vesph updates N a step; SWIFT its active particles (N when all are active)
        ratios = [(v["updates_per_step"] / v["s_per_step"]) / (w["updates_per_step"] / w["s_per_step"])
                  for v, w in zip(c["vesph"], c["swift"])]
        vt = med(x["s_per_step"] for x in c["vesph"])
        st = med(x["s_per_step"] for x in c["swift"])
        sm = med(x["mean_step"] for x in c["swift"])
        rb = sorted({x["rebuilds"] for x in c["swift"]})
        vb = med(x["rss_bytes"] for x in c["vesph"]) / n
        ve = med(x["engine_bytes"] for x in c["vesph"]) / n
        sb = med(x["rss_bytes"] for x in c["swift"]) / n
        lines.append(f"| vesph {scheme} vs SWIFT {hydro} | {t} | {vt:.4g} | {st:.4g} | {med(ratios):.2f} | "
                     f"{min(ratios):.2f}-{max(ratios):.2f} | {sm:.4g} ({'/'.join(map(str, rb))}) | "
                     f"{vb:.0f} ({ve:.0f}) | {sb:.0f} |")
        if not all(w["all_active"] for w in c["swift"]):
            notes.append(f"SWIFT {hydro}, {t} threads: not every particle was active on every timed step")
    lines += ["",
              "s/step: median over rounds. vesph: its bench's mean over the timed steps, after one untimed "
              "warm-up step. SWIFT: the median over steps 1..S of timesteps.txt (step 0, its set-up, untimed); "
              "its mean over them, with the steps that rebuilt the tree, beside it. ratio > 1: vesph is faster "
              "(same threads on both). bytes/particle: peak RSS / N (vesph: its bench worker's VmHWM, "
              "engine = above the interpreter's own; SWIFT: /usr/bin/time -v, whole process)",
              f"SWIFT: --hydro --no-io, h_tolerance 1e-4, CFL_condition {cfl:.4g} (vesph's dt), float32 "
              f"particle fields; vesph: float64, h tolerance {s['h_tolerance']:g}"]
    lines += [f"WARNING: {x}" for x in notes]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
