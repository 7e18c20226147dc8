"""`vesph validate`: every scheme on the standard tests, against exact or
reference solutions, with error tables, figures and pass/fail thresholds.

Each case runs a problem at one or more resolutions with every scheme,
measures the problem's metrics (python/vesph/problems/*.py), compares them
with thresholds, and writes DIR/report.md and DIR/report.html with one
section per problem. Runs already done with the same parameters and the
same engine build are reused.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import sys
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from . import __version__, problems
from .params import SCHEME_KEYS, SCHEMES, for_target, scheme_spec_overrides
from .snapshot import read_snapshot

#: every scheme the engine has, each at its defaults (pa labelled by its default alpha)
DEFAULT_SCHEMES = tuple(f"{n}:{SCHEME_KEYS[n]['alpha'].default:g}" if "alpha" in SCHEME_KEYS[n] else n
                        for n in SCHEMES)


@dataclass
class Threshold:
    metric: str
    op: str            # "<" or ">"
    value: float
    schemes: tuple     # the schemes expected to meet it
    source: str        # where the number comes from
    resolution: str = "finest"  # "finest" or "all"

    def check(self, v: float) -> bool:
        if v is None or not math.isfinite(v):
            return False
        return v < self.value if self.op == "<" else v > self.value


@dataclass
class Case:
    problem: str
    dim: int
    quick: tuple           # resolutions in quick mode
    full: tuple            # resolutions in the full suite
    end_quick: Optional[float] = None
    end_full: Optional[float] = None
    figure: str = "tube"   # tube | radial | map | series
    snapshots: int = 1
    thresholds: list = field(default_factory=list)
    order_metric: Optional[str] = None   # report the convergence order of this metric
    setup: str = ""
    extra: tuple = ()      # extra --set overrides

    @property
    def key(self) -> str:
        return f"{self.problem}-{self.dim}d"


ALL = ("ssph", "disph", "pa:0.25", "pa:0.1", "volume")
DI = ("disph", "pa:0.25", "pa:0.1", "volume")
CONV = ("ssph", "disph", "pa:0.25", "pa:0.1")
M = "measured in quick mode, vesph 0.1.0, with a margin"

SUITE = [
    Case("sod", 1, (100, 200, 400), (100, 200, 400, 800), setup="Sod (1, 0, 1 | 0.125, 0, 0.1), γ = 1.4, t = 0.2; "
         "equal masses, periodic tube -1 < x < 1, errors over |x| < 0.5.", order_metric="l1_rho",
         thresholds=[Threshold("l1_rho", "<", 0.01, CONV, "exact Riemann solution, Toro 2009 ch. 4; 400 particles"),
                     Threshold("l1_v", "<", 0.02, CONV, "exact Riemann solution, Toro 2009 ch. 4"),
                     Threshold("l1_p", "<", 0.01, CONV, "exact Riemann solution, Toro 2009 ch. 4"),
                     Threshold("l1_rho", "<", 0.03, ("volume",), M + " (0.019)")]),
    Case("sod", 3, (16,), (32, 64), figure="tube", setup="The 3-D Sod tube on lattices, cross-section 16 left "
         "spacings, binned along x.", thresholds=[Threshold("l1_rho", "<", 0.07, ALL, M + " (0.043-0.049)")]),
    Case("strong-shock", 1, (200,), (400, 800), setup="Toro's test 3 (1, 0, 1000 | 1, 0, 0.01), γ = 1.4, "
         "t = 0.012.", thresholds=[Threshold("l1_rho", "<", 0.2, CONV, M + " (0.06-0.15)"),
                                   Threshold("l1_rho", "<", 0.6, ("volume",), M + " (0.43)"),
                                   Threshold("abs_shock_position_error", "<", 0.02, ALL,
                                             "four particle spacings (0.005)")]),
    Case("contact", 1, (100,), (100, 200), end_quick=0.5, figure="tube", setup="A density jump of 4 at "
         "uniform pressure P0 = 1, at rest; metric: the pressure blip max|P - P0|/P0 near the contacts. In 1-D "
         "about 4 neighbours meet a spacing jump of 4, so every scheme keeps a blip.",
         thresholds=[Threshold("pressure_blip", "<", 0.45, DI, M + " (0.29-0.37; ssph 0.49)"),
                     Threshold("pressure_blip", "<", 0.6, ("ssph",), M)]),
    Case("contact", 2, (32,), (64,), end_quick=0.5, figure="map", setup="The 2-D contact: a density jump of 4 "
         "at uniform pressure, at rest.",
         thresholds=[Threshold("pressure_blip", "<", 0.25, DI, M + " (0.16-0.20)"),
                     Threshold("pressure_blip", "<", 0.45, ("ssph",), M + " (0.36)")]),
    Case("square", 2, (32,), (64,), end_quick=1.0, end_full=8.0, figure="map", setup="Saitoh & Makino (2013): "
         "ρ = 4 inside |x|, |y| < 0.25, 1 outside, P = 2.5, γ = 5/3, equal masses; quick mode stops at t = 1. "
         "squareness is 1 for the initial square and 0 for a disc.",
         thresholds=[Threshold("squareness", ">", 0.5, DI, "Saitoh & Makino 2013: DISPH keeps the square; "
                               + M + " (0.67-1.02; ssph -0.13)"),
                     Threshold("mach_rms", "<", 0.07, ALL, M + " (0.018-0.048)")]),
    Case("kh", 2, (32, 64), (64, 128), end_quick=1.0, end_full=2.0, figure="series", snapshots=10,
         setup="McNally, Lyra & Passy (2012): ρ = 1 | 2, v_x = ±0.5, ramps of width 0.025, v_y = 0.01 sin 4πx; "
         "M(t) is their mode amplitude.", thresholds=[Threshold("mode_amplitude", ">", 0.02, ALL,
                                                                 "the seed is 0.01: the mode must grow; "
                                                                 + M + " (0.032-0.039)")]),
    Case("sedov", 2, (48,), (64, 128), figure="radial", setup="E = 1 in ρ0 = 1, P0 = 1e-5, γ = 5/3; shock "
         "radius (outer half maximum of the density) against the self-similar solution. pa and volume are not "
         "expected to pass: the pressure contrast of 1e6 stalls pa's iteration and drives volumes negative.",
         thresholds=[Threshold("abs_shock_radius_error", "<", 0.06, ("ssph",), M + " (0.031)"),
                     Threshold("abs_shock_radius_error", "<", 0.15, ("disph",), M + " (0.103: DISPH lags)")]),
    Case("sedov", 3, (16,), (32,), figure="radial", setup="E = 1 in ρ0 = 1, γ = 5/3, 3-D, 16³ particles in quick "
         "mode (too coarse for the half-maximum radius of the DISPH family).",
         thresholds=[Threshold("abs_shock_radius_error", "<", 0.15, ("ssph",), M + " (0.079)")]),
    Case("gresho", 2, (32, 64), (32, 64, 128), end_quick=0.5, figure="radial", order_metric="vphi_l1",
         setup="The Gresho–Chan vortex, ρ = 1; L1 of v_φ against the steady profile (quick mode: t = 0.5).",
         thresholds=[Threshold("vphi_l1", "<", 0.15, ALL, M + " (0.09-0.12)")]),
    Case("noh", 2, (50,), (100,), figure="radial", setup="Noh's implosion, v = -r̂, ρ0 = 1, γ = 5/3; "
         "post-shock density against 16. pa is not expected to pass (its iteration stalls at P0 = 1e-6).",
         thresholds=[Threshold("abs_post_shock_density_error", "<", 0.1, ("ssph", "disph", "volume"),
                               M + " (0.046-0.067)")]),
]


#: pa evolves Z and re-synchronises it by iteration every 10 steps in the suite: iterating
#: every step costs 5-10 times more and changes the metrics by less than their spread
PA_SETTINGS = ("scheme.z_update=evolve", "scheme.resync_every=10")


def scheme_overrides(spec: str) -> list:
    """The spec's overrides, with the suite's pa settings."""
    sets = scheme_spec_overrides(spec)
    return sets + list(PA_SETTINGS) if spec.partition(":")[0] == "pa" else sets


def _engine_fingerprint() -> str:
    from . import _engine

    digest = hashlib.sha256(Path(_engine.__file__).read_bytes()).hexdigest()[:16]
    return f"{__version__}:{digest}"


def derived(metrics: dict) -> dict:
    """Adds absolute errors so that every threshold reads as a bound."""
    out = dict(metrics)
    for k in list(metrics):
        if k.endswith("_error"):
            out["abs_" + k] = abs(metrics[k])
    return out


def run_one(case: Case, scheme: str, resolution: int, quick: bool, out: Path, progress) -> dict:
    """Runs (or reuses) one case/scheme/resolution; returns its record."""
    from .run import run

    sets = [f"problem.dim={case.dim}", f"problem.resolution={resolution}", "output.plot=false",
            f"output.snapshots={case.snapshots}", *scheme_overrides(scheme), *case.extra]
    end = case.end_quick if quick else case.end_full
    if end is not None:
        sets.append(f"time.end={end}")
    params = for_target(problem=case.problem, overrides=sets)
    d = out / "runs" / case.key / scheme.replace(":", "-") / str(resolution)
    key = hashlib.sha256((params.to_yaml() + _engine_fingerprint()).encode()).hexdigest()
    record_path = d / "record.json"
    if record_path.exists():
        rec = json.loads(record_path.read_text())
        if rec.get("key") == key:
            progress(f"{case.key} {scheme} {resolution}: reused")
            return rec
    start = wallclock.perf_counter()
    rec = {"key": key, "problem": case.problem, "dim": case.dim, "scheme": scheme, "resolution": resolution}
    try:
        r = run(params, out_dir=d, quiet=True, plot=False, overwrite=True)  # a case re-run replaces its output
        final = r.arrays
        rec.update(time=r.time, steps=r.steps, seconds=r.wall_seconds, n=len(final["masses"]),
                   metrics=derived(problems.metrics(case.problem, final, r.time, r.problem)))
        if case.figure == "series":
            series = []
            for snap in sorted(d.glob("snapshot_*.hdf5")):
                s = read_snapshot(snap)
                series.append((s["time"], problems.metrics(case.problem, s, s["time"], r.problem)))
            rec["series"] = [(t, m) for t, m in series]
    except (RuntimeError, ValueError) as e:
        rec.update(error=str(e), metrics={}, seconds=wallclock.perf_counter() - start)
    d.mkdir(parents=True, exist_ok=True)
    record_path.write_text(json.dumps(rec, indent=1, default=float))
    progress(f"{case.key} {scheme} {resolution}: {rec.get('seconds', 0):.1f} s"
             + (f"  FAILED: {rec['error'][:80]}" if "error" in rec else ""))
    return rec


def convergence_order(records: list, metric: str) -> Optional[float]:
    pts = sorted((r["resolution"], r["metrics"].get(metric)) for r in records if r["metrics"].get(metric))
    if len(pts) < 2:
        return None
    (n0, e0), (n1, e1) = pts[-2], pts[-1]
    return math.log(e0 / e1) / math.log(n1 / n0)


def figure(case: Case, records: dict, out: Path) -> Optional[Path]:
    """One figure comparing the schemes at the finest resolution."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plot import shock_tube

    finest = {}
    for (scheme, res), rec in records.items():
        if "error" not in rec and (scheme not in finest or res > finest[scheme][0]):
            finest[scheme] = (res, rec)
    if not finest:
        return None
    path = out / "img" / f"{case.key}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    snaps = {}
    for scheme, (res, rec) in finest.items():
        d = out / "runs" / case.key / scheme.replace(":", "-") / str(res)
        last = sorted(d.glob("snapshot_*.hdf5"))[-1]
        snaps[scheme] = read_snapshot(last)
    any_snap = next(iter(snaps.values()))
    prob = problems.make(case.problem, case.dim, next(iter(finest.values()))[0], float(
        any_snap["params"].get("hydro.gamma", 5 / 3)))
    t = any_snap["time"]
    exact = prob.exact
    if exact is None and getattr(prob, "reference", None) is not None:
        # a reference field given at positions: sample it along a line through the box
        def exact(x, tt, ref=prob.reference, d=case.dim, lo=np.asarray(prob.box_lo), hi=np.asarray(prob.box_hi)):
            pos = np.tile(0.5 * (lo + hi), (len(x), 1)) if d > 1 else np.zeros((len(x), 1))
            pos[:, 0] = x
            out = dict(ref(pos, tt))
            out["v"] = np.asarray(out["v"]).reshape(len(x), -1)[:, 0]
            return out
    if case.figure == "tube" and exact is not None:
        shock_tube(snaps, exact, t, path, title=f"{case.key}, t = {t:g}", dim=case.dim, window=prob.window)
        return path
    if case.figure == "series":
        fig, ax = plt.subplots(figsize=(6, 4))
        for (scheme, res), rec in sorted(records.items()):
            if "series" in rec:
                ts = [p[0] for p in rec["series"]]
                ms = [p[1]["mode_amplitude"] for p in rec["series"]]
                ax.semilogy(ts, ms, label=f"{scheme} ({res})", ls="-" if res == finest[scheme][0] else "--")
        ax.set_xlabel("t")
        ax.set_ylabel("mode amplitude M")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path
    n = len(snaps)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2), squeeze=False)
    for ax, (scheme, s) in zip(axes[0], snaps.items()):
        x = s["positions"]
        if case.figure == "radial":
            c = 0.5 * (np.asarray(s["box_lo"]) + np.asarray(s["box_hi"]))
            r = np.sqrt(((x - c) ** 2).sum(axis=1))
            profile = problems.SPECS[case.problem].profile
            if profile is not None:
                ax.plot(r, profile.values(x - c, r, s), ",", alpha=0.5)
                rr = np.linspace(0, profile.r_max, 200)
                ax.plot(rr, profile.reference(rr), "k-", lw=1)
                ax.set_ylabel(profile.label)
            else:
                ax.plot(r, s["densities"], ",", alpha=0.5)
                ax.set_ylabel(r"$\rho$")
            ax.set_xlabel("r")
        else:
            sc = ax.scatter(x[:, 0], x[:, 1], c=s["densities"], s=1.0, cmap="viridis", lw=0)
            ax.set_aspect("equal")
            fig.colorbar(sc, ax=ax, shrink=0.8)
        ax.set_title(scheme, fontsize=9)
    fig.suptitle(f"{case.key}, t = {t:g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def validate(out, quick: bool = True, schemes=DEFAULT_SCHEMES, problem_names=None, stream=sys.stderr) -> dict:
    """Runs the suite; writes OUT/report.md and OUT/report.html; returns {'passed': n, 'failed': n, ...}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [c for c in SUITE if problem_names is None or c.problem in problem_names or c.key in problem_names]
    if problem_names:
        unknown = set(problem_names) - {c.problem for c in SUITE} - {c.key for c in SUITE}
        if unknown:
            raise ValueError(f"unknown problem(s) {', '.join(sorted(unknown))} "
                             f"(known: {', '.join(sorted({c.problem for c in SUITE}))})")
    jobs = [(c, s, r) for c in cases for s in schemes for r in (c.quick if quick else c.full)]
    start = wallclock.perf_counter()
    done = [0]

    def progress(msg):
        done[0] += 1
        el = wallclock.perf_counter() - start
        left = el / done[0] * (len(jobs) - done[0])
        print(f"[{done[0]}/{len(jobs)}] {msg}   (elapsed {el:.0f} s, about {left:.0f} s left)", file=stream,
              flush=True)

    results = {c.key: {} for c in cases}
    for c, s, r in jobs:
        results[c.key][(s, r)] = run_one(c, s, r, quick, out, progress)
    sections, passed, failed = [], 0, 0
    for c in cases:
        recs = results[c.key]
        fig = figure(c, recs, out)
        res_list = c.quick if quick else c.full
        rows = []
        checks = []
        for s in schemes:
            for r in res_list:
                rec = recs[(s, r)]
                rows.append((s, r, rec))
            for th in c.thresholds:
                if s not in th.schemes:
                    continue
                rec = recs[(s, max(res_list))]
                v = rec["metrics"].get(th.metric)
                ok = th.check(v)
                passed += ok
                failed += not ok
                checks.append((s, th, v, ok))
        orders = {}
        if c.order_metric:
            for s in schemes:
                orders[s] = convergence_order([recs[(s, r)] for r in res_list], c.order_metric)
        sections.append((c, fig, rows, checks, orders))
    md = render_markdown(sections, quick, schemes, out, passed, failed, wallclock.perf_counter() - start)
    (out / "report.md").write_text(md)
    (out / "report.html").write_text(render_html(sections, quick, schemes, out, passed, failed))
    return {"passed": passed, "failed": failed, "report": str(out / "report.md")}


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if math.isfinite(v) else str(v)
    return str(v)


def render_markdown(sections, quick, schemes, out, passed, failed, seconds) -> str:
    lines = ["# vesph validation report", "",
             f"Mode: {'quick' if quick else 'full'}; schemes: {', '.join(schemes)}; vesph {__version__}.",
             f"Thresholds: {passed} passed, {failed} failed. Produced by `vesph validate"
             f"{' --quick' if quick else ''} --out DIR` in {seconds:.0f} s.", ""]
    for c, fig, rows, checks, orders in sections:
        lines += [f"## {c.key}", "", c.setup, ""]
        if fig:
            lines += [f"![{c.key}]({fig.relative_to(out).as_posix()})", ""]
        metric_names = sorted({k for _, _, rec in rows for k in rec.get("metrics", {})
                               if not k.startswith("abs_")})
        lines.append("| scheme | resolution | N | steps | s | " + " | ".join(metric_names) + " |")
        lines.append("|---" * (5 + len(metric_names)) + "|")
        for s, r, rec in rows:
            if "error" in rec:
                lines.append(f"| {s} | {r} | – | – | – | failed: {rec['error'][:120]} |")
                continue
            lines.append(f"| {s} | {r} | {rec.get('n')} | {rec.get('steps')} | {rec.get('seconds', 0):.1f} | "
                         + " | ".join(_fmt(rec["metrics"].get(m)) for m in metric_names) + " |")
        if orders:
            lines += ["", f"Convergence order of {c.order_metric} between the two finest resolutions: "
                      + ", ".join(f"{s} {_fmt(o)}" for s, o in orders.items()) + "."]
        if checks:
            lines += ["", "| scheme | threshold | value | source | result |", "|---|---|---|---|---|"]
            for s, th, v, ok in checks:
                lines.append(f"| {s} | {th.metric} {th.op} {th.value:g} | {_fmt(v)} | {th.source} | "
                             f"{'pass' if ok else '**FAIL**'} |")
        lines.append("")
    return "\n".join(lines)


def render_html(sections, quick, schemes, out, passed, failed) -> str:
    e = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>vesph validation</title>",
             "<style>body{font-family:sans-serif;max-width:70em;margin:auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}.fail{color:#b00;font-weight:bold}</style>",
             "</head><body>", "<h1>vesph validation report</h1>",
             f"<p>Mode: {'quick' if quick else 'full'}; schemes: {e(', '.join(schemes))}. "
             f"Thresholds: {passed} passed, {failed} failed.</p>"]
    for c, fig, rows, checks, orders in sections:
        parts.append(f"<h2>{e(c.key)}</h2><p>{e(c.setup)}</p>")
        if fig:
            parts.append(f"<img src='{e(fig.relative_to(out).as_posix())}' style='max-width:100%'>")
        metric_names = sorted({k for _, _, rec in rows for k in rec.get("metrics", {}) if not k.startswith("abs_")})
        parts.append("<table><tr><th>scheme</th><th>resolution</th><th>N</th><th>steps</th><th>s</th>"
                     + "".join(f"<th>{e(m)}</th>" for m in metric_names) + "</tr>")
        for s, r, rec in rows:
            cells = ([e(rec.get("error", ""))[:120]] if "error" in rec
                     else [_fmt(rec["metrics"].get(m)) for m in metric_names])
            parts.append(f"<tr><td>{e(s)}</td><td>{r}</td><td>{rec.get('n', '')}</td><td>{rec.get('steps', '')}</td>"
                         f"<td>{rec.get('seconds', 0):.1f}</td>" + "".join(f"<td>{x}</td>" for x in cells) + "</tr>")
        parts.append("</table>")
        if checks:
            parts.append("<table><tr><th>scheme</th><th>threshold</th><th>value</th><th>source</th><th>result</th></tr>")
            for s, th, v, ok in checks:
                res = "pass" if ok else "<span class='fail'>FAIL</span>"
                parts.append(f"<tr><td>{e(s)}</td><td>{e(th.metric)} {e(th.op)} {th.value:g}</td><td>{_fmt(v)}</td>"
                             f"<td>{e(th.source)}</td><td>{res}</td></tr>")
            parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
