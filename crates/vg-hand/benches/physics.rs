//! Criterion benchmarks of the hand's physics on the MuJoCo anchor scene ([`vg_hand::anchor`]).
//!
//! `cargo bench -p vg-hand --bench physics`. One iteration is one control period (1/30 s: one
//! physics step at the default dt). These are for tracking our own changes; the ratio against MuJoCo comes from
//! `vgrasp bench physics --mujoco DIR`, which measures both in the same run.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use vg_hand::SimConfig;
use vg_hand::anchor::{AnchorScene, EPISODE_CONTROL_STEPS, keep_closing};

fn closed(c: &mut Criterion) {
    let mut scene = AnchorScene::closed(SimConfig::default()).expect("anchor scene");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
    c.bench_function("anchor closed: control period", |b| {
        b.iter(|| {
            let noise = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
            scene.control_step(&keep_closing(&noise));
        })
    });
    assert_eq!(scene.tips_in_contact(), 5, "the closed grasp fell apart");
}

fn random(c: &mut Criterion) {
    let mut scene = AnchorScene::new(SimConfig::default()).expect("anchor scene");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
    let mut n = 0usize;
    c.bench_function("anchor random: control period", |b| {
        b.iter(|| {
            if n > 0 && n.is_multiple_of(EPISODE_CONTROL_STEPS) {
                scene = AnchorScene::new(SimConfig::default()).expect("anchor scene");
            }
            n += 1;
            let t: [f64; 20] = std::array::from_fn(|_| rng.random_range(-4.0..4.0));
            scene.control_step(&t);
        })
    });
    assert!(scene.sim().is_finite());
}

criterion_group!(benches, closed, random);
criterion_main!(benches);
