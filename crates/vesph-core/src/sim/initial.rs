//! Initial conditions: what a run starts from, the checks that refuse
//! conditions the engine cannot use, and the owned particles built from them.

use crate::error::{Error, Result};
use crate::geometry::{SimBox, Vector};
use crate::particles::Particles;

/// Initial conditions. Velocities and positions are per particle; `internal_energy`
/// is the specific internal energy u.
#[derive(Clone, Debug)]
pub struct InitialState<const D: usize> {
    /// particle positions, inside the box
    pub position: Vec<Vector<D>>,
    /// particle velocities
    pub velocity: Vec<Vector<D>>,
    /// particle masses
    pub mass: Vec<f64>,
    /// specific internal energies u
    pub internal_energy: Vec<f64>,
    /// smoothing lengths; estimated from the mean volume when absent
    pub h: Option<Vec<f64>>,
    /// particle IDs; 0..N when absent
    pub id: Option<Vec<u64>>,
    /// the simulation box
    pub sim_box: SimBox<D>,
}

/// Checks that every value is finite and positive, naming the first
/// particle (by `id_of` its index) that is not.
fn check_finite_positive(name: &str, values: &[f64], id_of: impl Fn(usize) -> u64) -> Result<()> {
    for (i, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::invalid(format!(
                "{name} of particle {} is not finite ({v})",
                id_of(i)
            )));
        }
        if v <= 0.0 {
            return Err(Error::invalid(format!(
                "{name} of particle {} must be positive, got {v}",
                id_of(i)
            )));
        }
    }
    Ok(())
}

impl<const D: usize> InitialState<D> {
    /// Refuses conditions the engine cannot use, naming the first problem:
    /// no particles, arrays of different lengths, an empty or non-finite box,
    /// a non-finite position or velocity, a particle outside the periodic
    /// box, or a mass, internal energy or smoothing length that is not
    /// finite and positive.
    pub fn validate(&self) -> Result<()> {
        let n = self.position.len();
        if n == 0 {
            return Err(Error::invalid("the initial conditions hold no particles"));
        }
        let lens = [
            ("velocities", self.velocity.len()),
            ("masses", self.mass.len()),
            ("internal energies", self.internal_energy.len()),
            ("smoothing lengths", self.h.as_ref().map_or(n, |h| h.len())),
            ("particle IDs", self.id.as_ref().map_or(n, |h| h.len())),
        ];
        for (name, len) in lens {
            if len != n {
                return Err(Error::invalid(format!(
                    "{n} positions but {len} {name}: array lengths differ"
                )));
            }
        }
        let b = self.sim_box;
        for k in 0..D {
            if !(b.lo[k].is_finite() && b.hi[k].is_finite() && b.hi[k] > b.lo[k]) {
                return Err(Error::invalid(format!(
                    "box axis {k} is empty or not finite: [{}, {})",
                    b.lo[k], b.hi[k]
                )));
            }
        }
        let id_of = |i: usize| self.id.as_ref().map_or(i as u64, |id| id[i]);
        for (i, x) in self.position.iter().enumerate() {
            if x.iter()
                .chain(self.velocity[i].iter())
                .any(|c| !c.is_finite())
            {
                return Err(Error::invalid(format!(
                    "position or velocity of particle {} is not finite",
                    id_of(i)
                )));
            }
            if !b.contains_periodic(x) {
                return Err(Error::invalid(format!(
                    "particle {} at {:?} lies outside the periodic box [{:?}, {:?})",
                    id_of(i),
                    x,
                    b.lo,
                    b.hi
                )));
            }
        }
        check_finite_positive("mass", &self.mass, id_of)?;
        check_finite_positive("internal energy", &self.internal_energy, id_of)?;
        if let Some(h) = &self.h {
            check_finite_positive("smoothing length", h, id_of)?;
        }
        Ok(())
    }

    /// The owned particles of these (validated) conditions, in their given
    /// order: U = m u, the given h or η (V_box / N)^(1/D) from the mean
    /// volume, the given IDs or 0..N.
    pub(super) fn into_particles(self, eta: f64) -> Particles<D> {
        let n = self.position.len();
        let b = self.sim_box;
        let id: Vec<u64> = self.id.unwrap_or_else(|| (0..n as u64).collect());
        let h = self.h.unwrap_or_else(|| {
            let volume: f64 = (0..D).map(|k| b.length(k)).product();
            vec![eta * (volume / n as f64).powf(1.0 / D as f64); n]
        });
        let thermal_energy: Vec<f64> = self
            .mass
            .iter()
            .zip(&self.internal_energy)
            .map(|(m, u)| m * u)
            .collect();
        Particles::from_state(
            self.position,
            self.velocity,
            self.mass,
            thermal_energy,
            h,
            id,
        )
    }
}
