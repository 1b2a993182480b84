//! A fixed number of control periods of the MuJoCo anchor scene ([`vg_hand::anchor`]), for
//! instruction counts: wall time on a shared machine is noisy, callgrind's counts are not.
//!
//! ```text
//! cargo build --release -p vg-hand --example anchor_steps
//! valgrind --tool=callgrind target/release/examples/anchor_steps 500
//! valgrind --tool=callgrind target/release/examples/anchor_steps 2500
//! ```
//! The difference of the two totals over 2000 is the cost of one control period (1/30 s of
//! simulation), set-up excluded. `anchor_steps N random` plays the anchor's `random` scenario
//! (uniform ±4 rad/s targets from the open hand, restarting it every
//! [`EPISODE_CONTROL_STEPS`](vg_hand::anchor::EPISODE_CONTROL_STEPS) periods, as `vgrasp bench
//! physics --scenario random` does) instead of the closed grasp. The last line is a hash of the
//! final joint angles and sphere position, bit for bit: equal hashes from two builds mean they
//! simulated the same trajectory.

#![allow(clippy::print_stdout)]

use std::hash::{Hash, Hasher};

use rand::{RngExt, SeedableRng};
use vg_hand::SimConfig;
use vg_hand::anchor::{AnchorScene, EPISODE_CONTROL_STEPS, keep_closing};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(2000), |a| a.parse())?;
    let random = args.next().as_deref() == Some("random");
    let start = || {
        if random {
            AnchorScene::new(SimConfig::default())
        } else {
            AnchorScene::closed(SimConfig::default())
        }
    };
    let mut scene = start()?;
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
    let t = std::time::Instant::now();
    for k in 0..n {
        if random {
            if k > 0 && k.is_multiple_of(EPISODE_CONTROL_STEPS) {
                scene = start()?;
            }
            let targets: [f64; 20] = std::array::from_fn(|_| rng.random_range(-4.0..4.0));
            scene.control_step(&targets);
        } else {
            let noise = std::array::from_fn(|_| rng.random_range(-0.5..0.5));
            scene.control_step(&keep_closing(&noise));
        }
    }
    println!(
        "{n} control periods, {:.0}/s, {} tips in contact",
        n as f64 / t.elapsed().as_secs_f64(),
        scene.tips_in_contact()
    );
    // The final state to the last bit, to tell whether two builds simulate identically.
    let mut bits = std::collections::hash_map::DefaultHasher::new();
    let c = scene.sphere_center();
    let angles = scene.sim().joint_angles();
    for x in angles.iter().chain(&[c.x, c.y, c.z]) {
        x.to_bits().hash(&mut bits);
    }
    println!("state fingerprint {:016x}", bits.finish());
    Ok(())
}
