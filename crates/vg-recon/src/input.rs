//! Reading a recording into joint angles, and choosing its window.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use vg_filter::Motion;
use vg_filter::angles::Handedness;
use vg_filter::bvh::{Bvh, BvhMapping, bvh_to_motion};
use vg_filter::bvh_fk::KeypointRig;
use vg_filter::keypoints::{Keypoints, keypoints_to_motion};

/// What a recording is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputFormat {
    /// A video file: the pose step turns it into keypoints first.
    Video,
    /// Keypoints JSON (`vgrasp pose` output, or `{"frames": [N x 21 x 3]}`).
    Keypoints,
    /// BVH with finger joints.
    Bvh,
    /// CSV of the 20 angles, degrees.
    Csv,
}

impl InputFormat {
    /// The format called `name` (`video`, `keypoints`, `bvh`, `csv`).
    pub fn from_name(name: &str) -> Option<InputFormat> {
        match name {
            "video" => Some(InputFormat::Video),
            "keypoints" => Some(InputFormat::Keypoints),
            "bvh" => Some(InputFormat::Bvh),
            "csv" => Some(InputFormat::Csv),
            _ => None,
        }
    }
}

/// How to read a recording and which part of it to keep.
#[derive(Debug, Clone)]
pub struct InputOptions {
    /// The format (detected from the extension and content when `None`).
    pub format: Option<InputFormat>,
    /// Which hand the recording shows.
    pub hand: Handedness,
    /// Frame rate of a CSV or plain keypoints input, frames/s.
    pub fps: f64,
    /// Bone-name mapping for a BVH whose rig is not built in (TOML).
    pub bvh_map: Option<PathBuf>,
    /// The object's 6-DoF track, frame-aligned with a BVH hand.
    pub object_track: Option<PathBuf>,
    /// The window is the grasp before the object's first lift, found from `object_track`.
    pub grasp_auto: bool,
    /// Keep the input from here on: seconds (`2.5s`) or a frame of the input (`300`).
    pub start: Option<String>,
    /// Keep the input up to here (exclusive): seconds (`4s`) or a frame of the input.
    pub end: Option<String>,
    /// Output rate, frames/s: a faster input is resampled to it by averaging the input frames
    /// within half an output period of each output frame; a slower one is kept; 0 keeps the
    /// input's rate.
    pub fps_out: f64,
}

impl Default for InputOptions {
    fn default() -> Self {
        Self {
            format: None,
            hand: Handedness::Right,
            fps: 30.0,
            bvh_map: None,
            object_track: None,
            grasp_auto: false,
            start: None,
            end: None,
            fps_out: 30.0,
        }
    }
}

/// A recording read into joint angles.
#[derive(Debug, Clone)]
pub struct RawInput {
    /// Where it was read.
    pub path: PathBuf,
    /// The angles of every frame read, at the input's rate.
    pub motion: Motion,
    /// What was read.
    pub format: InputFormat,
    /// Warnings worth the user's eye (interpolated frames, skipped bones).
    pub notes: Vec<String>,
    /// What the reader found (the BVH rig or mapping, the object track's figures).
    pub details: serde_json::Value,
    /// The input frames `grasp_auto` chose, `[first, last]`.
    pub window: Option<(usize, usize)>,
    /// Input frames made up by interpolation (keypoints without a usable detection), sorted.
    pub missing: Vec<usize>,
}

/// The longest run of made-up frames a reconstruction accepts, s: a longer one is no motion of
/// the person's, so [`RawInput::selected`] refuses it and names a window without it.
pub const MAX_GAP_S: f64 = 0.5;

/// Whether `path` is a video, by its extension.
pub fn is_video(path: &Path) -> bool {
    video_ext(&extension(path))
}

fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}

fn video_ext(ext: &str) -> bool {
    matches!(ext, "mp4" | "mov" | "avi" | "mkv" | "webm" | "m4v")
}

/// The format of `path`, from its extension, else from its first bytes.
pub fn detect_format(path: &Path) -> Result<InputFormat> {
    let ext = extension(path);
    Ok(match ext.as_str() {
        e if video_ext(e) => InputFormat::Video,
        "json" => InputFormat::Keypoints,
        "bvh" => InputFormat::Bvh,
        "csv" => InputFormat::Csv,
        _ => {
            let mut head = [0u8; 64];
            let n = std::io::Read::read(
                &mut std::fs::File::open(path)
                    .with_context(|| format!("{}: cannot open", path.display()))?,
                &mut head,
            )
            .with_context(|| format!("{}: cannot read", path.display()))?;
            let text = String::from_utf8_lossy(&head[..n]);
            let t = text.trim_start();
            if t.starts_with("HIERARCHY") {
                InputFormat::Bvh
            } else if t.starts_with('{') {
                InputFormat::Keypoints
            } else {
                bail!(
                    "{}: cannot tell the input format from the name; use --from video|keypoints|bvh|csv",
                    path.display()
                )
            }
        }
    })
}

/// An input time: `2.5s` (seconds) or `300` (a frame), as a frame index at `fps`; `what` names
/// the option in messages.
pub fn frame_of(s: &str, fps: f64, what: &str) -> Result<usize> {
    let s = s.trim();
    if let Some(secs) = s.strip_suffix('s') {
        let v: f64 = secs.trim().parse().map_err(|_| {
            anyhow::anyhow!("{what} {s:?}: expected seconds (2.5s) or a frame (300)")
        })?;
        anyhow::ensure!(v.is_finite() && v >= 0.0, "{what} {s:?}: must be >= 0");
        Ok((v * fps).round() as usize)
    } else {
        s.parse::<usize>()
            .map_err(|_| anyhow::anyhow!("{what} {s:?}: expected seconds (2.5s) or a frame (300)"))
    }
}

/// Reads an object track beside a BVH hand: checks the frames agree, finds the grasp window
/// (with `grasp`) and the object's position relative to the wrist at its end.
fn object_track(
    hand: &Bvh,
    rig: &KeypointRig,
    path: &Path,
    grasp: bool,
    end: Option<&str>,
) -> Result<(Option<(usize, usize)>, serde_json::Value)> {
    use vg_filter::bvh_fk::{grasp as rule, track_heights, world_poses};
    let track = Bvh::read(path)?;
    if track.frames() != hand.frames() {
        bail!(
            "{}: {} frames, the hand has {}: the track must be frame-aligned with it",
            path.display(),
            track.frames(),
            hand.frames()
        );
    }
    let fps = 1.0 / hand.frame_time;
    let heights = track_heights(&track, rig.metres_per_unit);
    let window = if grasp {
        let w = rule::window(&heights, fps).with_context(|| {
            format!(
                "{}: --grasp auto found no lift after a rest (the object never rests within {} cm of its lowest height for {} s and then rises {} cm)",
                path.display(),
                100.0 * rule::REST_BAND,
                rule::MIN_REST,
                100.0 * rule::LIFT_HEIGHT
            )
        })?;
        Some(w)
    } else {
        None
    };
    // the end of the window: --grasp auto's, else --end's, else the take's last frame
    let end_arg = end
        .map(|e| frame_of(e, fps, "--end"))
        .transpose()?
        .map(|e| e.saturating_sub(1).min(hand.frames() - 1));
    let at = window.map_or(end_arg.unwrap_or(hand.frames() - 1), |(_, end)| end);
    let wrist = hand
        .joint(&rig.wrist)
        .with_context(|| format!("the hand has no joint {:?}", rig.wrist))?;
    let (hp, hr) = world_poses(hand, at)[wrist];
    let (op, _) = world_poses(&track, at)[0];
    let d = [op[0] - hp[0], op[1] - hp[1], op[2] - hp[2]];
    // R^T d, in metres, x negated for a left-handed file as the keypoints are
    let mut rel: [f64; 3] =
        std::array::from_fn(|i| (0..3).map(|k| hr[k][i] * d[k]).sum::<f64>() * rig.metres_per_unit);
    if rig.left_handed {
        rel[0] = -rel[0];
    }
    Ok((
        window,
        serde_json::json!({
            "path": path.display().to_string(),
            "grasp_window_frames": window.map(|(a, b)| [a, b]),
            "grasp_window_s": window.map(|(a, b)| [a as f64 / fps, b as f64 / fps]),
            "frame": at,
            "object_in_wrist_frame_m": rel,
        }),
    ))
}

/// Reads the recording at `path` into joint angles. A video is refused (the pose step makes
/// its keypoints first); `opts.object_track` needs a BVH read through forward kinematics.
pub fn read_input(path: &Path, opts: &InputOptions) -> Result<RawInput> {
    if !path.is_file() {
        bail!("{}: no such file", path.display());
    }
    let format = match opts.format {
        Some(f) => f,
        None => detect_format(path)?,
    };
    anyhow::ensure!(
        opts.fps.is_finite() && opts.fps > 0.0,
        "--fps must be positive, got {}",
        opts.fps
    );
    if opts.object_track.is_some() && format != InputFormat::Bvh {
        bail!(
            "--object-track: {} is not a BVH take; the track must be frame-aligned with a BVH hand",
            path.display()
        );
    }
    if opts.grasp_auto && opts.object_track.is_none() {
        bail!("--grasp auto needs --object-track: the window is found from the object's lift");
    }
    let mut notes = Vec::new();
    let mut details = serde_json::Value::Null;
    let mut window = None;
    let mut missing = Vec::new();
    let motion = match format {
        InputFormat::Video => bail!(
            "{}: a video; run the pose step on it first (`vgrasp pose`) and read its keypoints",
            path.display()
        ),
        InputFormat::Keypoints => {
            let kp = Keypoints::read(path, opts.fps)?;
            let c = vg_filter::keypoints::keypoints_to_motion_screened(
                &kp,
                opts.hand,
                path,
                &vg_filter::keypoints::Screening::default(),
            )?;
            if !c.filled.is_empty() {
                let mut by: std::collections::BTreeMap<&str, usize> = Default::default();
                for (_, m) in &c.missing {
                    *by.entry(m.name()).or_default() += 1;
                }
                let reasons: Vec<String> = by.iter().map(|(k, n)| format!("{n} {k}")).collect();
                let (first, len) = c.longest_gap().expect("some frames were filled");
                notes.push(format!(
                    "{}: {} of {} frames made up by interpolation ({}); the longest gap is {} frames ({:.2} s) from frame {first} ({:.2} s)",
                    path.display(),
                    c.filled.len(),
                    kp.frames.len(),
                    reasons.join(", "),
                    len,
                    len as f64 / kp.fps,
                    first as f64 / kp.fps
                ));
                details["missing"] = serde_json::json!({
                    "frames": c.filled.len(),
                    "by_reason": by,
                    "longest_gap": {"first": first, "frames": len, "seconds": len as f64 / kp.fps},
                    "rejected": c.missing.iter().filter(|(_, m)| !matches!(m, vg_filter::keypoints::Missing::NotDetected)).map(|(t, m)| serde_json::json!({"frame": t, "why": m})).collect::<Vec<_>>(),
                });
            }
            missing = c.filled.clone();
            c.motion
        }
        InputFormat::Bvh => {
            let bvh = Bvh::read(path)?;
            notes.extend(bvh.warnings.iter().cloned());
            match (&opts.bvh_map, KeypointRig::detect(&bvh)) {
                (None, Some(rig)) => {
                    // positions through forward kinematics, then the keypoint path
                    details = serde_json::json!({"bvh_keypoint_rig": rig.name});
                    let kp = vg_filter::bvh_fk::bvh_to_keypoints(&bvh, &rig, path)?;
                    if let Some(track) = &opts.object_track {
                        let (w, info) =
                            object_track(&bvh, &rig, track, opts.grasp_auto, opts.end.as_deref())?;
                        window = w;
                        details["object_track"] = info;
                    }
                    keypoints_to_motion(&kp, opts.hand, path)?.motion
                }
                (map, _) => {
                    if opts.object_track.is_some() {
                        bail!(
                            "--object-track: {} is read through a bone mapping; tracks are read beside the rigs read through forward kinematics (manipnet)",
                            path.display()
                        );
                    }
                    let mapping = match map {
                        Some(m) => BvhMapping::read(m)?,
                        None => BvhMapping::detect(&bvh, path)?,
                    };
                    details = serde_json::json!({"bvh_mapping": mapping.name});
                    bvh_to_motion(&bvh, &mapping, path)?
                }
            }
        }
        InputFormat::Csv => vg_filter::csv::read_csv(path, opts.fps)?,
    };
    Ok(RawInput {
        path: path.to_path_buf(),
        motion,
        format,
        notes,
        details,
        window,
        missing,
    })
}

impl RawInput {
    /// The motion within `opts.start`/`opts.end` (or the window `grasp_auto` chose), resampled
    /// to `opts.fps_out`: what the reconstruction starts from.
    pub fn selected(&self, opts: &InputOptions) -> Result<Motion> {
        let m = &self.motion;
        let n = m.len();
        let (start, end, what) = match self.window {
            Some((a, b)) => (a, b + 1, "--grasp auto"),
            None => {
                let at = |v: &Option<String>, what, default| {
                    v.as_deref()
                        .map(|s| frame_of(s, m.fps, what))
                        .transpose()
                        .map(|f| f.unwrap_or(default))
                };
                (
                    at(&opts.start, "--start", 0)?,
                    at(&opts.end, "--end", n)?,
                    "--start/--end",
                )
            }
        };
        // a gap too long to make up, inside the part kept
        let inside: Vec<usize> = self
            .missing
            .iter()
            .copied()
            .filter(|&t| t >= start && t < end)
            .collect();
        if let Some((first, len)) = vg_filter::keypoints::longest_run(&inside)
            && len as f64 / m.fps > MAX_GAP_S
        {
            let kept: Vec<usize> = (start..end)
                .filter(|t| self.missing.binary_search(t).is_err())
                .collect();
            let (a, k) = vg_filter::keypoints::longest_run(&kept).unwrap_or((start, 0));
            anyhow::bail!(
                "{}: frames {first}-{} ({:.2}-{:.2} s) have no usable hand: {:.2} s is too long a gap to interpolate (over {MAX_GAP_S} s); choose a window without it with --start/--end (the longest stretch with a hand is --start {:.2}s --end {:.2}s)",
                self.path.display(),
                first + len - 1,
                first as f64 / m.fps,
                (first + len) as f64 / m.fps,
                len as f64 / m.fps,
                a as f64 / m.fps,
                (a + k) as f64 / m.fps
            );
        }
        let m = if start > 0 || end < n {
            m.window(start, end)
                .map_err(|e| anyhow::anyhow!("{}: {what}: {e}", self.path.display()))?
        } else {
            m.clone()
        };
        anyhow::ensure!(
            opts.fps_out.is_finite() && opts.fps_out >= 0.0,
            "--fps-out must be >= 0, got {}",
            opts.fps_out
        );
        if opts.fps_out > 0.0 {
            Ok(m.downsample(opts.fps_out)?)
        } else {
            Ok(m)
        }
    }
}
