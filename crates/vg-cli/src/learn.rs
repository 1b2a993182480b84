//! `vgrasp train` and `vgrasp eval`: the training library's [`RunFolder`] and [`evaluate`] behind
//! the command line, with `metrics.csv`, a progress bar, Ctrl-C and the printed tables.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::Args;
use serde::Deserialize as _;
use vg_env::{ObjectKind, RewardMode};
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;
use vg_train::reference::Reference;
pub use vg_train::runs::Interrupted;
use vg_train::runs::RunFolder;
use vg_train::{
    BASELINE_LABEL, EvalCase, EvalSummary, MetricsSink, Progress, RunConfig, StopToken,
    baseline_env, eta_cell, evaluate, hand_spec,
};

/// Finds the repository's assets from the binary's location or the current folder.
pub fn asset(rel: &str) -> PathBuf {
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        dirs.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    if let Ok(cwd) = std::env::current_dir() {
        dirs.extend(cwd.ancestors().map(Path::to_path_buf));
    }
    dirs.into_iter()
        .map(|d| d.join(rel))
        .find(|p| p.exists())
        .unwrap_or_else(|| PathBuf::from(rel))
}

/// Reads a reference motion file (`vgrasp reconstruct`'s output).
pub fn load_reference(path: &Path) -> Result<Motion> {
    let r = ReferenceFile::read(path)?;
    Ok(r.motion(path)?)
}

/// The run settings and the options that override single keys of them: shared by `train`,
/// `learn` and `config show`.
#[derive(Debug, Clone, Default, Args)]
pub struct SettingsArgs {
    /// Settings file (TOML: seed, agents, hand, `[env]`, `[ppo]`, `[target]`; a key it leaves
    /// out keeps the bundled default, assets/config/default.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Object: sphere, cube, cylinder or a mesh file (.obj, .stl, .ply, .glb, .gltf); several
    /// primitives, comma-separated, are sampled uniformly at each reset.
    #[arg(long, value_delimiter = ',')]
    pub object: Option<Vec<String>>,
    /// A mesh object's options.
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// Size-factor range sampled at reset, `min,max`.
    #[arg(long, value_delimiter = ',', num_args = 2)]
    pub lambda_range: Option<Vec<f64>>,
    /// Hand: normal, long, short, irregular, or a spec TOML.
    #[arg(long)]
    pub hand: Option<String>,
    /// Reward mode: ours, deepmimic, imitation, adaptation.
    #[arg(long)]
    pub mode: Option<String>,
    /// Action mode: residual (a correction on the reference's feedforward) or velocity (the
    /// paper's joint velocities).
    #[arg(long)]
    pub action_mode: Option<String>,
    /// Parallel environments.
    #[arg(long)]
    pub agents: Option<usize>,
    /// Total environment steps.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Root seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Any setting, by its dotted key as `vgrasp config show` prints it, to a TOML value:
    /// `--set ppo.learning-rate=1e-4`, `--set env.object.lambda-range=[0.5,0.8]`,
    /// `--set env.action-mode=velocity` (a bare word is a string). Repeatable; applied over the
    /// settings file, before the other options.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// One `--set KEY=VALUE` applied to `table` (the settings as TOML); the key must exist.
fn apply_set(table: &mut toml::Table, item: &str) -> Result<String> {
    let Some((key, value)) = item.split_once('=') else {
        bail!("--set {item:?}: expected KEY=VALUE, such as ppo.learning-rate=1e-4");
    };
    let key = key.trim();
    let value = value.trim();
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").expect("the key just written"),
        // a bare word: a string
        Err(_) => toml::Value::String(value.to_string()),
    };
    let unknown = || {
        anyhow::anyhow!(
            "--set {key}: no such setting (`vgrasp config show` lists them with their dotted keys)"
        )
    };
    let (path, leaf) = key.rsplit_once('.').map_or(("", key), |(p, l)| (p, l));
    let mut at = table;
    for part in path.split('.').filter(|p| !p.is_empty()) {
        at = match at.get_mut(part) {
            Some(toml::Value::Table(sub)) => sub,
            _ => return Err(unknown()),
        };
    }
    match at.get_mut(leaf) {
        Some(slot) if !leaf.is_empty() => {
            *slot = parsed;
            Ok(key.to_string())
        }
        _ => Err(unknown()),
    }
}

impl SettingsArgs {
    /// Whether any option but `--steps` is given (a resumed run takes only that one).
    pub fn any_but_steps(&self) -> bool {
        let SettingsArgs {
            config,
            object,
            mesh,
            lambda_range,
            hand,
            mode,
            action_mode,
            agents,
            steps: _,
            seed,
            set,
        } = self;
        !set.is_empty()
            || config.is_some()
            || object.is_some()
            || mesh.object_scale.is_some()
            || mesh.object_density.is_some()
            || mesh.object_orientation.is_some()
            || mesh.object_open.is_some()
            || lambda_range.is_some()
            || hand.is_some()
            || mode.is_some()
            || action_mode.is_some()
            || agents.is_some()
            || seed.is_some()
    }

    /// The settings these options give, and the keys (dotted) each option set.
    pub fn resolve(&self) -> Result<(RunConfig, Vec<(String, &'static str)>)> {
        let mut cfg = match &self.config {
            Some(path) => RunConfig::read(path)?,
            None => vg_train::bundled::config()?,
        };
        let mut set: Vec<(String, &'static str)> = Vec::new();
        if !self.set.is_empty() {
            let mut table = toml::Table::try_from(&cfg)?;
            for item in &self.set {
                set.push((apply_set(&mut table, item)?, "--set"));
            }
            cfg = RunConfig::deserialize(table).map_err(|e| {
                anyhow::anyhow!("--set {}: {}", self.set.join(" --set "), e.message())
            })?;
        }
        if let Some(o) = &self.object {
            match o.as_slice() {
                [one] if vg_env::ObjectConfig::is_mesh_path(one) => {
                    cfg.env.object.use_mesh(Path::new(one));
                    set.push(("env.object.mesh.path".into(), "--object"));
                }
                _ => {
                    cfg.env.object.kinds = o
                        .iter()
                        .map(|k| k.parse::<ObjectKind>())
                        .collect::<Result<_, _>>()?;
                }
            }
            set.push(("env.object.kinds".into(), "--object"));
        }
        self.mesh.apply(&mut cfg.env.object)?;
        // a bad mesh fails here, before a run folder is made
        if let Some(m) = &cfg.env.object.mesh
            && cfg.env.object.kinds.contains(&ObjectKind::Mesh)
        {
            vg_mesh::ObjectMesh::load(m)?;
        }
        if let Some(r) = &self.lambda_range {
            cfg.env.object.lambda_range = [r[0], r[1]];
            set.push(("env.object.lambda-range".into(), "--lambda-range"));
        }
        if let Some(h) = &self.hand {
            cfg.hand = h.clone();
            set.push(("hand".into(), "--hand"));
        }
        if let Some(m) = &self.mode {
            cfg.env.reward.mode = m.parse::<RewardMode>()?;
            set.push(("env.reward.mode".into(), "--mode"));
        }
        if let Some(m) = &self.action_mode {
            cfg.env.action_mode = match m.as_str() {
                "residual" => vg_env::ActionMode::Residual,
                "velocity" => vg_env::ActionMode::Velocity,
                other => bail!("--action-mode: expected residual or velocity, got {other:?}"),
            };
            set.push(("env.action-mode".into(), "--action-mode"));
        }
        if let Some(a) = self.agents {
            cfg.agents = a;
            set.push(("agents".into(), "--agents"));
        }
        if let Some(s) = self.steps {
            cfg.ppo.total_timesteps = s;
            set.push(("ppo.total-timesteps".into(), "--steps"));
        }
        if let Some(s) = self.seed {
            cfg.seed = s;
            set.push(("seed".into(), "--seed"));
        }
        cfg.validate()?;
        Ok((cfg, set))
    }
}

/// Arguments of `vgrasp train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Reference motion (default: the bundled sphere grasp).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// The settings.
    #[command(flatten)]
    pub settings: SettingsArgs,
    /// Run folder.
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
    /// Continue the run in `--out` from its checkpoint.json, with its config.toml (other
    /// settings options are refused). The envs start new episodes.
    #[arg(long)]
    pub resume: bool,
    /// After training, evaluate the policy on one episode per object (the middle of the
    /// λ range, deterministic) and record them to this MCAP file (opens in Foxglove).
    #[arg(long, value_name = "OUT.mcap")]
    pub record: Option<PathBuf>,
    /// `recorded`: the object sits where the recorded grasp held it (the reference's object
    /// track, `vgrasp reconstruct --object-track`), scaled to this hand, instead of at the
    /// reference grasp's fingertip centroid. It sets `env.object.centre`, which the run keeps.
    #[arg(long, value_parser = ["recorded"], conflicts_with = "resume")]
    pub object_at: Option<String>,
    /// The object is the recorded one: the mesh beside the reference's object track, at its
    /// recorded pose, scaled with the hand (implies --object-at recorded).
    #[arg(long, conflicts_with = "resume")]
    pub object_from_track: bool,
}

/// `--object-at recorded` and `--object-from-track` ([`vg_train::reference::place_recorded_object`]),
/// saying where the object went and how far the recorded fingertips were from its surface.
fn place_recorded_object(
    cfg: &mut RunConfig,
    reference: &Reference,
    spec: &vg_hand::HandSpec,
    mesh: bool,
) -> Result<()> {
    let placed = vg_train::reference::place_recorded_object(&mut cfg.env, reference, spec, mesh)?;
    let c = placed.centre;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "the object sits where the recording held it: ({:.3}, {:.3}, {:.3}) m in the palm frame (the recorded scene scaled by {:.3} to this hand)",
            c[0], c[1], c[2], placed.scale
        );
        if let Some(d) = placed.tip_distances {
            let d: Vec<String> = d.iter().map(|v| format!("{:.1}", 1000.0 * v)).collect();
            eprintln!(
                "the recorded fingertips were {} mm from its surface (thumb to little finger)",
                d.join(", ")
            );
        }
    }
    Ok(())
}

/// Arguments of `vgrasp config show`.
#[derive(Debug, Args)]
pub struct ConfigShowArgs {
    /// Show a run's settings (its config.toml) instead of what a new run would use.
    #[arg(long, conflicts_with_all = ["config", "object", "lambda_range", "hand", "mode", "action_mode", "agents", "steps", "seed"])]
    pub run: Option<PathBuf>,
    /// The settings a new run would use.
    #[command(flatten)]
    pub settings: SettingsArgs,
    /// Print the settings file with every key's documentation instead (what
    /// assets/config/default.toml holds for the defaults).
    #[arg(long)]
    pub documented: bool,
}

/// Runs `vgrasp config show`: the resolved settings as TOML, each key with where its value
/// came from (`default`, the file, or the option).
pub fn config_show(args: &ConfigShowArgs) -> Result<()> {
    let (cfg, flags, file) = match &args.run {
        Some(run) => {
            let (cfg, path) = vg_train::policy::run_settings(run)?;
            (cfg, Vec::new(), Some(path))
        }
        None => {
            let (cfg, flags) = args.settings.resolve()?;
            (cfg, flags, args.settings.config.clone())
        }
    };
    let text = if args.documented {
        cfg.documented_toml(&format!(
            "The run settings{}, with every key's documentation.",
            file.as_ref()
                .map_or(String::new(), |f| format!(" of {}", f.display()))
        ))?
    } else {
        let given: Option<toml::Table> = match &file {
            Some(f) => Some(crate::fsutil::read_toml(f)?),
            None => None,
        };
        let mut given_keys = Vec::new();
        if let Some(t) = &given {
            vg_train::util::leaf_keys(t, "", &mut given_keys);
        }
        let source = |key: &str| -> String {
            // the last option to set a key gave its value
            if let Some((_, flag)) = flags.iter().rev().find(|(k, _)| k == key) {
                format!("flag {flag}")
            } else if given_keys.iter().any(|k| k == key) {
                file.as_ref()
                    .map_or(String::new(), |f| format!("file {}", f.display()))
            } else {
                "default".into()
            }
        };
        let mut out = String::new();
        show_table(&mut out, &toml::Table::try_from(&cfg)?, "", &source);
        out
    };
    #[allow(clippy::print_stdout)]
    {
        print!("{text}");
    }
    Ok(())
}

/// `t`'s keys with their source as a trailing comment, scalars before sub-tables.
fn show_table(out: &mut String, t: &toml::Table, at: &str, source: &dyn Fn(&str) -> String) {
    let dotted = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    for (k, v) in t {
        if !v.is_table() {
            let line = format!("{k} = {v}");
            out.push_str(&format!("{line:<48} # {}\n", source(&dotted(k))));
        }
    }
    for (k, v) in t {
        if let toml::Value::Table(sub) = v {
            out.push_str(&format!("\n[{}]\n", dotted(k)));
            show_table(out, sub, &dotted(k), source);
        }
    }
}

/// The token Ctrl-C stops: the run under way saves its checkpoint and stops after the current
/// update; a second Ctrl-C ends the process at once.
static STOP: Mutex<Option<StopToken>> = Mutex::new(None);

/// A fresh token for a new run, wired to Ctrl-C.
pub(crate) fn ctrl_c_token() -> StopToken {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // A second handler cannot be installed; then Ctrl-C keeps its default (stop at once).
        let _ = ctrlc::set_handler(|| {
            let token = STOP.lock().ok().and_then(|t| t.clone());
            if token.is_none_or(|t| t.stop()) {
                std::process::exit(130);
            }
        });
    });
    let token = StopToken::new();
    *STOP.lock().expect("the Ctrl-C token") = Some(token.clone());
    token
}

/// The progress bar of a training run: steps, SPS, return, Sim, η and the target check.
pub(crate) struct ProgressSink {
    bar: indicatif::ProgressBar,
}

impl ProgressSink {
    /// A bar named `name` over `total` steps (hidden unless `progress`).
    pub(crate) fn new(progress: bool, name: &str, total: u64) -> Self {
        let bar = if progress {
            indicatif::ProgressBar::new(total)
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{name} {{bar:30}} {{pos}}/{{len}} steps, eta {{eta}} {{msg}}"
            ))
            .expect("template"),
        );
        ProgressSink { bar }
    }
}

impl Drop for ProgressSink {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

impl MetricsSink for ProgressSink {
    fn record(&mut self, p: &Progress<'_>) -> Result<()> {
        let m = p.metrics;
        self.bar.set_position(p.global_step);
        let target_msg = p.last_check.map_or(String::new(), |c| {
            format!(
                " | target Sim {:.1}% eta {}{}{}{}",
                100.0 * c.sim,
                c.eta.map_or("– (no grasp)".to_string(), |e| format!(
                    "{:.2}%",
                    100.0 * e
                )),
                c.hold
                    .map_or(String::new(), |h| format!(" hold {:.0}%", 100.0 * h)),
                c.eta_vs_baseline
                    .map_or(String::new(), |r| format!(" eta/baseline {:.2}", r)),
                if p.first_met.is_some() { " (met)" } else { "" }
            )
        });
        self.bar.set_message(format!(
            "SPS {:.0} return {:.2} Sim {:.1}% eta {:.1}%{target_msg}",
            m.get("charts/SPS").unwrap_or(f64::NAN),
            m.get("charts/episodic_return").unwrap_or(f64::NAN),
            100.0 * m.get("eval/sim").unwrap_or(f64::NAN),
            100.0 * m.get("eval/eta").unwrap_or(f64::NAN)
        ));
        Ok(())
    }
}

/// Runs `vgrasp train`.
pub fn train(args: &TrainArgs, progress: bool) -> Result<()> {
    let start = Instant::now();
    let folder = RunFolder::new(&args.out);
    let ckpt_path = folder.checkpoint();
    if let Some(p) = &args.record {
        crate::record::check_output(p)?;
    }
    let mut trainer = if args.resume {
        if args.settings.any_but_steps() {
            bail!(
                "--resume continues {} with its own config.toml: drop the other settings options (--steps may change the budget)",
                args.out.display()
            );
        }
        folder.resume(args.settings.steps, args.reference.as_deref())?
    } else {
        let mut cfg = args.settings.resolve()?.0;
        let reference = Reference::read_or_bundled(args.reference.as_deref())?;
        let spec = hand_spec(&cfg.hand)?;
        if args.object_at.is_some() || args.object_from_track {
            place_recorded_object(&mut cfg, &reference, &spec, args.object_from_track)?;
        }
        folder.start(cfg, &spec, reference)?
    };
    let no_target_note = trainer.no_target_reason();
    #[allow(clippy::print_stderr)]
    if let Some(n) = &no_target_note {
        eprintln!("{n}");
    }
    let cfg = trainer.config().clone();
    let mut bar = ProgressSink::new(progress, "train", cfg.ppo.total_timesteps);
    bar.bar.set_position(trainer.global_step());
    let report = folder.train(&mut trainer, &mut bar, &ctrl_c_token())?;
    drop(bar);
    if report.stopped {
        return Err(Interrupted(format!(
            "interrupted at {} steps; checkpoint saved to {}; continue with: vgrasp train --out {} --resume",
            report.global_step,
            ckpt_path.display(),
            args.out.display()
        ))
        .into());
    }
    if let Some(path) = &args.record {
        let driver = vg_train::Driver::Policy {
            policy: trainer.policy(),
        };
        let [lo, hi] = cfg.env.object.lambda_range;
        let mut runs = Vec::new();
        for &kind in &cfg.env.object.kinds {
            let case = EvalCase {
                env: &cfg.env,
                hand: &cfg.hand,
                reference: &trainer.reference().motion,
                sizes: &trainer.reference().sizes,
                kind,
                lambda: 0.5 * (lo + hi),
                jitter: 0.0,
                episodes: 1,
                seed: cfg.seed,
            };
            let label = args.out.display().to_string();
            runs.extend(evaluate(&case, &driver, &label, true)?.1);
        }
        let episodes: Vec<_> = runs.iter().map(crate::record::episode).collect();
        let s = crate::record::write_mcap(path, &episodes)?;
        #[allow(clippy::print_stderr)]
        {
            eprintln!(
                "recorded {} evaluation episodes ({} frames) to {}",
                s.episodes,
                s.frames,
                path.display()
            );
        }
    }
    let target = &cfg.target;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "trained {} steps ({} this session) in {:.1} s; wrote {}/policy.json, checkpoint.json, metrics.csv, curves.png, config.toml, reference.json, hand.toml",
            report.global_step,
            report.session_steps,
            start.elapsed().as_secs_f64(),
            args.out.display()
        );
        match (report.first_met, report.last_check) {
            (Some((step, secs)), _) => eprintln!(
                "target ({}) first met at step {step}, {secs:.1} s into this session's training",
                target.describe()
            ),
            (None, Some(c)) => eprintln!(
                "target ({}) not met; the last check gave Sim {:.2}%, η {}{}{}",
                target.describe(),
                100.0 * c.sim,
                c.eta.map_or(
                    "– (the five tips were never all in contact)".to_string(),
                    |e| { format!("{:.2}%", 100.0 * e) }
                ),
                c.hold.map_or(String::new(), |h| format!(
                    ", validation hold {:.1}%",
                    100.0 * h
                )),
                c.eta_vs_baseline.map_or(String::new(), |r| format!(
                    ", validation η {:.2} of the baseline's",
                    r
                ))
            ),
            (None, None) => {
                if let Some(n) = &no_target_note {
                    eprintln!("{n}");
                }
            }
        }
        if let (true, Some(b)) = (target.keep_best && !report.stopped, report.best_check) {
            eprintln!(
                "kept the policy of the best check (target.keep-best), at step {}: validation \
                 hold {}, η {} of the baseline's{}; the last iteration's is policy-last.json",
                b.step,
                b.hold
                    .map_or("–".to_string(), |h| format!("{:.1}%", 100.0 * h)),
                b.eta_vs_baseline
                    .map_or("–".to_string(), |r| format!("{r:.2}")),
                if b.met { " (target met)" } else { "" }
            );
        }
    }
    Ok(())
}

/// Arguments of `vgrasp eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The policy and the episodes.
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// Reference motion (default: the one the policy was trained on: the run's copy, or the
    /// bundled sphere grasp for the bundled policy). Another one than the policy's is refused
    /// unless --allow-other-reference.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Play the policy on a --reference other than the one it was trained on (the output says
    /// so).
    #[arg(long)]
    pub allow_other_reference: bool,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also record every evaluated episode to this MCAP file (opens in Foxglove).
    #[arg(long, value_name = "OUT.mcap")]
    pub record: Option<PathBuf>,
    /// Evaluate no policy: the reference played through the physics by its feedforward alone
    /// (the `residual` action mode with zero actions), a baseline for what learning adds.
    #[arg(long, conflicts_with_all = ["run", "policy"])]
    pub baseline: bool,
    /// Also evaluate the no-learning baseline (the reference feedforward, as `--baseline`) on
    /// the same episodes, and report it beside the policy with the difference.
    #[arg(long, conflicts_with = "baseline")]
    pub compare_baseline: bool,
}

/// The policy and the episode(s) a command plays, with one set of defaults: shared by `eval`,
/// `render` and `export`. Unset, the hand is the policy's (its run's).
#[derive(Debug, Clone, Args)]
pub struct EpisodeArgs {
    /// A run folder (its policy.json, config.toml and the reference and hand it learnt with).
    #[arg(long, conflicts_with = "policy")]
    pub run: Option<PathBuf>,
    /// A policy file (default: the bundled policy; `export` with neither --run nor --policy
    /// exports the reference motion alone).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Object: sphere, cube, cylinder or a mesh file (.obj, .stl, .ply, .glb, .gltf).
    #[arg(long, default_value = "sphere")]
    pub object: String,
    /// A mesh object's options.
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// Size factor λ (> 0).
    #[arg(long, default_value_t = 0.75, allow_negative_numbers = true)]
    pub lambda: f64,
    /// Hand: normal, long, short, irregular, or a spec TOML (default: the policy's).
    #[arg(long)]
    pub hand: Option<String>,
    /// Seed of the (first) episode; the others follow.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Each episode moves the object from its placement by up to this much along each axis, m
    /// (so the episodes differ; 0 makes them identical). With the same settings and seed,
    /// `render` and `export` play the episode `eval --episodes 1` evaluates.
    #[arg(long, default_value_t = 0.005)]
    pub jitter: f64,
}

impl EpisodeArgs {
    /// The one episode these options ask for (render and export show it): the one `vgrasp eval
    /// --episodes 1` runs with the same settings.
    pub fn one_episode<'a>(
        &self,
        env: &'a vg_env::EnvConfig,
        hand: &'a str,
        reference: &'a vg_train::Reference,
        kind: ObjectKind,
    ) -> EvalCase<'a> {
        EvalCase {
            env,
            hand,
            reference: &reference.motion,
            sizes: &reference.sizes,
            kind,
            lambda: self.lambda,
            jitter: self.jitter,
            episodes: 1,
            seed: self.seed,
        }
    }
}

/// A mesh `--object`'s options (they also change a mesh the settings file names).
#[derive(Debug, Clone, Default, Args)]
pub struct MeshArgs {
    /// A mesh object's units: metres per file unit (default 1; the ManipNet meshes'
    /// decimetres: 0.1).
    #[arg(long)]
    pub object_scale: Option<f64>,
    /// A mesh object's density, kg/m³ (default 400): its mass is this times its volume.
    #[arg(long)]
    pub object_density: Option<f64>,
    /// A mesh object's rotation into the palm frame, degrees about the palm's X, Y and Z:
    /// `rx,ry,rz`.
    #[arg(
        long,
        value_delimiter = ',',
        num_args = 3,
        allow_negative_numbers = true
    )]
    pub object_orientation: Option<Vec<f64>>,
    /// An open or non-manifold mesh: refuse (default) or hull (its convex hull stands in for
    /// collision and mass).
    #[arg(long)]
    pub object_open: Option<String>,
}

impl MeshArgs {
    /// The options, checked.
    pub fn options(&self) -> Result<vg_train::MeshOptions> {
        Ok(vg_train::MeshOptions {
            scale: self.object_scale,
            density: self.object_density,
            orientation: self.object_orientation.as_ref().map(|v| [v[0], v[1], v[2]]),
            open: match self.object_open.as_deref() {
                None => None,
                Some("refuse") => Some(vg_mesh::OpenMesh::Refuse),
                Some("hull") => Some(vg_mesh::OpenMesh::Hull),
                Some(v) => bail!("--object-open: expected refuse or hull, got {v:?}"),
            },
        })
    }

    /// Applies the options to `object`'s mesh; an option without a mesh is an error.
    pub fn apply(&self, object: &mut vg_env::ObjectConfig) -> Result<()> {
        self.options()?.apply(object)
    }
}

/// `--object` of one evaluated case ([`vg_train::object_kind`]).
pub fn object_kind(arg: &str, mesh: &MeshArgs, env: &mut vg_env::EnvConfig) -> Result<ObjectKind> {
    vg_train::object_kind(arg, &mesh.options()?, env)
}

/// One line of an evaluation's means.
fn summary_line(s: &EvalSummary) -> String {
    format!(
        "Sim {:.2} ± {:.2} %, eta {}, grasp rate {:.0} %, hold {:.0} %{}, displacement {:.1} mm, penetration {:.2} mm{}",
        100.0 * s.sim,
        100.0 * s.sim_std,
        s.eta_pm("%", "– (no episode grasped)"),
        100.0 * s.grasp_rate,
        100.0 * s.hold_success,
        hold_note(s),
        1000.0 * s.hold_displacement_m,
        s.max_penetration_mm,
        s.tip_arrival_spread_steps
            .map_or(String::new(), |d| format!(
                ", tips arrive over {d:.1} steps"
            ))
    )
}

/// How the hold was measured, when it is not the default (training solver).
pub fn hold_note(s: &EvalSummary) -> String {
    if s.hold_at_training_solver {
        String::new()
    } else {
        format!(
            " (at the {}x{} hold solver, not the training settings)",
            s.hold_solver[0], s.hold_solver[1]
        )
    }
}

/// Prints an evaluation as a table.
#[allow(clippy::print_stdout)]
pub fn print_summary(s: &EvalSummary) {
    println!(
        "policy {}  object {}  lambda {}  hand {}",
        s.policy, s.object, s.lambda, s.hand
    );
    if let (Some(r), Some(d)) = (&s.reference, &s.reference_sha256) {
        println!(
            "reference {r} (sha256 {}){}",
            vg_train::reference::short(d),
            if s.other_reference {
                ", NOT the one the policy was trained on"
            } else {
                ""
            }
        );
    }
    println!(
        "{:>3} {:>7} {:>7} {:>10} {:>9} {:>6} {:>10} {:>8}",
        "ep", "Sim %", "eta %", "first-tip", "all-tips", "hold", "disp mm", "pen mm"
    );
    for (i, e) in s.per_episode.iter().enumerate() {
        let tips = e
            .all_tips_step
            .map_or("never".to_string(), |s| s.to_string());
        let first = e
            .tip_first_contact_step
            .iter()
            .flatten()
            .min()
            .map_or("never".to_string(), |s| s.to_string());
        println!(
            "{i:>3} {:>7.2} {:>7} {first:>10} {tips:>9} {:>6} {:>10.1} {:>8.2}",
            100.0 * e.sim,
            eta_cell(e.eta),
            if e.hold_success { "yes" } else { "no" },
            1000.0 * e.hold_displacement_m,
            e.max_penetration_mm
        );
    }
    println!("mean {}", summary_line(s));
    println!(
        "(η only where all five tips were in contact at once, read at all-tips; first-tip: the first step any tip touched; hold: within {} mm of the palm and under {} cm/s after {} s)",
        1000.0 * vg_env::HOLD_MAX_DISPLACEMENT,
        100.0 * vg_env::HOLD_MAX_SPEED,
        s.hold_seconds
    );
    if let (Some(b), Some(d)) = (&s.baseline, &s.vs_baseline) {
        println!("baseline {}", summary_line(b));
        println!(
            "policy - baseline: Sim {:+.2} points, eta {}, grasp rate {:+.0} points, hold {:+.0} points",
            100.0 * d.sim,
            d.eta.map_or_else(
                || "– (one side never grasped)".to_string(),
                |e| format!("{:+.2} points", 100.0 * e)
            ),
            100.0 * d.grasp_rate,
            100.0 * d.hold_success
        );
    }
}

/// Runs `vgrasp eval`.
pub fn eval(args: &EvalArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let loaded =
        vg_train::load_policy(args.episode.run.as_deref(), args.episode.policy.as_deref())?;
    let mut cfg = loaded.config.clone();
    if args.baseline {
        cfg.env = baseline_env(&cfg.env);
    }
    // the baseline plays no policy: any reference goes
    let chosen = loaded.reference(
        args.reference.as_deref(),
        args.allow_other_reference || args.baseline,
    )?;
    let other = chosen.other && !args.baseline;
    if other {
        log::warn!(
            "playing {} on {}, not the reference it was trained on",
            loaded.path.display(),
            chosen.reference.path.display()
        );
    }
    let (reference, sizes) = (&chosen.reference.motion, chosen.reference.sizes.as_slice());
    let hand = args
        .episode
        .hand
        .clone()
        .unwrap_or_else(|| cfg.hand.clone());
    let kind = object_kind(&args.episode.object, &args.episode.mesh, &mut cfg.env)?;
    let driver = if args.baseline {
        vg_train::episode::Driver::Zero
    } else {
        loaded.driver()
    };
    if let Some(p) = &args.record {
        crate::record::check_output(p)?;
    }
    let label = if args.baseline {
        BASELINE_LABEL.to_string()
    } else if other {
        format!(
            "{} (on another reference than its own)",
            loaded.path.display()
        )
    } else {
        loaded.path.display().to_string()
    };
    let case = EvalCase {
        env: &cfg.env,
        hand: &hand,
        reference,
        sizes,
        kind,
        lambda: args.episode.lambda,
        jitter: args.episode.jitter,
        episodes: args.episodes,
        seed: args.episode.seed,
    };
    let (mut summary, recorded) = evaluate(&case, &driver, &label, args.record.is_some())?;
    if args.compare_baseline {
        let env = baseline_env(&cfg.env);
        let base_case = EvalCase { env: &env, ..case };
        let (base, _) = evaluate(
            &base_case,
            &vg_train::episode::Driver::Zero,
            BASELINE_LABEL,
            false,
        )?;
        summary = summary.with_baseline(base);
    }
    summary.reference = Some(chosen.reference.path.display().to_string());
    summary.reference_sha256 = Some(chosen.reference.sha256.clone());
    summary.other_reference = other;
    if let Some(p) = &args.record {
        let episodes: Vec<_> = recorded.iter().map(crate::record::episode).collect();
        let s = crate::record::write_mcap(p, &episodes)?;
        #[allow(clippy::print_stderr)]
        {
            eprintln!(
                "recorded {} episodes, {} frames, {:.1} s to {}",
                s.episodes,
                s.frames,
                s.end_s,
                p.display()
            );
        }
    }
    #[allow(clippy::print_stdout)]
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}
