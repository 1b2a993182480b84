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

    /// The motion nearest `motion` within the limits whose second differences are penalised
    /// by `smooth`: for each joint, the angles `z` minimising
    /// `Σ_t (z_t - y_t)² + smooth · Σ_t (z_{t+1} - 2 z_t + z_{t-1})²` subject to
    /// `min ≤ z_t ≤ max` (a Whittaker smoother bound to the limits; not the paper's, whose
    /// final stage only binds). `smooth = 0` is [`JointLimits::clamp`]. Larger values smooth
    /// over longer spans: the unbound smoother halves a sinusoid of period about
    /// `2π · smooth^¼` frames (`smooth` 10: 11 frames).
    ///
    /// The problem is a strongly convex quadratic over a box, solved per joint by projected
    /// accelerated gradient (constant momentum for the known condition number `1 + 16 smooth`)
    /// until no angle moves by more than 1e-9° in an iteration; a box-bound 1-D quadratic
    /// needs no general QP solver.
    pub fn smooth_within(&self, motion: &Motion, smooth: f64) -> Motion {
        assert!(
            smooth.is_finite() && smooth >= 0.0,
            "smooth must be finite and >= 0, got {smooth}"
        );
        let n = motion.len();
        if smooth == 0.0 || n < 3 {
            return self.clamp(motion);
        }
        let mut out = motion.clone();
        let mut y = vec![0.0; n];
        for j in 0..NUM_JOINTS {
            for (t, f) in motion.frames.iter().enumerate() {
                y[t] = f[j];
            }
            let z = smooth_box(&y, smooth, self.min[j], self.max[j]);
            for (f, v) in out.frames.iter_mut().zip(z) {
                f[j] = v;
            }
        }
        out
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

/// `DᵀD z` for the second-difference operator `D` (rows `z_{t-1} - 2 z_t + z_{t+1}`, t in
/// 1..n-1), into `out`.
fn dtd(z: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|o| *o = 0.0);
    for t in 1..z.len() - 1 {
        let d = z[t - 1] - 2.0 * z[t] + z[t + 1];
        out[t - 1] += d;
        out[t] -= 2.0 * d;
        out[t + 1] += d;
    }
}

/// `argmin ||z - y||² + smooth ||D z||²` over `lo ≤ z ≤ hi` (see
/// [`JointLimits::smooth_within`]).
fn smooth_box(y: &[f64], smooth: f64, lo: f64, hi: f64) -> Vec<f64> {
    const MAX_ITERATIONS: usize = 200_000;
    const TOLERANCE: f64 = 1e-9;
    // ∇f = 2 (z - y) + 2 smooth DᵀD z; ||DᵀD|| ≤ 16, so L = 2 (1 + 16 smooth), μ = 2
    let kappa = 1.0 + 16.0 * smooth;
    let step = 1.0 / (2.0 * kappa);
    let momentum = (kappa.sqrt() - 1.0) / (kappa.sqrt() + 1.0);
    let mut z: Vec<f64> = y.iter().map(|v| v.clamp(lo, hi)).collect();
    let mut prev = z.clone();
    let mut w = z.clone();
    let mut g = vec![0.0; y.len()];
    for _ in 0..MAX_ITERATIONS {
        dtd(&w, &mut g);
        let mut moved: f64 = 0.0;
        for t in 0..y.len() {
            let grad = 2.0 * (w[t] - y[t]) + 2.0 * smooth * g[t];
            let next = (w[t] - step * grad).clamp(lo, hi);
            moved = moved.max((next - z[t]).abs());
            prev[t] = z[t];
            z[t] = next;
        }
        if moved < TOLERANCE {
            break;
        }
        for t in 0..y.len() {
            w[t] = z[t] + momentum * (z[t] - prev[t]);
        }
    }
    z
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

    /// A noisy closure that runs into the index knuckle's 90° limit.
    fn noisy_closure() -> Motion {
        let mut state = 12345u64;
        let mut noise = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let frames = (0..90)
            .map(|t| {
                std::array::from_fn(|j| {
                    let ramp = 100.0 * (t as f64 / 60.0).min(1.0);
                    let scale = if j == 4 { 1.0 } else { 0.3 };
                    scale * ramp + 6.0 * noise()
                })
            })
            .collect();
        Motion::new(30.0, frames).unwrap()
    }

    #[test]
    fn smoothing_within_the_limits_solves_its_bound_quadratic() {
        let l = JointLimits::table1();
        let m = noisy_closure();
        assert!(l.violations(&m).count > 0);
        assert_eq!(l.smooth_within(&m, 0.0), l.clamp(&m), "0 only binds");
        let mut jitter = m.jitter();
        for smooth in [1.0, 10.0, 100.0] {
            let s = l.smooth_within(&m, smooth);
            assert_eq!(l.violations(&s).count, 0, "within the limits");
            assert!(
                s.jitter() < jitter,
                "smoother with {smooth}: {}",
                s.jitter()
            );
            jitter = s.jitter();
            // the optimality conditions of the box-bound quadratic, joint by joint
            for j in 0..NUM_JOINTS {
                let z: Vec<f64> = s.frames.iter().map(|f| f[j]).collect();
                let mut g = vec![0.0; z.len()];
                dtd(&z, &mut g);
                for t in 0..z.len() {
                    let grad = 2.0 * (z[t] - m.frames[t][j]) + 2.0 * smooth * g[t];
                    if z[t] <= l.min[j] + 1e-9 {
                        assert!(grad >= -1e-5, "joint {j} frame {t} at min: {grad}");
                    } else if z[t] >= l.max[j] - 1e-9 {
                        assert!(grad <= 1e-5, "joint {j} frame {t} at max: {grad}");
                    } else {
                        assert!(grad.abs() < 1e-5, "joint {j} frame {t}: {grad}");
                    }
                }
            }
        }
        // the knuckle reaches its limit and rests there, as the binding does
        let s = l.smooth_within(&m, 10.0);
        assert!(s.frames[80][4] > 89.0, "{}", s.frames[80][4]);
    }
}
