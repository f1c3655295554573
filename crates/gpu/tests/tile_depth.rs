//! The tiles' farthest depths of a multisampled depth image (`shaders/tile_depth.wgsl`)
//! against the CPU reference `tile_max_depth`, on lavapipe: a triangle of known depths
//! drawn into a 4× depth image (by `vs_shadow` of `shaders/lit.wgsl`, whose clip
//! coordinates are its positions here), the reference given every sample's depth from the
//! triangle's plane at the standard 4× sample positions.

use glam::{Vec2, Vec3};
use vistel_gpu::render::{ObjectUniform, ViewUniform};
use vistel_gpu::tile_depth::{TileDepth, tile_max_depth, tiles};
use vistel_gpu::{AdapterPreference, GpuContext};
use vistel_scene::Vertex;
use wgpu::util::DeviceExt;

/// The standard sample positions of 4× multisampling, from a pixel's top left.
const SAMPLES_4X: [(f32, f32); 4] = [(0.375, 0.125), (0.875, 0.375), (0.125, 0.625), (0.625, 0.875)];

fn identity() -> [[f32; 4]; 4] {
    glam::Mat4::IDENTITY.to_cols_array_2d()
}

/// Draws `corners` (clip coordinates with w = 1) into a cleared `w × h` 4× depth image.
fn draw(ctx: &GpuContext, corners: [Vec3; 3], w: u32, h: u32, clear: f32) -> wgpu::Texture {
    let d = &ctx.device;
    let module = vistel_gpu::shader::module(d, "lit.wgsl").expect("lit.wgsl");
    let layout = wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x4],
    };
    let pipeline = d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("known depths"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_shadow"),
            compilation_options: Default::default(),
            buffers: &[Some(layout)],
        },
        fragment: None,
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState { count: 4, ..Default::default() },
        multiview_mask: None,
        cache: None,
    });
    let view = ViewUniform {
        view_proj: identity(),
        light_view_proj: identity(),
        eye: [0.0; 4],
        key_dir: [0.0; 4],
        key_color: [0.0; 4],
        fill_dir: [0.0; 4],
        fill_color: [0.0; 4],
        sky: [0.0; 4],
        ground: [0.0; 4],
    };
    let object = ObjectUniform {
        model: identity(),
        normal_matrix: identity(),
        base_color: [1.0; 4],
        emissive_roughness: [0.0; 4],
    };
    let uniform = |bytes: &[u8]| {
        d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents: bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        })
    };
    let (view, object) = (uniform(bytemuck::bytes_of(&view)), uniform(bytemuck::bytes_of(&object)));
    let group = |k: u32, b: &wgpu::Buffer| {
        d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(k),
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: b.as_entire_binding() }],
        })
    };
    let (g0, g1) = (group(0, &view), group(1, &object));
    let vertices: Vec<Vertex> = corners
        .iter()
        .map(|p| Vertex { position: p.to_array(), normal: [0.0, 0.0, 1.0], uv: [0.0; 2], color: [1.0; 4] })
        .collect();
    let buffer = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: None,
        contents: bytemuck::cast_slice(&vertices),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let depth = d.create_texture(&wgpu::TextureDescriptor {
        label: Some("depth"),
        size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 4,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Depth32Float,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let target = depth.create_view(&Default::default());
    let mut enc = d.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &target,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &g0, &[]);
        pass.set_bind_group(1, &g1, &[]);
        pass.set_vertex_buffer(0, buffer.slice(..));
        pass.draw(0..3, 0..1);
    }
    ctx.queue.submit([enc.finish()]);
    depth
}

/// Every sample's depth: the triangle's plane where a sample lies inside it, `clear` elsewhere.
fn reference_samples(corners: [Vec3; 3], w: u32, h: u32, clear: f32) -> Vec<f32> {
    let px = corners.map(|c| Vec2::new((c.x + 1.0) * 0.5 * w as f32, (1.0 - c.y) * 0.5 * h as f32));
    let area = (px[1] - px[0]).perp_dot(px[2] - px[0]);
    let mut out = Vec::with_capacity((w * h * 4) as usize);
    for y in 0..h {
        for x in 0..w {
            for (sx, sy) in SAMPLES_4X {
                let p = Vec2::new(x as f32 + sx, y as f32 + sy);
                let b1 = (p - px[0]).perp_dot(px[2] - px[0]) / area;
                let b2 = (px[1] - px[0]).perp_dot(p - px[0]) / area;
                let b0 = 1.0 - b1 - b2;
                let inside = b0 >= 0.0 && b1 >= 0.0 && b2 >= 0.0;
                out.push(if inside { b0 * corners[0].z + b1 * corners[1].z + b2 * corners[2].z } else { clear });
            }
        }
    }
    out
}

#[test]
fn tile_depths_match_the_cpu_reference() {
    let ctx = GpuContext::headless(AdapterPreference::Cpu).expect("an adapter (install mesa-vulkan-drivers)");
    let tile_depth = TileDepth::new(&ctx.device).expect("pipeline");
    // A triangle over most of a 61 × 45 image (partial tiles at the right and bottom); the
    // tiles it misses in part keep the clear depth, those it covers its deepest sample's.
    let corners = [Vec3::new(-1.43, -1.31, 0.2), Vec3::new(1.57, -0.93, 0.7), Vec3::new(-0.29, 1.63, 0.45)];
    let (w, h) = (61, 45);
    for clear in [0.0, 1.0] {
        let depth = draw(&ctx, corners, w, h, clear);
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        let read = tile_depth.record(&ctx.device, &mut enc, &depth);
        ctx.queue.submit([enc.finish()]);
        let bytes = ctx.read_buffer(&read).expect("read back");
        let gpu: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes);
        let cpu = tile_max_depth(&reference_samples(corners, w, h, clear), w, h, 4);
        let (tx, ty) = tiles(w, h);
        assert_eq!((gpu.len(), cpu.len()), ((tx * ty) as usize, (tx * ty) as usize));
        let worst = gpu.iter().zip(&cpu).map(|(g, c)| (g - c).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "clear {clear}: GPU {gpu:?} against CPU {cpu:?}");
        // The image has depths of both kinds: the test sees the triangle and the clear.
        assert!(cpu.iter().any(|&d| d != clear) && cpu.iter().any(|&d| d != 0.0 && d != 1.0));
        assert!(clear == 0.0 || cpu.contains(&clear));
    }
}
