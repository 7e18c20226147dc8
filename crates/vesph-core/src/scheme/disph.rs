//! Energy-weighted, density-independent SPH: Z = U = m u, so y = q is the
//! energy density and V = U/q, p = (γ-1) q (formulations.md (F1)-(F16), notes
//! [1]-[13]; Saitoh & Makino 2013 in the notes' symmetric form, formulations.md §2).
//!
//! The constant (γ-1) of the weight cancels in V and is dropped.

use super::{Scheme, VolumeElementLaw, VolumePass, VolumeReport};
use crate::error::Result;
use crate::force::ForcePass;

/// Energy-weighted DISPH (`disph`): Z = U, volumes V = U/q, and the notes'
/// pair law [`super::VolumeElementLaw`] (formulations.md (F14), (F11)).
#[derive(Clone, Copy, Debug, Default)]
pub struct Disph;

impl<const D: usize> Scheme<D> for Disph {
    fn name(&self) -> &'static str {
        "disph"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        pass.run(&VolumeElementLaw)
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
