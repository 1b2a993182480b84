//! `vgrasp export`: a reference motion, or one episode of a policy, as BVH (the hand skeleton's
//! 20 joint angles; opens in Blender and reads back with `vgrasp reconstruct`) or as binary
//! glTF 2.0 (`.glb`: the animated hand and the object).
//!
//! **Sources.** `--reference REF.json` alone exports the reference's angles at its own frame
//! rate. `--run DIR` or `--policy FILE` runs one deterministic episode, the one
//! `vgrasp eval --episodes 1` evaluates with the same `--reference` (default: the bundled
//! motion), `--object`, `--lambda`, `--hand`, `--jitter` and `--seed`, and exports the simulated
//! angles at the control rate, one frame after reset and one per step.
//!
//! **BVH** ([`vg_filter::bvh::write_bvh`], the writer of `vgrasp reconstruct --export-bvh`): the
//! vgrasp skeleton with the chosen hand's knuckles (relative to the wrist, the middle of the
//! palm box's proximal edge) and phalanx lengths, in centimetres; the `vgrasp` bone mapping
//! reads it back.
//!
//! **glTF** ([`vg_viz::gltf::hand_glb`]): the animated hand and the object, one node per body
//! under a Z-up-to-Y-up root, one animation sampled at every frame.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use nalgebra::Isometry3;
use vg_env::GraspEnv;
use vg_filter::bvh::write_bvh;
use vg_filter::{Motion, NUM_JOINTS};
use vg_hand::HandSpec;
use vg_viz::gltf::{HandAnimation, hand_glb, skeleton_of};

use crate::fsutil::Staged;
use crate::learn::load_reference;
use vg_train::load_policy;
use vg_train::{evaluate, hand_spec};

/// Arguments of `vgrasp export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Reference motion: exported as it is, or, with --run or --policy, the motion the episode
    /// follows (default there: the policy's own; another one is refused unless
    /// --allow-other-reference).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// With --run or --policy: play the policy on a --reference other than its own.
    #[arg(long)]
    pub allow_other_reference: bool,
    /// The policy (with --run or --policy: export one episode of it) and the episode.
    #[command(flatten)]
    pub episode: crate::learn::EpisodeArgs,
    /// Output: `.bvh` (skeleton animation) or `.glb` (binary glTF 2.0).
    #[arg(short, long)]
    pub output: PathBuf,
}

/// What `vgrasp export` writes, from the output's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// BVH motion capture.
    Bvh,
    /// Binary glTF 2.0.
    Glb,
}

impl ExportFormat {
    /// The format of `path` from its extension (case-insensitive), or an error naming the file.
    pub fn of(path: &Path) -> Result<ExportFormat> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase());
        match ext.as_deref() {
            Some("bvh") => Ok(ExportFormat::Bvh),
            Some("glb") => Ok(ExportFormat::Glb),
            Some(e) => bail!(
                "{}: cannot export to .{e} files; name the output *.bvh (skeleton animation) or *.glb (binary glTF)",
                path.display()
            ),
            None => bail!(
                "{}: no extension; name the output *.bvh (skeleton animation) or *.glb (binary glTF)",
                path.display()
            ),
        }
    }
}

/// What `vgrasp export` exported.
struct Source {
    /// The joint angles, degrees.
    motion: Motion,
    /// The same as poses.
    animation: HandAnimation,
    /// The hand.
    spec: HandSpec,
    /// For the summary line.
    what: String,
}

/// The scene the environment puts the hand in, for a reference exported without an episode.
fn env_palm(spec: &HandSpec, reference: &Motion) -> Result<Isometry3<f64>> {
    let mut env = GraspEnv::new(vg_env::EnvConfig::default(), spec.clone(), reference)?;
    env.reset(Some(0));
    Ok(env.scene_state().context("a scene after reset")?.palm)
}

fn source(args: &ExportArgs) -> Result<Source> {
    if args.episode.run.is_none() && args.episode.policy.is_none() {
        let spec = hand_spec(args.episode.hand.as_deref().unwrap_or("normal"))?;
        let Some(path) = &args.reference else {
            bail!(
                "nothing to export: give --reference REF.json (a motion), or --run DIR or --policy FILE (one episode)"
            );
        };
        let motion = load_reference(path)?;
        let animation = HandAnimation::from_motion(&motion, &spec, env_palm(&spec, &motion)?)?;
        return Ok(Source {
            what: format!(
                "reference {}: {} frames at {} fps",
                path.display(),
                motion.len(),
                motion.fps
            ),
            motion,
            animation,
            spec,
        });
    }
    let loaded = load_policy(args.episode.run.as_deref(), args.episode.policy.as_deref())?;
    let mut cfg = loaded.config.clone();
    let chosen = loaded.reference(args.reference.as_deref(), args.allow_other_reference)?;
    let reference = chosen.reference;
    let hand = args
        .episode
        .hand
        .clone()
        .unwrap_or_else(|| cfg.hand.clone());
    let spec = hand_spec(&hand)?;
    let kind = crate::learn::object_kind(&args.episode.object, &args.episode.mesh, &mut cfg.env)?;
    let driver = loaded.driver();
    let case = args.episode.one_episode(&cfg.env, &hand, &reference, kind);
    let label = loaded.path.display().to_string();
    let (_, runs) = evaluate(&case, &driver, &label, true)?;
    let run = runs.into_iter().next().context("one episode")?;
    let hz = cfg.env.control_hz;
    let frames: Vec<[f64; NUM_JOINTS]> = run
        .frames
        .iter()
        .map(|f| f.joint_angles.map(f64::to_degrees))
        .collect();
    let motion = Motion::new(hz, frames)?;
    Ok(Source {
        what: format!(
            "policy {}, {} λ {}, seed {}: {} frames at {hz} Hz, Sim {:.2} %",
            loaded.path.display(),
            kind.name(),
            args.episode.lambda,
            args.episode.seed,
            motion.len(),
            100.0 * run.info.sim
        ),
        animation: HandAnimation::from_frames(&run.frames)?,
        motion,
        spec,
    })
}

/// Runs `vgrasp export`.
pub fn run(args: &ExportArgs) -> Result<()> {
    let format = ExportFormat::of(&args.output)?;
    if let Some(r) = &args.reference
        && !r.is_file()
    {
        bail!("{}: no such reference file", r.display());
    }
    // checks the destination folder before the work; nothing appears unless all went well
    let staged = Staged::new(&args.output)?;
    let src = source(args)?;
    let bytes = match format {
        ExportFormat::Bvh => write_bvh(&src.motion, &skeleton_of(&src.spec)).into_bytes(),
        ExportFormat::Glb => hand_glb(&src.animation)?,
    };
    std::fs::write(staged.path(), &bytes)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    let dest = staged.commit()?;
    #[allow(clippy::print_stderr)]
    {
        eprintln!("exported {}; wrote {}", src.what, dest.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_come_from_the_extension() {
        assert_eq!(
            ExportFormat::of(Path::new("a.BVH")).unwrap(),
            ExportFormat::Bvh
        );
        assert_eq!(
            ExportFormat::of(Path::new("x/a.glb")).unwrap(),
            ExportFormat::Glb
        );
        let e = ExportFormat::of(Path::new("a.fbx"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.fbx") && e.contains(".bvh"), "{e}");
        assert!(ExportFormat::of(Path::new("a")).is_err());
    }
}
