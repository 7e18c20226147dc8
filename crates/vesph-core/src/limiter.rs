//! The time-step limiter of Saitoh & Makino (2009, ApJ 697, L99).
//!
//! With individual steps a particle asleep on a long step does not notice a
//! shock arriving from a neighbour on a short one; the blast then runs into
//! particles that cannot respond and energy is not conserved. The limiter
//! keeps every step within [`LIMITER_RATIO`] times its neighbours' (r_ij <
//! max(H_i, H_j)), in two directions:
//! - gather: an active particle takes at most 4× its neighbours' steps;
//! - scatter (wake-up): a neighbour whose step is longer than 4× an active
//!   particle's new step is told so, and the integrator cuts its step short.
//!
//! The scatter writes every entry, ghosts included; the integrator brings the
//! ghosts' wake-ups home to their owners (across ranks too) before it uses them.

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::cells::CellGrid;
use crate::geometry::{dot, sub, Vector};
use crate::timeline::LIMITER_RATIO;

thread_local! {
    /// the entries whose values the neighbours of the particle being limited hold
    static NEIGHBOURS: RefCell<Vec<u32>> = const { RefCell::new(Vec::new()) };
}

/// The neighbour structure the limiter walks (that of the last force pass).
pub struct Neighbourhood<'a, const D: usize> {
    /// the cells of every entry, owned and ghost
    pub grid: &'a CellGrid<D>,
    /// positions of every entry, owned and ghost
    pub position: &'a [Vector<D>],
    /// 1/H of every entry; the grid's per-cell supports are set from it
    pub inv_support: &'a [f64],
    /// the entry holding each entry's current values
    /// ([`crate::ghosts::GhostLayer::resolve`]): an image's particle
    pub resolve: &'a (dyn Fn(usize) -> usize + Sync),
}

/// For each active particle `active[k]`: limits `wanted[k]` (seconds) to
/// LIMITER_RATIO × the shortest `current` step (seconds, per entry, ghosts
/// included) among its neighbours, and lowers `wake[j]` (f64 bits, per
/// entry; start it at +∞) to LIMITER_RATIO × the limited step for every
/// neighbour j. Only a neighbour that is active or whose current step is
/// longer than its least wake-up is to be woken ([`needs_waking`]).
pub fn limit<const D: usize>(
    nb: &Neighbourhood<'_, D>,
    active: &[u32],
    current: &[f64],
    wanted: &mut [f64],
    wake: &[AtomicU64],
) {
    let ratio = LIMITER_RATIO as f64;
    wanted
        .par_iter_mut()
        .zip(active.par_iter())
        .for_each(|(want, &i)| {
            NEIGHBOURS.with(|buffer| {
                let mut neighbours = buffer.borrow_mut();
                neighbours.clear();
                let i = i as usize;
                let xi = nb.position[i];
                let inv_i = nb.inv_support[i];
                // gather: the shortest neighbour step
                let mut shortest = f64::INFINITY;
                nb.grid.for_each_pair_candidate(&xi, 1.0 / inv_i, |j| {
                    let d = sub(&xi, &nb.position[j]);
                    let r2 = dot(&d, &d);
                    let inv_min = inv_i.min(nb.inv_support[j]);
                    if r2 * inv_min * inv_min < 1.0 {
                        let s = (nb.resolve)(j);
                        if s != i {
                            shortest = shortest.min(current[s]);
                            neighbours.push(s as u32);
                        }
                    }
                });
                *want = want.min(ratio * shortest);
                // scatter: wake neighbours sleeping on longer steps
                let cap = ratio * *want;
                let bits = cap.to_bits();
                for &s in neighbours.iter() {
                    // positive floats order like their bit patterns
                    wake[s as usize].fetch_min(bits, Ordering::Relaxed);
                }
            })
        });
}

/// Whether a particle told `cap` (its least wake-up, ∞ for none) must take
/// it: when active, or asleep on a longer step. (The least cap decides: the
/// caps below `current` are empty exactly when the least one is not below it.)
#[inline]
pub fn needs_waking(cap: f64, active: bool, current: f64) -> bool {
    cap.is_finite() && (active || current > cap)
}
