//! vg-ppo integration tests, one binary (libtorch makes every test binary slow to link).

// The learning test reports its curve on stderr (shown with --nocapture).
#![allow(clippy::print_stderr)]

mod checkpoint;
mod common;
mod determinism;
mod golden;
mod learning;
mod masking;
