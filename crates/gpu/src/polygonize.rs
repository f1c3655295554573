//! The paper's polygonization with its per-frame grid work on the GPU: every region grid of
//! a frame — field from the baked joint grids (`shaders/field_grid.wgsl`), then marching
//! tetrahedra (`shaders/extract.wgsl`) on the values where they lie — in two dispatches,
//! read back once; the CPU cuts the surfaces to their regions and zippers them to the
//! retained faces (`vistel_polygonize::polygonize_regions_with`). Against the CPU reference
//! ([`vistel_polygonize::CpuSurfaces`]) two things differ: vertices are placed by linear
//! interpolation along cell edges of the ratio form of the field ([`FieldForm::Ratio`],
//! nearly linear, so close to the surface without refinement), not refined onto the field;
//! and objects are evaluated without contact deformation (the eyes against the head).

use crate::device::GpuContext;
use crate::extract::{ExtractStage, GridShape};
use crate::field_grid::{FieldForm, FieldJob, FieldStage, ResidentGrids};
use glam::DVec3;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, PosedBody};
use vistel_polygonize::{CpuSurfaces, RegionGrid, RegionSurfaces, Surfaces, TriangleMesh};

/// What the GPU did over the frames it polygonized.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpuRunStats {
    /// Frames (region batches) polygonized on the GPU.
    pub batches: usize,
    /// Grid points evaluated.
    pub points: u64,
    /// Triangles extracted (before cutting to the regions).
    pub triangles: u64,
    /// Field lookups that fell outside every baked box (read as outside the segment).
    pub misses: u64,
    /// Wall time of the GPU work including upload and read-back.
    pub gpu_time: Duration,
    /// Batches the GPU refused (an error), made on the CPU instead, with the last error.
    pub cpu_fallbacks: usize,
    /// The last error, if any.
    pub last_error: Option<String>,
}

/// The region surfaces of one avatar made on the GPU.
#[derive(Debug)]
pub struct GpuSurfaces<'a> {
    ctx: &'a GpuContext,
    body: &'a Body,
    grids: &'a ResidentGrids,
    avatar: usize,
    density: vistel_field::Density,
    field: FieldStage,
    extract: ExtractStage,
    stats: Mutex<GpuRunStats>,
}

impl<'a> GpuSurfaces<'a> {
    /// Surfaces of `body`, whose baked grids are avatar `avatar` of `grids`.
    pub fn new(ctx: &'a GpuContext, body: &'a Body, grids: &'a ResidentGrids, avatar: usize) -> crate::Result<Self> {
        Ok(GpuSurfaces {
            ctx,
            body,
            grids,
            avatar,
            density: body
                .segments
                .first()
                .and_then(|s| s.primitive.density(0))
                .unwrap_or(vistel_field::Density::Wyvill),
            field: FieldStage::new(ctx)?,
            extract: ExtractStage::new(ctx)?,
            stats: Mutex::new(GpuRunStats::default()),
        })
    }

    /// What the GPU has done so far.
    pub fn stats(&self) -> GpuRunStats {
        self.stats.lock().map(|s| s.clone()).unwrap_or_default()
    }

    fn on_gpu(&self, posed: &PosedBody, grids: &[RegionGrid]) -> crate::Result<(Vec<TriangleMesh>, u64, u64, u32)> {
        let jobs: Vec<FieldJob> = grids
            .iter()
            .map(|g| {
                let segments = self
                    .body
                    .objects
                    .get(g.object)
                    .map(|o| {
                        o.segments
                            .iter()
                            .filter_map(|&s| {
                                let (r, t) = posed.skinning(self.body.segments.get(s)?.bone.index())?;
                                Some((s, r, t))
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                FieldJob {
                    origin: g.grid.origin,
                    cell: g.grid.cell,
                    points: g.grid.points.map(|n| n.min(u32::MAX as usize) as u32),
                    threshold: self.body.threshold,
                    avatar: self.avatar,
                    segments,
                    form: FieldForm::Ratio,
                    density: self.density,
                }
            })
            .collect();
        let points: u64 = jobs.iter().map(|j| j.point_count() as u64).sum();
        let Some(values) = self.field.evaluate_on_gpu(self.ctx, self.grids, &jobs)? else {
            return Ok((vec![TriangleMesh::default(); grids.len()], 0, 0, 0));
        };
        let shapes: Vec<GridShape> = jobs
            .iter()
            .map(|j| GridShape {
                origin: j.origin.as_vec3().to_array(),
                cell: j.cell as f32,
                points: j.points,
                color: [1.0; 4],
            })
            .collect();
        let capacity = (points / 8).clamp(1024, 4 << 20) as u32;
        let surface = self.extract.run_with_values(self.ctx, &shapes, &values.values, capacity)?;
        let got = self.extract.read_back(self.ctx, surface)?;
        let misses = bytemuck::cast_slice::<u8, u32>(
            &self.ctx.read_buffer(&crate::extract::copy_back(self.ctx, &values.misses))?,
        )
        .first()
        .copied()
        .unwrap_or(0);
        // Weld each grid's triangle soup: a vertex on an edge is computed from the same two
        // samples by every cell that shares the edge, so equal positions are bit-equal.
        // The atomic append leaves the triangles in a different order each run; sorted, the
        // welded meshes (and so the cutting and zippering after) are the same every time.
        let mut soup = got.triangles;
        soup.sort_unstable_by_key(|(t, g)| (*g, t.map(|p| p.map(f32::to_bits))));
        let mut meshes = vec![TriangleMesh::default(); grids.len()];
        let mut index: Vec<HashMap<[u32; 3], u32>> = vec![HashMap::new(); grids.len()];
        for (tri, g) in &soup {
            let (Some(mesh), Some(map)) = (meshes.get_mut(*g as usize), index.get_mut(*g as usize)) else { continue };
            let t = tri.map(|p| {
                *map.entry(p.map(f32::to_bits)).or_insert_with(|| {
                    mesh.positions.push(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                    mesh.positions.len() as u32 - 1
                })
            });
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                mesh.triangles.push(t);
            }
        }
        Ok((meshes, points, soup.len() as u64, misses))
    }
}

impl RegionSurfaces for GpuSurfaces<'_> {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        let start = Instant::now();
        match self.on_gpu(posed, grids) {
            Ok((meshes, points, triangles, misses)) => {
                if let Ok(mut s) = self.stats.lock() {
                    s.batches += 1;
                    s.points += points;
                    s.triangles += triangles;
                    s.misses += misses as u64;
                    s.gpu_time += start.elapsed();
                }
                Surfaces { meshes, field_time: Duration::ZERO }
            }
            Err(e) => {
                tracing::warn!("GPU polygonization failed ({e}); this frame's regions are made on the CPU");
                if let Ok(mut s) = self.stats.lock() {
                    s.cpu_fallbacks += 1;
                    s.last_error = Some(e.to_string());
                }
                CpuSurfaces.surfaces(posed, grids)
            }
        }
    }
}
