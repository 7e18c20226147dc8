"""Checkpoints: everything a run needs to continue bit for bit.

A checkpoint holds every owned particle array of the engine in its own order
(`Engine.state()`), the clock and the scheme's state, the parameters, and
where the run's output stands. Each is written to a temporary file, fsynced
and renamed, so a file named ``checkpoint_*.hdf5`` is always complete; the
newest two are kept. Under MPI with ``output.distributed`` a checkpoint is a
file per rank and a master file over them, read back as one.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np

from .atomic import hdf5_file
from .errors import InputError, OutputError
from .distributed import check_sources, write_set

SCALARS = ("time", "steps", "dt_next")
_MASTER = re.compile(r"checkpoint_\d+\.hdf5")


def checkpoint_dir(out) -> Path:
    return Path(out) / "checkpoints"


def _write_file(path: Path, state: dict, run: dict) -> None:
    """One checkpoint file, atomically: /State (arrays and scalars) and /Run."""
    with hdf5_file(path) as f:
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


def _masters(d: Path) -> list:
    """The checkpoints (masters, not the rank files of distributed ones) in `d`, oldest first."""
    return sorted(p for p in d.glob("checkpoint_*.hdf5") if _MASTER.fullmatch(p.name))


def _opens(path: Path) -> bool:
    try:
        with h5py.File(path, "r"):
            return True
    except OSError:
        return False


def _prune(d: Path, newest: Path) -> None:
    """Keeps `newest`, just written, and the newest readable one before it (with their rank files).
    Checkpoints of later steps are from the run before a resume from an earlier checkpoint (the one
    they would continue is gone) and go too, as do unreadable (truncated) ones."""
    found = _masters(d)
    keep = [newest]
    for p in reversed([p for p in found if p.name < newest.name]):
        if _opens(p):
            keep.append(p)
            break
    for old in found:
        if old in keep:
            continue
        for part in d.glob(old.stem + ".*.hdf5"):
            part.unlink()
        old.unlink()


def _make_dir(d: Path) -> None:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create the checkpoint directory {d}: {e.strerror or e}") from None


def write_checkpoint(out, engine, *, params_yaml: str, next_snapshot: int, e0: float, problem,
                     distributed: bool = False) -> Path:
    """Writes OUT/checkpoints/checkpoint_STEPS.hdf5 atomically; returns its path.

    Under MPI the state is gathered and rank 0 writes the file; with `distributed`
    every rank writes its own particles to checkpoint_STEPS.R.hdf5 and rank 0 then a
    master file of virtual datasets over them (:mod:`vesph.distributed`), which reads
    back as the gathered file would.
    """
    from .parallel import is_root

    d = checkpoint_dir(out)
    run = {"params_yaml": params_yaml, "next_snapshot": int(next_snapshot), "e0": float(e0),
           "dim": int(problem.dim), "box_lo": np.asarray(problem.box_lo, dtype=float),
           "box_hi": np.asarray(problem.box_hi, dtype=float),
           "periodic": np.asarray(problem.periodic, dtype=bool), "problem": problem.name}
    if getattr(engine, "ranks", 1) > 1 and distributed:
        state = engine.local_state()
        path = d / f"checkpoint_{state['steps']:010d}.hdf5"
        _make_dir(d)
        write_set(engine, path, len(state["id"]), lambda part, _total: _write_file(part, state, run), "State")
        if is_root(engine):
            _prune(d, path)
        return path
    state = engine.state()  # gathered over the ranks; rank 0 writes
    path = d / f"checkpoint_{state['steps']:010d}.hdf5"
    if not is_root(engine):
        return path
    _make_dir(d)
    _write_file(path, state, run)
    _prune(d, path)
    return path


def _no_checkpoint(out: Path) -> InputError:
    """The error for a run directory without a checkpoint, saying how to restart from its newest snapshot."""
    snaps = sorted(p for p in Path(out).glob("snapshot_*.hdf5") if re.fullmatch(r"snapshot_\d+\.hdf5", p.name))
    if not snaps:
        return InputError(f"--resume {out}: no checkpoint in {checkpoint_dir(out)} and no snapshot in {out}")
    return InputError(f"--resume {out}: no checkpoint in {checkpoint_dir(out)} (write them with --checkpoint-every N); "
                      f"to restart from the newest snapshot, at its time and with its physics: "
                      f"vesph run {snaps[-1]} --out NEW_DIR")


def latest_checkpoint(out) -> Path:
    """The newest checkpoint under OUT/checkpoints (InputError when there is none)."""
    found = _masters(checkpoint_dir(out))
    if not found:
        raise _no_checkpoint(Path(out))
    return found[-1]


def find_checkpoint(resume) -> dict:
    """The checkpoint `--resume` names, read: :func:`read_checkpoint`'s dict with 'path' (the file)
    and 'run_dir' (the run's output directory) added.

    `resume` is a checkpoint file, or a run's output directory: then its newest checkpoint, or
    when that cannot be read (a truncated file) the newest one that can, with a warning naming
    both files. Errors (InputError) name the file."""
    import warnings

    p = Path(resume)
    if p.is_file():
        ck = read_checkpoint(p)
        ck["path"], ck["run_dir"] = p, (p.parent.parent if p.parent.name == "checkpoints" else p.parent)
        return ck
    if not p.is_dir():
        raise InputError(f"--resume {resume}: no such checkpoint file or run directory")
    found = _masters(checkpoint_dir(p))
    if not found:
        raise _no_checkpoint(p)
    bad = []
    for path in reversed(found):
        try:
            ck = read_checkpoint(path)
        except ValueError as e:
            bad.append((path, e))
            continue
        if bad:
            names = ", ".join(str(b) for b, _ in bad)
            warnings.warn(f"checkpoint {names} cannot be read ({getattr(bad[0][1], 'reason', bad[0][1])}); "
                          f"resuming from the previous checkpoint, {path}", stacklevel=2)
        ck["path"], ck["run_dir"] = path, p
        return ck
    raise InputError(f"--resume {p}: no checkpoint in {checkpoint_dir(p)} can be read: "
                     + "; ".join(str(e) for _, e in bad))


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
    except (OSError, KeyError, ValueError) as e:
        err = InputError(f"checkpoint {path} cannot be read: {e}")
        err.reason = str(e)
        raise err from None
    to_str = lambda v: v.decode() if isinstance(v, bytes) else str(v)
    return {
        "state": state, "params_yaml": to_str(r["params_yaml"]), "next_snapshot": int(r["next_snapshot"]),
        "e0": float(r["e0"]), "dim": int(r["dim"]), "box_lo": np.asarray(r["box_lo"]),
        "box_hi": np.asarray(r["box_hi"]), "periodic": np.asarray(r["periodic"], dtype=bool),
        "problem": to_str(r["problem"]),
    }
