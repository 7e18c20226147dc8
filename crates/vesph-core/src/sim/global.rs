//! The global step: every particle kicks, drifts and kicks again with one
//! Δt, the least of the particles' Courant steps.
//!
//! The step is the kick-drift-kick leapfrog: a half kick to the half-step
//! velocity, energy and scheme variable, a drift of the positions, a
//! prediction of the full-step values for the force pass, then the closing
//! half kick with the new forces. The half-step values are not kept: the
//! closing kick evaluates them again, with the same expression, from the
//! step's restore point (the state at its start), which every step saves.

use std::time::Instant;

use super::{advance_energy, close_kick, Simulation};
use crate::error::Result;
use crate::geometry::Vector;
use crate::particles::Particles;

impl<const D: usize> Simulation<D> {
    /// One kick-drift-kick step of `dt` for every particle; returns `dt`.
    pub(super) fn global_step(&mut self, dt: f64) -> Result<f64> {
        self.activate_all();
        let half = 0.5 * dt;
        let n = self.parts.n_owned;
        let clock = Instant::now();
        {
            // the smoothing solve starts from h drifted with the velocity divergence,
            // h ∝ V^(1/D) with dV/dt = V ∇·v (as inactive particles drift it with
            // individual steps), so that most solves converge at their first h
            let predict = !self.config.smoothing.fixed_h && self.scheme.solves_h();
            let evolves = self.scheme.evolves();
            let h_growth = dt / D as f64;
            let p = &mut self.parts;
            for i in 0..n {
                if predict {
                    p.h[i] *= (h_growth * p.div_v_volume[i]).exp();
                }
                let (vh, uh, zh) = half_step(p, i, half, evolves);
                for k in 0..D {
                    // kick (half), drift, then predict the full-step velocity
                    p.position[i][k] += dt * vh[k];
                    p.velocity[i][k] = vh[k] + half * p.acceleration[i][k];
                }
                self.sim_box.wrap(&mut p.position[i]);
                p.thermal_energy[i] = advance_energy(uh, half * p.heating[i]).0;
                if let Some(zh) = zh {
                    // the scheme's own variable, kicked and predicted the same way
                    p.evolved[i] = zh + half * p.evolved_rate[i];
                }
            }
        }
        self.steps += 1;
        self.check_energies("drift")?;
        self.timings.integration += clock.elapsed().as_secs_f64();
        self.derivative_time = self.time + dt;
        self.compute_derivatives(false)?;
        let clock = Instant::now();
        {
            // the half-step values of the opening kick, from the state the step started in
            let (p, start) = (&mut self.parts, &self.restore_point.parts);
            debug_assert_eq!(start.n_owned, n, "the restore point is this step's");
            let evolves = self.scheme.evolves();
            for i in 0..n {
                let (vh, uh, zh) = half_step(start, i, half, evolves);
                self.timings.energy_limited += close_kick(p, i, half, &vh, uh, zh) as u64;
            }
        }
        self.scheme.end_step(&mut self.parts);
        self.check_energies("kick")?;
        self.time += dt;
        self.dt_next = self.courant_step();
        self.timings.integration += clock.elapsed().as_secs_f64();
        self.finish_step(dt);
        Ok(dt)
    }

    /// Δt = min_i C h_i / v_sig,i, and Δt ≤ ½ U_i / |dU_i/dt| so that no
    /// half kick changes any U by more than a quarter (`particle_step`);
    /// capped by dt_max (or the fixed step).
    pub(super) fn courant_step(&self) -> f64 {
        if let Some(dt) = self.config.fixed_dt {
            return dt;
        }
        let local =
            (0..self.parts.n_owned).fold(self.config.dt_max, |dt, i| dt.min(self.particle_step(i)));
        self.comm.min_f64(local)
    }
}

/// Particle i's half-step velocity, energy and (where the scheme `evolves`
/// one) variable, kicked by `half` from `p`: the opening kick of a global
/// step, for its drift from the current state and for its closing kick from
/// the restore point, which holds the same values.
#[inline]
fn half_step<const D: usize>(
    p: &Particles<D>,
    i: usize,
    half: f64,
    evolves: bool,
) -> (Vector<D>, f64, Option<f64>) {
    let vh = std::array::from_fn(|k| p.velocity[i][k] + half * p.acceleration[i][k]);
    let uh = p.thermal_energy[i] + half * p.heating[i];
    let zh = evolves.then(|| p.evolved[i] + half * p.evolved_rate[i]);
    (vh, uh, zh)
}
