//! Evaluation: episodes of one object, size and hand played by a driver, summarised as the
//! paper's metrics (Sim, η over the episodes that grasped, the grasp rate, the hold test,
//! penetration), with the no-learning baseline beside them.

use anyhow::Result;
use serde::Serialize;
use vg_env::{EnvConfig, GraspEnv, ObjectKind};
use vg_filter::Motion;
use vg_hand::{HandSpec, Morphology};

use crate::episode::{Driver, EpisodeRun, run_episode};
use crate::util::mean_std;

/// The hand named `name`: a morphology (normal, long, short, irregular) or a spec TOML file.
pub fn hand_spec(name: &str) -> Result<HandSpec> {
    if name.ends_with(".toml") {
        // the read and parse errors name the file; a bad value does not
        return HandSpec::from_toml_file(name).map_err(|e| match e {
            vg_hand::HandError::Io { .. } | vg_hand::HandError::Parse { .. } => {
                anyhow::anyhow!("{e}")
            }
            _ => anyhow::anyhow!("{name}: {e}"),
        });
    }
    Ok(name
        .parse::<Morphology>()
        .map_err(|e| anyhow::anyhow!("--hand: {e}"))?
        .spec())
}

/// The sizes of the validation episodes (`scripts/select_policy.sh`, `vgrasp.validation`, the
/// hold target's check): never a report's.
pub const VALIDATION_LAMBDAS: [f64; 6] = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// The validation episodes' first seed (a report's are 1000-...).
pub const VALIDATION_SEED: u64 = 2000;
/// Validation episodes a size.
pub const VALIDATION_EPISODES: usize = 10;
/// The validation episodes' placement noise, m (`vgrasp eval`'s default).
pub const VALIDATION_JITTER: f64 = 0.005;

/// A mesh object's options over what its settings say (`vgrasp`'s `--object-scale`,
/// `--object-density`, `--object-orientation` and `--object-open`); `None` keeps the setting.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshOptions {
    /// Metres per file unit.
    pub scale: Option<f64>,
    /// Density, kg/m³.
    pub density: Option<f64>,
    /// Rotation into the palm frame, degrees about the palm's X, Y and Z.
    pub orientation: Option<[f64; 3]>,
    /// What an open or non-manifold mesh gets.
    pub open: Option<vg_mesh::OpenMesh>,
}

impl MeshOptions {
    /// Whether any option is given.
    pub fn any(&self) -> bool {
        *self != MeshOptions::default()
    }

    /// Applies the options to `object`'s mesh; an option without a mesh is an error.
    pub fn apply(&self, object: &mut vg_env::ObjectConfig) -> Result<()> {
        let Some(m) = object.mesh.as_mut() else {
            if self.any() {
                anyhow::bail!(
                    "--object-scale, --object-density, --object-orientation and --object-open need a mesh --object (.obj, .stl, .ply, .glb or .gltf)"
                );
            }
            return Ok(());
        };
        if let Some(v) = self.scale {
            m.scale = v;
        }
        if let Some(v) = self.density {
            m.density = v;
        }
        if let Some(v) = self.orientation {
            m.orientation = v;
        }
        if let Some(v) = self.open {
            m.open = v;
        }
        m.validate().map_err(|e| anyhow::anyhow!("{e}"))
    }
}

/// The object `arg` names for `env`: a primitive's name, or a mesh file `env` then uses (with
/// `mesh`'s options); the mesh is read and checked here, so a bad file fails before any work.
pub fn object_kind(arg: &str, mesh: &MeshOptions, env: &mut EnvConfig) -> Result<ObjectKind> {
    let kind = if vg_env::ObjectConfig::is_mesh_path(arg) {
        env.object.use_mesh(std::path::Path::new(arg));
        ObjectKind::Mesh
    } else {
        arg.parse::<ObjectKind>()?
    };
    mesh.apply(&mut env.object)?;
    if let Some(m) = &env.object.mesh
        && kind == ObjectKind::Mesh
    {
        vg_mesh::ObjectMesh::load(m)?;
    }
    Ok(kind)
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
    /// First step each fingertip (thumb first) touched the object; `null` for one that never
    /// did ([`vg_env::EpisodeInfo::tip_first_contact_step`]).
    pub tip_first_contact_step: [Option<usize>; 5],
    /// Where the palm ended relative to its start (start palm frame, mm): zero with a fixed
    /// wrist.
    pub wrist_offset_mm: [f64; 3],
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
    /// Mean, over the episodes that grasped, of the steps between the first fingertip's first
    /// contact and the last fingertip's first contact (η is read then or later, once all five
    /// touch at once); `None` when none grasped. A wide spread reads η while the early tips
    /// press or slide.
    pub tip_arrival_spread_steps: Option<f64>,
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
    /// Its size variants ([`crate::Reference::sizes`]; empty for none).
    pub sizes: &'a [vg_env::SizeVariant],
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
    driver: &Driver<'_>,
    label: &str,
    record: bool,
) -> Result<(EvalSummary, Vec<EpisodeRun>)> {
    anyhow::ensure!(case.episodes > 0, "--episodes must be at least 1");
    let mut env_cfg = case.env.clone();
    env_cfg.object.position_noise = case.jitter;
    env_cfg.object.validate()?;
    let spec = hand_spec(case.hand)?;
    let mut env = GraspEnv::with_size_variants(env_cfg, spec, case.reference, case.sizes)?;
    env.set_object(case.kind, case.lambda)?;
    let (mut out, mut recorded) = (Vec::new(), Vec::new());
    let mut hold_info = None;
    for e in 0..case.episodes {
        let run = run_episode(&mut env, driver, case.seed + e as u64, record)?;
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
            tip_first_contact_step: ep.tip_first_contact_step,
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
    let spreads: Vec<f64> = out
        .iter()
        .filter(|e| e.grasped)
        .filter_map(|e| {
            let first: Option<Vec<usize>> = e.tip_first_contact_step.iter().copied().collect();
            let first = first?;
            let (lo, hi) = (first.iter().min()?, first.iter().max()?);
            Some((hi - lo) as f64)
        })
        .collect();
    let summary = EvalSummary {
        object: case.env.object.label(case.kind),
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
        tip_arrival_spread_steps: (!spreads.is_empty()).then(|| mean_std(&spreads).0),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The arrival spread is the mean, over the grasped episodes, of the steps between the
    /// first and the last fingertip's first contact, every tip having touched by the grasp.
    #[test]
    fn the_tips_arrival_spread_is_that_of_the_episodes() {
        let cfg = crate::bundled::config().unwrap();
        let reference = crate::bundled::reference().unwrap();
        let case = EvalCase {
            env: &cfg.env,
            hand: &cfg.hand,
            reference: &reference.motion,
            sizes: &reference.sizes,
            kind: ObjectKind::Sphere,
            lambda: 0.75,
            jitter: 0.005,
            episodes: 4,
            seed: 7,
        };
        let (s, _) = evaluate(&case, &Driver::Zero, "baseline", false).unwrap();
        assert!(s.grasp_rate > 0.0, "the baseline grasps the 6 cm sphere");
        let mut spreads = Vec::new();
        for e in s.per_episode.iter().filter(|e| e.grasped) {
            let first: Vec<usize> = e
                .tip_first_contact_step
                .iter()
                .map(|f| f.unwrap())
                .collect();
            let g = e.all_tips_step.unwrap();
            assert!(first.iter().all(|&f| f <= g), "{first:?} after {g}");
            spreads.push((first.iter().max().unwrap() - first.iter().min().unwrap()) as f64);
        }
        let want = spreads.iter().sum::<f64>() / spreads.len() as f64;
        assert_eq!(s.tip_arrival_spread_steps, Some(want));
    }
}
