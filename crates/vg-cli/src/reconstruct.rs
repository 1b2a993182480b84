//! `vgrasp reconstruct`: video, keypoints, BVH or CSV → reference motion.
//!
//! Stages: raw angles → peak clipping (Eq. 1-2) → CMA-ES corrective offsets (Eq. 3) → Table-1
//! limits, computed by [`vg_recon::reconstruct`]; this module reads the options, runs the pose
//! sidecar for a video, shows progress and writes the outputs at the end, each atomically.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};
use vg_filter::angles::{HandSkeleton, Handedness};
use vg_filter::bvh::write_bvh;
use vg_filter::reference::ReferenceFile;
use vg_recon::{InputOptions, ReconstructConfig};

use crate::fsutil::{Staged, sha256_file};
use crate::pose;
use vg_viz::plot::{STAGE_COLORS, Series, plot_joints};

pub use vg_recon::is_video;

/// Input formats of `reconstruct`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InputFormat {
    /// A video file: `vgrasp pose` runs first.
    Video,
    /// Keypoints JSON (`vgrasp pose` output, or `{"frames": [N x 21 x 3]}`).
    Keypoints,
    /// BVH with finger joints.
    Bvh,
    /// CSV of the 20 angles (degrees), or of 21 keypoints a row.
    Csv,
    /// OpenPose's 3-D hand keypoints: a folder of `*_keypoints.json` frame files, or one file.
    Openpose,
}

impl From<InputFormat> for vg_recon::InputFormat {
    fn from(f: InputFormat) -> Self {
        match f {
            InputFormat::Video => vg_recon::InputFormat::Video,
            InputFormat::Keypoints => vg_recon::InputFormat::Keypoints,
            InputFormat::Bvh => vg_recon::InputFormat::Bvh,
            InputFormat::Csv => vg_recon::InputFormat::Csv,
            InputFormat::Openpose => vg_recon::InputFormat::OpenPose,
        }
    }
}

/// Where to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, ValueEnum)]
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

impl From<Stage> for vg_recon::Stage {
    fn from(s: Stage) -> Self {
        match s {
            Stage::Raw => vg_recon::Stage::Raw,
            Stage::Filtered => vg_recon::Stage::Filtered,
            Stage::Optimized => vg_recon::Stage::Optimized,
            Stage::Final => vg_recon::Stage::Final,
        }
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

/// Arguments of `vgrasp reconstruct`.
#[derive(Debug, Args)]
pub struct ReconstructArgs {
    /// Input: a video, a keypoints JSON, a BVH, a CSV (the 20 angles or 21 keypoints a row), or
    /// OpenPose's output folder.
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
    /// Frame rate of a CSV, plain keypoints or OpenPose input, frames/s.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Units of another estimator's keypoints: m, dm, cm, mm, in, or metres per unit (default:
    /// OpenPose millimetres, CSV and JSON metres). Only lengths depend on them (`hand fit`).
    #[arg(long, value_parser = parse_units)]
    pub keypoint_units: Option<f64>,
    /// Map of a BVH rig that is not recognised (TOML: which joints sit at the hand's keypoints,
    /// or a bone mapping; docs/reconstruction.md).
    #[arg(long)]
    pub bvh_map: Option<PathBuf>,
    /// Write the map that the BVH's joint names suggest here (for editing, then --bvh-map), and
    /// stop.
    #[arg(long, value_name = "RIG.toml")]
    pub write_bvh_map: Option<PathBuf>,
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
    /// Weight of the second differences in the final stage (overrides `[final] smooth`): 0
    /// only binds the angles to Table 1's limits (the paper's); above 0, the nearest motion
    /// within the limits with that penalty on its second differences (not the paper's; see
    /// docs/reconstruction.md).
    #[arg(long)]
    pub smooth: Option<f64>,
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
    /// Also fit the person's hand to the input's keypoints (as `vgrasp hand fit`) and write its
    /// spec here; the reference then carries the fit (`provenance.hand_fit`: the lengths and the
    /// spec), and `vgrasp experiment paper` on it adds a "fitted" retargeting row.
    #[arg(long, value_name = "HAND.toml")]
    pub fit_hand: Option<PathBuf>,
}

/// `--fit-hand`: the hand fitted to the keypoints at `path` (a video's staged keypoints, or the
/// input), as the provenance records it, and the spec file's text.
fn fit_hand(
    path: &std::path::Path,
    opts: &InputOptions,
    shown: &std::path::Path,
) -> Result<(serde_json::Value, String)> {
    let (kp, _) = vg_recon::read_keypoints(path, opts)?;
    let fit = vg_hand::fit::fit_keypoints(&kp.frames)
        .map_err(|e| anyhow::anyhow!("--fit-hand: {}: {e}", shown.display()))?;
    let spec = fit.spec.to_toml_string();
    let text = format!(
        "# A hand fitted by `vgrasp reconstruct --fit-hand` to {} ({} of {} detected frames kept).\n{spec}",
        shown.display(),
        fit.frames[1],
        fit.frames[0]
    );
    let mut v = serde_json::to_value(&fit)?;
    v["spec_toml"] = spec.into();
    Ok((v, text))
}

/// The input's sha256: a file's, or for an OpenPose folder that of its frame files' bytes in
/// name order.
fn input_digest(path: &std::path::Path) -> Result<String> {
    if path.is_dir() {
        vg_train::util::sha256_files(&vg_filter::estimators::openpose_frames(path)?)
    } else {
        sha256_file(path)
    }
}

/// A unit by name (m, dm, cm, mm, in) or metres per unit.
pub fn parse_units(s: &str) -> std::result::Result<f64, String> {
    if let Some(v) = vg_filter::bvh_map::metres_per(s) {
        return Ok(v);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "{s:?}: expected m, dm, cm, mm, in or a positive number of metres per unit"
        )),
    }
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

fn load_config(args: &ReconstructArgs) -> Result<ReconstructConfig> {
    let mut cfg = match &args.config {
        Some(p) => ReconstructConfig::read(p)?,
        None => ReconstructConfig::default(),
    }
    .with_cmaes_overrides(args.windows, args.window_frames, args.budget, args.seed);
    if let Some(s) = args.smooth {
        cfg.final_stage.smooth = s;
    }
    cfg.validate()?;
    Ok(cfg)
}

fn input_options(args: &ReconstructArgs) -> InputOptions {
    InputOptions {
        format: args.from.map(Into::into),
        hand: args.hand.into(),
        fps: args.fps,
        keypoint_units: args.keypoint_units,
        bvh_map: args.bvh_map.clone(),
        object_track: args.object_track.clone(),
        grasp_auto: args.grasp.is_some(),
        start: args.start.clone(),
        end: args.end.clone(),
        fps_out: args.fps_out,
    }
}

/// A hand fitted by `--fit-hand`: what the provenance records, and the spec file's text.
type FittedHand = (serde_json::Value, String);

/// Reads the input, and with `--fit-hand` fits the hand to its keypoints; a video goes through
/// the pose sidecar first (its keypoints are kept with `--keypoints-out`, and the details record
/// the pose step's figures).
fn read_input(
    args: &ReconstructArgs,
    opts: &InputOptions,
    progress: bool,
    staged: &mut Vec<Staged>,
) -> Result<(vg_recon::RawInput, Option<FittedHand>)> {
    let path = &args.input;
    if vg_recon::input_format(path, opts)? != vg_recon::InputFormat::Video {
        let input = vg_recon::read_input(path, opts)?;
        let fit = match args.fit_hand {
            Some(_) => Some(fit_hand(path, opts, path)?),
            None => None,
        };
        return Ok((input, fit));
    }
    if opts.object_track.is_some() {
        bail!(
            "--object-track: {} is not a BVH take; the track must be frame-aligned with a BVH hand",
            path.display()
        );
    }
    let kp_dest = match &args.keypoints_out {
        Some(p) => p.clone(),
        None => args.output.with_extension("keypoints.json"),
    };
    let stage = Staged::new(&kp_dest)?;
    let pose_opts = pose::PoseOptions {
        hand: match args.hand {
            HandSide::Right => pose::Hand::Right,
            HandSide::Left => pose::Hand::Left,
        },
        mirrored: args.mirrored,
        ..Default::default()
    };
    let summary = pose::run_pose(path, stage.path(), &pose_opts, progress)?;
    let kp_opts = InputOptions {
        format: Some(vg_recon::InputFormat::Keypoints),
        ..opts.clone()
    };
    // messages name the user's video, not the staged keypoints file
    let temp = stage.path().display().to_string();
    let shown = format!("{} (its keypoints)", path.display());
    let mut input = vg_recon::read_input(stage.path(), &kp_opts)
        .map_err(|e| anyhow::anyhow!("{}", format!("{e:#}").replace(&temp, &shown)))?;
    // fitted to the staged keypoints before they go
    let fit = match args.fit_hand {
        Some(_) => Some(fit_hand(stage.path(), &kp_opts, path)?),
        None => None,
    };
    for n in &mut input.notes {
        *n = n.replace(&temp, &shown);
    }
    input.path.clone_from(path);
    input.format = vg_recon::InputFormat::Video;
    if args.keypoints_out.is_some() {
        staged.push(stage);
    }
    input.details["pose"] = serde_json::json!({"frames": summary.n_frames, "detected": summary.n_detected, "seconds": summary.seconds});
    Ok((input, fit))
}

/// The process's peak resident memory so far, MB (Linux's `VmHWM`); `None` elsewhere.
fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// `--write-bvh-map`: writes the suggested map and says what is left to fill in.
fn write_bvh_map(args: &ReconstructArgs, dest: &std::path::Path) -> Result<()> {
    let map = vg_recon::suggest_bvh_map(&args.input, args.hand.into())?;
    crate::fsutil::write_atomic(dest, map.toml.as_bytes())?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!("wrote {} (from {})", dest.display(), map.source);
        if map.unfilled.is_empty() {
            eprintln!(
                "every keypoint has a joint; check the units, then reconstruct with --bvh-map {}",
                dest.display()
            );
        } else {
            eprintln!(
                "fill in {}, then reconstruct with --bvh-map {}",
                map.unfilled.join(", "),
                dest.display()
            );
        }
    }
    Ok(())
}

/// Runs `vgrasp reconstruct`.
pub fn run(args: &ReconstructArgs, progress: bool) -> Result<()> {
    if let Some(dest) = &args.write_bvh_map {
        return write_bvh_map(args, dest);
    }
    let cfg = load_config(args)?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!("--fps must be positive, got {}", args.fps);
    }
    let opts = input_options(args);
    // Check the destinations before the work.
    let mut staged: Vec<Staged> = Vec::new();
    let t0 = Instant::now();
    let (input, fit) = read_input(args, &opts, progress, &mut staged)?;
    // the fitted hand, staged with the other outputs
    let hand_fit = match (&args.fit_hand, fit) {
        (Some(dest), Some((mut fit, text))) => {
            staged.push(Staged::with_bytes(dest, text.as_bytes())?);
            fit["path"] = dest.display().to_string().into();
            Some(fit)
        }
        _ => None,
    };
    for n in &input.notes {
        log::warn!("{n}");
    }
    let raw = input.selected(&opts)?;
    let read_seconds = t0.elapsed().as_secs_f64();
    let bar = if progress && args.until >= Stage::Optimized {
        indicatif::ProgressBar::new(0)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "CMA-ES {bar:30} {pos}/{len} windows, {per_sec}, eta {eta} {msg}",
        )
        .expect("valid template"),
    );
    let mut rec = vg_recon::reconstruct(raw, &cfg, args.until.into(), |w, total| {
        bar.set_length(total as u64);
        bar.inc(1);
        bar.set_message(format!(
            "E {:.1} -> {:.1}",
            w.objective_init, w.objective_final
        ));
    })?;
    bar.finish_and_clear();
    // the raw stage's time is the reading
    rec.reports[0].seconds = read_seconds;
    let (last_stage, result) = rec.result();

    let mut provenance = vg_recon::provenance(&input, &opts, last_stage, &cfg);
    provenance["input"]["sha256"] = input_digest(&args.input)?.into();
    provenance["mirrored"] = args.mirrored.into();
    if let Some(f) = hand_fit {
        provenance["hand_fit"] = f;
    }
    let reference = ReferenceFile::new(result, last_stage.name(), provenance);
    staged.push(Staged::with_bytes(
        &args.output,
        reference.to_json().as_bytes(),
    )?);

    if let Some(p) = &args.plot {
        let s = Staged::new(p)?;
        let series: Vec<Series<'_>> = rec
            .stages
            .iter()
            .map(|(st, m)| Series {
                label: st.name(),
                color: STAGE_COLORS[*st as usize],
                width: if *st == vg_recon::Stage::Final { 2 } else { 1 },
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
            "stages": rec.reports,
            "windows": rec.windows,
            "total_seconds": t0.elapsed().as_secs_f64(),
            "peak_memory_mb": peak_memory_mb(),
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
    let last = rec.reports.last().expect("a stage");
    let first = &rec.reports[0];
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
