//! Long edges of the retained faces split where a region's boundary may cross them.
//!
//! The retained faces are each segment's `W` cut by the regions: the cut is linear along
//! `W`'s edges, one crossing per edge where the boundary's signed distance changes sign
//! between its ends. An edge longer than the kept skin between two pieces of a region is
//! wide runs from inside one piece to inside the other with both ends in: the band between
//! them is missed on `W`'s side, while the region's grid, whose cells are finer than `W`'s
//! facets, resolves it, and the two sides' loops no longer match (one retained loop faces
//! two of the region's). Splitting such edges first leaves the same surface (`W` is flat on
//! each facet) with vertices close enough to see the band.

use glam::DVec3;
use std::collections::HashMap;

use crate::tetra::TriangleMesh;

/// Most rounds of splitting (each halves the edges it splits).
pub const MOST_ROUNDS: usize = 6;

/// An edge looked at and not split, in a round's map of midpoints.
const NOT_SPLIT: u32 = u32::MAX;

/// Splits, at their midpoints, the edges of `mesh` longer than `longest` that the zero set
/// of `distance` may meet, in rounds until none is left (at most [`MOST_ROUNDS`]).
/// `distance` must change by at most the distance moved (as a signed distance to a union of
/// zones does), so an edge can meet its zero set only where its ends' distances add up to
/// no more than its length and its midpoint's is at most half of it: those are split. It is
/// evaluated at most once per end of an edge longer than `longest`, and once per edge that
/// passes the first test. Each triangle is split by the
/// pattern of its split edges, so the mesh stays conforming and keeps its orientation.
/// Returns the new vertices' parents in order (vertex `n + i` is the midpoint of
/// `parents[i]`, `n` the vertex count before; a parent may be a new vertex itself), for the
/// caller's attributes.
pub fn split_near(mesh: &mut TriangleMesh, longest: f64, distance: &dyn Fn(DVec3) -> f64) -> Vec<(u32, u32)> {
    let mut parents = Vec::new();
    if !(longest.is_finite() && longest > 0.0) {
        return parents;
    }
    // Each vertex's |distance|, asked only of the ends of long edges (at coarse cells few).
    let mut at: Vec<Option<f64>> = vec![None; mesh.positions.len()];
    // Every edge looked at: its midpoint's index, or NOT_SPLIT. Kept over the rounds, so
    // that an edge turned down is not asked again (an edge between two old vertices is
    // never made anew: every edge a split makes ends at a midpoint).
    let mut mids: HashMap<(u32, u32), u32> = HashMap::new();
    for _ in 0..MOST_ROUNDS {
        let before = parents.len();
        // Ends of the edges split this round: a triangle with none is left as it is unasked.
        let mut touched = vec![false; mesh.positions.len()];
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (Some(&pa), Some(&pb)) = (mesh.positions.get(a as usize), mesh.positions.get(b as usize)) else {
                    continue;
                };
                let length = pa.distance(pb);
                let long = length > longest;
                if !long {
                    continue;
                }
                let da = *at[a as usize].get_or_insert_with(|| distance(pa).abs());
                let db = *at[b as usize].get_or_insert_with(|| distance(pb).abs());
                // Most long edges fail here, before the map is asked; NaN distances split
                // nothing.
                let may_meet = da + db <= length;
                if !may_meet {
                    continue;
                }
                let key = (a.min(b), a.max(b));
                if mids.contains_key(&key) {
                    continue;
                }
                let m = 0.5 * (pa + pb);
                let dm = distance(m).abs();
                if dm <= 0.5 * length {
                    mids.insert(key, mesh.positions.len() as u32);
                    mesh.positions.push(m);
                    at.push(Some(dm));
                    parents.push(key);
                    touched[a as usize] = true;
                    touched[b as usize] = true;
                } else {
                    mids.insert(key, NOT_SPLIT);
                }
            }
        }
        if parents.len() == before {
            break;
        }
        let mid = |a: u32, b: u32| mids.get(&(a.min(b), a.max(b))).copied().filter(|&m| m != NOT_SPLIT);
        let mut out = Vec::with_capacity(mesh.triangles.len() * 2);
        for &[a, b, c] in &mesh.triangles {
            if ![a, b, c].iter().any(|&v| touched.get(v as usize).copied().unwrap_or(false)) {
                out.push([a, b, c]);
                continue;
            }
            match (mid(a, b), mid(b, c), mid(c, a)) {
                (None, None, None) => out.push([a, b, c]),
                (Some(m), None, None) => out.extend([[a, m, c], [m, b, c]]),
                (None, Some(m), None) => out.extend([[b, m, a], [m, c, a]]),
                (None, None, Some(m)) => out.extend([[c, m, b], [m, a, b]]),
                // Two split edges: the corner between them cut off, the quad left split
                // along a diagonal from the unsplit edge's far end.
                (Some(ab), Some(bc), None) => out.extend([[ab, b, bc], [a, ab, bc], [a, bc, c]]),
                (None, Some(bc), Some(ca)) => out.extend([[bc, c, ca], [b, bc, ca], [b, ca, a]]),
                (Some(ab), None, Some(ca)) => out.extend([[ca, a, ab], [c, ca, ab], [c, ab, b]]),
                (Some(ab), Some(bc), Some(ca)) => out.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]),
            }
        }
        mesh.triangles = out;
    }
    parents
}

#[cfg(test)]
mod tests {
    use super::split_near;
    use crate::check;
    use crate::tetra::TriangleMesh;
    use glam::DVec3;

    fn tetrahedron() -> TriangleMesh {
        TriangleMesh {
            positions: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(0.1, 0.0, 0.0),
                DVec3::new(0.0, 0.1, 0.0),
                DVec3::new(0.0, 0.0, 0.1),
            ],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    /// Edges a plane crosses are split down to the length asked, the others left as they
    /// are; the surface stays closed, oriented and of the same area and volume.
    #[test]
    fn edges_near_the_zero_set_are_split_and_the_surface_kept() {
        let mut m = tetrahedron();
        let volume = |m: &TriangleMesh| -> f64 {
            let p = |v: u32| m.positions[v as usize];
            m.triangles.iter().map(|t| p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0).sum()
        };
        let (area, before) = (m.area(), volume(&m));
        let plane = |p: DVec3| p.x - 0.05;
        let parents = split_near(&mut m, 0.02, &plane);
        assert!(!parents.is_empty());
        assert_eq!(m.positions.len(), 4 + parents.len());
        let stats = check(&m);
        assert!(stats.is_watertight() && stats.degenerate_triangles == 0, "{stats:?}");
        assert!((m.area() - area).abs() < 1e-12 && (volume(&m) - before).abs() < 1e-12);
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (m.positions[t[k] as usize], m.positions[t[(k + 1) % 3] as usize]);
                // Every edge the plane's zero set may meet is short now.
                if plane(a).abs() + plane(b).abs() <= a.distance(b) && plane(0.5 * (a + b)).abs() <= 0.5 * a.distance(b)
                {
                    assert!(a.distance(b) <= 0.02, "{a} {b}");
                }
            }
        }
        // Each new vertex is the midpoint of its parents.
        for (i, &(a, b)) in parents.iter().enumerate() {
            let mid = 0.5 * (m.positions[a as usize] + m.positions[b as usize]);
            assert!((m.positions[4 + i] - mid).length() < 1e-15);
        }
    }

    /// A zero set far from every edge, or a length no edge exceeds, splits nothing; a
    /// length that is not a number splits nothing either.
    #[test]
    fn far_or_short_edges_are_left_alone() {
        for (longest, offset) in [(0.02, 1.0), (0.5, 0.05), (f64::NAN, 0.05), (-1.0, 0.05)] {
            let mut m = tetrahedron();
            assert!(split_near(&mut m, longest, &|p: DVec3| p.x - offset).is_empty());
            assert_eq!(m, tetrahedron());
        }
    }
}
