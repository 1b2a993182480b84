//! With one libtorch thread, the same seed gives bit-identical runs, whether the update runs on
//! one thread or two.

use vg_ppo::metrics::names;
use vg_ppo::{EnvDims, Ppo};

use crate::common::{PointMass, small_config};

fn run(seed: u64, update_threads: usize) -> (Vec<Vec<(String, u64)>>, Vec<u32>) {
    let mut env = PointMass::new(4);
    let cfg = vg_ppo::PpoConfig {
        num_steps: 64,
        num_minibatches: 4,
        update_threads,
        ..small_config()
    };
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), seed).unwrap();
    let metrics = (0..2)
        .map(|_| {
            let m = ppo.iterate(&mut env).unwrap();
            m.iter()
                .filter(|(n, _)| *n != names::SPS)
                .map(|(n, v)| (n.to_owned(), v.to_bits()))
                .collect()
        })
        .collect();
    let actions = ppo.act_deterministic(&[0.3, -0.2, -1.0, 1.0]).unwrap();
    (metrics, actions.iter().map(|a| a.to_bits()).collect())
}

#[test]
fn same_seed_same_metrics_bits() {
    let a = run(11, 1);
    let b = run(11, 1);
    assert_eq!(a, b);
    assert!(a.0[1].iter().any(|(n, _)| n == names::POLICY_LOSS));
    let c = run(12, 1);
    assert_ne!(a.0, c.0, "another seed should give another run");
}

/// `update-threads = 2` differentiates the critic's loss on a second thread: the same
/// gradients, so the same run to the bit (metrics, value loss included, and the final policy).
#[test]
fn two_update_threads_give_the_same_bits() {
    let one = run(11, 1);
    let two = run(11, 2);
    assert_eq!(one, two);
    assert!(two.0[1].iter().any(|(n, _)| n == names::VALUE_LOSS));
}

#[test]
fn update_threads_other_than_one_or_two_are_refused() {
    for n in [0, 3] {
        let cfg = vg_ppo::PpoConfig {
            update_threads: n,
            ..small_config()
        };
        let e = Ppo::new(cfg, EnvDims::of(&PointMass::new(4)), 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("`update-threads`"), "{n}: {e}");
    }
}
