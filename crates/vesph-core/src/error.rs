//! The engine's error type: every failure names what is wrong.

use std::fmt;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ErrorKind {
    /// the initial conditions or settings are unusable
    InvalidInput,
    /// an iterative solver did not reach its tolerance
    SolverFailed,
    /// a particle's state became non-finite or non-positive during the run
    NonPhysical,
    /// an earlier step failed part-way, so the simulation refuses to go on
    Unusable,
    /// internal: a support radius outgrew the ghost layer, which must be rebuilt
    /// to cover at least `wanted` (the largest support any particle asked for)
    GhostsTooNarrow { wanted: f64 },
    /// internal: a scheme's cells reach past the other ranks' copies
    /// ([`crate::scheme::Scheme::ghost_depth`]); the ghost layer must be rebuilt deeper
    GhostsTooShallow,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Error {
    pub kind: ErrorKind,
    pub message: String,
}

impl Error {
    pub fn invalid(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::InvalidInput,
            message: message.into(),
        }
    }
    pub fn solver(message: impl Into<String>) -> Self {
        Error {
            kind: ErrorKind::SolverFailed,
            message: message.into(),
        }
    }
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

pub type Result<T> = std::result::Result<T, Error>;
