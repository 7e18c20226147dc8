"""The run loop's engine calls last about CHUNK_SECONDS of wall time, so that steps.csv and the
progress line are written at least every PROGRESS_SECONDS even when steps are slow (issue 13 item 6).
No test here measures real time: the steps' cost is a fake clock that each step advances."""

import re
import types

import pytest

import vesph.run as R
from vesph.params import for_target


def test_the_pace_grows_by_four_from_one_and_stops_at_the_cap():
    pace, seen = 1, []
    for _ in range(5):
        seen.append(pace)
        pace = R.next_pace(pace, took=1e-3 * pace, done=pace)      # 1 ms a step
    assert seen == [1, 4, 16, 64, 64] and R.MAX_CHUNK == 64


@pytest.mark.parametrize("per_step, want", [(3.0, 1), (1.0, 4), (0.3, 13), (10.0, 1), (0.001, 64)])
def test_the_pace_keeps_a_call_within_chunk_seconds(per_step, want):
    assert R.CHUNK_SECONDS == 4.0 and R.PROGRESS_SECONDS == 10.0
    assert R.next_pace(64, took=per_step * 64, done=64) == want
    assert R.next_pace(64, took=per_step * 64, done=64) * per_step <= max(R.CHUNK_SECONDS, per_step)


def test_a_call_that_took_no_step_keeps_its_pace():
    assert R.next_pace(16, took=5.0, done=0) == 16
    assert R.next_pace(0, took=5.0, done=0) == 1


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def perf_counter(self):
        return self.now


class SlowEngine:
    """The engine, each of whose steps advances the fake clock by `per_step` seconds; it records
    the chunk asked of every advance_to and how many steps steps.csv held then."""

    def __init__(self, engine, clock, per_step, steps_csv):
        self._engine, self._clock, self._per_step, self._csv = engine, clock, per_step, steps_csv
        self.calls = []

    def advance_to(self, target, chunk):
        rows = self._csv.read_text().count("\n") - 1 if self._csv.exists() else 0
        self.calls.append((self._engine.steps, chunk, rows))
        before = self._engine.steps
        out = self._engine.advance_to(target, chunk)
        self._clock.now += self._per_step * (self._engine.steps - before)
        return out

    def __getattr__(self, name):
        return getattr(self._engine, name)


@pytest.mark.parametrize("per_step", [3.0, 0.05])
def test_slow_steps_are_logged_and_shown_within_ten_seconds(tmp_path, monkeypatch, capsys, per_step):
    pytest.importorskip("vesph._engine")
    clock = FakeClock()
    monkeypatch.setattr(R, "wallclock", types.SimpleNamespace(perf_counter=clock.perf_counter))
    made = []
    real_make = R.make_engine

    def make(problem, params, check_positions=True):
        made.append(SlowEngine(real_make(problem, params, check_positions), clock, per_step, tmp_path / "steps.csv"))
        return made[-1]

    monkeypatch.setattr(R, "make_engine", make)
    params = for_target(problem="sod", overrides=["problem.resolution=50", "time.end=0.1", "output.snapshots=1",
                                                  "output.plot=false", "run.threads=1"])
    R.run(params, out_dir=tmp_path, quiet=False, plot=False)
    calls = made[0].calls
    steps = made[0].steps
    assert steps > 20
    # every call lasted at most CHUNK_SECONDS of fake time (or one step), and began with every
    # earlier step in steps.csv
    for begun_at, chunk, rows in calls:
        assert chunk * per_step <= max(R.CHUNK_SECONDS, per_step)
        assert rows == begun_at
    assert [c for _, c, _ in calls[:3]] == ([1, 1, 1] if per_step > R.CHUNK_SECONDS / 4 else [1, 4, 16])
    # progress lines: not more than PROGRESS_SECONDS of fake time apart
    lines = [l for l in capsys.readouterr().err.splitlines() if re.search(r"step \d+", l)]
    shown = [int(re.search(r"step (\d+)", l).group(1)) for l in lines]
    assert shown[-1] == steps
    gaps = [b - a for a, b in zip([calls[0][0]] + shown, shown)]
    assert max(gaps) * per_step <= R.PROGRESS_SECONDS
