"""Self-gravity and external potentials: the spheres' initial conditions against their profiles, the
conservation laws of self-gravitating runs, equilibria that must hold, bit-for-bit reproducibility
and restarts, and the refusals where gravity cannot run. The tree's force errors against direct
summation are tested in the engine (crates/vesph-core/src/gravity.rs)."""

import math

import h5py
import numpy as np
import pytest

from vesph import problems as P
from vesph.errors import InputError
from vesph.problems import selfgravity as sg
from vesph.simulation import Simulation

pytest.importorskip("vesph._engine")


def angular_momentum(p) -> np.ndarray:
    return (p.masses[:, None] * np.cross(p.positions, p.velocities)).sum(axis=0)


# ---- initial conditions ------------------------------------------------------------------------------

@pytest.mark.parametrize("name,radius_of", [
    ("evrard", np.sqrt),                                            # M(<r) = r^2
    ("polytrope", sg.polytrope_radius),
    ("plummer", lambda f: sg.plummer_radius(sg.PLUMMER_MASS_FRACTION * np.asarray(f))),
])
def test_the_spheres_follow_their_mass_profiles(name, radius_of):
    p = P.make(name, 3, 24, P.DEFAULTS[name].get("hydro.gamma", 5 / 3))
    n = len(p.masses)
    assert 0.9 * math.pi / 6 * 24**3 < n < 1.1 * math.pi / 6 * 24**3
    assert not p.periodic.any() and p.masses.sum() == pytest.approx(1.0, rel=1e-12)
    arrays = {"positions": p.positions, "masses": p.masses, "velocities": p.velocities}
    got = sg.lagrangian_radii(arrays, (0.1, 0.5, 0.9))
    # the mass inside each Lagrangian radius is the profile's, to the discreteness of N particles
    np.testing.assert_allclose(got, radius_of(np.array([0.1, 0.5, 0.9])), rtol=5.0 / n ** (1 / 3) / 10)


def test_the_polytrope_is_the_lane_emden_n1_solution():
    r = np.linspace(1e-4, 1.0 - 1e-4, 2001)
    rho = sg.polytrope_density(r)
    # hydrostatic equilibrium dP/dr = -G M(<r) rho / r^2 with P = K rho^2
    dpdr = np.gradient(sg.POLYTROPE_K * rho**2, r)
    np.testing.assert_allclose(dpdr[5:-5], (-sg.polytrope_mass_fraction(r) * rho / r**2)[5:-5], rtol=1e-4,
                               atol=1e-6)
    assert sg.polytrope_mass_fraction(1.0) == pytest.approx(1.0, rel=1e-15)
    for gamma in (2.0, 5 / 3):
        # the same pressure P = K rho^2 whatever gamma: u = P / ((gamma - 1) rho)
        p = P.make("polytrope", 3, 16, gamma)
        r = np.sqrt((p.positions**2).sum(axis=1))
        rho = sg.polytrope_density(r)
        np.testing.assert_allclose((gamma - 1) * rho * p.internal_energies, sg.POLYTROPE_K * rho**2, rtol=1e-12)
        np.testing.assert_allclose(p.reference(p.positions, 0.0)["u"], p.internal_energies, rtol=1e-12)


def test_the_plummer_velocities_are_in_virial_equilibrium():
    p = P.make("plummer", 3, 30, 5 / 3)
    # 2K = |W| = 3 pi / 32 for the whole sphere (a = G = M = 1); the particles hold 99% of its mass
    kinetic = 0.5 * (p.masses * (p.velocities**2).sum(axis=1)).sum()
    assert 2 * kinetic == pytest.approx(3 * math.pi / 32, rel=0.05)
    assert np.abs((p.masses[:, None] * p.velocities).sum(axis=0)).max() < 1e-15


# ---- conservation ------------------------------------------------------------------------------------

@pytest.mark.parametrize("scheme,individual", [("ssph", False), ("disph", False), ("disph", True)])
def test_the_evrard_collapse_conserves_energy_and_both_momenta(scheme, individual):
    # with individual steps the tree is walked for the active groups only, from every particle's drifted position
    sim = Simulation.from_problem("evrard", resolution=12, **{"scheme.name": scheme, "time.end": 0.5,
                                                              "run.threads": 1, "time.individual_steps": individual})
    e0 = sim.totals["energy"]
    assert sim.totals["potential"] < -0.6  # W = -2/3 G M^2 / R for rho ~ 1/r, less the softening's share
    sim.run()
    t = sim.totals
    p = sim.particles
    # the collapse has started: half the thermal energy again, from the potential
    assert t["internal"] > 1.3 * sg.EVRARD_U
    # energy to O(dt^2) (the potential energy included); momenta to the tree's force error (Barnes-Hut
    # does not pair its forces), well below the scale of the momenta the collapse carries
    assert abs(t["energy"] - e0) < 2e-3 * abs(e0)
    scale = (p.masses * np.sqrt((p.velocities**2).sum(axis=1))).sum()
    assert np.abs(t["momentum"]).max() < 2e-3 * scale
    r_cross_v = (p.masses * np.sqrt((np.cross(p.positions, p.velocities) ** 2).sum(axis=1))).sum()
    assert np.abs(angular_momentum(p)).max() < 2e-3 * r_cross_v


def test_the_mutual_walk_conserves_linear_momentum_to_round_off_on_the_evrard_collapse():
    # issue 17 item 2 with gravity.method: mutual (Dehnen's symmetric method): the hydro pairs and the
    # gravity interactions both come in pairs, so the momentum left is rounding: 3.1e-10 of
    # sum m |v| at t = 0.5 (the one-sided fmm: 8.3e-6, its force error's)
    sim = Simulation.from_problem("evrard", resolution=12, **{"scheme.name": "disph", "time.end": 0.5,
                                                              "run.threads": 1, "gravity.method": "mutual"})
    e0 = sim.totals["energy"]
    sim.run()
    t, p = sim.totals, sim.particles
    assert abs(t["energy"] - e0) < 2e-3 * abs(e0)
    scale = (p.masses * np.sqrt((p.velocities**2).sum(axis=1))).sum()
    assert np.abs(t["momentum"]).max() < 1e-9 * scale


def _polytrope_at_t3(scheme):
    """(r90 error, central density error, relative energy change) of the 2176-particle n = 1 polytrope at
    t = 3 (three dynamical times) with `scheme` and its Lagrangian pair law."""
    sim = Simulation.from_problem("polytrope", resolution=16, **{"scheme.name": scheme, "scheme.law": "lagrangian",
                                                                 "time.end": 3.0, "run.threads": 1})
    e0 = sim.totals["energy"]
    sim.run()
    p = sim.particles
    m = sg.polytrope_metrics({"positions": p.positions, "masses": p.masses, "densities": p.densities}, 3.0, None)
    return m["r90_error"], m["central_density_error"], sim.totals["energy"] / e0 - 1


def test_lagrangian_disph_holds_the_polytrope_in_equilibrium():
    # issue 17 item 3's bounds (r90 within 2%, central density within 5%), here at 2176 particles and
    # t = 3 for the suite's time; disph's Lagrangian law (F46), (F47) measured +1.1% / +2.1% (the
    # notes' law +7.2% / +9.5%; docs/schemes/disph.md)
    r90, rho_c, de = _polytrope_at_t3("disph")
    assert abs(r90) < 0.02 and abs(rho_c) < 0.05, (r90, rho_c)
    assert abs(de) < 1e-3


def test_lagrangian_pa_holds_the_polytrope_closer_than_the_notes_law():
    # pa's Lagrangian law with h from the number density, (F48)-(F50): measured r90 +7.6%, central
    # density +9.6%, where the notes' law (F14) gives +19.5% / +56%. The bounds (10% / 15%) are a
    # regression guard from those measurements, not issue 17's 2% / 5%, which pa fails
    # (docs/gravity.md); the energy bound is the physics of a conserving law
    r90, rho_c, de = _polytrope_at_t3("pa")
    assert abs(r90) < 0.10 and abs(rho_c) < 0.15, (r90, rho_c)
    assert abs(de) < 1e-3


def test_a_circular_orbit_in_a_point_mass_potential_stays_circular():
    # a cold ring of particles in the plane z = 0 around a point mass M = 2 at (0.5, 0, 0), hydro off,
    # each on its circular orbit v = (G M / r)^(1/2): after one period every radius is kept
    n, r0, gm = 64, 1.0, 2.0
    phi = 2 * np.pi * (np.arange(n) + 0.5) / n
    centre = np.array([0.5, 0.0, 0.0])
    x = centre + r0 * np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
    v = math.sqrt(gm / r0) * np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1)
    sim = Simulation(x, v, np.full(n, 1e-6), np.full(n, 1e-12), box=([-3.0] * 3, [3.0] * 3), periodic=False,
                     **{"hydro.forces": False, "external.potential": "point-mass", "external.mass": gm,
                        "external.x": 0.5, "gravity.softening": 0.01, "run.threads": 1})
    e0 = sim.totals["energy"]
    period = 2 * math.pi * math.sqrt(r0**3 / gm)
    sim.run(until=period)
    p = sim.particles
    radii = np.sqrt(((p.positions - centre) ** 2).sum(axis=1))
    # leapfrog keeps circular orbits circular to O((omega dt)^2): dt <= (2 eta eps / |a|)^(1/2) gives
    # omega dt = 0.032 at the defaults
    assert np.abs(radii / r0 - 1).max() < 2e-3
    assert abs(sim.totals["energy"] / e0 - 1) < 1e-4
    assert sim.totals["potential"] == pytest.approx(-gm * n * 1e-6 / r0, rel=1e-3)


# ---- equilibria --------------------------------------------------------------------------------------

def test_the_plummer_sphere_stays_in_equilibrium_without_hydro():
    sim = Simulation.from_problem("plummer", resolution=16, **{"time.end": 2.0, "run.threads": 1})
    first = P.metrics("plummer", sim.particles, 0.0, sim.problem)
    sim.run()
    m = P.metrics("plummer", sim.particles, sim.time, sim.problem)
    n = len(sim)
    # the half-mass radius moves by its sampling noise only (about N^-1/2 relative), and the sphere
    # stays virialised (2K/|W| = 1; the truncation at 99% of the mass shifts it by a few per cent)
    assert abs(m["lagrangian_r50_error"] - first["lagrangian_r50_error"]) < 3 / math.sqrt(n)
    assert abs(m["virial_ratio"] - 1.0) < 0.1 and abs(first["virial_ratio"] - 1.0) < 0.1
    assert np.all(sim.particles.heating == 0)


# ---- reproducibility and restarts ----------------------------------------------------------------------

def test_a_self_gravitating_run_gives_the_same_bits_on_one_and_two_threads():
    def run(threads):
        sim = Simulation.from_problem("evrard", resolution=10, **{"time.end": 0.2, "run.threads": threads})
        sim.run()
        return sim.particles

    a, b = run(1), run(2)
    for key in ("positions", "velocities", "internal_energies", "potentials"):
        assert np.array_equal(a[key], b[key]), key


def test_a_resumed_self_gravitating_run_writes_the_same_snapshots(tmp_path):
    # the relative opening criterion reads each particle's last acceleration: a checkpoint carries it
    from test_restart import snapshot_contents, vesph

    args = ["run", "evrard", "--set", "problem.resolution=10", "--set", "time.end=0.3", "--set",
            "output.snapshots=8", "--set", "output.plot=false", "--checkpoint-every", "10", "--quiet"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert vesph(*args, "--out", str(whole)).returncode == 0
    r = vesph(*args, "--out", str(cut), "--set", "time.max_steps=25")
    assert r.returncode == 0, r.stderr
    r = vesph(*args, "--out", str(cut), "--resume", str(cut), "--set", "time.max_steps=10000000")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in whole.glob("snapshot_*.hdf5"))
    assert len(names) == 9 and names == sorted(p.name for p in cut.glob("snapshot_*.hdf5"))
    for name in names:
        x, y = snapshot_contents(whole / name), snapshot_contents(cut / name)
        data = [k for k in x if k.startswith("PartType0/") and "@" not in k]
        assert "PartType0/Potentials" in data
        for k in data + ["Header@Time"]:
            assert np.array_equal(x[k], y[k]), (name, k)
    # SWIFT's Policy flags say what ran (swiftsimio reads them)
    with h5py.File(whole / names[-1]) as f:
        policy = {k: int(v) for k, v in f["Policy"].attrs.items()}
    assert policy == {"cosmological integration": 0, "hydro": 1, "self gravity": 1, "external gravity": 0}


# ---- refusals ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name,dim,settings,message", [
    ("sedov", 3, {"gravity.enabled": True, "gravity.softening": 0.01}, "axis 0 is periodic"),
    ("sedov", 2, {"gravity.enabled": True, "gravity.softening": 0.01}, "3-D only"),
    ("evrard", 3, {"gravity.softening": 0.0}, "gravity.softening must be > 0"),
    ("sedov", 3, {"external.potential": "plummer"}, "gravity.softening must be > 0"),
])
def test_gravity_is_refused_where_it_cannot_run(name, dim, settings, message):
    with pytest.raises(InputError, match=message):
        Simulation.from_problem(name, dim=dim, resolution=8 if name == "sedov" else 10, **settings)


# ---- the Evrard reference ------------------------------------------------------------------------------

def test_the_evrard_reference_conserves_energy_and_converges():
    from vesph.exact.evrard import l1_difference, reference

    runs = {n: reference([0.8], n) for n in (100, 200, 400)}
    for n, (_, h) in runs.items():
        e = h["kinetic"] + h["thermal"] + h["potential"]
        # the step's force does exactly the work of P dV and of the potential: energy to round-off
        assert np.abs(e - e[0]).max() < 1e-6 * abs(e[0]), n
        # W = -2/3 G M^2 / R for rho ~ 1/r, and U = 0.05 M at the start
        assert e[0] == pytest.approx(0.05 - 2 / 3, rel=3 / n)
    fine = runs[400][0][0]
    coarse, mid = (l1_difference(fine, runs[n][0][0], "rho") for n in (100, 200))
    assert mid < 0.7 * coarse
    # by t = 0.8 the collapse has turned a third of the potential energy into motion and heat
    _, h = runs[400]
    assert h["kinetic"][-1] > 0.35 and h["thermal"][-1] > 0.4


def test_the_evrard_metrics_vanish_on_the_reference_itself():
    prof, hist = sg.evrard_reference(0.8, 200)
    n = len(prof.r)
    arrays = {"positions": np.stack([prof.r, np.zeros(n), np.zeros(n)], axis=1), "masses": np.full(n, 1.0 / n),
              "velocities": np.stack([prof.v, np.zeros(n), np.zeros(n)], axis=1), "densities": prof.rho,
              "internal_energies": prof.u}
    # the metrics centre on the centre of mass: put the mirror image of every shell on the other side
    arrays = {k: np.concatenate([a, -a if k in ("positions", "velocities") else a]) / (2 if k == "masses" else 1)
              for k, a in arrays.items()}
    m = sg.evrard_metrics(arrays, 0.8, None, shells=200)
    for q in ("rho", "v", "u"):
        assert m[f"l1_{q}"] < 1e-12, q
    assert abs(m["thermal_energy_error"]) < 1e-3 and m["angular_momentum"] < 1e-12


def test_the_gravity_bench_measures_errors_against_direct_summation():
    from vesph import bench_gravity

    acc = bench_gravity.accuracy(800, 1)
    for method in bench_gravity.METHODS:
        rows = {r["criterion"]: r for r in acc["rows"] if r["method"] == method}
        geometric = [rows[f"geometric theta = {t:g}"]["p99"] for t in bench_gravity.THETAS]
        assert geometric == sorted(geometric) and geometric[0] < 1e-3, method  # wider angles, larger errors
    assert sum(r["default"] for r in acc["rows"]) == 2
    cost = bench_gravity.against_hydro(8, 1, steps=1)
    assert cost["n"] > 200 and cost["gravity_pass"] > 0 and cost["ratio"] == cost["gravity_pass"] / cost["hydro_step"]
    assert set(cost["gravity_pass_by_method"]) == set(bench_gravity.METHODS)
    assert "| fmm | relative alpha = 0.0005 (default) |" in bench_gravity.format_report(acc, cost)
    # the terms summed: node-node ones by the expansions only, and fewer in all than direct summation's n^2
    for r in acc["rows"]:
        assert (r["terms"]["node_node"] > 0) == (r["method"] != "tree"), r
        assert 0 < sum(r["terms"].values()) < acc["n"] ** 2
        # the mutual walk pairs its forces: a net force at the single-precision pairs' rounding
        # (issue 17 item 2); the one-sided walks' is their force error's
        if r["method"] == "mutual":
            assert r["net_force"] < 1e-8, r
        else:
            assert 1e-8 < r["net_force"] < 1e-2, r
    sc = bench_gravity.scaling(1, resolutions=(8, 14))
    assert [r["n"] for r in sc["rows"]] == sorted(r["n"] for r in sc["rows"]) and sc["rows"][0]["per_n_log_n"] == 1.0
    # the scaled softening is the fixed one in units of the lattice spacing at the default resolution
    for r in sc["rows"]:
        scale = sg.DEFAULT_RESOLUTION / r["resolution"] if r["softening"] == "scaled" else 1.0
        assert r["epsilon"] == pytest.approx(sg.SOFTENING * scale)
    assert all(r["terms_per_particle"] > 0 for r in sc["rows"]) and "| pass, s |" in bench_gravity.format_scaling(sc)
