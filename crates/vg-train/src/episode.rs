//! Playing one episode and keeping what it looked like: the shared core of evaluation,
//! rendering, recording and export.

use anyhow::Result;
use vg_env::{ACT_DIM, EpisodeInfo, GraspEnv, HoldResult, SceneState, StepInfo};

/// A controller written in code: the observation in, actions in [-1, 1] out (one per action,
/// [`vg_env::EnvConfig::act_dim`]), scaled as a policy's are.
pub type ControllerFn<'a> = dyn Fn(&[f32]) -> Result<Vec<f32>> + 'a;

/// What drives the hand through an episode.
pub enum Driver<'a> {
    /// A trained policy, deterministic (its mean action), its outputs in [-1, 1] scaled as in
    /// training ([`vg_env::EnvConfig::scale_action`]).
    #[cfg(feature = "ppo")]
    Policy {
        /// The policy.
        policy: &'a vg_ppo::Policy,
    },
    /// Any controller: like [`Driver::Policy`], with the actions a function gives.
    Controller(&'a ControllerFn<'a>),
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
            #[cfg(feature = "ppo")]
            Driver::Policy { policy } => {
                let a = policy
                    .act_deterministic(&obs)
                    .map_err(|e| anyhow::anyhow!("policy: {e}"))?;
                env.config().scale_action(&a, &mut act);
            }
            Driver::Controller(f) => {
                let a = f(&obs)?;
                anyhow::ensure!(
                    a.len() == act.len(),
                    "the controller gave {} actions, the environment takes {}",
                    a.len(),
                    act.len()
                );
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
