//! Python bindings of the vesph engine: one `Engine` class over 1-, 2- and
//! 3-D simulations. Arrays come in as float64 numpy arrays and leave as new
//! numpy arrays; the GIL is released while the engine runs.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use vesph_core::eos::EosChoice;
use vesph_core::error::{Error, ErrorKind};
use vesph_core::geometry::SimBox;
use vesph_core::kernel::{Kernel, KernelKind};
use vesph_core::particles::{Column, FieldInfo, FieldRef, FieldType, Particles};
use vesph_core::scheme::{Relaxation, SchemeChoice, VolumeSolver, ZUpdate};
use vesph_core::sim::{Config, InitialState, Simulation};
use vesph_core::smoothing::SmoothingSettings;
use vesph_core::viscosity::Viscosity;

/// The engine's error as the matching `vesph.errors` exception (which keeps
/// ValueError or RuntimeError as its base).
fn to_py(e: Error) -> PyErr {
    let class = match e.kind {
        ErrorKind::InvalidInput => "InputError",
        ErrorKind::SolverFailed => "SolverError",
        ErrorKind::NonPhysical => "NonPhysicalError",
        ErrorKind::Unusable => "EngineUnusable",
        ErrorKind::GhostsTooNarrow { .. } | ErrorKind::GhostsTooShallow => "RunFailed",
    };
    Python::attach(|py| {
        py.import("vesph.errors")
            .and_then(|m| m.getattr(class))
            .and_then(|c| c.call1((e.message.as_str(),)))
            .map(PyErr::from_value)
            .unwrap_or_else(|_| match e.kind {
                ErrorKind::InvalidInput => PyValueError::new_err(e.message.clone()),
                _ => PyRuntimeError::new_err(e.message.clone()),
            })
    })
}

enum Inner {
    D1(Simulation<1>),
    D2(Simulation<2>),
    D3(Simulation<3>),
}

/// Runs `$body` with `$s` bound to the simulation of whichever dimension.
macro_rules! dispatch {
    ($inner:expr, $s:ident => $body:expr) => {
        match $inner {
            Inner::D1($s) => $body,
            Inner::D2($s) => $body,
            Inner::D3($s) => $body,
        }
    };
}

/// The scheme `name` with its own settings from `options` (the parameter
/// file's `scheme:` keys other than `name`); missing keys keep their defaults.
fn scheme_choice(name: &str, options: Option<&Bound<'_, PyDict>>) -> PyResult<SchemeChoice> {
    let mut choice = SchemeChoice::from_name(name).map_err(PyValueError::new_err)?;
    let Some(opts) = options else {
        return Ok(choice);
    };
    let get = |key: &str| -> PyResult<Option<Bound<'_, PyAny>>> { opts.get_item(key) };
    let bad =
        |key: &str, v: &str| PyValueError::new_err(format!("scheme.{key}: unknown value '{v}'"));
    let known: &[&str] = match &mut choice {
        SchemeChoice::PressurePower(s) => {
            if let Some(v) = get("alpha")? {
                s.alpha = v.extract()?;
            }
            if let Some(v) = get("tolerance")? {
                s.tolerance = v.extract()?;
            }
            if let Some(v) = get("max_iterations")? {
                s.max_iterations = v.extract()?;
            }
            let resync: u64 = match get("resync_every")? {
                Some(v) => v.extract()?,
                None => 10,
            };
            if let Some(v) = get("z_update")? {
                let v: String = v.extract()?;
                s.z_update = match v.as_str() {
                    "iterate" => ZUpdate::Iterate,
                    "evolve" => ZUpdate::Evolve {
                        resync_every: resync,
                    },
                    _ => return Err(bad("z_update", &v)),
                };
            }
            if let Some(v) = get("relaxation")? {
                let v: String = v.extract()?;
                s.relaxation = match v.as_str() {
                    "log" => Relaxation::Log,
                    "plain" => Relaxation::Plain,
                    _ => return Err(bad("relaxation", &v)),
                };
            }
            &[
                "alpha",
                "tolerance",
                "max_iterations",
                "resync_every",
                "z_update",
                "relaxation",
            ]
        }
        SchemeChoice::Volume(s) => {
            let omega: f64 = match get("omega")? {
                Some(v) => v.extract()?,
                None => 1.0,
            };
            s.solver = VolumeSolver::Sor { omega };
            if let Some(v) = get("solver")? {
                let v: String = v.extract()?;
                s.solver = match v.as_str() {
                    "sor" => VolumeSolver::Sor { omega },
                    "cg" => VolumeSolver::Cg,
                    _ => return Err(bad("solver", &v)),
                };
            }
            if let Some(v) = get("sweeps")? {
                s.sweeps = v.extract()?;
            }
            if let Some(v) = get("max_sweeps")? {
                s.max_sweeps = v.extract()?;
            }
            if let Some(v) = get("tolerance")? {
                s.tolerance = v.extract()?;
            }
            if let Some(v) = get("h_mode")? {
                let v: String = v.extract()?;
                s.constant_h = match v.as_str() {
                    "constant" => true,
                    "adaptive" => false,
                    _ => return Err(bad("h_mode", &v)),
                };
            }
            &[
                "omega",
                "solver",
                "sweeps",
                "max_sweeps",
                "tolerance",
                "h_mode",
            ]
        }
        _ => &[],
    };
    for key in opts.keys() {
        let key: String = key.extract()?;
        if !known.contains(&key.as_str()) {
            return Err(PyValueError::new_err(format!(
                "scheme.{key} is not a setting of scheme {name}"
            )));
        }
    }
    Ok(choice)
}

fn vectors<const D: usize>(name: &str, a: &PyReadonlyArray2<f64>) -> PyResult<Vec<[f64; D]>> {
    let a = a.as_array();
    if a.ncols() != D {
        return Err(PyValueError::new_err(format!(
            "{name} must have {D} columns for a {D}-D run, got {}",
            a.ncols()
        )));
    }
    Ok(a.rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect())
}

fn fixed<const D: usize>(name: &str, v: &[f64]) -> PyResult<[f64; D]> {
    v.try_into().map_err(|_| {
        PyValueError::new_err(format!("{name} must have {D} entries, got {}", v.len()))
    })
}

fn flatten<const D: usize>(v: &[[f64; D]]) -> Vec<f64> {
    v.iter().flat_map(|x| x.iter().copied()).collect()
}

#[allow(clippy::too_many_arguments)]
fn build<const D: usize>(
    positions: &PyReadonlyArray2<f64>,
    velocities: &PyReadonlyArray2<f64>,
    masses: &PyReadonlyArray1<f64>,
    internal_energies: &PyReadonlyArray1<f64>,
    h: &Option<PyReadonlyArray1<f64>>,
    ids: &Option<PyReadonlyArray1<u64>>,
    box_lo: &[f64],
    box_hi: &[f64],
    periodic: &[bool],
    config: Config,
) -> PyResult<Simulation<D>> {
    let periodic: [bool; D] = periodic.try_into().map_err(|_| {
        PyValueError::new_err(format!(
            "periodic must have {D} entries, got {}",
            periodic.len()
        ))
    })?;
    let ic = InitialState {
        position: vectors::<D>("positions", positions)?,
        velocity: vectors::<D>("velocities", velocities)?,
        mass: masses.as_array().to_vec(),
        internal_energy: internal_energies.as_array().to_vec(),
        h: h.as_ref().map(|a| a.as_array().to_vec()),
        id: ids.as_ref().map(|a| a.as_array().to_vec()),
        sim_box: SimBox::new(fixed("box_lo", box_lo)?, fixed("box_hi", box_hi)?, periodic),
    };
    Simulation::with_comm(ic, config, comm()).map_err(to_py)
}

/// The fields of the engine's field list that checkpoints hold, in its order.
fn checkpoint_fields<const D: usize>(_: &Particles<D>) -> impl Iterator<Item = &'static FieldInfo> {
    Particles::<D>::FIELDS.iter().filter(|f| f.checkpointed)
}

/// An SPH simulation held by the engine.
#[pyclass(module = "vesph._engine", subclass)]
struct Engine {
    inner: Inner,
}

#[pymethods]
impl Engine {
    /// Engine(dim, positions, velocities, masses, internal_energies, box_lo, box_hi, periodic, *, h=None, ids=None, scheme="disph", kernel="cubic", gamma=5/3, eta=1.2348, h_tolerance=1e-6, h_max_iterations=50, visc_alpha=1.0, visc_beta=3.0, balsara=True, cfl=0.3, dt_max=inf, fixed_dt=None, threads=0, scheme_options=None, eos="ideal", p_inf=0.0, fixed_h=False, individual_steps=False, limiter=True)
    ///
    /// positions and velocities are (N, dim) float64; internal_energies is the specific u.
    #[new]
    #[pyo3(signature = (dim, positions, velocities, masses, internal_energies, box_lo, box_hi, periodic, *,
        h=None, ids=None, scheme="disph", kernel="cubic", gamma=5.0/3.0, eta=1.2348, h_tolerance=1e-6,
        h_max_iterations=50, visc_alpha=1.0, visc_beta=3.0, balsara=true, cfl=0.3, dt_max=f64::INFINITY,
        fixed_dt=None, threads=0, scheme_options=None, eos="ideal", p_inf=0.0, fixed_h=false,
        individual_steps=false, limiter=true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        dim: usize,
        positions: PyReadonlyArray2<f64>,
        velocities: PyReadonlyArray2<f64>,
        masses: PyReadonlyArray1<f64>,
        internal_energies: PyReadonlyArray1<f64>,
        box_lo: Vec<f64>,
        box_hi: Vec<f64>,
        periodic: Vec<bool>,
        h: Option<PyReadonlyArray1<f64>>,
        ids: Option<PyReadonlyArray1<u64>>,
        scheme: &str,
        kernel: &str,
        gamma: f64,
        eta: f64,
        h_tolerance: f64,
        h_max_iterations: usize,
        visc_alpha: f64,
        visc_beta: f64,
        balsara: bool,
        cfl: f64,
        dt_max: f64,
        fixed_dt: Option<f64>,
        threads: usize,
        scheme_options: Option<Bound<'_, PyDict>>,
        eos: &str,
        p_inf: f64,
        fixed_h: bool,
        individual_steps: bool,
        limiter: bool,
    ) -> PyResult<Self> {
        let eos = match eos {
            "ideal" => EosChoice::Ideal,
            "stiffened" if p_inf.is_finite() && p_inf >= 0.0 => EosChoice::Stiffened { p_inf },
            "stiffened" => {
                return Err(PyValueError::new_err(format!(
                    "hydro.p_inf must be >= 0, got {p_inf}"
                )))
            }
            other => {
                return Err(PyValueError::new_err(format!(
                    "hydro.eos: unknown equation of state '{other}'"
                )))
            }
        };
        let config = Config {
            scheme: scheme_choice(scheme, scheme_options.as_ref())?,
            eos,
            kernel: KernelKind::from_name(kernel).map_err(PyValueError::new_err)?,
            gamma,
            smoothing: SmoothingSettings {
                eta,
                tolerance: h_tolerance,
                max_iterations: h_max_iterations,
                fixed_h,
            },
            viscosity: Viscosity {
                alpha: visc_alpha,
                beta: visc_beta,
                balsara,
            },
            cfl,
            fixed_dt,
            dt_max,
            threads,
            individual_steps,
            limiter,
            ..Config::default()
        };
        let args = (
            &positions,
            &velocities,
            &masses,
            &internal_energies,
            &h,
            &ids,
        );
        let inner = match dim {
            1 => Inner::D1(build::<1>(
                args.0, args.1, args.2, args.3, args.4, args.5, &box_lo, &box_hi, &periodic, config,
            )?),
            2 => Inner::D2(build::<2>(
                args.0, args.1, args.2, args.3, args.4, args.5, &box_lo, &box_hi, &periodic, config,
            )?),
            3 => Inner::D3(build::<3>(
                args.0, args.1, args.2, args.3, args.4, args.5, &box_lo, &box_hi, &periodic, config,
            )?),
            d => {
                return Err(PyValueError::new_err(format!(
                    "dim must be 1, 2 or 3, got {d}"
                )))
            }
        };
        let _ = py;
        Ok(Engine { inner })
    }

    /// Steps until time `t_end` exactly, or `max_steps` steps; returns the steps taken.
    #[pyo3(signature = (t_end, max_steps=u64::MAX))]
    fn advance_to(&mut self, py: Python<'_>, t_end: f64, max_steps: u64) -> PyResult<u64> {
        let inner = &mut self.inner;
        py.detach(|| dispatch!(inner, s => s.advance_to(t_end, max_steps)))
            .map_err(to_py)
    }

    /// Takes one step of at most `dt_limit`; returns the step taken.
    #[pyo3(signature = (dt_limit=f64::INFINITY))]
    fn step(&mut self, py: Python<'_>, dt_limit: f64) -> PyResult<f64> {
        let inner = &mut self.inner;
        py.detach(|| dispatch!(inner, s => s.step(dt_limit)))
            .map_err(to_py)
    }

    #[getter]
    fn time(&self) -> f64 {
        dispatch!(&self.inner, s => s.time)
    }

    #[getter]
    fn steps(&self) -> u64 {
        dispatch!(&self.inner, s => s.steps)
    }

    #[getter]
    fn next_dt(&self) -> f64 {
        dispatch!(&self.inner, s => s.next_dt())
    }

    #[getter]
    fn dim(&self) -> usize {
        match self.inner {
            Inner::D1(_) => 1,
            Inner::D2(_) => 2,
            Inner::D3(_) => 3,
        }
    }

    #[getter]
    fn scheme(&self) -> &'static str {
        dispatch!(&self.inner, s => s.scheme_name())
    }

    #[getter]
    fn kernel(&self) -> &'static str {
        dispatch!(&self.inner, s => s.kernel.kind().name())
    }

    /// H/h of the kernel in this dimension.
    #[getter]
    fn support_ratio(&self) -> f64 {
        dispatch!(&self.inner, s => s.kernel.support_ratio())
    }

    fn __len__(&self) -> usize {
        dispatch!(&self.inner, s => s.len())
    }

    /// The owned particles' arrays as new numpy arrays (vectors are (N, dim)).
    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let dim = self.dim();
        dispatch!(&self.inner, s => {
            let p = &s.parts;
            let n = p.n_owned;
            let vec2 = |v: Vec<f64>| -> PyResult<Bound<'py, PyAny>> {
                Ok(v.into_pyarray(py).reshape([n, dim])?.into_any())
            };
            let scalar = |v: &[f64]| -> Bound<'py, PyAny> { PyArray1::from_slice(py, &v[..n]).into_any() };
            d.set_item("positions", vec2(flatten(&p.position[..n]))?)?;
            d.set_item("velocities", vec2(flatten(&p.velocity[..n]))?)?;
            d.set_item("accelerations", vec2(flatten(&p.acceleration[..n]))?)?;
            d.set_item("masses", scalar(&p.mass))?;
            let u: Vec<f64> = (0..n).map(|i| p.thermal_energy[i] / p.mass[i]).collect();
            d.set_item("internal_energies", u.into_pyarray(py))?;
            d.set_item("smoothing_lengths", scalar(&p.h))?;
            d.set_item("densities", scalar(&p.density))?;
            d.set_item("pressures", scalar(&p.pressure))?;
            d.set_item("volumes", scalar(&p.volume))?;
            d.set_item("weights", scalar(&p.weight))?;
            d.set_item("smoothed_weights", scalar(&p.smoothed))?;
            d.set_item("sound_speeds", scalar(&p.sound_speed))?;
            d.set_item("heating", scalar(&p.heating))?;
            d.set_item("ids", PyArray1::from_slice(py, &p.id[..n]))?;
            d.set_item("neighbours", PyArray1::from_slice(py, &p.neighbours[..n]))?;
        });
        Ok(d)
    }

    /// Conserved totals: mass, momentum (list), kinetic, internal and total energy.
    fn totals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&self.inner, s => {
            let t = s.totals();
            d.set_item("mass", t.mass)?;
            d.set_item("momentum", t.momentum.to_vec())?;
            d.set_item("kinetic", t.kinetic)?;
            d.set_item("internal", t.internal)?;
            d.set_item("energy", t.energy())?;
        });
        Ok(d)
    }

    /// The per-step log since the last call, as a dict of equal-length lists
    /// (step, time, dt, h_iterations, solver_iterations, solver_residual,
    /// kinetic, internal, energy, momentum_x/y/z); the log is emptied.
    fn drain_log<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&mut self.inner, s => {
            let log = std::mem::take(&mut s.step_log);
            d.set_item("step", log.iter().map(|r| r.step).collect::<Vec<_>>())?;
            d.set_item("time", log.iter().map(|r| r.time).collect::<Vec<_>>())?;
            d.set_item("dt", log.iter().map(|r| r.dt).collect::<Vec<_>>())?;
            d.set_item("h_iterations", log.iter().map(|r| r.volume.h_iterations).collect::<Vec<_>>())?;
            d.set_item("solver_iterations", log.iter().map(|r| r.volume.solver_iterations).collect::<Vec<_>>())?;
            d.set_item("solver_residual", log.iter().map(|r| r.volume.solver_residual).collect::<Vec<_>>())?;
            d.set_item("kinetic", log.iter().map(|r| r.totals.kinetic).collect::<Vec<_>>())?;
            d.set_item("internal", log.iter().map(|r| r.totals.internal).collect::<Vec<_>>())?;
            d.set_item("energy", log.iter().map(|r| r.totals.energy()).collect::<Vec<_>>())?;
            for (k, axis) in ["momentum_x", "momentum_y", "momentum_z"].iter().enumerate().take(s.parts.position.first().map_or(0, |x| x.len())) {
                d.set_item(*axis, log.iter().map(|r| r.totals.momentum[k]).collect::<Vec<_>>())?;
            }
        });
        Ok(d)
    }

    /// Seconds per pass since the last reset (neighbours, volumes, forces,
    /// integration) with the steps, solver iterations and force interactions.
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&self.inner, s => {
            let t = s.timings;
            d.set_item("neighbours", t.neighbours)?;
            d.set_item("volumes", t.volumes)?;
            d.set_item("forces", t.forces)?;
            d.set_item("integration", t.integration)?;
            d.set_item("solver_iterations", t.solver_iterations)?;
            d.set_item("interactions", t.interactions)?;
            d.set_item("particle_updates", t.particle_updates)?;
            d.set_item("substeps", t.substeps)?;
            d.set_item("wakeups", t.wakeups)?;
            d.set_item("energy_limited", t.energy_limited)?;
            d.set_item("steps", t.steps)?;
        });
        Ok(d)
    }

    /// Everything needed to continue bit for bit: every owned particle array
    /// that checkpoints hold, by its name in the engine's field list
    /// (`Particles::FIELDS`), in the engine's order (vectors as (N, dim)),
    /// with "time", "steps", "dt_next" and "scheme_state".
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let dim = self.dim();
        dispatch!(&self.inner, s => {
            let p = &s.parts;
            let n = p.n_owned;
            for f in checkpoint_fields(p) {
                let array = match p.field(f.name) {
                    Some(FieldRef::Scalar(v)) => PyArray1::from_slice(py, &v[..n]).into_any(),
                    Some(FieldRef::Vector(v)) => flatten(&v[..n]).into_pyarray(py).reshape([n, dim])?.into_any(),
                    Some(FieldRef::Id(v)) => PyArray1::from_slice(py, &v[..n]).into_any(),
                    Some(FieldRef::Count(v)) => PyArray1::from_slice(py, &v[..n]).into_any(),
                    None => unreachable!("every field of the table has an array"),
                };
                d.set_item(f.name, array)?;
            }
            let (time, steps, dt_next, scheme_state) = s.clock_and_scheme_state();
            d.set_item("time", time)?;
            d.set_item("steps", steps)?;
            d.set_item("dt_next", dt_next)?;
            d.set_item("scheme_state", scheme_state)?;
        });
        Ok(d)
    }

    /// Restores what `state()` returned (into an engine built with the same
    /// settings). A checkpoint written before a particle field was renamed is
    /// read under the field's old name (`FieldInfo::legacy_name`: "energy",
    /// "energy_half", "div_v", "velocity_divergence"). A checkpoint that cannot
    /// be used (an array missing, or of another length than "position") is
    /// refused, naming it, and leaves the engine as it was.
    fn load_state(&mut self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        let item = |k: &str| -> PyResult<Bound<'_, PyAny>> {
            state
                .get_item(k)?
                .ok_or_else(|| PyValueError::new_err(format!("checkpoint lacks '{k}'")))
        };
        let array = |f: &FieldInfo| -> PyResult<Bound<'_, PyAny>> {
            match (state.get_item(f.name)?, f.legacy_name) {
                (Some(v), _) => Ok(v),
                (None, Some(old)) if state.contains(old)? => item(old),
                _ => item(f.name),
            }
        };
        dispatch!(&mut self.inner, s => {
            let mut columns = Vec::new();
            for f in checkpoint_fields(&s.parts) {
                let a = array(f)?;
                columns.push((f.name, match f.kind {
                    FieldType::Scalar => Column::Scalar(a.extract::<PyReadonlyArray1<f64>>()?.as_array().to_vec()),
                    FieldType::Vector => Column::Vector(vectors(f.name, &a.extract::<PyReadonlyArray2<f64>>()?)?),
                    FieldType::Id => Column::Id(a.extract::<PyReadonlyArray1<u64>>()?.as_array().to_vec()),
                    FieldType::Count => Column::Count(a.extract::<PyReadonlyArray1<u32>>()?.as_array().to_vec()),
                }));
            }
            let scheme_state: Vec<f64> = item("scheme_state")?.extract()?;
            s.restore_checkpoint(columns, item("time")?.extract()?, item("steps")?.extract()?,
                item("dt_next")?.extract()?, &scheme_state).map_err(to_py)?;
            // a checkpoint holds every rank's particles: keep this rank's
            s.keep_own_share();
        });
        Ok(())
    }

    /// Every rank's `words`, concatenated in rank order (the identity on one process).
    fn gather_words<'py>(
        &self,
        py: Python<'py>,
        words: PyReadonlyArray1<f64>,
    ) -> Bound<'py, PyArray1<f64>> {
        let w = words.as_array().to_vec();
        let out = dispatch!(&self.inner, s => s.comm().gather_all(&w));
        out.into_pyarray(py)
    }

    /// Number of ranks the engine runs on.
    #[getter]
    fn ranks(&self) -> usize {
        dispatch!(&self.inner, s => s.comm().size())
    }

    /// This process's rank.
    #[getter]
    fn rank(&self) -> usize {
        dispatch!(&self.inner, s => s.comm().rank())
    }

    /// Particles over every rank.
    fn global_len(&self) -> usize {
        dispatch!(&self.inner, s => s.global_len())
    }

    /// Zeroes the pass timings.
    fn reset_timings(&mut self) {
        dispatch!(&mut self.inner, s => s.timings = Default::default());
    }

    /// The last volume pass: h iterations, solver iterations and residual.
    fn solver_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&self.inner, s => {
            let r = s.last_volume_report;
            d.set_item("h_iterations", r.h_iterations)?;
            d.set_item("solver_iterations", r.solver_iterations)?;
            d.set_item("solver_residual", r.solver_residual)?;
        });
        Ok(d)
    }
}

/// The communicator engines run on: MPI_COMM_WORLD when this build has MPI,
/// MPI is initialised and there are several ranks; otherwise one process.
fn comm() -> std::sync::Arc<dyn vesph_core::comm::Comm> {
    #[cfg(feature = "mpi")]
    {
        use vesph_core::comm::Comm;
        if vesph_core::comm_mpi::active() && vesph_core::comm_mpi::Mpi.size() > 1 {
            return std::sync::Arc::new(vesph_core::comm_mpi::Mpi);
        }
    }
    std::sync::Arc::new(vesph_core::comm::Serial)
}

/// The engine's kernel `name` in `dim` dimensions: W(r_i, h_i) for each pair
/// of `r` and `h`, and the support ratio H/h (so analysis and plots use the
/// engine's own kernels, not copies).
#[pyfunction]
fn kernel_values<'py>(
    py: Python<'py>,
    name: &str,
    dim: usize,
    r: PyReadonlyArray1<'py, f64>,
    h: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
    if !(1..=3).contains(&dim) {
        return Err(PyValueError::new_err(format!(
            "kernel dimension must be 1, 2 or 3, got {dim}"
        )));
    }
    let kernel = Kernel::new(
        KernelKind::from_name(name).map_err(PyValueError::new_err)?,
        dim,
    );
    let (r, h) = (r.as_slice()?, h.as_slice()?);
    if r.len() != h.len() {
        return Err(PyValueError::new_err(format!(
            "{} distances but {} smoothing lengths",
            r.len(),
            h.len()
        )));
    }
    let w: Vec<f64> = r.iter().zip(h).map(|(&r, &h)| kernel.w(r, h)).collect();
    Ok((w.into_pyarray(py), kernel.support_ratio()))
}

/// Whether this build of the engine has MPI (cargo feature `mpi`).
#[pyfunction]
fn mpi_compiled() -> bool {
    cfg!(feature = "mpi")
}

/// Initialises MPI (unless something else already has); returns whether MPI
/// is usable. Without the `mpi` feature: False.
#[pyfunction]
fn mpi_init() -> bool {
    #[cfg(feature = "mpi")]
    {
        vesph_core::comm_mpi::init()
    }
    #[cfg(not(feature = "mpi"))]
    {
        false
    }
}

/// Calls MPI_Finalize if mpi_init initialised MPI (idempotent).
#[pyfunction]
fn mpi_finalize() {
    #[cfg(feature = "mpi")]
    vesph_core::comm_mpi::finalize();
}

/// (rank, size) of this process (0, 1 without MPI).
#[pyfunction]
fn mpi_rank_size() -> (usize, usize) {
    let c = comm();
    (c.rank(), c.size())
}

#[pymodule]
fn _engine(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Engine>()?;
    m.add_function(wrap_pyfunction!(mpi_compiled, m)?)?;
    m.add_function(wrap_pyfunction!(kernel_values, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_init, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_finalize, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_rank_size, m)?)?;
    m.add(
        "KERNELS",
        KernelKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>(),
    )?;
    Ok(())
}
