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
    op: str            # "<", "<=" or ">"
    value: float
    schemes: tuple     # the schemes expected to meet it
    source: str        # where the number comes from
    resolution: object = "finest"  # "finest", "all", a number or ("from", n): at the case's finest resolution,
    #                                at each, at that one (where a reference was measured at it), or from n up
    full_only: bool = False     # checked only by the full suite (an order over its resolutions)

    def check(self, v: float) -> bool:
        if v is None or not math.isfinite(v):
            return False
        return {"<": v < self.value, "<=": v <= self.value, ">": v > self.value, ">=": v >= self.value}[self.op]


#: a threshold on ORDER + metric holds the order of convergence of that metric from the case's
#: coarsest resolution to its finest (`overall_order`), checked once, at the finest
ORDER = "order of "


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
    snapshots_full: Optional[int] = None  # the full suite's, where its end differs (None: snapshots)
    thresholds: list = field(default_factory=list)
    order_metric: Optional[str] = None   # report the convergence order of this metric
    setup: str = ""
    extra: tuple = ()      # extra --set overrides
    options: dict = field(default_factory=dict)  # the problem's own keys (problem.KEY), e.g. {"test": 3}
    name: Optional[str] = None       # the case's key, when problem-Dd is not unique
    schemes: Optional[tuple] = None  # the schemes it runs unless --schemes is given (None: DEFAULT_SCHEMES)
    pa_evolve: bool = True           # pa with PA_SETTINGS (evolved Z) rather than its default iterate mode
    columns: Optional[tuple] = None  # the metrics the report's table shows (None: all)
    on_request: bool = False         # run only when --problems names its key (too long for the suite's 2 hours)
    #: schemes ("scheme", or "scheme@resolution" for one resolution) the full suite does not run here,
    #: each with the reason (its cost): they are reported as failing to complete, with that reason; the
    #: quick suite runs them
    full_skip: dict = field(default_factory=dict)

    @property
    def key(self) -> str:
        return self.name or f"{self.problem}-{self.dim}d"

    def overrides(self) -> list:
        return [f"problem.{k}={v}" for k, v in self.options.items()] + list(self.extra)


ALL = ("ssph", "disph", "pa:0.25", "pa:0.1", "volume")
#: the settings that converge (disph, measured): Wendland C6 with about 120 neighbours (the cubic
#: spline has 13) and the Cullen & Dehnen switch decaying 4x faster than its default. Gresho's v_phi
#: then converges at order 0.73 from 32 to 128 (the default cubic spline gives 0.17), and the
#: Kelvin–Helmholtz mode grows as the grid reference's: M(1.5) is 8% low at 64 (the defaults: 63% low)
CONVERGING = ("hydro.kernel=wendland-c6", "hydro.eta=2.6", "viscosity.time_dependent=true",
              "viscosity.decay_length=0.2")
DI = ("disph", "pa:0.25", "pa:0.1", "volume")
#: issue 14 item 3's targets for the square at t = 8 and at its default resolution (64 per unit length
#: outside the square): (metric, bound, what it is, SWIFT's pressure-energy value)
SQUARE_TARGETS = (("pressure_spread", 0.1, "uniform pressure, (max - min) / median P", "0.30"),
                  ("rms_speed", 0.002, "the rms speed of a static solution", "0.0038"))
SQUARE_RESOLUTION = 64
#: the Kelvin–Helmholtz cases: their set-up, their end in the full suite (issue 14 item 4's time) and
#: the source of its target
KH_SETUP = ("McNally, Lyra & Passy (2012): ρ = 1 | 2, v_x = ±0.5, ramps of width 0.025, v_y = 0.01 sin 4πx; "
            "M(t) is their mode amplitude; mode_amplitude_error is M / M_ref - 1 against the grid reference "
            "of vesph.exact.kh (a Godunov code at 256², within 3.0% of 128² for t ≤ 1.5).")
KH_END = 1.5
#: the schemes run with the converging settings: standard SPH beside the two density-independent ones
#: that measured best (at 64: ssph 36% low at t = 1.5, disph 8%, pa 5%)
KH_CONVERGING = ("ssph", "disph", "pa:0.25")
KH_TARGET = ("issue 14 item 4: M(t) within 10% of the reference by t = 1.5 at 256 (the reference: a converged "
             "grid run, vesph.exact.kh)")
CONV = ("ssph", "disph", "pa:0.25", "pa:0.1")
#: a threshold that is vesph's own measurement with a margin: it guards against regressions, it is
#: not a statement about the physics
M = "regression guard: measured in quick mode, vesph 0.1.0, with a margin"

#: every scheme of issue 13 (the notes suggest 1/10 <= alpha <= 1/5 for pa): the strong-shock
#: and explosion cases run them all, each held to the same thresholds
EVERY = ("ssph", "disph", "pa:0.1", "pa:0.2", "pa:0.25", "pa:0.5", "volume")
PA = tuple(s for s in EVERY if s.startswith("pa:"))


def _pa_iterations() -> Threshold:
    return Threshold("solver_iterations_median", "<=", 10, PA, "issue 13 item 5: pa's cost in its iterate "
                     "mode, a median of at most 10 iterations per step", "all")


#: why the full suite leaves volume out of the long self-gravitating runs (its quick runs fail them)
VOLUME_UNDER_GRAVITY = ("its steps collapse under self-gravity (the quick suite's polytrope took 3677 steps and "
                        "1355 s to t = 3 at 16, and its Evrard run reached only t = 1.77 in 6000 steps at 12), and a "
                        "step costs 0.7 s at 10^4 particles, so these runs alone would take more than the suite's "
                        "two hours (issue 17)")

#: why the full suite runs pa's polytrope only at 16
PA_POLYTROPE = ("at 16 its central density grows 168-fold by t = 10 and its steps collapse (2945 steps and 135 s, "
                "against ssph's 781 and 15 s), and at 27 the run would take about half an hour of the suite's two "
                "hours (issue 17)")

#: the source of the self-gravitating runs' energy threshold
SELF_GRAVITY_ENERGY = "issue 17 item 2: total energy (kinetic, thermal, potential) to 0.5%"

#: the source of the Evrard convergence thresholds (a judgment, not a measurement: first order is what a
#: shock-capturing method reaches where the flow has a shock, and the margin allows for two resolutions)
EVRARD_CONVERGES = ("issue 17 item 4: the profiles converge to the 1-D reference; with a shock in the flow, "
                    "L1 errors converge at first order in the spacing at best (LeVeque 2002, Finite Volume "
                    "Methods for Hyperbolic Problems), and order ≥ 0.5 between two resolutions asks for half")

#: SWIFT's best L1 errors at vesph's default 1-D resolution, measured side by side (issue 14): on Sod its
#: minimal SPH, on Toro 3 minimal SPH with its time-step limiter (L1 / (ρ 5, v 19.6, P 1000))
SWIFT_BEST = {"sod": {"l1_rho": 0.00452, "l1_v": 0.00979, "l1_p": 0.00542},
              "strong-shock": {"l1_rho": 0.0066 * 5, "l1_v": 0.0064 * 19.6, "l1_p": 0.0056 * 1000}}
#: the schemes held to SWIFT's best: pa, the best density-independent one, and ssph, against SWIFT's
#: own standard SPH (issue 14 item 2)
AGAINST_SWIFT = ("ssph", "pa:0.1", "pa:0.25")
#: the resolution (particles per unit length) SWIFT_BEST was measured at, and is checked at
SWIFT_RESOLUTION = 400


def _against_swift(problem: str) -> list:
    best = SWIFT_BEST[problem]
    return [Threshold(m, "<=", v, AGAINST_SWIFT, f"SWIFT 2026.04's best at {SWIFT_RESOLUTION} particles per unit "
                      f"length, {'minimal SPH' if problem == 'sod' else 'minimal SPH with its limiter'}, run "
                      "beside vesph (issue 14 item 2)", SWIFT_RESOLUTION) for m, v in best.items()]


#: Toro (2009) table 4.3 / section 6.4 star states, from the exact solver
TORO = "Toro (2009), exact Riemann solution (star states, ch. 4)"
#: the columns of the Riemann cases' tables (record.json holds every metric)
TUBE_COLUMNS = ("l1_rho", "l1_v", "l1_p", "shock_position_error",
                *(f"plateau_{q}_error_{r}" for r in ("star_left", "star_right") for q in ("rho", "v", "p")),
                "plateau_particles", "plateau_max_error", "energy_drift")


def _riemann_case(test: int) -> Case:
    from .problems.toro import TESTS

    t = TESTS[test]
    plateau = test in (1, 3, 4)
    return Case("riemann", 1, (400,), (200, 400), name=f"riemann-1d-test{test}", options={"test": test},
                schemes=EVERY, pa_evolve=False, columns=TUBE_COLUMNS, order_metric="l1_rho",
                setup=f"Toro's test {test} ({t.about}): (ρ, v, P) = ({t.left.rho:g}, {t.left.v:g}, {t.left.p:g} | "
                      f"{t.right.rho:g}, {t.right.v:g}, {t.right.p:g}), γ = 1.4, t = {t.t_end:g}, in the "
                      "riemann problem's long periodic tube, 400 particles per unit length left (the default); "
                      "pa iterates y every step (its default). Plateaus: the star regions either side of the "
                      "contact, shrunk by max(20% of their width, 4 particle spacings)."
                      + ("" if plateau else {2: " No plateau threshold: the star regions are near vacuum and hold "
                                              "no particle at this resolution (NaN); every scheme must complete.",
                                              5: " No plateau threshold (issue 13 asks for tests 1, 3 and 4); the "
                                              "plateaus are reported, and every scheme must complete."}[test]),
                thresholds=([Threshold("plateau_max_error", "<", 0.01, EVERY, TORO + "; issue 13 item 2: every "
                                       "plateau's mean ρ, v and P within 1%")] if plateau else [])
                + [_pa_iterations()])


def _sedov_case(dim: int, quick: tuple, full: tuple) -> Case:
    xi0 = {2: 1.15379, 3: 1.15167}[dim]
    return Case("sedov", dim, quick, full, figure="radial", schemes=EVERY, pa_evolve=False,
                order_metric="shell_density_l1",
                setup=f"E = 1, shared equally by the {12 if dim == 2 else 32} particles within 2 spacings of the "
                      "origin (as in SWIFT's SedovBlast examples), in ρ0 = 1, P0 = 1e-5, γ = 5/3, "
                      f"{dim}-D, {'48²' if dim == 2 else '32³'} particles "
                      "(problem.resolution; the 3-D default of vesph run is 16³, too coarse for this); pa "
                      "iterates y every step (its default). Shell radius: the outer half maximum of the mass "
                      "density of radial shells one lattice spacing wide (independent of each scheme's density "
                      "estimate), averaged over four origins of the shell edges (0, 1/4, 1/2, 3/4 of a "
                      "spacing; with one origin the lattice planes alias into the shells: "
                      "shell_shock_radius_spread), against the self-similar radius. "
                      "shell_shock_radius_binning_bias is the same estimator on the exact profile.",
                thresholds=[Threshold("abs_shell_shock_radius_error", "<", 0.05, EVERY,
                                      f"Sedov (1959) self-similar radius, ξ0 = {xi0} ({dim}-D, γ = 5/3); issue 13 "
                                      "item 3", ("from", min(quick))),  # the full suite's 3-D 16^3 is
                            #                                                   for its convergence order only
                            Threshold("abs_energy_drift", "<", 1e-3, EVERY, "total energy is conserved (the "
                                      "Euler equations); issue 13 item 3", "all"),
                            _pa_iterations()])


POLYTROPE_SETUP = ("The n = 1 polytrope (M = R = G = 1, γ = 2) from the Lane–Emden solution, on a stretched "
                   "lattice, softening 0.01; its dynamical time is 1 (quick mode: t = 3, the full suite t = 10). The "
                   "thresholds are checked at the finest resolution (the full suite's 27 is issue 17's 10^4 "
                   "particles); 16 gives the convergence order.")


def _polytrope_thresholds(schemes):
    """Issue 17 item 3's bounds on the polytrope, for `schemes`."""
    return [Threshold("abs_r90_error", "<", 0.02, schemes, "issue 17 item 3: the radius within 2% (the radius "
                      "holding 90% of the mass, against Lane–Emden's)"),
            Threshold("abs_central_density_error", "<", 0.05, schemes, "issue 17 item 3: the central density "
                      "within 5% (the innermost 1% of the mass, against Lane–Emden's)")]


SUITE = [
    Case("sod", 1, (100, 200, 400), (100, 200, 400, 800), setup="Sod (1, 0, 1 | 0.125, 0, 0.1), γ = 1.4, t = 0.2; "
         "equal masses, periodic tube -1 < x < 1, errors over |x| < 0.5.", order_metric="l1_rho",
         thresholds=[Threshold("l1_rho", "<", 0.01, CONV, "exact Riemann solution, Toro 2009 ch. 4; 400 particles"),
                     Threshold("l1_v", "<", 0.02, CONV, "exact Riemann solution, Toro 2009 ch. 4"),
                     Threshold("l1_p", "<", 0.01, CONV, "exact Riemann solution, Toro 2009 ch. 4"),
                     Threshold("l1_rho", "<", 0.03, ("volume",), M + " (0.019)"),
                     *_against_swift("sod")]),
    Case("sod", 3, (16,), (16, 32, 64), figure="tube", order_metric="l1_rho",
         setup="The 3-D Sod tube on lattices, cross-section 16 left "
         "spacings, binned along x.", thresholds=[Threshold("l1_rho", "<", 0.07, ALL, M + " (0.043-0.049)")]),
    Case("strong-shock", 1, (400,), (400, 800), schemes=EVERY, pa_evolve=False, columns=TUBE_COLUMNS,
         order_metric="l1_rho",
         setup="Toro's test 3 (1, 0, 1000 | 1, 0, 0.01), γ = 1.4, t = 0.012, in the -1 < x < 1 tube (the seam's "
         "waves reach |x| < 0.5 at t = 0.0134); pa iterates y every step (its default). The plateaus are the "
         "star regions either side of the contact (star_right: the shell between contact and shock).",
         thresholds=[Threshold("plateau_max_error", "<", 0.01, EVERY, TORO + ": p* = 460.894, u* = 19.5975, "
                               "ρ*L = 0.57506, ρ*R = 5.99924; issue 13 item 2", "all"),
                     Threshold("abs_shock_position_error", "<", 0.02, EVERY, "the exact shock at S t, S = 23.5175 "
                               "(Toro 2009), to 8 unshocked spacings at 400", "all"),
                     *_against_swift("strong-shock"),
                     _pa_iterations()]),
    *(_riemann_case(test) for test in (1, 2, 3, 4, 5)),
    Case("contact", 1, (100,), (100, 200), end_quick=0.5, figure="tube", order_metric="pressure_blip",
         setup="A density jump of 4 at "
         "uniform pressure P0 = 1, at rest; metric: the pressure blip max|P - P0|/P0 near the contacts. In 1-D "
         "about 4 neighbours meet a spacing jump of 4, so every scheme keeps a blip.",
         thresholds=[Threshold("pressure_blip", "<", 0.45, DI, M + " (0.29-0.37; ssph 0.49)"),
                     Threshold("pressure_blip", "<", 0.6, ("ssph",), M)]),
    Case("contact", 2, (32,), (32, 64), end_quick=0.5, figure="map", order_metric="pressure_blip",
         setup="The 2-D contact: a density jump of 4 "
         "at uniform pressure, at rest.",
         thresholds=[Threshold("pressure_blip", "<", 0.25, DI, M + " (0.16-0.20)"),
                     Threshold("pressure_blip", "<", 0.45, ("ssph",), M + " (0.36)")]),
    Case("square", 2, (32,), (32, 64), end_quick=1.0, end_full=8.0, figure="map", order_metric="pressure_spread",
         setup="Saitoh & Makino (2013): "
         "ρ = 4 inside |x|, |y| < 0.25, 1 outside, P = 2.5, γ = 5/3, equal masses; quick mode stops at t = 1. "
         "squareness is 1 for the initial square and 0 for a disc.",
         thresholds=[Threshold("squareness", ">", 0.5, DI, M + " (0.67-1.02; ssph -0.13); Saitoh & Makino "
                               "2013: DISPH keeps the square"),
                     Threshold("mach_rms", "<", 0.07, ALL, M + " (0.018-0.048)"),
                     *(Threshold(m, "<=", v, DI, f"issue 14 item 3: {what} at t = 8 (SWIFT's pressure-energy scheme "
                                 f"reaches {swift} on the same set-up, issue 14)", SQUARE_RESOLUTION, full_only=True)
                       for m, v, what, swift in SQUARE_TARGETS)]),
    Case("kh", 2, (32, 64), (64, 128), end_quick=1.0, end_full=KH_END, figure="series", snapshots=10,
         snapshots_full=15,
         order_metric="mode_amplitude_error", setup=KH_SETUP,
         thresholds=[Threshold("mode_amplitude", ">", 0.02, ALL, M + " (0.032-0.039); the seed is 0.01: the mode "
                               "must grow")]),
    Case("kh", 2, (), (64, 128), end_full=KH_END, figure="series", snapshots=15, name="kh-2d-wendland-c6",
         schemes=KH_CONVERGING, extra=CONVERGING, order_metric="mode_amplitude_error",
         setup=KH_SETUP + " With the settings that converge: " + ", ".join(CONVERGING) + "; the full suite only.",
         thresholds=[Threshold("abs_mode_amplitude_error", "<", 0.1, KH_CONVERGING, KH_TARGET + "; checked here "
                               "at the suite's finest, 128")]),
    Case("kh", 2, (64,), (64, 128, 256), end_quick=KH_END, end_full=KH_END, figure="series", snapshots=15,
         name="kh-2d-convergence", on_request=True, order_metric="mode_amplitude_error", schemes=KH_CONVERGING,
         extra=CONVERGING,
         setup=KH_SETUP + " With the settings that converge (" + ", ".join(CONVERGING) + "), at 64, 128 and 256 "
         "to t = 1.5; it runs only when named (--problems kh-2d-convergence): at 256 a scheme takes about 15 "
         "minutes on 2 cores (disph: 1005 s, beside other work).",
         thresholds=[Threshold("abs_mode_amplitude_error", "<", 0.1, KH_CONVERGING, KH_TARGET, 256)]),
    _sedov_case(2, (48,), (48, 96)),
    _sedov_case(3, (32,), (16, 32)),
    Case("gresho", 2, (32, 64), (32, 64, 128), end_quick=0.5, figure="radial", order_metric="vphi_l1",
         setup="The Gresho–Chan vortex, ρ = 1; L1 of v_φ against the steady profile (quick mode: t = 0.5).",
         thresholds=[Threshold("vphi_l1", "<", 0.15, ALL, M + " (0.09-0.12)")]),
    Case("gresho", 2, (32, 64), (32, 64, 128), end_quick=0.5, figure="radial", order_metric="vphi_l1",
         name="gresho-2d-wendland-c6", schemes=("disph",), extra=CONVERGING,
         setup="The Gresho–Chan vortex as above, with the settings that converge (issue 14 item 5): "
         + ", ".join(CONVERGING) + ".",
         thresholds=[Threshold(ORDER + "vphi_l1", ">=", 0.7, ("disph",),
                               "issue 14 item 5: order ≥ 0.7 from 32 to 128 (the full suite, t = 1)",
                               full_only=True)]),
    Case("noh", 2, (50,), (50, 100), figure="radial", schemes=EVERY, pa_evolve=False,
         order_metric="post_shock_density_error",
         setup="Noh's implosion, v = -r̂, ρ0 = 1, P0 = 1e-6, γ = 5/3, t = 0.6 (shock at r = 0.2), 50 particles "
         "per unit length (the default); post-shock means over 0.05 < r < 0.8 R_s. pa iterates y every step "
         "(its default).",
         thresholds=[Threshold("abs_post_shock_density_error", "<", 0.1, EVERY, "Noh (1987): ρ = 16 behind the "
                               "shock (2-D, γ = 5/3); issue 13 item 4", "all"),
                     Threshold("abs_post_shock_pressure_error", "<", 0.1, EVERY, "Noh (1987): P = 16/3 behind the "
                               "shock; issue 13 item 4", "all"),
                     _pa_iterations()]),
    Case("plummer", 3, (16,), (16, 27), figure="radial", schemes=("disph",), order_metric="lagrangian_r50_error",
         setup="A Plummer sphere (a = G = M = 1, 99% of its mass), gravity only (hydro.forces: false), velocities "
         "from its distribution function, softening 0.01, t = 5 (about five crossing times). Lagrangian radii "
         "against the sphere's; the virial ratio 2K/|W|.",
         thresholds=[Threshold("abs_lagrangian_r50_error", "<", 0.03, ("disph",), "Plummer (1911): the sphere "
                               "is in equilibrium, its half-mass radius stays; 0.03 is 3 N^-1/2 at 10^4 particles "
                               "(the sampling noise)", "all"),
                     Threshold("abs_energy_drift", "<", 0.005, ("disph",), SELF_GRAVITY_ENERGY, "all")]),
    Case("polytrope", 3, (16,), (16, 27), end_quick=3.0, end_full=10.0, figure="radial", order_metric="r90_error",
         full_skip={"volume": VOLUME_UNDER_GRAVITY, "pa:0.25@27": PA_POLYTROPE},
         setup=POLYTROPE_SETUP, thresholds=_polytrope_thresholds(DEFAULT_SCHEMES)),
    Case("polytrope", 3, (16,), (16, 27), end_quick=3.0, end_full=10.0, figure="radial", order_metric="r90_error",
         name="polytrope-3d-lagrangian", schemes=("disph", "pa:0.25", "pa:0.75"), extra=("scheme.law=lagrangian",),
         setup=POLYTROPE_SETUP + " disph and pa with the Lagrangian pair law (scheme.law: lagrangian, "
         "formulations.md (F46), (F47) for disph, (F48)-(F50) for pa, whose h follows the number density).",
         thresholds=_polytrope_thresholds(("disph", "pa:0.25", "pa:0.75"))),
    Case("evrard", 3, (27,), (12, 27), figure="radial", order_metric="l1_rho",
         setup="Evrard's (1988) collapse, ρ = 1/(2πr), u = 0.05, γ = 5/3, G = M = R = 1, softening 0.01, "
         "t = 0.8, about 10^4 particles; against the 1-D Lagrangian reference of vesph.exact.evrard at 5000 "
         "shells (energy conserved to 1e-8; 2500 shells differ from it by 0.5% in L1 density).",
         thresholds=[Threshold("abs_energy_drift", "<", 0.005, DEFAULT_SCHEMES, SELF_GRAVITY_ENERGY, "all"),
                     Threshold("angular_momentum", "<", 0.005, DEFAULT_SCHEMES, "issue 17 item 2: angular momentum to "
                               "0.5% (|L| against Σ m |r| |v|; the exact flow is radial)", "all"),
                     Threshold("l1_rho", "<", 0.6, DEFAULT_SCHEMES, M + " (0.35-0.46 at 10^4)"),
                     Threshold("l1_v", "<", 0.3, DEFAULT_SCHEMES, M + " (0.15-0.22 at 10^4)")]),
    Case("evrard", 3, (27,), (27, 58), figure="radial", name="evrard-3d-convergence", on_request=True,
         order_metric="l1_rho",
         setup="Evrard's collapse as above at t = 0.8, at about 10^4 and 10^5 particles (resolutions 27 and 58). "
         "It runs only when named (--problems "
         "evrard-3d-convergence): at 10^5 a scheme takes 20 minutes to hours on one core, beyond the full "
         "suite's two hours.",
         thresholds=[Threshold(ORDER + f"l1_{q}", ">=", 0.5, DEFAULT_SCHEMES, EVRARD_CONVERGES, full_only=True)
                     for q in ("rho", "v", "u")]),
    Case("evrard", 3, (12,), (12, 16), end_quick=3.0, end_full=3.0, figure="radial", order_metric="energy_drift",
         name="evrard-3d-t3", extra=("time.max_steps=6000",), full_skip={"volume": VOLUME_UNDER_GRAVITY},
         setup="Evrard's collapse as above, to t = 3 (resolution 12: 900 particles; 16: 2176), in at most 6000 "
         "steps (a run whose steps collapse does not reach t = 3 and fails). The full suite stops at 16: at 27 "
         "(10^4 particles) the three schemes that complete would take about 25 minutes together.",
         thresholds=[Threshold("abs_energy_drift", "<", 0.005, DEFAULT_SCHEMES, SELF_GRAVITY_ENERGY, "all"),
                     Threshold("angular_momentum", "<", 0.005, DEFAULT_SCHEMES, "issue 17 item 2: angular momentum to "
                               "0.5% (|L| against Σ m |r| |v|)", "all")]),
]


#: pa evolves Z and re-synchronises it by iteration every 10 steps in the cases with pa_evolve (sod,
#: contact, square, kh, gresho): iterating every step costs 5-10 times more there and changes the
#: metrics by less than their spread. The strong-shock and explosion cases run pa as it is by default.
PA_SETTINGS = ("scheme.z_update=evolve", "scheme.resync_every=10")

#: what a record holds; a change makes every earlier record stale (not reused)
RECORD_FORMAT = 2


def scheme_overrides(spec: str, pa_evolve: bool = True) -> list:
    """The spec's overrides, with the suite's pa settings where `pa_evolve`."""
    sets = scheme_spec_overrides(spec)
    return sets + list(PA_SETTINGS) if pa_evolve and spec.partition(":")[0] == "pa" else sets


def case_schemes(case: Case, schemes=None) -> tuple:
    """The schemes `case` runs: `schemes` if given (--schemes), else its own, else DEFAULT_SCHEMES."""
    return tuple(schemes) if schemes else (case.schemes or DEFAULT_SCHEMES)


def _engine_fingerprint() -> str:
    from . import _engine

    digest = hashlib.sha256(Path(_engine.__file__).read_bytes()).hexdigest()[:16]
    return f"{__version__}:{digest}"


def derived(metrics: dict) -> dict:
    """Adds absolute values of the errors and of the energy drift, so that every threshold reads as a bound."""
    out = dict(metrics)
    for k in list(metrics):
        if k.endswith("_error") or k == "energy_drift":
            out["abs_" + k] = abs(metrics[k])
    return out


def solver_iterations(steps_csv: Path) -> list:
    """The solver_iterations column of a run's steps.csv (the scheme solver's iterations of each
    step: pa's y iteration, volume's sweeps; 0 for ssph and disph), [] without one."""
    import csv

    try:
        with open(steps_csv, newline="") as f:
            return [float(row["solver_iterations"]) for row in csv.DictReader(f) if row.get("solver_iterations")]
    except (OSError, KeyError, ValueError):
        return []


def run_one(case: Case, scheme: str, resolution: int, quick: bool, out: Path, progress) -> dict:
    """Runs (or reuses) one case/scheme/resolution; returns its record: its metrics (with the
    relative change of the total energy, energy_drift, and solver_iterations_median, the median
    over its steps of the scheme solver's iterations), or the error that stopped it."""
    from .errors import VesphError
    from .run import run

    sets = [f"problem.dim={case.dim}", f"problem.resolution={resolution}", "output.plot=false",
            f"output.snapshots={case.snapshots if quick or not case.snapshots_full else case.snapshots_full}",
            *scheme_overrides(scheme, case.pa_evolve), *case.overrides()]
    end = case.end_quick if quick else case.end_full
    if end is not None:
        sets.append(f"time.end={end}")
    params = for_target(problem=case.problem, overrides=sets)
    d = out / "runs" / case.key / scheme.replace(":", "-") / str(resolution)
    key = hashlib.sha256((params.to_yaml() + _engine_fingerprint() + f"record {RECORD_FORMAT}").encode()).hexdigest()
    record_path = d / "record.json"
    if record_path.exists():
        rec = json.loads(record_path.read_text())
        if rec.get("key") == key:
            progress(f"{case.key} {scheme} {resolution}: reused")
            return rec
    start = wallclock.perf_counter()
    rec = {"key": key, "problem": case.problem, "dim": case.dim, "scheme": scheme, "resolution": resolution}
    skip = case.full_skip.get(f"{scheme}@{resolution}", case.full_skip.get(scheme))
    if not quick and skip:
        progress(f"{case.key} {scheme} {resolution}: not run")
        return {**rec, "error": f"not run by the full suite: {skip}", "metrics": {}, "seconds": 0.0}
    (d / "steps.csv").unlink(missing_ok=True)      # an earlier run's log is no record of this one
    try:
        r = run(params, out_dir=d, quiet=True, plot=False, overwrite=True)  # a case re-run replaces its output
        final = r.arrays
        metrics = problems.metrics(case.problem, final, r.time, r.problem)
        metrics["energy_drift"] = float(r.energy_drift)
        rec.update(time=r.time, steps=r.steps, seconds=r.wall_seconds, n=len(final["masses"]),
                   metrics=derived(metrics))
        if case.figure == "series":
            series = []
            for snap in sorted(d.glob("snapshot_*.hdf5")):
                s = read_snapshot(snap)
                series.append((s["time"], problems.metrics(case.problem, s, s["time"], r.problem)))
            rec["series"] = [(t, m) for t, m in series]
    except (RuntimeError, ValueError, VesphError) as e:
        rec.update(error=str(e), metrics={}, seconds=wallclock.perf_counter() - start)
    iterations = solver_iterations(d / "steps.csv")
    if iterations:
        rec["solver_iterations_median"] = float(np.median(iterations))
        rec["solver_iterations_max"] = float(np.max(iterations))
        if "error" in rec:
            rec["steps"] = len(iterations)          # the steps completed before the failure
        else:
            rec["metrics"]["solver_iterations_median"] = rec["solver_iterations_median"]
    d.mkdir(parents=True, exist_ok=True)
    record_path.write_text(json.dumps(rec, indent=1, default=float))
    progress(f"{case.key} {scheme} {resolution}: {rec.get('seconds', 0):.1f} s"
             + (f"  FAILING: {rec['error'][:80]}" if "error" in rec else ""))
    return rec


def convergence_order(records: list, metric: str) -> Optional[float]:
    # the order of the error's magnitude (a signed error such as Noh's post-shock one may flip sign)
    pts = sorted((r["resolution"], abs(r["metrics"][metric])) for r in records if r["metrics"].get(metric))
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
        any_snap["params"].get("hydro.gamma", 5 / 3)), **case.options)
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
        if case.problem == "kh":
            from .exact import kh as kh_reference

            ax.semilogy(kh_reference.TIMES, kh_reference.REFERENCE, "k-", lw=2, alpha=0.5,
                        label=f"grid reference ({kh_reference.REFERENCE_N}²)")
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
                ax.plot(rr, profile.reference(rr, t) if profile.timed else profile.reference(rr), "k-", lw=1)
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


#: the check every run gets: it reaches time.end (the engine raised no error)
COMPLETES = Threshold("completes", ">", 0.5, (), "the run reaches time.end without an error", "all")


def overall_order(records: list, metric: str) -> Optional[float]:
    """The order of convergence of |metric| from the coarsest resolution to the finest."""
    pts = sorted((r["resolution"], abs(r["metrics"][metric])) for r in records if r["metrics"].get(metric))
    if len(pts) < 2:
        return None
    (n0, e0), (n1, e1) = pts[0], pts[-1]
    return math.log(e0 / e1) / math.log(n1 / n0)


def check_value(th: Threshold, rec: dict, records: list = ()):
    """The value `th` is checked on: 1 or 0 for COMPLETES, an order over `records` (the scheme's
    records at every resolution) for ORDER thresholds, else the record's metric (None if absent)."""
    if th is COMPLETES:
        return 0.0 if "error" in rec else 1.0
    if th.metric.startswith(ORDER):
        return overall_order(records, th.metric[len(ORDER):])
    return rec["metrics"].get(th.metric)


def selected_cases(problem_names=None) -> list:
    """The cases `problem_names` names (problems, PROBLEM-Dd or case keys; None: the whole suite).
    A case `on_request` runs only when its key is named."""
    if problem_names:
        unknown = set(problem_names) - {c.problem for c in SUITE} - {c.key for c in SUITE}
        if unknown:
            raise ValueError(f"unknown problem(s) {', '.join(sorted(unknown))} "
                             f"(known: {', '.join(sorted({c.problem for c in SUITE} | {c.key for c in SUITE}))})")
    return [c for c in SUITE if c.key in (problem_names or ())
            or (not c.on_request and (problem_names is None or c.problem in problem_names))]


def validate(out, quick: bool = True, schemes=None, problem_names=None, stream=sys.stderr) -> dict:
    """Runs the suite; writes OUT/report.md and OUT/report.html; returns {'passed': n, 'failed': n,
    'failing': [(case, scheme, resolution, what)], 'report': path}. `schemes` (a list of specs such
    as 'pa:0.1') replaces every case's own (`case_schemes`). Every run is checked to complete, and
    each threshold at the case's finest resolution (or at each, for resolution 'all')."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [c for c in selected_cases(problem_names) if (c.quick if quick else c.full)]  # some run only in full
    jobs = [(c, s, r) for c in cases for s in case_schemes(c, schemes) for r in (c.quick if quick else c.full)]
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
    sections, passed, failed, failing = [], 0, 0, []
    for c in cases:
        recs = results[c.key]
        fig = figure(c, recs, out)
        res_list = c.quick if quick else c.full
        rows = []
        checks = []
        run_schemes = case_schemes(c, schemes)
        for s in run_schemes:
            for r in res_list:
                rows.append((s, r, recs[(s, r)]))
            for th in [COMPLETES] + list(c.thresholds):
                if th is not COMPLETES and (s not in th.schemes or (quick and th.full_only)):
                    continue
                for r in checked_resolutions(th, res_list):
                    rec = recs[(s, r)]
                    v = check_value(th, rec, [recs[(s, q)] for q in res_list])
                    ok = th.check(v)
                    passed += ok
                    failed += not ok
                    checks.append((s, r, th, v, ok))
                    if not ok:
                        failing.append((c.key, s, r, threshold_text(th)))
        orders = {}
        if c.order_metric and len(res_list) > 1:  # an order needs two resolutions
            for s in run_schemes:
                orders[s] = convergence_order([recs[(s, r)] for r in res_list], c.order_metric)
        sections.append((c, fig, rows, checks, orders))
    run_seconds = sum(rec.get("seconds", 0.0) for recs in results.values() for rec in recs.values())
    md = render_markdown(sections, quick, schemes, out, passed, failed, wallclock.perf_counter() - start, failing,
                         run_seconds)
    (out / "report.md").write_text(md)
    (out / "report.html").write_text(render_html(sections, quick, schemes, out, passed, failed, failing))
    return {"passed": passed, "failed": failed, "failing": failing, "report": str(out / "report.md")}


def checked_resolutions(th: Threshold, res_list: tuple) -> tuple:
    """The resolutions of a case at which a threshold is checked."""
    if th.resolution == "all":
        return tuple(res_list)
    if th.resolution == "finest":
        return (max(res_list),)
    if isinstance(th.resolution, tuple):                 # ("from", n): at n and finer
        return tuple(r for r in res_list if r >= th.resolution[1])
    return tuple(r for r in res_list if r == th.resolution)


def threshold_text(th: Threshold) -> str:
    return "completes" if th is COMPLETES else f"{th.metric} {th.op} {th.value:g}"


def _columns(case: Case, rows) -> list:
    """The metric columns of a case's table: case.columns, or every metric but the abs_ ones."""
    have = {k for _, _, rec in rows for k in rec.get("metrics", {})}
    if case.columns:
        return [m for m in case.columns if m in have]
    return sorted(k for k in have if not k.startswith("abs_") and k != "solver_iterations_median")


def _pa_mode(case: Case) -> str:
    return ("pa evolves Z, iterating every 10 steps (" + ", ".join(PA_SETTINGS) + ")" if case.pa_evolve
            else "pa iterates y every step (its default, z_update=iterate)")


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if math.isfinite(v) else str(v)
    return str(v)


def render_markdown(sections, quick, schemes, out, passed, failed, seconds, failing=(), run_seconds=None) -> str:
    """The report; `seconds` is this invocation's wall time, `run_seconds` the sum of its runs' own
    times, those reused from an earlier invocation included."""
    reused = "" if run_seconds is None else (f"; its runs' own times add up to {run_seconds:.0f} s, counting "
                                              "any reused from an earlier invocation")
    lines = ["# vesph validation report", "",
             f"Mode: {'quick' if quick else 'full'}; schemes: "
             f"{', '.join(schemes) if schemes else 'each case its own (listed in its section)'}; vesph {__version__}.",
             f"Thresholds: {passed} passed, {failed} failed. Produced by `vesph validate"
             f"{' --quick' if quick else ''} --out DIR` in {seconds:.0f} s{reused}.",
             "Every run is checked to complete; a source that begins \"regression guard\" is vesph's own "
             "measurement with a margin, the others come from exact solutions or the literature.", ""]
    if failing:
        lines += ["**FAILING:**", ""] + [f"- {k} {s} {r}: {what}" for k, s, r, what in failing] + [""]
    for c, fig, rows, checks, orders in sections:
        run_schemes = list(dict.fromkeys(s for s, _, _ in rows))
        lines += [f"## {c.key}", "", c.setup, "", f"Schemes: {', '.join(run_schemes)}; {_pa_mode(c)}.", ""]
        if fig:
            lines += [f"![{c.key}]({fig.relative_to(out).as_posix()})", ""]
        metric_names = _columns(c, rows)
        lines.append("| scheme | resolution | N | steps | s | solver iterations/step (median) | "
                     + " | ".join(metric_names) + " |")
        lines.append("|---" * (6 + len(metric_names)) + "|")
        for s, r, rec in rows:
            it = _fmt(rec.get("solver_iterations_median"))
            if "error" in rec:
                lines.append(f"| {s} | {r} | – | {rec.get('steps', '–')} | {rec.get('seconds', 0):.1f} | {it} | "
                             f"**FAILING**: {rec['error'][:160]} |")
                continue
            lines.append(f"| {s} | {r} | {rec.get('n')} | {rec.get('steps')} | {rec.get('seconds', 0):.1f} | {it} | "
                         + " | ".join(_fmt(rec["metrics"].get(m)) for m in metric_names) + " |")
        if orders:
            lines += ["", f"Convergence order of {c.order_metric} between the two finest resolutions: "
                      + ", ".join(f"{s} {_fmt(o)}" for s, o in orders.items()) + "."]
        if checks:
            lines += ["", "| scheme | resolution | threshold | value | source | result |", "|---|---|---|---|---|---|"]
            for s, r, th, v, ok in checks:
                lines.append(f"| {s} | {r} | {threshold_text(th)} | {_fmt(v)} | {th.source} | "
                             f"{'pass' if ok else '**FAILING**'} |")
        lines.append("")
    return "\n".join(lines)


def render_html(sections, quick, schemes, out, passed, failed, failing=()) -> str:
    e = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>vesph validation</title>",
             "<style>body{font-family:sans-serif;max-width:70em;margin:auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}.fail{color:#b00;font-weight:bold}</style>",
             "</head><body>", "<h1>vesph validation report</h1>",
             f"<p>Mode: {'quick' if quick else 'full'}; schemes: "
             f"{e(', '.join(schemes)) if schemes else 'each case its own'}. "
             f"Thresholds: {passed} passed, {failed} failed.</p>"]
    if failing:
        parts.append("<p class='fail'>FAILING:</p><ul>" + "".join(
            f"<li>{e(k)} {e(s)} {r}: {e(what)}</li>" for k, s, r, what in failing) + "</ul>")
    for c, fig, rows, checks, orders in sections:
        parts.append(f"<h2>{e(c.key)}</h2><p>{e(c.setup)}</p><p>{e(_pa_mode(c))}.</p>")
        if fig:
            parts.append(f"<img src='{e(fig.relative_to(out).as_posix())}' style='max-width:100%'>")
        metric_names = _columns(c, rows)
        parts.append("<table><tr><th>scheme</th><th>resolution</th><th>N</th><th>steps</th><th>s</th>"
                     "<th>solver iterations/step (median)</th>"
                     + "".join(f"<th>{e(m)}</th>" for m in metric_names) + "</tr>")
        for s, r, rec in rows:
            cells = ([f"<span class='fail'>FAILING</span>: {e(rec['error'][:160])}"] if "error" in rec
                     else [_fmt(rec["metrics"].get(m)) for m in metric_names])
            parts.append(f"<tr><td>{e(s)}</td><td>{r}</td><td>{rec.get('n', '')}</td><td>{rec.get('steps', '')}</td>"
                         f"<td>{rec.get('seconds', 0):.1f}</td><td>{_fmt(rec.get('solver_iterations_median'))}</td>"
                         + "".join(f"<td>{x}</td>" for x in cells) + "</tr>")
        parts.append("</table>")
        if checks:
            parts.append("<table><tr><th>scheme</th><th>resolution</th><th>threshold</th><th>value</th><th>source</th>"
                         "<th>result</th></tr>")
            for s, r, th, v, ok in checks:
                res = "pass" if ok else "<span class='fail'>FAILING</span>"
                parts.append(f"<tr><td>{e(s)}</td><td>{r}</td><td>{e(threshold_text(th))}</td><td>{_fmt(v)}</td>"
                             f"<td>{e(th.source)}</td><td>{res}</td></tr>")
            parts.append("</table>")
    parts.append("</body></html>")
    return "\n".join(parts)
