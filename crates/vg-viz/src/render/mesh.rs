//! Unit meshes the renderer instances: a sphere, a capsule, a box, a cylinder and a ground
//! quad, wound counter-clockwise seen from outside.
//!
//! A vertex's `stretch` (0 or 1) says whether it moves by the instance's stretch length along
//! local `+Y`: the capsule's upper hemisphere does, so one mesh draws a capsule of any length
//! (`radius` × the unit hemispheres, and the cylinder between them stretched to the length).

use std::f32::consts::{PI, TAU};

/// One vertex of a unit mesh.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// Position in the mesh frame (unit size).
    pub pos: [f32; 3],
    /// Outward unit normal.
    pub normal: [f32; 3],
    /// 1 where the instance's stretch length is added along `+Y`, else 0.
    pub stretch: f32,
}

/// A triangle list.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// The vertices.
    pub vertices: Vec<Vertex>,
    /// Three indices per triangle, counter-clockwise seen from outside.
    pub indices: Vec<u32>,
}

impl Mesh {
    fn vertex(&mut self, pos: [f32; 3], normal: [f32; 3], stretch: f32) -> u32 {
        self.vertices.push(Vertex {
            pos,
            normal,
            stretch,
        });
        (self.vertices.len() - 1) as u32
    }

    /// Joins ring `a` to ring `b` (each `n + 1` vertices around `+Y`, `b` below `a`).
    fn strip(&mut self, a: u32, b: u32, n: u32) {
        for j in 0..n {
            let (a0, a1, b0, b1) = (a + j, a + j + 1, b + j, b + j + 1);
            self.indices.extend([a0, b0, a1, a1, b0, b1]);
        }
    }

    /// A ring of `n + 1` vertices (the seam doubled) at height `y` and radius `r` with normals
    /// from `normal(cos, sin)`; returns the first index.
    fn ring(
        &mut self,
        y: f32,
        r: f32,
        n: u32,
        stretch: f32,
        normal: impl Fn(f32, f32) -> [f32; 3],
    ) -> u32 {
        let first = self.vertices.len() as u32;
        for j in 0..=n {
            let t = TAU * j as f32 / n as f32;
            let (c, s) = (t.cos(), t.sin());
            // around +Y with x = sin, z = cos: increasing j turns counter-clockwise seen from +Y
            self.vertex([r * s, y, r * c], normal(c, s), stretch);
        }
        first
    }
}

/// A unit sphere (radius 1) of `stacks` × `slices` quads.
pub fn sphere(stacks: u32, slices: u32) -> Mesh {
    capsule_rows(stacks, slices, false)
}

/// A unit capsule: hemispheres of radius 1 centred at the origin and (with the instance's
/// stretch) at `+Y`, joined by a cylinder. `stacks` must be even.
pub fn capsule(stacks: u32, slices: u32) -> Mesh {
    capsule_rows(stacks, slices, true)
}

fn capsule_rows(stacks: u32, slices: u32, split: bool) -> Mesh {
    let mut m = Mesh::default();
    // rows from the north pole (+Y) down; a capsule doubles the equator, the upper copy stretched
    let mut rows: Vec<(u32, f32)> = Vec::new();
    for i in 0..=stacks {
        let upper = if split && 2 * i <= stacks { 1.0 } else { 0.0 };
        rows.push((i, upper));
        if split && 2 * i == stacks {
            rows.push((i, 0.0));
        }
    }
    let mut prev = None;
    for (i, stretch) in rows {
        let phi = PI * i as f32 / stacks as f32;
        let (y, r) = (phi.cos(), phi.sin());
        let first = m.ring(y, r, slices, stretch, |c, s| [r * s, y, r * c]);
        if let Some(p) = prev {
            m.strip(p, first, slices);
        }
        prev = Some(first);
    }
    // the poles' rings have zero radius: their degenerate triangles are harmless
    m
}

/// A cylinder of radius 1 along `Y` from `-1` to `1`, with flat caps.
pub fn cylinder(slices: u32) -> Mesh {
    let mut m = Mesh::default();
    let top = m.ring(1.0, 1.0, slices, 0.0, |c, s| [s, 0.0, c]);
    let bottom = m.ring(-1.0, 1.0, slices, 0.0, |c, s| [s, 0.0, c]);
    m.strip(top, bottom, slices);
    for (y, up) in [(1.0f32, true), (-1.0, false)] {
        let n = [0.0, y, 0.0];
        let centre = m.vertex([0.0, y, 0.0], n, 0.0);
        let rim = m.ring(y, 1.0, slices, 0.0, |_, _| n);
        for j in 0..slices {
            let (a, b) = (rim + j, rim + j + 1);
            if up {
                m.indices.extend([centre, a, b]);
            } else {
                m.indices.extend([centre, b, a]);
            }
        }
    }
    m
}

/// A cube with corners at `±1`.
pub fn cube() -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            let mut n = [0.0; 3];
            n[axis] = sign;
            // two tangents with u × v = n
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut p = [0.0; 3];
                p[axis] = sign;
                p[u] = a;
                p[v] = b * sign;
                p
            };
            let first = m.vertices.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                m.vertex(corner(a, b), n, 0.0);
            }
            m.indices
                .extend([first, first + 1, first + 2, first, first + 2, first + 3]);
        }
    }
    m
}

/// A square in the `XY` plane from `-1` to `1`, facing `+Z`.
pub fn quad() -> Mesh {
    let mut m = Mesh::default();
    for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        m.vertex([x, y, 0.0], [0.0, 0.0, 1.0], 0.0);
    }
    m.indices.extend([0, 1, 2, 0, 2, 3]);
    m
}

/// Crease angle for shading mesh objects, degrees: a cube's edges stay sharp, a sphere's
/// facets smooth.
const CREASE_DEG: f64 = 40.0;

fn shaded(s: vg_mesh::Shaded) -> Mesh {
    Mesh {
        vertices: s
            .positions
            .iter()
            .zip(&s.normals)
            .map(|(&pos, &normal)| Vertex {
                pos,
                normal,
                stretch: 0.0,
            })
            .collect(),
        indices: s.indices,
    }
}

/// A mesh object's surface at λ = 1.
pub fn object_surface(m: &vg_mesh::ObjectMesh) -> Mesh {
    shaded(m.surface.shaded(CREASE_DEG))
}

/// A mesh object's collision hulls at λ = 1, each shaded flat.
pub fn object_hulls(m: &vg_mesh::ObjectMesh) -> Mesh {
    let mut out = Mesh::default();
    for h in m.hull_surfaces() {
        let part = shaded(h.shaded(1.0));
        let base = out.vertices.len() as u32;
        out.vertices.extend(part.vertices);
        out.indices.extend(part.indices.iter().map(|i| i + base));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle of a convex mesh around the origin faces outward, counter-clockwise.
    fn outward(m: &Mesh, stretch: f32) {
        let p = |i: u32| {
            let v = m.vertices[i as usize];
            [v.pos[0], v.pos[1] + stretch * v.stretch, v.pos[2]]
        };
        let centre = [0.0, 0.5 * stretch, 0.0];
        let mut checked = 0;
        for t in m.indices.chunks(3) {
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let area = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if area < 1e-6 {
                continue; // a pole's degenerate triangle
            }
            let g = [
                (a[0] + b[0] + c[0]) / 3.0 - centre[0],
                (a[1] + b[1] + c[1]) / 3.0 - centre[1],
                (a[2] + b[2] + c[2]) / 3.0 - centre[2],
            ];
            assert!(
                n[0] * g[0] + n[1] * g[1] + n[2] * g[2] > 0.0,
                "inward triangle {t:?}"
            );
            // the stored normals agree with the winding
            let vn = m.vertices[t[0] as usize].normal;
            assert!(
                vn[0] * n[0] + vn[1] * n[1] + vn[2] * n[2] > 0.0,
                "normal vs winding {t:?}"
            );
            checked += 1;
        }
        assert!(checked > 0);
    }

    #[test]
    fn meshes_face_outward() {
        outward(&sphere(8, 12), 0.0);
        outward(&capsule(8, 12), 0.0);
        outward(&capsule(8, 12), 3.0);
        outward(&cylinder(12), 0.0);
        outward(&cube(), 0.0);
        assert!(capsule(8, 12).vertices.iter().any(|v| v.stretch == 1.0));
        assert!(sphere(8, 12).vertices.iter().all(|v| v.stretch == 0.0));
    }
}
