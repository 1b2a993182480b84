//! The bundled policy's outputs on observations from one of its own episodes, kept in
//! `crates/vg-py/tests/data/policy_golden.json`: the PyTorch module and the ONNX file that the
//! Python package makes from a `policy.json` are checked against it there (to 1e-5), and this
//! test keeps the file equal to what the Rust policy computes now. `VGRASP_BLESS=1` rewrites it.

use std::cell::RefCell;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use vg_env::{GraspEnv, ObjectKind};
use vg_train::{Driver, bundled, hand_spec, load_policy, run_episode};

#[derive(Serialize, Deserialize, PartialEq, Debug)]
#[serde(deny_unknown_fields)]
struct Golden {
    /// What the file is and how it is made.
    about: String,
    /// The policy the actions come from (repository path).
    policy: String,
    /// Raw observations, one row each.
    obs: Vec<Vec<f32>>,
    /// `vg_ppo::Policy::act_deterministic` of each row.
    actions: Vec<Vec<f32>>,
}

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../vg-py/tests/data/policy_golden.json")
}

/// Observations of a seeded episode on a λ 0.75 sphere (every 5th step, 16 rows), then the same
/// rows pushed far out of the training distribution, so that the observation clip is exercised.
fn observations() -> Vec<Vec<f32>> {
    let loaded = load_policy(None, None).expect("the bundled policy");
    let reference = bundled::reference().expect("the bundled reference");
    let mut env = GraspEnv::new(
        loaded.config.env.clone(),
        hand_spec(&loaded.config.hand).expect("the bundled hand"),
        &reference.motion,
    )
    .expect("the bundled environment");
    env.set_object(ObjectKind::Sphere, 0.75).expect("a sphere");
    let seen = RefCell::new(Vec::new());
    let act = |obs: &[f32]| {
        seen.borrow_mut().push(obs.to_vec());
        loaded
            .policy
            .act_deterministic(obs)
            .map_err(|e| anyhow::anyhow!("{e}"))
    };
    run_episode(&mut env, &Driver::Controller(&act), 7, false).expect("an episode");
    let mut rows: Vec<Vec<f32>> = seen.into_inner().into_iter().step_by(5).take(16).collect();
    assert_eq!(rows.len(), 16, "a shorter episode than expected");
    let far: Vec<Vec<f32>> = rows
        .iter()
        .enumerate()
        .map(|(k, r)| r.iter().map(|v| v * 40.0 - (k as f32 - 8.0)).collect())
        .collect();
    rows.extend(far);
    rows
}

#[test]
fn the_python_golden_file_holds_what_the_rust_policy_computes() {
    let loaded = load_policy(None, None).expect("the bundled policy");
    let obs = observations();
    let actions = obs
        .iter()
        .map(|o| loaded.policy.act_deterministic(o).expect("actions"))
        .collect();
    let now = Golden {
        about: "Raw observations and the bundled policy's deterministic actions for them \
                (vg_ppo::Policy::act_deterministic), written by \
                crates/vg-train/tests/policy_golden.rs (VGRASP_BLESS=1 rewrites it)"
            .into(),
        policy: bundled::POLICY_PATH.into(),
        obs,
        actions,
    };
    let path = golden_path();
    if std::env::var_os("VGRASP_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_string(&now).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run VGRASP_BLESS=1 cargo test -p vg-train --test policy_golden",
            path.display()
        )
    });
    let kept: Golden = serde_json::from_str(&text).expect("the golden file parses");
    assert_eq!(kept.obs.len(), now.obs.len());
    for (k, ((a, b), (oa, ob))) in kept
        .actions
        .iter()
        .zip(&now.actions)
        .zip(kept.obs.iter().zip(&now.obs))
        .enumerate()
    {
        assert_eq!(
            oa, ob,
            "row {k}: the episode's observation changed; rebless the golden file"
        );
        assert_eq!(
            a, b,
            "row {k}: the policy's actions changed; rebless the golden file"
        );
    }
    // the far rows must reach the clip, or the file would not test it
    let clip = loaded.policy.config().clip_obs;
    let mean = &loaded.policy.obs_rms().mean;
    let var = &loaded.policy.obs_rms().var;
    let clipped = now.obs[16..]
        .iter()
        .flat_map(|r| r.iter().enumerate())
        .filter(|(d, v)| ((f64::from(**v) - mean[*d]) / (var[*d] + 1e-8).sqrt()).abs() > clip)
        .count();
    assert!(
        clipped > 100,
        "only {clipped} clipped values in the far rows"
    );
}
