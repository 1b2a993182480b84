//! Mesh objects: `vgrasp object`, and train, eval, render, export and record on the library's
//! objects (issue 21).

use crate::{fails, ok, ok_json, ok_stdout, root, shared};

fn library() -> Vec<String> {
    ["mug", "bottle", "banana"]
        .iter()
        .map(|n| {
            root()
                .join(format!("assets/objects/{n}.obj"))
                .display()
                .to_string()
        })
        .collect()
}

#[test]
fn object_reports_the_library_objects() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for path in library() {
        let r = ok_json(d, &["object", &path, "--json"]);
        assert_eq!(r["closed"], true, "{path}: {r}");
        let hulls = r["hulls"].as_u64().unwrap();
        assert!(hulls >= 1, "{path}: {r}");
        assert!(r["volume_cm3"].as_f64().unwrap() > 10.0, "{path}: {r}");
        assert!(
            r["hull_volume_error"].as_f64().unwrap().abs() < 0.5,
            "{path}: {r}"
        );
        if path.ends_with("mug.obj") {
            assert_eq!(r["convex"], false, "a mug with a handle is not convex: {r}");
            assert!(hulls > 4, "{r}");
        }
    }
    let text = ok_stdout(d, &["object", &library()[0], "-o", "mug.png"]);
    assert!(text.contains("hulls") && text.contains("cm³"), "{text}");
    let png = std::fs::read(d.join("mug.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "a PNG preview");
}

#[test]
fn object_reads_the_manipnet_meshes_in_decimetres() {
    let Some(mug) = shared("manipnet/mug1/mug1.obj") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let m = mug.display().to_string();
    // in its own units the mug is a metre across: refused, with the option that fixes it
    let e = fails(dir.path(), &["object", &m]);
    assert!(
        e.contains("mug1.obj") && e.contains("--object-scale"),
        "{e}"
    );
    let r = ok_json(
        dir.path(),
        &["object", &m, "--object-scale", "0.1", "--json"],
    );
    assert_eq!(r["closed"], true, "{r}");
    let v = r["volume_cm3"].as_f64().unwrap();
    assert!((v - 188.4).abs() < 1.0, "{r}");
    assert_eq!(r["convex"], false, "{r}");
}

#[test]
fn train_eval_render_export_and_record_on_each_library_object() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (i, path) in library().iter().enumerate() {
        let run = format!("run{i}");
        let err = ok(
            d,
            &[
                "train", "--object", path, "--steps", "720", "--agents", "8", "--seed", "1",
                "--out", &run,
            ],
        );
        // the bundled target is the sphere's: a mesh run checks none, and says so
        assert!(err.contains("no target is set for the objects"), "{err}");
        let cfg = std::fs::read_to_string(d.join(&run).join("config.toml")).unwrap();
        assert!(
            cfg.contains("kinds = [\"mesh\"]") && cfg.contains(path.as_str()),
            "{cfg}"
        );
        let e = ok_json(
            d,
            &[
                "eval",
                "--run",
                &run,
                "--object",
                path,
                "--lambda",
                "1",
                "--episodes",
                "2",
                "--json",
                "--compare-baseline",
            ],
        );
        let name = std::path::Path::new(path)
            .file_name()
            .unwrap()
            .to_str()
            .unwrap();
        assert_eq!(e["object"], name, "{e}");
        for k in ["sim", "grasp_rate", "hold_success"] {
            assert!(e[k].is_number() && e["baseline"][k].is_number(), "{k}: {e}");
        }
        ok(
            d,
            &[
                "render",
                "--run",
                &run,
                "--object",
                path,
                "-o",
                &format!("{run}.png"),
            ],
        );
        ok(
            d,
            &[
                "render",
                "--run",
                &run,
                "--object",
                path,
                "--show-hulls",
                "-o",
                &format!("{run}-hulls.png"),
            ],
        );
        assert_ne!(
            std::fs::read(d.join(format!("{run}.png"))).unwrap(),
            std::fs::read(d.join(format!("{run}-hulls.png"))).unwrap(),
            "the hulls are drawn instead of the surface"
        );
        ok(
            d,
            &[
                "export",
                "--run",
                &run,
                "--object",
                path,
                "-o",
                &format!("{run}.glb"),
            ],
        );
        let g =
            gltf::Gltf::from_slice(&std::fs::read(d.join(format!("{run}.glb"))).unwrap()).unwrap();
        let blob = g.blob.clone().unwrap();
        let object = g
            .meshes()
            .find(|m| m.name() == Some("object"))
            .expect("an object mesh");
        let tris: usize = object
            .primitives()
            .map(|p| {
                p.reader(|_| Some(&blob[..]))
                    .read_indices()
                    .unwrap()
                    .into_u32()
                    .count()
                    / 3
            })
            .sum();
        let surface = vg_mesh::read_mesh(std::path::Path::new(path)).unwrap();
        assert_eq!(
            tris,
            surface.triangles.len(),
            "the export shows the file's surface"
        );
        ok(
            d,
            &[
                "eval",
                "--run",
                &run,
                "--object",
                path,
                "--episodes",
                "1",
                "--record",
                &format!("{run}.mcap"),
            ],
        );
        let mcap = std::fs::read(d.join(format!("{run}.mcap"))).unwrap();
        let has = |s: &str| mcap.windows(s.len()).any(|w| w == s.as_bytes());
        assert!(
            has("foxglove.TriangleListPrimitive"),
            "the schema describes triangle lists"
        );
    }
}

#[test]
fn a_mesh_sphere_plays_as_the_primitive_under_the_bundled_policy() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let file = d.join("sphere6.obj");
    vg_mesh::library::sphere(0.06)
        .write_obj(std::fs::File::create(&file).unwrap(), "6 cm sphere")
        .unwrap();
    let f = file.display().to_string();
    let prim = ok_json(
        d,
        &[
            "eval",
            "--object",
            "sphere",
            "--lambda",
            "0.75",
            "--episodes",
            "10",
            "--json",
        ],
    );
    // the primitive's 0.1 kg: 0.1 / (π 0.06³ / 6) kg/m³
    let mesh = ok_json(
        d,
        &[
            "eval",
            "--object",
            &f,
            "--object-density",
            "884.2",
            "--lambda",
            "1",
            "--episodes",
            "10",
            "--json",
        ],
    );
    let get = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    assert!(
        (get(&prim, "sim") - get(&mesh, "sim")).abs() < 0.02,
        "{prim}\n{mesh}"
    );
    assert!(
        (get(&prim, "grasp_rate") - get(&mesh, "grasp_rate")).abs() <= 0.2,
        "{prim}\n{mesh}"
    );
    // η episode by episode (the same seeds place both alike): the median difference, since
    // one episode whose tips land on the mesh's facets differently moves a 10-episode mean by
    // more than the facets' typical effect
    let etas = |v: &serde_json::Value| -> Vec<Option<f64>> {
        v["per_episode"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["eta"].as_f64())
            .collect()
    };
    let mut diffs: Vec<f64> = etas(&prim)
        .into_iter()
        .zip(etas(&mesh))
        .filter_map(|(a, b)| Some((a? - b?).abs()))
        .collect();
    assert!(
        diffs.len() >= 5,
        "too few episodes grasped both:\n{prim}\n{mesh}"
    );
    diffs.sort_by(f64::total_cmp);
    let n = diffs.len();
    let median = (diffs[(n - 1) / 2] + diffs[n / 2]) / 2.0;
    // 0.75 points of η: an eighth of the sphere's 6% (the bundled policy, 10 episodes gave a
    // median of 0.40 points and a largest difference of 3.2)
    assert!(median < 0.0075, "median |Δη| {median}:\n{prim}\n{mesh}");
    assert!(
        (get(&prim, "hold_success") - get(&mesh, "hold_success")).abs() <= 0.2,
        "{prim}\n{mesh}"
    );
}

#[test]
fn bad_mesh_objects_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let e = fails(d, &["eval", "--object", "broken.obj", "--episodes", "1"]);
    assert!(e.contains("broken.obj"), "{e}");
    let e = fails(d, &["eval", "--object", "missing.stl", "--episodes", "1"]);
    assert!(e.contains("missing.stl"), "{e}");
    let e = fails(d, &["eval", "--object", "sphere", "--object-scale", "0.1"]);
    assert!(e.contains("--object-scale") && e.contains("mesh"), "{e}");
    let e = fails(
        d,
        &[
            "train",
            "--object",
            "broken.obj",
            "--steps",
            "720",
            "--out",
            "r",
        ],
    );
    assert!(e.contains("broken.obj"), "{e}");
    assert!(!d.join("r").exists(), "nothing written for a bad object");
}
