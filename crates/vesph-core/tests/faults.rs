//! A step that fails changes nothing: the state before it is put back whole.

mod common;

use vesph_core::sim::{Config, Simulation};

/// Every owned particle's position, velocity, thermal energy, h and volume, bit for bit.
fn state(sim: &Simulation<2>) -> Vec<u64> {
    let p = &sim.parts;
    let mut bits = Vec::new();
    for i in 0..p.n_owned {
        for k in 0..2 {
            bits.push(p.position[i][k].to_bits());
            bits.push(p.velocity[i][k].to_bits());
        }
        for v in [p.thermal_energy[i], p.h[i], p.volume[i], p.pressure[i]] {
            bits.push(v.to_bits());
        }
    }
    bits
}

#[test]
fn a_failed_step_restores_the_state_before_it() {
    // a fixed step far above the Courant limit drives the flow to a failure within a few steps
    let ic = common::perturbed_lattice::<2>(12, 0.2, 0.8, 0.5, 3);
    let config = Config {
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
                assert_eq!(state(&sim), before, "the failed step changed the particles");
                assert_eq!((sim.steps, sim.time), (steps, time));
                failed = Some((e.message, before));
                break;
            }
        }
    }
    let (message, before) = failed.expect("the oversized step must fail");
    // the engine is still usable, and the same step fails the same way again
    let before_steps = sim.steps;
    let again = sim.step(f64::INFINITY).unwrap_err();
    assert_eq!(again.message, message);
    assert_eq!(state(&sim), before);
    assert_eq!(sim.steps, before_steps);
    assert!((0..sim.parts.n_owned).all(|i| sim.parts.thermal_energy[i] > 0.0));
}
