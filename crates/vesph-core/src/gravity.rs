//! Self-gravity and external potentials.
//!
//! Self-gravity is an octree (2^D children a node, none with a single
//! child) over the owned particles, with each node's mass, centre of mass
//! and traceless quadrupole about it. By default (`gravity.method: fmm`,
//! [`Tree::descend`]) the far field reaches the particles through cell–cell
//! expansions, a one-sided fast multipole method after Dehnen (2002): the
//! sink tree is descended from the root, and each node takes the source
//! nodes far enough from all of its particles into a Taylor series about
//! its centre of mass ([`Local`]), which its children inherit. What is left
//! reaches the *groups*, the nodes of at most [`GROUP_SIZE`] particles, as in
//! a Barnes & Hut (1986) tree walk (`gravity.method: tree` walks every group
//! from the roots): one walk builds the group's interaction list (the nodes
//! it accepts, the leaves it opens), which every particle of the group then
//! sums in the list's order, with the series at its position. Each
//! particle's sum is thus a fixed sequence of operations, whatever the
//! threads: the same bits on any thread count. The accepted nodes and the
//! opened leaves' particles beyond the softening are summed in single
//! precision about the group's centre ([`multipoles`], [`newtonian_sse`]);
//! the pairs within the softening, the series and the totals in double.
//!
//! **Opening criterion.** A node of centre of mass c, whose particles lie
//! within b_max of c, is accepted for a whole group when its distance from
//! the group's bounding box d_min satisfies d_min > b_max / θ (Salmon &
//! Warren 1994's b_max form of the Barnes–Hut test) and d_min > b_max + H_ε,
//! so that every pair it stands for is outside the softening, where the
//! multipole series of 1/r holds. θ is `gravity.opening_angle`.
//!
//! **Softening** is the spline-kernel form of Hernquist & Katz (1989), as in
//! GADGET-2 (Springel 2005, eq. 4): the potential of a cubic-spline mass
//! distribution of support H_ε = 2.8 ε, Newtonian beyond H_ε, and −G m / ε
//! at r = 0 (ε is the Plummer-equivalent softening, `gravity.softening`).
//! The pair potential is symmetric, so the direct sum conserves momentum to
//! round-off; the accepted multipoles and expansions break the symmetry at
//! the level of the force error (the expansions are one-sided: a sink takes
//! a source's field, but the source does not take the sink's).
//! `gravity.method: mutual` ([`mutual`]) decides every pair of nodes once for
//! both, so that its forces come in pairs and momentum is conserved to
//! round-off, at three to five times the cost.
//!
//! **Potential energy.** Each particle's potential φ_i is its self-gravity
//! potential plus the external one; the total is ½ Σ m_i φ_self,i + Σ m_i
//! φ_ext,i ([`potential_energy_weight`]).

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::comm::Comm;
use crate::geometry::{dot, sub, Vector};

mod mutual;

/// Particles per leaf of the tree: leaves of at most this many are summed
/// directly when a group opens them.
pub const LEAF_SIZE: usize = 16;

/// Particles per group: the nodes of at most this many (whose parent has
/// more) share one walk and one interaction list.
pub const GROUP_SIZE: usize = 32;

/// Particles per node with a shared list: below the cell–cell expansions
/// ([`Tree::descend`]), a node of at most this many particles sums the
/// sources its box accepts whole for every particle under it, so that its
/// groups need not walk them each.
const SHARED_LIST_SIZE: usize = 8 * GROUP_SIZE;

/// The deepest node: particles closer than 2^-MAX_DEPTH of the root's size
/// share a leaf, however many they are.
const MAX_DEPTH: usize = 48;

/// H_ε / ε: the support of the spline softening per Plummer-equivalent
/// softening length (the spline's potential at r = 0 is −2.8 G m / H_ε).
pub const SPLINE_SUPPORT_PER_SOFTENING: f64 = 2.8;

/// The gravity settings (`gravity.*` in the parameter file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravitySettings {
    /// self-gravity between the particles
    pub enabled: bool,
    /// the gravitational constant G
    pub g: f64,
    /// the Plummer-equivalent softening length ε (fixed, the same for all)
    pub softening: f64,
    /// θ of the geometric opening criterion (alone, or where there is no
    /// previous acceleration for the relative one)
    pub opening_angle: f64,
    /// α of the relative opening criterion (0: the geometric one alone)
    pub force_accuracy: f64,
    /// η of the step criterion Δt ≤ (2 η ε / |a|)^(1/2)
    pub eta: f64,
    /// how the far field is summed (`gravity.method`)
    pub method: Method,
}

/// How a walk sums the far field (`gravity.method`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// every group walks the whole tree (Barnes & Hut 1986)
    Tree,
    /// one-sided cell–cell expansions above the groups ([`Tree::descend`])
    #[default]
    Fmm,
    /// mutual cell–cell interactions, which pair every force with its
    /// reaction (Dehnen 2002; [`mutual`]): on one rank with every particle
    /// wanted, else as [`Method::Fmm`]
    Mutual,
}

impl Method {
    const ALL: [Method; 3] = [Method::Fmm, Method::Mutual, Method::Tree];
    /// Their names in the parameter file, in the order of [`Self::ALL`].
    pub const NAMES: [&'static str; 3] = ["fmm", "mutual", "tree"];

    /// The name in the parameter file.
    pub fn name(self) -> &'static str {
        let k = Self::ALL.iter().position(|&m| m == self).unwrap_or(0);
        Self::NAMES[k]
    }

    /// The method of a name in the parameter file.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::NAMES
            .iter()
            .position(|&n| n == name)
            .map(|k| Self::ALL[k])
    }

    /// Whether it uses cell–cell expansions.
    pub fn expands(self) -> bool {
        self != Method::Tree
    }
}

/// An external potential's form.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExternalKind {
    /// none
    None,
    /// a point mass, φ = −G M / r
    PointMass,
    /// a Plummer (1911) sphere, φ = −G M / (r² + a²)^(1/2)
    Plummer,
}

impl ExternalKind {
    /// The names `external.potential` accepts, in the enum's order.
    pub const NAMES: &'static [&'static str] = &["none", "point-mass", "plummer"];

    /// The parameter file's name.
    pub fn name(&self) -> &'static str {
        Self::NAMES[*self as usize]
    }

    /// The form called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::None, Self::PointMass, Self::Plummer]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

/// An external potential (`external.*` in the parameter file), fixed in space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalPotential {
    /// its form
    pub kind: ExternalKind,
    /// its mass M
    pub mass: f64,
    /// the Plummer scale length a
    pub scale: f64,
    /// its centre (the first D coordinates are used)
    pub centre: [f64; 3],
}

impl ExternalPotential {
    /// Whether there is one.
    pub fn is_on(&self) -> bool {
        self.kind != ExternalKind::None
    }

    /// (acceleration, potential) at `x`, with the gravitational constant `g`.
    #[inline]
    pub fn at<const D: usize>(&self, x: &Vector<D>, g: f64) -> (Vector<D>, f64) {
        let mut r = [0.0; D];
        for k in 0..D {
            r[k] = x[k] - self.centre[k];
        }
        let core2 = match self.kind {
            ExternalKind::None => return ([0.0; D], 0.0),
            ExternalKind::PointMass => 0.0,
            ExternalKind::Plummer => self.scale * self.scale,
        };
        // φ = -G M (r² + a²)^(-1/2), a = -∇φ = -G M r (r² + a²)^(-3/2)
        let inv = 1.0 / (dot(&r, &r) + core2).sqrt();
        let gm = g * self.mass;
        let mut a = [0.0; D];
        for k in 0..D {
            a[k] = -gm * r[k] * inv * inv * inv;
        }
        (a, -gm * inv)
    }
}

/// The softened pair law per unit G m_j at separation r (r² = `r2`), with
/// H_ε = `support` and `inv_support` = 1/H_ε: (f, φ) with the acceleration
/// −f r_vec and the potential φ. Newtonian (f = 1/r³, φ = −1/r) for r ≥ H_ε;
/// inside, the cubic spline's (Springel 2005, eq. 4, and GADGET-2's force
/// polynomial, its derivative: dφ/dr = f r).
#[inline(always)]
pub fn softened(r2: f64, support: f64, inv_support: f64) -> (f64, f64) {
    if r2 >= support * support {
        let inv = 1.0 / r2.sqrt();
        return (inv * inv * inv, -inv);
    }
    let u = r2.sqrt() * inv_support;
    let h3 = inv_support * inv_support * inv_support;
    let u2 = u * u;
    if u < 0.5 {
        let f = h3 * (32.0 / 3.0 + u2 * (-192.0 / 5.0 + 32.0 * u));
        let phi =
            inv_support * (-14.0 / 5.0 + u2 * (16.0 / 3.0 + u2 * (-48.0 / 5.0 + 32.0 / 5.0 * u)));
        (f, phi)
    } else {
        let u3 = u2 * u;
        let f =
            h3 * (64.0 / 3.0 - 48.0 * u + 192.0 / 5.0 * u2 - 32.0 / 3.0 * u3 - 1.0 / (15.0 * u3));
        let phi = inv_support
            * (1.0 / (15.0 * u) - 16.0 / 5.0
                + u2 * (32.0 / 3.0 + u * (-16.0 + u * (48.0 / 5.0 - 32.0 / 15.0 * u))));
        (f, phi)
    }
}

/// The weight of φ_i in the potential energy: ½ for the self-gravity part
/// (each pair is counted from both sides), 1 for the external part. With
/// φ_i = φ_self,i + φ_ext,i: E_pot = Σ m_i (φ_i + φ_ext,i) / 2.
pub fn potential_energy_weight(phi: f64, phi_external: f64) -> f64 {
    0.5 * (phi + phi_external)
}

/// When a node is used whole for a group instead of being opened. Either
/// way it must lie outside the softening of every member: d_min > b_max + H_ε.
#[derive(Clone, Copy, Debug)]
pub enum Opening<'a, const D: usize> {
    /// Barnes & Hut's geometric criterion: d_min > b_max / θ
    Geometric(f64),
    /// the relative criterion of GADGET-2 (Springel 2005, eq. 18) for the
    /// quadrupole's error, the octupole term: G M b_max³ / d_min⁵ ≤ α |a|,
    /// with |a| the acceleration of the last force pass (the group's
    /// smallest), and d_min > b_max / θ_max still ([`RELATIVE_THETA_MAX`]);
    /// a group with no previous acceleration uses the geometric test at `theta`
    Relative {
        /// α, the tolerated error per accepted node relative to |a|
        alpha: f64,
        /// the acceleration of each particle from the last pass (0: none)
        previous: &'a [Vector<D>],
        /// the geometric θ where there is no previous acceleration
        theta: f64,
    },
}

/// θ_max of the relative criterion: however small its error estimate, no
/// node is used whole from closer than b_max / θ_max, where the multipole
/// series converges slowly (Springel 2005 adds a similar geometric guard).
pub const RELATIVE_THETA_MAX: f64 = 0.7;

/// One node of the tree: what a walk tests, in one cache line (the
/// quadrupole and the bounding box, which only an accepted node and a group
/// need, are apart, in [`Shape`]).
#[derive(Clone, Copy, Debug)]
#[repr(align(64))]
struct Node<const D: usize> {
    /// centre of mass
    com: Vector<D>,
    /// total mass
    mass: f64,
    /// the largest distance of a member from `com`
    b_max: f64,
    /// the members: tree slots `start..start + count`
    start: u32,
    count: u32,
    /// the node after this one's subtree in depth-first order
    next: u32,
    /// whether it has no children (in an essential tree: none that were sent)
    leaf: bool,
    /// in an essential tree, whether its members were not sent, so that it
    /// can only be used whole
    whole: bool,
}

/// The rest of a node: its traceless quadrupole Σ m (3 x xᵀ − x² I) about
/// its centre of mass, and its members' bounding box (in an essential tree,
/// the centre of mass, the box not being sent).
#[derive(Clone, Copy, Debug)]
struct Shape<const D: usize> {
    quad: [[f64; D]; D],
    lo: Vector<D>,
    hi: Vector<D>,
}

/// The tree over a set of particles, with its scratch kept between builds.
#[derive(Default)]
pub struct Tree<const D: usize> {
    /// the nodes in depth-first order (the root first), and their shapes
    nodes: Vec<Node<D>>,
    shapes: Vec<Shape<D>>,
    /// the particle of each tree slot
    order: Vec<u32>,
    /// the positions and masses in slot order
    pos: Vec<Vector<D>>,
    mass: Vec<f64>,
    /// the group nodes, in depth-first order (their slots tile 0..n in order)
    groups: Vec<u32>,
    scratch: Vec<u32>,
    /// (acceleration, potential) of every slot, from the last walk
    out: Vec<(Vector<D>, f64)>,
    /// the other ranks' essential trees, from the last [`Self::share`]
    remote: Forest<D>,
    /// how the walk sums the far field (3-D for the expansions; `gravity.method`)
    pub method: Method,
    /// per node, from the last walk: the smallest previous |a| of its
    /// members, and whether one of them is wanted
    node_a_min: Vec<f64>,
    node_wanted: Vec<bool>,
    /// what the last walk summed ([`Self::interactions`])
    counts: [AtomicU64; 3],
    /// the mutual walk's lists, kept between walks
    mutual: mutual::MutualLists,
}

/// How many terms a walk summed, by kind (for `vesph bench --gravity`'s
/// interactions per second; the totals do not depend on the thread count).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InteractionCounts {
    /// particle–particle pairs: at each wanted particle, every member of the
    /// leaves its group opened (itself included)
    pub particle_particle: u64,
    /// particle–node terms: an accepted node's multipole at a wanted particle
    pub particle_node: u64,
    /// node–node terms: a source's multipole added to a sink's local
    /// expansion (`gravity.method: fmm` only)
    pub node_node: u64,
}

impl<const D: usize> Tree<D> {
    /// Builds the tree over `positions` with `masses` (the first n of each).
    pub fn build(&mut self, positions: &[Vector<D>], masses: &[f64]) {
        let n = masses.len();
        self.nodes.clear();
        self.shapes.clear();
        self.groups.clear();
        self.order.clear();
        self.order.extend(0..n as u32);
        self.scratch.resize(n, 0);
        self.remote.clear();
        if n == 0 {
            return;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for x in &positions[..n] {
            for k in 0..D {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        let mut centre = [0.0; D];
        let mut half = 0.0f64;
        for k in 0..D {
            centre[k] = 0.5 * (lo[k] + hi[k]);
            half = half.max(0.5 * (hi[k] - lo[k]));
        }
        // a little wider, so that no member lies on the upper faces
        let half = (half * (1.0 + 1e-9)).max(1e-300);
        self.split(positions, masses, 0, n, centre, half, 0, false);
        self.pos.clear();
        self.mass.clear();
        for &i in &self.order {
            self.pos.push(positions[i as usize]);
            self.mass.push(masses[i as usize]);
        }
    }

    /// Lays the node of slots `start..start + count` in the cube of `centre`
    /// and half-edge `half`, and its subtree after it; returns its index.
    #[allow(clippy::too_many_arguments)]
    fn split(
        &mut self,
        positions: &[Vector<D>],
        masses: &[f64],
        start: usize,
        count: usize,
        centre: Vector<D>,
        half: f64,
        depth: usize,
        in_group: bool,
    ) -> usize {
        let index = self.nodes.len();
        let is_group = !in_group && count <= GROUP_SIZE;
        if is_group {
            self.groups.push(index as u32);
        }
        let in_group = in_group || is_group;
        self.nodes.push(Node {
            com: [0.0; D],
            mass: 0.0,
            b_max: 0.0,
            start: start as u32,
            count: count as u32,
            next: 0,
            leaf: true,
            whole: false,
        });
        self.shapes.push(Shape {
            quad: [[0.0; D]; D],
            lo: [0.0; D],
            hi: [0.0; D],
        });
        if count <= LEAF_SIZE || depth >= MAX_DEPTH {
            self.leaf_moments(index, positions, masses);
        } else {
            // counting sort of the members into the 2^D octants
            // the cube shrinks while every member is in one octant, so that
            // no node has a single child (a walk would open each of a chain)
            let (mut centre, mut half, mut depth) = (centre, half, depth);
            let mut counts;
            let octant = loop {
                let octant = move |x: &Vector<D>| {
                    (0..D).fold(0usize, |o, k| o | (((x[k] >= centre[k]) as usize) << k))
                };
                counts = [0usize; 8];
                for s in start..start + count {
                    counts[octant(&positions[self.order[s] as usize])] += 1;
                }
                let Some(o) = counts.iter().position(|&c| c == count) else {
                    break octant;
                };
                if depth >= MAX_DEPTH {
                    break octant;
                }
                for k in 0..D {
                    centre[k] += if (o >> k) & 1 == 1 { 0.5 } else { -0.5 } * half;
                }
                half *= 0.5;
                depth += 1;
            };
            let mut offsets = [0usize; 8];
            let mut acc = start;
            for o in 0..(1 << D) {
                offsets[o] = acc;
                acc += counts[o];
            }
            let mut fill = offsets;
            for s in start..start + count {
                let i = self.order[s];
                let o = octant(&positions[i as usize]);
                self.scratch[fill[o]] = i;
                fill[o] += 1;
            }
            self.order[start..start + count].copy_from_slice(&self.scratch[start..start + count]);
            let mut children = [0usize; 8];
            let mut n_children = 0;
            for o in 0..(1 << D) {
                if counts[o] == 0 {
                    continue;
                }
                let mut c = centre;
                for k in 0..D {
                    c[k] += if (o >> k) & 1 == 1 { 0.5 } else { -0.5 } * half;
                }
                children[n_children] = self.split(
                    positions,
                    masses,
                    offsets[o],
                    counts[o],
                    c,
                    0.5 * half,
                    depth + 1,
                    in_group,
                );
                n_children += 1;
            }
            self.combine_moments(index, &children[..n_children]);
        }
        self.nodes[index].next = self.nodes.len() as u32;
        index
    }

    /// A leaf's moments from its members.
    fn leaf_moments(&mut self, index: usize, positions: &[Vector<D>], masses: &[f64]) {
        let (start, count) = (
            self.nodes[index].start as usize,
            self.nodes[index].count as usize,
        );
        let members = &self.order[start..start + count];
        let (mut mass, mut com) = (0.0, [0.0; D]);
        let (mut lo, mut hi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for &i in members {
            let (x, m) = (&positions[i as usize], masses[i as usize]);
            mass += m;
            for k in 0..D {
                com[k] += m * x[k];
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        for c in com.iter_mut() {
            *c /= mass;
        }
        let mut quad = [[0.0; D]; D];
        let mut b_max = 0.0f64;
        for &i in members {
            let d = sub(&positions[i as usize], &com);
            add_quadrupole(&mut quad, masses[i as usize], &d);
            b_max = b_max.max(dot(&d, &d).sqrt());
        }
        let node = &mut self.nodes[index];
        (node.mass, node.com, node.b_max) = (mass, com, b_max);
        self.shapes[index] = Shape { quad, lo, hi };
    }

    /// An inner node's moments from its children's (the parallel-axis theorem
    /// for the quadrupole).
    fn combine_moments(&mut self, index: usize, children: &[usize]) {
        let (mut mass, mut com) = (0.0, [0.0; D]);
        let (mut lo, mut hi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for &c in children {
            let (ch, shape) = (&self.nodes[c], &self.shapes[c]);
            mass += ch.mass;
            for k in 0..D {
                com[k] += ch.mass * ch.com[k];
                lo[k] = lo[k].min(shape.lo[k]);
                hi[k] = hi[k].max(shape.hi[k]);
            }
        }
        for c in com.iter_mut() {
            *c /= mass;
        }
        let mut quad = [[0.0; D]; D];
        let mut b_max = 0.0f64;
        for &c in children {
            let ch = &self.nodes[c];
            let d = sub(&ch.com, &com);
            for a in 0..D {
                for b in 0..D {
                    quad[a][b] += self.shapes[c].quad[a][b];
                }
            }
            add_quadrupole(&mut quad, ch.mass, &d);
            b_max = b_max.max(dot(&d, &d).sqrt() + ch.b_max);
        }
        // no member lies further than the box's far corner either
        let mut corner = 0.0;
        for k in 0..D {
            let e = (com[k] - lo[k]).max(hi[k] - com[k]);
            corner += e * e;
        }
        self.shapes[index] = Shape { quad, lo, hi };
        let node = &mut self.nodes[index];
        (node.mass, node.com) = (mass, com);
        node.b_max = b_max.min(corner.sqrt());
        node.leaf = false;
    }

    /// The accelerations and potentials at every particle whose `wanted`
    /// is true (all when `wanted` is None), from every particle of the tree,
    /// with the gravitational constant `g`, softening `softening` (ε) and
    /// opening angle `theta`. Calls `put(i, acceleration, potential)` for
    /// each, in slot order.
    pub fn walk(
        &mut self,
        g: f64,
        softening: f64,
        opening: Opening<'_, D>,
        wanted: Option<&[bool]>,
    ) {
        let n = self.order.len();
        let mut results = std::mem::take(&mut self.out);
        results.resize(n, ([0.0; D], 0.0));
        for c in &self.counts {
            c.store(0, Ordering::Relaxed);
        }
        let support = SPLINE_SUPPORT_PER_SOFTENING * softening;
        let roots = self.roots();
        if D == 3
            && self.method == Method::Mutual
            && wanted.is_none()
            && self.remote.nodes.is_empty()
            && !self.nodes.is_empty()
        {
            self.walk_mutual(g, softening, opening, &mut results);
            self.out = results;
            return;
        }
        if D == 3 && self.method.expands() && !self.nodes.is_empty() {
            self.summarise_nodes(opening, wanted);
            let ctx = Descent {
                g,
                support,
                opening,
                wanted,
            };
            self.descend(0, Local::default(), &roots, &[], &mut results, &ctx);
            self.out = results;
            return;
        }
        // one output slice per group (the groups tile the slots in order)
        let mut slices = Vec::with_capacity(self.groups.len());
        let mut rest = &mut results[..];
        for &gr in &self.groups {
            let (mine, tail) = rest.split_at_mut(self.nodes[gr as usize].count as usize);
            slices.push(mine);
            rest = tail;
        }
        let tree = &*self;
        slices
            .into_par_iter()
            .zip(tree.groups.par_iter())
            .for_each_init(Interactions::default, |list, (out, &gr)| {
                let group = &tree.nodes[gr as usize];
                let start = group.start as usize;
                let active = |s: usize| wanted.is_none_or(|w| w[tree.order[s] as usize]);
                if !(start..start + out.len()).any(active) {
                    return;
                }
                tree.interaction_list(gr as usize, g, support, opening, &roots, list);
                let wanted = (start..start + out.len()).filter(|&s| active(s)).count();
                tree.count(wanted, list.particles(), list.nodes, 0);
                for (k, o) in out.iter_mut().enumerate() {
                    if active(start + k) {
                        let (mut a, phi) = tree.sum_at(start + k, support, list);
                        for c in a.iter_mut() {
                            *c *= g;
                        }
                        *o = (a, g * phi);
                    }
                }
            });
        self.out = results;
    }

    /// The terms the last [`Self::walk`] summed, by kind.
    pub fn interactions(&self) -> InteractionCounts {
        let [pp, pn, nn] = self.counts.each_ref().map(|c| c.load(Ordering::Relaxed));
        InteractionCounts {
            particle_particle: pp,
            particle_node: pn,
            node_node: nn,
        }
    }

    /// Adds to [`Self::interactions`]: `wanted` particles, each summing
    /// `particles` pairs and `nodes` multipoles, and `cells` node–node terms.
    fn count(&self, wanted: usize, particles: usize, nodes: usize, cells: usize) {
        let add = |k: usize, v: usize| {
            if v > 0 {
                self.counts[k].fetch_add(v as u64, Ordering::Relaxed);
            }
        };
        add(0, wanted * particles);
        add(1, wanted * nodes);
        add(2, cells);
    }

    /// Calls `put(i, acceleration, potential)` for each particle the last
    /// [`Self::walk`] computed (with the same `wanted`), in slot order.
    pub fn for_each_result(
        &self,
        wanted: Option<&[bool]>,
        mut put: impl FnMut(usize, &Vector<D>, f64),
    ) {
        for (s, &i) in self.order.iter().enumerate() {
            let i = i as usize;
            if wanted.is_none_or(|w| w[i]) {
                put(i, &self.out[s].0, self.out[s].1);
            }
        }
    }

    /// A group's interaction list: the nodes it accepts, copied into `list`'s
    /// columns, and the leaves it opens, as runs of slots (neighbouring
    /// leaves merged), from the walk of each subtree of `sources` in turn
    /// ([`Source`]: this rank's tree and the other ranks' essential trees,
    /// [`Self::import`]), in the walk's order.
    fn interaction_list(
        &self,
        gr: usize,
        g: f64,
        support: f64,
        opening: Opening<'_, D>,
        sources: &[u32],
        list: &mut Interactions,
    ) {
        let (group, shape) = (&self.nodes[gr], &self.shapes[gr]);
        let centre: Vector<D> = std::array::from_fn(|k| 0.5 * (shape.lo[k] + shape.hi[k]));
        list.clear(&centre);
        let members = &self.order[group.start as usize..(group.start + group.count) as usize];
        let a_min = match opening {
            Opening::Geometric(_) => 0.0,
            Opening::Relative { previous, .. } => smallest_acceleration(previous, members),
        };
        let test = Acceptance::new(opening, g, support, a_min);
        let accepts = |node: &Node<D>| test.accepts(node, &shape.lo, &shape.hi);
        for &source in sources {
            let (i, remote) = Source::split(source);
            if !remote {
                let end = self.nodes[i].next as usize;
                walk_subtree(
                    &self.nodes,
                    i,
                    end,
                    accepts,
                    |j, node, verdict| match verdict {
                        Verdict::Whole => list.accept(node, &self.shapes[j].quad),
                        Verdict::OpenedLeaf => list.open(node.start, node.count),
                        Verdict::Opened => {}
                    },
                );
                continue;
            }
            let (nodes, end) = (&self.remote.nodes, self.remote.nodes[i].next as usize);
            let shapes = &self.remote.shapes;
            walk_subtree(nodes, i, end, accepts, |j, node, verdict| {
                // a node sent whole passes every test of the boxes it was sent
                // for, and so every group's test in them ([`Self::export_boxes`]):
                // the multipole is all there is of it
                debug_assert!(
                    verdict == Verdict::Whole || !node.whole,
                    "an essential tree lacks members"
                );
                match verdict {
                    Verdict::Whole => list.accept(node, &shapes[j].quad),
                    Verdict::OpenedLeaf if node.whole => list.accept(node, &shapes[j].quad),
                    Verdict::OpenedLeaf => list.open_remote(node.start, node.count),
                    Verdict::Opened => {}
                }
            });
        }
        list.finish(D);
        if D == 3 {
            self.gather_particles(list);
        }
    }

    /// The roots of every tree the walk sums: this rank's, then the other
    /// ranks' essential trees in rank order ([`Source`]).
    fn roots(&self) -> Vec<u32> {
        let mut roots = vec![];
        if !self.nodes.is_empty() {
            roots.push(Source::local(0));
        }
        let mut r = 0;
        while r < self.remote.nodes.len() {
            roots.push(Source::remote(r));
            r = self.remote.nodes[r].next as usize;
        }
        roots
    }

    /// Copies the particles of `list`'s opened leaves into its `near`
    /// columns, relative to its origin, in single precision (3-D).
    fn gather_particles(&self, list: &mut Interactions) {
        let Interactions {
            origin,
            runs,
            remote_runs,
            near,
            near_source,
            ..
        } = list;
        let mut add = |x: &Vector<D>, m: f64, source: u32| {
            for k in 0..3 {
                near[k].push((x[k] - origin[k]) as f32);
            }
            near[3].push(m as f32);
            near_source.push(source);
        };
        for &(start, end) in runs.iter() {
            for t in start as usize..end as usize {
                add(&self.pos[t], self.mass[t], Source::local(t));
            }
        }
        for &(start, end) in remote_runs.iter() {
            for t in start as usize..end as usize {
                add(&self.remote.pos[t], self.remote.mass[t], Source::remote(t));
            }
        }
        while !near[3].len().is_multiple_of(LANES) {
            for (k, c) in near.iter_mut().enumerate() {
                c.push(if k < 3 { FAR_AWAY } else { 0.0 });
            }
            near_source.push(u32::MAX);
        }
    }

    /// (acceleration, potential) per unit G at slot s from the particles of
    /// `list`'s opened leaves (3-D), softened, in single precision
    /// ([`newtonian_sse`]); a pair at r = 0 in single precision is slot s
    /// itself, left out, or (rarely) another particle, summed in double.
    #[cfg(target_arch = "x86_64")]
    fn near_at(&self, s: usize, support: f64, list: &Interactions) -> (Vector<D>, f64) {
        let x = &self.pos[s];
        let rel: [f32; 3] = std::array::from_fn(|k| (x[k] - list.origin[k]) as f32);
        let inv_support = 1.0 / support;
        let (mut acc, mut phi) = ([0.0; D], 0.0);
        let near_pair = |i: usize, acc: &mut Vector<D>, phi: &mut f64| {
            let (t, remote) = Source::split(list.near_source[i]);
            let (y, m) = if remote {
                (&self.remote.pos[t], self.remote.mass[t])
            } else if t == s {
                return;
            } else {
                (&self.pos[t], self.mass[t])
            };
            let r = sub(x, y);
            let (f, p) = softened(dot(&r, &r), support, inv_support);
            *phi += m * p;
            for k in 0..D {
                acc[k] -= m * f * r[k];
            }
        };
        let (a, p) = newtonian_sse(rel, support as f32, &list.near, |i| {
            near_pair(i, &mut acc, &mut phi)
        });
        for k in 0..D {
            acc[k] += a[k];
        }
        (acc, phi + p)
    }

    /// (acceleration, potential) per unit G at slot s from the accepted
    /// nodes of `list`: φ = -M/r - ½ rᵀQr / r⁵, a = -∇φ, in single precision
    /// about the list's origin.
    #[inline]
    fn far_at(&self, s: usize, list: &Interactions) -> (Vector<D>, f64) {
        let x = &self.pos[s];
        let rel: [f32; D] = std::array::from_fn(|k| (x[k] - list.origin[k]) as f32);
        multipoles(&rel, &list.columns)
    }

    /// (acceleration, potential) per unit G at slot s from a group's list.
    #[inline]
    fn sum_at(&self, s: usize, support: f64, list: &Interactions) -> (Vector<D>, f64) {
        let x = self.pos[s];
        let mut acc = [0.0; D];
        let mut phi = 0.0;
        let (far, far_phi) = self.far_at(s, list);
        for k in 0..D {
            acc[k] += far[k];
        }
        phi += far_phi;
        #[cfg(target_arch = "x86_64")]
        if D == 3 {
            let (a, p) = self.near_at(s, support, list);
            for k in 0..D {
                acc[k] += a[k];
            }
            return (acc, phi + p);
        }
        // the opened leaves, this rank's and the other ranks'
        add_particles(
            &x, s, &self.pos, &self.mass, &list.runs, support, &mut acc, &mut phi,
        );
        let remote = &self.remote;
        let none = usize::MAX;
        add_particles(
            &x,
            none,
            &remote.pos,
            &remote.mass,
            &list.remote_runs,
            support,
            &mut acc,
            &mut phi,
        );
        (acc, phi)
    }
}

/// What [`Tree::descend`] needs besides the tree.
struct Descent<'a, const D: usize> {
    g: f64,
    support: f64,
    opening: Opening<'a, D>,
    wanted: Option<&'a [bool]>,
}

impl<const D: usize> Tree<D> {
    /// The children of inner node `a`, in order.
    fn children(&self, a: usize) -> impl Iterator<Item = usize> + '_ {
        let end = self.nodes[a].next as usize;
        let mut c = a + 1;
        std::iter::from_fn(move || {
            (c < end).then(|| {
                let here = c;
                c = self.nodes[c].next as usize;
                here
            })
        })
    }

    /// The children of inner node `a`, each with its share of `out`, which
    /// holds one entry per slot of `a`'s members (the children tile them in order).
    fn children_with_slots<'o, T>(&self, a: usize, out: &'o mut [T]) -> Vec<(usize, &'o mut [T])> {
        let mut children = Vec::with_capacity(1 << D);
        let mut rest = out;
        for c in self.children(a) {
            let (mine, tail) = rest.split_at_mut(self.nodes[c].count as usize);
            children.push((c, mine));
            rest = tail;
        }
        children
    }

    /// Per node, the smallest previous |a| of its members (the relative
    /// criterion's, as [`Self::interaction_list`] takes it for a group) and
    /// whether a member is wanted: children before parents, so each is
    /// folded from its children's.
    fn summarise_nodes(&mut self, opening: Opening<'_, D>, wanted: Option<&[bool]>) {
        let n = self.nodes.len();
        self.node_a_min.resize(n, 0.0);
        self.node_wanted.resize(n, false);
        for i in (0..n).rev() {
            let node = &self.nodes[i];
            let (a_min, any) = if node.leaf {
                let members = &self.order[node.start as usize..(node.start + node.count) as usize];
                let a_min = match opening {
                    Opening::Geometric(_) => 0.0,
                    Opening::Relative { previous, .. } => smallest_acceleration(previous, members),
                };
                let any = wanted.is_none_or(|w| members.iter().any(|&m| w[m as usize]));
                (a_min, any)
            } else {
                let (mut a_min, mut any) = (f64::INFINITY, false);
                for c in self.children(i) {
                    a_min = a_min.min(self.node_a_min[c]);
                    any |= self.node_wanted[c];
                }
                (a_min, any)
            };
            self.node_a_min[i] = a_min;
            self.node_wanted[i] = any;
        }
    }

    /// The walk with cell–cell expansions (3-D; a one-sided fast multipole
    /// method in the manner of Dehnen 2002, descending the sink tree): node
    /// `a` receives `local`, its ancestors' far field as a Taylor series about
    /// its centre of mass; `sources`, the source nodes its parent left
    /// undecided; and `ancestors`, the lists of nodes its ancestors' boxes
    /// accepted whole. Each source is, in turn:
    /// - accepted for a cell–cell expansion ([`Acceptance::accepts_cell`]):
    ///   its multipole joins the series ([`Local::add_source`]);
    /// - else, if it is larger than `a` and an inner node of this rank's
    ///   tree, opened: its children are tested in turn;
    /// - else, in a node of at most [`SHARED_LIST_SIZE`] particles whose box
    ///   the group test accepts it for, added to `a`'s list, which every
    ///   particle below sums ([`Self::far_at`]), as each group would have;
    /// - else left to `a`'s children.
    ///
    /// A group sums what it receives ([`Self::sum_group`]). Every particle's
    /// sum is a fixed sequence of operations, on any thread count. `out`
    /// holds the results of `a`'s slots.
    #[allow(clippy::too_many_arguments)]
    fn descend(
        &self,
        a: usize,
        local: Local,
        sources: &[u32],
        ancestors: &[&Interactions],
        out: &mut [(Vector<D>, f64)],
        ctx: &Descent<'_, D>,
    ) {
        if !self.node_wanted[a] {
            return;
        }
        let (node, shape) = (&self.nodes[a], &self.shapes[a]);
        if node.count as usize <= GROUP_SIZE || node.leaf {
            self.sum_group(a, &local, sources, ancestors, out, ctx);
            return;
        }
        let centre = to3(&node.com);
        let test = Acceptance::new(ctx.opening, ctx.g, ctx.support, self.node_a_min[a]);
        let mut local = local;
        let mut pending = sources.to_vec();
        let mut left = Vec::with_capacity(pending.len());
        let mut shared = Interactions::default();
        let box_centre: Vector<D> = std::array::from_fn(|k| 0.5 * (shape.lo[k] + shape.hi[k]));
        shared.clear(&box_centre);
        let (mut i, mut cells) = (0, 0);
        while i < pending.len() {
            let source = pending[i];
            i += 1;
            let (b, remote) = Source::split(source);
            let (other, other_shape) = if remote {
                (&self.remote.nodes[b], &self.remote.shapes[b])
            } else {
                (&self.nodes[b], &self.shapes[b])
            };
            if test.accepts_cell(node, other) {
                cells += 1;
                let c = to3(&other.com);
                local.add_source(
                    std::array::from_fn(|k| centre[k] - c[k]),
                    other.mass,
                    &quad3(&other_shape.quad),
                );
            } else if !(remote || other.leaf || other.b_max <= node.b_max) {
                // (an essential tree's nodes are never opened here: the
                // groups walk them as the other ranks sent them for)
                pending.extend(self.children(b).map(Source::local));
            } else if node.count as usize <= SHARED_LIST_SIZE
                && test.accepts(other, &shape.lo, &shape.hi)
            {
                shared.accept(other, &other_shape.quad);
            } else {
                left.push(source);
            }
        }
        shared.finish(D);
        self.count(0, 0, 0, cells);
        let mut below = ancestors.to_vec();
        if !shared.columns[D].is_empty() {
            below.push(&shared);
        }
        let children = self.children_with_slots(a, out);
        children.into_par_iter().for_each(|(c, out)| {
            let to = to3(&self.nodes[c].com);
            let shifted = local.shifted(std::array::from_fn(|k| to[k] - centre[k]));
            self.descend(c, shifted, &left, &below, out, ctx);
        });
    }

    /// [`Self::descend`] at group `a`: its list from the walk of `sources`
    /// ([`Self::interaction_list`]), then, for each wanted particle, that
    /// list, the `ancestors`' lists and the series `local` at its position.
    fn sum_group(
        &self,
        a: usize,
        local: &Local,
        sources: &[u32],
        ancestors: &[&Interactions],
        out: &mut [(Vector<D>, f64)],
        ctx: &Descent<'_, D>,
    ) {
        let node = &self.nodes[a];
        let centre = to3(&node.com);
        GROUP_LIST.with_borrow_mut(|list| {
            self.interaction_list(a, ctx.g, ctx.support, ctx.opening, sources, list);
            let start = node.start as usize;
            let active = |s: usize| ctx.wanted.is_none_or(|w| w[self.order[s] as usize]);
            let wanted = (start..start + out.len()).filter(|&s| active(s)).count();
            let nodes = list.nodes + ancestors.iter().map(|l| l.nodes).sum::<usize>();
            self.count(wanted, list.particles(), nodes, 0);
            for (k, o) in out.iter_mut().enumerate() {
                let s = start + k;
                if !active(s) {
                    continue;
                }
                let (mut acc, mut phi) = self.sum_at(s, ctx.support, list);
                for far in ancestors {
                    let (a, p) = self.far_at(s, far);
                    for k in 0..D {
                        acc[k] += a[k];
                    }
                    phi += p;
                }
                let x = to3(&self.pos[s]);
                let (grad, psi) = local.at(std::array::from_fn(|k| x[k] - centre[k]));
                for k in 0..D {
                    acc[k] = ctx.g * (acc[k] - grad[k]);
                }
                *o = (acc, ctx.g * (phi + psi));
            }
        });
    }
}

thread_local! {
    /// Each thread's group interaction list for [`Tree::descend`].
    static GROUP_LIST: std::cell::RefCell<Interactions> = std::cell::RefCell::default();
}

/// The first three components of a vector (D = 3 where it is called).
fn to3<const D: usize>(v: &Vector<D>) -> [f64; 3] {
    std::array::from_fn(|k| if k < D { v[k] } else { 0.0 })
}

/// A D = 3 quadrupole's six components (xx, xy, xz, yy, yz, zz).
fn quad3<const D: usize>(q: &[[f64; D]; D]) -> [f64; 6] {
    SYM2_COMPONENTS.map(|[a, b]| if a < D && b < D { q[a][b] } else { 0.0 })
}

/// The components of a symmetric 3 × 3 tensor, and the index of each (a, b).
const SYM2_COMPONENTS: [[usize; 2]; 6] = [[0, 0], [0, 1], [0, 2], [1, 1], [1, 2], [2, 2]];
const SYM2: [[usize; 3]; 3] = [[0, 1, 2], [1, 3, 4], [2, 4, 5]];

/// The components of a symmetric 3 × 3 × 3 tensor, and the index of each (a, b, c).
const SYM3_COMPONENTS: [[usize; 3]; 10] = [
    [0, 0, 0],
    [0, 0, 1],
    [0, 0, 2],
    [0, 1, 1],
    [0, 1, 2],
    [0, 2, 2],
    [1, 1, 1],
    [1, 1, 2],
    [1, 2, 2],
    [2, 2, 2],
];
const SYM3: [[[usize; 3]; 3]; 3] = sym3_table();

const fn sym3_table() -> [[[usize; 3]; 3]; 3] {
    let mut t = [[[0; 3]; 3]; 3];
    let mut c = 0;
    while c < 10 {
        let [a, b, d] = SYM3_COMPONENTS[c];
        // every permutation of (a, b, d)
        t[a][b][d] = c;
        t[a][d][b] = c;
        t[b][a][d] = c;
        t[b][d][a] = c;
        t[d][a][b] = c;
        t[d][b][a] = c;
        c += 1;
    }
    t
}

/// The far field of a node's accepted sources as a Taylor series about its
/// centre of mass, per unit G: ψ(c + δ) = ψ₀ + ψ₁·δ + ½ δᵀψ₂δ + ⅙ ψ₃[δ, δ, δ],
/// with φ = G ψ and a = −G ∇ψ. Sources enter with their monopole and
/// quadrupole; the series keeps every term of order n + k ≤ 3 (n the
/// source's multipole order, k the power of δ), so that the force error of
/// an accepted pair is of order G M (b_sink + b_source)³ / r⁵, the
/// octupole term of the tree's own nodes (Dehnen 2002, with p = 3).
#[derive(Clone, Copy, Debug, Default)]
struct Local {
    psi0: f64,
    psi1: [f64; 3],
    psi2: [f64; 6],
    psi3: [f64; 10],
}

impl Local {
    /// Adds a source of mass `mass` and traceless quadrupole `quad` (Q = Σ m
    /// (3 x xᵀ − x² I) about its centre of mass) at `r` = this centre minus
    /// the source's. With D_n the n-th derivatives of 1/r, D₁ = g₁ r,
    /// D₂ = g₂ r r + g₁ I, D₃ = g₃ r r r + g₂ (r ⊗ I, symmetrised), and
    /// g₀ = 1/r, g₁ = −1/r³, g₂ = 3/r⁵, g₃ = −15/r⁷:
    /// ψ₀ = −(M g₀ + ⅙ g₂ rᵀQr), ψ₁ = −(M g₁ r + ⅙ (g₃ rᵀQr r + 2 g₂ Q r)),
    /// ψ₂ = −M D₂, ψ₃ = −M D₃.
    #[inline(always)]
    fn add_source(&mut self, r: [f64; 3], mass: f64, quad: &[f64; 6]) {
        let [g0, g1, g2, g3] = radial_derivatives(r);
        let qr: [f64; 3] = std::array::from_fn(|a| (0..3).map(|b| quad[SYM2[a][b]] * r[b]).sum());
        let rqr = r[0] * qr[0] + r[1] * qr[1] + r[2] * qr[2];
        self.psi0 -= mass * g0 + g2 * rqr / 6.0;
        for k in 0..3 {
            self.psi1[k] -= mass * g1 * r[k] + (g3 * rqr * r[k] + 2.0 * g2 * qr[k]) / 6.0;
        }
        self.add_mass_derivatives(r, mass, [g1, g2, g3]);
    }

    /// [`Self::add_source`] for a point mass (no quadrupole).
    #[inline]
    fn add_point(&mut self, r: [f64; 3], mass: f64) {
        let [g0, g1, g2, g3] = radial_derivatives(r);
        self.psi0 -= mass * g0;
        for k in 0..3 {
            self.psi1[k] -= mass * g1 * r[k];
        }
        self.add_mass_derivatives(r, mass, [g1, g2, g3]);
    }

    /// The terms of a source's mass in the second and third orders: ψ₂ −= M D₂, ψ₃ −= M D₃.
    #[inline(always)]
    fn add_mass_derivatives(&mut self, r: [f64; 3], mass: f64, [g1, g2, g3]: [f64; 3]) {
        let delta = |a: usize, b: usize| if a == b { 1.0 } else { 0.0 };
        for (c, [k, l]) in SYM2_COMPONENTS.into_iter().enumerate() {
            self.psi2[c] -= mass * (g2 * r[k] * r[l] + g1 * delta(k, l));
        }
        for (c, [k, l, m]) in SYM3_COMPONENTS.into_iter().enumerate() {
            let ring = r[k] * delta(l, m) + r[l] * delta(k, m) + r[m] * delta(k, l);
            self.psi3[c] -= mass * (g3 * r[k] * r[l] * r[m] + g2 * ring);
        }
    }

    /// (∇ψ, ψ) at δ from the centre.
    #[inline]
    fn at(&self, d: [f64; 3]) -> ([f64; 3], f64) {
        let mut grad = self.psi1;
        let mut psi = self.psi0;
        for k in 0..3 {
            psi += self.psi1[k] * d[k];
            let mut second = 0.0;
            let mut third = 0.0;
            for l in 0..3 {
                second += self.psi2[SYM2[k][l]] * d[l];
                for m in 0..3 {
                    third += self.psi3[SYM3[k][l][m]] * d[l] * d[m];
                }
            }
            grad[k] += second + 0.5 * third;
            psi += d[k] * (0.5 * second + third / 6.0);
        }
        (grad, psi)
    }

    /// The same series about the centre moved by `s` (exact: it is a cubic).
    fn shifted(&self, s: [f64; 3]) -> Local {
        let (psi1, psi0) = self.at(s);
        let psi2 = std::array::from_fn(|c| {
            let [k, l] = SYM2_COMPONENTS[c];
            self.psi2[c] + (0..3).map(|m| self.psi3[SYM3[k][l][m]] * s[m]).sum::<f64>()
        });
        Local {
            psi0,
            psi1,
            psi2,
            psi3: self.psi3,
        }
    }
}

/// g₀ = 1/r, g₁ = −1/r³, g₂ = 3/r⁵, g₃ = −15/r⁷ at `r` ([`Local::add_source`]).
#[inline(always)]
fn radial_derivatives(r: [f64; 3]) -> [f64; 4] {
    let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    let inv_r2 = 1.0 / r2;
    let g0 = inv_r2.sqrt();
    let g1 = -g0 * inv_r2;
    let g2 = -3.0 * g1 * inv_r2;
    let g3 = -5.0 * g2 * inv_r2;
    [g0, g1, g2, g3]
}

/// Accepted nodes summed at once: the single-precision lanes of one AVX
/// register, or of two SSE registers ([`multipoles_sse`]).
const LANES: usize = 8;

/// The padding nodes' coordinates: far enough that their terms vanish, near
/// enough that r² stays finite in single precision.
const FAR_AWAY: f32 = 1e15;

/// Accepted nodes per single-precision partial sum: each partial sum is
/// added to the double-precision total after this many, which bounds the
/// rounding of the single-precision sums.
const NODES_PER_PARTIAL_SUM: usize = 64;

/// (acceleration, potential) per unit G at `x` (relative to the list's
/// origin) from the accepted nodes of `columns` ([`Interactions`]): the
/// monopole and quadrupole terms φ = −M/r − ½ rᵀQr/r⁵, a = −∇φ, in single
/// precision (the coordinates are relative to the group's centre, so r
/// keeps its relative precision), in partial sums of
/// [`NODES_PER_PARTIAL_SUM`] nodes added in double precision. Each step
/// is IEEE arithmetic (no approximate reciprocal), so the bits are the same
/// on every x86-64 machine.
#[inline]
fn multipoles<const D: usize>(x: &[f32; D], columns: &[Vec<f32>]) -> (Vector<D>, f64) {
    #[cfg(target_arch = "x86_64")]
    if D == 3 {
        let (a, phi) = multipoles_sse([x[0], x[1], x[2]], columns);
        return (std::array::from_fn(|k| a[k]), phi);
    }
    multipoles_scalar(x, columns)
}

/// [`multipoles`] one node at a time (any D, any machine).
fn multipoles_scalar<const D: usize>(x: &[f32; D], columns: &[Vec<f32>]) -> (Vector<D>, f64) {
    let (com, mass, quad) = (&columns[..D], &columns[D], &columns[D + 1..]);
    let (mut acc, mut phi) = ([0.0f64; D], 0.0f64);
    for chunk in (0..mass.len()).step_by(NODES_PER_PARTIAL_SUM) {
        let (mut part, mut part_phi) = ([0.0f32; D], 0.0f32);
        for c in chunk..(chunk + NODES_PER_PARTIAL_SUM).min(mass.len()) {
            let mut r = [0.0f32; D];
            for k in 0..D {
                r[k] = x[k] - com[k][c];
            }
            let r2: f32 = r.iter().map(|v| v * v).sum();
            let inv_r2 = 1.0 / r2;
            let inv_r = inv_r2.sqrt();
            let inv_r3 = inv_r * inv_r2;
            let inv_r5 = inv_r3 * inv_r2;
            let mut qr = [0.0f32; D];
            for a in 0..D {
                for b in 0..D {
                    qr[a] += quad[symmetric_index::<D>(a, b)][c] * r[b];
                }
            }
            let rqr: f32 = (0..D).map(|k| r[k] * qr[k]).sum();
            part_phi -= mass[c] * inv_r + 0.5 * rqr * inv_r5;
            let radial = mass[c] * inv_r3 + 2.5 * rqr * inv_r5 * inv_r2;
            for k in 0..D {
                part[k] += qr[k] * inv_r5 - radial * r[k];
            }
        }
        for k in 0..D {
            acc[k] += part[k] as f64;
        }
        phi += part_phi as f64;
    }
    (acc, phi)
}

/// The terms of the accepted nodes at index `i` of `columns` (pointers to
/// the ten columns of [`Interactions`]), one node per lane of a register,
/// added to the accumulators (`ax`, `ay`, `az`, `ph`): written once for SSE
/// and AVX registers, with the operations named by the caller, so that
/// both compute each lane with the same IEEE operations in the same order.
#[cfg(target_arch = "x86_64")]
macro_rules! multipole_lanes {
    ($v:ty, $load:ident, $set1:ident, $add:ident, $sub:ident, $mul:ident, $div:ident, $sqrt:ident,
     $columns:expr, $x:expr, $i:expr, $ax:ident, $ay:ident, $az:ident, $ph:ident) => {{
        let load = |k: usize| $load($columns[k].add($i));
        let rx = $sub($set1($x[0]), load(0));
        let ry = $sub($set1($x[1]), load(1));
        let rz = $sub($set1($x[2]), load(2));
        // a · (rx, ry, rz), lane by lane
        let dot_r = |a: $v, b: $v, c: $v| $add($add($mul(a, rx), $mul(b, ry)), $mul(c, rz));
        let r2 = dot_r(rx, ry, rz);
        let inv_r2 = $div($set1(1.0), r2);
        let inv_r = $sqrt(inv_r2);
        let inv_r3 = $mul(inv_r, inv_r2);
        let inv_r5 = $mul(inv_r3, inv_r2);
        let m = load(3);
        let (q0, q1, q2) = (load(4), load(5), load(6));
        let (q3, q4, q5) = (load(7), load(8), load(9));
        // Q r, with Q's components (xx, xy, xz, yy, yz, zz)
        let (qx, qy, qz) = (dot_r(q0, q1, q2), dot_r(q1, q3, q4), dot_r(q2, q4, q5));
        let rqr = dot_r(qx, qy, qz);
        $ph = $sub(
            $ph,
            $add($mul(m, inv_r), $mul($mul($set1(0.5), rqr), inv_r5)),
        );
        let radial = $add(
            $mul(m, inv_r3),
            $mul($mul($set1(2.5), rqr), $mul(inv_r5, inv_r2)),
        );
        $ax = $add($ax, $sub($mul(qx, inv_r5), $mul(radial, rx)));
        $ay = $add($ay, $sub($mul(qy, inv_r5), $mul(radial, ry)));
        $az = $add($az, $sub($mul(qz, inv_r5), $mul(radial, rz)));
    }};
}

/// [`multipoles`] in 3-D, [`LANES`] nodes at a time: in one AVX register
/// where the processor has AVX, else in two SSE registers (part of every
/// x86-64 processor: the portable build has them). Lane j sums the nodes
/// j, j + 8, j + 16, … of each partial sum in both, and the lanes are added
/// in the same order, so the bits are the same with and without AVX.
#[cfg(target_arch = "x86_64")]
fn multipoles_sse(x: [f32; 3], columns: &[Vec<f32>]) -> ([f64; 3], f64) {
    let n = columns[3].len();
    debug_assert!(columns.len() == 10 && n.is_multiple_of(LANES));
    debug_assert!(columns.iter().all(|c| c.len() == n));
    let columns: [*const f32; 10] = std::array::from_fn(|k| columns[k].as_ptr());
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX; the columns hold n floats, n a multiple of LANES
        unsafe { multipoles_avx(x, &columns, n) }
    } else {
        // SAFETY: SSE is part of x86-64; the columns hold n floats, n a multiple of LANES
        unsafe { multipoles_two_sse(x, &columns, n) }
    }
}

/// The lanes of a partial sum, added in order in double precision.
fn add_lanes(t: &[f32; LANES]) -> f64 {
    t.iter().map(|&a| a as f64).sum()
}

/// [`multipoles_sse`] in pairs of SSE registers.
///
/// # Safety
/// Each of `columns` points to `n` floats, and `n` is a multiple of [`LANES`].
#[cfg(target_arch = "x86_64")]
unsafe fn multipoles_two_sse(x: [f32; 3], columns: &[*const f32; 10], n: usize) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let lanes = |lo: __m128, hi: __m128| -> f64 {
        let mut t = [0.0f32; LANES];
        // SAFETY: `t` holds LANES = 2 × 4 floats
        unsafe {
            _mm_storeu_ps(t.as_mut_ptr(), lo);
            _mm_storeu_ps(t.as_mut_ptr().add(4), hi);
        }
        add_lanes(&t)
    };
    let (mut acc, mut phi) = ([0.0f64; 3], 0.0f64);
    let mut start = 0;
    while start < n {
        let end = (start + NODES_PER_PARTIAL_SUM).min(n);
        let zero = _mm_setzero_ps();
        let (mut ax, mut ay, mut az, mut ph) = (zero, zero, zero, zero);
        let (mut bx, mut by, mut bz, mut bh) = (zero, zero, zero, zero);
        let mut i = start;
        while i < end {
            multipole_lanes!(
                __m128,
                _mm_loadu_ps,
                _mm_set1_ps,
                _mm_add_ps,
                _mm_sub_ps,
                _mm_mul_ps,
                _mm_div_ps,
                _mm_sqrt_ps,
                columns,
                x,
                i,
                ax,
                ay,
                az,
                ph
            );
            multipole_lanes!(
                __m128,
                _mm_loadu_ps,
                _mm_set1_ps,
                _mm_add_ps,
                _mm_sub_ps,
                _mm_mul_ps,
                _mm_div_ps,
                _mm_sqrt_ps,
                columns,
                x,
                i + 4,
                bx,
                by,
                bz,
                bh
            );
            i += LANES;
        }
        acc[0] += lanes(ax, bx);
        acc[1] += lanes(ay, by);
        acc[2] += lanes(az, bz);
        phi += lanes(ph, bh);
        start = end;
    }
    (acc, phi)
}

/// [`multipoles_sse`] in AVX registers.
///
/// # Safety
/// The processor has AVX; each of `columns` points to `n` floats, and `n`
/// is a multiple of [`LANES`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn multipoles_avx(x: [f32; 3], columns: &[*const f32; 10], n: usize) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let lanes = |v: __m256| -> f64 {
        let mut t = [0.0f32; LANES];
        // SAFETY: `t` holds LANES = 8 floats
        unsafe { _mm256_storeu_ps(t.as_mut_ptr(), v) };
        add_lanes(&t)
    };
    let (mut acc, mut phi) = ([0.0f64; 3], 0.0f64);
    let mut start = 0;
    while start < n {
        let end = (start + NODES_PER_PARTIAL_SUM).min(n);
        let zero = _mm256_setzero_ps();
        let (mut ax, mut ay, mut az, mut ph) = (zero, zero, zero, zero);
        let mut i = start;
        while i < end {
            multipole_lanes!(
                __m256,
                _mm256_loadu_ps,
                _mm256_set1_ps,
                _mm256_add_ps,
                _mm256_sub_ps,
                _mm256_mul_ps,
                _mm256_div_ps,
                _mm256_sqrt_ps,
                columns,
                x,
                i,
                ax,
                ay,
                az,
                ph
            );
            i += LANES;
        }
        acc[0] += lanes(ax);
        acc[1] += lanes(ay);
        acc[2] += lanes(az);
        phi += lanes(ph);
        start = end;
    }
    (acc, phi)
}

/// The terms of the particles at index `i` of `columns` (pointers to the
/// four `near` columns of [`Interactions`]), one per lane, added to (`ax`,
/// `ay`, `az`, `ph`): Newtonian beyond the softening's support H (r² ≥
/// `h2`), the spline within it ([`softened`], in single precision, only where
/// a lane needs it); a pair at r = 0 gives nothing, and the expression is
/// the bit mask of those lanes. Written once for SSE and AVX, as
/// [`multipole_lanes`].
#[cfg(target_arch = "x86_64")]
macro_rules! particle_lanes {
    ($v:ty, $load:ident, $set1:ident, $add:ident, $sub:ident, $mul:ident, $div:ident, $sqrt:ident,
     $and:ident, $andnot:ident, $or:ident, $at_least:ident, $movemask:ident,
     $columns:expr, $x:expr, $h:expr, $i:expr, $ax:ident, $ay:ident, $az:ident, $ph:ident) => {{
        let load = |k: usize| $load($columns[k].add($i));
        let (h2, inv_h) = ($h * $h, 1.0 / $h);
        let rx = $sub($set1($x[0]), load(0));
        let ry = $sub($set1($x[1]), load(1));
        let rz = $sub($set1($x[2]), load(2));
        let r2 = $add($add($mul(rx, rx), $mul(ry, ry)), $mul(rz, rz));
        let far = $at_least(r2, $set1(h2));
        let one = $set1(1.0);
        let blend = |mask: $v, a: $v, b: $v| $or($and(mask, a), $andnot(mask, b));
        let inv_r = $sqrt($div(one, blend(far, r2, one)));
        let mass = load(3);
        let m_inv_r = $mul($and(far, mass), inv_r);
        let mut f = $mul(m_inv_r, $mul(inv_r, inv_r));
        let mut p = m_inv_r;
        let all = (1 << (std::mem::size_of::<$v>() / 4)) - 1;
        let mut at_zero = 0;
        if $movemask(far) != all {
            // within the support: the spline of Hernquist & Katz (1989), as
            // in `softened`, for 0 < u = r / H < 1 (0 < r² too: a pair at
            // r = 0, the particle itself, is the caller's)
            let apart = $at_least(r2, $set1(f32::MIN_POSITIVE));
            let inside = $andnot(far, apart);
            at_zero = !$movemask(apart) & all;
            let u = $mul($sqrt(blend(inside, r2, $set1(0.25 * h2))), $set1(inv_h));
            let (u2, inv_u) = ($mul(u, u), $div(one, u));
            let c = |v: f32| $set1(v);
            let f_inner = $add(
                c(32.0 / 3.0),
                $mul(u2, $add(c(-192.0 / 5.0), $mul(c(32.0), u))),
            );
            let p_inner = $add(
                c(-14.0 / 5.0),
                $mul(
                    u2,
                    $add(
                        c(16.0 / 3.0),
                        $mul(u2, $add(c(-48.0 / 5.0), $mul(c(32.0 / 5.0), u))),
                    ),
                ),
            );
            // the outer branch in w = 1 − u, where its terms do not cancel
            // (in u they do, 50-fold near u = 1)
            let w = $sub(one, u);
            let inv_u3 = $mul(inv_u, $mul(inv_u, inv_u));
            let f_outer = $sub(
                $add(
                    c(16.0 / 15.0),
                    $mul(
                        w,
                        $add(
                            c(16.0 / 5.0),
                            $mul(w, $add(c(32.0 / 5.0), $mul(w, c(32.0 / 3.0)))),
                        ),
                    ),
                ),
                $mul(c(1.0 / 15.0), inv_u3),
            );
            let k = c(-16.0 / 15.0);
            let p_outer = $add(
                $mul(c(1.0 / 15.0), inv_u),
                $add(
                    k,
                    $mul(
                        w,
                        $add(
                            k,
                            $mul(
                                w,
                                $add(
                                    k,
                                    $mul(w, $add(k, $mul(w, $add(k, $mul(w, c(32.0 / 15.0)))))),
                                ),
                            ),
                        ),
                    ),
                ),
            );
            let outer = $at_least(u, c(0.5));
            let m = $and(inside, mass);
            let h3 = inv_h * inv_h * inv_h;
            f = $add(f, $mul($mul(m, c(h3)), blend(outer, f_outer, f_inner)));
            // (the spline's φ is negative: it enters as −p)
            p = $sub(p, $mul($mul(m, c(inv_h)), blend(outer, p_outer, p_inner)));
        }
        $ph = $sub($ph, p);
        $ax = $sub($ax, $mul(f, rx));
        $ay = $sub($ay, $mul(f, ry));
        $az = $sub($az, $mul(f, rz));
        at_zero
    }};
}

/// (acceleration, potential) per unit G at `x` (relative to the columns'
/// origin) from the particles of `columns` (x, y, z, m; [`Interactions`]'s
/// `near`), softened with support `h` ([`particle_lanes`]), in single
/// precision, in partial sums of [`NODES_PER_PARTIAL_SUM`] added in double;
/// `at_zero(i)` hears of each particle i at r = 0, in order. In AVX
/// registers where the processor has them, else in pairs of SSE registers,
/// with the same bits.
#[cfg(target_arch = "x86_64")]
fn newtonian_sse(
    x: [f32; 3],
    h: f32,
    columns: &[Vec<f32>; 4],
    near: impl FnMut(usize),
) -> ([f64; 3], f64) {
    let n = columns[3].len();
    debug_assert!(n.is_multiple_of(LANES) && columns.iter().all(|c| c.len() == n));
    let columns: [*const f32; 4] = std::array::from_fn(|k| columns[k].as_ptr());
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX; the columns hold n floats, n a multiple of LANES
        unsafe { newtonian_avx(x, h, &columns, n, near) }
    } else {
        // SAFETY: SSE is part of x86-64; the columns hold n floats, n a multiple of LANES
        unsafe { newtonian_two_sse(x, h, &columns, n, near) }
    }
}

/// Calls `near(i + j)` for each bit j of `mask`, in order.
#[inline(always)]
fn each_lane(mut mask: i32, i: usize, near: &mut impl FnMut(usize)) {
    while mask != 0 {
        near(i + mask.trailing_zeros() as usize);
        mask &= mask - 1;
    }
}

/// [`newtonian_sse`] in pairs of SSE registers.
///
/// # Safety
/// Each of `columns` points to `n` floats, and `n` is a multiple of [`LANES`].
#[cfg(target_arch = "x86_64")]
unsafe fn newtonian_two_sse(
    x: [f32; 3],
    h: f32,
    columns: &[*const f32; 4],
    n: usize,
    mut near: impl FnMut(usize),
) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let lanes = |lo: __m128, hi: __m128| -> f64 {
        let mut t = [0.0f32; LANES];
        // SAFETY: `t` holds LANES = 2 × 4 floats
        unsafe {
            _mm_storeu_ps(t.as_mut_ptr(), lo);
            _mm_storeu_ps(t.as_mut_ptr().add(4), hi);
        }
        add_lanes(&t)
    };
    let (mut acc, mut phi) = ([0.0f64; 3], 0.0f64);
    let mut start = 0;
    while start < n {
        let end = (start + NODES_PER_PARTIAL_SUM).min(n);
        let zero = _mm_setzero_ps();
        let (mut ax, mut ay, mut az, mut ph) = (zero, zero, zero, zero);
        let (mut bx, mut by, mut bz, mut bh) = (zero, zero, zero, zero);
        let mut i = start;
        while i < end {
            let lo = particle_lanes!(
                __m128,
                _mm_loadu_ps,
                _mm_set1_ps,
                _mm_add_ps,
                _mm_sub_ps,
                _mm_mul_ps,
                _mm_div_ps,
                _mm_sqrt_ps,
                _mm_and_ps,
                _mm_andnot_ps,
                _mm_or_ps,
                _mm_cmpge_ps,
                _mm_movemask_ps,
                columns,
                x,
                h,
                i,
                ax,
                ay,
                az,
                ph
            );
            let hi = particle_lanes!(
                __m128,
                _mm_loadu_ps,
                _mm_set1_ps,
                _mm_add_ps,
                _mm_sub_ps,
                _mm_mul_ps,
                _mm_div_ps,
                _mm_sqrt_ps,
                _mm_and_ps,
                _mm_andnot_ps,
                _mm_or_ps,
                _mm_cmpge_ps,
                _mm_movemask_ps,
                columns,
                x,
                h,
                i + 4,
                bx,
                by,
                bz,
                bh
            );
            each_lane(lo | (hi << 4), i, &mut near);
            i += LANES;
        }
        acc[0] += lanes(ax, bx);
        acc[1] += lanes(ay, by);
        acc[2] += lanes(az, bz);
        phi += lanes(ph, bh);
        start = end;
    }
    (acc, phi)
}

/// r ≥ h lane by lane, in AVX registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn avx_at_least(
    a: std::arch::x86_64::__m256,
    b: std::arch::x86_64::__m256,
) -> std::arch::x86_64::__m256 {
    std::arch::x86_64::_mm256_cmp_ps::<{ std::arch::x86_64::_CMP_GE_OQ }>(a, b)
}

/// [`newtonian_sse`] in AVX registers.
///
/// # Safety
/// The processor has AVX; each of `columns` points to `n` floats, and `n`
/// is a multiple of [`LANES`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn newtonian_avx(
    x: [f32; 3],
    h: f32,
    columns: &[*const f32; 4],
    n: usize,
    mut near: impl FnMut(usize),
) -> ([f64; 3], f64) {
    use std::arch::x86_64::*;
    let lanes = |v: __m256| -> f64 {
        let mut t = [0.0f32; LANES];
        // SAFETY: `t` holds LANES = 8 floats
        unsafe { _mm256_storeu_ps(t.as_mut_ptr(), v) };
        add_lanes(&t)
    };
    let (mut acc, mut phi) = ([0.0f64; 3], 0.0f64);
    let mut start = 0;
    while start < n {
        let end = (start + NODES_PER_PARTIAL_SUM).min(n);
        let zero = _mm256_setzero_ps();
        let (mut ax, mut ay, mut az, mut ph) = (zero, zero, zero, zero);
        let mut i = start;
        while i < end {
            let mask = particle_lanes!(
                __m256,
                _mm256_loadu_ps,
                _mm256_set1_ps,
                _mm256_add_ps,
                _mm256_sub_ps,
                _mm256_mul_ps,
                _mm256_div_ps,
                _mm256_sqrt_ps,
                _mm256_and_ps,
                _mm256_andnot_ps,
                _mm256_or_ps,
                avx_at_least,
                _mm256_movemask_ps,
                columns,
                x,
                h,
                i,
                ax,
                ay,
                az,
                ph
            );
            each_lane(mask, i, &mut near);
            i += LANES;
        }
        acc[0] += lanes(ax);
        acc[1] += lanes(ay);
        acc[2] += lanes(az);
        phi += lanes(ph);
        start = end;
    }
    (acc, phi)
}

/// Adds to (`acc`, `phi`) per unit G at `x` the particles of `runs` (slots
/// of `pos` and `mass`), all but slot `skip` (the particle itself):
/// Newtonian beyond the softening (branch-free, so that it vectorises), then
/// the few pairs inside it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn add_particles<const D: usize>(
    x: &Vector<D>,
    skip: usize,
    pos: &[Vector<D>],
    mass: &[f64],
    runs: &[(u32, u32)],
    support: f64,
    acc: &mut Vector<D>,
    phi: &mut f64,
) {
    let h2 = support * support;
    let inv_support = 1.0 / support;
    for &(start, end) in runs {
        let (start, end) = (start as usize, end as usize);
        let mut near = false;
        for t in start..end {
            let mut r = [0.0; D];
            for k in 0..D {
                r[k] = x[k] - pos[t][k];
            }
            let r2 = dot(&r, &r);
            let far = r2 >= h2;
            near |= !far;
            let inv = 1.0 / (if far { r2 } else { 1.0 }).sqrt();
            let m = if far { mass[t] } else { 0.0 };
            *phi -= m * inv;
            let f = m * inv * inv * inv;
            for k in 0..D {
                acc[k] -= f * r[k];
            }
        }
        if near {
            for t in start..end {
                let r = sub(x, &pos[t]);
                let r2 = dot(&r, &r);
                if r2 >= h2 || t == skip {
                    continue;
                }
                let (f, p) = softened(r2, support, inv_support);
                *phi += mass[t] * p;
                for k in 0..D {
                    acc[k] -= mass[t] * f * r[k];
                }
            }
        }
    }
}

/// What a walk did with a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Verdict {
    /// used whole, by its multipole
    Whole,
    /// a leaf that was opened: its members are summed one by one
    OpenedLeaf,
    /// an inner node that was opened: the walk goes on into its children
    Opened,
}

/// Walks `nodes` (a forest in depth-first order, linked by `next`) from the
/// first root to the end: each node that `accepts` takes is used whole, each other node
/// is opened, and `visit(index, node, verdict)` hears of every node reached.
#[inline(always)]
fn walk_nodes<const D: usize>(
    nodes: &[Node<D>],
    accepts: impl Fn(&Node<D>) -> bool,
    visit: impl FnMut(usize, &Node<D>, Verdict),
) {
    walk_subtree(nodes, 0, nodes.len(), accepts, visit);
}

/// [`walk_nodes`] over the nodes `first..end` only (a subtree: `end` is
/// the first node's `next`, or the forest's length).
#[inline(always)]
fn walk_subtree<const D: usize>(
    nodes: &[Node<D>],
    first: usize,
    end: usize,
    accepts: impl Fn(&Node<D>) -> bool,
    mut visit: impl FnMut(usize, &Node<D>, Verdict),
) {
    let mut i = first;
    while i < end {
        let node = &nodes[i];
        if accepts(node) {
            visit(i, node, Verdict::Whole);
            i = node.next as usize;
        } else if node.leaf {
            visit(i, node, Verdict::OpenedLeaf);
            i = node.next as usize;
        } else {
            visit(i, node, Verdict::Opened);
            i += 1;
        }
    }
}

/// One opening test, for the particles in a box: whether a node is used
/// whole for them ([`Opening`]).
#[derive(Clone, Copy, Debug)]
struct Acceptance {
    /// 1/θ²: the geometric bound d_min² > b_max² / θ²
    inv_theta2: f64,
    /// α |a| / G of the relative criterion (0: the geometric test alone)
    tolerance: f64,
    /// H_ε: d_min > b_max + H_ε
    support: f64,
}

impl Acceptance {
    /// The test for particles whose smallest previous |a| is `a_min` (for
    /// the relative criterion; 0 or not finite: none, the geometric test).
    fn new<const D: usize>(opening: Opening<'_, D>, g: f64, support: f64, a_min: f64) -> Self {
        let geometric = |theta: f64| Acceptance {
            inv_theta2: 1.0 / (theta * theta),
            tolerance: 0.0,
            support,
        };
        match opening {
            Opening::Geometric(theta) => geometric(theta),
            Opening::Relative { alpha, theta, .. } => {
                if a_min > 0.0 && a_min.is_finite() {
                    Acceptance {
                        inv_theta2: 1.0 / (RELATIVE_THETA_MAX * RELATIVE_THETA_MAX),
                        tolerance: alpha * a_min / g,
                        support,
                    }
                } else {
                    geometric(theta)
                }
            }
        }
    }

    /// Whether `node` is used whole for the box `lo..hi`. The test only
    /// gets easier for a box inside this one, or with a larger tolerance.
    #[inline(always)]
    fn accepts<const D: usize>(&self, node: &Node<D>, lo: &Vector<D>, hi: &Vector<D>) -> bool {
        // the distance from the node's centre of mass to the box
        let mut d2 = 0.0;
        for k in 0..D {
            let e = (lo[k] - node.com[k]).max(node.com[k] - hi[k]).max(0.0);
            d2 += e * e;
        }
        let outside = node.b_max + self.support;
        let b2 = node.b_max * node.b_max;
        let mut accept = d2 > b2 * self.inv_theta2 && d2 > outside * outside;
        if self.tolerance > 0.0 {
            accept &= node.mass * b2 * node.b_max <= self.tolerance * d2 * d2 * d2.sqrt();
        }
        accept
    }
}

impl Acceptance {
    /// Whether `source` is used whole, by its multipole, for every particle
    /// of `sink` through a cell–cell expansion ([`Local`]): with r the
    /// distance between their centres of mass and s = b_sink + b_source,
    /// r > s / θ and r > s + H_ε (no pair within the softening), and for the
    /// relative criterion G M s³ / d⁵ ≤ α |a| with d = r − b_sink (the
    /// series' error term, from the sink's nearest member, as the group
    /// test's d_min; with d = r the errors were twice the tree's at the same
    /// α, measured on a Plummer sphere).
    #[inline(always)]
    fn accepts_cell<const D: usize>(&self, sink: &Node<D>, source: &Node<D>) -> bool {
        let d = sub(&sink.com, &source.com);
        let r2 = dot(&d, &d);
        let s = sink.b_max + source.b_max;
        let outside = s + self.support;
        let mut accept = r2 > s * s * self.inv_theta2 && r2 > outside * outside;
        if self.tolerance > 0.0 {
            // the distance from the sink's members to the source's centre,
            // as the group test's d_min
            let d = r2.sqrt() - sink.b_max;
            accept &= d > 0.0 && source.mass * s * s * s <= self.tolerance * d.powi(5);
        }
        accept
    }
}

/// Particles per export box: the boxes a rank asks the others for are its
/// tree's nodes of at most max(this, n / [`EXPORT_BOX_SHARE`]) of its n
/// particles whose parent has more.
const EXPORT_BOX_SIZE: usize = 256;

/// Above 256 × this many particles, a rank's export boxes grow with its
/// particles, so that their number stops growing (every rank gathers every
/// rank's boxes): a few times this many, however many particles it holds.
const EXPORT_BOX_SHARE: usize = 512;

/// Words per export box: lo (D), hi (D), whether a member lacks a positive
/// finite previous |a|, and the smallest positive one (0: none).
const fn box_words(dim: usize) -> usize {
    2 * dim + 2
}

/// Words per node of an essential tree: centre of mass (D), mass, the
/// quadrupole's D(D+1)/2 components, b_max, `next` within the tree, and
/// the members sent (−1: none, used whole; 0: an opened inner node).
const fn node_words(dim: usize) -> usize {
    dim + 1 + dim * (dim + 1) / 2 + 3
}

/// The nodes of a walk: a node used whole for some box (bit 0), or opened (bit 1).
const MARK_WHOLE: u8 = 1;
const MARK_OPENED: u8 = 2;

/// Other ranks' local essential trees: their nodes in depth-first order,
/// one tree after another (each root's `next` is the following root), and
/// the members of their opened leaves.
#[derive(Default)]
struct Forest<const D: usize> {
    nodes: Vec<Node<D>>,
    shapes: Vec<Shape<D>>,
    pos: Vec<Vector<D>>,
    mass: Vec<f64>,
}

impl<const D: usize> Forest<D> {
    fn clear(&mut self) {
        self.nodes.clear();
        self.shapes.clear();
        self.pos.clear();
        self.mass.clear();
    }
}

impl<const D: usize> Tree<D> {
    /// Self-gravity over several ranks: sends every other rank the part of
    /// this rank's tree its particles need, a *local essential tree*
    /// (Salmon 1991; Warren & Salmon 1993), and receives theirs, for the next
    /// [`Self::walk`] to use beside the local tree. Each rank asks for its
    /// export boxes (the nodes of at most [`EXPORT_BOX_SIZE`] particles, more
    /// on a rank of many, with one to be computed); the others walk their trees against each box with
    /// a test no group inside it can fail where the box passes, and send
    /// every node a box reached: a node every box used whole as its
    /// multipole only, an opened leaf with its particles. The walk then
    /// treats those trees as it treats its own. Call between [`Self::build`]
    /// and [`Self::walk`], with the same `opening` and `wanted`, on every
    /// rank; on one rank it does nothing.
    #[allow(clippy::too_many_arguments)]
    pub fn share(
        &mut self,
        comm: &dyn Comm,
        pool: &rayon::ThreadPool,
        g: f64,
        softening: f64,
        opening: Opening<'_, D>,
        wanted: Option<&[bool]>,
    ) {
        self.remote.clear();
        if !comm.is_parallel() {
            return;
        }
        let support = SPLINE_SUPPORT_PER_SOFTENING * softening;
        let mine = self.export_boxes(opening, wanted);
        let counts = comm.gather_all(&[(mine.len() / box_words(D)) as f64]);
        let boxes = comm.gather_all(&mine);
        let me = comm.rank();
        let mut send = vec![Vec::new(); comm.size()];
        let mut at = 0;
        for (r, &c) in counts.iter().enumerate() {
            let words = &boxes[at..at + c as usize * box_words(D)];
            at += words.len();
            if r != me {
                send[r] = pool.install(|| self.essential_tree(words, opening, g, support));
            }
        }
        let (mut recv, mut sizes) = (Vec::new(), Vec::new());
        comm.exchange(&send, &mut recv, &mut sizes);
        self.import(&recv, &sizes);
    }

    /// This rank's export boxes (those with a `wanted` member), as words.
    fn export_boxes(&self, opening: Opening<'_, D>, wanted: Option<&[bool]>) -> Vec<f64> {
        let box_size = EXPORT_BOX_SIZE.max(self.order.len() / EXPORT_BOX_SHARE);
        let mut words = Vec::new();
        let mut i = 0;
        while i < self.nodes.len() {
            let (i_node, node) = (i, &self.nodes[i]);
            if node.count as usize > box_size && !node.leaf {
                i += 1;
                continue;
            }
            i = node.next as usize;
            let members = &self.order[node.start as usize..(node.start + node.count) as usize];
            if !wanted.is_none_or(|w| members.iter().any(|&m| w[m as usize])) {
                continue;
            }
            // the groups' |a| (`interaction_list`): none smaller than the
            // smallest positive one, and a member without one makes a group
            // fall back to the geometric test
            let (mut lacking, mut smallest) = (false, f64::INFINITY);
            if let Opening::Relative { previous, .. } = opening {
                for &m in members {
                    let a2 = dot(&previous[m as usize], &previous[m as usize]);
                    if a2 > 0.0 && a2.is_finite() {
                        smallest = smallest.min(a2);
                    } else {
                        lacking = true;
                    }
                }
            }
            words.extend_from_slice(&self.shapes[i_node].lo);
            words.extend_from_slice(&self.shapes[i_node].hi);
            words.push(if lacking { 1.0 } else { 0.0 });
            words.push(if smallest.is_finite() {
                smallest.sqrt()
            } else {
                0.0
            });
        }
        words
    }

    /// The essential tree for another rank's export boxes `boxes` (words of
    /// [`Self::export_boxes`]), as words: [nodes, particles], then the nodes
    /// ([`node_words`]), then each sent particle's position and mass.
    fn essential_tree(
        &self,
        boxes: &[f64],
        opening: Opening<'_, D>,
        g: f64,
        support: f64,
    ) -> Vec<f64> {
        let nodes = &self.nodes;
        let bw = box_words(D);
        // every node some box reached, and how (the same marks on any thread count)
        let marks = (0..boxes.len() / bw)
            .into_par_iter()
            .fold(
                || vec![0u8; nodes.len()],
                |mut marks, b| {
                    let w = &boxes[b * bw..(b + 1) * bw];
                    let lo: Vector<D> = std::array::from_fn(|k| w[k]);
                    let hi: Vector<D> = std::array::from_fn(|k| w[D + k]);
                    let (lacking, smallest) = (w[2 * D] != 0.0, w[2 * D + 1]);
                    // every group in the box passes both tests where the box does:
                    // the geometric one (a group lacking |a|), the relative one at
                    // the box's smallest |a| (the others)
                    let geometric = (lacking || smallest == 0.0)
                        .then(|| Acceptance::new(opening, g, support, 0.0));
                    let relative =
                        (smallest > 0.0).then(|| Acceptance::new(opening, g, support, smallest));
                    let tests = [geometric, relative];
                    let accepts =
                        |node: &Node<D>| tests.iter().flatten().all(|t| t.accepts(node, &lo, &hi));
                    walk_nodes(nodes, accepts, |i, _, verdict| {
                        marks[i] |= if verdict == Verdict::Whole {
                            MARK_WHOLE
                        } else {
                            MARK_OPENED
                        };
                    });
                    marks
                },
            )
            .reduce(
                || vec![0u8; nodes.len()],
                |mut a, b| {
                    for (x, y) in a.iter_mut().zip(b) {
                        *x |= y;
                    }
                    a
                },
            );
        // the nodes sent: those reached under opened nodes (an opened inner
        // node's children were all reached by the box that opened it)
        let sent = |i: usize| marks[i] != 0;
        let descends = |i: usize| marks[i] & MARK_OPENED != 0 && !nodes[i].leaf;
        let mut before = vec![0u32; nodes.len() + 1];
        let mut i = 0;
        while i < nodes.len() {
            let next = if descends(i) {
                i + 1
            } else {
                nodes[i].next as usize
            };
            let counted = before[i] + sent(i) as u32;
            before[i + 1..=next].fill(counted);
            i = next;
        }
        let n_sent = before[nodes.len()] as usize;
        let mut words = vec![n_sent as f64, 0.0];
        words.reserve(n_sent * node_words(D));
        let mut particles = Vec::new();
        let mut i = 0;
        while i < nodes.len() {
            let node = &nodes[i];
            let next = if descends(i) {
                i + 1
            } else {
                node.next as usize
            };
            if sent(i) {
                words.extend_from_slice(&node.com);
                words.push(node.mass);
                for a in 0..D {
                    for b in a..D {
                        words.push(self.shapes[i].quad[a][b]);
                    }
                }
                words.push(node.b_max);
                words.push(before[node.next as usize] as f64);
                let members = if marks[i] & MARK_OPENED == 0 {
                    -1.0
                } else if node.leaf {
                    for s in node.start as usize..(node.start + node.count) as usize {
                        particles.extend_from_slice(&self.pos[s]);
                        particles.push(self.mass[s]);
                    }
                    node.count as f64
                } else {
                    0.0
                };
                words.push(members);
            }
            i = next;
        }
        words[1] = (particles.len() / (D + 1)) as f64;
        words.extend_from_slice(&particles);
        words
    }

    /// Appends the essential trees in `recv` (`sizes[r]` words from rank r,
    /// as [`Self::essential_tree`] wrote them) to the forest, in rank order.
    fn import(&mut self, recv: &[f64], sizes: &[usize]) {
        let forest = &mut self.remote;
        let nw = node_words(D);
        let mut at = 0;
        for &size in sizes {
            let message = &recv[at..at + size];
            at += size;
            if message.is_empty() {
                continue;
            }
            let (n_nodes, n_particles) = (message[0] as usize, message[1] as usize);
            let (node_base, mut slot) = (forest.nodes.len() as u32, forest.pos.len() as u32);
            for w in message[2..2 + n_nodes * nw].chunks_exact(nw) {
                let com: Vector<D> = std::array::from_fn(|k| w[k]);
                let mut quad = [[0.0; D]; D];
                let mut c = D + 1;
                for a in 0..D {
                    for b in a..D {
                        (quad[a][b], quad[b][a]) = (w[c], w[c]);
                        c += 1;
                    }
                }
                let (b_max, next, members) = (w[c], w[c + 1] as u32, w[c + 2]);
                let count = members.max(0.0) as u32;
                forest.shapes.push(Shape {
                    quad,
                    lo: com,
                    hi: com,
                });
                forest.nodes.push(Node {
                    com,
                    mass: w[D],
                    b_max,
                    start: slot,
                    count,
                    next: node_base + next,
                    leaf: members != 0.0,
                    whole: members < 0.0,
                });
                slot += count;
            }
            let start = 2 + n_nodes * nw;
            for w in message[start..start + n_particles * (D + 1)].chunks_exact(D + 1) {
                forest.pos.push(std::array::from_fn(|k| w[k]));
                forest.mass.push(w[D]);
            }
        }
    }
}

/// The index of the quadrupole's (a, b) component among the D(D+1)/2 it stores.
#[inline(always)]
const fn symmetric_index<const D: usize>(a: usize, b: usize) -> usize {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    // rows of the upper triangle: row lo starts after D + (D-1) + ... entries
    lo * D - lo * (lo + 1) / 2 + hi
}

/// One group's interaction list, kept per thread between groups.
#[derive(Default)]
struct Interactions {
    /// the accepted nodes by column, in single precision: D coordinates of
    /// the centre of mass relative to `origin`, the mass, then the D(D+1)/2
    /// quadrupole components; padded to a multiple of [`LANES`] with
    /// massless nodes far away
    columns: Vec<Vec<f32>>,
    /// the group's centre, the origin of `columns`' coordinates
    origin: Vec<f64>,
    /// the opened leaves as runs of slots `start..end`
    runs: Vec<(u32, u32)>,
    /// the same in the other ranks' essential trees (slots of [`Forest::pos`])
    remote_runs: Vec<(u32, u32)>,
    /// in 3-D, the opened leaves' particles by column, in single precision:
    /// x, y, z relative to `origin` and the mass, padded like `columns`
    /// ([`Tree::gather_particles`])
    near: [Vec<f32>; 4],
    /// the particle of each entry of `near` ([`Source`]: a slot of this
    /// rank's tree or of [`Forest::pos`])
    near_source: Vec<u32>,
    /// how many nodes `columns` holds, before the padding
    nodes: usize,
}

impl Interactions {
    fn clear(&mut self, origin: &[f64]) {
        let dim = origin.len();
        self.columns
            .resize_with(dim + 1 + dim * (dim + 1) / 2, Vec::new);
        for c in &mut self.columns {
            c.clear();
        }
        self.origin.clear();
        self.origin.extend_from_slice(origin);
        self.runs.clear();
        self.remote_runs.clear();
        for c in &mut self.near {
            c.clear();
        }
        self.near_source.clear();
        self.nodes = 0;
    }

    /// How many particles the opened leaves hold.
    fn particles(&self) -> usize {
        let len = |runs: &[(u32, u32)]| runs.iter().map(|&(a, b)| (b - a) as usize).sum::<usize>();
        len(&self.runs) + len(&self.remote_runs)
    }

    fn accept<const D: usize>(&mut self, node: &Node<D>, quad: &[[f64; D]; D]) {
        self.nodes += 1;
        for k in 0..D {
            self.columns[k].push((node.com[k] - self.origin[k]) as f32);
        }
        self.columns[D].push(node.mass as f32);
        for a in 0..D {
            for b in a..D {
                self.columns[D + 1 + symmetric_index::<D>(a, b)].push(quad[a][b] as f32);
            }
        }
    }

    /// Pads the accepted nodes to a multiple of [`LANES`]: massless nodes
    /// at a distance where every term is 0 (and none is a NaN).
    fn finish(&mut self, dim: usize) {
        while !self.columns[dim].len().is_multiple_of(LANES) {
            for (k, c) in self.columns.iter_mut().enumerate() {
                c.push(if k < dim { FAR_AWAY } else { 0.0 });
            }
        }
    }

    fn open(&mut self, start: u32, count: u32) {
        push_run(&mut self.runs, start, count);
    }

    fn open_remote(&mut self, start: u32, count: u32) {
        push_run(&mut self.remote_runs, start, count);
    }
}

/// A node a walk sums, as one word: the index of a node of this rank's
/// tree, or, with [`Source::REMOTE`] set, of the other ranks' essential trees.
struct Source;

impl Source {
    const REMOTE: u32 = 1 << 31;

    fn local(i: usize) -> u32 {
        i as u32
    }

    fn remote(i: usize) -> u32 {
        i as u32 | Self::REMOTE
    }

    /// (index, whether in the essential trees)
    fn split(source: u32) -> (usize, bool) {
        (
            (source & !Self::REMOTE) as usize,
            source & Self::REMOTE != 0,
        )
    }
}

/// The smallest |a| of `previous` over `members` (0 if one has none).
fn smallest_acceleration<const D: usize>(previous: &[Vector<D>], members: &[u32]) -> f64 {
    members
        .iter()
        .fold(f64::INFINITY, |a, &i| {
            let p = &previous[i as usize];
            a.min(dot(p, p))
        })
        .sqrt()
}

/// Appends the slots `start..start + count` to `runs`, merged with the last
/// run where they follow it.
fn push_run(runs: &mut Vec<(u32, u32)>, start: u32, count: u32) {
    match runs.last_mut() {
        Some(last) if last.1 == start => last.1 += count,
        _ => runs.push((start, start + count)),
    }
}

/// Adds m (3 d dᵀ − d² I) to `quad`.
#[inline]
fn add_quadrupole<const D: usize>(quad: &mut [[f64; D]; D], m: f64, d: &Vector<D>) {
    let d2 = dot(d, d);
    for a in 0..D {
        for b in 0..D {
            quad[a][b] += m * 3.0 * d[a] * d[b];
        }
        quad[a][a] -= m * d2;
    }
}

/// The softened accelerations and potentials by direct summation over every
/// pair (O(N²); the reference the tree is measured against), in parallel.
pub fn direct_sum<const D: usize>(
    positions: &[Vector<D>],
    masses: &[f64],
    g: f64,
    softening: f64,
) -> Vec<(Vector<D>, f64)> {
    let support = SPLINE_SUPPORT_PER_SOFTENING * softening;
    let inv_support = 1.0 / support;
    positions
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            let (mut acc, mut phi) = ([0.0; D], 0.0);
            for (j, y) in positions.iter().enumerate() {
                if j == i {
                    continue;
                }
                let r = sub(x, y);
                let (f, p) = softened(dot(&r, &r), support, inv_support);
                phi += masses[j] * p;
                for k in 0..D {
                    acc[k] -= masses[j] * f * r[k];
                }
            }
            for a in acc.iter_mut() {
                *a *= g;
            }
            (acc, g * phi)
        })
        .collect()
}

/// One measured evaluation of the field ([`field`]).
pub struct MeasuredField<const D: usize> {
    /// (acceleration, potential) per particle
    pub field: Vec<(Vector<D>, f64)>,
    /// wall-clock seconds of the build and the walk
    pub seconds: f64,
    /// the terms summed (by direct summation: n² particle pairs)
    pub counts: InteractionCounts,
}

/// The field of `positions` with `masses` by the tree at opening angle
/// `theta` (0: by [`direct_sum`]), or with `relative` = (α, previous
/// accelerations) by the relative criterion, summed by `method`
/// ([`Tree::method`]); on `threads` threads (0: all cores).
#[allow(clippy::too_many_arguments)]
pub fn field<const D: usize>(
    positions: &[Vector<D>],
    masses: &[f64],
    g: f64,
    softening: f64,
    theta: f64,
    relative: Option<(f64, &[Vector<D>])>,
    method: Method,
    threads: usize,
) -> crate::Result<MeasuredField<D>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| crate::Error::invalid(format!("cannot start {threads} threads: {e}")))?;
    Ok(pool.install(|| {
        let clock = std::time::Instant::now();
        let (out, counts) = if theta == 0.0 {
            let n = positions.len() as u64;
            let counts = InteractionCounts {
                particle_particle: n * n,
                ..InteractionCounts::default()
            };
            (direct_sum(positions, masses, g, softening), counts)
        } else {
            let mut out = vec![([0.0; D], 0.0); positions.len()];
            let mut tree = Tree {
                method,
                ..Tree::default()
            };
            tree.build(positions, masses);
            let opening = match relative {
                Some((alpha, previous)) => Opening::Relative {
                    alpha,
                    previous,
                    theta,
                },
                None => Opening::Geometric(theta),
            };
            tree.walk(g, softening, opening, None);
            tree.for_each_result(None, |i, a, p| out[i] = (*a, p));
            (out, tree.interactions())
        };
        MeasuredField {
            field: out,
            seconds: clock.elapsed().as_secs_f64(),
            counts,
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// n points of a Plummer sphere (scale 1, mass 1), by inverting its mass profile.
    fn plummer(n: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rnd = crate::test_uniforms(seed);
        let pos = (0..n)
            .map(|_| {
                let f = 0.999 * rnd() + 1e-6;
                let r = (f.powf(-2.0 / 3.0) - 1.0).powf(-0.5);
                let z = 2.0 * rnd() - 1.0;
                let ph = 2.0 * std::f64::consts::PI * rnd();
                let s = (1.0 - z * z).sqrt();
                [r * s * ph.cos(), r * s * ph.sin(), r * z]
            })
            .collect();
        (pos, vec![1.0 / n as f64; n])
    }

    #[test]
    fn the_softened_law_is_continuous_and_its_force_is_the_potentials_derivative() {
        let (h, ih) = (0.7, 1.0 / 0.7);
        for u in [1e-3, 0.1, 0.3, 0.49, 0.5, 0.51, 0.8, 0.999, 1.0, 1.5] {
            let r = u * h;
            let (f, _) = softened(r * r, h, ih);
            // dφ/dr = f r, by a central difference
            let e = 1e-6;
            let (_, pp) = softened((r + e) * (r + e), h, ih);
            let (_, pm) = softened((r - e) * (r - e), h, ih);
            let dphi = (pp - pm) / (2.0 * e);
            assert!(
                (dphi - f * r).abs() < 1e-6 * (f * r).abs().max(1.0),
                "u {u}: {dphi} vs {}",
                f * r
            );
        }
        // Newtonian outside the support, -1/ε at the centre (ε = H / 2.8)
        let (f, p) = softened(4.0 * h * h, h, ih);
        assert!((f - 1.0 / (8.0 * h * h * h)).abs() < 1e-15 && (p + 0.5 / h).abs() < 1e-15);
        let (_, p0) = softened(0.0, h, ih);
        assert!((p0 + SPLINE_SUPPORT_PER_SOFTENING / h).abs() < 1e-14);
        for u in [0.5, 1.0] {
            let below = softened((u * h * (1.0 - 1e-12)).powi(2), h, ih);
            let above = softened((u * h * (1.0 + 1e-12)).powi(2), h, ih);
            assert!((below.0 - above.0).abs() < 1e-9 * below.0 && (below.1 - above.1).abs() < 1e-9);
        }
    }

    /// An opening criterion of the tests: geometric (θ), or relative (α, θ)
    /// against the exact field.
    #[derive(Clone, Copy)]
    enum Criterion {
        Geometric(f64),
        Relative(f64, f64),
    }

    /// Relative force errors |a_tree - a_direct| / |a_direct| over n Plummer
    /// particles, with the tree walked by `criterion`; and both fields.
    #[allow(clippy::type_complexity)]
    fn force_errors(
        n: usize,
        criterion: Criterion,
        method: Method,
    ) -> (Vec<f64>, Vec<(Vector<3>, f64)>, Vec<(Vector<3>, f64)>) {
        let (pos, mass) = plummer(n, 7);
        let eps = 0.01;
        let exact = direct_sum(&pos, &mass, 1.0, eps);
        let previous: Vec<Vector<3>> = exact.iter().map(|e| e.0).collect();
        let mut tree = Tree {
            method,
            ..Tree::default()
        };
        tree.build(&pos, &mass);
        let opening = match criterion {
            Criterion::Geometric(theta) => Opening::Geometric(theta),
            Criterion::Relative(alpha, theta) => Opening::Relative {
                alpha,
                previous: &previous,
                theta,
            },
        };
        tree.walk(1.0, eps, opening, None);
        let mut got = vec![([0.0; 3], 0.0); n];
        tree.for_each_result(None, |i, a, p| got[i] = (*a, p));
        (relative_errors(&got, &exact), got, exact)
    }

    /// |a - a_exact| / |a_exact| at each particle.
    fn relative_errors(got: &[(Vector<3>, f64)], exact: &[(Vector<3>, f64)]) -> Vec<f64> {
        got.iter()
            .zip(exact)
            .map(|(g, e)| {
                let d = sub(&g.0, &e.0);
                (dot(&d, &d) / dot(&e.0, &e.0)).sqrt()
            })
            .collect()
    }

    /// The monopole and quadrupole field per unit G (φ, a) at `r` from the source.
    fn multipole_at(r: [f64; 3], mass: f64, q: &[f64; 6]) -> ([f64; 3], f64) {
        let r2 = dot(&r, &r);
        let inv_r = 1.0 / r2.sqrt();
        let qr: [f64; 3] = std::array::from_fn(|a| (0..3).map(|b| q[SYM2[a][b]] * r[b]).sum());
        let rqr = dot(&r, &qr);
        let (i3, i5, i7) = (inv_r.powi(3), inv_r.powi(5), inv_r.powi(7));
        let phi = -mass * inv_r - 0.5 * rqr * i5;
        let a = std::array::from_fn(|k| -mass * i3 * r[k] + qr[k] * i5 - 2.5 * rqr * i7 * r[k]);
        (a, phi)
    }

    #[test]
    fn the_local_expansion_is_the_multipole_field_to_third_order_and_shifts_exactly() {
        let mass = 2.0;
        let q = [0.3, -0.1, 0.05, -0.2, 0.08, -0.1]; // traceless: 0.3 - 0.2 - 0.1
        let centre = [3.0, -1.0, 2.0]; // the sink's centre, relative to the source
        let mut local = Local::default();
        local.add_source(centre, mass, &q);
        // the series at the centre is the field there
        let (grad, psi) = local.at([0.0; 3]);
        let (a, phi) = multipole_at(centre, mass, &q);
        assert!((psi - phi).abs() < 1e-14 && (0..3).all(|k| (grad[k] + a[k]).abs() < 1e-14));
        // off the centre, the monopole's error is of fourth order in the
        // potential and third in the force; the quadrupole's of second and
        // first, but it is (b / r)² smaller
        let direction = [0.6, -0.48, 0.64];
        let errors = |eps: f64| {
            let d: [f64; 3] = std::array::from_fn(|k| eps * direction[k]);
            let (grad, psi) = local.at(d);
            let (a, phi) = multipole_at(std::array::from_fn(|k| centre[k] + d[k]), mass, &[0.0; 6]);
            let (aq, phiq) = multipole_at(std::array::from_fn(|k| centre[k] + d[k]), 0.0, &q);
            let force: f64 = (0..3)
                .map(|k| (grad[k] + a[k] + aq[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            (force, (psi - phi - phiq).abs())
        };
        let mut last = errors(0.2);
        for eps in [0.1, 0.05] {
            let now = errors(eps);
            // the quadrupole's first-order term dominates at small δ; the
            // monopole's must still have fallen by 8 or more per halving
            assert!(
                now.0 < last.0 / 1.9 && now.1 < last.1 / 3.9,
                "{eps}: {now:?} after {last:?}"
            );
            last = now;
        }
        // the monopole alone: third order in the force, fourth in φ
        let mut mono = Local::default();
        mono.add_source(centre, mass, &[0.0; 6]);
        let mono_errors = |eps: f64| {
            let d: [f64; 3] = std::array::from_fn(|k| eps * direction[k]);
            let (grad, psi) = mono.at(d);
            let (a, phi) = multipole_at(std::array::from_fn(|k| centre[k] + d[k]), mass, &[0.0; 6]);
            let force: f64 = (0..3).map(|k| (grad[k] + a[k]).powi(2)).sum::<f64>().sqrt();
            (force, (psi - phi).abs())
        };
        let (f1, p1) = mono_errors(0.1);
        let (f2, p2) = mono_errors(0.05);
        assert!(
            f1 / f2 > 7.0 && f1 / f2 < 9.0 && p1 / p2 > 14.0 && p1 / p2 < 18.0,
            "{f1} {f2} {p1} {p2}"
        );
        // shifting is exact: the series about c + s at δ is the series about c at s + δ
        let s = [0.3, 0.1, -0.2];
        let d = [0.05, -0.07, 0.02];
        let (g1, p1) = local.shifted(s).at(d);
        let (g2, p2) = local.at(std::array::from_fn(|k| s[k] + d[k]));
        assert!((p1 - p2).abs() < 1e-13 && (0..3).all(|k| (g1[k] - g2[k]).abs() < 1e-13));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_accepted_nodes_give_the_same_bits_with_and_without_avx() {
        let mut rnd = crate::test_uniforms(3);
        let n = 3 * NODES_PER_PARTIAL_SUM + LANES;
        let columns: Vec<Vec<f32>> = (0..10)
            .map(|k| {
                (0..n)
                    .map(|_| match k {
                        0..3 => (4.0 * rnd() - 2.0) as f32,
                        3 => rnd() as f32,
                        _ => (0.1 * rnd() - 0.05) as f32,
                    })
                    .collect()
            })
            .collect();
        let pointers: [*const f32; 10] = std::array::from_fn(|k| columns[k].as_ptr());
        let x = [0.01, -0.02, 0.03];
        // SAFETY: SSE is part of x86-64; each column holds n floats, n a multiple of LANES
        let sse = unsafe { multipoles_two_sse(x, &pointers, n) };
        let scalar = multipoles_scalar(&x, &columns);
        for k in 0..3 {
            assert!((sse.0[k] - scalar.0[k]).abs() < 1e-4 * scalar.0[k].abs().max(1.0));
        }
        if std::is_x86_feature_detected!("avx") {
            // SAFETY: the processor has AVX; the columns are as above
            let avx = unsafe { multipoles_avx(x, &pointers, n) };
            assert_eq!(avx, sse);
        }
    }

    fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q) as usize]
    }

    #[test]
    fn the_tree_matches_direct_summation_at_the_default_accuracy() {
        // the issue's target: the 99th percentile of the relative force error
        // below 1e-3, at the defaults: the geometric criterion of the first
        // pass, and the relative one after it (here against the exact field),
        // with and without the cell-cell expansions
        let defaults = crate::sim::Config::default().gravity;
        assert_eq!(
            defaults.method,
            Method::Fmm,
            "the default is the fast multipole method"
        );
        for method in [Method::Tree, Method::Fmm] {
            the_walk_matches_direct_summation(defaults, method);
        }
    }

    fn the_walk_matches_direct_summation(defaults: GravitySettings, method: Method) {
        let force_errors = |n, criterion| force_errors(n, criterion, method);
        let mut p99s = vec![];
        for (name, criterion) in [
            ("geometric", Criterion::Geometric(defaults.opening_angle)),
            (
                "relative",
                Criterion::Relative(defaults.force_accuracy, defaults.opening_angle),
            ),
        ] {
            let (err, got, exact) = force_errors(4000, criterion);
            let p99 = percentile(err, 0.99);
            assert!(p99 < 1e-3, "{name}, {method:?}: 99th percentile {p99:e}");
            let perr = (0..got.len())
                .map(|i| ((got[i].1 - exact[i].1) / exact[i].1).abs())
                .fold(0.0, f64::max);
            assert!(
                perr < 1e-3,
                "{name}, {method:?}: largest potential error {perr:e}"
            );
            p99s.push(p99);
        }
        // a wider angle or a looser tolerance is less accurate; θ → 0 opens
        // (almost) everything: the direct sum
        let (wide, _, _) = force_errors(4000, Criterion::Geometric(0.9));
        assert!(percentile(wide, 0.99) > 3.0 * p99s[0]);
        let (loose, _, _) = force_errors(4000, Criterion::Relative(1e-2, 0.3));
        assert!(percentile(loose, 0.99) > 3.0 * p99s[1]);
        let (tight, _, _) = force_errors(4000, Criterion::Geometric(1e-3));
        // (the few nodes accepted even so, and the particles, are summed in
        // single precision: 2.7e-7 of |a| at the 99th percentile, and
        // 1.3e-5 at most, near the centre, where the pairs' forces nearly
        // cancel: f32's 6e-8 times Σ |pair force| / |a|)
        assert!(percentile(tight.clone(), 0.99) < 1e-6);
        assert!(percentile(tight, 1.0) < 1e-4);
    }

    #[test]
    fn the_walk_gives_the_same_bits_on_any_thread_count_and_for_any_subset() {
        for method in [Method::Tree, Method::Fmm, Method::Mutual] {
            the_walk_gives_the_same_bits(method);
        }
    }

    fn the_walk_gives_the_same_bits(method: Method) {
        let (pos, mass) = plummer(3000, 11);
        let previous: Vec<Vector<3>> = direct_sum(&pos, &mass, 2.0, 0.02)
            .iter()
            .map(|f| f.0)
            .collect();
        let run = |threads: usize, wanted: Option<&[bool]>, relative: bool| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut out = vec![([0.0; 3], 0.0); pos.len()];
            let counts = pool.install(|| {
                let mut tree = Tree {
                    method,
                    ..Tree::default()
                };
                tree.build(&pos, &mass);
                let opening = if relative {
                    Opening::Relative {
                        alpha: 1e-3,
                        previous: &previous,
                        theta: 0.6,
                    }
                } else {
                    Opening::Geometric(0.6)
                };
                tree.walk(2.0, 0.02, opening, wanted);
                tree.for_each_result(wanted, |i, a, p| out[i] = (*a, p));
                tree.interactions()
            });
            (out, counts)
        };
        for relative in [false, true] {
            let (one, counts) = run(1, None, relative);
            assert_eq!((one.clone(), counts), run(2, None, relative));
            // the terms: cell–cell ones only with the expansions, and fewer
            // in all than half the n² pairs of direct summation (at n = 3000
            // and θ = 0.6 the walk does about 0.3 n²), or three quarters for
            // the mutual walk, which takes more pairs (0.51 n² with α = 1e-3):
            // regression guards, vesph's own counts with a margin
            let n = pos.len() as u64;
            assert_eq!(counts.node_node > 0, method.expands());
            let total = counts.particle_particle + counts.particle_node + counts.node_node;
            let bound = if method == Method::Mutual {
                3 * n * n / 4
            } else {
                n * n / 2
            };
            assert!(counts.particle_particle > n && total < bound, "{counts:?}");
            if method == Method::Mutual {
                // a subset is walked one-sided (Method::Fmm): other sums, other bits
                continue;
            }
            let wanted: Vec<bool> = (0..pos.len()).map(|i| i % 7 == 3).collect();
            let (some, _) = run(2, Some(&wanted), relative);
            for i in 0..pos.len() {
                if wanted[i] {
                    // (with the relative criterion, a node's smallest |a|
                    // is over all its members, wanted or not)
                    assert_eq!(some[i], one[i], "{method:?} {relative}");
                } else {
                    assert_eq!(some[i], ([0.0; 3], 0.0));
                }
            }
        }
    }

    /// The field on n Plummer particles split between `ranks` slabs in x
    /// (one left empty), each slab's tree walked with the others' essential
    /// trees as [`Tree::share`] exchanges them: the field in the original
    /// order, and for each slab, the particles it was sent and the others hold.
    #[allow(clippy::type_complexity)]
    fn field_by_essential_trees(
        pos: &[Vector<3>],
        mass: &[f64],
        ranks: usize,
        criterion: Criterion,
        previous: &[Vector<3>],
        method: Method,
    ) -> (Vec<(Vector<3>, f64)>, Vec<(usize, usize)>) {
        let eps = 0.01;
        let support = SPLINE_SUPPORT_PER_SOFTENING * eps;
        // slab r holds x in [r, r + 1) of `ranks` slabs over [-1.5, 1.5); the last is empty
        let slab = |x: &Vector<3>| {
            (((x[0] + 1.5) / 3.0 * (ranks - 1) as f64).floor().max(0.0) as usize).min(ranks - 2)
        };
        let members: Vec<Vec<usize>> = (0..ranks)
            .map(|r| {
                (0..pos.len())
                    .filter(|&i| slab(&pos[i]) == r && r + 1 < ranks)
                    .collect()
            })
            .collect();
        let trees: Vec<Tree<3>> = members
            .iter()
            .map(|m| {
                let mut t = Tree::default();
                let p: Vec<_> = m.iter().map(|&i| pos[i]).collect();
                let w: Vec<_> = m.iter().map(|&i| mass[i]).collect();
                t.build(&p, &w);
                t
            })
            .collect();
        let prev: Vec<Vec<Vector<3>>> = members
            .iter()
            .map(|m| m.iter().map(|&i| previous[i]).collect())
            .collect();
        let opening = |r: usize| match criterion {
            Criterion::Geometric(theta) => Opening::Geometric(theta),
            Criterion::Relative(alpha, theta) => Opening::Relative {
                alpha,
                previous: &prev[r],
                theta,
            },
        };
        let mut out = vec![([0.0; 3], 0.0); pos.len()];
        let mut received = vec![];
        for (r, m) in members.iter().enumerate() {
            let boxes = trees[r].export_boxes(opening(r), None);
            let sent: Vec<Vec<f64>> = (0..ranks)
                .map(|q| {
                    if q == r {
                        vec![]
                    } else {
                        trees[q].essential_tree(&boxes, opening(q), 1.0, support)
                    }
                })
                .collect();
            let sizes: Vec<usize> = sent.iter().map(Vec::len).collect();
            let mut tree = Tree {
                method,
                ..Tree::default()
            };
            let p: Vec<_> = m.iter().map(|&i| pos[i]).collect();
            let w: Vec<_> = m.iter().map(|&i| mass[i]).collect();
            tree.build(&p, &w);
            tree.import(&sent.concat(), &sizes);
            received.push((tree.remote.pos.len(), pos.len() - m.len()));
            tree.walk(1.0, eps, opening(r), None);
            tree.for_each_result(None, |k, a, phi| out[m[k]] = (*a, phi));
        }
        (out, received)
    }

    #[test]
    fn a_rank_lists_export_boxes_that_cover_its_particles_and_stay_few() {
        for n in [4000, 300_000] {
            let (pos, mass) = plummer(n, 9);
            let mut tree = Tree::default();
            tree.build(&pos, &mass);
            let words = tree.export_boxes(Opening::Geometric(0.25), None);
            let boxes: Vec<&[f64]> = words.chunks_exact(box_words(3)).collect();
            let size = EXPORT_BOX_SIZE.max(n / EXPORT_BOX_SHARE);
            assert!(
                boxes.len() >= n / size && boxes.len() <= 8 * EXPORT_BOX_SHARE,
                "{n}: {}",
                boxes.len()
            );
            // every particle lies in a box (its group's box is inside one)
            let inside =
                |x: &Vector<3>, b: &[f64]| (0..3).all(|k| b[k] <= x[k] && x[k] <= b[3 + k]);
            assert!(pos
                .iter()
                .step_by(7)
                .all(|x| boxes.iter().any(|b| inside(x, b))));
        }
    }

    #[test]
    fn essential_trees_give_each_rank_the_whole_field_to_the_tree_accuracy() {
        let (pos, mass) = plummer(4000, 5);
        let exact = direct_sum(&pos, &mass, 1.0, 0.01);
        let previous: Vec<Vector<3>> = exact.iter().map(|e| e.0).collect();
        let defaults = crate::sim::Config::default().gravity;
        let geometric = Criterion::Geometric(defaults.opening_angle);
        let relative = Criterion::Relative(defaults.force_accuracy, defaults.opening_angle);
        // (with received trees, Method::Mutual walks one-sided, as Method::Fmm)
        for method in [Method::Tree, Method::Fmm, Method::Mutual] {
            for criterion in [geometric, relative] {
                essential_trees_meet_the_tree_accuracy(
                    &pos, &mass, &previous, &exact, criterion, method,
                );
            }
        }
    }

    fn essential_trees_meet_the_tree_accuracy(
        pos: &[Vector<3>],
        mass: &[f64],
        previous: &[Vector<3>],
        exact: &[(Vector<3>, f64)],
        criterion: Criterion,
        method: Method,
    ) {
        let error = |got: &[(Vector<3>, f64)]| percentile(relative_errors(got, exact), 0.99);
        {
            let by_ranks =
                |ranks| field_by_essential_trees(pos, mass, ranks, criterion, previous, method);
            let (one, _) = by_ranks(2);
            let serial = error(&one);
            for ranks in [3, 5] {
                let (got, received) = by_ranks(ranks);
                let p99 = error(&got);
                // the issue's force accuracy (the trees differ, and so do their errors)
                assert!(
                    p99 < 1e-3,
                    "{ranks} ranks, {method:?}: {p99:e} (one tree {serial:e})"
                );
                // only what is needed crosses (at 4000 particles, 40-80% of the others')
                for (r, &(got, others)) in received.iter().enumerate().take(ranks - 1) {
                    assert!(got > 0 && got < others, "slab {r} got {got} of {others}");
                }
                assert_eq!(received[ranks - 1].0, 0, "the empty slab asks for nothing");
            }
        }
    }

    #[test]
    fn the_direct_sum_conserves_momentum_and_the_tree_to_its_force_error() {
        let (pos, mass) = plummer(2000, 3);
        let exact = direct_sum(&pos, &mass, 1.0, 0.05);
        let (mut p, mut scale) = ([0.0; 3], 0.0);
        for i in 0..pos.len() {
            for k in 0..3 {
                p[k] += mass[i] * exact[i].0[k];
            }
            scale += mass[i] * dot(&exact[i].0, &exact[i].0).sqrt();
        }
        assert!(dot(&p, &p).sqrt() < 1e-14 * scale, "{p:?} against {scale}");
        let mut tree = Tree::default();
        tree.build(&pos, &mass);
        let mut pt = [0.0; 3];
        tree.walk(1.0, 0.05, Opening::Geometric(0.5), None);
        tree.for_each_result(None, |i, a, _| {
            for k in 0..3 {
                pt[k] += mass[i] * a[k];
            }
        });
        let net = dot(&pt, &pt).sqrt() / scale;
        assert!(net > 1e-12 && net < 1e-3, "net force / Σ m|a| = {net:e}");
    }

    /// |Σ m a| / Σ m |a| over the particles.
    fn net_force(mass: &[f64], field: &[(Vector<3>, f64)]) -> f64 {
        let (mut p, mut scale) = ([0.0; 3], 0.0);
        for (m, (a, _)) in mass.iter().zip(field) {
            for k in 0..3 {
                p[k] += m * a[k];
            }
            scale += m * dot(a, a).sqrt();
        }
        dot(&p, &p).sqrt() / scale
    }

    #[test]
    fn the_mutual_walk_pairs_its_forces_and_matches_direct_summation() {
        // issue 17 item 2: linear momentum to round-off with the fast multipole method. Every pair
        // of nodes is decided once for both, and the series' terms of total order <= 3 pair their
        // forces exactly (docs/gravity.md), so what is left is the rounding of the single-precision
        // particle pairs (about 1e-10 of Σ m|a| here; the one-sided walk's net force is its force
        // error's, 1e-6 to 1e-5)
        let (pos, mass) = plummer(4000, 7);
        let exact = direct_sum(&pos, &mass, 1.0, 0.01);
        let previous: Vec<Vector<3>> = exact.iter().map(|e| e.0).collect();
        let defaults = crate::sim::Config::default().gravity;
        let field = |method, opening| {
            let mut tree = Tree {
                method,
                ..Tree::default()
            };
            tree.build(&pos, &mass);
            tree.walk(1.0, 0.01, opening, None);
            let mut out = vec![([0.0; 3], 0.0); pos.len()];
            tree.for_each_result(None, |i, a, p| out[i] = (*a, p));
            (out, tree.interactions())
        };
        let relative = |alpha| Opening::Relative {
            alpha,
            previous: &previous,
            theta: defaults.opening_angle,
        };
        for opening in [
            Opening::Geometric(defaults.opening_angle),
            relative(defaults.force_accuracy),
        ] {
            let (mutual, counts) = field(Method::Mutual, opening);
            let (one_sided, _) = field(Method::Fmm, opening);
            let (net, net_one_sided) = (net_force(&mass, &mutual), net_force(&mass, &one_sided));
            assert!(net < 1e-8, "mutual: net force / Σ m|a| = {net:e}");
            assert!(net_one_sided > 1e-8, "one-sided: {net_one_sided:e}");
            assert!(counts.node_node > 0 && counts.particle_particle < 4000 * 4000 / 2);
        }
        // issue 17 item 1: the force error against direct summation below 1e-3 at the defaults,
        // the geometric test of the first pass and the relative one after it
        for opening in [
            Opening::Geometric(defaults.opening_angle),
            relative(defaults.force_accuracy),
        ] {
            let (got, _) = field(Method::Mutual, opening);
            let p99 = percentile(relative_errors(&got, &exact), 0.99);
            assert!(p99 < 1e-3, "{opening:?}: 99th percentile {p99:e}");
        }
        // and it converges to the direct sum as θ → 0
        let (tight, _) = field(Method::Mutual, Opening::Geometric(0.05));
        let worst = relative_errors(&tight, &exact)
            .into_iter()
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "θ = 0.05: largest error {worst:e}");
    }

    #[test]
    fn the_external_potentials_are_the_point_mass_and_plummer_forms() {
        let pm = ExternalPotential {
            kind: ExternalKind::PointMass,
            mass: 2.0,
            scale: 0.0,
            centre: [1.0, 0.0, 0.0],
        };
        let (a, p) = pm.at(&[1.0, 2.0, 0.0], 3.0);
        assert!((p + 3.0).abs() < 1e-15 && (a[1] + 1.5).abs() < 1e-15 && a[0] == 0.0);
        let pl = ExternalPotential {
            kind: ExternalKind::Plummer,
            scale: 1.5,
            ..pm
        };
        let (a, p) = pl.at(&[1.0, 2.0], 1.0);
        assert!((p + 2.0 / 2.5).abs() < 1e-15 && (a[1] + 2.0 * 2.0 / 2.5f64.powi(3)).abs() < 1e-15);
        for k in ExternalKind::NAMES {
            assert_eq!(ExternalKind::from_name(k).unwrap().name(), *k);
        }
    }
}
