//! Training and evaluating the grasp controller, as a library.
//!
//! - [`Trainer`] runs PPO (vg-ppo) over the env pool (vg-env) with the run settings
//!   [`RunConfig`]: a [`StopToken`] stops it, a [`MetricsSink`] hears every iteration, it saves
//!   checkpoints and resumes from them, and checks the target case as it goes.
//! - [`evaluate`] plays episodes of one object, size and hand with a [`Driver`] (a policy, any
//!   controller function, or the reference's feedforward alone) and summarises them as the
//!   paper's metrics in an [`EvalSummary`], to which [`EvalSummary::with_baseline`] adds the
//!   no-learning baseline.
//! - [`load_policy`] loads a run folder, a policy file or the bundled policy with the settings
//!   and the reference it was trained on ([`mod@reference`]).
//! - [`runs::RunFolder`] trains into a run folder (settings, reference copy, checkpoints,
//!   metrics.csv, curves.png, policy.json) and resumes one; [`experiment::paper`] runs the
//!   paper's experiments from a [`experiment::PaperSettings`] value (the default `runs`
//!   feature).
//!
//! Without the default `ppo` feature the crate needs no libtorch: it plays and evaluates
//! episodes with controller functions ([`Driver::Controller`]).
//!
//! ```no_run,standalone_crate
//! # fn main() -> anyhow::Result<()> {
//! use vg_train::{EvalCase, Reference, RunConfig, StopToken, Trainer, bundled, hand_spec};
//!
//! let mut cfg: RunConfig = bundled::config()?;
//! cfg.agents = 8;
//! cfg.ppo.total_timesteps = 8 * 90 * 3;
//! let hand = hand_spec(&cfg.hand)?;
//! let mut trainer = Trainer::new(cfg, &hand, Reference::bundled()?)?;
//! trainer.run(&mut (), &StopToken::new())?;
//!
//! let cfg = trainer.config();
//! let case = EvalCase {
//!     env: &cfg.env,
//!     hand: &cfg.hand,
//!     reference: &trainer.reference().motion,
//!     sizes: &trainer.reference().sizes,
//!     kind: vg_env::ObjectKind::Sphere,
//!     lambda: 0.75,
//!     jitter: 0.005,
//!     episodes: 10,
//!     seed: 1000,
//! };
//! let driver = vg_train::Driver::Policy { policy: trainer.policy() };
//! let (summary, _) = vg_train::evaluate(&case, &driver, "mine", false)?;
//! println!("Sim {:.1}%, grasp rate {:.0}%", 100.0 * summary.sim, 100.0 * summary.grasp_rate);
//! # Ok(())
//! # }
//! ```

pub mod adapt;
pub mod bundled;
pub mod episode;
pub mod eval;
pub mod reference;
pub mod util;

#[cfg(feature = "ppo")]
pub mod adapter;
#[cfg(feature = "ppo")]
pub mod config;
#[cfg(feature = "runs")]
pub mod experiment;
#[cfg(feature = "ppo")]
pub mod policy;
#[cfg(feature = "runs")]
pub mod runs;
#[cfg(feature = "ppo")]
pub mod trainer;

pub use episode::{ControllerFn, Driver, EpisodeRun, run_episode};
pub use eval::{
    BASELINE_LABEL, Difference, EvalCase, EvalEpisode, EvalSummary, MeshOptions, baseline_env,
    eta_cell, evaluate, hand_spec, object_kind,
};
pub use reference::{ChosenReference, PolicyMeta, Reference};

#[cfg(feature = "ppo")]
pub use adapter::PoolEnv;
#[cfg(feature = "ppo")]
pub use config::{RunConfig, TargetConfig, Validation};
#[cfg(feature = "ppo")]
pub use policy::{LoadedPolicy, load_policy};
#[cfg(feature = "ppo")]
pub use trainer::{MetricsSink, Progress, StopToken, TargetCheck, TrainReport, Trainer};
