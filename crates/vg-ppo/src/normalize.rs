//! Running statistics: observation normalisation and reward scaling.

use serde::{Deserialize, Serialize};

/// ε added to variances before the square root, as in Gymnasium and SB3.
pub const NORM_EPS: f64 = 1e-8;

/// Running mean and (population) variance per dimension, merged batch by batch with Chan et
/// al.'s parallel form of Welford's update (Gymnasium's `RunningMeanStd`).
///
/// Starts at mean 0, variance 1, with a pseudo-count of `1e-4`. For a batch with mean `m_b`,
/// variance `v_b` and count `n_b`, and `δ = m_b - m`, `n' = n + n_b`:
/// `m' = m + δ n_b / n'`, `v' = (v n + v_b n_b + δ² n n_b / n') / n'`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct RunningMeanStd {
    /// Mean per dimension.
    pub mean: Vec<f64>,
    /// Population variance per dimension.
    pub var: Vec<f64>,
    /// Number of samples seen (plus the initial `1e-4`).
    pub count: f64,
}

impl RunningMeanStd {
    /// Statistics of dimension `dim`, at mean 0 and variance 1.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges the rows of `data` (`rows x dim`, row-major) for which `keep(row)` is true.
    pub fn update_rows(&mut self, data: &[f32], mut keep: impl FnMut(usize) -> bool) {
        let dim = self.dim();
        if dim == 0 {
            return;
        }
        let rows = data.len() / dim;
        let n = (0..rows).filter(|&r| keep(r)).count();
        if n == 0 {
            return;
        }
        let bn = n as f64;
        for d in 0..dim {
            let mut s = 0.0;
            for r in (0..rows).filter(|&r| keep(r)) {
                s += f64::from(data[r * dim + d]);
            }
            let bm = s / bn;
            let mut ss = 0.0;
            for r in (0..rows).filter(|&r| keep(r)) {
                let x = f64::from(data[r * dim + d]) - bm;
                ss += x * x;
            }
            self.merge_dim(d, bm, ss / bn, bn);
        }
        self.count += bn;
    }

    /// Merges a batch of `n > 0` samples with mean `mean` and population variance `var`
    /// (one entry per dimension).
    pub fn update_moments(&mut self, mean: &[f64], var: &[f64], n: f64) {
        if n <= 0.0 {
            return;
        }
        for d in 0..self.dim() {
            self.merge_dim(d, mean[d], var[d], n);
        }
        self.count += n;
    }

    /// Merges one dimension; the caller adds `bn` to `count` afterwards.
    fn merge_dim(&mut self, d: usize, bm: f64, bv: f64, bn: f64) {
        let tot = self.count + bn;
        let delta = bm - self.mean[d];
        let m2 = self.var[d] * self.count + bv * bn + delta * delta * self.count * bn / tot;
        self.mean[d] += delta * bn / tot;
        self.var[d] = m2 / tot;
    }

    /// Writes `clamp((x - mean) / sqrt(var + 1e-8), -clip, clip)` of `x` into `out`, both of
    /// length `rows * dim`.
    pub fn normalize(&self, x: &[f32], clip: f64, out: &mut [f32]) {
        let dim = self.dim().max(1);
        for (k, (o, &v)) in out.iter_mut().zip(x).enumerate() {
            let d = k % dim;
            let z = (f64::from(v) - self.mean[d]) / (self.var[d] + NORM_EPS).sqrt();
            *o = z.clamp(-clip, clip) as f32;
        }
    }

    /// True when every statistic is finite and every variance non-negative.
    pub fn is_valid(&self) -> bool {
        self.count.is_finite()
            && self.count > 0.0
            && self.mean.iter().all(|m| m.is_finite())
            && self.var.iter().all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// Scales rewards by the running standard deviation of the discounted return, as SB3's
/// `VecNormalize` does (the mean is not subtracted).
///
/// Per env, `G ← γ G + r`; the running variance `σ²` of `G` is updated with the batch of the
/// step's `G`s; the reward becomes `clamp(r / sqrt(σ² + 1e-8), -clip, clip)`; then `G ← 0` for
/// envs whose episode ended.
#[derive(Clone, Debug)]
pub struct RewardScaler {
    /// Running statistics of the discounted return (dimension 1).
    pub rms: RunningMeanStd,
    returns: Vec<f64>,
    gamma: f64,
    clip: f64,
}

impl RewardScaler {
    /// A scaler for `num_envs` envs with discount `gamma` and clip level `clip`.
    pub fn new(num_envs: usize, gamma: f64, clip: f64) -> Self {
        Self {
            rms: RunningMeanStd::new(1),
            returns: vec![0.0; num_envs],
            gamma,
            clip,
        }
    }

    /// Scales `rewards` in place. Envs with `valid[i] == false` (non-finite data) get reward 0
    /// and a restarted return and do not enter the statistics; `done[i]` restarts env `i`'s
    /// return after this step.
    pub fn scale(&mut self, rewards: &mut [f32], done: &[bool], valid: &[bool]) {
        for i in 0..rewards.len() {
            if valid[i] {
                self.returns[i] = self.returns[i] * self.gamma + f64::from(rewards[i]);
            } else {
                self.returns[i] = 0.0;
            }
        }
        let n = valid.iter().filter(|&&v| v).count();
        if n > 0 {
            let bn = n as f64;
            let kept = || {
                self.returns
                    .iter()
                    .zip(valid)
                    .filter(|p| *p.1)
                    .map(|p| *p.0)
            };
            let bm = kept().sum::<f64>() / bn;
            let bv = kept().map(|g| (g - bm) * (g - bm)).sum::<f64>() / bn;
            self.rms.update_moments(&[bm], &[bv], bn);
        }
        let scale = 1.0 / (self.rms.var[0] + NORM_EPS).sqrt();
        for i in 0..rewards.len() {
            rewards[i] = if valid[i] {
                (f64::from(rewards[i]) * scale).clamp(-self.clip, self.clip) as f32
            } else {
                0.0
            };
            if done[i] || !valid[i] {
                self.returns[i] = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_one_pass() {
        let data: Vec<f32> = (0..30).map(|i| ((i * 7) % 11) as f32 * 0.3 - 1.0).collect();
        let mut a = RunningMeanStd::new(3);
        a.update_rows(&data[..12], |_| true);
        a.update_rows(&data[12..], |_| true);
        let mut b = RunningMeanStd::new(3);
        b.update_rows(&data, |_| true);
        for d in 0..3 {
            assert!((a.mean[d] - b.mean[d]).abs() < 1e-9);
            assert!((a.var[d] - b.var[d]).abs() < 1e-9);
        }
    }

    #[test]
    fn skipped_rows_do_not_count() {
        let mut a = RunningMeanStd::new(1);
        a.update_rows(&[1.0, f32::NAN, 3.0], |r| r != 1);
        assert!((a.mean[0] - 2.0).abs() < 1e-3);
        assert!(a.is_valid());
    }
}
