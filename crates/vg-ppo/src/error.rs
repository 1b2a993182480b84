//! The crate's error type.

use std::path::PathBuf;

/// An error from the environment behind a [`VecEnv`](crate::VecEnv), boxed so that the trait
/// does not fix the implementor's error type.
pub type EnvError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything that can go wrong in vg-ppo.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PpoError {
    /// A [`PpoConfig`](crate::PpoConfig) field is out of range.
    #[error("invalid PPO config: `{field}` {reason}")]
    Config {
        /// The field, as spelled in TOML (kebab-case).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A buffer handed to vg-ppo, or filled by the environment, has the wrong length.
    #[error("{what}: expected length {expected}, found {found}")]
    Shape {
        /// Which buffer.
        what: &'static str,
        /// The length vg-ppo needs.
        expected: usize,
        /// The length it got.
        found: usize,
    },
    /// A checkpoint was written for other observation or action sizes than asked for.
    #[error("checkpoint {path} has {what} {found}, but {expected} was expected")]
    DimMismatch {
        /// The checkpoint file.
        path: PathBuf,
        /// `obs_dim` or `action_dim`.
        what: &'static str,
        /// The size the caller (its environment) has.
        expected: usize,
        /// The size stored in the checkpoint.
        found: usize,
    },
    /// Reading or writing a file failed.
    #[error("I/O error on {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint is not valid JSON of the expected layout (for example, truncated).
    #[error("cannot parse checkpoint {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// A checkpoint parses but its content is inconsistent (missing tensor, wrong shape, ...).
    #[error("corrupt checkpoint {path}: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is inconsistent.
        reason: String,
    },
    /// The environment's `reset` or `step` failed.
    #[error("the environment failed")]
    Env {
        /// The environment's error.
        #[source]
        source: EnvError,
    },
    /// [`Ppo::update`](crate::Ppo::update) was called without a fresh rollout.
    #[error("update() needs a rollout: call collect() first")]
    NoRollout,
    /// An extra update thread (`update-threads`) stopped before answering.
    #[error("an update thread stopped before answering (it panicked)")]
    UpdateThread,
    /// libtorch reported an error.
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}
