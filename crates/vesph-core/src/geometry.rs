//! Small fixed-size vector helpers and the simulation box.
//!
//! Vectors are `[f64; D]` with `D` a const generic, so 1-D, 2-D and 3-D share
//! one source.

/// A point or vector in `D` dimensions.
pub type Vector<const D: usize> = [f64; D];

/// The difference `a - b`.
#[inline(always)]
pub fn sub<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> Vector<D> {
    let mut out = [0.0; D];
    for k in 0..D {
        out[k] = a[k] - b[k];
    }
    out
}

/// The scalar product `a · b`.
#[inline(always)]
pub fn dot<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        s += a[k] * b[k];
    }
    s
}

/// The curl-like cross product `a × b` embedded in 3-D (z only in 2-D, zero in 1-D).
#[inline(always)]
pub fn cross<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> [f64; 3] {
    match D {
        2 => [0.0, 0.0, a[0] * b[1] - a[1] * b[0]],
        3 => [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ],
        _ => [0.0; 3],
    }
}

/// An axis-aligned box `[lo, hi)`, periodic or open along each axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBox<const D: usize> {
    /// the lower corner (inside the box)
    pub lo: Vector<D>,
    /// the upper corner (excluded: the box is `[lo, hi)`)
    pub hi: Vector<D>,
    /// per axis: periodic (wrapped by [`SimBox::wrap`]) or open
    pub periodic: [bool; D],
}

impl<const D: usize> SimBox<D> {
    /// The box `[lo, hi)` with the given periodic axes.
    pub fn new(lo: Vector<D>, hi: Vector<D>, periodic: [bool; D]) -> Self {
        SimBox { lo, hi, periodic }
    }

    /// Edge length along `axis`.
    #[inline]
    pub fn length(&self, axis: usize) -> f64 {
        self.hi[axis] - self.lo[axis]
    }

    /// Maps `x` back into `[lo, hi)` along every periodic axis.
    #[inline]
    pub fn wrap(&self, x: &mut Vector<D>) {
        for k in 0..D {
            if self.periodic[k] {
                let l = self.length(k);
                if x[k] < self.lo[k] || x[k] >= self.hi[k] {
                    x[k] -= l * ((x[k] - self.lo[k]) / l).floor();
                    // guard against x == hi after rounding
                    if x[k] >= self.hi[k] {
                        x[k] -= l;
                    }
                    if x[k] < self.lo[k] {
                        x[k] = self.lo[k];
                    }
                }
            }
        }
    }

    /// True when `x` lies inside the box along every periodic axis.
    pub fn contains_periodic(&self, x: &Vector<D>) -> bool {
        (0..D).all(|k| !self.periodic[k] || (x[k] >= self.lo[k] && x[k] < self.hi[k]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_maps_points_into_the_periodic_box() {
        let b = SimBox::new([-1.0, 0.0], [1.0, 2.0], [true, false]);
        let mut x = [1.5, 3.0];
        b.wrap(&mut x);
        assert!((x[0] + 0.5).abs() < 1e-15);
        assert_eq!(x[1], 3.0);
        let mut y = [-3.25, 0.0];
        b.wrap(&mut y);
        assert!((y[0] - 0.75).abs() < 1e-15);
        assert!(b.contains_periodic(&y));
    }
}
