"""Snapshots in the SWIFT/GADGET HDF5 layout.

``/Header`` (Time, Dimension, BoxSize, NumPart_Total, ...), ``/Units``,
``/HydroScheme``, ``/Parameters`` (every used parameter) and ``/PartType0``
with Coordinates and Velocities (N x 3, zero-padded below 3-D), Masses,
SmoothingLengths, InternalEnergies, Densities, Pressures, ParticleIDs and
Volumes. Each file is written to a temporary name, fsynced and renamed, so
a file named ``snapshot_NNNN.hdf5`` is always complete.

Under MPI with ``output.distributed``, every rank writes its own particles to
``snapshot_NNNN.R.hdf5`` (the Header's NumPart_ThisFile is the rank's count,
NumPart_Total the run's) and rank 0 then writes ``snapshot_NNNN.hdf5``, a
master file whose PartType0 datasets are HDF5 virtual datasets over the rank
files, in rank order (as SWIFT's distributed snapshots): h5py, swiftsimio and
yt read it as one file. The rank files must stay beside it.

Compatibility with SWIFT's readers (docs/reading-output.md):

- **swiftsimio** needs every ``/Units`` value and the Header's ``Time``,
  ``Dimension``, ``Redshift`` and ``Scale-factor`` as length-1 arrays (as SWIFT
  writes them), the unit exponents and CGS conversion factors on every
  ``PartType0`` dataset, and reads ``/Cosmology``, ``/InternalCodeUnits``,
  ``/Policy``, ``/SubgridScheme`` when present; all are written.
- **yt** recognises a SWIFT file only by ``Header/Code == b"SWIFT"``, so that
  is what vesph writes, and names itself in ``Header/CodeName = "vesph"``
  (and in ``/Code``). yt also needs ``/Policy`` ("cosmological integration"),
  ``/SubgridScheme`` and the periodicity, here ``/RuntimePars``
  ("PeriodicBoundariesOn": SWIFT is periodic on all axes or none, so this is 1
  only when every axis is). yt 4.4 calls ``float()`` on the length-1 arrays
  that swiftsimio needs, which NumPy >= 2.4 refuses (this breaks genuine SWIFT
  snapshots too); :func:`yt_load` loads through a subclass of yt's SWIFT
  frontend that unwraps them.
- **Coordinates are stored shifted into [0, BoxSize)**, as SWIFT and yt assume
  the box starts at the origin. The shift is ``Header/CoordinateOffset``
  (the box's lower corner, also ``Header/BoxLow``): physical position =
  Coordinates + CoordinateOffset. :func:`read_snapshot` adds it back (to within
  rounding). Files without CoordinateOffset (GADGET/SWIFT initial conditions)
  are read unshifted.

:func:`read_snapshot` also reads initial conditions in the plain GADGET/SWIFT
layout: no Dimension (3-D), a scalar or 3-vector BoxSize, the singular dataset
names (InternalEnergy, SmoothingLength, Density, ...), equal masses from the
Header's MassTable. Anything it cannot read raises :class:`SnapshotError`, a
ValueError naming the file and what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import h5py
import numpy as np

from . import __version__
from .errors import InputError
from .distributed import check_sources, rank_file, write_set  # noqa: F401 (rank_file: part of the API)
from .atomic import hdf5_file, output_error

#: the Header's "Snapshot date": fixed, so that restarts reproduce snapshots bit for bit
SNAPSHOT_DATE = "00:00:00 1970-01-01 UTC"

#: engine array name -> PartType0 dataset name
FIELDS = {
    "positions": "Coordinates",
    "velocities": "Velocities",
    "masses": "Masses",
    "smoothing_lengths": "SmoothingLengths",
    "internal_energies": "InternalEnergies",
    "densities": "Densities",
    "pressures": "Pressures",
    "ids": "ParticleIDs",
    "volumes": "Volumes",
    "weights": "Weights",
    "smoothed_weights": "SmoothedWeights",
    "potentials": "Potentials",
}

#: other names of the same datasets in GADGET/SWIFT initial-condition files
ALIASES = {
    "smoothing_lengths": ("SmoothingLength",),
    "internal_energies": ("InternalEnergy",),
    "densities": ("Density",),
    "pressures": ("Pressure",),
    "volumes": ("Volume",),
    "masses": ("Mass",),
}

#: the base units and their /Units names; vesph's code units are 1 (nominally cgs)
UNIT_NAMES = {
    "M": "Unit mass in cgs (U_M)",
    "L": "Unit length in cgs (U_L)",
    "t": "Unit time in cgs (U_t)",
    "I": "Unit current in cgs (U_I)",
    "T": "Unit temperature in cgs (U_T)",
}
_CGS_SYMBOL = {"M": "g", "L": "cm", "t": "s", "I": "A", "T": "K"}


class SnapshotError(InputError):
    """A file that is not a readable snapshot; the message names the file and the problem."""


def snapshot_path(directory, index: int) -> Path:
    return Path(directory) / f"snapshot_{index:04d}.hdf5"




def _pad3(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


def _quantity_units(dim: int) -> dict:
    """Unit exponents {M, L, t} of the quantities the engine builds weights from (vesph.params.SCHEMES)."""
    return {"mass": {"M": 1.0}, "thermal_energy": {"M": 1.0, "L": 2.0, "t": -2.0},
            "pressure": {"M": 1.0, "L": 2.0 - dim, "t": -2.0}, "volume": {"L": float(dim)}}


def _weight_units(scheme: str, dim: int, params: dict) -> Optional[dict]:
    """Unit exponents of the weight Z = Π quantity^power as the engine describes it (formulations.md §1),
    or None when unknown (a scheme this build lacks, or a power set by a setting not recorded)."""
    from .params import SCHEMES

    if scheme not in SCHEMES:
        return None
    units = _quantity_units(dim)
    z: dict = {}
    for quantity, power in SCHEMES[scheme]["weight"].items():
        if isinstance(power, str):              # a setting's value, e.g. pa's alpha
            power = params.get(f"scheme.{power}")
            if power is None:
                return None
        for k, e in units[quantity].items():
            z[k] = z.get(k, 0.0) + float(power) * e
    return z


def _dataset_units(dim: int, scheme: str, params: dict) -> dict:
    """PartType0 dataset -> (unit exponents {M, L, t, I, T}, description).

    Exponents follow the run's dimension: a density is mass per length^D and a
    pressure is a force per length^(D-1).
    """
    d = float(dim)
    units = {
        "Coordinates": ({"L": 1.0}, "Co-moving positions of the particles (stored shifted into [0, BoxSize); "
                        "add Header/CoordinateOffset for vesph's positions)"),
        "Velocities": ({"L": 1.0, "t": -1.0}, "Peculiar velocities of the particles"),
        "Masses": ({"M": 1.0}, "Masses of the particles"),
        "SmoothingLengths": ({"L": 1.0}, "Smoothing lengths h = 2 sigma of the kernel; support H = gamma_K h"),
        "InternalEnergies": ({"L": 2.0, "t": -2.0}, "Specific internal energies of the particles"),
        "Densities": ({"M": 1.0, "L": -d}, f"Densities of the particles (mass per length^{dim})"),
        "Pressures": ({"M": 1.0, "L": 2.0 - d, "t": -2.0}, "Pressures of the particles"),
        "ParticleIDs": ({}, "Unique IDs of the particles"),
        "Volumes": ({"L": d}, f"Volume elements V = Z / y of the particles (length^{dim})"),
        "Potentials": ({"L": 2.0, "t": -2.0}, "Gravitational potentials of the particles (self-gravity plus "
                       "the external potential)"),
    }
    z = _weight_units(scheme, dim, params)
    what = "" if z is not None else " (units depend on the scheme; unknown here, marked dimensionless)"
    units["Weights"] = (z or {}, f"Scheme weights Z of the particles{what}")
    y = None if z is None else dict(z, L=z.get("L", 0.0) - d)
    units["SmoothedWeights"] = (y or {}, f"Smoothed weights y = sum_j Z_j W_ij of the particles{what}")
    return units


def _unit_attributes(exponents: dict, unit_values: dict, description: str) -> dict:
    factor = 1.0
    expression = []
    for k in UNIT_NAMES:
        e = exponents.get(k, 0.0)
        if e != 0.0:
            factor *= unit_values[k] ** e
            expression.append(f"{_CGS_SYMBOL[k]}^{e:g}" if e != 1.0 else _CGS_SYMBOL[k])
    attrs = {f"U_{k} exponent": np.array([float(exponents.get(k, 0.0))]) for k in UNIT_NAMES}
    attrs.update({
        "h-scale exponent": np.array([0.0]),
        "a-scale exponent": np.array([0.0]),
        "Conversion factor to CGS (not including cosmological corrections)": np.array([factor]),
        "Conversion factor to physical CGS (including cosmological corrections)": np.array([factor]),
        "Expression for physical CGS units": np.bytes_(" ".join(expression) or "[ - ] "),
        "Description": np.bytes_(description),
        "Value stored as physical": np.array([0], dtype=np.int32),
        "Property can be converted to comoving": np.array([1], dtype=np.int32),
    })
    return attrs


def _run_name(params: dict) -> str:
    name = params.get("problem.name") or params.get("initial_conditions.file")
    return str(name) if name not in (None, "null", "") else "vesph"


def write_snapshot(path, arrays: dict, *, time: float, dim: int, box_lo, box_hi, periodic,
                   scheme: str, kernel: str, gamma: float, params: Optional[dict] = None,
                   extra_header: Optional[dict] = None, total: Optional[int] = None, files: int = 1) -> Path:
    """Writes one snapshot atomically; `arrays` is the engine's `arrays()` dict.

    Positions are stored shifted by -box_lo into [0, BoxSize) (see the module docstring).
    `total` and `files`: the run's particle count and the files of the snapshot, for
    one rank's file of a distributed snapshot (default: this file is the whole).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise output_error(path, e) from None
    params = dict(params or {})
    order = np.argsort(arrays["ids"], kind="stable")
    n = len(order)
    box_lo = np.asarray(box_lo, dtype=float).reshape(-1)
    box_hi = np.asarray(box_hi, dtype=float).reshape(-1)
    periodic = np.broadcast_to(np.asarray(periodic, dtype=bool), (dim,))
    box = np.ones(3)
    box[:dim] = box_hi - box_lo
    offset = np.pad(box_lo, (0, 3 - dim))
    unit_values = {k: 1.0 for k in UNIT_NAMES}
    with hdf5_file(path) as f:
        h = f.create_group("Header")
        h.attrs["Time"] = np.array([float(time)])
        h.attrs["Dimension"] = np.array([int(dim)], dtype=np.int32)
        h.attrs["BoxSize"] = box
        h.attrs["BoxLow"] = offset
        h.attrs["CoordinateOffset"] = offset
        h.attrs["Periodic"] = np.pad(periodic.astype(np.int32), (0, 3 - dim))
        h.attrs["NumPart_Total"] = np.array([n if total is None else total, 0, 0, 0, 0, 0], dtype=np.uint64)
        h.attrs["NumPart_ThisFile"] = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
        h.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
        h.attrs["NumFilesPerSnapshot"] = np.array([files], dtype=np.int32)
        h.attrs["MassTable"] = np.zeros(6)
        h.attrs["Flag_Entropy_ICs"] = np.zeros(6, dtype=np.uint32)
        h.attrs["Redshift"] = np.array([0.0])
        h.attrs["Scale-factor"] = np.array([1.0])
        h.attrs["Code"] = np.bytes_("SWIFT")       # what yt's SWIFT frontend requires
        h.attrs["CodeName"] = "vesph"             # what wrote the file
        h.attrs["CodeVersion"] = __version__
        h.attrs["RunName"] = np.bytes_(_run_name(params))
        h.attrs["OutputType"] = np.bytes_("FullVolume")
        # swiftsimio parses this field; a wall-clock date would make a resumed run's
        # snapshots differ from an uninterrupted run's, so it is a fixed epoch
        # (the file's own modification time tells when it was written)
        h.attrs["Snapshot date"] = np.bytes_(SNAPSHOT_DATE)
        for k, v in (extra_header or {}).items():
            h.attrs[k] = v
        for group in ("Units", "InternalCodeUnits"):
            u = f.create_group(group)
            for k, name in UNIT_NAMES.items():
                u.attrs[name] = np.array([unit_values[k]])
        c = f.create_group("Code")
        c.attrs["Code"] = np.bytes_("vesph")
        c.attrs["CodeVersion"] = np.bytes_(__version__)
        f.create_group("Cosmology").attrs["Cosmological run"] = np.array([0], dtype=np.int32)
        pol = f.create_group("Policy")
        # what ran, as SWIFT's Policy flags record it (the defaults where `params` is silent)
        policy = {"cosmological integration": False, "hydro": bool(params.get("hydro.forces", True)),
                  "self gravity": bool(params.get("gravity.enabled", False)),
                  "external gravity": str(params.get("external.potential", "none")) != "none"}
        for k, v in policy.items():
            pol.attrs[k] = np.int32(v)
        f.create_group("RuntimePars").attrs["PeriodicBoundariesOn"] = np.int32(bool(np.all(periodic)))
        f.create_group("SubgridScheme")
        s = f.create_group("HydroScheme")
        s.attrs["Scheme"] = scheme
        s.attrs["Kernel function"] = kernel
        s.attrs["Adiabatic index"] = float(gamma)
        s.attrs["Dimension"] = np.array([int(dim)], dtype=np.int32)
        p = f.create_group("Parameters")
        for k, v in params.items():
            p.attrs[k] = "null" if v is None else (v if isinstance(v, (bool, int, float, str)) else str(v))
        g = f.create_group("PartType0")
        units = _dataset_units(dim, scheme, params)
        for key, name in FIELDS.items():
            if key not in arrays:
                continue
            a = np.asarray(arrays[key])[order]
            if key == "positions":
                a = _shift_into_box(a, box_lo, box_hi, periodic)
            if a.ndim == 2:
                a = _pad3(a)
            ds = g.create_dataset(name, data=a)
            exps, desc = units[name]
            for k, v in _unit_attributes(exps, unit_values, desc).items():
                ds.attrs[k] = v
    return path


def write_distributed_snapshot(path, engine, local: dict, **kw) -> Path:
    """Collective: this rank's particles `local` (its `arrays()`, not gathered) into
    ``rank_file(path, rank)``, then rank 0 the master file `path` over every rank's
    (:mod:`vesph.distributed`), whose Header counts every particle, in one file.
    `kw` are `write_snapshot`'s keywords."""
    ranks = engine.ranks

    def header(f, total):
        h = f["Header"]
        h.attrs["NumPart_ThisFile"] = np.array([total, 0, 0, 0, 0, 0], dtype=np.uint64)
        h.attrs["NumFilesPerSnapshot"] = np.array([1], dtype=np.int32)
        h.attrs["Virtual"] = np.array([1], dtype=np.int32)

    return write_set(engine, path, len(local["ids"]),
                     lambda part, total: write_snapshot(part, local, total=total, files=ranks, **kw),
                     "PartType0", header)


def _shift_into_box(pos: np.ndarray, lo: np.ndarray, hi: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """pos - lo. On periodic axes a particle inside [lo, hi) stays inside [0, L) although
    rounding can land pos - lo on L; particles outside the box are left where they are."""
    pos = np.asarray(pos, dtype=float).reshape(len(pos), -1)
    s = pos - lo
    size = hi - lo
    for k in np.flatnonzero(periodic):
        inside = (pos[:, k] >= lo[k]) & (pos[:, k] < hi[k])
        s[inside & (s[:, k] >= size[k]), k] = np.nextafter(size[k], 0.0)
        s[inside & (s[:, k] < 0.0), k] = 0.0
    return s


def _unshift(stored: np.ndarray, offset: np.ndarray, box: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """stored + offset, the inverse of _shift_into_box: stored in [0, L) gives [lo, hi) on periodic axes."""
    pos = stored + offset
    hi = offset + box
    for k in np.flatnonzero(periodic):
        inside = (stored[:, k] >= 0.0) & (stored[:, k] < box[k])
        pos[inside & (pos[:, k] >= hi[k]), k] = np.nextafter(hi[k], offset[k])
        pos[inside & (pos[:, k] < offset[k]), k] = offset[k]
    return pos


# --------------------------------------------------------------------------- reading


def _scalar(value, what: str, kind=float):
    """A number stored as a scalar or a length-1 array (SWIFT writes the latter)."""
    a = np.asarray(value)
    if a.size != 1 or a.dtype.kind not in "biuf":
        raise ValueError(f"{what} must be a single number, got {value!r}")
    x = a.reshape(-1)[0]
    if kind is int and not (np.isfinite(x) and float(x).is_integer()):
        raise ValueError(f"{what} must be a whole number, got {x!r}")
    return kind(x)


def _numeric(ds, name: str) -> np.ndarray:
    if not isinstance(ds, h5py.Dataset):
        raise ValueError(f"PartType0/{name} is not a dataset")
    if ds.dtype.kind not in "biuf":
        raise ValueError(f"PartType0/{name} holds {ds.dtype}, not numbers")
    return ds[()]


def read_snapshot(path) -> dict:
    """Reads a snapshot into {'time', 'dim', 'box_lo', 'box_hi', 'periodic', 'scheme', 'params', field: array}.

    Vector fields are cut back to the snapshot's dimension and positions are
    physical (CoordinateOffset added back). Also reads GADGET/SWIFT initial
    conditions (module docstring). Raises SnapshotError (a ValueError) for a
    file it cannot read and FileNotFoundError for a missing one.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise SnapshotError(f"{path}: not an HDF5 file ({e})") from None
    try:
        with f:
            return _read(f)
    except SnapshotError:
        raise
    except (KeyError, ValueError, TypeError, IndexError, AttributeError, OSError, RuntimeError,
            OverflowError) as e:
        raise SnapshotError(f"{path}: not a readable SWIFT/GADGET snapshot: {e}") from None


def _read(f: h5py.File) -> dict:
    if not isinstance(f.get("Header"), h5py.Group):
        raise ValueError("no /Header group")
    if not isinstance(f.get("PartType0"), h5py.Group):
        raise ValueError("no /PartType0 group (gas particles)")
    check_sources(f, "PartType0")
    h = f["Header"].attrs
    dim = _scalar(h["Dimension"], "Header/Dimension", int) if "Dimension" in h else 3
    if dim not in (1, 2, 3):
        raise ValueError(f"Header/Dimension must be 1, 2 or 3, got {dim}")
    if "BoxSize" not in h:
        raise ValueError("Header lacks BoxSize")
    box = np.asarray(h["BoxSize"])
    if box.dtype.kind not in "biuf" or box.size not in (1, 3):
        raise ValueError(f"Header/BoxSize must be a number or 3 numbers, got {h['BoxSize']!r}")
    box = np.repeat(box.astype(float).reshape(-1), 3) if box.size == 1 else box.astype(float).reshape(-1)
    if not np.all(np.isfinite(box[:dim]) & (box[:dim] > 0)):
        raise ValueError(f"Header/BoxSize must be positive and finite, got {box}")
    nfiles = _scalar(h["NumFilesPerSnapshot"], "Header/NumFilesPerSnapshot", int) if "NumFilesPerSnapshot" in h else 1
    if nfiles > 1:
        raise ValueError(f"a snapshot split over {nfiles} files; vesph reads single-file snapshots only")

    def vec3(name, default):
        if name not in h:
            return np.asarray(default, dtype=float)
        a = np.asarray(h[name])
        if a.dtype.kind not in "biuf" or a.size not in (dim, 3):
            raise ValueError(f"Header/{name} must have {dim} or 3 numbers, got {h[name]!r}")
        return np.pad(a.astype(float).reshape(-1), (0, 3 - a.size))

    offset = vec3("CoordinateOffset", np.zeros(3))[:dim]
    lo = vec3("BoxLow", np.pad(offset, (0, 3 - dim)))[:dim]
    periodic = np.asarray(h["Periodic"]).reshape(-1)[:dim].astype(bool) if "Periodic" in h else np.ones(dim, bool)
    if periodic.size != dim:
        raise ValueError(f"Header/Periodic must have {dim} entries")
    out = dict(time=_scalar(h["Time"], "Header/Time") if "Time" in h else 0.0, dim=dim, box_lo=lo,
               box_hi=lo + box[:dim], periodic=periodic)
    if isinstance(f.get("HydroScheme"), h5py.Group):
        hs = f["HydroScheme"].attrs
        out["scheme"] = _text(hs.get("Scheme", ""))
        if "Kernel function" in hs:
            out["kernel"] = _text(hs["Kernel function"])
        if "Adiabatic index" in hs:
            out["gamma"] = _scalar(hs["Adiabatic index"], "HydroScheme/Adiabatic index")
    if isinstance(f.get("Parameters"), h5py.Group):
        out["params"] = dict(f["Parameters"].attrs)

    g = f["PartType0"]
    for key, name in FIELDS.items():
        found = next((nm for nm in (name,) + ALIASES.get(key, ()) if nm in g), None)
        if found is None:
            continue
        a = _numeric(g[found], found)
        if key in ("positions", "velocities"):
            if a.ndim == 1 and dim == 1:
                a = a[:, None]
            if a.ndim != 2 or a.shape[1] < dim:
                raise ValueError(f"PartType0/{found} must have shape (N, 3) or (N, {dim}), got {a.shape}")
            a = a[:, :dim].astype(float)
        elif a.ndim != 1:
            raise ValueError(f"PartType0/{found} must be one number per particle, got shape {a.shape}")
        out[key] = a
    if "positions" not in out:
        raise ValueError("PartType0 lacks Coordinates")
    n = len(out["positions"])
    if "masses" not in out and "MassTable" in h:
        table = np.asarray(h["MassTable"]).reshape(-1)
        if table.dtype.kind in "biuf" and table.size and table[0] > 0:
            out["masses"] = np.full(n, float(table[0]))
    for key in FIELDS:
        if key in out and len(out[key]) != n:
            raise ValueError(f"PartType0/{FIELDS[key]}: lengths differ ({len(out[key])} {key} for "
                             f"{n} particles)")
    for name in ("NumPart_ThisFile", "NumPart_Total"):
        count = _gas_count(h, name)
        if count is not None and count != n:
            raise ValueError(f"Header/{name} gives {count} gas particles, but PartType0 holds {n}")
    entropy = np.asarray(h.get("Flag_Entropy_ICs", 0)).reshape(-1)
    if entropy.size and entropy.dtype.kind in "biuf" and entropy[0] != 0 and "internal_energies" in out:
        raise ValueError("Header/Flag_Entropy_ICs is set: the file holds entropies, "
                         "vesph needs specific internal energies")
    if np.any(offset != 0.0):
        out["positions"] = _unshift(out["positions"], offset, box[:dim], periodic)
    return out


def _gas_count(h, name: str):
    """The Header's count of gas particles (type 0) in `name`, with NumPart_Total_HighWord for the total;
    None when the Header has no such count."""
    if name not in h:
        return None
    a = np.asarray(h[name]).reshape(-1)
    if not a.size or a.dtype.kind not in "iu":
        return None
    count = int(a[0])
    if name == "NumPart_Total" and "NumPart_Total_HighWord" in h:
        high = np.asarray(h["NumPart_Total_HighWord"]).reshape(-1)
        if high.size and high.dtype.kind in "iu":
            count += int(high[0]) << 32
    return count


def _text(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


# --------------------------------------------------------------------------- yt

_YT_DATASET = None


def yt_frontend():
    """The yt dataset class for vesph snapshots, registered with yt on first call.

    It is yt's SWIFT frontend with header values read as scalars when stored as
    length-1 arrays (SWIFT's convention, which yt 4.4 cannot read under NumPy >= 2.4).
    Once registered, plain ``yt.load(path)`` picks it for files with CodeName "vesph".
    """
    global _YT_DATASET
    if _YT_DATASET is None:
        from yt.frontends.swift.api import SwiftDataset

        class VesphSwiftDataset(SwiftDataset):
            def _get_info_attributes(self, dataset):
                with h5py.File(self.filename, mode="r") as handle:
                    attrs = dict(handle[dataset].attrs) if dataset in handle else {}
                return {k: (v.reshape(-1)[0] if isinstance(v, np.ndarray) and v.size == 1 else v)
                        for k, v in attrs.items()}

            def _parse_parameter_file(self):
                super()._parse_parameter_file()
                # yt's SWIFT frontend sets one periodicity flag per dimension, but its particle
                # index wants three; take vesph's per-axis flags (unused axes are not periodic)
                flags = np.asarray(self.parameters["header"].get("Periodic", np.ones(3)), dtype=bool).reshape(-1)
                self._periodicity = tuple(bool(x) for x in np.pad(flags, (0, max(0, 3 - flags.size)))[:3])

            @classmethod
            def _is_valid(cls, filename, *args, **kwargs) -> bool:
                try:
                    with h5py.File(filename, mode="r") as handle:
                        return _text(handle["Header"].attrs.get("CodeName", "")) == "vesph"
                except (OSError, KeyError, TypeError):
                    return False

        _YT_DATASET = VesphSwiftDataset
    return _YT_DATASET


def yt_load(path, **kwargs):
    """``yt.load`` for a vesph snapshot, through :func:`yt_frontend`."""
    return yt_frontend()(str(path), **kwargs)
