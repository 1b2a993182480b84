//! `vgrasp train`, `vgrasp eval` and `vgrasp bench physics` smoke runs (issues 3 and 4).

use crate::{fails, ok, root};

#[test]
fn train_then_eval_a_tiny_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = ok(
        d,
        &[
            "train",
            "--steps",
            "1440",
            "--agents",
            "8",
            "--seed",
            "3",
            "--out",
            "run",
            "--record",
            "eval.mcap",
        ],
    );
    for f in [
        "config.toml",
        "metrics.csv",
        "policy.json",
        "checkpoint.json",
        "curves.png",
    ] {
        assert!(d.join("run").join(f).is_file(), "{f} is written");
    }
    let mcap = std::fs::read(d.join("eval.mcap")).unwrap();
    assert!(mcap.starts_with(b"\x89MCAP0\r\n"), "an MCAP file");
    let csv = std::fs::read_to_string(d.join("run/metrics.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "charts/SPS",
        "charts/episodic_return",
        "losses/approx_kl",
        "reward/rot",
        "eval/sim",
        "eval/eta",
        "target/sim",
        "target/eta",
        "target/met",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    assert_eq!(
        csv.lines().count(),
        3,
        "a header and one row per update (1440 = 2 x 8 x 90)"
    );
    // the target check runs every 5 iterations and on the last: not on the first of two
    let target_sim = header.split(',').position(|c| c == "target/sim").unwrap();
    let cell = |row: usize| -> f64 {
        let line = csv.lines().nth(row).unwrap();
        line.split(',').nth(target_sim).unwrap().parse().unwrap()
    };
    assert!(cell(1).is_nan(), "no check on iteration 1");
    assert!(
        (0.0..=1.0).contains(&cell(2)),
        "checked on the last iteration"
    );
    assert!(
        err.contains("target (sphere λ 0.75, no placement noise: Sim ≥ 86%, η ≤ 1.5%)")
            && (err.contains("first met at step") || err.contains("not met; the last check")),
        "{err}"
    );
    let v = crate::ok_json(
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
    assert_eq!(v["object"], "sphere");
    assert_eq!(v["lambda"], 0.3);
    assert_eq!(v["episodes"], 2);
    for k in ["sim", "grasp_rate", "hold_success"] {
        let x = v[k].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&x), "{k} = {x}");
    }
    // η is null exactly when no episode grasped (all five tips in contact at once)
    assert_eq!(
        v["eta"].is_null(),
        v["grasp_rate"].as_f64().unwrap() == 0.0,
        "{v}"
    );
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
    // the policy is read first: its error is the one reported
    assert!(err.contains("corrupt.json"), "{err}");
    // a good policy with a file that is not a reference motion names that file
    let err = fails(d, &["eval", "--reference", reference.to_str().unwrap()]);
    assert!(err.contains("pinch.keypoints.json"), "{err}");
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
    assert!((v["dt"].as_f64().unwrap() - 1.0 / 30.0).abs() < 1e-12);
    assert_eq!(v["solver"], serde_json::json!([4, 4]));
    assert!((v["prediction_distance"].as_f64().unwrap() - 0.006).abs() < 1e-12);
    assert!((v["soft_ccd_prediction"].as_f64().unwrap() - 0.03).abs() < 1e-12);
    assert_eq!(v["friction_in_bias_pass"], true);
    let a = &v["accuracy"];
    assert!(
        a["sphere_drift_mm"].is_null(),
        "no held sphere in the random scene: {a}"
    );
    assert!(a["max_penetration_mm"].as_f64().unwrap() >= 0.0, "{a}");
    let limit = v["max_limit_violation_deg"].as_f64().unwrap();
    assert!((0.0..90.0).contains(&limit), "limit violation {limit}");
    let sim = v["sim_seconds_per_second"].as_f64().unwrap();
    let steps = v["physics_steps_per_second"].as_f64().unwrap();
    assert!((sim - steps / 30.0).abs() < 1e-6 * sim);

    // another dt: the steps per control period follow it; one past the period is refused
    let out = crate::vgrasp(
        dir.path(),
        &[
            "bench",
            "physics",
            "--scenario",
            "open",
            "--seconds",
            "0.1",
            "--agents",
            "2",
            "--dt",
            "0.016666666666666666",
            "--solver-iterations",
            "2",
            "--pgs-iterations",
            "2",
            "--prediction-distance",
            "0.002",
            "--soft-ccd-prediction",
            "0",
            "--friction-in-bias-pass",
            "false",
            "--json",
        ],
    );
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((v["dt"].as_f64().unwrap() - 1.0 / 60.0).abs() < 1e-12);
    assert_eq!(v["solver"], serde_json::json!([2, 2]));
    assert!((v["prediction_distance"].as_f64().unwrap() - 0.002).abs() < 1e-12);
    assert_eq!(v["soft_ccd_prediction"].as_f64(), Some(0.0));
    assert_eq!(v["friction_in_bias_pass"], false);
    // bad values are refused, naming the option
    for (arg, name) in [
        ("--dt=0.05", "--dt"),
        ("--prediction-distance=-0.001", "--prediction-distance"),
        ("--soft-ccd-prediction=-0.01", "--soft-ccd-prediction"),
    ] {
        let out = crate::vgrasp(dir.path(), &["bench", "physics", arg]);
        assert!(!out.status.success(), "{arg} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(name), "{arg}: {err}");
    }
}

/// `bench physics --mujoco` alternates with one MuJoCo process speaking
/// `python/mujoco_slices.py`'s protocol; here the anchor folder is a stand-in whose loops report
/// fixed rates, so the ratios are known: MuJoCo 1000 steps/s at dt 0.01 is 10 simulated seconds
/// per second, and every pair's ratio is ours / 30 / 10.
#[test]
fn bench_physics_alternates_with_one_mujoco_process() {
    let dir = tempfile::tempdir().unwrap();
    let anchor = stand_in_anchor(dir.path());
    let fake = |scenario_check: &str| {
        format!(
            "import time\n\
             class _Opt: timestep = 0.01\n\
             class _Model: opt = _Opt()\n\
             def load(integrator=None): return _Model()\n\
             def make_scenario(m, name):\n    {scenario_check}\n    return None, None\n\
             def run_rollout(m, state, ctrls, seconds, n, nthread=1):\n    time.sleep(seconds); return 1000.0\n\
             def run_single(m, state, ctrls, seconds):\n    time.sleep(seconds); return 500.0\n\
             def accuracy(m, scenario, state, ctrls, sim_seconds):\n    \
             return dict(max_penetration_mm=1.5, mean_penetration_mm=0.5, max_limit_violation_deg=0.25, \
             sphere_drift_mm=sim_seconds, mean_tips_in_contact=4.5)\n"
        )
    };
    std::fs::write(
        anchor.join("bench_physics.py"),
        fake("assert name == 'contact', name"),
    )
    .unwrap();
    let python = anchor_python();
    let anchor_arg = anchor.to_string_lossy().to_string();
    let args = [
        "bench",
        "physics",
        "--seconds",
        "0.1",
        "--repeats",
        "3",
        "--agents",
        "2",
        "--mujoco",
        &anchor_arg,
        "--python",
        &python,
        "--json",
    ];
    let out = crate::vgrasp(dir.path(), &args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mj = &v["mujoco"];
    assert_eq!(mj["physics_steps_per_second"].as_f64(), Some(1000.0));
    assert_eq!(mj["single_steps_per_second"].as_f64(), Some(500.0));
    assert_eq!(mj["dt"].as_f64(), Some(0.01));
    assert!((mj["sim_seconds_per_second"].as_f64().unwrap() - 10.0).abs() < 1e-9);
    let pairs: Vec<f64> = mj["pair_ratios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .collect();
    assert_eq!(pairs.len(), 3, "one ratio per pair");
    assert!(pairs.windows(2).all(|w| w[0] <= w[1]), "sorted: {pairs:?}");
    let ratio = mj["ratio"].as_f64().unwrap();
    assert_eq!(ratio, pairs[1], "the median pair");
    // both engines' accuracy over the same simulated time, side by side
    let (a, b) = (&v["accuracy"], &mj["accuracy"]);
    assert_eq!(b["sphere_drift_mm"].as_f64(), Some(30.0), "{b}");
    assert_eq!(b["max_limit_violation_deg"].as_f64(), Some(0.25), "{b}");
    let drift = a["sphere_drift_mm"].as_f64().unwrap();
    assert!(
        (0.0..10.0).contains(&drift),
        "our closed grasp's drift {drift} mm"
    );
    let tips = a["mean_tips_in_contact"].as_f64().unwrap();
    assert!(
        tips > 4.0,
        "our closed grasp keeps its tips on the sphere: {tips}"
    );
    let ours = v["physics_steps_per_second"].as_f64().unwrap();
    assert!(
        (ratio - ours / 30.0 / 10.0).abs() < 1e-9 * ratio,
        "ratio {ratio} against ours {ours}"
    );

    // a MuJoCo side that fails is an error that carries its own message
    std::fs::write(
        anchor.join("bench_physics.py"),
        fake("raise RuntimeError('no such scenario here')"),
    )
    .unwrap();
    let err = crate::fails(dir.path(), &args);
    assert!(err.contains("no such scenario here"), "{err}");
}

/// An empty stand-in for the MuJoCo anchor folder (`dir/anchor`, with a placeholder
/// `hand.xml`); each test writes the anchor scripts it fakes.
fn stand_in_anchor(dir: &std::path::Path) -> std::path::PathBuf {
    let anchor = dir.join("anchor");
    std::fs::create_dir(&anchor).unwrap();
    std::fs::write(anchor.join("hand.xml"), "<mujoco/>").unwrap();
    anchor
}

/// The Python that runs a stand-in anchor's scripts: the set-up's, else `python3`.
fn anchor_python() -> String {
    let venv = root().join(".venv/bin/python");
    if venv.is_file() {
        venv.to_string_lossy().to_string()
    } else {
        "python3".to_string()
    }
}

fn metrics_steps(path: &std::path::Path) -> Vec<f64> {
    let csv = std::fs::read_to_string(path).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "charts/global_step")
        .unwrap();
    lines
        .map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap())
        .collect()
}

#[test]
fn ctrl_c_saves_a_checkpoint_and_resume_finishes_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 20 updates of 8 x 90 steps: long enough to interrupt after the first
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_vgrasp"))
        .args(["train", "--steps", "14400", "--agents", "8", "--seed", "3"])
        .args(["--out", "run", "--quiet"])
        .current_dir(d)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let ckpt = d.join("run/checkpoint.json");
    let t0 = std::time::Instant::now();
    while !ckpt.is_file() {
        assert!(t0.elapsed().as_secs() < 300, "no checkpoint after 300 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "says how to continue: {err}");
    assert!(
        !d.join("run/policy.json").exists(),
        "an interrupted run has no final policy"
    );
    assert!(
        d.join("run/curves.png").is_file(),
        "curves are drawn on interrupt too"
    );
    let before = metrics_steps(&d.join("run/metrics.csv"));
    assert!(!before.is_empty() && before.len() < 20, "{before:?}");
    // a resumed run refuses other settings
    let e = fails(d, &["train", "--out", "run", "--resume", "--seed", "4"]);
    assert!(e.contains("--resume"), "{e}");
    // it continues where it stopped and finishes the budget
    ok(d, &["train", "--out", "run", "--resume"]);
    assert!(d.join("run/policy.json").is_file());
    let after = metrics_steps(&d.join("run/metrics.csv"));
    assert_eq!(after.len(), 20, "one row per update over both sessions");
    assert_eq!(&after[..before.len()], &before[..]);
    assert!(after.windows(2).all(|w| w[1] - w[0] == 720.0), "{after:?}");
    assert_eq!(*after.last().unwrap(), 14400.0);
    // nothing to resume from is a clear error
    let e = fails(d, &["train", "--out", "other", "--resume"]);
    assert!(e.contains("checkpoint"), "{e}");
}

#[test]
fn eval_baseline_and_jitter_make_different_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["eval", "--baseline", "--episodes", "3", "--json"];
        args.extend_from_slice(extra);
        let out = crate::vgrasp(d, &args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let v = run(&["--lambda", "0.3"]);
    assert_eq!(v["policy"], "baseline: reference feedforward");
    // a small sphere leaves the reference free: its playback is the reference
    assert!(v["sim"].as_f64().unwrap() > 0.95, "{v}");
    // ... and never closes on the 2.4 cm sphere: no episode grasps, so no η (not the last
    // step's distance, which once read as "η met")
    assert_eq!(v["grasp_rate"], 0.0, "{v}");
    assert!(v["eta"].is_null(), "{v}");
    let eps = v["per_episode"].as_array().unwrap();
    assert!(
        eps.iter()
            .all(|e| e["eta"].is_null() && e["grasped"] == false)
    );
    let returns: Vec<f64> = eps
        .iter()
        .map(|e| e["episode_return"].as_f64().unwrap())
        .collect();
    assert!(
        returns[0] != returns[1] || returns[1] != returns[2],
        "jitter moves the object: {returns:?}"
    );
    let v = run(&["--lambda", "0.3", "--jitter", "0"]);
    let eps = v["per_episode"].as_array().unwrap();
    assert_eq!(eps[0], eps[1], "no jitter, identical episodes");
}

#[test]
fn experiment_paper_writes_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let policy = root().join("assets/policy/sphere.json");
    ok(
        d,
        &[
            "experiment",
            "paper",
            "--policy",
            policy.to_str().unwrap(),
            "--no-ablation",
            "--episodes",
            "1",
            "--out",
            "paper",
            "--object",
            root().join("assets/objects/bottle.obj").to_str().unwrap(),
        ],
    );
    let md = std::fs::read_to_string(d.join("paper/results.md")).unwrap();
    for s in [
        "Table 3",
        "Table 4",
        "Fig. 13",
        "86.24%",
        "76.10%",
        "irregular",
        // what the bundled policy learnt from, and that it neither sees the offset nor moves
        "trained on spheres at λ 0.5-1.",
        "the policy does not observe the offset",
        // a mesh object's row in the shape table
        "bottle (mesh)",
    ] {
        assert!(md.contains(s), "{s} in the report");
    }
    assert_eq!(
        serde_json::from_slice::<serde_json::Value>(
            &std::fs::read(d.join("paper/results.json")).unwrap()
        )
        .unwrap()["learned_wrist"],
        false
    );
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("paper/results.json")).unwrap()).unwrap();
    assert_eq!(v["shape"].as_array().unwrap().len(), 4);
    assert_eq!(v["size"].as_array().unwrap().len(), 3);
    assert_eq!(v["sweep"].as_array().unwrap().len(), 13);
    assert_eq!(v["retargeting"].as_array().unwrap().len(), 4);
    for f in ["size_sweep.png", "retargeting.png"] {
        let bytes = std::fs::read(d.join("paper").join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
    }
}

#[test]
fn plots_of_a_sweep_and_of_joint_angles() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "plot",
            "sweep",
            "--lambdas",
            "0.5:0.7:0.2",
            "--hands",
            "normal,long",
            "--episodes",
            "1",
            "-o",
            "s.svg",
        ],
    );
    let svg = std::fs::read_to_string(d.join("s.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("hold success"));
    assert!(d.join("s.hands.svg").is_file());
    ok(d, &["plot", "joints", "-o", "j.png"]);
    assert_eq!(&std::fs::read(d.join("j.png")).unwrap()[1..4], b"PNG");
    let e = fails(d, &["plot", "joints", "-o", "j.jpg"]);
    assert!(e.contains("j.jpg"), "{e}");
    let e = fails(
        d,
        &["plot", "sweep", "--lambdas", "1:0.5:0.1", "-o", "x.png"],
    );
    assert!(e.contains("--lambdas"), "{e}");
    assert!(!d.join("x.png").exists() && !d.join("j.jpg").exists());
}

#[test]
fn bench_train_reports_our_throughput() {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::vgrasp(
        dir.path(),
        &[
            "bench", "train", "--steps", "1440", "--agents", "8", "--json",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["ours_env_steps_per_second"].as_f64().unwrap() > 0.0);
    assert!(v["ours_steps"].as_u64().unwrap() >= 1440);
    assert!(v["ratio"].is_null(), "no SB3 run without --sb3");
    // the environments' share of the rollouts is part of them
    let (env, rollout) = (
        v["env_step_seconds"].as_f64().unwrap(),
        v["rollout_seconds"].as_f64().unwrap(),
    );
    assert!(
        0.0 < env && env <= rollout,
        "env {env} s of rollouts {rollout} s"
    );
}

/// `bench train --sb3` runs the anchor's script in the same invocation and divides by its rate;
/// the script's own printing goes to stderr, so `--json` stays one JSON object on stdout.
#[test]
fn bench_train_against_a_stand_in_sb3_keeps_stdout_json() {
    let dir = tempfile::tempdir().unwrap();
    let anchor = stand_in_anchor(dir.path());
    std::fs::write(anchor.join("gym_env.py"), "").unwrap();
    std::fs::write(
        anchor.join("bench_sb3.py"),
        "import json, sys\n\
         a = sys.argv\n\
         assert a[1] == 'ppo' and a[a.index('--timesteps') + 1] == '2048', a\n\
         print('progress the anchor prints')\n\
         json.dump({'results': {'env_steps_per_s': 1000.0}}, open(a[a.index('--json') + 1], 'w'))\n",
    )
    .unwrap();
    let python = anchor_python();
    let out = crate::vgrasp(
        dir.path(),
        &[
            "bench",
            "train",
            "--steps",
            "1440",
            "--agents",
            "8",
            "--sb3",
            &anchor.to_string_lossy(),
            "--sb3-steps",
            "2048",
            "--python",
            &python,
            "--json",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("progress the anchor prints"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    let ours = v["ours_env_steps_per_second"].as_f64().unwrap();
    assert_eq!(v["sb3_env_steps_per_second"].as_f64(), Some(1000.0));
    assert!((v["ratio"].as_f64().unwrap() - ours / 1000.0).abs() < 1e-9);
}

/// docs/results.md was made with the bundled policy: `vgrasp eval --seed 1000` (the seed of
/// the experiment's evaluations) gives its figures back.
#[test]
fn the_bundled_policy_reproduces_docs_results() {
    let results: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("docs/results.json")).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (table, case, object, lambda) in [
        ("shape", "sphere", "sphere", "0.75"),
        ("shape", "cube", "cube", "0.75"),
        ("size", "λ = 1.2", "sphere", "1.2"),
    ] {
        let row = results[table]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["case"] == case)
            .unwrap_or_else(|| panic!("{table}/{case} in docs/results.json"));
        let want = &row["ours"];
        let episodes = want["episodes"].as_u64().unwrap().to_string();
        let out = crate::vgrasp(
            dir.path(),
            &[
                "eval",
                "--object",
                object,
                "--lambda",
                lambda,
                "--seed",
                "1000",
                "--episodes",
                &episodes,
                "--json",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        // libtorch's kernels may round differently on another CPU: a small tolerance
        for (k, tol) in [
            ("sim", 0.02),
            ("eta", 0.02),
            ("grasp_rate", 0.1),
            ("hold_success", 0.1),
        ] {
            // η is null in both or in neither (no episode grasped)
            assert_eq!(
                got[k].is_null(),
                want[k].is_null(),
                "{table}/{case} {k}: eval {}, docs {}",
                got[k],
                want[k]
            );
            if let (Some(g), Some(w)) = (got[k].as_f64(), want[k].as_f64()) {
                assert!(
                    (g - w).abs() <= tol,
                    "{table}/{case} {k}: eval {g}, docs {w}"
                );
            }
        }
    }
}

#[test]
fn a_bad_target_check_is_refused_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (toml, field) in [
        ("[target]\nlambda = 0.0\n", "target.lambda"),
        ("[target]\nsim = 1.5\n", "target.sim"),
        ("[target]\nshape = \"sphere\"\n", "shape"),
    ] {
        std::fs::write(d.join("bad.toml"), toml).unwrap();
        let e = fails(d, &["train", "--config", "bad.toml", "--out", "run"]);
        assert!(e.contains(field), "{field}: {e}");
        assert!(!d.join("run").exists(), "nothing written for {field}");
    }
}

#[test]
fn train_samples_every_object_given() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let e = fails(d, &["train", "--object", "sphere,torus", "--out", "bad"]);
    assert!(e.contains("unknown object \"torus\""), "{e}");
    assert!(!d.join("bad").exists());
    ok(
        d,
        &[
            "train",
            "--object",
            "sphere,cube",
            "--steps",
            "720",
            "--agents",
            "8",
            "--out",
            "run",
        ],
    );
    let cfg = std::fs::read_to_string(d.join("run/config.toml")).unwrap();
    assert!(cfg.contains("kinds = [\"sphere\", \"cube\"]"), "{cfg}");
}

#[test]
fn resuming_a_run_with_older_metrics_columns_keeps_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &["train", "--steps", "720", "--agents", "8", "--out", "run"],
    );
    // a run from an older vgrasp: no target/* columns in its metrics.csv
    let csv_path = d.join("run/metrics.csv");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !header[i].starts_with("target/"))
        .collect();
    assert!(keep.len() < header.len(), "the run logs target/* columns");
    let old: String = csv
        .lines()
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| v[i]).collect::<Vec<_>>().join(",") + "\n"
        })
        .collect();
    std::fs::write(&csv_path, old).unwrap();
    ok(d, &["train", "--out", "run", "--resume", "--steps", "1440"]);
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    assert_eq!(csv.lines().count(), 3, "the header and two updates");
    for l in csv.lines() {
        assert_eq!(l.split(',').count(), keep.len(), "{l}");
    }
    assert!(d.join("run/policy.json").is_file());
    assert!(d.join("run/curves.png").is_file());
}

/// `scripts/select_policy.sh` applies docs/results.md's rule (best mean validation hold over
/// λ 0.5-1.0, seeds 2000-2009, then the grasp rate), whatever order the runs come in, and gives
/// the bundled policy's documented validation figures back.
#[test]
fn select_policy_applies_the_documented_rule() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    crate::ok(
        d,
        &[
            "train", "--steps", "720", "--agents", "8", "--seed", "1", "--out", "tiny",
        ],
    );
    std::fs::create_dir(d.join("bundled")).unwrap();
    std::fs::copy(
        root().join("assets/policy/sphere.json"),
        d.join("bundled/policy.json"),
    )
    .unwrap();
    std::fs::copy(
        root().join("assets/policy/sphere.config.toml"),
        d.join("bundled/config.toml"),
    )
    .unwrap();
    std::fs::create_dir(d.join("empty")).unwrap();
    let script = |runs: &[&str]| {
        std::process::Command::new(root().join("scripts/select_policy.sh"))
            .args(runs)
            .env("VGRASP", env!("CARGO_BIN_EXE_vgrasp"))
            .current_dir(d)
            .output()
            .unwrap()
    };
    let out = script(&["bundled", "empty"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("empty: no policy.json"), "{err}");
    // the mean hold and the six holds of a run's line
    let holds = |text: &str, run: &str| -> Vec<f64> {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{run}: validation hold ")))
            .unwrap_or_else(|| panic!("no line for {run} in\n{text}"));
        let rest = &line[format!("{run}: validation hold ").len()..];
        let (mean, list) = rest.split_once("% (").unwrap();
        let list = list.split_once(')').unwrap().0;
        std::iter::once(mean)
            .chain(list.split(", "))
            .map(|x| x.parse::<f64>().unwrap())
            .collect()
    };
    let grasp = |text: &str, run: &str| -> f64 {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{run}: validation hold ")))
            .unwrap();
        let rest = line.split_once("grasp rate ").unwrap().1;
        rest.split_once('%').unwrap().0.parse().unwrap()
    };
    for order in [["tiny", "bundled"], ["bundled", "tiny"]] {
        let out = script(&order);
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let (b, t) = (holds(&text, "bundled"), holds(&text, "tiny"));
        let (bg, tg) = (grasp(&text, "bundled"), grasp(&text, "tiny"));
        // docs/results.md, "Which seed": under the 2 s, 5 mm hold at the training solver the
        // bundled policy holds 61.7% on average (90, 100, 70, 60, 40, 10%) and grasps in 96.7%
        // of the episodes; a hold may flip on another CPU's rounding, as in
        // the_bundled_policy_reproduces_docs_results
        for (g, w) in b.iter().zip([61.7, 90.0, 100.0, 70.0, 60.0, 40.0, 10.0]) {
            assert!((g - w).abs() <= 10.0, "bundled holds {b:?}");
        }
        assert!((bg - 96.7).abs() <= 10.0, "bundled grasp rate {bg}");
        // the rule: the higher mean hold, then the higher grasp rate; under the strict hold an
        // untrained run (the feedforward and noise) can out-hold the bundled policy, and then it
        // is the one chosen: what the rule says, whatever the order
        let want = if (t[0], tg) > (b[0], bg) {
            "tiny"
        } else {
            "bundled"
        };
        assert!(
            text.trim_end().ends_with(&format!("chosen: {want}")),
            "order {order:?}: the untrained run holds {t:?} and grasps {tg}%, the bundled {b:?} and {bg}%\n{text}"
        );
    }
}

fn sha256_of(path: &std::path::Path) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A run trained on a reference of its own keeps a copy of it and its sha256 (in the folder and
/// in policy.json), plays on it by default, refuses another unless asked, and checks no target
/// it was not set for.
#[test]
fn a_run_remembers_the_reference_it_learnt_from() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let keypoints = root().join("assets/motions/pinch.keypoints.json");
    ok(
        d,
        &[
            "reconstruct",
            &keypoints.to_string_lossy(),
            "-o",
            "pinch.json",
        ],
    );
    let err = ok(
        d,
        &[
            "train",
            "--reference",
            "pinch.json",
            "--steps",
            "720",
            "--agents",
            "8",
            "--out",
            "run",
        ],
    );
    // the bundled [target] is for the bundled sphere grasp: none is checked, and it says so
    assert!(
        err.contains("no target is set for this reference") && !err.contains("first met"),
        "{err}"
    );
    let own = sha256_of(&d.join("pinch.json"));
    assert_eq!(
        std::fs::read(d.join("run/reference.json")).unwrap(),
        std::fs::read(d.join("pinch.json")).unwrap(),
        "the run keeps a copy of its reference"
    );
    assert!(d.join("run/hand.toml").is_file());
    let policy: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("run/policy.json")).unwrap()).unwrap();
    assert_eq!(policy["metadata"]["reference-sha256"], own.as_str());
    assert_eq!(policy["metadata"]["hand"], "normal");
    assert!(policy["metadata"]["env"]["control-hz"].is_number());
    let eval = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["eval", "--run", "run", "--episodes", "1", "--json"];
        args.extend_from_slice(extra);
        crate::ok_json(d, &args)
    };
    // without --reference: the run's own
    let v = eval(&[]);
    assert_eq!(v["reference_sha256"], own.as_str(), "{v}");
    assert!(v.get("other_reference").is_none(), "{v}");
    // the bundled one is another reference: refused, naming the way round it
    let bundled = root().join("assets/reference/sphere.json");
    let b = bundled.to_string_lossy();
    let e = fails(d, &["eval", "--run", "run", "--reference", &b]);
    assert!(
        e.contains("differs from the reference") && e.contains("--allow-other-reference"),
        "{e}"
    );
    let v = eval(&["--reference", &b, "--allow-other-reference"]);
    assert_eq!(v["other_reference"], true, "{v}");
    assert_eq!(v["reference_sha256"], sha256_of(&bundled).as_str());
    // the policy file alone, inside its run folder, finds its own copy too
    let v = crate::ok_json(
        d,
        &[
            "eval",
            "--policy",
            "run/policy.json",
            "--episodes",
            "1",
            "--json",
        ],
    );
    assert_eq!(v["reference_sha256"], own.as_str(), "{v}");
    // a resume that would continue on another reference (the copy gone, so the bundled one) is
    // refused by the checkpoint's own record, and writes no copy
    std::fs::rename(d.join("run/reference.json"), d.join("kept.json")).unwrap();
    let e = fails(d, &["train", "--out", "run", "--resume", "--steps", "1440"]);
    assert!(e.contains("--resume continues on its own"), "{e}");
    assert!(!d.join("run/reference.json").exists());
    std::fs::rename(d.join("kept.json"), d.join("run/reference.json")).unwrap();
    // a copy edited after training is caught
    let mut text = std::fs::read_to_string(d.join("run/reference.json")).unwrap();
    text.push('\n');
    std::fs::write(d.join("run/reference.json"), text).unwrap();
    let e = fails(d, &["eval", "--run", "run"]);
    assert!(e.contains("changed after training"), "{e}");
}

/// `vgrasp learn --fit-hand` on the shared video with a tiny budget: every step runs and every
/// output is there, the reference is bound to the fitted hand and the run learns on it, and the
/// evaluation carries its baseline and the reference it learnt from.
#[test]
fn learn_goes_from_the_shared_video_to_a_controller() {
    let Some(video) = crate::shared("hand-video/human_hand_video.mp4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = crate::vgrasp(
        d,
        &[
            "learn",
            &video.to_string_lossy(),
            "--out",
            "x",
            "--steps",
            "720",
            "--agents",
            "8",
            "--episodes",
            "2",
            "--fit-hand",
        ],
    );
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    );
    assert!(out.status.success(), "{stderr}");
    for k in 1..=5 {
        assert!(stderr.contains(&format!("[{k}/5]")), "step {k}: {stderr}");
    }
    let x = d.join("x");
    for f in [
        "policy.json",
        "config.toml",
        "reference.json",
        "hand.toml",
        "metrics.csv",
        "curves.png",
        "eval.json",
        "grasp.gif",
        "episodes.mcap",
        "reconstruction/reference.json",
        "reconstruction/reference.png",
        "reconstruction/report.json",
        "reconstruction/keypoints.json",
        "reconstruction/reference-adapted.json",
        "reconstruction/hand.toml",
    ] {
        let p = x.join(f);
        assert!(
            p.is_file() && std::fs::metadata(&p).unwrap().len() > 0,
            "{f}"
        );
    }
    assert!(
        std::fs::read(x.join("grasp.gif"))
            .unwrap()
            .starts_with(b"GIF8")
    );
    assert!(
        std::fs::read(x.join("episodes.mcap"))
            .unwrap()
            .starts_with(b"\x89MCAP0\r\n")
    );
    // it learns from the reconstruction bound to the hand (vgrasp adapt)
    let own = sha256_of(&x.join("reconstruction/reference-adapted.json"));
    assert_eq!(sha256_of(&x.join("reference.json")), own);
    let adapted = crate::json(&x.join("reconstruction/reference-adapted.json"));
    assert_eq!(
        adapted["provenance"]["adapted"]["from_sha256"],
        sha256_of(&x.join("reconstruction/reference.json")).as_str()
    );
    let eval = crate::json(&x.join("eval.json"));
    let row = &eval.as_array().unwrap()[0];
    assert_eq!(row["reference_sha256"], own.as_str());
    assert_eq!(row["episodes"], 2);
    assert_eq!(row["baseline"]["episodes"], 2, "{row}");
    assert!(row["vs_baseline"]["sim"].is_number());
    assert!(
        stderr.contains("bound to the") && stderr.contains("hand.toml hand"),
        "{stderr}"
    );
    // it learnt on the person's hand (--fit-hand): the run's hand is the fitted one
    let lengths = |p: &std::path::Path| -> Vec<toml::Value> {
        let t: toml::Table = std::fs::read_to_string(p).unwrap().parse().unwrap();
        ["thumb", "index", "middle", "ring", "pinky"]
            .iter()
            .map(|f| t[*f]["lengths"].clone())
            .collect()
    };
    let fitted = lengths(&x.join("reconstruction/hand.toml"));
    assert_eq!(lengths(&x.join("hand.toml")), fitted);
    let normal = toml::Table::try_from(vg_hand::HandSpec::default()).unwrap();
    assert_ne!(
        fitted[1], normal["index"]["lengths"],
        "the fit is the normal hand"
    );
    // the video is no grasp of a sphere: the bundled target is not this reference's
    assert!(stderr.contains("no target is set"), "{stderr}");
    assert!(
        stdout.contains("learnt from") && stdout.contains("policy / baseline"),
        "{stdout}"
    );
}

#[test]
fn the_bundled_learned_wrist_settings_train_and_evaluate_with_three_more_actions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bundled = std::fs::read_to_string(root().join("assets/config/default.toml")).unwrap();
    assert!(
        bundled.contains("mode = \"fixed\""),
        "the bundled wrist is the paper's"
    );
    for name in ["wrist", "wrist-hold", "protocol-b"] {
        let config = root().join(format!("assets/config/{name}.toml"));
        let text = std::fs::read_to_string(&config).unwrap();
        assert!(text.contains("mode = \"learned\""), "{name}");
        let out = format!("run-{name}");
        ok(
            d,
            &[
                "train",
                "--config",
                config.to_str().unwrap(),
                "--steps",
                "720",
                "--agents",
                "8",
                "--out",
                &out,
            ],
        );
        let policy = crate::json(&d.join(&out).join("policy.json"));
        assert_eq!(policy["action-dim"], 23, "20 joints and 3 wrist axes");
        assert_eq!(policy["obs-dim"], 205, "199 and the wrist's 6");
        let v = crate::ok_json(
            d,
            &[
                "eval",
                "--run",
                &out,
                "--object",
                "cube",
                "--episodes",
                "2",
                "--compare-baseline",
                "--json",
            ],
        );
        assert!(
            v["sim"].as_f64().is_some_and(|s| (0.0..=1.0).contains(&s)),
            "{v}"
        );
        assert!(v["baseline"]["grasp_rate"].as_f64().is_some(), "{v}");
        let ep = &v["per_episode"][0];
        assert_eq!(
            ep["wrist_offset_mm"].as_array().map(Vec::len),
            Some(3),
            "{ep}"
        );
        assert_eq!(
            ep["tip_contact_steps"].as_array().map(Vec::len),
            Some(5),
            "{ep}"
        );
    }
}

#[test]
fn set_overrides_any_setting_by_its_dotted_key() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = crate::ok_stdout(
        d,
        &[
            "config",
            "show",
            "--set",
            "ppo.learning-rate=1e-4",
            "--set",
            "env.object.lambda-range=[0.6, 0.9]",
            "--set",
            "env.action-mode=velocity",
        ],
    );
    let line = |key: &str| {
        out.lines()
            .find(|l| l.starts_with(&format!("{key} = ")))
            .unwrap_or_else(|| panic!("no {key} in {out}"))
            .to_string()
    };
    assert!(
        line("learning-rate").starts_with("learning-rate = 0.0001 "),
        "{out}"
    );
    assert!(line("learning-rate").ends_with("# flag --set"), "{out}");
    assert!(line("lambda-range").contains("0.6") && line("lambda-range").contains("0.9"));
    assert!(line("action-mode").contains("\"velocity\""), "{out}");
    assert!(line("num-steps").ends_with("# default"), "{out}");
    // an option given too wins over --set
    let out = crate::ok_stdout(d, &["config", "show", "--set", "seed=3", "--seed", "4"]);
    assert!(
        out.lines()
            .any(|l| l.starts_with("seed = 4 ") && l.ends_with("# flag --seed")),
        "{out}"
    );
    // unknown keys, wrong types and bad forms are named
    let e = fails(d, &["config", "show", "--set", "ppo.lerning-rate=1"]);
    assert!(e.contains("--set ppo.lerning-rate: no such setting"), "{e}");
    let e = fails(d, &["config", "show", "--set", "ppo.num-steps=many"]);
    assert!(e.contains("--set ppo.num-steps=many"), "{e}");
    let e = fails(d, &["config", "show", "--set", "seed"]);
    assert!(e.contains("expected KEY=VALUE"), "{e}");
    // a run trains with it and records it
    ok(
        d,
        &[
            "train",
            "--steps",
            "500",
            "--set",
            "ppo.learning-rate=1e-4",
            "--out",
            "r",
        ],
    );
    let cfg = std::fs::read_to_string(d.join("r/config.toml")).unwrap();
    assert!(cfg.contains("learning-rate = 0.0001"), "{cfg}");
}

#[test]
fn config_show_names_where_each_value_came_from() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("mine.toml"),
        "[ppo]\nlearning-rate = 1e-4\n[env.object]\nkinds = [\"cube\"]\n",
    )
    .unwrap();
    let out = crate::ok_stdout(
        d,
        &["config", "show", "--config", "mine.toml", "--steps", "5000"],
    );
    let line = |key: &str| {
        out.lines()
            .find(|l| l.starts_with(&format!("{key} = ")))
            .unwrap_or_else(|| panic!("no {key} in {out}"))
            .to_string()
    };
    assert!(line("learning-rate").ends_with("# file mine.toml"), "{out}");
    assert!(line("kinds").contains("\"cube\""), "{out}");
    assert!(line("total-timesteps").contains("5000"), "{out}");
    assert!(line("total-timesteps").ends_with("# flag --steps"), "{out}");
    // left out of the file's [ppo]: the run default, not vg-ppo's 2048
    assert!(line("num-steps").starts_with("num-steps = 90 "), "{out}");
    assert!(line("num-steps").ends_with("# default"), "{out}");
    // the documented defaults are the bundled file
    let documented = crate::ok_stdout(d, &["config", "show", "--documented"]);
    let bundled = std::fs::read_to_string(root().join("assets/config/default.toml")).unwrap();
    assert_eq!(
        documented
            .lines()
            .skip_while(|l| l.starts_with('#'))
            .collect::<Vec<_>>(),
        bundled
            .lines()
            .skip_while(|l| l.starts_with('#'))
            .collect::<Vec<_>>()
    );
    // a bad file names itself and the line; --run needs a run folder
    std::fs::write(d.join("bad.toml"), "seed = 1\n[ppo]\nlerning-rate = 1\n").unwrap();
    let e = fails(d, &["config", "show", "--config", "bad.toml"]);
    assert!(e.contains("bad.toml: line 3"), "{e}");
    let e = fails(d, &["config", "show", "--run", "nowhere"]);
    assert!(e.contains("nowhere/config.toml"), "{e}");
}
