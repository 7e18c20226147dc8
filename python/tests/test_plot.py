"""vesph plot / vesph movie and the numpy SPH interpolation behind them."""

import numpy as np
import pytest

import vesph
from vesph.cli import main
from vesph.plot import KERNELS, Kernel, interpolate_map, snapshot_map
from vesph.snapshot import read_snapshot


def lattice(n, dim):
    g = (np.arange(n) + 0.5) / n
    return np.stack(np.meshgrid(*[g] * dim, indexing="ij"), axis=-1).reshape(-1, dim)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Short 1-D and 2-D Sod runs, two snapshots each, through the CLI."""
    out = {}
    for dim, res in ((1, 100), (2, 16)):
        d = tmp_path_factory.mktemp(f"sod{dim}")
        assert main(["run", "sod", "--dim", str(dim), "--set", f"problem.resolution={res}", "--set", "time.end=0.02",
                     "--set", "output.snapshots=2", "--set", "output.plot=false", "--out", str(d), "--quiet"]) == 0
        out[dim] = d
    return out


def test_kernels_match_the_engine_and_integrate_to_one():
    from vesph import _engine

    for name in KERNELS:
        for dim in (1, 2, 3):
            k = Kernel(name, dim)
            e = _engine.Engine(dim, np.full((1, dim), 0.5), np.zeros((1, dim)), np.ones(1), np.ones(1), [0.0] * dim,
                               [1.0] * dim, [True] * dim, settings={"hydro.kernel": name})
            assert abs(k.gamma - e.support_ratio) < 1e-12, (name, dim)
            r = np.linspace(0.0, k.gamma, 20001)
            shell = {1: 2.0 + 0 * r, 2: 2 * np.pi * r, 3: 4 * np.pi * r**2}[dim]
            assert abs(np.trapezoid(shell * k.w(r, 1.0), r) - 1.0) < 1e-6
            assert k.w(k.gamma * 1.0001, 1.0) == 0.0
    k = Kernel("wendland-c2", 3)
    big_r = np.linspace(0.0, k.gamma, 4001)
    assert abs(np.trapezoid(2 * np.pi * big_r * k.column(big_r, 1.0), big_r) - 1.0) < 1e-4


def test_a_uniform_lattice_interpolates_to_a_flat_map():
    pos = lattice(40, 2)
    sim = vesph.Simulation(pos, np.zeros_like(pos), 1.0 / len(pos), 1.0, 1.0)
    p = sim.particles
    m = interpolate_map(p.positions, p.densities, p.volumes, p.smoothing_lengths, [0, 0], [1, 1], [True, True],
                        resolution=128)
    assert m.shape == (128, 128)
    assert np.all(np.abs(m / p.densities.mean() - 1.0) < 0.01), (m.min(), m.max())
    # Shepard normalisation makes a constant field exact
    flat = interpolate_map(p.positions, np.full(len(pos), 3.0), p.volumes, p.smoothing_lengths, [0, 0], [1, 1],
                           [True, True], resolution=64, normalise=True)
    np.testing.assert_allclose(flat, 3.0, rtol=1e-12)


def test_3d_slice_and_projection_of_a_uniform_lattice():
    n = 12
    pos = np.concatenate([lattice(n, 3), lattice(n, 3) + [0.0, 0.0, 1.0]])   # a cubic lattice in [0,1)^2 x [0,2)
    sim = vesph.Simulation(pos, np.zeros_like(pos), 2.0 / len(pos), 1.0, [1.0, 1.0, 2.0])
    p = sim.particles
    args = (p.positions, p.densities, p.volumes, p.smoothing_lengths, [0, 0, 0], [1, 1, 2], [True] * 3)
    rho = p.densities.mean()
    s = interpolate_map(*args, mode="slice", resolution=32)
    assert np.all(np.abs(s / rho - 1) < 0.02), (s.min(), s.max())
    col = interpolate_map(*args, mode="projection", resolution=32)
    assert np.all(np.abs(col / (2.0 * rho) - 1) < 0.02), (col.min(), col.max())   # column = rho L_z


def test_plot_of_a_1d_and_a_2d_snapshot_writes_pngs(runs, tmp_path, capsys):
    one = tmp_path / "one.png"
    assert main(["plot", str(runs[1] / "snapshot_0002.hdf5"), "--out", str(one)]) == 0
    assert one.stat().st_size > 10_000 and one.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for field in ("P", "v", "V"):
        assert main(["plot", str(runs[2] / "snapshot_0002.hdf5"), "--field", field, "--resolution", "64"]) == 0
        png = runs[2] / f"snapshot_0002_{field}.png"
        assert png.stat().st_size > 5_000
    assert main(["plot", str(tmp_path / "missing.hdf5")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_the_2d_map_agrees_with_the_particles(runs):
    s = read_snapshot(runs[2] / "snapshot_0002.hdf5")
    m = snapshot_map(s, "rho", resolution=128)
    x = s["positions"]
    inside = np.abs(x[:, 0] + 0.5) < 0.3          # the undisturbed left state
    assert abs(np.nanmean(m[16:48]) / s["densities"][inside].mean() - 1) < 0.01


def test_movie_writes_a_gif(runs, tmp_path):
    out = tmp_path / "m.gif"
    assert main(["movie", str(runs[2]), "--out", str(out), "--resolution", "48"]) == 0
    data = out.read_bytes()
    assert data[:6] in (b"GIF89a", b"GIF87a") and len(data) > 5_000
    assert main(["movie", str(runs[1]), "--field", "P"]) == 0
    assert (runs[1] / "movie_P.gif").exists()
    assert main(["movie", str(tmp_path)]) == 2
