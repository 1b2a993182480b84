//! CMA-ES (Hansen's covariance matrix adaptation evolution strategy) with ask/tell, box bounds
//! and a separable mode, plus the sliding-window trajectory optimisation of the paper's Eq. 3.
//!
//! [`Cmaes`] is the `(mu/mu_w, lambda)`-CMA-ES of Hansen's tutorial (arXiv:1604.00772) with its
//! default parameters and active (negative) weights, in ask/tell form;
//! [`Covariance::Separable`] is sep-CMA-ES (Ros & Hansen 2008), which scales to the hundreds or
//! thousands of dimensions of the window problems. In 300 dimensions and more the step size
//! follows two-point adaptation ([`StepSize::Tpa`]) as in pycma, because path-length control
//! adapts too slowly there. Box bounds map an unconstrained genotype into the box
//! ([`BoundHandling`]: pycma's linear-quadratic `BoundTransform` by default, or reflection), so
//! every candidate is feasible. The random stream is a `rand_pcg::Pcg64Mcg` seeded from
//! [`CmaesConfig::seed`] and sampled with `rand_distr::StandardNormal`: a run is bitwise
//! reproducible. The [`cmaes` crate](https://crates.io/crates/cmaes) has neither the separable
//! mode nor bounds (nor TPA), hence this implementation.
//!
//! The crate is pure math: the objective is a closure ([`minimize`]) or the caller's loop around
//! [`Cmaes::ask`] and [`Cmaes::tell`]. [`trajectory`] applies it to Eq. 3: smoothing a motion by
//! bounded per-frame offsets, window by window.
//!
//! ```
//! use vg_cmaes::{minimize, Bound, CmaesConfig};
//!
//! // Minimise a shifted sphere in the box [-1, 1]^4; the optimum (0.5, ...) is inside.
//! let cfg = CmaesConfig {
//!     sigma: 0.3,
//!     seed: 42,
//!     lower: Some(Bound::Scalar(-1.0)),
//!     upper: Some(Bound::Scalar(1.0)),
//!     ..CmaesConfig::default()
//! };
//! let sphere = |x: &[f64]| x.iter().map(|v| (v - 0.5).powi(2)).sum::<f64>();
//! let solution = minimize(sphere, &[0.0; 4], &cfg)?;
//! assert!(solution.f < 1e-10);
//! assert!(solution.x.iter().all(|v| (v - 0.5).abs() < 1e-4));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

mod bounds;
mod cmaes;
mod config;
mod error;
pub mod trajectory;

pub use crate::cmaes::{Cmaes, MAX_CONDITION, Population, Solution, StopReason, minimize};
pub use crate::config::{
    AUTO_FULL_MAX_DIM, Bound, BoundHandling, CmaesConfig, Covariance, StepSize, TPA_MIN_DIM,
};
pub use crate::error::{BoundSide, CmaesError};
pub use crate::trajectory::{TrajectoryConfig, TrajectoryResult, WindowSpec, energy, optimize};
