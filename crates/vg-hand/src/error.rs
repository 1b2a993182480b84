//! The crate's error type.

use std::path::PathBuf;

/// Errors from reading, validating or building a hand.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HandError {
    /// A spec file could not be read.
    #[error("{}: {reason}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (in the message, so not also a `source` that chains print
        /// again).
        reason: std::io::Error,
    },
    /// A spec is not valid TOML, or has an unknown or mistyped field.
    #[error("{}: {message}", path.as_deref().map_or("<string>".into(), |p| p.display().to_string()))]
    Parse {
        /// The file, when the spec came from one.
        path: Option<PathBuf>,
        /// What is wrong, as reported by the TOML parser (it names the field).
        message: String,
    },
    /// A spec field has a value outside its valid range.
    #[error("invalid hand spec: `{field}`: {reason}")]
    InvalidSpec {
        /// The field's path in the spec, as written in TOML: `index.lengths[1]`.
        field: String,
        /// Why the value is rejected, with the value.
        reason: String,
    },
    /// A morphology name that is not one of [`crate::Morphology::NAMES`].
    #[error("unknown morphology `{name}`; valid names: {}", crate::Morphology::NAMES.join(", "))]
    UnknownMorphology {
        /// The name that was given.
        name: String,
    },
    /// Rapier refused a body or joint while building the hand (a topology error).
    #[error("building the hand in rapier failed: {0}")]
    Build(String),
    /// A simulation left the finite states, or did not move where it had to.
    #[error("the simulation blew up: {0}")]
    Unstable(String),
}

impl HandError {
    /// An [`HandError::InvalidSpec`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        HandError::InvalidSpec {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
