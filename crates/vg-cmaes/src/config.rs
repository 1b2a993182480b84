//! Configuration of one CMA-ES run.

use serde::{Deserialize, Serialize};

/// Which covariance model the search adapts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Covariance {
    /// Full `n x n` covariance (Hansen's CMA-ES). Learns rotated, correlated scalings; costs
    /// `O(n^2)` per sample and an eigendecomposition every `~1 / (10 n (c_1 + c_mu))` generations.
    Full,
    /// Diagonal covariance, sep-CMA-ES (Ros & Hansen 2008): `O(n)` per sample, learning rates
    /// `c_1` and `c_mu` multiplied by `(n + 2) / 3`. The choice for hundreds to thousands of
    /// dimensions.
    Separable,
    /// [`Covariance::Full`] when `n <= AUTO_FULL_MAX_DIM` (100), else [`Covariance::Separable`].
    #[default]
    Auto,
}

/// The largest dimension for which [`Covariance::Auto`] picks the full covariance.
///
/// Above it an eigendecomposition (`O(n^3)`) every few generations dominates the run time, and
/// the `O(n^2)` parameters of a full covariance cannot be learnt within a few thousand
/// generations anyway.
pub const AUTO_FULL_MAX_DIM: usize = 100;

impl Covariance {
    /// The concrete model for dimension `n`: `Full` or `Separable`, never `Auto`.
    #[must_use]
    pub fn resolve(self, n: usize) -> Self {
        match self {
            Self::Auto if n <= AUTO_FULL_MAX_DIM => Self::Full,
            Self::Auto => Self::Separable,
            other => other,
        }
    }
}

/// How the overall step size `sigma` is adapted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepSize {
    /// Cumulative step-size adaptation (path length control), Hansen's tutorial default:
    /// `sigma <- sigma exp((c_sigma / d_sigma) (||p_sigma|| / E||N(0, I)|| - 1))`. Its
    /// time horizon `1 / c_sigma ~ n / mu_eff` generations makes it slow in hundreds of
    /// dimensions.
    Csa,
    /// Two-point step-size adaptation (Hansen 2008; pycma's `CMAAdaptSigmaTPA`): candidates 0
    /// and 1 are `m +- sigma y` along the last mean shift `y`; the difference of their ranks,
    /// `z in [-1, 1]`, is smoothed `s <- 0.7 s + 0.3 sign(z) |z|^0.5` and
    /// `sigma <- sigma exp(s / (0.7 + 2 ln n))`. Adapts within tens of generations whatever `n`.
    Tpa,
    /// [`StepSize::Tpa`] when `n >= TPA_MIN_DIM` (300, as pycma), else [`StepSize::Csa`].
    #[default]
    Auto,
}

/// The smallest dimension for which [`StepSize::Auto`] picks TPA (pycma's `TPA_dimension`).
pub const TPA_MIN_DIM: usize = 300;

impl StepSize {
    /// The concrete rule for dimension `n`: `Csa` or `Tpa`, never `Auto`.
    #[must_use]
    pub fn resolve(self, n: usize) -> Self {
        match self {
            Self::Auto if n >= TPA_MIN_DIM => Self::Tpa,
            Self::Auto => Self::Csa,
            other => other,
        }
    }
}

/// A box bound: one value for every coordinate, or one per coordinate.
///
/// In TOML: `lower = -7.0` or `lower = [-1.0, -2.0, -3.0]`. Infinite entries leave that side of a
/// coordinate unbounded (`-inf` for a lower, `+inf` for an upper bound).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Bound {
    /// The same bound for every coordinate.
    Scalar(f64),
    /// One bound per coordinate; its length must equal the dimension of `x0`.
    PerCoordinate(Vec<f64>),
}

impl From<f64> for Bound {
    fn from(v: f64) -> Self {
        Self::Scalar(v)
    }
}

impl From<Vec<f64>> for Bound {
    fn from(v: Vec<f64>) -> Self {
        Self::PerCoordinate(v)
    }
}

/// How candidates are kept inside the box `[lower, upper]`.
///
/// In both schemes CMA-ES itself runs unconstrained on a *genotype* `g`; candidates handed out
/// by [`Cmaes::ask`](crate::Cmaes::ask) are the *phenotype* `T(g)`, which always lies in the
/// box. The mean, paths and covariance are those of `g`, so the sampling distribution is never
/// distorted by repairs, and the objective never sees an infeasible point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundHandling {
    /// pycma's `BoundTransform` (`BoxConstraintsLinQuadTransformation`): `T` is the identity
    /// inside `[l + a_l, u - a_u]`, quadratic in the margins `a_l = min((u - l) / 2,
    /// (1 + |l|) / 20)` (likewise `a_u`), continuously differentiable, and periodically mirrored
    /// beyond. Boundary optima become smooth minima of the genotype's objective.
    #[default]
    Transform,
    /// Reflection: `T` folds `g` back into the box like a triangle wave of period `2 (u - l)`.
    /// Piecewise linear; an optimum on the boundary becomes a kink.
    Reflect,
}

/// Settings of one CMA-ES run. All fields have defaults (see [`CmaesConfig::default`]).
///
/// ```toml
/// sigma = 0.3
/// max-evals = 20000
/// seed = 1
/// covariance = "separable"
/// lower = -7.0
/// upper = 7.0
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct CmaesConfig {
    /// Initial step size, in the units of `x`. Roughly a quarter of the width of the region the
    /// optimum is thought to lie in. Default `1.0`; e.g. `sigma = 0.3`.
    pub sigma: f64,
    /// Population size `lambda`. Default `None`: `4 + floor(3 ln n)` (Hansen's default); e.g.
    /// `popsize = 24`.
    pub popsize: Option<usize>,
    /// Stop once this many objective evaluations have been told (checked after each generation,
    /// so up to `lambda - 1` more may be used). Default `None`: `1000 (n + 5)^2`; e.g.
    /// `max-evals = 20000`.
    pub max_evals: Option<u64>,
    /// Seed of the run's random stream (`rand_pcg::Pcg64Mcg`). The same seed, `x0` and objective
    /// give a bitwise identical run. Default `0`; e.g. `seed = 7`.
    pub seed: u64,
    /// Covariance model. Default `"auto"`: full up to 100 dimensions, separable above; e.g.
    /// `covariance = "separable"`.
    pub covariance: Covariance,
    /// Step-size adaptation. Default `"auto"`: CSA below 300 dimensions, TPA from 300; e.g.
    /// `step-size = "csa"`.
    pub step_size: StepSize,
    /// Active CMA (negative recombination weights for the worst half of the population, as in
    /// Hansen's tutorial and pycma). Default `true`; e.g. `active = false`.
    pub active: bool,
    /// Lower box bound. Default `None` (unbounded); e.g. `lower = -7.0`.
    pub lower: Option<Bound>,
    /// Upper box bound. Default `None` (unbounded); e.g. `upper = 7.0`.
    pub upper: Option<Bound>,
    /// How candidates are kept in the box. Default `"transform"`; e.g.
    /// `bound-handling = "reflect"`.
    pub bound_handling: BoundHandling,
    /// Stop as soon as a told fitness is `<=` this value, in units of the objective. Default
    /// `None` (no target); e.g. `target = 1e-8`.
    pub target: Option<f64>,
    /// Stop when the best fitness of the last `10 + ceil(30 n / lambda)` generations, and the
    /// fitness values of the current generation, all lie within a range smaller than this.
    /// In units of the objective; `0` disables. Default `1e-11`; e.g. `tol-fun = 1e-9`.
    pub tol_fun: f64,
    /// Stop when `sigma * max_i(max(sqrt(C_ii), |p_c,i|)) < tol_x`, i.e. the search distribution
    /// has collapsed. In units of `x`; `0` disables. Default `1e-11`; e.g. `tol-x = 1e-9`.
    pub tol_x: f64,
}

impl Default for CmaesConfig {
    fn default() -> Self {
        Self {
            sigma: 1.0,
            popsize: None,
            max_evals: None,
            seed: 0,
            covariance: Covariance::Auto,
            step_size: StepSize::Auto,
            active: true,
            lower: None,
            upper: None,
            bound_handling: BoundHandling::Transform,
            target: None,
            tol_fun: 1e-11,
            tol_x: 1e-11,
        }
    }
}

impl CmaesConfig {
    /// Hansen's default population size `4 + floor(3 ln n)` for dimension `n`.
    #[must_use]
    pub fn default_popsize(n: usize) -> usize {
        4 + (3.0 * (n.max(1) as f64).ln()).floor() as usize
    }

    /// The population size used for dimension `n`: `popsize` or the default.
    #[must_use]
    pub fn resolved_popsize(&self, n: usize) -> usize {
        self.popsize.unwrap_or_else(|| Self::default_popsize(n))
    }

    /// The evaluation budget used for dimension `n`: `max_evals` or `1000 (n + 5)^2`.
    #[must_use]
    pub fn resolved_max_evals(&self, n: usize) -> u64 {
        self.max_evals.unwrap_or_else(|| {
            let k = n as u64 + 5;
            1000 * k * k
        })
    }
}
