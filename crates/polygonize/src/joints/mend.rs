//! Mending a seamed mesh: grazing slivers dropped or capped, flat triangles flipped or
//! collapsed.

use crate::check::degenerate;
use crate::tetra::TriangleMesh;
use glam::DVec3;
use vistel_field::Aabb;

/// Most triangles a grazing sliver may have.
const SLIVER_TRIANGLES: usize = 400;
/// Most vertices of a grazing hole that is capped whatever its size.
pub(super) const SMALL_HOLE: usize = 12;
/// A hole with more vertices is capped when it spans less than this many cells (its bounding
/// box's diagonal): a boundary grazing the surface along a fold cuts many short edges there.
pub(super) const SMALL_HOLE_CELLS: f64 = 1.5;

/// Passes of [`flip_flat_triangles`] (a flip can leave a flat neighbour of its own).
const FLAT_PASSES: usize = 4;

/// Whether triangle `t` of `m` has no area (a corner past the vertices: no).
fn flat_triangle(m: &TriangleMesh, t: usize) -> bool {
    let [a, b, c] = m.triangles[t].map(|v| m.positions.get(v as usize).copied().unwrap_or(DVec3::NAN));
    degenerate(a, b, c)
}

/// Keeps the triangles `keep` says yes to, by index.
fn retain_by_index(triangles: &mut Vec<[u32; 3]>, keep: impl Fn(usize) -> bool) {
    let mut k = 0;
    triangles.retain(|_| {
        k += 1;
        keep(k - 1)
    });
}

/// The zipper's flat triangles mended: flipped where they can be
/// ([`flip_flat_triangles`]), the rest collapsed by an edge of at most `max_edge`
/// ([`collapse_flat_triangles`]). A mesh without one costs one pass over its triangles.
pub(super) fn mend_flat_triangles(mesh: &mut TriangleMesh, max_edge: f64) {
    if flip_flat_triangles(mesh) {
        collapse_flat_triangles(mesh, max_edge);
    }
}

/// Removes the zipper's flat triangles: where a retained loop and the region's loop run
/// along one straight line (a flat facet of `W` cut by a flat face of a box, the region's
/// surface just as flat there), a vertex of one loop can fall exactly on an edge of the
/// other, and the strip's triangle over that edge has no area. Such a triangle `(p, q, m)`,
/// `m` on its longest edge `pq`, is flipped with its neighbour `(q, p, r)` across that edge
/// into `(p, r, m)` and `(r, q, m)`: the neighbour split at `m`, the same surface, closed
/// and oriented as before. A mesh without a flat triangle (nearly every one) is left as it
/// is after one pass over its triangles. Returns whether flat triangles may be left.
pub(super) fn flip_flat_triangles(mesh: &mut TriangleMesh) -> bool {
    let at = |p: &[DVec3], v: u32| p.get(v as usize).copied().unwrap_or(DVec3::NAN);
    for _ in 0..FLAT_PASSES {
        let flats: Vec<usize> = (0..mesh.triangles.len()).filter(|&t| flat_triangle(mesh, t)).collect();
        if flats.is_empty() {
            return false;
        }
        let p = &mesh.positions;
        // Directed edge → triangle, over the whole mesh (only when something is flat).
        let mut by_edge: rustc_hash::FxHashMap<(u32, u32), usize> = rustc_hash::FxHashMap::default();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                by_edge.insert((tri[k], tri[(k + 1) % 3]), t);
            }
        }
        let mut touched = vec![false; mesh.triangles.len()];
        let mut flipped = 0;
        for t in flats {
            if touched[t] {
                continue;
            }
            let tri = mesh.triangles[t];
            // The longest edge p → q, m opposite it.
            let k = (0..3)
                .max_by(|&i, &j| {
                    let len = |i: usize| at(p, tri[i]).distance_squared(at(p, tri[(i + 1) % 3]));
                    len(i).total_cmp(&len(j))
                })
                .unwrap_or(0);
            let (pv, qv, mv) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            let Some(&n) = by_edge.get(&(qv, pv)) else { continue };
            if n == t || touched[n] {
                continue;
            }
            let other = mesh.triangles[n];
            let Some(rv) = other.iter().copied().find(|&v| v != pv && v != qv) else { continue };
            let (pp, qp, mp, rp) = (at(p, pv), at(p, qv), at(p, mv), at(p, rv));
            // m strictly inside pq, and the two halves with area (else leave it).
            let s = (mp - pp).dot(qp - pp) / (qp - pp).length_squared().max(1e-300);
            if rv == mv || !(0.0 < s && s < 1.0) || degenerate(pp, rp, mp) || degenerate(rp, qp, mp) {
                continue;
            }
            mesh.triangles[t] = [pv, rv, mv];
            mesh.triangles[n] = [rv, qv, mv];
            touched[t] = true;
            touched[n] = true;
            flipped += 1;
        }
        if flipped == 0 {
            return true;
        }
    }
    true
}

/// The longest edge of a flat triangle [`collapse_flat_triangles`] collapses, in cells.
pub(super) const FLAT_COLLAPSE_CELLS: f64 = 0.5;

/// The flat triangles a flip cannot mend: where the two loops and the faces beside them all
/// run along one line (CesiumMan's flat chest cut by a box face), the neighbour across the
/// long edge is flat too, and so would both halves be. Such a triangle goes with one of its
/// edges (the shortest first, at most `max_edge` long): the edge's first vertex moves onto
/// the other — along the line, on the surface — and the two triangles on the edge go.
/// Made only where the mesh stays a closed, oriented 2-manifold (the two vertices share
/// exactly the neighbours opposite their edge) and no triangle the move changes turns
/// over or loses its area. The vertex that moved is left unused. A mesh without a flat
/// triangle is left as it is after one pass over its triangles.
pub(super) fn collapse_flat_triangles(mesh: &mut TriangleMesh, max_edge: f64) {
    for _ in 0..FLAT_PASSES {
        let flats: Vec<usize> = (0..mesh.triangles.len()).filter(|&t| flat_triangle(mesh, t)).collect();
        if flats.is_empty() {
            return;
        }
        let mut fans = triangles_by_vertex(mesh);
        let mut alive = vec![true; mesh.triangles.len()];
        let mut collapsed = 0;
        for t in flats {
            if !alive[t] || !flat_triangle(mesh, t) {
                continue;
            }
            let tri = mesh.triangles[t];
            let len = |m: &TriangleMesh, (a, b): (u32, u32)| m.positions[a as usize].distance(m.positions[b as usize]);
            let mut edges: Vec<(u32, u32)> = (0..3).map(|k| (tri[k], tri[(k + 1) % 3])).collect();
            edges.sort_by(|&x, &y| len(mesh, x).total_cmp(&len(mesh, y)));
            for (a, b) in edges {
                if len(mesh, (a, b)) > max_edge {
                    break;
                }
                if collapse_onto(mesh, &mut fans, &mut alive, a, b) || collapse_onto(mesh, &mut fans, &mut alive, b, a)
                {
                    collapsed += 1;
                    break;
                }
            }
        }
        retain_by_index(&mut mesh.triangles, |t| alive[t]);
        if collapsed == 0 {
            return;
        }
    }
}

/// Moves vertex `a` onto `b` (see [`collapse_flat_triangles`]) when that keeps the mesh
/// closed, manifold, oriented and without new flat triangles; `fans` (vertex → triangles,
/// dead ones included) and `alive` follow. Returns whether it did.
fn collapse_onto(mesh: &mut TriangleMesh, fans: &mut [Vec<u32>], alive: &mut [bool], a: u32, b: u32) -> bool {
    let live = |fans: &[Vec<u32>], alive: &[bool], v: u32| -> Vec<u32> {
        fans.get(v as usize).map_or_else(Vec::new, |f| f.iter().copied().filter(|&t| alive[t as usize]).collect())
    };
    let (fa, fb) = (live(fans, alive, a), live(fans, alive, b));
    let shared: Vec<u32> = fa.iter().copied().filter(|t| mesh.triangles[*t as usize].contains(&b)).collect();
    if shared.len() != 2 {
        return false;
    }
    // Link condition: a's and b's neighbours in common are the two opposite the edge.
    let ring = |fan: &[u32], v: u32| -> Vec<u32> {
        let mut r: Vec<u32> = fan.iter().flat_map(|&t| mesh.triangles[t as usize]).filter(|&x| x != v).collect();
        r.sort_unstable();
        r.dedup();
        r
    };
    let (ra, rb) = (ring(&fa, a), ring(&fb, b));
    let common = ra.iter().filter(|x| rb.binary_search(x).is_ok() && **x != a && **x != b).count();
    if common != 2 {
        return false;
    }
    let pos = |v: u32| mesh.positions[v as usize];
    let moved: Vec<u32> = fa.iter().copied().filter(|t| !shared.contains(t)).collect();
    for &t in &moved {
        let tri = mesh.triangles[t as usize];
        let before = tri.map(pos);
        let after = tri.map(|v| if v == a { pos(b) } else { pos(v) });
        let (n0, n1) =
            ((before[1] - before[0]).cross(before[2] - before[0]), (after[1] - after[0]).cross(after[2] - after[0]));
        if degenerate(after[0], after[1], after[2])
            || (!degenerate(before[0], before[1], before[2]) && n0.dot(n1) <= 0.0)
        {
            return false;
        }
    }
    for &t in &shared {
        alive[t as usize] = false;
    }
    for &t in &moved {
        for v in mesh.triangles[t as usize].iter_mut() {
            if *v == a {
                *v = b;
            }
        }
        if let Some(f) = fans.get_mut(b as usize) {
            f.push(t);
        }
    }
    true
}

/// Per vertex of `mesh`, the triangles that use it (an index past the vertices is skipped).
fn triangles_by_vertex(mesh: &TriangleMesh) -> Vec<Vec<u32>> {
    let mut by_vertex: Vec<Vec<u32>> = vec![Vec::new(); mesh.positions.len()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for &v in tri {
            if let Some(list) = by_vertex.get_mut(v as usize) {
                list.push(t as u32);
            }
        }
    }
    by_vertex
}

/// Removes the connected components that contain the loops in `loops` when they are small,
/// caps small holes in large ones (few vertices, or spanning less than `small` metres);
/// returns how many loops could be neither.
pub(super) fn drop_slivers(mesh: &mut TriangleMesh, loops: &[Vec<u32>], small: f64) -> usize {
    if loops.is_empty() {
        return 0;
    }
    let by_vertex = triangles_by_vertex(mesh);
    let mut remove = vec![false; mesh.triangles.len()];
    let mut failures = 0;
    let mut caps = Vec::new();
    let mut done = std::collections::HashSet::new();
    for lp in loops {
        let mut key = lp.clone();
        key.sort_unstable();
        if !done.insert(key) {
            continue;
        }
        let Some(&seed) = lp.first() else { continue };
        let mut seen = std::collections::HashSet::new();
        let mut stack: Vec<u32> = by_vertex.get(seed as usize).cloned().unwrap_or_default();
        while let Some(t) = stack.pop() {
            if seen.len() > SLIVER_TRIANGLES || !seen.insert(t) {
                continue;
            }
            for &v in &mesh.triangles[t as usize] {
                stack.extend(by_vertex[v as usize].iter().copied().filter(|n| !seen.contains(n)));
            }
        }
        let span = || {
            let pts = lp.iter().map(|&v| mesh.positions[v as usize]);
            Aabb::from_points(pts).diagonal()
        };
        if seen.len() > SLIVER_TRIANGLES && (lp.len() <= SMALL_HOLE || span() < small) {
            // A sub-cell hole where the boundary grazes the surface: cap it (opposite winding
            // to the kept surface around it).
            for i in 1..lp.len() - 1 {
                caps.push([lp[0], lp[i + 1], lp[i]]);
            }
        } else if seen.len() > SLIVER_TRIANGLES {
            failures += 1;
        } else {
            seen.into_iter().for_each(|t| remove[t as usize] = true);
        }
    }
    retain_by_index(&mut mesh.triangles, |t| !remove[t]);
    mesh.triangles.extend(caps);
    failures
}
