"""One run for test_mpi.py, launched as `mpirun -n N python mpi_case.py ...` (or
plainly, for the serial reference): PROBLEM DIM RESOLUTION SCHEME[:SOLVER] STEPS OUT.

Takes STEPS global steps and writes the particle arrays, sorted by ID, and the
time to OUT (.npz) from rank 0. With INDIVIDUAL_STEPS set, the steps are
individual (each engine step is a cycle through the time bins). With GRAVITY_ONLY,
the hydrodynamic forces are off. THREADS (default 1) sets the threads per rank. With CHECKPOINT_AT, the run stops there,
writes a checkpoint (with DISTRIBUTED_CHECKPOINT, a file per rank and a
master file), and a new engine resumed from it takes the rest.
"""

import os
import sys

import numpy as np

from vesph import Simulation
from vesph.parallel import is_root


def strip(resolution, **params):
    """A periodic 2-D strip only four spacings high, narrower than two supports,
    so that one sweep cell spans its height and particles neighbour their own
    periodic images: a contact (density 1 | 2 at equal pressure) and a wave."""
    n = int(resolution)
    x, y = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(4) + 0.5) / n, indexing="ij")
    x, y = x.ravel(), y.ravel()
    rho = np.where(x < 0.5, 1.0, 2.0)
    vel = np.stack([0.1 * np.sin(2 * np.pi * x), np.zeros_like(x)], axis=1)
    return Simulation(np.stack([x, y], axis=1), vel, rho / n**2, 1.0 / (0.4 * rho), box=[1.0, 4.0 / n],
                      **params)


def main(problem, dim, resolution, scheme, steps, out):
    name, _, solver = scheme.partition(":")
    extra = {"scheme_solver": solver} if solver else {}
    if os.environ.get("INDIVIDUAL_STEPS"):
        extra["individual_steps"] = True
    if os.environ.get("GRAVITY_ONLY"):
        extra["hydro_forces"] = False
    if os.environ.get("LAGRANGIAN_LAW"):
        extra["scheme_law"] = "lagrangian"
    if os.environ.get("DISSIPATION_SWITCHES"):
        # the time-dependent viscosity (off by default) and conduction at Price's strength, not the default 8
        extra.update(conduction_alpha=1.0, viscosity_time_dependent=True)
    threads = int(os.environ.get("THREADS", "1"))
    if problem == "strip":
        sim = strip(resolution, scheme=name, threads=threads, **extra)
    else:
        sim = Simulation.from_problem(problem, dim=int(dim), resolution=int(resolution), scheme=name,
                                      threads=threads, **extra)
    split = int(os.environ.get("CHECKPOINT_AT", "0"))
    engine = sim.engine
    for k in range(int(steps)):
        if split and k == split:
            from vesph.checkpoint import write_checkpoint
            from vesph.run import resume_state

            # every rank writes into the directory rank 0 names (rank 0 writes the file)
            out_dir = os.environ["CHECKPOINT_DIR"]
            write_checkpoint(out_dir, engine, params_yaml=sim.params.to_yaml(), next_snapshot=1,
                             e0=engine.totals()["energy"], problem=sim.problem,
                             distributed=bool(os.environ.get("DISTRIBUTED_CHECKPOINT")))
            engine.gather_words(np.zeros(1))  # every rank waits for the file
            engine = resume_state(out_dir)[2]
        engine.step()
    a = engine.arrays()
    order = np.argsort(a["ids"])
    # particle updates over every rank: which time bins the particles took
    updates = engine.gather_words(np.array([float(engine.timings()["particle_updates"])])).sum()
    totals = engine.totals()  # every rank takes part
    if is_root():
        np.savez(out, time=engine.time, updates=updates,
                 totals=np.hstack([np.ravel(totals[k]) for k in sorted(totals)]),
                 boundaries=engine.timings()["substeps"], **{k: np.asarray(v)[order] for k, v in a.items()})


if __name__ == "__main__":
    main(*sys.argv[1:7])
