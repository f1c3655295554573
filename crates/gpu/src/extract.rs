//! GPU surface extraction (`shaders/extract.wgsl`): marching tetrahedra or marching cubes
//! ([`Cells`]) over every cell of many sampled grids in one submission — a pass listing the
//! cells the surface crosses, and one over the list (dispatched indirectly, its size counted
//! on the GPU) making their triangles — appended with an atomic counter, an overflow flag
//! with grow-and-retry, and indirect draw arguments. CPU references:
//! `vistel_polygonize::extract_linear` and `extract_linear_cubes`.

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
    /// Linear RGBA colour of the surface.
    pub color: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<GridDesc>() == 64);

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
    /// Linear RGBA colour given to the surface's vertices.
    pub color: [f32; 4],
}

impl SampledGrid {
    /// Where the grid lies and how it is coloured, without its values.
    pub fn shape(&self) -> GridShape {
        GridShape { origin: self.origin, cell: self.cell, points: self.points, color: self.color }
    }
}

/// Where a grid lies and how its surface is coloured, its values held elsewhere (on the GPU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridShape {
    /// Position of point (0, 0, 0).
    pub origin: [f32; 3],
    /// Cell size.
    pub cell: f32,
    /// Points along x, y, z (each at least 2).
    pub points: [u32; 3],
    /// Linear RGBA colour given to the surface's vertices.
    pub color: [f32; 4],
}

/// What one extraction made, read back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Extracted {
    /// Triangles: three vertices each, and the index of the grid it came from.
    pub triangles: Vec<([[f32; 3]; 3], u32)>,
    /// The render vertices, three per triangle in the same order (normals from the sampled
    /// field's gradient, the grid's colour, the grid index in `uv[0]`); none for a surface
    /// extracted for welding.
    pub vertices: Vec<vistel_scene::Vertex>,
    /// For a surface extracted for welding ([`ExtractStage::run_with_values`]), per triangle
    /// where it came from: its cell (the dispatch's cell index) times 256 plus its place among
    /// the cell's triangles — an order the atomic append does not keep; empty otherwise.
    pub keys: Vec<u64>,
    /// Dispatches made (more than one when the first output was too small).
    pub attempts: u32,
    /// The indirect draw arguments the GPU wrote: vertex count, instances, first vertex,
    /// first instance.
    pub draw_args: [u32; 4],
}

/// What one extraction made, left on the GPU: a vertex buffer in the layout of
/// `vistel_scene::Vertex` (three per triangle) and the indirect draw arguments for it
/// (`SceneRenderer::set_gpu_mesh` draws them without a trip through the CPU).
#[derive(Debug, Clone)]
pub struct GpuSurface {
    /// Render vertices (VERTEX | STORAGE | COPY_SRC).
    pub vertices: wgpu::Buffer,
    /// Indirect draw arguments (INDIRECT | COPY_SRC): vertex count, 1, 0, 0.
    pub draw: wgpu::Buffer,
    /// Triangles made.
    pub triangles: u32,
    /// Dispatches made (more than one when the first output was too small).
    pub attempts: u32,
    /// What `vertices` holds.
    pub output: ExtractOutput,
}

/// What an extraction writes per triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtractOutput {
    /// Three render vertices (`vistel_scene::Vertex`, normals from the field's gradient):
    /// a surface to draw.
    Drawable,
    /// Twelve words: the corners, the grid, the cell and the triangle's place among the
    /// cell's ([`ExtractStage::run_with_values`]); not to be drawn.
    Welding,
}

impl ExtractOutput {
    /// Bytes per triangle.
    pub const fn triangle_bytes(self) -> u64 {
        match self {
            ExtractOutput::Drawable => 3 * 48,
            ExtractOutput::Welding => 12 * 4,
        }
    }
}

/// How an extraction cuts its cells into triangles: six Kuhn tetrahedra (the CPU reference
/// polygonizer's cells, `vistel_polygonize::extract_linear`) or marching cubes with the case
/// table of `vistel_polygonize::cubes` (a third of the vertices, the cells of the skins the
/// meeting draws, `vistel_polygonize::extract_linear_cubes`).
pub use vistel_polygonize::Cells;

/// Marching cubes' table as `shaders/extract.wgsl` reads it (`cube_table`): 257 words where
/// each sign case's triangles start (case `c` spans words `table[c]..table[c + 1]`), then
/// one word per triangle — its three edges as corner pairs, inside corner first, 3 bits a
/// corner (edge `q` at bits `6q..6q + 5`) — from `vistel_polygonize::cubes`.
pub fn cube_table() -> Vec<u32> {
    let mut starts = Vec::with_capacity(257);
    let mut triangles = Vec::new();
    for case in 0..=255u8 {
        starts.push(257 + triangles.len() as u32);
        for t in vistel_polygonize::cubes::case_triangles_of(case) {
            let word =
                t.iter().enumerate().fold(0u32, |w, (q, &(a, b))| w | (u32::from(a) | u32::from(b) << 3) << (6 * q));
            triangles.push(word);
        }
    }
    starts.push(257 + triangles.len() as u32);
    starts.extend(triangles);
    starts
}

/// The extraction pipelines.
#[derive(Debug)]
pub struct ExtractStage {
    /// How the cells are cut.
    cells: Cells,
    /// Marching cubes' table ([`cube_table`]), bound to both extraction entry points.
    table: wgpu::Buffer,
    classify: wgpu::ComputePipeline,
    plan: wgpu::ComputePipeline,
    extract: wgpu::ComputePipeline,
    /// `extract` built with `WITH_NORMALS = false`: twelve words per triangle, no render
    /// vertices (see [`ExtractStage::run_with_values`]).
    welding: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

impl ExtractStage {
    /// Builds the pipelines of marching tetrahedra.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Self::with_cells(ctx, Cells::Tetrahedra)
    }

    /// Builds the pipelines that cut cells as `cells` says.
    pub fn with_cells(ctx: &GpuContext, cells: Cells) -> Result<Self> {
        let module = crate::shader::module(&ctx.device, "extract.wgsl")?;
        let pipeline = |entry: &str, constants: &[(&str, f64)]| {
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
                cache: None,
            })
        };
        let entry = match cells {
            Cells::Tetrahedra => "extract",
            Cells::Cubes => "extract_cubes",
        };
        let table = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("marching cubes table"),
            contents: bytemuck::cast_slice(&cube_table()),
            usage: wgpu::BufferUsages::STORAGE,
        });
        Ok(ExtractStage {
            cells,
            table,
            classify: pipeline("classify", &[]),
            plan: pipeline("plan", &[]),
            extract: pipeline(entry, &[]),
            welding: pipeline(entry, &[("WITH_NORMALS", 0.0)]),
            finish: pipeline("finish", &[]),
        })
    }

    /// How this stage cuts its cells.
    pub fn cells(&self) -> Cells {
        self.cells
    }

    /// Extracts the surfaces of all `grids` in one dispatch, starting with room for
    /// `capacity` triangles and growing (doubling past what the GPU counted) until all fit,
    /// and reads the triangles back.
    pub fn run(&self, ctx: &GpuContext, grids: &[SampledGrid], capacity: u32) -> Result<Extracted> {
        let surface = self.run_on_gpu(ctx, grids, capacity)?;
        self.read_back(ctx, surface)
    }

    /// The triangles and draw arguments of a surface left on the GPU, read back.
    pub fn read_back(&self, ctx: &GpuContext, surface: Option<GpuSurface>) -> Result<Extracted> {
        let Some(s) = surface else {
            return Ok(Extracted { draw_args: [0, 1, 0, 0], attempts: 0, ..Default::default() });
        };
        // Only the triangles made come back, not the whole (grown) output buffer.
        let record = s.output.triangle_bytes();
        let bytes = if s.triangles == 0 {
            Vec::new()
        } else {
            ctx.read_buffer(&copy_back_prefix(ctx, &s.vertices, s.triangles as u64 * record))?
        };
        let whole = &bytes[..bytes.len() - bytes.len() % record as usize];
        let (triangles, vertices, keys) = if s.output == ExtractOutput::Welding {
            let words: Vec<u32> = bytemuck::pod_collect_to_vec(whole);
            let records = words.chunks_exact(12).take(s.triangles as usize);
            let corner = |w: &[u32], q: usize| [0, 1, 2].map(|k| f32::from_bits(w[3 * q + k]));
            let triangles = records.clone().map(|w| ([0, 1, 2].map(|q| corner(w, q)), w[9])).collect();
            let keys = records.map(|w| (u64::from(w[10]) << 8) | u64::from(w[11])).collect();
            (triangles, Vec::new(), keys)
        } else {
            let vertices: Vec<vistel_scene::Vertex> =
                bytemuck::pod_collect_to_vec(whole).into_iter().take(3 * s.triangles as usize).collect();
            let triangles = vertices
                .chunks_exact(3)
                .map(|v| ([v[0].position, v[1].position, v[2].position], v[0].uv[0] as u32))
                .collect();
            (triangles, vertices, Vec::new())
        };
        let draw = ctx.read_buffer(&copy_back(ctx, &s.draw))?;
        let draw_args = bytemuck::cast_slice::<u8, u32>(&draw).try_into().unwrap_or([0; 4]);
        Ok(Extracted { triangles, vertices, keys, attempts: s.attempts, draw_args })
    }

    /// [`ExtractStage::run`] without reading the triangles back: they stay on the GPU, ready
    /// to draw. `None` when the grids have no cells.
    pub fn run_on_gpu(&self, ctx: &GpuContext, grids: &[SampledGrid], capacity: u32) -> Result<Option<GpuSurface>> {
        for (g, grid) in grids.iter().enumerate() {
            let count: u64 = grid.points.iter().map(|&n| n as u64).product();
            if grid.values.len() as u64 != count {
                return Err(GpuError::InvalidInput(format!(
                    "grid {g}: {}×{}×{} points need as many values (got {})",
                    grid.points[0],
                    grid.points[1],
                    grid.points[2],
                    grid.values.len()
                )));
            }
        }
        let shapes: Vec<GridShape> = grids.iter().map(SampledGrid::shape).collect();
        let values: Vec<f32> = grids.iter().flat_map(|g| g.values.iter().copied()).collect();
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        if std::mem::size_of_val(values.as_slice()) as u64 > limit {
            return Err(GpuError::InvalidInput(format!("{} samples exceed the device's storage limit", values.len())));
        }
        let value_buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract values"),
            contents: bytemuck::cast_slice(if values.is_empty() { &[0.0f32][..] } else { &values }),
            usage: wgpu::BufferUsages::STORAGE,
        });
        self.run_with_values(ctx, &shapes, &value_buf, capacity, ExtractOutput::Drawable)
    }

    /// Extracts grids whose values are already on the GPU (`values`: the grids' samples one
    /// after another, x fastest — as `FieldStage::evaluate_on_gpu` leaves them), so a frame's
    /// field evaluation and extraction never pass through the CPU, writing `output`: a
    /// surface to draw, or for a caller that welds the triangles' positions and keeps nothing
    /// else ([`ExtractOutput::Welding`]) the same triangles and positions with where each came
    /// from ([`Extracted::keys`]) and no render vertices (no normals, a third of the bytes).
    /// `None` when the grids have no cells.
    pub fn run_with_values(
        &self,
        ctx: &GpuContext,
        grids: &[GridShape],
        values: &wgpu::Buffer,
        capacity: u32,
        output: ExtractOutput,
    ) -> Result<Option<GpuSurface>> {
        let mut descs = Vec::with_capacity(grids.len());
        let (mut samples, mut cells): (u64, u64) = (0, 0);
        for (g, grid) in grids.iter().enumerate() {
            let [nx, ny, nz] = grid.points;
            if nx < 2 || ny < 2 || nz < 2 {
                return Err(GpuError::InvalidInput(format!("grid {g}: {nx}×{ny}×{nz} points (at least 2 per axis)")));
            }
            if !(grid.cell.is_finite() && grid.cell > 0.0) || grid.origin.iter().any(|v| !v.is_finite()) {
                return Err(GpuError::InvalidInput(format!("grid {g}: origin and cell must be finite, cell positive")));
            }
            let offset = u32::try_from(samples).map_err(|_| GpuError::InvalidInput("too many samples".into()))?;
            let first = u32::try_from(cells).map_err(|_| GpuError::InvalidInput("too many cells".into()))?;
            descs.push(GridDesc {
                origin_cell: [grid.origin[0], grid.origin[1], grid.origin[2], grid.cell],
                points: [nx, ny, nz, offset],
                first_cell: [first, 0, 0, 0],
                color: grid.color,
            });
            samples += nx as u64 * ny as u64 * nz as u64;
            cells += (nx as u64 - 1) * (ny as u64 - 1) * (nz as u64 - 1);
        }
        if 4 * samples > values.size() {
            return Err(GpuError::InvalidInput(format!(
                "{samples} samples need {} bytes of values; the buffer has {}",
                4 * samples,
                values.size()
            )));
        }
        let cells = u32::try_from(cells).map_err(|_| GpuError::InvalidInput("too many cells".into()))?;
        if cells == 0 {
            return Ok(None);
        }
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        let grid_buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract grids"),
            contents: bytemuck::cast_slice(&descs),
            usage: wgpu::BufferUsages::STORAGE,
        });
        // The most triangles a buffer may hold on this device.
        let extract = match output {
            ExtractOutput::Drawable => &self.extract,
            ExtractOutput::Welding => &self.welding,
        };
        let record = output.triangle_bytes();
        let most = (limit / record).clamp(1, u32::MAX as u64) as u32;
        let mut capacity = capacity.clamp(1, most);
        for attempt in 1.. {
            let (made, overflow, vertices, draw) = self.dispatch(
                ctx,
                extract,
                (&grid_buf, values),
                (descs.len() as u32, cells),
                (capacity, u64::from(capacity) * record),
            )?;
            if !overflow {
                return Ok(Some(GpuSurface { vertices, draw, triangles: made, attempts: attempt, output }));
            }
            if capacity >= most {
                return Err(GpuError::InvalidInput(format!("{made} triangles exceed the device's storage limit")));
            }
            capacity = made.saturating_mul(2).clamp(capacity.saturating_add(1), most);
        }
        unreachable!("the loop returns")
    }

    /// One attempt: (triangles counted, overflowed, vertex buffer, draw argument buffer).
    fn dispatch(
        &self,
        ctx: &GpuContext,
        extract: &wgpu::ComputePipeline,
        (grid_buf, value_buf): (&wgpu::Buffer, &wgpu::Buffer),
        (grids, cells): (u32, u32),
        (capacity, bytes): (u32, u64),
    ) -> Result<(u32, bool, wgpu::Buffer, wgpu::Buffer)> {
        let d = &ctx.device;
        let storage = |label, size: u64| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::INDIRECT
                    | wgpu::BufferUsages::VERTEX,
                mapped_at_creation: false,
            })
        };
        let tri_buf = storage("extract triangles", bytes);
        let counter = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract counter"),
            contents: bytemuck::cast_slice(&[0u32; 3]),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        // The crossed cells (at most all of them) and the extraction's workgroups.
        let crossed = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("extract crossed cells"),
            size: 4 * u64::from(cells.max(1)),
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let work = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("extract workgroups"),
            size: 12,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
            mapped_at_creation: false,
        });
        let params = ExtractParams { grids, cells, capacity, pad: 0 };
        let param_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("extract params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let draw = storage("extract draw args", 16);
        let entries = [grid_buf, value_buf, &tri_buf, &counter, &param_buf, &draw, &crossed, &work, &self.table];
        // Each entry point binds only what it uses (layouts are derived from the shader).
        let bind = |pipeline: &wgpu::ComputePipeline, used: &[u32]| {
            let layout = pipeline.get_bind_group_layout(0);
            let e: Vec<wgpu::BindGroupEntry> = used
                .iter()
                .map(|&i| wgpu::BindGroupEntry { binding: i, resource: entries[i as usize].as_entire_binding() })
                .collect();
            d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("extract"), layout: &layout, entries: &e })
        };
        let (classify, plan) = (bind(&self.classify, &[0, 1, 3, 4, 6]), bind(&self.plan, &[3, 7]));
        let (triangles, finish) = (bind(extract, &[0, 1, 2, 3, 4, 6, 8]), bind(&self.finish, &[3, 4, 5]));
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("extract") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            // Every cell, in rows of 65,535 workgroups.
            pass.set_pipeline(&self.classify);
            pass.set_bind_group(0, &classify, &[]);
            let groups = cells.div_ceil(64);
            let (x, y) = if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) };
            pass.dispatch_workgroups(x, y, 1);
            pass.set_pipeline(&self.plan);
            pass.set_bind_group(0, &plan, &[]);
            pass.dispatch_workgroups(1, 1, 1);
            // The crossed cells, as many as `plan` counted.
            pass.set_pipeline(extract);
            pass.set_bind_group(0, &triangles, &[]);
            pass.dispatch_workgroups_indirect(&work, 0);
            pass.set_pipeline(&self.finish);
            pass.set_bind_group(0, &finish, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        // Only the counter comes back (to know whether everything fitted).
        let c = ctx.read_buffer(&copy_back(ctx, &counter))?;
        let c: &[u32] = bytemuck::cast_slice(&c);
        let (made, overflow) = (c.first().copied().unwrap_or(0), c.get(1).copied().unwrap_or(0) != 0);
        Ok((made, overflow, tri_buf, draw))
    }
}

const _: () =
    assert!(ExtractOutput::Drawable.triangle_bytes() == 3 * std::mem::size_of::<vistel_scene::Vertex>() as u64);

/// A mappable copy of `buffer` (copied on the queue).
pub(crate) fn copy_back(ctx: &GpuContext, buffer: &wgpu::Buffer) -> wgpu::Buffer {
    copy_back_prefix(ctx, buffer, buffer.size())
}

/// A mappable copy of the first `bytes` of `buffer` (rounded up to the copy alignment, at
/// most the whole buffer): what was written of an output sized for more.
pub(crate) fn copy_back_prefix(ctx: &GpuContext, buffer: &wgpu::Buffer, bytes: u64) -> wgpu::Buffer {
    let size = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT).clamp(wgpu::COPY_BUFFER_ALIGNMENT, buffer.size());
    let back = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("extract read-back"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("copy back") });
    enc.copy_buffer_to_buffer(buffer, 0, &back, 0, size);
    ctx.queue.submit([enc.finish()]);
    back
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cube_table_holds_every_case_as_the_cpu_has_it() {
        let t = cube_table();
        assert_eq!(t[0], 257, "case 0 starts right after the offsets");
        for case in 0..=255u8 {
            let (first, last) = (t[case as usize] as usize, t[case as usize + 1] as usize);
            let words = &t[first..last];
            let cpu = vistel_polygonize::cubes::case_triangles_of(case);
            assert_eq!(words.len(), cpu.len(), "case {case:08b}");
            for (&w, tri) in words.iter().zip(cpu) {
                assert_eq!(w >> 18, 0, "case {case:08b}: no flip bit, nothing above it");
                let decoded: Vec<(u8, u8)> =
                    (0..3).map(|q| (((w >> (6 * q)) & 7) as u8, ((w >> (6 * q + 3)) & 7) as u8)).collect();
                assert_eq!(decoded, tri.to_vec(), "case {case:08b}");
            }
        }
        assert_eq!(*t.get(256).unwrap_or(&0) as usize, t.len(), "the last offset ends the table");
    }
}
