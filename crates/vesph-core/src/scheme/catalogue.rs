//! What each scheme is, for people and programs: its name, its weight Z as
//! a product of powers of physical quantities, its default kernel and its
//! own settings (the key tables of [`PaSettings`] and [`VolumeSettings`]).
//! The Python package, the docs and the benchmarks read this list
//! (`vesph._engine.schemes()`) instead of keeping their own.

use super::{
    DisphSettings, Law, PaSettings, PaSolver, Relaxation, SchemeChoice, VolumeSettings,
    VolumeSolver, ZUpdate,
};
use crate::error::{Error, Result};
use crate::kernel::KernelKind;
use crate::settings::{Default, Key, Rule, Settings, Value};

/// A physical quantity a weight is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// the mass m
    Mass,
    /// U = m u
    ThermalEnergy,
    /// the pressure p
    Pressure,
    /// the volume V
    Volume,
}

impl Quantity {
    /// The name Python sees.
    pub fn name(&self) -> &'static str {
        match self {
            Quantity::Mass => "mass",
            Quantity::ThermalEnergy => "thermal_energy",
            Quantity::Pressure => "pressure",
            Quantity::Volume => "volume",
        }
    }
}

/// The power of a quantity in a weight: a number, or a setting's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Power {
    /// this number
    Fixed(f64),
    /// the value of the scheme's own setting of this name (`scheme.NAME`)
    Setting(&'static str),
}

/// One member of the family.
#[derive(Clone, Copy, Debug)]
pub struct SchemeInfo {
    /// `scheme.name`
    pub name: &'static str,
    /// one line: what it is
    pub summary: &'static str,
    /// the weight Z = Π quantity^power (formulations.md §1)
    pub weight: &'static [(Quantity, Power)],
    /// the kernel `hydro.kernel: auto` means
    pub default_kernel: KernelKind,
    /// its dissipation without gravity: what `viscosity.alpha`, `conduction.alpha`
    /// and `conduction.signal` mean when they are `auto` (formulations.md §5; with
    /// gravity every scheme takes [`GRAVITY_DISSIPATION`])
    pub dissipation: Dissipation,
    /// its own settings (`scheme.KEY`)
    pub keys: &'static [Key],
}

/// A scheme's own artificial viscosity and conduction: the values its `auto`
/// settings take, each chosen by measurement (formulations.md §5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dissipation {
    /// `viscosity.alpha: auto`, Monaghan's α (formulations.md (F41))
    pub viscosity_alpha: f64,
    /// `conduction.alpha: auto`, Price's α_u (formulations.md (F44))
    pub conduction_alpha: f64,
    /// whether `conduction.signal: auto` means the velocity signal |v_ij·r̂_ij|
    /// instead of Price's pressure signal (formulations.md (F44))
    pub conducts_on_velocity: bool,
}

/// The family's dissipation: Monaghan's α = 1, and α_u = 8 on Price's pressure signal.
const FAMILY_DISSIPATION: Dissipation = Dissipation {
    viscosity_alpha: 1.0,
    conduction_alpha: 8.0,
    conducts_on_velocity: false,
};

/// The dissipation of every scheme under gravity (self-gravity or an external potential):
/// the velocity signal, which vanishes in hydrostatic equilibrium, at the family's α and α_u
/// (measured, formulations.md §5: the n = 1 polytrope keeps its radius best with them).
pub const GRAVITY_DISSIPATION: Dissipation = Dissipation {
    conducts_on_velocity: true,
    ..FAMILY_DISSIPATION
};

impl SchemeInfo {
    /// What its `auto` dissipation settings mean, with gravity or without.
    pub fn dissipation(&self, gravity: bool) -> Dissipation {
        if gravity {
            GRAVITY_DISSIPATION
        } else {
            self.dissipation
        }
    }
}

/// Every scheme, in the order the docs list them.
pub const SCHEMES: &[SchemeInfo] = &[
    SchemeInfo {
        name: "ssph",
        summary: "standard SPH, Lagrangian with grad-h terms",
        weight: &[(Quantity::Mass, Power::Fixed(1.0))],
        default_kernel: KernelKind::CubicSpline,
        // measured (formulations.md section 5): SWIFT minimal's alpha = 0.8, and a little
        // conduction on the velocity signal (Price's own alpha_u = 1), put ssph at or below
        // SWIFT minimal on Sod and on Toro 3 together; with the family's, Toro 3's contact
        // smears (L1 rho/5 0.0080 against SWIFT's 0.0066)
        dissipation: Dissipation {
            viscosity_alpha: 0.8,
            conduction_alpha: 1.0,
            conducts_on_velocity: true,
        },
        keys: &[],
    },
    SchemeInfo {
        name: "disph",
        summary:
            "energy-weighted, density-independent SPH (the notes' form, or the Lagrangian one)",
        weight: &[(Quantity::ThermalEnergy, Power::Fixed(1.0))],
        default_kernel: KernelKind::CubicSpline,
        dissipation: FAMILY_DISSIPATION,
        keys: DisphSettings::KEYS,
    },
    SchemeInfo {
        name: "pa",
        summary: "pressure-power SPH, y = p^alpha, implicit in y",
        weight: &[
            (Quantity::Pressure, Power::Setting("alpha")),
            (Quantity::Volume, Power::Fixed(1.0)),
        ],
        default_kernel: KernelKind::CubicSpline,
        // measured (formulations.md section 5): Price's pressure signal conducts across the
        // contact of a strong shock tube, which smears it (Toro 3, L1 rho/5 0.0100 -> 0.0050
        // with the velocity signal at alpha_u = 4); at the family's alpha_u = 8 the 3-D Sedov
        // shell at alpha = 0.5 runs 5.2% ahead, at 4 it is within 5%
        dissipation: Dissipation {
            conduction_alpha: 4.0,
            conducts_on_velocity: true,
            ..FAMILY_DISSIPATION
        },
        keys: PaSettings::KEYS,
    },
    SchemeInfo {
        name: "volume",
        summary: "the alpha -> 0 limit: sum_j V_j W_ij = 1 solved by SOR (or CG) every step",
        weight: &[(Quantity::Volume, Power::Fixed(1.0))],
        // B-splines are not positive definite in 2-D and 3-D: the matrix can be singular;
        // Wendland C4 (at its own eta, 1.5) keeps the lattice errors below 0.6% where C2 has 2-6%
        default_kernel: KernelKind::WendlandC4,
        dissipation: FAMILY_DISSIPATION,
        keys: VolumeSettings::KEYS,
    },
];

impl SchemeChoice {
    /// This scheme's entry of [`SCHEMES`].
    pub fn info(&self) -> &'static SchemeInfo {
        let name = match self {
            SchemeChoice::Ssph => "ssph",
            SchemeChoice::Disph(_) => "disph",
            SchemeChoice::PressurePower(_) => "pa",
            SchemeChoice::Volume(_) => "volume",
        };
        SCHEMES
            .iter()
            .find(|s| s.name == name)
            .expect("every scheme is listed")
    }

    /// Sets the scheme's own setting `key` (`scheme.KEY` without the prefix).
    pub fn set(&mut self, key: &str, v: &Value) -> Result<()> {
        let name = self.info().name;
        let not_here = || Error::invalid(format!("scheme.{key} is not a setting of scheme {name}"));
        match self {
            SchemeChoice::PressurePower(s) if PaSettings::KEYS.iter().any(|k| k.name == key) => {
                s.set(key, v)
            }
            SchemeChoice::Volume(s) if VolumeSettings::KEYS.iter().any(|k| k.name == key) => {
                s.set(key, v)
            }
            SchemeChoice::Disph(s) if DisphSettings::KEYS.iter().any(|k| k.name == key) => {
                s.set(key, v)
            }
            _ => Err(not_here()),
        }
    }
}

/// The table default of `name` in `keys`.
fn default_of(keys: &[Key], name: &str) -> Value {
    keys.iter()
        .find(|k| k.name == name)
        .map(|k| k.default.value())
        .expect("a key of the table")
}

/// `scheme.law`, a key of disph's and pa's tables.
#[rustfmt::skip]
const LAW_KEY: Key = Key::new("law", Default::Text("notes"), Rule::OneOf(Law::NAMES), "the pair law: notes = the notes' (F14), (F11) with the symmetrised kernel; lagrangian = the family's law from the Lagrangian (Hopkins 2013), each kernel at its own h with the grad-h terms of how h is set: for disph the published DISPH (Saitoh & Makino 2013), (F46), (F47); for pa, whose h follows the number density, (F48)-(F50). It holds a self-gravitating star in equilibrium far better (docs/gravity.md)");

impl Settings for DisphSettings {
    const PREFIX: &'static str = "scheme.";
    #[rustfmt::skip]
    const KEYS: &'static [Key] = &[
        LAW_KEY,
    ];

    fn get(&self, name: &str) -> Value {
        match name {
            "law" => Value::Text(self.law.name().into()),
            _ => unreachable!("disph has no setting {name}"),
        }
    }

    fn put(&mut self, name: &str, v: &Value) {
        match name {
            "law" => self.law = Law::from_name(v.as_text()),
            _ => unreachable!("disph has no setting {name}"),
        }
    }
}

impl Settings for PaSettings {
    const PREFIX: &'static str = "scheme.";
    #[rustfmt::skip]
    const KEYS: &'static [Key] = &[
        Key::new("alpha", Default::Float(0.25), Rule::within(0.0, 1.0), "the exponent alpha of y = p^alpha (formulations.md §3); 1 is DISPH, 1/gamma pressure-entropy SPH"),
        Key::new("z_update", Default::Text("iterate"), Rule::OneOf(&["iterate", "evolve"]), "how Z is updated each step: solved by fixed-point iteration, or evolved in time"),
        Key::new("tolerance", Default::Float(1e-6), Rule::above(0.0, false), "convergence tolerance of the Z solve, max|sum Z W / y - 1|"),
        Key::new("max_iterations", Default::Int(200), Rule::above(0.0, false), "maximum number of Newton steps or fixed-point iterations per step; more is an error naming the residual"),
        Key::new("solver", Default::Text("newton"), Rule::OneOf(&["newton", "fixed-point"]), "how Z is solved at fixed h (formulations.md §3): newton, Newton's method in ln y with a conjugate-gradient solve per step; fixed-point, the iteration (F27), (F28) with the update set by scheme.relaxation"),
        Key::new("resync_every", Default::Int(10), Rule::above(0.0, false), "evolve mode: re-synchronise Z by iteration every N steps"),
        LAW_KEY,
        Key::new("relaxation", Default::Text("log"), Rule::OneOf(&["log", "plain"]), "solver fixed-point: the iteration's update of y: log, ln y <- (1-alpha) ln y_old + alpha ln sum Z W (formulations.md §3; converges for every alpha); plain, the notes' y <- sum Z W, (F27), (F28), notes [31], [32] (diverges for alpha < 1/2)"),
    ];

    fn get(&self, name: &str) -> Value {
        match name {
            "alpha" => Value::Float(self.alpha),
            "z_update" => Value::Text(
                match self.z_update {
                    ZUpdate::Iterate => "iterate",
                    ZUpdate::Evolve { .. } => "evolve",
                }
                .into(),
            ),
            "tolerance" => Value::Float(self.tolerance),
            "max_iterations" => Value::Int(self.max_iterations as u64),
            "resync_every" => match self.z_update {
                ZUpdate::Evolve { resync_every } => Value::Int(resync_every),
                ZUpdate::Iterate => default_of(Self::KEYS, name),
            },
            "solver" => Value::Text(
                match self.solver {
                    PaSolver::Newton => "newton",
                    PaSolver::FixedPoint => "fixed-point",
                }
                .into(),
            ),
            "relaxation" => Value::Text(
                match self.relaxation {
                    Relaxation::Log => "log",
                    Relaxation::Plain => "plain",
                }
                .into(),
            ),
            "law" => Value::Text(self.law.name().into()),
            _ => unreachable!("pa has no setting {name}"),
        }
    }

    fn put(&mut self, name: &str, v: &Value) {
        match name {
            "alpha" => self.alpha = v.as_f64(),
            "z_update" => {
                self.z_update = match v.as_text() {
                    "evolve" => ZUpdate::Evolve {
                        resync_every: default_of(Self::KEYS, "resync_every").as_u64(),
                    },
                    _ => ZUpdate::Iterate,
                }
            }
            "tolerance" => self.tolerance = v.as_f64(),
            "max_iterations" => self.max_iterations = v.as_u64() as u32,
            // only the evolved Z re-synchronises
            "resync_every" => {
                if let ZUpdate::Evolve { resync_every } = &mut self.z_update {
                    *resync_every = v.as_u64();
                }
            }
            "solver" => {
                self.solver = match v.as_text() {
                    "fixed-point" => PaSolver::FixedPoint,
                    _ => PaSolver::Newton,
                }
            }
            "relaxation" => {
                self.relaxation = match v.as_text() {
                    "plain" => Relaxation::Plain,
                    _ => Relaxation::Log,
                }
            }
            "law" => self.law = Law::from_name(v.as_text()),
            _ => unreachable!("pa has no setting {name}"),
        }
    }
}

impl Settings for VolumeSettings {
    const PREFIX: &'static str = "scheme.";
    #[rustfmt::skip]
    const KEYS: &'static [Key] = &[
        Key::new("solver", Default::Text("sor"), Rule::OneOf(&["sor", "cg"]), "volume-element solver: successive over-relaxation or conjugate gradient"),
        Key::new("omega", Default::Float(1.0), Rule::Range {
                lo: 0.0, lo_closed: false, hi: 2.0, hi_closed: false, }, "SOR relaxation factor"),
        Key::new("sweeps", Default::Int(2), Rule::above(0.0, false), "solver sweeps (or CG iterations) every step"),
        Key::new("max_sweeps", Default::Int(1000), Rule::above(0.0, false), "sweeps go on past `sweeps` until the residual is below `tolerance`, up to this many; then the run stops"),
        Key::new("tolerance", Default::Float(1e-3), Rule::above(0.0, false), "largest accepted residual max_i |sum_j V_j W_ij - 1|"),
        Key::new("h_mode", Default::Text("adaptive"), Rule::OneOf(&["adaptive", "constant"]), "adaptive or constant smoothing lengths"),
        Key::new("volume_floor", Default::Float(0.25), Rule::Range {
                lo: 0.0, lo_closed: true, hi: 1.0, hi_closed: false, }, "SOR keeps V_i >= volume_floor / sum_j W_ij (a projected sweep: where the bound holds, sum_j V_j W_ij >= 1 instead of = 1); 0 = no bound, and V <= 0 stops the run"),
    ];

    fn get(&self, name: &str) -> Value {
        match name {
            "solver" => Value::Text(
                match self.solver {
                    VolumeSolver::Sor { .. } => "sor",
                    VolumeSolver::Cg => "cg",
                }
                .into(),
            ),
            "omega" => match self.solver {
                VolumeSolver::Sor { omega } => Value::Float(omega),
                VolumeSolver::Cg => default_of(Self::KEYS, name),
            },
            "sweeps" => Value::Int(self.sweeps as u64),
            "max_sweeps" => Value::Int(self.max_sweeps as u64),
            "tolerance" => Value::Float(self.tolerance),
            "volume_floor" => Value::Float(self.volume_floor),
            "h_mode" => Value::Text(
                if self.constant_h {
                    "constant"
                } else {
                    "adaptive"
                }
                .into(),
            ),
            _ => unreachable!("volume has no setting {name}"),
        }
    }

    fn put(&mut self, name: &str, v: &Value) {
        match name {
            "solver" => {
                self.solver = match v.as_text() {
                    "cg" => VolumeSolver::Cg,
                    _ => VolumeSolver::Sor {
                        omega: default_of(Self::KEYS, "omega").as_f64(),
                    },
                }
            }
            // only SOR relaxes
            "omega" => {
                if let VolumeSolver::Sor { omega } = &mut self.solver {
                    *omega = v.as_f64();
                }
            }
            "sweeps" => self.sweeps = v.as_u64() as u32,
            "max_sweeps" => self.max_sweeps = v.as_u64() as u32,
            "tolerance" => self.tolerance = v.as_f64(),
            "volume_floor" => self.volume_floor = v.as_f64(),
            "h_mode" => self.constant_h = v.as_text() == "constant",
            _ => unreachable!("volume has no setting {name}"),
        }
    }
}
