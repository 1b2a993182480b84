//! `vgrasp export`: BVH that `vgrasp reconstruct` reads back, binary glTF that the `gltf`
//! crate reads back, and clean errors.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{fails, json, ok, root};

/// Control rate of the bundled policy's environment, Hz.
const CONTROL_HZ: f64 = 30.0;

fn bundled(rel: &str) -> String {
    root().join(rel).to_str().unwrap().to_string()
}

/// The angles of a reference file, degrees.
fn frames(path: &Path) -> (f64, Vec<Vec<f64>>) {
    let v = json(path);
    let frames = v["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            f.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    (v["fps"].as_f64().unwrap(), frames)
}

fn assert_close(a: &[Vec<f64>], b: &[Vec<f64>], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: frame counts");
    let mut worst = 0.0f64;
    for (t, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.len(), 20, "{what}: frame {t}");
        assert_eq!(y.len(), 20, "{what}: frame {t}");
        for j in 0..20 {
            worst = worst.max((x[j] - y[j]).abs());
            assert!(
                (x[j] - y[j]).abs() <= tol,
                "{what}: frame {t} joint {j}: {} vs {}",
                x[j],
                y[j]
            );
        }
    }
    assert!(worst.is_finite());
}

/// Walks a BVH by the grammar BVH importers (Blender's among them) read: `HIERARCHY`, one
/// `ROOT`, nested `JOINT`s and `End Site`s each with `OFFSET x y z` and (joints) `CHANNELS n
/// ...`, then `MOTION`, `Frames: n`, `Frame Time: dt` and n rows of one value per channel.
/// Returns (joint names, end sites, frames).
fn check_bvh_grammar(text: &str) -> (Vec<String>, usize, usize) {
    const CHANNELS: [&str; 6] = [
        "Xposition",
        "Yposition",
        "Zposition",
        "Xrotation",
        "Yrotation",
        "Zrotation",
    ];
    let (hierarchy, motion) = text.split_once("MOTION").expect("a MOTION section");
    let mut tok = hierarchy.split_whitespace().peekable();
    assert_eq!(tok.next(), Some("HIERARCHY"));
    assert_eq!(tok.next(), Some("ROOT"));
    let mut names = Vec::new();
    let mut channels = 0;
    let mut end_sites = 0;
    let offset = |tok: &mut std::iter::Peekable<std::str::SplitWhitespace<'_>>| {
        assert_eq!(tok.next(), Some("OFFSET"));
        for _ in 0..3 {
            let x: f64 = tok.next().unwrap().parse().expect("an OFFSET number");
            assert!(x.is_finite());
        }
    };
    // (joint name) stack of open braces
    let mut stack: Vec<bool> = Vec::new();
    let mut name = tok.next().unwrap().to_string();
    loop {
        // a joint: name { OFFSET CHANNELS children }
        names.push(name.clone());
        assert_eq!(tok.next(), Some("{"), "after {name}");
        offset(&mut tok);
        assert_eq!(tok.next(), Some("CHANNELS"), "{name}");
        let n: usize = tok.next().unwrap().parse().unwrap();
        for _ in 0..n {
            let c = tok.next().unwrap();
            assert!(CHANNELS.contains(&c), "{name}: channel {c}");
        }
        channels += n;
        stack.push(true);
        // children or closing braces
        loop {
            match tok.next() {
                Some("JOINT") => {
                    name = tok.next().unwrap().to_string();
                    break;
                }
                Some("End") => {
                    assert_eq!(tok.next(), Some("Site"));
                    assert_eq!(tok.next(), Some("{"));
                    offset(&mut tok);
                    assert_eq!(tok.next(), Some("}"));
                    end_sites += 1;
                }
                Some("}") => {
                    stack.pop().expect("balanced braces");
                    if stack.is_empty() {
                        assert_eq!(tok.next(), None, "one ROOT, nothing after it");
                        let mut lines = motion.lines().filter(|l| !l.trim().is_empty());
                        let frames: usize = lines
                            .next()
                            .unwrap()
                            .strip_prefix("Frames:")
                            .expect("Frames:")
                            .trim()
                            .parse()
                            .unwrap();
                        let dt: f64 = lines
                            .next()
                            .unwrap()
                            .strip_prefix("Frame Time:")
                            .expect("Frame Time:")
                            .trim()
                            .parse()
                            .unwrap();
                        assert!(dt > 0.0);
                        let rows: Vec<&str> = lines.collect();
                        assert_eq!(rows.len(), frames, "one row per frame");
                        for r in rows {
                            let v: Vec<f64> =
                                r.split_whitespace().map(|x| x.parse().unwrap()).collect();
                            assert_eq!(v.len(), channels, "one value per channel");
                        }
                        return (names, end_sites, frames);
                    }
                }
                other => panic!("unexpected {other:?} in the hierarchy"),
            }
        }
    }
}

/// The 20 joint angles per frame of `vgrasp reconstruct BVH --until raw`.
fn reconstruct_raw(d: &Path, bvh: &str) -> (f64, Vec<Vec<f64>>) {
    let out = format!("{bvh}.json");
    ok(d, &["reconstruct", bvh, "-o", &out, "--until", "raw"]);
    frames(&d.join(out))
}

#[test]
fn reference_bvh_round_trips_through_reconstruct() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let reference = root().join("assets/reference/sphere.json");
    for hand in ["normal", "long"] {
        let bvh = format!("ref-{hand}.bvh");
        ok(
            d,
            &[
                "export",
                "--reference",
                reference.to_str().unwrap(),
                "--hand",
                hand,
                "-o",
                &bvh,
            ],
        );
        let text = std::fs::read_to_string(d.join(&bvh)).unwrap();
        let (names, end_sites, n) = check_bvh_grammar(&text);
        assert_eq!(end_sites, 5);
        assert_eq!(
            names.len(),
            1 + 5 * 4,
            "hand + per finger base, prox, mid, dist"
        );
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "joint names are unique");
        let (fps, want) = frames(&reference);
        assert_eq!(n, want.len());
        let (back_fps, back) = reconstruct_raw(d, &bvh);
        assert!((back_fps - fps).abs() < 1e-6, "{back_fps} fps");
        assert_close(&back, &want, 0.01, &bvh);
    }
}

/// Per child frame, its translation at every frame, m.
type Translations = BTreeMap<String, Vec<[f64; 3]>>;

/// The `/joints` simulated angles and `/tf` link translations of an `eval --record` file.
fn recorded(path: &Path) -> (Vec<Vec<f64>>, Translations) {
    let bytes = std::fs::read(path).unwrap();
    let mut joints = Vec::new();
    let mut tf = Translations::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/joints" => joints.push(
                v["sim_deg"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect(),
            ),
            "/tf" => {
                for t in v["transforms"].as_array().unwrap() {
                    let p = &t["translation"];
                    tf.entry(t["child_frame_id"].as_str().unwrap().into())
                        .or_default()
                        .push(["x", "y", "z"].map(|k| p[k].as_f64().unwrap()));
                }
            }
            _ => {}
        }
    }
    (joints, tf)
}

#[test]
fn policy_episode_exports_match_its_recording() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let policy = bundled("assets/policy/sphere.json");
    let common = ["--policy", policy.as_str(), "--seed", "2"];
    let with = |extra: &[&'static str]| -> Vec<String> {
        extra
            .iter()
            .map(|s| s.to_string())
            .chain(common.iter().map(|s| s.to_string()))
            .collect()
    };
    let run = |args: Vec<String>| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(d, &a)
    };
    run(with(&["export", "-o", "ep.bvh"]));
    run(with(&["export", "-o", "ep.glb"]));
    run(with(&["eval", "--episodes", "1", "--record", "ep.mcap"]));
    let (sim, tf) = recorded(&d.join("ep.mcap"));
    let n = sim.len();
    assert!(n > 10, "{n} frames");

    // BVH: the simulated angles, read back by reconstruct
    let text = std::fs::read_to_string(d.join("ep.bvh")).unwrap();
    let (_, _, frames_in_bvh) = check_bvh_grammar(&text);
    assert_eq!(frames_in_bvh, n, "a BVH frame per recorded frame");
    let (fps, back) = reconstruct_raw(d, "ep.bvh");
    assert!((fps - CONTROL_HZ).abs() < 1e-6, "{fps}");
    assert_close(&back, &sim, 0.01, "ep.bvh vs /joints");

    // glb: nodes, channels, samples, and the poses of the recording
    let bytes = std::fs::read(d.join("ep.glb")).unwrap();
    let g = gltf::Gltf::from_slice(&bytes).expect("a valid glb");
    let blob = g.blob.as_deref();
    let names: Vec<String> = g
        .nodes()
        .map(|n| n.name().unwrap_or("").to_string())
        .collect();
    let mut want = vec!["world", "palm", "object"];
    want.extend(vg_hand::LINK_NAMES);
    for w in &want {
        assert_eq!(
            names.iter().filter(|n| n == w).count(),
            1,
            "node {w} in {names:?}"
        );
    }
    let scene = g.default_scene().expect("a default scene");
    let world: Vec<_> = scene.nodes().collect();
    assert_eq!(world.len(), 1);
    assert_eq!(world[0].name(), Some("world"));
    assert_eq!(
        world[0].children().count(),
        17,
        "palm, 15 phalanges, object"
    );
    for node in world[0].children() {
        let mesh = node.mesh().expect("every body has a mesh");
        for p in mesh.primitives() {
            let pos = p.get(&gltf::Semantic::Positions).unwrap();
            assert!(
                pos.min().is_some() && pos.max().is_some(),
                "POSITION bounds"
            );
            assert!(p.indices().is_some());
        }
    }
    let anims: Vec<_> = g.animations().collect();
    assert_eq!(anims.len(), 1);
    let mut animated: BTreeMap<(String, String), usize> = BTreeMap::new();
    for ch in anims[0].channels() {
        assert_eq!(
            ch.sampler().interpolation(),
            gltf::animation::Interpolation::Linear
        );
        let node = ch.target().node().name().unwrap().to_string();
        let reader = ch.reader(|_| blob);
        let times: Vec<f32> = reader.read_inputs().unwrap().collect();
        assert_eq!(times.len(), n, "{node}: a sample per frame");
        for (i, t) in times.iter().enumerate() {
            assert!(
                (*t as f64 - i as f64 / CONTROL_HZ).abs() < 1e-5,
                "{node}: t {t}"
            );
        }
        let path = match reader.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Translations(it) => {
                let v: Vec<[f32; 3]> = it.collect();
                assert_eq!(v.len(), n);
                if let Some(rec) = tf.get(&node) {
                    for (a, b) in v.iter().zip(rec) {
                        for k in 0..3 {
                            assert!((a[k] as f64 - b[k]).abs() < 1e-5, "{node}: {a:?} vs {b:?}");
                        }
                    }
                } else {
                    panic!("{node} is not in /tf");
                }
                "translation"
            }
            gltf::animation::util::ReadOutputs::Rotations(r) => {
                let v: Vec<[f32; 4]> = r.into_f32().collect();
                assert_eq!(v.len(), n);
                for q in &v {
                    let norm = q.iter().map(|x| x * x).sum::<f32>().sqrt();
                    assert!((norm - 1.0).abs() < 1e-4, "{node}: unit quaternions");
                }
                "rotation"
            }
            _ => panic!("{node}: only translations and rotations are animated"),
        };
        *animated.entry((node, path.into())).or_default() += 1;
    }
    let mut bodies = vec!["palm"];
    bodies.extend(vg_hand::LINK_NAMES);
    for b in bodies {
        for p in ["translation", "rotation"] {
            assert_eq!(animated.get(&(b.into(), p.into())), Some(&1), "{b} {p}");
        }
    }
}

#[test]
fn reference_glb_has_the_hand_alone() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let reference = root().join("assets/reference/sphere.json");
    ok(
        d,
        &[
            "export",
            "--reference",
            reference.to_str().unwrap(),
            "-o",
            "ref.glb",
        ],
    );
    let (_, want) = frames(&reference);
    let g = gltf::Gltf::from_slice(&std::fs::read(d.join("ref.glb")).unwrap()).unwrap();
    assert_eq!(g.nodes().count(), 17, "world, palm, 15 phalanges");
    assert!(g.nodes().all(|n| n.name() != Some("object")));
    let anim = g.animations().next().unwrap();
    assert_eq!(anim.channels().count(), 32);
    let blob = g.blob.as_deref();
    for ch in anim.channels() {
        let times: Vec<f32> = ch.reader(|_| blob).read_inputs().unwrap().collect();
        assert_eq!(times.len(), want.len());
    }
}

#[test]
fn bad_exports_name_the_file_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let reference = bundled("assets/reference/sphere.json");
    let err = fails(
        d,
        &["export", "--reference", "missing.json", "-o", "out.bvh"],
    );
    assert!(err.contains("missing.json"), "{err}");
    let err = fails(d, &["export", "--reference", &reference, "-o", "out.fbx"]);
    assert!(
        err.contains("out.fbx") && err.contains(".bvh") && err.contains(".glb"),
        "{err}"
    );
    let err = fails(d, &["export", "--reference", &reference, "-o", "out"]);
    assert!(err.contains("out"), "{err}");
    let err = fails(d, &["export", "-o", "out.glb"]);
    assert!(
        err.contains("--reference") && err.contains("--policy"),
        "{err}"
    );
    let err = fails(
        d,
        &["export", "--reference", &reference, "-o", "no/out.glb"],
    );
    assert!(err.contains("no/out.glb"), "{err}");
    std::fs::write(d.join("broken.json"), "{\"format\": ").unwrap();
    let err = fails(
        d,
        &["export", "--reference", "broken.json", "-o", "out.glb"],
    );
    assert!(err.contains("broken.json"), "{err}");
    let left: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["broken.json"], "nothing else is written");
}

/// `vgrasp export-policy` writes the bundled policy as ONNX through the Python package (its
/// outputs are checked against the Rust policy's by crates/vg-py/tests/test_policy.py), and
/// refuses a missing policy without writing anything.
#[test]
fn export_policy_writes_onnx_and_refuses_a_missing_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("policy.onnx");
    let stdout = crate::ok_stdout(dir.path(), &["export-policy", "-o", "policy.onnx"]);
    assert!(stdout.contains("policy.onnx"), "{stdout}");
    let bytes = std::fs::read(&out).unwrap();
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    // the graph's name and the producer are stored as plain strings in the protobuf
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.contains("vgrasp_policy") && text.contains("actor.0.weight"));

    let err = fails(
        dir.path(),
        &["export-policy", "nope.json", "-o", "other.onnx"],
    );
    assert!(err.contains("nope.json: no such policy file"), "{err}");
    assert!(!dir.path().join("other.onnx").exists());
}
