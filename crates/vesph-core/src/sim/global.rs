//! The global step: every particle kicks, drifts and kicks again with one
//! Δt, the least of the particles' Courant steps.
//!
//! The step is the kick-drift-kick leapfrog: a half kick to the half-step
//! velocity, energy and scheme variable, a drift of the positions, a
//! prediction of the full-step values for the force pass, then the closing
//! half kick with the new forces.

use std::time::Instant;

use super::{advance_energy, close_kick, Simulation};
use crate::error::Result;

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
                for k in 0..D {
                    // kick (half), drift, then predict the full-step velocity
                    let vh = p.velocity[i][k] + half * p.acceleration[i][k];
                    p.velocity_half[i][k] = vh;
                    p.position[i][k] += dt * vh;
                    p.velocity[i][k] = vh + half * p.acceleration[i][k];
                }
                self.sim_box.wrap(&mut p.position[i]);
                let uh = p.thermal_energy[i] + half * p.heating[i];
                p.thermal_energy_half[i] = uh;
                p.thermal_energy[i] = advance_energy(uh, half * p.heating[i]).0;
                if evolves {
                    // the scheme's own variable, kicked and predicted the same way
                    let zh = p.evolved[i] + half * p.evolved_rate[i];
                    p.evolved_half[i] = zh;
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
            let (p, evolves) = (&mut self.parts, self.scheme.evolves());
            for i in 0..n {
                self.timings.energy_limited += close_kick(p, i, half, evolves) as u64;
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
