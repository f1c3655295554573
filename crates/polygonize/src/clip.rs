//! Clipping a triangle mesh by a solid (given by an inside test), keeping one side, with the
//! cut's boundary loops; and zippering two nearby loops with a strip of triangles.

use crate::tetra::TriangleMesh;
use glam::DVec3;
use rustc_hash::FxHashMap as HashMap;
use std::collections::BTreeMap;

/// A mesh cut by a solid: the kept part and its new boundary loops (vertex indices, ordered
/// with the kept surface on the left, i.e. following the kept triangles' winding).
#[derive(Debug, Clone, Default)]
pub struct Clipped {
    /// Kept triangles; vertices index `positions`.
    pub mesh: TriangleMesh,
    /// For every vertex: the source vertex it copies, or the source edge it was cut from.
    pub origin: Vec<Origin>,
    /// Boundary loops created by the cut.
    pub loops: Vec<Vec<u32>>,
}

/// Where a clipped vertex comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Origin {
    /// A vertex of the source mesh.
    Vertex(u32),
    /// A point on source edge `(a, b)` at parameter `t` from `a`.
    Cut(u32, u32, f64),
}

/// The point where `inside` changes along `[a, b]` (`inside(a) != inside(b)`), as a
/// parameter from `a`, by bisection.
fn cut(a: DVec3, b: DVec3, inside: &dyn Fn(DVec3) -> bool) -> f64 {
    let ia = inside(a);
    let (mut lo, mut hi) = (0.0, 1.0);
    // 2⁻³² of an edge: far below anything a cell resolves.
    for _ in 0..32 {
        let m = 0.5 * (lo + hi);
        if inside(a.lerp(b, m)) == ia { lo = m } else { hi = m }
    }
    0.5 * (lo + hi)
}

/// The point where the signed `distance` (negative inside) changes sign along `[a, b]`, as a
/// parameter from `a`: regula falsi with the Illinois modification, bracketing all along.
fn cut_signed(a: DVec3, b: DVec3, distance: &dyn Fn(DVec3) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    let (mut flo, mut fhi) = (distance(a), distance(b));
    let inside_lo = flo < 0.0;
    let mut side = 0;
    for _ in 0..40 {
        let m =
            if (fhi - flo).abs() > 0.0 { (lo - flo * (hi - lo) / (fhi - flo)).clamp(lo, hi) } else { 0.5 * (lo + hi) };
        let fm = distance(a.lerp(b, m));
        if (fm < 0.0) == inside_lo {
            (lo, flo) = (m, fm);
            if side == -1 {
                fhi *= 0.5;
            }
            side = -1;
        } else {
            (hi, fhi) = (m, fm);
            if side == 1 {
                flo *= 0.5;
            }
            side = 1;
        }
        // (Regula falsi may keep one end of the bracket for good: the last point is the
        // answer, not the middle of the bracket.)
        if fm.abs() < 1e-12 {
            return m;
        }
        if hi - lo < 1e-9 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Keeps the part of `mesh` where `inside(p) == keep_inside`.
pub fn clip(mesh: &TriangleMesh, inside: &dyn Fn(DVec3) -> bool, keep_inside: bool) -> Clipped {
    clip_with(mesh, inside, &|a, b| cut(a, b, inside), keep_inside)
}

/// [`clip`] by a signed distance (negative inside; exact or not, but continuous), whose
/// sign change along an edge is found in a few steps instead of bisected.
pub fn clip_signed(mesh: &TriangleMesh, distance: &dyn Fn(DVec3) -> f64, keep_inside: bool) -> Clipped {
    clip_with(mesh, &|p| distance(p) < 0.0, &|a, b| cut_signed(a, b, distance), keep_inside)
}

/// [`clip_signed`] with the side of each vertex told by `inside`, which must say
/// `distance(p) < 0` (a quicker test: a union of zones can stop at the first that holds `p`);
/// `distance` then only places the cuts.
pub fn clip_signed_sided(
    mesh: &TriangleMesh,
    inside: &dyn Fn(DVec3) -> bool,
    distance: &dyn Fn(DVec3) -> f64,
    keep_inside: bool,
) -> Clipped {
    clip_with(mesh, inside, &|a, b| cut_signed(a, b, distance), keep_inside)
}

/// [`clip`] with the cut along an edge found by `cut`.
fn clip_with(
    mesh: &TriangleMesh,
    inside: &dyn Fn(DVec3) -> bool,
    cut: &dyn Fn(DVec3, DVec3) -> f64,
    keep_inside: bool,
) -> Clipped {
    let keep: Vec<bool> = mesh.positions.iter().map(|&p| inside(p) == keep_inside).collect();
    let mut out = Clipped::default();
    // Old vertex -> new (u32::MAX: not yet used).
    let mut vmap: Vec<u32> = vec![u32::MAX; mesh.positions.len()];
    let mut emap: HashMap<(u32, u32), u32> = HashMap::default();
    // Ordered, so the loops start at the same vertex every run (a hash map's order varies
    // from run to run, and so would the zippers built from the loops).
    let mut boundary: BTreeMap<u32, u32> = BTreeMap::new();
    let mut vertex = |out: &mut Clipped, v: u32| -> u32 {
        let slot = &mut vmap[v as usize];
        if *slot == u32::MAX {
            out.mesh.positions.push(mesh.positions[v as usize]);
            out.origin.push(Origin::Vertex(v));
            *slot = (out.mesh.positions.len() - 1) as u32;
        }
        *slot
    };
    let mut cut_vertex = |out: &mut Clipped, a: u32, b: u32| -> u32 {
        let key = (a.min(b), a.max(b));
        *emap.entry(key).or_insert_with(|| {
            let (p, q) = (mesh.positions[key.0 as usize], mesh.positions[key.1 as usize]);
            // Never on an end: a cut at a vertex makes a zero-area triangle (20 nm of a 2 cm
            // edge off the boundary is nothing).
            let t = cut(p, q).clamp(1e-6, 1.0 - 1e-6);
            out.mesh.positions.push(p.lerp(q, t));
            out.origin.push(Origin::Cut(key.0, key.1, t));
            (out.mesh.positions.len() - 1) as u32
        })
    };
    for tri in &mesh.triangles {
        let k = tri.map(|v| keep[v as usize]);
        if k.iter().all(|&x| x) {
            let t = tri.map(|v| vertex(&mut out, v));
            out.mesh.triangles.push(t);
            continue;
        }
        if k.iter().all(|&x| !x) {
            continue;
        }
        // Sutherland–Hodgman over the three edges; remember the chord (exit → entry).
        let mut poly: Vec<u32> = Vec::with_capacity(4);
        let mut exit = None;
        let mut entry = None;
        for e in 0..3 {
            let (a, b) = (tri[e], tri[(e + 1) % 3]);
            let (ka, kb) = (keep[a as usize], keep[b as usize]);
            if ka {
                poly.push(vertex(&mut out, a));
            }
            if ka != kb {
                let c = cut_vertex(&mut out, a, b);
                poly.push(c);
                if ka { exit = Some(c) } else { entry = Some(c) }
            }
        }
        for i in 1..poly.len().saturating_sub(1) {
            out.mesh.triangles.push([poly[0], poly[i], poly[i + 1]]);
        }
        if let (Some(x), Some(n)) = (exit, entry) {
            boundary.insert(x, n);
        }
    }
    // Chain the chords into loops.
    while let Some((&start, _)) = boundary.first_key_value() {
        let mut lp = vec![start];
        let mut cur = start;
        while let Some(next) = boundary.remove(&cur) {
            if next == start {
                break;
            }
            lp.push(next);
            cur = next;
        }
        if lp.len() >= 3 {
            out.loops.push(lp);
        }
    }
    out
}

/// Triangles joining loop `a` (its surface on the left) and loop `b` (the neighbouring
/// surface on the left, so it runs the other way along the seam), consistently oriented
/// with both. `pa` and `pb` give the loops' vertex positions.
pub fn zip(a: &[u32], pa: &dyn Fn(u32) -> DVec3, b: &[u32], pb: &dyn Fn(u32) -> DVec3) -> Vec<[Side; 3]> {
    zip_with_limit(a, pa, b, pb, MAX_ZIP_CELLS)
}

/// [`zip`], searching for the shortest strip only when the lattice has at most `max_cells`.
fn zip_with_limit(
    a: &[u32],
    pa: &dyn Fn(u32) -> DVec3,
    b: &[u32],
    pb: &dyn Fn(u32) -> DVec3,
    max_cells: usize,
) -> Vec<[Side; 3]> {
    let (na, nb) = (a.len(), b.len());
    if na == 0 || nb == 0 {
        return Vec::new();
    }
    // Run b the same way as a; start both at the closest pair of vertices, so the strip
    // begins where the seam is narrowest (and does not depend on where a loop happens to
    // begin).
    let rb: Vec<u32> = b.iter().rev().copied().collect();
    // (Each position looked up once: the searches below visit every pair.)
    let (qa, qrb): (Vec<DVec3>, Vec<DVec3>) = (a.iter().map(|&v| pa(v)).collect(), rb.iter().map(|&v| pb(v)).collect());
    // The first closest pair, as `min_by` finds it.
    let (mut a0, mut start, mut best) = (0, 0, f64::INFINITY);
    for (i, p) in qa.iter().enumerate() {
        for (j, q) in qrb.iter().enumerate() {
            let d = (*q - *p).length();
            if d.total_cmp(&best).is_lt() {
                (a0, start, best) = (i, j, d);
            }
        }
    }
    let bv = |j: usize| rb[(start + j) % nb];
    let av = |i: usize| a[(a0 + i) % na];
    // The strip's vertices' positions in its order, both ends included (i = 0..=na).
    let (sa, sb): (Vec<DVec3>, Vec<DVec3>) =
        ((0..=na).map(|i| qa[(a0 + i) % na]).collect(), (0..=nb).map(|j| qrb[(start + j) % nb]).collect());
    // The strip is a monotone path through the (i, j) lattice from (0, 0) to (na, nb); each
    // step adds one triangle and one diagonal. The path with the shortest diagonals in all
    // (dynamic programming, after Fuchs, Kedem and Uselton) cannot run around one whole loop
    // against a single vertex of the other, as a step-by-step greedy choice can where the
    // loops' vertices are spaced unevenly (which shares an edge among four triangles).
    let cells = (na + 1) * (nb + 1);
    let mut steps: Vec<bool> = Vec::with_capacity(na + nb); // true: advance along a
    if cells <= max_cells {
        let idx = |i: usize, j: usize| i * (nb + 1) + j;
        let mut cost = vec![f64::INFINITY; cells];
        let mut from_a = vec![false; cells];
        cost[0] = 0.0;
        // A path that takes all its steps along one loop at a single vertex of the other (a
        // whole loop fanned around one vertex) passes twice through the same pair of
        // vertices, whose edge then has four triangles. Possible where two small loops lie
        // offset from each other (the diagonals' sum can still be least); forbidden by
        // keeping the path's ends on their own halves of the lattice's borders: along
        // i = 0 it may go up to the middle of `b`, along i = na only from past it (and alike
        // for j), so no one vertex of one loop can see all the other's steps.
        let (mid_a, mid_b) = ((na.max(1) - 1) / 2, (nb.max(1) - 1) / 2);
        let allowed = |i: usize, j: usize| {
            na < 2
                || nb < 2
                || ((i != 0 || j <= mid_b)
                    && (i != na || j > mid_b)
                    && (j != 0 || i <= mid_a)
                    && (j != nb || i > mid_a))
        };
        // (Tiny loops may leave no such path: then any path.)
        for constrained in [true, false] {
            for i in 0..=na {
                for j in 0..=nb {
                    let k = idx(i, j);
                    if i == 0 && j == 0 {
                        continue;
                    }
                    (cost[k], from_a[k]) = (f64::INFINITY, false);
                    if constrained && !allowed(i, j) {
                        continue;
                    }
                    let d = (sa[i] - sb[j]).length();
                    let via_a = if i > 0 { cost[idx(i - 1, j)] + d } else { f64::INFINITY };
                    let via_b = if j > 0 { cost[idx(i, j - 1)] + d } else { f64::INFINITY };
                    if via_a <= via_b {
                        (cost[k], from_a[k]) = (via_a, true);
                    } else {
                        cost[k] = via_b;
                    }
                }
            }
            if cost[idx(na, nb)].is_finite() {
                break;
            }
        }
        let (mut i, mut j) = (na, nb);
        while i > 0 || j > 0 {
            let along_a = from_a[idx(i, j)];
            steps.push(along_a);
            if along_a { i -= 1 } else { j -= 1 }
        }
        steps.reverse();
    } else {
        let (mut i, mut j) = (0, 0);
        while i < na || j < nb {
            let adv_a = if i >= na {
                false
            } else if j >= nb {
                true
            } else {
                (sa[i + 1] - sb[j]).length() <= (sb[j + 1] - sa[i]).length()
            };
            steps.push(adv_a);
            if adv_a { i += 1 } else { j += 1 }
        }
    }
    let (mut i, mut j) = (0, 0);
    let mut tris = Vec::with_capacity(na + nb);
    for adv_a in steps {
        if adv_a {
            tris.push([Side::A(av(i + 1)), Side::A(av(i)), Side::B(bv(j))]);
            i += 1;
        } else {
            tris.push([Side::B(bv(j)), Side::B(bv(j + 1)), Side::A(av(i))]);
            j += 1;
        }
    }
    tris
}

/// Largest lattice the zipper searches for the shortest strip (loops of about 2000 × 2000
/// vertices); beyond it, the strip is built step by step.
const MAX_ZIP_CELLS: usize = 4_000_000;

/// A zipper vertex: from loop `a` or loop `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// A vertex of the first loop's mesh.
    A(u32),
    /// A vertex of the second loop's mesh.
    B(u32),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two rings of `n` and `m` points around the y axis, a little apart.
    fn rings(n: usize, m: usize) -> (Vec<DVec3>, Vec<DVec3>) {
        let ring = |k: usize, y: f64, r: f64, phase: f64| {
            (0..k)
                .map(|i| {
                    let a = phase + std::f64::consts::TAU * i as f64 / k as f64;
                    DVec3::new(r * a.cos(), y, r * a.sin())
                })
                .collect::<Vec<_>>()
        };
        (ring(n, 0.0, 1.0, 0.0), ring(m, 0.05, 1.02, 0.3))
    }

    /// Every edge of a zipped seam — the strip's and both loops' (each also used once by its
    /// own surface) — is shared by exactly two triangles.
    fn seam_is_manifold(a: &[u32], b: &[u32], tris: &[[Side; 3]]) -> bool {
        let key = |s: Side| match s {
            Side::A(v) => (0u8, v),
            Side::B(v) => (1u8, v),
        };
        type End = (u8, u32);
        let mut uses: HashMap<(End, End), usize> = HashMap::default();
        let mut add = |x: (u8, u32), y: (u8, u32)| *uses.entry((x.min(y), x.max(y))).or_default() += 1;
        for t in tris {
            for k in 0..3 {
                add(key(t[k]), key(t[(k + 1) % 3]));
            }
        }
        for (l, side) in [(a, 0u8), (b, 1u8)] {
            for k in 0..l.len() {
                add((side, l[k]), (side, l[(k + 1) % l.len()]));
            }
        }
        uses.values().all(|&n| n == 2)
    }

    #[test]
    fn a_zipper_never_fans_a_whole_loop_around_one_vertex() {
        // A seated participant's cut loop where a region boundary grazed a fold (four of its
        // five vertices within 0.1 mm) against the region mesh's loop: the shortest strip ran
        // all of the small loop's steps against one vertex of the other, and one of its edges
        // got four triangles.
        let pa = [
            DVec3::new(-0.6806957552983595, 0.6308409301579708, 0.08044429811997272),
            DVec3::new(-0.6806552159530197, 0.6307944483130735, 0.0805590922744423),
            DVec3::new(-0.675929554555162, 0.6255309596151452, 0.07876800721382306),
            DVec3::new(-0.6807590570756015, 0.6307645748828721, 0.08036016321593181),
            DVec3::new(-0.6807098038087284, 0.6308352553626095, 0.08041842835457365),
        ];
        let pb = [
            DVec3::new(-0.6819876533017565, 0.6258762402349181, 0.07761575002949807),
            DVec3::new(-0.6814189072564923, 0.6258021986531472, 0.07729808625276471),
            DVec3::new(-0.681283702263314, 0.6268822573276778, 0.0817380689540534),
            DVec3::new(-0.6813423109290561, 0.6269588536551141, 0.0815661075505203),
            DVec3::new(-0.6814189072564923, 0.6270566979447003, 0.08134281275320684),
            DVec3::new(-0.6832113719708293, 0.6268822573276778, 0.07769106255429999),
            DVec3::new(-0.6823858370359097, 0.6259153275482604, 0.07770771664853801),
        ];
        let (a, b): (Vec<u32>, Vec<u32>) = ((0..5).collect(), (0..7).collect());
        let tris = zip(&a, &|i| pa[i as usize], &b, &|i| pb[i as usize]);
        assert_eq!(tris.len(), 12);
        assert!(seam_is_manifold(&a, &b, &tris), "an edge is not shared by exactly two triangles");
        // And loops too small for the constraint still zip.
        for (n, m) in [(2, 2), (2, 5), (1, 4)] {
            let ring = |k: usize, r: f64| -> Vec<DVec3> {
                (0..k).map(|i| DVec3::new(r * (i as f64).cos(), 0.0, r * (i as f64).sin())).collect()
            };
            let (qa, qb) = (ring(n, 1.0), ring(m, 1.1));
            let (a, b): (Vec<u32>, Vec<u32>) = ((0..n as u32).collect(), (0..m as u32).collect());
            assert_eq!(zip(&a, &|i| qa[i as usize], &b, &|i| qb[i as usize]).len(), n + m);
        }
    }

    #[test]
    fn a_zipper_takes_the_shortest_strip_and_stays_manifold() {
        // A finely sampled ring against one whose points bunch on one side (as a cut loop of
        // large triangles does against a marching-cubes loop). (The seated CesiumMan's shin
        // once got a greedy strip that shared an edge among four triangles; the shortest
        // strip closed it in one attempt.)
        for (n, m, bunch) in [(91, 62, 0.9), (60, 7, 0.97), (40, 12, 0.8), (120, 30, 0.95)] {
            let pa: Vec<DVec3> = (0..n)
                .map(|i| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    DVec3::new(t.cos(), 0.0, t.sin())
                })
                .collect();
            let pb: Vec<DVec3> = (0..m)
                .map(|j| {
                    // Most points in a short arc, the rest spread over the remainder.
                    let u = j as f64 / m as f64;
                    let t = if u < bunch { 0.6 * u / bunch } else { 0.6 + (u - bunch) / (1.0 - bunch) * 5.68 };
                    DVec3::new(1.03 * t.cos(), 0.02, 1.03 * t.sin())
                })
                .collect();
            let a: Vec<u32> = (0..n as u32).collect();
            let b: Vec<u32> = (0..m as u32).rev().collect();
            let tris = zip(&a, &|i| pa[i as usize], &b, &|i| pb[i as usize]);
            assert_eq!(tris.len(), n + m);
            assert!(
                seam_is_manifold(&a, &b, &tris),
                "{n} × {m} points: an edge is not shared by exactly two triangles"
            );
            // The shortest strip: its A–B edges are no longer in all than a greedy walk's from
            // the same start (here computed by MAX_ZIP_CELLS' fallback, forced).
            let length = |tris: &[[Side; 3]]| -> f64 {
                let p = |s: Side| match s {
                    Side::A(v) => pa[v as usize],
                    Side::B(v) => pb[v as usize],
                };
                tris.iter()
                    .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
                    .filter(|(x, y)| matches!((x, y), (Side::A(_), Side::B(_)) | (Side::B(_), Side::A(_))))
                    .map(|(x, y)| (p(x) - p(y)).length())
                    .sum()
            };
            let greedy = zip_with_limit(&a, &|i| pa[i as usize], &b, &|i| pb[i as usize], 0);
            assert!(
                length(&tris) <= length(&greedy) + 1e-9,
                "{n} × {m}: {} > greedy {}",
                length(&tris),
                length(&greedy)
            );
        }
    }

    #[test]
    fn a_zipper_does_not_depend_on_where_its_loops_begin() {
        let (pa, pb) = rings(13, 9);
        let a: Vec<u32> = (0..13).collect();
        // b runs the other way along the seam.
        let b: Vec<u32> = (0..9).rev().collect();
        let key = |tris: Vec<[Side; 3]>| {
            let mut t: Vec<_> = tris.into_iter().map(|t| format!("{t:?}")).collect();
            t.sort();
            t
        };
        let at = |v: &[DVec3], i: u32| v[i as usize];
        let first = key(zip(&a, &|i| at(&pa, i), &b, &|i| at(&pb, i)));
        assert_eq!(first.len(), 13 + 9, "one triangle per loop edge");
        for shift in 1..13 {
            let mut rotated = a.clone();
            rotated.rotate_left(shift);
            let mut rb = b.clone();
            rb.rotate_left(shift % 9);
            assert_eq!(key(zip(&rotated, &|i| at(&pa, i), &rb, &|i| at(&pb, i))), first, "shift {shift}");
        }
    }
}
