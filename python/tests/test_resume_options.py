"""--resume takes the options that may change and refuses the ones that may not; a restart from a
snapshot keeps its time and its physics (issue 16, items 6 and 7)."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

SMALL = ["--set", "problem.resolution=40", "--set", "output.plot=false", "--quiet"]


def vesph(*args):
    return subprocess.run([sys.executable, "-m", "vesph.cli", *map(str, args)], capture_output=True, text=True)


def error_line(r):
    lines = [l for l in r.stderr.strip().splitlines() if not l.startswith("vesph: warning:")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def header(path):
    with h5py.File(path) as f:
        return {"time": float(f["Header"].attrs["Time"][0]), "gamma": float(f["HydroScheme"].attrs["Adiabatic index"]),
                "scheme": str(f["HydroScheme"].attrs["Scheme"]),
                "params": dict(f["Parameters"].attrs)}


@pytest.fixture(scope="module")
def sod_run(tmp_path_factory):
    """A finished 1-D sod run (ssph, gamma 1.3) with checkpoints every 20 steps (and one at the end)."""
    out = tmp_path_factory.mktemp("sod") / "run"
    r = vesph("run", "sod", *SMALL, "--scheme", "ssph", "--set", "hydro.gamma=1.3", "--checkpoint-every", "20",
              "--out", out)
    assert r.returncode == 0, r.stderr
    return out


def copy_run(src, dst):
    import shutil

    shutil.copytree(src, dst)
    return dst


# ------------------------------------------------------------------ item 6


def test_resume_needs_no_parameters_used_file(sod_run, tmp_path):
    # the checkpoint holds the parameters; a missing parameters_used.yml once crashed after the run
    out = copy_run(sod_run, tmp_path / "r")
    (out / "parameters_used.yml").unlink()
    r = vesph("run", "--resume", out, "--set", "time.end=0.25", "--quiet")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "t = 0.25" in r.stdout


def test_resume_extends_a_finished_run_keeping_the_snapshot_spacing(sod_run, tmp_path):
    out = copy_run(sod_run, tmp_path / "r")
    r = vesph("run", "--resume", out, "--set", "time.end=0.3", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "t = 0.3" in r.stdout
    assert header(out / "snapshot_0015.hdf5")["time"] == pytest.approx(0.3, abs=0)
    assert header(out / "snapshot_0012.hdf5")["time"] == pytest.approx(0.24, rel=1e-12)
    assert not (out / "snapshot_0016.hdf5").exists()
    # the snapshots of the first part are as they were
    with h5py.File(sod_run / "snapshot_0010.hdf5") as a, h5py.File(out / "snapshot_0010.hdf5") as b:
        assert np.array_equal(a["PartType0/Densities"][()], b["PartType0/Densities"][()])
    used = (out / "parameters_used.yml").read_text()
    assert "end: 0.3" in used and "snapshots: 15" in used


def test_resume_takes_new_output_and_checkpoint_settings(sod_run, tmp_path):
    out = copy_run(sod_run, tmp_path / "r")
    r = vesph("run", "--resume", out / "checkpoints" / "checkpoint_0000000040.hdf5", "--checkpoint-every", "7",
              "--quiet", "--set", "run.threads=1")
    assert r.returncode == 0, r.stderr
    steps = sorted(int(p.stem.split("_")[1]) for p in (out / "checkpoints").glob("checkpoint_*.hdf5"))
    assert steps[-2] % 7 == 0 and steps[-2] > 40, steps


@pytest.mark.parametrize("option,key,old,new", [
    (["--scheme", "disph"], "scheme.name", "'ssph'", "'disph'"),
    (["--set", "hydro.gamma=1.4"], "hydro.gamma", "1.3", "1.4"),
    (["--set", "viscosity.alpha=0.5"], "viscosity.alpha", "'auto'", "0.5"),
    (["--set", "hydro.kernel=quintic"], "hydro.kernel", "'auto'", "'quintic'"),
    (["--dim", "2"], "problem.dim", "1", "2"),
])
def test_resume_refuses_a_change_of_the_physics_naming_the_key_and_both_values(sod_run, option, key, old, new):
    r = vesph("run", "--resume", sod_run, *option, "--quiet")
    assert r.returncode == 2
    line = error_line(r)
    for w in (key, old, new, "cannot change on resume"):
        assert w in line, (w, line)


def test_resume_reports_an_unknown_key(sod_run):
    r = vesph("run", "--resume", sod_run, "--set", "bogus.key=1", "--quiet")
    assert r.returncode == 2
    assert "bogus" in error_line(r)


def test_resume_refuses_another_problem_as_target(sod_run):
    r = vesph("run", "kh", "--resume", sod_run, "--quiet")
    assert r.returncode == 2
    line = error_line(r)
    assert "sod" in line and "kh" in line


def test_resume_with_the_same_options_as_the_run_is_accepted(sod_run, tmp_path):
    out = copy_run(sod_run, tmp_path / "r")
    r = vesph("run", "sod", *SMALL, "--scheme", "ssph", "--set", "hydro.gamma=1.3", "--checkpoint-every", "20",
              "--out", out, "--resume", out / "checkpoints" / "checkpoint_0000000040.hdf5")
    assert r.returncode == 0, r.stderr


def test_run_without_target_or_resume_is_a_clear_error():
    r = vesph("run", "--quiet")
    assert r.returncode == 2
    assert "--resume" in error_line(r)


# ------------------------------------------------------------------ item 7


def test_a_snapshot_as_initial_conditions_keeps_its_time_and_physics(sod_run, tmp_path):
    p = tmp_path / "restart.yml"
    p.write_text(f"initial_conditions:\n  file: {sod_run / 'snapshot_0005.hdf5'}\noutput:\n  plot: false\n")
    out = tmp_path / "o"
    r = vesph("run", p, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    first = header(out / "snapshot_0005.hdf5")
    assert first["time"] == pytest.approx(0.1, rel=1e-12)
    assert not (out / "snapshot_0000.hdf5").exists()
    last = header(out / "snapshot_0010.hdf5")
    assert last["time"] == 0.2 and last["gamma"] == 1.3 and last["scheme"] == "ssph"
    steps = (out / "steps.csv").read_text().splitlines()
    assert float(steps[1].split(",")[1]) > 0.1


def test_a_snapshot_restart_with_conflicting_physics_is_an_error(sod_run, tmp_path):
    p = tmp_path / "restart.yml"
    p.write_text(f"initial_conditions:\n  file: {sod_run / 'snapshot_0005.hdf5'}\nhydro:\n  gamma: 1.4\n")
    r = vesph("run", p, "--out", tmp_path / "o", "--quiet")
    assert r.returncode == 2
    line = error_line(r)
    for w in ("restart.yml:4", "hydro.gamma", "1.4", "1.3", "snapshot_0005.hdf5"):
        assert w in line, (w, line)
    r = vesph("run", p, "--out", tmp_path / "o", "--quiet", "--set", "hydro.gamma=1.3", "--scheme", "pa")
    assert r.returncode == 2 and "scheme.name" in error_line(r)


def test_simulation_from_snapshot_keeps_time_and_physics(sod_run):
    import vesph
    from vesph.errors import InputError

    sim = vesph.Simulation.from_snapshot(sod_run / "snapshot_0005.hdf5")
    assert sim.time == pytest.approx(0.1, rel=1e-12)
    assert sim.params["hydro.gamma"] == 1.3 and sim.scheme == "ssph"
    sim.run(until=0.12)
    assert sim.time == 0.12
    with pytest.raises(InputError, match="hydro.gamma"):
        vesph.Simulation.from_snapshot(sod_run / "snapshot_0005.hdf5", gamma=1.4)


def test_an_hdf5_snapshot_as_target_restarts_the_run_from_it(sod_run, tmp_path):
    out = tmp_path / "o"
    r = vesph("run", sod_run / "snapshot_0007.hdf5", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.glob("snapshot_*.hdf5")) == [f"snapshot_{k:04d}.hdf5" for k in range(7, 11)]
    h = header(out / "snapshot_0010.hdf5")
    assert h["time"] == 0.2 and h["gamma"] == 1.3 and h["scheme"] == "ssph"


def test_resume_without_a_checkpoint_says_how_to_restart_from_the_newest_snapshot(tmp_path):
    out = tmp_path / "r"
    assert vesph("run", "sod", *SMALL, "--set", "output.snapshots=4", "--out", out).returncode == 0
    r = vesph("run", "--resume", out)
    assert r.returncode == 2
    line = error_line(r)
    assert "no checkpoint" in line and f"vesph run {out / 'snapshot_0004.hdf5'}" in line, line
