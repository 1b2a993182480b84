//! `vgrasp synth`: a keyframed grasp posed on the default skeleton, with estimator-like noise.
//! This is how the bundled inputs in `assets/motions/` are made (see `assets/README.md`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use vg_filter::angles::HandSkeleton;
use vg_filter::synth::{GraspKind, NoiseConfig, keyframed, noisy_keypoints};

use crate::fsutil::write_atomic;

/// A grasp kind, for the CLI.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Kind {
    /// Cylinder power grasp.
    Cylinder,
    /// Sphere grasp.
    Sphere,
    /// Thumb-index pinch.
    Pinch,
}

/// Arguments of `vgrasp synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Which grasp.
    #[arg(value_enum)]
    pub kind: Kind,
    /// Output: keypoints JSON (`.json`) or, with --clean, angles CSV (`.csv`).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Length, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Frame rate, frames/s.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the noiseless keyframed angles as CSV instead of noisy keypoints.
    #[arg(long)]
    pub clean: bool,
    /// Pose the keypoints on this hand's bone lengths: normal, long, short, irregular, or a
    /// spec TOML (default: the normal hand).
    #[arg(long)]
    pub hand: Option<String>,
}

/// Runs `vgrasp synth`.
pub fn run(args: &SynthArgs) -> Result<()> {
    if !(args.seconds > 0.0 && args.fps > 0.0 && args.seconds.is_finite() && args.fps.is_finite()) {
        bail!("--seconds and --fps must be positive");
    }
    let kind = match args.kind {
        Kind::Cylinder => GraspKind::Cylinder,
        Kind::Sphere => GraspKind::Sphere,
        Kind::Pinch => GraspKind::Pinch,
    };
    let motion = keyframed(kind, args.fps, args.seconds);
    let text = if args.clean {
        vg_filter::csv::write_csv(&motion)
    } else {
        let noise = NoiseConfig::default();
        let mut skeleton = HandSkeleton::default();
        if let Some(h) = &args.hand {
            let spec = vg_train::hand_spec(h)?;
            for (i, &f) in vg_filter::FINGERS.iter().enumerate() {
                skeleton.lengths[i] = spec.finger(f).scaled_lengths().map(|l| 100.0 * l);
            }
        }
        let kp = noisy_keypoints(&motion, &skeleton, &noise, args.seed);
        let meta = serde_json::json!({
            "source": "vgrasp synth",
            "grasp": kind.name(),
            "seed": args.seed,
            "noise": noise,
            "n_frames": kp.frames.len(),
            "n_detected": kp.detected(),
            "skeleton": "vg_filter::angles::HandSkeleton::default()",
            "bone_lengths_cm": skeleton.lengths,
            "hand": "right",
        });
        kp.to_json(meta)
    };
    write_atomic(&args.output, text.as_bytes())?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!(
            "wrote {} ({} frames, {})",
            args.output.display(),
            motion.len(),
            kind.name()
        );
    }
    Ok(())
}
