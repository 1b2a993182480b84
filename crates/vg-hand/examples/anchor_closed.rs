//! Steps the closed anchor scene (`vg_hand::anchor`) and prints physics steps/s and contacts.
//!
//! `cargo run --release -p vg-hand --example anchor_closed -- [SECONDS [SOLVER-ITERATIONS
//! [PGS-ITERATIONS [PREDICTION-DISTANCE
//! [CONTACT-FREQUENCY]]]]]`
#![allow(clippy::print_stdout)] // an example prints its result

use std::time::Instant;

use rand::{RngExt, SeedableRng};

use vg_hand::SimConfig;
use vg_hand::anchor::{AnchorScene, SUBSTEPS, keep_closing};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seconds: f64 = args.first().map_or(Ok(3.0), |s| s.parse())?;
    let mut config = SimConfig::default();
    if let Some(s) = args.get(1) {
        config.solver_iterations = s.parse()?;
    }
    if let Some(s) = args.get(2) {
        config.pgs_iterations = s.parse()?;
    }
    if let Some(s) = args.get(3) {
        config.prediction_distance = s.parse()?;
    }
    if let Some(s) = args.get(4) {
        config.contact_frequency = s.parse()?;
    }
    let mut scene = AnchorScene::closed(config)?;
    let start_center = scene.sphere_center();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
    let (mut steps, mut tips, mut samples) = (0usize, 0usize, 0usize);
    let (mut pen_max, mut pen_sum) = (0.0f64, 0.0f64);
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < seconds {
        let noise = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
        scene.control_step(&keep_closing(&noise));
        steps += SUBSTEPS;
        tips += scene.tips_in_contact();
        let pen = scene.max_tip_penetration();
        pen_max = pen_max.max(pen);
        pen_sum += pen;
        samples += 1;
    }
    let rate = steps as f64 / start.elapsed().as_secs_f64();
    println!(
        "{rate:.0} physics steps/s, {:.2} tips in contact, tip penetration mean {:.2} max {:.2} mm, \
         sphere moved {:.2} mm",
        tips as f64 / samples as f64,
        1e3 * pen_sum / samples as f64,
        1e3 * pen_max,
        1e3 * (scene.sphere_center() - start_center).norm()
    );
    Ok(())
}
