//! `vgrasp adapt`: a reference motion bound to the physics hand, its closure reshaped to cage
//! the training distribution's sphere (`vg_train::adapt`).

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Args;
use vg_env::ObjectKind;
use vg_filter::reference::ReferenceFile;
use vg_train::adapt::{AdaptConfig, AdaptReport, CageObject, CageWeights, adapt_motion};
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
    /// The shape to cage: sphere, or a cube or cylinder of the settings' `[env.object]`
    /// (its edge or diameter the size factor times the base size).
    #[arg(long, default_value = "sphere", value_parser = parse_shape)]
    pub object: ObjectKind,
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
    /// The shapes each of --sizes is adapted to, as `sphere,cube,cylinder` (default: --object):
    /// an episode plays the variants of its object's shape (a shape with none, the sphere's).
    /// Shapes of the training distribution only (`[env.object] kinds`), never an evaluation
    /// case's.
    #[arg(long, value_delimiter = ',', value_parser = parse_shape)]
    pub shapes: Vec<ObjectKind>,
    /// Leave out a variant whose cage misses by more than this, mm (a tip this far from the
    /// surface, or a phalanx this deep inside): the hand cannot cage that object, and an
    /// episode of its shape and size plays the nearest variant kept instead. Default: keep all.
    #[arg(long, value_name = "MM")]
    pub drop_over: Option<f64>,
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

fn parse_shape(s: &str) -> Result<ObjectKind, String> {
    match s.parse::<ObjectKind>() {
        Ok(ObjectKind::Mesh) | Err(_) => Err(format!(
            "{s:?} is not a primitive shape (expected sphere, cube or cylinder)"
        )),
        Ok(k) => Ok(k),
    }
}

fn gaps(g: &[f64; 5]) -> String {
    g.iter()
        .map(|x| format!("{x:+.1}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A size variant `vgrasp adapt --sizes` made: its size factor, shape and size, and the
/// adaptation's report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VariantReport {
    /// Size factor λ.
    pub lambda: f64,
    /// The shape (`--shapes`).
    pub object: ObjectKind,
    /// The object's size, m (a sphere's or cylinder's diameter, a cube's edge).
    pub size_m: f64,
    /// How far its cage misses, mm: the largest of its tips' distances from the surface and its
    /// deepest phalanx's depth inside.
    pub miss_mm: f64,
    /// Whether it was left out of the file for missing by more than `--drop-over`.
    pub dropped: bool,
    /// What adapting to it did.
    pub report: AdaptReport,
}

/// Adapts the reference at `input` to the object of `cfg` on `hand` (a name or spec file) and
/// writes it to `output`, its provenance saying from what (`lambda` is recorded there). Each of
/// `variants` (size factor, settings: its object's shape and half size) is adapted to its own
/// object and stored as a size variant of the file, unless `drop_over_mm` is given and its cage
/// misses by more ([`VariantReport::miss_mm`]): such a variant is reported with `dropped` set and
/// not stored, so that an episode of its shape and size plays the nearest variant kept.
pub fn adapt_file(
    input: &Path,
    output: &Path,
    hand: &str,
    lambda: f64,
    cfg: &AdaptConfig,
    variants: &[(f64, AdaptConfig)],
    drop_over_mm: Option<f64>,
) -> Result<(AdaptReport, Vec<VariantReport>)> {
    let spec = vg_train::hand_spec(hand)?;
    let reference = Reference::read(input)?;
    if !reference.sizes.is_empty() {
        bail!(
            "{}: already has size variants; adapt the reference they were made from",
            input.display()
        );
    }
    let (motion, report) = adapt_motion(&reference.motion, &spec, cfg)?;
    let mut made = Vec::new();
    for (l, v) in variants {
        let (m, r) = adapt_motion(&reference.motion, &spec, v)?;
        let miss_mm = r
            .after
            .tip_gaps_mm
            .iter()
            .map(|g| g.abs())
            .fold(r.after.deepest_link_mm, f64::max);
        made.push((
            m,
            VariantReport {
                lambda: *l,
                object: v.object.kind,
                size_m: 2.0 * v.radius,
                miss_mm,
                dropped: drop_over_mm.is_some_and(|d| miss_mm > d),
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
    for (m, r) in made.iter().filter(|(_, r)| !r.dropped) {
        let object = (r.object != ObjectKind::Sphere).then_some(r.object.name());
        file = file.with_size(r.size_m, object, m);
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
        object: CageObject::new(&run.env.object, args.object),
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
    let shapes = if args.shapes.is_empty() {
        vec![args.object]
    } else {
        args.shapes.clone()
    };
    if let Some(k) = shapes
        .iter()
        .enumerate()
        .find_map(|(i, k)| shapes[..i].contains(k).then_some(k))
    {
        bail!("--shapes: {} is given twice", k.name());
    }
    let mut variants = Vec::new();
    for (i, &l) in args.sizes.iter().enumerate() {
        if !(l.is_finite() && l > 0.0) {
            bail!("--sizes: each size factor must be positive, got {l}");
        }
        if args.sizes[..i].contains(&l) {
            bail!("--sizes: {l} is given twice");
        }
    }
    for &kind in &shapes {
        for &l in &args.sizes {
            let v = AdaptConfig {
                radius: sphere_radius(&run, l),
                object: CageObject::new(&run.env.object, kind),
                ..cfg
            };
            variants.push((l, v));
        }
    }
    if let Some(d) = args.drop_over
        && !(d.is_finite() && d >= 0.0)
    {
        bail!("--drop-over must be zero or positive, got {d}");
    }
    let (report, sized) = adapt_file(
        &args.input,
        &args.output,
        &hand,
        lambda,
        &cfg,
        &variants,
        args.drop_over,
    )?;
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
            if v.dropped {
                println!("size variant, left out (misses by {:.1} mm):", v.miss_mm);
            } else {
                println!("size variant:");
            }
            print_report(&v.report, v.lambda, &hand);
        }
        eprintln!("wrote {}", args.output.display());
    }
    Ok(())
}

#[allow(clippy::print_stdout)]
fn print_report(r: &AdaptReport, lambda: f64, hand: &str) {
    println!(
        "{} λ {lambda} ({:.1} mm half size), {hand} hand; grasp frame {} (after: {})",
        r.config.object.kind.name(),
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
