//! The neighbour search (periodic ghosts + cell lists) equals brute force.

mod common;

use std::collections::BTreeSet;

use common::Rng;
use vesph_core::cells::{CellFrame, CellGrid, CellSupports};
use vesph_core::geometry::SimBox;
use vesph_core::ghosts::GhostLayer;
use vesph_core::particles::Particles;

/// (owned source, image number per axis) pairs within `radius` of owned `i`,
/// from ghosts and cells.
fn from_cells<const D: usize>(
    parts: &Particles<D>,
    ghosts: &GhostLayer<D>,
    grid: &CellGrid<D>,
    b: &SimBox<D>,
    i: usize,
    radius: f64,
) -> BTreeSet<(usize, [i64; D])> {
    let mut found = BTreeSet::new();
    let xi = parts.position[i];
    grid.for_each_candidate(&xi, radius, |j| {
        let mut r2 = 0.0;
        for (a, b) in xi.iter().zip(&parts.position[j]) {
            r2 += (a - b).powi(2);
        }
        if r2 < radius * radius && j != i {
            let (src, shift) = if j < parts.n_owned {
                (j, [0.0; D])
            } else {
                let o = ghosts.origins[j - parts.n_owned];
                (o.source, o.shift)
            };
            let mut img = [0i64; D];
            for k in 0..D {
                img[k] = (shift[k] / b.length(k)).round() as i64;
            }
            assert!(found.insert((src, img)), "entry found twice");
        }
    });
    found
}

fn brute<const D: usize>(
    pos: &[[f64; D]],
    b: &SimBox<D>,
    i: usize,
    radius: f64,
) -> BTreeSet<(usize, [i64; D])> {
    let mut found = BTreeSet::new();
    let reach: Vec<i64> = (0..D)
        .map(|k| {
            if b.periodic[k] {
                (radius / b.length(k)).ceil() as i64 + 1
            } else {
                0
            }
        })
        .collect();
    for (j, xj) in pos.iter().enumerate() {
        let mut img = [0i64; D];
        for k in 0..D {
            img[k] = -reach[k];
        }
        loop {
            let mut r2 = 0.0;
            for k in 0..D {
                r2 += (pos[i][k] - xj[k] - img[k] as f64 * b.length(k)).powi(2);
            }
            if r2 < radius * radius && !(j == i && img.iter().all(|&c| c == 0)) {
                found.insert((j, img));
            }
            let mut k = 0;
            while k < D {
                img[k] += 1;
                if img[k] <= reach[k] {
                    break;
                }
                img[k] = -reach[k];
                k += 1;
            }
            if k == D {
                break;
            }
        }
    }
    found
}

fn check<const D: usize>(n: usize, lengths: [f64; D], periodic: [bool; D], radius: f64, seed: u64) {
    let mut rng = Rng(seed);
    let b = SimBox::new(
        [-0.3; D],
        std::array::from_fn(|k| -0.3 + lengths[k]),
        periodic,
    );
    let pos: Vec<[f64; D]> = (0..n)
        .map(|_| std::array::from_fn(|k| b.lo[k] + rng.next_f64() * lengths[k]))
        .collect();
    let mut parts = Particles::from_state(
        pos.clone(),
        vec![[0.0; D]; n],
        vec![1.0; n],
        vec![1.0; n],
        vec![1.0; n],
        (0..n as u64).collect(),
    );
    let mut ghosts = GhostLayer::default();
    ghosts.build(&mut parts, &b, radius, [0.0; D]);
    let mut grid = CellGrid::default();
    grid.build(
        &parts.position,
        &parts.id,
        CellFrame::around(&parts.position, radius),
    );
    for i in 0..n {
        assert_eq!(
            from_cells(&parts, &ghosts, &grid, &b, i, radius),
            brute(&pos, &b, i, radius),
            "particle {i}"
        );
    }
}

#[test]
fn neighbour_search_equals_brute_force_in_a_periodic_box() {
    check::<1>(200, [1.0], [true], 0.05, 1);
    check::<2>(400, [1.0, 0.5], [true, true], 0.11, 2);
    check::<3>(500, [1.0, 1.0, 1.0], [true, true, true], 0.17, 3);
}

#[test]
fn neighbour_search_equals_brute_force_with_mixed_open_and_periodic_axes() {
    check::<2>(300, [1.0, 1.0], [true, false], 0.13, 4);
    check::<3>(400, [1.0, 0.7, 1.2], [false, true, false], 0.2, 5);
}

#[test]
fn neighbour_search_finds_several_images_when_the_radius_exceeds_the_box() {
    // a thin periodic slab: the radius is larger than the box along y
    check::<2>(150, [1.0, 0.08], [true, true], 0.15, 6);
    check::<3>(120, [0.9, 0.1, 0.1], [true, true, true], 0.12, 7);
}

/// A clustered cloud (density ∝ 1/r², like a collapsing sphere's core) with
/// supports that grow outwards: the pair search r < max(H_i, H_j) that skips
/// the cells beyond both supports (`for_each_pair_candidate_in`, as the
/// kernel matrix of pa and volume uses it) finds exactly the pairs of brute
/// force, in the order of the whole cube's search, and visits far fewer
/// candidates than the cube of the largest support.
#[test]
fn the_pruned_pair_search_of_a_clustered_cloud_keeps_every_pair_in_order() {
    let mut rng = Rng(11);
    let n = 3000;
    let mut pos = Vec::with_capacity(n);
    while pos.len() < n {
        let x: [f64; 3] = std::array::from_fn(|_| 2.0 * rng.next_f64() - 1.0);
        let r2: f64 = x.iter().map(|a| a * a).sum();
        if r2 < 1.0 && r2 > 0.0 {
            // radius uniform in [0, 1): density ∝ 1/r²
            let s = rng.next_f64() / r2.sqrt();
            pos.push(x.map(|a| a * s));
        }
    }
    let support: Vec<f64> = pos
        .iter()
        .map(|x| 0.02 + 0.25 * x.iter().map(|a| a * a).sum::<f64>().sqrt())
        .collect();
    let max_support = support.iter().fold(0.0f64, |a, &b| a.max(b));
    let ids: Vec<u64> = (0..n as u64).collect();
    let mut grid = CellGrid::<3>::default();
    grid.build(&pos, &ids, CellFrame::around(&pos, 0.5 * max_support));
    let mut supports = CellSupports::default();
    grid.measure_supports(&mut supports, |j| support[j]);
    assert_eq!(supports.max(), max_support);
    let pairs = |i: usize, j: usize| {
        let r2: f64 = (0..3).map(|k| (pos[i][k] - pos[j][k]).powi(2)).sum();
        j != i && r2 < support[i].max(support[j]).powi(2)
    };
    let (mut pruned_visits, mut cube_visits) = (0usize, 0usize);
    for i in 0..n {
        let (mut pruned, mut cube) = (Vec::new(), Vec::new());
        grid.for_each_pair_candidate_in(&supports, &pos[i], support[i], |j| {
            pruned_visits += 1;
            if pairs(i, j) {
                pruned.push(j);
            }
        });
        grid.for_each_candidate(&pos[i], max_support, |j| {
            cube_visits += 1;
            if pairs(i, j) {
                cube.push(j);
            }
        });
        assert_eq!(
            pruned, cube,
            "particle {i}: the pairs or their order differ"
        );
        let brute: Vec<usize> = (0..n).filter(|&j| pairs(i, j)).collect();
        let mut sorted = pruned.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, brute, "particle {i}: a pair is missing or extra");
    }
    assert!(
        2 * pruned_visits < cube_visits,
        "pruning skipped too little: {pruned_visits} visits against the cube's {cube_visits}"
    );
}
