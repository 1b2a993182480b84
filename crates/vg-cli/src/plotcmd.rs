//! `vgrasp plot`: an evaluation sweep (Sim and η against λ and against the hand), and the joint
//! angles of one simulated episode against the reference.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use vg_filter::Motion;

use vg_train::experiment::{Row, draw_morphology, draw_sweep};
use vg_train::{Driver, load_policy, run_episode};
use vg_train::{EvalCase, evaluate, hand_spec};
use vg_viz::plot::{STAGE_COLORS, Series, plot_joints};

/// What to plot.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// Sim, η and hold success against λ, and Sim and η against the hand morphology.
    Sweep(SweepArgs),
    /// The joint angles of one simulated episode against the reference (20 panels).
    Joints(JointsArgs),
}

/// The policy and scene options the plots share.
#[derive(Debug, Args)]
pub struct Source {
    /// A run folder.
    #[arg(long, conflicts_with = "policy")]
    pub run: Option<PathBuf>,
    /// A policy file (default: the bundled policy).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Reference motion (default: the policy's own). Another one than the policy's is refused
    /// unless --allow-other-reference.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Play the policy on a --reference other than its own.
    #[arg(long)]
    pub allow_other_reference: bool,
    /// Object: sphere, cube, cylinder or a mesh file (.obj, .stl, .ply, .glb, .gltf).
    #[arg(long, default_value = "sphere")]
    pub object: String,
    /// A mesh object's options.
    #[command(flatten)]
    pub mesh: crate::learn::MeshArgs,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Arguments of `vgrasp plot sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    source: Source,
    /// λ values, `from:to:step`.
    #[arg(long, default_value = "0.2:1.4:0.1")]
    lambdas: String,
    /// Hands for the morphology panel (at --lambda).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "normal,long,short,irregular"
    )]
    hands: Vec<String>,
    /// λ of the morphology panel.
    #[arg(long, default_value_t = 0.75)]
    lambda: f64,
    /// Episodes per point.
    #[arg(long, default_value_t = 3)]
    episodes: usize,
    /// Output PNG or SVG; the morphology plot goes beside it as NAME.hands.EXT.
    #[arg(short, long, default_value = "sweep.png")]
    output: PathBuf,
}

/// Arguments of `vgrasp plot joints`.
#[derive(Debug, Args)]
pub struct JointsArgs {
    #[command(flatten)]
    source: Source,
    /// Size factor.
    #[arg(long, default_value_t = 0.75)]
    lambda: f64,
    /// Hand (default: the policy's).
    #[arg(long)]
    hand: Option<String>,
    /// Output PNG or SVG.
    #[arg(short, long, default_value = "joints.png")]
    output: PathBuf,
}

fn parse_range(s: &str) -> Result<Vec<f64>> {
    let p: Vec<f64> = s
        .split(':')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--lambdas {s:?}: {e} (expected from:to:step)"))?;
    let [a, b, step] = p[..] else {
        bail!("--lambdas {s:?}: expected from:to:step");
    };
    if !(a > 0.0 && b >= a && step > 0.0) {
        bail!("--lambdas {s:?}: need 0 < from <= to and step > 0");
    }
    let n = ((b - a) / step + 1e-9).floor() as usize;
    Ok((0..=n).map(|i| a + step * i as f64).collect())
}

fn check_ext(p: &std::path::Path) -> Result<()> {
    match p.extension().and_then(|e| e.to_str()) {
        Some("png" | "svg") => Ok(()),
        _ => bail!("{}: the plot must end in .png or .svg", p.display()),
    }
}

/// Runs `vgrasp plot`.
pub fn run(cmd: &PlotCommand) -> Result<()> {
    match cmd {
        PlotCommand::Sweep(a) => sweep(a),
        PlotCommand::Joints(a) => joints(a),
    }
}

fn sweep(a: &SweepArgs) -> Result<()> {
    check_ext(&a.output)?;
    let lambdas = parse_range(&a.lambdas)?;
    for h in &a.hands {
        hand_spec(h)?;
    }
    let s = &a.source;
    let mut lp = load_policy(s.run.as_deref(), s.policy.as_deref())?;
    let kind = crate::learn::object_kind(&s.object, &s.mesh, &mut lp.config.env)?;
    let chosen = lp.reference(s.reference.as_deref(), s.allow_other_reference)?;
    let reference = chosen.reference;
    let label = lp.path.display().to_string();
    let driver = lp.driver();
    let base_env = vg_train::baseline_env(&lp.config.env);
    let one = |lambda: f64, hand: &str| -> Result<Row> {
        let case = |env| EvalCase {
            env,
            hand,
            reference: &reference.motion,
            sizes: &reference.sizes,
            kind,
            lambda,
            jitter: 0.005,
            episodes: a.episodes,
            seed: s.seed,
        };
        let (ours, _) = evaluate(&case(&lp.config.env), &driver, &label, false)?;
        let (base, _) = evaluate(
            &case(&base_env),
            &Driver::Zero,
            "reference feedforward",
            false,
        )?;
        Ok(Row {
            case: format!("{hand} λ={lambda}"),
            paper_sim: None,
            paper_eta: None,
            target_sim: None,
            target_eta: None,
            ours,
            no_noise: None,
            baseline: Some(base),
            seeds: None,
        })
    };
    let bar = indicatif::ProgressBar::new((lambdas.len() + a.hands.len()) as u64);
    let mut rows = Vec::new();
    for &l in &lambdas {
        rows.push(one(l, "normal")?);
        bar.inc(1);
    }
    let mut hands = Vec::new();
    for h in &a.hands {
        hands.push(one(a.lambda, h)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    draw_sweep(&rows, &a.output)?;
    let ext = a
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("png");
    let hands_out = a.output.with_extension(format!("hands.{ext}"));
    draw_morphology(&hands, &hands_out)?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!("wrote {} and {}", a.output.display(), hands_out.display());
    }
    Ok(())
}

fn joints(a: &JointsArgs) -> Result<()> {
    check_ext(&a.output)?;
    let s = &a.source;
    let mut lp = load_policy(s.run.as_deref(), s.policy.as_deref())?;
    let kind = crate::learn::object_kind(&s.object, &s.mesh, &mut lp.config.env)?;
    let chosen = lp.reference(s.reference.as_deref(), s.allow_other_reference)?;
    let reference = chosen.reference;
    let hand = a.hand.clone().unwrap_or_else(|| lp.config.hand.clone());
    let mut env = vg_env::GraspEnv::with_size_variants(
        lp.config.env.clone(),
        hand_spec(&hand)?,
        &reference.motion,
        &reference.sizes,
    )?;
    env.set_object(kind, a.lambda)?;
    let driver = lp.driver();
    let run = run_episode(&mut env, &driver, s.seed, true)?;
    let fps = lp.config.env.control_hz;
    let deg = |f: &dyn Fn(&vg_env::SceneState) -> [f64; 20]| -> Result<Motion> {
        Ok(Motion::new(
            fps,
            run.frames
                .iter()
                .map(|st| f(st).map(f64::to_degrees))
                .collect(),
        )?)
    };
    let sim = deg(&|st| st.joint_angles)?;
    let refm = deg(&|st| st.reference_angles)?;
    let title = format!(
        "simulated vs reference joint angles: {} λ = {}, hand {}, Sim {:.1}%, η {} (x: control steps)",
        kind.name(),
        a.lambda,
        hand,
        100.0 * run.info.sim,
        run.info.eta.map_or("– (no grasp)".to_string(), |e| format!(
            "{:.1}%",
            100.0 * e.value
        ))
    );
    let staged = crate::fsutil::Staged::new(&a.output)?;
    plot_joints(
        staged.path(),
        &title,
        &[
            Series {
                label: "reference",
                color: vg_viz::plot::RGBColor(220, 60, 40),
                width: 3,
                motion: &refm,
            },
            Series {
                label: "simulated",
                color: STAGE_COLORS[3],
                width: 2,
                motion: &sim,
            },
        ],
    )?;
    staged.commit()?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!("wrote {}", a.output.display());
    }
    Ok(())
}
