//! GPU field evaluation from the baked joint grids (`shaders/field_grid.wgsl`): every point of
//! every sampling grid of a frame — all regions of all participants — in one dispatch, each
//! segment looked up in its own rest frame. The grids are uploaded once per set of avatars
//! ([`ResidentGrids`]); a frame uploads only the segments' placements and the sampling grids,
//! each grid cut into bricks of at most 8³ points that place only the segments reaching them.
//! CPU reference: [`evaluate_cpu`], the same sum (or restricted blend) through `vistel_avatar`'s f64 lookups.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use bytemuck::{Pod, Zeroable};
use glam::{DQuat, DVec3};
use vistel_avatar::BakedBody;
use vistel_field::{Aabb, AxialScale, CreasePlane, Density, Primitive};
use vistel_polygonize::Zone;
use wgpu::util::DeviceExt;

/// One baked box grid. WGSL twin: `BakedGridDesc` in `shaders/field_grid.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct BakedGridDesc {
    /// Rest-frame origin (xyz) and node spacing (w).
    pub origin_cell: [f32; 4],
    /// Nodes along x, y, z; first texel.
    pub dims_offset: [u32; 4],
    /// Density polynomial in `u = g²`, ascending (kind 0).
    pub density: [f32; 4],
    /// Density kind (x: 0 polynomial in u, 1 `(1 − g)²`).
    pub kind: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<BakedGridDesc>() == 64);

/// A segment placed in the pose. WGSL twin: `SegmentInstance`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SegmentInstance {
    /// World-to-rest rotation (quaternion xyzw).
    pub to_rest: [f32; 4],
    /// The pose's translation (xyz).
    pub translation: [f32; 4],
    /// Rest-frame support box minimum (xyz).
    pub support_min: [f32; 4],
    /// Rest-frame support box maximum (xyz).
    pub support_max: [f32; 4],
    /// First grid and grid count; z, w unused (each brick lists the primitives a segment
    /// blends with in its own numbering, as a 64-bit mask beside the placement's index).
    pub grids: [u32; 4],
    /// A contracted muscle's scaling in the rest frame: its unit axis (xyz) and the inverse
    /// of its scale along it (w); `[1, 0, 0, 1]` for every other segment.
    pub scale_axis: [f32; 4],
    /// The scaling's centre (xyz) and the inverse of its scale across the axis (w).
    pub scale_centre: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<SegmentInstance>() == 112);

/// One brick of a sampling grid of a frame. WGSL twin: `SampleJob`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SampleJob {
    /// World origin (xyz) and spacing (w).
    pub origin_cell: [f32; 4],
    /// Points along x, y, z; first output value.
    pub points: [u32; 4],
    /// First entry and entry count in the brick entries (the segments it places, see
    /// `shaders/field_grid.wgsl`), how many of them reach its points (the others reach only
    /// a cell past them, for the refinement), 1 where blending is restricted.
    pub instances: [u32; 4],
    /// Threshold `T` (x), 1 for the ratio form (y), its density kind (z), `g* = f⁻¹(T)` (w).
    pub threshold: [f32; 4],
    /// The ratio form's density polynomial in `u = g²`.
    pub density: [f32; 4],
    /// First mask ball and ball count (0: no mask).
    pub mask: [u32; 4],
    /// The blend graph's links in `balls` (two vec4 each): the first, the local blends
    /// (centre, reach; the pair), then the contacts ((0, 0, 0, width); the pair, bulge), their
    /// counts (x: first, y: local blends, z: contacts).
    pub links: [u32; 4],
    /// Where the values go: the index of point `(i, j, k)` is `points[3] + k strides[1] +
    /// j strides[0] + i` (a brick of a job's grid writes into the job's values).
    pub strides: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<SampleJob>() == 128);

/// A job's grid as the refinement pass reads it. WGSL twin: `RefineGrid`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RefineGrid {
    /// World origin (xyz) and spacing (w).
    pub origin_cell: [f32; 4],
    /// Points along x, y, z; first value.
    pub points: [u32; 4],
    /// The grid's first brick (in the field pass's bricks), bricks along x and y; unused.
    pub bricks: [u32; 4],
    /// First skip box (two `[f32; 4]` each: min, max) and box count; unused, unused.
    pub skip: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<RefineGrid>() == 64);

/// Most grids one refinement dispatch reads (WGSL `REFINE_GRIDS`).
pub const REFINE_GRIDS: usize = 192;

/// Most skip-box rows (two per box) one refinement dispatch reads (WGSL `REFINE_BOX_ROWS`).
pub const REFINE_BOX_ROWS: usize = 128;

/// What one refinement dispatch reads besides the field, a uniform. WGSL twin: `RefineData`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct RefineData {
    /// Vertices, the first grid of the dispatch, its grid count, the stop (the bits of an
    /// `f32`, metres).
    pub params: [u32; 4],
    /// The dispatch's grids.
    pub grids: [RefineGrid; REFINE_GRIDS],
    /// Their skip boxes: min, max rows.
    pub boxes: [[f32; 4]; REFINE_BOX_ROWS],
}
const _: () = assert!(std::mem::size_of::<RefineData>() == 16 + 64 * REFINE_GRIDS + 16 * REFINE_BOX_ROWS);

/// What a job's values are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FieldForm {
    /// The object's field `F = Σ f − T`.
    #[default]
    Field,
    /// `g* − f⁻¹(Σ f)` with `g* = f⁻¹(T)` and `f` the object's density: the same zero set and
    /// sign as `F`, but nearly linear across a cell (a polyblob's distance ratio is linear
    /// inside each face's cone), so linear vertex placement lands near the true surface.
    Ratio,
}

/// The u-polynomial coefficients and kind of `d` as the shaders take them.
fn density_form(d: Density) -> ([f32; 4], u32) {
    match d.poly_in_u() {
        Some(p) => {
            let c = p.coeffs();
            ([0, 1, 2, 3].map(|k| c.get(k).copied().unwrap_or(0.0) as f32), 0)
        }
        None => ([0.0; 4], 1),
    }
}

/// WGSL twin: `FieldParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FieldParams {
    /// Jobs.
    pub jobs: u32,
    /// Points over all jobs.
    pub points: u32,
    /// Padding.
    pub pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<FieldParams>() == 16);

/// A sampling grid to evaluate: where, how fine, and which segments (of which uploaded
/// avatar) in which placement make up the object sampled there.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldJob {
    /// World position of point (0, 0, 0).
    pub origin: DVec3,
    /// Spacing.
    pub cell: f64,
    /// Points along x, y, z (each at least 2).
    pub points: [u32; 3],
    /// The object's threshold `T`.
    pub threshold: f64,
    /// Index of the avatar in the [`ResidentGrids`] it is evaluated against.
    pub avatar: usize,
    /// The object's segments: (segment index, rotation, translation) with rest point `r` at
    /// `rotation · r + translation` in the pose.
    pub segments: Vec<(usize, DQuat, DVec3)>,
    /// Segments scaled in their rest frame before their placement (contracted muscles,
    /// `PosedBody::stretches`): (segment index, scaling). Segments not listed are not scaled;
    /// listed ones outside `segments` are ignored.
    pub stretches: Vec<(usize, AxialScale)>,
    /// Wrinkles by directional blending between two of the object's segments (segment
    /// indices, both in `segments`) across a plane (`PosedBody::creases`).
    pub creases: Vec<(usize, usize, CreasePlane)>,
    /// Which of the job's primitives blend (`vistel_field::BlendGraph`), numbered as the
    /// object's: `segments` in order, then `creases`; `None`: all of them (the plain sum).
    pub blends: Option<vistel_field::BlendGraph>,
    /// What the values are.
    pub form: FieldForm,
    /// The object's density, for [`FieldForm::Ratio`].
    pub density: Density,
    /// Region pieces: when any are given, only points within 1.75 cells of one are
    /// evaluated (the cells that can meet them), the others are NaN — "not sampled" to the
    /// extraction. Empty: every point.
    pub near: Vec<Zone>,
}

impl FieldJob {
    /// Segment `s`'s scaling in this job (the identity unless listed in `stretches`).
    pub fn stretch(&self, s: usize) -> AxialScale {
        self.stretches.iter().find(|(k, _)| *k == s).map_or(AxialScale::IDENTITY, |(_, a)| *a)
    }

    /// The grid as the extraction takes it, its surface coloured `color`.
    pub fn shape(&self, color: [f32; 4]) -> crate::extract::GridShape {
        crate::extract::GridShape {
            origin: self.origin.as_vec3().to_array(),
            cell: self.cell as f32,
            points: self.points,
            color,
        }
    }

    /// What the job stores for a summed density `f` at a point, in its form.
    pub fn stored_value(&self, f: f64) -> f32 {
        let v = match self.form {
            FieldForm::Field => f - self.threshold,
            FieldForm::Ratio => self.density.inverse(self.threshold) - self.density.inverse(f.clamp(0.0, 1.0)),
        };
        v as f32
    }

    /// Whether point `p` is evaluated (see [`FieldJob::near`]).
    pub fn samples(&self, p: DVec3) -> bool {
        let reach = 1.75 * self.cell;
        self.near.is_empty() || self.near.iter().any(|z| z.within(p, reach))
    }
}

impl FieldJob {
    /// Points of the grid.
    pub fn point_count(&self) -> usize {
        self.points.iter().map(|&n| n as usize).product()
    }

    /// World position of point `(i, j, k)`.
    pub fn position(&self, i: u32, j: u32, k: u32) -> DVec3 {
        self.origin + DVec3::new(i as f64, j as f64, k as f64) * self.cell
    }

    /// Bricks along x, y, z its grid is cut into (at most [`BRICK`]³ points each, laid out
    /// x fastest).
    pub fn bricks(&self) -> [u32; 3] {
        self.points.map(|n| n.div_ceil(BRICK))
    }

    /// The index among its grid's bricks of the brick holding the cell around `p` (clamped
    /// to the grid).
    pub fn brick_of(&self, p: DVec3) -> u32 {
        let [bx, by, bz] = self.bricks();
        let b = ((p - self.origin) / (self.cell * f64::from(BRICK))).floor().max(DVec3::ZERO).as_uvec3();
        (b.z.min(bz.saturating_sub(1)) * by + b.y.min(by.saturating_sub(1))) * bx + b.x.min(bx.saturating_sub(1))
    }

    /// Its grid as the polygonizer takes it.
    pub fn grid(&self) -> vistel_polygonize::Grid {
        vistel_polygonize::Grid { origin: self.origin, cell: self.cell, points: self.points.map(|n| n as usize) }
    }

    /// The box its points span.
    pub fn bounds(&self) -> Aabb {
        let [nx, ny, nz] = self.points.map(|n| n.saturating_sub(1));
        Aabb::new(self.origin, self.position(nx, ny, nz))
    }
}

/// How far past a job's grid a segment's support may end and still be placed for it (the
/// shader places points in `f32`, a few micrometres off over a body's size).
const CULL_MARGIN: f64 = 1e-3;

/// The baked grids of several avatars, on the GPU.
#[derive(Debug)]
pub struct ResidentGrids {
    /// Every grid's distance ratios (`GridTexel::value`), one `f32` per node.
    ratios: wgpu::Buffer,
    grids: wgpu::Buffer,
    /// Per avatar, per segment: (first grid, grid count, support box).
    segments: Vec<Vec<(u32, u32, vistel_field::Aabb)>>,
    bytes: u64,
}

impl ResidentGrids {
    /// Uploads the grids of `avatars` (their order gives [`FieldJob::avatar`]).
    pub fn new(ctx: &GpuContext, avatars: &[&BakedBody]) -> Result<Self> {
        let (mut ratios, mut descs, mut segments) = (Vec::new(), Vec::new(), Vec::new());
        for baked in avatars {
            let mut per = Vec::new();
            for seg in &baked.segments {
                let first = descs.len() as u32;
                let (coeffs, kind) = density_form(seg.exact().density(0).unwrap_or(Density::Wyvill));
                for g in seg.grids() {
                    let offset = u32::try_from(ratios.len())
                        .map_err(|_| GpuError::InvalidInput("too many grid nodes".into()))?;
                    let [nx, ny, nz] = g.dims().map(|n| n as u32);
                    let o = g.origin().as_vec3();
                    descs.push(BakedGridDesc {
                        origin_cell: [o.x, o.y, o.z, g.cell() as f32],
                        dims_offset: [nx, ny, nz, offset],
                        density: coeffs,
                        kind: [kind, 0, 0, 0],
                    });
                    // The field pass reads the distance ratios alone (a quarter of the bytes
                    // of whole texels).
                    ratios.extend_from_slice(g.ratios());
                }
                per.push((first, descs.len() as u32 - first, seg.bounds()));
            }
            segments.push(per);
        }
        if descs.is_empty() {
            // Keep the bindings valid.
            descs.push(BakedGridDesc::zeroed());
            ratios.push(0.0f32);
        }
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        let bytes = std::mem::size_of_val(ratios.as_slice()) as u64;
        if bytes > limit {
            return Err(GpuError::InvalidInput(format!(
                "{bytes} bytes of field grids exceed the device's storage binding limit of {limit}"
            )));
        }
        let init = |label, contents: &[u8]| {
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        Ok(ResidentGrids {
            ratios: init("field grid ratios", bytemuck::cast_slice(&ratios)),
            grids: init("field grid descs", bytemuck::cast_slice(&descs)),
            segments,
            bytes,
        })
    }

    /// Bytes of grid values on the GPU.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// The placed segments, sample bricks and mask balls of `jobs`, checked against what was
    /// uploaded; and the points over all jobs.
    ///
    /// Each job's grid is cut into bricks of at most [`BRICK`]³ points, and each brick
    /// places only the segments whose support reaches it and lists only the mask zones
    /// within reach of it: a region grid spans a torso and its limbs, a brick a few
    /// centimetres, where two or three segments and zones matter.
    fn layout(&self, jobs: &[FieldJob]) -> Result<(Laid, u32)> {
        let mut laid = Laid::default();
        let mut points: u64 = 0;
        for (k, job) in jobs.iter().enumerate() {
            let bad = |what: String| GpuError::InvalidInput(format!("field job {k}: {what}"));
            let avatar = self.segments.get(job.avatar).ok_or_else(|| bad(format!("no avatar {}", job.avatar)))?;
            if job.points.iter().any(|&n| n < 2) {
                return Err(bad(format!("{:?} points (at least 2 per axis)", job.points)));
            }
            if !(job.cell.is_finite() && job.cell > 0.0 && job.origin.is_finite() && job.threshold.is_finite()) {
                return Err(bad("origin, cell and threshold must be finite, the cell positive".into()));
            }
            if job.segments.len() + job.creases.len() > vistel_field::MAX_GRAPH_PRIMITIVES {
                return Err(bad(format!(
                    "{} segments and {} creases: the shader holds at most {} primitives per job",
                    job.segments.len(),
                    job.creases.len(),
                    vistel_field::MAX_GRAPH_PRIMITIVES
                )));
            }
            if let Some(g) = &job.blends
                && g.len() != job.segments.len() + job.creases.len()
            {
                return Err(bad(format!(
                    "a blend graph of {} primitives for {} segments and {} creases",
                    g.len(),
                    job.segments.len(),
                    job.creases.len()
                )));
            }
            // Each segment whose support, where the pose puts it, reaches the grid is placed
            // once for all the grid's bricks: (its index in the job, its world bounds, its
            // placement).
            let reach = job.bounds().expanded(CULL_MARGIN);
            let mut reaching: Vec<(usize, Aabb, u32)> = Vec::with_capacity(job.segments.len());
            for (local, &(s, rot, t)) in job.segments.iter().enumerate() {
                let &(g0, gn, support) = avatar.get(s).ok_or_else(|| bad(format!("no segment {s}")))?;
                if !(rot.is_finite() && rot.length_squared() > 1e-12 && t.is_finite()) {
                    return Err(bad(format!("segment {s}: rotation and translation must be finite")));
                }
                let sc = job.stretch(s);
                if !(sc.centre.is_finite() && sc.axis.is_finite() && sc.axial > 0.0 && sc.radial > 0.0) {
                    return Err(bad(format!("segment {s}: its scaling must be finite and positive")));
                }
                let rot = rot.normalize();
                let world = Aabb::from_points(support.corners().iter().map(|&r| rot * sc.scale(r) + t));
                if support.is_empty() || world.intersection(reach).is_empty() {
                    continue;
                }
                let q = rot.inverse().as_quat();
                let (c, a) = (sc.centre.as_vec3(), sc.axis.as_vec3());
                laid.instances.push(SegmentInstance {
                    scale_axis: [a.x, a.y, a.z, (1.0 / sc.axial) as f32],
                    scale_centre: [c.x, c.y, c.z, (1.0 / sc.radial) as f32],
                    to_rest: q.to_array(),
                    translation: [t.x as f32, t.y as f32, t.z as f32, 0.0],
                    support_min: [support.min.x as f32, support.min.y as f32, support.min.z as f32, 0.0],
                    support_max: [support.max.x as f32, support.max.y as f32, support.max.z as f32, 0.0],
                    grids: [g0, gn, 0, 0],
                });
                reaching.push((local, world, laid.instances.len() as u32 - 1));
            }
            if job.near.iter().any(|z| !z.is_finite() || matches!(z, Zone::Ball { radius, .. } if *radius < 0.0)) {
                return Err(bad("mask zones must be finite, their radii not negative".into()));
            }
            // Each crease's two segments by their index in the job, found once for all bricks.
            let mut crease_locals = Vec::with_capacity(job.creases.len());
            for &(a, b, plane) in &job.creases {
                let local = |s: usize| job.segments.iter().position(|x| x.0 == s);
                let (Some(la), Some(lb)) = (local(a), local(b)) else {
                    return Err(bad(format!("crease segments {a} and {b} are not both among the job's segments")));
                };
                crease_locals.push((la, lb));
                let (c, n) = (plane.centre, plane.normal);
                let depth_ok = (0.0..=1.0).contains(&plane.depth);
                if !(c.is_finite() && n.is_finite() && plane.width.is_finite() && plane.width > 0.0 && depth_ok) {
                    return Err(bad("crease planes must be finite, their widths positive, depths in [0, 1]".into()));
                }
            }
            let first_point = u32::try_from(points).map_err(|_| bad("too many points".into()))?;
            if points + job.point_count() as u64 > u64::from(MAX_POINTS) {
                return Err(bad(format!("{:?} points: a frame holds at most {MAX_POINTS}", job.points)));
            }
            let [nx, ny, nz] = job.points;
            for k0 in (0..nz).step_by(BRICK as usize) {
                for j0 in (0..ny).step_by(BRICK as usize) {
                    for i0 in (0..nx).step_by(BRICK as usize) {
                        let dims = [(nx - i0).min(BRICK), (ny - j0).min(BRICK), (nz - k0).min(BRICK)];
                        let origin = job.position(i0, j0, k0);
                        let span = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - DVec3::ONE;
                        let bounds = Aabb::new(origin, origin + span * job.cell);
                        let first = first_point + (k0 * ny + j0) * nx + i0;
                        let brick = Brick { origin, dims, bounds, first, strides: [nx, nx * ny] };
                        laid.brick(job, &reaching, &crease_locals, brick);
                    }
                }
            }
            points += job.point_count() as u64;
        }
        let points = u32::try_from(points).map_err(|_| GpuError::InvalidInput("too many points".into()))?;
        Ok((laid, points))
    }
}

/// How far past (or short of) a brick's reach a mask zone is still taken to reach it (or
/// to hold it all), metres: the shader measures in `f32`.
const MASK_MARGIN: f64 = 1e-4;

/// The mask zones the shader tests for the points of a brick spanning `bounds` (a point is
/// sampled within 1.75 cells of a zone, `FieldJob::samples`): those that can hold one of
/// its points within reach, the nearest first (a point near any zone stops at it); `None`
/// when one zone holds every point of the brick within reach, so that no point is tested.
/// A zone's distance is 1-Lipschitz, so its value at the brick's centre bounds it over the
/// brick.
fn brick_zones(near: &[Zone], cell: f64, bounds: Aabb) -> Option<Vec<&Zone>> {
    let sample_reach = 1.75 * cell;
    let (centre, half_diagonal) = (bounds.center(), 0.5 * bounds.size().length());
    let mut by_distance: Vec<(f64, &Zone)> = near
        .iter()
        .map(|z| (z.distance(centre), z))
        .filter(|&(d, _)| d - half_diagonal < sample_reach + MASK_MARGIN)
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
    if by_distance.first().is_some_and(|&(d, _)| d + half_diagonal < sample_reach - MASK_MARGIN) {
        return None;
    }
    Some(by_distance.into_iter().map(|(_, z)| z).collect())
}

/// Most points of one frame's field evaluation (2²⁸: a gigabyte of values, far more than a
/// device holds; each job is checked before its bricks are laid out).
const MAX_POINTS: u32 = 1 << 28;

/// Most points along each axis of one brick of a job's grid (see `ResidentGrids::layout`).
const BRICK: u32 = 8;

/// One brick of a job's grid: where its points are and where their values go.
struct Brick {
    /// Position of its point (0, 0, 0).
    origin: DVec3,
    /// Points along x, y, z.
    dims: [u32; 3],
    /// The box its points span.
    bounds: Aabb,
    /// Index of its first point's value.
    first: u32,
    /// The job's row and slab strides in the values.
    strides: [u32; 2],
}

/// What `ResidentGrids::layout` uploads, as it grows brick by brick.
#[derive(Default)]
struct Laid {
    instances: Vec<SegmentInstance>,
    /// Per brick, per segment it places: the placement's index in `instances`, the partner
    /// mask in the brick's numbering (low and high words), 0.
    entries: Vec<[u32; 4]>,
    jobs: Vec<SampleJob>,
    balls: Vec<[f32; 4]>,
}

impl Laid {
    /// Lays out brick `b` of `job` (checked already): the segments whose support reaches it
    /// (of `reaching`, the job's segments that reach its grid: index in the job, world
    /// bounds in the pose, placement), renumbered in order with the creases after them (each
    /// crease's two segments by index in the job, `crease_locals`), the
    /// mask zones within reach of it, and the blend graph's links between the primitives it
    /// places.
    fn brick(&mut self, job: &FieldJob, reaching: &[(usize, Aabb, u32)], crease_locals: &[(usize, usize)], b: Brick) {
        // The segments reaching the brick's points, then those reaching only one cell past
        // them towards +x, +y, +z: the refinement reads the field along a cell edge through
        // the brick of its lower end; the field pass reads the first ones alone.
        let reach = b.bounds.expanded(CULL_MARGIN);
        let past = Aabb::new(b.bounds.min, b.bounds.max + DVec3::splat(job.cell)).expanded(CULL_MARGIN);
        let zones = brick_zones(&job.near, job.cell, b.bounds);
        let covered = zones.is_none();
        let mut near: Vec<&Zone> = zones.unwrap_or_default();
        // Every point of a brick out of reach of all the zones is left out: one zone, far
        // from all of them, says so, and nothing is placed.
        let left_out = !job.near.is_empty() && near.is_empty() && !covered;
        if left_out {
            near.extend(job.near.first());
        }
        // The brick's numbering: its segments (index in the job, placement), then its creases.
        let mut renumber: Vec<Option<usize>> = vec![None; job.segments.len()];
        let mut placed: Vec<(usize, u32)> = Vec::with_capacity(reaching.len());
        for &(local, world, placement) in reaching.iter().filter(|_| !left_out) {
            if !world.intersection(reach).is_empty() {
                renumber[local] = Some(placed.len());
                placed.push((local, placement));
            }
        }
        let own = placed.len() as u32;
        for &(local, world, placement) in reaching.iter().filter(|_| !left_out) {
            if renumber[local].is_none() && !world.intersection(past).is_empty() {
                renumber[local] = Some(placed.len());
                placed.push((local, placement));
            }
        }
        // A crease is −(1 − β) min(fa, fb): zero where either segment is.
        let pairs: Vec<Option<(usize, usize)>> =
            crease_locals.iter().map(|&(la, lb)| Some((renumber[la]?, renumber[lb]?))).collect();
        let mut creases: Vec<(usize, usize, &CreasePlane)> = Vec::new();
        for (pair, (_, _, plane)) in pairs.into_iter().zip(&job.creases) {
            renumber.push(pair.map(|(la, lb)| {
                creases.push((la, lb, plane));
                placed.len() + creases.len() - 1
            }));
        }
        let new_mask = |old: u64| -> u64 {
            (0..64usize)
                .filter(|&j| (old >> j) & 1 == 1)
                .filter_map(|j| renumber.get(j).copied().flatten())
                .fold(0u64, |m, j| m | (1u64 << j))
        };
        let first = self.entries.len() as u32;
        for &(local, placement) in &placed {
            let mask = job.blends.as_ref().map_or(0, |g| new_mask(g.partners(local)));
            self.entries.push([placement, mask as u32, (mask >> 32) as u32, 0]);
        }
        let first_ball = self.balls.len() as u32;
        for z in &near {
            match **z {
                Zone::Ball { centre: c, radius } => {
                    self.balls.extend([[c.x as f32, c.y as f32, c.z as f32, radius as f32], [0.0; 4], [0.0; 4]])
                }
                Zone::Box { centre: c, rotation, half: h, round } => {
                    let q = rotation.normalize().inverse();
                    self.balls.extend([
                        [c.x as f32, c.y as f32, c.z as f32, -1.0],
                        [q.x as f32, q.y as f32, q.z as f32, q.w as f32],
                        [h.x as f32, h.y as f32, h.z as f32, round as f32],
                    ])
                }
            }
        }
        let first_crease = self.balls.len() as u32;
        for &(la, lb, plane) in &creases {
            let (c, n) = (plane.centre.as_vec3(), plane.normal.as_vec3());
            self.balls.push([c.x, c.y, c.z, plane.width as f32]);
            self.balls.push([n.x, n.y, n.z, 0.0]);
            self.balls.push([la as f32, lb as f32, plane.depth as f32, 0.0]);
        }
        let first_link = self.balls.len() as u32;
        let (locals, contacts) = job.blends.as_ref().map_or((&[][..], &[][..]), |g| (g.local_blends(), g.contacts()));
        // Links between two placed primitives (one with a zero is never looked at).
        let pair =
            |a: usize, b: usize| Some((renumber.get(a).copied().flatten()?, renumber.get(b).copied().flatten()?));
        let (mut local_count, mut contact_count) = (0u32, 0u32);
        for l in locals {
            let Some((a, b)) = pair(l.a, l.b) else { continue };
            let c = l.centre.as_vec3();
            self.balls.push([c.x, c.y, c.z, l.reach as f32]);
            self.balls.push([a as f32, b as f32, 0.0, 0.0]);
            local_count += 1;
        }
        for c in contacts {
            let Some((a, b)) = pair(c.a, c.b) else { continue };
            self.balls.push([0.0, 0.0, 0.0, c.law.width() as f32]);
            self.balls.push([a as f32, b as f32, c.law.bulge() as f32, 0.0]);
            contact_count += 1;
        }
        let (coeffs, kind) = density_form(job.density);
        let ratio = if job.form == FieldForm::Ratio { 1.0 } else { 0.0 };
        let [dx, dy, dz] = b.dims;
        self.jobs.push(SampleJob {
            origin_cell: [b.origin.x as f32, b.origin.y as f32, b.origin.z as f32, job.cell as f32],
            points: [dx, dy, dz, b.first],
            instances: [first, self.entries.len() as u32 - first, own, u32::from(job.blends.is_some())],
            threshold: [job.threshold as f32, ratio, kind as f32, job.density.inverse(job.threshold) as f32],
            density: coeffs,
            mask: [first_ball, near.len() as u32, first_crease, creases.len() as u32],
            links: [first_link, local_count, contact_count, 0],
            strides: [b.strides[0], b.strides[1], 0, 0],
        });
    }
}

/// Values of a frame's sampling grids, read back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FieldValues {
    /// One value per point of every job, jobs in order, x fastest within a job.
    pub values: Vec<f32>,
    /// Lookups inside a segment's support but outside its grids (read as outside it).
    pub misses: u32,
    /// Indices into `values` of the points with such a lookup, sorted (on the GPU, at most
    /// [`MISSED_POINTS`] of them).
    pub missed_points: Vec<u32>,
}

/// Values of a frame's sampling grids, left on the GPU.
#[derive(Debug)]
pub struct GpuFieldValues {
    /// The values (STORAGE | COPY_SRC | COPY_DST), in the order of [`FieldValues::values`].
    pub values: wgpu::Buffer,
    /// The miss counters and list (see `shaders/field_grid.wgsl`): lookups, points, then up
    /// to [`MISSED_POINTS`] value indices of the points.
    pub misses: wgpu::Buffer,
    /// Points evaluated.
    pub points: u32,
    /// Segments placed over all bricks (each brick of a job's grid, at most 8³ points,
    /// lists only the segments whose support reaches it; their placements are uploaded
    /// once per grid).
    pub placed: u32,
    /// Segment placements uploaded: once per job for each segment that reaches its grid,
    /// shared by its bricks.
    pub placements: u32,
    /// Bricks the jobs' grids were cut into.
    pub bricks: u32,
    /// Bytes uploaded: placements, the bricks' lists of them, bricks, mask zones, creases and
    /// links, parameters.
    pub bytes_up: u64,
    /// The pass's placements, bricks, zones and brick entries, kept for the refinement
    /// ([`FieldStage::refine`]), which reads the field through them.
    laid: [wgpu::Buffer; 4],
}

/// Most missed points a field evaluation lists (beyond them only the counts are kept).
pub const MISSED_POINTS: usize = 1 << 16;

/// The points of a field evaluation that had a lookup outside every baked box.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Missed {
    /// Lookups outside every box (as [`FieldValues::misses`] counts them).
    pub lookups: u32,
    /// Value indices of the points with such a lookup, sorted; complete unless
    /// [`Missed::overflow`].
    pub points: Vec<u32>,
    /// More points missed than [`MISSED_POINTS`]: `points` is partial.
    pub overflow: bool,
}

impl GpuFieldValues {
    /// The missed points, read back (the counts first, then only as much of the list as was
    /// written).
    pub fn read_missed(&self, ctx: &GpuContext) -> Result<Missed> {
        let head = bytemuck::pod_collect_to_vec::<u8, u32>(&ctx.read_buffer(&crate::extract::copy_back_prefix(
            ctx,
            &self.misses,
            8,
        ))?);
        let (lookups, count) = (head.first().copied().unwrap_or(0), head.get(1).copied().unwrap_or(0) as usize);
        let listed = count.min(MISSED_POINTS);
        let mut points =
            if listed == 0 {
                Vec::new()
            } else {
                let all = bytemuck::pod_collect_to_vec::<u8, u32>(
                    &ctx.read_buffer(&crate::extract::copy_back_prefix(ctx, &self.misses, 4 * (2 + listed) as u64))?,
                );
                all.get(2..2 + listed).map(<[u32]>::to_vec).unwrap_or_default()
            };
        points.sort_unstable();
        points.dedup();
        Ok(Missed { lookups, points, overflow: count > MISSED_POINTS })
    }
}

/// The field evaluation pipeline, and the refinement of extracted vertices onto the field.
#[derive(Debug)]
pub struct FieldStage {
    pipeline: wgpu::ComputePipeline,
    refine: wgpu::ComputePipeline,
}

/// Most points per dispatch row (65,535 workgroups of 64).
const ROW: u32 = 65_535 * 64;

impl FieldStage {
    /// Builds the pipeline from `shaders/field_grid.wgsl`.
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let module = crate::shader::module(&ctx.device, "field_grid.wgsl")?;
        let make = |label, entry| {
            ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Ok(FieldStage {
            pipeline: make("field_grid.evaluate", "evaluate"),
            refine: make("field_grid.refine", "refine"),
        })
    }

    /// Moves `vertices` — (position, grid) of the welded surfaces extracted from `values`,
    /// one grid per job of `jobs`, in order — onto the field along their cell edges
    /// (`refine` in `shaders/field_grid.wgsl`; [`refine_cpu`] is its reference), stopping
    /// at a step under `stop` metres; a vertex in one of its job's `skip` boxes stays. One
    /// upload, a dispatch per run of grids (see [`REFINE_GRIDS`]) and one read-back; returns
    /// the bytes uploaded (the vertices and each dispatch's uniform).
    // (The field pass's buffers, its jobs and what to move: each a different thing.)
    #[allow(clippy::too_many_arguments)]
    pub fn refine(
        &self,
        ctx: &GpuContext,
        grids: &ResidentGrids,
        values: &GpuFieldValues,
        jobs: &[FieldJob],
        skip: &[Vec<Aabb>],
        vertices: &mut [([f32; 3], u32)],
        stop: f64,
    ) -> Result<u64> {
        let count = u32::try_from(vertices.len()).map_err(|_| GpuError::InvalidInput("too many vertices".into()))?;
        if count == 0 || jobs.is_empty() {
            return Ok(0);
        }
        let mut bytes_up = std::mem::size_of_val(vertices) as u64;
        let words: Vec<[u32; 4]> =
            vertices.iter().map(|&(p, g)| [p[0].to_bits(), p[1].to_bits(), p[2].to_bits(), g]).collect();
        let points = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("refine vertices"),
            contents: bytemuck::cast_slice(&words),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        // Each grid as the pass reads it, and its skip boxes (rows: min, max).
        let mut refine_grids = Vec::with_capacity(jobs.len());
        let (mut first_point, mut first_brick) = (0u32, 0u32);
        for job in jobs {
            let o = job.origin.as_vec3();
            let [bx, by, bz] = job.bricks();
            let [nx, ny, nz] = job.points;
            refine_grids.push(RefineGrid {
                origin_cell: [o.x, o.y, o.z, job.cell as f32],
                points: [nx, ny, nz, first_point],
                bricks: [first_brick, bx, by, 0],
                skip: [0; 4],
            });
            first_point += job.point_count() as u32;
            first_brick += bx * by * bz;
        }
        if first_brick != values.bricks {
            return Err(GpuError::InvalidInput(format!(
                "{} bricks for the refinement, {} evaluated",
                first_brick, values.bricks
            )));
        }
        let d = &ctx.device;
        let [inst, bricks, balls, entries] = &values.laid;
        let layout = self.refine.get_bind_group_layout(0);
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("refine") });
        // Dispatches over runs of grids whose data fits one uniform (each reads the whole
        // soup and moves only its own grids' corners).
        let mut g0 = 0;
        while g0 < jobs.len() {
            let mut data = RefineData::zeroed();
            let (mut n, mut rows) = (0usize, 0usize);
            while g0 + n < jobs.len() && n < REFINE_GRIDS {
                let mine = skip.get(g0 + n).map_or(&[][..], Vec::as_slice);
                if rows + 2 * mine.len() > REFINE_BOX_ROWS {
                    if n == 0 {
                        return Err(GpuError::InvalidInput(format!("{} skip boxes for one grid", mine.len())));
                    }
                    break;
                }
                let mut g = refine_grids[g0 + n];
                g.skip = [rows as u32, mine.len() as u32, 0, 0];
                for b in mine {
                    let (lo, hi) = (b.min.as_vec3(), b.max.as_vec3());
                    data.boxes[rows] = [lo.x, lo.y, lo.z, 0.0];
                    data.boxes[rows + 1] = [hi.x, hi.y, hi.z, 0.0];
                    rows += 2;
                }
                data.grids[n] = g;
                n += 1;
            }
            data.params = [count, g0 as u32, n as u32, (stop as f32).to_bits()];
            let data_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("refine data"),
                contents: bytemuck::bytes_of(&data),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            bytes_up += std::mem::size_of::<RefineData>() as u64;
            let bound: [(u32, &wgpu::Buffer); 9] = [
                (0, &grids.ratios),
                (1, &grids.grids),
                (2, inst),
                (3, bricks),
                (4, &values.values),
                (7, balls),
                (8, entries),
                (9, &points),
                (10, &data_buf),
            ];
            let entries: Vec<wgpu::BindGroupEntry> = bound
                .iter()
                .map(|&(binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() })
                .collect();
            let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("refine"),
                layout: &layout,
                entries: &entries,
            });
            {
                let mut pass =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
                pass.set_pipeline(&self.refine);
                pass.set_bind_group(0, &bind, &[]);
                let groups = count.div_ceil(64);
                let (x, y) = if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) };
                pass.dispatch_workgroups(x, y, 1);
            }
            g0 += n;
        }
        ctx.queue.submit([enc.finish()]);
        let back = ctx.read_buffer(&crate::extract::copy_back(ctx, &points))?;
        for (v, w) in vertices.iter_mut().zip(bytemuck::pod_collect_to_vec::<u8, [u32; 4]>(&back)) {
            v.0 = [f32::from_bits(w[0]), f32::from_bits(w[1]), f32::from_bits(w[2])];
        }
        Ok(bytes_up)
    }

    /// Evaluates every job on the GPU and reads the values back.
    pub fn evaluate(&self, ctx: &GpuContext, grids: &ResidentGrids, jobs: &[FieldJob]) -> Result<FieldValues> {
        let Some(v) = self.evaluate_on_gpu(ctx, grids, jobs)? else { return Ok(FieldValues::default()) };
        let values: Vec<f32> =
            bytemuck::cast_slice::<u8, f32>(&ctx.read_buffer(&crate::extract::copy_back(ctx, &v.values))?)
                .iter()
                .take(v.points as usize)
                .copied()
                .collect();
        let missed = v.read_missed(ctx)?;
        Ok(FieldValues { values, misses: missed.lookups, missed_points: missed.points })
    }

    /// [`FieldStage::evaluate`] leaving the values on the GPU; `None` for no points.
    pub fn evaluate_on_gpu(
        &self,
        ctx: &GpuContext,
        grids: &ResidentGrids,
        jobs: &[FieldJob],
    ) -> Result<Option<GpuFieldValues>> {
        // The frame's size first: a frame too large for the device is refused before its
        // bricks are laid out.
        let points: u64 = jobs.iter().map(|j| j.point_count() as u64).fold(0, u64::saturating_add);
        if points > u64::from(ROW) * 1024 {
            return Err(GpuError::InvalidInput(format!("{points} points exceed one dispatch")));
        }
        let limit = ctx.device.limits().max_storage_buffer_binding_size;
        if 4 * points > limit {
            return Err(GpuError::InvalidInput(format!("{points} values exceed the device's storage limit")));
        }
        let (Laid { mut instances, mut entries, jobs: sample_jobs, mut balls, .. }, points) = grids.layout(jobs)?;
        if points == 0 {
            return Ok(None);
        }
        let (placed, placements) = (entries.len() as u32, instances.len() as u32);
        let bytes_up = (std::mem::size_of_val(instances.as_slice())
            + std::mem::size_of_val(entries.as_slice())
            + std::mem::size_of_val(sample_jobs.as_slice())
            + std::mem::size_of_val(balls.as_slice())
            + std::mem::size_of::<FieldParams>()) as u64;
        if instances.is_empty() {
            instances.push(SegmentInstance::zeroed());
        }
        if entries.is_empty() {
            entries.push([0; 4]);
        }
        if balls.is_empty() {
            balls.push([0.0; 4]);
        }
        let d = &ctx.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let inst_buf = init("field instances", bytemuck::cast_slice(&instances), wgpu::BufferUsages::STORAGE);
        let job_buf = init("field jobs", bytemuck::cast_slice(&sample_jobs), wgpu::BufferUsages::STORAGE);
        let ball_buf = init("field mask balls", bytemuck::cast_slice(&balls), wgpu::BufferUsages::STORAGE);
        let entry_buf = init("field brick entries", bytemuck::cast_slice(&entries), wgpu::BufferUsages::STORAGE);
        let params = FieldParams { jobs: sample_jobs.len() as u32, points, pad: [0; 2] };
        let param_buf = init("field params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let values = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("field values"),
            size: 4 * points as u64,
            // COPY_DST: missed points are patched from the CPU (`GpuSurfaces`).
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // Zeroed on creation (WebGPU buffers start zeroed).
        let misses = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("field misses"),
            size: 4 * (2 + MISSED_POINTS as u64),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let layout = self.pipeline.get_bind_group_layout(0);
        let buffers =
            [&grids.ratios, &grids.grids, &inst_buf, &job_buf, &values, &misses, &param_buf, &ball_buf, &entry_buf];
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("field"),
            layout: &layout,
            entries: &entries,
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("field") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            // One workgroup per brick.
            let groups = sample_jobs.len() as u32;
            let (x, y) = if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) };
            pass.dispatch_workgroups(x, y, 1);
        }
        ctx.queue.submit([enc.finish()]);
        Ok(Some(GpuFieldValues {
            values,
            misses,
            points,
            placed,
            placements,
            bricks: sample_jobs.len() as u32,
            bytes_up,
            laid: [inst_buf, job_buf, ball_buf, entry_buf],
        }))
    }
}

/// CPU reference of [`FieldStage::evaluate`]: the same sum, through the avatar crate's f64
/// grid lookups (`FieldGrid::value`), with the same miss rule.
pub fn evaluate_cpu(avatars: &[&BakedBody], jobs: &[FieldJob]) -> FieldValues {
    let mut out = FieldValues::default();
    for job in jobs {
        let Some(baked) = avatars.get(job.avatar) else { continue };
        let [nx, ny, nz] = job.points;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = job.position(i, j, k);
                    if !job.samples(p) {
                        out.values.push(f32::NAN);
                        continue;
                    }
                    let (value, misses) = value_cpu(baked, job, p);
                    if misses > 0 {
                        out.misses += misses;
                        out.missed_points.push(out.values.len() as u32);
                    }
                    out.values.push(value);
                }
            }
        }
    }
    out
}

/// CPU reference of the shader's `value_at`: `job`'s value at any point `p` (its form),
/// through `baked`'s f64 grid lookups, and the lookups that missed (each read as 0).
pub fn value_cpu(baked: &BakedBody, job: &FieldJob, p: DVec3) -> (f32, u32) {
    let value = |s: usize, rot: DQuat, t: DVec3| -> Option<f64> {
        let seg = baked.segments.get(s)?;
        let r = job.stretch(s).unscale(rot.normalize().inverse() * (p - t));
        if !seg.bounds().contains(r) {
            return Some(0.0);
        }
        seg.grids().iter().find_map(|g| g.value(r))
    };
    // Each primitive's value (a miss reads 0), the segments' then the creases'.
    let mut values: Vec<f64> = Vec::with_capacity(job.segments.len() + job.creases.len());
    let mut misses = 0;
    for &(s, rot, t) in &job.segments {
        values.push(match value(s, rot, t) {
            Some(v) => v,
            None => {
                misses += u32::from(baked.segments.get(s).is_some());
                0.0
            }
        });
    }
    for &(a, b, plane) in &job.creases {
        let local = |s: usize| job.segments.iter().position(|x| x.0 == s);
        let (weight, _) = plane.weight(p);
        let crease = match (local(a), local(b)) {
            (Some(la), Some(lb)) => -weight * values[la].min(values[lb]),
            _ => 0.0,
        };
        values.push(crease);
    }
    let f = match &job.blends {
        None => values.iter().sum(),
        Some(g) => {
            let near: Vec<(usize, f64)> = values.iter().copied().enumerate().filter(|&(_, v)| v != 0.0).collect();
            g.combine(p, &near).0
        }
    };
    (job.stored_value(f), misses)
}

/// CPU reference of the shader's `refine` for one vertex `p` of `job`'s grid (its values
/// `values`, as evaluated and patched): `p` moved onto `value` (the job's value at a point,
/// `None` where a lookup misses) along the cell edge it lies on
/// ([`vistel_polygonize::cell_edge`]), by the same safeguarded secant steps from the same
/// start ([`vistel_polygonize::secant_along`]), stopping at a step under `stop` metres;
/// `None` where the shader leaves the vertex (on no edge, no sign change between the edge's
/// ends' samples, a miss on the way, or in a `skip` box).
pub fn refine_cpu(
    job: &FieldJob,
    values: &[f32],
    p: DVec3,
    value: &dyn Fn(DVec3) -> Option<f64>,
    stop: f64,
    skip: &[Aabb],
) -> Option<DVec3> {
    if skip.iter().any(|b| b.contains(p)) {
        return None;
    }
    let grid = job.grid();
    let (a, b, t) = vistel_polygonize::cell_edge(&grid, p)?;
    let (va, vb) = (*values.get(a)?, *values.get(b)?);
    let (a_in, b_in) = (va > 0.0 && vb <= 0.0, vb > 0.0 && va <= 0.0);
    if !(a_in || b_in) {
        return None;
    }
    let (pa, pb) = (grid.position_of(a), grid.position_of(b));
    let (inside, outside, s, ri) = if a_in { (pa, pb, t, va) } else { (pb, pa, 1.0 - t, vb) };
    vistel_polygonize::secant_along(inside, outside, (s.clamp(1e-6, 1.0 - 1e-6), f64::from(ri)), value, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A brick's zones: none left out that a point of the brick lies within reach of, the
    /// nearest first, and a brick said to be held whole has every point within reach of a
    /// zone — over random bricks against balls and turned boxes.
    #[test]
    fn a_brick_lists_the_zones_its_points_can_be_near_and_none_when_one_holds_them_all() {
        // A xorshift generator: numbers in [0, 1) and points in the unit cube.
        struct Rng(u64);
        impl Rng {
            fn f(&mut self) -> f64 {
                self.0 ^= self.0 << 13;
                self.0 ^= self.0 >> 7;
                self.0 ^= self.0 << 17;
                (self.0 >> 11) as f64 / (1u64 << 53) as f64
            }
            fn v(&mut self) -> DVec3 {
                DVec3::new(self.f(), self.f(), self.f())
            }
        }
        let mut rng = Rng(0x2545_f491_4f6c_dd1d);
        let cell = 0.02;
        let (mut held, mut partial, mut out) = (0, 0, 0);
        for _ in 0..400 {
            let zones = vec![
                Zone::ball(rng.v() * 0.4, 0.02 + 0.25 * rng.f()),
                Zone::Box {
                    centre: rng.v() * 0.4,
                    rotation: glam::DQuat::from_euler(glam::EulerRot::XYZ, rng.f() * 3.0, rng.f() * 3.0, rng.f() * 3.0),
                    half: DVec3::new(0.05, 0.03, 0.02) + rng.v() * 0.15,
                    round: 0.01,
                },
            ];
            let origin = rng.v() * 0.4;
            let dims = [2 + (rng.f() * 7.0) as u32, 2 + (rng.f() * 7.0) as u32, 2 + (rng.f() * 7.0) as u32];
            let span = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) - DVec3::ONE;
            let bounds = Aabb::new(origin, origin + span * cell);
            let points: Vec<DVec3> = (0..dims[2])
                .flat_map(|k| (0..dims[1]).flat_map(move |j| (0..dims[0]).map(move |i| (i, j, k))))
                .map(|(i, j, k)| origin + DVec3::new(i as f64, j as f64, k as f64) * cell)
                .collect();
            let reach = 1.75 * cell;
            match brick_zones(&zones, cell, bounds) {
                None => {
                    held += 1;
                    assert!(points.iter().all(|&p| zones.iter().any(|z| z.distance(p) < reach)));
                }
                Some(listed) => {
                    if listed.is_empty() {
                        out += 1
                    } else {
                        partial += 1
                    }
                    for z in &zones {
                        let nearest = points.iter().map(|&p| z.distance(p)).fold(f64::INFINITY, f64::min);
                        let is_listed = listed.iter().any(|l| std::ptr::eq(*l, z));
                        assert!(is_listed || nearest >= reach, "a zone {nearest} m from the brick left out");
                    }
                    let d: Vec<f64> = listed.iter().map(|z| z.distance(bounds.center())).collect();
                    assert!(d.windows(2).all(|w| w[0] <= w[1]), "nearest first: {d:?}");
                }
            }
        }
        assert!(held > 20 && partial > 20 && out > 20, "held {held}, partial {partial}, out of reach {out}");
    }

    /// The shader inverts every even density as the shaped family `(1 − u)² (1 + k u)` with
    /// `k` its `u³` coefficient: each density the field crate offers has that form.
    #[test]
    fn every_even_density_is_the_shaped_family_of_its_cubic_coefficient() {
        for d in Density::catalogue() {
            let (c, kind) = density_form(d);
            if kind == 1 {
                assert!(matches!(d, Density::Quadratic), "{d:?}");
                continue;
            }
            let k = c[3];
            assert_eq!(c, [1.0, k - 2.0, 1.0 - 2.0 * k, k], "{d:?}");
        }
    }
}
