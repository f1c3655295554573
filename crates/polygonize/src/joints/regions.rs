//! The posed regions: pieces moved with their bones and measured in the pose, grouped into
//! regions, grown apart, bridged and aligned so their seams can close.

use super::layout::{Layout, box_tilt, region_box_of};
use crate::zone::Zone;
use glam::{DQuat, DVec3};
use rayon::prelude::*;
use vistel_avatar::{Body, PosedBody};
use vistel_field::{Aabb, ModifiedPolyblob, Primitive};
use vistel_humanoid::Bone;

/// The regions of `regions` (lists of zones) with the pairs `merges` names — a point on
/// each one's boundary, each taken to the region whose boundary passes nearest — made one.
#[cfg(test)]
pub(super) fn merge_regions(regions: Vec<Vec<Zone>>, merges: &[(DVec3, DVec3)]) -> Vec<Vec<Zone>> {
    let zones: Vec<Zone> = regions.iter().flatten().copied().collect();
    let mut next = 0;
    let groups: Vec<Vec<usize>> = regions
        .iter()
        .map(|r| {
            next += r.len();
            (next - r.len()..next).collect()
        })
        .collect();
    merge_groups(groups, &zones, merges).into_iter().map(|g| g.into_iter().map(|i| zones[i]).collect()).collect()
}

/// [`merge_regions`] for regions given as groups of indices into `zones`: the merged groups
/// in the order of their first members, each in increasing order.
fn merge_groups(groups: Vec<Vec<usize>>, zones: &[Zone], merges: &[(DVec3, DVec3)]) -> Vec<Vec<usize>> {
    if merges.is_empty() || groups.len() < 2 {
        return groups;
    }
    let distance = |g: &[usize], p: DVec3| g.iter().map(|&i| zones[i].distance(p)).fold(f64::INFINITY, f64::min);
    let nearest = |p: DVec3| {
        (0..groups.len())
            .min_by(|&a, &b| distance(&groups[a], p).abs().total_cmp(&distance(&groups[b], p).abs()))
            .unwrap_or(0)
    };
    let mut root: Vec<usize> = (0..groups.len()).collect();
    for &(a, b) in merges {
        let (ra, rb) = (find(&mut root, nearest(a)), find(&mut root, nearest(b)));
        if ra != rb {
            root[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut merged: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; groups.len()];
    for (i, g) in groups.into_iter().enumerate() {
        let r = find(&mut root, i);
        if slot[r] == usize::MAX {
            slot[r] = merged.len();
            merged.push(Vec::new());
        }
        merged[slot[r]].extend(g);
    }
    for g in &mut merged {
        g.sort_unstable();
    }
    merged.sort_by_key(|g| g.first().copied());
    merged
}

/// The region pieces in `posed`, which each attempt grows and groups: the layout's pieces
/// moved with their bones; at each joint bent beyond what its box was sized for (a seated
/// hip or knee, an elbow past [`BLEND_RANGE_DEGREES`](super::BLEND_RANGE_DEGREES)), a box in the parent's frame holding
/// every point where the two segments change each other in this very pose — measured as at
/// load time, on the posed `W`s — so the kept faces outside stay exactly on the surface; and
/// a box around where any two segments of one object touch in the pose away from a joint.
/// The new boxes get the margin of the layout's cell, as its pieces did.
pub fn posed_zones(body: &Body, layout: &Layout, posed: &PosedBody) -> Vec<Zone> {
    posed_zones_with(body, layout, posed, true)
}

/// [`posed_zones`]; `skip` false tests every vertex of every `W` instead of skipping those
/// that cannot grow a box (the same zones, for the test that says so).
pub(super) fn posed_zones_with(body: &Body, layout: &Layout, posed: &PosedBody, skip: bool) -> Vec<Zone> {
    let cell = layout.cell;
    let transform = |bone: Bone| posed.skinning(bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
    let mut zones = moved_pieces(layout, posed);
    // Every pair of segments of one object whose supports meet in the pose: the two ends of a
    // joint, and limbs that touch elsewhere (a hand resting on a thigh, a forearm across the
    // chest), which change each other's surface there too — by blending, or, where the body
    // restricts blending to its joints (`Blending::Joints`), as a union with a crease: (a, b,
    // the parent's segment when they are a joint's two ends).
    let mut pairs: Vec<(usize, usize, Option<usize>)> = Vec::new();
    let world_bounds: Vec<Aabb> = body
        .segments
        .iter()
        .map(|seg| {
            let (r, t) = transform(seg.bone);
            seg.primitive.bounds().transformed(r, t)
        })
        .collect();
    for obj in &body.objects {
        // (Layers under the skin have zones of their own, made at load time.)
        let skin: Vec<usize> = obj.segments.iter().copied().filter(|&s| body.segments[s].layer.is_none()).collect();
        for (k, &a) in skin.iter().enumerate() {
            for &b in &skin[k + 1..] {
                let joint = body.joints.iter().find(|j| (j.parent, j.child) == (a, b) || (j.parent, j.child) == (b, a));
                if joint.is_some() || !world_bounds[a].intersection(world_bounds[b]).is_empty() {
                    pairs.push((a, b, joint.map(|j| j.parent)));
                }
            }
        }
    }
    // Each segment as placed in the pose (its baked field, where the body was posed with
    // grids): a quick first look at whether a point lies inside it.
    let mut placed: Vec<Option<&dyn Primitive>> = vec![None; body.segments.len()];
    for (oi, obj) in body.objects.iter().enumerate() {
        let Some(o) = posed.objects().objects().get(oi) else { continue };
        for (&s, prim) in obj.segments.iter().zip(o.primitives()) {
            placed[s] = Some(prim.as_ref());
        }
    }
    let grown: Vec<Zone> = pairs
        .par_iter()
        .filter_map(|&(a, b, parent)| {
            let (sa, sb) = (&body.segments[a], &body.segments[b]);
            let (ta, tb) = (transform(sa.bone), transform(sb.bone));
            // A joint's box turns with the parent (the joint turns about its centre, fixed
            // in the parent); elsewhere the box is the world's.
            let joint = parent.map(|parent| if parent == a { ta } else { tb });
            // The exact supports decide what touches: a baked value near the edge of a
            // support (where f is near 0) can flip the sign and move the box.
            let mut found = Found::new(joint.map(|(r, t)| (r.inverse(), t)), skip);
            touching(&sa.primitive, ta, (&sb.primitive, tb, placed[b]), &mut found);
            touching(&sb.primitive, tb, (&sa.primitive, ta, placed[a]), &mut found);
            if found.bounds.is_empty() {
                return None;
            }
            let zone = region_box_of(found.bounds, cell);
            let zone = match joint {
                Some((r, t)) => zone.moved(r, t),
                None => zone,
            };
            let covered = zones.iter().any(|z| z.holds(&zone));
            (!covered).then_some(zone)
        })
        .collect();
    zones.extend(grown);
    zones
}

/// The layout's pieces moved with their bones into `posed`, but for each piece enclosed by
/// another at rest ([`Piece::within`](super::Piece::within)) that still lies inside it: an
/// eye's ball goes with the head's box while the head turns little, and stays where it
/// turns the eye out of the box (which moves with the neck).
pub(super) fn moved_pieces(layout: &Layout, posed: &PosedBody) -> Vec<Zone> {
    let moved: Vec<Zone> = layout
        .pieces
        .iter()
        .map(|b| {
            let (r, t) = posed.skinning(b.bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
            b.zone.moved(r, t)
        })
        .collect();
    layout
        .pieces
        .iter()
        .zip(&moved)
        // (Held to a nanometre: the enclosing piece was sized to the ball, and rounding may
        // leave its face that far inside the ball's.)
        .filter(|(b, z)| b.within.and_then(|k| moved.get(k)).is_none_or(|outer| !outer.holds(&z.grown(-1e-9))))
        .map(|(_, z)| *z)
        .collect()
}

/// Whether `p` lies inside one of `zones`: `union_distance(zones, p) < 0`, stopping at the
/// first zone that holds it.
pub(super) fn union_contains(zones: &[Zone], p: DVec3) -> bool {
    // A zone holding `p` has it inside its bounding ball (as `union_distance` tests).
    zones.iter().any(|z| (p - z.centre()).length() - z.bounding_radius() < 0.0 && z.distance(p) < 0.0)
}

/// Signed distance to the union of `zones` (negative inside; the minimum of theirs).
pub(super) fn union_distance(zones: &[Zone], p: DVec3) -> f64 {
    let mut best = f64::INFINITY;
    for z in zones {
        // A zone lies within its bounding ball: nearer than `best` only if the ball is.
        if (p - z.centre()).length() - z.bounding_radius() < best {
            best = best.min(z.distance(p));
        }
    }
    best
}

/// The root of `i` in the union-find forest `root` (paths halved on the way).
pub(super) fn find(root: &mut [usize], mut i: usize) -> usize {
    while root[i] != i {
        root[i] = root[root[i]];
        i = root[i];
    }
    i
}

/// Groups of pieces that overlap or come within `gap` of each other (connected components),
/// as indices into `zones`. Kept skin narrower than the gap between two pieces would be a
/// sliver whose seam loops run along both pieces' boundaries, so such pieces share a region.
pub(super) fn group_overlapping(zones: &[Zone], gap: f64) -> Vec<Vec<usize>> {
    let mut group: Vec<usize> = (0..zones.len()).collect();
    for i in 0..zones.len() {
        for k in 0..i {
            if zones[i].near(&zones[k], gap) {
                let (a, b) = (find(&mut group, i), find(&mut group, k));
                group[a] = b;
            }
        }
    }
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut id = vec![usize::MAX; zones.len()];
    for i in 0..zones.len() {
        let r = find(&mut group, i);
        if id[r] == usize::MAX {
            id[r] = out.len();
            out.push(Vec::new());
        }
        out[id[r]].push(i);
    }
    out
}

/// The regions of one attempt: `zones` grown by `extra`, grouped by overlap.
/// Pieces of one region that come within the gap of each other without overlapping grow
/// until they do: the skin between them would be a narrow band kept between two cuts, whose
/// loops cannot be told apart from the region's.
pub(super) fn regions_of(
    zones: &[Zone],
    extra: f64,
    gap: f64,
    skin: &crate::graze::SkinPatches,
    cell: f64,
    merges: &[(DVec3, DVec3)],
) -> Vec<Vec<Zone>> {
    let mut grown: Vec<Zone> = zones.iter().map(|z| z.grown(extra)).collect();
    let joined = |zones: &[Zone]| merge_groups(group_overlapping(zones, gap), zones, merges);
    let mut groups = joined(&grown);
    // Pieces grown towards each other can come within the gap of another region's: the two
    // regions then become one, whose pieces grow again.
    for round in 0..=REGROUP_ROUNDS {
        grow_apart(&mut grown, &groups, gap);
        if round == REGROUP_ROUNDS {
            break;
        }
        let again = joined(&grown);
        if again == groups {
            break;
        }
        groups = again;
    }
    for g in &groups {
        let mut region: Vec<Zone> = g.iter().map(|&i| grown[i]).collect();
        if crate::graze::push_grazed_faces(&mut region, skin, cell) > 0 {
            for (&i, z) in g.iter().zip(region) {
                grown[i] = z;
            }
        }
        bridge_junctions(&mut grown, g, JOIN_DEPTH_CELLS * cell);
        align_faces(&mut grown, g, gap);
    }
    groups.into_iter().map(|g| g.into_iter().map(|i| grown[i]).collect()).collect()
}

/// Most times the regions are grouped again after their pieces grew (see [`regions_of`]).
const REGROUP_ROUNDS: usize = 3;

/// Pieces of each group that come within `gap` of each other without overlapping grown
/// (by half the gap, then by quarters, at most four times) until they do.
fn grow_apart(grown: &mut [Zone], groups: &[Vec<usize>], gap: f64) {
    for g in groups {
        for step in 0..4 {
            let apart: Vec<usize> = g
                .iter()
                .copied()
                .filter(|&i| {
                    g.iter().any(|&k| k != i && grown[i].near(&grown[k], gap) && !grown[i].near(&grown[k], 0.0))
                })
                .collect();
            if apart.is_empty() {
                break;
            }
            let by = if step == 0 { 0.5 * gap } else { 0.25 * gap };
            for i in apart {
                grown[i] = grown[i].grown(by);
            }
        }
    }
}

/// How deep past their roundings two boxes of one region overlap where they meet, in cells.
/// Measured over the ten poses at 1 cm to 5 mm and the four-participant meeting at 2 cm and
/// 1 cm: 0, 0.5 and 1 cell close the same poses at the first attempt, but the meeting at
/// 1 cm took 1.21, 1.38 and 1.38 attempts a participant, and at 2 cm each cell of depth
/// samples about 3% more points (2 cells: 1.08 attempts at 2 cm).
const JOIN_DEPTH_CELLS: f64 = 0.0;

/// Boxes of one region that meet: the face of the one with the smaller section across the
/// axis they meet on moved into the other until the two overlap by both roundings and
/// `depth` along it. Two rounded boxes that only touch leave a groove around their junction;
/// where the skin crosses it, it runs a millimetre or two from the region's boundary, and
/// whether `W` and the grid's surface (a chord of the field's) are cut there or not is
/// chance: the cut of one is one loop where the other's is two, and the seam cannot close.
/// (The smaller box reaches into the larger one, mostly inside it: the region grows
/// little. Both reaching half the way sampled 2% more points in the meeting at 2 cm.)
fn bridge_junctions(zones: &mut [Zone], group: &[usize], depth: f64) {
    for (x, &i) in group.iter().enumerate() {
        for &k in &group[x + 1..] {
            let (a, b) = (zones[i], zones[k]);
            if !a.near(&b, 0.0) {
                continue;
            }
            let (Some(sa), Some(sb)) = (a.meeting_section(&b), b.meeting_section(&a)) else { continue };
            if sa <= sb {
                if let Some(na) = a.reaching_into(&b, depth, 1.0) {
                    zones[i] = na;
                }
            } else if let Some(nb) = b.reaching_into(&a, depth, 1.0) {
                zones[k] = nb;
            }
        }
    }
}

/// Overlapping boxes of one region that turn alike and have faces on the same side within
/// `step` of each other: the nearer face moves out to the farther. The region's boundary
/// would otherwise step by less than the grid resolves there, and the grid's surface, cut
/// along the step, would not follow the kept skin's loop.
fn align_faces(zones: &mut [Zone], group: &[usize], step: f64) {
    for _ in 0..3 {
        let mut moved = false;
        for (x, &i) in group.iter().enumerate() {
            for &k in &group[x + 1..] {
                if let Some((a, b)) = aligned_pair(zones[i], zones[k], step) {
                    (zones[i], zones[k]) = (a, b);
                    moved = true;
                }
            }
        }
        if !moved {
            break;
        }
    }
}

/// [`align_faces`] for one pair: both boxes with their near faces aligned, in `a`'s frame;
/// `None` when nothing moves (not two overlapping boxes turned alike, or no such faces).
fn aligned_pair(a: Zone, b: Zone, step: f64) -> Option<(Zone, Zone)> {
    let (Zone::Box { centre, rotation, half, round: round_a }, Zone::Box { rotation: rb, round: round_b, .. }) = (a, b)
    else {
        return None;
    };
    // (Alike within 10⁻⁴ rad: over a body's size a face turned that little is parallel.)
    if rotation.dot(rb).abs() < 1.0 - 1e-9 || !a.near(&b, 0.0) {
        return None;
    }
    let (mut ea, mut eb) = (Aabb::new(-half, half), b.extent_in(centre, rotation));
    let mut changed = false;
    for k in 0..3 {
        // The nearer face moves out to the farther, on each side.
        let d = eb.max[k] - ea.max[k];
        if d.abs() > 1e-9 && d.abs() < step {
            if d > 0.0 {
                ea.max[k] = eb.max[k]
            } else {
                eb.max[k] = ea.max[k]
            }
            changed = true;
        }
        let d = eb.min[k] - ea.min[k];
        if d.abs() > 1e-9 && d.abs() < step {
            if d < 0.0 {
                ea.min[k] = eb.min[k]
            } else {
                eb.min[k] = ea.min[k]
            }
            changed = true;
        }
    }
    let rebuilt = |e: Aabb, round: f64| Zone::Box {
        centre: centre + rotation * e.center(),
        rotation,
        half: 0.5 * e.size(),
        round,
    };
    changed.then(|| (rebuilt(ea, round_a), rebuilt(eb, round_b)))
}

/// The bounds, in the box's frame before its tilt ([`region_box_of`]), of the points of `W`s
/// found inside another segment's support for one region box: a point inside them cannot
/// change the box, so it is not tested.
pub(super) struct Found {
    /// Into the box's frame, a joint's (`inv * (x - t)`); none for the world's.
    frame: Option<(DQuat, DVec3)>,
    untilt: DQuat,
    bounds: Aabb,
    /// Whether points inside `bounds` are skipped.
    skip: bool,
}

impl Found {
    fn new(frame: Option<(DQuat, DVec3)>, skip: bool) -> Found {
        Found { frame, untilt: box_tilt().inverse(), bounds: Aabb::EMPTY, skip }
    }

    /// `x` in the frame the box is bounded in, computed as [`region_box`] computes it.
    fn boxed(&self, x: DVec3) -> DVec3 {
        let local = self.frame.map_or(x, |(inv, t)| inv * (x - t));
        self.untilt * local
    }
}

/// Grows `found` by the points of `p`'s `W` carried by `(pr, pt)` into the pose that lie
/// inside `q`'s support (`q` carried by `(qr, qt)`; tested in its rest frame, exactly) and
/// could still grow the box: a vertex within the bounds of the points found so far is
/// skipped untested, so the box comes out as with every point. `placed`, `q` as posed,
/// answers first for points well inside it (a value above [`SURELY_INSIDE`]); the rest, near
/// the support's edge where a baked value can flip the sign, are asked of `q` itself.
pub(super) fn touching(
    p: &ModifiedPolyblob,
    (pr, pt): (glam::DQuat, DVec3),
    (q, (qr, qt), placed): (&ModifiedPolyblob, (glam::DQuat, DVec3), Option<&dyn Primitive>),
    found: &mut Found,
) {
    let (bounds, inv) = (q.bounds(), qr.inverse());
    // p's rest frame into q's in one affine map (most of W falls outside q's bounds).
    let to_q = glam::DMat3::from_quat(inv * pr);
    let shift = inv * (pt - qt);
    for &w in p.shape().positions() {
        let y = to_q * w + shift;
        if !bounds.contains(y) {
            continue;
        }
        let x = pr * w + pt;
        let b = found.boxed(x);
        if found.skip && found.bounds.contains(b) {
            continue;
        }
        if placed.is_some_and(|q| q.value(x) > SURELY_INSIDE) || q.value(y) > 0.0 {
            found.bounds = found.bounds.include(b);
        }
    }
}

/// A segment's (baked) field value above which a point is taken as inside its support
/// without the exact lookup: `f(g) = 0.02` is `g ≈ 0.9` for Wyvill's density, a tenth of the
/// way in from the support's edge, where the grids err far less. (Were a point just outside
/// taken as inside, its box would only grow by that point: a larger region is still exact.)
const SURELY_INSIDE: f64 = 0.02;
