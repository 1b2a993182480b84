//! The target object library: sphere, cube and cylinder, scaled by the size factor λ.
//!
//! | kind | size at λ = 1 (`base-size` = 0.08 m) | at λ |
//! |---|---|---|
//! | `sphere` | diameter 8 cm | diameter `0.08 λ` m (λ = 0.3: 2.4 cm, λ = 1.2: 9.6 cm) |
//! | `cube` | edge 8 cm | edge `0.08 λ` m |
//! | `cylinder` | diameter 8 cm, length 12 cm, axis across the palm (palm `X`) | both × λ |
//!
//! Mass 0.1 kg whatever the size (a light object the hand can hold), friction 1.0 (as the
//! hand's). η (Eq. 19) divides the centroid deviation by `λ · base-size`.

use serde::{Deserialize, Serialize};

use crate::EnvError;

/// A primitive object shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectKind {
    /// A ball.
    Sphere,
    /// A cube.
    Cube,
    /// A cylinder lying across the palm.
    Cylinder,
}

impl ObjectKind {
    /// All kinds.
    pub const ALL: [ObjectKind; 3] = [ObjectKind::Sphere, ObjectKind::Cube, ObjectKind::Cylinder];

    /// The kind's name.
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::Sphere => "sphere",
            ObjectKind::Cube => "cube",
            ObjectKind::Cylinder => "cylinder",
        }
    }

    /// Half of the object's extent along the palmar normal, for a size `size` (m).
    pub fn half_height(self, size: f64) -> f64 {
        0.5 * size
    }
}

impl std::str::FromStr for ObjectKind {
    type Err = EnvError;
    fn from_str(s: &str) -> Result<Self, EnvError> {
        ObjectKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                EnvError::Config(format!(
                    "object: unknown object {s:?} (expected sphere, cube or cylinder)"
                ))
            })
    }
}

/// The objects an environment samples from (`[object]` in a run config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ObjectConfig {
    /// Kinds sampled uniformly at reset. Default `["sphere"]`.
    pub kinds: Vec<ObjectKind>,
    /// Range of the size factor λ sampled uniformly at reset. Default `[0.5, 1.0]` (the paper's
    /// training range); `[0.3, 0.3]` fixes it.
    pub lambda_range: [f64; 2],
    /// Size at λ = 1, m (sphere diameter, cube edge, cylinder diameter). Default 0.08.
    pub base_size: f64,
    /// Mass, kg. Default 0.1.
    pub mass: f64,
    /// Friction coefficient. Default 1.0.
    pub friction: f64,
    /// Linear and angular damping of the object once released for the hold test, 1/s.
    /// Default 0.5.
    pub damping: f64,
    /// Each reset moves the object from its placement by a uniform offset in
    /// `[-position-noise, position-noise]` along each palm axis, m. Default 0 (`vgrasp eval`
    /// uses 0.005 so its episodes differ).
    pub position_noise: f64,
}

impl Default for ObjectConfig {
    fn default() -> Self {
        ObjectConfig {
            kinds: vec![ObjectKind::Sphere],
            lambda_range: [0.5, 1.0],
            base_size: 0.08,
            mass: 0.1,
            friction: 1.0,
            damping: 0.5,
            position_noise: 0.0,
        }
    }
}

impl ObjectConfig {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.kinds.is_empty() {
            return Err(EnvError::Config(
                "object.kinds: at least one object kind is needed".into(),
            ));
        }
        let [lo, hi] = self.lambda_range;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0) {
            return Err(EnvError::Config(format!(
                "object.lambda-range: λ must be > 0, got [{lo}, {hi}]"
            )));
        }
        if lo > hi {
            return Err(EnvError::Config(format!(
                "object.lambda-range: min {lo} is above max {hi}"
            )));
        }
        for (name, v) in [("base-size", self.base_size), ("mass", self.mass)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EnvError::Config(format!(
                    "object.{name}: must be > 0, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("friction", self.friction),
            ("damping", self.damping),
            ("position-noise", self.position_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EnvError::Config(format!(
                    "object.{name}: must be >= 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}
