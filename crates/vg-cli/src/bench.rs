//! `vgrasp bench physics`: physics and pool throughput of the grasp environment.
//!
//! Figures are only comparable with an anchor measured in the same run on the same machine:
//! `../shared/bench/mujoco-hand/bench_physics.py` runs the same hand in MuJoCo.

use std::time::Instant;

use anyhow::Result;
use clap::{Args, ValueEnum};
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use vg_env::{ACT_DIM, EnvConfig, EnvPool, GraspEnv, ObjectKind};
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::HandSpec;

/// What the hand does during the measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// The open hand holds still; no contact.
    Open,
    /// The hand has closed on a sphere and keeps closing (±0.5 rad/s noise): many contacts.
    Closed,
    /// Uniform random joint velocities in ±4 rad/s, new every control step.
    Random,
}

/// Arguments of `vgrasp bench physics`.
#[derive(Debug, Args)]
pub struct PhysicsArgs {
    /// What the hand does.
    #[arg(long, value_enum, default_value_t = Scenario::Closed)]
    pub scenario: Scenario,
    /// Seconds of wall time per measurement.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Environments in the pool measurement.
    #[arg(long, default_value_t = 64)]
    pub agents: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The `--json` output.
#[derive(Debug, Serialize)]
pub struct PhysicsReport {
    scenario: Scenario,
    dt: f64,
    physics_steps_per_second: f64,
    sim_seconds_per_second: f64,
    pool_steps_per_second: std::collections::BTreeMap<String, f64>,
    mean_tips_in_contact: f64,
}

fn targets(scenario: Scenario, rng: &mut rand_pcg::Pcg64Mcg) -> [f64; ACT_DIM] {
    std::array::from_fn(|j| match scenario {
        Scenario::Open => 0.0,
        Scenario::Closed => {
            let close = if j % 4 == 1 { 0.0 } else { 1.0 };
            close + rng.random_range(-0.5..0.5)
        }
        Scenario::Random => rng.random_range(-4.0..4.0),
    })
}

/// Runs `vgrasp bench physics`.
pub fn run(args: &PhysicsArgs) -> Result<()> {
    anyhow::ensure!(args.seconds > 0.0, "--seconds must be positive");
    anyhow::ensure!(args.agents > 0, "--agents must be at least 1");
    let mut cfg = EnvConfig::default();
    cfg.object.kinds = vec![ObjectKind::Sphere];
    cfg.object.lambda_range = [0.875, 0.875]; // a 7 cm sphere, as in the MuJoCo anchor
    let reference = keyframed(GraspKind::Sphere, 30.0, 3.0);
    let spec = HandSpec::default();
    let sub = cfg.substeps;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);

    // one environment, physics only, one core
    let mut env = GraspEnv::new(cfg.clone(), spec.clone(), &reference)?;
    env.reset(Some(0));
    if args.scenario == Scenario::Closed {
        for _ in 0..90 {
            env.physics_steps(&targets(Scenario::Closed, &mut rng), sub)?;
        }
    }
    let mut steps = 0u64;
    let mut contact_sum = 0usize;
    let mut samples = 0usize;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < args.seconds {
        for _ in 0..30 {
            env.physics_steps(&targets(args.scenario, &mut rng), sub)?;
            steps += sub as u64;
        }
        contact_sum += env.tips_in_contact();
        samples += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    let physics = steps as f64 / secs;

    // the pool, full control steps (observation, reward, metrics), 1 and 2 threads
    let mut pool_rates = std::collections::BTreeMap::new();
    for threads in [1usize, 2] {
        let mut pool = EnvPool::new(args.agents, threads, &cfg, &spec, &reference)?;
        pool.reset(Some(0));
        let mut actions = vec![0.0f32; args.agents * ACT_DIM];
        let mut n = 0u64;
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < args.seconds {
            for i in 0..args.agents {
                let t = targets(args.scenario, &mut rng);
                for j in 0..ACT_DIM {
                    actions[i * ACT_DIM + j] = t[j] as f32;
                }
            }
            pool.step(&actions)?;
            n += args.agents as u64;
        }
        pool_rates.insert(
            threads.to_string(),
            n as f64 / start.elapsed().as_secs_f64(),
        );
    }
    let report = PhysicsReport {
        scenario: args.scenario,
        dt: cfg.dt(),
        physics_steps_per_second: physics,
        sim_seconds_per_second: physics * cfg.dt(),
        pool_steps_per_second: pool_rates,
        mean_tips_in_contact: contact_sum as f64 / samples.max(1) as f64,
    };
    #[allow(clippy::print_stdout)]
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "scenario            {:?} (dt {:.5} s, {} substeps per control step)",
            args.scenario,
            cfg.dt(),
            sub
        );
        println!(
            "physics steps/s     {:.0} (one core; {:.1} tips in contact on average)",
            physics, report.mean_tips_in_contact
        );
        println!("sim seconds/s       {:.1}", report.sim_seconds_per_second);
        for (t, r) in &report.pool_steps_per_second {
            println!(
                "pool steps/s        {:.0} ({} envs, {t} thread{})",
                r,
                args.agents,
                if t == "1" { "" } else { "s" }
            );
        }
    }
    Ok(())
}

/// Arguments of `vgrasp bench train`.
#[derive(Debug, Args)]
pub struct TrainBenchArgs {
    /// Env steps of our training run (learning included).
    #[arg(long, default_value_t = 115_200)]
    pub steps: u64,
    /// Settings file (default: the bundled policy's settings).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Parallel environments (default: the settings file's).
    #[arg(long)]
    pub agents: Option<usize>,
    /// The MuJoCo + SB3 anchor folder (`bench_sb3.py`, `gym_env.py`, `hand.xml`): runs its
    /// best PPO configuration in the same invocation and reports the ratio.
    #[arg(long)]
    pub sb3: Option<std::path::PathBuf>,
    /// Python with mujoco, stable-baselines3 and gymnasium, for `--sb3`.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Env steps of the SB3 run.
    #[arg(long, default_value_t = 114_688)]
    pub sb3_steps: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Our end-to-end training throughput, env steps/s, over `steps` steps of a fresh run.
fn our_training_sps(cfg: &crate::learn::RunConfig, steps: u64) -> Result<(f64, u64)> {
    let reference =
        crate::learn::load_reference(&crate::learn::asset(crate::learn::DEFAULT_REFERENCE))?;
    let spec = crate::learn::hand_spec(&cfg.hand)?;
    let mut ppo_cfg = cfg.ppo.clone();
    ppo_cfg.total_timesteps = steps;
    let pool = EnvPool::new(cfg.agents, cfg.threads, &cfg.env, &spec, &reference)?;
    let mut env = crate::learn::PoolEnv::new(pool, cfg.env.max_joint_velocity);
    let mut ppo = vg_ppo::Ppo::new(ppo_cfg, vg_ppo::EnvDims::of(&env), cfg.seed)?;
    let start = Instant::now();
    while !ppo.is_finished() {
        ppo.iterate(&mut env)?;
    }
    Ok((
        ppo.global_step() as f64 / start.elapsed().as_secs_f64(),
        ppo.global_step(),
    ))
}

/// Runs `vgrasp bench train`.
pub fn run_train(args: &TrainBenchArgs) -> Result<()> {
    use anyhow::Context as _;
    let path = args
        .config
        .clone()
        .unwrap_or_else(|| crate::learn::asset("assets/policy/sphere.config.toml"));
    let mut cfg: crate::learn::RunConfig = crate::fsutil::read_toml(&path)?;
    if let Some(a) = args.agents {
        anyhow::ensure!(a > 0, "--agents must be at least 1");
        cfg.agents = a;
    }
    let (ours, steps) = our_training_sps(&cfg, args.steps)?;
    let mut sb3 = None;
    if let Some(dir) = &args.sb3 {
        // the anchor folder may be read-only: run a copy
        let tmp = tempfile::tempdir()?;
        for f in ["bench_sb3.py", "gym_env.py", "hand.xml"] {
            std::fs::copy(dir.join(f), tmp.path().join(f))
                .with_context(|| format!("{}: cannot copy {f}", dir.display()))?;
        }
        let json = tmp.path().join("sb3.json");
        let status = std::process::Command::new(&args.python)
            .current_dir(tmp.path())
            .args(["bench_sb3.py", "ppo", "--vec", "dummy", "--n-steps", "2048"])
            .args(["--batch-size", "512", "--torch-threads", "1", "--timesteps"])
            .arg(args.sb3_steps.to_string())
            .arg("--json")
            .arg(&json)
            .status()
            .with_context(|| format!("cannot run {}", args.python))?;
        anyhow::ensure!(status.success(), "bench_sb3.py failed: {status}");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json)?)?;
        let r = v["results"]["env_steps_per_s"]
            .as_f64()
            .or_else(|| v["results"][0]["env_steps_per_s"].as_f64())
            .with_context(|| format!("{}: no env_steps_per_s in {v}", json.display()))?;
        sb3 = Some(r);
    }
    let report = serde_json::json!({
        "ours_env_steps_per_second": ours,
        "ours_steps": steps,
        "agents": cfg.agents,
        "sb3_env_steps_per_second": sb3,
        "ratio": sb3.map(|s| ours / s),
    });
    #[allow(clippy::print_stdout)]
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "ours: {steps} env steps, {ours:.0} env steps/s end-to-end ({} envs, learning included)",
            cfg.agents
        );
        if let Some(s) = sb3 {
            println!(
                "SB3 PPO + MuJoCo (DummyVecEnv 8, n-steps 2048, batch 512): {s:.0} env steps/s; ours / SB3 = {:.2}x",
                ours / s
            );
        }
    }
    Ok(())
}
