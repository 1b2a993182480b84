//! A hand spec fitted to a recording: the person's phalanx lengths measured from 21-point hand
//! keypoints (MediaPipe order: 0 wrist; 1-4 thumb CMC, MCP, IP, tip; 5-8 index MCP, PIP, DIP,
//! tip; then middle, ring and little finger).
//!
//! # The rule
//! - **Lengths.** Each of the 15 bones is the vector between its two landmarks (the thumb's
//!   CMC→MCP, MCP→IP, IP→tip; a finger's MCP→PIP, PIP→DIP, DIP→tip), averaged over
//!   [`WINDOW`] consecutive detected frames centred on each frame, where the bone is still
//!   ([`STILL`]): noise on the landmarks lengthens the distance between them on average, and
//!   averaging the vector first divides that by the window (a 1.8 cm bone under the synthetic
//!   keypoints' noise came out 2.7% long frame by frame), while averaging a turning bone's
//!   vector would shorten it (3% over 3 frames of the synthetic closure). A bone's length is
//!   the **median** of those over the frames,
//!   after dropping frames where any bone is more than 3 median absolute deviations (at least
//!   1 mm) from its median: a mis-detection stretches bones, and a bone has one length however
//!   the hand moves.
//! - **Palm.** Its length is wrist → middle knuckle, its width index → little knuckle (medians
//!   of the kept frames); the palm box and the knuckle positions scale by their ratios to the
//!   normal hand's (X by the width's, Y by the length's).
//! - **Radii.** Each finger's capsule radii scale with its length (the fitted sum of its three
//!   bones over the normal hand's); the fingertip ball with the mean of the five ratios.
//! - Everything else (limits, masses, motors, directions) is the normal hand's.
//!
//! A landmark is where an estimator puts a joint, not the bone's end: MediaPipe's fingertip
//! landmark is the end of the finger pad, so its distal "bones" come out longer than a skeleton's
//! and the proximal ones shorter (docs/hand-fit.md gives the shared video's figures).

use serde::Serialize;
use vg_filter::FINGERS;
use vg_filter::stats::median;

use crate::HandSpec;

/// The landmark pairs of each finger's three bones, thumb first.
pub const BONES: [[(usize, usize); 3]; 5] = [
    [(1, 2), (2, 3), (3, 4)],
    [(5, 6), (6, 7), (7, 8)],
    [(9, 10), (10, 11), (11, 12)],
    [(13, 14), (14, 15), (15, 16)],
    [(17, 18), (18, 19), (19, 20)],
];

/// Consecutive frames whose bone vectors are averaged (see the module docs).
pub const WINDOW: usize = 9;

/// A window counts where a bone is still: its averaged vector at least this share of its mean
/// length (a bone turning 6° a frame gives 0.94 over 9 frames; landmark noise alone 0.99).
pub const STILL: f64 = 0.98;

/// The normal hand's wrist → middle-knuckle length and index → little-knuckle width, m (the
/// default skeleton the synthetic keypoints are posed on, [`vg_filter::angles::HandSkeleton`]).
const NORMAL_PALM: [f64; 2] = [0.09309, 0.05787];

/// What [`fit_keypoints`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct HandFit {
    /// The fitted hand.
    #[serde(skip)]
    pub spec: HandSpec,
    /// Per finger (thumb first), the three bone lengths, m.
    pub lengths: [[f64; 3]; 5],
    /// Their median absolute deviation over the kept frames, m.
    pub spread: [[f64; 3]; 5],
    /// The normal hand's lengths, m.
    pub normal: [[f64; 3]; 5],
    /// Palm length (wrist → middle knuckle) and width (index → little knuckle), m.
    pub palm: [f64; 2],
    /// Frames with a detection, and of those the frames kept.
    pub frames: [usize; 2],
}

/// Fits a hand to the detected frames of 21-point keypoints in metres; `None` frames are
/// skipped. Errors when no frame is detected or every frame is an outlier.
pub fn fit_keypoints(frames: &[Option<[[f64; 3]; 21]>]) -> Result<HandFit, String> {
    let dist = |k: &[[f64; 3]; 21], (a, b): (usize, usize)| {
        let (p, q) = (k[a], k[b]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let detected: Vec<&[[f64; 3]; 21]> = frames.iter().flatten().collect();
    if detected.is_empty() {
        return Err("no frame has a detected hand".into());
    }
    // per detected frame, each bone's length from its vector averaged over the window of
    // detected frames around it (fewer at the ends), or NaN where the bone turns within the
    // window (the averaged vector shorter than [`STILL`] of the mean length)
    let half = WINDOW / 2;
    let all: Vec<[f64; 15]> = (0..detected.len())
        .map(|t| {
            let win = &detected[t.saturating_sub(half)..(t + half + 1).min(detected.len())];
            std::array::from_fn(|i| {
                let (a, b) = BONES[i / 3][i % 3];
                let mut v = [0.0; 3];
                let mut mean_len = 0.0;
                for k in win {
                    (0..3).for_each(|j| v[j] += (k[b][j] - k[a][j]) / win.len() as f64);
                    mean_len += dist(k, (a, b)) / win.len() as f64;
                }
                let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if len >= STILL * mean_len {
                    len
                } else {
                    f64::NAN
                }
            })
        })
        .collect();
    // a bone never still: its moving windows
    let still: [bool; 15] = std::array::from_fn(|i| all.iter().any(|r| r[i].is_finite()));
    let all: Vec<[f64; 15]> = (0..detected.len())
        .map(|t| {
            std::array::from_fn(|i| {
                if still[i] {
                    all[t][i]
                } else {
                    dist(detected[t], BONES[i / 3][i % 3])
                }
            })
        })
        .collect();
    let stats = |rows: &[[f64; 15]]| -> ([f64; 15], [f64; 15]) {
        let med: [f64; 15] = std::array::from_fn(|i| {
            let mut v: Vec<f64> = rows
                .iter()
                .map(|r| r[i])
                .filter(|x| x.is_finite())
                .collect();
            median(&mut v)
        });
        let mad: [f64; 15] = std::array::from_fn(|i| {
            let mut v: Vec<f64> = rows
                .iter()
                .map(|r| (r[i] - med[i]).abs())
                .filter(|x| x.is_finite())
                .collect();
            median(&mut v)
        });
        (med, mad)
    };
    let (med, mad) = stats(&all);
    let keep: Vec<usize> = (0..all.len())
        .filter(|&f| {
            (0..15).all(|i| {
                let d = (all[f][i] - med[i]).abs();
                d.is_nan() || d <= (3.0 * mad[i]).max(0.001)
            })
        })
        .collect();
    if keep.is_empty() {
        return Err("every detected frame has a bone far from its median".into());
    }
    let kept: Vec<[f64; 15]> = keep.iter().map(|&f| all[f]).collect();
    let (med, mad) = stats(&kept);
    let palm_len = |idx: (usize, usize)| {
        let mut v: Vec<f64> = keep.iter().map(|&f| dist(detected[f], idx)).collect();
        median(&mut v)
    };
    let palm = [palm_len((0, 9)), palm_len((5, 17))];
    let lengths: [[f64; 3]; 5] = std::array::from_fn(|f| std::array::from_fn(|p| med[3 * f + p]));
    let spread: [[f64; 3]; 5] = std::array::from_fn(|f| std::array::from_fn(|p| mad[3 * f + p]));
    let normal_spec = HandSpec::default();
    let normal: [[f64; 3]; 5] = FINGERS.map(|f| normal_spec.finger(f).scaled_lengths());
    let mut spec = normal_spec.clone();
    let (sx, sy) = (palm[1] / NORMAL_PALM[1], palm[0] / NORMAL_PALM[0]);
    spec.palm.half_extents[0] *= sx;
    spec.palm.half_extents[1] *= sy;
    let mut ratios = 0.0;
    for (i, &f) in FINGERS.iter().enumerate() {
        let s = spec.finger_mut(f);
        let ratio = lengths[i].iter().sum::<f64>() / normal[i].iter().sum::<f64>();
        ratios += ratio / 5.0;
        s.lengths = lengths[i];
        s.length_scale = 1.0;
        s.radii = s.radii.map(|r| r * ratio);
        s.knuckle[0] *= sx;
        s.knuckle[1] *= sy;
    }
    spec.tip_radius *= ratios;
    spec.validate()
        .map_err(|e| format!("the fitted hand is not valid: {e}"))?;
    Ok(HandFit {
        spec,
        lengths,
        spread,
        normal,
        palm,
        frames: [detected.len(), keep.len()],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vg_filter::angles::HandSkeleton;
    use vg_filter::synth::{GraspKind, NoiseConfig, keyframed, noisy_keypoints};

    #[test]
    fn a_synthetic_hand_is_recovered_within_two_percent() {
        let mut skel = HandSkeleton::default();
        let scale = [1.12, 0.9, 1.05, 0.95, 1.2];
        for (f, s) in scale.iter().enumerate() {
            skel.lengths[f] = skel.lengths[f].map(|l| l * s);
        }
        let mut worst: f64 = 0.0;
        for kind in [GraspKind::Cylinder, GraspKind::Sphere, GraspKind::Pinch] {
            for seed in 0..4 {
                let kp = noisy_keypoints(
                    &keyframed(kind, 30.0, 10.0),
                    &skel,
                    &NoiseConfig::default(),
                    seed,
                );
                let fit = fit_keypoints(&kp.frames).unwrap();
                for f in 0..5 {
                    for p in 0..3 {
                        let e = fit.lengths[f][p] / (skel.lengths[f][p] / 100.0) - 1.0;
                        worst = worst.max(e.abs());
                    }
                }
            }
        }
        assert!(worst < 0.02, "worst bone {:.2}% off", 100.0 * worst);
        // 10 s clips (3 s ones gave up to 2.0% on the 1.7-2.3 cm distal bones)
        let motion = keyframed(GraspKind::Cylinder, 30.0, 10.0);
        let kp = noisy_keypoints(&motion, &skel, &NoiseConfig::default(), 7);
        let fit = fit_keypoints(&kp.frames).unwrap();
        for f in 0..5 {
            for p in 0..3 {
                let got = fit.lengths[f][p];
                assert!((fit.spec.finger(FINGERS[f]).scaled_lengths()[p] - got).abs() < 1e-12);
            }
        }
        assert!(fit.frames[1] * 2 > fit.frames[0], "{:?}", fit.frames);
    }

    #[test]
    fn no_detection_is_an_error() {
        assert!(fit_keypoints(&[None, None]).is_err());
    }
}
