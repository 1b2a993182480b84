//! The training library on small budgets: stopping, resuming, the target check and the
//! example.

use std::path::PathBuf;

use anyhow::Result;
use vg_ppo::Metrics;
use vg_train::eval::{VALIDATION_EPISODES, VALIDATION_JITTER, VALIDATION_LAMBDAS, VALIDATION_SEED};
use vg_train::{
    Driver, EvalCase, MetricsSink, Progress, Reference, RunConfig, StopToken, Trainer, bundled,
    evaluate, hand_spec,
};

/// The bundled settings on `agents` envs and `iterations` PPO iterations.
fn small(agents: usize, iterations: u64) -> RunConfig {
    let mut cfg = bundled::config().unwrap();
    cfg.agents = agents;
    cfg.threads = 1;
    cfg.ppo.total_timesteps = iterations * (agents * cfg.ppo.num_steps) as u64;
    cfg
}

/// [`small`] with a target check after every iteration whose noiseless Sim and η thresholds are
/// out of the way, for the validation thresholds a test sets.
fn validated(agents: usize, iterations: u64) -> RunConfig {
    let mut cfg = small(agents, iterations);
    cfg.target.every = 1;
    cfg.target.sim = 0.0;
    cfg.target.eta = 1e9;
    cfg
}

/// Stops its token after `after` iterations; keeps the steps it saw.
struct StopAfter {
    after: usize,
    token: StopToken,
    steps: Vec<u64>,
}

impl MetricsSink for StopAfter {
    fn record(&mut self, p: &Progress<'_>) -> Result<()> {
        self.steps.push(p.global_step);
        if self.steps.len() == self.after {
            assert!(!self.token.stop(), "asked to stop once");
        }
        Ok(())
    }
}

#[test]
fn a_stopped_run_resumes_from_its_checkpoint_and_spends_the_budget() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("checkpoint.json");
    let cfg = small(4, 3);
    let per_iteration = (4 * cfg.ppo.num_steps) as u64;
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = Trainer::new(cfg.clone(), &hand, Reference::bundled().unwrap()).unwrap();
    t.save_checkpoints_to(&ckpt);
    let token = StopToken::new();
    let mut sink = StopAfter {
        after: 1,
        token: token.clone(),
        steps: Vec::new(),
    };
    let r = t.run(&mut sink, &token).unwrap();
    assert!(r.stopped);
    assert_eq!(sink.steps, vec![per_iteration]);
    assert_eq!(
        (r.global_step, r.session_steps),
        (per_iteration, per_iteration)
    );
    assert!(ckpt.is_file(), "the checkpoint is saved before the stop");

    // another reference than the checkpoint's is refused
    let other = Reference::from_motion(
        &vg_filter::synth::keyframed(vg_filter::synth::GraspKind::Cylinder, 30.0, 3.0),
        "cylinder grasp",
        "keyframed",
    )
    .unwrap();
    let e = Trainer::resume(cfg.clone(), &hand, other, &ckpt)
        .err()
        .expect("another reference is refused")
        .to_string();
    assert!(e.contains("sha256"), "{e}");
    // other [ppo] settings than the checkpoint's are refused
    let mut changed = cfg.clone();
    changed.ppo.learning_rate *= 2.0;
    let e = Trainer::resume(changed, &hand, Reference::bundled().unwrap(), &ckpt)
        .err()
        .expect("other settings are refused")
        .to_string();
    assert!(e.contains("[ppo] settings differ"), "{e}");

    // its own reference and settings continue where it stopped
    let mut t = Trainer::resume(cfg, &hand, Reference::bundled().unwrap(), &ckpt).unwrap();
    assert_eq!(t.global_step(), per_iteration);
    let mut seen: Vec<Metrics> = Vec::new();
    let r = t.run(&mut seen, &StopToken::new()).unwrap();
    assert!(!r.stopped && t.is_finished());
    assert_eq!(seen.len(), 2);
    assert_eq!(
        (r.global_step, r.session_steps),
        (3 * per_iteration, 2 * per_iteration)
    );
}

#[test]
fn the_target_is_checked_when_due_and_only_for_its_reference() {
    let mut cfg = small(4, 2);
    cfg.target.every = 2;
    // Sim ≥ 0 and any η: met exactly when the five tips touched at once
    cfg.target.sim = 0.0;
    cfg.target.eta = 1e9;
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = Trainer::new(cfg.clone(), &hand, Reference::bundled().unwrap()).unwrap();
    assert!(t.checks_target() && t.no_target_reason().is_none());
    let mut seen: Vec<Metrics> = Vec::new();
    let r = t.run(&mut seen, &StopToken::new()).unwrap();
    assert!(seen[0].get("target/sim").unwrap().is_nan(), "not due at 1");
    let sim = seen[1].get("target/sim").unwrap();
    assert!((0.0..=1.0).contains(&sim), "due at 2: {sim}");
    let c = r.last_check.expect("checked");
    assert_eq!(c.sim, sim);
    assert_eq!(c.met, c.eta.is_some(), "never met without a grasp");
    assert_eq!(r.first_met.is_some(), c.met);
    // the same check again, from the library: deterministic
    assert_eq!(t.check_target().unwrap(), c);

    // thresholds set for another reference's digest check nothing
    cfg.target.reference_sha256 = Some("0".repeat(64));
    let mut t = Trainer::new(cfg, &hand, Reference::bundled().unwrap()).unwrap();
    assert!(!t.checks_target());
    let why = t.no_target_reason().expect("says why");
    assert!(why.contains("reference-sha256"), "{why}");
    let mut seen: Vec<Metrics> = Vec::new();
    let r = t.run(&mut seen, &StopToken::new()).unwrap();
    assert!(r.last_check.is_none());
    assert!(seen.iter().all(|m| m.get("target/met").unwrap().is_nan()));
}

/// The validation figures of `driver` on `cfg`'s environment `env`, pooled as the target check
/// pools them.
fn validation(t: &Trainer, env: &vg_env::EnvConfig, driver: &Driver<'_>) -> vg_train::Validation {
    validation_of(t, env, driver, t.config().target.object)
}

/// [`validation`] on the object `kind`.
fn validation_of(
    t: &Trainer,
    env: &vg_env::EnvConfig,
    driver: &Driver<'_>,
    kind: vg_env::ObjectKind,
) -> vg_train::Validation {
    let cfg = t.config();
    let (mut held, mut grasped, mut eta, mut n) = (0, 0, 0.0, 0);
    for lambda in VALIDATION_LAMBDAS {
        let case = EvalCase {
            env,
            hand: &cfg.hand,
            reference: &t.reference().motion,
            sizes: &t.reference().sizes,
            kind,
            lambda,
            jitter: VALIDATION_JITTER,
            episodes: VALIDATION_EPISODES,
            seed: VALIDATION_SEED,
        };
        for e in evaluate(&case, driver, "validation", false)
            .unwrap()
            .0
            .per_episode
        {
            n += 1;
            held += usize::from(e.hold_success);
            if let Some(v) = e.eta {
                grasped += 1;
                eta += v;
            }
        }
    }
    vg_train::Validation {
        hold: held as f64 / n as f64,
        eta: (grasped > 0).then(|| eta / grasped as f64),
        grasp_rate: grasped as f64 / n as f64,
    }
}

#[test]
fn a_hold_target_checks_the_validation_episodes() {
    let mut cfg = validated(4, 1);
    cfg.target.hold = Some(0.0);
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = Trainer::new(cfg, &hand, Reference::bundled().unwrap()).unwrap();
    let mut seen: Vec<Metrics> = Vec::new();
    let r = t.run(&mut seen, &StopToken::new()).unwrap();
    let c = r.last_check.expect("checked");
    let hold = c.hold.expect("a hold was asked for");
    assert_eq!(seen[0].get("target/hold").unwrap(), hold);
    assert_eq!(c.met, c.eta.is_some(), "a hold of 0 is always reached");
    // the figure scripts/select_policy.sh ranks by: the validation episodes, played directly
    let cfg = t.config();
    let driver = Driver::Policy { policy: t.policy() };
    assert_eq!(hold, validation(&t, &cfg.env, &driver).hold);
    // a hold above the one reached is not met; none asked for always is; none measured never
    let mut target = cfg.target.clone();
    target.hold = Some(hold + 0.01);
    assert!(!target.hold_met(Some(hold)) && target.hold_met(Some(hold + 0.01)));
    assert!(!target.hold_met(None));
    target.hold = None;
    assert!(target.hold_met(None));
    assert!(target.describe().contains("validation") == target.hold.is_some());
    target.hold = Some(1.5);
    let e = target.validate().unwrap_err().to_string();
    assert!(e.contains("target.hold"), "{e}");
}

#[test]
fn an_eta_target_is_judged_against_the_baseline_on_the_validation_episodes() {
    let mut cfg = validated(4, 1);
    cfg.target.eta_vs_baseline = Some(0.5);
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = Trainer::new(cfg, &hand, Reference::bundled().unwrap()).unwrap();
    let mut seen: Vec<Metrics> = Vec::new();
    let r = t.run(&mut seen, &StopToken::new()).unwrap();
    let c = r.last_check.expect("checked");
    let cfg = t.config().clone();
    let ours = validation(&t, &cfg.env, &Driver::Policy { policy: t.policy() });
    let base = validation(&t, &vg_train::baseline_env(&cfg.env), &Driver::Zero);
    assert_eq!(
        t.baseline_validation(),
        Some(&[base][..]),
        "played once, the same episodes"
    );
    assert!(c.hold.is_none(), "no hold was asked for");
    let ratio = match (ours.eta, base.eta) {
        (Some(e), Some(b)) => Some(e / b),
        _ => None,
    };
    assert_eq!(c.eta_vs_baseline, ratio);
    let m = seen[0].get("target/eta_vs_baseline").unwrap();
    assert!(
        ratio.map_or(m.is_nan(), |r| r == m),
        "{m} against {ratio:?}"
    );
    let want =
        c.eta.is_some() && ratio.is_some_and(|r| r <= 0.5) && ours.grasp_rate >= base.grasp_rate;
    assert_eq!(c.met, want);
    // the rule itself: η at most the share, the grasp rate at least the baseline's
    let v = |eta, grasp_rate| vg_train::Validation {
        hold: 0.0,
        eta,
        grasp_rate,
    };
    let tc = &cfg.target;
    assert!(tc.eta_met(Some(&v(Some(0.02), 0.5)), Some(&v(Some(0.04), 0.5))));
    assert!(!tc.eta_met(Some(&v(Some(0.021), 0.5)), Some(&v(Some(0.04), 0.5))));
    assert!(
        !tc.eta_met(Some(&v(Some(0.01), 0.4)), Some(&v(Some(0.04), 0.5))),
        "fewer grasps"
    );
    assert!(
        !tc.eta_met(Some(&v(None, 0.0)), Some(&v(None, 0.0))),
        "no grasp, no η"
    );
    assert!(tc.eta_met(Some(&v(Some(0.3), 0.1)), Some(&v(None, 0.0))));
    assert!(tc.describe().contains("baseline"));
    let mut bad = tc.clone();
    bad.eta_vs_baseline = Some(0.0);
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("target.eta-vs-baseline")
    );
}

/// `[target] validate-on` plays the validation episodes of each object and judges the worst:
/// the lowest hold, the highest η against each object's own baseline; objects the run does not
/// train on, or a list without a validation target, are refused.
#[test]
fn validating_on_several_objects_judges_the_worst_of_them() {
    use vg_env::ObjectKind::{Cube, Cylinder, Sphere};
    let mut cfg = validated(4, 1);
    cfg.env.object.kinds = vec![Sphere, Cube];
    cfg.target.hold = Some(0.0);
    cfg.target.eta_vs_baseline = Some(0.5);
    cfg.target.validate_on = vec![Sphere, Cube];
    assert!(cfg.target.describe().contains("the worst of sphere, cube"));
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = Trainer::new(cfg.clone(), &hand, Reference::bundled().unwrap()).unwrap();
    let r = t.run(&mut (), &StopToken::new()).unwrap();
    let c = r.last_check.expect("checked");
    let env = t.config().env.clone();
    let driver = Driver::Policy { policy: t.policy() };
    let ours = [Sphere, Cube].map(|k| validation_of(&t, &env, &driver, k));
    let base_env = vg_train::baseline_env(&env);
    let base = [Sphere, Cube].map(|k| validation_of(&t, &base_env, &Driver::Zero, k));
    assert_eq!(t.baseline_validation(), Some(&base[..]), "one per object");
    assert_eq!(c.hold, Some(ours[0].hold.min(ours[1].hold)));
    let ratio = |o: &vg_train::Validation, b: &vg_train::Validation| match (o.eta, b.eta) {
        (Some(e), Some(b)) => Some(e / b),
        _ => None,
    };
    let worst = match (ratio(&ours[0], &base[0]), ratio(&ours[1], &base[1])) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    };
    assert_eq!(c.eta_vs_baseline, worst);
    let each = (0..2).all(|i| cfg.target.eta_met(Some(&ours[i]), Some(&base[i])));
    assert_eq!(c.met, c.eta.is_some() && each);

    let mut bad = cfg.clone();
    bad.target.validate_on = vec![Sphere, Cylinder];
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("target.validate-on") && e.contains("cylinder"),
        "{e}"
    );
    bad.target.validate_on = vec![Cube, Cube];
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("named twice"), "{e}");
    bad.target.validate_on = vec![Cube];
    (bad.target.hold, bad.target.eta_vs_baseline) = (None, None);
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("target.validate-on"), "{e}");
}

#[test]
fn the_example_trains_and_evaluates_from_library_code() {
    // cargo builds the examples beside the test binaries: target/<profile>/examples/
    let exe = std::env::current_exe().unwrap();
    let dir: PathBuf = exe.parent().unwrap().parent().unwrap().join("examples");
    let example = dir.join(format!("train_and_eval{}", std::env::consts::EXE_SUFFIX));
    assert!(example.is_file(), "{} is not built", example.display());
    let out = std::process::Command::new(&example)
        .arg("2")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let steps = 2 * 8 * bundled::config().unwrap().ppo.num_steps;
    assert!(
        text.contains(&format!("trained {steps} env steps")),
        "{text}"
    );
    assert!(text.contains(vg_train::BASELINE_LABEL), "{text}");
    let last = text.lines().last().unwrap();
    let diff: serde_json::Value = serde_json::from_str(last).unwrap();
    assert!(diff["sim"].is_f64(), "{last}");
}

/// With `[target] keep-best`, a run folder's policy.json is the policy of the best check by
/// [`vg_train::TargetCheck::better_than`] (policy-best.json as it trains), and policy-last.json
/// the last iteration's; the rule ranks a met target first, then the validation hold, then
/// the lower η against the baseline's; and keep-best without a validation target is refused.
#[test]
fn keep_best_keeps_the_policy_of_the_best_check() {
    let mut cfg = validated(4, 3);
    cfg.target.hold = Some(0.9);
    cfg.target.eta_vs_baseline = Some(0.5);
    cfg.target.keep_best = true;
    let dir = tempfile::tempdir().unwrap();
    let folder = vg_train::runs::RunFolder::new(dir.path());
    let hand = hand_spec(&cfg.hand).unwrap();
    let mut t = folder
        .start(cfg.clone(), &hand, Reference::bundled().unwrap())
        .unwrap();
    let mut seen: Vec<Metrics> = Vec::new();
    let r = folder.train(&mut t, &mut seen, &StopToken::new()).unwrap();
    assert_eq!(seen.len(), 3);
    // the checks, as the metrics recorded them
    let checks: Vec<vg_train::TargetCheck> = seen
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let f = |k: &str| m.get(k).unwrap();
            let ratio = f("target/eta_vs_baseline");
            vg_train::TargetCheck {
                step: (i as u64 + 1) * (4 * cfg.ppo.num_steps) as u64,
                sim: f("target/sim"),
                eta: None,
                hold: Some(f("target/hold")),
                eta_vs_baseline: (!ratio.is_nan()).then_some(ratio),
                met: f("target/met") == 1.0,
            }
        })
        .collect();
    let mut best = checks[0];
    for c in &checks[1..] {
        if c.better_than(&best) {
            best = *c;
        }
    }
    let b = r.best_check.expect("a best check");
    assert_eq!(b.step, best.step, "{checks:?}");
    let read = |name: &str| std::fs::read(dir.path().join(name)).unwrap();
    assert_eq!(read("policy.json"), read("policy-best.json"));
    let last = read("policy-last.json");
    if b.step == r.global_step {
        assert_eq!(last, read("policy.json"), "the best check is the last one");
    }
    // the ranking
    let c = |met, hold, ratio| vg_train::TargetCheck {
        step: 0,
        sim: 1.0,
        eta: None,
        hold: Some(hold),
        eta_vs_baseline: ratio,
        met,
    };
    assert!(c(true, 0.5, Some(0.9)).better_than(&c(false, 1.0, Some(0.1))));
    assert!(c(false, 0.8, None).better_than(&c(false, 0.7, Some(0.1))));
    assert!(c(false, 0.8, Some(0.4)).better_than(&c(false, 0.8, Some(0.5))));
    assert!(c(false, 0.8, Some(0.5)).better_than(&c(false, 0.8, None)));
    assert!(!c(false, 0.8, Some(0.5)).better_than(&c(false, 0.8, Some(0.5))));
    let mut bad = cfg.target.clone();
    bad.hold = None;
    bad.eta_vs_baseline = None;
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("target.keep-best")
    );
}
