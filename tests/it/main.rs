//! CLI integration tests: run the `vgrasp` binary as a user would.

mod demo;
mod export;
mod hand;
mod install;
mod learn;
mod object;
mod reconstruct;
mod record;
mod render;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// Runs `vgrasp` with `args` in `cwd`.
pub fn vgrasp(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vgrasp"))
        .args(args)
        .arg("--quiet")
        .current_dir(cwd)
        .output()
        .expect("the binary runs")
}

/// Runs `vgrasp` and asserts success, returning stderr.
pub fn ok(cwd: &Path, args: &[&str]) -> String {
    let out = vgrasp(cwd, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "vgrasp {args:?} failed:\n{err}");
    err
}

/// Runs `vgrasp` and asserts success, returning stdout.
pub fn ok_stdout(cwd: &Path, args: &[&str]) -> String {
    let out = vgrasp(cwd, args);
    assert!(
        out.status.success(),
        "vgrasp {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Runs `vgrasp`, asserts success and parses its stdout as JSON (`--json` commands).
pub fn ok_json(cwd: &Path, args: &[&str]) -> serde_json::Value {
    let out = vgrasp(cwd, args);
    assert!(
        out.status.success(),
        "vgrasp {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

/// Runs `vgrasp`, asserts a clean failure (exit 1, no panic) and returns stderr.
pub fn fails(cwd: &Path, args: &[&str]) -> String {
    let out = vgrasp(cwd, args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(1),
        "vgrasp {args:?} should fail with exit 1:\n{err}"
    );
    assert!(
        !err.contains("panicked"),
        "a panic instead of an error:\n{err}"
    );
    err
}

/// A file of the shared real recordings (`../shared/data`), or `None` with a message when the
/// folder is absent. Under CI (`CI` set) a missing file fails the test.
pub fn shared(rel: &str) -> Option<PathBuf> {
    let p = root().join("../shared/data").join(rel);
    if p.is_file() {
        return Some(p);
    }
    if std::env::var_os("CI").is_some() {
        panic!("{} is missing (CI needs ../shared/data)", p.display());
    }
    #[allow(clippy::print_stderr)]
    {
        eprintln!("skipped: {} not found", p.display());
    }
    None
}

/// Parses a JSON file.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}
