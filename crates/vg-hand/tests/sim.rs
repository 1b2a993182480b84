//! The simulated hand against its limits, its motors and the kinematic reference hand.

use nalgebra::Point3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use vg_hand::{
    HandBuilder, HandSim, HandSpec, JOINT_NAMES, LINK_NAMES, NUM_JOINTS, NUM_LINKS, SimConfig,
};

/// The default physics step, s: every test runs at it, so they check the dt the hand runs at.
fn dt() -> f64 {
    SimConfig::default().dt
}

/// Physics steps in `seconds` at the default dt.
fn steps(seconds: f64) -> usize {
    (seconds / dt()).round() as usize
}

fn sim() -> HandSim {
    HandBuilder::new(HandSpec::default()).build().unwrap()
}

fn deg(r: f64) -> f64 {
    r.to_degrees()
}

/// Random angles inside the limits, keeping `margin` (a fraction of each range) from both ends.
fn random_angles(
    rng: &mut Pcg64,
    limits: &[[f64; 2]; NUM_JOINTS],
    margin: f64,
) -> [f64; NUM_JOINTS] {
    std::array::from_fn(|j| {
        let [lo, hi] = limits[j];
        let m = margin * (hi - lo);
        rng.random_range(lo + m..hi - m)
    })
}

fn assert_within_limits(sim: &HandSim, tol_deg: f64, when: &str) {
    let q = sim.joint_angles();
    for (j, [lo, hi]) in sim.hand().joint_limits().iter().enumerate() {
        assert!(
            q[j] >= lo - tol_deg.to_radians() && q[j] <= hi + tol_deg.to_radians(),
            "{when}: {} = {:.2} deg outside [{:.1}, {:.1}]",
            JOINT_NAMES[j],
            deg(q[j]),
            deg(*lo),
            deg(*hi)
        );
    }
}

#[test]
fn joint_limits_hold_under_full_motor_effort() {
    let mut sim = sim();
    let vmax = sim.hand().spec().motor.max_velocity;
    for sign in [1.0, -1.0, 1.0] {
        sim.set_joint_velocity_targets(&[sign * vmax; NUM_JOINTS]);
        for step in 0..steps(1.0) {
            sim.step();
            assert_within_limits(&sim, 1.0, &format!("sign {sign}, step {step}"));
        }
        // one second at full speed reaches the limit on every joint
        let q = sim.joint_angles();
        for (j, [lo, hi]) in sim.hand().joint_limits().iter().enumerate() {
            let end = if sign > 0.0 { *hi } else { *lo };
            assert!(
                (q[j] - end).abs() < 1f64.to_radians(),
                "{} = {:.2} deg, limit {:.1}",
                JOINT_NAMES[j],
                deg(q[j]),
                deg(end)
            );
        }
    }
}

#[test]
fn joint_limits_hold_with_the_palm_facing_down() {
    // gravity now pulls the fingers open and the thumb sideways: each joint at each end
    let pose = nalgebra::Isometry3::rotation(nalgebra::Vector3::x() * std::f64::consts::PI);
    let mut sim = HandBuilder::new(HandSpec::default())
        .palm_pose(pose)
        .build()
        .unwrap();
    let vmax = sim.hand().spec().motor.max_velocity;
    for j in 0..NUM_JOINTS {
        for sign in [1.0, -1.0] {
            let mut v = [0.0; NUM_JOINTS];
            v[j] = sign * vmax;
            sim.set_joint_velocity_targets(&v);
            for step in 0..steps(0.5) {
                sim.step();
                assert_within_limits(
                    &sim,
                    1.0,
                    &format!("{} sign {sign} step {step}", JOINT_NAMES[j]),
                );
            }
        }
    }
}

#[test]
fn random_velocity_targets_never_give_nan() {
    let mut sim = sim();
    let vmax = sim.hand().spec().motor.max_velocity;
    let mut rng = Pcg64::seed_from_u64(7);
    let control = steps(1.0 / 30.0);
    for step in 0..10_000 {
        if step % control == 0 {
            let v: [f64; NUM_JOINTS] = std::array::from_fn(|_| rng.random_range(-vmax..vmax));
            sim.set_joint_velocity_targets(&v);
        }
        sim.step();
        assert!(sim.is_finite(), "non-finite state at step {step}");
        if step % (4 * control) == 0 {
            assert_within_limits(&sim, 1.0, &format!("step {step}"));
        }
    }
}

#[test]
fn same_seed_gives_bit_identical_trajectories() {
    let run = || {
        let mut sim = sim();
        let mut rng = Pcg64::seed_from_u64(11);
        let mut out = Vec::new();
        for step in 0..steps(5.0) {
            if step % steps(1.0 / 30.0) == 0 {
                let v: [f64; NUM_JOINTS] = std::array::from_fn(|_| rng.random_range(-4.0..4.0));
                sim.set_joint_velocity_targets(&v);
            }
            sim.step();
            out.extend(sim.joint_angles().map(f64::to_bits));
        }
        out
    };
    assert_eq!(run(), run());
}

#[test]
fn motors_track_commanded_velocity() {
    let mut sim = sim();
    let limits = *sim.hand().joint_limits();
    for v in [1.0, -1.0, 2.5, -2.5] {
        // start 10% into the range on the side the joint moves away from
        let start: [f64; NUM_JOINTS] = std::array::from_fn(|j| {
            let [lo, hi] = limits[j];
            if v > 0.0 {
                lo + 0.1 * (hi - lo)
            } else {
                hi - 0.1 * (hi - lo)
            }
        });
        sim.set_joint_angles(&start);
        sim.set_joint_velocity_targets(&[v; NUM_JOINTS]);
        let mut sum = [0.0; NUM_JOINTS];
        let mut n = 0.0;
        for step in 0..steps(0.2) {
            sim.step();
            // mid-range: after the 50 ms start and before any joint nears its other end
            // (0.2 s at 2.5 rad/s is 0.5 rad, under 80% of the smallest range, 40 degrees)
            if step >= steps(0.05) {
                let q = sim.joint_angles();
                let w = sim.joint_velocities();
                for j in 0..NUM_JOINTS {
                    let [lo, hi] = limits[j];
                    assert!(q[j] > lo && q[j] < hi, "{} left mid-range", JOINT_NAMES[j]);
                    sum[j] += w[j];
                }
                n += 1.0;
            }
        }
        for j in 0..NUM_JOINTS {
            let mean = sum[j] / n;
            assert!(
                (mean - v).abs() < 0.1 * v.abs(),
                "{}: commanded {v} rad/s, measured {mean:.3} rad/s",
                JOINT_NAMES[j]
            );
        }
    }
}

fn max_link_error(sim: &HandSim, angles: &[f64; NUM_JOINTS]) -> (f64, f64) {
    let reference = sim.hand().kinematics().forward(angles);
    let links = sim.link_poses();
    let mut pos: f64 = 0.0;
    let mut rot: f64 = 0.0;
    for (link, want) in links.iter().zip(&reference.links) {
        pos = pos.max((link.translation.vector - want.translation.vector).norm());
        rot = rot.max(link.rotation.angle_to(&want.rotation));
    }
    for (tip, want) in sim.fingertips().iter().zip(&reference.fingertips) {
        pos = pos.max((tip - want).norm());
    }
    (pos, rot)
}

#[test]
fn simulated_hand_matches_kinematics_at_rest() {
    let sim = sim();
    let (pos, rot) = max_link_error(&sim, &[0.0; NUM_JOINTS]);
    assert!(pos < 1e-6 && rot < 1e-5, "pos {pos} m, rot {rot} rad");
    assert_eq!(sim.joint_angles(), [0.0; NUM_JOINTS]);
}

#[test]
fn position_targets_hold_poses_like_the_kinematic_hand() {
    let mut sim = sim();
    let limits = *sim.hand().joint_limits();
    let mut rng = Pcg64::seed_from_u64(3);
    let mut sets = vec![[0.0; NUM_JOINTS]];
    // a closed fist, and random poses
    sets.push(std::array::from_fn(|j| {
        if j % 4 == 1 { 0.0 } else { limits[j][1] * 0.9 }
    }));
    for _ in 0..3 {
        sets.push(random_angles(&mut rng, &limits, 0.05));
    }
    for target in sets {
        sim.set_joint_position_targets(&target);
        for _ in 0..steps(1.0) {
            sim.step();
        }
        let q = sim.joint_angles();
        for j in 0..NUM_JOINTS {
            assert!(
                (q[j] - target[j]).abs() < 0.5f64.to_radians(),
                "{}: target {:.2} deg, held {:.2} deg",
                JOINT_NAMES[j],
                deg(target[j]),
                deg(q[j])
            );
        }
        let (pos, rot) = max_link_error(&sim, &target);
        assert!(
            pos < 1e-3,
            "links {pos} m from the kinematic hand at the target"
        );
        assert!(
            rot < 0.5f64.to_radians(),
            "links {rot} rad from the kinematic hand"
        );
        // and the body frames are exactly the kinematic frames of the measured angles
        let (pos, rot) = max_link_error(&sim, &q);
        assert!(pos < 2e-5 && rot < 1e-4, "pos {pos}, rot {rot}");
    }
}

#[test]
fn set_joint_angles_places_the_hand() {
    let mut sim = sim();
    let limits = *sim.hand().joint_limits();
    let mut rng = Pcg64::seed_from_u64(5);
    let q = random_angles(&mut rng, &limits, 0.0);
    sim.set_joint_angles(&q);
    let got = sim.joint_angles();
    for j in 0..NUM_JOINTS {
        assert!((got[j] - q[j]).abs() < 1e-5, "{}", JOINT_NAMES[j]);
    }
    assert!(sim.joint_velocities().iter().all(|v| *v == 0.0));
    let (pos, rot) = max_link_error(&sim, &q);
    assert!(pos < 2e-5 && rot < 1e-4, "pos {pos}, rot {rot}");
    // out-of-range requests are clamped into the limits
    sim.set_joint_angles(&[10.0; NUM_JOINTS]);
    let got = sim.joint_angles();
    for j in 0..NUM_JOINTS {
        assert!((got[j] - limits[j][1]).abs() < 1e-5);
    }
}

#[test]
fn link_velocities_match_kinematic_finite_differences() {
    let mut sim = sim();
    let limits = *sim.hand().joint_limits();
    let mut rng = Pcg64::seed_from_u64(9);
    sim.set_joint_angles(&random_angles(&mut rng, &limits, 0.3));
    let v: [f64; NUM_JOINTS] = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
    sim.set_joint_velocity_targets(&v);
    for _ in 0..steps(0.05) {
        sim.step();
    }
    let before = sim.joint_angles();
    sim.step();
    let after = sim.joint_angles();
    let got = sim.link_velocities();
    let want = sim
        .hand()
        .kinematics()
        .link_velocities(&before, &after, dt());
    for i in 0..NUM_LINKS {
        let el = (got[i].linear - want[i].linear).norm();
        let ea = (got[i].angular - want[i].angular).norm();
        // semi-implicit Euler: the step's displacement is dt times the new velocity, up to the
        // curvature of the rotation over one step
        assert!(
            el < 0.02 * want[i].linear.norm() + 1e-3,
            "{} linear {el}",
            LINK_NAMES[i]
        );
        assert!(
            ea < 0.02 * want[i].angular.norm() + 1e-2,
            "{} angular {ea}",
            LINK_NAMES[i]
        );
    }
}

#[test]
fn palm_pose_moves_the_whole_hand() {
    let pose = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.1, -0.2, 0.3),
        nalgebra::Vector3::new(0.3, -1.0, 0.5),
    );
    let mut sim = HandBuilder::new(HandSpec::default())
        .palm_pose(pose)
        .build()
        .unwrap();
    let (pos, rot) = max_link_error(&sim, &[0.0; NUM_JOINTS]);
    assert!(pos < 1e-6 && rot < 1e-5, "pos {pos}, rot {rot}");
    let world_tip = sim.hand().fingertips_world(sim.world())[2];
    let want: Point3<f64> = pose
        * sim
            .hand()
            .kinematics()
            .forward(&[0.0; NUM_JOINTS])
            .fingertips[2];
    assert!((world_tip - want).norm() < 1e-6);
    // holding a pose works in any orientation
    let limits = *sim.hand().joint_limits();
    let target: [f64; NUM_JOINTS] =
        std::array::from_fn(|j| 0.5f64.clamp(limits[j][0], limits[j][1]));
    sim.set_joint_position_targets(&target);
    for _ in 0..steps(1.0) {
        sim.step();
    }
    let (pos, _) = max_link_error(&sim, &target);
    assert!(pos < 1e-3, "{pos}");
}

#[test]
fn moving_the_palm_carries_the_fingers_and_keeps_their_motion() {
    // two hands closing at the same velocity targets, one of them moved 1 mm a step
    let mut still = sim();
    let mut moving = sim();
    let target: [f64; NUM_JOINTS] = std::array::from_fn(|j| if j % 4 == 1 { 0.0 } else { 1.0 });
    still.set_joint_velocity_targets(&target);
    moving.set_joint_velocity_targets(&target);
    let start = moving.hand().palm_pose();
    let n = steps(0.3);
    for k in 1..=n {
        let shift = nalgebra::Translation3::new(0.001 * k as f64, -0.0005 * k as f64, 0.0);
        moving.set_palm_pose(shift * start);
        still.step();
        moving.step();
    }
    // in the palm frame the two hands are the same (within the f32 world)
    let (a, b) = (still.link_poses(), moving.link_poses());
    for i in 0..NUM_LINKS {
        let d = (a[i].translation.vector - b[i].translation.vector).norm();
        assert!(d < 1e-4, "{}: {d} m apart in the palm frame", LINK_NAMES[i]);
    }
    let (va, vb) = (still.joint_velocities(), moving.joint_velocities());
    for j in 0..NUM_JOINTS {
        assert!(
            (va[j] - vb[j]).abs() < 1e-2,
            "{}: {} against {} rad/s",
            JOINT_NAMES[j],
            va[j],
            vb[j]
        );
    }
    // and in the world the moved hand is where its palm went
    let tip_still = still.hand().fingertips_world(still.world())[1];
    let tip_moved = moving.hand().fingertips_world(moving.world())[1];
    let want = nalgebra::Vector3::new(0.001 * n as f64, -0.0005 * n as f64, 0.0);
    assert!(
        ((tip_moved - tip_still) - want).norm() < 1e-4,
        "{:?}",
        tip_moved - tip_still
    );
    assert!(
        moving.joint_angles()[2] > 0.2,
        "the fingers closed while the palm moved"
    );
}

#[test]
fn closed_hand_holds_a_sphere_against_gravity() {
    use rapier3d::prelude::{ColliderBuilder, RigidBodyBuilder, Vector};
    // palm facing the floor, its underside 0.5 mm into the top of a 3.5 cm, 0.1 kg sphere
    let r = 0.035;
    let palm = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 2.0 * r + 0.0095),
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::PI,
        ),
    );
    let mut sim = HandBuilder::new(HandSpec::default())
        .palm_pose(palm)
        .build()
        .unwrap();
    let floor = sim.insert_scene(
        ColliderBuilder::cuboid(1.0, 1.0, 0.05)
            .translation(Vector::new(0.0, 0.0, -0.05))
            .friction(1.0),
    );
    let (ball, _) = sim.insert_object(
        RigidBodyBuilder::dynamic().translation(Vector::new(0.0, -0.02, r as f32)),
        ColliderBuilder::ball(r as f32).mass(0.1).friction(1.0),
    );
    // close every flexion joint at 2 rad/s for 2 s
    let close: [f64; NUM_JOINTS] = std::array::from_fn(|j| if j % 4 == 1 { 0.0 } else { 2.0 });
    sim.set_joint_velocity_targets(&close);
    for _ in 0..steps(2.0) {
        sim.step();
    }
    let held = sim.world().bodies[ball].translation();
    sim.world_mut().remove_collider(floor);
    for _ in 0..steps(1.0) {
        sim.step();
        assert!(sim.is_finite());
    }
    let moved = (sim.world().bodies[ball].translation() - held).length();
    assert!(
        moved < 0.02,
        "the sphere slipped {moved} m in 1 s without the floor"
    );
}
