//! `--record OUT.mcap` (eval, train, demo, learn): episodes written as MCAP for Foxglove
//! ([`vg_viz::mcap`] lays them out), checked first and written atomically.

use std::io::{BufWriter, Write as _};
use std::path::Path;

use anyhow::{Context, Result, bail};
pub use vg_viz::mcap::{RecordStats, RecordedEpisode};

use crate::fsutil::Staged;
use vg_train::episode::EpisodeRun;

/// The episode `run` recorded (`run_episode` with `record = true`).
pub fn episode(run: &EpisodeRun) -> RecordedEpisode<'_> {
    RecordedEpisode::new(&run.frames, &run.steps)
}

/// Fails early, before any episode is run, if `path` cannot be written: its folder must exist
/// and its extension must be `.mcap`.
pub fn check_output(path: &Path) -> Result<()> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase());
    if ext.as_deref() != Some("mcap") {
        bail!(
            "{}: a recording is an MCAP file; name it *.mcap",
            path.display()
        );
    }
    // creating and dropping a staged file checks the folder and leaves nothing behind
    Staged::new(path).map(drop)
}

/// Writes `episodes` to `path` (atomically: nothing appears there unless every episode was
/// written) and returns what was written.
pub fn write_mcap(path: &Path, episodes: &[RecordedEpisode<'_>]) -> Result<RecordStats> {
    check_output(path)?;
    vg_viz::mcap::check_episodes(episodes).with_context(|| format!("{}", path.display()))?;
    let staged = Staged::new(path)?;
    let file = std::fs::File::create(staged.path())
        .with_context(|| format!("{}: cannot write", path.display()))?;
    let (mut buf, stats) = vg_viz::mcap::write_mcap(BufWriter::new(file), episodes)
        .with_context(|| format!("{}", path.display()))?;
    buf.flush()
        .with_context(|| format!("{}: cannot write", path.display()))?;
    let file = buf
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{}: cannot write: {}", path.display(), e.error()))?;
    file.sync_all()
        .with_context(|| format!("{}: cannot write", path.display()))?;
    staged.commit()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vg_env::{SceneState, StepInfo};

    fn scene() -> SceneState {
        let reference = vg_train::Reference::bundled().unwrap().motion;
        let mut env =
            vg_env::GraspEnv::new(Default::default(), Default::default(), &reference).unwrap();
        env.reset(Some(0));
        env.scene_state().unwrap()
    }

    #[test]
    fn a_bad_recording_leaves_nothing_and_a_good_one_its_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.mcap");
        let mut frames = vec![scene(), scene()];
        let steps = [StepInfo::default()];
        let e = write_mcap(&p, &[RecordedEpisode::new(&frames, &steps)]).unwrap_err();
        assert!(format!("{e:#}").contains("must increase"), "{e:#}");
        let e = write_mcap(&dir.path().join("x.txt"), &[]).unwrap_err();
        assert!(e.to_string().contains("name it *.mcap"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        frames[1].time = 1.0 / 30.0;
        let s = write_mcap(&p, &[RecordedEpisode::new(&frames, &steps)]).unwrap();
        assert_eq!(s.bytes, std::fs::metadata(&p).unwrap().len());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
