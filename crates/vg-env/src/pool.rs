//! [`EnvPool`]: `N` environments stepped in parallel with rayon over flat batched buffers.
//!
//! * Observations `N × obs_dim()` (199, more with `observe-object` or a learned wrist) and
//!   actions `N × act_dim()` (20, 23 with a learned wrist) are flat `f32` buffers, owned by the pool and reused: a step allocates nothing.
//! * Autoreset ([`AutoresetMode::SameStep`]): an environment whose episode ended is reset within
//!   the same step; its row of `obs` holds the first observation of the new episode, and its row
//!   of `final_obs` the last observation of the old one (to bootstrap a truncated episode).
//! * Determinism: environment `i` is seeded from `(seed, i)` and owns its generator; results are
//!   written by index, so 1 thread and 2 threads give bitwise the same trajectories.

use rayon::prelude::*;
use vg_filter::Motion;
use vg_hand::HandSpec;

use crate::EnvError;
use crate::env::{ACT_DIM_MAX, EnvConfig, GraspEnv, SizeVariant, StepInfo};

/// What happens when an episode ends inside [`EnvPool::step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AutoresetMode {
    /// Reset in the same step; `final_obs` keeps the last observation. The default.
    #[default]
    SameStep,
    /// Never reset automatically: the caller resets with [`EnvPool::reset_env`].
    Disabled,
}

/// SplitMix64: the seed of environment `i` from the root seed.
pub fn env_seed(root: u64, i: usize) -> u64 {
    let mut z = root.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A pool of grasp environments.
pub struct EnvPool {
    envs: Vec<GraspEnv>,
    threads: rayon::ThreadPool,
    mode: AutoresetMode,
    obs_dim: usize,
    act_dim: usize,
    /// Observations, `N × obs_dim()`.
    pub obs: Vec<f32>,
    /// Last observation of the episode that ended at this step (rows of other envs are stale).
    pub final_obs: Vec<f32>,
    /// Rewards of the last step.
    pub rewards: Vec<f32>,
    /// `terminated` of the last step.
    pub terminated: Vec<bool>,
    /// `truncated` of the last step.
    pub truncated: Vec<bool>,
    /// Details of the last step, per environment.
    pub infos: Vec<StepInfo>,
}

impl EnvPool {
    /// `n` environments on `threads` worker threads (0: rayon's default).
    pub fn new(
        n: usize,
        threads: usize,
        cfg: &EnvConfig,
        spec: &HandSpec,
        reference: &Motion,
    ) -> Result<Self, EnvError> {
        Self::with_size_variants(n, threads, cfg, spec, reference, &[])
    }

    /// A pool whose environments play `reference` blended for each episode's object size from
    /// `variants` ([`GraspEnv::with_size_variants`]).
    pub fn with_size_variants(
        n: usize,
        threads: usize,
        cfg: &EnvConfig,
        spec: &HandSpec,
        reference: &Motion,
        variants: &[SizeVariant],
    ) -> Result<Self, EnvError> {
        if n == 0 {
            return Err(EnvError::Config("env.num-envs: must be at least 1".into()));
        }
        let envs = (0..n)
            .map(|_| GraspEnv::with_size_variants(cfg.clone(), spec.clone(), reference, variants))
            .collect::<Result<Vec<_>, _>>()?;
        let threads = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EnvError::Config(format!("threads: {e}")))?;
        let od = cfg.obs_dim();
        Ok(EnvPool {
            envs,
            threads,
            mode: AutoresetMode::SameStep,
            obs_dim: od,
            act_dim: cfg.act_dim(),
            obs: vec![0.0; n * od],
            final_obs: vec![0.0; n * od],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            infos: vec![StepInfo::default(); n],
        })
    }

    /// Sets the autoreset mode.
    pub fn set_autoreset(&mut self, mode: AutoresetMode) -> &mut Self {
        self.mode = mode;
        self
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Values per observation ([`EnvConfig::obs_dim`]).
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Values per action ([`EnvConfig::act_dim`]).
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Always false: a pool has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The environments.
    pub fn envs_mut(&mut self) -> &mut [GraspEnv] {
        &mut self.envs
    }

    /// Resets every environment; `Some(seed)` seeds environment `i` with [`env_seed`]`(seed, i)`.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        let (envs, obs, od) = (&mut self.envs, &mut self.obs, self.obs_dim);
        self.threads.install(|| {
            envs.par_iter_mut()
                .zip(obs.par_chunks_mut(od))
                .enumerate()
                .for_each(|(i, (env, o))| {
                    o.copy_from_slice(env.reset(seed.map(|s| env_seed(s, i))));
                });
        });
        &self.obs
    }

    /// Resets environment `i` alone (for [`AutoresetMode::Disabled`]).
    pub fn reset_env(&mut self, i: usize, seed: Option<u64>) {
        let o = self.envs[i].reset(seed);
        let od = self.obs_dim;
        self.obs[i * od..(i + 1) * od].copy_from_slice(o);
    }

    /// Steps every environment with `actions` (`N × act_dim()`, in the environment's units:
    /// rad/s, and m/s for a learned wrist). A NaN action or a wrong length is an error, and
    /// then no environment has moved.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        let (n, ad) = (self.envs.len(), self.act_dim);
        if actions.len() != n * ad {
            return Err(EnvError::Config(format!(
                "actions: expected {} values ({n} × {ad}), got {}",
                n * ad,
                actions.len()
            )));
        }
        if let Some(k) = actions.iter().position(|a| a.is_nan()) {
            return Err(EnvError::NanActionIn {
                env: k / ad,
                joint: k % ad,
            });
        }
        let (mode, od) = (self.mode, self.obs_dim);
        let (envs, obs, fin, rew, term, trunc, infos) = (
            &mut self.envs,
            &mut self.obs,
            &mut self.final_obs,
            &mut self.rewards,
            &mut self.terminated,
            &mut self.truncated,
            &mut self.infos,
        );
        self.threads.install(|| {
            envs.par_iter_mut()
                .zip(obs.par_chunks_mut(od))
                .zip(fin.par_chunks_mut(od))
                .zip(actions.par_chunks(ad))
                .zip(
                    rew.par_iter_mut()
                        .zip(term.par_iter_mut())
                        .zip(trunc.par_iter_mut())
                        .zip(infos.par_iter_mut()),
                )
                .try_for_each(
                    |((((env, o), f), a), (((r, te), tr), info))| -> Result<(), EnvError> {
                        let mut act = [0.0; ACT_DIM_MAX];
                        for (d, &v) in act.iter_mut().zip(a) {
                            *d = f64::from(v);
                        }
                        let s = env.step(&act[..ad])?;
                        *r = s.reward as f32;
                        *te = s.terminated;
                        *tr = s.truncated;
                        *info = *s.info;
                        o.copy_from_slice(s.obs);
                        if (s.terminated || s.truncated) && mode == AutoresetMode::SameStep {
                            f.copy_from_slice(o);
                            o.copy_from_slice(env.reset(None));
                        }
                        Ok(())
                    },
                )
        })
    }
}
