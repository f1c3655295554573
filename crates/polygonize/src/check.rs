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

/// A triangle's three directed edges.
fn edges_of(t: &[u32; 3]) -> [(u32, u32); 3] {
    [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]
}

/// Whether a triangle with edges `e1 = b − a`, `e2 = c − a` from its first corner and
/// normal `n = e1 × e2` has no area: `|n|` below `1e-14` of its longer edge squared (what
/// [`MeshStats::degenerate_triangles`] counts).
pub(crate) fn no_area(e1: DVec3, e2: DVec3, n: DVec3) -> bool {
    let scale = e1.length().max(e2.length()).max(1e-300);
    n.length() <= 1e-14 * scale * scale
}

/// Whether the triangle `a, b, c` has no area (see [`no_area`]).
pub(crate) fn degenerate(a: DVec3, b: DVec3, c: DVec3) -> bool {
    let (e1, e2) = (b - a, c - a);
    no_area(e1, e2, e1.cross(e2))
}

/// Measures `mesh`.
pub fn check(mesh: &TriangleMesh) -> MeshStats {
    let n = mesh.positions.len();
    let mut stats = MeshStats { vertices: n, triangles: mesh.triangles.len(), ..Default::default() };
    // Each edge is listed under its lower vertex (with the other end, and whether a triangle
    // runs it upwards) and counted per vertex, without hashing; an edge reaching past the
    // vertices (a malformed mesh) is counted in a map of its own.
    let mut start = vec![0u32; n + 1];
    for (p, q) in mesh.triangles.iter().flat_map(edges_of) {
        if p.max(q) < n as u32 {
            start[p.min(q) as usize + 1] += 1;
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut ends = vec![(0u32, false); start[n] as usize];
    let mut outside: HashMap<(u32, u32), (u32, u32)> = HashMap::default();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default());
        let (e1, e2) = (b - a, c - a);
        let nrm = e1.cross(e2);
        stats.area += 0.5 * nrm.length();
        stats.volume += a.dot(b.cross(c)) / 6.0;
        if no_area(e1, e2, nrm) {
            stats.degenerate_triangles += 1;
        }
        for (p, q) in edges_of(t) {
            let (low, high) = (p.min(q), p.max(q));
            if high < n as u32 {
                ends[fill[low as usize] as usize] = (high, p < q);
                fill[low as usize] += 1;
            } else {
                let e = outside.entry((low, high)).or_default();
                if p < q { e.0 += 1 } else { e.1 += 1 }
            }
        }
    }
    let mut count = |fwd: u32, bwd: u32| match fwd + bwd {
        1 => stats.boundary_edges += 1,
        2 if fwd != 1 => stats.misoriented_edges += 1,
        2 => {}
        _ => stats.non_manifold_edges += 1,
    };
    // Per vertex, its upper ends: each distinct one is an edge, used so often each way.
    let mut seen: Vec<(u32, u32, u32)> = Vec::new();
    for v in 0..n {
        seen.clear();
        for &(other, up) in &ends[start[v] as usize..start[v + 1] as usize] {
            let at = seen.iter().position(|e| e.0 == other).unwrap_or_else(|| {
                seen.push((other, 0, 0));
                seen.len() - 1
            });
            if up { seen[at].1 += 1 } else { seen[at].2 += 1 }
        }
        for &(_, fwd, bwd) in &seen {
            count(fwd, bwd);
        }
    }
    for &(fwd, bwd) in outside.values() {
        count(fwd, bwd);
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

    /// The edge counts the way they were first made: one map entry per edge.
    fn counted_in_a_map(mesh: &TriangleMesh) -> (usize, usize, usize) {
        let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::default();
        for t in &mesh.triangles {
            for (p, q) in edges_of(t) {
                let e = edges.entry((p.min(q), p.max(q))).or_default();
                if p < q { e.0 += 1 } else { e.1 += 1 }
            }
        }
        let (mut boundary, mut misoriented, mut non_manifold) = (0, 0, 0);
        for &(fwd, bwd) in edges.values() {
            match fwd + bwd {
                1 => boundary += 1,
                2 if fwd != 1 => misoriented += 1,
                2 => {}
                _ => non_manifold += 1,
            }
        }
        (boundary, misoriented, non_manifold)
    }

    proptest::proptest! {
        /// Meshes of a few vertices and many triangles (so edges are shared every way, some
        /// indices past the vertices): the per-vertex count finds what a map of edges finds.
        #[test]
        fn edge_counts_match_a_map_of_edges(
            vertices in 0usize..12,
            triangles in proptest::collection::vec(proptest::array::uniform3(0u32..14), 0..60),
        ) {
            let mesh = TriangleMesh {
                positions: (0..vertices).map(|k| DVec3::new(k as f64, (k * k) as f64, 1.0)).collect(),
                triangles,
            };
            let s = check(&mesh);
            proptest::prop_assert_eq!(
                (s.boundary_edges, s.misoriented_edges, s.non_manifold_edges),
                counted_in_a_map(&mesh)
            );
        }
    }

    #[test]
    fn a_closed_tetrahedron_is_watertight_and_a_flipped_face_is_not() {
        let positions = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let closed = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        let s = check(&TriangleMesh { positions: positions.clone(), triangles: closed.clone() });
        assert!(s.is_watertight(), "{s:?}");
        assert!((s.volume - 1.0 / 6.0).abs() < 1e-12, "{}", s.volume);
        let mut flipped = closed;
        flipped[3] = [0, 2, 3];
        let s = check(&TriangleMesh { positions, triangles: flipped });
        assert_eq!(s.misoriented_edges, 3, "{s:?}");
    }
}
