"""Settings that were unbounded or did nothing (issue 16, items 8, 9 and 10): run.threads is
capped at the cores, output.log_every prints lines, run.seed is gone, output.plot writes a PNG for
every problem, and a resolution too large for memory is refused before allocating."""

import subprocess
import sys
import warnings

import pytest

from vesph import problems
from vesph.errors import InputError
from vesph.params import ParameterError, available_cores, load_params
from vesph.run import engine_options, run


def vesph_cli(*args):
    return subprocess.run([sys.executable, "-m", "vesph.cli", *args], capture_output=True, text=True, timeout=300)


def sod(*sets):
    return load_params(overrides=list(sets), problem_defaults=dict(problems.DEFAULTS["sod"], **{"problem.name": "sod"}))


# ---------------------------------------------------------------- item 8: run.threads


def test_threads_above_the_cores_are_capped_with_a_warning():
    # no engine is built here: before the cap, 100000 would have started 100000 threads
    cores = available_cores()
    with pytest.warns(UserWarning, match=rf"run.threads = 100000 .* {cores} cores .* using {cores}"):
        assert engine_options(sod("run.threads=100000"), 1)["run.threads"] == cores


def test_threads_within_the_cores_are_kept_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert engine_options(sod("run.threads=1"), 1)["run.threads"] == 1
        assert engine_options(sod("run.threads=0"), 1)["run.threads"] == 0   # 0 = all cores


def test_bench_threads_are_capped_and_validated():
    r = vesph_cli("bench", "--threads", "-1", "--n", "1000")
    assert r.returncode == 2 and "--threads" in r.stderr and "Traceback" not in r.stderr


def test_the_bench_times_pa_solving_for_z_every_step_beside_its_evolve_mode():
    # issue 15 item 3 holds pa in iterate mode (its default) to 2x disph: the bench has that case
    from vesph import bench

    names = bench.scheme_names()
    assert names.index("pa-iterate") == names.index("pa") + 1
    iterate, evolve = bench.worker("pa-iterate", 1, 8, 1), bench.worker("pa", 1, 8, 1)
    assert iterate["scheme"] == "pa-iterate" and iterate["N"] == evolve["N"] == 512
    assert iterate["solver_iterations_per_step"] >= 1 and evolve["solver_iterations_per_step"] == 0


# ---------------------------------------------------------------- item 9: log_every, seed, plot


def test_log_every_prints_a_line_every_n_steps(tmp_path):
    r = vesph_cli("run", "sod", "--set", "problem.resolution=30", "--set", "time.end=0.05",
                  "--set", "output.log_every=5", "--set", "output.plot=false", "--set", "run.threads=1",
                  "--quiet", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    lines = [l for l in r.stdout.splitlines() if l.startswith("step ")]
    steps = [int(l.split()[1]) for l in lines]
    assert steps and steps == list(range(5, 5 * len(steps) + 1, 5))
    total = int((tmp_path / "o" / "steps.csv").read_text().splitlines()[-1].split(",")[0])
    assert len(steps) == total // 5
    assert "t = " in lines[0] and "dt = " in lines[0] and "drift" in lines[0]


def test_log_every_zero_prints_no_step_lines(tmp_path):
    r = vesph_cli("run", "sod", "--set", "problem.resolution=30", "--set", "time.end=0.05",
                  "--set", "output.plot=false", "--set", "run.threads=1", "--quiet", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert not [l for l in r.stdout.splitlines() if l.startswith("step ")]


def test_run_seed_is_removed_with_a_reason():
    with pytest.raises(ParameterError, match=r"--set run.seed=3: run.seed was removed: no problem generator"):
        load_params(overrides=["run.seed=3"])
    with pytest.raises(ParameterError, match=r"<string>:2: run.seed was removed"):
        load_params(text="run:\n  seed: 42\n")
    assert "run.seed" not in load_params().as_flat_dict()


def test_older_files_with_the_default_seed_still_load():
    # parameters_used.yml and checkpoints written before the removal hold "seed: 0"
    p = load_params(text="run:\n  threads: 1\n  seed: 0\n")
    assert p["run.threads"] == 1 and "run.seed" not in p


def test_no_problem_generator_is_random():
    # the reason run.seed was removed: every generator gives the same particles every time
    import numpy as np

    for name in problems.names():
        dim = problems.ABOUT[name][0][0]
        a, b = problems.make(name, dim, 8, 5 / 3), problems.make(name, dim, 8, 5 / 3)
        assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities), name


def test_output_plot_writes_a_png_for_a_problem_without_an_exact_profile(tmp_path):
    params = load_params(overrides=["problem.resolution=16", "time.end=0.02", "output.snapshots=2",
                                    "run.threads=1"],
                         problem_defaults=dict(problems.DEFAULTS["kh"], **{"problem.name": "kh", "problem.dim": 2}))
    r = run(params, out_dir=tmp_path, quiet=True)
    png = tmp_path / "kh.png"
    assert png.is_file() and png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert r.l1 is None


def test_output_plot_false_writes_no_png(tmp_path):
    params = load_params(overrides=["problem.resolution=16", "time.end=0.02", "output.snapshots=1",
                                    "run.threads=1", "output.plot=false"],
                         problem_defaults=dict(problems.DEFAULTS["kh"], **{"problem.name": "kh", "problem.dim": 2}))
    run(params, out_dir=tmp_path, quiet=True)
    assert not list(tmp_path.glob("*.png"))


# ---------------------------------------------------------------- item 10: memory


def test_a_resolution_too_large_for_memory_is_refused_with_the_figure():
    with pytest.raises(InputError, match=r"problem.resolution = 100000000000: sod in 1-D would have about "
                                         r"1.12e\+11 particles and need about .* TiB of memory .* this machine's"):
        problems.make("sod", 1, 10**11, 1.4)


def test_the_memory_refusal_is_one_line_from_the_cli(tmp_path):
    r = vesph_cli("run", "sod", "--set", "problem.resolution=1e11", "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "particles" in r.stderr and "memory" in r.stderr
    assert not list((tmp_path / "o").glob("**/*"))     # nothing written (the directory may be checked)


@pytest.mark.parametrize("name,dim,resolution", [("sod", 3, 128), ("kh", 2, 128), ("contact", 2, 128),
                                                 ("sedov", 3, 32), ("noh", 2, 100)])
def test_particle_estimate_is_close(name, dim, resolution):
    est = problems.estimated_particles(name, dim, resolution, 5 / 3)
    n = len(problems.make(name, dim, resolution, 5 / 3).masses)
    assert abs(est - n) < 0.05 * n
