//! [`Ppo`]: rollout collection and the clipped-surrogate update.

use std::path::Path;
use std::sync::mpsc;
use std::thread::{Scope, ScopedJoinHandle};
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use tch::{Kind, Tensor};

use crate::adam::FlatAdam;
use crate::gae::{GaeInput, compute_gae};
use crate::loss::{
    LossCoefs, PolicyPart, ValuePart, gaussian_entropy, gaussian_log_prob, policy_part, value_part,
};
use crate::metrics::names;
use crate::normalize::RewardScaler;
use crate::policy::{Critic, Progress};
use crate::{EnvDims, Metrics, Policy, PpoConfig, PpoDerived, PpoError, StepBatch, VecEnv};

/// Stream offset so the trainer's sampling RNG differs from the weight-init RNG.
const SAMPLING_STREAM: u64 = 0x9e37_79b9_7f4a_7c15;

/// The rollout storage, time-major: index `t * num_envs + i`.
#[derive(Debug)]
struct Rollout {
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    final_values: Vec<f32>,
    mask: Vec<bool>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    last_values: Vec<f32>,
}

impl Rollout {
    fn new(steps: usize, d: EnvDims) -> Self {
        let b = steps * d.num_envs;
        Self {
            obs: vec![0.0; b * d.obs_dim],
            actions: vec![0.0; b * d.action_dim],
            log_probs: vec![0.0; b],
            values: vec![0.0; b],
            rewards: vec![0.0; b],
            terminated: vec![false; b],
            truncated: vec![false; b],
            final_values: vec![0.0; b],
            mask: vec![false; b],
            advantages: vec![0.0; b],
            returns: vec![0.0; b],
            last_values: vec![0.0; d.num_envs],
        }
    }
}

/// What a rollout observed, reported with the next update's metrics.
#[derive(Debug, Default)]
struct RolloutStats {
    episode_return_sum: f64,
    episode_length_sum: f64,
    episodes: u64,
    masked: u64,
    scalar_sums: Vec<f64>,
    scalar_counts: Vec<u64>,
}

/// Per-step scratch buffers, allocated once.
#[derive(Debug)]
struct Scratch {
    obs_raw: Vec<f32>,
    obs_norm: Vec<f32>,
    obs_ok: Vec<bool>,
    final_norm: Vec<f32>,
    final_values: Vec<f32>,
    mean: Vec<f32>,
    noise: Vec<f32>,
    env_actions: Vec<f32>,
    valid: Vec<bool>,
    done: Vec<bool>,
}

/// The PPO trainer: a [`Policy`], its Adam optimiser, the rollout buffers, the reward scaler
/// and the RNG that samples actions and shuffles minibatches.
///
/// One iteration is [`collect`](Ppo::collect) (`num_steps` steps of every env) followed by
/// [`update`](Ppo::update) (`update_epochs` passes of minibatch Adam steps), which returns the
/// iteration's [`Metrics`]; [`iterate`](Ppo::iterate) does both.
///
/// All randomness (weight init, action noise, minibatch order) comes from generators seeded
/// with `seed`, not from libtorch's global one; with `torch-threads = 1`, the same seed and the
/// same env give bit-identical runs, with `update-threads` 1 or 2 alike.
#[derive(Debug)]
pub struct Ppo {
    cfg: PpoConfig,
    derived: PpoDerived,
    dims: EnvDims,
    seed: u64,
    policy: Policy,
    opt: FlatAdam,
    rng: Pcg64Mcg,
    reward_scaler: RewardScaler,
    roll: Rollout,
    scratch: Scratch,
    step: Option<StepBatch>,
    scalar_names: Vec<String>,
    stats: RolloutStats,
    collected: bool,
    global_step: u64,
    iteration: u64,
    start: Option<Instant>,
}

impl Ppo {
    /// A trainer for envs of sizes `dims`, seeded with `seed` (the run's root seed). Applies
    /// `torch-threads` (process-wide) and seeds libtorch's global generator too.
    pub fn new(cfg: PpoConfig, dims: EnvDims, seed: u64) -> Result<Self, PpoError> {
        let policy = Policy::new(&cfg, dims.obs_dim, dims.action_dim, seed);
        Self::with_policy(cfg, dims, seed, policy)
    }

    /// Resumes from a checkpoint written by [`Ppo::save`]: its config, weights, running
    /// statistics and progress (global step and iteration, so the learning-rate schedule and
    /// the step budget continue); the Adam moments start afresh and the envs are reset. Fails with [`PpoError::DimMismatch`] when the
    /// checkpoint was trained for other sizes than `dims`.
    pub fn load(path: impl AsRef<Path>, dims: EnvDims, seed: u64) -> Result<Self, PpoError> {
        let policy = Policy::load_for(path, dims.obs_dim, dims.action_dim)?;
        let cfg = policy.config().clone();
        Self::resume(cfg, dims, seed, policy)
    }

    /// A trainer around a loaded `policy`: its return statistics and progress carry on.
    fn resume(cfg: PpoConfig, dims: EnvDims, seed: u64, policy: Policy) -> Result<Self, PpoError> {
        let mut ppo = Self::with_policy(cfg, dims, seed, policy)?;
        ppo.reward_scaler.rms = ppo.policy.return_rms.clone();
        if let Some(p) = ppo.policy.progress {
            ppo.global_step = p.global_step;
            ppo.iteration = p.iteration;
        }
        Ok(ppo)
    }

    /// [`Ppo::load`] with another config: only `total-timesteps` (the budget) may differ from
    /// the checkpoint's ([`PpoError::Config`] otherwise).
    pub fn load_with_config(
        path: impl AsRef<Path>,
        dims: EnvDims,
        seed: u64,
        cfg: PpoConfig,
    ) -> Result<Self, PpoError> {
        let mut policy = Policy::load_for(path, dims.obs_dim, dims.action_dim)?;
        let mut same = policy.config().clone();
        same.total_timesteps = cfg.total_timesteps;
        if same != cfg {
            return Err(PpoError::Config {
                field: "config",
                reason: "only total-timesteps may change when resuming".into(),
            });
        }
        policy.set_config(cfg.clone());
        Self::resume(cfg, dims, seed, policy)
    }

    fn with_policy(
        cfg: PpoConfig,
        dims: EnvDims,
        seed: u64,
        policy: Policy,
    ) -> Result<Self, PpoError> {
        let derived = cfg.derive(dims.num_envs)?;
        if dims.obs_dim == 0 || dims.action_dim == 0 {
            return Err(PpoError::Config {
                field: "dims",
                reason: format!("obs_dim and action_dim must be at least 1, got {dims:?}"),
            });
        }
        if let Some(n) = cfg.torch_threads {
            tch::set_num_threads(i32::try_from(n).unwrap_or(i32::MAX));
        }
        tch::manual_seed(seed as i64);
        let opt = FlatAdam::new(
            policy.vs.trainable_variables(),
            cfg.learning_rate,
            cfg.adam_eps,
        );
        let n = dims.num_envs;
        let scratch = Scratch {
            obs_raw: vec![0.0; n * dims.obs_dim],
            obs_norm: vec![0.0; n * dims.obs_dim],
            obs_ok: vec![true; n],
            final_norm: vec![0.0; n * dims.obs_dim],
            final_values: vec![0.0; n],
            mean: vec![0.0; n * dims.action_dim],
            noise: vec![0.0; n * dims.action_dim],
            env_actions: vec![0.0; n * dims.action_dim],
            valid: vec![true; n],
            done: vec![false; n],
        };
        Ok(Self {
            reward_scaler: RewardScaler::new(n, cfg.gamma, cfg.clip_reward),
            roll: Rollout::new(cfg.num_steps, dims),
            rng: Pcg64Mcg::seed_from_u64(seed ^ SAMPLING_STREAM),
            cfg,
            derived,
            dims,
            seed,
            policy,
            opt,
            scratch,
            step: None,
            scalar_names: Vec::new(),
            stats: RolloutStats::default(),
            collected: false,
            global_step: 0,
            iteration: 0,
            start: None,
        })
    }

    /// The config.
    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    /// Batch geometry and planned iterations.
    pub fn derived(&self) -> &PpoDerived {
        &self.derived
    }

    /// The env sizes this trainer was built for.
    pub fn dims(&self) -> EnvDims {
        self.dims
    }

    /// The policy being trained.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// Stores `metadata` with the policy in every checkpoint and policy file written from now
    /// on ([`Policy::set_metadata`]).
    pub fn set_metadata(&mut self, metadata: Option<serde_json::Value>) {
        self.policy.set_metadata(metadata);
    }

    /// Env steps collected so far, summed over envs.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Updates done so far.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// True once [`PpoDerived::num_iterations`] updates are done.
    pub fn is_finished(&self) -> bool {
        self.iteration >= self.derived.num_iterations
    }

    /// The deterministic (mean) action for each row of raw observations `obs`; see
    /// [`Policy::act_deterministic`].
    pub fn act_deterministic(&self, obs: &[f32]) -> Result<Vec<f32>, PpoError> {
        self.policy.act_deterministic(obs)
    }

    /// Writes policy, observation and return statistics, config and sizes to `path`
    /// atomically (see [`Policy::save`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), PpoError> {
        self.policy.save_with(
            path.as_ref(),
            &self.reward_scaler.rms,
            Some(Progress {
                global_step: self.global_step,
                iteration: self.iteration,
            }),
        )
    }

    /// Runs `num_steps` steps of every env with the stochastic policy and stores them. The
    /// first call resets `env` with the trainer's seed; later calls continue from where the
    /// previous rollout stopped.
    pub fn collect<E: VecEnv + ?Sized>(&mut self, env: &mut E) -> Result<(), PpoError> {
        let dims = EnvDims::of(env);
        for (what, expected, found) in [
            ("env num_envs", self.dims.num_envs, dims.num_envs),
            ("env obs_dim", self.dims.obs_dim, dims.obs_dim),
            ("env action_dim", self.dims.action_dim, dims.action_dim),
        ] {
            if expected != found {
                return Err(PpoError::Shape {
                    what,
                    expected,
                    found,
                });
            }
        }
        let n = dims.num_envs;
        if self.step.is_none() {
            self.scalar_names = env.scalar_names().to_vec();
            self.step = Some(StepBatch::new(dims, self.scalar_names.len()));
            env.reset(Some(self.seed), &mut self.scratch.obs_raw)
                .map_err(|source| PpoError::Env { source })?;
            self.observe_next_obs();
            self.start = Some(Instant::now());
        }
        let k = self.scalar_names.len();
        self.stats = RolloutStats {
            scalar_sums: vec![0.0; k],
            scalar_counts: vec![0; k],
            ..RolloutStats::default()
        };
        let std: Vec<f32> = Vec::<f32>::try_from(self.policy.log_std.detach().exp())?;
        let log_std = self.policy.log_std.detach();
        let mut step = self.step.take().expect("allocated above");
        let result: Result<(), PpoError> = (|| {
            for t in 0..self.cfg.num_steps {
                self.collect_step(env, &mut step, t, &std, &log_std)?;
            }
            Ok(())
        })();
        self.step = Some(step);
        result?;
        let last = tch::no_grad(|| self.policy.value(&self.obs_tensor()));
        last.copy_data(&mut self.roll.last_values, n);
        compute_gae(
            &GaeInput {
                num_envs: n,
                rewards: &self.roll.rewards,
                values: &self.roll.values,
                terminated: &self.roll.terminated,
                truncated: &self.roll.truncated,
                final_values: &self.roll.final_values,
                mask: &self.roll.mask,
                last_values: &self.roll.last_values,
            },
            self.cfg.gamma,
            self.cfg.gae_lambda,
            &mut self.roll.advantages,
            &mut self.roll.returns,
        );
        self.collected = true;
        Ok(())
    }

    fn obs_tensor(&self) -> Tensor {
        Tensor::from_slice(&self.scratch.obs_norm)
            .view([self.dims.num_envs as i64, self.dims.obs_dim as i64])
    }

    /// Marks non-finite rows of `scratch.obs_raw`, updates the statistics with the others and
    /// normalises into `scratch.obs_norm`.
    fn observe_next_obs(&mut self) {
        let od = self.dims.obs_dim;
        let s = &mut self.scratch;
        for (i, ok) in s.obs_ok.iter_mut().enumerate() {
            *ok = s.obs_raw[i * od..(i + 1) * od]
                .iter()
                .all(|v| v.is_finite());
        }
        if self.cfg.normalize_obs {
            let ok = &s.obs_ok;
            self.policy.obs_rms.update_rows(&s.obs_raw, |r| ok[r]);
        }
        self.policy.normalize_obs(&s.obs_raw, &mut s.obs_norm);
    }

    fn collect_step<E: VecEnv + ?Sized>(
        &mut self,
        env: &mut E,
        step: &mut StepBatch,
        t: usize,
        std: &[f32],
        log_std: &Tensor,
    ) -> Result<(), PpoError> {
        let (n, od, ad) = (self.dims.num_envs, self.dims.obs_dim, self.dims.action_dim);
        let base = t * n;
        let obs_t = self.obs_tensor();
        self.roll.obs[base * od..(base + n) * od].copy_from_slice(&self.scratch.obs_norm);
        let (mean, value) =
            tch::no_grad(|| (self.policy.actor_mean(&obs_t), self.policy.value(&obs_t)));
        mean.copy_data(&mut self.scratch.mean, n * ad);
        value.copy_data(&mut self.roll.values[base..base + n], n);
        for z in self.scratch.noise.iter_mut() {
            *z = self.rng.sample(StandardNormal);
        }
        let acts = &mut self.roll.actions[base * ad..(base + n) * ad];
        for (j, a) in acts.iter_mut().enumerate() {
            *a = self.scratch.mean[j] + std[j % ad] * self.scratch.noise[j];
        }
        for (e, a) in self.scratch.env_actions.iter_mut().zip(acts.iter()) {
            *e = if self.cfg.clip_actions {
                a.clamp(-1.0, 1.0)
            } else {
                *a
            };
        }
        let act_t = Tensor::from_slice(acts).view([n as i64, ad as i64]);
        let logp = tch::no_grad(|| gaussian_log_prob(&mean, log_std, &act_t));
        logp.copy_data(&mut self.roll.log_probs[base..base + n], n);

        step.episodes.clear();
        env.step(&self.scratch.env_actions, step)
            .map_err(|source| PpoError::Env { source })?;
        step.check(self.dims, self.scalar_names.len())?;

        let s = &mut self.scratch;
        let mut any_trunc = false;
        for i in 0..n {
            let term = step.terminated[i];
            let trunc = step.truncated[i] && !term;
            let done = term || trunc;
            let row = if done { &step.final_obs } else { &step.obs };
            let ok = s.obs_ok[i]
                && step.rewards[i].is_finite()
                && row[i * od..(i + 1) * od].iter().all(|v| v.is_finite());
            s.valid[i] = ok;
            s.done[i] = done;
            self.roll.mask[base + i] = ok;
            self.roll.terminated[base + i] = term;
            self.roll.truncated[base + i] = trunc;
            self.roll.final_values[base + i] = 0.0;
            any_trunc |= trunc && ok;
            if !ok {
                self.stats.masked += 1;
            }
        }
        let rewards = &mut self.roll.rewards[base..base + n];
        rewards.copy_from_slice(&step.rewards);
        if self.cfg.normalize_reward {
            self.reward_scaler.scale(rewards, &s.done, &s.valid);
        } else {
            for (r, &ok) in rewards.iter_mut().zip(&s.valid) {
                if !ok {
                    *r = 0.0;
                }
            }
        }
        if any_trunc {
            self.policy
                .normalize_obs(&step.final_obs, &mut s.final_norm);
            let fo = Tensor::from_slice(&s.final_norm).view([n as i64, od as i64]);
            let fv = tch::no_grad(|| self.policy.value(&fo));
            fv.copy_data(&mut s.final_values, n);
            for i in 0..n {
                if self.roll.truncated[base + i] && s.valid[i] {
                    self.roll.final_values[base + i] = s.final_values[i];
                }
            }
        }
        for e in &step.episodes {
            if e.episode_return.is_finite() {
                self.stats.episode_return_sum += e.episode_return;
                self.stats.episode_length_sum += e.length as f64;
                self.stats.episodes += 1;
            }
        }
        for (j, &v) in step.scalars.iter().enumerate() {
            if v.is_finite() {
                self.stats.scalar_sums[j] += v;
                self.stats.scalar_counts[j] += 1;
            }
        }
        self.scratch.obs_raw.copy_from_slice(&step.obs);
        self.observe_next_obs();
        self.global_step += n as u64;
        Ok(())
    }

    /// One PPO update on the stored rollout; returns the iteration's metrics (rollout
    /// statistics included). Masked transitions take no part.
    pub fn update(&mut self) -> Result<Metrics, PpoError> {
        if !self.collected {
            return Err(PpoError::NoRollout);
        }
        self.collected = false;
        self.iteration += 1;
        let lr = self
            .cfg
            .learning_rate_at(self.iteration, self.derived.num_iterations);
        self.opt.set_lr(lr);
        let r = &self.roll;
        let mut idx: Vec<i64> = (0..r.mask.len())
            .filter(|&k| r.mask[k])
            .map(|k| k as i64)
            .collect();
        let ev = explained_variance(&idx, &r.values, &r.returns);
        let coefs = LossCoefs {
            clip_coef: self.cfg.clip_coef,
            clip_vloss: self.cfg.clip_vloss,
            ent_coef: self.cfg.ent_coef,
            vf_coef: self.cfg.vf_coef,
            norm_adv: self.cfg.norm_adv,
        };
        let num_mb = self.cfg.num_minibatches.min(idx.len() / 2);
        let mut acc = [0.0f64; 7];
        let (mut steps, mut skipped, mut epochs) = (0u64, 0u64, 0u64);
        let Self {
            cfg,
            dims,
            policy,
            opt,
            rng,
            roll,
            iteration,
            ..
        } = self;
        let (cfg, iteration) = (&*cfg, *iteration);
        let batch = Batch::new(roll, *dims);
        std::thread::scope(|scope| -> Result<(), PpoError> {
            if num_mb == 0 {
                return Ok(());
            }
            let mut critic = (cfg.update_threads > 1)
                .then(|| CriticThread::spawn(scope, policy.critic_handle(), &batch, coefs));
            for _ in 0..cfg.update_epochs {
                shuffle(&mut idx, rng);
                let mut last_kl = 0.0;
                for j in 0..num_mb {
                    let lo = j * idx.len() / num_mb;
                    let hi = (j + 1) * idx.len() / num_mb;
                    let mb = &idx[lo..hi];
                    opt.zero_grad();
                    let out = match &mut critic {
                        None => minibatch_grad(policy, &batch, mb, &coefs),
                        Some(c) => split_minibatch_grad(policy, &batch, mb, &coefs, c)?,
                    };
                    last_kl = out.policy.approx_kl;
                    let grad_norm = if out.finite {
                        opt.clip_grad_norm(cfg.max_grad_norm)
                    } else {
                        f64::NAN
                    };
                    if !grad_norm.is_finite() {
                        opt.zero_grad();
                        skipped += 1;
                        continue;
                    }
                    opt.step();
                    steps += 1;
                    for (a, v) in acc
                        .iter_mut()
                        .zip(out.stats().into_iter().chain([grad_norm]))
                    {
                        *a += v;
                    }
                }
                epochs += 1;
                if let Some(kl) = cfg.target_kl.filter(|&kl| last_kl > kl) {
                    log::debug!(
                        "iteration {iteration}: approx_kl {last_kl:.4} > target-kl {kl} after epoch {epochs}"
                    );
                    break;
                }
            }
            Ok(())
        })?;
        let mut m = Metrics::new();
        m.push(names::GLOBAL_STEP, self.global_step as f64);
        m.push(names::LEARNING_RATE, lr);
        let elapsed = self.start.map_or(0.0, |s| s.elapsed().as_secs_f64());
        m.push(
            names::SPS,
            if elapsed > 0.0 {
                self.global_step as f64 / elapsed
            } else {
                0.0
            },
        );
        let st = &self.stats;
        if st.episodes > 0 {
            m.push(
                names::EPISODIC_RETURN,
                st.episode_return_sum / st.episodes as f64,
            );
            m.push(
                names::EPISODIC_LENGTH,
                st.episode_length_sum / st.episodes as f64,
            );
        }
        m.push(names::EPISODES, st.episodes as f64);
        m.push(names::MASKED_TRANSITIONS, st.masked as f64);
        m.push(names::UPDATE_EPOCHS, epochs as f64);
        let action_std = self
            .policy
            .log_std
            .detach()
            .exp()
            .mean(Kind::Float)
            .double_value(&[]);
        m.push(names::ACTION_STD, action_std);
        if steps > 0 {
            let s = steps as f64;
            for (name, a) in [
                names::VALUE_LOSS,
                names::POLICY_LOSS,
                names::ENTROPY,
                names::OLD_APPROX_KL,
                names::APPROX_KL,
                names::CLIPFRAC,
                names::GRAD_NORM,
            ]
            .into_iter()
            .zip(acc)
            {
                m.push(name, a / s);
            }
        }
        m.push(names::EXPLAINED_VARIANCE, ev);
        m.push(names::SKIPPED_MINIBATCHES, skipped as f64);
        for (j, name) in self.scalar_names.iter().enumerate() {
            if self.stats.scalar_counts[j] > 0 {
                m.push(
                    name.clone(),
                    self.stats.scalar_sums[j] / self.stats.scalar_counts[j] as f64,
                );
            }
        }
        Ok(m)
    }

    /// [`collect`](Ppo::collect) then [`update`](Ppo::update).
    pub fn iterate<E: VecEnv + ?Sized>(&mut self, env: &mut E) -> Result<Metrics, PpoError> {
        self.collect(env)?;
        self.update()
    }
}

/// One update's rollout as tensors, `[batch, ..]` in rollout order.
struct Batch {
    obs: Tensor,
    act: Tensor,
    logp: Tensor,
    val: Tensor,
    adv: Tensor,
    ret: Tensor,
}

impl Batch {
    fn new(r: &Rollout, dims: EnvDims) -> Self {
        let b = r.mask.len() as i64;
        Self {
            obs: Tensor::from_slice(&r.obs).view([b, dims.obs_dim as i64]),
            act: Tensor::from_slice(&r.actions).view([b, dims.action_dim as i64]),
            logp: Tensor::from_slice(&r.log_probs),
            val: Tensor::from_slice(&r.values),
            adv: Tensor::from_slice(&r.advantages),
            ret: Tensor::from_slice(&r.returns),
        }
    }
}

/// What one minibatch gave (means over its transitions), and whether its loss was finite
/// (only then was its gradient kept).
struct MinibatchOut {
    policy: PolicyPart,
    value_loss: f64,
    finite: bool,
}

impl MinibatchOut {
    /// Value loss, policy loss, entropy, old and new approximate KL, clip fraction.
    fn stats(&self) -> [f64; 6] {
        let p = &self.policy;
        [
            self.value_loss,
            p.policy_loss,
            p.entropy,
            p.old_approx_kl,
            p.approx_kl,
            p.clipfrac,
        ]
    }
}

/// The actor's part of the loss ([`policy_part`]) over the transitions `mb` of `batch`, whose
/// normalised observations are `obs`.
fn actor_loss(
    policy: &Policy,
    batch: &Batch,
    mb: &Tensor,
    obs: &Tensor,
    coefs: &LossCoefs,
) -> PolicyPart {
    let mean = policy.actor_mean(obs);
    let new_logp = gaussian_log_prob(&mean, &policy.log_std, &batch.act.index_select(0, mb));
    let entropy = gaussian_entropy(&policy.log_std, mb.size()[0]);
    policy_part(
        &new_logp,
        &batch.logp.index_select(0, mb),
        &entropy,
        &batch.adv.index_select(0, mb),
        coefs,
    )
}

/// The critic's part of the loss ([`value_part`]) over the transitions `mb`, whose normalised
/// observations are `obs`, from the rollout's values `val` and returns `ret`.
fn critic_loss(
    critic: &Critic,
    obs: &Tensor,
    val: &Tensor,
    ret: &Tensor,
    mb: &Tensor,
    coefs: &LossCoefs,
) -> ValuePart {
    value_part(
        &critic.value(obs),
        &val.index_select(0, mb),
        &ret.index_select(0, mb),
        coefs,
    )
}

/// The scalar value of a 0-dimensional f32 loss.
fn scalar(t: &Tensor) -> f32 {
    t.double_value(&[]) as f32
}

/// Accumulates the gradient of the PPO loss over the transitions `idx` into `policy`'s
/// parameters (nothing when the loss is not finite), on this thread.
fn minibatch_grad(policy: &Policy, batch: &Batch, idx: &[i64], coefs: &LossCoefs) -> MinibatchOut {
    let mb = Tensor::from_slice(idx);
    let obs = batch.obs.index_select(0, &mb);
    let p = actor_loss(policy, batch, &mb, &obs, coefs);
    let v = critic_loss(policy.critic(), &obs, &batch.val, &batch.ret, &mb, coefs);
    // `ppo_loss`'s total: the same sum, so the same gradient as before the parts were split
    let total = &p.total + &v.total;
    let finite = scalar(&total).is_finite();
    if finite {
        total.backward();
    }
    MinibatchOut {
        policy: p,
        value_loss: v.value_loss,
        finite,
    }
}

/// The thread that differentiates the critic's part of each minibatch's loss while the
/// trainer's thread does the actor's (`update-threads = 2`); it lives for one update.
struct CriticThread<'scope> {
    jobs: mpsc::Sender<Vec<i64>>,
    /// The value loss and the critic's part of the total.
    done: mpsc::Receiver<(f64, f32)>,
    handle: Option<ScopedJoinHandle<'scope, ()>>,
}

impl<'scope> CriticThread<'scope> {
    fn spawn(
        scope: &'scope Scope<'scope, '_>,
        critic: Critic,
        batch: &Batch,
        coefs: LossCoefs,
    ) -> Self {
        let (obs, val, ret) = (
            batch.obs.shallow_clone(),
            batch.val.shallow_clone(),
            batch.ret.shallow_clone(),
        );
        let (jobs, job_rx) = mpsc::channel::<Vec<i64>>();
        let (done_tx, done) = mpsc::channel();
        let handle = scope.spawn(move || {
            for idx in job_rx {
                let mb = Tensor::from_slice(&idx);
                let v = critic_loss(&critic, &obs.index_select(0, &mb), &val, &ret, &mb, &coefs);
                let total = scalar(&v.total);
                if total.is_finite() {
                    v.total.backward();
                }
                if done_tx.send((v.value_loss, total)).is_err() {
                    break;
                }
            }
        });
        Self {
            jobs,
            done,
            handle: Some(handle),
        }
    }

    /// The thread stopped before answering: it panicked. Joins it, so that the panic becomes
    /// this error instead of the scope's.
    fn stopped(&mut self) -> PpoError {
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        PpoError::UpdateThread
    }
}

/// [`minibatch_grad`] with the critic's part on `critic`'s thread: the same operations on each
/// network, so the same gradient, bit for bit, and the same skip rule (the parts' sum in f32).
fn split_minibatch_grad(
    policy: &Policy,
    batch: &Batch,
    idx: &[i64],
    coefs: &LossCoefs,
    critic: &mut CriticThread<'_>,
) -> Result<MinibatchOut, PpoError> {
    if critic.jobs.send(idx.to_vec()).is_err() {
        return Err(critic.stopped());
    }
    let mb = Tensor::from_slice(idx);
    let p = actor_loss(policy, batch, &mb, &batch.obs.index_select(0, &mb), coefs);
    let actor_total = scalar(&p.total);
    if actor_total.is_finite() {
        p.total.backward();
    }
    let Ok((value_loss, critic_total)) = critic.done.recv() else {
        return Err(critic.stopped());
    };
    Ok(MinibatchOut {
        policy: p,
        value_loss,
        finite: (actor_total + critic_total).is_finite(),
    })
}

/// Fisher-Yates shuffle driven by `rng`.
fn shuffle(v: &mut [i64], rng: &mut Pcg64Mcg) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// `1 - Var(R - V) / Var(R)` over the transitions `idx` (population variances), NaN when
/// `Var(R) = 0` (cleanrl's convention).
fn explained_variance(idx: &[i64], values: &[f32], returns: &[f32]) -> f64 {
    if idx.is_empty() {
        return f64::NAN;
    }
    let n = idx.len() as f64;
    let var = |f: &dyn Fn(usize) -> f64| {
        let m = idx.iter().map(|&k| f(k as usize)).sum::<f64>() / n;
        idx.iter()
            .map(|&k| (f(k as usize) - m).powi(2))
            .sum::<f64>()
            / n
    };
    let var_r = var(&|k| f64::from(returns[k]));
    if var_r == 0.0 {
        return f64::NAN;
    }
    1.0 - var(&|k| f64::from(returns[k]) - f64::from(values[k])) / var_r
}

#[cfg(test)]
mod tests {
    #[test]
    fn trainer_and_policy_can_move_to_another_thread() {
        fn send<T: Send>() {}
        send::<super::Ppo>();
        send::<crate::Policy>();
    }
}
