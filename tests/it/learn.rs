//! `vgrasp train`, `vgrasp eval` and `vgrasp bench physics` smoke runs (issues 3 and 4).

use crate::{fails, ok, root};

#[test]
fn train_then_eval_a_tiny_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "train", "--steps", "1440", "--agents", "8", "--seed", "3", "--out", "run",
        ],
    );
    for f in [
        "config.toml",
        "metrics.csv",
        "policy.json",
        "checkpoint.json",
    ] {
        assert!(d.join("run").join(f).is_file(), "{f} is written");
    }
    let csv = std::fs::read_to_string(d.join("run/metrics.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "charts/SPS",
        "charts/episodic_return",
        "losses/approx_kl",
        "reward/rot",
        "eval/sim",
        "eval/eta",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    assert_eq!(
        csv.lines().count(),
        3,
        "a header and one row per update (1440 = 2 x 8 x 90)"
    );
    let out = crate::vgrasp(
        d,
        &[
            "eval",
            "--run",
            "run",
            "--lambda",
            "0.3",
            "--episodes",
            "2",
            "--json",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["object"], "sphere");
    assert_eq!(v["lambda"], 0.3);
    assert_eq!(v["episodes"], 2);
    for k in ["sim", "eta", "hold_success"] {
        let x = v[k].as_f64().unwrap();
        assert!(x.is_finite() && x >= 0.0, "{k} = {x}");
    }
    assert!(v["sim"].as_f64().unwrap() <= 1.0);
}

#[test]
fn eval_rejects_bad_policies() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = fails(d, &["eval", "--policy", "missing.json"]);
    assert!(err.contains("missing.json"), "{err}");
    std::fs::write(d.join("corrupt.json"), "{\"format\": ").unwrap();
    let err = fails(d, &["eval", "--policy", "corrupt.json"]);
    assert!(err.contains("corrupt.json"), "{err}");
    let reference = root().join("assets/motions/pinch.keypoints.json");
    let err = fails(
        d,
        &[
            "eval",
            "--policy",
            "corrupt.json",
            "--reference",
            reference.to_str().unwrap(),
        ],
    );
    assert!(
        err.contains("corrupt.json") || err.contains("pinch.keypoints.json"),
        "{err}"
    );
}

#[test]
fn bench_physics_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::vgrasp(
        dir.path(),
        &[
            "bench",
            "physics",
            "--scenario",
            "random",
            "--seconds",
            "0.2",
            "--agents",
            "4",
            "--json",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["scenario"], "random");
    assert!(v["physics_steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(v["pool_steps_per_second"]["1"].as_f64().unwrap() > 0.0);
    assert!(v["pool_steps_per_second"]["2"].as_f64().unwrap() > 0.0);
    assert!((v["dt"].as_f64().unwrap() - 1.0 / 120.0).abs() < 1e-12);
}
