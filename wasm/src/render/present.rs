//! The present pass on a canvas whose sRGB encoding is a view: the multisampled frame is resolved into an sRGB
//! texture of our own, then a full-screen triangle copies it onto the canvas through the sRGB view.
//!
//! A WebGPU canvas is never an sRGB texture (`rgba8unorm` or `bgra8unorm`); the renderer draws into an sRGB view
//! of it so that shading stays in linear light. Resolving a multisampled sRGB target straight into that view
//! stores the linear values unencoded in Chromium (measured on its SwiftShader adapter: a clear to 0.5 reads
//! back 128, not 188), so the frame came out darker than on WebGL2, whose present pass encodes. A plain draw into
//! the view does encode, so the resolve goes into a real sRGB texture and this pass draws it onto the view: one
//! encode on both backends, the same bytes on the canvas.

pub const PRESENT_WGSL: &str = include_str!("present.wgsl");

pub struct Present {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
    resolved_view: wgpu::TextureView,
    group: wgpu::BindGroup,
}

impl Present {
    /// A present pass onto views of `format` (an sRGB format) for a target of this size.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, width_px: u32, height_px: u32) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("present"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("present"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("present"),
            source: wgpu::ShaderSource::Wgsl(PRESENT_WGSL.into()),
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("present"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let (resolved_view, group) = resolved_texture(device, &layout, format, width_px, height_px);
        Self { pipeline, layout, format, resolved_view, group }
    }

    /// A new resolve texture for a resized target.
    pub fn resize(&mut self, device: &wgpu::Device, width_px: u32, height_px: u32) {
        (self.resolved_view, self.group) = resolved_texture(device, &self.layout, self.format, width_px, height_px);
    }

    /// Where the scene pass resolves its multisampled frame.
    pub fn resolve_target(&self) -> &wgpu::TextureView {
        &self.resolved_view
    }

    /// Copies the resolved frame onto `target` (the canvas's sRGB view).
    pub fn draw(&self, encoder: &mut wgpu::CommandEncoder, target: &wgpu::TextureView) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("present"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                // Every pixel is drawn: nothing to load.
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        pass.draw(0..3, 0..1);
    }
}

fn resolved_texture(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
    width_px: u32,
    height_px: u32,
) -> (wgpu::TextureView, wgpu::BindGroup) {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("resolved frame"),
        size: wgpu::Extent3d { width: width_px.max(1), height: height_px.max(1), depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("present"),
        layout,
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) }],
    });
    (view, group)
}
