"""Golden pins: every scheme's Sod tube in 1-D, 2-D and 3-D, pinned to 1e-12.

These are regression guards measured from vesph itself (python/tests/data/pins.json),
not physics thresholds: they catch a change that moves a number by accident.
A change that moves them on purpose regenerates them in a commit of its own,
saying why:

    python python/tests/test_pins.py --update

Each case pins the step count, the final time, the 1-D L1 errors against the
exact Riemann solution, and the final state of a few particles (chosen by ID).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import vesph.params

PINS = Path(__file__).parent / "data" / "pins.json"
SCHEMES = tuple(vesph.params.SCHEMES)   # every scheme the engine has: a new one needs its pins
# (dim, resolution, end time): the 1-D tube at its default resolution to the
# standard t = 0.2; 2-D and 3-D coarse enough for the test suite
CASES = {1: (None, 0.2), 2: (32, 0.1), 3: (12, 0.1)}
PINNED_FIELDS = ("positions", "velocities", "internal_energies", "smoothing_lengths", "densities", "volumes")
RTOL = 1e-12


def measure(scheme: str, dim: int) -> dict:
    import vesph
    from vesph.analysis import profile_l1, tube_fields

    resolution, end = CASES[dim]
    sim = vesph.Simulation.from_problem("sod", dim=dim, resolution=resolution, scheme=scheme, threads=1)
    sim.run(until=end)
    a = sim.particles
    ids = np.asarray(a["ids"])
    order = np.argsort(ids)
    picks = order[np.linspace(0, len(ids) - 1, 6).astype(int)]
    out = {"steps": sim.steps, "time": sim.time, "n": len(ids),
           "particles": {str(int(ids[i])): {k: np.atleast_1d(np.asarray(a[k][i], dtype=float)).tolist()
                                            for k in PINNED_FIELDS} for i in picks}}
    if dim == 1:
        problem = sim.problem
        f = tube_fields(dict(a))
        out["l1"] = profile_l1(f["x"], f, problem.exact(f["x"], sim.time), problem.window)
    return out


def case_ids():
    return [f"{s}-{d}d" for s in SCHEMES for d in CASES]


@pytest.fixture(scope="module")
def pins():
    return json.loads(PINS.read_text())


@pytest.mark.parametrize("case", case_ids())
def test_pinned_sod_state_is_unchanged(case, pins):
    scheme, dim = case.rsplit("-", 1)
    want = pins[case]
    got = measure(scheme, int(dim[0]))
    assert got["n"] == want["n"] and got["steps"] == want["steps"], (got["steps"], want["steps"])
    assert got["time"] == pytest.approx(want["time"], rel=RTOL, abs=0)
    for q, v in want.get("l1", {}).items():
        assert got["l1"][q] == pytest.approx(v, rel=RTOL, abs=0), f"L1 {q}"
    assert sorted(got["particles"]) == sorted(want["particles"])
    for pid, fields in want["particles"].items():
        for k, v in fields.items():
            g = np.asarray(got["particles"][pid][k])
            np.testing.assert_allclose(g, v, rtol=RTOL, atol=RTOL * max(1.0, float(np.abs(v).max())),
                                       err_msg=f"particle {pid} {k}")


if __name__ == "__main__" and sys.argv[1:] == ["--update"]:
    PINS.parent.mkdir(exist_ok=True)
    PINS.write_text(json.dumps({c: measure(c.rsplit("-", 1)[0], int(c[-2])) for c in case_ids()}, indent=1) + "\n")
    print(f"wrote {PINS}")
