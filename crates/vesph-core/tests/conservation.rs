//! Conservation of the whole family's equations of motion: periodic boxes of
//! randomly perturbed particles, a global fixed step, no viscosity, and
//! artificial conduction on in Price's unweighted form (α_u = 1, k = 0,
//! whatever the default: the strongest exchange between these particles'
//! small pressure differences): it exchanges energy between particles and
//! must not spoil either conservation law.

mod common;

use vesph_core::scheme::{
    DisphSettings, Law, PaSettings, SchemeChoice, VolumeSettings, VolumeSolver,
};
use vesph_core::sim::{Config, Simulation};

fn config(scheme: SchemeChoice, dt: f64) -> Config {
    let mut c = Config {
        scheme,
        fixed_dt: Some(dt),
        threads: 2,
        ..Config::default()
    };
    c.viscosity.alpha = 0.0;
    c.viscosity.beta = 0.0;
    c.viscosity.balsara = false;
    c.conduction.alpha = 1.0;
    c.conduction.pressure_jump_power = 0.0;
    c.smoothing.tolerance = 1e-12;
    c.smoothing.max_iterations = 100;
    if let SchemeChoice::Volume(_) = c.scheme {
        c.kernel = vesph_core::KernelKind::WendlandC2;
    }
    c
}

/// `pa` iterated to round-off, so that V is a function of the positions and energies.
fn pa(alpha: f64) -> SchemeChoice {
    SchemeChoice::PressurePower(pa_settings(alpha))
}

/// pa's settings at `alpha`, solved to round-off.
fn pa_settings(alpha: f64) -> PaSettings {
    PaSettings {
        alpha,
        tolerance: 1e-12,
        max_iterations: 2000,
        ..PaSettings::default()
    }
}

/// `volume` solved to round-off, by SOR or by CG.
fn volume(solver: VolumeSolver) -> SchemeChoice {
    SchemeChoice::Volume(VolumeSettings {
        solver,
        tolerance: 1e-12,
        max_sweeps: 2000,
        ..VolumeSettings::default()
    })
}

fn lattice_side(d: usize) -> usize {
    match d {
        1 => 64,
        2 => 16,
        _ => 8,
    }
}

/// Runs to `t_end` with fixed step `dt`; returns (max relative momentum drift
/// per unit of total |m v|, relative energy change).
fn run<const D: usize>(scheme: SchemeChoice, dt: f64, t_end: f64) -> (f64, f64) {
    let ic = common::perturbed_lattice::<D>(lattice_side(D), 0.4, 0.3, 0.5, 7);
    let mut sim = Simulation::<D>::new(ic, config(scheme, dt)).unwrap();
    let t0 = sim.totals();
    let scale: f64 = sim
        .parts
        .mass
        .iter()
        .zip(&sim.parts.velocity)
        .map(|(m, v)| m * v.iter().map(|c| c.abs()).sum::<f64>())
        .sum();
    let mut worst = 0.0f64;
    let steps = (t_end / dt).round() as usize;
    for _ in 0..steps {
        sim.step(f64::INFINITY).unwrap();
        let t = sim.totals();
        for k in 0..D {
            worst = worst.max((t.momentum[k] - t0.momentum[k]).abs() / scale);
        }
    }
    let t1 = sim.totals();
    (worst, (t1.energy() - t0.energy()).abs() / t0.energy())
}

fn check_scheme<const D: usize>(scheme: SchemeChoice) {
    let t_end = 0.08;
    let (p1, e1) = run::<D>(scheme.clone(), 0.001, t_end);
    let (p2, e2) = run::<D>(scheme.clone(), 0.0005, t_end);
    assert!(
        p1 < 1e-13 && p2 < 1e-13,
        "{scheme:?} {D}-D momentum drift {p1:e}, {p2:e}"
    );
    let order = (e1 / e2).log2();
    eprintln!("{scheme:?} {D}-D: momentum drift {p1:.1e}, {p2:.1e}; energy error {e1:.2e} -> {e2:.2e}, order {order:.2}");
    assert!(
        e1 > 1e-12,
        "{scheme:?} {D}-D: energy error {e1:e} too small to measure its order"
    );
    // Leapfrog is second order: the error must fall at least as dt^2. Measured
    // orders are 1.9-2.0 in 2-D and 3-D; in 1-D the dt^2 term nearly cancels at
    // this end time and the error falls faster (order 3-4).
    assert!(
        order > 1.8,
        "{scheme:?} {D}-D: energy error {e1:e} -> {e2:e}, order {order:.2}, expected >= 2"
    );
}

#[test]
fn ssph_conserves_momentum_and_energy_error_falls_as_dt_squared_1d() {
    check_scheme::<1>(SchemeChoice::Ssph);
}
#[test]
fn ssph_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(SchemeChoice::Ssph);
}
#[test]
fn ssph_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(SchemeChoice::Ssph);
}
#[test]
fn disph_conserves_momentum_and_energy_error_falls_as_dt_squared_1d() {
    check_scheme::<1>(SchemeChoice::Disph(DisphSettings::default()));
}
#[test]
fn disph_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(SchemeChoice::Disph(DisphSettings::default()));
}
#[test]
fn disph_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(SchemeChoice::Disph(DisphSettings::default()));
}

/// disph with the Lagrangian law (F46), (F47): the kernels at each own h
fn lagrangian_disph() -> SchemeChoice {
    SchemeChoice::Disph(DisphSettings {
        law: Law::Lagrangian,
    })
}
#[test]
fn lagrangian_disph_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(lagrangian_disph());
}
#[test]
fn lagrangian_disph_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(lagrangian_disph());
}

#[test]
fn pa_conserves_momentum_and_energy_error_falls_as_dt_squared_1d() {
    check_scheme::<1>(pa(0.25));
}
#[test]
fn pa_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(pa(0.25));
}
#[test]
fn pa_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(pa(0.25));
}
/// pa with the Lagrangian law where h follows the number density (F48)-(F50)
fn lagrangian_pa() -> SchemeChoice {
    SchemeChoice::PressurePower(PaSettings {
        law: Law::Lagrangian,
        ..pa_settings(0.25)
    })
}
#[test]
fn lagrangian_pa_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(lagrangian_pa());
}
#[test]
fn lagrangian_pa_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(lagrangian_pa());
}
#[test]
fn volume_conserves_momentum_and_energy_error_falls_as_dt_squared_1d() {
    check_scheme::<1>(volume(VolumeSolver::Sor { omega: 1.0 }));
}
#[test]
fn volume_conserves_momentum_and_energy_error_falls_as_dt_squared_2d() {
    check_scheme::<2>(volume(VolumeSolver::Sor { omega: 1.0 }));
}
#[test]
fn volume_conserves_momentum_and_energy_error_falls_as_dt_squared_3d() {
    check_scheme::<3>(volume(VolumeSolver::Cg));
}
