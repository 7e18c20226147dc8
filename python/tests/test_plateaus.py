"""The plateau metrics of Toro's tests (tube_metrics.plateau_metrics, in the riemann and
strong-shock metrics), on particle arrays built from the exact solution: no engine run.

Particles are placed as the exact solution at t would carry equal masses (each one a mass m
further along the exact density profile than the one before), so a plateau holds as many of them
as a converged run would put there."""

import math

import numpy as np
import pytest

from vesph import problems as P
from vesph.exact.riemann import RiemannProblem
from vesph.problems import toro, tube_metrics
from vesph.problems._lattice import fields_from_arrays

GAMMA = 1.4
QUANTITIES = ("rho", "v", "p")


def lagrangian_arrays(problem, t, n_fine=200_000):
    """Equal-mass particles (problem's mass) spaced by the exact density at t over |x| < 0.6,
    carrying the exact state."""
    m = float(problem.masses[0])
    xf = np.linspace(-0.6, 0.6, n_fine)
    rho = problem.exact(xf, t)["rho"]
    mass = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(xf))])
    x = np.interp((np.arange(int(mass[-1] / m)) + 0.5) * m, mass, xf)
    e = problem.exact(x, t)
    return fields_from_arrays(x[:, None], e["rho"], e["v"][:, None], e["p"], GAMMA, np.full(len(x), m))


def setup(test, resolution=400):
    p = P.make("riemann", 1, resolution, GAMMA, test=test)
    t = toro.TESTS[test].t_end
    return p, t, lagrangian_arrays(p, t)


@pytest.mark.parametrize("test", [1, 3, 4, 5])
def test_the_exact_solution_has_no_plateau_error(test):
    p, t, a = setup(test)
    m = P.metrics("riemann", a, t, p)
    star = RiemannProblem(toro.TESTS[test].left, toro.TESTS[test].right, GAMMA).star
    for region, rho in (("star_left", star.rho_left), ("star_right", star.rho_right)):
        assert m[f"plateau_particles_{region}"] >= 10
        assert m[f"plateau_rho_{region}"] == pytest.approx(rho, rel=1e-12)
        assert m[f"plateau_v_{region}"] == pytest.approx(star.v, rel=1e-12, abs=1e-12)
        assert m[f"plateau_p_{region}"] == pytest.approx(star.p, rel=1e-12)
        for q in QUANTITIES:
            assert abs(m[f"plateau_{q}_error_{region}"]) < 1e-12
    assert m["plateau_max_error"] < 1e-12
    assert m["plateau_particles"] == min(m["plateau_particles_star_left"], m["plateau_particles_star_right"])


def test_the_issues_regions_and_exact_states():
    """Issue 13's table: test 3's shell about 0.245 < x < 0.275 (5.999 / 19.60 / 460.9), test 4's
    plateau right of the contact inside 0.31 < x < 0.41 (31.04 / 8.690 / 1692), test 1's right star
    region inside 0.30 < x < 0.40 (0.3397 / 1.361 / 0.4663); tube coordinates, interface at 0."""
    for test, (lo, hi), (rho, v, pres) in ((3, (0.244, 0.276), (5.999, 19.60, 460.9)),
                                            (4, (0.31, 0.41), (31.04, 8.690, 1692)),
                                            (1, (0.30, 0.40), (0.3397, 1.361, 0.4663))):
        p = P.make("riemann", 1, 400, GAMMA, test=test)
        shell = {pl.name: pl for pl in tube_metrics.plateaus(p, toro.TESTS[test].t_end, p.masses)}["star_right"]
        a, b = shell.inner
        assert lo < a < b < hi, (test, a, b)
        assert shell.margin == pytest.approx(0.2 * (shell.hi - shell.lo))   # 20% beats 4 spacings at 400
        assert (shell.rho, shell.v, shell.p) == pytest.approx((rho, v, pres), rel=1e-3)


@pytest.mark.parametrize("test", [1, 3, 4])
@pytest.mark.parametrize("region", ["star_left", "star_right"])
def test_a_perturbed_plateau_reads_the_perturbation(test, region):
    """rho and P scaled by 1 + 0.004 and 1 - 0.007, v shifted by 0.003 max(|v*|, c*), over the
    region (its full extent, margins included): the errors are those numbers, the other region's
    stay 0, and plateau_max_error is the largest."""
    p, t, a = setup(test)
    pl = {q.name: q for q in tube_metrics.plateaus(p, t, a["masses"])}[region]
    x = a["positions"][:, 0]
    sel = (x > pl.lo) & (x < pl.hi)
    a["densities"][sel] *= 1.004
    a["pressures"][sel] *= 0.993
    a["velocities"][sel, 0] += 0.003 * max(abs(pl.v), pl.c)
    m = P.metrics("riemann", a, t, p)
    assert m[f"plateau_rho_error_{region}"] == pytest.approx(0.004, rel=1e-9)
    assert m[f"plateau_p_error_{region}"] == pytest.approx(-0.007, rel=1e-9)
    assert m[f"plateau_v_error_{region}"] == pytest.approx(0.003, rel=1e-6)
    other = "star_left" if region == "star_right" else "star_right"
    for q in QUANTITIES:
        assert abs(m[f"plateau_{q}_error_{other}"]) < 1e-12
    assert m["plateau_max_error"] == pytest.approx(0.007, rel=1e-9)


def test_the_velocity_error_of_a_contact_at_rest_is_relative_to_the_sound_speed():
    """Test 5's contact moves at v* = 1.4e-6: its velocity error is (mean - v*) / c*."""
    p, t, a = setup(5)
    pl = {q.name: q for q in tube_metrics.plateaus(p, t, a["masses"])}["star_left"]
    assert abs(pl.v) < 1e-5 and pl.c == pytest.approx(math.sqrt(GAMMA * pl.p / pl.rho))
    x = a["positions"][:, 0]
    a["velocities"][(x > pl.lo) & (x < pl.hi), 0] += 0.05
    m = P.metrics("riemann", a, t, p)
    assert m["plateau_v_error_star_left"] == pytest.approx(0.05 / pl.c, rel=1e-9)
    assert m["plateau_max_error"] == pytest.approx(0.05 / pl.c, rel=1e-9)


def test_the_margin_is_four_spacings_where_that_is_wider_and_a_thin_plateau_is_nan():
    """At 20 particles per unit length test 3's shell (0.047 wide, density 6) loses 4 spacings of
    its density, 4 / (20 x 6) = 0.033, on each side: nothing is left, so its values are NaN, and so
    is plateau_max_error; test 2's near-vacuum star regions hold no particle at the default resolution."""
    p = P.make("riemann", 1, 20, GAMMA, test=3)
    t = toro.TESTS[3].t_end
    shell = {q.name: q for q in tube_metrics.plateaus(p, t, p.masses)}["star_right"]
    assert shell.margin == pytest.approx(4 * float(p.masses[0]) / shell.rho)
    m = P.metrics("riemann", lagrangian_arrays(p, t), t, p)
    assert m["plateau_particles_star_right"] < tube_metrics.PLATEAU_MIN_PARTICLES
    assert all(math.isnan(m[f"plateau_{q}_error_star_right"]) for q in QUANTITIES)
    assert math.isnan(m["plateau_max_error"])
    p2, t2, a2 = setup(2)
    m2 = P.metrics("riemann", a2, t2, p2)
    assert m2["plateau_particles"] < tube_metrics.PLATEAU_MIN_PARTICLES and math.isnan(m2["plateau_max_error"])


def test_no_plateau_at_t_0_and_the_2d_tube_is_measured_along_x():
    p = P.make("riemann", 1, 400, GAMMA, test=1)
    assert tube_metrics.plateaus(p, 0.0, p.masses) == []
    m0 = tube_metrics.plateau_metrics(lagrangian_arrays(p, 0.01), 0.0, p)
    assert m0["plateau_particles"] == 0 and math.isnan(m0["plateau_max_error"])
    p2 = P.make("riemann", 2, 64, GAMMA, test=4)
    t = toro.TESTS[4].t_end
    e = p2.exact(p2.positions[:, 0], t)
    v = np.zeros_like(p2.positions)
    v[:, 0] = e["v"]
    m = P.metrics("riemann", fields_from_arrays(p2.positions, e["rho"], v, e["p"], GAMMA, p2.masses), t, p2)
    assert m["plateau_particles"] >= 3 and m["plateau_max_error"] < 1e-12


def test_strong_shock_has_the_plateaus_of_test_3():
    p = P.make("strong-shock", 1, 400, GAMMA)
    a = lagrangian_arrays(p, 0.012)
    m = P.metrics("strong-shock", a, 0.012, p)
    ref = P.metrics("riemann", a, 0.012, P.make("riemann", 1, 400, GAMMA, test=3))
    assert m["plateau_max_error"] < 1e-12
    assert {k: v for k, v in m.items() if k.startswith("plateau")} == \
        {k: v for k, v in ref.items() if k.startswith("plateau")}
