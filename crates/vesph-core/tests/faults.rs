//! A step that fails changes nothing: the state before it is put back whole.

mod common;

use vesph_core::particles::{Column, Particles};
use vesph_core::scheme::SchemeChoice;
use vesph_core::sim::{Config, Simulation};

/// Every owned particle's every field but the scratch that means nothing
/// between steps, bit for bit: those a failed step puts back
/// (`FieldInfo::restored`), and the fixed ones it must not have changed.
fn state(sim: &Simulation<2>) -> Vec<u64> {
    let p = &sim.parts;
    let mut bits = Vec::new();
    for f in Particles::<2>::FIELDS
        .iter()
        .filter(|f| f.restored || f.checkpointed)
    {
        match p.column(f.name).unwrap() {
            Column::Scalar(v) => bits.extend(v.iter().map(|x| x.to_bits())),
            Column::Vector(v) => bits.extend(v.iter().flatten().map(|x| x.to_bits())),
            Column::Id(v) => bits.extend(&v),
            Column::Count(v) => bits.extend(v.iter().map(|&c| c as u64)),
        }
    }
    bits
}

/// Steps `scheme` with a fixed step far above the Courant limit, which
/// drives the flow to a failure within a few steps, and checks that the
/// failed step put every restored field back.
fn check_failed_step_is_undone(scheme: SchemeChoice) {
    let name = scheme.info().name;
    let ic = common::perturbed_lattice::<2>(12, 0.2, 0.8, 0.5, 3);
    let config = Config {
        scheme,
        fixed_dt: Some(0.5),
        threads: 1,
        ..Config::default()
    };
    let mut sim = Simulation::<2>::new(ic, config).unwrap();
    let mut failed = None;
    for _ in 0..50 {
        let (before, steps, time) = (state(&sim), sim.steps, sim.time);
        match sim.step(f64::INFINITY) {
            Ok(_) => continue,
            Err(e) => {
                assert!(
                    state(&sim) == before,
                    "{name}: the failed step changed the particles"
                );
                assert_eq!((sim.steps, sim.time), (steps, time), "{name}");
                failed = Some((e.message, before));
                break;
            }
        }
    }
    let (message, before) =
        failed.unwrap_or_else(|| panic!("{name}: the oversized step must fail"));
    // the engine is still usable, and the same step fails the same way again
    let before_steps = sim.steps;
    let again = sim.step(f64::INFINITY).unwrap_err();
    assert_eq!(again.message, message, "{name}");
    assert!(
        state(&sim) == before,
        "{name}: the second failure changed the particles"
    );
    assert_eq!(sim.steps, before_steps, "{name}");
    assert!(
        (0..sim.parts.n_owned).all(|i| sim.parts.thermal_energy[i] > 0.0),
        "{name}"
    );
}

#[test]
fn a_failed_step_restores_the_state_before_it_for_every_scheme() {
    for name in ["ssph", "disph", "pa", "volume"] {
        check_failed_step_is_undone(SchemeChoice::from_name(name).unwrap());
    }
}

/// A step that fails part-way, undone, then taken again, gives the bits of the
/// same step in a twin that never failed: what a failed step leaves out of its
/// restore point (the ghosts, the fixed fields, the scratch, and the fields the
/// settings never write, such as the viscosity switch's memory without the
/// switch) cannot matter.
fn check_retry_matches_a_twin(scheme: SchemeChoice, individual_steps: bool, switch: bool) {
    let name = scheme.info().name;
    let ic = common::perturbed_lattice::<2>(12, 0.3, 0.4, 0.5, 5);
    let mut config = Config {
        scheme,
        individual_steps,
        threads: 1,
        ..Config::default()
    };
    config.viscosity.time_dependent = switch;
    let mut sim = Simulation::<2>::new(ic.clone(), config.clone()).unwrap();
    let mut twin = Simulation::<2>::new(ic, config).unwrap();
    for _ in 0..3 {
        sim.step(f64::INFINITY).unwrap();
        twin.step(f64::INFINITY).unwrap();
    }
    // a viscosity β of NaN fails the force pass, after the drift and the volume pass
    let beta = sim.config.viscosity.beta;
    sim.config.viscosity.beta = f64::NAN;
    let before = state(&sim);
    let e = sim
        .step(f64::INFINITY)
        .expect_err("a NaN signal velocity must fail the step");
    assert!(e.message.contains("not finite"), "{name}: {}", e.message);
    assert!(
        state(&sim) == before,
        "{name}: the failed step changed the particles"
    );
    sim.config.viscosity.beta = beta;
    for _ in 0..2 {
        sim.step(f64::INFINITY).unwrap();
        twin.step(f64::INFINITY).unwrap();
    }
    assert_eq!((sim.steps, sim.time), (twin.steps, twin.time), "{name}");
    assert!(
        state(&sim) == state(&twin),
        "{name} (individual steps: {individual_steps}, switch: {switch}): the retried run left its twin"
    );
}

#[test]
fn a_retried_step_gives_the_bits_of_a_run_that_never_failed() {
    for name in ["ssph", "disph", "pa", "volume"] {
        for individual in [false, true] {
            for switch in [false, true] {
                check_retry_matches_a_twin(
                    SchemeChoice::from_name(name).unwrap(),
                    individual,
                    switch,
                );
            }
        }
    }
}
