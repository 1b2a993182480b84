//! Running one evaluation episode and keeping what it looked like: the shared core of `eval`,
//! `render`, `export`, `--record` and `demo`.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use vg_env::{ACT_DIM, EpisodeInfo, GraspEnv, HoldResult, SceneState, StepInfo};
use vg_ppo::Policy;

use crate::fsutil::read_toml;
use crate::learn::{RunConfig, asset};
use crate::provenance::{ChosenReference, PolicyMeta};

/// The bundled default policy (trained on spheres; see assets/README.md).
pub const DEFAULT_POLICY: &str = "assets/policy/sphere.json";

/// What drives the hand through an episode.
pub enum Driver<'a> {
    /// A trained policy, deterministic (its mean action), its outputs in [-1, 1] scaled as in
    /// training ([`vg_env::EnvConfig::scale_action`]).
    Policy {
        /// The policy.
        policy: &'a Policy,
    },
    /// A proportional controller on the reference angles (`gain` × error, rad/s): the reference
    /// motion played through the physics, no learning involved.
    Track {
        /// Proportional gain, 1/s.
        gain: f64,
    },
    /// All-zero actions: in the `residual` action mode, the reference feedforward alone.
    Zero,
}

/// One finished episode.
pub struct EpisodeRun {
    /// The episode's summary.
    pub info: EpisodeInfo,
    /// The hold test after it.
    pub hold: HoldResult,
    /// The scene after reset and after every step (`len() == steps.len() + 1`); empty unless
    /// asked for.
    pub frames: Vec<SceneState>,
    /// What every step measured (reward terms, contacts); empty unless frames were asked for.
    pub steps: Vec<StepInfo>,
}

/// A policy with the run settings it was trained with.
pub struct LoadedPolicy {
    /// The policy.
    pub policy: Policy,
    /// Its run's settings (for a bare policy file: its sidecar, or the environment and hand it
    /// records, or the bundled defaults).
    pub config: RunConfig,
    /// Where it came from.
    pub path: PathBuf,
    /// What the policy file records of its training (reference digest, hand, env settings).
    pub meta: Option<PolicyMeta>,
    /// The run folder, for `--run`.
    pub run: Option<PathBuf>,
}

impl LoadedPolicy {
    /// The reference to play this policy on: `given` (refused when it is not the policy's own
    /// unless `allow_other`), else the policy's own ([`crate::provenance::choose_reference`]).
    pub fn reference(&self, given: Option<&Path>, allow_other: bool) -> Result<ChosenReference> {
        let copy = match &self.run {
            Some(r) => Some(r.join(crate::provenance::REFERENCE_FILE)),
            // a policy file inside a run folder: the copy beside it, when it is the policy's own
            None => self
                .path
                .parent()
                .map(|d| d.join(crate::provenance::REFERENCE_FILE))
                .filter(|c| {
                    c.is_file()
                        && self.meta.as_ref().is_some_and(|m| {
                            crate::fsutil::sha256_file(c).is_ok_and(|d| d == m.reference_sha256)
                        })
                }),
        };
        crate::provenance::choose_reference(
            &self.path,
            self.meta.as_ref(),
            copy.as_deref(),
            given,
            allow_other,
        )
    }

    /// The policy as a [`Driver`].
    pub fn driver(&self) -> Driver<'_> {
        Driver::Policy {
            policy: &self.policy,
        }
    }
}

/// Loads `--run DIR` (its policy.json and config.toml), `--policy FILE` (with the
/// `NAME.config.toml` beside `NAME.json` when there is one, else the bundled default training
/// settings), or the bundled policy.
pub fn load_policy(run: Option<&Path>, policy: Option<&Path>) -> Result<LoadedPolicy> {
    let (path, config) = match (run, policy) {
        (Some(run), _) => {
            let cfg = run.join("config.toml");
            if !cfg.is_file() {
                bail!(
                    "{}: no such run settings file (is {} a run folder?)",
                    cfg.display(),
                    run.display()
                );
            }
            (run.join("policy.json"), Some(read_toml::<RunConfig>(&cfg)?))
        }
        (None, p) => {
            let path = p.map_or_else(|| asset(DEFAULT_POLICY), Path::to_path_buf);
            let side = path.with_extension("config.toml");
            let cfg = if side.is_file() {
                Some(read_toml::<RunConfig>(&side)?)
            } else {
                None
            };
            (path, cfg)
        }
    };
    if !path.is_file() {
        bail!("{}: no such policy file", path.display());
    }
    let policy = Policy::load(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let meta = PolicyMeta::of(&policy, &path)?;
    let config = match (config, &meta) {
        (Some(c), _) => c,
        (None, Some(m)) => RunConfig {
            hand: m.hand.clone(),
            env: m.env.clone(),
            ..read_toml::<RunConfig>(&asset(crate::learn::DEFAULT_CONFIG))?
        },
        (None, None) => {
            let default = asset(crate::learn::DEFAULT_CONFIG);
            log::warn!(
                "{}: no {} beside it and no settings inside; using the environment settings of {}",
                path.display(),
                path.with_extension("config.toml").display(),
                default.display()
            );
            read_toml::<RunConfig>(&default)?
        }
    };
    for (what, expected, found) in [
        ("obs_dim", config.env.obs_dim(), policy.obs_dim()),
        ("action_dim", config.env.act_dim(), policy.action_dim()),
    ] {
        if expected != found {
            let e = vg_ppo::PpoError::DimMismatch {
                path: path.clone(),
                what,
                expected,
                found,
            };
            bail!("{}: {e}", path.display());
        }
    }
    Ok(LoadedPolicy {
        policy,
        config,
        path,
        meta,
        run: run.map(Path::to_path_buf),
    })
}

/// Runs one episode from `reset(Some(seed))` to its end, then the hold test
/// ([`vg_env::HOLD_SECONDS`]). With `record`,
/// keeps the scene at every step.
pub fn run_episode(
    env: &mut GraspEnv,
    driver: &Driver<'_>,
    seed: u64,
    record: bool,
) -> Result<EpisodeRun> {
    let mut obs = env.reset(Some(seed)).to_vec();
    let mut frames = Vec::new();
    let mut steps = Vec::new();
    if record {
        frames.push(env.scene_state().expect("a scene after reset"));
    }
    // the wrist (when learned) keeps still under the non-learning drivers
    let mut act = vec![0.0; env.act_dim()];
    let info = loop {
        match driver {
            Driver::Policy { policy } => {
                let a = policy
                    .act_deterministic(&obs)
                    .map_err(|e| anyhow::anyhow!("policy: {e}"))?;
                env.config().scale_action(&a, &mut act);
            }
            Driver::Track { gain } => {
                let (sim, reference) = env.joint_angles().expect("a scene after reset");
                for j in 0..ACT_DIM {
                    act[j] = gain * (reference[j] - sim[j]);
                }
            }
            Driver::Zero => {}
        }
        let s = env.step(&act)?;
        obs.copy_from_slice(s.obs);
        let (done, info) = (s.terminated || s.truncated, *s.info);
        if record {
            steps.push(info);
            frames.push(env.scene_state().expect("a scene"));
        }
        if done {
            break info.episode.expect("a finished episode has its summary");
        }
    };
    let hold = env.hold_test(vg_env::HOLD_SECONDS)?;
    Ok(EpisodeRun {
        info,
        hold,
        frames,
        steps,
    })
}
