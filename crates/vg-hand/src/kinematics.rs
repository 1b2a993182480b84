//! The kinematic hand (the paper's "red" reference hand): link poses and fingertips from the 20
//! joint angles, with no physics.
//!
//! For finger `f` with base frame `B_f` (see [`crate::spec`]) and angles
//! `(prox_x, prox_z, mid_x, dist_x)` in radians, the phalanx frames in the palm frame are
//!
//! ```text
//! P_prox = B_f · R_x(prox_x) · R_z(prox_z)
//! P_mid  = P_prox · T(0, L_prox, 0) · R_x(mid_x)
//! P_dist = P_mid  · T(0, L_mid, 0)  · R_x(dist_x)
//! tip    = P_dist · (0, L_dist, 0)
//! ```
//!
//! Each phalanx frame has its origin at the joint it turns about and lies along its local `+Y`;
//! positive flexion turns it toward `+Z`, the palmar side. The simulated hand
//! ([`crate::sim`]) uses the same frames for its bodies.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vg_filter::{FINGERS, NUM_JOINTS};

use crate::{HandError, HandSpec, NUM_LINKS};

/// Poses of the 15 phalanges and the 5 fingertips, in the palm frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    /// Phalanx frames in [`crate::LINK_NAMES`] order (origin at the phalanx's joint, `+Y`
    /// along it), m.
    pub links: [Isometry3<f64>; NUM_LINKS],
    /// Fingertips (the far end of each distal phalanx), thumb first, m.
    pub fingertips: [Point3<f64>; 5],
}

impl HandPose {
    /// The centroid of the five fingertips (Eq. 17), m.
    pub fn fingertip_centroid(&self) -> Point3<f64> {
        centroid(&self.fingertips)
    }
}

/// The centroid of five points, such as the fingertips (Eq. 17).
pub fn centroid(points: &[Point3<f64>; 5]) -> Point3<f64> {
    Point3::from(points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / 5.0)
}

/// The velocity of a link frame, in the palm frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkVelocity {
    /// Velocity of the link frame's origin (the phalanx's joint), m/s.
    pub linear: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular: Vector3<f64>,
}

/// Forward kinematics of one hand spec.
///
/// ```
/// use vg_hand::{kinematics::Kinematics, HandSpec};
/// let kin = Kinematics::new(&HandSpec::default())?;
/// let mut angles = [0.0; 20];
/// angles[4] = std::f64::consts::FRAC_PI_2; // index knuckle flexed 90 degrees
/// let pose = kin.forward(&angles);
/// // the index fingertip now lies on the palmar (+Z) side of its knuckle
/// assert!(pose.fingertips[1].z > 0.05);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    bases: [Isometry3<f64>; 5],
    lengths: [[f64; 3]; 5],
}

impl Kinematics {
    /// The kinematic model of `spec` (validated first).
    pub fn new(spec: &HandSpec) -> Result<Self, HandError> {
        spec.validate()?;
        Ok(Kinematics {
            bases: FINGERS.map(|f| spec.finger(f).base_frame()),
            lengths: FINGERS.map(|f| spec.finger(f).scaled_lengths()),
        })
    }

    /// The five base (knuckle) frames in the palm frame, thumb first.
    pub fn base_frames(&self) -> &[Isometry3<f64>; 5] {
        &self.bases
    }

    /// The scaled phalanx lengths, m, per finger (thumb first): proximal, middle, distal.
    pub fn lengths(&self) -> &[[f64; 3]; 5] {
        &self.lengths
    }

    /// Link frames and fingertips for the joint `angles` (radians, [`vg_filter::JOINT_NAMES`]
    /// order).
    pub fn forward(&self, angles: &[f64; NUM_JOINTS]) -> HandPose {
        let mut links = [Isometry3::identity(); NUM_LINKS];
        let mut fingertips = [Point3::origin(); 5];
        for f in 0..5 {
            let q: [f64; 4] = std::array::from_fn(|k| angles[4 * f + k]);
            let chain = finger_chain(&self.bases[f], &self.lengths[f], &q);
            links[3 * f..3 * f + 3].copy_from_slice(&chain.phalanges);
            fingertips[f] = chain.tip;
        }
        HandPose { links, fingertips }
    }

    /// Link velocities, in the palm frame, of the motion from `before` to `after` (radians) in
    /// `dt` seconds: finite differences of the link frames (the linear part is the frame
    /// origin's velocity, the angular part `log(R_after · R_beforeᵀ) / dt`).
    pub fn link_velocities(
        &self,
        before: &[f64; NUM_JOINTS],
        after: &[f64; NUM_JOINTS],
        dt: f64,
    ) -> [LinkVelocity; NUM_LINKS] {
        let (a, b) = (self.forward(before), self.forward(after));
        std::array::from_fn(|i| frame_velocity(&a.links[i], &b.links[i], dt))
    }
}

/// The velocity that carries frame `a` to frame `b` in `dt` seconds (both in one frame).
pub(crate) fn frame_velocity(a: &Isometry3<f64>, b: &Isometry3<f64>, dt: f64) -> LinkVelocity {
    LinkVelocity {
        linear: (b.translation.vector - a.translation.vector) / dt,
        angular: (b.rotation * a.rotation.inverse()).scaled_axis() / dt,
    }
}

/// The frames of one finger chain, in the frame of `base`'s parent (the palm).
pub(crate) struct FingerChain {
    /// The tiny body between the two knuckle revolutes: `B · R_x(prox_x)`.
    pub knuckle: Isometry3<f64>,
    /// Proximal, middle, distal phalanx frames.
    pub phalanges: [Isometry3<f64>; 3],
    /// The fingertip.
    pub tip: Point3<f64>,
}

pub(crate) fn finger_chain(base: &Isometry3<f64>, lengths: &[f64; 3], q: &[f64; 4]) -> FingerChain {
    let rx = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a);
    let rz = |a: f64| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a);
    let along = |l: f64| Translation3::new(0.0, l, 0.0);
    let knuckle = base * rx(q[0]);
    let prox = knuckle * rz(q[1]);
    let mid = prox * along(lengths[0]) * rx(q[2]);
    let dist = mid * along(lengths[1]) * rx(q[3]);
    let tip = dist * Point3::new(0.0, lengths[2], 0.0);
    FingerChain {
        knuckle,
        phalanges: [prox, mid, dist],
        tip,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use approx::assert_relative_eq;

    use super::*;

    fn kin() -> (HandSpec, Kinematics) {
        let spec = HandSpec::default();
        let kin = Kinematics::new(&spec).unwrap();
        (spec, kin)
    }

    #[test]
    fn zero_angles_give_straight_fingers_along_rest_directions() {
        let (spec, kin) = kin();
        let pose = kin.forward(&[0.0; NUM_JOINTS]);
        for (f, finger) in FINGERS.into_iter().enumerate() {
            let fs = spec.finger(finger);
            let dir = Vector3::from(fs.rest_direction).normalize();
            let knuckle = Point3::from(Vector3::from(fs.knuckle));
            let total: f64 = fs.lengths.iter().sum();
            assert_relative_eq!(pose.fingertips[f], knuckle + dir * total, epsilon = 1e-12);
            let mut at = knuckle;
            for p in 0..3 {
                let link = pose.links[3 * f + p];
                assert_relative_eq!(Point3::from(link.translation.vector), at, epsilon = 1e-12);
                assert_relative_eq!(link.rotation * Vector3::y(), dir, epsilon = 1e-12);
                at += dir * fs.lengths[p];
            }
        }
    }

    #[test]
    fn knuckle_flexion_moves_the_tip_palmar() {
        let (spec, kin) = kin();
        for f in 1..5 {
            let mut q = [0.0; NUM_JOINTS];
            q[4 * f] = FRAC_PI_2;
            let pose = kin.forward(&q);
            let base = kin.base_frames()[f];
            let total: f64 = spec.finger(FINGERS[f]).lengths.iter().sum();
            let local = base.inverse() * pose.fingertips[f];
            // straight finger turned 90 degrees about X: along +Z of the base frame
            assert_relative_eq!(local, Point3::new(0.0, 0.0, total), epsilon = 1e-12);
        }
        // the thumb flexes toward its own palmar normal, in front of the palm
        let mut q = [0.0; NUM_JOINTS];
        q[0] = 1.0;
        let z0 = kin.forward(&[0.0; NUM_JOINTS]).fingertips[0].z;
        assert!(kin.forward(&q).fingertips[0].z > z0);
    }

    #[test]
    fn abduction_turns_about_the_flexed_bone_z() {
        let (_, kin) = kin();
        // flex 90 degrees then abduct: the finger now points along base +Z, and abduction about
        // the bone's Z (= base -Y after flexion) leaves the tip on the base Y = 0 plane
        let mut q = [0.0; NUM_JOINTS];
        q[8] = FRAC_PI_2;
        q[9] = 0.3;
        let base = kin.base_frames()[2];
        let local = base.inverse() * kin.forward(&q).fingertips[2];
        assert!(local.y.abs() < 1e-12, "{local}");
        assert!(
            local.x < 0.0,
            "positive abduction turns Y toward -X: {local}"
        );
    }

    /// Fingertips of the default hand in a few poses, mm in the palm frame: a change to the
    /// default geometry or to the joint conventions shows up here.
    #[test]
    fn fingertip_snapshot() {
        let (spec, kin) = kin();
        let limits = spec.joint_limits_rad();
        let poses: [(&str, [f64; NUM_JOINTS]); 4] = [
            ("open", [0.0; NUM_JOINTS]),
            (
                "fist",
                std::array::from_fn(|j| if j % 4 == 1 { 0.0 } else { limits[j][1] }),
            ),
            (
                "spread",
                std::array::from_fn(|j| if j % 4 == 1 { limits[j][1] } else { 0.0 }),
            ),
            ("pinch", {
                let mut q = [0.0; NUM_JOINTS];
                q[..4].copy_from_slice(&[10f64, 15.0, 40.0, 30.0].map(f64::to_radians));
                q[4..8].copy_from_slice(&[60f64, 0.0, 60.0, 45.0].map(f64::to_radians));
                q
            }),
        ];
        let mut out = String::new();
        for (name, q) in poses {
            out.push_str(name);
            out.push('\n');
            for (f, tip) in kin.forward(&q).fingertips.iter().enumerate() {
                let mm = tip.coords * 1e3;
                out.push_str(&format!(
                    "  {:<7} {:>7.1} {:>7.1} {:>7.1}\n",
                    vg_filter::FINGER_NAMES[f],
                    mm.x,
                    mm.y,
                    mm.z
                ));
            }
        }
        insta::assert_snapshot!(out);
    }

    #[test]
    fn velocities_match_a_single_joint_rate() {
        let (spec, kin) = kin();
        let a = [0.0; NUM_JOINTS];
        let mut b = a;
        let dt = 1e-4;
        b[6] = 2.0 * dt; // index middle joint at 2 rad/s
        let v = kin.link_velocities(&a, &b, dt);
        // index middle phalanx turns about its X at 2 rad/s; its origin does not move
        let x = kin.base_frames()[1].rotation * Vector3::x();
        assert_relative_eq!(v[4].angular, x * 2.0, epsilon = 1e-6);
        assert_relative_eq!(v[4].linear, Vector3::zeros(), epsilon = 1e-9);
        // the distal origin sits mid-length away: speed 2 * L_mid, toward +Z
        let l_mid = spec.index.lengths[1];
        assert_relative_eq!(v[5].linear.norm(), 2.0 * l_mid, epsilon = 1e-6);
        assert!(v[5].linear.z > 0.0);
        assert_relative_eq!(v[3].angular.norm(), 0.0, epsilon = 1e-12);
    }
}
