//! The engine's error type: every failure names what is wrong.

use std::fmt;

/// What kind of failure an [`Error`] is (the Python binding raises the
/// matching `vesph.errors` exception).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ErrorKind {
    /// the initial conditions or settings are unusable
    InvalidInput,
    /// an iterative solver did not reach its tolerance
    SolverFailed,
    /// a particle's state became non-finite or non-positive during the run
    NonPhysical,
    /// internal: a support radius outgrew the ghost layer, which must be rebuilt
    /// to cover at least `wanted`
    GhostsTooNarrow {
        /// the largest support radius any particle asked for
        wanted: f64,
    },
    /// internal: a scheme's cells reach past the other ranks' copies
    /// ([`crate::scheme::Scheme::ghost_depth`]); the ghost layer must be rebuilt deeper
    GhostsTooShallow,
}

/// An engine failure: its kind and a message that says what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct Error {
    /// what kind of failure
    pub kind: ErrorKind,
    /// what is wrong, for a person to read (with any [`Error::context`] prefixes)
    pub message: String,
}

impl Error {
    /// Unusable initial conditions or settings ([`ErrorKind::InvalidInput`]).
    pub fn invalid(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::InvalidInput,
            message: message.into(),
        }
    }
    /// An iterative solver that missed its tolerance ([`ErrorKind::SolverFailed`]).
    pub fn solver(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::SolverFailed,
            message: message.into(),
        }
    }
    /// A state gone non-finite or non-positive during the run ([`ErrorKind::NonPhysical`]).
    pub fn nonphysical(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::NonPhysical,
            message: message.into(),
        }
    }
    /// The internal request to rebuild the ghost layer wider than `wanted`.
    pub fn ghosts_too_narrow(wanted: f64) -> Self {
        Error {
            kind: ErrorKind::GhostsTooNarrow { wanted },
            message: format!("a support radius of {wanted:e} outgrew the ghost layer"),
        }
    }
    /// The internal request to rebuild the ghost layer deeper
    /// ([`ErrorKind::GhostsTooShallow`]); the depth it needs is the scheme's
    /// [`crate::scheme::Scheme::ghost_depth`], so it carries none.
    pub fn ghosts_too_shallow() -> Self {
        Error {
            kind: ErrorKind::GhostsTooShallow,
            message: "a scheme's cells reach past the other ranks' copies".into(),
        }
    }
    /// The support radius a [`ErrorKind::GhostsTooNarrow`] error asks the ghosts to cover.
    pub fn wanted_reach(&self) -> Option<f64> {
        match self.kind {
            ErrorKind::GhostsTooNarrow { wanted } => Some(wanted),
            _ => None,
        }
    }
    /// Prefixes the message with where it happened.
    pub fn context(mut self, what: impl fmt::Display) -> Self {
        self.message = format!("{what}: {}", self.message);
        self
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Error {}

/// The engine's result: `T` or an [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
