//! `vgrasp eval --record`: the MCAP file read back with the `mcap` crate.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{fails, json, ok, root};

/// Control rate of the bundled policy's environment, Hz.
const CONTROL_HZ: f64 = 30.0;

/// Frames of one episode on the bundled reference: the reference resampled at the control
/// rate up to its last frame, one frame after reset and one per step.
fn frames_per_episode() -> usize {
    let r = json(&root().join("assets/reference/sphere.json"));
    let (n, fps) = (
        r["frames"].as_array().unwrap().len(),
        r["fps"].as_f64().unwrap(),
    );
    ((n - 1) as f64 / fps * CONTROL_HZ + 1e-9).floor() as usize + 1
}

/// Every message of a file: (topic, log time, publish time, parsed JSON), in file order.
pub fn messages(path: &Path) -> Vec<(String, u64, u64, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&m.data)
                .unwrap_or_else(|e| panic!("{}: a message is not JSON: {e}", m.channel.topic));
            (m.channel.topic.clone(), m.log_time, m.publish_time, v)
        })
        .collect()
}

#[test]
fn eval_records_two_episodes_for_foxglove() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = ok(
        d,
        &[
            "eval",
            "--episodes",
            "2",
            "--seed",
            "4",
            "--json",
            "--record",
            "eval.mcap",
        ],
    );
    assert!(err.contains("eval.mcap"), "{err}");
    let path = d.join("eval.mcap");
    let bytes = std::fs::read(&path).unwrap();

    // channels and schemas
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let want = [
        ("/scene", "foxglove.SceneUpdate"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/joints", "vgrasp.Joints"),
        ("/contacts", "vgrasp.Contacts"),
        ("/reward", "vgrasp.Reward"),
    ];
    let mut topics: BTreeMap<String, u16> = BTreeMap::new();
    for c in summary.channels.values() {
        let schema = c.schema.as_ref().expect("every channel has a schema");
        let expected = want
            .iter()
            .find(|(t, _)| *t == c.topic)
            .unwrap_or_else(|| panic!("unexpected topic {}", c.topic));
        assert_eq!(schema.name, expected.1, "{}", c.topic);
        assert_eq!(schema.encoding, "jsonschema", "{}", c.topic);
        assert_eq!(c.message_encoding, "json", "{}", c.topic);
        let text: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(text["title"], expected.1, "the schema text names its type");
        assert_eq!(text["type"], "object");
        topics.insert(c.topic.clone(), c.id);
    }
    assert_eq!(topics.len(), want.len(), "{topics:?}");
    assert!(
        summary
            .metadata_indexes
            .iter()
            .any(|m| m.name == "vgrasp.recording")
    );

    // counts: every frame on the per-frame topics, every step on /reward
    let n = frames_per_episode();
    let stats = summary.stats.as_ref().expect("statistics");
    let count = |t: &str| stats.channel_message_counts[&topics[t]];
    for t in ["/scene", "/tf", "/joints", "/contacts"] {
        assert_eq!(count(t), 2 * n as u64, "{t}");
    }
    assert_eq!(count("/reward"), 2 * (n as u64 - 1));

    // the clock: simulation time, one episode after the other
    let all = messages(&path);
    let scene: Vec<_> = all.iter().filter(|m| m.0 == "/scene").collect();
    let joints: Vec<_> = all.iter().filter(|m| m.0 == "/joints").collect();
    assert!(all.iter().all(|m| m.1 == m.2), "log time = publish time");
    assert_eq!(scene[0].1, 0, "the first reset is at 0");
    let dt = (1e9 / CONTROL_HZ).round() as i64;
    for (k, ep) in scene.chunks(n).enumerate() {
        for w in ep.windows(2) {
            let gap = w[1].1 as i64 - w[0].1 as i64;
            assert!((gap - dt).abs() <= 1, "episode {k}: frames {gap} ns apart");
        }
    }
    let gap = scene[n].1 - scene[n - 1].1;
    assert_eq!(gap, 1_000_000_000, "the second episode starts 1 s later");
    for (i, m) in joints.iter().enumerate() {
        let (k, t) = (i / n, i % n);
        assert_eq!(m.3["episode"], k);
        assert_eq!(m.3["step"], t);
        let time = m.3["time"].as_f64().unwrap();
        assert!((time - t as f64 / CONTROL_HZ).abs() < 1e-9);
        let start = scene[k * n].1;
        assert_eq!(m.1, start + (time * 1e9).round() as u64);
        assert_eq!(m.3["names"].as_array().unwrap().len(), 20);
        assert_eq!(m.3["sim_deg"].as_array().unwrap().len(), 20);
        assert_eq!(m.3["reference_deg"].as_array().unwrap().len(), 20);
    }
    let rewards: Vec<_> = all.iter().filter(|m| m.0 == "/reward").collect();
    assert_eq!(rewards[0].1, scene[1].1, "step 0's reward at frame 1");
    for name in [
        "rot",
        "vel",
        "end",
        "dist",
        "contact",
        "centroid",
        "imitation",
        "adaptive",
    ] {
        assert!(
            rewards[0].3["terms"][name].is_number(),
            "reward term {name}"
        );
    }
    let contacts: Vec<_> = all.iter().filter(|m| m.0 == "/contacts").collect();
    assert!(contacts[0].3["penetration_mm"].is_null());
    assert!(contacts[1].3["penetration_mm"].as_f64().unwrap() >= 0.0);
    assert_eq!(contacts[1].3["tip_contact"].as_array().unwrap().len(), 5);

    // one scene update in detail
    let s = &scene[n / 2].3;
    assert!(s["deletions"].as_array().unwrap().is_empty());
    let entities: BTreeMap<&str, &serde_json::Value> = s["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["id"].as_str().unwrap(), e))
        .collect();
    let ids: Vec<&str> = entities.keys().copied().collect();
    assert_eq!(
        ids,
        [
            "hand",
            "object",
            "object_com",
            "palm",
            "reference_hand",
            "tip_centroid",
            "tips"
        ]
    );
    for e in entities.values() {
        assert_eq!(e["frame_id"], "world");
        assert_eq!(e["timestamp"]["sec"], scene[n / 2].1 / 1_000_000_000);
        assert_eq!(e["timestamp"]["nsec"], scene[n / 2].1 % 1_000_000_000);
        for field in [
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "lines",
            "triangles",
            "texts",
            "models",
            "metadata",
        ] {
            assert!(e[field].is_array(), "{field} of {}", e["id"]);
        }
    }
    let len = |id: &str, f: &str| entities[id][f].as_array().unwrap().len();
    assert_eq!(len("palm", "cubes"), 1);
    assert_eq!(len("hand", "cylinders"), 15, "a cylinder per phalanx");
    assert_eq!(len("hand", "spheres"), 30, "two end caps per phalanx");
    assert_eq!(len("tips", "spheres"), 5);
    assert_eq!(len("reference_hand", "cylinders"), 15);
    assert_eq!(len("object", "spheres"), 1, "the bundled policy's sphere");
    let color = |id: &str, f: &str| entities[id][f][0]["color"].clone();
    let (c, r) = (
        color("tip_centroid", "spheres"),
        color("object_com", "spheres"),
    );
    assert!(c["b"].as_f64() > c["r"].as_f64(), "the centroid is blue");
    assert!(r["r"].as_f64() > r["b"].as_f64(), "the COM is red");
    let reference = color("reference_hand", "cylinders");
    assert!(reference["a"].as_f64().unwrap() < 1.0, "translucent");
    assert!(reference["r"].as_f64() > reference["g"].as_f64(), "red");
    let meta: BTreeMap<&str, &str> = entities["object"]["metadata"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| (kv["key"].as_str().unwrap(), kv["value"].as_str().unwrap()))
        .collect();
    assert_eq!(meta["kind"], "sphere");
    assert_eq!(meta["lambda"], "0.75");
    let d = entities["object"]["spheres"][0]["size"]["x"]
        .as_f64()
        .unwrap();
    let size: f64 = meta["size_m"].parse().unwrap();
    assert!(d > 0.0 && (d - size).abs() < 1e-12, "sphere diameter {d}");

    // transforms: a tree rooted at world
    let tf = &all.iter().find(|m| m.0 == "/tf").unwrap().3;
    let children: Vec<&str> = tf["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            assert_eq!(t["parent_frame_id"], "world");
            t["child_frame_id"].as_str().unwrap()
        })
        .collect();
    for c in ["palm", "object", "thumb_proximal", "pinky_distal"] {
        assert!(children.contains(&c), "{c} in {children:?}");
    }
}

#[test]
fn bad_record_paths_fail_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let err = fails(d, &["eval", "--episodes", "1", "--record", "out.json"]);
    assert!(err.contains("out.json") && err.contains(".mcap"), "{err}");
    let err = fails(d, &["eval", "--episodes", "1", "--record", "no/out.mcap"]);
    assert!(err.contains("no/out.mcap"), "{err}");
    assert_eq!(
        std::fs::read_dir(d).unwrap().count(),
        0,
        "nothing is written"
    );
}
