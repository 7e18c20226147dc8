"""Simulation under faults (issue 16, items 13 and 14): Ctrl-C inside run() raises KeyboardInterrupt
within a step and leaves a consistent state; a failed step is undone (the engine restores the last
good step, issue 13), so the Simulation goes on from there."""

import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import vesph
from vesph.errors import EngineUnusable, SolverError

# The child starts with Python's own SIGINT handler, as an interactive session has: a shell without
# job control starts a background job (the suite run with `&`) with SIGINT ignored, and a child
# inherits that, so the signal would never arrive.
CTRL_C = textwrap.dedent("""
    import signal, sys, time, vesph
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sim = vesph.Simulation.from_problem("sod", resolution=400, threads=1, end=1000.0)
    sim.step()
    print("ready", flush=True)
    try:
        sim.run(until=1000.0, max_steps=10**6)     # minutes of steps
    except KeyboardInterrupt as e:
        steps, logged = sim.steps, len(sim.log["step"])
        sim.step()                                  # the engine goes on from a completed step
        print("interrupted", steps, logged, sim.steps, len(sim.log["step"]), flush=True)
        sys.exit(0)
    print("finished", sim.steps, flush=True)
    sys.exit(1)
""")


def test_ctrl_c_in_run_raises_keyboard_interrupt_within_a_step():
    p = subprocess.Popen([sys.executable, "-c", CTRL_C], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        time.sleep(0.5)
        sent = time.perf_counter()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    answered = time.perf_counter() - sent
    assert p.returncode == 0, (out, err)
    words = out.split()
    assert words[0] == "interrupted", out
    steps, logged, after, logged_after = map(int, words[1:5])
    assert logged == steps and after == steps + 1 and logged_after == after   # no half step, no lost log row
    assert answered < 5.0, f"KeyboardInterrupt took {answered:.1f} s"


def test_a_handler_of_your_own_is_left_alone():
    sim = vesph.Simulation.from_problem("sod", resolution=50, threads=1)
    mine = lambda signum, frame: None   # noqa: E731
    old = signal.signal(signal.SIGINT, mine)
    try:
        sim.run(until=0.01)
        assert signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, old)
    assert signal.getsignal(signal.SIGINT) is old


def test_run_in_chunks_gives_the_same_steps_and_callbacks():
    a = vesph.Simulation.from_problem("sod", resolution=100, threads=1)
    b = vesph.Simulation.from_problem("sod", resolution=100, threads=1)
    a.run(until=0.1)
    for _ in range(1000):
        if b.time >= 0.1:
            break
        b.engine.advance_to(0.1, 1)
    assert a.steps == b.steps and a.time == b.time == 0.1
    assert np.array_equal(a.particles.positions, np.asarray(b.engine.arrays()["positions"]))
    seen = []
    c = vesph.Simulation.from_problem("sod", resolution=100, threads=1)
    c.run(until=0.1, callback=lambda s: seen.append(s.steps), every=7)
    assert seen[:-1] == list(range(7, 7 * len(seen[:-1]) + 1, 7)) and seen[-1] == c.steps == a.steps


def failing_sedov():
    # hydro.h_max_iterations = 3 at h_tolerance 1e-10 is enough on the lattice at t = 0, not for a
    # particle behind the blast's shock later (the drift's prediction of h makes most solves converge
    # at their first h, so only so tight a tolerance needs a fourth iteration there)
    return vesph.Simulation.from_problem("sedov", dim=2, resolution=16, scheme="ssph", threads=1,
                                         **{"hydro.h_max_iterations": 3, "hydro.h_tolerance": 1e-10})


@pytest.mark.parametrize("how", ["run", "step"])
def test_a_failed_step_is_undone_and_the_simulation_goes_on_from_the_last_good_one(how, tmp_path):
    sim = failing_sedov()
    with pytest.raises(SolverError, match=r"step \d+, .*did not converge") as caught:
        if how == "run":
            sim.run(until=1.0)
        else:
            for _ in range(1000):
                sim.step()
    good = sim.steps            # the engine counts completed steps only
    assert good > 3 and f"step {good + 1}," in str(caught.value)
    assert sim.failure is not None
    assert f"step {good + 1} failed" in sim.failure and f"that of step {good}" in sim.failure
    # the state is that of the last good step, bit for bit: no particle is part-way through the next
    ref = failing_sedov()
    for _ in range(good):
        ref.step()
    assert sim.time == ref.time
    for k in ("positions", "velocities", "internal_energies", "densities", "smoothing_lengths"):
        assert np.array_equal(sim.particles[k], ref.particles[k]), k
    assert len(sim.log["step"]) == good and sim.log["step"][-1] == good
    # it can be written, and stepping again from it fails the same way, changing nothing
    sim.write_snapshot(tmp_path / "s.hdf5")
    from vesph.snapshot import read_snapshot

    assert read_snapshot(tmp_path / "s.hdf5")["time"] == ref.time
    with pytest.raises(SolverError, match=f"step {good + 1},"):
        sim.step()
    assert sim.steps == good and np.array_equal(sim.particles.positions, ref.particles.positions)


def test_engine_unusable_is_a_runtime_error():
    assert issubclass(EngineUnusable, RuntimeError)


def test_a_bad_dt_limit_is_a_value_error_and_harmless():
    sim = vesph.Simulation.from_problem("sod", resolution=50, threads=1)
    with pytest.raises(ValueError, match="dt_limit"):
        sim.step(dt_limit=-1.0)
    assert sim.failure is None
    sim.step()
    assert sim.steps == 1


def test_a_step_that_cannot_start_leaves_the_engine_usable():
    # a bad limit changes nothing, so it is an input error, not a failure part-way through a step
    from vesph.errors import InputError

    sim = vesph.Simulation.from_problem("sod", resolution=50, threads=1)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="step limit must be > 0"):
            sim.engine.step(bad)
    sim.engine.step()
    assert sim.engine.steps == 1
