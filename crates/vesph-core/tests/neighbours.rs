//! The neighbour search (periodic ghosts + cell lists) equals brute force.

mod common;

use std::collections::BTreeSet;

use common::Rng;
use vesph_core::cells::{CellFrame, CellGrid};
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
