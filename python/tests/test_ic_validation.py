"""Initial conditions that are inconsistent get a one-line error naming what is wrong (issue 16, item 11)."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from vesph.cli import main


def run_ic(path, out, capsys, *extra):
    code = main(["run", str(path), "--set", "hydro.gamma=1.4", "--set", "time.end=0.01", "--set", "output.plot=false",
                 "--out", str(out), "--quiet", *extra])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("count", ["NumPart_Total", "NumPart_ThisFile"])
def test_header_particle_counts_that_do_not_match_the_data_are_refused(count, sod_ic_file, tmp_path, capsys):
    ic = sod_ic_file()
    with h5py.File(ic, "r+") as f:
        f["Header"].attrs[count] = np.array([100, 0, 0, 0, 0, 0], dtype=np.uint64)
    code, err = run_ic(ic, tmp_path / "o", capsys)
    assert code == 2
    assert f"Header/{count}" in err and "100" in err and "112" in err and str(ic) in err, err
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").glob("snapshot_*"))


def test_duplicate_particle_ids_are_refused(sod_ic_file, tmp_path, capsys):
    def same_id(a):
        a["ids"][9] = a["ids"][3]

    ic = sod_ic_file(same_id)
    code, err = run_ic(ic, tmp_path / "o", capsys)
    assert code == 2
    assert "ParticleIDs" in err and "not unique" in err and "ID 3" in err and str(ic) in err, err


@pytest.mark.parametrize("dim", [1, 2])
def test_duplicate_positions_are_named_not_blamed_on_the_h_iteration(dim, tmp_path, capsys):
    from vesph.errors import InputError
    from vesph.simulation import Simulation

    n = 40
    if dim == 1:
        x = ((np.arange(n) + 0.5) / n)[:, None]
    else:
        g = (np.arange(8) + 0.5) / 8
        x = np.array([(a, b) for a in g for b in g])
        n = len(x)
    x[7] = x[6]
    with pytest.raises(InputError) as e:
        Simulation(x, np.zeros_like(x), np.full(n, 1.0 / n), np.ones(n), 1.0, gamma=1.4)
    msg = str(e.value)
    assert "particles 6 and 7" in msg and "same position" in msg and "h_max_iterations" not in msg, msg


def test_duplicate_positions_in_a_1d_ic_file_are_refused(sod_ic_file, tmp_path, capsys):
    def duplicate(a):
        a["positions"][5] = a["positions"][4]

    code, err = run_ic(sod_ic_file(duplicate), tmp_path / "o", capsys)
    assert code == 2
    assert "particles 4 and 5" in err and "same position" in err and "h_max_iterations" not in err, err


def test_an_hdf5_file_as_the_parameter_file_is_run_as_initial_conditions(sod_ic_file, tmp_path, capsys):
    code, err = run_ic(sod_ic_file(), tmp_path / "o", capsys)
    assert code == 0, err
    assert "utf-8" not in err
    with h5py.File(tmp_path / "o" / "snapshot_0010.hdf5") as f:
        assert f["Header"].attrs["Time"][0] == 0.01
        assert f["Parameters"].attrs["initial_conditions.file"] == str(tmp_path / "ic.hdf5")


def test_a_binary_file_as_parameters_is_refused_clearly(sod_ic_file, tmp_path):
    from vesph.params import ParameterError, load_params

    with pytest.raises(ParameterError, match="not a YAML parameter file"):
        load_params(path=sod_ic_file())
    junk = tmp_path / "junk.yml"
    junk.write_bytes(b"\x89\xff\x00garbage")
    r = subprocess.run([sys.executable, "-m", "vesph.cli", "run", str(junk), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 2 and "not a YAML parameter file" in r.stderr and "codec" not in r.stderr, r.stderr
