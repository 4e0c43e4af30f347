//! The browser demo's renderer (wgpu): a skinned character, a grid floor with blob shadows, goal markers,
//! joint trails and an optional skeleton, drawn from a [`Scene`] that only reads a [`Pose`].
//!
//! Lifecycle as in the wgpu examples: `new` (async: the browser creates devices asynchronously) → `resize` →
//! `update(&Scene)` → `render()`. All platform differences live in the constructors: on wasm32 the target is a
//! canvas with WebGPU when the browser has an adapter and WebGL2 otherwise; natively only wgpu's no-op backend
//! is built, so tests create and validate every pipeline without a GPU or a window.

pub mod camera;
pub mod character;
pub mod glb;
pub mod present;
pub mod scene;
pub mod shapes;

use glam::{Mat4, Quat, Vec3};
use thiserror::Error;
use wgpu::util::DeviceExt;

pub use camera::{floor_point_from_pixel, ray_from_pixel, OrbitCamera, Ray, Viewport};
pub use character::SkinnedMesh;
pub use glb::CharacterError;
pub use scene::{GoalMarker, Rgba, Scene, Trail, TRAIL_CAPACITY};

use crate::engine::Pose;
use crate::skeleton::{CanonicalJoint, JOINT_COUNT, PARENTS};

pub const CHARACTER_WGSL: &str = include_str!("character.wgsl");
pub const GROUND_WGSL: &str = include_str!("ground.wgsl");
pub const SOLID_WGSL: &str = include_str!("solid.wgsl");
pub const TRAIL_WGSL: &str = include_str!("trail.wgsl");

/// Bytes of the `Frame` uniform shared by every shader (see the WGSL structs).
const FRAME_BYTES: usize = 256;
const FRAME_FLOATS: usize = FRAME_BYTES / 4;
const BLOBS: usize = 8;
const JOINTS_BYTES: usize = JOINT_COUNT * 64;
/// Character vertex: position, normal, colour (f32×3 each), joints (u8×4), weights (f32×4).
const CHARACTER_STRIDE: usize = 56;
/// Instance: model matrix (16 floats) and RGBA.
const INSTANCE_FLOATS: usize = 20;
/// Goals, skeleton joints and bones together; more goals than fit are not drawn.
const MAX_INSTANCES: usize = 256;
/// Trail vertex: position and RGBA.
const TRAIL_VERTEX_FLOATS: usize = 7;
const MAX_TRAILS: usize = 8;
const MAX_TRAIL_VERTICES: usize = MAX_TRAILS * (TRAIL_CAPACITY - 1) * 6;
const TRAIL_HALF_WIDTH_M: f32 = 0.012;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;
/// Linear sky/fog colour (a pale blue-grey).
const SKY: [f32; 3] = [0.56, 0.62, 0.70];

#[derive(Debug, Error)]
pub enum RenderError {
    #[error("cannot create a drawing surface: {0}")]
    Surface(String),
    #[error("no graphics adapter (neither WebGPU nor WebGL2 is available): {0}")]
    NoAdapter(String),
    #[error("the graphics device could not be created: {0}")]
    Device(String),
    #[error("the surface supports no usable format")]
    NoSurfaceFormat,
    #[error("the surface was lost or failed validation")]
    SurfaceLost,
    #[error(transparent)]
    Character(#[from] CharacterError),
}

/// Which graphics API the renderer ended up on, for the UI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderBackend {
    WebGpu,
    WebGl2,
    /// wgpu's no-op backend: native tests.
    Headless,
    Other(wgpu::Backend),
}

impl RenderBackend {
    fn from_wgpu(backend: wgpu::Backend) -> Self {
        match backend {
            wgpu::Backend::BrowserWebGpu => Self::WebGpu,
            wgpu::Backend::Gl => Self::WebGl2,
            wgpu::Backend::Noop => Self::Headless,
            other => Self::Other(other),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::WebGpu => "WebGPU",
            Self::WebGl2 => "WebGL2",
            Self::Headless => "headless",
            Self::Other(_) => "native",
        }
    }
}

/// Counts of the current character, for the UI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CharacterStats {
    pub vertices: usize,
    pub triangles: usize,
}

/// Where frames go: a configured surface (browser canvas) or an offscreen texture (tests).
enum Target {
    #[cfg(target_arch = "wasm32")]
    Surface { surface: wgpu::Surface<'static>, config: wgpu::SurfaceConfiguration },
    #[cfg(not(target_arch = "wasm32"))]
    Offscreen { texture: wgpu::Texture },
}

struct GpuCharacter {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    joint_from_bind: [Mat4; JOINT_COUNT],
    stats: CharacterStats,
}

struct Pipelines {
    ground: wgpu::RenderPipeline,
    character: wgpu::RenderPipeline,
    solid: wgpu::RenderPipeline,
    /// The skeleton drawn through the character.
    solid_xray: wgpu::RenderPipeline,
    trail: wgpu::RenderPipeline,
}

/// Instance ranges of one frame's solids.
#[derive(Clone, Copy, Debug, Default)]
struct InstanceCounts {
    goal_spheres: u32,
    goal_rings: u32,
    goal_stems: u32,
    joint_spheres: u32,
    bones: u32,
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    target: Target,
    backend: RenderBackend,
    /// The format pipelines render to (an sRGB view of the surface where it allows one).
    view_format: wgpu::TextureFormat,
    sample_count: u32,
    width_px: u32,
    height_px: u32,
    depth_view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    /// Where the multisampled frame is resolved and presented from when the target's sRGB is a view
    /// (`present.rs`); None when the frame resolves onto the target directly.
    present: Option<present::Present>,
    pipelines: Pipelines,
    frame_buffer: wgpu::Buffer,
    frame_group: wgpu::BindGroup,
    joints_buffer: wgpu::Buffer,
    joints_group: wgpu::BindGroup,
    character: Option<GpuCharacter>,
    shape_vertices: wgpu::Buffer,
    shape_indices: wgpu::Buffer,
    sphere: shapes::ShapeRange,
    bone: shapes::ShapeRange,
    ring: shapes::ShapeRange,
    instance_buffer: wgpu::Buffer,
    trail_buffer: wgpu::Buffer,
    // Per-frame staging, allocated once.
    frame_staging: [f32; FRAME_FLOATS],
    world_from_bind: [Mat4; JOINT_COUNT],
    instance_staging: Vec<f32>,
    trail_staging: Vec<f32>,
    counts: InstanceCounts,
    trail_vertices: u32,
    show_character: bool,
    xray_skeleton: bool,
}

impl Renderer {
    /// A renderer on a browser canvas: WebGPU when the browser offers an adapter, WebGL2 otherwise.
    ///
    /// A canvas that once got a WebGPU context cannot get a WebGL2 one, so a failed WebGPU device is
    /// reported, not retried on the same canvas.
    #[cfg(target_arch = "wasm32")]
    pub async fn new(canvas: wgpu::web_sys::HtmlCanvasElement) -> Result<Self, RenderError> {
        let (width_px, height_px) = (canvas.width().max(1), canvas.height().max(1));
        // A plain `Instance::new` picks WebGPU whenever `navigator.gpu` exists, even without an adapter.
        let instance = wgpu::util::new_instance_with_webgpu_detection(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        })
        .await;
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
            .map_err(|e| RenderError::Surface(e.to_string()))?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: Some(&surface),
                ..Default::default()
            })
            .await
            .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let backend = RenderBackend::from_wgpu(adapter.get_info().backend);
        let (device, queue) = adapter
            .request_device(&device_descriptor(backend, adapter.limits()))
            .await
            .map_err(|e| RenderError::Device(e.to_string()))?;

        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or(RenderError::NoSurfaceFormat)?;
        let mut config =
            surface.get_default_config(&adapter, width_px, height_px).ok_or(RenderError::NoSurfaceFormat)?;
        config.format = format;
        // WebGPU canvases are not sRGB, but accept an sRGB view, so shading stays in linear light (drawn through
        // the present pass: `present.rs`). WebGL2's sRGB surface is wgpu's own texture, encoded on present.
        let view_format = if format.is_srgb() || backend != RenderBackend::WebGpu {
            format
        } else {
            config.view_formats.push(format.add_srgb_suffix());
            format.add_srgb_suffix()
        };
        let srgb_is_a_view = view_format != config.format;
        surface.configure(&device, &config);
        let sample_count = if adapter.get_texture_format_features(view_format).flags.sample_count_supported(4)
            && adapter.get_texture_format_features(DEPTH_FORMAT).flags.sample_count_supported(4)
        {
            4
        } else {
            1
        };
        Ok(Self::from_parts(
            device,
            queue,
            Target::Surface { surface, config },
            backend,
            view_format,
            sample_count,
            srgb_is_a_view,
            width_px,
            height_px,
        ))
    }

    /// A renderer on wgpu's no-op backend drawing into an offscreen texture: every resource and pipeline is
    /// created and validated (with WebGL2's limits), nothing is drawn. For tests; it resolves through the
    /// present pass, as on a WebGPU canvas, so that pass is validated too.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new_headless(width_px: u32, height_px: u32) -> Self {
        let (device, queue) =
            wgpu::Device::noop(&device_descriptor(RenderBackend::WebGl2, wgpu::Limits::downlevel_webgl2_defaults()));
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let texture = offscreen_texture(&device, format, width_px.max(1), height_px.max(1));
        let backend = RenderBackend::from_wgpu(device.adapter_info().backend);
        Self::from_parts(
            device,
            queue,
            Target::Offscreen { texture },
            backend,
            format,
            4,
            true,
            width_px.max(1),
            height_px.max(1),
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn from_parts(
        device: wgpu::Device,
        queue: wgpu::Queue,
        target: Target,
        backend: RenderBackend,
        view_format: wgpu::TextureFormat,
        sample_count: u32,
        srgb_is_a_view: bool,
        width_px: u32,
        height_px: u32,
    ) -> Self {
        let frame_layout = uniform_layout(&device, "frame", wgpu::ShaderStages::VERTEX_FRAGMENT, FRAME_BYTES);
        let joints_layout = uniform_layout(&device, "joints", wgpu::ShaderStages::VERTEX, JOINTS_BYTES);
        let frame_buffer = uniform_buffer(&device, "frame", FRAME_BYTES);
        let joints_buffer = uniform_buffer(&device, "joints", JOINTS_BYTES);
        let frame_group = bind_one(&device, &frame_layout, &frame_buffer);
        let joints_group = bind_one(&device, &joints_layout, &joints_buffer);
        let pipelines = create_pipelines(&device, view_format, sample_count, &frame_layout, &joints_layout);

        let mut all_shapes = shapes::ShapeMesh::default();
        let sphere = all_shapes.append(&shapes::sphere(8, 14));
        let bone = all_shapes.append(&shapes::bone());
        let ring = all_shapes.append(&shapes::ring(0.06, 32, 6));
        let shape_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("shape vertices"),
            contents: bytemuck::cast_slice(&all_shapes.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let shape_indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("shape indices"),
            contents: bytemuck::cast_slice(&all_shapes.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let instance_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: (MAX_INSTANCES * INSTANCE_FLOATS * 4) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let trail_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("trails"),
            size: (MAX_TRAIL_VERTICES * TRAIL_VERTEX_FLOATS * 4) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (depth_view, msaa_view) = attachments(&device, view_format, sample_count, width_px, height_px);
        let present = (srgb_is_a_view && sample_count > 1)
            .then(|| present::Present::new(&device, view_format, width_px, height_px));
        let mut renderer = Self {
            device,
            queue,
            target,
            backend,
            view_format,
            sample_count,
            width_px,
            height_px,
            depth_view,
            msaa_view,
            present,
            pipelines,
            frame_buffer,
            frame_group,
            joints_buffer,
            joints_group,
            character: None,
            shape_vertices,
            shape_indices,
            sphere,
            bone,
            ring,
            instance_buffer,
            trail_buffer,
            frame_staging: [0.0; FRAME_FLOATS],
            world_from_bind: [Mat4::IDENTITY; JOINT_COUNT],
            instance_staging: Vec::with_capacity(MAX_INSTANCES * INSTANCE_FLOATS),
            trail_staging: Vec::with_capacity(MAX_TRAIL_VERTICES * TRAIL_VERTEX_FLOATS),
            counts: InstanceCounts::default(),
            trail_vertices: 0,
            show_character: true,
            xray_skeleton: false,
        };
        // The built-in mannequin, so a first frame needs no download; `load_character_glb` replaces it.
        renderer.set_character(&character::mannequin());
        renderer
    }

    /// "WebGPU" or "WebGL2" (or "headless" in tests).
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    pub fn backend(&self) -> RenderBackend {
        self.backend
    }

    pub fn viewport(&self) -> Viewport {
        Viewport { width_px: self.width_px as f32, height_px: self.height_px as f32 }
    }

    /// The ray under a pixel of this renderer's target, for picking.
    pub fn ray_from_pixel(&self, camera: &OrbitCamera, px: f32, py: f32) -> Option<Ray> {
        camera::ray_from_pixel(camera, self.viewport(), px, py)
    }

    /// Resizes the target (device pixels); zero sizes are ignored (a hidden canvas).
    pub fn resize(&mut self, width_px: u32, height_px: u32) {
        if width_px == 0 || height_px == 0 || (width_px == self.width_px && height_px == self.height_px) {
            return;
        }
        let max = self.device.limits().max_texture_dimension_2d;
        self.width_px = width_px.min(max);
        self.height_px = height_px.min(max);
        match &mut self.target {
            #[cfg(target_arch = "wasm32")]
            Target::Surface { surface, config } => {
                config.width = self.width_px;
                config.height = self.height_px;
                surface.configure(&self.device, config);
            }
            #[cfg(not(target_arch = "wasm32"))]
            Target::Offscreen { texture } => {
                *texture = offscreen_texture(&self.device, self.view_format, self.width_px, self.height_px);
            }
        }
        let (depth, msaa) =
            attachments(&self.device, self.view_format, self.sample_count, self.width_px, self.height_px);
        self.depth_view = depth;
        self.msaa_view = msaa;
        if let Some(present) = &mut self.present {
            present.resize(&self.device, self.width_px, self.height_px);
        }
    }

    /// Replaces the character (a mesh already in canonical space).
    pub fn set_character(&mut self, mesh: &SkinnedMesh) -> CharacterStats {
        let mut bytes = Vec::with_capacity(mesh.vertex_count() * CHARACTER_STRIDE);
        for i in 0..mesh.vertex_count() {
            let floats = mesh.positions_in_bind[i]
                .to_array()
                .into_iter()
                .chain(mesh.normals_in_bind.get(i).copied().unwrap_or(Vec3::Z).to_array())
                .chain(mesh.colours.get(i).copied().unwrap_or([1.0; 3]));
            bytes.extend(floats.flat_map(f32::to_le_bytes));
            bytes.extend(mesh.joints.get(i).copied().unwrap_or([0; 4]));
            bytes.extend(
                mesh.weights.get(i).copied().unwrap_or([1.0, 0.0, 0.0, 0.0]).into_iter().flat_map(f32::to_le_bytes),
            );
        }
        let stats = CharacterStats { vertices: mesh.vertex_count(), triangles: mesh.triangle_count() };
        let vertices = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("character vertices"),
            contents: &bytes,
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("character indices"),
            contents: bytemuck::cast_slice(&mesh.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        self.character = Some(GpuCharacter {
            vertices,
            indices,
            index_count: (mesh.triangle_count() * 3) as u32,
            joint_from_bind: mesh.joint_from_bind,
            stats,
        });
        stats
    }

    /// Loads a GLB character (ours, or a user's whose joints map onto the canonical rig) and uses it.
    pub fn load_character_glb(&mut self, bytes: &[u8]) -> Result<CharacterStats, CharacterError> {
        let mesh = glb::load_glb(bytes)?;
        Ok(self.set_character(&mesh))
    }

    pub fn character_stats(&self) -> Option<CharacterStats> {
        self.character.as_ref().map(|c| c.stats)
    }

    /// Copies the scene into GPU buffers. Nothing allocates here: the staging vectors keep their capacity.
    pub fn update(&mut self, scene: &Scene) {
        let viewport = self.viewport();
        self.write_frame_uniform(scene, viewport);
        self.queue.write_buffer(&self.frame_buffer, 0, bytemuck::cast_slice(&self.frame_staging));

        if let Some(c) = &self.character {
            character::skinning_matrices(&mut self.world_from_bind, &scene.pose, &c.joint_from_bind);
            let mut joint_bytes = [0f32; JOINT_COUNT * 16];
            for (chunk, m) in joint_bytes.chunks_exact_mut(16).zip(&self.world_from_bind) {
                chunk.copy_from_slice(&m.to_cols_array());
            }
            self.queue.write_buffer(&self.joints_buffer, 0, bytemuck::cast_slice(&joint_bytes));
        }
        self.show_character = scene.show_character;
        self.xray_skeleton = scene.show_skeleton && scene.show_character;

        self.instance_staging.clear();
        self.counts = fill_instances(&mut self.instance_staging, scene);
        if !self.instance_staging.is_empty() {
            self.queue.write_buffer(&self.instance_buffer, 0, bytemuck::cast_slice(&self.instance_staging));
        }

        self.trail_staging.clear();
        fill_trails(&mut self.trail_staging, &scene.trails, scene.camera.eye_in_world());
        self.trail_vertices = (self.trail_staging.len() / TRAIL_VERTEX_FLOATS) as u32;
        if !self.trail_staging.is_empty() {
            self.queue.write_buffer(&self.trail_buffer, 0, bytemuck::cast_slice(&self.trail_staging));
        }
    }

    fn write_frame_uniform(&mut self, scene: &Scene, viewport: Viewport) {
        let f = &mut self.frame_staging;
        f.fill(0.0);
        f[0..16].copy_from_slice(&scene.camera.clip_from_world(viewport).to_cols_array());
        f[16..19].copy_from_slice(&scene.camera.eye_in_world().to_array());
        f[20..23].copy_from_slice(&Vec3::new(0.45, 0.3, 0.84).normalize().to_array());
        f[24..27].copy_from_slice(&SKY);
        let blobs = blob_shadows(&scene.pose);
        for (i, b) in blobs.iter().enumerate() {
            f[28 + 4 * i..32 + 4 * i].copy_from_slice(b);
        }
        f[28 + 4 * BLOBS] = blobs.len() as f32;
    }

    /// Draws the last `update`d scene and presents it. Skipped frames (a hidden or resized canvas) are `Ok`.
    pub fn render(&mut self) -> Result<(), RenderError> {
        let frame: Option<wgpu::SurfaceTexture> = match &self.target {
            #[cfg(target_arch = "wasm32")]
            Target::Surface { surface, config } => match surface.get_current_texture() {
                wgpu::CurrentSurfaceTexture::Success(t) => Some(t),
                wgpu::CurrentSurfaceTexture::Suboptimal(t) => {
                    // Draw this one; the next `resize` or frame reconfigures.
                    surface.configure(&self.device, config);
                    Some(t)
                }
                wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return Ok(()),
                wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                    surface.configure(&self.device, config);
                    return Ok(());
                }
                wgpu::CurrentSurfaceTexture::Validation => return Err(RenderError::SurfaceLost),
            },
            #[cfg(not(target_arch = "wasm32"))]
            Target::Offscreen { .. } => None,
        };
        let view = match (&frame, &self.target) {
            (Some(f), _) => f
                .texture
                .create_view(&wgpu::TextureViewDescriptor { format: Some(self.view_format), ..Default::default() }),
            #[cfg(not(target_arch = "wasm32"))]
            (None, Target::Offscreen { texture }) => texture.create_view(&wgpu::TextureViewDescriptor::default()),
            #[cfg(target_arch = "wasm32")]
            (None, Target::Surface { .. }) => return Ok(()),
        };

        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let (colour_view, resolve) = match (&self.msaa_view, &self.present) {
                (Some(msaa), Some(present)) => (msaa, Some(present.resolve_target())),
                (Some(msaa), None) => (msaa, Some(&view)),
                (None, _) => (&view, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: colour_view,
                    depth_slice: None,
                    resolve_target: resolve,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: f64::from(SKY[0]),
                            g: f64::from(SKY[1]),
                            b: f64::from(SKY[2]),
                            a: 1.0,
                        }),
                        // The multisampled buffer is only needed until it is resolved.
                        store: if resolve.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_group, &[]);

            pass.set_pipeline(&self.pipelines.ground);
            pass.draw(0..6, 0..1);

            if let (true, Some(c)) = (self.show_character, &self.character) {
                pass.set_pipeline(&self.pipelines.character);
                pass.set_bind_group(1, &self.joints_group, &[]);
                pass.set_vertex_buffer(0, c.vertices.slice(..));
                pass.set_index_buffer(c.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..c.index_count, 0, 0..1);
            }

            let n = self.counts;
            pass.set_vertex_buffer(0, self.shape_vertices.slice(..));
            pass.set_index_buffer(self.shape_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.set_pipeline(&self.pipelines.solid);
            let mut first = 0u32;
            for (shape, count) in [(self.sphere, n.goal_spheres), (self.ring, n.goal_rings), (self.bone, n.goal_stems)]
            {
                draw_shape(&mut pass, &self.instance_buffer, shape, first, count);
                first += count;
            }
            if self.xray_skeleton {
                pass.set_pipeline(&self.pipelines.solid_xray);
            }
            for (shape, count) in [(self.sphere, n.joint_spheres), (self.bone, n.bones)] {
                draw_shape(&mut pass, &self.instance_buffer, shape, first, count);
                first += count;
            }

            if self.trail_vertices > 0 {
                pass.set_pipeline(&self.pipelines.trail);
                pass.set_vertex_buffer(0, self.trail_buffer.slice(..));
                pass.draw(0..self.trail_vertices, 0..1);
            }
        }
        if let (Some(present), Some(_)) = (&self.present, &self.msaa_view) {
            present.draw(&mut encoder, &view);
        }
        self.queue.submit(Some(encoder.finish()));
        if let Some(f) = frame {
            self.queue.present(f);
        }
        Ok(())
    }
}

/// Instances are selected by binding the instance buffer at an offset: WebGL2 has no first-instance draws.
fn draw_shape(
    pass: &mut wgpu::RenderPass<'_>,
    instances: &wgpu::Buffer,
    shape: shapes::ShapeRange,
    first_instance: u32,
    count: u32,
) {
    if count > 0 {
        let offset = u64::from(first_instance) * (INSTANCE_FLOATS * 4) as u64;
        pass.set_vertex_buffer(1, instances.slice(offset..));
        pass.draw_indexed(shape.first_index..shape.first_index + shape.index_count, 0, 0..count);
    }
}

/// Limits that every target meets: WebGL2's on GL (and in tests), the downlevel WebGPU set otherwise.
fn device_descriptor(backend: RenderBackend, adapter_limits: wgpu::Limits) -> wgpu::DeviceDescriptor<'static> {
    let base = match backend {
        RenderBackend::WebGl2 | RenderBackend::Headless => wgpu::Limits::downlevel_webgl2_defaults(),
        _ => wgpu::Limits::downlevel_defaults(),
    };
    wgpu::DeviceDescriptor {
        label: Some("comet"),
        required_features: wgpu::Features::empty(),
        required_limits: base.using_resolution(adapter_limits),
        ..Default::default()
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn offscreen_texture(device: &wgpu::Device, format: wgpu::TextureFormat, width: u32, height: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some("offscreen"),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

fn attachments(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    sample_count: u32,
    width: u32,
    height: u32,
) -> (wgpu::TextureView, Option<wgpu::TextureView>) {
    let texture = |label, format| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
    };
    let depth = texture("depth", DEPTH_FORMAT).create_view(&wgpu::TextureViewDescriptor::default());
    let msaa = (sample_count > 1).then(|| texture("msaa", format).create_view(&wgpu::TextureViewDescriptor::default()));
    (depth, msaa)
}

fn uniform_layout(
    device: &wgpu::Device,
    label: &str,
    visibility: wgpu::ShaderStages,
    bytes: usize,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(bytes as u64),
            },
            count: None,
        }],
    })
}

fn uniform_buffer(device: &wgpu::Device, label: &str, bytes: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn bind_one(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, buffer: &wgpu::Buffer) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout,
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
    })
}

fn create_pipelines(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    sample_count: u32,
    frame_layout: &wgpu::BindGroupLayout,
    joints_layout: &wgpu::BindGroupLayout,
) -> Pipelines {
    let module = |label, source: &'static str| {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        })
    };
    let frame_only = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("frame"),
        bind_group_layouts: &[Some(frame_layout)],
        immediate_size: 0,
    });
    let with_joints = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("character"),
        bind_group_layouts: &[Some(frame_layout), Some(joints_layout)],
        immediate_size: 0,
    });
    let ground = module("ground", GROUND_WGSL);
    let character = module("character", CHARACTER_WGSL);
    let solid = module("solid", SOLID_WGSL);
    let trail = module("trail", TRAIL_WGSL);

    let character_attributes = wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Float32x3, 3 => Uint8x4, 4 => Float32x4
    ];
    let shape_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
    let instance_attributes = wgpu::vertex_attr_array![
        2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4
    ];
    let trail_attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];

    struct Spec<'a> {
        label: &'a str,
        layout: &'a wgpu::PipelineLayout,
        module: &'a wgpu::ShaderModule,
        buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
        cull: Option<wgpu::Face>,
        depth_write: bool,
        depth_compare: wgpu::CompareFunction,
        blend: Option<wgpu::BlendState>,
    }
    let build = |s: Spec<'_>| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(s.label),
            layout: Some(s.layout),
            vertex: wgpu::VertexState {
                module: s.module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: s.buffers,
            },
            primitive: wgpu::PrimitiveState { cull_mode: s.cull, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(s.depth_write),
                depth_compare: Some(s.depth_compare),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState { count: sample_count, ..Default::default() },
            fragment: Some(wgpu::FragmentState {
                module: s.module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format, blend: s.blend, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    let shape_buffers = [
        Some(wgpu::VertexBufferLayout {
            array_stride: (shapes::VERTEX_FLOATS * 4) as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &shape_attributes,
        }),
        Some(wgpu::VertexBufferLayout {
            array_stride: (INSTANCE_FLOATS * 4) as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &instance_attributes,
        }),
    ];
    let less = wgpu::CompareFunction::Less;
    Pipelines {
        ground: build(Spec {
            label: "ground",
            layout: &frame_only,
            module: &ground,
            buffers: &[],
            cull: None,
            depth_write: true,
            depth_compare: less,
            blend: None,
        }),
        character: build(Spec {
            label: "character",
            layout: &with_joints,
            module: &character,
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: CHARACTER_STRIDE as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &character_attributes,
            })],
            // User meshes are not always closed or consistently wound.
            cull: None,
            depth_write: true,
            depth_compare: less,
            blend: None,
        }),
        solid: build(Spec {
            label: "solid",
            layout: &frame_only,
            module: &solid,
            buffers: &shape_buffers,
            cull: Some(wgpu::Face::Back),
            depth_write: true,
            depth_compare: less,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        }),
        solid_xray: build(Spec {
            label: "solid x-ray",
            layout: &frame_only,
            module: &solid,
            buffers: &shape_buffers,
            cull: Some(wgpu::Face::Back),
            depth_write: false,
            depth_compare: wgpu::CompareFunction::Always,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        }),
        trail: build(Spec {
            label: "trail",
            layout: &frame_only,
            module: &trail,
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: (TRAIL_VERTEX_FLOATS * 4) as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &trail_attributes,
            })],
            cull: None,
            depth_write: false,
            depth_compare: wgpu::CompareFunction::LessEqual,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        }),
    }
}

/// Soft shadows on the floor under the pelvis, feet, hands and head: `[x, y, radius_m, darkness]`, darker and
/// tighter the closer the joint is to the floor.
fn blob_shadows(pose: &Pose) -> [[f32; 4]; BLOBS] {
    use CanonicalJoint as J;
    let spec = [
        (J::Pelvis, 0.38, 0.45, 2.0),
        (J::LeftAnkle, 0.11, 0.55, 0.5),
        (J::RightAnkle, 0.11, 0.55, 0.5),
        (J::LeftFoot, 0.09, 0.5, 0.4),
        (J::RightFoot, 0.09, 0.5, 0.4),
        (J::LeftWrist, 0.08, 0.35, 1.0),
        (J::RightWrist, 0.08, 0.35, 1.0),
        (J::Head, 0.16, 0.3, 2.5),
    ];
    spec.map(|(joint, radius_m, darkness, fade_height_m)| {
        let p = pose.positions_in_world[joint.index()];
        let h = p.z.max(0.0);
        let k = (1.0 - h / fade_height_m).clamp(0.0, 1.0);
        if p.is_finite() {
            [p.x, p.y, radius_m * (1.0 + h * 0.5), darkness * k]
        } else {
            [0.0, 0.0, 1.0, 0.0]
        }
    })
}

fn push_instance(out: &mut Vec<f32>, world_from_unit: Mat4, colour: Rgba) -> bool {
    if out.len() + INSTANCE_FLOATS > MAX_INSTANCES * INSTANCE_FLOATS || !world_from_unit.is_finite() {
        return false;
    }
    out.extend_from_slice(&world_from_unit.to_cols_array());
    out.extend_from_slice(&colour);
    true
}

/// A bone from `a` to `b`, `half_width_m` at its waist.
fn bone_matrix(a: Vec3, b: Vec3, half_width_m: f32) -> Mat4 {
    let d = b - a;
    let length = d.length();
    let rotation = match d.try_normalize() {
        Some(dir) => Quat::from_rotation_arc(Vec3::Z, dir),
        None => Quat::IDENTITY,
    };
    Mat4::from_scale_rotation_translation(Vec3::new(half_width_m, half_width_m, length), rotation, a)
}

fn dim(c: Rgba) -> Rgba {
    [c[0] * 0.5 + 0.2, c[1] * 0.5 + 0.2, c[2] * 0.5 + 0.2, c[3]]
}

/// Goals (sphere, floor ring, stem), then skeleton joints and bones; in draw order.
fn fill_instances(out: &mut Vec<f32>, scene: &Scene) -> InstanceCounts {
    let mut n = InstanceCounts::default();
    let goal_colour = |g: &GoalMarker| if g.active { g.colour } else { dim(g.colour) };
    for g in &scene.goals {
        let r = if g.active { 0.055 } else { 0.04 };
        n.goal_spheres += u32::from(push_instance(
            out,
            Mat4::from_scale_rotation_translation(Vec3::splat(r), Quat::IDENTITY, g.position_in_world),
            goal_colour(g),
        ));
    }
    for g in &scene.goals {
        let floor = Vec3::new(g.position_in_world.x, g.position_in_world.y, 0.002);
        n.goal_rings += u32::from(push_instance(
            out,
            Mat4::from_scale_rotation_translation(Vec3::splat(0.14), Quat::IDENTITY, floor),
            goal_colour(g),
        ));
    }
    for g in &scene.goals {
        let floor = Vec3::new(g.position_in_world.x, g.position_in_world.y, 0.0);
        if g.position_in_world.z > 0.08 {
            n.goal_stems +=
                u32::from(push_instance(out, bone_matrix(floor, g.position_in_world, 0.006), goal_colour(g)));
        }
    }
    if scene.show_skeleton {
        let p = &scene.pose.positions_in_world;
        for &joint in p.iter() {
            let m = Mat4::from_scale_rotation_translation(Vec3::splat(0.022), Quat::IDENTITY, joint);
            n.joint_spheres += u32::from(push_instance(out, m, [0.95, 0.95, 0.92, 1.0]));
        }
        for (j, parent) in PARENTS.iter().enumerate() {
            if let Some(parent) = parent {
                let m = bone_matrix(p[*parent], p[j], 0.02);
                n.bones += u32::from(push_instance(out, m, [0.95, 0.78, 0.25, 1.0]));
            }
        }
    }
    n
}

/// Camera-facing ribbons, 6 vertices per segment, alpha rising from the oldest point to the newest.
fn fill_trails(out: &mut Vec<f32>, trails: &[Trail], eye_in_world: Vec3) {
    for trail in trails.iter().take(MAX_TRAILS) {
        let len = trail.len();
        if len < 2 {
            continue;
        }
        // Each segment needs its neighbours; the ring buffer is read twice through an iterator, no copies.
        let mut points = trail.iter_oldest_first();
        let (Some(mut prev), Some(mut cur)) = (points.next(), points.next()) else { continue };
        let side_at = |p: Vec3, tangent: Vec3| {
            tangent.cross(eye_in_world - p).try_normalize().unwrap_or(Vec3::Z) * TRAIL_HALF_WIDTH_M
        };
        let mut prev_side = side_at(prev, cur - prev);
        for i in 1..len {
            let next = points.next();
            let tangent = match next {
                Some(n) => n - prev,
                None => cur - prev,
            };
            let side = side_at(cur, tangent);
            let alpha = |k: usize| trail.colour[3] * (k as f32 / (len - 1) as f32).powf(1.5);
            let (a0, a1) = (alpha(i - 1), alpha(i));
            let corners = [
                (prev - prev_side, a0),
                (prev + prev_side, a0),
                (cur + side, a1),
                (prev - prev_side, a0),
                (cur + side, a1),
                (cur - side, a1),
            ];
            for (p, a) in corners {
                out.extend_from_slice(&[p.x, p.y, p.z, trail.colour[0], trail.colour[1], trail.colour[2], a]);
            }
            prev = cur;
            prev_side = side;
            match next {
                Some(n) => cur = n,
                None => break,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trails_make_six_vertices_per_segment_fading_in() {
        let mut t = Trail::new(CanonicalJoint::LeftWrist, [1.0, 0.5, 0.0, 0.8]);
        for i in 0..5 {
            t.push(Vec3::new(i as f32 * 0.1, 0.0, 1.0));
        }
        let mut out = Vec::new();
        fill_trails(&mut out, &[t], Vec3::new(0.0, -3.0, 1.0));
        assert_eq!(out.len(), 4 * 6 * TRAIL_VERTEX_FLOATS);
        let alphas: Vec<f32> = out.chunks_exact(TRAIL_VERTEX_FLOATS).map(|v| v[6]).collect();
        assert_eq!(alphas[0], 0.0);
        assert!((alphas.last().copied().unwrap_or(0.0) - 0.8).abs() < 1e-6);
        // Facing a camera on −Y, the ribbon spreads vertically around the points.
        let zs: Vec<f32> = out.chunks_exact(TRAIL_VERTEX_FLOATS).map(|v| v[2]).collect();
        assert!(zs.iter().all(|z| (z - 1.0).abs() <= TRAIL_HALF_WIDTH_M + 1e-6));
        assert!(zs.iter().any(|z| (z - 1.0).abs() > TRAIL_HALF_WIDTH_M * 0.9));
    }

    #[test]
    fn instances_cover_goals_and_skeleton_and_stay_bounded() {
        let mut scene = Scene::default();
        scene.goals = vec![
            GoalMarker { position_in_world: Vec3::new(1.0, 0.0, 1.2), colour: [1.0, 0.0, 0.0, 1.0], active: true },
            GoalMarker { position_in_world: Vec3::new(2.0, 0.0, 0.0), colour: [0.0, 1.0, 0.0, 1.0], active: false },
        ];
        scene.show_skeleton = true;
        let mut out = Vec::new();
        let n = fill_instances(&mut out, &scene);
        assert_eq!((n.goal_spheres, n.goal_rings, n.goal_stems), (2, 2, 1));
        assert_eq!((n.joint_spheres, n.bones), (22, 21));
        assert_eq!(out.len(), 48 * INSTANCE_FLOATS);
        scene.goals = vec![scene.goals[0]; 1000];
        out.clear();
        fill_instances(&mut out, &scene);
        assert_eq!(out.len(), MAX_INSTANCES * INSTANCE_FLOATS);
    }

    #[test]
    fn bone_matrix_maps_the_unit_bone_onto_the_segment() {
        let (a, b) = (Vec3::new(0.1, 0.2, 0.3), Vec3::new(-0.4, 0.5, 1.0));
        let m = bone_matrix(a, b, 0.02);
        assert!((m.transform_point3(Vec3::ZERO) - a).length() < 1e-6);
        assert!((m.transform_point3(Vec3::Z) - b).length() < 1e-5);
    }

    #[test]
    fn blob_shadows_fade_with_height() {
        let mut pose = scene::rest_pose();
        let standing = blob_shadows(&pose);
        assert!(standing[1][3] > 0.4, "an ankle on the floor casts a dark blob");
        pose.positions_in_world[CanonicalJoint::Pelvis.index()].z = 5.0;
        pose.positions_in_world[CanonicalJoint::LeftAnkle.index()].z = 0.3;
        let blobs = blob_shadows(&pose);
        assert_eq!(blobs[0][3], 0.0, "a pelvis 5 m up casts no blob");
        assert!(blobs[1][3] < standing[1][3] && blobs[1][2] > standing[1][2], "a lifted foot: fainter, wider");
        pose.positions_in_world[CanonicalJoint::Head.index()] = Vec3::NAN;
        assert!(blob_shadows(&pose).iter().flatten().all(|v| v.is_finite()));
    }

    /// Every pipeline, buffer and draw validated by wgpu-core against WebGL2 limits on the no-op backend.
    #[test]
    fn headless_renderer_creates_updates_and_renders() {
        let mut r = Renderer::new_headless(320, 240);
        assert_eq!(r.backend_name(), "headless");
        let stats = r.character_stats().expect("built-in character");
        assert!(stats.triangles > 1000);
        let mut scene = Scene::default();
        scene.show_skeleton = true;
        scene.goals.push(GoalMarker {
            position_in_world: Vec3::new(1.0, 0.5, 1.0),
            colour: [1.0, 0.3, 0.2, 1.0],
            active: true,
        });
        let mut trail = Trail::new(CanonicalJoint::RightWrist, [0.2, 0.6, 1.0, 1.0]);
        for i in 0..TRAIL_CAPACITY + 3 {
            trail.push(Vec3::new(0.3, -0.5, 1.0 + i as f32 * 0.001));
        }
        scene.trails = vec![trail; MAX_TRAILS + 2];
        for _ in 0..3 {
            r.update(&scene);
            r.render().expect("render");
        }
        r.resize(640, 360);
        scene.show_character = false;
        r.update(&scene);
        r.render().expect("render after resize");
        assert_eq!(r.viewport(), Viewport { width_px: 640.0, height_px: 360.0 });
        let glb = glb::write_glb(&character::mannequin(), "mannequin");
        let loaded = r.load_character_glb(&glb).expect("load");
        assert_eq!(loaded, stats);
        assert!(r.load_character_glb(b"not a glb").is_err());
        r.update(&scene);
        r.render().expect("render with the loaded character");
    }
}
