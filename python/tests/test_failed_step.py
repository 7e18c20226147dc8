"""A step that fails (issue 13 item 6): the engine undoes it, run() checkpoints the last good
step and raises the error naming the checkpoint and the solver limits a resume may change; the
run then goes on from that checkpoint with another limit. The failure used: the 2-D Sedov blast at
16^2 with ssph, hydro.h_max_iterations = 3 and hydro.h_tolerance = 1e-10, enough for the lattice at t = 0 but not for
a particle behind the shock at step 28 (with output.snapshots = 4), without conduction: with it the smoother blast
never needs a fourth iteration."""

import numpy as np
import pytest

from vesph.checkpoint import find_checkpoint, read_checkpoint
from vesph.cli import main
from vesph.errors import SolverError
from vesph.params import for_target
from vesph.run import RESUME_CHANGEABLE, RESUME_SOLVER_KEYS, check_resume_params, run
from vesph.snapshot import read_snapshot

pytest.importorskip("vesph._engine")

SETS = ["problem.resolution=16", "scheme.name=ssph", "output.snapshots=4", "output.plot=false", "run.threads=1",
        "hydro.h_tolerance=1e-10", "conduction.alpha=0"]


def params(*extra):
    return for_target(problem="sedov", overrides=SETS + list(extra))


def failed_run(out):
    with pytest.raises(SolverError) as caught:
        run(params("hydro.h_max_iterations=3"), out_dir=out, quiet=True)
    return caught.value


def rows(out):
    return [int(line.split(",", 1)[0]) for line in (out / "steps.csv").read_text().splitlines()[1:]]


def test_a_failed_step_leaves_a_checkpoint_of_the_last_good_step(tmp_path):
    e = failed_run(tmp_path / "a")
    msg = str(e)
    assert "\n" not in msg and "did not converge" in msg
    ck = find_checkpoint(tmp_path / "a")
    assert e.checkpoint == ck["path"] and str(ck["path"]) in msg
    assert f"vesph run --resume {tmp_path / 'a'}" in msg and "--set hydro.h_max_iterations=" in msg
    step = int(ck["state"]["steps"])
    assert step > 3 and f"step {step + 1}," in msg and f"(step {step}, t = " in msg
    # nothing written is lost: steps.csv holds every good step, the snapshots before the failure stay
    assert rows(tmp_path / "a") == list(range(1, step + 1))
    snaps = sorted((tmp_path / "a").glob("snapshot_*.hdf5"))
    times = [read_snapshot(f)["time"] for f in snaps]
    # every snapshot due before the failure (one each 0.025), and none after
    assert times == pytest.approx(0.025 * np.arange(int(ck["state"]["time"] / 0.025) + 1))
    # the checkpoint is the state of that step, bit for bit: a run with a limit that is never
    # reached up to it, stopped there by time.max_steps, checkpoints the same arrays
    from vesph.errors import MaxStepsReached

    with pytest.raises(MaxStepsReached):
        run(params("hydro.h_max_iterations=50", f"time.max_steps={step}"), out_dir=tmp_path / "b", quiet=True)
    ref = read_checkpoint(find_checkpoint(tmp_path / "b")["path"])
    for k in ("position", "velocity", "h", "thermal_energy"):
        assert np.array_equal(ck["state"][k], ref["state"][k]), k
    assert ck["state"]["time"] == ref["state"]["time"]


def test_resume_with_another_solver_limit_completes(tmp_path, capsys):
    out = tmp_path / "a"
    failed_run(out)
    assert main(["run", "--resume", str(out), "--set", "hydro.h_max_iterations=50", "--quiet"]) == 0
    assert rows(out) == list(range(1, rows(out)[-1] + 1))
    final = read_snapshot(out / "snapshot_0004.hdf5")
    assert final["time"] == pytest.approx(0.1)
    # the same as a run with that limit from the start (which the first steps never reach)
    run(params("hydro.h_max_iterations=50"), out_dir=tmp_path / "whole", quiet=True)
    whole = read_snapshot(tmp_path / "whole" / "snapshot_0004.hdf5")
    for k in ("positions", "velocities", "internal_energies", "smoothing_lengths"):
        assert np.array_equal(final[k][np.argsort(final["ids"])], whole[k][np.argsort(whole["ids"])]), k


def test_the_cli_says_it_in_one_line_and_exits_1(tmp_path, capsys):
    args = ["run", "sedov", "--out", str(tmp_path / "c")] + [a for s in SETS + ["hydro.h_max_iterations=3"]
                                                               for a in ("--set", s)]
    assert main(args) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("vesph: run failed: ") and "checkpoint_" in err[0]


def test_the_solver_limits_may_change_on_resume_and_the_physics_may_not():
    assert set(RESUME_SOLVER_KEYS) <= set(RESUME_CHANGEABLE)
    assert set(RESUME_SOLVER_KEYS) == {"scheme.max_iterations", "scheme.max_sweeps", "scheme.tolerance",
                                       "hydro.h_max_iterations"}
    old = for_target(problem="sod", overrides=["scheme.name=pa"])
    check_resume_params(old, for_target(problem="sod", overrides=["scheme.name=pa", "scheme.max_iterations=500",
                                                                  "scheme.tolerance=1e-5",
                                                                  "hydro.h_max_iterations=100"]), "here")
    for physics in ("scheme.alpha=0.1", "hydro.h_tolerance=1e-5", "hydro.eta=1.3"):
        with pytest.raises(ValueError, match=physics.partition("=")[0] + " cannot change on resume"):
            check_resume_params(old, for_target(problem="sod", overrides=["scheme.name=pa", physics]), "here")
