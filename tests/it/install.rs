//! `vgrasp` away from the checkout, as `cargo install --path crates/vg-cli` puts it: the
//! bundled inputs are compiled in and libtorch is found through an absolute run path, so it
//! works from any folder.

use std::path::Path;
use std::process::{Command, Output};

fn run(exe: &Path, cwd: &Path, args: &[&str]) -> Output {
    Command::new(exe)
        .args(args)
        .arg("--quiet")
        .current_dir(cwd)
        // nothing may lead it back to the checkout
        .env_remove("VGRASP_PYTHON")
        .output()
        .expect("the copied binary runs")
}

fn ok(exe: &Path, cwd: &Path, args: &[&str]) -> String {
    let out = run(exe, cwd, args);
    assert!(
        out.status.success(),
        "vgrasp {args:?} failed away from the checkout:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn an_installed_binary_works_from_any_folder() {
    let dir = tempfile::tempdir().unwrap();
    assert!(
        !dir.path().starts_with(crate::root()),
        "the temporary folder lies outside the checkout"
    );
    let bin = dir.path().join("bin");
    let work = dir.path().join("work");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(&work).unwrap();
    let exe = bin.join("vgrasp");
    std::fs::copy(env!("CARGO_BIN_EXE_vgrasp"), &exe).unwrap();

    // the bundled settings
    let shown = ok(&exe, &work, &["config", "show"]);
    assert!(shown.contains("action-mode = \"residual\""), "{shown}");
    // the bundled policy on the bundled reference (libtorch loads)
    let out = ok(&exe, &work, &["eval", "--episodes", "1", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let bundled = std::fs::read(crate::root().join("assets/reference/sphere.json")).unwrap();
    let digest: String = sha2_hex(&bundled);
    assert_eq!(v["reference_sha256"], digest.as_str(), "{v}");
    assert!(v["sim"].as_f64().unwrap() > 0.5, "{v}");
    // training, and evaluating what it wrote
    ok(
        &exe,
        &work,
        &["train", "--steps", "720", "--agents", "8", "--out", "run"],
    );
    assert!(work.join("run/policy.json").is_file());
    ok(&exe, &work, &["eval", "--run", "run", "--episodes", "1"]);
    // the main job: reconstructing the bundled keypoints (the evaluation, renders and
    // recording after it are the demo test's)
    let out = run(&exe, &work, &["demo", "--episodes", "1", "--out", "o"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        work.join("o/reference.json").is_file(),
        "demo reconstructs the compiled-in keypoints: {err}"
    );
    if !err.contains("no Vulkan/GL adapter") {
        assert!(
            out.status.success(),
            "demo failed away from the checkout: {err}"
        );
        assert!(work.join("o/grasp.gif").is_file());
    }
}

fn sha2_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
