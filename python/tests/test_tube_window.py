"""The shock tubes' L1 window (issue 16, item 16): the figure says what the grey bands are, and
the L1 errors warn once waves from the periodic tube's second interface have entered the window."""

import json
import math
import warnings

import numpy as np
import pytest

from vesph import problems
from vesph.exact.riemann import RiemannProblem, State
from vesph.params import load_params
from vesph.problems import tube_metrics
from vesph.run import run


def tube(name, *sets):
    return load_params(overrides=list(sets), problem_defaults=dict(problems.DEFAULTS[name], **{"problem.name": name}))


def test_seam_time_from_the_exact_wave_speeds():
    p = problems.make("sod", 1, 50, 1.4)
    # the seam is Sod mirrored: its left-moving shock (Sod's 1.7522) reaches x = 0.5 first
    shock = RiemannProblem(State(1.0, 0.0, 1.0), State(0.125, 0.0, 0.1), 1.4).star.right_speeds[0]
    assert tube_metrics.seam_time(p) == pytest.approx(0.5 / shock, rel=1e-12)
    assert 0.2 < tube_metrics.seam_time(p) < 0.4
    s = problems.make("strong-shock", 1, 50, 1.4)
    # ... and for Toro's test 3 the head of the seam's rarefaction, at the left sound speed sqrt(1.4 * 1000)
    assert tube_metrics.seam_time(s) == pytest.approx(0.5 / math.sqrt(1400.0), rel=1e-12)
    assert tube_metrics.seam_time(s) > problems.DEFAULTS["strong-shock"]["time.end"]


def test_wave_speeds_are_the_outermost_waves():
    rp = RiemannProblem(State(1.0, 0.0, 1.0), State(0.125, 0.0, 0.1), 1.4)
    slow, fast = rp.wave_speeds()
    assert slow == pytest.approx(-math.sqrt(1.4))        # rarefaction head, -a_L
    assert fast == pytest.approx(1.75215624, rel=1e-6)   # Toro's test 1 shock speed


def test_default_end_times_give_no_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = run(tube("sod", "problem.resolution=40", "output.snapshots=1", "output.plot=false", "run.threads=1"),
                out_dir=tmp_path, quiet=True)
    assert r.l1 is not None
    errors = json.loads((tmp_path / "errors.json").read_text())
    assert errors["reference_valid"] is True and errors["seam_time"] == pytest.approx(0.2854, abs=1e-3)


def test_l1_past_the_seam_time_warns_and_is_marked(tmp_path):
    with pytest.warns(UserWarning, match=r"second interface .* reach the L1 window \|x\| < 0.5 at t = 0.285"):
        r = run(tube("sod", "problem.resolution=40", "time.end=0.4", "output.snapshots=1", "output.plot=false",
                     "run.threads=1"), out_dir=tmp_path, quiet=True)
    assert r.l1 is not None
    assert json.loads((tmp_path / "errors.json").read_text())["reference_valid"] is False


def test_tube_metrics_warn_past_the_seam_time():
    p = problems.make("sod", 1, 50, 1.4)
    arrays = {"positions": p.positions, "velocities": p.velocities, "densities": np.ones(len(p.masses)),
              "pressures": np.ones(len(p.masses)), "internal_energies": p.internal_energies}
    with pytest.warns(UserWarning, match="second interface"):
        tube_metrics.tube_l1(arrays, 0.4, p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tube_metrics.tube_l1(arrays, 0.2, p)


def test_no_hard_coded_toro_speeds():
    # the strong-shock metric takes its shock speed from the exact solver, for any gamma
    assert not hasattr(tube_metrics, "_speeds") and not hasattr(tube_metrics, "STRONG_SHOCK_SPEED")
    p = problems.make("strong-shock", 1, 50, 5 / 3)
    arrays = {"positions": p.positions, "velocities": p.velocities, "densities": np.ones(len(p.masses)),
              "pressures": np.ones(len(p.masses)), "internal_energies": p.internal_energies,
              "smoothing_lengths": np.full(len(p.masses), 0.01)}
    m = tube_metrics.strong_shock_metrics(arrays, 0.01, p)
    speed = p.info["riemann"].star.right_speeds[0]
    assert m["shock_position_exact"] == pytest.approx(speed * 0.01)
    assert abs(speed - 23.5175) > 0.5    # gamma 5/3, not Toro's gamma 1.4 figure


def test_figure_legend_explains_the_grey_bands(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vesph import plot

    seen = {}
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(fig, *a, **kw):
        seen["labels"] = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        return real_savefig(fig, *a, **kw)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    p = problems.make("sod", 1, 50, 1.4)
    arrays = {"positions": p.positions, "velocities": p.velocities, "densities": np.ones(len(p.masses)),
              "pressures": np.ones(len(p.masses)), "internal_energies": p.internal_energies}
    plot.shock_tube({"disph": arrays}, p.exact, 0.1, tmp_path / "sod.png", window=0.5)
    assert any("L1" in label and "0.5" in label for label in seen["labels"]), seen
    plt.close("all")
