//! Mesh quality measures: closed, manifold, oriented, non-degenerate, volume.

use crate::tetra::TriangleMesh;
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
