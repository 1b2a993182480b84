//! Test objectives and proptest strategies shared by the integration tests.
#![allow(dead_code)]

use proptest::prelude::*;

/// Dimensions for property tests: small enough for a fast full covariance.
pub const DIM: std::ops::RangeInclusive<usize> = 1..=12;
/// Root seeds for property tests.
pub const SEED: std::ops::Range<u64> = 0..1_000_000;
/// Initial step sizes.
pub const SIGMA: std::ops::Range<f64> = 0.05..3.0;
/// Objective shifts for the invariance test.
pub const SHIFT: std::ops::Range<f64> = -100.0..100.0;

/// `sum x_i^2`.
pub fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// `sum 10^(6 i / (n - 1)) x_i^2`: condition number 1e6.
pub fn ellipsoid(x: &[f64]) -> f64 {
    let n = x.len();
    if n == 1 {
        return x[0] * x[0];
    }
    x.iter()
        .enumerate()
        .map(|(i, v)| 1e6_f64.powf(i as f64 / (n as f64 - 1.0)) * v * v)
        .sum()
}

/// The ellipsoid in coordinates rotated by a fixed orthogonal matrix (products of Givens
/// rotations), so that a diagonal covariance cannot fit it.
pub fn rotated_ellipsoid(x: &[f64]) -> f64 {
    let mut y = x.to_vec();
    let n = y.len();
    for i in 0..n.saturating_sub(1) {
        let (c, s) = (0.8, 0.6);
        let (a, b) = (y[i], y[i + 1]);
        y[i] = c * a - s * b;
        y[i + 1] = s * a + c * b;
    }
    ellipsoid(&y)
}

/// Rosenbrock's function, minimum 0 at (1, ..., 1).
pub fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

/// The covariance models.
pub fn covariance() -> impl Strategy<Value = vg_cmaes::Covariance> {
    prop_oneof![
        Just(vg_cmaes::Covariance::Full),
        Just(vg_cmaes::Covariance::Separable)
    ]
}

/// The step-size rules.
pub fn step_size() -> impl Strategy<Value = vg_cmaes::StepSize> {
    prop_oneof![Just(vg_cmaes::StepSize::Csa), Just(vg_cmaes::StepSize::Tpa)]
}

/// The bound handlings.
pub fn bound_handling() -> impl Strategy<Value = vg_cmaes::BoundHandling> {
    prop_oneof![
        Just(vg_cmaes::BoundHandling::Transform),
        Just(vg_cmaes::BoundHandling::Reflect)
    ]
}

/// A box `(lower, upper)` of dimension `n` and a point inside it. Some widths are zero.
pub fn boxed_point(n: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Vec<f64>)> {
    (
        prop::collection::vec(-5.0..5.0_f64, n),
        prop::collection::vec(prop_oneof![1 => Just(0.0), 9 => 0.0..4.0_f64], n),
        prop::collection::vec(0.0..=1.0_f64, n),
    )
        .prop_map(|(lo, width, t)| {
            let hi: Vec<f64> = lo.iter().zip(&width).map(|(l, w)| l + w).collect();
            let x0 = lo
                .iter()
                .zip(&hi)
                .zip(&t)
                .map(|((l, h), t)| (l + t * (h - l)).clamp(*l, *h))
                .collect();
            (lo, hi, x0)
        })
}
