//! The CMA-ES state machine: `ask` candidates, `tell` their fitness.

use nalgebra::{DMatrix, SymmetricEigen};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;

use crate::bounds::BoxBounds;
use crate::config::{CmaesConfig, Covariance, StepSize};
use crate::error::CmaesError;

/// Stop when the covariance's condition number (largest / smallest eigenvalue) exceeds this.
pub const MAX_CONDITION: f64 = 1e14;

/// TPA's smoothing coefficient of the rank difference (pycma's `c`).
const TPA_C: f64 = 0.3;

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum StopReason {
    /// The evaluation budget ([`CmaesConfig::max_evals`]) is spent.
    MaxEvals,
    /// A fitness reached [`CmaesConfig::target`].
    Target,
    /// The fitness range fell below [`CmaesConfig::tol_fun`].
    TolFun,
    /// The step size fell below [`CmaesConfig::tol_x`].
    TolX,
    /// The covariance's condition number exceeded [`MAX_CONDITION`], or it lost positive
    /// definiteness numerically.
    ConditionCov,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::MaxEvals => "max-evals",
            Self::Target => "target",
            Self::TolFun => "tol-fun",
            Self::TolX => "tol-x",
            Self::ConditionCov => "condition-cov",
        })
    }
}

/// The candidates of one generation: `len()` rows of `dim()` coordinates, row-major in one
/// buffer (no allocation per generation).
#[derive(Clone, Copy, Debug)]
pub struct Population<'a> {
    data: &'a [f64],
    dim: usize,
}

impl<'a> Population<'a> {
    /// Number of candidates (`lambda`).
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Always `false`: a population has at least two candidates.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Coordinates per candidate (`n`).
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Candidate `i`, or `None` past the end.
    #[must_use]
    pub fn get(&self, i: usize) -> Option<&'a [f64]> {
        self.data.get(i * self.dim..(i + 1) * self.dim)
    }

    /// The candidates in order.
    pub fn iter(&self) -> std::slice::ChunksExact<'a, f64> {
        self.data.chunks_exact(self.dim)
    }

    /// All candidates as one row-major `len() x dim()` buffer.
    #[must_use]
    pub fn as_flat(&self) -> &'a [f64] {
        self.data
    }
}

impl<'a> IntoIterator for Population<'a> {
    type Item = &'a [f64];
    type IntoIter = std::slice::ChunksExact<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl std::ops::Index<usize> for Population<'_> {
    type Output = [f64];
    fn index(&self, i: usize) -> &[f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
}

/// Strategy parameters, fixed for a run (Hansen 2016, Table 1 and Appendix A).
#[derive(Clone, Debug)]
struct Params {
    lambda: usize,
    mu: usize,
    /// Recombination weights, `lambda` of them: positive for the best `mu`, sum 1; negative
    /// (active CMA) or zero for the rest.
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    /// `E||N(0, I)||`.
    chi_n: f64,
    /// Generations between eigendecompositions (full covariance only).
    eigen_interval: u64,
    /// Length of the best-fitness history for `tol_fun`.
    hist_len: usize,
}

impl Params {
    fn new(n: usize, lambda: usize, mode: Covariance, active: bool) -> Self {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=lambda)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let pos = &raw[..mu];
        let neg = &raw[mu..];
        let sum_pos: f64 = pos.iter().sum();
        let mu_eff = sum_pos * sum_pos / pos.iter().map(|w| w * w).sum::<f64>();
        let sum_neg: f64 = neg.iter().filter(|w| **w < 0.0).sum();
        let sum_neg_sq: f64 = neg.iter().filter(|w| **w < 0.0).map(|w| w * w).sum();
        let mu_eff_neg = if sum_neg_sq > 0.0 {
            sum_neg * sum_neg / sum_neg_sq
        } else {
            0.0
        };

        let alpha_cov = 2.0;
        let mut c_1 = alpha_cov / ((nf + 1.3).powi(2) + mu_eff);
        let mut c_mu = (1.0 - c_1).min(
            alpha_cov * (0.25 + mu_eff + 1.0 / mu_eff - 2.0)
                / ((nf + 2.0).powi(2) + alpha_cov * mu_eff / 2.0),
        );
        if mode == Covariance::Separable {
            // Ros & Hansen 2008: a diagonal has n, not n^2 / 2, parameters to learn.
            let scale = (nf + 2.0) / 3.0;
            c_1 = (c_1 * scale).min(1.0);
            c_mu = (c_mu * scale).min(1.0 - c_1);
        }
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);

        let mut weights = vec![0.0; lambda];
        for (w, r) in weights.iter_mut().zip(pos) {
            *w = r / sum_pos;
        }
        if active && sum_neg < 0.0 {
            let alpha_mu_neg = 1.0 + c_1 / c_mu;
            let alpha_mueff_neg = 1.0 + 2.0 * mu_eff_neg / (mu_eff + 2.0);
            let alpha_posdef_neg = (1.0 - c_1 - c_mu) / (nf * c_mu);
            let scale = alpha_mu_neg.min(alpha_mueff_neg).min(alpha_posdef_neg) / -sum_neg;
            for (w, r) in weights[mu..].iter_mut().zip(neg) {
                *w = if *r < 0.0 { r * scale } else { 0.0 };
            }
        }

        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let eigen_interval = ((1.0 / (10.0 * nf * (c_1 + c_mu))).floor() as u64).max(1);
        let hist_len = 10 + (30.0 * nf / lambda as f64).ceil() as usize;
        Self {
            lambda,
            mu,
            weights,
            mu_eff,
            c_sigma,
            d_sigma,
            c_c,
            c_1,
            c_mu,
            chi_n,
            eigen_interval,
            hist_len,
        }
    }
}

/// The covariance and its factorisation `C = B diag(d)^2 B^T`.
#[derive(Clone, Debug)]
enum Cov {
    /// Full `C`; `b` and `d` are refreshed every `eigen_interval` generations.
    Full {
        c: DMatrix<f64>,
        b: DMatrix<f64>,
        d: Vec<f64>,
        last_eigen: u64,
    },
    /// Diagonal `C = diag(c)`, `d = sqrt(c)`.
    Separable { c: Vec<f64>, d: Vec<f64> },
}

/// A CMA-ES run in ask/tell form.
///
/// Generation `g` samples `lambda` candidates (`n` coordinates each)
///
/// ```text
/// z_k ~ N(0, I),   y_k = B diag(d) z_k,   x_k = T(m + sigma y_k),   k = 0..lambda
/// ```
///
/// with `C = B diag(d)^2 B^T` (`B = I` in separable mode) and `T` the bound map of
/// [`BoundHandling`](crate::BoundHandling) (the identity without bounds). After ranking,
/// with `y_w = sum_{i<mu} w_i y_{i:lambda}` (Hansen 2016, Appendix A):
///
/// ```text
/// m       <- m + sigma y_w
/// p_sigma <- (1 - c_s) p_sigma + sqrt(c_s (2 - c_s) mu_eff) C^{-1/2} y_w
/// p_c     <- (1 - c_c) p_c + h_sigma sqrt(c_c (2 - c_c) mu_eff) y_w
/// C       <- (1 + c_1 delta(h_sigma) - c_1 - c_mu sum_i w_i) C + c_1 p_c p_c^T
///            + c_mu sum_{i<lambda} w_i° y_{i:lambda} y_{i:lambda}^T
/// sigma   <- sigma exp(min(1, (c_s / d_s) (||p_sigma|| / E||N(0, I)|| - 1)))      (CSA)
/// ```
///
/// where `w_i° = w_i` for positive and `w_i n / ||z_{i:lambda}||^2` for negative weights
/// (active CMA). The eigendecomposition of a full `C` is refreshed every
/// `max(1, floor(1 / (10 n (c_1 + c_mu))))` generations. With [`StepSize::Tpa`], candidates
/// 0 and 1 are mirrored along the last mean shift and `sigma` follows their rank difference
/// instead of `p_sigma` (then `h_sigma = 1`).
///
/// No allocation happens per generation except the eigendecomposition of a full covariance.
///
/// ```
/// use vg_cmaes::{Cmaes, CmaesConfig};
/// let cfg = CmaesConfig { sigma: 0.5, seed: 3, ..CmaesConfig::default() };
/// let mut es = Cmaes::new(&[1.0, -2.0, 0.5], &cfg)?;
/// let mut fitness = vec![0.0; es.popsize()];
/// while es.stop().is_none() {
///     let population = es.ask();
///     for (f, x) in fitness.iter_mut().zip(population) {
///         *f = x.iter().map(|v| v * v).sum();
///     }
///     es.tell(&fitness)?;
/// }
/// assert!(es.best().1 < 1e-10);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct Cmaes {
    n: usize,
    mode: Covariance,
    params: Params,
    bounds: Option<BoxBounds>,
    max_evals: u64,
    target: Option<f64>,
    tol_fun: f64,
    tol_x: f64,
    rng: Pcg64Mcg,

    /// Mean of the genotype distribution.
    m_geno: Vec<f64>,
    /// Phenotype of `m_geno`, inside the bounds (what [`Cmaes::mean`] returns).
    mean: Vec<f64>,
    sigma: f64,
    p_sigma: Vec<f64>,
    p_c: Vec<f64>,
    cov: Cov,

    /// `lambda x n` standard normal samples of the current generation.
    z: Vec<f64>,
    /// `lambda x n` steps `y = B diag(d) z`.
    y: Vec<f64>,
    /// `lambda x n` phenotypes handed out by `ask`.
    x: Vec<f64>,
    order: Vec<usize>,
    /// Scratch of length `n`.
    z_w: Vec<f64>,
    y_w: Vec<f64>,
    tmp: Vec<f64>,
    /// Adjusted weights `w_i°` of the current generation (by rank).
    w_adj: Vec<f64>,
    asked: bool,
    /// Two-point step-size adaptation instead of CSA.
    tpa: bool,
    /// TPA's smoothed rank difference.
    tpa_s: f64,

    best_x: Vec<f64>,
    best_f: f64,
    evals: u64,
    generation: u64,
    /// Ring buffer of the best fitness of the last `hist_len` generations.
    hist: Vec<f64>,
    stop: Option<StopReason>,
}

impl Cmaes {
    /// Starts a run at `x0` (inside the bounds, if any), validating the configuration.
    ///
    /// # Errors
    /// [`CmaesError`] for an empty or non-finite `x0`, a non-positive `sigma`, a population
    /// below 2, a zero budget, negative tolerances, malformed bounds, or `x0` outside them.
    pub fn new(x0: &[f64], cfg: &CmaesConfig) -> Result<Self, CmaesError> {
        let n = x0.len();
        if n == 0 {
            return Err(CmaesError::EmptyX0);
        }
        if let Some((index, &value)) = x0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CmaesError::NonFiniteX0 { index, value });
        }
        if !(cfg.sigma.is_finite() && cfg.sigma > 0.0) {
            return Err(CmaesError::InvalidSigma(cfg.sigma));
        }
        let lambda = cfg.resolved_popsize(n);
        if lambda < 2 {
            return Err(CmaesError::InvalidPopsize(lambda));
        }
        let max_evals = cfg.resolved_max_evals(n);
        if max_evals == 0 {
            return Err(CmaesError::InvalidMaxEvals);
        }
        for (name, value) in [("tol-fun", cfg.tol_fun), ("tol-x", cfg.tol_x)] {
            if value.is_nan() || value < 0.0 {
                return Err(CmaesError::InvalidTolerance { name, value });
            }
        }
        let bounds = BoxBounds::new(
            cfg.lower.as_ref(),
            cfg.upper.as_ref(),
            n,
            cfg.bound_handling,
        )?;
        let m_geno = match &bounds {
            Some(b) => {
                b.check_inside(x0)?;
                (0..n).map(|i| b.to_geno(i, x0[i])).collect()
            }
            None => x0.to_vec(),
        };
        let mode = cfg.covariance.resolve(n);
        let params = Params::new(n, lambda, mode, cfg.active);
        let cov = match mode {
            Covariance::Full => Cov::Full {
                c: DMatrix::identity(n, n),
                b: DMatrix::identity(n, n),
                d: vec![1.0; n],
                last_eigen: 0,
            },
            _ => Cov::Separable {
                c: vec![1.0; n],
                d: vec![1.0; n],
            },
        };
        let hist_len = params.hist_len;
        let mut es = Self {
            n,
            mode,
            params,
            bounds,
            max_evals,
            target: cfg.target,
            tol_fun: cfg.tol_fun,
            tol_x: cfg.tol_x,
            rng: Pcg64Mcg::seed_from_u64(cfg.seed),
            m_geno,
            mean: vec![0.0; n],
            sigma: cfg.sigma,
            p_sigma: vec![0.0; n],
            p_c: vec![0.0; n],
            cov,
            z: vec![0.0; lambda * n],
            y: vec![0.0; lambda * n],
            x: vec![0.0; lambda * n],
            order: (0..lambda).collect(),
            z_w: vec![0.0; n],
            y_w: vec![0.0; n],
            tmp: vec![0.0; n],
            w_adj: vec![0.0; lambda],
            asked: false,
            tpa: cfg.step_size.resolve(n) == StepSize::Tpa,
            tpa_s: 0.0,
            best_x: x0.to_vec(),
            best_f: f64::INFINITY,
            evals: 0,
            generation: 0,
            hist: vec![f64::INFINITY; hist_len],
            stop: None,
        };
        es.update_mean_pheno();
        Ok(es)
    }

    /// Samples a new generation and returns its candidates, all inside the bounds.
    ///
    /// Calling `ask` again before [`Cmaes::tell`] returns the same candidates.
    pub fn ask(&mut self) -> Population<'_> {
        if !self.asked {
            self.sample();
            self.asked = true;
        }
        Population {
            data: &self.x,
            dim: self.n,
        }
    }

    fn sample(&mut self) {
        let n = self.n;
        for v in self.z.iter_mut() {
            *v = self.rng.sample(StandardNormal);
        }
        let z = self.z.chunks_exact(n);
        let y = self.y.chunks_exact_mut(n);
        for (zk, yk) in z.zip(y) {
            match &self.cov {
                Cov::Separable { d, .. } => {
                    for ((yi, zi), di) in yk.iter_mut().zip(zk).zip(d) {
                        *yi = di * zi;
                    }
                }
                Cov::Full { b, d, .. } => {
                    yk.fill(0.0);
                    for (j, (zj, dj)) in zk.iter().zip(d).enumerate() {
                        let s = zj * dj;
                        for (yi, bij) in yk.iter_mut().zip(b.column(j).iter()) {
                            *yi += bij * s;
                        }
                    }
                }
            }
        }
        if self.tpa && self.generation > 0 {
            self.mirror_mean_shift();
        }
        let sigma = self.sigma;
        let y = self.y.chunks_exact(n);
        let x = self.x.chunks_exact_mut(n);
        for (yk, xk) in y.zip(x) {
            match &self.bounds {
                None => {
                    for ((xi, mi), yi) in xk.iter_mut().zip(&self.m_geno).zip(yk) {
                        *xi = mi + sigma * yi;
                    }
                }
                Some(bounds) => {
                    for (i, ((xi, mi), yi)) in xk.iter_mut().zip(&self.m_geno).zip(yk).enumerate() {
                        *xi = bounds.to_pheno(i, mi + sigma * yi);
                    }
                }
            }
        }
    }

    /// TPA: replace candidates 0 and 1 by `m +- sigma y`, with `y` the last mean shift (in units
    /// of sigma) rescaled to the Mahalanobis length of candidate 0's random `z` (a chi_n
    /// sample), as pycma does.
    fn mirror_mean_shift(&mut self) {
        let n = self.n;
        // tmp <- C^{-1/2} y_w in the eigenbasis: diag(d)^-1 B^T y_w.
        match &self.cov {
            Cov::Separable { d, .. } => {
                for ((t, yw), di) in self.tmp.iter_mut().zip(&self.y_w).zip(d) {
                    *t = yw / di;
                }
            }
            Cov::Full { b, d, .. } => {
                for (j, (t, dj)) in self.tmp.iter_mut().zip(d).enumerate() {
                    let dot: f64 = b
                        .column(j)
                        .iter()
                        .zip(&self.y_w)
                        .map(|(bij, yw)| bij * yw)
                        .sum();
                    *t = dot / dj;
                }
            }
        }
        let u_norm = self.tmp.iter().map(|v| v * v).sum::<f64>().sqrt();
        let r = self.z[..n].iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(u_norm > 0.0 && u_norm.is_finite()) {
            return;
        }
        let scale = r / u_norm;
        let (z0, z1) = self.z[..2 * n].split_at_mut(n);
        let (y0, y1) = self.y[..2 * n].split_at_mut(n);
        for j in 0..n {
            y0[j] = scale * self.y_w[j];
            y1[j] = -y0[j];
        }
        // z such that y = B diag(d) z (in the separable case B = I): z = diag(d)^-1 B^T y.
        for j in 0..n {
            z0[j] = scale * self.tmp[j];
            z1[j] = -z0[j];
        }
    }

    /// Reports the fitness (to minimise) of the candidates of the last [`Cmaes::ask`], in the
    /// same order, and updates the search distribution.
    ///
    /// Only the ranking of the values is used, so the run is invariant under any strictly
    /// increasing transformation of the objective; `+inf` is allowed (ranked last).
    ///
    /// # Errors
    /// [`CmaesError::TellWithoutAsk`], [`CmaesError::FitnessLength`] or
    /// [`CmaesError::NanFitness`]; the state is unchanged then.
    pub fn tell(&mut self, fitness: &[f64]) -> Result<(), CmaesError> {
        if !self.asked {
            return Err(CmaesError::TellWithoutAsk);
        }
        let (n, lambda) = (self.n, self.params.lambda);
        if fitness.len() != lambda {
            return Err(CmaesError::FitnessLength {
                expected: lambda,
                got: fitness.len(),
            });
        }
        if let Some(index) = fitness.iter().position(|f| f.is_nan()) {
            return Err(CmaesError::NanFitness { index });
        }
        self.asked = false;
        self.evals += lambda as u64;
        self.generation += 1;

        // Rank; ties keep the candidate order, so the ranking is deterministic.
        for (i, o) in self.order.iter_mut().enumerate() {
            *o = i;
        }
        self.order
            .sort_unstable_by(|&a, &b| fitness[a].total_cmp(&fitness[b]).then(a.cmp(&b)));
        let best = self.order[0];
        if fitness[best] < self.best_f {
            self.best_f = fitness[best];
            self.best_x
                .copy_from_slice(&self.x[best * n..(best + 1) * n]);
        }
        let hist_len = self.hist.len();
        self.hist[(self.generation as usize - 1) % hist_len] = fitness[best];

        self.update_distribution();
        if self.tpa && self.generation > 1 {
            // z in [-1, 1]: positive when the sample along the last mean shift beat its mirror.
            let (f0, f1) = (fitness[0], fitness[1]);
            let below = |t: f64| fitness.iter().filter(|&&f| f < t).count() as f64;
            let z = (below(f1) - below(f0)) / (lambda as f64 - 1.0);
            self.tpa_s = (1.0 - TPA_C) * self.tpa_s + TPA_C * z.signum() * z.abs().sqrt();
            let nf = n as f64;
            let damp = 0.7 + 2.0 * nf.ln() + 2.0 * ((lambda as f64 - nf).max(1.0)).ln();
            self.sigma *= (self.tpa_s / damp).exp();
        }
        self.rescale_if_degenerate();
        self.update_mean_pheno();
        self.stop = self.check_stop(fitness);
        Ok(())
    }

    fn update_distribution(&mut self) {
        let n = self.n;
        let p = &self.params;
        let (c_sigma, c_c, mu_eff) = (p.c_sigma, p.c_c, p.mu_eff);

        // Weighted mean of the selected steps, in y and in z.
        self.y_w.fill(0.0);
        self.z_w.fill(0.0);
        for (&k, &w) in self.order.iter().zip(&p.weights[..p.mu]) {
            let zk = &self.z[k * n..(k + 1) * n];
            let yk = &self.y[k * n..(k + 1) * n];
            for ((zw, yw), (zi, yi)) in self
                .z_w
                .iter_mut()
                .zip(self.y_w.iter_mut())
                .zip(zk.iter().zip(yk))
            {
                *zw += w * zi;
                *yw += w * yi;
            }
        }
        // m <- m + sigma y_w  (c_m = 1).
        for (m, yw) in self.m_geno.iter_mut().zip(&self.y_w) {
            *m += self.sigma * yw;
        }

        // p_sigma <- (1 - c_s) p_sigma + sqrt(c_s (2 - c_s) mu_eff) C^{-1/2} y_w,
        // with C^{-1/2} y_w = B z_w.
        match &self.cov {
            Cov::Separable { .. } => self.tmp.copy_from_slice(&self.z_w),
            Cov::Full { b, .. } => {
                self.tmp.fill(0.0);
                for (j, zj) in self.z_w.iter().enumerate() {
                    for (t, bij) in self.tmp.iter_mut().zip(b.column(j).iter()) {
                        *t += bij * zj;
                    }
                }
            }
        }
        let cs_fac = (c_sigma * (2.0 - c_sigma) * mu_eff).sqrt();
        for (ps, t) in self.p_sigma.iter_mut().zip(&self.tmp) {
            *ps = (1.0 - c_sigma) * *ps + cs_fac * t;
        }
        let ps_norm = self.p_sigma.iter().map(|v| v * v).sum::<f64>().sqrt();
        let g = self.generation as f64;
        let h_sigma = self.tpa
            || ps_norm / (1.0 - (1.0 - c_sigma).powf(2.0 * g)).sqrt()
                < (1.4 + 2.0 / (n as f64 + 1.0)) * p.chi_n;

        // p_c <- (1 - c_c) p_c + h_sigma sqrt(c_c (2 - c_c) mu_eff) y_w.
        let cc_fac = if h_sigma {
            (c_c * (2.0 - c_c) * mu_eff).sqrt()
        } else {
            0.0
        };
        for (pc, yw) in self.p_c.iter_mut().zip(&self.y_w) {
            *pc = (1.0 - c_c) * *pc + cc_fac * yw;
        }

        // Weights w_i°: negative ones rescaled by n / ||C^{-1/2} y_i||^2 = n / ||z_i||^2.
        for ((wa, &w), &k) in self.w_adj.iter_mut().zip(&p.weights).zip(&self.order) {
            *wa = if w >= 0.0 {
                w
            } else {
                let z2: f64 = self.z[k * n..(k + 1) * n].iter().map(|v| v * v).sum();
                w * n as f64 / z2.max(1e-300)
            };
        }
        let delta_h = if h_sigma { 0.0 } else { c_c * (2.0 - c_c) };
        let sum_w: f64 = p.weights.iter().sum();
        let decay = 1.0 + p.c_1 * delta_h - p.c_1 - p.c_mu * sum_w;
        let (c_1, c_mu) = (p.c_1, p.c_mu);

        match &mut self.cov {
            Cov::Separable { c, d } => {
                for (ci, pc) in c.iter_mut().zip(&self.p_c) {
                    *ci = decay * *ci + c_1 * pc * pc;
                }
                for (&k, &wa) in self.order.iter().zip(&self.w_adj) {
                    if wa == 0.0 {
                        continue;
                    }
                    let s = c_mu * wa;
                    for (ci, yi) in c.iter_mut().zip(&self.y[k * n..(k + 1) * n]) {
                        *ci += s * yi * yi;
                    }
                }
                for (di, ci) in d.iter_mut().zip(c.iter()) {
                    *di = ci.max(0.0).sqrt();
                }
            }
            Cov::Full {
                c,
                b,
                d,
                last_eigen,
            } => {
                // Column-major: column j is cs[j * n..(j + 1) * n]. Update the upper triangle
                // (rows 0..=j of each column), then mirror, so C stays exactly symmetric.
                let cs = c.as_mut_slice();
                for (j, col) in cs.chunks_exact_mut(n).enumerate() {
                    let pcj = c_1 * self.p_c[j];
                    for (cij, pci) in col[..=j].iter_mut().zip(&self.p_c) {
                        *cij = decay * *cij + pcj * pci;
                    }
                }
                for (&k, &wa) in self.order.iter().zip(&self.w_adj) {
                    if wa == 0.0 {
                        continue;
                    }
                    let s = c_mu * wa;
                    let yk = &self.y[k * n..(k + 1) * n];
                    for (j, col) in cs.chunks_exact_mut(n).enumerate() {
                        let syj = s * yk[j];
                        for (cij, yi) in col[..=j].iter_mut().zip(yk) {
                            *cij += syj * yi;
                        }
                    }
                }
                for j in 0..n {
                    for i in 0..j {
                        cs[i * n + j] = cs[j * n + i];
                    }
                }
                if self.generation - *last_eigen >= p.eigen_interval {
                    *last_eigen = self.generation;
                    let eig = SymmetricEigen::new(c.clone());
                    *b = eig.eigenvectors;
                    for (di, &ev) in d.iter_mut().zip(eig.eigenvalues.iter()) {
                        // A non-positive eigenvalue is caught by the condition check.
                        *di = ev.max(0.0).sqrt();
                    }
                }
            }
        }

        // sigma <- sigma exp(min(1, (c_s / d_s) (||p_sigma|| / E||N(0,I)|| - 1))).
        if !self.tpa {
            let exponent = (c_sigma / p.d_sigma) * (ps_norm / p.chi_n - 1.0);
            self.sigma *= exponent.min(1.0).exp();
        }
    }

    /// `(sigma, C, p_c)` and `(sigma sqrt(s), C / s, p_c / sqrt(s))` describe the same search
    /// distribution, and every update is homogeneous in that scale, so the run does not depend
    /// on it. Sep-CMA can drift along this degeneracy (sigma up, C down) until it overflows;
    /// rescale C to a unit largest variance when it leaves `[1e-20, 1e20]`.
    fn rescale_if_degenerate(&mut self) {
        let c_max = match &self.cov {
            Cov::Separable { c, .. } => c.iter().fold(0.0_f64, |m, &v| m.max(v)),
            Cov::Full { c, .. } => (0..self.n).fold(0.0_f64, |m, i| m.max(c[(i, i)])),
        };
        if !(c_max > 0.0 && c_max.is_finite()) || (1e-20..=1e20).contains(&c_max) {
            return;
        }
        let root = c_max.sqrt();
        match &mut self.cov {
            Cov::Separable { c, d } => {
                c.iter_mut().for_each(|v| *v /= c_max);
                d.iter_mut().for_each(|v| *v /= root);
            }
            Cov::Full { c, d, .. } => {
                *c /= c_max;
                d.iter_mut().for_each(|v| *v /= root);
            }
        }
        self.p_c.iter_mut().for_each(|v| *v /= root);
        self.y_w.iter_mut().for_each(|v| *v /= root);
        self.sigma *= root;
    }

    fn update_mean_pheno(&mut self) {
        match &self.bounds {
            None => self.mean.copy_from_slice(&self.m_geno),
            Some(b) => {
                for (i, (mp, m)) in self.mean.iter_mut().zip(&self.m_geno).enumerate() {
                    *mp = b.to_pheno(i, *m);
                }
            }
        }
    }

    fn check_stop(&self, fitness: &[f64]) -> Option<StopReason> {
        if self.target.is_some_and(|t| self.best_f <= t) {
            return Some(StopReason::Target);
        }
        if self.evals >= self.max_evals {
            return Some(StopReason::MaxEvals);
        }
        let d = match &self.cov {
            Cov::Full { d, .. } | Cov::Separable { d, .. } => d,
        };
        let (dmin, dmax) = d.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        if dmin.is_nan()
            || dmin <= 0.0
            || !self.sigma.is_finite()
            || (dmax / dmin).powi(2) > MAX_CONDITION
        {
            return Some(StopReason::ConditionCov);
        }
        if self.tol_fun > 0.0 && self.generation as usize >= self.hist.len() {
            let range = |it: &mut dyn Iterator<Item = f64>| {
                it.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                })
            };
            let (hlo, hhi) = range(&mut self.hist.iter().copied());
            let (flo, fhi) = range(&mut fitness.iter().copied());
            if hhi - hlo < self.tol_fun && fhi - flo < self.tol_fun {
                return Some(StopReason::TolFun);
            }
        }
        if self.tol_x > 0.0 {
            let diag_max = match &self.cov {
                Cov::Separable { c, .. } => c.iter().fold(0.0_f64, |acc, &v| acc.max(v)),
                Cov::Full { c, .. } => (0..self.n).fold(0.0_f64, |acc, i| acc.max(c[(i, i)])),
            };
            let pc_max = self.p_c.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()));
            if self.sigma * diag_max.sqrt().max(pc_max) < self.tol_x {
                return Some(StopReason::TolX);
            }
        }
        None
    }

    /// Why the run should stop, or `None` while it may go on. Set by [`Cmaes::tell`]; asking and
    /// telling past a stop is allowed.
    #[must_use]
    pub fn stop(&self) -> Option<StopReason> {
        self.stop
    }

    /// The best candidate told so far and its fitness; `(x0, +inf)` before the first
    /// [`Cmaes::tell`].
    #[must_use]
    pub fn best(&self) -> (&[f64], f64) {
        (&self.best_x, self.best_f)
    }

    /// The distribution mean mapped into the bounds (pycma's `xfavorite`), in the units of `x`.
    #[must_use]
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Current overall step size `sigma`.
    #[must_use]
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Objective evaluations told so far.
    #[must_use]
    pub fn evals(&self) -> u64 {
        self.evals
    }

    /// Generations told so far.
    #[must_use]
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Population size `lambda`.
    #[must_use]
    pub fn popsize(&self) -> usize {
        self.params.lambda
    }

    /// Number of parents `mu = floor(lambda / 2)`.
    #[must_use]
    pub fn mu(&self) -> usize {
        self.params.mu
    }

    /// Dimension `n` of the search space.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The covariance model in use: [`Covariance::Full`] or [`Covariance::Separable`].
    #[must_use]
    pub fn covariance_mode(&self) -> Covariance {
        self.mode
    }

    /// Recombination weights by rank (`lambda` values; the positive ones sum to 1).
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.params.weights
    }

    /// Learning rates `(c_1, c_mu)` in use (after the separable scaling).
    #[must_use]
    pub fn learning_rates(&self) -> (f64, f64) {
        (self.params.c_1, self.params.c_mu)
    }

    /// The covariance matrix `C` of the genotype (`n x n`; diagonal in separable mode). The
    /// search distribution is `N(m, sigma^2 C)`.
    #[must_use]
    pub fn covariance_matrix(&self) -> DMatrix<f64> {
        match &self.cov {
            Cov::Full { c, .. } => c.clone(),
            Cov::Separable { c, .. } => {
                DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(c))
            }
        }
    }

    /// Set the step size `sigma` (e.g. for a restart). Non-finite or non-positive values are
    /// rejected.
    ///
    /// # Errors
    /// [`CmaesError::InvalidSigma`].
    pub fn set_sigma(&mut self, sigma: f64) -> Result<&mut Self, CmaesError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(CmaesError::InvalidSigma(sigma));
        }
        self.sigma = sigma;
        Ok(self)
    }

    /// Bounds of coordinate `i` as `(lower, upper)`; infinite where unbounded.
    #[must_use]
    pub fn bounds(&self, i: usize) -> (f64, f64) {
        self.bounds
            .as_ref()
            .map_or((f64::NEG_INFINITY, f64::INFINITY), |b| b.bounds(i))
    }
}

/// The outcome of [`minimize`].
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Best candidate found.
    pub x: Vec<f64>,
    /// Its objective value.
    pub f: f64,
    /// Final distribution mean, mapped into the bounds.
    pub mean: Vec<f64>,
    /// Objective evaluations used.
    pub evals: u64,
    /// Generations run.
    pub generations: u64,
    /// Why the run stopped.
    pub stop: StopReason,
}

/// Minimises `f` from `x0` until a stopping criterion of `cfg` holds.
///
/// A NaN from `f` is an error ([`CmaesError::NanFitness`]); return `f64::INFINITY` for a
/// point that should never be selected.
///
/// # Errors
/// See [`Cmaes::new`] and [`Cmaes::tell`].
pub fn minimize(
    mut f: impl FnMut(&[f64]) -> f64,
    x0: &[f64],
    cfg: &CmaesConfig,
) -> Result<Solution, CmaesError> {
    let mut es = Cmaes::new(x0, cfg)?;
    let mut fitness = vec![0.0; es.popsize()];
    let stop = loop {
        let population = es.ask();
        for (fi, x) in fitness.iter_mut().zip(population) {
            *fi = f(x);
        }
        es.tell(&fitness)?;
        if let Some(stop) = es.stop() {
            break stop;
        }
    };
    let (x, fx) = es.best();
    Ok(Solution {
        x: x.to_vec(),
        f: fx,
        mean: es.mean().to_vec(),
        evals: es.evals(),
        generations: es.generation(),
        stop,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Bound, StepSize};

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    #[test]
    fn default_parameters_follow_the_tutorial() {
        let es = Cmaes::new(&[0.0; 10], &CmaesConfig::default()).unwrap();
        assert_eq!(es.popsize(), 10); // 4 + floor(3 ln 10) = 4 + 6
        assert_eq!(es.mu(), 5);
        let w = es.weights();
        let pos: f64 = w[..5].iter().sum();
        assert!((pos - 1.0).abs() < 1e-12);
        assert!(w[..5].windows(2).all(|p| p[0] > p[1]));
        assert!(w[5..].iter().all(|&v| v <= 0.0));
        // Active CMA, default population: the negative weights sum to -(1 + c_1 / c_mu).
        let (c1, cmu) = es.learning_rates();
        let neg: f64 = w[5..].iter().sum();
        assert!((neg + 1.0 + c1 / cmu).abs() < 1e-12, "neg = {neg}");
        assert_eq!(es.covariance_mode(), Covariance::Full);
    }

    #[test]
    fn separable_learning_rates_are_scaled() {
        let full = Cmaes::new(
            &[0.0; 50],
            &CmaesConfig {
                covariance: Covariance::Full,
                ..Default::default()
            },
        )
        .unwrap();
        let sep = Cmaes::new(
            &[0.0; 50],
            &CmaesConfig {
                covariance: Covariance::Separable,
                ..Default::default()
            },
        )
        .unwrap();
        let (f1, fmu) = full.learning_rates();
        let (s1, smu) = sep.learning_rates();
        assert!((s1 / f1 - 52.0 / 3.0).abs() < 1e-9);
        assert!((smu / fmu - 52.0 / 3.0).abs() < 1e-9);
        let auto = Cmaes::new(&[0.0; 101], &CmaesConfig::default()).unwrap();
        assert_eq!(auto.covariance_mode(), Covariance::Separable);
    }

    #[test]
    fn inactive_weights_are_zero() {
        let cfg = CmaesConfig {
            active: false,
            ..Default::default()
        };
        let es = Cmaes::new(&[0.0; 6], &cfg).unwrap();
        assert!(es.weights()[es.mu()..].iter().all(|&w| w == 0.0));
    }

    #[test]
    fn config_errors() {
        let ok = CmaesConfig::default();
        assert_eq!(Cmaes::new(&[], &ok).unwrap_err(), CmaesError::EmptyX0);
        assert!(matches!(
            Cmaes::new(&[0.0, f64::NAN], &ok),
            Err(CmaesError::NonFiniteX0 { index: 1, .. })
        ));
        for sigma in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let cfg = CmaesConfig {
                sigma,
                ..Default::default()
            };
            assert!(matches!(
                Cmaes::new(&[0.0], &cfg),
                Err(CmaesError::InvalidSigma(_))
            ));
        }
        let cfg = CmaesConfig {
            popsize: Some(1),
            ..Default::default()
        };
        assert_eq!(
            Cmaes::new(&[0.0], &cfg).unwrap_err(),
            CmaesError::InvalidPopsize(1)
        );
        let cfg = CmaesConfig {
            max_evals: Some(0),
            ..Default::default()
        };
        assert_eq!(
            Cmaes::new(&[0.0], &cfg).unwrap_err(),
            CmaesError::InvalidMaxEvals
        );
        let cfg = CmaesConfig {
            tol_x: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            Cmaes::new(&[0.0], &cfg),
            Err(CmaesError::InvalidTolerance { name: "tol-x", .. })
        ));
        let cfg = CmaesConfig {
            tol_fun: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            Cmaes::new(&[0.0], &cfg),
            Err(CmaesError::InvalidTolerance { .. })
        ));
        let boxed = CmaesConfig {
            lower: Some(Bound::Scalar(-1.0)),
            upper: Some(Bound::PerCoordinate(vec![1.0, 0.5])),
            ..Default::default()
        };
        assert!(matches!(
            Cmaes::new(&[0.0, 0.7], &boxed),
            Err(CmaesError::X0OutOfBounds { index: 1, .. })
        ));
        assert!(matches!(
            Cmaes::new(&[0.0], &boxed),
            Err(CmaesError::BoundLength {
                expected: 1,
                got: 2,
                ..
            })
        ));
        let inverted = CmaesConfig {
            lower: Some(Bound::Scalar(1.0)),
            upper: Some(Bound::Scalar(0.0)),
            ..Default::default()
        };
        assert!(matches!(
            Cmaes::new(&[0.5], &inverted),
            Err(CmaesError::InvertedBounds { .. })
        ));
    }

    #[test]
    fn ask_tell_misuse() {
        let mut es = Cmaes::new(&[1.0; 3], &CmaesConfig::default()).unwrap();
        let lambda = es.popsize();
        assert_eq!(es.tell(&vec![0.0; lambda]), Err(CmaesError::TellWithoutAsk));
        let first: Vec<f64> = es.ask().as_flat().to_vec();
        // A second ask before tell returns the same candidates.
        assert_eq!(es.ask().as_flat(), first.as_slice());
        assert_eq!(
            es.tell(&vec![0.0; lambda - 1]),
            Err(CmaesError::FitnessLength {
                expected: lambda,
                got: lambda - 1
            })
        );
        let mut f = vec![1.0; lambda];
        f[2] = f64::NAN;
        assert_eq!(es.tell(&f), Err(CmaesError::NanFitness { index: 2 }));
        // Errors leave the state untouched: the same generation can still be told.
        assert_eq!(es.generation(), 0);
        f[2] = f64::INFINITY;
        es.tell(&f).unwrap();
        assert_eq!((es.generation(), es.evals()), (1, lambda as u64));
        assert_eq!(es.best().1, 1.0);
    }

    #[test]
    fn population_view() {
        let mut es = Cmaes::new(
            &[0.0; 4],
            &CmaesConfig {
                popsize: Some(6),
                ..Default::default()
            },
        )
        .unwrap();
        let pop = es.ask();
        assert_eq!((pop.len(), pop.dim(), pop.is_empty()), (6, 4, false));
        assert_eq!(pop.iter().count(), 6);
        assert_eq!(pop.get(5), Some(&pop.as_flat()[20..24]));
        assert_eq!(&pop[1], &pop.as_flat()[4..8]);
        assert!(pop.get(6).is_none());
    }

    #[test]
    fn best_before_and_after_tell() {
        let mut es = Cmaes::new(&[0.5, 0.5], &CmaesConfig::default()).unwrap();
        assert_eq!(es.best(), (&[0.5, 0.5][..], f64::INFINITY));
        let pop = es.ask();
        let f: Vec<f64> = pop.iter().map(sphere).collect();
        let arg = (0..f.len()).min_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap();
        let best_x = pop[arg].to_vec();
        es.tell(&f).unwrap();
        assert_eq!(es.best(), (best_x.as_slice(), f[arg]));
    }

    #[test]
    fn stops_on_target_and_budget() {
        let cfg = CmaesConfig {
            target: Some(1e-3),
            seed: 1,
            ..Default::default()
        };
        let sol = minimize(sphere, &[1.0; 3], &cfg).unwrap();
        assert_eq!(sol.stop, StopReason::Target);
        assert!(sol.f <= 1e-3);
        let cfg = CmaesConfig {
            max_evals: Some(100),
            ..Default::default()
        };
        let sol = minimize(sphere, &[1.0; 3], &cfg).unwrap();
        assert_eq!(sol.stop, StopReason::MaxEvals);
        assert_eq!(sol.evals, 105); // 15 generations of 7
    }

    #[test]
    fn stops_on_tol_fun_for_a_flat_objective() {
        let sol = minimize(|_| 1.0, &[0.0; 2], &CmaesConfig::default()).unwrap();
        assert_eq!(sol.stop, StopReason::TolFun);
    }

    #[test]
    fn stops_on_tol_x() {
        let cfg = CmaesConfig {
            tol_fun: 0.0,
            tol_x: 1e-6,
            ..Default::default()
        };
        let sol = minimize(sphere, &[1.0; 2], &cfg).unwrap();
        assert_eq!(sol.stop, StopReason::TolX);
        assert!(sol.f < 1e-9);
    }

    #[test]
    fn nan_objective_is_an_error() {
        let err = minimize(|_| f64::NAN, &[0.0; 2], &CmaesConfig::default()).unwrap_err();
        assert_eq!(err, CmaesError::NanFitness { index: 0 });
    }

    #[test]
    fn tpa_converges_on_sphere() {
        for covariance in [Covariance::Full, Covariance::Separable] {
            let cfg = CmaesConfig {
                step_size: StepSize::Tpa,
                covariance,
                target: Some(1e-10),
                seed: 5,
                ..Default::default()
            };
            let sol = minimize(sphere, &[1.0; 8], &cfg).unwrap();
            assert_eq!(sol.stop, StopReason::Target, "{covariance:?}");
            assert!(sol.evals < 3000, "{covariance:?}: {}", sol.evals);
        }
    }

    #[test]
    fn degenerate_scale_is_folded_into_sigma() {
        // Separable CMA on Rosenbrock lets sigma grow while C shrinks; the rescaling keeps both
        // finite and sigma * sqrt(C) meaningful.
        let rosen = |x: &[f64]| {
            x.windows(2)
                .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
                .sum::<f64>()
        };
        let cfg = CmaesConfig {
            covariance: Covariance::Separable,
            max_evals: Some(130_000),
            tol_fun: 0.0,
            tol_x: 0.0,
            sigma: 0.5,
            ..Default::default()
        };
        let mut es = Cmaes::new(&[0.3; 10], &cfg).unwrap();
        let mut f = vec![0.0; es.popsize()];
        while es.stop().is_none() {
            let pop = es.ask();
            for (fi, x) in f.iter_mut().zip(pop) {
                *fi = rosen(x);
            }
            es.tell(&f).unwrap();
            let c = es.covariance_matrix();
            let c_max = (0..10).fold(0.0_f64, |m, i| m.max(c[(i, i)]));
            assert!((1e-20..=1e20).contains(&c_max), "C_max = {c_max}");
            assert!(es.sigma().is_finite());
        }
    }
}
