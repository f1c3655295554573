//! # vistel-polygonize — the CPU reference polygonizer
//!
//! Marching tetrahedra on regular grids ([`tetra`]), vertices refined onto the exact
//! isosurface, normals from the field gradient, attributes from the objects; mesh quality
//! checks ([`check`]). Today it polygonizes each implicit object of a posed avatar over its
//! whole bounding box — the naive baseline; the paper's intersection-box polygonization with
//! retained faces builds on the same extraction.

pub mod check;
pub mod clip;
pub mod joints;
pub mod skin;
pub mod tetra;

pub use check::{MeshStats, check};
pub use joints::{Layout, Polygonized, polygonize_regions};
pub use skin::{SkinnedMesh, bone_transforms};
pub use tetra::{Grid, TriangleMesh, extract, sample};

use glam::{DVec3, DVec4};
use rayon::prelude::*;
use vistel_avatar::PosedBody;
use vistel_field::Aabb;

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
    let set = body.objects();
    (0..set.objects().len())
        .map(|i| {
            let obj = &set.objects()[i];
            let field = |p: DVec3| body.field(i, p).value;
            let (mesh, grid) = polygonize(&field, obj.bounds(), cell);
            let (normals, colors): (Vec<DVec3>, Vec<DVec4>) = mesh
                .positions
                .par_iter()
                .map(|&p| {
                    let g = body.field(i, p).gradient;
                    let n = if g.length_squared() > 0.0 { -g.normalize() } else { DVec3::Y };
                    (n, body.attributes(i, p).color)
                })
                .unzip();
            ShadedMesh { name: obj.name().to_string(), mesh, normals, colors, cells: grid.cell_count() }
        })
        .collect()
}
