//! Cell lists: the neighbour search over owned particles and ghosts.
//!
//! Entries are binned into cubic cells no smaller than the largest search
//! radius asked for, by a counting sort, so a query visits 3^D cells.

use crate::geometry::Vector;

/// A uniform grid of cells over a set of points.
#[derive(Clone, Debug)]
pub struct CellGrid<const D: usize> {
    lo: Vector<D>,
    cell_size: f64,
    inv_cell_size: f64,
    dims: [usize; D],
    /// start of each cell's entries in `members`; length ncells + 1
    offsets: Vec<usize>,
    /// entry indices sorted by cell
    members: Vec<u32>,
    cell_of: Vec<u32>,
    /// the largest support radius among each cell's entries (see `set_supports`)
    cell_support: Vec<f64>,
    max_support: f64,
}

impl<const D: usize> Default for CellGrid<D> {
    fn default() -> Self {
        CellGrid {
            lo: [0.0; D],
            cell_size: 1.0,
            inv_cell_size: 1.0,
            dims: [1; D],
            offsets: vec![0, 0],
            members: Vec::new(),
            cell_of: Vec::new(),
            cell_support: Vec::new(),
            max_support: 0.0,
        }
    }
}

impl<const D: usize> CellGrid<D> {
    /// Bins `points` into cells of edge at least `min_cell`.
    pub fn build(&mut self, points: &[Vector<D>], min_cell: f64) {
        let n = points.len();
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for x in points {
            for k in 0..D {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        if n == 0 {
            lo = [0.0; D];
            hi = [0.0; D];
        }
        // keep the cell count within a few per point
        let mut size = min_cell.max(1e-300);
        loop {
            let mut total = 1usize;
            for k in 0..D {
                let nk = (((hi[k] - lo[k]) / size).floor() as usize).max(1);
                total = total.saturating_mul(nk);
            }
            if total <= 4 * n.max(1) + 64 {
                break;
            }
            size *= 1.26;
        }
        let mut dims = [1usize; D];
        for k in 0..D {
            dims[k] = (((hi[k] - lo[k]) / size).floor() as usize).max(1);
        }
        self.lo = lo;
        self.cell_size = size;
        self.inv_cell_size = 1.0 / size;
        self.dims = dims;
        let ncells: usize = dims.iter().product();

        let mut cell_of = std::mem::take(&mut self.cell_of);
        cell_of.clear();
        cell_of.extend(points.iter().map(|x| self.cell_index(x) as u32));
        self.cell_of = cell_of;
        self.offsets.clear();
        self.offsets.resize(ncells + 1, 0);
        for &c in &self.cell_of {
            self.offsets[c as usize + 1] += 1;
        }
        for c in 0..ncells {
            self.offsets[c + 1] += self.offsets[c];
        }
        self.members.clear();
        self.members.resize(n, 0);
        // fill using the offsets as cursors, then restore them
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut self.offsets[c as usize];
            self.members[*slot] = i as u32;
            *slot += 1;
        }
        for c in (1..=ncells).rev() {
            self.offsets[c] = self.offsets[c - 1];
        }
        self.offsets[0] = 0;
    }

    #[inline]
    fn coord(&self, x: f64, k: usize) -> usize {
        // truncation is floor for c ≥ 1 (and avoids a libm call in portable builds)
        let c = (x - self.lo[k]) * self.inv_cell_size;
        if c < 1.0 {
            0
        } else {
            (c as usize).min(self.dims[k] - 1)
        }
    }

    #[inline]
    fn cell_index(&self, x: &Vector<D>) -> usize {
        let mut idx = 0;
        for k in (0..D).rev() {
            idx = idx * self.dims[k] + self.coord(x[k], k);
        }
        idx
    }

    /// The first and last cell coordinates of the cube of half-width `radius` around `x`.
    #[inline]
    fn span(&self, x: &Vector<D>, radius: f64) -> ([usize; D], [usize; D]) {
        let mut first = [0usize; D];
        let mut last = [0usize; D];
        for k in 0..D {
            first[k] = self.coord(x[k] - radius, k);
            last[k] = self.coord(x[k] + radius, k);
        }
        (first, last)
    }

    pub fn cell_size(&self) -> f64 {
        self.cell_size
    }

    /// Calls `visit(j)` for every entry in the cells that overlap the cube of
    /// half-width `radius` around `x` (a superset of the entries within `radius`).
    #[inline]
    pub fn for_each_candidate<F: FnMut(usize)>(&self, x: &Vector<D>, radius: f64, mut visit: F) {
        self.for_each_candidate_run(x, radius, |a, b| {
            for &j in &self.members[a..b] {
                visit(j as usize);
            }
        });
    }

    /// As [`Self::for_each_candidate`], but calls `run(a, b)` for runs of
    /// slots: positions `a..b` of the cell-ordered entry list [`Self::slots`].
    #[inline]
    pub fn for_each_candidate_run<F: FnMut(usize, usize)>(
        &self,
        x: &Vector<D>,
        radius: f64,
        mut run: F,
    ) {
        let (first, last) = self.span(x, radius);
        self.for_each_row(&first, &last, |row, _| {
            // cells along axis 0 are contiguous: the whole run at once
            run(
                self.offsets[row + first[0]],
                self.offsets[row + last[0] + 1],
            );
        });
    }

    /// Every entry index in cell order: slot s holds entry `slots()[s]`.
    #[inline]
    pub fn slots(&self) -> &[u32] {
        &self.members
    }
}

impl<const D: usize> CellGrid<D> {
    /// Records each cell's largest support radius, from 1/H of every entry.
    pub fn set_supports(&mut self, inv_support: &[f64]) {
        let n = self.len();
        self.cell_support.clear();
        self.cell_support.resize(n, 0.0);
        for c in 0..n {
            let (a, b) = (self.offsets[c], self.offsets[c + 1]);
            let m = self.members[a..b]
                .iter()
                .fold(f64::INFINITY, |m, &j| m.min(inv_support[j as usize]));
            self.cell_support[c] = if m.is_finite() { 1.0 / m } else { 0.0 };
        }
        self.max_support = self.cell_support.iter().fold(0.0, |a: f64, &b| a.max(b));
    }

    /// Calls `visit(j)` for every entry of the cells that can hold a j with
    /// r_ij < max(H_i, H_j), where `own_support` is H_i: cells farther from `x`
    /// than both H_i and their own largest support are skipped. Needs `set_supports`.
    #[inline]
    pub fn for_each_pair_candidate<F: FnMut(usize)>(
        &self,
        x: &Vector<D>,
        own_support: f64,
        mut visit: F,
    ) {
        self.for_each_pair_candidate_run(x, own_support, |a, b| {
            for &j in &self.members[a..b] {
                visit(j as usize);
            }
        });
    }

    /// As [`Self::for_each_pair_candidate`], in runs of slots (see
    /// [`Self::for_each_candidate_run`]).
    #[inline]
    pub fn for_each_pair_candidate_run<F: FnMut(usize, usize)>(
        &self,
        x: &Vector<D>,
        own_support: f64,
        mut run: F,
    ) {
        if self.max_support <= 1.25 * own_support {
            // nearly uniform supports: the whole cube is cheaper than pruning cell by cell
            return self.for_each_candidate_run(x, self.max_support.max(own_support), run);
        }
        let radius = own_support.max(self.max_support);
        let (first, last) = self.span(x, radius);
        self.for_each_row(&first, &last, |row, c| {
            // squared distance from x to the cell's box, over axes 1..D
            let mut rest = 0.0;
            for k in 1..D {
                rest += self.axis_gap(x[k], c[k], k).powi(2);
            }
            for c0 in first[0]..=last[0] {
                let cell = row + c0;
                let reach = own_support.max(self.cell_support[cell]);
                let g = self.axis_gap(x[0], c0, 0);
                if g * g + rest < reach * reach {
                    run(self.offsets[cell], self.offsets[cell + 1]);
                }
            }
        });
    }

    /// Calls `f(index of the row's cell at axis-0 coordinate 0, coordinates)` for
    /// every row of cells along axis 0 inside the box `first..=last` of axes 1..D.
    #[inline(always)]
    fn for_each_row(
        &self,
        first: &[usize; D],
        last: &[usize; D],
        mut f: impl FnMut(usize, &[usize; D]),
    ) {
        let mut c = *first;
        loop {
            let mut row = 0;
            for k in (1..D).rev() {
                row = row * self.dims[k] + c[k];
            }
            f(row * self.dims[0], &c);
            let mut k = 1;
            loop {
                if k >= D {
                    return;
                }
                c[k] += 1;
                if c[k] <= last[k] {
                    break;
                }
                c[k] = first[k];
                k += 1;
            }
        }
    }

    /// Distance along axis k from coordinate `x` to cell column `c` (0 inside).
    #[inline(always)]
    fn axis_gap(&self, x: f64, c: usize, k: usize) -> f64 {
        let lo = self.lo[k] + c as f64 * self.cell_size;
        // the last cell also holds points beyond its nominal edge
        let hi = if c + 1 == self.dims[k] {
            f64::INFINITY
        } else {
            lo + self.cell_size
        };
        if x < lo && c > 0 {
            lo - x
        } else if x > hi {
            x - hi
        } else {
            0.0
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The entries binned in cell `c`.
    #[inline]
    pub fn members(&self, c: usize) -> &[u32] {
        &self.members[self.offsets[c]..self.offsets[c + 1]]
    }

    /// The colour of cell `c`: the parity of each of its coordinates, as bits
    /// (2^D colours). Two different cells of one colour are at least one cell
    /// edge apart, so when the edge is no smaller than every support radius
    /// their particles never interact (formulations.md §4).
    pub fn colour(&self, c: usize) -> usize {
        let mut rest = c;
        let mut colour = 0;
        for k in 0..D {
            colour |= (rest % self.dims[k] % 2) << k;
            rest /= self.dims[k];
        }
        colour
    }
}
