"""The Python API: vesph.Simulation."""

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import vesph
from vesph.params import ParameterError, load_params
from vesph.snapshot import read_snapshot

ROOT = Path(__file__).resolve().parents[2]


def lattice_2d(n=16, seed=None):
    g = (np.arange(n) + 0.5) / n
    pos = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    vel = np.zeros_like(pos)
    if seed is not None:
        vel = 0.05 * np.random.default_rng(seed).standard_normal(pos.shape)
    return pos, vel


def tube_1d(n=200):
    x = -1.0 + (np.arange(n) + 0.5) * 2.0 / n
    return x[:, None], np.zeros((n, 1)), np.full(n, 2.0 / n), np.where(x < 0, 2.5, 2.0)


def test_a_simulation_from_arrays_runs_and_conserves():
    pos, vel = lattice_2d(16, seed=1)
    sim = vesph.Simulation(pos, vel, 1.0 / len(pos), 1.5, 1.0, scheme="ssph", gamma=1.4)
    assert sim.dim == 2 and len(sim) == 256 and sim.scheme == "ssph" and sim.kernel == "cubic"
    assert sim.time == 0.0 and sim.steps == 0
    t0 = sim.totals
    dt = sim.step()
    assert dt > 0 and sim.steps == 1 and sim.time == dt
    sim.run(until=0.05)
    assert sim.time == 0.05
    t1 = sim.totals
    assert abs(t1["mass"] - t0["mass"]) < 1e-14
    np.testing.assert_allclose(t1["momentum"], t0["momentum"], atol=1e-14)
    assert abs(t1["energy"] - t0["energy"]) < 1e-4 * t0["energy"]
    assert len(sim.log["step"]) == sim.steps and sim.log["time"][-1] == 0.05


def test_box_forms_and_dimension_inference():
    x, v, m, u = tube_1d()
    a = vesph.Simulation(x[:, 0], v[:, 0], m, u, (-1.0, 1.0))
    assert a.dim == 1 and list(a.box[0]) == [-1.0] and list(a.box[1]) == [1.0]
    pos, vel = lattice_2d(8)
    b = vesph.Simulation(pos * [2.0, 1.0] + [-1.0, 3.0], vel, 1.0, 1.0, ([-1.0, 3.0], [1.0, 4.0]),
                         periodic=[True, True])
    assert list(b.box[0]) == [-1.0, 3.0] and list(b.box[1]) == [1.0, 4.0]
    c = vesph.Simulation(pos * [2.0, 1.0], vel, 1.0, 1.0, (2.0, 1.0))   # 2 numbers in 2-D: a size
    assert list(c.box[1]) == [2.0, 1.0]
    with pytest.raises(ValueError, match="box"):
        vesph.Simulation(pos, vel, 1.0, 1.0, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="masses"):
        vesph.Simulation(pos, vel, np.ones(3), 1.0, 1.0)
    with pytest.raises(ValueError, match="columns"):
        vesph.Simulation(pos, vel, 1.0, 1.0, 1.0, dim=3)


def test_overrides_by_shorthand_section_key_and_dotted_name():
    x, v, m, u = tube_1d()
    sim = vesph.Simulation(x, v, m, u, (-1.0, 1.0), scheme="pa", scheme_alpha=0.1, viscosity_alpha=0.5,
                           **{"time.cfl": 0.2}, gamma=1.4)
    assert sim.scheme == "pa"
    assert sim.params["scheme.alpha"] == 0.1 and sim.params["viscosity.alpha"] == 0.5
    assert sim.params["time.cfl"] == 0.2 and sim.params["hydro.gamma"] == 1.4
    assert sim.engine_options()["viscosity.alpha"] == 0.5
    with pytest.raises(ParameterError, match="gama"):
        vesph.Simulation(x, v, m, u, (-1.0, 1.0), gama=1.4)
    with pytest.raises(ParameterError, match="hydro.gamma"):
        vesph.Simulation(x, v, m, u, (-1.0, 1.0), gamma=0.5)
    # a Params plus a change of scheme drops the old scheme's own keys
    p = load_params(overrides=["scheme.name=pa", "scheme.alpha=0.2"])
    assert vesph.Simulation(x, v, m, u, (-1.0, 1.0), params=p, scheme="ssph").scheme == "ssph"


def test_particles_are_a_read_only_view_refreshed_once_per_step():
    pos, vel = lattice_2d(8)
    sim = vesph.Simulation(pos, vel, 1.0 / 64, 1.0, 1.0)
    p = sim.particles
    assert sim.particles is p                     # cached: no new copies until the next step
    for key in ("positions", "velocities", "masses", "internal_energies", "densities", "pressures", "volumes",
                "smoothing_lengths", "ids"):
        assert p[key] is getattr(p, key) and len(p[key]) == 64
        with pytest.raises(ValueError):
            p[key][0] = 0
    assert p.positions.shape == (64, 2) and p.n == 64 and "densities" in p
    with pytest.raises(AttributeError, match="no particle array"):
        p.colour
    sim.step()
    assert sim.particles is not p and sim.particles is sim.particles


def test_run_calls_back_every_n_steps_at_intervals_and_can_be_stopped():
    x, v, m, u = tube_1d()
    sim = vesph.Simulation(x, v, m, u, (-1.0, 1.0))
    seen = []
    sim.run(until=0.02, callback=lambda s: seen.append(s.steps), every=5)
    assert seen[:-1] == list(range(5, 5 * len(seen), 5)) and seen[-1] == sim.steps and sim.time == 0.02
    times = []
    sim.run(until=0.05, callback=lambda s: times.append(s.time), interval=0.01)
    np.testing.assert_allclose(times, [0.03, 0.04, 0.05], rtol=0, atol=1e-15)
    stopped = []
    sim.run(until=1.0, callback=lambda s: stopped.append(s.steps) or False, every=3)
    assert len(stopped) == 1 and sim.time < 1.0
    with pytest.raises(RuntimeError, match="max_steps"):
        sim.run(until=1.0, max_steps=2)
    with pytest.raises(ValueError, match="every"):
        sim.run(until=1.0, every=0)


def test_from_parameters_file_problem_and_snapshot(tmp_path):
    f = tmp_path / "p.yml"
    f.write_text("problem:\n  name: sod\n  resolution: 50\nscheme:\n  name: ssph\n")
    sim = vesph.Simulation.from_parameters(f, overrides=["time.end=0.01"])
    assert sim.params["hydro.gamma"] == 1.4          # the problem's defaults apply
    assert sim.scheme == "ssph" and sim.problem.exact is not None
    sim.run()
    assert sim.time == 0.01
    path = sim.write_snapshot(tmp_path / "s.hdf5")
    s = read_snapshot(path)
    assert s["time"] == 0.01 and s["scheme"] == "ssph" and s["params"]["problem.name"] == "sod"
    np.testing.assert_allclose(s["positions"], sim.particles.positions[np.argsort(sim.particles.ids)], atol=1e-15)
    again = vesph.Simulation.from_snapshot(path, gamma=1.4)
    assert len(again) == len(sim) and again.time == 0.01   # a restart goes on at the snapshot's time
    assert again.scheme == "ssph"                             # and with its physics
    assert vesph.Simulation.from_parameters(sim.params).params == sim.params
    with pytest.raises(ParameterError, match="no-such"):
        vesph.Simulation.from_parameters("no-such.yml")


def test_the_gil_is_released_while_the_engine_runs():
    """A long run in a thread; the main thread keeps counting meanwhile. A C call that held the
    GIL (e.g. sorting a long list in the thread) freezes the counter for nearly the whole call,
    so the largest gap between counts would be about the whole run."""
    sim = vesph.Simulation.from_problem("sod", dim=2, resolution=32, threads=1)
    t = time.perf_counter()
    for _ in range(3):
        sim.step()
    per_step = (time.perf_counter() - t) / 3
    steps = int(np.clip(0.5 / per_step, 20, 20000))      # one engine call of about half a second
    done = threading.Event()
    during = []

    def worker():
        try:
            sim.run(until=1e9, max_steps=steps)
        except RuntimeError:
            pass                                 # max_steps: it ran as long as we wanted
        finally:
            done.set()

    t = threading.Thread(target=worker)
    start = time.perf_counter()
    t.start()
    count = 0
    while not done.is_set():
        count += 1                               # pure Python work: needs the GIL
        if count % 1000 == 0:
            during.append(time.perf_counter())
    t.join()
    elapsed = time.perf_counter() - start
    assert sim.steps == 3 + steps
    assert elapsed > 0.1, f"the run took only {elapsed:.3f} s: too short to show anything"
    # holding the GIL for the whole engine call would have frozen the counter for ~all of `elapsed`
    assert count > 10_000, count
    gaps = np.diff([start] + during)
    assert gaps.max() < 0.5 * elapsed, (gaps.max(), elapsed)


def test_the_api_example_runs(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "api_example.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "ssph" in r.stdout and "disph" in r.stdout and "L1(rho)" in r.stdout
    for scheme in ("ssph", "disph"):
        s = read_snapshot(tmp_path / f"sod_{scheme}.hdf5")
        assert s["scheme"] == scheme and abs(s["time"] - 0.2) < 1e-15
