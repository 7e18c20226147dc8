"""Individual time steps in power-of-two bins, with and without the Saitoh &
Makino (2009) limiter: energy on the 3-D Sedov blast, accuracy on Sod, work
saved, restarts, and the settings' errors."""

import numpy as np
import pytest

from vesph import Simulation
from vesph.problems import sedov
from vesph.problems.tube_metrics import tube_l1


def sedov_run(**kw):
    # without conduction: its exchange between particles on different steps is not synchronised,
    # and with the default conduction (alpha_u = 8, k = 2) the limited run loses 4.2e-3 of its
    # energy here (4.0e-4 without; global steps 1.6e-4 with it). That is a defect of conduction
    # with individual steps, reported as failing in docs/formulations.md section 5; these tests are
    # about the bins and the limiter.
    kw.setdefault("conduction_alpha", 0.0)
    sim = Simulation.from_problem("sedov", dim=3, resolution=16, scheme="ssph", threads=2, **kw)
    e0 = sim.totals["energy"]
    sim.run(until=0.1)
    m = sedov.metrics(dict(sim.particles), sim.time, sim.problem)
    return sim, (sim.totals["energy"] - e0) / e0, m


@pytest.fixture(scope="module")
def sedov_runs():
    return {name: sedov_run(**kw) for name, kw in {
        "global": {},
        "limited": {"individual_steps": True},
        "unlimited": {"individual_steps": True, "time_limiter": False},
    }.items()}


def test_sedov_energy_is_conserved_with_individual_steps_and_the_limiter(sedov_runs):
    sim, de, m = sedov_runs["limited"]
    assert sim.time == 0.1
    assert abs(de) < 2e-3, de
    t = sim.engine.timings()
    assert t["wakeups"] > 0  # the limiter did wake particles ahead of the shock
    # the blast has the global run's shock radius
    assert abs(m["shock_radius_error"] - sedov_runs["global"][2]["shock_radius_error"]) < 0.01, m


def test_without_the_limiter_energy_is_not_conserved(sedov_runs):
    _, de_limited, _ = sedov_runs["limited"]
    _, de, m = sedov_runs["unlimited"]
    # sleeping particles meet the shock unprepared: energy is off by far more than with the limiter
    assert abs(de) > 0.05 and abs(de) > 20 * abs(de_limited), (de, de_limited)


def test_individual_steps_update_fewer_particles_than_a_global_step(sedov_runs):
    glob = sedov_runs["global"][0].engine.timings()
    ind = sedov_runs["limited"][0].engine.timings()
    assert glob["particle_updates"] == glob["substeps"] * 4096
    assert ind["particle_updates"] < 0.5 * glob["particle_updates"], (ind, glob)
    # momentum stays zero to round-off: the blast is symmetric and each pair force is antisymmetric
    assert np.abs(sedov_runs["limited"][0].totals["momentum"]).max() < 1e-12


@pytest.mark.parametrize("scheme", ["ssph", "disph"])
def test_sod_with_individual_steps_meets_the_global_thresholds(scheme):
    sim = Simulation.from_problem("sod", dim=1, scheme=scheme, individual_steps=True)
    e0 = sim.totals["energy"]
    sim.run(until=0.2)
    l1 = tube_l1(dict(sim.particles), sim.time, sim.problem)
    assert l1["l1_rho"] < 0.01 and l1["l1_v"] < 0.02 and l1["l1_p"] < 0.01, l1
    assert abs(sim.totals["energy"] / e0 - 1) < 1e-3
    t = sim.engine.timings()
    # the right state's particles are 8x wider apart: they take longer steps
    assert t["particle_updates"] < 0.8 * t["substeps"] * len(sim)


def test_individual_steps_resume_bit_for_bit():
    def make():
        return Simulation.from_problem("sedov", dim=2, resolution=24, scheme="disph", individual_steps=True,
                                       dt_max=0.004)
    a = make()
    for _ in range(3):
        a.step()
    b = make()
    b.engine.load_state(a.engine.state())
    for sim in (a, b):
        for _ in range(3):
            sim.step()
    pa, pb = a.particles, b.particles
    assert a.time == b.time and a.next_dt == b.next_dt
    for k in ("positions", "velocities", "internal_energies", "smoothing_lengths"):
        assert np.array_equal(pa[k], pb[k]), k


def test_a_fixed_step_and_individual_steps_exclude_each_other():
    from vesph._engine import Engine

    x = np.linspace(0, 1, 20, endpoint=False)[:, None]
    with pytest.raises(ValueError, match="fixed time step and individual time steps"):
        Engine(1, x, np.zeros_like(x), np.ones(20), np.ones(20), [0.0], [1.0], [True],
               settings={"engine.fixed_dt": 1e-3, "time.individual_steps": True})
