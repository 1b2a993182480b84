//! Recorded episodes as an MCAP file that Foxglove opens into a 3D view (what `vgrasp eval
//! --record` writes).
//!
//! Every message is JSON (message encoding `json`) described by a JSON schema (schema encoding
//! `jsonschema`) embedded in the file. Two topics use Foxglove's well-known schemas, by name, so
//! its 3D panel draws them with no set-up; the schema text written for them describes the fields
//! this file fills in.
//!
//! | topic | schema | one message per | what |
//! |---|---|---|---|
//! | `/scene` | `foxglove.SceneUpdate` | frame | entities `palm` (cube), `hand` (phalanx capsules as cylinders + spheres), `tips` (fingertip balls, green while touching), `object`, `tip_centroid` (blue), `object_com` (red), `reference_hand` (red, translucent) |
//! | `/tf` | `foxglove.FrameTransforms` | frame | `world` → `palm`, `object` and each of the 15 phalanges ([`vg_hand::LINK_NAMES`]) |
//! | `/joints` | `vgrasp.Joints` | frame | the 20 joint names ([`vg_filter::JOINT_NAMES`]), simulated and reference angles and their difference, degrees |
//! | `/contacts` | `vgrasp.Contacts` | frame | which fingertips touch the object, their count, the step's deepest penetration (mm; `null` on the frame after reset) |
//! | `/reward` | `vgrasp.Reward` | step | the reward terms by name ([`vg_env::reward::REWARD_TERM_NAMES`]), their weights and the total |
//!
//! A frame is the scene after reset or after a step, so an episode of `n` steps has `n + 1`
//! frames and `n` `/reward` messages (step `i`'s at the time of frame `i + 1`). Everything is in
//! the `world` frame, metres, Z up.
//!
//! **Time.** Log time = publish time = simulation time in nanoseconds: the first episode's reset
//! is at 0 and frame `t` of an episode at `t / control-hz` after its reset. Several episodes are
//! laid one after another: each starts [`EPISODE_GAP_S`] after the previous one's last frame
//! (their start times are in the `vgrasp.recording` metadata record and every message carries
//! its `episode` index).

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use anyhow::{Context, Result, ensure};
use mcap::records::{MessageHeader, Metadata};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use vg_env::reward::REWARD_TERM_NAMES;
use vg_env::{ObjectKind, SceneState, StepInfo};
use vg_filter::{FINGER_NAMES, JOINT_NAMES};
use vg_hand::LINK_NAMES;

/// The root frame of every recording.
pub const WORLD_FRAME: &str = "world";

/// Pause between consecutive episodes in one recording, s.
pub const EPISODE_GAP_S: f64 = 1.0;

/// The topics, with their schema names, in the order they are written.
pub const TOPICS: [(&str, &str); 5] = [
    ("/tf", "foxglove.FrameTransforms"),
    ("/scene", "foxglove.SceneUpdate"),
    ("/joints", "vgrasp.Joints"),
    ("/contacts", "vgrasp.Contacts"),
    ("/reward", "vgrasp.Reward"),
];

/// One episode to record: its frames and what each step measured, as `vg_train::run_episode`
/// keeps them with `record = true`.
#[derive(Debug, Clone, Copy)]
pub struct RecordedEpisode<'a> {
    /// The scene after reset and after every step (`steps.len() + 1` frames).
    pub frames: &'a [SceneState],
    /// Every step's reward terms, contacts and penetration.
    pub steps: &'a [StepInfo],
}

impl<'a> RecordedEpisode<'a> {
    /// An episode from its frames and steps.
    pub fn new(frames: &'a [SceneState], steps: &'a [StepInfo]) -> Self {
        RecordedEpisode { frames, steps }
    }
}

/// What [`write_mcap`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordStats {
    /// Episodes recorded.
    pub episodes: usize,
    /// Frames over all episodes.
    pub frames: usize,
    /// Messages over all topics.
    pub messages: u64,
    /// Each episode's start (its reset) on the file's clock, s.
    pub episode_start_s: Vec<f64>,
    /// The last message's time, s.
    pub end_s: f64,
    /// File size, bytes.
    pub bytes: u64,
}

/// Checks `episodes` before anything is written: at least one, each with one frame more than
/// steps, frame times increasing.
pub fn check_episodes(episodes: &[RecordedEpisode<'_>]) -> Result<()> {
    ensure!(!episodes.is_empty(), "no episodes to record");
    for (k, ep) in episodes.iter().enumerate() {
        ensure!(
            !ep.frames.is_empty() && ep.frames.len() == ep.steps.len() + 1,
            "episode {k}: {} frames for {} steps (expected one frame more than steps; was it run with record = true?)",
            ep.frames.len(),
            ep.steps.len()
        );
        for w in ep.frames.windows(2) {
            ensure!(
                w[1].time > w[0].time,
                "episode {k}: frame times must increase ({} s then {} s)",
                w[0].time,
                w[1].time
            );
        }
    }
    Ok(())
}

/// Writes `episodes` as an MCAP file to `out` (zstd chunks) and gives `out` back with what was
/// written. See the module doc for the topics and the clock.
pub fn write_mcap<W: Write + Seek>(
    out: W,
    episodes: &[RecordedEpisode<'_>],
) -> Result<(W, RecordStats)> {
    check_episodes(episodes)?;
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(format!("vgrasp {}", env!("CARGO_PKG_VERSION")));
    let mut w = opts.create(out).context("cannot start the MCAP file")?;
    let stats = write_episodes(&mut w, episodes)?;
    w.finish().context("cannot finish the MCAP file")?;
    let mut out = w.into_inner();
    let bytes = out.stream_position().context("cannot write")?;
    Ok((out, RecordStats { bytes, ..stats }))
}

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round().max(0.0) as u64
}

fn write_episodes<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    episodes: &[RecordedEpisode<'_>],
) -> Result<RecordStats> {
    let mut channels = BTreeMap::new();
    for (topic, schema) in TOPICS {
        let text = serde_json::to_vec(&schema::for_name(schema))?;
        let sid = w.add_schema(schema, "jsonschema", &text)?;
        let cid = w.add_channel(sid, topic, "json", &BTreeMap::new())?;
        channels.insert(topic, cid);
    }
    let mut seq: BTreeMap<&str, u32> = BTreeMap::new();
    let mut messages = 0u64;
    let mut put = |w: &mut mcap::Writer<W>, topic: &'static str, ns: u64, msg: &Value| {
        let n = seq.entry(topic).or_insert(0);
        *n += 1;
        messages += 1;
        let header = MessageHeader {
            channel_id: channels[topic],
            sequence: *n,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, &serde_json::to_vec(msg)?)
            .with_context(|| format!("cannot write a {topic} message"))
    };
    let mut offset = 0u64;
    let mut starts = Vec::with_capacity(episodes.len());
    let mut end = 0u64;
    let mut frames = 0;
    for (k, ep) in episodes.iter().enumerate() {
        starts.push(offset as f64 * 1e-9);
        let t0 = ep.frames[0].time;
        for (i, f) in ep.frames.iter().enumerate() {
            let ns = offset + secs_to_ns(f.time - t0);
            let step = if i == 0 { None } else { Some(&ep.steps[i - 1]) };
            put(w, "/tf", ns, &transforms(f, ns))?;
            put(w, "/scene", ns, &scene_update(f, ns, k))?;
            if i == 0
                && let Some(m) = &f.object.mesh
            {
                put(w, "/scene", ns, &object_mesh(m, f.object.lambda, ns))?;
            }
            put(w, "/joints", ns, &joints(f, ns, k))?;
            put(w, "/contacts", ns, &contacts(f, step, ns, k))?;
            if let Some(s) = step {
                put(w, "/reward", ns, &reward(f, s, ns, k))?;
            }
            end = ns;
        }
        frames += ep.frames.len();
        offset = end + secs_to_ns(EPISODE_GAP_S);
    }
    let first = &episodes[0].frames[0];
    let mut meta = BTreeMap::new();
    meta.insert("episodes".into(), episodes.len().to_string());
    meta.insert(
        "episode_start_s".into(),
        starts
            .iter()
            .map(|s| format!("{s}"))
            .collect::<Vec<_>>()
            .join(","),
    );
    meta.insert("object".into(), first.object.kind.name().into());
    meta.insert("lambda".into(), first.object.lambda.to_string());
    meta.insert("vgrasp".into(), env!("CARGO_PKG_VERSION").into());
    w.write_metadata(&Metadata {
        name: "vgrasp.recording".into(),
        metadata: meta,
    })?;
    Ok(RecordStats {
        episodes: episodes.len(),
        frames,
        messages,
        episode_start_s: starts,
        end_s: end as f64 * 1e-9,
        bytes: 0,
    })
}

fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn quat(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose(iso: &Isometry3<f64>) -> Value {
    json!({"position": vec3(&iso.translation.vector), "orientation": quat(&iso.rotation)})
}

fn at(p: &Point3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p.coords), UnitQuaternion::identity())
}

/// Colours, RGBA in [0, 1].
mod color {
    pub const SKIN: [f64; 4] = [0.91, 0.76, 0.64, 1.0];
    pub const PALM: [f64; 4] = [0.84, 0.67, 0.55, 1.0];
    pub const TIP: [f64; 4] = [0.96, 0.93, 0.9, 1.0];
    pub const TIP_CONTACT: [f64; 4] = [0.2, 0.8, 0.3, 1.0];
    pub const REFERENCE: [f64; 4] = [1.0, 0.15, 0.15, 0.3];
    pub const OBJECT: [f64; 4] = [0.45, 0.55, 0.75, 0.55];
    pub const CENTROID: [f64; 4] = [0.1, 0.3, 1.0, 1.0];
    pub const COM: [f64; 4] = [1.0, 0.1, 0.1, 1.0];
}

/// Diameter of the tip-centroid and object-COM markers, m.
const MARKER_DIAMETER: f64 = 0.008;

fn rgba(c: [f64; 4]) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

/// The primitives of one scene entity.
#[derive(Default)]
struct Prims {
    cubes: Vec<Value>,
    spheres: Vec<Value>,
    cylinders: Vec<Value>,
    triangles: Vec<Value>,
}

impl Prims {
    fn cube(&mut self, pose_: &Isometry3<f64>, size: [f64; 3], c: [f64; 4]) {
        self.cubes.push(json!({"pose": pose(pose_), "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": rgba(c)}));
    }

    fn sphere(&mut self, pose_: &Isometry3<f64>, diameter: f64, c: [f64; 4]) {
        self.spheres.push(json!({"pose": pose(pose_), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": rgba(c)}));
    }

    /// A cylinder along the `Y` axis of `frame`, centred on it (Foxglove's cylinders run along
    /// their own Z).
    fn cylinder_y(&mut self, frame: &Isometry3<f64>, diameter: f64, height: f64, c: [f64; 4]) {
        let p = frame * z_to_y();
        self.cylinders.push(json!({
            "pose": pose(&p), "size": {"x": diameter, "y": diameter, "z": height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": rgba(c),
        }));
    }

    /// A capsule from the origin of `link` to `length` along its `+Y`.
    fn capsule(&mut self, link: &Isometry3<f64>, length: f64, radius: f64, c: [f64; 4]) {
        let mid = link * Translation3::new(0.0, 0.5 * length, 0.0);
        self.cylinder_y(&mid, 2.0 * radius, length, c);
        self.sphere(link, 2.0 * radius, c);
        let end = link * Translation3::new(0.0, length, 0.0);
        self.sphere(&end, 2.0 * radius, c);
    }
}

/// The rotation that turns a shape's `Z` axis onto its frame's `Y`.
fn z_to_y() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2)
}

fn entity(id: &str, ns: u64, p: Prims, meta: &[(&str, String)]) -> Value {
    framed_entity(id, WORLD_FRAME, ns, p, meta)
}

/// An entity in `frame`: one other than the world's is followed as `/tf` moves it
/// (`frame_locked`).
fn framed_entity(id: &str, frame: &str, ns: u64, p: Prims, meta: &[(&str, String)]) -> Value {
    let metadata: Vec<Value> = meta
        .iter()
        .map(|(k, v)| json!({"key": k, "value": v}))
        .collect();
    json!({
        "timestamp": time(ns), "frame_id": frame, "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame != WORLD_FRAME, "metadata": metadata,
        "arrows": [], "cubes": p.cubes, "spheres": p.spheres, "cylinders": p.cylinders,
        "lines": [], "triangles": p.triangles, "texts": [], "models": [],
    })
}

fn hand_prims(links: &[Isometry3<f64>], f: &SceneState, c: [f64; 4]) -> Prims {
    let mut p = Prims::default();
    for (i, link) in links.iter().enumerate() {
        let s = f.hand.links[i];
        p.capsule(link, s.length, s.radius, c);
    }
    p
}

fn scene_update(f: &SceneState, ns: u64, episode: usize) -> Value {
    let step = [
        ("episode", episode.to_string()),
        ("step", f.step.to_string()),
    ];
    let mut palm = Prims::default();
    palm.cube(
        &f.palm,
        f.hand.palm_half_extents.map(|h| 2.0 * h),
        color::PALM,
    );
    let hand = hand_prims(&f.links, f, color::SKIN);
    let mut tips = Prims::default();
    for (t, p) in f.tips.iter().enumerate() {
        let c = if f.tip_contact[t] {
            color::TIP_CONTACT
        } else {
            color::TIP
        };
        tips.sphere(&at(p), 2.0 * f.hand.tip_radius, c);
    }
    let mut reference = hand_prims(&f.reference_links, f, color::REFERENCE);
    for finger in 0..5 {
        let i = 3 * finger + 2;
        let end = f.reference_links[i] * Translation3::new(0.0, f.hand.links[i].length, 0.0);
        reference.sphere(&end, 2.0 * f.hand.tip_radius, color::REFERENCE);
    }
    let o = &f.object;
    let mut object = Prims::default();
    let h = o.half_extents;
    match (o.kind, &o.mesh) {
        // a mesh is sent once per episode, in the `object` frame (see `object_mesh`)
        (ObjectKind::Mesh, Some(_)) => {}
        (ObjectKind::Sphere | ObjectKind::Mesh, _) => {
            object.sphere(&f.object_pose, 2.0 * h[0], color::OBJECT);
        }
        (ObjectKind::Cube, _) => object.cube(&f.object_pose, h.map(|x| 2.0 * x), color::OBJECT),
        (ObjectKind::Cylinder, _) => {
            object.cylinder_y(&f.object_pose, 2.0 * h[0], 2.0 * h[1], color::OBJECT);
        }
    }
    let mut centroid = Prims::default();
    centroid.sphere(&at(&f.tip_centroid), MARKER_DIAMETER, color::CENTROID);
    let mut com = Prims::default();
    com.sphere(&at(&f.object_com()), MARKER_DIAMETER, color::COM);
    let object_meta = [
        ("kind", o.kind.name().to_string()),
        ("lambda", o.lambda.to_string()),
        ("size_m", o.size.to_string()),
    ];
    json!({
        "deletions": [],
        "entities": [
            entity("palm", ns, palm, &step),
            entity("hand", ns, hand, &step),
            entity("tips", ns, tips, &step),
            entity("object", ns, object, &object_meta),
            entity("tip_centroid", ns, centroid, &step),
            entity("object_com", ns, com, &step),
            entity("reference_hand", ns, reference, &step),
        ],
    })
}

/// The `object_mesh` entity: a mesh object's surface as one `TriangleListPrimitive` in the
/// `object` frame (`frame_locked`, so it follows `/tf` without being sent again each frame).
fn object_mesh(m: &vg_mesh::ObjectMesh, lambda: f64, ns: u64) -> Value {
    let points: Vec<Value> = m
        .surface
        .vertices
        .iter()
        .map(|v| json!({"x": lambda * v[0], "y": lambda * v[1], "z": lambda * v[2]}))
        .collect();
    let indices: Vec<u32> = m.surface.triangles.iter().flatten().copied().collect();
    let surface = Prims {
        triangles: vec![json!({
            "pose": pose(&Isometry3::identity()), "points": points,
            "color": rgba(color::OBJECT), "colors": [], "indices": indices,
        })],
        ..Prims::default()
    };
    let meta = [
        ("file", m.path.display().to_string()),
        ("sha256", m.sha256.clone()),
    ];
    json!({
        "deletions": [],
        "entities": [framed_entity("object_mesh", "object", ns, surface, &meta)],
    })
}

fn transforms(f: &SceneState, ns: u64) -> Value {
    let tf = |child: &str, iso: &Isometry3<f64>| {
        json!({
            "timestamp": time(ns), "parent_frame_id": WORLD_FRAME, "child_frame_id": child,
            "translation": vec3(&iso.translation.vector), "rotation": quat(&iso.rotation),
        })
    };
    let mut all = vec![tf("palm", &f.palm), tf("object", &f.object_pose)];
    all.extend(LINK_NAMES.iter().zip(&f.links).map(|(n, l)| tf(n, l)));
    json!({ "transforms": all })
}

fn joints(f: &SceneState, ns: u64, episode: usize) -> Value {
    let sim = f.joint_angles.map(f64::to_degrees);
    let reference = f.reference_angles.map(f64::to_degrees);
    let error: Vec<f64> = sim.iter().zip(&reference).map(|(s, r)| s - r).collect();
    json!({
        "timestamp": time(ns), "episode": episode, "step": f.step, "time": f.time,
        "names": JOINT_NAMES, "sim_deg": sim, "reference_deg": reference, "error_deg": error,
    })
}

fn contacts(f: &SceneState, step: Option<&StepInfo>, ns: u64, episode: usize) -> Value {
    let tips: serde_json::Map<String, Value> = FINGER_NAMES
        .iter()
        .zip(f.tip_contact)
        .map(|(n, c)| (n.to_string(), Value::Bool(c)))
        .collect();
    json!({
        "timestamp": time(ns), "episode": episode, "step": f.step, "time": f.time,
        "tips": tips, "tip_contact": f.tip_contact,
        "tips_in_contact": f.tip_contact.iter().filter(|&&c| c).count(),
        "penetration_mm": step.map(|s| 1000.0 * s.penetration),
    })
}

fn reward(f: &SceneState, s: &StepInfo, ns: u64, episode: usize) -> Value {
    let terms: serde_json::Map<String, Value> = REWARD_TERM_NAMES
        .iter()
        .zip(s.reward.values())
        .map(|(n, v)| (n.to_string(), json!(v)))
        .collect();
    json!({
        "timestamp": time(ns), "episode": episode, "step": f.step, "time": f.time,
        "terms": terms, "w_imitation": s.reward.w_imitation, "w_adaptive": s.reward.w_adaptive,
        "total": s.reward.total,
    })
}

/// The JSON schemas embedded in the file: for Foxglove's two well-known messages, the fields
/// this file fills in (Foxglove recognises them by name); for vgrasp's own, all their fields.
pub mod schema {
    use serde_json::{Value, json};
    use vg_env::reward::REWARD_TERM_NAMES;
    use vg_filter::FINGER_NAMES;

    fn number(description: &str) -> Value {
        json!({"type": "number", "description": description})
    }

    fn integer(description: &str) -> Value {
        json!({"type": "integer", "description": description})
    }

    fn object(title: &str, description: &str, props: Value) -> Value {
        let required: Vec<String> = props
            .as_object()
            .map(|m| m.keys().cloned().collect())
            .unwrap_or_default();
        json!({"title": title, "description": description, "type": "object", "properties": props, "required": required})
    }

    fn time(description: &str) -> Value {
        json!({
            "type": "object", "title": "time", "description": description,
            "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
        })
    }

    fn duration(description: &str) -> Value {
        json!({
            "type": "object", "title": "duration", "description": description,
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
        })
    }

    fn vector3(description: &str) -> Value {
        object(
            "foxglove.Vector3",
            description,
            json!({"x": number("x, m"), "y": number("y, m"), "z": number("z, m")}),
        )
    }

    fn quaternion(description: &str) -> Value {
        object(
            "foxglove.Quaternion",
            description,
            json!({"x": number("x"), "y": number("y"), "z": number("z"), "w": number("w")}),
        )
    }

    fn pose(description: &str) -> Value {
        object(
            "foxglove.Pose",
            description,
            json!({"position": vector3("position, m"), "orientation": quaternion("orientation")}),
        )
    }

    fn color() -> Value {
        object(
            "foxglove.Color",
            "colour, each channel in [0, 1]",
            json!({"r": number("red"), "g": number("green"), "b": number("blue"), "a": number("alpha")}),
        )
    }

    fn primitives(title: &str, description: &str, mut props: Value) -> Value {
        props["pose"] = pose("pose of the primitive's centre");
        props["color"] = color();
        json!({"type": "array", "description": description, "items": object(title, description, props)})
    }

    fn unused(description: &str) -> Value {
        json!({"type": "array", "description": format!("{description} (always empty here)"), "items": {"type": "object"}})
    }

    fn stamp() -> Value {
        time("simulation time on the file's clock")
    }

    /// `foxglove.SceneUpdate`.
    pub fn scene_update() -> Value {
        let entity = object(
            "foxglove.SceneEntity",
            "a visual element of the scene, replaced by the next one with its id",
            json!({
                "timestamp": stamp(),
                "frame_id": {"type": "string", "description": "frame of reference"},
                "id": {"type": "string", "description": "entity id"},
                "lifetime": duration("zero: visible until replaced"),
                "frame_locked": {"type": "boolean", "description": "follow frame_id as it moves"},
                "metadata": {"type": "array", "description": "key/value pairs", "items": object(
                    "foxglove.KeyValuePair", "a key and its value",
                    json!({"key": {"type": "string"}, "value": {"type": "string"}}))},
                "arrows": unused("arrow primitives"),
                "cubes": primitives("foxglove.CubePrimitive", "boxes",
                    json!({"size": vector3("edge lengths, m")})),
                "spheres": primitives("foxglove.SpherePrimitive", "spheres and ellipsoids",
                    json!({"size": vector3("diameters, m")})),
                "cylinders": primitives("foxglove.CylinderPrimitive", "cylinders along their Z",
                    json!({"size": vector3("bounding box, m"), "bottom_scale": number("bottom face scale, 0-1"), "top_scale": number("top face scale, 0-1")})),
                "lines": unused("line primitives"),
                "triangles": primitives("foxglove.TriangleListPrimitive", "triangle lists (a mesh object's surface)",
                    json!({"points": {"type": "array", "description": "vertices, m", "items": object("foxglove.Point3", "a vertex", json!({"x": number("x, m"), "y": number("y, m"), "z": number("z, m")}))},
                           "colors": {"type": "array", "description": "per-vertex colours (unused: empty)"},
                           "indices": {"type": "array", "description": "three per triangle into points", "items": integer("a vertex index")}})),
                "texts": unused("text primitives"),
                "models": unused("model primitives"),
            }),
        );
        let deletion = object(
            "foxglove.SceneEntityDeletion",
            "removal of entities",
            json!({"timestamp": stamp(), "type": integer("0: matching id, 1: all"), "id": {"type": "string"}}),
        );
        object(
            "foxglove.SceneUpdate",
            "an update to the entities of a 3D scene",
            json!({
                "deletions": {"type": "array", "items": deletion, "description": "entities to delete"},
                "entities": {"type": "array", "items": entity, "description": "entities to add or replace"},
            }),
        )
    }

    /// `foxglove.FrameTransforms`.
    pub fn frame_transforms() -> Value {
        let tf = object(
            "foxglove.FrameTransform",
            "the pose of a child frame in its parent frame",
            json!({
                "timestamp": stamp(),
                "parent_frame_id": {"type": "string", "description": "parent frame"},
                "child_frame_id": {"type": "string", "description": "child frame"},
                "translation": vector3("the child's origin in the parent frame, m"),
                "rotation": quaternion("the child's orientation in the parent frame"),
            }),
        );
        object(
            "foxglove.FrameTransforms",
            "transforms between frames",
            json!({"transforms": {"type": "array", "items": tf, "description": "the transforms"}}),
        )
    }

    fn numbers(description: &str, n: usize) -> Value {
        json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": description})
    }

    fn header() -> Value {
        json!({
            "timestamp": stamp(),
            "episode": integer("episode index in this file, from 0"),
            "step": integer("control steps since the episode's reset"),
            "time": number("simulation time since the episode's reset, s"),
        })
    }

    fn with(mut base: Value, more: Value) -> Value {
        if let (Some(b), Some(m)) = (base.as_object_mut(), more.as_object()) {
            b.extend(m.clone());
        }
        base
    }

    /// `vgrasp.Joints`.
    pub fn joints() -> Value {
        object(
            "vgrasp.Joints",
            "joint angles at one frame, degrees",
            with(
                header(),
                json!({
                    "names": {"type": "array", "items": {"type": "string"}, "description": "the 20 joints"},
                    "sim_deg": numbers("simulated angles, degrees, in names order", 20),
                    "reference_deg": numbers("reference angles, degrees", 20),
                    "error_deg": numbers("simulated minus reference, degrees", 20),
                }),
            ),
        )
    }

    /// `vgrasp.Contacts`.
    pub fn contacts() -> Value {
        let tips: serde_json::Map<String, Value> = FINGER_NAMES
            .iter()
            .map(|n| (n.to_string(), json!({"type": "boolean"})))
            .collect();
        object(
            "vgrasp.Contacts",
            "fingertip contacts and penetration at one frame",
            with(
                header(),
                json!({
                    "tips": object("vgrasp.TipContacts", "per fingertip, whether it touches the object", Value::Object(tips)),
                    "tip_contact": {"type": "array", "items": {"type": "boolean"}, "description": "the same, thumb first"},
                    "tips_in_contact": integer("fingertips touching the object"),
                    "penetration_mm": {"type": ["number", "null"], "description": "deepest penetration of the hand into the object during the step that led here, mm; null after reset"},
                }),
            ),
        )
    }

    /// `vgrasp.Reward`.
    pub fn reward() -> Value {
        let terms: serde_json::Map<String, Value> = REWARD_TERM_NAMES
            .iter()
            .map(|n| (n.to_string(), number("unscaled term")))
            .collect();
        object(
            "vgrasp.Reward",
            "the reward terms of one step (Eq. 7-17), at the frame the step led to",
            with(
                header(),
                json!({
                    "terms": object("vgrasp.RewardTerms", "every term by name", Value::Object(terms)),
                    "w_imitation": number("w^I used"),
                    "w_adaptive": number("w^G used"),
                    "total": number("R"),
                }),
            ),
        )
    }

    /// The schema of a topic's schema name in [`super::TOPICS`].
    pub fn for_name(name: &str) -> Value {
        match name {
            "foxglove.SceneUpdate" => scene_update(),
            "foxglove.FrameTransforms" => frame_transforms(),
            "vgrasp.Joints" => joints(),
            "vgrasp.Contacts" => contacts(),
            "vgrasp.Reward" => reward(),
            other => unreachable!("no schema named {other}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> SceneState {
        let reference = vg_filter::synth::keyframed(vg_filter::synth::GraspKind::Sphere, 30.0, 3.0);
        let mut env =
            vg_env::GraspEnv::new(Default::default(), Default::default(), &reference).unwrap();
        env.reset(Some(0));
        env.scene_state().unwrap()
    }

    #[test]
    fn episodes_are_checked_and_laid_out_on_one_clock() {
        let write = |eps: &[RecordedEpisode<'_>]| {
            write_mcap(std::io::Cursor::new(Vec::new()), eps).map(|(c, s)| (c.into_inner(), s))
        };
        let mut frames = vec![scene(), scene()];
        let steps = [StepInfo::default()];
        let e = write(&[RecordedEpisode::new(&frames, &[])]).unwrap_err();
        assert!(
            e.to_string().contains("episode 0: 2 frames for 0 steps"),
            "{e}"
        );
        let e = write(&[RecordedEpisode::new(&frames, &steps)]).unwrap_err();
        assert!(e.to_string().contains("must increase"), "{e}");
        let e = write(&[]).unwrap_err();
        assert!(e.to_string().contains("no episodes"), "{e}");

        frames[1].time = 1.0 / 30.0;
        frames[1].step = 1;
        let eps = [RecordedEpisode::new(&frames, &steps); 2];
        let (bytes, s) = write(&eps).unwrap();
        assert_eq!((s.episodes, s.frames, s.messages), (2, 4, 4 * 4 + 2));
        assert_eq!(s.episode_start_s.len(), 2);
        assert_eq!(s.episode_start_s[0], 0.0);
        assert!((s.episode_start_s[1] - (1.0 / 30.0 + EPISODE_GAP_S)).abs() < 1e-9);
        assert_eq!(s.bytes, bytes.len() as u64);
        let times: Vec<u64> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/scene")
            .map(|m| m.log_time)
            .collect();
        assert_eq!(times, [0, 33_333_333, 1_033_333_333, 1_066_666_666]);
    }

    #[test]
    fn schemas_describe_what_is_written() {
        let f = scene();
        let msg = scene_update(&f, 0, 0);
        let schema = schema::scene_update();
        let entity = &schema["properties"]["entities"]["items"];
        for e in msg["entities"].as_array().unwrap() {
            for key in entity["required"].as_array().unwrap() {
                assert!(
                    e.get(key.as_str().unwrap()).is_some(),
                    "{key} of {}",
                    e["id"]
                );
            }
            for key in e.as_object().unwrap().keys() {
                assert!(
                    entity["properties"].get(key).is_some(),
                    "{key} is described"
                );
            }
        }
        for (topic, name) in TOPICS {
            assert_eq!(schema::for_name(name)["title"], name, "{topic}");
        }
        let j = joints(&f, 0, 0);
        for key in j.as_object().unwrap().keys() {
            assert!(schema::joints()["properties"].get(key).is_some(), "{key}");
        }
    }
}
