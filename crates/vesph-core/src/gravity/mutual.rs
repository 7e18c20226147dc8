//! Mutual cell–cell interactions: the symmetric fast multipole method of
//! Dehnen (2000, 2002), `gravity.method: mutual` on one rank with every
//! particle wanted (docs/gravity.md, "Mutual interactions").
//!
//! A dual walk of the tree against itself, from (root, root), decides each
//! pair of nodes once: a pair that the test accepts ([`MutualTest`]) is a
//! cell–cell interaction, whose multipoles enter *both* nodes' Taylor series
//! ([`Local::add_source`], once from each side); a pair of leaves that it
//! does not accept is summed particle by particle, again on both sides; a
//! leaf and an inner node that the group test accepts for the leaf's box
//! give the node's multipole to the leaf's members and the members, as
//! point masses, to the node's series ([`Local::add_point`]); anything else
//! is split, the larger node first. The decision for (A, B) is
//! the decision for (B, A), so every force has its reaction: the series keep
//! every term of total order 3 or less in δ and in the nodes' extents, and to
//! that order the force A's particles feel from B is exactly minus the force
//! B's particles feel from A (docs/gravity.md shows the algebra). Linear
//! momentum is then conserved to round-off: that of the single-precision
//! particle pairs, about 1e-10 of Σ m |a| on a Plummer sphere.
//!
//! The walk runs once, on one thread, and lists each node's partners in its
//! order. The sums then run in parallel, each node's series from its
//! parent's and its own partners, each particle from its leaf's series and
//! its leaf's partner leaves, always in the listed order: the same bits on
//! any thread count.

use rayon::prelude::*;

use super::{quad3, to3, Acceptance, Interactions, Local, Node, Tree, Vector, RELATIVE_THETA_MAX};
use super::{Opening, SPLINE_SUPPORT_PER_SOFTENING};
use crate::geometry::{dot, sub};

/// The share of the relative criterion's α that the cell test allows a pair
/// of series (chosen by measurement, on a Plummer sphere of 10^5 particles at
/// the default α): the mutual series truncate the extents of both nodes, and
/// at the whole α their 99th-percentile error was 1.59e-3, against 9.3e-4 for
/// the one-sided walk; at α/3 it is 9.0e-4, within issue 17 item 1's 1e-3.
const SERIES_SHARE_OF_ALPHA: f64 = 1.0 / 3.0;

/// The test a pair of nodes must pass to interact through their multipoles:
/// with r the distance between their centres of mass and s = b_A + b_B,
/// r > s / θ and r > s + H_ε (no pair within the softening); for the relative
/// criterion also G max(M_A, M_B) s³ ≤ (α/3) min(|a_A|, |a_B|) d⁵ with
/// d = r − max(b_A, b_B), the one-sided test taken from the stricter side
/// ([`SERIES_SHARE_OF_ALPHA`]).
/// Every bound is symmetric in A and B.
struct MutualTest<'a, const D: usize> {
    /// the criterion, G and H_ε, for the group test ([`Self::leaf_takes`])
    opening: Opening<'a, D>,
    g: f64,
    /// 1/θ² where a node has no previous acceleration, and 1/θ_max² for the relative test
    inv_theta2_geometric: f64,
    inv_theta2_relative: f64,
    /// α / G of the relative criterion (0: the geometric test alone)
    alpha_per_g: f64,
    /// H_ε
    support: f64,
}

impl<'a, const D: usize> MutualTest<'a, D> {
    fn new(opening: Opening<'a, D>, g: f64, support: f64) -> Self {
        let (theta, alpha) = match opening {
            Opening::Geometric(theta) => (theta, 0.0),
            Opening::Relative { alpha, theta, .. } => (theta, alpha),
        };
        MutualTest {
            opening,
            g,
            inv_theta2_geometric: 1.0 / (theta * theta),
            inv_theta2_relative: 1.0 / (RELATIVE_THETA_MAX * RELATIVE_THETA_MAX),
            alpha_per_g: SERIES_SHARE_OF_ALPHA * alpha / g,
            support,
        }
    }

    /// Whether `a` and `b`, whose members' smallest previous |a| is `a_min`
    /// (0 where one of them has none: the geometric test), interact whole.
    #[inline(always)]
    fn accepts(&self, a: &Node<D>, b: &Node<D>, a_min: f64) -> bool {
        let d = sub(&a.com, &b.com);
        let r2 = dot(&d, &d);
        let s = a.b_max + b.b_max;
        let outside = s + self.support;
        if r2 <= outside * outside {
            return false;
        }
        let relative = self.alpha_per_g > 0.0 && a_min > 0.0 && a_min.is_finite();
        if !relative {
            return r2 > s * s * self.inv_theta2_geometric;
        }
        let d = r2.sqrt() - a.b_max.max(b.b_max);
        r2 > s * s * self.inv_theta2_relative
            && d > 0.0
            && a.mass.max(b.mass) * s * s * s <= self.alpha_per_g * a_min * d.powi(5)
    }

    /// The one-sided group test of node `b` for every member of leaf `a`
    /// (their box), with the smaller of the two nodes' previous |a|: the same
    /// verdict from either side.
    fn leaf_takes(&self, tree: &Tree<D>, a: usize, b: usize) -> bool {
        let a_min = tree.node_a_min[a].min(tree.node_a_min[b]);
        let shape = &tree.shapes[a];
        Acceptance::new(self.opening, self.g, self.support, a_min).accepts(
            &tree.nodes[b],
            &shape.lo,
            &shape.hi,
        )
    }
}

/// Each node's partners, as compressed rows: node i's are
/// `partners[first[i]..first[i + 1]]`.
#[derive(Default)]
struct Rows {
    first: Vec<u32>,
    partners: Vec<u32>,
}

impl Rows {
    /// From pairs (a, b), each listed for a and for b (once for a == b),
    /// every row in the pairs' order.
    fn fill(&mut self, nodes: usize, pairs: &[[u32; 2]]) {
        self.first.clear();
        self.first.resize(nodes + 1, 0);
        for &[a, b] in pairs {
            self.first[a as usize + 1] += 1;
            if a != b {
                self.first[b as usize + 1] += 1;
            }
        }
        for i in 0..nodes {
            self.first[i + 1] += self.first[i];
        }
        self.partners.clear();
        self.partners.resize(self.first[nodes] as usize, 0);
        let mut next: Vec<u32> = self.first[..nodes].to_vec();
        for &[a, b] in pairs {
            self.partners[next[a as usize] as usize] = b;
            next[a as usize] += 1;
            if a != b {
                self.partners[next[b as usize] as usize] = a;
                next[b as usize] += 1;
            }
        }
    }

    fn of(&self, i: usize) -> &[u32] {
        &self.partners[self.first[i] as usize..self.first[i + 1] as usize]
    }
}

/// What the dual walk collects, kept between walks.
#[derive(Default)]
pub(super) struct MutualLists {
    cells: Vec<[u32; 2]>,
    leaves: Vec<[u32; 2]>,
    /// (leaf, node): the node's multipole at each of the leaf's members, and
    /// each member, as a point mass, in the node's series
    leaf_cells: Vec<[u32; 2]>,
    /// per leaf, the nodes whose multipoles its members take; per node, the
    /// leaves whose members enter its series
    leaf_cell_rows: Rows,
    /// per node, the nodes it interacts with through the series
    cell_rows: Rows,
    /// per leaf, the leaves whose members it sums one by one (itself included)
    leaf_rows: Rows,
}

impl<const D: usize> Tree<D> {
    /// The dual walk's decision for the pair (a, b), recursively.
    fn pair_walk(&self, a: usize, b: usize, test: &MutualTest<'_, D>, lists: &mut MutualLists) {
        let (na, nb) = (&self.nodes[a], &self.nodes[b]);
        if a == b {
            if na.leaf {
                lists.leaves.push([a as u32, a as u32]);
                return;
            }
            let children: Vec<usize> = self.children(a).collect();
            for (k, &c) in children.iter().enumerate() {
                self.pair_walk(c, c, test, lists);
                for &e in &children[k + 1..] {
                    self.pair_walk(c, e, test, lists);
                }
            }
            return;
        }
        let both_leaves = na.leaf && nb.leaf;
        let a_min = self.node_a_min[a].min(self.node_a_min[b]);
        if test.accepts(na, nb, a_min) {
            lists.cells.push([a as u32, b as u32]);
        } else if both_leaves {
            lists.leaves.push([a as u32, b as u32]);
        } else if na.leaf && test.leaf_takes(self, a, b) {
            lists.leaf_cells.push([a as u32, b as u32]);
        } else if nb.leaf && test.leaf_takes(self, b, a) {
            lists.leaf_cells.push([b as u32, a as u32]);
        } else if !na.leaf && (nb.leaf || na.b_max >= nb.b_max) {
            for c in self.children(a) {
                self.pair_walk(c, b, test, lists);
            }
        } else {
            for c in self.children(b) {
                self.pair_walk(a, c, test, lists);
            }
        }
    }

    /// The mutual walk: the field at every particle, into `results` (slot order).
    pub(super) fn walk_mutual(
        &mut self,
        g: f64,
        softening: f64,
        opening: Opening<'_, D>,
        results: &mut [(Vector<D>, f64)],
    ) {
        self.summarise_nodes(opening, None);
        let support = SPLINE_SUPPORT_PER_SOFTENING * softening;
        let test = MutualTest::new(opening, g, support);
        let mut lists = std::mem::take(&mut self.mutual);
        lists.cells.clear();
        lists.leaves.clear();
        lists.leaf_cells.clear();
        self.pair_walk(0, 0, &test, &mut lists);
        let n_nodes = self.nodes.len();
        let MutualLists {
            cells,
            leaves,
            leaf_cells,
            cell_rows,
            leaf_rows,
            leaf_cell_rows,
        } = &mut lists;
        cell_rows.fill(n_nodes, cells);
        leaf_rows.fill(n_nodes, leaves);
        leaf_cell_rows.fill(n_nodes, leaf_cells);
        let point_sources: usize = leaf_cells
            .iter()
            .map(|&[a, _]| self.nodes[a as usize].count as usize)
            .sum();
        self.count(0, 0, 0, 2 * cells.len() + point_sources);
        let ctx = Rowset {
            g,
            support,
            cells: cell_rows,
            leaves: leaf_rows,
            leaf_cells: leaf_cell_rows,
        };
        self.sum_mutual(0, Local::default(), results, &ctx);
        self.mutual = lists;
    }

    /// Node `a`'s series, `local` (its ancestors' part, about its centre of
    /// mass) plus its own partners', handed down to its children; at a leaf,
    /// each member's field from the series and from its partner leaves.
    fn sum_mutual(
        &self,
        a: usize,
        mut local: Local,
        out: &mut [(Vector<D>, f64)],
        ctx: &Rowset<'_>,
    ) {
        let (g, support) = (ctx.g, ctx.support);
        let node = &self.nodes[a];
        let centre = to3(&node.com);
        for &b in ctx.cells.of(a) {
            let (other, shape) = (&self.nodes[b as usize], &self.shapes[b as usize]);
            let c = to3(&other.com);
            local.add_source(
                std::array::from_fn(|k| centre[k] - c[k]),
                other.mass,
                &quad3(&shape.quad),
            );
        }
        // an inner node's (leaf, node) partners are leaves, whose members enter its series as
        // point masses; a leaf's are inner nodes, whose multipoles its members take (below)
        if !node.leaf {
            for &b in ctx.leaf_cells.of(a) {
                let other = &self.nodes[b as usize];
                for t in other.start as usize..(other.start + other.count) as usize {
                    let x = to3(&self.pos[t]);
                    local.add_point(std::array::from_fn(|k| centre[k] - x[k]), self.mass[t]);
                }
            }
        }
        if node.leaf {
            LEAF_LIST.with_borrow_mut(|list| {
                let shape = &self.shapes[a];
                let box_centre: Vector<D> =
                    std::array::from_fn(|k| 0.5 * (shape.lo[k] + shape.hi[k]));
                list.clear(&box_centre);
                for &b in ctx.leaves.of(a) {
                    let other = &self.nodes[b as usize];
                    list.open(other.start, other.count);
                }
                for &b in ctx.leaf_cells.of(a) {
                    let b = b as usize;
                    list.accept(&self.nodes[b], &self.shapes[b].quad);
                }
                list.finish(D);
                if D == 3 {
                    self.gather_particles(list);
                }
                self.count(out.len(), list.particles(), list.nodes, 0);
                let start = node.start as usize;
                for (k, o) in out.iter_mut().enumerate() {
                    let s = start + k;
                    let (mut acc, phi) = self.sum_at(s, support, list);
                    let x = to3(&self.pos[s]);
                    let (grad, psi) = local.at(std::array::from_fn(|k| x[k] - centre[k]));
                    for k in 0..D {
                        acc[k] = g * (acc[k] - grad[k]);
                    }
                    *o = (acc, g * (phi + psi));
                }
            });
            return;
        }
        let children = self.children_with_slots(a, out);
        children.into_par_iter().for_each(|(c, out)| {
            let to = to3(&self.nodes[c].com);
            let shifted = local.shifted(std::array::from_fn(|k| to[k] - centre[k]));
            self.sum_mutual(c, shifted, out, ctx);
        });
    }
}

/// The rows a mutual walk's sums read.
struct Rowset<'a> {
    g: f64,
    support: f64,
    cells: &'a Rows,
    leaves: &'a Rows,
    leaf_cells: &'a Rows,
}

thread_local! {
    /// Each thread's leaf interaction list for [`Tree::sum_mutual`].
    static LEAF_LIST: std::cell::RefCell<Interactions> = std::cell::RefCell::default();
}
