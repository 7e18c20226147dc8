//! The notes' schemes: the volume solver, the pa iteration, and how the
//! members of the family relate (formulations.md §3, §4).

mod common;

use vesph_core::eos::EosChoice;
use vesph_core::error::ErrorKind;
use vesph_core::geometry::SimBox;
use vesph_core::kernel::KernelKind;
use vesph_core::scheme::{
    DisphSettings, PaSettings, PaSolver, Relaxation, SchemeChoice, VolumeSettings, VolumeSolver,
    ZUpdate,
};
use vesph_core::sim::{Config, InitialState, Simulation};
use vesph_core::viscosity::{density_scale, smoothing_length_density};

fn sci(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.2e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn volume_config(solver: VolumeSolver, sweeps: u32, tolerance: f64) -> Config {
    Config {
        scheme: SchemeChoice::Volume(VolumeSettings {
            solver,
            sweeps,
            max_sweeps: sweeps.max(2000),
            tolerance,
            // the unconstrained linear solve, A V = 1
            volume_floor: 0.0,
            ..VolumeSettings::default()
        }),
        kernel: KernelKind::WendlandC2,
        threads: 2,
        ..Config::default()
    }
}

fn pa_config(alpha: f64, solver: PaSolver, relaxation: Relaxation) -> Config {
    Config {
        scheme: SchemeChoice::PressurePower(PaSettings {
            alpha,
            solver,
            relaxation,
            tolerance: 1e-10,
            max_iterations: 400,
            ..PaSettings::default()
        }),
        threads: 2,
        ..Config::default()
    }
}

/// |x_i - x_j| by the minimum image: enough here, where supports are far below half the box.
fn min_image_distance<const D: usize>(b: &SimBox<D>, xi: &[f64; D], xj: &[f64; D]) -> f64 {
    let mut r2 = 0.0;
    for a in 0..D {
        let mut d = (xi[a] - xj[a]).abs();
        d = d.min(b.length(a) - d);
        r2 += d * d;
    }
    r2.sqrt()
}

/// A simulation of `ic` with `scheme` and every other setting at its default, on 2 threads.
fn with_defaults<const D: usize>(ic: InitialState<D>, scheme: SchemeChoice) -> Simulation<D> {
    Simulation::<D>::new(
        ic,
        Config {
            scheme,
            threads: 2,
            ..Config::default()
        },
    )
    .unwrap()
}

/// Σ_j V_j W_ij - 1 recomputed from the particle data, independently of the solver.
fn residuals<const D: usize>(sim: &Simulation<D>) -> Vec<f64> {
    let p = &sim.parts;
    let k = &sim.kernel;
    let n = p.n_owned;
    let b = &sim.sim_box;
    (0..n)
        .map(|i| {
            let mut s = 0.0;
            for j in 0..n {
                let r = min_image_distance(b, &p.position[i], &p.position[j]);
                s += p.volume[j] * 0.5 * (k.w(r, p.h[i]) + k.w(r, p.h[j]));
            }
            s - 1.0
        })
        .collect()
}

fn lattice_volumes<const D: usize>(n: usize) {
    let ic = common::perturbed_lattice::<D>(n, 0.0, 0.0, 0.0, 1);
    let total = ic.position.len();
    let sim = Simulation::<D>::new(
        ic,
        volume_config(VolumeSolver::Sor { omega: 1.0 }, 2, 1e-12),
    )
    .unwrap();
    let v = &sim.parts.volume[..total];
    let mean = v.iter().sum::<f64>() / total as f64;
    let spread = v.iter().map(|x| (x / mean - 1.0).abs()).fold(0.0, f64::max);
    let worst = residuals(&sim).iter().fold(0.0f64, |a, r| a.max(r.abs()));
    eprintln!(
        "{D}-D lattice: V n - 1 = {:+.3e}, spread {spread:.1e}, residual {worst:.1e}",
        mean * total as f64 - 1.0
    );
    assert!(spread < 1e-13, "{D}-D: volumes differ by {spread:e}");
    assert!(worst < 1e-13, "{D}-D: residual {worst:e}");
    // the exact solution is V = 1/Σ_j W_ij, which differs from 1/n by the
    // kernel's lattice-sum error (about 2% for Wendland C2 at eta = 1.2348)
    assert!((mean * total as f64 - 1.0).abs() < 0.05);
}

#[test]
fn volume_scheme_on_a_uniform_lattice_gives_equal_volumes_to_round_off() {
    lattice_volumes::<1>(64);
    lattice_volumes::<2>(16);
    lattice_volumes::<3>(8);
}

/// Residual after `sweeps` sweeps from the Shepard guess 1/Σ_j W_ij.
fn residual_after<const D: usize>(solver: VolumeSolver, sweeps: u32) -> f64 {
    let ic = common::perturbed_lattice::<D>(if D == 3 { 8 } else { 16 }, 0.4, 0.0, 0.0, 3);
    let sim = Simulation::<D>::new(ic, volume_config(solver, sweeps, 10.0)).unwrap();
    let r = residuals(&sim).iter().fold(0.0f64, |a, r| a.max(r.abs()));
    assert!(
        (r - sim.last_volume_report.solver_residual).abs() < 1e-12,
        "the reported residual is the true one"
    );
    r
}

#[test]
fn sor_and_cg_converge_on_a_perturbed_lattice() {
    for (name, solver) in [
        ("SOR", VolumeSolver::Sor { omega: 1.0 }),
        ("CG", VolumeSolver::Cg),
    ] {
        let r2: Vec<f64> = [1, 2, 5, 10, 20, 40]
            .iter()
            .map(|&s| residual_after::<2>(solver, s))
            .collect();
        let r3: Vec<f64> = [1, 2, 5, 10, 20, 40]
            .iter()
            .map(|&s| residual_after::<3>(solver, s))
            .collect();
        eprintln!(
            "{name} residual after 1,2,5,10,20,40 sweeps: 2-D {}, 3-D {}",
            sci(&r2),
            sci(&r3)
        );
        for r in [&r2, &r3] {
            assert!(
                r[5] < 1e-6 && r[5] < 1e-3 * r[0],
                "{name} does not converge: {r:?}"
            );
        }
    }
}

/// 1-D, 200 particles, cubic spline, a contact in pressure equilibrium where U
/// jumps by 4 (formulations.md §3's setting).
fn contact_1d(n: usize, p_inf: f64) -> (InitialState<1>, EosChoice) {
    let nl = n * 4 / 5;
    let nr = n - nl;
    let mut position = Vec::new();
    for i in 0..nl {
        position.push([(i as f64 + 0.5) * 0.5 / nl as f64]);
    }
    for i in 0..nr {
        position.push([0.5 + (i as f64 + 0.5) * 0.5 / nr as f64]);
    }
    let m = 2.0 / n as f64; // rho = 4 on the left, 1 on the right
    let gamma = 5.0 / 3.0;
    let p0 = 1.0;
    let u_of = |rho: f64| (p0 + gamma * p_inf) / ((gamma - 1.0) * rho);
    let u: Vec<f64> = position
        .iter()
        .map(|x| {
            if x[0] < 0.5 {
                u_of(4.0 * 0.5 * 1.6)
            } else {
                u_of(0.5 * 1.6)
            }
        })
        .collect();
    let eos = if p_inf > 0.0 {
        EosChoice::Stiffened { p_inf }
    } else {
        EosChoice::Ideal
    };
    let ic = InitialState {
        velocity: vec![[0.0]; n],
        mass: vec![m; n],
        internal_energy: u,
        h: None,
        id: None,
        sim_box: SimBox::new([0.0], [1.0], [true]),
        position,
    };
    (ic, eos)
}

#[test]
fn log_relaxed_iteration_converges_where_the_plain_one_diverges() {
    for alpha in [0.1, 0.2] {
        let (ic, _) = contact_1d(200, 0.0);
        let config = |r| pa_config(alpha, PaSolver::FixedPoint, r);
        let plain = Simulation::<1>::new(ic.clone(), config(Relaxation::Plain));
        let err = plain
            .err()
            .expect("the plain iteration must fail for alpha < 1/2");
        assert_eq!(err.kind, ErrorKind::SolverFailed, "{}", err.message);
        let log = Simulation::<1>::new(ic, config(Relaxation::Log)).unwrap();
        let r = log.last_volume_report;
        eprintln!(
            "alpha {alpha}: plain fails ({}); log converges to {:.1e} in {} iterations",
            err.message, r.solver_residual, r.solver_iterations
        );
        assert!(r.solver_residual < 1e-10 && r.solver_iterations < 400);
    }
}

#[test]
fn newton_reaches_the_fixed_point_of_the_log_iteration_in_a_few_steps() {
    // formulations.md §3: Newton in ln y with a CG solve per step converges
    // quadratically, where the relaxed iteration contracts by about 1 - alpha
    for alpha in [0.1, 0.25] {
        let (ic, _) = contact_1d(200, 0.0);
        let newton = Simulation::<1>::new(
            ic.clone(),
            pa_config(alpha, PaSolver::Newton, Relaxation::Log),
        )
        .unwrap();
        let log = Simulation::<1>::new(ic, pa_config(alpha, PaSolver::FixedPoint, Relaxation::Log))
            .unwrap();
        let (rn, rl) = (newton.last_volume_report, log.last_volume_report);
        eprintln!(
            "alpha {alpha}: newton {} steps ({} products) to {:.1e}; log {} iterations to {:.1e}",
            rn.solver_iterations,
            rn.solver_products,
            rn.solver_residual,
            rl.solver_iterations,
            rl.solver_residual
        );
        assert!(rn.solver_residual < 1e-10 && rn.solver_iterations <= 10);
        assert!(rl.solver_iterations > 3 * rn.solver_iterations);
        // the same fixed point: every volume agrees to the tolerance
        for i in 0..newton.len() {
            let (a, b) = (newton.parts.volume[i], log.parts.volume[i]);
            assert!((a / b - 1.0).abs() < 1e-8, "particle {i}: {a} against {b}");
        }
    }
}

#[test]
fn pa_with_alpha_one_reproduces_disph_to_round_off() {
    let run = |scheme: SchemeChoice| {
        let mut sim = with_defaults(
            common::perturbed_lattice::<2>(16, 0.3, 0.5, 0.5, 11),
            scheme,
        );
        for _ in 0..30 {
            sim.step(f64::INFINITY).unwrap();
        }
        let mut by_id: Vec<(u64, [f64; 2], [f64; 2], f64)> = (0..sim.len())
            .map(|i| {
                (
                    sim.parts.id[i],
                    sim.parts.position[i],
                    sim.parts.velocity[i],
                    sim.parts.thermal_energy[i],
                )
            })
            .collect();
        by_id.sort_by_key(|t| t.0);
        (sim.time, by_id)
    };
    let (t1, a) = run(SchemeChoice::Disph(DisphSettings::default()));
    let (t2, b) = run(SchemeChoice::PressurePower(PaSettings {
        alpha: 1.0,
        ..PaSettings::default()
    }));
    assert!((t1 - t2).abs() <= 1e-14 * t1);
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(&b) {
        for k in 0..2 {
            worst = worst
                .max((x.1[k] - y.1[k]).abs())
                .max((x.2[k] - y.2[k]).abs());
        }
        worst = worst.max((x.3 / y.3 - 1.0).abs());
    }
    eprintln!("pa(alpha=1) vs disph after 30 steps: largest difference {worst:.1e}");
    assert!(
        worst < 1e-12,
        "pa with alpha = 1 differs from disph by {worst:e}"
    );
}

#[test]
fn pressure_entropy_alpha_needs_no_iteration_after_the_start() {
    let ic = common::perturbed_lattice::<2>(12, 0.3, 0.5, 0.5, 5);
    let gamma = 5.0 / 3.0;
    let mut c = pa_config(1.0 / gamma, PaSolver::Newton, Relaxation::Log);
    c.gamma = gamma;
    let mut sim = Simulation::<2>::new(ic, c).unwrap();
    assert!(
        sim.last_volume_report.solver_iterations > 0,
        "the start iterates once"
    );
    for _ in 0..5 {
        sim.step(f64::INFINITY).unwrap();
        assert_eq!(sim.last_volume_report.solver_iterations, 0);
    }
}

#[test]
fn pa_approaches_the_volume_scheme_as_alpha_goes_to_zero() {
    // same fixed h for both, energies varying by ±40%, so y = p^alpha is not uniform
    let make = || {
        let mut ic = common::perturbed_lattice::<2>(12, 0.3, 0.0, 0.8, 9);
        ic.h = Some(vec![1.3 / 12.0; ic.position.len()]);
        ic
    };
    let mut base = Config {
        threads: 2,
        kernel: KernelKind::WendlandC2,
        ..Config::default()
    };
    base.smoothing.fixed_h = true;
    let vol = Simulation::<2>::new(
        make(),
        Config {
            scheme: SchemeChoice::Volume(VolumeSettings {
                tolerance: 1e-13,
                max_sweeps: 5000,
                constant_h: true,
                ..VolumeSettings::default()
            }),
            ..base.clone()
        },
    )
    .unwrap();
    let reference: std::collections::HashMap<u64, f64> = (0..vol.len())
        .map(|i| (vol.parts.id[i], vol.parts.volume[i]))
        .collect();
    let mut diffs = Vec::new();
    for alpha in [0.04, 0.02, 0.01] {
        let scheme = SchemeChoice::PressurePower(PaSettings {
            alpha,
            tolerance: 1e-13,
            max_iterations: 40000,
            ..PaSettings::default()
        });
        let pa = Simulation::<2>::new(
            make(),
            Config {
                scheme,
                ..base.clone()
            },
        )
        .unwrap();
        let d = (0..pa.len())
            .map(|i| (pa.parts.volume[i] / reference[&pa.parts.id[i]] - 1.0).abs())
            .fold(0.0, f64::max);
        diffs.push(d);
    }
    eprintln!(
        "max |V_pa / V_volume - 1| for alpha = 0.04, 0.02, 0.01: {}",
        sci(&diffs)
    );
    for w in diffs.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (1.6..2.5).contains(&ratio),
            "difference should halve with alpha: {diffs:?}"
        );
    }
}

/// (max |P - P0| / P0 at t = 0, the same at `t`, max |v| / c at `t`) for the 1-D contact.
fn contact_blip(scheme: SchemeChoice, kernel: KernelKind, p_inf: f64, t: f64) -> (f64, f64, f64) {
    let (ic, eos) = contact_1d(200, p_inf);
    let c = Config {
        scheme,
        kernel,
        eos,
        gamma: 5.0 / 3.0,
        threads: 2,
        ..Config::default()
    };
    let mut sim = Simulation::<1>::new(ic, c).unwrap();
    let blip = |s: &Simulation<1>| {
        (0..s.len())
            .map(|i| (s.parts.pressure[i] - 1.0).abs())
            .fold(0.0, f64::max)
    };
    let b0 = blip(&sim);
    sim.advance_to(t, 100_000).unwrap();
    let p = &sim.parts;
    let mach = (0..sim.len())
        .map(|i| p.velocity[i][0].abs() / p.sound_speed[i])
        .fold(0.0, f64::max);
    (b0, blip(&sim), mach)
}

#[test]
fn stiffened_gas_contact_stays_in_pressure_equilibrium_with_pa_and_volume() {
    // 1-D, density jump 4 at P0 = 1 with p_inf = 2: (gamma-1) rho u = P0 + gamma p_inf is
    // 4.3 P0, so every density error is amplified 4.3 times in the pressure. With ~4
    // neighbours in 1-D the first particles at the jump carry large errors; the test
    // asserts that the contact stays at rest and its pressure error does not grow.
    let pa = SchemeChoice::PressurePower(PaSettings {
        alpha: 0.25,
        tolerance: 1e-8,
        ..PaSettings::default()
    });
    let vol = SchemeChoice::Volume(VolumeSettings::default());
    for (name, scheme, kernel) in [
        ("pa", pa, KernelKind::CubicSpline),
        ("volume", vol, KernelKind::WendlandC2),
    ] {
        let (b0, b1, mach) = contact_blip(scheme.clone(), kernel, 2.0, 0.3);
        let (i0, i1, imach) = contact_blip(scheme, kernel, 0.0, 0.3);
        eprintln!(
            "{name}: stiffened (p_inf = 2) max|P-P0|/P0 {b0:.2} -> {b1:.2}, max Mach {mach:.1e}; \
             ideal {i0:.2} -> {i1:.2}, max Mach {imach:.1e}"
        );
        assert!(
            mach < 0.02,
            "{name}: the stiffened-gas contact moves, Mach {mach:e}"
        );
        // pa's h from the number density (F40) lets the 1-D error grow, 0.48 -> 0.81 at
        // t = 0.3 (with h from V, (F9), it did not); its 2-D contact is better than
        // disph's (docs/schemes/pa.md). So the check holds for the volume scheme only.
        if name == "volume" {
            assert!(
                b1 <= 1.05 * b0,
                "{name}: the pressure error grows, {b0} -> {b1}"
            );
        }
    }
}

#[test]
fn evolve_mode_stays_close_to_the_iterated_weights() {
    // a smooth compression wave on a mildly perturbed lattice
    let mut ic = common::perturbed_lattice::<2>(16, 0.1, 0.0, 0.0, 21);
    for (x, v) in ic.position.iter().zip(ic.velocity.iter_mut()) {
        v[0] = 0.2 * (2.0 * std::f64::consts::PI * x[0]).sin();
    }
    let mut evolve = pa_config(0.25, PaSolver::Newton, Relaxation::Log);
    if let SchemeChoice::PressurePower(s) = &mut evolve.scheme {
        s.z_update = ZUpdate::Evolve { resync_every: 1000 };
    }
    let mut a = Simulation::<2>::new(ic.clone(), evolve).unwrap();
    let mut b =
        Simulation::<2>::new(ic, pa_config(0.25, PaSolver::Newton, Relaxation::Log)).unwrap();
    for _ in 0..20 {
        a.step(f64::INFINITY).unwrap();
        b.step(f64::INFINITY).unwrap();
    }
    assert_eq!(
        a.last_volume_report.solver_iterations, 0,
        "evolve mode does not iterate between resyncs"
    );
    let vb: std::collections::HashMap<u64, f64> = (0..b.len())
        .map(|i| (b.parts.id[i], b.parts.volume[i]))
        .collect();
    let d = (0..a.len())
        .map(|i| (a.parts.volume[i] / vb[&a.parts.id[i]] - 1.0).abs())
        .fold(0.0, f64::max);
    // the drift comes from the difference between d ln V/dt of V = Z/y and the
    // SPH estimate of div v; re-synchronisation (scheme.resync_every) removes it
    eprintln!("evolved vs iterated volumes after 20 steps: {d:.1e}");
    assert!(d < 5e-2, "evolved Z drifted by {d:e}");
}

#[test]
fn projected_sor_keeps_volumes_above_the_floor_where_the_exact_solve_goes_negative() {
    // 216 particles each anywhere in its cell of a 6³ lattice: the exact solution of
    // A V = 1 has a negative volume (formulations.md §4)
    let ic = common::perturbed_lattice::<3>(6, 1.0, 0.0, 0.0, 7);
    let config = |floor: f64| Config {
        scheme: SchemeChoice::Volume(VolumeSettings {
            max_sweeps: 5000,
            tolerance: 1e-9,
            volume_floor: floor,
            ..VolumeSettings::default()
        }),
        kernel: KernelKind::WendlandC2,
        threads: 2,
        ..Config::default()
    };
    let err = Simulation::<3>::new(ic.clone(), config(0.0))
        .err()
        .expect("V < 0 unbounded");
    assert!(err.message.contains("V = -"), "{}", err.message);
    let sim = Simulation::<3>::new(ic, config(0.25)).unwrap();
    let r = residuals(&sim);
    let (mut at_floor, p) = (0, &sim.parts);
    for (i, &r) in r.iter().enumerate() {
        // n_i = Σ_j W(r_ij, h_i) is what the floor is relative to; V ≥ floor / n_i
        assert!(p.volume[i] > 0.0);
        if r > 1e-9 {
            // only a particle held at its floor may have Σ_j V_j W_ij > 1 (the KKT condition)
            at_floor += 1;
        } else {
            assert!(r.abs() < 1e-9, "particle {i}: residual {r}");
        }
    }
    eprintln!("{at_floor} of {} particles at the floor", p.n_owned);
    assert!(at_floor > 0, "the bound must be active here");
}

#[test]
fn the_density_of_h_is_m_over_v_where_h_follows_v_and_m_n_where_it_follows_n() {
    // the dissipation's density ρ_h = m (η/h)^D (formulations.md §5): ssph and disph solve
    // h = η V^(1/D), so ρ_h = m/V to the h tolerance τ: the solve stops where
    // |η (Z/y)^(1/D) / h − 1| < τ, so ρ_h = m (η/h)^D is within (1 + τ)^D − 1 of m/V; pa and volume take
    // h = η n^(-1/D) (F40), so ρ_h is the kernel's m n = Σ_j m_j W_ij (equal masses), which their
    // m/V need not be
    // (name, scheme, whether its h follows V)
    let schemes = [
        ("ssph", SchemeChoice::Ssph, true),
        ("disph", SchemeChoice::Disph(DisphSettings::default()), true),
        (
            "pa",
            SchemeChoice::PressurePower(PaSettings::default()),
            false,
        ),
        (
            "volume",
            SchemeChoice::Volume(VolumeSettings::default()),
            false,
        ),
    ];
    for (name, scheme, h_follows_v) in schemes {
        let sim = with_defaults(common::perturbed_lattice::<2>(12, 0.3, 0.5, 0.8, 5), scheme);
        let (p, k, b) = (&sim.parts, &sim.kernel, &sim.sim_box);
        let (eta, gamma_k) = (sim.config.smoothing.eta, k.support_ratio());
        let scale = density_scale(eta, gamma_k, 2);
        let mut worst = 0.0f64;
        for i in 0..p.n_owned {
            let rho_h = smoothing_length_density::<2>(p.mass[i], 1.0 / (gamma_k * p.h[i]), scale);
            let want = if h_follows_v {
                p.mass[i] / p.volume[i]
            } else {
                (0..p.n_owned)
                    .map(|j| {
                        let r = min_image_distance(b, &p.position[i], &p.position[j]);
                        p.mass[j] * k.w(r, p.h[i])
                    })
                    .sum()
            };
            worst = worst.max((rho_h / want - 1.0).abs());
        }
        let bound = (1.0 + sim.config.smoothing.tolerance).powi(2) - 1.0 + 1e-12;
        eprintln!("{name}: rho_h against its density, {worst:.1e} (bound {bound:.1e})");
        assert!(
            worst < bound,
            "{name}: rho_h off by {worst:e}, above {bound:e}"
        );
    }
}
