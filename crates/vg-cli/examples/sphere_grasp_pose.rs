//! Solves the sphere grasp's keyframes (`vg_filter::synth::GraspKind::Sphere`): how they were
//! made.
//!
//! `cargo run --release -p vg-cli --example sphere_grasp_pose [RADIUS [W-CENTROID [W-KEEP]]]`
//! solves the closed pose; `... sphere_grasp_pose pre-grasp [OFFSET]` the pre-grasp pose.
//!
//! **Closed pose.** `vg_train::adapt::cage_sphere` (with no squeeze), the solve that also adapts
//! recorded references (`vgrasp adapt`): CMA-ES (`vg_cmaes`) over the 20 joint angles (inside the Table-1 limits less 2°) and the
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
use vg_hand::{HandSpec, Kinematics};
use vg_train::adapt::{CageWeights, cage_sphere, link_depths_mm};

/// The sphere keyframe before it was solved for, degrees: the starting point and the
/// regularisation's anchor.
const PREVIOUS: [f64; 20] = [
    30.0, 25.0, 25.0, 15.0, //
    38.0, -10.0, 42.0, 22.0, //
    40.0, 0.0, 45.0, 24.0, //
    40.0, 8.0, 44.0, 22.0, //
    38.0, 15.0, 40.0, 20.0, //
];

fn cmaes_config(spec: &HandSpec) -> CmaesConfig {
    let limits = spec.joint_limits_rad();
    let margin = 2f64.to_radians();
    let lower: Vec<f64> = limits.iter().map(|l| l[0] + margin).collect();
    let upper: Vec<f64> = limits.iter().map(|l| l[1] - margin).collect();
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
        let depths = link_depths_mm(&spec, &kin, &pose, &c, radius);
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
    let best = minimize(|x| residuals(x).0, &closed_rad, &cmaes_config(&spec))?;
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
    let weights = CageWeights {
        squeeze_mm: 0.0,
        centroid: w_centroid,
        keep: w_keep,
    };
    let best = cage_sphere(
        &HandSpec::default(),
        &PREVIOUS,
        Point3::new(0.0, 0.05, 0.045),
        radius,
        weights,
        1,
        200_000,
    )?;
    let angles: Vec<f64> = best.angles_deg.iter().map(|d| d.to_radians()).collect();
    print_angles(&angles);
    let [x, y, z] = best.centre;
    println!("centre (m, palm frame): {x:.4} {y:.4} {z:.4}");
    let gaps: Vec<String> = best
        .fit
        .tip_gaps_mm
        .iter()
        .map(|g| format!("{g:.2}"))
        .collect();
    println!(
        "cost {:.2}; tip gaps (mm) {}; centroid off the centre {:.2} mm; deepest phalanx {:.2} mm",
        best.cost,
        gaps.join(", "),
        best.fit.centroid_mm,
        best.fit.deepest_link_mm
    );
    Ok(())
}
