//! The kernel matrix A_ij = ½[W(r_ij, h_i) + W(r_ij, h_j)] (formulations.md (F37)),
//! built once per step in compressed rows at fixed h, so that every sweep or
//! product is a plain sparse product: the volume scheme solves A V = 1 with
//! it, and `pa` smooths y = A Z with it while it solves for Z.
//!
//! Columns hold neighbour entries; products read them through
//! [`crate::ghosts::GhostLayer::resolve`], so a periodic image reads its
//! particle's current value. Rows `n..` are other ranks' particles that the
//! volume scheme sweeps (see `volume/colour.rs`). The same gather yields the
//! number density, for h (F40), and the weight-independent parts of the
//! Balsara inputs.

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::cells::{CellGrid, CellSupports};
use crate::error::{Error, Result};
use crate::geometry::{cross, dot, sub};
use crate::ghosts::GhostLayer;
use crate::particles::Particles;
use crate::scheme::VolumePass;

/// A pointer shared by threads that write disjoint ranges.
#[derive(Clone, Copy)]
pub(crate) struct Shared<T>(pub *mut T);
// SAFETY: users write disjoint entries only (documented at each use).
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// The pointer. A closure calling this captures the whole `Shared` (which
    /// is `Sync`), where one reading the field `.0` would capture the bare pointer.
    #[inline(always)]
    pub(crate) fn ptr(self) -> *mut T {
        self.0
    }
}

#[derive(Clone, Debug, Default)]
pub struct SparseRows {
    /// row r's entries are `offsets[r]..offsets[r] + counts[r]`; it has room up to `offsets[r + 1]`
    offsets: Vec<usize>,
    columns: Vec<u32>,
    values: Vec<f64>,
    diagonal: Vec<f64>,
    /// n_i = Σ_j W(r_ij, h_i), self included: the number density at h_i
    pub number_density: Vec<f64>,
    /// each row's entries (at the last build)
    counts: Vec<u32>,
    /// each cell's largest support at this step's h, for the neighbour search
    supports: CellSupports,
}

/// The room a row is given for `count` entries at the last build: an eighth more, and two.
fn room(count: u32) -> usize {
    let c = count as usize;
    c + c / 8 + 2
}

/// Calls `f(j, r_ij²)` for every neighbour j ≠ i of entry i in the matrix:
/// r_ij < max(H_i, H_j), among the candidates of the cells that `supports`
/// (every cell's largest H) says can hold one. In a clustered distribution
/// most cells lie beyond both supports, and skipping them changes no bit:
/// the neighbours come in the cells' order either way.
#[inline(always)]
fn for_each_neighbour<const D: usize>(
    p: &Particles<D>,
    grid: &CellGrid<D>,
    supports: &CellSupports,
    gamma_k: f64,
    i: usize,
    mut f: impl FnMut(usize, f64),
) {
    let xi = p.position[i];
    let hs = gamma_k * p.h[i];
    grid.for_each_pair_candidate_in(supports, &xi, hs, |j| {
        if j == i {
            return;
        }
        let d = sub(&xi, &p.position[j]);
        let r2 = dot(&d, &d);
        let s = hs.max(gamma_k * p.h[j]);
        if r2 < s * s {
            f(j, r2);
        }
    });
}

impl SparseRows {
    /// Builds the rows of every owned particle, then of the entries `extra`:
    /// pairs with r < max(H_i, H_j).
    pub fn build<const D: usize>(&mut self, pass: &VolumePass<'_, D>, extra: &[u32]) {
        let p = &*pass.parts;
        let (k, grid) = (pass.kernel, pass.grid);
        let owned = p.n_owned;
        let n = owned + extra.len();
        let entry = |r: usize| {
            if r < owned {
                r
            } else {
                extra[r - owned] as usize
            }
        };
        let gamma_k = k.support_ratio();
        grid.measure_supports(&mut self.supports, |j| gamma_k * p.h[j]);
        let supports = &self.supports;
        // One walk fills the rows, each laid out with room for its entries at the last build
        // and some more. The first build counts them first; a row that finds more than its room
        // sends the build through a second walk, laid out by the counts the first one found.
        // Every walk visits a row's neighbours through one predicate (`for_each_neighbour`),
        // so the entries, and their order, are the same however the rows are laid out.
        if self.counts.len() != n {
            self.counts.resize(n, 0);
            self.counts.par_iter_mut().enumerate().for_each(|(r, c)| {
                // distances only: the kernel is evaluated in the filling walk
                let mut m = 0;
                for_each_neighbour(p, grid, supports, gamma_k, entry(r), |_, _| m += 1);
                *c = m;
            });
        }
        self.diagonal.resize(n, 0.0);
        self.number_density.resize(n, 0.0);
        loop {
            self.offsets.clear();
            self.offsets.push(0);
            let mut total = 0;
            for &c in &self.counts {
                total += room(c);
                self.offsets.push(total);
            }
            self.columns.resize(total, 0);
            self.values.resize(total, 0.0);
            let (cols, vals, dens) = (
                Shared(self.columns.as_mut_ptr()),
                Shared(self.values.as_mut_ptr()),
                Shared(self.number_density.as_mut_ptr()),
            );
            let offsets = &self.offsets;
            let outgrown = AtomicBool::new(false);
            self.diagonal
                .par_iter_mut()
                .zip(self.counts.par_iter_mut())
                .enumerate()
                .for_each(|(r, (diag, count))| {
                    let (cols, vals, dens) = (cols, vals, dens);
                    let i = entry(r);
                    let (mut at, end) = (offsets[r], offsets[r + 1]);
                    let hi = p.h[i];
                    let mut n_i = k.w(0.0, hi);
                    let mut m = 0u32;
                    for_each_neighbour(p, grid, supports, gamma_k, i, |j, r2| {
                        m += 1;
                        if at == end {
                            // no room left: counted only, for the second walk's layout
                            return;
                        }
                        let dist = r2.sqrt();
                        let wi = k.w(dist, hi);
                        let a = 0.5 * (wi + k.w(dist, p.h[j]));
                        n_i += wi;
                        // SAFETY: row r owns entries offsets[r]..offsets[r+1], and at < end
                        unsafe {
                            *cols.0.add(at) = j as u32;
                            *vals.0.add(at) = a;
                        }
                        at += 1;
                    });
                    if m as usize > end - offsets[r] {
                        outgrown.store(true, Ordering::Relaxed);
                    }
                    *count = m;
                    *diag = k.w(0.0, p.h[i]);
                    // SAFETY: entry r belongs to this row alone
                    unsafe { *dens.0.add(r) = n_i };
                });
            if !outgrown.into_inner() {
                break;
            }
        }
    }

    /// The range of row `i`'s entries.
    #[inline(always)]
    fn entries(&self, i: usize) -> (usize, usize) {
        let a = self.offsets[i];
        (a, a + self.counts[i] as usize)
    }

    /// (Σ_{j≠i} A_ij x_j, A_ii) for row `i`, reading `x` through `read`.
    #[inline(always)]
    pub fn row(&self, i: usize, read: impl Fn(usize) -> f64) -> (f64, f64) {
        let (a, b) = self.entries(i);
        let mut s = 0.0;
        for e in a..b {
            s += self.values[e] * read(self.columns[e] as usize);
        }
        (s, self.diagonal[i])
    }

    /// For owned `i`: (div v, |curl v|, neighbour count) with weights V_j:
    /// (∇·v)_i = -Σ_j V_j v_ij·∇_i W(h_i)   (formulations.md (F6), notes [18], with Z = V, y = 1).
    /// The kernel's slope is evaluated again here from the row's neighbours
    /// rather than kept per entry from the build: that would cost 8 B per
    /// entry, about a third of the volume scheme's memory.
    pub fn divergence_curl<const D: usize>(
        &self,
        pass: &VolumePass<'_, D>,
        i: usize,
        volume_of: impl Fn(usize) -> f64,
    ) -> (f64, f64, u32) {
        let p = &*pass.parts;
        let (xi, vi) = (p.position[i], p.velocity[i]);
        let (mut div, mut curl) = (0.0, [0.0; 3]);
        let mut count = 1u32;
        let hs2 = (pass.kernel.support_ratio() * p.h[i]).powi(2);
        let (a, b) = self.entries(i);
        for e in a..b {
            let j = self.columns[e] as usize;
            let d = sub(&xi, &p.position[j]);
            let r2 = dot(&d, &d);
            if r2 >= hs2 {
                continue;
            }
            count += 1;
            let dist = r2.sqrt();
            let slope = if dist > 0.0 {
                pass.kernel.w_dw(dist, p.h[i]).1 / dist
            } else {
                0.0
            };
            let g = volume_of(j) * slope;
            let vij = sub(&vi, &p.velocity[j]);
            div -= g * dot(&vij, &d);
            let c = cross(&vij, &d);
            for a in 0..3 {
                curl[a] += g * c[a];
            }
        }
        (
            div,
            (curl[0] * curl[0] + curl[1] * curl[1] + curl[2] * curl[2]).sqrt(),
            count,
        )
    }
}

impl SparseRows {
    /// ψ_i = h_i/(D n_i Ω_i) ∂y_i/∂h_i with Ω_i = 1 + h_i/(D n_i) ∂n_i/∂h_i
    /// (formulations.md (F50)): the grad-h term of the Lagrangian law (F48)
    /// where h follows the number density n_i = Σ_j W(r_ij, h_i), for row
    /// `i` at the h of the last build, with y_i = Σ_j Z_j W(r_ij, h_i) and
    /// each Z read through `weight_of`.
    pub fn grad_h_term<const D: usize>(
        &self,
        pass: &VolumePass<'_, D>,
        i: usize,
        weight_of: impl Fn(usize) -> f64,
    ) -> f64 {
        let p = &*pass.parts;
        let dim = D as f64;
        let inv_support = 1.0 / (pass.kernel.support_ratio() * p.h[i]);
        let xi = p.position[i];
        // h ∂W/∂h = -(D W + r ∂W/∂r), here and below summed as h ∂n/∂h and h ∂y/∂h
        let (w0, _) = pass.kernel.w_dw_clamped(0.0, inv_support);
        let (mut n, mut h_dn) = (w0, -dim * w0);
        let mut h_dy = weight_of(i) * h_dn;
        let (a, b) = self.entries(i);
        for e in a..b {
            let j = self.columns[e] as usize;
            let d = sub(&xi, &p.position[j]);
            let r = dot(&d, &d).sqrt();
            let (w, dw) = pass.kernel.w_dw_clamped(r, inv_support);
            let h_dw = -(dim * w + r * dw);
            n += w;
            h_dn += h_dw;
            h_dy += weight_of(j) * h_dw;
        }
        let omega = 1.0 + h_dn / (dim * n);
        h_dy / (dim * n * omega)
    }

    /// `out_i = (A x)_i` for the owned rows; `x` holds every entry, its
    /// ghosts refreshed by the caller.
    pub fn product<const D: usize>(
        &self,
        ghosts: &GhostLayer<D>,
        n: usize,
        x: &[f64],
        out: &mut [f64],
    ) {
        out[..n].par_iter_mut().enumerate().for_each(|(i, o)| {
            let (off, diag) = self.row(i, |j| x[ghosts.resolve(j, n)]);
            *o = off + diag * x[i];
        });
    }

    /// Sets the Balsara inputs and neighbour counts of the owned particles
    /// from the volumes in `pass.parts.volume` (ghosts refreshed), with
    /// `scratch` kept between steps.
    pub fn set_balsara_inputs<const D: usize>(
        &self,
        pass: &mut VolumePass<'_, D>,
        scratch: &mut Vec<(f64, f64, u32)>,
    ) {
        let (ghosts, n) = (pass.ghosts, pass.parts.n_owned);
        scratch.resize(n, (0.0, 0.0, 0));
        let view: &VolumePass<'_, D> = pass;
        scratch.par_iter_mut().enumerate().for_each(|(i, out)| {
            *out = self.divergence_curl(view, i, |j| view.parts.volume[ghosts.resolve(j, n)]);
        });
        let p = &mut *pass.parts;
        for (i, &(div, curl, count)) in scratch.iter().enumerate() {
            p.balsara_div_v[i] = div;
            p.curl_v[i] = curl;
            p.neighbours[i] = count;
        }
    }
}

/// Smoothing lengths from the number density, h_i = η n_i^(-1/D) with
/// n_i = Σ_j W(r_ij, h_i) (formulations.md (F40)), for the schemes that solve
/// their weights at fixed h. The first time (`solve`), h is solved by the
/// smoothing pass with Z = 1, which leaves n in `smoothed`; afterwards the
/// scheme updates h once per step from the number density its matrix build
/// measured ([`next_h`]). Returns the smoothing pass's h iterations and the
/// largest support, after checking that the ghost layer reaches it.
pub fn number_density_h<const D: usize>(
    pass: &mut VolumePass<'_, D>,
    solve: bool,
) -> Result<(u32, f64)> {
    let n = pass.parts.n_owned;
    let mut h_iterations = 0;
    if solve {
        pass.parts.weight[..n].fill(1.0);
        h_iterations = pass.smooth()?.max_iterations;
    }
    let gamma_k = pass.kernel.support_ratio();
    let max_support = pass.ghosts.comm().max_f64(
        pass.parts.h[..n]
            .iter()
            .fold(0.0f64, |a, &h| a.max(gamma_k * h)),
    );
    if max_support > pass.reach.0 {
        return Err(Error::ghosts_too_narrow(max_support));
    }
    Ok((h_iterations, max_support))
}

/// One fixed-point update h_i = η n_i^(-1/D) (formulations.md (F40)) from the
/// number densities `n` a matrix build measured.
pub fn next_h<const D: usize>(h: &mut [f64], number_density: &[f64], eta: f64) {
    for (h, &n) in h.iter_mut().zip(number_density) {
        *h = eta * n.powf(-1.0 / D as f64);
    }
}
