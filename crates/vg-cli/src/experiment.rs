//! `vgrasp experiment paper`: the paper's experiments (§6.2, Fig. 9, Tables 2-4, Fig. 13) on
//! the bundled reference, written up as a markdown report with the paper's figures beside ours.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use vg_env::ObjectKind;

use crate::episode::{Driver, LoadedPolicy, load_policy};
use crate::learn::{EvalCase, EvalSummary, TrainArgs, asset, evaluate, plot_curves, train};
use crate::plot::{Curve, PALETTE, Panel, plot_panels};

/// Arguments of `vgrasp experiment paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Output folder: runs, figures, results.json and results.md.
    #[arg(long, default_value = "runs/paper")]
    pub out: PathBuf,
    /// Where the training runs go (default: OUT/runs).
    #[arg(long)]
    pub runs: Option<PathBuf>,
    /// Settings file for the training runs (default: the bundled training settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Environment steps per training run (default: the settings file's).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Evaluate this policy as `ours` instead of training one (the ablation's other modes are
    /// still trained unless --no-ablation).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Skip the ablation (the four reward modes, Fig. 9 and Table 2).
    #[arg(long)]
    pub no_ablation: bool,
    /// Episodes per evaluation (the paper averages 10).
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Object placement noise per evaluation episode, m.
    #[arg(long, default_value_t = 0.005)]
    pub jitter: f64,
    /// Reference motion (default: the bundled one).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Root seed of the training runs.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evaluate the runs already in the runs folder (those with a policy.json) instead of
    /// training them again; their training time is read from their metrics.csv.
    #[arg(long)]
    pub reuse: bool,
}

/// A finished run's training time, s: its last `charts/global_step` over `charts/SPS` (the
/// average rate since the start) in metrics.csv.
fn recorded_train_seconds(run: &std::path::Path) -> Result<f64> {
    let path = run.join("metrics.csv");
    let (header, rows) = crate::learn::read_metrics(&path)?;
    let last = rows
        .last()
        .with_context(|| format!("{}: no rows", path.display()))?;
    let col = |name: &str| -> Result<f64> {
        let i = header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no {name} column", path.display()))?;
        anyhow::ensure!(
            last[i].is_finite(),
            "{}: {name} in the last row is not a number",
            path.display()
        );
        Ok(last[i])
    };
    Ok(col("charts/global_step")? / col("charts/SPS")?)
}

/// Where an evaluation row comes from and what the paper reported for it.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Row {
    pub(crate) case: String,
    pub(crate) paper_sim: Option<f64>,
    pub(crate) paper_eta: Option<f64>,
    pub(crate) target_sim: Option<f64>,
    pub(crate) target_eta: Option<f64>,
    pub(crate) ours: EvalSummary,
    /// The same policy with no placement noise (the paper's setting), one episode: every
    /// episode would be the same. `None` when not evaluated (the evaluation has no noise
    /// anyway, or the caller did not ask for it).
    pub(crate) no_noise: Option<EvalSummary>,
    pub(crate) baseline: Option<EvalSummary>,
}

#[derive(Debug, Serialize)]
struct Report {
    command: String,
    reference: String,
    policy: String,
    steps_per_run: Option<u64>,
    /// The evaluation episodes' object placement noise, m.
    jitter: f64,
    /// The `ours` policy observes the object's offset (`observe-object`).
    observes_object: bool,
    train_seconds: Vec<(String, f64)>,
    ablation: Vec<Row>,
    shape: Vec<Row>,
    size: Vec<Row>,
    sweep: Vec<Row>,
    retargeting: Vec<Row>,
}

const MODES: [&str; 4] = ["ours", "deepmimic", "imitation", "adaptation"];

/// Runs `vgrasp experiment paper`.
pub fn paper(args: &PaperArgs, progress: bool) -> Result<()> {
    let start = Instant::now();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the folder", args.out.display()))?;
    let (ref_path, reference) = crate::learn::reference_or_default(args.reference.as_deref())?;
    let config = args
        .config
        .clone()
        .unwrap_or_else(|| asset(crate::learn::DEFAULT_CONFIG));
    let runs_dir = args.runs.clone().unwrap_or_else(|| args.out.join("runs"));
    let mut train_seconds = Vec::new();
    let mut train_mode = |mode: &str| -> Result<PathBuf> {
        let out = runs_dir.join(mode);
        if args.reuse && out.join("policy.json").is_file() {
            log::info!("reusing {}", out.display());
            train_seconds.push((mode.to_string(), recorded_train_seconds(&out)?));
            return Ok(out);
        }
        let t = Instant::now();
        log::info!("training {mode} into {}", out.display());
        train(
            &TrainArgs {
                reference: args.reference.clone(),
                object: None,
                lambda_range: None,
                hand: None,
                mode: Some(mode.to_string()),
                agents: None,
                steps: args.steps,
                seed: Some(args.seed),
                config: Some(config.clone()),
                out: out.clone(),
                resume: false,
                record: None,
            },
            progress,
        )?;
        train_seconds.push((mode.to_string(), t.elapsed().as_secs_f64()));
        Ok(out)
    };
    let modes: Vec<&str> = if args.no_ablation {
        vec![]
    } else {
        MODES.to_vec()
    };
    let mut runs: Vec<(String, PathBuf)> = Vec::new();
    for m in &modes {
        if *m == "ours" && args.policy.is_some() {
            continue;
        }
        runs.push((m.to_string(), train_mode(m)?));
    }
    if args.policy.is_none() && args.no_ablation {
        runs.push(("ours".into(), train_mode("ours")?));
    }
    let ours: LoadedPolicy = match &args.policy {
        Some(p) => load_policy(None, Some(p))?,
        None => {
            let dir = &runs.iter().find(|(m, _)| m == "ours").expect("trained").1;
            load_policy(Some(dir), None)?
        }
    };
    let ours_label = ours.path.display().to_string();

    let eval_jittered =
        |lp: &LoadedPolicy, label: &str, kind, lambda, hand: &str, jitter, episodes| {
            let case = EvalCase {
                env: &lp.config.env,
                hand,
                reference: &reference,
                kind,
                lambda,
                jitter,
                episodes,
                seed: 1000,
            };
            evaluate(&case, &lp.driver(), label, false).map(|(s, _)| s)
        };
    // the noisy evaluation, and the paper's setting (the object exactly where the reference
    // grasp closes) when they differ
    let eval_with = |lp: &LoadedPolicy, label: &str, kind, lambda, hand: &str| {
        let noisy = eval_jittered(lp, label, kind, lambda, hand, args.jitter, args.episodes)?;
        let exact = if args.jitter > 0.0 {
            Some(eval_jittered(lp, label, kind, lambda, hand, 0.0, 1)?)
        } else {
            None
        };
        Ok::<_, anyhow::Error>((noisy, exact))
    };
    let baseline = |kind, lambda, hand: &str| {
        let mut env = ours.config.env.clone();
        env.action_mode = vg_env::ActionMode::Residual;
        let case = EvalCase {
            env: &env,
            hand,
            reference: &reference,
            kind,
            lambda,
            jitter: args.jitter,
            episodes: args.episodes,
            seed: 1000,
        };
        evaluate(&case, &Driver::Zero, "reference feedforward", false).map(|(s, _)| s)
    };
    let row = |case: &str,
               paper: Option<(f64, f64)>,
               target: Option<(f64, f64)>,
               (ours, no_noise): (EvalSummary, Option<EvalSummary>),
               base: Option<EvalSummary>| Row {
        case: case.to_string(),
        paper_sim: paper.map(|p| p.0),
        paper_eta: paper.map(|p| p.1),
        target_sim: target.map(|t| t.0),
        target_eta: target.map(|t| t.1),
        ours,
        no_noise,
        baseline: base,
    };
    let sphere = ObjectKind::Sphere;

    // Table 2: the ablation
    let mut ablation = Vec::new();
    let paper2 = [
        ("ours", Some((0.8597, 0.0152))),
        ("deepmimic", None),
        ("imitation", Some((0.8801, 0.0853))),
        ("adaptation", Some((0.7418, 0.0129))),
    ];
    for (mode, paper) in paper2 {
        let Some((_, dir)) = runs.iter().find(|(m, _)| m == mode) else {
            continue;
        };
        let lp = load_policy(Some(dir), None)?;
        let s = eval_with(&lp, &lp.path.display().to_string(), sphere, 0.75, "normal")?;
        let target = (mode == "ours").then_some((0.86, 0.015));
        ablation.push(row(mode, paper, target, s, None));
    }
    if !runs.is_empty() {
        plot_curves(
            &runs,
            "learning curves of the four reward modes (Fig. 9)",
            &args.out.join("fig9_curves.png"),
        )?;
    }

    // Table 3: shapes
    let mut shape = Vec::new();
    for (kind, paper, target) in [
        (ObjectKind::Cube, (0.8389, 0.0174), (0.84, 0.0174)),
        (ObjectKind::Cylinder, (0.8291, 0.0172), (0.83, 0.0172)),
        (ObjectKind::Sphere, (0.8624, 0.0152), (0.86, 0.015)),
    ] {
        let s = eval_with(&ours, &ours_label, kind, 0.75, "normal")?;
        let b = baseline(kind, 0.75, "normal")?;
        shape.push(row(kind.name(), Some(paper), Some(target), s, Some(b)));
    }

    // Table 4: sizes, and a sweep
    let mut size = Vec::new();
    for (lambda, paper, target) in [
        (0.3, (0.7610, 0.0732), (0.76, 0.073)),
        (1.2, (0.6924, 0.0685), (0.69, 0.0685)),
        (0.75, (0.8721, 0.0153), (0.87, 0.0153)),
    ] {
        let s = eval_with(&ours, &ours_label, sphere, lambda, "normal")?;
        let b = baseline(sphere, lambda, "normal")?;
        size.push(row(
            &format!("λ = {lambda}"),
            Some(paper),
            Some(target),
            s,
            Some(b),
        ));
    }
    let mut sweep = Vec::new();
    for k in 2..=14 {
        let lambda = f64::from(k) / 10.0;
        let s = eval_with(&ours, &ours_label, sphere, lambda, "normal")?;
        let b = baseline(sphere, lambda, "normal")?;
        sweep.push(row(&format!("{lambda:.1}"), None, None, s, Some(b)));
    }

    // Fig. 13: retargeting, the sphere policy unchanged
    let mut retargeting = Vec::new();
    for hand in ["normal", "long", "short", "irregular"] {
        let s = eval_with(&ours, &ours_label, sphere, 0.75, hand)?;
        let b = baseline(sphere, 0.75, hand)?;
        retargeting.push(row(hand, None, None, s, Some(b)));
    }

    draw_sweep(&sweep, &args.out.join("size_sweep.png"))?;
    draw_morphology(&retargeting, &args.out.join("retargeting.png"))?;

    let report = Report {
        command: std::iter::once("vgrasp".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        reference: relative(&ref_path),
        policy: ours_label,
        steps_per_run: args.steps,
        jitter: args.jitter,
        observes_object: ours.config.env.observe_object,
        train_seconds,
        ablation,
        shape,
        size,
        sweep,
        retargeting,
    };
    crate::fsutil::write_atomic(
        &args.out.join("results.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let md = markdown(&report, start.elapsed().as_secs_f64());
    crate::fsutil::write_atomic(&args.out.join("results.md"), md.as_bytes())?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "wrote {}/results.md, results.json and the figures in {:.0} s",
            args.out.display(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// `p` relative to the current folder when it lies inside it (reports stay machine-neutral).
fn relative(p: &Path) -> String {
    let cwd = std::env::current_dir().ok();
    let p = cwd
        .as_deref()
        .and_then(|c| p.strip_prefix(c).ok())
        .unwrap_or(p);
    p.display().to_string()
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.2}%", 100.0 * v)
    } else {
        "n/a".into()
    }
}

fn opt_pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), pct)
}

fn met(r: &Row, e: &EvalSummary) -> &'static str {
    match (r.target_sim, r.target_eta) {
        (Some(s), Some(t)) => {
            let sim_ok = e.sim >= s;
            let eta_ok = e.eta <= t;
            match (sim_ok, eta_ok) {
                (true, true) => "both",
                (true, false) => "Sim only",
                (false, true) => "η only",
                (false, false) => "no",
            }
        }
        _ => "",
    }
}

fn table(out: &mut String, rows: &[Row], with_paper: bool) {
    if with_paper {
        out.push_str("| case | Sim (ours) | η (ours) | Sim (paper) | η (paper) | target met | Sim / η, no placement noise | target met, no noise | all tips touch | hold | Sim / η without learning |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    } else {
        out.push_str("| case | Sim (ours) | η (ours) | Sim / η, no placement noise | all tips touch | hold | penetration (mm) | Sim / η without learning |\n|---|---|---|---|---|---|---|---|\n");
    }
    for r in rows {
        let s = &r.ours;
        let base = r.baseline.as_ref().map_or_else(
            || "–".into(),
            |b| format!("{} / {}", pct(b.sim), pct(b.eta)),
        );
        let exact = r.no_noise.as_ref().map_or_else(
            || "–".into(),
            |e| format!("{} / {}", pct(e.sim), pct(e.eta)),
        );
        let exact_met = r.no_noise.as_ref().map_or("", |e| met(r, e));
        let sim = format!("{} ± {:.1}", pct(s.sim), 100.0 * s.sim_std);
        let eta = format!("{} ± {:.1}", pct(s.eta), 100.0 * s.eta_std);
        if with_paper {
            let _ = writeln!(
                out,
                "| {} | {sim} | {eta} | {} | {} | {} | {exact} | {exact_met} | {:.0}% | {:.0}% | {base} |",
                r.case,
                opt_pct(r.paper_sim),
                opt_pct(r.paper_eta),
                met(r, s),
                100.0 * s.all_tips_rate,
                100.0 * s.hold_success,
            );
        } else {
            let _ = writeln!(
                out,
                "| {} | {sim} | {eta} | {exact} | {:.0}% | {:.0}% | {:.2} | {base} |",
                r.case,
                100.0 * s.all_tips_rate,
                100.0 * s.hold_success,
                s.max_penetration_mm,
            );
        }
    }
    out.push('\n');
}

fn markdown(r: &Report, seconds: f64) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "# vgrasp: the paper's experiments\n");
    let _ = writeln!(
        o,
        "Made by `{}` in {:.0} s. Reference motion `{}`; the policy called ours is `{}`{}.\n",
        r.command,
        seconds,
        r.reference,
        r.policy,
        r.steps_per_run.map_or(String::new(), |s| format!(
            " ({s} env steps a training run)"
        ))
    );
    let _ = write!(
        o,
        "Sim is Eq. 18 (LCSS of joint angles, `d_min` = 0.5 rad); η is Eq. 19, the fingertip centroid's distance to the object's centre of mass at the first step all five tips touch, divided by λ × the 8 cm base size (at the last step when they never all touch; the *all tips touch* column says how often they did). *Hold* is the share of episodes whose object stayed within 2 cm for 1 s under gravity once its support was removed. Each row averages the evaluation episodes (± is the standard deviation), with the object placed up to {:.1} mm off its nominal position along each axis at random ({}). The *no placement noise* columns are the paper's setting: the object exactly where the reference grasp closes, one episode (they would all be the same); *target met* judges both. *Without learning* plays the reference through the physics with its feedforward alone (zero residual actions): what the policy adds is the difference.\n\n",
        1e3 * r.jitter,
        if r.observes_object {
            "the policy observes the offset: `observe-object`"
        } else {
            "the policy does not observe the offset"
        }
    );
    if !r.ablation.is_empty() {
        o.push_str("## Ablation (Table 2, Fig. 9): sphere, λ = 0.75\n\n");
        table(&mut o, &r.ablation, true);
        o.push_str("![learning curves](fig9_curves.png)\n\n");
        for (m, s) in &r.train_seconds {
            let _ = writeln!(o, "- training `{m}`: {s:.0} s");
        }
        o.push('\n');
    }
    o.push_str("## Shape adaptation (Table 3): the sphere policy on each object, λ = 0.75\n\n");
    table(&mut o, &r.shape, true);
    o.push_str("## Size adaptation (Table 4): spheres\n\n");
    table(&mut o, &r.size, true);
    o.push_str("The paper has three sizes; the sweep from λ = 0.2 to 1.4 (training range 0.5-1):\n\n![size sweep](size_sweep.png)\n\n");
    table(&mut o, &r.sweep, false);
    o.push_str("## Retargeting (Fig. 13): the sphere policy on other hands, λ = 0.75\n\n");
    o.push_str("`long` scales every finger by 1.3, `short` by 0.7, `irregular` alternates thumb 1.3, index 0.7, middle 1.3, ring 0.7, little 1.3.\n\n");
    table(&mut o, &r.retargeting, false);
    o.push_str("![retargeting](retargeting.png)\n");
    o
}

pub(crate) fn draw_sweep(rows: &[Row], out: &Path) -> Result<()> {
    let x = |r: &Row| r.ours.lambda;
    let series = |f: &dyn Fn(&EvalSummary) -> f64| -> Vec<Curve> {
        vec![
            Curve {
                label: "policy".into(),
                color: PALETTE[0],
                points: rows.iter().map(|r| (x(r), 100.0 * f(&r.ours))).collect(),
            },
            Curve {
                label: "reference feedforward".into(),
                color: PALETTE[1],
                points: rows
                    .iter()
                    .filter_map(|r| r.baseline.as_ref().map(|b| (x(r), 100.0 * f(b))))
                    .collect(),
            },
        ]
    };
    let panel = |title: &str, f: &dyn Fn(&EvalSummary) -> f64| Panel {
        title: title.into(),
        x_label: "λ".into(),
        y_label: format!("{title} (%)"),
        curves: series(f),
        markers: true,
    };
    let panels = [
        panel("Sim", &|s| s.sim),
        panel("eta", &|s| s.eta),
        panel("hold success", &|s| s.hold_success),
    ];
    let staged = crate::fsutil::Staged::new(out)?;
    plot_panels(staged.path(), "sphere size sweep", &panels)?;
    staged.commit()?;
    Ok(())
}

pub(crate) fn draw_morphology(rows: &[Row], out: &Path) -> Result<()> {
    let panel = |title: &str, f: &dyn Fn(&EvalSummary) -> f64| Panel {
        title: format!("{title} by hand (0 normal, 1 long, 2 short, 3 irregular)"),
        x_label: "hand".into(),
        y_label: format!("{title} (%)"),
        curves: vec![
            Curve {
                label: "policy".into(),
                color: PALETTE[0],
                points: rows
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (i as f64, 100.0 * f(&r.ours)))
                    .collect(),
            },
            Curve {
                label: "reference feedforward".into(),
                color: PALETTE[1],
                points: rows
                    .iter()
                    .enumerate()
                    .filter_map(|(i, r)| r.baseline.as_ref().map(|b| (i as f64, 100.0 * f(b))))
                    .collect(),
            },
        ],
        markers: true,
    };
    let panels = [panel("Sim", &|s| s.sim), panel("eta", &|s| s.eta)];
    let staged = crate::fsutil::Staged::new(out)?;
    plot_panels(staged.path(), "retargeting: sphere, λ = 0.75", &panels)?;
    staged.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::recorded_train_seconds;

    #[test]
    fn train_seconds_come_from_the_last_metrics_row() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("metrics.csv");
        std::fs::write(
            &csv,
            "charts/global_step,charts/SPS\n5760,2000\n11520,3000\n",
        )
        .unwrap();
        let s = recorded_train_seconds(dir.path()).unwrap();
        assert!((s - 3.84).abs() < 1e-9, "{s}");
        std::fs::write(&csv, "charts/global_step\n5760\n").unwrap();
        let e = recorded_train_seconds(dir.path()).unwrap_err().to_string();
        assert!(e.contains("charts/SPS") && e.contains("metrics.csv"), "{e}");
    }
}
