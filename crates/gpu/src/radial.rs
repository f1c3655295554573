//! GPU evaluation of radial cube maps (the GPU-ready polyblob form) at a batch of points —
//! the building block of the per-frame field evaluation, with `RadialCubeMap::ratio` as its
//! CPU reference.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use vistel_field::RadialCubeMap;
use wgpu::util::DeviceExt;

/// Uniform parameters of `eval_points`. WGSL twin: `RadialParams` in `shaders/radial_map.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RadialParams {
    /// The map's centre.
    pub centre: [f32; 3],
    /// Texels per face edge.
    pub resolution: u32,
    /// Number of points.
    pub count: u32,
    /// First texel of this map in the texel buffer.
    pub texel_offset: u32,
    /// Padding to the WGSL struct size.
    pub pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<RadialParams>() == 32);

/// Most points per dispatch row (65,535 workgroups of 64).
const ROW: u32 = 65_535 * 64;

/// The compute pipeline evaluating a radial map at points.
#[derive(Debug)]
pub struct RadialEvaluator {
    pipeline: wgpu::ComputePipeline,
}

impl RadialEvaluator {
    /// Builds the pipeline from `shaders/radial_map.wgsl`.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let module = crate::shader::module(&ctx.device, "radial_map.wgsl")?;
        let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("radial_map.eval_points"),
            layout: None,
            module: &module,
            entry_point: Some("eval_points"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(RadialEvaluator { pipeline })
    }

    /// `(ratio, ∇ratio)` of `map` at every point, computed on the GPU.
    pub fn evaluate(&self, ctx: &GpuContext, map: &RadialCubeMap, points: &[Vec3]) -> Result<Vec<[f32; 4]>> {
        if points.is_empty() {
            return Ok(Vec::new());
        }
        let count = u32::try_from(points.len())
            .ok()
            .filter(|&c| c <= ROW * 1024)
            .ok_or_else(|| GpuError::InvalidInput(format!("{} points exceed one dispatch", points.len())))?;
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        let bytes = 16 * points.len() as u64;
        if bytes > limit {
            return Err(GpuError::InvalidInput(format!(
                "{} points need {bytes} bytes, above the device's storage binding limit of {limit}",
                points.len()
            )));
        }
        let c = map.centre().as_vec3();
        let params = RadialParams {
            centre: c.to_array(),
            resolution: map.resolution() as u32,
            count,
            texel_offset: 0,
            pad: [0; 2],
        };
        let d = &ctx.device;
        let texels = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("radial texels"),
            contents: bytemuck::cast_slice(map.texels()),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let uniform = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("radial params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let pts: Vec<[f32; 4]> = points.iter().map(|p| [p.x, p.y, p.z, 1.0]).collect();
        let input = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("radial points"),
            contents: bytemuck::cast_slice(&pts),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let output = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("radial results"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let data = ctx.dispatch_and_read(
            &self.pipeline,
            "radial eval",
            &[&texels, &uniform, &input, &output],
            count,
            &output,
        )?;
        Ok(bytemuck::cast_slice(&data).to_vec())
    }
}
