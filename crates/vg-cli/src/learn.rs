//! `vgrasp train` and `vgrasp eval`: vg-env's pool adapted to vg-ppo's `VecEnv`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::{Deserialize, Serialize};
use vg_env::reward::REWARD_TERM_NAMES;
use vg_env::{EnvConfig, EnvPool, EpisodeInfo, GraspEnv, ObjectKind, RewardMode};
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;
use vg_hand::{HandSpec, Morphology};
use vg_ppo::{EnvDims, Ppo, PpoConfig, StepBatch, VecEnv};

use crate::fsutil::{read_toml, write_atomic};

/// The bundled reference motion (made by `vgrasp reconstruct`, see assets/README.md).
pub const DEFAULT_REFERENCE: &str = "assets/reference/sphere.json";

/// The bundled default training settings.
pub const DEFAULT_CONFIG: &str = "assets/config/default.toml";

/// One training run's settings (`--config`, written to `config.toml` in the run folder).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RunConfig {
    /// Root seed. Default 1.
    pub seed: u64,
    /// Number of parallel environments. Default 64.
    pub agents: usize,
    /// Worker threads of the env pool (0: all cores). Default 0.
    pub threads: usize,
    /// Hand morphology: normal, long, short, irregular. Default normal.
    pub hand: String,
    /// The environment.
    pub env: EnvConfig,
    /// The learner.
    pub ppo: PpoConfig,
    /// The target check during training.
    pub target: TargetConfig,
}

/// The target check during training (`[target]` in a run config): every `every` PPO iterations
/// the deterministic policy plays one episode of `object` at `lambda` with no placement noise
/// (the paper's evaluation), and metrics.csv gets `target/sim`, `target/eta` and `target/met`
/// (not a number between checks). The first check that meets both thresholds gives the time to
/// target, printed at the end of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TargetConfig {
    /// PPO iterations between checks (the last iteration is always checked); 0 turns the check
    /// off. Default 5.
    pub every: u64,
    /// Object. Default `sphere`.
    pub object: ObjectKind,
    /// Size factor. Default 0.75.
    pub lambda: f64,
    /// Sim to reach, a fraction. Default 0.86 (the sphere target).
    pub sim: f64,
    /// η to stay at or below, a fraction. Default 0.015 (the sphere target).
    pub eta: f64,
    /// sha256 of the reference motion these thresholds are set for: training on another
    /// reference checks no target (and says so). Unset: the thresholds apply to any reference.
    /// The bundled settings set it to the bundled sphere grasp's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_sha256: Option<String>,
}

impl Default for TargetConfig {
    fn default() -> Self {
        TargetConfig {
            every: 5,
            object: ObjectKind::Sphere,
            lambda: 0.75,
            sim: 0.86,
            eta: 0.015,
            reference_sha256: None,
        }
    }
}

impl TargetConfig {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            bail!("target.lambda: must be > 0, got {}", self.lambda);
        }
        if !(0.0..=1.0).contains(&self.sim) {
            bail!("target.sim: must be a fraction in [0, 1], got {}", self.sim);
        }
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            bail!("target.eta: must be >= 0, got {}", self.eta);
        }
        Ok(())
    }

    /// Whether these thresholds are set for the reference with digest `sha256`.
    pub fn applies_to(&self, sha256: &str) -> bool {
        self.reference_sha256.as_deref().is_none_or(|d| d == sha256)
    }

    /// `Sim ≥ sim` and `η ≤ eta`; never met without a grasp (`eta` is `None` when the five
    /// tips were never all in contact).
    pub fn met(&self, sim: f64, eta: Option<f64>) -> bool {
        sim >= self.sim && eta.is_some_and(|e| e <= self.eta)
    }

    /// One line naming the case and the thresholds.
    pub fn describe(&self) -> String {
        // percentages rounded past float noise (0.07 prints 7, not 7.000000000000001)
        let pct = |v: f64| (v * 1e8).round() / 1e6;
        format!(
            "{} λ {}, no placement noise: Sim ≥ {}%, η ≤ {}%",
            self.object.name(),
            self.lambda,
            pct(self.sim),
            pct(self.eta)
        )
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            seed: 1,
            agents: 64,
            threads: 0,
            hand: "normal".into(),
            env: EnvConfig::default(),
            ppo: PpoConfig {
                num_steps: 90,
                total_timesteps: 1_000_000,
                ..PpoConfig::default()
            },
            target: TargetConfig::default(),
        }
    }
}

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

pub fn hand_spec(name: &str) -> Result<HandSpec> {
    if name.ends_with(".toml") {
        return HandSpec::from_toml_file(name).map_err(|e| anyhow::anyhow!("{name}: {e}"));
    }
    Ok(name
        .parse::<Morphology>()
        .map_err(|e| anyhow::anyhow!("--hand: {e}"))?
        .spec())
}

/// Reads a reference motion file (`vgrasp reconstruct`'s output).
pub fn load_reference(path: &Path) -> Result<Motion> {
    let r = ReferenceFile::read(path)?;
    Ok(r.motion(path)?)
}

/// vg-env's pool as a vg-ppo environment: actions in [-1, 1] scale as
/// [`vg_env::EnvConfig::scale_actions`] says (the scaling evaluation uses too).
pub struct PoolEnv {
    pool: EnvPool,
    env: EnvConfig,
    actions: Vec<f32>,
    names: Vec<String>,
    /// Episodes finished since the last drain.
    pub finished: Vec<EpisodeInfo>,
}

impl PoolEnv {
    /// Wraps a pool of environments with the settings `env`.
    pub fn new(pool: EnvPool, env: &EnvConfig) -> Self {
        let n = pool.len() * pool.act_dim();
        PoolEnv {
            pool,
            env: env.clone(),
            actions: vec![0.0; n],
            names: REWARD_TERM_NAMES
                .iter()
                .map(|t| format!("reward/{t}"))
                .collect(),
            finished: Vec::new(),
        }
    }
}

impl VecEnv for PoolEnv {
    fn num_envs(&self) -> usize {
        self.pool.len()
    }
    fn obs_dim(&self) -> usize {
        self.pool.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.pool.act_dim()
    }
    fn scalar_names(&self) -> &[String] {
        &self.names
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), vg_ppo::EnvError> {
        obs.copy_from_slice(self.pool.reset(seed));
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), vg_ppo::EnvError> {
        self.env.scale_actions(actions, &mut self.actions);
        self.pool.step(&self.actions)?;
        out.obs.copy_from_slice(&self.pool.obs);
        out.final_obs.copy_from_slice(&self.pool.final_obs);
        out.rewards.copy_from_slice(&self.pool.rewards);
        out.terminated.copy_from_slice(&self.pool.terminated);
        out.truncated.copy_from_slice(&self.pool.truncated);
        out.episodes.clear();
        out.scalars.iter_mut().for_each(|s| *s = 0.0);
        let n = self.pool.len() as f64;
        for (i, info) in self.pool.infos.iter().enumerate() {
            for (s, v) in out.scalars.iter_mut().zip(info.reward.values()) {
                *s += v / n;
            }
            if let Some(ep) = info.episode {
                out.episodes.push(vg_ppo::EpisodeInfo {
                    env: i,
                    episode_return: ep.episode_return,
                    length: ep.length as u64,
                });
                self.finished.push(ep);
            }
        }
        Ok(())
    }
}

/// Arguments of `vgrasp train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Reference motion (default: the bundled sphere grasp).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Object: sphere, cube or cylinder; several, comma-separated, are sampled uniformly at
    /// each reset.
    #[arg(long, value_delimiter = ',')]
    pub object: Option<Vec<String>>,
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
    /// Settings file (TOML: seed, agents, hand, `[env]`, `[ppo]`; default: the bundled
    /// assets/config/default.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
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
}

fn resolve(args: &TrainArgs) -> Result<RunConfig> {
    let path = args.config.clone().unwrap_or_else(|| asset(DEFAULT_CONFIG));
    let mut cfg = read_toml::<RunConfig>(&path)?;
    if let Some(o) = &args.object {
        cfg.env.object.kinds = o
            .iter()
            .map(|k| k.parse::<ObjectKind>())
            .collect::<Result<_, _>>()?;
    }
    if let Some(r) = &args.lambda_range {
        cfg.env.object.lambda_range = [r[0], r[1]];
    }
    if let Some(h) = &args.hand {
        cfg.hand = h.clone();
    }
    if let Some(m) = &args.mode {
        cfg.env.reward.mode = m.parse::<RewardMode>()?;
    }
    if let Some(m) = &args.action_mode {
        cfg.env.action_mode = match m.as_str() {
            "residual" => vg_env::ActionMode::Residual,
            "velocity" => vg_env::ActionMode::Velocity,
            other => bail!("--action-mode: expected residual or velocity, got {other:?}"),
        };
    }
    if let Some(a) = args.agents {
        cfg.agents = a;
    }
    if let Some(s) = args.steps {
        cfg.ppo.total_timesteps = s;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    cfg.env.validate()?;
    cfg.ppo
        .validate()
        .map_err(|e| anyhow::anyhow!("ppo: {e}"))?;
    cfg.target.validate()?;
    if cfg.agents == 0 {
        bail!("agents: must be at least 1");
    }
    Ok(cfg)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Set by Ctrl-C: the training loop saves a checkpoint and stops after the current update.
static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn install_ctrl_c() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // A second handler cannot be installed; then Ctrl-C keeps its default (stop at once).
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, std::sync::atomic::Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    });
}

/// The metrics one `metrics.csv` row holds, by cleanrl's names.
pub(crate) fn read_metrics(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .with_context(|| format!("{}: empty", path.display()))?
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let row: Vec<f64> = l
            .split(',')
            .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if row.len() != header.len() {
            bail!(
                "{}:{}: {} values, the header has {}",
                path.display(),
                i + 2,
                row.len(),
                header.len()
            );
        }
        rows.push(row);
    }
    Ok((header, rows))
}

/// Draws learning curves (return, Sim, η against env steps; the paper's Fig. 9) of one or more
/// runs into `out` (PNG or SVG), atomically.
pub fn plot_curves(runs: &[(String, PathBuf)], title: &str, out: &Path) -> Result<()> {
    use crate::plot::{Curve, PALETTE, Panel, plot_panels};
    let cols = [
        ("charts/episodic_return", "episodic return", 1.0),
        ("eval/sim", "Sim (%)", 100.0),
        ("eval/eta", "eta (%)", 100.0),
    ];
    let mut panels: Vec<Panel> = cols
        .iter()
        .map(|(_, name, _)| Panel {
            title: (*name).to_string(),
            x_label: "env steps".into(),
            y_label: (*name).to_string(),
            curves: Vec::new(),
            markers: false,
        })
        .collect();
    for (k, (label, dir)) in runs.iter().enumerate() {
        let (header, rows) = read_metrics(&dir.join("metrics.csv"))?;
        let col = |name: &str| header.iter().position(|h| h == name);
        let x = col("charts/global_step")
            .with_context(|| format!("{}: no charts/global_step column", dir.display()))?;
        for (p, (name, _, scale)) in cols.iter().enumerate() {
            let Some(c) = col(name) else { continue };
            panels[p].curves.push(Curve {
                label: label.clone(),
                color: PALETTE[k % PALETTE.len()],
                points: rows.iter().map(|r| (r[x], scale * r[c])).collect(),
            });
        }
    }
    let staged = crate::fsutil::Staged::new(out)?;
    plot_panels(staged.path(), title, &panels)?;
    staged.commit()?;
    Ok(())
}

/// Runs `vgrasp train`.
pub fn train(args: &TrainArgs, progress: bool) -> Result<()> {
    let ckpt_path = args.out.join("checkpoint.json");
    if let Some(p) = &args.record {
        crate::record::check_output(p)?;
    }
    let cfg = if args.resume {
        let given = args.config.is_some()
            || args.object.is_some()
            || args.lambda_range.is_some()
            || args.hand.is_some()
            || args.mode.is_some()
            || args.action_mode.is_some()
            || args.agents.is_some()
            || args.seed.is_some();
        if given {
            bail!(
                "--resume continues {} with its own config.toml: drop the other settings options (--steps may change the budget)",
                args.out.display()
            );
        }
        if !ckpt_path.is_file() {
            bail!("{}: no checkpoint to resume from", ckpt_path.display());
        }
        let mut cfg = read_toml::<RunConfig>(&args.out.join("config.toml"))?;
        if let Some(s) = args.steps {
            cfg.ppo.total_timesteps = s;
        }
        cfg.target.validate()?;
        cfg
    } else {
        resolve(args)?
    };
    let run_copy = args.out.join(crate::provenance::REFERENCE_FILE);
    let reference = if args.resume && run_copy.is_file() {
        // a resumed run continues on its own reference
        let own = crate::provenance::Reference::read(&run_copy)?;
        if let Some(p) = &args.reference {
            let given = crate::provenance::Reference::read(p)?;
            if given.sha256 != own.sha256 {
                bail!(
                    "{}: sha256 {} is not the reference {} was trained on ({}, sha256 {}): --resume continues on its own",
                    p.display(),
                    crate::provenance::short(&given.sha256),
                    args.out.display(),
                    run_copy.display(),
                    crate::provenance::short(&own.sha256)
                );
            }
        }
        own
    } else {
        crate::provenance::Reference::read_or_bundled(args.reference.as_deref())?
    };
    let spec = hand_spec(&cfg.hand)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the run folder", args.out.display()))?;
    write_atomic(
        &args.out.join("config.toml"),
        toml::to_string(&cfg)?.as_bytes(),
    )?;
    // written once the checkpoint (on --resume) is known to be this reference's
    let copy_bytes = (!(args.resume && run_copy.is_file())).then(|| reference.bytes.clone());
    write_atomic(
        &args.out.join(crate::provenance::HAND_FILE),
        toml::to_string(&spec)?.as_bytes(),
    )?;
    let meta = crate::provenance::PolicyMeta {
        reference_sha256: reference.sha256.clone(),
        reference_source: crate::fsutil::relative_to_cwd(&reference.path),
        hand: cfg.hand.clone(),
        env: cfg.env.clone(),
    };
    let target_on = cfg.target.every > 0 && cfg.target.applies_to(&reference.sha256);
    let no_target_note = (!target_on && cfg.target.every > 0).then(|| {
        format!(
            "no target is set for this reference ({}, sha256 {}): the settings' [target] is for the reference with sha256 {}; add reference-sha256 = \"{}\" and its thresholds under [target] to check one",
            reference.path.display(),
            crate::provenance::short(&reference.sha256),
            crate::provenance::short(cfg.target.reference_sha256.as_deref().unwrap_or("")),
            reference.sha256
        )
    });
    #[allow(clippy::print_stderr)]
    if let Some(n) = &no_target_note {
        eprintln!("{n}");
    }
    let reference = &reference.motion;
    let pool = EnvPool::new(cfg.agents, cfg.threads, &cfg.env, &spec, reference)?;
    let mut env = PoolEnv::new(pool, &cfg.env);
    let mut ppo = if args.resume {
        // the budget may have been changed with --steps; everything else must agree
        Ppo::load_with_config(&ckpt_path, EnvDims::of(&env), cfg.seed, cfg.ppo.clone()).map_err(
            |e| match e {
                vg_ppo::PpoError::Config {
                    field: "config", ..
                } => anyhow::anyhow!(
                    "{}: its [ppo] settings differ from {}/config.toml",
                    ckpt_path.display(),
                    args.out.display()
                ),
                e => anyhow::anyhow!("{}: {e}", ckpt_path.display()),
            },
        )?
    } else {
        Ppo::new(cfg.ppo.clone(), EnvDims::of(&env), cfg.seed)?
    };
    if args.resume {
        // the checkpoint records the reference it was trained on: continue on that one only
        let recorded = crate::provenance::PolicyMeta::of(ppo.policy(), &ckpt_path)?;
        match recorded {
            Some(m) if m.reference_sha256 != meta.reference_sha256 => bail!(
                "{}: trained on the reference with sha256 {}, not {} (sha256 {}): --resume continues on its own; give it with --reference",
                ckpt_path.display(),
                crate::provenance::short(&m.reference_sha256),
                meta.reference_source,
                crate::provenance::short(&meta.reference_sha256)
            ),
            Some(_) => {}
            None => log::warn!(
                "{}: records no reference (written before checkpoints did); continuing on {}",
                ckpt_path.display(),
                meta.reference_source
            ),
        }
    }
    if let Some(bytes) = &copy_bytes {
        write_atomic(&run_copy, bytes)?;
    }
    ppo.set_metadata(Some(meta.to_value()?));
    let total = cfg.ppo.total_timesteps;
    let bar = if progress {
        indicatif::ProgressBar::new(total)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "train {bar:30} {pos}/{len} steps, eta {eta} {msg}",
        )
        .expect("template"),
    );
    bar.set_position(ppo.global_step());
    let csv_path = args.out.join("metrics.csv");
    let resuming_csv = args.resume && csv_path.is_file();
    // a resumed run keeps its file's columns (a run from an older vgrasp may lack some that
    // are logged now, or have some that are not: those get NaN)
    let mut header: Option<Vec<String>> = if resuming_csv {
        Some(read_metrics(&csv_path)?.0)
    } else {
        None
    };
    let mut csv = std::fs::OpenOptions::new()
        .create(true)
        .append(resuming_csv)
        .write(true)
        .truncate(!resuming_csv)
        .open(&csv_path)
        .with_context(|| format!("{}: cannot write", csv_path.display()))?;
    install_ctrl_c();
    INTERRUPTED.store(false, std::sync::atomic::Ordering::SeqCst);
    let start = Instant::now();
    let first_step = ppo.global_step();
    let mut interrupted = false;
    let target = &cfg.target;
    let target_case = EvalCase {
        env: &cfg.env,
        hand: &cfg.hand,
        reference,
        kind: target.object,
        lambda: target.lambda,
        jitter: 0.0,
        episodes: 1,
        seed: cfg.seed,
    };
    // (step, this session's seconds) of the first check that met the target; the last check
    let mut reached: Option<(u64, f64)> = None;
    let mut last_check: Option<(f64, Option<f64>)> = None;
    while !ppo.is_finished() {
        let mut m = ppo.iterate(&mut env)?;
        let eps = std::mem::take(&mut env.finished);
        m.push("eval/sim", mean(eps.iter().map(|e| e.sim)));
        // η over the episodes that grasped (all five tips in contact at once); NaN when none did
        m.push(
            "eval/eta",
            mean(eps.iter().filter_map(|e| e.eta.map(|e| e.value))),
        );
        m.push(
            "eval/grasp_rate",
            mean(eps.iter().map(|e| f64::from(u8::from(e.eta.is_some())))),
        );
        m.push(
            "charts/blowups",
            eps.iter().filter(|e| e.blew_up).count() as f64,
        );
        let check = target_on && (ppo.iteration() % target.every == 0 || ppo.is_finished());
        let (t_sim, t_eta, t_met) = if check {
            let driver = crate::episode::Driver::Policy {
                policy: ppo.policy(),
            };
            let (s, _) = evaluate(&target_case, &driver, "target", false)?;
            let met = target.met(s.sim, s.eta);
            last_check = Some((s.sim, s.eta));
            if met && reached.is_none() {
                reached = Some((ppo.global_step(), start.elapsed().as_secs_f64()));
            }
            (s.sim, s.eta.unwrap_or(f64::NAN), f64::from(u8::from(met)))
        } else {
            (f64::NAN, f64::NAN, f64::NAN)
        };
        m.push("target/sim", t_sim);
        m.push("target/eta", t_eta);
        m.push("target/met", t_met);
        let columns = match &header {
            Some(h) => h,
            None => {
                let names: Vec<String> = m.iter().map(|(k, _)| k.to_string()).collect();
                writeln!(csv, "{}", names.join(","))?;
                header.insert(names)
            }
        };
        let vals: Vec<String> = columns
            .iter()
            .map(|c| format!("{}", m.get(c).unwrap_or(f64::NAN)))
            .collect();
        writeln!(csv, "{}", vals.join(","))?;
        csv.flush()?;
        bar.set_position(ppo.global_step());
        let target_msg = last_check.map_or(String::new(), |(s, e)| {
            format!(
                " | target Sim {:.1}% eta {}{}",
                100.0 * s,
                e.map_or("– (no grasp)".to_string(), |e| format!(
                    "{:.2}%",
                    100.0 * e
                )),
                if reached.is_some() { " (met)" } else { "" }
            )
        });
        bar.set_message(format!(
            "SPS {:.0} return {:.2} Sim {:.1}% eta {:.1}%{target_msg}",
            m.get("charts/SPS").unwrap_or(f64::NAN),
            m.get("charts/episodic_return").unwrap_or(f64::NAN),
            100.0 * m.get("eval/sim").unwrap_or(f64::NAN),
            100.0 * m.get("eval/eta").unwrap_or(f64::NAN)
        ));
        ppo.save(&ckpt_path)?;
        if INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) {
            interrupted = true;
            break;
        }
    }
    bar.finish_and_clear();
    let curves = args.out.join("curves.png");
    let name = args
        .out
        .file_name()
        .map_or_else(|| "run".to_string(), |n| n.to_string_lossy().into_owned());
    plot_curves(
        &[(name.clone(), args.out.clone())],
        &format!("training: {name}"),
        &curves,
    )?;
    #[allow(clippy::print_stderr)]
    if interrupted {
        eprintln!(
            "interrupted at {} steps; checkpoint saved to {}; continue with: vgrasp train --out {} --resume",
            ppo.global_step(),
            ckpt_path.display(),
            args.out.display()
        );
        std::process::exit(130);
    }
    ppo.save(args.out.join("policy.json"))?;
    if let Some(path) = &args.record {
        let policy = vg_ppo::Policy::load_for(
            args.out.join("policy.json"),
            cfg.env.obs_dim(),
            cfg.env.act_dim(),
        )?;
        let driver = crate::episode::Driver::Policy { policy: &policy };
        let [lo, hi] = cfg.env.object.lambda_range;
        let mut runs = Vec::new();
        for &kind in &cfg.env.object.kinds {
            let case = EvalCase {
                env: &cfg.env,
                hand: &cfg.hand,
                reference,
                kind,
                lambda: 0.5 * (lo + hi),
                jitter: 0.0,
                episodes: 1,
                seed: cfg.seed,
            };
            let label = args.out.display().to_string();
            runs.extend(evaluate(&case, &driver, &label, true)?.1);
        }
        let episodes: Vec<_> = runs
            .iter()
            .map(crate::record::RecordedEpisode::from)
            .collect();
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
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "trained {} steps ({} this session) in {:.1} s; wrote {}/policy.json, checkpoint.json, metrics.csv, curves.png, config.toml, reference.json, hand.toml",
            ppo.global_step(),
            ppo.global_step() - first_step,
            start.elapsed().as_secs_f64(),
            args.out.display()
        );
        match (reached, last_check) {
            (Some((step, secs)), _) => eprintln!(
                "target ({}) first met at step {step}, {secs:.1} s into this session's training",
                target.describe()
            ),
            (None, Some((sim, eta))) => eprintln!(
                "target ({}) not met; the last check gave Sim {:.2}%, η {}",
                target.describe(),
                100.0 * sim,
                eta.map_or(
                    "– (the five tips were never all in contact)".to_string(),
                    |e| { format!("{:.2}%", 100.0 * e) }
                )
            ),
            (None, None) => {
                if let Some(n) = &no_target_note {
                    eprintln!("{n}");
                }
            }
        }
    }
    Ok(())
}

/// Arguments of `vgrasp eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A run folder (its policy.json and config.toml).
    #[arg(long, conflicts_with = "policy")]
    pub run: Option<PathBuf>,
    /// A policy file.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Reference motion (default: the one the policy was trained on: the run's copy, or the
    /// bundled sphere grasp for the bundled policy). Another one than the policy's is refused
    /// unless --allow-other-reference.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Play the policy on a --reference other than the one it was trained on (the output says
    /// so).
    #[arg(long)]
    pub allow_other_reference: bool,
    /// Object: sphere, cube or cylinder.
    #[arg(long, default_value = "sphere")]
    pub object: String,
    /// Size factor λ.
    #[arg(long, default_value_t = 0.75)]
    pub lambda: f64,
    /// Hand: normal, long, short, irregular, or a spec TOML (default: the policy's).
    #[arg(long)]
    pub hand: Option<String>,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also record every evaluated episode to this MCAP file (opens in Foxglove).
    #[arg(long, value_name = "OUT.mcap")]
    pub record: Option<PathBuf>,
    /// Each episode moves the object from its placement by up to this much along each axis, m
    /// (so the episodes differ; 0 makes them identical).
    #[arg(long, default_value_t = 0.005)]
    pub jitter: f64,
    /// Evaluate no policy: the reference played through the physics by its feedforward alone
    /// (the `residual` action mode with zero actions), a baseline for what learning adds.
    #[arg(long, conflicts_with_all = ["run", "policy"])]
    pub baseline: bool,
    /// Also evaluate the no-learning baseline (the reference feedforward, as `--baseline`) on
    /// the same episodes, and report it beside the policy with the difference.
    #[arg(long, conflicts_with = "baseline")]
    pub compare_baseline: bool,
}

/// One evaluated episode.
#[derive(Debug, Clone, Serialize)]
pub struct EvalEpisode {
    /// Sim (Eq. 18), a fraction.
    pub sim: f64,
    /// η (Eq. 19), a fraction, at the first step with all five tips in physical contact;
    /// `None` (JSON `null`) when there was none: a failed grasp.
    pub eta: Option<f64>,
    /// The five tips were all in contact at some step (the grasp `grasp_rate` counts).
    pub grasped: bool,
    /// First step with all five tips in contact.
    pub all_tips_step: Option<usize>,
    /// The hold test held the object (see [`vg_env::HoldResult::passes`]).
    pub hold_success: bool,
    /// How far the object moved relative to the palm in the hold test, m.
    pub hold_displacement_m: f64,
    /// Its speed relative to the palm at the end of the hold test, m/s.
    pub hold_speed_m_s: f64,
    /// Deepest penetration, mm.
    pub max_penetration_mm: f64,
    /// Largest joint-limit violation, degrees.
    pub max_limit_violation_deg: f64,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Steps each fingertip (thumb first) spent in physical contact with the object.
    pub tip_contact_steps: [usize; 5],
    /// Where the palm ended relative to its start (start palm frame, mm): zero with a fixed
    /// wrist.
    pub wrist_offset_mm: [f64; 3],
}

/// Mean and population standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64;
    (m, var.sqrt())
}

/// An evaluation: one object, size and hand, several episodes.
#[derive(Debug, Clone, Serialize)]
pub struct EvalSummary {
    /// Object name.
    pub object: String,
    /// Size factor.
    pub lambda: f64,
    /// Hand name.
    pub hand: String,
    /// Number of episodes.
    pub episodes: usize,
    /// Mean Sim, a fraction.
    pub sim: f64,
    /// Its standard deviation.
    pub sim_std: f64,
    /// Mean η over the episodes that grasped, a fraction; `None` (JSON `null`, printed "–")
    /// when none did.
    pub eta: Option<f64>,
    /// Its standard deviation over the same episodes.
    pub eta_std: Option<f64>,
    /// Fraction of episodes in which all five tips were in physical contact at once (those
    /// with an η).
    pub grasp_rate: f64,
    /// Fraction of episodes whose hold test held.
    pub hold_success: f64,
    /// Mean hold-test displacement relative to the palm, m.
    pub hold_displacement_m: f64,
    /// The hold test's length, s.
    pub hold_seconds: f64,
    /// The `[solver-iterations, pgs-iterations]` the hold was measured at.
    pub hold_solver: [usize; 2],
    /// True when that is the policy's training settings (false: `hold-solver` overrides them,
    /// and the hold is named as measured at `hold_solver`).
    pub hold_at_training_solver: bool,
    /// Mean of the episodes' deepest penetration, mm.
    pub max_penetration_mm: f64,
    /// What drove the hand.
    pub policy: String,
    /// The episodes.
    pub per_episode: Vec<EvalEpisode>,
    /// The reference motion played (`vgrasp eval`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
    /// Its sha256.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_sha256: Option<String>,
    /// True when it is not the reference the policy was trained on
    /// (`--allow-other-reference`).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub other_reference: bool,
    /// The no-learning baseline on the same episodes (`--compare-baseline`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<Box<EvalSummary>>,
    /// This evaluation minus the baseline.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_baseline: Option<Difference>,
}

/// An evaluation minus its baseline: what learning added.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Difference {
    /// Sim, fraction points.
    pub sim: f64,
    /// η, fraction points; `None` when either side never grasped.
    pub eta: Option<f64>,
    /// Grasp rate, fraction points.
    pub grasp_rate: f64,
    /// Hold success, fraction points.
    pub hold_success: f64,
}

impl EvalSummary {
    /// η as `mean ± std` in percent followed by `unit`, or `none` when no episode grasped.
    pub fn eta_pm(&self, unit: &str, none: &str) -> String {
        self.eta.map_or_else(
            || none.to_string(),
            |e| {
                format!(
                    "{:.2} ± {:.2}{unit}",
                    100.0 * e,
                    100.0 * self.eta_std.unwrap_or(0.0)
                )
            },
        )
    }

    /// `self - base`.
    pub fn minus(&self, base: &EvalSummary) -> Difference {
        Difference {
            sim: self.sim - base.sim,
            eta: self.eta.zip(base.eta).map(|(a, b)| a - b),
            grasp_rate: self.grasp_rate - base.grasp_rate,
            hold_success: self.hold_success - base.hold_success,
        }
    }

    /// Attaches `base` as this evaluation's baseline.
    pub fn with_baseline(mut self, base: EvalSummary) -> Self {
        self.vs_baseline = Some(self.minus(&base));
        self.baseline = Some(Box::new(base));
        self
    }
}

/// η as a table cell: a percentage, or "–" when no episode grasped.
pub fn eta_cell(eta: Option<f64>) -> String {
    eta.map_or_else(|| "–".to_string(), |e| format!("{:.2}", 100.0 * e))
}

/// The environment of the no-learning baseline: `env` in the `residual` action mode, driven by
/// zero actions ([`crate::episode::Driver::Zero`]), so the reference's feedforward alone plays.
pub fn baseline_env(env: &EnvConfig) -> EnvConfig {
    let mut env = env.clone();
    env.action_mode = vg_env::ActionMode::Residual;
    env
}

/// The label of the no-learning baseline.
pub const BASELINE_LABEL: &str = "baseline: reference feedforward";

/// What an evaluation runs on.
pub struct EvalCase<'a> {
    /// Environment settings (the run's).
    pub env: &'a EnvConfig,
    /// Hand name (normal, long, short, irregular or a spec TOML).
    pub hand: &'a str,
    /// The reference motion.
    pub reference: &'a Motion,
    /// Object.
    pub kind: ObjectKind,
    /// Size factor.
    pub lambda: f64,
    /// Object placement noise per episode, m.
    pub jitter: f64,
    /// Episodes.
    pub episodes: usize,
    /// Seed of the first episode (the others follow).
    pub seed: u64,
}

/// Runs `case.episodes` episodes driven by `driver`; keeps their frames with `record`.
pub fn evaluate(
    case: &EvalCase<'_>,
    driver: &crate::episode::Driver<'_>,
    label: &str,
    record: bool,
) -> Result<(EvalSummary, Vec<crate::episode::EpisodeRun>)> {
    anyhow::ensure!(case.episodes > 0, "--episodes must be at least 1");
    let mut env_cfg = case.env.clone();
    env_cfg.object.position_noise = case.jitter;
    env_cfg.object.validate()?;
    let spec = hand_spec(case.hand)?;
    let mut env = GraspEnv::new(env_cfg, spec, case.reference)?;
    env.set_object(case.kind, case.lambda)?;
    let (mut out, mut recorded) = (Vec::new(), Vec::new());
    let mut hold_info = None;
    for e in 0..case.episodes {
        let run = crate::episode::run_episode(&mut env, driver, case.seed + e as u64, record)?;
        let (ep, hold) = (run.info, run.hold);
        hold_info = Some(hold);
        out.push(EvalEpisode {
            sim: ep.sim,
            eta: ep.eta.map(|e| e.value),
            grasped: ep.eta.is_some(),
            all_tips_step: ep.all_tips_step,
            hold_success: hold.success,
            hold_displacement_m: hold.displacement,
            hold_speed_m_s: hold.speed,
            max_penetration_mm: ep.max_penetration_mm,
            max_limit_violation_deg: ep.max_limit_violation_deg,
            episode_return: ep.episode_return,
            tip_contact_steps: ep.tip_contact_steps,
            wrist_offset_mm: ep.wrist_offset_mm,
        });
        if record {
            recorded.push(run);
        }
    }
    let col = |f: &dyn Fn(&EvalEpisode) -> f64| out.iter().map(f).collect::<Vec<f64>>();
    let (sim, sim_std) = mean_std(&col(&|e| e.sim));
    let etas: Vec<f64> = out.iter().filter_map(|e| e.eta).collect();
    let (eta, eta_std) = if etas.is_empty() {
        (None, None)
    } else {
        let (m, s) = mean_std(&etas);
        (Some(m), Some(s))
    };
    let n = out.len() as f64;
    let hold = hold_info.expect("at least one episode");
    let summary = EvalSummary {
        object: case.kind.name().to_string(),
        lambda: case.lambda,
        hand: case.hand.to_string(),
        episodes: out.len(),
        sim,
        sim_std,
        eta,
        eta_std,
        grasp_rate: out.iter().filter(|e| e.grasped).count() as f64 / n,
        hold_success: out.iter().filter(|e| e.hold_success).count() as f64 / n,
        hold_displacement_m: mean_std(&col(&|e| e.hold_displacement_m)).0,
        hold_seconds: hold.seconds,
        hold_solver: hold.solver,
        hold_at_training_solver: hold.at_training_solver,
        max_penetration_mm: mean_std(&col(&|e| e.max_penetration_mm)).0,
        policy: label.to_string(),
        per_episode: out,
        reference: None,
        reference_sha256: None,
        other_reference: false,
        baseline: None,
        vs_baseline: None,
    };
    Ok((summary, recorded))
}

/// One line of an evaluation's means.
fn summary_line(s: &EvalSummary) -> String {
    format!(
        "Sim {:.2} ± {:.2} %, eta {}, grasp rate {:.0} %, hold {:.0} %{}, displacement {:.1} mm, penetration {:.2} mm",
        100.0 * s.sim,
        100.0 * s.sim_std,
        s.eta_pm("%", "– (no episode grasped)"),
        100.0 * s.grasp_rate,
        100.0 * s.hold_success,
        hold_note(s),
        1000.0 * s.hold_displacement_m,
        s.max_penetration_mm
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
            crate::provenance::short(d),
            if s.other_reference {
                ", NOT the one the policy was trained on"
            } else {
                ""
            }
        );
    }
    println!(
        "{:>3} {:>7} {:>7} {:>9} {:>6} {:>10} {:>8}",
        "ep", "Sim %", "eta %", "all-tips", "hold", "disp mm", "pen mm"
    );
    for (i, e) in s.per_episode.iter().enumerate() {
        let tips = e
            .all_tips_step
            .map_or("never".to_string(), |s| s.to_string());
        println!(
            "{i:>3} {:>7.2} {:>7} {tips:>9} {:>6} {:>10.1} {:>8.2}",
            100.0 * e.sim,
            eta_cell(e.eta),
            if e.hold_success { "yes" } else { "no" },
            1000.0 * e.hold_displacement_m,
            e.max_penetration_mm
        );
    }
    println!("mean {}", summary_line(s));
    println!(
        "(η only where all five tips were in contact at once; hold: within {} mm of the palm and under {} cm/s after {} s)",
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
    let loaded = crate::episode::load_policy(args.run.as_deref(), args.policy.as_deref())?;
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
    let reference = &chosen.reference.motion;
    let hand = args.hand.clone().unwrap_or_else(|| cfg.hand.clone());
    let kind: ObjectKind = args.object.parse()?;
    let driver = if args.baseline {
        crate::episode::Driver::Zero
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
        kind,
        lambda: args.lambda,
        jitter: args.jitter,
        episodes: args.episodes,
        seed: args.seed,
    };
    let (mut summary, recorded) = evaluate(&case, &driver, &label, args.record.is_some())?;
    if args.compare_baseline {
        let env = baseline_env(&cfg.env);
        let base_case = EvalCase { env: &env, ..case };
        let (base, _) = evaluate(
            &base_case,
            &crate::episode::Driver::Zero,
            BASELINE_LABEL,
            false,
        )?;
        summary = summary.with_baseline(base);
    }
    summary.reference = Some(chosen.reference.path.display().to_string());
    summary.reference_sha256 = Some(chosen.reference.sha256.clone());
    summary.other_reference = other;
    if let Some(p) = &args.record {
        let episodes: Vec<_> = recorded
            .iter()
            .map(crate::record::RecordedEpisode::from)
            .collect();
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
