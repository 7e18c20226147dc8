//! Communication between processes: the reductions and exchanges that the
//! passes need, behind one trait.
//!
//! [`Serial`] is the one-process case (every operation is the identity);
//! `comm_mpi::Mpi` (cargo feature `mpi`) runs the same operations over MPI.
//! Passes and schemes call these without knowing how many ranks there are.

use rayon::prelude::*;

/// The operations a pass may ask of the other ranks.
pub trait Comm: Send + Sync {
    /// This process's rank, in `0..size()`.
    fn rank(&self) -> usize;
    /// The number of ranks (1 for [`Serial`]).
    fn size(&self) -> usize;
    /// Element-wise sum over all ranks, in place.
    fn sum(&self, x: &mut [f64]);
    /// Element-wise minimum over all ranks, in place.
    fn min(&self, x: &mut [f64]);
    /// Element-wise maximum over all ranks, in place.
    fn max(&self, x: &mut [f64]);
    /// All-to-all: `send[d]` goes to rank d. On return `recv` holds what every
    /// rank sent here, in rank order, and `counts[s]` how many words came from s.
    fn exchange(&self, send: &[Vec<f64>], recv: &mut Vec<f64>, counts: &mut Vec<usize>);
    /// Every rank's `local` words, concatenated in rank order, on every rank.
    fn gather_all(&self, local: &[f64]) -> Vec<f64>;
    /// The minimum of an integer over all ranks (timeline ticks exceed f64's 2^53).
    fn min_u64(&self, x: u64) -> u64;

    /// True when there is more than one rank.
    fn is_parallel(&self) -> bool {
        self.size() > 1
    }

    /// The sum of one number over all ranks.
    fn sum_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.sum(&mut v);
        v[0]
    }

    /// The minimum of one number over all ranks.
    fn min_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.min(&mut v);
        v[0]
    }

    /// The maximum of one number over all ranks.
    fn max_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.max(&mut v);
        v[0]
    }

    /// Whether `flag` holds on any rank.
    fn any(&self, flag: bool) -> bool {
        self.max_f64(if flag { 1.0 } else { 0.0 }) > 0.0
    }
}

/// One process: nothing to communicate.
#[derive(Clone, Copy, Debug, Default)]
pub struct Serial;

impl Comm for Serial {
    fn rank(&self) -> usize {
        0
    }

    fn size(&self) -> usize {
        1
    }

    fn sum(&self, _x: &mut [f64]) {}

    fn min(&self, _x: &mut [f64]) {}

    fn max(&self, _x: &mut [f64]) {}

    fn exchange(&self, send: &[Vec<f64>], recv: &mut Vec<f64>, counts: &mut Vec<usize>) {
        recv.clear();
        recv.extend_from_slice(&send[0]);
        counts.clear();
        counts.push(send[0].len());
    }

    fn gather_all(&self, local: &[f64]) -> Vec<f64> {
        local.to_vec()
    }

    fn min_u64(&self, x: u64) -> u64 {
        x
    }
}

/// Bits of headroom for the number of terms: sums of up to 2^40 terms cannot overflow.
const TERM_COUNT_BITS: i32 = 40;
/// Bits per word when integer totals cross ranks as f64 (exact for up to 2^26 ranks).
const LIMB_BITS: u32 = 26;
const LIMBS: usize = 5;

/// `x 2^s` for any s (two steps, so that 2^s itself never overflows).
fn times_power_of_two(x: f64, s: i32) -> f64 {
    let half = s / 2;
    x * 2f64.powi(half) * 2f64.powi(s - half)
}

/// Sums over every rank's terms `term(0..n)` of K quantities, with the same
/// bits whatever the order of the terms and however they are split between
/// threads or ranks. Each quantity's terms are put on one fixed-point grid,
/// 2^-86 of the largest |term| on any rank, and added as integers, which is
/// associative; the totals cross ranks as exact f64 words. The result is
/// within 2^-86 N of the largest term of the exact sum, better than a plain
/// f64 sum.
pub fn order_free_sums<const K: usize>(
    comm: &dyn Comm,
    n: usize,
    term: impl Fn(usize) -> [f64; K] + Sync,
) -> [f64; K] {
    // both passes reduce by operations that do not depend on the order (a
    // maximum, integer sums), so the threads may split the terms as they like
    let mut largest = (0..n)
        .into_par_iter()
        .fold(
            || [0.0f64; K],
            |mut largest, i| {
                for (l, t) in largest.iter_mut().zip(term(i)) {
                    // a NaN term must not vanish into the maximum: it makes the quantity non-finite
                    *l = if t.is_finite() {
                        l.max(t.abs())
                    } else {
                        f64::INFINITY
                    };
                }
                largest
            },
        )
        .reduce(
            || [0.0f64; K],
            |a, b| std::array::from_fn(|k| a[k].max(b[k])),
        );
    comm.max(&mut largest);
    // 2^s puts the largest term just below 2^(126 - TERM_COUNT_BITS)
    let scale: [i32; K] = std::array::from_fn(|k| {
        let e = if largest[k] > 0.0 && largest[k].is_finite() {
            largest[k].log2().floor() as i32 + 1
        } else {
            0
        };
        126 - TERM_COUNT_BITS - e
    });
    // x 2^s as x 2^(s/2) 2^(s - s/2) (`times_power_of_two`), the factors computed once
    let factors: [(f64, f64); K] = std::array::from_fn(|k| {
        let half = scale[k] / 2;
        (2f64.powi(half), 2f64.powi(scale[k] - half))
    });
    let mut acc = (0..n)
        .into_par_iter()
        .fold(
            || [0i128; K],
            |mut acc, i| {
                for (k, t) in term(i).into_iter().enumerate() {
                    // truncation of an exactly scaled value: the same integer on every
                    // rank (a quantity with a non-finite term is summed plainly below)
                    if largest[k].is_finite() {
                        acc[k] += (t * factors[k].0 * factors[k].1) as i128;
                    }
                }
                acc
            },
        )
        .reduce(|| [0i128; K], |a, b| std::array::from_fn(|k| a[k] + b[k]));
    if comm.is_parallel() {
        let mask = (1i128 << LIMB_BITS) - 1;
        let mut words = vec![0.0; K * LIMBS];
        for k in 0..K {
            for l in 0..LIMBS {
                let shifted = acc[k] >> (LIMB_BITS * l as u32);
                let limb = if l + 1 == LIMBS {
                    shifted
                } else {
                    shifted & mask
                };
                words[k * LIMBS + l] = limb as f64;
            }
        }
        comm.sum(&mut words);
        for k in 0..K {
            acc[k] = (0..LIMBS)
                .map(|l| (words[k * LIMBS + l] as i128) << (LIMB_BITS * l as u32))
                .sum();
        }
    }
    let mut out: [f64; K] = std::array::from_fn(|k| times_power_of_two(acc[k] as f64, -scale[k]));
    if largest.iter().any(|l| !l.is_finite()) {
        // an infinite or NaN term (the same on every rank after the maximum):
        // report it as a plain sum over every rank would
        let mut plain = [0.0; K];
        for i in 0..n {
            for (p, t) in plain.iter_mut().zip(term(i)) {
                *p += t;
            }
        }
        comm.sum(&mut plain);
        for k in (0..K).filter(|&k| !largest[k].is_finite()) {
            out[k] = plain[k];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Terms spread over 30 decades, with both signs.
    fn terms(n: usize) -> Vec<[f64; 2]> {
        let mut z = 12345u64;
        (0..n)
            .map(|i| {
                z = z
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (z >> 11) as f64 / (1u64 << 53) as f64;
                let x = (u - 0.5) * 10f64.powi((i % 30) as i32 - 15);
                [x, x.abs()]
            })
            .collect()
    }

    #[test]
    fn order_free_sums_do_not_depend_on_the_order_and_are_accurate() {
        let t = terms(10_000);
        let forward = order_free_sums(&Serial, t.len(), |i| t[i]);
        let backward = order_free_sums(&Serial, t.len(), |i| t[t.len() - 1 - i]);
        assert_eq!(forward[0].to_bits(), backward[0].to_bits());
        assert_eq!(forward[1].to_bits(), backward[1].to_bits());
        // plain sums in the two orders differ, and the exact sum lies between
        let plain: f64 = t.iter().map(|x| x[0]).sum();
        let plain_back: f64 = t.iter().rev().map(|x| x[0]).sum();
        let largest = t.iter().fold(0.0f64, |a, x| a.max(x[0].abs()));
        assert!((forward[0] - plain).abs() <= 1e-12 * largest);
        assert!((forward[0] - plain_back).abs() <= 1e-12 * largest);
        assert_eq!(order_free_sums(&Serial, 0, |_| [1.0]), [0.0]);
        assert_eq!(order_free_sums(&Serial, 3, |_| [0.0]), [0.0]);
        assert_eq!(order_free_sums(&Serial, 4, |_| [0.25]), [1.0]);
        let inf = order_free_sums(&Serial, 3, |i| {
            [1.0, if i == 1 { f64::INFINITY } else { 2.0 }]
        });
        assert_eq!(inf, [3.0, f64::INFINITY]);
        let nan = order_free_sums(&Serial, 3, |i| [if i == 2 { f64::NAN } else { 1.0 }]);
        assert!(nan[0].is_nan());
    }
}
