//! `vgrasp reconstruct`: video, keypoints, BVH or CSV → reference motion.
//!
//! Stages: raw angles → peak clipping (Eq. 1-2) → CMA-ES corrective offsets (Eq. 3) → Table-1
//! limits. Everything is computed first and the outputs are written at the end, each atomically.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};
use vg_filter::angles::HandSkeleton;
use vg_filter::angles::Handedness;
use vg_filter::bvh::{Bvh, BvhMapping, bvh_to_motion, write_bvh};
use vg_filter::clip::{ClipConfig, peak_clip};
use vg_filter::keypoints::{Keypoints, keypoints_to_motion};
use vg_filter::limits::JointLimits;
use vg_filter::reference::ReferenceFile;
use vg_filter::{Motion, NUM_JOINTS};

use crate::fsutil::{Staged, sha256_file};
use crate::plot::{STAGE_COLORS, Series, plot_joints};
use crate::pose;

/// Input formats of `reconstruct`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum InputFormat {
    /// A video file: `vgrasp pose` runs first.
    Video,
    /// Keypoints JSON (`vgrasp pose` output, or `{"frames": [N x 21 x 3]}`).
    Keypoints,
    /// BVH with finger joints.
    Bvh,
    /// CSV of the 20 angles, degrees.
    Csv,
}

/// Where to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Angles straight from the input.
    Raw,
    /// After peak clipping.
    Filtered,
    /// After the CMA-ES offsets.
    Optimized,
    /// After binding to the joint limits.
    Final,
}

impl Stage {
    fn name(self) -> &'static str {
        ["raw", "filtered", "optimized", "final"][self as usize]
    }
}

/// Hand side, for the CLI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HandSide {
    /// The right hand.
    #[default]
    Right,
    /// The left hand.
    Left,
}

impl From<HandSide> for Handedness {
    fn from(h: HandSide) -> Self {
        match h {
            HandSide::Right => Handedness::Right,
            HandSide::Left => Handedness::Left,
        }
    }
}

/// The reconstruction settings, as in a `--config` TOML file (every section optional).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ReconstructConfig {
    /// Peak-clipping thresholds (Eq. 2), degrees per frame.
    pub clip: ClipConfig,
    /// Sliding-window CMA-ES (Eq. 3).
    pub cmaes: vg_cmaes::trajectory::TrajectoryConfig,
}

/// Arguments of `vgrasp reconstruct`.
#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Input: a video, a keypoints JSON, a BVH or a CSV of the 20 angles.
    pub input: PathBuf,
    /// Output reference motion (JSON).
    #[arg(short, long, default_value = "reference.json")]
    pub output: PathBuf,
    /// Input format (detected from the extension and content otherwise).
    #[arg(long)]
    pub from: Option<InputFormat>,
    /// Stop after this stage and write its angles.
    #[arg(long, value_enum, default_value_t = Stage::Final)]
    pub until: Stage,
    /// Settings file (TOML with `[clip]` and `[cmaes]` sections).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which hand the input shows.
    #[arg(long, value_enum, default_value_t = HandSide::Right)]
    pub hand: HandSide,
    /// The video is mirrored (a selfie view).
    #[arg(long)]
    pub mirrored: bool,
    /// Frame rate of a CSV or plain keypoints input, frames/s.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Bone-name mapping for a BVH whose rig is not built in (TOML).
    #[arg(long)]
    pub bvh_map: Option<PathBuf>,
    /// Keep the input from here on: seconds (`2.5s`) or a frame of the input (`300`).
    #[arg(long)]
    pub start: Option<String>,
    /// Keep the input up to here (exclusive): seconds (`4s`) or a frame of the input.
    #[arg(long)]
    pub end: Option<String>,
    /// Output rate, frames/s: a faster input is resampled to it by averaging the input frames
    /// within half an output period of each output frame (30, the control rate: the filter's
    /// per-frame thresholds are set for it); a slower one is kept. 0 keeps the input's rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps_out: f64,
    /// The object's 6-DoF track, frame-aligned with a BVH hand (a ManipNet take's `cube_med.bvh`);
    /// the reference's provenance then records where the object was relative to the wrist at the
    /// end of the window.
    #[arg(long)]
    pub object_track: Option<PathBuf>,
    /// `auto`: the window is the grasp before the object's first lift, found from
    /// --object-track (docs/reconstruction.md gives the rule).
    #[arg(long, value_parser = ["auto"], requires = "object_track", conflicts_with_all = ["start", "end"])]
    pub grasp: Option<String>,
    /// Number of CMA-ES windows (overrides the config).
    #[arg(long, conflicts_with = "window_frames")]
    pub windows: Option<usize>,
    /// CMA-ES window length in frames (overrides the config).
    #[arg(long)]
    pub window_frames: Option<usize>,
    /// CMA-ES evaluations per window problem (overrides the config).
    #[arg(long)]
    pub budget: Option<u64>,
    /// Random seed of the CMA-ES (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Also write the keypoints of a video input here.
    #[arg(long)]
    pub keypoints_out: Option<PathBuf>,
    /// Plot of the stages' joint angles (.png or .svg).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Export the result as BVH (opens in Blender).
    #[arg(long)]
    pub export_bvh: Option<PathBuf>,
    /// Per-stage figures as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// `vgrasp reconstruct`'s arguments from a command line (`argv[0]` is the command's name):
/// how `demo` and `learn` run the reconstruction with the same options a user would type.
pub fn parse_args<I, T>(argv: I) -> Result<ReconstructArgs>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: ReconstructArgs,
    }
    use clap::Parser as _;
    Ok(Cli::try_parse_from(argv)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .args)
}

/// Whether `path` is a video, by its extension (what `detect_format` reads first).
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

fn detect_format(path: &Path) -> Result<InputFormat> {
    let ext = extension(path);
    Ok(match ext.as_str() {
        e if video_ext(e) => InputFormat::Video,
        "json" => InputFormat::Keypoints,
        "bvh" => InputFormat::Bvh,
        "csv" => InputFormat::Csv,
        _ => {
            // sniff the content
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

/// Figures for one stage of the report.
#[derive(Debug, Serialize)]
struct StageReport {
    stage: &'static str,
    /// Mean absolute second difference, degrees/frame².
    jitter_deg: f64,
    /// Largest per-frame change, degrees.
    max_step_deg: f64,
    /// Eq. 3's E1: sum over frames of the L2 norm of the frame-to-frame change, degrees.
    e1: f64,
    /// Eq. 3's E2: sum over frames of the L2 norm of the difference from the filtered motion
    /// (the corrective offsets), degrees.
    e2: f64,
    /// Values outside the Table-1 limits, and the largest excess.
    limit_violations: vg_filter::limits::Violations,
    /// Wall time of the stage, seconds.
    seconds: f64,
}

fn e1(m: &Motion) -> f64 {
    m.frames
        .windows(2)
        .map(|w| {
            (0..NUM_JOINTS)
                .map(|j| (w[1][j] - w[0][j]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

fn e2(m: &Motion, filtered: &Motion) -> f64 {
    m.frames
        .iter()
        .zip(&filtered.frames)
        .map(|(a, b)| {
            (0..NUM_JOINTS)
                .map(|j| (a[j] - b[j]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

fn stage_report(stage: Stage, m: &Motion, filtered: Option<&Motion>, seconds: f64) -> StageReport {
    StageReport {
        stage: stage.name(),
        jitter_deg: m.jitter(),
        max_step_deg: m.max_step(),
        e1: e1(m),
        e2: filtered.map_or(0.0, |f| e2(m, f)),
        limit_violations: JointLimits::table1().violations(m),
        seconds,
    }
}

struct RawInput {
    motion: Motion,
    format: InputFormat,
    notes: Vec<String>,
    extra: serde_json::Value,
    /// The input frames `--grasp auto` chose.
    window: Option<(usize, usize)>,
}

/// An input time: `2.5s` (seconds) or `300` (a frame), as a frame index at `fps`.
fn frame_of(s: &str, fps: f64, what: &str) -> Result<usize> {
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
    rig: &vg_filter::bvh_fk::KeypointRig,
    path: &Path,
    grasp: bool,
    args_end: Option<&str>,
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
    let end_arg = args_end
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

/// `--start`/`--end` (or the window `--grasp auto` chose), then `--fps-out`.
fn select_and_resample(
    m: Motion,
    window: Option<(usize, usize)>,
    args: &ReconstructArgs,
) -> Result<Motion> {
    let n = m.len();
    let (start, end, what) = match window {
        Some((a, b)) => (a, b + 1, "--grasp auto"),
        None => {
            let at = |v: &Option<String>, what, default| {
                v.as_deref()
                    .map(|s| frame_of(s, m.fps, what))
                    .transpose()
                    .map(|f| f.unwrap_or(default))
            };
            (
                at(&args.start, "--start", 0)?,
                at(&args.end, "--end", n)?,
                "--start/--end",
            )
        }
    };
    let m = if start > 0 || end < n {
        m.window(start, end)
            .map_err(|e| anyhow::anyhow!("{}: {what}: {e}", args.input.display()))?
    } else {
        m
    };
    anyhow::ensure!(
        args.fps_out.is_finite() && args.fps_out >= 0.0,
        "--fps-out must be >= 0, got {}",
        args.fps_out
    );
    if args.fps_out > 0.0 {
        Ok(m.downsample(args.fps_out)?)
    } else {
        Ok(m)
    }
}

fn read_input(
    args: &ReconstructArgs,
    progress: bool,
    staged: &mut Vec<Staged>,
) -> Result<RawInput> {
    let path = &args.input;
    if !path.is_file() {
        bail!("{}: no such file", path.display());
    }
    let format = match args.from {
        Some(f) => f,
        None => detect_format(path)?,
    };
    let hand: Handedness = args.hand.into();
    let mut notes = Vec::new();
    let mut extra = serde_json::Value::Null;
    let mut window = None;
    if args.object_track.is_some() && format != InputFormat::Bvh {
        bail!(
            "--object-track: {} is not a BVH take; the track must be frame-aligned with a BVH hand",
            path.display()
        );
    }
    let keypoints_motion = |kp_path: &Path, notes: &mut Vec<String>| -> Result<Motion> {
        let kp = Keypoints::read(kp_path, args.fps)?;
        let c = keypoints_to_motion(&kp, hand, kp_path)?;
        if !c.filled.is_empty() {
            notes.push(format!(
                "{}: {} of {} frames had no detection and were interpolated",
                kp_path.display(),
                c.filled.len(),
                kp.frames.len()
            ));
        }
        Ok(c.motion)
    };
    let motion = match format {
        InputFormat::Video => {
            let kp_dest = match &args.keypoints_out {
                Some(p) => p.clone(),
                None => args.output.with_extension("keypoints.json"),
            };
            let stage = Staged::new(&kp_dest)?;
            let opts = pose::PoseOptions {
                hand: match args.hand {
                    HandSide::Right => pose::Hand::Right,
                    HandSide::Left => pose::Hand::Left,
                },
                mirrored: args.mirrored,
                ..Default::default()
            };
            let summary = pose::run_pose(path, stage.path(), &opts, progress)?;
            extra = serde_json::json!({"pose": {"frames": summary.n_frames, "detected": summary.n_detected, "seconds": summary.seconds}});
            let m = keypoints_motion(stage.path(), &mut notes)?;
            if args.keypoints_out.is_some() {
                staged.push(stage);
            }
            m
        }
        InputFormat::Keypoints => keypoints_motion(path, &mut notes)?,
        InputFormat::Bvh => {
            let bvh = Bvh::read(path)?;
            notes.extend(bvh.warnings.iter().cloned());
            let rig = vg_filter::bvh_fk::KeypointRig::detect(&bvh);
            match (&args.bvh_map, rig) {
                (None, Some(rig)) => {
                    // positions through forward kinematics, then the keypoint path
                    extra = serde_json::json!({"bvh_keypoint_rig": rig.name});
                    let kp = vg_filter::bvh_fk::bvh_to_keypoints(&bvh, &rig, path)?;
                    if let Some(track) = &args.object_track {
                        let (w, info) = object_track(
                            &bvh,
                            &rig,
                            track,
                            args.grasp.is_some(),
                            args.end.as_deref(),
                        )?;
                        window = w;
                        extra["object_track"] = info;
                    }
                    keypoints_to_motion(&kp, hand, path)?.motion
                }
                (map, _) => {
                    if args.object_track.is_some() {
                        bail!(
                            "--object-track: {} is read through a bone mapping; tracks are read beside the rigs read through forward kinematics (manipnet)",
                            path.display()
                        );
                    }
                    let mapping = match map {
                        Some(m) => BvhMapping::read(m)?,
                        None => BvhMapping::detect(&bvh, path)?,
                    };
                    extra = serde_json::json!({"bvh_mapping": mapping.name});
                    bvh_to_motion(&bvh, &mapping, path)?
                }
            }
        }
        InputFormat::Csv => vg_filter::csv::read_csv(path, args.fps)?,
    };
    Ok(RawInput {
        motion,
        format,
        notes,
        extra,
        window,
    })
}

fn load_config(args: &ReconstructArgs) -> Result<ReconstructConfig> {
    let mut cfg = match &args.config {
        Some(p) => crate::fsutil::read_toml::<ReconstructConfig>(p)?,
        None => ReconstructConfig::default(),
    };
    if let Some(w) = args.windows {
        cfg.cmaes.windows = vg_cmaes::trajectory::WindowSpec::Count(w);
    }
    if let Some(w) = args.window_frames {
        cfg.cmaes.windows = vg_cmaes::trajectory::WindowSpec::Frames(w);
    }
    if let Some(b) = args.budget {
        cfg.cmaes.max_evals_per_problem = b;
    }
    if let Some(s) = args.seed {
        cfg.cmaes.seed = s;
    }
    cfg.clip.validate()?;
    Ok(cfg)
}

/// Runs `vgrasp reconstruct`.
pub fn run(args: &ReconstructArgs, progress: bool) -> Result<()> {
    let cfg = load_config(args)?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!("--fps must be positive, got {}", args.fps);
    }
    // Check the destinations before the work.
    let mut staged: Vec<Staged> = Vec::new();
    let t0 = Instant::now();
    let input = read_input(args, progress, &mut staged)?;
    for n in &input.notes {
        log::warn!("{n}");
    }
    let raw = select_and_resample(input.motion, input.window, args)?;
    let mut reports = vec![stage_report(
        Stage::Raw,
        &raw,
        None,
        t0.elapsed().as_secs_f64(),
    )];
    let mut stages: Vec<(Stage, Motion)> = vec![(Stage::Raw, raw)];
    let mut windows_report = serde_json::Value::Null;

    if args.until >= Stage::Filtered {
        let t = Instant::now();
        let filtered = peak_clip(&stages[0].1, &cfg.clip);
        reports.push(stage_report(
            Stage::Filtered,
            &filtered,
            Some(&filtered),
            t.elapsed().as_secs_f64(),
        ));
        stages.push((Stage::Filtered, filtered));
    }
    if args.until >= Stage::Optimized {
        let t = Instant::now();
        let filtered = &stages[1].1;
        let (optimized, problems) = crate::reconstruct::optimize(filtered, &cfg.cmaes, progress)?;
        windows_report = serde_json::to_value(&problems)?;
        reports.push(stage_report(
            Stage::Optimized,
            &optimized,
            Some(filtered),
            t.elapsed().as_secs_f64(),
        ));
        stages.push((Stage::Optimized, optimized));
    }
    if args.until >= Stage::Final {
        let t = Instant::now();
        let bound = JointLimits::table1().clamp(&stages[2].1);
        reports.push(stage_report(
            Stage::Final,
            &bound,
            Some(&stages[1].1),
            t.elapsed().as_secs_f64(),
        ));
        stages.push((Stage::Final, bound));
    }
    let (last_stage, result) = stages.last().expect("at least the raw stage");

    let provenance = serde_json::json!({
        "input": {
            "path": args.input.display().to_string(),
            "sha256": sha256_file(&args.input)?,
            "format": input.format,
            "details": input.extra,
        },
        "stage": last_stage.name(),
        "hand": args.hand,
        "mirrored": args.mirrored,
        "config": cfg,
        "versions": {"vgrasp": env!("CARGO_PKG_VERSION"), "reference-schema": vg_filter::reference::VERSION},
        "notes": input.notes,
    });
    let reference = ReferenceFile::new(result, last_stage.name(), provenance);
    staged.push(Staged::with_bytes(
        &args.output,
        reference.to_json().as_bytes(),
    )?);

    if let Some(p) = &args.plot {
        let s = Staged::new(p)?;
        let series: Vec<Series<'_>> = stages
            .iter()
            .map(|(st, m)| Series {
                label: st.name(),
                color: STAGE_COLORS[*st as usize],
                width: if *st == Stage::Final { 2 } else { 1 },
                motion: m,
            })
            .collect();
        let title = format!(
            "{}: joint angles per stage (degrees over frames)",
            args.input
                .file_name()
                .map(|n| n.to_string_lossy())
                .unwrap_or_default()
        );
        plot_joints(s.path(), &title, &series)?;
        staged.push(s);
    }
    if let Some(p) = &args.export_bvh {
        staged.push(Staged::with_bytes(
            p,
            write_bvh(result, &HandSkeleton::default()).as_bytes(),
        )?);
    }
    if let Some(p) = &args.report {
        let report = serde_json::json!({
            "input": args.input.display().to_string(),
            "frames": result.len(),
            "fps": result.fps,
            "stages": reports,
            "windows": windows_report,
            "total_seconds": t0.elapsed().as_secs_f64(),
        });
        staged.push(Staged::with_bytes(
            p,
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?);
    }
    let mut written = Vec::new();
    for s in staged {
        written.push(s.commit()?);
    }
    let last = reports.last().expect("a stage");
    let first = &reports[0];
    log::info!(
        "jitter {:.3} -> {:.3} deg/frame^2",
        first.jitter_deg,
        last.jitter_deg
    );
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "{} frames at {} fps, stage {}: jitter {:.3} -> {:.3} deg/frame², largest step {:.1} -> {:.1} deg, {:.1} s",
            result.len(),
            result.fps,
            last_stage.name(),
            first.jitter_deg,
            last.jitter_deg,
            first.max_step_deg,
            last.max_step_deg,
            t0.elapsed().as_secs_f64()
        );
        for w in written {
            eprintln!("wrote {}", w.display());
        }
    }
    Ok(())
}

/// One CMA-ES window problem, for the report.
#[derive(Debug, Serialize)]
pub struct WindowReport {
    /// Problem number.
    index: usize,
    /// Frames optimised together (two windows), `[start, end)`.
    frames: [usize; 2],
    /// Frames whose offsets this problem fixed.
    kept: [usize; 2],
    /// Dimensions (frames × 20).
    dims: usize,
    /// Objective evaluations.
    evals: u64,
    /// Eq. 3 objective of the problem at its start and at its end.
    objective_init: f64,
    objective_final: f64,
    /// Why the search stopped.
    stop: String,
    /// Wall time, seconds.
    seconds: f64,
}

/// Runs the sliding-window CMA-ES of Eq. 3 on `filtered` and applies the offsets.
pub fn optimize(
    filtered: &Motion,
    cfg: &vg_cmaes::trajectory::TrajectoryConfig,
    progress: bool,
) -> Result<(Motion, Vec<WindowReport>)> {
    let flat: Vec<f64> = filtered.frames.iter().flatten().copied().collect();
    let n_problems = vg_cmaes::trajectory::problem_ranges(filtered.len(), &cfg.windows)
        .map_err(|e| anyhow::anyhow!("cmaes.windows: {e}"))?
        .len();
    let bar = if progress {
        indicatif::ProgressBar::new(n_problems as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "CMA-ES {bar:30} {pos}/{len} windows, {per_sec}, eta {eta} {msg}",
        )
        .expect("valid template"),
    );
    let mut reports = Vec::new();
    let result = vg_cmaes::trajectory::optimize(&flat, NUM_JOINTS, cfg, |p| {
        bar.inc(1);
        bar.set_message(format!("E {:.1} -> {:.1}", p.e_init, p.e_final));
        reports.push(WindowReport {
            index: p.index,
            frames: [p.frames.start, p.frames.end],
            kept: [p.kept.start, p.kept.end],
            dims: p.dims,
            evals: p.evals,
            objective_init: p.e_init,
            objective_final: p.e_final,
            stop: format!("{:?}", p.stop),
            seconds: p.wall_secs,
        });
    })
    .map_err(|e| anyhow::anyhow!("CMA-ES: {e}"))?;
    bar.finish_and_clear();
    let y = result.apply(&flat);
    let frames = y
        .chunks_exact(NUM_JOINTS)
        .map(|c| std::array::from_fn(|j| c[j]))
        .collect();
    Ok((Motion::new(filtered.fps, frames)?, reports))
}
