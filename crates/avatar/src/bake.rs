//! Precomputed field grids in the joint intersection boxes (paper §6).
//!
//! Evaluating a polyblob means finding, for every point, the defining triangle its ray from
//! the blend centre crosses — about a microsecond a point. The paper precomputes the field in
//! the *intersection boxes* at the joints, where polygonization happens each frame, so that a
//! frame only looks values up. Here:
//!
//! - **Boxes.** At each blend joint, the parent's box is the intersection of the parent's
//!   support box with the child's support box swept over the joint's whole range of motion
//!   (every combination of its anatomical motions, sampled) about the joint centre; the
//!   child's box is the same seen from the child (the parent's box swept by the inverse
//!   rotations). Each is attached to its own segment's bone, so after the joint rotates the
//!   child's grid is simply sampled in the child's frame. Contact pairs get a box on each side
//!   where the two objects' support boxes meet (an eye in its socket). A primitive under the
//!   skin (a muscle, a bone, a vein) gets a box over its support, and each skin segment it
//!   blends with a box over the region where it changes that skin. Overlapping boxes of one
//!   segment are merged while the merged box is no bigger than the two apart. Swept over whole ranges of motion, the boxes hold nearly every segment's
//!   support (99% for the procedural body, which `vistel avatar inspect` warns about): the
//!   paper's boxes were for a modest range; a meeting bends hips and knees to 90°.
//! - **Grids.** Each box holds, at every node of a regular grid ([`GridTexel`], 16 bytes, the
//!   layout a GPU storage buffer takes), the distance ratio `g = f⁻¹(f)` of the segment's
//!   density, its gradient and its colour. For a polyblob `g` is linear inside each face's
//!   cone, so trilinear interpolation of `g` (then `f(g)`) is exact there and errs only in
//!   cells that straddle a crease, where interpolating `f` itself errs everywhere; the
//!   gradient is interpolated as is, so normals stay smooth across cells. The default cell
//!   ([`DEFAULT_GRID_CELL`]) was chosen by measurement: `vistel avatar inspect procedural
//!   --grid-sweep …` prints surface error against memory (results in `docs/results.md`);
//!   small primitives (an eye) get a finer cell ([`MIN_NODES_ACROSS`]).
//! - **Fallback.** A point of a segment outside all its boxes (a pose beyond the sampled
//!   ranges, a hand resting on a thigh) is evaluated exactly and counted
//!   ([`BakedBody::fallbacks`]), so a baked body is never wrong, only slower there.
//!
//! Baking runs in parallel (rayon) and reports progress through a callback; a set of boxes
//! whose grids would exceed the memory budget is refused before any work
//! ([`AvatarError::GridBudget`]).

use crate::body::Body;
use crate::error::{AvatarError, Result};
use bytemuck::{Pod, Zeroable};
use glam::{DQuat, DVec3};
use rayon::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use vistel_field::{Aabb, Attributes, Density, FieldSample, ModifiedPolyblob, Piece, Primitive};
use vistel_humanoid::{Bone, Motion};

/// Default grid cell of the baked boxes, metres (chosen by the surface-error/memory sweep
/// recorded in `docs/results.md`).
pub const DEFAULT_GRID_CELL: f64 = 0.01;

/// Default memory budget of one avatar's grids, bytes.
pub const DEFAULT_GRID_BUDGET: usize = 8 << 20;

/// Samples per anatomical motion when sweeping a joint's range.
const RANGE_SAMPLES: usize = 7;

/// How baking is done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSettings {
    /// Grid cell, metres.
    pub cell: f64,
    /// Most bytes all grids of one avatar may take.
    pub budget: usize,
    /// A skin segment whose joint, contact and layer boxes span at least this share of its
    /// support box is baked whole ([`BAKE_WHOLE_SHARE`]; above 1, never).
    pub whole_share: f64,
}

impl Default for GridSettings {
    fn default() -> Self {
        GridSettings { cell: DEFAULT_GRID_CELL, budget: DEFAULT_GRID_BUDGET, whole_share: BAKE_WHOLE_SHARE }
    }
}

/// One grid node: the distance ratio `g = f⁻¹(f)` (f32), the density's gradient (three
/// f16) and the surface colour
/// (sRGB-encoded RGBA8): 16 bytes. WGSL reads it as `vec4<u32>`: `bitcast<f32>(x)`,
/// `unpack2x16float(y)` for the gradient's x and y, `unpack2x16float(z).x` for its z,
/// `unpack4x8unorm(w)` for the colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GridTexel {
    /// Distance ratio `g = f⁻¹(f)` of the segment's density `f` (1 outside the support).
    pub value: f32,
    /// Gradient x (low half) and y (high half), IEEE half floats.
    pub gradient_xy: u32,
    /// Gradient z (low half); the high half is zero.
    pub gradient_z: u32,
    /// Colour: r, g, b, a from the low byte up, sRGB-encoded.
    pub color: u32,
}
const _: () = assert!(std::mem::size_of::<GridTexel>() == 16);

/// Bytes a grid node takes: its [`GridTexel`], and its distance ratio once more on its own
/// ([`FieldGrid::ratios`]).
pub const NODE_BYTES: usize = std::mem::size_of::<GridTexel>() + std::mem::size_of::<f32>();

fn srgb_encode(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
}

/// Linear value of each sRGB-encoded byte.
fn srgb_decode(byte: u32) -> f64 {
    static TABLE: std::sync::LazyLock<[f64; 256]> = std::sync::LazyLock::new(|| {
        std::array::from_fn(|b| {
            let c = b as f64 / 255.0;
            if c <= 0.040_45 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
        })
    });
    TABLE[(byte & 0xff) as usize]
}

impl GridTexel {
    /// Packs a distance ratio, a density gradient and a linear RGBA colour.
    pub fn new(value: f64, gradient: DVec3, color: glam::DVec4) -> Self {
        let h = |x: f64| u32::from(half::f16::from_f64(x).to_bits());
        let channel = |c: f64, encode: bool| {
            let c = if encode { srgb_encode(c) } else { c.clamp(0.0, 1.0) };
            (c * 255.0).round() as u32
        };
        GridTexel {
            value: value as f32,
            gradient_xy: h(gradient.x) | (h(gradient.y) << 16),
            gradient_z: h(gradient.z),
            color: channel(color.x, true)
                | (channel(color.y, true) << 8)
                | (channel(color.z, true) << 16)
                | (channel(color.w, false) << 24),
        }
    }

    /// The gradient.
    pub fn gradient(&self) -> DVec3 {
        let h = |bits: u32| half::f16::from_bits((bits & 0xffff) as u16).to_f64();
        DVec3::new(h(self.gradient_xy), h(self.gradient_xy >> 16), h(self.gradient_z))
    }

    /// The linear RGBA colour.
    pub fn linear_color(&self) -> glam::DVec4 {
        let byte = |k: u32| (self.color >> (8 * k)) & 0xff;
        glam::DVec4::new(srgb_decode(byte(0)), srgb_decode(byte(1)), srgb_decode(byte(2)), f64::from(byte(3)) / 255.0)
    }
}

/// Which side of which interaction a box belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxRole {
    /// The parent segment's side of a blend joint.
    JointParent(Bone),
    /// The child segment's side of a blend joint (in the child's frame).
    JointChild(Bone),
    /// A segment's side of a contact with the segment given.
    Contact(usize),
    /// Where the layer segment given (a muscle, bone, dummy joint or vein) changes the skin:
    /// on the layer itself, and on each skin segment it blends with.
    Layer(usize),
    /// The rest of a skin segment whose other boxes held most of its support (see
    /// [`BAKE_WHOLE_SHARE`]).
    Whole,
}

/// A regular grid of [`GridTexel`]s over an axis-aligned box of a segment's rest frame.
#[derive(Clone, PartialEq)]
pub struct FieldGrid {
    density: Density,
    origin: DVec3,
    cell: f64,
    dims: [usize; 3],
    texels: Vec<GridTexel>,
    /// The texels' distance ratios alone, in the same order: a lookup of the value alone
    /// (most of a frame's: the region grids' samples and refinement) reads a quarter of the
    /// bytes, and the ratios of a body's grids stay in the cache where the texels did not.
    ratios: Vec<f32>,
}

impl std::fmt::Debug for FieldGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FieldGrid")
            .field("origin", &self.origin)
            .field("cell", &self.cell)
            .field("dims", &self.dims)
            .finish()
    }
}

impl FieldGrid {
    /// Nodes per axis that cover `bounds` at `cell` (at least two).
    fn dims_for(bounds: Aabb, cell: f64) -> [usize; 3] {
        let s = bounds.size() / cell;
        [s.x, s.y, s.z].map(|v| (v.ceil().max(0.0) as usize + 1).max(2))
    }

    /// Bakes `prim` (whose densities are `density`) over `bounds`.
    fn bake(prim: &dyn Primitive, density: Density, bounds: Aabb, cell: f64) -> FieldGrid {
        let dims = Self::dims_for(bounds, cell);
        let origin = bounds.min;
        let texels = (0..dims[0] * dims[1] * dims[2])
            .into_par_iter()
            .map(|n| {
                let (i, j, k) = (n % dims[0], (n / dims[0]) % dims[1], n / (dims[0] * dims[1]));
                let p = origin + DVec3::new(i as f64, j as f64, k as f64) * cell;
                let s = prim.sample(p);
                GridTexel::new(density.inverse(s.value), s.gradient, prim.color(p))
            })
            .collect::<Vec<GridTexel>>();
        let ratios = texels.iter().map(|t| t.value).collect();
        FieldGrid { density, origin, cell, dims, texels, ratios }
    }

    /// The box the grid covers, in the segment's rest frame.
    pub fn bounds(&self) -> Aabb {
        let d = DVec3::new(self.dims[0] as f64 - 1.0, self.dims[1] as f64 - 1.0, self.dims[2] as f64 - 1.0);
        Aabb::new(self.origin, self.origin + d * self.cell)
    }

    /// The grid's first node (its box's minimum corner).
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// Distance between nodes.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Nodes per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// The nodes, x fastest, then y, then z.
    pub fn texels(&self) -> &[GridTexel] {
        &self.texels
    }

    /// The nodes' distance ratios alone ([`GridTexel::value`]), in the nodes' order.
    pub fn ratios(&self) -> &[f32] {
        &self.ratios
    }

    /// Bytes the nodes take: the texels and their ratios ([`NODE_BYTES`] each).
    pub fn bytes(&self) -> usize {
        self.texels.len() * NODE_BYTES
    }

    /// The cell holding `p` (rest frame): its first node's index and `p`'s place in it (each
    /// coordinate in [0, 1]); `None` outside the grid.
    fn cell_of(&self, p: DVec3) -> Option<(usize, DVec3)> {
        let u = (p - self.origin) * (1.0 / self.cell);
        let [nx, ny, nz] = self.dims;
        let max = DVec3::new((nx - 1) as f64, (ny - 1) as f64, (nz - 1) as f64);
        if !(u.cmpge(DVec3::ZERO).all() && u.cmple(max).all()) {
            return None;
        }
        // The last node row belongs to the cell before it.
        let i = (u.x as usize).min(nx - 2);
        let j = (u.y as usize).min(ny - 2);
        let k = (u.z as usize).min(nz - 2);
        Some((i + nx * (j + ny * k), u - DVec3::new(i as f64, j as f64, k as f64)))
    }

    /// Corner `c` of a cell (bit 0: +x, bit 1: +y, bit 2: +z) as an offset from its first
    /// node, and its trilinear weight at place `t`.
    fn corner(&self, c: usize, t: DVec3) -> (usize, f64) {
        let [nx, ny, _] = self.dims;
        let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let w = (if di == 1 { t.x } else { 1.0 - t.x })
            * (if dj == 1 { t.y } else { 1.0 - t.y })
            * (if dk == 1 { t.z } else { 1.0 - t.z });
        (di + nx * (dj + ny * dk), w)
    }

    /// The cell holding `p` (rest frame) and the trilinear weights of its eight nodes, in
    /// the order x, then y, then z; `None` outside the grid.
    fn corners(&self, p: DVec3) -> Option<[(usize, f64); 8]> {
        let (base, t) = self.cell_of(p)?;
        Some(std::array::from_fn(|c| {
            let (offset, w) = self.corner(c, t);
            (base + offset, w)
        }))
    }

    /// The density of the trilinear distance ratio, and the trilinear gradient, at `p`
    /// (rest frame); `None` outside the grid.
    pub fn sample(&self, p: DVec3) -> Option<FieldSample> {
        Some(self.sample_at(&self.corners(p)?))
    }

    /// The value of [`FieldGrid::sample`] alone: the weights of [`FieldGrid::corners`], mixed
    /// in the same order, without listing the corners first (most of a frame's field lookups
    /// want the value alone), from the ratios kept on their own.
    pub fn value(&self, p: DVec3) -> Option<f64> {
        let (base, t) = self.cell_of(p)?;
        let [nx, ny, _] = self.dims;
        let ratios = self.ratios.get(base..=base + nx * ny + nx + 1)?;
        let mut g = 0.0;
        for c in 0..8 {
            let (offset, w) = self.corner(c, t);
            g += w * f64::from(ratios[offset]);
        }
        Some(self.density.value(g))
    }

    /// Trilinear linear RGBA colour at `p`; `None` outside the grid.
    pub fn color(&self, p: DVec3) -> Option<glam::DVec4> {
        Some(self.color_at(&self.corners(p)?))
    }

    /// [`FieldGrid::sample`] and, where the value is positive or when `always`,
    /// [`FieldGrid::color`], from one set of corners.
    pub fn sample_and_color(&self, p: DVec3, always: bool) -> Option<(FieldSample, Option<glam::DVec4>)> {
        let corners = self.corners(p)?;
        let s = self.sample_at(&corners);
        Some((s, (always || s.value > 0.0).then(|| self.color_at(&corners))))
    }

    /// [`FieldGrid::value`] and, where it is positive or when `always`, [`FieldGrid::color`],
    /// from one set of corners.
    pub fn value_and_color(&self, p: DVec3, always: bool) -> Option<(f64, Option<glam::DVec4>)> {
        let corners = self.corners(p)?;
        let v = self.value_at(&corners);
        Some((v, (always || v > 0.0).then(|| self.color_at(&corners))))
    }

    /// The field and gradient mixed over `corners` (from [`FieldGrid::corners`]).
    fn sample_at(&self, corners: &[(usize, f64); 8]) -> FieldSample {
        let (mut g, mut gradient) = (0.0, DVec3::ZERO);
        for &(n, w) in corners {
            let texel = &self.texels[n];
            g += w * f64::from(texel.value);
            gradient += w * texel.gradient();
        }
        FieldSample { value: self.density.value(g), gradient }
    }

    /// The field alone mixed over `corners` (from the ratios kept on their own, as
    /// [`FieldGrid::value`]).
    fn value_at(&self, corners: &[(usize, f64); 8]) -> f64 {
        self.density.value(corners.iter().map(|&(n, w)| w * f64::from(self.ratios[n])).sum())
    }

    /// The colour mixed over `corners`.
    fn color_at(&self, corners: &[(usize, f64); 8]) -> glam::DVec4 {
        corners.iter().map(|&(n, w)| w * self.texels[n].linear_color()).sum()
    }
}

/// A segment's primitive with its baked boxes: looks the field up where a box covers the
/// point, evaluates it exactly elsewhere (counted). Attributes and ray pieces stay exact.
pub struct BakedSegment {
    exact: Arc<ModifiedPolyblob>,
    grids: Vec<FieldGrid>,
    fallbacks: AtomicUsize,
}

impl std::fmt::Debug for BakedSegment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BakedSegment").field("grids", &self.grids).finish_non_exhaustive()
    }
}

impl BakedSegment {
    /// The segment's grids.
    pub fn grids(&self) -> &[FieldGrid] {
        &self.grids
    }

    /// The exact primitive behind the grids.
    pub fn exact(&self) -> &Arc<ModifiedPolyblob> {
        &self.exact
    }

    fn lookup(&self, p: DVec3) -> Option<FieldSample> {
        self.grids.iter().find_map(|g| g.sample(p))
    }
}

impl Primitive for BakedSegment {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.exact.bounds().contains(p) {
            return FieldSample::default();
        }
        self.lookup(p).unwrap_or_else(|| {
            self.fallbacks.fetch_add(1, Ordering::Relaxed);
            self.exact.sample(p)
        })
    }

    fn value(&self, p: DVec3) -> f64 {
        if !self.exact.bounds().contains(p) {
            return 0.0;
        }
        self.grids.iter().find_map(|g| g.value(p)).unwrap_or_else(|| {
            self.fallbacks.fetch_add(1, Ordering::Relaxed);
            self.exact.value(p)
        })
    }

    fn color(&self, p: DVec3) -> glam::DVec4 {
        self.grids.iter().find_map(|g| g.color(p)).unwrap_or_else(|| self.exact.color(p))
    }

    fn value_and_color(&self, p: DVec3, always: bool) -> (f64, Option<glam::DVec4>) {
        if !self.exact.bounds().contains(p) {
            return (0.0, always.then(|| self.color(p)));
        }
        self.grids.iter().find_map(|g| g.value_and_color(p, always)).unwrap_or_else(|| {
            self.fallbacks.fetch_add(1, Ordering::Relaxed);
            let v = self.exact.value(p);
            (v, (always || v > 0.0).then(|| self.exact.color(p)))
        })
    }

    fn sample_and_color(&self, p: DVec3, always: bool) -> (FieldSample, Option<glam::DVec4>) {
        if !self.exact.bounds().contains(p) {
            return (FieldSample::default(), always.then(|| self.color(p)));
        }
        self.grids.iter().find_map(|g| g.sample_and_color(p, always)).unwrap_or_else(|| {
            self.fallbacks.fetch_add(1, Ordering::Relaxed);
            let s = self.exact.sample(p);
            (s, (always || s.value > 0.0).then(|| self.exact.color(p)))
        })
    }

    fn bounds(&self) -> Aabb {
        self.exact.bounds()
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        self.exact.attributes(p)
    }

    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        self.exact.ray_pieces(o, d, t0, t1)
    }
}

/// A planned box: which segment, what for, where (segment rest frame), how fine.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedBox {
    /// Segment index.
    pub segment: usize,
    /// What the box is for (overlapping boxes of one segment are merged into one).
    pub roles: Vec<BoxRole>,
    /// The box.
    pub bounds: Aabb,
    /// Its grid cell: the setting, or finer for a small primitive (an eye), so its support
    /// spans at least [`MIN_NODES_ACROSS`] nodes.
    pub cell: f64,
    /// Grid nodes per axis.
    pub dims: [usize; 3],
}

/// A skin segment whose planned boxes span at least this share of its support box is baked
/// whole (see [`BakedBody::plan`]): on the default body that is every skin segment, for 2%
/// more memory, and no region grid point of a seated meeting falls outside the grids (the
/// head's and hands' boxes held only their joints' side; 1,500 exact evaluations a frame).
pub const BAKE_WHOLE_SHARE: f64 = 0.5;

/// Fewest grid nodes across a primitive's smallest support extent.
pub const MIN_NODES_ACROSS: f64 = 8.0;

impl PlannedBox {
    /// Bytes its grid will take.
    pub fn bytes(&self) -> usize {
        self.dims.iter().product::<usize>() * NODE_BYTES
    }
}

/// Merges boxes of one segment while the merged box is no bigger than the two apart.
fn merge_overlapping(boxes: &mut Vec<PlannedBox>) {
    loop {
        let pair = (0..boxes.len()).find_map(|i| {
            (i + 1..boxes.len())
                .find(|&k| {
                    boxes[i].segment == boxes[k].segment
                        && boxes[i].bounds.union(boxes[k].bounds).volume()
                            <= boxes[i].bounds.volume() + boxes[k].bounds.volume()
                })
                .map(|k| (i, k))
        });
        let Some((i, k)) = pair else { break };
        let other = boxes.remove(k);
        let b = &mut boxes[i];
        b.bounds = b.bounds.union(other.bounds);
        b.roles.extend(other.roles);
        b.dims = FieldGrid::dims_for(b.bounds, b.cell);
    }
}

/// Every box's grid of one body, baked.
#[derive(Debug)]
pub struct BakedBody {
    /// The boxes, in the order their grids were baked.
    pub boxes: Vec<PlannedBox>,
    /// One baked primitive per segment of the body (same order as `Body::segments`).
    pub segments: Vec<Arc<BakedSegment>>,
    /// The settings used.
    pub settings: GridSettings,
    /// Wall time of the bake.
    pub bake_time: Duration,
}

impl BakedBody {
    /// The boxes `body` needs at `settings` (no baking): checks the cell and the budget.
    pub fn plan(body: &Body, settings: &GridSettings) -> Result<Vec<PlannedBox>> {
        let cell = settings.cell;
        if !(cell.is_finite() && (0.001..=0.1).contains(&cell)) {
            return Err(AvatarError::GridCell(cell));
        }
        let margin = 2.0 * cell;
        let rest = body.skeleton.forward_kinematics(glam::Vec3::ZERO, glam::Quat::IDENTITY, &[]);
        let mut boxes = Vec::new();
        let push = |boxes: &mut Vec<PlannedBox>, segment: usize, role: BoxRole, b: Aabb| {
            let support = body.segments[segment].primitive.bounds();
            let b = b.intersection(support);
            if !b.is_empty() {
                let cell = cell.min(support.size().min_element() / MIN_NODES_ACROSS);
                boxes.push(PlannedBox {
                    segment,
                    roles: vec![role],
                    bounds: b,
                    cell,
                    dims: FieldGrid::dims_for(b, cell),
                });
            }
        };
        for j in &body.joints {
            let Some(t) = rest.get(j.bone.index()) else { continue };
            let centre = DVec3::from(glam::Vec3::from(t.translation));
            let qs = range_rotations(j.bone);
            let (pb, cb) = (body.segments[j.parent].primitive.bounds(), body.segments[j.child].primitive.bounds());
            let child_swept = swept(cb, centre, qs.iter().copied());
            let parent_swept = swept(pb, centre, qs.iter().map(|q| q.inverse()));
            push(&mut boxes, j.parent, BoxRole::JointParent(j.bone), child_swept.expanded(margin));
            push(&mut boxes, j.child, BoxRole::JointChild(j.bone), parent_swept.expanded(margin));
        }
        // Contacts: where the two objects' segments' support boxes meet (with room for the
        // small motions of eyes in their sockets).
        for &(a, b) in &body.contacts {
            for &s in &body.objects[a].segments {
                for &t in &body.objects[b].segments {
                    let (sb, tb) = (body.segments[s].primitive.bounds(), body.segments[t].primitive.bounds());
                    if sb.intersection(tb.expanded(margin)).is_empty() {
                        continue;
                    }
                    push(&mut boxes, s, BoxRole::Contact(t), tb.expanded(4.0 * margin));
                    push(&mut boxes, t, BoxRole::Contact(s), sb.expanded(4.0 * margin));
                }
            }
        }
        // Layers: their whole support (a muscle's unscaled one: a contracted muscle is looked
        // up at the unscaled point), and the skin around them as far as the polygonizer's
        // region for the layer reaches (its boxes plus their margin of 1.5 cells).
        for (l, seg) in body.segments.iter().enumerate() {
            let Some(layer) = seg.layer else { continue };
            push(&mut boxes, l, BoxRole::Layer(l), seg.primitive.bounds().expanded(margin));
            let contracted = layer.actuation.map_or(seg.primitive.bounds(), |a| {
                vistel_field::Stretched::new(seg.primitive.clone(), a.scaling(1.0)).bounds()
            });
            for reach in body.layer_reach(l) {
                // Within reach of the layer.
                let region = reach.expanded(1.5 * cell + margin).intersection(contracted.expanded(2.0 * cell + margin));
                for &s in &body.objects[seg.object].segments {
                    if body.segments[s].layer.is_none() {
                        push(&mut boxes, s, BoxRole::Layer(l), region);
                    }
                }
            }
        }
        // A skin segment whose boxes already hold most of its support is baked whole: the
        // regions around it (a head, a hand) sample all of it, and every lookup outside its
        // boxes is an exact evaluation.
        let whole: Vec<usize> = (0..body.segments.len())
            .filter(|&s| {
                let seg = &body.segments[s];
                let held = boxes.iter().filter(|b| b.segment == s).fold(Aabb::EMPTY, |u, b| u.union(b.bounds));
                // (Boxes are cut to the support: `held` lies inside it.)
                let support = seg.primitive.bounds().volume();
                seg.layer.is_none()
                    && !held.is_empty()
                    && held.volume() >= settings.whole_share * support
                    && held.volume() < (1.0 - 1e-9) * support
            })
            .collect();
        for s in whole {
            push(&mut boxes, s, BoxRole::Whole, body.segments[s].primitive.bounds());
        }
        merge_overlapping(&mut boxes);
        let bytes: usize = boxes.iter().map(PlannedBox::bytes).sum();
        if bytes > settings.budget {
            return Err(AvatarError::GridBudget { bytes, budget: settings.budget, cell });
        }
        Ok(boxes)
    }

    /// Bakes every box of `body`; `progress(done, total)` is called after each box.
    pub fn bake(body: &Body, settings: &GridSettings, progress: &(dyn Fn(usize, usize) + Sync)) -> Result<BakedBody> {
        let start = Instant::now();
        let boxes = Self::plan(body, settings)?;
        let done = AtomicUsize::new(0);
        let total = boxes.len();
        let grids: Vec<FieldGrid> = boxes
            .par_iter()
            .map(|b| {
                let prim = &body.segments[b.segment].primitive;
                let density = prim.density(0).unwrap_or(Density::Wyvill);
                let g = FieldGrid::bake(prim.as_ref(), density, b.bounds, b.cell);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                g
            })
            .collect();
        let mut per_segment: Vec<Vec<FieldGrid>> = vec![Vec::new(); body.segments.len()];
        for (b, g) in boxes.iter().zip(grids) {
            per_segment[b.segment].push(g);
        }
        let segments = body
            .segments
            .iter()
            .zip(per_segment)
            .map(|(s, grids)| {
                Arc::new(BakedSegment { exact: s.primitive.clone(), grids, fallbacks: AtomicUsize::new(0) })
            })
            .collect();
        Ok(BakedBody { boxes, segments, settings: *settings, bake_time: start.elapsed() })
    }

    /// Bytes all grids take.
    pub fn bytes(&self) -> usize {
        self.segments.iter().flat_map(|s| s.grids.iter()).map(FieldGrid::bytes).sum()
    }

    /// Lookups that fell outside every box and were evaluated exactly, since baking or the
    /// last [`BakedBody::reset_fallbacks`].
    pub fn fallbacks(&self) -> usize {
        self.segments.iter().map(|s| s.fallbacks.load(Ordering::Relaxed)).sum()
    }

    /// How far the baked surface lies from the exact one: at every vertex of every
    /// segment's `W` inside a box (where the isolated field is exactly `T`), the baked
    /// field's difference from `T` over the exact gradient's length.
    pub fn surface_error(&self, body: &Body) -> SurfaceError {
        let mut d: Vec<f64> = body
            .segments
            .iter()
            .zip(&self.segments)
            .flat_map(|(s, b)| {
                s.primitive.shape().positions().iter().filter_map(move |&w| {
                    let g = b.lookup(w)?;
                    let e = s.primitive.sample(w);
                    Some((g.value - e.value).abs() / e.gradient.length().max(1e-9))
                })
            })
            .collect();
        d.sort_by(f64::total_cmp);
        let n = d.len();
        let at = |q: f64| d.get(((n as f64 * q) as usize).min(n.saturating_sub(1))).copied().unwrap_or(0.0);
        SurfaceError {
            vertices: n,
            mean: d.iter().sum::<f64>() / n.max(1) as f64,
            p99: at(0.99),
            max: d.last().copied().unwrap_or(0.0),
        }
    }

    /// Sets the fallback count back to zero.
    pub fn reset_fallbacks(&self) {
        for s in &self.segments {
            s.fallbacks.store(0, Ordering::Relaxed);
        }
    }
}

/// Distances of the baked surface from the exact one, metres (see
/// [`BakedBody::surface_error`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceError {
    /// Vertices measured.
    pub vertices: usize,
    /// Mean distance.
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// Rotations sampling a joint's whole range: every combination of its anatomical motions at
/// `RANGE_SAMPLES` (seven) angles each.
pub fn range_rotations(bone: Bone) -> Vec<DQuat> {
    let mut out = vec![DQuat::IDENTITY];
    for m in [Motion::Flexion, Motion::Abduction, Motion::Twist] {
        let Some((lo, hi)) = bone.range(m) else { continue };
        let steps: Vec<DQuat> = (0..RANGE_SAMPLES)
            .filter_map(|k| bone.anatomical_rotation(m, lo + (hi - lo) * k as f32 / (RANGE_SAMPLES - 1) as f32))
            .map(|q| q.as_dquat())
            .collect();
        out = out.iter().flat_map(|&a| steps.iter().map(move |&b| a * b)).collect();
    }
    out
}

/// The box holding `b` rotated about `centre` by each of `rotations`, plus the bulge of the
/// arcs between samples.
fn swept(b: Aabb, centre: DVec3, rotations: impl Iterator<Item = DQuat>) -> Aabb {
    let corners = b.corners();
    let reach = corners.iter().map(|c| (*c - centre).length()).fold(0.0, f64::max);
    // Between two samples θ apart a point strays at most r(1 − cos(θ/2)) from their chord;
    // the widest range (shoulder flexion) is 240°.
    let half_step = (240.0 / (RANGE_SAMPLES - 1) as f64 / 2.0).to_radians();
    let bulge = reach * (1.0 - half_step.cos());
    rotations
        .fold(Aabb::EMPTY, |acc, q| corners.iter().fold(acc, |acc, &c| acc.include(centre + q * (c - centre))))
        .expanded(bulge)
}
