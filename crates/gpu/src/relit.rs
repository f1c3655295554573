//! The geometry the room layer's relit pass draws: the room's triangles a participant's
//! shadow can reach, and the screen tiles it can reach them in.
//!
//! The key light's shadow map is an orthographic view, so a caster darkens a surface point
//! only if the point lies behind it along the light, within the shadow filter's reach
//! across it. [`ShadowPrisms`] bounds that per changing caster on the CPU: the prism along
//! the light over the convex hull of its vertices (widened by the filter's reach), behind
//! its nearest depth; and within it, column by column across the light, the nearest depth
//! the caster's triangles reach there. The relit pass draws only the room's triangles that
//! meet a prism and lie behind one of its columns ([`ShadowPrisms::select`]), whole, so each
//! lands exactly on the samples the layer holds; and only inside the screen tiles where
//! those triangles' parts behind the columns fall ([`ScreenTiles`]), less the tiles where
//! the room layer's depths show them hidden ([`crate::tile_depth`]), as scissor
//! rectangles. On a software rasterizer the relit pass costs what it covers: a seated
//! participant's chair lies inside their prism, whole, but mostly not behind them along the
//! light, nor where the room lets it be seen.

use glam::{Mat4, Vec2, Vec3, Vec4};
use std::sync::Arc;
use vistel_scene::{Mesh, Vertex};

/// Rows of the light's view in which a caster's extreme points are kept for its hull.
const HULL_ROWS: usize = 512;

/// One caster's shadow volume in the light's normalised coordinates: the convex hull of
/// its vertices across the light, widened, as half-planes `w · c ≤ bound` (w's z zero),
/// and everything behind its nearest depth, lowered.
#[derive(Debug, Clone)]
struct Prism {
    planes: Vec<(Vec3, f32)>,
    /// The hull's bounds across the light (widened).
    lo: Vec2,
    hi: Vec2,
    /// The nearest depth it can shade from.
    cap: f32,
    /// The nearest depth it can shade from, column by column ...
    columns: Columns,
    /// ... and in blocks of [`MASK_BLOCK`]² columns, for the screen tiles.
    blocks: Columns,
}

/// Columns per side of the blocks whose footprints on a receiver mark the screen's tiles.
const MASK_BLOCK: usize = 4;

/// The most columns a caster's grid has along either axis.
const MAX_COLUMNS: usize = 128;

/// A caster's nearest depths over a grid of columns across the light: each column holds the
/// least depth any point of the caster within reach of it can have (infinite where none is).
/// A receiver point behind no column's depth cannot be darkened by it, however close it is
/// to the caster's hull: the hull's prism holds the chair a participant sits on, and the
/// columns hold only what lies behind the participant.
#[derive(Debug, Clone)]
struct Columns {
    /// The grid's corner (least x, y) and cell size, in the light's normalised units.
    origin: Vec2,
    cell: f32,
    nx: usize,
    ny: usize,
    depth: Vec<f32>,
}

impl Columns {
    /// An empty grid over `lo..hi` with cells of about `cell` (fewer when that would make
    /// more than [`MAX_COLUMNS`] along an axis).
    fn new(lo: Vec2, hi: Vec2, cell: f32) -> Columns {
        let extent = (hi - lo).max(Vec2::splat(1e-6));
        let cell = cell.max(extent.max_element() / MAX_COLUMNS as f32).max(1e-6);
        let n = (extent / cell).ceil();
        let (nx, ny) = ((n.x as usize).clamp(1, MAX_COLUMNS + 1), (n.y as usize).clamp(1, MAX_COLUMNS + 1));
        Columns { origin: lo, cell, nx, ny, depth: vec![f32::INFINITY; nx * ny] }
    }

    /// The columns over `lo..hi` (clamped to the grid; none when it lies beside it).
    fn range(&self, lo: Vec2, hi: Vec2) -> Option<(std::ops::Range<usize>, std::ops::Range<usize>)> {
        let a = ((lo - self.origin) / self.cell).floor();
        let b = ((hi - self.origin) / self.cell).floor();
        if !(a.is_finite() && b.is_finite()) || b.x < 0.0 || b.y < 0.0 || a.x >= self.nx as f32 || a.y >= self.ny as f32
        {
            return None;
        }
        let clamp = |v: f32, n: usize| (v.max(0.0) as usize).min(n - 1);
        Some((clamp(a.x, self.nx)..clamp(b.x, self.nx) + 1, clamp(a.y, self.ny)..clamp(b.y, self.ny) + 1))
    }

    /// Lowers the columns over `lo..hi` (across the light) to `depth`.
    fn lower(&mut self, lo: Vec2, hi: Vec2, depth: f32) {
        if let Some((xs, ys)) = self.range(lo, hi) {
            for y in ys {
                for d in &mut self.depth[y * self.nx + xs.start..y * self.nx + xs.end] {
                    *d = d.min(depth);
                }
            }
        }
    }

    /// The same grid in blocks of `factor × factor` columns, each holding its least depth.
    fn pooled(&self, factor: usize) -> Columns {
        let factor = factor.max(1);
        let (nx, ny) = (self.nx.div_ceil(factor), self.ny.div_ceil(factor));
        let mut depth = vec![f32::INFINITY; nx * ny];
        for y in 0..self.ny {
            for x in 0..self.nx {
                let d = &mut depth[(y / factor) * nx + x / factor];
                *d = d.min(self.depth[y * self.nx + x]);
            }
        }
        Columns { origin: self.origin, cell: self.cell * factor as f32, nx, ny, depth }
    }

    /// The least and greatest corners of column (x, y).
    fn cell_bounds(&self, x: usize, y: usize) -> (Vec2, Vec2) {
        let lo = self.origin + Vec2::new(x as f32, y as f32) * self.cell;
        (lo, lo + Vec2::splat(self.cell))
    }

    /// Whether a column over `lo..hi` has a depth in front of `depth(its least and
    /// greatest corners)`.
    fn any_before(&self, lo: Vec2, hi: Vec2, depth: impl Fn(Vec2, Vec2) -> f32) -> bool {
        self.range(lo, hi).is_some_and(|(xs, ys)| {
            ys.into_iter().any(|y| {
                xs.clone().any(|x| {
                    let (a, b) = self.cell_bounds(x, y);
                    self.depth[y * self.nx + x] < depth(a, b)
                })
            })
        })
    }
}

/// The changing casters' shadow volumes in the key light's view (see the module): per
/// caster, the prism over the convex hull of its silhouette, behind its nearest depth, and
/// its columns of nearest depths within it.
#[derive(Debug, Clone)]
pub struct ShadowPrisms {
    /// World → the light's normalised device coordinates (orthographic: affine).
    light: Mat4,
    /// Normalised units per metre across the light and along it (the map's axes are
    /// orthogonal and uniformly scaled; the depth axis has its own scale).
    across: f32,
    along: f32,
    /// Its inverse: the light's normalised coordinates → world.
    from_light: Mat4,
    prisms: Vec<Prism>,
}

/// The convex hull of points (Andrew's monotone chain), counter-clockwise, without
/// repeated or collinear points.
fn hull(mut p: Vec<Vec2>) -> Vec<Vec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut h: Vec<Vec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let points: Box<dyn Iterator<Item = &Vec2>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in points {
            while h.len() >= start + 2 && turn(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        // The last point of each chain starts the other.
        h.pop();
    }
    h
}

impl ShadowPrisms {
    /// No casters yet, in the light's view `light` (world → normalised device coordinates
    /// of an orthographic shadow map).
    pub fn new(light: Mat4) -> ShadowPrisms {
        let rows = light.transpose();
        let across = rows.x_axis.truncate().length().max(rows.y_axis.truncate().length());
        let along = rows.z_axis.truncate().length();
        ShadowPrisms { light, across, along, from_light: light.inverse(), prisms: Vec::new() }
    }

    /// Adds a caster: its vertices (model space, placed by `model`) and its triangles
    /// (indices into them; a triangle referring past them is skipped). A receiver point is
    /// shaded by shadow-map texels within `margin` (metres, across the light) of it; the
    /// margin lowers the depths as well (the shading point lies off the surface, along its
    /// normal).
    pub fn add(&mut self, vertices: &[Vec3], model: Mat4, triangles: &[u32], margin: f32) {
        self.prisms.extend(self.prism(vertices, model, triangles, margin));
    }

    /// Adds casters as [`ShadowPrisms::add`] does, in parallel.
    pub fn add_all(&mut self, casters: &[(&[Vec3], Mat4, &[u32])], margin: f32) {
        use rayon::prelude::*;
        let prisms: Vec<Option<Prism>> = casters
            .par_iter()
            .map(|&(vertices, model, triangles)| self.prism(vertices, model, triangles, margin))
            .collect();
        self.prisms.extend(prisms.into_iter().flatten());
    }

    /// One caster's volume (none when it has no finite vertex).
    fn prism(&self, vertices: &[Vec3], model: Mat4, triangles: &[u32], margin: f32) -> Option<Prism> {
        let to_light = self.light * model;
        let (reach, lower) = (margin * self.across, margin * self.along);
        let at: Vec<Vec3> = vertices.iter().map(|&p| to_light.project_point3(p)).collect();
        // The prism: the convex hull of the vertices holds their triangles, and their
        // nearest depth is a vertex's. The hull of each row's leftmost and rightmost points
        // (rows of the light's view): a point between them lies within a row's height of
        // their segment, so the hull widened by that holds every point — and is made from
        // about a thousand points, not a participant's thousands of vertices.
        let mut nearest = f32::INFINITY;
        let mut rows: Vec<Option<(Vec2, Vec2)>> = vec![None; HULL_ROWS];
        // (Points above or below the view's rows are kept as they are.)
        let mut beyond = Vec::new();
        for &c in at.iter().filter(|c| c.is_finite()) {
            nearest = nearest.min(c.z);
            let q = c.truncate();
            let r = ((q.y + 1.0) * 0.5 * HULL_ROWS as f32).floor();
            if !(0.0..HULL_ROWS as f32).contains(&r) {
                beyond.push(q);
                continue;
            }
            let row = rows[r as usize].get_or_insert((q, q));
            if q.x < row.0.x {
                row.0 = q;
            }
            if q.x > row.1.x {
                row.1 = q;
            }
        }
        let mut points: Vec<Vec2> = rows.into_iter().flatten().flat_map(|(a, b)| [a, b]).collect();
        points.extend(beyond);
        let widened = reach + 2.0 / HULL_ROWS as f32;
        let h = hull(points);
        if h.is_empty() {
            return None;
        }
        let mut planes = Vec::with_capacity(h.len() + 4);
        for k in 0..h.len() {
            let (a, b) = (h[k], h[(k + 1) % h.len()]);
            let edge = b - a;
            if edge.length_squared() > 0.0 {
                // Outward of a counter-clockwise hull: the edge turned clockwise.
                let n = Vec2::new(edge.y, -edge.x).normalize();
                planes.push((n.extend(0.0), n.dot(a) + widened));
            }
        }
        let (lo, hi) = h.iter().fold((Vec2::INFINITY, Vec2::NEG_INFINITY), |(lo, hi), &q| (lo.min(q), hi.max(q)));
        let (lo, hi) = (lo - Vec2::splat(widened), hi + Vec2::splat(widened));
        // The hull's bounds too (one or two points make no edges; sharp corners reach less
        // far out than the widened bounds).
        planes.extend([(Vec3::NEG_X, -lo.x), (Vec3::X, hi.x), (Vec3::NEG_Y, -lo.y), (Vec3::Y, hi.y)]);
        let cap = nearest - lower;
        planes.push((Vec3::NEG_Z, -cap));
        // The columns: each triangle's nearest depth (a corner's) over its bounds across
        // the light, widened by the reach (the map's texels it covers lie inside them).
        let mut columns = Columns::new(lo, hi, reach);
        for t in triangles.chunks_exact(3) {
            let (Some(&a), Some(&b), Some(&c)) = (at.get(t[0] as usize), at.get(t[1] as usize), at.get(t[2] as usize))
            else {
                continue;
            };
            if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                continue;
            }
            let (tlo, thi) = (a.min(b).min(c), a.max(b).max(c));
            columns.lower(tlo.truncate() - Vec2::splat(reach), thi.truncate() + Vec2::splat(reach), tlo.z - lower);
        }
        let blocks = columns.pooled(MASK_BLOCK);
        Some(Prism { planes, lo, hi, cap, columns, blocks })
    }

    /// Whether no caster was added.
    pub fn is_empty(&self) -> bool {
        self.prisms.is_empty()
    }

    /// The receivers (see [`Receivers`]) that meet a caster's shadow volume, appended to
    /// `out` whole, as a triangle list in their draw's model space; the screen tiles their
    /// parts inside the volumes fall on are marked in `eyes` (the eyes `receivers` was
    /// made for).
    ///
    /// Whole, not cut to the volumes: a piece of a triangle is rasterized from other
    /// corners, so its samples' depths and coverage are not exactly its triangle's, and the
    /// relit pass must land on the samples the layer holds (cut pieces left a sample here
    /// and there unlit next to a participant's foot, and slivers seen edge-on failed the
    /// depth test). The relit pass draws them inside the marked tiles only (a scissor drops
    /// pixels, it does not move samples).
    pub fn select(&self, receivers: &Receivers, out: &mut Vec<Vertex>, eyes: &mut [ScreenTiles]) {
        let Some((all_lo, all_hi)) =
            self.prisms.iter().map(|p| (p.lo, p.hi)).reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
        else {
            return;
        };
        let from_light = self.from_light;
        for r in &receivers.triangles {
            let Receiver { corners: _, at, lo, hi, wide, deep, plane, .. } = *r;
            let (x0, x1) = (lo.truncate() - Vec2::splat(wide), hi.truncate() + Vec2::splat(wide));
            if x1.x < all_lo.x || x1.y < all_lo.y || x0.x > all_hi.x || x0.y > all_hi.y {
                continue;
            }
            // The deepest a point of the triangle's plane within reach of the triangle can
            // lie over a rectangle across the light.
            let deepest = |a: Vec2, b: Vec2| -> f32 {
                let z = plane.map_or(hi.z, |g| {
                    let centre = (a + b) * 0.5;
                    at[0].z + g.dot(centre - at[0].truncate()) + g.abs().dot((b - a) * 0.5)
                });
                z.min(hi.z) + deep
            };
            let meets = |p: &Prism| {
                // Beside the volume, or the whole triangle in front of its nearest depth.
                if x1.x < p.lo.x || x1.y < p.lo.y || x0.x > p.hi.x || x0.y > p.hi.y || hi.z < p.cap - deep {
                    return false;
                }
                // Behind no column's depth.
                if !p.columns.any_before(x0, x1, deepest) {
                    return false;
                }
                // The volume widened: its sides across the light, its cap along it.
                let planes = p.planes.iter().map(|&(n, b)| (n, b + if n.z == 0.0 { wide } else { deep }));
                clip_polygon(at.to_vec(), planes).len() >= 3
            };
            let reached: Vec<&Prism> = self.prisms.iter().filter(|p| meets(p)).collect();
            if reached.is_empty() {
                continue;
            }
            out.extend(r.corners);
            for p in reached {
                let Some((xs, ys)) = p.blocks.range(x0, x1) else { continue };
                for y in ys {
                    for x in xs.clone() {
                        let (a, b) = p.blocks.cell_bounds(x, y);
                        if p.blocks.depth[y * p.blocks.nx + x] >= deepest(a, b) {
                            continue;
                        }
                        // The block (widened, and within the triangle's bounds) on the
                        // triangle's plane: every point of the triangle it can shade.
                        let (q0, q1) = ((a - Vec2::splat(wide)).max(x0), (b + Vec2::splat(wide)).min(x1));
                        let corners = plane.map(|g| {
                            [(q0.x, q0.y), (q1.x, q0.y), (q1.x, q1.y), (q0.x, q1.y)]
                                .map(|(u, v)| Vec3::new(u, v, at[0].z + g.dot(Vec2::new(u, v) - at[0].truncate())))
                        });
                        for (e, tri_bounds) in eyes.iter_mut().zip(&r.screen) {
                            // The part lies in both: its pixels in both bounds, its nearest
                            // depth behind both nearest.
                            let on_plane = corners.as_ref().and_then(|c| e.bounds(c, from_light));
                            e.mark(match (on_plane, *tri_bounds) {
                                (Some(a), Some(b)) => Some((a.0.max(b.0), a.1.min(b.1), a.2.max(b.2))),
                                (a, b) => a.or(b),
                            });
                        }
                    }
                }
            }
        }
    }
}

/// One static draw's triangles as [`ShadowPrisms::select`] tests them, worked out once for
/// a view of the room layer (they depend on the light and the eyes, not on the casters).
#[derive(Debug, Clone, Default)]
pub struct Receivers {
    triangles: Vec<Receiver>,
}

/// A receiver triangle: its corners (model space), in the light's view, and on each eye.
#[derive(Debug, Clone)]
struct Receiver {
    corners: [Vertex; 3],
    /// Corners in the light's normalised coordinates, and their bounds.
    at: [Vec3; 3],
    lo: Vec3,
    hi: Vec3,
    /// How far a pixel's centre can lie from its samples on the triangle, across the light
    /// and along it (normalised units).
    wide: f32,
    deep: f32,
    /// The plane in the light's view, z = z0 + g · (xy − xy0) (none when seen edge-on).
    plane: Option<Vec2>,
    /// Per eye, its pixel bounds and nearest depth (none when it reaches behind the eye).
    screen: Vec<Option<ScreenBounds>>,
}

impl Receivers {
    /// The triangles of `mesh` placed by `model`, in the light of `prisms` and on `eyes`.
    /// A multisampled pixel is shaded once, at its centre, even for a triangle that covers
    /// only some of its samples: so the volumes are widened, per triangle, by
    /// `pixel(world point, world normal)` — how far (metres) on the triangle's plane a
    /// pixel's centre can lie from its samples there — taken at its corners. Triangles with
    /// indices out of range or corners not finite are left out.
    pub fn new(
        prisms: &ShadowPrisms,
        mesh: &Mesh,
        model: Mat4,
        pixel: impl Fn(Vec3, Vec3) -> f32,
        eyes: &[ScreenTiles],
    ) -> Receivers {
        let to_light = prisms.light * model;
        let mut triangles = Vec::with_capacity(mesh.indices.len() / 3);
        for t in mesh.indices.chunks_exact(3) {
            let (Some(&a), Some(&b), Some(&c)) =
                (mesh.vertices.get(t[0] as usize), mesh.vertices.get(t[1] as usize), mesh.vertices.get(t[2] as usize))
            else {
                continue;
            };
            let corners = [a, b, c];
            let at = corners.map(|v| to_light.project_point3(Vec3::from(v.position)));
            let (lo, hi) = at.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), c| (lo.min(*c), hi.max(*c)));
            if !(lo.is_finite() && hi.is_finite()) {
                continue;
            }
            let world = corners.map(|v| model.transform_point3(Vec3::from(v.position)));
            let normal = (world[1] - world[0]).cross(world[2] - world[0]).normalize_or_zero();
            let widen = world.iter().map(|&w| pixel(w, normal)).fold(0.0f32, f32::max);
            let n = (at[1] - at[0]).cross(at[2] - at[0]);
            triangles.push(Receiver {
                corners,
                at,
                lo,
                hi,
                wide: widen * prisms.across,
                deep: widen * prisms.along,
                plane: (n.z.abs() > 1e-3 * n.length()).then(|| -n.truncate() / n.z),
                screen: eyes.iter().map(|e| e.bounds(&world, Mat4::IDENTITY)).collect(),
            });
        }
        Receivers { triangles }
    }
}

/// Pixels per side of a screen tile ([`ScreenTiles`]).
pub const TILE: u32 = 16;

/// The tile column (or row) of pixel coordinate `v`, from 0 (not clamped at the far side).
fn tile_of(v: f32) -> u32 {
    (v / TILE as f32).floor().max(0.0) as u32
}

/// One eye's image in tiles of [`TILE`] pixels, marked where the relit pass must draw
/// ([`ShadowPrisms::select`]); [`ScreenTiles::rects`] gives them as scissor rectangles.
/// With the room layer's tiles' farthest depths ([`crate::tile_depth`]), a receiver is not
/// marked in a tile where it lies behind every sample the room shows there.
#[derive(Debug, Clone)]
pub struct ScreenTiles {
    view_proj: Mat4,
    size: (u32, u32),
    tiles: (u32, u32),
    marked: Vec<bool>,
    /// Shared with the room layer (and the other draws' copies of these tiles).
    farthest: Option<Arc<[f32]>>,
}

/// A rectangle of pixels: x, y (from the top left), width, height.
pub type Rect = [u32; 4];

/// How much nearer than a tile's farthest depth (normalised) a receiver must be to count as
/// hidden there: the CPU's and the rasterizer's roundings (a few millimetres at metres).
const HIDDEN_BY: f32 = 1e-5;

/// Pixel bounds (x right, y down) and the nearest normalised depth of some points.
type ScreenBounds = (Vec2, Vec2, f32);

impl ScreenTiles {
    /// No tile marked, for an eye of `view_proj` (world → clip) and a `w × h` image, and
    /// the farthest depth of each tile where the room hides what lies behind (rows of
    /// tiles from the top; ignored unless one per tile).
    pub fn new(view_proj: Mat4, w: u32, h: u32, farthest: Option<Arc<[f32]>>) -> ScreenTiles {
        let tiles = crate::tile_depth::tiles(w, h);
        let n = (tiles.0 * tiles.1) as usize;
        let farthest = farthest.filter(|f| f.len() == n);
        ScreenTiles { view_proj, size: (w, h), tiles, marked: vec![false; n], farthest }
    }

    /// A clip-space point on the image: pixels (x right, y down) and normalised depth; none
    /// behind the eye (or not finite).
    fn on_image(&self, c: Vec4) -> Option<Vec3> {
        let (w, h) = (self.size.0 as f32, self.size.1 as f32);
        (c.w > 1e-6 && c.is_finite())
            .then(|| Vec3::new((c.x / c.w + 1.0) * 0.5 * w, (1.0 - c.y / c.w) * 0.5 * h, c.z / c.w))
    }

    /// The pixel bounds and nearest depth of points placed by `m`; none when one is behind
    /// the eye (or not finite), as their projection then bounds nothing.
    fn bounds(&self, points: &[Vec3], m: Mat4) -> Option<ScreenBounds> {
        let to_clip = self.view_proj * m;
        points.iter().try_fold((Vec2::INFINITY, Vec2::NEG_INFINITY, f32::INFINITY), |(lo, hi, near), &p| {
            let q = self.on_image(to_clip * p.extend(1.0))?;
            Some((lo.min(q.truncate()), hi.max(q.truncate()), near.min(q.z)))
        })
    }

    /// Marks the tiles under `bounds` (pixels), grown by a pixel, where its nearest depth
    /// is not hidden; every tile when none.
    fn mark(&mut self, bounds: Option<ScreenBounds>) {
        let (tx, ty) = self.tiles;
        let Some((lo, hi, near)) = bounds else {
            self.marked.fill(true);
            return;
        };
        if lo.x > hi.x || lo.y > hi.y {
            return;
        }
        let tile = |v: f32, n: u32| tile_of(v).min(n);
        let (a, b) = (lo - Vec2::ONE, hi + Vec2::ONE);
        let (x0, x1) = (tile(a.x, tx), (tile(b.x, tx) + 1).min(tx));
        let (y0, y1) = (tile(a.y, ty), (tile(b.y, ty) + 1).min(ty));
        for y in y0..y1 {
            for x in x0..x1 {
                let t = (y * tx + x) as usize;
                if self.farthest.as_ref().is_none_or(|f| near <= f[t] + HIDDEN_BY) {
                    self.marked[t] = true;
                }
            }
        }
    }

    /// Whether the room hides every sample under `bounds` (pixels, grown by a pixel; nearest
    /// normalised depth): each tile under them has its farthest depth in front of the nearest,
    /// or they lie beside the image. False without the room's depths.
    fn hides(&self, (lo, hi, near): ScreenBounds) -> bool {
        let Some(farthest) = &self.farthest else { return false };
        let (w, h) = (self.size.0 as f32, self.size.1 as f32);
        let (a, b) = (lo - Vec2::ONE, hi + Vec2::ONE);
        if b.x < 0.0 || b.y < 0.0 || a.x > w || a.y > h {
            return true;
        }
        let (tx, ty) = self.tiles;
        let tile = |v: f32, n: u32| tile_of(v).min(n - 1);
        (tile(a.y, ty)..=tile(b.y, ty))
            .all(|y| (tile(a.x, tx)..=tile(b.x, tx)).all(|x| near > farthest[(y * tx + x) as usize] + HIDDEN_BY))
    }

    /// The triangles of a mesh (its vertex positions placed by `model`, its indices) that the
    /// room does not hide from this eye ([`ScreenTiles::new`]'s farthest depths), appended to
    /// `out` as indices: a triangle behind the room's samples in every tile it touches, or
    /// beside the image, would fail the depth test at every sample it covers. A triangle
    /// reaching behind the eye, or referring past the vertices, is kept.
    pub fn visible(&self, positions: &[Vec3], model: Mat4, indices: &[u32], out: &mut Vec<u32>) {
        if self.farthest.is_none() {
            out.extend(indices.iter().take(indices.len() / 3 * 3));
            return;
        }
        let to_clip = self.view_proj * model;
        // Each vertex on the image and its depth (projected once, not per triangle).
        let on_image: Vec<Option<Vec3>> = positions.iter().map(|&p| self.on_image(to_clip * p.extend(1.0))).collect();
        for t in indices.chunks_exact(3) {
            let corners = [t[0], t[1], t[2]].map(|i| on_image.get(i as usize).copied().flatten());
            let hidden = match corners {
                [Some(a), Some(b), Some(c)] => {
                    let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
                    self.hides((lo.truncate(), hi.truncate(), lo.z))
                }
                _ => false,
            };
            if !hidden {
                out.extend(t);
            }
        }
    }

    /// Marks the tiles `other` (an image of the same size) marks.
    pub fn merge(&mut self, other: &ScreenTiles) {
        if other.marked.len() == self.marked.len() {
            for (a, b) in self.marked.iter_mut().zip(&other.marked) {
                *a |= *b;
            }
        }
    }

    /// The marked tiles as disjoint rectangles (runs along each row of tiles, a run grown
    /// down while the rows below have the same run), clipped to the image.
    pub fn rects(&self) -> Vec<Rect> {
        let (tx, ty) = self.tiles;
        let (w, h) = self.size;
        let mut done = Vec::new();
        // Open rectangles: (first tile x, end tile x, first tile row).
        let mut open: Vec<(u32, u32, u32)> = Vec::new();
        for y in 0..=ty {
            let mut runs = Vec::new();
            if y < ty {
                let mut x = 0;
                while x < tx {
                    if !self.marked[(y * tx + x) as usize] {
                        x += 1;
                        continue;
                    }
                    let start = x;
                    while x < tx && self.marked[(y * tx + x) as usize] {
                        x += 1;
                    }
                    runs.push((start, x));
                }
            }
            let mut next = Vec::new();
            for (x0, x1, y0) in open {
                if let Some(k) = runs.iter().position(|&r| r == (x0, x1)) {
                    runs.remove(k);
                    next.push((x0, x1, y0));
                } else {
                    let (px, py) = (x0 * TILE, y0 * TILE);
                    done.push([px, py, (x1 * TILE).min(w) - px, (y * TILE).min(h) - py]);
                }
            }
            next.extend(runs.into_iter().map(|(x0, x1)| (x0, x1, y)));
            open = next;
        }
        done
    }

    /// The rectangles' share of the image.
    pub fn share(rects: &[Rect], w: u32, h: u32) -> f64 {
        rects.iter().map(|r| r[2] as f64 * r[3] as f64).sum::<f64>() / (w as f64 * h as f64).max(1.0)
    }

    /// Which of `rects` (this eye's [`ScreenTiles::rects`]) each triangle of a list
    /// (placed by `model`) may cover: appended per rectangle to `out` (one list each), the
    /// indices of the triangles' vertices (`first` + 3 × their place in the list) whose
    /// bounds meet its tiles.
    pub fn bin(&self, rects: &[Rect], triangles: &[Vertex], model: Mat4, first: u32, out: &mut [Vec<u32>]) {
        let (tx, ty) = self.tiles;
        // Each tile's rectangle, if any.
        let mut rect_of = vec![u32::MAX; self.marked.len()];
        for (k, r) in rects.iter().enumerate() {
            for y in r[1] / TILE..(r[1] + r[3]).div_ceil(TILE).min(ty) {
                for x in r[0] / TILE..(r[0] + r[2]).div_ceil(TILE).min(tx) {
                    rect_of[(y * tx + x) as usize] = k as u32;
                }
            }
        }
        let tile = |v: f32, n: u32| tile_of(v).min(n - 1);
        let mut seen = vec![usize::MAX; rects.len()];
        for (k, t) in triangles.chunks_exact(3).enumerate() {
            let p = [t[0], t[1], t[2]].map(|v| Vec3::from(v.position));
            // The tiles its bounds (grown by a pixel) meet; all when it reaches behind the eye.
            let (x0, x1, y0, y1) = match self.bounds(&p, model) {
                Some((lo, hi, _)) => {
                    let (w, h) = (self.size.0 as f32, self.size.1 as f32);
                    if lo.x - 1.0 > w || lo.y - 1.0 > h || hi.x + 1.0 < 0.0 || hi.y + 1.0 < 0.0 {
                        continue;
                    }
                    (tile(lo.x - 1.0, tx), tile(hi.x + 1.0, tx), tile(lo.y - 1.0, ty), tile(hi.y + 1.0, ty))
                }
                None => (0, tx - 1, 0, ty - 1),
            };
            let v = first + 3 * k as u32;
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let r = rect_of[(y * tx + x) as usize];
                    if r != u32::MAX && seen[r as usize] != k {
                        seen[r as usize] = k;
                        out[r as usize].extend([v, v + 1, v + 2]);
                    }
                }
            }
        }
    }
}

/// One Sutherland–Hodgman step: the part of a convex polygon where `side` is at most zero
/// (`side` affine in the vertices, which `lerp` interpolates).
fn clip_by<T: Copy>(poly: Vec<T>, side: impl Fn(T) -> f32, lerp: impl Fn(T, T, f32) -> T) -> Vec<T> {
    if poly.iter().all(|&c| side(c) <= 0.0) {
        return poly;
    }
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (k, &a) in poly.iter().enumerate() {
        let b = poly[(k + 1) % poly.len()];
        let (da, db) = (side(a), side(b));
        if da <= 0.0 {
            out.push(a);
        }
        if (da <= 0.0) != (db <= 0.0) {
            out.push(lerp(a, b, da / (da - db)));
        }
    }
    out
}

/// Clips a convex polygon (light coordinates) to half-spaces `w · c ≤ bound`.
fn clip_polygon(mut poly: Vec<Vec3>, planes: impl IntoIterator<Item = (Vec3, f32)>) -> Vec<Vec3> {
    for (n, bound) in planes {
        if poly.len() < 3 {
            return Vec::new();
        }
        poly = clip_by(poly, |c| n.dot(c) - bound, Vec3::lerp);
    }
    if poly.len() < 3 { Vec::new() } else { poly }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistel_scene::CameraPose;

    fn vertex(p: Vec3) -> Vertex {
        Vertex { position: p.to_array(), normal: [0.0, 1.0, 0.0], uv: [p.x, p.z], color: [1.0; 4] }
    }

    /// A point from a counter (a fixed low-discrepancy sequence in the unit cube).
    fn sample(k: u32) -> Vec3 {
        let f = |b: f32| (k as f32 * b).fract();
        Vec3::new(f(0.618_034), f(0.754_878), f(0.569_840))
    }

    fn light() -> (Mat4, Vec3) {
        let towards = Vec3::new(-0.45, 0.8, 0.4).normalize();
        let radius = 4.0;
        let pose = CameraPose::look_at(towards * radius * 2.0, Vec3::ZERO);
        (vistel_scene::orthographic(-radius, radius, -radius, radius, 0.01, radius * 4.0) * pose.view_matrix(), towards)
    }

    /// A 6 × 6 m floor of 10 cm squares (two triangles each), facing up.
    fn floor() -> Mesh {
        let n = 60;
        let mut m = Mesh::default();
        for j in 0..=n {
            for i in 0..=n {
                m.vertices.push(vertex(Vec3::new(-3.0 + 0.1 * i as f32, 0.0, 3.0 - 0.1 * j as f32)));
            }
        }
        for j in 0..n {
            for i in 0..n {
                let a = (j * (n + 1) + i) as u32;
                let (b, c, d) = (a + 1, a + 1 + (n + 1) as u32, a + (n + 1) as u32);
                m.indices.extend([a, b, c, a, c, d]);
            }
        }
        m
    }

    fn in_pieces(pieces: &[Vertex], q: Vec3) -> usize {
        pieces
            .chunks_exact(3)
            .filter(|t| {
                let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
                let s = |i: usize, j: usize| (p[j] - p[i]).cross(q - p[i]).y;
                let (x, y, z) = (s(0, 1), s(1, 2), s(2, 0));
                (x >= 0.0 && y >= 0.0 && z >= 0.0) || (x <= 0.0 && y <= 0.0 && z <= 0.0)
            })
            .count()
    }

    /// A box caster's surface, each face a grid of squares of at most 5 cm: its vertices
    /// and triangles.
    fn box_caster(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<u32>) {
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let (nu, nv) = (((hi[u] - lo[u]) / 0.05).ceil() as u32, ((hi[v] - lo[v]) / 0.05).ceil() as u32);
            for side in [lo[axis], hi[axis]] {
                let base = vertices.len() as u32;
                for j in 0..=nv {
                    for i in 0..=nu {
                        let mut p = Vec3::ZERO;
                        p[axis] = side;
                        p[u] = lo[u] + (hi[u] - lo[u]) * i as f32 / nu as f32;
                        p[v] = lo[v] + (hi[v] - lo[v]) * j as f32 / nv as f32;
                        vertices.push(p);
                    }
                }
                for j in 0..nv {
                    for i in 0..nu {
                        let a = base + j * (nu + 1) + i;
                        triangles.extend([a, a + 1, a + nu + 2, a, a + nu + 2, a + nu + 1]);
                    }
                }
            }
        }
        (vertices, triangles)
    }

    /// An eye looking down at the floor from the front, and its view-projection.
    fn eye() -> (Mat4, u32, u32) {
        let pose = CameraPose::look_at(Vec3::new(0.3, 2.2, 3.4), Vec3::new(0.0, 0.3, 0.0));
        (vistel_scene::perspective(1.0, 640.0 / 360.0, 0.05, 50.0) * pose.view_matrix(), 640, 360)
    }

    /// Whether pixel `q` lies in one of `rects`.
    fn in_rects(rects: &[Rect], q: Vec2) -> bool {
        rects.iter().any(|r| {
            q.x >= r[0] as f32 && q.x < (r[0] + r[2]) as f32 && q.y >= r[1] as f32 && q.y < (r[1] + r[3]) as f32
        })
    }

    /// Every floor point a caster's shadow-map texels can reach (behind a caster point along
    /// the light, within the margin across it) lies in a selected triangle, and its pixel in
    /// one of the eye's rectangles; the triangles keep the floor's attributes and winding,
    /// and they and the rectangles cover about the shadow's patch, not the floor.
    #[test]
    fn the_pieces_hold_every_point_a_caster_can_shade() {
        let (light, towards) = light();
        let (vertices, triangles) = box_caster(Vec3::new(-0.3, 0.4, -0.2), Vec3::new(0.1, 1.4, 0.3));
        let margin = 0.03;
        let mut columns = ShadowPrisms::new(light);
        assert!(columns.is_empty());
        columns.add(&vertices, Mat4::IDENTITY, &triangles, margin);
        assert!(!columns.is_empty());
        let (view_proj, w, h) = eye();
        let mut eyes = [ScreenTiles::new(view_proj, w, h, None)];
        let receivers = Receivers::new(&columns, &floor(), Mat4::IDENTITY, |_, _| 0.0, &eyes);
        let mut pieces = Vec::new();
        columns.select(&receivers, &mut pieces, &mut eyes);
        assert!(!pieces.is_empty() && pieces.len() % 3 == 0);
        let mut area = 0.0;
        for t in pieces.chunks_exact(3) {
            let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            area += 0.5 * n.length();
            assert!(n.y >= -1e-7, "the floor's winding");
            for v in t {
                let q = Vec3::from(v.position);
                assert!(q.y.abs() < 1e-6 && (v.uv[0] - q.x).abs() < 1e-4 && (v.uv[1] - q.z).abs() < 1e-4);
            }
        }
        // The box's shadow on the floor: its 0.4 × 0.5 m footprint stretched by its 1 m
        // height along the light, about 0.5 m², widened by the margins and the squares.
        assert!(area > 0.3 && area < 2.5, "patch of {area} m² (the floor: 36)");
        let rects = eyes[0].rects();
        let share = ScreenTiles::share(&rects, w, h);
        assert!(share > 0.0 && share < 0.4, "rectangles over {share} of the image");
        // Points under the caster along the light, moved across it by up to the margin.
        let mut tested = 0;
        for k in 0..3000 {
            let q = vertices[k % vertices.len()];
            let s = sample(k as u32 + 7);
            let across = (s - Vec3::splat(0.5)) * 2.0 * margin * 0.99;
            let across = across - towards * across.dot(towards);
            let on_floor = q + across - towards * ((q + across).y / towards.y);
            if on_floor.x.abs() < 3.0 && on_floor.z.abs() < 3.0 {
                tested += 1;
                assert!(in_pieces(&pieces, on_floor) > 0, "{on_floor} (under {q}) in no piece");
                let c = view_proj.project_point3(on_floor);
                let px = Vec2::new((c.x + 1.0) * 0.5 * w as f32, (1.0 - c.y) * 0.5 * h as f32);
                if px.x >= 0.0 && px.y >= 0.0 && px.x < w as f32 && px.y < h as f32 {
                    assert!(in_rects(&rects, px), "{on_floor} (pixel {px}) in no rectangle");
                }
            }
        }
        assert!(tested > 2000);
        // Far from the shadow: no piece.
        assert_eq!(in_pieces(&pieces, Vec3::new(-2.0, 0.0, 2.0)), 0);
        assert_eq!(in_pieces(&pieces, Vec3::new(2.5, 0.0, -2.5)), 0);
        // The layer's depths nearer than the floor everywhere (a wall in front of it): no
        // tile is marked; farther everywhere: the same tiles as without depths.
        for (farthest, want) in [(0.0, Vec::new()), (1.0, rects.clone())] {
            let n = (w.div_ceil(TILE) * h.div_ceil(TILE)) as usize;
            let mut hidden = [ScreenTiles::new(view_proj, w, h, Some(vec![farthest; n].into()))];
            columns.select(&receivers, &mut Vec::new(), &mut hidden);
            assert_eq!(hidden[0].rects(), want, "the room's depths at {farthest}");
        }
    }

    /// The rectangles are disjoint, inside the image, and cover exactly the marked tiles.
    #[test]
    fn rects_cover_the_marked_tiles_once() {
        let (view_proj, w, h) = eye();
        let mut t = ScreenTiles::new(view_proj, w, h, None);
        for k in 0..40u32 {
            let s = sample(k);
            let lo = Vec2::new(s.x * 700.0 - 30.0, s.y * 400.0 - 20.0);
            t.mark(Some((lo, lo + Vec2::new(s.z * 60.0, 20.0), 0.5)));
        }
        // A triangle on the floor in front of the eye, its tiles marked too.
        let tri = [Vec3::new(-0.2, 0.0, 0.3), Vec3::new(0.3, 0.0, 0.3), Vec3::new(0.0, 0.0, -0.2)].map(vertex);
        let (lo, hi, near) = t.bounds(&tri.map(|v| Vec3::from(v.position)), Mat4::IDENTITY).expect("in front");
        t.mark(Some((lo, hi, near)));
        let rects = t.rects();
        let (tx, ty) = t.tiles;
        for y in 0..ty {
            for x in 0..tx {
                let centre = Vec2::new((x * TILE) as f32 + 0.5, (y * TILE) as f32 + 0.5);
                let covering = rects.iter().filter(|r| in_rects(&[**r], centre)).count();
                assert_eq!(covering, usize::from(t.marked[(y * tx + x) as usize]), "tile ({x}, {y})");
            }
        }
        assert!(rects.iter().all(|r| r[2] > 0 && r[3] > 0 && r[0] + r[2] <= w && r[1] + r[3] <= h));
        // The triangle binned to the rectangles its bounds meet, and only to those.
        let mut lists = vec![Vec::new(); rects.len()];
        t.bin(&rects, &tri, Mat4::IDENTITY, 6, &mut lists);
        for (r, list) in rects.iter().zip(&lists) {
            let meets = lo.x - 1.0 <= (r[0] + r[2]) as f32
                && hi.x + 1.0 >= r[0] as f32
                && lo.y - 1.0 <= (r[1] + r[3]) as f32
                && hi.y + 1.0 >= r[1] as f32;
            assert!(list.is_empty() || list == &vec![6, 7, 8]);
            if !meets {
                assert!(list.is_empty(), "binned to {r:?}, beside its bounds {lo}–{hi}");
            }
        }
        assert!(lists.iter().any(|l| !l.is_empty()));
        // Nothing marked, nothing to draw; everything marked (a point behind the eye), one
        // rectangle: the image.
        assert!(ScreenTiles::new(view_proj, w, h, None).rects().is_empty());
        let mut all = ScreenTiles::new(view_proj, w, h, None);
        all.mark(None);
        assert_eq!(all.rects(), vec![[0, 0, w, h]]);
    }

    #[test]
    fn the_hull_is_convex_and_holds_its_points() {
        let pts: Vec<Vec2> = (0..500).map(|k| sample(k).truncate() * 2.0 - Vec2::ONE).collect();
        let h = hull(pts.clone());
        assert!(h.len() >= 3);
        for k in 0..h.len() {
            let (a, b) = (h[k], h[(k + 1) % h.len()]);
            for &q in &pts {
                assert!((b - a).perp_dot(q - a) >= -1e-6, "{q} outside the edge {a}–{b}");
            }
        }
        assert_eq!(hull(vec![Vec2::ONE, Vec2::ONE]), vec![Vec2::ONE]);
        assert!(hull(Vec::new()).is_empty());
    }

    /// Triangles behind the room's depths in every tile they touch, or beside the image, are
    /// left out; those in front of them, reaching a tile where the room is farther, reaching
    /// behind the eye or referring past the vertices are kept; without depths, all are.
    #[test]
    fn the_room_hides_what_lies_behind_it_in_every_tile() {
        let (view_proj, w, h) = eye();
        let n = (w.div_ceil(TILE) * h.div_ceil(TILE)) as usize;
        let depth_at = |p: Vec3| view_proj.project_point3(p).z;
        // The room: a wall at the depth of the point (0, 0.3, 0) in the left half of the image
        // (tiles whose columns start left of the middle), nothing (depth 1) on the right.
        let wall = depth_at(Vec3::new(0.0, 0.3, 0.0));
        let tx = w.div_ceil(TILE);
        let farthest: Vec<f32> = (0..n as u32).map(|t| if (t % tx + 1) * TILE <= w / 2 { wall } else { 1.0 }).collect();
        let tiles = ScreenTiles::new(view_proj, w, h, Some(farthest.into()));
        let pixel_of = |p: Vec3| {
            let c = view_proj.project_point3(p);
            Vec2::new((c.x + 1.0) * 0.5 * w as f32, (1.0 - c.y) * 0.5 * h as f32)
        };
        // A small triangle behind the wall (1 m further along the view), on its left part.
        let (eye_pos, centre) = (Vec3::new(0.3, 2.2, 3.4), Vec3::new(0.0, 0.3, 0.0));
        let back = (centre - eye_pos).normalize();
        let left = centre + Vec3::new(-1.0, 0.0, 0.0);
        assert!(pixel_of(left).x < (w / 2) as f32 - 40.0, "{}", pixel_of(left));
        let small = |c: Vec3| [c, c + Vec3::new(0.02, 0.0, 0.0), c + Vec3::new(0.0, 0.02, 0.0)];
        let hidden = small(left + back);
        let in_front = small(left - back * 0.5);
        let right = small(centre + Vec3::new(1.0, 0.0, 0.0) + back);
        let beside = small(Vec3::new(40.0, 0.3, 0.0));
        let behind_eye = small(eye_pos + (eye_pos - centre));
        let mut positions = Vec::new();
        for t in [hidden, in_front, right, beside, behind_eye] {
            positions.extend(t);
        }
        let indices: Vec<u32> = (0..15).chain([0, 1, 99]).collect();
        let mut out = Vec::new();
        tiles.visible(&positions, Mat4::IDENTITY, &indices, &mut out);
        assert_eq!(out, vec![3, 4, 5, 6, 7, 8, 12, 13, 14, 0, 1, 99]);
        let mut all = Vec::new();
        ScreenTiles::new(view_proj, w, h, None).visible(&positions, Mat4::IDENTITY, &indices, &mut all);
        assert_eq!(all, indices);
    }

    /// A receiver in front of the casters along the light (a shelf above them) gets no
    /// piece; bad indices are skipped.
    #[test]
    fn receivers_nearer_the_light_are_left_alone() {
        let (light, _) = light();
        let mut columns = ShadowPrisms::new(light);
        let (vertices, triangles) = box_caster(Vec3::new(0.0, 0.5, 0.0), Vec3::new(0.1, 0.6, 0.05));
        columns.add(&vertices, Mat4::IDENTITY, &triangles, 0.03);
        let shelf = Mesh {
            vertices: [(-3.0, 3.0), (3.0, 3.0), (3.0, -3.0), (-3.0, -3.0)]
                .map(|(x, z)| vertex(Vec3::new(x, 2.5, z)))
                .to_vec(),
            indices: vec![0, 1, 2, 0, 2, 3],
        };
        let select = |mesh: &Mesh, model: Mat4, pixel: &dyn Fn(Vec3, Vec3) -> f32| {
            let mut out = Vec::new();
            columns.select(&Receivers::new(&columns, mesh, model, pixel, &[]), &mut out, &mut []);
            out
        };
        let none = |_: Vec3, _: Vec3| 0.0;
        assert!(select(&shelf, Mat4::IDENTITY, &none).is_empty(), "pieces above the caster");
        assert!(select(&Mesh { indices: vec![0, 1, 9], ..floor() }, Mat4::IDENTITY, &none).is_empty());
        // Placed by a model transform: the floor moved up 2.5 m is the shelf.
        assert!(select(&floor(), Mat4::from_translation(Vec3::new(0.0, 2.5, 0.0)), &none).is_empty());
        let out = select(&floor(), Mat4::IDENTITY, &none);
        assert!(!out.is_empty());
        // Widened for the pixels' footprint: more floor, and the widening reaches the points
        // that far beyond the volume.
        let area = |v: &[Vertex]| -> f32 {
            v.chunks_exact(3)
                .map(|t| {
                    let p: Vec<Vec3> = t.iter().map(|v| Vec3::from(v.position)).collect();
                    0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
                })
                .sum()
        };
        let wide = select(&floor(), Mat4::IDENTITY, &|_, n: Vec3| if n.y > 0.5 { 0.2 } else { 0.0 });
        assert!(area(&wide) > area(&out) + 0.3, "{} m² widened, {} m² not", area(&wide), area(&out));
        // A caster with bad indices adds what its good triangles hold.
        let mut bad = ShadowPrisms::new(light);
        bad.add(&vertices, Mat4::IDENTITY, &[0, 1, 99, 0, 1, 2], 0.03);
        assert!(!bad.is_empty());
    }

    /// A caster's columns: a plate above the floor, in front of it along the light, leaves
    /// the floor's triangles away from its shadow alone even inside the plate's prism hull
    /// — here an L-shaped caster, whose hull holds floor the L's arms cast no shadow on.
    #[test]
    fn the_columns_leave_out_what_the_hull_holds_and_the_caster_does_not_shade() {
        let (light, towards) = light();
        let mut columns = ShadowPrisms::new(light);
        let (mut vertices, mut triangles) = box_caster(Vec3::new(-1.0, 1.0, -1.0), Vec3::new(1.0, 1.1, -0.8));
        let (v2, t2) = box_caster(Vec3::new(-1.0, 1.0, -0.8), Vec3::new(-0.8, 1.1, 1.0));
        let base = vertices.len() as u32;
        vertices.extend(v2);
        triangles.extend(t2.iter().map(|i| i + base));
        columns.add(&vertices, Mat4::IDENTITY, &triangles, 0.03);
        let mut out = Vec::new();
        columns.select(&Receivers::new(&columns, &floor(), Mat4::IDENTITY, |_, _| 0.0, &[]), &mut out, &mut []);
        // Under the L's hull between its arms, along the light from (−0.2, 1.05, −0.2): no
        // caster above it, though the hull of the L holds it.
        let inner = Vec3::new(-0.2, 1.05, -0.2);
        let under = inner - towards * (inner.y / towards.y);
        assert_eq!(in_pieces(&out, under), 0, "{under} selected");
        let arm = Vec3::new(-0.9, 1.05, 0.5);
        assert!(in_pieces(&out, arm - towards * (arm.y / towards.y)) > 0);
    }
}
