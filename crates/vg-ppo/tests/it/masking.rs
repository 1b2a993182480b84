//! Non-finite observations and rewards are masked and counted, never trained on.

use vg_ppo::metrics::names;
use vg_ppo::{EnvDims, EnvError, Ppo, PpoError, StepBatch, VecEnv};

use crate::common::{Faulty, PointMass, small_config};

#[test]
fn nan_transitions_are_masked_and_counted() {
    let mut env = Faulty {
        inner: PointMass::new(4),
        every: 7,
        steps: 0,
    };
    let cfg = vg_ppo::PpoConfig {
        num_steps: 64,
        num_minibatches: 4,
        ..small_config()
    };
    let mut ppo = Ppo::new(cfg, EnvDims::of(&env), 2).unwrap();
    let mut masked = 0.0;
    for _ in 0..3 {
        let m = ppo.iterate(&mut env).unwrap();
        masked += m.get(names::MASKED_TRANSITIONS).unwrap();
        for (name, v) in m.iter() {
            assert!(v.is_finite(), "{name} = {v}");
        }
        assert_eq!(m.get(names::SKIPPED_MINIBATCHES), Some(0.0));
    }
    // 192 steps. Env 0: a NaN reward every 7th step (27 transitions). Env 1: a NaN final
    // observation every 21st (9), and an infinite next observation every 35th, which masks
    // both the transition that ends in it and the one that starts from it (2 x 5), except at
    // step 105, where the episode also terminated, so the final observation was read instead.
    assert_eq!(masked, 27.0 + 9.0 + 2.0 * 5.0 - 1.0);
    assert!(ppo.policy().obs_rms().is_valid());
    let a = ppo.act_deterministic(&[f32::NAN, 0.0]).unwrap();
    assert!(a[0].is_finite());
    // The weights stay finite: loading checks that.
    let dir = tempfile::tempdir().unwrap();
    ppo.save(dir.path().join("p.json")).unwrap();
    vg_ppo::Policy::load(dir.path().join("p.json")).unwrap();
}

/// An env that fills its buffers wrongly, or fails.
struct Broken {
    fail: bool,
}

impl VecEnv for Broken {
    fn num_envs(&self) -> usize {
        2
    }
    fn obs_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        obs.fill(0.0);
        Ok(())
    }
    fn step(&mut self, _actions: &[f32], out: &mut StepBatch) -> Result<(), EnvError> {
        if self.fail {
            return Err("physics exploded".into());
        }
        out.rewards.push(0.0);
        Ok(())
    }
}

#[test]
fn env_contract_violations_are_errors() {
    let cfg = vg_ppo::PpoConfig {
        num_steps: 4,
        num_minibatches: 2,
        ..small_config()
    };
    let mut env = Broken { fail: false };
    let mut ppo = Ppo::new(cfg.clone(), EnvDims::of(&env), 0).unwrap();
    let e = ppo.collect(&mut env).unwrap_err();
    assert!(
        matches!(
            e,
            PpoError::Shape {
                what: "StepBatch::rewards",
                ..
            }
        ),
        "{e:?}"
    );
    let mut env = Broken { fail: true };
    let mut ppo = Ppo::new(cfg.clone(), EnvDims::of(&env), 0).unwrap();
    let e = ppo.collect(&mut env).unwrap_err();
    assert!(matches!(e, PpoError::Env { .. }), "{e:?}");
    assert!(matches!(ppo.update(), Err(PpoError::NoRollout)));
    let mut other = PointMass::new(3);
    let e = ppo.collect(&mut other).unwrap_err();
    assert!(matches!(e, PpoError::Shape { .. }), "{e:?}");
}
