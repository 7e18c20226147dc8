//! Communication between processes: the reductions and exchanges that the
//! passes need, behind one trait.
//!
//! [`Serial`] is the one-process case (every operation is the identity);
//! `comm_mpi::Mpi` (cargo feature `mpi`) runs the same operations over MPI.
//! Passes and schemes call these without knowing how many ranks there are.

/// The operations a pass may ask of the other ranks.
pub trait Comm: Send + Sync {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    /// Element-wise sum over all ranks, in place.
    fn sum(&self, x: &mut [f64]);
    /// Element-wise minimum over all ranks, in place.
    fn min(&self, x: &mut [f64]);
    /// Element-wise maximum over all ranks, in place.
    fn max(&self, x: &mut [f64]);
    /// All-to-all: `send[d]` goes to rank d. On return `recv` holds what every
    /// rank sent here, in rank order, and `counts[s]` how many words came from s.
    fn exchange(&self, send: &[Vec<f64>], recv: &mut Vec<f64>, counts: &mut Vec<usize>);
    /// Every rank's `local` words, concatenated in rank order, on every rank.
    fn gather_all(&self, local: &[f64]) -> Vec<f64>;
    /// The minimum of an integer over all ranks (timeline ticks exceed f64's 2^53).
    fn min_u64(&self, x: u64) -> u64;

    fn is_parallel(&self) -> bool {
        self.size() > 1
    }

    fn sum_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.sum(&mut v);
        v[0]
    }

    fn min_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.min(&mut v);
        v[0]
    }

    fn max_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.max(&mut v);
        v[0]
    }

    /// Whether `flag` holds on any rank.
    fn any(&self, flag: bool) -> bool {
        self.max_f64(if flag { 1.0 } else { 0.0 }) > 0.0
    }
}

/// One process: nothing to communicate.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Comm for Serial {
    fn rank(&self) -> usize {
        0
    }

    fn size(&self) -> usize {
        1
    }

    fn sum(&self, _x: &mut [f64]) {}

    fn min(&self, _x: &mut [f64]) {}

    fn max(&self, _x: &mut [f64]) {}

    fn exchange(&self, send: &[Vec<f64>], recv: &mut Vec<f64>, counts: &mut Vec<usize>) {
        recv.clear();
        recv.extend_from_slice(&send[0]);
        counts.clear();
        counts.push(send[0].len());
    }

    fn gather_all(&self, local: &[f64]) -> Vec<f64> {
        local.to_vec()
    }

    fn min_u64(&self, x: u64) -> u64 {
        x
    }
}
