//! The same run gives the same bits whatever the thread count: every pass is
//! a gather whose sums run in a fixed neighbour order, and every reduction
//! over particles is order-independent (maxima, integer counts) or sequential.

mod common;

use vesph_core::kernel::KernelKind;
use vesph_core::scheme::{SchemeChoice, SCHEMES};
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

fn assert_same_bits<const D: usize>(what: &str, a: &Simulation<D>, b: &Simulation<D>) {
    let (p, q) = (&a.parts, &b.parts);
    let n = p.n_owned;
    assert_eq!(n, q.n_owned, "{what}: particle counts");
    assert_eq!(p.id[..n], q.id[..n], "{what}: particle order");
    let fields: [(&str, &[f64], &[f64]); 10] = [
        (
            "time",
            std::slice::from_ref(&a.time),
            std::slice::from_ref(&b.time),
        ),
        ("h", &p.h[..n], &q.h[..n]),
        (
            "thermal_energy",
            &p.thermal_energy[..n],
            &q.thermal_energy[..n],
        ),
        ("volume", &p.volume[..n], &q.volume[..n]),
        ("density", &p.density[..n], &q.density[..n]),
        ("pressure", &p.pressure[..n], &q.pressure[..n]),
        ("heating", &p.heating[..n], &q.heating[..n]),
        (
            "position",
            p.position[..n].as_flattened(),
            q.position[..n].as_flattened(),
        ),
        (
            "velocity",
            p.velocity[..n].as_flattened(),
            q.velocity[..n].as_flattened(),
        ),
        (
            "acceleration",
            p.acceleration[..n].as_flattened(),
            q.acceleration[..n].as_flattened(),
        ),
    ];
    for (name, x, y) in fields {
        assert_eq!(
            bits(x),
            bits(y),
            "{what}: {name} differs between thread counts"
        );
    }
}

/// Runs one case on one thread and (a few times, since how two threads
/// split the work varies from run to run) on two, and compares the bits.
fn same_bits_on_one_and_two_threads<const D: usize>(
    what: &str,
    scheme: &SchemeChoice,
    kernel: KernelKind,
    individual: bool,
) {
    let one = run::<D>(scheme, kernel, individual, 1);
    for _ in 0..3 {
        let two = run::<D>(scheme, kernel, individual, 2);
        assert_same_bits(&format!("{D}-D {what}"), &one, &two);
    }
}

/// Every scheme the engine has, with its default kernel.
fn schemes() -> Vec<(&'static str, SchemeChoice, KernelKind)> {
    SCHEMES
        .iter()
        .map(|s| {
            (
                s.name,
                SchemeChoice::from_name(s.name).unwrap(),
                s.default_kernel,
            )
        })
        .collect()
}

#[test]
fn one_and_two_threads_give_the_same_bits_for_every_scheme() {
    for (name, scheme, kernel) in schemes() {
        same_bits_on_one_and_two_threads::<2>(name, &scheme, kernel, false);
        same_bits_on_one_and_two_threads::<3>(name, &scheme, kernel, false);
    }
}

#[test]
fn individual_steps_give_the_same_bits_on_one_and_two_threads() {
    for (name, scheme, kernel) in schemes() {
        same_bits_on_one_and_two_threads::<3>(
            &format!("individual steps, {name}"),
            &scheme,
            kernel,
            true,
        );
    }
}
