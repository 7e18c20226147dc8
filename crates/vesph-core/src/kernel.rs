//! SPH smoothing kernels.
//!
//! # Convention
//!
//! We follow Dehnen & Aly (2012, MNRAS 425, 1068) and SWIFT. The *smoothing
//! length* `h` is twice the kernel's standard deviation, `h = 2σ` with
//! `σ² = (1/D) ∫ r² W d^D r`, and the compact support radius is `H = γ_K h`.
//! Every kernel is written as
//!
//! ```text
//!     W(r, h) = C_D / H^D · f(q),    q = r / H ∈ [0, 1],    W = 0 for r ≥ H,
//! ```
//!
//! with `C_D` chosen so that `∫ W d^D r = 1`, i.e. `C_D S_D ∫₀¹ f(q) q^(D-1) dq = 1`
//! (`S_1 = 2`, `S_2 = 2π`, `S_3 = 4π`). Then `γ_K = H/(2σ) = ½ √(D I_{D-1} / I_{D+1})`
//! with `I_k = ∫₀¹ f q^k dq`. Both were obtained by exact rational integration of
//! the polynomials (sympy); the closed forms are given next to the constants below,
//! and the tests re-check them by quadrature.
//!
//! Shapes: cubic M4 `(1-q)³ - 4(½-q)³₊`; quintic M6 `(1-q)⁵ - 6(⅔-q)⁵₊ + 15(⅓-q)⁵₊`;
//! Wendland (1995) functions, using the 1-D forms in 1-D and the 3-D forms
//! (positive definite up to 3-D) in 2-D and 3-D.
//!
//! All arguments are expected to satisfy `r ≥ 0`, `h > 0`.

use std::f64::consts::PI;

/// Which kernel function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelKind {
    /// the cubic M4 B-spline, `(1-q)³ - 4(½-q)³₊` ("cubic")
    CubicSpline,
    /// the quintic M6 B-spline, `(1-q)⁵ - 6(⅔-q)⁵₊ + 15(⅓-q)⁵₊` ("quintic")
    QuinticSpline,
    /// the Wendland (1995) C² function ("wendland-c2")
    WendlandC2,
    /// the Wendland (1995) C⁴ function ("wendland-c4")
    WendlandC4,
    /// the Wendland (1995) C⁶ function ("wendland-c6")
    WendlandC6,
}

use KernelKind::*;

impl KernelKind {
    /// The kernel's own η of h = η V^(1/D) (`hydro.eta: 0`): 1.2348, 48 nominal
    /// neighbours with the cubic spline in 3-D as in SWIFT, for all but Wendland C4,
    /// which takes 1.5: there its lattice sum Σ_j W_ij / n is within 0.2% of 1 and
    /// the volume-element form's gradient factor (formulations.md (F22)) within 0.6%,
    /// in 1-D to 3-D, where η = 1.2348 leaves 0.7% and 2.5% (Wendland C2: 2.2% and 6.3%).
    pub fn default_eta(&self) -> f64 {
        match self {
            WendlandC4 => 1.5,
            _ => 1.2348,
        }
    }

    /// Every kernel, in the order error messages list their names.
    pub const ALL: [KernelKind; 5] = [
        CubicSpline,
        QuinticSpline,
        WendlandC2,
        WendlandC4,
        WendlandC6,
    ];

    /// Parse the user-facing name: "cubic", "quintic", "wendland-c2", "wendland-c4", "wendland-c6".
    /// Unknown names give an error listing the valid names.
    pub fn from_name(name: &str) -> Result<KernelKind, String> {
        let found = Self::ALL.into_iter().find(|k| k.name() == name);
        found.ok_or_else(|| {
            let valid: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
            format!("unknown kernel '{name}'; valid names: {}", valid.join(", "))
        })
    }

    /// The user-facing name (inverse of [`KernelKind::from_name`]).
    pub fn name(&self) -> &'static str {
        match self {
            CubicSpline => "cubic",
            QuinticSpline => "quintic",
            WendlandC2 => "wendland-c2",
            WendlandC4 => "wendland-c4",
            WendlandC6 => "wendland-c6",
        }
    }

    /// True for the Wendland kernels (positive definite up to 3-D).
    pub fn is_positive_definite(&self) -> bool {
        matches!(self, WendlandC2 | WendlandC4 | WendlandC6)
    }
}

/// Concrete polynomial shape f(q) (Wendland functions differ between 1-D and 2/3-D).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Shape {
    Cubic,
    Quintic,
    W2Line,
    W4Line,
    W6Line,
    W2,
    W4,
    W6,
}

/// (f(q), f'(q)) for 0 ≤ q ≤ 1. Inner pieces of the splines are expanded so that
/// f' → 0 at q = 0 without cancellation; all else is kept in factored form (accurate as q → 1).
#[inline(always)]
fn shape_eval(shape: Shape, q: f64) -> (f64, f64) {
    let t = 1.0 - q;
    let t2 = t * t;
    let t4 = t2 * t2;
    match shape {
        // q < 1/2: 1/2 - 3q² + 3q³;  else (1-q)³.
        Shape::Cubic if q < 0.5 => (0.5 + q * q * (3.0 * q - 3.0), q * (9.0 * q - 6.0)),
        Shape::Cubic => (t2 * t, -3.0 * t2),
        // q < 1/3: 22/81 - 20/9 q² + 10q⁴ - 10q⁵;  else (1-q)⁵ - 6(2/3-q)⁵₊.
        Shape::Quintic if q < 1.0 / 3.0 => {
            let q2 = q * q;
            let f = 22.0 / 81.0 + q2 * (-20.0 / 9.0 + q2 * (10.0 - 10.0 * q));
            (f, q * (-40.0 / 9.0 + q2 * (40.0 - 50.0 * q)))
        }
        Shape::Quintic => {
            let s = (2.0 / 3.0 - q).max(0.0);
            let s4 = (s * s) * (s * s);
            (t4 * t - 6.0 * s4 * s, -5.0 * (t4 - 6.0 * s4))
        }
        // 1-D Wendland: (1-q)³(1+3q), (1-q)⁵(1+5q+8q²), (1-q)⁷(1+7q+19q²+21q³).
        Shape::W2Line => (t2 * t * (1.0 + 3.0 * q), -12.0 * q * t2),
        Shape::W4Line => (
            t4 * t * (1.0 + q * (5.0 + 8.0 * q)),
            -14.0 * q * t4 * (1.0 + 4.0 * q),
        ),
        Shape::W6Line => {
            let t6 = t4 * t2;
            let f = t6 * t * (1.0 + q * (7.0 + q * (19.0 + 21.0 * q)));
            (f, -6.0 * q * t6 * (3.0 + q * (18.0 + 35.0 * q)))
        }
        // 3-D Wendland (2-D, 3-D): (1-q)⁴(1+4q), (1-q)⁶(1+6q+35/3q²), (1-q)⁸(1+8q+25q²+32q³).
        Shape::W2 => (t4 * (1.0 + 4.0 * q), -20.0 * q * t2 * t),
        Shape::W4 => {
            let t5 = t4 * t;
            let f = t5 * t * (1.0 + q * (6.0 + 35.0 / 3.0 * q));
            (f, -56.0 / 3.0 * q * t5 * (1.0 + 5.0 * q))
        }
        Shape::W6 => {
            let t7 = t4 * t2 * t;
            let f = t7 * t * (1.0 + q * (8.0 + q * (25.0 + 32.0 * q)));
            (f, -22.0 * q * t7 * (1.0 + q * (7.0 + 16.0 * q)))
        }
    }
}

/// (shape, C_D, γ_K) for a kernel and dimension; closed forms from exact polynomial
/// integration (γ_K evaluated here with correctly rounded sqrt, i.e. to full precision).
/// γ_K (1-D / 2-D / 3-D): cubic 1.732051 / 1.778002 / 1.825742; quintic 2.121320 /
/// 2.158130 / 2.195775; Wendland C2 1.620185 / 1.897367 / 1.936492; C4 1.936492 /
/// 2.171241 / 2.207940; C6 2.207940 / 2.415229 / 2.449490.
fn constants(kind: KernelKind, dim: usize) -> (Shape, f64, f64) {
    use Shape::*;
    let s = f64::sqrt;
    match (kind, dim) {
        (CubicSpline, 1) => (Cubic, 8.0 / 3.0, s(3.0)),
        (CubicSpline, 2) => (Cubic, 80.0 / (7.0 * PI), 7.0 * s(62.0) / 31.0),
        (CubicSpline, 3) => (Cubic, 16.0 / PI, s(30.0) / 3.0),
        (QuinticSpline, 1) => (Quintic, 243.0 / 40.0, 3.0 * s(2.0) / 2.0),
        (QuinticSpline, 2) => (Quintic, 15309.0 / (478.0 * PI), 3.0 * s(3973614.0) / 2771.0),
        (QuinticSpline, 3) => (Quintic, 2187.0 / (40.0 * PI), 3.0 * s(105.0) / 14.0),
        (WendlandC2, 1) => (W2Line, 5.0 / 4.0, s(42.0) / 4.0),
        (WendlandC2, 2) => (W2, 7.0 / PI, 3.0 * s(10.0) / 5.0),
        (WendlandC2, 3) => (W2, 21.0 / (2.0 * PI), s(15.0) / 2.0),
        (WendlandC4, 1) => (W4Line, 3.0 / 2.0, s(15.0) / 2.0),
        (WendlandC4, 2) => (W4, 9.0 / PI, s(231.0) / 7.0),
        (WendlandC4, 3) => (W4, 495.0 / (32.0 * PI), s(78.0) / 4.0),
        (WendlandC6, 1) => (W6Line, 55.0 / 32.0, s(78.0) / 4.0),
        (WendlandC6, 2) => (W6, 78.0 / (7.0 * PI), s(210.0) / 6.0),
        (WendlandC6, 3) => (W6, 1365.0 / (64.0 * PI), s(6.0)),
        _ => panic!("kernel dimension must be 1, 2 or 3, got {dim}"),
    }
}

/// A kernel normalised for one dimension D in {1,2,3}.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    kind: KernelKind,
    shape: Shape,
    dim: usize,
    /// C_D: normalisation of f(q) / H^D.
    norm: f64,
    /// γ_K = H/h.
    gamma: f64,
}

impl Kernel {
    /// Panics if `dim` is not in 1..=3.
    pub fn new(kind: KernelKind, dim: usize) -> Kernel {
        let (shape, norm, gamma) = constants(kind, dim);
        Kernel {
            kind,
            shape,
            dim,
            norm,
            gamma,
        }
    }

    /// Which kernel function this is.
    pub fn kind(&self) -> KernelKind {
        self.kind
    }

    /// The dimension D it is normalised for.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// γ_K = H/h: support radius over smoothing length.
    pub fn support_ratio(&self) -> f64 {
        self.gamma
    }

    /// W(r, h), units 1/length^D. Exactly 0 for r ≥ H.
    #[inline(always)]
    pub fn w(&self, r: f64, h: f64) -> f64 {
        self.w_dw(r, h).0
    }

    /// dW/dr at (r, h).
    #[inline(always)]
    pub fn dw_dr(&self, r: f64, h: f64) -> f64 {
        self.w_dw(r, h).1
    }

    /// (W, dW/dr) together.
    #[inline(always)]
    pub fn w_dw(&self, r: f64, h: f64) -> (f64, f64) {
        let big_h = self.gamma * h;
        if r >= big_h {
            return (0.0, 0.0);
        }
        let hinv = 1.0 / big_h;
        let q = r * hinv;
        let (f, df) = shape_eval(self.shape, q);
        let hinv_d = match self.dim {
            1 => hinv,
            2 => hinv * hinv,
            _ => hinv * hinv * hinv,
        };
        let c = self.norm * hinv_d; // C_D / H^D
        (c * f, (c * hinv) * df)
    }

    /// (W, dW/dr) at (r, h) for a support radius given by its inverse 1/H,
    /// without the branch at the support's edge (q is clamped to 1, where every
    /// shape has f = f' = 0): exactly (0, 0) for r ≥ H.
    #[inline(always)]
    pub fn w_dw_clamped(&self, r: f64, inv_support: f64) -> (f64, f64) {
        let q = (r * inv_support).min(1.0);
        let (f, df) = shape_eval(self.shape, q);
        let hinv_d = match self.dim {
            1 => inv_support,
            2 => inv_support * inv_support,
            _ => inv_support * inv_support * inv_support,
        };
        let c = self.norm * hinv_d;
        (c * f, (c * inv_support) * df)
    }

    /// dW/dr like [`Self::dw_dr_inv`], without the branch at the support's edge:
    /// q is clamped to 1, where every shape's f'(1) = 0, so r ≥ H gives exactly 0.
    /// For the force loop, where r < H holds for only one of the pair's two supports.
    #[inline(always)]
    pub fn dw_dr_inv_clamped(&self, r: f64, inv_support: f64) -> f64 {
        self.w_dw_clamped(r, inv_support).1
    }

    /// dW/dr at r for a support radius given by its inverse 1/H (no division).
    #[inline(always)]
    pub fn dw_dr_inv(&self, r: f64, inv_support: f64) -> f64 {
        let q = r * inv_support;
        if q >= 1.0 {
            return 0.0;
        }
        let (_, df) = shape_eval(self.shape, q);
        let hinv_d = match self.dim {
            1 => inv_support,
            2 => inv_support * inv_support,
            _ => inv_support * inv_support * inv_support,
        };
        self.norm * hinv_d * inv_support * df
    }

    /// dW/dh at fixed r: -(D W + r dW/dr)/h.
    #[inline]
    pub fn dw_dh(&self, r: f64, h: f64) -> f64 {
        let (w, dw) = self.w_dw(r, h);
        -(self.dim as f64 * w + r * dw) / h
    }

    /// Volume of the support sphere (radius γ_K η) in units of the particle
    /// volume, for h = η · (volume)^(1/D).
    pub fn nominal_neighbours(&self, eta: f64) -> f64 {
        let x = self.gamma * eta;
        match self.dim {
            1 => 2.0 * x,
            2 => PI * x * x,
            _ => 4.0 / 3.0 * PI * x * x * x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_kernels() -> impl Iterator<Item = Kernel> {
        KernelKind::ALL
            .into_iter()
            .flat_map(|k| (1..=3).map(move |d| Kernel::new(k, d)))
    }

    fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
        assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
    }

    /// ∫₀^H g(r) S_D r^(D-1) dr, composite Simpson; panel ends hit the knots H/3, H/2, 2H/3.
    fn radial_integral(k: &Kernel, big_h: f64, g: impl Fn(f64) -> f64) -> f64 {
        let (n, dr) = (6000, big_h / 6000.0);
        let shell = [2.0, 2.0 * PI, 4.0 * PI][k.dim() - 1];
        let val = |i: usize| {
            let r = i as f64 * dr;
            g(r) * shell * r.powi(k.dim() as i32 - 1)
        };
        let sum: f64 = (1..n).map(|i| (2 + 2 * (i % 2)) as f64 * val(i)).sum();
        (sum + val(0) + val(n)) * dr / 3.0
    }

    #[test]
    fn integral_is_one_in_every_dimension() {
        let h = 0.37;
        for k in all_kernels() {
            let big_h = k.support_ratio() * h;
            let integral = radial_integral(&k, big_h, |r| k.w(r, h));
            assert_close(integral, 1.0, 1e-6, &format!("{k:?}"));
            for x in [1.0, 1.0 + 1e-15, 1.0001, 10.0] {
                assert_eq!(k.w(x * big_h, h), 0.0);
                assert_eq!(k.w_dw(x * big_h, h), (0.0, 0.0));
            }
            assert!(k.w(0.0, h) > 0.0 && k.w(0.999_999 * big_h, h) >= 0.0);
        }
    }

    #[test]
    fn clamped_gradient_matches_and_vanishes_outside() {
        for kind in KernelKind::ALL {
            for dim in 1..=3 {
                let k = Kernel::new(kind, dim);
                for m in 0..=130 {
                    let r = m as f64 / 100.0;
                    let (a, b) = (k.dw_dr_inv(r, 1.0), k.dw_dr_inv_clamped(r, 1.0));
                    assert!(a == b, "{kind:?} {dim}-D at r = {r}: {a} vs {b}");
                    let h = 1.0 / k.support_ratio();
                    let (w, dw) = k.w_dw(r, h);
                    let (wc, dwc) = k.w_dw_clamped(r, 1.0);
                    assert!(
                        (w - wc).abs() <= 1e-14 * w.abs().max(1.0)
                            && (dw - dwc).abs() <= 1e-14 * dw.abs().max(1.0),
                        "{kind:?} {dim}-D at r = {r}: ({w}, {dw}) vs ({wc}, {dwc})"
                    );
                }
            }
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let h = 1.3;
        for k in all_kernels() {
            let big_h = k.support_ratio() * h;
            let scale = k.w(0.0, h) / h; // absolute floor near zeros of the derivative
            let (n, e, eh) = (97, 1e-5 * big_h, 1e-5 * h);
            for i in 0..n {
                let r = big_h * (i as f64 + 0.5) / n as f64; // avoids the spline knots
                let fd = (k.w(r + e, h) - k.w(r - e, h)) / (2.0 * e);
                let an = k.dw_dr(r, h);
                assert_close(
                    fd,
                    an,
                    1e-6 * (an.abs() + scale),
                    &format!("dW/dr {k:?} r={r}"),
                );
                let fd = (k.w(r, h + eh) - k.w(r, h - eh)) / (2.0 * eh);
                let an = k.dw_dh(r, h);
                assert_close(
                    fd,
                    an,
                    1e-6 * (an.abs() + scale),
                    &format!("dW/dh {k:?} r={r}"),
                );
            }
            assert_eq!(k.dw_dr(0.0, h), 0.0);
        }
    }

    #[test]
    fn support_ratio_is_twice_sigma_convention() {
        let h = 0.8;
        for k in all_kernels() {
            let big_h = k.support_ratio() * h;
            let m2 = radial_integral(&k, big_h, |r| r * r * k.w(r, h));
            let sigma = (m2 / k.dim() as f64).sqrt();
            assert_close(
                big_h / (2.0 * sigma),
                k.support_ratio(),
                1e-6,
                &format!("{k:?}"),
            );
        }
        let g = |kind, d| Kernel::new(kind, d).support_ratio();
        assert_close(g(CubicSpline, 1), 1.732051, 1e-6, "cubic 1-D");
        assert_close(g(CubicSpline, 2), 1.778002, 1e-6, "cubic 2-D");
        assert_close(g(CubicSpline, 3), 1.825742, 1e-6, "cubic 3-D");
        assert_close(g(WendlandC2, 1), 1.620185, 1e-6, "C2 1-D");
        assert_close(g(WendlandC2, 2), 1.897367, 1e-6, "C2 2-D");
        assert_close(g(WendlandC2, 3), 1.936492, 1e-6, "C2 3-D");
    }

    #[test]
    fn cubic_eta_1_2348_gives_48_neighbours_in_3d() {
        let n = Kernel::new(CubicSpline, 3).nominal_neighbours(1.2348);
        assert_close(n, 48.0, 0.1, "N_ngb");
    }

    #[test]
    fn w_dw_agrees_with_w_and_dw_dr() {
        let h = 0.9;
        for k in all_kernels() {
            for i in 0..=300 {
                let r = k.support_ratio() * h * i as f64 / 250.0;
                let (w, dw) = k.w_dw(r, h);
                assert_eq!(w.to_bits(), k.w(r, h).to_bits());
                assert_eq!(dw.to_bits(), k.dw_dr(r, h).to_bits());
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for kind in KernelKind::ALL {
            assert_eq!(KernelKind::from_name(kind.name()), Ok(kind));
            assert_eq!(
                kind.is_positive_definite(),
                kind.name().starts_with("wendland")
            );
        }
        let err = KernelKind::from_name("gaussian").unwrap_err();
        assert!(err.contains("gaussian") && err.contains("wendland-c6") && err.contains("cubic"));
    }

    #[test]
    #[should_panic]
    fn new_panics_outside_1_to_3_dimensions() {
        let _ = Kernel::new(CubicSpline, 4);
    }
}
