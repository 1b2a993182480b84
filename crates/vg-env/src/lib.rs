//! The grasp environment of vgrasp: objects, observation, reward (Eq. 4-17), episode metrics
//! (Eq. 18-19) and the parallel environment pool.
//!
//! The reward and the metrics are plain functions of what a step measured, so they are tested
//! without physics:
//!
//! ```
//! use vg_env::reward::{RewardConfig, RewardInputs};
//! let r = RewardConfig::default().reward(&RewardInputs {
//!     phase: 0.8,
//!     rot_error_sum: 0.1,
//!     vel_error_sum: 2.0,
//!     tip_error_sum: 0.02,
//!     tip_surface_dist: [0.0, 0.01, 0.0, 0.0, 0.0],
//!     tip_contact: [true, false, true, true, true],
//!     centroid_dist: 0.004,
//! });
//! assert!(r.total > 0.0 && r.contact < 0.0);
//! let sim = vg_env::metrics::sim_lcss(&[[0.0; 20]; 3], &[[0.05; 20]; 3], 0.5);
//! assert_eq!(sim, 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod metrics;
pub mod reward;

/// Errors of the environment.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// A configuration value is invalid; the message names the field.
    #[error("{0}")]
    Config(String),
}
