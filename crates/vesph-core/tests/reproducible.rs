//! The same run gives the same bits whatever the thread count: every pass is
//! a gather whose sums run in a fixed neighbour order, and every reduction
//! over particles is order-independent (maxima, integer counts) or sequential.

mod common;

use vesph_core::kernel::KernelKind;
use vesph_core::scheme::SchemeChoice;
use vesph_core::sim::{Config, InitialState, Simulation};

/// A jittered periodic lattice with random velocities and energies, whose
/// given smoothing lengths are half the solved ones: the first smoothing pass
/// outgrows the ghost layer built for them and widens it, which is where the
/// thread split once leaked into the results (the pass stopped at the first
/// particle that outgrew it, leaving the others' h half-solved).
fn lattice<const D: usize>(n: usize) -> InitialState<D> {
    let mut ic = common::perturbed_lattice::<D>(n, 0.4, 0.1, 0.6, 11);
    ic.h = Some(vec![0.5 * 1.2348 / n as f64; ic.position.len()]);
    ic
}

fn run<const D: usize>(
    scheme: &SchemeChoice,
    kernel: KernelKind,
    individual: bool,
    threads: usize,
) -> Simulation<D> {
    let config = Config {
        scheme: scheme.clone(),
        kernel,
        threads,
        individual_steps: individual,
        ..Config::default()
    };
    let mut sim = Simulation::<D>::new(lattice::<D>(if D == 2 { 16 } else { 8 }), config).unwrap();
    for _ in 0..4 {
        sim.step(f64::INFINITY).unwrap();
    }
    sim
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn vec_bits<const D: usize>(v: &[[f64; D]]) -> Vec<u64> {
    v.iter().flatten().map(|x| x.to_bits()).collect()
}

fn assert_same_bits<const D: usize>(what: &str, a: &Simulation<D>, b: &Simulation<D>) {
    let (p, q) = (&a.parts, &b.parts);
    let n = p.n_owned;
    assert_eq!(n, q.n_owned, "{what}: particle counts");
    assert_eq!(p.id[..n], q.id[..n], "{what}: particle order");
    assert_eq!(
        a.time.to_bits(),
        b.time.to_bits(),
        "{what}: time {} vs {}",
        a.time,
        b.time
    );
    for (name, x, y) in [
        ("h", &p.h, &q.h),
        ("thermal_energy", &p.thermal_energy, &q.thermal_energy),
        ("volume", &p.volume, &q.volume),
        ("density", &p.density, &q.density),
        ("pressure", &p.pressure, &q.pressure),
        ("heating", &p.heating, &q.heating),
    ] {
        assert_eq!(
            bits(&x[..n]),
            bits(&y[..n]),
            "{what}: {name} differs between thread counts"
        );
    }
    for (name, x, y) in [
        ("position", &p.position, &q.position),
        ("velocity", &p.velocity, &q.velocity),
        ("acceleration", &p.acceleration, &q.acceleration),
    ] {
        assert_eq!(
            vec_bits(&x[..n]),
            vec_bits(&y[..n]),
            "{what}: {name} differs between thread counts"
        );
    }
}

fn schemes() -> Vec<(&'static str, SchemeChoice, KernelKind)> {
    ["ssph", "disph", "pa", "volume"]
        .into_iter()
        .map(|name| {
            let kernel = if name == "volume" {
                KernelKind::WendlandC2
            } else {
                KernelKind::CubicSpline
            };
            (name, SchemeChoice::from_name(name).unwrap(), kernel)
        })
        .collect()
}

#[test]
fn one_and_two_threads_give_the_same_bits_for_every_scheme() {
    for (name, scheme, kernel) in schemes() {
        // how two threads split the work varies from run to run: try a few
        let one = run::<2>(&scheme, kernel, false, 1);
        for _ in 0..3 {
            let two = run::<2>(&scheme, kernel, false, 2);
            assert_same_bits(&format!("2-D {name}"), &one, &two);
        }
        let one = run::<3>(&scheme, kernel, false, 1);
        for _ in 0..3 {
            let two = run::<3>(&scheme, kernel, false, 2);
            assert_same_bits(&format!("3-D {name}"), &one, &two);
        }
    }
}

#[test]
fn individual_steps_give_the_same_bits_on_one_and_two_threads() {
    for (name, scheme, kernel) in schemes() {
        let one = run::<3>(&scheme, kernel, true, 1);
        for _ in 0..3 {
            let two = run::<3>(&scheme, kernel, true, 2);
            assert_same_bits(&format!("3-D individual steps, {name}"), &one, &two);
        }
    }
}
