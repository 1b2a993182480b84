//! `vgrasp reconstruct` and `vgrasp synth` (issue 2).

use std::path::Path;

use crate::{fails, json, ok, ok_json, root, shared};

fn frames(v: &serde_json::Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v["frames"].clone()).unwrap()
}

fn assert_reference(p: &Path, stage: &str) -> Vec<Vec<f64>> {
    let v = json(p);
    assert_eq!(v["format"], "vgrasp.reference");
    assert_eq!(v["version"], 1);
    assert_eq!(v["units"], "degrees");
    assert_eq!(v["stage"], stage);
    assert_eq!(v["joints"].as_array().unwrap().len(), 20);
    assert_eq!(v["joints"][5], "index_prox_z");
    assert_eq!(
        v["provenance"]["input"]["sha256"].as_str().unwrap().len(),
        64
    );
    let f = frames(&v);
    assert!(
        !f.is_empty()
            && f.iter()
                .all(|r| r.len() == 20 && r.iter().all(|a| a.is_finite()))
    );
    f
}

#[test]
fn bundled_default_runs_every_stage() {
    let dir = tempfile::tempdir().unwrap();
    let input = root().join("assets/motions/cylinder.keypoints.json");
    let input = input.to_str().unwrap();
    ok(
        dir.path(),
        &[
            "reconstruct",
            input,
            "-o",
            "ref.json",
            "--plot",
            "ref.png",
            "--report",
            "rep.json",
            "--export-bvh",
            "ref.bvh",
        ],
    );
    let f = assert_reference(&dir.path().join("ref.json"), "final");
    assert_eq!(f.len(), 90);
    let png = std::fs::read(dir.path().join("ref.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let rep = json(&dir.path().join("rep.json"));
    let stages = rep["stages"].as_array().unwrap();
    let names: Vec<&str> = stages
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["raw", "filtered", "optimized", "final"]);
    let jitter = |i: usize| stages[i]["jitter_deg"].as_f64().unwrap();
    assert!(
        jitter(3) < 0.5 * jitter(0),
        "reconstruction halves the jitter at least: {} -> {}",
        jitter(0),
        jitter(3)
    );
    assert_eq!(stages[3]["limit_violations"]["count"], 0);
    assert!(stages[2]["e1"].as_f64().unwrap() < stages[1]["e1"].as_f64().unwrap());
    assert!(!rep["windows"].as_array().unwrap().is_empty());
    // the exported BVH reads back to the same angles
    ok(
        dir.path(),
        &[
            "reconstruct",
            "ref.bvh",
            "-o",
            "back.json",
            "--until",
            "raw",
        ],
    );
    let back = assert_reference(&dir.path().join("back.json"), "raw");
    for (a, b) in f.iter().zip(&back) {
        for j in 0..20 {
            assert!(
                (a[j] - b[j]).abs() < 0.01,
                "joint {j}: {} vs {}",
                a[j],
                b[j]
            );
        }
    }
    // no temporary files left behind
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.starts_with(".vgrasp-")),
        "{names:?}"
    );
}

#[test]
fn until_stops_after_each_stage_and_is_seeded() {
    let dir = tempfile::tempdir().unwrap();
    let input = root().join("assets/motions/sphere.keypoints.json");
    let input = input.to_str().unwrap();
    let mut last = Vec::new();
    for stage in ["raw", "filtered", "optimized"] {
        ok(
            dir.path(),
            &[
                "reconstruct",
                input,
                "-o",
                &format!("{stage}.json"),
                "--until",
                stage,
            ],
        );
        last = assert_reference(&dir.path().join(format!("{stage}.json")), stage);
    }
    ok(
        dir.path(),
        &[
            "reconstruct",
            input,
            "-o",
            "again.json",
            "--until",
            "optimized",
        ],
    );
    assert_eq!(
        frames(&json(&dir.path().join("again.json"))),
        last,
        "same seed, same result"
    );
}

#[test]
fn csv_roundtrip_through_synth() {
    let dir = tempfile::tempdir().unwrap();
    ok(
        dir.path(),
        &["synth", "pinch", "--clean", "-o", "pinch.csv"],
    );
    ok(
        dir.path(),
        &["reconstruct", "pinch.csv", "-o", "p.json", "--until", "raw"],
    );
    let f = assert_reference(&dir.path().join("p.json"), "raw");
    assert_eq!(f.len(), 90);
    // the pinch closes the index finger
    assert!(
        f[89][4] > 40.0 && f[0][4] < 10.0,
        "{} {}",
        f[0][4],
        f[89][4]
    );
}

#[test]
fn shared_keypoints_and_bvh() {
    let dir = tempfile::tempdir().unwrap();
    for rel in [
        "hand-video/human_joint_right.json",
        "hand-video/mediapipe-0.10.21_legacy_world_landmarks.json",
    ] {
        let Some(p) = shared(rel) else { return };
        ok(
            dir.path(),
            &[
                "reconstruct",
                p.to_str().unwrap(),
                "-o",
                "k.json",
                "--report",
                "k_rep.json",
            ],
        );
        let f = assert_reference(&dir.path().join("k.json"), "final");
        assert_eq!(f.len(), 621);
        let rep = json(&dir.path().join("k_rep.json"));
        let raw = &rep["stages"][0];
        // abduction is read in the palm frame: no wild values near 90 degrees of flexion
        assert!(
            raw["limit_violations"]["max_excess_deg"].as_f64().unwrap() < 60.0,
            "{rel}: {raw}"
        );
    }
    let Some(bvh) = shared("bvh/clenching.bvh") else {
        return;
    };
    let err = ok(
        dir.path(),
        &[
            "reconstruct",
            bvh.to_str().unwrap(),
            "-o",
            "b.json",
            "--plot",
            "b.svg",
        ],
    );
    assert!(
        err.contains("declares 190 frames but 191"),
        "the extra row is reported: {err}"
    );
    let f = assert_reference(&dir.path().join("b.json"), "final");
    // 191 frames at 40 fps (4.75 s) come out at the 30 Hz control rate
    assert_eq!(f.len(), 143);
    // the clench flexes the index knuckle
    let max_flex = f.iter().map(|r| r[4]).fold(f64::MIN, f64::max);
    assert!(max_flex > 30.0, "index flexion peaks at {max_flex}");
    assert!(
        std::fs::read_to_string(dir.path().join("b.svg"))
            .unwrap()
            .contains("<svg")
    );
}

/// The smoothness target on the recordings (issue 20): jitter (the mean absolute second
/// difference) down by at least half from the raw angles to the final ones, on the shared
/// video's keypoints and on both ManipNet grasps, within Table 1's limits and without
/// staircasing (no more frames that do not move than the raw angles have); binding alone
/// (`--smooth 0`, the paper's final stage) leaves more of it.
#[test]
fn the_final_stage_halves_the_recordings_jitter() {
    let video = shared("hand-video/human_joint_right.json");
    let takes = [("mug1", "mug1"), ("cube_med2", "cube_med")].map(|(take, object)| {
        shared(&format!("manipnet/{take}/rightHand.bvh")).map(|hand| {
            let track = shared(&format!("manipnet/{take}/{object}.bvh")).unwrap();
            vec![
                hand.to_str().unwrap().to_string(),
                "--object-track".into(),
                track.to_str().unwrap().to_string(),
                "--grasp".into(),
                "auto".into(),
            ]
        })
    });
    let inputs: Vec<Vec<String>> =
        std::iter::once(video.map(|v| vec![v.to_str().unwrap().to_string()]))
            .chain(takes)
            .flatten()
            .collect();
    let dir = tempfile::tempdir().unwrap();
    for input in inputs {
        let report = |smooth: Option<&str>| {
            let mut args: Vec<&str> = vec!["reconstruct"];
            args.extend(input.iter().map(String::as_str));
            args.extend(["-o", "r.json", "--report", "rep.json"]);
            if let Some(s) = smooth {
                args.extend(["--smooth", s]);
            }
            ok(dir.path(), &args);
            json(&dir.path().join("rep.json"))
        };
        let rep = report(None);
        let stages = rep["stages"].as_array().unwrap();
        let (raw, last) = (&stages[0], &stages[3]);
        let jitter = |s: &serde_json::Value| s["jitter_deg"].as_f64().unwrap();
        let still = |s: &serde_json::Value| s["still_share"].as_f64().unwrap();
        assert!(
            jitter(last) <= 0.5 * jitter(raw),
            "{}: jitter {} -> {}",
            input[0],
            jitter(raw),
            jitter(last)
        );
        assert_eq!(last["limit_violations"]["count"], 0, "{}", input[0]);
        assert!(
            still(last) <= still(raw) + 1e-3,
            "{}: still joint-frames {} -> {}",
            input[0],
            still(raw),
            still(last)
        );
        let bound = report(Some("0"));
        assert!(
            jitter(&bound["stages"][3]) > jitter(last),
            "{}: binding alone leaves more jitter",
            input[0]
        );
    }
}

#[test]
fn bad_inputs_fail_cleanly_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let hand: Vec<[f64; 3]> = (0..21)
        .map(|k| [0.001 * k as f64, 0.01 * (k % 4) as f64, 0.0])
        .collect();
    let h = serde_json::to_string(&hand).unwrap();
    let bvh_head = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Yrotation Xrotation\n End Site\n {\n  OFFSET 0 0 1\n }\n}\nMOTION\n";
    let cases: Vec<(&str, String, &[&str])> = vec![
        ("empty.json", String::new(), &["empty"]),
        ("garbage.json", "{not json".into(), &["line 1"]),
        (
            "nan.json",
            "{\"frames\": [[[0, 0, NaN]]]}".into(),
            &["line 1 column"],
        ),
        (
            "inf.csv",
            format!("{}\n", ["inf"; 20].join(",")),
            &["line 1", "not a finite number"],
        ),
        (
            "few.json",
            "{\"frames\": [[[0, 0, 0]]]}".into(),
            &["frame 0", "expected 21 keypoints"],
        ),
        ("noframes.json", "{\"frames\": []}".into(), &["no frames"]),
        (
            "cols.csv",
            "1,2,3\n".into(),
            &["line 1", "expected 20 columns"],
        ),
        ("noframes.csv", "# nothing\n".into(), &["no frames"]),
        (
            "second.json",
            format!("{{\"frames\": [{h}, [[0,0,0]]]}}"),
            &["frame 1", "expected 21 keypoints"],
        ),
        (
            "trunc.bvh",
            "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n".into(),
            &["truncated"],
        ),
        (
            "short.bvh",
            format!("{bvh_head}Frames: 2\nFrame Time: 0.1\n1 2 3\n1 2\n"),
            &["line 15", "frame 1", "expected 3 values"],
        ),
        (
            "zero.bvh",
            format!("{bvh_head}Frames: 1\nFrame Time: 0\n1 2 3\n"),
            &["line 13", "Frame Time must be positive"],
        ),
        (
            "neg.bvh",
            format!("{bvh_head}Frames: 1\nFrame Time: -0.04\n1 2 3\n"),
            &["Frame Time must be positive"],
        ),
        (
            "few.bvh",
            format!("{bvh_head}Frames: 3\nFrame Time: 0.1\n1 2 3\n"),
            &["truncated", "declares 3"],
        ),
        (
            "bones.bvh",
            format!("{bvh_head}Frames: 1\nFrame Time: 0.1\n1 2 3\n"),
            &["no built-in rig reads it", "Its joints: a.", "--bvh-map"],
        ),
        ("fake.mp4", "this is not a video".into(), &["fake.mp4"]),
    ];
    for (name, content, wants) in cases {
        std::fs::write(d.join(name), content).unwrap();
        let err = fails(
            d,
            &["reconstruct", name, "-o", "out.json", "--plot", "out.png"],
        );
        assert!(
            err.contains(name),
            "{name}: the error names the file:\n{err}"
        );
        for w in wants {
            assert!(err.contains(w), "{name}: expected {w:?} in:\n{err}");
        }
        assert!(
            !d.join("out.json").exists() && !d.join("out.png").exists(),
            "{name}: no partial output"
        );
    }
    let err = fails(d, &["reconstruct", "missing.json", "-o", "out.json"]);
    assert!(
        err.contains("missing.json") && err.contains("no such file"),
        "{err}"
    );
    let leftovers: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".vgrasp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn bad_config_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), "[clip]\nthumb-x = 22\nthumb-q = 3\n").unwrap();
    let input = root().join("assets/motions/pinch.keypoints.json");
    let err = fails(
        d,
        &[
            "reconstruct",
            input.to_str().unwrap(),
            "-o",
            "o.json",
            "--config",
            "c.toml",
        ],
    );
    assert!(
        err.contains("c.toml") && err.contains("line 3") && err.contains("thumb-q"),
        "{err}"
    );
    std::fs::write(d.join("c.toml"), "[clip]\nother-z = -1\n").unwrap();
    let err = fails(
        d,
        &[
            "reconstruct",
            input.to_str().unwrap(),
            "-o",
            "o.json",
            "--config",
            "c.toml",
        ],
    );
    assert!(err.contains("other-z"), "{err}");
}

#[test]
fn long_inputs_run_in_bounded_memory() {
    // 100k frames of angles, under a 2 GiB address-space limit
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut csv = String::new();
    for t in 0..100_000 {
        let row: Vec<String> = (0..20)
            .map(|j| format!("{:.3}", 20.0 + 15.0 * ((t as f64) * 0.01 + j as f64).sin()))
            .collect();
        csv.push_str(&row.join(","));
        csv.push('\n');
    }
    std::fs::write(d.join("long.csv"), csv).unwrap();
    let cmd = format!(
        "ulimit -v 2097152; exec '{}' --quiet reconstruct long.csv -o long.json --budget 300",
        env!("CARGO_BIN_EXE_vgrasp")
    );
    let out = std::process::Command::new("bash")
        .arg("-c")
        .arg(&cmd)
        .current_dir(d)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(frames(&json(&d.join("long.json"))).len(), 100_000);
}

#[test]
fn video_through_pose() {
    let Some(video) = shared("hand-video/human_hand_video.mp4") else {
        return;
    };
    let reference = shared("hand-video/mediapipe-0.10.21_legacy_world_landmarks.json").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "reconstruct",
            video.to_str().unwrap(),
            "-o",
            "v.json",
            "--keypoints-out",
            "kp.json",
            "--plot",
            "v.png",
        ],
    );
    assert_eq!(assert_reference(&d.join("v.json"), "final").len(), 621);
    // the extractor reproduces the reference landmarks
    let ours = json(&d.join("kp.json"));
    let theirs = json(&reference);
    let (mut sum, mut n, mut worst) = (0.0, 0usize, 0.0f64);
    for (a, b) in ours["frames"]
        .as_array()
        .unwrap()
        .iter()
        .zip(theirs["frames"].as_array().unwrap())
    {
        assert_eq!(a["detected"], true);
        for (p, q) in a["world"]
            .as_array()
            .unwrap()
            .iter()
            .zip(b["world"].as_array().unwrap())
        {
            for i in 0..3 {
                let e = (p[i].as_f64().unwrap() - q[i].as_f64().unwrap()).abs();
                sum += e;
                n += 1;
                worst = worst.max(e);
            }
        }
    }
    let mean_mm = 1000.0 * sum / n as f64;
    assert!(
        mean_mm < 1.0 && worst < 0.01,
        "mean {mean_mm:.3} mm, worst {:.2} mm",
        worst * 1000.0
    );
}

/// The ManipNet box take (a four-joint thumb, 2-DoF knuckles as wrapping Euler angles, zero
/// end sites, 120 fps, decimetres, Unity's left-handed axes) reads through forward kinematics
/// and the keypoint path, cut with --start/--end and resampled to 30 Hz; other rigs keep their
/// mappings.
#[test]
fn manipnet_mocap_reads_through_forward_kinematics() {
    let Some(bvh) = shared("manipnet/cube_med2/rightHand.bvh") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let b = bvh.to_str().unwrap();
    ok(d, &["reconstruct", b, "-o", "all.json", "--until", "raw"]);
    let all = assert_reference(&d.join("all.json"), "raw");
    // 4611 frames at 120 fps span 38.4 s: 1153 frames at 30 Hz
    assert_eq!(all.len(), 1153);
    let r = json(&d.join("all.json"));
    assert_eq!(r["fps"], 30.0, "resampled to the control rate");
    assert_eq!(
        r["provenance"]["input"]["details"]["bvh_keypoint_rig"],
        "manipnet"
    );
    // a grasping hand flexes its fingers forwards: the middle joints' mean flexion is positive
    // (a mirrored reading gives -20 to -90 degrees)
    for j in [6, 10, 14, 18] {
        let mean = all.iter().map(|f| f[j]).sum::<f64>() / all.len() as f64;
        assert!(mean > 15.0, "joint {j}: mean flexion {mean:.1} deg");
    }
    // a window: seconds or input frames
    ok(
        d,
        &[
            "reconstruct",
            b,
            "-o",
            "w.json",
            "--until",
            "raw",
            "--start",
            "10s",
            "--end",
            "1680",
        ],
    );
    let w = assert_reference(&d.join("w.json"), "raw");
    // input frames 1200..1680 (4 s at 120 fps): 120 frames at 30 Hz
    assert_eq!(w.len(), 120);
    let e = fails(
        d,
        &[
            "reconstruct",
            b,
            "-o",
            "x.json",
            "--start",
            "50s",
            "--end",
            "60s",
        ],
    );
    assert!(e.contains("--start/--end") && e.contains("no frame"), "{e}");
    assert!(!d.join("x.json").exists());
}

/// `vgrasp reconstruct` of a ManipNet take's grasp (`--grasp auto`, from its object track) into
/// `g.json` of a new temporary folder, with `extra` options; the folder and the hand's BVH, or
/// `None` (with a message) when the shared data is absent.
fn reconstruct_take_grasp(
    take: &str,
    object: &str,
    extra: &[&str],
) -> Option<(tempfile::TempDir, std::path::PathBuf)> {
    let hand = shared(&format!("manipnet/{take}/rightHand.bvh"))?;
    let track = shared(&format!("manipnet/{take}/{object}.bvh")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "reconstruct",
        hand.to_str().unwrap(),
        "--object-track",
        track.to_str().unwrap(),
        "--grasp",
        "auto",
        "-o",
        "g.json",
    ];
    args.extend_from_slice(extra);
    ok(dir.path(), &args);
    Some((dir, hand))
}

/// `--grasp auto` picks the approach and closure before each take's first lift from the object's
/// track, and records where the object was relative to the wrist.
#[test]
fn grasp_auto_finds_the_grasp_before_the_first_lift() {
    for (take, object, want_s) in [
        // the box is set down at about 12.2 s and lifted at 13.2 s; the mug rests from the start
        // and is lifted at 8.45 s (the window is the 2 s before)
        ("cube_med2", "cube_med", [12.2, 13.2]),
        ("mug1", "mug1", [6.45, 8.45]),
    ] {
        let Some((dir, hand)) = reconstruct_take_grasp(take, object, &["--export-bvh", "g.bvh"])
        else {
            return;
        };
        let d = dir.path();
        let r = json(&d.join("g.json"));
        let info = &r["provenance"]["input"]["details"]["object_track"];
        let got: Vec<f64> = info["grasp_window_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (g, w) in got.iter().zip(want_s) {
            assert!(
                (g - w).abs() < 0.1,
                "{take}: window {got:?} s, expected {want_s:?}"
            );
        }
        let frames = assert_reference(&d.join("g.json"), "final");
        let expect = ((got[1] - got[0]) * 30.0).round() as usize;
        assert!(
            frames.len().abs_diff(expect) <= 1,
            "{take}: {} frames",
            frames.len()
        );
        // within Table 1, and the four-joint thumb's abduction (its CMC_AA hinge) moves
        let limits = vg_filter::limits::JointLimits::table1();
        for f in &frames {
            for j in 0..20 {
                assert!(
                    f[j] >= limits.min[j] - 1e-9 && f[j] <= limits.max[j] + 1e-9,
                    "{take}: joint {j} at {}",
                    f[j]
                );
            }
        }
        let abd: Vec<f64> = frames.iter().map(|f| f[1]).collect();
        let span = abd.iter().copied().fold(f64::MIN, f64::max)
            - abd.iter().copied().fold(f64::MAX, f64::min);
        assert!(
            span > 5.0,
            "{take}: the thumb's abduction spans {span:.1} deg"
        );
        // the exported BVH reads back: by its bone mapping exactly, and through joint positions
        // (a map naming its joints) to the same angles
        ok(
            d,
            &[
                "reconstruct",
                "g.bvh",
                "-o",
                "back.json",
                "--until",
                "raw",
                "--fps-out",
                "0",
            ],
        );
        let map = "units = \"cm\"\nwrist = \"hand\"\n[fingers]\n".to_string()
            + &vg_filter::FINGER_NAMES
                .iter()
                .map(|f| format!("{f} = [\"{f}_prox\", \"{f}_mid\", \"{f}_dist\"]\n"))
                .collect::<String>();
        std::fs::write(d.join("vgrasp.toml"), map).unwrap();
        ok(
            d,
            &[
                "reconstruct",
                "g.bvh",
                "--bvh-map",
                "vgrasp.toml",
                "-o",
                "fk.json",
                "--until",
                "raw",
                "--fps-out",
                "0",
            ],
        );
        for name in ["back.json", "fk.json"] {
            let back = self::frames(&json(&d.join(name)));
            assert_eq!(back.len(), frames.len());
            for (t, (a, b)) in frames.iter().zip(&back).enumerate() {
                for j in 0..20 {
                    assert!(
                        (a[j] - b[j]).abs() < 1e-3,
                        "{take}, {name}: frame {t}, joint {j}: {} against {}",
                        b[j],
                        a[j]
                    );
                }
            }
        }
        // the object is in front of the palm, within reach: 5-30 cm from the wrist
        let rel: Vec<f64> = info["object_in_wrist_frame_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let dist = rel.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((0.05..0.3).contains(&dist), "{take}: {rel:?}");
        // ... out along the fingers (the wrist frame's x once the left-handed file is mirrored;
        // a transposed rotation or a lost mirror puts it elsewhere)
        assert!(
            rel[0] > 0.1 && rel[0] > 2.0 * rel[1].abs(),
            "{take}: {rel:?}"
        );
        // a track that is not frame-aligned is refused
        if take == "mug1" {
            let other = shared("manipnet/cube_med2/cube_med.bvh").unwrap();
            let e = crate::fails(
                d,
                &[
                    "reconstruct",
                    hand.to_str().unwrap(),
                    "--object-track",
                    other.to_str().unwrap(),
                    "--grasp",
                    "auto",
                    "-o",
                    "bad.json",
                ],
            );
            assert!(e.contains("frame-aligned"), "{e}");
            assert!(!d.join("bad.json").exists());
        }
    }
}

/// A Mixamo-style full-body take, as an exporter writes one: `mixamorig:` names, centimetres, a
/// body whose spine and arms turn, both hands. Each hand is the vgrasp skeleton
/// ([`vg_filter::bvh::write_bvh`]'s), renamed (`RightHandIndex1..3`, a `RightHandIndexBase`
/// joint carrying the finger's rest direction, the tip an End Site); the left hand is its
/// mirror image.
pub mod mixamo {
    use std::io::Write;

    use vg_filter::Motion;
    use vg_filter::angles::HandSkeleton;
    use vg_filter::bvh::{Bvh, BvhJoint, Channel, write_bvh};

    const FINGERS: [&str; 5] = ["Thumb", "Index", "Middle", "Ring", "Pinky"];

    /// The header, and how many channels each hand's rows start after.
    pub struct Take {
        pub header: Bvh,
        right_at: usize,
        left_at: usize,
        /// Rotation channels of the left hand whose values the mirror negates.
        mirror: Vec<f64>,
    }

    fn joint(name: &str, parent: Option<usize>, offset: [f64; 3], ch: &[Channel]) -> BvhJoint {
        BvhJoint {
            name: name.into(),
            parent,
            offset,
            channels: ch.to_vec(),
            first_channel: 0,
            end_site: None,
        }
    }

    /// A take at 120 fps; `names` renames a hand joint's Mixamo name (for rigs with odd names).
    pub fn take(names: &dyn Fn(String) -> String) -> Take {
        use Channel::*;
        let rot = [Zrotation, Xrotation, Yrotation];
        let one = Motion::new(120.0, vec![[0.0; 20]]).unwrap();
        let hand =
            Bvh::parse(&write_bvh(&one, &HandSkeleton::default()), "h.bvh".as_ref()).unwrap();
        let mut j: Vec<BvhJoint> = Vec::new();
        let push = |j: &mut Vec<BvhJoint>, b: BvhJoint| {
            j.push(b);
            j.len() - 1
        };
        let hips = push(
            &mut j,
            joint(
                "mixamorig:Hips",
                None,
                [0.0; 3],
                &[
                    Xposition, Yposition, Zposition, Zrotation, Xrotation, Yrotation,
                ],
            ),
        );
        let chain = |j: &mut Vec<BvhJoint>, from: usize, names: &[&str], step: [f64; 3]| {
            let mut p = from;
            for n in names {
                p = push(j, joint(&format!("mixamorig:{n}"), Some(p), step, &rot));
            }
            p
        };
        let spine = chain(
            &mut j,
            hips,
            &["Spine", "Spine1", "Spine2"],
            [0.0, 10.0, 0.0],
        );
        chain(
            &mut j,
            spine,
            &["Neck", "Head", "HeadTop_End"],
            [0.0, 8.0, 1.0],
        );
        let mut hand_at = [0usize; 2];
        for (s, side) in ["Left", "Right"].iter().enumerate() {
            let sx = if s == 0 { -1.0 } else { 1.0 };
            let arm = chain(
                &mut j,
                spine,
                &[
                    &format!("{side}Shoulder"),
                    &format!("{side}Arm"),
                    &format!("{side}ForeArm"),
                ],
                [sx * 12.0, 0.0, 0.0],
            );
            // the hand: the vgrasp skeleton's joints under new names, x mirrored on the left
            let base = j.len();
            for (k, h) in hand.joints.iter().enumerate() {
                let name = match h.name.split_once('_') {
                    None => format!("{side}Hand"),
                    Some((f, seg)) => {
                        let f = FINGERS[vg_filter::FINGER_NAMES
                            .iter()
                            .position(|n| *n == f)
                            .unwrap()];
                        let seg = match seg {
                            "base" => "Base",
                            "prox" => "1",
                            "mid" => "2",
                            _ => "3",
                        };
                        format!("{side}Hand{f}{seg}")
                    }
                };
                let mut b = h.clone();
                b.name = names(format!("mixamorig:{name}"));
                b.parent = Some(h.parent.map_or(arm, |p| base + p));
                b.offset[0] *= sx;
                if let Some(e) = &mut b.end_site {
                    e[0] *= sx;
                }
                if k == 0 {
                    hand_at[s] = j.len();
                }
                j.push(b);
            }
        }
        for side in ["Left", "Right"] {
            let up = push(
                &mut j,
                joint(
                    &format!("mixamorig:{side}UpLeg"),
                    Some(hips),
                    [0.0; 3],
                    &rot,
                ),
            );
            chain(
                &mut j,
                up,
                &[
                    &format!("{side}Leg"),
                    &format!("{side}Foot"),
                    &format!("{side}ToeBase"),
                ],
                [0.0, -40.0, 0.0],
            );
        }
        // channels in file order
        let mut at = 0;
        for b in &mut j {
            b.first_channel = at;
            at += b.channels.len();
        }
        let (left_at, right_at) = (j[hand_at[0]].first_channel, j[hand_at[1]].first_channel);
        let mirror = hand
            .joints
            .iter()
            .flat_map(|h| h.channels.iter())
            .map(|c| match c {
                Xposition | Yrotation | Zrotation => -1.0,
                _ => 1.0,
            })
            .collect();
        Take {
            header: Bvh {
                joints: j,
                frame_time: 1.0 / 120.0,
                channels: at,
                data: Vec::new(),
                warnings: Vec::new(),
            },
            right_at,
            left_at,
            mirror,
        }
    }

    /// The vgrasp skeleton's row for `a` (what write_bvh writes: the base joints turned to the
    /// finger's rest direction and pronation).
    fn hand_row(a: &[f64; 20]) -> Vec<f64> {
        let skel = HandSkeleton::default();
        let mut r = vec![0.0; 6];
        for f in 0..5 {
            let q = &a[4 * f..4 * f + 4];
            r.extend([
                skel.base_yaw(f).to_degrees(),
                0.0,
                -vg_filter::angles::PRONATION_DEG[f],
            ]);
            r.extend([q[0], q[1], 0.0, q[2], 0.0, 0.0, q[3], 0.0, 0.0]);
        }
        r
    }

    impl Take {
        /// Writes `frames` rows: the body turning at frame `t`, the right hand at `right(t)`, the
        /// left at `left(t)`.
        pub fn write(
            &self,
            path: &std::path::Path,
            frames: usize,
            right: impl Fn(usize) -> [f64; 20],
            left: impl Fn(usize) -> [f64; 20],
        ) {
            let mut w = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
            self.header.write_header(&mut w, frames).unwrap();
            let mut row = vec![0.0; self.header.channels];
            for t in 0..frames {
                for (k, v) in row.iter_mut().enumerate() {
                    *v = 20.0 * (0.01 * t as f64 + k as f64).sin();
                }
                let r = hand_row(&right(t));
                row[self.right_at..self.right_at + r.len()].copy_from_slice(&r);
                let l = hand_row(&left(t));
                for (k, v) in l.iter().enumerate() {
                    row[self.left_at + k] = v * self.mirror[k];
                }
                Bvh::write_row(&mut w, &row).unwrap();
            }
            w.flush().unwrap();
        }
    }

    /// A grasp's angles at frame `t` (120 fps): every joint moving within its range; `phase`
    /// tells one hand from the other.
    pub fn grasp(t: usize, phase: f64) -> [f64; 20] {
        let s = (t as f64 / 120.0 * 1.5 + phase).sin();
        std::array::from_fn(|j| {
            let f = (j / 4) as f64;
            match j % 4 {
                1 => -8.0 + 4.0 * f + 6.0 * s,
                _ => 35.0 + 25.0 * s + 3.0 * f,
            }
        })
    }
}

/// A Mixamo-style rig, never seen before, is read by its names: the right hand by default, the
/// left with --hand left (its mirror image drives the model hand), units guessed from its size.
#[test]
fn mixamo_rigs_are_read_by_their_names() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let take = mixamo::take(&|n| n);
    take.write(
        &d.join("take.bvh"),
        240,
        |t| mixamo::grasp(t, 0.0),
        |t| mixamo::grasp(t, 2.0),
    );
    for (hand, phase) in [("right", 0.0), ("left", 2.0)] {
        let out = format!("{hand}.json");
        ok(
            d,
            &[
                "reconstruct",
                "take.bvh",
                "-o",
                &out,
                "--until",
                "raw",
                "--fps-out",
                "0",
                "--hand",
                hand,
            ],
        );
        let r = json(&d.join(&out));
        let det = &r["provenance"]["input"]["details"];
        assert_eq!(
            det["bvh_keypoint_rig"], "detected from names (numbered)",
            "{det}"
        );
        assert_eq!(
            det["metres_per_unit"], 0.01,
            "centimetres, from the hand's size"
        );
        assert_eq!(det["side"], hand);
        let got = frames(&r);
        assert_eq!(got.len(), 240);
        for (t, f) in got.iter().enumerate() {
            let want = mixamo::grasp(t, phase);
            for j in 0..20 {
                assert!(
                    (f[j] - want[j]).abs() < 1e-3,
                    "{hand} hand, frame {t}, joint {j}: {} against {}",
                    f[j],
                    want[j]
                );
            }
        }
    }
}

/// A rig whose names do not give every landmark is refused with its joints and a suggested map;
/// --write-bvh-map writes that map, and once filled in it reads the take.
#[test]
fn unknown_rigs_get_a_suggested_map() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let take = mixamo::take(&|n| n.replace("RightHandIndex2", "Bone_017"));
    take.write(
        &d.join("odd.bvh"),
        60,
        |t| mixamo::grasp(t, 0.0),
        |t| mixamo::grasp(t, 2.0),
    );
    let e = fails(d, &["reconstruct", "odd.bvh", "-o", "x.json"]);
    assert!(
        e.contains("odd.bvh")
            && e.contains("fingers.index[2] (PIP)")
            && e.contains("Bone_017")
            && e.contains("--write-bvh-map"),
        "{e}"
    );
    assert!(!d.join("x.json").exists());
    let msg = ok(
        d,
        &["reconstruct", "odd.bvh", "--write-bvh-map", "rig.toml"],
    );
    assert!(msg.contains("fill in fingers.index[2] (PIP)"), "{msg}");
    let map = std::fs::read_to_string(d.join("rig.toml")).unwrap();
    assert!(map.contains("units = \"cm\""), "{map}");
    // the unfilled entry is refused by name, then read once filled in
    let e = fails(
        d,
        &[
            "reconstruct",
            "odd.bvh",
            "--bvh-map",
            "rig.toml",
            "-o",
            "x.json",
        ],
    );
    assert!(
        e.contains("rig.toml") && e.contains("fill in the joint at the PIP"),
        "{e}"
    );
    let filled = map.replace(
        "\"mixamorig:RightHandIndex1\", \"\"",
        "\"mixamorig:RightHandIndex1\", \"mixamorig:Bone_017\"",
    );
    assert_ne!(filled, map, "{map}");
    std::fs::write(d.join("rig.toml"), filled).unwrap();
    ok(
        d,
        &[
            "reconstruct",
            "odd.bvh",
            "--bvh-map",
            "rig.toml",
            "-o",
            "ok.json",
            "--until",
            "raw",
            "--fps-out",
            "0",
        ],
    );
    let got = frames(&json(&d.join("ok.json")));
    for (t, f) in got.iter().enumerate() {
        let want = mixamo::grasp(t, 0.0);
        assert!(
            (0..20).all(|j| (f[j] - want[j]).abs() < 1e-3),
            "frame {t}: {f:?}"
        );
    }
}

/// A BVH of 100,000 frames streams: the reader keeps each frame's angles, never the file's rows
/// (8 bytes a channel: 151 MB here, beside the file's own 194 MB of text). The peak is compared
/// with the same command on 1,000 frames (the binary alone, with libtorch mapped, is about
/// 120 MB).
#[test]
fn a_long_bvh_streams_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let take = mixamo::take(&|n| n);
    let peak = |frames: usize| {
        let name = format!("take{frames}.bvh");
        take.write(
            &d.join(&name),
            frames,
            |t| mixamo::grasp(t, 0.0),
            |t| mixamo::grasp(t, 2.0),
        );
        ok(
            d,
            &[
                "reconstruct",
                &name,
                "-o",
                "out.json",
                "--until",
                "raw",
                "--report",
                "r.json",
            ],
        );
        let r = json(&d.join("r.json"));
        // at 120 fps: a quarter of the frames at 30 Hz
        assert_eq!(r["frames"], frames / 4);
        let mb = std::fs::metadata(d.join(&name)).unwrap().len() as f64 / 1e6;
        std::fs::remove_file(d.join(&name)).unwrap();
        (
            r["peak_memory_mb"]
                .as_f64()
                .expect("Linux reports the peak"),
            mb,
        )
    };
    let (small, _) = peak(1_000);
    let n = 100_000;
    let (long, file_mb) = peak(n);
    let rows_mb = (n * take.header.channels * 8) as f64 / (1024.0 * 1024.0);
    let grew = long - small;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "long BVH: a {file_mb:.0} MB file ({rows_mb:.0} MB of rows) took {grew:.0} MB more at its peak than 1,000 frames ({long:.0} against {small:.0} MB)"
        );
    }
    assert!(
        grew < 0.5 * rows_mb,
        "{n} frames took {grew:.0} MB more than 1,000 ({long:.0} against {small:.0} MB); the file is {file_mb:.0} MB, its rows {rows_mb:.0} MB"
    );
}

/// Keypoints from other estimators in the common 21-point layout: an OpenPose output folder (3-D,
/// millimetres, one file a frame) and a CSV in centimetres give back the angles they were made
/// from.
#[test]
fn openpose_folders_and_keypoint_csvs() {
    use vg_filter::angles::HandSkeleton;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let angles = |t: usize| -> [f64; 20] {
        std::array::from_fn(|j| {
            let s = (t as f64 * 0.2 + j as f64).sin();
            if j % 4 == 1 { 4.0 * s } else { 30.0 + 10.0 * s }
        })
    };
    let n = 12;
    let op = d.join("openpose");
    std::fs::create_dir(&op).unwrap();
    let mut csv = String::from("frame");
    for k in 0..21 {
        csv.push_str(&format!(",x{k},y{k},z{k}"));
    }
    csv.push('\n');
    for t in 0..n {
        let kp = HandSkeleton::default().keypoints(&angles(t));
        let mm: Vec<String> = kp
            .iter()
            .map(|p| format!("{},{},{},1", p[0] * 1e3, p[1] * 1e3, p[2] * 1e3))
            .collect();
        std::fs::write(
            op.join(format!("clip_{t:012}_keypoints.json")),
            format!(
                "{{\"version\":1.3,\"people\":[{{\"person_id\":[-1],\"pose_keypoints_2d\":[],\"hand_left_keypoints_3d\":[],\"hand_right_keypoints_3d\":[{}]}}]}}",
                mm.join(",")
            ),
        )
        .unwrap();
        let cm: Vec<String> = kp
            .iter()
            .flat_map(|p| p.iter().map(|v| format!("{}", v * 100.0)))
            .collect();
        csv.push_str(&format!("{t},{}\n", cm.join(",")));
    }
    std::fs::write(d.join("kp.csv"), csv).unwrap();
    for (input, extra) in [
        ("openpose", vec![]),
        ("kp.csv", vec!["--keypoint-units", "cm"]),
    ] {
        let mut args = vec![
            "reconstruct",
            input,
            "-o",
            "r.json",
            "--until",
            "raw",
            "--fps-out",
            "0",
        ];
        args.extend(extra);
        ok(d, &args);
        let r = json(&d.join("r.json"));
        let got = frames(&r);
        assert_eq!(got.len(), n, "{input}");
        for (t, f) in got.iter().enumerate() {
            let want = angles(t);
            assert!(
                (0..20).all(|j| (f[j] - want[j]).abs() < 1e-3),
                "{input}, frame {t}: {f:?} against {want:?}"
            );
        }
    }
    // the hand asked for is not in the files
    let e = fails(
        d,
        &["reconstruct", "openpose", "-o", "x.json", "--hand", "left"],
    );
    assert!(
        e.contains("openpose") && e.contains("no frame has a detected hand"),
        "{e}"
    );
    // a usage error (clap's exit 2)
    let out = crate::vgrasp(
        d,
        &[
            "reconstruct",
            "kp.csv",
            "-o",
            "x.json",
            "--keypoint-units",
            "furlong",
        ],
    );
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("furlong") && e.contains("metres per unit"),
        "{e}"
    );
}

/// A take with its object track records where the object was in the palm frame at the grasp,
/// with its rotation, the fingertips and its mesh; training with --object-from-track puts that
/// mesh there, and the recorded fingertips then lie on its surface (within 3 cm: they are
/// estimated beyond the last joints), which a transposed rotation or wrong units would not give
/// (a lost mirror would not show: both objects are nearly mirror-symmetric).
#[test]
fn the_recorded_object_is_placed_where_the_hand_held_it() {
    for (take, object) in [("cube_med2", "cube_med"), ("mug1", "mug1")] {
        let Some((dir, _)) = reconstruct_take_grasp(take, object, &["--until", "filtered"]) else {
            return;
        };
        let d = dir.path();
        let info =
            json(&d.join("g.json"))["provenance"]["input"]["details"]["object_track"].clone();
        assert!(
            info["mesh"]
                .as_str()
                .unwrap()
                .ends_with(&format!("{object}.obj")),
            "{info}"
        );
        assert_eq!(info["fingertips_in_palm_m"].as_array().unwrap().len(), 5);
        let err = ok(
            d,
            &[
                "train",
                "--reference",
                "g.json",
                "--object-from-track",
                "--steps",
                "600",
                "--out",
                "run",
            ],
        );
        let line = err
            .lines()
            .find(|l| l.contains("fingertips were"))
            .unwrap_or_else(|| panic!("{err}"));
        let mm: Vec<f64> = line
            .split("were ")
            .nth(1)
            .unwrap()
            .split(" mm")
            .next()
            .unwrap()
            .split(", ")
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(mm.len(), 5, "{line}");
        assert!(mm.iter().all(|&v| v < 30.0), "{take}: {line}");
        let cfg = std::fs::read_to_string(d.join("run/config.toml")).unwrap();
        assert!(
            cfg.contains("centre = [") && cfg.contains("kinds = [\"mesh\"]"),
            "{cfg}"
        );
        // a reference without a track has no object to place
        if take == "mug1" {
            let e = fails(
                d,
                &[
                    "train",
                    "--object-at",
                    "recorded",
                    "--steps",
                    "600",
                    "--out",
                    "none",
                ],
            );
            assert!(
                e.contains("records no object") && e.contains("--object-track"),
                "{e}"
            );
        }
    }
}

/// `vgrasp learn --object-from-track` on the mug take: the run trains with the recorded mesh where
/// the hand held it, on the reference as recorded (not bound to a sphere).
#[test]
fn learn_places_the_recorded_object_from_its_track() {
    let Some(hand) = shared("manipnet/mug1/rightHand.bvh") else {
        return;
    };
    let track = shared("manipnet/mug1/mug1.bvh").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = ok(
        d,
        &[
            "learn",
            hand.to_str().unwrap(),
            "--object-track",
            track.to_str().unwrap(),
            "--grasp",
            "auto",
            "--object-from-track",
            "--steps",
            "600",
            "--agents",
            "8",
            "--episodes",
            "1",
            "--out",
            "x",
        ],
    );
    assert!(!err.contains("bound to the"), "{err}");
    assert!(!d.join("x/reconstruction/reference-adapted.json").exists());
    let cfg = std::fs::read_to_string(d.join("x/config.toml")).unwrap();
    assert!(
        cfg.contains("centre = [") && cfg.contains("kinds = [\"mesh\"]"),
        "{cfg}"
    );
    assert_eq!(
        vg_train::util::sha256_file(&d.join("x/reference.json")).unwrap(),
        vg_train::util::sha256_file(&d.join("x/reconstruction/reference.json")).unwrap()
    );
}

/// `vgrasp eval --baseline` on `reference` at `lambda`: one episode without placement noise.
fn noiseless_baseline(d: &Path, reference: &str, lambda: &str) -> serde_json::Value {
    ok_json(
        d,
        &[
            "eval",
            "--baseline",
            "--reference",
            reference,
            "--lambda",
            lambda,
            "--jitter",
            "0",
            "--episodes",
            "1",
            "--json",
        ],
    )
}

/// `vgrasp adapt` binds each ManipNet take's closure to the model hand: the recorded fingertips
/// miss the training sphere (λ 0.75, where the environment places it) by centimetres, the
/// adapted ones press on it; the start of the motion stays the recording's, the file says what it
/// was made from, and on the mug the no-learning baseline now closes all five tips on the sphere
/// where on the recorded motion it never does.
#[test]
fn adapt_binds_the_manipnet_grasps_to_the_training_sphere() {
    for (take, object) in [("cube_med2", "cube_med"), ("mug1", "mug1")] {
        let Some((dir, _)) = reconstruct_take_grasp(take, object, &[]) else {
            return;
        };
        let d = dir.path();
        let report = ok_json(d, &["adapt", "g.json", "-o", "a.json", "--json"]);
        let gaps = |k: &str| -> Vec<f64> {
            report[k]["tip_gaps_mm"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (before, after) = (gaps("before"), gaps("after"));
        let worst = before.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        assert!(worst > 20.0, "{take}: recorded tip gaps {before:?} mm");
        // every tip presses on the surface (2 mm in by default), none deeper than 5 mm
        assert!(
            after.iter().all(|g| (-5.0..=0.5).contains(g)),
            "{take}: adapted tip gaps {after:?} mm"
        );
        let deepest = report["after"]["deepest_link_mm"].as_f64().unwrap();
        assert!(deepest < 2.0, "{take}: a phalanx {deepest} mm deep");
        let (g, a) = (json(&d.join("g.json")), json(&d.join("a.json")));
        assert_eq!(a["stage"], "adapted");
        assert_eq!(a["frames"][0], g["frames"][0], "{take}: the start moved");
        assert_eq!(
            a["frames"].as_array().unwrap().len(),
            g["frames"].as_array().unwrap().len()
        );
        let sha = vg_train::util::sha256_file(&d.join("g.json")).unwrap();
        assert_eq!(a["provenance"]["adapted"]["from_sha256"], sha.as_str());
        assert_eq!(a["provenance"]["input"], g["provenance"]["input"]);
        let grasp = |reference: &str, lambda: &str| {
            noiseless_baseline(d, reference, lambda)["grasp_rate"]
                .as_f64()
                .unwrap()
        };
        if take == "cube_med2" {
            // the box's window ends as its fingers close, faster than the motors: bound alone
            // (`--smooth 0`), the noiseless baseline never closes all five tips on the λ 0.9
            // sphere; held 0.5 s longer it does, and so it does when the final stage smooths
            // the closure over more frames (the default)
            let (g0, _) = reconstruct_take_grasp(take, object, &["--smooth", "0"]).unwrap();
            let d0 = g0.path();
            ok_json(d0, &["adapt", "g.json", "-o", "a.json", "--json"]);
            ok_json(
                d0,
                &["adapt", "g.json", "-o", "h.json", "--hold", "0.5", "--json"],
            );
            let (a0, h) = (json(&d0.join("a.json")), json(&d0.join("h.json")));
            let frames = |v: &serde_json::Value| v["frames"].as_array().unwrap().clone();
            assert_eq!(frames(&h).len(), frames(&a0).len() + 15);
            assert_eq!(frames(&h).last(), frames(&a0).last());
            let grasp0 = |reference: &str| {
                noiseless_baseline(d0, reference, "0.9")["grasp_rate"]
                    .as_f64()
                    .unwrap()
            };
            assert_eq!(grasp0("a.json"), 0.0, "the box grasped without the hold");
            assert_eq!(grasp0("h.json"), 1.0, "the held box did not grasp");
            assert_eq!(
                grasp("a.json", "0.9"),
                1.0,
                "the smoothed box did not grasp"
            );
        }
        if take == "mug1" {
            let grasp = |reference: &str| grasp(reference, "0.75");
            assert_eq!(
                grasp("g.json"),
                0.0,
                "the recorded mug grasp closed on the sphere"
            );
            assert_eq!(
                grasp("a.json"),
                1.0,
                "the adapted mug grasp did not close on it"
            );
        }
    }
}

/// `vgrasp adapt --sizes` stores a variant adapted to each size's sphere, with the reference's
/// frames; an environment on the file plays the variant for its object: the no-learning
/// baseline grasps and holds the 4 cm sphere, which on the bundled reference it never touches
/// with all five tips. A file that has variants is not adapted again.
#[test]
fn adapt_sizes_store_variants_the_environment_plays() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bundled = root().join("assets/reference/sphere.json");
    let b = bundled.to_str().unwrap();
    let report = ok_json(
        d,
        &["adapt", b, "-o", "f.json", "--sizes", "0.5,1.0", "--json"],
    );
    let sizes = report["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 2);
    for (v, (lambda, size)) in sizes.iter().zip([(0.5, 0.04), (1.0, 0.08)]) {
        assert_eq!(v["lambda"], lambda);
        assert!((v["size_m"].as_f64().unwrap() - size).abs() < 1e-12);
        let gaps = v["report"]["after"]["tip_gaps_mm"].as_array().unwrap();
        assert!(
            gaps.iter()
                .all(|g| (-5.0..=0.5).contains(&g.as_f64().unwrap())),
            "λ {lambda}: adapted tip gaps {gaps:?} mm"
        );
    }
    let f = json(&d.join("f.json"));
    let n = f["frames"].as_array().unwrap().len();
    let stored = f["sizes"].as_array().unwrap();
    assert_eq!(stored.len(), 2);
    for v in stored {
        assert_eq!(v["frames"].as_array().unwrap().len(), n);
    }
    assert_ne!(stored[0]["frames"], stored[1]["frames"]);
    let baseline = |reference: &str| noiseless_baseline(d, reference, "0.5");
    let (one, sized) = (baseline(b), baseline("f.json"));
    assert_eq!(
        one["grasp_rate"], 0.0,
        "the bundled reference grasped the 4 cm sphere"
    );
    assert_eq!(
        sized["grasp_rate"], 1.0,
        "its λ 0.5 variant did not grasp it"
    );
    assert_eq!(
        sized["hold_success"], 1.0,
        "its λ 0.5 variant did not hold it"
    );
    let err = fails(d, &["adapt", "f.json", "-o", "g.json"]);
    assert!(
        err.contains("f.json") && err.contains("size variants"),
        "{err}"
    );
    let err = fails(d, &["adapt", b, "-o", "g.json", "--sizes", "0.5,0"]);
    assert!(err.contains("--sizes"), "{err}");
    assert!(!d.join("g.json").exists());
}

/// `vgrasp adapt --shapes cube` adapts the closure to the cube itself: the bundled sphere closure
/// lays its fingers on the 6 cm cube's top and never touches it with more than two tips, where
/// the cube variant closes all five on its faces and holds it; the 8 cm cube, which the hand
/// cannot cage, is left out with `--drop-over` and said so. The file names the variant's shape.
#[test]
fn adapt_shapes_store_a_cube_variant_the_cube_plays() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bundled = root().join("assets/reference/sphere.json");
    let b = bundled.to_str().unwrap();
    let report = ok_json(
        d,
        &[
            "adapt",
            b,
            "-o",
            "c.json",
            "--sizes",
            "0.75,1.0",
            "--shapes",
            "cube",
            "--drop-over",
            "5",
            "--json",
        ],
    );
    let sizes = report["sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 2);
    assert_eq!(sizes[0]["object"], "cube");
    assert!(sizes[0]["miss_mm"].as_f64().unwrap() <= 5.0, "{}", sizes[0]);
    assert_eq!(sizes[0]["dropped"], false);
    assert!(sizes[1]["miss_mm"].as_f64().unwrap() > 5.0, "{}", sizes[1]);
    assert_eq!(sizes[1]["dropped"], true);
    let f = json(&d.join("c.json"));
    let stored = f["sizes"].as_array().unwrap();
    assert_eq!(stored.len(), 1, "the 8 cm cube's variant was stored");
    assert_eq!(stored[0]["object"], "cube");
    let cube = |reference: &str| {
        ok_json(
            d,
            &[
                "eval",
                "--baseline",
                "--object",
                "cube",
                "--reference",
                reference,
                "--lambda",
                "0.75",
                "--jitter",
                "0",
                "--episodes",
                "1",
                "--json",
            ],
        )
    };
    let tips = |v: &serde_json::Value| -> usize {
        v["per_episode"][0]["tip_contact_steps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s.as_u64().unwrap() > 0)
            .count()
    };
    let (one, shaped) = (cube(b), cube("c.json"));
    assert!(
        tips(&one) <= 2,
        "the sphere closure touched the cube with {} tips",
        tips(&one)
    );
    assert_eq!(one["grasp_rate"], 0.0);
    assert_eq!(
        shaped["grasp_rate"], 1.0,
        "the cube variant did not grasp the cube"
    );
    assert_eq!(
        shaped["hold_success"], 1.0,
        "the cube variant did not hold the cube"
    );
    let err = fails(d, &["adapt", b, "-o", "g.json", "--shapes", "cube,cube"]);
    assert!(err.contains("--shapes") && err.contains("twice"), "{err}");
    let err = fails(
        d,
        &["adapt", b, "-o", "g.json", "--sizes", "1", "--drop-over=-1"],
    );
    assert!(err.contains("--drop-over"), "{err}");
    assert!(!d.join("g.json").exists());
}

/// `vgrasp adapt` refuses a missing file and a bad size, naming them, and writes nothing.
#[test]
fn adapt_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = fails(d, &["adapt", "none.json", "-o", "a.json"]);
    assert!(err.contains("none.json"), "{err}");
    let bundled = root().join("assets/reference/sphere.json");
    let err = fails(
        d,
        &[
            "adapt",
            bundled.to_str().unwrap(),
            "-o",
            "a.json",
            "--lambda",
            "0",
        ],
    );
    assert!(err.contains("--lambda"), "{err}");
    let err = fails(
        d,
        &[
            "adapt",
            bundled.to_str().unwrap(),
            "-o",
            "a.json",
            "--clear-lambda",
            "0",
        ],
    );
    assert!(err.contains("--clear-lambda"), "{err}");
    assert!(!d.join("a.json").exists());
}
