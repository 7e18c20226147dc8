"""The vesph command in daily use (issue 16, items 10 and 15): --version, list, a light start,
one-line errors for bad plot/movie options, exit statuses and their documentation."""

import subprocess
import sys
from pathlib import Path

import pytest

import vesph
from vesph import errors
from vesph.cli import _failure, main

ROOT = Path(__file__).resolve().parents[2]


def vesph_cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "vesph.cli", *args], capture_output=True, text=True,
                          timeout=120, **kw)


def one_line_error(r, code=2):
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"vesph {vesph.__version__}"


def test_list_names_every_problem_with_its_dimensions_and_every_scheme(capsys):
    from vesph import problems
    from vesph.params import SCHEME_KEYS

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in problems.names():
        assert f"  {name} " in out
    for scheme in SCHEME_KEYS:
        assert f"  {scheme} " in out
    # the dimensions listed are the ones the generators accept
    for name, (dims, _) in problems.ABOUT.items():
        for d in (1, 2, 3):
            if d in dims:
                problems.GENERATORS[name](dim=d, resolution=8, gamma=5 / 3)
            else:
                with pytest.raises(ValueError):
                    problems.GENERATORS[name](dim=d, resolution=8, gamma=5 / 3)


def test_importing_the_cli_loads_no_scipy_matplotlib_or_h5py():
    # `vesph --help` took 2.2 s because scipy was imported with the problems; it is now imported on use
    # (the engine module itself loads in about 2 ms: it holds the settings table the parameters come from)
    code = ("import sys, vesph.cli; heavy = {'scipy', 'matplotlib', 'h5py'}; "
            "print(sorted(m for m in sys.modules if m in heavy or m.split('.')[0] in heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("fps", ["0", "-3"])
def test_movie_fps_must_be_positive(fps, tmp_path):
    line = one_line_error(vesph_cli("movie", str(tmp_path), "--fps", fps))
    assert "--fps" in line and fps in line


def test_movie_function_refuses_a_zero_fps(tmp_path):
    from vesph.plot import movie

    with pytest.raises(ValueError, match="fps"):
        movie(tmp_path, fps=0)


@pytest.fixture(scope="module")
def snapshot_2d(tmp_path_factory):
    sim = vesph.Simulation.from_problem("kh", resolution=16, threads=1)
    return sim.write_snapshot(tmp_path_factory.mktemp("snap") / "snapshot_0000.hdf5")


@pytest.mark.parametrize("resolution", ["0", "-5"])
def test_plot_resolution_must_be_positive(resolution, snapshot_2d, tmp_path):
    png = tmp_path / "map.png"
    line = one_line_error(vesph_cli("plot", str(snapshot_2d), "--resolution", resolution, "--out", str(png)))
    assert "--resolution" in line and resolution in line
    assert not png.exists()


def test_plot_function_refuses_a_zero_resolution(snapshot_2d, tmp_path):
    from vesph.plot import plot_snapshot

    with pytest.raises(ValueError, match="resolution"):
        plot_snapshot(snapshot_2d, out=tmp_path / "x.png", resolution=0)


def test_exit_statuses_by_exception():
    from vesph.params import ParameterError
    from vesph.run import RunInterrupted
    from vesph.snapshot import SnapshotError

    cases = [
        (ParameterError("x"), 2), (SnapshotError("x"), 2), (ValueError("x"), 2), (errors.InputError("x"), 2),
        (RuntimeError("x"), 1), (errors.SolverError("x"), 1), (errors.NonPhysicalError("x"), 1),
        (errors.EngineUnusable("x"), 1), (errors.MaxStepsReached("x"), 3), (errors.OutputError("x"), 4),
        (RunInterrupted("SIGINT", Path("c"), 0.5, Path("o")), 130),
        (RunInterrupted("SIGTERM", Path("c"), 0.5, Path("o")), 143),
        (FileNotFoundError(2, "No such file", "a.yml"), 2),
    ]
    for e, code in cases:
        got, message = _failure(e)
        assert got == code, (e, got)
        assert got in errors.EXIT_CODES
        assert "\n" not in message and message.startswith("vesph: ")
    assert _failure(KeyError("bug")) == (None, None)   # a bug keeps its traceback


def test_warnings_are_one_line(tmp_path):
    from vesph.params import available_cores

    n = available_cores() + 1      # one thread too many (should the cap ever go, no more than that start)
    r = vesph_cli("run", "sod", "--set", "problem.resolution=20", "--set", "time.end=0.01", "--set",
                  f"run.threads={n}", "--set", "output.plot=false", "--quiet", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    warning = [l for l in r.stderr.splitlines() if "run.threads" in l]
    assert warning and warning[0].startswith(f"vesph: warning: run.threads = {n} is more than")
    assert "warnings.warn" not in r.stderr


@pytest.mark.parametrize("doc", ["README.md", "docs/quickstart.md"])
def test_exit_status_table_is_documented(doc):
    assert errors.exit_code_table() in (ROOT / doc).read_text(), f"{doc}: paste vesph.errors.exit_code_table()"


class FakeEngine:
    def __init__(self):
        self.time, self.steps, self.next_dt = 0.0, 0, 1e-3


def test_progress_prints_no_line_without_a_rate(capsys):
    from vesph.run import Progress

    p = Progress(1.0, quiet=False)
    p.tty = False
    e = FakeEngine()
    e.time, e.steps = 0.1, 64          # after the first chunk of steps
    p.update(e)
    assert capsys.readouterr().err == ""    # was "... 0.0 steps/s  left ?"
    p.last -= 60.0                          # 60 s later (the non-tty interval is 30 s)
    p.start -= 60.0
    e.time, e.steps = 0.4, 128
    p.update(e)
    line = capsys.readouterr().err
    assert "steps/s" in line and "0.0 steps/s" not in line and "left ?" not in line
    assert "1.1 steps/s" in line and "left 120 s" in line
    e.time, e.steps = 1.0, 200
    p.update(e, final=True)
    assert "left" not in capsys.readouterr().err   # the final line says no time left


def test_progress_first_update_with_nothing_stepped_is_final_only(capsys):
    from vesph.run import Progress

    p = Progress(1.0, quiet=False)
    p.tty = False
    e = FakeEngine()
    e.time, e.steps = 1.0, 10
    p.update(e, final=True)
    err = capsys.readouterr().err
    assert "step 10" in err and "steps/s" not in err


def test_help_is_fast():
    import time

    t = time.perf_counter()
    r = vesph_cli("--help")
    took = time.perf_counter() - t
    assert r.returncode == 0 and "list" in r.stdout and "exit status" in r.stdout
    assert took < 1.5, f"vesph --help took {took:.2f} s"   # 2.2 s before; about 0.25 s on an idle core
