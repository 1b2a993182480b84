//! The bundled inputs, compiled in: the reference grasp, the default run settings and the
//! bundled policy (all made by the project; assets/README.md says how). A program built on this
//! crate finds them wherever it runs, installed or not.

use std::path::PathBuf;

use anyhow::Result;

use crate::reference::Reference;

/// Where the bundled reference motion lives in the repository (its name in messages and in
/// what a run records).
pub const REFERENCE_PATH: &str = "assets/reference/sphere.json";
/// The bundled reference motion's bytes (`vgrasp reconstruct`'s output format).
pub const REFERENCE_JSON: &[u8] = include_bytes!("../../../assets/reference/sphere.json");

/// Where the bundled default run settings live in the repository.
pub const CONFIG_PATH: &str = "assets/config/default.toml";
/// The bundled default run settings (TOML), as generated from [`crate::RunConfig::default`].
pub const CONFIG_TOML: &str = include_str!("../../../assets/config/default.toml");

/// Where the bundled policy lives in the repository.
pub const POLICY_PATH: &str = "assets/policy/sphere.json";
/// Where the bundled policy's run settings live in the repository.
pub const POLICY_CONFIG_PATH: &str = "assets/policy/sphere.config.toml";
/// The bundled policy (a vg-ppo checkpoint, trained on spheres).
#[cfg(feature = "ppo")]
pub const POLICY_JSON: &[u8] = include_bytes!("../../../assets/policy/sphere.json");
/// The bundled policy's run settings (TOML).
pub const POLICY_CONFIG_TOML: &str = include_str!("../../../assets/policy/sphere.config.toml");

/// The bundled reference motion.
pub fn reference() -> Result<Reference> {
    Reference::from_bytes(PathBuf::from(REFERENCE_PATH), REFERENCE_JSON.to_vec())
}

/// The bundled default run settings: [`crate::RunConfig::default`], which
/// `assets/config/default.toml` is generated from (a test keeps the two equal).
#[cfg(feature = "ppo")]
pub fn config() -> Result<crate::config::RunConfig> {
    Ok(crate::config::RunConfig::default())
}

/// The bundled policy's run settings ([`POLICY_CONFIG_TOML`]).
#[cfg(feature = "ppo")]
pub fn policy_config() -> Result<crate::config::RunConfig> {
    crate::config::RunConfig::from_toml(
        POLICY_CONFIG_TOML,
        std::path::Path::new(POLICY_CONFIG_PATH),
    )
}

/// The opening comment of `assets/config/default.toml`.
pub const CONFIG_HEADER: &str = "\
The default run settings of `vgrasp train` (and `vgrasp experiment paper`), generated from the
code (vg_train::RunConfig::default, with the fields' documentation): do not edit; a test checks
it is up to date. `vgrasp train --config FILE` reads a file like it, in which any key left out
keeps the value given here; the options (--object, --steps, ...) override single keys, and
`vgrasp config show` prints what a run would use and where each value came from.";
