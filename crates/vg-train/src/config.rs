//! The settings of one training run (`config.toml` in a run folder) and its target check.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use vg_env::{EnvConfig, ObjectKind};
use vg_ppo::PpoConfig;

/// One training run's settings (`--config`, written to `config.toml` in the run folder).
#[derive(Debug, Clone, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RunConfig {
    /// Root seed. Default 1.
    pub seed: u64,
    /// Number of parallel environments. Default 64.
    pub agents: usize,
    /// Worker threads of the env pool (0: all cores). Default 0.
    pub threads: usize,
    /// Hand morphology: normal, long, short, irregular. Default normal.
    pub hand: String,
    /// The environment.
    pub env: EnvConfig,
    /// The learner.
    pub ppo: PpoConfig,
    /// The target check during training.
    pub target: TargetConfig,
}

/// The target check during training (`[target]` in a run config): every `every` PPO iterations
/// the deterministic policy plays one episode of `object` at `lambda` with no placement noise
/// (the paper's evaluation), and metrics.csv gets `target/sim`, `target/eta` and `target/met`
/// (not a number between checks). The first check that meets both thresholds gives the time to
/// target, printed at the end of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TargetConfig {
    /// PPO iterations between checks (the last iteration is always checked); 0 turns the check
    /// off. Default 5.
    pub every: u64,
    /// Object. Default `sphere`.
    pub object: ObjectKind,
    /// Size factor. Default 0.75.
    pub lambda: f64,
    /// Sim to reach, a fraction. Default 0.86 (the sphere target).
    pub sim: f64,
    /// η to stay at or below, a fraction. Default 0.015 (the sphere target).
    pub eta: f64,
    /// The validation hold to reach as well, a fraction; unset (the default), none is checked.
    /// It is the figure `scripts/select_policy.sh` ranks runs by: the mean hold-test success
    /// of `object` over λ 0.5, 0.6, ..., 1.0, 10 episodes a size with 5 mm placement noise on
    /// the validation seeds 2000-2009, never a report's. Such a check costs 60 episodes and
    /// their hold tests.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold: Option<f64>,
    /// The validation η to reach as well, as a fraction of the no-learning baseline's on the
    /// same validation episodes (0.5: at most half of it), with a grasp rate at least the
    /// baseline's; unset (the default), none is checked. η and the grasp rate pool the
    /// validation episodes of [`TargetConfig::hold`] (λ 0.5-1.0, 5 mm placement noise, seeds
    /// 2000-2009); the baseline plays them once, when the first check is made.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_vs_baseline: Option<f64>,
    /// The objects whose validation episodes [`TargetConfig::hold`] and
    /// [`TargetConfig::eta_vs_baseline`] judge; each must be one the run trains on. Empty (the
    /// default): `object` alone. With several, each object plays its own validation episodes
    /// and the check takes the worst of them: the lowest hold, the highest η against the
    /// baseline's, and every object's grasp rate at least the baseline's on it. A check then
    /// costs 60 episodes an object.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub validate_on: Vec<ObjectKind>,
    /// Keep the policy of the best check, not the last iteration's: a run folder's
    /// `policy.json` is then the policy at the check with the best validation figures (one that
    /// met the target before one that did not, then the higher validation hold, then the lower
    /// η against the baseline's), and `policy-last.json` the last iteration's. The validation
    /// episodes (seeds 2000-2009) are never a report's, so this selects a model as early
    /// stopping does, on held-out episodes. Needs `hold` or `eta-vs-baseline`. A resumed run
    /// ranks the checks of its own session. Default false.
    pub keep_best: bool,
    /// sha256 of the reference motion these thresholds are set for: training on another
    /// reference checks no target (and says so). Unset: the thresholds apply to any reference.
    /// The bundled settings set it to the bundled sphere grasp's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_sha256: Option<String>,
}

/// The validation episodes' figures (λ 0.5-1.0 of the target's object, 5 mm placement noise,
/// seeds 2000-2009), pooled over the sizes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Validation {
    /// Hold-test successes, a fraction.
    pub hold: f64,
    /// η over the episodes that grasped; `None` when none did.
    pub eta: Option<f64>,
    /// Episodes that grasped (all five tips in contact at once), a fraction.
    pub grasp_rate: f64,
}

impl Default for TargetConfig {
    fn default() -> Self {
        TargetConfig {
            every: 5,
            object: ObjectKind::Sphere,
            lambda: 0.75,
            sim: 0.86,
            eta: 0.015,
            hold: None,
            eta_vs_baseline: None,
            validate_on: Vec::new(),
            keep_best: false,
            reference_sha256: None,
        }
    }
}

impl TargetConfig {
    /// Checks the fields, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            bail!("target.lambda: must be > 0, got {}", self.lambda);
        }
        if !(0.0..=1.0).contains(&self.sim) {
            bail!("target.sim: must be a fraction in [0, 1], got {}", self.sim);
        }
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            bail!("target.eta: must be >= 0, got {}", self.eta);
        }
        if let Some(h) = self.hold
            && !(0.0..=1.0).contains(&h)
        {
            bail!("target.hold: must be a fraction in [0, 1], got {h}");
        }
        if let Some(r) = self.eta_vs_baseline
            && !(r.is_finite() && r > 0.0)
        {
            bail!("target.eta-vs-baseline: must be > 0, got {r}");
        }
        if self.keep_best && self.hold.is_none() && self.eta_vs_baseline.is_none() {
            bail!(
                "target.keep-best: the best check is judged on the validation episodes; set \
                 target.hold or target.eta-vs-baseline"
            );
        }
        if !self.validate_on.is_empty() && self.hold.is_none() && self.eta_vs_baseline.is_none() {
            bail!(
                "target.validate-on: names the objects of the validation episodes; set \
                 target.hold or target.eta-vs-baseline"
            );
        }
        for (i, k) in self.validate_on.iter().enumerate() {
            if self.validate_on[..i].contains(k) {
                bail!("target.validate-on: {} is named twice", k.name());
            }
        }
        Ok(())
    }

    /// The objects of the validation episodes: [`TargetConfig::validate_on`], or `object`
    /// when it is empty.
    pub fn validation_objects(&self) -> Vec<ObjectKind> {
        if self.validate_on.is_empty() {
            vec![self.object]
        } else {
            self.validate_on.clone()
        }
    }

    /// Whether these thresholds are set for the reference with digest `sha256`.
    pub fn applies_to(&self, sha256: &str) -> bool {
        self.reference_sha256.as_deref().is_none_or(|d| d == sha256)
    }

    /// `Sim ≥ sim` and `η ≤ eta`; never met without a grasp (`eta` is `None` when the five
    /// tips were never all in contact).
    pub fn met(&self, sim: f64, eta: Option<f64>) -> bool {
        sim >= self.sim && eta.is_some_and(|e| e <= self.eta)
    }

    /// Whether the validation hold `hold` reaches [`TargetConfig::hold`] (always, when no hold
    /// is asked for).
    pub fn hold_met(&self, hold: Option<f64>) -> bool {
        self.hold.is_none_or(|want| hold.is_some_and(|h| h >= want))
    }

    /// Whether the validation figures `ours` meet [`TargetConfig::eta_vs_baseline`] against the
    /// baseline's `base` (always, when it is not asked for): η at most that share of the
    /// baseline's, and a grasp rate at least its. Never met without a grasp; a baseline that
    /// never grasps leaves only the grasp rate to beat.
    pub fn eta_met(&self, ours: Option<&Validation>, base: Option<&Validation>) -> bool {
        let Some(r) = self.eta_vs_baseline else {
            return true;
        };
        let (Some(o), Some(b)) = (ours, base) else {
            return false;
        };
        let eta_ok = match (o.eta, b.eta) {
            (Some(e), Some(be)) => e <= r * be,
            (Some(_), None) => true,
            (None, _) => false,
        };
        eta_ok && o.grasp_rate >= b.grasp_rate
    }

    /// One line naming the case and the thresholds.
    pub fn describe(&self) -> String {
        // percentages rounded past float noise (0.07 prints 7, not 7.000000000000001)
        let pct = |v: f64| (v * 1e8).round() / 1e6;
        let on = match self.validate_on.as_slice() {
            [] => String::new(),
            kinds => format!(
                " (the worst of {})",
                kinds
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        format!(
            "{} λ {}, no placement noise: Sim ≥ {}%, η ≤ {}%{}{}",
            self.object.name(),
            self.lambda,
            pct(self.sim),
            pct(self.eta),
            self.hold.map_or(String::new(), |h| format!(
                "; validation hold over λ 0.5-1.0{on} ≥ {}%",
                pct(h)
            )),
            self.eta_vs_baseline.map_or(String::new(), |r| format!(
                "; validation η{on} ≤ {}% of the no-learning baseline's, grasp rate ≥ its",
                pct(r)
            ))
        )
    }
}

impl RunConfig {
    /// Checks every section, naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        self.env.validate()?;
        self.ppo
            .validate()
            .map_err(|e| anyhow::anyhow!("ppo: {e}"))?;
        self.target.validate()?;
        let kinds = &self.env.object.kinds;
        if let Some(k) = self.target.validate_on.iter().find(|k| !kinds.contains(k)) {
            let trained: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
            bail!(
                "target.validate-on: {} is not an object this run trains on (env.object.kinds: {})",
                k.name(),
                trained.join(", ")
            );
        }
        if self.agents == 0 {
            bail!("agents: must be at least 1");
        }
        Ok(())
    }
}

/// Where the run settings depart from the libraries' own defaults (vg-env's [`EnvConfig`], which
/// is the paper's environment, and vg-ppo's [`PpoConfig`], which is cleanrl's), and why: the
/// bundled settings file gives each reason beside its key.
pub const RUN_DEFAULTS: &[(&str, &str)] = &[
    (
        "env.action-mode",
        "vgrasp trains in the residual mode, a correction on the reference's feedforward, not \
         the paper's velocity action: learning starts from imitation and spends its budget on \
         adapting (the ablation's velocity row, docs/results.md, trains the paper's)",
    ),
    (
        "env.reward.centroid-max",
        "0.03 m, not the paper-scale 0.1: the centroid term's slope over the few millimetres \
         η measures (a 5 mm error costs 17% of the term, 5% at 0.1); set with the first \
         bundled settings, not measured against 0.1 since",
    ),
    (
        "ppo.total-timesteps",
        "180 iterations of 64 environments × 90 steps",
    ),
    (
        "ppo.num-steps",
        "one episode (the 3 s reference at 30 Hz) per environment per rollout: 64 × 90 = 5,760 \
         steps a batch, near cleanrl's 2,048 × 1 scaled to 64 environments",
    ),
    (
        "ppo.num-minibatches",
        "16 minibatches of 360 (cleanrl's 32 of 180 made the PPO update half of a run): \
         consecutive `vgrasp bench train` calls gave 11.9k against 9.6k env steps/s; three \
         seeds each held 68/88/95% against 72/92/90% (validation hold over λ 0.5-1.0)",
    ),
    (
        "ppo.init-log-std",
        "std e^-1 = 0.37 of the action range, not 1: at 1 the exploration noise (4 rad/s) \
         swamps the residual mode's feedforward; set with the first bundled settings",
    ),
    (
        "ppo.torch-threads",
        "one libtorch thread: the 64×64 network gains nothing from a second, whose OpenMP \
         spin-waits took a third of the CPU from the environment threads (end to end \
         2.5-2.9k -> 3.2-3.7k env steps/s); it also makes runs bit-reproducible",
    ),
    (
        "ppo.update-threads",
        "the update differentiates the critic on a second thread while the first does the \
         actor: the same gradients to the bit, the update 1.5× faster, training 1.16-1.26× \
         (`vgrasp bench train`)",
    ),
    (
        "target.reference-sha256",
        "the thresholds are the paper's sphere row, for the bundled sphere grasp: a run on \
         another reference checks no target and says so",
    ),
];

impl Default for RunConfig {
    /// The bundled settings (`assets/config/default.toml` is generated from this, with each
    /// field's documentation; [`RUN_DEFAULTS`] says where and why they depart from the
    /// libraries' defaults).
    fn default() -> Self {
        RunConfig {
            seed: 1,
            agents: 64,
            threads: 0,
            hand: "normal".into(),
            env: EnvConfig {
                action_mode: vg_env::ActionMode::Residual,
                reward: vg_env::RewardConfig {
                    centroid_max: 0.03,
                    ..Default::default()
                },
                ..EnvConfig::default()
            },
            ppo: PpoConfig {
                total_timesteps: 1_036_800,
                num_steps: 90,
                num_minibatches: 16,
                init_log_std: -1.0,
                torch_threads: Some(1),
                update_threads: 2,
                ..PpoConfig::default()
            },
            target: TargetConfig {
                reference_sha256: Some(crate::util::sha256_hex(crate::bundled::REFERENCE_JSON)),
                ..TargetConfig::default()
            },
        }
    }
}

impl RunConfig {
    /// Parses run settings read from `path`: the keys a file gives replace the defaults', and
    /// every key it leaves out, in a section it gives too, keeps the run default (so a
    /// `[ppo]` with only `learning-rate` keeps 90 steps per rollout, not vg-ppo's 2,048). A
    /// syntax error, a wrong type or an unknown key names the file and the line.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        crate::util::parse_over(text, path, toml::Table::try_from(RunConfig::default())?)
    }

    /// Reads a run settings file (see [`RunConfig::from_toml`]).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        Self::from_toml(&text, path)
    }

    /// The settings as a TOML file whose every key carries its documentation (from the doc
    /// comments of the fields, through their JSON schema) and, where the run settings depart
    /// from a library's default, the reason ([`RUN_DEFAULTS`]). `header` opens the file, as
    /// comment lines.
    pub fn documented_toml(&self, header: &str) -> Result<String> {
        let schema = serde_json::to_value(schemars::schema_for!(RunConfig))?;
        let value = toml::Table::try_from(self)?;
        let mut out = String::new();
        if !header.is_empty() {
            out.push_str(&comment(&header.replace('\n', " ")));
            out.push('\n');
        }
        write_table(&mut out, &schema, &schema, &value, "")?;
        Ok(out)
    }
}

const WIDTH: usize = 96;

/// `text` as `# ` comment lines wrapped at [`WIDTH`].
fn comment(text: &str) -> String {
    let mut out = String::new();
    for para in text.split('\n') {
        let mut line = String::from("#");
        for word in para.split_whitespace() {
            if line.len() + 1 + word.len() > WIDTH && line.len() > 1 {
                out.push_str(&line);
                out.push('\n');
                line = String::from("#");
            }
            line.push(' ');
            line.push_str(word);
        }
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// A doc comment as plain text: intra-doc links lose their brackets, paragraphs their breaks.
fn plain(doc: &str) -> String {
    let mut s = doc
        .replace("\n\n", "\u{0}")
        .replace('\n', " ")
        .replace('\u{0}', "\n");
    // [`X`] and [`X`](path) -> `X`
    while let Some(a) = s.find("[`") {
        let Some(b) = s[a..].find("`]").map(|b| a + b) else {
            break;
        };
        let mut end = b + 2;
        if s[end..].starts_with('(')
            && let Some(c) = s[end..].find(')')
        {
            end += c + 1;
        }
        let inner = s[a + 1..b + 1].to_string();
        s.replace_range(a..end, &inner);
    }
    s
}

/// The schema object `s` refers to (following one `$ref` into `root`'s `$defs`).
fn resolve<'a>(root: &'a serde_json::Value, s: &'a serde_json::Value) -> &'a serde_json::Value {
    match s.get("$ref").and_then(|r| r.as_str()) {
        Some(r) => r
            .strip_prefix("#/$defs/")
            .and_then(|name| root["$defs"].get(name))
            .unwrap_or(s),
        None => s,
    }
}

/// The values an enum-typed property takes, from its `oneOf` of constants.
fn choices(root: &serde_json::Value, prop: &serde_json::Value) -> Option<Vec<String>> {
    let one_of = resolve(root, prop).get("oneOf")?.as_array()?;
    one_of
        .iter()
        .map(|v| v.get("const").and_then(|c| c.as_str()).map(str::to_owned))
        .collect()
}

fn write_table(
    out: &mut String,
    root: &serde_json::Value,
    schema: &serde_json::Value,
    value: &toml::Table,
    path: &str,
) -> Result<()> {
    let props = schema["properties"]
        .as_object()
        .with_context(|| format!("{path}: no properties in the schema"))?;
    let mut tables = Vec::new();
    for (key, prop) in props {
        let dotted = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        let mut doc = plain(
            prop.get("description")
                .and_then(|d| d.as_str())
                .unwrap_or(""),
        );
        if let Some(c) = choices(root, prop) {
            doc.push_str(&format!(" One of: {}.", c.join(", ")));
        }
        if let Some((_, why)) = RUN_DEFAULTS.iter().find(|(k, _)| *k == dotted) {
            doc.push_str(&format!("\nvgrasp's default: {why}."));
        }
        match value.get(key) {
            Some(toml::Value::Table(t)) => tables.push((key, prop, t, dotted, doc)),
            Some(v) => {
                out.push_str(&comment(&doc));
                out.push_str(&format!("{key} = {v}\n"));
            }
            None => {
                out.push_str(&comment(&doc));
                out.push_str(&format!("# {key}: unset\n"));
            }
        }
    }
    for (_, prop, t, dotted, doc) in tables {
        out.push('\n');
        out.push_str(&comment(&doc));
        out.push_str(&format!("[{dotted}]\n"));
        write_table(out, root, resolve(root, prop), t, &dotted)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bundled_settings_file_is_generated_from_the_code() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/config/default.toml"
        );
        let text = RunConfig::default()
            .documented_toml(crate::bundled::CONFIG_HEADER)
            .unwrap();
        if std::env::var_os("VGRASP_BLESS").is_some() {
            std::fs::write(path, &text).unwrap();
        }
        let file = std::fs::read_to_string(path).unwrap();
        assert!(
            file == text,
            "{path} is not what the code generates: VGRASP_BLESS=1 cargo test -p vg-train --lib the_bundled_settings_file rewrites it"
        );
        // and it reads back as the defaults
        let back = serde_json::to_value(RunConfig::from_toml(&file, Path::new(path)).unwrap());
        assert_eq!(
            back.unwrap(),
            serde_json::to_value(RunConfig::default()).unwrap()
        );
    }

    #[test]
    fn every_key_of_the_bundled_settings_is_documented() {
        let text = RunConfig::default().documented_toml("").unwrap();
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let above = lines[..i].last().copied().unwrap_or("");
            assert!(
                above.starts_with("# ") && above.len() > 4,
                "line {}: {l:?} has no comment above it",
                i + 1
            );
        }
        for (key, _) in RUN_DEFAULTS {
            assert!(
                crate::config::tests::has_key(&RunConfig::default(), key),
                "RUN_DEFAULTS names {key}, which the settings lack"
            );
        }
    }

    fn has_key(cfg: &RunConfig, key: &str) -> bool {
        let mut keys = Vec::new();
        crate::util::leaf_keys(&toml::Table::try_from(cfg).unwrap(), "", &mut keys);
        keys.iter().any(|k| k == key)
    }

    #[test]
    fn a_partial_section_keeps_the_run_defaults_for_what_it_leaves_out() {
        let p = Path::new("mine.toml");
        let cfg = RunConfig::from_toml("seed = 3\n[ppo]\nlearning-rate = 1e-4\n", p).unwrap();
        let d = RunConfig::default();
        assert_eq!(cfg.seed, 3);
        assert_eq!(cfg.ppo.learning_rate, 1e-4);
        assert_eq!(cfg.ppo.num_steps, d.ppo.num_steps, "not vg-ppo's 2048");
        assert_eq!(cfg.ppo.num_steps, 90);
        assert_eq!(cfg.env.action_mode, vg_env::ActionMode::Residual);
        let e = RunConfig::from_toml("[ppo]\nlerning-rate = 1e-4\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("mine.toml: line 2:") && e.contains("lerning-rate"),
            "{e}"
        );
        let e = RunConfig::from_toml("seed = \"x\"\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("mine.toml: line 1:"), "{e}");
    }
}
