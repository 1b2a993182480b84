//! [`Metrics`]: named scalars of one iteration, with cleanrl's names.

use std::borrow::Cow;

/// cleanrl's metric names, and vg-ppo's additions in the same style.
pub mod names {
    /// Env steps per second since the first collect (cumulative, as cleanrl).
    pub const SPS: &str = "charts/SPS";
    /// Mean raw return of the episodes that ended during the rollout (absent if none did).
    pub const EPISODIC_RETURN: &str = "charts/episodic_return";
    /// Mean length of the episodes that ended during the rollout (absent if none did).
    pub const EPISODIC_LENGTH: &str = "charts/episodic_length";
    /// Number of episodes that ended during the rollout.
    pub const EPISODES: &str = "charts/episodes";
    /// Learning rate used by this update.
    pub const LEARNING_RATE: &str = "charts/learning_rate";
    /// Env steps so far, summed over envs.
    pub const GLOBAL_STEP: &str = "charts/global_step";
    /// Transitions of the rollout masked out for non-finite observations or rewards.
    pub const MASKED_TRANSITIONS: &str = "charts/masked_transitions";
    /// Epochs the update ran (fewer than `update-epochs` when `target-kl` stopped it).
    pub const UPDATE_EPOCHS: &str = "charts/update_epochs";
    /// Mean policy standard deviation, `mean(exp(log_std))`, after the update.
    pub const ACTION_STD: &str = "charts/action_std";
    /// Value loss, mean over the update's minibatches.
    pub const VALUE_LOSS: &str = "losses/value_loss";
    /// Clipped surrogate loss, mean over the update's minibatches.
    pub const POLICY_LOSS: &str = "losses/policy_loss";
    /// Policy entropy, mean over the update's minibatches.
    pub const ENTROPY: &str = "losses/entropy";
    /// `mean(-ln ρ)`, mean over the update's minibatches.
    pub const OLD_APPROX_KL: &str = "losses/old_approx_kl";
    /// `mean((ρ - 1) - ln ρ)`, mean over the update's minibatches.
    pub const APPROX_KL: &str = "losses/approx_kl";
    /// Fraction of clipped ratios, mean over the update's minibatches.
    pub const CLIPFRAC: &str = "losses/clipfrac";
    /// `1 - Var(R - V) / Var(R)` over the rollout, before the update.
    pub const EXPLAINED_VARIANCE: &str = "losses/explained_variance";
    /// Global gradient L2 norm before clipping, mean over the update's minibatches.
    pub const GRAD_NORM: &str = "losses/grad_norm";
    /// Minibatches whose loss or gradient was non-finite and whose step was skipped.
    pub const SKIPPED_MINIBATCHES: &str = "losses/skipped_minibatches";
}

/// Named scalars in a fixed order. Names are `&'static str` for vg-ppo's own metrics and owned
/// strings for the env's [`scalar_names`](crate::VecEnv::scalar_names).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    entries: Vec<(Cow<'static, str>, f64)>,
}

impl Metrics {
    /// No metrics.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `name = value` (a second push of a name replaces the value).
    pub fn push(&mut self, name: impl Into<Cow<'static, str>>, value: f64) {
        let name = name.into();
        match self.entries.iter_mut().find(|(n, _)| *n == name) {
            Some(e) => e.1 = value,
            None => self.entries.push((name, value)),
        }
    }

    /// The value of `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.entries.iter().find(|(n, _)| n == name).map(|e| e.1)
    }

    /// `(name, value)` pairs in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.entries.iter().map(|(n, v)| (n.as_ref(), *v))
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when there are no entries.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}
