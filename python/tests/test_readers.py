"""vesph snapshots read by swiftsimio and yt, and GADGET/SWIFT initial conditions read by vesph.

The reading code mirrors docs/reading-output.md.
"""

import h5py
import numpy as np
import pytest

from vesph.snapshot import SnapshotError, read_snapshot, write_snapshot


@pytest.fixture(scope="module")
def snap2d(tmp_path_factory):
    """A short 2-D Sod run (box [-1, 1) x [0, 1)) written by Simulation.write_snapshot."""
    import vesph

    sim = vesph.Simulation.from_problem("sod", dim=2, resolution=16)
    sim.run(until=0.01)
    path = sim.write_snapshot(tmp_path_factory.mktemp("snap") / "snapshot_0001.hdf5")
    return path, sim


def _by_id(arrays, key):
    return arrays[key][np.argsort(arrays["ids"])]


def test_h5py_reads_the_swift_layout(snap2d):
    path, sim = snap2d
    with h5py.File(path, "r") as f:
        header = f["Header"].attrs
        time = header["Time"][0]
        dim = int(header["Dimension"][0])
        pos = f["PartType0/Coordinates"][:, :dim] + header["CoordinateOffset"][:dim]
        rho = f["PartType0/Densities"][:]
        scheme = f["HydroScheme"].attrs["Scheme"]
        gamma = f["Parameters"].attrs["hydro.gamma"]
        assert header["Code"] == b"SWIFT" and header["CodeName"] == "vesph"
        stored, box = f["PartType0/Coordinates"][:, :2], header["BoxSize"][:2]
        assert np.all(stored >= 0) and np.all(stored < box)
        assert f["PartType0/Densities"].attrs["U_L exponent"][0] == -2.0    # mass per area in 2-D
    assert time == sim.time and dim == 2 and scheme == "disph" and gamma == 1.4
    np.testing.assert_allclose(pos, _by_id(sim.particles, "positions"), atol=1e-14)
    np.testing.assert_array_equal(rho, _by_id(sim.particles, "densities"))
    s = read_snapshot(path)
    np.testing.assert_allclose(s["positions"], pos, atol=1e-15)
    np.testing.assert_array_equal(s["box_lo"], sim.problem.box_lo)
    np.testing.assert_array_equal(s["box_hi"], sim.problem.box_hi)
    assert s["scheme"] == "disph" and s["params"]["problem.name"] == "sod"


def test_swiftsimio_reads_a_vesph_snapshot(snap2d):
    swiftsimio = pytest.importorskip("swiftsimio")
    path, sim = snap2d
    data = swiftsimio.load(str(path))
    meta = data.metadata
    assert meta.n_gas == len(sim) == meta.num_part[0]
    assert int(meta.dimension) == 2
    np.testing.assert_allclose(meta.boxsize.to_value("cm")[:2], sim.problem.box_hi - sim.problem.box_lo)
    assert abs(float(meta.time.to_value("s")) - sim.time) < 1e-15
    assert meta.cosmology is None and meta.scale_factor == 1.0
    assert meta.run_name == "sod"
    rho = data.gas.densities
    assert str(rho.units) == "g/cm**2"
    np.testing.assert_array_equal(rho.to_value("g/cm**2"), _by_id(sim.particles, "densities"))
    coords = data.gas.coordinates.to_value("cm")
    np.testing.assert_allclose(coords[:, :2] + sim.problem.box_lo, _by_id(sim.particles, "positions"), atol=1e-14)
    np.testing.assert_array_equal(data.gas.particle_ids.value, np.sort(sim.particles.ids))
    np.testing.assert_array_equal(data.gas.smoothing_lengths.value, _by_id(sim.particles, "smoothing_lengths"))
    # DISPH's weight is the internal energy U = m u
    assert data.gas.weights.units == data.gas.masses.units * data.gas.internal_energies.units


def test_yt_reads_a_vesph_snapshot(snap2d):
    yt = pytest.importorskip("yt")
    from vesph.snapshot import yt_load

    path, sim = snap2d
    ds = yt_load(path)
    assert ds.dimensionality == 2
    np.testing.assert_allclose(ds.domain_right_edge.to_value("code_length")[:2],
                               sim.problem.box_hi - sim.problem.box_lo)
    np.testing.assert_allclose(ds.domain_left_edge.to_value("code_length"), 0.0)
    assert abs(float(ds.current_time.to_value("code_time")) - sim.time) < 1e-15
    ad = ds.all_data()
    ids = ad["PartType0", "ParticleIDs"].value.astype(np.int64)
    order = np.argsort(ids)
    rho = ad["gas", "density"].to_value("code_mass/code_length**3")[order]
    assert len(rho) == len(sim)
    np.testing.assert_array_equal(rho, _by_id(sim.particles, "densities"))
    x = ad["PartType0", "Coordinates"].to_value("code_length")[order, :2] + sim.problem.box_lo
    np.testing.assert_allclose(x, _by_id(sim.particles, "positions"), atol=1e-14)
    # once the vesph frontend is registered, plain yt.load picks it too
    assert type(yt.load(str(path))).__name__ == "VesphSwiftDataset"


def test_coordinates_are_shifted_into_the_box_and_restored(tmp_path):
    rng = np.random.default_rng(3)
    n = 50
    lo, hi = np.array([-1.0, 2.0]), np.array([1.0, 2.5])
    pos = lo + rng.random((n, 2)) * (hi - lo)
    pos[0] = np.nextafter(hi, lo)          # pos - lo rounds up to the box size
    arrays = {"positions": pos, "velocities": np.zeros((n, 2)), "masses": np.ones(n),
              "internal_energies": np.ones(n), "ids": np.arange(n, dtype=np.uint64)}
    path = write_snapshot(tmp_path / "s.hdf5", arrays, time=0.5, dim=2, box_lo=lo, box_hi=hi,
                          periodic=[True, True], scheme="ssph", kernel="cubic", gamma=1.4)
    with h5py.File(path, "r") as f:
        stored = f["PartType0/Coordinates"][:, :2]
        assert np.all(stored >= 0) and np.all(stored < hi - lo)
        assert list(f["Header"].attrs["BoxLow"][:2]) == [-1.0, 2.0]
    s = read_snapshot(path)
    assert s["dim"] == 2 and s["time"] == 0.5
    np.testing.assert_allclose(s["positions"], pos, atol=1e-15)
    assert np.all(s["positions"] >= lo) and np.all(s["positions"] < hi)
    np.testing.assert_array_equal(s["box_lo"], lo)
    np.testing.assert_array_equal(s["box_hi"], hi)


def _gadget_ic(path, *, box=1.0, masses=True, names=("InternalEnergy", "SmoothingLength"), n=64, extra=None):
    """A hand-made GADGET/SWIFT-style IC: no Dimension, no vesph attributes, singular dataset names."""
    rng = np.random.default_rng(0)
    size = np.broadcast_to(np.asarray(box, float), (3,))
    with h5py.File(path, "w") as f:
        h = f.create_group("Header")
        h.attrs["BoxSize"] = box
        h.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
        h.attrs["NumPart_Total"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
        h.attrs["MassTable"] = np.array([0.0 if masses else 0.5, 0, 0, 0, 0, 0])
        h.attrs["Time"] = 0.0
        h.attrs["Flag_Entropy_ICs"] = 0
        h.attrs["NumFilesPerSnapshot"] = 1
        for k, v in (extra or {}).items():
            h.attrs[k] = v
        g = f.create_group("PartType0")
        g["Coordinates"] = rng.random((n, 3)) * size
        g["Velocities"] = np.zeros((n, 3), dtype=np.float32)
        if masses:
            g["Masses"] = np.full(n, 0.25)
        g[names[0]] = np.full(n, 1.5)
        g[names[1]] = np.full(n, 0.3)
        g["ParticleIDs"] = np.arange(1, n + 1, dtype=np.uint64)
    return path


@pytest.mark.parametrize("box,masses,names", [
    (1.0, True, ("InternalEnergy", "SmoothingLength")),
    ([2.0, 1.0, 0.5], False, ("InternalEnergy", "SmoothingLength")),
    (np.array([3.0]), True, ("InternalEnergies", "SmoothingLengths")),
])
def test_gadget_style_initial_conditions_are_read(box, masses, names, tmp_path):
    path = _gadget_ic(tmp_path / "ic.hdf5", box=box, masses=masses, names=names)
    s = read_snapshot(path)
    assert s["dim"] == 3
    np.testing.assert_allclose(s["box_hi"] - s["box_lo"], np.broadcast_to(np.asarray(box, float).reshape(-1), (3,)))
    np.testing.assert_array_equal(s["box_lo"], 0.0)
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(s["positions"], f["PartType0/Coordinates"][()])
    assert s["positions"].shape == (64, 3) and s["velocities"].dtype == np.float64
    np.testing.assert_array_equal(s["masses"], 0.25 if masses else 0.5)
    np.testing.assert_array_equal(s["internal_energies"], 1.5)
    np.testing.assert_array_equal(s["smoothing_lengths"], 0.3)
    assert s["time"] == 0.0 and list(s["periodic"]) == [True] * 3


def test_a_gadget_style_ic_file_runs(tmp_path):
    from vesph.params import load_params
    from vesph.run import build_problem, make_engine

    path = _gadget_ic(tmp_path / "ic.hdf5", box=1.0, masses=False, n=200)
    params = load_params(overrides=[f"initial_conditions.file={path}"])
    problem = build_problem(params)
    engine = make_engine(problem, params)
    engine.step()
    assert engine.steps == 1 and len(engine) == 200


@pytest.mark.parametrize("extra,words", [
    ({"Flag_Entropy_ICs": 1}, "entropies"),
    ({"NumFilesPerSnapshot": 4}, "4 files"),
    ({"Dimension": 5}, "Dimension"),
    ({"BoxSize": -1.0}, "BoxSize"),
    ({"BoxSize": np.array([1.0, 2.0])}, "BoxSize"),
])
def test_unsupported_ic_files_are_refused_by_name(extra, words, tmp_path):
    path = _gadget_ic(tmp_path / "ic.hdf5", extra=extra)
    with pytest.raises(SnapshotError, match=words) as e:
        read_snapshot(path)
    assert str(path) in str(e.value)
