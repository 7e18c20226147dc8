//! The engine's settings table: every key of [`Config`] with its default,
//! meaning and bounds, written once (see [`crate::settings`]).

use super::Config;
use crate::eos::EosChoice;
use crate::error::{Error, Result};
use crate::gravity::ExternalKind;
use crate::kernel::KernelKind;
use crate::scheme::{SchemeChoice, SchemeInfo};
use crate::settings::{Default, Key, Rule, Settings, Value, AUTO};

/// A key for tests and programs, not the parameter file.
const fn internal(name: &'static str, default: Default, rule: Rule, doc: &'static str) -> Key {
    Key {
        public: false,
        ..Key::new(name, default, rule, doc)
    }
}

const KERNELS: &[&str] = &[
    "auto",
    "cubic",
    "quintic",
    "wendland-c2",
    "wendland-c4",
    "wendland-c6",
];

impl Settings for Config {
    const PREFIX: &'static str = "";
    // scheme.name comes first: `hydro.kernel: auto` means the scheme's kernel
    #[rustfmt::skip]
    const KEYS: &'static [Key] = &[
        Key::new("scheme.name", Default::Text("disph"), Rule::OneOf(&["ssph", "disph", "pa", "volume"]), "SPH formulation; the other scheme keys depend on it"),
        Key::new("hydro.gamma", Default::Float(5.0 / 3.0), Rule::above(1.0, false), "adiabatic index (default 5/3)"),
        Key::new("hydro.kernel", Default::Text("auto"), Rule::OneOf(KERNELS), "smoothing kernel; auto = the scheme's own (cubic for ssph/disph/pa, wendland-c4 for volume)"),
        Key::new("hydro.eta", Default::Float(0.0), Rule::above(0.0, true), "h = eta V^(1/D); 0 = the kernel's own: 1.5 for wendland-c4, 1.2348 for the others (48 nominal neighbours in 3-D with the cubic spline, as in SWIFT)"),
        Key::new("hydro.h_tolerance", Default::Float(1e-4), Rule::above(0.0, false), "relative tolerance of the smoothing-length iteration"),
        Key::new("hydro.h_max_iterations", Default::Int(50), Rule::above(0.0, false), "maximum smoothing-length iterations"),
        Key::new("hydro.eos", Default::Text("ideal"), Rule::OneOf(&["ideal", "stiffened"]), "equation of state: ideal gas p = (gamma-1) rho u, or stiffened gas p = (gamma-1) rho u - gamma p_inf"),
        Key::new("hydro.p_inf", Default::Float(0.0), Rule::above(0.0, true), "stiffened gas: the stiffening pressure p_inf"),
        Key::new("viscosity.alpha", Default::SchemeOwn, Rule::above(0.0, true), "artificial viscosity strength, Monaghan's alpha; auto = the scheme's own (docs/formulations.md section 5)"),
        Key::new("viscosity.beta", Default::Float(3.0), Rule::above(0.0, true), "v_sig = c_i + c_j - beta w_ij, Monaghan 1997"),
        Key {
            bool_words: Some(("off", "on")),
            ..Key::new("viscosity.balsara", Default::Text("auto"), Rule::OneOf(&["auto", "on", "off"]), "Balsara shear switch; auto = on in 2-D and 3-D, off in 1-D; true/false mean on/off")
        },
        Key::new("viscosity.time_dependent", Default::Bool(false), Rule::Any, "evolve each particle's alpha with the Cullen & Dehnen (2010) shock indicator, between viscosity.alpha_min and viscosity.alpha"),
        Key::new("viscosity.alpha_min", Default::Float(0.0), Rule::above(0.0, true), "time-dependent viscosity: the alpha it decays to away from shocks"),
        Key::new("viscosity.decay_length", Default::Float(0.05), Rule::above(0.0, false), "time-dependent viscosity: l in the decay time tau = H / (2 l v_sig), Cullen & Dehnen 2010"),
        Key::new("conduction.alpha", Default::SchemeOwn, Rule::above(0.0, true), "artificial conduction of u (Price 2008) between pairs that do not approach, alpha_u v_sig (|p_i - p_j| / (p_i + p_j))^k, v_sig of conduction.signal: off in pressure equilibrium, on at blasts and shocks; 0 turns it off; auto = the scheme's own, chosen by measurement with k = 2 (docs/formulations.md section 5)"),
        Key::new("conduction.pressure_jump_power", Default::Float(2.0), Rule::above(0.0, true), "the power k of the relative pressure jump that weights each conducting pair: k > 0 keeps conduction off at the small pressure noise of contacts and shear layers; 0 is Price's unweighted form"),
        Key::new("hydro.forces", Default::Bool(true), Rule::Any, "the hydrodynamic forces and heating; false leaves gravity alone (a collisionless run: the smoothing pass still gives each particle its density)"),
        Key::new("gravity.enabled", Default::Bool(false), Rule::Any, "self-gravity by an octree with quadrupole moments (gravity.method: fast multipole expansions or a Barnes-Hut walk); 3-D, on a box with no periodic axis"),
        Key::new("gravity.G", Default::Float(1.0), Rule::above(0.0, false), "the gravitational constant G (self-gravity and the external potential)"),
        Key::new("gravity.softening", Default::Float(0.0), Rule::above(0.0, true), "the Plummer-equivalent softening length epsilon of the spline-kernel softening (support 2.8 epsilon), the same for every particle; must be > 0 with self-gravity or an external potential"),
        Key::new("gravity.opening_angle", Default::Float(0.25), Rule::within(0.0, 1.0), "theta of the tree's geometric opening criterion (a node of radius b_max is used whole from distance b_max / theta): alone when gravity.force_accuracy is 0, else for the first force pass (no previous acceleration yet); 0.25 gives a 99th-percentile force error below 1e-3 (docs/gravity.md)"),
        Key::new("gravity.force_accuracy", Default::Float(5e-4), Rule::above(0.0, true), "alpha of the relative opening criterion (GADGET-2's): a node of mass M and radius b_max is used whole from distance d when G M b_max^3 / d^5 <= alpha |a|, |a| the particle's last acceleration (and d > b_max / 0.7); 0 = the geometric criterion alone"),
        Key::new("gravity.method", Default::Text("fmm"), Rule::OneOf(&crate::gravity::Method::NAMES), "how the far field is summed: fmm = cell-cell expansions (a one-sided fast multipole method, Dehnen 2002, to third order) from the root down to the groups of at most 32 particles, which then walk what is left as the tree does; mutual = Dehnen's symmetric method, every interaction between two nodes decided once and applied to both, so that linear momentum is conserved to round-off, at 3-5 times fmm's cost (its cell test takes a third of gravity.force_accuracy, for the same accuracy; on one rank with global steps, else as fmm); tree = every group walks the whole tree (Barnes-Hut). All use gravity.opening_angle and gravity.force_accuracy, with the sink's radius added to the source's for a cell-cell expansion (docs/gravity.md)"),
        Key::new("gravity.eta", Default::Float(0.025), Rule::above(0.0, false), "the gravitational step criterion dt <= (2 eta epsilon / |a|)^(1/2), as in GADGET-2 and SWIFT"),
        Key::new("external.potential", Default::Text("none"), Rule::OneOf(crate::gravity::ExternalKind::NAMES), "a fixed external potential: none, point-mass (phi = -G M / r) or plummer (phi = -G M / (r^2 + a^2)^(1/2))"),
        Key::new("external.mass", Default::Float(1.0), Rule::above(0.0, false), "the external potential's mass M"),
        Key::new("external.scale", Default::Float(1.0), Rule::above(0.0, false), "the Plummer scale length a of the external potential"),
        Key::new("external.x", Default::Float(0.0), Rule::Any, "the external potential's centre, x"),
        Key::new("external.y", Default::Float(0.0), Rule::Any, "the external potential's centre, y"),
        Key::new("external.z", Default::Float(0.0), Rule::Any, "the external potential's centre, z"),
        Key::new("conduction.signal", Default::Text("auto"), Rule::OneOf(&["auto", "pressure", "velocity"]), "the signal velocity of the conduction: pressure = Price's sqrt(|p_i - p_j| / rho), which a pressure jump switches on; velocity = |v_ij . r_ij| / r, which vanishes at rest, so that a self-gravitating body in hydrostatic equilibrium (a pressure gradient everywhere) does not conduct (Wadsley et al. 2008, Phantom); auto = velocity with gravity or an external potential, else the scheme's own (velocity for the schemes whose contact it smears less on a strong shock tube: docs/formulations.md section 5)"),
        Key::new("time.cfl", Default::Float(0.3), Rule::within(0.0, 1.0), "Courant factor of the time step"),
        Key {
            allow_inf: true,
            ..Key::new("time.dt_max", Default::Float(f64::INFINITY), Rule::above(0.0, false), "upper limit on the time step")
        },
        Key::new("time.individual_steps", Default::Bool(false), Rule::Any, "individual time steps in power-of-two bins (only active particles are updated); a step then counts one cycle between synchronisation points"),
        Key::new("time.limiter", Default::Bool(true), Rule::Any, "Saitoh & Makino (2009) limiter on individual steps: no step more than 4x a neighbour's, and sleeping neighbours woken when a shock arrives"),
        Key::new("run.threads", Default::Int(0), Rule::above(0.0, true), "worker threads; 0 = all cores; a value above the cores available to the process is capped at them, with a warning"),
        internal("engine.fixed_dt", Default::Float(0.0), Rule::above(0.0, true), "a fixed global step instead of the CFL condition (convergence tests); 0 = none"),
        internal("engine.fixed_h", Default::Bool(false), Rule::Any, "keep every h as given and only evaluate y (tests)"),
        internal("engine.resort_every", Default::Int(32), Rule::above(0.0, false), "re-sort the particles along the space-filling curve every this many steps"),
    ];

    fn get(&self, name: &str) -> Value {
        let text = |t: &str| Value::Text(t.to_string());
        match name {
            "scheme.name" => text(self.scheme.info().name),
            "hydro.gamma" => Value::Float(self.gamma),
            "hydro.kernel" => text(self.kernel.name()),
            "hydro.eta" => Value::Float(self.smoothing.eta),
            "hydro.h_tolerance" => Value::Float(self.smoothing.tolerance),
            "hydro.h_max_iterations" => Value::Int(self.smoothing.max_iterations as u64),
            "hydro.eos" => text(match self.eos {
                EosChoice::Ideal => "ideal",
                EosChoice::Stiffened { .. } => "stiffened",
            }),
            "hydro.p_inf" => Value::Float(match self.eos {
                EosChoice::Ideal => 0.0,
                EosChoice::Stiffened { p_inf } => p_inf,
            }),
            "viscosity.alpha" => Value::Float(self.viscosity.alpha),
            "viscosity.beta" => Value::Float(self.viscosity.beta),
            "viscosity.balsara" => text(if self.viscosity.balsara { "on" } else { "off" }),
            "viscosity.time_dependent" => Value::Bool(self.viscosity.time_dependent),
            "viscosity.alpha_min" => Value::Float(self.viscosity.alpha_min),
            "viscosity.decay_length" => Value::Float(self.viscosity.decay_length),
            "conduction.alpha" => Value::Float(self.conduction.alpha),
            "conduction.pressure_jump_power" => Value::Float(self.conduction.pressure_jump_power),
            "hydro.forces" => Value::Bool(self.hydro_forces),
            "gravity.enabled" => Value::Bool(self.gravity.enabled),
            "gravity.G" => Value::Float(self.gravity.g),
            "gravity.softening" => Value::Float(self.gravity.softening),
            "gravity.opening_angle" => Value::Float(self.gravity.opening_angle),
            "gravity.force_accuracy" => Value::Float(self.gravity.force_accuracy),
            "gravity.eta" => Value::Float(self.gravity.eta),
            "gravity.method" => text(self.gravity.method.name()),
            "external.potential" => text(self.external.kind.name()),
            "external.mass" => Value::Float(self.external.mass),
            "external.scale" => Value::Float(self.external.scale),
            "external.x" => Value::Float(self.external.centre[0]),
            "external.y" => Value::Float(self.external.centre[1]),
            "external.z" => Value::Float(self.external.centre[2]),
            "conduction.signal" => text(if self.conduction.velocity_signal {
                "velocity"
            } else {
                "pressure"
            }),
            "time.cfl" => Value::Float(self.cfl),
            "time.dt_max" => Value::Float(self.dt_max),
            "time.individual_steps" => Value::Bool(self.individual_steps),
            "time.limiter" => Value::Bool(self.limiter),
            "run.threads" => Value::Int(self.threads as u64),
            "engine.fixed_dt" => Value::Float(self.fixed_dt.unwrap_or(0.0)),
            "engine.fixed_h" => Value::Bool(self.smoothing.fixed_h),
            "engine.resort_every" => Value::Int(self.resort_every),
            _ => unreachable!("no engine setting {name}"),
        }
    }

    fn put(&mut self, name: &str, v: &Value) {
        match name {
            "scheme.name" => {
                self.scheme =
                    SchemeChoice::from_name(v.as_text()).expect("checked against the table")
            }
            "hydro.gamma" => self.gamma = v.as_f64(),
            "hydro.kernel" => {
                self.kernel = match v.as_text() {
                    "auto" => self.scheme.info().default_kernel,
                    k => KernelKind::from_name(k).expect("checked against the table"),
                }
            }
            "hydro.eta" => self.smoothing.eta = v.as_f64(),
            "hydro.h_tolerance" => self.smoothing.tolerance = v.as_f64(),
            "hydro.h_max_iterations" => self.smoothing.max_iterations = v.as_u64() as usize,
            "hydro.eos" => {
                self.eos = match v.as_text() {
                    "stiffened" => EosChoice::Stiffened { p_inf: 0.0 },
                    _ => EosChoice::Ideal,
                }
            }
            // only the stiffened gas has a p_inf
            "hydro.p_inf" => {
                if let EosChoice::Stiffened { p_inf } = &mut self.eos {
                    *p_inf = v.as_f64();
                }
            }
            "viscosity.alpha" => self.viscosity.alpha = self.number_or_own(name, v),
            "conduction.alpha" => self.conduction.alpha = self.number_or_own(name, v),
            "viscosity.beta" => self.viscosity.beta = v.as_f64(),
            // `auto` is on here; [`Config::from_settings`] turns it off in 1-D
            "viscosity.balsara" => self.viscosity.balsara = v.as_text() != "off",
            "viscosity.time_dependent" => self.viscosity.time_dependent = v.as_bool(),
            "viscosity.alpha_min" => self.viscosity.alpha_min = v.as_f64(),
            "viscosity.decay_length" => self.viscosity.decay_length = v.as_f64(),
            "conduction.pressure_jump_power" => self.conduction.pressure_jump_power = v.as_f64(),
            "hydro.forces" => self.hydro_forces = v.as_bool(),
            "gravity.enabled" => self.gravity.enabled = v.as_bool(),
            "gravity.G" => self.gravity.g = v.as_f64(),
            "gravity.softening" => self.gravity.softening = v.as_f64(),
            "gravity.opening_angle" => self.gravity.opening_angle = v.as_f64(),
            "gravity.force_accuracy" => self.gravity.force_accuracy = v.as_f64(),
            "gravity.eta" => self.gravity.eta = v.as_f64(),
            "gravity.method" => {
                self.gravity.method = crate::gravity::Method::from_name(v.as_text())
                    .expect("gravity.method is checked against its names")
            }
            "external.potential" => {
                self.external.kind =
                    ExternalKind::from_name(v.as_text()).expect("checked against the table")
            }
            "external.mass" => self.external.mass = v.as_f64(),
            "external.scale" => self.external.scale = v.as_f64(),
            "external.x" => self.external.centre[0] = v.as_f64(),
            "external.y" => self.external.centre[1] = v.as_f64(),
            "external.z" => self.external.centre[2] = v.as_f64(),
            // `auto` is pressure here; [`Config::from_settings`] makes it velocity with gravity
            // and for the schemes whose catalogue entry asks for it
            "conduction.signal" => self.conduction.velocity_signal = v.as_text() == "velocity",
            "time.cfl" => self.cfl = v.as_f64(),
            "time.dt_max" => self.dt_max = v.as_f64(),
            "time.individual_steps" => self.individual_steps = v.as_bool(),
            "time.limiter" => self.limiter = v.as_bool(),
            "run.threads" => self.threads = v.as_u64() as usize,
            "engine.fixed_dt" => self.fixed_dt = Some(v.as_f64()).filter(|&dt| dt > 0.0),
            "engine.fixed_h" => self.smoothing.fixed_h = v.as_bool(),
            "engine.resort_every" => self.resort_every = v.as_u64(),
            _ => unreachable!("no engine setting {name}"),
        }
    }
}

/// The value that the [`Default::SchemeOwn`] setting `name` takes as `auto` for a scheme, with
/// gravity or without.
pub fn scheme_own(name: &str, info: &SchemeInfo, gravity: bool) -> f64 {
    let own = info.dissipation(gravity);
    match name {
        "viscosity.alpha" => own.viscosity_alpha,
        "conduction.alpha" => own.conduction_alpha,
        _ => unreachable!("{name} has no value of the scheme's own"),
    }
}

impl Config {
    /// The number `v` of a [`Default::SchemeOwn`] setting, or for `auto` the scheme's own.
    fn number_or_own(&self, name: &str, v: &Value) -> f64 {
        match v {
            Value::Text(_) => scheme_own(name, self.scheme.info(), self.has_gravity()),
            _ => v.as_f64(),
        }
    }

    /// The configuration of a `dim`-dimensional run from `(key, value)`
    /// settings: `section.key` for the engine's, `scheme.key` for the scheme's
    /// own; the rest keep their defaults. Keys are applied in the tables'
    /// order (so `scheme.name` comes before the scheme's own keys and before
    /// `hydro.kernel: auto`); an unknown key, or one the scheme does not
    /// have, is an error naming it.
    pub fn from_settings(dim: usize, settings: &[(String, Value)]) -> Result<Config> {
        let given = |name: &str| settings.iter().find(|(k, _)| k == name).map(|(_, v)| v);
        for (k, _) in settings {
            let scheme_key = k.strip_prefix("scheme.").filter(|s| *s != "name");
            if scheme_key.is_none() && !Config::KEYS.iter().any(|key| key.name == k) {
                return Err(Error::invalid(format!(
                    "{k} is not a setting of the engine"
                )));
            }
        }
        let mut c = Config::default();
        if let Some(v) = given("scheme.name") {
            c.set("scheme.name", v)?;
        }
        // the scheme's own keys, in its table's order
        let own = c.scheme.info().keys;
        for (k, _) in settings {
            if let Some(key) = k.strip_prefix("scheme.").filter(|s| *s != "name") {
                if !own.iter().any(|o| o.name == key) {
                    return Err(Error::invalid(format!(
                        "scheme.{key} is not a setting of scheme {}",
                        c.scheme.info().name
                    )));
                }
            }
        }
        for key in own {
            if let Some(v) = given(&format!("scheme.{}", key.name)) {
                c.scheme.set(key.name, v)?;
            }
        }
        for key in Config::KEYS.iter().filter(|k| k.name != "scheme.name") {
            if let Some(v) = given(key.name) {
                c.set(key.name, v)?;
            }
        }
        let auto = |name: &str| given(name).is_none_or(|v| v.as_text() == "auto");
        if auto("hydro.kernel") {
            c.kernel = c.scheme.info().default_kernel;
        }
        // the scheme's own dissipation, or under gravity the family's on the velocity signal
        // (a pressure gradient is no discontinuity where gravity holds it)
        for name in ["viscosity.alpha", "conduction.alpha"] {
            if auto(name) {
                c.put(name, &Value::Text(AUTO.into()));
            }
        }
        if auto("conduction.signal") {
            c.conduction.velocity_signal = c
                .scheme
                .info()
                .dissipation(c.has_gravity())
                .conducts_on_velocity;
        }
        if dim == 1 && auto("viscosity.balsara") {
            // shear needs two dimensions
            c.viscosity.balsara = false;
        }
        Ok(c)
    }

    /// Whether any gravity acts: self-gravity or an external potential.
    pub fn has_gravity(&self) -> bool {
        self.gravity.enabled || self.external.is_on()
    }

    /// Checks every setting against its key's rule, and the rules between keys.
    pub fn validate(&self) -> Result<()> {
        self.scheme.validate()?;
        self.check_all()?;
        let v = &self.viscosity;
        if v.time_dependent && v.alpha_min > v.alpha {
            return Err(Error::invalid(format!(
                "viscosity.alpha_min ({}) is above viscosity.alpha ({}), the time-dependent viscosity's largest value",
                v.alpha_min, v.alpha
            )));
        }
        if self.has_gravity() && !(self.gravity.softening > 0.0) {
            return Err(Error::invalid(
                "gravity.softening must be > 0 with self-gravity or an external potential (it sets the softening and the gravitational step criterion)",
            ));
        }
        if self.individual_steps && self.fixed_dt.is_some() {
            return Err(Error::invalid(
                "a fixed time step and individual time steps exclude each other",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scheme::{
        PaSettings, VolumeSettings, VolumeSolver, ZUpdate, GRAVITY_DISSIPATION, SCHEMES,
    };

    fn set(k: &str, v: Value) -> (String, Value) {
        (k.to_string(), v)
    }

    /// The words engine key `name` accepts.
    fn choices(name: &str) -> &'static [&'static str] {
        match Config::KEYS.iter().find(|k| k.name == name).map(|k| k.rule) {
            Some(Rule::OneOf(words)) => words,
            other => panic!("{name}: {other:?}"),
        }
    }

    #[test]
    fn hydro_kernel_accepts_auto_and_every_kernel() {
        let mut names = vec!["auto"];
        names.extend(KernelKind::ALL.iter().map(|k| k.name()));
        assert_eq!(choices("hydro.kernel"), &names[..]);
    }

    #[test]
    fn scheme_name_accepts_exactly_the_catalogued_schemes() {
        let names: Vec<&str> = crate::scheme::SCHEMES.iter().map(|s| s.name).collect();
        assert_eq!(choices("scheme.name"), &names[..]);
        for s in crate::scheme::SCHEMES {
            assert_eq!(SchemeChoice::from_name(s.name).unwrap().info().name, s.name);
        }
    }

    #[test]
    fn defaults_are_the_tables_and_pass_their_own_rules() {
        let c = Config::default();
        for key in Config::KEYS {
            let want = match key.name {
                // `auto` resolves to the scheme's kernel and to the switch on
                "hydro.kernel" => Value::Text("cubic".into()),
                "viscosity.balsara" => Value::Text("on".into()),
                "conduction.signal" => Value::Text("pressure".into()),
                // and to the scheme's own numbers
                "viscosity.alpha" | "conduction.alpha" => {
                    Value::Float(scheme_own(key.name, c.scheme.info(), false))
                }
                _ => key.default.value(),
            };
            assert_eq!(c.get(key.name), want, "{}", key.name);
        }
        c.validate().unwrap();
        PaSettings::default().validate().unwrap();
        VolumeSettings::default().validate().unwrap();
        assert_eq!(PaSettings::default().alpha, 0.25);
        assert_eq!(
            VolumeSettings::default().solver,
            VolumeSolver::Sor { omega: 1.0 }
        );
    }

    #[test]
    fn settings_apply_in_table_order_and_unknown_keys_are_named() {
        let c = Config::from_settings(
            2,
            &[
                set("scheme.resync_every", Value::Int(5)),
                set("scheme.z_update", Value::Text("evolve".into())),
                set("hydro.gamma", Value::Float(1.4)),
                set("scheme.name", Value::Text("pa".into())),
            ],
        )
        .unwrap();
        match &c.scheme {
            SchemeChoice::PressurePower(s) => {
                assert_eq!(s.z_update, ZUpdate::Evolve { resync_every: 5 })
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(c.gamma, 1.4);
        assert!(c.viscosity.balsara, "auto is on in 2-D");
        let v =
            Config::from_settings(1, &[set("scheme.name", Value::Text("volume".into()))]).unwrap();
        assert_eq!(
            v.kernel,
            KernelKind::WendlandC4,
            "auto is the scheme's kernel"
        );
        assert!(!v.viscosity.balsara, "auto is off in 1-D");
        // conduction.signal: auto is the catalogue's choice without gravity, velocity with it,
        // and a value given is kept
        let signal = |scheme: &str, more: &[(String, Value)]| {
            let mut s = vec![set("scheme.name", Value::Text(scheme.into()))];
            s.extend_from_slice(more);
            Config::from_settings(3, &s)
                .unwrap()
                .conduction
                .velocity_signal
        };
        let gravity = [set("gravity.enabled", Value::Bool(true))];
        let pressure = [set("conduction.signal", Value::Text("pressure".into()))];
        for info in SCHEMES {
            assert_eq!(
                signal(info.name, &[]),
                info.dissipation.conducts_on_velocity,
                "{}",
                info.name
            );
            assert!(signal(info.name, &gravity), "{}", info.name);
            assert!(!signal(info.name, &pressure), "{}", info.name);
        }
        assert!(signal("pa", &[]) && !signal("disph", &[]));
        // viscosity.alpha and conduction.alpha: auto (given or not) is the scheme's own, a
        // number given is kept, and another word is refused
        for info in SCHEMES {
            let of = |more: &[(String, Value)]| {
                let mut s = vec![set("scheme.name", Value::Text(info.name.into()))];
                s.extend_from_slice(more);
                let c = Config::from_settings(1, &s).unwrap();
                (c.viscosity.alpha, c.conduction.alpha)
            };
            let own = (
                info.dissipation.viscosity_alpha,
                info.dissipation.conduction_alpha,
            );
            assert_eq!(of(&[]), own, "{}", info.name);
            let gravity = [
                set("gravity.enabled", Value::Bool(true)),
                set("gravity.softening", Value::Float(0.01)),
            ];
            let under_gravity = (
                GRAVITY_DISSIPATION.viscosity_alpha,
                GRAVITY_DISSIPATION.conduction_alpha,
            );
            assert_eq!(of(&gravity), under_gravity, "{}", info.name);
            let auto = Value::Text("auto".into());
            let both_auto = [
                set("viscosity.alpha", auto.clone()),
                set("conduction.alpha", auto),
            ];
            assert_eq!(of(&both_auto), own, "{}", info.name);
            let given = [
                set("viscosity.alpha", Value::Float(0.3)),
                set("conduction.alpha", Value::Int(0)),
            ];
            assert_eq!(of(&given), (0.3, 0.0), "{}", info.name);
        }
        assert_eq!(
            Config::from_settings(1, &[set("scheme.name", Value::Text("ssph".into()))])
                .unwrap()
                .viscosity
                .alpha,
            0.8,
            "ssph takes SWIFT minimal's alpha"
        );
        let e = Config::from_settings(1, &[set("viscosity.alpha", Value::Text("on".into()))])
            .unwrap_err();
        assert_eq!(
            e.message,
            "viscosity.alpha must be a number or auto, got 'on'"
        );
        let e =
            Config::from_settings(1, &[set("conduction.alpha", Value::Float(-1.0))]).unwrap_err();
        assert_eq!(e.message, "conduction.alpha must be >= 0, got -1");
        let e = Config::from_settings(1, &[set("hydro.gama", Value::Float(1.4))]).unwrap_err();
        assert_eq!(e.message, "hydro.gama is not a setting of the engine");
        let e = Config::from_settings(1, &[set("scheme.alpha", Value::Float(0.1))]).unwrap_err();
        assert_eq!(e.message, "scheme.alpha is not a setting of scheme disph");
        let e = Config::from_settings(1, &[set("time.cfl", Value::Float(2.0))]).unwrap_err();
        assert_eq!(e.message, "time.cfl must be in (0, 1], got 2");
    }
}
