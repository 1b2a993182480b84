//! Behaviour of the grasp environment and the pool (issue 3).

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use vg_env::{
    ACT_DIM, ActionMode, EnvConfig, EnvPool, GraspEnv, HoldGrip, HoldResult, OBS_DIM, ObjectKind,
    check_env,
};
use vg_filter::Motion;
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::HandSpec;

fn reference() -> Motion {
    keyframed(GraspKind::Sphere, 30.0, 2.0)
}

/// Joint-velocity targets that track the reference: a P controller on the next frame.
fn tracking_action(env: &GraspEnv) -> [f64; ACT_DIM] {
    let (sim, reference) = env.joint_angles().unwrap();
    std::array::from_fn(|j| 8.0 * (reference[j] - sim[j]))
}

#[test]
fn an_episode_has_the_documented_shape() {
    let reference = reference();
    let mut env = GraspEnv::new(EnvConfig::default(), HandSpec::default(), &reference).unwrap();
    assert_eq!(env.episode_steps(), 59);
    let obs = env.reset(Some(3)).to_vec();
    assert_eq!(obs.len(), OBS_DIM);
    assert!(obs.iter().all(|v| v.is_finite()));
    assert_eq!(obs[195], 0.0, "phase starts at 0");
    let lambda = obs[196];
    assert!((0.5..=1.0).contains(&lambda));
    let mut steps = 0;
    let info = loop {
        let s = env.step(&[1.0; ACT_DIM]).unwrap();
        steps += 1;
        assert!(s.obs.iter().all(|v| v.is_finite()));
        if s.terminated || s.truncated {
            assert!(s.truncated && !s.terminated, "the time limit truncates");
            assert_eq!(s.obs[195], 1.0);
            break s.info.episode.unwrap();
        }
    };
    assert_eq!(steps, 59);
    assert_eq!(info.length, 59);
    assert!((0.0..=1.0).contains(&info.sim));
    // η exists only at a step with all five tips in contact, and is then that step's
    assert_eq!(info.eta.map(|e| e.step), info.all_tips_step);
    assert!(
        info.eta
            .is_none_or(|e| e.value.is_finite() && e.value >= 0.0)
    );
    // a tip has a first contact when it touched at all, and by the grasp every tip had one
    for (first, steps) in info
        .tip_first_contact_step
        .iter()
        .zip(info.tip_contact_steps)
    {
        assert_eq!(first.is_some(), steps > 0, "{info:?}");
        if let Some(g) = info.all_tips_step {
            assert!(first.is_some_and(|f| f <= g), "{info:?}");
        }
    }
    assert!(
        env.step(&[0.0; ACT_DIM]).is_err(),
        "stepping a finished episode is an error"
    );
}

#[test]
fn nan_actions_are_errors() {
    let mut env = GraspEnv::new(EnvConfig::default(), HandSpec::default(), &reference()).unwrap();
    env.reset(Some(0));
    let mut a = [0.0; ACT_DIM];
    a[7] = f64::NAN;
    let e = env.step(&a).unwrap_err().to_string();
    assert!(e.contains("index_dist_x") && e.contains("NaN"), "{e}");
}

fn track(lambda: f64) -> (vg_env::EpisodeInfo, GraspEnv) {
    let mut env = sphere_env(EnvConfig::default(), lambda);
    let ep = loop {
        let a = tracking_action(&env);
        let s = env.step(&a).unwrap();
        if s.truncated || s.terminated {
            break s.info.episode.unwrap();
        }
    };
    (ep, env)
}

#[test]
fn tracking_the_reference_closes_on_the_object_without_penetrating() {
    let (ep, mut env) = track(0.75);
    let touching = ep.tip_contact_steps.iter().filter(|&&n| n > 0).count();
    assert!(
        touching >= 3,
        "the closing fingers meet the sphere: {:?}",
        ep.tip_contact_steps
    );
    assert!(
        ep.max_penetration_mm <= 1.0,
        "penetration {} mm",
        ep.max_penetration_mm
    );
    assert!(
        ep.max_limit_violation_deg <= 1.0,
        "limit violation {} deg",
        ep.max_limit_violation_deg
    );
    let hold = env.hold_test(vg_env::HOLD_SECONDS).unwrap();
    assert!(hold.displacement.is_finite());
}

/// An environment with `cfg` on the reference and a sphere of size `lambda`, reset with seed 1.
fn sphere_env(mut cfg: EnvConfig, lambda: f64) -> GraspEnv {
    cfg.object.kinds = vec![ObjectKind::Sphere];
    cfg.object.lambda_range = [lambda, lambda];
    let mut env = GraspEnv::new(cfg, HandSpec::default(), &reference()).unwrap();
    env.reset(Some(1));
    env
}

/// The reference played by the `residual` feedforward alone (zero actions) on a sphere, then
/// the hold test with `grip` (2 s, at the training solver settings).
fn feedforward_hold(lambda: f64, grip: HoldGrip) -> HoldResult {
    let cfg = EnvConfig {
        action_mode: ActionMode::Residual,
        hold_grip: grip,
        ..EnvConfig::default()
    };
    let mut env = sphere_env(cfg, lambda);
    loop {
        let s = env.step(&[0.0; ACT_DIM]).unwrap();
        if s.truncated || s.terminated {
            break;
        }
    }
    env.hold_test(vg_env::HOLD_SECONDS).unwrap()
}

#[test]
fn the_hold_test_passes_a_closed_grip_and_fails_an_open_hand() {
    // the reference closes onto the sphere it was solved for (λ 0.75) inside a slightly larger
    // one: the feedforward keeps pressing toward it, so the sphere stays within 5 mm of the palm
    let keep = feedforward_hold(0.8, HoldGrip::KeepControl);
    assert!(
        keep.success && keep.at_training_solver && keep.solver == [4, 4],
        "kept grip: {keep:?}"
    );
    // a hand that never closes (zero velocity targets) lets the sphere fall out
    let mut env = sphere_env(EnvConfig::default(), 0.8);
    while env.step(&[0.0; ACT_DIM]).unwrap().info.episode.is_none() {}
    let open = env.hold_test(vg_env::HOLD_SECONDS).unwrap();
    assert!(
        !open.success && open.displacement > 0.05,
        "open hand: {open:?}"
    );
}

#[test]
fn the_hold_rule_needs_both_a_small_displacement_and_a_slow_object() {
    assert!(HoldResult::passes(0.004, 0.005));
    // 6 mm relative to the palm fails, however still the object is at the end
    assert!(!HoldResult::passes(0.006, 0.0));
    // within 5 mm but still sliding at 2 cm/s fails
    assert!(!HoldResult::passes(0.004, 0.02));
    assert!(!HoldResult::passes(f64::INFINITY, f64::INFINITY));
}

#[test]
fn tracking_the_reference_is_similar_to_it() {
    // a small sphere leaves the reference motion free
    let (ep, _) = track(0.3);
    assert!(ep.sim > 0.9, "Sim {}", ep.sim);
}

fn run_pool(threads: usize) -> Vec<u32> {
    let cfg = EnvConfig::default();
    let mut pool = EnvPool::new(4, threads, &cfg, &HandSpec::default(), &reference()).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    let mut trace = Vec::new();
    pool.reset(Some(5));
    trace.extend(pool.obs.iter().map(|v| v.to_bits()));
    let mut actions = vec![0.0f32; 4 * ACT_DIM];
    for _ in 0..130 {
        for a in actions.iter_mut() {
            *a = rng.random_range(-4.0..4.0);
        }
        pool.step(&actions).unwrap();
        trace.extend(pool.obs.iter().map(|v| v.to_bits()));
        trace.extend(pool.rewards.iter().map(|v| v.to_bits()));
        trace.extend(pool.truncated.iter().map(|&t| t as u32));
    }
    trace
}

#[test]
fn pool_results_do_not_depend_on_threads() {
    let one = run_pool(1);
    let two = run_pool(2);
    assert_eq!(one.len(), two.len());
    assert!(one == two, "1 and 2 threads differ");
    assert_eq!(run_pool(2), two, "same seed, same trajectories");
}

#[test]
fn random_actions_never_give_nan() {
    // 100,000 physics steps
    let cfg = EnvConfig::default();
    let control_steps = 100_000 / cfg.substeps;
    let mut pool = EnvPool::new(8, 2, &cfg, &HandSpec::default(), &reference()).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(99);
    pool.reset(Some(1));
    let mut actions = vec![0.0f32; 8 * ACT_DIM];
    let mut blowups = 0;
    for _ in 0..control_steps / 8 {
        for a in actions.iter_mut() {
            *a = rng.random_range(-4.0..4.0);
        }
        pool.step(&actions).unwrap();
        assert!(pool.obs.iter().all(|v| v.is_finite()));
        blowups += pool
            .infos
            .iter()
            .filter(|i| i.episode.is_some_and(|e| e.blew_up))
            .count();
    }
    assert_eq!(blowups, 0);
}

#[test]
fn bad_configs_name_the_field() {
    let r = reference();
    let mut cfg = EnvConfig::default();
    cfg.object.lambda_range = [0.0, 1.0];
    let e = GraspEnv::new(cfg, HandSpec::default(), &r)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("lambda-range") && e.contains("> 0"), "{e}");
    let mut cfg = EnvConfig::default();
    cfg.object.lambda_range = [1.0, 0.5];
    let e = GraspEnv::new(cfg, HandSpec::default(), &r)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("above max"), "{e}");
    assert!(
        "torus"
            .parse::<ObjectKind>()
            .unwrap_err()
            .to_string()
            .contains("unknown object")
    );
    let cfg = EnvConfig {
        control_hz: -1.0,
        ..Default::default()
    };
    assert!(
        GraspEnv::new(cfg, HandSpec::default(), &r)
            .err()
            .unwrap()
            .to_string()
            .contains("control-hz")
    );
    for (cfg, field) in [
        (
            EnvConfig {
                pgs_iterations: 0,
                ..Default::default()
            },
            "env.pgs-iterations",
        ),
        (
            EnvConfig {
                static_contact_frequency: f64::NAN,
                ..Default::default()
            },
            "static-contact-frequency",
        ),
        (
            EnvConfig {
                soft_ccd_prediction: -0.01,
                ..Default::default()
            },
            "env.soft-ccd-prediction",
        ),
        (
            EnvConfig {
                hold_solver: Some([4, 0]),
                ..Default::default()
            },
            "env.hold-solver",
        ),
    ] {
        let e = GraspEnv::new(cfg, HandSpec::default(), &r)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    let mut cfg = EnvConfig::default();
    cfg.object.cylinder_length = 0.0;
    let e = GraspEnv::new(cfg, HandSpec::default(), &r)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("object.cylinder-length"), "{e}");
    let mut env = GraspEnv::new(EnvConfig::default(), HandSpec::default(), &r).unwrap();
    assert!(env.set_object(ObjectKind::Cube, -0.3).is_err());
    let _ = OBS_DIM;
}

#[test]
fn every_object_and_hand_passes_check_env() {
    for kind in ObjectKind::ALL {
        for hand in ["normal", "irregular"] {
            let spec = hand.parse::<vg_hand::Morphology>().unwrap().spec();
            let mut env = GraspEnv::new(EnvConfig::default(), spec, &reference()).unwrap();
            env.set_object(kind, 0.6).unwrap();
            check_env(&mut env, 4).unwrap_or_else(|e| panic!("{} / {hand}: {e}", kind.name()));
        }
    }
}

#[test]
fn the_scene_snapshot_matches_the_reference_at_reset_and_follows_the_episode() {
    let reference = reference();
    let mut env = GraspEnv::new(EnvConfig::default(), HandSpec::default(), &reference).unwrap();
    assert!(env.scene_state().is_none(), "no scene before reset");
    env.set_object(ObjectKind::Cylinder, 0.8).unwrap();
    env.reset(Some(1));
    let s0 = env.scene_state().unwrap();
    assert_eq!((s0.step, s0.time), (0, 0.0));
    // the hand starts at the reference's first frame
    for (a, b) in s0.links.iter().zip(&s0.reference_links) {
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-4);
    }
    // the tips are the ends of the distal phalanges
    for f in 0..5 {
        let l = &s0.links[3 * f + 2];
        let end = l * nalgebra::Point3::new(0.0, s0.hand.links[3 * f + 2].length, 0.0);
        assert!((end - s0.tips[f]).norm() < 1e-4, "tip {f}");
    }
    assert_eq!(s0.object.kind, ObjectKind::Cylinder);
    assert!((s0.object.size - 0.8 * 0.08).abs() < 1e-12);
    // a cylinder as long as it is wide: half extents of half the size on each axis
    let length = vg_env::ObjectConfig::default().cylinder_length;
    assert!((s0.object.half_extents[1] - 0.5 * length * s0.object.size).abs() < 1e-12);
    assert!((s0.object.half_extents[0] - 0.5 * s0.object.size).abs() < 1e-12);
    // the object sits below the palm (palmar side down)
    assert!(s0.object_com().z < s0.palm.translation.vector.z);
    for _ in 0..10 {
        let a = tracking_action(&env);
        env.step(&a).unwrap();
    }
    let s = env.scene_state().unwrap();
    assert_eq!(s.step, 10);
    assert!((s.time - 10.0 / 30.0).abs() < 1e-12);
    let (sim, refa) = env.joint_angles().unwrap();
    assert_eq!(s.joint_angles, sim);
    assert_eq!(s.reference_angles, refa);
    assert!((s.centroid_distance() - (s.tip_centroid - s.object_com()).norm()).abs() < 1e-15);
}

/// The sphere grasp's closed keyframe is a grasp of the λ = 0.75 sphere on the default hand:
/// placed where the environment places it (the fingertips' centroid), a 6 cm sphere has every
/// fingertip ball on its surface within 2 mm and no phalanx capsule more than 1 mm inside it,
/// and it clears the palm. So tracking the reference and grasping the object agree there
/// (`crates/vg-cli/examples/sphere_grasp_pose.rs` solved the keyframe).
#[test]
fn the_sphere_keyframe_cages_a_six_centimetre_sphere() {
    use nalgebra::Point3;
    let spec = HandSpec::default();
    let kin = vg_hand::Kinematics::new(&spec).unwrap();
    let q = GraspKind::Sphere.closed_pose().map(f64::to_radians);
    let pose = kin.forward(&q);
    let centre = pose.fingertip_centroid();
    let radius = 0.75 * 0.5 * vg_env::ObjectConfig::default().base_size;
    for (f, tip) in pose.fingertips.iter().enumerate() {
        let gap = (tip - centre).norm() - radius - spec.tip_radius;
        assert!(
            gap.abs() < 0.002,
            "tip {f}: {:.2} mm off the surface",
            gap * 1e3
        );
    }
    for (l, link) in pose.links.iter().enumerate() {
        let finger = spec.finger(vg_hand::FINGERS[l / 3]);
        let (len, r) = (kin.lengths()[l / 3][l % 3], finger.radii[l % 3]);
        // the capsule's axis, short of the tip ball on the distal phalanx
        let end = if l % 3 == 2 { 0.5 * len } else { len };
        let (a, b) = (link * Point3::origin(), link * Point3::new(0.0, end, 0.0));
        let ab = b - a;
        let t = ((centre - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
        let depth = radius + r - (centre - (a + ab * t)).norm();
        assert!(
            depth < 0.001,
            "link {l}: {:.2} mm inside the sphere",
            depth * 1e3
        );
    }
    assert!(
        centre.z - radius > spec.palm.half_extents[2],
        "clear of the palm"
    );
}

/// The sphere grasp closes through its pre-grasp pose
/// ([`GraspKind::pre_grasp_pose`]), so the five fingertips reach the sphere its closed
/// keyframe cages together, with their centroid on its centre: on the kinematic hand, at the
/// first frame where all five tip balls are within the contact tolerance of a sphere placed
/// where the environment places it, η (Eq. 19) is under 1% at λ 0.75 and 0.9 (closing straight
/// from the open hand it was 8% and 19%).
#[test]
fn the_sphere_reference_closes_all_five_tips_onto_the_centre() {
    let spec = HandSpec::default();
    let kin = vg_hand::Kinematics::new(&spec).unwrap();
    let motion = keyframed(GraspKind::Sphere, 30.0, 3.0);
    let poses: Vec<_> = motion
        .frames
        .iter()
        .map(|f| kin.forward(&f.map(f64::to_radians)))
        .collect();
    let centre = kin
        .forward(&GraspKind::Sphere.closed_pose().map(f64::to_radians))
        .fingertip_centroid();
    let tolerance = EnvConfig::default().contact_tolerance;
    for lambda in [0.75, 0.9] {
        let size = lambda * vg_env::ObjectConfig::default().base_size;
        let touches = |t: &nalgebra::Point3<f64>| {
            (t - centre).norm() - 0.5 * size - spec.tip_radius < tolerance
        };
        let first = poses
            .iter()
            .position(|p| p.fingertips.iter().all(touches))
            .unwrap_or_else(|| panic!("λ {lambda}: the five tips never reach the sphere"));
        let eta = (poses[first].fingertip_centroid() - centre).norm() / size;
        assert!(
            eta < 0.01,
            "λ {lambda}: η {:.2}% at the first all-tips frame {first}",
            100.0 * eta
        );
    }
}

#[test]
fn observe_object_appends_the_offset_of_the_object_from_the_tip_centroid() {
    let mut cfg = EnvConfig {
        observe_object: true,
        ..EnvConfig::default()
    };
    cfg.object.position_noise = 0.005;
    let mut env = GraspEnv::new(cfg.clone(), HandSpec::default(), &reference()).unwrap();
    assert_eq!(env.obs_dim(), vg_env::OBS_DIM_OBJECT);
    check_env(&mut env, 4).unwrap();
    let mut plain = GraspEnv::new(
        EnvConfig {
            observe_object: false,
            ..cfg.clone()
        },
        HandSpec::default(),
        &reference(),
    )
    .unwrap();
    let a = env.reset(Some(2)).to_vec();
    let b = plain.reset(Some(2)).to_vec();
    assert_eq!(
        &a[..OBS_DIM],
        &b[..],
        "the paper's 199 values come first, unchanged"
    );
    for _ in 0..20 {
        let a = env.step(&[0.5; ACT_DIM]).unwrap().obs.to_vec();
        let s = env.scene_state().unwrap();
        let inv = s.palm.inverse();
        let want = inv * s.object_com() - inv * s.tip_centroid;
        for k in 0..3 {
            assert!((f64::from(a[OBS_DIM + k]) - want[k]).abs() < 1e-6, "{k}");
        }
        // its length is d^c
        let norm = a[OBS_DIM..].iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - a[198]).abs() < 1e-6);
    }
    let mut pool = EnvPool::new(3, 1, &cfg, &HandSpec::default(), &reference()).unwrap();
    assert_eq!(pool.obs_dim(), vg_env::OBS_DIM_OBJECT);
    pool.reset(Some(1));
    pool.step(&[0.0; 3 * ACT_DIM]).unwrap();
    assert_eq!(pool.obs.len(), 3 * vg_env::OBS_DIM_OBJECT);
    assert!(pool.obs.iter().all(|v| v.is_finite()));
}

/// The reference played by the `residual` feedforward alone (zero actions) onto a cylinder of
/// `length` diameters at λ = 0.75: the episode's summary.
fn feedforward_on_cylinder(length: f64) -> vg_env::EpisodeInfo {
    let mut cfg = EnvConfig {
        action_mode: ActionMode::Residual,
        ..EnvConfig::default()
    };
    cfg.object.kinds = vec![ObjectKind::Cylinder];
    cfg.object.lambda_range = [0.75, 0.75];
    cfg.object.cylinder_length = length;
    let mut env = GraspEnv::new(cfg, HandSpec::default(), &reference()).unwrap();
    env.reset(Some(1));
    loop {
        let s = env.step(&[0.0; ACT_DIM]).unwrap();
        if let Some(e) = s.info.episode {
            return e;
        }
    }
}

#[test]
fn the_sphere_grasp_closes_on_the_default_cylinder() {
    let e = feedforward_on_cylinder(vg_env::ObjectConfig::default().cylinder_length);
    // the thumb and three fingers press on it; the little finger only comes near (within
    // contact-tolerance), so by physical contact the feedforward alone never grasps it
    let pressing = e.tip_contact_steps.iter().filter(|&&n| n > 0).count();
    assert_eq!(
        e.tip_first_contact_step.iter().flatten().count(),
        pressing,
        "{:?}",
        e.tip_first_contact_step
    );
    assert!(
        e.sim > 0.95 && pressing == 4 && e.eta.is_none(),
        "default cylinder: Sim {:.1}%, tips in contact for {:?} steps, η {:?}",
        100.0 * e.sim,
        e.tip_contact_steps,
        e.eta
    );
    // a cylinder 1.5 diameters long blocks the thumb and the little finger at their knuckles
    let long = feedforward_on_cylinder(1.5);
    assert!(
        long.sim < 0.7,
        "1.5 diameters: Sim {:.1}%",
        100.0 * long.sim
    );
}

/// Every finger closing at full speed (velocity actions of 4 rad/s on every joint, the
/// abduction at 0 or ±4 rad/s) onto the fixed sphere: the deepest penetration of any hand
/// collider over the episode, mm.
fn full_effort_penetration(lambda: f64, abduction: f64, soft_ccd: f64) -> f64 {
    let cfg = EnvConfig {
        action_mode: ActionMode::Velocity,
        soft_ccd_prediction: soft_ccd,
        ..EnvConfig::default()
    };
    let mut env = sphere_env(cfg, lambda);
    let a: [f64; ACT_DIM] = std::array::from_fn(|j| if j % 4 == 1 { abduction } else { 4.0 });
    loop {
        let s = env.step(&a).unwrap();
        if s.truncated || s.terminated {
            return s.info.episode.unwrap().max_penetration_mm;
        }
    }
}

#[test]
fn fingers_closing_at_full_speed_do_not_sink_into_the_object() {
    for lambda in [0.75, 1.2] {
        for abduction in [0.0, 4.0, -4.0] {
            let pen = full_effort_penetration(lambda, abduction, 0.03);
            assert!(
                pen <= 2.0,
                "λ {lambda}, abduction {abduction} rad/s: penetration {pen:.2} mm"
            );
        }
    }
    // the lever: without soft CCD a phalanx covers more than the prediction distance in a step
    let pen = full_effort_penetration(0.75, -4.0, 0.0);
    assert!(pen > 4.0, "without soft CCD: {pen:.2} mm");
}

fn wrist_config() -> EnvConfig {
    let mut cfg = EnvConfig {
        action_mode: ActionMode::Residual,
        ..EnvConfig::default()
    };
    cfg.wrist.mode = vg_env::WristMode::Learned;
    cfg.object.kinds = vec![ObjectKind::Sphere];
    cfg.object.lambda_range = [0.75, 0.75];
    cfg
}

#[test]
fn a_learned_wrist_takes_three_more_actions_and_moves_the_palm_within_its_bounds() {
    let cfg = wrist_config();
    assert_eq!(cfg.act_dim(), ACT_DIM + vg_env::WRIST_DIM);
    assert_eq!(cfg.obs_dim(), OBS_DIM + vg_env::OBS_DIM_WRIST);
    let mut env = GraspEnv::new(cfg.clone(), HandSpec::default(), &reference()).unwrap();
    check_env(&mut env, 3).unwrap();
    env.reset(Some(1));
    let e = env.step(&[0.0; ACT_DIM]).unwrap_err();
    assert!(
        matches!(
            e,
            vg_env::EnvError::ActionLength {
                expected: 23,
                found: 20
            }
        ),
        "{e}"
    );
    let mut nan = [0.0; ACT_DIM + 3];
    nan[ACT_DIM + 1] = f64::NAN;
    let e = env.step(&nan).unwrap_err().to_string();
    assert!(e.contains("wrist_y") && e.contains("NaN"), "{e}");
    let start = env.scene_state().unwrap();
    // the same joint actions on a fixed wrist, for the hand in the palm frame
    let mut fixed_cfg = cfg.clone();
    fixed_cfg.wrist.mode = vg_env::WristMode::Fixed;
    let mut fixed = GraspEnv::new(fixed_cfg, HandSpec::default(), &reference()).unwrap();
    fixed.reset(Some(1));
    let (w, dt) = (cfg.wrist, 1.0 / cfg.control_hz);
    // +x at twice the speed limit (clipped to it), -z at half of it
    let mut action = [0.0; ACT_DIM + 3];
    action[ACT_DIM] = 2.0 * w.max_speed;
    action[ACT_DIM + 2] = -0.5 * w.max_speed;
    for k in 1..=12 {
        let obs = env.step(&action).unwrap().obs.to_vec();
        fixed.step(&[0.0; ACT_DIM]).unwrap();
        let want_x = (k as f64 * w.max_speed * dt).min(w.max_offset);
        let want_z = -(k as f64 * 0.5 * w.max_speed * dt).min(w.max_offset);
        let off = env.wrist_offset();
        assert!(
            (off.x - want_x).abs() < 1e-12 && off.y == 0.0,
            "{k}: {off:?}"
        );
        assert!((off.z - want_z).abs() < 1e-12, "{k}: {off:?}");
        // the palm moved by the offset in its own start frame, the fingers with it
        let s = env.scene_state().unwrap();
        let moved = (start.palm.inverse() * s.palm).translation.vector;
        assert!(
            (moved - off).norm() < 1e-5,
            "{k}: palm moved {moved:?}, offset {off:?}"
        );
        let f = fixed.scene_state().unwrap();
        for i in 0..5 {
            let (tip, tip_fixed) = (s.palm.inverse() * s.tips[i], f.palm.inverse() * f.tips[i]);
            assert!(
                (tip - tip_fixed).norm() < 1e-4,
                "{k}: tip {i} in the palm frame"
            );
            let world = (s.tips[i] - f.tips[i]) - start.palm.rotation * off;
            assert!(
                world.norm() < 1e-4,
                "{k}: tip {i} moved {world:?} besides the palm"
            );
        }
        // the observation's wrist values: the offset, and the object relative to its nominal
        // place (no placement noise here: minus the offset)
        for i in 0..3 {
            assert!((f64::from(obs[OBS_DIM + i]) - off[i]).abs() < 1e-6);
            assert!(
                (f64::from(obs[OBS_DIM + 3 + i]) + off[i]).abs() < 1e-5,
                "{k} {i}"
            );
        }
    }
    assert_eq!(
        env.wrist_offset().x,
        w.max_offset,
        "the offset stops at its bound"
    );
}

/// With `wrist.follow`, zero actions carry the palm to the displaced object: the offset the
/// palm sees at reset is the placement noise's, and a few steps later the palm has moved by it
/// and sees the object where it belongs; without `follow` the palm stays and keeps seeing it.
/// `follow` on a fixed wrist is refused.
#[test]
fn a_following_wrist_carries_the_palm_to_the_displaced_object() {
    let mut cfg = wrist_config();
    cfg.object.position_noise = 0.005;
    cfg.wrist.follow = true;
    let seen = |obs: &[f32]| Vector3::from_fn(|i, _| f64::from(obs[OBS_DIM + 3 + i]));
    let mut still_cfg = cfg.clone();
    still_cfg.wrist.follow = false;
    for seed in [1, 2, 3] {
        let mut env = GraspEnv::new(cfg.clone(), HandSpec::default(), &reference()).unwrap();
        let mut still =
            GraspEnv::new(still_cfg.clone(), HandSpec::default(), &reference()).unwrap();
        let placed = seen(env.reset(Some(seed)));
        assert_eq!(placed, seen(still.reset(Some(seed))));
        assert!(
            placed.amax() > 1e-3,
            "seed {seed}: placement offset {placed:?}"
        );
        let mut last = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..8 {
            let obs = env.step(&[0.0; ACT_DIM + 3]).unwrap().obs.to_vec();
            let still_obs = still.step(&[0.0; ACT_DIM + 3]).unwrap().obs.to_vec();
            last = (seen(&obs), seen(&still_obs));
        }
        let (followed, stayed) = last;
        assert!(
            (env.wrist_offset() - placed).amax() < 2e-4,
            "seed {seed}: the palm moved {:?}, the object sat {placed:?} off",
            env.wrist_offset()
        );
        assert!(
            followed.amax() < 2e-4,
            "seed {seed}: still seen {followed:?} off"
        );
        assert_eq!(still.wrist_offset(), Vector3::zeros());
        assert!((stayed - placed).amax() < 2e-4, "seed {seed}: {stayed:?}");
    }
    let mut fixed = cfg;
    fixed.wrist.mode = vg_env::WristMode::Fixed;
    let e = fixed.validate().unwrap_err().to_string();
    assert!(e.contains("wrist.follow"), "{e}");
}

#[test]
fn a_still_learned_wrist_plays_the_same_episode_as_a_fixed_one() {
    let mut fixed_cfg = wrist_config();
    fixed_cfg.wrist.mode = vg_env::WristMode::Fixed;
    let mut fixed = GraspEnv::new(fixed_cfg, HandSpec::default(), &reference()).unwrap();
    let mut learned = GraspEnv::new(wrist_config(), HandSpec::default(), &reference()).unwrap();
    fixed.reset(Some(5));
    learned.reset(Some(5));
    let (a, b) = loop {
        let a = *fixed.step(&[0.0; ACT_DIM]).unwrap().info;
        let b = *learned.step(&[0.0; ACT_DIM + 3]).unwrap().info;
        if let (Some(a), Some(b)) = (a.episode, b.episode) {
            break (a, b);
        }
    };
    assert!(
        (a.sim - b.sim).abs() < 1e-9,
        "Sim {} against {}",
        a.sim,
        b.sim
    );
    assert_eq!(a.all_tips_step, b.all_tips_step);
    assert_eq!(a.tip_contact_steps, b.tip_contact_steps);
    assert!(
        a.tip_contact_steps.iter().sum::<usize>() > 20,
        "the tips touch the sphere"
    );
    match (a.eta, b.eta) {
        (Some(x), Some(y)) => assert!((x.value - y.value).abs() < 1e-4, "η {x:?} against {y:?}"),
        (None, None) => {}
        other => panic!("η {other:?}"),
    }
}

#[test]
fn scale_actions_maps_unit_outputs_to_joint_and_wrist_units() {
    let cfg = wrist_config();
    let n = cfg.act_dim();
    let unit: Vec<f32> = (0..2 * n)
        .map(|k| if k % 2 == 0 { 0.5 } else { -3.0 })
        .collect();
    let mut out = vec![0.0; 2 * n];
    cfg.scale_actions(&unit, &mut out);
    for (k, v) in out.iter().enumerate() {
        let scale = if k % n < ACT_DIM {
            cfg.max_joint_velocity
        } else {
            cfg.wrist.max_speed
        } as f32;
        let want = if k % 2 == 0 { 0.5 * scale } else { -scale };
        assert_eq!(*v, want, "value {k}");
    }
    let mut pool = EnvPool::new(2, 1, &cfg, &HandSpec::default(), &reference()).unwrap();
    assert_eq!(pool.act_dim(), n);
    pool.reset(Some(0));
    assert!(
        pool.step(&[0.0; 2 * ACT_DIM]).is_err(),
        "20 values per env are too few"
    );
    pool.step(&out).unwrap();
    assert_eq!(pool.obs.len(), 2 * cfg.obs_dim());
}

/// The residual feedforward alone on a λ 0.8 sphere with a `hold_phase` (s): every step's
/// reward terms, the episode, and the hold test of [`vg_env::HOLD_SECONDS`] after it.
fn feedforward_with_hold_phase(
    hold_phase: f64,
) -> (Vec<vg_env::RewardTerms>, vg_env::EpisodeInfo, HoldResult) {
    let cfg = EnvConfig {
        action_mode: ActionMode::Residual,
        hold_phase,
        ..EnvConfig::default()
    };
    let mut env = sphere_env(cfg, 0.8);
    let mut terms = Vec::new();
    let info = loop {
        let s = env.step(&[0.0; ACT_DIM]).unwrap();
        terms.push(s.info.reward);
        if let Some(e) = s.info.episode {
            break e;
        }
    };
    (terms, info, env.hold_test(vg_env::HOLD_SECONDS).unwrap())
}

#[test]
fn a_hold_phase_releases_the_object_rewards_the_hold_and_leaves_sim_and_eta_alone() {
    let (plain_terms, plain, plain_hold) = feedforward_with_hold_phase(0.0);
    let (terms, info, hold) = feedforward_with_hold_phase(0.5);
    let n = plain_terms.len();
    assert_eq!(terms.len(), n + 15, "half a second more at 30 Hz");
    assert_eq!(info.length, n + 15);
    assert!(plain_terms.iter().all(|t| t.hold == 0.0));
    assert!(
        terms[..n].iter().all(|t| t.hold == 0.0),
        "no hold reward before the release"
    );
    assert!(
        terms[n..].iter().all(|t| t.hold > 0.0 && t.hold <= 1.0),
        "the hold phase earns r^h"
    );
    assert!(
        (info.sim - plain.sim).abs() < 1e-12,
        "Sim is the reference phase's"
    );
    assert_eq!(info.eta, plain.eta, "η is the reference phase's");
    // the hold phase is the first half second of the same hold the test measures
    assert!(
        (hold.displacement - plain_hold.displacement).abs() < 2e-4,
        "{} against {} m",
        hold.displacement,
        plain_hold.displacement
    );
    assert_eq!(hold.success, plain_hold.success);
    let bad = EnvConfig {
        hold_phase: -1.0,
        ..EnvConfig::default()
    };
    let e = GraspEnv::new(bad, HandSpec::default(), &reference())
        .err()
        .unwrap();
    assert!(e.to_string().contains("env.hold-phase"), "{e}");
    let mut env = GraspEnv::new(
        EnvConfig {
            hold_phase: 0.5,
            ..EnvConfig::default()
        },
        HandSpec::default(),
        &reference(),
    )
    .unwrap();
    check_env(&mut env, 2).unwrap();
}

#[test]
fn a_learned_wrist_never_moves_the_palm_into_the_object() {
    let mut cfg = wrist_config();
    cfg.wrist.max_offset = 0.05;
    cfg.object.lambda_range = [1.2, 1.2];
    let mut env = GraspEnv::new(cfg.clone(), HandSpec::default(), &reference()).unwrap();
    env.reset(Some(0));
    let mut action = [0.0; ACT_DIM + 3];
    action[ACT_DIM + 2] = cfg.wrist.max_speed; // along the palmar normal, toward the object
    let mut last = 0.0;
    for _ in 0..40 {
        env.step(&action).unwrap();
        let s = env.scene_state().unwrap();
        let com = s.palm.inverse() * s.object_com();
        let radius = 0.5 * s.object.size;
        let gap = com.z - HandSpec::default().palm.half_extents[2] - radius;
        assert!(
            gap > 0.002 - 1e-6,
            "the palm came within {gap} m of the sphere"
        );
        last = env.wrist_offset().z;
    }
    assert!(
        last > 0.0 && last < 0.05,
        "it moved toward the object and stopped: {last}"
    );
}

#[test]
fn the_tips_observation_adds_tip_vectors_contacts_and_the_tracking_error() {
    use vg_env::{OBS_DIM_TIPS, ObservationSet};
    let cfg = EnvConfig {
        observation: ObservationSet::Tips,
        ..EnvConfig::default()
    };
    let reference = reference();
    let mut env = GraspEnv::new(cfg.clone(), HandSpec::default(), &reference).unwrap();
    assert_eq!(env.obs_dim(), OBS_DIM + OBS_DIM_TIPS);
    check_env(&mut env, 4).unwrap();
    let paper = EnvConfig {
        observation: ObservationSet::Paper,
        ..cfg.clone()
    };
    let mut plain = GraspEnv::new(paper, HandSpec::default(), &reference).unwrap();
    env.set_object(ObjectKind::Sphere, 0.75).unwrap();
    plain.set_object(ObjectKind::Sphere, 0.75).unwrap();
    let a = env.reset(Some(5)).to_vec();
    assert_eq!(
        &a[..OBS_DIM],
        plain.reset(Some(5)),
        "the paper's 199 come first"
    );
    assert!(
        a[OBS_DIM + 15..OBS_DIM + 20].iter().all(|&c| c == 0.0),
        "no contact at reset"
    );
    let mut touched = [false; 5];
    for t in 0..reference.frames.len() - 2 {
        let act = tracking_action(&env);
        let s = env.step(&act).unwrap();
        let o = s.obs.to_vec();
        let contact = s.info.tip_contact;
        assert_eq!(&o[..OBS_DIM], plain.step(&act).unwrap().obs, "step {t}");
        // each tip vector's length is that tip's surface distance: d^p sums the positive ones
        let len: Vec<f32> = (0..5)
            .map(|i| {
                o[OBS_DIM + 3 * i..OBS_DIM + 3 * i + 3]
                    .iter()
                    .map(|v| v * v)
                    .sum::<f32>()
                    .sqrt()
            })
            .collect();
        assert!(len.iter().all(|l| *l < 0.3), "step {t}: {len:?}");
        let flags: Vec<bool> = o[OBS_DIM + 15..OBS_DIM + 20]
            .iter()
            .map(|&c| c == 1.0)
            .collect();
        assert_eq!(flags, contact.to_vec(), "step {t}");
        for (k, c) in contact.iter().enumerate() {
            touched[k] |= c;
        }
        // the tracking error is the next reference frame (the one the next action aims at)
        // minus the measured angles
        let (sim, _) = env.joint_angles().unwrap();
        let next = reference.frames[(t + 2).min(reference.frames.len() - 1)];
        for j in 0..ACT_DIM {
            let e = f64::from(o[OBS_DIM + 20 + j]);
            let want = next[j].to_radians() - sim[j];
            assert!(
                (e - want).abs() < 1e-5,
                "step {t} joint {j}: {e} against {want}"
            );
        }
    }
    assert!(touched.iter().any(|&c| c), "tracking touches the sphere");
}

#[test]
fn pools_pass_check_pool_on_two_threads() {
    for wrist in [vg_env::WristMode::Fixed, vg_env::WristMode::Learned] {
        let mut cfg = EnvConfig::default();
        cfg.wrist.mode = wrist;
        cfg.object.position_noise = 0.005;
        let mut pool = EnvPool::new(4, 2, &cfg, &HandSpec::default(), &reference()).unwrap();
        vg_env::check_pool(&mut pool, 11).unwrap_or_else(|e| panic!("{wrist:?}: {e}"));
    }
}

/// A reference with size variants plays, at each episode's object size, the two variants around
/// it blended, clamped to the smallest and largest, from its shape's variants (a shape without
/// any plays the sphere's); variants that do not share the reference's frames are refused, and
/// so are two for one shape and size.
#[test]
fn size_variants_are_blended_for_each_episodes_object() {
    use vg_env::SizeVariant;
    let reference = reference();
    let shifted = |d: f64| {
        let frames = reference.frames.iter().map(|f| f.map(|a| a + d)).collect();
        Motion::new(reference.fps, frames).unwrap()
    };
    // variants for the 4 cm and the 8 cm sphere (λ 0.5 and 1 of the default 8 cm base size)
    // and one for the 6 cm cube
    let variants = [
        SizeVariant {
            kind: ObjectKind::Sphere,
            size: 0.08,
            motion: shifted(4.0),
        },
        SizeVariant {
            kind: ObjectKind::Cube,
            size: 0.06,
            motion: shifted(7.0),
        },
        SizeVariant {
            kind: ObjectKind::Sphere,
            size: 0.04,
            motion: shifted(-2.0),
        },
    ];
    let mut env = GraspEnv::with_size_variants(
        EnvConfig::default(),
        HandSpec::default(),
        &reference,
        &variants,
    )
    .unwrap();
    let played = |env: &mut GraspEnv, kind: ObjectKind, lambda: f64| {
        env.set_object(kind, lambda).unwrap();
        env.reset(Some(1));
        let r = env.episode_reference();
        // the offset from the reference, sampled at a frame the resampling keeps exactly
        r[10][3] - reference.frames[10][3]
    };
    for (kind, lambda, want) in [
        (ObjectKind::Sphere, 0.5, -2.0),
        (ObjectKind::Sphere, 1.0, 4.0),
        (ObjectKind::Cube, 0.75, 7.0),
        (ObjectKind::Sphere, 0.75, 1.0),
        (ObjectKind::Sphere, 0.3, -2.0),
        (ObjectKind::Cube, 1.2, 7.0),
        (ObjectKind::Cylinder, 0.75, 1.0),
        (ObjectKind::Sphere, 1.2, 4.0),
    ] {
        let got = played(&mut env, kind, lambda);
        assert!(
            (got - want).abs() < 1e-9,
            "{} λ {lambda}: offset {got}, want {want}",
            kind.name()
        );
    }
    // the environment follows the variant's frames: the hand starts at its first frame
    env.set_object(ObjectKind::Sphere, 1.0).unwrap();
    env.reset(Some(1));
    let (sim, r) = env.joint_angles().unwrap();
    let start = shifted(4.0).frames[0];
    assert!((r[3].to_degrees() - start[3]).abs() < 1e-6);
    assert!(
        (sim[3].to_degrees() - start[3]).abs() < 0.5,
        "{} against {}",
        sim[3].to_degrees(),
        start[3]
    );

    let short = Motion::new(reference.fps, reference.frames[..20].to_vec()).unwrap();
    let e = GraspEnv::with_size_variants(
        EnvConfig::default(),
        HandSpec::default(),
        &reference,
        &[SizeVariant {
            kind: ObjectKind::Sphere,
            size: 0.05,
            motion: short,
        }],
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(e.contains("variant 0") && e.contains("20 frames"), "{e}");
    let twice = [variants[1].clone(), variants[1].clone()];
    let e = GraspEnv::with_size_variants(
        EnvConfig::default(),
        HandSpec::default(),
        &reference,
        &twice,
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(e.contains("same cube size"), "{e}");
}

/// `[env.reward] w-grasp`: the grasp reward is earned once, at the step η is read (the first
/// with all five tips in physical contact), and is `exp(-|c - o| / d^g)` of that step; an
/// episode that never grasps earns none.
#[test]
fn the_grasp_reward_comes_once_at_the_eta_step() {
    let mut grasped = 0;
    for lambda in [0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
        let mut cfg = EnvConfig {
            action_mode: ActionMode::Residual,
            ..EnvConfig::default()
        };
        cfg.reward.w_grasp = 1.0;
        let mut env = sphere_env(cfg, lambda);
        let (mut earned, mut step) = (Vec::new(), 0);
        let info = loop {
            let a = tracking_action(&env);
            let s = env.step(&a).unwrap();
            if s.info.reward.grasp > 0.0 {
                earned.push((step, s.info.reward.grasp));
            }
            step += 1;
            if let Some(e) = s.info.episode {
                break e;
            }
        };
        let Some(eta) = info.eta else {
            assert!(earned.is_empty(), "λ {lambda}: no grasp, {earned:?}");
            continue;
        };
        grasped += 1;
        assert_eq!(earned.len(), 1, "λ {lambda}: {earned:?}");
        assert_eq!(earned[0].0, eta.step);
        let centroid = eta.value * lambda * env.config().object.base_size;
        let want = (-centroid / env.config().reward.grasp_scale).exp();
        assert!(
            (earned[0].1 - want).abs() < 1e-9,
            "{earned:?} against {want}"
        );
    }
    assert!(grasped > 0, "no size grasped");
}
