//! [`Comm`] over MPI (cargo feature `mpi`, the `mpi` crate on the system's
//! Open MPI). Only the thread that initialised MPI calls it (rayon threads
//! compute between the calls: MPI_THREAD_FUNNELED).

use std::sync::Mutex;

use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;

use crate::comm::Comm;

/// The universe this process created; dropping it calls MPI_Finalize.
static UNIVERSE: Mutex<Option<Universe>> = Mutex::new(None);

/// Initialises MPI unless it already is (by this library or, say, mpi4py).
/// Returns whether MPI is usable.
pub fn init() -> bool {
    if mpi::environment::is_finalized() {
        return false;
    }
    let mut u = UNIVERSE.lock().unwrap_or_else(|e| e.into_inner());
    if u.is_none() && !mpi::environment::is_initialized() {
        if let Some((universe, _)) = mpi::initialize_with_threading(mpi::Threading::Funneled) {
            *u = Some(universe);
        }
    }
    mpi::environment::is_initialized()
}

/// Calls MPI_Finalize if this library initialised MPI (idempotent).
pub fn finalize() {
    let u = UNIVERSE.lock().unwrap_or_else(|e| e.into_inner()).take();
    drop(u);
}

/// Whether MPI is initialised and not finalised.
pub fn active() -> bool {
    mpi::environment::is_initialized() && !mpi::environment::is_finalized()
}

/// MPI_COMM_WORLD.
#[derive(Clone, Copy, Debug, Default)]
pub struct Mpi;

impl Mpi {
    fn world(&self) -> SimpleCommunicator {
        SimpleCommunicator::world()
    }

    fn reduce(&self, x: &mut [f64], op: SystemOperation) {
        let input = x.to_vec();
        self.world().all_reduce_into(&input[..], x, op);
    }
}

fn displacements(counts: &[Count]) -> Vec<Count> {
    let mut at = 0;
    counts
        .iter()
        .map(|&c| {
            let d = at;
            at += c;
            d
        })
        .collect()
}

impl Comm for Mpi {
    fn rank(&self) -> usize {
        self.world().rank() as usize
    }

    fn size(&self) -> usize {
        self.world().size() as usize
    }

    fn sum(&self, x: &mut [f64]) {
        self.reduce(x, SystemOperation::sum());
    }

    fn min(&self, x: &mut [f64]) {
        self.reduce(x, SystemOperation::min());
    }

    fn max(&self, x: &mut [f64]) {
        self.reduce(x, SystemOperation::max());
    }

    fn exchange(&self, send: &[Vec<f64>], recv: &mut Vec<f64>, counts: &mut Vec<usize>) {
        let w = self.world();
        let n = w.size() as usize;
        let send_counts: Vec<Count> = send.iter().map(|v| v.len() as Count).collect();
        let mut recv_counts = vec![0 as Count; n];
        w.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        let flat: Vec<f64> = send.iter().flatten().copied().collect();
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        recv.clear();
        recv.resize(total, 0.0);
        let (sd, rd) = (displacements(&send_counts), displacements(&recv_counts));
        {
            let out = Partition::new(&flat[..], &send_counts[..], &sd[..]);
            let mut into = PartitionMut::new(&mut recv[..], &recv_counts[..], &rd[..]);
            w.all_to_all_varcount_into(&out, &mut into);
        }
        counts.clear();
        counts.extend(recv_counts.iter().map(|&c| c as usize));
    }

    fn gather_all(&self, local: &[f64]) -> Vec<f64> {
        let w = self.world();
        let n = w.size() as usize;
        let mine = local.len() as Count;
        let mut counts = vec![0 as Count; n];
        w.all_gather_into(&mine, &mut counts[..]);
        let d = displacements(&counts);
        let mut out = vec![0.0; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut into = PartitionMut::new(&mut out[..], &counts[..], &d[..]);
            w.all_gather_varcount_into(local, &mut into);
        }
        out
    }

    fn min_u64(&self, x: u64) -> u64 {
        let mut out = x;
        self.world()
            .all_reduce_into(&x, &mut out, SystemOperation::min());
        out
    }
}
