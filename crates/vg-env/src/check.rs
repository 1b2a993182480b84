//! `check_env`: a conformance check of the environment contract, after Gymnasium's
//! `env_checker`. Embedders run it on their configuration before training.

use crate::EnvError;
use crate::env::GraspEnv;
use crate::pool::EnvPool;

/// Steps of the seeded action sequence the checks replay.
const REPLAY_STEPS: usize = 12;

/// Action value `k` of step `t` of the replayed sequence: varied, inside the motors' range.
fn replay_action(t: usize, k: usize) -> f64 {
    2.0 * ((t * 31 + k * 7) as f64 * 0.61).sin()
}

/// Observations, then rewards, of `REPLAY_STEPS` steps of the replayed sequence from
/// `reset(Some(seed))`, as bits.
fn replay(env: &mut GraspEnv, seed: u64) -> Result<Vec<u32>, EnvError> {
    let mut out: Vec<u32> = env.reset(Some(seed)).iter().map(|v| v.to_bits()).collect();
    let mut action = vec![0.0; env.act_dim()];
    for t in 0..REPLAY_STEPS {
        for (k, a) in action.iter_mut().enumerate() {
            *a = replay_action(t, k);
        }
        let s = env.step(&action)?;
        out.extend(s.obs.iter().map(|v| v.to_bits()));
        out.push((s.reward as f32).to_bits());
        if s.terminated || s.truncated {
            break;
        }
    }
    Ok(out)
}

fn fail(msg: String) -> EnvError {
    EnvError::Check(msg)
}

/// Checks that `env` keeps the contract: seeded resets repeat, observations have
/// [`GraspEnv::obs_dim`] finite values (199, the paper's) with the phase running from 0 to 1,
/// rewards are finite, an episode ends exactly once,
/// by truncation at [`GraspEnv::episode_steps`] unless the object is lost, with its summary on
/// the last step only, a NaN action, an action of the wrong length or a step after the end is an
/// error, and the same actions from the same seed give the same observations and rewards, bit
/// for bit.
pub fn check_env(env: &mut GraspEnv, seed: u64) -> Result<(), EnvError> {
    if replay(env, seed)? != replay(env, seed)? {
        return Err(fail(format!(
            "the same {REPLAY_STEPS} actions from reset(Some({seed})) gave different observations or rewards"
        )));
    }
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

/// Checks that a pool keeps its contract: seeded resets repeat, every environment's observation
/// has [`EnvPool::obs_dim`] finite values, the same actions from the same seed give the same
/// observations and rewards bit for bit whatever the threads did, and a NaN action or one of the
/// wrong length is an error that moves no environment.
pub fn check_pool(pool: &mut EnvPool, seed: u64) -> Result<(), EnvError> {
    let (n, od, ad) = (pool.len(), pool.obs_dim(), pool.act_dim());
    let run = |pool: &mut EnvPool| -> Result<Vec<u32>, EnvError> {
        let mut out: Vec<u32> = pool.reset(Some(seed)).iter().map(|v| v.to_bits()).collect();
        let mut actions = vec![0.0f32; n * ad];
        for t in 0..REPLAY_STEPS {
            for (k, a) in actions.iter_mut().enumerate() {
                *a = replay_action(t, k) as f32;
            }
            pool.step(&actions)?;
            if pool.obs.len() != n * od || pool.obs.iter().any(|v| !v.is_finite()) {
                return Err(fail(format!(
                    "step {}: the pool's observation is not {n} × {od} finite values",
                    t + 1
                )));
            }
            if pool.rewards.iter().any(|r| !r.is_finite()) {
                return Err(fail(format!("step {}: a non-finite reward", t + 1)));
            }
            out.extend(pool.obs.iter().map(|v| v.to_bits()));
            out.extend(pool.rewards.iter().map(|v| v.to_bits()));
        }
        Ok(out)
    };
    if run(pool)? != run(pool)? {
        return Err(fail(format!(
            "the same {REPLAY_STEPS} actions from reset(Some({seed})) gave different pool observations or rewards"
        )));
    }
    let before = pool.obs.clone();
    let mut bad = vec![0.0f32; n * ad];
    bad[ad * (n - 1)] = f32::NAN;
    if pool.step(&bad).is_ok() {
        return Err(fail("the pool accepted a NaN action".into()));
    }
    if pool.step(&bad[1..]).is_ok() {
        return Err(fail("the pool accepted actions one value short".into()));
    }
    if pool.obs != before {
        return Err(fail("a refused step moved the pool's environments".into()));
    }
    Ok(())
}
