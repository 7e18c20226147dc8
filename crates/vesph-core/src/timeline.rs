//! The integer timeline of individual (block) time steps.
//!
//! A cycle runs from one synchronisation point to the next, over
//! [`CYCLE_TICKS`] = 2^56 ticks. A particle's step is a power of two ticks
//! (time bin b: 2^(56-b) ticks), and begins at a multiple of its length, so
//! steps nest like GADGET's and SWIFT's time bins and every particle is
//! synchronised again at the cycle's end.

/// Ticks in one cycle (the longest possible step).
pub const CYCLE_TICKS: u64 = 1 << 56;

/// Saitoh & Makino (2009): no particle's step may exceed this many times a
/// neighbour's.
pub const LIMITER_RATIO: u64 = 4;

/// Relative slack when seconds become ticks (see [`ticks_of`]).
const TIE: f64 = 1e-12;

/// `seconds` in ticks of `tick` seconds, a value within 1e-12 below a whole
/// number of ticks taken as that number. Steps tie at bin boundaries
/// systematically (the cycle is the longest step, and the limiter makes
/// many steps 4× the same neighbour's), and a tie must fall the same way
/// whatever order the sums were taken in, on one rank or many.
#[inline]
pub fn ticks_of(seconds: f64, tick: f64) -> f64 {
    seconds / tick * (1.0 + TIE)
}

/// The largest power of two ≤ `ticks` (at least 1, at most a cycle).
#[inline]
pub fn pow2_floor(ticks: f64) -> u64 {
    if !(ticks >= 2.0) {
        return 1;
    }
    if ticks >= CYCLE_TICKS as f64 {
        return CYCLE_TICKS;
    }
    let t = ticks as u64;
    1u64 << (63 - t.leading_zeros())
}

/// The longest step that may begin at tick `now` (the largest power of two
/// dividing it; a whole cycle at 0).
#[inline]
pub fn longest_from(now: u64) -> u64 {
    if now == 0 {
        CYCLE_TICKS
    } else {
        1u64 << now.trailing_zeros()
    }
}

/// The step in ticks for a particle that wants `seconds` at tick `now`,
/// with `tick` seconds per tick: a power of two, aligned at `now`.
#[inline]
pub fn step_ticks(seconds: f64, tick: f64, now: u64) -> u64 {
    pow2_floor(ticks_of(seconds, tick)).min(longest_from(now))
}

/// Where a step cut short at tick `now` by a wake-up to at most `limit`
/// ticks now ends: the first multiple of the limited (power-of-two) step
/// after `now`, so the particle's next step starts aligned.
#[inline]
pub fn woken_end(now: u64, limit: u64) -> u64 {
    let p = pow2_floor(limit as f64);
    (now / p + 1) * p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_aligned_powers_of_two() {
        assert_eq!(pow2_floor(0.3), 1);
        assert_eq!(pow2_floor(5.0), 4);
        assert_eq!(pow2_floor(8.0), 8);
        assert_eq!(pow2_floor(1e30), CYCLE_TICKS);
        assert_eq!(longest_from(0), CYCLE_TICKS);
        assert_eq!(longest_from(12), 4);
        // at tick 12 a particle wanting 16 ticks gets 4 (12 is not a multiple of 8)
        assert_eq!(step_ticks(16.0, 1.0, 12), 4);
        assert_eq!(step_ticks(3.0, 1.0, 12), 2);
        // woken at tick 13 with a limit of 6 ticks: steps of 4, so it ends at 16
        assert_eq!(woken_end(13, 6), 16);
        assert_eq!(woken_end(16, 4), 20);
    }

    #[test]
    fn a_step_a_rounding_short_of_a_bin_boundary_takes_that_bin() {
        let tick = 0.3 / CYCLE_TICKS as f64;
        let eighth = 0.3 / 8.0;
        assert_eq!(step_ticks(eighth, tick, 0), CYCLE_TICKS / 8);
        assert_eq!(step_ticks(eighth * (1.0 - 4e-16), tick, 0), CYCLE_TICKS / 8);
        assert_eq!(step_ticks(eighth * (1.0 - 1e-9), tick, 0), CYCLE_TICKS / 16);
    }
}
