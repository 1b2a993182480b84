//! Mesh objects in the environment: a mesh sphere behaves as the primitive sphere.

use vg_env::{ACT_DIM, EnvConfig, GraspEnv, HOLD_SECONDS, ObjectKind};
use vg_filter::synth::{GraspKind, keyframed};
use vg_hand::HandSpec;

struct Figures {
    sim: f64,
    eta: Vec<f64>,
    grasped: usize,
    held: usize,
    penetration_mm: f64,
}

/// Plays `episodes` placement-noise episodes with the reference's feedforward alone (zero
/// residual actions), then the hold test.
fn play(cfg: EnvConfig, kind: ObjectKind, lambda: f64, episodes: u64) -> Figures {
    // the bundled reference: its closure cages the λ = 0.75 sphere
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/reference/sphere.json");
    let reference = vg_filter::reference::ReferenceFile::read(&path)
        .unwrap()
        .motion(&path)
        .unwrap();
    let mut env = GraspEnv::new(cfg, HandSpec::default(), &reference).unwrap();
    env.set_object(kind, lambda).unwrap();
    let mut f = Figures {
        sim: 0.0,
        eta: Vec::new(),
        grasped: 0,
        held: 0,
        penetration_mm: 0.0,
    };
    for seed in 0..episodes {
        env.reset(Some(seed));
        let info = loop {
            let s = env.step(&[0.0; ACT_DIM]).unwrap();
            if s.terminated || s.truncated {
                break s.info.episode.unwrap();
            }
        };
        f.sim += info.sim / episodes as f64;
        if let Some(e) = info.eta {
            f.eta.push(e.value);
            f.grasped += 1;
        }
        f.penetration_mm = f.penetration_mm.max(info.max_penetration_mm);
        f.held += usize::from(env.hold_test(HOLD_SECONDS).unwrap().success);
    }
    f
}

#[test]
fn a_mesh_sphere_behaves_as_the_primitive() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sphere.obj");
    // the primitive at λ = 0.75 is 6 cm across: the mesh is that at λ = 1
    let d = 0.75 * EnvConfig::default().object.base_size;
    vg_mesh::library::sphere(d)
        .write_obj(std::fs::File::create(&file).unwrap(), "test sphere")
        .unwrap();
    let mut cfg = EnvConfig {
        action_mode: vg_env::ActionMode::Residual,
        ..EnvConfig::default()
    };
    cfg.object.position_noise = 0.005;
    let primitive = play(cfg.clone(), ObjectKind::Sphere, 0.75, 10);
    cfg.object.use_mesh(&file);
    // the primitive's 0.1 kg
    let volume = std::f64::consts::PI * d.powi(3) / 6.0;
    cfg.object.mesh.as_mut().unwrap().density = 0.1 / volume;
    let mesh = play(cfg, ObjectKind::Mesh, 1.0, 10);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (ep, em) = (mean(&primitive.eta), mean(&mesh.eta));
    let line = format!(
        "primitive: Sim {:.3} eta {:.4} grasped {} held {} pen {:.2} mm; mesh: Sim {:.3} eta {:.4} grasped {} held {} pen {:.2} mm",
        primitive.sim,
        ep,
        primitive.grasped,
        primitive.held,
        primitive.penetration_mm,
        mesh.sim,
        em,
        mesh.grasped,
        mesh.held,
        mesh.penetration_mm
    );
    assert!((primitive.sim - mesh.sim).abs() < 0.02, "Sim: {line}");
    // the feedforward alone grasps the sphere in about one episode of ten: counts within 2
    assert!(
        primitive.grasped.abs_diff(mesh.grasped) <= 2,
        "grasp: {line}"
    );
    if primitive.grasped >= 3 && mesh.grasped >= 3 {
        assert!((ep - em).abs() < 0.005, "η: {line}");
    }
    assert!(primitive.held.abs_diff(mesh.held) <= 1, "hold: {line}");
    assert!(
        mesh.penetration_mm < 2.0,
        "penetration {}",
        mesh.penetration_mm
    );
}

#[test]
fn a_mesh_kind_needs_a_mesh() {
    let mut cfg = EnvConfig::default();
    cfg.object.kinds = vec![ObjectKind::Mesh];
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("object.mesh"), "{e}");
    cfg.object
        .use_mesh(std::path::Path::new("/nonexistent/mug.obj"));
    let reference = keyframed(GraspKind::Sphere, 30.0, 2.0);
    let e = GraspEnv::new(cfg, HandSpec::default(), &reference)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("/nonexistent/mug.obj"), "{e}");
}
