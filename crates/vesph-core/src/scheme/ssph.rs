//! Standard SPH: Z = m, so y = ρ and V = m/ρ (formulations.md §1, first row).
//!
//! Forces use the Lagrangian grad-h form (Springel & Hernquist 2002, eq. 7;
//! Price 2012, eq. 61), selected by [`ForceForm::GradH`].

use super::{ForceForm, Scheme, VolumePass, VolumeReport};
use crate::error::Result;

#[derive(Clone, Copy, Debug, Default)]
pub struct Ssph;

impl<const D: usize> Scheme<D> for Ssph {
    fn name(&self) -> &'static str {
        "ssph"
    }

    fn force_form(&self) -> ForceForm {
        ForceForm::GradH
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
