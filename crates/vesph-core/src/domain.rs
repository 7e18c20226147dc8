//! Domain decomposition for MPI: each rank owns a contiguous stretch of the
//! Morton curve over the box, cut so that every rank has about the same work
//! (neighbour counts), and particles migrate to their stretch's owner.
//!
//! The curve is cut at the boundaries of 2^16 bins of the key's top bits;
//! the work per bin is summed over the ranks, so each rank computes the same
//! cuts. Cuts are recomputed when the busiest rank's work exceeds the mean
//! by [`IMBALANCE`]; in between, particles that drifted out of their rank's
//! stretch move to the new owner at every re-sort.

use crate::comm::Comm;
use crate::geometry::{SimBox, Vector};
use crate::particles::Particles;
use crate::sfc;

/// Bins of the curve (the cuts' granularity).
const BIN_BITS: u32 = 16;
/// Rebalance when max work / mean work exceeds this.
pub const IMBALANCE: f64 = 1.1;

/// The cuts: rank r owns the bins `cuts[r]..cuts[r + 1]`.
#[derive(Clone, Debug, Default)]
pub struct Domain {
    cuts: Vec<usize>,
}

/// The curve's bounds: the box, widened to every rank's particles on
/// non-periodic axes (where particles may sit on or past a face).
fn bounds<const D: usize>(
    positions: &[Vector<D>],
    sim_box: &SimBox<D>,
    comm: &dyn Comm,
) -> (Vector<D>, Vector<D>) {
    let (mut lo, mut hi) = (sim_box.lo, sim_box.hi);
    for x in positions {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    comm.min(&mut lo);
    comm.max(&mut hi);
    (lo, hi)
}

fn bins<const D: usize>(positions: &[Vector<D>], lo: &Vector<D>, hi: &Vector<D>) -> Vec<usize> {
    let shift = sfc::key_bits(D) - BIN_BITS;
    sfc::morton_keys(positions, lo, hi)
        .into_iter()
        .map(|k| (k >> shift) as usize)
        .collect()
}

impl Domain {
    /// Cuts for the per-bin work `work` (the same array on every rank).
    fn cut(work: &[f64], ranks: usize) -> Domain {
        let total: f64 = work.iter().sum();
        let mut cuts = vec![0usize; ranks + 1];
        cuts[ranks] = work.len();
        let (mut acc, mut r) = (0.0, 1);
        for (b, w) in work.iter().enumerate() {
            while r < ranks && acc >= total * r as f64 / ranks as f64 {
                cuts[r] = b;
                r += 1;
            }
            acc += w;
        }
        while r < ranks {
            cuts[r] = work.len();
            r += 1;
        }
        Domain { cuts }
    }

    fn owner(&self, bin: usize) -> usize {
        // the last cut at or below the bin
        self.cuts[1..].partition_point(|&c| c <= bin)
    }

    /// The cuts for initial conditions that every rank holds in full (equal
    /// work per particle), and which of them this rank keeps.
    pub fn initial<const D: usize>(
        positions: &[Vector<D>],
        sim_box: &SimBox<D>,
        comm: &dyn Comm,
    ) -> (Domain, Vec<bool>) {
        let (lo, hi) = bounds(positions, sim_box, &crate::comm::Serial);
        let b = bins(positions, &lo, &hi);
        let mut work = vec![0.0; 1 << BIN_BITS];
        for &k in &b {
            work[k] += 1.0;
        }
        let d = Domain::cut(&work, comm.size());
        let me = comm.rank();
        let keep = b.iter().map(|&k| d.owner(k) == me).collect();
        (d, keep)
    }

    /// Recuts if the work is out of balance, then sends every owned particle
    /// whose bin another rank owns to that rank (call with no ghosts). Work
    /// per particle is its neighbour count.
    pub fn migrate<const D: usize>(
        &mut self,
        parts: &mut Particles<D>,
        sim_box: &SimBox<D>,
        comm: &dyn Comm,
    ) {
        let n = parts.n_owned;
        let (lo, hi) = bounds(&parts.position[..n], sim_box, comm);
        let b = bins(&parts.position[..n], &lo, &hi);
        let weight = |i: usize| parts.neighbours[i].max(1) as f64;
        let mine: f64 = (0..n).map(weight).sum();
        let (most, total) = (comm.max_f64(mine), comm.sum_f64(mine));
        if self.cuts.len() != comm.size() + 1 || most > IMBALANCE * total / comm.size() as f64 {
            let mut work = vec![0.0; 1 << BIN_BITS];
            for (i, &k) in b.iter().enumerate() {
                work[k] += weight(i);
            }
            comm.sum(&mut work);
            *self = Domain::cut(&work, comm.size());
        }
        let me = comm.rank();
        let mut send = vec![Vec::new(); comm.size()];
        let mut keep = vec![true; n];
        for i in 0..n {
            let r = self.owner(b[i]);
            if r != me {
                keep[i] = false;
                parts.pack_owned(i, &mut send[r]);
            }
        }
        let (mut recv, mut counts) = (Vec::new(), Vec::new());
        comm.exchange(&send, &mut recv, &mut counts);
        parts.retain_owned(&keep);
        let mut at = 0;
        while at < recv.len() {
            at += parts.push_owned(&recv[at..]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuts_share_work_evenly_and_cover_every_bin() {
        let mut work = vec![0.0; 1 << BIN_BITS];
        for (b, w) in work.iter_mut().enumerate() {
            *w = if b % 3 == 0 { 2.0 } else { 1.0 };
        }
        let d = Domain::cut(&work, 4);
        assert_eq!(d.cuts[0], 0);
        assert_eq!(d.cuts[4], work.len());
        let total: f64 = work.iter().sum();
        for r in 0..4 {
            assert!(d.cuts[r] < d.cuts[r + 1]);
            let w: f64 = work[d.cuts[r]..d.cuts[r + 1]].iter().sum();
            assert!((w / (total / 4.0) - 1.0).abs() < 1e-3, "rank {r}: {w}");
            assert_eq!(d.owner(d.cuts[r]), r);
            assert_eq!(d.owner(d.cuts[r + 1] - 1), r);
        }
    }
}
