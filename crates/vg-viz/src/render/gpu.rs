//! The wgpu side: one device, offscreen multisampled targets, the pipelines, and a frame's
//! draw calls and read-back.

use std::sync::mpsc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use wgpu::util::DeviceExt;

use super::Image;
use super::draw::{Camera, DrawList, Instance, Shape};
use super::mesh::{self, Vertex};

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24PlusStencil8;
const WANTED_SAMPLES: u32 = 4;

/// The uniforms of `shader.wgsl`'s `Globals` (all `vec4`-aligned; see the shader for each).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Globals {
    pub view_proj: [[f32; 4]; 4],
    pub eye: [f32; 4],
    pub key: [f32; 4],
    pub fill: [f32; 4],
    pub shadow: [f32; 4],
    pub ground: [f32; 4],
    pub ground_color: [f32; 4],
    pub backdrop: [f32; 4],
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

/// Render targets of one size.
struct Targets {
    width: u32,
    height: u32,
    msaa: Option<wgpu::TextureView>,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    depth: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

struct Pipelines {
    ground: wgpu::RenderPipeline,
    shadow: wgpu::RenderPipeline,
    opaque: wgpu::RenderPipeline,
    ghost_front: wgpu::RenderPipeline,
    ghost_hidden: wgpu::RenderPipeline,
    marker: wgpu::RenderPipeline,
}

/// An offscreen renderer: one wgpu device reused for every frame (create it once per GIF, not
/// once per frame).
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    max_size: u32,
    samples: u32,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    pipelines: Pipelines,
    meshes: [GpuMesh; Shape::COUNT - 1],
    /// [`Shape::Object`]'s mesh: the file's sha256 and whether it is the hulls, and the upload.
    object: Option<((String, bool), GpuMesh)>,
    instances: wgpu::Buffer,
    instance_capacity: u64,
    targets: Option<Targets>,
}

/// An adapter: a hardware one if there is one, else a software one (llvmpipe, WARP). Vulkan
/// (Metal, DX12) first; GL only when those have none, since probing EGL on a machine without a
/// display logs errors. `WGPU_BACKEND` (e.g. `gl`) picks the backends instead.
fn adapter() -> Result<(wgpu::Instance, wgpu::Adapter)> {
    let opts = |fallback| wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: fallback,
        compatible_surface: None,
        apply_limit_buckets: false,
    };
    let tries = match wgpu::Backends::from_env() {
        Some(b) => vec![b],
        None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL],
    };
    for backends in tries {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        for fallback in [false, true] {
            if let Ok(a) = pollster::block_on(instance.request_adapter(&opts(fallback))) {
                return Ok((instance, a));
            }
        }
        let mut all = pollster::block_on(instance.enumerate_adapters(backends));
        if !all.is_empty() {
            let a = all.swap_remove(0);
            return Ok((instance, a));
        }
    }
    bail!(
        "no Vulkan/GL adapter for rendering: install mesa-vulkan-drivers libvulkan1 \
         (Debian; llvmpipe renders on the CPU), or a GPU driver"
    )
}

impl Renderer {
    /// Opens a device (a GPU if there is one, else llvmpipe on the CPU) and builds the
    /// pipelines. Fails with what to install when no Vulkan or GL adapter is found.
    pub fn new() -> Result<Renderer> {
        let (_instance, adapter) = adapter()?;
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        log::info!("render adapter: {name}");
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("vgrasp render"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .with_context(|| format!("cannot open the render device on {name}"))?;
        let multisampled = |f: wgpu::TextureFormat| {
            adapter
                .get_texture_format_features(f)
                .flags
                .sample_count_supported(WANTED_SAMPLES)
        };
        let samples = if multisampled(COLOR_FORMAT) && multisampled(DEPTH_FORMAT) {
            WANTED_SAMPLES
        } else {
            1
        };

        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shader.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let pipelines = Pipelines::new(&device, &shader, &layout, samples);
        let upload = |m: mesh::Mesh| upload(&device, m);
        // in Shape order
        let meshes = [
            upload(mesh::sphere(16, 24)),
            upload(mesh::capsule(12, 20)),
            upload(mesh::cube()),
            upload(mesh::cylinder(40)),
            upload(mesh::quad()),
        ];
        let instance_capacity = 256;
        let instances = Self::instance_buffer(&device, instance_capacity);
        Ok(Renderer {
            device,
            queue,
            adapter: name,
            max_size: limits.max_texture_dimension_2d,
            samples,
            globals,
            bind_group,
            pipelines,
            meshes,
            object: None,
            instances,
            instance_capacity,
            targets: None,
        })
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 19.1.7, 256 bits) (Vulkan, Cpu)`.
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Samples per pixel (4 with multisampling, 1 where the adapter lacks it).
    pub fn samples(&self) -> u32 {
        self.samples
    }

    fn instance_buffer(device: &wgpu::Device, n: u64) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: n * std::mem::size_of::<Instance>() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    fn targets(&mut self, width: u32, height: u32) -> Result<&Targets> {
        if width == 0 || height == 0 || width > self.max_size || height > self.max_size {
            bail!(
                "image size {width}x{height}: each side must be 1 to {} pixels on {}",
                self.max_size,
                self.adapter
            );
        }
        if self
            .targets
            .as_ref()
            .is_none_or(|t| (t.width, t.height) != (width, height))
        {
            self.targets = Some(Targets::new(&self.device, width, height, self.samples));
        }
        Ok(self.targets.as_ref().expect("just made"))
    }

    /// Draws `list` as seen by `camera` into a `width` × `height` image (sRGB RGBA).
    pub(super) fn draw(
        &mut self,
        list: &DrawList,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Image> {
        let started = Instant::now();
        self.targets(width, height)?;
        if let Some(m) = &list.object_mesh {
            let key = (m.sha256.clone(), list.show_hulls);
            if self.object.as_ref().is_none_or(|(k, _)| *k != key) {
                let surface = if list.show_hulls {
                    mesh::object_hulls(m)
                } else {
                    mesh::object_surface(m)
                };
                self.object = Some((key, upload(&self.device, surface)));
            }
        }
        let all = list.instances();
        if all.len() as u64 > self.instance_capacity {
            self.instance_capacity = (all.len() as u64).next_power_of_two();
            self.instances = Self::instance_buffer(&self.device, self.instance_capacity);
        }
        if !all.is_empty() {
            self.queue
                .write_buffer(&self.instances, 0, bytemuck::cast_slice(&all));
        }
        let globals = camera.globals(width as f32 / height as f32);
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        let t = self.targets.as_ref().expect("made above");
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            let bg = camera.backdrop_rgb();
            let (view, resolve_target) = match &t.msaa {
                Some(m) => (m, Some(&t.resolve_view)),
                None => (&t.resolve_view, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: f64::from(bg[0]),
                            g: f64::from(bg[1]),
                            b: f64::from(bg[2]),
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0),
                        store: wgpu::StoreOp::Discard,
                    }),
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(1, self.instances.slice(..));
            pass.set_stencil_reference(0);
            let p = &self.pipelines;
            let layers: [(&wgpu::RenderPipeline, super::draw::Layer); 6] = {
                use super::draw::Layer as L;
                [
                    (&p.ground, L::Ground),
                    (&p.shadow, L::Opaque),
                    (&p.opaque, L::Opaque),
                    (&p.ghost_front, L::GhostFront),
                    (&p.ghost_hidden, L::GhostHidden),
                    (&p.marker, L::Marker),
                ]
            };
            for (pipeline, layer) in layers {
                let batches = list.batches(layer);
                if batches.iter().all(|(_, r)| r.is_empty()) {
                    continue;
                }
                pass.set_pipeline(pipeline);
                for (shape, range) in batches {
                    if range.is_empty() {
                        continue;
                    }
                    let m = match shape {
                        Shape::Object => match &self.object {
                            Some((_, m)) => m,
                            None => continue,
                        },
                        _ => &self.meshes[shape as usize],
                    };
                    pass.set_vertex_buffer(0, m.vertices.slice(..));
                    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..m.count, 0, range.start as u32..range.end as u32);
                }
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_row),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let slice = t.readback.slice(..);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("waiting for the render device")?;
        rx.recv()
            .context("the render device went away")?
            .context("cannot read the rendered image back")?;
        let mut rgba = Vec::with_capacity((width * height * 4) as usize);
        {
            let data = slice
                .get_mapped_range()
                .context("cannot read the rendered image back")?;
            for row in data.chunks(t.padded_row as usize).take(height as usize) {
                rgba.extend_from_slice(&row[..(width * 4) as usize]);
            }
        }
        t.readback.unmap();
        log::debug!(
            "rendered {width}x{height} in {:.1} ms",
            1e3 * started.elapsed().as_secs_f64()
        );
        Ok(Image {
            width,
            height,
            rgba,
        })
    }
}

impl Targets {
    fn new(device: &wgpu::Device, width: u32, height: u32, samples: u32) -> Targets {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let resolve = texture(
            "resolve",
            COLOR_FORMAT,
            1,
            attach | wgpu::TextureUsages::COPY_SRC,
        );
        let msaa = (samples > 1).then(|| {
            texture("msaa", COLOR_FORMAT, samples, attach)
                .create_view(&wgpu::TextureViewDescriptor::default())
        });
        let depth = texture("depth", DEPTH_FORMAT, samples, attach)
            .create_view(&wgpu::TextureViewDescriptor::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (width * 4).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Targets {
            width,
            height,
            msaa,
            resolve_view: resolve.create_view(&wgpu::TextureViewDescriptor::default()),
            resolve,
            depth,
            readback,
            padded_row,
        }
    }
}

impl Pipelines {
    fn new(
        device: &wgpu::Device,
        shader: &wgpu::ShaderModule,
        globals: &wgpu::BindGroupLayout,
        samples: u32,
    ) -> Pipelines {
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(globals)],
            immediate_size: 0,
        });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32];
        let instance_attrs = wgpu::vertex_attr_array![
            3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4,
            7 => Float32x4, 8 => Float32x4
        ];
        let buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attrs,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attrs,
            }),
        ];
        // Each pixel of the reference hand is blended once (the first fragment to reach it),
        // so its overlapping capsules do not darken where they meet.
        let once = wgpu::StencilFaceState {
            compare: wgpu::CompareFunction::Equal,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::IncrementClamp,
        };
        let make = |label: &str,
                    vs: &str,
                    fs: &str,
                    cull: Option<wgpu::Face>,
                    depth_write: bool,
                    depth_compare: wgpu::CompareFunction,
                    stencil: Option<wgpu::StencilFaceState>,
                    blend: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(depth_compare),
                    stencil: match stencil {
                        Some(s) => wgpu::StencilState {
                            front: s,
                            back: s,
                            read_mask: 0xff,
                            write_mask: 0xff,
                        },
                        None => wgpu::StencilState::default(),
                    },
                    bias: wgpu::DepthBiasState::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        use wgpu::CompareFunction as C;
        let back = Some(wgpu::Face::Back);
        Pipelines {
            ground: make(
                "ground",
                "vs_main",
                "fs_ground",
                None,
                true,
                C::Less,
                None,
                false,
            ),
            // on the ground, drawn right after it: no depth test needed
            shadow: make(
                "shadow",
                "vs_shadow",
                "fs_shadow",
                None,
                false,
                C::Always,
                None,
                false,
            ),
            opaque: make(
                "opaque",
                "vs_main",
                "fs_lit",
                back,
                true,
                C::Less,
                None,
                false,
            ),
            ghost_front: make(
                "ghost",
                "vs_main",
                "fs_lit",
                back,
                false,
                C::LessEqual,
                Some(once),
                true,
            ),
            ghost_hidden: make(
                "ghost x-ray",
                "vs_main",
                "fs_lit",
                back,
                false,
                C::Greater,
                Some(once),
                true,
            ),
            // markers show through everything
            marker: make(
                "marker",
                "vs_main",
                "fs_marker",
                back,
                false,
                C::Always,
                None,
                false,
            ),
        }
    }
}

fn upload(device: &wgpu::Device, m: mesh::Mesh) -> GpuMesh {
    GpuMesh {
        vertices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertices"),
            contents: bytemuck::cast_slice(&m.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: bytemuck::cast_slice(&m.indices),
            usage: wgpu::BufferUsages::INDEX,
        }),
        count: m.indices.len() as u32,
    }
}
