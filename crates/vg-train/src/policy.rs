//! A trained policy with what it was trained on: its run settings and its reference.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use vg_ppo::Policy;

use crate::bundled;
use crate::config::RunConfig;
use crate::episode::Driver;
use crate::reference::{ChosenReference, PolicyMeta, REFERENCE_FILE, choose_reference};

/// A policy with the run settings it was trained with.
pub struct LoadedPolicy {
    /// The policy.
    pub policy: Policy,
    /// Its run's settings (for a bare policy file: its sidecar, or the environment and hand it
    /// records, or the bundled defaults).
    pub config: RunConfig,
    /// Where it came from.
    pub path: PathBuf,
    /// What the policy file records of its training (reference digest, hand, env settings).
    pub meta: Option<PolicyMeta>,
    /// The run folder, for `--run`.
    pub run: Option<PathBuf>,
    /// It is the bundled policy ([`bundled::POLICY_JSON`]).
    pub bundled: bool,
}

impl LoadedPolicy {
    /// The reference to play this policy on: `given` (refused when it is not the policy's own
    /// unless `allow_other`), else the policy's own ([`crate::reference::choose_reference`]).
    pub fn reference(&self, given: Option<&Path>, allow_other: bool) -> Result<ChosenReference> {
        let copy = match &self.run {
            Some(r) => Some(r.join(REFERENCE_FILE)),
            None if self.bundled => None,
            // a policy file inside a run folder: the copy beside it, when it is the policy's own
            None => self
                .path
                .parent()
                .map(|d| d.join(REFERENCE_FILE))
                .filter(|c| {
                    c.is_file()
                        && self.meta.as_ref().is_some_and(|m| {
                            crate::util::sha256_file(c).is_ok_and(|d| d == m.reference_sha256)
                        })
                }),
        };
        choose_reference(
            &self.path,
            self.meta.as_ref(),
            copy.as_deref(),
            given,
            allow_other,
        )
    }

    /// Refuses `reference` when the policy records another one as what it was trained on (a
    /// policy that records none is taken to match, as [`LoadedPolicy::reference`] does).
    pub fn ensure_trained_on(&self, reference: &crate::Reference) -> Result<()> {
        match &self.meta {
            Some(m) if m.reference_sha256 != reference.sha256 => bail!(
                "{} was trained on the reference with sha256 {} ({}), not {} (sha256 {})",
                self.path.display(),
                crate::reference::short(&m.reference_sha256),
                m.reference_source,
                reference.path.display(),
                crate::reference::short(&reference.sha256)
            ),
            _ => Ok(()),
        }
    }

    /// The policy as a [`Driver`].
    pub fn driver(&self) -> Driver<'_> {
        Driver::Policy {
            policy: &self.policy,
        }
    }
}

/// A run folder's settings (its `config.toml`) and that file's path.
pub fn run_settings(run: &Path) -> Result<(RunConfig, PathBuf)> {
    let path = run.join("config.toml");
    if !path.is_file() {
        bail!(
            "{}: no such run settings file (is {} a run folder?)",
            path.display(),
            run.display()
        );
    }
    Ok((RunConfig::read(&path)?, path))
}

/// Loads a run folder `run` (its policy.json and config.toml), a policy file `policy` (with the
/// `NAME.config.toml` beside `NAME.json` when there is one, else the settings the policy
/// records, else the bundled default settings), or, with neither, the bundled policy.
pub fn load_policy(run: Option<&Path>, policy: Option<&Path>) -> Result<LoadedPolicy> {
    let (path, config, policy, bundled) = match (run, policy) {
        (Some(run), _) => {
            let config = Some(run_settings(run)?.0);
            let path = run.join("policy.json");
            (path.clone(), config, read_policy(&path)?, false)
        }
        (None, Some(path)) => {
            let side = path.with_extension("config.toml");
            let config = if side.is_file() {
                Some(RunConfig::read(&side)?)
            } else {
                None
            };
            (path.to_path_buf(), config, read_policy(path)?, false)
        }
        (None, None) => {
            let path = PathBuf::from(bundled::POLICY_PATH);
            let config = bundled::policy_config()?;
            let policy = Policy::from_json_bytes(bundled::POLICY_JSON, &path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            (path, Some(config), policy, true)
        }
    };
    let meta = PolicyMeta::of(&policy, &path)?;
    let config = match (config, &meta) {
        (Some(c), _) => c,
        (None, Some(m)) => RunConfig {
            hand: m.hand.clone(),
            env: m.env.clone(),
            ..bundled::config()?
        },
        (None, None) => {
            log::warn!(
                "{}: no {} beside it and no settings inside; using the environment settings of the bundled {}",
                path.display(),
                path.with_extension("config.toml").display(),
                bundled::CONFIG_PATH
            );
            bundled::config()?
        }
    };
    for (what, expected, found) in [
        ("obs_dim", config.env.obs_dim(), policy.obs_dim()),
        ("action_dim", config.env.act_dim(), policy.action_dim()),
    ] {
        if expected != found {
            let e = vg_ppo::PpoError::DimMismatch {
                path: path.clone(),
                what,
                expected,
                found,
            };
            bail!("{}: {e}", path.display());
        }
    }
    Ok(LoadedPolicy {
        policy,
        config,
        path,
        meta,
        run: run.map(Path::to_path_buf),
        bundled,
    })
}

fn read_policy(path: &Path) -> Result<Policy> {
    if !path.is_file() {
        bail!("{}: no such policy file", path.display());
    }
    Policy::load(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}
