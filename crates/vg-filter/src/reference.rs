//! The reference-motion file, `reference.json` (schema version 1).
//!
//! ```json
//! {
//!   "format": "vgrasp.reference",
//!   "version": 1,
//!   "fps": 30.0,
//!   "units": "degrees",
//!   "stage": "final",
//!   "joints": ["thumb_prox_x", "thumb_prox_z", "...", "pinky_dist_x"],
//!   "frames": [[20 numbers], ...],
//!   "provenance": { "input": {"path": "...", "sha256": "..."}, "config": {...}, "versions": {...} }
//! }
//! ```
//!
//! * `frames`: N rows of the 20 angles in `joints` order, degrees.
//! * `stage`: which reconstruction stage wrote it: `raw`, `filtered`, `optimized` or `final`.
//! * `provenance`: free-form JSON describing how the file was made; readers ignore it.
//! * `sizes` (optional, `vgrasp adapt --sizes`): variants of `frames` adapted to object sizes,
//!   `[{"size_m": 0.04, "frames": [[20 numbers], ...]}, ...]`, each with as many frames as
//!   `frames`; `size_m` is the object's size (a sphere's or a cylinder's diameter, a cube's
//!   edge), and an optional `"object"` names the shape it was adapted to (`"sphere"`, the
//!   default, `"cube"` or `"cylinder"`; `vgrasp adapt --shapes`). An environment blends them
//!   for each episode's object (`vg_env::GraspEnv::with_size_variants`).
//!
//! A change that breaks readers bumps `version`; readers reject versions they do not know.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::FilterError;
use crate::error::json_error;
use crate::motion::{JOINT_NAMES, Motion, NUM_JOINTS};

/// The `format` string of a reference file.
pub const FORMAT: &str = "vgrasp.reference";
/// The schema version this crate writes and reads.
pub const VERSION: u32 = 1;

/// A reference motion as stored on disk.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReferenceFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// Schema version, [`VERSION`].
    pub version: u32,
    /// Frames per second.
    pub fps: f64,
    /// Always `"degrees"`.
    pub units: String,
    /// The stage that produced the frames.
    #[serde(default)]
    pub stage: Option<String>,
    /// The 20 joint names, [`JOINT_NAMES`].
    pub joints: Vec<String>,
    /// The angles, degrees.
    pub frames: Vec<Vec<f64>>,
    /// How the file was made.
    #[serde(default)]
    pub provenance: serde_json::Value,
    /// Variants of `frames` adapted to object sizes; usually none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sizes: Vec<SizeFrames>,
}

/// A variant of a reference file's frames adapted to one object size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizeFrames {
    /// The object's size, m (a sphere's or a cylinder's diameter, a cube's edge).
    pub size_m: f64,
    /// The shape it was adapted to; `None` is a sphere. Its readers check the name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<String>,
    /// The angles, degrees, one row per frame of the file's `frames`.
    pub frames: Vec<Vec<f64>>,
}

impl SizeFrames {
    /// The shape's name: `object`, or `"sphere"`.
    pub fn object_name(&self) -> &str {
        self.object.as_deref().unwrap_or("sphere")
    }
}

impl ReferenceFile {
    /// A reference file for `motion`.
    pub fn new(motion: &Motion, stage: &str, provenance: serde_json::Value) -> Self {
        ReferenceFile {
            format: FORMAT.into(),
            version: VERSION,
            fps: motion.fps,
            units: "degrees".into(),
            stage: Some(stage.into()),
            joints: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
            frames: motion.frames.iter().map(|f| f.to_vec()).collect(),
            provenance,
            sizes: Vec::new(),
        }
    }

    /// Adds a variant of the frames adapted to an object of `size_m` (its frames must be as
    /// many as the file's; [`ReferenceFile::parse`] checks it on reading), of the shape
    /// `object` (`None`: a sphere).
    pub fn with_size(mut self, size_m: f64, object: Option<&str>, motion: &Motion) -> Self {
        self.sizes.push(SizeFrames {
            size_m,
            object: object.map(str::to_string),
            frames: motion.frames.iter().map(|f| f.to_vec()).collect(),
        });
        self
    }

    /// Parses and validates a reference file's text.
    pub fn parse(text: &str, path: &Path) -> Result<Self, FilterError> {
        if text.trim().is_empty() {
            return Err(FilterError::parse(path, "line 1", "the file is empty"));
        }
        let r: ReferenceFile = serde_json::from_str(text).map_err(|e| json_error(path, e))?;
        if r.format != FORMAT {
            return Err(FilterError::parse(
                path,
                "field \"format\"",
                format!("expected {FORMAT:?}, found {:?}", r.format),
            ));
        }
        if r.version != VERSION {
            return Err(FilterError::parse(
                path,
                "field \"version\"",
                format!(
                    "version {} is not supported (this build reads {VERSION})",
                    r.version
                ),
            ));
        }
        if r.units != "degrees" {
            return Err(FilterError::parse(
                path,
                "field \"units\"",
                format!("expected \"degrees\", found {:?}", r.units),
            ));
        }
        if r.joints != JOINT_NAMES {
            return Err(FilterError::parse(
                path,
                "field \"joints\"",
                format!("expected the 20 joints {JOINT_NAMES:?}"),
            ));
        }
        for (t, f) in r.frames.iter().enumerate() {
            if f.len() != NUM_JOINTS {
                return Err(FilterError::parse(
                    path,
                    format!("frame {t}"),
                    format!("expected {NUM_JOINTS} values, found {}", f.len()),
                ));
            }
        }
        r.motion(path)?;
        for (i, v) in r.sizes.iter().enumerate() {
            let at = format!("sizes[{i}]");
            if !(v.size_m.is_finite() && v.size_m > 0.0) {
                return Err(FilterError::parse(
                    path,
                    format!("{at}.size_m"),
                    format!("must be a size > 0 m, found {}", v.size_m),
                ));
            }
            if v.frames.len() != r.frames.len() {
                return Err(FilterError::parse(
                    path,
                    format!("{at}.frames"),
                    format!(
                        "{} frames, where \"frames\" has {}",
                        v.frames.len(),
                        r.frames.len()
                    ),
                ));
            }
            if let Some(t) = v.frames.iter().position(|f| f.len() != NUM_JOINTS) {
                return Err(FilterError::parse(
                    path,
                    format!("{at}.frames, frame {t}"),
                    format!("expected {NUM_JOINTS} values, found {}", v.frames[t].len()),
                ));
            }
            if r.sizes[..i]
                .iter()
                .any(|w| w.size_m == v.size_m && w.object_name() == v.object_name())
            {
                return Err(FilterError::parse(
                    path,
                    format!("{at}.size_m"),
                    format!(
                        "a second variant for a {} of {} m",
                        v.object_name(),
                        v.size_m
                    ),
                ));
            }
        }
        r.size_variants(path)?;
        Ok(r)
    }

    /// The size variants in this file: each object's shape name, its size (m) and the motion.
    pub fn size_variants(&self, path: &Path) -> Result<Vec<(&str, f64, Motion)>, FilterError> {
        self.sizes
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let frames = v
                    .frames
                    .iter()
                    .map(|f| std::array::from_fn(|j| f[j]))
                    .collect();
                Motion::new(self.fps, frames)
                    .map(|m| (v.object_name(), v.size_m, m))
                    .map_err(|e| {
                        FilterError::parse(path, format!("sizes[{i}].frames"), e.to_string())
                    })
            })
            .collect()
    }

    /// Reads and validates a reference file.
    pub fn read(path: &Path) -> Result<Self, FilterError> {
        Self::parse(&FilterError::read_to_string(path)?, path)
    }

    /// The motion in this file.
    pub fn motion(&self, path: &Path) -> Result<Motion, FilterError> {
        let frames = self
            .frames
            .iter()
            .map(|f| std::array::from_fn(|j| f[j]))
            .collect();
        Motion::new(self.fps, frames)
            .map_err(|e| FilterError::parse(path, "field \"frames\"", e.to_string()))
    }

    /// Serialises to pretty JSON with one frame per line.
    pub fn to_json(&self) -> String {
        let mut head = self.clone();
        head.frames = Vec::new();
        head.sizes = Vec::new();
        let mut v = serde_json::to_value(&head).expect("serialisable");
        v.as_object_mut().expect("object").remove("frames");
        let mut s = serde_json::to_string_pretty(&v).expect("serialisable");
        s.pop(); // the closing brace
        s.push_str(",\n  \"frames\": [\n");
        write_rows(&mut s, &self.frames, "    ");
        s.push_str("  ]");
        if !self.sizes.is_empty() {
            s.push_str(",\n  \"sizes\": [\n");
            for (i, v) in self.sizes.iter().enumerate() {
                s.push_str(&format!(
                    "    {{\n      \"size_m\": {},\n",
                    serde_json::to_string(&v.size_m).expect("a finite size")
                ));
                if let Some(o) = &v.object {
                    s.push_str(&format!(
                        "      \"object\": {},\n",
                        serde_json::to_string(o).expect("a string")
                    ));
                }
                s.push_str("      \"frames\": [\n");
                write_rows(&mut s, &v.frames, "        ");
                s.push_str("      ]\n    }");
                s.push_str(if i + 1 < self.sizes.len() {
                    ",\n"
                } else {
                    "\n"
                });
            }
            s.push_str("  ]");
        }
        s.push_str("\n}\n");
        s
    }
}

/// Appends `rows` to `s`, one a line, each indented by `indent`.
fn write_rows(s: &mut String, rows: &[Vec<f64>], indent: &str) {
    for (t, f) in rows.iter().enumerate() {
        let row: Vec<String> = f.iter().map(|v| format!("{v:.4}")).collect();
        s.push_str(indent);
        s.push('[');
        s.push_str(&row.join(", "));
        s.push_str(if t + 1 < rows.len() { "],\n" } else { "]\n" });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_and_validation() {
        let m = Motion::new(30.0, vec![std::array::from_fn(|j| j as f64 - 3.25); 4]).unwrap();
        let r = ReferenceFile::new(&m, "final", serde_json::json!({"input": "x"}));
        let text = r.to_json();
        let back = ReferenceFile::parse(&text, Path::new("r.json")).unwrap();
        assert_eq!(back.motion(Path::new("r.json")).unwrap(), m);
        let bad = text.replace("vgrasp.reference", "something.else");
        let e = ReferenceFile::parse(&bad, Path::new("r.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.json") && e.contains("format"), "{e}");
        let bad = text.replace("\"version\": 1", "\"version\": 9");
        assert!(
            ReferenceFile::parse(&bad, Path::new("r.json"))
                .unwrap_err()
                .to_string()
                .contains("version 9")
        );
        assert!(!text.contains("sizes"), "no variants, no field");
    }

    #[test]
    fn size_variants_roundtrip_and_are_checked() {
        let m = Motion::new(30.0, vec![[1.5; NUM_JOINTS]; 3]).unwrap();
        let v = Motion::new(30.0, vec![[2.25; NUM_JOINTS]; 3]).unwrap();
        let c = Motion::new(30.0, vec![[3.5; NUM_JOINTS]; 3]).unwrap();
        let r = ReferenceFile::new(&m, "adapted", serde_json::Value::Null)
            .with_size(0.04, None, &v)
            .with_size(0.04, Some("cube"), &c);
        let text = r.to_json();
        let back = ReferenceFile::parse(&text, Path::new("r.json")).unwrap();
        assert_eq!(back.motion(Path::new("r.json")).unwrap(), m);
        assert_eq!(
            back.size_variants(Path::new("r.json")).unwrap(),
            vec![("sphere", 0.04, v.clone()), ("cube", 0.04, c.clone())]
        );
        // two variants for the same shape and size are refused
        let twice = text.replace("\"object\": \"cube\",", "\"object\": \"sphere\",");
        let e = ReferenceFile::parse(&twice, Path::new("r.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sizes[1].size_m") && e.contains("a second variant for a sphere"),
            "{e}"
        );
        let short = Motion::new(30.0, vec![[2.25; NUM_JOINTS]; 2]).unwrap();
        let bad = ReferenceFile::new(&m, "adapted", serde_json::Value::Null)
            .with_size(0.04, None, &short)
            .to_json();
        let e = ReferenceFile::parse(&bad, Path::new("r.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("r.json") && e.contains("sizes[0].frames") && e.contains("2 frames"),
            "{e}"
        );
        let bad = text.replace("\"size_m\": 0.04", "\"size_m\": -1.0");
        let e = ReferenceFile::parse(&bad, Path::new("r.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sizes[0].size_m"), "{e}");
    }
}
