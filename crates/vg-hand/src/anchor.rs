//! The MuJoCo anchor scene in rapier: the hand, sphere and floor of
//! `../shared/bench/mujoco-hand/hand.xml`, for measuring our physics against MuJoCo's on the
//! same model (`vgrasp bench physics`, the criterion benches of this crate).
//!
//! What is mirrored (MuJoCo value → here):
//! - palm box 0.09 × 0.02 × 0.09 m, 0.5 kg, fixed, facing the floor, its underside 0.5 mm into
//!   the top of the sphere;
//! - five fingers with the anchor's knuckles, base frames and phalanx lengths (thumb
//!   4.0/3.2/2.5 cm, index 4.5/2.5/2.0, middle 5.0/3.0/2.2, ring 4.7/2.8/2.1, pinky
//!   3.7/2.1/1.8), capsules of radius 8 mm and 0.03 kg, a 9 mm fingertip ball;
//! - Table-1 limits (the anchor's), joint damping 0.01 N·m·s, armature 0.0005 kg·m²;
//! - velocity actuators `kv` 0.05 N·m·s/rad, ±1 N·m, ±4 rad/s → force-based velocity motors with
//!   the same gain, force and velocity limits;
//! - a free sphere of radius 3.5 cm and 0.1 kg on a ground plane, friction 1 everywhere;
//! - dt 1/120 s, control held over 4 steps (30 Hz). Ours runs the same 30 Hz control at the
//!   hand's dt ([`SimConfig::dt`], 1/30 s by default: one step, see [`AnchorScene::substeps`]).
//!
//! The MuJoCo palm frame has the fingers along its `+Z` and the palm side at `-Y`; ours has them
//! along `+Y` and `+Z` (see [`crate::spec`]), so a MuJoCo palm-frame point `(x, y, z)` is
//! `(x, z, -y)` here.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d::prelude::{ColliderBuilder, RigidBodyBuilder, RigidBodyHandle, Vector};

use crate::sim::{HandBuilder, HandSim, SimConfig};
use crate::{FingerSpec, HandError, HandSpec, NUM_JOINTS};

/// Sphere radius, m.
pub const SPHERE_RADIUS: f64 = 0.035;
/// Sphere mass, kg.
pub const SPHERE_MASS: f64 = 0.1;
/// The anchor's control period, s (30 Hz: 4 physics steps of 1/120 s).
pub const CONTROL_PERIOD: f64 = 1.0 / 30.0;
/// Physics steps per [`CONTROL_PERIOD`] at time step `dt` (4 at the anchor's 1/120 s), at
/// least 1.
pub fn substeps_at(dt: f64) -> usize {
    ((CONTROL_PERIOD / dt).round() as usize).max(1)
}

/// Seconds the `closed` start is held with [`closing_targets`] before a measurement.
pub const SETTLE_SECONDS: f64 = 0.5;

/// The anchor's closed state, degrees, in [`crate::JOINT_NAMES`] order: the joint angles MuJoCo
/// reaches after its 2 s of [`closing_targets`] (`bench_physics.py`'s `make_scenario`, printed
/// from `d.joint(..).qpos`). Closing from the open hand in rapier stops elsewhere (the sphere
/// rolls less under the preloaded palm and the thumb stays 3 mm short), so the `closed`
/// scenario starts from MuJoCo's state instead.
pub const MUJOCO_CLOSED_DEG: [f64; NUM_JOINTS] = [
    51.68, -50.04, 90.26, 90.41, 84.87, -20.06, 80.0, 45.19, 50.63, -1.47, 70.63, 45.15, 58.56,
    13.63, 61.38, 45.13, 90.15, 18.55, 90.2, 45.23,
];
/// The sphere's centre in MuJoCo's closed state, world frame, m.
pub const MUJOCO_CLOSED_SPHERE: [f64; 3] = [-0.00024, -0.00628, 0.03492];

/// The anchor's hand as a [`HandSpec`].
pub fn spec() -> HandSpec {
    let mut spec = HandSpec::default();
    spec.palm.half_extents = [0.045, 0.045, 0.01];
    spec.palm.mass = 0.5;
    spec.phalanx_mass = 0.03;
    spec.tip_radius = 0.009;
    spec.friction = 1.0;
    spec.motor.velocity_gain = 0.05;
    spec.motor.max_force = 1.0;
    spec.motor.max_velocity = 4.0;
    spec.motor.joint_damping = 0.01;
    spec.motor.armature = 0.0005;
    let finger = |knuckle_mj: [f64; 3], dir: [f64; 3], lengths: [f64; 3], old: &FingerSpec| {
        let [x, y, z] = knuckle_mj;
        FingerSpec {
            knuckle: [x, z, -y],
            rest_direction: dir,
            palmar_normal: [0.0, 0.0, 1.0],
            lengths,
            radii: [0.008; 3],
            length_scale: 1.0,
            limits: old.limits,
        }
    };
    spec.thumb = finger(
        [0.032, -0.004, -0.045],
        [0.4, -1.0, 0.0],
        [0.040, 0.032, 0.025],
        &spec.thumb,
    );
    let straight = [0.0, 1.0, 0.0];
    spec.index = finger(
        [0.030, 0.0, 0.045],
        straight,
        [0.045, 0.025, 0.020],
        &spec.index,
    );
    spec.middle = finger(
        [0.010, 0.0, 0.045],
        straight,
        [0.050, 0.030, 0.022],
        &spec.middle,
    );
    spec.ring = finger(
        [-0.010, 0.0, 0.045],
        straight,
        [0.047, 0.028, 0.021],
        &spec.ring,
    );
    spec.pinky = finger(
        [-0.030, 0.0, 0.045],
        straight,
        [0.037, 0.021, 0.018],
        &spec.pinky,
    );
    spec
}

/// The palm's world pose: centre 7.95 cm above the floor, palm side facing down, fingers along
/// world `-Y` (the anchor's `euler="90 0 0"` composed with the frame change above).
pub fn palm_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Vector3::new(0.0, 0.0, 0.0795).into(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The anchor's "keep closing" control: every flexion joint at +2 rad/s, thumb abduction at
/// -1 rad/s, the other abductions at 0.
pub fn closing_targets() -> [f64; NUM_JOINTS] {
    std::array::from_fn(|j| match (j / 4, j % 4) {
        (0, 1) => -1.0,
        (_, 1) => 0.0,
        _ => 2.0,
    })
}

/// Control periods of one anchor episode (3 s at 30 Hz): the `random` scenario restarts from
/// the open hand after each.
pub const EPISODE_CONTROL_STEPS: usize = 90;

/// The `closed` scenario's control: [`closing_targets`] plus `noise` (the anchor draws it
/// uniformly in ±0.5 rad/s), clipped to the actuators' ±4 rad/s.
pub fn keep_closing(noise: &[f64; NUM_JOINTS]) -> [f64; NUM_JOINTS] {
    let close = closing_targets();
    std::array::from_fn(|j| (close[j] + noise[j]).clamp(-4.0, 4.0))
}

/// Simulated time of the free swing, s.
pub const SWING_SECONDS: f64 = 1.0;

/// Joint `j`'s starting velocity in the free swing, rad/s (`swing_velocity` in
/// `python/mujoco_slices.py`: the same on both sides).
pub fn swing_velocity(j: usize) -> f64 {
    if j.is_multiple_of(2) { 0.2 } else { -0.2 }
}

/// The free-swinging open hand on `config`'s solver: no gravity, no motor torque, no joint
/// damping, no contact (the hand touches only objects and the scene), every joint started at
/// the middle of its range at ±0.2 rad/s ([`swing_velocity`]). With nothing to gain or lose
/// energy from, its kinetic energy should stay what it was: [`FreeSwing`] says how far it did
/// not.
///
/// `vgrasp bench physics --mujoco` measures the same on MuJoCo's model (`free_swing` in
/// `python/mujoco_slices.py`).
pub fn free_swing(config: &SimConfig) -> Result<FreeSwing, HandError> {
    let mut spec = spec();
    spec.motor.joint_damping = 0.0;
    let config = SimConfig {
        gravity: [0.0; 3],
        ..config.clone()
    };
    let mut sim = HandBuilder::new(spec)
        .palm_pose(palm_pose())
        .config(config)
        .build()?;
    let limits = *sim.hand().joint_limits();
    sim.set_motor_max_force(0.0)
        .set_joint_angles(&limits.map(|[lo, hi]| 0.5 * (lo + hi)))
        .set_joint_velocities(&std::array::from_fn(swing_velocity));
    sim.step();
    let start = sim.kinetic_energy();
    let mut margin = f64::INFINITY;
    for _ in 1..(SWING_SECONDS / sim.dt()).round() as usize {
        sim.step();
        for (q, [lo, hi]) in sim.joint_angles().iter().zip(&limits) {
            margin = margin.min((q - lo).min(hi - q));
        }
    }
    let end = sim.kinetic_energy();
    if !(sim.is_finite() && start > 0.0 && end.is_finite()) {
        return Err(HandError::Unstable(format!(
            "the free swing has {start} J of kinetic energy at the start, {end} J at the end"
        )));
    }
    Ok(FreeSwing {
        energy_drift_pct: 100.0 * (end - start) / start,
        limit_margin_deg: margin.to_degrees(),
    })
}

/// What [`free_swing`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeSwing {
    /// The kinetic energy's change over [`SWING_SECONDS`] from the end of the first physics
    /// step, percent (0 is exact).
    pub energy_drift_pct: f64,
    /// The closest any joint came to its limits, degrees (negative: it reached them, and the
    /// swing was not free).
    pub limit_margin_deg: f64,
}

/// The anchor scene: the hand, a floor and the sphere resting on it under the palm.
pub struct AnchorScene {
    sim: HandSim,
    sphere: RigidBodyHandle,
}

impl AnchorScene {
    /// The scene at rest, hand open, with `config`'s world settings.
    pub fn new(config: SimConfig) -> Result<Self, HandError> {
        let mut sim = HandBuilder::new(spec())
            .palm_pose(palm_pose())
            .config(config)
            .build()?;
        sim.insert_scene(
            ColliderBuilder::halfspace(nalgebra::Unit::new_unchecked(Vector::Z)).friction(1.0),
        );
        let (sphere, _) = sim.insert_object(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, -0.020, SPHERE_RADIUS as f32))
                .can_sleep(false),
            ColliderBuilder::ball(SPHERE_RADIUS as f32)
                .mass(SPHERE_MASS as f32)
                .friction(1.0),
        );
        Ok(AnchorScene { sim, sphere })
    }

    /// The `closed` scenario's start: the hand and sphere placed in MuJoCo's closed state
    /// ([`MUJOCO_CLOSED_DEG`], [`MUJOCO_CLOSED_SPHERE`]; angles clamped into the limits), then
    /// [`SETTLE_SECONDS`] of [`closing_targets`].
    pub fn closed(config: SimConfig) -> Result<Self, HandError> {
        let mut scene = Self::new(config)?;
        scene
            .sim
            .set_joint_angles(&MUJOCO_CLOSED_DEG.map(f64::to_radians));
        let [x, y, z] = MUJOCO_CLOSED_SPHERE.map(|c| c as f32);
        let body = &mut scene.sim.world_mut().bodies[scene.sphere];
        body.set_translation(Vector::new(x, y, z), true);
        let steps = (SETTLE_SECONDS / scene.sim.dt()).round() as usize;
        scene.sim.set_joint_velocity_targets(&closing_targets());
        for _ in 0..steps {
            scene.sim.step();
        }
        Ok(scene)
    }

    /// Physics steps per [`CONTROL_PERIOD`] at the configured dt (4 at the anchor's 1/120 s).
    pub fn substeps(&self) -> usize {
        substeps_at(self.sim.dt())
    }

    /// Holds `targets` (rad/s) for one control period of [`Self::substeps`] physics steps.
    pub fn control_step(&mut self, targets: &[f64; NUM_JOINTS]) {
        self.sim.set_joint_velocity_targets(targets);
        for _ in 0..self.substeps() {
            self.sim.step();
        }
    }

    /// The hand and its world.
    pub fn sim(&self) -> &HandSim {
        &self.sim
    }

    /// The hand and its world, mutable.
    pub fn sim_mut(&mut self) -> &mut HandSim {
        &mut self.sim
    }

    /// The sphere's centre in the world, m.
    pub fn sphere_center(&self) -> Point3<f64> {
        let t = self.sim.world().bodies[self.sphere].translation();
        Point3::new(t.x as f64, t.y as f64, t.z as f64)
    }

    /// Each fingertip ball's surface distance to the sphere's, m, thumb first (negative when
    /// they overlap).
    pub fn tip_gaps(&self) -> [f64; 5] {
        let c = self.sphere_center();
        let r = SPHERE_RADIUS + self.sim.hand().spec().tip_radius;
        self.sim
            .hand()
            .fingertips_world(self.sim.world())
            .map(|p| (p - c).norm() - r)
    }

    /// How many fingertip balls touch the sphere: their surfaces within 1 mm of it.
    pub fn tips_in_contact(&self) -> usize {
        self.tip_gaps().iter().filter(|&&g| g <= 1e-3).count()
    }

    /// Deepest fingertip-ball penetration into the sphere, m (0 when none overlaps).
    pub fn max_tip_penetration(&self) -> f64 {
        self.tip_gaps().iter().fold(0.0, |m, &g| m.max(-g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchor_spec_is_valid_and_mirrors_the_mujoco_frames() {
        let spec = spec();
        spec.validate().unwrap();
        // index knuckle: MuJoCo palm (0.030, 0, 0.045) -> (0.030, 0.045, 0)
        assert_eq!(spec.index.knuckle, [0.030, 0.045, 0.0]);
        // palm side faces the floor, fingers run along world -Y
        let p = palm_pose();
        assert!((p * Vector3::z() + Vector3::z()).norm() < 1e-12);
        assert!((p * Vector3::y() + Vector3::y()).norm() < 1e-12);
        // the palm underside sits 0.5 mm into the top of the sphere
        let underside = p.translation.vector.z - spec.palm.half_extents[2];
        assert!((underside - (2.0 * SPHERE_RADIUS - 0.0005)).abs() < 1e-9);
    }

    #[test]
    fn closing_puts_every_fingertip_on_the_sphere() {
        let scene = AnchorScene::closed(SimConfig::default()).unwrap();
        assert!(scene.sim().is_finite());
        assert_eq!(scene.tips_in_contact(), 5, "tips touching after closing");
        assert!(
            scene.max_tip_penetration() < 1e-3,
            "penetration {} m",
            scene.max_tip_penetration()
        );
    }

    #[test]
    fn the_free_swing_keeps_its_energy_and_its_motors_stay_off() {
        let swing = free_swing(&SimConfig::default()).unwrap();
        // MuJoCo's implicitfast at 1/120 s loses 0.0024% over the same swing
        assert!(
            swing.energy_drift_pct.abs() < 0.05,
            "kinetic energy changed {:.4}%",
            swing.energy_drift_pct
        );
        assert!(swing.limit_margin_deg > 1.0, "{swing:?}");
        // the same swing with the motors on (velocity target 0) loses its energy to them
        let mut spec = spec();
        spec.motor.joint_damping = 0.0;
        let config = SimConfig {
            gravity: [0.0; 3],
            ..SimConfig::default()
        };
        let mut sim = HandBuilder::new(spec)
            .palm_pose(palm_pose())
            .config(config)
            .build()
            .unwrap();
        let limits = *sim.hand().joint_limits();
        sim.set_joint_angles(&limits.map(|[lo, hi]| 0.5 * (lo + hi)))
            .set_joint_velocities(&std::array::from_fn(swing_velocity));
        sim.step();
        let start = sim.kinetic_energy();
        for _ in 0..30 {
            sim.step();
        }
        assert!(
            sim.kinetic_energy() < 0.5 * start,
            "motors on: {} of {start} J left",
            sim.kinetic_energy()
        );
    }
}
