//! The smoothing pass: smoothing lengths and smoothed weights.
//!
//! For given weights Z (the scheme's choice, formulations.md (F1), (F2);
//! notes [1], [14]) every owned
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
use crate::error::{Error, Result};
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
    /// iterations allowed before the solve fails ([`crate::ErrorKind::SolverFailed`])
    pub max_iterations: usize,
    /// keep every h as it is and only evaluate y (no iteration)
    pub fixed_h: bool,
}

/// What one owned particle's solve produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct SmoothResult {
    /// the smoothing length h_i = η (Z_i / y_i)^(1/D)
    pub h: f64,
    /// y_i = Σ_j Z_j W(r_ij, h_i)
    pub smoothed: f64,
    /// the grad-h term f_i = [1 + h_i/(D y_i) ∂y_i/∂h_i]^(-1)
    pub grad_h: f64,
    /// (div v)_i = -(1/y_i) Σ_j Z_j v_ij·∇_i W_ij (formulations.md (F6)), for the Balsara switch
    pub balsara_div_v: f64,
    /// |curl v|_i = |Σ_j Z_j v_ij × ∇_i W_ij| / y_i, for the Balsara switch
    pub curl_v: f64,
    /// entries within the support H_i = γ_K h_i, the particle itself included
    pub neighbours: u32,
    /// iterations the solve took, the converging one included (1 when the first h met the tolerance)
    pub iterations: u32,
}

/// Totals over one smoothing pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SmoothingReport {
    /// the most iterations any particle took
    pub max_iterations: u32,
    /// the largest support radius H_i = γ_K h_i solved
    pub max_support: f64,
}

/// Support radii beyond `reach` would need neighbours the ghost layer lacks:
/// the particle stops there and the pass reports [`crate::ErrorKind::GhostsTooNarrow`].
#[derive(Clone, Copy, Debug)]
pub struct Reach(pub f64);

/// The candidates' radius over the support radius.
const CANDIDATE_SLACK: f64 = 1.02;

/// One candidate neighbour of the particle being solved.
#[derive(Clone, Copy)]
struct Candidate {
    /// its entry
    j: u32,
    /// its distance r_ij
    r: f64,
    /// ∂W/∂r at r_ij and the h of the last sum over the candidates, kept so
    /// that the flow terms at that h need no second kernel evaluation
    slope: f64,
}

thread_local! {
    /// candidate neighbours of the particle being solved
    static CANDIDATES: RefCell<Vec<Candidate>> = const { RefCell::new(Vec::new()) };
}

/// What one evaluation of the sums at a trial h gives.
#[derive(Clone, Copy, Default)]
struct Sums {
    /// y = Σ_j Z_j W(r_ij, h)
    y: f64,
    /// ∂y/∂h
    dy: f64,
    count: u32,
    /// -Σ_j Z_j v_ij·∇_i W_ij and Σ_j Z_j v_ij × ∇_i W_ij (only with `FLOW`)
    div: f64,
    curl: [f64; 3],
}

/// The sums over the candidates at h; with `FLOW` also the velocity
/// divergence and curl. No data-dependent branches: candidates beyond the
/// support add exactly zero. Each candidate keeps its ∂W/∂r for
/// [`flow_sums`].
#[inline]
fn sums<const D: usize, const FLOW: bool>(
    kernel: &Kernel,
    h: f64,
    i: usize,
    parts: &Particles<D>,
    cands: &mut [Candidate],
) -> Sums {
    let support = kernel.support_ratio() * h;
    let inv_support = 1.0 / support;
    let dim = kernel.dim() as f64;
    let mut s = Sums::default();
    for c in cands.iter_mut() {
        let (j, r) = (c.j as usize, c.r);
        let z = parts.weight[j];
        let (w, dw) = kernel.w_dw_clamped(r, inv_support);
        c.slope = dw;
        s.y += z * w;
        // ∂W/∂h = -(D W + r ∂W/∂r) / h
        s.dy -= z * (dim * w + r * dw);
        s.count += (r < support) as u32;
        if FLOW {
            add_flow(&mut s, i, j, r, z, dw, parts);
        }
    }
    s.dy /= h;
    s
}

/// The velocity divergence and curl at the h of the last [`sums`], from the
/// slopes it kept: the same terms in the same order, so the same bits as
/// `sums::<D, true>` at that h, for a fraction of its cost.
#[inline]
fn flow_sums<const D: usize>(s: &mut Sums, i: usize, parts: &Particles<D>, cands: &[Candidate]) {
    for c in cands {
        let j = c.j as usize;
        add_flow(s, i, j, c.r, parts.weight[j], c.slope, parts);
    }
}

/// One candidate's terms of the Z-weighted velocity divergence and curl.
#[inline(always)]
fn add_flow<const D: usize>(
    s: &mut Sums,
    i: usize,
    j: usize,
    r: f64,
    z: f64,
    dw: f64,
    parts: &Particles<D>,
) {
    let dx = sub(&parts.position[i], &parts.position[j]);
    let vij = sub(&parts.velocity[i], &parts.velocity[j]);
    // ∇_i W = (dW/dr / r) dx; the particle itself (r = 0) adds nothing
    let g = if r > 0.0 { z * dw / r } else { 0.0 };
    // (div v)_i = -(1/y_i) Σ_j Z_j v_ij·∇_i W_ij   (formulations.md (F6), notes [18])
    s.div -= g * dot(&vij, &dx);
    let c = cross(&vij, &dx);
    for k in 0..3 {
        s.curl[k] += g * c[k];
    }
}

/// After this many iterations without an upper bracket on h, a Newton step past 2h doubles h
/// instead of creeping towards the fixed point. Every step of the full validation suite converged
/// in at most 12 (their steps.csv), so none of them depends on it.
const STALLED_ITERATIONS: usize = 16;

/// Solves one particle; `cands` is a scratch buffer.
#[allow(clippy::too_many_arguments)]
fn solve_one<const D: usize>(
    i: usize,
    h0: f64,
    parts: &Particles<D>,
    grid: &CellGrid<D>,
    kernel: &Kernel,
    s: &SmoothingSettings,
    reach: Reach,
    cands: &mut Vec<Candidate>,
) -> Result<SmoothResult> {
    let xi = parts.position[i];
    let zi = parts.weight[i];
    let target = s.eta.powi(D as i32) * zi;
    let gamma_k = kernel.support_ratio();
    let mut h = h0;
    let mut radius = 0.0;
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    // evaluate the flow terms with the sums once h is expected to be the last
    let mut last = s.fixed_h;
    // Newton converges quadratically: a step this small leaves an error far below the tolerance
    let final_step = s.tolerance.sqrt();
    // the particle's own share of its smoothed weight at the last h tried
    let mut self_share = 0.0;
    for it in 0..s.max_iterations {
        if gamma_k * h > reach.0 {
            return Err(Error::ghosts_too_narrow(gamma_k * h));
        }
        if gamma_k * h > radius {
            // (re)gather candidates with some slack: h moves by far less than 2% in a
            // step, and a candidate beyond the support adds exactly zero to every sum,
            // so the slack changes no bit, only how many candidates each sum visits
            radius = CANDIDATE_SLACK * gamma_k * h;
            let radius2 = radius * radius;
            cands.clear();
            grid.for_each_candidate(&xi, radius, |j| {
                let d = sub(&xi, &parts.position[j]);
                let r2 = dot(&d, &d);
                if r2 < radius2 {
                    cands.push(Candidate {
                        j: j as u32,
                        r: r2.sqrt(),
                        slope: 0.0,
                    });
                }
            });
        }
        let sm = if last {
            sums::<D, true>(kernel, h, i, parts, cands)
        } else {
            sums::<D, false>(kernel, h, i, parts, cands)
        };
        let (y, dy) = (sm.y, sm.dy);
        if sm.count == 0 || y <= 0.0 {
            return Err(Error::nonphysical(format!(
                "particle {} has no weight inside its support (y = {y:e}); weights must be positive",
                parts.id[i]
            )));
        }
        let h_target = s.eta * (zi / y).powf(1.0 / D as f64);
        self_share = zi * kernel.w(0.0, h) / y;
        if s.fixed_h || (h_target / h - 1.0).abs() < s.tolerance {
            let mut sm = sm;
            if !last {
                flow_sums(&mut sm, i, parts, cands);
            }
            return Ok(finish::<D>(h, &sm, it as u32 + 1));
        }
        let hd = h.powi(D as i32);
        let g = y * hd - target;
        if g < 0.0 {
            lo = lo.max(h);
        } else {
            hi = hi.min(h);
        }
        let dg = hd / h * (D as f64 * y + h * dy);
        let newton = h - g / dg;
        // accept Newton's step inside the bracket and within a factor 2 of h
        let h_new = if newton.is_finite()
            && newton > lo
            && newton < hi
            && newton < 2.0 * h
            && newton > 0.5 * h
        {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else if it + 1 >= STALLED_ITERATIONS && newton.is_finite() && newton >= 2.0 * h {
            // no upper bracket after many iterations, and Newton points past 2h: double. A
            // particle with a few distant neighbours has y nearly ∝ h^-D, so the fixed point
            // below moves h by under 1% an iteration (Noh 2-D disph at 100, step 1638)
            2.0 * h
        } else {
            // no upper bracket yet: step towards the fixed point, at most doubling
            h_target.min(2.0 * h).max(h * 1.0001)
        };
        last = (h_new / h - 1.0).abs() < final_step;
        h = h_new;
    }
    let advice = if self_share > 0.5 {
        // y is then dominated by the particle's own term Z_i W(0, h) ∝ h^-D, so Z/y ∝ h^D and
        // h = η (Z/y)^(1/D) holds for almost no h: more iterations cannot find one
        format!(
            "its own weight is {:.0}% of its smoothed weight, so h = eta (Z/y)^(1/D) has no solution \
             of normal size and more iterations will not find one: give the hot gas more particles, or \
             use scheme pa or volume, which take h from the number density",
            100.0 * self_share
        )
    } else {
        format!(
            "raise hydro.h_max_iterations (now {}) or hydro.h_tolerance (now {:.1e})",
            s.max_iterations, s.tolerance
        )
    };
    Err(Error::solver(format!(
        "smoothing length of particle {} did not converge in {} iterations (h = {h:.6e}, \
         tolerance {:.1e}); {advice}",
        parts.id[i], s.max_iterations, s.tolerance
    )))
}

/// The particle's result from the sums at its final h.
#[inline]
fn finish<const D: usize>(h: f64, s: &Sums, iterations: u32) -> SmoothResult {
    let y = s.y;
    let grad_h = 1.0 / (1.0 + h * s.dy / (D as f64 * y));
    let c = s.curl;
    SmoothResult {
        h,
        smoothed: y,
        grad_h,
        balsara_div_v: s.div / y,
        curl_v: (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() / y,
        neighbours: s.count,
        iterations,
    }
}

/// Where the pass writes each particle's results: straight into the
/// particle arrays (no scratch copy), one particle per task.
struct Results {
    h: *mut f64,
    smoothed: *mut f64,
    grad_h: *mut f64,
    balsara_div_v: *mut f64,
    curl_v: *mut f64,
    neighbours: *mut u32,
}

// SAFETY: every task writes the slots of its own particle only (see `solve`).
unsafe impl Sync for Results {}
unsafe impl Send for Results {}

impl Results {
    /// # Safety
    /// `i` is an owned particle no other task writes, and nothing reads these
    /// six fields of `i` through another path meanwhile.
    unsafe fn write(&self, i: usize, r: &SmoothResult) {
        unsafe {
            *self.h.add(i) = r.h;
            *self.smoothed.add(i) = r.smoothed;
            *self.grad_h.add(i) = r.grad_h;
            *self.balsara_div_v.add(i) = r.balsara_div_v;
            *self.curl_v.add(i) = r.curl_v;
            *self.neighbours.add(i) = r.neighbours;
        }
    }
}

/// Solves h and y for the owned particles in `active` (every owned particle
/// when `None`) with the current weights and writes their `h`, `smoothed`,
/// `grad_h`, `balsara_div_v`, `curl_v` and `neighbours` in place.
pub fn solve<const D: usize>(
    parts: &mut Particles<D>,
    grid: &CellGrid<D>,
    kernel: &Kernel,
    settings: &SmoothingSettings,
    reach: Reach,
    active: Option<&[u32]>,
) -> Result<SmoothingReport> {
    let n = active.map_or(parts.n_owned, |a| a.len());
    let index = |k: usize| active.map_or(k, |a| a[k] as usize);
    let gamma_k = kernel.support_ratio();
    let out = Results {
        h: parts.h.as_mut_ptr(),
        smoothed: parts.smoothed.as_mut_ptr(),
        grad_h: parts.grad_h.as_mut_ptr(),
        balsara_div_v: parts.balsara_div_v.as_mut_ptr(),
        curl_v: parts.curl_v.as_mut_ptr(),
        neighbours: parts.neighbours.as_mut_ptr(),
    };
    // the solve reads positions, velocities, weights and IDs through `p`, and
    // a particle's own h through `out`; it writes only the six result fields
    // of its own particle. Every particle is solved, even after one fails,
    // and `merge` is associative and commutative, so neither the arrays
    // written nor the outcome depend on how the threads split the work.
    let p: &Particles<D> = parts;
    let out = &out;
    (0..n)
        .into_par_iter()
        .map(|k| {
            let i = index(k);
            CANDIDATES.with(|c| {
                // SAFETY: slot i is this task's own
                let h0 = unsafe { *out.h.add(i) };
                match solve_one(i, h0, p, grid, kernel, settings, reach, &mut c.borrow_mut()) {
                    Ok(r) => {
                        // SAFETY: indices in `active` are distinct, so no other task writes i
                        unsafe { out.write(i, &r) };
                        Ok(SmoothingReport {
                            max_iterations: r.iterations,
                            max_support: gamma_k * r.h,
                        })
                    }
                    Err(e) => Err((i, e)),
                }
            })
        })
        .reduce(|| Ok(SmoothingReport::default()), merge)
        .map_err(|(_, e)| e)
}

/// One pass's outcome: its totals, or the failure of the particle (index) that decides it.
type Outcome = std::result::Result<SmoothingReport, (usize, Error)>;

/// Combines two parts of a pass. A request for wider ghosts wins over other
/// failures (the rebuilt layer may cure them) and carries the largest reach
/// asked for; among failures of one kind the lowest particle index wins.
fn merge(a: Outcome, b: Outcome) -> Outcome {
    match (a, b) {
        (Ok(a), Ok(b)) => Ok(SmoothingReport {
            max_iterations: a.max_iterations.max(b.max_iterations),
            max_support: a.max_support.max(b.max_support),
        }),
        (Err(e), Ok(_)) | (Ok(_), Err(e)) => Err(e),
        (Err(a), Err(b)) => {
            let a_first = match (a.1.wanted_reach(), b.1.wanted_reach()) {
                (Some(x), Some(y)) => x > y || (x == y && a.0 < b.0),
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (None, None) => a.0 < b.0,
            };
            Err(if a_first { a } else { b })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cells::CellFrame;
    use crate::kernel::KernelKind;

    const ETA: f64 = 1.2348;

    /// 40 particles 0.05 apart on a line, particle 10 moved far away, with
    /// weights m = 1 (standard SPH's) and h guessed at the spacing.
    fn line_with_an_outlier() -> (Particles<1>, CellGrid<1>, Kernel) {
        let n = 40;
        let mut x: Vec<[f64; 1]> = (0..n).map(|i| [0.05 * i as f64]).collect();
        x[10] = [50.0];
        let mut p = Particles::from_state(
            x,
            vec![[0.0]; n],
            vec![1.0; n],
            vec![1.0; n],
            vec![0.05; n],
            (0..n as u64).collect(),
        );
        p.weight = p.mass.clone();
        let mut grid = CellGrid::default();
        grid.build(&p.position, &p.id, CellFrame::around(&p.position, 0.1));
        (p, grid, Kernel::new(KernelKind::CubicSpline, 1))
    }

    fn settings() -> SmoothingSettings {
        SmoothingSettings {
            eta: ETA,
            tolerance: 1e-10,
            max_iterations: 100,
            fixed_h: false,
        }
    }

    /// A particle whose weight is almost all its own and a close neighbour's, with the
    /// rest far away and h guessed far too small: below the far ones, y h barely grows with
    /// h, so the fixed point h = η Z/y moves h by 0.05% an iteration and Newton points far
    /// past 2h. The solve doubles h instead and converges well within the default 50
    /// iterations (it crept and gave up before; Noh 2-D disph at 100 did this).
    #[test]
    fn a_creeping_fixed_point_still_converges_within_the_default_iterations() {
        let mut x: Vec<[f64; 1]> = vec![[0.0], [1e-4]];
        x.extend((0..20).map(|k| [1.0 + 0.1 * k as f64]));
        x.extend((0..20).map(|k| [-1.0 - 0.1 * k as f64]));
        let n = x.len();
        let mut p = Particles::from_state(
            x,
            vec![[0.0]; n],
            vec![1.0; n],
            vec![1.0; n],
            vec![1e-3; n],
            (0..n as u64).collect(),
        );
        p.weight = p.mass.clone();
        let k = Kernel::new(KernelKind::CubicSpline, 1);
        // (Z_0 + Z_1) W(0, h) h = 0.999 η: just short of the target while the pair is close
        p.weight[1] = 0.999 * ETA / k.w(0.0, 1.0) - 1.0;
        assert!(p.weight[1] > 0.0);
        let mut grid = CellGrid::default();
        grid.build(&p.position, &p.id, CellFrame::around(&p.position, 0.1));
        let s = SmoothingSettings {
            tolerance: 1e-6,
            max_iterations: 50,
            ..settings()
        };
        let report = solve(&mut p, &grid, &k, &s, Reach(f64::INFINITY), Some(&[0])).unwrap();
        assert!(
            report.max_iterations < 40,
            "{} iterations",
            report.max_iterations
        );
        let y = direct_y(&p, &k, 0);
        assert!((p.h[0] / (ETA * p.weight[0] / y) - 1.0).abs() < 1e-6);
        assert!(p.h[0] > 0.1, "h = {} is not past the close pair", p.h[0]);
    }

    /// The flow terms from the kept slopes have the bits of a full sum with them: a solve that
    /// converges at its first h may take them from there, and the results do not change.
    #[test]
    fn flow_terms_from_kept_slopes_have_the_bits_of_a_full_sum() {
        let n = 40;
        let x: Vec<[f64; 1]> = (0..n)
            .map(|i| [0.05 * i as f64 + 0.013 * ((i * 7) % 5) as f64])
            .collect();
        let v: Vec<[f64; 1]> = (0..n)
            .map(|i| [((i * 13) % 11) as f64 / 11.0 - 0.5])
            .collect();
        let mut p = Particles::from_state(
            x,
            v,
            vec![1.0; n],
            vec![1.0; n],
            vec![0.05; n],
            (0..n as u64).collect(),
        );
        p.weight = (0..n).map(|i| 1.0 + 0.1 * (i % 3) as f64).collect();
        let k = Kernel::new(KernelKind::CubicSpline, 1);
        for i in [0, 17, 39] {
            let mut cands: Vec<Candidate> = (0..n)
                .map(|j| (j, (p.position[i][0] - p.position[j][0]).abs()))
                .filter(|&(_, r)| r < 0.3)
                .map(|(j, r)| Candidate {
                    j: j as u32,
                    r,
                    slope: f64::NAN,
                })
                .collect();
            let full = sums::<1, true>(&k, 0.07, i, &p, &mut cands);
            let mut kept = sums::<1, false>(&k, 0.07, i, &p, &mut cands);
            flow_sums(&mut kept, i, &p, &cands);
            assert!(full.div != 0.0, "particle {i}: the test cloud has no flow");
            assert_eq!(full.div.to_bits(), kept.div.to_bits(), "particle {i}");
            assert_eq!(
                full.curl.map(f64::to_bits),
                kept.curl.map(f64::to_bits),
                "particle {i}"
            );
            assert_eq!(
                (full.y.to_bits(), full.dy.to_bits()),
                (kept.y.to_bits(), kept.dy.to_bits())
            );
        }
    }

    /// y_i = Σ_j Z_j W(r_ij, h_i) by a direct sum over every particle.
    fn direct_y(p: &Particles<1>, k: &Kernel, i: usize) -> f64 {
        (0..p.len())
            .map(|j| p.weight[j] * k.w((p.position[i][0] - p.position[j][0]).abs(), p.h[i]))
            .sum()
    }

    #[test]
    fn solved_h_and_y_match_a_direct_sum() {
        let (mut p, grid, k) = line_with_an_outlier();
        // without the outlier every particle has a solution inside a small reach
        p.position[10] = [0.5125];
        let mut grid2 = grid.clone();
        grid2.build(&p.position, &p.id, CellFrame::around(&p.position, 0.1));
        solve(&mut p, &grid2, &k, &settings(), Reach(f64::INFINITY), None).unwrap();
        for i in 0..p.len() {
            let y = direct_y(&p, &k, i);
            assert!(
                (p.smoothed[i] / y - 1.0).abs() < 1e-13,
                "particle {i}: y {} vs direct {y}",
                p.smoothed[i]
            );
            // h = η (Z / y)^(1/D), to the solve's tolerance
            let h = ETA * p.weight[i] / y;
            assert!(
                (p.h[i] / h - 1.0).abs() < 1e-9,
                "particle {i}: h {} vs η Z/y = {h}",
                p.h[i]
            );
        }
    }

    /// A particle outgrowing the reach asks for wider ghosts, and the outcome
    /// is the same however the threads split the work: every other particle
    /// is still solved (the pass once stopped at the first failure, so which
    /// particles were left unsolved depended on the split).
    #[test]
    fn a_pass_asking_for_wider_ghosts_still_solves_every_other_particle() {
        for threads in [1, 2] {
            let (mut p, grid, k) = line_with_an_outlier();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let e = pool
                .install(|| solve(&mut p, &grid, &k, &settings(), Reach(1.0), None))
                .unwrap_err();
            let wanted = e.wanted_reach().expect("a request for wider ghosts");
            assert!(wanted > 1.0, "{threads} threads: asked for {wanted}");
            for i in (0..p.len()).filter(|&i| i != 10) {
                let h = ETA * p.weight[i] / direct_y(&p, &k, i);
                assert!(
                    (p.h[i] / h - 1.0).abs() < 1e-9,
                    "{threads} threads: particle {i} left unsolved (h {} vs {h})",
                    p.h[i]
                );
            }
        }
    }
}
