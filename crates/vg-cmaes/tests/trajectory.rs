//! The sliding-window Eq. 3 optimisation on synthetic motions.

use vg_cmaes::trajectory::{Picked, ProblemReport, problem_ranges};
use vg_cmaes::{CmaesError, StepSize, TrajectoryConfig, WindowSpec, energy, optimize};

/// `n` frames of `d` joints: a smooth curve plus deterministic pseudo-random noise, degrees.
fn noisy_motion(n: usize, d: usize, noise: f64) -> Vec<f64> {
    let mut state = 0x2545_F491_4F6C_DD1D_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..n * d)
        .map(|k| {
            let (t, j) = ((k / d) as f64, (k % d) as f64);
            20.0 * (0.05 * t + j).sin() + noise * next()
        })
        .collect()
}

fn small_cfg() -> TrajectoryConfig {
    TrajectoryConfig {
        windows: WindowSpec::Frames(5),
        max_evals_per_problem: 1500,
        seed: 3,
        ..TrajectoryConfig::default()
    }
}

#[test]
fn energy_decreases_on_a_noisy_signal() {
    let (n, d) = (60, 4);
    let frames = noisy_motion(n, d, 4.0);
    let mut reports = Vec::new();
    let result = optimize(&frames, d, &small_cfg(), |p| reports.push(p.clone())).unwrap();
    assert_eq!(result.offsets.len(), n * d);
    assert!(
        result.energy.total < 0.9 * result.energy_zero.total,
        "{:?} vs zero offsets {:?}",
        result.energy,
        result.energy_zero
    );
    assert_eq!(
        result.energy,
        energy(&frames, &result.offsets, d, 1.0).unwrap()
    );
    assert_eq!(
        result.energy_zero,
        energy(&frames, &vec![0.0; n * d], d, 1.0).unwrap()
    );
    // Every problem ends no worse than it started, and the progress callback saw them all.
    assert_eq!(reports, result.problems);
    for p in &result.problems {
        assert!(p.e_final <= p.e_init, "{p:?}");
    }
    let y = result.apply(&frames);
    assert_eq!(y[7], frames[7] + result.offsets[7]);
}

#[test]
fn offsets_stay_within_chi() {
    let (n, d) = (40, 3);
    let frames = noisy_motion(n, d, 10.0);
    for step_size in [StepSize::Csa, StepSize::Tpa] {
        let cfg = TrajectoryConfig {
            chi: 0.5,
            sigma: 0.4,
            step_size,
            ..small_cfg()
        };
        let result = optimize(&frames, d, &cfg, |_| {}).unwrap();
        let max = result.offsets.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(max <= 0.5, "{max}");
        // With strong noise and a small chi, many offsets sit on the bound.
        assert!(max > 0.45, "{max}");
    }
}

#[test]
fn problems_follow_the_window_scheme() {
    let (n, d) = (103, 2);
    let frames = noisy_motion(n, d, 1.0);
    for windows in [
        WindowSpec::Count(7),
        WindowSpec::Frames(10),
        WindowSpec::Count(1),
        WindowSpec::Frames(500),
    ] {
        let cfg = TrajectoryConfig {
            windows,
            max_evals_per_problem: 50,
            ..small_cfg()
        };
        let result = optimize(&frames, d, &cfg, |_| {}).unwrap();
        let expected = problem_ranges(n, &windows).unwrap();
        assert_eq!(result.problems.len(), expected.len());
        let split = windows.split(n).unwrap();
        assert_eq!(result.problems.len(), split.len().saturating_sub(1).max(1));
        let mut covered = 0;
        for (k, (p, e)) in result.problems.iter().zip(&expected).enumerate() {
            assert_eq!((p.index, &p.frames, &p.kept), (k, &e.frames, &e.kept));
            assert_eq!(p.dims, p.frames.len() * d);
            // The kept frames tile 0..n in order.
            assert_eq!(p.kept.start, covered);
            covered = p.kept.end;
        }
        assert_eq!(covered, n);
    }
    // 16 windows over 621 frames, as in the paper's setting: 15 problems of 77-78 frames.
    let p = problem_ranges(621, &WindowSpec::Count(16)).unwrap();
    assert_eq!(p.len(), 15);
    assert_eq!(p[0].frames, 0..78);
    assert_eq!(p[14].frames, 545..621);
    assert_eq!(p[14].kept, 545..621);
}

#[test]
fn deterministic_for_a_seed() {
    let (n, d) = (30, 3);
    let frames = noisy_motion(n, d, 3.0);
    let cfg = small_cfg();
    let a = optimize(&frames, d, &cfg, |_| {}).unwrap();
    let b = optimize(&frames, d, &cfg, |_| {}).unwrap();
    assert!(
        a.offsets
            .iter()
            .zip(&b.offsets)
            .all(|(p, q)| p.to_bits() == q.to_bits())
    );
    let strip = |r: &[ProblemReport]| {
        r.iter()
            .map(|p| (p.evals, p.e_final.to_bits(), p.picked))
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&a.problems), strip(&b.problems));
    let c = optimize(&frames, d, &TrajectoryConfig { seed: 4, ..cfg }, |_| {}).unwrap();
    assert_ne!(a.offsets, c.offsets);
}

#[test]
fn constant_motion_gets_zero_offsets() {
    let (n, d) = (25, 4);
    let frames: Vec<f64> = (0..n * d).map(|k| (k % d) as f64 * 10.0 - 5.0).collect();
    let result = optimize(
        &frames,
        d,
        &TrajectoryConfig {
            max_evals_per_problem: 200,
            ..small_cfg()
        },
        |_| {},
    )
    .unwrap();
    assert!(result.offsets.iter().all(|&x| x == 0.0));
    assert_eq!(result.energy.total, 0.0);
    assert!(result.problems.iter().all(|p| p.picked == Picked::Initial));
}

#[test]
fn general_frame_width_and_weight() {
    let (n, d) = (24, 1);
    let frames = noisy_motion(n, d, 6.0);
    let cfg = TrajectoryConfig {
        w: 0.1,
        ..small_cfg()
    };
    let result = optimize(&frames, d, &cfg, |_| {}).unwrap();
    let e = energy(&frames, &result.offsets, d, 0.1).unwrap();
    assert!((e.total - (e.e1 + 0.1 * e.e2)).abs() < 1e-12);
    assert!(e.total < result.energy_zero.total);
}

#[test]
fn long_motion_with_a_tiny_budget() {
    // 100k frames: only one window problem's state is alive at a time.
    let (n, d) = (100_000, 1);
    let frames = noisy_motion(n, d, 1.0);
    let cfg = TrajectoryConfig {
        windows: WindowSpec::Frames(100),
        max_evals_per_problem: 1,
        ..small_cfg()
    };
    let result = optimize(&frames, d, &cfg, |_| {}).unwrap();
    assert_eq!(result.problems.len(), 999);
    assert!(result.energy.total <= result.energy_zero.total * 1.001);
}

#[test]
fn empty_motion() {
    let result = optimize(&[], 20, &TrajectoryConfig::default(), |_| {}).unwrap();
    assert!(result.offsets.is_empty() && result.problems.is_empty());
    assert_eq!(result.energy.total, 0.0);
}

#[test]
fn bad_input_is_an_error() {
    let cfg = TrajectoryConfig::default();
    assert!(matches!(
        optimize(&[0.0; 5], 2, &cfg, |_| {}),
        Err(CmaesError::FrameShape { len: 5, d: 2, .. })
    ));
    assert!(matches!(
        optimize(&[0.0; 4], 0, &cfg, |_| {}),
        Err(CmaesError::ZeroFrameWidth)
    ));
    assert!(matches!(
        optimize(&[0.0, f64::NAN], 1, &cfg, |_| {}),
        Err(CmaesError::NonFiniteFrame { index: 1, .. })
    ));
    let frames = [0.0; 8];
    for (bad, name) in [
        (
            TrajectoryConfig {
                chi: 0.0,
                ..TrajectoryConfig::default()
            },
            "chi",
        ),
        (
            TrajectoryConfig {
                w: -1.0,
                ..TrajectoryConfig::default()
            },
            "w",
        ),
    ] {
        let err = optimize(&frames, 2, &bad, |_| {}).unwrap_err();
        assert!(
            matches!(err, CmaesError::InvalidParameter { name: n, .. } if n == name),
            "{err}"
        );
    }
    let zero = TrajectoryConfig {
        windows: WindowSpec::Count(0),
        ..TrajectoryConfig::default()
    };
    assert!(matches!(
        optimize(&frames, 2, &zero, |_| {}),
        Err(CmaesError::InvalidWindows(_))
    ));
    let sigma = TrajectoryConfig {
        sigma: 0.0,
        ..TrajectoryConfig::default()
    };
    assert!(matches!(
        optimize(&frames, 2, &sigma, |_| {}),
        Err(CmaesError::InvalidSigma(_))
    ));
    let budget = TrajectoryConfig {
        max_evals_per_problem: 0,
        ..TrajectoryConfig::default()
    };
    assert!(matches!(
        optimize(&frames, 2, &budget, |_| {}),
        Err(CmaesError::InvalidMaxEvals)
    ));
}
