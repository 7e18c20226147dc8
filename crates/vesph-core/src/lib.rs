#![warn(missing_docs)]
// axis loops `for k in 0..D` index several [f64; D] vectors by one axis k; zips would hide the axis
#![allow(clippy::needless_range_loop)]
// `!(x > 0.0)` is deliberate: unlike `x <= 0.0` it also rejects NaN
#![allow(clippy::neg_cmp_op_on_partial_ord)]
//! vesph-core: the engine of vesph, an SPH code for the volume-element family
//! of formulations (standard SPH, DISPH, pressure-power and volume schemes).
//!
//! A step is a pipeline of passes over structure-of-arrays particles:
//! neighbours (ghosts and cells), smoothing lengths and volumes (the scheme's
//! one job), forces and heating (shared), then kick and drift.
//!
//! # Module map
//!
//! **Physics** (what is solved):
//! - [`kernel`]: the smoothing kernels W(r, h) and their support ratio H/h;
//! - [`eos`]: equations of state p(ρ, u), c(ρ, u) and V(p, U);
//! - [`viscosity`]: artificial viscosity and the Balsara switch;
//! - [`conduction`]: artificial conduction of u, with its pressure switch;
//! - [`smoothing`]: the smoothing pass, h_i and y_i = Σ_j Z_j W_ij for given weights Z;
//! - [`scheme`]: how each member of the family obtains its volumes
//!   (`ssph`, `disph`, `pa`, and `volume/` with its matrix and cell colouring);
//! - [`force`]: the force and heating pass shared by every scheme;
//! - [`gravity`]: self-gravity (a Barnes–Hut tree) and external potentials;
//! - [`limiter`]: the Saitoh & Makino time-step limiter for individual steps.
//!
//! **Integration and state** (how a run advances):
//! - [`sim`]: the [`Simulation`] and its pipeline (neighbours and volumes,
//!   then forces); the kick-drift-kick integrator with a global step
//!   (`sim/global.rs`) or individual time steps (`sim/individual.rs`), and
//!   the initial conditions and their checks (`sim/initial.rs`);
//! - [`timeline`]: the integer timeline of individual time steps;
//! - [`particles`]: the structure-of-arrays particle storage;
//! - [`cells`]: cell lists, the neighbour search;
//! - [`geometry`]: small vectors and the simulation box;
//! - [`settings`]: every setting's key, default, meaning and bounds, written
//!   once (the tables of `sim/config.rs` and `scheme/catalogue.rs`);
//! - [`error`]: the engine's error type.
//!
//! **Parallel plumbing** (where particles live; a serial run passes through
//! it unchanged):
//! - [`comm`]: the reductions and exchanges between processes ([`comm::Serial`]
//!   for one); `comm_mpi` runs them over MPI (cargo feature `mpi`);
//! - [`domain`]: the decomposition along the space-filling curve, and migration;
//! - [`sfc`]: the Morton (space-filling-curve) order;
//! - [`ghosts`]: periodic images and other ranks' copies, the one way
//!   outside particles enter the neighbour passes.

// physics
pub mod conduction;
pub mod eos;
pub mod force;
pub mod gravity;
pub mod kernel;
pub mod limiter;
pub mod scheme;
pub mod smoothing;
pub mod viscosity;

// integration and state
pub mod cells;
pub mod error;
pub mod geometry;
pub mod particles;
pub mod settings;
pub mod sim;
pub mod timeline;

// parallel plumbing
pub mod comm;
#[cfg(feature = "mpi")]
pub mod comm_mpi;
pub mod domain;
pub mod ghosts;
pub mod sfc;

pub use error::{Error, ErrorKind, Result};
pub use geometry::SimBox;
pub use kernel::{Kernel, KernelKind};
pub use scheme::SchemeChoice;
pub use sim::{Config, InitialState, Simulation};

/// Uniform numbers in [0, 1) from a 64-bit linear congruential generator, for
/// the unit tests' point sets (which need no statistical quality).
#[cfg(test)]
pub(crate) fn test_uniforms(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}
