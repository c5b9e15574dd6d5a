//! The 3D viewport rendered offscreen with wgpu (shaders in `shaders/`): a colour + depth
//! target, anti-aliased by 4× MSAA or a post-process pass (FXAA) or not at all, ending in an
//! `Rgba8Unorm` texture, so the same frame is shown in the window (as an egui image), in
//! kittest, and written to PNG.

pub mod camera;
pub mod scene;

use std::io::Write;
use std::path::Path;

use eframe::egui_wgpu::wgpu;
use wgpu::util::DeviceExt;

pub use camera::OrbitCamera;
pub use scene::Scene;

/// The colour format of rendered frames (what PNG export and egui read).
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// How the viewport's edges are smoothed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Antialiasing {
    /// Hard edges.
    Off,
    /// A full-screen pass after the scene (`shaders/fxaa.wgsl`): one cheap pass, where 4× MSAA
    /// costs several frames' worth on a software GPU (docs/PERFORMANCE.md).
    Fxaa,
    /// 4× multisampling, resolved: the best edges (PNG export's default).
    #[default]
    Msaa4,
}

impl Antialiasing {
    pub const ALL: [Antialiasing; 3] = [Antialiasing::Msaa4, Antialiasing::Fxaa, Antialiasing::Off];

    pub fn label(self) -> &'static str {
        match self {
            Antialiasing::Off => "off",
            Antialiasing::Fxaa => "FXAA",
            Antialiasing::Msaa4 => "4× MSAA",
        }
    }

    fn samples(self) -> u32 {
        if self == Antialiasing::Msaa4 { 4 } else { 1 }
    }
}
/// Floats per instance: a (xyz, radius), b (xyz, radius), colour.
const INSTANCE_FLOATS: usize = 12;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no GPU adapter found (wgpu); on a machine without a GPU install Mesa's software Vulkan driver (mesa-vulkan-drivers)")]
    NoAdapter,
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
    #[error("{path}: {message}")]
    Write { path: String, message: String },
    #[error("image size {0}×{1} is outside 16…8192")]
    Size(u32, u32),
}

/// The GPU side of the viewport. Holds its own pipelines; the device and queue may be shared
/// (with egui in the window).
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    frustum_mesh: (wgpu::Buffer, u32),
    ellipsoid_mesh: (wgpu::Buffer, u32),
    /// (frustum, ellipsoid) × (opaque, translucent).
    pipelines: [[wgpu::RenderPipeline; 2]; 2],
    target: Option<Target>,
    /// Reused instance buffer (grown as needed).
    instances: Option<(wgpu::Buffer, u64)>,
    /// The adapter's name and backend, when this renderer opened it.
    pub adapter: Option<String>,
    antialiasing: Antialiasing,
    fxaa: Option<FxaaPass>,
}

/// The post-process pass of [`Antialiasing::Fxaa`].
struct FxaaPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
}

struct Target {
    size: [u32; 2],
    /// The multisampled colour target (None without multisampling: draw into `resolved`).
    msaa: Option<wgpu::TextureView>,
    /// With FXAA: the scene's own colour target and the pass's bind group reading it (the pass
    /// writes `resolved`).
    fxaa_input: Option<(wgpu::TextureView, wgpu::BindGroup)>,
    depth: wgpu::TextureView,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
}

/// Blocks on a future on this thread (wgpu's native futures and rfd's dialogs; no executor
/// needed).
pub fn block_on<F: std::future::Future>(f: F) -> F::Output {
    use std::task::{Context, Poll, Wake, Waker};
    struct Unpark(std::thread::Thread);
    impl Wake for Unpark {
        fn wake(self: std::sync::Arc<Self>) {
            self.0.unpark();
        }
    }
    let waker = Waker::from(std::sync::Arc::new(Unpark(std::thread::current())));
    let mut cx = Context::from_waker(&waker);
    let mut f = std::pin::pin!(f);
    loop {
        match f.as_mut().poll(&mut cx) {
            Poll::Ready(v) => return v,
            Poll::Pending => std::thread::park(),
        }
    }
}

impl Renderer {
    /// A renderer on its own device: the first adapter wgpu offers (the environment's
    /// `WGPU_BACKEND`/`WGPU_ADAPTER_NAME` respected), for `behave render` and tests.
    pub fn headless() -> Result<Renderer, RenderError> {
        Renderer::headless_with(Antialiasing::default())
    }

    pub fn headless_with(antialiasing: Antialiasing) -> Result<Renderer, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|_| RenderError::NoAdapter)?;
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("behave render"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let info = adapter.get_info();
        Ok(Renderer {
            adapter: Some(format!("{} ({:?})", info.name, info.backend)),
            ..Renderer::with_antialiasing(&device, &queue, antialiasing)
        })
    }

    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Renderer {
        Renderer::with_antialiasing(device, queue, Antialiasing::default())
    }

    pub fn with_antialiasing(device: &wgpu::Device, queue: &wgpu::Queue, antialiasing: Antialiasing) -> Renderer {
        let samples = antialiasing.samples();
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/scene.wgsl").into()),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: 80,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: 16,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        };
        let instance_layout = wgpu::VertexBufferLayout {
            array_stride: (INSTANCE_FLOATS * 4) as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![1 => Float32x4, 2 => Float32x4, 3 => Float32x4],
        };
        let pipeline = |entry: &str, translucent: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout.clone()), Some(instance_layout.clone())],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    // Meshes are closed and wound counter-clockwise seen from outside.
                    cull_mode: Some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(!translucent),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState { count: samples, ..Default::default() },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: Some(if translucent { wgpu::BlendState::ALPHA_BLENDING } else { wgpu::BlendState::REPLACE }),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipelines = [
            [pipeline("vs_frustum", false), pipeline("vs_frustum", true)],
            [pipeline("vs_ellipsoid", false), pipeline("vs_ellipsoid", true)],
        ];
        let mesh = |label: &str, verts: Vec<[f32; 4]>| {
            let bytes: Vec<u8> = verts.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &bytes,
                usage: wgpu::BufferUsages::VERTEX,
            });
            (buffer, verts.len() as u32)
        };
        Renderer {
            device: device.clone(),
            queue: queue.clone(),
            globals,
            bind_group,
            frustum_mesh: mesh("frustum", frustum_mesh(10)),
            ellipsoid_mesh: mesh("ellipsoid", ellipsoid_mesh(10, 6)),
            pipelines,
            target: None,
            instances: None,
            adapter: None,
            antialiasing,
            fxaa: (antialiasing == Antialiasing::Fxaa).then(|| FxaaPass::new(device)),
        }
    }

    pub fn antialiasing(&self) -> Antialiasing {
        self.antialiasing
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// Renders `scene` seen by `camera` into the offscreen target of `size` (pixels) and
    /// returns the resolved colour texture's view. Waits for nothing: the GPU finishes in its
    /// own time (read the frame with [`Self::read_rgba`]).
    pub fn render(&mut self, scene: &Scene, camera: &OrbitCamera, size: [u32; 2]) -> &wgpu::TextureView {
        let size = [size[0].clamp(16, 8192), size[1].clamp(16, 8192)];
        if self.target.as_ref().is_none_or(|t| t.size != size) {
            self.target = Some(Target::new(&self.device, size, self.antialiasing.samples(), self.fxaa.as_ref()));
        }
        let mut g = camera.view_proj(size[0] as f32 / size[1] as f32).to_cols_array().to_vec();
        g.extend(camera.eye().extend(1.0).to_array());
        self.queue.write_buffer(&self.globals, 0, &floats(&g));

        // Instances in four runs: frustums opaque / translucent, ellipsoids opaque / translucent.
        let split = |prims: &[scene::Prim]| -> [Vec<f32>; 2] {
            let mut out = [Vec::new(), Vec::new()];
            for p in prims {
                let run = &mut out[usize::from(p.color[3] < 1.0)];
                run.extend(p.a.to_array());
                run.push(p.ra);
                run.extend(p.b.to_array());
                run.push(p.rb);
                run.extend(p.color);
            }
            out
        };
        let [fo, ft] = split(&scene.frustums);
        let [eo, et] = split(&scene.ellipsoids);
        let runs = [(&fo, 0, 0), (&eo, 1, 0), (&ft, 0, 1), (&et, 1, 1)];
        let total: usize = runs.iter().map(|r| r.0.len()).sum();
        let bytes_needed = (total.max(INSTANCE_FLOATS) * 4) as u64;
        if self.instances.as_ref().is_none_or(|(_, cap)| *cap < bytes_needed) {
            let cap = bytes_needed.next_power_of_two();
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("instances"),
                size: cap,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.instances = Some((buffer, cap));
        }
        let (instances, _) = self.instances.as_ref().expect("allocated above");
        let mut all = Vec::with_capacity(total);
        for r in &runs {
            all.extend_from_slice(r.0);
        }
        if !all.is_empty() {
            self.queue.write_buffer(instances, 0, &floats(&all));
        }

        let target = self.target.as_ref().expect("created above");
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("viewport") });
        {
            let [r, g, b, a] = scene::colors::BACKGROUND;
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("viewport"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target.msaa.as_ref().or(target.fxaa_input.as_ref().map(|(v, _)| v)).unwrap_or(&target.resolved_view),
                    depth_slice: None,
                    resolve_target: target.msaa.as_ref().map(|_| &target.resolved_view),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                        store: if target.msaa.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            let mut offset = 0u64;
            for (data, shape, blend) in runs {
                let n = (data.len() / INSTANCE_FLOATS) as u32;
                let bytes = (data.len() * 4) as u64;
                if n > 0 {
                    let (mesh, verts) = if shape == 0 { &self.frustum_mesh } else { &self.ellipsoid_mesh };
                    pass.set_pipeline(&self.pipelines[shape][blend]);
                    pass.set_vertex_buffer(0, mesh.slice(..));
                    pass.set_vertex_buffer(1, instances.slice(offset..offset + bytes));
                    pass.draw(0..*verts, 0..n);
                }
                offset += bytes;
            }
        }
        if let (Some(fxaa), Some((_, input))) = (&self.fxaa, &target.fxaa_input) {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("fxaa"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target.resolved_view,
                    depth_slice: None,
                    resolve_target: None,
                    // Every pixel is written by the full-screen triangle.
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&fxaa.pipeline);
            pass.set_bind_group(0, input, &[]);
            pass.draw(0..3, 0..1);
        }
        self.queue.submit([encoder.finish()]);
        &target.resolved_view
    }

    /// The resolved colour texture of the last frame.
    pub fn texture_view(&self) -> Option<&wgpu::TextureView> {
        self.target.as_ref().map(|t| &t.resolved_view)
    }

    /// The last rendered frame as tightly packed RGBA8 rows (waits for the GPU).
    pub fn read_rgba(&self) -> Result<(Vec<u8>, [u32; 2]), RenderError> {
        let target = self.target.as_ref().ok_or_else(|| RenderError::Readback("nothing rendered yet".into()))?;
        let [w, h] = target.size;
        let row = w * 4;
        let padded = row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded * h) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target.resolved,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(h) },
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(30)) })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv().map_err(|e| RenderError::Readback(e.to_string()))?.map_err(|e| RenderError::Readback(e.to_string()))?;
        let mapped = buffer.slice(..).get_mapped_range().map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut out = Vec::with_capacity((row * h) as usize);
        for y in 0..h as usize {
            out.extend_from_slice(&mapped[y * padded as usize..y * padded as usize + row as usize]);
        }
        drop(mapped);
        buffer.unmap();
        Ok((out, [w, h]))
    }

    /// Waits until the GPU has finished everything submitted (for timing).
    pub fn wait(&self) {
        let _ = self.device.poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(std::time::Duration::from_secs(30)) });
    }
}

impl FxaaPass {
    fn new(device: &wgpu::Device) -> FxaaPass {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("fxaa.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/fxaa.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fxaa input"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fxaa"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("fxaa"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_fxaa"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("fxaa"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        FxaaPass { pipeline, layout, sampler }
    }
}

impl Target {
    fn new(device: &wgpu::Device, size: [u32; 2], samples: u32, fxaa: Option<&FxaaPass>) -> Target {
        let extent = wgpu::Extent3d { width: size[0], height: size[1], depth_or_array_layers: 1 };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa = (samples > 1).then(|| texture("viewport msaa", COLOR_FORMAT, samples, wgpu::TextureUsages::RENDER_ATTACHMENT));
        let depth = texture("viewport depth", DEPTH_FORMAT, samples, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let resolved = texture(
            "viewport",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC,
        );
        let fxaa_input = fxaa.map(|pass| {
            let view = texture(
                "viewport before fxaa",
                COLOR_FORMAT,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
            .create_view(&Default::default());
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("fxaa input"),
                layout: &pass.layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&pass.sampler) },
                ],
            });
            (view, group)
        });
        Target {
            size,
            msaa: msaa.map(|t| t.create_view(&Default::default())),
            fxaa_input,
            depth: depth.create_view(&Default::default()),
            resolved_view: resolved.create_view(&Default::default()),
            resolved,
        }
    }
}

fn floats(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|f| f.to_le_bytes()).collect()
}

/// A unit frustum along t ∈ [0, 1] with `segments` sides and both caps, as triangles wound
/// counter-clockwise seen from outside. Vertex: (cos θ, sin θ, t, cap).
fn frustum_mesh(segments: usize) -> Vec<[f32; 4]> {
    let ring = |i: usize| {
        let th = i as f32 / segments as f32 * std::f32::consts::TAU;
        (th.cos(), th.sin())
    };
    let mut out = Vec::with_capacity(segments * 12);
    for i in 0..segments {
        let (c0, s0) = ring(i);
        let (c1, s1) = ring(i + 1);
        // The radial basis (u, w) with axis d = u × w... u × w = d, so increasing θ turns
        // counter-clockwise about d; seen from outside, (θ0,t0) (θ1,t0) (θ1,t1) is CCW.
        out.extend([[c0, s0, 0.0, 0.0], [c1, s1, 0.0, 0.0], [c1, s1, 1.0, 0.0]]);
        out.extend([[c0, s0, 0.0, 0.0], [c1, s1, 1.0, 0.0], [c0, s0, 1.0, 0.0]]);
        // Caps: the start cap faces −d, the end cap +d.
        out.extend([[0.0, 0.0, 0.0, -1.0], [c1, s1, 0.0, -1.0], [c0, s0, 0.0, -1.0]]);
        out.extend([[0.0, 0.0, 1.0, 1.0], [c0, s0, 1.0, 1.0], [c1, s1, 1.0, 1.0]]);
    }
    out
}

/// A UV sphere of radius 1, counter-clockwise seen from outside.
fn ellipsoid_mesh(segments: usize, rings: usize) -> Vec<[f32; 4]> {
    let point = |i: usize, j: usize| {
        let th = i as f32 / segments as f32 * std::f32::consts::TAU;
        let ph = j as f32 / rings as f32 * std::f32::consts::PI;
        [ph.sin() * th.cos(), ph.cos(), -ph.sin() * th.sin(), 0.0]
    };
    let mut out = Vec::with_capacity(segments * rings * 6);
    for j in 0..rings {
        for i in 0..segments {
            let (a, b, c, d) = (point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
            if j > 0 {
                out.extend([a, d, b]);
            }
            if j + 1 < rings {
                out.extend([b, d, c]);
            }
        }
    }
    out
}

/// Writes RGBA8 rows as a PNG atomically (temporary file, then rename).
pub fn write_png(path: &Path, rgba: &[u8], size: [u32; 2]) -> Result<(), RenderError> {
    let err = |e: &dyn std::fmt::Display| RenderError::Write { path: path.display().to_string(), message: e.to_string() };
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, size[0], size[1]);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| err(&e))?;
        w.write_image_data(rgba).map_err(|e| err(&e))?;
    }
    crate::fsutil::write_atomically(path, |w| w.write_all(&bytes)).map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume of a closed mesh from its triangles: positive when every face is wound
    /// counter-clockwise seen from outside (what back-face culling keeps).
    fn volume(tris: &[[f32; 3]]) -> f32 {
        tris.chunks(3)
            .map(|t| {
                let [a, b, c] = [t[0], t[1], t[2]].map(glam::Vec3::from);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn meshes_are_closed_and_face_outward() {
        let sphere: Vec<[f32; 3]> = ellipsoid_mesh(10, 6).iter().map(|v| [v[0], v[1], v[2]]).collect();
        let v = volume(&sphere);
        // Inscribed polyhedra: a little less than the smooth volume, and positive (outward).
        let exact = 4.0 / 3.0 * std::f32::consts::PI;
        assert!(v > 0.75 * exact && v <= exact, "sphere volume {v}");
        // The frustum as the shader places it with a = 0, b = (0, 0, 1), r = 1: u × w = d.
        let d = glam::Vec3::Z;
        let u = d.cross(glam::Vec3::Y).normalize();
        let w = d.cross(u);
        let cyl: Vec<[f32; 3]> = frustum_mesh(10).iter().map(|v| (u * v[0] + w * v[1] + d * v[2]).to_array()).collect();
        let v = volume(&cyl);
        assert!(v > 0.85 * std::f32::consts::PI && v <= std::f32::consts::PI, "cylinder volume {v}");
    }
}
