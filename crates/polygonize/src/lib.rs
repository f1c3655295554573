//! # vistel-polygonize — the CPU reference polygonizer
//!
//! Marching tetrahedra on regular grids ([`tetra`]), vertices refined onto the exact
//! isosurface, normals from the field gradient, attributes from the objects; mesh quality
//! checks ([`mod@check`]). On that extraction: the paper's polygonization of a posed avatar
//! — retained faces, interaction regions, zippered seams ([`joints`], [`zone`], [`clip`]),
//! surfaces kept from frame to frame ([`reuse`]) —, the short-edge collapse for drawing
//! ([`simplify`]), the naive baselines (each object's whole box, [`polygonize_body`]; the
//! whole body on one grid, [`polygonize_one_grid`]), linear-blend and dual-quaternion
//! skinning ([`skin`]) and the paper's hybrid model ([`hybrid`]).

pub mod check;
pub mod clip;
pub mod cubes;
pub mod graze;
pub mod hybrid;
pub mod joints;
pub mod pinch;
pub mod reuse;
pub mod simplify;
pub mod skin;
pub mod split;
pub mod tetra;
pub mod zone;

pub use check::{MeshStats, check, closest_on_triangle};
pub use hybrid::{Hybrid, HybridMesh, vertex_normals};
pub use joints::{
    BatchItem, Coverage, CpuSurfaces, DrawnSurfaces, Layout, PieceCoverage, Polygonized, RegionGrid, RegionSurfaces,
    Surfaces, polygonize_regions, polygonize_regions_batch, polygonize_regions_batch_for_display,
    polygonize_regions_posed, polygonize_regions_with, posed_zones, region_grids,
};
pub use reuse::{FrameStore, ReuseStats, ReusedSurfaces};
pub use skin::{SkinnedMesh, bone_transforms};
pub use tetra::{
    Cells, Grid, TriangleMesh, cell_edge, extract, extract_cubes_refined, extract_linear, extract_linear_as,
    extract_linear_cubes, extract_refined, extract_with_gradient, ratio_form, refine_on_grid_edge, sample,
    sample_masked, sample_where, secant_along,
};
pub use zone::Zone;

use glam::{DVec3, DVec4};
use rayon::prelude::*;
use vistel_avatar::PosedBody;
use vistel_field::Aabb;

/// The normal a vertex is drawn with where nothing gives it one.
const DEFAULT_NORMAL: DVec3 = DVec3::Y;

/// The outward unit normal of a field with gradient `g` (inside positive): `−g/|g|`, or `+y`
/// where the gradient vanishes.
pub(crate) fn outward_normal(g: DVec3) -> DVec3 {
    outward_normal_if_any(g).unwrap_or(DEFAULT_NORMAL)
}

/// [`outward_normal`], `None` where the gradient vanishes.
fn outward_normal_if_any(g: DVec3) -> Option<DVec3> {
    (g.length_squared() > 0.0).then(|| -g.normalize())
}

/// A surface vertex's shading from object `object` of `body`: outward normal and colour, in
/// one lookup per primitive ([`PosedBody::shade`]).
pub(crate) fn shade(body: &PosedBody, object: usize, p: DVec3) -> (DVec3, DVec4) {
    let (n, color) = shade_at(body, object, p);
    (n.unwrap_or(DEFAULT_NORMAL), color)
}

/// A vertex's shading from the field: its outward normal, `None` where the field has no
/// gradient (a vertex placed from samples that lies beyond every support), and its colour.
pub(crate) type Shading = (Option<DVec3>, DVec4);

/// [`shade`], saying where the field gives no normal.
pub(crate) fn shade_at(body: &PosedBody, object: usize, p: DVec3) -> Shading {
    let (f, color) = body.shade(object, p);
    (outward_normal_if_any(f.gradient), color)
}

/// Shades the vertices `listed` of `m` by `shade` (side by side), into its normals and colours
/// (an index past them is skipped). A vertex the field gives no normal takes its faces'
/// (area-weighted) and its shaded neighbours' mean colour: without it, it would be drawn
/// facing straight up in the default colour, a bright patch.
pub(crate) fn shade_listed(m: &mut ShadedMesh, listed: &[u32], shade: &(dyn Fn(DVec3) -> Shading + Sync)) {
    let positions = &m.mesh.positions;
    let shading: Vec<Option<Shading>> =
        listed.par_iter().map(|&v| positions.get(v as usize).map(|&p| shade(p))).collect();
    let mut unknown = Vec::new();
    for (&v, s) in listed.iter().zip(shading) {
        if let (Some((n, c)), Some(normal), Some(color)) =
            (s, m.normals.get_mut(v as usize), m.colors.get_mut(v as usize))
        {
            *color = c;
            match n {
                Some(n) => *normal = n,
                None => unknown.push(v),
            }
        }
    }
    if !unknown.is_empty() {
        shade_from_neighbours(m, &unknown);
    }
}

/// Shades vertices `unknown` of `m` from their triangles: the normal of their faces
/// (area-weighted; `+y` where they have none) and the mean colour of their neighbours that
/// are not unknown themselves (their own colour where none is).
fn shade_from_neighbours(m: &mut ShadedMesh, unknown: &[u32]) {
    let n = m.mesh.positions.len();
    let mut slot = vec![u32::MAX; n];
    for (k, &v) in unknown.iter().enumerate() {
        if let Some(s) = slot.get_mut(v as usize) {
            *s = k as u32;
        }
    }
    let mut normals = vec![DVec3::ZERO; unknown.len()];
    let mut colors = vec![(DVec4::ZERO, 0usize); unknown.len()];
    let p = &m.mesh.positions;
    for t in &m.mesh.triangles {
        if t.iter().any(|&v| v as usize >= n) || t.iter().all(|&v| slot[v as usize] == u32::MAX) {
            continue;
        }
        let [a, b, c] = t.map(|v| p[v as usize]);
        let face = (b - a).cross(c - a);
        for &v in t {
            let Some(&k) = slot.get(v as usize).filter(|&&k| k != u32::MAX) else { continue };
            normals[k as usize] += face;
            for &w in t {
                if slot[w as usize] == u32::MAX {
                    colors[k as usize].0 += m.colors[w as usize];
                    colors[k as usize].1 += 1;
                }
            }
        }
    }
    for (k, &v) in unknown.iter().enumerate() {
        let v = v as usize;
        m.normals[v] = normals[k].try_normalize().unwrap_or(DEFAULT_NORMAL);
        if let (sum, count @ 1..) = colors[k] {
            m.colors[v] = sum / count as f64;
        }
    }
}

/// A polygonized object with per-vertex shading data.
#[derive(Debug, Clone, Default)]
pub struct ShadedMesh {
    /// Object name.
    pub name: String,
    /// Geometry.
    pub mesh: TriangleMesh,
    /// Unit outward normals (from the field gradient).
    pub normals: Vec<DVec3>,
    /// Linear RGBA colours (from the primitives' attributes).
    pub colors: Vec<DVec4>,
    /// Grid cells evaluated.
    pub cells: usize,
}

/// Polygonizes `field` (inside where positive) over `bounds` with cells of `cell`.
pub fn polygonize(field: &(dyn Fn(DVec3) -> f64 + Sync), bounds: Aabb, cell: f64) -> (TriangleMesh, Grid) {
    if bounds.is_empty() {
        let g = Grid { origin: DVec3::ZERO, cell, points: [0, 0, 0] };
        return (TriangleMesh::default(), g);
    }
    let grid = Grid::covering(bounds.min, bounds.max, cell);
    let values = sample(&grid, field);
    (extract(&grid, &values, field), grid)
}

/// Polygonizes every object of a posed body (contact-deformed fields) on a grid of `cell`.
pub fn polygonize_body(body: &PosedBody, cell: f64) -> Vec<ShadedMesh> {
    polygonize_body_with(body, cell, false)
}

/// [`polygonize_body`] made to be drawn (with `drawn`): by marching cubes, as
/// [`DrawnSurfaces`] makes the model's regions ([`extract_cubes_refined`]).
pub fn polygonize_body_with(body: &PosedBody, cell: f64, drawn: bool) -> Vec<ShadedMesh> {
    let set = body.objects();
    (0..set.objects().len())
        .map(|i| {
            let obj = &set.objects()[i];
            let field = |p: DVec3| body.field_value(i, p);
            let with_gradient = |p: DVec3| {
                let f = body.field(i, p);
                (f.value, f.gradient)
            };
            let (mesh, grid) = if obj.bounds().is_empty() {
                (TriangleMesh::default(), Grid { origin: DVec3::ZERO, cell, points: [0, 0, 0] })
            } else {
                let grid = Grid::covering(obj.bounds().min, obj.bounds().max, cell);
                let values = sample(&grid, &field);
                let straighten = ratio_form(vistel_field::Density::Wyvill, obj.threshold());
                (tetra::extract_refined_as(&grid, &values, (&with_gradient, &field), &straighten, drawn), grid)
            };
            let (normals, colors): (Vec<DVec3>, Vec<DVec4>) =
                mesh.positions.par_iter().map(|&p| shade(body, i, p)).unzip();
            ShadedMesh { name: obj.name().to_string(), mesh, normals, colors, cells: grid.cell_count() }
        })
        .collect()
}

/// The naive baseline of the benchmarks: the whole body on one grid at `cell`, the field at
/// each point the largest of the objects' fields there (objects culled by their bounds),
/// with normals and colours from the object that wins.
#[derive(Debug, Clone, Default)]
pub struct OneGrid {
    /// The surface of the whole body (objects that touch merge).
    pub mesh: ShadedMesh,
    /// Wall time of sampling the field on the grid.
    pub field_time: std::time::Duration,
    /// Grid points where the field was sampled (every point of the body's grid).
    pub points: usize,
    /// Wall time of extraction, refinement and shading (the shading is in `display_time`
    /// instead with [`polygonize_one_grid_for_display`]).
    pub extract_time: std::time::Duration,
    /// Wall time of the collapse for drawing and the shading after it
    /// ([`polygonize_one_grid_for_display`]; zero otherwise).
    pub display_time: std::time::Duration,
}

/// Polygonizes all of `body` on one grid of `cell` (see [`OneGrid`]).
pub fn polygonize_one_grid(body: &PosedBody, cell: f64) -> OneGrid {
    polygonize_one_grid_with(body, cell, false)
}

/// [`polygonize_one_grid`]; with `drawn`, made to be drawn as [`DrawnSurfaces`] makes the
/// model's regions (marching cubes, [`extract_cubes_refined`]), to have its short edges
/// collapsed afterwards ([`polygonize_one_grid_for_display`] does both).
pub fn polygonize_one_grid_with(body: &PosedBody, cell: f64, drawn: bool) -> OneGrid {
    let Some((mesh, (cells, points), field_time, start)) = one_grid_unshaded(body, cell, drawn) else {
        return OneGrid::default();
    };
    let (normals, colors): (Vec<DVec3>, Vec<DVec4>) =
        mesh.positions.par_iter().map(|&p| shade_by_winner(body, p)).unzip();
    let extract_time = start.elapsed().saturating_sub(field_time);
    let mesh = ShadedMesh { name: "body".into(), mesh, normals, colors, cells };
    OneGrid { mesh, field_time, points, extract_time, display_time: std::time::Duration::ZERO }
}

/// [`polygonize_one_grid_with`] (made to be drawn: marching cubes) made ready to draw
/// as [`simplify::for_display`] makes it, each vertex shaded only once that collapse has
/// kept it — the naive baseline's twin of [`polygonize_regions_batch_for_display`], and the
/// same mesh as `for_display` of `polygonize_one_grid_with`'s.
pub fn polygonize_one_grid_for_display(body: &PosedBody, cell: f64, share: f64) -> OneGrid {
    let Some((mesh, (cells, points), field_time, start)) = one_grid_unshaded(body, cell, true) else {
        return OneGrid::default();
    };
    let extract_time = start.elapsed().saturating_sub(field_time);
    let display = std::time::Instant::now();
    let n = mesh.positions.len();
    // Every vertex is still to shade (normals and colours zero until then).
    let unshaded =
        ShadedMesh { name: "body".into(), mesh, normals: vec![DVec3::ZERO; n], colors: vec![DVec4::ZERO; n], cells };
    let all: Vec<u32> = (0..n as u32).collect();
    let mesh = simplify::display_shaded(&unshaded, &all, cell, share, &|p| shade_by_winner_at(body, p));
    OneGrid { mesh, field_time, points, extract_time, display_time: display.elapsed() }
}

/// The winning object at `p` (the largest field; none outside every object's bounds) and
/// its field there.
fn winner(body: &PosedBody, p: DVec3) -> Option<(usize, f64)> {
    let objects = body.objects().objects();
    (0..objects.len())
        .filter(|&i| objects[i].bounds().contains(p))
        .map(|i| (i, body.field_value(i, p)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// A vertex of the one grid shaded by the object that wins there.
fn shade_by_winner(body: &PosedBody, p: DVec3) -> (DVec3, DVec4) {
    let (n, c) = shade_by_winner_at(body, p);
    (n.unwrap_or(DEFAULT_NORMAL), c)
}

/// [`shade_by_winner`], saying where the field gives no normal.
fn shade_by_winner_at(body: &PosedBody, p: DVec3) -> Shading {
    match winner(body, p) {
        Some((i, _)) => shade_at(body, i, p),
        None => (None, DVec4::ONE),
    }
}

/// The one grid's surface before shading: the mesh, the cells and the points sampled, the
/// sampling time and when the work began (by marching cubes where `drawn`); none for a body
/// without bounds.
fn one_grid_unshaded(
    body: &PosedBody,
    cell: f64,
    drawn: bool,
) -> Option<(TriangleMesh, (usize, usize), std::time::Duration, std::time::Instant)> {
    let objects = body.objects().objects();
    let bounds = objects.iter().fold(Aabb::EMPTY, |b, o| b.union(o.bounds()));
    let field = |p: DVec3| winner(body, p).map_or(-1.0, |(_, v)| v);
    let start = std::time::Instant::now();
    if bounds.is_empty() {
        return None;
    }
    let grid = Grid::covering(bounds.min, bounds.max, cell);
    let values = sample(&grid, &field);
    let field_time = start.elapsed();
    let with_gradient = |p: DVec3| {
        winner(body, p).map_or((-1.0, DVec3::ZERO), |(i, _)| {
            let f = body.field(i, p);
            (f.value, f.gradient)
        })
    };
    // (The objects of a body share their threshold; the first's straightens the samples.)
    let straighten = ratio_form(vistel_field::Density::Wyvill, objects.first().map_or(0.5, |o| o.threshold()));
    let mesh = tetra::extract_refined_as(&grid, &values, (&with_gradient, &field), &straighten, drawn);
    Some((mesh, (grid.cell_count(), grid.point_count()), field_time, start))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vertex_the_field_gives_no_normal_is_shaded_from_its_faces_and_neighbours() {
        // An octahedron, outward: vertex 0 at +x has no gradient; the others are red.
        let positions = vec![DVec3::X, -DVec3::X, DVec3::Y, -DVec3::Y, DVec3::Z, -DVec3::Z];
        let triangles = vec![[0, 2, 4], [0, 4, 3], [0, 3, 5], [0, 5, 2], [1, 4, 2], [1, 3, 4], [1, 5, 3], [1, 2, 5]];
        let n = positions.len();
        let mut m = ShadedMesh {
            name: "octahedron".into(),
            mesh: TriangleMesh { positions, triangles },
            normals: vec![DVec3::ZERO; n],
            colors: vec![DVec4::ZERO; n],
            cells: 0,
        };
        assert!(check(&m.mesh).volume > 0.0, "outward");
        let red = DVec4::new(1.0, 0.0, 0.0, 1.0);
        let listed: Vec<u32> = (0..n as u32).collect();
        shade_listed(&mut m, &listed, &|p: DVec3| {
            if p == DVec3::X { (None, DVec4::ONE) } else { (Some(p.normalize()), red) }
        });
        assert!(m.normals[0].distance(DVec3::X) < 1e-12, "{:?}", m.normals[0]);
        assert_eq!(m.colors[0], red, "the neighbours' colour, not the default");
        assert_eq!(m.normals[1], -DVec3::X);
        // A vertex with no neighbour shaded keeps its own colour; its normal still comes from
        // its faces.
        shade_listed(&mut m, &listed, &|p: DVec3| (None, DVec4::new(p.x, p.y, p.z, 1.0)));
        assert!(m.normals[2].distance(DVec3::Y) < 1e-12);
        assert_eq!(m.colors[2], DVec4::new(0.0, 1.0, 0.0, 1.0));
    }
}
