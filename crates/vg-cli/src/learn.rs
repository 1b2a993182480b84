//! `vgrasp train` and `vgrasp eval`: vg-env's pool adapted to vg-ppo's `VecEnv`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::{Deserialize, Serialize};
use vg_env::reward::REWARD_TERM_NAMES;
use vg_env::{ACT_DIM, EnvConfig, EnvPool, EpisodeInfo, GraspEnv, OBS_DIM, ObjectKind, RewardMode};
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;
use vg_hand::{HandSpec, Morphology};
use vg_ppo::{EnvDims, Ppo, PpoConfig, StepBatch, VecEnv};

use crate::fsutil::{read_toml, write_atomic};

/// The bundled reference motion (made by `vgrasp reconstruct`, see assets/README.md).
pub const DEFAULT_REFERENCE: &str = "assets/reference/sphere.json";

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

pub fn load_reference(path: &Path) -> Result<Motion> {
    let r = ReferenceFile::read(path)?;
    Ok(r.motion(path)?)
}

/// vg-env's pool as a vg-ppo environment: actions in [-1, 1] scale to ±max joint velocity.
pub struct PoolEnv {
    pool: EnvPool,
    scale: f32,
    actions: Vec<f32>,
    names: Vec<String>,
    /// Episodes finished since the last drain.
    pub finished: Vec<EpisodeInfo>,
}

impl PoolEnv {
    /// Wraps a pool.
    pub fn new(pool: EnvPool, max_vel: f64) -> Self {
        let n = pool.len();
        PoolEnv {
            pool,
            scale: max_vel as f32,
            actions: vec![0.0; n * ACT_DIM],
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
        OBS_DIM
    }
    fn action_dim(&self) -> usize {
        ACT_DIM
    }
    fn scalar_names(&self) -> &[String] {
        &self.names
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), vg_ppo::EnvError> {
        obs.copy_from_slice(self.pool.reset(seed));
        Ok(())
    }
    fn step(&mut self, actions: &[f32], out: &mut StepBatch) -> Result<(), vg_ppo::EnvError> {
        for (d, a) in self.actions.iter_mut().zip(actions) {
            *d = a.clamp(-1.0, 1.0) * self.scale;
        }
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
    /// Object: sphere, cube or cylinder.
    #[arg(long)]
    pub object: Option<String>,
    /// Size-factor range sampled at reset, `min,max`.
    #[arg(long, value_delimiter = ',', num_args = 2)]
    pub lambda_range: Option<Vec<f64>>,
    /// Hand: normal, long, short, irregular, or a spec TOML.
    #[arg(long)]
    pub hand: Option<String>,
    /// Reward mode: ours, deepmimic, imitation, adaptation.
    #[arg(long)]
    pub mode: Option<String>,
    /// Parallel environments.
    #[arg(long)]
    pub agents: Option<usize>,
    /// Total environment steps.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Root seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Settings file (TOML: seed, agents, hand, `[env]`, `[ppo]`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder.
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
}

fn resolve(args: &TrainArgs) -> Result<RunConfig> {
    let mut cfg = match &args.config {
        Some(p) => read_toml::<RunConfig>(p)?,
        None => RunConfig::default(),
    };
    if let Some(o) = &args.object {
        cfg.env.object.kinds = vec![o.parse::<ObjectKind>()?];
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
    if cfg.agents == 0 {
        bail!("agents: must be at least 1");
    }
    Ok(cfg)
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Runs `vgrasp train`.
pub fn train(args: &TrainArgs, progress: bool) -> Result<()> {
    let cfg = resolve(args)?;
    let ref_path = args
        .reference
        .clone()
        .unwrap_or_else(|| asset(DEFAULT_REFERENCE));
    let reference = load_reference(&ref_path)?;
    let spec = hand_spec(&cfg.hand)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the run folder", args.out.display()))?;
    write_atomic(
        &args.out.join("config.toml"),
        toml::to_string(&cfg)?.as_bytes(),
    )?;
    let pool = EnvPool::new(cfg.agents, cfg.threads, &cfg.env, &spec, &reference)?;
    let mut env = PoolEnv::new(pool, cfg.env.max_joint_velocity);
    let mut ppo = Ppo::new(cfg.ppo.clone(), EnvDims::of(&env), cfg.seed)?;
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
    let csv_path = args.out.join("metrics.csv");
    let mut csv = std::fs::File::create(&csv_path)
        .with_context(|| format!("{}: cannot write", csv_path.display()))?;
    let mut header_written = false;
    let start = Instant::now();
    while !ppo.is_finished() {
        let mut m = ppo.iterate(&mut env)?;
        let eps = std::mem::take(&mut env.finished);
        m.push("eval/sim", mean(eps.iter().map(|e| e.sim)));
        m.push("eval/eta", mean(eps.iter().map(|e| e.eta.value)));
        m.push(
            "charts/blowups",
            eps.iter().filter(|e| e.blew_up).count() as f64,
        );
        if !header_written {
            let names: Vec<&str> = m.iter().map(|(k, _)| k).collect();
            writeln!(csv, "{}", names.join(","))?;
            header_written = true;
        }
        let vals: Vec<String> = m.iter().map(|(_, v)| format!("{v}")).collect();
        writeln!(csv, "{}", vals.join(","))?;
        bar.set_position(ppo.global_step());
        bar.set_message(format!(
            "SPS {:.0} return {:.2} Sim {:.1}% eta {:.1}%",
            m.get("charts/SPS").unwrap_or(f64::NAN),
            m.get("charts/episodic_return").unwrap_or(f64::NAN),
            100.0 * m.get("eval/sim").unwrap_or(f64::NAN),
            100.0 * m.get("eval/eta").unwrap_or(f64::NAN)
        ));
        ppo.save(args.out.join("checkpoint.json"))?;
    }
    bar.finish_and_clear();
    ppo.save(args.out.join("policy.json"))?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "trained {} steps in {:.1} s; wrote {}/policy.json, metrics.csv, config.toml",
            ppo.global_step(),
            start.elapsed().as_secs_f64(),
            args.out.display()
        );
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
    /// Reference motion (default: the bundled sphere grasp).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Object: sphere, cube or cylinder.
    #[arg(long, default_value = "sphere")]
    pub object: String,
    /// Size factor λ.
    #[arg(long, default_value_t = 0.75)]
    pub lambda: f64,
    /// Hand: normal, long, short, irregular, or a spec TOML.
    #[arg(long, default_value = "normal")]
    pub hand: String,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct EvalEpisode {
    sim: f64,
    eta: f64,
    all_tips_step: Option<usize>,
    hold_success: bool,
    hold_displacement_m: f64,
    max_penetration_mm: f64,
    episode_return: f64,
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len().max(1) as f64;
    (m, var.sqrt())
}

/// Runs `vgrasp eval`.
pub fn eval(args: &EvalArgs) -> Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let loaded = crate::episode::load_policy(args.run.as_deref(), args.policy.as_deref())?;
    let (cfg, policy_path) = (&loaded.config, &loaded.path);
    let ref_path = args
        .reference
        .clone()
        .unwrap_or_else(|| asset(DEFAULT_REFERENCE));
    let reference = load_reference(&ref_path)?;
    let spec = hand_spec(&args.hand)?;
    let kind: ObjectKind = args.object.parse()?;
    let mut env = GraspEnv::new(cfg.env.clone(), spec, &reference)?;
    env.set_object(kind, args.lambda)?;
    let driver = crate::episode::Driver::Policy {
        policy: &loaded.policy,
        max_vel: cfg.env.max_joint_velocity,
    };
    let mut out = Vec::new();
    for e in 0..args.episodes {
        let run = crate::episode::run_episode(&mut env, &driver, args.seed + e as u64, false)?;
        let (ep, hold) = (run.info, run.hold);
        out.push(EvalEpisode {
            sim: ep.sim,
            eta: ep.eta.value,
            all_tips_step: ep.all_tips_step,
            hold_success: hold.success,
            hold_displacement_m: hold.displacement,
            max_penetration_mm: ep.max_penetration_mm,
            episode_return: ep.episode_return,
        });
    }
    let col = |f: &dyn Fn(&EvalEpisode) -> f64| out.iter().map(f).collect::<Vec<f64>>();
    let (sim, sim_sd) = mean_std(&col(&|e| e.sim));
    let (eta, eta_sd) = mean_std(&col(&|e| e.eta));
    let hold = out.iter().filter(|e| e.hold_success).count() as f64 / out.len() as f64;
    let (disp, _) = mean_std(&col(&|e| e.hold_displacement_m));
    let (pen, _) = mean_std(&col(&|e| e.max_penetration_mm));
    #[allow(clippy::print_stdout)]
    if args.json {
        let v = serde_json::json!({
            "object": kind.name(), "lambda": args.lambda, "hand": args.hand, "episodes": out.len(),
            "sim": sim, "sim_std": sim_sd, "eta": eta, "eta_std": eta_sd, "hold_success": hold,
            "hold_displacement_m": disp, "max_penetration_mm": pen, "per_episode": out,
            "policy": policy_path.display().to_string(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "policy {}  object {}  lambda {}  hand {}",
            policy_path.display(),
            kind.name(),
            args.lambda,
            args.hand
        );
        println!(
            "{:>3} {:>7} {:>7} {:>9} {:>6} {:>10} {:>8}",
            "ep", "Sim %", "eta %", "all-tips", "hold", "disp mm", "pen mm"
        );
        for (i, e) in out.iter().enumerate() {
            let tips = e.all_tips_step.map_or("-".to_string(), |s| s.to_string());
            println!(
                "{i:>3} {:>7.2} {:>7.2} {tips:>9} {:>6} {:>10.1} {:>8.2}",
                100.0 * e.sim,
                100.0 * e.eta,
                if e.hold_success { "yes" } else { "no" },
                1000.0 * e.hold_displacement_m,
                e.max_penetration_mm
            );
        }
        println!(
            "mean Sim {:.2} ± {:.2} %, eta {:.2} ± {:.2} %, hold success {:.0} %, displacement {:.1} mm, penetration {:.2} mm",
            100.0 * sim,
            100.0 * sim_sd,
            100.0 * eta,
            100.0 * eta_sd,
            100.0 * hold,
            1000.0 * disp,
            pen
        );
    }
    Ok(())
}
