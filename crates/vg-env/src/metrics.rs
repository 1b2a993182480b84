//! Episode metrics: Sim(X, Y) of Eq. 18 and the centroid deviation η of Eq. 19.

/// Sim(X, Y) = l / max(n, m) (Eq. 18): `l` is the length of the longest common subsequence of
/// the simulated and the reference joint-angle sequences, where two frames match when the L2
/// norm of their joint-angle difference (radians) is below `d_min` (the paper's 0.5).
/// Returns a fraction in [0, 1]; 0 for an empty sequence.
pub fn sim_lcss(x: &[[f64; 20]], y: &[[f64; 20]], d_min: f64) -> f64 {
    let (n, m) = (x.len(), y.len());
    if n == 0 || m == 0 {
        return 0.0;
    }
    let close = |a: &[f64; 20], b: &[f64; 20]| {
        a.iter()
            .zip(b)
            .map(|(p, q)| (p - q) * (p - q))
            .sum::<f64>()
            .sqrt()
            < d_min
    };
    // two rolling rows of the LCSS table
    let mut prev = vec![0usize; m + 1];
    let mut cur = vec![0usize; m + 1];
    for xi in x {
        for j in 1..=m {
            cur[j] = if close(xi, &y[j - 1]) {
                prev[j - 1] + 1
            } else {
                prev[j].max(cur[j - 1])
            };
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m] as f64 / n.max(m) as f64
}

/// η (Eq. 19) of an episode, with the step it was taken at.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Eta {
    /// `|Δc| / (λ · base size)`, a fraction.
    pub value: f64,
    /// The step it was measured at: the first with all five fingertips in contact.
    pub step: usize,
}

/// Tracks η over an episode: the centroid deviation at the first step where all five tips are
/// in contact with the object, divided by `λ` times the object's base size.
///
/// η is defined only at that step (the paper's `t'`). An episode where the five tips are never
/// in contact at once is a failed grasp and has no η: [`EtaTracker::eta`] is `None`, never a
/// stand-in such as the last step's distance.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EtaTracker {
    first_all: Option<(usize, f64)>,
}

impl EtaTracker {
    /// Records a step: its index, the centroid deviation (metres) and whether all tips are in
    /// contact.
    pub fn record(&mut self, step: usize, centroid_dist: f64, all_touch: bool) {
        if all_touch && self.first_all.is_none() {
            self.first_all = Some((step, centroid_dist));
        }
    }

    /// The first step with all five tips in contact, if any.
    pub fn all_tips_step(&self) -> Option<usize> {
        self.first_all.map(|(s, _)| s)
    }

    /// η for an object of size `lambda * base_size` metres; `None` when the five tips were
    /// never in contact at once (no grasp).
    pub fn eta(&self, lambda: f64, base_size: f64) -> Option<Eta> {
        let scale = lambda * base_size;
        self.first_all.map(|(step, d)| Eta {
            value: d / scale,
            step,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(vals: &[f64]) -> Vec<[f64; 20]> {
        vals.iter().map(|&v| [v; 20]).collect()
    }

    #[test]
    fn identical_sequences_are_fully_similar() {
        let a = seq(&[0.0, 0.1, 0.2, 0.3]);
        assert_eq!(sim_lcss(&a, &a, 0.5), 1.0);
    }

    #[test]
    fn lcss_counts_matching_frames_in_order() {
        // per-joint differences of 0.2 rad over 20 joints give a norm of 0.89: no match
        let a = seq(&[0.0, 1.0, 2.0, 3.0]);
        let b = seq(&[0.0, 0.2, 2.0, 3.0, 4.0]);
        assert!((sim_lcss(&a, &b, 0.5) - 3.0 / 5.0).abs() < 1e-12);
        // a small offset below the threshold still matches: 0.1 * sqrt(20) = 0.447
        let c = seq(&[0.1, 1.1, 2.1, 3.1]);
        assert_eq!(sim_lcss(&a, &c, 0.5), 1.0);
        assert_eq!(sim_lcss(&a, &[], 0.5), 0.0);
    }

    #[test]
    fn eta_uses_the_first_all_touch_step() {
        let mut t = EtaTracker::default();
        t.record(0, 0.05, false);
        // no step with all five tips in contact: no grasp, no η (not the last step's distance)
        assert_eq!(t.eta(0.5, 0.08), None);
        assert_eq!(t.all_tips_step(), None);
        t.record(1, 0.002, true);
        t.record(2, 0.03, true);
        let e = t.eta(0.5, 0.08).unwrap();
        assert_eq!(e.step, 1);
        assert!((e.value - 0.002 / 0.04).abs() < 1e-12);
        assert_eq!(t.all_tips_step(), Some(1));
    }
}
