"""Checkpoints: everything a run needs to continue bit for bit.

A checkpoint holds every owned particle array of the engine in its own order
(`Engine.state()`), the clock and the scheme's state, the parameters, and
where the run's output stands. Each is written to a temporary file, fsynced
and renamed, so a file named ``checkpoint_*.hdf5`` is always complete; the
newest two are kept.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

SCALARS = ("time", "steps", "dt_next")


def checkpoint_dir(out) -> Path:
    return Path(out) / "checkpoints"


def write_checkpoint(out, engine, *, params_yaml: str, next_snapshot: int, e0: float, problem) -> Path:
    """Writes OUT/checkpoints/checkpoint_STEPS.hdf5 atomically; returns its path."""
    d = checkpoint_dir(out)
    state = engine.state()  # gathered over the ranks; rank 0 writes
    path = d / f"checkpoint_{state['steps']:010d}.hdf5"
    if getattr(engine, "rank", 0) != 0:
        return path
    d.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name("." + path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        g = f.create_group("State")
        for k, v in state.items():
            if k in SCALARS:
                g.attrs[k] = v
            elif k == "scheme_state":
                g.attrs[k] = np.asarray(v, dtype=np.float64)
            else:
                g.create_dataset(k, data=np.asarray(v))
        r = f.create_group("Run")
        r.attrs["params_yaml"] = params_yaml
        r.attrs["next_snapshot"] = int(next_snapshot)
        r.attrs["e0"] = float(e0)
        r.attrs["dim"] = int(problem.dim)
        r.attrs["box_lo"] = np.asarray(problem.box_lo, dtype=float)
        r.attrs["box_hi"] = np.asarray(problem.box_hi, dtype=float)
        r.attrs["periodic"] = np.asarray(problem.periodic, dtype=bool)
        r.attrs["problem"] = problem.name
        f.flush()
        os.fsync(f.id.get_vfd_handle())
    os.replace(tmp, path)
    for old in sorted(d.glob("checkpoint_*.hdf5"))[:-2]:
        old.unlink()
    return path


def latest_checkpoint(out) -> Path:
    """The newest complete checkpoint under OUT/checkpoints."""
    found = sorted(checkpoint_dir(out).glob("checkpoint_*.hdf5"))
    if not found:
        raise ValueError(f"--resume {out}: no checkpoint in {checkpoint_dir(out)}")
    return found[-1]


def read_checkpoint(path) -> dict:
    """{'state': dict for Engine.load_state, 'params_yaml', 'next_snapshot', 'e0', 'dim', 'box_lo', 'box_hi',
    'periodic', 'problem'}."""
    try:
        with h5py.File(path, "r") as f:
            g = f["State"]
            state = {k: g[k][()] for k in g}
            for k in SCALARS:
                state[k] = g.attrs[k].item()
            state["steps"] = int(state["steps"])
            state["scheme_state"] = [float(x) for x in np.atleast_1d(g.attrs["scheme_state"])]
            r = dict(f["Run"].attrs)
    except (OSError, KeyError) as e:
        raise ValueError(f"checkpoint {path} cannot be read: {e}") from None
    to_str = lambda v: v.decode() if isinstance(v, bytes) else str(v)
    return {
        "state": state, "params_yaml": to_str(r["params_yaml"]), "next_snapshot": int(r["next_snapshot"]),
        "e0": float(r["e0"]), "dim": int(r["dim"]), "box_lo": np.asarray(r["box_lo"]),
        "box_hi": np.asarray(r["box_hi"]), "periodic": np.asarray(r["periodic"], dtype=bool),
        "problem": to_str(r["problem"]),
    }
