//! GAE, Gaussian, PPO loss and running statistics against `tests/golden.json`, written by
//! `tests/gen_golden.py` (PyTorch/NumPy, float64).

use serde_json::Value;
use tch::{Kind, Tensor};
use vg_ppo::gae::{GaeInput, compute_gae};
use vg_ppo::loss::{LossCoefs, LossInputs, gaussian_entropy, gaussian_log_prob, ppo_loss};
use vg_ppo::normalize::{RewardScaler, RunningMeanStd};

const TOL: f64 = 1e-5;

fn golden() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn bools(v: &Value) -> Vec<bool> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_bool().unwrap())
        .collect()
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn close(what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= TOL, "{what}[{k}]: got {g}, want {w}");
    }
}

fn tensor_f64(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).reshape([-1])).unwrap()
}

#[test]
fn gae_matches_python_with_truncation_bootstrap_and_mask() {
    let g = &golden()["gae"];
    let n = g["num_envs"].as_u64().unwrap() as usize;
    let rewards = f32s(&g["rewards"]);
    let len = rewards.len();
    let (mut adv, mut ret) = (vec![0.0; len], vec![0.0; len]);
    compute_gae(
        &GaeInput {
            num_envs: n,
            rewards: &rewards,
            values: &f32s(&g["values"]),
            terminated: &bools(&g["terminated"]),
            truncated: &bools(&g["truncated"]),
            final_values: &f32s(&g["final_values"]),
            mask: &bools(&g["mask"]),
            last_values: &f32s(&g["last_values"]),
        },
        num(&g["gamma"]),
        num(&g["gae_lambda"]),
        &mut adv,
        &mut ret,
    );
    let want = |k: &str| f32s(&g[k]).into_iter().map(f64::from).collect::<Vec<_>>();
    close(
        "advantages",
        &adv.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        &want("advantages"),
    );
    close(
        "returns",
        &ret.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        &want("returns"),
    );
}

#[test]
fn gaussian_and_clipped_loss_match_python() {
    let g = &golden()["loss"];
    let b = g["batch"].as_i64().unwrap();
    let a = g["act_dim"].as_i64().unwrap();
    let t = |k: &str| Tensor::from_slice(&f32s(&g[k]));
    let mean = t("mean").view([b, a]);
    let log_std = t("log_std");
    let actions = t("actions").view([b, a]);
    let logp = gaussian_log_prob(&mean, &log_std, &actions);
    let ent = gaussian_entropy(&log_std, b);
    let want = |k: &str| f32s(&g[k]).into_iter().map(f64::from).collect::<Vec<_>>();
    close("new_log_prob", &tensor_f64(&logp), &want("new_log_prob"));
    close("entropy", &tensor_f64(&ent), &want("entropy"));
    for case in g["cases"].as_array().unwrap() {
        let coefs = LossCoefs {
            clip_coef: num(&g["clip_coef"]),
            clip_vloss: case["clip_vloss"].as_bool().unwrap(),
            ent_coef: num(&g["ent_coef"]),
            vf_coef: num(&g["vf_coef"]),
            norm_adv: case["norm_adv"].as_bool().unwrap(),
        };
        let l = ppo_loss(
            &LossInputs {
                new_log_prob: &logp,
                old_log_prob: &t("old_log_prob"),
                entropy: &ent,
                new_value: &t("new_values"),
                old_value: &t("old_values"),
                advantages: &t("advantages"),
                returns: &t("returns"),
            },
            &coefs,
        );
        let got = [
            l.policy_loss,
            l.value_loss,
            l.entropy,
            l.old_approx_kl,
            l.approx_kl,
            l.clipfrac,
            l.total.double_value(&[]),
        ];
        let keys = [
            "policy_loss",
            "value_loss",
            "entropy",
            "old_approx_kl",
            "approx_kl",
            "clipfrac",
            "loss",
        ];
        let want: Vec<f64> = keys.iter().map(|k| num(&case[*k])).collect();
        close(&format!("loss {coefs:?}"), &got, &want);
    }
}

#[test]
fn loss_gradient_flows_to_inputs() {
    let v = Tensor::from_slice(&[0.5f32, -0.5, 1.0]).set_requires_grad(true);
    let z = Tensor::zeros([3], (Kind::Float, tch::Device::Cpu));
    let adv = Tensor::from_slice(&[1.0f32, -1.0, 0.5]);
    let l = ppo_loss(
        &LossInputs {
            new_log_prob: &z,
            old_log_prob: &z,
            entropy: &z,
            new_value: &v,
            old_value: &z,
            advantages: &adv,
            returns: &z,
        },
        &LossCoefs {
            clip_coef: 0.2,
            clip_vloss: false,
            ent_coef: 0.0,
            vf_coef: 1.0,
            norm_adv: true,
        },
    );
    l.total.backward();
    // d/dv 0.5 mean(v²) = v / 3.
    close(
        "grad",
        &tensor_f64(&v.grad()),
        &[0.5 / 3.0, -0.5 / 3.0, 1.0 / 3.0],
    );
}

#[test]
fn running_stats_and_reward_scaling_match_python() {
    let g = &golden()["normalize"];
    let n = g["num_envs"].as_u64().unwrap() as usize;
    let d = g["obs_dim"].as_u64().unwrap() as usize;
    let steps = g["steps"].as_u64().unwrap() as usize;
    let clip = num(&g["clip"]);
    let obs = f32s(&g["obs"]);
    let mut rms = RunningMeanStd::new(d);
    let mut normed = vec![0.0f32; obs.len()];
    for t in 0..steps {
        let rows = &obs[t * n * d..(t + 1) * n * d];
        rms.update_rows(rows, |_| true);
        rms.normalize(rows, clip, &mut normed[t * n * d..(t + 1) * n * d]);
    }
    let want = |k: &str| g[k].as_array().unwrap().iter().map(num).collect::<Vec<_>>();
    close(
        "normalized_obs",
        &normed.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        &want("normalized_obs"),
    );
    close("obs_mean", &rms.mean, &want("obs_mean"));
    close("obs_var", &rms.var, &want("obs_var"));
    close("obs_count", &[rms.count], &[num(&g["obs_count"])]);

    let rewards = f32s(&g["rewards"]);
    let done = bools(&g["done"]);
    let mut scaler = RewardScaler::new(n, num(&g["gamma"]), clip);
    let mut scaled = rewards.clone();
    for t in 0..steps {
        scaler.scale(
            &mut scaled[t * n..(t + 1) * n],
            &done[t * n..(t + 1) * n],
            &vec![true; n],
        );
    }
    close(
        "scaled_rewards",
        &scaled.iter().map(|&x| f64::from(x)).collect::<Vec<_>>(),
        &want("scaled_rewards"),
    );
    close("return_var", &scaler.rms.var, &[num(&g["return_var"])]);
}
