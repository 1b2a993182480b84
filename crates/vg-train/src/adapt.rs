//! Binding a recorded motion to the physics hand (the paper's "data adaption", §6.1.2 and
//! Fig. 8): the recorded closure is reshaped so that the model hand's five fingertips cage the
//! training distribution's sphere, with as little change to the recorded angles as that allows.
//!
//! A recorded grasp closes on the object the person held (a mug, a box) with that person's
//! hand. On the model hand, at the environment's placement (the object's centre at the
//! fingertips' centroid of the reference's most flexed frame), the five tips then seldom meet a
//! training sphere at all, and without a first all-tips contact there is no η to learn from
//! (docs/results-real.md measured a 0% grasp rate in every row on the raw ManipNet mug
//! reference). [`adapt_motion`] does this:
//!
//! 1. The **grasp frame** is the environment's: the most flexed frame
//!    ([`vg_env::env::grasp_frame`]).
//! 2. Its pose is solved again by [`cage_sphere`]: CMA-ES over the 20 angles (Table 1's limits
//!    less 2°) and the sphere's centre, minimising in millimetres the squared gap of each
//!    fingertip ball to the sphere's surface less `squeeze` (the tips aim 2 mm into it by
//!    default: at a gap of zero the model's tips stop just short under the motors' tracking
//!    error, and a grip holds by pressing), `centroid` times the squared distance of the tips'
//!    centroid from the centre (the environment puts the centre there), 100 times the squared
//!    depth of any phalanx capsule or the palm in the sphere, and `keep` times the squared change
//!    of each angle from the recorded pose, in degrees.
//! 3. The change `Δ` is carried into the closure by its progress: frame `t` gets `w(t) Δ`, with
//!    `w(t)` the projection of `q(t) − q(0)` on `q(g) − q(0)` (the share of the recorded closure
//!    done by then), clamped to [0, 1] and never decreasing up to the grasp frame, and 1 after
//!    it. The first frame is the recording's own; the timing is the recording's.
//! 4. Every angle is bound to Table 1's limits again.
//! 5. With `clear_radius` (off by default), the approach keeps clear of the largest training
//!    sphere: a frame before the grasp frame whose hand reaches into that sphere (at the same
//!    placement) is drawn back along its closure until it does not, never opening again on the
//!    way in, and the last approach takes at least `arrival_frames` frames. The recorded
//!    closure swept the fingers through where a larger sphere sits, so they met it early, off
//!    the reference.
//! 6. With `hold_seconds` (0 by default), the last frame is held that much longer. A window
//!    that ends as the object lifts (`vgrasp reconstruct --grasp auto`) ends as the fingers
//!    close, often faster than the motors' 4 rad/s (the ManipNet box take closes its little
//!    finger 40° in its last 3 frames at 30 Hz), so without a hold the episode ends before the
//!    fingers reach the pose; the bundled reference holds its grasp for 1 s.
//!
//! The sphere is the training distribution's, never an evaluation case's: the caller passes its
//! radius (`vgrasp adapt` takes the middle of the training λ range, `λ × base size / 2`).
//!
//! The same procedure cages a cube or a cylinder of the object library ([`CageObject`], in
//! [`AdaptConfig::object`]; `vgrasp adapt --object`, and `--shapes` for variants): the tips'
//! gaps, the phalanges' depths and the palm's clearance are measured against that shape in the
//! orientation the environment gives it, by signed distances (the closest approach along a
//! phalanx by a ternary search, exact for a convex shape).
//!
//! (Compiled, not run: a doctest binary of this crate cannot find libtorch; the unit tests run
//! the same.)
//!
//! ```no_run,standalone_crate
//! use vg_filter::{Motion, NUM_JOINTS};
//! use vg_hand::HandSpec;
//! use vg_train::adapt::{AdaptConfig, adapt_motion};
//!
//! // a hand closing to a flat fist-like pose that cages nothing
//! let closed = [30.0, 0.0, 0.0, 0.0, 10.0, 0.0, 85.0, 10.0, 10.0, 0.0, 85.0, 10.0,
//!               10.0, 0.0, 85.0, 10.0, 10.0, 0.0, 85.0, 10.0];
//! let frames = (0..31)
//!     .map(|t| std::array::from_fn(|j| closed[j] * t as f64 / 30.0))
//!     .collect();
//! let motion = Motion::new(30.0, frames)?;
//! let cfg = AdaptConfig { radius: 0.03, max_evals: 20_000, ..AdaptConfig::default() };
//! let (adapted, report) = adapt_motion(&motion, &HandSpec::default(), &cfg)?;
//! assert_eq!(adapted.frames[0], motion.frames[0]); // the start is the recording's
//! let worst = |g: &[f64; 5]| g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
//! assert!(worst(&report.after.tip_gaps_mm) < worst(&report.before.tip_gaps_mm));
//! # Ok::<(), anyhow::Error>(())
//! ```

use anyhow::{Context, Result, bail};
use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
use serde::Serialize;
use vg_cmaes::{Bound, CmaesConfig, minimize};
use vg_env::{ObjectConfig, ObjectKind, PalmAxis};
use vg_filter::{Motion, NUM_JOINTS};
use vg_hand::{FINGERS, HandSpec, Kinematics, kinematics::HandPose};

/// The primitive a cage is solved for, as the environment builds it (`[env.object]`): a
/// sphere by default; a cube or a cylinder for variants of those shapes (`vgrasp adapt
/// --shapes`). Its size is the adaptation's `radius` (half a sphere's or a cylinder's diameter,
/// half a cube's edge).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CageObject {
    /// The shape (a mesh is refused).
    pub kind: ObjectKind,
    /// A cylinder's length, diameters (`[env.object] cylinder-length`).
    pub cylinder_length: f64,
    /// A cylinder's axis in the palm frame (`[env.object] cylinder-axis`).
    pub cylinder_axis: PalmAxis,
}

impl Default for CageObject {
    fn default() -> Self {
        CageObject::new(&ObjectConfig::default(), ObjectKind::Sphere)
    }
}

impl CageObject {
    /// The `kind` of the object library `objects` describes.
    pub fn new(objects: &ObjectConfig, kind: ObjectKind) -> Self {
        CageObject {
            kind,
            cylinder_length: objects.cylinder_length,
            cylinder_axis: objects.cylinder_axis,
        }
    }

    /// The shape at half-size `radius`, m.
    fn shape(&self, radius: f64) -> Result<Shape> {
        if self.kind == ObjectKind::Mesh {
            bail!("a cage is solved for a sphere, a cube or a cylinder, not a mesh");
        }
        if !(radius.is_finite() && radius > 0.0) {
            bail!(
                "the {}'s half size must be positive, got {radius} m",
                self.kind.name()
            );
        }
        let objects = ObjectConfig {
            cylinder_length: self.cylinder_length,
            cylinder_axis: self.cylinder_axis,
            ..ObjectConfig::default()
        };
        let size = 2.0 * radius;
        Ok(Shape {
            kind: self.kind,
            half: Vector3::from(objects.half_extents(self.kind, size)),
            rotation: objects.rotation(self.kind),
            half_height: objects.half_height(self.kind, size),
        })
    }
}

/// A primitive's signed distance in the palm frame (negative inside), in its own frame: a
/// cylinder's axis is its `Y` ([`ObjectConfig::half_extents`]).
#[derive(Debug, Clone, Copy)]
struct Shape {
    kind: ObjectKind,
    half: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    /// Half its extent along the palmar normal, m.
    half_height: f64,
}

impl Shape {
    fn sphere(radius: f64) -> Self {
        Shape {
            kind: ObjectKind::Sphere,
            half: Vector3::repeat(radius),
            rotation: UnitQuaternion::identity(),
            half_height: radius,
        }
    }

    /// The signed distance of `p` from the shape centred at `c`, m.
    fn sdf(&self, c: &Point3<f64>, p: &Point3<f64>) -> f64 {
        let l = self.rotation.inverse_transform_vector(&(p - c));
        match self.kind {
            ObjectKind::Cube => {
                let q = l.abs() - self.half;
                q.sup(&Vector3::zeros()).norm() + q.max().min(0.0)
            }
            ObjectKind::Cylinder => {
                let d = Vector2::new(l.x.hypot(l.z) - self.half.x, l.y.abs() - self.half.y);
                d.sup(&Vector2::zeros()).norm() + d.max().min(0.0)
            }
            ObjectKind::Sphere | ObjectKind::Mesh => l.norm() - self.half.x,
        }
    }

    /// The least signed distance of the segment `a`–`b` from the shape centred at `c`, m: in
    /// closed form for a sphere; otherwise by a ternary search along the segment, exact to
    /// 1e-6 of its length because a convex shape's signed distance is a convex function.
    fn segment_sdf(&self, c: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
        if self.kind == ObjectKind::Sphere {
            return segment_distance(c, a, b) - self.half.x;
        }
        let ab = b - a;
        let at = |t: f64| self.sdf(c, &(a + ab * t));
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..34 {
            let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
            if at(m1) <= at(m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        at(0.5 * (lo + hi)).min(at(0.0)).min(at(1.0))
    }
}

/// How [`cage_sphere`] weighs its terms (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CageWeights {
    /// How far each fingertip ball aims into the sphere's surface, mm: the gap term is
    /// `(gap + squeeze)²`, so that the tips press on the object instead of stopping at it.
    pub squeeze_mm: f64,
    /// Weight of the squared distance of the tips' centroid from the sphere's centre, per mm².
    pub centroid: f64,
    /// Weight of the squared change of each angle from the anchor pose, per degree².
    pub keep: f64,
}

impl Default for CageWeights {
    fn default() -> Self {
        CageWeights {
            squeeze_mm: 2.0,
            centroid: 1.0,
            keep: 0.01,
        }
    }
}

/// How well a pose cages a sphere, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CageFit {
    /// Each fingertip ball's gap to the sphere's surface (negative: inside it), thumb first.
    pub tip_gaps_mm: [f64; 5],
    /// The tips' centroid's distance from the sphere's centre.
    pub centroid_mm: f64,
    /// The deepest any phalanx capsule reaches into the sphere (negative: all clear of it).
    pub deepest_link_mm: f64,
}

/// A pose [`cage_sphere`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CagePose {
    /// The 20 joint angles, degrees.
    pub angles_deg: [f64; NUM_JOINTS],
    /// The sphere's centre, palm frame, m.
    pub centre: [f64; 3],
    /// The objective's value.
    pub cost: f64,
    /// Its fit.
    pub fit: CageFit,
    /// Objective evaluations spent.
    pub evals: u64,
}

fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// How deep each phalanx capsule of `pose` reaches into the sphere at `c` of `radius`, mm
/// (negative when clear of it); the distal capsule is taken short of its tip ball.
pub fn link_depths_mm(
    spec: &HandSpec,
    kin: &Kinematics,
    pose: &HandPose,
    c: &Point3<f64>,
    radius: f64,
) -> [f64; 15] {
    depths_in(spec, kin, pose, &Shape::sphere(radius), c)
}

/// [`link_depths_mm`] for any primitive `shape` centred at `c`.
fn depths_in(
    spec: &HandSpec,
    kin: &Kinematics,
    pose: &HandPose,
    shape: &Shape,
    c: &Point3<f64>,
) -> [f64; 15] {
    let lengths = kin.lengths();
    std::array::from_fn(|l| {
        let (f, k) = (l / 3, l % 3);
        let r = spec.finger(FINGERS[f]).radii[k];
        let end = if k == 2 {
            0.6 * lengths[f][k]
        } else {
            lengths[f][k]
        };
        let link = pose.links[l];
        let (a, b) = (link * Point3::origin(), link * Point3::new(0.0, end, 0.0));
        (r - shape.segment_sdf(c, &a, &b)) * 1e3
    })
}

/// How `pose` cages the sphere at `c` of `radius`.
pub fn cage_fit(
    spec: &HandSpec,
    kin: &Kinematics,
    pose: &HandPose,
    c: &Point3<f64>,
    radius: f64,
) -> CageFit {
    fit_in(spec, kin, pose, &Shape::sphere(radius), c)
}

/// [`cage_fit`] for any primitive `shape` centred at `c`.
fn fit_in(
    spec: &HandSpec,
    kin: &Kinematics,
    pose: &HandPose,
    shape: &Shape,
    c: &Point3<f64>,
) -> CageFit {
    fit_with_depths(spec, pose, shape, c, &depths_in(spec, kin, pose, shape, c))
}

/// [`cage_fit`] from the phalanges' depths ([`link_depths_mm`]) already computed.
fn fit_with_depths(
    spec: &HandSpec,
    pose: &HandPose,
    shape: &Shape,
    c: &Point3<f64>,
    depths: &[f64; 15],
) -> CageFit {
    CageFit {
        tip_gaps_mm: pose
            .fingertips
            .map(|t| (shape.sdf(c, &t) - spec.tip_radius) * 1e3),
        centroid_mm: (pose.fingertip_centroid() - c).norm() * 1e3,
        deepest_link_mm: depths.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

/// The pose near `anchor_deg` whose five fingertips cage a sphere of `radius` (m), and where
/// that sphere sits (the objective of the module docs' step 2). CMA-ES starts at the anchor
/// and `centre0` (palm frame, m) with step 0.1 and the given `seed`, for at most `max_evals`
/// evaluations; the centre stays within x ∈ [−5, 5] cm, y ∈ [−3, 12] cm, z ∈ [0, 12] cm of the
/// palm frame, and the sphere 2 mm clear of the palm's face.
pub fn cage_sphere(
    spec: &HandSpec,
    anchor_deg: &[f64; NUM_JOINTS],
    centre0: Point3<f64>,
    radius: f64,
    weights: CageWeights,
    seed: u64,
    max_evals: u64,
) -> Result<CagePose> {
    if !(radius.is_finite() && radius > 0.0) {
        bail!("the sphere's radius must be positive, got {radius} m");
    }
    cage(
        spec,
        anchor_deg,
        centre0,
        &Shape::sphere(radius),
        weights,
        seed,
        max_evals,
    )
}

/// [`cage_sphere`] for any primitive `shape` ([`AdaptConfig::object`] picks it for
/// [`adapt_motion`]).
fn cage(
    spec: &HandSpec,
    anchor_deg: &[f64; NUM_JOINTS],
    centre0: Point3<f64>,
    shape: &Shape,
    weights: CageWeights,
    seed: u64,
    max_evals: u64,
) -> Result<CagePose> {
    let kin = Kinematics::new(spec)?;
    let palm_face = spec.palm.half_extents[2];
    let objective = |x: &[f64]| -> (f64, CageFit) {
        let q: [f64; NUM_JOINTS] = std::array::from_fn(|j| x[j]);
        let c = Point3::new(x[20], x[21], x[22]);
        let pose = kin.forward(&q);
        let depths = depths_in(spec, &kin, &pose, shape, &c);
        let fit = fit_with_depths(spec, &pose, shape, &c, &depths);
        let mut cost = fit
            .tip_gaps_mm
            .iter()
            .map(|g| (g + weights.squeeze_mm).powi(2))
            .sum::<f64>();
        cost += weights.centroid * fit.centroid_mm * fit.centroid_mm;
        for depth in depths {
            cost += 100.0 * depth.max(0.0).powi(2);
        }
        let palm = (palm_face + shape.half_height + 0.002 - c.z) * 1e3;
        cost += 100.0 * palm.max(0.0).powi(2);
        for (qj, pj) in q.iter().zip(anchor_deg) {
            cost += weights.keep * (qj.to_degrees() - pj).powi(2);
        }
        (cost, fit)
    };
    let limits = spec.joint_limits_rad();
    let margin = 2f64.to_radians();
    let mut lower: Vec<f64> = limits.iter().map(|l| l[0] + margin).collect();
    let mut upper: Vec<f64> = limits.iter().map(|l| l[1] - margin).collect();
    lower.extend([-0.05, -0.03, 0.0]);
    upper.extend([0.05, 0.12, 0.12]);
    // the start inside the search box
    let mut x0: Vec<f64> = anchor_deg.iter().map(|d| d.to_radians()).collect();
    x0.extend(centre0.coords.iter());
    for ((x, lo), hi) in x0.iter_mut().zip(&lower).zip(&upper) {
        *x = x.clamp(*lo, *hi);
    }
    let cfg = CmaesConfig {
        sigma: 0.1,
        seed,
        lower: Some(Bound::PerCoordinate(lower)),
        upper: Some(Bound::PerCoordinate(upper)),
        max_evals: Some(max_evals),
        ..CmaesConfig::default()
    };
    let best = minimize(|x| objective(x).0, &x0, &cfg).context("the cage's CMA-ES")?;
    let (cost, fit) = objective(&best.x);
    Ok(CagePose {
        angles_deg: std::array::from_fn(|j| best.x[j].to_degrees()),
        centre: [best.x[20], best.x[21], best.x[22]],
        cost,
        fit,
        evals: best.evals,
    })
}

/// How [`adapt_motion`] adapts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AdaptConfig {
    /// The sphere's radius, m (the training distribution's middle: the bundled λ ∈ [0.5, 1] of
    /// an 8 cm base size gives 0.03).
    pub radius: f64,
    /// The shape `radius` is half the size of: the sphere by default, or a cube or cylinder of
    /// the object library (a variant for that shape).
    pub object: CageObject,
    /// The cage's weights.
    pub weights: CageWeights,
    /// CMA-ES seed.
    pub seed: u64,
    /// CMA-ES evaluations at most.
    pub max_evals: u64,
    /// The largest training object's half size, m, that the approach keeps clear of (step 5 of
    /// the module docs; an object of the same shape); `None` keeps the recorded approach.
    pub clear_radius: Option<f64>,
    /// Frames the last approach takes at least, from clear of that sphere to the grasp pose.
    pub arrival_frames: usize,
    /// How long the last frame is held after the recording's end, s (step 6 of the module
    /// docs); 0 holds nothing.
    pub hold_seconds: f64,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        AdaptConfig {
            radius: 0.03,
            object: CageObject::default(),
            weights: CageWeights::default(),
            seed: 1,
            max_evals: 200_000,
            clear_radius: None,
            arrival_frames: 9,
            hold_seconds: 0.0,
        }
    }
}

/// What [`adapt_motion`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptReport {
    /// The settings.
    pub config: AdaptConfig,
    /// The grasp frame (the most flexed), of the recording and of the result.
    pub grasp_frame: [usize; 2],
    /// The recorded grasp pose against the sphere where the environment would place it (its
    /// centre at the tips' centroid).
    pub before: CageFit,
    /// The result's grasp pose against the sphere where the environment places it.
    pub after: CageFit,
    /// The solved cage.
    pub cage: CagePose,
    /// The change at the grasp frame, degrees per joint.
    pub change_deg: [f64; NUM_JOINTS],
    /// The largest and the mean absolute change at the grasp frame, degrees.
    pub max_change_deg: f64,
    /// See `max_change_deg`.
    pub mean_change_deg: f64,
}

/// The fit of the most flexed frame of `frames` (degrees) to the sphere the environment would
/// place there, and that frame.
fn placed_fit(
    spec: &HandSpec,
    kin: &Kinematics,
    frames: &[[f64; NUM_JOINTS]],
    shape: &Shape,
) -> (usize, CageFit) {
    let rad: Vec<[f64; NUM_JOINTS]> = frames.iter().map(|f| f.map(f64::to_radians)).collect();
    let g = vg_env::env::grasp_frame(&rad);
    let pose = kin.forward(&rad[g]);
    (
        g,
        fit_in(spec, kin, &pose, shape, &pose.fingertip_centroid()),
    )
}

/// How deep the hand of `pose` reaches into `shape` at `c` (tips and phalanges), mm; negative
/// when clear of it.
fn hand_depth_mm(
    spec: &HandSpec,
    kin: &Kinematics,
    pose: &HandPose,
    shape: &Shape,
    c: &Point3<f64>,
) -> f64 {
    let f = fit_in(spec, kin, pose, shape, c);
    f.tip_gaps_mm
        .iter()
        .map(|g| -g)
        .fold(f.deepest_link_mm, f64::max)
}

/// Step 5 of the module docs: each frame before the grasp frame `g` is drawn back along its
/// closure (`q0 + s (q − q0)`, the largest `s` ≤ 1 by bisection) until the hand is clear of the
/// `shape` at the grasp's placement; the share `s` never decreases up to `g`, and over
/// the last `arrival` frames it rises at least linearly to 1, so that the final approach from
/// clear of that sphere to the grasp pose takes that long instead of one frame.
fn clear_approach(
    spec: &HandSpec,
    kin: &Kinematics,
    mut frames: Vec<[f64; NUM_JOINTS]>,
    g: usize,
    shape: &Shape,
    arrival: usize,
) -> Vec<[f64; NUM_JOINTS]> {
    let rad = |f: &[f64; NUM_JOINTS]| f.map(f64::to_radians);
    let c = kin.forward(&rad(&frames[g])).fingertip_centroid();
    let q0 = frames[0];
    let at = |f: &[f64; NUM_JOINTS], s: f64| -> [f64; NUM_JOINTS] {
        std::array::from_fn(|j| q0[j] + s * (f[j] - q0[j]))
    };
    let depth = |q: &[f64; NUM_JOINTS]| hand_depth_mm(spec, kin, &kin.forward(&rad(q)), shape, &c);
    // the most of each frame's closure that stays clear
    let mut share: Vec<f64> = frames[..g]
        .iter()
        .map(|f| {
            if depth(f) <= 0.0 {
                return 1.0;
            }
            if depth(&at(f, 0.0)) > 0.0 {
                return 1.0; // the start itself is inside: nothing to draw back to
            }
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if depth(&at(f, mid)) <= 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        })
        .collect();
    // never opening again on the way in, and arriving over the last `arrival` frames
    for t in (0..g.saturating_sub(1)).rev() {
        share[t] = share[t].min(share[t + 1]);
    }
    let ramp_from = g.saturating_sub(arrival);
    if let Some(&s0) = share.get(ramp_from) {
        for (k, t) in (ramp_from..g).enumerate() {
            let ramp = s0 + (1.0 - s0) * k as f64 / (g - ramp_from) as f64;
            share[t] = share[t].max(ramp);
        }
    }
    for (f, s) in frames.iter_mut().zip(share) {
        *f = at(f, s);
    }
    frames
}

/// `motion` bound to `spec`'s hand so that its closure cages a sphere of `cfg.radius`, or the
/// cube or cylinder `cfg.object` names (the module docs give the procedure).
pub fn adapt_motion(
    motion: &Motion,
    spec: &HandSpec,
    cfg: &AdaptConfig,
) -> Result<(Motion, AdaptReport)> {
    let kin = Kinematics::new(spec)?;
    let shape = cfg.object.shape(cfg.radius)?;
    let (g, before) = placed_fit(spec, &kin, &motion.frames, &shape);
    let recorded = motion.frames[g];
    let pose = kin.forward(&recorded.map(f64::to_radians));
    let cage = cage(
        spec,
        &recorded,
        pose.fingertip_centroid(),
        &shape,
        cfg.weights,
        cfg.seed,
        cfg.max_evals,
    )?;
    let change: [f64; NUM_JOINTS] = std::array::from_fn(|j| cage.angles_deg[j] - recorded[j]);
    // the closure's progress, never decreasing up to the grasp frame
    let q0 = motion.frames[0];
    let span: [f64; NUM_JOINTS] = std::array::from_fn(|j| recorded[j] - q0[j]);
    let span2: f64 = span.iter().map(|s| s * s).sum();
    let mut w = 0.0f64;
    let limits = spec.joint_limits_rad();
    let frames = motion
        .frames
        .iter()
        .enumerate()
        .map(|(t, f)| {
            w = if t >= g || span2 < 1e-12 {
                1.0
            } else {
                let p: f64 = (0..NUM_JOINTS).map(|j| (f[j] - q0[j]) * span[j]).sum();
                w.max((p / span2).clamp(0.0, 1.0))
            };
            std::array::from_fn(|j| {
                let [lo, hi] = limits[j].map(f64::to_degrees);
                (f[j] + w * change[j]).clamp(lo, hi)
            })
        })
        .collect();
    let mut frames = match cfg.clear_radius {
        Some(r) => {
            let clear = cfg.object.shape(r)?;
            clear_approach(spec, &kin, frames, g, &clear, cfg.arrival_frames)
        }
        None => frames,
    };
    if !(cfg.hold_seconds.is_finite() && cfg.hold_seconds >= 0.0) {
        bail!(
            "the hold must be a non-negative number of seconds, got {}",
            cfg.hold_seconds
        );
    }
    let last = *frames.last().context("an empty motion")?;
    let hold = (cfg.hold_seconds * motion.fps).round() as usize;
    frames.extend(std::iter::repeat_n(last, hold));
    let adapted = Motion::new(motion.fps, frames).context("the adapted motion")?;
    let (g2, after) = placed_fit(spec, &kin, &adapted.frames, &shape);
    let abs: Vec<f64> = change.iter().map(|c| c.abs()).collect();
    Ok((
        adapted,
        AdaptReport {
            config: *cfg,
            grasp_frame: [g, g2],
            before,
            after,
            cage,
            change_deg: change,
            max_change_deg: abs.iter().copied().fold(0.0, f64::max),
            mean_change_deg: abs.iter().sum::<f64>() / NUM_JOINTS as f64,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use vg_filter::synth::{GraspKind, keyframed};

    /// With `clear_radius`, the frames before the last approach keep the hand out of the larger
    /// sphere (where the environment places it), drawn back along their closure: the first frame
    /// and the grasp pose stay as without it, and the closure still never opens on the way in.
    #[test]
    fn a_clear_approach_keeps_out_of_the_larger_sphere() {
        let motion = keyframed(GraspKind::Cylinder, 30.0, 3.0);
        let spec = HandSpec::default();
        let kin = Kinematics::new(&spec).unwrap();
        let base = AdaptConfig {
            max_evals: 40_000,
            ..AdaptConfig::default()
        };
        let (plain, r) = adapt_motion(&motion, &spec, &base).unwrap();
        let g = r.grasp_frame[1];
        let clear = AdaptConfig {
            clear_radius: Some(0.04),
            arrival_frames: 6,
            ..base
        };
        let (cleared, r2) = adapt_motion(&motion, &spec, &clear).unwrap();
        assert_eq!(r2.grasp_frame[1], g);
        assert_eq!(cleared.frames[0], plain.frames[0]);
        assert_eq!(cleared.frames[g], plain.frames[g]);
        let rad = |f: &[f64; NUM_JOINTS]| f.map(f64::to_radians);
        let c = kin.forward(&rad(&plain.frames[g])).fingertip_centroid();
        let depth = |f: &[f64; NUM_JOINTS]| {
            hand_depth_mm(&spec, &kin, &kin.forward(&rad(f)), &Shape::sphere(0.04), &c)
        };
        let inside = |frames: &[[f64; NUM_JOINTS]]| {
            frames[..g - 6].iter().filter(|f| depth(f) > 1e-6).count()
        };
        assert!(
            inside(&plain.frames) > 0,
            "the plain approach never enters the 4 cm sphere"
        );
        assert_eq!(inside(&cleared.frames), 0, "the cleared approach enters it");
        let flexion = |f: &[f64; NUM_JOINTS]| -> f64 {
            (0..NUM_JOINTS).filter(|j| j % 4 != 1).map(|j| f[j]).sum()
        };
        for t in 1..=g {
            assert!(
                flexion(&cleared.frames[t]) + 1e-6 >= flexion(&cleared.frames[t - 1])
                    || flexion(&plain.frames[t]) < flexion(&plain.frames[t - 1]),
                "frame {t} opens where the plain closure does not"
            );
        }
    }

    /// The project's cylinder grasp, adapted to the 3 cm sphere: the grasp pose cages it, the
    /// first frame is untouched, every frame stays within the limits, and each joint's change
    /// grows with the closure and never shrinks before the grasp frame.
    #[test]
    fn the_cylinder_grasp_adapts_to_a_sphere_with_a_growing_change() {
        let motion = keyframed(GraspKind::Cylinder, 30.0, 3.0);
        let spec = HandSpec::default();
        let cfg = AdaptConfig {
            max_evals: 40_000,
            ..AdaptConfig::default()
        };
        let (adapted, r) = adapt_motion(&motion, &spec, &cfg).unwrap();
        let worst = |g: &[f64; 5]| g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(worst(&r.before.tip_gaps_mm) > 5.0, "{:?}", r.before);
        assert!(
            r.after.tip_gaps_mm.iter().all(|g| (-5.0..=0.5).contains(g)),
            "{:?}",
            r.after
        );
        assert_eq!(adapted.frames[0], motion.frames[0]);
        let limits = spec.joint_limits_rad();
        let g = r.grasp_frame[0];
        for j in 0..NUM_JOINTS {
            let [lo, hi] = limits[j].map(f64::to_degrees);
            let mut last = 0.0;
            for (t, (a, m)) in adapted.frames.iter().zip(&motion.frames).enumerate() {
                assert!((lo..=hi).contains(&a[j]), "frame {t} joint {j}: {}", a[j]);
                let d = (a[j] - m[j]).abs();
                if t <= g && (lo + 1e-9..=hi - 1e-9).contains(&(m[j] + r.change_deg[j])) {
                    assert!(d + 1e-9 >= last, "frame {t} joint {j}: {d} after {last}");
                    last = d;
                }
            }
        }
    }

    /// The shapes' signed distances: known points on and off a cube's and a cylinder's
    /// surfaces (the cylinder's axis across the palm, as the environment turns it), and the
    /// ternary search along a segment against a dense sampling of it.
    #[test]
    fn the_shapes_distances_are_exact() {
        let c = Point3::new(0.01, 0.02, 0.07);
        let cube = CageObject::new(&ObjectConfig::default(), ObjectKind::Cube)
            .shape(0.03)
            .unwrap();
        let cyl = CageObject::new(&ObjectConfig::default(), ObjectKind::Cylinder)
            .shape(0.03)
            .unwrap();
        let at = |x: f64, y: f64, z: f64| c + Vector3::new(x, y, z);
        for (shape, p, want) in [
            (&cube, at(0.0, 0.0, 0.0), -0.03),
            (&cube, at(0.05, 0.0, 0.0), 0.02),
            (&cube, at(0.0, -0.01, 0.04), 0.01),
            (&cube, at(0.04, 0.04, 0.0), 0.01 * 2f64.sqrt()),
            // the cylinder's axis is the palm's X: its side at y, z = ±3 cm, its ends at x = ±3 cm
            (&cyl, at(0.0, 0.05, 0.0), 0.02),
            (&cyl, at(0.05, 0.0, 0.0), 0.02),
            (&cyl, at(0.0, 0.0, -0.01), -0.02),
        ] {
            let got = shape.sdf(&c, &p);
            assert!(
                (got - want).abs() < 1e-12,
                "{:?} at {p}: {got}, want {want}",
                shape.kind
            );
        }
        let sphere = Shape::sphere(0.03);
        for shape in [&cube, &cyl, &sphere] {
            for (a, b) in [
                (at(-0.06, 0.05, 0.01), at(0.07, 0.02, -0.02)),
                (at(0.04, -0.04, 0.04), at(0.05, 0.06, -0.05)),
                (at(0.0, 0.0, 0.0), at(0.08, 0.0, 0.0)),
            ] {
                let sampled = (0..=20_000)
                    .map(|i| shape.sdf(&c, &(a + (b - a) * (i as f64 / 20_000.0))))
                    .fold(f64::INFINITY, f64::min);
                let got = shape.segment_sdf(&c, &a, &b);
                assert!(
                    (got - sampled).abs() < 1e-6,
                    "{:?}: {got} against {sampled}",
                    shape.kind
                );
            }
        }
    }

    /// The bundled sphere closure, caged on the 6 cm cube instead: its recorded grasp pose
    /// puts phalanges centimetres into the cube where the environment places it, the cube's
    /// cage brings all five tips to within 4 mm of its faces with every phalanx within 2 mm of
    /// its surface, and a mesh is refused.
    #[test]
    fn a_cube_cage_lays_the_tips_on_its_faces() {
        let motion = crate::bundled::reference().unwrap().motion;
        let spec = HandSpec::default();
        let cfg = AdaptConfig {
            object: CageObject::new(&ObjectConfig::default(), ObjectKind::Cube),
            max_evals: 60_000,
            ..AdaptConfig::default()
        };
        let (_, r) = adapt_motion(&motion, &spec, &cfg).unwrap();
        assert!(r.before.deepest_link_mm > 5.0, "{:?}", r.before);
        assert!(
            r.after.tip_gaps_mm.iter().all(|g| (-4.0..=0.5).contains(g)),
            "{:?}",
            r.after
        );
        assert!(r.after.deepest_link_mm < 2.0, "{:?}", r.after);
        let mesh = AdaptConfig {
            object: CageObject {
                kind: ObjectKind::Mesh,
                ..cfg.object
            },
            ..cfg
        };
        let e = adapt_motion(&motion, &spec, &mesh).unwrap_err().to_string();
        assert!(e.contains("mesh"), "{e}");
    }

    /// `hold_seconds` appends the last frame for that long at the motion's rate, and changes
    /// nothing before it or the grasp pose; a negative hold is refused.
    #[test]
    fn a_hold_appends_the_last_frame() {
        let motion = keyframed(GraspKind::Cylinder, 30.0, 3.0);
        let spec = HandSpec::default();
        let base = AdaptConfig {
            max_evals: 2_000,
            ..AdaptConfig::default()
        };
        let (plain, r) = adapt_motion(&motion, &spec, &base).unwrap();
        let held = AdaptConfig {
            hold_seconds: 0.5,
            ..base
        };
        let (longer, rh) = adapt_motion(&motion, &spec, &held).unwrap();
        assert_eq!(longer.frames.len(), plain.frames.len() + 15);
        assert_eq!(longer.frames[..plain.frames.len()], plain.frames[..]);
        let last = plain.frames.last().unwrap();
        assert!(
            longer.frames[plain.frames.len()..]
                .iter()
                .all(|f| f == last)
        );
        // the grasp pose (where the environment places the object) is the same
        assert_eq!(r.grasp_frame[0], rh.grasp_frame[0]);
        assert_eq!(
            longer.frames[rh.grasp_frame[1]],
            plain.frames[r.grasp_frame[1]]
        );
        let bad = AdaptConfig {
            hold_seconds: -1.0,
            ..base
        };
        let e = adapt_motion(&motion, &spec, &bad).unwrap_err().to_string();
        assert!(e.contains("hold"), "{e}");
    }
}
