//! vg-env's pool as vg-ppo's [`VecEnv`]: what training steps.

use vg_env::reward::REWARD_TERM_NAMES;
use vg_env::{EnvConfig, EnvPool, EpisodeInfo};
use vg_ppo::{StepBatch, VecEnv};

/// vg-env's pool as a vg-ppo environment: actions in [-1, 1] scale as
/// [`vg_env::EnvConfig::scale_actions`] says (the scaling evaluation uses too).
pub struct PoolEnv {
    pool: EnvPool,
    env: EnvConfig,
    actions: Vec<f32>,
    names: Vec<String>,
    /// Episodes finished since the last drain.
    pub finished: Vec<EpisodeInfo>,
}

impl PoolEnv {
    /// Wraps a pool of environments with the settings `env`.
    pub fn new(pool: EnvPool, env: &EnvConfig) -> Self {
        let n = pool.len() * pool.act_dim();
        PoolEnv {
            pool,
            env: env.clone(),
            actions: vec![0.0; n],
            names: REWARD_TERM_NAMES
                .iter()
                .map(|t| format!("reward/{t}"))
                .collect(),
            finished: Vec::new(),
        }
    }
}

impl VecEnv for PoolEnv {
    fn num_envs(&self) -> usize {
        self.pool.len()
    }
    fn obs_dim(&self) -> usize {
        self.pool.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.pool.act_dim()
    }
    fn scalar_names(&self) -> &[String] {
        &self.names
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), vg_ppo::EnvError> {
        obs.copy_from_slice(self.pool.reset(seed));
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), vg_ppo::EnvError> {
        self.env.scale_actions(actions, &mut self.actions);
        self.pool.step(&self.actions)?;
        out.obs.copy_from_slice(&self.pool.obs);
        out.final_obs.copy_from_slice(&self.pool.final_obs);
        out.rewards.copy_from_slice(&self.pool.rewards);
        out.terminated.copy_from_slice(&self.pool.terminated);
        out.truncated.copy_from_slice(&self.pool.truncated);
        out.episodes.clear();
        out.scalars.iter_mut().for_each(|s| *s = 0.0);
        let n = self.pool.len() as f64;
        for (i, info) in self.pool.infos.iter().enumerate() {
            for (s, v) in out.scalars.iter_mut().zip(info.reward.values()) {
                *s += v / n;
            }
            if let Some(ep) = info.episode {
                out.episodes.push(vg_ppo::EpisodeInfo {
                    env: i,
                    episode_return: ep.episode_return,
                    length: ep.length as u64,
                });
                self.finished.push(ep);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vg_env::{ACT_DIM, GraspEnv, WristMode};

    /// The adapter's actions and an evaluation's ([`crate::run_episode`] through
    /// `EnvConfig::scale_action`) are one scaling: the same [-1, 1] outputs, beyond the clip
    /// range too, move a pool's environment and a lone one identically.
    #[test]
    fn training_and_evaluation_scale_actions_alike() {
        let reference = crate::Reference::bundled().unwrap().motion;
        let mut cfg = EnvConfig::default();
        cfg.wrist.mode = WristMode::Learned;
        let hand = vg_hand::HandSpec::default();
        let pool = EnvPool::new(1, 1, &cfg, &hand, &reference).unwrap();
        let mut ours = PoolEnv::new(pool, &cfg);
        let mut lone = GraspEnv::new(cfg.clone(), hand, &reference).unwrap();
        let (od, ad) = (ours.obs_dim(), ours.action_dim());
        assert_eq!(ad, ACT_DIM + vg_env::WRIST_DIM);
        let mut obs = vec![0.0; od];
        ours.reset(Some(7), &mut obs).unwrap();
        assert_eq!(lone.reset(Some(vg_env::pool::env_seed(7, 0))), &obs[..]);
        let mut batch =
            vg_ppo::StepBatch::new(vg_ppo::EnvDims::of(&ours), ours.scalar_names().len());
        let mut scaled = vec![0.0; ad];
        for t in 0..20 {
            let unit: Vec<f32> = (0..ad)
                .map(|k| 1.3 * ((t * ad + k) as f32 * 0.37).sin())
                .collect();
            ours.step(&unit, &mut batch).unwrap();
            cfg.scale_action(&unit, &mut scaled);
            let s = lone.step(&scaled).unwrap();
            assert_eq!(batch.obs, s.obs, "step {t}");
            assert_eq!(batch.rewards[0], s.reward as f32, "step {t}");
        }
    }
}
