//! The force and heating pass, shared by the whole family.
//!
//! One gather loop over each owned particle's neighbours (owned and ghost)
//! assembles, for the pair (i, j): the kernel gradients at h_i and h_j, the
//! scheme's pressure term (its [`PairLaw`], which sits with the scheme:
//! [`crate::scheme::VolumeElementLaw`] for the notes' form,
//! `GradHLaw` in `scheme/ssph.rs`) and the artificial viscosity. Every
//! pair coefficient is symmetric in i and j bit for bit, so the force j
//! exerts on i is exactly minus the force i exerts on j: momentum is
//! conserved to round-off.

use std::cell::RefCell;

use rayon::prelude::*;

use crate::cells::CellGrid;
use crate::conduction::Conduction;
use crate::geometry::{dot, sub, Vector};
use crate::kernel::Kernel;
use crate::particles::Particles;
use crate::viscosity::{smoothing_length_density, Viscosity};

/// What the pass produced for one owned particle.
#[derive(Clone, Copy, Debug)]
pub struct ForceResult<const D: usize> {
    /// dv/dt from pressure and viscosity
    pub acceleration: Vector<D>,
    /// dU/dt
    pub heating: f64,
    /// the dissipative part of `heating` (viscosity and conduction)
    pub dissipative_heating: f64,
    /// (div v)_i = -Σ_j V_j v_ij·∇_i W_ij with the symmetrised kernel
    pub div_v_volume: f64,
    /// max(2 c_i, max_j v_sig_ij): the largest signal velocity, for the time step
    pub signal_velocity: f64,
    /// neighbours that interacted
    pub interactions: u32,
}

impl<const D: usize> Default for ForceResult<D> {
    fn default() -> Self {
        ForceResult {
            acceleration: [0.0; D],
            heating: 0.0,
            dissipative_heating: 0.0,
            div_v_volume: 0.0,
            signal_velocity: 0.0,
            interactions: 0,
        }
    }
}

/// A pair law: the pressure part of a pair interaction, the one thing a
/// scheme says about its forces. It may read any particle field except the
/// force pass's own outputs (acceleration, heating, dissipative heating,
/// `div_v_volume`, signal velocity), which the pass writes meanwhile.
///
/// With gi = W'(r, h_i)/r and gj = W'(r, h_j)/r (so ∇_i W(r, h) = g dx),
/// `force` is c with m_i dv_i/dt ∋ -c dx, and `heat` is e with dU_i/dt ∋ e v_ij·dx.
pub trait PairLaw<const D: usize>: Sync {
    /// (c, e) for the pair; c must be symmetric in i, j bit for bit.
    fn pair(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64);
}

thread_local! {
    /// the neighbours (index, r²) of the particle being computed
    static NEIGHBOURS: RefCell<Vec<(u32, f64)>> = const { RefCell::new(Vec::new()) };
}

/// The gather loop for owned particle `i`, in two phases: first the
/// neighbours with r < max(H_i, H_j) are collected (the branchy part), then
/// the pair terms are summed over them without data-dependent branches.
#[inline(always)]
fn interact<const D: usize, L: PairLaw<D>>(
    i: usize,
    pass: &ForcePass<'_, D>,
    law: &L,
    neighbours: &mut Vec<(u32, f64)>,
) -> ForceResult<D> {
    let ForcePass {
        parts: p,
        grid,
        kernel,
        viscosity: visc,
        conduction,
        inv_support,
        density_scale,
        ..
    } = *pass;
    let (xi, vi) = (p.position[i], p.velocity[i]);
    let (inv_i, mi) = (inv_support[i], p.mass[i]);
    neighbours.clear();
    grid.for_each_pair_candidate(&xi, 1.0 / inv_i, |j| {
        let dx = sub(&xi, &p.position[j]);
        let r2 = dot(&dx, &dx);
        // r < max(H_i, H_j)  <=>  r min(1/H_i, 1/H_j) < 1; r > 0 leaves out i itself
        let inv_min = inv_i.min(inv_support[j]);
        if r2 * inv_min * inv_min < 1.0 && r2 > 0.0 {
            neighbours.push((j as u32, r2));
        }
    });
    // the dissipation terms see the density each particle's smoothing length stands for
    // (crate::viscosity::smoothing_length_density), not m/V
    let rho_h = |j: usize| smoothing_length_density::<D>(p.mass[j], inv_support[j], density_scale);
    let (ci, rhoi, fi) = (p.sound_speed[i], rho_h(i), p.balsara[i]);
    let alphai = p.viscosity_alpha[i];
    let (pi, ui) = (p.pressure[i], p.thermal_energy[i] / mi);
    let conducting = conduction.is_on();
    let mut force = [0.0; D];
    let mut heating = 0.0;
    let mut dissipative_heating = 0.0;
    let mut divergence = 0.0;
    let mut vsig_max = 2.0 * ci;
    for &(j, r2) in neighbours.iter() {
        let j = j as usize;
        let dx = sub(&xi, &p.position[j]);
        let r = r2.sqrt();
        let rinv = 1.0 / r;
        let gi = kernel.dw_dr_inv_clamped(r, inv_i) * rinv;
        let gj = kernel.dw_dr_inv_clamped(r, inv_support[j]) * rinv;
        let (mut c, mut e) = law.pair(p, i, j, gi, gj);
        let rhoj = rho_h(j);
        let vij = sub(&vi, &p.velocity[j]);
        let vdotr = dot(&vij, &dx);
        let gbar = 0.5 * (gi + gj);
        divergence -= p.volume[j] * gbar * vdotr;
        let (pi_ij, vsig) = visc.pair(
            vdotr,
            rinv,
            ci,
            p.sound_speed[j],
            rhoi,
            rhoj,
            fi,
            p.balsara[j],
            alphai,
            p.viscosity_alpha[j],
        );
        // m_i dv_i/dt ∋ -m_i m_j Π_ij ∇W_ij,  dU_i/dt ∋ ½ m_i m_j Π_ij v_ij·∇W_ij
        // (Π_ij = 0 for receding pairs, so this adds nothing there)
        let q = mi * p.mass[j] * pi_ij * gbar;
        c += q;
        e += 0.5 * q;
        dissipative_heating += 0.5 * q * vdotr;
        for k in 0..D {
            force[k] -= c * dx[k];
        }
        heating += e * vdotr;
        if conducting {
            // dU_i/dt ∋ m_i m_j κ_ij (u_i - u_j) r̂·∇_i W_ij, r̂·∇_i W_ij = ḡ r (crate::conduction)
            let mj = p.mass[j];
            let kappa = conduction.pair(pi, p.pressure[j], rhoi, rhoj, vdotr);
            let exchange = Conduction::heat(mi, mj, kappa, ui, p.thermal_energy[j] / mj, gbar, r);
            heating += exchange;
            dissipative_heating += exchange;
        }
        vsig_max = vsig_max.max(vsig);
    }
    let mut acceleration = [0.0; D];
    for k in 0..D {
        acceleration[k] = force[k] / mi;
    }
    ForceResult {
        acceleration,
        heating,
        dissipative_heating,
        div_v_volume: divergence,
        signal_velocity: vsig_max,
        interactions: neighbours.len() as u32,
    }
}

/// Where the pass writes each active particle's results: straight into the
/// owned particle arrays (no scratch copy), which the pass does not read.
pub struct Outputs<const D: usize> {
    acceleration: *mut Vector<D>,
    heating: *mut f64,
    dissipative_heating: *mut f64,
    div_v_volume: *mut f64,
    signal_velocity: *mut f64,
}

// SAFETY: every task writes the slots of its own particle only (see `ForcePass::run`).
unsafe impl<const D: usize> Sync for Outputs<D> {}
unsafe impl<const D: usize> Send for Outputs<D> {}

impl<const D: usize> Outputs<D> {
    /// The result arrays of `p` (take this before borrowing `p` for the pass).
    pub fn of(p: &mut Particles<D>) -> Self {
        Outputs {
            acceleration: p.acceleration.as_mut_ptr(),
            heating: p.heating.as_mut_ptr(),
            dissipative_heating: p.dissipative_heating.as_mut_ptr(),
            div_v_volume: p.div_v_volume.as_mut_ptr(),
            signal_velocity: p.signal_velocity.as_mut_ptr(),
        }
    }

    /// # Safety
    /// `i` is an owned particle no other task writes, and the pass reads none of these fields.
    unsafe fn write(&self, i: usize, r: &ForceResult<D>) {
        unsafe {
            *self.acceleration.add(i) = r.acceleration;
            *self.heating.add(i) = r.heating;
            *self.dissipative_heating.add(i) = r.dissipative_heating;
            *self.div_v_volume.add(i) = r.div_v_volume;
            *self.signal_velocity.add(i) = r.signal_velocity;
        }
    }
}

/// One step's force pass: what it reads, and where it writes. A scheme runs
/// it with its own pair law ([`crate::scheme::Scheme::forces`]).
#[derive(Clone, Copy)]
pub struct ForcePass<'a, const D: usize> {
    /// the particles, owned and ghost (read only)
    pub parts: &'a Particles<D>,
    /// the cells, with their largest supports set from `inv_support`
    pub grid: &'a CellGrid<D>,
    /// the smoothing kernel
    pub kernel: &'a Kernel,
    /// the artificial viscosity
    pub viscosity: &'a Viscosity,
    /// the artificial conduction
    pub conduction: &'a Conduction,
    /// 1/H_j for every entry
    pub inv_support: &'a [f64],
    /// (η γ_K)^D ([`crate::viscosity::density_scale`]), for the dissipation's
    /// density ρ_h ([`crate::viscosity::smoothing_length_density`])
    pub density_scale: f64,
    /// the owned particles to compute (distinct indices)
    pub active: &'a [u32],
    /// their result arrays, from [`Outputs::of`] on `parts`
    pub out: &'a Outputs<D>,
}

impl<const D: usize> ForcePass<'_, D> {
    /// Computes accelerations, dU/dt and signal velocities of the active
    /// particles with pair law `law`; returns the pair interactions.
    pub fn run<L: PairLaw<D>>(&self, law: &L) -> u64 {
        self.active
            .par_iter()
            .map(|&i| {
                let r = NEIGHBOURS.with(|b| interact(i as usize, self, law, &mut b.borrow_mut()));
                // SAFETY: the indices in `active` are distinct owned particles, and
                // the pass reads none of the fields written
                unsafe { self.out.write(i as usize, &r) };
                r.interactions as u64
            })
            .sum()
    }
}
