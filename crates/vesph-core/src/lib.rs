//! vesph-core: the engine of vesph, an SPH code for the volume-element family
//! of formulations (standard SPH, DISPH, pressure-power and volume schemes).
//!
//! A step is a pipeline of passes over structure-of-arrays particles:
//! neighbours (ghosts and cells), smoothing lengths and volumes (the scheme's
//! one job), forces and heating (shared), then kick and drift.

pub mod cells;
pub mod colour;
pub mod comm;
#[cfg(feature = "mpi")]
pub mod comm_mpi;
pub mod domain;
pub mod eos;
pub mod error;
pub mod force;
pub mod geometry;
pub mod ghosts;
pub mod kernel;
pub mod limiter;
pub mod particles;
pub mod scheme;
pub mod settings;
pub mod sfc;
pub mod sim;
pub mod smoothing;
pub mod timeline;
pub mod viscosity;

pub use error::{Error, ErrorKind, Result};
pub use geometry::SimBox;
pub use kernel::{Kernel, KernelKind};
pub use scheme::SchemeChoice;
pub use sim::{Config, InitialState, Simulation};
