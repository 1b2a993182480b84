//! `vgrasp experiment paper`: the paper's experiments (§6.2, Fig. 9, Tables 2-4, Fig. 13),
//! [`vg_train::experiment::paper`] behind the command line, with a progress bar per training
//! run, `--plan` and `--ray`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use vg_train::experiment::{PaperSettings, planned_runs, train_argv};

use crate::learn::MeshArgs;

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
    /// A mesh object (.obj, .stl, .ply, .glb, .gltf) to add to the shape table (Table 3) at
    /// λ = 0.75, beside the primitives; repeat for more. Training is unchanged.
    #[arg(long = "object", value_name = "MESH")]
    pub objects: Vec<PathBuf>,
    #[command(flatten)]
    pub mesh: MeshArgs,
    /// Root seed of the training runs.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// More training seeds of `ours` (beside --seed): the headline rows (Tables 2-4) then also
    /// give the mean ± std over all of them. Trained into RUNS/ours-sSEED.
    #[arg(long, value_delimiter = ',')]
    pub more_seeds: Vec<u64>,
    /// Evaluate the runs already in the runs folder (those with a policy.json) instead of
    /// training them again; their training time is read from their metrics.csv.
    #[arg(long)]
    pub reuse: bool,
    /// Print the training runs this command would make, as JSON (each run's label, folder and
    /// `vgrasp train` arguments), and stop: what `python -m vgrasp.ray experiment` hands out as
    /// Ray tasks before it evaluates them here with --reuse.
    #[arg(long)]
    pub plan: bool,
    /// Train the runs as tasks on a Ray cluster (`HOST:PORT`, or `local` for a Ray on this
    /// machine), then evaluate them here: `python -m vgrasp.ray experiment` with these same
    /// options, run by the set-up's `.venv-ray` (or `VGRASP_RAY_PYTHON`).
    #[arg(long, value_name = "ADDRESS", conflicts_with_all = ["plan", "reuse"])]
    pub ray: Option<String>,
}

/// The environment variable naming the Python that runs `vgrasp.ray`.
const RAY_PYTHON_ENV: &str = "VGRASP_RAY_PYTHON";

/// `VGRASP_RAY_PYTHON`, else the first `.venv-ray/bin/python` walking up from the executable's
/// folder, then from the current folder.
fn ray_python() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os(RAY_PYTHON_ENV).filter(|p| !p.is_empty()) {
        return Ok(PathBuf::from(p));
    }
    crate::pose::find_up(
        &crate::pose::search_starts(),
        Path::new(".venv-ray/bin/python"),
    )
    .with_context(|| {
        format!(
            "--ray: no Python with Ray (scripts/setup.sh makes .venv-ray; or set {RAY_PYTHON_ENV})"
        )
    })
}

/// `experiment paper --ray ADDRESS`: hands the command line, less `--ray`, to `vgrasp.ray`.
fn paper_on_ray(address: &str) -> Result<()> {
    let argv: Vec<String> = std::env::args().collect();
    let at = argv
        .iter()
        .position(|a| a == "paper")
        .context("--ray: the command line has no `paper`")?;
    let mut rest = Vec::new();
    let mut it = argv[at + 1..].iter();
    while let Some(a) = it.next() {
        if a == "--ray" {
            it.next();
        } else if !a.starts_with("--ray=") {
            rest.push(a.clone());
        }
    }
    let python = ray_python()?;
    let exe = std::env::current_exe().context("--ray: the vgrasp executable's path")?;
    let mut cmd = std::process::Command::new(&python);
    cmd.args(["-m", "vgrasp.ray", "experiment", "--vgrasp"])
        .arg(&exe);
    if address != "local" {
        cmd.args(["--address", address]);
    }
    cmd.arg("--").args(&rest);
    let status = cmd
        .status()
        .with_context(|| format!("--ray: cannot run {}", python.display()))?;
    anyhow::ensure!(
        status.success(),
        "--ray: {} -m vgrasp.ray experiment failed ({status})",
        python.display()
    );
    Ok(())
}

impl PaperArgs {
    /// The library's settings value.
    fn settings(&self) -> Result<PaperSettings> {
        Ok(PaperSettings {
            out: self.out.clone(),
            runs: self.runs.clone(),
            config: self.config.clone(),
            steps: self.steps,
            policy: self.policy.clone(),
            no_ablation: self.no_ablation,
            episodes: self.episodes,
            jitter: self.jitter,
            reference: self.reference.clone(),
            objects: self.objects.clone(),
            mesh: self.mesh.options()?,
            seed: self.seed,
            more_seeds: self.more_seeds.clone(),
            reuse: self.reuse,
            command: std::iter::once("vgrasp".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" "),
        })
    }
}

/// Runs `vgrasp experiment paper`.
pub fn paper(args: &PaperArgs, progress: bool) -> Result<()> {
    if let Some(address) = &args.ray {
        return paper_on_ray(address);
    }
    let start = std::time::Instant::now();
    let s = args.settings()?;
    if args.plan {
        let runs_dir = s.runs_dir();
        let plan: Vec<serde_json::Value> = planned_runs(&s)
            .iter()
            .map(|p| {
                let out = runs_dir.join(&p.label);
                serde_json::json!({
                    "label": p.label,
                    "mode": p.name,
                    "seed": p.seed,
                    "out": out.display().to_string(),
                    "train_argv": train_argv(&s, p, &out),
                })
            })
            .collect();
        #[allow(clippy::print_stdout)]
        {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "runs_dir": runs_dir.display().to_string(),
                    "runs": plan,
                }))?
            );
        }
        return Ok(());
    }
    let mut sinks = |p: &vg_train::experiment::Planned, cfg: &vg_train::RunConfig| {
        Box::new(crate::learn::ProgressSink::new(
            progress,
            &format!("train {}", p.label),
            cfg.ppo.total_timesteps,
        )) as Box<dyn vg_train::MetricsSink>
    };
    vg_train::experiment::paper(&s, &mut sinks, &crate::learn::ctrl_c_token())?;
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
