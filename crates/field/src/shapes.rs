//! Mesh generators: icospheres and star-shaped meshes from a radial function (for procedural
//! bodies, tests and benchmarks).

use crate::attributes::Attributes;
use crate::error::Result;
use crate::mesh::TriMesh;
use glam::{DVec2, DVec3};
use std::collections::HashMap;

/// Unit icosphere directions and triangles after `subdivisions` rounds of 4-to-1 splitting
/// (20·4ⁿ triangles).
pub fn icosphere_topology(subdivisions: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        (-1.0, phi, 0.0),
        (1.0, phi, 0.0),
        (-1.0, -phi, 0.0),
        (1.0, -phi, 0.0),
        (0.0, -1.0, phi),
        (0.0, 1.0, phi),
        (0.0, -1.0, -phi),
        (0.0, 1.0, -phi),
        (phi, 0.0, -1.0),
        (phi, 0.0, 1.0),
        (-phi, 0.0, -1.0),
        (-phi, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions.min(8) {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(f.len() * 4);
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<DVec3>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push((v[a as usize] + v[b as usize]).normalize());
                (v.len() - 1) as u32
            })
        };
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    (v, f)
}

/// A closed mesh star-shaped from `centre`: each icosphere direction `ω` is placed at
/// `centre + radius(ω) · ω`. UVs are spherical coordinates of `ω`.
pub fn radial_mesh(name: &str, centre: DVec3, subdivisions: u32, radius: impl Fn(DVec3) -> f64) -> Result<TriMesh> {
    let (dirs, tris) = icosphere_topology(subdivisions);
    placed_along(name, centre, &dirs, &dirs, tris, radius)
}

/// Each direction `dirs[i]` placed at `centre + radius(dirs[i]) · dirs[i]`, with the UVs of
/// the icosphere direction `units[i]` it came from.
fn placed_along(
    name: &str,
    centre: DVec3,
    units: &[DVec3],
    dirs: &[DVec3],
    tris: Vec<[u32; 3]>,
    radius: impl Fn(DVec3) -> f64,
) -> Result<TriMesh> {
    let positions = dirs.iter().map(|&d| centre + d * radius(d)).collect();
    let attributes = units
        .iter()
        .map(|d| Attributes {
            uv: DVec2::new(0.5 + d.z.atan2(d.x) / std::f64::consts::TAU, 0.5 - d.y.asin() / std::f64::consts::PI),
            ..Default::default()
        })
        .collect();
    TriMesh::with_attributes(name, positions, tris, attributes)
}

/// [`radial_mesh`] for a shape elongated along the unit `axis` by `aspect` (length over
/// width): the icosphere's directions are stretched along the axis before they are
/// normalised, so the vertices spread evenly over the long sides instead of crowding the
/// ends. The mesh stays closed and star-shaped from `centre` (each direction once).
pub fn radial_mesh_along(
    name: &str,
    centre: DVec3,
    axis: DVec3,
    aspect: f64,
    subdivisions: u32,
    radius: impl Fn(DVec3) -> f64,
) -> Result<TriMesh> {
    let axis = axis.normalize_or(DVec3::Y);
    let aspect = if aspect.is_finite() { aspect.max(1.0) } else { 1.0 };
    let (units, tris) = icosphere_topology(subdivisions);
    let dirs: Vec<DVec3> = units.iter().map(|&u| (u + axis * (aspect - 1.0) * u.dot(axis)).normalize_or(u)).collect();
    placed_along(name, centre, &units, &dirs, tris, radius)
}

/// An ellipsoid with semi-axes `radii` around `centre`.
pub fn ellipsoid(name: &str, centre: DVec3, radii: DVec3, subdivisions: u32) -> Result<TriMesh> {
    radial_mesh(name, centre, subdivisions, |d| 1.0 / (d / radii).length())
}

/// A capsule-like limb segment along `+Y` from `y = 0` to `y = length`, with radius `r`:
/// star-shaped from its midpoint (a radial superellipse profile, so it stays star-shaped).
pub fn limb(name: &str, length: f64, r: f64, subdivisions: u32) -> Result<TriMesh> {
    let c = DVec3::new(0.0, 0.5 * length, 0.0);
    let half = 0.5 * length + r;
    radial_mesh(name, c, subdivisions, |d| {
        // Superellipsoid |x/r|^4 + |y/half|^4 + |z/r|^4 = 1 in direction d: rounded cylinder.
        let s = (d.x / r).powi(4) + (d.y / half).powi(4) + (d.z / r).powi(4);
        s.powf(-0.25)
    })
}
