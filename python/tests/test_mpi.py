"""MPI runs (an engine built with the cargo feature `mpi`, docs/mpi.md) against
the serial run: 3-D Sod, 2-D Kelvin-Helmholtz and a periodic strip narrower
than two supports (particles neighbour their own images, one SOR cell spans
its height) on 2 and 4 ranks (4 oversubscribed on 2 cores), for every scheme,
past the re-sort at step 32 where particles migrate between ranks; and a
restart under MPI; and individual time steps on several ranks.

Every neighbour sum runs in one order on any decomposition (cells on a frame
all ranks share, each listing its particles by ID: crates/vesph-core/src/cells.rs),
and the volume scheme's SOR sweeps a cell shared by several ranks whole on
each of them in ID order, so the runs match the serial run bit for bit. The
exception is the volume scheme's CG option, whose dot products are sums over
ranks: it agrees to round-off on Kelvin-Helmholtz; on 3-D Sod CG stopped at
the tolerance amplifies any round-off about eightfold per step, serial runs
included (docs/mpi.md), so no decomposition can match it there.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vesph import _engine

HERE = Path(__file__).parent
CASE = str(HERE / "mpi_case.py")
HAVE_MPI = _engine.mpi_compiled() and shutil.which("mpirun") is not None
if not HAVE_MPI and os.environ.get("CI"):
    # CI builds the engine with MPI (.ci/run): a skipped MPI suite there is a failure
    raise RuntimeError("CI must build vesph with MPI (pip install . -C build-args=--features=mpi) and install mpirun")
pytestmark = pytest.mark.skipif(not HAVE_MPI, reason="engine built without the mpi feature, or no mpirun")

STEPS = 34  # past the re-sort (and migration) at step 32
CASES = {"sod-3d": ("sod", 3, 12), "kh-2d": ("kh", 2, 32), "strip-2d": ("strip", 2, 48)}
FIELDS = ("positions", "velocities", "internal_energies", "smoothing_lengths", "densities", "volumes")


def env():
    # os.environ, not the C-level environment: an MPI singleton in this process leaves
    # PMIx variables there that would confuse a nested mpirun
    e = dict(os.environ)
    e.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1",
             RAYON_NUM_THREADS="1")
    return e


def launch(ranks, case, scheme, out, extra_env=None):
    problem, dim, res = CASES[case]
    args = [str(problem), str(dim), str(res), scheme, str(STEPS), str(out)]
    if ranks:
        cmd = ["mpirun", "-n", str(ranks), "--bind-to", "none", sys.executable, CASE, *args]
    else:
        cmd = [sys.executable, CASE, *args]
    e = env()
    e.update(extra_env or {})
    r = subprocess.run(cmd, capture_output=True, text=True, env=e, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return np.load(out)


_serial = {}


def serial(case, scheme, tmp_path):
    if (case, scheme) not in _serial:
        _serial[case, scheme] = launch(0, case, scheme, tmp_path / f"serial-{case}-{scheme}.npz")
    return _serial[case, scheme]


def assert_same_bits(a, b):
    """The time, the conserved totals and every field of two runs are equal bit for bit."""
    assert np.array_equal(a["ids"], b["ids"])
    for k in ("time", "totals", *FIELDS):
        assert a[k].tobytes() == b[k].tobytes(), f"{k} differs by up to {float(np.abs(a[k] - b[k]).max()):.3e}"


def worst_difference(a, b):
    """The largest relative difference of the time and of any field (over its largest value)."""
    assert np.array_equal(a["ids"], b["ids"])
    return max(abs(float(a["time"]) / float(b["time"]) - 1),
               *(float(np.abs(a[k] - b[k]).max() / np.abs(a[k]).max()) for k in FIELDS))


@pytest.mark.parametrize("ranks", [2, 4])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("scheme", ["ssph", "disph", "pa", "volume"])
def test_mpi_run_matches_the_serial_run(scheme, case, ranks, tmp_path):
    ref = serial(case, scheme, tmp_path)
    got = launch(ranks, case, scheme, tmp_path / "mpi.npz")
    assert_same_bits(ref, got)


@pytest.mark.parametrize("ranks", [2, 4])
def test_volume_scheme_with_cg_matches_the_serial_run(ranks, tmp_path):
    ref = serial("kh-2d", "volume:cg", tmp_path)
    got = launch(ranks, "kh-2d", "volume:cg", tmp_path / "mpi.npz")
    assert worst_difference(ref, got) < 1e-10


INDIVIDUAL = {"INDIVIDUAL_STEPS": "1"}


@pytest.mark.parametrize("ranks", [2, 4])
@pytest.mark.parametrize("scheme,case", [("disph", "kh-2d"), ("pa", "kh-2d"), ("pa", "sod-3d")])
def test_the_lagrangian_laws_under_mpi_match_the_serial_run(scheme, case, ranks, tmp_path):
    # each kernel at its own h, with the grad-h terms (disph's f, pa's psi (F50)) crossing the ranks as ghosts
    law = {"LAGRANGIAN_LAW": "1"}
    ref = launch(0, case, scheme, tmp_path / "serial.npz", law)
    got = launch(ranks, case, scheme, tmp_path / "mpi.npz", law)
    assert worst_difference(ref, serial(case, scheme, tmp_path)) > 1e-6  # the law does act
    assert_same_bits(ref, got)


@pytest.mark.parametrize("ranks", [2, 4])
@pytest.mark.parametrize("scheme", ["ssph", "disph", "pa"])
def test_conduction_and_the_viscosity_switch_under_mpi_match_the_serial_run(scheme, ranks, tmp_path):
    # each particle's alpha and the conduction of its neighbours' energy cross the ranks as ghosts
    switches = {"DISSIPATION_SWITCHES": "1"}
    ref = launch(0, "sod-3d", scheme, tmp_path / "serial.npz", switches)
    got = launch(ranks, "sod-3d", scheme, tmp_path / "mpi.npz", switches)
    plain = launch(0, "sod-3d", scheme, tmp_path / "plain.npz")
    assert worst_difference(ref, plain) > 1e-6  # the switches do act
    assert_same_bits(ref, got)


@pytest.mark.parametrize("ranks", [2, 4])
@pytest.mark.parametrize("scheme,case", [("ssph", "sod-3d"), ("disph", "sod-3d"), ("volume", "sod-3d"),
                                         ("pa", "strip-2d")])
def test_individual_steps_under_mpi_match_the_serial_run(scheme, case, ranks, tmp_path):
    # 34 cycles through the time bins, with the limiter's wake-ups crossing ranks
    ref = launch(0, case, scheme, tmp_path / "serial.npz", INDIVIDUAL)
    got = launch(ranks, case, scheme, tmp_path / "mpi.npz", INDIVIDUAL)
    n = len(ref["ids"])
    # the particles took different bins: fewer updates than all of them at every bin boundary
    # (on Sod 15-33% fewer; pa, which stalls on Sod with individual steps, runs the strip: 0.6% fewer)
    assert ref["updates"] < (1.0 if case == "strip-2d" else 0.9) * n * ref["boundaries"]
    assert got["updates"] == ref["updates"]  # the same bins, particle for particle
    assert_same_bits(ref, got)


@pytest.mark.parametrize("extra", [{}, INDIVIDUAL, {"DISTRIBUTED_CHECKPOINT": "1"}],
                         ids=["global-steps", "individual-steps", "distributed-checkpoint"])
def test_restart_under_mpi_continues_the_run(extra, tmp_path):
    ref = launch(2, "sod-3d", "disph", tmp_path / "straight.npz", extra)
    got = launch(2, "sod-3d", "disph", tmp_path / "resumed.npz",
                 {"CHECKPOINT_AT": "20", "CHECKPOINT_DIR": str(tmp_path / "ck"), **extra})
    assert_same_bits(ref, got)
    if extra.get("DISTRIBUTED_CHECKPOINT"):
        from vesph.checkpoint import latest_checkpoint, read_checkpoint

        master = latest_checkpoint(tmp_path / "ck")
        assert sorted(p.name for p in master.parent.iterdir()) == [
            master.name.replace(".hdf5", f".{r}.hdf5") for r in range(2)] + [master.name]
        assert len(read_checkpoint(master)["state"]["id"]) == len(ref["ids"])
        master.with_name(master.name.replace(".hdf5", ".1.hdf5")).unlink()
        with pytest.raises(ValueError, match="rank file .*missing"):
            read_checkpoint(master)


def test_strong_scaling_bench_runs_one_box_on_one_and_two_ranks():
    cmd = [sys.executable, "-m", "vesph.cli", "bench", "--ranks", "1,2", "--n", "4096", "--steps", "1",
           "--schemes", "disph", "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    import json

    by_ranks = json.loads(r.stdout)["disph"]
    assert [by_ranks[k]["ranks"] for k in ("1", "2")] == [1, 2]
    assert by_ranks["1"]["N"] == by_ranks["2"]["N"] == 16**3
    assert by_ranks["1"]["speed_up"] == 1.0 and by_ranks["2"]["speed_up"] > 0


def test_vesph_run_under_mpirun_writes_one_snapshot_set(tmp_path):
    out = tmp_path / "run"
    cmd = ["mpirun", "-n", "2", "--bind-to", "none", sys.executable, "-m", "vesph.cli", "run", "sod",
           "--set", "problem.resolution=100", "--set", "output.snapshots=2", "--set", "output.plot=false",
           "--out", str(out), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count("L1 errors") == 1 and "on 2 MPI ranks" in r.stdout  # rank 0 reports, once
    import h5py

    with h5py.File(out / "snapshot_0002.hdf5") as f:
        ids = f["PartType0/ParticleIDs"][()]
        assert len(ids) == f["Header"].attrs["NumPart_Total"][0] and np.all(np.diff(ids.astype(np.int64)) > 0)


def test_distributed_snapshots_read_as_the_gathered_file(tmp_path):
    """output.distributed: a file per rank and a master file of virtual datasets, which h5py,
    vesph and swiftsimio read as one file equal, particle for particle, to the gathered one."""
    import h5py
    import swiftsimio

    from vesph.snapshot import rank_file, read_snapshot

    def run(out, distributed):
        cmd = ["mpirun", "-n", "2", "--bind-to", "none", sys.executable, "-m", "vesph.cli", "run", "kh",
               "--set", "problem.resolution=16", "--set", "time.end=0.05", "--set", "output.snapshots=1",
               "--set", f"output.distributed={str(distributed).lower()}", "--out", str(out), "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]

    run(tmp_path / "one", False)
    run(tmp_path / "dist", True)
    master = tmp_path / "dist" / "snapshot_0001.hdf5"
    counts = []
    for r in range(2):
        with h5py.File(rank_file(master, r)) as f:
            counts.append(int(f["Header"].attrs["NumPart_ThisFile"][0]))
            assert f["Header"].attrs["NumFilesPerSnapshot"][0] == 2
    with h5py.File(master) as f:
        assert f["PartType0/Coordinates"].is_virtual
        assert f["Header"].attrs["NumPart_Total"][0] == sum(counts) and min(counts) > 0
    a, b = read_snapshot(tmp_path / "one" / "snapshot_0001.hdf5"), read_snapshot(master)
    assert len(a["ids"]) == sum(counts)
    oa, ob = np.argsort(a["ids"]), np.argsort(b["ids"])
    for k in ("positions", "velocities", "densities", "internal_energies", "ids"):
        assert np.array_equal(a[k][oa], b[k][ob]), k
    gas = swiftsimio.load(str(master)).gas
    assert np.array_equal(np.sort(np.asarray(gas.particle_ids)), np.sort(a["ids"]))
    rank_file(master, 1).unlink()  # HDF5 would read zeros for it: vesph refuses
    with pytest.raises(ValueError, match="rank file .*missing"):
        read_snapshot(master)


EVRARD = ("evrard", 3, 16)  # 2176 particles


def relative_errors(a, b):
    """|a - b| / |b| per particle, for (N, 3) fields."""
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


@pytest.mark.parametrize("ranks", [2, 4])
def test_self_gravity_on_several_ranks_matches_the_serial_field_to_the_force_accuracy(ranks, tmp_path,
                                                                                     monkeypatch):
    # gravity alone (the hydrodynamic forces off) on the Evrard sphere: each rank's tree walked with the
    # others' local essential trees, at the first pass (the geometric criterion) and after 3 steps
    # (the relative criterion against the last accelerations)
    monkeypatch.setitem(CASES, "evrard-3d", EVRARD)
    alone = {"GRAVITY_ONLY": "1"}
    for steps in (0, 3):
        monkeypatch.setattr(sys.modules[__name__], "STEPS", steps)
        ref = launch(0, "evrard-3d", "disph", tmp_path / f"serial-{steps}.npz", alone)
        got = launch(ranks, "evrard-3d", "disph", tmp_path / f"mpi-{steps}.npz", alone)
        field = dict(g=1.0, softening=0.01, opening_angle=0.0)
        exact, _, _, _ = _engine.gravity_field(ref["positions"], ref["masses"], **field)
        exact_here, phi, _, _ = _engine.gravity_field(got["positions"], got["masses"], **field)
        serial_error = np.percentile(relative_errors(ref["accelerations"], exact), 99)
        mpi_error = np.percentile(relative_errors(got["accelerations"], exact_here), 99)
        # (after 3 steps the positions differ by ~1e-7: the forces differed)
        difference = np.percentile(relative_errors(got["accelerations"], ref["accelerations"]), 99)
        if steps == 0:
            # issue 17's force accuracy at the default opening angle: the 99th percentile below 1e-3
            assert serial_error < 1e-3 and mpi_error < 1e-3, (serial_error, mpi_error)
        # the decomposition moves the field by less than the tree's own error
        assert difference < serial_error, (steps, difference, serial_error)
        assert float(np.abs(got["potentials"] - phi).max()) < 1e-3 * float(np.abs(phi).max())


@pytest.mark.parametrize("extra", [{}, INDIVIDUAL], ids=["global-steps", "individual-steps"])
def test_the_evrard_collapse_on_two_ranks_follows_the_serial_run(extra, tmp_path, monkeypatch):
    # gravity and hydrodynamics, 20 steps (or cycles through the time bins): the same bits on 1 and
    # 2 threads per rank, and the serial run's state to the force accuracy
    monkeypatch.setitem(CASES, "evrard-3d", EVRARD)
    monkeypatch.setattr(sys.modules[__name__], "STEPS", 20)
    ref = launch(0, "evrard-3d", "disph", tmp_path / "serial.npz", extra)
    got = launch(2, "evrard-3d", "disph", tmp_path / "mpi.npz", extra)
    twice = launch(2, "evrard-3d", "disph", tmp_path / "threads.npz", {**extra, "THREADS": "2"})
    assert_same_bits(got, twice)
    assert float(got["time"]) == pytest.approx(float(ref["time"]), rel=1e-4)
    # speeds after 20 steps from rest: the serial run's, to the force accuracy (1e-3 of the largest)
    dv = np.linalg.norm(got["velocities"] - ref["velocities"], axis=1).max()
    assert dv < 1e-3 * np.linalg.norm(ref["velocities"], axis=1).max(), dv
