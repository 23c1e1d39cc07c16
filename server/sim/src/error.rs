//! Errors at the crate's boundaries: one enum each for specs, WIF files and
//! solver commands, so a caller can answer a client with exactly what was wrong.

use thiserror::Error;

/// A fabric spec, material or draft that cannot be simulated.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid {field}: {message}")]
pub struct SpecError {
    /// Dotted path of the offending field, e.g. `material.weft.tear_strain`.
    pub field: String,
    pub message: String,
}

impl SpecError {
    pub fn field(field: impl Into<String>, message: impl Into<String>) -> SpecError {
        SpecError {
            field: field.into(),
            message: message.into(),
        }
    }
}

pub type SpecResult<T> = std::result::Result<T, SpecError>;

/// A malformed Weaving Information File.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WifError {
    #[error("WIF [{section}]: {message}")]
    Unreadable { section: String, message: String },
    #[error("WIF [{section}] {key}: {message}")]
    Bad {
        section: String,
        key: String,
        message: String,
    },
    #[error(transparent)]
    Draft(#[from] SpecError),
}

impl WifError {
    pub(crate) fn unreadable(section: &str, message: impl Into<String>) -> WifError {
        WifError::Unreadable {
            section: section.to_owned(),
            message: message.into(),
        }
    }

    pub(crate) fn bad(section: &str, key: &str, message: impl Into<String>) -> WifError {
        WifError::Bad {
            section: section.to_owned(),
            key: key.to_owned(),
            message: message.into(),
        }
    }
}

pub type WifResult<T> = std::result::Result<T, WifError>;

/// A command a solver refused. Nothing was changed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CommandError {
    #[error("weave point ({s},{t}) is outside the {m}×{n} fabric")]
    PointOutOfRange { s: i64, t: i64, m: usize, n: usize },
    #[error("link {link} is outside the fabric")]
    LinkOutOfRange { link: String },
    /// A weave point (or a link to one) outside a panel's outline; `field`:
    /// the command's field that named it.
    #[error("{what} lies outside the panel's outline: it does not exist")]
    Absent { what: String, field: &'static str },
    #[error("{field} is not finite")]
    NotFinite { field: &'static str },
    #[error("{field} is out of range: {message}")]
    OutOfRange {
        field: &'static str,
        message: String,
    },
    #[error("no pin with id {0}")]
    UnknownPin(u32),
    #[error("a cut needs at least two points")]
    CutTooShort,
    #[error(
        "the cut would cost over {max_work} crossing tests (a stroke folded on itself?); nothing was torn"
    )]
    CutTooCostly { max_work: u64 },
    #[error("state does not fit this fabric: {0}")]
    StateMismatch(String),
    /// What this backend does not do (yet).
    #[error("{0}")]
    Unsupported(String),
    #[error(transparent)]
    Spec(#[from] SpecError),
}

pub type CommandResult<T> = std::result::Result<T, CommandError>;
