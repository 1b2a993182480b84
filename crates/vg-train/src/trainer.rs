//! The training loop as a value: PPO iterations over the env pool, the episodes' metrics, the
//! periodic target check, checkpoints and resume, stopped by a [`StopToken`] and reported to a
//! [`MetricsSink`] (the `vgrasp` binary's are `metrics.csv` and a progress bar).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};
use vg_env::EnvPool;
use vg_hand::HandSpec;
use vg_ppo::{EnvDims, Metrics, Policy, Ppo};

use crate::adapter::PoolEnv;
use crate::config::{RunConfig, TargetConfig, Validation};
use crate::episode::Driver;
use crate::eval::{EvalCase, evaluate};
use crate::reference::{PolicyMeta, Reference, short};

/// Asks a [`Trainer::run`] to stop after the iteration under way (it has saved its checkpoint
/// by then). Clones share one flag, so a signal handler or another thread can hold one.
#[derive(Debug, Clone, Default)]
pub struct StopToken(Arc<AtomicBool>);

impl StopToken {
    /// A token not yet stopped.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop; returns whether it had been asked already.
    pub fn stop(&self) -> bool {
        self.0.swap(true, Ordering::SeqCst)
    }

    /// Whether the run was asked to stop.
    pub fn is_stopped(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// One target check: the deterministic policy on the target case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetCheck {
    /// Env steps when it was made.
    pub step: u64,
    /// Sim, a fraction.
    pub sim: f64,
    /// η, a fraction; `None` when the five tips were never all in contact.
    pub eta: Option<f64>,
    /// The validation hold, a fraction, when the target asks for one ([`TargetConfig::hold`]).
    pub hold: Option<f64>,
    /// The validation η over the no-learning baseline's on the same episodes, when the target
    /// asks for it ([`TargetConfig::eta_vs_baseline`]); `None` as well when either never
    /// grasped.
    pub eta_vs_baseline: Option<f64>,
    /// Every threshold held.
    pub met: bool,
}

impl TargetCheck {
    /// Whether this check is better than `other` for [`TargetConfig::keep_best`]: it met the
    /// target where `other` did not; or both or neither did and its validation hold is higher;
    /// or the holds are equal and its η against the baseline's is lower (no η counts as the
    /// worst).
    pub fn better_than(&self, other: &TargetCheck) -> bool {
        let ratio = |c: &TargetCheck| c.eta_vs_baseline.unwrap_or(f64::INFINITY);
        let hold = |c: &TargetCheck| c.hold.unwrap_or(0.0);
        match (self.met, other.met) {
            (true, false) => true,
            (false, true) => false,
            _ => match hold(self).total_cmp(&hold(other)) {
                std::cmp::Ordering::Greater => true,
                std::cmp::Ordering::Less => false,
                std::cmp::Ordering::Equal => ratio(self) < ratio(other),
            },
        }
    }
}

/// What a [`MetricsSink`] hears after each iteration.
pub struct Progress<'a> {
    /// Env steps so far (over every session of the run).
    pub global_step: u64,
    /// The run's budget, env steps.
    pub total_timesteps: u64,
    /// PPO iterations so far.
    pub iteration: u64,
    /// This iteration's metrics, by cleanrl's names, with `eval/*` (the episodes that ended in
    /// it), `charts/blowups` and `target/*` (NaN between checks).
    pub metrics: &'a Metrics,
    /// The latest target check.
    pub last_check: Option<TargetCheck>,
    /// The first check that met the target: env steps and seconds into this session.
    pub first_met: Option<(u64, f64)>,
}

/// Where the metrics of each iteration go.
pub trait MetricsSink {
    /// Called after each iteration, once its checkpoint is saved.
    fn record(&mut self, progress: &Progress<'_>) -> Result<()>;
}

/// No sink: the metrics are dropped.
impl MetricsSink for () {
    fn record(&mut self, _: &Progress<'_>) -> Result<()> {
        Ok(())
    }
}

/// Every iteration's metrics, kept in memory.
impl MetricsSink for Vec<Metrics> {
    fn record(&mut self, progress: &Progress<'_>) -> Result<()> {
        self.push(progress.metrics.clone());
        Ok(())
    }
}

/// How a [`Trainer::run`] ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// It was stopped by its [`StopToken`] before the budget was spent.
    pub stopped: bool,
    /// Env steps so far (every session).
    pub global_step: u64,
    /// Env steps this session.
    pub session_steps: u64,
    /// Seconds this session trained.
    pub seconds: f64,
    /// The first check that met the target: env steps and seconds into this session.
    pub first_met: Option<(u64, f64)>,
    /// The latest target check.
    pub last_check: Option<TargetCheck>,
    /// The best check this session, whose policy was kept ([`TargetConfig::keep_best`]).
    pub best_check: Option<TargetCheck>,
}

/// A training run: the settings, the env pool and the learner.
pub struct Trainer {
    cfg: RunConfig,
    reference: Reference,
    env: PoolEnv,
    ppo: Ppo,
    target_on: bool,
    checkpoint: Option<PathBuf>,
    /// Where [`Trainer::save_best_to`] keeps the best check's policy, and that check.
    best: Option<(PathBuf, Option<TargetCheck>)>,
    last_check: Option<TargetCheck>,
    first_met: Option<(u64, f64)>,
    /// The no-learning baseline's validation figures, one per validation object
    /// ([`TargetConfig::validation_objects`]), played at the first check that needs them.
    baseline_validation: std::sync::OnceLock<Vec<Validation>>,
}

impl Trainer {
    /// A new run of `cfg` with `hand` on `reference`, from a freshly initialised policy.
    pub fn new(cfg: RunConfig, hand: &HandSpec, reference: Reference) -> Result<Self> {
        cfg.validate()?;
        let env = Self::pool(&cfg, hand, &reference)?;
        let ppo = Ppo::new(cfg.ppo.clone(), EnvDims::of(&env), cfg.seed)?;
        Ok(Self::with(cfg, reference, env, ppo))
    }

    /// Continues the run saved at `checkpoint` ([`Trainer::save_checkpoints_to`]) with its own
    /// settings `cfg` (the budget, `ppo.total-timesteps`, may differ) and its own reference:
    /// one the checkpoint records another digest for is refused.
    pub fn resume(
        cfg: RunConfig,
        hand: &HandSpec,
        reference: Reference,
        checkpoint: &Path,
    ) -> Result<Self> {
        cfg.validate()?;
        if !checkpoint.is_file() {
            bail!("{}: no checkpoint to resume from", checkpoint.display());
        }
        let env = Self::pool(&cfg, hand, &reference)?;
        let ppo = Ppo::load_with_config(checkpoint, EnvDims::of(&env), cfg.seed, cfg.ppo.clone())
            .map_err(|e| match e {
            vg_ppo::PpoError::Config {
                field: "config", ..
            } => anyhow::anyhow!(
                "{}: its [ppo] settings differ from the run's settings",
                checkpoint.display()
            ),
            e => anyhow::anyhow!("{}: {e}", checkpoint.display()),
        })?;
        match PolicyMeta::of(ppo.policy(), checkpoint)? {
            Some(m) if m.reference_sha256 != reference.sha256 => bail!(
                "{}: trained on the reference with sha256 {}, not {} (sha256 {}): a resumed run continues on its own",
                checkpoint.display(),
                short(&m.reference_sha256),
                reference.path.display(),
                short(&reference.sha256)
            ),
            Some(_) => {}
            None => log::warn!(
                "{}: records no reference (written before checkpoints did); continuing on {}",
                checkpoint.display(),
                reference.path.display()
            ),
        }
        Ok(Self::with(cfg, reference, env, ppo))
    }

    fn pool(cfg: &RunConfig, hand: &HandSpec, reference: &Reference) -> Result<PoolEnv> {
        let pool = EnvPool::with_size_variants(
            cfg.agents,
            cfg.threads,
            &cfg.env,
            hand,
            &reference.motion,
            &reference.sizes,
        )?;
        Ok(PoolEnv::new(pool, &cfg.env))
    }

    fn with(cfg: RunConfig, reference: Reference, env: PoolEnv, mut ppo: Ppo) -> Self {
        let meta = PolicyMeta {
            reference_sha256: reference.sha256.clone(),
            reference_source: crate::util::relative_to_cwd(&reference.path),
            hand: cfg.hand.clone(),
            env: cfg.env.clone(),
        };
        ppo.set_metadata(Some(
            serde_json::to_value(&meta).expect("the settings serialise"),
        ));
        let target_on = cfg.target.every > 0
            && cfg.target.applies_to(&reference.sha256)
            && cfg.env.object.kinds.contains(&cfg.target.object);
        Trainer {
            cfg,
            reference,
            env,
            ppo,
            target_on,
            checkpoint: None,
            best: None,
            last_check: None,
            first_met: None,
            baseline_validation: std::sync::OnceLock::new(),
        }
    }

    /// Saves a checkpoint to `path` after every iteration (atomically), for
    /// [`Trainer::resume`].
    pub fn save_checkpoints_to(&mut self, path: impl Into<PathBuf>) {
        self.checkpoint = Some(path.into());
    }

    /// With [`TargetConfig::keep_best`], saves the policy of each check better than the ones
    /// before it to `path` (atomically, as [`Trainer::save_policy`] does).
    pub fn save_best_to(&mut self, path: impl Into<PathBuf>) {
        self.best = Some((path.into(), None));
    }

    /// The best check so far whose policy [`Trainer::save_best_to`] kept.
    pub fn best_check(&self) -> Option<TargetCheck> {
        self.best.as_ref().and_then(|(_, c)| *c)
    }

    /// The run's settings.
    pub fn config(&self) -> &RunConfig {
        &self.cfg
    }

    /// The reference it trains on.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    /// The policy as it stands.
    pub fn policy(&self) -> &Policy {
        self.ppo.policy()
    }

    /// The learner.
    pub fn ppo(&self) -> &Ppo {
        &self.ppo
    }

    /// Env steps so far.
    pub fn global_step(&self) -> u64 {
        self.ppo.global_step()
    }

    /// The budget is spent.
    pub fn is_finished(&self) -> bool {
        self.ppo.is_finished()
    }

    /// Whether the target is checked: `[target] every > 0`, its thresholds are set for this
    /// reference ([`TargetConfig::applies_to`]), and its object is one the run trains on.
    pub fn checks_target(&self) -> bool {
        self.target_on
    }

    /// Why no target is checked although `[target] every > 0`: the thresholds are another
    /// reference's or another object's. `None` when the target is checked or turned off.
    pub fn no_target_reason(&self) -> Option<String> {
        let t = &self.cfg.target;
        let o = &self.cfg.env.object;
        if !self.target_on && t.every > 0 && !o.kinds.contains(&t.object) {
            let trained: Vec<String> = o.kinds.iter().map(|&k| o.label(k)).collect();
            return Some(format!(
                "no target is set for the objects this run trains on ({}): the settings' [target] is for the {}; set [target] object and its thresholds to check one",
                trained.join(", "),
                t.object.name()
            ));
        }
        (!self.target_on && t.every > 0).then(|| {
            format!(
                "no target is set for this reference ({}, sha256 {}): the settings' [target] is for the reference with sha256 {}; add reference-sha256 = \"{}\" and its thresholds under [target] to check one",
                self.reference.path.display(),
                short(&self.reference.sha256),
                short(t.reference_sha256.as_deref().unwrap_or("")),
                self.reference.sha256
            )
        })
    }

    /// The target case: the deterministic policy on one episode of `[target]`'s object and
    /// size, no placement noise.
    pub fn check_target(&self) -> Result<TargetCheck> {
        let t: &TargetConfig = &self.cfg.target;
        let case = EvalCase {
            env: &self.cfg.env,
            hand: &self.cfg.hand,
            reference: &self.reference.motion,
            sizes: &self.reference.sizes,
            kind: t.object,
            lambda: t.lambda,
            jitter: 0.0,
            episodes: 1,
            seed: self.cfg.seed,
        };
        let driver = Driver::Policy {
            policy: self.ppo.policy(),
        };
        let (s, _) = evaluate(&case, &driver, "target", false)?;
        let wanted = t.hold.is_some() || t.eta_vs_baseline.is_some();
        let objects = t.validation_objects();
        // the validation episodes of every validation object, on `env` driven by `driver`
        let per_object = |env: &vg_env::EnvConfig, driver: &Driver<'_>| {
            objects
                .iter()
                .map(|&kind| validate(&EvalCase { env, kind, ..case }, driver))
                .collect::<Result<Vec<Validation>>>()
        };
        let ours = if wanted {
            Some(per_object(case.env, &driver)?)
        } else {
            None
        };
        let base = match t.eta_vs_baseline {
            None => None,
            Some(_) => Some(match self.baseline_validation.get() {
                Some(v) => v.clone(),
                None => {
                    let v = per_object(&crate::baseline_env(case.env), &Driver::Zero)?;
                    self.baseline_validation.get_or_init(|| v).clone()
                }
            }),
        };
        // the worst validation object decides: the lowest hold, the highest η ratio (none when
        // any object's is none), every object's η and grasp rate against its own baseline
        let hold = t.hold.and(
            ours.as_ref()
                .map(|v| v.iter().map(|v| v.hold).fold(f64::INFINITY, f64::min)),
        );
        let eta_vs_baseline = ours.as_ref().and_then(|ours| {
            let base = base.as_ref()?;
            ours.iter()
                .zip(base)
                .try_fold(0.0_f64, |worst, (o, b)| match (o.eta, b.eta) {
                    (Some(e), Some(b)) if b > 0.0 => Some(worst.max(e / b)),
                    _ => None,
                })
        });
        let eta_ok = (0..objects.len())
            .all(|i| t.eta_met(ours.as_ref().map(|v| &v[i]), base.as_ref().map(|v| &v[i])));
        Ok(TargetCheck {
            step: self.ppo.global_step(),
            sim: s.sim,
            eta: s.eta,
            hold,
            eta_vs_baseline,
            met: t.met(s.sim, s.eta) && t.hold_met(hold) && eta_ok,
        })
    }

    /// The no-learning baseline's validation figures, one per validation object
    /// ([`TargetConfig::validation_objects`]), once a target check has played them.
    pub fn baseline_validation(&self) -> Option<&[Validation]> {
        self.baseline_validation.get().map(Vec::as_slice)
    }

    /// One PPO iteration (collect, update), the metrics of the episodes that ended in it, the
    /// target check when one is due, and the checkpoint. `session_start` times the first check
    /// that meets the target.
    pub fn iterate(&mut self, session_start: Instant) -> Result<Metrics> {
        let mut m = self.ppo.iterate(&mut self.env)?;
        let eps = std::mem::take(&mut self.env.finished);
        m.push("eval/sim", mean(eps.iter().map(|e| e.sim)));
        // η over the episodes that grasped (all five tips in contact at once); NaN when none did
        m.push(
            "eval/eta",
            mean(eps.iter().filter_map(|e| e.eta.map(|e| e.value))),
        );
        m.push(
            "eval/grasp_rate",
            mean(eps.iter().map(|e| f64::from(u8::from(e.eta.is_some())))),
        );
        m.push(
            "charts/blowups",
            eps.iter().filter(|e| e.blew_up).count() as f64,
        );
        let every = self.cfg.target.every;
        let due = self.target_on
            && (self.ppo.iteration().is_multiple_of(every) || self.ppo.is_finished());
        let (sim, eta, hold, eta_ratio, met) = if due {
            let c = self.check_target()?;
            self.last_check = Some(c);
            if self.cfg.target.keep_best
                && let Some((path, best)) = &mut self.best
                && best.is_none_or(|b| c.better_than(&b))
            {
                self.ppo.save(&*path)?;
                *best = Some(c);
            }
            if c.met && self.first_met.is_none() {
                self.first_met = Some((c.step, session_start.elapsed().as_secs_f64()));
            }
            (
                c.sim,
                c.eta.unwrap_or(f64::NAN),
                c.hold.unwrap_or(f64::NAN),
                c.eta_vs_baseline.unwrap_or(f64::NAN),
                f64::from(u8::from(c.met)),
            )
        } else {
            (f64::NAN, f64::NAN, f64::NAN, f64::NAN, f64::NAN)
        };
        m.push("target/sim", sim);
        m.push("target/eta", eta);
        if self.cfg.target.hold.is_some() {
            m.push("target/hold", hold);
        }
        if self.cfg.target.eta_vs_baseline.is_some() {
            m.push("target/eta_vs_baseline", eta_ratio);
        }
        m.push("target/met", met);
        if let Some(p) = &self.checkpoint {
            self.ppo.save(p)?;
        }
        Ok(m)
    }

    /// Iterates until the budget is spent or `stop` is asked, giving each iteration's metrics to
    /// `sink`.
    pub fn run(&mut self, sink: &mut dyn MetricsSink, stop: &StopToken) -> Result<TrainReport> {
        let start = Instant::now();
        let first_step = self.ppo.global_step();
        let mut stopped = false;
        while !self.ppo.is_finished() {
            let m = self.iterate(start)?;
            sink.record(&Progress {
                global_step: self.ppo.global_step(),
                total_timesteps: self.cfg.ppo.total_timesteps,
                iteration: self.ppo.iteration(),
                metrics: &m,
                last_check: self.last_check,
                first_met: self.first_met,
            })?;
            if stop.is_stopped() {
                stopped = true;
                break;
            }
        }
        Ok(TrainReport {
            stopped: stopped && !self.ppo.is_finished(),
            global_step: self.ppo.global_step(),
            session_steps: self.ppo.global_step() - first_step,
            seconds: start.elapsed().as_secs_f64(),
            first_met: self.first_met,
            last_check: self.last_check,
            best_check: self.best_check(),
        })
    }

    /// Writes the policy (a checkpoint with its training's metadata) to `path`.
    pub fn save_policy(&self, path: impl AsRef<Path>) -> Result<()> {
        Ok(self.ppo.save(path)?)
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// The validation episodes of `case`'s object ([`crate::eval::VALIDATION_LAMBDAS`], 5 mm
/// placement noise, seeds 2000-2009) driven by `driver`, pooled over the sizes.
fn validate(case: &EvalCase<'_>, driver: &Driver<'_>) -> Result<Validation> {
    let (mut held, mut grasped, mut eta_sum, mut n) = (0usize, 0usize, 0.0, 0usize);
    for lambda in crate::eval::VALIDATION_LAMBDAS {
        let case = EvalCase {
            lambda,
            jitter: crate::eval::VALIDATION_JITTER,
            episodes: crate::eval::VALIDATION_EPISODES,
            seed: crate::eval::VALIDATION_SEED,
            ..*case
        };
        for e in evaluate(&case, driver, "validation", false)?.0.per_episode {
            n += 1;
            held += usize::from(e.hold_success);
            if let Some(v) = e.eta {
                grasped += 1;
                eta_sum += v;
            }
        }
    }
    let n = n.max(1) as f64;
    Ok(Validation {
        hold: held as f64 / n,
        eta: (grasped > 0).then(|| eta_sum / grasped as f64),
        grasp_rate: grasped as f64 / n,
    })
}
