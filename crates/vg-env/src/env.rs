//! [`GraspEnv`]: one hand, one object, one reference motion.
//!
//! # Scene
//! The palm is fixed with its palmar side facing down (world `-Z`), so gravity pulls a held
//! object out of the hand. During an episode the object is held still by a support (it is a
//! fixed body), placed where the reference grasp closes: the centroid of the reference
//! fingertips at the reference's most flexed frame, pushed out along the palmar normal if it
//! would overlap the palm. A floating object was tried first: the closing fingers pushed it out
//! of the hand before they could hold it. The hold test ([`GraspEnv::hold_test`]) removes the
//! support: the object becomes dynamic under gravity while the hand holds its final pose (by
//! default its controller keeps the episode's last action: see [`HoldGrip`]).
//!
//! # Observation (199 values, `f32`, all in the palm frame; Eq. 4-6)
//! | range | what |
//! |---|---|
//! | 0..45 | positions of the 15 links (thumb..pinky × proximal, middle, distal), m |
//! | 45..105 | their orientations, unit quaternions `w, x, y, z` |
//! | 105..150 | their linear velocities, m/s |
//! | 150..195 | their angular velocities, rad/s |
//! | 195 | phase φ in [0, 1] |
//! | 196 | size factor λ |
//! | 197 | `d^p`: Σ over tips of the tip-surface to object-surface distance, m (Eq. 5) |
//! | 198 | `d^c`: distance from the fingertip centroid to the object's centre of mass, m (Eq. 6) |
//!
//! With `observation = "tips"` (not the paper's; default `paper`) forty more values follow, what
//! a grasp adapting to the object's shape and place needs and Eq. 4 lacks:
//!
//! | range | what |
//! |---|---|
//! | 199..214 | per fingertip (thumb first), the vector from its surface to the nearest point of the object's surface, palm frame, m (pointing back into the tip when it presses in) |
//! | 214..219 | per fingertip, 1 when it was in physical contact during the last step, else 0 |
//! | 219..239 | the tracking error `q_ref[t+1] - q`, rad, per joint |
//!
//! With `observe-object = true` (not the paper's; default off) three more values follow (after
//! the forty above when both are on), the direction of `d^c` that the paper's observation lacks:
//!
//! | range | what |
//! |---|---|
//! | 199..202 | the object's centre of mass minus the fingertip centroid, palm frame, m |
//!
//! With a learned wrist (`[env.wrist] mode = "learned"`, not the paper's) six more values follow
//! (after the three above when both are on):
//!
//! | range | what |
//! |---|---|
//! | +0..+3 | the palm's offset from its start, in the start palm frame, m |
//! | +3..+6 | the object's centre of mass in the palm frame minus where it sits without placement noise, m |
//!
//! # Action
//! 20 joint-velocity targets, rad/s, in [`vg_filter::JOINT_NAMES`] order, clipped to
//! `±max-joint-velocity` (default 4 rad/s). A NaN action is an error. With a learned wrist
//! three more values follow: the palm's translation velocity, m/s, in its start frame, clipped
//! to `±wrist.max-speed`; the palm's offset from its start stays within `±wrist.max-offset` per
//! axis ([`WristConfig`]). With `wrist.follow` they correct a feedforward that moves the palm
//! after the object's observed offset. [`EnvConfig::act_dim`] says how many values an action has, and
//! [`EnvConfig::scale_actions`] maps a policy's `[-1, 1]` outputs onto them.
//!
//! # Episode
//! The reference motion is resampled at the control rate (30 Hz by default; each control step
//! runs `substeps` physics steps). Reset puts the hand at the reference's first frame; step `t`
//! is scored against the reference at time `(t + 1) / control-hz`; the episode is truncated
//! after the last reference frame. It terminates early when the object is lost (farther than
//! `lost-distance` from the palm) and is truncated, flagged `blew_up`, when the physics gives a
//! non-finite state.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rapier3d::parry::query::contact;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
};
use serde::{Deserialize, Serialize};
use vg_filter::{Motion, NUM_JOINTS};
use vg_hand::sim::{isometry, pose, vector3};
use vg_hand::{Hand, HandBuilder, HandSpec, Kinematics, NUM_LINKS, SimConfig, groups};

use crate::EnvError;
use crate::metrics::{Eta, EtaTracker, sim_lcss};
use crate::objects::{ObjectConfig, ObjectKind};
use crate::reward::{RewardConfig, RewardInputs, RewardTerms};

/// Observation length (Eq. 4).
pub const OBS_DIM: usize = 199;
/// Observation length with `observe-object`: Eq. 4 and the object's offset from the fingertip
/// centroid.
pub const OBS_DIM_OBJECT: usize = OBS_DIM + 3;
/// Observation values `observation = "tips"` adds: per-tip vectors to the object's surface (15),
/// per-tip contact flags (5), the tracking error (20).
pub const OBS_DIM_TIPS: usize = 40;
/// Observation values a learned wrist adds: the palm's offset from its start and the object's
/// offset from its nominal place (3 + 3, palm frame, m).
pub const OBS_DIM_WRIST: usize = 6;
/// The longest observation: [`OBS_DIM_OBJECT`] plus [`OBS_DIM_TIPS`] and [`OBS_DIM_WRIST`].
pub const OBS_DIM_MAX: usize = OBS_DIM_OBJECT + OBS_DIM_TIPS + OBS_DIM_WRIST;
/// Joint action length: one velocity target per joint.
pub const ACT_DIM: usize = NUM_JOINTS;
/// Action values of a learned wrist: the palm's translation velocity (m/s, palm frame).
pub const WRIST_DIM: usize = 3;
/// The longest action: [`ACT_DIM`] plus [`WRIST_DIM`].
pub const ACT_DIM_MAX: usize = ACT_DIM + WRIST_DIM;

/// The name of action value `i`: a joint of [`vg_filter::JOINT_NAMES`], then `wrist_x`,
/// `wrist_y`, `wrist_z` (`action_<i>` past those).
pub fn action_name(i: usize) -> String {
    match i.checked_sub(ACT_DIM) {
        None => vg_filter::JOINT_NAMES[i].to_string(),
        Some(k) if k < WRIST_DIM => format!("wrist_{}", ["x", "y", "z"][k]),
        Some(_) => format!("action_{i}"),
    }
}

/// How the palm moves during an episode (`[env.wrist] mode`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum WristMode {
    /// The palm stays where it starts (the paper's setting): the fingers alone reach the
    /// object.
    #[default]
    Fixed,
    /// The policy also drives the palm's translation (three more action values), within
    /// `max-offset` of its start. Not the paper's: a wrist that can follow an object placed off
    /// its nominal position, as D-Grasp actuates the wrist.
    Learned,
}

/// The wrist (`[env.wrist]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct WristConfig {
    /// Fixed or learned. Default `fixed`.
    pub mode: WristMode,
    /// Largest offset of the palm from its start, per axis of the start palm frame, m.
    /// Default 0.01 (twice the evaluation's 5 mm placement noise).
    pub max_offset: f64,
    /// Largest palm speed per axis, m/s: a policy output of ±1 means this. Default 0.05
    /// (1.7 mm per control step at 30 Hz).
    pub max_speed: f64,
    /// A learned wrist's feedforward: each control step the palm also moves toward the
    /// object's offset from its nominal place as the palm sees it (the observation's last three
    /// values, what the policy sees), as fast as `max-speed` allows, and the policy's wrist
    /// action is a correction on top (their sum clipped to `max-speed`). With zero actions (the
    /// no-learning baseline) the palm then follows the object. Default false. Not the paper's.
    pub follow: bool,
}

impl Default for WristConfig {
    fn default() -> Self {
        WristConfig {
            mode: WristMode::Fixed,
            max_offset: 0.01,
            max_speed: 0.05,
            follow: false,
        }
    }
}

impl WristConfig {
    /// Action values this wrist adds: 0 or [`WRIST_DIM`].
    pub fn act_dim(&self) -> usize {
        match self.mode {
            WristMode::Fixed => 0,
            WristMode::Learned => WRIST_DIM,
        }
    }

    /// Observation values it adds: 0 or [`OBS_DIM_WRIST`].
    pub fn obs_dim(&self) -> usize {
        match self.mode {
            WristMode::Fixed => 0,
            WristMode::Learned => OBS_DIM_WRIST,
        }
    }
}

/// Which observation values a policy sees (`[env] observation`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum ObservationSet {
    /// The paper's 199 values (Eq. 4-6).
    #[default]
    Paper,
    /// Not the paper's: the paper's 199 and 40 more (the module docs' table): per fingertip the
    /// vector to the nearest point of the object's surface and whether it touches, and the
    /// tracking error `q_ref[t+1] - q`. Where the paper's observation has only the sums `d^p`
    /// and `d^c`, these say which finger is off the object and in which direction, which a
    /// grasp must know to adapt to a cube's faces or an object placed off its nominal place.
    Tips,
}

/// What the 20 action values mean.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum ActionMode {
    /// The joint-velocity targets themselves, rad/s, clipped to ±`max-joint-velocity` (the
    /// paper's action).
    #[default]
    Velocity,
    /// A correction on top of a reference feedforward: the joint-velocity target is
    /// `(q_ref[t+1] - q_ref[t]) · control_hz + residual_gain · (q_ref[t+1] - q) + a`, with `a`
    /// clipped to ±`max-joint-velocity` and the sum to twice that. A zero action plays the
    /// reference through the physics, so learning starts from imitation and spends its budget
    /// on adapting the grasp to the object.
    Residual,
}

/// How the hand holds the object in the hold test ([`GraspEnv::hold_test`]).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum HoldGrip {
    /// The controller keeps running with the episode's last action: in `residual` mode the
    /// velocity motors keep pressing toward the reference's final pose plus the policy's last
    /// correction (the grip the episode ended with), in `velocity` mode they keep the last
    /// velocity targets. A hand that keeps squeezing, as a person holding something does.
    #[default]
    KeepControl,
    /// Stiff position targets at the measured final angles: a passive hold with no squeeze
    /// beyond what the fingers' deflection under the object's weight brings.
    LockPose,
}

/// Environment settings (`[env]` plus its sections in a run config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Control rate, Hz. Default 30.
    pub control_hz: f64,
    /// Physics steps per control step. Default 1 (dt = 1/30 s at 30 Hz, solved in 4 substeps;
    /// see [`SimConfig::dt`]).
    pub substeps: usize,
    /// Solver iterations (substeps) per physics step. Default: [`SimConfig`]'s (4).
    pub solver_iterations: usize,
    /// PGS sweeps per solver iteration. Default: [`SimConfig`]'s (4; at 2, a fingertip pressing
    /// sideways on the object pushed a joint up to 10° past its limit, 0.5-1.7° at 4, for 3% of
    /// a step).
    pub pgs_iterations: usize,
    /// Contact prediction distance, m. Default: [`SimConfig`]'s (0.006).
    pub prediction_distance: f64,
    /// Soft-CCD prediction distance of the finger links, m. Default: [`SimConfig`]'s (0.03; a
    /// finger closing at full speed sank 6-9 mm into a fixed sphere without it, 1-1.8 mm with
    /// it).
    pub soft_ccd_prediction: f64,
    /// Penetration the contact solver leaves uncorrected, m. Default 0.0005 (rapier's 5 mm
    /// default is most of a fingertip's radius at hand scale).
    pub allowed_penetration: f64,
    /// Natural frequency of the soft contact constraints between moving bodies, Hz. Default:
    /// [`SimConfig`]'s (240).
    pub contact_frequency: f64,
    /// Natural frequency of contacts with fixed bodies (the object on its support during an
    /// episode, the palm), Hz. Default: [`SimConfig`]'s (60).
    pub static_contact_frequency: f64,
    /// Solve friction in every PGS sweep of a substep, not only in the stabilisation sweep
    /// after them. Default: [`SimConfig`]'s (true; with it off a held object slid out of the
    /// grip under its own weight).
    pub friction_in_bias_pass: bool,
    /// Solver iterations and PGS sweeps during the hold test ([`GraspEnv::hold_test`]), when
    /// they are to differ from the training settings. Default: unset, the hold is measured at
    /// `solver-iterations` and `pgs-iterations`, the settings the policy was trained with.
    ///
    /// A converged solver holds more than the policy's own physics does (a policy trained at
    /// dt 1/30 held in 5 of 10 at 4 x 4 and in 10 of 10 at 8 x 4), so a hold measured at other
    /// settings is named as such wherever it is reported ([`HoldResult::solver`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold_solver: Option<[usize; 2]>,
    /// How the hand holds during the hold test. Default `keep-control`.
    pub hold_grip: HoldGrip,
    /// Length of a hold phase inside each episode, s (not the paper's; default 0, none). After
    /// the reference's last frame the support is removed, and the episode goes on this long
    /// with the policy still acting, its reward adding the hold term `w-hold · r^h`
    /// ([`crate::reward`]): training sees the hold, where without it only the separate hold
    /// test does. The hold test after such an episode continues the same hold (from the same
    /// release) up to its length, so the hold is judged from where the support was removed.
    pub hold_phase: f64,
    /// Largest joint-velocity action, rad/s. Default 4. In `residual` mode this bounds the
    /// policy's correction; the feedforward is added on top (see [`ActionMode`]).
    pub max_joint_velocity: f64,
    /// What an action means. Default `velocity` (the paper's: the action is the joint-velocity
    /// target).
    pub action_mode: ActionMode,
    /// Gain of the reference feedback in `residual` mode, 1/s. Default 10.
    pub residual_gain: f64,
    /// A fingertip is *near* the object when its surface is within this distance, m. Default
    /// 0.002. The reward's contact (Eq. 14-15) is this proximity, a shaping signal; the metrics
    /// (η, the grasp rate, [`StepInfo::tip_contact`]) use physical contact instead.
    pub contact_tolerance: f64,
    /// Which observation values the policy sees. Default `paper` (Eq. 4-6, 199 values).
    pub observation: ObservationSet,
    /// Append the object's offset from the fingertip centroid (3 values, palm frame) to the
    /// observation: [`OBS_DIM_OBJECT`] values instead of the paper's [`OBS_DIM`]. Default false.
    pub observe_object: bool,
    /// The wrist: fixed (the paper's) or learned. Default fixed.
    pub wrist: WristConfig,
    /// The object is lost beyond this distance from the palm centre, m. Default 0.3.
    pub lost_distance: f64,
    /// Sim (Eq. 18) match threshold on the L2 norm of joint-angle differences, radians.
    /// Default 0.5 (the paper's `d_min`).
    pub sim_d_min: f64,
    /// Objects sampled at reset.
    pub object: ObjectConfig,
    /// Reward weights and scales.
    pub reward: RewardConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            control_hz: 30.0,
            substeps: 1,
            solver_iterations: SimConfig::default().solver_iterations,
            pgs_iterations: SimConfig::default().pgs_iterations,
            prediction_distance: SimConfig::default().prediction_distance,
            soft_ccd_prediction: SimConfig::default().soft_ccd_prediction,
            allowed_penetration: 0.0005,
            contact_frequency: SimConfig::default().contact_frequency,
            static_contact_frequency: SimConfig::default().static_contact_frequency,
            friction_in_bias_pass: SimConfig::default().friction_in_bias_pass,
            hold_solver: None,
            hold_grip: HoldGrip::KeepControl,
            hold_phase: 0.0,
            max_joint_velocity: 4.0,
            action_mode: ActionMode::Velocity,
            residual_gain: 10.0,
            contact_tolerance: 0.002,
            observation: ObservationSet::Paper,
            observe_object: false,
            wrist: WristConfig::default(),
            lost_distance: 0.3,
            sim_d_min: 0.5,
            object: ObjectConfig::default(),
            reward: RewardConfig::default(),
        }
    }
}

impl EnvConfig {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), EnvError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(EnvError::Config(format!(
                    "env.{name}: must be > 0, got {v}"
                )))
            }
        };
        pos("control-hz", self.control_hz)?;
        pos("max-joint-velocity", self.max_joint_velocity)?;
        if !(self.residual_gain >= 0.0 && self.residual_gain.is_finite()) {
            return Err(EnvError::Config(format!(
                "residual-gain: must be finite and at least 0, got {}",
                self.residual_gain
            )));
        }
        pos("contact-tolerance", self.contact_tolerance)?;
        pos("lost-distance", self.lost_distance)?;
        pos("allowed-penetration", self.allowed_penetration)?;
        pos("contact-frequency", self.contact_frequency)?;
        pos("static-contact-frequency", self.static_contact_frequency)?;
        pos("sim-d-min", self.sim_d_min)?;
        if !(self.hold_phase.is_finite() && self.hold_phase >= 0.0) {
            return Err(EnvError::Config(format!(
                "env.hold-phase: must be finite and at least 0 s, got {}",
                self.hold_phase
            )));
        }
        pos("wrist.max-offset", self.wrist.max_offset)?;
        pos("wrist.max-speed", self.wrist.max_speed)?;
        if self.wrist.follow && self.wrist.mode != WristMode::Learned {
            return Err(EnvError::Config(
                "env.wrist.follow: the palm follows the object only with mode = \"learned\"".into(),
            ));
        }
        if self.substeps == 0 {
            return Err(EnvError::Config("env.substeps: must be at least 1".into()));
        }
        if let Some(h) = self.hold_solver
            && h.contains(&0)
        {
            return Err(EnvError::Config(format!(
                "env.hold-solver: both counts must be at least 1, got {h:?}"
            )));
        }
        self.sim_config().validate().map_err(|e| match e {
            vg_hand::HandError::InvalidSpec { field, reason } => {
                EnvError::Config(format!("env.{field}: {reason}"))
            }
            other => EnvError::Config(format!("env: {other}")),
        })?;
        self.object.validate()?;
        self.reward.validate()?;
        Ok(())
    }

    /// The observation's length: [`OBS_DIM`], or [`OBS_DIM_OBJECT`] with `observe-object`,
    /// plus [`OBS_DIM_TIPS`] with `observation = "tips"` and [`OBS_DIM_WRIST`] with a learned
    /// wrist.
    pub fn obs_dim(&self) -> usize {
        let base = if self.observe_object {
            OBS_DIM_OBJECT
        } else {
            OBS_DIM
        };
        let tips = match self.observation {
            ObservationSet::Paper => 0,
            ObservationSet::Tips => OBS_DIM_TIPS,
        };
        base + tips + self.wrist.obs_dim()
    }

    /// The action's length: [`ACT_DIM`], plus [`WRIST_DIM`] with a learned wrist.
    pub fn act_dim(&self) -> usize {
        ACT_DIM + self.wrist.act_dim()
    }

    /// Maps policy outputs in `[-1, 1]` (clipped there) onto actions in the environment's units:
    /// joint values times `max-joint-velocity` (rad/s), wrist values times `wrist.max-speed`
    /// (m/s). `unit` and `out` hold whole actions of [`EnvConfig::act_dim`] values each. This is
    /// the one scaling training and evaluation both use.
    pub fn scale_actions(&self, unit: &[f32], out: &mut [f32]) {
        let scale = self.unit_scale();
        for (k, (o, &u)) in out.iter_mut().zip(unit).enumerate() {
            *o = scale(k, u);
        }
    }

    /// [`EnvConfig::scale_actions`] into `f64` for [`GraspEnv::step`]: the same `f32` values,
    /// widened, as the pool widens them, so one policy output gives one action either way.
    pub fn scale_action(&self, unit: &[f32], out: &mut [f64]) {
        let scale = self.unit_scale();
        for (k, (o, &u)) in out.iter_mut().zip(unit).enumerate() {
            *o = f64::from(scale(k, u));
        }
    }

    /// Value `k` of a batch of `[-1, 1]` outputs in the environment's units (`f32`).
    fn unit_scale(&self) -> impl Fn(usize, f32) -> f32 {
        let n = self.act_dim();
        let (joint, wrist) = (self.max_joint_velocity as f32, self.wrist.max_speed as f32);
        move |k, u| u.clamp(-1.0, 1.0) * if k % n < ACT_DIM { joint } else { wrist }
    }

    /// Control steps of the hold phase: `hold-phase` seconds at the control rate.
    pub fn hold_phase_steps(&self) -> usize {
        (self.hold_phase * self.control_hz).round() as usize
    }

    /// Physics time step, s: `1 / (control-hz · substeps)`.
    pub fn dt(&self) -> f64 {
        1.0 / (self.control_hz * self.substeps as f64)
    }

    fn sim_config(&self) -> SimConfig {
        SimConfig {
            dt: self.dt(),
            solver_iterations: self.solver_iterations,
            pgs_iterations: self.pgs_iterations,
            prediction_distance: self.prediction_distance,
            soft_ccd_prediction: self.soft_ccd_prediction,
            contact_frequency: self.contact_frequency,
            static_contact_frequency: self.static_contact_frequency,
            friction_in_bias_pass: self.friction_in_bias_pass,
            ..SimConfig::default()
        }
    }
}

/// What one step measured, beside the reward.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StepInfo {
    /// Every reward term.
    pub reward: RewardTerms,
    /// Which fingertips are in physical contact with the object: the narrow phase reports a
    /// contact pair between the tip and the object with a positive normal impulse during this
    /// control step (with several physics steps per control step, in any of them: "all five at
    /// once" then means within one control step). Reset has stepped nothing, so its tips are
    /// never in contact.
    pub tip_contact: [bool; 5],
    /// Which fingertips are within `contact-tolerance` of the object's surface (the reward's
    /// contact; a tip can be near without pressing).
    pub tip_near: [bool; 5],
    /// Deepest penetration of any hand collider into the object this step, m (≥ 0).
    pub penetration: f64,
    /// Set on the step that ends an episode.
    pub episode: Option<EpisodeInfo>,
}

/// Summary of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeInfo {
    /// Sum of rewards.
    pub episode_return: f64,
    /// Steps taken.
    pub length: usize,
    /// Sim(X, Y) of Eq. 18, a fraction.
    pub sim: f64,
    /// η of Eq. 19, at the first step with all five fingertips in contact; `None` when there
    /// was no such step: no grasp, and no η.
    pub eta: Option<Eta>,
    /// Steps each fingertip spent in physical contact with the object.
    pub tip_contact_steps: [usize; 5],
    /// First step each fingertip was in physical contact with the object (thumb first, numbered
    /// as [`EpisodeInfo::all_tips_step`]); `None` for a tip that never was. η is read when the
    /// last of them has arrived, so their spread is how long the first have been pressing,
    /// or sliding, by then.
    pub tip_first_contact_step: [Option<usize>; 5],
    /// First step with all five tips in contact.
    pub all_tips_step: Option<usize>,
    /// Deepest penetration over the episode, mm.
    pub max_penetration_mm: f64,
    /// Largest joint-limit violation over the episode, degrees.
    pub max_limit_violation_deg: f64,
    /// The palm's offset from its start at the episode's end, in the start palm frame, mm (zero
    /// with a fixed wrist).
    pub wrist_offset_mm: [f64; 3],
    /// The object left the hand (terminated).
    pub object_lost: bool,
    /// The physics blew up (truncated, flagged).
    pub blew_up: bool,
    /// The object.
    pub object: ObjectKind,
    /// Its size factor.
    pub lambda: f64,
}

/// The result of [`GraspEnv::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<'a> {
    /// The observation after the step (the final one when the episode ended), `obs_dim()`
    /// values.
    pub obs: &'a [f32],
    /// The reward.
    pub reward: f64,
    /// The task ended (object lost).
    pub terminated: bool,
    /// The time limit (the end of the reference) or a physics blow-up.
    pub truncated: bool,
    /// Details.
    pub info: &'a StepInfo,
}

/// How long the hold test runs, s.
pub const HOLD_SECONDS: f64 = 2.0;
/// The hold test passes when the object ends within this distance of where it was relative to
/// the palm, m.
pub const HOLD_MAX_DISPLACEMENT: f64 = 0.005;
/// ... and moves slower than this at the end, m/s.
pub const HOLD_MAX_SPEED: f64 = 0.01;

/// The outcome of the hold test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldResult {
    /// How far the object's centre moved relative to the palm while the hand held it under
    /// gravity, m (infinite when the physics blew up).
    pub displacement: f64,
    /// The object's speed relative to the palm at the end, m/s.
    pub speed: f64,
    /// `displacement < HOLD_MAX_DISPLACEMENT` and `speed < HOLD_MAX_SPEED`.
    pub success: bool,
    /// The `[solver-iterations, pgs-iterations]` it was measured at.
    pub solver: [usize; 2],
    /// True when that is the training settings (no `hold-solver` override).
    pub at_training_solver: bool,
    /// Its length, s.
    pub seconds: f64,
}

impl HoldResult {
    /// The pass rule: within [`HOLD_MAX_DISPLACEMENT`] of its start relative to the palm and
    /// slower than [`HOLD_MAX_SPEED`].
    pub fn passes(displacement: f64, speed: f64) -> bool {
        displacement < HOLD_MAX_DISPLACEMENT && speed < HOLD_MAX_SPEED
    }
}

/// The reference motion at the control rate, with everything the reward needs precomputed.
#[derive(Debug, Clone)]
struct Reference {
    /// Joint angles per control step, radians.
    angles: Vec<[f64; NUM_JOINTS]>,
    /// Link orientations per control step.
    rotations: Vec<[UnitQuaternion<f64>; NUM_LINKS]>,
    /// Link angular velocities per control step, rad/s.
    angvel: Vec<[Vector3<f64>; NUM_LINKS]>,
    /// Fingertips per control step, palm frame.
    tips: Vec<[Point3<f64>; 5]>,
    /// Centroid of the fingertips at the most flexed frame, palm frame.
    grasp_centroid: Point3<f64>,
}

impl Reference {
    fn new(motion: &Motion, kin: &Kinematics, control_hz: f64) -> Result<Self, EnvError> {
        let duration = (motion.len() - 1) as f64 / motion.fps;
        let k = (duration * control_hz + 1e-9).floor() as usize + 1;
        if k < 2 {
            return Err(EnvError::Config(format!(
                "reference: {} frames at {} fps are shorter than one control step at {control_hz} Hz",
                motion.len(),
                motion.fps
            )));
        }
        let angles: Vec<[f64; NUM_JOINTS]> = (0..k)
            .map(|i| {
                let x = i as f64 / control_hz * motion.fps;
                let a = (x.floor() as usize).min(motion.len() - 1);
                let b = (a + 1).min(motion.len() - 1);
                let s = x - a as f64;
                std::array::from_fn(|j| {
                    (motion.frames[a][j] + s * (motion.frames[b][j] - motion.frames[a][j]))
                        .to_radians()
                })
            })
            .collect();
        let poses: Vec<_> = angles.iter().map(|a| kin.forward(a)).collect();
        let rotations = poses.iter().map(|p| p.links.map(|l| l.rotation)).collect();
        let tips = poses.iter().map(|p| p.fingertips).collect();
        let dt = 1.0 / control_hz;
        let angvel = (0..k)
            .map(|i| {
                let (a, b) = if i == 0 { (0, 1) } else { (i - 1, i) };
                kin.link_velocities(&angles[a], &angles[b], dt)
                    .map(|v| v.angular)
            })
            .collect();
        let grasp = grasp_frame(&angles);
        let grasp_centroid = poses[grasp].fingertip_centroid();
        Ok(Reference {
            angles,
            rotations,
            angvel,
            tips,
            grasp_centroid,
        })
    }

    fn steps(&self) -> usize {
        self.angles.len() - 1
    }
}

/// A variant of the reference motion adapted to one object shape and size (`vgrasp adapt
/// --sizes --shapes`): with variants, each episode plays the reference blended for its object's
/// size from the variants of its shape ([`GraspEnv::with_size_variants`]). Not the paper's,
/// which plays one reference at every size and shape.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeVariant {
    /// The shape it was adapted to (a primitive; a mesh episode plays the sphere's variants).
    pub kind: ObjectKind,
    /// The object size it was adapted to, m: λ times the base size (a sphere's diameter, a
    /// cube's edge, a cylinder's diameter).
    pub size: f64,
    /// The motion, degrees: the same frame rate and number of frames as the reference's.
    pub motion: Motion,
}

/// The variants of a reference, ready to blend: per shape, sorted by size, each with the same
/// frames.
#[derive(Debug, Clone)]
struct Variants {
    /// The shapes with variants, each with its sizes (m, strictly increasing) and their motions
    /// (degrees).
    shapes: Vec<(ObjectKind, Vec<f64>, Vec<Motion>)>,
    kin: Kinematics,
    /// The reference itself, for an object whose shape has no variants and no sphere's either.
    base: Reference,
    /// The shape and size the current `GraspEnv::reference` was blended for, m.
    current: Option<(ObjectKind, f64)>,
}

impl Variants {
    fn new(
        reference: &Motion,
        variants: &[SizeVariant],
        kin: &Kinematics,
        base: &Reference,
    ) -> Result<Option<Self>, EnvError> {
        if variants.is_empty() {
            return Ok(None);
        }
        let mut v: Vec<&SizeVariant> = variants.iter().collect();
        for (i, x) in v.iter().enumerate() {
            if !(x.size.is_finite() && x.size > 0.0) {
                return Err(EnvError::Config(format!(
                    "reference size variant {i}: size must be > 0 m, got {}",
                    x.size
                )));
            }
            if x.motion.fps != reference.fps || x.motion.len() != reference.len() {
                return Err(EnvError::Config(format!(
                    "reference size variant {i} ({} m): {} frames at {} fps, where the reference \
                     has {} at {} fps (variants must share the reference's frames)",
                    x.size,
                    x.motion.len(),
                    x.motion.fps,
                    reference.len(),
                    reference.fps
                )));
            }
        }
        if let Some((i, x)) = v
            .iter()
            .enumerate()
            .find(|(_, x)| x.kind == ObjectKind::Mesh)
        {
            return Err(EnvError::Config(format!(
                "reference size variant {i} ({} m): adapted to a mesh, where variants are for \
                 a sphere, a cube or a cylinder",
                x.size
            )));
        }
        v.sort_by(|a, b| {
            (a.kind as u8, a.size)
                .partial_cmp(&(b.kind as u8, b.size))
                .expect("finite sizes")
        });
        if let Some(w) = v
            .windows(2)
            .find(|w| w[0].kind == w[1].kind && w[0].size == w[1].size)
        {
            return Err(EnvError::Config(format!(
                "reference size variants: two are for the same {} size, {} m",
                w[0].kind.name(),
                w[0].size
            )));
        }
        let mut shapes: Vec<(ObjectKind, Vec<f64>, Vec<Motion>)> = Vec::new();
        for x in v {
            match shapes.last_mut() {
                Some((k, sizes, motions)) if *k == x.kind => {
                    sizes.push(x.size);
                    motions.push(x.motion.clone());
                }
                _ => shapes.push((x.kind, vec![x.size], vec![x.motion.clone()])),
            }
        }
        Ok(Some(Variants {
            shapes,
            kin: kin.clone(),
            base: base.clone(),
            current: None,
        }))
    }

    /// The shape whose variants an object of `kind` plays: its own, else the sphere's; `None`
    /// when neither has any (the reference itself plays).
    fn shape_for(&self, kind: ObjectKind) -> Option<ObjectKind> {
        [kind, ObjectKind::Sphere]
            .into_iter()
            .find(|k| self.shapes.iter().any(|(s, _, _)| s == k))
    }

    /// The motion for an object of `kind` and `size` m (`kind` as [`Variants::shape_for`]
    /// picks it): the two variants around it blended linearly frame by frame and joint by
    /// joint, clamped to the smallest and largest (no extrapolation).
    fn blend(&self, kind: ObjectKind, size: f64) -> Motion {
        let (_, sizes, motions) = self
            .shapes
            .iter()
            .find(|(k, _, _)| *k == kind)
            .expect("a shape with variants");
        let s = sizes.as_slice();
        let n = s.len();
        if n == 1 {
            return motions[0].clone();
        }
        let x = size.clamp(s[0], s[n - 1]);
        // the first variant above x, within 1..n
        let i = s.partition_point(|&v| v <= x).clamp(1, n - 1);
        let (a, b) = (&motions[i - 1], &motions[i]);
        let w = (x - s[i - 1]) / (s[i] - s[i - 1]);
        let frames = a
            .frames
            .iter()
            .zip(&b.frames)
            .map(|(fa, fb)| std::array::from_fn(|j| fa[j] + w * (fb[j] - fa[j])))
            .collect();
        Motion { fps: a.fps, frames }
    }
}

fn flexion(a: &[f64; NUM_JOINTS]) -> f64 {
    (0..NUM_JOINTS).filter(|j| j % 4 != 1).map(|j| a[j]).sum()
}

/// A reference's grasp frame, where the environment places the object (at the fingertips'
/// centroid of this frame): the most flexed one, by the sum of every angle but the knuckles'
/// abduction (the last of equal ones; the last frame when there are none).
pub fn grasp_frame(frames: &[[f64; NUM_JOINTS]]) -> usize {
    (0..frames.len())
        .max_by(|&a, &b| flexion(&frames[a]).total_cmp(&flexion(&frames[b])))
        .unwrap_or(frames.len().saturating_sub(1))
}

struct Scene {
    world: PhysicsWorld,
    hand: Hand,
    object: RigidBodyHandle,
    object_collider: ColliderHandle,
}

impl Scene {
    /// One physics step; false when it panicked. A state gone non-finite inside rapier's
    /// solver can trip its own assertions (a motor bound of NaN) before any check outside sees
    /// it: that is a blow-up, and the world is not to be stepped again.
    fn step_world(&mut self) -> bool {
        let world = &mut self.world;
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| world.step())).is_ok()
    }

    /// Which tips the last physics step's solver pushed against the object: the narrow phase
    /// holds a contact pair between the tip ball and the object whose normal impulse is
    /// positive. Proximity alone (a pair within the prediction distance the solver never had to
    /// push apart) does not count.
    fn tips_in_contact(&self) -> [bool; 5] {
        let tips = self.hand.tip_colliders();
        std::array::from_fn(|i| {
            self.world
                .contact_pair(tips[i], self.object_collider)
                .is_some_and(|p| p.total_impulse_magnitude() > 0.0)
        })
    }

    /// The palm's pose (its rigid body: fixed today, but the hold is judged relative to it).
    fn palm(&self) -> Isometry3<f64> {
        isometry(self.world.bodies[self.hand.palm_body()].position())
    }

    /// The object's centre of mass in the palm frame, m.
    fn object_in_palm(&self) -> Vector3<f64> {
        let com = Point3::from(vector3(self.world.bodies[self.object].translation()));
        self.palm().inverse_transform_point(&com).coords
    }

    /// The object's velocity relative to the palm, palm frame, m/s.
    fn object_velocity_in_palm(&self) -> Vector3<f64> {
        let o = &self.world.bodies[self.object];
        let p = &self.world.bodies[self.hand.palm_body()];
        let r = vector3(o.translation()) - vector3(p.translation());
        // the palm's point under the object moves at v_palm + ω_palm × r
        let rel = vector3(o.linvel()) - vector3(p.linvel()) - vector3(p.angvel()).cross(&r);
        self.palm().inverse_transform_vector(&rel)
    }
}

/// One grasping environment. Gymnasium semantics: [`GraspEnv::reset`] then [`GraspEnv::step`]
/// until `terminated` or `truncated`.
pub struct GraspEnv {
    cfg: EnvConfig,
    spec: HandSpec,
    reference: Reference,
    /// The reference's size variants, when it has them: `reference` is blended from them for
    /// each episode's object size.
    variants: Option<Variants>,
    palm_pose: Isometry3<f64>,
    rng: rand_pcg::Pcg64Mcg,
    scene: Option<Scene>,
    kind: ObjectKind,
    lambda: f64,
    /// The mesh of the kind `mesh`, when the settings name one.
    mesh: Option<MeshBody>,
    /// This episode's object placement offset (palm frame, m).
    offset: Vector3<f64>,
    /// Where the object's centre sits without the offset (palm frame, m).
    nominal: Point3<f64>,
    /// The palm's offset from its start, in the start palm frame, m (zero with a fixed wrist).
    wrist: Vector3<f64>,
    /// The object's offset from its nominal place as the palm saw it at the last observation,
    /// m (the palm only translates, so along the start palm frame's axes).
    seen: Vector3<f64>,
    /// In the hold phase: where the object was in the palm frame when its support was removed.
    release: Option<Vector3<f64>>,
    /// A physics step panicked this episode (the world is not to be stepped again).
    panicked: bool,
    t: usize,
    /// The last step's action, for the hold test's `keep-control` grip.
    last_action: [f64; ACT_DIM],
    /// Room for the longest observation; the first `cfg.obs_dim()` are in use.
    obs: [f32; OBS_DIM_MAX],
    info: StepInfo,
    // episode accumulators
    ret: f64,
    sim_angles: Vec<[f64; NUM_JOINTS]>,
    eta: EtaTracker,
    tip_steps: [usize; 5],
    /// [`EpisodeInfo::tip_first_contact_step`] so far.
    tip_first: [Option<usize>; 5],
    max_pen: f64,
    max_limit: f64,
    done: bool,
}

impl GraspEnv {
    /// An environment for `reference` (degrees) on the hand `spec`.
    pub fn new(cfg: EnvConfig, spec: HandSpec, reference: &Motion) -> Result<Self, EnvError> {
        Self::with_size_variants(cfg, spec, reference, &[])
    }

    /// An environment for `reference` with variants of it adapted to object sizes (not the
    /// paper's): each reset blends the two variants around its object's size (λ times the base
    /// size) linearly, joint by joint, clamped to the smallest and the largest, and the episode
    /// plays that blend: the feedforward, the reward's reference terms, Sim and the object's
    /// placement (the blend's grasp) all follow it. The variants blended are those of the
    /// episode's shape; a shape with none (a mesh) plays the sphere's, and with no sphere's
    /// either, `reference` itself. `reference` itself is played where `variants` is empty.
    /// Every variant must have the reference's frames and rate.
    pub fn with_size_variants(
        cfg: EnvConfig,
        spec: HandSpec,
        reference: &Motion,
        variants: &[SizeVariant],
    ) -> Result<Self, EnvError> {
        cfg.validate()?;
        let kin = Kinematics::new(&spec).map_err(|e| EnvError::Config(format!("hand: {e}")))?;
        let base = Reference::new(reference, &kin, cfg.control_hz)?;
        let variants = Variants::new(reference, variants, &kin, &base)?;
        let reference = base;
        // palmar side down: rotate half a turn about X
        let palm_pose = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let n = reference.steps() + 1;
        let mesh = match &cfg.object.mesh {
            Some(m) => Some(MeshBody::new(
                vg_mesh::ObjectMesh::load(m)
                    .map_err(|e| EnvError::Config(format!("object.mesh: {e}")))?,
            )),
            None => None,
        };
        Ok(GraspEnv {
            mesh,
            kind: cfg.object.kinds[0],
            lambda: cfg.object.lambda_range[0],
            offset: Vector3::zeros(),
            nominal: Point3::origin(),
            wrist: Vector3::zeros(),
            seen: Vector3::zeros(),
            release: None,
            panicked: false,
            cfg,
            spec,
            reference,
            variants,
            palm_pose,
            rng: rand_pcg::Pcg64Mcg::seed_from_u64(0),
            scene: None,
            t: 0,
            last_action: [0.0; ACT_DIM],
            obs: [0.0; OBS_DIM_MAX],
            info: StepInfo::default(),
            ret: 0.0,
            sim_angles: Vec::with_capacity(n),
            eta: EtaTracker::default(),
            tip_steps: [0; 5],
            tip_first: [None; 5],
            max_pen: 0.0,
            max_limit: 0.0,
            done: true,
        })
    }

    /// Control steps per episode: the reference's, plus the hold phase's
    /// ([`EnvConfig::hold_phase_steps`]).
    pub fn episode_steps(&self) -> usize {
        self.reference.steps() + self.cfg.hold_phase_steps()
    }

    /// The settings.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The current object and size factor.
    pub fn object(&self) -> (ObjectKind, f64) {
        (self.kind, self.lambda)
    }

    /// Fixes the next resets' object and λ (evaluation): narrows the sampled set to one case.
    pub fn set_object(&mut self, kind: ObjectKind, lambda: f64) -> Result<&mut Self, EnvError> {
        if !(lambda.is_finite() && lambda > 0.0) {
            return Err(EnvError::Config(format!(
                "lambda: must be > 0, got {lambda}"
            )));
        }
        self.cfg.object.kinds = vec![kind];
        self.cfg.object.lambda_range = [lambda, lambda];
        Ok(self)
    }

    /// Starts an episode. `Some(seed)` re-seeds the environment's generator; `None` continues it.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        if let Some(s) = seed {
            self.rng = rand_pcg::Pcg64Mcg::seed_from_u64(s);
        }
        let o = &self.cfg.object;
        self.kind = o.kinds[self.rng.random_range(0..o.kinds.len())];
        let [lo, hi] = o.lambda_range;
        self.lambda = if hi > lo {
            self.rng.random_range(lo..hi)
        } else {
            lo
        };
        self.blend_reference();
        let o = &self.cfg.object;
        let n = o.position_noise;
        self.offset = if n > 0.0 {
            Vector3::from_fn(|_, _| self.rng.random_range(-n..=n))
        } else {
            Vector3::zeros()
        };
        self.nominal = self.object_centre(Vector3::zeros());
        self.wrist = Vector3::zeros();
        self.release = None;
        self.panicked = false;
        self.scene = Some(self.build_scene());
        self.t = 0;
        self.last_action = [0.0; ACT_DIM];
        self.ret = 0.0;
        self.sim_angles.clear();
        self.eta = EtaTracker::default();
        self.tip_steps = [0; 5];
        self.tip_first = [None; 5];
        self.max_pen = 0.0;
        self.max_limit = 0.0;
        self.done = false;
        let measured = self.measure();
        self.info = StepInfo {
            tip_near: measured.tip_near,
            ..StepInfo::default()
        };
        self.write_obs(&measured);
        &self.obs[..self.cfg.obs_dim()]
    }

    /// With size variants, makes `reference` the blend for this episode's object shape and
    /// size (the base reference when neither its shape nor the sphere has variants).
    fn blend_reference(&mut self) {
        let size = self.object_size();
        let Some(v) = self.variants.as_mut() else {
            return;
        };
        let Some(kind) = v.shape_for(self.kind) else {
            if v.current.is_some() {
                self.reference = v.base.clone();
                v.current = None;
            }
            return;
        };
        if v.current == Some((kind, size)) {
            return;
        }
        let motion = v.blend(kind, size);
        self.reference = Reference::new(&motion, &v.kin, self.cfg.control_hz)
            .expect("the variants were checked to share the reference's frames");
        v.current = Some((kind, size));
    }

    /// The reference motion this episode plays, degrees at the control rate: the reference,
    /// or its blend for the object's size when it has size variants.
    pub fn episode_reference(&self) -> Vec<[f64; NUM_JOINTS]> {
        self.reference
            .angles
            .iter()
            .map(|a| a.map(f64::to_degrees))
            .collect()
    }

    /// The object's size at λ = 1, m: the base size, or the mesh's largest extent.
    fn base_size(&self) -> f64 {
        match self.episode_mesh() {
            Some(m) => m.size,
            None => self.cfg.object.base_size,
        }
    }

    fn object_size(&self) -> f64 {
        self.lambda * self.base_size()
    }

    /// The mesh, when this episode's object is it.
    fn episode_mesh(&self) -> Option<&std::sync::Arc<vg_mesh::ObjectMesh>> {
        match self.kind {
            ObjectKind::Mesh => self.mesh.as_ref().map(|b| &b.mesh),
            _ => None,
        }
    }

    /// Half extents of the object's bounding box in its own frame, m.
    fn object_half_extents(&self) -> [f64; 3] {
        match self.episode_mesh() {
            Some(m) => {
                let (lo, hi) = m.bounds;
                std::array::from_fn(|i| 0.5 * self.lambda * (hi[i] - lo[i]))
            }
            None => self.cfg.object.half_extents(self.kind, self.object_size()),
        }
    }

    /// Where the object's centre goes for a placement offset (palm frame, m): the reference
    /// grasp's fingertip centroid (or the configured `object.centre`) plus the offset, pushed
    /// out along the palmar normal if the object would overlap the palm.
    fn object_centre(&self, offset: Vector3<f64>) -> Point3<f64> {
        let base = self
            .cfg
            .object
            .centre
            .map_or(self.reference.grasp_centroid, Point3::from);
        let c = base + offset;
        Point3::new(c.x, c.y, c.z.max(self.min_object_z()))
    }

    /// The lowest the object's centre may sit along the palmar normal (palm frame, m): its
    /// half height and 2 mm above the palm's face.
    fn min_object_z(&self) -> f64 {
        let o = &self.cfg.object;
        let half_height = match self.episode_mesh() {
            // the mesh's frame is the palm's: its reach toward the palm
            Some(m) => self.lambda * m.reach_against(Vector3::z()),
            None => o.half_height(self.kind, self.object_size()),
        };
        self.spec.palm.half_extents[2] + half_height + 0.002
    }

    fn build_scene(&self) -> Scene {
        let sim = self.cfg.sim_config();
        let mut world = sim.world().expect("validated settings");
        world.integration_parameters.normalized_allowed_linear_error =
            self.cfg.allowed_penetration as f32;
        let hand = HandBuilder::new(self.spec.clone())
            .palm_pose(self.palm_pose)
            .config(sim)
            .insert(&mut world)
            .expect("validated hand");
        hand.set_joint_angles(&mut world, &self.reference.angles[0]);
        let size = self.object_size();
        let o = &self.cfg.object;
        let centre = self.object_centre(self.offset);
        let h = o.half_extents(self.kind, size).map(|h| h as f32);
        let shape = match (self.kind, &self.mesh) {
            (ObjectKind::Mesh, Some(m)) => m.collider(self.lambda),
            (ObjectKind::Sphere, _) => ColliderBuilder::ball(h[0]).mass(o.mass as f32),
            (ObjectKind::Cube, _) => ColliderBuilder::cuboid(h[0], h[1], h[2]).mass(o.mass as f32),
            // rapier's cylinder axis is its Y, as the shape frame's
            (ObjectKind::Cylinder, _) => ColliderBuilder::cylinder(h[1], h[0]).mass(o.mass as f32),
            (ObjectKind::Mesh, None) => unreachable!("validated: kind mesh has [object.mesh]"),
        };
        let rot = o.rotation(self.kind);
        let world_pose =
            self.palm_pose * Isometry3::from_parts(Translation3::from(centre.coords), rot);
        let body = world.insert_body(
            RigidBodyBuilder::fixed()
                .pose(pose(&world_pose))
                .linear_damping(o.damping as f32)
                .angular_damping(o.damping as f32)
                .can_sleep(false),
        );
        let collider = world.insert_collider(
            shape
                .friction(o.friction as f32)
                .collision_groups(groups::object()),
            Some(body),
        );
        Scene {
            world,
            hand,
            object: body,
            object_collider: collider,
        }
    }

    /// The joint-velocity targets (rad/s) that `action` means at step `t` (see [`ActionMode`]);
    /// past the reference's end its last frame is held, with no feedforward velocity.
    fn velocity_targets(&self, action: &[f64; ACT_DIM]) -> [f64; ACT_DIM] {
        let max = self.cfg.max_joint_velocity;
        match self.cfg.action_mode {
            ActionMode::Velocity => std::array::from_fn(|j| action[j].clamp(-max, max)),
            ActionMode::Residual => {
                let s = self.scene.as_ref().expect("a scene after reset");
                let q = s.hand.joint_angles(&s.world);
                let (r, last) = (&self.reference.angles, self.reference.steps());
                let (now, next) = (r[self.t.min(last)], r[(self.t + 1).min(last)]);
                let (hz, kp) = (self.cfg.control_hz, self.cfg.residual_gain);
                std::array::from_fn(|j| {
                    let ff = (next[j] - now[j]) * hz + kp * (next[j] - q[j]);
                    (ff + action[j].clamp(-max, max)).clamp(-2.0 * max, 2.0 * max)
                })
            }
        }
    }

    /// Advances one control step with `action`: [`EnvConfig::act_dim`] values, the joint
    /// velocity targets (rad/s) and, with a learned wrist, the palm's velocity (m/s).
    pub fn step(&mut self, action: &[f64]) -> Result<Step<'_>, EnvError> {
        if self.done || self.scene.is_none() {
            return Err(EnvError::NeedsReset);
        }
        if action.len() != self.cfg.act_dim() {
            return Err(EnvError::ActionLength {
                expected: self.cfg.act_dim(),
                found: action.len(),
            });
        }
        if let Some(j) = action.iter().position(|a| a.is_nan()) {
            return Err(EnvError::NanAction { joint: j });
        }
        let joints: [f64; ACT_DIM] = std::array::from_fn(|j| action[j]);
        self.last_action = joints;
        let targets = self.velocity_targets(&joints);
        if self.cfg.wrist.mode == WristMode::Learned {
            let w = &self.cfg.wrist;
            let dt = 1.0 / self.cfg.control_hz;
            // the palm never moves into the object (the support is fixed and so is the palm:
            // nothing would push them apart): along the palmar normal it keeps at least the
            // clearance of the placement rule
            let room = self.object_centre(self.offset).z - self.min_object_z();
            let seen = self.seen;
            self.wrist = Vector3::from_fn(|i, _| {
                let follow = if w.follow {
                    (seen[i] / dt).clamp(-w.max_speed, w.max_speed)
                } else {
                    0.0
                };
                let v = (follow + action[ACT_DIM + i]).clamp(-w.max_speed, w.max_speed);
                (self.wrist[i] + v * dt).clamp(-w.max_offset, w.max_offset)
            });
            self.wrist.z = self.wrist.z.min(room.max(0.0));
            let palm = self.palm_pose * Translation3::from(self.wrist);
            let scene = self.scene.as_mut().expect("checked above");
            scene.hand.set_palm_pose(&mut scene.world, palm);
        }
        let mut touching = [false; 5];
        {
            let scene = self.scene.as_mut().expect("checked above");
            scene
                .hand
                .set_joint_velocity_targets(&mut scene.world, &targets);
            for _ in 0..self.cfg.substeps {
                if !scene.step_world() {
                    self.panicked = true;
                    break;
                }
                let now = scene.tips_in_contact();
                for (t, n) in touching.iter_mut().zip(now) {
                    *t |= n;
                }
            }
        }
        self.t += 1;
        let blew_up = self.panicked || !self.scene_is_finite();
        let m = if blew_up {
            Measured::default()
        } else {
            self.measure()
        };
        // physical contact, from the solver's impulses over the step's physics steps
        let contact = if blew_up { [false; 5] } else { touching };
        let phase = self.t as f64 / self.reference.steps() as f64;
        let r = &self.reference;
        let k = self.t.min(r.steps());
        let rot_error_sum: f64 = (0..NUM_LINKS)
            .map(|i| m.rotations[i].angle_to(&r.rotations[k][i]))
            .sum();
        let vel_error_sum: f64 = (0..NUM_LINKS)
            .map(|i| (m.angvel[i] - r.angvel[k][i]).norm())
            .sum();
        let tip_error_sum: f64 = (0..5).map(|i| (m.tips[i] - r.tips[k][i]).norm()).sum();
        // all five tips in physical contact (never after a blow-up: `contact` is all false then);
        // the first such step of the reference phase is the one η is read at
        let all_touch = contact.iter().all(|&c| c);
        let first_grasp = all_touch && self.release.is_none() && self.eta.all_tips_step().is_none();
        let terms = self.cfg.reward.reward(&RewardInputs {
            phase,
            rot_error_sum,
            vel_error_sum,
            tip_error_sum,
            tip_surface_dist: m.tip_dist.map(|d| d.max(0.0)),
            tip_contact: m.tip_near,
            centroid_dist: m.centroid_dist(),
            hold_displacement: self.release.map(|start| (m.com.coords - start).norm()),
            first_grasp_centroid: first_grasp.then(|| m.centroid_dist()),
        });
        let reward = if blew_up { 0.0 } else { terms.total };
        self.ret += reward;
        // Sim and η are the reference phase's; the hold phase only adds its reward
        if self.release.is_none() {
            self.sim_angles.push(m.angles);
            self.eta.record(self.t - 1, m.centroid_dist(), all_touch);
            for (first, &c) in self.tip_first.iter_mut().zip(&contact) {
                if c && first.is_none() {
                    *first = Some(self.t - 1);
                }
            }
        }
        for i in 0..5 {
            self.tip_steps[i] += usize::from(contact[i]);
        }
        self.max_pen = self.max_pen.max(m.penetration);
        self.max_limit = self.max_limit.max(m.limit_violation);
        let lost = !blew_up && m.object_distance > self.cfg.lost_distance;
        let time_up = self.t >= self.episode_steps();
        let terminated = lost;
        let truncated = !lost && (time_up || blew_up);
        self.info = StepInfo {
            reward: terms,
            tip_contact: contact,
            tip_near: m.tip_near,
            penetration: m.penetration,
            episode: None,
        };
        if terminated || truncated {
            self.done = true;
            self.info.episode = Some(self.episode_info(lost, blew_up));
        } else if self.t == self.reference.steps() && self.release.is_none() {
            // the reference is over: the hold phase begins
            self.release = Some(m.com.coords);
            self.release_object();
        }
        self.write_obs(&m);
        Ok(Step {
            obs: &self.obs[..self.cfg.obs_dim()],
            reward,
            terminated,
            truncated,
            info: &self.info,
        })
    }

    /// Removes the object's support: it turns dynamic, with the object's `damping`.
    fn release_object(&mut self) {
        let damping = self.cfg.object.damping as f32;
        let s = self.scene.as_mut().expect("a scene after reset");
        let rb = &mut s.world.bodies[s.object];
        rb.set_body_type(rapier3d::prelude::RigidBodyType::Dynamic, true);
        rb.set_linear_damping(damping);
        rb.set_angular_damping(damping);
    }

    fn episode_info(&self, lost: bool, blew_up: bool) -> EpisodeInfo {
        let r = &self.reference.angles[1..=self.t.min(self.reference.steps())];
        let sim = sim_lcss(&self.sim_angles, r, self.cfg.sim_d_min);
        let eta = self.eta.eta(self.lambda, self.base_size());
        EpisodeInfo {
            episode_return: self.ret,
            length: self.t,
            sim,
            eta,
            tip_contact_steps: self.tip_steps,
            tip_first_contact_step: self.tip_first,
            all_tips_step: self.eta.all_tips_step(),
            max_penetration_mm: 1000.0 * self.max_pen,
            max_limit_violation_deg: self.max_limit.to_degrees(),
            wrist_offset_mm: (1000.0 * self.wrist).into(),
            object_lost: lost,
            blew_up,
            object: self.kind,
            lambda: self.lambda,
        }
    }

    fn scene_is_finite(&self) -> bool {
        let Some(s) = &self.scene else { return false };
        let o = &s.world.bodies[s.object];
        s.hand.is_finite(&s.world) && o.position().is_finite() && o.linvel().is_finite()
    }

    fn measure(&self) -> Measured {
        let s = self.scene.as_ref().expect("a scene after reset");
        let world = &s.world;
        let angles = s.hand.joint_angles(world);
        let links = s.hand.link_poses(world);
        let vels = s.hand.link_velocities(world);
        let tips = s.hand.fingertips(world);
        let inv = s.hand.palm_pose().inverse();
        let obj = &world.colliders[s.object_collider];
        let obj_pose = obj.position();
        let com = inv * Point3::from(isometry(obj_pose).translation.vector);
        let mut tip_dist = [f64::INFINITY; 5];
        let mut tip_vec = [Vector3::zeros(); 5];
        let mut penetration = 0.0f64;
        let tip_colliders = s.hand.tip_colliders();
        for &h in s.hand.colliders() {
            let c = &world.colliders[h];
            if let Ok(Some(ct)) = contact(c.position(), c.shape(), obj_pose, obj.shape(), 1.0) {
                let d = f64::from(ct.dist);
                penetration = penetration.max(-d);
                if let Some(i) = tip_colliders.iter().position(|&t| t == h) {
                    tip_dist[i] = d;
                    // normal1 points from the tip toward the object (world frame)
                    let n = vector3(ct.normal1) * d;
                    tip_vec[i] = inv.rotation * n;
                }
            }
        }
        let tip_near = tip_dist.map(|d| d < self.cfg.contact_tolerance);
        let centroid = vg_hand::kinematics::centroid(&tips);
        let limit_violation = s.hand.limit_violation(&angles);
        Measured {
            angles,
            positions: links.map(|l| Point3::from(l.translation.vector)),
            rotations: links.map(|l| l.rotation),
            linvel: vels.map(|v| v.linear),
            angvel: vels.map(|v| v.angular),
            tips,
            tip_dist: tip_dist.map(|d| if d.is_finite() { d } else { 1.0 }),
            tip_vec,
            tip_near,
            centroid_offset: com - centroid,
            com,
            object_distance: com.coords.norm(),
            penetration,
            limit_violation,
        }
    }

    fn write_obs(&mut self, m: &Measured) {
        self.seen = m.com - self.nominal;
        let o = &mut self.obs;
        for i in 0..NUM_LINKS {
            let p = m.positions[i];
            let q = m.rotations[i].quaternion();
            let (v, w) = (m.linvel[i], m.angvel[i]);
            o[3 * i..3 * i + 3].copy_from_slice(&[p.x as f32, p.y as f32, p.z as f32]);
            o[45 + 4 * i..45 + 4 * i + 4]
                .copy_from_slice(&[q.w as f32, q.i as f32, q.j as f32, q.k as f32]);
            o[105 + 3 * i..105 + 3 * i + 3].copy_from_slice(&[v.x as f32, v.y as f32, v.z as f32]);
            o[150 + 3 * i..150 + 3 * i + 3].copy_from_slice(&[w.x as f32, w.y as f32, w.z as f32]);
        }
        o[195] = (self.t as f64 / self.reference.steps() as f64) as f32;
        o[196] = self.lambda as f32;
        o[197] = m.tip_dist.iter().map(|d| d.max(0.0)).sum::<f64>() as f32;
        o[198] = m.centroid_dist() as f32;
        let mut k = OBS_DIM;
        if self.cfg.observation == ObservationSet::Tips {
            for (i, v) in m.tip_vec.iter().enumerate() {
                o[k + 3 * i..k + 3 * i + 3].copy_from_slice(&[v.x as f32, v.y as f32, v.z as f32]);
            }
            k += 15;
            for (i, &c) in self.info.tip_contact.iter().enumerate() {
                o[k + i] = f32::from(u8::from(c));
            }
            k += 5;
            let r = &self.reference.angles;
            let next = r[(self.t + 1).min(self.reference.steps())];
            for j in 0..NUM_JOINTS {
                o[k + j] = (next[j] - m.angles[j]) as f32;
            }
            k += NUM_JOINTS;
        }
        if self.cfg.observe_object {
            let d = m.centroid_offset;
            o[k..k + 3].copy_from_slice(&[d.x as f32, d.y as f32, d.z as f32]);
            k += 3;
        }
        if self.cfg.wrist.mode == WristMode::Learned {
            let (w, d) = (self.wrist, self.seen);
            o[k..k + 6].copy_from_slice(&[w.x, w.y, w.z, d.x, d.y, d.z].map(|v| v as f32));
        }
    }

    /// The observation's length (see the module docs).
    pub fn obs_dim(&self) -> usize {
        self.cfg.obs_dim()
    }

    /// The action's length ([`EnvConfig::act_dim`]).
    pub fn act_dim(&self) -> usize {
        self.cfg.act_dim()
    }

    /// The palm's offset from its start this episode (start palm frame, m): zero with a fixed
    /// wrist.
    pub fn wrist_offset(&self) -> Vector3<f64> {
        self.wrist
    }

    /// The hold test of a finished episode: the motors hold the final pose (as `hold-grip`
    /// says: by default the controller keeps its last action), the support is removed (the
    /// object turns dynamic, with the object's `damping`) and the world runs `seconds` under
    /// gravity at the training solver settings (or `hold-solver`'s, when set). It passes when
    /// the object ends within [`HOLD_MAX_DISPLACEMENT`] of where it was relative to the palm
    /// and moves slower than [`HOLD_MAX_SPEED`] relative to it ([`HoldResult::passes`]);
    /// [`HOLD_SECONDS`] is the length every report uses.
    ///
    /// After an episode with a hold phase (`hold-phase`), the support is already gone: the
    /// test goes on from the episode's end, for what is left of `seconds` after the phase, and
    /// measures the displacement from where the object was at the release.
    pub fn hold_test(&mut self, seconds: f64) -> Result<HoldResult, EnvError> {
        let held = match self.release {
            Some(_) => self.t.saturating_sub(self.reference.steps()) * self.cfg.substeps,
            None => 0,
        };
        let steps = ((seconds / self.cfg.dt()).round() as usize).saturating_sub(held);
        let training = [self.cfg.solver_iterations, self.cfg.pgs_iterations];
        let solver = self.cfg.hold_solver.unwrap_or(training);
        if self.scene.is_none() {
            return Err(EnvError::NeedsReset);
        }
        // a blown-up episode's world is not stepped again: its hold fails
        let (d, v) = if self.panicked || !self.scene_is_finite() {
            (f64::INFINITY, f64::INFINITY)
        } else {
            self.hold(steps, solver)
        };
        self.done = true;
        let displacement = if d.is_finite() { d } else { f64::INFINITY };
        let speed = if v.is_finite() { v } else { f64::INFINITY };
        Ok(HoldResult {
            displacement,
            speed,
            success: HoldResult::passes(displacement, speed),
            solver,
            at_training_solver: solver == training,
            seconds,
        })
    }

    /// [`GraspEnv::hold_test`]'s simulation: removes the support (unless the hold phase did),
    /// runs `steps` physics steps at `solver` with the grip of `hold-grip`, and returns the
    /// object's displacement relative to the palm since the release and its speed at the end
    /// (infinite when a step panicked).
    fn hold(&mut self, steps: usize, solver: [usize; 2]) -> (f64, f64) {
        let grip = self.cfg.hold_grip;
        let s = self.scene.as_mut().expect("a scene after reset");
        if grip == HoldGrip::LockPose {
            let angles = s.hand.joint_angles(&s.world);
            s.hand.set_joint_position_targets(&mut s.world, &angles);
        }
        let start = match self.release {
            Some(start) => start,
            None => {
                let start = s.object_in_palm();
                self.release_object();
                start
            }
        };
        let s = self.scene.as_mut().expect("a scene after reset");
        // the next reset builds a new world, so these need no restoring
        let p = &mut s.world.integration_parameters;
        p.num_solver_iterations = solver[0];
        p.num_internal_pgs_iterations = solver[1];
        for k in 0..steps {
            // once a control period, as during the episode
            let targets = (grip == HoldGrip::KeepControl && k % self.cfg.substeps == 0)
                .then(|| self.velocity_targets(&self.last_action));
            let s = self.scene.as_mut().expect("a scene after reset");
            if let Some(targets) = targets {
                s.hand.set_joint_velocity_targets(&mut s.world, &targets);
            }
            if !s.step_world() {
                self.panicked = true;
                return (f64::INFINITY, f64::INFINITY);
            }
        }
        let s = self.scene.as_ref().expect("a scene after reset");
        let (end, vel) = (s.object_in_palm(), s.object_velocity_in_palm());
        ((end - start).norm(), vel.norm())
    }

    /// A snapshot of the scene now, world frame (for rendering, recording and export). `None`
    /// before the first reset.
    pub fn scene_state(&self) -> Option<crate::scene::SceneState> {
        use crate::scene::{HandShape, LinkShape, ObjectShape, SceneState};
        let s = self.scene.as_ref()?;
        let world = &s.world;
        let palm = s.hand.palm_pose();
        let t = self.t.min(self.reference.steps());
        let links = s.hand.link_poses(world).map(|l| palm * l);
        let reference_angles = self.reference.angles[t];
        let reference_links = s
            .hand
            .kinematics()
            .forward(&reference_angles)
            .links
            .map(|l| palm * l);
        let tips = s.hand.fingertips(world).map(|p| palm * p);
        let centroid = vg_hand::kinematics::centroid(&tips);
        let object_pose = isometry(world.colliders[s.object_collider].position());
        let lengths = s.hand.kinematics().lengths();
        let shapes = std::array::from_fn(|i| {
            let (f, p) = (i / 3, i % 3);
            LinkShape {
                length: lengths[f][p],
                radius: self.spec.finger(vg_hand::FINGERS[f]).radii[p],
            }
        });
        let size = self.object_size();
        let half_extents = self.object_half_extents();
        Some(SceneState {
            step: self.t,
            time: self.t as f64 / self.cfg.control_hz,
            palm,
            links,
            reference_links,
            tips,
            tip_centroid: centroid,
            object_pose,
            // measured by the last reset or step: no second contact pass per snapshot
            tip_contact: self.info.tip_contact,
            joint_angles: s.hand.joint_angles(world),
            reference_angles,
            hand: HandShape {
                palm_half_extents: self.spec.palm.half_extents,
                links: shapes,
                tip_radius: self.spec.tip_radius,
            },
            object: ObjectShape {
                kind: self.kind,
                lambda: self.lambda,
                size,
                half_extents,
                mesh: self.episode_mesh().cloned(),
            },
        })
    }

    /// The simulated joint angles (radians) and the reference's at the current step.
    pub fn joint_angles(&self) -> Option<([f64; NUM_JOINTS], [f64; NUM_JOINTS])> {
        let s = self.scene.as_ref()?;
        Some((
            s.hand.joint_angles(&s.world),
            self.reference.angles[self.t.min(self.reference.steps())],
        ))
    }
}

#[derive(Debug, Clone, Default)]
struct Measured {
    angles: [f64; NUM_JOINTS],
    positions: [Point3<f64>; NUM_LINKS],
    rotations: [UnitQuaternion<f64>; NUM_LINKS],
    linvel: [Vector3<f64>; NUM_LINKS],
    angvel: [Vector3<f64>; NUM_LINKS],
    tips: [Point3<f64>; 5],
    tip_dist: [f64; 5],
    /// From each tip's surface to the nearest point of the object's, palm frame, m.
    tip_vec: [Vector3<f64>; 5],
    /// Within `contact-tolerance` of the object (physical contact comes from the solver's
    /// impulses during `step`, not from a measurement).
    tip_near: [bool; 5],
    /// The object's centre of mass minus the fingertip centroid, palm frame.
    centroid_offset: Vector3<f64>,
    /// The object's centre of mass, palm frame.
    com: Point3<f64>,
    object_distance: f64,
    penetration: f64,
    limit_violation: f64,
}

impl Measured {
    /// The distance from the fingertip centroid to the object's centre of mass (`d^c`, Eq. 6).
    fn centroid_dist(&self) -> f64 {
        self.centroid_offset.norm()
    }
}

/// A mesh object ready for the physics: its hulls as convex polyhedra at λ = 1, made once
/// per environment instead of at every reset.
struct MeshBody {
    mesh: std::sync::Arc<vg_mesh::ObjectMesh>,
    hulls: Vec<rapier3d::parry::shape::ConvexPolyhedron>,
}

impl MeshBody {
    fn new(mesh: std::sync::Arc<vg_mesh::ObjectMesh>) -> MeshBody {
        use rapier3d::prelude::Vector as RVector;
        let hulls = mesh
            .hulls
            .iter()
            .filter_map(|h| {
                let pts: Vec<RVector> = h
                    .iter()
                    .map(|v| RVector::new(v[0] as f32, v[1] as f32, v[2] as f32))
                    .collect();
                rapier3d::parry::shape::ConvexPolyhedron::from_convex_hull(&pts)
            })
            .collect();
        MeshBody { mesh, hulls }
    }

    /// The collider at size factor `lambda`: the hulls scaled about the centre of mass, with
    /// the mass properties of the closed mesh itself (not of the hulls, whose volume is off by
    /// [`vg_mesh::ObjectMesh::volume_error`]), or of its one hull where that stands in for an
    /// open surface.
    fn collider(&self, lambda: f64) -> ColliderBuilder {
        use rapier3d::parry::mass_properties::MassProperties;
        use rapier3d::prelude::{Pose, SharedShape, Vector as RVector};
        let m = &self.mesh;
        let scale = RVector::splat(lambda as f32);
        let parts: Vec<(Pose, SharedShape)> = self
            .hulls
            .iter()
            .filter_map(|h| h.clone().scaled(scale))
            .map(|h| (Pose::IDENTITY, SharedShape::new(h)))
            .collect();
        let density = (m.mass / m.volume) as f32;
        let props = match (m.hull_stands_in, parts.first()) {
            (true, Some((_, hull))) => hull.mass_properties(density),
            _ => {
                let vertices: Vec<RVector> = m
                    .surface
                    .vertices
                    .iter()
                    .map(|v| RVector::new(v[0] as f32, v[1] as f32, v[2] as f32) * scale)
                    .collect();
                MassProperties::from_trimesh(density, &vertices, &m.surface.triangles)
            }
        };
        ColliderBuilder::compound(parts).mass_properties(props)
    }
}
