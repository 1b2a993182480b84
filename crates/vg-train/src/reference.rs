//! What a run remembers of what it learnt from: the reference motion (a copy in the run folder
//! and its sha256), the hand and the environment settings, recorded in the run folder and in
//! `policy.json` itself, so that evaluation plays a policy on its own reference by default and
//! refuses another one unless asked.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use vg_env::EnvConfig;
use vg_filter::Motion;
use vg_filter::reference::ReferenceFile;

/// The copy of the reference motion in a run folder.
pub const REFERENCE_FILE: &str = "reference.json";
/// The resolved hand spec in a run folder.
pub const HAND_FILE: &str = "hand.toml";

/// The first 12 hex digits of a digest, for messages.
pub fn short(digest: &str) -> &str {
    &digest[..digest.len().min(12)]
}

/// A reference motion file: where it was read, its bytes' sha256 and the motion.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Where it was read.
    pub path: PathBuf,
    /// sha256 of the file's bytes.
    pub sha256: String,
    /// The file's bytes (copied verbatim into a run folder).
    pub bytes: Vec<u8>,
    /// The motion.
    pub motion: Motion,
}

impl Reference {
    /// Reads a reference motion file (`vgrasp reconstruct`'s output).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("{}: cannot read the reference motion", path.display()))?;
        Self::from_bytes(path.to_path_buf(), bytes)
    }

    /// A reference file's `bytes`, named `path` in messages.
    pub fn from_bytes(path: PathBuf, bytes: Vec<u8>) -> Result<Self> {
        let text = std::str::from_utf8(&bytes)
            .with_context(|| format!("{}: not UTF-8 text", path.display()))?;
        let motion = ReferenceFile::parse(text, &path)?.motion(&path)?;
        Ok(Reference {
            sha256: crate::util::sha256_hex(&bytes),
            path,
            bytes,
            motion,
        })
    }

    /// A motion made in code, as the reference file [`ReferenceFile::new`] writes for it
    /// (stage `stage`), named `name` in messages; its digest is that file's.
    pub fn from_motion(motion: &Motion, name: &str, stage: &str) -> Result<Self> {
        let file = ReferenceFile::new(motion, stage, serde_json::json!({ "made-by": name }));
        Self::from_bytes(PathBuf::from(name), file.to_json().into_bytes())
    }

    /// The bundled reference motion ([`crate::bundled::REFERENCE_JSON`]).
    pub fn bundled() -> Result<Self> {
        crate::bundled::reference()
    }

    /// `path`, or the bundled reference when `None`.
    pub fn read_or_bundled(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::read(p),
            None => Self::bundled(),
        }
    }
}

/// What `policy.json` records of its training (the checkpoint's `metadata`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct PolicyMeta {
    /// sha256 of the reference motion file it was trained on.
    pub reference_sha256: String,
    /// Where that file was read at training time (informative).
    pub reference_source: String,
    /// The hand (normal, long, short, irregular or a spec TOML path).
    pub hand: String,
    /// The environment settings it was trained in.
    pub env: EnvConfig,
}

impl PolicyMeta {
    /// As the checkpoint's metadata value.
    pub fn to_value(&self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(self)?)
    }

    /// Reads it back from a loaded policy; `None` for a policy file written before policies
    /// carried it.
    #[cfg(feature = "ppo")]
    pub fn of(policy: &vg_ppo::Policy, path: &Path) -> Result<Option<Self>> {
        Self::from_metadata(policy.metadata(), path)
    }

    /// Reads it back from a checkpoint's metadata value (`path` names the file in errors).
    pub fn from_metadata(
        metadata: Option<&serde_json::Value>,
        path: &Path,
    ) -> Result<Option<Self>> {
        metadata
            .map(|v| {
                serde_json::from_value(v.clone())
                    .with_context(|| format!("{}: its metadata is not vgrasp's", path.display()))
            })
            .transpose()
    }
}

/// The reference an episode is played on, and how it relates to the policy's.
#[derive(Debug, Clone)]
pub struct ChosenReference {
    /// The reference.
    pub reference: Reference,
    /// It differs from the one the policy was trained on (`--allow-other-reference`).
    pub other: bool,
}

/// Picks the reference to play a policy on. `given` (`--reference`) must be the one the policy
/// was trained on (same sha256) unless `allow_other`; without it the policy's own reference is
/// used: the run folder's copy, or the bundled one when the policy was trained on that. A policy
/// that records no reference (written before policies did) plays on `given` or the bundled one.
pub fn choose_reference(
    policy_path: &Path,
    meta: Option<&PolicyMeta>,
    run_copy: Option<&Path>,
    given: Option<&Path>,
    allow_other: bool,
) -> Result<ChosenReference> {
    let expected = meta.map(|m| m.reference_sha256.as_str());
    if let Some(p) = given {
        let r = Reference::read(p)?;
        let other = expected.is_some_and(|d| d != r.sha256);
        if other && !allow_other {
            let d = expected.unwrap_or_default();
            bail!(
                "{}: sha256 {} differs from the reference {} was trained on (sha256 {}{}); give --allow-other-reference to play it on this one anyway",
                p.display(),
                short(&r.sha256),
                policy_path.display(),
                short(d),
                run_copy.map_or(String::new(), |c| format!(", copied to {}", c.display()))
            );
        }
        return Ok(ChosenReference {
            reference: r,
            other,
        });
    }
    if let Some(copy) = run_copy.filter(|c| c.is_file()) {
        let r = Reference::read(copy)?;
        if let Some(d) = expected
            && d != r.sha256
        {
            bail!(
                "{}: sha256 {} is not the reference {} was trained on (sha256 {}): the copy was changed after training",
                copy.display(),
                short(&r.sha256),
                policy_path.display(),
                short(d)
            );
        }
        return Ok(ChosenReference {
            reference: r,
            other: false,
        });
    }
    let bundled = Reference::bundled()?;
    match expected {
        Some(d) if d != bundled.sha256 => bail!(
            "{} was trained on a reference with sha256 {} ({}), which is not at hand: give it with --reference",
            policy_path.display(),
            short(d),
            meta.map_or("", |m| m.reference_source.as_str())
        ),
        Some(_) => Ok(ChosenReference {
            reference: bundled,
            other: false,
        }),
        None => {
            log::warn!(
                "{}: records no reference motion (written before policies did); playing it on the bundled {}",
                policy_path.display(),
                bundled.path.display()
            );
            Ok(ChosenReference {
                reference: bundled,
                other: false,
            })
        }
    }
}
