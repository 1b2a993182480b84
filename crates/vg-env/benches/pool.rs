//! Criterion benchmark of one step of the pool of 64 environments the trainer steps
//! ([`vg_env::EnvPool`]: physics, observations, rewards, metrics and resets), on 1 and 2 threads.
//!
//! `cargo bench -p vg-env --bench pool`. One iteration is one control step of all 64
//! environments, with uniform random actions of ±4 rad/s (the anchor's `random` scenario) on the
//! bundled settings and the project's sphere grasp. These track our own changes; the ratio
//! against MuJoCo comes from `vgrasp bench physics --mujoco DIR`, which measures both in the
//! same run, and the pool's scaling from the same command's `pool` figures.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use vg_env::{EnvConfig, EnvPool};
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::HandSpec;

fn pool_step(c: &mut Criterion) {
    let reference = keyframed(GraspKind::Sphere, 30.0, 3.0);
    let spec = HandSpec::default();
    let cfg = EnvConfig::default();
    for threads in [1usize, 2] {
        let mut pool = EnvPool::new(64, threads, &cfg, &spec, &reference).expect("the pool");
        pool.reset(Some(0));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
        let mut actions = vec![0.0f32; 64 * pool.act_dim()];
        c.bench_function(&format!("pool of 64: one step, {threads} thread(s)"), |b| {
            b.iter(|| {
                for a in actions.iter_mut() {
                    *a = rng.random_range(-4.0..4.0);
                }
                pool.step(&actions).expect("a pool step");
            })
        });
        assert!(
            pool.obs.iter().all(|o| o.is_finite()),
            "non-finite observations"
        );
    }
}

criterion_group!(benches, pool_step);
criterion_main!(benches);
