//! The cost of PPO's update alone at the hand's geometry (199 observations, 20 actions, 64
//! envs, 90 steps a rollout, 16 minibatches of 360, 10 epochs), on an env of random
//! observations, so that changes to the update can be timed without the physics.
//!
//! ```text
//! cargo run --release -p vg-ppo --example ppo_update -- [iterations] [torch_threads] [update_threads]
//! ```
//! Prints one JSON line: seconds collecting and updating, milliseconds per minibatch step, and
//! the last update's approximate KL (equal between two builds when their updates compute the
//! same numbers). Wall time on a shared machine is noisy: alternate the builds and compare
//! medians.
#![allow(clippy::print_stdout, missing_docs)]

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vg_ppo::{EnvDims, EnvError, EpisodeInfo, Ppo, PpoConfig, StepBatch, VecEnv};

struct Noise {
    n: usize,
    t: Vec<u32>,
    rng: Pcg64Mcg,
}

impl VecEnv for Noise {
    fn num_envs(&self) -> usize {
        self.n
    }
    fn obs_dim(&self) -> usize {
        199
    }
    fn action_dim(&self) -> usize {
        20
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        for o in obs.iter_mut() {
            *o = self.rng.random_range(-1.0..1.0);
        }
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), EnvError> {
        for o in out.obs.iter_mut() {
            *o = self.rng.random_range(-1.0..1.0);
        }
        for i in 0..self.n {
            let r = -actions[i * 20..(i + 1) * 20]
                .iter()
                .map(|a| a * a)
                .sum::<f32>();
            out.rewards[i] = r;
            self.t[i] += 1;
            out.terminated[i] = false;
            out.truncated[i] = self.t[i] >= 30;
            if out.truncated[i] {
                out.episodes.push(EpisodeInfo {
                    env: i,
                    episode_return: 0.0,
                    length: 30,
                });
                self.t[i] = 0;
                out.final_obs[i * 199..(i + 1) * 199]
                    .copy_from_slice(&out.obs[i * 199..(i + 1) * 199]);
            }
        }
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut args = std::env::args().skip(1);
    let iters: u64 = args.next().map_or(Ok(5), |a| a.parse())?;
    let threads: Option<usize> = args.next().map(|a| a.parse()).transpose()?;
    let update_threads: usize = args.next().map_or(Ok(1), |a| a.parse())?;
    let n = 64;
    let cfg = PpoConfig {
        num_steps: 90,
        num_minibatches: 16,
        total_timesteps: iters * 90 * 64,
        torch_threads: threads,
        update_threads,
        ..PpoConfig::default()
    };
    let mut env = Noise {
        n,
        t: vec![0; n],
        rng: Pcg64Mcg::seed_from_u64(1),
    };
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 0)?;
    let (mut tc, mut tu) = (0.0, 0.0);
    let mut kl = 0.0;
    while !ppo.is_finished() {
        let t = Instant::now();
        ppo.collect(&mut env)?;
        tc += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let m = ppo.update()?;
        tu += t.elapsed().as_secs_f64();
        kl = m.get("losses/approx_kl").unwrap_or(f64::NAN);
    }
    println!(
        "{{\"iterations\": {iters}, \"update_threads\": {update_threads}, \"collect_s\": {tc:.3}, \"update_s\": {tu:.3}, \"ms_per_minibatch\": {:.3}, \"last_kl\": {kl:.6}}}",
        1e3 * tu / (iters as f64 * 160.0)
    );
    Ok(())
}
