//! [`VecEnv`]: the batch-of-environments interface PPO trains against, and its step buffers.

use crate::EnvError;

/// A batch of `num_envs` environments stepped in lockstep, with flat `f32` buffers.
///
/// Layouts are row-major by env: observations are `num_envs x obs_dim`, actions
/// `num_envs x action_dim`. The caller (the trainer) owns every buffer and allocates it once, so
/// an implementation need not allocate per step.
///
/// **Autoreset.** An env whose episode ends in `step` (terminated or truncated) is reset inside
/// that same `step` (Gymnasium's `AutoresetMode::SameStep`): its row of [`StepBatch::obs`] is the
/// first observation of the next episode, and its row of [`StepBatch::final_obs`] is the last
/// observation of the episode that ended, which PPO needs to bootstrap a truncated episode.
///
/// **Seeding.** `reset(Some(seed))` re-seeds every env (env `i` derives its own stream from
/// `(seed, i)`); `reset(None)` continues the current streams.
///
/// **Non-finite values.** An env may return NaN or infinite observations or rewards (a physics
/// blow-up); the trainer masks those transitions out of the update and counts them. It still
/// expects such an env to end its episode (terminate) soon, since it cannot reset one env itself.
pub trait VecEnv {
    /// Number of environments in the batch, at least 1.
    fn num_envs(&self) -> usize;
    /// Length of one env's observation vector.
    fn obs_dim(&self) -> usize;
    /// Length of one env's action vector; PPO sends actions in `[-1, 1]` when
    /// [`PpoConfig::clip_actions`](crate::PpoConfig::clip_actions) is on.
    fn action_dim(&self) -> usize;
    /// Names of the extra per-step scalars the env reports in [`StepBatch::scalars`], e.g.
    /// `"reward/track"` for an unscaled reward term. Read once, before the first step; the
    /// trainer logs each one's mean over a rollout under this name. Default: none.
    fn scalar_names(&self) -> &[String] {
        &[]
    }
    /// Resets every env and writes the first observations into `obs`
    /// (`num_envs x obs_dim`). `Some(seed)` re-seeds, `None` continues the RNG streams.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError>;
    /// Steps every env with `actions` (`num_envs x action_dim`) and fills `out`.
    ///
    /// `out` arrives with [`StepBatch::episodes`] empty and all other fields holding the
    /// previous step's values. The implementation must write every row of `obs`, `rewards`,
    /// `terminated`, `truncated`, every entry of `scalars`, the `final_obs` rows of the envs
    /// whose episode ended, and push one [`EpisodeInfo`] per ended episode.
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), EnvError>;
}

/// The sizes of a [`VecEnv`], all that the trainer needs to know about it up front.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvDims {
    /// Envs in the batch.
    pub num_envs: usize,
    /// Observation length per env.
    pub obs_dim: usize,
    /// Action length per env.
    pub action_dim: usize,
}

impl EnvDims {
    /// The sizes of `env`.
    pub fn of<E: VecEnv + ?Sized>(env: &E) -> Self {
        Self {
            num_envs: env.num_envs(),
            obs_dim: env.obs_dim(),
            action_dim: env.action_dim(),
        }
    }
}

/// A finished episode, as reported by the env (unscaled reward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeInfo {
    /// Index of the env in the batch.
    pub env: usize,
    /// Sum of the env's raw (unscaled) rewards over the episode.
    pub episode_return: f64,
    /// Steps in the episode.
    pub length: u64,
}

/// What one [`VecEnv::step`] writes: the result for every env of the batch.
#[derive(Clone, Debug)]
pub struct StepBatch {
    /// Next observations, `num_envs x obs_dim`; for an env whose episode ended, the first
    /// observation of its next episode.
    pub obs: Vec<f32>,
    /// `num_envs x obs_dim`; row `i` is the last observation of the episode that env `i` ended
    /// in this step, and is only read when `terminated[i] || truncated[i]`.
    pub final_obs: Vec<f32>,
    /// Reward per env for this step, `num_envs`.
    pub rewards: Vec<f32>,
    /// The task ended (success or failure): no bootstrap, `num_envs`.
    pub terminated: Vec<bool>,
    /// The episode was cut (time limit): bootstrap with the value of `final_obs`, `num_envs`.
    /// An env that is both terminated and truncated counts as terminated.
    pub truncated: Vec<bool>,
    /// Episodes that ended in this step (cleared by the trainer before each step; capacity
    /// `num_envs`, so pushing does not allocate).
    pub episodes: Vec<EpisodeInfo>,
    /// One value per [`VecEnv::scalar_names`] entry for this step, already aggregated over the
    /// envs by the env (typically their mean). Non-finite values are skipped when logging.
    pub scalars: Vec<f64>,
}

impl StepBatch {
    /// Buffers for `dims`, with `num_scalars` extra scalars, zero-filled.
    pub fn new(dims: EnvDims, num_scalars: usize) -> Self {
        let EnvDims {
            num_envs, obs_dim, ..
        } = dims;
        Self {
            obs: vec![0.0; num_envs * obs_dim],
            final_obs: vec![0.0; num_envs * obs_dim],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            episodes: Vec::with_capacity(num_envs),
            scalars: vec![0.0; num_scalars],
        }
    }

    /// Buffers sized for `env`.
    pub fn for_env<E: VecEnv + ?Sized>(env: &E) -> Self {
        Self::new(EnvDims::of(env), env.scalar_names().len())
    }

    /// Checks every length against `dims` and `num_scalars`.
    pub(crate) fn check(&self, dims: EnvDims, num_scalars: usize) -> Result<(), crate::PpoError> {
        let n = dims.num_envs;
        let no = n * dims.obs_dim;
        let checks: [(&'static str, usize, usize); 6] = [
            ("StepBatch::obs", no, self.obs.len()),
            ("StepBatch::final_obs", no, self.final_obs.len()),
            ("StepBatch::rewards", n, self.rewards.len()),
            ("StepBatch::terminated", n, self.terminated.len()),
            ("StepBatch::truncated", n, self.truncated.len()),
            ("StepBatch::scalars", num_scalars, self.scalars.len()),
        ];
        for (what, expected, found) in checks {
            if expected != found {
                return Err(crate::PpoError::Shape {
                    what,
                    expected,
                    found,
                });
            }
        }
        if let Some(e) = self.episodes.iter().find(|e| e.env >= n) {
            return Err(crate::PpoError::Shape {
                what: "EpisodeInfo::env (index)",
                expected: n,
                found: e.env,
            });
        }
        Ok(())
    }
}

/// Per-env running return and length, for [`VecEnv`] implementations that want to report
/// [`EpisodeInfo`] (Gymnasium's `RecordEpisodeStatistics`).
#[derive(Clone, Debug)]
pub struct EpisodeTracker {
    returns: Vec<f64>,
    lengths: Vec<u64>,
}

impl EpisodeTracker {
    /// A tracker for `num_envs` envs, all at the start of an episode.
    pub fn new(num_envs: usize) -> Self {
        Self {
            returns: vec![0.0; num_envs],
            lengths: vec![0; num_envs],
        }
    }

    /// Forgets the running episodes (call it from `reset`).
    pub fn reset(&mut self) {
        self.returns.fill(0.0);
        self.lengths.fill(0);
    }

    /// Adds this step's rewards and, for every env whose episode ended, pushes its
    /// [`EpisodeInfo`] onto `out.episodes` and restarts its count. Call it after filling
    /// `out.rewards`, `out.terminated` and `out.truncated`.
    pub fn record(&mut self, out: &mut StepBatch) {
        for i in 0..self.returns.len() {
            self.returns[i] += f64::from(out.rewards[i]);
            self.lengths[i] += 1;
            if out.terminated[i] || out.truncated[i] {
                out.episodes.push(EpisodeInfo {
                    env: i,
                    episode_return: self.returns[i],
                    length: self.lengths[i],
                });
                self.returns[i] = 0.0;
                self.lengths[i] = 0;
            }
        }
    }
}
