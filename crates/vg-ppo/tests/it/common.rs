//! Tiny environments for the tests and the throughput example.

#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vg_ppo::{EnvError, EpisodeTracker, PpoConfig, StepBatch, VecEnv};

/// 1-D point mass: observation `[position, target]` (m), action a velocity command in
/// `[-1, 1]` (×0.2 m per step), reward `-|position - target|`. Episodes are truncated after
/// `horizon` steps and terminated when the mass leaves `[-2, 2]`. Random actions score about
/// -20 per episode, a good policy about -1.5.
pub struct PointMass {
    pos: Vec<f32>,
    target: Vec<f32>,
    t: Vec<u32>,
    rngs: Vec<Pcg64Mcg>,
    tracker: EpisodeTracker,
    names: Vec<String>,
    pub horizon: u32,
}

impl PointMass {
    pub fn new(num_envs: usize) -> Self {
        Self {
            pos: vec![0.0; num_envs],
            target: vec![0.0; num_envs],
            t: vec![0; num_envs],
            rngs: (0..num_envs as u64).map(Pcg64Mcg::seed_from_u64).collect(),
            tracker: EpisodeTracker::new(num_envs),
            names: vec!["reward/distance".to_owned()],
            horizon: 25,
        }
    }

    fn start(&mut self, i: usize) {
        self.pos[i] = self.rngs[i].random_range(-1.0..1.0);
        self.target[i] = self.rngs[i].random_range(-1.0..1.0);
        self.t[i] = 0;
    }

    fn write_obs(&self, i: usize, obs: &mut [f32]) {
        obs[2 * i] = self.pos[i];
        obs[2 * i + 1] = self.target[i];
    }
}

impl VecEnv for PointMass {
    fn num_envs(&self) -> usize {
        self.pos.len()
    }
    fn obs_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn scalar_names(&self) -> &[String] {
        &self.names
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        if let Some(s) = seed {
            for (i, r) in self.rngs.iter_mut().enumerate() {
                *r = Pcg64Mcg::seed_from_u64(s.wrapping_mul(0x100_0000_01b3) ^ i as u64);
            }
        }
        for i in 0..self.num_envs() {
            self.start(i);
            self.write_obs(i, obs);
        }
        self.tracker.reset();
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), EnvError> {
        let mut dist_sum = 0.0;
        for (i, a) in actions.iter().enumerate() {
            self.pos[i] += 0.2 * a.clamp(-1.0, 1.0);
            self.t[i] += 1;
            let d = (self.pos[i] - self.target[i]).abs();
            dist_sum += f64::from(d);
            out.rewards[i] = -d;
            out.terminated[i] = self.pos[i].abs() > 2.0;
            out.truncated[i] = self.t[i] >= self.horizon;
            if out.terminated[i] || out.truncated[i] {
                self.write_obs(i, &mut out.final_obs);
                self.start(i);
            }
            self.write_obs(i, &mut out.obs);
        }
        out.scalars[0] = dist_sum / self.num_envs() as f64;
        self.tracker.record(out);
        Ok(())
    }
}

/// Wraps an env and corrupts it: every `every`-th step env 0's reward is NaN, and every
/// `3 * every`-th step env 1's observation is NaN and its episode terminates.
pub struct Faulty<E> {
    pub inner: E,
    pub every: u64,
    pub steps: u64,
}

impl<E: VecEnv> VecEnv for Faulty<E> {
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn scalar_names(&self) -> &[String] {
        self.inner.scalar_names()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.inner.reset(seed, obs)
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), EnvError> {
        self.inner.step(actions, out)?;
        self.steps += 1;
        let od = self.obs_dim();
        if self.steps.is_multiple_of(self.every) {
            out.rewards[0] = f32::NAN;
        }
        if self.steps.is_multiple_of(3 * self.every) {
            out.final_obs[od] = f32::NAN;
            out.terminated[1] = true;
        }
        if self.steps.is_multiple_of(5 * self.every) {
            // A non-finite next observation: the following transition must be masked too.
            out.obs[od] = f32::INFINITY;
        }
        Ok(())
    }
}

/// A small, fast config for the point mass.
pub fn small_config() -> PpoConfig {
    PpoConfig {
        num_steps: 128,
        num_minibatches: 8,
        update_epochs: 10,
        learning_rate: 3e-3,
        anneal_lr: false,
        total_timesteps: 8 * 128 * 20,
        hidden_sizes: vec![32, 32],
        torch_threads: Some(1),
        ..PpoConfig::default()
    }
}
