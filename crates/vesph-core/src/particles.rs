//! Structure-of-arrays particle storage.
//!
//! Entries `0..n_owned` are the particles this process owns; entries
//! `n_owned..len()` are ghosts (periodic images, wall particles, or, later,
//! copies received from other MPI ranks), laid down by [`crate::ghosts`].
//! Ghost entries are refreshed copies: a pass reads them like any other
//! neighbour, and never writes them.

use crate::geometry::Vector;

/// The particle arrays. Energies are extensive: `thermal_energy[i] = U_i = m_i u_i`.
#[derive(Clone, Debug, Default)]
pub struct Particles<const D: usize> {
    /// number of owned (non-ghost) particles
    pub n_owned: usize,
    pub id: Vec<u64>,
    pub position: Vec<Vector<D>>,
    /// velocity used by the force passes (the predicted full-step value)
    pub velocity: Vec<Vector<D>>,
    pub mass: Vec<f64>,
    /// the extensive thermal energy U = m u (the specific u is U / m), as
    /// used by the force passes
    pub thermal_energy: Vec<f64>,
    /// smoothing length h (support radius H = gamma_K h)
    pub h: Vec<f64>,
    /// the scheme's weight Z (formulations.md (F1), (F2); notes [1], [14])
    pub weight: Vec<f64>,
    /// the smoothed weight y = sum_j Z_j W_ij (formulations.md (F2), notes [2], [14])
    pub smoothed: Vec<f64>,
    /// volume element V = Z / y
    pub volume: Vec<f64>,
    /// mass density m / V
    pub density: Vec<f64>,
    pub pressure: Vec<f64>,
    pub sound_speed: Vec<f64>,
    /// grad-h correction f_i = [1 + h/(D y) dy/dh]^-1 (Springel & Hernquist 2002)
    pub grad_h: Vec<f64>,
    /// (div v)_i estimated with the weights Z by the smoothing pass (notes
    /// [18]), for the Balsara switch only; compare [`Self::div_v_volume`]
    pub balsara_div_v: Vec<f64>,
    /// |curl v|_i estimated with the weights Z, for the Balsara switch
    pub curl_v: Vec<f64>,
    /// Balsara (1995) switch in [0, 1]
    pub balsara: Vec<f64>,
    /// neighbour count inside the particle's own support
    pub neighbours: Vec<u32>,

    // owned particles only: the integrator's state
    pub acceleration: Vec<Vector<D>>,
    /// dU/dt
    pub heating: Vec<f64>,
    /// maximum signal velocity over neighbours (for the CFL condition)
    pub signal_velocity: Vec<f64>,
    /// velocity after the first half kick
    pub velocity_half: Vec<Vector<D>>,
    /// thermal energy U after the first half kick
    pub thermal_energy_half: Vec<f64>,
    /// (div v)_i = -Σ_j V_j v_ij·∇_i W_ij with the volumes V from the force
    /// pass (formulations.md (F6), notes [6], [18]): drives dV/dt, dZ/dt and
    /// the drift of V and h with individual steps; compare [`Self::balsara_div_v`]
    pub div_v_volume: Vec<f64>,
    /// the part of dU/dt due to artificial viscosity
    pub viscous_heating: Vec<f64>,
    /// a scheme's own evolved variable (Z for `pa` evolve, V for `volume`), kicked
    /// by the integrator like U without knowing what it is
    pub evolved: Vec<f64>,
    pub evolved_half: Vec<f64>,
    /// d(evolved)/dt, set by the scheme after the force pass
    pub evolved_rate: Vec<f64>,

    // individual time steps (see `crate::timeline`)
    /// the step each particle may take next, from its CFL condition and the limiter (seconds)
    pub step_length: Vec<f64>,
    /// start and end of the particle's current step on the integer timeline of the cycle
    pub step_begin: Vec<u64>,
    pub step_end: Vec<u64>,
}

/// One ghost's origin: which owned particle it copies and the periodic shift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GhostOrigin<const D: usize> {
    pub source: usize,
    pub shift: Vector<D>,
}

/// Runs `$body` with `$v` bound to each field that ghosts copy from their
/// source, except `position` (which ghosts shift).
macro_rules! for_each_copied_field {
    ($p:expr, $v:ident => $body:expr) => {{
        {
            let $v = &mut $p.id;
            $body;
        }
        {
            let $v = &mut $p.velocity;
            $body;
        }
        {
            let $v = &mut $p.mass;
            $body;
        }
        {
            let $v = &mut $p.thermal_energy;
            $body;
        }
        {
            let $v = &mut $p.h;
            $body;
        }
        {
            let $v = &mut $p.weight;
            $body;
        }
        {
            let $v = &mut $p.smoothed;
            $body;
        }
        {
            let $v = &mut $p.volume;
            $body;
        }
        {
            let $v = &mut $p.density;
            $body;
        }
        {
            let $v = &mut $p.pressure;
            $body;
        }
        {
            let $v = &mut $p.sound_speed;
            $body;
        }
        {
            let $v = &mut $p.grad_h;
            $body;
        }
        {
            let $v = &mut $p.balsara_div_v;
            $body;
        }
        {
            let $v = &mut $p.curl_v;
            $body;
        }
        {
            let $v = &mut $p.balsara;
            $body;
        }
        {
            let $v = &mut $p.neighbours;
            $body;
        }
    }};
}

/// Runs `$body` with `$v` bound to each field that only owned particles have.
macro_rules! for_each_owned_field {
    ($p:expr, $v:ident => $body:expr) => {{
        {
            let $v = &mut $p.acceleration;
            $body;
        }
        {
            let $v = &mut $p.heating;
            $body;
        }
        {
            let $v = &mut $p.signal_velocity;
            $body;
        }
        {
            let $v = &mut $p.velocity_half;
            $body;
        }
        {
            let $v = &mut $p.thermal_energy_half;
            $body;
        }
        {
            let $v = &mut $p.div_v_volume;
            $body;
        }
        {
            let $v = &mut $p.viscous_heating;
            $body;
        }
        {
            let $v = &mut $p.evolved;
            $body;
        }
        {
            let $v = &mut $p.evolved_half;
            $body;
        }
        {
            let $v = &mut $p.evolved_rate;
            $body;
        }
        {
            let $v = &mut $p.step_length;
            $body;
        }
        {
            let $v = &mut $p.step_begin;
            $body;
        }
        {
            let $v = &mut $p.step_end;
            $body;
        }
    }};
}

impl<const D: usize> Particles<D> {
    /// Number of entries, owned and ghost.
    #[inline]
    pub fn len(&self) -> usize {
        self.position.len()
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Builds owned particles from the initial conditions (`thermal_energy` is U = m u).
    pub fn from_state(
        position: Vec<Vector<D>>,
        velocity: Vec<Vector<D>>,
        mass: Vec<f64>,
        thermal_energy: Vec<f64>,
        h: Vec<f64>,
        id: Vec<u64>,
    ) -> Self {
        let n = position.len();
        Particles {
            n_owned: n,
            id,
            position,
            velocity_half: velocity.clone(),
            velocity,
            mass,
            thermal_energy_half: thermal_energy.clone(),
            thermal_energy,
            h,
            weight: vec![0.0; n],
            smoothed: vec![0.0; n],
            volume: vec![0.0; n],
            density: vec![0.0; n],
            pressure: vec![0.0; n],
            sound_speed: vec![0.0; n],
            grad_h: vec![1.0; n],
            balsara_div_v: vec![0.0; n],
            curl_v: vec![0.0; n],
            balsara: vec![1.0; n],
            neighbours: vec![0; n],
            acceleration: vec![[0.0; D]; n],
            heating: vec![0.0; n],
            signal_velocity: vec![0.0; n],
            div_v_volume: vec![0.0; n],
            viscous_heating: vec![0.0; n],
            evolved: vec![0.0; n],
            evolved_half: vec![0.0; n],
            evolved_rate: vec![0.0; n],
            step_length: vec![0.0; n],
            step_begin: vec![0; n],
            step_end: vec![0; n],
        }
    }

    /// Drops every ghost entry (capacity is kept, so re-adding does not allocate).
    pub fn truncate_ghosts(&mut self) {
        let n = self.n_owned;
        self.position.truncate(n);
        for_each_copied_field!(self, v => v.truncate(n));
    }

    /// Appends a ghost copy of owned particle `src`, shifted by `shift`.
    pub fn push_ghost(&mut self, src: usize, shift: &Vector<D>) {
        let mut x = self.position[src];
        for k in 0..D {
            x[k] += shift[k];
        }
        self.position.push(x);
        for_each_copied_field!(self, v => v.push(v[src]));
    }

    /// Copies every neighbour-visible field from its source into each ghost.
    pub fn refresh_ghosts(&mut self, origins: &[GhostOrigin<D>]) {
        let n = self.n_owned;
        for (g, o) in origins.iter().enumerate() {
            let (d, s) = (n + g, o.source);
            let mut x = self.position[s];
            for k in 0..D {
                x[k] += o.shift[k];
            }
            self.position[d] = x;
            for_each_copied_field!(self, v => v[d] = v[s]);
        }
    }

    /// Reorders the owned particles by `order` (new index k holds old `order[k]`).
    /// Call with no ghosts present. Allocates one scratch copy per field; it is
    /// done at start-up and on the rare re-sorts, never inside a step.
    pub fn permute(&mut self, order: &[usize]) {
        fn apply<T: Copy>(v: &mut [T], order: &[usize]) {
            let tmp: Vec<T> = order.iter().map(|&i| v[i]).collect();
            v.copy_from_slice(&tmp);
        }
        debug_assert_eq!(self.len(), self.n_owned);
        apply(&mut self.position, order);
        for_each_copied_field!(self, v => apply(v, order));
        for_each_owned_field!(self, v => apply(v, order));
    }

    /// Appends entry i's position (shifted) and neighbour-visible fields to `out`.
    pub fn pack_visible(&mut self, i: usize, shift: &Vector<D>, out: &mut Vec<f64>) {
        let mut x = self.position[i];
        for k in 0..D {
            x[k] += shift[k];
        }
        x.put(out);
        for_each_copied_field!(self, v => v[i].put(out));
    }

    /// Writes a packed ghost into entry `d`; returns the words read.
    pub fn unpack_visible(&mut self, d: usize, w: &[f64]) -> usize {
        let mut at = 0;
        self.position[d] = Words::take(w, &mut at);
        for_each_copied_field!(self, v => v[d] = Words::take(w, &mut at));
        at
    }

    /// Appends a ghost entry from packed words; returns the words read.
    pub fn push_visible(&mut self, w: &[f64]) -> usize {
        let mut at = 0;
        self.position.push(Words::take(w, &mut at));
        for_each_copied_field!(self, v => v.push(Words::take(w, &mut at)));
        at
    }

    /// Appends owned particle i, every field, to `out` (for migration).
    pub fn pack_owned(&mut self, i: usize, out: &mut Vec<f64>) {
        self.pack_visible(i, &[0.0; D], out);
        for_each_owned_field!(self, v => v[i].put(out));
    }

    /// Appends an owned particle from packed words (no ghosts may be present);
    /// returns the words read.
    pub fn push_owned(&mut self, w: &[f64]) -> usize {
        debug_assert_eq!(self.len(), self.n_owned);
        let mut at = self.push_visible(w);
        for_each_owned_field!(self, v => v.push(Words::take(w, &mut at)));
        self.n_owned += 1;
        at
    }

    /// Keeps the owned particles with `keep[i]` (no ghosts may be present).
    pub fn retain_owned(&mut self, keep: &[bool]) {
        fn apply<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        debug_assert_eq!(self.len(), self.n_owned);
        apply(&mut self.position, keep);
        for_each_copied_field!(self, v => apply(v, keep));
        for_each_owned_field!(self, v => apply(v, keep));
        self.n_owned = self.position.len();
    }
}

/// A field value as f64 words in a message (integers bit for bit).
pub trait Words: Sized {
    fn put(&self, out: &mut Vec<f64>);
    fn take(w: &[f64], at: &mut usize) -> Self;
}

impl Words for f64 {
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1]
    }
}

impl Words for u64 {
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from_bits(*self));
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1].to_bits()
    }
}

impl Words for u32 {
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from_bits(*self as u64));
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1].to_bits() as u32
    }
}

impl<const D: usize> Words for [f64; D] {
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(self);
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        let mut x = [0.0; D];
        x.copy_from_slice(&w[*at..*at + D]);
        *at += D;
        x
    }
}
