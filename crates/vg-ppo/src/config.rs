//! [`PpoConfig`]: the hyper-parameters, and [`PpoDerived`]: what follows from them.

use serde::{Deserialize, Serialize};

use crate::PpoError;

/// The activation of the hidden layers of both networks.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// `tanh`, cleanrl's choice for continuous control (the default).
    #[default]
    Tanh,
    /// The logistic sigmoid `1 / (1 + e^-x)`, the paper's choice (§5.2, Fig. 6).
    Sigmoid,
    /// `max(0, x)`.
    Relu,
}

/// PPO hyper-parameters. The defaults are cleanrl's `ppo_continuous_action.py` (MuJoCo) ones.
///
/// Parse with `toml::from_str::<PpoConfig>(..)`, then [`PpoConfig::derive`] to validate it and to
/// compute the batch geometry. Unknown keys are an error.
///
/// ```toml
/// learning-rate = 3e-4
/// num-steps = 2048
/// hidden-sizes = [199, 199]
/// activation = "sigmoid"
/// target-kl = 0.02
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Adam step size at iteration 1. Default `3e-4`. Example: `learning-rate = 1e-4`.
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0 over `total-timesteps`. Default `true`.
    pub anneal_lr: bool,
    /// Env steps (summed over envs) the run is planned for; sets the annealing schedule and
    /// [`PpoDerived::num_iterations`]. Default `1_000_000`. Example: `total-timesteps = 5_000_000`.
    pub total_timesteps: u64,
    /// Steps per env per rollout; `batch_size = num_envs * num-steps`. Default `2048` (cleanrl
    /// runs 1 env; with N envs use about `2048 / N` for the same batch). Example: `num-steps = 256`.
    pub num_steps: usize,
    /// Discount factor per control step, in [0, 1]. Default `0.99`.
    pub gamma: f64,
    /// GAE λ, in [0, 1]. Default `0.95`.
    pub gae_lambda: f64,
    /// Minibatches per epoch; `minibatch_size = batch_size / num-minibatches`. Default `32`.
    pub num_minibatches: usize,
    /// Passes over the batch per update (fewer when `target-kl` stops early). Default `10`.
    pub update_epochs: usize,
    /// Normalise advantages per minibatch (zero mean, unit std). Default `true`.
    pub norm_adv: bool,
    /// Surrogate clipping ε: the ratio is clipped to `[1 - ε, 1 + ε]`. Default `0.2`.
    pub clip_coef: f64,
    /// Clip the value loss around the rollout's values with the same ε. Default `true`.
    pub clip_vloss: bool,
    /// Entropy bonus weight. Default `0.0`. Example: `ent-coef = 0.001`.
    pub ent_coef: f64,
    /// Value loss weight. Default `0.5`.
    pub vf_coef: f64,
    /// Global L2 norm the gradient is clipped to. Default `0.5`.
    pub max_grad_norm: f64,
    /// Stop the epochs of an update once the approximate KL of an epoch's last minibatch exceeds
    /// this. Default none (never stop). Example: `target-kl = 0.02`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f64>,
    /// Adam's ε. Default `1e-5` (cleanrl; PyTorch's own default is 1e-8).
    pub adam_eps: f64,
    /// Widths of the hidden layers, the same for actor and critic. Default `[64, 64]`.
    /// Example (the paper's network): `hidden-sizes = [199, 199]`.
    pub hidden_sizes: Vec<usize>,
    /// Hidden activation: `"tanh"` (default), `"sigmoid"` (the paper's) or `"relu"`.
    pub activation: Activation,
    /// Initial log standard deviation of the Gaussian policy (state independent), in log
    /// action units. Default `0.0` (std 1).
    pub init_log_std: f64,
    /// Normalise observations with running mean and variance (Welford), saved with the policy.
    /// Default `true`.
    pub normalize_obs: bool,
    /// Normalised observations are clipped to `[-clip-obs, clip-obs]`. Default `10.0`.
    pub clip_obs: f64,
    /// Divide rewards by the running std of the discounted return (SB3 `VecNormalize`, cleanrl
    /// `NormalizeReward`). Default `true`.
    pub normalize_reward: bool,
    /// Scaled rewards are clipped to `[-clip-reward, clip-reward]`. Default `10.0`.
    pub clip_reward: f64,
    /// Clip the actions sent to the env to `[-1, 1]` (the stored, trained-on action stays
    /// unclipped, as with Gymnasium's `ClipAction`). Default `true`.
    pub clip_actions: bool,
    /// libtorch intra-op threads; `1` makes runs bit-reproducible. The setting is global to the
    /// process. Default none (libtorch's choice). Example: `torch-threads = 1`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torch_threads: Option<usize>,
    /// Threads of the PPO update, 1 or 2: with 2, a second thread differentiates the critic's
    /// part of each minibatch's loss while the trainer's thread does the actor's (they share no
    /// parameters), which gives the same gradients, bit for bit, in about two thirds of the
    /// time on two cores. Default `1`. Example: `update-threads = 2`.
    #[serde(skip_serializing_if = "is_one")]
    pub update_threads: usize,
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            learning_rate: 3e-4,
            anneal_lr: true,
            total_timesteps: 1_000_000,
            num_steps: 2048,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 32,
            update_epochs: 10,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_eps: 1e-5,
            hidden_sizes: vec![64, 64],
            activation: Activation::Tanh,
            init_log_std: 0.0,
            normalize_obs: true,
            clip_obs: 10.0,
            normalize_reward: true,
            clip_reward: 10.0,
            clip_actions: true,
            torch_threads: None,
            update_threads: 1,
        }
    }
}

/// Values computed from a [`PpoConfig`] and the number of envs; never set by hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PpoDerived {
    /// Parallel envs.
    pub num_envs: usize,
    /// Transitions per rollout: `num_envs * num_steps`.
    pub batch_size: usize,
    /// `batch_size / num_minibatches` (rounded down; minibatches split the batch evenly).
    pub minibatch_size: usize,
    /// Iterations the run is planned for: `total_timesteps / batch_size`, at least 1.
    pub num_iterations: u64,
}

fn bad(field: &'static str, reason: impl Into<String>) -> PpoError {
    PpoError::Config {
        field,
        reason: reason.into(),
    }
}

impl PpoConfig {
    /// Validates the config and computes the batch geometry for `num_envs` envs: the one place
    /// where `batch_size`, `minibatch_size` and `num_iterations` are derived.
    pub fn derive(&self, num_envs: usize) -> Result<PpoDerived, PpoError> {
        self.validate()?;
        if num_envs == 0 {
            return Err(bad("num-envs", "(the env's batch size) must be at least 1"));
        }
        let batch_size = num_envs * self.num_steps;
        if self.num_minibatches == 0 || batch_size / self.num_minibatches < 2 {
            return Err(bad(
                "num-minibatches",
                format!(
                    "must be in [1, batch_size / 2] so that each minibatch has at least 2 \
                     transitions (batch_size = num_envs * num-steps = {batch_size}), got {}",
                    self.num_minibatches
                ),
            ));
        }
        Ok(PpoDerived {
            num_envs,
            batch_size,
            minibatch_size: batch_size / self.num_minibatches,
            num_iterations: (self.total_timesteps / batch_size as u64).max(1),
        })
    }

    /// Checks every field that does not depend on the number of envs.
    pub fn validate(&self) -> Result<(), PpoError> {
        let unit = |field, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, format!("must be in [0, 1], got {v}")))
            }
        };
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, format!("must be finite and > 0, got {v}")))
            }
        };
        let non_negative = |field, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(field, format!("must be finite and >= 0, got {v}")))
            }
        };
        positive("learning-rate", self.learning_rate)?;
        unit("gamma", self.gamma)?;
        unit("gae-lambda", self.gae_lambda)?;
        positive("clip-coef", self.clip_coef)?;
        non_negative("ent-coef", self.ent_coef)?;
        non_negative("vf-coef", self.vf_coef)?;
        positive("max-grad-norm", self.max_grad_norm)?;
        positive("adam-eps", self.adam_eps)?;
        positive("clip-obs", self.clip_obs)?;
        positive("clip-reward", self.clip_reward)?;
        if !self.init_log_std.is_finite() {
            return Err(bad("init-log-std", "must be finite"));
        }
        if let Some(kl) = self.target_kl {
            positive("target-kl", kl)?;
        }
        if self.num_steps == 0 {
            return Err(bad("num-steps", "must be at least 1"));
        }
        if self.update_epochs == 0 {
            return Err(bad("update-epochs", "must be at least 1"));
        }
        if self.num_minibatches == 0 {
            return Err(bad("num-minibatches", "must be at least 1"));
        }
        if self.hidden_sizes.is_empty() || self.hidden_sizes.contains(&0) {
            return Err(bad(
                "hidden-sizes",
                "needs at least one layer, none of width 0",
            ));
        }
        if !(1..=2).contains(&self.update_threads) {
            return Err(bad(
                "update-threads",
                format!(
                    "must be 1 or 2 (the actor's and the critic's parts), got {}",
                    self.update_threads
                ),
            ));
        }
        if self.torch_threads == Some(0) {
            return Err(bad(
                "torch-threads",
                "must be at least 1 (leave it out for the default)",
            ));
        }
        Ok(())
    }

    /// The learning rate at `iteration` (1-based) of `num_iterations`: cleanrl's linear
    /// annealing `lr * (1 - (iteration - 1) / num_iterations)`, never below 0.
    pub fn learning_rate_at(&self, iteration: u64, num_iterations: u64) -> f64 {
        if !self.anneal_lr {
            return self.learning_rate;
        }
        let frac = 1.0 - (iteration.saturating_sub(1)) as f64 / num_iterations.max(1) as f64;
        self.learning_rate * frac.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_cleanrl_mujoco() {
        let c = PpoConfig::default();
        let d = c.derive(1).unwrap();
        assert_eq!(d.batch_size, 2048);
        assert_eq!(d.minibatch_size, 64);
        assert_eq!(d.num_iterations, 488);
        assert_eq!(c.learning_rate_at(1, d.num_iterations), 3e-4);
        assert!(c.learning_rate_at(489, d.num_iterations) == 0.0);
    }

    #[test]
    fn toml_is_kebab_case_and_strict() {
        let c: PpoConfig =
            toml::from_str("learning-rate = 1e-3\nactivation = \"sigmoid\"\ntarget-kl = 0.02\n")
                .unwrap();
        assert_eq!(c.learning_rate, 1e-3);
        assert_eq!(c.activation, Activation::Sigmoid);
        assert_eq!(c.target_kl, Some(0.02));
        assert_eq!(c.num_steps, 2048);
        assert!(toml::from_str::<PpoConfig>("learning_rate = 1e-3\n").is_err());
        assert!(toml::from_str::<PpoConfig>("lerning-rate = 1e-3\n").is_err());
        let round: PpoConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(round, c);
        // update-threads is written only when it is not the default 1, so files from before it
        // existed read the same
        assert!(!toml::to_string(&c).unwrap().contains("update-threads"));
        let two = PpoConfig {
            update_threads: 2,
            ..c
        };
        let text = toml::to_string(&two).unwrap();
        assert!(text.contains("update-threads = 2"), "{text}");
        assert_eq!(toml::from_str::<PpoConfig>(&text).unwrap(), two);
    }

    #[test]
    fn bad_values_name_the_field() {
        let c = PpoConfig {
            gamma: 1.5,
            ..PpoConfig::default()
        };
        let e = c.derive(1).unwrap_err().to_string();
        assert!(e.contains("`gamma`"), "{e}");
        let c = PpoConfig {
            num_steps: 4,
            num_minibatches: 4,
            ..PpoConfig::default()
        };
        assert!(c.derive(1).is_err());
        assert!(c.derive(2).is_ok());
    }
}
