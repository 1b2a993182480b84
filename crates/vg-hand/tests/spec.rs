//! Spec files, validation errors and morphologies.

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use vg_hand::{
    FINGER_NAMES, FINGERS, HandBuilder, HandError, HandSpec, Kinematics, Morphology, NUM_JOINTS,
};

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

#[test]
fn asset_files_are_the_morphologies() {
    for m in Morphology::ALL {
        let spec = HandSpec::from_toml_file(asset(&format!("{}.toml", m.name()))).unwrap();
        assert_eq!(spec, m.spec(), "{m}");
    }
}

#[test]
fn normal_asset_writes_out_every_field() {
    // parsed without laying it over the default: a missing field would be an error
    let text = std::fs::read_to_string(asset("normal.toml")).unwrap();
    let spec: HandSpec = toml::from_str(&text).unwrap();
    assert_eq!(spec, HandSpec::default());
}

#[test]
fn morphologies_scale_finger_lengths_only() {
    let normal = HandSpec::default();
    for m in Morphology::ALL {
        let spec = m.spec();
        assert_eq!(spec.palm, normal.palm);
        for (f, finger) in FINGERS.into_iter().enumerate() {
            let (a, b) = (normal.finger(finger), spec.finger(finger));
            let s = m.length_scales()[f];
            for p in 0..3 {
                assert!((b.scaled_lengths()[p] - s * a.lengths[p]).abs() < 1e-12);
            }
            assert_eq!(a.radii, b.radii);
            assert_eq!(a.knuckle, b.knuckle);
        }
    }
}

#[test]
fn simulated_morphologies_have_scaled_fingers() {
    let normal = HandSpec::default();
    for m in Morphology::ALL {
        let sim = HandBuilder::new(m.spec()).build().unwrap();
        let tips = sim.fingertips();
        for (f, finger) in FINGERS.into_iter().enumerate() {
            let fs = normal.finger(finger);
            let knuckle = Point3::from(Vector3::from(fs.knuckle));
            let want = m.length_scales()[f] * fs.lengths.iter().sum::<f64>();
            let got = (tips[f] - knuckle).norm();
            assert!(
                (got - want).abs() < 1e-5,
                "{m} {}: {got} vs {want}",
                FINGER_NAMES[f]
            );
        }
    }
}

#[test]
fn irregular_hand_holds_a_pose_like_its_kinematic_model() {
    let spec = Morphology::Irregular.spec();
    let kin = Kinematics::new(&spec).unwrap();
    let mut sim = HandBuilder::new(spec).build().unwrap();
    let target: [f64; NUM_JOINTS] = std::array::from_fn(|j| if j % 4 == 1 { 0.1 } else { 0.6 });
    sim.set_joint_position_targets(&target);
    for _ in 0..(1.0 / sim.dt()).round() as usize {
        sim.step();
    }
    let want = kin.forward(&target);
    for (got, want) in sim.fingertips().iter().zip(&want.fingertips) {
        assert!((got - want).norm() < 1e-3, "{got} vs {want}");
    }
}

fn field_error(toml: &str) -> (String, String) {
    match HandSpec::from_toml_str(toml) {
        Err(HandError::InvalidSpec { field, reason }) => (field, reason),
        other => panic!("expected an InvalidSpec error for {toml:?}, got {other:?}"),
    }
}

#[test]
fn bad_values_name_the_field() {
    let cases = [
        (
            "[index]\nlengths = [0.04, -0.01, 0.018]",
            "index.lengths[1]",
            "-0.01",
        ),
        (
            "[thumb.limits]\nprox-x = [70.0, 60.0]",
            "thumb.limits.prox-x",
            "above max",
        ),
        (
            "[ring.limits]\ndist-x = [0.0, 200.0]",
            "ring.limits.dist-x",
            "180",
        ),
        (
            "[pinky]\nradii = [0.008, 0.0, 0.008]",
            "pinky.radii[1]",
            "positive",
        ),
        (
            "[middle]\nlength-scale = 0.0",
            "middle.length-scale",
            "positive",
        ),
        (
            "[middle]\nrest-direction = [0.0, 0.0, 0.0]",
            "middle.rest-direction",
            "non-zero",
        ),
        (
            "[index]\npalmar-normal = [0.0, 2.0, 0.0]\nrest-direction = [0.0, 1.0, 0.0]",
            "index.palmar-normal",
            "parallel",
        ),
        (
            "[palm]\nhalf-extents = [0.04, 0.045, -1.0]",
            "palm.half-extents[2]",
            "-1",
        ),
        ("tip-radius = 0.0", "tip-radius", "positive"),
        ("phalanx-mass = -0.03", "phalanx-mass", "-0.03"),
        ("friction = -1.0", "friction", "non-negative"),
        ("[motor]\nmax-force = 0.0", "motor.max-force", "positive"),
        ("[motor]\narmature = -1.0", "motor.armature", "non-negative"),
    ];
    for (toml, field, in_reason) in cases {
        let (got_field, reason) = field_error(toml);
        assert_eq!(got_field, field, "{toml}");
        assert!(reason.contains(in_reason), "{toml}: {reason}");
        let msg = HandSpec::from_toml_str(toml).unwrap_err().to_string();
        assert!(msg.contains(field), "{msg}");
    }
}

#[test]
fn validate_catches_direct_edits() {
    let mut spec = HandSpec::default();
    spec.thumb.lengths[2] = f64::NAN;
    let err = spec.validate().unwrap_err().to_string();
    assert!(err.contains("thumb.lengths[2]"), "{err}");
    assert!(HandBuilder::new(spec).build().is_err());
}

#[test]
fn unknown_and_mistyped_fields_are_parse_errors() {
    for (toml, needle) in [
        ("[index]\nlenghts = [0.04, 0.025, 0.018]", "lenghts"),
        ("tip-radius = \"big\"", "`tip-radius`"),
        ("[index]\nlengths = [0.04, 0.025, \"x\"]", "`index.lengths`"),
        ("[thumb.limits]\nmid-x = 3.0", "`thumb.limits.mid-x`"),
        ("[motor]\nmax_force = 1.0", "max_force"),
        ("[index]\nlengths = [0.04, 0.025]", "`index.lengths`"),
        ("[index]\nlenghts = [0.04, 0.025, 0.018]", "`index.lenghts`"),
    ] {
        match HandSpec::from_toml_str(toml) {
            Err(e @ HandError::Parse { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains(needle), "{toml}: {msg}");
            }
            other => panic!("expected a parse error for {toml:?}, got {other:?}"),
        }
    }
}

#[test]
fn file_errors_name_the_file() {
    let missing = asset("no-such-hand.toml");
    let err = HandSpec::from_toml_file(&missing).unwrap_err();
    assert!(matches!(err, HandError::Io { .. }));
    assert!(err.to_string().contains("no-such-hand.toml"));

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[index]\nlength-scale = -2.0\n").unwrap();
    let err = HandSpec::from_toml_file(&bad).unwrap_err().to_string();
    assert!(err.contains("index.length-scale"), "{err}");
    let typo = dir.path().join("typo.toml");
    std::fs::write(&typo, "tip-radius = 0.01\n[pinky\n").unwrap();
    let err = HandSpec::from_toml_file(&typo).unwrap_err().to_string();
    assert!(err.contains("typo.toml"), "{err}");
}

#[test]
fn unknown_morphology_lists_the_valid_names() {
    let err = "lanky".parse::<Morphology>().unwrap_err().to_string();
    assert!(err.contains("lanky"));
    assert!(err.contains("normal, long, short, irregular"), "{err}");
}
