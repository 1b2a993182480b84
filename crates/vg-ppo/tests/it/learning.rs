//! PPO learns the point mass within a short, fixed budget.

use std::time::Instant;

use vg_ppo::metrics::names;
use vg_ppo::{EnvDims, Ppo};

use crate::common::{PointMass, small_config};

#[test]
fn episodic_return_rises_on_point_mass() {
    let t0 = Instant::now();
    let mut env = PointMass::new(8);
    let cfg = small_config();
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 1).unwrap();
    let mut returns = Vec::new();
    while !ppo.is_finished() {
        let m = ppo.iterate(&mut env).unwrap();
        returns.push(m.get(names::EPISODIC_RETURN).unwrap());
        for (name, v) in m.iter() {
            assert!(v.is_finite(), "{name} = {v}");
        }
        assert!(m.get("reward/distance").is_some());
    }
    let first = returns[..3].iter().sum::<f64>() / 3.0;
    let last = returns[returns.len() - 3..].iter().sum::<f64>() / 3.0;
    eprintln!(
        "point mass: return {first:.2} -> {last:.2} in {} iterations, {:.1} s: {returns:.1?}",
        returns.len(),
        t0.elapsed().as_secs_f64()
    );
    assert!(first < -8.0, "the untrained policy should be poor: {first}");
    assert!(
        last > -4.0,
        "PPO should have learned to reach the target: {returns:?}"
    );
    // The deterministic policy drives the mass towards the target.
    let a = ppo.act_deterministic(&[-0.5, 0.5, 0.5, -0.5]).unwrap();
    assert!(a[0] > 0.3 && a[1] < -0.3, "{a:?}");
}

#[test]
fn sigmoid_and_relu_networks_train() {
    // the paper's sigmoid and relu learn the point mass too, not only tanh: the return rises
    // over the same budget as the tanh test's
    for act in [vg_ppo::Activation::Sigmoid, vg_ppo::Activation::Relu] {
        let mut env = PointMass::new(8);
        let cfg = vg_ppo::PpoConfig {
            activation: act,
            target_kl: Some(0.05),
            ..small_config()
        };
        let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 3).unwrap();
        let mut returns = Vec::new();
        while !ppo.is_finished() {
            let m = ppo.iterate(&mut env).unwrap();
            assert!(m.get(names::APPROX_KL).unwrap().is_finite());
            assert!(m.get(names::UPDATE_EPOCHS).unwrap() >= 1.0);
            returns.push(m.get(names::EPISODIC_RETURN).unwrap());
        }
        let first = returns[..3].iter().sum::<f64>() / 3.0;
        let last = returns[returns.len() - 3..].iter().sum::<f64>() / 3.0;
        assert!(
            last > first + 3.0,
            "{act:?}: the return should rise: {returns:.1?}"
        );
    }
}
