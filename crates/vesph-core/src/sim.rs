//! The simulation: state, the pipeline of passes, and the kick-drift-kick
//! leapfrog with a global adaptive step (Δt = C h / v_sig, `global.rs`), or
//! with individual steps in power-of-two bins (`individual.rs`).
//!
//! The integrator knows nothing of the scheme: it asks the scheme for
//! volumes, and the shared force pass for accelerations and heating. The
//! pipeline after a drift is two steps: neighbours and volumes
//! (`neighbours_and_volumes`, which rebuilds the ghosts when
//! the supports outgrow them), then forces (`forces`).
//! Initial conditions and their checks are in `initial.rs`.

mod config;
pub use config::scheme_own;
mod global;
mod individual;
mod initial;

pub use initial::InitialState;

use individual::LimiterScratch;

use std::sync::Arc;
use std::time::Instant;

use crate::cells::{self, CellFrame, CellGrid, PairSchedule};
use crate::comm::{order_free_sums, Comm, Serial};
use crate::conduction::Conduction;
use crate::domain::Domain;
use crate::eos::{EosChoice, EquationOfState};
use crate::error::{Error, ErrorKind, Result};
use crate::force;
use crate::geometry::{SimBox, Vector};
use crate::ghosts::GhostLayer;
use crate::gravity::{ExternalKind, ExternalPotential, GravitySettings, Opening, Tree};
use crate::kernel::{Kernel, KernelKind};
use crate::particles::{Column, Dormant, Particles};
use crate::scheme::{Scheme, SchemeChoice, VolumePass, VolumeReport};
use crate::settings::Settings;
use crate::sfc;
use crate::smoothing::{Reach, SmoothingSettings};
use crate::viscosity::Viscosity;

/// How many times one step may rebuild its ghost layer (wider or deeper)
/// before the growing supports are reported as a failure.
const MAX_GHOST_REBUILDS: usize = 12;

/// U + ΔU, or U exp(ΔU / U) where the linear step would take U below half
/// its value. Strong cooling is p dV work, proportional to U (dU/dt =
/// -(γ-1) U ∇·v for an ideal gas), whose exact solution is that exponential:
/// it stays positive where an explicit kick would go through zero. Normal
/// steps (ΔU > -U/2) are the plain kick, so conservation is untouched there;
/// the kicks that take this form are counted (`PassTimings::energy_limited`).
/// Returns (new U, whether the exponential form was used).
#[inline]
pub fn advance_energy(u: f64, du: f64) -> (f64, bool) {
    if du < -0.5 * u && u > 0.0 {
        (u * (du / u).exp(), true)
    } else {
        (u + du, false)
    }
}

/// Hands the pages of freed memory back to the system. Building the
/// particles (and re-sorting them, or reading a checkpoint, or the caller's
/// own arrays of the initial conditions) frees arrays of 8-24 MB per 10^6
/// particles; glibc's malloc keeps such blocks in its heap once its adaptive
/// threshold has risen past them, and a run's peak then counts them: 147 B
/// per particle of disph's 702 at 10^6 (docs/performance.md). `malloc_trim`
/// gives back the free pages without changing how memory is allocated. It
/// runs before every step, after any re-sort and before the restore point is
/// taken, so ahead of every peak (a step allocates nothing, so there is
/// little to give back and nothing to fault in again). Other C libraries:
/// nothing to do here.
fn return_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> std::ffi::c_int;
        }
        // SAFETY: glibc's malloc_trim only releases free pages of its own heap
        unsafe {
            malloc_trim(0);
        }
    }
}

/// The closing half kick of particle i (with its new forces): velocity,
/// energy and, where the scheme has one (`evolved_half` is `Some`), its
/// variable from their half-step values. Returns whether the energy took the
/// exponential form of [`advance_energy`].
#[inline]
fn close_kick<const D: usize>(
    p: &mut Particles<D>,
    i: usize,
    half: f64,
    velocity_half: &Vector<D>,
    thermal_energy_half: f64,
    evolved_half: Option<f64>,
) -> bool {
    for k in 0..D {
        p.velocity[i][k] = velocity_half[k] + half * p.acceleration[i][k];
    }
    let (u, limited) = advance_energy(thermal_energy_half, half * p.heating[i]);
    p.thermal_energy[i] = u;
    if let Some(zh) = evolved_half {
        p.evolved[i] = zh + half * p.evolved_rate[i];
    }
    limited
}

/// Run settings of the engine (the parameter file's physics and time keys).
#[derive(Clone, Debug)]
pub struct Config {
    /// the member of the family and its own settings
    pub scheme: SchemeChoice,
    /// the smoothing kernel
    pub kernel: KernelKind,
    /// adiabatic index γ
    pub gamma: f64,
    /// the equation of state
    pub eos: EosChoice,
    /// the smoothing-length solve: eta, tolerance, iterations
    pub smoothing: SmoothingSettings,
    /// artificial viscosity (Monaghan 1997) and the Balsara switch
    pub viscosity: Viscosity,
    /// artificial conduction of u (Price 2008)
    pub conduction: Conduction,
    /// the hydrodynamic forces and heating (off: gravity only, collisionless)
    pub hydro_forces: bool,
    /// self-gravity
    pub gravity: GravitySettings,
    /// an external potential
    pub external: ExternalPotential,
    /// Courant factor C in Δt = C h / v_sig
    pub cfl: f64,
    /// a fixed global step instead of the CFL condition (tests, convergence studies)
    pub fixed_dt: Option<f64>,
    /// largest step allowed
    pub dt_max: f64,
    /// rayon threads (0 = all cores)
    pub threads: usize,
    /// re-sort particles along the space-filling curve every this many steps
    pub resort_every: u64,
    /// individual time steps in power-of-two bins instead of one global step
    pub individual_steps: bool,
    /// the Saitoh & Makino (2009) limiter on individual steps
    pub limiter: bool,
}

impl Default for Config {
    /// The defaults of the settings table (`sim/config.rs`).
    fn default() -> Self {
        Config {
            scheme: SchemeChoice::Disph(crate::scheme::DisphSettings::default()),
            kernel: KernelKind::CubicSpline,
            gamma: f64::NAN,
            eos: EosChoice::Ideal,
            smoothing: SmoothingSettings {
                eta: f64::NAN,
                tolerance: f64::NAN,
                max_iterations: 0,
                fixed_h: false,
            },
            viscosity: Viscosity {
                alpha: f64::NAN,
                beta: f64::NAN,
                balsara: false,
                time_dependent: false,
                alpha_min: f64::NAN,
                decay_length: f64::NAN,
            },
            conduction: Conduction {
                alpha: f64::NAN,
                pressure_jump_power: f64::NAN,
                velocity_signal: false,
            },
            hydro_forces: true,
            gravity: GravitySettings {
                enabled: false,
                g: f64::NAN,
                softening: f64::NAN,
                opening_angle: f64::NAN,
                force_accuracy: f64::NAN,
                eta: f64::NAN,
                method: crate::gravity::Method::Fmm,
            },
            external: ExternalPotential {
                kind: ExternalKind::None,
                mass: f64::NAN,
                scale: f64::NAN,
                centre: [f64::NAN; 3],
            },
            cfl: f64::NAN,
            fixed_dt: None,
            dt_max: f64::NAN,
            threads: 0,
            resort_every: 0,
            individual_steps: false,
            limiter: false,
        }
        .with_defaults()
    }
}

/// Conserved totals over the owned particles.
#[derive(Clone, Copy, Debug)]
pub struct Totals<const D: usize> {
    /// Σ m
    pub mass: f64,
    /// Σ m v
    pub momentum: [f64; D],
    /// Σ ½ m v²
    pub kinetic: f64,
    /// Σ U, the thermal energy
    pub internal: f64,
    /// the gravitational potential energy, ½ Σ m φ_self + Σ m φ_ext (0 without gravity)
    pub potential: f64,
}

impl<const D: usize> Totals<D> {
    /// The total energy: kinetic, thermal and potential.
    pub fn energy(&self) -> f64 {
        self.kinetic + self.internal + self.potential
    }
}

/// Wall-clock seconds spent in each pass since the last reset.
#[derive(Clone, Copy, Debug, Default)]
pub struct PassTimings {
    /// ghosts and cell lists
    pub neighbours: f64,
    /// smoothing lengths and volumes (with the scheme's solver)
    pub volumes: f64,
    /// forces and heating (with the equation of state)
    pub forces: f64,
    /// kicks, drift and the time step
    pub integration: f64,
    /// scheme solver iterations (sweeps) summed over the steps
    pub solver_iterations: u64,
    /// neighbour pairs visited by the force pass (owned particle, neighbour)
    pub interactions: u64,
    /// particles whose forces were computed, summed over the force passes
    pub particle_updates: u64,
    /// force passes (one per step with a global step, one per occupied
    /// time-bin boundary with individual steps)
    pub substeps: u64,
    /// steps cut short by the limiter's wake-up
    pub wakeups: u64,
    /// closing kicks that took the exponential form of [`advance_energy`]
    pub energy_limited: u64,
    /// steps (cycles, with individual steps) taken
    pub steps: u64,
}

/// One line of the per-step log.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord<const D: usize> {
    /// the step just completed
    pub step: u64,
    /// the time after it
    pub time: f64,
    /// its length
    pub dt: f64,
    /// what its volume pass reported (iterations, residual)
    pub volume: VolumeReport,
    /// the conserved totals after it
    pub totals: Totals<D>,
}

/// A running simulation in `D` dimensions.
pub struct Simulation<const D: usize> {
    /// the particles, owned and ghost
    pub parts: Particles<D>,
    /// the box and which axes are periodic
    pub sim_box: SimBox<D>,
    /// the kernel, for this dimension
    pub kernel: Kernel,
    /// the run's settings
    pub config: Config,
    eos: Box<dyn EquationOfState>,
    scheme: Box<dyn Scheme<D>>,
    ghosts: GhostLayer<D>,
    grid: CellGrid<D>,
    /// the force pass's cell tasks in colour order, on `grid`
    schedule: PairSchedule,
    /// 1/H of every entry, for the force pass
    inv_support: Vec<f64>,
    /// the owned particles the next force pass computes (all with a global step)
    active: Vec<u32>,
    is_active: Vec<bool>,
    all_active: bool,
    /// the limiter's work arrays (individual steps only)
    limiter_scratch: LimiterScratch,
    /// the self-gravity tree, rebuilt at every force pass
    tree: Tree<D>,
    pool: rayon::ThreadPool,
    /// the other ranks (one process: [`Serial`]) and this rank's stretch of the curve
    comm: Arc<dyn Comm>,
    domain: Domain,
    /// the simulated time
    pub time: f64,
    /// completed steps (cycles, with individual steps)
    pub steps: u64,
    dt_next: f64,
    /// what the last volume pass reported
    pub last_volume_report: VolumeReport,
    /// per-step records since the log was last drained
    pub step_log: Vec<StepRecord<D>>,
    /// time and work per pass since the last reset
    pub timings: PassTimings,
    /// the state before the step in progress, put back if the step fails
    restore_point: RestorePoint<D>,
    /// the time at which the pass in progress evaluates the forces (the end
    /// of the active particles' steps), for the viscosity switch
    derivative_time: f64,
}

/// What a step changes, saved before it starts so that a failed step changes
/// nothing. The owned particles' live fields that a step may change
/// ([`crate::particles::FieldInfo::restored`]; see [`Simulation::dormant_fields`]
/// for those the settings never use) are copied into storage kept between
/// steps; ghosts are not, since every pass builds its own.
#[derive(Default)]
struct RestorePoint<const D: usize> {
    parts: Particles<D>,
    time: f64,
    steps: u64,
    dt_next: f64,
    last_volume_report: VolumeReport,
    scheme_state: Vec<f64>,
    active: Vec<u32>,
    is_active: Vec<bool>,
    all_active: bool,
}

/// Of a whole (every-rank) set of owned particles, with no ghosts: keeps this
/// rank's stretch of the curve (all of it on one process), ordered along the
/// curve; returns the decomposition.
fn take_own_share<const D: usize>(
    parts: &mut Particles<D>,
    sim_box: &SimBox<D>,
    comm: &dyn Comm,
) -> Domain {
    let mut domain = Domain::default();
    if comm.is_parallel() {
        let (d, keep) = Domain::initial(&parts.position, sim_box, comm);
        parts.retain_owned(&keep);
        domain = d;
    }
    let order = sfc::morton_order(&parts.position, sim_box);
    parts.permute(&order);
    domain
}

/// Refuses self-gravity and external potentials where they cannot run: in
/// fewer than 3 dimensions (a plane or a line of point masses with 3-D
/// gravity is not a problem anyone means), and with a periodic axis (that
/// needs Ewald summation or a particle mesh).
fn check_gravity<const D: usize>(config: &Config, sim_box: &SimBox<D>) -> Result<()> {
    if !config.has_gravity() {
        return Ok(());
    }
    let gravity = config.gravity.enabled;
    let what = if gravity {
        "self-gravity"
    } else {
        "an external potential"
    };
    if D != 3 {
        return Err(Error::invalid(format!(
            "{what} runs in 3-D only, not {D}-D"
        )));
    }
    if gravity {
        if let Some(k) = (0..D).find(|&k| sim_box.periodic[k]) {
            return Err(Error::invalid(format!(
                "self-gravity needs a box with no periodic axis, but axis {k} is periodic \
                 (periodic gravity, Ewald or a particle mesh, is not implemented)"
            )));
        }
    }
    Ok(())
}

impl<const D: usize> Simulation<D> {
    /// Validates the initial conditions, orders them along the space-filling
    /// curve and computes the first volumes and forces.
    pub fn new(ic: InitialState<D>, config: Config) -> Result<Self> {
        Self::with_comm(ic, config, Arc::new(Serial))
    }

    /// As [`Self::new`], on the ranks of `comm`: every rank passes the same
    /// (whole) initial conditions and keeps its own stretch of the curve.
    pub fn with_comm(ic: InitialState<D>, mut config: Config, comm: Arc<dyn Comm>) -> Result<Self> {
        config.validate()?;
        if config.smoothing.eta == 0.0 {
            // `hydro.eta: 0` is the kernel's own
            config.smoothing.eta = config.kernel.default_eta();
        }
        ic.validate()?;
        let b = ic.sim_box;
        check_gravity::<D>(&config, &b)?;
        let mut parts = ic.into_particles(config.smoothing.eta);
        let domain = take_own_share(&mut parts, &b, comm.as_ref());
        let n = parts.n_owned;

        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .build()
            .map_err(|e| Error::invalid(format!("cannot start {} threads: {e}", config.threads)))?;
        let mut sim = Simulation {
            parts,
            sim_box: b,
            kernel: Kernel::new(config.kernel, D),
            eos: config.eos.build(config.gamma),
            scheme: config.scheme.build::<D>(),
            config,
            ghosts: GhostLayer::with_comm(comm.clone()),
            grid: CellGrid::default(),
            schedule: PairSchedule::default(),
            inv_support: Vec::with_capacity(n),
            active: Vec::with_capacity(n),
            is_active: Vec::with_capacity(n),
            all_active: false,
            // the limiter's scratch is only allocated when individual steps use it
            limiter_scratch: LimiterScratch::default(),
            tree: Tree::default(),
            pool,
            comm,
            domain,
            time: 0.0,
            steps: 0,
            dt_next: 0.0,
            last_volume_report: VolumeReport::default(),
            step_log: Vec::new(),
            timings: PassTimings::default(),
            restore_point: RestorePoint::default(),
            derivative_time: 0.0,
        };
        // α, or α_max with the time-dependent switch: a particle has no history
        // yet to tell a shock from a smooth flow
        let alpha = sim.config.viscosity.alpha;
        sim.parts.viscosity_alpha[..n].fill(alpha);
        sim.settle_fields();
        sim.activate_all();
        sim.compute_derivatives(false)
            .map_err(|e| e.context("initial conditions"))?;
        sim.dt_next = if sim.config.individual_steps {
            sim.plan_steps()
        } else {
            sim.courant_step()
        };
        Ok(sim)
    }

    /// The clock and the scheme's own state: with the owned particle arrays,
    /// everything a checkpoint needs to continue bit for bit.
    pub fn clock_and_scheme_state(&self) -> (f64, u64, f64, Vec<f64>) {
        (self.time, self.steps, self.dt_next, self.scheme.state())
    }

    /// Restores a checkpoint: the owned particles from its columns by name
    /// (every field checkpoints hold, each as long as `position`; see
    /// [`Particles::from_columns`]), its clock and the scheme's own state. A
    /// checkpoint that cannot be used is refused, naming what is wrong, and
    /// leaves the simulation as it was.
    pub fn restore_checkpoint(
        &mut self,
        columns: Vec<(&str, Column<D>)>,
        time: f64,
        steps: u64,
        dt_next: f64,
        state: &[f64],
    ) -> Result<()> {
        let parts = Particles::from_columns(columns)?;
        if !(time.is_finite() && dt_next.is_finite() && dt_next > 0.0) {
            return Err(Error::invalid(format!(
                "checkpoint clock is not usable: time {time}, next dt {dt_next}"
            )));
        }
        self.parts = parts;
        self.settle_fields();
        self.time = time;
        self.steps = steps;
        self.dt_next = dt_next;
        self.scheme.set_state(state);
        self.limiter_scratch.forget_entries();
        self.all_active = false;
        Ok(())
    }

    /// After the owned arrays were replaced by a whole (every-rank) set, as a
    /// checkpoint read on every rank is: keeps this rank's stretch of the curve.
    pub fn keep_own_share(&mut self) {
        if !self.comm.is_parallel() {
            return;
        }
        self.parts.truncate_ghosts();
        self.domain = take_own_share(&mut self.parts, &self.sim_box, self.comm.as_ref());
        self.all_active = false;
    }

    /// The scheme's run-time name.
    pub fn scheme_name(&self) -> &'static str {
        self.scheme.name()
    }

    /// Number of owned particles.
    pub fn len(&self) -> usize {
        self.parts.n_owned
    }

    /// Whether no particle is owned here.
    pub fn is_empty(&self) -> bool {
        self.parts.n_owned == 0
    }

    /// The step the next call to [`Self::step`] would take without a limit.
    pub fn next_dt(&self) -> f64 {
        self.dt_next
    }

    /// Largest support radius over owned particles.
    fn max_support(&self) -> f64 {
        let g = self.kernel.support_ratio();
        let local = self.parts.h[..self.parts.n_owned]
            .iter()
            .fold(0.0f64, |a, &h| a.max(g * h));
        self.comm.max_f64(local)
    }

    /// The cells every rank lays over its entries: anchored at the box's lower
    /// corner and sized from the owned particles of all ranks (their bounds
    /// and count), so that a serial run and any decomposition bin each
    /// particle into the same cell.
    fn cell_frame(&self, min_cell: f64) -> CellFrame<D> {
        let (lo, hi) = cells::bounds(&self.parts.position[..self.parts.n_owned]);
        // [-lo, hi] in one maximum over the ranks
        let mut v = [0.0; 6];
        for k in 0..D {
            v[k] = -lo[k];
            v[3 + k] = hi[k];
        }
        self.comm.max(&mut v[..]);
        let (mut lo, mut hi) = ([0.0; D], [0.0; D]);
        for k in 0..D {
            lo[k] = -v[k];
            hi[k] = v[3 + k];
        }
        CellFrame::covering(self.sim_box.lo, &lo, &hi, self.global_len(), min_cell)
    }

    /// An error on any rank becomes an error on every rank (so that none
    /// waits in a collective for one that has stopped).
    fn collective<T>(&self, r: Result<T>) -> Result<T> {
        if !self.comm.is_parallel() {
            return r;
        }
        match (self.comm.any(r.is_err()), r) {
            (true, Ok(_)) => Err(Error::nonphysical(
                "another MPI rank stopped with an error (see its message)",
            )),
            (_, r) => r,
        }
    }

    /// Number of particles over all ranks.
    pub fn global_len(&self) -> usize {
        self.comm.sum_f64(self.parts.n_owned as f64) as usize
    }

    /// The ranks this simulation runs on.
    pub fn comm(&self) -> &dyn Comm {
        self.comm.as_ref()
    }

    /// Marks every owned particle active (the global step, and synchronisation points).
    fn activate_all(&mut self) {
        let n = self.parts.n_owned;
        if self.all_active && self.active.len() == n {
            return;
        }
        self.active.clear();
        self.active.extend(0..n as u32);
        self.is_active.clear();
        self.is_active.resize(n, true);
        self.all_active = true;
    }

    /// The pipeline after a drift: neighbours and volumes, then the EOS and
    /// the forces of the active particles. With `subset`, schemes with local
    /// volumes solve only the active particles' volumes; the others keep
    /// their drifted ones.
    fn compute_derivatives(&mut self, subset: bool) -> Result<()> {
        self.neighbours_and_volumes(subset)?;
        self.forces()
    }

    /// Where a failure happened, for its message: the step, the pass and the scheme.
    fn where_(&self, pass: &str) -> String {
        format!(
            "step {}, {pass} pass, scheme {}",
            self.steps,
            self.scheme.name()
        )
    }

    /// Ghosts, cells, and the scheme's volumes (h, y and V). When a support
    /// outgrows the ghosts, or the scheme asks for deeper copies, the ghosts
    /// are rebuilt and the volumes solved again, up to [`MAX_GHOST_REBUILDS`]
    /// times. With `subset`, see [`Self::compute_derivatives`].
    fn neighbours_and_volumes(&mut self, subset: bool) -> Result<()> {
        let periodic = self.sim_box.periodic.iter().any(|&p| p);
        let mut margin = 1.1 * self.max_support();
        let mut attempts = 0;
        let report = loop {
            // neighbours: ghosts then cells (periodic images are ghosts)
            let clock = Instant::now();
            let depth = self.scheme.ghost_depth();
            self.ghosts
                .build(&mut self.parts, &self.sim_box, margin, depth);
            // cells of half a support: a query visits ~2.3x fewer candidates than with whole supports
            let frame = self.cell_frame(0.5 * margin / 1.1);
            let (grid, parts) = (&mut self.grid, &self.parts);
            self.pool
                .install(|| grid.build(&parts.position, &parts.id, frame));
            self.timings.neighbours += clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let mut pass = VolumePass {
                parts: &mut self.parts,
                ghosts: &self.ghosts,
                grid: &self.grid,
                sim_box: &self.sim_box,
                kernel: &self.kernel,
                eos: self.eos.as_ref(),
                settings: &self.config.smoothing,
                reach: Reach(if periodic || self.comm.size() > 1 {
                    margin
                } else {
                    f64::INFINITY
                }),
                active: if subset && self.scheme.local_volumes() {
                    Some(&self.active)
                } else {
                    None
                },
            };
            let scheme = &mut self.scheme;
            attempts += 1;
            let outcome = self.pool.install(|| scheme.volumes(&mut pass));
            self.timings.volumes += clock.elapsed().as_secs_f64();
            match outcome {
                Ok(report) => break report,
                Err(e) => match (e.kind, attempts < MAX_GHOST_REBUILDS) {
                    // a support outgrew the ghosts: widen them and solve again
                    (ErrorKind::GhostsTooNarrow { wanted }, true) => {
                        margin = (1.3 * wanted).clamp(1.5 * margin, 4.0 * margin);
                    }
                    // the scheme now asks for deeper copies: build them and solve again
                    (ErrorKind::GhostsTooShallow, true) => {}
                    (ErrorKind::GhostsTooNarrow { wanted }, false) => {
                        return Err(Error::solver(format!(
                            "smoothing lengths kept growing: a support radius of {wanted:.3e} after \
                             {MAX_GHOST_REBUILDS} widenings of the neighbour search (the particles \
                             are too sparse for hydro.eta, or the state is blowing up)"
                        ))
                        .context(self.where_("volume")))
                    }
                    (ErrorKind::GhostsTooShallow, false) => {
                        return Err(Error::solver(format!(
                            "the volume scheme's sweep cells kept reaching past the other ranks' \
                             copies after {MAX_GHOST_REBUILDS} deeper rebuilds of the ghost layer \
                             (the supports are growing fast, or the state is blowing up)"
                        ))
                        .context(self.where_("volume")))
                    }
                    _ => return Err(e.context(self.where_("volume"))),
                },
            }
        };
        self.last_volume_report = report;
        self.timings.solver_iterations += report.solver_iterations as u64;
        Ok(())
    }

    /// After the volumes: density, pressure and sound speed from the EOS,
    /// then the shared force pass for the active particles (accelerations,
    /// heating, signal velocities) and the scheme's rates.
    fn forces(&mut self) -> Result<()> {
        let clock = Instant::now();
        let thermo = self.update_thermodynamics();
        self.collective(thermo)
            .map_err(|e| e.context(self.where_("equation-of-state")))?;
        self.update_viscosity_switch();
        self.ghosts.refresh(&mut self.parts);
        let gamma_k = self.kernel.support_ratio();
        self.inv_support.clear();
        self.inv_support
            .extend(self.parts.h.iter().map(|h| 1.0 / (gamma_k * h)));
        self.grid.set_supports(&self.inv_support);
        // a run setting, not this rank's active count: every rank and every
        // decomposition takes the same path (the gather with individual steps)
        let subset = self.config.individual_steps;
        if !subset {
            // pairs reach as far as the largest support over every rank's particles
            let reach = (self.max_support() / self.grid.cell_size() * (1.0 + 1e-9)).ceil();
            self.schedule.build(&self.grid, reach as usize);
        }
        self.walk_gravity();
        let keep = subset
            && individual::keeps_neighbour_lists(
                self.config.limiter,
                self.active.len(),
                self.parts.n_owned,
            );
        let lists = &mut self.limiter_scratch.lists;
        if keep {
            lists.lay_out(self.active.len());
        } else {
            lists.forget();
        }
        let out = force::Outputs::of(&mut self.parts);
        let pass = force::ForcePass {
            parts: &self.parts,
            grid: &self.grid,
            kernel: &self.kernel,
            viscosity: &self.config.viscosity,
            conduction: &self.config.conduction,
            inv_support: &self.inv_support,
            density_scale: crate::viscosity::density_scale(self.config.smoothing.eta, gamma_k, D),
            active: &self.active,
            is_active: &self.is_active,
            schedule: &self.schedule,
            subset,
            lists: keep.then_some(&self.limiter_scratch.lists),
            out: &out,
        };
        let scheme = &self.scheme;
        let interactions = if self.config.hydro_forces {
            self.pool.install(|| scheme.forces(&pass))
        } else {
            for &i in &self.active {
                let i = i as usize;
                let p = &mut self.parts;
                p.acceleration[i] = [0.0; D];
                (p.heating[i], p.dissipative_heating[i], p.div_v_volume[i]) = (0.0, 0.0, 0.0);
                p.signal_velocity[i] = 0.0;
            }
            0
        };
        self.add_gravity();
        let pa = &self.parts;
        let bad = self.active.iter().find(|&&i| {
            let i = i as usize;
            !(pa.acceleration[i].iter().all(|a| a.is_finite()) && pa.heating[i].is_finite())
        });
        let bad = match bad {
            Some(&i) => Err(Error::nonphysical(format!(
                "acceleration or heating of particle {} is not finite",
                self.parts.id[i as usize]
            ))),
            None => Ok(()),
        };
        self.collective(bad)
            .map_err(|e| e.context(self.where_("force")))?;
        self.scheme.rates(&mut self.parts, self.eos.as_ref());
        self.timings.interactions += interactions;
        self.timings.particle_updates += self.active.len() as u64;
        self.timings.substeps += 1;
        self.timings.forces += clock.elapsed().as_secs_f64();
        Ok(())
    }

    /// Self-gravity for the active particles, before the hydrodynamic pass
    /// overwrites their accelerations: the tree over every owned particle,
    /// with the other ranks' essential trees (`Tree::share`), walked with
    /// the relative criterion against each particle's last acceleration
    /// (`crate::gravity::Opening`). [`Self::add_gravity`] adds the result
    /// after the hydrodynamic pass.
    fn walk_gravity(&mut self) {
        let gravity = self.config.gravity;
        if !gravity.enabled {
            return;
        }
        let n = self.parts.n_owned;
        let p = &self.parts;
        let opening = if gravity.force_accuracy > 0.0 {
            Opening::Relative {
                alpha: gravity.force_accuracy,
                previous: &p.acceleration[..n],
                theta: gravity.opening_angle,
            }
        } else {
            Opening::Geometric(gravity.opening_angle)
        };
        let (tree, wanted) = (
            &mut self.tree,
            (!self.all_active).then_some(&self.is_active[..]),
        );
        let (g, softening) = (gravity.g, gravity.softening);
        tree.method = gravity.method;
        self.pool
            .install(|| tree.build(&p.position[..n], &p.mass[..n]));
        // MPI is called from this thread only (the tree's own work runs on the pool)
        tree.share(
            self.comm.as_ref(),
            &self.pool,
            g,
            softening,
            opening,
            wanted,
        );
        self.pool
            .install(|| tree.walk(g, softening, opening, wanted));
    }

    /// Adds self-gravity (from [`Self::walk_gravity`]) and the external
    /// potential to the active particles' accelerations, and sets their potentials.
    fn add_gravity(&mut self) {
        let (gravity, external) = (self.config.gravity, self.config.external);
        let p = &mut self.parts;
        if gravity.enabled {
            let wanted = (!self.all_active).then_some(&self.is_active[..]);
            self.tree.for_each_result(wanted, |i, a, phi| {
                for k in 0..D {
                    p.acceleration[i][k] += a[k];
                }
                p.potential[i] = phi;
            });
        }
        if external.is_on() {
            for &i in &self.active {
                let i = i as usize;
                let (a, phi) = external.at(&p.position[i], gravity.g);
                for k in 0..D {
                    p.acceleration[i][k] += a[k];
                }
                p.potential[i] = if gravity.enabled {
                    p.potential[i] + phi
                } else {
                    phi
                };
            }
        }
    }

    /// Density, pressure, sound speed and the Balsara switch from the volumes.
    fn update_thermodynamics(&mut self) -> Result<()> {
        let p = &mut self.parts;
        for i in 0..p.n_owned {
            let v = p.volume[i];
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::nonphysical(format!(
                    "volume of particle {} is {v}",
                    p.id[i]
                )));
            }
            let rho = p.mass[i] / v;
            let u = p.thermal_energy[i] / p.mass[i];
            p.density[i] = rho;
            p.pressure[i] = self.eos.pressure(rho, u);
            p.sound_speed[i] = self.eos.sound_speed(rho, u);
            p.balsara[i] = self.config.viscosity.balsara_factor(
                p.balsara_div_v[i],
                p.curl_v[i],
                p.sound_speed[i],
                p.h[i],
            );
        }
        Ok(())
    }

    /// Each active particle's viscosity strength α_i at the force evaluation
    /// (`crate::viscosity::Viscosity::evolve_alpha`), from the change of its
    /// (∇·v)_i since the switch last saw it. Without the switch every α_i
    /// keeps the constant it was given at the start.
    fn update_viscosity_switch(&mut self) {
        let visc = &self.config.viscosity;
        if !visc.time_dependent {
            return;
        }
        let p = &mut self.parts;
        let gamma_k = self.kernel.support_ratio();
        let now = self.derivative_time;
        for &i in &self.active {
            let i = i as usize;
            // the particle's own signal speed, c̄ - min(0, w) in Cullen & Dehnen's
            // form: half the force pass's c_i + c_j - β w (its last value)
            let vsig = (0.5 * p.signal_velocity[i]).max(p.sound_speed[i]);
            p.viscosity_alpha[i] = visc.evolve_alpha(
                p.viscosity_alpha[i],
                p.balsara_div_v[i],
                p.switch_div_v[i],
                now - p.switch_time[i],
                gamma_k * p.h[i],
                vsig,
            );
            p.switch_div_v[i] = p.balsara_div_v[i];
            p.switch_time[i] = now;
        }
    }

    /// Owned particle i's own step: C h_i / v_sig,i, and ½ U_i / |dU_i/dt|,
    /// so that no half kick changes U by more than a quarter. Leapfrog is
    /// second order only while U changes by a small fraction per step: a cold
    /// particle beside a blast, heated a thousandfold within one Courant
    /// step, otherwise costs the run 1e-3 of its energy in its first steps
    /// (Sedov 3-D, 32³; measured in docs/schemes/pa.md).
    #[inline]
    fn particle_step(&self, i: usize) -> f64 {
        let p = &self.parts;
        let mut dt = self.config.cfl * p.h[i] / p.signal_velocity[i];
        let rate = p.heating[i].abs();
        if rate > 0.0 {
            dt = dt.min(0.5 * p.thermal_energy[i] / rate);
        }
        let gravity = &self.config.gravity;
        if self.config.has_gravity() {
            // Δt ≤ (2 η ε / |a|)^(1/2) (Springel 2005, eq. 34)
            let a = crate::geometry::dot(&p.acceleration[i], &p.acceleration[i]).sqrt();
            if a > 0.0 {
                dt = dt.min((2.0 * gravity.eta * gravity.softening / a).sqrt());
            }
        }
        dt.min(self.config.dt_max)
    }

    /// Re-sorts the owned particles along the space-filling curve every
    /// `resort_every` steps (at synchronisation points only).
    fn maybe_resort(&mut self) {
        if self.config.resort_every > 0
            && self.steps > 0
            && self.steps.is_multiple_of(self.config.resort_every)
        {
            self.parts.truncate_ghosts();
            if self.comm.is_parallel() {
                // particles that left this rank's stretch of the curve move on
                self.domain
                    .migrate(&mut self.parts, &self.sim_box, self.comm.as_ref());
                self.all_active = false;
                self.activate_all();
            }
            let order =
                sfc::morton_order(&self.parts.position[..self.parts.n_owned], &self.sim_box);
            self.parts.permute(&order);
        }
    }

    /// Takes one kick-drift-kick step of min(next Δt, `dt_limit`); returns the
    /// step taken. With individual steps this is one cycle: from one
    /// synchronisation point to the next, through every time bin.
    ///
    /// A step that fails changes nothing: the particles, the clock and the
    /// scheme's state are put back as they were before it (every rank fails
    /// the same step, since every pass agrees on its outcome), so the state
    /// can still be read, written to a checkpoint, or stepped again with
    /// other settings.
    pub fn step(&mut self, dt_limit: f64) -> Result<f64> {
        // a step that cannot start changes nothing
        if !(dt_limit > 0.0) {
            return Err(Error::invalid(format!(
                "the step limit must be > 0, got {dt_limit}"
            )));
        }
        let dt = self.dt_next.min(dt_limit);
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::nonphysical(format!(
                "time step is {dt} at step {}",
                self.steps
            )));
        }
        self.settle_fields();
        self.maybe_resort();
        return_free_memory();
        self.save_restore_point();
        let outcome = if self.config.individual_steps {
            self.cycle(dt)
        } else {
            self.global_step(dt)
        };
        outcome.inspect_err(|_| self.restore())
    }

    /// The owned fields that no pass reads or writes with the current
    /// settings, held empty ([`Particles::set_dormant`]): the potential
    /// without gravity or an external potential, the viscosity switch's
    /// memory without the switch, the planned steps, their ticks and the
    /// half-step values with a global step, and the evolved variable of a
    /// scheme that has none.
    fn dormant_fields(&self) -> Dormant {
        let no_potential = !self.config.gravity.enabled && !self.config.external.is_on();
        let no_switch = !self.config.viscosity.time_dependent;
        let global = !self.config.individual_steps;
        let no_evolved = !self.scheme.evolves();
        // a global step takes its half-step values from the restore point
        // (`global_step`), so only individual steps keep them
        Dormant {
            velocity_half: global,
            thermal_energy_half: global,
            potential: no_potential,
            switch_div_v: no_switch,
            switch_time: no_switch,
            step_length: global,
            step_begin: global,
            step_end: global,
            evolved: no_evolved,
            evolved_half: no_evolved || global,
            evolved_rate: no_evolved,
            ..Dormant::default()
        }
    }

    /// Makes the fields the settings do not use dormant, and wakes those
    /// they use: at the start, after a checkpoint is read, and before every
    /// step (`config` is public, and may have changed).
    fn settle_fields(&mut self) {
        let dormant = self.dormant_fields();
        self.parts.set_dormant(dormant);
    }

    /// Saves what a step changes (see [`RestorePoint`]).
    fn save_restore_point(&mut self) {
        let r = &mut self.restore_point;
        self.pool.install(|| self.parts.save_into(&mut r.parts));
        (r.time, r.steps, r.dt_next) = (self.time, self.steps, self.dt_next);
        r.last_volume_report = self.last_volume_report;
        r.scheme_state = self.scheme.state();
        r.active.clone_from(&self.active);
        r.is_active.clone_from(&self.is_active);
        r.all_active = self.all_active;
    }

    /// Puts back the state [`Self::save_restore_point`] saved.
    fn restore(&mut self) {
        let r = &mut self.restore_point;
        self.pool.install(|| self.parts.restore_from(&r.parts));
        (self.time, self.steps, self.dt_next) = (r.time, r.steps, r.dt_next);
        self.last_volume_report = r.last_volume_report;
        self.scheme.set_state(&r.scheme_state);
        self.active.clone_from(&r.active);
        self.is_active.clone_from(&r.is_active);
        self.all_active = r.all_active;
    }

    /// Counts a completed step and logs it.
    fn finish_step(&mut self, dt: f64) {
        self.timings.steps += 1;
        self.step_log.push(StepRecord {
            step: self.steps,
            time: self.time,
            dt,
            volume: self.last_volume_report,
            totals: self.totals(),
        });
    }

    fn check_energies(&self, pass: &str) -> Result<()> {
        let r = self.check_energies_here(pass);
        self.collective(r)
    }

    fn check_energies_here(&self, pass: &str) -> Result<()> {
        let p = &self.parts;
        for i in 0..p.n_owned {
            let u = p.thermal_energy[i];
            if !(u.is_finite() && u > 0.0) {
                return Err(Error::nonphysical(format!(
                    "internal energy of particle {} became {u:e} (step {}, {pass} pass, scheme {}); \
                     try a smaller time.cfl",
                    p.id[i],
                    self.steps,
                    self.scheme.name()
                )));
            }
        }
        Ok(())
    }

    /// Steps until `t_end` exactly (the last step is shortened) or `max_steps`
    /// steps have been taken; returns the steps taken.
    pub fn advance_to(&mut self, t_end: f64, max_steps: u64) -> Result<u64> {
        let mut taken = 0;
        while self.time < t_end && taken < max_steps {
            let remaining = t_end - self.time;
            // avoid a sliver step: split the last two steps evenly
            let limit = if self.dt_next < remaining && self.dt_next * 1.5 > remaining {
                0.5 * remaining
            } else {
                remaining
            };
            let dt = self.step(limit)?;
            if dt >= remaining {
                self.time = t_end;
            }
            taken += 1;
        }
        Ok(taken)
    }

    /// Mass, momentum, kinetic and internal energy of the owned particles.
    pub fn totals(&self) -> Totals<D> {
        let p = &self.parts;
        let (g, external) = (self.config.gravity.g, self.config.external);
        // [mass, kinetic, internal, momentum..., potential]: the same bits on any rank count
        let sums = self.pool.install(|| {
            order_free_sums::<7>(self.comm.as_ref(), p.n_owned, |i| {
                let m = p.mass[i];
                let v = p.velocity[i];
                let phi_external = if external.is_on() {
                    external.at(&p.position[i], g).1
                } else {
                    0.0
                };
                // no potential at all where the field is dormant
                let e_pot = if p.dormant.potential {
                    0.0
                } else {
                    m * crate::gravity::potential_energy_weight(p.potential[i], phi_external)
                };
                let mut t = [m, 0.0, p.thermal_energy[i], 0.0, 0.0, 0.0, e_pot];
                let mut v2 = 0.0;
                for k in 0..D {
                    t[3 + k] = m * v[k];
                    v2 += v[k] * v[k];
                }
                t[1] = 0.5 * m * v2;
                t
            })
        });
        Totals {
            mass: sums[0],
            momentum: std::array::from_fn(|k| sums[3 + k]),
            kinetic: sums[1],
            internal: sums[2],
            potential: sums[6],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::advance_energy;

    #[test]
    fn energy_kick_is_linear_unless_it_would_halve_u_and_never_goes_negative() {
        // an ordinary kick is the plain one, bit for bit (conservation untouched)
        assert_eq!(advance_energy(2.0, -0.7), (2.0 - 0.7, false));
        assert_eq!(advance_energy(2.0, 5.0), (7.0, false));
        // strong cooling: the exact solution of dU/dt = -k U, positive however large the step
        for du in [-1.5, -10.0, -1e3] {
            let (u, limited) = advance_energy(2.0, du);
            assert!(limited && u > 0.0 && u < 1.0, "{du}: {u}");
            assert!((u - 2.0 * (du / 2.0f64).exp()).abs() < 1e-15);
        }
    }
}
