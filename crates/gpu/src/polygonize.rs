//! The paper's polygonization with its per-frame grid work on the GPU: every region grid of
//! a frame — field from the baked joint grids (`shaders/field_grid.wgsl`), then marching
//! tetrahedra, or for the skins the meeting draws marching cubes ([`GpuSurfaces::drawn`]),
//! on the values where they lie (`shaders/extract.wgsl`) — in two dispatches, read back
//! once; the CPU cuts the surfaces to their regions and zippers them to the retained faces
//! (`vistel_polygonize::polygonize_regions_with`). Against the CPU reference
//! ([`vistel_polygonize::CpuSurfaces`], or [`vistel_polygonize::DrawnSurfaces`]), vertices
//! are placed along cell edges from the samples of the ratio form of the field
//! ([`FieldForm::Ratio`], nearly linear) — the nearer of the linear zero and the zero
//! extrapolated from the inside, see `vistel_polygonize::extract_linear` — and then moved
//! onto the field along their edges on the GPU by secant steps on the same ratio form once
//! the CPU has welded them (`refine` in the field shader, [`FieldStage::refine`]: one
//! invocation per vertex, not per triangle corner), as the CPU path refines its own:
//! the field is the baked grids' there too. The two differ in precision (`f32` against
//! `f64`) and where a lookup misses a baked box (the GPU leaves that vertex where linear
//! placement put it; the CPU evaluates the segment exactly).
//!
//! Contact between objects (the eyes in their sockets, `ObjectSet::deformed`) is not in the
//! field shader. The points of a grid within a contact partner's bounds — the only ones the
//! contact law changes — are evaluated on the CPU, as the points outside every baked box
//! are, and patched before extraction (`contact_points`); the vertices there, where the
//! deformed field is far from linear, are moved onto it along their edges after welding
//! (`refine_in_contact`). An eye and the skin around it come out as the CPU path makes them.

use crate::device::GpuContext;
use crate::extract::{Cells, ExtractOutput, ExtractStage, GridShape};
use crate::field_grid::{FieldForm, FieldJob, FieldStage, ResidentGrids};
use glam::DVec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use vistel_avatar::{Body, PosedBody};
use vistel_polygonize::tetra::{DISPLAY_REFINE_STEP, REFINE_STEP};
use vistel_polygonize::{
    CpuSurfaces, DrawnSurfaces, RegionGrid, RegionSurfaces, Surfaces, TriangleMesh, extract_linear_as,
};

/// What the GPU did over the frames it polygonized.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpuRunStats {
    /// Frames (region batches) polygonized on the GPU.
    pub batches: usize,
    /// Grid points evaluated.
    pub points: u64,
    /// Triangles extracted (before cutting to the regions).
    pub triangles: u64,
    /// Field lookups that fell outside every baked box.
    pub misses: u64,
    /// Grid points evaluated again on the CPU (as the CPU path does) and their values
    /// patched on the GPU before extraction: those with such a lookup, and those within a
    /// contact partner's bounds (`contact_points`).
    pub patched: u64,
    /// Of the sampled grid points, those within a contact partner's bounds (the eyes and the
    /// skin around them), whose contact-deformed values came from the CPU.
    pub contact_points: u64,
    /// Vertices within a contact partner's bounds moved onto the deformed field on the CPU
    /// (`refine_in_contact`).
    pub contact_refined: u64,
    /// Vertices of grids with missed lookups that the GPU's refinement left off the surface,
    /// moved onto the CPU path's field (`refine_missed`).
    pub missed_refined: u64,
    /// Wall time of the GPU work including upload and read-back.
    pub gpu_time: Duration,
    /// Of it: the field (placements and bricks uploaded, evaluated, the missed points read
    /// back and patched).
    pub field_time: Duration,
    /// The extraction (until its counter is read back).
    pub extract_time: Duration,
    /// Refining the welded vertices onto the field on the GPU: upload, dispatch, read-back.
    pub refine_time: Duration,
    /// Reading the triangles back.
    pub read_time: Duration,
    /// Welding them into meshes, and moving the vertices in contact and those the GPU's
    /// refinement left off the surface (on the CPU).
    pub weld_time: Duration,
    /// Bytes uploaded per batch, summed: placements, jobs, grid descriptions, parameters,
    /// patched values, the welded vertices to refine and their grids.
    pub bytes_up: u64,
    /// Bytes read back, summed: triangles, counters, missed points, refined vertices.
    pub bytes_down: u64,
    /// Extraction dispatches, summed: one per batch, and one more each time the triangles
    /// overflowed the buffer and it was grown (see [`GpuSurfaces`]).
    pub extractions: usize,
    /// Batches the GPU refused (an error), made on the CPU instead, with the last error;
    /// and, once it gave up, every batch after.
    pub cpu_fallbacks: usize,
    /// The last error, if any.
    pub last_error: Option<String>,
    /// True once [`GIVE_UP_AFTER`] batches in a row failed: the GPU is not asked again (a
    /// lost device would otherwise be tried, and warned about, every frame). Read from the
    /// surfaces' count of failures by [`GpuSurfaces::stats`].
    pub gave_up: bool,
}

/// Failed batches in a row after which a [`GpuSurfaces`] makes every batch on the CPU (more
/// than a frame's attempts, so one bad frame does not turn the GPU off).
pub const GIVE_UP_AFTER: usize = 8;

impl GpuRunStats {
    /// Adds one batch's counts and times (`batch`'s fallbacks and error are not counted:
    /// a batch the GPU made has none).
    fn add(&mut self, batch: &GpuRunStats) {
        self.batches += batch.batches;
        self.points += batch.points;
        self.triangles += batch.triangles;
        self.misses += batch.misses;
        self.patched += batch.patched;
        self.refine_time += batch.refine_time;
        self.contact_points += batch.contact_points;
        self.contact_refined += batch.contact_refined;
        self.missed_refined += batch.missed_refined;
        self.gpu_time += batch.gpu_time;
        self.field_time += batch.field_time;
        self.extract_time += batch.extract_time;
        self.read_time += batch.read_time;
        self.weld_time += batch.weld_time;
        self.bytes_up += batch.bytes_up;
        self.bytes_down += batch.bytes_down;
        self.extractions += batch.extractions;
    }
}

/// What a [`GpuSurfaces`] works with: borrowed for its lifetime (a bench, a test, one
/// command), or shared (a long-lived client's maker, [`GpuSurfaces::drawn_shared`]).
#[derive(Debug)]
enum Held<'a, T> {
    Borrowed(&'a T),
    Shared(Arc<T>),
}

impl<T> std::ops::Deref for Held<'_, T> {
    type Target = T;

    fn deref(&self) -> &T {
        match self {
            Held::Borrowed(t) => t,
            Held::Shared(t) => t,
        }
    }
}

/// The region surfaces of the avatars of a [`ResidentGrids`] made on the GPU, a whole batch
/// of bodies in one field dispatch and one extraction dispatch.
#[derive(Debug)]
pub struct GpuSurfaces<'a> {
    ctx: Held<'a, GpuContext>,
    /// Per avatar (as uploaded): the body and its density.
    bodies: Vec<(Held<'a, Body>, vistel_field::Density)>,
    grids: Held<'a, ResidentGrids>,
    field: FieldStage,
    extract: ExtractStage,
    /// For skins made to be drawn ([`GpuSurfaces::drawn`]): the share of the cell under which
    /// their short edges collapse, the cells cut by marching cubes.
    display_share: Option<f64>,
    stats: Mutex<GpuRunStats>,
    /// Batches the GPU refused since the last it made.
    failures_in_a_row: std::sync::atomic::AtomicUsize,
    /// Triangles per grid point of the last batch: the next batch's triangle buffer is
    /// sized from it (a buffer too small costs the whole extraction again).
    density_of_triangles: Mutex<f64>,
}

/// Triangles per grid point a first batch's buffer is sized for (a seated meeting's regions
/// make about 0.35).
const FIRST_TRIANGLES_PER_POINT: f64 = 0.5;

/// The least triangles per point a buffer is sized for, whatever the batch before made (a
/// batch of nearly empty grids must not leave the next one a buffer it overflows).
const LEAST_TRIANGLES_PER_POINT: f64 = 0.125;

/// How much room over the last batch's triangles per point the next batch's buffer leaves.
const TRIANGLE_HEADROOM: f64 = 1.25;

impl<'a> GpuSurfaces<'a> {
    /// Surfaces of `bodies`, whose baked grids were uploaded as `grids` in the same order
    /// (the avatar index of a batch item is its index here), by marching tetrahedra: the
    /// twin of [`CpuSurfaces`].
    pub fn new(ctx: &'a GpuContext, bodies: &[&'a Body], grids: &'a ResidentGrids) -> crate::Result<Self> {
        let bodies = bodies.iter().map(|&b| Held::Borrowed(b)).collect();
        Self::with_display_share(Held::Borrowed(ctx), bodies, Held::Borrowed(grids), None)
    }

    /// [`GpuSurfaces::new`] for skins made to be drawn, the twin of [`DrawnSurfaces`] of
    /// `share`: cells cut by marching cubes, the retained faces drawn from the layout's
    /// display shapes and the skin's edges under `share` of the cell collapsed after zipping
    /// (`vistel_polygonize::polygonize_regions_batch_for_display`).
    pub fn drawn(
        ctx: &'a GpuContext,
        bodies: &[&'a Body],
        grids: &'a ResidentGrids,
        share: f64,
    ) -> crate::Result<Self> {
        let bodies = bodies.iter().map(|&b| Held::Borrowed(b)).collect();
        Self::with_display_share(Held::Borrowed(ctx), bodies, Held::Borrowed(grids), Some(share))
    }

    /// [`GpuSurfaces::drawn`] holding what it works with instead of borrowing it, for a maker
    /// that lives as long as a client does (its own context, the avatar's body and grids).
    pub fn drawn_shared(
        ctx: Arc<GpuContext>,
        bodies: Vec<Arc<Body>>,
        grids: Arc<ResidentGrids>,
        share: f64,
    ) -> crate::Result<GpuSurfaces<'static>> {
        let bodies = bodies.into_iter().map(Held::Shared).collect();
        GpuSurfaces::with_display_share(Held::Shared(ctx), bodies, Held::Shared(grids), Some(share))
    }

    fn with_display_share(
        ctx: Held<'a, GpuContext>,
        bodies: Vec<Held<'a, Body>>,
        grids: Held<'a, ResidentGrids>,
        display_share: Option<f64>,
    ) -> crate::Result<Self> {
        let density =
            |b: &Body| b.segments.first().and_then(|s| s.primitive.density(0)).unwrap_or(vistel_field::Density::Wyvill);
        let field = FieldStage::new(&ctx)?;
        let extract =
            ExtractStage::with_cells(&ctx, if display_share.is_some() { Cells::Cubes } else { Cells::Tetrahedra })?;
        Ok(GpuSurfaces {
            bodies: bodies
                .into_iter()
                .map(|b| {
                    let d = density(&b);
                    (b, d)
                })
                .collect(),
            ctx,
            grids,
            field,
            extract,
            display_share,
            stats: Mutex::new(GpuRunStats::default()),
            failures_in_a_row: std::sync::atomic::AtomicUsize::new(0),
            density_of_triangles: Mutex::new(FIRST_TRIANGLES_PER_POINT),
        })
    }

    /// What the GPU has done so far.
    pub fn stats(&self) -> GpuRunStats {
        let s = self.stats.lock().map(|s| s.clone()).unwrap_or_default();
        GpuRunStats { gave_up: self.gave_up(), ..s }
    }

    /// Where refinement stops, as the CPU path's twin does: [`REFINE_STEP`] for the
    /// reference, [`DISPLAY_REFINE_STEP`] for skins made to be drawn.
    fn refine_step(&self) -> f64 {
        if self.display_share.is_some() { DISPLAY_REFINE_STEP } else { REFINE_STEP }
    }

    /// True once [`GIVE_UP_AFTER`] batches in a row failed.
    fn gave_up(&self) -> bool {
        self.failures_in_a_row.load(std::sync::atomic::Ordering::Relaxed) >= GIVE_UP_AFTER
    }

    /// A batch made on the CPU instead (the twin of the GPU's surfaces), counted.
    fn on_cpu(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        if let Ok(mut s) = self.stats.lock() {
            s.cpu_fallbacks += 1;
        }
        let cpu: &dyn RegionSurfaces = match self.display_share {
            Some(share) => &DrawnSurfaces { share },
            None => &CpuSurfaces,
        };
        batch.iter().map(|(_, posed, grids)| cpu.surfaces(posed, grids)).collect()
    }

    /// The field jobs of a batch: one per region grid, items in order.
    fn jobs(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> crate::Result<Vec<FieldJob>> {
        let mut jobs: Vec<FieldJob> = Vec::new();
        for &(avatar, posed, grids) in batch {
            let (body, density) = self
                .bodies
                .get(avatar)
                .map(|(b, d)| (&**b, *d))
                .ok_or_else(|| crate::GpuError::InvalidInput(format!("no avatar {avatar} on the GPU")))?;
            for g in grids {
                let segments: Vec<_> = body
                    .objects
                    .get(g.object)
                    .map(|o| {
                        o.segments
                            .iter()
                            .filter_map(|&s| {
                                let (r, t) = posed.skinning(body.segments.get(s)?.bone.index())?;
                                Some((s, r, t))
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                let creases = posed.creases(g.object);
                // The object's graph numbers its segments, then its creases, as the job does
                // (every segment of the object is placed).
                let blends = posed
                    .objects()
                    .objects()
                    .get(g.object)
                    .and_then(|o| o.blend_graph())
                    .filter(|gr| gr.len() == segments.len() + creases.len())
                    .cloned();
                jobs.push(FieldJob {
                    stretches: posed.stretches(),
                    creases,
                    blends,
                    origin: g.grid.origin,
                    cell: g.grid.cell,
                    points: g.grid.points.map(|n| n.min(u32::MAX as usize) as u32),
                    threshold: body.threshold,
                    avatar,
                    segments,
                    form: FieldForm::Ratio,
                    density,
                    near: g.region.clone(),
                });
            }
        }
        Ok(jobs)
    }

    /// The CPU reference of [`GpuSurfaces::surfaces_batch`]: the same field jobs evaluated by
    /// `field_grid::evaluate_cpu` against `baked` (the avatars in upload order), the missed
    /// points and the points in contact patched the same way, extracted by
    /// `extract_linear_as` with the stage's cells (marching cubes for
    /// [`GpuSurfaces::drawn`]), welded and moved in contact the same way. Per item, per grid.
    pub fn reference(
        &self,
        baked: &[&vistel_avatar::BakedBody],
        batch: &[(usize, &PosedBody, &[RegionGrid])],
    ) -> crate::Result<Vec<Vec<TriangleMesh>>> {
        let jobs = self.jobs(batch)?;
        let sources = job_sources(batch);
        let mut meshes = Vec::with_capacity(jobs.len());
        for (job, &(posed, object)) in jobs.iter().zip(&sources) {
            let field = crate::field_grid::evaluate_cpu(baked, std::slice::from_ref(job));
            let mut values = field.values;
            // The missed points and the points in contact as the GPU path patches them.
            let contact = vec![contact_boxes(posed, object)];
            let missed = field.missed_points;
            let mut patch = missed.clone();
            patch.extend(contact_points(std::slice::from_ref(job), &contact));
            for &i in &patch {
                if let Some(v) = values.get_mut(i as usize) {
                    *v = exact_value(job, posed, object, i as u64);
                }
            }
            let grid = job.grid();
            let baked_body = baked.get(job.avatar).copied();
            let value = |q: DVec3| {
                let (v, misses) = crate::field_grid::value_cpu(baked_body?, job, q.as_vec3().as_dvec3());
                (misses == 0).then_some(f64::from(v))
            };
            let skip = refine_skip_boxes(job, &contact[0]);
            let stop = self.refine_step();
            let soup: Vec<SoupTriangle> = extract_linear_as(&grid, &values, self.extract.cells())
                .into_iter()
                .enumerate()
                .map(|(k, t)| (t.map(|p| p.as_vec3().to_array()), 0, k as u64))
                .collect();
            let mut welded = weld(soup, 1);
            // Each vertex as the GPU holds it (f32), moved as its refinement moves it.
            for m in &mut welded {
                for p in &mut m.positions {
                    let q = crate::field_grid::refine_cpu(job, &values, *p, &value, stop, &skip).unwrap_or(*p);
                    *p = q.as_vec3().as_dvec3();
                }
            }
            refine_in_contact(std::slice::from_ref(job), &[(posed, object)], std::slice::from_ref(&skip), &mut welded);
            refine_missed(std::slice::from_ref(job), &[(posed, object)], &missed, &mut welded);
            meshes.push(welded.pop().unwrap_or_default());
        }
        Ok(per_item(batch, meshes))
    }

    /// Evaluates the `missed` points of `jobs` and the points `contact` lists (value indices
    /// into `values`, sorted) with the CPU path's field — the baked grids where they hold the
    /// point, the exact segment elsewhere, contact included — and writes them into `values`
    /// before extraction: a lookup outside every baked box (a hand resting on a thigh, a bent
    /// neck) otherwise reads as outside the segment, which leaves a dent the retained faces
    /// do not follow and a seam that does not close; and the shader leaves out the contact
    /// between objects, so an eye would sink into its socket. Returns how many points were
    /// patched.
    fn patch(
        &self,
        sources: &[(&PosedBody, usize)],
        jobs: &[FieldJob],
        values: &wgpu::Buffer,
        missed: &crate::field_grid::Missed,
        contact: &[u32],
    ) -> crate::Result<usize> {
        if missed.points.is_empty() && contact.is_empty() {
            return Ok(0);
        }
        if missed.overflow {
            return Err(crate::GpuError::InvalidInput(format!(
                "{} or more grid points fell outside the baked boxes",
                crate::field_grid::MISSED_POINTS
            )));
        }
        // One list: a missed point in contact is evaluated once.
        let mut points: Vec<u32> = missed.points.iter().chain(contact).copied().collect();
        points.sort_unstable();
        points.dedup();
        // Where each job's values start (`sources`: which body and object it samples).
        let mut starts = Vec::with_capacity(jobs.len());
        let mut at = 0u64;
        for j in jobs {
            starts.push(at);
            at += j.point_count() as u64;
        }
        let patches: Vec<(u32, f32)> = points
            .par_iter()
            .filter_map(|&idx| {
                let ji = starts.partition_point(|&s| s <= idx as u64).checked_sub(1)?;
                let (job, &(posed, object)) = (jobs.get(ji)?, sources.get(ji)?);
                Some((idx, exact_value(job, posed, object, idx as u64 - starts[ji])))
            })
            .collect();
        // Runs of consecutive points go up in one write each.
        for run in patches.chunk_by(|a, b| b.0 == a.0 + 1) {
            let run_values: Vec<f32> = run.iter().map(|&(_, v)| v).collect();
            self.ctx.queue.write_buffer(values, 4 * u64::from(run[0].0), bytemuck::cast_slice(&run_values));
        }
        Ok(patches.len())
    }

    /// The batch's surfaces (per item, per grid) and what making them took (all but the
    /// time).
    fn on_gpu(
        &self,
        batch: &[(usize, &PosedBody, &[RegionGrid])],
    ) -> crate::Result<(Vec<Vec<TriangleMesh>>, GpuRunStats)> {
        let jobs = self.jobs(batch)?;
        let points: u64 = jobs.iter().map(|j| j.point_count() as u64).sum();
        let field_start = Instant::now();
        let Some(values) = self.field.evaluate_on_gpu(&self.ctx, &self.grids, &jobs)? else {
            return Ok((per_item(batch, Vec::new()), GpuRunStats { batches: 1, ..Default::default() }));
        };
        let missed = values.read_missed(&self.ctx)?;
        let sources = job_sources(batch);
        let contact_boxes: Vec<Vec<vistel_field::Aabb>> = sources.iter().map(|&(p, o)| contact_boxes(p, o)).collect();
        let contact = contact_points(&jobs, &contact_boxes);
        let patched = self.patch(&sources, &jobs, &values.values, &missed, &contact)?;
        let field_time = field_start.elapsed();
        let shapes: Vec<GridShape> = jobs.iter().map(|j| j.shape([1.0; 4])).collect();
        let per_point =
            self.density_of_triangles.lock().map_or(FIRST_TRIANGLES_PER_POINT, |d| *d).max(LEAST_TRIANGLES_PER_POINT);
        let capacity = (points as f64 * per_point * TRIANGLE_HEADROOM).clamp(1024.0, (4 << 20) as f64) as u32;
        let extract_start = Instant::now();
        let surface =
            self.extract.run_with_values(&self.ctx, &shapes, &values.values, capacity, ExtractOutput::Welding)?;
        let extract_time = extract_start.elapsed();
        let extractions = surface.as_ref().map_or(0, |s| s.attempts as usize);
        if let (Some(made), Ok(mut d)) = (&surface, self.density_of_triangles.lock())
            && points > 0
        {
            *d = made.triangles as f64 / points as f64;
        }
        let read_start = Instant::now();
        let got = self.extract.read_back(&self.ctx, surface)?;
        let read_time = read_start.elapsed();
        let extracted = got.triangles.len() as u64;
        let weld_start = Instant::now();
        let mut meshes = weld(keyed_soup(got), jobs.len());
        let weld_time = weld_start.elapsed();
        // The welded vertices moved onto the field on the GPU, as the CPU path refines its
        // own; those in contact stay for `refine_in_contact`.
        let refine_start = Instant::now();
        let skip: Vec<Vec<vistel_field::Aabb>> =
            jobs.iter().zip(&contact_boxes).map(|(j, boxes)| refine_skip_boxes(j, boxes)).collect();
        // In the order of the bricks they read (grid, then brick): a workgroup's lanes then
        // walk the same segments, which a SIMD rasterizer runs in step.
        let mut order: Vec<(u64, usize, usize)> = meshes
            .iter()
            .enumerate()
            .flat_map(|(g, m)| {
                let job = &jobs[g];
                m.positions.iter().enumerate().map(move |(i, p)| ((g as u64) << 32 | u64::from(job.brick_of(*p)), g, i))
            })
            .collect();
        order.par_sort_unstable_by_key(|o| o.0);
        let mut vertices: Vec<([f32; 3], u32)> =
            order.iter().map(|&(_, g, i)| (meshes[g].positions[i].as_vec3().to_array(), g as u32)).collect();
        let refine_up =
            self.field.refine(&self.ctx, &self.grids, &values, &jobs, &skip, &mut vertices, self.refine_step())?;
        // (They come back as they went up.)
        let refine_down = std::mem::size_of_val(vertices.as_slice()) as u64;
        for (&(_, g, i), (q, _)) in order.iter().zip(vertices) {
            meshes[g].positions[i] = glam::Vec3::from_array(q).as_dvec3();
        }
        let refine_time = refine_start.elapsed();
        let fix_start = Instant::now();
        let refined = refine_in_contact(&jobs, &sources, &skip, &mut meshes);
        let missed_refined = refine_missed(&jobs, &sources, &missed.points, &mut meshes);
        let weld_time = weld_time + fix_start.elapsed();
        let stats = GpuRunStats {
            batches: 1,
            points,
            triangles: extracted,
            misses: missed.lookups as u64,
            patched: patched as u64,
            contact_points: contact.len() as u64,
            contact_refined: refined as u64,
            missed_refined: missed_refined as u64,
            // The field's placements, bricks, zones and parameters; the extraction's grid
            // descriptions (64 bytes each) and parameters; the patched values; the welded
            // vertices and the refinement's grids.
            bytes_up: values.bytes_up + 64 * jobs.len() as u64 + 16 + 4 * patched as u64 + refine_up,
            // The triangles as read for welding, the counters and draw arguments, the missed
            // points' indices, the refined vertices.
            bytes_down: ExtractOutput::Welding.triangle_bytes() * extracted
                + 28
                + 8
                + 4 * missed.points.len() as u64
                + refine_down,
            extractions,
            field_time,
            extract_time,
            refine_time,
            read_time,
            weld_time,
            ..Default::default()
        };
        Ok((per_item(batch, meshes), stats))
    }
}

/// The value of point `local` (in the job's point order) of `job` with the CPU path's field
/// of `posed`'s object `object` (baked grids where they hold the point, the exact segments
/// elsewhere, contact included), in the job's form.
fn exact_value(job: &FieldJob, posed: &PosedBody, object: usize, local: u64) -> f32 {
    let [nx, ny, _] = job.points.map(|n| u64::from(n.max(1)));
    let (i, j, k) = (local % nx, (local / nx) % ny, local / (nx * ny));
    let p = job.position(i as u32, j as u32, k as u32);
    // The object's field is Σf − T.
    job.stored_value(posed.field(object, p).value + job.threshold)
}

/// How far past a contact partner's bounds a grid point is still taken to be in contact
/// (the shader places points in `f32`; a point the law leaves alone is only evaluated twice).
const CONTACT_MARGIN: f64 = 1e-3;

/// The value indices (over all of `jobs`' points, in order) of the sampled points
/// ([`FieldJob::samples`]) that lie within the bounds of a contact partner of the object
/// their job samples, sorted: the contact law `G(Fⱼ)` is zero wherever the partner's field is
/// `−T` (outside its bounds, with a law no wider than `T`), so only these points can differ
/// from the shader's values, which leave contact out. `boxes` holds each job's
/// [`contact_boxes`].
pub(crate) fn contact_points(jobs: &[FieldJob], boxes: &[Vec<vistel_field::Aabb>]) -> Vec<u32> {
    let mut out = Vec::new();
    let mut start = 0u64;
    for (job, boxes) in jobs.iter().zip(boxes) {
        let [nx, ny, nz] = job.points;
        for b in boxes {
            // The index range of the job's points inside the partner's bounds, per axis.
            let range = |axis: usize, n: u32| -> Option<(u32, u32)> {
                let (lo, hi) = (b.min[axis], b.max[axis]);
                let first = ((lo - job.origin[axis]) / job.cell).ceil().max(0.0);
                let last = ((hi - job.origin[axis]) / job.cell).floor().min(f64::from(n) - 1.0);
                (first <= last).then_some((first as u32, last as u32))
            };
            let (Some((i0, i1)), Some((j0, j1)), Some((k0, k1))) = (range(0, nx), range(1, ny), range(2, nz)) else {
                continue;
            };
            for k in k0..=k1 {
                for j in j0..=j1 {
                    for i in i0..=i1 {
                        if job.samples(job.position(i, j, k)) {
                            let local = u64::from(i) + u64::from(nx) * (u64::from(j) + u64::from(ny) * u64::from(k));
                            out.push((start + local) as u32);
                        }
                    }
                }
            }
        }
        start += job.point_count() as u64;
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// The bounds of object `object`'s contact partners in `posed`, widened by
/// [`CONTACT_MARGIN`]: where the contact law can change its field.
fn contact_boxes(posed: &PosedBody, object: usize) -> Vec<vistel_field::Aabb> {
    let set = posed.objects();
    set.contacts()
        .iter()
        .filter_map(|c| match (c.a == object, c.b == object) {
            (true, _) => Some(c.b),
            (_, true) => Some(c.a),
            _ => None,
        })
        .filter_map(|other| set.objects().get(other).map(|o| o.bounds()))
        .filter(|b| !b.is_empty())
        .map(|b| vistel_field::Aabb::new(b.min - DVec3::splat(CONTACT_MARGIN), b.max + DVec3::splat(CONTACT_MARGIN)))
        .collect()
}

/// The boxes of `job`'s grid where the contact law can reach a vertex's cell edge: its
/// object's [`contact_boxes`] widened by the longest edge of a cell (its diagonal). The
/// GPU's refinement leaves the vertices in them to [`refine_in_contact`].
fn refine_skip_boxes(job: &FieldJob, contact: &[vistel_field::Aabb]) -> Vec<vistel_field::Aabb> {
    let reach = DVec3::splat(job.cell * 3f64.sqrt());
    contact.iter().map(|b| vistel_field::Aabb::new(b.min - reach, b.max + reach)).collect()
}

/// Moves the vertices of `meshes` (one per job) whose cell edge a contact partner's bounds
/// can reach (in the job's `skip` boxes, [`refine_skip_boxes`]) onto their object's contact-deformed field along their
/// cell edges
/// ([`vistel_polygonize::refine_on_grid_edge`]), as the CPU path refines every vertex. The
/// patched values there are right, but not nearly linear along an edge as the ratio form
/// elsewhere is: where a partner presses in, the field falls far below the ratio form's
/// floor, which clamps it, and the linear zero lands up to a cell off, inside the partner.
/// Elsewhere linear placement stays (see the module documentation). Returns the vertices
/// moved.
fn refine_in_contact(
    jobs: &[FieldJob],
    sources: &[(&PosedBody, usize)],
    skip: &[Vec<vistel_field::Aabb>],
    meshes: &mut [TriangleMesh],
) -> usize {
    let mut moved = 0;
    for (((job, &(posed, object)), boxes), mesh) in jobs.iter().zip(sources).zip(skip).zip(meshes.iter_mut()) {
        if boxes.is_empty() || mesh.positions.is_empty() {
            continue;
        }
        moved += move_onto_field(job, posed, object, mesh, &|q| boxes.iter().any(|b| b.contains(q)));
    }
    moved
}

/// Moves the vertices of `mesh` (`job`'s grid) that `pick` takes onto `posed`'s field of
/// object `object` (the CPU path's, contact included) along their cell edges
/// ([`vistel_polygonize::refine_on_grid_edge`]); returns how many moved.
fn move_onto_field(
    job: &FieldJob,
    posed: &PosedBody,
    object: usize,
    mesh: &mut TriangleMesh,
    pick: &(dyn Fn(DVec3) -> bool + Sync),
) -> usize {
    let grid = job.grid();
    let field = |q: DVec3| posed.field_value(object, q);
    mesh.positions
        .par_iter_mut()
        .filter(|q| pick(**q))
        .filter_map(|q| {
            *q = vistel_polygonize::refine_on_grid_edge(&grid, *q, &field)?;
            Some(())
        })
        .count()
}

/// How far off its object's surface (field over gradient, metres) a vertex of a grid with
/// missed lookups may lie before the CPU moves it (see [`refine_missed`]).
const OFF_SURFACE: f64 = 2e-6;

/// Moves onto the CPU path's field the vertices of `meshes` (one per job) that the GPU's
/// refinement left off it: in the grids with a lookup outside every baked box (`missed`,
/// value indices over all jobs, sorted), whose points the CPU patched, the refinement finds
/// the same miss on the way along an edge and leaves the vertex where linear placement put
/// it. Each vertex of such a grid more than [`OFF_SURFACE`] off its object's surface is
/// refined along its cell edge on the field the CPU path refines on (the exact segment where
/// the boxes miss). Returns the vertices moved.
fn refine_missed(
    jobs: &[FieldJob],
    sources: &[(&PosedBody, usize)],
    missed: &[u32],
    meshes: &mut [TriangleMesh],
) -> usize {
    let mut moved = 0;
    let mut start = 0u64;
    for ((job, &(posed, object)), mesh) in jobs.iter().zip(sources).zip(meshes.iter_mut()) {
        let end = start + job.point_count() as u64;
        let any = missed.partition_point(|&i| u64::from(i) < start) < missed.partition_point(|&i| u64::from(i) < end);
        start = end;
        if !any {
            continue;
        }
        moved += move_onto_field(job, posed, object, mesh, &|q| {
            let f = posed.field(object, q);
            f.value.abs() > OFF_SURFACE * f.gradient.length()
        });
    }
    moved
}

/// The body and object each job of `batch` samples, in job order (one job per region grid,
/// as [`GpuSurfaces::jobs`] makes them).
fn job_sources<'b>(batch: &[(usize, &'b PosedBody, &[RegionGrid])]) -> Vec<(&'b PosedBody, usize)> {
    batch.iter().flat_map(|&(_, posed, grids)| grids.iter().map(move |g| (posed, g.object))).collect()
}

/// `meshes`, one per grid of the whole batch in order, handed back per item (missing ones
/// empty).
fn per_item(batch: &[(usize, &PosedBody, &[RegionGrid])], meshes: Vec<TriangleMesh>) -> Vec<Vec<TriangleMesh>> {
    let mut meshes = meshes.into_iter();
    batch.iter().map(|(_, _, g)| (0..g.len()).map(|_| meshes.next().unwrap_or_default()).collect()).collect()
}

impl RegionSurfaces for GpuSurfaces<'_> {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        self.surfaces_batch(&[(0, posed, grids)]).pop().unwrap_or_default()
    }

    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        use std::sync::atomic::Ordering;
        if self.gave_up() {
            return self.on_cpu(batch);
        }
        let start = Instant::now();
        match self.on_gpu(batch) {
            Ok((meshes, made)) => {
                self.failures_in_a_row.store(0, Ordering::Relaxed);
                if let Ok(mut s) = self.stats.lock() {
                    s.add(&GpuRunStats { gpu_time: start.elapsed(), ..made });
                }
                // Each body's grid points, as dispatched.
                meshes
                    .into_iter()
                    .zip(batch)
                    .map(|(meshes, (_, _, grids))| Surfaces {
                        meshes,
                        field_time: Duration::ZERO,
                        points: grids.iter().map(|g| g.grid.point_count()).sum(),
                    })
                    .collect()
            }
            Err(e) => {
                let failed = self.failures_in_a_row.fetch_add(1, Ordering::Relaxed) + 1;
                // Said once when it starts failing and once when it gives up, not every frame.
                if failed == 1 {
                    tracing::warn!("GPU polygonization failed ({e}); this batch's regions are made on the CPU");
                } else if failed == GIVE_UP_AFTER {
                    tracing::warn!(
                        "GPU polygonization failed {failed} batches in a row ({e}); the regions are made on the \
                         CPU from now on"
                    );
                }
                if let Ok(mut s) = self.stats.lock() {
                    s.last_error = Some(e.to_string());
                }
                self.on_cpu(batch)
            }
        }
    }

    fn display_share(&self) -> Option<f64> {
        self.display_share
    }
}

/// A triangle of an extraction's soup: its corners, its grid, and where it came from (a key
/// that orders a soup the same way whatever order it was appended in).
type SoupTriangle = ([[f32; 3]; 3], u32, u64);

/// The soup of an extraction built for welding ([`ExtractStage::run_with_values`]), each
/// triangle keyed by its cell and its place among the cell's triangles.
fn keyed_soup(got: crate::extract::Extracted) -> Vec<SoupTriangle> {
    got.triangles.into_iter().zip(got.keys).map(|((t, g), key)| (t, g, key)).collect()
}

/// Welds a triangle soup into one mesh per grid: a vertex on an edge is computed from the
/// same two samples by every cell that shares the edge, so equal positions are bit-equal.
/// The soup is sorted by grid and key first — an atomic append leaves it in a different
/// order each run — so the meshes (and the cutting and zippering after them) are the same
/// every time. Triangles that weld to a point or a line are dropped.
fn weld(mut soup: Vec<SoupTriangle>, grids: usize) -> Vec<TriangleMesh> {
    soup.par_sort_unstable_by_key(|&(_, g, key)| (g, key));
    // Each grid's run of the sorted soup welds on its own (the grids side by side).
    let runs: Vec<&[SoupTriangle]> = soup.chunk_by(|a, b| a.1 == b.1).collect();
    let welded: Vec<(usize, TriangleMesh)> = runs
        .into_par_iter()
        .filter_map(|run| {
            let g = run.first()?.1 as usize;
            (g < grids).then(|| (g, weld_one(run)))
        })
        .collect();
    let mut meshes = vec![TriangleMesh::default(); grids];
    for (g, mesh) in welded {
        meshes[g] = mesh;
    }
    meshes
}

/// One grid's sorted triangles welded into a mesh ([`weld`]).
fn weld_one(run: &[SoupTriangle]) -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    let mut index: FxHashMap<[u32; 3], u32> = FxHashMap::default();
    for (tri, _, _) in run {
        let t = tri.map(|p| {
            *index.entry(p.map(f32::to_bits)).or_insert_with(|| {
                mesh.positions.push(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                mesh.positions.len() as u32 - 1
            })
        });
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            mesh.triangles.push(t);
        }
    }
    mesh
}
