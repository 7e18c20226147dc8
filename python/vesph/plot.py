"""Plots: runs against exact solutions, and snapshots as profiles, maps, slices,
projections and movies (``vesph plot``, ``vesph movie``).

Maps are SPH interpolations of the particles onto a grid, in numpy, with the
snapshot's kernel evaluated by the engine itself (``vesph._engine.kernel_values``).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Optional

import numpy as np

from . import _engine
from .analysis import binned, tube_fields


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


LABELS = {"rho": r"density $\rho$", "v": r"velocity $v_x$", "p": r"pressure $P$", "u": r"internal energy $u$"}


def shock_tube(runs: dict, exact, time: float, out, title: str = "", dim: int = 1, window: float = 0.5):
    """Density, velocity, pressure and internal energy against x for each run.

    `runs` maps a label (e.g. the scheme) to engine/snapshot arrays; `exact(x, t)`
    gives the exact profiles. In 2-D and 3-D the particles are binned along x.
    Grey bands (in the legend) mark |x| > window, outside the L1 errors.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    xs = np.linspace(-1.0, 1.0, 2000)
    ex = exact(xs, time)
    for ax, q in zip(axes.ravel(), ("rho", "v", "p", "u")):
        ax.plot(xs, ex[q], "k-", lw=1.2, label="exact")
        for label, arrays in runs.items():
            f = tube_fields(arrays)
            if dim == 1:
                ax.plot(f["x"], f[q], ".", ms=2.5, label=label)
            else:
                # bins about as wide as the particles' smoothing lengths, so none is empty
                width = 1.5 * np.percentile(arrays["smoothing_lengths"], 90)
                edges = np.linspace(-1, 1, max(8, int(2.0 / width)) + 1)
                centres, means = binned(f["x"], f[q], edges)
                ax.plot(centres, means, ".-", lw=1.0, ms=3, label=f"{label} (binned in x)")
        ax.axvspan(-1, -window, color="0.92", lw=0, label=f"not in the L1 errors (|x| > {window:g})")
        ax.axvspan(window, 1, color="0.92", lw=0)
        ax.set_ylabel(LABELS[q])
        ax.set_xlim(-1, 1)
    for ax in axes[1]:
        ax.set_xlabel("x")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or f"t = {time:g}")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# --------------------------------------------------------------------------- SPH kernels
#
# The engine's own kernels (crates/vesph-core/src/kernel.rs, through vesph._engine.kernel_values):
# W(r, h) = C_D / H^D f(r/H) with support H = gamma_K h and h twice the kernel's standard deviation
# (Dehnen & Aly 2012).

KERNELS = tuple(_engine.KERNELS)


class Kernel:
    """An SPH kernel in `dim` dimensions: ``w(r, h)``, the support ratio ``gamma`` = H/h."""

    def __init__(self, name: str = "cubic", dim: int = 3):
        if name not in KERNELS:
            raise ValueError(f"unknown kernel '{name}' (known: {', '.join(KERNELS)})")
        if dim not in (1, 2, 3):
            raise ValueError(f"kernel dimension must be 1, 2 or 3, got {dim}")
        self.name, self.dim = name, dim
        self.gamma = _engine.kernel_values(name, dim, np.zeros(1), np.ones(1))[1]
        self._column = None

    def support(self, h):
        """The support radius H = gamma_K h."""
        return self.gamma * np.asarray(h, dtype=float)

    def w(self, r, h) -> np.ndarray:
        """W(r, h) in 1 / length^dim."""
        r, h = np.broadcast_arrays(np.asarray(r, dtype=float), np.asarray(h, dtype=float))
        values, _ = _engine.kernel_values(self.name, self.dim, np.ascontiguousarray(r).ravel(),
                                          np.ascontiguousarray(h).ravel())
        return values.reshape(r.shape)[()]

    def column(self, r, h) -> np.ndarray:
        """The 3-D kernel integrated along a line of sight at projected distance r (1 / length^2)."""
        if self.dim != 3:
            raise ValueError("the column (projected) kernel is that of a 3-D kernel")
        if self._column is None:
            # h = 1: the column at q = r/H, 2 int_0^sqrt(H^2 - r^2) W(sqrt(r^2 + z^2), 1) dz (Gauss-Legendre)
            qs = np.linspace(0.0, 1.0, 513)
            x, w = np.polynomial.legendre.leggauss(64)
            half = self.gamma * np.sqrt(np.clip(1.0 - qs * qs, 0.0, None))
            z = 0.5 * half[:, None] * (x + 1.0)
            radius = np.sqrt((self.gamma * qs[:, None]) ** 2 + z**2)
            values = self.w(radius, 1.0)
            self._column = (qs, half * (values * w).sum(axis=1))
        h = np.asarray(h, dtype=float)
        return np.interp(np.asarray(r) / self.support(h), *self._column, right=0.0) / h**2


# --------------------------------------------------------------------------- SPH interpolation onto grids


def _images(points: np.ndarray, radius: np.ndarray, lo, hi, periodic) -> tuple:
    """Particle positions plus their periodic images that reach into the box; (points, index of original)."""
    pts, idx = points, np.arange(len(points))
    for k in range(points.shape[1]):
        if not periodic[k]:
            continue
        size = hi[k] - lo[k]
        near_lo = pts[:, k] - lo[k] < radius[idx]
        near_hi = hi[k] - pts[:, k] < radius[idx]
        lo_img = pts[near_lo].copy()
        lo_img[:, k] += size
        hi_img = pts[near_hi].copy()
        hi_img[:, k] -= size
        pts = np.concatenate([pts, lo_img, hi_img])
        idx = np.concatenate([idx, idx[near_lo], idx[near_hi]])
    return pts, idx


def grid_shape(lo, hi, resolution: int) -> tuple:
    """Cells along each of two axes: `resolution` along the longer one, square cells."""
    if not (isinstance(resolution, (int, np.integer)) and resolution >= 1):
        raise ValueError(f"resolution must be a positive whole number of map cells, got {resolution!r}")
    size = np.asarray(hi, float) - np.asarray(lo, float)
    cell = size.max() / resolution
    return tuple(int(max(4, round(s / cell))) for s in size)


def interpolate_map(positions, values, volumes, h, box_lo, box_hi, periodic, *, kernel: str = "cubic",
                    resolution: int = 256, mode: str = "map", plane: Optional[float] = None,
                    normalise: bool = False, weights=None, chunk: int = 20000) -> np.ndarray:
    """SPH interpolation f(x) = sum_j V_j f_j W(|x - x_j|, h_j) at the centres of a grid.

    2-D runs (mode "map"): a map over the box. 3-D runs: "slice", the plane z =
    `plane` (default the mid-plane), or "projection", the column integral
    int f dz (the kernel integrated along z). Periodic axes wrap. With
    `normalise`, divides by sum_j V_j W (Shepard), which is exact for a constant
    field even near walls. `weights` replaces V_j (e.g. by m_j for a mass-weighted
    projection). Returns an array (nx, ny): axis 0 is x. Particles go `chunk` at a time.
    """
    from scipy.spatial import cKDTree

    pos = np.asarray(positions, dtype=float)
    dim = pos.shape[1]
    lo, hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    periodic = np.broadcast_to(np.asarray(periodic, bool), (dim,))
    if dim == 2 and mode != "map":
        raise ValueError(f"a 2-D run gives a map, not a {mode}")
    if dim == 3 and mode not in ("slice", "projection"):
        raise ValueError(f"a 3-D run gives a slice or a projection, not a {mode}")
    if dim == 1:
        raise ValueError("a 1-D run is a profile, not a map")
    k = Kernel(kernel, dim)
    h = np.asarray(h, dtype=float)
    weight = np.asarray(volumes if weights is None else weights, dtype=float)
    f = np.asarray(values, dtype=float)
    big_h = k.support(h)
    plane_pos = pos[:, :2]
    radius = big_h.copy()
    dz = None
    if dim == 3 and mode == "slice":
        z0 = 0.5 * (lo[2] + hi[2]) if plane is None else float(plane)
        dz = pos[:, 2] - z0
        if periodic[2]:
            size = hi[2] - lo[2]
            dz -= size * np.round(dz / size)
        keep = np.abs(dz) < big_h
        plane_pos, radius, dz = plane_pos[keep], np.sqrt(big_h[keep] ** 2 - dz[keep] ** 2), dz[keep]
        h, weight, f = h[keep], weight[keep], f[keep]
    nx, ny = grid_shape(lo[:2], hi[:2], resolution)
    xs = lo[0] + (np.arange(nx) + 0.5) * (hi[0] - lo[0]) / nx
    ys = lo[1] + (np.arange(ny) + 0.5) * (hi[1] - lo[1]) / ny
    centres = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    tree = cKDTree(centres)
    pts, owner = _images(plane_pos, radius, lo[:2], hi[:2], periodic[:2])
    total = np.zeros(len(centres))
    norm = np.zeros(len(centres)) if normalise else None
    for start in range(0, len(pts), chunk):
        p, j = pts[start:start + chunk], owner[start:start + chunk]
        hits = tree.query_ball_point(p, r=radius[j], return_sorted=False)
        counts = np.fromiter((len(x) for x in hits), dtype=np.intp, count=len(hits))
        if counts.sum() == 0:
            continue
        cell = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.intp, count=counts.sum())
        part = np.repeat(j, counts)
        r2 = np.sum((centres[cell] - np.repeat(p, counts, axis=0)) ** 2, axis=1)
        if dim == 3 and mode == "projection":
            w = k.column(np.sqrt(r2), h[part])
        else:
            if dz is not None:
                r2 = r2 + dz[part] ** 2
            w = k.w(np.sqrt(r2), h[part])
        total += np.bincount(cell, weights=weight[part] * f[part] * w, minlength=len(centres))
        if normalise:
            norm += np.bincount(cell, weights=weight[part] * w, minlength=len(centres))
    if normalise:
        with np.errstate(invalid="ignore", divide="ignore"):
            total = np.where(norm > 0, total / norm, np.nan)
    return total.reshape(nx, ny)


# --------------------------------------------------------------------------- snapshot plots

#: --field -> (snapshot array, label)
FIELD_CHOICES = {
    "rho": ("densities", r"density $\rho$"),
    "P": ("pressures", r"pressure $P$"),
    "u": ("internal_energies", r"internal energy $u$"),
    "v": ("velocities", r"velocity $v_x$ (1-D), speed $|v|$ (2-D, 3-D)"),
    "vx": ("velocities", r"velocity $v_x$"),
    "vy": ("velocities", r"velocity $v_y$"),
    "vz": ("velocities", r"velocity $v_z$"),
    "V": ("volumes", r"volume element $V$"),
}
_EXACT_KEY = {"rho": "rho", "P": "p", "u": "u", "v": "v", "vx": "v"}


def _field_name(field: str) -> str:
    if field == "p":
        return "P"
    if field not in FIELD_CHOICES:
        raise ValueError(f"unknown field '{field}' (known: {', '.join(FIELD_CHOICES)})")
    return field


def field_values(snap: dict, field: str) -> np.ndarray:
    """The per-particle values of a --field from a read_snapshot dict."""
    field = _field_name(field)
    key = FIELD_CHOICES[field][0]
    if key == "volumes" and key not in snap and "densities" in snap and "masses" in snap:
        return snap["masses"] / snap["densities"]
    if key not in snap:
        raise ValueError(f"the snapshot has no {key} for --field {field}")
    a = snap[key]
    if field == "v":
        return a[:, 0] if a.shape[1] == 1 else np.linalg.norm(a, axis=1)
    if field in ("vx", "vy", "vz"):
        axis = "xyz".index(field[1])
        if axis >= a.shape[1]:
            raise ValueError(f"--field {field} needs a run of at least {axis + 1} dimensions")
        return a[:, axis]
    return a


def _snapshot_kernel(snap: dict) -> str:
    k = snap.get("kernel", "cubic")
    return k if k in KERNELS else "cubic"


def _volumes(snap: dict) -> np.ndarray:
    if "volumes" in snap:
        return snap["volumes"]
    if "densities" in snap and "masses" in snap:
        return snap["masses"] / snap["densities"]
    raise ValueError("the snapshot has neither Volumes nor Masses and Densities: cannot interpolate")


def exact_for(snap: dict):
    """exact(x, t) of the built-in problem named in the snapshot's /Parameters, or None."""
    from . import problems
    from .params import SCHEMA

    params = snap.get("params") or {}
    name = params.get("problem.name")
    if isinstance(name, bytes):
        name = name.decode()
    if not name or name not in problems.GENERATORS or params.get("initial_conditions.file") not in (None, "null"):
        return None
    try:
        gamma = float(params.get("hydro.gamma", snap.get("gamma", 5.0 / 3.0)))
        resolution = int(params.get("problem.resolution", 0))
        # the problem's own keys (riemann's problem.test); snapshots written before a key existed
        # ran at its default
        own = {k: int(params.get(f"problem.{k}", SCHEMA["problem"][k].default))
               for k in problems.SPECS[str(name)].keys}
        return problems.make(str(name), int(snap["dim"]), resolution, gamma, **own).exact
    except (ValueError, TypeError, KeyError):
        return None


def snapshot_map(snap: dict, field: str = "rho", view: Optional[str] = None, resolution: int = 256) -> np.ndarray:
    """The 2-D map of a --field for a 2-D (map) or 3-D (slice / projection) snapshot.

    Projections of rho are column densities int rho dz; of any other field the
    mass-weighted mean along z.
    """
    dim = snap["dim"]
    view = view or ("map" if dim == 2 else "slice")
    if "smoothing_lengths" not in snap:
        raise ValueError("the snapshot has no smoothing lengths: cannot interpolate")
    common = dict(kernel=_snapshot_kernel(snap), resolution=resolution, mode=view)
    args = (snap["positions"], snap["box_lo"], snap["box_hi"], snap["periodic"])
    f = field_values(snap, field)
    pos, lo, hi, per = args
    if view == "projection" and _field_name(field) != "rho":
        m = snap["masses"]
        num = interpolate_map(pos, f, None, snap["smoothing_lengths"], lo, hi, per, weights=m, **common)
        den = interpolate_map(pos, np.ones_like(f), None, snap["smoothing_lengths"], lo, hi, per, weights=m,
                              **common)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(den > 0, num / den, np.nan)
    return interpolate_map(pos, f, _volumes(snap), snap["smoothing_lengths"], lo, hi, per, **common)


def _view_label(field: str, view: str) -> str:
    label = FIELD_CHOICES[_field_name(field)][1]
    if view == "projection":
        return r"column density $\int\rho\,dz$" if _field_name(field) == "rho" else f"{label}, mass-weighted along z"
    return label


def _draw_map(ax, snap, image, field, view, log=False, vmin=None, vmax=None):
    lo, hi = snap["box_lo"], snap["box_hi"]
    from matplotlib.colors import LogNorm

    norm = LogNorm(vmin=vmin, vmax=vmax) if log else None
    im = ax.imshow(image.T, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="viridis",
                   norm=norm, vmin=None if log else vmin, vmax=None if log else vmax, interpolation="nearest")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    where = {"map": "", "slice": f", slice z = {0.5 * (lo[2] + hi[2]):g}" if len(lo) > 2 else "",
             "projection": ", projected along z"}[view]
    ax.set_title(f"{_view_label(field, view)}{where}", fontsize=9)
    return im


def _aspect(snap) -> float:
    size = np.asarray(snap["box_hi"][:2], float) - np.asarray(snap["box_lo"][:2], float)
    return size[1] / size[0]


def _panel_height(aspect: float) -> float:
    """Figure height for a 6.5-inch-wide map panel of this aspect, with room for title and colour bar."""
    return float(np.clip(5.0 * aspect, 1.2, 5.5)) + (1.8 if aspect < 0.4 else 1.0)


def _colorbar(fig, im, ax, aspect: float):
    if aspect < 0.4:   # a long, thin box: the colour bar goes below, clear of the x label
        return fig.colorbar(im, ax=ax, shrink=0.85, orientation="horizontal", pad=0.3, aspect=40)
    return fig.colorbar(im, ax=ax, shrink=0.85)


def _profile_data(snap, field):
    x = snap["positions"][:, 0]
    order = np.argsort(x)
    return x[order], field_values(snap, field)[order]


def plot_snapshot(path, field: str = "rho", out=None, view: Optional[str] = None, resolution: int = 256,
                  log: bool = False) -> Path:
    """One PNG of a snapshot: a 1-D profile (with the exact solution when the
    snapshot's problem has one), a 2-D map, or for 3-D a mid-plane slice and a
    projection along z (`view` "slice" or "projection" for one of them)."""
    from .snapshot import read_snapshot

    field = _field_name(field)
    path = Path(path)
    snap = read_snapshot(path)
    out = Path(out) if out else path.with_name(f"{path.stem}_{field}.png")
    plt = _pyplot()
    dim = snap["dim"]
    title = (f"{path.name}: {dim}-D, {snap.get('scheme', '?')}, t = {snap['time']:.4g}, "
             f"{len(snap['positions'])} particles")
    if dim == 1:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        x, f = _profile_data(snap, field)
        exact = exact_for(snap)
        if exact is not None and field in _EXACT_KEY:
            xs = np.linspace(snap["box_lo"][0], snap["box_hi"][0], 2000)
            ax.plot(xs, exact(xs, snap["time"])[_EXACT_KEY[field]], "k-", lw=1.2, label="exact")
        ax.plot(x, f, ".", ms=3, label=snap.get("scheme") or "vesph")
        ax.set_xlabel("x")
        ax.set_ylabel(FIELD_CHOICES[field][1] if field != "v" else r"velocity $v_x$")
        if log:
            ax.set_yscale("log")
        ax.legend(fontsize=8)
    else:
        views = [view] if view else (["map"] if dim == 2 else ["slice", "projection"])
        aspect = _aspect(snap)
        fig, axes = plt.subplots(1, len(views), figsize=(6.5 * len(views), _panel_height(aspect)), squeeze=False)
        for ax, v in zip(axes[0], views):
            image = snapshot_map(snap, field, v, resolution)
            im = _draw_map(ax, snap, image, field, v, log=log)
            _colorbar(fig, im, ax, aspect)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def movie(directory, field: str = "rho", out=None, view: Optional[str] = None, resolution: int = 200,
          fps: int = 4, log: bool = False) -> Path:
    """An animation of DIR/snapshot_*.hdf5: a GIF (Pillow) or, without Pillow, numbered PNGs.

    Every frame shares one colour scale (maps) or one y range (profiles). For a
    3-D run `view` is "slice" (default) or "projection". Returns the GIF, or the
    folder of PNGs.
    """
    if not (isinstance(fps, (int, float, np.integer, np.floating)) and fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be a positive number of frames per second, got {fps!r}")
    from matplotlib import animation

    from .snapshot import read_snapshot

    field = _field_name(field)
    directory = Path(directory)
    files = sorted(directory.glob("snapshot_*.hdf5"))
    if not files:
        raise ValueError(f"no snapshot_*.hdf5 in {directory}")
    snaps = [read_snapshot(p) for p in files]
    dim = snaps[0]["dim"]
    plt = _pyplot()
    if dim == 1:
        data = [_profile_data(s, field) for s in snaps]
        exact = exact_for(snaps[0]) if field in _EXACT_KEY else None
        xs = np.linspace(snaps[0]["box_lo"][0], snaps[0]["box_hi"][0], 2000)
        ex = [exact(xs, s["time"])[_EXACT_KEY[field]] for s in snaps] if exact is not None else None
        allv = np.concatenate([d[1] for d in data] + (ex or []))
        lo_v, hi_v = np.nanmin(allv), np.nanmax(allv)
        pad = 0.05 * (hi_v - lo_v or 1.0)
        fig, ax = plt.subplots(figsize=(7, 4.2))
        (exact_line,) = ax.plot([], [], "k-", lw=1.2, label="exact") if ex else (None,)
        (points,) = ax.plot([], [], ".", ms=3, label=snaps[0].get("scheme") or "vesph")
        ax.set_xlim(snaps[0]["box_lo"][0], snaps[0]["box_hi"][0])
        ax.set_ylim(lo_v - pad, hi_v + pad)
        ax.set_xlabel("x")
        ax.set_ylabel(FIELD_CHOICES[field][1])
        ax.legend(fontsize=8, loc="upper right")
        title = ax.set_title("")

        def frame(i):
            points.set_data(*data[i])
            if ex:
                exact_line.set_data(xs, ex[i])
            title.set_text(f"{files[i].name}: t = {snaps[i]['time']:.4g}")
            return [points, title] + ([exact_line] if ex else [])
    else:
        v = view or ("map" if dim == 2 else "slice")
        images = [snapshot_map(s, field, v, resolution) for s in snaps]
        finite = np.concatenate([im[np.isfinite(im)].ravel() for im in images])
        vmin, vmax = (np.min(finite[finite > 0]) if log else np.min(finite)), np.max(finite)
        aspect = _aspect(snaps[0])
        fig, ax = plt.subplots(figsize=(6.5, _panel_height(aspect)))
        im = _draw_map(ax, snaps[0], images[0], field, v, log=log, vmin=vmin, vmax=vmax)
        _colorbar(fig, im, ax, aspect)
        title = fig.suptitle("", fontsize=10)

        def frame(i):
            im.set_data(images[i].T)
            title.set_text(f"{files[i].name}: t = {snaps[i]['time']:.4g}")
            return [im, title]
    fig.tight_layout()
    anim = animation.FuncAnimation(fig, frame, frames=len(snaps), interval=1000 / fps, blit=False)
    if animation.writers.is_available("pillow"):
        out = Path(out) if out else directory / f"movie_{field}.gif"
        out.parent.mkdir(parents=True, exist_ok=True)
        anim.save(out, writer=animation.PillowWriter(fps=fps), dpi=80)
    else:
        out = Path(out).with_suffix("") if out else directory / f"movie_{field}"
        out.mkdir(parents=True, exist_ok=True)
        for i in range(len(snaps)):
            frame(i)
            fig.savefig(out / f"frame_{i:04d}.png", dpi=80)
    plt.close(fig)
    return out
