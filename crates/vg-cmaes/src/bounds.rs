//! Box constraints: the genotype -> phenotype maps of [`BoundHandling`].

use crate::config::{Bound, BoundHandling};
use crate::error::{BoundSide, CmaesError};

/// One coordinate's bounds, with the margins of the linear-quadratic transform.
#[derive(Clone, Copy, Debug)]
struct Coord {
    lo: f64,
    hi: f64,
    /// Quadratic margin at the lower bound (pycma's `_al`).
    al: f64,
    /// Quadratic margin at the upper bound (pycma's `_au`).
    au: f64,
    /// `[id_lo, id_hi]` is where the transform is the identity: `[lo + al, hi - au]`
    /// (infinite on an unbounded side).
    id_lo: f64,
    id_hi: f64,
}

impl Coord {
    fn new(lo: f64, hi: f64) -> Self {
        // pycma: al = min((u - l) / 2, (1 + |l|) / 20), au = min((u - l) / 2, (1 + |u|) / 20);
        // with one side infinite, (u - l) / 2 is infinite and the second term is taken.
        let half = (hi - lo) / 2.0;
        let al = if lo.is_finite() {
            half.min((1.0 + lo.abs()) / 20.0)
        } else {
            0.0
        };
        let au = if hi.is_finite() {
            half.min((1.0 + hi.abs()) / 20.0)
        } else {
            0.0
        };
        Self {
            lo,
            hi,
            al,
            au,
            id_lo: lo + al,
            id_hi: hi - au,
        }
    }

    fn is_free(&self) -> bool {
        !self.lo.is_finite() && !self.hi.is_finite()
    }

    /// pycma's `_shift_or_mirror_fold_into_invertible_i`: map `x` into `[lo - al, hi + au]`
    /// without changing `transform(x)`.
    fn fold_into_invertible(&self, mut x: f64) -> f64 {
        let (lo, hi, al, au) = (self.lo, self.hi, self.al, self.au);
        if lo.is_finite() && hi.is_finite() {
            let width = hi - lo;
            if x < lo - 2.0 * al - width / 2.0 || x > hi + 2.0 * au + width / 2.0 {
                let period = 2.0 * (width + al + au);
                let start = lo - 2.0 * al - width / 2.0;
                x -= period * ((x - start) / period).floor();
            }
        }
        if hi.is_finite() && x > hi + au {
            x -= 2.0 * (x - hi - au);
        }
        if lo.is_finite() && x < lo - al {
            x += 2.0 * (lo - al - x);
        }
        x
    }

    #[inline]
    fn transform(&self, x: f64) -> f64 {
        // Fast path: most coordinates of most candidates are in the identity region.
        if self.id_lo <= x && x <= self.id_hi && self.lo < self.hi {
            return x;
        }
        self.transform_margin(x)
    }

    #[inline(never)]
    fn transform_margin(&self, x: f64) -> f64 {
        if self.is_free() {
            return x;
        }
        if self.lo == self.hi {
            return self.lo;
        }
        let x = self.fold_into_invertible(x);
        let y = if self.lo.is_finite() && x < self.lo + self.al {
            self.lo + (x - (self.lo - self.al)).powi(2) / (4.0 * self.al)
        } else if self.hi.is_finite() && x > self.hi - self.au {
            self.hi - (x - (self.hi + self.au)).powi(2) / (4.0 * self.au)
        } else {
            x
        };
        y.clamp(self.lo, self.hi)
    }

    /// Inverse of [`Coord::transform`] on the box, into `[lo - al, hi + au]`.
    fn transform_inverse(&self, y: f64) -> f64 {
        if self.lo == self.hi {
            return self.lo;
        }
        if self.lo.is_finite() && y < self.lo + self.al {
            self.lo - self.al + 2.0 * (self.al * (y - self.lo)).max(0.0).sqrt()
        } else if self.hi.is_finite() && y > self.hi - self.au {
            self.hi + self.au - 2.0 * (self.au * (self.hi - y)).max(0.0).sqrt()
        } else {
            y
        }
    }

    #[inline]
    fn reflect(&self, x: f64) -> f64 {
        if self.lo <= x && x <= self.hi {
            return x;
        }
        self.reflect_outside(x)
    }

    #[inline(never)]
    fn reflect_outside(&self, x: f64) -> f64 {
        let (lo, hi) = (self.lo, self.hi);
        let y = match (lo.is_finite(), hi.is_finite()) {
            (false, false) => return x,
            (true, false) => lo + (x - lo).abs(),
            (false, true) => hi - (hi - x).abs(),
            (true, true) => {
                let width = hi - lo;
                if width == 0.0 {
                    return lo;
                }
                let t = (x - lo).rem_euclid(2.0 * width);
                lo + if t > width { 2.0 * width - t } else { t }
            }
        };
        y.clamp(lo, hi)
    }
}

/// Resolved per-coordinate box bounds with a genotype -> phenotype map.
#[derive(Clone, Debug)]
pub(crate) struct BoxBounds {
    coords: Vec<Coord>,
    handling: BoundHandling,
}

fn expand(bound: Option<&Bound>, n: usize, side: BoundSide) -> Result<Vec<f64>, CmaesError> {
    let default = match side {
        BoundSide::Lower => f64::NEG_INFINITY,
        BoundSide::Upper => f64::INFINITY,
    };
    let values = match bound {
        None => vec![default; n],
        Some(Bound::Scalar(v)) => vec![*v; n],
        Some(Bound::PerCoordinate(v)) if v.len() == n => v.clone(),
        Some(Bound::PerCoordinate(v)) => {
            return Err(CmaesError::BoundLength {
                side,
                expected: n,
                got: v.len(),
            });
        }
    };
    for (index, &value) in values.iter().enumerate() {
        let bad = value.is_nan()
            || (side == BoundSide::Lower && value == f64::INFINITY)
            || (side == BoundSide::Upper && value == f64::NEG_INFINITY);
        if bad {
            return Err(CmaesError::InvalidBound { side, index, value });
        }
    }
    Ok(values)
}

impl BoxBounds {
    /// Validates the bounds for dimension `n`; `None` when every coordinate is unbounded.
    pub(crate) fn new(
        lower: Option<&Bound>,
        upper: Option<&Bound>,
        n: usize,
        handling: BoundHandling,
    ) -> Result<Option<Self>, CmaesError> {
        let lo = expand(lower, n, BoundSide::Lower)?;
        let hi = expand(upper, n, BoundSide::Upper)?;
        let mut coords = Vec::with_capacity(n);
        for (index, (&l, &u)) in lo.iter().zip(&hi).enumerate() {
            if l > u {
                return Err(CmaesError::InvertedBounds {
                    index,
                    lower: l,
                    upper: u,
                });
            }
            coords.push(Coord::new(l, u));
        }
        if coords.iter().all(Coord::is_free) {
            return Ok(None);
        }
        Ok(Some(Self { coords, handling }))
    }

    /// Checks that `x` lies inside the box.
    pub(crate) fn check_inside(&self, x: &[f64]) -> Result<(), CmaesError> {
        for (index, (c, &value)) in self.coords.iter().zip(x).enumerate() {
            if !(c.lo..=c.hi).contains(&value) {
                return Err(CmaesError::X0OutOfBounds {
                    index,
                    value,
                    lower: c.lo,
                    upper: c.hi,
                });
            }
        }
        Ok(())
    }

    /// Phenotype of coordinate `i` of a genotype.
    #[inline]
    pub(crate) fn to_pheno(&self, i: usize, g: f64) -> f64 {
        let c = &self.coords[i];
        match self.handling {
            BoundHandling::Transform => c.transform(g),
            BoundHandling::Reflect => c.reflect(g),
        }
    }

    /// A genotype whose phenotype is `y`, for `y` inside the box.
    pub(crate) fn to_geno(&self, i: usize, y: f64) -> f64 {
        match self.handling {
            BoundHandling::Transform => self.coords[i].transform_inverse(y),
            BoundHandling::Reflect => y,
        }
    }

    /// `(lower, upper)` of coordinate `i`.
    pub(crate) fn bounds(&self, i: usize) -> (f64, f64) {
        (self.coords[i].lo, self.coords[i].hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(lo: f64, hi: f64, handling: BoundHandling) -> BoxBounds {
        BoxBounds::new(
            Some(&Bound::Scalar(lo)),
            Some(&Bound::Scalar(hi)),
            1,
            handling,
        )
        .unwrap()
        .unwrap()
    }

    #[test]
    fn transform_matches_pycma_margins() {
        let b = boxed(-7.0, 7.0, BoundHandling::Transform);
        // a_l = a_u = min(7, 8 / 20) = 0.4: identity on [-6.6, 6.6].
        assert_eq!(b.to_pheno(0, 6.5), 6.5);
        assert_eq!(b.to_pheno(0, -6.6), -6.6);
        assert_eq!(b.to_pheno(0, 7.4), 7.0);
        assert_eq!(b.to_pheno(0, -7.4), -7.0);
        // Quadratic in the margin, mirrored beyond 7.4.
        let inside = b.to_pheno(0, 7.0);
        assert!((inside - (7.0 - 0.16 / 1.6)).abs() < 1e-12);
        assert!((b.to_pheno(0, 7.8) - inside).abs() < 1e-12);
        // Periodic with period 2 (14 + 0.8).
        assert!((b.to_pheno(0, 3.0 + 29.6) - 3.0).abs() < 1e-9);
        assert!((b.to_pheno(0, 3.0 - 5.0 * 29.6) - 3.0).abs() < 1e-9);
    }

    #[test]
    fn transform_inverse_roundtrips() {
        let b = boxed(-2.0, 5.0, BoundHandling::Transform);
        for k in 0..=700 {
            let y = -2.0 + 7.0 * k as f64 / 700.0;
            let g = b.to_geno(0, y);
            assert!((b.to_pheno(0, g) - y).abs() < 1e-9, "y = {y}, g = {g}");
        }
    }

    #[test]
    fn reflect_folds_into_the_box() {
        let b = boxed(0.0, 1.0, BoundHandling::Reflect);
        assert_eq!(b.to_pheno(0, 0.25), 0.25);
        assert!((b.to_pheno(0, 1.25) - 0.75).abs() < 1e-12);
        assert!((b.to_pheno(0, -0.25) - 0.25).abs() < 1e-12);
        assert!((b.to_pheno(0, 2.25) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn one_sided_bounds() {
        for handling in [BoundHandling::Transform, BoundHandling::Reflect] {
            let b = BoxBounds::new(Some(&Bound::Scalar(1.0)), None, 1, handling)
                .unwrap()
                .unwrap();
            for g in [-100.0, -1.0, 0.99, 1.0, 3.0, 1e6] {
                assert!(b.to_pheno(0, g) >= 1.0);
            }
            assert_eq!(b.to_pheno(0, 50.0), 50.0);
        }
    }

    #[test]
    fn validation() {
        let e = BoxBounds::new(
            Some(&Bound::Scalar(1.0)),
            Some(&Bound::Scalar(0.0)),
            2,
            BoundHandling::Transform,
        );
        assert!(matches!(
            e,
            Err(CmaesError::InvertedBounds { index: 0, .. })
        ));
        let e = BoxBounds::new(
            Some(&Bound::PerCoordinate(vec![0.0])),
            None,
            2,
            BoundHandling::Transform,
        );
        assert!(matches!(
            e,
            Err(CmaesError::BoundLength {
                expected: 2,
                got: 1,
                ..
            })
        ));
        let e = BoxBounds::new(
            Some(&Bound::Scalar(f64::NAN)),
            None,
            2,
            BoundHandling::Transform,
        );
        assert!(matches!(e, Err(CmaesError::InvalidBound { .. })));
        let none = BoxBounds::new(
            None,
            Some(&Bound::Scalar(f64::INFINITY)),
            2,
            BoundHandling::Transform,
        );
        assert!(none.unwrap().is_none());
    }
}
