//! Config files: kebab-case TOML, unknown keys rejected, defaults filled in.

use vg_cmaes::{
    Bound, BoundHandling, CmaesConfig, Covariance, StepSize, TrajectoryConfig, WindowSpec,
};

#[test]
fn cmaes_config_from_toml() {
    let cfg: CmaesConfig = toml::from_str(
        r#"
        sigma = 0.3
        max-evals = 20000
        seed = 1
        covariance = "separable"
        step-size = "tpa"
        lower = -7.0
        upper = [1.0, 2.0]
        bound-handling = "reflect"
        "#,
    )
    .unwrap();
    assert_eq!(cfg.sigma, 0.3);
    assert_eq!(cfg.max_evals, Some(20000));
    assert_eq!(cfg.covariance, Covariance::Separable);
    assert_eq!(cfg.step_size, StepSize::Tpa);
    assert_eq!(cfg.lower, Some(Bound::Scalar(-7.0)));
    assert_eq!(cfg.upper, Some(Bound::PerCoordinate(vec![1.0, 2.0])));
    assert_eq!(cfg.bound_handling, BoundHandling::Reflect);
    assert_eq!(cfg.tol_fun, CmaesConfig::default().tol_fun);
    assert!(cfg.active);
}

#[test]
fn unknown_keys_are_errors() {
    assert!(toml::from_str::<CmaesConfig>("sigmaa = 1.0").is_err());
    assert!(toml::from_str::<TrajectoryConfig>("window = { count = 16 }").is_err());
    assert!(toml::from_str::<TrajectoryConfig>("windows = { cnt = 16 }").is_err());
}

#[test]
fn trajectory_config_from_toml_and_roundtrip() {
    let cfg: TrajectoryConfig = toml::from_str(
        r#"
        windows = { count = 16 }
        max-evals-per-problem = 20000
        covariance = "full"
        "#,
    )
    .unwrap();
    assert_eq!(cfg.windows, WindowSpec::Count(16));
    assert_eq!(cfg.max_evals_per_problem, 20000);
    assert_eq!(cfg.chi, 7.0);
    let text = toml::to_string(&TrajectoryConfig::default()).unwrap();
    let back: TrajectoryConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, TrajectoryConfig::default());
    assert!(text.contains("max-evals-per-problem"), "{text}");
    let empty: TrajectoryConfig = toml::from_str("").unwrap();
    assert_eq!(empty, TrajectoryConfig::default());
}
