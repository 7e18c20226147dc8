//! Individual time steps: kick-drift-kick in power-of-two time bins.
//!
//! A cycle runs from one synchronisation point to the next (the longest
//! step any particle may take). Inside it each particle i steps with
//! Δt_i = 2^-b_i of the cycle (`crate::timeline`); at every bin boundary
//! only the particles whose step ends there are active:
//! - every particle drifts, x += v_{1/2} Δt, and its velocity, energy and
//!   scheme variable are predicted to the current time from their
//!   half-step values (so neighbours see current values);
//! - inactive particles drift their volume and smoothing length with the
//!   velocity divergence, V ∝ exp(∇·v t), h ∝ V^(1/D) (local schemes: only
//!   active particles solve new volumes; implicit schemes solve everyone);
//! - active particles get forces, their closing half kick, a new step from
//!   their CFL condition and the Saitoh & Makino limiter, and their opening
//!   half kick;
//! - particles woken by the limiter have their step cut short, with the
//!   opening kick corrected to the shorter step (as in SWIFT).
//!
//! Momentum and energy are exact only to the integrator's order here:
//! pair forces act on i and j at different times.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use super::{advance_energy, close_kick, Simulation};
use crate::error::{Error, Result};
use crate::limiter::{self, NeighbourLists, Neighbourhood};
use crate::particles::Particles;
use crate::timeline::{step_ticks, ticks_of, woken_end, CYCLE_TICKS};

/// The limiter's work arrays, kept between uses so that a step allocates
/// nothing (empty until individual steps use them).
#[derive(Default)]
pub(super) struct LimiterScratch {
    /// wanted steps of the active particles (every owned one at a
    /// synchronisation point), lowered to their caps
    wanted: Vec<f64>,
    /// the current step of every entry (ghosts copied from their owners)
    current: Vec<f64>,
    /// per entry: the least wake-up asked by a neighbour, as f64 bits
    /// (lowered by the limiter's threads)
    wake: Vec<AtomicU64>,
    /// per entry: the least wake-up, brought home to the owned particles
    cap: Vec<f64>,
    /// the active particles' neighbours, kept by the force pass when few
    /// are active ([`keeps_neighbour_lists`])
    pub(super) lists: NeighbourLists,
}

/// Whether the force pass keeps the neighbours of `active` of `owned`
/// particles for the limiter: with individual steps and the limiter, when at
/// most a quarter are active. That bounds the lists' memory (4 B per
/// neighbour) to about 60 B per particle; at a synchronisation point, where
/// everyone is active, the limiter walks the cells instead. Either way it
/// sees the same neighbours, so this choice (which may differ between
/// ranks) changes no bit.
pub(super) fn keeps_neighbour_lists(limiter: bool, active: usize, owned: usize) -> bool {
    limiter && active > 0 && 2 * active <= owned
}

impl LimiterScratch {
    /// Drops the per-entry wake-ups, so that the next use lays them out anew
    /// (after the particle arrays were replaced).
    pub(super) fn forget_entries(&mut self) {
        self.wake.clear();
        self.lists.forget();
    }
}

/// The opening half kick of particle i's step: half-step values from the
/// current ones (the scheme's variable where it `evolves` one).
#[inline]
fn open_kick<const D: usize>(p: &mut Particles<D>, i: usize, half: f64, evolves: bool) {
    for k in 0..D {
        p.velocity_half[i][k] = p.velocity[i][k] + half * p.acceleration[i][k];
    }
    p.thermal_energy_half[i] = p.thermal_energy[i] + half * p.heating[i];
    if evolves {
        p.evolved_half[i] = p.evolved[i] + half * p.evolved_rate[i];
    }
}

impl<const D: usize> Simulation<D> {
    /// At a synchronisation point (every particle active, forces fresh):
    /// each particle's next step from its CFL condition and the limiter,
    /// stored in `parts.step_length`. Returns the cycle length to take next
    /// (the same on every rank).
    pub(super) fn plan_steps(&mut self) -> f64 {
        let n = self.parts.n_owned;
        self.activate_all();
        self.limiter_scratch.wanted.clear();
        for i in 0..n {
            let dt = self.particle_step(i);
            self.limiter_scratch.wanted.push(dt);
        }
        if self.config.limiter {
            self.limiter_scratch.current.clear();
            self.limiter_scratch
                .current
                .extend_from_slice(&self.limiter_scratch.wanted);
            self.run_limiter();
            for i in 0..n {
                self.limiter_scratch.wanted[i] =
                    self.limiter_scratch.wanted[i].min(self.limiter_scratch.cap[i]);
            }
        }
        self.parts.step_length[..n].copy_from_slice(&self.limiter_scratch.wanted);
        let longest = self
            .limiter_scratch
            .wanted
            .iter()
            .fold(0.0, |a: f64, &b| a.max(b));
        self.comm.max_f64(longest).min(self.config.dt_max)
    }

    /// Runs the limiter for the active particles with the owned particles'
    /// `current` steps; leaves in `cap[i]` each owned particle's wake-up (∞
    /// for none), its ghosts' wake-ups here and on other ranks included.
    fn run_limiter(&mut self) {
        let (n, len) = (self.parts.n_owned, self.parts.len());
        self.limiter_scratch.current.resize(len, 0.0);
        self.ghosts.copy_field(&mut self.limiter_scratch.current, n);
        if self.limiter_scratch.wake.len() != len {
            self.limiter_scratch.wake = (0..len).map(|_| Default::default()).collect();
        }
        for w in &self.limiter_scratch.wake {
            w.store(f64::INFINITY.to_bits(), Ordering::Relaxed);
        }
        let ghosts = &self.ghosts;
        let resolve = move |j: usize| ghosts.resolve(j, n);
        let nb = Neighbourhood {
            grid: &self.grid,
            position: &self.parts.position,
            inv_support: &self.inv_support,
            resolve: &resolve,
        };
        let active = &self.active;
        let LimiterScratch {
            current,
            wanted,
            wake,
            lists,
            ..
        } = &mut self.limiter_scratch;
        if lists.covers(active.len()) {
            self.pool
                .install(|| limiter::limit_listed(lists, &resolve, active, current, wanted, wake));
        } else {
            self.pool
                .install(|| limiter::limit(&nb, active, current, wanted, wake));
        }
        self.limiter_scratch.cap.clear();
        self.limiter_scratch.cap.extend(
            self.limiter_scratch
                .wake
                .iter()
                .map(|w| f64::from_bits(w.load(Ordering::Relaxed))),
        );
        self.ghosts
            .min_into_owners(&mut self.limiter_scratch.cap, n);
        for i in 0..n {
            if !limiter::needs_waking(
                self.limiter_scratch.cap[i],
                self.is_active[i],
                self.limiter_scratch.current[i],
            ) {
                self.limiter_scratch.cap[i] = f64::INFINITY;
            }
        }
    }

    /// One cycle of length `cycle` through every occupied time bin.
    pub(super) fn cycle(&mut self, cycle: f64) -> Result<f64> {
        let n = self.parts.n_owned;
        let tick = cycle / CYCLE_TICKS as f64;
        let clock = Instant::now();
        {
            // every particle opens its first step of the cycle at tick 0
            let (p, evolves) = (&mut self.parts, self.scheme.evolves());
            for i in 0..n {
                let len = step_ticks(p.step_length[i], tick, 0);
                p.step_begin[i] = 0;
                p.step_end[i] = len;
                open_kick(p, i, 0.5 * len as f64 * tick, evolves);
            }
        }
        self.steps += 1;
        self.timings.integration += clock.elapsed().as_secs_f64();
        let mut now = 0u64;
        loop {
            let clock = Instant::now();
            let next = self.parts.step_end[..n]
                .iter()
                .copied()
                .min()
                .unwrap_or(CYCLE_TICKS);
            // every rank stops at the same boundary (a rank may have no one active)
            let next = self.comm.min_u64(next);
            self.drift_and_predict(now, next, tick);
            now = next;
            self.check_energies("drift")?;
            self.active.clear();
            self.is_active.clear();
            for i in 0..n {
                let on = self.parts.step_end[i] == now;
                self.is_active.push(on);
                if on {
                    self.active.push(i as u32);
                }
            }
            self.all_active = self.active.len() == n;
            self.timings.integration += clock.elapsed().as_secs_f64();
            self.derivative_time = self.time + now as f64 * tick;
            self.compute_derivatives(true)?;
            let clock = Instant::now();
            self.close_active(tick);
            self.scheme.end_step(&mut self.parts);
            self.check_energies("kick")?;
            if now == CYCLE_TICKS {
                self.timings.integration += clock.elapsed().as_secs_f64();
                break;
            }
            let opened = self.open_active(now, tick);
            self.collective(opened)?;
            self.timings.integration += clock.elapsed().as_secs_f64();
        }
        self.time += cycle;
        let clock = Instant::now();
        self.dt_next = self.plan_steps();
        self.timings.integration += clock.elapsed().as_secs_f64();
        self.finish_step(cycle);
        Ok(cycle)
    }

    /// Drifts every particle from tick `now` to `next` and predicts its
    /// velocity, energy and scheme variable there; inactive particles also
    /// drift V and h with their velocity divergence.
    fn drift_and_predict(&mut self, now: u64, next: u64, tick: f64) {
        let dt = (next - now) as f64 * tick;
        let (p, evolves) = (&mut self.parts, self.scheme.evolves());
        let inv_dim = 1.0 / D as f64;
        for i in 0..p.n_owned {
            let (begin, end) = (p.step_begin[i], p.step_end[i]);
            // time since the middle of the particle's step (integer differences stay exact)
            let since_mid = ((next - begin) as f64 - 0.5 * (end - begin) as f64) * tick;
            for k in 0..D {
                p.position[i][k] += dt * p.velocity_half[i][k];
                p.velocity[i][k] = p.velocity_half[i][k] + since_mid * p.acceleration[i][k];
            }
            self.sim_box.wrap(&mut p.position[i]);
            p.thermal_energy[i] =
                advance_energy(p.thermal_energy_half[i], since_mid * p.heating[i]).0;
            if evolves {
                p.evolved[i] = p.evolved_half[i] + since_mid * p.evolved_rate[i];
            }
            if end != next {
                let growth = (p.div_v_volume[i] * dt).exp();
                p.volume[i] *= growth;
                p.h[i] *= growth.powf(inv_dim);
            }
        }
    }

    /// The closing half kick of every active particle (with its new forces).
    fn close_active(&mut self, tick: f64) {
        let (p, evolves) = (&mut self.parts, self.scheme.evolves());
        for &i in &self.active {
            let i = i as usize;
            let half = 0.5 * (p.step_end[i] - p.step_begin[i]) as f64 * tick;
            let (vh, uh) = (p.velocity_half[i], p.thermal_energy_half[i]);
            let zh = evolves.then(|| p.evolved_half[i]);
            self.timings.energy_limited += close_kick(p, i, half, &vh, uh, zh) as u64;
        }
    }

    /// New steps for the active particles at tick `now` (CFL, limiter,
    /// alignment), their opening half kicks, and the limiter's wake-ups.
    fn open_active(&mut self, now: u64, tick: f64) -> Result<()> {
        let n = self.parts.n_owned;
        self.limiter_scratch.wanted.clear();
        for k in 0..self.active.len() {
            let dt = self.particle_step(self.active[k] as usize);
            self.limiter_scratch.wanted.push(dt);
        }
        if self.config.limiter {
            self.limiter_scratch.current.clear();
            let p = &self.parts;
            self.limiter_scratch
                .current
                .extend((0..n).map(|i| (p.step_end[i] - p.step_begin[i]) as f64 * tick));
            self.run_limiter();
        }
        let (limiter, evolves) = (self.config.limiter, self.scheme.evolves());
        let p = &mut self.parts;
        for (k, &i) in self.active.iter().enumerate() {
            let i = i as usize;
            let mut want = self.limiter_scratch.wanted[k];
            if limiter {
                want = want.min(self.limiter_scratch.cap[i]);
            }
            if !(want.is_finite() && want > 0.0) || want < 0.5 * tick {
                return Err(Error::nonphysical(format!(
                    "particle {} needs a step of {want:e}, below the timeline's resolution \
                     ({tick:e}; 2^-56 of the cycle)",
                    p.id[i]
                )));
            }
            let len = step_ticks(want, tick, now);
            p.step_begin[i] = now;
            p.step_end[i] = now + len;
            open_kick(p, i, 0.5 * len as f64 * tick, evolves);
        }
        if limiter {
            for i in 0..n {
                if self.is_active[i] {
                    continue;
                }
                let cap = self.limiter_scratch.cap[i];
                if !cap.is_finite() {
                    continue;
                }
                let end = woken_end(now, ticks_of(cap, tick).min(CYCLE_TICKS as f64) as u64);
                if end < p.step_end[i] {
                    // the opening kick assumed the old step: shorten it to the new one
                    let shift = -0.5 * (p.step_end[i] - end) as f64 * tick;
                    for c in 0..D {
                        p.velocity_half[i][c] += shift * p.acceleration[i][c];
                    }
                    p.thermal_energy_half[i] += shift * p.heating[i];
                    if evolves {
                        p.evolved_half[i] += shift * p.evolved_rate[i];
                    }
                    p.step_end[i] = end;
                    self.timings.wakeups += 1;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::SimBox;
    use crate::sim::{Config, InitialState};

    /// A periodic box of 9³ particles packed four times denser towards x = 0
    /// (supports spread over about 1.6×), so that the cells' supports differ.
    fn uneven_box() -> InitialState<3> {
        let n = 9;
        let mut position = Vec::new();
        for idx in 0..n * n * n {
            let c = [idx % n, (idx / n) % n, idx / (n * n)];
            let f = |k: usize| {
                (c[k] as f64 + 0.5 + 0.3 * (((idx * 7 + k * 13) % 11) as f64 / 11.0 - 0.5))
                    / n as f64
            };
            position.push([f(0) * f(0), f(1), f(2)]);
        }
        let total = position.len();
        InitialState {
            velocity: vec![[0.0; 3]; total],
            mass: vec![1.0 / total as f64; total],
            internal_energy: vec![1.0; total],
            h: None,
            id: None,
            sim_box: SimBox::new([0.0; 3], [1.0; 3], [true; 3]),
            position,
        }
    }

    /// The limiter with the neighbours the force pass kept, and with its own
    /// walk of the cells: the same shortened steps and wake-ups, bit for bit.
    #[test]
    fn the_limiter_gives_the_same_bits_from_the_force_pass_lists_as_from_its_own_walk() {
        let config = Config {
            individual_steps: true,
            limiter: true,
            threads: 2,
            ..Config::default()
        };
        let mut sim = Simulation::<3>::new(uneven_box(), config).unwrap();
        let n = sim.parts.n_owned;
        // a fifth of the particles active; steps of 1 to 64, each a little different,
        // so that every particle's shortest neighbour and least wake-up are one particle's
        sim.active = (0..n as u32).filter(|i| i % 5 == 0).collect();
        sim.is_active = (0..n).map(|i| i % 5 == 0).collect();
        sim.all_active = false;
        sim.compute_derivatives(true).unwrap();
        assert!(
            sim.limiter_scratch.lists.covers(sim.active.len()),
            "the force pass kept no lists"
        );
        let current: Vec<f64> = (0..n)
            .map(|i| 2f64.powi((i % 7) as i32) * (1.0 + 1e-4 * i as f64))
            .collect();
        let limit = |sim: &mut Simulation<3>| {
            sim.limiter_scratch.wanted = vec![100.0; sim.active.len()];
            sim.limiter_scratch.current = current.clone();
            sim.run_limiter();
            (
                sim.limiter_scratch.wanted.clone(),
                sim.limiter_scratch.cap.clone(),
            )
        };
        let (wanted_listed, cap_listed) = limit(&mut sim);
        sim.limiter_scratch.lists.forget();
        let (wanted_walked, cap_walked) = limit(&mut sim);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&wanted_listed), bits(&wanted_walked));
        assert_eq!(bits(&cap_listed), bits(&cap_walked));
        // the limiter did something: some steps cut, some neighbours woken
        assert!(wanted_walked.iter().all(|&w| w < 100.0));
        assert!(cap_walked.iter().any(|c| c.is_finite()));
    }
}
