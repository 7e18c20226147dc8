//! Standard SPH: Z = m, so y = ρ and V = m/ρ (formulations.md §1, first row).
//!
//! Forces use the Lagrangian grad-h form (Springel & Hernquist 2002, eq. 7;
//! Price 2012, eq. 61): the pair law [`GradHLaw`].

use super::{Scheme, VolumePass, VolumeReport};
use crate::error::Result;
use crate::force::{ForcePass, PairLaw};
use crate::particles::Particles;

/// Standard SPH (`ssph`): Z = m, volumes V = m/ρ, and the grad-h pair law
/// `GradHLaw` (formulations.md (F18)-(F20)).
#[derive(Clone, Copy, Debug, Default)]
pub struct Ssph;

impl<const D: usize> Scheme<D> for Ssph {
    fn name(&self) -> &'static str {
        "ssph"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        pass.run(&GradHLaw)
    }

    fn local_volumes(&self) -> bool {
        true
    }

    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport> {
        let p = &mut *pass.parts;
        p.weight[..p.n_owned].copy_from_slice(&p.mass[..p.n_owned]);
        let r = pass.smooth()?;
        pass.volumes_from_weights();
        Ok(VolumeReport {
            h_iterations: r.max_iterations,
            max_support: r.max_support,
            ..Default::default()
        })
    }
}

/// Lagrangian standard SPH with grad-h terms (Springel & Hernquist 2002 eqs. 7, 8;
/// Price 2012 eqs. 61, 66), written for U = m u (formulations.md (F18)-(F20)):
///   m_i dv_i/dt = -Σ_j m_i m_j [f_i P_i/ρ_i² ∇_i W(h_i) + f_j P_j/ρ_j² ∇_i W(h_j)]
///   dU_i/dt     =  Σ_j m_i m_j f_i P_i/ρ_i² v_ij·∇_i W(h_i)
pub struct GradHLaw;

impl<const D: usize> PairLaw<D> for GradHLaw {
    #[inline(always)]
    fn pair(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64) {
        let ai = p.grad_h[i] * p.pressure[i] / (p.density[i] * p.density[i]);
        let aj = p.grad_h[j] * p.pressure[j] / (p.density[j] * p.density[j]);
        let mm = p.mass[i] * p.mass[j];
        (mm * (ai * gi + aj * gj), mm * ai * gi)
    }

    #[inline(always)]
    fn pair_both(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64, f64) {
        // the bits of `pair` from either side: m_j m_i = m_i m_j, and the sum commutes
        let ai = p.grad_h[i] * p.pressure[i] / (p.density[i] * p.density[i]);
        let aj = p.grad_h[j] * p.pressure[j] / (p.density[j] * p.density[j]);
        let mm = p.mass[i] * p.mass[j];
        (mm * (ai * gi + aj * gj), mm * ai * gi, mm * aj * gj)
    }
}
