//! The 3-D view's wgpu resources and pass: one shader, three pipelines (opaque triangles,
//! translucent ghosts without depth writes, lines), an offscreen colour + depth texture pair of
//! fixed size, and an egui-wgpu callback whose `prepare` renders the scene into it. egui then
//! shows the colour texture as an image, which also works in egui_kittest (its pass has no
//! depth attachment).

use super::mesh::{SceneMesh, Vertex};
use egui_wgpu::wgpu;
use std::sync::Arc;
use wgpu::util::DeviceExt;

/// Size of the offscreen texture; the view renders into its top-left corner.
pub const TEX_W: u32 = 1600;
pub const TEX_H: u32 = 1000;
const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

const SHADER: &str = r#"
struct Uniforms { view_proj: mat4x4<f32>, light: vec4<f32> };
@group(0) @binding(0) var<uniform> u: Uniforms;
struct VOut { @builtin(position) pos: vec4<f32>, @location(0) normal: vec3<f32>, @location(1) color: vec4<f32> };
@vertex fn vs(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) color: vec4<f32>) -> VOut {
  var o: VOut;
  o.pos = u.view_proj * vec4<f32>(pos, 1.0);
  o.normal = normal;
  o.color = color;
  return o;
}
@fragment fn fs(i: VOut) -> @location(0) vec4<f32> {
  let len = length(i.normal);
  if (len < 0.5) { return i.color; }
  let n = i.normal / len;
  let diffuse = abs(dot(n, normalize(u.light.xyz)));
  let shade = 0.35 + 0.65 * diffuse;
  return vec4<f32>(i.color.rgb * shade, i.color.a);
}
"#;

/// GPU objects of the view (kept in egui-wgpu's callback resources).
pub struct Gpu {
    opaque: wgpu::RenderPipeline,
    ghost: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    buffers: Option<(u64, [wgpu::Buffer; 3], [u32; 3])>,
}

/// Creates the resources, stores them in the renderer and returns the texture egui shows.
pub fn init(rs: &egui_wgpu::RenderState) -> egui::TextureId {
    let device = &rs.device;
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("rgmp-view3d"),
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("rgmp-view3d"),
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
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("rgmp-view3d"),
        bind_group_layouts: &[Some(&bgl)],
        immediate_size: 0,
    });
    let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("rgmp-view3d-uniforms"),
        size: 80,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("rgmp-view3d"),
        layout: &bgl,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: uniforms.as_entire_binding(),
        }],
    });
    let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
    let pipeline = |topology, blend: bool, depth_write: bool| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("rgmp-view3d"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Vertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH,
                depth_write_enabled: Some(depth_write),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: COLOR,
                    blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    let opaque = pipeline(wgpu::PrimitiveTopology::TriangleList, false, true);
    let ghost = pipeline(wgpu::PrimitiveTopology::TriangleList, true, false);
    let lines = pipeline(wgpu::PrimitiveTopology::LineList, false, true);
    let texture = |format, usage| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some("rgmp-view3d"),
            size: wgpu::Extent3d {
                width: TEX_W,
                height: TEX_H,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = texture(
        COLOR,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
    );
    let depth = texture(DEPTH, wgpu::TextureUsages::RENDER_ATTACHMENT);
    let color_view = color.create_view(&Default::default());
    let depth_view = depth.create_view(&Default::default());
    let mut renderer = rs.renderer.write();
    let id = renderer.register_native_texture(device, &color_view, wgpu::FilterMode::Linear);
    renderer.callback_resources.insert(Gpu {
        opaque,
        ghost,
        lines,
        uniforms,
        bind_group,
        color_view,
        depth_view,
        buffers: None,
    });
    id
}

/// One frame of the view: what to draw and from where.
pub struct Draw {
    pub mesh: Arc<SceneMesh>,
    pub version: u64,
    pub view_proj: [[f32; 4]; 4],
    pub light: [f32; 4],
    /// Pixels of the texture to fill (at most [`TEX_W`] × [`TEX_H`]).
    pub size: [u32; 2],
}

impl egui_wgpu::CallbackTrait for Draw {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(gpu) = resources.get_mut::<Gpu>() else {
            return Vec::new();
        };
        if gpu.buffers.as_ref().map(|b| b.0) != Some(self.version) {
            let make = |v: &[Vertex]| {
                // A buffer may not be empty: one zero vertex is drawn zero times.
                let data: Vec<Vertex> = if v.is_empty() {
                    vec![bytemuck::Zeroable::zeroed()]
                } else {
                    v.to_vec()
                };
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("rgmp-view3d-vertices"),
                    contents: bytemuck::cast_slice(&data),
                    usage: wgpu::BufferUsages::VERTEX,
                })
            };
            let m = &self.mesh;
            gpu.buffers = Some((
                self.version,
                [make(&m.opaque), make(&m.ghost), make(&m.lines)],
                [
                    m.opaque.len() as u32,
                    m.ghost.len() as u32,
                    m.lines.len() as u32,
                ],
            ));
        }
        let mut u = [0f32; 20];
        for c in 0..4 {
            for r in 0..4 {
                u[c * 4 + r] = self.view_proj[c][r];
            }
        }
        u[16..20].copy_from_slice(&self.light);
        queue.write_buffer(&gpu.uniforms, 0, bytemuck::cast_slice(&u));
        let [w, h] = [self.size[0].clamp(1, TEX_W), self.size[1].clamp(1, TEX_H)];
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("rgmp-view3d"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &gpu.color_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.12,
                        g: 0.13,
                        b: 0.16,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &gpu.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
        pass.set_scissor_rect(0, 0, w, h);
        pass.set_bind_group(0, &gpu.bind_group, &[]);
        if let Some((_, bufs, counts)) = &gpu.buffers {
            for (pipeline, (buf, n)) in [&gpu.opaque, &gpu.lines, &gpu.ghost].into_iter().zip([
                (&bufs[0], counts[0]),
                (&bufs[2], counts[2]),
                (&bufs[1], counts[1]),
            ]) {
                if n > 0 {
                    pass.set_pipeline(pipeline);
                    pass.set_vertex_buffer(0, buf.slice(..));
                    pass.draw(0..n, 0..1);
                }
            }
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        _pass: &mut wgpu::RenderPass<'static>,
        _resources: &egui_wgpu::CallbackResources,
    ) {
        // The scene was rendered offscreen in `prepare`; egui draws its texture as an image.
    }
}
