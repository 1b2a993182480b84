//! Solves the sphere grasp's keyframes (`vg_filter::synth::GraspKind::Sphere`): how they were
//! made.
//!
//! `cargo run --release -p vg-cli --example sphere_grasp_pose [RADIUS [W-CENTROID [W-KEEP]]]`
//! solves the closed pose; `... sphere_grasp_pose pre-grasp [OFFSET]` the pre-grasp pose.
//!
//! **Closed pose.**
//! CMA-ES (`vg_cmaes`) over the 20 joint angles (inside the Table-1 limits less 2°) and the
//! sphere's centre, on the default hand's kinematic model, minimising in millimetres:
//! the squared gap of each fingertip ball to the sphere's surface (radius `RADIUS`, default
//! 0.03 m, the λ = 0.75 sphere); `W-CENTROID` (default 1) times the squared distance of the
//! fingertips' centroid from the centre, so that η (Eq. 19) can be small where the environment
//! places the object (at that centroid); 100 times the squared depth of any phalanx capsule or
//! the palm inside the sphere; and `W-KEEP` (default 0.1) times the squared change of each angle
//! from the previous keyframe, in degrees, so that the pose stays a natural one. It prints the
//! angles and the residuals.
//!
//! **Pre-grasp pose.** The hand the closing passes through before the last approach, for the
//! sphere the closed pose cages (centred on the closed fingertips' centroid, where the
//! environment places the object), so that the five tips meet its surface together with their
//! centroid near its centre (η, Eq. 19, is taken at that first all-tips contact). CMA-ES over
//! the 20 angles (the same limits), minimising in millimetres: the squared miss of each
//! fingertip ball's gap to the sphere from `OFFSET` (default 0.01 m, the committed pose); the
//! squared distance of the fingertips' centroid from the centre at five points of the straight
//! angle-space approach to the closed pose; 100 times the squared depth of any phalanx in the
//! sphere; and 0.01 times the squared change of each angle from the closed pose, in degrees.

#![allow(clippy::print_stdout)] // an example prints its result

use nalgebra::Point3;
use vg_cmaes::{Bound, CmaesConfig, minimize};
use vg_filter::synth::GraspKind;
use vg_hand::{FINGERS, HandSpec, Kinematics, kinematics::HandPose};

/// The sphere keyframe before it was solved for, degrees: the starting point and the
/// regularisation's anchor.
const PREVIOUS: [f64; 20] = [
    30.0, 25.0, 25.0, 15.0, //
    38.0, -10.0, 42.0, 22.0, //
    40.0, 0.0, 45.0, 24.0, //
    40.0, 8.0, 44.0, 22.0, //
    38.0, 15.0, 40.0, 20.0, //
];

fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// How deep each phalanx capsule reaches into the sphere at `c` of `radius`, mm (negative
/// when clear of it).
fn link_depths_mm(
    spec: &HandSpec,
    lengths: &[[f64; 3]; 5],
    pose: &HandPose,
    c: &Point3<f64>,
    radius: f64,
) -> [f64; 15] {
    std::array::from_fn(|l| {
        let (f, k) = (l / 3, l % 3);
        let r = spec.finger(FINGERS[f]).radii[k];
        // the distal capsule short of the tip ball
        let end = if k == 2 {
            0.6 * lengths[f][k]
        } else {
            lengths[f][k]
        };
        let link = pose.links[l];
        let (a, b) = (link * Point3::origin(), link * Point3::new(0.0, end, 0.0));
        (radius + r - segment_distance(c, &a, &b)) * 1e3
    })
}

fn cmaes_config(spec: &HandSpec, extra: (&[f64], &[f64])) -> CmaesConfig {
    let limits = spec.joint_limits_rad();
    let margin = 2f64.to_radians();
    let mut lower: Vec<f64> = limits.iter().map(|l| l[0] + margin).collect();
    let mut upper: Vec<f64> = limits.iter().map(|l| l[1] - margin).collect();
    lower.extend(extra.0);
    upper.extend(extra.1);
    CmaesConfig {
        sigma: 0.1,
        seed: 1,
        lower: Some(Bound::PerCoordinate(lower)),
        upper: Some(Bound::PerCoordinate(upper)),
        max_evals: Some(200_000),
        ..CmaesConfig::default()
    }
}

fn print_angles(x: &[f64]) {
    let angles: Vec<String> = x[..20]
        .iter()
        .map(|v| format!("{:.1}", v.to_degrees()))
        .collect();
    println!("angles (deg): {}", angles.join(", "));
}

/// The pre-grasp solve (see the crate docs).
fn pre_grasp(offset: f64) -> Result<(), Box<dyn std::error::Error>> {
    let spec = HandSpec::default();
    let kin = Kinematics::new(&spec)?;
    let lengths = *kin.lengths();
    let closed_deg = GraspKind::Sphere.closed_pose();
    let closed_rad = closed_deg.map(f64::to_radians);
    let closed = kin.forward(&closed_rad);
    let c = closed.fingertip_centroid();
    let radius = closed
        .fingertips
        .iter()
        .map(|t| (t - c).norm())
        .sum::<f64>()
        / 5.0
        - spec.tip_radius;
    let residuals = |x: &[f64]| -> (f64, [f64; 5], f64, f64) {
        let q: [f64; 20] = std::array::from_fn(|j| x[j]);
        let pose = kin.forward(&q);
        let gaps = pose
            .fingertips
            .map(|t| (t - c).norm() - radius - spec.tip_radius);
        let misses: [f64; 5] = std::array::from_fn(|i| (gaps[i] - offset) * 1e3);
        let depths = link_depths_mm(&spec, &lengths, &pose, &c, radius);
        let deepest = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mut cost = misses.iter().map(|m| m * m).sum::<f64>();
        cost += depths
            .iter()
            .map(|d| 100.0 * d.max(0.0).powi(2))
            .sum::<f64>();
        // the fingertips' centroid along the approach (angles interpolated to the closed pose)
        let mut worst_centroid = 0.0f64;
        for k in 0..5 {
            let s = f64::from(k) / 4.0;
            let qs: [f64; 20] = std::array::from_fn(|j| q[j] + s * (closed_rad[j] - q[j]));
            let e = (kin.forward(&qs).fingertip_centroid() - c).norm() * 1e3;
            worst_centroid = worst_centroid.max(e);
            cost += e * e;
        }
        for (qj, pj) in q.iter().zip(closed_deg) {
            cost += 0.01 * (qj.to_degrees() - pj).powi(2);
        }
        (cost, misses, deepest, worst_centroid)
    };
    let best = minimize(
        |x| residuals(x).0,
        &closed_rad,
        &cmaes_config(&spec, (&[], &[])),
    )?;
    let (cost, misses, deepest, worst_centroid) = residuals(&best.x);
    print_angles(&best.x);
    let misses: Vec<String> = misses.iter().map(|m| format!("{m:.2}")).collect();
    println!(
        "sphere radius {:.1} mm, offset {:.1} mm; cost {cost:.2}; tip gap misses (mm) {}; \
         centroid off the centre along the approach at most {worst_centroid:.2} mm; deepest phalanx {deepest:.2} mm",
        1e3 * radius,
        1e3 * offset,
        misses.join(", ")
    );
    Ok(())
}

struct Residuals {
    tip_gaps_mm: [f64; 5],
    centroid_mm: f64,
    deepest_link_mm: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    if std::env::args().nth(1).as_deref() == Some("pre-grasp") {
        let offset = match std::env::args().nth(2) {
            Some(s) => s.parse().map_err(|e| format!("OFFSET ({s:?}): {e}"))?,
            None => 0.01,
        };
        return pre_grasp(offset);
    }
    let arg = |i: usize, default: f64| -> Result<f64, Box<dyn std::error::Error>> {
        Ok(match std::env::args().nth(i) {
            Some(s) => s
                .parse()
                .map_err(|e| format!("argument {i} ({s:?}): {e}"))?,
            None => default,
        })
    };
    let (radius, w_centroid, w_keep) = (arg(1, 0.03)?, arg(2, 1.0)?, arg(3, 0.1)?);
    let spec = HandSpec::default();
    let kin = Kinematics::new(&spec)?;
    let lengths = *kin.lengths();
    let residuals = |x: &[f64]| -> (f64, Residuals) {
        let q: [f64; 20] = std::array::from_fn(|j| x[j]);
        let c = Point3::new(x[20], x[21], x[22]);
        let pose = kin.forward(&q);
        let mut cost = 0.0;
        let tip_gaps_mm = pose
            .fingertips
            .map(|t| ((t - c).norm() - radius - spec.tip_radius) * 1e3);
        cost += tip_gaps_mm.iter().map(|g| g * g).sum::<f64>();
        let centroid_mm = (pose.fingertip_centroid() - c).norm() * 1e3;
        cost += w_centroid * centroid_mm * centroid_mm;
        let mut deepest_link_mm = f64::NEG_INFINITY;
        for depth in link_depths_mm(&spec, &lengths, &pose, &c, radius) {
            deepest_link_mm = deepest_link_mm.max(depth);
            cost += 100.0 * depth.max(0.0).powi(2);
        }
        let palm = (spec.palm.half_extents[2] + radius + 0.002 - c.z) * 1e3;
        cost += 100.0 * palm.max(0.0).powi(2);
        for (qj, pj) in q.iter().zip(PREVIOUS) {
            cost += w_keep * (qj.to_degrees() - pj).powi(2);
        }
        let r = Residuals {
            tip_gaps_mm,
            centroid_mm,
            deepest_link_mm,
        };
        (cost, r)
    };
    let mut x0: Vec<f64> = PREVIOUS.iter().map(|d| d.to_radians()).collect();
    x0.extend([0.0, 0.05, 0.045]);
    let cfg = cmaes_config(&spec, (&[-0.05, -0.03, 0.0], &[0.05, 0.12, 0.12]));
    let best = minimize(|x| residuals(x).0, &x0, &cfg)?;
    let (cost, r) = residuals(&best.x);
    print_angles(&best.x);
    println!(
        "centre (m, palm frame): {:.4} {:.4} {:.4}",
        best.x[20], best.x[21], best.x[22]
    );
    let gaps: Vec<String> = r.tip_gaps_mm.iter().map(|g| format!("{g:.2}")).collect();
    println!(
        "cost {cost:.2}; tip gaps (mm) {}; centroid off the centre {:.2} mm; deepest phalanx {:.2} mm",
        gaps.join(", "),
        r.centroid_mm,
        r.deepest_link_mm
    );
    Ok(())
}
