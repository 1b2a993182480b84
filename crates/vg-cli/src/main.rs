//! `vgrasp`: video of a human grasp → reference motion → physics hand.

mod adapt;
mod bench;
mod demo;
mod experiment;
mod export;
mod fsutil;
mod handcmd;
mod learn;
mod object;
mod onnx;
mod pipeline;
mod plotcmd;
mod pose;
mod reconstruct;
mod record;
mod render;
mod synth;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Turns a video of a human hand grasping something into a reference motion for a physics hand.
#[derive(Parser)]
#[command(name = "vgrasp", version, about, propagate_version = true)]
struct Cli {
    /// More log output (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// No progress bars.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole pipeline on the bundled defaults: reconstruct, evaluate on three objects,
    /// render a PNG and a GIF, record an MCAP.
    Demo(demo::DemoArgs),
    /// Video → per-frame 3D hand keypoints (MediaPipe Hands, offline).
    Pose(PoseArgs),
    /// Recording in, controller out: reconstruct, train, evaluate against the baseline, render
    /// and record, into one run folder.
    Learn(Box<pipeline::LearnArgs>),
    /// Train a grasping policy with PPO.
    Train(Box<learn::TrainArgs>),
    /// Evaluate a policy: Sim, eta, hold test, penetration.
    Eval(Box<learn::EvalArgs>),
    /// The run settings: `vgrasp config show` prints what a run would use, and where each value
    /// came from.
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Benchmarks (`vgrasp bench physics`).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Plots: an evaluation sweep over λ and hands, or one episode's joint angles.
    #[command(subcommand)]
    Plot(plotcmd::PlotCommand),
    /// The paper's experiments (`vgrasp experiment paper`).
    #[command(subcommand)]
    Experiment(ExperimentCommand),
    /// Write a synthetic keyframed grasp with estimator-like noise (the bundled defaults).
    Synth(synth::SynthArgs),
    /// Video, keypoints, BVH or CSV → the reference motion (angles, filter, CMA-ES, limits).
    Reconstruct(Box<reconstruct::ReconstructArgs>),
    /// Bind a reference motion to the physics hand: its closure reshaped to cage the training
    /// distribution's sphere (the paper's data adaption, §6.1.2).
    Adapt(Box<adapt::AdaptArgs>),
    /// Render an episode to a PNG (one frame) or a GIF (offscreen, wgpu; llvmpipe on a CPU).
    Render(Box<render::RenderArgs>),
    /// Export a reference motion or one policy episode as BVH or binary glTF (.glb).
    Export(Box<export::ExportArgs>),
    /// Hands fitted to a recording (`vgrasp hand fit keypoints.json -o myhand.toml`).
    #[command(subcommand)]
    Hand(handcmd::HandCommand),
    /// What a mesh file becomes as a grasp object: size, volume, mass, centre of mass and
    /// collision hulls; a preview PNG with -o.
    Object(Box<object::ObjectArgs>),
    /// Write a trained policy as ONNX (input `obs`, output `action`), through the Python package.
    ExportPolicy(onnx::ExportPolicyArgs),
}

/// What to do with the settings.
#[derive(Subcommand)]
enum ConfigCommand {
    /// Print the resolved run settings (the defaults, a --config file, the options, or a
    /// --run's config.toml), each key with its source.
    Show(Box<learn::ConfigShowArgs>),
}

/// Which experiments.
#[derive(Subcommand)]
enum ExperimentCommand {
    /// Ablation (Fig. 9, Table 2), shapes (Table 3), sizes (Table 4 and a sweep) and
    /// retargeting (Fig. 13), written up as results.md beside the paper's figures.
    Paper(Box<experiment::PaperArgs>),
}

/// What to benchmark.
#[derive(Subcommand)]
enum BenchCommand {
    /// Physics steps/s of the hand on one core, and the env pool's control steps/s.
    Physics(bench::PhysicsArgs),
    /// End-to-end training throughput (learning included), optionally against SB3 + MuJoCo in
    /// the same run.
    Train(bench::TrainBenchArgs),
}

/// Arguments of `vgrasp pose`.
#[derive(clap::Args)]
struct PoseArgs {
    /// The video (any format OpenCV reads: mp4, mov, avi, ...).
    video: std::path::PathBuf,
    /// Output keypoints JSON.
    #[arg(short, long, default_value = "keypoints.json")]
    output: std::path::PathBuf,
    /// Which hand to track.
    #[arg(long, value_enum, default_value_t = pose::Hand::Right)]
    hand: pose::Hand,
    /// The video is mirrored (a selfie view): handedness labels are taken literally and the
    /// keypoints' x is negated to restore the real hand's geometry.
    #[arg(long)]
    mirrored: bool,
    /// MediaPipe's minimum detection confidence.
    #[arg(long, default_value_t = 0.5)]
    min_detection_confidence: f64,
    /// MediaPipe's minimum tracking confidence.
    #[arg(long, default_value_t = 0.5)]
    min_tracking_confidence: f64,
    /// MediaPipe's model complexity (0 or 1).
    #[arg(long, default_value_t = 1)]
    model_complexity: u8,
    /// Stop after this many frames.
    #[arg(long)]
    max_frames: Option<usize>,
    /// 2 when both hands are in view: the wanted hand is then followed by its wrist's
    /// continuity, not by each frame's handedness label (1, the default, reproduces the
    /// reference keypoints).
    #[arg(long, default_value_t = 1)]
    max_hands: u8,
}

fn run_pose(args: &PoseArgs, progress: bool) -> anyhow::Result<()> {
    let opts = pose::PoseOptions {
        hand: args.hand,
        mirrored: args.mirrored,
        min_detection_confidence: args.min_detection_confidence,
        min_tracking_confidence: args.min_tracking_confidence,
        model_complexity: args.model_complexity,
        max_frames: args.max_frames,
        max_hands: args.max_hands,
    };
    let staged = fsutil::Staged::new(&args.output)?;
    let s = pose::run_pose(&args.video, staged.path(), &opts, progress)?;
    let dest = staged.commit()?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "{} frames, {} with a detected hand, {:.1} s ({:.1} frames/s); wrote {}",
            s.n_frames,
            s.n_detected,
            s.seconds,
            s.n_frames as f64 / s.seconds.max(1e-9),
            dest.display()
        );
    }
    Ok(())
}

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .format_timestamp(None)
        .init();
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args, !cli.quiet),
        Command::Pose(args) => run_pose(&args, !cli.quiet),
        Command::Synth(args) => synth::run(&args),
        Command::Adapt(args) => adapt::run(&args),
        Command::Learn(args) => pipeline::run(&args, !cli.quiet),
        Command::Train(args) => learn::train(&args, !cli.quiet),
        Command::Eval(args) => learn::eval(&args),
        Command::Config(ConfigCommand::Show(args)) => learn::config_show(&args),
        Command::Bench(BenchCommand::Physics(args)) => bench::run(&args),
        Command::Bench(BenchCommand::Train(args)) => bench::run_train(&args),
        Command::Plot(cmd) => plotcmd::run(&cmd),
        Command::Experiment(ExperimentCommand::Paper(args)) => experiment::paper(&args, !cli.quiet),
        Command::Reconstruct(args) => reconstruct::run(&args, !cli.quiet),
        Command::Render(args) => render::run(&args),
        Command::Export(args) => export::run(&args),
        Command::Object(args) => object::run(&args),
        Command::Hand(cmd) => handcmd::run(&cmd),
        Command::ExportPolicy(args) => onnx::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            #[allow(clippy::print_stderr)]
            if let Some(i) = e.downcast_ref::<learn::Interrupted>() {
                eprintln!("{i}");
                // the shell's status for a process stopped by SIGINT
                ExitCode::from(130)
            } else {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        }
    }
}
