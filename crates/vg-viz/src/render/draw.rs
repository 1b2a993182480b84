//! What to draw: a [`SceneState`] turned into instances of the unit meshes, and the camera that
//! frames it.

use std::ops::Range;

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};
use vg_env::{ObjectKind, SceneState};

use super::View;

/// The unit meshes, in the renderer's mesh table order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Radius 1.
    Sphere = 0,
    /// Radius 1, stretched along `+Y` by the instance's length.
    Capsule = 1,
    /// Corners at ±1.
    Cube = 2,
    /// Radius 1 along `Y` from −1 to 1.
    Cylinder = 3,
    /// The ground square.
    Quad = 4,
    /// The scene's mesh object at λ = 1 in its own frame (its [`DrawList::object_mesh`]).
    Object = 5,
}

impl Shape {
    /// How many shapes there are.
    pub const COUNT: usize = 6;
    const ALL: [Shape; Shape::COUNT] = [
        Shape::Sphere,
        Shape::Capsule,
        Shape::Cube,
        Shape::Cylinder,
        Shape::Quad,
        Shape::Object,
    ];
}

/// Draw passes, in drawing order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layer {
    /// The ground.
    Ground = 0,
    /// The simulated hand and the object (these also cast the shadows).
    Opaque = 1,
    /// The reference hand where nothing hides it.
    GhostFront = 2,
    /// The reference hand where the hand or the object hides it, fainter.
    GhostHidden = 3,
    /// The centre-of-mass and centroid markers, over everything.
    Marker = 4,
}

const LAYERS: usize = 5;

/// One instance of a unit mesh: a rigid frame, a per-axis scale, a stretch length and a colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Instance {
    /// Rotation columns and translation, column-major.
    model: [[f32; 4]; 4],
    /// Scale along the mesh's X, Y, Z; `w`: the stretch length along `+Y`, m.
    scale: [f32; 4],
    /// Linear RGBA.
    color: [f32; 4],
}

impl Instance {
    fn new(frame: &Isometry3<f64>, scale: [f64; 3], stretch: f64, color: [f32; 4]) -> Instance {
        let m: Matrix4<f32> = frame.to_homogeneous().cast();
        Instance {
            model: m.into(),
            scale: [
                scale[0] as f32,
                scale[1] as f32,
                scale[2] as f32,
                stretch as f32,
            ],
            color,
        }
    }

    fn at(p: &Point3<f64>, radius: f64, color: [f32; 4]) -> Instance {
        Instance::new(
            &Isometry3::translation(p.x, p.y, p.z),
            [radius; 3],
            0.0,
            color,
        )
    }
}

/// The instances of one frame, grouped by layer and shape.
#[derive(Debug, Default)]
pub struct DrawList {
    groups: [[Vec<Instance>; Shape::COUNT]; LAYERS],
    /// The mesh [`Shape::Object`] draws, when the object is a mesh.
    pub object_mesh: Option<std::sync::Arc<vg_mesh::ObjectMesh>>,
    /// [`Shape::Object`] draws the mesh's collision hulls instead of its surface.
    pub show_hulls: bool,
}

impl DrawList {
    fn push(&mut self, layer: Layer, shape: Shape, i: Instance) {
        self.groups[layer as usize][shape as usize].push(i);
    }

    /// Every instance, layer by layer and shape by shape (the order of [`DrawList::batches`]).
    pub fn instances(&self) -> Vec<Instance> {
        self.groups.iter().flatten().flatten().copied().collect()
    }

    /// The instance ranges of `layer`, one per shape, into [`DrawList::instances`].
    pub fn batches(&self, layer: Layer) -> Vec<(Shape, Range<usize>)> {
        let mut start: usize = self.groups[..layer as usize]
            .iter()
            .flatten()
            .map(Vec::len)
            .sum();
        Shape::ALL
            .iter()
            .map(|&s| {
                let n = self.groups[layer as usize][s as usize].len();
                start += n;
                (s, start - n..start)
            })
            .collect()
    }
}

/// sRGB (0..1) to linear.
fn srgb(c: [f32; 3], alpha: f32) -> [f32; 4] {
    let lin = |v: f32| {
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    [lin(c[0]), lin(c[1]), lin(c[2]), alpha]
}

/// The palette (sRGB).
const HAND: [f32; 3] = [0.93, 0.92, 0.90];
const OBJECT: [f32; 3] = [0.56, 0.72, 0.86];
const REFERENCE: [f32; 3] = [0.92, 0.16, 0.12];
const CENTROID: [f32; 3] = [0.10, 0.36, 1.00];
const COM: [f32; 3] = [1.00, 0.12, 0.10];
const GROUND: [f32; 3] = [0.80, 0.80, 0.78];
const BACKDROP: [f32; 3] = [0.94, 0.95, 0.97];
/// Opacity of the reference hand where it is seen directly and where it is hidden.
const GHOST_ALPHA: [f32; 2] = [0.55, 0.22];
/// The reference hand's radii relative to the simulated one's (slimmer, so the two do not
/// fight where they coincide).
const GHOST_RADIUS: f64 = 0.8;

/// The end of a phalanx: `length` along its frame's `+Y`.
fn bone_end(frame: &Isometry3<f64>, length: f64) -> Point3<f64> {
    frame * Point3::new(0.0, length, 0.0)
}

impl DrawList {
    /// The draw list of `scene` seen by `camera`; `reference` adds the reference hand.
    pub fn of(scene: &SceneState, camera: &Camera, reference: bool) -> DrawList {
        let mut d = DrawList::default();
        let h = &scene.hand;
        let hand = srgb(HAND, 1.0);
        d.push(
            Layer::Ground,
            Shape::Quad,
            Instance::new(
                &Isometry3::translation(
                    f64::from(camera.ground_centre[0]),
                    f64::from(camera.ground_centre[1]),
                    f64::from(camera.ground_z),
                ),
                [
                    f64::from(camera.ground_radius),
                    f64::from(camera.ground_radius),
                    1.0,
                ],
                0.0,
                srgb(GROUND, 1.0),
            ),
        );
        d.push(
            Layer::Opaque,
            Shape::Cube,
            Instance::new(&scene.palm, h.palm_half_extents, 0.0, hand),
        );
        for (frame, shape) in scene.links.iter().zip(&h.links) {
            d.push(
                Layer::Opaque,
                Shape::Capsule,
                Instance::new(frame, [shape.radius; 3], shape.length, hand),
            );
        }
        for tip in &scene.tips {
            d.push(
                Layer::Opaque,
                Shape::Sphere,
                Instance::at(tip, h.tip_radius, hand),
            );
        }
        let o = &scene.object;
        let object = srgb(OBJECT, 1.0);
        let (shape, scale) = match (o.kind, &o.mesh) {
            (ObjectKind::Mesh, Some(m)) => {
                d.object_mesh = Some(m.clone());
                (Shape::Object, [o.lambda; 3])
            }
            (ObjectKind::Sphere | ObjectKind::Mesh, _) => (Shape::Sphere, o.half_extents),
            (ObjectKind::Cube, _) => (Shape::Cube, o.half_extents),
            (ObjectKind::Cylinder, _) => (Shape::Cylinder, o.half_extents),
        };
        d.push(
            Layer::Opaque,
            shape,
            Instance::new(&scene.object_pose, scale, 0.0, object),
        );
        if reference {
            for (layer, alpha) in [Layer::GhostFront, Layer::GhostHidden]
                .into_iter()
                .zip(GHOST_ALPHA)
            {
                let c = srgb(REFERENCE, alpha);
                for (i, (frame, shape)) in scene.reference_links.iter().zip(&h.links).enumerate() {
                    let r = GHOST_RADIUS * shape.radius;
                    d.push(
                        layer,
                        Shape::Capsule,
                        Instance::new(frame, [r; 3], shape.length, c),
                    );
                    if i % 3 == 2 {
                        let tip = bone_end(frame, shape.length);
                        d.push(
                            layer,
                            Shape::Sphere,
                            Instance::at(&tip, GHOST_RADIUS * h.tip_radius, c),
                        );
                    }
                }
            }
        }
        // the centroid drawn last and smaller, so it still shows where the two coincide
        let r = f64::from(camera.marker_radius);
        for (p, c, k) in [
            (scene.object_com(), COM, 1.0),
            (scene.tip_centroid, CENTROID, 0.7),
        ] {
            d.push(
                Layer::Marker,
                Shape::Sphere,
                Instance::at(&p, k * r, srgb(c, 1.0)),
            );
        }
        d
    }
}

/// A bounding sphere grown point by point (centre from the box, radius from the points).
#[derive(Default)]
struct Bounds {
    points: Vec<(Point3<f64>, f64)>,
}

impl Bounds {
    fn add(&mut self, p: Point3<f64>, r: f64) {
        self.points.push((p, r));
    }

    fn scene(&mut self, s: &SceneState, reference: bool) {
        let h = &s.hand;
        let e = h.palm_half_extents;
        for i in 0..8 {
            let sign = |b: usize| if i & (1 << b) != 0 { 1.0 } else { -1.0 };
            self.add(
                s.palm * Point3::new(sign(0) * e[0], sign(1) * e[1], sign(2) * e[2]),
                0.0,
            );
        }
        let mut hand = |links: &[Isometry3<f64>]| {
            for (f, l) in links.iter().zip(&h.links) {
                self.add(f * Point3::origin(), l.radius);
                self.add(bone_end(f, l.length), l.radius.max(h.tip_radius));
            }
        };
        hand(&s.links);
        if reference {
            hand(&s.reference_links);
        }
        let he = Vector3::from(s.object.half_extents);
        self.add(s.object_com(), he.norm());
    }

    /// Lowest point, the box centre and the radius around it.
    fn sphere(&self) -> (f64, Point3<f64>, f64) {
        if self.points.is_empty() {
            return (0.0, Point3::origin(), 0.1);
        }
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for (p, r) in &self.points {
            lo = lo.inf(&(p.coords - Vector3::repeat(*r)));
            hi = hi.sup(&(p.coords + Vector3::repeat(*r)));
        }
        let c = Point3::from(0.5 * (lo + hi));
        let radius = self
            .points
            .iter()
            .map(|(p, r)| (p - c).norm() + r)
            .fold(1e-3, f64::max);
        (lo.z, c, radius)
    }
}

/// A camera framing a scene, with the ground and light placed for it. World frame (`Z` up),
/// metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Camera position.
    pub eye: Point3<f32>,
    /// The point looked at.
    pub target: Point3<f32>,
    /// The image's up direction.
    pub up: Vector3<f32>,
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Near clip distance.
    pub near: f32,
    /// Far clip distance.
    pub far: f32,
    /// The ground's height.
    pub ground_z: f32,
    /// The ground's centre (under the scene), x and y.
    pub ground_centre: [f32; 2],
    /// Where the ground has faded into the backdrop, from its centre.
    pub ground_radius: f32,
    /// Radius of the centroid and centre-of-mass markers.
    pub marker_radius: f32,
}

/// Vertical field of view, degrees.
const FOV_Y_DEG: f32 = 30.0;
/// How much of the image's narrower half-extent the scene spans.
const FILL: f64 = 0.86;

impl Camera {
    /// A camera for `view` that keeps every frame of `scenes` in a `width` × `height` image (one
    /// camera for a whole episode, so a GIF does not jitter); `reference` includes the
    /// reference hand in the framing.
    pub fn frame(
        view: View,
        scenes: &[SceneState],
        width: u32,
        height: u32,
        reference: bool,
    ) -> Camera {
        let mut b = Bounds::default();
        for s in scenes {
            b.scene(s, reference);
        }
        let (low, c, r) = b.sphere();
        // the hand's own directions, flattened onto the ground: along the fingers and toward
        // the thumb (the palm is fixed, so the first frame's serve for all)
        let flat = |v: Vector3<f64>, fallback: Vector3<f64>| {
            let h = Vector3::new(v.x, v.y, 0.0);
            if h.norm() > 1e-6 {
                h.normalize()
            } else {
                fallback
            }
        };
        let palm = scenes.first().map_or_else(Isometry3::identity, |s| s.palm);
        let fingers = flat(palm.rotation * Vector3::y(), Vector3::y());
        let thumb = flat(palm.rotation * Vector3::x(), Vector3::x());
        let (azimuth, elevation) = match view {
            View::ThreeQuarter => (40.0f64, 20.0f64),
            View::Front => (0.0, 8.0),
            View::Side => (90.0, 8.0),
            View::Top => (0.0, 90.0),
        };
        let (az, el) = (azimuth.to_radians(), elevation.to_radians());
        // from the target toward the eye: azimuth from the fingertips toward the thumb
        let horizontal = az.cos() * fingers + az.sin() * thumb;
        let dir = (el.cos() * horizontal + el.sin() * Vector3::z()).normalize();
        // seen from above, the fingers point up the image
        let up: Vector3<f64> = if view == View::Top {
            fingers
        } else {
            Vector3::z()
        };
        let right = up.cross(&dir).normalize();
        let up_c = dir.cross(&right);
        let aspect = f64::from(width) / f64::from(height.max(1));
        let half_y = f64::from(FOV_Y_DEG).to_radians() / 2.0;
        let (ty, tx) = (half_y.tan(), aspect * half_y.tan());
        // start from the bounding sphere, then centre the projected points and fit them to
        // the narrower side with a margin
        let mut target = c;
        let mut dist = 1.1 * r / (tx.min(ty).atan()).sin();
        for _ in 0..6 {
            let eye = target + dist * dir;
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for (p, pr) in &b.points {
                let v = p - eye;
                let depth = (-v.dot(&dir)).max(1e-3);
                let sx = [v.dot(&right) - pr, v.dot(&right) + pr].map(|x| x / (depth * tx));
                let sy = [v.dot(&up_c) - pr, v.dot(&up_c) + pr].map(|y| y / (depth * ty));
                lo = [lo[0].min(sx[0]), lo[1].min(sy[0])];
                hi = [hi[0].max(sx[1]), hi[1].max(sy[1])];
            }
            let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
            let extent = (0.5 * (hi[0] - lo[0])).max(0.5 * (hi[1] - lo[1]));
            target += right * (centre[0] * dist * tx) + up_c * (centre[1] * dist * ty);
            dist *= (extent / FILL).clamp(0.5, 2.0);
        }
        let eye = target + dist * dir;
        let ground_z = low - 0.12 * r;
        let px = 2.0 * dist * ty / f64::from(height.max(1));
        Camera {
            eye: eye.cast(),
            target: target.cast(),
            up: up.cast(),
            fov_y: FOV_Y_DEG.to_radians(),
            near: (dist - 2.0 * r).max(0.02 * dist) as f32,
            far: (dist + 12.0 * r) as f32,
            ground_z: ground_z as f32,
            ground_centre: [c.x as f32, c.y as f32],
            ground_radius: (6.0 * r) as f32,
            // about 1/55 of the image height, at least 3.5 pixels
            marker_radius: (px * (f64::from(height) / 55.0).max(3.5)) as f32,
        }
    }

    /// View-projection matrix (right-handed, depth 0..1).
    fn view_proj(&self, aspect: f32) -> Matrix4<f32> {
        let view = Matrix4::look_at_rh(&self.eye, &self.target, &self.up);
        let f = 1.0 / (self.fov_y / 2.0).tan();
        let (n, fa) = (self.near, self.far);
        #[rustfmt::skip]
        let proj = Matrix4::new(
            f / aspect, 0.0, 0.0, 0.0,
            0.0, f, 0.0, 0.0,
            0.0, 0.0, fa / (n - fa), n * fa / (n - fa),
            0.0, 0.0, -1.0, 0.0,
        );
        proj * view
    }

    /// The lights, in the camera's frame: the key from above, behind and left of the camera,
    /// a weaker fill from the right, and the shadows' light: the key made steeper, so shadows
    /// fall near what casts them.
    fn lights(&self) -> (Vector3<f32>, Vector3<f32>, Vector3<f32>) {
        let back = (self.eye - self.target).normalize();
        let right = self.up.cross(&back).normalize();
        let up = back.cross(&right);
        let mut key = -0.45 * right + 0.9 * up + 0.55 * back;
        // keep the key above the ground so it casts shadows onto it
        key.z = key.z.max(0.35);
        let key = key.normalize();
        let shadow = (key + Vector3::new(0.0, 0.0, 1.5)).normalize();
        (
            key,
            (0.8 * right + 0.1 * up + 0.5 * back).normalize(),
            shadow,
        )
    }

    /// The backdrop colour (linear RGB).
    pub(super) fn backdrop_rgb(&self) -> [f32; 3] {
        let c = srgb(BACKDROP, 1.0);
        [c[0], c[1], c[2]]
    }

    /// The shader's uniforms.
    pub(super) fn globals(&self, aspect: f32) -> super::gpu::Globals {
        let (key, fill, shadow) = self.lights();
        let g = srgb(GROUND, 1.0);
        let b = self.backdrop_rgb();
        super::gpu::Globals {
            view_proj: self.view_proj(aspect).into(),
            eye: [self.eye.x, self.eye.y, self.eye.z, 1.0],
            key: [key.x, key.y, key.z, 0.85],
            fill: [fill.x, fill.y, fill.z, 0.3],
            shadow: [shadow.x, shadow.y, shadow.z, 0.0],
            ground: [
                self.ground_z,
                self.ground_radius,
                self.ground_centre[0],
                self.ground_centre[1],
            ],
            // 1 cm grid
            ground_color: [g[0], g[1], g[2], 0.01],
            backdrop: [b[0], b[1], b[2], 0.32],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vg_env::{EnvConfig, GraspEnv};

    fn scenes() -> Vec<SceneState> {
        let reference = vg_filter::synth::keyframed(vg_filter::synth::GraspKind::Sphere, 30.0, 3.0);
        let mut env = GraspEnv::new(
            EnvConfig::default(),
            vg_hand::HandSpec::default(),
            &reference,
        )
        .unwrap();
        env.set_object(ObjectKind::Cylinder, 0.75).unwrap();
        env.reset(Some(0));
        vec![env.scene_state().unwrap()]
    }

    #[test]
    fn every_view_keeps_the_whole_scene_in_the_image() {
        let s = scenes();
        for view in [View::ThreeQuarter, View::Front, View::Side, View::Top] {
            for (w, h) in [(640, 480), (160, 120), (300, 600)] {
                let cam = Camera::frame(view, &s, w, h, true);
                let vp: Matrix4<f64> = cam.view_proj(w as f32 / h as f32).cast();
                let mut b = Bounds::default();
                b.scene(&s[0], true);
                let mut most = 0.0f64;
                for (p, r) in &b.points {
                    for d in [
                        Vector3::zeros(),
                        Vector3::x(),
                        -Vector3::x(),
                        Vector3::y(),
                        -Vector3::y(),
                        Vector3::z(),
                        -Vector3::z(),
                    ] {
                        let v: Vector3<f64> = p.coords + *r * d;
                        let q = vp * v.push(1.0);
                        let ndc = q.xyz() / q.w;
                        assert!(
                            q.w > 0.0 && (0.0..=1.0).contains(&ndc.z),
                            "{view:?}: clipped"
                        );
                        most = most.max(ndc.x.abs()).max(ndc.y.abs());
                    }
                }
                assert!(most <= 1.0, "{view:?} {w}x{h}: out of the image ({most})");
                assert!(most > 0.6, "{view:?} {w}x{h}: the scene is tiny ({most})");
                assert!(
                    cam.ground_z < b.sphere().0 as f32,
                    "the ground is under everything"
                );
            }
        }
    }

    #[test]
    fn batches_cover_the_instances_in_order() {
        let s = scenes();
        let cam = Camera::frame(View::ThreeQuarter, &s, 64, 48, true);
        let list = DrawList::of(&s[0], &cam, true);
        let n = list.instances().len();
        // ground, palm, 15 phalanges, 5 tips, the object; 2 x (15 + 5) ghost; 2 markers
        assert_eq!(n, 1 + 1 + 15 + 5 + 1 + 40 + 2);
        let mut next = 0;
        for layer in [
            Layer::Ground,
            Layer::Opaque,
            Layer::GhostFront,
            Layer::GhostHidden,
            Layer::Marker,
        ] {
            for (_, r) in list.batches(layer) {
                assert_eq!(r.start, next);
                next = r.end;
            }
        }
        assert_eq!(next, n);
        let without = DrawList::of(&s[0], &cam, false).instances().len();
        assert_eq!(without, n - 40);
    }
}
