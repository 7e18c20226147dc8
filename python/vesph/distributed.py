"""Files written by every MPI rank and one master file over them.

A distributed file set is ``NAME.R.hdf5`` per rank R, each with the same
groups and attributes and one group of per-particle datasets holding that
rank's particles, and ``NAME.hdf5``, the master: rank 0's groups and
attributes, with that group's datasets as HDF5 virtual datasets that
concatenate the ranks' datasets in rank order. Any HDF5 reader sees the
master as one file. Source names are relative to the master, so the set can
be moved as a whole; a master whose rank files are missing is refused by
:func:`check_sources` (HDF5 itself would read zeros).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional, Sequence

import h5py
import numpy as np

from .atomic import hdf5_file


def rank_file(path, rank: int) -> Path:
    """The file of rank `rank`'s particles behind the master file `path`."""
    path = Path(path)
    return path.with_name(f"{path.stem}.{rank}{path.suffix}")


def write_master(path, counts: Sequence[int], group: str,
                 adjust: Optional[Callable[[h5py.File, int], None]] = None) -> Path:
    """Writes the master file `path` over the rank files ``rank_file(path, r)``
    already written, with `counts[r]` particles each: every group and attribute of
    rank 0's file, `group`'s datasets virtual over all ranks, then `adjust(file, total)`.
    Atomic: written to a temporary name, fsynced and renamed."""
    path = Path(path)
    total = int(sum(counts))
    with h5py.File(rank_file(path, 0), "r") as first, hdf5_file(path) as f:
        for name in first:
            if name != group:
                first.copy(first[name], f, name=name)
        for k, v in first.attrs.items():
            f.attrs[k] = v
        g = f.create_group(group)
        for k, v in first[group].attrs.items():
            g.attrs[k] = v
        for name, ds in first[group].items():
            layout = h5py.VirtualLayout(shape=(total,) + ds.shape[1:], dtype=ds.dtype)
            at = 0
            for r, n in enumerate(counts):
                if n:
                    src = h5py.VirtualSource(rank_file(path, r).name, f"{group}/{name}",
                                             shape=(int(n),) + ds.shape[1:])
                    layout[at:at + int(n)] = src
                at += int(n)
            v = g.create_virtual_dataset(name, layout)
            for k, a in ds.attrs.items():
                v.attrs[k] = a
        if adjust is not None:
            adjust(f, total)
    return path


def write_set(engine, path, count: int, write_part: Callable[[Path, int], object], group: str,
              adjust: Optional[Callable[[h5py.File, int], None]] = None) -> Path:
    """Collective: every rank writes its part, `count` particles, with
    `write_part(rank_file(path, rank), total)` (`total` over all ranks), then rank 0
    the master `path` over them (:func:`write_master`). The master exists only once
    every part is complete, and every rank returns after it."""
    from .parallel import is_root

    counts = engine.gather_words(np.array([float(count)])).astype(np.int64)
    write_part(rank_file(path, engine.rank), int(counts.sum()))
    engine.gather_words(np.zeros(1))  # every part is complete before the master names it
    if is_root(engine):
        write_master(path, counts, group, adjust)
    engine.gather_words(np.zeros(1))
    return Path(path)


def check_sources(f: h5py.File, group: str) -> None:
    """Raises ValueError naming the first rank file a master's `group` needs and lacks."""
    if group not in f:
        return
    here = Path(f.filename).parent
    for ds in f[group].values():
        if isinstance(ds, h5py.Dataset) and ds.is_virtual:
            for src in ds.virtual_sources():
                if not (here / src.file_name).exists():
                    raise ValueError(f"{f.filename}: its rank file {src.file_name} is missing "
                                     f"(a distributed file set must stay together)")
