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
//!
//! The neighbours are those of the force pass (0 < r_ij < max(H_i, H_j), the
//! same cells and supports), so when its gather kept them ([`NeighbourLists`])
//! the limiter reads them instead of walking the cells again; either way it
//! sees the same neighbours and gives the same bits.

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use rayon::prelude::*;

use crate::cells::CellGrid;
use crate::force::pair_r2;
use crate::geometry::Vector;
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
                nb.grid.for_each_pair_candidate(&xi, 1.0 / inv_i, |j| {
                    if pair_r2(nb.position, nb.inv_support, &xi, inv_i, j).is_some() {
                        neighbours.push(j as u32);
                    }
                });
                limit_one(i, &neighbours, nb.resolve, current, want, wake);
            })
        });
}

/// As [`limit`], with the neighbours the force pass's gather kept for
/// exactly these `active` particles at the current positions.
pub fn limit_listed(
    lists: &NeighbourLists,
    resolve: &(dyn Fn(usize) -> usize + Sync),
    active: &[u32],
    current: &[f64],
    wanted: &mut [f64],
    wake: &[AtomicU64],
) {
    assert!(
        lists.covers(active.len()),
        "the neighbour lists are for another set of active particles"
    );
    wanted
        .par_chunks_mut(LIST_CHUNK)
        .zip(active.par_chunks(LIST_CHUNK))
        .enumerate()
        .for_each(|(c, (wants, ids))| {
            let chunk = lists.chunk(c);
            let mut start = 0;
            for (k, (want, &i)) in wants.iter_mut().zip(ids).enumerate() {
                let end = chunk.ends[k] as usize;
                limit_one(
                    i as usize,
                    &chunk.entries[start..end],
                    resolve,
                    current,
                    want,
                    wake,
                );
                start = end;
            }
        });
}

/// The limiter for active particle i with its neighbour entries: `want` is
/// cut to LIMITER_RATIO × the shortest neighbour step (gather), and every
/// neighbour's wake-up lowered to LIMITER_RATIO × the result (scatter). A
/// periodic image of i itself is no neighbour.
#[inline]
fn limit_one(
    i: usize,
    entries: &[u32],
    resolve: &(dyn Fn(usize) -> usize + Sync),
    current: &[f64],
    want: &mut f64,
    wake: &[AtomicU64],
) {
    let ratio = LIMITER_RATIO as f64;
    let mut shortest = f64::INFINITY;
    for &j in entries {
        let s = resolve(j as usize);
        if s != i {
            shortest = shortest.min(current[s]);
        }
    }
    *want = want.min(ratio * shortest);
    let bits = (ratio * *want).to_bits();
    for &j in entries {
        let s = resolve(j as usize);
        if s != i {
            // positive floats order like their bit patterns
            wake[s].fetch_min(bits, Ordering::Relaxed);
        }
    }
}

/// Active particles per chunk of [`NeighbourLists`].
pub const LIST_CHUNK: usize = 64;

/// The neighbour entries of each active particle, as the force pass's gather
/// found them, kept for the limiter of the same step: the gather fills one
/// chunk per LIST_CHUNK active particles (in `active`'s order), so the
/// threads write disjoint chunks and the contents do not depend on them.
#[derive(Default)]
pub struct NeighbourLists {
    chunks: Vec<Mutex<ListChunk>>,
    /// the number of active particles the lists were laid out for (0: none)
    laid_out: usize,
}

/// One chunk: the neighbour entries of its particles one after another, and
/// where each particle's entries end.
#[derive(Default)]
pub struct ListChunk {
    entries: Vec<u32>,
    ends: Vec<u32>,
}

impl ListChunk {
    /// Appends the next particle's neighbour entries.
    pub fn push(&mut self, entries: impl Iterator<Item = u32>) {
        self.entries.extend(entries);
        self.ends.push(self.entries.len() as u32);
    }
}

impl NeighbourLists {
    /// Empties the lists and lays out chunks for `active` particles (kept
    /// between steps, so that a step allocates nothing once they have grown).
    pub fn lay_out(&mut self, active: usize) {
        let n = active.div_ceil(LIST_CHUNK);
        if self.chunks.len() < n {
            self.chunks.resize_with(n, Default::default);
        }
        for c in &mut self.chunks[..n] {
            let c = c.get_mut().unwrap_or_else(|e| e.into_inner());
            c.entries.clear();
            c.ends.clear();
        }
        self.laid_out = active;
    }

    /// Marks the lists out of date (the particles moved, or no gather kept them).
    pub fn forget(&mut self) {
        self.laid_out = 0;
    }

    /// Whether the lists hold the neighbours of `active` particles.
    pub fn covers(&self, active: usize) -> bool {
        active > 0 && self.laid_out == active
    }

    /// Chunk c, for the one thread that fills or reads it.
    pub fn chunk(&self, c: usize) -> MutexGuard<'_, ListChunk> {
        self.chunks[c].lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Whether a particle told `cap` (its least wake-up, ∞ for none) must take
/// it: when active, or asleep on a longer step. (The least cap decides: the
/// caps below `current` are empty exactly when the least one is not below it.)
#[inline]
pub fn needs_waking(cap: f64, active: bool, current: f64) -> bool {
    cap.is_finite() && (active || current > cap)
}
