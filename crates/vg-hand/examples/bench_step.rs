//! Physics steps per second of the hand, one thread, dt = 1/120 s.
//!
//! Scenarios (the last two mirror `shared/bench/mujoco-hand/bench_physics.py`):
//! - `open`: the hand alone, open, zero velocity targets;
//! - `random`: the hand alone, uniform random velocity targets in ±4 rad/s, changed every 4
//!   steps (30 Hz control);
//! - `random-sphere`: the palm facing down over a 3.5 cm sphere on a floor, random targets;
//! - `contact`: the same, after closing on the sphere for 2 s, then "keep closing" ± 0.5 rad/s
//!   of noise, so the fingers stay pressed on it.
//!
//! Each scenario runs 360-step episodes (from its initial state) for `--seconds` of wall time per
//! repeat, `--repeats` times, and prints min / median / max steps/s, per wall-clock second and
//! per second of this process's CPU time (from `/proc/self/stat`; the fairer figure on a busy
//! machine).
//!
//! ```text
//! cargo run --release -p vg-hand --example bench_step -- --seconds 5 --repeats 3
//! ```

#![allow(clippy::print_stdout)]

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, RigidBodyBuilder, RigidBodyHandle, Vector,
};
use vg_hand::{HandBuilder, HandSim, HandSpec, JOINT_NAMES, NUM_JOINTS, SimConfig, groups};

const SUBSTEPS: usize = 4;
const EPISODE: usize = 360;
const SPHERE_R: f32 = 0.035;

struct Scene {
    sim: HandSim,
    sphere: Option<(RigidBodyHandle, ColliderHandle)>,
}

fn scene(with_sphere: bool, config: &SimConfig) -> Scene {
    if !with_sphere {
        let sim = HandBuilder::new(HandSpec::default())
            .config(config.clone())
            .build()
            .expect("default hand");
        return Scene { sim, sphere: None };
    }
    // palm facing the floor, its underside 0.5 mm into the sphere top (as in the MuJoCo bench)
    let palm = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0795),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let mut sim = HandBuilder::new(HandSpec::default())
        .palm_pose(palm)
        .config(config.clone())
        .build()
        .expect("default hand");
    let world = sim.world_mut();
    let floor =
        world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.05)));
    world.insert_collider(
        ColliderBuilder::cuboid(1.0, 1.0, 0.05)
            .friction(1.0)
            .collision_groups(groups::scene()),
        Some(floor),
    );
    let body = world
        .insert_body(RigidBodyBuilder::dynamic().translation(Vector::new(0.0, -0.02, SPHERE_R)));
    let collider = world.insert_collider(
        ColliderBuilder::ball(SPHERE_R)
            .mass(0.1)
            .friction(1.0)
            .collision_groups(groups::object()),
        Some(body),
    );
    Scene {
        sim,
        sphere: Some((body, collider)),
    }
}

fn closing() -> [f64; NUM_JOINTS] {
    std::array::from_fn(|j| {
        if JOINT_NAMES[j].ends_with("_x") {
            2.0
        } else {
            0.0
        }
    })
}

fn hand_object_contacts(scene: &Scene) -> usize {
    let Some((_, c)) = scene.sphere else { return 0 };
    let world = scene.sim.world();
    world
        .narrow_phase
        .contact_pairs_with(c)
        .filter(|p| p.has_any_active_contact())
        .filter(|p| {
            let other = if p.collider1 == c {
                p.collider2
            } else {
                p.collider1
            };
            scene.sim.hand().colliders().contains(&other)
        })
        .map(|p| {
            p.manifolds()
                .iter()
                .map(|m| m.data.solver_contacts.len())
                .sum::<usize>()
        })
        .sum()
}

struct Scenario {
    name: &'static str,
    sphere: bool,
    close_first: bool,
    /// Targets for one control period.
    control: fn(&mut Pcg64) -> [f64; NUM_JOINTS],
}

fn random_control(rng: &mut Pcg64) -> [f64; NUM_JOINTS] {
    std::array::from_fn(|_| rng.random_range(-4.0..4.0))
}

fn contact_control(rng: &mut Pcg64) -> [f64; NUM_JOINTS] {
    let c = closing();
    std::array::from_fn(|j| (c[j] + rng.random_range(-0.5..0.5)).clamp(-4.0, 4.0))
}

fn run(s: &Scenario, seconds: f64, repeats: usize, config: &SimConfig) {
    let mut scene = scene(s.sphere, config);
    if s.close_first {
        scene.sim.set_joint_velocity_targets(&closing());
        for _ in 0..240 {
            scene.sim.step();
        }
    }
    // the episode start state: joint angles (the hand) and the sphere pose
    let start_q = scene.sim.joint_angles();
    let start_sphere = scene
        .sphere
        .map(|(b, _)| *scene.sim.world().bodies[b].position());
    let mut rng = Pcg64::seed_from_u64(0);
    let mut rates = Vec::new();
    let mut cpu_rates = Vec::new();
    let mut contacts = 0usize;
    let mut contact_samples = 0usize;
    let mut nan = false;
    for _ in 0..repeats {
        let t0 = Instant::now();
        let c0 = cpu_seconds();
        let mut steps = 0usize;
        while t0.elapsed().as_secs_f64() < seconds {
            scene.sim.set_joint_angles(&start_q);
            if let (Some((b, _)), Some(p)) = (scene.sphere, start_sphere) {
                let rb = &mut scene.sim.world_mut().bodies[b];
                rb.set_position(p, true);
                rb.set_linvel(Vector::ZERO, true);
                rb.set_angvel(Vector::ZERO, true);
            }
            for k in 0..EPISODE {
                if k % SUBSTEPS == 0 {
                    scene.sim.set_joint_velocity_targets(&(s.control)(&mut rng));
                }
                scene.sim.step();
                if k % 32 == 0 {
                    contacts += hand_object_contacts(&scene);
                    contact_samples += 1;
                }
            }
            steps += EPISODE;
            nan |= !scene.sim.is_finite();
        }
        rates.push(steps as f64 / t0.elapsed().as_secs_f64());
        if let (Some(c0), Some(c1)) = (c0, cpu_seconds()) {
            cpu_rates.push(steps as f64 / (c1 - c0));
        }
    }
    rates.sort_by(f64::total_cmp);
    cpu_rates.sort_by(f64::total_cmp);
    let cpu = if cpu_rates.is_empty() {
        String::from("n/a")
    } else {
        format!(
            "{:>6.0} / {:>6.0} / {:>6.0}",
            cpu_rates[0],
            cpu_rates[cpu_rates.len() / 2],
            cpu_rates[cpu_rates.len() - 1]
        )
    };
    println!(
        "{:<14} wall {:>6.0} / {:>6.0} / {:>6.0}   cpu {cpu}  steps/s   hand-object contact points {:.1}{}",
        s.name,
        rates[0],
        rates[rates.len() / 2],
        rates[rates.len() - 1],
        contacts as f64 / contact_samples.max(1) as f64,
        if nan { "   NON-FINITE STATE" } else { "" }
    );
}

/// CPU time of this process, s: utime + stime from `/proc/self/stat` in clock ticks of 1/100 s
/// (Linux's `CLK_TCK` on x86 and arm); `None` off Linux.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // fields after the command name, which is in parentheses and may hold spaces
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() {
    let mut seconds = 5.0;
    let mut repeats = 3;
    let mut only: Option<String> = None;
    let mut config = SimConfig::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => {
                seconds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--seconds N")
            }
            "--repeats" => {
                repeats = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--repeats N")
            }
            "--only" => only = args.next(),
            "--pgs" => {
                config.pgs_iterations = args.next().and_then(|v| v.parse().ok()).expect("--pgs N")
            }
            "--iterations" => {
                config.solver_iterations = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--iterations N")
            }
            _ => panic!(
                "unknown argument {a}; use --seconds N --repeats N --iterations N --only NAME"
            ),
        }
    }
    let scenarios = [
        Scenario {
            name: "open",
            sphere: false,
            close_first: false,
            control: |_| [0.0; NUM_JOINTS],
        },
        Scenario {
            name: "random",
            sphere: false,
            close_first: false,
            control: random_control,
        },
        Scenario {
            name: "random-sphere",
            sphere: true,
            close_first: false,
            control: random_control,
        },
        Scenario {
            name: "contact",
            sphere: true,
            close_first: true,
            control: contact_control,
        },
    ];
    println!(
        "vg-hand bench_step: dt 1/120 s, {} solver iterations x {} PGS, one thread, {repeats} x {seconds} s, min / median / max",
        config.solver_iterations, config.pgs_iterations
    );
    for s in &scenarios {
        if only.as_deref().is_none_or(|o| o == s.name) {
            run(s, seconds, repeats, &config);
        }
    }
}
