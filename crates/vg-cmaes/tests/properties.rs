//! Property tests: covariance stays symmetric positive definite, candidates respect the
//! bounds, runs are invariant under objective shifts and reproducible from the seed, and the
//! search converges on sphere and ellipsoid.

mod common;

use common::*;
use nalgebra::SymmetricEigen;
use proptest::prelude::*;
use vg_cmaes::{Bound, BoundHandling, Cmaes, CmaesConfig, Covariance, StepSize, minimize};

/// Runs `generations` generations from `x0` and returns every candidate's bits.
fn candidate_bits(
    x0: &[f64],
    cfg: &CmaesConfig,
    f: impl Fn(&[f64]) -> f64,
    generations: usize,
) -> Vec<u64> {
    let mut es = Cmaes::new(x0, cfg).unwrap();
    let mut bits = Vec::new();
    let mut fit = vec![0.0; es.popsize()];
    for _ in 0..generations {
        let pop = es.ask();
        bits.extend(pop.as_flat().iter().map(|v| v.to_bits()));
        for (fi, x) in fit.iter_mut().zip(pop) {
            *fi = f(x);
        }
        es.tell(&fit).unwrap();
    }
    bits
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn covariance_stays_symmetric_positive_definite(
        n in DIM,
        seed in SEED,
        sigma in SIGMA,
        covariance in covariance(),
        step_size in step_size(),
    ) {
        let cfg = CmaesConfig { sigma, seed, covariance, step_size, ..CmaesConfig::default() };
        let mut es = Cmaes::new(&vec![1.0; n], &cfg).unwrap();
        let mut fit = vec![0.0; es.popsize()];
        for _ in 0..60 {
            let pop = es.ask();
            for (fi, x) in fit.iter_mut().zip(pop) {
                *fi = rotated_ellipsoid(x);
            }
            es.tell(&fit).unwrap();
            let c = es.covariance_matrix();
            prop_assert_eq!(&c, &c.transpose());
            let eig = SymmetricEigen::new(c.clone());
            let min = eig.eigenvalues.min();
            prop_assert!(min > 0.0, "min eigenvalue {} at generation {}", min, es.generation());
            prop_assert!(es.sigma() > 0.0 && es.sigma().is_finite());
        }
    }

    #[test]
    fn candidates_never_leave_the_box(
        (lo, hi, x0) in DIM.prop_flat_map(boxed_point),
        seed in SEED,
        sigma in SIGMA,
        covariance in covariance(),
        handling in bound_handling(),
    ) {
        let cfg = CmaesConfig {
            sigma: sigma * 5.0,
            seed,
            covariance,
            bound_handling: handling,
            lower: Some(Bound::PerCoordinate(lo.clone())),
            upper: Some(Bound::PerCoordinate(hi.clone())),
            ..CmaesConfig::default()
        };
        let mut es = Cmaes::new(&x0, &cfg).unwrap();
        let mut fit = vec![0.0; es.popsize()];
        // The optimum lies far outside the box: the search presses against the bounds.
        let target: Vec<f64> = hi.iter().map(|h| h + 10.0).collect();
        for _ in 0..40 {
            let pop = es.ask();
            for x in pop {
                for ((v, l), h) in x.iter().zip(&lo).zip(&hi) {
                    prop_assert!(l <= v && v <= h, "{} outside [{}, {}]", v, l, h);
                }
            }
            for (fi, x) in fit.iter_mut().zip(pop) {
                *fi = x.iter().zip(&target).map(|(v, t)| (v - t).powi(2)).sum();
            }
            es.tell(&fit).unwrap();
            for ((v, l), h) in es.mean().iter().zip(&lo).zip(&hi) {
                prop_assert!(l <= v && v <= h);
            }
        }
    }

    #[test]
    fn shifting_the_objective_changes_nothing(
        n in DIM,
        seed in SEED,
        shift in SHIFT,
        covariance in covariance(),
        step_size in step_size(),
    ) {
        let cfg = CmaesConfig { sigma: 0.5, seed, covariance, step_size, ..CmaesConfig::default() };
        let x0 = vec![1.0; n];
        let plain = candidate_bits(&x0, &cfg, ellipsoid, 30);
        let shifted = candidate_bits(&x0, &cfg, |x| ellipsoid(x) + shift, 30);
        prop_assert!(plain == shifted);
    }

    #[test]
    fn same_seed_same_bits(
        n in DIM,
        seed in SEED,
        covariance in covariance(),
        step_size in step_size(),
    ) {
        let cfg = CmaesConfig { seed, covariance, step_size, ..CmaesConfig::default() };
        let x0 = vec![0.7; n];
        let a = candidate_bits(&x0, &cfg, rotated_ellipsoid, 25);
        let b = candidate_bits(&x0, &cfg, rotated_ellipsoid, 25);
        prop_assert!(a == b);
        let other = CmaesConfig { seed: seed + 1, ..cfg };
        let c = candidate_bits(&x0, &other, rotated_ellipsoid, 1);
        prop_assert!(a[..c.len()] != c[..]);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn converges_on_sphere_and_ellipsoid(
        n in 2..=8_usize,
        seed in SEED,
        covariance in covariance(),
    ) {
        for f in [sphere as fn(&[f64]) -> f64, ellipsoid] {
            let cfg = CmaesConfig {
                sigma: 0.5,
                seed,
                covariance,
                target: Some(1e-10),
                max_evals: Some(20_000),
                ..CmaesConfig::default()
            };
            let sol = minimize(f, &vec![0.5; n], &cfg).unwrap();
            prop_assert!(
                sol.f <= 1e-10,
                "f = {:e} after {} evals ({:?})",
                sol.f,
                sol.evals,
                sol.stop
            );
        }
    }
}

#[test]
fn minimize_is_bitwise_reproducible() {
    for covariance in [Covariance::Full, Covariance::Separable] {
        for step_size in [StepSize::Csa, StepSize::Tpa] {
            let cfg = CmaesConfig {
                seed: 11,
                covariance,
                step_size,
                lower: Some(Bound::Scalar(-1.0)),
                upper: Some(Bound::Scalar(0.9)),
                bound_handling: BoundHandling::Transform,
                max_evals: Some(3_000),
                ..CmaesConfig::default()
            };
            let a = minimize(rosenbrock, &[0.0; 5], &cfg).unwrap();
            let b = minimize(rosenbrock, &[0.0; 5], &cfg).unwrap();
            assert_eq!(a.f.to_bits(), b.f.to_bits());
            assert!(
                a.x.iter()
                    .zip(&b.x)
                    .all(|(p, q)| p.to_bits() == q.to_bits())
            );
            assert!(
                a.mean
                    .iter()
                    .zip(&b.mean)
                    .all(|(p, q)| p.to_bits() == q.to_bits())
            );
        }
    }
}
