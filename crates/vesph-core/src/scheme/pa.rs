//! The pressure-power scheme, y = p^α (formulations.md §3, (F23)-(F35); notes [23]-[32]).
//!
//! The weight is Z_i = y_i V_i with V_i = V(p = y_i^(1/α), U_i) from the
//! equation of state (formulations.md (F26), notes [29]); for the ideal gas
//! Z_i = (γ-1) U_i y_i^(1-1/α) ((F24), [29]). Since y_i = Σ_j Z_j W_ij ((F2), [30]),
//! Z is implicit. Two ways to get it:
//!
//! - `iterate`: the fixed point Z ← f(y_old, U), y ← Σ Z W ((F27), (F28); [31], [32]),
//!   with log-space under-relaxation ln y ← (1-α) ln y_old + α ln Σ Z W (F29), whose gain
//!   (1-α)(1-λ) < 1 converges for every 0 < α ≤ 1 where the plain iteration
//!   (gain 1 - 1/α) diverges for α < 1/2;
//! - `evolve`: dZ_i/dt = Z_i [(1-α)(∇·v)_i + α (dU_i/dt)/U_i] ((F35), from (F30)-(F34),
//!   notes [23]-[27]),
//!   re-synchronised by the iteration every `resync_every` steps.
//!
//! Two values of α need no iteration with the ideal gas: α = 1 is DISPH
//! (Z = (γ-1) U), and α = 1/γ is pressure-entropy SPH (Hopkins 2013), where
//! Z = m A^(1/γ) is constant in adiabatic flow and changes only through
//! viscous heating, dZ/dt = Z α (dU/dt)_visc / U; it is evolved without
//! re-synchronisation.

use rayon::prelude::*;

use super::disph::LagrangianDisphLaw;
use super::matrix::{next_h, number_density_h, SparseRows};
use super::{Law, Scheme, VolumeElementLaw, VolumePass, VolumeReport};
use crate::comm::{order_free_sums, Comm};
use crate::eos::EquationOfState;
use crate::error::{Error, Result};
use crate::force::{ForcePass, PairLaw};
use crate::particles::Particles;
use crate::settings::Settings;

/// How Z is obtained each step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ZUpdate {
    /// solve Z by the fixed-point iteration every step ((F27), (F28); `iterate`)
    Iterate,
    /// evolve Z by dZ/dt ((F35)) and re-solve it by the iteration every
    /// `resync_every` steps (`evolve`)
    Evolve {
        /// steps between re-solves by the iteration
        resync_every: u64,
    },
}

/// How Z is solved for at fixed h.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PaSolver {
    /// Newton's method in ln y, each step a conjugate-gradient solve
    Newton,
    /// the fixed-point iteration with the update of y given by [`Relaxation`]
    FixedPoint,
}

/// The fixed-point iteration's update of y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Relaxation {
    /// ln y ← (1-α) ln y_old + α ln Σ Z W
    Log,
    /// y ← Σ Z W (the notes' iteration; diverges for α < 1/2)
    Plain,
}

/// Settings of `pa` (`scheme.*` in the parameter file).
#[derive(Clone, Debug, PartialEq)]
pub struct PaSettings {
    /// the exponent α of y = p^α, in (0, 1]
    pub alpha: f64,
    /// how Z is obtained each step
    pub z_update: ZUpdate,
    /// stop iterating when max_i |Σ_j Z_j W_ij / y_i - 1| is below this
    pub tolerance: f64,
    /// iterations allowed per step; more is an error naming the residual
    pub max_iterations: u32,
    /// how Z is solved for
    pub solver: PaSolver,
    /// the fixed-point iteration's update of y
    pub relaxation: Relaxation,
    /// the pair law (`scheme.law`)
    pub law: Law,
}

impl Default for PaSettings {
    /// The defaults of the key table (`scheme/catalogue.rs`).
    fn default() -> Self {
        PaSettings {
            alpha: f64::NAN,
            z_update: ZUpdate::Iterate,
            tolerance: f64::NAN,
            max_iterations: 0,
            solver: PaSolver::Newton,
            relaxation: Relaxation::Log,
            law: Law::Notes,
        }
        .with_defaults()
    }
}

impl PaSettings {
    /// Checks every setting against its key's rule.
    pub fn validate(&self) -> Result<()> {
        self.check_all()
    }
}

/// What the volume pass does this step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Z = (γ-1) U: ideal gas with α = 1
    Disph,
    /// Z is the evolved (entropy) value and never needs the iteration
    Entropy,
    Iterate,
    Evolve,
}

/// Newton steps without halving the residual after which the solve counts as stalled.
const NEWTON_STALL: u32 = 8;
/// Fixed-point iterations without a 1% gain after which the solve counts as stalled.
const FIXED_POINT_STALL: u32 = 50;
/// Conjugate-gradient iterations allowed per Newton step.
const MAX_CG: u32 = 100;
/// The largest change of ln y in one Newton step.
const MAX_LOG_STEP: f64 = 1.0;

/// The relative accuracy η of the conjugate-gradient solve in a Newton step from residual r, for
/// tolerance τ: η = min(0.1, max(r², τ / 2r)). Near the root the step leaves about η r, so
/// τ / 2r is just tight enough to end below τ in this step; far from it, r² keeps the
/// convergence quadratic without solving the linear system tighter than the step is good.
/// (With η = r, as before, a warm start at r = 1.5e-3 ended at 1.1e-6, just above τ = 1e-6,
/// and a second Newton step took 14 more products to reach 8e-13.)
fn newton_forcing(residual: f64, tolerance: f64) -> f64 {
    (residual * residual)
        .max(0.5 * tolerance / residual)
        .min(0.1)
}

/// The family's Lagrangian law where h follows the number density n (F40)
/// (Hopkins 2013, MNRAS 428, 2840, eqs. 9-11, with x = Z): each kernel at
/// its own h,
///   m_i dv_i/dt = -Σ_j [V_i p_i/y_i (Z_j − ψ_i) ∇_i W(h_i) + V_j p_j/y_j (Z_i − ψ_j) ∇_i W(h_j)]   (F48)
///   dU_i/dt     =  Σ_j V_i p_i/y_i (Z_j − ψ_i) v_ij·∇_i W(h_i)                                   (F49)
/// with ψ_i = h_i/(D n_i Ω_i) ∂y_i/∂h_i and Ω_i = 1 + h_i/(D n_i) ∂n_i/∂h_i
/// (F50), which `pa` keeps in `grad_h`: how y_i moves with h_i as h_i follows n_i.
/// (With Z = 1, so y = n, this is standard SPH's grad-h factor 1/Ω.)
pub struct LagrangianNumberDensityLaw;

impl<const D: usize> PairLaw<D> for LagrangianNumberDensityLaw {
    #[inline(always)]
    fn pair(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64) {
        let (c, own, _) = self.pair_both(p, i, j, gi, gj);
        (c, own)
    }

    #[inline(always)]
    fn pair_both(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64, f64) {
        let own = p.volume[i] * p.pressure[i] / p.smoothed[i] * (p.weight[j] - p.grad_h[i]) * gi;
        let other = p.volume[j] * p.pressure[j] / p.smoothed[j] * (p.weight[i] - p.grad_h[j]) * gj;
        // (own + other is other + own bit for bit: c is symmetric)
        (own + other, own, other)
    }
}

/// Pressure-power SPH (`pa`), y = p^α (formulations.md §3): its settings and
/// the solver's state and work arrays, kept between steps (no allocation in a step).
pub struct PressurePower {
    s: PaSettings,
    started: bool,
    steps_since_sync: u64,
    /// whether the current step's volume pass iterated
    synced: bool,
    /// whether h comes from the number density (every mode but DISPH's)
    number_density_h: bool,
    eta: f64,
    /// the kernel matrix at this step's h (formulations.md (F37))
    rows: SparseRows,
    /// per owned particle: ln y, Σ_j Z_j W_ij, and b = -d ln Z / d ln y
    log_y: Vec<f64>,
    sums: Vec<f64>,
    gain: Vec<f64>,
    /// CG work vectors; `cg_p`, `scaled` and `scale` have ghost entries too
    cg_x: Vec<f64>,
    cg_r: Vec<f64>,
    cg_q: Vec<f64>,
    cg_p: Vec<f64>,
    scaled: Vec<f64>,
    scale: Vec<f64>,
    divcurl: Vec<(f64, f64, u32)>,
}

/// Σ_i a_i b_i over the owned entries of every rank, the same bits whatever
/// the split ([`order_free_sums`]).
fn dot(comm: &dyn Comm, a: &[f64], b: &[f64]) -> f64 {
    order_free_sums::<1>(comm, a.len(), |i| [a[i] * b[i]])[0]
}

impl PressurePower {
    /// The scheme with settings `s`, before its first step.
    pub fn new(s: PaSettings) -> Self {
        PressurePower {
            s,
            started: false,
            steps_since_sync: 0,
            synced: false,
            number_density_h: false,
            eta: 0.0,
            rows: SparseRows::default(),
            log_y: Vec::new(),
            sums: Vec::new(),
            gain: Vec::new(),
            cg_x: Vec::new(),
            cg_r: Vec::new(),
            cg_q: Vec::new(),
            cg_p: Vec::new(),
            scaled: Vec::new(),
            scale: Vec::new(),
            divcurl: Vec::new(),
        }
    }

    fn mode(&self, eos: &dyn EquationOfState) -> Mode {
        let ideal = eos.is_ideal();
        if ideal && self.s.alpha == 1.0 {
            Mode::Disph
        } else if ideal && (self.s.alpha * eos.gamma() - 1.0).abs() < 1e-12 {
            if self.started {
                Mode::Entropy
            } else {
                Mode::Iterate
            }
        } else {
            match self.s.z_update {
                ZUpdate::Iterate => Mode::Iterate,
                ZUpdate::Evolve { resync_every } => {
                    if self.started && self.steps_since_sync < resync_every {
                        Mode::Evolve
                    } else {
                        Mode::Iterate
                    }
                }
            }
        }
    }

    /// y = A Z into `sums` for the current weights (ghosts refreshed here).
    fn smooth_weights<const D: usize>(&mut self, pass: &mut VolumePass<'_, D>) {
        let n = pass.parts.n_owned;
        pass.ghosts.copy_field(&mut pass.parts.weight, n);
        self.rows
            .product(pass.ghosts, n, &pass.parts.weight, &mut self.sums);
    }

    /// Z_i = y_i V(p = y_i^(1/α), U_i) from `log_y` (formulations.md (F26), (F27);
    /// notes [29], [31]), and the gain b_i = -d ln Z_i / d ln y_i = -(1 + (1/α) d ln V/d ln p);
    /// every rank fails together if a weight is not positive and finite.
    fn weights_from_log_y<const D: usize>(
        &mut self,
        pass: &mut VolumePass<'_, D>,
        it: u32,
    ) -> Result<()> {
        let (alpha, eos) = (self.s.alpha, pass.eos);
        let p = &mut *pass.parts;
        let mut bad = None;
        for i in 0..p.n_owned {
            let y = self.log_y[i].exp();
            let pressure = (self.log_y[i] / alpha).exp();
            let z = y * eos.volume_for_pressure(pressure, p.thermal_energy[i]);
            if !(z.is_finite() && z > 0.0) && bad.is_none() {
                bad = Some((i, y, z));
            }
            p.weight[i] = z;
            self.gain[i] = -(1.0 + eos.dlnv_dlnp(pressure) / alpha);
        }
        if pass.ghosts.comm().any(bad.is_some()) {
            return Err(match bad {
                Some((i, y, z)) => Error::solver(format!(
                    "pa solve: weight Z of particle {} became {z:e} at iteration {it} (y = {y:e}, \
                     U = {:e}, alpha = {alpha}); {}",
                    p.id[i],
                    p.thermal_energy[i],
                    if self.s.solver == PaSolver::FixedPoint && self.s.relaxation == Relaxation::Plain {
                        "the plain iteration diverges for alpha < 1/2: use scheme.solver: newton"
                    } else {
                        "lower time.cfl so that a step changes y less"
                    }
                )),
                None => Error::solver(format!(
                    "pa solve: a weight on another rank became non-positive at iteration {it} (see its message)"
                )),
            });
        }
        Ok(())
    }

    /// v ↦ v + w∘(A (w∘v)): the Newton Jacobian I + S⁻¹ A diag(Z b) symmetrised by
    /// D = diag(sqrt(S Z b)) (see [`Self::solve`]); `scale` holds w = sqrt(Z b / S).
    fn jacobian_product<const D: usize>(&mut self, pass: &VolumePass<'_, D>) {
        let n = pass.parts.n_owned;
        for i in 0..n {
            self.scaled[i] = self.scale[i] * self.cg_p[i];
        }
        pass.ghosts.copy_field(&mut self.scaled, n);
        self.rows
            .product(pass.ghosts, n, &self.scaled, &mut self.cg_q);
        for i in 0..n {
            self.cg_q[i] = self.cg_p[i] + self.scale[i] * self.cg_q[i];
        }
    }

    /// Solves J x = rhs (rhs in `cg_r`, x into `cg_x`) by conjugate gradients to
    /// |r| ≤ `forcing` |rhs|; returns the products taken.
    fn conjugate_gradients<const D: usize>(
        &mut self,
        pass: &VolumePass<'_, D>,
        forcing: f64,
    ) -> u32 {
        let n = pass.parts.n_owned;
        let comm = pass.ghosts.comm();
        self.cg_x[..n].fill(0.0);
        self.cg_p[..n].copy_from_slice(&self.cg_r[..n]);
        let mut rr = dot(comm, &self.cg_r[..n], &self.cg_r[..n]);
        let target = forcing * forcing * rr;
        let mut k = 0;
        while k < MAX_CG && rr > target && rr > 0.0 {
            self.jacobian_product(pass);
            let a = rr / dot(comm, &self.cg_p[..n], &self.cg_q[..n]);
            for i in 0..n {
                self.cg_x[i] += a * self.cg_p[i];
                self.cg_r[i] -= a * self.cg_q[i];
            }
            let rr_new = dot(comm, &self.cg_r[..n], &self.cg_r[..n]);
            let b = rr_new / rr;
            rr = rr_new;
            for i in 0..n {
                self.cg_p[i] = self.cg_r[i] + b * self.cg_p[i];
            }
            k += 1;
        }
        k
    }

    /// Solves ln y_i = ln Σ_j Z_j(y_j) W_ij at this step's fixed h, from the
    /// `log_y` given, to max_i |Σ_j Z_j W_ij / y_i - 1| < tolerance.
    ///
    /// Newton (`solver: newton`, formulations.md §3): with F_i = ln y_i - ln S_i,
    /// S = A Z, the Jacobian is J = I + S⁻¹ A diag(Z b), b = -d ln Z / d ln y
    /// (1/α - 1 for the ideal gas). It is similar to the symmetric
    /// I + w A w, w = sqrt(Z b / S), whose eigenvalues lie in [1 + b λ_min, 1/α]
    /// for the eigenvalues λ of the row-stochastic S⁻¹ A Z: positive definite
    /// for Wendland kernels, and for the B-splines while b |λ_min| < 1. So each
    /// Newton step is a conjugate-gradient solve of condition ≈ 1/α. Steps
    /// change ln y by at most [`MAX_LOG_STEP`]. Where some b ≤ 0 (a stiffened
    /// gas far below p∞), or with `solver: fixed-point`, the relaxed fixed
    /// point (F29) is used instead.
    fn solve<const D: usize>(
        &mut self,
        pass: &mut VolumePass<'_, D>,
        report: &mut VolumeReport,
    ) -> Result<()> {
        let alpha = self.s.alpha;
        let n = pass.parts.n_owned;
        let len = pass.parts.len();
        for v in [
            &mut self.sums,
            &mut self.gain,
            &mut self.cg_x,
            &mut self.cg_r,
            &mut self.cg_q,
        ] {
            v.resize(n, 0.0);
        }
        for v in [&mut self.cg_p, &mut self.scaled, &mut self.scale] {
            v.resize(len, 0.0);
        }
        let comm = pass.ghosts.comm();
        let mut best = (f64::INFINITY, 0u32);
        let mut products = 0u32;
        let mut it = 0u32;
        loop {
            self.weights_from_log_y(pass, it)?;
            self.smooth_weights(pass);
            products += 1;
            let mut residual = 0.0f64;
            for i in 0..n {
                residual = residual.max((self.sums[i] / self.log_y[i].exp() - 1.0).abs());
            }
            let residual = comm.max_f64(if residual.is_nan() {
                f64::INFINITY
            } else {
                residual
            });
            report.solver_iterations = it;
            report.solver_residual = residual;
            if residual < self.s.tolerance {
                break;
            }
            let newton = self.s.solver == PaSolver::Newton
                && !comm.any(self.gain[..n].iter().any(|&b| !(b > 0.0)));
            let stall = if newton {
                NEWTON_STALL
            } else {
                FIXED_POINT_STALL
            };
            let gain = if newton { 0.5 } else { 0.99 };
            if !residual.is_finite() {
                return Err(Error::solver(format!(
                    "pa solve diverged: the residual max|Σ Z W / y - 1| is not finite after {it} iterations \
                     (alpha = {alpha}, solver {:?}); use scheme.solver: newton",
                    self.s.solver
                )));
            }
            if residual < gain * best.0 {
                best = (residual, it);
            } else if it - best.1 >= stall {
                return Err(Error::solver(format!(
                    "pa solve stalled: the residual max|Σ Z W / y - 1| = {residual:.3e} has not fallen below \
                     {:.3e} in {stall} iterations (tolerance {:.1e}, alpha = {alpha}, solver {:?}); set \
                     scheme.tolerance above {:.1e} to accept this residual, or lower time.cfl",
                    gain * best.0, self.s.tolerance, self.s.solver, 2.0 * best.0
                )));
            }
            if it >= self.s.max_iterations {
                return Err(Error::solver(format!(
                    "pa solve did not converge: residual max|Σ Z W / y - 1| = {residual:.3e} after {it} \
                     iterations (tolerance {:.1e}, alpha = {alpha}, solver {:?}); raise scheme.max_iterations \
                     or set scheme.tolerance above {residual:.1e}",
                    self.s.tolerance, self.s.solver
                )));
            }
            it += 1;
            if newton {
                let p = &*pass.parts;
                for i in 0..n {
                    let (z, b, sum) = (p.weight[i], self.gain[i], self.sums[i]);
                    self.scale[i] = (z * b / sum).sqrt();
                    // D (-F), D = sqrt(S Z b), F = ln y - ln S
                    self.cg_r[i] = -(sum * z * b).sqrt() * (self.log_y[i] - sum.ln());
                }
                pass.ghosts.copy_field(&mut self.scale, n);
                products +=
                    self.conjugate_gradients(pass, newton_forcing(residual, self.s.tolerance));
                let p = &*pass.parts;
                let mut largest = 0.0f64;
                for i in 0..n {
                    // δ = D⁻¹ x
                    self.cg_x[i] /= (self.sums[i] * p.weight[i] * self.gain[i]).sqrt();
                    largest = largest.max(self.cg_x[i].abs());
                }
                let t = (MAX_LOG_STEP / comm.max_f64(largest)).min(1.0);
                for i in 0..n {
                    self.log_y[i] += t * self.cg_x[i];
                }
            } else {
                for i in 0..n {
                    let log_sum = self.sums[i].ln();
                    self.log_y[i] = match self.s.relaxation {
                        // ln y ← (1-α) ln y_old + α ln Σ Z W   (formulations.md (F29))
                        Relaxation::Log => (1.0 - alpha) * self.log_y[i] + alpha * log_sum,
                        // y ← Σ Z W   (F28), notes [32]
                        Relaxation::Plain => log_sum,
                    };
                }
            }
        }
        report.solver_products = products;
        Ok(())
    }

    /// The first guess of y at the first step: the DISPH value y = p^α with
    /// p from V = (γ-1) U / Σ_j (γ-1) U_j W_ij (formulations.md §3). pa cannot
    /// hold p ≤ 0 (y = p^α); where the DISPH estimate is not positive (a
    /// stiffened gas near a contact, say) it starts from 1e-6 of the largest.
    fn first_guess<const D: usize>(&mut self, pass: &mut VolumePass<'_, D>) -> Result<()> {
        let n = pass.parts.n_owned;
        let g1 = pass.eos.gamma() - 1.0;
        for i in 0..n {
            pass.parts.weight[i] = g1 * pass.parts.thermal_energy[i];
        }
        self.sums.resize(n, 0.0);
        self.smooth_weights(pass);
        let p = &mut *pass.parts;
        let mut p_max = 0.0f64;
        for i in 0..n {
            let pressure = pass.eos.pressure(
                p.mass[i] * self.sums[i] / p.weight[i],
                p.thermal_energy[i] / p.mass[i],
            );
            p.scheme_scratch[i] = pressure;
            p_max = p_max.max(pressure);
        }
        let p_max = pass.ghosts.comm().max_f64(p_max);
        if !(p_max > 0.0) {
            return Err(Error::invalid(
                "pa needs positive pressures, and every initial pressure is <= 0",
            ));
        }
        self.log_y.clear();
        let alpha = self.s.alpha;
        self.log_y
            .extend((0..n).map(|i| alpha * p.scheme_scratch[i].max(1e-6 * p_max).ln()));
        Ok(())
    }

    /// Every mode but DISPH's: h from the number density (F40), the kernel
    /// matrix, then Z solved (or evolved) at that fixed h, y = A Z and V = Z / y.
    fn fixed_h_volumes<const D: usize>(
        &mut self,
        pass: &mut VolumePass<'_, D>,
        mode: Mode,
    ) -> Result<VolumeReport> {
        let mut report = VolumeReport::default();
        self.number_density_h = true;
        self.eta = pass.settings.eta;
        let (h_iterations, max_support) = number_density_h(pass, !self.started)?;
        report.h_iterations = h_iterations;
        report.max_support = max_support;
        pass.ghosts.refresh(pass.parts);
        self.rows.build(pass, &[]);
        let n = pass.parts.n_owned;
        if mode == Mode::Iterate {
            if self.started {
                // warm start from the last step's y
                self.log_y.clear();
                self.log_y
                    .extend(pass.parts.smoothed[..n].iter().map(|y| y.ln()));
            } else {
                self.first_guess(pass)?;
            }
            self.solve(pass, &mut report)?;
            self.steps_since_sync = 0;
            self.synced = true;
            let p = &mut *pass.parts;
            p.evolved[..n].copy_from_slice(&p.weight[..n]);
        } else {
            let p = &mut *pass.parts;
            p.weight[..n].copy_from_slice(&p.evolved[..n]);
            self.sums.resize(n, 0.0);
            self.smooth_weights(pass);
        }
        let lagrangian = self.s.law == Law::Lagrangian;
        let p = &mut *pass.parts;
        for i in 0..n {
            // y = Σ_j Z_j W_ij and V = Z / y   (F2), (F3); notes [14], [15]
            p.smoothed[i] = self.sums[i];
            p.volume[i] = p.weight[i] / self.sums[i];
        }
        if !lagrangian {
            p.grad_h[..n].fill(1.0);
        }
        pass.ghosts.copy_field(&mut pass.parts.volume, n);
        if lagrangian {
            // ψ_i of (F50) for the Lagrangian law (F48), in the grad-h slot, taken out of the
            // particles meanwhile so that the rows can read them
            let mut psi = std::mem::take(&mut pass.parts.grad_h);
            let view: &VolumePass<'_, D> = pass;
            let (rows, ghosts) = (&self.rows, view.ghosts);
            psi[..n].par_iter_mut().enumerate().for_each(|(i, psi)| {
                *psi = rows.grad_h_term(view, i, |j| view.parts.weight[ghosts.resolve(j, n)]);
            });
            pass.parts.grad_h = psi;
        }
        self.rows.set_balsara_inputs(pass, &mut self.divcurl);
        self.started = true;
        Ok(report)
    }
}

impl<const D: usize> Scheme<D> for PressurePower {
    fn name(&self) -> &'static str {
        "pa"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        match self.s.law {
            Law::Notes => pass.run(&VolumeElementLaw),
            // h from the number density (every mode but DISPH's)
            Law::Lagrangian if self.number_density_h => pass.run(&LagrangianNumberDensityLaw),
            // the DISPH mode solves h from y = p, as disph does
            Law::Lagrangian => pass.run(&LagrangianDisphLaw),
        }
    }

    fn evolves(&self) -> bool {
        // Z, evolved by (F35) in the evolve mode; the iterate mode keeps the solved Z there
        true
    }

    fn solves_h(&self) -> bool {
        // known from the first volume pass, which comes before any drift
        !self.number_density_h
    }

    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport> {
        let mode = self.mode(pass.eos);
        self.synced = false;
        if mode != Mode::Disph {
            return self.fixed_h_volumes(pass, mode);
        }
        // α = 1 with the ideal gas is DISPH itself, Z = (γ-1) U, and takes its h
        let mut report = VolumeReport::default();
        let g1 = pass.eos.gamma() - 1.0;
        let n = pass.parts.n_owned;
        let p = &mut *pass.parts;
        for i in 0..n {
            p.weight[i] = g1 * p.thermal_energy[i];
        }
        let r = pass.smooth()?;
        report.h_iterations = r.max_iterations;
        report.max_support = r.max_support;
        pass.volumes_from_weights();
        self.started = true;
        Ok(report)
    }

    fn rates(&self, parts: &mut Particles<D>, eos: &dyn EquationOfState) {
        let alpha = self.s.alpha;
        let n = parts.n_owned;
        let entropy = eos.is_ideal() && (alpha * eos.gamma() - 1.0).abs() < 1e-12;
        let evolving = entropy || matches!(self.s.z_update, ZUpdate::Evolve { .. });
        for i in 0..n {
            parts.evolved_rate[i] = if !evolving || (eos.is_ideal() && alpha == 1.0) {
                0.0
            } else if entropy {
                // Z ∝ A^(1/γ): only dissipation (viscosity, conduction) changes it
                parts.evolved[i] * alpha * parts.dissipative_heating[i] / parts.thermal_energy[i]
            } else {
                // dZ/dt = Z [(1-α) ∇·v + α (dU/dt)/U]   (formulations.md (F35))
                parts.evolved[i]
                    * ((1.0 - alpha) * parts.div_v_volume[i]
                        + alpha * parts.heating[i] / parts.thermal_energy[i])
            };
        }
    }

    fn state(&self) -> Vec<f64> {
        vec![
            self.started as u8 as f64,
            self.steps_since_sync as f64,
            self.synced as u8 as f64,
        ]
    }

    fn set_state(&mut self, state: &[f64]) {
        if let [started, since, synced] = *state {
            self.started = started != 0.0;
            self.steps_since_sync = since as u64;
            self.synced = synced != 0.0;
        }
    }

    fn end_step(&mut self, parts: &mut Particles<D>) {
        let n = parts.n_owned;
        if std::mem::take(&mut self.synced) {
            // this step iterated: its Z is the state the next steps evolve
            parts.evolved[..n].copy_from_slice(&parts.weight[..n]);
        }
        if self.number_density_h {
            // the next step's h from the number density this step's matrix measured (F40);
            // h from these volumes instead (F9), lagged so, is unstable: measured on the
            // 1-D contact of tests/schemes.rs, the pressure error grew from 0.24 to 2.8 by t = 0.3
            next_h::<D>(&mut parts.h[..n], &self.rows.number_density[..n], self.eta);
        }
        self.steps_since_sync += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::newton_forcing;

    #[test]
    fn the_newton_forcing_ends_below_the_tolerance_near_the_root_and_is_quadratic_far_from_it() {
        let tolerance = 1e-6;
        // near the root: what is left, about η r, is half the tolerance
        let r = 1.5e-3;
        assert!((newton_forcing(r, tolerance) * r - 0.5 * tolerance).abs() < 1e-20);
        // farther: η = r², at most 0.1
        assert!((newton_forcing(0.01, tolerance) - 1e-4).abs() < 1e-18);
        assert_eq!(newton_forcing(0.5, tolerance), 0.1);
    }
}
