//! The motion type: frames of the 20 joint angles, in degrees.

use crate::FilterError;

/// Number of joint angles per frame (the hand's degrees of freedom).
pub const NUM_JOINTS: usize = 20;

/// The fingers, thumb first.
pub const FINGERS: [Finger; 5] = [
    Finger::Thumb,
    Finger::Index,
    Finger::Middle,
    Finger::Ring,
    Finger::Pinky,
];

/// Finger names as used in joint names and config files.
pub const FINGER_NAMES: [&str; 5] = ["thumb", "index", "middle", "ring", "pinky"];

/// The 20 joint names, in frame order: per finger `prox_x` (proximal flexion), `prox_z`
/// (proximal abduction), `mid_x` (middle flexion), `dist_x` (distal flexion).
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "thumb_prox_x",
    "thumb_prox_z",
    "thumb_mid_x",
    "thumb_dist_x",
    "index_prox_x",
    "index_prox_z",
    "index_mid_x",
    "index_dist_x",
    "middle_prox_x",
    "middle_prox_z",
    "middle_mid_x",
    "middle_dist_x",
    "ring_prox_x",
    "ring_prox_z",
    "ring_mid_x",
    "ring_dist_x",
    "pinky_prox_x",
    "pinky_prox_z",
    "pinky_mid_x",
    "pinky_dist_x",
];

/// A finger of the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Finger {
    /// The thumb.
    Thumb,
    /// The index finger.
    Index,
    /// The middle finger.
    Middle,
    /// The ring finger.
    Ring,
    /// The little finger.
    Pinky,
}

impl Finger {
    /// Position of the finger in [`FINGERS`] (thumb = 0).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The finger's name, as in [`FINGER_NAMES`].
    pub fn name(self) -> &'static str {
        FINGER_NAMES[self.index()]
    }
}

/// What a joint angle measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Flexion, a rotation about the joint's X axis.
    FlexionX,
    /// Abduction, a rotation about the knuckle's Z axis.
    AbductionZ,
}

impl JointKind {
    /// The kind of joint angle `j` (0..20) in frame order.
    pub fn of(j: usize) -> JointKind {
        if j % 4 == 1 {
            JointKind::AbductionZ
        } else {
            JointKind::FlexionX
        }
    }
}

/// A hand motion: `frames.len()` frames of [`NUM_JOINTS`] joint angles in **degrees**, sampled
/// at `fps` frames per second.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Frames per second (Hz), > 0.
    pub fps: f64,
    /// The joint angles, degrees, one row per frame in [`JOINT_NAMES`] order.
    pub frames: Vec<[f64; NUM_JOINTS]>,
}

impl Motion {
    /// A motion from its frames; fails on no frames, a non-positive or non-finite `fps`, or a
    /// non-finite angle (the error names the frame and joint).
    pub fn new(fps: f64, frames: Vec<[f64; NUM_JOINTS]>) -> Result<Self, FilterError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(FilterError::invalid(format!(
                "fps must be positive and finite, got {fps}"
            )));
        }
        if frames.is_empty() {
            return Err(FilterError::invalid("the motion has no frames"));
        }
        for (t, f) in frames.iter().enumerate() {
            if let Some(j) = f.iter().position(|a| !a.is_finite()) {
                return Err(FilterError::invalid(format!(
                    "frame {t}, joint {}: value {} is not finite",
                    JOINT_NAMES[j], f[j]
                )));
            }
        }
        Ok(Motion { fps, frames })
    }

    /// Frames `start..end` (clamped to the motion); an error when that leaves none.
    pub fn window(&self, start: usize, end: usize) -> Result<Motion, FilterError> {
        let end = end.min(self.len());
        if start >= end {
            return Err(FilterError::invalid(format!(
                "the window {start}..{end} holds no frame of the {} frames",
                self.len()
            )));
        }
        Motion::new(self.fps, self.frames[start..end].to_vec())
    }

    /// The motion at `hz` frames per second when it is faster than that by more than 0.1%
    /// (unchanged otherwise):
    /// output frame `k` (time `k / hz`) is the mean of the input frames whose times lie within
    /// half an output period of it, a box filter against aliasing. The output spans the input's
    /// duration: `floor((len - 1) / fps · hz) + 1` frames.
    pub fn downsample(&self, hz: f64) -> Result<Motion, FilterError> {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(FilterError::invalid(format!(
                "the output rate must be positive, got {hz}"
            )));
        }
        // within 0.1% counts as the same rate: a BVH's frame time of 0.033333 s is 30 Hz
        if self.fps <= hz * 1.001 {
            return Ok(self.clone());
        }
        let span = (self.len() - 1) as f64 / self.fps;
        let n = (span * hz + 1e-9).floor() as usize + 1;
        let frames = (0..n)
            .map(|k| {
                let t = k as f64 / hz;
                // input frames i with t - 1/(2 hz) <= i / fps < t + 1/(2 hz), past rounding
                let edge = |x: f64| (x * self.fps - 1e-9).ceil().max(0.0) as usize;
                let lo = edge(t - 0.5 / hz);
                let hi = edge(t + 0.5 / hz).min(self.len());
                let (lo, hi) = if lo < hi {
                    (lo, hi)
                } else {
                    let i = ((t * self.fps).round() as usize).min(self.len() - 1);
                    (i, i + 1)
                };
                let w = (hi - lo) as f64;
                std::array::from_fn(|j| self.frames[lo..hi].iter().map(|f| f[j]).sum::<f64>() / w)
            })
            .collect();
        Motion::new(hz, frames)
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when there are no frames (never true for a motion built by [`Motion::new`]).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Duration in seconds: `len / fps`.
    pub fn duration(&self) -> f64 {
        self.len() as f64 / self.fps
    }

    /// The angle of joint `j` over time, degrees.
    pub fn joint(&self, j: usize) -> Vec<f64> {
        self.frames.iter().map(|f| f[j]).collect()
    }

    /// Jitter: mean absolute second difference over all joints and frames, degrees/frame².
    /// Zero for fewer than three frames.
    pub fn jitter(&self) -> f64 {
        let n = self.len();
        if n < 3 {
            return 0.0;
        }
        let mut s = 0.0;
        for t in 1..n - 1 {
            for j in 0..NUM_JOINTS {
                s +=
                    (self.frames[t + 1][j] - 2.0 * self.frames[t][j] + self.frames[t - 1][j]).abs();
            }
        }
        s / ((n - 2) * NUM_JOINTS) as f64
    }

    /// Largest absolute per-frame change of any joint, degrees.
    pub fn max_step(&self) -> f64 {
        self.frames
            .windows(2)
            .flat_map(|w| (0..NUM_JOINTS).map(move |j| (w[1][j] - w[0][j]).abs()))
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsampling_averages_each_output_period() {
        // 120 fps ramp of 1 degree a frame over 1 s (121 frames): 30 fps keeps the line
        let m = Motion::new(120.0, (0..121).map(|k| [k as f64; NUM_JOINTS]).collect()).unwrap();
        let d = m.downsample(30.0).unwrap();
        assert_eq!((d.fps, d.len()), (30.0, 31));
        // frame 1 (t = 1/30) averages inputs 2..=5 (times within ±1/60): 3.5
        assert!((d.frames[1][0] - 3.5).abs() < 1e-12, "{}", d.frames[1][0]);
        // the ends average the frames that exist
        assert!((d.frames[0][0] - 0.5).abs() < 1e-12);
        // alternating noise of ±1 averages away
        let noisy = Motion::new(
            120.0,
            (0..121)
                .map(|k| [if k % 2 == 0 { 1.0 } else { -1.0 }; NUM_JOINTS])
                .collect(),
        )
        .unwrap();
        let d = noisy.downsample(30.0).unwrap();
        assert!(d.frames[5..25].iter().all(|f| f[0].abs() < 1e-12));
        // a motion at or below the rate is kept
        let slow = Motion::new(25.0, vec![[0.0; NUM_JOINTS]; 10]).unwrap();
        assert_eq!(slow.downsample(30.0).unwrap(), slow);
        // a BVH's 0.033333 s frame time is 30 Hz, not faster
        let bvh = Motion::new(1.0 / 0.033333, vec![[0.0; NUM_JOINTS]; 90]).unwrap();
        assert_eq!(bvh.downsample(30.0).unwrap().len(), 90);
        assert!(m.downsample(0.0).is_err());
    }

    #[test]
    fn a_window_keeps_its_frames_and_refuses_an_empty_one() {
        let m = Motion::new(10.0, (0..10).map(|k| [k as f64; NUM_JOINTS]).collect()).unwrap();
        let w = m.window(2, 5).unwrap();
        assert_eq!(
            w.frames.iter().map(|f| f[0]).collect::<Vec<_>>(),
            [2.0, 3.0, 4.0]
        );
        assert_eq!(m.window(8, 100).unwrap().len(), 2);
        assert!(m.window(5, 5).is_err() && m.window(12, 20).is_err());
    }

    #[test]
    fn joint_names_follow_the_finger_pattern() {
        for (f, name) in FINGER_NAMES.iter().enumerate() {
            assert_eq!(JOINT_NAMES[4 * f], format!("{name}_prox_x"));
            assert_eq!(JOINT_NAMES[4 * f + 1], format!("{name}_prox_z"));
            assert_eq!(JOINT_NAMES[4 * f + 2], format!("{name}_mid_x"));
            assert_eq!(JOINT_NAMES[4 * f + 3], format!("{name}_dist_x"));
        }
        assert_eq!(JointKind::of(5), JointKind::AbductionZ);
        assert_eq!(JointKind::of(6), JointKind::FlexionX);
    }

    #[test]
    fn rejects_bad_motions() {
        assert!(Motion::new(30.0, vec![]).is_err());
        assert!(Motion::new(0.0, vec![[0.0; 20]]).is_err());
        let mut f = [0.0; 20];
        f[7] = f64::NAN;
        let err = Motion::new(30.0, vec![[0.0; 20], f])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("frame 1") && err.contains("index_dist_x"),
            "{err}"
        );
    }

    #[test]
    fn jitter_and_max_step() {
        let mut frames = vec![[0.0; 20]; 5];
        frames[2][0] = 10.0;
        let m = Motion::new(30.0, frames).unwrap();
        assert_eq!(m.max_step(), 10.0);
        // second differences on joint 0: 10, -20, 10 -> 40 / (3 * 20)
        assert!((m.jitter() - 40.0 / 60.0).abs() < 1e-12);
    }
}
