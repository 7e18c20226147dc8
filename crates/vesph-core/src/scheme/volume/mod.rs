//! The volume scheme, the α → 0 limit of y = p^α (formulations.md §4,
//! (F36)-(F40); notes [33]-[39]).
//!
//! With y ≡ 1 the volumes solve the linear system
//!
//!   Σ_j V_j W_ij = 1  for every i,    A V = 1,  A_ij = ½[W(r_ij, h_i) + W(r_ij, h_j)],
//!
//! symmetric, and positive definite for Wendland kernels. Each step starts
//! from volumes advanced by dV_i/dt = V_i (∇·v)_i ((F38), [39]) and improves them by
//! SOR sweeps in cell-parity order (the notes' red-black SOR generalised to
//! scattered particles: cells of one colour never interact, so they are swept
//! in parallel, the particles inside one cell in sequence), or by conjugate
//! gradients. If the residual max_i |Σ_j V_j W_ij - 1| is still above
//! `tolerance` after the configured sweeps, sweeping continues up to
//! `max_sweeps`; a residual still too large, or any V_i ≤ 0, stops the run
//! with an error naming the particle.
//!
//! This folder holds the scheme whole: the scheme and its solvers (here),
//! and the cell colouring that lets SOR sweep in parallel (`colour.rs`); the
//! matrix A in compressed rows (`../matrix.rs`) is shared with `pa`.

mod colour;

use rayon::prelude::*;

use self::colour::ColourCells;
use super::matrix::{next_h, number_density_h, Shared, SparseRows};
use super::{Scheme, VolumeElementLaw, VolumePass, VolumeReport};
use crate::eos::EquationOfState;
use crate::error::{Error, Result};
use crate::force::ForcePass;
use crate::particles::Particles;
use crate::settings::Settings;

/// The linear solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VolumeSolver {
    /// successive over-relaxation with factor ω in (0, 2)
    Sor {
        /// the relaxation factor ω
        omega: f64,
    },
    /// conjugate gradients
    Cg,
}

/// Settings of `volume` (`scheme.*` in the parameter file).
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSettings {
    /// the linear solver for A V = 1 (formulations.md (F37))
    pub solver: VolumeSolver,
    /// sweeps (or CG iterations) every step
    pub sweeps: u32,
    /// the most sweeps a step may take to reach `tolerance`
    pub max_sweeps: u32,
    /// largest residual max_i |Σ_j V_j W_ij - 1| accepted
    pub tolerance: f64,
    /// keep every h at its initial value (the notes' choice) instead of
    /// h = η n^(-1/D) from the number density each step
    pub constant_h: bool,
    /// SOR keeps V_i ≥ `volume_floor` / n_i (n_i = Σ_j W_ij): the projected
    /// sweep of the bound-constrained problem; 0 = no bound
    pub volume_floor: f64,
}

impl Default for VolumeSettings {
    /// The defaults of the key table (`scheme/catalogue.rs`).
    fn default() -> Self {
        VolumeSettings {
            solver: VolumeSolver::Cg,
            sweeps: 0,
            max_sweeps: 0,
            tolerance: f64::NAN,
            constant_h: false,
            volume_floor: f64::NAN,
        }
        .with_defaults()
    }
}

impl VolumeSettings {
    /// Checks every setting against its key's rule, and that `sweeps` ≤ `max_sweeps`.
    pub fn validate(&self) -> Result<()> {
        self.check_all()?;
        if self.max_sweeps < self.sweeps {
            return Err(Error::invalid(format!(
                "scheme.sweeps ({}) must be no more than scheme.max_sweeps ({})",
                self.sweeps, self.max_sweeps
            )));
        }
        Ok(())
    }
}

/// The lower bound of a volume, `fraction` / n_i of the Shepard volume (none for 0).
#[inline(always)]
fn floor_of(fraction: f64, number_density: f64) -> f64 {
    if fraction > 0.0 {
        fraction / number_density
    } else {
        f64::NEG_INFINITY
    }
}

/// The volume scheme (`volume`), A V = 1 (formulations.md §4): its settings
/// and the solver's work arrays, kept between steps.
pub struct VolumeScheme {
    s: VolumeSettings,
    started: bool,
    /// CG work vectors (owned + ghost entries), kept between steps
    cg_r: Vec<f64>,
    cg_p: Vec<f64>,
    cg_ap: Vec<f64>,
    residual: Vec<f64>,
    divcurl: Vec<(f64, f64, u32)>,
    colours: ColourCells,
    rows: SparseRows,
    /// per axis, how far past an owned particle the sweep cells reach (last step, with room)
    depth: [f64; 3],
}

impl VolumeScheme {
    /// The scheme with settings `s`, before its first step.
    pub fn new(s: VolumeSettings) -> Self {
        VolumeScheme {
            s,
            started: false,
            cg_r: Vec::new(),
            cg_p: Vec::new(),
            cg_ap: Vec::new(),
            residual: Vec::new(),
            divcurl: Vec::new(),
            colours: ColourCells::default(),
            rows: SparseRows::default(),
            depth: [0.0; 3],
        }
    }

    /// One SOR sweep in cell-parity order (see [`colour`]), each cell's
    /// particles in ID order. A cell holding particles of several MPI ranks is
    /// swept whole by each of them, so the sweep does not depend on the split.
    fn sor_sweep<const D: usize>(&mut self, pass: &mut VolumePass<'_, D>, omega: f64) {
        let n = pass.parts.n_owned;
        let ghosts = pass.ghosts;
        for colour in 0..(1usize << D) {
            let shared = Shared(pass.parts.volume.as_mut_ptr());
            let colours = &self.colours;
            colours.cells_of(colour).par_iter().for_each(|&c| {
                for &r in colours.members(c as usize) {
                    let (r, i) = (r as usize, colours.entry(r as usize));
                    // SAFETY: cells are no smaller than every support radius and
                    // have an even count along periodic axes, so every neighbour
                    // of i (through a periodic image or not, resolved to the
                    // particle's own entry) lies in i's own cell, swept by this
                    // thread in sequence, or in a cell of another colour, not
                    // written during this colour. No entry is read while
                    // another thread writes it.
                    let (off, diag) = self
                        .rows
                        .row(r, |j| unsafe { *shared.ptr().add(ghosts.resolve(j, n)) });
                    // projected SOR: the update, kept above the floor
                    let floor = floor_of(self.s.volume_floor, self.rows.number_density[r]);
                    unsafe {
                        let v = shared.ptr().add(i);
                        *v = ((1.0 - omega) * *v + omega * (1.0 - off) / diag).max(floor);
                    }
                }
            });
            // the next colour reads this one's new values, wherever they live
            let p = &mut *pass.parts;
            pass.ghosts.copy_field(&mut p.volume, n);
        }
    }

    /// Conjugate-gradient iterations on A V = 1 from the current V: at least
    /// `sweeps`, then on until the recursive residual max_i |r_i| is below half
    /// the tolerance (the true residual drifts from it by rounding) or `max_sweeps`.
    /// Returns the iterations taken.
    fn cg<const D: usize>(&mut self, pass: &mut VolumePass<'_, D>) -> u32 {
        let n = pass.parts.n_owned;
        let comm = pass.ghosts.comm();
        self.cg_r.resize(n, 0.0);
        self.cg_p.resize(pass.parts.len(), 0.0);
        self.cg_ap.resize(n, 0.0);
        let mut ap = std::mem::take(&mut self.cg_ap);
        self.rows
            .product(pass.ghosts, n, &pass.parts.volume, &mut ap);
        self.cg_ap = ap;
        for i in 0..n {
            self.cg_r[i] = 1.0 - self.cg_ap[i];
            self.cg_p[i] = self.cg_r[i];
        }
        let mut rr: f64 = comm.sum_f64(self.cg_r.iter().map(|r| r * r).sum());
        let mut it = 0;
        while it < self.s.max_sweeps {
            let worst = comm.max_f64(self.cg_r.iter().fold(0.0f64, |a, r| a.max(r.abs())));
            if rr == 0.0 || (it >= self.s.sweeps && worst <= 0.5 * self.s.tolerance) {
                break;
            }
            pass.ghosts.copy_field(&mut self.cg_p, n);
            let mut ap = std::mem::take(&mut self.cg_ap);
            self.rows.product(pass.ghosts, n, &self.cg_p, &mut ap);
            self.cg_ap = ap;
            let pap: f64 = comm.sum_f64((0..n).map(|i| self.cg_p[i] * self.cg_ap[i]).sum());
            let a = rr / pap;
            let p = &mut *pass.parts;
            for i in 0..n {
                p.volume[i] += a * self.cg_p[i];
                self.cg_r[i] -= a * self.cg_ap[i];
            }
            let rr_new: f64 = comm.sum_f64(self.cg_r.iter().map(|r| r * r).sum());
            let b = rr_new / rr;
            rr = rr_new;
            for i in 0..n {
                self.cg_p[i] = self.cg_r[i] + b * self.cg_p[i];
            }
            it += 1;
        }
        let p = &mut *pass.parts;
        pass.ghosts.copy_field(&mut p.volume, n);
        it
    }

    /// The residual max_i |Σ_j V_j W_ij - 1| and its particle.
    fn residual<const D: usize>(&mut self, pass: &VolumePass<'_, D>) -> (f64, usize) {
        let (ghosts, n) = (pass.ghosts, pass.parts.n_owned);
        let v = &pass.parts.volume;
        self.residual.resize(n, 0.0);
        let rows = &self.rows;
        let floor = match self.s.solver {
            VolumeSolver::Sor { .. } => self.s.volume_floor,
            VolumeSolver::Cg => 0.0,
        };
        self.residual.par_iter_mut().enumerate().for_each(|(i, r)| {
            let (off, diag) = rows.row(i, |j| v[ghosts.resolve(j, n)]);
            *r = off + diag * v[i] - 1.0;
            // at the floor the bound-constrained solution has Σ_j V_j W_ij ≥ 1
            if v[i] <= floor_of(floor, rows.number_density[i]) {
                *r = r.min(0.0);
            }
        });
        let mut worst = (0.0f64, 0usize);
        for (i, r) in self.residual.iter().enumerate() {
            if r.abs() > worst.0 || !r.is_finite() {
                worst = (r.abs(), i);
            }
        }
        // every rank decides on the largest residual anywhere (NaN counts as infinite)
        let local = if worst.0.is_finite() {
            worst.0
        } else {
            f64::INFINITY
        };
        (ghosts.comm().max_f64(local), worst.1)
    }
}

impl<const D: usize> Scheme<D> for VolumeScheme {
    fn name(&self) -> &'static str {
        "volume"
    }

    fn forces(&self, pass: &ForcePass<'_, D>) -> u64 {
        pass.run(&VolumeElementLaw)
    }

    fn ghost_depth(&self) -> [f64; D] {
        std::array::from_fn(|k| self.depth[k])
    }

    fn evolves(&self) -> bool {
        // V, drifted by (F38) as the solve's warm start
        true
    }

    fn solves_h(&self) -> bool {
        false
    }

    fn volumes(&mut self, pass: &mut VolumePass<'_, D>) -> Result<VolumeReport> {
        let n = pass.parts.n_owned;
        let mut report = VolumeReport::default();
        // h_i = η n_i^(-1/D) from the number density n_i = Σ_j W(r_ij, h_i) (F40), not
        // from the solved V: that feeds back (small V -> small h -> large W_ii ->
        // smaller V) and collapses particles at contact discontinuities. Later
        // steps update h once from the number density the last step's matrix
        // build measured (kept in `smoothed`), instead of a smoothing pass of their own.
        if self.started && !self.s.constant_h {
            let p = &mut *pass.parts;
            next_h::<D>(&mut p.h[..n], &p.smoothed[..n], pass.settings.eta);
        }
        let (h_iterations, max_support) = number_density_h(pass, !self.started)?;
        report.h_iterations = h_iterations;
        let p = &mut *pass.parts;
        if self.started {
            p.volume[..n].copy_from_slice(&p.evolved[..n]);
        } else {
            // the Shepard guess V = 1 / Σ_j W_ij
            for i in 0..n {
                p.volume[i] = 1.0 / p.smoothed[i];
            }
        }
        report.max_support = max_support;
        pass.ghosts.refresh(pass.parts);
        if let VolumeSolver::Sor { .. } = self.s.solver {
            let p = &pass.parts;
            self.colours.build(
                &p.position,
                &p.id,
                n,
                pass.ghosts.foreign(),
                pass.sim_box,
                max_support,
                pass.ghosts.comm(),
            );
            // a cell is swept whole: its particles need all their neighbours here
            let complete = pass.ghosts.complete_within();
            self.depth = [0.0; 3];
            for k in 0..D {
                self.depth[k] = 1.1 * self.colours.size(k);
            }
            if (0..D).any(|k| self.colours.size(k) > complete[k]) {
                // the ghost layer is rebuilt to `self.depth` (just set) and the volumes solved again
                return Err(Error::ghosts_too_shallow());
            }
            self.rows.build(pass, self.colours.shared());
        } else {
            self.rows.build(pass, &[]);
        }
        let (sweeps, (residual, worst)) = match self.s.solver {
            VolumeSolver::Sor { omega } => {
                let mut sweeps = 0;
                loop {
                    let batch = if sweeps == 0 { self.s.sweeps } else { 1 };
                    for _ in 0..batch {
                        self.sor_sweep(pass, omega);
                    }
                    sweeps += batch;
                    let (res, worst) = self.residual(pass);
                    if res <= self.s.tolerance || sweeps >= self.s.max_sweeps || !res.is_finite() {
                        break (sweeps, (res, worst));
                    }
                }
            }
            VolumeSolver::Cg => {
                let it = self.cg(pass);
                (it, self.residual(pass))
            }
        };
        report.solver_iterations = sweeps;
        report.solver_residual = residual;
        self.rows.set_balsara_inputs(pass, &mut self.divcurl);
        let p = &mut *pass.parts;
        let bad = (0..n).find(|&i| !(p.volume[i] > 0.0));
        if pass.ghosts.comm().any(bad.is_some()) {
            let Some(i) = bad else {
                return Err(Error::solver(
                    "volume scheme: a particle on another rank has V <= 0 (see that rank's message)",
                ));
            };
            {
                return Err(Error::solver(format!(
                    "volume scheme: particle {} has V = {:e} after {sweeps} sweeps; the particles are too \
                     disordered for Σ_j V_j W_ij = 1 to have a positive solution ({})",
                    p.id[i],
                    p.volume[i],
                    match self.s.solver {
                        VolumeSolver::Sor { .. } => "set scheme.volume_floor > 0, e.g. 0.25, to bound V from below",
                        VolumeSolver::Cg => "use scheme.solver: sor, which bounds V from below by scheme.volume_floor",
                    }
                )));
            }
        }
        if !(residual <= self.s.tolerance) {
            return Err(Error::solver(format!(
                "volume scheme: residual |Σ_j V_j W_ij - 1| = {residual:.3e} at particle {} after {sweeps} \
                 sweeps exceeds scheme.tolerance = {:.1e}; raise scheme.max_sweeps or scheme.tolerance",
                p.id[worst], self.s.tolerance
            )));
        }
        for i in 0..n {
            // Z = V and y ≡ 1; `smoothed` keeps the number density for the next h
            p.weight[i] = p.volume[i];
            p.smoothed[i] = self.rows.number_density[i];
            p.grad_h[i] = 1.0;
        }
        p.evolved[..n].copy_from_slice(&p.volume[..n]);
        self.started = true;
        Ok(report)
    }

    fn state(&self) -> Vec<f64> {
        vec![self.started as u8 as f64]
    }

    fn set_state(&mut self, state: &[f64]) {
        if let [started] = *state {
            self.started = started != 0.0;
        }
    }

    fn end_step(&mut self, parts: &mut Particles<D>) {
        // the next step starts from the solved volumes, advanced by (F38), notes [39]
        let n = parts.n_owned;
        parts.evolved[..n].copy_from_slice(&parts.volume[..n]);
    }

    fn rates(&self, parts: &mut Particles<D>, _eos: &dyn EquationOfState) {
        // dV_i/dt = V_i (∇·v)_i = -Σ_j V_i V_j v_ij·∇_i W_ij   formulations.md (F38), notes [39]
        for i in 0..parts.n_owned {
            parts.evolved_rate[i] = parts.volume[i] * parts.div_v_volume[i];
        }
    }
}
