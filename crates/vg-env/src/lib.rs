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

pub use check::{check_env, check_pool};
pub use env::{
    ACT_DIM, ACT_DIM_MAX, ActionMode, EnvConfig, EpisodeInfo, GraspEnv, HOLD_MAX_DISPLACEMENT,
    HOLD_MAX_SPEED, HOLD_SECONDS, HoldGrip, HoldResult, OBS_DIM, OBS_DIM_MAX, OBS_DIM_OBJECT,
    OBS_DIM_TIPS, OBS_DIM_WRIST, ObservationSet, SizeVariant, Step, StepInfo, WRIST_DIM,
    WristConfig, WristMode,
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
    #[error("action {} ({}) is NaN", joint, env::action_name(*joint))]
    NanAction {
        /// The action's index: a joint ([`vg_filter::JOINT_NAMES`]), then the wrist's axes.
        joint: usize,
    },
    /// An action value in a batch was NaN.
    #[error("action {} ({}) of env {env} is NaN", joint, env::action_name(*joint))]
    NanActionIn {
        /// The environment.
        env: usize,
        /// The action's index, as in [`EnvError::NanAction`].
        joint: usize,
    },
    /// An action had the wrong number of values.
    #[error("action: expected {expected} values, got {found}")]
    ActionLength {
        /// [`EnvConfig::act_dim`].
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// The environment broke its contract ([`check_env`]).
    #[error("check_env: {0}")]
    Check(String),
    /// `step` was called before `reset` or after the episode ended.
    #[error("the episode has ended (or not started): call reset first")]
    NeedsReset,
}
