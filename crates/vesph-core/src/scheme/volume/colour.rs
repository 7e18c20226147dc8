//! Cell colouring for parallel Gauss–Seidel sweeps (formulations.md §4).
//!
//! Owned particles are binned into cells no smaller than every support radius
//! on a grid laid over the box itself, with an even number of cells along
//! each periodic axis. A cell's colour is the parity of each of its
//! coordinates (2^D colours); any two particles closer than a support radius,
//! directly or through a periodic image, lie in the same cell or in cells of
//! different colours. So the cells of one colour can be swept in parallel,
//! the particles inside one cell in sequence: a true Gauss–Seidel sweep in
//! any particle order, the notes' red-black SOR generalised to scattered
//! particles.
//!
//! Under MPI a cell can hold particles of several ranks. Each rank then sweeps
//! the cell whole, its own particles and the other ranks' copies, in the same
//! ID order as one rank would (the ghost layer supplies the copies' neighbours,
//! [`crate::ghosts`]): the sweep is the same Gauss–Seidel sweep whatever the
//! decomposition, and each rank keeps the values of its own particles.

use crate::comm::Comm;
use crate::geometry::{SimBox, Vector};

#[derive(Clone, Debug, Default)]
pub struct ColourCells {
    /// start of each cell's particles in `members`
    offsets: Vec<usize>,
    /// sweep rows: `i < n` is owned particle i, `n + k` is entry `shared[k]`
    members: Vec<u32>,
    /// other ranks' particles in cells this rank sweeps, by entry
    shared: Vec<u32>,
    owned: usize,
    /// the cell edge along each axis
    size: Vec<f64>,
    /// start of each colour's cells in `cells`
    colour_offsets: Vec<usize>,
    cells: Vec<u32>,
    cell_of: Vec<u32>,
}

impl ColourCells {
    /// Bins the owned particles (the first `owned` entries of `positions`) and
    /// the other ranks' particles `foreign` (entries after them) into coloured
    /// cells of edge at least `min_cell`; only cells holding an owned particle
    /// are kept. The grid is the same on every rank (non-periodic extents are
    /// reduced over `comm`), and each cell lists its particles by `ids`, so a
    /// sweep visits them in the same order however they are stored or split.
    #[allow(clippy::too_many_arguments)]
    pub fn build<const D: usize>(
        &mut self,
        positions: &[Vector<D>],
        ids: &[u64],
        owned: usize,
        foreign: &[u32],
        sim_box: &SimBox<D>,
        min_cell: f64,
        comm: &dyn Comm,
    ) {
        let own = &positions[..owned];
        let mut lo = [0.0; D];
        let mut size = [1.0; D];
        let mut dims = [1usize; D];
        for k in 0..D {
            let (l, extent) = if sim_box.periodic[k] {
                (sim_box.lo[k], sim_box.length(k))
            } else {
                let (a, b) = own
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(x[k]), b.max(x[k]))
                    });
                let (a, b) = (comm.min_f64(a), comm.max_f64(b));
                (a, (b - a).max(1e-300))
            };
            let mut nc = ((extent / min_cell.max(1e-300)).floor() as usize).clamp(1, 1 << 20);
            if sim_box.periodic[k] && nc > 1 && nc % 2 == 1 {
                nc -= 1; // an even count keeps the two cells at a periodic seam of different colours
            }
            lo[k] = l;
            dims[k] = nc;
            size[k] = extent / nc as f64;
        }
        self.size.clear();
        self.size.extend_from_slice(&size);
        let ncells: usize = dims.iter().product();
        let cell = |x: &Vector<D>| {
            let mut idx = 0;
            for k in (0..D).rev() {
                let c = (((x[k] - lo[k]) / size[k]).floor().max(0.0) as usize).min(dims[k] - 1);
                idx = idx * dims[k] + c;
            }
            idx as u32
        };
        // the other ranks' particles in a cell with an owned one become rows n, n+1, ...
        let mut has_owned = vec![false; ncells];
        self.cell_of.clear();
        self.cell_of.extend(own.iter().map(cell));
        for &c in &self.cell_of {
            has_owned[c as usize] = true;
        }
        self.owned = owned;
        self.shared.clear();
        for &e in foreign {
            let c = cell(&positions[e as usize]);
            if has_owned[c as usize] {
                self.shared.push(e);
                self.cell_of.push(c);
            }
        }
        counting_sort(&self.cell_of, ncells, &mut self.offsets, &mut self.members);
        let mut members = std::mem::take(&mut self.members);
        let entry = |r: u32| self.entry(r as usize);
        for c in 0..ncells {
            members[self.offsets[c]..self.offsets[c + 1]].sort_unstable_by_key(|&r| ids[entry(r)]);
        }
        self.members = members;
        let colour_of = |c: usize| {
            let (mut rest, mut colour) = (c, 0usize);
            for k in 0..D {
                colour |= (rest % dims[k] % 2) << k;
                rest /= dims[k];
            }
            colour as u32
        };
        // cells without an owned particle get a colour past the last, never swept
        let colours: Vec<u32> = (0..ncells)
            .map(|c| if has_owned[c] { colour_of(c) } else { 1 << D })
            .collect();
        counting_sort(
            &colours,
            (1 << D) + 1,
            &mut self.colour_offsets,
            &mut self.cells,
        );
    }

    /// The entry of sweep row `r`.
    #[inline]
    pub fn entry(&self, r: usize) -> usize {
        if r < self.owned {
            r
        } else {
            self.shared[r - self.owned] as usize
        }
    }

    /// Other ranks' particles swept here, by entry (rows `owned..`).
    pub fn shared(&self) -> &[u32] {
        &self.shared
    }

    /// The cell edge along axis k.
    pub fn size(&self, k: usize) -> f64 {
        self.size[k]
    }

    /// The cells of colour `colour`.
    pub fn cells_of(&self, colour: usize) -> &[u32] {
        &self.cells[self.colour_offsets[colour]..self.colour_offsets[colour + 1]]
    }

    /// The sweep rows of cell `cell`, in ID order.
    pub fn members(&self, cell: usize) -> &[u32] {
        &self.members[self.offsets[cell]..self.offsets[cell + 1]]
    }
}

/// Sorts the indices 0..keys.len() by key into `members`, with `offsets[k]..offsets[k+1]` per key.
fn counting_sort(keys: &[u32], nkeys: usize, offsets: &mut Vec<usize>, members: &mut Vec<u32>) {
    offsets.clear();
    offsets.resize(nkeys + 1, 0);
    for &k in keys {
        offsets[k as usize + 1] += 1;
    }
    for k in 0..nkeys {
        offsets[k + 1] += offsets[k];
    }
    members.clear();
    members.resize(keys.len(), 0);
    let mut cursor = offsets[..nkeys].to_vec();
    for (i, &k) in keys.iter().enumerate() {
        members[cursor[k as usize]] = i as u32;
        cursor[k as usize] += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn other_ranks_particles_join_only_cells_with_an_owned_one_in_id_order() {
        // a row of 8 particles on [0, 1) (periodic), cells of 0.25: this "rank"
        // owns entries 0..3 (x < 0.375); entries 3..8 are other ranks' particles
        let b = SimBox::new([0.0], [1.0], [true]);
        let pts: Vec<[f64; 1]> = (0..8).map(|i| [(i as f64 + 0.5) / 8.0]).collect();
        let ids: Vec<u64> = vec![70, 10, 50, 40, 20, 60, 30, 0];
        let mut cc = ColourCells::default();
        cc.build(
            &pts,
            &ids,
            3,
            &[3, 4, 5, 6, 7],
            &b,
            0.25,
            &crate::comm::Serial,
        );
        assert_eq!(cc.size(0), 0.25);
        // cells 0 (entries 0, 1) and 1 (entries 2, 3) hold owned particles; entry 3 is shared
        assert_eq!(cc.shared(), &[3]);
        let mut swept: Vec<Vec<u64>> = Vec::new();
        for colour in 0..2 {
            for &c in cc.cells_of(colour) {
                swept.push(
                    cc.members(c as usize)
                        .iter()
                        .map(|&r| ids[cc.entry(r as usize)])
                        .collect(),
                );
            }
        }
        swept.sort();
        // each cell in ID order; cells 2 and 3 (other ranks' only) are not swept here
        assert_eq!(swept, vec![vec![10, 70], vec![40, 50]]);
    }

    #[test]
    fn close_particles_share_a_cell_or_differ_in_colour_across_periodic_seams() {
        let b = SimBox::new([0.0, 0.0], [1.0, 0.7], [true, true]);
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..28 {
                pts.push([(i as f64 + 0.5) / 40.0, (j as f64 + 0.5) / 40.0]);
            }
        }
        let radius = 0.11; // 9 cells along x become 8, 6 along y stay 6
        let mut cc = ColourCells::default();
        let ids: Vec<u64> = (0..pts.len() as u64).collect();
        cc.build(&pts, &ids, pts.len(), &[], &b, radius, &crate::comm::Serial);
        let mut where_ = vec![(0usize, 0usize); pts.len()];
        for colour in 0..4 {
            for &c in cc.cells_of(colour) {
                for &i in cc.members(c as usize) {
                    where_[i as usize] = (c as usize, colour);
                }
            }
        }
        for i in 0..pts.len() {
            for j in 0..pts.len() {
                let mut r2 = 0.0;
                for k in 0..2 {
                    let mut d = (pts[i][k] - pts[j][k]).abs();
                    d = d.min(b.length(k) - d);
                    r2 += d * d;
                }
                if i != j && r2 < radius * radius {
                    let ((ci, ki), (cj, kj)) = (where_[i], where_[j]);
                    assert!(
                        ci == cj || ki != kj,
                        "particles {i} and {j} in same-colour cells"
                    );
                }
            }
        }
    }
}
