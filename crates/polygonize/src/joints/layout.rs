//! The rest-pose layout: region pieces sized over each joint's range of motion, the
//! retained faces outside them, and what each piece holds (`Layout`).

use super::REGION_GAP_CELLS;
use super::regions::group_overlapping;
use crate::zone::Zone;
use glam::{DQuat, DVec3, DVec4, Quat};
use rayon::prelude::*;
use vistel_avatar::Body;
use vistel_field::{Aabb, ModifiedPolyblob, Primitive};
use vistel_humanoid::{Bone, Motion};

/// A piece of a region in the rest pose: a joint's box, a ball around a small object in
/// contact, a box over the skin a primitive under it changes.
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    /// Where it is, rest coordinates.
    pub zone: Zone,
    /// The bone whose motion carries it (a joint's box: the parent segment's bone).
    pub bone: Bone,
    /// The joint it is for, if any.
    pub joint: Option<Bone>,
    /// Segments it clips.
    pub segments: Vec<usize>,
    /// The piece grown to enclose it in the rest pose, if any (a small contact ball: an eye
    /// in the head's box). It moves with its own bone and counts in a pose only where it
    /// leaves that piece.
    pub within: Option<usize>,
}

/// Shading data of a segment's retained faces (its `W`, rest coordinates).
#[derive(Debug, Clone, Default)]
pub struct Retained {
    /// Segment index.
    pub segment: usize,
    /// Outward normals of every vertex of `W` (of the isolated primitive).
    pub normals: Vec<DVec3>,
    /// Colours of every vertex of `W`.
    pub colors: Vec<DVec4>,
    /// Triangles of `W` outside every region in the rest pose.
    pub kept_whole: usize,
    /// Their area, m².
    pub kept_area: f64,
    /// The area of all of `W`, m².
    pub area: f64,
    /// `W` with its short edges collapsed for drawing (see [`Layout::display_share`]); `None`
    /// for a segment under the skin.
    pub display: Option<DisplayShape>,
}

/// A segment's `W` with its edges shorter than [`Layout::display_share`] of the cell
/// collapsed once ([`crate::simplify::collapse`]): the retained faces of a skin made to be
/// drawn ([`DrawnSurfaces`](super::DrawnSurfaces)) come from it, so the frame neither cuts nor collapses the
/// short edges a finely tessellated `W` (a hand, a forearm) has at every pose.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DisplayShape {
    /// Rest positions of the vertices kept (each one of `W`'s).
    pub positions: Vec<DVec3>,
    /// Triangles over them.
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex kept, its index in `W` (for its normal and colour).
    pub of_w: Vec<u32>,
}

impl DisplayShape {
    /// `w` (positions and triangles) collapsed with edges under `max_edge`, the surface kept
    /// within `tolerance`.
    fn of(positions: &[DVec3], triangles: &[[u32; 3]], max_edge: f64, tolerance: f64) -> DisplayShape {
        let c = crate::simplify::collapse(positions, triangles, max_edge, tolerance);
        DisplayShape { positions: c.pick(positions), triangles: c.triangles, of_w: c.kept }
    }
}

/// Everything computed once per body: region pieces, regions, retained faces.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Region pieces.
    pub pieces: Vec<Piece>,
    /// Regions: indices of pieces that overlap or nearly do.
    pub regions: Vec<Vec<usize>>,
    /// Retained faces per segment.
    pub retained: Vec<Retained>,
    /// Original triangles over all segments.
    pub total_triangles: usize,
    /// Layers under the skin that lift it by less than [`LAYER_DETAIL_CELLS`] of a cell, so
    /// get no region: (segment, lift in metres).
    pub coarse_layers: Vec<(usize, f64)>,
    /// The cell the layout was made for.
    pub cell: f64,
    /// The share of the cell under which the retained faces' [`Retained::display`] shapes
    /// had their edges collapsed ([`crate::simplify::DEFAULT_SHARE`] unless
    /// [`Layout::with_display_share`] says otherwise); a [`DrawnSurfaces`](super::DrawnSurfaces) of the same
    /// share draws them.
    pub display_share: f64,
}

/// A layer under the skin gets a region only where it lifts the skin by at least this many
/// cells (below, the grid cannot show it).
pub const LAYER_DETAIL_CELLS: f64 = 0.25;

/// How far from the rest pose (degrees, per axis) the blend regions are sized for. Beyond
/// it — a deeply flexed elbow or knee, an arm swung against the chest — limbs fold onto
/// each other, which is contact between body parts, not blending: the regions do not grow
/// to cover it (the retained faces stay as they are there).
pub const BLEND_RANGE_DEGREES: f32 = 45.0;

/// Rotations sampling each of a bone's anatomical motions, one axis at a time, within
/// [`BLEND_RANGE_DEGREES`] of the rest pose.
fn motion_samples(bone: Bone) -> Vec<Quat> {
    let mut out = vec![Quat::IDENTITY];
    for m in [Motion::Flexion, Motion::Abduction, Motion::Twist] {
        let Some((lo, hi)) = bone.range(m) else { continue };
        let rest =
            if matches!((bone, m), (Bone::LeftUpperArm | Bone::RightUpperArm, Motion::Abduction)) { 90.0 } else { 0.0 };
        let (lo, hi) = (lo.max(rest - BLEND_RANGE_DEGREES), hi.min(rest + BLEND_RANGE_DEGREES));
        for k in 0..=6 {
            let deg = lo + (hi - lo) * k as f32 / 6.0;
            if let Some(q) = bone.anatomical_rotation(m, deg) {
                // Relative to the rest pose (the abduction zero is the hanging arm).
                let rest = bone.anatomical_rotation(
                    m,
                    if matches!((bone, m), (Bone::LeftUpperArm | Bone::RightUpperArm, Motion::Abduction)) {
                        90.0
                    } else {
                        0.0
                    },
                );
                out.push(q * rest.map_or(Quat::IDENTITY, |r| r.inverse()));
            }
        }
    }
    out
}

/// Where the two segments' surfaces are changed by each other over the joint's motion, in
/// the parent's (rest) frame: points of the child's `W` (moved) where the parent's field is
/// non-zero, and points of the parent's `W` where the moved child's field is non-zero.
fn interaction_points(
    centre: DVec3,
    parent: &dyn Primitive,
    parent_w: &[DVec3],
    child: &dyn Primitive,
    child_w: &[DVec3],
    rotations: &[Quat],
) -> Vec<DVec3> {
    let mut points = Vec::new();
    for q in rotations {
        let q = q.as_dquat();
        for &w in child_w {
            let x = centre + q * (w - centre);
            if parent.value(x) > 0.0 {
                points.push(x);
            }
        }
        for &y in parent_w {
            if child.value(centre + q.inverse() * (y - centre)) > 0.0 {
                points.push(y);
            }
        }
    }
    points
}

/// Margin of a region piece around what it must hold, in cells. The points it must hold are
/// the vertices of `W` where the other segment's field reaches; between them, and where the
/// blend swells the skin, the change reaches a little further. Measured on the meeting's
/// bots (`vistel bench`, 4 participants): with 1 cell a quarter more frames needed a second
/// attempt, 1.5 no better, 2 cells 1.05 attempts per participant, 2.5 none; 2 keeps 20.8%
/// of the rest-pose surface retained, 2.5 only 16% (see `docs/results.md`).
const MARGIN_CELLS: f64 = 2.0;
/// Radius of a box's rounded edges, in cells (at most the margin, so the corners of what it
/// holds stay inside).
const ROUND_CELLS: f64 = 1.0;

/// The corners of `b`, none when it is empty.
fn cover_corners(b: Aabb) -> Vec<DVec3> {
    if b.is_empty() { Vec::new() } else { b.corners().to_vec() }
}

/// How region boxes are turned against the frame they are made in: a little, about an
/// axis along no symmetry of the body. A box face parallel to the grid's planes (a body at
/// rest is posed along the world's axes, and so is the grid) cuts the extracted surface
/// along lines where its vertices line up: zero-area triangles.
pub(super) fn box_tilt() -> DQuat {
    DQuat::from_axis_angle(DVec3::new(0.36, 0.8, 0.48).normalize(), 0.12)
}

/// The region box holding `points` (in the frame it moves with) with the margin, turned by
/// [`box_tilt`].
pub(super) fn region_box(points: impl IntoIterator<Item = DVec3>, cell: f64) -> Zone {
    let inv = box_tilt().inverse();
    region_box_of(Aabb::from_points(points.into_iter().map(|p| inv * p)), cell)
}

/// [`region_box`] of points whose bounds, turned back by [`box_tilt`], are `untilted`.
pub(super) fn region_box_of(untilted: Aabb, cell: f64) -> Zone {
    Zone::aabb(untilted.expanded(MARGIN_CELLS * cell), ROUND_CELLS * cell).moved(box_tilt(), DVec3::ZERO)
}

impl Layout {
    /// Computes the region pieces, regions and retained faces of `body`; `cell` is the grid
    /// cell the regions will be polygonized with (the pieces get two cells of margin).
    pub fn new(body: &Body, cell: f64) -> Layout {
        let rest = body.skeleton.forward_kinematics(glam::Vec3::ZERO, Quat::IDENTITY, &[]);
        let joint_pos = |b: Bone| DVec3::from(glam::Vec3::from(rest[b.index()].translation));
        let mut pieces = Vec::new();
        for j in &body.joints {
            let centre = joint_pos(j.bone);
            let (parent, child) = (&body.segments[j.parent].primitive, &body.segments[j.child].primitive);
            let points = interaction_points(
                centre,
                parent.as_ref(),
                parent.shape().positions(),
                child.as_ref(),
                child.shape().positions(),
                &motion_samples(j.bone),
            );
            pieces.push(Piece {
                // In the parent's rest frame, holding the joint centre and what it must cover.
                zone: region_box(points.into_iter().chain([centre]).chain(cover_corners(j.cover)), cell),
                bone: body.segments[j.parent].bone,
                joint: Some(j.bone),
                segments: vec![j.parent, j.child],
                within: None,
            });
        }
        for &(a, b) in &body.contacts {
            let size = |o: usize| {
                body.objects[o].segments.iter().map(|&s| body.segments[s].primitive.bounds().diagonal()).sum::<f64>()
            };
            let (small, big) = if size(a) <= size(b) { (a, b) } else { (b, a) };
            let bounds = body.objects[small]
                .segments
                .iter()
                .fold(Aabb::EMPTY, |bx, &s| bx.union(body.segments[s].primitive.bounds()));
            let centre = bounds.center();
            let radius = 0.5 * bounds.diagonal() + MARGIN_CELLS * cell;
            let Some(&first) = body.objects[small].segments.first() else { continue };
            let mut segments = body.objects[small].segments.clone();
            segments.extend(body.objects[big].segments.iter().copied().filter(|&s| {
                body.segments[s].primitive.shape().positions().iter().any(|p| (*p - centre).length() < radius)
            }));
            pieces.push(Piece {
                zone: Zone::ball(centre, radius),
                bone: body.segments[first].bone,
                joint: None,
                segments,
                within: None,
            });
        }
        // A small contact ball overlapping a bigger piece (an eye next to the head joint)
        // leaves thin slivers of kept skin between them whose seams cannot be matched: grow
        // the bigger piece to enclose the small one. The small one stays, moving with its own
        // bone: the bigger piece moves with another (the head's box with the neck), and when
        // the head turns the eye would leave it, its socket's contact cut by the box's face.
        // (Joint boxes are left alone: merging them cascades along a body whose joint pieces
        // are all of a size; so are the boxes over what lies under the skin, which hug the
        // skin they change.)
        let joint_count = body.joints.len();
        loop {
            // (A piece enclosed neither encloses another nor is enclosed again.)
            let free = |i: usize| pieces[i].within.is_none();
            let pair = (joint_count..pieces.len()).filter(|&i| free(i)).find_map(|i| {
                (0..pieces.len())
                    .find(|&k| {
                        k != i
                            && free(k)
                            && pieces[i].zone.bounding_radius() < 0.5 * pieces[k].zone.bounding_radius()
                            && pieces[i].zone.near(&pieces[k].zone, 0.0)
                    })
                    .map(|k| (i, k))
            });
            let Some((small, big)) = pair else { break };
            let (a, b) = (pieces[small].clone(), pieces[big].clone());
            let mut segments = b.segments.clone();
            segments.extend(a.segments.iter().filter(|s| !b.segments.contains(s)));
            pieces[big] = Piece { zone: b.zone.enclosing(&a.zone), segments, ..b };
            pieces[small].within = Some(big);
        }
        // Primitives under the skin (muscles, bones, veins): boxes over the skin each changes —
        // when it changes it by enough for the grid to show (a 3 mm vein is no detail of a
        // 2 cm grid: there the skin stays as it is, the layer seen by the ray tracer and at
        // finer cells).
        let mut coarse_layers = Vec::new();
        for (l, seg) in body.segments.iter().enumerate() {
            if seg.layer.is_some() {
                let lift = body.layer_lift(l);
                if lift < LAYER_DETAIL_CELLS * cell {
                    coarse_layers.push((l, lift));
                    continue;
                }
            }
            for zone in merged_chain(body.layer_reach(l).iter().map(|r| region_box(r.corners(), cell)).collect()) {
                let mut segments = vec![l];
                segments.extend(body.objects[seg.object].segments.iter().copied().filter(|&s| {
                    s != l
                        && body.segments[s].layer.is_none()
                        && body.segments[s].primitive.shape().positions().iter().any(|&p| zone.contains(p))
                }));
                pieces.push(Piece { zone, bone: seg.bone, joint: None, segments, within: None });
            }
        }
        let regions = group_overlapping(&pieces.iter().map(|b| b.zone).collect::<Vec<_>>(), REGION_GAP_CELLS * cell);
        // Per-vertex shading data of every segment's W, and how much of W lies outside all
        // regions in the rest pose (the per-frame cut happens in the pose).
        let mut retained = Vec::new();
        let mut total = 0;
        for (si, s) in body.segments.iter().enumerate() {
            if s.layer.is_some() {
                // Under the skin: no faces of its own.
                retained.push(Retained { segment: si, ..Default::default() });
                continue;
            }
            let w = s.primitive.shape();
            total += w.triangles().len();
            let inside = |p: DVec3| pieces.iter().any(|b| b.within.is_none() && b.zone.contains(p));
            let outside = |t: &[u32; 3]| t.iter().all(|&v| !inside(w.positions()[v as usize]));
            let kept_whole = w.triangles().iter().filter(|t| outside(t)).count();
            let tri_area = |t: usize| w.face_normal(t).length() * 0.5;
            let kept_area = (0..w.triangles().len()).filter(|&t| outside(&w.triangles()[t])).map(tri_area).sum();
            let area = (0..w.triangles().len()).map(tri_area).sum();
            let normals =
                w.positions().iter().map(|&p| crate::outward_normal(s.primitive.sample(p).gradient)).collect();
            let colors = w.positions().iter().map(|&p| s.primitive.attributes(p).color).collect();
            retained.push(Retained { segment: si, normals, colors, kept_whole, kept_area, area, display: None });
        }
        Layout { pieces, regions, retained, total_triangles: total, coarse_layers, cell, display_share: 0.0 }
            .with_display_share(body, crate::simplify::DEFAULT_SHARE)
    }

    /// The layout with its retained faces' display shapes collapsed at `share` of the cell
    /// (see [`Retained::display`]); a share that is not positive leaves `W` as it is.
    pub fn with_display_share(mut self, body: &Body, share: f64) -> Layout {
        let (max_edge, tolerance) = (share * self.cell, crate::simplify::TOLERANCE * self.cell);
        let shapes: Vec<Option<DisplayShape>> = self
            .retained
            .par_iter()
            .map(|r| {
                let s = body.segments.get(r.segment).filter(|s| s.layer.is_none())?;
                let w = s.primitive.shape();
                Some(DisplayShape::of(w.positions(), w.triangles(), max_edge, tolerance))
            })
            .collect();
        for (r, d) in self.retained.iter_mut().zip(shapes) {
            r.display = d;
        }
        self.display_share = share;
        self
    }

    /// Fraction of the skin's original triangles kept whole.
    pub fn retained_fraction(&self) -> f64 {
        self.retained.iter().map(|r| r.kept_whole).sum::<usize>() as f64 / self.total_triangles.max(1) as f64
    }

    /// Fraction of the skin's area (all segments' `W`) kept whole in the rest pose.
    pub fn retained_area_fraction(&self) -> f64 {
        let area: f64 = self.retained.iter().map(|r| r.area).sum();
        if area > 0.0 { self.retained.iter().map(|r| r.kept_area).sum::<f64>() / area } else { 0.0 }
    }
}

/// How much of the skin one region piece holds in the rest pose ([`Layout::coverage`]): what
/// the retained faces lose to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PieceCoverage {
    /// Index into [`Layout::pieces`].
    pub piece: usize,
    /// Area of the visible faces of `W` with a corner inside the piece, m².
    pub area: f64,
    /// Of that, the area no other piece holds: the faces that would be retained without this
    /// piece, m².
    pub alone: f64,
}

/// [`Layout::coverage`]: each piece's share of the skin, and what it is measured against.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    /// One per piece, in [`Layout::pieces`]' order.
    pub pieces: Vec<PieceCoverage>,
    /// Area of the visible faces of every segment's `W` at rest (a face is hidden when its
    /// centre lies inside another segment of its object, by that segment's own field), m².
    /// The share of it retained is close to the share of the polygonized rest surface
    /// ([`Polygonized::retained_area_fraction`](super::Polygonized::retained_area_fraction)) for the procedural body (20.7% against 20.8%
    /// at 2 cm); for an imported figure, whose blends swell more, the mesh's share is lower
    /// (CesiumMan: 32.2% of the faces, 26.0% of the mesh).
    pub visible: f64,
    /// Of that, the faces outside every piece (retained whole), m².
    pub retained: f64,
}

impl Layout {
    /// Where the retained faces go, piece by piece, in the rest pose: for each region piece
    /// the visible skin it holds (a face with a corner inside is not retained, as in
    /// [`Layout::new`]) and the part of it only that piece holds. For a body designer: the
    /// pieces at the top of this list are what keeps the skin from being retained.
    pub fn coverage(&self, body: &Body) -> Coverage {
        let empty = || Coverage {
            pieces: (0..self.pieces.len()).map(|piece| PieceCoverage { piece, area: 0.0, alone: 0.0 }).collect(),
            ..Default::default()
        };
        let per_segment: Vec<Coverage> = body
            .segments
            .par_iter()
            .enumerate()
            .filter(|(_, s)| s.layer.is_none())
            .map(|(si, s)| {
                let w = s.primitive.shape();
                // The other skin segments of its object, which may hide its faces.
                let others: Vec<&ModifiedPolyblob> = body
                    .objects
                    .get(s.object)
                    .map(|o| o.segments.as_slice())
                    .unwrap_or_default()
                    .iter()
                    .filter(|&&q| q != si && body.segments[q].layer.is_none())
                    .map(|&q| body.segments[q].primitive.as_ref())
                    .collect();
                let mut out = empty();
                let mut inside = Vec::new();
                for (t, tri) in w.triangles().iter().enumerate() {
                    let corners = tri.map(|v| w.positions()[v as usize]);
                    let centre = (corners[0] + corners[1] + corners[2]) / 3.0;
                    if others.iter().any(|q| q.bounds().contains(centre) && q.value(centre) > body.threshold) {
                        continue;
                    }
                    let area = 0.5 * w.face_normal(t).length();
                    out.visible += area;
                    inside.clear();
                    // (A piece enclosed by another holds nothing at rest that the other does not.)
                    inside.extend((0..self.pieces.len()).filter(|&k| {
                        self.pieces[k].within.is_none() && corners.iter().any(|&c| self.pieces[k].zone.contains(c))
                    }));
                    match inside[..] {
                        [] => out.retained += area,
                        [only] => {
                            out.pieces[only].area += area;
                            out.pieces[only].alone += area;
                        }
                        _ => inside.iter().for_each(|&k| out.pieces[k].area += area),
                    }
                }
                out
            })
            .collect();
        let mut out = empty();
        for part in per_segment {
            out.visible += part.visible;
            out.retained += part.retained;
            for (total, c) in out.pieces.iter_mut().zip(part.pieces) {
                total.area += c.area;
                total.alone += c.alone;
            }
        }
        out
    }
}

/// A layer's chain of boxes with neighbours merged wherever one box holding both is hardly
/// bigger than the two (a muscle along a limb is one box, not four): fewer pieces to test
/// every vertex against, for little more skin polygonized.
fn merged_chain(mut boxes: Vec<Zone>) -> Vec<Zone> {
    let mut i = 0;
    while i + 1 < boxes.len() {
        let both = boxes[i].enclosing(&boxes[i + 1]);
        if both.volume() <= 1.25 * (boxes[i].volume() + boxes[i + 1].volume()) {
            boxes[i] = both;
            boxes.remove(i + 1);
        } else {
            i += 1;
        }
    }
    boxes
}
