//! The grasp environment of vgrasp: objects, observation, reward (Eq. 4-17), episode metrics
//! (Eq. 18-19) and the parallel environment pool.
//!
//! * [`GraspEnv`]: one hand (from `vg-hand`), one object, one reference motion, with Gymnasium
//!   semantics (`reset(seed)`, `step(action)` with `terminated` and `truncated` apart).
//! * [`EnvPool`]: `N` of them stepped in parallel with rayon over flat buffers.
//! * [`reward`] and [`metrics`]: plain functions of what a step measured.
//!
//! ```
//! use vg_env::{EnvConfig, GraspEnv, OBS_DIM};
//! use vg_filter::synth::{keyframed, GraspKind};
//! let reference = keyframed(GraspKind::Sphere, 30.0, 1.0);
//! let mut env = GraspEnv::new(EnvConfig::default(), vg_hand::HandSpec::default(), &reference)?;
//! let obs = env.reset(Some(7));
//! assert_eq!(obs.len(), OBS_DIM);
//! loop {
//!     let step = env.step(&[0.5; 20])?; // close every joint at 0.5 rad/s
//!     assert!(step.reward.is_finite());
//!     if step.terminated || step.truncated {
//!         let ep = step.info.episode.expect("the last step carries the episode summary");
//!         assert!(ep.sim >= 0.0 && ep.sim <= 1.0);
//!         break;
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod check;
pub mod env;
pub mod metrics;
pub mod objects;
pub mod pool;
pub mod reward;
pub mod scene;

pub use check::check_env;
pub use env::{
    ACT_DIM, ActionMode, EnvConfig, EpisodeInfo, GraspEnv, HOLD_MAX_DISPLACEMENT, HOLD_MAX_SPEED,
    HOLD_SECONDS, HoldGrip, HoldResult, OBS_DIM, OBS_DIM_OBJECT, Step, StepInfo,
};
pub use objects::{ObjectConfig, ObjectKind, PalmAxis};
pub use pool::{AutoresetMode, EnvPool};
pub use reward::{RewardConfig, RewardMode, RewardTerms};
pub use scene::SceneState;

/// Errors of the environment.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// A configuration value is invalid; the message names the field.
    #[error("{0}")]
    Config(String),
    /// An action value was NaN.
    #[error("action for joint {} ({}) is NaN", joint, vg_filter::JOINT_NAMES[*joint])]
    NanAction {
        /// The joint.
        joint: usize,
    },
    /// An action value in a batch was NaN.
    #[error("action of env {env} for joint {} ({}) is NaN", joint, vg_filter::JOINT_NAMES[*joint])]
    NanActionIn {
        /// The environment.
        env: usize,
        /// The joint.
        joint: usize,
    },
    /// The environment broke its contract ([`check_env`]).
    #[error("check_env: {0}")]
    Check(String),
    /// `step` was called before `reset` or after the episode ended.
    #[error("the episode has ended (or not started): call reset first")]
    NeedsReset,
}
