//! Space-filling-curve ordering: particles sorted by Morton key so that
//! neighbours in space are neighbours in memory.

use crate::geometry::{SimBox, Vector};

/// Interleaves the low 21 bits of each coordinate index into a Morton key.
fn morton_key<const D: usize>(cell: [u64; D]) -> u64 {
    let bits = 63 / D as u32;
    let mut key = 0u64;
    for b in (0..bits).rev() {
        for c in cell.iter() {
            key = (key << 1) | ((c >> b) & 1);
        }
    }
    key
}

/// Morton keys of `points` over the fixed bounds `lo..hi` (the same curve on
/// every rank), with `KEY_BITS` significant bits.
pub fn morton_keys<const D: usize>(
    points: &[Vector<D>],
    lo: &Vector<D>,
    hi: &Vector<D>,
) -> Vec<u64> {
    let bits = 63 / D as u32;
    let scale = (1u64 << bits) as f64;
    points
        .iter()
        .map(|x| {
            let mut cell = [0u64; D];
            for k in 0..D {
                let extent = (hi[k] - lo[k]).max(1e-300);
                let s = ((x[k] - lo[k]) / extent * scale).floor();
                cell[k] = s.clamp(0.0, scale - 1.0) as u64;
            }
            morton_key(cell)
        })
        .collect()
}

/// Significant bits of a Morton key in D dimensions.
pub fn key_bits(dim: usize) -> u32 {
    (63 / dim as u32) * dim as u32
}

/// The permutation that sorts `points` along a Morton curve over their bounding box.
pub fn morton_order<const D: usize>(points: &[Vector<D>], sim_box: &SimBox<D>) -> Vec<usize> {
    let mut lo = sim_box.lo;
    let mut hi = sim_box.hi;
    for x in points {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    let bits = 63 / D as u32;
    let scale = (1u64 << bits) as f64;
    let mut keyed: Vec<(u64, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let mut cell = [0u64; D];
            for k in 0..D {
                let extent = (hi[k] - lo[k]).max(1e-300);
                let s = ((x[k] - lo[k]) / extent * scale).floor();
                cell[k] = s.clamp(0.0, scale - 1.0) as u64;
            }
            (morton_key(cell), i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_order_is_a_permutation_that_groups_quadrants() {
        let b = SimBox::new([0.0, 0.0], [1.0, 1.0], [true, true]);
        let pts: Vec<[f64; 2]> = vec![[0.9, 0.9], [0.1, 0.1], [0.6, 0.1], [0.1, 0.6], [0.2, 0.2]];
        let order = morton_order(&pts, &b);
        let mut sorted = order.clone();
        sorted.sort();
        assert_eq!(sorted, vec![0, 1, 2, 3, 4]);
        // the two points in the lower-left quadrant come first, the upper-right last
        assert!(order[..2].contains(&1) && order[..2].contains(&4));
        assert_eq!(order[4], 0);
    }
}
