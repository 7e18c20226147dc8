"""The four schemes from the command line: diagnostics, logs, warnings and the comparison."""

import csv
import json

import h5py
import numpy as np
import pytest

from vesph.cli import main
from vesph.params import load_params
from vesph.problems import DEFAULTS
from vesph.run import run


def params(problem, *overrides):
    d = dict(DEFAULTS[problem], **{"problem.name": problem})
    return load_params(overrides=list(overrides), problem_defaults=d)


@pytest.mark.parametrize("scheme", ["pa", "volume"])
def test_solver_diagnostics_go_into_snapshot_headers_and_the_step_log(scheme, tmp_path):
    run(params("sod", f"scheme.name={scheme}", "problem.resolution=100", "output.snapshots=2",
               "output.plot=false"), out_dir=tmp_path, quiet=True)
    with h5py.File(tmp_path / "snapshot_0002.hdf5") as f:
        h = f["Header"].attrs
        assert h["SolverIterations"] >= 1
        assert 0.0 <= h["SolverResidual"] < 1e-3
        assert f["HydroScheme"].attrs["Scheme"] == scheme
    rows = list(csv.DictReader(open(tmp_path / "steps.csv")))
    assert len(rows) > 50
    assert all(int(r["solver_iterations"]) >= 1 for r in rows)
    assert all(float(r["solver_residual"]) < 1e-3 for r in rows)
    assert abs(float(rows[-1]["time"]) - 0.2) < 1e-12
    drift = [abs(float(r["energy_drift"])) for r in rows]
    assert max(drift) < 1e-3


def test_volume_scheme_defaults_to_a_wendland_kernel_and_warns_for_b_splines(tmp_path):
    run(params("sod", "scheme.name=volume", "problem.resolution=50", "output.snapshots=1", "output.plot=false"),
        out_dir=tmp_path / "a", quiet=True)
    assert json.loads((tmp_path / "a" / "errors.json").read_text())["scheme"] == "volume"
    with h5py.File(tmp_path / "a" / "snapshot_0001.hdf5") as f:
        assert f["HydroScheme"].attrs["Kernel function"] == "wendland-c4"
    with pytest.warns(UserWarning, match="B-spline"):
        run(params("sod", "scheme.name=volume", "hydro.kernel=cubic", "problem.resolution=50",
                   "output.snapshots=1", "output.plot=false", "time.end=0.01"), out_dir=tmp_path / "b", quiet=True)


def test_strong_shock_runs_and_the_shock_sits_where_the_exact_solution_puts_it(tmp_path):
    r = run(params("strong-shock", "problem.resolution=200", "output.snapshots=1", "output.plot=false"),
            out_dir=tmp_path, quiet=True)
    assert r.time == 0.012
    x, rho = r.arrays["positions"][:, 0], r.arrays["densities"]
    # the shocked shell (rho near 6) lies just behind 23.5175 t
    shell = x[(rho > 3.0) & (np.abs(x) < 0.5)]
    assert shell.size > 3
    assert abs(shell.max() - 23.5175 * 0.012) < 0.02
    assert r.l1["rho"] < 0.2


def test_pa_alpha_one_gives_the_disph_errors(tmp_path):
    # the same dissipation for both: pa's own (conduction.alpha and .signal: auto) differs from disph's
    same = ("conduction.signal=pressure", "conduction.alpha=8", "problem.resolution=100", "output.snapshots=1",
            "output.plot=false")
    a = run(params("sod", "scheme.name=disph", *same), out_dir=tmp_path / "a", quiet=True)
    b = run(params("sod", "scheme.name=pa", "scheme.alpha=1", *same), out_dir=tmp_path / "b", quiet=True)
    for q in ("rho", "v", "p"):
        assert abs(a.l1[q] - b.l1[q]) < 1e-10 * a.l1[q]


def test_compare_prints_every_scheme_and_draws_one_figure(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "sod", "--schemes", "ssph,disph,pa:0.25,volume", "--set", "problem.resolution=60",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for label in ("ssph", "disph", "pa:0.25", "volume"):
        assert label in text
    table = json.loads((out / "comparison.json").read_text())
    assert set(table) == {"ssph", "disph", "pa:0.25", "volume"}
    assert (out / "sod-schemes.png").stat().st_size > 10_000


def test_unknown_scheme_setting_is_refused(tmp_path, capsys):
    assert main(["run", "sod", "--scheme", "disph", "--set", "scheme.alpha=0.2", "--out", str(tmp_path)]) == 2
    assert "scheme.alpha" in capsys.readouterr().err
