//! Mesh quality measures: closed, manifold, oriented, non-degenerate, volume.

use crate::tetra::TriangleMesh;
use glam::DVec3;
// Integer keys from our own meshes: a fast non-cryptographic hash is safe.
use rustc_hash::FxHashMap as HashMap;

/// What [`check`] finds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MeshStats {
    /// Vertices.
    pub vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Edges used by one triangle.
    pub boundary_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges whose two triangles traverse them in the same direction.
    pub misoriented_edges: usize,
    /// Triangles with (near) zero area.
    pub degenerate_triangles: usize,
    /// Enclosed volume (divergence theorem; meaningful when closed).
    pub volume: f64,
    /// Surface area.
    pub area: f64,
}

impl MeshStats {
    /// Closed, manifold, consistently oriented and without degenerate triangles.
    pub fn is_watertight(&self) -> bool {
        self.boundary_edges == 0
            && self.non_manifold_edges == 0
            && self.misoriented_edges == 0
            && self.degenerate_triangles == 0
    }
}

/// Measures `mesh`.
pub fn check(mesh: &TriangleMesh) -> MeshStats {
    let mut edges: HashMap<(u32, u32), (u32, u32)> =
        HashMap::with_capacity_and_hasher(mesh.triangles.len() * 2, Default::default());
    let mut stats = MeshStats { vertices: mesh.positions.len(), triangles: mesh.triangles.len(), ..Default::default() };
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default());
        let n = (b - a).cross(c - a);
        stats.area += 0.5 * n.length();
        stats.volume += a.dot(b.cross(c)) / 6.0;
        let scale = (b - a).length().max((c - a).length()).max(1e-300);
        if n.length() <= 1e-14 * scale * scale {
            stats.degenerate_triangles += 1;
        }
        for k in 0..3 {
            let (p, q) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((p.min(q), p.max(q))).or_default();
            if p < q { e.0 += 1 } else { e.1 += 1 }
        }
    }
    for &(fwd, bwd) in edges.values() {
        match fwd + bwd {
            1 => stats.boundary_edges += 1,
            2 if fwd != 1 => stats.misoriented_edges += 1,
            2 => {}
            _ => stats.non_manifold_edges += 1,
        }
    }
    stats
}

/// Edges used by more than two triangles, with their use counts (for diagnostics).
pub fn non_manifold_edges(mesh: &TriangleMesh) -> Vec<((u32, u32), usize)> {
    let mut edges: HashMap<(u32, u32), usize> = HashMap::default();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (p, q) = (t[k], t[(k + 1) % 3]);
            *edges.entry((p.min(q), p.max(q))).or_default() += 1;
        }
    }
    let mut v: Vec<_> = edges.into_iter().filter(|&(_, n)| n > 2).collect();
    v.sort_unstable();
    v
}

/// Closest point to `p` on the triangle `abc` (Ericson, *Real-Time Collision Detection*, 5.1.5).
pub fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-300 {
        return a;
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_points_on_a_triangle_cover_every_region() {
        let c = closest_on_triangle;
        let (a, b, t) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        assert_eq!(c(DVec3::new(-1.0, -1.0, 0.0), a, b, t), a);
        assert_eq!(c(DVec3::new(2.0, -0.5, 0.0), a, b, t), b);
        assert_eq!(c(DVec3::new(-0.5, 2.0, 0.0), a, b, t), t);
        assert!((c(DVec3::new(0.5, -1.0, 0.0), a, b, t) - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-12);
        assert!((c(DVec3::new(-1.0, 0.5, 0.0), a, b, t) - DVec3::new(0.0, 0.5, 0.0)).length() < 1e-12);
        assert!((c(DVec3::new(1.0, 1.0, 0.0), a, b, t) - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12);
        assert!((c(DVec3::new(0.2, 0.3, 5.0), a, b, t) - DVec3::new(0.2, 0.3, 0.0)).length() < 1e-12);
        // A degenerate triangle does not divide by zero.
        assert!(c(DVec3::ONE, a, a, a).is_finite());
    }
}
