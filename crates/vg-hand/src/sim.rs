//! The simulated hand (the paper's "white" agent hand) in rapier3d.
//!
//! # Layout in rapier
//!
//! - The palm is a **fixed** body with a cuboid collider; [`Hand::set_palm_pose`] moves it
//!   (a wrist driven in position) and the fingers with it.
//! - Each finger is its own multibody, rooted on its own fixed, collider-less **anchor** body at
//!   the knuckle (five 5-link chains step about twice as fast as one 25-link multibody):
//!   `anchor -> revolute X (prox_x) -> knuckle body -> revolute Z (prox_z) -> proximal ->
//!   revolute X (mid_x) -> middle -> revolute X (dist_x) -> distal`. The tiny knuckle body
//!   exists because a multibody joint with two free rotations is not implemented in rapier 0.36
//!   (`todo!()`).
//! - Phalanges carry capsule colliders (joint to joint) that hold their mass; each distal
//!   phalanx also carries a massless fingertip ball.
//! - Every hand collider is in [`groups::HAND`] and only meets [`groups::OBJECT`] and
//!   [`groups::SCENE`]: the hand never collides with itself (overlapping palm and phalanx
//!   colliders would otherwise give NaN).
//! - Every joint has a limit (from the spec) and a force-based motor
//!   ([`rapier3d::prelude::MotorModel::ForceBased`]: the default acceleration-based model scales
//!   with the tiny link inertia). Rapier emits a limit's constraint only once the joint is past
//!   it, so a contact pressing a finger sideways can push it over within a substep: the solver
//!   settings ([`SimConfig::pgs_iterations`]) decide by how much.
//! - The finger links have soft continuous collision detection
//!   ([`SimConfig::soft_ccd_prediction`]): a link's contacts are predicted along its velocity,
//!   so a finger closing faster than the prediction distance per step does not sink into the
//!   object.
//!
//! Body frames are the kinematic model's link frames ([`crate::kinematics`]), so
//! [`Hand::link_poses`] and [`crate::kinematics::Kinematics::forward`] agree for equal angles.
//!
//! # Sharing the world
//!
//! [`HandSim`] owns a [`PhysicsWorld`]; callers add their objects to
//! [`HandSim::world_mut`] with [`groups::object`] collision groups and step everything with
//! [`HandSim::step`]. [`HandBuilder::insert`] puts a [`Hand`] into a world owned by someone else.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, GenericJoint, GenericJointBuilder, JointAxesMask, JointAxis,
    MassProperties, MotorModel, MultibodyJointHandle, PhysicsWorld, Pose, RigidBody,
    RigidBodyBuilder, RigidBodyHandle, Rotation, Vector,
};
use serde::{Deserialize, Serialize};
use vg_filter::{FINGERS, NUM_JOINTS};

use crate::kinematics::{Kinematics, LinkVelocity, finger_chain};
use crate::{HandError, HandSpec, MotorSpec, NUM_LINKS};

/// Mass of the tiny body between the two knuckle revolutes, kg (it has no collider).
pub const KNUCKLE_BODY_MASS: f64 = 1e-3;

/// Collision groups: the hand meets objects and the scene, never itself.
pub mod groups {
    use rapier3d::prelude::{Group, InteractionGroups, InteractionTestMode};

    /// Membership of every hand collider.
    pub const HAND: Group = Group::GROUP_1;
    /// Membership for grasped objects.
    pub const OBJECT: Group = Group::GROUP_2;
    /// Membership for static scenery (a floor, a table).
    pub const SCENE: Group = Group::GROUP_3;

    /// Groups of the hand's colliders: in [`HAND`], meeting [`OBJECT`] and [`SCENE`].
    pub const fn hand() -> InteractionGroups {
        InteractionGroups::new(HAND, OBJECT.union(SCENE), InteractionTestMode::And)
    }

    /// Groups for an object collider: in [`OBJECT`], meeting the hand, objects and the scene.
    pub const fn object() -> InteractionGroups {
        InteractionGroups::new(
            OBJECT,
            HAND.union(OBJECT).union(SCENE),
            InteractionTestMode::And,
        )
    }

    /// Groups for a scene collider: in [`SCENE`], meeting the hand and objects.
    pub const fn scene() -> InteractionGroups {
        InteractionGroups::new(SCENE, HAND.union(OBJECT), InteractionTestMode::And)
    }
}

/// World settings for a [`HandSim`]: the time step and the solver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct SimConfig {
    /// Physics time step, s. Default `1/30` (one step per 30 Hz control period, solved in
    /// [`Self::solver_iterations`] = 4 substeps of 1/120 s). The accuracy tests of this crate and
    /// of vg-env run at the default. Rapier rebuilds the contacts and the solver's buffers once
    /// a step, so one step of 4 substeps costs less than two of 2 at the same substep length.
    /// On the closed anchor grasp ([`crate::anchor`], `vgrasp bench physics`, 3 x 3 s, MuJoCo
    /// in the same call): 1/30 x 4 ran at 0.90x MuJoCo's simulated seconds per wall second
    /// where 1/60 x 2 ran at 0.81x, with 4.9 tips on the sphere, 0.96-1.16 mm penetration and
    /// 3.4-3.5 mm drift for both (a later 5 x 3 s call: 1.02x, 1.07 mm, 3.6 mm). 1/30 x 3 let
    /// the tips sink 1.4 mm and 1/30 x 2 lost the sphere (54 mm); 1/60 x 1 with 4 PGS sweeps
    /// lost it as well (52 mm): substeps of 1/120 s are what the grasp needs. (These figures
    /// are at 2 PGS sweeps without soft CCD; see [`Self::pgs_iterations`] and
    /// [`Self::soft_ccd_prediction`] for what those cost.)
    pub dt: f64,
    /// Rapier solver iterations per step (substeps; each rebuilds the finger multibodies' mass
    /// matrices with their Coriolis terms, the largest share of a step). Default `4`, substeps
    /// of 1/120 s at the default dt. At dt 1/60, one iteration with 4 PGS sweeps (substeps of
    /// 1/60 s) kept the accuracy tests but held worse under gravity: a closed hand let a 0.1 kg
    /// sphere slip 1.2 cm in 1 s (2.3 mm with 2 iterations), and the hold test of a policy
    /// trained that way succeeded in 6 of 10 episodes (9 of 10 with 2 x 2).
    pub solver_iterations: usize,
    /// Projected Gauss-Seidel sweeps inside each solver iteration (rapier's
    /// `num_internal_pgs_iterations`); unlike `solver-iterations`, an extra sweep does not
    /// recompute the multibody mass matrices, so it costs little. Default `4`: with 2 x 1 the
    /// closed hand dropped a sphere in 6 of 9 trials, with 2 x 2 in none; at 4 x 2 the contact
    /// and the joint limit do not converge where a fingertip presses sideways on the object (a
    /// trained policy's episodes, sphere, 10 each: the ring finger's abduction up to 4.5° past
    /// its limit at λ 0.75, 10° at λ 1.0), at 4 x 4 0.5° and 1.7°, for 3% of a step on the
    /// closed anchor grasp (whose deepest tip went from 0.96 to 0.71 mm).
    pub pgs_iterations: usize,
    /// Soft continuous collision detection of the finger links (rapier's per-body
    /// `soft_ccd_prediction`), m: a link's contacts are predicted along its velocity over the
    /// step, up to this distance, beside [`Self::prediction_distance`]. Default `0.03`. A finger
    /// closing at full speed covers a centimetre in a 1/30 s step, more than the prediction
    /// distance: closing every finger at 4 rad/s onto a fixed sphere sank a phalanx 6-9 mm into
    /// it without soft CCD, 1.0-1.8 mm with 3 cm (`vg-env`'s full-effort test), at no cost
    /// above the measurement noise on the closed and random anchor scenes. `0` turns it off.
    pub soft_ccd_prediction: f64,
    /// Distance at which rapier starts predictive contacts, m. Default `0.006`: a contact must
    /// exist before a step that closes the gap, and a fingertip moving at 0.2 m/s covers 6.7 mm
    /// in a 1/30 s step. A policy trained at dt 1/60, run at 1/30 x 4 (sphere, 10 episodes):
    /// at λ 0.75 2 mm let the tips sink up to 1.7 mm, 6 and 10 mm 1.0 mm; at λ 1.0 4 mm 1.46 mm
    /// and 6 mm 1.30 mm. On the static closed anchor grasp 2 and 4 mm gave 0.83-0.85 mm and
    /// 6 mm 0.96-1.16 mm. (Rapier's 2 cm default is too large at hand scale.)
    pub prediction_distance: f64,
    /// Gravity in the world frame, m/s². Default `[0, 0, -9.81]` (Z up).
    pub gravity: [f64; 3],
    /// Natural frequency of rapier's soft contact constraints between moving bodies, Hz.
    /// Default `240` (rapier's is 30): at 30 a 0.1 kg object squeezed by the fingers sank 4-6 mm
    /// into a fingertip, at 120 0.8 mm, at 240 0.6 mm.
    pub contact_frequency: f64,
    /// Natural frequency of contacts with a fixed body (the palm, a support, a floor), Hz.
    /// Default `60` (rapier's). Stiffer ones lose held objects: with a trained policy, 4 x 4
    /// solver iterations and 240 Hz moving contacts, the hold test succeeded in 10 of 10
    /// episodes at 60 Hz and in 1-2 of 10 at 120 and 480 Hz.
    pub static_contact_frequency: f64,
    /// Solve friction in every PGS sweep of a substep, with the contacts' normal impulses
    /// (rapier's `friction_in_bias_pass`), instead of only in the one stabilisation sweep after
    /// them (rapier's default, kept for tall stacks). Default `true`: with friction swept once a
    /// substep, a held object slid out of the grip under its own weight. The bundled policy's
    /// episodes (sphere λ 0.75, 5 mm placement noise, seeds 1000-1009) held 0 of 10 in the 2 s
    /// hold test with it off (the sphere sagging 10-20 mm relative to the palm) and 7 of 10 with
    /// it on (median 1.8 mm); on the closed anchor grasp the sphere drifted 3.2-4.2 mm with it off
    /// and 0.6-0.9 mm with it on, the largest joint-limit overshoot went from 2.0-2.5° to 1.2°,
    /// and a physics step cost 13-15% more (8.1-8.5k against 9.3-9.7k steps/s, three alternating pairs).
    pub friction_in_bias_pass: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt: 1.0 / 30.0,
            solver_iterations: 4,
            pgs_iterations: 4,
            prediction_distance: 0.006,
            soft_ccd_prediction: 0.03,
            gravity: [0.0, 0.0, -9.81],
            contact_frequency: 240.0,
            static_contact_frequency: 60.0,
            friction_in_bias_pass: true,
        }
    }
}

impl SimConfig {
    /// Checks the fields; the error names the first bad one.
    pub fn validate(&self) -> Result<(), HandError> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(HandError::invalid(
                "dt",
                format!("must be positive, got {}", self.dt),
            ));
        }
        if self.solver_iterations == 0 {
            return Err(HandError::invalid(
                "solver-iterations",
                "must be at least 1, got 0",
            ));
        }
        if self.pgs_iterations == 0 {
            return Err(HandError::invalid(
                "pgs-iterations",
                "must be at least 1, got 0",
            ));
        }
        for (field, v) in [
            ("prediction-distance", self.prediction_distance),
            ("soft-ccd-prediction", self.soft_ccd_prediction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(HandError::invalid(
                    field,
                    format!("must be non-negative, got {v}"),
                ));
            }
        }
        for (field, v) in [
            ("contact-frequency", self.contact_frequency),
            ("static-contact-frequency", self.static_contact_frequency),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HandError::invalid(
                    field,
                    format!("must be positive, got {v}"),
                ));
            }
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err(HandError::invalid(
                "gravity",
                format!("must be finite, got {:?}", self.gravity),
            ));
        }
        Ok(())
    }

    /// An empty rapier world with these settings.
    pub fn world(&self) -> Result<PhysicsWorld, HandError> {
        self.validate()?;
        let mut world = PhysicsWorld::new();
        self.apply(&mut world);
        Ok(world)
    }

    /// Sets `world`'s gravity and integration parameters to these settings.
    pub fn apply(&self, world: &mut PhysicsWorld) {
        world.gravity = vec3(&Vector3::from(self.gravity));
        let p = &mut world.integration_parameters;
        p.dt = self.dt as f32;
        p.num_solver_iterations = self.solver_iterations;
        p.num_internal_pgs_iterations = self.pgs_iterations;
        // normalized_* values are multiplied by length_unit (1 m).
        p.normalized_prediction_distance = self.prediction_distance as f32;
        p.contact_softness.natural_frequency = self.contact_frequency as f32;
        p.static_contact_softness.natural_frequency = self.static_contact_frequency as f32;
        p.friction_in_bias_pass = self.friction_in_bias_pass;
    }
}

/// Builds a hand: `HandBuilder::new(spec).palm_pose(pose).build()`.
///
/// ```
/// use vg_hand::{HandBuilder, HandSpec};
/// let mut sim = HandBuilder::new(HandSpec::default()).build()?;
/// sim.set_joint_velocity_targets(&[1.0; 20]);
/// sim.step();
/// assert!(sim.joint_angles().iter().all(|a| a.is_finite()));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct HandBuilder {
    spec: HandSpec,
    palm_pose: Isometry3<f64>,
    config: SimConfig,
}

impl HandBuilder {
    /// A builder for `spec`, palm at the world origin, default [`SimConfig`].
    pub fn new(spec: HandSpec) -> Self {
        HandBuilder {
            spec,
            palm_pose: Isometry3::identity(),
            config: SimConfig::default(),
        }
    }

    /// Where the palm frame sits in the world (m). Default: the identity (palm facing `+Z`).
    pub fn palm_pose(mut self, pose: Isometry3<f64>) -> Self {
        self.palm_pose = pose;
        self
    }

    /// World settings used by [`HandBuilder::build`]. [`HandBuilder::insert`] leaves the
    /// world's settings alone and takes only the links' [`SimConfig::soft_ccd_prediction`].
    pub fn config(mut self, config: SimConfig) -> Self {
        self.config = config;
        self
    }

    /// A new world with these settings, holding the hand at rest (all angles zero).
    pub fn build(self) -> Result<HandSim, HandError> {
        let mut world = self.config.world()?;
        let hand = self.insert(&mut world)?;
        Ok(HandSim { world, hand })
    }

    /// Inserts the hand into an existing `world` (whose settings are left alone) and returns
    /// its handles.
    pub fn insert(self, world: &mut PhysicsWorld) -> Result<Hand, HandError> {
        self.config.validate()?;
        let soft_ccd = self.config.soft_ccd_prediction as f32;
        let kin = Kinematics::new(&self.spec)?;
        let spec = self.spec;
        let palm_pose = self.palm_pose;
        let groups = groups::hand();
        let friction = spec.friction as f32;

        let [hx, hy, hz] = spec.palm.half_extents.map(|h| h as f32);
        let palm = world.insert_body(RigidBodyBuilder::fixed().pose(pose(&palm_pose)));
        let palm_collider = world.insert_collider(
            ColliderBuilder::cuboid(hx, hy, hz)
                .mass(spec.palm.mass as f32)
                .friction(friction)
                .collision_groups(groups),
            Some(palm),
        );
        let mut colliders = vec![palm_collider];

        let limits = spec.joint_limits_rad();
        let mut anchors = Vec::with_capacity(5);
        let mut links = Vec::with_capacity(NUM_LINKS);
        let mut joints = Vec::with_capacity(NUM_JOINTS);
        let mut tips = Vec::with_capacity(5);
        for (f, finger) in FINGERS.into_iter().enumerate() {
            let fs = spec.finger(finger);
            let base = palm_pose * kin.base_frames()[f];
            let lengths = kin.lengths()[f];
            let chain = finger_chain(&base, &lengths, &[0.0; 4]);
            let anchor = world.insert_body(RigidBodyBuilder::fixed().pose(pose(&base)));
            let dynamic = |at: &Isometry3<f64>| {
                RigidBodyBuilder::dynamic()
                    .pose(pose(at))
                    .can_sleep(false)
                    .linear_damping(0.0)
                    .angular_damping(0.0)
                    .soft_ccd_prediction(soft_ccd)
            };
            let knuckle = world.insert_body(dynamic(&chain.knuckle).additional_mass_properties(
                MassProperties::new(Vector::ZERO, KNUCKLE_BODY_MASS as f32, Vector::splat(1e-8)),
            ));
            let mut bodies = [knuckle; 3];
            for p in 0..3 {
                let body = world.insert_body(dynamic(&chain.phalanges[p]));
                let (l, r) = (lengths[p] as f32, fs.radii[p] as f32);
                colliders.push(
                    world.insert_collider(
                        ColliderBuilder::capsule_from_endpoints(
                            Vector::ZERO,
                            Vector::new(0.0, l, 0.0),
                            r,
                        )
                        .mass(spec.phalanx_mass as f32)
                        .friction(friction)
                        .collision_groups(groups),
                        Some(body),
                    ),
                );
                bodies[p] = body;
            }
            let tip = world.insert_collider(
                ColliderBuilder::ball(spec.tip_radius as f32)
                    .translation(Vector::new(0.0, lengths[2] as f32, 0.0))
                    .density(0.0)
                    .friction(friction)
                    .collision_groups(groups),
                Some(bodies[2]),
            );
            colliders.push(tip);

            // X -> Z: the joint frame that turns the prox_z revolute's free axis (joint X) onto
            // the bone's Z.
            let x_to_z = Rotation::from_rotation_y(-std::f32::consts::FRAC_PI_2);
            let l = |p: usize| Vector::new(0.0, lengths[p] as f32, 0.0);
            let frames = [
                (anchor, knuckle, Pose::IDENTITY),
                (knuckle, bodies[0], Pose::from_rotation(x_to_z)),
                (bodies[0], bodies[1], Pose::from_translation(l(0))),
                (bodies[1], bodies[2], Pose::from_translation(l(1))),
            ];
            for (k, (parent, child, frame1)) in frames.into_iter().enumerate() {
                let frame2 = Pose::from_rotation(frame1.rotation);
                let joint = revolute(frame1, frame2, limits[4 * f + k], &spec.motor);
                let handle = world
                    .multibody_joints
                    .insert(parent, child, joint, true)
                    .ok_or_else(|| {
                        HandError::Build(format!(
                            "rapier refused joint {}",
                            vg_filter::JOINT_NAMES[4 * f + k]
                        ))
                    })?;
                joints.push(handle);
            }
            anchors.push(anchor);
            links.extend(bodies);
            tips.push(tip);
        }

        let hand = Hand {
            spec,
            kin,
            palm_pose,
            palm,
            palm_collider,
            anchors: anchors.try_into().expect("5 anchors"),
            links: links.try_into().expect("15 links"),
            joints: joints.try_into().expect("20 joints"),
            tips: tips.try_into().expect("5 tips"),
            colliders,
            limits,
        };
        hand.set_passive_properties(world)?;
        Ok(hand)
    }
}

fn revolute(frame1: Pose, frame2: Pose, limits: [f64; 2], motor: &MotorSpec) -> GenericJoint {
    GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
        .local_frame1(frame1)
        .local_frame2(frame2)
        .contacts_enabled(false)
        .limits(JointAxis::AngX, [limits[0] as f32, limits[1] as f32])
        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
        .motor_velocity(JointAxis::AngX, 0.0, motor.velocity_gain as f32)
        .motor_max_force(JointAxis::AngX, motor.max_force as f32)
        .build()
}

/// The handles of a hand inside a [`PhysicsWorld`], and what it needs to read and drive it.
///
/// Every method takes the world the hand was inserted into. Angles are radians and angular
/// rates rad/s, in [`vg_filter::JOINT_NAMES`] order; poses and velocities are in the palm frame.
#[derive(Debug, Clone)]
pub struct Hand {
    spec: HandSpec,
    kin: Kinematics,
    palm_pose: Isometry3<f64>,
    palm: RigidBodyHandle,
    palm_collider: ColliderHandle,
    anchors: [RigidBodyHandle; 5],
    links: [RigidBodyHandle; NUM_LINKS],
    joints: [MultibodyJointHandle; NUM_JOINTS],
    tips: [ColliderHandle; 5],
    colliders: Vec<ColliderHandle>,
    limits: [[f64; 2]; NUM_JOINTS],
}

impl Hand {
    /// The spec the hand was built from.
    pub fn spec(&self) -> &HandSpec {
        &self.spec
    }

    /// The kinematic model of the same spec.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// The palm frame in the world, m.
    pub fn palm_pose(&self) -> Isometry3<f64> {
        self.palm_pose
    }

    /// Moves the whole hand to a new palm pose (m), keeping its joint angles and velocities:
    /// the palm and the five knuckle anchors are teleported (they are fixed bodies, so they
    /// push nothing on the way), and the finger chains follow at once. This is a moving wrist
    /// driven in position: a caller moving it a little every control step gets a hand that
    /// translates or turns between steps, with the fingers' dynamics relative to the palm
    /// unchanged (the palm's own acceleration exerts no inertial force on them).
    pub fn set_palm_pose(&mut self, world: &mut PhysicsWorld, palm_pose: Isometry3<f64>) {
        self.palm_pose = palm_pose;
        if let Some(rb) = world.bodies.get_mut(self.palm) {
            rb.set_position(pose(&palm_pose), true);
        }
        for (f, &a) in self.anchors.iter().enumerate() {
            let base = palm_pose * self.kin.base_frames()[f];
            if let Some(rb) = world.bodies.get_mut(a) {
                rb.set_position(pose(&base), true);
            }
        }
        for f in 0..5 {
            if let Some((mb, _)) = world.multibody_joints.get_mut(self.joints[4 * f]) {
                mb.forward_kinematics(&world.bodies, true);
                mb.update_rigid_bodies(&mut world.bodies, true);
            }
        }
    }

    /// The palm's (fixed) body.
    pub fn palm_body(&self) -> RigidBodyHandle {
        self.palm
    }

    /// The palm's collider.
    pub fn palm_collider(&self) -> ColliderHandle {
        self.palm_collider
    }

    /// The fixed anchor bodies at the knuckles, thumb first.
    pub fn anchor_bodies(&self) -> &[RigidBodyHandle; 5] {
        &self.anchors
    }

    /// The 15 phalanx bodies in [`crate::LINK_NAMES`] order.
    pub fn link_bodies(&self) -> &[RigidBodyHandle; NUM_LINKS] {
        &self.links
    }

    /// The 20 multibody joints in [`vg_filter::JOINT_NAMES`] order.
    pub fn joint_handles(&self) -> &[MultibodyJointHandle; NUM_JOINTS] {
        &self.joints
    }

    /// The fingertip ball colliders, thumb first.
    pub fn tip_colliders(&self) -> &[ColliderHandle; 5] {
        &self.tips
    }

    /// Every hand collider: the palm, then per finger three capsules and the tip ball.
    pub fn colliders(&self) -> &[ColliderHandle] {
        &self.colliders
    }

    /// The joint limits, `[min, max]` radians.
    pub fn joint_limits(&self) -> &[[f64; 2]; NUM_JOINTS] {
        &self.limits
    }

    /// How far the joint furthest outside its limits is past them, radians (0 when every
    /// angle is inside).
    pub fn limit_violation(&self, angles: &[f64; NUM_JOINTS]) -> f64 {
        angles
            .iter()
            .zip(&self.limits)
            .fold(0.0, |m, (a, [lo, hi])| m.max(lo - a).max(a - hi))
    }

    fn set_passive_properties(&self, world: &mut PhysicsWorld) -> Result<(), HandError> {
        let m = &self.spec.motor;
        for f in 0..5 {
            let (mb, _) = world
                .multibody_joints
                .get_mut(self.joints[4 * f])
                .ok_or_else(|| HandError::Build("finger multibody missing".into()))?;
            // Fix the root now (rapier would at the first step): the anchor is fixed, so the chain
            // has exactly its four revolute DOFs from here on.
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, true);
            mb.set_self_contacts_enabled(false);
            mb.damping_mut().fill(m.joint_damping as f32);
            mb.armature_mut().fill(m.armature as f32);
        }
        Ok(())
    }

    fn with_joint<R>(
        &self,
        world: &mut PhysicsWorld,
        j: usize,
        f: impl FnOnce(&mut GenericJoint) -> R,
    ) -> R {
        let (mb, id) = world
            .multibody_joints
            .get_mut(self.joints[j])
            .expect("hand joints live in the world the hand was inserted into");
        f(&mut mb.link_mut(id).expect("joint link").joint.data)
    }

    /// Drives every joint toward a velocity, rad/s, clamped to `±motor.max-velocity` (a NaN
    /// target counts as 0). The motor torque is `velocity-gain * (target - velocity)`, at most
    /// `max-force`; a joint at its limit is not driven past it.
    pub fn set_joint_velocity_targets(
        &self,
        world: &mut PhysicsWorld,
        targets: &[f64; NUM_JOINTS],
    ) {
        let m = &self.spec.motor;
        for (j, &t) in targets.iter().enumerate() {
            let t = if t.is_nan() {
                0.0
            } else {
                t.clamp(-m.max_velocity, m.max_velocity)
            };
            self.with_joint(world, j, |joint| {
                joint.set_motor_velocity(JointAxis::AngX, t as f32, m.velocity_gain as f32);
            });
        }
    }

    /// Drives every joint toward an angle, radians, clamped into its limits (a NaN target counts
    /// as 0): the stiff "hold this pose" mode (`position-stiffness`, `position-damping`, at most
    /// `max-force`). It lasts until the next call to either `set_joint_*_targets`.
    pub fn set_joint_position_targets(
        &self,
        world: &mut PhysicsWorld,
        targets: &[f64; NUM_JOINTS],
    ) {
        let m = &self.spec.motor;
        for (j, &t) in targets.iter().enumerate() {
            let [lo, hi] = self.limits[j];
            let t = if t.is_nan() { 0.0 } else { t.clamp(lo, hi) };
            self.with_joint(world, j, |joint| {
                joint.set_motor_position(
                    JointAxis::AngX,
                    t as f32,
                    m.position_stiffness as f32,
                    m.position_damping as f32,
                );
            });
        }
    }

    /// Places the hand at `angles` (radians, clamped into the limits) with zero velocity, as a
    /// reset does: no time passes and nothing is simulated.
    pub fn set_joint_angles(&self, world: &mut PhysicsWorld, angles: &[f64; NUM_JOINTS]) {
        let current = self.joint_angles(world);
        for f in 0..5 {
            let dofs: [usize; 4] = std::array::from_fn(|k| {
                let (mb, id) = world
                    .multibody_joints
                    .get(self.joints[4 * f + k])
                    .expect("hand joint");
                mb.link(id).expect("joint link").assembly_id()
            });
            let (mb, _) = world
                .multibody_joints
                .get_mut(self.joints[4 * f])
                .expect("hand joints live in the world the hand was inserted into");
            let mut disp = vec![0.0f32; mb.ndofs()];
            for (k, &dof) in dofs.iter().enumerate() {
                let j = 4 * f + k;
                let [lo, hi] = self.limits[j];
                let target = if angles[j].is_nan() {
                    0.0
                } else {
                    angles[j].clamp(lo, hi)
                };
                disp[dof] = (target - current[j]) as f32;
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut().fill(0.0);
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }
        for &b in &self.links {
            if let Some(rb) = world.bodies.get_mut(b) {
                rb.set_linvel(Vector::ZERO, true);
                rb.set_angvel(Vector::ZERO, true);
            }
        }
    }

    /// Sets the 20 joint angular velocities, rad/s (the links' rigid-body velocities follow at
    /// the next step).
    pub fn set_joint_velocities(&self, world: &mut PhysicsWorld, velocities: &[f64; NUM_JOINTS]) {
        for (j, &v) in velocities.iter().enumerate() {
            let (mb, id) = world
                .multibody_joints
                .get_mut(self.joints[j])
                .expect("hand joints live in the world the hand was inserted into");
            let dof = mb.link(id).expect("joint link").assembly_id();
            mb.generalized_velocity_mut()[dof] = v as f32;
        }
    }

    /// Sets every joint motor's largest torque, N·m, in place of `motor.max-force` (0: the
    /// joints swing freely whatever their targets), until it is set again.
    pub fn set_motor_max_force(&self, world: &mut PhysicsWorld, max_force: f64) {
        for j in 0..NUM_JOINTS {
            self.with_joint(world, j, |joint| {
                joint.set_motor_max_force(JointAxis::AngX, max_force as f32);
            });
        }
    }

    /// The fingers' kinetic energy, J: the links' rigid-body energy as of the last step, and
    /// the joints' armature (`motor.armature`, ½ a q̇² a joint).
    pub fn kinetic_energy(&self, world: &PhysicsWorld) -> f64 {
        let links: f64 = self
            .links
            .iter()
            .map(|&b| f64::from(world.bodies[b].kinetic_energy()))
            .sum();
        let armature = self.spec.motor.armature;
        let joints: f64 = self.joint_velocities(world).iter().map(|v| v * v).sum();
        links + 0.5 * armature * joints
    }

    /// The 20 joint angles, radians.
    pub fn joint_angles(&self, world: &PhysicsWorld) -> [f64; NUM_JOINTS] {
        std::array::from_fn(|j| {
            let (mb, id) = world
                .multibody_joints
                .get(self.joints[j])
                .expect("hand joint");
            // coords: 3 linear then 3 angular; the revolutes turn about their joint X.
            f64::from(mb.link(id).expect("joint link").joint().coords()[3])
        })
    }

    /// The 20 joint angular velocities, rad/s.
    pub fn joint_velocities(&self, world: &PhysicsWorld) -> [f64; NUM_JOINTS] {
        std::array::from_fn(|j| {
            let (mb, id) = world
                .multibody_joints
                .get(self.joints[j])
                .expect("hand joint");
            f64::from(mb.joint_velocity(mb.link(id).expect("joint link"))[0])
        })
    }

    /// The 15 phalanx frames in the palm frame (origin at the phalanx's joint), m.
    pub fn link_poses(&self, world: &PhysicsWorld) -> [Isometry3<f64>; NUM_LINKS] {
        let inv = self.palm_pose.inverse();
        self.links
            .map(|b| inv * isometry(world.bodies[b].position()))
    }

    /// The 15 link velocities in the palm frame: the velocity of each phalanx frame's origin
    /// (m/s) and its angular velocity (rad/s). The palm is fixed, so these are world velocities
    /// rotated into the palm frame.
    pub fn link_velocities(&self, world: &PhysicsWorld) -> [LinkVelocity; NUM_LINKS] {
        let inv = self.palm_pose.rotation.inverse();
        self.links.map(|b| {
            let rb = &world.bodies[b];
            let origin = rb.position().translation;
            LinkVelocity {
                linear: inv * vector3(rb.velocity_at_point(origin)),
                angular: inv * vector3(rb.angvel()),
            }
        })
    }

    /// The five fingertips (the far end of each distal phalanx) in the palm frame, m.
    pub fn fingertips(&self, world: &PhysicsWorld) -> [Point3<f64>; 5] {
        let inv = self.palm_pose.inverse();
        self.fingertips_world(world).map(|p| inv * p)
    }

    /// The five fingertips in the world frame, m.
    pub fn fingertips_world(&self, world: &PhysicsWorld) -> [Point3<f64>; 5] {
        std::array::from_fn(|f| {
            let l = self.kin.lengths()[f][2];
            isometry(world.bodies[self.links[3 * f + 2]].position()) * Point3::new(0.0, l, 0.0)
        })
    }

    /// True when every hand body's pose and velocity is finite.
    pub fn is_finite(&self, world: &PhysicsWorld) -> bool {
        self.links.iter().all(|&b| {
            let rb = &world.bodies[b];
            rb.position().is_finite() && rb.linvel().is_finite() && rb.angvel().is_finite()
        })
    }
}

/// A hand in a world of its own; add objects through [`HandSim::world_mut`].
///
/// ```
/// use vg_hand::rapier3d::prelude::{ColliderBuilder, RigidBodyBuilder, Vector};
/// use vg_hand::{HandBuilder, HandSpec};
/// let mut sim = HandBuilder::new(HandSpec::default()).build()?;
/// // a floor 5 cm under the palm (world Z up; the palm faces +Z by default)
/// sim.insert_scene(ColliderBuilder::cuboid(1.0, 1.0, 0.01).translation(Vector::new(0.0, 0.0, -0.06)));
/// // a 3.5 cm ball, 0.1 kg, resting on the palm
/// let (ball, _) = sim.insert_object(
///     RigidBodyBuilder::dynamic().translation(Vector::new(0.0, 0.0, 0.046)),
///     ColliderBuilder::ball(0.035).mass(0.1).friction(1.0),
/// );
/// for _ in 0..120 {
///     sim.step();
/// }
/// let z = sim.world().bodies[ball].translation().z;
/// assert!((z - 0.045).abs() < 0.005, "the ball rests on the palm: z = {z}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct HandSim {
    world: PhysicsWorld,
    hand: Hand,
}

impl HandSim {
    /// The world.
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// The world, to add or move objects (give their colliders [`groups::object`]).
    pub fn world_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.world
    }

    /// The hand's handles.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// The world and the hand at once, for code that drives the hand while holding the world.
    pub fn split_mut(&mut self) -> (&mut PhysicsWorld, &Hand) {
        (&mut self.world, &self.hand)
    }

    /// Inserts a body with one collider as an object the hand can grasp: the collider gets
    /// [`groups::object`] (it meets the hand, other objects and the scene).
    pub fn insert_object(
        &mut self,
        body: impl Into<RigidBody>,
        collider: ColliderBuilder,
    ) -> (RigidBodyHandle, ColliderHandle) {
        let body = self.world.insert_body(body);
        let collider = self
            .world
            .insert_collider(collider.collision_groups(groups::object()), Some(body));
        (body, collider)
    }

    /// Inserts a fixed scenery collider (a floor, a table) with [`groups::scene`], at its
    /// builder's world pose.
    pub fn insert_scene(&mut self, collider: ColliderBuilder) -> ColliderHandle {
        self.world
            .insert_collider(collider.collision_groups(groups::scene()), None)
    }

    /// The physics time step, s.
    pub fn dt(&self) -> f64 {
        f64::from(self.world.integration_parameters.dt)
    }

    /// Advances the world by one time step (`SimConfig::dt`).
    pub fn step(&mut self) {
        self.world.step();
    }

    /// See [`Hand::set_joint_velocity_targets`] (rad/s).
    pub fn set_joint_velocity_targets(&mut self, targets: &[f64; NUM_JOINTS]) -> &mut Self {
        self.hand
            .set_joint_velocity_targets(&mut self.world, targets);
        self
    }

    /// See [`Hand::set_joint_position_targets`] (radians).
    pub fn set_joint_position_targets(&mut self, targets: &[f64; NUM_JOINTS]) -> &mut Self {
        self.hand
            .set_joint_position_targets(&mut self.world, targets);
        self
    }

    /// See [`Hand::set_palm_pose`] (m).
    pub fn set_palm_pose(&mut self, palm_pose: Isometry3<f64>) -> &mut Self {
        self.hand.set_palm_pose(&mut self.world, palm_pose);
        self
    }

    /// See [`Hand::set_joint_angles`] (radians).
    pub fn set_joint_angles(&mut self, angles: &[f64; NUM_JOINTS]) -> &mut Self {
        self.hand.set_joint_angles(&mut self.world, angles);
        self
    }

    /// See [`Hand::set_joint_velocities`] (rad/s).
    pub fn set_joint_velocities(&mut self, velocities: &[f64; NUM_JOINTS]) -> &mut Self {
        self.hand.set_joint_velocities(&mut self.world, velocities);
        self
    }

    /// See [`Hand::set_motor_max_force`] (N·m).
    pub fn set_motor_max_force(&mut self, max_force: f64) -> &mut Self {
        self.hand.set_motor_max_force(&mut self.world, max_force);
        self
    }

    /// See [`Hand::kinetic_energy`] (J).
    pub fn kinetic_energy(&self) -> f64 {
        self.hand.kinetic_energy(&self.world)
    }

    /// See [`Hand::joint_angles`] (radians).
    pub fn joint_angles(&self) -> [f64; NUM_JOINTS] {
        self.hand.joint_angles(&self.world)
    }

    /// See [`Hand::joint_velocities`] (rad/s).
    pub fn joint_velocities(&self) -> [f64; NUM_JOINTS] {
        self.hand.joint_velocities(&self.world)
    }

    /// See [`Hand::link_poses`] (palm frame, m).
    pub fn link_poses(&self) -> [Isometry3<f64>; NUM_LINKS] {
        self.hand.link_poses(&self.world)
    }

    /// See [`Hand::link_velocities`] (palm frame, m/s and rad/s).
    pub fn link_velocities(&self) -> [LinkVelocity; NUM_LINKS] {
        self.hand.link_velocities(&self.world)
    }

    /// See [`Hand::fingertips`] (palm frame, m).
    pub fn fingertips(&self) -> [Point3<f64>; 5] {
        self.hand.fingertips(&self.world)
    }

    /// See [`Hand::is_finite`].
    pub fn is_finite(&self) -> bool {
        self.hand.is_finite(&self.world)
    }
}

fn vec3(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A rapier (f32) vector as a nalgebra f64 vector.
pub fn vector3(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x.into(), v.y.into(), v.z.into())
}

/// A nalgebra f64 isometry as a rapier (f32) pose.
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let rot = Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize();
    Pose::from_parts(vec3(&iso.translation.vector), rot)
}

/// A rapier (f32) pose as a nalgebra f64 isometry.
pub fn isometry(p: &Pose) -> Isometry3<f64> {
    let r = p.rotation;
    let q = Quaternion::new(r.w.into(), r.x.into(), r.y.into(), r.z.into());
    Isometry3::from_parts(
        Translation3::from(vector3(p.translation)),
        UnitQuaternion::from_quaternion(q),
    )
}
