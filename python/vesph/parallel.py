"""MPI from Python: initialisation under mpirun, finalisation at exit, and the
engine's views gathered over the ranks.

An engine built with the cargo feature `mpi` (docs/mpi.md) and launched by
`mpirun -n N vesph ...` initialises MPI when this module is imported, and
calls MPI_Finalize at interpreter exit. If something else (mpi4py, say)
initialised MPI first, the world communicator is used as it is and finalising
is left to its owner. Without MPI everything here is the one-process case.

Every rank runs the same Python: the same problem, the same steps. The
engine splits the particles; `Engine.arrays()` and `Engine.state()` gather
them back, sorted by particle ID, on every rank, and only rank 0 writes files
(`is_root`).
"""

from __future__ import annotations

import atexit
import os

import numpy as np

from . import _engine

#: environment variables that mpirun (Open MPI, MPICH, PMIx) sets in its ranks
_LAUNCHER_VARS = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK")


def launched_by_mpirun() -> bool:
    return any(v in os.environ for v in _LAUNCHER_VARS)


ACTIVE = bool(_engine.mpi_compiled() and launched_by_mpirun() and _engine.mpi_init())
if ACTIVE:
    atexit.register(_engine.mpi_finalize)

RANK, SIZE = _engine.mpi_rank_size()


def is_root(engine=None) -> bool:
    """Whether this process writes the files: rank 0 (of `engine`'s ranks, when one is given),
    or the only process."""
    return (RANK if engine is None else getattr(engine, "rank", 0)) == 0


def _gather(engine, d: dict, id_key: str) -> dict:
    """Every per-particle array of `d` gathered over the ranks, sorted by ID."""
    if engine.ranks == 1:
        return d
    n = len(d[id_key])
    out, gathered = {}, []
    for k, v in d.items():
        if not isinstance(v, np.ndarray) or v.ndim == 0 or v.shape[0] != n:
            out[k] = v
            continue
        a = np.ascontiguousarray(v)
        rows = a.reshape(n, -1)
        if a.dtype == np.float64:
            words = rows
        elif a.dtype.itemsize == 8:
            words = rows.view(np.float64)
        else:
            words = rows.astype(np.uint64).view(np.float64)
        w = words.shape[1]
        g = engine.gather_words(np.ascontiguousarray(words).ravel()).reshape(-1, w)
        if a.dtype != np.float64:
            g = g.view(np.uint64)
            g = g.view(a.dtype) if a.dtype.itemsize == 8 else g.astype(a.dtype)
        out[k] = g.reshape((-1,) + a.shape[1:])
        gathered.append(k)
    order = np.argsort(out[id_key], kind="stable")
    for k in gathered:
        out[k] = out[k][order]
    return out


class Engine(_engine.Engine):
    """The engine, with `arrays()`, `state()` and `len()` over every rank; `local_arrays()` and
    `local_state()` are this rank's own particles."""

    def arrays(self):
        return _gather(self, dict(super().arrays()), "ids")

    def state(self):
        return _gather(self, dict(super().state()), "id")

    def local_arrays(self) -> dict:
        """This rank's own particles' arrays, not gathered (a distributed file's part)."""
        return dict(super().arrays())

    def local_state(self) -> dict:
        """This rank's own particles' state, not gathered (a distributed checkpoint's part)."""
        return dict(super().state())

    def __len__(self):
        return self.global_len()

    def anywhere(self, flag: bool) -> bool:
        """Whether `flag` holds on any rank (the ranks then agree on what to do next)."""
        if self.ranks == 1:
            return bool(flag)
        return bool(self.gather_words(np.array([1.0 if flag else 0.0])).max() > 0)
