//! `vgrasp export-policy`: a trained policy as ONNX, for Unity Sentis and other runtimes.
//!
//! The ONNX graph is built by the Python package (`vgrasp.policy.export_onnx`, with the `onnx`
//! package's helpers and its checker): no crate on the registry this project builds from writes
//! ONNX, and `onnx` is the format's own reference implementation. This command finds the
//! interpreter as `vgrasp pose` does ([`crate::pose::find_python`]) and runs
//! `python -m vgrasp export-policy` on the chosen policy.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// Arguments of `vgrasp export-policy`.
#[derive(clap::Args)]
pub struct ExportPolicyArgs {
    /// A policy.json (default: the bundled policy, or the --run's).
    pub policy: Option<PathBuf>,
    /// A run folder: its policy.json.
    #[arg(long, conflicts_with = "policy")]
    pub run: Option<PathBuf>,
    /// The ONNX file to write.
    #[arg(short, long, default_value = "policy.onnx")]
    pub out: PathBuf,
    /// ONNX opset.
    #[arg(long, default_value_t = 17)]
    pub opset: u32,
}

/// Runs `vgrasp export-policy`.
pub fn run(args: &ExportPolicyArgs) -> Result<()> {
    // the bundled policy is compiled in: hand Python a copy of its bytes
    let mut bundled = None;
    let policy = match (&args.policy, &args.run) {
        (Some(p), _) => p.clone(),
        (None, Some(run)) => run.join("policy.json"),
        (None, None) => {
            let f = tempfile::Builder::new()
                .prefix("vgrasp-bundled-policy-")
                .suffix(".json")
                .tempfile()
                .context("a temporary file for the bundled policy")?;
            std::fs::write(f.path(), vg_train::bundled::POLICY_JSON)
                .context("writing the bundled policy to a temporary file")?;
            let p = f.path().to_path_buf();
            bundled = Some(f);
            p
        }
    };
    if bundled.is_none() && !policy.is_file() {
        bail!("{}: no such policy file", policy.display());
    }
    let python = crate::pose::find_python();
    let status = Command::new(&python)
        .args(["-m", "vgrasp", "export-policy"])
        .arg(&policy)
        .arg("-o")
        .arg(&args.out)
        .arg("--opset")
        .arg(args.opset.to_string())
        .status()
        .with_context(|| {
            format!(
                "cannot run {} (set {} to a Python with the vgrasp package and onnx)",
                python.display(),
                crate::pose::PYTHON_ENV
            )
        })?;
    drop(bundled);
    if !status.success() {
        bail!(
            "{} -m vgrasp export-policy failed ({status}); it needs the vgrasp Python package and onnx (scripts/setup.sh installs both into .venv)",
            python.display()
        );
    }
    Ok(())
}
