//! Closed triangle meshes: validation (closed, manifold, oriented, non-degenerate, finite),
//! adjacency, winding numbers and the star-shaped test used by polyblobs.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{EdgeList, FieldError, IndexList, Result};
use glam::DVec3;
use std::collections::HashMap;

/// A validated closed, manifold, consistently oriented triangle mesh with outward normals
/// (counter-clockwise seen from outside) and per-vertex attributes.
#[derive(Debug, Clone)]
pub struct TriMesh {
    name: String,
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    attributes: Vec<Attributes>,
    /// `neighbours[t][k]`: the triangle across the edge opposite corner `k` of triangle `t`.
    neighbours: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Validates and builds a mesh with default attributes.
    pub fn new(name: impl Into<String>, positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let n = positions.len();
        Self::with_attributes(name, positions, triangles, vec![Attributes::default(); n])
    }

    /// Validates and builds a mesh with one attribute record per vertex.
    pub fn with_attributes(
        name: impl Into<String>,
        positions: Vec<DVec3>,
        triangles: Vec<[u32; 3]>,
        attributes: Vec<Attributes>,
    ) -> Result<Self> {
        let name = name.into();
        if positions.is_empty() || triangles.is_empty() {
            return Err(FieldError::EmptyMesh { mesh: name, vertices: positions.len(), triangles: triangles.len() });
        }
        if attributes.len() != positions.len() {
            return Err(FieldError::AttributeCount {
                mesh: name,
                vertices: positions.len(),
                attributes: attributes.len(),
            });
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(FieldError::NonFinite { mesh: name, what: "vertex position", index: i });
        }
        if let Some(i) = attributes.iter().position(|a| !a.is_finite()) {
            return Err(FieldError::NonFinite { mesh: name, what: "vertex attribute", index: i });
        }
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= positions.len()) {
                return Err(FieldError::IndexOutOfRange {
                    mesh: name,
                    triangle: t,
                    vertex: v,
                    vertex_count: positions.len(),
                });
            }
        }
        let scale = Aabb::from_points(positions.iter().copied()).diagonal().max(1e-300);
        let degenerate: Vec<u32> = triangles
            .iter()
            .enumerate()
            .filter(|(_, t)| {
                let [a, b, c] = t.map(|v| positions[v as usize]);
                (b - a).cross(c - a).length() <= 1e-12 * scale * scale
            })
            .map(|(i, _)| i as u32)
            .collect();
        if !degenerate.is_empty() {
            return Err(FieldError::DegenerateTriangles { mesh: name, triangles: IndexList(degenerate) });
        }
        let neighbours = build_adjacency(&name, &triangles)?;
        Ok(TriMesh { name, positions, triangles, attributes, neighbours })
    }

    /// The mesh's name (used in error messages).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Triangles as vertex index triples, counter-clockwise from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Per-vertex attributes.
    pub fn attributes(&self) -> &[Attributes] {
        &self.attributes
    }

    /// Triangle across the edge opposite corner `k` of triangle `t`.
    pub fn neighbour(&self, t: usize, k: usize) -> usize {
        self.neighbours[t][k] as usize
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        self.triangles[t].map(|v| self.positions[v as usize])
    }

    /// Outward (unnormalised, twice the area) normal of triangle `t`.
    pub fn face_normal(&self, t: usize) -> DVec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a)
    }

    /// Bounding box of the vertices.
    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(self.positions.iter().copied())
    }

    /// Enclosed volume (divergence theorem).
    pub fn volume(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len()).map(|t| 0.5 * self.face_normal(t).length()).sum()
    }

    /// Interpolated attributes at barycentric coordinates `w` of triangle `t`.
    pub fn attributes_at(&self, t: usize, w: [f64; 3]) -> Attributes {
        let [a, b, c] = self.triangles[t].map(|v| &self.attributes[v as usize]);
        Attributes::barycentric(a, b, c, w)
    }

    /// Generalised winding number of the surface around `p` (1 inside, 0 outside).
    pub fn winding_number(&self, p: DVec3) -> f64 {
        let mut total = 0.0;
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t).map(|v| v - p);
            let (la, lb, lc) = (a.length(), b.length(), c.length());
            let num = a.dot(b.cross(c));
            let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
            total += 2.0 * num.atan2(den);
        }
        total / (4.0 * std::f64::consts::PI)
    }

    /// Checks that every ray from `centre` leaves the mesh exactly once: the centre is
    /// inside (winding number 1) and every triangle faces away from it. With a closed,
    /// consistently oriented surface the two together are equivalent to star-shapedness.
    /// `index` names the centre in errors.
    pub fn check_star_shaped(&self, centre: DVec3, index: usize) -> Result<()> {
        if !centre.is_finite() {
            return Err(FieldError::NonFinite { mesh: self.name.clone(), what: "centre", index });
        }
        let w = self.winding_number(centre);
        if w < -0.5 {
            return Err(FieldError::InsideOut { mesh: self.name.clone(), centre, winding: w });
        }
        if w < 0.5 {
            return Err(FieldError::CentreOutside { mesh: self.name.clone(), index, centre, winding: w });
        }
        let scale = self.bounds().diagonal();
        let facing: Vec<u32> = (0..self.triangles.len())
            .filter(|&t| {
                let n = self.face_normal(t).normalize();
                n.dot(self.corners(t)[0] - centre) <= 1e-9 * scale
            })
            .map(|t| t as u32)
            .collect();
        if !facing.is_empty() || (w - 1.0).abs() > 0.5 {
            return Err(FieldError::NotStarShaped {
                mesh: self.name.clone(),
                index,
                centre,
                triangles: IndexList(facing),
            });
        }
        Ok(())
    }

    /// A copy with every vertex mapped by `f` (attributes kept). Fails if the result is
    /// degenerate (e.g. `f` collapses the mesh).
    pub fn map_positions(&self, f: impl Fn(DVec3) -> DVec3) -> Result<TriMesh> {
        TriMesh::with_attributes(
            self.name.clone(),
            self.positions.iter().map(|&p| f(p)).collect(),
            self.triangles.clone(),
            self.attributes.clone(),
        )
    }
}

/// Uses of one undirected edge: (triangle, corner opposite, traversed low→high).
type EdgeUses = HashMap<(u32, u32), Vec<(u32, u8, bool)>>;

fn build_adjacency(name: &str, triangles: &[[u32; 3]]) -> Result<Vec<[u32; 3]>> {
    // Undirected edge → (triangle, corner opposite) uses, with direction flag.
    let mut uses: EdgeUses = HashMap::with_capacity(triangles.len() * 2);
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            uses.entry(key).or_default().push((t as u32, k as u8, a < b));
        }
    }
    let mut open = Vec::new();
    let mut non_manifold = Vec::new();
    let mut misoriented = Vec::new();
    let mut neighbours = vec![[u32::MAX; 3]; triangles.len()];
    for (&edge, list) in &uses {
        match list.as_slice() {
            [(t0, k0, d0), (t1, k1, d1)] => {
                if d0 == d1 {
                    misoriented.push(edge);
                }
                neighbours[*t0 as usize][*k0 as usize] = *t1;
                neighbours[*t1 as usize][*k1 as usize] = *t0;
            }
            [_] => open.push(edge),
            _ => non_manifold.push(edge),
        }
    }
    let sorted = |mut v: Vec<(u32, u32)>| {
        v.sort_unstable();
        EdgeList(v)
    };
    if !non_manifold.is_empty() {
        return Err(FieldError::NonManifold { mesh: name.into(), edges: sorted(non_manifold) });
    }
    if !open.is_empty() {
        return Err(FieldError::OpenMesh { mesh: name.into(), edges: sorted(open) });
    }
    if !misoriented.is_empty() {
        return Err(FieldError::InconsistentOrientation { mesh: name.into(), edges: sorted(misoriented) });
    }
    Ok(neighbours)
}
