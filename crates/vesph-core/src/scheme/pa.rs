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

use super::{Scheme, VolumeElementLaw, VolumePass, VolumeReport};
use crate::eos::EquationOfState;
use crate::error::{Error, Result};
use crate::force::ForcePass;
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
    /// stop iterating when max_i |Σ_j Z_j W_ij / y_i - 1| is below this; the
    /// smoothing-length tolerance sets a noise floor near it (1e-6 stalls at
    /// ~1e-7), so keep this no smaller than `hydro.h_tolerance`
    pub tolerance: f64,
    /// iterations allowed per step; more is an error naming the residual
    pub max_iterations: u32,
    /// the iteration's update of y
    pub relaxation: Relaxation,
}

impl Default for PaSettings {
    /// The defaults of the key table (`scheme/catalogue.rs`).
    fn default() -> Self {
        PaSettings {
            alpha: f64::NAN,
            z_update: ZUpdate::Iterate,
            tolerance: f64::NAN,
            max_iterations: 0,
            relaxation: Relaxation::Log,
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

/// Pressure-power SPH (`pa`), y = p^α (formulations.md §3): its settings and
/// the iteration's state between steps.
pub struct PressurePower {
    s: PaSettings,
    started: bool,
    steps_since_sync: u64,
    /// whether the current step's volume pass iterated
    synced: bool,
    /// the iteration's current y (kept between steps, so no allocation in a step)
    y_old: Vec<f64>,
}

impl PressurePower {
    /// The scheme with settings `s`, before its first step.
    pub fn new(s: PaSettings) -> Self {
        PressurePower {
            s,
            started: false,
            steps_since_sync: 0,
            synced: false,
            y_old: Vec::new(),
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

    /// The fixed-point iteration (formulations.md (F27), (F28); notes [31], [32]), from
    /// `smoothed` as the first y.
    fn iterate<const D: usize>(
        &mut self,
        pass: &mut VolumePass<'_, D>,
        report: &mut VolumeReport,
    ) -> Result<()> {
        let (alpha, eos) = (self.s.alpha, pass.eos);
        let n = pass.parts.n_owned;
        self.y_old.clear();
        self.y_old.extend_from_slice(&pass.parts.smoothed[..n]);
        let mut best = (f64::INFINITY, 0u32);
        let comm = pass.ghosts.comm();
        for it in 1..=self.s.max_iterations {
            let p = &mut *pass.parts;
            let mut bad = None;
            for i in 0..n {
                // Z_i = y_i V(p = y_i^(1/α), U_i)   formulations.md (F26), (F27); notes [29], [31]
                let y = self.y_old[i];
                let z = y * eos.volume_for_pressure(y.powf(1.0 / alpha), p.thermal_energy[i]);
                if !(z.is_finite() && z > 0.0) {
                    bad = Some((i, y, z));
                    break;
                }
                p.weight[i] = z;
            }
            // every rank stops together
            if comm.any(bad.is_some()) {
                let Some((i, y, z)) = bad else {
                    return Err(Error::solver(format!(
                        "pa iteration diverged at iteration {it} on another rank; use scheme.relaxation: log"
                    )));
                };
                {
                    return Err(Error::solver(format!(
                        "pa iteration diverged at iteration {it}: weight Z of particle {} became {z:e} \
                         (y = {y:e}, alpha = {alpha}, relaxation {:?}); use scheme.relaxation: log",
                        p.id[i], self.s.relaxation
                    )));
                }
            }
            // y ← Σ_j Z_j W_ij with h_i = η (Z_i / y_i)^(1/D)   formulations.md (F28), notes [32]
            let relaxation = self.s.relaxation;
            let r = pass.smooth().map_err(|e| {
                if e.wanted_reach().is_some() {
                    e
                } else {
                    e.context(format!("pa iteration {it} (relaxation {relaxation:?})"))
                }
            })?;
            report.h_iterations = report.h_iterations.max(r.max_iterations);
            report.max_support = r.max_support;
            let p = &mut *pass.parts;
            let mut residual = 0.0f64;
            for i in 0..n {
                let (y_old, y_sum) = (self.y_old[i], p.smoothed[i]);
                residual = residual.max((y_sum / y_old - 1.0).abs());
                p.volume[i] = p.weight[i] / y_sum;
                self.y_old[i] = match self.s.relaxation {
                    // ln y ← (1-α) ln y_old + α ln Σ Z W   (formulations.md (F29))
                    Relaxation::Log => y_old.powf(1.0 - alpha) * y_sum.powf(alpha),
                    Relaxation::Plain => y_sum,
                };
            }
            let residual = comm.max_f64(if residual.is_nan() {
                f64::INFINITY
            } else {
                residual
            });
            report.solver_iterations = it;
            report.solver_residual = residual;
            if residual < self.s.tolerance {
                return Ok(());
            }
            if !residual.is_finite() {
                break;
            }
            // stalled: no 1% gain on the best residual in 50 iterations
            if residual < 0.99 * best.0 {
                best = (residual, it);
            } else if it - best.1 >= 50 {
                return Err(Error::solver(format!(
                    "pa iteration stalled: residual max|Σ Z W / y - 1| = {residual:.3e} has not fallen below \
                     {:.3e} in 50 iterations (tolerance {:.1e}, alpha = {alpha}); the h tolerance sets a \
                     floor, and extreme pressure contrasts slow the iteration",
                    best.0, self.s.tolerance
                )));
            }
        }
        Err(Error::solver(format!(
            "pa iteration did not converge: residual max|Σ Z W / y - 1| = {:.3e} after {} iterations \
             (tolerance {:.1e}, alpha = {}, relaxation {:?}); raise scheme.max_iterations or scheme.tolerance",
            report.solver_residual, report.solver_iterations, self.s.tolerance, alpha, self.s.relaxation
        )))
    }
}

impl<const D: usize> Scheme<D> for PressurePower {
    fn name(&self) -> &'static str {
        "pa"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        pass.run(&VolumeElementLaw)
    }

    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport> {
        let mode = self.mode(pass.eos);
        self.synced = false;
        let mut report = VolumeReport::default();
        let n = pass.parts.n_owned;
        match mode {
            Mode::Disph => {
                let g1 = pass.eos.gamma() - 1.0;
                let p = &mut *pass.parts;
                for i in 0..n {
                    p.weight[i] = g1 * p.thermal_energy[i];
                }
            }
            Mode::Entropy | Mode::Evolve => {
                let p = &mut *pass.parts;
                p.weight[..n].copy_from_slice(&p.evolved[..n]);
            }
            Mode::Iterate => {
                if !self.started {
                    // start from the DISPH value y = p^α with p = (γ-1) Σ U W   (formulations.md §3)
                    let g1 = pass.eos.gamma() - 1.0;
                    let p = &mut *pass.parts;
                    for i in 0..n {
                        p.weight[i] = g1 * p.thermal_energy[i];
                    }
                    let r = pass.smooth()?;
                    report.h_iterations = r.max_iterations;
                    // pa cannot hold p <= 0 (y = p^α); where the DISPH estimate is not
                    // positive (a stiffened gas near a contact, say) start from a small
                    // positive pressure instead: the iteration then finds its fixed point
                    let p = &mut *pass.parts;
                    let mut p_max = 0.0f64;
                    for i in 0..n {
                        let pressure = pass.eos.pressure(
                            p.mass[i] * p.smoothed[i] / p.weight[i],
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
                    for i in 0..n {
                        p.smoothed[i] = p.scheme_scratch[i].max(1e-6 * p_max).powf(self.s.alpha);
                    }
                }
                self.iterate(pass, &mut report)?;
                self.steps_since_sync = 0;
                self.synced = true;
                let p = &mut *pass.parts;
                p.evolved[..n].copy_from_slice(&p.weight[..n]);
                self.started = true;
                return Ok(report);
            }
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
                // Z ∝ A^(1/γ): only viscous heating changes it
                parts.evolved[i] * alpha * parts.viscous_heating[i] / parts.thermal_energy[i]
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
        if std::mem::take(&mut self.synced) {
            // this step iterated: its Z is the state the next steps evolve
            let n = parts.n_owned;
            parts.evolved[..n].copy_from_slice(&parts.weight[..n]);
        }
        self.steps_since_sync += 1;
    }
}
