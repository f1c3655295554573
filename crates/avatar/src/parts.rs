//! Cutting a skin into per-bone parts that the field core accepts: each part closed (its
//! cuts capped) and star-shaped from its blend centres, or repaired until it is.

use glam::{DMat3, DVec3};
use std::collections::HashMap;
use vistel_field::{Attributes, FieldError, TriMesh, shapes};

/// A mesh cut along its label boundaries.
#[derive(Debug, Clone)]
pub struct LabelledMesh {
    /// Vertices (the input's, then one per cut edge and one per three-label triangle).
    pub positions: Vec<DVec3>,
    /// Attributes per vertex, interpolated on the cuts.
    pub attributes: Vec<Attributes>,
    /// Triangles, orientation kept.
    pub triangles: Vec<[u32; 3]>,
    /// The label of each triangle.
    pub labels: Vec<usize>,
}

/// Cuts every triangle whose corners carry different labels along the line where the two
/// labels' weights are equal (`weight(v, label)`), so each part's cut is a smooth loop on
/// the weight boundary instead of a zig-zag along mesh edges. Cut vertices are shared by the
/// parts on both sides.
pub fn split_by_labels(
    positions: &[DVec3],
    attributes: &[Attributes],
    triangles: &[[u32; 3]],
    label: &[usize],
    weight: impl Fn(u32, usize) -> f64,
) -> LabelledMesh {
    let mut out = LabelledMesh {
        positions: positions.to_vec(),
        attributes: attributes.to_vec(),
        triangles: Vec::with_capacity(triangles.len() * 2),
        labels: Vec::with_capacity(triangles.len() * 2),
    };
    let mut cut: HashMap<(u32, u32), u32> = HashMap::new();
    let mut edge_point = |out: &mut LabelledMesh, u: u32, v: u32| -> u32 {
        let key = (u.min(v), u.max(v));
        if let Some(&i) = cut.get(&key) {
            return i;
        }
        let (a, b) = key;
        let (la, lb) = (label[a as usize], label[b as usize]);
        let da = weight(a, la) - weight(a, lb);
        let db = weight(b, la) - weight(b, lb);
        let t = if da - db > 1e-9 { (da / (da - db)).clamp(0.1, 0.9) } else { 0.5 };
        let p = positions[a as usize].lerp(positions[b as usize], t);
        let attr = Attributes::barycentric(
            &attributes[a as usize],
            &attributes[b as usize],
            &attributes[a as usize],
            [1.0 - t, t, 0.0],
        );
        out.positions.push(p);
        out.attributes.push(attr);
        let i = (out.positions.len() - 1) as u32;
        cut.insert(key, i);
        i
    };
    for &t in triangles {
        let l = t.map(|v| label[v as usize]);
        if l[0] == l[1] && l[1] == l[2] {
            out.triangles.push(t);
            out.labels.push(l[0]);
        } else if l[0] != l[1] && l[1] != l[2] && l[2] != l[0] {
            let m =
                [edge_point(&mut out, t[0], t[1]), edge_point(&mut out, t[1], t[2]), edge_point(&mut out, t[2], t[0])];
            let g = m.iter().map(|&i| out.positions[i as usize]).sum::<DVec3>() / 3.0;
            let [a0, a1, a2] = m.map(|i| out.attributes[i as usize]);
            let ga = Attributes::barycentric(&a0, &a1, &a2, [1.0 / 3.0; 3]);
            out.positions.push(g);
            out.attributes.push(ga);
            let g = (out.positions.len() - 1) as u32;
            // Corner k keeps the quad between its two cut points and the centre.
            for k in 0..3 {
                let (before, after) = (m[(k + 2) % 3], m[k]);
                out.triangles.push([t[k], after, g]);
                out.triangles.push([t[k], g, before]);
                out.labels.extend([l[k], l[k]]);
            }
        } else {
            // Two labels: rotate so corner 0 is the odd one out.
            let k = (0..3).find(|&k| l[(k + 1) % 3] == l[(k + 2) % 3]).expect("two labels");
            let (v0, v1, v2) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let m01 = edge_point(&mut out, v0, v1);
            let m02 = edge_point(&mut out, v0, v2);
            out.triangles.extend([[v0, m01, m02], [m01, v1, v2], [m01, v2, m02]]);
            out.labels.extend([l[k], l[(k + 1) % 3], l[(k + 1) % 3]]);
        }
    }
    out
}

/// Moves every connected island of a bone's triangles except its largest to the neighbouring
/// bone it shares most edges with, until each bone's triangles are one piece (or nothing
/// changes). Stray triangles weighted to another joint would otherwise become tiny closed
/// parts that are neither useful nor star-shaped. Returns how many triangles moved.
pub fn merge_islands(triangles: &[[u32; 3]], owner: &mut [usize]) -> usize {
    let mut edge_tris: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            edge_tris.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let neighbours = |t: usize| -> Vec<usize> {
        let tri = triangles[t];
        (0..3)
            .flat_map(|k| {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                edge_tris[&(a.min(b), a.max(b))].iter().copied().filter(move |&o| o != t)
            })
            .collect()
    };
    let mut moved = 0;
    for _ in 0..16 {
        // Components of same-owner triangles.
        let mut comp = vec![usize::MAX; triangles.len()];
        let mut comps: Vec<(usize, Vec<usize>)> = Vec::new();
        for s in 0..triangles.len() {
            if comp[s] != usize::MAX {
                continue;
            }
            let id = comps.len();
            let mut members = vec![s];
            comp[s] = id;
            let mut i = 0;
            while i < members.len() {
                for n in neighbours(members[i]) {
                    if comp[n] == usize::MAX && owner[n] == owner[s] {
                        comp[n] = id;
                        members.push(n);
                    }
                }
                i += 1;
            }
            comps.push((owner[s], members));
        }
        let mut largest: HashMap<usize, usize> = HashMap::new();
        for (id, (o, m)) in comps.iter().enumerate() {
            let e = largest.entry(*o).or_insert(id);
            if comps[*e].1.len() < m.len() {
                *e = id;
            }
        }
        let mut changed = false;
        for (id, (o, members)) in comps.iter().enumerate() {
            if largest[o] == id {
                continue;
            }
            let mut votes: HashMap<usize, usize> = HashMap::new();
            for &t in members {
                for n in neighbours(t) {
                    if owner[n] != *o {
                        *votes.entry(owner[n]).or_default() += 1;
                    }
                }
            }
            if let Some((&to, _)) = votes.iter().max_by_key(|(b, v)| (**v, std::cmp::Reverse(**b))) {
                for &t in members {
                    owner[t] = to;
                }
                moved += members.len();
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    moved
}

/// Height of a cap's apex over its cut, relative to the cut's mean radius.
const CAP_RISE: f64 = 0.5;

/// A part's triangles made into a closed mesh: its own vertices, plus one fan per boundary
/// loop around an apex just outside the loop's centroid. Returns the mesh, the number of cap
/// triangles and each cut loop's vertex positions.
pub fn close(
    name: &str,
    positions: &[DVec3],
    attributes: &[Attributes],
    triangles: &[[u32; 3]],
) -> Result<(TriMesh, usize, Vec<Vec<DVec3>>), FieldError> {
    let mut local: HashMap<u32, u32> = HashMap::new();
    let mut pos = Vec::new();
    let mut attr = Vec::new();
    let mut tris: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| {
            t.map(|v| {
                *local.entry(v).or_insert_with(|| {
                    pos.push(positions[v as usize]);
                    attr.push(attributes[v as usize]);
                    (pos.len() - 1) as u32
                })
            })
        })
        .collect();
    // Boundary half-edges: those whose reverse is not in the part.
    let mut half: HashMap<(u32, u32), usize> = HashMap::new();
    for t in &tris {
        for k in 0..3 {
            *half.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut boundary: Vec<(u32, u32)> = half.keys().copied().filter(|&(a, b)| !half.contains_key(&(b, a))).collect();
    boundary.sort_unstable();
    for &(a, b) in &boundary {
        next.entry(a).or_default().push(b);
    }
    let mut caps = 0;
    let mut used: HashMap<(u32, u32), bool> = boundary.iter().map(|&e| (e, false)).collect();
    let mut loops: Vec<Vec<(u32, u32)>> = Vec::new();
    for &(a0, b0) in &boundary {
        if used[&(a0, b0)] {
            continue;
        }
        // Walk a closed path of boundary half-edges, splitting off a simple loop whenever
        // the path comes back to a vertex it already passed (a pinched boundary): each loop
        // gets its own cap vertex, so no cap edge is shared by more than two triangles.
        let mut stack: Vec<(u32, u32)> = vec![(a0, b0)];
        let mut at_index: HashMap<u32, usize> = HashMap::from([(a0, 0)]);
        used.insert((a0, b0), true);
        let mut at = b0;
        loop {
            if let Some(k) = at_index.get(&at).copied() {
                let lp: Vec<(u32, u32)> = stack.drain(k..).collect();
                for (a, _) in &lp {
                    at_index.remove(a);
                }
                loops.push(lp);
                if stack.is_empty() {
                    break;
                }
            }
            let Some(&n) = next.get(&at).and_then(|v| v.iter().find(|&&n| !used[&(at, n)])) else {
                break;
            };
            used.insert((at, n), true);
            at_index.insert(at, stack.len());
            stack.push((at, n));
            at = n;
        }
    }
    let mut cuts = Vec::with_capacity(loops.len());
    for lp in loops {
        cuts.push(lp.iter().map(|&(a, _)| pos[a as usize]).collect());
        let n = lp.len() as f64;
        let centroid = lp.iter().map(|&(a, _)| pos[a as usize]).sum::<DVec3>() / n;
        // The cap's area vector (outward) and size: the apex is raised a little outwards, so
        // a jagged cut still gives a cap that faces away from the part's inside.
        let area: DVec3 =
            lp.iter().map(|&(a, b)| (pos[a as usize] - centroid).cross(pos[b as usize] - centroid) * -0.5).sum();
        let radius = lp.iter().map(|&(a, _)| (pos[a as usize] - centroid).length()).sum::<f64>() / n;
        let c = centroid + area.normalize_or_zero() * (CAP_RISE * radius);
        let mut ca = Attributes { weights: [0.0; 4], ..attr[lp[0].0 as usize] };
        let (mut uv, mut color) = (glam::DVec2::ZERO, glam::DVec4::ZERO);
        for &(a, _) in &lp {
            uv += attr[a as usize].uv;
            color += attr[a as usize].color;
        }
        ca.uv = uv / n;
        ca.color = color / n;
        pos.push(c);
        attr.push(ca);
        let ci = (pos.len() - 1) as u32;
        for &(a, b) in &lp {
            tris.push([b, a, ci]);
            caps += 1;
        }
    }
    Ok((TriMesh::with_attributes(name, pos, tris, attr)?, caps, cuts))
}

/// Splits every edge longer than `max_edge` at its midpoint (each triangle into 2, 3 or 4,
/// both sides of an edge alike, so the mesh stays conforming) until none is longer. The
/// surface is unchanged; its triangles become small enough that a region boundary crossing
/// them is resolved (a triangle spanning two joint regions would join their seams).
pub fn refine(mesh: &TriMesh, max_edge: f64) -> Result<TriMesh, FieldError> {
    let mut pos = mesh.positions().to_vec();
    let mut attr = mesh.attributes().to_vec();
    let mut tris = mesh.triangles().to_vec();
    for _ in 0..12 {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &tris {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if (pos[a as usize] - pos[b as usize]).length() > max_edge {
                    mid.entry((a.min(b), a.max(b))).or_insert(u32::MAX);
                }
            }
        }
        if mid.is_empty() {
            break;
        }
        for ((a, b), m) in mid.iter_mut() {
            pos.push(0.5 * (pos[*a as usize] + pos[*b as usize]));
            attr.push(Attributes::barycentric(
                &attr[*a as usize],
                &attr[*b as usize],
                &attr[*a as usize],
                [0.5, 0.5, 0.0],
            ));
            *m = (pos.len() - 1) as u32;
        }
        let split = |a: u32, b: u32| mid.get(&(a.min(b), a.max(b))).copied();
        let mut next = Vec::with_capacity(tris.len() * 2);
        for &t in &tris {
            let m = [split(t[0], t[1]), split(t[1], t[2]), split(t[2], t[0])];
            match m.iter().filter(|x| x.is_some()).count() {
                0 => next.push(t),
                3 => {
                    let [ab, bc, ca] = m.map(|x| x.expect("marked"));
                    next.extend([[t[0], ab, ca], [ab, t[1], bc], [ca, bc, t[2]], [ab, bc, ca]]);
                }
                n => {
                    // Rotate so the first marked edge runs from corner 0 to corner 1 and, with
                    // two marks, the second from 1 to 2.
                    let r = (0..3)
                        .find(|&r| m[r].is_some() && (n == 1 || m[(r + 1) % 3].is_some()))
                        .expect("a marked edge");
                    let (a, b, c) = (t[r], t[(r + 1) % 3], t[(r + 2) % 3]);
                    let ab = m[r].expect("marked");
                    if n == 1 {
                        next.extend([[a, ab, c], [ab, b, c]]);
                    } else {
                        let bc = m[(r + 1) % 3].expect("marked");
                        next.extend([[ab, b, bc], [a, ab, bc], [a, bc, c]]);
                    }
                }
            }
        }
        tris = next;
    }
    TriMesh::with_attributes(mesh.name(), pos, tris, attr)
}

/// Finds a point from which `mesh` is star-shaped, starting from `start`: cyclic projection
/// onto the half-spaces behind every face plane (the kernel is their intersection). `None`
/// when the projections do not settle inside the kernel.
pub fn kernel_point(mesh: &TriMesh, start: DVec3) -> Option<DVec3> {
    let scale = mesh.bounds().diagonal();
    let margin = 1e-4 * scale;
    let planes: Vec<(DVec3, f64)> = (0..mesh.triangles().len())
        .filter_map(|t| {
            let n = mesh.face_normal(t).normalize_or_zero();
            (n != DVec3::ZERO).then(|| (n, n.dot(mesh.corners(t)[0])))
        })
        .collect();
    let mut c = start;
    for _ in 0..400 {
        // Over-project (to twice the margin) so the sweeps settle in finitely many steps.
        let mut violated = false;
        for &(n, d) in &planes {
            let s = n.dot(c) - d + margin;
            if s > 0.0 {
                c -= n * (s + margin);
                violated = true;
            }
        }
        if !violated {
            return mesh.check_star_shaped(c, 0).is_ok().then_some(c);
        }
    }
    None
}

/// A star-shaped stand-in for a part that has no kernel: from `centre`, each direction of a
/// subdivided icosahedron is pushed out to the part's farthest surface crossing along that
/// ray (the part's concavities are filled), and takes the attributes there. `stretch` (with
/// a positive determinant) spreads the directions like the part's shape, so a long limb gets
/// its vertices along its length rather than bunched at its ends.
pub fn radial_repair(mesh: &TriMesh, centre: DVec3, subdivisions: u32, stretch: DMat3) -> Result<TriMesh, FieldError> {
    let (dirs, tris) = shapes::icosphere_topology(subdivisions);
    let stretch = if stretch.is_finite() && stretch.determinant() > 1e-12 { stretch } else { DMat3::IDENTITY };
    let dirs: Vec<DVec3> = dirs.into_iter().map(|d| (stretch * d).normalize()).collect();
    let mut pos = Vec::with_capacity(dirs.len());
    let mut attr = Vec::with_capacity(dirs.len());
    let fallback = mesh.bounds().diagonal() * 1e-3;
    for d in dirs {
        let mut best: Option<(f64, usize, [f64; 3])> = None;
        for t in 0..mesh.triangles().len() {
            if let Some((s, w)) = ray_triangle(centre, d, mesh.corners(t))
                && best.is_none_or(|(b, _, _)| s > b)
            {
                best = Some((s, t, w));
            }
        }
        match best {
            Some((s, t, w)) => {
                pos.push(centre + d * s.max(fallback));
                attr.push(mesh.attributes_at(t, w));
            }
            None => {
                pos.push(centre + d * fallback);
                attr.push(mesh.attributes()[0]);
            }
        }
    }
    TriMesh::with_attributes(mesh.name(), pos, tris, attr)
}

/// Ray `o + s·d` (s > 0) against a triangle: distance and barycentric weights.
fn ray_triangle(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> Option<(f64, [f64; 3])> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return None;
    }
    let inv = 1.0 / det;
    let t = o - a;
    let u = t.dot(p) * inv;
    if !(-1e-9..=1.0 + 1e-9).contains(&u) {
        return None;
    }
    let q = t.cross(e1);
    let v = d.dot(q) * inv;
    if v < -1e-9 || u + v > 1.0 + 1e-9 {
        return None;
    }
    let s = e2.dot(q) * inv;
    (s > 0.0).then_some((s, [1.0 - u - v, u, v]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let p: Vec<DVec3> =
            (0..8).map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64)).collect();
        let t = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        (p, t)
    }

    #[test]
    fn an_open_box_is_capped_closed_and_star_shaped() {
        let (p, t) = cube();
        let attrs = vec![Attributes::default(); p.len()];
        // Drop the top face (y = 1): one square hole.
        let open: Vec<[u32; 3]> = t.iter().copied().filter(|tri| !tri.iter().all(|&v| (v >> 1) & 1 == 1)).collect();
        let (mesh, caps, cuts) = close("box", &p, &attrs, &open).expect("closes");
        assert_eq!(cuts.len(), 1);
        assert_eq!(cuts[0].len(), 4);
        let fine = refine(&mesh, 0.3).expect("refines");
        assert!((fine.volume() - mesh.volume()).abs() < 1e-12 && (fine.area() - mesh.area()).abs() < 1e-12);
        assert!(fine.triangles().len() > 4 * mesh.triangles().len());
        for t in 0..fine.triangles().len() {
            let [a, b, c] = fine.corners(t);
            assert!((a - b).length().max((b - c).length()).max((c - a).length()) <= 0.3);
        }
        assert_eq!(caps, 4);
        // The cube plus the cap's low pyramid (apex CAP_RISE × the hole's mean radius up).
        let pyramid = CAP_RISE * 0.5f64.sqrt() / 3.0;
        assert!((mesh.volume() - 1.0 - pyramid).abs() < 1e-9, "volume {}", mesh.volume());
        let c = kernel_point(&mesh, DVec3::new(3.0, 0.1, -2.0)).expect("a convex box has a kernel");
        assert!(mesh.check_star_shaped(c, 0).is_ok());
    }

    #[test]
    fn islands_join_their_neighbours() {
        let (_, t) = cube();
        // Bone 0 everywhere except one triangle of bone 1 in the middle of bone 0's faces,
        // and a two-triangle face of bone 1 elsewhere.
        let mut owner = vec![0usize; t.len()];
        owner[0] = 1;
        owner[1] = 1;
        owner[2] = 1; // an island of bone 1 on the opposite face
        let moved = merge_islands(&t, &mut owner);
        assert_eq!(moved, 1);
        assert_eq!(owner.iter().filter(|&&o| o == 1).count(), 2);
    }

    #[test]
    fn a_concave_part_is_repaired_star_shaped() {
        // An L-shaped prism has no kernel point near its far arm; repair keeps it closed.
        let mut pts = Vec::new();
        let outline = [(0.0, 0.0), (3.0, 0.0), (3.0, 0.3), (0.3, 0.3), (0.3, 3.0), (0.0, 3.0)];
        for z in [0.0, 1.0] {
            pts.extend(outline.iter().map(|&(x, y)| DVec3::new(x, y, z)));
        }
        let mut tris = Vec::new();
        for k in 0..6u32 {
            let n = (k + 1) % 6;
            tris.push([k, n, k + 6]);
            tris.push([n, n + 6, k + 6]);
        }
        // Caps of the L (fan from the corner vertex 0 / 6, which sees the whole outline).
        for k in 1..5u32 {
            tris.push([0, k + 1, k]);
            tris.push([6, k + 6, k + 7]);
        }
        let attrs = vec![Attributes::default(); pts.len()];
        let mesh = TriMesh::with_attributes("L", pts, tris, attrs).expect("closed");
        assert!(mesh.volume() > 0.0);
        assert!(kernel_point(&mesh, DVec3::new(2.5, 0.15, 0.5)).is_some_and(|c| c.x < 0.31 && c.y < 0.31));
        // From a point in one arm the other arm is hidden: the repair fills towards it.
        let c = DVec3::new(2.5, 0.15, 0.5);
        assert!(mesh.check_star_shaped(c, 0).is_err());
        let repaired = radial_repair(&mesh, c, 3, DMat3::IDENTITY).expect("repairs");
        assert!(repaired.check_star_shaped(c, 0).is_ok());
        assert!(repaired.volume() > 0.5 * mesh.volume());
    }
}
