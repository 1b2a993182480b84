//! BVH: a reader with line-precise errors, bone-name mappings from a skeleton's finger joints to
//! the 20 angles, and a writer of the vgrasp hand skeleton.
//!
//! We parse BVH ourselves rather than through a crate: the errors must name the line and frame,
//! and real files need leniency (the shared Leap Motion file has one data row more than its
//! `Frames:` header) that the available crates do not offer.
//!
//! ## From joint rotations to the 20 angles
//! A mapping names, for each finger, the proximal, middle and distal bones, the bone axis (the
//! direction a bone points in its own frame at rest) and the flexion axis. For each mapped joint
//! the local rotation `R` is built from its rotation channels in the order listed (`R = R1·R2·R3`,
//! BVH's convention), expressed in the canonical basis `X = flexion axis`, `Y = bone axis`,
//! `Z = X × Y`, and decomposed as in [`crate::angles`]: with `d = R·Y`, the knuckle gives
//! `prox_x = atan2(d·Z, d·Y)` and `prox_z = asin(-d·X)`; middle and distal joints give
//! `atan2(d·Z, d·Y)`.
//!
//! Built-in mappings ([`BvhMapping::builtin`]):
//!
//! | name | bones | bone axis | flexion axis |
//! |---|---|---|---|
//! | `leap` | `r{Thumb,Index,Mid,Ring,Pinky}{1,2,3}` | `+z` | `-x` |
//! | `vgrasp` | `{thumb,index,middle,ring,pinky}_{prox,mid,dist}` (what [`write_bvh`] writes) | `+y` | `+x` |
//!
//! Other rigs take a TOML mapping file ([`BvhMapping::from_toml`]):
//!
//! ```toml
//! name = "my-rig"
//! bone-axis = "+y"
//! flexion-axis = "+z"
//! [bones]
//! thumb = ["RightHandThumb1", "RightHandThumb2", "RightHandThumb3"]
//! index = ["RightHandIndex1", "RightHandIndex2", "RightHandIndex3"]
//! middle = ["RightHandMiddle1", "RightHandMiddle2", "RightHandMiddle3"]
//! ring = ["RightHandRing1", "RightHandRing2", "RightHandRing3"]
//! pinky = ["RightHandPinky1", "RightHandPinky2", "RightHandPinky3"]
//! ```

use std::fmt::Write as _;
use std::path::Path;

use crate::FilterError;
use crate::angles::{HandSkeleton, hinge_angle, knuckle_angles};
use crate::motion::{FINGER_NAMES, Motion, NUM_JOINTS};

/// A BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along X.
    Xposition,
    /// Translation along Y.
    Yposition,
    /// Translation along Z.
    Zposition,
    /// Rotation about X, degrees.
    Xrotation,
    /// Rotation about Y, degrees.
    Yrotation,
    /// Rotation about Z, degrees.
    Zrotation,
}

impl Channel {
    fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }
    fn rotation_axis(self) -> Option<usize> {
        match self {
            Channel::Xrotation => Some(0),
            Channel::Yrotation => Some(1),
            Channel::Zrotation => Some(2),
            _ => None,
        }
    }
}

/// A joint of a BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// The joint's name.
    pub name: String,
    /// Index of the parent joint, `None` for the root.
    pub parent: Option<usize>,
    /// Offset from the parent, file units.
    pub offset: [f64; 3],
    /// The joint's channels, in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel in a frame row.
    pub first_channel: usize,
}

/// A parsed BVH file.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// The joints, parents before children.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame, > 0.
    pub frame_time: f64,
    /// Number of channels per frame row.
    pub channels: usize,
    /// Frame rows, flattened: `frames()` rows of `channels` values.
    pub data: Vec<f64>,
    /// Things that were accepted but are worth telling the user.
    pub warnings: Vec<String>,
}

struct Tokens<'a> {
    lines: std::iter::Peekable<std::iter::Enumerate<std::str::Lines<'a>>>,
    current: std::vec::IntoIter<&'a str>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        Tokens {
            lines: text.lines().enumerate().peekable(),
            current: Vec::new().into_iter(),
            line: 0,
        }
    }
    fn next(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.current.next() {
                return Some(t);
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            self.current = l.split_whitespace().collect::<Vec<_>>().into_iter();
        }
    }
}

impl Bvh {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.data.len().checked_div(self.channels).unwrap_or(0)
    }

    /// Row `t` of channel values.
    pub fn row(&self, t: usize) -> &[f64] {
        &self.data[t * self.channels..(t + 1) * self.channels]
    }

    /// Index of the joint called `name`.
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Parses BVH text; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Bvh, FilterError> {
        let err = |line: usize, msg: String| FilterError::parse(path, format!("line {line}"), msg);
        if text.trim().is_empty() {
            return Err(err(1, "the file is empty".into()));
        }
        let mut tk = Tokens::new(text);
        let first = tk.next().unwrap_or_default();
        if first != "HIERARCHY" {
            return Err(err(
                tk.line,
                format!("expected HIERARCHY, found {first:?}: not a BVH file"),
            ));
        }
        let mut joints: Vec<BvhJoint> = Vec::new();
        let mut stack: Vec<Option<usize>> = Vec::new(); // None = an End Site block
        let mut channels = 0usize;
        loop {
            let Some(tok) = tk.next() else {
                return Err(err(
                    tk.line,
                    "the file ends inside the HIERARCHY (truncated)".into(),
                ));
            };
            match tok {
                "ROOT" | "JOINT" => {
                    if tok == "ROOT" && !stack.is_empty() {
                        return Err(err(tk.line, "ROOT inside another joint".into()));
                    }
                    let name = tk
                        .next()
                        .ok_or_else(|| err(tk.line, "missing joint name".into()))?
                        .to_string();
                    if tk.next() != Some("{") {
                        return Err(err(tk.line, format!("expected '{{' after joint {name}")));
                    }
                    let parent = stack.last().copied().flatten();
                    if tok == "JOINT" && parent.is_none() {
                        return Err(err(
                            tk.line,
                            format!("joint {name} is outside any parent joint"),
                        ));
                    }
                    joints.push(BvhJoint {
                        name,
                        parent,
                        offset: [0.0; 3],
                        channels: Vec::new(),
                        first_channel: channels,
                    });
                    stack.push(Some(joints.len() - 1));
                }
                "End" => {
                    if tk.next() != Some("Site") || tk.next() != Some("{") {
                        return Err(err(tk.line, "expected 'End Site {'".into()));
                    }
                    stack.push(None);
                }
                "OFFSET" => {
                    let mut o = [0.0; 3];
                    for v in o.iter_mut() {
                        let t = tk
                            .next()
                            .ok_or_else(|| err(tk.line, "OFFSET needs 3 numbers".into()))?;
                        *v = parse_num(t).ok_or_else(|| {
                            err(tk.line, format!("OFFSET value {t:?} is not a number"))
                        })?;
                    }
                    if let Some(Some(j)) = stack.last() {
                        joints[*j].offset = o;
                    }
                }
                "CHANNELS" => {
                    let Some(Some(j)) = stack.last().copied() else {
                        return Err(err(tk.line, "CHANNELS outside a joint".into()));
                    };
                    let t = tk.next().unwrap_or_default();
                    let n: usize = t.parse().map_err(|_| {
                        err(tk.line, format!("channel count {t:?} is not a number"))
                    })?;
                    joints[j].first_channel = channels;
                    for _ in 0..n {
                        let t = tk.next().unwrap_or_default();
                        let c = Channel::parse(t)
                            .ok_or_else(|| err(tk.line, format!("unknown channel {t:?}")))?;
                        joints[j].channels.push(c);
                    }
                    channels += n;
                }
                "}" => {
                    if stack.pop().is_none() {
                        return Err(err(tk.line, "unbalanced '}'".into()));
                    }
                }
                "MOTION" => {
                    if !stack.is_empty() {
                        return Err(err(
                            tk.line,
                            "MOTION inside an open joint block (truncated hierarchy)".into(),
                        ));
                    }
                    break;
                }
                other => {
                    return Err(err(
                        tk.line,
                        format!("unexpected {other:?} in the HIERARCHY"),
                    ));
                }
            }
        }
        if joints.is_empty() {
            return Err(err(tk.line, "the HIERARCHY has no joints".into()));
        }
        // MOTION header: "Frames: N" and "Frame Time: T"
        let motion_line = tk.line;
        let mut lines = text.lines().enumerate().skip(motion_line);
        let mut header = |key: &str| -> Result<(usize, String), FilterError> {
            for (i, l) in lines.by_ref() {
                let l = l.trim();
                if l.is_empty() {
                    continue;
                }
                return match l.strip_prefix(key) {
                    Some(v) => Ok((i + 1, v.trim().to_string())),
                    None => Err(err(i + 1, format!("expected '{key}', found {l:?}"))),
                };
            }
            Err(err(
                motion_line,
                format!("the file ends before '{key}' (truncated)"),
            ))
        };
        let (fl, frames_s) = header("Frames:")?;
        let declared: usize = frames_s.parse().map_err(|_| {
            err(
                fl,
                format!("frame count {frames_s:?} is not a whole number"),
            )
        })?;
        let (tl, time_s) = header("Frame Time:")?;
        let frame_time = parse_num(&time_s)
            .ok_or_else(|| err(tl, format!("Frame Time {time_s:?} is not a number")))?;
        if frame_time <= 0.0 {
            return Err(err(
                tl,
                format!("Frame Time must be positive, got {frame_time}"),
            ));
        }
        let mut data = Vec::with_capacity(declared.min(1 << 20) * channels);
        let mut rows = 0usize;
        for (i, l) in lines {
            if l.trim().is_empty() {
                continue;
            }
            let start = data.len();
            for t in l.split_whitespace() {
                let v = parse_num(t).ok_or_else(|| {
                    err(
                        i + 1,
                        format!("frame {rows}: value {t:?} is not a finite number"),
                    )
                })?;
                data.push(v);
            }
            let got = data.len() - start;
            if got != channels {
                return Err(err(
                    i + 1,
                    format!(
                        "frame {rows}: expected {channels} values (one per channel), found {got}"
                    ),
                ));
            }
            rows += 1;
        }
        let mut warnings = Vec::new();
        if rows < declared {
            return Err(err(
                text.lines().count(),
                format!("truncated: the header declares {declared} frames, the file has {rows}"),
            ));
        }
        if rows > declared {
            let w = format!(
                "{}: the header declares {declared} frames but {rows} rows follow; all {rows} are used",
                path.display()
            );
            log::warn!("{w}");
            warnings.push(w);
        }
        if rows == 0 {
            return Err(err(tl, "no frames".into()));
        }
        Ok(Bvh {
            joints,
            frame_time,
            channels,
            data,
            warnings,
        })
    }

    /// Reads and parses a BVH file.
    pub fn read(path: &Path) -> Result<Bvh, FilterError> {
        Bvh::parse(&FilterError::read_to_string(path)?, path)
    }

    /// The local rotation matrix of joint `j` at frame `t`, from its rotation channels
    /// (`R = R1·R2·R3` in channel order).
    pub fn local_rotation(&self, j: usize, t: usize) -> M3 {
        let joint = &self.joints[j];
        let row = self.row(t);
        let mut r = IDENTITY;
        for (k, c) in joint.channels.iter().enumerate() {
            if let Some(axis) = c.rotation_axis() {
                r = mul(
                    &r,
                    &axis_rotation(axis, row[joint.first_channel + k].to_radians()),
                );
            }
        }
        r
    }
}

fn parse_num(s: &str) -> Option<f64> {
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// A 3x3 matrix, row-major.
pub type M3 = [[f64; 3]; 3];
const IDENTITY: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn apply(m: &M3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| m[i][k] * v[k]).sum())
}

fn axis_rotation(axis: usize, a: f64) -> M3 {
    let (s, c) = a.sin_cos();
    match axis {
        0 => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
        1 => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
        _ => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
    }
}

/// A signed coordinate axis, written `+x`, `-y`, ...
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// 0, 1 or 2 for x, y, z.
    pub index: usize,
    /// +1 or -1.
    pub sign: f64,
}

impl Axis {
    /// Parses `+x`, `x`, `-z`, ...
    pub fn parse(s: &str) -> Option<Axis> {
        let s = s.trim();
        let (sign, rest) = match s.strip_prefix('-') {
            Some(r) => (-1.0, r),
            None => (1.0, s.strip_prefix('+').unwrap_or(s)),
        };
        let index = match rest {
            "x" | "X" => 0,
            "y" | "Y" => 1,
            "z" | "Z" => 2,
            _ => return None,
        };
        Some(Axis { index, sign })
    }
    fn vector(self) -> [f64; 3] {
        let mut v = [0.0; 3];
        v[self.index] = self.sign;
        v
    }
}

/// Which bones of a skeleton carry the 20 angles, and how their axes read.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhMapping {
    /// The mapping's name.
    pub name: String,
    /// Per finger (thumb first): proximal, middle and distal bone names.
    pub bones: [[String; 3]; 5],
    /// The direction a bone points in its own frame at rest.
    pub bone_axis: Axis,
    /// The axis of positive flexion (right-hand rule).
    pub flexion_axis: Axis,
}

#[derive(serde::Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
struct MappingFile {
    name: Option<String>,
    bone_axis: String,
    flexion_axis: String,
    bones: MappingBones,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MappingBones {
    thumb: [String; 3],
    index: [String; 3],
    middle: [String; 3],
    ring: [String; 3],
    pinky: [String; 3],
}

impl BvhMapping {
    /// The built-in mappings (see the module doc).
    pub fn builtin() -> Vec<BvhMapping> {
        let named =
            |name: &str, f: &dyn Fn(usize, usize) -> String, bone: &str, flex: &str| BvhMapping {
                name: name.into(),
                bones: std::array::from_fn(|fi| std::array::from_fn(|s| f(fi, s))),
                bone_axis: Axis::parse(bone).expect("valid axis"),
                flexion_axis: Axis::parse(flex).expect("valid axis"),
            };
        let leap = ["Thumb", "Index", "Mid", "Ring", "Pinky"];
        vec![
            named("leap", &|f, s| format!("r{}{}", leap[f], s + 1), "+z", "-x"),
            named(
                "vgrasp",
                &|f, s| format!("{}_{}", FINGER_NAMES[f], SEGMENTS[s]),
                "+y",
                "+x",
            ),
        ]
    }

    /// Parses a TOML mapping file's text (format in the module doc).
    pub fn from_toml(text: &str, path: &Path) -> Result<BvhMapping, FilterError> {
        let f: MappingFile = toml::from_str(text).map_err(|e| {
            let at = e
                .span()
                .map(|s| format!("line {}", crate::error::line_of(text, s.start)))
                .unwrap_or_else(|| "mapping".into());
            FilterError::parse(path, at, e.message().to_string())
        })?;
        let axis = |field: &str, s: &str| {
            Axis::parse(s).ok_or_else(|| {
                FilterError::parse(
                    path,
                    format!("field \"{field}\""),
                    format!("{s:?} is not an axis like +x or -z"),
                )
            })
        };
        let bone_axis = axis("bone-axis", &f.bone_axis)?;
        let flexion_axis = axis("flexion-axis", &f.flexion_axis)?;
        if bone_axis.index == flexion_axis.index {
            return Err(FilterError::parse(
                path,
                "field \"flexion-axis\"",
                "must differ from bone-axis",
            ));
        }
        let b = f.bones;
        Ok(BvhMapping {
            name: f.name.unwrap_or_else(|| path.display().to_string()),
            bones: [b.thumb, b.index, b.middle, b.ring, b.pinky],
            bone_axis,
            flexion_axis,
        })
    }

    /// Reads a TOML mapping file.
    pub fn read(path: &Path) -> Result<BvhMapping, FilterError> {
        Self::from_toml(&FilterError::read_to_string(path)?, path)
    }

    /// The bones of this mapping that `bvh` lacks.
    pub fn missing(&self, bvh: &Bvh) -> Vec<String> {
        self.bones
            .iter()
            .flatten()
            .filter(|b| bvh.joint(b).is_none())
            .cloned()
            .collect()
    }

    /// The first built-in mapping whose bones are all in `bvh`; otherwise an error listing the
    /// file's joint names.
    pub fn detect(bvh: &Bvh, path: &Path) -> Result<BvhMapping, FilterError> {
        let all = Self::builtin();
        if let Some(m) = all.iter().find(|m| m.missing(bvh).is_empty()) {
            return Ok(m.clone());
        }
        let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
        Err(FilterError::parse(
            path,
            "HIERARCHY",
            format!(
                "unknown bone names {names:?}: no built-in mapping ({}) fits; give a TOML mapping file with --bvh-map",
                all.iter()
                    .map(|m| m.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ))
    }
}

/// Segment names used by the vgrasp skeleton.
pub const SEGMENTS: [&str; 3] = ["prox", "mid", "dist"];

/// Converts a BVH to a [`Motion`] with `mapping` (see the module doc for the decomposition).
pub fn bvh_to_motion(bvh: &Bvh, mapping: &BvhMapping, path: &Path) -> Result<Motion, FilterError> {
    let missing = mapping.missing(bvh);
    if !missing.is_empty() {
        return Err(FilterError::parse(
            path,
            "HIERARCHY",
            format!(
                "mapping {:?}: bones {missing:?} are not in the file",
                mapping.name
            ),
        ));
    }
    let ids: [[usize; 3]; 5] = std::array::from_fn(|f| {
        std::array::from_fn(|s| bvh.joint(&mapping.bones[f][s]).unwrap_or(0))
    });
    // canonical basis in the joint frame: X = flexion axis, Y = bone axis, Z = X x Y
    let x = mapping.flexion_axis.vector();
    let y = mapping.bone_axis.vector();
    let z = [
        x[1] * y[2] - x[2] * y[1],
        x[2] * y[0] - x[0] * y[2],
        x[0] * y[1] - x[1] * y[0],
    ];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let mut frames = Vec::with_capacity(bvh.frames());
    for t in 0..bvh.frames() {
        let mut out = [0.0; NUM_JOINTS];
        for f in 0..5 {
            for s in 0..3 {
                let d = apply(&bvh.local_rotation(ids[f][s], t), y);
                let local = [dot(d, x), dot(d, y), dot(d, z)];
                match s {
                    0 => {
                        let (flex, abd) = knuckle_angles(local);
                        out[4 * f] = flex.to_degrees();
                        out[4 * f + 1] = abd.to_degrees();
                    }
                    _ => out[4 * f + 1 + s] = hinge_angle(local).to_degrees(),
                }
            }
        }
        frames.push(out);
    }
    Motion::new(1.0 / bvh.frame_time, frames)
}

/// Writes `motion` as a BVH of the vgrasp hand skeleton: a root `hand` (6 channels, at rest), and
/// per finger a `<finger>_base` turned about Z to the finger's rest direction ([`HandSkeleton::base_yaw`]), then `<finger>_prox`, `<finger>_mid`,
/// `<finger>_dist` with channels `Xrotation Zrotation Yrotation` (flexion, abduction, 0), which
/// the `vgrasp` mapping reads back exactly. Units: centimetres and degrees.
pub fn write_bvh(motion: &Motion, skel: &HandSkeleton) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "HIERARCHY\nROOT hand\n{{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    );
    for f in 0..5 {
        let name = FINGER_NAMES[f];
        let k = skel.knuckles[f];
        let l = skel.lengths[f];
        let _ = writeln!(
            s,
            "\tJOINT {name}_base\n\t{{\n\t\tOFFSET {} {} {}\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
            k[0], k[1], k[2]
        );
        let _ = writeln!(
            s,
            "\t\tJOINT {name}_prox\n\t\t{{\n\t\t\tOFFSET 0 0 0\n\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation"
        );
        let _ = writeln!(
            s,
            "\t\t\tJOINT {name}_mid\n\t\t\t{{\n\t\t\t\tOFFSET 0 {} 0\n\t\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation",
            l[0]
        );
        let _ = writeln!(
            s,
            "\t\t\t\tJOINT {name}_dist\n\t\t\t\t{{\n\t\t\t\t\tOFFSET 0 {} 0\n\t\t\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation",
            l[1]
        );
        let _ = writeln!(
            s,
            "\t\t\t\t\tEnd Site\n\t\t\t\t\t{{\n\t\t\t\t\t\tOFFSET 0 {} 0\n\t\t\t\t\t}}\n\t\t\t\t}}\n\t\t\t}}\n\t\t}}\n\t}}",
            l[2]
        );
    }
    let _ = writeln!(
        s,
        "}}\nMOTION\nFrames: {}\nFrame Time: {:.9}",
        motion.len(),
        1.0 / motion.fps
    );
    for fr in &motion.frames {
        s.push_str("0 0 0 0 0 0");
        for f in 0..5 {
            let _ = write!(s, " {:.6} 0 0", skel.base_yaw(f).to_degrees());
            let a = &fr[4 * f..4 * f + 4];
            let _ = write!(
                s,
                " {:.6} {:.6} 0 {:.6} 0 0 {:.6} 0 0",
                a[0], a[1], a[2], a[3]
            );
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("t.bvh")
    }

    fn sample_motion() -> Motion {
        let frames = (0..5)
            .map(|t| {
                std::array::from_fn(|j| {
                    if j % 4 == 1 {
                        -15.0 + 7.0 * t as f64
                    } else {
                        10.0 * t as f64 + j as f64
                    }
                })
            })
            .collect();
        Motion::new(30.0, frames).unwrap()
    }

    #[test]
    fn export_then_import_is_exact() {
        let m = sample_motion();
        let text = write_bvh(&m, &HandSkeleton::default());
        let bvh = Bvh::parse(&text, p()).unwrap();
        let map = BvhMapping::detect(&bvh, p()).unwrap();
        assert_eq!(map.name, "vgrasp");
        let back = bvh_to_motion(&bvh, &map, p()).unwrap();
        assert!((back.fps - 30.0).abs() < 1e-6);
        for (a, b) in m.frames.iter().zip(&back.frames) {
            for j in 0..20 {
                assert!(
                    (a[j] - b[j]).abs() < 1e-4,
                    "joint {j}: {} vs {}",
                    a[j],
                    b[j]
                );
            }
        }
    }

    fn two_joint(frames_line: &str, time: &str, rows: &str) -> String {
        format!(
            "HIERARCHY\nROOT a\n{{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Yrotation Xrotation\n JOINT b\n {{\n  OFFSET 0 0 1\n  CHANNELS 1 Xrotation\n  End Site\n  {{\n   OFFSET 0 0 1\n  }}\n }}\n}}\nMOTION\nFrames: {frames_line}\nFrame Time: {time}\n{rows}"
        )
    }

    #[test]
    fn bad_files_name_the_line() {
        let cases = [
            ("", "empty"),
            ("hello world", "not a BVH file"),
            ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n", "truncated"),
        ];
        for (text, want) in cases {
            let e = Bvh::parse(text, p()).unwrap_err().to_string();
            assert!(e.contains("t.bvh") && e.contains(want), "{e}");
        }
        let e = Bvh::parse(&two_joint("2", "0.1", "1 2 3 4\n1 2 3\n"), p())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 20") && e.contains("expected 4 values") && e.contains("frame 1"),
            "{e}"
        );
        let e = Bvh::parse(&two_joint("3", "0.1", "1 2 3 4\n1 2 3 4\n"), p())
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated") && e.contains("declares 3"), "{e}");
        let e = Bvh::parse(&two_joint("1", "0", "1 2 3 4\n"), p())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 18") && e.contains("Frame Time must be positive"),
            "{e}"
        );
        let e = Bvh::parse(&two_joint("1", "-0.5", "1 2 3 4\n"), p())
            .unwrap_err()
            .to_string();
        assert!(e.contains("positive"), "{e}");
        let e = Bvh::parse(&two_joint("1", "0.1", "1 nan 3 4\n"), p())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 19") && e.contains("not a finite number"),
            "{e}"
        );
    }

    #[test]
    fn extra_rows_are_accepted_with_a_warning() {
        let b = Bvh::parse(&two_joint("1", "0.1", "1 2 3 4\n5 6 7 8\n"), p()).unwrap();
        assert_eq!(b.frames(), 2);
        assert_eq!(b.warnings.len(), 1);
        assert!(b.warnings[0].contains("declares 1"));
    }

    #[test]
    fn unknown_bones_are_an_error() {
        let b = Bvh::parse(&two_joint("1", "0.1", "1 2 3 4\n"), p()).unwrap();
        let e = BvhMapping::detect(&b, p()).unwrap_err().to_string();
        assert!(
            e.contains("unknown bone names") && e.contains("--bvh-map"),
            "{e}"
        );
    }

    #[test]
    fn toml_mapping() {
        let text = "name = \"rig\"\nbone-axis = \"+z\"\nflexion-axis = \"-x\"\n[bones]\nthumb=[\"a\",\"b\",\"c\"]\nindex=[\"a\",\"b\",\"c\"]\nmiddle=[\"a\",\"b\",\"c\"]\nring=[\"a\",\"b\",\"c\"]\npinky=[\"a\",\"b\",\"c\"]\n";
        let m = BvhMapping::from_toml(text, p()).unwrap();
        assert_eq!(
            m.bone_axis,
            Axis {
                index: 2,
                sign: 1.0
            }
        );
        let bad = text.replace("-x", "sideways");
        let e = BvhMapping::from_toml(&bad, p()).unwrap_err().to_string();
        assert!(e.contains("flexion-axis"), "{e}");
        let e = BvhMapping::from_toml("bone-axis = 3", p())
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1"), "{e}");
    }
}
