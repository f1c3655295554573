//! Marching cubes whose every face is decided by its own four corners: the surfaces made to
//! be drawn.
//!
//! Marching tetrahedra ([`crate::tetra`]) cuts seven edges per grid point (three axes, three
//! face diagonals, a body diagonal): about three times the vertices marching cubes puts on
//! the three axis edges alone, most of them slivers the short-edge collapse then has to
//! remove. Marching cubes has ambiguous cases, and resolved case by case from a table they
//! can leave holes between cells; here no table is written by hand. Each cell's surface is
//! built from its faces: on each face, the edges whose ends differ in sign are joined in
//! pairs so that every inside corner is cut off by a segment of its own (on a face whose
//! corners alternate, the two inside corners stay apart). A face's segments depend only on
//! its own four corners, so the two cells sharing it draw the same segments, run the
//! opposite way; each crossed edge meets exactly two segments of its cell, so they close
//! into loops, and each loop is triangulated with no chord along a face (the neighbour could
//! draw the same chord). The result is a closed, consistently
//! oriented 2-manifold wherever the surface stays inside the grid — the guarantee marching
//! tetrahedra gives, with every vertex on an axis edge that marching tetrahedra cuts too.

use crate::tetra::{CORNER, Grid};
use std::sync::OnceLock;

/// Per sign case (bit `c` set: corner `c` inside), the triangles as pairs of corners (the
/// edge each vertex lies on, inside corner first), counter-clockwise seen from outside.
type Table = Vec<Vec<[(u8, u8); 3]>>;

/// The table, built once.
pub(crate) fn table() -> &'static Table {
    static TABLE: OnceLock<Table> = OnceLock::new();
    TABLE.get_or_init(|| (0..256).map(|case| case_triangles(case as u8)).collect())
}

/// The triangles of sign case `case` (bit `c` set: corner `c` inside, corners numbered
/// `x + 2y + 4z`), each as three (inside corner, outside corner) edges, counter-clockwise
/// seen from outside: the table the GPU's marching cubes reads (`shaders/extract.wgsl`),
/// the one the CPU uses.
pub fn case_triangles_of(case: u8) -> &'static [[(u8, u8); 3]] {
    &table()[case as usize]
}

/// The four corners of each face, counter-clockwise seen from outside the cell.
fn faces() -> [[u8; 4]; 6] {
    let mut out = [[0u8; 4]; 6];
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            let corner = |a: usize, b: usize| -> u8 {
                let mut off = [0usize; 3];
                off[axis] = side;
                off[u] = a;
                off[v] = b;
                (off[0] + 2 * off[1] + 4 * off[2]) as u8
            };
            // (u, v) = (0,0), (1,0), (1,1), (0,1) turns counter-clockwise seen from +axis
            // (u × v = axis); seen from −axis the other way round.
            let ring = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
            out[axis * 2 + side] = if side == 1 { ring } else { [ring[0], ring[3], ring[2], ring[1]] };
        }
    }
    out
}

/// The triangles of one sign case (see [`table`]).
fn case_triangles(case: u8) -> Vec<[(u8, u8); 3]> {
    let inside = |c: u8| case >> c & 1 == 1;
    // A crossed edge as (inside corner, outside corner).
    let crossing = |a: u8, b: u8| if inside(a) { (a, b) } else { (b, a) };
    // Segment start → end, per face: each edge crossed going from an inside corner to an
    // outside one (counter-clockwise) starts a segment that ends at the nearest edge before
    // it crossed the other way, which cuts off the inside corners between them alone.
    let mut next: Vec<((u8, u8), (u8, u8))> = Vec::new();
    for f in faces() {
        for k in 0..4 {
            let (a, b) = (f[k], f[(k + 1) % 4]);
            if !inside(a) || inside(b) {
                continue;
            }
            for back in 1..4 {
                let m = (k + 4 - back) % 4;
                let (c, d) = (f[m], f[(m + 1) % 4]);
                if !inside(c) && inside(d) {
                    next.push((crossing(a, b), crossing(c, d)));
                    break;
                }
            }
        }
    }
    // Every crossed edge starts one segment and ends one: follow them into loops.
    let mut triangles = Vec::new();
    let mut used = vec![false; next.len()];
    for s in 0..next.len() {
        if used[s] {
            continue;
        }
        let mut lp = vec![next[s].0];
        let mut at = s;
        loop {
            used[at] = true;
            let end = next[at].1;
            if end == lp[0] {
                break;
            }
            lp.push(end);
            match (0..next.len()).find(|&t| !used[t] && next[t].0 == end) {
                Some(t) => at = t,
                None => break,
            }
        }
        // The loop runs clockwise seen from outside the surface: its triangles go the other
        // way. No triangle may join two of its vertices that lie on one face of the cell
        // unless a segment of that face does: the neighbour could draw the same chord.
        let chord =
            |a: usize, b: usize| (a + 1) % lp.len() == b || (b + 1) % lp.len() == a || !on_one_face(lp[a], lp[b]);
        let mut tris = Vec::new();
        if triangulate(0, lp.len() - 1, &chord, &mut tris) {
            triangles.extend(tris.into_iter().map(|[a, b, c]| [lp[a], lp[c], lp[b]]));
        }
    }
    triangles
}

/// Whether two cell edges lie on one face of the cell.
fn on_one_face((a, b): (u8, u8), (c, d): (u8, u8)) -> bool {
    (0..3).any(|axis| {
        let bit = 1u8 << axis;
        let side = a & bit;
        [b, c, d].iter().all(|&x| x & bit == side)
    })
}

/// Triangles over the polygon `i..=j` of a loop (indices into it, in its order) whose
/// chords `chord` allows, appended to `out`; false when there are none.
fn triangulate(i: usize, j: usize, chord: &impl Fn(usize, usize) -> bool, out: &mut Vec<[usize; 3]>) -> bool {
    if j <= i + 1 {
        return true;
    }
    let mark = out.len();
    for k in i + 1..j {
        if chord(i, k) && chord(k, j) {
            if triangulate(i, k, chord, out) && triangulate(k, j, chord, out) {
                out.push([i, k, j]);
                return true;
            }
            out.truncate(mark);
        }
    }
    false
}

/// Appends the triangles of cell `(i, j, k)` of `grid` as edge keys (grid point pairs,
/// inside first), oriented with normals pointing outside. `state(p)` says whether grid point
/// `p` is inside (`None`: not sampled; the cell is skipped).
pub(crate) fn cell_triangles(
    grid: &Grid,
    [i, j, k]: [usize; 3],
    state: &impl Fn(usize) -> Option<bool>,
    out: &mut Vec<[(usize, usize); 3]>,
) {
    let idx: [usize; 8] = CORNER.map(|c| grid.index(i + c[0], j + c[1], k + c[2]));
    let mut case = 0usize;
    for (c, &p) in idx.iter().enumerate() {
        let Some(s) = state(p) else { return };
        case |= (s as usize) << c;
    }
    if case == 0 || case == 255 {
        return;
    }
    for t in &table()[case] {
        out.push(t.map(|(a, b)| (idx[a as usize], idx[b as usize])));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_closes_and_every_face_is_drawn_alike_from_both_sides() {
        let t = table();
        assert!(t[0].is_empty() && t[255].is_empty());
        for case in 1..255u8 {
            let tris = &t[case as usize];
            assert!(!tris.is_empty(), "case {case:08b}");
            // Every vertex on an edge from an inside corner to an outside one.
            for tri in tris {
                for &(a, b) in tri {
                    assert!(case >> a & 1 == 1 && case >> b & 1 == 0, "case {case:08b}");
                    assert_eq!((a ^ b).count_ones(), 1, "case {case:08b}: not an axis edge");
                }
            }
            // Inside the cell each triangle edge is met twice, once each way; the edges on
            // the cell's faces (both ends on one face) once, to be met by the neighbour.
            let mut count = std::collections::HashMap::new();
            for tri in tris {
                for e in 0..3 {
                    *count.entry((tri[e], tri[(e + 1) % 3])).or_insert(0) += 1;
                }
            }
            for (&(p, q), &n) in &count {
                assert_eq!(n, 1, "case {case:08b}: edge met {n} times one way");
                let back = count.get(&(q, p)).copied().unwrap_or(0);
                // A chord inside the cell never joins two vertices on one face.
                assert!(back == 0 || !on_one_face(p, q), "case {case:08b}: a chord along a face");
                let on_face = (0..3).any(|axis| {
                    let side = |(a, b): (u8, u8)| (a >> axis & 1, b >> axis & 1);
                    let (sp, sq) = (side(p), side(q));
                    sp.0 == sp.1 && sq.0 == sq.1 && sp.0 == sq.0
                });
                assert!(back == 1 || on_face, "case {case:08b}: an open edge inside the cell");
            }
        }
        // The face rule: the segments a face gets depend on its corners alone, so the cell on
        // the other side draws each one the other way.
        for case in 0..=255u8 {
            for axis in 0..3 {
                // The neighbour across the +axis face: its −axis face holds the same points.
                let bit = 1u8 << axis;
                let mut other = 0u8;
                for c in 0..8u8 {
                    if c & bit != 0 && case >> c & 1 == 1 {
                        other |= 1 << (c & !bit);
                    }
                }
                // The cell's open edges (met one way only) on that face.
                let segments = |case: u8, side: u8| -> Vec<((u8, u8), (u8, u8))> {
                    let edges: Vec<_> = t[case as usize]
                        .iter()
                        .flat_map(|tri| (0..3).map(move |e| (tri[e], tri[(e + 1) % 3])))
                        .collect();
                    let on = |x: (u8, u8)| x.0 & bit == side * bit && x.1 & bit == side * bit;
                    edges.iter().copied().filter(|&(p, q)| on(p) && on(q) && !edges.contains(&(q, p))).collect()
                };
                let mine: Vec<_> = segments(case, 1).into_iter().map(|(p, q)| (strip(p, bit), strip(q, bit))).collect();
                let theirs: Vec<_> = segments(other, 0).into_iter().map(|(p, q)| (q, p)).collect();
                let (mut a, mut b) = (mine, theirs);
                a.sort_unstable();
                b.sort_unstable();
                assert_eq!(a, b, "case {case:08b}, axis {axis}");
            }
        }
    }

    /// An edge on the +axis face named by the corners of the −axis face it meets.
    fn strip((a, b): (u8, u8), bit: u8) -> (u8, u8) {
        (a & !bit, b & !bit)
    }
}
