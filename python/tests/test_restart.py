"""Checkpoints and restarts: a run killed part-way and resumed writes the same
snapshots, bit for bit, as a run never stopped."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

ARGS = ["run", "sod", "--set", "problem.resolution=200", "--set", "output.snapshots=8",
        "--set", "output.plot=false", "--checkpoint-every", "25", "--quiet"]


def vesph(*args, **kw):
    return subprocess.run([sys.executable, "-m", "vesph.cli", *args], capture_output=True, text=True, **kw)


def snapshot_contents(path):
    """Every dataset and attribute of a snapshot, for exact comparison."""
    out = {}
    with h5py.File(path) as f:
        def visit(name, obj):
            for k, v in obj.attrs.items():
                out[f"{name}@{k}"] = np.asarray(v)
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
        for k, v in f.attrs.items():
            out[f"@{k}"] = np.asarray(v)
    return out


def assert_same_snapshots(a: Path, b: Path):
    names = sorted(p.name for p in a.glob("snapshot_*.hdf5"))
    assert names == sorted(p.name for p in b.glob("snapshot_*.hdf5")) and len(names) == 9
    for name in names:
        x, y = snapshot_contents(a / name), snapshot_contents(b / name)
        assert x.keys() == y.keys(), name
        for k in x:
            if k == "Parameters@output.dir":  # the two runs write to different directories
                continue
            assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), (name, k)


def kill_after_first_checkpoint(out: Path, scheme: str, sig=signal.SIGKILL, extra=()):
    p = subprocess.Popen([sys.executable, "-m", "vesph.cli", *ARGS, *extra, "--scheme", scheme, "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list((out / "checkpoints").glob("checkpoint_*.hdf5")):
        time.sleep(0.01)
    p.send_signal(sig)
    p.wait(timeout=60)
    return p


#: individual steps and the viscosity switch: the fields only they use (the planned steps, the
#: switch's memory) must come back from the checkpoint too
INDIVIDUAL_SWITCHED = ("--set", "time.individual_steps=true", "--set", "viscosity.time_dependent=true")


@pytest.mark.parametrize("scheme, extra", [("disph", ()), ("pa", ()), ("volume", ()),
                                           ("disph", INDIVIDUAL_SWITCHED)])
def test_sigkill_then_resume_gives_bitwise_identical_snapshots(scheme, extra, tmp_path):
    whole = tmp_path / "whole"
    r = vesph(*ARGS, *extra, "--scheme", scheme, "--out", str(whole))
    assert r.returncode == 0, r.stderr
    cut = tmp_path / "cut"
    p = kill_after_first_checkpoint(cut, scheme, extra=extra)
    assert p.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    assert len(list(cut.glob("snapshot_*.hdf5"))) < 9
    r = vesph(*ARGS, *extra, "--scheme", scheme, "--out", str(cut), "--resume", str(cut))
    assert r.returncode == 0, r.stderr
    assert_same_snapshots(whole, cut)
    # the step log has each step once
    steps = [int(l.split(",")[0]) for l in (cut / "steps.csv").read_text().splitlines()[1:]]
    assert steps == sorted(set(steps)) and steps[0] == 1


def test_sigterm_writes_a_checkpoint_and_exits_cleanly(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "vesph.cli", "run", "sod", "--set", "problem.resolution=400",
                          "--set", "output.plot=false", "--set", "time.end=5", "--quiet", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 30
    while time.time() < deadline and not (out / "snapshot_0000.hdf5").exists():
        time.sleep(0.01)
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err   # 128 + SIGTERM, as shells report it (SIGINT gives 130)
    assert "SIGTERM" in err and "--resume" in err
    cks = list((out / "checkpoints").glob("checkpoint_*.hdf5"))
    assert len(cks) == 1
    assert not list((out / "checkpoints").glob(".*.tmp"))


def test_resume_without_a_checkpoint_is_a_clear_error(tmp_path):
    r = vesph("run", "sod", "--resume", str(tmp_path))
    assert r.returncode == 2 and "no checkpoint" in r.stderr


def test_a_failing_run_names_particle_step_pass_and_scheme_and_keeps_its_checkpoint(tmp_path):
    # without its lower bound on V the volume scheme cannot hold the Sedov blast: V < 0 within 20 steps
    out = tmp_path / "sedov"
    r = vesph("run", "sedov", "--scheme", "volume", "--set", "scheme.volume_floor=0", "--set", "output.plot=false",
              "--checkpoint-every", "10",
              "--quiet", "--out", str(out))
    assert r.returncode == 1, r.stderr
    for words in ("particle", "step", "volume pass", "scheme volume"):
        assert words in r.stderr, r.stderr
    cks = sorted((out / "checkpoints").glob("checkpoint_*.hdf5"))
    assert cks and not list((out / "checkpoints").glob(".*.tmp"))
    from vesph.checkpoint import read_checkpoint

    state = read_checkpoint(cks[-1])["state"]
    assert np.all(state["volume"] > 0) and np.all(np.isfinite(state["position"]))


# the particle fields' checkpoint names before issue 12 renamed them
OLD_NAMES = {"thermal_energy": "energy", "balsara_div_v": "div_v",
             "div_v_volume": "velocity_divergence"}


def test_a_checkpoint_with_the_old_field_names_resumes_as_the_new_one(tmp_path):
    """Old names are read as the new ones, and the half-step arrays that older checkpoints
    held (every step sets them before reading them) are ignored: with any values in them,
    the resumed run steps to the same bits."""
    from vesph.checkpoint import find_checkpoint
    from vesph.run import resume_state

    out = tmp_path / "run"
    r = vesph(*ARGS, "--scheme", "pa", "--out", str(out))
    assert r.returncode == 0, r.stderr
    ck = find_checkpoint(out)
    assert OLD_NAMES.keys() <= ck["state"].keys()
    old_state = {OLD_NAMES.get(k, k): v for k, v in ck["state"].items()}
    rng = np.random.default_rng(3)
    n = len(old_state["position"])
    old_state.update(velocity_half=rng.random(old_state["velocity"].shape), energy_half=rng.random(n),
                     evolved_half=rng.random(n))
    old = dict(ck, state=old_state)
    new_engine, old_engine = resume_state(ck)[2], resume_state(old)[2]
    a, b = new_engine.state(), old_engine.state()
    assert a.keys() == b.keys() and "velocity_half" not in a
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k
    new_engine.step(), old_engine.step()
    a, b = new_engine.state(), old_engine.state()
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


def test_a_checkpoint_array_of_the_wrong_length_is_refused_naming_it_and_both_lengths():
    """Every particle array of a checkpoint is checked against the others; a refused
    load leaves the engine as it was."""
    from vesph import _engine
    from vesph.errors import InputError

    n = 64
    x = -1.0 + (np.arange(n) + 0.5) * 2.0 / n
    engine = _engine.Engine(1, x[:, None], np.zeros((n, 1)), np.full(n, 2.0 / n), np.where(x < 0, 2.5, 2.0),
                            [-1.0], [1.0], [True], settings={"scheme.name": "pa"})
    engine.step()
    good = dict(engine.state())
    arrays = [k for k, v in good.items() if isinstance(v, np.ndarray)]
    assert len(arrays) >= 28
    wrong = []
    for k in arrays:
        st = dict(good, **{k: good[k][:-1]})
        try:
            engine.load_state(st)
        except InputError as e:
            if not (k in str(e) and str(n) in str(e) and str(n - 1) in str(e)):
                wrong.append(f"{k}: {e}")
        else:
            wrong.append(f"{k}: accepted")
        now = engine.state()
        if not all(np.array_equal(now[a], good[a]) for a in arrays):
            wrong.append(f"{k}: the refused load changed the engine")
            engine.load_state(good)
    assert not wrong, "\n".join(wrong)
    engine.step()
