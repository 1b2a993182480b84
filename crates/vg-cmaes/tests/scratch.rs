#![allow(clippy::print_stdout, missing_docs)]
use vg_cmaes::*;

fn sphere(x: &[f64]) -> f64 { x.iter().map(|v| v * v).sum() }
fn elli(x: &[f64]) -> f64 { let n = x.len(); x.iter().enumerate().map(|(i, v)| 1e6f64.powf(i as f64 / (n as f64 - 1.0)) * v * v).sum() }
fn rosen(x: &[f64]) -> f64 { x.windows(2).map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2)).sum() }

#[test]
fn scratch() {
    for (name, f, n) in [("sphere", sphere as fn(&[f64]) -> f64, 10), ("sphere", sphere, 100), ("elli", elli, 10), ("elli", elli, 30), ("rosen", rosen, 10)] {
        for cov in [Covariance::Full, Covariance::Separable] {
            for seed in 0..3 {
                let cfg = CmaesConfig { sigma: 0.5, seed, covariance: cov, max_evals: Some(200_000), tol_fun: 0.0, tol_x: 0.0, ..Default::default() };
                let mut es = Cmaes::new(&vec![0.3; n], &cfg).unwrap();
                let mut fit = vec![0.0; es.popsize()];
                while es.best().1 > 1e-10 && es.stop().is_none() {
                    let p = es.ask();
                    for (fi, x) in fit.iter_mut().zip(p) { *fi = f(x); }
                    es.tell(&fit).unwrap();
                }
                println!("{name} n={n} {cov:?} seed {seed}: evals {} f {:.3e} sigma {:.3e} stop {:?}", es.evals(), es.best().1, es.sigma(), es.stop());
            }
        }
    }
}
