//! Short-edge collapse: fewer triangles to draw for the same surface.
//!
//! Marching tetrahedra (see [`crate::tetra`]) cuts a grid edge wherever the surface crosses
//! it, so a surface passing near a grid point leaves slivers and tiny triangles: at a 2 cm
//! cell a quarter of a seated body's edges are shorter than 5 mm and half its triangles cover
//! less than a tenth of a cell. A software rasterizer pays per triangle, visible or not.
//!
//! Each edge shorter than a limit collapses onto one of its two endpoints, shortest first.
//! The survivor keeps its position, normal and colour, so every remaining vertex is one the
//! polygonizer placed on the surface; only the triangles between them are new. A collapse
//! is made only where it keeps the mesh a closed, oriented 2-manifold: both endpoints have a
//! single closed fan of triangles, the two share exactly the two neighbours opposite their
//! edge (the link condition), and no triangle moved by it turns by more than
//! [`MAX_TURN_COS`] or loses its area. Vertices with an open or pinched fan (a seam that did
//! not close) are left alone, so an open mesh stays as open as it was.
//!
//! Used on the meeting's zippered skins ([`for_display`]: the short edges marching cubes
//! leaves where the surface passes near a grid point — [`crate::DrawnSurfaces`] — and the
//! slivers the region cuts and the zipper make; [`crate::polygonize_regions_batch_for_display`]
//! does the same before the region vertices are shaded, so that the ones it removes never
//! are), and once per layout on each segment's `W` (`Retained::display`). The collapse runs
//! on refined vertices, where its tolerance means what it says. A large mesh is collapsed in
//! two halves side by side.

use crate::ShadedMesh;
use crate::check::closest_on_triangle;
use crate::tetra::TriangleMesh;
use glam::DVec3;

/// A triangle a collapse moves may turn by at most this much (the cosine of 60°).
pub const MAX_TURN_COS: f64 = 0.5;

/// The share of the polygonization cell below which an edge is collapsed by default (1 cm at
/// a 2 cm cell): removes about three fifths of a seated body's triangles, its volume changes
/// by a quarter of a percent (`crates/polygonize/tests/simplify.rs`).
pub const DEFAULT_SHARE: f64 = 0.5;

/// Passes over the short edges (the second reaches the edges the first one's collapses made;
/// a third finds little).
const PASSES: usize = 2;

/// Length classes the candidate edges are sorted into.
const BUCKETS: usize = 16;

/// What [`collapse_short_edges`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Simplified {
    /// Triangles before.
    pub triangles_before: usize,
    /// Triangles after.
    pub triangles_after: usize,
    /// Edges collapsed.
    pub collapses: usize,
}

/// Vertex → triangles, as offsets into one list.
struct Fans {
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl Fans {
    fn new(vertices: usize, tris: &[[u32; 3]], alive: &[bool]) -> Fans {
        let mut count = vec![0u32; vertices + 1];
        for (t, _) in tris.iter().zip(alive).filter(|(_, a)| **a) {
            for &v in t {
                count[v as usize + 1] += 1;
            }
        }
        for i in 0..vertices {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut list = vec![0u32; count[vertices] as usize];
        for (k, (t, _)) in tris.iter().zip(alive).enumerate().filter(|(_, (_, a))| **a) {
            for &v in t {
                list[fill[v as usize] as usize] = k as u32;
                fill[v as usize] += 1;
            }
        }
        Fans { start: count, tris: list }
    }

    fn of(&self, v: u32) -> &[u32] {
        &self.tris[self.start[v as usize] as usize..self.start[v as usize + 1] as usize]
    }
}

/// The vertices after and before `v` in triangle `t` (counter-clockwise).
fn around(t: &[u32; 3], v: u32) -> Option<(u32, u32)> {
    if t[0] == v {
        Some((t[1], t[2]))
    } else if t[1] == v {
        Some((t[2], t[0]))
    } else if t[2] == v {
        Some((t[0], t[1]))
    } else {
        None
    }
}

/// `v`'s neighbours in `pairs` (per triangle of `fan`: the vertices after and before `v`),
/// and whether they form one closed fan (each neighbour met once as the next and once as the
/// previous vertex, all in one cycle: `v` is an interior vertex of a 2-manifold). `known`
/// skips the walk for a vertex already found closed.
fn closed_fan(v: u32, fan: &[u32], tris: &[[u32; 3]], pairs: &mut Vec<(u32, u32)>, known: bool) -> bool {
    pairs.clear();
    for &t in fan {
        if let Some(pair) = around(&tris[t as usize], v) {
            pairs.push(pair);
        }
    }
    if known {
        return true;
    }
    if fan.len() < 3 || pairs.len() != fan.len() {
        return false;
    }
    // Walk next → the triangle whose previous vertex it is; a single cycle visits them all.
    let first = pairs[0].0;
    let mut at = first;
    for step in 1..=pairs.len() {
        // The one pair whose previous vertex is `at` (none, or two, is no closed fan).
        let mut next = None;
        for q in pairs.iter() {
            if q.1 == at {
                if next.is_some() {
                    return false;
                }
                next = Some(q.0);
            }
        }
        let Some(n) = next else { return false };
        at = n;
        if at == first {
            return step == pairs.len();
        }
    }
    false
}

/// Whether moving `from` onto `to` keeps every triangle of `from`'s fan that does not hold
/// `to` facing within [`MAX_TURN_COS`] of where it faced, with area, and passes within
/// `tolerance` of where `from` was (a point of the surface the mesh no longer holds).
fn collapse_allowed(from: u32, to: u32, fan: &[u32], tris: &[[u32; 3]], p: &[DVec3], tolerance: f64) -> bool {
    let x = p[from as usize];
    let target = p[to as usize];
    let mut near = false;
    for &t in fan {
        let t = &tris[t as usize];
        if t.contains(&to) {
            continue;
        }
        // The triangle turned to start at `from` (the same orientation): (x, b, c) before,
        // (target, b, c) after.
        let (b, c) = if t[0] == from {
            (t[1], t[2])
        } else if t[1] == from {
            (t[2], t[0])
        } else {
            (t[0], t[1])
        };
        let (b, c) = (p[b as usize], p[c as usize]);
        let old = (b - x).cross(c - x);
        let (e1, e2) = (b - target, c - target);
        let new = e1.cross(e2);
        let scale = e1.length_squared().max(e2.length_squared());
        let len2 = new.length_squared();
        // Turned by less than the limit, with area: cos > MAX_TURN_COS, compared squared (no
        // roots).
        let d = new.dot(old);
        if !(len2 > 1e-18 * scale * scale
            && d > 0.0
            && d * d > MAX_TURN_COS * MAX_TURN_COS * len2 * old.length_squared())
        {
            return false;
        }
        // The distance to the triangle is at least that to its plane: most triangles are
        // ruled out (or the vertex is already near enough) without the full test.
        if !near {
            let h = (x - target).dot(new);
            near =
                h * h <= tolerance * tolerance * len2 && closest_on_triangle(x, target, b, c).distance(x) <= tolerance;
        }
    }
    near
}

/// The result of a collapse on indexed triangles: the triangles left, in the new vertex
/// numbering, and the old index of each new vertex (the vertices still used, in order of
/// first use).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Collapsed {
    /// Triangles, in the new numbering.
    pub triangles: Vec<[u32; 3]>,
    /// Per new vertex, its index before.
    pub kept: Vec<u32>,
    /// What was done.
    pub stats: Simplified,
}

impl Collapsed {
    /// `values` (one per old vertex) for the vertices kept.
    pub fn pick<T: Copy>(&self, values: &[T]) -> Vec<T> {
        self.kept.iter().map(|&v| values[v as usize]).collect()
    }
}

/// Collapses `m`'s edges shorter than `max_edge` (see the module notes) where the surface
/// after passes within `tolerance` of the vertex it removes; returns the mesh (unused
/// vertices dropped) and what was done. A mesh whose attributes do not match its vertices is
/// returned as it is.
pub fn collapse_short_edges(m: &ShadedMesh, max_edge: f64, tolerance: f64) -> (ShadedMesh, Simplified) {
    let (out, stats, _) = collapse_keeping(m, max_edge, tolerance);
    (out, stats)
}

/// [`collapse_short_edges`], and the old index of each vertex kept (none when the mesh is
/// returned as it is).
fn collapse_keeping(m: &ShadedMesh, max_edge: f64, tolerance: f64) -> (ShadedMesh, Simplified, Option<Vec<u32>>) {
    let p = &m.mesh.positions;
    if m.normals.len() != p.len() || m.colors.len() != p.len() {
        let n = m.mesh.triangles.len();
        return (m.clone(), Simplified { triangles_before: n, triangles_after: n, collapses: 0 }, None);
    }
    let c = collapse(p, &m.mesh.triangles, max_edge, tolerance);
    let (positions, normals, colors) = (c.pick(p), c.pick(&m.normals), c.pick(&m.colors));
    let out = ShadedMesh {
        name: m.name.clone(),
        mesh: TriangleMesh { positions, triangles: c.triangles },
        normals,
        colors,
        cells: m.cells,
    };
    (out, c.stats, Some(c.kept))
}

/// The collapse itself on `positions` and `triangles` (see the module notes): what is left,
/// and which vertices. Triangles indexing past `positions`, or a limit that is not positive,
/// leave the mesh as it is.
pub fn collapse(p: &[DVec3], triangles: &[[u32; 3]], max_edge: f64, tolerance: f64) -> Collapsed {
    let tris = triangles.to_vec();
    let before = tris.len();
    let valid = tris.iter().all(|t| t.iter().all(|&v| (v as usize) < p.len()));
    if !valid || max_edge.is_nan() || max_edge <= 0.0 || tolerance.is_nan() || tolerance < 0.0 {
        return Collapsed {
            triangles: tris,
            kept: (0..p.len() as u32).collect(),
            stats: Simplified { triangles_before: before, triangles_after: before, collapses: 0 },
        };
    }
    let (live, collapses) = if tris.len() >= 2 * SPLIT_TRIANGLES {
        split_and_collapse(p, tris, max_edge, tolerance)
    } else {
        collapse_part(p, tris, max_edge, tolerance)
    };
    // Keep the live triangles and the vertices they use, in their order.
    let mut remap = vec![u32::MAX; p.len()];
    let mut kept = Vec::with_capacity(p.len());
    let triangles: Vec<[u32; 3]> = live
        .iter()
        .map(|t| {
            t.map(|v| {
                if remap[v as usize] == u32::MAX {
                    remap[v as usize] = kept.len() as u32;
                    kept.push(v);
                }
                remap[v as usize]
            })
        })
        .collect();
    let stats = Simplified { triangles_before: before, triangles_after: triangles.len(), collapses };
    Collapsed { triangles, kept, stats }
}

/// Meshes of at least twice this many triangles are collapsed in two halves side by side.
const SPLIT_TRIANGLES: usize = 4000;

/// Every this many triangles one gives its corners to the median a split is made at.
const MEDIAN_SAMPLE: usize = 8;

/// Collapses the two halves of a mesh on either side of the median vertex along its longest
/// extent side by side (a participant's skin is one large object, and one core would idle).
/// The triangles crossing the middle are kept as they are: their vertices' fans are open in
/// either half, so no collapse touches them, and the halves join up unchanged.
fn split_and_collapse(p: &[DVec3], tris: Vec<[u32; 3]>, max_edge: f64, tolerance: f64) -> (Vec<[u32; 3]>, usize) {
    let (lo, hi) = tris
        .iter()
        .flatten()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &v| (lo.min(p[v as usize]), hi.max(p[v as usize])));
    let axis = (hi - lo).max_position();
    // The median of a sample (every eighth triangle's corners) splits the mesh evenly enough,
    // for a fraction of the work of the exact one.
    let mut along: Vec<f64> = tris.iter().step_by(MEDIAN_SAMPLE).flatten().map(|&v| p[v as usize][axis]).collect();
    let mid = along.len() / 2;
    let middle = *along.select_nth_unstable_by(mid, f64::total_cmp).1;
    let side = |t: &[u32; 3]| t.map(|v| p[v as usize][axis] < middle);
    let half = tris.len() / 2 + 1;
    let (mut low, mut high, mut across) = (Vec::with_capacity(half), Vec::with_capacity(half), Vec::new());
    for t in tris {
        match side(&t) {
            [true, true, true] => low.push(t),
            [false, false, false] => high.push(t),
            _ => across.push(t),
        }
    }
    let ((mut a, ca), (b, cb)) =
        rayon::join(|| collapse_part(p, low, max_edge, tolerance), || collapse_part(p, high, max_edge, tolerance));
    a.extend(b);
    a.extend(across);
    (a, ca + cb)
}

/// The collapses on one set of triangles (all of them, or one half): the triangles left, in
/// the old numbering, and how many collapses were made.
fn collapse_part(p: &[DVec3], mut tris: Vec<[u32; 3]>, max_edge: f64, tolerance: f64) -> (Vec<[u32; 3]>, usize) {
    let mut alive = vec![true; tris.len()];
    let mut dead = vec![false; p.len()];
    let mut collapses = 0;
    // A pass walks the short edges shortest first. A collapse leaves its ring's fan lists
    // valid (their triangles are read afresh; o1 and o2 lost one, which the `alive` filter
    // skips) except the survivor's, which gets a list of its own; the edges it makes with its
    // new neighbours wait for the next pass.
    for _ in 0..PASSES {
        let fans = Fans::new(p.len(), &tris, &alive);
        // Shortest first, to a sixteenth of the limit (a bucket sort: a full sort of the
        // candidates would cost as much as the collapses).
        let mut buckets: Vec<Vec<(u32, u32)>> = vec![Vec::new(); BUCKETS];
        let (max2, per_bucket) = (max_edge * max_edge, BUCKETS as f64 / max_edge);
        for (t, _) in tris.iter().zip(&alive).filter(|(_, a)| **a) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a > b {
                    continue;
                }
                let d2 = p[a as usize].distance_squared(p[b as usize]);
                if d2 < max2 {
                    buckets[((d2.sqrt() * per_bucket) as usize).min(BUCKETS - 1)].push((a, b));
                }
            }
        }
        let edges: Vec<(u32, u32)> = buckets.concat();
        // Per vertex, this pass: 0 not looked at, 1 a closed fan, 2 not (a valid collapse
        // keeps every fan around it closed).
        let mut fan_state = vec![0u8; p.len()];
        // Survivors' fans, rewritten: `own[v]` is where `v`'s list starts in `lists` (its
        // length first), appended to as collapses go (one arena: no allocation per collapse).
        let mut own = vec![u32::MAX; p.len()];
        let mut lists: Vec<u32> = Vec::new();
        let mut made = 0;
        // Scratch lists, reused: an edge's test allocates nothing.
        let (mut pa, mut pb) = (Vec::new(), Vec::new());
        let (mut fa, mut fb) = (Vec::new(), Vec::new());
        for &(a, b) in &edges {
            if dead[a as usize] || dead[b as usize] || fan_state[a as usize] == 2 || fan_state[b as usize] == 2 {
                continue;
            }
            // Also skips an edge a collapse removed (its endpoints no longer share a triangle).
            let fan_of = |v: u32, out: &mut Vec<u32>| {
                let listed = match own[v as usize] {
                    u32::MAX => fans.of(v),
                    k => &lists[k as usize + 1..][..lists[k as usize] as usize],
                };
                out.clear();
                for &t in listed {
                    if alive[t as usize] {
                        out.push(t);
                    }
                }
            };
            fan_of(a, &mut fa);
            fan_of(b, &mut fb);
            let mut closed = |v: u32, fan: &[u32], pairs: &mut Vec<(u32, u32)>| {
                let ok = closed_fan(v, fan, &tris, pairs, fan_state[v as usize] == 1);
                fan_state[v as usize] = if ok { 1 } else { 2 };
                ok
            };
            if !closed(a, &fa, &mut pa) || !closed(b, &fb, &mut pb) {
                continue;
            }
            // The edge's two opposite vertices: before b in a's fan, and after it.
            let o1 = pa.iter().find(|q| q.0 == b).map(|q| q.1);
            let o2 = pa.iter().find(|q| q.1 == b).map(|q| q.0);
            let (Some(o1), Some(o2)) = (o1, o2) else { continue };
            // Link condition: a and b share no neighbour but o1 and o2 (their rings are the
            // fans' next vertices, each once), and the survivor keeps three neighbours or
            // more (no closed tetrahedron flattens).
            let mut common = 0;
            for x in pa.iter() {
                if pb.iter().any(|y| y.0 == x.0) {
                    common += 1;
                }
            }
            if common != 2 || o1 == o2 || pa.len() + pb.len() < 7 {
                continue;
            }
            // Which endpoint survives: the first collapse allowed.
            let (from, to) = if collapse_allowed(b, a, &fb, &tris, p, tolerance) {
                (b, a)
            } else if collapse_allowed(a, b, &fa, &tris, p, tolerance) {
                (a, b)
            } else {
                continue;
            };
            let moved = if from == b { &fb } else { &fa };
            for &t in moved {
                let t = t as usize;
                if tris[t].contains(&to) {
                    alive[t] = false;
                } else {
                    for v in tris[t].iter_mut().filter(|v| **v == from) {
                        *v = to;
                    }
                }
            }
            // The survivor's fan: both lists' live triangles (disjoint but for the two
            // removed).
            let start = lists.len();
            lists.push(0);
            lists.extend(fa.iter().chain(&fb).copied().filter(|&t| alive[t as usize]));
            lists[start] = (lists.len() - start - 1) as u32;
            own[to as usize] = start as u32;
            dead[from as usize] = true;
            made += 1;
        }
        collapses += made;
        if made * 50 < edges.len().max(1) {
            break;
        }
    }
    let live = tris.iter().zip(&alive).filter(|(_, a)| **a).map(|(t, _)| *t).collect();
    (live, collapses)
}

/// The objects of a polygonized participant made ready to draw: each one of at least
/// [`MIN_TRIANGLES`] triangles has its edges shorter than `share` of `cell` collapsed (small
/// objects, the eyes at a 2 cm cell, keep their few triangles). See [`collapse_short_edges`].
pub fn for_display(objects: &[ShadedMesh], cell: f64, share: f64) -> Vec<ShadedMesh> {
    objects.iter().map(|m| shown(m, cell, share).0).collect()
}

/// One object of [`for_display`], and the old index of each vertex it kept (none when it is
/// drawn as it is).
fn shown(m: &ShadedMesh, cell: f64, share: f64) -> (ShadedMesh, Option<Vec<u32>>) {
    if m.mesh.triangles.len() >= MIN_TRIANGLES {
        let (out, _, kept) = collapse_keeping(m, share * cell, TOLERANCE * cell);
        (out, kept)
    } else {
        (m.clone(), None)
    }
}

/// [`for_display`] of one object whose vertices `pending` are not shaded yet: collapsed as
/// `for_display` collapses it (the collapse reads positions only), then each of those
/// vertices it kept shaded by `shade` — the same mesh as `for_display` of the shaded object,
/// without shading the vertices the collapse removes.
pub(crate) fn display_shaded(
    m: &ShadedMesh,
    pending: &[u32],
    cell: f64,
    share: f64,
    shade: &(dyn Fn(DVec3) -> crate::Shading + Sync),
) -> ShadedMesh {
    let (mut out, kept) = shown(m, cell, share);
    // The pending vertices in the kept mesh's numbering.
    let listed: Vec<u32> = match kept {
        Some(kept) => {
            let mut todo = vec![false; m.mesh.positions.len()];
            for &v in pending {
                if let Some(t) = todo.get_mut(v as usize) {
                    *t = true;
                }
            }
            (0..kept.len() as u32).filter(|&k| todo[kept[k as usize] as usize]).collect()
        }
        None => pending.to_vec(),
    };
    crate::shade_listed(&mut out, &listed, shade);
    out
}

/// How far from a removed vertex the surface may pass after its collapse, as a share of the
/// cell (0.5 mm at a 2 cm cell).
pub const TOLERANCE: f64 = 0.025;

/// Objects with fewer triangles are drawn as polygonized (see [`for_display`]).
pub const MIN_TRIANGLES: usize = 500;
