//! End-to-end PPO throughput (env steps per second, learning included) on the 1-D point mass
//! of the tests, for comparison with Stable-Baselines3 (`shared/bench/mujoco-hand/bench_sb3.py
//! ppo`) at the same batch geometry: SB3's defaults are n_steps 2048, batch_size 64, n_epochs 10,
//! a [64, 64] tanh MLP.
//!
//! ```text
//! cargo run --release -p vg-ppo --example ppo_throughput -- [num_envs] [total_steps] [threads]
//! ```
//! Defaults: 8 envs, 65 536 steps, 1 libtorch thread. `num_steps` is `2048 / num_envs` and there
//! are `batch / 64` minibatches, so each update sees SB3's 2048 x 10 epochs in minibatches of 64.
//! Prints one JSON line.

#![allow(clippy::print_stdout)]

#[path = "../tests/it/common.rs"]
mod common;

use std::time::Instant;

use vg_ppo::{EnvDims, Ppo, PpoConfig, StepBatch, VecEnv};

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut args = std::env::args().skip(1);
    let num_envs: usize = args.next().map_or(Ok(8), |a| a.parse())?;
    let total: u64 = args.next().map_or(Ok(65_536), |a| a.parse())?;
    let threads: usize = args.next().map_or(Ok(1), |a| a.parse())?;
    let num_steps = (2048 / num_envs).max(1);
    let batch = num_steps * num_envs;
    let cfg = PpoConfig {
        num_steps,
        num_minibatches: (batch / 64).max(1),
        total_timesteps: total,
        torch_threads: Some(threads),
        ..PpoConfig::default()
    };

    // The env alone, for the share of time spent outside PPO.
    let mut env = common::PointMass::new(num_envs);
    let mut obs = vec![0.0; num_envs * env.obs_dim()];
    env.reset(Some(0), &mut obs)?;
    let mut out = StepBatch::for_env(&env);
    let actions = vec![0.3f32; num_envs];
    let t0 = Instant::now();
    let env_steps = 200_000 / num_envs;
    for _ in 0..env_steps {
        out.episodes.clear();
        env.step(&actions, &mut out)?;
    }
    let env_sps = (env_steps * num_envs) as f64 / t0.elapsed().as_secs_f64();

    let mut env = common::PointMass::new(num_envs);
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 0)?;
    let (mut t_collect, mut t_update) = (0.0, 0.0);
    let mut last_return = f64::NAN;
    let t0 = Instant::now();
    while !ppo.is_finished() {
        let t = Instant::now();
        ppo.collect(&mut env)?;
        t_collect += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let m = ppo.update()?;
        t_update += t.elapsed().as_secs_f64();
        last_return = m.get("charts/episodic_return").unwrap_or(last_return);
    }
    let wall = t0.elapsed().as_secs_f64();
    let steps = ppo.global_step();
    println!(
        "{{\"bench\": \"vg-ppo point-mass\", \"num_envs\": {num_envs}, \"num_steps\": {num_steps}, \
         \"torch_threads\": {threads}, \"env_steps\": {steps}, \"wall_s\": {wall:.3}, \
         \"steps_per_s\": {:.0}, \"collect_s\": {t_collect:.3}, \"update_s\": {t_update:.3}, \
         \"env_only_steps_per_s\": {env_sps:.0}, \"final_episodic_return\": {last_return:.3}}}",
        steps as f64 / wall
    );
    Ok(())
}
