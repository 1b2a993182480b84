//! PPO (Schulman et al. 2017) on libtorch through `tch`, the learner of vgrasp: it trains a
//! Gaussian actor-critic against any batch of environments that implements the small
//! [`VecEnv`] trait declared here, so it never sees the physics. It follows cleanrl's
//! `ppo_continuous_action.py` (clipped surrogate, GAE(λ), clipped value loss, entropy bonus,
//! Adam with gradient-norm clipping, minibatch epochs, optional target-KL stop, running
//! observation normalisation and reward scaling) with two deliberate differences: a truncated
//! episode is bootstrapped with the value of its final observation, and transitions with
//! non-finite observations or rewards are masked out of the update and counted. The network is
//! configurable to the paper's (§5.2, Fig. 6: sigmoid hidden units).
//!
//! ```
//! use vg_ppo::{EnvDims, EpisodeTracker, Ppo, PpoConfig, StepBatch, VecEnv};
//!
//! /// A one-step bandit: reward is `-(a - 0.5)²`, every episode lasts one step.
//! struct Bandit(EpisodeTracker);
//!
//! impl VecEnv for Bandit {
//!     fn num_envs(&self) -> usize { 4 }
//!     fn obs_dim(&self) -> usize { 1 }
//!     fn action_dim(&self) -> usize { 1 }
//!     fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), vg_ppo::EnvError> {
//!         obs.fill(1.0);
//!         Ok(())
//!     }
//!     fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), vg_ppo::EnvError> {
//!         for (i, a) in actions.iter().enumerate() {
//!             out.rewards[i] = -(a - 0.5) * (a - 0.5);
//!             out.terminated[i] = true;
//!             out.truncated[i] = false;
//!             out.final_obs[i] = 1.0;
//!             out.obs[i] = 1.0;
//!         }
//!         self.0.record(out);
//!         Ok(())
//!     }
//! }
//!
//! let mut env = Bandit(EpisodeTracker::new(4));
//! let cfg = PpoConfig { num_steps: 16, num_minibatches: 2, total_timesteps: 640, ..PpoConfig::default() };
//! let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 7)?;
//! while !ppo.is_finished() {
//!     let metrics = ppo.iterate(&mut env)?;
//!     assert!(metrics.get("losses/value_loss").is_some_and(f64::is_finite));
//! }
//! let path = std::env::temp_dir().join(format!("vg-ppo-doc-{}.json", std::process::id()));
//! ppo.save(&path)?;
//! let policy = vg_ppo::Policy::load_for(&path, 1, 1)?;
//! assert_eq!(policy.act_deterministic(&[1.0])?, ppo.act_deterministic(&[1.0])?);
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod adam;
mod config;
mod env;
mod error;
pub mod gae;
pub mod loss;
pub mod metrics;
pub mod normalize;
mod policy;
mod ppo;

pub use config::{Activation, PpoConfig, PpoDerived};
pub use env::{EnvDims, EpisodeInfo, EpisodeTracker, StepBatch, VecEnv};
pub use error::{EnvError, PpoError};
pub use metrics::Metrics;
pub use policy::{Policy, Progress};
pub use ppo::Ppo;
