//! Measures the sliding-window Eq. 3 optimisation on the reference motion.
//!
//! ```text
//! cargo run --release -p vg-cmaes --example eq3_bench -- \
//!     [PATH/angles_filtered.json] [--windows 16 | --frames 8] [--budget 20000] \
//!     [--covariance separable|full] [--step-size auto|csa|tpa] [--sigma 0.3] [--w 1] \
//!     [--chi 7] [--seed 1] [--bound transform|reflect] [--popsize N] [--limit-frames N] \
//!     [--optimum 5723.70] [--quiet]
//! ```
//!
//! The input is `{"angles": [[f64; d]; n]}` in degrees (default:
//! `/work/shared/bench/cmaes-eq3/angles_filtered.json`); settings not given are those of
//! [`TrajectoryConfig::default`] with seed 1, and `--limit-frames` keeps only the first frames.
//! Prints one line per window problem (unless `--quiet`), then the total wall time,
//! evaluations, `E`, `E1`, `E2`, `E` of zero offsets and the gap to `--optimum` (the exact
//! whole-sequence optimum for `w = 1`).

// An example's job is to print.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::time::Instant;

use vg_cmaes::{BoundHandling, Covariance, StepSize, TrajectoryConfig, WindowSpec, optimize};

fn value<T: std::str::FromStr>(
    args: &mut impl Iterator<Item = String>,
    flag: &str,
) -> Result<T, String> {
    let v = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
    v.parse().map_err(|_| format!("bad value for {flag}: {v}"))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut path = String::from("/work/shared/bench/cmaes-eq3/angles_filtered.json");
    let mut cfg = TrajectoryConfig {
        seed: 1,
        ..TrajectoryConfig::default()
    };
    let mut optimum = 5723.70;
    let mut quiet = false;
    let mut limit: Option<usize> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--windows" => cfg.windows = WindowSpec::Count(value(&mut args, &arg)?),
            "--frames" => cfg.windows = WindowSpec::Frames(value(&mut args, &arg)?),
            "--budget" => cfg.max_evals_per_problem = value(&mut args, &arg)?,
            "--sigma" => cfg.sigma = value(&mut args, &arg)?,
            "--w" => cfg.w = value(&mut args, &arg)?,
            "--chi" => cfg.chi = value(&mut args, &arg)?,
            "--seed" => cfg.seed = value(&mut args, &arg)?,
            "--popsize" => cfg.popsize = Some(value(&mut args, &arg)?),
            "--optimum" => optimum = value(&mut args, &arg)?,
            "--quiet" => quiet = true,
            "--limit-frames" => limit = Some(value(&mut args, &arg)?),
            "--covariance" => {
                cfg.covariance = match value::<String>(&mut args, &arg)?.as_str() {
                    "separable" | "sep" => Covariance::Separable,
                    "full" => Covariance::Full,
                    "auto" => Covariance::Auto,
                    other => return Err(format!("unknown covariance {other}").into()),
                }
            }
            "--step-size" => {
                cfg.step_size = match value::<String>(&mut args, &arg)?.as_str() {
                    "csa" => StepSize::Csa,
                    "tpa" => StepSize::Tpa,
                    "auto" => StepSize::Auto,
                    other => return Err(format!("unknown step size {other}").into()),
                }
            }
            "--bound" => {
                cfg.bound_handling = match value::<String>(&mut args, &arg)?.as_str() {
                    "transform" => BoundHandling::Transform,
                    "reflect" => BoundHandling::Reflect,
                    other => return Err(format!("unknown bound handling {other}").into()),
                }
            }
            flag if flag.starts_with("--") => return Err(format!("unknown flag {flag}").into()),
            _ => path = arg,
        }
    }

    #[derive(serde::Deserialize)]
    struct Input {
        angles: Vec<Vec<f64>>,
    }
    let input: Input = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    let n = input.angles.len();
    let d = input.angles.first().map_or(0, Vec::len);
    if input.angles.iter().any(|row| row.len() != d) {
        return Err("rows of unequal length".into());
    }
    let n = limit.map_or(n, |l| l.min(n));
    let frames: Vec<f64> = input.angles.into_iter().take(n).flatten().collect();
    println!("{path}: {n} frames x {d} joints; {cfg:?}");

    let start = Instant::now();
    let result = optimize(&frames, d, &cfg, |p| {
        if !quiet {
            println!(
                "[{:3}] frames {:4}..{:4} dims {:4} lambda {:2} evals {:6} wall {:6.3}s E {:9.3} -> {:9.3} sigma {:.3e} {:?} {}",
                p.index,
                p.frames.start,
                p.frames.end,
                p.dims,
                p.popsize,
                p.evals,
                p.wall_secs,
                p.e_init,
                p.e_final,
                p.sigma_final,
                p.picked,
                p.stop
            );
        }
    })?;
    let wall = start.elapsed().as_secs_f64();
    let e = result.energy;
    let max_abs = result.offsets.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    println!(
        "TOTAL windows={:?} budget={} cov={:?} problems={} wall={wall:.3}s evals={} E={:.3} (E1={:.3} E2={:.3}; zero offsets E={:.3}) gap={:+.3}% max|x|={max_abs:.3}",
        cfg.windows,
        cfg.max_evals_per_problem,
        cfg.covariance,
        result.problems.len(),
        result.total_evals(),
        e.total,
        e.e1,
        e.e2,
        result.energy_zero.total,
        100.0 * (e.total - optimum) / optimum,
    );
    Ok(())
}
