//! Generalised advantage estimation with truncation bootstrapping and masked transitions.

/// One rollout in time-major layout: every slice is `num_steps x num_envs` (index
/// `t * num_envs + i`) except `last_values`, which is `num_envs`.
#[derive(Clone, Copy, Debug)]
pub struct GaeInput<'a> {
    /// Envs per step.
    pub num_envs: usize,
    /// (Scaled) reward of each transition.
    pub rewards: &'a [f32],
    /// `V(s_t)` of each transition's observation.
    pub values: &'a [f32],
    /// The episode ended at this transition because the task ended: bootstrap value 0.
    pub terminated: &'a [bool],
    /// The episode was cut at this transition (time limit): bootstrap with `final_values`.
    pub truncated: &'a [bool],
    /// `V(final observation)` of truncated transitions; read only where `truncated` and not
    /// `terminated`.
    pub final_values: &'a [f32],
    /// `false` for transitions masked out (non-finite data): their advantage is 0 and they cut
    /// the GAE recursion, as an episode end would.
    pub mask: &'a [bool],
    /// `V(s_T)` of the observation after the rollout's last step.
    pub last_values: &'a [f32],
}

/// Computes GAE(λ) advantages and λ-returns into `advantages` and `returns`
/// (`num_steps x num_envs`). Accumulates in `f64`.
///
/// For transition `t` of env `i`, with `v'` the value the transition bootstraps from,
/// ```text
/// v' = 0                  if terminated[t]
///    = final_values[t]    if truncated[t]
///    = values[t + 1]      otherwise (last_values at t = T - 1)
/// δ_t = r_t + γ v' - V(s_t)
/// A_t = δ_t + γ λ (1 - done_t) A_{t+1},   done_t = terminated[t] || truncated[t]
/// R_t = A_t + V(s_t)
/// ```
/// and `A_t = 0` (so `R_t = V(s_t)`) where `mask[t]` is false. Bootstrapping a truncated
/// episode with the value of its final observation, not with 0, is what keeps the time limit
/// out of the value target (unlike cleanrl's `logical_or(terminated, truncated)`).
pub fn compute_gae(
    input: &GaeInput<'_>,
    gamma: f64,
    lambda: f64,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let n = input.num_envs;
    let len = input.rewards.len();
    assert!(
        n > 0 && len.is_multiple_of(n),
        "rollout length {len} is not a multiple of num_envs {n}"
    );
    for s in [
        input.values.len(),
        input.final_values.len(),
        advantages.len(),
        returns.len(),
    ] {
        assert_eq!(
            s, len,
            "GAE buffers must all have num_steps * num_envs entries"
        );
    }
    for s in [
        input.terminated.len(),
        input.truncated.len(),
        input.mask.len(),
    ] {
        assert_eq!(
            s, len,
            "GAE flags must all have num_steps * num_envs entries"
        );
    }
    assert_eq!(
        input.last_values.len(),
        n,
        "last_values must have num_envs entries"
    );
    let steps = len / n;
    for i in 0..n {
        let mut next_adv = 0.0f64;
        for t in (0..steps).rev() {
            let k = t * n + i;
            if !input.mask[k] {
                advantages[k] = 0.0;
                returns[k] = input.values[k];
                next_adv = 0.0;
                continue;
            }
            let v = f64::from(input.values[k]);
            let (next_v, cont) = if input.terminated[k] {
                (0.0, 0.0)
            } else if input.truncated[k] {
                (f64::from(input.final_values[k]), 0.0)
            } else if t + 1 == steps {
                (f64::from(input.last_values[i]), 1.0)
            } else {
                (f64::from(input.values[k + n]), 1.0)
            };
            let delta = f64::from(input.rewards[k]) + gamma * next_v - v;
            let adv = delta + gamma * lambda * cont * next_adv;
            advantages[k] = adv as f32;
            returns[k] = (adv + v) as f32;
            next_adv = adv;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_env_no_dones_is_discounted_td() {
        let r = [1.0, 1.0];
        let v = [0.0, 0.0];
        let f = [false; 2];
        let m = [true; 2];
        let (mut a, mut ret) = ([0.0; 2], [0.0; 2]);
        let inp = GaeInput {
            num_envs: 1,
            rewards: &r,
            values: &v,
            terminated: &f,
            truncated: &f,
            final_values: &v,
            mask: &m,
            last_values: &[2.0],
        };
        compute_gae(&inp, 0.5, 1.0, &mut a, &mut ret);
        // A_1 = 1 + 0.5 * 2 = 2; A_0 = 1 + 0.5 * 0 - 0 + 0.5 * 2 = 2.
        assert_eq!(a, [2.0, 2.0]);
        assert_eq!(ret, [2.0, 2.0]);
    }
}
