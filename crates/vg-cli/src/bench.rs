//! `vgrasp bench physics` and `vgrasp bench train`: our physics, pool and training throughput,
//! optionally beside the MuJoCo / SB3 anchor measured in the same run.
//!
//! Figures are only comparable with an anchor measured in the same run on the same machine:
//! `../shared/bench/mujoco-hand/bench_physics.py` runs the same hand in MuJoCo, and
//! [`vg_hand::anchor`] is that scene in rapier. `bench physics --mujoco` drives that script's
//! model, scenario and timed loops through `python/mujoco_slices.py` (embedded), one process
//! for the whole run, alternating its measurements with ours.

use nalgebra::Point3;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result};
use clap::{Args, ValueEnum};
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use vg_env::{ACT_DIM, EnvConfig, EnvPool, ObjectKind};
use vg_filter::stats::median;
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::anchor::{self, AnchorScene};
use vg_hand::{HandSpec, NUM_JOINTS, SimConfig};

/// What the hand does during the measurement (the anchor's scenarios).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// The open hand holds still above the sphere; no finger contact.
    Open,
    /// The hand is closed on the sphere (MuJoCo's closed state, every fingertip touching) and
    /// keeps closing with ±0.5 rad/s noise: the anchor's `contact` scenario.
    Closed,
    /// Uniform random joint velocities in ±4 rad/s, new every control step, from the open hand;
    /// the scene restarts every 90 control steps (3 s), as the anchor's `random` scenario.
    Random,
}

impl Scenario {
    /// The scenario's name in `bench_physics.py`.
    fn mujoco_name(self) -> Option<&'static str> {
        match self {
            Scenario::Open => None,
            Scenario::Closed => Some("contact"),
            Scenario::Random => Some("random"),
        }
    }
}

/// Arguments of `vgrasp bench physics`.
#[derive(Debug, Args)]
pub struct PhysicsArgs {
    /// What the hand does.
    #[arg(long, value_enum, default_value_t = Scenario::Closed)]
    pub scenario: Scenario,
    /// Seconds of wall time per measurement (and per MuJoCo repeat).
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Measurements of each side; the report gives their medians. With `--mujoco` the two sides
    /// alternate (ours, MuJoCo, ours, ...) so that machine load hits both alike, and the ratio is
    /// the median of the pairs' ratios: on a shared machine, many short pairs
    /// (`--seconds 1 --repeats 15`) give a steadier ratio than a few long ones.
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// Environments in the pool measurement.
    #[arg(long, default_value_t = 64)]
    pub agents: usize,
    /// The MuJoCo anchor folder (`bench_physics.py`, `hand.xml`): measures MuJoCo on the same
    /// scene in the same run and reports the ratio.
    #[arg(long)]
    pub mujoco: Option<PathBuf>,
    /// Python with mujoco and numpy, for `--mujoco`.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Physics time step, s (default: the hand's, 1/30). The anchor's control period stays
    /// 1/30 s, so the steps per control step follow from it (1 at 1/30, 2 at 1/60).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Solver iterations per physics step (default: the hand's, 4).
    #[arg(long)]
    pub solver_iterations: Option<usize>,
    /// PGS sweeps per solver iteration (default: the hand's, 4).
    #[arg(long)]
    pub pgs_iterations: Option<usize>,
    /// Contact prediction distance, m (default: the hand's, 0.006).
    #[arg(long)]
    pub prediction_distance: Option<f64>,
    /// Soft-CCD prediction distance of the finger links, m; 0 turns it off (default: the
    /// hand's, 0.03).
    #[arg(long)]
    pub soft_ccd_prediction: Option<f64>,
    /// Solve friction in every PGS sweep (true) or only in the stabilisation sweep, rapier's
    /// default (false). Default: the hand's, true.
    #[arg(long)]
    pub friction_in_bias_pass: Option<bool>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

impl PhysicsArgs {
    /// The hand's physics settings with the options applied.
    fn sim_config(&self) -> Result<SimConfig> {
        let mut config = SimConfig::default();
        if let Some(dt) = self.dt {
            let n = anchor::substeps_at(dt) as f64;
            anyhow::ensure!(
                dt > 0.0 && (n * dt - anchor::CONTROL_PERIOD).abs() < 1e-9,
                "--dt must divide the {} s control period into whole steps (1/30, 1/60, ...), got {dt}",
                anchor::CONTROL_PERIOD
            );
            config.dt = dt;
        }
        if let Some(n) = self.solver_iterations {
            config.solver_iterations = n;
        }
        if let Some(n) = self.pgs_iterations {
            config.pgs_iterations = n;
        }
        if let Some(d) = self.prediction_distance {
            config.prediction_distance = d;
        }
        if let Some(d) = self.soft_ccd_prediction {
            config.soft_ccd_prediction = d;
        }
        if let Some(f) = self.friction_in_bias_pass {
            config.friction_in_bias_pass = f;
        }
        // the hand's own checks, named by the option (its fields are the options' names)
        config.validate().map_err(|e| match e {
            vg_hand::HandError::InvalidSpec { field, reason } => {
                anyhow::anyhow!("--{field} {reason}")
            }
            other => other.into(),
        })?;
        Ok(config)
    }
}

/// MuJoCo's figures from the same run.
#[derive(Debug, Serialize)]
pub struct MujocoReport {
    /// Median physics steps/s of `mujoco.rollout` (a C loop, one core).
    physics_steps_per_second: f64,
    /// Physics steps/s of the Python loop over one MjData (one measurement, after the pairs).
    single_steps_per_second: f64,
    /// MuJoCo's time step, s (the anchor's `hand.xml`).
    dt: f64,
    /// MuJoCo's simulated seconds per wall second (rollout).
    sim_seconds_per_second: f64,
    /// Our simulated seconds per wall second over MuJoCo's (rollout), the median over the
    /// alternating pairs of measurements: the physics steps/s ratio when both run at one dt.
    ratio: f64,
    /// That ratio for each pair (ours, then MuJoCo right after it), sorted.
    pair_ratios: Vec<f64>,
    /// MuJoCo's accuracy on the same scene over the same simulated time as ours.
    accuracy: Accuracy,
}

/// Accuracy of one engine on the anchor scene over [`ACCURACY_SECONDS`] of simulated time,
/// measured once a control period the same way on both sides (`accuracy` in
/// `python/mujoco_slices.py` is MuJoCo's): untimed, so that it costs the rates nothing.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Accuracy {
    /// Deepest fingertip-ball penetration into the sphere (centre distance less both radii), mm.
    max_penetration_mm: f64,
    /// The deepest tip's penetration, averaged over the control periods, mm.
    mean_penetration_mm: f64,
    /// The most any hinge went past its range, degrees.
    max_limit_violation_deg: f64,
    /// `closed` only: how far the sphere moved from where the closed grasp started, mm.
    sphere_drift_mm: Option<f64>,
    /// Fingertip balls within 1 mm of the sphere, averaged over the control periods.
    mean_tips_in_contact: f64,
    /// The free-swinging open hand ([`anchor::free_swing`]): its kinetic energy's change over
    /// [`anchor::SWING_SECONDS`], percent (0 is exact; `None` from an anchor that does not measure it).
    #[serde(default)]
    free_swing_energy_drift_pct: Option<f64>,
    /// The closest any joint came to its limits in that swing, degrees (negative: it reached
    /// them, and the swing was not free).
    #[serde(default)]
    free_swing_limit_margin_deg: Option<f64>,
}

/// Control steps of one pool measurement: two episodes of the bench's 3 s reference grasp.
pub const POOL_STEPS: usize = 180;

/// Simulated time of each engine's accuracy run, s: 300 control periods, ten of the anchor's
/// 3 s episodes.
pub const ACCURACY_SECONDS: f64 = 30.0;

/// The `--json` output.
#[derive(Debug, Serialize)]
pub struct PhysicsReport {
    scenario: Scenario,
    dt: f64,
    /// `[solver iterations, PGS sweeps]` per physics step.
    solver: [usize; 2],
    /// Contact prediction distance, m.
    prediction_distance: f64,
    /// Soft-CCD prediction distance of the finger links, m (0: off).
    soft_ccd_prediction: f64,
    /// Friction solved in every PGS sweep.
    friction_in_bias_pass: bool,
    physics_steps_per_second: f64,
    sim_seconds_per_second: f64,
    pool_steps_per_second: std::collections::BTreeMap<String, f64>,
    /// Pool steps/s with 2 threads over 1: the median over the alternating pairs (each pair
    /// steps both pools over the same [`POOL_STEPS`] from the same reset and actions).
    pool_scaling: f64,
    /// That ratio for each pair, sorted.
    pool_pair_ratios: Vec<f64>,
    mean_tips_in_contact: f64,
    /// Deepest fingertip penetration into the sphere over the measurement, mm.
    max_penetration_mm: f64,
    /// The most any joint went past its limit over the measurement, degrees.
    max_limit_violation_deg: f64,
    /// `closed` only: the most the held sphere moved over one measurement, mm (a grasp that
    /// holds stays within a few mm).
    sphere_drift_mm: Option<f64>,
    /// Ours over [`ACCURACY_SECONDS`] of simulated time, for the side-by-side comparison.
    accuracy: Accuracy,
    mujoco: Option<MujocoReport>,
}

type Rng = rand_pcg::Pcg64Mcg;

fn targets(scenario: Scenario, rng: &mut Rng) -> [f64; NUM_JOINTS] {
    match scenario {
        Scenario::Open => [0.0; NUM_JOINTS],
        Scenario::Closed => {
            anchor::keep_closing(&std::array::from_fn(|_| rng.random_range(-0.5..0.5)))
        }
        Scenario::Random => std::array::from_fn(|_| rng.random_range(-4.0..4.0)),
    }
}

struct PhysicsRun {
    steps_per_second: f64,
    tips: f64,
    max_penetration: f64,
    /// The most any joint went past its limit, radians.
    max_limit_violation: f64,
    /// `closed` only: how far the sphere moved over the measurement, m.
    sphere_drift: Option<f64>,
}

/// The anchor scene a measurement starts from: the closed grasp, or the open hand.
fn start_scene(scenario: Scenario, config: &SimConfig) -> Result<AnchorScene> {
    Ok(match scenario {
        Scenario::Closed => AnchorScene::closed(config.clone())?,
        Scenario::Open | Scenario::Random => AnchorScene::new(config.clone())?,
    })
}

/// Whether the random scenario restarts before control period `k` (every anchor episode; the
/// closed scene runs on).
fn episode_ends(scenario: Scenario, k: usize) -> bool {
    scenario == Scenario::Random && k > 0 && k.is_multiple_of(anchor::EPISODE_CONTROL_STEPS)
}

/// What the timed loop and the accuracy loop both keep of a run on the anchor scene, once a
/// control period.
#[derive(Debug, Default)]
struct PeriodStats {
    /// Control periods recorded.
    periods: usize,
    /// Fingertip balls touching the sphere, summed over the periods.
    tips: usize,
    /// Deepest tip penetration, m.
    pen_max: f64,
    /// The deepest tip's penetration summed over the periods, m.
    pen_sum: f64,
    /// The most any joint went past its limit, radians.
    limit: f64,
}

impl PeriodStats {
    /// Records the scene after a control period.
    fn record(&mut self, scene: &AnchorScene) {
        self.periods += 1;
        self.tips += scene.tips_in_contact();
        let deepest = scene.max_tip_penetration();
        self.pen_max = self.pen_max.max(deepest);
        self.pen_sum += deepest;
        let sim = scene.sim();
        self.limit = self
            .limit
            .max(sim.hand().limit_violation(&sim.joint_angles()));
    }

    fn mean_tips(&self) -> f64 {
        self.tips as f64 / self.periods.max(1) as f64
    }
}

/// Ends a run on the anchor scene: an error if it blew up, else (`closed` only) how far the
/// sphere moved from `start_center`, m.
fn finish(
    scenario: Scenario,
    scene: &AnchorScene,
    start_center: Point3<f64>,
) -> Result<Option<f64>> {
    anyhow::ensure!(
        scene.sim().is_finite(),
        "the {scenario:?} scene blew up (non-finite state)"
    );
    Ok((scenario == Scenario::Closed).then(|| (scene.sphere_center() - start_center).norm()))
}

/// Physics steps/s of the anchor scene on this thread for `seconds`.
fn physics_rate(
    scenario: Scenario,
    config: &SimConfig,
    seconds: f64,
    rng: &mut Rng,
) -> Result<PhysicsRun> {
    let mut scene = start_scene(scenario, config)?;
    let start_center = scene.sphere_center();
    let (mut steps, mut spent, mut stats) = (0u64, 0.0, PeriodStats::default());
    while spent < seconds {
        if episode_ends(scenario, stats.periods) {
            scene = start_scene(scenario, config)?; // untimed, as the anchor's mj_setState
        }
        let t = targets(scenario, rng);
        let start = Instant::now();
        scene.control_step(&t);
        spent += start.elapsed().as_secs_f64();
        steps += scene.substeps() as u64;
        stats.record(&scene);
    }
    Ok(PhysicsRun {
        steps_per_second: steps as f64 / spent,
        tips: stats.mean_tips(),
        max_penetration: stats.pen_max,
        max_limit_violation: stats.limit,
        sphere_drift: finish(scenario, &scene, start_center)?,
    })
}

/// Our accuracy on the anchor scene over `sim_seconds` of simulated time: the closed scene runs
/// on from the closed grasp, the random one restarts every episode, as in [`physics_rate`]. Its
/// controls come from a seed of their own, so the figures repeat from run to run whatever the
/// timed loops drew before it.
fn accuracy(scenario: Scenario, config: &SimConfig, sim_seconds: f64) -> Result<Accuracy> {
    let rng = &mut Rng::seed_from_u64(0);
    let mut scene = start_scene(scenario, config)?;
    let start_center = scene.sphere_center();
    let periods = ((sim_seconds / anchor::CONTROL_PERIOD).round() as usize).max(1);
    let mut stats = PeriodStats::default();
    while stats.periods < periods {
        if episode_ends(scenario, stats.periods) {
            scene = start_scene(scenario, config)?;
        }
        scene.control_step(&targets(scenario, rng));
        stats.record(&scene);
    }
    let swing = anchor::free_swing(config)?;
    Ok(Accuracy {
        max_penetration_mm: 1e3 * stats.pen_max,
        mean_penetration_mm: 1e3 * stats.pen_sum / periods as f64,
        max_limit_violation_deg: stats.limit.to_degrees(),
        sphere_drift_mm: finish(scenario, &scene, start_center)?.map(|d| 1e3 * d),
        mean_tips_in_contact: stats.mean_tips(),
        free_swing_energy_drift_pct: Some(swing.energy_drift_pct),
        free_swing_limit_margin_deg: Some(swing.limit_margin_deg),
    })
}

/// MuJoCo's side of the comparison (`python/mujoco_slices.py`, embedded): one Python process
/// that loads the anchor's model and scenario once and then runs its timed loops for as long as
/// asked, so that the two sides can alternate in short slices.
const MUJOCO_SLICES: &str = include_str!("../../../python/mujoco_slices.py");

struct MujocoSide {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: std::io::BufReader<std::process::ChildStdout>,
    /// MuJoCo's time step, s (the anchor's `hand.xml`).
    dt: f64,
    /// The interpreter, for messages.
    python: String,
    _script: tempfile::TempDir,
}

impl MujocoSide {
    fn start(dir: &Path, python: &str, scenario: &str) -> Result<Self> {
        anyhow::ensure!(
            dir.join("bench_physics.py").is_file() && dir.join("hand.xml").is_file(),
            "{}: not the MuJoCo anchor folder (bench_physics.py and hand.xml expected)",
            dir.display()
        );
        let tmp = tempfile::tempdir()?;
        let script = tmp.path().join("mujoco_slices.py");
        std::fs::write(&script, MUJOCO_SLICES)?;
        let mut child = std::process::Command::new(python)
            .arg(&script)
            .arg(dir)
            .arg(scenario)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot run {python}"))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            anyhow::bail!("{python}: no pipes to the MuJoCo process");
        };
        let mut side = MujocoSide {
            child,
            stdin,
            stdout: std::io::BufReader::new(stdout),
            dt: 0.0,
            python: python.to_string(),
            _script: tmp,
        };
        let first = side.reply()?;
        side.dt = first["timestep"]
            .as_f64()
            .with_context(|| format!("MuJoCo process: no timestep in {first}"))?;
        Ok(side)
    }

    /// Sends one request line and reads the process's one-line JSON reply.
    fn ask(&mut self, request: &str) -> Result<serde_json::Value> {
        use std::io::Write as _;
        writeln!(self.stdin, "{request}")?;
        self.stdin.flush()?;
        self.reply()
    }

    /// One line from the process as JSON; its stderr in the error when it ended instead.
    fn reply(&mut self) -> Result<serde_json::Value> {
        use std::io::{BufRead as _, Read as _};
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        if line.trim().is_empty() {
            let mut err = String::new();
            if let Some(mut e) = self.child.stderr.take() {
                e.read_to_string(&mut err).ok();
            }
            let status = self.child.wait()?;
            anyhow::bail!(
                "the MuJoCo process ({}) ended ({status}): {}",
                self.python,
                err.trim()
            );
        }
        serde_json::from_str(&line).with_context(|| format!("MuJoCo process said {line:?}"))
    }

    /// MuJoCo's physics steps/s over `seconds` of `mode` (`rollout`: `mujoco.rollout`, a C loop
    /// on one core; `single`: a Python loop over one MjData).
    fn rate(&mut self, mode: &str, seconds: f64) -> Result<f64> {
        let v = self.ask(&format!("{mode} {seconds}"))?;
        v["steps_per_second"]
            .as_f64()
            .with_context(|| format!("MuJoCo process: no steps_per_second in {v}"))
    }

    /// MuJoCo's [`Accuracy`] over `sim_seconds` of simulated time (untimed).
    fn accuracy(&mut self, sim_seconds: f64) -> Result<Accuracy> {
        let v = self.ask(&format!("accuracy {sim_seconds}"))?;
        serde_json::from_value(v.clone())
            .with_context(|| format!("MuJoCo process: not the accuracy figures: {v}"))
    }
}

impl Drop for MujocoSide {
    fn drop(&mut self) {
        // Between measurements it only waits for input: stop it.
        self.child.kill().ok();
        self.child.wait().ok();
    }
}

/// Runs `vgrasp bench physics`.
pub fn run(args: &PhysicsArgs) -> Result<()> {
    anyhow::ensure!(args.seconds > 0.0, "--seconds must be positive");
    anyhow::ensure!(args.agents > 0, "--agents must be at least 1");
    anyhow::ensure!(args.repeats > 0, "--repeats must be at least 1");
    let mut rng = Rng::seed_from_u64(0);
    let config = args.sim_config()?;
    let dt = config.dt;

    // the anchor scene, physics only, one core; alternating with MuJoCo when asked
    let mujoco_scenario = match (&args.mujoco, args.scenario.mujoco_name()) {
        (Some(_), None) => anyhow::bail!("--mujoco has no {:?} scenario", args.scenario),
        (Some(dir), Some(name)) => Some((dir, name)),
        (None, _) => None,
    };
    let mut mj = match mujoco_scenario {
        Some((dir, name)) => Some(MujocoSide::start(dir, &args.python, name)?),
        None => None,
    };
    let (mut ours, mut tips, mut pen, mut limit) = (Vec::new(), 0.0, 0.0f64, 0.0f64);
    let mut drift: Option<f64> = None;
    let (mut mj_rollout, mut ratios) = (Vec::new(), Vec::new());
    for _ in 0..args.repeats {
        let r = physics_rate(args.scenario, &config, args.seconds, &mut rng)?;
        ours.push(r.steps_per_second);
        tips += r.tips / args.repeats as f64;
        pen = pen.max(r.max_penetration);
        limit = limit.max(r.max_limit_violation);
        drift = r.sphere_drift.map(|d| drift.map_or(d, |m| m.max(d)));
        if let Some(side) = mj.as_mut() {
            let rollout = side.rate("rollout", args.seconds)?;
            mj_rollout.push(rollout);
            ratios.push(r.steps_per_second * dt / (rollout * side.dt));
        }
    }
    let physics = median(&mut ours);
    let mujoco = match mj.as_mut() {
        Some(side) => {
            let single = side.rate("single", args.seconds)?;
            let accuracy = side.accuracy(ACCURACY_SECONDS)?;
            let rollout = median(&mut mj_rollout);
            let ratio = median(&mut ratios);
            Some(MujocoReport {
                physics_steps_per_second: rollout,
                single_steps_per_second: single,
                dt: side.dt,
                sim_seconds_per_second: rollout * side.dt,
                ratio,
                pair_ratios: ratios,
                accuracy,
            })
        }
        None => None,
    };
    drop(mj); // MuJoCo is done: stop its process before the pool measurement

    // the pool, full control steps (observation, reward, metrics), 1 and 2 threads
    let mut cfg = EnvConfig::default();
    cfg.object.kinds = vec![ObjectKind::Sphere];
    cfg.substeps = anchor::substeps_at(dt);
    cfg.solver_iterations = config.solver_iterations;
    cfg.pgs_iterations = config.pgs_iterations;
    cfg.prediction_distance = config.prediction_distance;
    cfg.soft_ccd_prediction = config.soft_ccd_prediction;
    cfg.friction_in_bias_pass = config.friction_in_bias_pass;
    let reference = keyframed(GraspKind::Sphere, 30.0, 3.0);
    let spec = HandSpec::default();
    let pool_scenario = match args.scenario {
        Scenario::Closed => Scenario::Open, // residual actions of 0: the reference grasp
        s => s,
    };
    // one pool per thread count, measured in alternating pairs over the same two episodes
    // from the same reset and actions, so that each pair compares the same work
    let mut pools = [
        EnvPool::new(args.agents, 1, &cfg, &spec, &reference)?,
        EnvPool::new(args.agents, 2, &cfg, &spec, &reference)?,
    ];
    let mut rates = [Vec::new(), Vec::new()];
    let mut ratios = Vec::new();
    let mut actions = vec![0.0f32; args.agents * ACT_DIM];
    for _ in 0..args.repeats.max(1) {
        for (k, pool) in pools.iter_mut().enumerate() {
            pool.reset(Some(0));
            let rng = &mut Rng::seed_from_u64(1);
            let start = Instant::now();
            for _ in 0..POOL_STEPS {
                for i in 0..args.agents {
                    let t = targets(pool_scenario, rng);
                    for j in 0..ACT_DIM {
                        actions[i * ACT_DIM + j] = t[j] as f32;
                    }
                }
                pool.step(&actions)?;
            }
            rates[k].push((POOL_STEPS * args.agents) as f64 / start.elapsed().as_secs_f64());
        }
        let n = rates[1].len() - 1;
        ratios.push(rates[1][n] / rates[0][n]);
    }
    let pool_rates: std::collections::BTreeMap<String, f64> = [("1", &rates[0]), ("2", &rates[1])]
        .into_iter()
        .map(|(t, r)| (t.to_string(), median(&mut r.clone())))
        .collect();
    ratios.sort_by(f64::total_cmp);
    let report = PhysicsReport {
        scenario: args.scenario,
        dt,
        solver: [config.solver_iterations, config.pgs_iterations],
        prediction_distance: config.prediction_distance,
        soft_ccd_prediction: config.soft_ccd_prediction,
        friction_in_bias_pass: config.friction_in_bias_pass,
        physics_steps_per_second: physics,
        sim_seconds_per_second: physics * dt,
        pool_scaling: median(&mut ratios.clone()),
        pool_pair_ratios: ratios,
        pool_steps_per_second: pool_rates,
        mean_tips_in_contact: tips,
        max_penetration_mm: 1e3 * pen,
        max_limit_violation_deg: limit.to_degrees(),
        sphere_drift_mm: drift.map(|d| 1e3 * d),
        accuracy: accuracy(args.scenario, &config, ACCURACY_SECONDS)?,
        mujoco,
    };
    #[allow(clippy::print_stdout)]
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "scenario            {:?} (the MuJoCo anchor's scene; dt {:.5} s, {} steps per control step; {} x {} solver)",
            args.scenario, dt, cfg.substeps, config.solver_iterations, config.pgs_iterations
        );
        println!(
            "physics steps/s     {:.0} (one core, median of {}; {:.1} tips in contact, max penetration {:.2} mm, joints at most {:.2}° past their limits)",
            physics,
            args.repeats,
            report.mean_tips_in_contact,
            report.max_penetration_mm,
            report.max_limit_violation_deg
        );
        println!("sim seconds/s       {:.1}", report.sim_seconds_per_second);
        if let Some(d) = report.sphere_drift_mm {
            println!("sphere drift        {d:.2} mm (most over one measurement)");
        }
        if let Some(m) = &report.mujoco {
            println!(
                "MuJoCo, same run    {:.0} steps/s at dt {:.5} s (rollout, C loop; {:.0} Python loop), {:.1} sim seconds/s; ours / MuJoCo = {:.2}x in sim seconds/s ({})",
                m.physics_steps_per_second,
                m.dt,
                m.single_steps_per_second,
                m.sim_seconds_per_second,
                m.ratio,
                match (m.pair_ratios.first(), m.pair_ratios.last()) {
                    (Some(lo), Some(hi)) if m.pair_ratios.len() > 1 => format!(
                        "median of {} alternating pairs, {lo:.2}-{hi:.2}x",
                        m.pair_ratios.len()
                    ),
                    _ => "one pair".to_string(),
                }
            );
        }
        print_accuracy(
            &report.accuracy,
            report.mujoco.as_ref().map(|m| &m.accuracy),
        );
        for (t, r) in &report.pool_steps_per_second {
            println!(
                "pool steps/s        {:.0} ({} envs, {t} thread{})",
                r,
                args.agents,
                if t == "1" { "" } else { "s" }
            );
        }
        println!(
            "pool 2 / 1 threads  {:.2}x (median of {} alternating pairs, {:.2}-{:.2}x)",
            report.pool_scaling,
            report.pool_pair_ratios.len(),
            report.pool_pair_ratios.first().copied().unwrap_or(f64::NAN),
            report.pool_pair_ratios.last().copied().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

/// The accuracy figures of both engines side by side (ours alone without `--mujoco`).
#[allow(clippy::print_stdout)]
fn print_accuracy(ours: &Accuracy, mujoco: Option<&Accuracy>) {
    println!(
        "accuracy            over {ACCURACY_SECONDS} s of simulated time, untimed{}",
        if mujoco.is_some() {
            ": ours | MuJoCo, same scene"
        } else {
            ""
        }
    );
    let row = |name: &str, f: &dyn Fn(&Accuracy) -> Option<f64>, unit: &str| {
        let Some(a) = f(ours) else { return };
        match mujoco.and_then(f) {
            Some(b) => println!("  {name:<26} {a:>7.2} | {b:>7.2} {unit}"),
            None => println!("  {name:<26} {a:>7.2} {unit}"),
        }
    };
    row("max penetration", &|a| Some(a.max_penetration_mm), "mm");
    row("mean penetration", &|a| Some(a.mean_penetration_mm), "mm");
    row(
        "joint-limit overshoot",
        &|a| Some(a.max_limit_violation_deg),
        "°",
    );
    row("sphere drift", &|a| a.sphere_drift_mm, "mm");
    row("tips in contact", &|a| Some(a.mean_tips_in_contact), "");
    // printed with more digits: a good integrator keeps it within hundredths of a percent
    let Some(a) = ours.free_swing_energy_drift_pct else {
        return;
    };
    let margin = |a: &Accuracy| {
        a.free_swing_limit_margin_deg
            .map_or("?".to_string(), |m| format!("{m:.1}°"))
    };
    let swing = format!("free-swing energy ({} s)", anchor::SWING_SECONDS);
    match mujoco {
        Some(m) if m.free_swing_energy_drift_pct.is_some() => println!(
            "  {swing:<26} {a:>+7.4} | {:>+7.4} % (closest to a limit {} | {})",
            m.free_swing_energy_drift_pct.unwrap_or(f64::NAN),
            margin(ours),
            margin(m)
        ),
        _ => println!(
            "  {swing:<26} {a:>+7.4} % (closest to a limit {})",
            margin(ours)
        ),
    }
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

/// Our end-to-end training run: throughput and where its time went.
struct TrainRun {
    /// Env steps/s, learning included.
    sps: f64,
    steps: u64,
    /// Wall seconds collecting rollouts (environment and policy forward passes).
    rollout_seconds: f64,
    /// Of those, wall seconds inside the environments' steps (the pool: physics, observation,
    /// reward, metrics).
    env_step_seconds: f64,
    /// Wall seconds in the PPO updates.
    update_seconds: f64,
}

/// A [`vg_ppo::VecEnv`] that adds up the wall time of its `step`s: what of a rollout is the
/// environments (physics, observation, reward) rather than the policy and PPO's bookkeeping.
struct TimedEnv<E> {
    inner: E,
    step_seconds: f64,
}

impl<E: vg_ppo::VecEnv> vg_ppo::VecEnv for TimedEnv<E> {
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn scalar_names(&self) -> &[String] {
        self.inner.scalar_names()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), vg_ppo::EnvError> {
        self.inner.reset(seed, obs)
    }
    fn step(
        &mut self,
        actions: &[f32],
        out: &mut vg_ppo::StepBatch,
    ) -> Result<(), vg_ppo::EnvError> {
        let t = Instant::now();
        let r = self.inner.step(actions, out);
        self.step_seconds += t.elapsed().as_secs_f64();
        r
    }
}

/// Our end-to-end training throughput over `steps` steps of a fresh run.
fn our_training_sps(cfg: &vg_train::RunConfig, steps: u64) -> Result<TrainRun> {
    let reference = vg_train::Reference::bundled()?.motion;
    let spec = vg_train::hand_spec(&cfg.hand)?;
    let mut ppo_cfg = cfg.ppo.clone();
    ppo_cfg.total_timesteps = steps;
    let pool = EnvPool::new(cfg.agents, cfg.threads, &cfg.env, &spec, &reference)?;
    let mut env = TimedEnv {
        inner: vg_train::PoolEnv::new(pool, &cfg.env),
        step_seconds: 0.0,
    };
    let mut ppo = vg_ppo::Ppo::new(ppo_cfg, vg_ppo::EnvDims::of(&env), cfg.seed)?;
    let (mut rollout_seconds, mut update_seconds) = (0.0, 0.0);
    let start = Instant::now();
    while !ppo.is_finished() {
        let t = Instant::now();
        ppo.collect(&mut env)?;
        rollout_seconds += t.elapsed().as_secs_f64();
        let t = Instant::now();
        ppo.update()?;
        update_seconds += t.elapsed().as_secs_f64();
    }
    Ok(TrainRun {
        sps: ppo.global_step() as f64 / start.elapsed().as_secs_f64(),
        steps: ppo.global_step(),
        rollout_seconds,
        env_step_seconds: env.step_seconds,
        update_seconds,
    })
}

/// Runs `vgrasp bench train`.
pub fn run_train(args: &TrainBenchArgs) -> Result<()> {
    // default: the bundled policy's settings
    let mut cfg: vg_train::RunConfig = match &args.config {
        Some(path) => vg_train::RunConfig::read(path)?,
        None => vg_train::bundled::policy_config()?,
    };
    if let Some(a) = args.agents {
        anyhow::ensure!(a > 0, "--agents must be at least 1");
        cfg.agents = a;
    }
    let run = our_training_sps(&cfg, args.steps)?;
    let (ours, steps) = (run.sps, run.steps);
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
            // its progress lines go to our stderr: stdout carries only our report (`--json`)
            .stdout(std::io::stderr())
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
        "rollout_seconds": run.rollout_seconds,
        "env_step_seconds": run.env_step_seconds,
        "update_seconds": run.update_seconds,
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
        let total = run.rollout_seconds + run.update_seconds;
        println!(
            "      time: {:.1} s collecting rollouts ({:.0}%: {:.1} s stepping the environments, {:.1} s policy and bookkeeping), {:.1} s in PPO updates ({:.0}%)",
            run.rollout_seconds,
            100.0 * run.rollout_seconds / total,
            run.env_step_seconds,
            run.rollout_seconds - run.env_step_seconds,
            run.update_seconds,
            100.0 * run.update_seconds / total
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
