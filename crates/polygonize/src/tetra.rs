//! Marching tetrahedra on a regular grid.
//!
//! **Why tetrahedra.** Each cube is split into six tetrahedra around its main diagonal (the
//! Kuhn/Freudenthal split). Every cube face is then cut by the same diagonal from both sides,
//! so neighbouring cells agree on every shared face; and a tetrahedron has no ambiguous sign
//! configuration (one or three corners inside give one triangle, two give a quad). So the
//! output is a closed, consistently oriented 2-manifold whenever the surface stays inside the
//! grid and no sample is exactly zero (exact zeros are nudged outside). Marching cubes needs
//! extra case tables (asymptotic deciders) for the same guarantee; surface nets can produce
//! non-manifold vertices. The price is about twice the triangles of marching cubes. (The
//! surfaces made to be drawn use marching cubes whose faces are each decided by their own
//! corners, which keeps the same guarantee for a third of the vertices: [`crate::cubes`],
//! [`extract_cubes_refined`].)
//!
//! Vertices sit on grid edges (axis edges, face and body diagonals) and are shared through
//! an edge map, then moved onto the true isosurface of the exact field by bracketed secant
//! steps along their edge, which keeps the topology; a vertex stays at least 1e-6 of its
//! edge away from the grid points (so no triangle degenerates), otherwise it lands on the
//! surface to rounding.

use glam::DVec3;
use rayon::prelude::*;

/// A regular grid of sample points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Position of point (0, 0, 0).
    pub origin: DVec3,
    /// Cell edge length.
    pub cell: f64,
    /// Points per axis (cells + 1).
    pub points: [usize; 3],
}

impl Grid {
    /// The grid covering `[min, max]` with cells of about `cell`, plus one cell of margin.
    pub fn covering(min: DVec3, max: DVec3, cell: f64) -> Grid {
        let cell = if cell.is_finite() && cell > 0.0 { cell } else { 0.01 };
        let size = (max - min).max(DVec3::ZERO);
        let n = |s: f64| ((s / cell).ceil() as usize + 3).clamp(2, 4096);
        Grid { origin: min - DVec3::splat(cell), cell, points: [n(size.x), n(size.y), n(size.z)] }
    }

    /// Number of sample points.
    pub fn point_count(&self) -> usize {
        self.points[0] * self.points[1] * self.points[2]
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.points.iter().map(|n| n.saturating_sub(1)).product()
    }

    /// The grid point one step past `to` on the line from `from` (`2 to − from`), if the
    /// grid holds it.
    pub(crate) fn beyond(&self, from: usize, to: usize) -> Option<usize> {
        let (f, t) = (self.coords(from), self.coords(to));
        let q: [Option<usize>; 3] =
            std::array::from_fn(|k| (2 * t[k]).checked_sub(f[k]).filter(|&c| c < self.points[k]));
        let [Some(i), Some(j), Some(k)] = q else { return None };
        Some(self.index(i, j, k))
    }

    /// The `(i, j, k)` of point `idx` (x fastest).
    fn coords(&self, idx: usize) -> [usize; 3] {
        let [nx, ny, _] = self.points;
        [idx % nx, (idx / nx) % ny, idx / (nx * ny)]
    }

    pub(crate) fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.points[1] + j) * self.points[0] + i
    }

    /// Position of point `(i, j, k)`.
    pub fn position(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin + DVec3::new(i as f64, j as f64, k as f64) * self.cell
    }

    /// Position of the point with index `idx` (x fastest).
    pub fn position_of(&self, idx: usize) -> DVec3 {
        let [i, j, k] = self.coords(idx);
        self.position(i, j, k)
    }
}

/// A triangle soup with shared vertices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertex positions.
    pub positions: Vec<DVec3>,
    /// Triangles (counter-clockwise seen from outside).
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// Total area of its triangles.
    pub fn area(&self) -> f64 {
        let p = |v: u32| self.positions.get(v as usize).copied().unwrap_or_default();
        self.triangles.iter().map(|t| 0.5 * (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length()).sum()
    }
}

/// Corner offsets of a cube, bit 0 = x, bit 1 = y, bit 2 = z.
pub(crate) const CORNER: [[usize; 3]; 8] =
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]];
/// The six Kuhn tetrahedra (paths from corner 0 to corner 7).
const TETS: [[usize; 4]; 6] = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];

/// Samples `field` at every grid point (in parallel); inside where positive.
pub fn sample(grid: &Grid, field: &(dyn Fn(DVec3) -> f64 + Sync)) -> Vec<f64> {
    sample_where(grid, field, &|_| true)
}

/// Samples `field` at the grid points where `wanted` holds; the others are left NaN, and
/// [`extract`] skips every cell with a NaN corner. To polygonize the part of the surface in
/// a region exactly, want every point within a cell diagonal of it.
pub fn sample_where(
    grid: &Grid,
    field: &(dyn Fn(DVec3) -> f64 + Sync),
    wanted: &(dyn Fn(DVec3) -> bool + Sync),
) -> Vec<f64> {
    sample_slabs(grid, field, &|p, _| wanted(p))
}

/// [`sample_where`] with the wanted points given as a mask in the grid's point order (one
/// per point); a mask of the wrong length wants every point.
pub fn sample_masked(grid: &Grid, field: &(dyn Fn(DVec3) -> f64 + Sync), mask: &[bool]) -> Vec<f64> {
    let all = mask.len() != grid.point_count();
    sample_slabs(grid, field, &|_, idx| all || mask[idx])
}

/// The sampling loop: `wanted` gets each point and its index.
fn sample_slabs(
    grid: &Grid,
    field: &(dyn Fn(DVec3) -> f64 + Sync),
    wanted: &(dyn Fn(DVec3, usize) -> bool + Sync),
) -> Vec<f64> {
    let plane = grid.points[0] * grid.points[1];
    let mut values = vec![0.0; grid.point_count()];
    values.par_chunks_mut(plane.max(1)).enumerate().for_each(|(k, slab)| {
        for j in 0..grid.points[1] {
            for i in 0..grid.points[0] {
                let at = j * grid.points[0] + i;
                let p = grid.position(i, j, k);
                if !wanted(p, k * plane + at) {
                    slab[at] = f64::NAN;
                    continue;
                }
                let v = field(p);
                // NaN counts as outside; exact zeros are nudged outside.
                slab[at] = if v > 0.0 {
                    v
                } else if v.is_nan() {
                    -1.0
                } else {
                    v.min(-1e-300)
                };
            }
        }
    });
    values
}

/// Extracts the surface `field = 0` from samples `values` of `grid`, refining vertices on
/// the exact `field`.
pub fn extract(grid: &Grid, values: &[f64], field: &(dyn Fn(DVec3) -> f64 + Sync)) -> TriangleMesh {
    let Some((edges, triangles)) = edges_and_triangles(grid, values) else { return TriangleMesh::default() };
    let positions = edges
        .par_iter()
        .map(|&(a, b)| refine(grid.position_of(a), values[a], grid.position_of(b), values[b], field))
        .collect();
    TriangleMesh { positions, triangles }
}

/// As [`extract`], for a field that also gives its gradient: [`extract_refined`] on the
/// samples as they are (no straightening, so no sample is clamped and the gradient is not
/// needed for the first guesses): vertices refined by safeguarded secant steps from the
/// linear zero, through the inside end first.
pub fn extract_with_gradient(
    grid: &Grid,
    values: &[f64],
    field: &(dyn Fn(DVec3) -> (f64, DVec3) + Sync),
) -> TriangleMesh {
    extract_refined(grid, values, field, &|p| field(p).0, &|v| v)
}

/// Marching tetrahedra with each vertex refined onto the field along its grid edge: the
/// first guess made on `straighten`ed samples — a map that keeps their signs, makes the
/// field closer to linear along an edge (see [`ratio_form`]; the identity otherwise) and may
/// clamp samples beyond the field's support, where a Newton step on `field`'s gradient at
/// the inside end gives the guess instead — then secant steps on the straightened `value`
/// (no gradient: a value-only evaluation is cheaper).
pub fn extract_refined(
    grid: &Grid,
    values: &[f64],
    field: &(dyn Fn(DVec3) -> (f64, DVec3) + Sync),
    value: &(dyn Fn(DVec3) -> f64 + Sync),
    straighten: &(dyn Fn(f64) -> f64 + Sync),
) -> TriangleMesh {
    extract_refined_as(grid, values, (field, value), straighten, false)
}

/// [`extract_refined`], or with `drawn` [`extract_cubes_refined`]: the one extraction both
/// are, by marching tetrahedra refined to [`REFINE_STEP`] or by marching cubes refined to
/// [`DISPLAY_REFINE_STEP`].
pub(crate) fn extract_refined_as(
    grid: &Grid,
    values: &[f64],
    (field, value): (&FieldAndGradient<'_>, &FieldValue<'_>),
    straighten: &(dyn Fn(f64) -> f64 + Sync),
    drawn: bool,
) -> TriangleMesh {
    let (cells, stop) = if drawn { (Cells::Cubes, DISPLAY_REFINE_STEP) } else { (Cells::Tetrahedra, REFINE_STEP) };
    let ids = EdgeIds::new(grid.point_count(), cells);
    let Some((edges, triangles)) = edges_and_triangles_with(grid, values, ids, cells) else {
        return TriangleMesh::default();
    };
    let guesses = first_guesses(grid, values, &edges, field, straighten);
    let positions = edges
        .par_iter()
        .zip(&guesses)
        .map(|(&(a, b), &guess)| {
            refine_straightened(grid.position_of(a), grid.position_of(b), guess, (value, straighten), stop)
        })
        .collect();
    TriangleMesh { positions, triangles }
}

/// A field's value and gradient at a point.
pub type FieldAndGradient<'a> = dyn Fn(DVec3) -> (f64, DVec3) + Sync + 'a;
/// A field's value at a point.
pub type FieldValue<'a> = dyn Fn(DVec3) -> f64 + Sync + 'a;

/// The surface made to be drawn: marching cubes ([`crate::cubes`]) on the samples, every
/// vertex refined onto the field along its axis edge as [`extract_refined`] refines it, to
/// [`DISPLAY_REFINE_STEP`] (each vertex within a tenth of a micrometre of
/// [`extract_refined`]'s on the same edge, which marching tetrahedra cuts too). Marching
/// tetrahedra cuts seven edges per grid point where marching cubes cuts three: about three
/// times the vertices, most of them slivers that cost refinement, shading, the short-edge
/// collapse and a software rasterizer. The drawn skin's short edges are collapsed after
/// refinement, on the vertices' true places ([`crate::simplify::for_display`]).
pub fn extract_cubes_refined(
    grid: &Grid,
    values: &[f64],
    fields: (&FieldAndGradient<'_>, &FieldValue<'_>),
    straighten: &(dyn Fn(f64) -> f64 + Sync),
) -> TriangleMesh {
    extract_refined_as(grid, values, fields, straighten, true)
}

/// The samples of an object's field `F = Σ f − T` (densities `density`) as the distance
/// ratio they stand for, `g* − f⁻¹(F + T)` with `g* = f⁻¹(T)`: the same signs, and close to
/// linear along a cell's edge (a polyblob's ratio is linear inside each face's cone), where
/// `F` itself bends sharply near the support's edge — a better first guess for
/// [`extract_refined`].
pub fn ratio_form(density: vistel_field::Density, threshold: f64) -> impl Fn(f64) -> f64 + Sync {
    // f⁻¹ tabulated and read linearly — a first guess needs no more, and the exact inverse
    // (a Newton solve per sample) cost what it saved — over √f below f = ½ and √(1 − f)
    // above: f⁻¹ is steep like a square root at both ends (the support's edge, the centre).
    const STEPS: usize = 128;
    let tab = |t: &dyn Fn(f64) -> f64| -> Vec<f64> {
        (0..=STEPS).map(|k| density.inverse(t(k as f64 / STEPS as f64))).collect()
    };
    let (low, high) = (tab(&|x| 0.5 * x * x), tab(&|y| 1.0 - 0.5 * y * y));
    let read = |table: &[f64], x: f64| {
        let x = x.clamp(0.0, 1.0) * STEPS as f64;
        let k = (x as usize).min(STEPS - 1);
        table[k] + (table[k + 1] - table[k]) * (x - k as f64)
    };
    let inverse = move |t: f64| {
        let t = t.clamp(0.0, 1.0);
        if t <= 0.5 { read(&low, (2.0 * t).sqrt()) } else { read(&high, (2.0 * (1.0 - t)).sqrt()) }
    };
    let surface = inverse(threshold);
    move |v: f64| if v.is_nan() { v } else { surface - inverse(v + threshold) }
}

/// Crossed edges (grid point pairs, inside first) and the triangles over them.
type EdgeMesh = (Vec<(usize, usize)>, Vec<[u32; 3]>);

/// How a grid's cells are cut into triangles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Cells {
    /// Six Kuhn tetrahedra per cell (the module notes).
    #[default]
    Tetrahedra,
    /// Marching cubes, each face decided by its own corners ([`crate::cubes`]).
    Cubes,
}

impl Cells {
    /// Appends the triangles of cell `ijk` as edge keys (see [`cell_triangles`]).
    fn triangles(
        self,
        grid: &Grid,
        ijk: [usize; 3],
        state: &impl Fn(usize) -> Option<bool>,
        out: &mut Vec<[(usize, usize); 3]>,
    ) {
        match self {
            Cells::Tetrahedra => cell_triangles(grid, ijk, state, out),
            Cells::Cubes => crate::cubes::cell_triangles(grid, ijk, state, out),
        }
    }
}

/// The crossed edges and the triangles over them (marching tetrahedra).
fn edges_and_triangles(grid: &Grid, values: &[f64]) -> Option<EdgeMesh> {
    edges_and_triangles_with(grid, values, EdgeIds::new(grid.point_count(), Cells::Tetrahedra), Cells::Tetrahedra)
}

/// [`edges_and_triangles`] numbering the edges through `ids`, the cells cut by `cells`.
fn edges_and_triangles_with(grid: &Grid, values: &[f64], mut numbering: EdgeIds, cells: Cells) -> Option<EdgeMesh> {
    let [nx, ny, nz] = grid.points;
    if values.len() != grid.point_count() || nx < 2 || ny < 2 || nz < 2 {
        return None;
    }
    // Each point's side once (bit 0: inside, bit 1: not sampled), which the cells are cut
    // by: a cell's eight corners tell at a glance whether it is crossed — most are not
    // (beyond the narrow band, or wholly on one side), and both cuttings skip such a cell.
    let sides: Vec<u8> = values.par_iter().map(|v| if v.is_nan() { 2 } else { u8::from(*v > 0.0) }).collect();
    let corners = CORNER.map(|c| c[0] + nx * (c[1] + ny * c[2]));
    // Per z-slab of cells: triangles as edge keys, merged afterwards.
    let slabs: Vec<Vec<[(usize, usize); 3]>> = (0..nz - 1)
        .into_par_iter()
        .map(|k| {
            let mut tris = Vec::new();
            let state = |p: usize| (sides[p] & 2 == 0).then_some(sides[p] == 1);
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let base = (k * ny + j) * nx + i;
                    let (any, all) = corners.iter().fold((0u8, 0xffu8), |(any, all), &o| {
                        let s = sides[base + o];
                        (any | s, all & s)
                    });
                    // Not sampled somewhere, or every corner on one side.
                    if any & 2 != 0 || any == 0 || all == 1 {
                        continue;
                    }
                    cells.triangles(grid, [i, j, k], &state, &mut tris);
                }
            }
            tris
        })
        .collect();
    // Each crossed edge numbered once: a Kuhn tetrahedron's edges join a cell corner to one
    // whose offsets include its own, so an edge is its lower point and one of seven
    // (distinct) offsets — a dense table, no hashing; a grid too large for one keeps a map.
    let offsets = [1, nx, nx * ny, 1 + nx, 1 + nx * ny, nx + nx * ny, 1 + nx + nx * ny];
    let mut edges: Vec<(usize, usize)> = Vec::new();
    let mut triangles = Vec::new();
    for tri in slabs.into_iter().flatten() {
        let ids = tri.map(|e| {
            let (lo, hi) = if e.0 < e.1 { e } else { (e.1, e.0) };
            let dir = offsets.iter().position(|&o| o == hi - lo).unwrap_or(7);
            numbering.get_or_insert((lo, dir, hi), || {
                edges.push(e);
                (edges.len() - 1) as u32
            })
        });
        if ids[0] != ids[1] && ids[1] != ids[2] && ids[0] != ids[2] {
            triangles.push(ids);
        }
    }
    Some((edges, triangles))
}

/// Grid points beyond which the crossed edges are numbered through a map rather than a
/// table of seven entries per point (a gigabyte).
const DENSE_EDGE_POINTS: usize = 1 << 25;

/// Crossed edges' numbers: (lower point, offset index, upper point) -> edge id.
enum EdgeIds {
    /// Per point, one slot per offset its edges can take: seven for tetrahedra, the three
    /// axis edges for cubes (whose cells cut no diagonal) — less of a table to fill per grid.
    Dense {
        slots: Vec<u32>,
        per_point: usize,
    },
    // Integer keys from our own meshes: a fast non-cryptographic hash is safe.
    Sparse(rustc_hash::FxHashMap<(usize, usize), u32>),
}

impl EdgeIds {
    fn new(points: usize, cells: Cells) -> EdgeIds {
        let per_point = match cells {
            Cells::Tetrahedra => 7,
            Cells::Cubes => 3,
        };
        if points <= DENSE_EDGE_POINTS {
            EdgeIds::Dense { slots: vec![u32::MAX; per_point * points], per_point }
        } else {
            EdgeIds::Sparse(Default::default())
        }
    }

    fn get_or_insert(&mut self, (lo, dir, hi): (usize, usize, usize), new: impl FnOnce() -> u32) -> u32 {
        match self {
            EdgeIds::Dense { slots, per_point } if dir < *per_point => {
                let id = &mut slots[*per_point * lo + dir];
                if *id == u32::MAX {
                    *id = new();
                }
                *id
            }
            EdgeIds::Dense { .. } => new(),
            EdgeIds::Sparse(map) => *map.entry((lo, hi)).or_insert_with(new),
        }
    }
}

/// CPU reference of the GPU extraction (`shaders/extract.wgsl`): the triangles [`extract`]
/// makes, as a soup in cell order, each vertex placed along its edge from the `f32` samples
/// (no refinement; endpoints taken lower grid index first, as on the GPU) at the nearer of
/// two zeros, measured from the inside end: the linear one between the edge's samples, and
/// the one extrapolated from the inside end and its neighbour one step further in (where
/// that is sampled and larger). The nearer never lies outside the surface where the samples
/// bend either way along the three points. Where they flatten out — beyond every support the
/// ratio form of an object's field stops falling at `g* − 1`, and a low threshold leaves the
/// support a few millimetres out — the linear zero overshoots, past the support itself,
/// where the field has no gradient to shade by. A sample counts as inside where it is
/// positive; NaN samples skip their cells.
pub fn extract_linear(grid: &Grid, values: &[f32]) -> Vec<[DVec3; 3]> {
    extract_linear_as(grid, values, Cells::Tetrahedra)
}

/// [`extract_linear`] by marching cubes ([`crate::cubes`], the cells [`extract_cubes_refined`]
/// cuts): the CPU reference of the GPU's marching cubes, each cell's triangles in the order
/// of its case's table.
pub fn extract_linear_cubes(grid: &Grid, values: &[f32]) -> Vec<[DVec3; 3]> {
    extract_linear_as(grid, values, Cells::Cubes)
}

/// [`extract_linear`] with the cells cut by `cells` (marching cubes: [`extract_linear_cubes`]).
pub fn extract_linear_as(grid: &Grid, values: &[f32], cells: Cells) -> Vec<[DVec3; 3]> {
    let [nx, ny, nz] = grid.points;
    if values.len() != grid.point_count() || nx < 2 || ny < 2 || nz < 2 {
        return Vec::new();
    }
    let at = |p: usize| grid.position_of(p).as_vec3();
    let lerp = |(a, b): (usize, usize)| {
        let (a, b) = if a < b { (a, b) } else { (b, a) };
        let (va, vb) = (values[a], values[b]);
        let (i, o, vi, vo) = if va > 0.0 { (a, b, va, vb) } else { (b, a, vb, va) };
        if let Some(vp) = grid.beyond(o, i).map(|p| values[p])
            && vp > vi
        {
            let (inward, linear) = (vi / (vp - vi), vi / (vi - vo));
            if inward < linear {
                return (at(i) + (at(o) - at(i)) * inward).as_dvec3();
            }
        }
        (at(a) + (at(b) - at(a)) * (va / (va - vb))).as_dvec3()
    };
    let state = |p: usize| (!values[p].is_nan()).then(|| values[p] > 0.0);
    let mut tris = Vec::new();
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                cells.triangles(grid, [i, j, k], &state, &mut tris);
            }
        }
    }
    tris.into_iter().map(|tri| tri.map(lerp)).collect()
}

/// Appends the triangles of cell `(i, j, k)` as edge keys. `state(p)` says whether grid point
/// `p` is inside, or `None` when it was not sampled (the cell is skipped).
fn cell_triangles(
    grid: &Grid,
    [i, j, k]: [usize; 3],
    state: &impl Fn(usize) -> Option<bool>,
    out: &mut Vec<[(usize, usize); 3]>,
) {
    let idx: [usize; 8] = CORNER.map(|c| grid.index(i + c[0], j + c[1], k + c[2]));
    let mut inside = [false; 8];
    for (q, &p) in idx.iter().enumerate() {
        let Some(s) = state(p) else { return };
        inside[q] = s;
    }
    if inside.iter().all(|&b| b) || inside.iter().all(|&b| !b) {
        return;
    }
    // The corners' positions, from the cell's (no division per lookup).
    let origin = grid.position(i, j, k);
    let at: [DVec3; 8] = CORNER.map(|c| origin + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * grid.cell);
    for t in TETS {
        tetra(&t.map(|c| idx[c]), &t.map(|c| inside[c]), &t.map(|c| at[c]), out);
    }
}

/// Emits the triangles of one tetrahedron (grid points `v` at positions `at`) as (inside
/// point, outside point) edge keys, oriented with normals pointing outside.
fn tetra(v: &[usize; 4], inside: &[bool; 4], at: &[DVec3; 4], out: &mut Vec<[(usize, usize); 3]>) {
    // The corners inside and outside, in order (no allocation: this runs for every
    // tetrahedron of every surface cell).
    let (mut ins, mut outs) = ([0usize; 4], [0usize; 4]);
    let (mut ni, mut no) = (0, 0);
    for (q, &is_in) in inside.iter().enumerate() {
        if is_in {
            ins[ni] = q;
            ni += 1;
        } else {
            outs[no] = q;
            no += 1;
        }
    }
    // Local corner pairs (inside, outside) -> edge keys; their midpoints orient the triangles.
    let key = |(a, b): (usize, usize)| (v[a], v[b]);
    let mid = |(a, b): (usize, usize)| 0.5 * (at[a] + at[b]);
    // Orient `tri` so that its normal points from the inside corners' centroid outwards.
    let mut emit = |tri: [(usize, usize); 3], inner: DVec3| {
        let (a, b, c) = (mid(tri[0]), mid(tri[1]), mid(tri[2]));
        let n = (b - a).cross(c - a);
        let keys = tri.map(key);
        if n.dot(a - inner) >= 0.0 { out.push(keys) } else { out.push([keys[0], keys[2], keys[1]]) }
    };
    match ni {
        1 => {
            let i = ins[0];
            emit([(i, outs[0]), (i, outs[1]), (i, outs[2])], at[i]);
        }
        3 => {
            let o = outs[0];
            let inner = (at[ins[0]] + at[ins[1]] + at[ins[2]]) / 3.0;
            emit([(ins[0], o), (ins[1], o), (ins[2], o)], inner);
        }
        2 => {
            let (i0, i1, o0, o1) = (ins[0], ins[1], outs[0], outs[1]);
            let inner = 0.5 * (at[i0] + at[i1]);
            // Quad i0o0, i0o1, i1o1, i1o0 (a cycle around the separating surface).
            emit([(i0, o0), (i0, o1), (i1, o1)], inner);
            emit([(i0, o0), (i1, o1), (i1, o0)], inner);
        }
        _ => {}
    }
}

/// A refined vertex stops moving when its last step was shorter than this (metres). The
/// point returned is the one that step reaches, whose error is far below the step itself (a
/// secant step on the nearly linear straightened field squares the error, roughly): at 1 µm
/// a seated meeting's vertices take 3.4 evaluations of the baked field each (3.7 at 0.1 µm,
/// 3.0 at 10 µm, which leaves a raw quadratic field's vertices 0.2 µm off).
pub const REFINE_STEP: f64 = 1e-6;

/// [`REFINE_STEP`] for the surfaces made to be drawn ([`extract_cubes_refined`]): 10 µm,
/// a two-thousandth of a 2 cm cell and a fiftieth of the display collapse's tolerance
/// ([`crate::simplify::TOLERANCE`]); the vertices land within about 0.2 µm of the surface,
/// for 3.0 evaluations of the field each instead of 3.4–3.6.
pub const DISPLAY_REFINE_STEP: f64 = 1e-5;

/// Where along an edge the first guess lies, from its ends' (straightened) samples, inside
/// first (`ra > 0 ≥ rb`): the linear zero, kept 1e-6 of the edge off its ends.
fn first_guess(ra: f64, rb: f64) -> f64 {
    (ra / (ra - rb)).clamp(1e-6, 1.0 - 1e-6)
}

/// The first guess on each crossed edge (inside end first), as a share of the edge from its
/// inside end, with the inside end's straightened sample (where refinement's first secant
/// starts). Where the outside end lies in some primitive's support, the straightened
/// samples are close to linear along the edge and the guess is their linear zero
/// ([`first_guess`]). Beyond every support the straightened sample is clamped at its floor
/// (`g* − 1` whatever the distance), which puts the linear zero too far out — a third of a
/// 2 cm edge off when the surface lies midway —, so there the guess is a Newton step from
/// the inside end on its gradient (one evaluation per inside grid point, shared by the
/// edges it starts), never past the linear zero (the true zero lies before it).
fn first_guesses(
    grid: &Grid,
    values: &[f64],
    edges: &[(usize, usize)],
    field: &FieldAndGradient<'_>,
    straighten: &(dyn Fn(f64) -> f64 + Sync),
) -> Vec<(f64, f64)> {
    let floor = straighten(f64::NEG_INFINITY);
    // Per edge: its ends' straightened samples, and whether the outside one is clamped.
    let ends: Vec<(f64, f64)> = edges.iter().map(|&(a, b)| (straighten(values[a]), straighten(values[b]))).collect();
    // The inside points of the clamped edges, each once.
    let mut slot = vec![u32::MAX; values.len()];
    let mut inside: Vec<(usize, f64)> = Vec::new();
    for (&(a, _), &(ra, rb)) in edges.iter().zip(&ends) {
        if rb <= floor && slot[a] == u32::MAX {
            slot[a] = inside.len() as u32;
            inside.push((a, ra));
        }
    }
    // Per inside point: the gradient of its straightened sample (the field's, times the
    // straightening's slope there).
    let slopes: Vec<DVec3> = inside
        .par_iter()
        .map(|&(a, _)| {
            let v = values[a];
            let (_, g) = field(grid.position_of(a));
            let h = 1e-4 * v.abs().max(1.0);
            g * ((straighten(v + h) - straighten(v - h)) / (2.0 * h))
        })
        .collect();
    edges
        .iter()
        .zip(&ends)
        .map(|(&(a, b), &(ra, rb))| {
            let linear = first_guess(ra, rb);
            if rb > floor || slot[a] == u32::MAX {
                return (linear, ra);
            }
            let along = slopes[slot[a] as usize].dot(grid.position_of(b) - grid.position_of(a));
            let newton = ra / -along;
            let t = if along < 0.0 && newton.is_finite() && newton < linear { newton.max(1e-6) } else { linear };
            (t, ra)
        })
        .collect()
}

/// The zero of the field on segment `[a, b]` from `guess` (a share of the edge from `a`), by
/// safeguarded secant steps on the `straighten`ed field — close to linear along the edge,
/// so that the steps converge in two or three evaluations, none of them with a gradient.
/// The first secant runs through the inside end (`ra > 0`, its straightened sample), the
/// later ones through the last two values; a step that would leave the sign-change bracket
/// bisects it instead. Stops when a step is under `stop` ([`REFINE_STEP`], or
/// [`DISPLAY_REFINE_STEP`] for a surface made to be drawn) or the value is zero.
fn refine_straightened(
    a: DVec3,
    b: DVec3,
    (guess, ra): (f64, f64),
    (value, straighten): (&(dyn Fn(DVec3) -> f64 + Sync), &(dyn Fn(f64) -> f64 + Sync)),
    stop: f64,
) -> DVec3 {
    let straightened = |p: DVec3| Some(straighten(value(p)));
    secant_along(a, b, (guess, ra), &straightened, stop).unwrap_or(a + (b - a) * guess.clamp(1e-6, 1.0 - 1e-6))
}

/// The steps of `refine_straightened` on a `value` already straightened (the GPU's ratio
/// form: `vistel_gpu::field_grid::refine_cpu`, the reference of its shader, which takes the
/// same steps): from `guess` (a share of `[a, b]` from `a`, where `ra > 0` was sampled), the
/// first secant through `a`, the later ones through the last two values, a step leaving the
/// sign-change bracket bisecting it instead, until a step is under `stop` metres. `None`
/// where `value` gives none (a lookup that misses).
pub fn secant_along(
    a: DVec3,
    b: DVec3,
    (guess, ra): (f64, f64),
    value: &dyn Fn(DVec3) -> Option<f64>,
    stop: f64,
) -> Option<DVec3> {
    let d = b - a;
    let len = d.length().max(1e-300);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut t = guess;
    let mut prev = (0.0, ra);
    for _ in 0..40 {
        let f = value(a + d * t)?;
        if f == 0.0 {
            break;
        }
        if f > 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let (tp, fp) = prev;
        let secant = if tp != t && f != fp { t - f * (t - tp) / (f - fp) } else { f64::NAN };
        prev = (t, f);
        let next = if secant > lo && secant < hi { secant } else { 0.5 * (lo + hi) };
        let step = (next - t).abs() * len;
        t = next;
        if step < stop || (hi - lo) * len < 1e-12 {
            break;
        }
    }
    Some(a + d * t.clamp(1e-6, 1.0 - 1e-6))
}

/// Moves `p`, a vertex that linear placement put on an edge of `grid`'s cells — an edge of
/// the cells' Kuhn tetrahedra (the twelve sides, six face diagonals and the long diagonal of
/// a cell: corner pairs one of which holds the other's bits) or a side, for marching cubes —
/// onto the zero of `field` (inside where positive) along that edge, by bracketed secant
/// steps. `None` where `p` lies on no such edge (within a thousandth of a cell, what `f32`
/// placement leaves) or `field` does not change sign between the edge's ends. For vertices
/// made elsewhere (on the GPU) from values that are not nearly linear along the edge.
pub fn refine_on_grid_edge(grid: &Grid, p: DVec3, field: &(dyn Fn(DVec3) -> f64 + Sync)) -> Option<DVec3> {
    let (a, b, _) = cell_edge(grid, p)?;
    let (a, b) = (grid.position_of(a), grid.position_of(b));
    let (fa, fb) = (field(a), field(b));
    match (fa > 0.0, fb > 0.0) {
        (true, false) => Some(refine(a, fa, b, fb, field)),
        (false, true) => Some(refine(b, fb, a, fa, field)),
        _ => None,
    }
}

/// The cell edge of `grid` that `p` lies on (see [`refine_on_grid_edge`]): its ends' point
/// indices, the lower end first (the other holds its bits), and where along it `p` lies (a
/// share from the lower end); `None` where `p` lies at a grid point or on no edge.
pub fn cell_edge(grid: &Grid, p: DVec3) -> Option<(usize, usize, f64)> {
    const TOL: f64 = 1e-3;
    let u = (p - grid.origin) / grid.cell;
    if !u.is_finite() {
        return None;
    }
    // Per axis: the cell holding `p` (a point on a cell's far side is held by that cell),
    // and `p` at the cell's near side, its far side, or along the edge (its share t, the
    // same on every such axis).
    let (mut from, mut to, mut t) = ([0usize; 3], [0usize; 3], None::<f64>);
    for k in 0..3 {
        let last = grid.points[k].checked_sub(2)? as f64;
        let base = u[k].floor().clamp(0.0, last);
        let w = u[k] - base;
        if !(-TOL..=1.0 + TOL).contains(&w) {
            return None;
        }
        let (near, far) = if w.abs() <= TOL {
            (0, 0)
        } else if (w - 1.0).abs() <= TOL {
            (1, 1)
        } else {
            if t.is_some_and(|t| (t - w).abs() > TOL) {
                return None;
            }
            t = Some(w);
            (0, 1)
        };
        from[k] = base as usize + near;
        to[k] = base as usize + far;
    }
    Some((grid.index(from[0], from[1], from[2]), grid.index(to[0], to[1], to[2]), t?))
}

/// The zero of `field` on segment `[a, b]` (`fa > 0 ≥ fb`), by bracketed secant (Illinois).
fn refine(a: DVec3, fa: f64, b: DVec3, fb: f64, field: &(dyn Fn(DVec3) -> f64 + Sync)) -> DVec3 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let (mut flo, mut fhi) = (fa, fb);
    let mut t = (fa / (fa - fb)).clamp(1e-6, 1.0 - 1e-6);
    let len = (b - a).length().max(1e-300);
    let mut side = 0i8;
    for _ in 0..40 {
        let f = field(a + (b - a) * t);
        if f > 0.0 {
            lo = t;
            flo = f;
            if side == 1 {
                fhi *= 0.5;
            }
            side = 1;
        } else {
            hi = t;
            fhi = f;
            if side == -1 {
                flo *= 0.5;
            }
            side = -1;
        }
        if (hi - lo) * len < 1e-12 {
            break;
        }
        t = if flo - fhi != 0.0 { (lo + flo / (flo - fhi) * (hi - lo)).clamp(lo, hi) } else { 0.5 * (lo + hi) };
        if t <= lo || t >= hi {
            t = 0.5 * (lo + hi);
        }
    }
    a + (b - a) * (0.5 * (lo + hi)).clamp(1e-6, 1.0 - 1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn the_ratio_form_keeps_signs_and_order_and_follows_the_exact_inverse() {
        for (density, t) in [(vistel_field::Density::Wyvill, 0.03), (vistel_field::Density::Quartic, 0.4)] {
            let r = ratio_form(density, t);
            let surface = density.inverse(t);
            let mut last = f64::NEG_INFINITY;
            for k in 0..=2000 {
                let v = -t + (1.0 + 0.2) * k as f64 / 2000.0;
                let x = r(v);
                assert!(x >= last, "not monotone at {v}");
                assert!(v.abs() < 1e-12 || x.signum() == v.signum(), "{v}: {x}");
                assert!((x - (surface - density.inverse(v + t))).abs() < 2e-3, "{v}: {x}");
                last = x;
            }
            assert!(r(f64::NAN).is_nan() && r(0.0).abs() < 1e-12);
        }
    }

    /// Marching cubes on random samples (every sign pattern a cell can have, and faces whose
    /// corners alternate, many times over), the outermost points outside: closed,
    /// manifold, consistently oriented, enclosing a positive volume; and on a ball the
    /// volume of marching tetrahedra's, with under half its vertices.
    #[test]
    fn marching_cubes_closes_every_sign_pattern() {
        let grid = Grid { origin: DVec3::ZERO, cell: 0.1, points: [12, 11, 10] };
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut cases = std::collections::HashSet::new();
        for round in 0..40 {
            let values: Vec<f64> = (0..grid.point_count())
                .map(|idx| {
                    seed ^= seed << 13;
                    seed ^= seed >> 7;
                    seed ^= seed << 17;
                    let (i, j, k) = (idx % 12, idx / 12 % 11, idx / 132);
                    let rim = i == 0 || j == 0 || k == 0 || i == 11 || j == 10 || k == 9;
                    let v = (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.9 + 0.02 * round as f64;
                    if rim {
                        -1.0
                    } else if v == 0.0 {
                        -1e-300
                    } else {
                        v
                    }
                })
                .collect();
            for k in 0..9 {
                for j in 0..10 {
                    for i in 0..11 {
                        let c = (0..8).fold(0u8, |c, n| {
                            let o = CORNER[n];
                            c | ((values[grid.index(i + o[0], j + o[1], k + o[2])] > 0.0) as u8) << n
                        });
                        cases.insert(c);
                    }
                }
            }
            let (edges, triangles) =
                edges_and_triangles_with(&grid, &values, EdgeIds::new(grid.point_count(), Cells::Cubes), Cells::Cubes)
                    .expect("grid");
            let positions = edges.iter().map(|&(a, b)| grid_lerp(&grid, &values, a, b)).collect();
            let m = TriangleMesh { positions, triangles };
            let st = crate::check(&m);
            assert!(st.boundary_edges == 0 && st.non_manifold_edges == 0 && st.misoriented_edges == 0, "{st:?}");
            assert!(m.triangles.is_empty() || st.volume > 0.0, "{st:?}");
        }
        assert!(cases.len() > 250, "only {} of 256 sign patterns met", cases.len());
        // A ball: the volume marching tetrahedra encloses, to a few parts in a thousand.
        let ball = Grid::covering(DVec3::splat(-0.3), DVec3::splat(0.3), 0.03);
        let values = sample(&ball, &|p: DVec3| 0.27 - p.length());
        let mesh = |(edges, triangles): EdgeMesh| {
            let positions = edges.iter().map(|&(a, b)| grid_lerp(&ball, &values, a, b)).collect();
            TriangleMesh { positions, triangles }
        };
        let cells = EdgeIds::new(ball.point_count(), Cells::Cubes);
        let cubes = mesh(edges_and_triangles_with(&ball, &values, cells, Cells::Cubes).expect("grid"));
        let tets = mesh(edges_and_triangles(&ball, &values).expect("grid"));
        let (c, t) = (crate::check(&cubes), crate::check(&tets));
        assert!(c.is_watertight(), "{c:?}");
        assert!((c.volume / t.volume - 1.0).abs() < 5e-3, "{} against {}", c.volume, t.volume);
        assert!(cubes.positions.len() * 2 < tets.positions.len(), "{} against {}", c.vertices, t.vertices);
    }

    /// The linear zero on edge `(a, b)`, kept off its ends as the first guesses are (a grid
    /// point on the sphere would put several vertices on it).
    fn grid_lerp(grid: &Grid, values: &[f64], a: usize, b: usize) -> DVec3 {
        let t = first_guess(values[a], values[b]);
        grid.position_of(a).lerp(grid.position_of(b), t)
    }

    #[test]
    fn the_edge_table_and_the_edge_map_number_the_same_mesh() {
        // A ball with a few unsampled points: the dense table (every grid we polygonize; seven
        // slots per point for tetrahedra, three for cubes) and the map (grids too large for a
        // table) give the same edges and triangles.
        let grid = Grid::covering(DVec3::splat(-0.3), DVec3::splat(0.3), 0.05);
        let field = |p: DVec3| 0.25 - p.length();
        let mut values = sample(&grid, &field);
        values[grid.index(3, 4, 5)] = f64::NAN;
        for cells in [Cells::Tetrahedra, Cells::Cubes] {
            let dense = edges_and_triangles_with(&grid, &values, EdgeIds::new(grid.point_count(), cells), cells);
            let sparse = edges_and_triangles_with(&grid, &values, EdgeIds::Sparse(Default::default()), cells);
            let (dense, sparse) = (dense.expect("a mesh"), sparse.expect("a mesh"));
            assert!(dense.1.len() > 100, "{cells:?}: {} triangles", dense.1.len());
            assert_eq!(dense, sparse, "{cells:?}");
            let m = TriangleMesh { positions: vec![DVec3::ZERO; dense.0.len()], triangles: dense.1 };
            assert!(crate::check(&m).boundary_edges > 0, "{cells:?}: the unsampled point opens the mesh");
            assert_eq!(crate::check(&m).non_manifold_edges, 0, "{cells:?}");
        }
    }

    #[test]
    fn refinement_from_the_inside_end_lands_where_the_illinois_secant_does_with_fewer_evaluations() {
        // An ellipsoid: inside positive, gradient exact.
        let r = DVec3::new(0.31, 0.22, 0.17);
        let value = |p: DVec3| 1.0 - (p / r).length_squared();
        let gradient = |p: DVec3| -2.0 * p / (r * r);
        let grid = Grid::covering(-r * 1.2, r * 1.2, 0.02);
        let values = sample(&grid, &value);
        let (plain, newton) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let a = extract(&grid, &values, &|p| {
            plain.fetch_add(1, Ordering::Relaxed);
            value(p)
        });
        let b = extract_with_gradient(&grid, &values, &|p| {
            newton.fetch_add(1, Ordering::Relaxed);
            (value(p), gradient(p))
        });
        assert_eq!(a.triangles, b.triangles);
        assert!(!a.positions.is_empty());
        // Both on the surface to a tenth of a micrometre (the steps stop under 1 µm; the
        // point a last step reaches is far closer than that).
        for (p, q) in a.positions.iter().zip(&b.positions) {
            assert!(p.distance(*q) < 1e-7, "{p} vs {q}");
            let off = value(*q).abs() / gradient(*q).length();
            assert!(off < 1e-7, "off the surface by {off} m");
        }
        let (n_plain, n_newton) = (plain.into_inner(), newton.into_inner());
        let per_vertex = n_newton as f64 / b.positions.len() as f64;
        assert!(per_vertex <= 4.0 && n_newton < n_plain, "{per_vertex} per vertex; {n_newton} vs {n_plain}");
    }

    /// A sphere's vertices placed linearly on a coarse grid (every edge kind of the Kuhn
    /// tetrahedra), each moved onto the sphere along its own edge; points on no edge, and
    /// edges without a sign change, are left alone.
    #[test]
    fn a_vertex_on_a_cell_edge_is_moved_onto_the_field_along_that_edge() {
        let r = 0.31;
        let centre = DVec3::new(0.013, -0.007, 0.021);
        let field = move |p: DVec3| r * r - (p - centre).length_squared();
        let grid = Grid::covering(centre - DVec3::splat(r), centre + DVec3::splat(r), 0.1);
        let values: Vec<f32> = (0..grid.point_count()).map(|i| field(grid.position_of(i)) as f32).collect();
        let soup = extract_linear(&grid, &values);
        assert!(soup.len() > 50, "{}", soup.len());
        let mut worst_before: f64 = 0.0;
        for p in soup.iter().flatten() {
            let q = refine_on_grid_edge(&grid, *p, &field).expect("on an edge with a sign change");
            worst_before = worst_before.max(((p - centre).length() - r).abs());
            assert!(((q - centre).length() - r).abs() < 1e-9, "{q} off the sphere");
            // Along the same edge: the move is parallel to one of the cell's Kuhn edges (to
            // what the soup's `f32` positions allow).
            let d = (q - *p) / grid.cell;
            let m = d.abs().max_element();
            if m > 1e-3 {
                let dir = d / m;
                assert!(dir.to_array().iter().all(|c| c.abs() < 1e-3 || (c.abs() - 1.0).abs() < 1e-3), "{dir}");
            }
        }
        assert!(worst_before > 1e-3, "linear placement was already exact: {worst_before}");
        // A grid point, a point inside a cell, an edge with no sign change.
        assert_eq!(refine_on_grid_edge(&grid, grid.position(1, 1, 1), &field), None);
        assert_eq!(refine_on_grid_edge(&grid, grid.position(1, 1, 1) + DVec3::new(0.03, 0.05, 0.07), &field), None);
        assert_eq!(refine_on_grid_edge(&grid, grid.position(0, 0, 0) + DVec3::new(0.05, 0.0, 0.0), &field), None);
        assert_eq!(refine_on_grid_edge(&grid, DVec3::NAN, &field), None);
    }
}
