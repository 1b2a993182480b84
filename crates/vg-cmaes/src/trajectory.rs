//! Sliding-window trajectory optimisation of the paper's Eq. 3.
//!
//! A motion is `n` frames of `d` joint angles `r_t` (degrees), flat and row-major. We look for
//! offsets `x_t` (degrees, `|x_t^i| <= chi`) that make `y_t = r_t + x_t` smooth while staying
//! close to `r`:
//!
//! ```text
//! E(x) = E1 + w E2,   E1 = sum_{t=1}^{n-1} ||y_t - y_{t-1}||,   E2 = sum_{t=0}^{n-1} ||x_t||
//! ```
//!
//! with L2 norms over the `d` joints. The frames are split into consecutive windows
//! ([`WindowSpec`]); problem `k` optimises windows `k` and `k + 1` (frames `[a, b)`, `(b - a) d`
//! dimensions) with CMA-ES on
//!
//! ```text
//! E_k(X) = sum_{t=a+1}^{b-1} ||y_t - y_{t-1}|| + [a > 0] ||y_a - y*_{a-1}|| + w sum_{t=a}^{b-1} ||x_t||
//! ```
//!
//! where `y*_{a-1}` is the final frame before the problem. Problem 0 starts from zero offsets;
//! each later problem starts from the previous problem's optimised second window, followed by
//! zeros. After problem `k` the offsets of window `k` are final; the last problem keeps both
//! of its windows. This matches `common.py`/`run_cmaes.py` of the reference benchmark.
//!
//! Only the current problem's CMA-ES state is alive, so memory is `O(n d)` for the result plus
//! `O(window)` for the search.

use std::ops::Range;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::cmaes::{Cmaes, StopReason};
use crate::config::{Bound, BoundHandling, CmaesConfig, Covariance, StepSize};
use crate::error::CmaesError;

/// How the frames are split into windows.
///
/// Both split like `numpy.array_split`: window sizes differ by at most one frame, the longer
/// windows first. In TOML: `windows = { frames = 8 }` or `windows = { count = 16 }`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WindowSpec {
    /// This many windows (capped at the number of frames), as in the paper (16).
    Count(usize),
    /// Windows of at most this many frames: `ceil(n / frames)` windows. Keeps the problem size
    /// (`2 frames d` dimensions) independent of the motion's length.
    Frames(usize),
}

impl WindowSpec {
    /// The windows of a motion of `n_frames` frames, in order, covering `0..n_frames`.
    ///
    /// # Errors
    /// [`CmaesError::InvalidWindows`] for a count or length of zero.
    pub fn split(&self, n_frames: usize) -> Result<Vec<Range<usize>>, CmaesError> {
        let count = match *self {
            Self::Count(0) => return Err(CmaesError::InvalidWindows("count")),
            Self::Frames(0) => return Err(CmaesError::InvalidWindows("length")),
            Self::Count(k) => k.min(n_frames),
            Self::Frames(len) => n_frames.div_ceil(len),
        };
        if count == 0 {
            return Ok(Vec::new());
        }
        let (base, extra) = (n_frames / count, n_frames % count);
        let mut start = 0;
        Ok((0..count)
            .map(|i| {
                let len = base + usize::from(i < extra);
                let w = start..start + len;
                start += len;
                w
            })
            .collect())
    }
}

/// The frames one window problem optimises and the frames whose offsets it finalises.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProblemRange {
    /// Frames `[a, b)` optimised (two consecutive windows, or the only window).
    pub frames: Range<usize>,
    /// Frames whose offsets are final after this problem: the first window, or both windows
    /// for the last problem.
    pub kept: Range<usize>,
}

/// The window problems of a motion of `n_frames` frames, in the order they are solved.
///
/// With `W` windows there are `W - 1` problems; a single window gives one problem over it; no
/// frames give none.
///
/// # Errors
/// [`CmaesError::InvalidWindows`].
pub fn problem_ranges(n_frames: usize, spec: &WindowSpec) -> Result<Vec<ProblemRange>, CmaesError> {
    let windows = spec.split(n_frames)?;
    if windows.len() == 1 {
        return Ok(vec![ProblemRange {
            frames: windows[0].clone(),
            kept: windows[0].clone(),
        }]);
    }
    let last = windows.len().saturating_sub(2);
    Ok(windows
        .windows(2)
        .enumerate()
        .map(|(k, pair)| ProblemRange {
            frames: pair[0].start..pair[1].end,
            kept: if k == last {
                pair[0].start..pair[1].end
            } else {
                pair[0].clone()
            },
        })
        .collect())
}

/// Settings of the sliding-window optimisation. All fields have defaults.
///
/// ```toml
/// windows = { frames = 3 }
/// sigma = 0.3
/// chi = 7.0
/// w = 1.0
/// max-evals-per-problem = 6000
/// covariance = "separable"
/// seed = 1
/// ```
///
/// # Choice of the default windows and budget
///
/// Measured with `examples/eq3_bench.rs` on the reference motion of
/// `shared/bench/cmaes-eq3` (621 frames x 20 joints, `w = 1`, `sigma = 0.3`, `chi = 7`,
/// seed 1; the exact optimum of the whole sequence is `E = 5723.70`, zero offsets give
/// `E = 6106.51`), release build, one thread on the 2-core dev machine while other builds ran
/// (so wall times reach twice the CPU time; CPU is the firmer figure):
///
/// | windows | dims | budget | step size | total evals | CPU | wall | E | gap |
/// |---|---|---|---|---|---|---|---|---|
/// | 16 (count; the paper) | 1560 | 20000 | TPA | 300k | 7.0-8.2 s | 8.3-15.7 s | 5796.0 | +1.26% |
/// | 78 (count; 7-8 frames) | 280-320 | 20000 | TPA/CSA | 1.54M | 6.6-9.0 s | 10.5-15.2 s | 5726.9 | +0.06% |
/// | 8 frames | 320 | 6000 | TPA | 462k | | 3.3 s | 5752.0 | +0.50% |
/// | 4 frames | 160 | 6000 | CSA | 931k | | 3.2 s | 5730.4 | +0.12% |
/// | **3 frames** | **120** | **6000** | **CSA** | **1.24M** | **2.2-2.8 s** | **1.6-4.9 s** | **5726.7** | **+0.05%** |
/// | 2 frames | 80 | 6000 | CSA | 1.86M | | 3.2 s | 5728.0 | +0.08% |
/// | 3 frames | 120 | 4000 | CSA | 827k | | 2.7 s | 5732.5 | +0.15% |
///
/// For comparison, pycma 4.5's sep-CMA-ES (`run_cmaes.py --diag`) on the 16-window setting
/// took 120-121 s CPU (181-233 s wall) in the same session (+1.40%), 15x the CPU time of this
/// crate; the reference table gives 238 s for 78 windows (+0.05%). With TPA, separable CMA and
/// the same budgets, this implementation reaches pycma's accuracy; with CSA in 1560 dimensions
/// it stalls at +4.3% (the step size adapts too slowly).
///
/// The run time is about proportional to evaluations x dimensions, i.e. to
/// `2 n d x budget` whatever the window length, so within a fixed time shorter windows get more
/// evaluations per dimension and converge further; below 3 frames the windowing itself starts
/// to cost accuracy. Hence windows of 3 frames (a window *length*, so that the problem size
/// does not grow with the motion) and 6000 evaluations per problem: 0.05% above the exact
/// optimum in 2-3 s of CPU for 621 frames (about 4 ms a frame). Seeds 2 and 3 give the same
/// gap to within 0.005%.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// Window split. Default `{ frames = 3 }` (problems of 6 frames, `6 d` dimensions; see the
    /// table above); the paper uses `{ count = 16 }`.
    pub windows: WindowSpec,
    /// Initial CMA-ES step size, degrees. Default `0.3` (the paper); e.g. `sigma = 0.5`.
    pub sigma: f64,
    /// Bound on every offset, degrees: `|x_t^i| <= chi`. Default `7.0` (the paper); e.g.
    /// `chi = 5.0`.
    pub chi: f64,
    /// Weight of the offset term E2 in `E = E1 + w E2`, dimensionless. Default `1.0`; e.g.
    /// `w = 0.1`.
    pub w: f64,
    /// CMA-ES evaluation budget of each window problem. Default `6000`; e.g.
    /// `max-evals-per-problem = 20000` (the paper's setting as run by the benchmark).
    pub max_evals_per_problem: u64,
    /// Covariance model. Default `"separable"` (full covariance cost pycma 3-19x the time for
    /// no gain on this problem); e.g. `covariance = "full"`.
    pub covariance: Covariance,
    /// Step-size adaptation. Default `"auto"`: CSA below 300 dimensions (windows of up to 7
    /// frames of 20 joints), TPA from 300, as pycma; e.g. `step-size = "tpa"`.
    pub step_size: StepSize,
    /// CMA-ES population size per problem. Default `None`: `4 + floor(3 ln dims)`.
    pub popsize: Option<usize>,
    /// How candidates are kept within `[-chi, chi]`. Default `"transform"` (as the reference
    /// pycma runs); e.g. `bound-handling = "reflect"`.
    pub bound_handling: BoundHandling,
    /// Root seed; problem `k` runs CMA-ES with a seed derived from `(seed, k)`. Default `0`.
    pub seed: u64,
    /// CMA-ES `tol-fun` of each problem, in units of E. Default `1e-11`.
    pub tol_fun: f64,
    /// CMA-ES `tol-x` of each problem, degrees. Default `1e-11`.
    pub tol_x: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            windows: WindowSpec::Frames(3),
            sigma: 0.3,
            chi: 7.0,
            w: 1.0,
            max_evals_per_problem: 6000,
            covariance: Covariance::Separable,
            step_size: StepSize::Auto,
            popsize: None,
            bound_handling: BoundHandling::Transform,
            seed: 0,
            tol_fun: 1e-11,
            tol_x: 1e-11,
        }
    }
}

impl TrajectoryConfig {
    /// The CMA-ES settings of problem `k`.
    #[must_use]
    pub fn problem_cmaes_config(&self, k: usize) -> CmaesConfig {
        CmaesConfig {
            sigma: self.sigma,
            popsize: self.popsize,
            max_evals: Some(self.max_evals_per_problem),
            seed: problem_seed(self.seed, k),
            covariance: self.covariance,
            step_size: self.step_size,
            active: true,
            lower: Some(Bound::Scalar(-self.chi)),
            upper: Some(Bound::Scalar(self.chi)),
            bound_handling: self.bound_handling,
            target: None,
            tol_fun: self.tol_fun,
            tol_x: self.tol_x,
        }
    }

    /// Checks the settings (a positive `chi`, a finite `w` of at least 0, a non-zero budget).
    ///
    /// # Errors
    /// The [`CmaesError`] naming the first bad setting.
    pub fn validate(&self) -> Result<(), CmaesError> {
        if !(self.chi.is_finite() && self.chi > 0.0) {
            return Err(CmaesError::InvalidParameter {
                name: "chi",
                expected: "finite and > 0",
                value: self.chi,
            });
        }
        if !(self.w.is_finite() && self.w >= 0.0) {
            return Err(CmaesError::InvalidParameter {
                name: "w",
                expected: "finite and >= 0",
                value: self.w,
            });
        }
        if self.max_evals_per_problem == 0 {
            return Err(CmaesError::InvalidMaxEvals);
        }
        Ok(())
    }
}

/// SplitMix64 finaliser: decorrelates the seeds of consecutive problems.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The CMA-ES seed of problem `k` under root seed `seed`.
#[must_use]
pub fn problem_seed(seed: u64, k: usize) -> u64 {
    splitmix64(seed ^ splitmix64(k as u64))
}

/// Eq. 3's terms for a whole sequence: `total = e1 + w e2`, in degrees.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Energy {
    /// `E = E1 + w E2`.
    pub total: f64,
    /// Smoothness `E1 = sum_t ||y_t - y_{t-1}||`.
    pub e1: f64,
    /// Offset size `E2 = sum_t ||x_t||`.
    pub e2: f64,
}

fn check_frames(what: &'static str, values: &[f64], d: usize) -> Result<(), CmaesError> {
    if d == 0 {
        return Err(CmaesError::ZeroFrameWidth);
    }
    if !values.len().is_multiple_of(d) {
        return Err(CmaesError::FrameShape {
            what,
            len: values.len(),
            d,
        });
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(CmaesError::NonFiniteFrame { index, value });
    }
    Ok(())
}

/// Eq. 3 of the whole sequence for `offsets` (same shape as `frames`, flat `n x d`, degrees).
///
/// # Errors
/// [`CmaesError::ZeroFrameWidth`], [`CmaesError::FrameShape`], [`CmaesError::OffsetsLength`]
/// or [`CmaesError::NonFiniteFrame`].
pub fn energy(frames: &[f64], offsets: &[f64], d: usize, w: f64) -> Result<Energy, CmaesError> {
    check_frames("frames", frames, d)?;
    check_frames("offsets", offsets, d)?;
    if offsets.len() != frames.len() {
        return Err(CmaesError::OffsetsLength {
            expected: frames.len(),
            got: offsets.len(),
        });
    }
    let (mut e1, mut e2) = (0.0, 0.0);
    let rows = frames.chunks_exact(d).zip(offsets.chunks_exact(d));
    let mut prev: Option<(&[f64], &[f64])> = None;
    for (r, x) in rows {
        e2 += x.iter().map(|v| v * v).sum::<f64>().sqrt();
        if let Some((rp, xp)) = prev {
            let s: f64 = r
                .iter()
                .zip(x)
                .zip(rp.iter().zip(xp))
                .map(|((r, x), (rp, xp))| {
                    let dy = (r + x) - (rp + xp);
                    dy * dy
                })
                .sum();
            e1 += s.sqrt();
        }
        prev = Some((r, x));
    }
    Ok(Energy {
        total: e1 + w * e2,
        e1,
        e2,
    })
}

/// The objective `E_k` of one window problem, evaluated without allocation.
struct WindowObjective {
    d: usize,
    /// `m x d`: row 0 is `r_a - y*_{a-1}` (unused without a previous frame), row `t` is
    /// `r_{a+t} - r_{a+t-1}`.
    dr: Vec<f64>,
    has_prev: bool,
    w: f64,
}

impl WindowObjective {
    fn new(r: &[f64], d: usize, y_prev: Option<&[f64]>, w: f64) -> Self {
        let mut dr = vec![0.0; r.len()];
        if let Some(yp) = y_prev {
            for ((o, a), b) in dr[..d].iter_mut().zip(&r[..d]).zip(yp) {
                *o = a - b;
            }
        }
        for t in 1..r.len() / d {
            for j in 0..d {
                dr[t * d + j] = r[t * d + j] - r[(t - 1) * d + j];
            }
        }
        Self {
            d,
            dr,
            has_prev: y_prev.is_some(),
            w,
        }
    }

    /// `E_k(x)` for offsets `x` (`m x d`).
    #[inline]
    fn eval(&self, x: &[f64]) -> f64 {
        let d = self.d;
        let (x0, dr0) = (&x[..d], &self.dr[..d]);
        let mut e1 = 0.0;
        let mut e2 = x0.iter().map(|v| v * v).sum::<f64>().sqrt();
        if self.has_prev {
            e1 += x0
                .iter()
                .zip(dr0)
                .map(|(x, r)| (r + x) * (r + x))
                .sum::<f64>()
                .sqrt();
        }
        let rows = x
            .chunks_exact(d)
            .zip(x.chunks_exact(d).skip(1))
            .zip(self.dr.chunks_exact(d).skip(1));
        for ((xp, xt), drt) in rows {
            let (mut s1, mut s2) = (0.0, 0.0);
            for ((&xp, &xt), &r) in xp.iter().zip(xt).zip(drt) {
                let dy = r + xt - xp;
                s1 += dy * dy;
                s2 += xt * xt;
            }
            e1 += s1.sqrt();
            e2 += s2.sqrt();
        }
        e1 + self.w * e2
    }
}

/// Which point a window problem kept as its result.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Picked {
    /// The best candidate CMA-ES evaluated.
    Best,
    /// The final distribution mean, clipped into the bounds.
    Mean,
    /// The problem's initial solution: the search found nothing better.
    Initial,
}

/// What one window problem did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProblemReport {
    /// Problem index `k`, from 0.
    pub index: usize,
    /// Frames `[a, b)` optimised.
    pub frames: Range<usize>,
    /// Frames whose offsets this problem finalised.
    pub kept: Range<usize>,
    /// Search dimension `(b - a) d`.
    pub dims: usize,
    /// CMA-ES population size.
    pub popsize: usize,
    /// CMA-ES objective evaluations (the two extra evaluations of the initial solution and of
    /// the final mean are not counted).
    pub evals: u64,
    /// CMA-ES generations.
    pub generations: u64,
    /// `E_k` of the initial solution, degrees.
    pub e_init: f64,
    /// `E_k` of the result, degrees.
    pub e_final: f64,
    /// Final CMA-ES step size, degrees.
    pub sigma_final: f64,
    /// Which point was kept.
    pub picked: Picked,
    /// Why CMA-ES stopped.
    pub stop: StopReason,
    /// Wall-clock time of the problem, seconds.
    pub wall_secs: f64,
}

/// The outcome of [`optimize`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryResult {
    /// Offsets `x`, flat `n x d`, degrees, each within `[-chi, chi]`.
    pub offsets: Vec<f64>,
    /// Values per frame.
    pub d: usize,
    /// One report per window problem, in order.
    pub problems: Vec<ProblemReport>,
    /// Eq. 3 of the whole sequence with `offsets`.
    pub energy: Energy,
    /// Eq. 3 of the whole sequence with zero offsets (the input).
    pub energy_zero: Energy,
}

impl TrajectoryResult {
    /// Objective evaluations over all problems.
    #[must_use]
    pub fn total_evals(&self) -> u64 {
        self.problems.iter().map(|p| p.evals).sum()
    }

    /// Wall-clock time summed over all problems, seconds.
    #[must_use]
    pub fn wall_secs(&self) -> f64 {
        self.problems.iter().map(|p| p.wall_secs).sum()
    }

    /// The smoothed motion `y = r + x` for the `frames` the offsets were computed for.
    #[must_use]
    pub fn apply(&self, frames: &[f64]) -> Vec<f64> {
        frames
            .iter()
            .zip(&self.offsets)
            .map(|(r, x)| r + x)
            .collect()
    }
}

/// Optimises Eq. 3 window by window (see the [module docs](self)) and returns the offsets.
///
/// `frames` is the motion, flat row-major `n x d`, degrees. `progress` is called after each
/// window problem. Deterministic for a given `cfg.seed`; only the reports' wall times vary.
///
/// # Errors
/// Malformed frames ([`CmaesError::FrameShape`], [`CmaesError::NonFiniteFrame`],
/// [`CmaesError::ZeroFrameWidth`]), or invalid settings ([`CmaesError::InvalidWindows`],
/// [`CmaesError::InvalidParameter`], [`CmaesError::InvalidSigma`], ...).
pub fn optimize(
    frames: &[f64],
    d: usize,
    cfg: &TrajectoryConfig,
    mut progress: impl FnMut(&ProblemReport),
) -> Result<TrajectoryResult, CmaesError> {
    check_frames("frames", frames, d)?;
    cfg.validate()?;
    let n = frames.len() / d;
    let ranges = problem_ranges(n, &cfg.windows)?;
    let mut offsets = vec![0.0; frames.len()];
    // Optimised offsets of the previous problem's second window: the next problem's start.
    let mut carry: Vec<f64> = Vec::new();
    let mut problems = Vec::with_capacity(ranges.len());
    for (k, range) in ranges.into_iter().enumerate() {
        let report = solve_problem(frames, d, cfg, k, &range, &mut offsets, &mut carry)?;
        log::debug!(
            "eq3 problem {k}: frames {:?} dims {} evals {} E {:.4} -> {:.4} ({:?}, {})",
            report.frames,
            report.dims,
            report.evals,
            report.e_init,
            report.e_final,
            report.picked,
            report.stop
        );
        progress(&report);
        problems.push(report);
    }
    let energy_final = energy(frames, &offsets, d, cfg.w)?;
    let energy_zero = energy(frames, &vec![0.0; frames.len()], d, cfg.w)?;
    Ok(TrajectoryResult {
        offsets,
        d,
        problems,
        energy: energy_final,
        energy_zero,
    })
}

fn solve_problem(
    frames: &[f64],
    d: usize,
    cfg: &TrajectoryConfig,
    k: usize,
    range: &ProblemRange,
    offsets: &mut [f64],
    carry: &mut Vec<f64>,
) -> Result<ProblemReport, CmaesError> {
    let start = Instant::now();
    let (a, b) = (range.frames.start, range.frames.end);
    let dims = (b - a) * d;
    let r = &frames[a * d..b * d];
    let y_prev: Option<Vec<f64>> = (a > 0).then(|| {
        let (rp, xp) = (&frames[(a - 1) * d..a * d], &offsets[(a - 1) * d..a * d]);
        rp.iter().zip(xp).map(|(r, x)| r + x).collect()
    });
    let objective = WindowObjective::new(r, d, y_prev.as_deref(), cfg.w);

    let mut x0 = vec![0.0; dims];
    x0[..carry.len()].copy_from_slice(carry);
    let e_init = objective.eval(&x0);

    let mut es = Cmaes::new(&x0, &cfg.problem_cmaes_config(k))?;
    let mut fitness = vec![0.0; es.popsize()];
    let stop = loop {
        let population = es.ask();
        for (f, x) in fitness.iter_mut().zip(population) {
            *f = objective.eval(x);
        }
        es.tell(&fitness)?;
        if let Some(stop) = es.stop() {
            break stop;
        }
    };

    // The better of best-ever and the (clipped) mean, as the reference; unlike it, never worse
    // than the initial solution.
    let chi = cfg.chi;
    let mean: Vec<f64> = es.mean().iter().map(|v| v.clamp(-chi, chi)).collect();
    let e_mean = objective.eval(&mean);
    let (best, e_best) = es.best();
    let (result, e_final, picked) = if e_mean < e_best && e_mean < e_init {
        (mean.as_slice(), e_mean, Picked::Mean)
    } else if e_best < e_init {
        (best, e_best, Picked::Best)
    } else {
        (x0.as_slice(), e_init, Picked::Initial)
    };

    // The kept frames are the problem's first frames; the rest starts the next problem.
    debug_assert_eq!(range.kept.start, a);
    let keep = range.kept.len() * d;
    offsets[a * d..a * d + keep].copy_from_slice(&result[..keep]);
    carry.clear();
    carry.extend_from_slice(&result[keep..]);
    Ok(ProblemReport {
        index: k,
        frames: range.frames.clone(),
        kept: range.kept.clone(),
        dims,
        popsize: es.popsize(),
        evals: es.evals(),
        generations: es.generation(),
        e_init,
        e_final,
        sigma_final: es.sigma(),
        picked,
        stop,
        wall_secs: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_like_numpy_array_split() {
        let w = WindowSpec::Count(16).split(621).unwrap();
        assert_eq!(w.len(), 16);
        // 621 = 16 * 38 + 13: 13 windows of 39, then 3 of 38.
        assert_eq!(w[0], 0..39);
        assert_eq!(w[12], 468..507);
        assert_eq!(w[13], 507..545);
        assert_eq!(w[15].end, 621);
        let w = WindowSpec::Frames(8).split(621).unwrap();
        assert_eq!(w.len(), 78);
        assert!(w.iter().all(|r| (7..=8).contains(&r.len())));
        assert_eq!(WindowSpec::Count(10).split(3).unwrap().len(), 3);
        assert!(WindowSpec::Count(4).split(0).unwrap().is_empty());
        assert!(WindowSpec::Frames(0).split(10).is_err());
    }

    #[test]
    fn problem_ranges_chain() {
        let p = problem_ranges(100, &WindowSpec::Count(4)).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(
            p[0],
            ProblemRange {
                frames: 0..50,
                kept: 0..25
            }
        );
        assert_eq!(
            p[1],
            ProblemRange {
                frames: 25..75,
                kept: 25..50
            }
        );
        assert_eq!(
            p[2],
            ProblemRange {
                frames: 50..100,
                kept: 50..100
            }
        );
        let single = problem_ranges(5, &WindowSpec::Frames(8)).unwrap();
        assert_eq!(
            single,
            vec![ProblemRange {
                frames: 0..5,
                kept: 0..5
            }]
        );
    }

    #[test]
    fn window_objective_matches_energy() {
        // The problem over all frames with no previous frame is the whole-sequence energy.
        let d = 3;
        let r: Vec<f64> = (0..30).map(|i| ((i * 7) % 11) as f64 * 0.3).collect();
        let x: Vec<f64> = (0..30).map(|i| ((i * 5) % 13) as f64 * 0.1 - 0.6).collect();
        let obj = WindowObjective::new(&r, d, None, 0.7);
        let e = energy(&r, &x, d, 0.7).unwrap();
        assert!((obj.eval(&x) - e.total).abs() < 1e-12);
        // With a previous frame, E_k adds the junction term.
        let yp = [1.0, 2.0, 3.0];
        let obj = WindowObjective::new(&r, d, Some(&yp), 0.7);
        let junction: f64 = (0..d)
            .map(|j| (r[j] + x[j] - yp[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((obj.eval(&x) - e.total - junction).abs() < 1e-12);
    }

    #[test]
    fn energy_validates_shapes() {
        assert!(matches!(
            energy(&[0.0; 6], &[0.0; 6], 0, 1.0),
            Err(CmaesError::ZeroFrameWidth)
        ));
        assert!(matches!(
            energy(&[0.0; 6], &[0.0; 6], 4, 1.0),
            Err(CmaesError::FrameShape { .. })
        ));
        assert!(matches!(
            energy(&[0.0; 6], &[0.0; 3], 3, 1.0),
            Err(CmaesError::OffsetsLength { .. })
        ));
    }

    #[test]
    fn seeds_differ_per_problem() {
        assert_ne!(problem_seed(1, 0), problem_seed(1, 1));
        assert_ne!(problem_seed(0, 1), problem_seed(1, 0));
    }
}
