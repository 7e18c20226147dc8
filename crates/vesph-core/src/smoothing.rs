//! The smoothing pass: smoothing lengths and smoothed weights.
//!
//! For given weights Z (the scheme's choice, notes [1], [14]) every owned
//! particle solves
//!
//!   y_i = Σ_j Z_j W(r_ij, h_i),     h_i = η (Z_i / y_i)^(1/D),
//!
//! i.e. h_i = η V_i^(1/D) with V_i = Z_i / y_i, by a safeguarded Newton
//! iteration on G(h) = y(h) h^D − η^D Z_i, which increases monotonically in h
//! for positive weights, so a bracket always exists. The same pass yields the
//! grad-h term f_i = [1 + h_i/(D y_i) ∂y_i/∂h_i]^(-1) (Springel & Hernquist
//! 2002) and the Z-weighted velocity divergence and curl for the Balsara switch.

use std::cell::RefCell;

use rayon::prelude::*;

use crate::cells::CellGrid;
use crate::error::{Error, ErrorKind, Result};
use crate::geometry::{cross, dot, sub};
use crate::kernel::Kernel;
use crate::particles::Particles;

/// Settings of the smoothing-length solve.
#[derive(Clone, Copy, Debug)]
pub struct SmoothingSettings {
    /// h = eta V^(1/D)
    pub eta: f64,
    /// relative tolerance on h
    pub tolerance: f64,
    pub max_iterations: usize,
    /// keep every h as it is and only evaluate y (no iteration)
    pub fixed_h: bool,
}

/// What one owned particle's solve produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct SmoothResult {
    pub h: f64,
    pub smoothed: f64,
    pub grad_h: f64,
    pub div_v: f64,
    pub curl_v: f64,
    pub neighbours: u32,
    pub iterations: u32,
}

/// Totals over one smoothing pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SmoothingReport {
    pub max_iterations: u32,
    pub max_support: f64,
}

/// Support radii beyond `reach` would need neighbours the ghost layer lacks:
/// the particle stops there and the pass reports [`ErrorKind::GhostsTooNarrow`].
#[derive(Clone, Copy, Debug)]
pub struct Reach(pub f64);

thread_local! {
    /// candidate neighbours (index, r^2) of the particle being solved
    static CANDIDATES: RefCell<Vec<(u32, f64)>> = const { RefCell::new(Vec::new()) };
}

/// y(h) and dy/dh over the candidates.
#[inline]
fn smoothed_and_derivative(
    kernel: &Kernel,
    h: f64,
    cands: &[(u32, f64)],
    weight: &[f64],
) -> (f64, f64, u32) {
    let support2 = (kernel.support_ratio() * h).powi(2);
    let dim = kernel.dim() as f64;
    let (mut y, mut dy, mut count) = (0.0, 0.0, 0u32);
    for &(j, r2) in cands {
        if r2 < support2 {
            let r = r2.sqrt();
            let z = weight[j as usize];
            let (w, dw) = kernel.w_dw(r, h);
            y += z * w;
            // ∂W/∂h = -(D W + r ∂W/∂r) / h
            dy -= z * (dim * w + r * dw);
            count += 1;
        }
    }
    (y, dy / h, count)
}

/// Solves one particle; `cands` is a scratch buffer.
fn solve_one<const D: usize>(
    i: usize,
    parts: &Particles<D>,
    grid: &CellGrid<D>,
    kernel: &Kernel,
    s: &SmoothingSettings,
    reach: Reach,
    cands: &mut Vec<(u32, f64)>,
) -> Result<SmoothResult> {
    let xi = parts.position[i];
    let zi = parts.weight[i];
    let target = s.eta.powi(D as i32) * zi;
    let gamma_k = kernel.support_ratio();
    let mut h = parts.h[i];
    let mut radius = 0.0;
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for it in 0..s.max_iterations {
        if gamma_k * h > reach.0 {
            return Err(Error {
                kind: ErrorKind::GhostsTooNarrow,
                message: format!("{}", gamma_k * h),
            });
        }
        if gamma_k * h > radius {
            // (re)gather candidates with some slack
            radius = 1.1 * gamma_k * h;
            cands.clear();
            grid.for_each_candidate(&xi, radius, |j| {
                let d = sub(&xi, &parts.position[j]);
                let r2 = dot(&d, &d);
                if r2 < radius * radius {
                    cands.push((j as u32, r2));
                }
            });
        }
        let (y, dy, count) = smoothed_and_derivative(kernel, h, cands, &parts.weight);
        if count == 0 || y <= 0.0 {
            return Err(Error::nonphysical(format!(
                "particle {} has no weight inside its support (y = {y:e}); weights must be positive",
                parts.id[i]
            )));
        }
        if s.fixed_h {
            return Ok(finish(i, parts, kernel, h, y, dy, count, 1, cands));
        }
        let hd = h.powi(D as i32);
        let g = y * hd - target;
        let h_target = s.eta * (zi / y).powf(1.0 / D as f64);
        if (h_target / h - 1.0).abs() < s.tolerance {
            return Ok(finish(
                i,
                parts,
                kernel,
                h,
                y,
                dy,
                count,
                it as u32 + 1,
                cands,
            ));
        }
        if g < 0.0 {
            lo = lo.max(h);
        } else {
            hi = hi.min(h);
        }
        let dg = hd / h * (D as f64 * y + h * dy);
        let newton = h - g / dg;
        // accept Newton's step inside the bracket and within a factor 2 of h
        h = if newton.is_finite()
            && newton > lo
            && newton < hi
            && newton < 2.0 * h
            && newton > 0.5 * h
        {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            // no upper bracket yet: step towards the fixed point, at most doubling
            h_target.min(2.0 * h).max(h * 1.0001)
        };
    }
    Err(Error::solver(format!(
        "smoothing length of particle {} did not converge in {} iterations (h = {h:.6e}, \
         tolerance {:.1e}); raise hydro.h_max_iterations or check the initial conditions",
        parts.id[i], s.max_iterations, s.tolerance
    )))
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn finish<const D: usize>(
    i: usize,
    parts: &Particles<D>,
    kernel: &Kernel,
    h: f64,
    y: f64,
    dy: f64,
    count: u32,
    iterations: u32,
    cands: &[(u32, f64)],
) -> SmoothResult {
    let support2 = (kernel.support_ratio() * h).powi(2);
    let (xi, vi) = (parts.position[i], parts.velocity[i]);
    let mut div = 0.0;
    let mut curl = [0.0; 3];
    for &(j, r2) in cands {
        let j = j as usize;
        if r2 < support2 && r2 > 0.0 {
            let r = r2.sqrt();
            let dx = sub(&xi, &parts.position[j]);
            let vij = sub(&vi, &parts.velocity[j]);
            let g = parts.weight[j] * kernel.dw_dr(r, h) / r;
            // (div v)_i = -(1/y_i) Σ_j Z_j v_ij·∇_i W_ij   (notes [18])
            div -= g * dot(&vij, &dx);
            let c = cross(&vij, &dx);
            for k in 0..3 {
                curl[k] += g * c[k];
            }
        }
    }
    let grad_h = 1.0 / (1.0 + h * dy / (D as f64 * y));
    SmoothResult {
        h,
        smoothed: y,
        grad_h,
        div_v: div / y,
        curl_v: (curl[0] * curl[0] + curl[1] * curl[1] + curl[2] * curl[2]).sqrt() / y,
        neighbours: count,
        iterations,
    }
}

/// Solves h and y for the owned particles in `active` (every owned particle
/// when `None`) with the current weights and writes their `h`, `smoothed`,
/// `grad_h`, `div_v`, `curl_v` and `neighbours`. `scratch` is reused between calls.
pub fn solve<const D: usize>(
    parts: &mut Particles<D>,
    grid: &CellGrid<D>,
    kernel: &Kernel,
    settings: &SmoothingSettings,
    reach: Reach,
    active: Option<&[u32]>,
    scratch: &mut Vec<SmoothResult>,
) -> Result<SmoothingReport> {
    let n = active.map_or(parts.n_real, |a| a.len());
    let index = |k: usize| active.map_or(k, |a| a[k] as usize);
    scratch.resize(n, SmoothResult::default());
    {
        let p: &Particles<D> = parts;
        let outcomes: Result<()> = scratch.par_iter_mut().enumerate().try_for_each(|(k, out)| {
            CANDIDATES.with(|c| {
                *out = solve_one(index(k), p, grid, kernel, settings, reach, &mut c.borrow_mut())?;
                Ok(())
            })
        });
        if let Err(e) = outcomes {
            if e.kind != ErrorKind::GhostsTooNarrow {
                return Err(e);
            }
            // find how far the widest particle wanted to reach (within 4x the old reach)
            let wanted = scratch
                .iter()
                .map(|r| kernel.support_ratio() * r.h)
                .fold(0.0, f64::max);
            let asked: f64 = e.message.parse().unwrap_or(2.0 * reach.0);
            return Err(Error {
                kind: ErrorKind::GhostsTooNarrow,
                message: format!("{}", asked.max(wanted)),
            });
        }
    }
    let mut report = SmoothingReport::default();
    let gamma_k = kernel.support_ratio();
    for (k, r) in scratch.iter().enumerate() {
        let i = index(k);
        parts.h[i] = r.h;
        parts.smoothed[i] = r.smoothed;
        parts.grad_h[i] = r.grad_h;
        parts.div_v[i] = r.div_v;
        parts.curl_v[i] = r.curl_v;
        parts.neighbours[i] = r.neighbours;
        report.max_iterations = report.max_iterations.max(r.iterations);
        report.max_support = report.max_support.max(gamma_k * r.h);
    }
    Ok(report)
}
