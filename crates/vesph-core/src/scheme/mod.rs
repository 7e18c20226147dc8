//! Schemes: how each member of the volume-element family obtains its volumes.
//!
//! Every scheme gives particle i a weight Z_i, smooths it into
//! y_i = Σ_j Z_j W_ij and takes V_i = Z_i / y_i (formulations.md §1). A scheme
//! is a small module that says only how Z (and so V) is obtained; the force
//! and energy loops in [`crate::force`] are shared, and the integrator never
//! knows which scheme runs.

mod catalogue;
mod disph;
mod matrix;
mod pa;
mod ssph;
mod volume;

pub use catalogue::{Dissipation, Power, Quantity, SchemeInfo, GRAVITY_DISSIPATION, SCHEMES};
pub use disph::{Disph, DisphSettings};
pub use pa::{PaSettings, PaSolver, PressurePower, Relaxation, ZUpdate};
pub use ssph::Ssph;
pub use volume::{VolumeScheme, VolumeSettings, VolumeSolver};

use crate::cells::CellGrid;
use crate::eos::EquationOfState;
use crate::error::{Error, Result};
use crate::force::{ForcePass, PairLaw};
use crate::geometry::SimBox;
use crate::ghosts::GhostLayer;
use crate::kernel::Kernel;
use crate::particles::Particles;
use crate::smoothing::{self, Reach, SmoothingReport, SmoothingSettings};

/// Which pair law a scheme moves its particles with (`scheme.law`, a setting
/// of disph and pa).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Law {
    /// the notes' law with the symmetrised kernel, (F14), (F11), (F17):
    /// [`VolumeElementLaw`]
    #[default]
    Notes,
    /// the family's law from the Lagrangian (Hopkins 2013, eq. 11): each
    /// kernel at its own h, with the grad-h terms of how h is set. disph's is
    /// the published DISPH, (F46), (F47); pa's, with h from the number
    /// density, (F48)-(F50)
    Lagrangian,
}

impl Law {
    /// The names `scheme.law` takes, in the order of the variants.
    pub const NAMES: &'static [&'static str] = &["notes", "lagrangian"];

    /// This law's name in the parameter file.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The law named `name` (one of [`Self::NAMES`], which the settings table checks).
    pub fn from_name(name: &str) -> Self {
        if name == Self::NAMES[1] {
            Law::Lagrangian
        } else {
            Law::Notes
        }
    }
}

/// The notes' pair law, shared by disph, pa and volume, with the symmetrised
/// kernel W_ij = ½[W(h_i) + W(h_j)] (formulations.md (F17)):
///   m_i dv_i/dt = -Σ_j V_i V_j (p_i + p_j) ∇_i W_ij     formulations.md (F14), notes [13], [22], [38]
///   dU_i/dt     =  Σ_j p_i V_i V_j (v_i - v_j)·∇_i W_ij  formulations.md (F11), notes [9], [20], [37]
pub struct VolumeElementLaw;

impl<const D: usize> PairLaw<D> for VolumeElementLaw {
    #[inline(always)]
    fn pair(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64) {
        let g = 0.5 * (gi + gj);
        let vv = p.volume[i] * p.volume[j];
        (
            (p.pressure[i] + p.pressure[j]) * vv * g,
            p.pressure[i] * vv * g,
        )
    }

    #[inline(always)]
    fn pair_both(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64, f64) {
        // the bits of `pair` from either side: V_j V_i = V_i V_j, g_j + g_i = g_i + g_j
        let g = 0.5 * (gi + gj);
        let vv = p.volume[i] * p.volume[j];
        let (pi, pj) = (p.pressure[i], p.pressure[j]);
        ((pi + pj) * vv * g, pi * vv * g, pj * vv * g)
    }
}

/// The scheme's report on one volume pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct VolumeReport {
    /// iterations of the smoothing-length solve (largest over particles)
    pub h_iterations: u32,
    /// iterations of the scheme's own solver (0 for explicit schemes)
    pub solver_iterations: u32,
    /// the solver's final residual (0 for explicit schemes)
    pub solver_residual: f64,
    /// the sparse products (smoothings at fixed h) the solver took, where it counts them
    pub solver_products: u32,
    /// largest support radius H found
    pub max_support: f64,
}

/// What a scheme can do during the volume pass: read and write the particles,
/// and smooth the current weights (ghosts are refreshed before each smoothing,
/// so a scheme never needs to know where its neighbours come from).
pub struct VolumePass<'a, const D: usize> {
    /// the particles, owned and ghost
    pub parts: &'a mut Particles<D>,
    /// the ghost layer, which refreshes the ghosts' values and gives the [`crate::comm::Comm`]
    pub ghosts: &'a GhostLayer<D>,
    /// the cells of every entry, owned and ghost, for the neighbour search
    pub grid: &'a CellGrid<D>,
    /// the simulation box
    pub sim_box: &'a SimBox<D>,
    /// the smoothing kernel
    pub kernel: &'a Kernel,
    /// the equation of state
    pub eos: &'a dyn EquationOfState,
    /// the smoothing-length solve's settings
    pub settings: &'a SmoothingSettings,
    /// the largest support radius the ghost layer covers
    pub reach: Reach,
    /// the owned particles whose volumes are wanted (all when `None`); only
    /// schemes with local volumes ([`Scheme::local_volumes`]) are given a subset
    pub active: Option<&'a [u32]>,
}

impl<const D: usize> VolumePass<'_, D> {
    /// Refreshes ghosts, then solves h and y for the current weights Z. Every
    /// rank returns the same outcome: the largest support anywhere, or an
    /// error if any rank failed (so that none waits for the others).
    pub fn smooth(&mut self) -> Result<SmoothingReport> {
        self.ghosts.refresh(self.parts);
        let outcome = smoothing::solve(
            self.parts,
            self.grid,
            self.kernel,
            self.settings,
            self.reach,
            self.active,
        );
        let comm = self.ghosts.comm();
        if !comm.is_parallel() {
            return outcome;
        }
        // [failed, too narrow, wanted reach, max support]
        let mut v = [0.0; 4];
        match &outcome {
            Ok(r) => v[3] = r.max_support,
            Err(e) if e.wanted_reach().is_some() => {
                v[1] = 1.0;
                v[2] = e.wanted_reach().unwrap_or(0.0);
            }
            Err(_) => v[0] = 1.0,
        }
        comm.max(&mut v);
        // as within a rank (smoothing::merge), a request for wider ghosts comes
        // first: the rebuilt layer may cure the other failures
        match outcome {
            _ if v[1] > 0.0 => Err(Error::ghosts_too_narrow(v[2])),
            Err(e) if e.wanted_reach().is_none() => Err(e),
            _ if v[0] > 0.0 => Err(Error::solver(
                "the smoothing-length solve failed on another rank (see its message)",
            )),
            Ok(mut r) => {
                r.max_support = v[3];
                Ok(r)
            }
            Err(e) => Err(e),
        }
    }

    /// Sets V = Z / y for every particle of the pass (formulations.md (F3), notes [14]-[16]).
    pub fn volumes_from_weights(&mut self) {
        let p = &mut *self.parts;
        match self.active {
            None => {
                for i in 0..p.n_owned {
                    p.volume[i] = p.weight[i] / p.smoothed[i];
                }
            }
            Some(active) => {
                for &i in active {
                    let i = i as usize;
                    p.volume[i] = p.weight[i] / p.smoothed[i];
                }
            }
        }
    }
}

/// One member of the family.
pub trait Scheme<const D: usize>: Send + Sync {
    /// The run-time name (`scheme.name` in the parameter file).
    fn name(&self) -> &'static str;
    /// The shared force pass with the scheme's pair law:
    /// `pass.run(&VolumeElementLaw)` for the notes' form; returns the pair interactions.
    fn forces(&self, pass: &ForcePass<'_, D>) -> u64;
    /// Whether a particle's volume depends only on its neighbours' current
    /// weights (an explicit y = Σ Z W), so that with individual time steps
    /// only the active particles need new volumes. Implicit schemes solve
    /// every particle each time.
    fn local_volumes(&self) -> bool {
        false
    }
    /// Whether the volume pass solves every h by the smoothing iteration (F9)
    /// from the h it finds, so that the drift may move that first guess with
    /// the velocity divergence. A scheme that sets h itself, from the number
    /// density (F40) or held constant, answers false: the drift leaves its h
    /// alone.
    fn solves_h(&self) -> bool {
        true
    }
    /// Whether the scheme has an evolved variable (`parts.evolved`, with
    /// `evolved_rate`), which the integrator then kicks like U. A scheme that
    /// answers false never has one written: the integrator leaves those
    /// fields alone, and a step's restore point does not copy them.
    fn evolves(&self) -> bool {
        false
    }
    /// Per axis, how far past an owned particle the scheme's passes update
    /// particles (beyond their supports), so that other ranks' particles there
    /// must come with all their neighbours ([`crate::ghosts`]). Zero for
    /// passes that update owned particles only.
    fn ghost_depth(&self) -> [f64; D] {
        [0.0; D]
    }
    /// Computes every owned particle's volume, h and y at the current positions.
    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport>;
    /// After the force pass: the rate of the scheme's evolved variable
    /// (`parts.evolved_rate`). Schemes that evolve nothing leave it at zero.
    fn rates(&self, _parts: &mut Particles<D>, _eos: &dyn EquationOfState) {}
    /// Called after the closing kick of every step: a scheme whose evolved
    /// variable was re-solved this step puts the solved value back here.
    fn end_step(&mut self, _parts: &mut Particles<D>) {}
    /// The scheme's own state between steps, for checkpoints (empty if none).
    fn state(&self) -> Vec<f64> {
        Vec::new()
    }
    /// Restores what [`Scheme::state`] returned.
    fn set_state(&mut self, _state: &[f64]) {}
}

/// The run-time scheme choice with its own settings.
#[derive(Clone, Debug, PartialEq)]
pub enum SchemeChoice {
    /// standard SPH, Z = m (`ssph`)
    Ssph,
    /// energy-weighted DISPH, Z = U (`disph`)
    Disph(DisphSettings),
    /// pressure-power SPH, y = p^α (`pa`, formulations.md §3)
    PressurePower(PaSettings),
    /// the volume scheme, Σ_j V_j W_ij = 1 (`volume`, formulations.md §4)
    Volume(VolumeSettings),
}

impl SchemeChoice {
    /// The scheme of this name with default settings.
    pub fn from_name(name: &str) -> std::result::Result<Self, String> {
        match name {
            "ssph" => Ok(SchemeChoice::Ssph),
            "disph" => Ok(SchemeChoice::Disph(DisphSettings::default())),
            "pa" => Ok(SchemeChoice::PressurePower(PaSettings::default())),
            "volume" => Ok(SchemeChoice::Volume(VolumeSettings::default())),
            other => {
                let known: Vec<&str> = SCHEMES.iter().map(|s| s.name).collect();
                Err(format!(
                    "unknown scheme '{other}' (known: {})",
                    known.join(", ")
                ))
            }
        }
    }

    /// Checks the scheme's own settings.
    pub fn validate(&self) -> Result<()> {
        match self {
            SchemeChoice::PressurePower(s) => s.validate(),
            SchemeChoice::Volume(s) => s.validate(),
            _ => Ok(()),
        }
    }

    /// Builds the scheme object.
    pub fn build<const D: usize>(&self) -> Box<dyn Scheme<D>> {
        match self {
            SchemeChoice::Ssph => Box::new(Ssph),
            SchemeChoice::Disph(s) => Box::new(Disph { settings: *s }),
            SchemeChoice::PressurePower(s) => Box::new(PressurePower::new(s.clone())),
            SchemeChoice::Volume(s) => Box::new(VolumeScheme::new(s.clone())),
        }
    }
}
