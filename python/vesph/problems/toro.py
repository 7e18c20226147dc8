"""Toro's five Riemann problems ("riemann"; problem.test = 1 .. 5) against the exact solution.

The five tests of Toro (2009), *Riemann Solvers and Numerical Methods for Fluid Dynamics*, 3rd ed.,
with the diaphragm position x0 and output time each has there (section 6.4, reused by the later
chapters), for gamma = 1.4:

====  ==========================  ==========================  ====  =====  ===============================
test  left (rho, v, P)            right (rho, v, P)           x0    t_end  waves
====  ==========================  ==========================  ====  =====  ===============================
1     1, 0.75, 1                  0.125, 0, 0.1               0.3   0.2    sonic rarefaction, contact, shock
2     1, -2, 0.4                  1, 2, 0.4                   0.5   0.15   two rarefactions ("123")
3     1, 0, 1000                  1, 0, 0.01                  0.5   0.012  rarefaction, contact, strong shock
4     5.99924, 19.5975, 460.894   5.99242, -6.19633, 46.0950  0.4   0.035  two colliding shocks
5     1, -19.59745, 1000          1, -19.59745, 0.01          0.8   0.012  test 3 moving at -19.59745
====  ==========================  ==========================  ====  =====  ===============================

Test 3 is the "strong-shock" problem's data. Test 4's left state is test 3's shocked gas (its star
state right of the contact) and its right state the shocked gas of the blast wave the other way,
(1, 0, 0.01 | 1, 0, 100), left of its contact: the collision of the two shocks. Test 5's contact
is at rest (u* = 1.4e-6). Chapter 4 (section 4.3.3) tests the exact solver on an earlier set,
which starts with Sod's problem and has this test 4 as its fifth; its table of star states is the
one the tests check the solver against.

Toro's x0 keeps every wave inside his domain 0 < x < 1. Here the interface is at x = 0, as in the
other tubes, and the L1 errors are over |x| < 0.5; info["x0"] holds x0, so x + x0 is Toro's x. At
t_end every wave lies in the window except test 5's rarefaction head (x = -0.68; the window holds
the fan's tail half).

The tube is periodic, so its ends are a second interface whose waves (the mirrored problem's) run
inwards. Its half-length is the shortest multiple of 1/4, at least 1, at which neither those nor
the central waves that leave through the ends reach the window before MARGIN t_end (`half_length`,
from the exact wave speeds): at gamma = 1.4 that is 1 for tests 1 and 2, 1.25 for tests 3 and 5
and 2 for test 4. Equal-mass particles, the density ratio by the lattice spacing, as for Sod
(shocktube.long_tube); 1-D by default, 2-D and 3-D as the other tubes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..exact.riemann import RiemannProblem, State
from . import tube_metrics
from .base import Problem
from .shocktube import long_tube


@dataclass(frozen=True)
class ToroTest:
    """One of Toro's tests: its two states, diaphragm position x0 in 0 < x < 1 and output time."""

    left: State
    right: State
    x0: float
    t_end: float
    about: str


#: Toro (2009) section 6.4, gamma = 1.4
TESTS = {
    1: ToroTest(State(1.0, 0.75, 1.0), State(0.125, 0.0, 0.1), 0.3, 0.2,
                "modified Sod: left sonic rarefaction, contact, right shock"),
    2: ToroTest(State(1.0, -2.0, 0.4), State(1.0, 2.0, 0.4), 0.5, 0.15,
                "the 123 problem: two strong rarefactions, near-vacuum star region"),
    3: ToroTest(State(1.0, 0.0, 1000.0), State(1.0, 0.0, 0.01), 0.5, 0.012,
                "left half of the blast-wave problem: a strong right shock"),
    4: ToroTest(State(5.99924, 19.5975, 460.894), State(5.99242, -6.19633, 46.0950), 0.4, 0.035,
                "collision of two strong shocks"),
    5: ToroTest(State(1.0, -19.59745, 1000.0), State(1.0, -19.59745, 0.01), 0.8, 0.012,
                "test 3 moving at -19.59745: a stationary contact"),
}

GAMMA = 1.4
#: the window the L1 errors are over, |x| < WINDOW (as for the other tubes)
WINDOW = 0.5
#: no wave from the tube's ends reaches the window before MARGIN t_end
MARGIN = 1.25
#: the half-lengths are multiples of this, and at least 1 (the other tubes' length)
LENGTH_STEP = 0.25

DEFAULTS = {"hydro.gamma": GAMMA, "time.end": TESTS[1].t_end, "problem.resolution": 0}


def toro_test(test) -> ToroTest:
    """TESTS[test], or a ValueError naming the tests there are."""
    if test not in TESTS:
        raise ValueError(f"problem.test for riemann must be one of {', '.join(map(str, TESTS))} "
                         f"(Toro's tests), got {test!r}")
    return TESTS[test]


def defaults_for(keys: dict) -> dict:
    """The defaults that follow from problem.test: the test's end time."""
    return {"time.end": toro_test(keys.get("test", 1)).t_end}


def _fastest(slow: float, fast: float) -> float:
    """The larger of the speeds towards -x (-slow) and towards +x (fast), at least 0."""
    return max(0.0, -slow, fast)


def half_length(test: int, gamma: float = GAMMA) -> float:
    """The half-length of test `test`'s tube: the shortest multiple of LENGTH_STEP, at least 1, with
    which no wave from the ends reaches |x| < WINDOW before MARGIN t_end.

    Two kinds of wave could: the seam's own (the mirrored problem at x = ±L, whose waves run the
    distance L - WINDOW), and the central interface's, which leave through one end and come back
    through the other (the distance 2 L - WINDOW)."""
    t = toro_test(test)
    reach = MARGIN * t.t_end
    seam_speed = _fastest(*tube_metrics.seam_speeds(t.left, t.right, gamma))
    central_speed = _fastest(*RiemannProblem(t.left, t.right, gamma).wave_speeds())
    need = max(1.0, WINDOW + reach * seam_speed, 0.5 * (WINDOW + reach * central_speed))
    return LENGTH_STEP * math.ceil(need / LENGTH_STEP - 1e-9)


def make(dim: int = 1, resolution: int = 0, gamma: float = GAMMA, test: int = 1) -> Problem:
    """Toro's test `test` (1 .. 5) in a periodic tube of half-length `half_length(test, gamma)`."""
    t = toro_test(test)
    if dim not in (1, 2, 3):
        raise ValueError(f"riemann runs in 1, 2 or 3 dimensions (problem.dim), got {dim}")
    return long_tube("riemann", t.left, t.right, gamma, dim, resolution, half_length(test, gamma),
                     info={"test": test, "x0": t.x0, "t_end": t.t_end})


def metrics(arrays: dict, time: float, problem: Problem) -> dict:
    """L1 errors of rho, v_x and P over |x| < 0.5; where the right wave is a shock (every test but 2),
    also its position against the exact one, as for strong-shock (tube_metrics.strong_shock_metrics);
    and for every test the plateaus (tube_metrics.plateau_metrics): the mean rho, v and P of the star
    regions left and right of the contact (for tests 3 and 5 star_right is the shell between the
    contact and the shock), each shrunk on both sides by max(20% of its width, 4 particle spacings
    at its exact density), with their errors against the exact star state and plateau_max_error,
    the largest of them. Test 2's near-vacuum star regions hold fewer than 3 particles at the
    default resolution, so its plateau values are NaN."""
    if problem.info["riemann"].star.right_wave == "shock":
        return tube_metrics.strong_shock_metrics(arrays, time, problem)
    out = tube_metrics.tube_l1(arrays, time, problem)
    out.update(tube_metrics.plateau_metrics(arrays, time, problem))
    return out
