//! `vgrasp adapt`: a reference motion bound to the physics hand, its closure reshaped to cage
//! the training distribution's sphere (`vg_train::adapt`).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;
use vg_filter::reference::ReferenceFile;
use vg_train::adapt::{AdaptConfig, AdaptReport, CageWeights, adapt_to_sphere};
use vg_train::{Reference, RunConfig};

use crate::fsutil::write_atomic;

/// Arguments of `vgrasp adapt`.
#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// The reference motion (`vgrasp reconstruct`'s output).
    pub input: PathBuf,
    /// The adapted reference motion (JSON).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The run settings the reference will train with: the sphere is the middle of their
    /// `[env.object] lambda-range` at their `base-size`, the hand theirs (default: the bundled
    /// settings, λ 0.75 of 8 cm on the normal hand).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The sphere's size factor instead (of the base size; a training size, never an evaluation
    /// case's).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// The hand instead: normal, long, short, irregular, or a spec TOML.
    #[arg(long)]
    pub hand: Option<String>,
    /// How far each fingertip aims into the sphere's surface, mm.
    #[arg(long, default_value_t = CageWeights::default().squeeze_mm)]
    pub squeeze: f64,
    /// Weight of the fingertips' centroid's distance from the sphere's centre, per mm².
    #[arg(long, default_value_t = CageWeights::default().centroid)]
    pub w_centroid: f64,
    /// Weight of each angle's change from the recorded grasp pose, per degree².
    #[arg(long, default_value_t = CageWeights::default().keep)]
    pub w_keep: f64,
    /// Keep the approach clear of the largest training sphere (the top of the λ range): a frame
    /// whose hand reaches into it is drawn back along its closure.
    #[arg(long)]
    pub clear: bool,
    /// Keep the approach clear of the sphere of this size factor instead (implies --clear).
    #[arg(long)]
    pub clear_lambda: Option<f64>,
    /// Frames the last approach takes at least, from clear of that sphere to the grasp pose.
    #[arg(long, default_value_t = AdaptConfig::default().arrival_frames)]
    pub arrival_frames: usize,
    /// Hold the last frame this much longer, s: a window that ends as the object lifts ends as
    /// the fingers close, and the episode needs the time to reach the pose (the bundled
    /// reference holds its grasp for 1 s).
    #[arg(long, default_value_t = AdaptConfig::default().hold_seconds)]
    pub hold: f64,
    /// Also adapt to the spheres of these size factors (of the base size: training sizes,
    /// never evaluation cases'), as `0.5,0.75,1.0`, and store each as a size variant: an
    /// episode then plays the variants blended for its object's size (not the paper's, which
    /// plays one reference at every size). Each variant is adapted as the main one is, with the
    /// same settings.
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<f64>,
    /// CMA-ES seed.
    #[arg(long, default_value_t = AdaptConfig::default().seed)]
    pub seed: u64,
    /// CMA-ES evaluations at most.
    #[arg(long, default_value_t = AdaptConfig::default().max_evals)]
    pub budget: u64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn gaps(g: &[f64; 5]) -> String {
    g.iter()
        .map(|x| format!("{x:+.1}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A size variant `vgrasp adapt --sizes` made: its size factor, the sphere's diameter and the
/// adaptation's report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VariantReport {
    /// Size factor λ.
    pub lambda: f64,
    /// The sphere's diameter, m (the variant's size).
    pub size_m: f64,
    /// What adapting to it did.
    pub report: AdaptReport,
}

/// Adapts the reference at `input` to the sphere of `cfg` on `hand` (a name or spec file) and
/// writes it to `output`, its provenance saying from what (`lambda` is recorded there). Each of
/// `variants` (size factor, sphere radius in m) is adapted the same way to its own sphere and
/// stored as a size variant of the file.
pub fn adapt_file(
    input: &Path,
    output: &Path,
    hand: &str,
    lambda: f64,
    cfg: &AdaptConfig,
    variants: &[(f64, f64)],
) -> Result<(AdaptReport, Vec<VariantReport>)> {
    let spec = vg_train::hand_spec(hand)?;
    let reference = Reference::read(input)?;
    if !reference.sizes.is_empty() {
        bail!(
            "{}: already has size variants; adapt the reference they were made from",
            input.display()
        );
    }
    let (motion, report) = adapt_to_sphere(&reference.motion, &spec, cfg)?;
    let mut made = Vec::new();
    for &(l, radius) in variants {
        let (m, r) = adapt_to_sphere(&reference.motion, &spec, &AdaptConfig { radius, ..*cfg })?;
        made.push((
            m,
            VariantReport {
                lambda: l,
                size_m: 2.0 * radius,
                report: r,
            },
        ));
    }
    let mut provenance = reference.provenance.clone();
    if !provenance.is_object() {
        provenance = serde_json::json!({});
    }
    let reports: Vec<&VariantReport> = made.iter().map(|(_, r)| r).collect();
    provenance["adapted"] = serde_json::json!({
        "from": reference.path.display().to_string(),
        "from_sha256": reference.sha256,
        "hand": hand,
        "lambda": lambda,
        "report": report,
        "sizes": reports,
    });
    let mut file = ReferenceFile::new(&motion, "adapted", provenance);
    for (m, r) in &made {
        file = file.with_size(r.size_m, m);
    }
    write_atomic(output, file.to_json().as_bytes())?;
    Ok((report, made.into_iter().map(|(_, r)| r).collect()))
}

/// The size factor `vgrasp adapt` and `vgrasp learn` adapt to for the run settings `run`: the
/// middle of their λ range.
pub fn training_lambda(run: &RunConfig) -> f64 {
    let [lo, hi] = run.env.object.lambda_range;
    0.5 * (lo + hi)
}

/// The radius of the sphere of size factor `lambda` in the run settings `run` (λ times their base
/// size, a diameter), m.
pub fn sphere_radius(run: &RunConfig, lambda: f64) -> f64 {
    0.5 * lambda * run.env.object.base_size
}

/// Runs `vgrasp adapt`.
pub fn run(args: &AdaptArgs) -> Result<()> {
    let run = match &args.config {
        Some(p) => RunConfig::read(p)?,
        None => RunConfig::default(),
    };
    let lambda = args.lambda.unwrap_or(training_lambda(&run));
    if !(lambda.is_finite() && lambda > 0.0) {
        bail!("--lambda must be positive, got {lambda}");
    }
    if let Some(l) = args.clear_lambda
        && !(l.is_finite() && l > 0.0)
    {
        bail!("--clear-lambda must be positive, got {l}");
    }
    for (name, w) in [
        ("--squeeze", args.squeeze),
        ("--w-centroid", args.w_centroid),
        ("--w-keep", args.w_keep),
    ] {
        if !(w.is_finite() && w >= 0.0) {
            bail!("{name} must be zero or positive, got {w}");
        }
    }
    let hand = args.hand.clone().unwrap_or_else(|| run.hand.clone());
    let cfg = AdaptConfig {
        radius: sphere_radius(&run, lambda),
        weights: CageWeights {
            squeeze_mm: args.squeeze,
            centroid: args.w_centroid,
            keep: args.w_keep,
        },
        seed: args.seed,
        max_evals: args.budget,
        // --clear: the top of the training range
        clear_radius: args
            .clear_lambda
            .or(args.clear.then_some(run.env.object.lambda_range[1]))
            .map(|l| sphere_radius(&run, l)),
        arrival_frames: args.arrival_frames,
        hold_seconds: args.hold,
    };
    let mut variants = Vec::new();
    for &l in &args.sizes {
        if !(l.is_finite() && l > 0.0) {
            bail!("--sizes: each size factor must be positive, got {l}");
        }
        if variants.iter().any(|&(v, _)| v == l) {
            bail!("--sizes: {l} is given twice");
        }
        variants.push((l, sphere_radius(&run, l)));
    }
    let (report, sized) = adapt_file(&args.input, &args.output, &hand, lambda, &cfg, &variants)?;
    #[allow(clippy::print_stdout, clippy::print_stderr)]
    if args.json {
        let v = if sized.is_empty() {
            serde_json::to_value(&report)?
        } else {
            serde_json::json!({ "report": report, "sizes": sized })
        };
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_report(&report, lambda, &hand);
        for v in &sized {
            println!("size variant:");
            print_report(&v.report, v.lambda, &hand);
        }
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

#[allow(clippy::print_stdout)]
fn print_report(r: &AdaptReport, lambda: f64, hand: &str) {
    println!(
        "sphere λ {lambda} ({:.1} mm radius), {hand} hand; grasp frame {} (after: {})",
        1e3 * r.config.radius,
        r.grasp_frame[0],
        r.grasp_frame[1]
    );
    // the sphere where the environment places it: at the grasp frame's fingertip centroid
    for (name, f) in [("recorded", &r.before), ("adapted", &r.after)] {
        println!(
            "  {name:>8}: tip gaps (mm, thumb first) {}; deepest phalanx {:+.1} mm",
            gaps(&f.tip_gaps_mm),
            f.deepest_link_mm
        );
    }
    println!(
        "  change at the grasp frame: mean {:.1}°, largest {:.1}° ({} CMA-ES evaluations)",
        r.mean_change_deg, r.max_change_deg, r.cage.evals
    );
}
