"""Output that cannot be written, and output directories that hold an earlier run: one-line errors,
no temporary files, and nothing of the earlier output lost (issue 16, items 1-5)."""

import os
import shlex
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

SMALL = ["--set", "problem.resolution=40", "--set", "output.plot=false", "--quiet"]


def vesph(*args, limit_kib=None, cwd=None):
    cmd = [sys.executable, "-m", "vesph.cli", *map(str, args)]
    if limit_kib is not None:   # bash's ulimit -f counts 1024-byte blocks
        cmd = ["bash", "-c", f"ulimit -f {limit_kib}; exec {shlex.join(cmd)}"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)


def one_line_error(r, *words):
    lines = r.stderr.strip().splitlines()
    errors = [l for l in lines if not l.startswith("vesph: warning:")]
    assert len(errors) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in errors[0], (w, errors[0])
    return errors[0]


def temporaries(out: Path) -> list:
    return [p for p in out.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".vesph-probe")]


def particles(path):
    with h5py.File(path) as f:
        return {k: f["PartType0"][k][()] for k in f["PartType0"]} | {"time": f["Header"].attrs["Time"][()]}


def assert_same_particles(a, b):
    x, y = particles(a), particles(b)
    assert x.keys() == y.keys()
    for k in x:
        assert np.array_equal(x[k], y[k]), k


def listing(out: Path) -> dict:
    return {str(p.relative_to(out)): (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*") if p.is_file()}


# ------------------------------------------------------------------ item 1: a full disk


def test_a_file_size_limit_at_the_first_snapshot_is_one_line_exit_4_and_leaves_no_temporary(tmp_path):
    # the reproduction: ulimit -f 60 and the default sod run; it segfaulted (139) after h5py
    # tracebacks and left .snapshot_0000.hdf5.tmp behind
    out = tmp_path / "full"
    r = vesph("run", "sod", "--out", out, "--quiet", limit_kib=60)
    assert r.returncode == 4, (r.returncode, r.stderr[-2000:])
    one_line_error(r, str(out / "snapshot_0000.hdf5"), "File too large")
    assert not temporaries(out)
    assert not list(out.glob("snapshot_*"))


def test_a_full_disk_mid_run_keeps_every_earlier_snapshot_and_checkpoint_and_the_run_resumes(tmp_path):
    args = ["run", "sod", *SMALL, "--set", "time.end=1.6", "--set", "output.snapshots=16", "--checkpoint-every", "40"]
    whole = tmp_path / "whole"
    assert vesph(*args, "--out", whole).returncode == 0
    # 50 KiB: each snapshot (42 kB) and checkpoint (27 kB) fits, steps.csv outgrows it at step ~320 of 424
    out = tmp_path / "cut"
    r = vesph(*args, "--out", out, limit_kib=50)
    assert r.returncode == 4, r.stderr[-2000:]
    one_line_error(r, str(out / "steps.csv"), "File too large")
    assert not temporaries(out)
    snaps = sorted(out.glob("snapshot_*.hdf5"))
    assert 3 < len(snaps) < 17
    for s in snaps:
        assert_same_particles(s, whole / s.name)
    from vesph.checkpoint import read_checkpoint

    cks = sorted((out / "checkpoints").glob("checkpoint_*.hdf5"))
    assert cks and all(read_checkpoint(c)["state"]["steps"] % 40 == 0 for c in cks)
    assert (out / "steps.csv").read_text().endswith("\n")   # no row cut short
    r = vesph("run", "--resume", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert_same_particles(out / "snapshot_0016.hdf5", whole / "snapshot_0016.hdf5")
    steps = [int(l.split(",")[0]) for l in (out / "steps.csv").read_text().splitlines()[1:]]
    assert steps == list(range(1, steps[-1] + 1))


def _in_private_mount(tmp_path, options, command):
    """Runs `command` (a shell line) with a tmpfs mounted (`options`) on tmp_path/mnt, in a mount
    namespace of its own; skips where that is not allowed."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o {options} tmpfs {mnt}"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {probe.stderr.strip()}")
    return subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o {options} tmpfs {mnt} && {command}"],
                          capture_output=True, text=True), mnt


def test_a_full_file_system_is_one_line_and_exit_4(tmp_path):
    # 120 kB: snapshot 0 (91 kB) fits, snapshot 1 does not (it segfaulted, leaving its .tmp file)
    cmd = shlex.join([sys.executable, "-m", "vesph.cli", "run", "sod", "--out", str(tmp_path / "mnt" / "full"),
                      "--quiet"])
    check = shlex.join([sys.executable, "-c", "import sys, pathlib, h5py; d = pathlib.Path(sys.argv[1]); "
                        "[h5py.File(p).close() for p in d.glob('snapshot_*.hdf5')]; "
                        "print('tmp', len([p for p in d.iterdir() if p.name.endswith('.tmp')]), "
                        "'snapshots', len(list(d.glob('snapshot_*.hdf5'))))",
                        str(tmp_path / "mnt" / "full")])
    r, _ = _in_private_mount(tmp_path, "size=120k", f"{cmd}; echo rc=$?; {check}")
    assert "rc=4" in r.stdout and "tmp 0 snapshots 1" in r.stdout, (r.stdout, r.stderr[-2000:])
    one_line_error(r, str(tmp_path / "mnt" / "full" / "snapshot_0001.hdf5"), "No space left on device")


# ------------------------------------------------------------------ item 2: an unwritable output directory


def test_an_output_directory_below_a_file_is_refused_before_the_first_step(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("not a directory")
    r = vesph("run", "sod", "--out", f / "sub", "--quiet")
    assert r.returncode == 4, r.stderr
    one_line_error(r, str(f / "sub"), "not writable")
    assert f.read_text() == "not a directory"


def test_a_read_only_output_directory_is_refused_before_the_first_step(tmp_path):
    cmd = shlex.join([sys.executable, "-m", "vesph.cli", "run", "sod", "--out", str(tmp_path / "mnt" / "run"),
                      "--quiet"])
    r, _ = _in_private_mount(tmp_path, "ro,size=100k", f"{cmd}; echo rc=$?")
    assert "rc=4" in r.stdout, (r.stdout, r.stderr)
    one_line_error(r, str(tmp_path / "mnt" / "run"), "not writable", "Read-only file system")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a directory without write permission")
def test_a_directory_without_write_permission_is_refused(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    try:
        r = vesph("run", "sod", "--out", d, "--quiet")
    finally:
        d.chmod(0o700)
    assert r.returncode == 4
    one_line_error(r, str(d), "not writable")


# ------------------------------------------------------------------ item 3: an existing --out


def test_an_earlier_runs_output_is_refused_and_left_as_it_was(tmp_path):
    # the reproduction: a kh run, then sod into the same directory deleted kh's output
    out = tmp_path / "r"
    r = vesph("run", "kh", "--set", "problem.resolution=16", "--set", "time.end=0.05", "--checkpoint-every", "5",
              "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    before = listing(out)
    assert any(k.startswith("checkpoints/") for k in before) and "kh.png" in before
    r = vesph("run", "sod", "--out", out, "--set", "time.max_steps=5", "--quiet")
    assert r.returncode == 2
    one_line_error(r, str(out), "earlier run", "kh", "--overwrite")
    assert listing(out) == before


def test_overwrite_replaces_every_file_of_the_earlier_run(tmp_path):
    out = tmp_path / "r"
    assert vesph("run", "sod", "--set", "problem.resolution=40", "--checkpoint-every", "20", "--out", out,
                 "--quiet").returncode == 0
    assert {"sod.png", "errors.json", "steps.csv"} <= set(listing(out))
    r = vesph("run", "kh", "--set", "problem.resolution=16", "--set", "time.end=0.02", "--set", "output.snapshots=2",
              "--set", "output.plot=false", "--out", out, "--overwrite", "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(listing(out)) == ["parameters_used.yml", "snapshot_0000.hdf5", "snapshot_0001.hdf5",
                                    "snapshot_0002.hdf5", "steps.csv"]
    with h5py.File(out / "snapshot_0002.hdf5") as f:
        assert f["Header"].attrs["Dimension"][0] == 2


def test_overwrite_deletes_nothing_when_the_new_run_fails_to_start(tmp_path, sod_ic_file):
    out = tmp_path / "r"
    assert vesph("run", "sod", *SMALL, "--set", "output.snapshots=2", "--out", out).returncode == 0
    before = listing(out)

    def duplicate(a):
        a["positions"][5] = a["positions"][4]

    r = vesph("run", sod_ic_file(duplicate), "--set", "hydro.gamma=1.4", "--out", out, "--overwrite", "--quiet")
    assert r.returncode == 2
    assert listing(out) == before


def test_overwrite_deletes_nothing_when_the_first_snapshot_cannot_be_written(tmp_path):
    out = tmp_path / "r"
    assert vesph("run", "sod", *SMALL, "--set", "output.snapshots=2", "--out", out).returncode == 0
    before = listing(out)
    # the default resolution's snapshot (91 kB) is over the limit, the earlier run's (42 kB) under it
    r = vesph("run", "sod", "--set", "output.plot=false", "--out", out, "--overwrite", "--quiet", limit_kib=60)
    assert r.returncode == 4, r.stderr[-2000:]
    one_line_error(r, str(out / "snapshot_0000.hdf5"))
    assert listing(out) == before


# ------------------------------------------------------------------ item 4: a truncated newest checkpoint


def whole_and_cut_runs(tmp_path):
    """A finished sod run with checkpoints every 20 steps, and the same run stopped by
    time.max_steps at step 45 (checkpoints at 40 and 45)."""
    args = ["run", "sod", *SMALL, "--checkpoint-every", "20"]
    whole = tmp_path / "whole"
    assert vesph(*args, "--out", whole).returncode == 0
    out = tmp_path / "cut"
    assert vesph(*args, "--out", out, "--set", "time.max_steps=45").returncode == 3
    return whole, out


def test_a_truncated_newest_checkpoint_falls_back_to_the_previous_one_with_a_warning(tmp_path):
    whole, out = whole_and_cut_runs(tmp_path)
    old, newest = sorted((out / "checkpoints").glob("checkpoint_*.hdf5"))
    assert newest.name == "checkpoint_0000000045.hdf5"
    with open(newest, "r+b") as f:
        f.truncate(newest.stat().st_size // 3)
    # a named checkpoint file that cannot be read: an error naming it
    r = vesph("run", "--resume", newest, "--quiet")
    assert r.returncode == 2
    one_line_error(r, str(newest), "cannot be read")
    # the directory: falls back to the one before, and says so
    r = vesph("run", "--resume", out, "--quiet", "--set", "time.max_steps=1000")
    assert r.returncode == 0, r.stderr
    warning = [l for l in r.stderr.splitlines() if l.startswith("vesph: warning:") and "checkpoint" in l]
    assert warning and str(newest) in warning[0] and str(old) in warning[0], r.stderr
    assert_same_particles(out / "snapshot_0010.hdf5", whole / "snapshot_0010.hdf5")
    assert newest.name not in {p.name for p in (out / "checkpoints").iterdir()}   # the unreadable one is pruned


def test_resume_accepts_a_checkpoint_file(tmp_path):
    whole, out = whole_and_cut_runs(tmp_path)
    first = sorted((out / "checkpoints").glob("checkpoint_*.hdf5"))[0]
    assert first.name == "checkpoint_0000000040.hdf5"
    r = vesph("run", "--resume", first, "--quiet", "--set", "time.max_steps=1000")
    assert r.returncode == 0, r.stderr
    assert_same_particles(out / "snapshot_0010.hdf5", whole / "snapshot_0010.hdf5")


# ------------------------------------------------------------------ item 5: time.max_steps


def test_max_steps_writes_a_checkpoint_and_exits_3_and_the_run_continues(tmp_path):
    whole = tmp_path / "whole"
    assert vesph("run", "sod", *SMALL, "--out", whole).returncode == 0
    out = tmp_path / "cut"
    r = vesph("run", "sod", *SMALL, "--out", out, "--set", "time.max_steps=25")
    assert r.returncode == 3
    line = one_line_error(r, "time.max_steps = 25", "--resume", str(out))
    assert "checkpoint_0000000025.hdf5" in line
    assert (out / "checkpoints" / "checkpoint_0000000025.hdf5").is_file()
    r = vesph("run", "--resume", out, "--set", "time.max_steps=1000", "--quiet")
    assert r.returncode == 0, r.stderr
    for k in range(11):
        assert_same_particles(out / f"snapshot_{k:04d}.hdf5", whole / f"snapshot_{k:04d}.hdf5")
    from vesph.errors import EXIT_CODES

    assert "max_steps" in EXIT_CODES[3]
