//! The project's own mesh objects, made by code: the files in `assets/objects/` are these
//! functions' output (a test checks they still are). Metres; each lies as the cylinder does,
//! its long axis along X (across the palm), so the fingers wrap round it.
//!
//! | object | what | size |
//! |---|---|---|
//! | `mug` | a cup with 4 mm walls and a 5 mm bottom, and a handle (a bent tube) on its `-Y` side: not convex, two closed parts | 7 cm across, 8 cm long, 10.2 cm with the handle |
//! | `bottle` | a solid bottle: body, shoulder, neck and cap | 6 cm across, 14 cm long |
//! | `banana` | a curved tube tapering to both ends | 15 cm long, 3.6 cm thick |
//! | `sphere` | a UV sphere (tests compare it with the primitive) | `diameter` |

use std::f64::consts::{PI, TAU};

use crate::TriMesh;

/// The library's objects, by name: `(name, what it is, mesh)`.
pub fn objects() -> Vec<(&'static str, &'static str, TriMesh)> {
    vec![
        ("mug", "a mug with a handle", mug()),
        ("bottle", "a bottle", bottle()),
        ("banana", "a curved, tapering banana-like shape", banana()),
    ]
}

/// A mug: a cup lying along X, open at `+X`, with a handle on its `-Y` side.
pub fn mug() -> TriMesh {
    let (r, wall, len, bottom) = (0.035, 0.004, 0.08, 0.005);
    let x0 = -0.5 * len;
    let cup = revolve(
        &[
            (x0, 0.0),
            (x0, r),
            (x0 + len, r),
            (x0 + len, r - wall),
            (x0 + bottom, r - wall),
            (x0 + bottom, 0.0),
        ],
        48,
    );
    // the handle: a half ellipse in the XY plane whose ends sink 3 mm into the wall
    let (reach, half_span, tube) = (0.022, 0.025, 0.005);
    let n = 24;
    let centre: Vec<[f64; 3]> = (0..=n)
        .map(|i| {
            let a = PI * i as f64 / n as f64;
            [half_span * a.cos(), -(r - 0.003) - reach * a.sin(), 0.0]
        })
        .collect();
    let handle = tube_along(&centre, &vec![tube; centre.len()], 16);
    join(&[cup, handle])
}

/// A solid bottle along X: body, shoulder, neck and cap.
pub fn bottle() -> TriMesh {
    let mut profile = vec![(-0.07, 0.0), (-0.07, 0.027), (-0.068, 0.03), (0.015, 0.03)];
    // the shoulder: a quarter sine from the body's radius to the neck's
    for i in 1..=8 {
        let t = i as f64 / 8.0;
        profile.push((
            0.015 + 0.025 * t,
            0.013 + 0.017 * (0.5 + 0.5 * (PI * t).cos()),
        ));
    }
    profile.extend([(0.055, 0.013), (0.055, 0.015), (0.07, 0.015), (0.07, 0.0)]);
    revolve(&profile, 48)
}

/// A banana-like shape: a tube along an arc bent toward `+Z` (away from the palm), thickest in
/// the middle, tapering to rounded ends.
pub fn banana() -> TriMesh {
    let (bend, sweep, thick) = (0.13, 1.2_f64, 0.018);
    let n = 40;
    let mut centre = Vec::new();
    let mut radius = Vec::new();
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let a = sweep * (t - 0.5);
        centre.push([bend * a.sin(), 0.0, bend * (1.0 - a.cos()) - 0.01]);
        // rounded ends: the radius falls to zero like a circle's
        let s = 2.0 * t - 1.0;
        radius.push(thick * (1.0 - s * s).sqrt().max(0.0) * (1.0 - 0.35 * s * s));
    }
    tube_along(&centre, &radius, 20)
}

/// A UV sphere of `diameter`, centred on the origin.
pub fn sphere(diameter: f64) -> TriMesh {
    let n = 24;
    let profile: Vec<(f64, f64)> = (0..=n)
        .map(|i| {
            let a = PI * i as f64 / n as f64;
            // exact poles at both ends
            let r = if i == 0 || i == n {
                0.0
            } else {
                0.5 * diameter * a.sin()
            };
            (-0.5 * diameter * a.cos(), r)
        })
        .collect();
    revolve(&profile, 48)
}

/// A closed surface of revolution about X: `profile` is `(x, radius)` from one end to the other;
/// a radius of zero at an end is a pole. Wound outward.
fn revolve(profile: &[(f64, f64)], segments: usize) -> TriMesh {
    let centre: Vec<[f64; 3]> = profile.iter().map(|&(x, _)| [x, 0.0, 0.0]).collect();
    let radius: Vec<f64> = profile.iter().map(|&(_, r)| r).collect();
    rings(
        &centre,
        &radius,
        |_| ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        segments,
    )
}

/// A closed tube along a centre line, with the given radius at each point (zero at an end makes
/// a pole, otherwise the end is capped flat). Wound outward.
fn tube_along(centre: &[[f64; 3]], radius: &[f64], segments: usize) -> TriMesh {
    let n = centre.len();
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let frame = |i: usize| {
        let t = sub(centre[(i + 1).min(n - 1)], centre[i.saturating_sub(1)]);
        let t = normalise(t);
        // the plane of the centre line's bend holds t; pick a fixed helper axis off it
        let helper = if t[2].abs() < 0.9 {
            [0.0, 0.0, 1.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let u = normalise(cross(helper, t));
        (u, cross(t, u))
    };
    rings(centre, radius, frame, segments)
}

fn rings(
    centre: &[[f64; 3]],
    radius: &[f64],
    frame: impl Fn(usize) -> ([f64; 3], [f64; 3]),
    segments: usize,
) -> TriMesh {
    let mut m = TriMesh::default();
    let mut ring_start = Vec::new();
    for (i, (&c, &r)) in centre.iter().zip(radius).enumerate() {
        ring_start.push(m.vertices.len() as u32);
        let (u, v) = frame(i);
        let end = i == 0 || i == centre.len() - 1;
        if r == 0.0 && end {
            m.vertices.push(c);
            continue;
        }
        for k in 0..segments {
            let a = TAU * k as f64 / segments as f64;
            let (s, co) = a.sin_cos();
            m.vertices
                .push(std::array::from_fn(|j| c[j] + r * (co * u[j] + s * v[j])));
        }
    }
    let seg = segments as u32;
    let ring_len = |i: usize| {
        if radius[i] == 0.0 && (i == 0 || i == radius.len() - 1) {
            1
        } else {
            seg
        }
    };
    for i in 0..centre.len() - 1 {
        let (a, b) = (ring_start[i], ring_start[i + 1]);
        match (ring_len(i), ring_len(i + 1)) {
            (1, _) => (0..seg).for_each(|k| m.triangles.push([a, b + (k + 1) % seg, b + k])),
            (_, 1) => (0..seg).for_each(|k| m.triangles.push([a + k, a + (k + 1) % seg, b])),
            _ => {
                for k in 0..seg {
                    let k1 = (k + 1) % seg;
                    m.triangles.push([a + k, a + k1, b + k1]);
                    m.triangles.push([a + k, b + k1, b + k]);
                }
            }
        }
    }
    // flat caps on ends that are rings
    let last = centre.len() - 1;
    for (i, first) in [(0, true), (last, false)] {
        if ring_len(i) == 1 {
            continue;
        }
        let c = m.vertices.len() as u32;
        m.vertices.push(centre[i]);
        let a = ring_start[i];
        for k in 0..seg {
            let k1 = (k + 1) % seg;
            m.triangles.push(if first {
                [c, a + k1, a + k]
            } else {
                [c, a + k, a + k1]
            });
        }
    }
    if m.volume_and_centroid().0 < 0.0 {
        m = m.flipped();
    }
    m
}

fn join(parts: &[TriMesh]) -> TriMesh {
    let mut m = TriMesh::default();
    for p in parts {
        let base = m.vertices.len() as u32;
        m.vertices.extend_from_slice(&p.vertices);
        m.triangles
            .extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    m
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalise(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    a.map(|x| x / n)
}
