//! The hand morphologies of the paper's retargeting experiment (§6.2.3, Fig. 13).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::{HandError, HandSpec};

/// A hand morphology: the default hand with every finger's length scaled.
///
/// | name | thumb | index | middle | ring | pinky |
/// |---|---|---|---|---|---|
/// | `normal` | 1 | 1 | 1 | 1 | 1 |
/// | `long` | 1.3 | 1.3 | 1.3 | 1.3 | 1.3 |
/// | `short` | 0.7 | 0.7 | 0.7 | 0.7 | 0.7 |
/// | `irregular` | 1.3 | 0.7 | 1.3 | 0.7 | 1.3 |
///
/// The paper only says the irregular hand mixes the factors 0.7 and 1.3; here they alternate
/// from the thumb, which starts long so that the thumb still reaches the (short) index finger.
/// Only phalanx lengths scale: the palm, knuckle positions and radii stay.
///
/// ```
/// use vg_hand::Morphology;
/// let m: Morphology = "irregular".parse()?;
/// assert_eq!(m.length_scales(), [1.3, 0.7, 1.3, 0.7, 1.3]);
/// assert!("huge".parse::<Morphology>().unwrap_err().to_string().contains("normal, long"));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Morphology {
    /// The default hand (every scale 1).
    #[default]
    Normal,
    /// All fingers 1.3 times as long.
    Long,
    /// All fingers 0.7 times as long.
    Short,
    /// Fingers alternating 1.3 and 0.7, thumb long.
    Irregular,
}

impl Morphology {
    /// Every morphology, in the order of [`Morphology::NAMES`].
    pub const ALL: [Morphology; 4] = [
        Morphology::Normal,
        Morphology::Long,
        Morphology::Short,
        Morphology::Irregular,
    ];

    /// The names accepted by [`Morphology::from_str`].
    pub const NAMES: [&'static str; 4] = ["normal", "long", "short", "irregular"];

    /// The morphology's name, as in config files.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The finger length factors, thumb first.
    pub fn length_scales(self) -> [f64; 5] {
        match self {
            Morphology::Normal => [1.0; 5],
            Morphology::Long => [1.3; 5],
            Morphology::Short => [0.7; 5],
            Morphology::Irregular => [1.3, 0.7, 1.3, 0.7, 1.3],
        }
    }

    /// The default hand with this morphology's length scales.
    pub fn spec(self) -> HandSpec {
        HandSpec::default().with_length_scales(self.length_scales())
    }
}

impl FromStr for Morphology {
    type Err = HandError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::NAMES
            .iter()
            .position(|n| *n == s)
            .map(|i| Self::ALL[i])
            .ok_or_else(|| HandError::UnknownMorphology {
                name: s.to_string(),
            })
    }
}

impl fmt::Display for Morphology {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in Morphology::ALL {
            assert_eq!(m.name().parse::<Morphology>().unwrap(), m);
            assert_eq!(m.to_string(), m.name());
        }
    }

    #[test]
    fn unknown_name_lists_the_valid_ones() {
        let err = "Long".parse::<Morphology>().unwrap_err().to_string();
        assert!(err.contains("`Long`"), "{err}");
        for n in Morphology::NAMES {
            assert!(err.contains(n), "{err}");
        }
    }
}
