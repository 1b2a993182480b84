//! Trains and evaluates a grasp controller from library code alone: a reference grasp made in
//! code, a few PPO updates, then the policy against the no-learning baseline on the same
//! episodes.
//!
//! ```text
//! cargo run --release -p vg-train --example train_and_eval [UPDATES]
//! ```
#![allow(clippy::print_stdout)]

use anyhow::Result;
use vg_env::ObjectKind;
use vg_filter::synth::GraspKind;
use vg_filter::{Motion, NUM_JOINTS};
use vg_train::{
    BASELINE_LABEL, Driver, EvalCase, Reference, StopToken, Trainer, baseline_env, bundled,
    evaluate, hand_spec,
};

fn main() -> Result<()> {
    let updates: u64 = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => 3,
    };

    // A grasp made in code: open for 1 s, closing over 1.5 s to the sphere grasp's pose, held
    // for 1 s (30 frames per second, degrees).
    let closed = GraspKind::Sphere.closed_pose();
    let frames: Vec<[f64; NUM_JOINTS]> = (0..105)
        .map(|t| {
            let s = ((f64::from(t) - 30.0) / 45.0).clamp(0.0, 1.0);
            let s = s * s * (3.0 - 2.0 * s);
            std::array::from_fn(|j| s * closed[j])
        })
        .collect();
    let reference = Reference::from_motion(&Motion::new(30.0, frames)?, "in-code grasp", "code")?;

    // The bundled settings, on a small budget.
    let mut cfg = bundled::config()?;
    cfg.agents = 8;
    cfg.ppo.total_timesteps = updates * 8 * cfg.ppo.num_steps as u64;
    cfg.target.every = 0;
    let hand = hand_spec(&cfg.hand)?;
    let mut trainer = Trainer::new(cfg, &hand, reference)?;
    let mut history = Vec::new();
    let report = trainer.run(&mut history, &StopToken::new())?;
    println!(
        "trained {} env steps in {:.1} s over {} updates",
        report.global_step,
        report.seconds,
        history.len()
    );

    // The policy and the baseline (the reference's feedforward alone) on the same 5 episodes.
    let cfg = trainer.config();
    let base_env = baseline_env(&cfg.env);
    let case = |env| EvalCase {
        env,
        hand: &cfg.hand,
        reference: &trainer.reference().motion,
        sizes: &trainer.reference().sizes,
        kind: ObjectKind::Sphere,
        lambda: 0.75,
        jitter: 0.005,
        episodes: 5,
        seed: 1000,
    };
    let policy = Driver::Policy {
        policy: trainer.policy(),
    };
    let (ours, _) = evaluate(&case(&cfg.env), &policy, "ours", false)?;
    let (base, _) = evaluate(&case(&base_env), &Driver::Zero, BASELINE_LABEL, false)?;
    let summary = ours.with_baseline(base);
    for s in [&summary, summary.baseline.as_deref().expect("attached")] {
        println!(
            "{:<34} Sim {:5.1}%  eta {:>16}  grasp rate {:3.0}%  hold {:3.0}%",
            s.policy,
            100.0 * s.sim,
            s.eta_pm("%", "– (no grasp)"),
            100.0 * s.grasp_rate,
            100.0 * s.hold_success
        );
    }
    println!("{}", serde_json::to_string(&summary.vs_baseline)?);
    Ok(())
}
