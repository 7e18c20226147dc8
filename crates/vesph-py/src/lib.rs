//! Python bindings of the vesph engine: one `Engine` class over 1-, 2- and
//! 3-D simulations. Arrays come in as float64 numpy arrays and leave as new
//! numpy arrays; the GIL is released while the engine runs.

use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString};

use vesph_core::error::{Error, ErrorKind};
use vesph_core::geometry::SimBox;
use vesph_core::kernel::{Kernel, KernelKind};
use vesph_core::particles::{Column, FieldInfo, FieldType, Particles};
use vesph_core::scheme::{Power, SCHEMES};
use vesph_core::settings::{Default as KeyDefault, Key, Rule, Settings, Value, AUTO};
use vesph_core::sim::{scheme_own, Config, InitialState, Simulation};

/// The engine's error as the matching `vesph.errors` exception (which keeps
/// ValueError or RuntimeError as its base).
fn to_py(e: Error) -> PyErr {
    let class = match e.kind {
        ErrorKind::InvalidInput => "InputError",
        ErrorKind::SolverFailed => "SolverError",
        ErrorKind::NonPhysical => "NonPhysicalError",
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

/// The engine's value of setting `key` from a Python object, by the key's type.
fn setting_value(key: &Key, name: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    let wrong = || {
        to_py(Error::invalid(format!(
            "{name} must be {}, got {v}",
            key.kind()
        )))
    };
    Ok(match key.default {
        KeyDefault::Float(_) if !v.is_instance_of::<PyBool>() => {
            Value::Float(v.extract().map_err(|_| wrong())?)
        }
        KeyDefault::Int(_) if !v.is_instance_of::<PyBool>() => {
            Value::Int(v.extract().map_err(|_| wrong())?)
        }
        KeyDefault::SchemeOwn if v.is_instance_of::<PyString>() => {
            Value::Text(v.extract().map_err(|_| wrong())?)
        }
        KeyDefault::SchemeOwn if !v.is_instance_of::<PyBool>() => {
            Value::Float(v.extract().map_err(|_| wrong())?)
        }
        KeyDefault::Bool(_) if v.is_instance_of::<PyBool>() => Value::Bool(v.extract()?),
        KeyDefault::Text(_) => Value::Text(v.extract().map_err(|_| wrong())?),
        _ => return Err(wrong()),
    })
}

/// The `(key, value)` settings of a Python dict, each converted by its table key.
fn settings_of(d: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    let Some(d) = d else {
        return Ok(Vec::new());
    };
    let scheme_keys: Vec<&Key> = SCHEMES.iter().flat_map(|s| s.keys.iter()).collect();
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let name: String = k.extract()?;
        let key = match name.strip_prefix("scheme.").filter(|s| *s != "name") {
            Some(own) => scheme_keys.iter().copied().find(|key| key.name == own),
            None => Config::KEYS.iter().find(|key| key.name == name),
        };
        // an unknown key is named by Config::from_settings
        let value = match key {
            Some(key) => setting_value(key, &name, &v)?,
            None => Value::Bool(false),
        };
        out.push((name, value));
    }
    Ok(out)
}

/// A settings key as a Python dict: name, type, default, doc and bounds.
fn key_dict<'py>(py: Python<'py>, key: &Key) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", key.name)?;
    let (kind, default): (&str, Bound<'py, PyAny>) = match key.default {
        KeyDefault::Float(x) => ("float", x.into_pyobject(py)?.into_any()),
        KeyDefault::Int(x) => ("int", x.into_pyobject(py)?.into_any()),
        KeyDefault::Bool(x) => ("bool", PyBool::new(py, x).to_owned().into_any()),
        KeyDefault::Text(x) => ("str", x.into_pyobject(py)?.into_any()),
        KeyDefault::SchemeOwn => ("float", AUTO.into_pyobject(py)?.into_any()),
    };
    d.set_item("type", kind)?;
    d.set_item("default", default)?;
    d.set_item("doc", key.doc)?;
    match key.rule {
        Rule::Any => {}
        Rule::Range {
            lo,
            lo_closed,
            hi,
            hi_closed,
        } => d.set_item("range", (lo, lo_closed, hi, hi_closed))?,
        Rule::OneOf(words) => d.set_item("choices", words.to_vec())?,
    }
    d.set_item("allow_inf", key.allow_inf)?;
    d.set_item("bool_words", key.bool_words)?;
    d.set_item("public", key.public)?;
    // a number or auto: what auto means for each scheme without gravity, and for all with it
    if key.default == KeyDefault::SchemeOwn {
        let own = PyDict::new(py);
        for info in SCHEMES {
            own.set_item(info.name, scheme_own(key.name, info, false))?;
        }
        d.set_item("scheme_own", own)?;
        d.set_item("gravity_own", scheme_own(key.name, &SCHEMES[0], true))?;
    }
    Ok(d)
}

/// The engine's settings table (every `section.key` of a run; see `settings()` of each scheme
/// in `schemes()` for `scheme.KEY`).
#[pyfunction]
fn settings<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    Config::KEYS.iter().map(|k| key_dict(py, k)).collect()
}

/// Every scheme: name, summary, weight Z as {quantity: power} (a power given as a string is
/// that setting's value), default kernel, and its own settings.
#[pyfunction]
fn schemes<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    SCHEMES
        .iter()
        .map(|s| {
            let d = PyDict::new(py);
            d.set_item("name", s.name)?;
            d.set_item("summary", s.summary)?;
            let weight = PyDict::new(py);
            for (q, p) in s.weight {
                match p {
                    Power::Fixed(x) => weight.set_item(q.name(), *x)?,
                    Power::Setting(k) => weight.set_item(q.name(), *k)?,
                }
            }
            d.set_item("weight", weight)?;
            d.set_item("default_kernel", s.default_kernel.name())?;
            let keys: PyResult<Vec<_>> = s.keys.iter().map(|k| key_dict(py, k)).collect();
            d.set_item("keys", keys?)?;
            Ok(d)
        })
        .collect()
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
    /// Engine(dim, positions, velocities, masses, internal_energies, box_lo, box_hi, periodic, *, h=None, ids=None, settings=None)
    ///
    /// positions and velocities are (N, dim) float64; internal_energies is the specific u.
    /// `settings` maps `section.key` (and `scheme.KEY`) to values; see `settings()` and
    /// `schemes()` for the keys, their defaults and bounds. Unknown keys are errors.
    #[new]
    #[pyo3(signature = (dim, positions, velocities, masses, internal_energies, box_lo, box_hi, periodic, *,
        h=None, ids=None, settings=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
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
        settings: Option<Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let config = Config::from_settings(dim, &settings_of(settings.as_ref())?).map_err(to_py)?;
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

    /// Sets the clock (a restart from a snapshot starts at the snapshot's time).
    #[setter]
    fn set_time(&mut self, t: f64) -> PyResult<()> {
        if !t.is_finite() {
            return Err(to_py(Error::invalid(format!(
                "the time must be finite, got {t}"
            ))));
        }
        dispatch!(&mut self.inner, s => s.time = t);
        Ok(())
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
            if s.config.gravity.enabled || s.config.external.is_on() {
                d.set_item("potentials", scalar(&p.potential))?;
            }
            d.set_item("ids", PyArray1::from_slice(py, &p.id[..n]))?;
            d.set_item("neighbours", PyArray1::from_slice(py, &p.neighbours[..n]))?;
        });
        Ok(d)
    }

    /// Conserved totals: mass, momentum (list), kinetic, internal, potential and total energy.
    fn totals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        dispatch!(&self.inner, s => {
            let t = s.totals();
            d.set_item("mass", t.mass)?;
            d.set_item("momentum", t.momentum.to_vec())?;
            d.set_item("kinetic", t.kinetic)?;
            d.set_item("internal", t.internal)?;
            d.set_item("potential", t.potential)?;
            d.set_item("energy", t.energy())?;
        });
        Ok(d)
    }

    /// The per-step log since the last call, as a dict of equal-length lists
    /// (step, time, dt, h_iterations, solver_iterations, solver_residual,
    /// kinetic, internal, potential, energy, momentum_x/y/z); the log is emptied.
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
            d.set_item("potential", log.iter().map(|r| r.totals.potential).collect::<Vec<_>>())?;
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
                // a dormant field (one the settings never use) reads as its initial value
                let array = match p.column(f.name) {
                    Some(Column::Scalar(v)) => v.into_pyarray(py).into_any(),
                    Some(Column::Vector(v)) => flatten(&v).into_pyarray(py).reshape([n, dim])?.into_any(),
                    Some(Column::Id(v)) => v.into_pyarray(py).into_any(),
                    Some(Column::Count(v)) => v.into_pyarray(py).into_any(),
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
    /// "div_v", "velocity_divergence"). Arrays that checkpoints no longer hold
    /// (the half-step values, which every step sets before it reads them) are
    /// ignored. A checkpoint that cannot be used (an array missing, or of
    /// another length than "position") is refused, naming it, and leaves the
    /// engine as it was.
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

/// The softened gravitational field of point masses in 3-D, by the engine's
/// tree at `opening_angle` (0: by direct summation over every pair), on
/// `threads` threads (0: all cores); with `force_accuracy` > 0 and
/// `previous` accelerations (N, 3), by the relative criterion against them;
/// with `method` "fmm" (cell-cell expansions), "mutual" or "tree" (`gravity.method`):
/// (accelerations (N, 3), potentials (N,), seconds, the terms summed:
/// {"particle_particle", "particle_node", "node_node"}). For measuring the
/// tree's accuracy and cost (`vesph bench --gravity`).
#[pyfunction]
#[pyo3(signature = (positions, masses, *, g, softening, opening_angle, force_accuracy=0.0, previous=None, method="fmm", threads=0))]
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn gravity_field<'py>(
    py: Python<'py>,
    positions: PyReadonlyArray2<'py, f64>,
    masses: PyReadonlyArray1<'py, f64>,
    g: f64,
    softening: f64,
    opening_angle: f64,
    force_accuracy: f64,
    previous: Option<PyReadonlyArray2<'py, f64>>,
    method: &str,
    threads: usize,
) -> PyResult<(
    Bound<'py, PyAny>,
    Bound<'py, PyArray1<f64>>,
    f64,
    Bound<'py, PyDict>,
)> {
    let Some(method) = vesph_core::gravity::Method::from_name(method) else {
        return Err(PyValueError::new_err(format!(
            "gravity_field: method must be fmm, mutual or tree, got {method:?}"
        )));
    };
    let x = vectors::<3>("positions", &positions)?;
    let previous = match &previous {
        Some(a) if force_accuracy > 0.0 => Some(vectors::<3>("previous", a)?),
        _ => None,
    };
    if previous.as_ref().is_some_and(|a| a.len() != x.len()) {
        return Err(PyValueError::new_err(
            "previous accelerations and positions differ in length",
        ));
    }
    let m = masses.as_slice()?.to_vec();
    if m.len() != x.len() {
        return Err(PyValueError::new_err(format!(
            "{} positions but {} masses",
            x.len(),
            m.len()
        )));
    }
    if !(softening > 0.0 && g > 0.0 && (0.0..1.0).contains(&opening_angle)) {
        return Err(PyValueError::new_err(format!(
            "gravity_field needs softening > 0, g > 0 and 0 <= opening_angle < 1; got {softening}, {g}, {opening_angle}"
        )));
    }
    let vesph_core::gravity::MeasuredField {
        field,
        seconds,
        counts,
    } = py
        .detach(|| {
            let relative = previous.as_deref().map(|a| (force_accuracy, a));
            vesph_core::gravity::field(
                &x,
                &m,
                g,
                softening,
                opening_angle,
                relative,
                method,
                threads,
            )
        })
        .map_err(to_py)?;
    let terms = PyDict::new(py);
    terms.set_item("particle_particle", counts.particle_particle)?;
    terms.set_item("particle_node", counts.particle_node)?;
    terms.set_item("node_node", counts.node_node)?;
    let n = field.len();
    let acc: Vec<f64> = field.iter().flat_map(|f| f.0).collect();
    let pot: Vec<f64> = field.iter().map(|f| f.1).collect();
    Ok((
        acc.into_pyarray(py).reshape([n, 3])?.into_any(),
        pot.into_pyarray(py),
        seconds,
        terms,
    ))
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
    m.add_function(wrap_pyfunction!(gravity_field, m)?)?;
    m.add_function(wrap_pyfunction!(settings, m)?)?;
    m.add_function(wrap_pyfunction!(schemes, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_init, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_finalize, m)?)?;
    m.add_function(wrap_pyfunction!(mpi_rank_size, m)?)?;
    m.add(
        "KERNELS",
        KernelKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>(),
    )?;
    Ok(())
}
