//! The radial query behind every polyblob: cast the ray from a skeletal point `s` through
//! `P`, find where it leaves the mesh (`P'`) and its defining triangle, and express the
//! distance ratio `|sP| / |sP'|` exactly from that triangle's plane.
//!
//! Triangles are found with an `obvhs` compressed wide BVH in `f32`; the answer is then
//! verified and, near edges, corrected by walking to the neighbour in `f64`, so the ratio is
//! exact to `f64` rounding regardless of the `f32` traversal.
//!
//! For the centres a primitive is built with ([`RadialMesh::with_centres`]) a small cube map
//! of triangle indices per centre ([`DirectionTable`]) gives the first guess instead of the
//! BVH: the guess is walked to the triangle whose `f64` cone holds the ray, the same test
//! as after a BVH cast, so the answer is the same exact one; a walk that does not arrive
//! falls back to the BVH. Every field evaluation of a posed body makes such queries (the
//! polygonizer's Newton refinement and shading, the ray tracer), so their cost matters.

use crate::mesh::TriMesh;
use glam::{DVec3, Vec3A};
use obvhs::{
    BvhBuildParams,
    cwbvh::CwBvh,
    cwbvh::builder::build_cwbvh_from_tris,
    ray::{Ray, RayHit},
    triangle::Triangle,
};
use std::time::Duration;

/// Result of a radial query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadialHit {
    /// `|sP| / |sP'|` (not clamped; 1 on the mesh, above 1 outside).
    pub ratio: f64,
    /// Gradient of `ratio` with respect to `P` (constant over a defining triangle).
    pub gradient: DVec3,
    /// Index of the defining triangle.
    pub triangle: u32,
    /// Barycentric coordinates of `P'` in the defining triangle.
    pub barycentric: [f64; 3],
}

/// A validated mesh with its BVH, ready for radial queries from any centre it is
/// star-shaped from.
#[derive(Debug, Clone)]
pub struct RadialMesh {
    mesh: TriMesh,
    bvh: CwBvh,
    /// Triangles in BVH primitive order, `f32`, for the traversal callback.
    bvh_tris: Vec<Triangle>,
    /// Unit outward normals in `f64`, by original triangle index.
    normals: Vec<DVec3>,
    /// First guesses by direction for the centres the mesh was built for.
    tables: Vec<DirectionTable>,
}

/// Texels per cube-face edge of a [`DirectionTable`]: 6 · 16² = 1536 entries (6 KiB) per
/// centre. Finer tables shorten the walk by little (a limb's `W` has triangles a few degrees
/// wide seen from its centres) and cost build time (one BVH query per texel).
pub const DIRECTION_TABLE_RESOLUTION: usize = 16;

/// Walk steps from a table's guess before the query falls back to the BVH.
const TABLE_WALK_STEPS: usize = 24;

/// A cube map of triangle indices seen from one centre: for each texel, the triangle the
/// ray through the texel's centre leaves the mesh by.
#[derive(Debug, Clone)]
pub struct DirectionTable {
    centre: DVec3,
    resolution: usize,
    /// `6 · N · N` triangle indices; face `2m + (negative ? 1 : 0)`, row-major `(j, i)`.
    triangles: Vec<u32>,
}

impl DirectionTable {
    /// The texel of direction `d` (not zero): its face and the two coordinates on it.
    fn texel(&self, d: DVec3) -> usize {
        let a = d.abs();
        let (m, u, v) = if a.x >= a.y && a.x >= a.z {
            (0, d.y / a.x, d.z / a.x)
        } else if a.y >= a.z {
            (1, d.z / a.y, d.x / a.y)
        } else {
            (2, d.x / a.z, d.y / a.z)
        };
        let face = 2 * m + usize::from(d[m] < 0.0);
        let n = self.resolution;
        let cell = |x: f64| (((x + 1.0) * 0.5 * n as f64) as usize).min(n - 1);
        (face * n + cell(v)) * n + cell(u)
    }

    /// The direction through the centre of texel `(face, j, i)`.
    fn direction(resolution: usize, face: usize, j: usize, i: usize) -> DVec3 {
        let at = |k: usize| (k as f64 + 0.5) / resolution as f64 * 2.0 - 1.0;
        let (u, v) = (at(i), at(j));
        let sign = if face % 2 == 1 { -1.0 } else { 1.0 };
        match face / 2 {
            0 => DVec3::new(sign, u, v),
            1 => DVec3::new(v, sign, u),
            _ => DVec3::new(u, v, sign),
        }
    }

    /// The centre this table is for.
    pub fn centre(&self) -> DVec3 {
        self.centre
    }

    /// The first-guess triangle for direction `d` from the centre.
    fn guess(&self, d: DVec3) -> usize {
        self.triangles.get(self.texel(d)).copied().unwrap_or(0) as usize
    }
}

impl RadialMesh {
    /// Builds the BVH over `mesh`.
    pub fn new(mesh: TriMesh) -> Self {
        let tris: Vec<Triangle> = (0..mesh.triangles().len())
            .map(|t| {
                let [a, b, c] = mesh.corners(t).map(|p| p.as_vec3().into());
                Triangle { v0: a, v1: b, v2: c }
            })
            .collect();
        let bvh = build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut Duration::default());
        let bvh_tris = bvh.primitive_indices.iter().map(|&i| tris[i as usize]).collect();
        let normals = (0..mesh.triangles().len()).map(|t| mesh.face_normal(t).normalize()).collect();
        RadialMesh { mesh, bvh, bvh_tris, normals, tables: Vec::new() }
    }

    /// Builds the BVH and a [`DirectionTable`] for each of `centres` (points the mesh is
    /// star-shaped from); queries from exactly those points start from the table.
    pub fn with_centres(mesh: TriMesh, centres: &[DVec3]) -> Self {
        let mut radial = RadialMesh::new(mesh);
        radial.tables = centres.iter().map(|&c| radial.table(c, DIRECTION_TABLE_RESOLUTION)).collect();
        radial
    }

    /// The direction table of `centre` at `resolution` texels per face edge, from the BVH.
    fn table(&self, centre: DVec3, resolution: usize) -> DirectionTable {
        let n = resolution.max(1);
        let mut triangles = Vec::with_capacity(6 * n * n);
        for face in 0..6 {
            for j in 0..n {
                for i in 0..n {
                    let d = DirectionTable::direction(n, face, j, i);
                    triangles.push(self.bvh_triangle(centre, d) as u32);
                }
            }
        }
        DirectionTable { centre, resolution: n, triangles }
    }

    /// The direction tables this mesh was built with.
    pub fn tables(&self) -> &[DirectionTable] {
        &self.tables
    }

    /// The underlying mesh.
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// Radial query from `s` through `p`: from the direction table when `s` is one of the
    /// centres the mesh was built for, else (or when the table's walk does not arrive)
    /// through the BVH. Either way the defining triangle is the one whose `f64` cone holds
    /// the ray.
    pub fn query(&self, s: DVec3, p: DVec3) -> RadialHit {
        self.query_table(s, p).unwrap_or_else(|| self.query_bvh(s, p))
    }

    /// The query from the direction table alone: `None` when `s` is not one of the mesh's
    /// centres or the walk from the table's guess does not arrive.
    pub fn query_table(&self, s: DVec3, p: DVec3) -> Option<RadialHit> {
        let dir = ray_direction(s, p);
        let table = self.tables.iter().find(|tb| tb.centre == s)?;
        let t = self.walk(s, dir, table.guess(dir), TABLE_WALK_STEPS)?;
        Some(self.hit_on(s, p, dir, t))
    }

    /// The same query through the BVH alone (what the tables are measured against).
    pub fn query_bvh(&self, s: DVec3, p: DVec3) -> RadialHit {
        let dir = ray_direction(s, p);
        let t = self.bvh_triangle(s, dir);
        self.hit_on(s, p, dir, t)
    }

    fn bvh_triangle(&self, s: DVec3, dir: DVec3) -> usize {
        let t = self.cast(s, dir).unwrap_or_else(|| self.brute_force_triangle(s, dir));
        self.refine(s, dir, t)
    }

    /// Walks from `t` towards the ray across the edge it lies furthest outside of, at most
    /// `steps` times; the triangle in front of `s` whose `f64` cone holds the ray, if reached.
    fn walk(&self, s: DVec3, dir: DVec3, mut t: usize, steps: usize) -> Option<usize> {
        for _ in 0..=steps {
            match self.step(s, dir, t) {
                // (The line through s also crosses the mesh behind s, with the same signs.)
                Ok(t) => return (self.normals[t].dot(dir) > 0.0).then_some(t),
                Err(next) => t = next,
            }
        }
        None
    }

    /// `Ok(t)` when triangle `t`'s `f64` cone holds the ray from `s` along `dir`; else the
    /// neighbour across the edge the ray passes furthest outside of.
    fn step(&self, s: DVec3, dir: DVec3, t: usize) -> Result<usize, usize> {
        let [a, b, c] = self.mesh.corners(t);
        let w = barycentric_of_ray(s, dir, a, b, c);
        let (k, min) =
            w.iter().enumerate().fold((0, f64::INFINITY), |(bk, bm), (k, &v)| if v < bm { (k, v) } else { (bk, bm) });
        if min >= -1e-12 { Ok(t) } else { Err(self.mesh.neighbour(t, k)) }
    }

    /// The same query by testing every triangle (the baseline the BVH is measured against).
    pub fn query_brute_force(&self, s: DVec3, p: DVec3) -> RadialHit {
        let dir = ray_direction(s, p);
        let t = self.brute_force_triangle(s, dir);
        self.hit_on(s, p, dir, t)
    }

    fn hit_on(&self, s: DVec3, p: DVec3, dir: DVec3, t: usize) -> RadialHit {
        let n = self.normals[t];
        let [a, b, c] = self.mesh.corners(t);
        let denom = n.dot(a - s);
        let ratio = n.dot(p - s) / denom;
        let gradient = n / denom;
        let bary = barycentric_of_ray(s, dir, a, b, c);
        RadialHit { ratio, gradient, triangle: t as u32, barycentric: bary.map(|w| w.clamp(0.0, 1.0)) }
    }

    /// BVH closest hit with a tolerant `f32` triangle test (never misses across edges).
    fn cast(&self, s: DVec3, dir: DVec3) -> Option<usize> {
        let d = dir.normalize();
        let ray = Ray::new(s.as_vec3().into(), d.as_vec3().into(), 0.0, f32::INFINITY);
        let mut hit = RayHit::none();
        let found = self.bvh.ray_traverse(ray, &mut hit, |ray, id| tolerant_intersect(&self.bvh_tris[id], ray));
        found.then(|| self.bvh.primitive_indices[hit.primitive_id as usize] as usize)
    }

    /// Walks from the candidate triangle to the one whose `f64` cone contains the ray.
    fn refine(&self, s: DVec3, dir: DVec3, mut t: usize) -> usize {
        for _ in 0..8 {
            match self.step(s, dir, t) {
                Ok(t) => return t,
                Err(next) => t = next,
            }
        }
        t
    }

    fn brute_force_triangle(&self, s: DVec3, dir: DVec3) -> usize {
        let mut best = (0usize, f64::NEG_INFINITY);
        for t in 0..self.mesh.triangles().len() {
            let [a, b, c] = self.mesh.corners(t);
            // Only triangles in front of s along dir.
            if self.normals[t].dot(dir) <= 0.0 {
                continue;
            }
            let w = barycentric_of_ray(s, dir, a, b, c);
            let m = w[0].min(w[1]).min(w[2]);
            if m > best.1 {
                best = (t, m);
                if m >= 0.0 {
                    break;
                }
            }
        }
        best.0
    }
}

/// The direction from `s` through `p` (any direction where they coincide).
fn ray_direction(s: DVec3, p: DVec3) -> DVec3 {
    let dir = p - s;
    if dir.length_squared() > 0.0 { dir } else { DVec3::Y }
}

/// Barycentric coordinates (in the triangle's plane) of the point where the line through
/// `s` with direction `dir` meets the plane of `a, b, c`. Signed: all ≥ 0 inside.
fn barycentric_of_ray(s: DVec3, dir: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    // Signed volumes of the tetrahedra (s, s+dir, edge): proportional to barycentrics.
    let (pa, pb, pc) = (a - s, b - s, c - s);
    let wa = dir.dot(pb.cross(pc));
    let wb = dir.dot(pc.cross(pa));
    let wc = dir.dot(pa.cross(pb));
    let sum = wa + wb + wc;
    if sum == 0.0 || !sum.is_finite() {
        return [-1.0, -1.0, -1.0];
    }
    [wa / sum, wb / sum, wc / sum]
}

/// Möller–Trumbore with a small tolerance on the barycentrics so that rays through shared
/// edges and vertices always hit one of the triangles.
fn tolerant_intersect(tri: &Triangle, ray: &Ray) -> f32 {
    const EPS: f32 = 1e-4;
    let e1: Vec3A = tri.v1 - tri.v0;
    let e2: Vec3A = tri.v2 - tri.v0;
    let pv = ray.direction.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-20 {
        return f32::INFINITY;
    }
    let inv = 1.0 / det;
    let tv = ray.origin - tri.v0;
    let u = tv.dot(pv) * inv;
    let qv = tv.cross(e1);
    let v = ray.direction.dot(qv) * inv;
    if u < -EPS || v < -EPS || u + v > 1.0 + EPS {
        return f32::INFINITY;
    }
    let t = e2.dot(qv) * inv;
    if t > ray.tmin && t < ray.tmax { t } else { f32::INFINITY }
}
