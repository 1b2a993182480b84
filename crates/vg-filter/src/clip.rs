//! The peak-clipping filter of Eq. 1-2.
//!
//! **Reading of Eq. 2.** Frames are processed in order and each raw frame is compared with the
//! previous *filtered* frame: `y_0 = r_0`, `y_t = y_{t-1} + clip(r_t - y_{t-1}, -γ, γ)`. This is a
//! slew-rate limit: a spike is cut to γ per frame and the curve returns to the raw one as soon as
//! the raw curve comes back within reach. The literal alternative, a running sum of the clipped
//! *raw* changes `y_t = y_{t-1} + clip(r_t - r_{t-1})`, keeps every clipped excess for good: on
//! the shared video clip it drifted up to 43° from the raw curve, so it is not used.

use crate::motion::{JointKind, Motion, NUM_JOINTS};

/// Peak-clipping thresholds γ, degrees per frame (paper §6.1.1).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ClipConfig {
    /// Thumb flexion (X) threshold, degrees/frame. Default 22.
    pub thumb_x: f64,
    /// Thumb abduction (Z) threshold, degrees/frame. Default 14.
    pub thumb_z: f64,
    /// Other fingers' flexion (X) threshold, degrees/frame. Default 23.
    pub other_x: f64,
    /// Other fingers' abduction (Z) threshold, degrees/frame. Default 21.
    pub other_z: f64,
}

impl Default for ClipConfig {
    fn default() -> Self {
        ClipConfig {
            thumb_x: 22.0,
            thumb_z: 14.0,
            other_x: 23.0,
            other_z: 21.0,
        }
    }
}

impl ClipConfig {
    /// The threshold γ of joint `j` (0..20), degrees/frame.
    pub fn threshold(&self, j: usize) -> f64 {
        let thumb = j < 4;
        match (thumb, JointKind::of(j)) {
            (true, JointKind::FlexionX) => self.thumb_x,
            (true, JointKind::AbductionZ) => self.thumb_z,
            (false, JointKind::FlexionX) => self.other_x,
            (false, JointKind::AbductionZ) => self.other_z,
        }
    }

    /// Checks that every threshold is finite and ≥ 0, naming the field otherwise.
    pub fn validate(&self) -> Result<(), crate::FilterError> {
        for (name, v) in [
            ("thumb-x", self.thumb_x),
            ("thumb-z", self.thumb_z),
            ("other-x", self.other_x),
            ("other-z", self.other_z),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(crate::FilterError::invalid(format!(
                    "clip.{name}: the threshold must be finite and >= 0 degrees, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// Applies the peak-clipping filter (slew-rate reading of Eq. 2, see the module doc).
pub fn peak_clip(motion: &Motion, cfg: &ClipConfig) -> Motion {
    let gammas: [f64; NUM_JOINTS] = std::array::from_fn(|j| cfg.threshold(j));
    let mut out = Vec::with_capacity(motion.len());
    let mut prev = motion.frames[0];
    out.push(prev);
    for raw in &motion.frames[1..] {
        let mut y = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let d = (raw[j] - prev[j]).clamp(-gammas[j], gammas[j]);
            y[j] = prev[j] + d;
        }
        out.push(y);
        prev = y;
    }
    Motion {
        fps: motion.fps,
        frames: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn motion(frames: Vec<[f64; 20]>) -> Motion {
        Motion::new(30.0, frames).unwrap()
    }

    #[test]
    fn spike_is_cut_and_the_curve_returns() {
        let mut frames = vec![[0.0; 20]; 6];
        frames[2][4] = 60.0; // index flexion spike
        let y = peak_clip(&motion(frames), &ClipConfig::default());
        assert_eq!(y.frames[2][4], 23.0);
        assert_eq!(
            y.frames[3][4], 0.0,
            "returns to the raw curve right after the spike"
        );
    }

    #[test]
    fn thresholds_by_joint() {
        let c = ClipConfig::default();
        assert_eq!(c.threshold(0), 22.0);
        assert_eq!(c.threshold(1), 14.0);
        assert_eq!(c.threshold(3), 22.0);
        assert_eq!(c.threshold(8), 23.0);
        assert_eq!(c.threshold(17), 21.0);
        assert!(
            ClipConfig { other_z: -1.0, ..c }
                .validate()
                .unwrap_err()
                .to_string()
                .contains("other-z")
        );
    }

    /// Named ranges for the property tests.
    mod strategies {
        use proptest::prelude::*;
        /// Angles as seen from a noisy estimator, degrees.
        pub const ANGLE: std::ops::Range<f64> = -180.0..180.0;
        pub fn frames(max_len: usize) -> impl Strategy<Value = Vec<[f64; 20]>> {
            prop::collection::vec(prop::array::uniform20(ANGLE), 1..max_len)
        }
    }

    proptest! {
        #[test]
        fn never_exceeds_the_clip_level(frames in strategies::frames(40)) {
            let cfg = ClipConfig::default();
            let y = peak_clip(&motion(frames), &cfg);
            for w in y.frames.windows(2) {
                for j in 0..20 {
                    prop_assert!((w[1][j] - w[0][j]).abs() <= cfg.threshold(j) + 1e-9);
                }
            }
        }

        #[test]
        fn below_the_threshold_passes_unchanged(start in prop::array::uniform20(strategies::ANGLE),
                                               steps in prop::collection::vec(prop::array::uniform20(-13.9f64..13.9), 0..30)) {
            let mut frames = vec![start];
            for s in steps {
                let last = *frames.last().unwrap();
                frames.push(std::array::from_fn(|j| last[j] + s[j]));
            }
            let m = motion(frames);
            let y = peak_clip(&m, &ClipConfig::default());
            for (a, b) in y.frames.iter().zip(&m.frames) {
                for j in 0..20 { prop_assert!((a[j] - b[j]).abs() < 1e-9); }
            }
        }

        #[test]
        fn clipping_is_idempotent(frames in strategies::frames(40)) {
            let cfg = ClipConfig::default();
            let once = peak_clip(&motion(frames), &cfg);
            let twice = peak_clip(&once, &cfg);
            for (a, b) in once.frames.iter().zip(&twice.frames) {
                for j in 0..20 { prop_assert!((a[j] - b[j]).abs() < 1e-9); }
            }
        }
    }
}
