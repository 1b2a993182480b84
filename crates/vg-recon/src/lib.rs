//! Reconstruction as a library: a recording of a hand to the reference motion the controller
//! learns to follow (paper §3.1).
//!
//! [`read_input`] reads a keypoints JSON, a BVH (with an optional object track) or a CSV of the
//! 20 angles into joint angles, [`RawInput::selected`] keeps the chosen window and resamples it
//! to the control rate, and [`reconstruct`] runs the stages on it:
//!
//! 1. **raw**, the angles as read;
//! 2. **filtered**, after peak clipping (Eq. 1–2, [`vg_filter::clip::peak_clip`]);
//! 3. **optimized**, after the sliding-window CMA-ES offsets (Eq. 3,
//!    [`vg_cmaes::trajectory::optimize`]);
//! 4. **final**, bound to the joint limits of Table 1, and smoothed within them when
//!    `[final] smooth` is above 0 ([`FinalConfig`]).
//!
//! Every stage comes back with its figures ([`StageReport`]: jitter, largest step, Eq. 3's E1
//! and E2 as [`vg_cmaes::trajectory::energy`] computes them, limit violations, time) and the
//! CMA-ES windows with theirs ([`WindowReport`]).
//!
//! ```
//! use vg_filter::{Motion, NUM_JOINTS};
//! use vg_recon::{ReconstructConfig, Stage, reconstruct};
//!
//! // a closing grasp with one spike in joint 3
//! let frames = (0..60)
//!     .map(|t| {
//!         let mut f = [0.0; NUM_JOINTS];
//!         f.iter_mut().for_each(|a| *a = t as f64);
//!         if t == 30 {
//!             f[3] += 40.0;
//!         }
//!         f
//!     })
//!     .collect();
//! let raw = Motion::new(30.0, frames)?;
//! let mut cfg = ReconstructConfig::default();
//! cfg.cmaes.max_evals_per_problem = 400; // a quick search for the example
//! let rec = reconstruct(raw, &cfg, Stage::Final, |_, _| {})?;
//! assert_eq!(rec.stages.len(), 4);
//! let (raw, last) = (&rec.reports[0], rec.reports.last().unwrap());
//! assert!(last.max_step_deg < raw.max_step_deg);
//! # Ok::<(), anyhow::Error>(())
//! ```
//!
//! Videos are not read here: the pose step (MediaPipe, `vgrasp pose`) turns one into the
//! keypoints JSON that [`read_input`] reads.

mod input;

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use vg_filter::clip::{ClipConfig, peak_clip};
use vg_filter::limits::{JointLimits, Violations};
use vg_filter::{Motion, NUM_JOINTS};

pub use input::{
    InputFormat, InputOptions, RawInput, SuggestedMap, bvh_reading, detect_format, frame_of,
    input_format, is_video, read_input, read_keypoints, suggest_bvh_map,
};

/// The reconstruction stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Angles straight from the input.
    Raw,
    /// After peak clipping.
    Filtered,
    /// After the CMA-ES offsets.
    Optimized,
    /// After binding to the joint limits.
    Final,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 4] = [Stage::Raw, Stage::Filtered, Stage::Optimized, Stage::Final];

    /// The stage's name (`raw`, `filtered`, `optimized`, `final`).
    pub fn name(self) -> &'static str {
        ["raw", "filtered", "optimized", "final"][self as usize]
    }

    /// The stage called `name`.
    pub fn from_name(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// The reconstruction settings, as in a `--config` TOML file (every section optional).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ReconstructConfig {
    /// Peak-clipping thresholds (Eq. 2), degrees per frame.
    pub clip: ClipConfig,
    /// Sliding-window CMA-ES (Eq. 3).
    pub cmaes: vg_cmaes::trajectory::TrajectoryConfig,
    /// The final stage.
    #[serde(rename = "final")]
    pub final_stage: FinalConfig,
}

/// The final stage's settings (`[final]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct FinalConfig {
    /// Weight of the second differences when the optimized motion is bound to Table 1's
    /// limits ([`JointLimits::smooth_within`]; not the paper's, whose final stage only binds):
    /// the final angles are the nearest to the optimized ones, within the limits, with
    /// `smooth · Σ (z_{t+1} - 2 z_t + z_{t-1})²` added to the squared distance. Dimensionless
    /// (frames at the control rate); 0 only binds (the paper's). Default 3 (not the paper's),
    /// which halves a sinusoid of period about 8 frames (0.28 s at 30 Hz) and takes the jitter
    /// of the shared video's keypoints and of the ManipNet grasps down by more than half from
    /// the raw angles, where binding alone took it down by 13-44% (docs/reconstruction.md).
    pub smooth: f64,
}

impl FinalConfig {
    /// Checks `smooth`.
    pub fn validate(&self) -> Result<()> {
        let smooth = self.smooth;
        anyhow::ensure!(
            smooth.is_finite() && smooth >= 0.0,
            "final.smooth: must be a finite number >= 0, got {smooth}"
        );
        Ok(())
    }
}

impl Default for FinalConfig {
    fn default() -> Self {
        FinalConfig { smooth: 3.0 }
    }
}

impl ReconstructConfig {
    /// Reads a settings file (keys left out keep their defaults) and checks it.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let cfg: Self =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        cfg.validate()
            .with_context(|| format!("{}: invalid settings", path.display()))?;
        Ok(cfg)
    }

    /// The CMA-ES options a command line or a caller gives over the settings: a number of
    /// windows or a window length in frames (the last given wins), evaluations per window
    /// problem, and the seed.
    pub fn with_cmaes_overrides(
        mut self,
        windows: Option<usize>,
        window_frames: Option<usize>,
        budget: Option<u64>,
        seed: Option<u64>,
    ) -> Self {
        use vg_cmaes::trajectory::WindowSpec;
        if let Some(w) = windows {
            self.cmaes.windows = WindowSpec::Count(w);
        }
        if let Some(w) = window_frames {
            self.cmaes.windows = WindowSpec::Frames(w);
        }
        if let Some(b) = budget {
            self.cmaes.max_evals_per_problem = b;
        }
        if let Some(s) = seed {
            self.cmaes.seed = s;
        }
        self
    }

    /// Checks every section.
    pub fn validate(&self) -> Result<()> {
        self.clip.validate().context("clip")?;
        self.cmaes
            .validate()
            .map_err(|e| anyhow::anyhow!("cmaes: {e}"))?;
        self.final_stage.validate()
    }
}

/// Figures for one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageReport {
    /// The stage.
    pub stage: &'static str,
    /// Mean absolute second difference, degrees/frame².
    pub jitter_deg: f64,
    /// Largest per-frame change, degrees.
    pub max_step_deg: f64,
    /// Share of the frame-to-frame changes, of joints not resting at a Table-1 limit, below
    /// 0.001°: the flat runs of a staircase (a motion of flat runs joined by steps) or of a
    /// joint held still.
    pub still_share: f64,
    /// Eq. 3's E1 of the stage's motion: sum over frames of the L2 norm of the frame-to-frame
    /// change, degrees.
    pub e1: f64,
    /// Eq. 3's E2: sum over frames of the L2 norm of the difference from the filtered motion
    /// (the corrective offsets), degrees; 0 for the raw and filtered stages.
    pub e2: f64,
    /// Values outside the Table-1 limits, and the largest excess.
    pub limit_violations: Violations,
    /// Wall time of the stage, seconds.
    pub seconds: f64,
}

/// One CMA-ES window problem.
#[derive(Debug, Clone, Serialize)]
pub struct WindowReport {
    /// Problem number.
    pub index: usize,
    /// Frames optimised together (two windows), `[start, end)`.
    pub frames: [usize; 2],
    /// Frames whose offsets this problem fixed.
    pub kept: [usize; 2],
    /// Dimensions (frames × 20).
    pub dims: usize,
    /// Objective evaluations.
    pub evals: u64,
    /// Eq. 3 objective of the problem at its start.
    pub objective_init: f64,
    /// Eq. 3 objective of the problem at its end.
    pub objective_final: f64,
    /// Why the search stopped.
    pub stop: String,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Every stage's motion and figures.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    /// The motion after each stage run, in order (the raw stage first).
    pub stages: Vec<(Stage, Motion)>,
    /// The figures of each stage, in the same order.
    pub reports: Vec<StageReport>,
    /// The CMA-ES window problems (empty unless the optimized stage ran).
    pub windows: Vec<WindowReport>,
}

impl Reconstruction {
    /// The last stage run and its motion: the reference.
    pub fn result(&self) -> (Stage, &Motion) {
        let (s, m) = self.stages.last().expect("at least the raw stage");
        (*s, m)
    }

    /// The motion after `stage`, when it ran.
    pub fn stage(&self, stage: Stage) -> Option<&Motion> {
        self.stages
            .iter()
            .find(|(s, _)| *s == stage)
            .map(|(_, m)| m)
    }
}

/// How a reference was made, for its file's `provenance`: the input (path, format, what the
/// reader found), the stage, the hand, the settings, the versions and the reader's notes.
pub fn provenance(
    input: &RawInput,
    opts: &InputOptions,
    stage: Stage,
    cfg: &ReconstructConfig,
) -> serde_json::Value {
    serde_json::json!({
        "input": {
            "path": input.path.display().to_string(),
            "format": input.format,
            "details": input.details,
        },
        "stage": stage.name(),
        "hand": opts.hand,
        "config": cfg,
        "versions": {"vgrasp": env!("CARGO_PKG_VERSION"), "reference-schema": vg_filter::reference::VERSION},
        "notes": input.notes,
    })
}

fn flat(m: &Motion) -> Vec<f64> {
    m.frames.iter().flatten().copied().collect()
}

/// [`StageReport::still_share`] of `m`.
pub fn still_share(m: &Motion) -> f64 {
    const STILL_DEG: f64 = 1e-3;
    let l = JointLimits::table1();
    let at_limit = |j: usize, v: f64| v <= l.min[j] + STILL_DEG || v >= l.max[j] - STILL_DEG;
    let (mut still, mut n) = (0usize, 0usize);
    for w in m.frames.windows(2) {
        for j in 0..NUM_JOINTS {
            if at_limit(j, w[0][j]) && at_limit(j, w[1][j]) {
                continue;
            }
            n += 1;
            still += usize::from((w[1][j] - w[0][j]).abs() < STILL_DEG);
        }
    }
    if n == 0 { 0.0 } else { still as f64 / n as f64 }
}

/// The figures of `m`, with E2 against `filtered` (the motion the offsets are added to).
pub fn stage_report(
    stage: Stage,
    m: &Motion,
    filtered: Option<&Motion>,
    seconds: f64,
) -> Result<StageReport> {
    let y = flat(m);
    let (base, offsets) = match filtered {
        Some(f) => {
            let b = flat(f);
            anyhow::ensure!(b.len() == y.len(), "the stages differ in length");
            let x: Vec<f64> = y.iter().zip(&b).map(|(y, b)| y - b).collect();
            (b, x)
        }
        None => (y.clone(), vec![0.0; y.len()]),
    };
    let e = vg_cmaes::trajectory::energy(&base, &offsets, NUM_JOINTS, 1.0)
        .map_err(|e| anyhow::anyhow!("{} stage: {e}", stage.name()))?;
    Ok(StageReport {
        stage: stage.name(),
        jitter_deg: m.jitter(),
        max_step_deg: m.max_step(),
        still_share: still_share(m),
        e1: e.e1,
        e2: e.e2,
        limit_violations: JointLimits::table1().violations(m),
        seconds,
    })
}

/// Runs the stages on `raw` up to `until`. `on_window` is called after each CMA-ES window
/// problem with its report and the number of problems in all.
pub fn reconstruct(
    raw: Motion,
    cfg: &ReconstructConfig,
    until: Stage,
    mut on_window: impl FnMut(&WindowReport, usize),
) -> Result<Reconstruction> {
    cfg.validate()?;
    let reports = vec![stage_report(Stage::Raw, &raw, None, 0.0)?];
    let mut rec = Reconstruction {
        stages: vec![(Stage::Raw, raw)],
        reports,
        windows: Vec::new(),
    };
    if until >= Stage::Filtered {
        let t = Instant::now();
        let filtered = peak_clip(&rec.stages[0].1, &cfg.clip);
        let secs = t.elapsed().as_secs_f64();
        rec.reports.push(stage_report(
            Stage::Filtered,
            &filtered,
            Some(&filtered),
            secs,
        )?);
        rec.stages.push((Stage::Filtered, filtered));
    }
    if until >= Stage::Optimized {
        let t = Instant::now();
        let filtered = &rec.stages[1].1;
        let (optimized, windows) = optimize(filtered, &cfg.cmaes, &mut on_window)?;
        let secs = t.elapsed().as_secs_f64();
        rec.reports.push(stage_report(
            Stage::Optimized,
            &optimized,
            Some(filtered),
            secs,
        )?);
        rec.windows = windows;
        rec.stages.push((Stage::Optimized, optimized));
    }
    if until >= Stage::Final {
        let t = Instant::now();
        let bound = JointLimits::table1().smooth_within(&rec.stages[2].1, cfg.final_stage.smooth);
        let secs = t.elapsed().as_secs_f64();
        rec.reports.push(stage_report(
            Stage::Final,
            &bound,
            Some(&rec.stages[1].1),
            secs,
        )?);
        rec.stages.push((Stage::Final, bound));
    }
    Ok(rec)
}

/// Runs the sliding-window CMA-ES of Eq. 3 on `filtered` and applies the offsets.
pub fn optimize(
    filtered: &Motion,
    cfg: &vg_cmaes::trajectory::TrajectoryConfig,
    mut on_window: impl FnMut(&WindowReport, usize),
) -> Result<(Motion, Vec<WindowReport>)> {
    let y0 = flat(filtered);
    let total = vg_cmaes::trajectory::problem_ranges(filtered.len(), &cfg.windows)
        .map_err(|e| anyhow::anyhow!("cmaes.windows: {e}"))?
        .len();
    let mut reports = Vec::new();
    let result = vg_cmaes::trajectory::optimize(&y0, NUM_JOINTS, cfg, |p| {
        let r = WindowReport {
            index: p.index,
            frames: [p.frames.start, p.frames.end],
            kept: [p.kept.start, p.kept.end],
            dims: p.dims,
            evals: p.evals,
            objective_init: p.e_init,
            objective_final: p.e_final,
            stop: format!("{:?}", p.stop),
            seconds: p.wall_secs,
        };
        on_window(&r, total);
        reports.push(r);
    })
    .map_err(|e| anyhow::anyhow!("CMA-ES: {e}"))?;
    let y = result.apply(&y0);
    let frames = y
        .chunks_exact(NUM_JOINTS)
        .map(|c| std::array::from_fn(|j| c[j]))
        .collect();
    Ok((Motion::new(filtered.fps, frames)?, reports))
}
