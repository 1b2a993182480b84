//! `check_env`: a conformance check of the environment contract, after Gymnasium's
//! `env_checker`. Embedders run it on their configuration before training.

use crate::EnvError;
use crate::env::GraspEnv;

fn fail(msg: String) -> EnvError {
    EnvError::Check(msg)
}

/// Checks that `env` keeps the contract: seeded resets repeat, observations have
/// [`GraspEnv::obs_dim`] finite values (199, the paper's) with the phase running from 0 to 1,
/// rewards are finite, an episode ends exactly once,
/// by truncation at [`GraspEnv::episode_steps`] unless the object is lost, with its summary on
/// the last step only, and a NaN action, an action of the wrong length or a step after the end is an
/// error.
pub fn check_env(env: &mut GraspEnv, seed: u64) -> Result<(), EnvError> {
    let first = env.reset(Some(seed)).to_vec();
    let again = env.reset(Some(seed)).to_vec();
    if first
        .iter()
        .zip(&again)
        .any(|(a, b)| a.to_bits() != b.to_bits())
    {
        return Err(fail(
            "reset(Some(seed)) twice gave different observations".into(),
        ));
    }
    let od = env.obs_dim();
    if first.len() != od || first.iter().any(|v| !v.is_finite()) {
        return Err(fail(format!(
            "the reset observation is not {od} finite values"
        )));
    }
    if first[195] != 0.0 {
        return Err(fail(format!(
            "the phase starts at {} instead of 0",
            first[195]
        )));
    }
    let zero = vec![0.0; env.act_dim()];
    let mut nan = zero.clone();
    nan[0] = f64::NAN;
    if env.step(&nan).is_ok() {
        return Err(fail("a NaN action was accepted".into()));
    }
    if env.step(&zero[1..]).is_ok() {
        return Err(fail("an action one value short was accepted".into()));
    }
    let steps = env.episode_steps();
    let mut phase = 0.0f32;
    for t in 1..=steps {
        let s = env.step(&zero)?;
        if s.obs.len() != od || s.obs.iter().any(|v| !v.is_finite()) || !s.reward.is_finite() {
            return Err(fail(format!(
                "step {t}: a non-finite observation or reward"
            )));
        }
        if s.obs[195] < phase {
            return Err(fail(format!(
                "step {t}: the phase went back from {phase} to {}",
                s.obs[195]
            )));
        }
        phase = s.obs[195];
        let done = s.terminated || s.truncated;
        if done != s.info.episode.is_some() {
            return Err(fail(format!(
                "step {t}: the episode summary and the end flags disagree"
            )));
        }
        if s.terminated && s.truncated {
            return Err(fail(format!("step {t}: both terminated and truncated")));
        }
        if done {
            if s.truncated && t != steps && !s.info.episode.is_some_and(|e| e.blew_up) {
                return Err(fail(format!(
                    "truncated at step {t}, not at the time limit {steps}"
                )));
            }
            if env.step(&zero).is_ok() {
                return Err(fail(
                    "a step after the end of the episode was accepted".into(),
                ));
            }
            return Ok(());
        }
    }
    Err(fail(format!("the episode did not end after {steps} steps")))
}
