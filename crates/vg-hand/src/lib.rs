//! The physics hand of vgrasp: its description ([`HandSpec`], read from TOML, with the
//! [`Morphology`] variants of the paper's Fig. 13), the kinematic reference hand
//! ([`kinematics`], the paper's red hand) and the simulated hand in rapier3d ([`sim`], the white
//! hand the policy drives), a palm and five fingers of three phalanges with the 20 degrees of
//! freedom and Table-1 limits of the paper's §4.3.
//!
//! Joint angles are **radians** in this API (degrees in config files), in
//! [`vg_filter::JOINT_NAMES`] order: per finger (thumb, index, middle, ring, pinky) `prox_x`
//! (knuckle flexion), `prox_z` (knuckle abduction), `mid_x`, `dist_x`. Poses are in the palm
//! frame (see [`spec`]) unless a name says world. Geometry uses nalgebra `f64` types; rapier
//! itself runs in `f32` with glam types, converted at the boundary ([`sim::pose`],
//! [`sim::isometry`]).
//!
//! ```
//! use vg_hand::{HandBuilder, Morphology};
//! let spec = "long".parse::<Morphology>()?.spec();
//! let mut sim = HandBuilder::new(spec).build()?;
//! // hold a half-closed fist with the stiff position motors
//! let mut target = [0.0; 20];
//! for f in 1..5 {
//!     target[4 * f] = 0.8; // knuckle flexion, radians
//!     target[4 * f + 2] = 0.6;
//! }
//! sim.set_joint_position_targets(&target);
//! for _ in 0..(1.0 / sim.dt()).round() as usize {
//!     sim.step(); // one second
//! }
//! let angles = sim.joint_angles();
//! assert!((angles[4] - 0.8).abs() < 0.01);
//! // the simulated hand matches the kinematic reference hand
//! let reference = sim.hand().kinematics().forward(&angles);
//! let tip = sim.fingertips()[1];
//! assert!((tip - reference.fingertips[1]).norm() < 1e-3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod anchor;
pub mod error;
pub mod fit;
pub mod kinematics;
pub mod morphology;
pub mod sim;
pub mod spec;

pub use error::HandError;
pub use kinematics::{HandPose, Kinematics, LinkVelocity};
pub use morphology::Morphology;
/// The rapier version the hand is built with, for callers that add objects to its world.
pub use rapier3d;
pub use sim::{Hand, HandBuilder, HandSim, SimConfig, groups};
pub use spec::{FingerLimits, FingerSpec, HandSpec, MotorSpec, PalmSpec, Phalanx};
pub use vg_filter::{FINGER_NAMES, FINGERS, Finger, JOINT_NAMES, NUM_JOINTS};

/// Number of links (phalanges) of the hand: 5 fingers × 3.
pub const NUM_LINKS: usize = 15;

/// The 15 link names in link order: per finger (thumb first) proximal, middle, distal.
pub const LINK_NAMES: [&str; NUM_LINKS] = [
    "thumb_proximal",
    "thumb_middle",
    "thumb_distal",
    "index_proximal",
    "index_middle",
    "index_distal",
    "middle_proximal",
    "middle_middle",
    "middle_distal",
    "ring_proximal",
    "ring_middle",
    "ring_distal",
    "pinky_proximal",
    "pinky_middle",
    "pinky_distal",
];

/// The five fingertip names, thumb first.
pub const FINGERTIP_NAMES: [&str; 5] = [
    "thumb_tip",
    "index_tip",
    "middle_tip",
    "ring_tip",
    "pinky_tip",
];

/// Index of a link in [`LINK_NAMES`] order: `3 * finger + phalanx`.
pub fn link_index(finger: Finger, phalanx: Phalanx) -> usize {
    3 * finger.index() + phalanx.index()
}

/// Index of a joint in [`JOINT_NAMES`] order: `4 * finger + k` with `k` = 0 `prox_x`,
/// 1 `prox_z`, 2 `mid_x`, 3 `dist_x`.
pub fn joint_index(finger: Finger, k: usize) -> usize {
    debug_assert!(k < 4);
    4 * finger.index() + k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_names_follow_the_finger_pattern() {
        for (f, name) in FINGER_NAMES.iter().enumerate() {
            for (p, part) in ["proximal", "middle", "distal"].iter().enumerate() {
                assert_eq!(
                    LINK_NAMES[link_index(FINGERS[f], Phalanx::ALL[p])],
                    format!("{name}_{part}")
                );
            }
            assert_eq!(FINGERTIP_NAMES[f], format!("{name}_tip"));
            assert_eq!(
                JOINT_NAMES[joint_index(FINGERS[f], 2)],
                format!("{name}_mid_x")
            );
        }
    }
}
