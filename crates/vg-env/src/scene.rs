//! A snapshot of what an environment looks like now, in the world frame: everything a renderer,
//! a recorder or an exporter needs, with no access to the physics world.

use nalgebra::{Isometry3, Point3};
use serde::Serialize;
use vg_hand::NUM_LINKS;

use crate::ObjectKind;

/// One capsule-shaped phalanx: its frame has the origin at the phalanx's joint and `+Y` along
/// the bone; the capsule runs from the origin to `length` along `+Y`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkShape {
    /// Joint to joint (the distal one: joint to fingertip), m.
    pub length: f64,
    /// Capsule radius, m.
    pub radius: f64,
}

/// The hand's shapes, fixed for an episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HandShape {
    /// Half extents of the palm box along palm X, Y, Z, m.
    pub palm_half_extents: [f64; 3],
    /// The 15 phalanges in [`vg_hand::LINK_NAMES`] order.
    pub links: [LinkShape; NUM_LINKS],
    /// Radius of the fingertip balls (centred at the end of each distal phalanx), m.
    pub tip_radius: f64,
}

/// The object's shape. Sizes are the λ-scaled ones, m.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectShape {
    /// Which object.
    pub kind: ObjectKind,
    /// Its size factor.
    pub lambda: f64,
    /// Sphere diameter, cube edge or cylinder diameter, m (`λ` × the base size).
    pub size: f64,
    /// Half extents of the shape in its own frame along X, Y, Z, m. A cylinder's axis is its
    /// frame's `Y` (its half height is `half_extents[1]`), a sphere's three are its radius; a
    /// mesh's are its bounding box's.
    pub half_extents: [f64; 3],
    /// A mesh object's mesh, at λ = 1 in the object frame (scale it by `lambda`).
    #[serde(skip)]
    pub mesh: Option<std::sync::Arc<vg_mesh::ObjectMesh>>,
}

/// The scene at one control step, world frame, metres and radians.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneState {
    /// Control steps since the reset.
    pub step: usize,
    /// Simulation time since the reset, s.
    pub time: f64,
    /// The palm's pose (the palm box is centred on it).
    pub palm: Isometry3<f64>,
    /// The simulated phalanges' frames (see [`LinkShape`]).
    pub links: [Isometry3<f64>; NUM_LINKS],
    /// The reference hand's phalanges at this step (the kinematic model at the reference
    /// angles), same frames.
    pub reference_links: [Isometry3<f64>; NUM_LINKS],
    /// The simulated fingertips, thumb first.
    pub tips: [Point3<f64>; 5],
    /// The centroid of the five simulated fingertips.
    pub tip_centroid: Point3<f64>,
    /// The object's pose (its centre of mass and shape frame).
    pub object_pose: Isometry3<f64>,
    /// Which fingertips are in physical contact with the object (see
    /// [`crate::StepInfo::tip_contact`]).
    pub tip_contact: [bool; 5],
    /// Simulated joint angles, [`vg_filter::JOINT_NAMES`] order.
    pub joint_angles: [f64; 20],
    /// Reference joint angles at this step.
    pub reference_angles: [f64; 20],
    /// The hand's shapes.
    pub hand: HandShape,
    /// The object's shape.
    pub object: ObjectShape,
}

impl SceneState {
    /// The object's centre of mass.
    pub fn object_com(&self) -> Point3<f64> {
        Point3::from(self.object_pose.translation.vector)
    }

    /// The distance between the fingertip centroid and the object's centre of mass, m (the
    /// ‖Δc‖ of Eq. 19).
    pub fn centroid_distance(&self) -> f64 {
        (self.tip_centroid - self.object_com()).norm()
    }
}
