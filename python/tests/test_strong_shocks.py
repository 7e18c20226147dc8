"""Issue 13: the notes' schemes complete the strong-shock problems that motivate them.

Small versions of the blasts (the thresholds of the full resolutions are `vesph validate`'s): every
run must complete, pa's Newton solve must take few steps (the issue asks a median of at most 10
per step), and the volume scheme's bounded solve must keep every volume positive.
"""

import numpy as np
import pytest

import vesph


def run(problem, scheme, resolution, end, **sets):
    name, _, alpha = scheme.partition(":")
    extra = {"scheme.alpha": float(alpha)} if alpha else {}
    sim = vesph.Simulation.from_problem(problem, dim=2, resolution=resolution, scheme=name, threads=1,
                                        **extra, **sets)
    e0 = sim.totals["energy"]
    sim.run(until=end)
    return sim, sim.totals["energy"] / e0 - 1.0


@pytest.mark.parametrize("scheme", ["pa:0.1", "pa:0.25", "pa:0.5", "volume"])
def test_the_sedov_blast_completes_with_positive_volumes_and_few_solver_steps(scheme):
    # before issue 13: pa failed at step 61 / 2 (alpha 0.1 / 0.25), volume at step 39 with V < 0
    sim, drift = run("sedov", scheme, 32, 0.05)
    assert sim.time == pytest.approx(0.05)
    assert np.all(sim.particles.volumes > 0)
    its = np.asarray(sim.log["solver_iterations"])
    if scheme.startswith("pa"):
        assert np.median(its) <= 10, f"median Newton steps {np.median(its)}"
    # issue 13's energy threshold, 1e-3 (measured 0.5e-4 to 1.4e-4 here). Before the time step
    # limited heating as well as cooling (dt <= U / (2 |dU/dt|)), pa lost 1e-3 in its first steps
    assert abs(drift) < 1e-3


@pytest.mark.parametrize("scheme", ["pa:0.1", "volume"])
def test_noh_completes_and_its_post_shock_state_is_near_the_exact_one(scheme):
    # before issue 13: pa failed at step 1 / 12 (alpha 0.1 / 0.25)
    sim, _ = run("noh", scheme, 30, 0.6)
    m = vesph.problems.metrics("noh", sim.engine.arrays(), sim.time, sim.problem)
    its = np.asarray(sim.log["solver_iterations"])
    if scheme.startswith("pa"):
        assert np.median(its) <= 10
    # Noh (1987): rho = 16, P = 16/3 behind the shock. At 30 particles per unit length this is a
    # regression guard (measured rho -12% / -15%, P -7% / -7% for pa / volume); the issue's 10% is
    # validate's, at 50. disph misses it without conduction (next test)
    assert abs(m["post_shock_density_error"]) < 0.2 and abs(m["post_shock_pressure_error"]) < 0.12


def test_conduction_brings_the_noh_pressure_of_disph_within_ten_percent():
    # DISPH's pressure behind the Noh shock is 15% low without conduction. With the default
    # conduction (alpha_u = 8, k = 2) it is within the issue's 10% of Noh's exact 16/3 at the
    # issue's resolution, 50 (measured -8.2%), and at 30 it is closer than without conduction
    # (measured -15.4% off, -10.5% on)
    errors = {}
    for name, resolution, sets in (("off", 30, {"conduction_alpha": 0.0}), ("default", 30, {}),
                                   ("default at 50", 50, {})):
        sim, _ = run("noh", "disph", resolution, 0.6, **sets)
        m = vesph.problems.metrics("noh", sim.engine.arrays(), sim.time, sim.problem)
        errors[name] = m["post_shock_pressure_error"]
    assert abs(errors["default at 50"]) < 0.1, errors
    assert abs(errors["default"]) < abs(errors["off"]), errors


@pytest.mark.parametrize("scheme", ["ssph", "disph", "pa:0.1", "pa:0.2", "pa:0.25", "pa:0.5", "volume"])
def test_the_sedov_shell_in_2d_is_within_five_percent_of_the_self_similar_radius(scheme):
    # issue 13 item 3 at its own resolution, 48^2: Sedov's (1959) R_s = xi0 (E t^2 / rho0)^(1/4),
    # xi0 = 1.15379 for gamma = 5/3. Without conduction disph is +7.8% and pa -7.6% to -14.8%
    sim, drift = run("sedov", scheme, 48, 0.1)
    m = vesph.problems.metrics("sedov", sim.engine.arrays(), sim.time, sim.problem)
    assert abs(m["shell_shock_radius_error"]) < 0.05, m["shell_shock_radius_error"]
    assert abs(drift) < 1e-3


@pytest.mark.parametrize("scheme", ["ssph", "disph", "pa:0.1", "pa:0.25", "pa:0.5", "volume"])
def test_the_3d_blast_shocks_every_particle_it_has_passed(scheme):
    # Inside the shock every gas element has been shocked: Sedov's (1959) solution has u >= 2.4
    # everywhere inside 0.8 R_s at t = 0.1, against the background 1.5e-5. A particle left at the
    # background u is one the blast passed through. In pa and volume, h comes from the number
    # density, and a cold particle beside the hot gas has V = Z/y up to 1e4 times below m/n: with
    # rho = m/V in the viscosity and conduction it felt neither, and before they used the density of
    # h (formulations.md section 5) 152 of the 312 particles inside 0.8 R_s kept their initial u
    # (pa 0.5 at 16^3; pa 0.25: u/u_exact down to 2e-7). Measured now: 0.027 (volume) to 0.13
    # (pa 0.25). The threshold, 1/100 of the exact u, separates shocked from never-shocked by 4
    # orders of magnitude
    name, _, alpha = scheme.partition(":")
    extra = {"scheme.alpha": float(alpha)} if alpha else {}
    sim = vesph.Simulation.from_problem("sedov", dim=3, resolution=16, scheme=name, threads=1, **extra)
    sim.run(until=0.1)
    arrays = sim.engine.arrays()
    x = np.asarray(arrays["positions"])
    r = np.sqrt((x**2).sum(axis=1))
    m = vesph.problems.metrics("sedov", arrays, sim.time, sim.problem)
    inner = r < 0.8 * m["shock_radius_exact"]
    exact = sim.problem.reference(x[inner], sim.time)["u"]
    ratio = np.asarray(arrays["internal_energies"])[inner] / exact
    assert inner.sum() > 50 and ratio.min() > 1e-2, (int(inner.sum()), float(ratio.min()))

