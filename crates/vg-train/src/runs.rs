//! Run folders: training into one, and reading back what a run wrote.
//!
//! A run folder holds `config.toml` (the settings), `hand.toml`, `reference.json` (a copy of
//! the reference, [`REFERENCE_FILE`]), `checkpoint.json` after every iteration, `metrics.csv`
//! (one row per iteration, by cleanrl's names), `curves.png` and, once the budget is spent,
//! `policy.json`. [`load_policy`](crate::load_policy) reads such a folder back.
//!
//! ```no_run,standalone_crate
//! # fn main() -> anyhow::Result<()> {
//! use vg_train::runs::RunFolder;
//! use vg_train::{Reference, StopToken, bundled, hand_spec};
//!
//! let mut cfg = bundled::config()?;
//! cfg.ppo.total_timesteps = 64 * 90 * 2;
//! let folder = RunFolder::new("runs/mine");
//! let mut trainer = folder.start(cfg.clone(), &hand_spec(&cfg.hand)?, Reference::bundled()?)?;
//! let report = folder.train(&mut trainer, &mut (), &StopToken::new())?;
//! assert!(!report.stopped && folder.path().join("policy.json").is_file());
//! # Ok(())
//! # }
//! ```

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use vg_hand::HandSpec;

use crate::reference::{HAND_FILE, REFERENCE_FILE, Reference, short};
use crate::util::write_atomic;
use crate::{MetricsSink, Progress, RunConfig, StopToken, TrainReport, Trainer};

/// The metrics file of a run folder.
pub const METRICS_FILE: &str = "metrics.csv";
/// The checkpoint of a run folder, saved after every iteration.
pub const CHECKPOINT_FILE: &str = "checkpoint.json";
/// The trained policy of a run folder, written once the budget is spent (with `[target]
/// keep-best`, the best check's).
pub const POLICY_FILE: &str = "policy.json";
/// With `[target] keep-best`, the best check's policy as training goes, and at its end a copy
/// of it is `policy.json`.
pub const BEST_POLICY_FILE: &str = "policy-best.json";
/// With `[target] keep-best`, the last iteration's policy.
pub const LAST_POLICY_FILE: &str = "policy-last.json";
/// The settings of a run folder.
pub const CONFIG_FILE: &str = "config.toml";

/// A run folder (it need not exist yet).
#[derive(Debug, Clone)]
pub struct RunFolder {
    dir: PathBuf,
}

impl RunFolder {
    /// The run folder at `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        RunFolder { dir: dir.into() }
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    /// Its checkpoint's path.
    pub fn checkpoint(&self) -> PathBuf {
        self.dir.join(CHECKPOINT_FILE)
    }

    /// A new run of `cfg` with `hand` on `reference`: creates the folder and writes its
    /// settings, hand and reference copy (atomically), and returns the trainer, saving its
    /// checkpoints into the folder.
    pub fn start(&self, cfg: RunConfig, hand: &HandSpec, reference: Reference) -> Result<Trainer> {
        std::fs::create_dir_all(&self.dir)
            .with_context(|| format!("{}: cannot create the run folder", self.dir.display()))?;
        write_atomic(
            &self.dir.join(CONFIG_FILE),
            toml::to_string(&cfg)?.as_bytes(),
        )?;
        write_atomic(&self.dir.join(HAND_FILE), toml::to_string(hand)?.as_bytes())?;
        let bytes = reference.bytes.clone();
        let mut trainer = Trainer::new(cfg, hand, reference)?;
        write_atomic(&self.dir.join(REFERENCE_FILE), &bytes)?;
        trainer.save_checkpoints_to(self.checkpoint());
        trainer.save_best_to(self.dir.join(BEST_POLICY_FILE));
        Ok(trainer)
    }

    /// Continues the run from its checkpoint, with its own settings and reference: `steps`
    /// changes the budget; `reference`, when given, must be the run's own (by sha256). A run
    /// folder from before runs kept their reference takes `reference`, or the bundled one.
    pub fn resume(&self, steps: Option<u64>, reference: Option<&Path>) -> Result<Trainer> {
        let ckpt = self.checkpoint();
        if !ckpt.is_file() {
            bail!("{}: no checkpoint to resume from", ckpt.display());
        }
        let mut cfg = RunConfig::read(&self.dir.join(CONFIG_FILE))?;
        if let Some(s) = steps {
            cfg.ppo.total_timesteps = s;
        }
        cfg.target.validate()?;
        let copy = self.dir.join(REFERENCE_FILE);
        let reference = if copy.is_file() {
            let own = Reference::read(&copy)?;
            if let Some(p) = reference {
                let given = Reference::read(p)?;
                if given.sha256 != own.sha256 {
                    bail!(
                        "{}: sha256 {} is not the reference {} was trained on ({}, sha256 {}): --resume continues on its own",
                        p.display(),
                        short(&given.sha256),
                        self.dir.display(),
                        copy.display(),
                        short(&own.sha256)
                    );
                }
            }
            own
        } else {
            Reference::read_or_bundled(reference)?
        };
        let spec = crate::hand_spec(&cfg.hand)?;
        write_atomic(
            &self.dir.join(CONFIG_FILE),
            toml::to_string(&cfg)?.as_bytes(),
        )?;
        write_atomic(
            &self.dir.join(HAND_FILE),
            toml::to_string(&spec)?.as_bytes(),
        )?;
        let bytes = (!copy.is_file()).then(|| reference.bytes.clone());
        // the budget may have been changed; everything else must agree
        let mut trainer = Trainer::resume(cfg, &spec, reference, &ckpt).with_context(|| {
            format!(
                "--resume continues on its own reference and config.toml (those of {})",
                self.dir.display()
            )
        })?;
        if let Some(bytes) = bytes {
            write_atomic(&copy, &bytes)?;
        }
        trainer.save_checkpoints_to(ckpt);
        trainer.save_best_to(self.dir.join(BEST_POLICY_FILE));
        Ok(trainer)
    }

    /// Trains until the budget is spent or `stop` is asked: every iteration's metrics go to
    /// the folder's metrics.csv (appended to on a resumed run, keeping its columns) and to
    /// `sink`; then curves.png is drawn and, unless stopped, policy.json written: the last
    /// iteration's, or with `[target] keep-best` the best check's (the last iteration's then goes
    /// to policy-last.json).
    pub fn train(
        &self,
        trainer: &mut Trainer,
        sink: &mut dyn MetricsSink,
        stop: &StopToken,
    ) -> Result<TrainReport> {
        let csv_path = self.dir.join(METRICS_FILE);
        let mut csv = if trainer.global_step() > 0 && csv_path.is_file() {
            CsvSink::append(&csv_path)?
        } else {
            CsvSink::create(&csv_path)?
        };
        let report = trainer.run(&mut Tee(&mut csv, sink), stop)?;
        let name = self
            .dir
            .file_name()
            .map_or_else(|| "run".to_string(), |n| n.to_string_lossy().into_owned());
        plot_curves(
            &[(name.clone(), self.dir.clone())],
            &format!("training: {name}"),
            &self.dir.join("curves.png"),
        )?;
        if !report.stopped {
            match report.best_check {
                Some(_) if trainer.config().target.keep_best => {
                    trainer.save_policy(self.dir.join(LAST_POLICY_FILE))?;
                    let best =
                        std::fs::read(self.dir.join(BEST_POLICY_FILE)).with_context(|| {
                            format!(
                                "{}: cannot read the best check's policy",
                                self.dir.display()
                            )
                        })?;
                    write_atomic(&self.dir.join(POLICY_FILE), &best)?;
                }
                _ => trainer.save_policy(self.dir.join(POLICY_FILE))?,
            }
        }
        Ok(report)
    }
}

/// A training run stopped by its [`StopToken`] before its budget was spent (its checkpoint is
/// saved): `vgrasp` exits with status 130 and this message.
#[derive(Debug)]
pub struct Interrupted(pub String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

/// Both sinks, in turn.
struct Tee<'a>(&'a mut dyn MetricsSink, &'a mut dyn MetricsSink);

impl MetricsSink for Tee<'_> {
    fn record(&mut self, p: &Progress<'_>) -> Result<()> {
        self.0.record(p)?;
        self.1.record(p)
    }
}

/// `metrics.csv`: one row per iteration, by cleanrl's names; the first row's names are the
/// columns.
pub struct CsvSink {
    file: std::fs::File,
    path: PathBuf,
    header: Option<Vec<String>>,
}

impl CsvSink {
    /// A new file at `path` (an old one is replaced).
    pub fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("{}: cannot write", path.display()))?;
        Ok(CsvSink {
            file,
            path: path.to_path_buf(),
            header: None,
        })
    }

    /// Appends to the file at `path`, keeping its columns (a column it lacks is not logged, one
    /// not logged now gets NaN).
    pub fn append(path: &Path) -> Result<Self> {
        let header = read_metrics(path)?.0;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("{}: cannot write", path.display()))?;
        Ok(CsvSink {
            file,
            path: path.to_path_buf(),
            header: Some(header),
        })
    }
}

impl MetricsSink for CsvSink {
    fn record(&mut self, p: &Progress<'_>) -> Result<()> {
        let m = p.metrics;
        let columns = match &self.header {
            Some(h) => h,
            None => {
                let names: Vec<String> = m.iter().map(|(k, _)| k.to_string()).collect();
                writeln!(self.file, "{}", names.join(","))
                    .with_context(|| format!("{}: cannot write", self.path.display()))?;
                self.header.insert(names)
            }
        };
        let vals: Vec<String> = columns
            .iter()
            .map(|c| format!("{}", m.get(c).unwrap_or(f64::NAN)))
            .collect();
        writeln!(self.file, "{}", vals.join(","))
            .and_then(|()| self.file.flush())
            .with_context(|| format!("{}: cannot write", self.path.display()))
    }
}

/// The columns and rows of a metrics.csv (a value that is not a number reads as NaN).
pub fn read_metrics(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .with_context(|| format!("{}: empty", path.display()))?
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let row: Vec<f64> = l
            .split(',')
            .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if row.len() != header.len() {
            bail!(
                "{}:{}: {} values, the header has {}",
                path.display(),
                i + 2,
                row.len(),
                header.len()
            );
        }
        rows.push(row);
    }
    Ok((header, rows))
}

/// A finished run's training time, s: its last `charts/global_step` over `charts/SPS` (the
/// average rate since the start) in metrics.csv.
pub fn recorded_train_seconds(run: &Path) -> Result<f64> {
    let path = run.join(METRICS_FILE);
    let (header, rows) = read_metrics(&path)?;
    let last = rows
        .last()
        .with_context(|| format!("{}: no rows", path.display()))?;
    let col = |name: &str| -> Result<f64> {
        let i = header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no {name} column", path.display()))?;
        anyhow::ensure!(
            last[i].is_finite(),
            "{}: {name} in the last row is not a number",
            path.display()
        );
        Ok(last[i])
    };
    Ok(col("charts/global_step")? / col("charts/SPS")?)
}

/// Draws learning curves (return, Sim, η against env steps; the paper's Fig. 9) of one or more
/// runs (label, folder) into `out` (PNG or SVG), atomically.
pub fn plot_curves(runs: &[(String, PathBuf)], title: &str, out: &Path) -> Result<()> {
    use vg_viz::plot::{Curve, PALETTE, Panel, plot_panels};
    let cols = [
        ("charts/episodic_return", "episodic return", 1.0),
        ("eval/sim", "Sim (%)", 100.0),
        ("eval/eta", "eta (%)", 100.0),
    ];
    let mut panels: Vec<Panel> = cols
        .iter()
        .map(|(_, name, _)| Panel {
            title: (*name).to_string(),
            x_label: "env steps".into(),
            y_label: (*name).to_string(),
            curves: Vec::new(),
            markers: false,
        })
        .collect();
    for (k, (label, dir)) in runs.iter().enumerate() {
        let (header, rows) = read_metrics(&dir.join(METRICS_FILE))?;
        let col = |name: &str| header.iter().position(|h| h == name);
        let x = col("charts/global_step")
            .with_context(|| format!("{}: no charts/global_step column", dir.display()))?;
        for (p, (name, _, scale)) in cols.iter().enumerate() {
            let Some(c) = col(name) else { continue };
            panels[p].curves.push(Curve {
                label: label.clone(),
                color: PALETTE[k % PALETTE.len()],
                points: rows.iter().map(|r| (r[x], scale * r[c])).collect(),
            });
        }
    }
    let staged = crate::util::Staged::new(out)?;
    plot_panels(staged.path(), title, &panels)?;
    staged.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn train_seconds_come_from_the_last_metrics_row() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join(METRICS_FILE);
        std::fs::write(
            &csv,
            "charts/global_step,charts/SPS\n5760,2000\n11520,3000\n",
        )
        .unwrap();
        let s = recorded_train_seconds(dir.path()).unwrap();
        assert!((s - 3.84).abs() < 1e-9, "{s}");
        std::fs::write(&csv, "charts/global_step\n5760\n").unwrap();
        let e = recorded_train_seconds(dir.path()).unwrap_err().to_string();
        assert!(e.contains("charts/SPS") && e.contains("metrics.csv"), "{e}");
        std::fs::write(&csv, "a,b\n1,2\n3\n").unwrap();
        let e = read_metrics(&csv).unwrap_err().to_string();
        assert!(
            e.contains("metrics.csv:3: 1 values, the header has 2"),
            "{e}"
        );
    }
}
