//! Table-1 joint limits and the binding of a motion to them.

use crate::motion::{Motion, NUM_JOINTS};

/// Per-joint angle limits, degrees, in [`crate::JOINT_NAMES`] order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    /// Lower limits, degrees.
    pub min: [f64; NUM_JOINTS],
    /// Upper limits, degrees.
    pub max: [f64; NUM_JOINTS],
}

/// How far a motion leaves its limits.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Violations {
    /// Number of (frame, joint) values outside the limits.
    pub count: usize,
    /// Largest excess beyond a limit, degrees (0 when none).
    pub max_excess_deg: f64,
}

impl JointLimits {
    /// The limits of the paper's Table 1 (degrees):
    ///
    /// | joint | X (flexion) | Z (abduction) |
    /// |---|---|---|
    /// | thumb proximal | -30..60 | -50..50 |
    /// | thumb middle | 0..90 | locked |
    /// | thumb distal | 0..90 | locked |
    /// | others proximal | -5..90 | -20..20 |
    /// | others middle | 0..90 | locked |
    /// | others distal | 0..45 | locked |
    pub fn table1() -> Self {
        let thumb = [(-30.0, 60.0), (-50.0, 50.0), (0.0, 90.0), (0.0, 90.0)];
        let other = [(-5.0, 90.0), (-20.0, 20.0), (0.0, 90.0), (0.0, 45.0)];
        let mut min = [0.0; NUM_JOINTS];
        let mut max = [0.0; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            let (lo, hi) = if j < 4 { thumb[j] } else { other[j % 4] };
            min[j] = lo;
            max[j] = hi;
        }
        JointLimits { min, max }
    }

    /// Clamps every angle into its limits.
    pub fn clamp(&self, motion: &Motion) -> Motion {
        Motion {
            fps: motion.fps,
            frames: motion
                .frames
                .iter()
                .map(|f| std::array::from_fn(|j| f[j].clamp(self.min[j], self.max[j])))
                .collect(),
        }
    }

    /// Counts the values outside the limits and the largest excess.
    pub fn violations(&self, motion: &Motion) -> Violations {
        let mut v = Violations::default();
        for f in &motion.frames {
            for j in 0..NUM_JOINTS {
                let excess = (self.min[j] - f[j]).max(f[j] - self.max[j]);
                if excess > 0.0 {
                    v.count += 1;
                    v.max_excess_deg = v.max_excess_deg.max(excess);
                }
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_values() {
        let l = JointLimits::table1();
        assert_eq!((l.min[0], l.max[0]), (-30.0, 60.0));
        assert_eq!((l.min[1], l.max[1]), (-50.0, 50.0));
        assert_eq!((l.min[7], l.max[7]), (0.0, 45.0));
        assert_eq!((l.min[17], l.max[17]), (-20.0, 20.0));
        assert!((0..20).all(|j| l.min[j] < l.max[j]));
    }

    #[test]
    fn clamp_removes_every_violation() {
        let mut f = [0.0; 20];
        f[4] = 120.0;
        f[5] = -35.0;
        let m = Motion::new(30.0, vec![f]).unwrap();
        let l = JointLimits::table1();
        let v = l.violations(&m);
        assert_eq!(v.count, 2);
        assert_eq!(v.max_excess_deg, 30.0);
        let c = l.clamp(&m);
        assert_eq!(l.violations(&c).count, 0);
        assert_eq!(c.frames[0][4], 90.0);
        assert_eq!(c.frames[0][5], -20.0);
    }
}
