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

use rayon::prelude::*;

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

/// A slice's start shared between tasks that each touch their own part of it.
#[derive(Clone, Copy)]
struct SharedSlice(*mut u32);

// SAFETY: only used for disjoint ranges (see `CellGrid::build`)
unsafe impl Send for SharedSlice {}
unsafe impl Sync for SharedSlice {}

impl SharedSlice {
    /// The address of element `k` (a method, so that closures capture the whole wrapper).
    fn at(self, k: usize) -> *mut u32 {
        // SAFETY: k lies inside the slice the pointer came from
        unsafe { self.0.add(k) }
    }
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
    supports: CellSupports,
}

/// Where no support exceeds a particle's own by more than this factor, its
/// pair search takes the whole cube around it: pruning cell by cell would
/// skip too few cells to pay for its tests.
const UNIFORM_SUPPORTS: f64 = 1.25;

/// The largest support radius among each cell's entries, and among all of
/// them: what lets a search for the pairs r_ij < max(H_i, H_j) skip the cells
/// that cannot hold a partner of i. The grid keeps the force pass's (see
/// [`CellGrid::set_supports`]); a pass at other supports measures its own
/// ([`CellGrid::measure_supports`]).
#[derive(Clone, Debug, Default)]
pub struct CellSupports {
    per_cell: Vec<f64>,
    max: f64,
}

impl CellSupports {
    /// The largest support radius of any entry.
    pub fn max(&self) -> f64 {
        self.max
    }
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
            supports: CellSupports::default(),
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
        // a cell coordinate never decreases with x, so the extreme coordinates
        // are those of the extreme points
        let (lo, hi) = bounds(points);
        let mut first: [i64; D] = std::array::from_fn(|k| self.frame_coord(lo[k], k));
        let mut last: [i64; D] = std::array::from_fn(|k| self.frame_coord(hi[k], k));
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
        cell_of.resize(n, 0);
        cell_of
            .par_iter_mut()
            .zip(points.par_iter())
            .for_each(|(c, x)| *c = self.cell_index(x) as u32);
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
        let members = SharedSlice(self.members.as_mut_ptr());
        let offsets = &self.offsets;
        (0..ncells).into_par_iter().for_each(|c| {
            let (a, b) = (offsets[c], offsets[c + 1]);
            // SAFETY: the cells' ranges of `members` are disjoint, and nothing else
            // touches `members` meanwhile
            let cell = unsafe { std::slice::from_raw_parts_mut(members.at(a), b - a) };
            cell.sort_unstable_by(|&a, &b| {
                let (a, b) = (a as usize, b as usize);
                ids[a].cmp(&ids[b]).then_with(|| {
                    (0..D)
                        .map(|k| points[a][k].total_cmp(&points[b][k]))
                        .find(|o| o.is_ne())
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
            });
        });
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
        let mut supports = std::mem::take(&mut self.supports);
        self.measure_supports(&mut supports, |j| 1.0 / inv_support[j]);
        self.supports = supports;
    }

    /// Measures into `out` each cell's largest support radius, `support_of(j)`
    /// for entry j (0 for an empty cell).
    pub fn measure_supports(&self, out: &mut CellSupports, support_of: impl Fn(usize) -> f64) {
        let n = self.len();
        out.per_cell.clear();
        out.per_cell.extend((0..n).map(|c| {
            let (a, b) = (self.offsets[c], self.offsets[c + 1]);
            self.members[a..b]
                .iter()
                .fold(0.0f64, |m, &j| m.max(support_of(j as usize)))
        }));
        out.max = out.per_cell.iter().fold(0.0, |a: f64, &b| a.max(b));
    }

    /// Calls `visit(j)` for every entry of the cells that can hold a j with
    /// r_ij < max(H_i, H_j), where `own_support` is H_i: cells farther from `x`
    /// than both H_i and their own largest support are skipped. Needs `set_supports`.
    #[inline]
    pub fn for_each_pair_candidate<F: FnMut(usize)>(
        &self,
        x: &Vector<D>,
        own_support: f64,
        visit: F,
    ) {
        self.for_each_pair_candidate_in(&self.supports, x, own_support, visit);
    }

    /// As [`Self::for_each_pair_candidate`], with the cells' supports `supports`
    /// (from [`Self::measure_supports`]) in place of the grid's own. The
    /// entries come in the order [`Self::for_each_candidate`] gives them.
    #[inline]
    pub fn for_each_pair_candidate_in<F: FnMut(usize)>(
        &self,
        supports: &CellSupports,
        x: &Vector<D>,
        own_support: f64,
        mut visit: F,
    ) {
        self.pair_candidate_runs(supports, x, own_support, |a, b| {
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
        run: F,
    ) {
        self.pair_candidate_runs(&self.supports, x, own_support, run);
    }

    #[inline(always)]
    fn pair_candidate_runs<F: FnMut(usize, usize)>(
        &self,
        supports: &CellSupports,
        x: &Vector<D>,
        own_support: f64,
        mut run: F,
    ) {
        let max_support = supports.max;
        if max_support <= UNIFORM_SUPPORTS * own_support {
            // nearly uniform supports: the whole cube is cheaper than pruning cell by cell
            return self.for_each_candidate_run(x, max_support.max(own_support), run);
        }
        let radius = own_support.max(max_support);
        let (first, last) = self.span(x, radius);
        self.for_each_row(&first, &last, |row, c| {
            // squared distance from x to the cell's box, over axes 1..D
            let mut rest = 0.0;
            for k in 1..D {
                rest += self.axis_gap(x[k], c[k], k).powi(2);
            }
            for c0 in first[0]..=last[0] {
                let cell = row + c0;
                let reach = own_support.max(supports.per_cell[cell]);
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
            if !advance(&mut c, first, last, 1) {
                return;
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

/// The cells of a grid in pair tasks, for pair loops that update both
/// particles of a pair (Newton's third law) without locks and in one fixed
/// order. A task is a block of `2 reach` cells along each axis, laid on the
/// shared frame's coordinates; it runs its cells in index order, and the
/// task of cell A writes A and the cells after it within `reach` cells along
/// every axis (see [`CellGrid::for_each_forward_run`]). Blocks are coloured by
/// the parity of their coordinates, so the footprints of one colour's tasks
/// are disjoint and they may run together; the colours run one after
/// another. Every particle then receives its pair terms in the same order
/// whatever the threads or ranks, because the blocks, colours and cell order
/// come from the frame, which every rank shares.
#[derive(Clone, Debug, Default)]
pub struct PairSchedule {
    /// the non-empty cells, task by task
    cells: Vec<u32>,
    /// each task's cells: a range of `cells`
    tasks: Vec<(u32, u32)>,
    /// start of each colour's tasks in `tasks`; length colours + 1
    starts: Vec<usize>,
    reach: usize,
}

impl PairSchedule {
    /// Lays the non-empty cells of `grid` into tasks, for pairs up to `reach`
    /// cells apart along each axis.
    pub fn build<const D: usize>(&mut self, grid: &CellGrid<D>, reach: usize) {
        let reach = reach.max(1);
        self.reach = reach;
        // blocks of 2 reach cells: footprints [bB - R, bB + B - 1 + R] of blocks two apart are disjoint
        let edge = 2 * reach as i64;
        let (mut block_lo, mut blocks) = ([0i64; D], [0usize; D]);
        for k in 0..D {
            block_lo[k] = grid.first[k].div_euclid(edge);
            let hi = (grid.first[k] + grid.dims[k] as i64 - 1).div_euclid(edge);
            blocks[k] = (hi - block_lo[k] + 1) as usize;
        }
        self.cells.clear();
        self.tasks.clear();
        self.starts.clear();
        self.starts.push(0);
        for colour in 0..1usize << D {
            for_each_index(&[0; D], &blocks.map(|b| b - 1), |b| {
                if (0..D).any(|k| ((block_lo[k] + b[k] as i64) & 1) as usize != (colour >> k) & 1) {
                    return;
                }
                // the block's cells in this grid, clipped to it
                let (mut lo, mut hi) = ([0usize; D], [0usize; D]);
                for k in 0..D {
                    let start = (block_lo[k] + b[k] as i64) * edge - grid.first[k];
                    lo[k] = start.max(0) as usize;
                    hi[k] = ((start + edge - 1) as usize).min(grid.dims[k] - 1);
                }
                let begin = self.cells.len();
                for_each_index(&lo, &hi, |c| {
                    let cell = grid.index_of(c);
                    if grid.offsets[cell + 1] > grid.offsets[cell] {
                        self.cells.push(cell as u32);
                    }
                });
                if self.cells.len() > begin {
                    self.tasks.push((begin as u32, self.cells.len() as u32));
                }
            });
            self.starts.push(self.tasks.len());
        }
    }

    /// The largest offset, in cells along one axis, of a pair the tasks cover.
    pub fn reach(&self) -> usize {
        self.reach
    }

    /// The colours in their order, each the tasks that may run together.
    pub fn colours(&self) -> impl Iterator<Item = &[(u32, u32)]> {
        self.starts.windows(2).map(|w| &self.tasks[w[0]..w[1]])
    }

    /// The cells of a task, in the order it runs them.
    pub fn cells(&self, task: (u32, u32)) -> &[u32] {
        &self.cells[task.0 as usize..task.1 as usize]
    }
}

/// Calls `f(c)` for every index `lo <= c <= hi` (componentwise), the last
/// axis slowest, as cells are numbered.
fn for_each_index<const D: usize>(
    lo: &[usize; D],
    hi: &[usize; D],
    mut f: impl FnMut(&[usize; D]),
) {
    let mut c = *lo;
    loop {
        f(&c);
        if !advance(&mut c, lo, hi, 0) {
            return;
        }
    }
}

/// Steps the index `c` to the next one inside `lo..=hi` over axes
/// `from..D`, the lowest of them fastest; false once past the last.
#[inline(always)]
fn advance<const D: usize>(
    c: &mut [usize; D],
    lo: &[usize; D],
    hi: &[usize; D],
    from: usize,
) -> bool {
    for k in from..D {
        c[k] += 1;
        if c[k] <= hi[k] {
            return true;
        }
        c[k] = lo[k];
    }
    false
}

impl<const D: usize> CellGrid<D> {
    /// The coordinates of cell `c` in this grid.
    #[inline]
    pub fn coords(&self, mut c: usize) -> [usize; D] {
        let mut out = [0; D];
        for k in 0..D {
            out[k] = c % self.dims[k];
            c /= self.dims[k];
        }
        out
    }

    /// The index of the cell at coordinates `c` in this grid.
    #[inline]
    pub fn index_of(&self, c: &[usize; D]) -> usize {
        (0..D).rev().fold(0, |idx, k| idx * self.dims[k] + c[k])
    }

    /// The slots `a..b` of cell `c`'s entries in [`Self::slots`].
    #[inline]
    pub fn cell_slots(&self, c: usize) -> (usize, usize) {
        (self.offsets[c], self.offsets[c + 1])
    }

    /// The entries in cell order (each cell's by particle ID).
    #[inline]
    pub fn slots(&self) -> &[u32] {
        &self.members
    }

    /// The entries of a pair task's far side: calls `run(a, b)` for runs of
    /// slots of the cells after `cell` (in index order) at most `reach` cells
    /// away along every axis that can hold a j with r_ij < max(H_i, H_j) for
    /// a point `x` of `cell` with support `own_support` (H_i). The cells
    /// before `cell` reach it through their own tasks, and `cell` itself is
    /// the caller's. Needs `set_supports`.
    #[inline]
    pub fn for_each_forward_run<F: FnMut(usize, usize)>(
        &self,
        cell: usize,
        x: &Vector<D>,
        own_support: f64,
        reach: usize,
        mut run: F,
    ) {
        let c = self.coords(cell);
        let radius = own_support.max(self.supports.max);
        let uniform = self.supports.max <= UNIFORM_SUPPORTS * own_support;
        // the box of cells around x that the radius can reach, within `reach` of `cell`
        let (mut lo, mut hi) = ([0usize; D], [0usize; D]);
        for k in 0..D {
            lo[k] = self.coord(x[k] - radius, k).max(c[k].saturating_sub(reach));
            hi[k] = self.coord(x[k] + radius, k).min(c[k] + reach);
        }
        let radius2 = radius * radius;
        // rows along axis 0, over axes 1..D from the top axis down (the cell index order)
        let mut r = lo;
        loop {
            // is this row after cell's row, the same row, or before it?
            let order = (1..D).rev().map(|k| r[k].cmp(&c[k])).find(|o| o.is_ne());
            let start0 = match order {
                None => c[0] + 1,
                Some(std::cmp::Ordering::Greater) => lo[0],
                Some(_) => usize::MAX,
            };
            if start0 <= hi[0] {
                let mut rest = 0.0;
                for k in 1..D {
                    rest += self.axis_gap(x[k], r[k], k).powi(2);
                }
                if rest < radius2 {
                    let mut row = 0;
                    for k in (1..D).rev() {
                        row = row * self.dims[k] + r[k];
                    }
                    let row = row * self.dims[0];
                    if uniform {
                        run(self.offsets[row + start0], self.offsets[row + hi[0] + 1]);
                    } else {
                        for c0 in start0..=hi[0] {
                            let cell = row + c0;
                            let reach = own_support.max(self.supports.per_cell[cell]);
                            let g = self.axis_gap(x[0], c0, 0);
                            if g * g + rest < reach * reach {
                                run(self.offsets[cell], self.offsets[cell + 1]);
                            }
                        }
                    }
                }
            }
            if !advance(&mut r, &lo, &hi, 1) {
                return;
            }
        }
    }

    /// The largest support radius recorded by `set_supports`.
    pub fn max_support(&self) -> f64 {
        self.supports.max
    }

    /// The cells' edge length.
    pub fn cell_size(&self) -> f64 {
        self.frame.size
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    /// Points in the unit box with support radii spread over a factor `spread`
    /// (a small generator: the points need no statistical quality).
    fn cloud<const D: usize>(n: usize, spread: f64) -> (Vec<Vector<D>>, Vec<f64>) {
        let mut next = crate::test_uniforms(0x9e37_79b9_7f4a_7c15);
        let points = (0..n).map(|_| std::array::from_fn(|_| next())).collect();
        // about ten neighbours inside the smallest supports
        let base = 0.6 * (16.0 / n as f64).powf(1.0 / D as f64);
        let support = (0..n)
            .map(|_| base * (1.0 + (spread - 1.0) * next()))
            .collect();
        (points, support)
    }

    /// Every pair with r < max(H_i, H_j) is offered to exactly one task, once,
    /// and the cells one colour's tasks write never overlap: the two facts the
    /// force pass's Newton's-third-law loop rests on. Cells a half, a third
    /// and a fifth of the largest support, uniform and spread supports.
    fn check_pairs<const D: usize>(n: usize, spread: f64, cells_per_support: f64) {
        let (points, support) = cloud::<D>(n, spread);
        let ids: Vec<u64> = (0..n as u64).collect();
        let max_support = support.iter().fold(0.0f64, |a, &b| a.max(b));
        let mut grid = CellGrid::default();
        grid.build(
            &points,
            &ids,
            CellFrame::around(&points, max_support / cells_per_support),
        );
        let inv: Vec<f64> = support.iter().map(|h| 1.0 / h).collect();
        grid.set_supports(&inv);
        let reach = (max_support / grid.cell_size()).ceil() as usize;
        let mut schedule = PairSchedule::default();
        schedule.build(&grid, reach);
        let slots = grid.slots();
        let mut offered: HashMap<(usize, usize), usize> = HashMap::new();
        let mut tasks_of_cell = vec![0usize; grid.len()];
        for colour in schedule.colours() {
            // which task of this colour wrote each cell
            let mut writer: HashMap<usize, usize> = HashMap::new();
            for (t, &task) in colour.iter().enumerate() {
                for &cell in schedule.cells(task) {
                    let cell = cell as usize;
                    tasks_of_cell[cell] += 1;
                    let (a, b) = grid.cell_slots(cell);
                    for s in a..b {
                        let i = slots[s] as usize;
                        let mut offer = |j: usize| {
                            *offered.entry((i.min(j), i.max(j))).or_default() += 1;
                            let cj = grid.cell_of[j] as usize;
                            let w = *writer.entry(cj).or_insert(t);
                            assert_eq!(w, t, "cell {cj} written by two tasks of one colour");
                        };
                        slots[s + 1..b].iter().for_each(|&j| offer(j as usize));
                        grid.for_each_forward_run(
                            cell,
                            &points[i],
                            support[i],
                            schedule.reach(),
                            |x, y| {
                                slots[x..y].iter().for_each(|&j| offer(j as usize));
                            },
                        );
                    }
                }
            }
        }
        for c in 0..grid.len() {
            let (a, b) = grid.cell_slots(c);
            assert_eq!(
                tasks_of_cell[c],
                (b > a) as usize,
                "cell {c} in {} tasks",
                tasks_of_cell[c]
            );
        }
        assert!(offered.values().all(|&k| k == 1), "a pair offered twice");
        let mut pairs = 0;
        for i in 0..n {
            for j in i + 1..n {
                let r2: f64 = (0..D).map(|k| (points[i][k] - points[j][k]).powi(2)).sum();
                if r2 < support[i].max(support[j]).powi(2) {
                    pairs += 1;
                    assert!(
                        offered.contains_key(&(i, j)),
                        "pair ({i}, {j}) never offered"
                    );
                }
            }
        }
        assert!(
            pairs > 4 * n,
            "only {pairs} pairs: the test exercises too little"
        );
    }

    #[test]
    fn every_pair_meets_one_task_once_and_one_colour_writes_each_cell_once() {
        for (spread, cells) in [(1.0, 2.0), (1.0, 3.0), (4.0, 2.0), (4.0, 5.0)] {
            check_pairs::<1>(300, spread, cells);
            check_pairs::<2>(600, spread, cells);
            check_pairs::<3>(1500, spread, cells);
        }
    }
}
