//! The diagonal Gaussian and PPO's clipped losses, as tensor functions.

use tch::{Kind, Tensor};

/// `ln(sqrt(2π))`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// Log-density of `action` under `N(mean, exp(log_std)^2)`, summed over the last dimension.
///
/// `mean`, `action`: `[batch, act_dim]`; `log_std`: `[act_dim]`; result: `[batch]`.
/// `log p = Σ_j -(a_j - μ_j)² / (2 σ_j²) - ln σ_j - ln sqrt(2π)`.
pub fn gaussian_log_prob(mean: &Tensor, log_std: &Tensor, action: &Tensor) -> Tensor {
    let var = (log_std * 2.0).exp();
    let sq = (action - mean).square();
    (-(sq / (var * 2.0)) - log_std - LN_SQRT_2PI).sum_dim_intlist(-1, false, Kind::Float)
}

/// Entropy of `N(·, exp(log_std)^2)` summed over dimensions, `Σ_j 0.5 + ln sqrt(2π) + ln σ_j`,
/// repeated to `[batch]`.
pub fn gaussian_entropy(log_std: &Tensor, batch: i64) -> Tensor {
    (log_std + 0.5 + LN_SQRT_2PI)
        .sum(Kind::Float)
        .expand([batch], false)
}

/// The coefficients of [`ppo_loss`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossCoefs {
    /// Surrogate clipping ε.
    pub clip_coef: f64,
    /// Clip the value loss around the old values with ε.
    pub clip_vloss: bool,
    /// Entropy bonus weight.
    pub ent_coef: f64,
    /// Value loss weight.
    pub vf_coef: f64,
    /// Normalise the advantages over the minibatch first.
    pub norm_adv: bool,
}

/// One minibatch's inputs to [`ppo_loss`]; every tensor is `[batch]`.
#[derive(Debug)]
pub struct LossInputs<'a> {
    /// `log π_θ(a|s)` under the current parameters (with gradient).
    pub new_log_prob: &'a Tensor,
    /// `log π_old(a|s)` recorded in the rollout.
    pub old_log_prob: &'a Tensor,
    /// Policy entropy per sample (with gradient).
    pub entropy: &'a Tensor,
    /// `V_θ(s)` under the current parameters (with gradient).
    pub new_value: &'a Tensor,
    /// `V_old(s)` recorded in the rollout.
    pub old_value: &'a Tensor,
    /// GAE advantages.
    pub advantages: &'a Tensor,
    /// λ-returns, the value targets.
    pub returns: &'a Tensor,
}

/// The loss to minimise and its pieces (cleanrl's names).
#[derive(Debug)]
pub struct PpoLoss {
    /// `policy_loss - ent_coef * entropy + vf_coef * value_loss`, a scalar with gradient.
    pub total: Tensor,
    /// Clipped surrogate, `mean(max(-A ρ, -A clamp(ρ, 1-ε, 1+ε)))`.
    pub policy_loss: f64,
    /// `0.5 mean(max((V - R)², (V_old + clamp(V - V_old, -ε, ε) - R)²))`, or without the clipped
    /// term when `clip_vloss` is off.
    pub value_loss: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// `mean(-ln ρ)`.
    pub old_approx_kl: f64,
    /// `mean((ρ - 1) - ln ρ)` (Schulman's k3 estimator).
    pub approx_kl: f64,
    /// Fraction of samples with `|ρ - 1| > ε`.
    pub clipfrac: f64,
}

/// The actor's share of [`ppo_loss`]: the clipped surrogate and the entropy bonus.
#[derive(Debug)]
pub(crate) struct PolicyPart {
    /// `policy_loss - ent_coef * entropy`, a scalar with gradient (to the actor only).
    pub total: Tensor,
    /// As [`PpoLoss::policy_loss`].
    pub policy_loss: f64,
    /// As [`PpoLoss::entropy`].
    pub entropy: f64,
    /// As [`PpoLoss::old_approx_kl`].
    pub old_approx_kl: f64,
    /// As [`PpoLoss::approx_kl`].
    pub approx_kl: f64,
    /// As [`PpoLoss::clipfrac`].
    pub clipfrac: f64,
}

/// The critic's share of [`ppo_loss`].
#[derive(Debug)]
pub(crate) struct ValuePart {
    /// `vf_coef * value_loss`, a scalar with gradient (to the critic only).
    pub total: Tensor,
    /// As [`PpoLoss::value_loss`].
    pub value_loss: f64,
}

/// The actor's terms of [`ppo_loss`] (its inputs of the same names). The actor and the critic
/// share no parameters, so the two parts can be differentiated apart (on two threads) and give
/// the gradient of the whole loss.
pub(crate) fn policy_part(
    new_log_prob: &Tensor,
    old_log_prob: &Tensor,
    entropy: &Tensor,
    advantages: &Tensor,
    c: &LossCoefs,
) -> PolicyPart {
    let log_ratio = new_log_prob - old_log_prob;
    let ratio = log_ratio.exp();
    let (old_approx_kl, approx_kl, clipfrac) = tch::no_grad(|| {
        let old = (-&log_ratio).mean(Kind::Float).double_value(&[]);
        let kl = ((&ratio - 1.0) - &log_ratio)
            .mean(Kind::Float)
            .double_value(&[]);
        let cf = (&ratio - 1.0)
            .abs()
            .gt(c.clip_coef)
            .to_kind(Kind::Float)
            .mean(Kind::Float)
            .double_value(&[]);
        (old, kl, cf)
    });
    let adv = if c.norm_adv {
        (advantages - advantages.mean(Kind::Float)) / (advantages.std(true) + 1e-8)
    } else {
        advantages.shallow_clone()
    };
    let pg1 = -&adv * &ratio;
    let pg2 = -&adv * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef);
    let pg_loss = pg1.maximum(&pg2).mean(Kind::Float);
    let ent = entropy.mean(Kind::Float);
    PolicyPart {
        total: &pg_loss - &ent * c.ent_coef,
        policy_loss: pg_loss.double_value(&[]),
        entropy: ent.double_value(&[]),
        old_approx_kl,
        approx_kl,
        clipfrac,
    }
}

/// The critic's term of [`ppo_loss`] (its inputs of the same names).
pub(crate) fn value_part(
    new_value: &Tensor,
    old_value: &Tensor,
    returns: &Tensor,
    c: &LossCoefs,
) -> ValuePart {
    let v_unclipped = (new_value - returns).square();
    let v_loss = if c.clip_vloss {
        let v_clipped = old_value + (new_value - old_value).clamp(-c.clip_coef, c.clip_coef);
        let v_clipped = (v_clipped - returns).square();
        v_unclipped.maximum(&v_clipped).mean(Kind::Float) * 0.5
    } else {
        v_unclipped.mean(Kind::Float) * 0.5
    };
    ValuePart {
        total: &v_loss * c.vf_coef,
        value_loss: v_loss.double_value(&[]),
    }
}

/// cleanrl's PPO loss for one minibatch, with `ρ = exp(new_log_prob - old_log_prob)`: the
/// actor's terms plus the critic's (computed apart, so the trainer can differentiate them on
/// two threads).
///
/// When `norm_adv`, advantages become `(A - mean A) / (std A + 1e-8)` with the unbiased std
/// (PyTorch's default), so a minibatch needs at least 2 samples.
pub fn ppo_loss(x: &LossInputs<'_>, c: &LossCoefs) -> PpoLoss {
    let p = policy_part(x.new_log_prob, x.old_log_prob, x.entropy, x.advantages, c);
    let v = value_part(x.new_value, x.old_value, x.returns, c);
    PpoLoss {
        total: &p.total + &v.total,
        policy_loss: p.policy_loss,
        value_loss: v.value_loss,
        entropy: p.entropy,
        old_approx_kl: p.old_approx_kl,
        approx_kl: p.approx_kl,
        clipfrac: p.clipfrac,
    }
}
