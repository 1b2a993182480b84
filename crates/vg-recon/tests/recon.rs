//! The reconstruction library on the bundled keypoints and on made-up motions.

use std::path::{Path, PathBuf};

use vg_filter::limits::JointLimits;
use vg_filter::{Motion, NUM_JOINTS};
use vg_recon::{InputFormat, InputOptions, ReconstructConfig, Stage, read_input, reconstruct};

fn asset(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn quick() -> ReconstructConfig {
    let mut cfg = ReconstructConfig::default();
    cfg.cmaes.max_evals_per_problem = 300;
    cfg
}

#[test]
fn every_stage_of_the_bundled_keypoints() {
    let path = asset("assets/motions/sphere.keypoints.json");
    let opts = InputOptions::default();
    let input = read_input(&path, &opts).unwrap();
    assert_eq!(input.format, InputFormat::Keypoints);
    let raw = input.selected(&opts).unwrap();
    let mut windows = 0;
    let rec = reconstruct(raw.clone(), &quick(), Stage::Final, |w, total| {
        windows += 1;
        assert!(w.index < total && w.evals > 0);
    })
    .unwrap();
    assert_eq!(windows, rec.windows.len());
    assert!(windows > 0);
    let names: Vec<_> = rec.reports.iter().map(|r| r.stage).collect();
    assert_eq!(names, ["raw", "filtered", "optimized", "final"]);
    assert_eq!(rec.stage(Stage::Raw).unwrap().frames, raw.frames);
    let (stage, last) = rec.result();
    assert_eq!(stage, Stage::Final);
    assert_eq!(JointLimits::table1().violations(last).count, 0);
    let (r, f) = (&rec.reports[0], rec.reports.last().unwrap());
    assert!(
        f.jitter_deg < r.jitter_deg,
        "jitter {} -> {}",
        r.jitter_deg,
        f.jitter_deg
    );
    // E2 is measured against the filtered motion: zero for it, positive once offsets are added
    assert_eq!(rec.reports[1].e2, 0.0);
    assert!(rec.reports[2].e2 > 0.0);
}

#[test]
fn the_report_uses_the_optimiser_s_own_energy() {
    let path = asset("assets/motions/pinch.keypoints.json");
    let opts = InputOptions::default();
    let raw = read_input(&path, &opts).unwrap().selected(&opts).unwrap();
    let rec = reconstruct(raw, &quick(), Stage::Optimized, |_, _| {}).unwrap();
    let flat = |m: &Motion| m.frames.iter().flatten().copied().collect::<Vec<f64>>();
    let (f, o) = (
        flat(rec.stage(Stage::Filtered).unwrap()),
        flat(rec.stage(Stage::Optimized).unwrap()),
    );
    let x: Vec<f64> = o.iter().zip(&f).map(|(o, f)| o - f).collect();
    let e = vg_cmaes::trajectory::energy(&f, &x, NUM_JOINTS, 1.0).unwrap();
    assert_eq!(rec.reports[2].e1, e.e1);
    assert_eq!(rec.reports[2].e2, e.e2);
    assert!(rec.stage(Stage::Final).is_none());
}

#[test]
fn a_spike_is_clipped_and_until_stops_early() {
    let frames = (0..60)
        .map(|t| {
            let mut f = [10.0 + 0.5 * t as f64; NUM_JOINTS];
            if t == 30 {
                f[2] += 35.0;
            }
            f
        })
        .collect();
    let raw = Motion::new(30.0, frames).unwrap();
    let rec = reconstruct(raw, &quick(), Stage::Filtered, |_, _| {
        panic!("no CMA-ES before the optimized stage")
    })
    .unwrap();
    assert_eq!(rec.stages.len(), 2);
    assert!(rec.reports[0].max_step_deg > 30.0);
    // Eq. 2 bounds each step by its joint's threshold (at most 23 degrees/frame by default)
    assert!(
        rec.reports[1].max_step_deg <= 23.0 + 1e-9,
        "{}",
        rec.reports[1].max_step_deg
    );
}

#[test]
fn windows_and_resampling() {
    let path = asset("assets/motions/sphere.keypoints.json");
    let all = InputOptions {
        fps_out: 0.0,
        ..InputOptions::default()
    };
    let input = read_input(&path, &all).unwrap();
    let full = input.selected(&all).unwrap();
    let part = InputOptions {
        start: Some("5".into()),
        end: Some("0.5s".into()),
        ..all.clone()
    };
    let m = input.selected(&part).unwrap();
    let end = (0.5 * full.fps).round() as usize;
    assert_eq!(m.frames, full.frames[5..end]);
    let empty = InputOptions {
        start: Some("100000".into()),
        ..all
    };
    let e = input.selected(&empty).unwrap_err().to_string();
    assert!(
        e.contains("--start/--end") && e.contains("holds no frame"),
        "{e}"
    );
}

#[test]
fn bad_inputs_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let opts = InputOptions::default();
    let missing = dir.path().join("none.json");
    let e = read_input(&missing, &opts).unwrap_err().to_string();
    assert!(e.contains("none.json: no such file"), "{e}");

    let video = dir.path().join("take.mp4");
    std::fs::write(&video, b"x").unwrap();
    let e = read_input(&video, &opts).unwrap_err().to_string();
    assert!(e.contains("take.mp4: a video") && e.contains("pose"), "{e}");

    let keypoints = asset("assets/motions/pinch.keypoints.json");
    let grasp = InputOptions {
        grasp_auto: true,
        ..InputOptions::default()
    };
    let e = read_input(&keypoints, &grasp).unwrap_err().to_string();
    assert!(e.contains("--grasp auto needs --object-track"), "{e}");

    let unknown = dir.path().join("take.dat");
    std::fs::write(&unknown, b"1 2 3").unwrap();
    let e = read_input(&unknown, &opts).unwrap_err().to_string();
    assert!(e.contains("take.dat: cannot tell the input format"), "{e}");

    let mut cfg = ReconstructConfig::default();
    cfg.cmaes.max_evals_per_problem = 0;
    let raw = Motion::new(30.0, vec![[0.0; NUM_JOINTS]; 10]).unwrap();
    assert!(reconstruct(raw, &cfg, Stage::Final, |_, _| {}).is_err());

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[final]\nsmooth = -1\n").unwrap();
    let e = format!("{:#}", ReconstructConfig::read(&bad).unwrap_err());
    assert!(e.contains("bad.toml") && e.contains("final.smooth"), "{e}");
}

/// The final stage binds the optimized angles to Table 1's limits, smoothing them within the
/// limits by `[final] smooth` (0: binding alone).
#[test]
fn the_final_stage_smooths_within_the_limits() {
    use vg_filter::limits::JointLimits;
    let frames = (0..60)
        .map(|t| {
            let mut f = [0.0; NUM_JOINTS];
            // an index knuckle closing past its 90° limit, with a 2-frame wobble
            f[4] = 3.0 * t as f64 + if t % 2 == 0 { 4.0 } else { -4.0 };
            f
        })
        .collect();
    let raw = Motion::new(30.0, frames).unwrap();
    let mut cfg = quick();
    cfg.final_stage.smooth = 0.0;
    let bound = reconstruct(raw.clone(), &cfg, Stage::Final, |_, _| {}).unwrap();
    let optimized = bound.stage(Stage::Optimized).unwrap();
    assert_eq!(bound.result().1, &JointLimits::table1().clamp(optimized));
    cfg.final_stage.smooth = 3.0;
    let smooth = reconstruct(raw, &cfg, Stage::Final, |_, _| {}).unwrap();
    let last = smooth.reports.last().unwrap();
    assert_eq!(last.limit_violations.count, 0);
    assert!(
        last.jitter_deg < 0.5 * bound.reports[3].jitter_deg,
        "{} against {}",
        last.jitter_deg,
        bound.reports[3].jitter_deg
    );
    assert!(last.still_share < 0.05, "{}", last.still_share);
}

/// A recording with mis-detections an estimator makes: an impossible angle, a one-frame jump, a
/// low score, and a gap too long to make up.
#[test]
fn mis_detections_are_found_reported_and_a_long_gap_refused() {
    use vg_filter::angles::HandSkeleton;
    use vg_filter::synth::{GraspKind, NoiseConfig, keyframed, noisy_keypoints};
    let mut m = keyframed(GraspKind::Sphere, 30.0, 3.0);
    m.frames[10][14] = 170.0; // a ring PIP folded back: no hand
    m.frames[20][4] += 75.0; // an index knuckle for one frame
    let quiet = NoiseConfig {
        jitter_m: 0.0,
        outlier_rate: 0.0,
        dropout_rate: 0.0,
        ..NoiseConfig::default()
    };
    let mut kp = noisy_keypoints(&m, &HandSkeleton::default(), &quiet, 0);
    for f in &mut kp.frames[50..70] {
        *f = None; // 0.67 s without a hand
    }
    let mut doc: serde_json::Value =
        serde_json::from_str(&kp.to_json(serde_json::json!({}))).unwrap();
    for (t, f) in doc["frames"].as_array_mut().unwrap().iter_mut().enumerate() {
        f["score"] = serde_json::json!(if t == 30 { 0.2 } else { 0.95 });
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wild.keypoints.json");
    std::fs::write(&path, doc.to_string()).unwrap();

    let opts = InputOptions::default();
    let input = read_input(&path, &opts).unwrap();
    let note = input.notes.join("\n");
    assert!(note.contains("wild.keypoints.json"), "{note}");
    for reason in [
        "1 impossible angle",
        "1 impossible jump",
        "1 low score",
        "20 not detected",
    ] {
        assert!(note.contains(reason), "{reason}: {note}");
    }
    assert!(note.contains("longest gap is 20 frames"), "{note}");
    let rejected = &input.details["missing"]["rejected"];
    let frames: Vec<u64> = rejected
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, vec![10, 20, 30], "{rejected}");
    // the mis-detections are interpolated, not clipped into the pose
    assert!(input.motion.frames[10][14] < 100.0);
    assert!((input.motion.frames[20][4] - m.frames[20][4] + 75.0).abs() < 5.0);
    // the whole take has the 0.67 s gap: refused, with a window that avoids it
    let e = input.selected(&opts).unwrap_err().to_string();
    assert!(
        e.contains("wild.keypoints.json")
            && e.contains("--start/--end")
            && e.contains("frames 50-69"),
        "{e}"
    );
    let before = InputOptions {
        end: Some("1.6s".into()),
        ..InputOptions::default()
    };
    assert_eq!(input.selected(&before).unwrap().len(), 48);
}
