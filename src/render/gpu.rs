//! wgpu off-screen renderer. A batch of K views is drawn into the K layers of array targets
//! (colour RGBA8 and the z-buffer) in one command buffer, copied out with one copy per target,
//! submitted once and read back once, so per-submit overhead is shared by the batch.
//!
//! Metric depth comes from the z-buffer itself (Depth32Float copied out and un-projected on
//! the CPU), which spares a second colour target's writes. GL cannot copy depth textures out,
//! so there the shader also writes planar depth as f32 bits into an R32Uint target.

use std::num::NonZeroU64;
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, bail, Context, Result};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

use super::camera::{Basis, Camera};
use super::triangles::world_triangles;
use super::{Frame, Renderer, SceneId};
use crate::sim::mesh::Texels;
use crate::sim::{DronePose, TextureSet, Tri, Vec3, World, IMAGE_SIZE, TEXTURE_SIZE};

const UNIFORM_STRIDE: u64 = 256;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_BITS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const ZBUFFER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    pos: [f32; 3],
    normal: [f32; 3],
    /// A pool texture's layer, or with `MAPPED` one of the images' array.
    layer: u32,
    tint: [f32; 3],
    uv: [f32; 2],
    /// `MAPPED` and `SMOOTH`.
    flags: u32,
    /// The vertex normal, with `SMOOTH`.
    smooth: [f32; 3],
}

/// The vertex's triangle draws an image at `uv`.
const MAPPED: u32 = 1;
/// The vertex's triangle is lit by its vertex normals, interpolated.
const SMOOTH: u32 = 2;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    cam: [f32; 4],
    fwd: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    proj: [f32; 4],
    sun: [f32; 4],
    tint: [f32; 4],
    params: [f32; 4],
}

struct Scene {
    world: Arc<World>,
    /// Three vertices a triangle, not indexed.
    vertices: wgpu::Buffer,
    vertex_count: u32,
}

/// Per-batch-size resources: array targets and read-back buffers for `capacity` views.
struct Targets {
    capacity: u32,
    color: wgpu::Texture,
    /// Only where depth cannot be copied out of the z-buffer (GL).
    depth_bits: Option<(wgpu::Texture, Vec<wgpu::TextureView>)>,
    color_views: Vec<wgpu::TextureView>,
    zbuffer_views: Vec<wgpu::TextureView>,
    zbuffer: wgpu::Texture,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    color_readback: wgpu::Buffer,
    depth_readback: wgpu::Buffer,
}

pub struct GpuRenderer {
    camera: Camera,
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    /// Depth is read from the z-buffer (true) or from the R32Uint target (GL).
    zbuffer_depth: bool,
    bind_layout: wgpu::BindGroupLayout,
    texture_view: wgpu::TextureView,
    /// Every scene's own images, in the order of their layers in `image_view`'s array.
    images: Vec<Texels>,
    image_view: wgpu::TextureView,
    tile_m: f32,
    scenes: Vec<Scene>,
    targets: Option<Targets>,
    adapter_name: String,
    errors: Arc<Mutex<Vec<String>>>,
}

/// Bytes per row of a read-back buffer: wgpu wants multiples of 256.
fn padded_row(width: u32) -> u32 {
    (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// The adapter wgpu draws on: Vulkan first (lavapipe without a GPU); GL only where no Vulkan
/// adapter exists, so a machine with Vulkan does not log EGL probing errors.
pub fn find_adapter() -> Result<wgpu::Adapter> {
    let request = |instance: wgpu::Instance| {
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .ok()
    };
    vulkan_instance()
        .and_then(request)
        .or_else(|| {
            request(wgpu::Instance::new(wgpu::InstanceDescriptor {
                backends: wgpu::Backends::GL,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            }))
        })
        .ok_or_else(|| {
            anyhow!(
                "no wgpu adapter found. Without a GPU install Mesa's software Vulkan driver \
                 (apt-get install -y mesa-vulkan-drivers libvulkan1), or set camera.renderer = \"cpu\""
            )
        })
}

/// The window-system instance extensions wgpu enables wherever the driver offers them.
const WINDOW_SYSTEMS: [&std::ffi::CStr; 3] = [
    c"VK_KHR_xlib_surface",
    c"VK_KHR_xcb_surface",
    c"VK_KHR_wayland_surface",
];

/// A Vulkan instance without window-system extensions, or None where Vulkan cannot start.
///
/// navrl draws off-screen and never presents. With `VK_KHR_wayland_surface` (or xcb) enabled,
/// Mesa's implicit device-select layer connects to the desktop's compositor (or X server) on
/// every enumeration of the devices, to put the GPU the desktop runs on first; with no
/// compositor, libwayland-client prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." to stderr, once for every renderer made on a headless machine.
fn vulkan_instance() -> Option<wgpu::Instance> {
    let desc = wgpu::hal::InstanceDescriptor {
        name: "navrl",
        flags: wgpu::InstanceFlags::default(),
        memory_budget_thresholds: Default::default(),
        backend_options: Default::default(),
        telemetry: None,
        display: None,
    };
    let without_window_systems: Box<wgpu::hal::vulkan::CreateInstanceCallback> = Box::new(
        |args: wgpu::hal::vulkan::CreateInstanceCallbackArgs<'_, '_, '_>| {
            args.extensions.retain(|e| !WINDOW_SYSTEMS.contains(e));
        },
    );
    // SAFETY: wgpu-hal (30.0.2, with wgpu pinned at =30.0.2 and Cargo.lock) creates the
    // instance with the list the callback leaves and keeps that list as the instance's
    // extensions; it consults the list before making a surface of each window system and
    // fails without its extension, and navrl makes no surface. Nothing else is changed in the
    // create info.
    #[allow(unsafe_code)]
    let hal = unsafe {
        wgpu::hal::vulkan::Instance::init_with_callback(&desc, Some(without_window_systems))
    };
    let hal = match hal {
        Ok(hal) => hal,
        Err(e) => {
            tracing::debug!("no Vulkan instance: {e}");
            return None;
        }
    };
    // SAFETY: the instance was just made from this crate's wgpu-hal and nothing else holds
    // it; wgpu owns and destroys it from here on.
    #[allow(unsafe_code)]
    let instance = unsafe { wgpu::Instance::from_hal::<wgpu::hal::api::Vulkan>(hal) };
    Some(instance)
}

/// An adapter that rasterises on the CPU (lavapipe, llvmpipe, WARP, SwiftShader): the column
/// renderer draws the same pictures faster there.
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || [
            "llvmpipe",
            "lavapipe",
            "softpipe",
            "swiftshader",
            "warp",
            "microsoft basic render",
        ]
        .iter()
        .any(|s| name.contains(s))
}

impl GpuRenderer {
    pub fn new(camera: Camera, textures: Arc<TextureSet>) -> Result<Self> {
        Self::on_adapter(find_adapter()?, camera, textures)
    }

    /// Draws on an adapter already found (`auto` probes it first to decide).
    pub fn on_adapter(
        adapter: wgpu::Adapter,
        camera: Camera,
        textures: Arc<TextureSet>,
    ) -> Result<Self> {
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?})", info.name, info.backend);
        let zbuffer_depth = info.backend != wgpu::Backend::Gl;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("navrl"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .context("cannot open the wgpu device")?;
        // One validation error otherwise cascades into a panic at clean-up; collect and report.
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));

        let texture_view = layer_array(&device, &queue, "textures", TEXTURE_SIZE, &textures.layers);
        // A layer of nothing until a scene brings images (an array may not be empty).
        let image_view = layer_array(&device, &queue, "images", 1, &[vec![[0; 4]]]);

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("camera"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let bind_layout =
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("view"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: true,
                            min_binding_size: NonZeroU64::new(
                                std::mem::size_of::<ViewUniform>() as u64
                            ),
                        },
                        count: None,
                    },
                    texture_entry(1),
                    texture_entry(2),
                ],
            });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("camera"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("camera"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Uint32, 3 => Float32x3, 4 => Float32x2, 5 => Uint32, 6 => Float32x3],
                })],
            },
            primitive: wgpu::PrimitiveState {
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: Some(wgpu::Face::Back),
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: ZBUFFER_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(if zbuffer_depth { "fs_color" } else { "fs" }),
                compilation_options: Default::default(),
                targets: &[
                    Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
                    Some(wgpu::ColorTargetState { format: DEPTH_BITS_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL }),
                ][..if zbuffer_depth { 1 } else { 2 }],
            }),
            multiview_mask: None,
            cache: None,
        });
        let r = GpuRenderer {
            camera,
            device,
            queue,
            pipeline,
            zbuffer_depth,
            bind_layout,
            texture_view,
            images: vec![],
            image_view,
            tile_m: textures.tile_m,
            scenes: vec![],
            targets: None,
            adapter_name,
            errors,
        };
        r.check_errors()?;
        Ok(r)
    }

    fn check_errors(&self) -> Result<()> {
        let mut errs = self
            .errors
            .lock()
            .map_err(|_| anyhow!("wgpu error sink poisoned"))?;
        if errs.is_empty() {
            return Ok(());
        }
        let msg = errs.join("; ");
        errs.clear();
        bail!("wgpu error: {msg}")
    }

    fn targets(&mut self, batch: u32) -> &Targets {
        if self.targets.as_ref().is_none_or(|t| t.capacity < batch) {
            self.targets = Some(self.make_targets(batch.next_power_of_two()));
        }
        self.targets.as_ref().expect("just created")
    }

    fn make_targets(&self, capacity: u32) -> Targets {
        let (w, h) = (self.camera.width, self.camera.height);
        let make = |label, format, usage| {
            self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: capacity,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let color = make("color", COLOR_FORMAT, rt);
        let zbuffer = make("zbuffer", ZBUFFER_FORMAT, rt);
        let layer_views = |t: &wgpu::Texture| -> Vec<wgpu::TextureView> {
            (0..capacity)
                .map(|k| {
                    t.create_view(&wgpu::TextureViewDescriptor {
                        dimension: Some(wgpu::TextureViewDimension::D2),
                        base_array_layer: k,
                        array_layer_count: Some(1),
                        ..Default::default()
                    })
                })
                .collect()
        };
        let uniforms = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("views"),
            size: UNIFORM_STRIDE * capacity as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view"),
            layout: &self.bind_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &uniforms,
                        offset: 0,
                        size: NonZeroU64::new(std::mem::size_of::<ViewUniform>() as u64),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&self.texture_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&self.image_view),
                },
            ],
        });
        let readback = |label| {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: padded_row(w) as u64 * h as u64 * capacity as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        Targets {
            capacity,
            color_views: layer_views(&color),
            depth_bits: (!self.zbuffer_depth).then(|| {
                let t = make("depth bits", DEPTH_BITS_FORMAT, rt);
                let views = layer_views(&t);
                (t, views)
            }),
            zbuffer_views: layer_views(&zbuffer),
            color,
            zbuffer,
            uniforms,
            bind_group,
            color_readback: readback("color readback"),
            depth_readback: readback("depth readback"),
        }
    }

    fn view_uniform(&self, world: &World, pose: &DronePose) -> ViewUniform {
        let c = &self.camera;
        let b = Basis::at(pose);
        let v4 = |v: Vec3, w: f32| [v.x, v.y, v.z, w];
        let sun = Vec3::from(world.light.sun).normalize_or_zero();
        let t = world.light.tint;
        let (za, zb) = c.depth_coeffs();
        ViewUniform {
            cam: v4(b.origin, 1.0),
            fwd: v4(b.forward, 0.0),
            right: v4(b.right, 0.0),
            up: v4(b.up, 0.0),
            proj: [1.0 / c.tan_h, 1.0 / c.tan_v, za, zb],
            sun: v4(sun, world.light.intensity),
            tint: [t[0], t[1], t[2], world.light.ambient],
            params: [self.tile_m, TEXTURE_SIZE as f32, IMAGE_SIZE as f32, 0.0],
        }
    }
}

/// A texture array of `layers`, each `size`^2 RGBA8 texels, as a view the shader loads from.
fn layer_array(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    size: usize,
    layers: &[impl AsRef<[[u8; 4]]>],
) -> wgpu::TextureView {
    let mut texels: Vec<u8> = layers
        .iter()
        .flat_map(|l| l.as_ref().iter().flatten().copied())
        .collect();
    // wgpu's GL backend picks a texture's GL target from its layer count, whatever the view:
    // one layer makes a TEXTURE_2D and a multiple of six (square) a cube map, and the shader's
    // array then reads garbage (wgpu issues 1574 and 1614). One unused layer more avoids both
    // (where the adapter holds one more).
    let mut count = layers.len() as u32;
    let room = count < device.limits().max_texture_array_layers;
    if room && (count == 1 || count.is_multiple_of(6)) {
        count += 1;
        texels.resize(texels.len() + size * size * 4, 0);
    }
    let texture = device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: size as u32,
                height: size as u32,
                depth_or_array_layers: count,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &texels,
    );
    texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    })
}

/// A texture array the fragment shader reads texel by texel (`textureLoad`, no sampler).
fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2Array,
            multisampled: false,
        },
        count: None,
    }
}

/// The world's triangles as vertices; its images are layers from `image_base` on.
fn scene_mesh(world: &World, image_base: u32) -> Vec<Vertex> {
    let all = world_triangles(world);
    let boxes = all.len() - world.triangles.len();
    let mut v = Vec::with_capacity(3 * (all.len() + world.triangles.len()));
    // Box faces are wound counter-clockwise seen from outside, so back faces can be culled (the
    // camera is never inside a box). Mesh triangles are seen from both sides: each is drawn
    // once per winding, its normal turned to the side it faces.
    let flipped = all[boxes..].iter().map(|t| {
        let [a, b, c] = t.v;
        let mut image = t.image;
        if let Some(im) = &mut image {
            im.uv = [im.uv[0], im.uv[2], im.uv[1]];
        }
        Tri {
            v: [a, c, b],
            normal: -t.normal,
            image,
            smooth: t.smooth.map(|n| [n[0], n[2], n[1]]),
            ..*t
        }
    });
    for t in all.iter().copied().chain(flipped) {
        for k in 0..3 {
            v.push(Vertex {
                pos: t.v[k].into(),
                normal: t.normal.into(),
                layer: t.image.map_or(t.layer, |im| image_base + im.index),
                tint: t.tint,
                uv: t.image.map_or([0.0; 2], |im| im.uv[k]),
                flags: if t.image.is_some() { MAPPED } else { 0 }
                    | if t.smooth.is_some() { SMOOTH } else { 0 },
                smooth: t.smooth.map_or([0.0; 3], |n| n[k].into()),
            });
        }
    }
    v
}

impl Renderer for GpuRenderer {
    fn add_scene(&mut self, world: Arc<World>) -> Result<SceneId> {
        let base = self.images.len() as u32;
        if !world.images.is_empty() {
            let limit = self.device.limits().max_texture_array_layers as usize;
            let n = self.images.len() + world.images.len();
            if n > limit {
                bail!(
                    "{}: the worlds' own images ({n} with this one's {}) exceed the {limit} \
                     layers of this adapter's texture arrays; draw pool textures ([[mesh]] \
                     images = false) or use camera.renderer = \"cpu\"",
                    world.name,
                    world.images.len()
                );
            }
            self.images.extend(world.images.iter().cloned());
            self.image_view = layer_array(
                &self.device,
                &self.queue,
                "images",
                IMAGE_SIZE,
                &self.images,
            );
            // The bind group names the old array: make it again at the next render.
            self.targets = None;
        }
        let v = scene_mesh(&world, base);
        let vertices = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices"),
                contents: bytemuck::cast_slice(&v),
                usage: wgpu::BufferUsages::VERTEX,
            });
        self.scenes.push(Scene {
            world,
            vertices,
            vertex_count: v.len() as u32,
        });
        self.check_errors()?;
        Ok(SceneId(self.scenes.len() - 1))
    }

    fn render(&mut self, scene: SceneId, poses: &[DronePose], out: &mut Vec<Frame>) -> Result<()> {
        let k = poses.len() as u32;
        out.resize_with(poses.len(), Frame::default);
        if k == 0 {
            return Ok(());
        }
        let world = match self.scenes.get(scene.0) {
            Some(s) => s.world.clone(),
            None => bail!("unknown scene {}", scene.0),
        };
        let mut bytes = vec![0u8; (UNIFORM_STRIDE * k as u64) as usize];
        for (i, pose) in poses.iter().enumerate() {
            let u = self.view_uniform(&world, pose);
            let off = i * UNIFORM_STRIDE as usize;
            bytes[off..off + std::mem::size_of::<ViewUniform>()]
                .copy_from_slice(bytemuck::bytes_of(&u));
        }
        let (w, h) = (self.camera.width, self.camera.height);
        self.targets(k);
        let t = self.targets.as_ref().expect("targets allocated");
        let s = &self.scenes[scene.0];
        self.queue.write_buffer(&t.uniforms, 0, &bytes);
        let mut enc = self.device.create_command_encoder(&Default::default());
        let clear_depth = wgpu::Color {
            r: self.camera.far.to_bits() as f64,
            g: 0.0,
            b: 0.0,
            a: 0.0,
        };
        let attachments = |i: usize| {
            [
                Some(wgpu::RenderPassColorAttachment {
                    view: &t.color_views[i],
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                }),
                t.depth_bits
                    .as_ref()
                    .map(|(_, views)| wgpu::RenderPassColorAttachment {
                        view: &views[i],
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(clear_depth),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
            ]
        };
        // Without the R32Uint target, depth is the z-buffer: keep it for the copy.
        let zbuffer_depth = t.depth_bits.is_none();
        let targets = if zbuffer_depth { 1 } else { 2 };
        for i in 0..k as usize {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("view"),
                color_attachments: &attachments(i)[..targets],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &t.zbuffer_views[i],
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: if zbuffer_depth {
                            wgpu::StoreOp::Store
                        } else {
                            wgpu::StoreOp::Discard
                        },
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &t.bind_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
            pass.set_vertex_buffer(0, s.vertices.slice(..));
            pass.draw(0..s.vertex_count, 0..1);
        }
        let row = padded_row(w);
        let (depth_tex, depth_aspect) = match &t.depth_bits {
            Some((tex, _)) => (tex, wgpu::TextureAspect::All),
            None => (&t.zbuffer, wgpu::TextureAspect::DepthOnly),
        };
        for (tex, buf, aspect) in [
            (&t.color, &t.color_readback, wgpu::TextureAspect::All),
            (depth_tex, &t.depth_readback, depth_aspect),
        ] {
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: tex,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: k,
                },
            );
        }
        self.queue.submit([enc.finish()]);
        let len = row as u64 * h as u64 * k as u64;
        for buf in [&t.color_readback, &t.depth_readback] {
            buf.slice(..len).map_async(wgpu::MapMode::Read, |_| {});
        }
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("waiting for the GPU")?;
        {
            let color = t
                .color_readback
                .slice(..len)
                .get_mapped_range()
                .map_err(|e| anyhow!("cannot read back colour: {e:?}"))?;
            let depth = t
                .depth_readback
                .slice(..len)
                .get_mapped_range()
                .map_err(|e| anyhow!("cannot read back depth: {e:?}"))?;
            // z-buffer values z = a + b / planar depth (the vertex shader's projection), so
            // depth = b / (z - a); the cleared 1.0 comes out as the far plane.
            let (a, b) = self.camera.depth_coeffs();
            for (i, frame) in out.iter_mut().enumerate() {
                frame.reshape(w, h);
                for y in 0..h as usize {
                    let off = (i * h as usize + y) * row as usize;
                    let crow = &color[off..off + w as usize * 4];
                    let drow = &depth[off..off + w as usize * 4];
                    let base = y * w as usize;
                    let rgb = &mut frame.rgb[base * 3..(base + w as usize) * 3];
                    for (dst, src) in rgb.chunks_exact_mut(3).zip(crow.chunks_exact(4)) {
                        dst.copy_from_slice(&src[..3]);
                    }
                    let d = &mut frame.depth[base..base + w as usize];
                    for (dst, src) in d.iter_mut().zip(drow.chunks_exact(4)) {
                        let v = f32::from_le_bytes([src[0], src[1], src[2], src[3]]);
                        *dst = if zbuffer_depth { b / (v - a) } else { v };
                    }
                }
            }
        }
        t.color_readback.unmap();
        t.depth_readback.unmap();
        self.check_errors()
    }

    fn camera(&self) -> Camera {
        self.camera
    }

    fn name(&self) -> String {
        format!("wgpu {}", self.adapter_name)
    }
}
