//! The force and heating pass, shared by the whole family.
//!
//! Each pair (i, j) of entries (owned and ghost) with r < max(H_i, H_j) is
//! visited once, by the pair task of the cell that comes first, and both
//! particles get their share (Newton's third law): the kernel gradients at
//! h_i and h_j, the scheme's pressure term (its [`PairLaw`], which sits with
//! the scheme: [`crate::scheme::VolumeElementLaw`] for the notes' form,
//! `GradHLaw` in `scheme/ssph.rs`), the artificial viscosity and conduction.
//! Every pair coefficient is symmetric in i and j bit for bit, so the force
//! j exerts on i is exactly minus the force i exerts on j: momentum is
//! conserved to round-off. A ghost's share is dropped: its own rank (or, for
//! a periodic image, its source's pair with the image of i) gives it.

use std::cell::RefCell;

use rayon::prelude::*;

use crate::cells::{CellGrid, PairSchedule};
use crate::conduction::Conduction;
use crate::geometry::{dot, sub, Vector};
use crate::kernel::Kernel;
use crate::limiter::{NeighbourLists, LIST_CHUNK};
use crate::particles::Particles;
use crate::viscosity::{smoothing_length_density, Viscosity};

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

    /// (c, e_i, e_j): c and each side's e, each with the bits `pair` gives
    /// from that side. A law may override this to share the work.
    #[inline(always)]
    fn pair_both(&self, p: &Particles<D>, i: usize, j: usize, gi: f64, gj: f64) -> (f64, f64, f64) {
        let (c, ei) = self.pair(p, i, j, gi, gj);
        let (_, ej) = self.pair(p, j, i, gj, gi);
        (c, ei, ej)
    }
}

thread_local! {
    /// the neighbours (index, r²) of the particle being computed
    static NEIGHBOURS: RefCell<Vec<(u32, f64)>> = const { RefCell::new(Vec::new()) };
}

/// What one pair gives one of its particles, to be added to its sums.
#[derive(Clone, Copy)]
struct Share<const D: usize> {
    /// m dv/dt
    force: Vector<D>,
    heating: f64,
    dissipative_heating: f64,
    div_v_volume: f64,
}

impl<const D: usize> Default for Share<D> {
    fn default() -> Self {
        Share {
            force: [0.0; D],
            heating: 0.0,
            dissipative_heating: 0.0,
            div_v_volume: 0.0,
        }
    }
}

/// The pair task of one cell: every pair (i, j) with i in `cell` and j in
/// `cell` after it or in the cells after `cell` (see
/// [`CellGrid::for_each_forward_run`]) is evaluated once, and both sides that
/// receive forces get their share. For each i, first the partners with
/// r < max(H_i, H_j) are collected (the branchy part), then the pair terms are
/// summed over them without data-dependent branches in the arithmetic.
/// Returns the pair interactions counted from each receiving side.
#[inline(always)]
fn cell_task<const D: usize, L: PairLaw<D>>(
    cell: usize,
    pass: &ForcePass<'_, D>,
    law: &L,
    neighbours: &mut Vec<(u32, f64)>,
) -> u64 {
    let ForcePass {
        parts: p,
        grid,
        inv_support,
        is_active,
        schedule,
        out,
        ..
    } = *pass;
    let n_owned = p.n_owned;
    let receives = |j: usize| j < n_owned && is_active[j];
    let slots = grid.slots();
    let (first, end) = grid.cell_slots(cell);
    let mut interactions = 0u64;
    for s in first..end {
        let i = slots[s] as usize;
        let (xi, inv_i) = (p.position[i], inv_support[i]);
        let receives_i = receives(i);
        neighbours.clear();
        let mut test = |j: usize| {
            if let Some(r2) = pair_r2(&p.position, inv_support, &xi, inv_i, j) {
                if receives_i || receives(j) {
                    neighbours.push((j as u32, r2));
                }
            }
        };
        for &j in &slots[s + 1..end] {
            test(j as usize);
        }
        grid.for_each_forward_run(cell, &xi, 1.0 / inv_i, schedule.reach(), |a, b| {
            for &j in &slots[a..b] {
                test(j as usize);
            }
        });
        let (own, vsig_i, given) = sum_pairs::<D, L, true>(i, pass, law, neighbours);
        interactions += given;
        if receives_i {
            // SAFETY: i lies in this task's own cell
            unsafe { out.add(i, &own, vsig_i) };
            interactions += neighbours.len() as u64;
        }
    }
    interactions
}

/// r² when entry j at `position[j]` pairs with a particle at `xi` of 1/H `inv_i`:
/// 0 < r < max(H_i, H_j), which is r min(1/H_i, 1/H_j) < 1 (r > 0 leaves out i
/// itself and anything on top of it). The one pair criterion of the force pass
/// and of the limiter, which sees the same neighbours.
#[inline(always)]
pub fn pair_r2<const D: usize>(
    position: &[Vector<D>],
    inv_support: &[f64],
    xi: &Vector<D>,
    inv_i: f64,
    j: usize,
) -> Option<f64> {
    let dx = sub(xi, &position[j]);
    let r2 = dot(&dx, &dx);
    let inv_min = inv_i.min(inv_support[j]);
    (r2 * inv_min * inv_min < 1.0 && r2 > 0.0).then_some(r2)
}

/// The gather for one active particle i, for passes where only some
/// particles are active (individual time steps): its neighbours with
/// r < max(H_i, H_j) in the cells' order, and only i's share of each pair.
/// Every term has the bits the pair task gives it. Returns i's interactions.
#[inline(always)]
fn gather_one<const D: usize, L: PairLaw<D>>(
    i: usize,
    pass: &ForcePass<'_, D>,
    law: &L,
    neighbours: &mut Vec<(u32, f64)>,
) -> u64 {
    let (p, inv_support) = (pass.parts, pass.inv_support);
    let (xi, inv_i) = (p.position[i], inv_support[i]);
    neighbours.clear();
    pass.grid.for_each_pair_candidate(&xi, 1.0 / inv_i, |j| {
        if let Some(r2) = pair_r2(&p.position, inv_support, &xi, inv_i, j) {
            neighbours.push((j as u32, r2));
        }
    });
    let (own, vsig_i, _) = sum_pairs::<D, L, false>(i, pass, law, neighbours);
    // SAFETY: the pass hands each active particle to one task
    unsafe { pass.out.add(i, &own, vsig_i) };
    neighbours.len() as u64
}

/// The pair terms of i with each of `neighbours` (index, r²): i's share,
/// summed, and its largest signal velocity; with `SCATTER`, each receiving
/// j's share is added to j's sums (the pair tasks), and the count of those
/// is returned too.
#[inline(always)]
fn sum_pairs<const D: usize, L: PairLaw<D>, const SCATTER: bool>(
    i: usize,
    pass: &ForcePass<'_, D>,
    law: &L,
    neighbours: &[(u32, f64)],
) -> (Share<D>, f64, u64) {
    let ForcePass {
        parts: p,
        kernel,
        viscosity: visc,
        conduction,
        inv_support,
        density_scale,
        is_active,
        out,
        ..
    } = *pass;
    let n_owned = p.n_owned;
    let receives = |j: usize| j < n_owned && is_active[j];
    // the dissipation terms see the density each particle's smoothing length stands for
    // (crate::viscosity::smoothing_length_density), not m/V
    let rho_h = |j: usize| smoothing_length_density::<D>(p.mass[j], inv_support[j], density_scale);
    let conducting = conduction.is_on();
    let (xi, vi) = (p.position[i], p.velocity[i]);
    let (inv_i, mi) = (inv_support[i], p.mass[i]);
    let mut given = 0u64;
    let (ci, rhoi, fi) = (p.sound_speed[i], rho_h(i), p.balsara[i]);
    let (alphai, vol_i) = (p.viscosity_alpha[i], p.volume[i]);
    let (pi, ui) = (p.pressure[i], p.thermal_energy[i] / mi);
    let mut own = Share::<D>::default();
    let mut vsig_i = 0.0f64;
    for &(j, r2) in neighbours.iter() {
        let j = j as usize;
        let dx = sub(&xi, &p.position[j]);
        let r = r2.sqrt();
        let rinv = 1.0 / r;
        let gi = kernel.dw_dr_inv_clamped(r, inv_i) * rinv;
        let gj = kernel.dw_dr_inv_clamped(r, inv_support[j]) * rinv;
        // c for both, and each side's heating coefficient, as each side's own gather gives them
        let (mut c, mut ei, mut ej) = law.pair_both(p, i, j, gi, gj);
        let (mj, rhoj) = (p.mass[j], rho_h(j));
        let vij = sub(&vi, &p.velocity[j]);
        let vdotr = dot(&vij, &dx);
        let gbar = 0.5 * (gi + gj);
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
        // (Π_ij = 0 for receding pairs, so this adds nothing there); the same for j,
        // with v_ji·dx_ji = v_ij·dx_ij
        let q = mi * mj * pi_ij * gbar;
        c += q;
        ei += 0.5 * q;
        ej += 0.5 * q;
        let viscous = 0.5 * q * vdotr;
        // dU_i/dt ∋ m_i m_j κ_ij (u_i - u_j) r̂·∇_i W_ij, r̂·∇_i W_ij = ḡ r (crate::conduction);
        // j's exchange is exactly minus i's
        let exchange = if conducting {
            let kappa = conduction.pair(pi, p.pressure[j], rhoi, rhoj, vdotr, rinv);
            Conduction::heat(mi, mj, kappa, ui, p.thermal_energy[j] / mj, gbar, r)
        } else {
            0.0
        };
        for k in 0..D {
            own.force[k] -= c * dx[k];
        }
        own.heating += ei * vdotr + exchange;
        own.dissipative_heating += viscous + exchange;
        own.div_v_volume -= p.volume[j] * gbar * vdotr;
        vsig_i = vsig_i.max(vsig);
        if SCATTER && receives(j) {
            let mut theirs = Share::<D>::default();
            for k in 0..D {
                theirs.force[k] = c * dx[k];
            }
            theirs.heating = ej * vdotr - exchange;
            theirs.dissipative_heating = viscous - exchange;
            theirs.div_v_volume = -(vol_i * gbar * vdotr);
            // SAFETY: j lies in this task's footprint, which no other task of the colour writes
            unsafe { out.add(j, &theirs, vsig) };
            given += 1;
        }
    }
    (own, vsig_i, given)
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

    /// Starts particle `i`'s sums: zero, and the signal velocity at its floor 2 c_i.
    ///
    /// # Safety
    /// `i` is an owned particle no other task writes, and the pass reads none of these fields.
    unsafe fn reset(&self, i: usize, sound_speed: f64) {
        unsafe {
            *self.acceleration.add(i) = [0.0; D];
            *self.heating.add(i) = 0.0;
            *self.dissipative_heating.add(i) = 0.0;
            *self.div_v_volume.add(i) = 0.0;
            *self.signal_velocity.add(i) = 2.0 * sound_speed;
        }
    }

    /// Adds a pair's share to particle `i` (its force into the acceleration
    /// slot, divided by the mass at the end of the pass).
    ///
    /// # Safety
    /// As [`Self::reset`].
    #[inline(always)]
    unsafe fn add(&self, i: usize, s: &Share<D>, signal_velocity: f64) {
        unsafe {
            let a = &mut *self.acceleration.add(i);
            for k in 0..D {
                a[k] += s.force[k];
            }
            *self.heating.add(i) += s.heating;
            *self.dissipative_heating.add(i) += s.dissipative_heating;
            *self.div_v_volume.add(i) += s.div_v_volume;
            let v = &mut *self.signal_velocity.add(i);
            *v = v.max(signal_velocity);
        }
    }

    /// Turns particle `i`'s summed force into its acceleration.
    ///
    /// # Safety
    /// As [`Self::reset`].
    unsafe fn finish(&self, i: usize, mass: f64) {
        unsafe {
            let a = &mut *self.acceleration.add(i);
            for k in 0..D {
                a[k] /= mass;
            }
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
    /// which owned particles are active (the same set as `active`)
    pub is_active: &'a [bool],
    /// the pair tasks' cells in colour order, built on `grid`
    pub schedule: &'a PairSchedule,
    /// the run has individual time steps, so most passes have only some
    /// particles active: the pass gathers over the active ones instead of
    /// running the pair tasks, which would walk every particle. A run
    /// setting, so that every rank and decomposition takes the same path
    pub subset: bool,
    /// with `subset`: where the gather keeps each active particle's neighbours
    /// for the limiter, laid out for `active` ([`NeighbourLists::lay_out`])
    pub lists: Option<&'a NeighbourLists>,
    /// their result arrays, from [`Outputs::of`] on `parts`
    pub out: &'a Outputs<D>,
}

impl<const D: usize> ForcePass<'_, D> {
    /// Computes accelerations, dU/dt and signal velocities of the active
    /// particles with pair law `law`; returns the pair interactions (each
    /// counted once for every active particle of the pair).
    ///
    /// Each pair is evaluated once and gives both its particles their share
    /// (the tasks of [`PairSchedule`], colour after colour). Every term
    /// is the one a gather from either side computes, bit for bit, so the
    /// force j exerts on i is exactly minus the force i exerts on j, and each
    /// particle receives its terms in one order fixed by the cells and the
    /// particle IDs: the same bits on any number of threads or ranks.
    pub fn run<L: PairLaw<D>>(&self, law: &L) -> u64 {
        let p = self.parts;
        self.active.par_iter().for_each(|&i| {
            // SAFETY: the indices in `active` are distinct owned particles, and
            // the pass reads none of the fields written
            unsafe { self.out.reset(i as usize, p.sound_speed[i as usize]) }
        });
        let interactions = if self.subset {
            // only some particles are active: a gather over them visits fewer
            // candidates than the pair tasks, which walk every particle near one.
            // In chunks, each keeping its particles' neighbours when asked to
            self.active
                .par_chunks(LIST_CHUNK)
                .enumerate()
                .map(|(c, chunk)| {
                    let mut list = self.lists.map(|l| l.chunk(c));
                    NEIGHBOURS.with(|b| {
                        let b = &mut b.borrow_mut();
                        let mut interactions = 0;
                        for &i in chunk {
                            interactions += gather_one(i as usize, self, law, b);
                            if let Some(list) = list.as_mut() {
                                list.push(b.iter().map(|&(j, _)| j));
                            }
                        }
                        interactions
                    })
                })
                .sum::<u64>()
        } else {
            let mut interactions = 0;
            for colour in self.schedule.colours() {
                interactions += colour
                    .par_iter()
                    .map(|&task| {
                        NEIGHBOURS.with(|b| {
                            let b = &mut b.borrow_mut();
                            let cells = self.schedule.cells(task);
                            cells
                                .iter()
                                .map(|&c| cell_task(c as usize, self, law, b))
                                .sum::<u64>()
                        })
                    })
                    .sum::<u64>();
            }
            interactions
        };
        self.active.par_iter().for_each(|&i| {
            // SAFETY: the indices in `active` are distinct owned particles
            unsafe { self.out.finish(i as usize, p.mass[i as usize]) }
        });
        interactions
    }
}
