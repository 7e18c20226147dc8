//! The force pass on its own: the accelerations that `Simulation::new`
//! computes from the initial state (no step is taken).
//!
//! 1. Momentum: about 200 random particles in a periodic 3-D box, random
//!    velocities and energies, artificial viscosity on. Every pair term is
//!    antisymmetric, so Σ_i m_i a_i = 0 to round-off, for every scheme.
//! 2. Consistency: a periodic lattice at rest (so viscosity is inactive) with
//!    uniform density and u = u0 (1 + ε sin kx), k = 2π. The exact
//!    acceleration is a_x = -∇P/ρ = -(γ-1) u0 ε k cos kx. Every particle is
//!    interior (the box is periodic), and the SPH result is the exact one
//!    times a factor r(h) that has two parts:
//!    - the kernel's smoothing, 1 - Ŵ(k) = (kh)²/8 + O(k⁴h⁴) (F21) with Ŵ the kernel's
//!      Fourier transform and σ² = h²/4 per axis (the Dehnen & Aly 2012
//!      convention of kernel.rs): SPH's O(h²) consistency error;
//!    - the lattice's discretisation error at a fixed neighbour number, which
//!      does not fall with h (Zhu, Hernquist & Li 2015, ApJ 800, 6). With
//!      S(h) = Σ_j W_ij / n and G(h) = -Σ_j (x_ij)² W'(r_ij) / (r_ij n), the
//!      lattice sums that are 1 in the continuum, the notes' form
//!      (formulations.md (F14)) has the factor L = G/S = 1 + (1/3) d ln S / d ln h
//!      (formulations.md (F22)), while grad-h SPH's f_i = S/G (F20) cancels it
//!      exactly: L = 1 for ssph.
//!
//! The test computes Ŵ(k) by quadrature and L by lattice sums, and checks at
//! n = 8, 16, 32 per side that L - r is the O(h²) smoothing error: positive,
//! below 1 - Ŵ(k) at each n, falling at least 3× per halving of h (4× for h²),
//! and r extrapolating (Richardson) to L.

mod common;

use std::f64::consts::PI;

use vesph_core::scheme::{DisphSettings, Law, PaSettings, SchemeChoice, VolumeSettings};
use vesph_core::sim::{Config, InitialState, Simulation};
use vesph_core::{Kernel, KernelKind};

const GAMMA: f64 = 5.0 / 3.0;

fn schemes() -> Vec<(&'static str, SchemeChoice)> {
    vec![
        ("ssph", SchemeChoice::Ssph),
        ("disph", SchemeChoice::Disph(DisphSettings::default())),
        (
            "disph (lagrangian)",
            SchemeChoice::Disph(DisphSettings {
                law: Law::Lagrangian,
            }),
        ),
        (
            "pa",
            SchemeChoice::PressurePower(PaSettings {
                tolerance: 1e-12,
                max_iterations: 2000,
                ..PaSettings::default()
            }),
        ),
        (
            "volume",
            SchemeChoice::Volume(VolumeSettings {
                tolerance: 1e-12,
                max_sweeps: 2000,
                ..VolumeSettings::default()
            }),
        ),
    ]
}

/// The default physics (viscosity α = 1, β = 3, Balsara switch on), h solved
/// to 1e-12 so that the smoothing solve adds no noise of its own; Wendland C2
/// for `volume`, whose matrix needs a positive definite kernel.
fn config(scheme: SchemeChoice) -> Config {
    let volume = matches!(scheme, SchemeChoice::Volume(_));
    let mut c = Config {
        scheme,
        gamma: GAMMA,
        threads: 2,
        ..Config::default()
    };
    if volume {
        c.kernel = KernelKind::WendlandC2;
    }
    c.smoothing.tolerance = 1e-12;
    c.smoothing.max_iterations = 100;
    c
}

/// 216 particles of a 6³ lattice, each moved anywhere in its cell (a random
/// set without a Poisson set's near-coincident pairs), velocities up to ±0.4
/// (the sound speed is about 0.75), energies 1 ± 0.4. The volume scheme gets
/// moves of up to ±0.3 spacings: with moves up to ±0.5 its A V = 1 has a
/// negative V (-1.1e-3 at particle 157), which it refuses (formulations.md §4).
fn random_box(volume: bool) -> InitialState<3> {
    let jitter = if volume { 0.6 } else { 1.0 };
    common::perturbed_lattice::<3>(6, jitter, 0.8, 0.8, 2024)
}

#[test]
fn force_pass_conserves_momentum_to_round_off_with_viscosity_on() {
    for (name, scheme) in schemes() {
        let volume = matches!(scheme, SchemeChoice::Volume(_));
        let sim = Simulation::<3>::new(random_box(volume), config(scheme)).unwrap();
        let p = &sim.parts;
        let n = sim.len();
        let mut total = [0.0f64; 3];
        let mut scale = 0.0f64;
        for i in 0..n {
            for (k, t) in total.iter_mut().enumerate() {
                *t += p.mass[i] * p.acceleration[i][k];
            }
            scale += p.mass[i] * p.acceleration[i].iter().map(|a| a * a).sum::<f64>().sqrt();
        }
        let residual = total.iter().map(|t| t.abs()).fold(0.0, f64::max) / scale;
        // viscosity must really act: approaching pairs heat (conduction, which
        // only exchanges energy, adds nothing to this sum but round-off)
        let viscous: f64 = (0..n).map(|i| p.dissipative_heating[i]).sum();
        let heating: f64 = (0..n).map(|i| p.heating[i].abs()).sum();
        eprintln!(
            "{name}: {n} particles, |Σ m a| / Σ m|a| = {residual:.1e}, \
             viscous heating / Σ|dU/dt| = {:.2}",
            viscous / heating
        );
        assert!(n > 150 && n < 250);
        assert!(
            viscous > 0.05 * heating,
            "{name}: viscosity is not acting ({viscous:e} of {heating:e})"
        );
        // 216 forces, each summed from ~60 terms with relative rounding 1e-16:
        // measured 2e-17 to 1.4e-16
        assert!(
            residual < 1e-14,
            "{name}: Σ m a = {total:?}, {residual:e} of Σ m |a|"
        );
    }
}

/// The pass's energy budget with viscosity and conduction on: every pair term
/// of (F12)-(F13), of the viscosity and of the conduction (Price 2008) is
/// antisymmetric, so the rate of change of the total energy,
/// Σ_i (m_i v_i·a_i + dU_i/dt), vanishes to round-off. Conduction must act
/// (hot particles lose heat to cold ones: the random energies ±20% make
/// pressure differences), and it must exchange energy, not create it. Both
/// with Price's form (α_u = 1, k = 0) and with the default weight (α_u = 8,
/// k = 2), which the ±20% differences turn down to a few per cent.
#[test]
fn force_pass_conserves_energy_to_round_off_with_conduction_on() {
    for ((name, scheme), (alpha, power)) in schemes()
        .into_iter()
        .flat_map(|s| [(s.clone(), (1.0, 0.0)), (s, (8.0, 2.0))])
    {
        let volume = matches!(scheme, SchemeChoice::Volume(_));
        let rates = |alpha_u: f64| {
            let mut c = config(scheme.clone());
            c.conduction.alpha = alpha_u;
            c.conduction.pressure_jump_power = power;
            let sim = Simulation::<3>::new(random_box(volume), c).unwrap();
            let p = &sim.parts;
            let work: Vec<f64> = (0..sim.len())
                .map(|i| {
                    p.mass[i]
                        * (0..3)
                            .map(|k| p.velocity[i][k] * p.acceleration[i][k])
                            .sum::<f64>()
                })
                .collect();
            (
                work,
                p.heating[..sim.len()].to_vec(),
                p.thermal_energy[..sim.len()].to_vec(),
            )
        };
        let name = format!("{name} (alpha_u {alpha}, k {power})");
        let (work, heating, energy) = rates(alpha);
        let (_, adiabatic, _) = rates(0.0);
        let total: f64 = work.iter().chain(&heating).sum();
        let scale: f64 = work.iter().chain(&heating).map(|x| x.abs()).sum();
        // the conductive part of each particle's dU/dt, and its sum
        let conductive: Vec<f64> = heating.iter().zip(&adiabatic).map(|(a, b)| a - b).collect();
        let exchanged: f64 = conductive.iter().map(|x| x.abs()).sum();
        let created: f64 = conductive.iter().sum();
        // the hottest particle loses heat, the coldest gains
        let hottest = (0..energy.len())
            .max_by(|&a, &b| energy[a].total_cmp(&energy[b]))
            .unwrap();
        let coldest = (0..energy.len())
            .min_by(|&a, &b| energy[a].total_cmp(&energy[b]))
            .unwrap();
        eprintln!(
            "{name}: |Σ (m v·a + dU/dt)| / Σ|.| = {:.1e}; conduction: Σ|dU/dt| {exchanged:.3e} \
             ({:.2} of Σ|dU/dt|), Σ dU/dt {created:.1e}",
            total.abs() / scale,
            exchanged / heating.iter().map(|x| x.abs()).sum::<f64>()
        );
        assert!(
            total.abs() < 1e-14 * scale,
            "{name}: energy rate {total:e} of {scale:e}"
        );
        assert!(
            exchanged > 0.01 * heating.iter().map(|x| x.abs()).sum::<f64>(),
            "{name}: conduction is not acting ({exchanged:e})"
        );
        // the conductive sum is the difference of two sums of ~216 terms each
        assert!(
            created.abs() < 1e-13 * scale,
            "{name}: conduction creates {created:e}"
        );
        assert!(
            conductive[hottest] < 0.0 && conductive[coldest] > 0.0,
            "{name}: conduction does not take heat from hot to cold ({:e}, {:e})",
            conductive[hottest],
            conductive[coldest]
        );
    }
}

/// Ŵ(k) = ∫ W(r, h) cos(k x) d³r = ∫₀^H W(r, h) 4π r² sin(kr)/(kr) dr, by Simpson's rule.
fn kernel_transform(kind: KernelKind, k: f64, h: f64) -> f64 {
    let kernel = Kernel::new(kind, 3);
    let support = kernel.support_ratio() * h;
    let steps = 4000;
    let dr = support / steps as f64;
    let f = |r: f64| {
        if r == 0.0 {
            0.0
        } else {
            kernel.w(r, h) * 4.0 * PI * r * r * (k * r).sin() / (k * r)
        }
    };
    let mut s = f(0.0) + f(support);
    for i in 1..steps {
        s += f(i as f64 * dr) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * dr / 3.0
}

/// The lattice sums S = Σ_j W_ij / n and G = -Σ_j x_ij² W'(r_ij) / (r_ij n) on a
/// cubic lattice of spacing 1 with smoothing length `h` (in spacings); both are
/// 1 for the continuum.
fn lattice_sums(kind: KernelKind, h: f64) -> (f64, f64) {
    let kernel = Kernel::new(kind, 3);
    let m = (kernel.support_ratio() * h).ceil() as i64;
    let (mut s, mut g) = (0.0, 0.0);
    for a in -m..=m {
        for b in -m..=m {
            for c in -m..=m {
                let (x, y, z) = (a as f64, b as f64, c as f64);
                let r = (x * x + y * y + z * z).sqrt();
                s += kernel.w(r, h);
                if r > 0.0 {
                    g -= x * x * kernel.dw_dr(r, h) / r;
                }
            }
        }
    }
    (s, g)
}

struct Gradient {
    /// Σ a_x a_exact / Σ a_exact²: the factor r(h) the pass applied
    ratio: f64,
    /// max_i |a_x,i - ratio a_exact(x_i)| / amplitude: what a factor does not explain
    shape: f64,
    /// max_i |a_y,i|, |a_z,i| / amplitude
    transverse: f64,
    /// the mean h, in lattice spacings
    h_dx: f64,
}

/// The acceleration on an n³ lattice at rest with u = u0 (1 + ε sin kx).
fn pressure_gradient(scheme: SchemeChoice, n: usize) -> Gradient {
    let (u0, eps, k) = (1.0, 1e-3, 2.0 * PI);
    let mut ic = common::perturbed_lattice::<3>(n, 0.0, 0.0, 0.0, 1);
    for (u, x) in ic.internal_energy.iter_mut().zip(&ic.position) {
        *u = u0 * (1.0 + eps * (k * x[0]).sin());
    }
    let sim = Simulation::<3>::new(ic, config(scheme)).unwrap();
    let (p, owned) = (&sim.parts, sim.len());
    let amplitude = (GAMMA - 1.0) * u0 * eps * k;
    let exact = |i: usize| -amplitude * (k * p.position[i][0]).cos();
    let num: f64 = (0..owned).map(|i| p.acceleration[i][0] * exact(i)).sum();
    let den: f64 = (0..owned).map(|i| exact(i) * exact(i)).sum();
    let ratio = num / den;
    let (mut shape, mut transverse) = (0.0f64, 0.0f64);
    for i in 0..owned {
        let a = p.acceleration[i];
        shape = shape.max((a[0] - ratio * exact(i)).abs() / amplitude);
        transverse = transverse.max(a[1].abs().max(a[2].abs()) / amplitude);
    }
    let h_dx = p.h[..owned].iter().sum::<f64>() / owned as f64 * n as f64;
    Gradient {
        ratio,
        shape,
        transverse,
        h_dx,
    }
}

#[test]
fn force_pass_gives_minus_grad_p_over_rho_to_second_order_in_h() {
    for (name, scheme) in schemes() {
        let kind = config(scheme.clone()).kernel;
        let runs: Vec<(usize, Gradient)> = [8, 16, 32]
            .into_iter()
            .map(|n| (n, pressure_gradient(scheme.clone(), n)))
            .collect();
        // h/dx is the same at every n (fixed η), so is the lattice factor
        let (s, g) = lattice_sums(kind, runs[2].1.h_dx);
        // (the grad-h factor of ssph and of the Lagrangian disph cancels the lattice factor, F22)
        let lattice = if name == "ssph" || name == "disph (lagrangian)" {
            1.0
        } else {
            g / s
        };
        let mut excess = Vec::new();
        for (n, r) in &runs {
            let kh = 2.0 * PI * r.h_dx / *n as f64;
            let smoothing = 1.0 - kernel_transform(kind, 2.0 * PI, r.h_dx / *n as f64);
            let e = lattice - r.ratio;
            eprintln!(
                "{name} {n}³: kh = {kh:.3}, a/a_exact - 1 = {:+.3e}, L - a/a_exact = {e:+.3e}, \
                 1 - Ŵ(k) = {smoothing:.3e}, shape {:.1e}, transverse {:.1e}",
                r.ratio - 1.0,
                r.shape,
                r.transverse
            );
            // at rest on a lattice nothing pushes across the wave, and the error
            // is a factor on the exact sinusoid (errors O(ε) below it)
            assert!(
                r.transverse < 1e-9,
                "{name} {n}³: transverse {:e}",
                r.transverse
            );
            assert!(r.shape < 1e-3, "{name} {n}³: shape error {:e}", r.shape);
            // the kernel smooths the pressure gradient at most once (disph and pa
            // smooth P itself too, but the p_i term of (p_i + p_j) undoes it at
            // leading order), and damps it (but in the Lagrangian disph, (F46))
            assert!(
                (e > 0.0 || name == "disph (lagrangian)") && e.abs() < 1.02 * smoothing,
                "{name} {n}³: L - a/a_exact = {e:e}, 1 - Ŵ(k) = {smoothing:e}"
            );
            excess.push(e);
        }
        let falls = [excess[0] / excess[1], excess[1] / excess[2]];
        // Richardson: r(h) = r(0) + c h², so r(0) = r(h/2) + (r(h/2) - r(h)) / 3
        let limit = runs[2].1.ratio + (runs[2].1.ratio - runs[1].1.ratio) / 3.0;
        eprintln!(
            "{name}: L - a/a_exact falls {:.2}×, {:.2}× per halving of h; \
             extrapolated a/a_exact - 1 = {:+.3e}, lattice factor L - 1 = {:+.3e}",
            falls[0],
            falls[1],
            limit - 1.0,
            lattice - 1.0
        );
        // (the Lagrangian disph overshoots, +4.7%, +1.8%, +0.48% at 8³, 16³, 32³, and
        // reaches second order only from 16³: 2.7× then 3.7×)
        let asymptotic = if name == "disph (lagrangian)" { 1 } else { 0 };
        for f in &falls[asymptotic..] {
            assert!(*f > 3.0, "{name}: error {excess:?} falls slower than h²");
        }
        assert!(
            (limit - lattice).abs() < 1e-3,
            "{name}: the h → 0 limit {limit} is not the lattice factor {lattice}"
        );
    }
}
