//! Convergence within known evaluation budgets, for fixed seeds.
//!
//! Budgets are about 1.5x the evaluations measured for these seeds (and in line with pycma
//! 4.5's figures for the same problems: ellipsoid 30-D full 27.5k, separable 7.3k;
//! Rosenbrock 10-D full 5.3k).

mod common;

use common::{ellipsoid, rosenbrock, sphere};
use vg_cmaes::{CmaesConfig, Covariance, StopReason, minimize};

fn run(
    f: fn(&[f64]) -> f64,
    n: usize,
    covariance: Covariance,
    seed: u64,
    budget: u64,
    target: f64,
) -> u64 {
    let cfg = CmaesConfig {
        sigma: 0.5,
        seed,
        covariance,
        max_evals: Some(budget),
        target: Some(target),
        tol_fun: 0.0,
        tol_x: 0.0,
        ..CmaesConfig::default()
    };
    let sol = minimize(f, &vec![0.3; n], &cfg).unwrap();
    assert_eq!(
        sol.stop,
        StopReason::Target,
        "{covariance:?} seed {seed}: f = {:e} after {} evals",
        sol.f,
        sol.evals
    );
    assert!(sol.f <= target);
    sol.evals
}

#[test]
fn sphere_10d() {
    for seed in 0..3 {
        run(sphere, 10, Covariance::Full, seed, 2_500, 1e-10);
        run(sphere, 10, Covariance::Separable, seed, 2_000, 1e-10);
    }
}

#[test]
fn sphere_100d_separable() {
    run(sphere, 100, Covariance::Separable, 0, 16_000, 1e-10);
}

#[test]
fn ellipsoid_10d() {
    for seed in 0..3 {
        run(ellipsoid, 10, Covariance::Full, seed, 7_000, 1e-10);
        run(ellipsoid, 10, Covariance::Separable, seed, 3_500, 1e-10);
    }
}

#[test]
fn ellipsoid_30d() {
    run(ellipsoid, 30, Covariance::Full, 0, 42_000, 1e-10);
    run(ellipsoid, 30, Covariance::Separable, 0, 12_000, 1e-10);
}

#[test]
fn rosenbrock_10d_full() {
    for seed in 0..3 {
        run(rosenbrock, 10, Covariance::Full, seed, 8_500, 1e-8);
    }
}

/// Separable CMA-ES cannot learn the curved valley's correlations: it gets there, but needs
/// ~20x the evaluations (pycma's sep-CMA: ~64k).
#[test]
fn rosenbrock_10d_separable_is_slow_but_gets_there() {
    let evals = run(rosenbrock, 10, Covariance::Separable, 0, 200_000, 1e-8);
    assert!(evals > 40_000, "{evals}");
}

#[test]
fn auto_covariance_is_full_in_small_dimension() {
    let auto = run(rosenbrock, 10, Covariance::Auto, 1, 8_500, 1e-8);
    let full = run(rosenbrock, 10, Covariance::Full, 1, 8_500, 1e-8);
    assert_eq!(auto, full);
}
