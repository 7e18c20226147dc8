"""The built-in problem riemann: Toro's five Riemann problems (problem.test = 1 .. 5).

Toro (2009), Riemann Solvers and Numerical Methods for Fluid Dynamics, 3rd ed.: the five tests of
section 6.4 (states, x0, output time) and the star-region values of chapter 4's table (Sod and
test 3 also in /work/shared/docs/references.md). The one vesph-measured number here, in the short
runs, is labelled as such.
"""

import math
import warnings

import numpy as np
import pytest

from vesph import problems as P
from vesph.exact.riemann import RiemannProblem
from vesph.params import ParameterError, for_target, load_params
from vesph.problems import shocktube, toro, tube_metrics
from vesph.problems._lattice import fields_from_arrays

GAMMA = 1.4

#: Toro (2009) section 6.4: test -> ((rho, v, P) left, (rho, v, P) right, x0, output time), written
#: out again here from the book rather than read from vesph.problems.toro
TORO = {
    1: ((1.0, 0.75, 1.0), (0.125, 0.0, 0.1), 0.3, 0.2),
    2: ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), 0.5, 0.15),
    3: ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), 0.5, 0.012),
    4: ((5.99924, 19.5975, 460.894), (5.99242, -6.19633, 46.0950), 0.4, 0.035),
    5: ((1.0, -19.59745, 1000.0), (1.0, -19.59745, 0.01), 0.8, 0.012),
}

TESTS = sorted(TORO)


def rel(a, b):
    return abs(a - b) / abs(b)


def star(test):
    return RiemannProblem(toro.TESTS[test].left, toro.TESTS[test].right, GAMMA).star


# ---- the table ---------------------------------------------------------------------------------

@pytest.mark.parametrize("test", TESTS)
def test_states_x0_and_end_time_are_toros(test):
    left, right, x0, t_end = TORO[test]
    t = toro.TESTS[test]
    assert (t.left.rho, t.left.v, t.left.p) == left
    assert (t.right.rho, t.right.v, t.right.p) == right
    assert (t.x0, t.t_end) == (x0, t_end)
    assert set(toro.TESTS) == set(TORO)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("test", TESTS)
def test_particles_carry_the_two_states(test, dim):
    """Equal masses; the number density times the mass is each side's density, and v and u are its
    velocity and P / ((gamma - 1) rho)."""
    (rl, vl, pl), (rr, vr, pr), _, _ = TORO[test]
    p = P.make("riemann", dim, {1: 40, 2: 16, 3: 8}[dim], GAMMA, test=test)
    x = p.positions[:, 0]
    assert np.all(p.masses == p.masses[0])
    assert np.all(p.positions >= p.box_lo) and np.all(p.positions < p.box_hi)
    cross = float(np.prod(p.box_hi[1:] - p.box_lo[1:]))        # 1 in 1-D
    for side, length, (rho, v, pres) in ((x < 0, -p.box_lo[0], (rl, vl, pl)), (x >= 0, p.box_hi[0], (rr, vr, pr))):
        assert p.masses[side].sum() / (length * cross) == pytest.approx(rho, rel=1e-12)
        assert np.all(p.velocities[side, 0] == v)
        if dim > 1:
            assert np.all(p.velocities[side, 1:] == 0.0)
        np.testing.assert_allclose(p.internal_energies[side], pres / ((GAMMA - 1.0) * rho), rtol=1e-14)
    assert p.info["test"] == test and p.info["x0"] == TORO[test][2]


@pytest.mark.parametrize("test", [0, 6, "3"])
def test_a_test_toro_has_not_is_refused(test):
    with pytest.raises(ValueError, match="problem.test for riemann must be one of 1, 2, 3, 4, 5"):
        P.make("riemann", 1, 40, GAMMA, test=test)


# ---- the exact solver's star states against Toro's ----------------------------------------------

def test_star_states_of_tests_3_4_and_5_match_toros_table():
    # test 3: Toro's chapter 4 table (references.md: p* = 460.894, u* = 19.5975, rho*L = 0.57506, rho*R = 5.99924)
    s = star(3)
    assert rel(s.p, 460.894) < 1e-4 and rel(s.v, 19.5975) < 1e-4
    assert rel(s.rho_left, 0.57506) < 1e-4 and rel(s.rho_right, 5.99924) < 1e-4
    # test 4 is chapter 4's test 5 (p* = 1691.64, u* = 8.68975, rho*L = 14.2823, rho*R = 31.0426)
    s = star(4)
    assert (s.left_wave, s.right_wave) == ("shock", "shock")
    assert rel(s.p, 1691.64) < 1e-4 and rel(s.v, 8.68975) < 1e-4
    assert rel(s.rho_left, 14.2823) < 1e-4 and rel(s.rho_right, 31.0426) < 1e-4
    # test 5 is test 3 seen from a frame moving at -19.59745: the same p* and densities, and u* less
    # 19.59745 (Toro's u* of test 3 to his 6 digits: the contact is at rest to 1e-4 of the flow speed)
    s = star(5)
    assert rel(s.p, 460.894) < 1e-4 and rel(s.v + 19.59745, 19.5975) < 1e-4
    assert rel(s.rho_left, 0.57506) < 1e-4 and rel(s.rho_right, 5.99924) < 1e-4


def test_star_state_of_test_2_matches_toros_three_digits():
    # Toro gives p* = 0.00189 (three digits: 1e-4 relative is beyond the table) and u* = 0, rho* = 0.02185
    s = star(2)
    assert (s.left_wave, s.right_wave) == ("rarefaction", "rarefaction")
    assert abs(s.p - 0.00189) < 5e-6 and abs(s.v) < 1e-12
    assert abs(s.rho_left - 0.02185) < 5e-6 and s.rho_left == pytest.approx(s.rho_right, rel=1e-12)


def _toro_pressure_function(p, s, g):
    """f_K(p) of Toro (4.6)-(4.8), written out again, independent of vesph.exact.riemann."""
    a = math.sqrt(g * s[2] / s[0])
    if p > s[2]:
        A, B = 2.0 / ((g + 1.0) * s[0]), (g - 1.0) / (g + 1.0) * s[2]
        return (p - s[2]) * math.sqrt(A / (p + B))
    return 2.0 * a / (g - 1.0) * ((p / s[2]) ** ((g - 1.0) / (2.0 * g)) - 1.0)


def test_star_state_of_test_1_is_the_root_of_toros_pressure_equation():
    # Toro's tables give no star values for the modified Sod test (test 1): bisect his (4.5),
    # f_L(p) + f_R(p) + u_R - u_L = 0, which is monotone in p, and take u* from (4.9)
    left, right, _, _ = TORO[1]
    fl = lambda p: _toro_pressure_function(p, left, GAMMA)
    fr = lambda p: _toro_pressure_function(p, right, GAMMA)
    f = lambda p: fl(p) + fr(p) + right[1] - left[1]
    lo, hi = 1e-6, 10.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    u = 0.5 * (left[1] + right[1]) + 0.5 * (fr(p) - fl(p))
    s = star(1)
    assert rel(s.p, p) < 1e-10 and rel(s.v, u) < 1e-10
    assert (s.left_wave, s.right_wave) == ("rarefaction", "shock")
    # a sonic rarefaction: its head moves left, its tail right
    assert s.left_speeds[0] < 0.0 < s.left_speeds[1]


# ---- the periodic seam ---------------------------------------------------------------------------

def _wrap_time(problem):
    """When a central wave that leaves through one end of the tube comes back into |x| < window."""
    rp = problem.info["riemann"]
    slow, fast = rp.wave_speeds()
    lo, hi, w = float(problem.box_lo[0]), float(problem.box_hi[0]), problem.window
    t = math.inf
    if slow < 0:
        t = min(t, (-lo + hi - w) / -slow)
    if fast > 0:
        t = min(t, (hi - lo - w) / fast)
    return t


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("test", TESTS)
def test_no_wave_from_the_seam_reaches_the_window_before_t_end(test, dim):
    t_end = TORO[test][3]
    for resolution in (0, 37):      # the default, and one whose spacings tile nothing exactly
        p = P.make("riemann", dim, resolution, GAMMA, test=test)
        assert tube_metrics.seam_time(p) > t_end
        assert tube_metrics.seam_time(p) >= toro.MARGIN * t_end        # the margin the lengths are chosen with
        assert _wrap_time(p) >= toro.MARGIN * t_end
        assert tube_metrics.seam_warning(p, t_end) is None


def test_the_default_tube_is_too_short_for_tests_4_and_5():
    # the note: in the -1 < x < 1 tube of sod and strong-shock the seam's waves enter
    # |x| < 0.5 before t_end for tests 4 and 5 (and, by 11 %, not for test 3)
    for test in TESTS:
        t = toro.TESTS[test]
        short = shocktube.riemann_tube("riemann", t.left, t.right, GAMMA, 1, 400)
        assert (tube_metrics.seam_time(short) < t.t_end) == (test in (4, 5))
    assert [toro.half_length(t) for t in TESTS] == [1.0, 1.0, 1.25, 2.0, 1.25]


@pytest.mark.parametrize("test,resolution", [(1, 50), (1, 400), (4, 400), (4, 37)])
def test_the_lattices_meet_whole_at_the_seam(test, resolution):
    # as at the interface x = 0: half a spacing of each side's lattice either side of the seam
    p = P.make("riemann", 1, resolution, GAMMA, test=test)
    x = np.sort(p.positions[:, 0])
    length = p.box_hi[0] - p.box_lo[0]
    right, left = np.diff(x[x >= 0]), np.diff(x[x < 0])
    assert np.ptp(right) < 1e-12 and np.ptp(left) < 1e-12
    seam_gap = x[0] + length - x[-1]
    assert seam_gap == pytest.approx(0.5 * (left[0] + right[0]), rel=1e-9)
    centre_gap = x[x >= 0][0] - x[x < 0][-1]
    assert seam_gap == pytest.approx(centre_gap, rel=1e-9)


# ---- the parameters ------------------------------------------------------------------------------

def test_problem_test_selects_the_test_and_its_end_time():
    assert for_target(problem="riemann")["problem.test"] == 1
    assert for_target(problem="riemann")["time.end"] == 0.2
    for test in TESTS:
        params = for_target(problem="riemann", overrides=[f"problem.test={test}"])
        assert params["problem.test"] == test and params["time.end"] == TORO[test][3]
    # an explicit end time wins over the test's
    assert for_target(problem="riemann", overrides=["problem.test=4", "time.end=0.01"])["time.end"] == 0.01


def test_a_parameter_file_selects_the_test_too(tmp_path):
    path = tmp_path / "t.yml"
    path.write_text("problem:\n  name: riemann\n  test: 5\n")
    params = for_target(path=path)
    assert params["problem.test"] == 5 and params["time.end"] == 0.012
    path.write_text("problem:\n  name: riemann\n  test: 5\ntime:\n  end: 0.003\n")
    assert for_target(path=path)["time.end"] == 0.003


@pytest.mark.parametrize("value", ["0", "6", "1.5", "two"])
def test_a_bad_problem_test_is_a_parameter_error(value):
    with pytest.raises(ParameterError, match="problem.test"):
        for_target(problem="riemann", overrides=[f"problem.test={value}"])


@pytest.mark.parametrize("name", ["sod", "strong-shock", "sedov"])
def test_other_problems_ignore_problem_test(name):
    plain = for_target(problem=name)
    other = for_target(problem=name, overrides=["problem.test=4"])
    drop = lambda p: {k: v for k, v in p.as_flat_dict().items() if k != "problem.test"}
    assert drop(other) == drop(plain) and other["problem.test"] == 4
    from vesph.run import build_problem

    a, b = build_problem(plain), build_problem(other)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.internal_energies, b.internal_energies)


def test_run_builds_the_test_the_parameters_name():
    from vesph.run import build_problem

    p = build_problem(load_params(overrides=["problem.name=riemann", "problem.test=4", "problem.resolution=40"]))
    assert p.info["test"] == 4 and p.box_hi[0] > 2.0


# ---- metrics -------------------------------------------------------------------------------------

@pytest.mark.parametrize("test", TESTS)
def test_metrics_are_zero_on_the_exact_solution(test):
    p = P.make("riemann", 1, 400, GAMMA, test=test)
    t = TORO[test][3]
    x = p.positions[:, 0]
    e = p.exact(x, t)
    a = fields_from_arrays(p.positions, e["rho"], e["v"][:, None], e["p"], GAMMA, p.masses)
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # no seam warning at t_end
        m = P.metrics("riemann", a, t, p)
    assert m["l1_rho"] == m["l1_v"] == m["l1_p"] == 0.0
    if test == 2:
        assert "shock_position" not in m          # two rarefactions: no right shock to place
    else:
        assert abs(m["shock_position_error"]) < np.diff(np.sort(x)).max()


# ---- short runs ----------------------------------------------------------------------------------

#: the short runs' resolution: 200 left-state particles per unit length (225 particles in all)
SHORT = 200


@pytest.mark.parametrize("scheme", ["ssph", "disph"])
def test_test_1_runs_to_t_end_with_finite_and_bounded_l1(tmp_path, scheme):
    pytest.importorskip("vesph._engine")
    from vesph.run import run

    params = for_target(problem="riemann", overrides=[
        "problem.test=1", f"problem.resolution={SHORT}", f"scheme.name={scheme}", "output.plot=false",
        "output.snapshots=1", "run.threads=1"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # no seam warning: the exact reference holds at t_end
        r = run(params, out_dir=tmp_path, quiet=True)
    assert r.time == pytest.approx(0.2)
    assert all(math.isfinite(v) for v in r.l1.values())
    # Bound 1: below the error of not moving at all, the initial step against the exact solution at t_end
    p = r.problem
    x0 = p.positions[:, 0]
    inside = np.abs(x0) < p.window
    still = float(np.mean(np.abs(p.exact(x0, 0.0)["rho"][inside] - p.exact(x0, 0.2)["rho"][inside])))
    assert r.l1["rho"] < still
    # Bound 2: vesph validate's Sod threshold, L1(rho) < 0.01 at 400 particles per unit length (test 1
    # has Sod's densities, with a stronger shock), scaled by 400 / SHORT for the first-order
    # convergence of the L1 error of a smeared discontinuity. Measured by vesph when the problem was
    # added (a regression guard's number, not physics, and not asserted): 0.00855 (ssph) and
    # 0.00851 (disph)
    assert r.l1["rho"] < 0.01 * 400 / SHORT
