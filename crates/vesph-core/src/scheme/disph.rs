//! Energy-weighted, density-independent SPH: Z = U = m u, so y = q is the
//! energy density and V = U/q, p = (γ-1) q (formulations.md (F1)-(F16), notes
//! [1]-[13]; Saitoh & Makino 2013 in the notes' symmetric form, formulations.md §2).
//!
//! The constant (γ-1) of the weight cancels in V and is dropped.

use super::{Law, Scheme, VolumeElementLaw, VolumePass, VolumeReport};
use crate::error::Result;
use crate::force::{ForcePass, PairLaw};
use crate::particles::Particles;

/// `disph`'s own settings (`scheme.*`; the table is in `catalogue.rs`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DisphSettings {
    /// the pair law (`scheme.law`)
    pub law: Law,
}

/// Energy-weighted DISPH (`disph`): Z = U, volumes V = U/q, and the notes'
/// pair law [`super::VolumeElementLaw`] (formulations.md (F14), (F11)), or
/// the Lagrangian one ([`LagrangianDisphLaw`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Disph {
    /// its settings (`scheme.*`)
    pub settings: DisphSettings,
}

/// The DISPH pair law derived from the Lagrangian with grad-h terms
/// (Saitoh & Makino 2013, ApJ 768, 44; Hopkins 2013, MNRAS 428, 2840, eq. 11
/// with x = U, y = q): each kernel at its own h, with the grad-h factor f of
/// its own particle (formulations.md (F46), (F47)),
///   m_i dv_i/dt = -Σ_j V_i V_j [p_j f_i ∇_i W(h_i) + p_i f_j ∇_i W(h_j)]   (F46)
///   dU_i/dt     =  Σ_j V_i V_j p_j f_i v_ij·∇_i W(h_i)                    (F47)
/// with f_i = [1 + h_i/(D q_i) ∂q_i/∂h_i]^(-1) from the smoothing pass (h is
/// set by q itself, h = η (U/q)^(1/D), so f has the form of (F20)).
pub struct LagrangianDisphLaw;

impl<const D: usize> PairLaw<D> for LagrangianDisphLaw {
    #[inline(always)]
    fn pair(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64) {
        let vv = p.volume[i] * p.volume[j];
        let own = p.pressure[j] * p.grad_h[i] * gi;
        let other = p.pressure[i] * p.grad_h[j] * gj;
        // (own + other is other + own bit for bit: c is symmetric)
        ((own + other) * vv, own * vv)
    }

    #[inline(always)]
    fn pair_both(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64, f64) {
        let vv = p.volume[i] * p.volume[j];
        let own = p.pressure[j] * p.grad_h[i] * gi;
        let other = p.pressure[i] * p.grad_h[j] * gj;
        ((own + other) * vv, own * vv, other * vv)
    }
}

impl<const D: usize> Scheme<D> for Disph {
    fn name(&self) -> &'static str {
        "disph"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        match self.settings.law {
            Law::Notes => pass.run(&VolumeElementLaw),
            Law::Lagrangian => pass.run(&LagrangianDisphLaw),
        }
    }

    fn local_volumes(&self) -> bool {
        true
    }

    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport> {
        let p = &mut *pass.parts;
        // Z_i = U_i  (formulations.md (F1), notes [1])
        p.weight[..p.n_owned].copy_from_slice(&p.thermal_energy[..p.n_owned]);
        let r = pass.smooth()?;
        pass.volumes_from_weights();
        Ok(VolumeReport {
            h_iterations: r.max_iterations,
            max_support: r.max_support,
            ..Default::default()
        })
    }
}
