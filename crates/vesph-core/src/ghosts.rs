//! Ghosts: the one mechanism by which particles outside this process's own
//! set enter the neighbour passes.
//!
//! A ghost is a copy of a particle laid after the owned entries of
//! [`Particles`]: first the periodic images of this rank's own particles
//! (copied locally), then the copies other MPI ranks send (periodic images
//! or not), filled from a message. Passes never write ghosts: after a pass
//! changes a field, [`GhostLayer::refresh`] (every field) or
//! [`GhostLayer::copy_field`] (one) brings the copies up to date, locally and
//! through the [`Comm`], so a pass never knows where a neighbour lives.
//!
//! A scheme that updates particles in whole cells (the volume scheme's SOR)
//! asks for a `depth` besides the support margin: other ranks' particles
//! within `margin + depth` of this rank's box are copied, so that every
//! particle sharing a cell with an owned one is here together with all its
//! neighbours, and the rank can sweep such a cell whole, exactly as one rank
//! would. Periodic images need no depth: cells are laid over the box, so an
//! image never shares a cell with an owned particle.

use std::sync::{Arc, Mutex};

use crate::comm::{Comm, Serial};
use crate::geometry::{SimBox, Vector};
use crate::particles::{GhostOrigin, Particles};

/// Every periodic shift with image numbers within `reach` per axis (zero
/// included), in odometer order over the axes.
fn image_shifts<const D: usize>(sim_box: &SimBox<D>, reach: &[i64; D]) -> Vec<Vector<D>> {
    let mut out = Vec::new();
    let mut counter = [0i64; D];
    for k in 0..D {
        counter[k] = -reach[k];
    }
    loop {
        out.push(std::array::from_fn(|k| {
            counter[k] as f64 * sim_box.length(k)
        }));
        let mut k = 0;
        loop {
            if k == D {
                return out;
            }
            counter[k] += 1;
            if counter[k] <= reach[k] {
                break;
            }
            counter[k] = -reach[k];
            k += 1;
        }
    }
}

/// Message buffers, reused between exchanges.
#[derive(Default)]
struct Buffers {
    send: Vec<Vec<f64>>,
    recv: Vec<f64>,
    counts: Vec<usize>,
}

/// The current ghost set and how to refresh it.
pub struct GhostLayer<const D: usize> {
    /// periodic images of owned particles, one origin per local ghost
    pub origins: Vec<GhostOrigin<D>>,
    /// the extra reach per axis of other ranks' copies (see the module notes)
    depth: Vector<D>,
    comm: Arc<dyn Comm>,
    /// per rank: the owned particles (index, periodic shift) it receives from here
    sends: Vec<Vec<(u32, Vector<D>)>>,
    /// ghosts received from other ranks (after the local images)
    remote: usize,
    /// how many of them came from each rank, in rank order
    received: Vec<usize>,
    /// per ghost entry: where its current value lives (see [`Self::resolve`])
    canonical: Vec<u32>,
    /// other ranks' particles at their own positions (copies that are not
    /// periodic images), by entry
    foreign: Vec<u32>,
    buffers: Mutex<Buffers>,
    /// per axis, the image counters (0..2 reach + 1) that keep the particle
    /// being laid within the margin: scratch of [`Self::lay_periodic_images`]
    in_margin: [Vec<usize>; D],
}

impl<const D: usize> Default for GhostLayer<D> {
    fn default() -> Self {
        GhostLayer::with_comm(Arc::new(Serial))
    }
}

impl<const D: usize> GhostLayer<D> {
    /// An empty layer whose other ranks are `comm`'s.
    pub fn with_comm(comm: Arc<dyn Comm>) -> Self {
        GhostLayer {
            origins: Vec::new(),
            depth: [0.0; D],
            comm,
            sends: Vec::new(),
            remote: 0,
            received: Vec::new(),
            canonical: Vec::new(),
            foreign: Vec::new(),
            buffers: Mutex::new(Buffers::default()),
            in_margin: std::array::from_fn(|_| Vec::new()),
        }
    }

    /// The other ranks.
    pub fn comm(&self) -> &dyn Comm {
        self.comm.as_ref()
    }

    /// Lays down the ghosts for supports up to `margin`: periodic images of
    /// owned particles within `margin` of a periodic face, and copies of the
    /// owned particles (or their images) within `margin + depth[k]` along
    /// each axis k of another rank's particles' bounding box. In three
    /// parts: `lay_periodic_images`, `choose_sends` (the rank
    /// boxes) and `receive`.
    pub fn build(
        &mut self,
        parts: &mut Particles<D>,
        sim_box: &SimBox<D>,
        margin: f64,
        depth: Vector<D>,
    ) {
        parts.truncate_ghosts();
        self.origins.clear();
        self.canonical.clear();
        self.foreign.clear();
        self.depth = depth;
        self.remote = 0;
        let size = self.comm.size();
        if !sim_box.periodic.iter().any(|&p| p) && size == 1 {
            return;
        }
        // other ranks' copies reach deeper (module notes); there are none on one rank
        let widen: Vector<D> =
            std::array::from_fn(|k| margin + if size > 1 { depth[k] } else { 0.0 });
        self.sends.resize_with(size, Vec::new);
        for s in &mut self.sends {
            s.clear();
        }
        // per axis, the range of image numbers a coordinate can need
        let mut reach = [0i64; D];
        for k in 0..D {
            if sim_box.periodic[k] {
                reach[k] = (widen[k] / sim_box.length(k)).ceil() as i64;
            }
        }
        let shifts = image_shifts(sim_box, &reach);
        self.lay_periodic_images(parts, sim_box, margin, &reach, &shifts);
        if size > 1 {
            self.choose_sends(parts, &widen, &shifts);
            self.receive(parts);
        }
    }

    /// The local ghosts: every periodic image (by the non-zero `shifts`, from
    /// [`image_shifts`] with `reach`) of an owned particle that falls within
    /// `margin` of the box, each particle's images in the order of `shifts`.
    ///
    /// An image is inside when each of its coordinates is, so each axis's
    /// image counters are tested once per particle, and only the images
    /// whose every counter passed are laid; a particle far from every face
    /// has none but its own (counter `reach` on every axis) and is skipped.
    fn lay_periodic_images(
        &mut self,
        parts: &mut Particles<D>,
        sim_box: &SimBox<D>,
        margin: f64,
        reach: &[i64; D],
        shifts: &[Vector<D>],
    ) {
        // shifts[Σ_k c_k stride_k] has counter c_k - reach_k on axis k (axis 0 fastest)
        let width: [usize; D] = std::array::from_fn(|k| 2 * reach[k] as usize + 1);
        let mut stride = [1usize; D];
        for k in 1..D {
            stride[k] = stride[k - 1] * width[k - 1];
        }
        let zero: usize = (0..D).map(|k| reach[k] as usize * stride[k]).sum();
        'particles: for i in 0..parts.n_owned {
            let x = parts.position[i];
            let mut any_image = false;
            for k in 0..D {
                let valid = &mut self.in_margin[k];
                valid.clear();
                for c in 0..width[k] {
                    let xs = x[k] + shifts[c * stride[k]][k];
                    if xs >= sim_box.lo[k] - margin && xs < sim_box.hi[k] + margin {
                        valid.push(c);
                        any_image |= c != reach[k] as usize;
                    }
                }
                if valid.is_empty() {
                    continue 'particles;
                }
            }
            if !any_image {
                continue;
            }
            // every combination of the axes' valid counters, axis 0 fastest
            let mut at = [0usize; D];
            loop {
                let s: usize = (0..D).map(|k| self.in_margin[k][at[k]] * stride[k]).sum();
                if s != zero {
                    self.origins.push(GhostOrigin {
                        source: i,
                        shift: shifts[s],
                    });
                }
                let mut k = 0;
                loop {
                    if k == D {
                        continue 'particles;
                    }
                    at[k] += 1;
                    if at[k] < self.in_margin[k].len() {
                        break;
                    }
                    at[k] = 0;
                    k += 1;
                }
            }
        }
        parts.push_ghosts(&self.origins);
        self.canonical
            .extend(self.origins.iter().map(|o| o.source as u32));
    }

    /// The rank boxes: every rank's owned particles' bounding box, widened by
    /// `widen`; each owned particle (or its image by one of `shifts`) inside
    /// another rank's widened box is listed in `sends` for that rank.
    fn choose_sends(&mut self, parts: &Particles<D>, widen: &Vector<D>, shifts: &[Vector<D>]) {
        let (me, size) = (self.comm.rank(), self.comm.size());
        let mut mine = vec![f64::INFINITY; D];
        mine.extend(std::iter::repeat_n(f64::NEG_INFINITY, D));
        for x in &parts.position[..parts.n_owned] {
            for k in 0..D {
                mine[k] = mine[k].min(x[k]);
                mine[D + k] = mine[D + k].max(x[k]);
            }
        }
        let all = self.comm.gather_all(&mine);
        let boxes: Vec<(Vector<D>, Vector<D>)> = (0..size)
            .map(|r| {
                let w = &all[2 * D * r..2 * D * (r + 1)];
                (
                    std::array::from_fn(|k| w[k] - widen[k]),
                    std::array::from_fn(|k| w[D + k] + widen[k]),
                )
            })
            .collect();
        // the (rank, shift) pairs whose widened box this rank's particles can
        // reach: each particle is tested against those only, not every rank
        let mut pairs: Vec<(usize, Vector<D>)> = Vec::new();
        let (lo_me, hi_me) = boxes[me];
        for shift in shifts {
            for (r, (lo, hi)) in boxes.iter().enumerate() {
                let overlaps = (0..D).all(|k| {
                    lo_me[k] + widen[k] + shift[k] <= hi[k]
                        && hi_me[k] - widen[k] + shift[k] >= lo[k]
                });
                if r != me && overlaps {
                    pairs.push((r, *shift));
                }
            }
        }
        for i in 0..parts.n_owned {
            let x = parts.position[i];
            for &(r, shift) in &pairs {
                let (lo, hi) = boxes[r];
                if (0..D).all(|k| {
                    let xs = x[k] + shift[k];
                    xs >= lo[k] && xs <= hi[k]
                }) {
                    self.sends[r].push((i as u32, shift));
                }
            }
        }
    }

    /// The receipt: sends every rank the copies listed for it and appends
    /// the copies received, after the local images, in rank order; records
    /// which of them are periodic images and where each one's value lives.
    fn receive(&mut self, parts: &mut Particles<D>) {
        let size = self.comm.size();
        let mut guard = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
        let b = &mut *guard;
        // the first message also says which copies are periodic images
        self.pack(parts, &mut b.send, |p, i, shift, out| {
            p.pack_visible(i, shift, out);
            out.push(shift.iter().any(|&c| c != 0.0) as u8 as f64);
        });
        self.comm.exchange(&b.send, &mut b.recv, &mut b.counts);
        let mut at = 0;
        let mut images = Vec::new();
        let ends: Vec<usize> = b
            .counts
            .iter()
            .scan(0, |end, &c| {
                *end += c;
                Some(*end)
            })
            .collect();
        self.received.clear();
        self.received.resize(size, 0);
        // each entry is its visible words and the image flag
        parts.reserve_entries(b.recv.len() / (Particles::<D>::VISIBLE_WORDS + 1));
        while at < b.recv.len() {
            let from = ends.partition_point(|&e| e <= at);
            self.received[from] += 1;
            let entry = parts.len() as u32;
            at += parts.push_visible(&b.recv[at..]);
            if b.recv[at] != 0.0 {
                images.push(entry);
            } else {
                self.foreign.push(entry);
            }
            at += 1;
            self.remote += 1;
        }
        drop(guard);
        self.resolve_images(parts, &images);
    }

    /// Points every ghost from another rank at the copy whose value a sweep
    /// updates: an image of a particle whose own copy is also here reads that
    /// copy (as a local image reads its owned source); anything else reads itself.
    fn resolve_images(&mut self, parts: &Particles<D>, images: &[u32]) {
        let first = parts.n_owned + self.origins.len();
        self.canonical
            .extend((first..parts.len()).map(|e| e as u32));
        let mut by_id: Vec<(u64, u32)> = self
            .foreign
            .iter()
            .map(|&e| (parts.id[e as usize], e))
            .collect();
        by_id.sort_unstable();
        for &e in images {
            let id = parts.id[e as usize];
            if let Ok(k) = by_id.binary_search_by_key(&id, |&(i, _)| i) {
                self.canonical[e as usize - parts.n_owned] = by_id[k].1;
            }
        }
    }

    /// The reverse of [`Self::copy_field`] for a minimum: every owned entry of
    /// `field` becomes the least of itself and all its ghost copies' values,
    /// here and on the ranks that hold copies of it.
    pub fn min_into_owners(&self, field: &mut [f64], n_owned: usize) {
        for (g, o) in self.origins.iter().enumerate() {
            field[o.source] = field[o.source].min(field[n_owned + g]);
        }
        if self.comm.size() > 1 {
            let mut b = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
            let b = &mut *b;
            b.send.resize_with(self.sends.len(), Vec::new);
            let mut at = n_owned + self.origins.len();
            for (r, &count) in self.received.iter().enumerate() {
                b.send[r].clear();
                b.send[r].extend_from_slice(&field[at..at + count]);
                at += count;
            }
            self.comm.exchange(&b.send, &mut b.recv, &mut b.counts);
            // each rank answers in the order of the list this rank sent it
            let mut at = 0;
            for list in &self.sends {
                for &(i, _) in list {
                    field[i as usize] = field[i as usize].min(b.recv[at]);
                    at += 1;
                }
            }
        }
    }

    /// Other ranks' particles at their own positions (not periodic images):
    /// those that can share a cell with an owned particle.
    pub fn foreign(&self) -> &[u32] {
        &self.foreign
    }

    /// Per axis, how far from an owned particle every other rank's particle
    /// is here together with all its neighbours (supports up to `margin`);
    /// unbounded on one rank, where there are no other ranks' particles.
    pub fn complete_within(&self) -> Vector<D> {
        if self.comm.size() == 1 {
            [f64::INFINITY; D]
        } else {
            self.depth
        }
    }

    /// Fills one message per rank with `put` for every particle it receives.
    fn pack(
        &self,
        parts: &mut Particles<D>,
        send: &mut Vec<Vec<f64>>,
        mut put: impl FnMut(&mut Particles<D>, usize, &Vector<D>, &mut Vec<f64>),
    ) {
        send.resize_with(self.sends.len(), Vec::new);
        for (r, list) in self.sends.iter().enumerate() {
            let out = &mut send[r];
            out.clear();
            for &(i, shift) in list {
                put(parts, i as usize, &shift, out);
            }
        }
    }

    /// Brings every ghost's fields up to date from its owner.
    pub fn refresh(&self, parts: &mut Particles<D>) {
        parts.refresh_ghosts(&self.origins);
        if self.comm.size() > 1 {
            let mut b = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
            let b = &mut *b;
            self.pack(parts, &mut b.send, |p, i, shift, out| {
                p.pack_visible(i, shift, out)
            });
            self.comm.exchange(&b.send, &mut b.recv, &mut b.counts);
            let (mut at, mut d) = (0, parts.n_owned + self.origins.len());
            while at < b.recv.len() {
                at += parts.unpack_visible(d, &b.recv[at..]);
                d += 1;
            }
        }
    }

    /// Copies one per-entry array's owned values into its ghost entries.
    pub fn copy_field(&self, field: &mut [f64], n_owned: usize) {
        for (g, o) in self.origins.iter().enumerate() {
            field[n_owned + g] = field[o.source];
        }
        if self.comm.size() > 1 {
            let mut b = self.buffers.lock().unwrap_or_else(|e| e.into_inner());
            let b = &mut *b;
            b.send.resize_with(self.sends.len(), Vec::new);
            for (r, list) in self.sends.iter().enumerate() {
                b.send[r].clear();
                b.send[r].extend(list.iter().map(|&(i, _)| field[i as usize]));
            }
            self.comm.exchange(&b.send, &mut b.recv, &mut b.counts);
            let first = n_owned + self.origins.len();
            field[first..first + b.recv.len()].copy_from_slice(&b.recv);
        }
    }

    /// Where entry j's current value is read: its owned source for a local
    /// periodic image, the particle's own copy for an image from another rank
    /// whose own copy is also here (so an in-place sweep sees its own
    /// updates), the entry itself otherwise (refreshed by [`Self::copy_field`]).
    #[inline]
    pub fn resolve(&self, j: usize, n_owned: usize) -> usize {
        if j < n_owned {
            j
        } else {
            self.canonical[j - n_owned] as usize
        }
    }

    /// Ghost entries, local and remote.
    pub fn len(&self) -> usize {
        self.origins.len() + self.remote
    }

    /// Whether there are no ghosts.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The images the definition asks for, the plain way: every non-zero
    /// shift of every particle, kept when all its coordinates are within the margin.
    fn images_by_definition<const D: usize>(
        x: &[Vector<D>],
        sim_box: &SimBox<D>,
        margin: f64,
        shifts: &[Vector<D>],
    ) -> Vec<(usize, Vector<D>)> {
        let mut out = Vec::new();
        for (i, x) in x.iter().enumerate() {
            for s in shifts {
                let inside = s.iter().any(|&c| c != 0.0)
                    && (0..D).all(|k| {
                        let xs = x[k] + s[k];
                        xs >= sim_box.lo[k] - margin && xs < sim_box.hi[k] + margin
                    });
                if inside {
                    out.push((i, *s));
                }
            }
        }
        out
    }

    fn laid<const D: usize>(x: Vec<Vector<D>>, sim_box: SimBox<D>, margin: f64) {
        let n = x.len();
        let mut parts = Particles::<D>::from_state(
            x.clone(),
            vec![[0.0; D]; n],
            vec![1.0; n],
            vec![1.0; n],
            vec![0.1; n],
            (0..n as u64).collect(),
        );
        let mut layer = GhostLayer::<D>::default();
        layer.build(&mut parts, &sim_box, margin, [0.0; D]);
        let mut reach = [0i64; D];
        for k in 0..D {
            if sim_box.periodic[k] {
                reach[k] = (margin / sim_box.length(k)).ceil() as i64;
            }
        }
        let want = images_by_definition(&x, &sim_box, margin, &image_shifts(&sim_box, &reach));
        let got: Vec<(usize, Vector<D>)> =
            layer.origins.iter().map(|o| (o.source, o.shift)).collect();
        assert!(!want.is_empty());
        assert_eq!(got, want, "margin {margin}");
        // each ghost entry is its source moved by its shift
        for (g, o) in layer.origins.iter().enumerate() {
            for k in 0..D {
                assert_eq!(parts.position[n + g][k], x[o.source][k] + o.shift[k]);
            }
        }
    }

    /// The images laid are exactly those of the definition, in its order: in
    /// 3-D with a thin margin (corners, edges and faces), in 2-D with a
    /// margin wider than the box (two images a side) and one closed axis.
    #[test]
    fn periodic_images_are_those_within_the_margin_in_the_order_of_the_shifts() {
        let mut next = crate::test_uniforms(12345);
        let x3: Vec<[f64; 3]> = (0..400).map(|_| [next(), 2.0 * next(), next()]).collect();
        laid(x3, SimBox::new([0.0; 3], [1.0, 2.0, 1.0], [true; 3]), 0.15);
        let x2: Vec<[f64; 2]> = (0..200).map(|_| [next() - 0.5, next()]).collect();
        laid(
            x2.clone(),
            SimBox::new([-0.5, 0.0], [0.5, 1.0], [true; 2]),
            1.3,
        );
        laid(x2, SimBox::new([-0.5, 0.0], [0.5, 1.0], [true, false]), 0.2);
    }
}
