//! A hand episode or a reference motion as binary glTF 2.0 (`.glb`: the animated hand and the
//! object), and the BVH skeleton of a hand spec.
//!
//! **glTF** ([`hand_glb`]): one node per body, children of a root node `world` that turns the
//! simulation's Z-up world into glTF's Y-up: `palm` (a box), the 15 phalanges
//! ([`vg_hand::LINK_NAMES`], capsules from the joint along +Y, the distal ones with their
//! fingertip ball) and, for an episode, `object`. The nodes carry world poses (a flat
//! hierarchy), and one animation has a translation and a rotation channel per hand node (and
//! for the object if it moves), sampled at every frame with LINEAR interpolation.
//!
//! **BVH**: [`skeleton_of`] gives the vgrasp skeleton with a hand's knuckles and phalanx
//! lengths, for [`vg_filter::bvh::write_bvh`].

use std::borrow::Cow;
use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use gltf::json;
use json::validation::Checked::Valid;
use json::validation::USize64;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use vg_env::scene::{HandShape, LinkShape, ObjectShape};
use vg_env::{ObjectKind, SceneState};
use vg_filter::angles::HandSkeleton;
use vg_filter::{FINGERS, Motion, NUM_JOINTS};
use vg_hand::{HandSpec, Kinematics, LINK_NAMES, NUM_LINKS};

/// An animation of the hand (and maybe the object) in the world frame, one pose per frame.
#[derive(Debug, Clone)]
pub struct HandAnimation {
    /// Time of each frame from the first, s.
    pub times: Vec<f64>,
    /// The hand's shapes.
    pub hand: HandShape,
    /// The palm's pose per frame.
    pub palm: Vec<Isometry3<f64>>,
    /// The phalanges' frames per frame (origin at the joint, +Y along the bone).
    pub links: Vec<[Isometry3<f64>; NUM_LINKS]>,
    /// The object's shape and its pose per frame, when there is one.
    pub object: Option<(ObjectShape, Vec<Isometry3<f64>>)>,
}

impl HandAnimation {
    /// The simulated hand and the object of recorded frames.
    pub fn from_frames(frames: &[SceneState]) -> Result<HandAnimation> {
        let Some(first) = frames.first() else {
            bail!("no frames to export");
        };
        Ok(HandAnimation {
            times: frames.iter().map(|f| f.time - first.time).collect(),
            hand: first.hand,
            palm: frames.iter().map(|f| f.palm).collect(),
            links: frames.iter().map(|f| f.links).collect(),
            object: Some((
                first.object.clone(),
                frames.iter().map(|f| f.object_pose).collect(),
            )),
        })
    }

    /// The kinematic hand `spec` at `motion`'s angles (degrees), its palm at `palm`.
    pub fn from_motion(
        motion: &Motion,
        spec: &HandSpec,
        palm: Isometry3<f64>,
    ) -> Result<HandAnimation> {
        let kin = Kinematics::new(spec).map_err(|e| anyhow::anyhow!("hand: {e}"))?;
        let lengths = kin.lengths();
        let hand = HandShape {
            palm_half_extents: spec.palm.half_extents,
            links: std::array::from_fn(|i| LinkShape {
                length: lengths[i / 3][i % 3],
                radius: spec.finger(FINGERS[i / 3]).radii[i % 3],
            }),
            tip_radius: spec.tip_radius,
        };
        let links = motion
            .frames
            .iter()
            .map(|a| {
                let rad: [f64; NUM_JOINTS] = a.map(f64::to_radians);
                kin.forward(&rad).links.map(|l| palm * l)
            })
            .collect();
        Ok(HandAnimation {
            times: (0..motion.len()).map(|t| t as f64 / motion.fps).collect(),
            hand,
            palm: vec![palm; motion.len()],
            links,
            object: None,
        })
    }
}

/// The vgrasp BVH skeleton of a hand spec: knuckles relative to the wrist (the middle of the
/// palm box's proximal edge) and the scaled phalanx lengths, in centimetres.
pub fn skeleton_of(spec: &HandSpec) -> HandSkeleton {
    let wrist = [0.0, -spec.palm.half_extents[1], 0.0];
    HandSkeleton {
        knuckles: FINGERS.map(|f| {
            let k = spec.finger(f).knuckle;
            std::array::from_fn(|i| 100.0 * (k[i] - wrist[i]))
        }),
        lengths: FINGERS.map(|f| spec.finger(f).scaled_lengths().map(|l| 100.0 * l)),
    }
}

/// Vertices and triangles of one mesh, f32 as glTF stores them.
#[derive(Default)]
struct MeshData {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    indices: Vec<u32>,
}

/// Segments around a lathe and rings per quarter circle.
const SEGMENTS: usize = 16;
const QUARTER_RINGS: usize = 4;

impl MeshData {
    /// A surface of revolution about +Y through `centre`: rings of (height, radius, normal's Y,
    /// normal's radial part), bottom to top.
    fn lathe(&mut self, centre: [f64; 3], rings: &[(f64, f64, f64, f64)]) {
        let base = self.positions.len() as u32;
        for &(y, r, ny, nr) in rings {
            for s in 0..SEGMENTS {
                let phi = s as f64 / SEGMENTS as f64 * std::f64::consts::TAU;
                let (sin, cos) = phi.sin_cos();
                self.positions.push([
                    (centre[0] + r * cos) as f32,
                    (centre[1] + y) as f32,
                    (centre[2] + r * sin) as f32,
                ]);
                self.normals
                    .push([(nr * cos) as f32, ny as f32, (nr * sin) as f32]);
            }
        }
        let n = SEGMENTS as u32;
        for ring in 0..rings.len().saturating_sub(1) as u32 {
            for s in 0..n {
                let a0 = base + ring * n + s;
                let a1 = base + ring * n + (s + 1) % n;
                let (b0, b1) = (a0 + n, a1 + n);
                self.indices.extend([a0, b0, a1, a1, b0, b1]);
            }
        }
    }

    /// A capsule from `centre` to `length` along +Y, `radius` around it (a ball when `length`
    /// is 0).
    fn capsule(&mut self, centre: [f64; 3], length: f64, radius: f64) {
        let mut rings = Vec::new();
        for (from, y0) in [(-1.0, 0.0), (0.0, length)] {
            for i in 0..=QUARTER_RINGS {
                let th = (from + i as f64 / QUARTER_RINGS as f64) * std::f64::consts::FRAC_PI_2;
                let (s, c) = th.sin_cos();
                rings.push((y0 + radius * s, radius * c, s, c));
            }
        }
        self.lathe(centre, &rings);
    }

    /// A mesh's surface scaled by `scale`, smooth-shaded but for creases over 40°.
    fn surface(&mut self, mesh: &vg_mesh::TriMesh, scale: f64) {
        let base = self.positions.len() as u32;
        let s = mesh.shaded(40.0);
        self.positions
            .extend(s.positions.iter().map(|p| p.map(|x| x * scale as f32)));
        self.normals.extend(s.normals);
        self.indices.extend(s.indices.iter().map(|i| i + base));
    }

    /// A closed cylinder along +Y centred on the origin.
    fn cylinder(&mut self, radius: f64, half_height: f64) {
        let h = half_height;
        self.lathe([0.0; 3], &[(-h, radius, 0.0, 1.0), (h, radius, 0.0, 1.0)]);
        for (y, ny) in [(-h, -1.0), (h, 1.0)] {
            let centre = self.positions.len() as u32;
            self.positions.push([0.0, y as f32, 0.0]);
            self.normals.push([0.0, ny as f32, 0.0]);
            self.lathe([0.0; 3], &[(y, radius, ny, 0.0)]);
            let n = SEGMENTS as u32;
            for s in 0..n {
                let (p, q) = (centre + 1 + s, centre + 1 + (s + 1) % n);
                if ny > 0.0 {
                    self.indices.extend([centre, q, p]);
                } else {
                    self.indices.extend([centre, p, q]);
                }
            }
        }
    }

    /// A box centred on the origin.
    fn cuboid(&mut self, half: [f64; 3]) {
        let axes = |i: usize, s: f64| -> [f64; 3] {
            let mut v = [0.0; 3];
            v[i] = s;
            v
        };
        // (normal, u, v) with u × v = normal
        let faces = [
            (axes(0, 1.0), axes(1, 1.0), axes(2, 1.0)),
            (axes(0, -1.0), axes(2, 1.0), axes(1, 1.0)),
            (axes(1, 1.0), axes(2, 1.0), axes(0, 1.0)),
            (axes(1, -1.0), axes(0, 1.0), axes(2, 1.0)),
            (axes(2, 1.0), axes(0, 1.0), axes(1, 1.0)),
            (axes(2, -1.0), axes(1, 1.0), axes(0, 1.0)),
        ];
        for (n, u, v) in faces {
            let base = self.positions.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                self.positions.push(std::array::from_fn(|i| {
                    ((n[i] + a * u[i] + b * v[i]) * half[i]) as f32
                }));
                self.normals.push(n.map(|x| x as f32));
            }
            self.indices
                .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }

    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in &self.positions {
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        (lo, hi)
    }
}

/// The binary chunk under construction and the glTF document that points into it.
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
}

fn f32_bytes<const N: usize>(v: &[[f32; N]]) -> Vec<u8> {
    v.iter()
        .flat_map(|a| a.iter().flat_map(|x| x.to_le_bytes()))
        .collect()
}

impl Builder {
    /// Appends `bytes` as a buffer view, 4-byte aligned.
    fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    /// An accessor over a whole new view.
    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
        name: &str,
    ) -> json::Index<json::Accessor> {
        let view = self.view(bytes, target);
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: Some(name.into()),
            normalized: false,
            sparse: None,
        })
    }

    fn vec3s(
        &mut self,
        v: &[[f32; 3]],
        target: Option<json::buffer::Target>,
        bounds: bool,
        name: &str,
    ) -> json::Index<json::Accessor> {
        let b = bounds.then(|| {
            let m = MeshData {
                positions: v.to_vec(),
                ..MeshData::default()
            };
            let (lo, hi) = m.bounds();
            (lo.to_vec(), hi.to_vec())
        });
        self.accessor(
            &f32_bytes(v),
            target,
            v.len(),
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec3,
            b,
            name,
        )
    }

    fn mesh(
        &mut self,
        m: &MeshData,
        material: json::Index<json::Material>,
        name: &str,
    ) -> json::Index<json::Mesh> {
        use json::buffer::Target::{ArrayBuffer, ElementArrayBuffer};
        let pos = self.vec3s(
            &m.positions,
            Some(ArrayBuffer),
            true,
            &format!("{name}/positions"),
        );
        let nor = self.vec3s(
            &m.normals,
            Some(ArrayBuffer),
            false,
            &format!("{name}/normals"),
        );
        let idx_bytes: Vec<u8> = m.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let idx = self.accessor(
            &idx_bytes,
            Some(ElementArrayBuffer),
            m.indices.len(),
            json::accessor::ComponentType::U32,
            json::accessor::Type::Scalar,
            None,
            &format!("{name}/indices"),
        );
        let mut attributes = BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), pos);
        attributes.insert(Valid(json::mesh::Semantic::Normals), nor);
        self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(name.into()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(idx),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        })
    }

    fn material(&mut self, name: &str, rgba: [f32; 4]) -> json::Index<json::Material> {
        self.root.push(json::Material {
            name: Some(name.into()),
            alpha_mode: Valid(if rgba[3] < 1.0 {
                json::material::AlphaMode::Blend
            } else {
                json::material::AlphaMode::Opaque
            }),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor(rgba),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.7),
                ..Default::default()
            },
            ..Default::default()
        })
    }
}

fn translation(iso: &Isometry3<f64>) -> [f32; 3] {
    let v = iso.translation.vector;
    [v.x as f32, v.y as f32, v.z as f32]
}

fn rotation(q: &UnitQuaternion<f64>) -> [f32; 4] {
    [q.i as f32, q.j as f32, q.k as f32, q.w as f32]
}

/// Rotations of a node over time as glTF quaternions (x, y, z, w), each on the side of the
/// previous one so that interpolation takes the short way.
fn rotations(poses: &[Isometry3<f64>]) -> Vec<[f32; 4]> {
    let mut out: Vec<[f32; 4]> = Vec::with_capacity(poses.len());
    for p in poses {
        let mut q = rotation(&p.rotation);
        if let Some(prev) = out.last()
            && prev.iter().zip(&q).map(|(a, b)| a * b).sum::<f32>() < 0.0
        {
            q = q.map(|x| -x);
        }
        out.push(q);
    }
    out
}

/// Whether a pose sequence moves (more than 1 µm or 1 µrad from its first pose).
fn moves(poses: &[Isometry3<f64>]) -> bool {
    let first = poses[0];
    poses.iter().any(|p| {
        (p.translation.vector - first.translation.vector).norm() > 1e-6
            || p.rotation.angle_to(&first.rotation) > 1e-6
    })
}

/// The animation as a binary glTF 2.0 file (see the module doc).
pub fn hand_glb(anim: &HandAnimation) -> Result<Vec<u8>> {
    let n = anim.times.len();
    if n == 0 || anim.palm.len() != n || anim.links.len() != n {
        bail!("an animation needs one palm and link pose per frame");
    }
    let mut b = Builder {
        root: json::Root::default(),
        bin: Vec::new(),
    };
    b.root.asset.generator = Some(format!("vgrasp {}", env!("CARGO_PKG_VERSION")));
    let skin = b.material("skin", [0.91, 0.76, 0.64, 1.0]);

    // (name, mesh, poses) of every body
    let mut bodies: Vec<(String, json::Index<json::Mesh>, Vec<Isometry3<f64>>)> = Vec::new();
    let mut palm = MeshData::default();
    palm.cuboid(anim.hand.palm_half_extents);
    let palm_mesh = b.mesh(&palm, skin, "palm");
    bodies.push(("palm".into(), palm_mesh, anim.palm.clone()));
    for (i, name) in LINK_NAMES.iter().enumerate() {
        let s = anim.hand.links[i];
        let mut m = MeshData::default();
        m.capsule([0.0; 3], s.length, s.radius);
        if i % 3 == 2 {
            m.capsule([0.0, s.length, 0.0], 0.0, anim.hand.tip_radius);
        }
        let mesh = b.mesh(&m, skin, name);
        bodies.push((
            name.to_string(),
            mesh,
            anim.links.iter().map(|l| l[i]).collect(),
        ));
    }
    if let Some((shape, poses)) = &anim.object {
        if poses.len() != n {
            bail!("an animation needs one object pose per frame");
        }
        let mut m = MeshData::default();
        let h = shape.half_extents;
        match (shape.kind, &shape.mesh) {
            // the file's surface, not its collision hulls
            (ObjectKind::Mesh, Some(mesh)) => m.surface(&mesh.surface, shape.lambda),
            (ObjectKind::Sphere | ObjectKind::Mesh, _) => m.capsule([0.0, 0.0, 0.0], 0.0, h[0]),
            (ObjectKind::Cube, _) => m.cuboid(h),
            (ObjectKind::Cylinder, _) => m.cylinder(h[0], h[1]),
        }
        let material = b.material("object", [0.45, 0.55, 0.75, 1.0]);
        let mesh = b.mesh(&m, material, "object");
        bodies.push(("object".into(), mesh, poses.clone()));
    }

    let times: Vec<[f32; 1]> = anim.times.iter().map(|&t| [t as f32]).collect();
    let (t0, t1) = (times[0][0], times[n - 1][0]);
    let input = b.accessor(
        &f32_bytes(&times),
        None,
        n,
        json::accessor::ComponentType::F32,
        json::accessor::Type::Scalar,
        Some((vec![t0], vec![t1])),
        "time",
    );
    let mut nodes = Vec::new();
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    for (name, mesh, poses) in &bodies {
        let node = b.root.push(json::Node {
            mesh: Some(*mesh),
            name: Some(name.clone()),
            translation: Some(translation(&poses[0])),
            rotation: Some(json::scene::UnitQuaternion(rotation(&poses[0].rotation))),
            ..Default::default()
        });
        nodes.push(node);
        if name == "object" && !moves(poses) {
            continue;
        }
        let tr: Vec<[f32; 3]> = poses.iter().map(translation).collect();
        let tr = b.vec3s(&tr, None, false, &format!("{name}/translation"));
        let rot = rotations(poses);
        let rot = b.accessor(
            &f32_bytes(&rot),
            None,
            n,
            json::accessor::ComponentType::F32,
            json::accessor::Type::Vec4,
            None,
            &format!("{name}/rotation"),
        );
        for (output, path) in [
            (tr, json::animation::Property::Translation),
            (rot, json::animation::Property::Rotation),
        ] {
            samplers.push(json::animation::Sampler {
                extensions: None,
                extras: Default::default(),
                input,
                interpolation: Valid(json::animation::Interpolation::Linear),
                output,
            });
            channels.push(json::animation::Channel {
                sampler: json::Index::new(samplers.len() as u32 - 1),
                target: json::animation::Target {
                    extensions: None,
                    extras: Default::default(),
                    node,
                    path: Valid(path),
                },
                extensions: None,
                extras: Default::default(),
            });
        }
    }
    // Z up (the simulation) to Y up (glTF): -90° about X
    let up = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
    let world = b.root.push(json::Node {
        name: Some("world".into()),
        rotation: Some(json::scene::UnitQuaternion(rotation(&up))),
        children: Some(nodes),
        ..Default::default()
    });
    let scene = b.root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: Some("vgrasp".into()),
        nodes: vec![world],
    });
    b.root.scene = Some(scene);
    b.root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some(
            if anim.object.is_some() {
                "episode"
            } else {
                "reference"
            }
            .into(),
        ),
        samplers,
    });
    while !b.bin.len().is_multiple_of(4) {
        b.bin.push(0);
    }
    b.root.push(json::Buffer {
        byte_length: USize64::from(b.bin.len()),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    let text = json::serialize::to_vec(&b.root).context("glTF: cannot serialise the document")?;
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            // recomputed by the writer
            length: 0,
        },
        json: Cow::Owned(text),
        bin: Some(Cow::Owned(b.bin)),
    };
    glb.to_vec()
        .context("glTF: cannot write the binary container")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Names of the glTF nodes [`hand_glb`] writes, root first (the object's only with an
    /// object).
    fn glb_node_names() -> Vec<&'static str> {
        let mut v = vec!["world", "palm"];
        v.extend(LINK_NAMES);
        v.push("object");
        v
    }

    fn animation(frames: usize, with_object: bool) -> HandAnimation {
        let spec = HandSpec::default();
        let motion = Motion::new(
            30.0,
            (0..frames)
                .map(|t| std::array::from_fn(|j| (t * 3 + j) as f64))
                .collect(),
        )
        .unwrap();
        let mut a = HandAnimation::from_motion(&motion, &spec, Isometry3::identity()).unwrap();
        if with_object {
            let shape = ObjectShape {
                kind: ObjectKind::Cylinder,
                lambda: 1.0,
                size: 0.05,
                half_extents: [0.025, 0.0375, 0.025],
                mesh: None,
            };
            let poses = (0..frames)
                .map(|t| Isometry3::translation(0.0, 0.0, 0.001 * t as f64))
                .collect();
            a.object = Some((shape, poses));
        }
        a
    }

    #[test]
    fn glb_is_valid_and_complete() {
        let bytes = hand_glb(&animation(7, true)).unwrap();
        assert_eq!(&bytes[..4], b"glTF");
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        assert_eq!(total, bytes.len());
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        assert_eq!(json_len % 4, 0);
        assert_eq!(&bytes[16..20], b"JSON");
        let bin_at = 20 + json_len;
        let bin_len = u32::from_le_bytes(bytes[bin_at..bin_at + 4].try_into().unwrap()) as usize;
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(bin_at + 8 + bin_len, bytes.len());
        let g = gltf::Gltf::from_slice(&bytes).expect("valid glTF");
        assert_eq!(g.buffers().next().unwrap().length(), bin_len);
        let names: Vec<_> = g.nodes().map(|n| n.name().unwrap().to_string()).collect();
        for want in glb_node_names() {
            assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
        }
        let anim = g.animations().next().unwrap();
        // palm + 15 links + a moving object, two channels each
        assert_eq!(anim.channels().count(), 2 * 17);
        for m in g.meshes() {
            for p in m.primitives() {
                let pos = p.get(&gltf::Semantic::Positions).unwrap();
                assert!(pos.min().is_some() && pos.max().is_some());
            }
        }
    }

    #[test]
    fn a_still_object_is_not_animated() {
        let mut a = animation(3, true);
        if let Some((_, poses)) = &mut a.object {
            poses.iter_mut().for_each(|p| *p = Isometry3::identity());
        }
        let g = gltf::Gltf::from_slice(&hand_glb(&a).unwrap()).unwrap();
        assert_eq!(g.animations().next().unwrap().channels().count(), 2 * 16);
    }

    #[test]
    fn the_skeleton_follows_the_hand() {
        let spec = HandSpec::default();
        let long = vg_hand::Morphology::Long.spec();
        assert!(skeleton_of(&long).lengths[1][0] > skeleton_of(&spec).lengths[1][0]);
        let s = skeleton_of(&spec);
        assert!((s.lengths[1][0] - 100.0 * spec.index.scaled_lengths()[0]).abs() < 1e-9);
    }
}
