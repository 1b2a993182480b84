//! The crate's error type.

/// Which side of a box bound an error refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundSide {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

impl std::fmt::Display for BoundSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Lower => "lower",
            Self::Upper => "upper",
        })
    }
}

/// Everything that can go wrong in this crate: bad configuration, bad input and ask/tell misuse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CmaesError {
    /// The initial point has no coordinates.
    #[error("x0 is empty: the search space needs at least one dimension")]
    EmptyX0,
    /// A coordinate of the initial point is NaN or infinite.
    #[error("x0[{index}] is not finite: {value}")]
    NonFiniteX0 {
        /// Coordinate index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The initial step size is not a finite positive number.
    #[error("sigma must be finite and > 0, got {0}")]
    InvalidSigma(f64),
    /// The population size is below 2.
    #[error("popsize must be at least 2, got {0}")]
    InvalidPopsize(usize),
    /// The evaluation budget is zero.
    #[error("max-evals must be at least 1")]
    InvalidMaxEvals,
    /// A stopping tolerance is negative or NaN.
    #[error("{name} must be >= 0, got {value}")]
    InvalidTolerance {
        /// Which tolerance (`tol-fun` or `tol-x`).
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A per-coordinate bound has the wrong number of entries.
    #[error("{side} bound has {got} entries, expected {expected} (one per coordinate)")]
    BoundLength {
        /// Which bound.
        side: BoundSide,
        /// The dimension of x0.
        expected: usize,
        /// The number of entries given.
        got: usize,
    },
    /// A bound is NaN, or a lower bound is `+inf`, or an upper bound is `-inf`.
    #[error("{side} bound of coordinate {index} is invalid: {value}")]
    InvalidBound {
        /// Which bound.
        side: BoundSide,
        /// Coordinate index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A lower bound exceeds its upper bound.
    #[error("coordinate {index}: lower bound {lower} > upper bound {upper}")]
    InvertedBounds {
        /// Coordinate index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// The initial point lies outside the box.
    #[error("x0[{index}] = {value} lies outside the bounds [{lower}, {upper}]")]
    X0OutOfBounds {
        /// Coordinate index.
        index: usize,
        /// The coordinate of x0.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// `tell` got a fitness slice whose length is not the population size.
    #[error("tell got {got} fitness values, expected {expected} (the population size)")]
    FitnessLength {
        /// The population size.
        expected: usize,
        /// The number of values given.
        got: usize,
    },
    /// A fitness value is NaN.
    #[error("fitness[{index}] is NaN")]
    NanFitness {
        /// Index of the candidate in the population.
        index: usize,
    },
    /// `tell` was called without a preceding `ask`.
    #[error("tell called without a preceding ask")]
    TellWithoutAsk,
    /// The number of joints (values per frame) is zero.
    #[error("the number of values per frame must be at least 1")]
    ZeroFrameWidth,
    /// A flat frame buffer's length is not a multiple of the frame width.
    #[error("{what} has {len} values, which is not a multiple of the frame width {d}")]
    FrameShape {
        /// Which buffer (`frames` or `offsets`).
        what: &'static str,
        /// Its length.
        len: usize,
        /// The frame width.
        d: usize,
    },
    /// The offsets do not have the same shape as the frames.
    #[error("offsets have {got} values, frames have {expected}")]
    OffsetsLength {
        /// Length of the frames buffer.
        expected: usize,
        /// Length of the offsets buffer.
        got: usize,
    },
    /// A frame value is NaN or infinite.
    #[error("frame value {index} is not finite: {value}")]
    NonFiniteFrame {
        /// Index into the flat frame buffer.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A window count or window length of zero.
    #[error("window {0} must be at least 1")]
    InvalidWindows(&'static str),
    /// A trajectory parameter is out of range.
    #[error("{name} must be {expected}, got {value}")]
    InvalidParameter {
        /// The parameter (`chi`, `w`, ...).
        name: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The offending value.
        value: f64,
    },
}
