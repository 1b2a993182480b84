//! Synthetic grasps: keyframed motions of a cylinder power grasp, a sphere grasp and a pinch,
//! posed on a [`HandSkeleton`] as keypoints with estimator-like noise. They make the bundled
//! default inputs (`assets/motions/`, see `vgrasp synth`) and test inputs with a known truth.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal, Uniform};

use crate::angles::{HandSkeleton, V3};
use crate::keypoints::Keypoints;
use crate::motion::{Motion, NUM_JOINTS};

/// A grasp to synthesise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraspKind {
    /// Power grasp of a cylinder: all fingers wrap, the thumb opposes.
    Cylinder,
    /// Sphere grasp: fingers spread and curl, the thumb opposes.
    Sphere,
    /// Pinch: thumb tip to index tip, the other fingers curled out of the way.
    Pinch,
}

impl GraspKind {
    /// All kinds.
    pub const ALL: [GraspKind; 3] = [GraspKind::Cylinder, GraspKind::Sphere, GraspKind::Pinch];

    /// The kind's name.
    pub fn name(self) -> &'static str {
        match self {
            GraspKind::Cylinder => "cylinder",
            GraspKind::Sphere => "sphere",
            GraspKind::Pinch => "pinch",
        }
    }

    /// The closed pose, degrees (per finger: prox X, prox Z, mid X, dist X).
    ///
    /// The sphere's is a grasp of the λ = 0.75 sphere (6 cm) on the default hand: with the
    /// sphere centred on the fingertips' centroid, where the environment places the object, every
    /// fingertip ball lies on its surface within 2 mm and no phalanx is inside it, so tracking
    /// the reference and touching the object agree there. It was solved by CMA-ES from an
    /// earlier hand-keyed pose (`cargo run --release -p vg-cli --example sphere_grasp_pose`), and
    /// a test in vg-env checks it; the hand-keyed pose closed the four fingertips into a line
    /// 1.7-4.1 cm from their centroid, which no sphere there could touch all at once.
    pub fn closed_pose(self) -> [f64; NUM_JOINTS] {
        match self {
            GraspKind::Cylinder => [
                25.0, 30.0, 35.0, 25.0, // thumb
                55.0, -4.0, 65.0, 30.0, // index
                58.0, 0.0, 68.0, 32.0, // middle
                60.0, 4.0, 66.0, 30.0, // ring
                62.0, 8.0, 62.0, 28.0, // pinky
            ],
            // solved so that the default hand's five fingertips cage a 6 cm sphere (see
            // `closed_pose`'s doc)
            GraspKind::Sphere => [
                36.9, 14.3, 31.8, 18.4, //
                41.2, -7.2, 44.1, 22.9, //
                30.8, -12.4, 38.0, 21.4, //
                30.6, 18.0, 36.5, 19.2, //
                40.5, 11.0, 41.7, 20.7, //
            ],
            GraspKind::Pinch => [
                35.0, 40.0, 25.0, 25.0, //
                45.0, -2.0, 50.0, 28.0, //
                30.0, 0.0, 45.0, 20.0, //
                35.0, 2.0, 50.0, 25.0, //
                40.0, 4.0, 50.0, 25.0, //
            ],
        }
    }

    /// The pose the closing passes through before its last approach, degrees, where the kind
    /// has one (the sphere's; the others close straight from the open hand).
    ///
    /// The sphere's has each fingertip ball 1 cm out from the surface of the sphere the closed
    /// pose cages, with the fingertips' centroid on its centre, and the angles between it and
    /// the closed pose keep that centroid within 0.8 mm of the centre: the five tips close
    /// onto a sphere placed there together, with their centroid at its centre (η, Eq. 19, is
    /// taken at the first contact of all five). Straight from the open hand, the tips swept
    /// along the surface in the last millimetres and their centroid was 5 mm off the centre at
    /// that contact. Solved by CMA-ES
    /// (`cargo run --release -p vg-cli --example sphere_grasp_pose -- pre-grasp 0.01`).
    pub fn pre_grasp_pose(self) -> Option<[f64; NUM_JOINTS]> {
        match self {
            GraspKind::Sphere => Some([
                42.6, 8.3, 30.9, 16.7, //
                53.9, -14.0, 43.9, 21.3, //
                30.0, -18.0, 30.4, 16.9, //
                26.2, 18.0, 26.6, 13.9, //
                40.5, 18.0, 31.9, 15.2, //
            ]),
            GraspKind::Cylinder | GraspKind::Pinch => None,
        }
    }
}

/// Share of the closing spent reaching the pre-grasp pose ([`GraspKind::pre_grasp_pose`]); the
/// rest is the last approach.
const PRE_GRASP_AT: f64 = 0.6;

/// The open hand every grasp starts from, degrees: fingers slightly flexed and spread.
pub const OPEN_POSE: [f64; NUM_JOINTS] = [
    0.0, -10.0, 5.0, 5.0, //
    5.0, -8.0, 8.0, 4.0, //
    5.0, 0.0, 8.0, 4.0, //
    5.0, 6.0, 8.0, 4.0, //
    5.0, 12.0, 8.0, 4.0, //
];

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The keyframed motion of `kind`: open for the first 15% of `seconds`, closing until 65%, then
/// holding. Degrees, at `fps`. The closing eases in and out (smoothstep) along straight lines
/// in angle space, through the pre-grasp pose where the kind has one.
pub fn keyframed(kind: GraspKind, fps: f64, seconds: f64) -> Motion {
    let n = ((fps * seconds).round() as usize).max(2);
    let closed = kind.closed_pose();
    let pre = kind.pre_grasp_pose();
    let lerp = |a: &[f64; NUM_JOINTS], b: &[f64; NUM_JOINTS], s: f64| -> [f64; NUM_JOINTS] {
        std::array::from_fn(|j| a[j] + s * (b[j] - a[j]))
    };
    let frames = (0..n)
        .map(|t| {
            let phase = t as f64 / (n - 1) as f64;
            let s = smoothstep((phase - 0.15) / 0.5);
            match &pre {
                Some(pre) if s < PRE_GRASP_AT => lerp(&OPEN_POSE, pre, s / PRE_GRASP_AT),
                Some(pre) => lerp(pre, &closed, (s - PRE_GRASP_AT) / (1.0 - PRE_GRASP_AT)),
                None => lerp(&OPEN_POSE, &closed, s),
            }
        })
        .collect();
    Motion { fps, frames }
}

/// Noise that imitates a per-frame hand-pose estimator.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct NoiseConfig {
    /// Standard deviation of the per-keypoint position jitter, metres. Default 0.001.
    pub jitter_m: f64,
    /// Probability that a frame has an outlier finger (all its keypoints displaced). Default 0.04.
    pub outlier_rate: f64,
    /// Size of an outlier displacement, metres. Default 0.015.
    pub outlier_m: f64,
    /// Probability that a frame has no detection. Default 0.02.
    pub dropout_rate: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            jitter_m: 0.001,
            outlier_rate: 0.04,
            outlier_m: 0.015,
            dropout_rate: 0.02,
        }
    }
}

/// Poses `motion` on `skel` and adds `noise`, seeded: the same seed gives the same keypoints.
/// The first and last frames are always detected.
pub fn noisy_keypoints(
    motion: &Motion,
    skel: &HandSkeleton,
    noise: &NoiseConfig,
    seed: u64,
) -> Keypoints {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let jitter = Normal::new(0.0, noise.jitter_m.max(0.0)).expect("finite sigma");
    let unit = Uniform::new(0.0, 1.0).expect("valid range");
    let n = motion.len();
    let frames = motion
        .frames
        .iter()
        .enumerate()
        .map(|(t, a)| {
            let mut kp: [V3; 21] = skel.keypoints(a);
            for p in kp.iter_mut() {
                for v in p.iter_mut() {
                    *v += jitter.sample(&mut rng);
                }
            }
            if unit.sample(&mut rng) < noise.outlier_rate {
                let finger = (unit.sample(&mut rng) * 5.0) as usize % 5;
                let dir: V3 = std::array::from_fn(|_| unit.sample(&mut rng) * 2.0 - 1.0);
                let k0 = [1, 5, 9, 13, 17][finger];
                for p in &mut kp[k0 + 1..k0 + 4] {
                    for (v, d) in p.iter_mut().zip(dir) {
                        *v += noise.outlier_m * d;
                    }
                }
            }
            let dropped = t > 0 && t + 1 < n && unit.sample(&mut rng) < noise.dropout_rate;
            (!dropped).then_some(kp)
        })
        .collect();
    Keypoints {
        fps: motion.fps,
        frames,
        scores: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::angles::Handedness;
    use crate::keypoints::keypoints_to_motion;

    #[test]
    fn noiseless_keypoints_give_back_the_keyframes() {
        let m = keyframed(GraspKind::Cylinder, 30.0, 3.0);
        let quiet = NoiseConfig {
            jitter_m: 0.0,
            outlier_rate: 0.0,
            outlier_m: 0.0,
            dropout_rate: 0.0,
        };
        let kp = noisy_keypoints(&m, &HandSkeleton::default(), &quiet, 1);
        let back = keypoints_to_motion(&kp, Handedness::Right, std::path::Path::new("x")).unwrap();
        for (a, b) in m.frames.iter().zip(&back.motion.frames) {
            for j in 0..NUM_JOINTS {
                assert!(
                    (a[j] - b[j]).abs() < 1e-6,
                    "joint {j}: {} vs {}",
                    a[j],
                    b[j]
                );
            }
        }
    }

    #[test]
    fn noise_is_seeded_and_visible() {
        let m = keyframed(GraspKind::Sphere, 30.0, 3.0);
        let skel = HandSkeleton::default();
        let a = noisy_keypoints(&m, &skel, &NoiseConfig::default(), 7);
        let b = noisy_keypoints(&m, &skel, &NoiseConfig::default(), 7);
        assert_eq!(a, b);
        let c = keypoints_to_motion(&a, Handedness::Right, std::path::Path::new("x")).unwrap();
        assert!(
            c.motion.jitter() > 3.0 * m.jitter(),
            "noise raises the jitter: {} vs {}",
            c.motion.jitter(),
            m.jitter()
        );
    }
}
