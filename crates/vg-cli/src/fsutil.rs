//! File helpers: atomic writes (and, re-exported, hashing and settings files).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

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

// hashing and settings files are the training library's; the binary's own calls go through here
pub use vg_train::util::{read_toml, relative_to_cwd, sha256_file};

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
