//! Cell lists: the neighbour search over owned particles and ghosts.
//!
//! Entries are binned into cubic cells no smaller than the largest search
//! radius asked for, by a counting sort, so a query visits 3^D cells.
//!
//! The cells are laid on a [`CellFrame`] that every rank shares, and each
//! cell lists its entries by particle ID (an image after its source, by
//! position). A query therefore meets its neighbours in one order, whatever
//! the rank holds besides them and however its arrays are ordered, so every
//! sum over neighbours has the same bits on any number of ranks.

use crate::geometry::Vector;

/// Where the cell boundaries lie: cell c along axis k spans
/// `anchor[k] + [c, c + 1) size`, for any integer c.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellFrame<const D: usize> {
    /// the lower corner of cell 0
    pub anchor: Vector<D>,
    /// the cells' edge length, the same along every axis
    pub size: f64,
}

impl<const D: usize> CellFrame<D> {
    /// Cells of edge at least `min_cell` anchored at `anchor`, enlarged until
    /// no more than 4n + 64 of them cover the box `lo..hi` that holds `n`
    /// entries (sparse or spread-out points then do not ask for a huge grid).
    pub fn covering(
        anchor: Vector<D>,
        lo: &Vector<D>,
        hi: &Vector<D>,
        n: usize,
        min_cell: f64,
    ) -> Self {
        let mut size = min_cell.max(1e-300);
        loop {
            let mut total = 1usize;
            for k in 0..D {
                let nk = (((hi[k] - lo[k]) / size).floor() as usize).max(1);
                total = total.saturating_mul(nk);
            }
            if total <= 4 * n.max(1) + 64 {
                return CellFrame { anchor, size };
            }
            size *= 1.26;
        }
    }

    /// The frame [`Self::covering`] gives for `points` alone, anchored at their lower corner.
    pub fn around(points: &[Vector<D>], min_cell: f64) -> Self {
        let (lo, hi) = bounds(points);
        Self::covering(lo, &lo, &hi, points.len(), min_cell)
    }
}

/// The lower and upper corners of the box around `points` (+inf and -inf when
/// empty, so that an empty rank moves no maximum or minimum over ranks).
pub fn bounds<const D: usize>(points: &[Vector<D>]) -> (Vector<D>, Vector<D>) {
    let mut lo = [f64::INFINITY; D];
    let mut hi = [f64::NEG_INFINITY; D];
    for x in points {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    (lo, hi)
}

/// floor(t) as an integer, without a libm call (saturating; NaN gives 0).
#[inline(always)]
fn floor_int(t: f64) -> i64 {
    let c = t as i64;
    c - ((t < c as f64) as i64)
}

/// A uniform grid of cells over a set of points.
#[derive(Clone, Debug)]
pub struct CellGrid<const D: usize> {
    frame: CellFrame<D>,
    inv_cell_size: f64,
    /// the frame's coordinates of this grid's first cell along each axis
    first: [i64; D],
    dims: [usize; D],
    /// start of each cell's entries in `members`; length ncells + 1
    offsets: Vec<usize>,
    /// entry indices sorted by cell, and within a cell by particle ID
    members: Vec<u32>,
    cell_of: Vec<u32>,
    /// the largest support radius among each cell's entries (see `set_supports`)
    cell_support: Vec<f64>,
    max_support: f64,
}

impl<const D: usize> Default for CellGrid<D> {
    fn default() -> Self {
        CellGrid {
            frame: CellFrame {
                anchor: [0.0; D],
                size: 1.0,
            },
            inv_cell_size: 1.0,
            first: [0; D],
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
    /// Bins `points` (with their particle IDs) into the cells of `frame`
    /// that hold any of them, each cell listing its entries by ID and then
    /// by position.
    pub fn build(&mut self, points: &[Vector<D>], ids: &[u64], frame: CellFrame<D>) {
        let n = points.len();
        self.frame = frame;
        self.inv_cell_size = 1.0 / frame.size;
        let mut first = [i64::MAX; D];
        let mut last = [i64::MIN; D];
        for x in points {
            for k in 0..D {
                let c = self.frame_coord(x[k], k);
                first[k] = first[k].min(c);
                last[k] = last[k].max(c);
            }
        }
        if n == 0 {
            first = [0; D];
            last = [0; D];
        }
        self.first = first;
        for k in 0..D {
            self.dims[k] = (last[k] - first[k] + 1) as usize;
        }
        let ncells: usize = self.dims.iter().product();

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
        // the order within a cell is the particles' own, not this rank's indices
        for c in 0..ncells {
            self.members[self.offsets[c]..self.offsets[c + 1]].sort_unstable_by(|&a, &b| {
                let (a, b) = (a as usize, b as usize);
                ids[a].cmp(&ids[b]).then_with(|| {
                    (0..D)
                        .map(|k| points[a][k].total_cmp(&points[b][k]))
                        .find(|o| o.is_ne())
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
            });
        }
    }

    /// The frame's cell coordinate of `x` along axis k.
    #[inline(always)]
    fn frame_coord(&self, x: f64, k: usize) -> i64 {
        floor_int((x - self.frame.anchor[k]) * self.inv_cell_size)
    }

    /// This grid's cell coordinate of `x` along axis k, clamped to the grid.
    #[inline]
    fn coord(&self, x: f64, k: usize) -> usize {
        let c = self.frame_coord(x, k) - self.first[k];
        c.clamp(0, self.dims[k] as i64 - 1) as usize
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
        // the cell's edges from the frame's integer coordinates: the same bits on every rank
        let lo = self.frame.anchor[k] + (self.first[k] + c as i64) as f64 * self.frame.size;
        let hi = lo + self.frame.size;
        if x < lo {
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

    /// True when the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
