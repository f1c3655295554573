//! GPU surface extraction (`shaders/extract.wgsl`): marching tetrahedra over every cell of
//! many sampled grids in one dispatch, triangles appended with an atomic counter, an overflow
//! flag with grow-and-retry, and indirect draw arguments. CPU reference:
//! `vistel_polygonize::extract_linear`.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// One grid of the dispatch. WGSL twin: `GridDesc` in `shaders/extract.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GridDesc {
    /// Origin (xyz) and cell size (w).
    pub origin_cell: [f32; 4],
    /// Points along x, y, z; offset of the grid's first sample in the value buffer.
    pub points: [u32; 4],
    /// First cell of the grid in the dispatch (x); the rest unused.
    pub first_cell: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GridDesc>() == 48);

/// WGSL twin: `ExtractParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct ExtractParams {
    /// Grids.
    pub grids: u32,
    /// Cells over all grids.
    pub cells: u32,
    /// Triangles the output holds.
    pub capacity: u32,
    /// Padding.
    pub pad: u32,
}
const _: () = assert!(std::mem::size_of::<ExtractParams>() == 16);

/// A sampled grid to extract: origin, cell, points per axis and one value per point
/// (x fastest, then y, then z; inside where positive, NaN = not sampled).
#[derive(Debug, Clone, PartialEq)]
pub struct SampledGrid {
    /// Position of point (0, 0, 0).
    pub origin: [f32; 3],
    /// Cell size.
    pub cell: f32,
    /// Points along x, y, z (each at least 2).
    pub points: [u32; 3],
    /// The samples.
    pub values: Vec<f32>,
}

/// What one extraction made.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Extracted {
    /// Triangles: three vertices each, and the index of the grid it came from.
    pub triangles: Vec<([[f32; 3]; 3], u32)>,
    /// Dispatches made (more than one when the first output was too small).
    pub attempts: u32,
    /// The indirect draw arguments the GPU wrote: vertex count, instances, first vertex,
    /// first instance.
    pub draw_args: [u32; 4],
}

/// The extraction pipelines.
#[derive(Debug)]
pub struct ExtractStage {
    extract: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

impl ExtractStage {
    /// Builds the pipelines.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let module = crate::shader::module(&ctx.device, "extract.wgsl")?;
        let pipeline = |entry: &str| {
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Ok(ExtractStage { extract: pipeline("extract"), finish: pipeline("finish") })
    }

    /// Extracts the surfaces of all `grids` in one dispatch, starting with room for
    /// `capacity` triangles and growing (doubling past what the GPU counted) until all fit.
    pub fn run(&self, ctx: &GpuContext, grids: &[SampledGrid], capacity: u32) -> Result<Extracted> {
        let mut descs = Vec::with_capacity(grids.len());
        let mut values: Vec<f32> = Vec::new();
        let mut cells: u64 = 0;
        for (g, grid) in grids.iter().enumerate() {
            let [nx, ny, nz] = grid.points;
            let count = nx as u64 * ny as u64 * nz as u64;
            if nx < 2 || ny < 2 || nz < 2 || grid.values.len() as u64 != count {
                return Err(GpuError::InvalidInput(format!(
                    "grid {g}: {}×{}×{} points need as many values (got {})",
                    nx,
                    ny,
                    nz,
                    grid.values.len()
                )));
            }
            if !(grid.cell.is_finite() && grid.cell > 0.0) || grid.origin.iter().any(|v| !v.is_finite()) {
                return Err(GpuError::InvalidInput(format!("grid {g}: origin and cell must be finite, cell positive")));
            }
            let offset = u32::try_from(values.len()).map_err(|_| GpuError::InvalidInput("too many samples".into()))?;
            let first = u32::try_from(cells).map_err(|_| GpuError::InvalidInput("too many cells".into()))?;
            descs.push(GridDesc {
                origin_cell: [grid.origin[0], grid.origin[1], grid.origin[2], grid.cell],
                points: [nx, ny, nz, offset],
                first_cell: [first, 0, 0, 0],
            });
            values.extend_from_slice(&grid.values);
            cells += (nx as u64 - 1) * (ny as u64 - 1) * (nz as u64 - 1);
        }
        let cells = u32::try_from(cells).map_err(|_| GpuError::InvalidInput("too many cells".into()))?;
        if cells == 0 {
            return Ok(Extracted { draw_args: [0, 1, 0, 0], attempts: 0, ..Default::default() });
        }
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        if std::mem::size_of_val(values.as_slice()) as u64 > limit {
            return Err(GpuError::InvalidInput(format!("{} samples exceed the device's storage limit", values.len())));
        }
        let d = &ctx.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let grid_buf = init("extract grids", bytemuck::cast_slice(&descs), wgpu::BufferUsages::STORAGE);
        let value_buf = init("extract values", bytemuck::cast_slice(&values), wgpu::BufferUsages::STORAGE);
        // The most triangles a buffer may hold on this device (three 16-byte vertices each).
        let most = (limit / 48).clamp(1, u32::MAX as u64) as u32;
        let mut capacity = capacity.clamp(1, most);
        for attempt in 1.. {
            let (made, overflow, tris, draw) =
                self.dispatch(ctx, &grid_buf, &value_buf, descs.len() as u32, cells, capacity)?;
            if !overflow {
                let triangles = bytemuck::cast_slice::<u8, [f32; 4]>(&tris)
                    .chunks_exact(3)
                    .take(made as usize)
                    .map(|v| ([v[0], v[1], v[2]].map(|p| [p[0], p[1], p[2]]), v[0][3] as u32))
                    .collect();
                let draw_args = bytemuck::cast_slice::<u8, u32>(&draw).try_into().unwrap_or([0; 4]);
                return Ok(Extracted { triangles, attempts: attempt, draw_args });
            }
            if capacity >= most {
                return Err(GpuError::InvalidInput(format!("{made} triangles exceed the device's storage limit")));
            }
            capacity = made.saturating_mul(2).clamp(capacity.saturating_add(1), most);
        }
        unreachable!("the loop returns")
    }

    /// One attempt: (triangles counted, overflowed, triangle bytes, draw argument bytes).
    fn dispatch(
        &self,
        ctx: &GpuContext,
        grid_buf: &wgpu::Buffer,
        value_buf: &wgpu::Buffer,
        grids: u32,
        cells: u32,
        capacity: u32,
    ) -> Result<(u32, bool, Vec<u8>, Vec<u8>)> {
        let d = &ctx.device;
        let storage = |label, size: u64| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::INDIRECT,
                mapped_at_creation: false,
            })
        };
        let tri_buf = storage("extract triangles", capacity as u64 * 48);
        let counter = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract counter"),
            contents: bytemuck::cast_slice(&[0u32; 2]),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        let params = ExtractParams { grids, cells, capacity, pad: 0 };
        let param_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let draw = storage("extract draw args", 16);
        let entries = [grid_buf, value_buf, &tri_buf, &counter, &param_buf, &draw];
        let bind = |pipeline: &wgpu::ComputePipeline| {
            // Each entry point binds only what it uses (layouts are derived from the shader).
            let layout = pipeline.get_bind_group_layout(0);
            let used: &[u32] = if std::ptr::eq(pipeline, &self.finish) { &[3, 4, 5] } else { &[0, 1, 2, 3, 4] };
            let e: Vec<wgpu::BindGroupEntry> = used
                .iter()
                .map(|&i| wgpu::BindGroupEntry { binding: i, resource: entries[i as usize].as_entire_binding() })
                .collect();
            d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("extract"), layout: &layout, entries: &e })
        };
        let (bind_extract, bind_finish) = (bind(&self.extract), bind(&self.finish));
        let read = |label, size| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let (read_counter, read_tris, read_draw) =
            (read("counter back", 8), read("triangles back", tri_buf.size()), read("draw back", 16));
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("extract") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            pass.set_pipeline(&self.extract);
            pass.set_bind_group(0, &bind_extract, &[]);
            let groups = cells.div_ceil(64);
            let (x, y) = if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) };
            pass.dispatch_workgroups(x, y, 1);
            pass.set_pipeline(&self.finish);
            pass.set_bind_group(0, &bind_finish, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        enc.copy_buffer_to_buffer(&counter, 0, &read_counter, 0, 8);
        enc.copy_buffer_to_buffer(&tri_buf, 0, &read_tris, 0, tri_buf.size());
        enc.copy_buffer_to_buffer(&draw, 0, &read_draw, 0, 16);
        ctx.queue.submit([enc.finish()]);
        let c = ctx.read_buffer(&read_counter)?;
        let c: &[u32] = bytemuck::cast_slice(&c);
        let (made, overflow) = (c.first().copied().unwrap_or(0), c.get(1).copied().unwrap_or(0) != 0);
        let tris = if overflow { Vec::new() } else { ctx.read_buffer(&read_tris)? };
        Ok((made, overflow, tris, ctx.read_buffer(&read_draw)?))
    }
}
