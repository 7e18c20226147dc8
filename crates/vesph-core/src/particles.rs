//! Structure-of-arrays particle storage.
//!
//! Entries `0..n_owned` are the particles this process owns; entries
//! `n_owned..len()` are ghosts (periodic images, wall particles, or, later,
//! copies received from other MPI ranks), laid down by [`crate::ghosts`].
//! Ghost entries are refreshed copies: a pass reads them like any other
//! neighbour, and never writes them.
//!
//! # The field list
//!
//! Every particle field is declared once, in the `particle_fields!`
//! invocation below, with its kind: *copied* (owned particles and ghosts:
//! what a neighbour pass reads, copied into each ghost from its source) or
//! *owned* (the owned particles only: the integrator's state), its type
//! ([`FieldType`]), and whether it is in checkpoints. That list generates the
//! [`Particles`] struct, the per-kind iteration behind ghosts, permutation
//! and MPI packing, the table [`Particles::FIELDS`], and the by-name access
//! ([`Particles::field`], [`Particles::from_columns`]) through which the
//! Python binding writes and reads checkpoints. A new field is one line there.

use crate::error::{Error, Result};
use crate::geometry::Vector;

/// Which entries hold a field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldScope {
    /// owned particles and ghosts: ghosts copy it from their source
    /// (`position` shifted by the periodic image)
    Copied,
    /// owned particles only
    Owned,
}

/// The type of a field's values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldType {
    /// `f64`
    Scalar,
    /// `[f64; D]`
    Vector,
    /// `u64` (particle IDs, ticks of the timeline)
    Id,
    /// `u32` (counts)
    Count,
}

/// One row of the field table ([`Particles::FIELDS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FieldInfo {
    /// the field's name, which is also its checkpoint name
    pub name: &'static str,
    /// which entries hold it
    pub scope: FieldScope,
    /// the type of its values
    pub kind: FieldType,
    /// whether checkpoints hold it; a field that is not (a transient one) is
    /// rebuilt before it is read, and starts at its initial value on restore
    pub checkpointed: bool,
    /// whether a failed step puts it back (the step's restore point holds
    /// it): every field but those no step changes (`[fixed]`) and the
    /// scratch that means nothing between steps (`[scratch]`)
    pub restored: bool,
    /// the name a checkpoint written before the field was renamed uses
    pub legacy_name: Option<&'static str>,
}

/// A field's values, borrowed (every entry, ghosts included for copied fields).
#[derive(Clone, Copy, Debug)]
pub enum FieldRef<'a, const D: usize> {
    /// a [`FieldType::Scalar`] field
    Scalar(&'a [f64]),
    /// a [`FieldType::Vector`] field
    Vector(&'a [Vector<D>]),
    /// a [`FieldType::Id`] field
    Id(&'a [u64]),
    /// a [`FieldType::Count`] field
    Count(&'a [u32]),
}

impl<const D: usize> FieldRef<'_, D> {
    /// The first `n` values, copied into a column.
    pub fn to_column(&self, n: usize) -> Column<D> {
        match self {
            FieldRef::Scalar(v) => Column::Scalar(v[..n].to_vec()),
            FieldRef::Vector(v) => Column::Vector(v[..n].to_vec()),
            FieldRef::Id(v) => Column::Id(v[..n].to_vec()),
            FieldRef::Count(v) => Column::Count(v[..n].to_vec()),
        }
    }
}

/// A field's values, owned: one column of a checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub enum Column<const D: usize> {
    /// a [`FieldType::Scalar`] field
    Scalar(Vec<f64>),
    /// a [`FieldType::Vector`] field
    Vector(Vec<Vector<D>>),
    /// a [`FieldType::Id`] field
    Id(Vec<u64>),
    /// a [`FieldType::Count`] field
    Count(Vec<u32>),
}

impl<const D: usize> Column<D> {
    /// The number of entries.
    pub fn len(&self) -> usize {
        match self {
            Column::Scalar(v) => v.len(),
            Column::Vector(v) => v.len(),
            Column::Id(v) => v.len(),
            Column::Count(v) => v.len(),
        }
    }

    /// Whether the column has no entries.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The storage of a field of some type: its [`FieldType`], and how it is
/// viewed and replaced whole.
pub trait FieldStorage<const D: usize>: Sized {
    /// the type of the values
    const TYPE: FieldType;
    /// The values, borrowed.
    fn view(&self) -> FieldRef<'_, D>;
    /// The values of `column`, or the column back when it holds another type.
    fn take(column: Column<D>) -> std::result::Result<Self, Column<D>>;
    /// The values as a column.
    fn into_column(self) -> Column<D>;
}

/// Implements [`FieldStorage`] for `Vec<$t>` as the variant `$kind`.
macro_rules! field_storage {
    ($t:ty, $kind:ident) => {
        impl<const D: usize> FieldStorage<D> for Vec<$t> {
            const TYPE: FieldType = FieldType::$kind;
            fn view(&self) -> FieldRef<'_, D> {
                FieldRef::$kind(self)
            }
            fn take(column: Column<D>) -> std::result::Result<Self, Column<D>> {
                match column {
                    Column::$kind(v) => Ok(v),
                    other => Err(other),
                }
            }
            fn into_column(self) -> Column<D> {
                Column::$kind(self)
            }
        }
    };
}
field_storage!(f64, Scalar);
field_storage!(Vector<D>, Vector);
field_storage!(u64, Id);
field_storage!(u32, Count);

/// The legacy checkpoint name among a field's options.
macro_rules! legacy_name {
    () => {
        None
    };
    (transient) => {
        None
    };
    (scratch) => {
        None
    };
    (fixed) => {
        None
    };
    (was $old:literal) => {
        Some($old)
    };
}

/// Whether a field's options leave it in checkpoints.
macro_rules! checkpointed {
    (transient) => {
        false
    };
    (scratch) => {
        false
    };
    ($($other:tt)*) => {
        true
    };
}

/// Whether a field's options leave it in the restore point of a step.
macro_rules! restored {
    (scratch) => {
        false
    };
    (fixed) => {
        false
    };
    ($($other:tt)*) => {
        true
    };
}

/// The [`FieldInfo`] of field `$name` of type `$t` held by `$scope` entries,
/// with the field's options (see `particle_fields!`).
macro_rules! field_info {
    ($name:ident, $scope:ident, $t:ty $(, $($opt:tt)*)?) => {
        FieldInfo {
            name: stringify!($name),
            scope: FieldScope::$scope,
            kind: <Vec<$t> as FieldStorage<D>>::TYPE,
            checkpointed: checkpointed!($($($opt)*)?),
            restored: restored!($($($opt)*)?),
            legacy_name: legacy_name!($($($opt)*)?),
        }
    };
}

/// Generates, from one list of fields (see the module notes), the
/// [`Particles`] struct, `with_len`, the table [`Particles::FIELDS`], the
/// by-name access, and the macros `for_each_copied_field!` and
/// `for_each_owned_field!` (every copied field but the shifted `position`,
/// and every owned field). Each field is `name: type = initial value`,
/// optionally followed by `, [was "old checkpoint name"]`, `, [transient]`
/// (not in checkpoints), `, [scratch]` (not in checkpoints, and meaningless
/// between steps, so no restore point holds it) or `, [fixed]` (no step
/// changes it, so no restore point holds it). `$d` is a `$`, for the
/// generated macros.
macro_rules! particle_fields {
    (
        $d:tt
        shifted { $( $(#[$sm:meta])* $sf:ident : $st:ty = $si:expr $(, [$($so:tt)*])? ; )* }
        copied { $( $(#[$cm:meta])* $cf:ident : $ct:ty = $ci:expr $(, [$($co:tt)*])? ; )* }
        owned { $( $(#[$om:meta])* $of:ident : $ot:ty = $oi:expr $(, [$($oo:tt)*])? ; )* }
    ) => {
        /// The particle arrays. Energies are extensive: `thermal_energy[i] = U_i = m_i u_i`.
        #[derive(Clone, Debug, Default)]
        pub struct Particles<const D: usize> {
            /// number of owned (non-ghost) particles
            pub n_owned: usize,
            /// the owned fields that this run's settings never use, held empty
            /// ([`Self::set_dormant`])
            pub dormant: Dormant,
            $( $(#[$sm])* pub $sf: Vec<$st>, )*
            $( $(#[$cm])* pub $cf: Vec<$ct>, )*
            $( $(#[$om])* pub $of: Vec<$ot>, )*
        }

        /// Per owned field, whether it is dormant: a field the run's settings
        /// never read or write (the potential without gravity, say), held as
        /// an empty array so that it costs no memory, and read as its initial
        /// value ([`Particles::column`]). Permutation, migration and the
        /// restore point pass it by.
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct Dormant {
            $( #[doc = concat!("whether `", stringify!($of), "` is dormant")] pub $of: bool, )*
        }

        impl<const D: usize> Particles<D> {
            /// Every field: name (the checkpoint name), scope, type, whether
            /// checkpoints hold it, and its older checkpoint name.
            pub const FIELDS: &'static [FieldInfo] = &[
                $( field_info!($sf, Copied, $st $(, $($so)*)?), )*
                $( field_info!($cf, Copied, $ct $(, $($co)*)?), )*
                $( field_info!($of, Owned, $ot $(, $($oo)*)?), )*
            ];

            /// The words of one packed neighbour-visible entry ([`Self::pack_visible`]).
            pub const VISIBLE_WORDS: usize =
                0 $( + <$st as Words>::WORDS )* $( + <$ct as Words>::WORDS )*;

            /// Makes room for `extra` more entries of every neighbour-visible
            /// field, with a quarter more to spare, when they do not fit:
            /// `Vec`'s own growth would double the arrays' storage (a second
            /// copy of the owned particles' fields for every few ghosts), and
            /// the spare keeps a later pass with a few more ghosts from
            /// allocating again.
            pub fn reserve_entries(&mut self, extra: usize) {
                let len = self.len();
                if self.position.capacity() >= len + extra {
                    return;
                }
                let room = extra + extra / 4;
                $( self.$sf.reserve_exact(len + room - self.$sf.len()); )*
                $( self.$cf.reserve_exact(len + room - self.$cf.len()); )*
            }

            /// Makes the fields of `dormant` dormant (their arrays dropped)
            /// and the others live (an array that was dormant comes back at
            /// its initial value, which is what it read as). Call with no
            /// ghosts present; nothing is done when the set is unchanged.
            pub fn set_dormant(&mut self, dormant: Dormant) {
                if dormant == self.dormant {
                    return;
                }
                let n = self.n_owned;
                $(
                    if dormant.$of && !self.dormant.$of {
                        self.$of = Vec::new();
                    } else if !dormant.$of && self.dormant.$of {
                        self.$of = vec![$oi; n];
                    }
                )*
                self.dormant = dormant;
            }

            /// The owned entries of the field called `name`, a dormant one as
            /// its initial value (see [`Self::FIELDS`]).
            pub fn column(&self, name: &str) -> Option<Column<D>> {
                let n = self.n_owned;
                match name {
                    $( stringify!($of) if self.dormant.$of => {
                        Some(<Vec<$ot> as FieldStorage<D>>::into_column(vec![$oi; n]))
                    } )*
                    _ => self.field(name).map(|f| f.to_column(n)),
                }
            }

            /// `n` owned particles, every field at its initial value.
            pub fn with_len(n: usize) -> Self {
                Particles {
                    n_owned: n,
                    dormant: Dormant::default(),
                    $( $sf: vec![$si; n], )*
                    $( $cf: vec![$ci; n], )*
                    $( $of: vec![$oi; n], )*
                }
            }

            /// The field called `name` (see [`Self::FIELDS`]), every entry.
            pub fn field(&self, name: &str) -> Option<FieldRef<'_, D>> {
                match name {
                    $( stringify!($sf) => Some(self.$sf.view()), )*
                    $( stringify!($cf) => Some(self.$cf.view()), )*
                    $( stringify!($of) => Some(self.$of.view()), )*
                    _ => None,
                }
            }

            /// Saves into `saved` the owned entries of every live field a
            /// step may change ([`FieldInfo::restored`]; dormant fields are
            /// never written): a step's restore point. It reuses `saved`'s
            /// storage (no allocation once it has held as many entries), and
            /// copies the fields side by side on the current thread pool once
            /// the storage suffices (allocating from several threads at once
            /// would spread the arrays over the allocator's per-thread
            /// arenas). Ghosts are not saved: every pass that reads them
            /// builds them first.
            pub fn save_into(&self, saved: &mut Self) {
                let n = self.n_owned;
                saved.n_owned = n;
                saved.dormant = self.dormant;
                let fits = true
                    $( && (!restored!($($($so)*)?) || saved.$sf.capacity() >= n) )*
                    $( && (!restored!($($($co)*)?) || saved.$cf.capacity() >= n) )*
                    $( && (!restored!($($($oo)*)?) || self.dormant.$of || saved.$of.capacity() >= n) )*;
                $( if self.dormant.$of { saved.$of = Vec::new(); } )*
                if !fits {
                    $( if restored!($($($so)*)?) { save_owned(&mut saved.$sf, &self.$sf, n); } )*
                    $( if restored!($($($co)*)?) { save_owned(&mut saved.$cf, &self.$cf, n); } )*
                    $( if restored!($($($oo)*)?) && !self.dormant.$of { save_owned(&mut saved.$of, &self.$of, n); } )*
                    return;
                }
                rayon::scope(|s| {
                    $( if restored!($($($so)*)?) { s.spawn(|_| save_owned(&mut saved.$sf, &self.$sf, n)); } )*
                    $( if restored!($($($co)*)?) { s.spawn(|_| save_owned(&mut saved.$cf, &self.$cf, n)); } )*
                    $( if restored!($($($oo)*)?) && !self.dormant.$of { s.spawn(|_| save_owned(&mut saved.$of, &self.$of, n)); } )*
                });
            }

            /// Puts back what [`Self::save_into`] saved, and drops the ghosts
            /// (the next pass builds them again). The owned particles and
            /// the dormant set must be the ones saved: a step never adds,
            /// removes or reorders particles, nor wakes a field.
            pub fn restore_from(&mut self, saved: &Self) {
                assert_eq!(self.n_owned, saved.n_owned, "a step changed the owned particles");
                assert_eq!(self.dormant, saved.dormant, "a step changed the dormant fields");
                self.truncate_ghosts();
                rayon::scope(|s| {
                    $( if restored!($($($so)*)?) { s.spawn(|_| self.$sf.copy_from_slice(&saved.$sf)); } )*
                    $( if restored!($($($co)*)?) { s.spawn(|_| self.$cf.copy_from_slice(&saved.$cf)); } )*
                    $( if restored!($($($oo)*)?) && !self.dormant.$of { s.spawn(|_| self.$of.copy_from_slice(&saved.$of)); } )*
                });
            }

            /// Replaces the field called `name` by `column`; gives the column
            /// back when there is no such field or it holds another type.
            fn replace_field(
                &mut self,
                name: &str,
                column: Column<D>,
            ) -> std::result::Result<(), Column<D>> {
                match name {
                    $( stringify!($sf) => replace(&mut self.$sf, column), )*
                    $( stringify!($cf) => replace(&mut self.$cf, column), )*
                    $( stringify!($of) => replace(&mut self.$of, column), )*
                    _ => Err(column),
                }
            }
        }

        /// Runs `$body` with `$v` bound to each field that ghosts copy from
        /// their source, except `position` (which ghosts shift).
        macro_rules! for_each_copied_field {
            ($d p:expr, $d v:ident => $d body:expr) => {{
                $( {
                    let $d v = &mut $d p.$cf;
                    $d body;
                } )*
            }};
        }

        /// Runs `$body` with `$v` bound to each live (not dormant) field that
        /// only owned particles have.
        macro_rules! for_each_owned_field {
            ($d p:expr, $d v:ident => $d body:expr) => {{
                $( if !$d p.dormant.$of {
                    let $d v = &mut $d p.$of;
                    $d body;
                } )*
            }};
        }
    };
}

/// Makes `to` a copy of the first `n` entries of `from`, reusing its storage.
fn save_owned<T: Copy>(to: &mut Vec<T>, from: &[T], n: usize) {
    to.clear();
    to.extend_from_slice(&from[..n]);
}

/// Replaces `field` by `column` if it holds the field's type.
fn replace<const D: usize, S: FieldStorage<D>>(
    field: &mut S,
    column: Column<D>,
) -> std::result::Result<(), Column<D>> {
    *field = S::take(column)?;
    Ok(())
}

particle_fields! {
    $
    shifted {
        /// position (a ghost holds its source's, shifted by the periodic image)
        position: Vector<D> = [0.0; D];
    }
    copied {
        /// particle ID
        id: u64 = 0, [fixed];
        /// velocity used by the force passes (the predicted full-step value)
        velocity: Vector<D> = [0.0; D];
        /// particle mass m
        mass: f64 = 0.0, [fixed];
        /// the extensive thermal energy U = m u (the specific u is U / m), as
        /// used by the force passes
        thermal_energy: f64 = 0.0, [was "energy"];
        /// smoothing length h (support radius H = gamma_K h)
        h: f64 = 0.0;
        /// the scheme's weight Z (notes [1], [14])
        weight: f64 = 0.0;
        /// the smoothed weight y = sum_j Z_j W_ij (notes [2], [14])
        smoothed: f64 = 0.0;
        /// volume element V = Z / y
        volume: f64 = 0.0;
        /// mass density m / V
        density: f64 = 0.0;
        /// pressure p(ρ, u) from the equation of state
        pressure: f64 = 0.0;
        /// sound speed c(ρ, u) from the equation of state
        sound_speed: f64 = 0.0;
        /// grad-h term of the particle's pair law: where h follows y, the
        /// correction f_i = [1 + h/(D y) dy/dh]^-1 (Springel & Hernquist 2002,
        /// formulations.md (F20)); for `pa` with h from the number density and
        /// the Lagrangian law, ψ_i of (F50); 1 where the law uses none
        grad_h: f64 = 1.0;
        /// Balsara (1995) switch in [0, 1]
        balsara: f64 = 1.0;
        /// the particle's viscosity strength α_i: constant, or evolved by the
        /// Cullen & Dehnen (2010) switch (`crate::viscosity`)
        viscosity_alpha: f64 = 1.0;
    }
    owned {
        // what the volume pass measures of a particle for itself (no
        // neighbour reads them, so ghosts do not carry them)
        /// (div v)_i estimated with the weights Z by the smoothing pass (notes
        /// [18]), for the Balsara switch only; compare [`Self::div_v_volume`]
        balsara_div_v: f64 = 0.0, [was "div_v"];
        /// |curl v|_i estimated with the weights Z, for the Balsara switch
        curl_v: f64 = 0.0;
        /// neighbour count inside the particle's own support
        neighbours: u32 = 0;
        // the integrator's state
        /// acceleration dv/dt
        acceleration: Vector<D> = [0.0; D];
        /// dU/dt
        heating: f64 = 0.0;
        /// maximum signal velocity over neighbours (for the CFL condition)
        signal_velocity: f64 = 0.0;
        /// velocity after the first half kick, with individual steps (every
        /// cycle opens with that kick for every particle, so it means
        /// nothing between steps; a global step evaluates it from its
        /// restore point instead, and leaves this dormant)
        velocity_half: Vector<D> = [0.0; D], [scratch];
        /// thermal energy U after the first half kick (as `velocity_half`)
        thermal_energy_half: f64 = 0.0, [scratch];
        /// (div v)_i = -Σ_j V_j v_ij·∇_i W_ij with the volumes V from the force
        /// pass (notes [6], [18]): drives dV/dt, dZ/dt and the drift of V and h
        /// with individual steps; compare [`Self::balsara_div_v`]
        div_v_volume: f64 = 0.0, [was "velocity_divergence"];
        /// (∇·v)_i (`balsara_div_v`) when the viscosity switch last saw it, for
        /// its shock indicator -d(∇·v)/dt
        switch_div_v: f64 = 0.0;
        /// the time at which the viscosity switch last saw `switch_div_v`
        switch_time: f64 = 0.0;
        /// the gravitational potential φ at the particle (self-gravity plus the
        /// external potential, `crate::gravity`), from the last force pass
        potential: f64 = 0.0, [transient];
        /// the dissipative part of dU/dt: artificial viscosity and conduction
        dissipative_heating: f64 = 0.0, [was "viscous_heating"];
        /// a scheme's own evolved variable (Z for `pa` evolve, V for `volume`), kicked
        /// by the integrator like U without knowing what it is
        evolved: f64 = 0.0;
        /// the evolved variable after the first half kick (as `velocity_half`)
        evolved_half: f64 = 0.0, [scratch];
        /// d(evolved)/dt, set by the scheme after the force pass
        evolved_rate: f64 = 0.0;
        /// a scheme's own scratch within one volume pass (`pa`: its first
        /// pressure estimate); meaningless between passes
        scheme_scratch: f64 = 0.0, [scratch];
        // individual time steps (see `crate::timeline`)
        /// the step each particle may take next, from its CFL condition and the limiter (seconds)
        step_length: f64 = 0.0;
        /// start of the particle's current step on the integer timeline of the cycle
        /// (set for every particle when a cycle opens)
        step_begin: u64 = 0, [scratch];
        /// end of the particle's current step on the integer timeline of the cycle
        step_end: u64 = 0, [scratch];
    }
}

/// One ghost's origin: which owned particle it copies and the periodic shift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GhostOrigin<const D: usize> {
    /// the owned particle it copies
    pub source: usize,
    /// the periodic shift added to its position
    pub shift: Vector<D>,
}

impl<const D: usize> Particles<D> {
    /// Number of entries, owned and ghost.
    #[inline]
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// Whether there are no entries.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Builds owned particles from the initial conditions (`thermal_energy` is
    /// U = m u); every other field starts at its initial value (the
    /// half-step values are scratch: each step's opening kick sets them).
    pub fn from_state(
        position: Vec<Vector<D>>,
        velocity: Vec<Vector<D>>,
        mass: Vec<f64>,
        thermal_energy: Vec<f64>,
        h: Vec<f64>,
        id: Vec<u64>,
    ) -> Self {
        let mut p = Particles::with_len(position.len());
        p.position = position;
        p.velocity = velocity;
        p.mass = mass;
        p.thermal_energy = thermal_energy;
        p.h = h;
        p.id = id;
        p
    }

    /// Owned particles from a checkpoint's columns by name: every field that
    /// checkpoints hold ([`FieldInfo::checkpointed`]), each of `position`'s
    /// length; the transient fields start at their initial values. A missing
    /// column, one of the wrong length or type, or one that is not a
    /// checkpoint field is refused, naming it.
    pub fn from_columns(columns: Vec<(&str, Column<D>)>) -> Result<Self> {
        let len_of = |name: &str| {
            columns
                .iter()
                .find(|(c, _)| *c == name)
                .map(|(_, v)| v.len())
        };
        let n = len_of("position").ok_or_else(|| Error::invalid("checkpoint lacks 'position'"))?;
        for f in Self::FIELDS.iter().filter(|f| f.checkpointed) {
            match len_of(f.name) {
                None => {
                    return Err(Error::invalid(format!("checkpoint lacks '{}'", f.name)));
                }
                Some(len) if len != n => {
                    return Err(Error::invalid(format!(
                        "checkpoint array '{}' has {len} entries but 'position' has {n}",
                        f.name
                    )));
                }
                Some(_) => {}
            }
        }
        let mut p = Particles::with_len(n);
        for (name, column) in columns {
            let wanted = Self::FIELDS
                .iter()
                .find(|f| f.name == name && f.checkpointed);
            let Some(f) = wanted else {
                return Err(Error::invalid(format!(
                    "'{name}' is not a particle array of checkpoints"
                )));
            };
            if p.replace_field(name, column).is_err() {
                return Err(Error::invalid(format!(
                    "checkpoint array '{name}' does not hold {:?} values",
                    f.kind
                )));
            }
        }
        Ok(p)
    }

    /// Drops every ghost entry (capacity is kept, so re-adding does not allocate).
    pub fn truncate_ghosts(&mut self) {
        let n = self.n_owned;
        self.position.truncate(n);
        for_each_copied_field!(self, v => v.truncate(n));
    }

    /// Appends a ghost copy of each origin's owned particle, shifted by its
    /// shift, in the origins' order: the entries, then [`Self::refresh_ghosts`].
    /// Call with no ghosts present.
    pub fn push_ghosts(&mut self, origins: &[GhostOrigin<D>]) {
        debug_assert_eq!(self.len(), self.n_owned, "push_ghosts with ghosts present");
        let Some(first) = origins.first() else {
            return;
        };
        let (len, s) = (self.n_owned + origins.len(), first.source);
        self.reserve_entries(origins.len());
        self.position.resize(len, self.position[s]);
        for_each_copied_field!(self, v => v.resize(len, v[s]));
        self.refresh_ghosts(origins);
    }

    /// Copies every neighbour-visible field from its source into each ghost.
    pub fn refresh_ghosts(&mut self, origins: &[GhostOrigin<D>]) {
        let n = self.n_owned;
        // field after field: each is one pass over the origins
        let pos = &mut self.position;
        for (g, o) in origins.iter().enumerate() {
            let mut x = pos[o.source];
            for k in 0..D {
                x[k] += o.shift[k];
            }
            pos[n + g] = x;
        }
        for_each_copied_field!(self, v => {
            let (owned, ghosts) = v.split_at_mut(n);
            for (slot, o) in ghosts.iter_mut().zip(origins) {
                *slot = owned[o.source];
            }
        });
    }

    /// Reorders the owned particles by `order` (new index k holds old `order[k]`).
    /// Call with no ghosts present. Allocates one scratch copy per field; it is
    /// done at start-up and on the rare re-sorts, never inside a step.
    pub fn permute(&mut self, order: &[usize]) {
        fn apply<T: Copy>(v: &mut [T], order: &[usize]) {
            let tmp: Vec<T> = order.iter().map(|&i| v[i]).collect();
            v.copy_from_slice(&tmp);
        }
        debug_assert_eq!(self.len(), self.n_owned);
        apply(&mut self.position, order);
        for_each_copied_field!(self, v => apply(v, order));
        for_each_owned_field!(self, v => apply(v, order));
    }

    /// Appends entry i's position (shifted) and neighbour-visible fields to `out`.
    pub fn pack_visible(&mut self, i: usize, shift: &Vector<D>, out: &mut Vec<f64>) {
        let mut x = self.position[i];
        for k in 0..D {
            x[k] += shift[k];
        }
        x.put(out);
        for_each_copied_field!(self, v => v[i].put(out));
    }

    /// Writes a packed ghost into entry `d`; returns the words read.
    pub fn unpack_visible(&mut self, d: usize, w: &[f64]) -> usize {
        let mut at = 0;
        self.position[d] = Words::take(w, &mut at);
        for_each_copied_field!(self, v => v[d] = Words::take(w, &mut at));
        at
    }

    /// Appends a ghost entry from packed words; returns the words read.
    pub fn push_visible(&mut self, w: &[f64]) -> usize {
        let mut at = 0;
        self.position.push(Words::take(w, &mut at));
        for_each_copied_field!(self, v => v.push(Words::take(w, &mut at)));
        at
    }

    /// Appends owned particle i, every field, to `out` (for migration).
    pub fn pack_owned(&mut self, i: usize, out: &mut Vec<f64>) {
        self.pack_visible(i, &[0.0; D], out);
        for_each_owned_field!(self, v => v[i].put(out));
    }

    /// Appends an owned particle from packed words (no ghosts may be present);
    /// returns the words read.
    pub fn push_owned(&mut self, w: &[f64]) -> usize {
        debug_assert_eq!(self.len(), self.n_owned);
        let mut at = self.push_visible(w);
        for_each_owned_field!(self, v => v.push(Words::take(w, &mut at)));
        self.n_owned += 1;
        at
    }

    /// Keeps the owned particles with `keep[i]` (no ghosts may be present).
    pub fn retain_owned(&mut self, keep: &[bool]) {
        fn apply<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            v.retain(|_| {
                k += 1;
                keep[k - 1]
            });
        }
        debug_assert_eq!(self.len(), self.n_owned);
        apply(&mut self.position, keep);
        for_each_copied_field!(self, v => apply(v, keep));
        for_each_owned_field!(self, v => apply(v, keep));
        self.n_owned = self.position.len();
    }
}

/// A field value as f64 words in a message (integers bit for bit).
pub trait Words: Sized {
    /// how many words a value takes
    const WORDS: usize;
    /// Appends the value's words to `out`.
    fn put(&self, out: &mut Vec<f64>);
    /// Reads a value from `w` at `at`, advancing `at` past it.
    fn take(w: &[f64], at: &mut usize) -> Self;
}

impl Words for f64 {
    const WORDS: usize = 1;
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1]
    }
}

impl Words for u64 {
    const WORDS: usize = 1;
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from_bits(*self));
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1].to_bits()
    }
}

impl Words for u32 {
    const WORDS: usize = 1;
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.push(f64::from_bits(*self as u64));
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        *at += 1;
        w[*at - 1].to_bits() as u32
    }
}

impl<const D: usize> Words for [f64; D] {
    const WORDS: usize = D;
    #[inline]
    fn put(&self, out: &mut Vec<f64>) {
        out.extend_from_slice(self);
    }
    #[inline]
    fn take(w: &[f64], at: &mut usize) -> Self {
        let mut x = [0.0; D];
        x.copy_from_slice(&w[*at..*at + D]);
        *at += D;
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint's columns of `p`'s owned particles.
    fn columns(p: &Particles<2>) -> Vec<(&'static str, Column<2>)> {
        Particles::<2>::FIELDS
            .iter()
            .filter(|f| f.checkpointed)
            .map(|f| (f.name, p.field(f.name).unwrap().to_column(p.n_owned)))
            .collect()
    }

    /// Three owned particles with distinct values in the fields from_state sets.
    fn three_particles() -> Particles<2> {
        Particles::<2>::from_state(
            vec![[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]],
            vec![[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]],
            vec![1.0, 2.0, 3.0],
            vec![4.0, 5.0, 6.0],
            vec![0.1, 0.2, 0.3],
            vec![7, 8, 9],
        )
    }

    #[test]
    fn the_field_table_names_every_field_once_with_its_type() {
        let fields = Particles::<2>::FIELDS;
        let p = Particles::<2>::with_len(3);
        for (k, f) in fields.iter().enumerate() {
            assert!(fields[..k].iter().all(|g| g.name != f.name), "{}", f.name);
            let kind = match p.field(f.name).unwrap() {
                FieldRef::Scalar(_) => FieldType::Scalar,
                FieldRef::Vector(_) => FieldType::Vector,
                FieldRef::Id(_) => FieldType::Id,
                FieldRef::Count(_) => FieldType::Count,
            };
            assert_eq!(kind, f.kind, "{}", f.name);
        }
        assert_eq!(fields[0].name, "position");
        assert_eq!(fields.iter().filter(|f| f.checkpointed).count(), 28);
        let copied = fields.iter().filter(|f| f.scope == FieldScope::Copied);
        assert_eq!(copied.count(), 15);
    }

    #[test]
    fn a_checkpoint_restores_every_field_and_refuses_a_wrong_length_naming_it() {
        let mut p = three_particles();
        p.neighbours = vec![10, 11, 12];
        p.step_end = vec![1, 2, 3];
        let q = Particles::from_columns(columns(&p)).unwrap();
        assert_eq!(columns(&q), columns(&p));
        // transient fields start afresh
        assert_eq!(q.step_end, vec![0; 3]);
        for k in 0..columns(&p).len() {
            let mut c = columns(&p);
            let name = c[k].0;
            c[k].1 = p.field(name).unwrap().to_column(2);
            let e = Particles::from_columns(c).unwrap_err();
            assert!(
                e.message.contains(&format!("'{name}'"))
                    && e.message.contains('2')
                    && e.message.contains('3'),
                "{name}: {}",
                e.message
            );
        }
        let mut c = columns(&p);
        c.retain(|(name, _)| *name != "curl_v");
        let e = Particles::from_columns(c).unwrap_err();
        assert!(e.message.contains("lacks 'curl_v'"), "{}", e.message);
        let mut c = columns(&p);
        c[3].1 = Column::Id(vec![0; 3]);
        assert!(Particles::from_columns(c).is_err());
    }

    #[test]
    fn a_dormant_field_holds_nothing_reads_as_its_initial_value_and_travels_with_no_one() {
        let mut p = three_particles();
        p.potential = vec![-1.0, -2.0, -3.0];
        p.heating = vec![1.5, 2.5, 3.5];
        p.set_dormant(Dormant {
            potential: true,
            ..Dormant::default()
        });
        assert!(p.potential.is_empty() && p.potential.capacity() == 0);
        assert_eq!(p.column("potential"), Some(Column::Scalar(vec![0.0; 3])));
        // permutation, migration and the restore point pass it by
        p.permute(&[2, 0, 1]);
        assert_eq!(p.heating, vec![3.5, 1.5, 2.5]);
        let mut words = Vec::new();
        p.pack_owned(0, &mut words);
        let mut q = Particles::<2>::with_len(0);
        q.set_dormant(p.dormant);
        assert_eq!(q.push_owned(&words), words.len());
        assert_eq!(
            (q.n_owned, q.heating.clone(), q.id.clone()),
            (1, vec![3.5], vec![9])
        );
        assert!(q.potential.is_empty());
        let mut saved = Particles::default();
        p.save_into(&mut saved);
        p.heating[1] = 0.0;
        p.restore_from(&saved);
        assert_eq!(p.heating, vec![3.5, 1.5, 2.5]);
        p.retain_owned(&[true, false, true]);
        assert_eq!((p.n_owned, p.heating.clone()), (2, vec![3.5, 2.5]));
        // woken, it starts at its initial value, as it read while dormant
        p.set_dormant(Dormant::default());
        assert_eq!(p.potential, vec![0.0; 2]);
    }
}
