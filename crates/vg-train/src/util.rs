//! Small helpers: atomic writes, hashing, TOML with the file and line in errors, paths for
//! reports.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};

/// A file written under a temporary name beside its destination, renamed into place on
/// [`Staged::commit`], removed if dropped uncommitted: no reader ever sees half a file.
pub struct Staged {
    tmp: tempfile::TempPath,
    dest: PathBuf,
}

impl Staged {
    /// A staging path beside `dest` that keeps its extension (encoders pick the format from it).
    pub fn new(dest: &Path) -> Result<Staged> {
        let dir = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !dir.is_dir() {
            anyhow::bail!(
                "{}: the folder {} does not exist",
                dest.display(),
                dir.display()
            );
        }
        let ext = dest
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        let tmp = tempfile::Builder::new()
            .prefix(".vgrasp-")
            .suffix(&ext)
            .tempfile_in(&dir)
            .with_context(|| {
                format!(
                    "{}: cannot create a temporary file in {}",
                    dest.display(),
                    dir.display()
                )
            })?
            .into_temp_path();
        Ok(Staged {
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    /// The temporary path to write to.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Stages `bytes`.
    pub fn with_bytes(dest: &Path, bytes: &[u8]) -> Result<Staged> {
        let s = Staged::new(dest)?;
        let mut f = std::fs::File::create(s.path())
            .with_context(|| format!("{}: cannot write", dest.display()))?;
        f.write_all(bytes)
            .and_then(|_| f.sync_all())
            .with_context(|| format!("{}: cannot write", dest.display()))?;
        Ok(s)
    }

    /// Renames the staged file into place.
    pub fn commit(self) -> Result<PathBuf> {
        let dest = self.dest.clone();
        // temporary files are created private (0600); a finished output is an ordinary file
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&self.tmp, std::fs::Permissions::from_mode(0o644));
        }
        self.tmp.persist(&dest).with_context(|| {
            format!(
                "{}: cannot move the finished file into place",
                dest.display()
            )
        })?;
        Ok(dest)
    }
}

/// Writes `bytes` to `dest` atomically.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<()> {
    Staged::with_bytes(dest, bytes)?.commit().map(|_| ())
}

/// Lower-case hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// SHA-256 of a file, hex.
pub fn sha256_file(path: &Path) -> Result<String> {
    sha256_files(&[path])
}

/// SHA-256 of the files' bytes one after the other, hex (an OpenPose folder's frame files).
pub fn sha256_files<P: AsRef<Path>>(paths: &[P]) -> Result<String> {
    let mut h = Sha256::new();
    for path in paths {
        let path = path.as_ref();
        let mut f = std::fs::File::open(path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        std::io::copy(&mut f, &mut h)
            .with_context(|| format!("{}: cannot read", path.display()))?;
    }
    Ok(hex(&h.finalize()))
}

fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Parses TOML settings text read from `path`; a syntax error or an unknown field names the
/// file and the line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str::<T>(text).map_err(|e| {
        let line = e
            .span()
            .map_or(1, |s| vg_filter::error::line_of(text, s.start));
        anyhow::anyhow!("{}: line {line}: {}", path.display(), e.message())
    })
}

/// Parses settings text read from `path` over `defaults`: the keys it gives replace those of
/// `defaults`, table by table, and every key it leaves out, in a section it gives too, keeps
/// the default (not the type's own `Default`). Errors as [`parse_toml`]'s: a syntax error, a
/// wrong type or an unknown key names the file and the line.
pub fn parse_over<T: serde::de::DeserializeOwned>(
    text: &str,
    path: &Path,
    mut defaults: toml::Table,
) -> Result<T> {
    // the typed parse first: its errors carry the line
    parse_toml::<T>(text, path)?;
    let given: toml::Table = parse_toml(text, path)?;
    merge(&mut defaults, given);
    T::deserialize(defaults).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))
}

/// Reads a TOML settings file (errors as [`parse_toml`]'s).
pub fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    parse_toml(&text, path)
}

/// `p` relative to the current folder when it lies inside it (what reports and files record,
/// so that they stay machine-neutral), else `p` as it is.
pub fn relative_to_cwd(p: &Path) -> String {
    let cwd = std::env::current_dir().ok();
    let p = cwd
        .as_deref()
        .and_then(|c| p.strip_prefix(c).ok())
        .unwrap_or(p);
    p.display().to_string()
}

/// Mean and population standard deviation (zeros for no values).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, var.sqrt())
}

/// Sets `over`'s keys on `base`, table by table.
pub fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Every leaf key of `t` (dotted), in order.
pub fn leaf_keys(t: &toml::Table, at: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        let key = if at.is_empty() {
            k.clone()
        } else {
            format!("{at}.{k}")
        };
        match v {
            toml::Value::Table(sub) => leaf_keys(sub, &key, out),
            _ => out.push(key),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staged_files_appear_only_on_commit() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("out.json");
        let s = Staged::with_bytes(&dest, b"{}").unwrap();
        assert!(!dest.exists());
        s.commit().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"{}");
        let dropped = Staged::with_bytes(&dir.path().join("gone.json"), b"x").unwrap();
        drop(dropped);
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "the uncommitted temp file is removed"
        );
        assert!(
            write_atomic(&dir.path().join("missing/x.json"), b"x")
                .unwrap_err()
                .to_string()
                .contains("does not exist")
        );
    }
}
