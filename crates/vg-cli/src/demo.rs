//! `vgrasp demo`: the whole pipeline on the bundled defaults, in under two minutes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use vg_env::ObjectKind;

use crate::learn::{asset, load_reference};
use crate::render::{RenderOptions, Renderer, View, render_gif, render_png};
use vg_train::load_policy;
use vg_train::{EvalCase, evaluate};

/// Arguments of `vgrasp demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(short, long, default_value = "out")]
    pub out: PathBuf,
    /// Keypoints to reconstruct (default: the bundled sphere grasp, the one the bundled policy
    /// was trained on).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Episodes per object.
    #[arg(long, default_value_t = 3)]
    pub episodes: usize,
    /// Size factor of the objects.
    #[arg(long, default_value_t = 0.75)]
    pub lambda: f64,
}

/// The bundled input: a synthetic sphere grasp as keypoints (assets/README.md).
const BUNDLED_INPUT: &str = "assets/motions/sphere.keypoints.json";
const BUNDLED_KEYPOINTS: &[u8] = include_bytes!("../../../assets/motions/sphere.keypoints.json");

/// Runs `vgrasp demo`.
#[allow(clippy::print_stdout)]
pub fn run(args: &DemoArgs, progress: bool) -> Result<()> {
    crate::render::quiet_headless_vulkan();
    let start = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the folder", out.display()))?;
    let p = |name: &str| out.join(name);
    let s = |p: PathBuf| p.display().to_string();

    // 1. reconstruct
    // the bundled keypoints: the checkout's file, or (an installed binary) the copy compiled in
    let bundled = asset(BUNDLED_INPUT);
    let _staged;
    let input = match &args.input {
        Some(p) => p.clone(),
        None if bundled.is_file() => bundled,
        None => {
            let f = tempfile::Builder::new()
                .prefix("vgrasp-sphere.")
                .suffix(".keypoints.json")
                .tempfile()
                .context("cannot stage the bundled keypoints")?;
            std::fs::write(f.path(), BUNDLED_KEYPOINTS)
                .context("cannot stage the bundled keypoints")?;
            let path = f.path().to_path_buf();
            _staged = f;
            path
        }
    };
    println!("1/4 reconstructing {}", input.display());
    let rec = crate::reconstruct::parse_args([
        "reconstruct".to_string(),
        s(input.clone()),
        "-o".into(),
        s(p("reference.json")),
        "--plot".into(),
        s(p("reference.png")),
        "--export-bvh".into(),
        s(p("reference.bvh")),
        "--report".into(),
        s(p("report.json")),
    ])?;
    crate::reconstruct::run(&rec, progress)?;
    let reference = load_reference(&p("reference.json"))?;

    // 2-3. evaluate on the three objects
    let lp = load_policy(None, None)?;
    println!(
        "2/4 evaluating {} on sphere, cube and cylinder (λ = {}, {} episodes each)",
        lp.path.display(),
        args.lambda,
        args.episodes
    );
    let driver = lp.driver();
    let mut rows = Vec::new();
    let mut sphere_run = None;
    for kind in [ObjectKind::Sphere, ObjectKind::Cube, ObjectKind::Cylinder] {
        let case = EvalCase {
            env: &lp.config.env,
            hand: "normal",
            reference: &reference,
            sizes: &[],
            kind,
            lambda: args.lambda,
            jitter: 0.005,
            episodes: args.episodes,
            seed: 0,
        };
        let (summary, mut runs) = evaluate(&case, &driver, &lp.path.display().to_string(), true)?;
        if kind == ObjectKind::Sphere {
            sphere_run = runs.drain(..).next();
        }
        rows.push(summary);
    }
    crate::fsutil::write_atomic(
        &p("eval.json"),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    println!();
    println!(
        "{:<9} {:>14} {:>14} {:>10} {:>6} {:>8}",
        "object", "Sim %", "eta %", "grasp", "hold", "pen mm"
    );
    for r in &rows {
        println!(
            "{:<9} {:>6.2} ± {:<5.2} {:>14} {:>9.0}% {:>5.0}% {:>8.2}",
            r.object,
            100.0 * r.sim,
            100.0 * r.sim_std,
            r.eta_pm("", "–"),
            100.0 * r.grasp_rate,
            100.0 * r.hold_success,
            r.max_penetration_mm
        );
    }
    println!();

    // 4. render
    let run = sphere_run.context("the sphere evaluation ran no episode")?;
    println!("3/4 rendering the first sphere episode");
    let mut renderer = Renderer::new()?;
    let opts = RenderOptions::default();
    let png = render_png(
        &mut renderer,
        run.frames.last().context("an episode has frames")?,
        &opts,
        &p("grasp.png"),
    )?;
    let gif_opts = RenderOptions {
        width: 480,
        height: 360,
        view: View::ThreeQuarter,
        show_hulls: false,
        reference_overlay: true,
    };
    let gif = render_gif(&mut renderer, &run.frames, 2, &gif_opts, &p("grasp.gif"))?;
    println!(
        "    {} ({:.0} ms), {} ({} frames, {:.0} ms a frame) on {}",
        png.path.display(),
        1000.0 * png.stats.seconds_per_frame(),
        gif.path.display(),
        gif.stats.frames,
        1000.0 * gif.stats.seconds_per_frame(),
        renderer.adapter()
    );
    let episodes: Vec<_> = std::iter::once(&run).map(crate::record::episode).collect();
    crate::record::write_mcap(&p("grasp.mcap"), &episodes)?;

    println!(
        "4/4 done in {:.0} s; in {}:",
        start.elapsed().as_secs_f64(),
        out.display()
    );
    for (f, what) in [
        ("reference.json", "the reconstructed reference motion"),
        ("reference.png", "its joint angles per stage (Fig. 7)"),
        ("reference.bvh", "the reference as BVH (Blender)"),
        ("report.json", "the reconstruction report"),
        ("eval.json", "the evaluation above, per episode"),
        ("grasp.png", "the grasp at the end of the sphere episode"),
        ("grasp.gif", "the whole sphere episode"),
        ("grasp.mcap", "the sphere episode for Foxglove"),
    ] {
        println!("    {:<16} {what}", f);
    }
    Ok(())
}
