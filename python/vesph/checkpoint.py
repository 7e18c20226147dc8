"""Checkpoints: everything a run needs to continue bit for bit.

A checkpoint holds every owned particle array of the engine in its own order
(`Engine.state()`), the clock and the scheme's state, the parameters, and
where the run's output stands. Each is written to a temporary file, fsynced
and renamed, so a file named ``checkpoint_*.hdf5`` is always complete; the
newest two are kept. Under MPI with ``output.distributed`` a checkpoint is a
file per rank and a master file over them, read back as one.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import h5py
import numpy as np

from .distributed import check_sources, write_set

SCALARS = ("time", "steps", "dt_next")
_MASTER = re.compile(r"checkpoint_\d+\.hdf5")


def checkpoint_dir(out) -> Path:
    return Path(out) / "checkpoints"


def _write_file(path: Path, state: dict, run: dict) -> None:
    """One checkpoint file, atomically: /State (arrays and scalars) and /Run."""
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
        for k, v in run.items():
            r.attrs[k] = v
        f.flush()
        os.fsync(f.id.get_vfd_handle())
    os.replace(tmp, path)


def _masters(d: Path) -> list:
    """The checkpoints (masters, not the rank files of distributed ones) in `d`, oldest first."""
    return sorted(p for p in d.glob("checkpoint_*.hdf5") if _MASTER.fullmatch(p.name))


def _prune(d: Path) -> None:
    """Keeps the newest two checkpoints (with their rank files)."""
    for old in _masters(d)[:-2]:
        for part in d.glob(old.stem + ".*.hdf5"):
            part.unlink()
        old.unlink()


def write_checkpoint(out, engine, *, params_yaml: str, next_snapshot: int, e0: float, problem,
                     distributed: bool = False) -> Path:
    """Writes OUT/checkpoints/checkpoint_STEPS.hdf5 atomically; returns its path.

    Under MPI the state is gathered and rank 0 writes the file; with `distributed`
    every rank writes its own particles to checkpoint_STEPS.R.hdf5 and rank 0 then a
    master file of virtual datasets over them (:mod:`vesph.distributed`), which reads
    back as the gathered file would.
    """
    d = checkpoint_dir(out)
    run = {"params_yaml": params_yaml, "next_snapshot": int(next_snapshot), "e0": float(e0),
           "dim": int(problem.dim), "box_lo": np.asarray(problem.box_lo, dtype=float),
           "box_hi": np.asarray(problem.box_hi, dtype=float),
           "periodic": np.asarray(problem.periodic, dtype=bool), "problem": problem.name}
    if getattr(engine, "ranks", 1) > 1 and distributed:
        from ._engine import Engine as LocalEngine

        state = dict(LocalEngine.state(engine))
        path = d / f"checkpoint_{state['steps']:010d}.hdf5"
        d.mkdir(parents=True, exist_ok=True)
        write_set(engine, path, len(state["id"]), lambda part, _total: _write_file(part, state, run), "State")
        if engine.rank == 0:
            _prune(d)
        return path
    state = engine.state()  # gathered over the ranks; rank 0 writes
    path = d / f"checkpoint_{state['steps']:010d}.hdf5"
    if getattr(engine, "rank", 0) != 0:
        return path
    d.mkdir(parents=True, exist_ok=True)
    _write_file(path, state, run)
    _prune(d)
    return path


def latest_checkpoint(out) -> Path:
    """The newest complete checkpoint under OUT/checkpoints."""
    found = _masters(checkpoint_dir(out))
    if not found:
        raise ValueError(f"--resume {out}: no checkpoint in {checkpoint_dir(out)}")
    return found[-1]


def read_checkpoint(path) -> dict:
    """{'state': dict for Engine.load_state, 'params_yaml', 'next_snapshot', 'e0', 'dim', 'box_lo', 'box_hi',
    'periodic', 'problem'}."""
    try:
        with h5py.File(path, "r") as f:
            check_sources(f, "State")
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
