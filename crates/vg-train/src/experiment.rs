//! The paper's experiments (§6.2, Fig. 9, Tables 2-4, Fig. 13) as a library function:
//! [`paper`] trains the ablation's runs (or reuses them), evaluates every table row against the
//! no-learning baseline on the same episodes, and writes `results.json`, `results.md` and the
//! figures. `vgrasp experiment paper` is this with a progress bar per run.
//!
//! ```no_run,standalone_crate
//! # fn main() -> anyhow::Result<()> {
//! use vg_train::StopToken;
//! use vg_train::experiment::{PaperSettings, paper};
//!
//! let settings = PaperSettings {
//!     steps: Some(64 * 90 * 4),
//!     no_ablation: true,
//!     ..PaperSettings::new("runs/paper")
//! };
//! let report = paper(&settings, &mut |_, _| Box::new(()), &StopToken::new())?;
//! println!("sphere: {:?}", report.shape[2].ours.eta);
//! # Ok(())
//! # }
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use vg_env::ObjectKind;
use vg_viz::plot::{Curve, PALETTE, Panel, plot_panels};

use crate::runs::RunFolder;
use crate::{
    Driver, EvalCase, EvalSummary, LoadedPolicy, MeshOptions, MetricsSink, Reference, RunConfig,
    StopToken, evaluate, load_policy,
};

/// What `experiment paper` runs: a plain settings value (`vgrasp experiment paper`'s options).
#[derive(Debug, Clone)]
pub struct PaperSettings {
    /// Output folder: runs, figures, results.json and results.md.
    pub out: PathBuf,
    /// Where the training runs go (`None`: OUT/runs).
    pub runs: Option<PathBuf>,
    /// Settings file of the training runs (`None`: the bundled training settings).
    pub config: Option<PathBuf>,
    /// Environment steps per training run (`None`: the settings file's).
    pub steps: Option<u64>,
    /// Evaluate this policy as `ours` instead of training one (the ablation's other modes are
    /// still trained unless `no_ablation`).
    pub policy: Option<PathBuf>,
    /// Skip the ablation (the reward modes and the velocity action, Fig. 9 and Table 2).
    pub no_ablation: bool,
    /// Episodes per evaluation (the paper averages 10).
    pub episodes: usize,
    /// Object placement noise per evaluation episode, m.
    pub jitter: f64,
    /// Reference motion (`None`: the bundled one).
    pub reference: Option<PathBuf>,
    /// Mesh objects added to the shape table (Table 3) at λ = 0.75, beside the primitives.
    pub objects: Vec<PathBuf>,
    /// Those meshes' options.
    pub mesh: MeshOptions,
    /// Root seed of the training runs.
    pub seed: u64,
    /// More training seeds of `ours`: the headline rows then also give the mean ± std over all
    /// of them. Trained into RUNS/ours-sSEED.
    pub more_seeds: Vec<u64>,
    /// Evaluate the runs already in the runs folder (those with a policy.json) instead of
    /// training them again; their training time is read from their metrics.csv.
    pub reuse: bool,
    /// The command the report says made it.
    pub command: String,
}

impl PaperSettings {
    /// The defaults (`vgrasp experiment paper`'s), writing into `out`.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        PaperSettings {
            out: out.into(),
            runs: None,
            config: None,
            steps: None,
            policy: None,
            no_ablation: false,
            episodes: 10,
            jitter: 0.005,
            reference: None,
            objects: Vec::new(),
            mesh: MeshOptions::default(),
            seed: 1,
            more_seeds: Vec::new(),
            reuse: false,
            command: "vg_train::experiment::paper".into(),
        }
    }

    /// The folder the training runs go to.
    pub fn runs_dir(&self) -> PathBuf {
        self.runs.clone().unwrap_or_else(|| self.out.join("runs"))
    }
}

/// The object of a table row: a primitive, or a mesh file.
#[derive(Clone, Copy)]
enum Shape<'a> {
    Primitive(ObjectKind),
    Mesh(&'a Path),
}

impl<'a> Shape<'a> {
    fn kind(self) -> ObjectKind {
        match self {
            Shape::Primitive(k) => k,
            Shape::Mesh(_) => ObjectKind::Mesh,
        }
    }
    fn mesh(self) -> Option<&'a Path> {
        match self {
            Shape::Primitive(_) => None,
            Shape::Mesh(m) => Some(m),
        }
    }
}

/// One training run of the experiment.
#[derive(Debug, Clone, Serialize)]
pub struct Planned {
    /// Its folder's name under the runs folder (`ours`, `deepmimic`, `ours-s2`, ...).
    pub label: String,
    /// The ablation mode (a [`MODES`] name).
    pub name: &'static str,
    /// Training seed.
    pub seed: u64,
}

/// The experiment's training runs, in the order they are trained: the ablation's modes (ours
/// left out when --policy gives it; ours alone under --no-ablation), then ours at each of
/// --more-seeds.
pub fn planned_runs(s: &PaperSettings) -> Vec<Planned> {
    let label = |name: &str, seed: u64| {
        if seed == s.seed {
            name.to_string()
        } else {
            format!("{name}-s{seed}")
        }
    };
    let mut v = Vec::new();
    let at = |name: &'static str, seed: u64| Planned {
        label: label(name, seed),
        name,
        seed,
    };
    if !s.no_ablation {
        for m in MODES {
            if m.0 == "ours" && s.policy.is_some() {
                continue;
            }
            v.push(at(m.0, s.seed));
        }
    } else if s.policy.is_none() {
        v.push(at("ours", s.seed));
    }
    for &seed in &s.more_seeds {
        if seed != s.seed {
            v.push(at("ours", seed));
        }
    }
    v
}

/// `vgrasp train`'s arguments for a planned run into `out`.
pub fn train_argv(s: &PaperSettings, p: &Planned, out: &Path) -> Vec<String> {
    let (_, mode, action) = MODES.iter().find(|m| m.0 == p.name).expect("a known mode");
    let mut argv: Vec<String> = vec![
        "train".into(),
        "--mode".into(),
        (*mode).into(),
        "--action-mode".into(),
        (*action).into(),
        "--seed".into(),
        p.seed.to_string(),
    ];
    if let Some(c) = &s.config {
        argv.extend(["--config".into(), c.display().to_string()]);
    }
    if let Some(n) = s.steps {
        argv.extend(["--steps".into(), n.to_string()]);
    }
    if let Some(r) = &s.reference {
        argv.extend(["--reference".into(), r.display().to_string()]);
    }
    argv.extend(["--out".into(), out.display().to_string()]);
    argv
}

/// Where an evaluation row comes from and what the paper reported for it.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The row's name (`cube`, `λ = 0.3`, `ours`, a hand, ...).
    pub case: String,
    /// The paper's Sim for it, a fraction.
    pub paper_sim: Option<f64>,
    /// The paper's η for it, a fraction.
    pub paper_eta: Option<f64>,
    /// The Sim the row is judged against (the paper's, rounded).
    pub target_sim: Option<f64>,
    /// The η the row is judged against.
    pub target_eta: Option<f64>,
    /// The policy called ours, with placement noise.
    pub ours: EvalSummary,
    /// The same policy with no placement noise (the paper's setting), one episode: every
    /// episode would be the same. `None` when not evaluated (the evaluation has no noise
    /// anyway, or the caller did not ask for it).
    pub no_noise: Option<EvalSummary>,
    /// The no-learning baseline on the same episodes.
    pub baseline: Option<EvalSummary>,
    /// The same case over every training seed of `ours` (`--more-seeds`), when there are two or
    /// more.
    pub seeds: Option<AcrossSeeds>,
}

/// A case evaluated on several training seeds' policies: the mean and standard deviation over
/// the runs of each run's mean.
#[derive(Debug, Clone, Serialize)]
pub struct AcrossSeeds {
    /// The runs' labels.
    pub runs: Vec<String>,
    /// Sim, mean and std.
    pub sim: [f64; 2],
    /// Over the runs where some episode grasped (`eta_runs` of them); `None` when none did.
    pub eta: Option<[f64; 2]>,
    /// The runs η averages.
    pub eta_runs: usize,
    /// The grasp rate, mean and std.
    pub grasp_rate: [f64; 2],
    /// The hold success, mean and std.
    pub hold: [f64; 2],
}

impl AcrossSeeds {
    fn of(runs: Vec<String>, s: &[EvalSummary]) -> Self {
        let pair = |v: &[f64]| {
            let (m, sd) = crate::util::mean_std(v);
            [m, sd]
        };
        let ms = |f: &dyn Fn(&EvalSummary) -> f64| pair(&s.iter().map(f).collect::<Vec<_>>());
        let etas: Vec<f64> = s.iter().filter_map(|e| e.eta).collect();
        AcrossSeeds {
            runs,
            sim: ms(&|e| e.sim),
            eta: (!etas.is_empty()).then(|| pair(&etas)),
            eta_runs: etas.len(),
            grasp_rate: ms(&|e| e.grasp_rate),
            hold: ms(&|e| e.hold_success),
        }
    }

    fn cell(&self) -> String {
        let pm = |v: [f64; 2], d: usize| format!("{:.d$} ± {:.d$}", 100.0 * v[0], 100.0 * v[1]);
        format!(
            "{}% / {} / {}% / {}% ({} runs{})",
            pm(self.sim, 1),
            self.eta
                .map_or("–".to_string(), |e| format!("{}%", pm(e, 2))),
            pm(self.grasp_rate, 0),
            pm(self.hold, 0),
            self.runs.len(),
            if self.eta_runs < self.runs.len() {
                format!("; η over the {} that grasped", self.eta_runs)
            } else {
                String::new()
            }
        )
    }
}

/// What [`paper`] measured (its results.json).
#[derive(Debug, Serialize)]
pub struct PaperReport {
    /// The command that made it.
    pub command: String,
    /// The reference motion, as given.
    pub reference: String,
    /// Its sha256.
    pub reference_sha256: String,
    /// The policy called ours.
    pub policy: String,
    /// Environment steps per training run, when set.
    pub steps_per_run: Option<u64>,
    /// The evaluation episodes' object placement noise, m.
    pub jitter: f64,
    /// The `ours` policy observes the object's offset (`observe-object`, or the learned
    /// wrist's observation).
    pub observes_object: bool,
    /// The `ours` policy drives the wrist (`[env.wrist] mode = "learned"`).
    pub learned_wrist: bool,
    /// The observation set of `ours` (`[env] observation`).
    pub observation: vg_env::ObservationSet,
    /// What `ours` was trained on: its objects, λ range and placement noise (m).
    pub trained_on: (Vec<vg_env::ObjectKind>, [f64; 2], f64),
    /// Each training run's time, s.
    pub train_seconds: Vec<(String, f64)>,
    /// Table 2.
    pub ablation: Vec<Row>,
    /// Table 3: cube, cylinder, sphere and the meshes.
    pub shape: Vec<Row>,
    /// Table 4: λ 0.3, 1.2 and 0.75.
    pub size: Vec<Row>,
    /// Spheres from λ 0.2 to 1.4.
    pub sweep: Vec<Row>,
    /// Fig. 13: the other hands.
    pub retargeting: Vec<Row>,
}

/// The ablation's runs: name, reward mode, action mode. `velocity` is ours with the paper's
/// plain joint-velocity action, so the ablation never shows only the feedforward's Sim.
pub const MODES: [(&str, &str, &str); 5] = [
    ("ours", "ours", "residual"),
    ("deepmimic", "deepmimic", "residual"),
    ("imitation", "imitation", "residual"),
    ("adaptation", "adaptation", "residual"),
    ("velocity", "ours", "velocity"),
];

/// Runs the paper's experiments with `s`: trains the planned runs (each run's metrics also go
/// to the sink `sinks` makes for it), evaluates every row with its baseline, writes
/// results.json, results.md and the figures into `s.out` (atomically), and returns the report.
/// A run stopped by `stop` ends it with [`Interrupted`](crate::runs::Interrupted).
pub fn paper(
    s: &PaperSettings,
    sinks: &mut dyn FnMut(&Planned, &RunConfig) -> Box<dyn MetricsSink>,
    stop: &StopToken,
) -> Result<PaperReport> {
    let start = Instant::now();
    let runs_dir = s.runs_dir();
    let planned = planned_runs(s);
    // the shape table's meshes are checked before any training
    if s.objects.is_empty() {
        s.mesh.apply(&mut vg_env::ObjectConfig::default())?;
    }
    for m in &s.objects {
        let mut env = vg_env::EnvConfig::default();
        crate::object_kind(&m.display().to_string(), &s.mesh, &mut env)?;
        anyhow::ensure!(
            env.object.mesh.is_some(),
            "--object {}: expected a mesh file (.obj, .stl, .ply, .glb or .gltf)",
            m.display()
        );
    }
    std::fs::create_dir_all(&s.out)
        .with_context(|| format!("{}: cannot create the folder", s.out.display()))?;
    let mut train_seconds = Vec::new();
    let mut train_mode = |p: &Planned| -> Result<PathBuf> {
        let (_, mode, action) = MODES.iter().find(|m| m.0 == p.name).expect("a known mode");
        let label = p.label.clone();
        let out = runs_dir.join(&label);
        if s.reuse && out.join("policy.json").is_file() {
            log::info!("reusing {}", out.display());
            train_seconds.push((label, crate::runs::recorded_train_seconds(&out)?));
            return Ok(out);
        }
        let t = Instant::now();
        log::info!("training {label} into {}", out.display());
        let mut cfg = match &s.config {
            Some(path) => RunConfig::read(path)?,
            None => crate::bundled::config()?,
        };
        cfg.env.reward.mode = mode.parse::<vg_env::RewardMode>()?;
        cfg.env.action_mode = match *action {
            "residual" => vg_env::ActionMode::Residual,
            _ => vg_env::ActionMode::Velocity,
        };
        if let Some(n) = s.steps {
            cfg.ppo.total_timesteps = n;
        }
        cfg.seed = p.seed;
        cfg.validate()?;
        let reference = Reference::read_or_bundled(s.reference.as_deref())?;
        let folder = RunFolder::new(&out);
        let mut trainer = folder.start(cfg.clone(), &crate::hand_spec(&cfg.hand)?, reference)?;
        let mut sink = sinks(p, &cfg);
        let report = folder.train(&mut trainer, &mut *sink, stop)?;
        if report.stopped {
            return Err(crate::runs::Interrupted(format!(
                "interrupted at {} steps of {label}; checkpoint saved to {}",
                report.global_step,
                folder.checkpoint().display()
            ))
            .into());
        }
        train_seconds.push((label, t.elapsed().as_secs_f64()));
        Ok(out)
    };
    let mut runs: Vec<(String, PathBuf)> = Vec::new();
    let mut other_seeds: Vec<(u64, PathBuf)> = Vec::new();
    for p in &planned {
        let dir = train_mode(p)?;
        if p.seed == s.seed {
            runs.push((p.name.to_string(), dir));
        } else {
            other_seeds.push((p.seed, dir));
        }
    }
    // the other seeds of ours, for the headline rows' spread
    let mut seed_runs: Vec<(u64, PathBuf)> = Vec::new();
    if s.policy.is_none() {
        let dir = &runs.iter().find(|(m, _)| m == "ours").expect("trained").1;
        seed_runs.push((s.seed, dir.clone()));
    }
    seed_runs.extend(other_seeds);
    let ours: LoadedPolicy = match &s.policy {
        Some(p) => load_policy(None, Some(p))?,
        None => {
            let dir = &runs.iter().find(|(m, _)| m == "ours").expect("trained").1;
            load_policy(Some(dir), None)?
        }
    };
    let ours_label = ours.path.display().to_string();
    let mut seed_policies: Vec<(String, LoadedPolicy)> = Vec::new();
    if let Some(p) = &s.policy {
        seed_policies.push((p.display().to_string(), load_policy(None, Some(p))?));
    }
    for (s, dir) in &seed_runs {
        seed_policies.push((format!("seed {s}"), load_policy(Some(dir), None)?));
    }
    // the policy's own reference (a reused run's copy), or --reference, which must be it
    let chosen = ours.reference(s.reference.as_deref(), false)?.reference;
    // every seed's policy must have learnt from the same reference
    for (_, lp) in &seed_policies {
        lp.ensure_trained_on(&chosen)?;
    }
    let (reference, sizes) = (&chosen.motion, chosen.sizes.as_slice());

    // the policy's environment, with a mesh object in place of its objects when one is given
    let env_for = |lp: &LoadedPolicy, mesh: Option<&Path>| -> Result<vg_env::EnvConfig> {
        let mut env = lp.config.env.clone();
        if let Some(m) = mesh {
            env.object.use_mesh(m);
            s.mesh.apply(&mut env.object)?;
        }
        Ok(env)
    };
    let eval_jittered =
        |lp: &LoadedPolicy, label: &str, shape: Shape, lambda, hand: &str, jitter, episodes| {
            let env = env_for(lp, shape.mesh())?;
            let kind = shape.kind();
            let case = EvalCase {
                env: &env,
                hand,
                reference,
                sizes,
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
    let eval_with = |lp: &LoadedPolicy, label: &str, shape: Shape, lambda, hand: &str| {
        let noisy = eval_jittered(lp, label, shape, lambda, hand, s.jitter, s.episodes)?;
        let exact = if s.jitter > 0.0 {
            Some(eval_jittered(lp, label, shape, lambda, hand, 0.0, 1)?)
        } else {
            None
        };
        Ok::<_, anyhow::Error>((noisy, exact))
    };
    let baseline = |shape: Shape, lambda, hand: &str| {
        let env = crate::baseline_env(&env_for(&ours, shape.mesh())?);
        let kind = shape.kind();
        let case = EvalCase {
            env: &env,
            hand,
            reference,
            sizes,
            kind,
            lambda,
            jitter: s.jitter,
            episodes: s.episodes,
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
        seeds: None,
    };
    let sphere = Shape::Primitive(ObjectKind::Sphere);
    // a headline case over every seed's policy (with placement noise, as the row's own)
    let spread = |shape: Shape, lambda| -> Result<Option<AcrossSeeds>> {
        if seed_policies.len() < 2 {
            return Ok(None);
        }
        let mut sums = Vec::new();
        for (label, lp) in &seed_policies {
            sums.push(eval_jittered(
                lp, label, shape, lambda, "normal", s.jitter, s.episodes,
            )?);
        }
        let labels = seed_policies.iter().map(|(l, _)| l.clone()).collect();
        Ok(Some(AcrossSeeds::of(labels, &sums)))
    };

    // Table 2: the ablation
    let mut ablation = Vec::new();
    let paper2 = [
        ("ours", Some((0.8597, 0.0152))),
        ("deepmimic", None),
        ("imitation", Some((0.8801, 0.0853))),
        ("adaptation", Some((0.7418, 0.0129))),
        ("velocity", None),
    ];
    for (mode, paper) in paper2 {
        let Some((_, dir)) = runs.iter().find(|(m, _)| m == mode) else {
            continue;
        };
        let lp = load_policy(Some(dir), None)?;
        // every mode must have learnt from the same reference
        lp.ensure_trained_on(&chosen)?;
        let s = eval_with(&lp, &lp.path.display().to_string(), sphere, 0.75, "normal")?;
        let target = (mode == "ours").then_some((0.86, 0.015));
        let b = baseline(sphere, 0.75, "normal")?;
        let mut r = row(mode, paper, target, s, Some(b));
        if mode == "ours" {
            r.seeds = spread(sphere, 0.75)?;
        }
        ablation.push(r);
    }
    if !runs.is_empty() {
        crate::runs::plot_curves(
            &runs,
            "learning curves of the reward modes and the velocity action (Fig. 9)",
            &s.out.join("fig9_curves.png"),
        )?;
    }

    // Table 3: shapes
    let mut shape_rows = Vec::new();
    for (kind, paper, target) in [
        (ObjectKind::Cube, (0.8389, 0.0174), (0.84, 0.0174)),
        (ObjectKind::Cylinder, (0.8291, 0.0172), (0.83, 0.0172)),
        (ObjectKind::Sphere, (0.8624, 0.0152), (0.86, 0.015)),
    ] {
        let shape = Shape::Primitive(kind);
        let s = eval_with(&ours, &ours_label, shape, 0.75, "normal")?;
        let b = baseline(shape, 0.75, "normal")?;
        let mut r = row(kind.name(), Some(paper), Some(target), s, Some(b));
        r.seeds = spread(shape, 0.75)?;
        shape_rows.push(r);
    }
    for m in &s.objects {
        let shape = Shape::Mesh(m);
        let s = eval_with(&ours, &ours_label, shape, 0.75, "normal")?;
        let b = baseline(shape, 0.75, "normal")?;
        let name = m.file_stem().map_or_else(
            || m.display().to_string(),
            |n| n.to_string_lossy().to_string(),
        );
        let mut r = row(&format!("{name} (mesh)"), None, None, s, Some(b));
        r.seeds = spread(shape, 0.75)?;
        shape_rows.push(r);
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
        let mut r = row(
            &format!("λ = {lambda}"),
            Some(paper),
            Some(target),
            s,
            Some(b),
        );
        r.seeds = spread(sphere, lambda)?;
        size.push(r);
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
    // the person's own hand, when the reference carries its fit (`reconstruct --fit-hand`)
    let mut hands: Vec<(String, String)> = ["normal", "long", "short", "irregular"]
        .iter()
        .map(|h| (h.to_string(), h.to_string()))
        .collect();
    if let Some(spec) = chosen.provenance["hand_fit"]["spec_toml"].as_str() {
        let f = s.out.join("fitted-hand.toml");
        crate::util::write_atomic(&f, spec.as_bytes())?;
        hands.push(("fitted".into(), f.display().to_string()));
    }
    for (label, hand) in &hands {
        let hand = hand.as_str();
        let s = eval_with(&ours, &ours_label, sphere, 0.75, hand)?;
        let b = baseline(sphere, 0.75, hand)?;
        retargeting.push(row(label, None, None, s, Some(b)));
    }

    draw_sweep(&sweep, &s.out.join("size_sweep.png"))?;
    draw_morphology(&retargeting, &s.out.join("retargeting.png"))?;

    let report = PaperReport {
        command: s.command.clone(),
        reference: crate::util::relative_to_cwd(&chosen.path),
        reference_sha256: chosen.sha256.clone(),
        policy: ours_label,
        steps_per_run: s.steps,
        jitter: s.jitter,
        observes_object: ours.config.env.observe_object
            || ours.config.env.wrist.mode == vg_env::WristMode::Learned,
        learned_wrist: ours.config.env.wrist.mode == vg_env::WristMode::Learned,
        observation: ours.config.env.observation,
        trained_on: (
            ours.config.env.object.kinds.clone(),
            ours.config.env.object.lambda_range,
            ours.config.env.object.position_noise,
        ),
        train_seconds,
        ablation,
        shape: shape_rows,
        size,
        sweep,
        retargeting,
    };
    crate::util::write_atomic(
        &s.out.join("results.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let md = markdown(&report, start.elapsed().as_secs_f64());
    crate::util::write_atomic(&s.out.join("results.md"), md.as_bytes())?;
    Ok(report)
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

/// Whether `e` meets the row's target: η is never met without a grasp.
fn met(r: &Row, e: &EvalSummary) -> &'static str {
    match (r.target_sim, r.target_eta) {
        (Some(s), Some(t)) => {
            let sim_ok = e.sim >= s;
            let eta_ok = e.eta.is_some_and(|eta| eta <= t);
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

/// Sim / η / grasp rate / hold of an evaluation, in one cell.
fn four(e: &EvalSummary) -> String {
    format!(
        "{} / {} / {:.0}% / {:.0}%",
        pct(e.sim),
        opt_pct(e.eta),
        100.0 * e.grasp_rate,
        100.0 * e.hold_success
    )
}

/// Policy minus baseline, in points: Sim, η, grasp rate, hold.
fn diff(e: &EvalSummary, b: &EvalSummary) -> String {
    let d = e.minus(b);
    format!(
        "{:+.1} / {} / {:+.0} / {:+.0}",
        100.0 * d.sim,
        d.eta.map_or("–".into(), |v| format!("{:+.2}", 100.0 * v)),
        100.0 * d.grasp_rate,
        100.0 * d.hold_success
    )
}

fn table(out: &mut String, rows: &[Row], with_paper: bool) {
    if rows.iter().any(|r| r.seeds.is_some()) {
        out.push_str("Over the training seeds (mean ± std of each run's mean, same episodes), Sim / η / grasp rate / hold:\n\n| case | over seeds |\n|---|---|\n");
        for r in rows {
            if let Some(sd) = &r.seeds {
                let _ = writeln!(out, "| {} | {} |", r.case, sd.cell());
            }
        }
        out.push_str("\nOne policy per row below (the policy called ours):\n\n");
    }
    if with_paper {
        out.push_str("| case | Sim | η | grasp rate | hold | Sim (paper) | η (paper) | target met | Sim / η, no placement noise | target met, no noise | baseline: Sim / η / grasp / hold | policy − baseline (points) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    } else {
        out.push_str("| case | Sim | η | grasp rate | hold | Sim / η, no placement noise | penetration (mm) | baseline: Sim / η / grasp / hold | policy − baseline (points) |\n|---|---|---|---|---|---|---|---|---|\n");
    }
    for r in rows {
        let s = &r.ours;
        let base = r.baseline.as_ref().map_or_else(|| "–".into(), four);
        let delta = r
            .baseline
            .as_ref()
            .map_or_else(|| "–".into(), |b| diff(s, b));
        let exact = r.no_noise.as_ref().map_or_else(
            || "–".into(),
            |e| format!("{} / {}", pct(e.sim), opt_pct(e.eta)),
        );
        let exact_met = r.no_noise.as_ref().map_or("", |e| met(r, e));
        let sim = format!("{} ± {:.1}", pct(s.sim), 100.0 * s.sim_std);
        let eta = match (s.eta, s.eta_std) {
            (Some(e), Some(sd)) => format!("{} ± {:.1}", pct(e), 100.0 * sd),
            _ => "–".into(),
        };
        // a run whose settings override the hold's solver (older runs wrote [8, 4])
        let held = if s.hold_at_training_solver {
            String::new()
        } else {
            format!(" (at {}x{})", s.hold_solver[0], s.hold_solver[1])
        };
        if with_paper {
            let _ = writeln!(
                out,
                "| {} | {sim} | {eta} | {:.0}% | {:.0}%{held} | {} | {} | {} | {exact} | {exact_met} | {base} | {delta} |",
                r.case,
                100.0 * s.grasp_rate,
                100.0 * s.hold_success,
                opt_pct(r.paper_sim),
                opt_pct(r.paper_eta),
                met(r, s),
            );
        } else {
            let _ = writeln!(
                out,
                "| {} | {sim} | {eta} | {:.0}% | {:.0}%{held} | {exact} | {:.2} | {base} | {delta} |",
                r.case,
                100.0 * s.grasp_rate,
                100.0 * s.hold_success,
                s.max_penetration_mm,
            );
        }
    }
    out.push('\n');
}

/// The report as markdown (results.md), `seconds` being how long it took.
pub fn markdown(r: &PaperReport, seconds: f64) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "# vgrasp: the paper's experiments\n");
    let _ = writeln!(
        o,
        "Made by `{}` in {:.0} s. Reference motion `{}` (sha256 {}); the policy called ours is `{}`{}.\n",
        r.command,
        seconds,
        r.reference,
        crate::reference::short(&r.reference_sha256),
        r.policy,
        r.steps_per_run.map_or(String::new(), |s| format!(
            " ({s} env steps a training run)"
        ))
    );
    let _ = write!(
        o,
        "Sim is Eq. 18 (LCSS of joint angles, `d_min` = 0.5 rad). η is Eq. 19, the fingertip centroid's distance to the object's centre of mass at the first step all five tips are in physical contact with the object (a contact pair with a positive normal impulse), divided by λ × the 8 cm base size. An episode where that never happens is a failed grasp: it has no η, the *grasp rate* counts the episodes that have one, and η averages those only (\"–\" when none grasped). *Hold* is the share of episodes whose object, once its support is removed, stays within 5 mm of where it was relative to the palm and moves slower than 1 cm/s after 2 s under gravity, at the solver settings the policy was trained with (a hold marked *at 8x4* was measured at the run's own `hold-solver` instead, as older runs set). Each row averages the evaluation episodes (± is the standard deviation), with the object placed up to {:.1} mm off its nominal position along each axis at random ({}). The *no placement noise* columns are the paper's setting: the object exactly where the reference grasp closes, one episode (they would all be the same); *target met* judges both. The *baseline* plays the reference through the physics with its feedforward alone (zero residual actions, no learning) on the same episodes; *policy − baseline* is what learning adds, in percentage points (Sim, η, grasp rate, hold; a negative η difference is an improvement).\n\n",
        1e3 * r.jitter,
        match (r.learned_wrist, r.observes_object) {
            (true, _) =>
                "the policy observes the offset and moves its wrist: `[env.wrist] mode = \"learned\"`, not the paper's",
            (false, true) => "the policy observes the offset: `observe-object`",
            (false, false) => "the policy does not observe the offset",
        }
    );
    if r.observation == vg_env::ObservationSet::Tips {
        let _ = write!(
            o,
            "The policy called ours observes the `tips` set (not the paper's): Eq. 4's 199 values and, per fingertip, the vector to the object's nearest surface point and its contact, and the tracking error `q_ref[t+1] - q`.\n\n"
        );
    }
    let (kinds, range, noise) = &r.trained_on;
    let trained = format!(
        "{} at λ {}-{}{}",
        kinds
            .iter()
            .map(|k| format!("{}s", k.name()))
            .collect::<Vec<_>>()
            .join(", "),
        range[0],
        range[1],
        if *noise > 0.0 {
            format!(", {:.1} mm placement noise", 1e3 * noise)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        o,
        "The policy called ours was trained on {trained}{}.\n",
        if r.ablation.is_empty() && !r.train_seconds.is_empty() {
            let times: Vec<String> = r
                .train_seconds
                .iter()
                .map(|(m, s)| format!("`{m}` {s:.0} s"))
                .collect();
            format!("; training took {}", times.join(", "))
        } else {
            String::new()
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
    let _ = write!(
        o,
        "## Shape adaptation (Table 3): the policy (trained on {trained}) on each object, λ = 0.75\n\n"
    );
    table(&mut o, &r.shape, true);
    o.push_str("## Size adaptation (Table 4): spheres\n\n");
    table(&mut o, &r.size, true);
    let _ = write!(
        o,
        "The paper has three sizes; the sweep from λ = 0.2 to 1.4 (training range {}-{}):\n\n![size sweep](size_sweep.png)\n\n",
        range[0], range[1]
    );
    table(&mut o, &r.sweep, false);
    o.push_str("## Retargeting (Fig. 13): the policy on other hands, λ = 0.75\n\n");
    o.push_str("`long` scales every finger by 1.3, `short` by 0.7, `irregular` alternates thumb 1.3, index 0.7, middle 1.3, ring 0.7, little 1.3.\n\n");
    table(&mut o, &r.retargeting, false);
    o.push_str("![retargeting](retargeting.png)\n");
    o
}

/// The size sweep's Sim, η, grasp rate and hold against λ, policy and baseline, into `out`
/// (PNG or SVG), atomically.
pub fn draw_sweep(rows: &[Row], out: &Path) -> Result<()> {
    let x = |r: &Row| r.ours.lambda;
    let series = |f: &dyn Fn(&EvalSummary) -> f64| -> Vec<Curve> {
        vec![
            Curve {
                label: "policy".into(),
                color: PALETTE[0],
                points: rows
                    .iter()
                    .map(|r| (x(r), 100.0 * f(&r.ours)))
                    .filter(|p| p.1.is_finite())
                    .collect(),
            },
            Curve {
                label: "reference feedforward".into(),
                color: PALETTE[1],
                points: rows
                    .iter()
                    .filter_map(|r| r.baseline.as_ref().map(|b| (x(r), 100.0 * f(b))))
                    .filter(|p| p.1.is_finite())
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
        panel("eta (grasped episodes)", &|s| s.eta.unwrap_or(f64::NAN)),
        panel("grasp rate", &|s| s.grasp_rate),
        panel("hold success", &|s| s.hold_success),
    ];
    let staged = crate::util::Staged::new(out)?;
    plot_panels(staged.path(), "sphere size sweep", &panels)?;
    staged.commit()?;
    Ok(())
}

/// Sim, η and grasp rate by hand, policy and baseline, into `out` (PNG or SVG), atomically.
pub fn draw_morphology(rows: &[Row], out: &Path) -> Result<()> {
    let hands = rows
        .iter()
        .enumerate()
        .map(|(i, r)| format!("{i} {}", r.case))
        .collect::<Vec<_>>()
        .join(", ");
    let panel = |title: &str, f: &dyn Fn(&EvalSummary) -> f64| Panel {
        title: format!("{title} by hand ({hands})"),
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
                    .filter(|p| p.1.is_finite())
                    .collect(),
            },
            Curve {
                label: "reference feedforward".into(),
                color: PALETTE[1],
                points: rows
                    .iter()
                    .enumerate()
                    .filter_map(|(i, r)| r.baseline.as_ref().map(|b| (i as f64, 100.0 * f(b))))
                    .filter(|p| p.1.is_finite())
                    .collect(),
            },
        ],
        markers: true,
    };
    let panels = [
        panel("Sim", &|s| s.sim),
        panel("eta (grasped episodes)", &|s| s.eta.unwrap_or(f64::NAN)),
        panel("grasp rate", &|s| s.grasp_rate),
    ];
    let staged = crate::util::Staged::new(out)?;
    plot_panels(staged.path(), "retargeting: sphere, λ = 0.75", &panels)?;
    staged.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_trains_each_mode_and_each_more_seed_once() {
        let s = PaperSettings {
            seed: 5,
            more_seeds: vec![2, 5, 4],
            steps: Some(5760),
            ..PaperSettings::new("out")
        };
        let labels: Vec<(String, u64)> = planned_runs(&s)
            .into_iter()
            .map(|p| (p.label, p.seed))
            .collect();
        let want = [
            ("ours", 5),
            ("deepmimic", 5),
            ("imitation", 5),
            ("adaptation", 5),
            ("velocity", 5),
            ("ours-s2", 2),
            ("ours-s4", 4),
        ];
        assert_eq!(
            labels,
            want.map(|(l, s)| (l.to_string(), s)).to_vec(),
            "the root seed is not trained twice"
        );
        let p = &planned_runs(&s)[4];
        let argv = train_argv(&s, p, Path::new("out/runs/velocity")).join(" ");
        assert_eq!(
            argv,
            "train --mode ours --action-mode velocity --seed 5 --steps 5760 --out out/runs/velocity"
        );
        let given = PaperSettings {
            no_ablation: true,
            policy: Some("p.json".into()),
            more_seeds: vec![3],
            ..PaperSettings::new("out")
        };
        let only: Vec<String> = planned_runs(&given).into_iter().map(|p| p.label).collect();
        assert_eq!(only, ["ours-s3"], "a given policy is not trained");
    }
}
