//! `vgrasp learn`: from a recording of a hand to a grasping controller in one command. Each step
//! is the command of the same name (reconstruct and adapt, train, eval with the baseline, render,
//! record),
//! run one after another into one folder, which is then an ordinary run folder.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use crate::learn::TrainArgs;
use crate::render::{RenderOptions, Renderer, View, render_gif};
use vg_train::{BASELINE_LABEL, EvalCase, EvalSummary, baseline_env, evaluate};
use vg_train::{Driver, load_policy};

/// Arguments of `vgrasp learn`.
#[derive(Debug, Args)]
pub struct LearnArgs {
    /// The recording: a video, a keypoints JSON, a BVH or a CSV of the 20 angles.
    pub input: PathBuf,
    /// Output folder: the run (policy.json, config.toml, reference.json, ...) and the
    /// reconstruction, evaluation, GIF and MCAP.
    #[arg(long, default_value = "runs/learn")]
    pub out: PathBuf,
    /// The training settings (the evaluation uses the middle of the λ range, on each object).
    #[command(flatten)]
    pub settings: crate::learn::SettingsArgs,
    /// Evaluation episodes per object.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// The video is mirrored (a selfie view).
    #[arg(long)]
    pub mirrored: bool,
    /// Bone-name mapping for a BVH whose rig is not built in (TOML).
    #[arg(long)]
    pub bvh_map: Option<PathBuf>,
    /// Frame rate of a CSV or plain keypoints input, frames/s.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Keep the recording from here on: seconds (`2.5s`) or a frame (`300`).
    #[arg(long)]
    pub start: Option<String>,
    /// Keep the recording up to here: seconds or a frame.
    #[arg(long)]
    pub end: Option<String>,
    /// The object's track beside a BVH take (ManipNet's `mug1.bvh`), frame-aligned with it.
    #[arg(long)]
    pub object_track: Option<PathBuf>,
    /// `auto`: learn from the grasp before the object's first lift (needs --object-track).
    #[arg(long, value_parser = ["auto"], requires = "object_track", conflicts_with_all = ["start", "end"])]
    pub grasp: Option<String>,
    /// Learn on the person's own hand: fit it to the recording's keypoints (as `vgrasp hand
    /// fit`; reconstruction/hand.toml) and adapt, train and evaluate on it.
    #[arg(long, conflicts_with = "hand")]
    pub fit_hand: bool,
    /// Place the recorded object where the hand held it, with the track's mesh (as `vgrasp
    /// train --object-from-track`; needs --object-track). The reference is then trained on as
    /// recorded (--no-adapt): binding its closure to a sphere would move the fingertips off the
    /// object where it was held.
    #[arg(long, requires = "object_track")]
    pub object_from_track: bool,
    /// Train on the reconstruction as it is, without binding its closure to the model hand
    /// (`vgrasp adapt`: by default the grasp pose is reshaped to cage the middle training sphere).
    #[arg(long)]
    pub no_adapt: bool,
}

fn step(k: usize, what: &str) {
    #[allow(clippy::print_stderr)]
    {
        eprintln!("[{k}/5] {what}");
    }
}

/// Runs `vgrasp learn`.
#[allow(clippy::print_stdout)]
pub fn run(args: &LearnArgs, progress: bool) -> Result<()> {
    let start = Instant::now();
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    anyhow::ensure!(
        args.input.is_file(),
        "{}: no such input file",
        args.input.display()
    );
    let out = &args.out;
    let rec_dir = out.join("reconstruction");
    std::fs::create_dir_all(&rec_dir)
        .with_context(|| format!("{}: cannot create the folder", rec_dir.display()))?;
    let p = |name: &str| rec_dir.join(name);
    let s = |p: PathBuf| p.display().to_string();

    // 1. reconstruct (pose first, for a video)
    step(
        1,
        &format!(
            "reconstructing {}{}",
            args.input.display(),
            if crate::reconstruct::is_video(&args.input) {
                " (pose with MediaPipe first)"
            } else {
                ""
            }
        ),
    );
    let mut argv = vec![
        "reconstruct".to_string(),
        s(args.input.clone()),
        "-o".into(),
        s(p("reference.json")),
        "--plot".into(),
        s(p("reference.png")),
        "--report".into(),
        s(p("report.json")),
    ];
    if crate::reconstruct::is_video(&args.input) {
        argv.extend(["--keypoints-out".into(), s(p("keypoints.json"))]);
    }
    if args.mirrored {
        argv.push("--mirrored".into());
    }
    if let Some(m) = &args.bvh_map {
        argv.extend(["--bvh-map".into(), s(m.clone())]);
    }
    if let Some(f) = args.fps {
        argv.extend(["--fps".into(), f.to_string()]);
    }
    if let Some(v) = &args.start {
        argv.extend(["--start".into(), v.clone()]);
    }
    if let Some(v) = &args.end {
        argv.extend(["--end".into(), v.clone()]);
    }
    if let Some(t) = &args.object_track {
        argv.extend(["--object-track".into(), s(t.clone())]);
    }
    if let Some(g) = &args.grasp {
        argv.extend(["--grasp".into(), g.clone()]);
    }
    let mut settings = args.settings.clone();
    if args.fit_hand {
        argv.extend(["--fit-hand".into(), s(p("hand.toml"))]);
        settings.hand = Some(s(p("hand.toml")));
    }
    crate::reconstruct::run(&crate::reconstruct::parse_args(argv)?, progress)?;
    let reference = if args.no_adapt || args.object_from_track {
        p("reference.json")
    } else {
        let (run, _) = settings.resolve()?;
        let lambda = crate::adapt::training_lambda(&run);
        let cfg = vg_train::adapt::AdaptConfig {
            radius: crate::adapt::sphere_radius(&run, lambda),
            ..Default::default()
        };
        let (report, _) = crate::adapt::adapt_file(
            &p("reference.json"),
            &p("reference-adapted.json"),
            &run.hand,
            lambda,
            &cfg,
            &[],
            None,
        )?;
        let worst = |g: &[f64; 5]| g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        #[allow(clippy::print_stderr)]
        {
            eprintln!(
                "      bound to the {} hand: its tips {:.1} mm from the λ {lambda} sphere at most, \
                 {:.1} mm as recorded (change {:.1}° on average)",
                run.hand,
                worst(&report.after.tip_gaps_mm),
                worst(&report.before.tip_gaps_mm),
                report.mean_change_deg
            );
        }
        p("reference-adapted.json")
    };

    // 2. train on it
    step(2, &format!("training on it into {}", out.display()));
    crate::learn::train(
        &TrainArgs {
            reference: Some(reference),
            settings,
            out: out.clone(),
            resume: false,
            record: None,
            object_at: None,
            object_from_track: args.object_from_track,
        },
        progress,
    )?;

    // 3. evaluate, with the baseline on the same episodes
    let lp = load_policy(Some(out), None)?;
    let chosen = lp.reference(None, false)?;
    let [lo, hi] = lp.config.env.object.lambda_range;
    let lambda = 0.5 * (lo + hi);
    let kinds = lp.config.env.object.kinds.clone();
    step(
        3,
        &format!(
            "evaluating on {} at λ {lambda} ({} episodes each, 5 mm placement noise), against the reference played without learning",
            kinds
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", "),
            args.episodes
        ),
    );
    let base_env = baseline_env(&lp.config.env);
    let mut rows: Vec<EvalSummary> = Vec::new();
    let mut recorded = Vec::new();
    for &kind in &kinds {
        let case = EvalCase {
            env: &lp.config.env,
            hand: &lp.config.hand,
            reference: &chosen.reference.motion,
            sizes: &chosen.reference.sizes,
            kind,
            lambda,
            jitter: 0.005,
            episodes: args.episodes,
            seed: 1000,
        };
        let (summary, mut runs) = evaluate(&case, &lp.driver(), &s(lp.path.clone()), true)?;
        let base_case = EvalCase {
            env: &base_env,
            ..case
        };
        let (base, _) = evaluate(&base_case, &Driver::Zero, BASELINE_LABEL, false)?;
        let mut summary = summary.with_baseline(base);
        summary.reference = Some(s(chosen.reference.path.clone()));
        summary.reference_sha256 = Some(chosen.reference.sha256.clone());
        rows.push(summary);
        recorded.extend(runs.drain(..).take(1));
    }
    crate::fsutil::write_atomic(
        &out.join("eval.json"),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;

    // 4. record every object's first episode for Foxglove
    step(4, "recording the episodes for Foxglove");
    let episodes: Vec<_> = recorded.iter().map(crate::record::episode).collect();
    crate::record::write_mcap(&out.join("episodes.mcap"), &episodes)?;

    // 5. render the first object's first episode
    step(5, "rendering the first evaluation episode");
    crate::render::quiet_headless_vulkan();
    let mut renderer = Renderer::new()?;
    let gif_opts = RenderOptions {
        width: 480,
        height: 360,
        view: View::ThreeQuarter,
        show_hulls: false,
        reference_overlay: true,
    };
    let first = recorded.first().context("an evaluated episode")?;
    render_gif(
        &mut renderer,
        &first.frames,
        2,
        &gif_opts,
        &out.join("grasp.gif"),
    )?;

    println!(
        "\nlearnt from {} ({} frames at {} fps, sha256 {}) in {:.0} s",
        args.input.display(),
        chosen.reference.motion.len(),
        chosen.reference.motion.fps,
        vg_train::reference::short(&chosen.reference.sha256),
        start.elapsed().as_secs_f64()
    );
    println!("\npolicy / baseline (the same episodes without learning):");
    println!(
        "{:<9} {:>15} {:>15} {:>11} {:>11}",
        "object", "Sim %", "eta %", "grasp %", "hold %"
    );
    let eta = |e: Option<f64>| e.map_or("–".to_string(), |v| format!("{:.2}", 100.0 * v));
    for r in &rows {
        let b = r.baseline.as_deref().expect("with its baseline");
        let pair = |a: String, b: String| format!("{a} / {b}");
        println!(
            "{:<9} {:>15} {:>15} {:>11} {:>11}",
            r.object,
            pair(
                format!("{:.1}", 100.0 * r.sim),
                format!("{:.1}", 100.0 * b.sim)
            ),
            pair(eta(r.eta), eta(b.eta)),
            pair(
                format!("{:.0}", 100.0 * r.grasp_rate),
                format!("{:.0}", 100.0 * b.grasp_rate)
            ),
            pair(
                format!("{:.0}", 100.0 * r.hold_success),
                format!("{:.0}", 100.0 * b.hold_success)
            ),
        );
    }
    println!(
        "(η only over the episodes whose five tips were all in contact at once; hold: {} s, within {} mm of the palm and under {} cm/s)",
        vg_env::HOLD_SECONDS,
        1000.0 * vg_env::HOLD_MAX_DISPLACEMENT,
        100.0 * vg_env::HOLD_MAX_SPEED
    );
    println!("\nin {}:", out.display());
    for (f, what) in [
        (
            "policy.json",
            "the controller (vgrasp eval|render|export --run)",
        ),
        ("config.toml", "its training settings"),
        ("reference.json", "the reference it learnt from"),
        ("metrics.csv", "training metrics per update"),
        ("curves.png", "learning curves"),
        ("eval.json", "the evaluation above, per episode"),
        ("grasp.gif", "the first evaluation episode"),
        ("episodes.mcap", "one episode per object, for Foxglove"),
        (
            "reconstruction/",
            "keypoints, reference, its plot and report, and the reference bound to the hand",
        ),
    ] {
        println!("    {f:<16} {what}");
    }
    Ok(())
}
