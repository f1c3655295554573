//! GPU linear-blend skinning (`shaders/skin.wgsl`): rest vertices with four bone weights in,
//! render vertices out. CPU reference: `vistel_polygonize::SkinnedMesh::skin`.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use bytemuck::{Pod, Zeroable};
use vistel_scene::Vertex;
use wgpu::util::DeviceExt;

/// A rest-pose vertex with its skin. WGSL twin: `SkinVertex` in `shaders/skin.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SkinVertex {
    /// Position (w unused).
    pub position: [f32; 4],
    /// Normal (w unused).
    pub normal: [f32; 4],
    /// Linear RGBA colour.
    pub color: [f32; 4],
    /// Bone indices.
    pub joints: [u32; 4],
    /// Bone weights (sum 1).
    pub weights: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<SkinVertex>() == 80);

/// A bone's skinning transform `x ↦ rotation · x + translation`. WGSL twin: `SkinBone`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SkinBone {
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// Translation (w unused).
    pub translation: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<SkinBone>() == 32);

/// WGSL twin: `SkinParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SkinParams {
    /// Vertices.
    pub count: u32,
    /// Bones.
    pub bone_count: u32,
    /// Padding.
    pub pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<SkinParams>() == 16);

/// The skinning compute pipeline.
#[derive(Debug)]
pub struct SkinStage {
    pipeline: wgpu::ComputePipeline,
}

impl SkinStage {
    /// Builds the pipeline.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let module = crate::shader::module(&ctx.device, "skin.wgsl")?;
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("skin"),
            layout: None,
            module: &module,
            entry_point: Some("skin"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(SkinStage { pipeline })
    }

    /// Skins `rest` by `bones` on the GPU and reads the vertices back.
    pub fn run(&self, ctx: &GpuContext, rest: &[SkinVertex], bones: &[SkinBone]) -> Result<Vec<Vertex>> {
        if rest.is_empty() {
            return Ok(Vec::new());
        }
        if bones.is_empty() {
            return Err(GpuError::InvalidInput("skinning needs at least one bone".into()));
        }
        let count = u32::try_from(rest.len()).map_err(|_| GpuError::InvalidInput("too many vertices".into()))?;
        let out_bytes = rest.len() as u64 * std::mem::size_of::<Vertex>() as u64;
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        if out_bytes > limit || std::mem::size_of_val(rest) as u64 > limit {
            return Err(GpuError::InvalidInput(format!(
                "{} vertices exceed the device's storage binding limit",
                rest.len()
            )));
        }
        let d = &ctx.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let rest_buf = init("skin rest", bytemuck::cast_slice(rest), wgpu::BufferUsages::STORAGE);
        let bone_buf = init("skin bones", bytemuck::cast_slice(bones), wgpu::BufferUsages::STORAGE);
        let params = SkinParams { count, bone_count: bones.len() as u32, pad: [0; 2] };
        let param_buf = init("skin params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let out = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("skinned"),
            size: out_bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::VERTEX,
            mapped_at_creation: false,
        });
        let data =
            ctx.dispatch_and_read(&self.pipeline, "skin", &[&rest_buf, &bone_buf, &out, &param_buf], count, &out)?;
        Ok(bytemuck::cast_slice(&data).to_vec())
    }
}
