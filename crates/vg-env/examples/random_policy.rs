//! Embedding vg-env: a pool of grasp environments driven by random joint velocities.
//!
//! `cargo run --release -p vg-env --example random_policy`

#![allow(clippy::print_stdout)] // an example prints its result

use rand::{RngExt, SeedableRng};
use vg_env::{ACT_DIM, EnvConfig, EnvPool};
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::HandSpec;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let reference = keyframed(GraspKind::Cylinder, 30.0, 3.0);
    let n = 16;
    let mut pool = EnvPool::new(
        n,
        0,
        &EnvConfig::default(),
        &HandSpec::default(),
        &reference,
    )?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
    pool.reset(Some(0));
    let mut actions = vec![0.0f32; n * ACT_DIM];
    let mut episodes = Vec::new();
    let start = std::time::Instant::now();
    let steps = 2000;
    for _ in 0..steps {
        for a in actions.iter_mut() {
            *a = rng.random_range(-4.0..4.0);
        }
        pool.step(&actions)?;
        episodes.extend(pool.infos.iter().filter_map(|i| i.episode));
    }
    let secs = start.elapsed().as_secs_f64();
    let mean = |f: &dyn Fn(&vg_env::EpisodeInfo) -> f64| {
        episodes.iter().map(f).sum::<f64>() / episodes.len().max(1) as f64
    };
    // η exists only for the episodes whose five tips were all in contact at once
    let etas: Vec<f64> = episodes
        .iter()
        .filter_map(|e| e.eta.map(|e| e.value))
        .collect();
    let eta = if etas.is_empty() {
        "–".to_string()
    } else {
        format!(
            "{:.1}%",
            100.0 * etas.iter().sum::<f64>() / etas.len() as f64
        )
    };
    println!(
        "{} control steps in {secs:.2} s ({:.0} steps/s); {} episodes: return {:.2}, Sim {:.1}%, grasp rate {:.0}%, eta {eta}",
        steps * n,
        (steps * n) as f64 / secs,
        episodes.len(),
        mean(&|e| e.episode_return),
        100.0 * mean(&|e| e.sim),
        100.0 * etas.len() as f64 / episodes.len().max(1) as f64,
    );
    Ok(())
}
