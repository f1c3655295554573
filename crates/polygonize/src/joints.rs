//! The paper's polygonization (§4, §6): most of the skin is an isolated primitive whose
//! surface is its shape `W` — those faces are kept as they are — and only the regions where
//! primitives interact are polygonized, then joined to the kept faces without cracks.
//!
//! **Regions** are made of pieces ([`Zone`]s). Each blending joint gets an intersection box
//! attached to its parent bone (paper §4), holding every point where the two segments'
//! shapes are changed by each other over the joint's range of motion (sampled at load time);
//! each contact pair gets a ball around its smaller object, and each primitive under the skin
//! (a muscle, a bone, a vein) a chain of boxes over the skin it changes. Boxes, not balls: a
//! joint between wide segments (the torso's) changes a thin slab across the body, which a
//! ball would have to hold with the whole torso. Pieces move rigidly with their bones (bones
//! without segments between them are folded, see `Body::fold_pose`). Pieces that overlap or
//! nearly do make one region; a small contact ball touching a bigger piece is absorbed.
//!
//! **Per frame.** Each segment's `W` moves with its bone and is cut by the posed regions
//! (kept outside: the retained faces). Each region is polygonized on a small grid (marching
//! tetrahedra on the exact posed field) and cut to the region (kept inside). Every retained
//! loop is zippered to the matching loop of the region's mesh with a strip of triangles
//! (`clip::zip`): both loops lie on the region's boundary and on the surface, a fraction of
//! a cell apart, so the strip closes the seam. Where the boundary merely grazes the surface,
//! the sub-cell sliver is dropped or its hole capped. This zippering stands in for the
//! paper's Fig. 5 (DDA edge fragmentation and bevelling).
//!
//! **Deep bends.** The load-time boxes are sized for motions within [`BLEND_RANGE_DEGREES`]
//! of the rest pose. A meeting is held seated (hips and knees near 90°, elbows bent), beyond
//! that range, so each frame [`posed_zones`] measures, at every joint, where the two
//! segments change each other in the pose itself and adds a box to hold it; limbs of one
//! object that touch away from a joint (a hand on a thigh) get a box around where they
//! touch. What is still not modelled is contact between body parts that press on each other
//! (the calf against the thigh at full flexion): they blend instead, and any seam that does
//! not match is reported in [`Polygonized::unmatched_loops`].

use crate::check::degenerate;
use crate::clip::{Side, clip_signed_sided, zip};
use crate::tetra::{Grid, TriangleMesh, ratio_form, sample_masked};
use crate::zone::Zone;
use crate::{ShadedMesh, check};
use glam::{DQuat, DVec3, DVec4, Quat};
use rayon::prelude::*;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, Pose, PosedBody};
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
/// drawn ([`DrawnSurfaces`]) come from it, so the frame neither cuts nor collapses the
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
    /// [`Layout::with_display_share`] says otherwise); a [`DrawnSurfaces`] of the same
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
fn box_tilt() -> DQuat {
    DQuat::from_axis_angle(DVec3::new(0.36, 0.8, 0.48).normalize(), 0.12)
}

/// The region box holding `points` (in the frame it moves with) with the margin, turned by
/// [`box_tilt`].
fn region_box(points: impl IntoIterator<Item = DVec3>, cell: f64) -> Zone {
    let inv = box_tilt().inverse();
    region_box_of(Aabb::from_points(points.into_iter().map(|p| inv * p)), cell)
}

/// [`region_box`] of points whose bounds, turned back by [`box_tilt`], are `untilted`.
fn region_box_of(untilted: Aabb, cell: f64) -> Zone {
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
            });
        }
        // A small contact ball overlapping a bigger piece (an eye next to the head joint)
        // leaves thin slivers of kept skin between them whose seams cannot be matched: grow
        // the bigger piece to enclose the small one and drop it. (Joint boxes are left alone:
        // merging them cascades along a body whose joint pieces are all of a size; so are the
        // boxes over what lies under the skin, which hug the skin they change.)
        let joint_count = body.joints.len();
        loop {
            let pair = (joint_count..pieces.len()).find_map(|i| {
                (0..pieces.len())
                    .find(|&k| {
                        k != i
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
            pieces.remove(small);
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
                pieces.push(Piece { zone, bone: seg.bone, joint: None, segments });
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
            let inside = |p: DVec3| pieces.iter().any(|b| b.zone.contains(p));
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
    /// ([`Polygonized::retained_area_fraction`]) for the procedural body (20.7% against 20.8%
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
                    inside.extend(
                        (0..self.pieces.len()).filter(|&k| corners.iter().any(|&c| self.pieces[k].zone.contains(c))),
                    );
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

/// Result of a region polygonization.
#[derive(Debug, Clone, Default)]
pub struct Polygonized {
    /// One closed mesh per object.
    pub meshes: Vec<ShadedMesh>,
    /// Retained triangles placed (whole or clipped).
    pub retained_triangles: usize,
    /// Their area, m² (with [`Polygonized::area`], the share of the body's surface that is
    /// retained faces: the skin's `W`s hidden inside other segments are not surface).
    pub retained_area: f64,
    /// Triangles made by the region polygonizer and the zippers.
    pub generated_triangles: usize,
    /// Cells of the region grids the kept attempt polygonized (their whole boxes; the field
    /// is sampled only near the regions, see [`Polygonized::points_sampled`]).
    pub cells: usize,
    /// Grid points where the field was sampled, over every attempt made.
    pub points_sampled: usize,
    /// Seams that could not be matched (should be empty).
    pub unmatched_loops: usize,
    /// Attempts made: a failed one (a seam left open) is retried with the region boundaries
    /// moved out a little further each time, up to six in all; the result is the attempt with
    /// the fewest open seams.
    pub attempts: usize,
    /// Wall time spent sampling the field on the region grids (all attempts).
    pub field_time: Duration,
    /// Wall time spent on everything else: moving and cutting the retained faces,
    /// extracting, cutting and shading the region meshes, zippering (all attempts; the
    /// shading is in `display_time` instead with [`polygonize_regions_batch_for_display`]).
    pub extract_time: Duration,
    /// Wall time of the collapse for drawing and of shading the region vertices it kept
    /// ([`polygonize_regions_batch_for_display`]; zero otherwise).
    pub display_time: Duration,
}

/// Polygonizes `body` in `pose` the paper's way, using `layout` (made for the same body),
/// its regions gridded at the layout's cell.
pub fn polygonize_regions(body: &Body, layout: &Layout, pose: &Pose) -> Polygonized {
    let Ok(posed) = PosedBody::new(body, pose) else { return Polygonized::default() };
    polygonize_regions_posed(body, layout, &posed)
}

/// [`polygonize_regions`] for a body already posed (`posed` made from `body`), so callers
/// can time posing apart from polygonization.
pub fn polygonize_regions_posed(body: &Body, layout: &Layout, posed: &PosedBody) -> Polygonized {
    polygonize_regions_with(body, layout, posed, &CpuSurfaces)
}

/// [`polygonize_regions_posed`] with the region surfaces made by `surfaces` (the CPU
/// reference, or the GPU).
pub fn polygonize_regions_with(
    body: &Body,
    layout: &Layout,
    posed: &PosedBody,
    surfaces: &dyn RegionSurfaces,
) -> Polygonized {
    let item = BatchItem { body, layout, posed, avatar: 0 };
    polygonize_regions_batch(&[item], surfaces).pop().unwrap_or_default()
}

/// One body of a batch polygonized together.
#[derive(Debug, Clone, Copy)]
pub struct BatchItem<'a> {
    /// The body.
    pub body: &'a Body,
    /// Its layout (made for the same body): the body's regions are gridded at its
    /// [`Layout::cell`], so one batch can hold bodies at different levels of detail.
    pub layout: &'a Layout,
    /// The body in its pose.
    pub posed: &'a PosedBody,
    /// Which avatar of the surface maker it is (its index in the GPU's resident grids).
    pub avatar: usize,
}

/// Farthest a retained loop's vertex may be from the region loop it is zipped to, in cells
/// (the two run a fraction of a cell apart where they belong together).
const SEAM_REACH_CELLS: f64 = 2.0;

/// Pieces closer than this many cells share a region (see `group_overlapping`).
const REGION_GAP_CELLS: f64 = 2.0;

/// How far each attempt moves the region boundaries out, in cells (the first not at all): a
/// region boundary that happens to graze the surface can leave a seam that does not close;
/// moving every boundary out by a fraction of a cell removes the coincidence. Where an arm
/// rests against the torso the seams can need two or three cells; the later steps are for
/// them (over a 16-person meeting's clip and gestures, 4% of the frames need a third
/// attempt, 1% a fifth).
const ATTEMPT_GROWTH: [f64; 6] = [0.0, 0.37, 0.71, 1.13, 1.9, 3.1];

/// Several bodies polygonized the paper's way with their region grids made together — each
/// attempt's grids of every body still open in one call of `surfaces` (one pair of GPU
/// dispatches for a whole meeting), each at its layout's cell. Results in the order of
/// `items`.
pub fn polygonize_regions_batch(items: &[BatchItem], surfaces: &dyn RegionSurfaces) -> Vec<Polygonized> {
    let made = batch_unshaded(items, surfaces);
    made.into_par_iter()
        .zip(items)
        .map(|((mut p, pending), item)| {
            let start = Instant::now();
            for (oi, (m, pending)) in p.meshes.iter_mut().zip(&pending).enumerate() {
                crate::shade_listed(m, pending, &|v| crate::shade_at(item.posed, oi, v));
            }
            p.extract_time += start.elapsed();
            p
        })
        .collect()
}

/// [`polygonize_regions_batch`] with each skin made ready to draw as
/// [`crate::simplify::for_display`] makes it (every object of at least
/// [`crate::simplify::MIN_TRIANGLES`] triangles with its edges under `share` of its cell
/// collapsed), for less work: the region vertices are shaded only once the collapse has kept
/// them. The same meshes, normals and colours as `for_display` of the batch's results; the
/// collapse and that shading are timed in [`Polygonized::display_time`].
pub fn polygonize_regions_batch_for_display(
    items: &[BatchItem],
    surfaces: &dyn RegionSurfaces,
    share: f64,
) -> Vec<Polygonized> {
    let made = batch_unshaded(items, surfaces);
    made.into_par_iter()
        .zip(items)
        .map(|((mut p, pending), item)| {
            let start = Instant::now();
            let meshes = std::mem::take(&mut p.meshes);
            p.meshes = meshes
                .into_iter()
                .zip(pending)
                .enumerate()
                .map(|(oi, (m, pending))| {
                    let cell = item.layout.cell;
                    crate::simplify::display_shaded(&m, &pending, cell, share, &|v| crate::shade_at(item.posed, oi, v))
                })
                .collect();
            p.display_time += start.elapsed();
            p
        })
        .collect()
}

/// The attempts of [`polygonize_regions_batch`], the best of each body kept with its region
/// vertices not shaded yet: per object, the vertices still to shade (their normals and
/// colours zero until then).
fn batch_unshaded(items: &[BatchItem], surfaces: &dyn RegionSurfaces) -> Vec<(Polygonized, Vec<Vec<u32>>)> {
    struct State {
        zones: Vec<Zone>,
        best: Option<(Polygonized, Vec<Vec<u32>>, Defects)>,
        attempts: usize,
        field_time: Duration,
        total: Duration,
        open: bool,
        points: usize,
    }
    // The zones depend on the pose only; each attempt grows them a little.
    let mut states: Vec<State> = items
        .par_iter()
        .map(|it| {
            let start = Instant::now();
            let zones = posed_zones(it.body, it.layout, it.posed);
            State {
                zones,
                best: None,
                attempts: 0,
                field_time: Duration::ZERO,
                total: start.elapsed(),
                open: true,
                points: 0,
            }
        })
        .collect();
    for growth in ATTEMPT_GROWTH {
        let active: Vec<usize> = (0..items.len()).filter(|&i| states[i].open).collect();
        if active.is_empty() {
            break;
        }
        // Bodies are prepared and finished side by side (each is parallel inside too, but
        // not throughout: cutting and zipping one body leaves cores idle).
        let prepared: Vec<Prepared> = active
            .par_iter()
            .map(|&i| {
                let start = Instant::now();
                let p = prepare(&items[i], &states[i].zones, growth, surfaces.display_share());
                (p, start.elapsed())
            })
            .collect::<Vec<_>>()
            .into_iter()
            .zip(&active)
            .map(|((p, took), &i)| {
                states[i].total += took;
                p
            })
            .collect();
        let batch: Vec<(usize, &PosedBody, &[RegionGrid])> =
            active.iter().zip(&prepared).map(|(&i, p)| (items[i].avatar, items[i].posed, &p.grids[..])).collect();
        let start = Instant::now();
        let made = surfaces.surfaces_batch(&batch);
        // The batch's time, shared by grid points.
        let elapsed = start.elapsed();
        let points: Vec<usize> = prepared.iter().map(|p| p.grids.iter().map(|g| g.grid.point_count()).sum()).collect();
        let all = points.iter().sum::<usize>().max(1);
        let sampling: Vec<(Duration, usize)> = made.iter().map(|m| (m.field_time, m.points)).collect();
        let finished: Vec<(Polygonized, Vec<Vec<u32>>, Defects, Duration)> = active
            .par_iter()
            .zip(prepared)
            .zip(made)
            .map(|((&i, prep), made)| {
                let start = Instant::now();
                let (last, pending) = finish(prep, made.meshes, items[i].posed);
                let found = defects(&last);
                (last, pending, found, start.elapsed())
            })
            .collect();
        for (((&i, (last, pending, found, took)), pts), (field, sampled)) in
            active.iter().zip(finished).zip(points).zip(sampling)
        {
            let st = &mut states[i];
            let share = elapsed.mul_f64(pts as f64 / all as f64);
            st.total += share + took;
            st.field_time += field.min(share);
            st.points += sampled;
            st.attempts += 1;
            let closed = found.closed;
            if st.best.as_ref().is_none_or(|b| found.rank() < b.2.rank()) {
                st.best = Some((last, pending, found));
            }
            st.open = !closed;
        }
    }
    states
        .into_iter()
        .map(|st| {
            let (mut last, pending) = st.best.map(|b| (b.0, b.1)).unwrap_or_default();
            last.attempts = st.attempts;
            last.field_time = st.field_time;
            last.points_sampled = st.points;
            last.extract_time = st.total.saturating_sub(st.field_time);
            (last, pending)
        })
        .collect()
}

/// The region grids of `item`'s first attempt — what a [`RegionSurfaces`] is asked to make
/// (for comparing surface makers on the same grids).
pub fn region_grids(item: &BatchItem) -> Vec<RegionGrid> {
    let zones = posed_zones(item.body, item.layout, item.posed);
    prepare(item, &zones, 0.0, None).grids
}

/// One grid of a frame's regions: an object sampled over (part of) one region.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionGrid {
    /// The object sampled.
    pub object: usize,
    /// The grid.
    pub grid: Grid,
    /// The region's pieces: only cells that can meet them matter.
    pub region: Vec<Zone>,
}

impl RegionGrid {
    /// True when `p` is within a cell diagonal of the region (its cells can meet it).
    pub fn near(&self, p: DVec3) -> bool {
        let reach = self.grid.cell * 1.75;
        self.region.iter().any(|z| z.within(p, reach))
    }

    /// [`RegionGrid::near`] at every grid point, in the grid's point order. Each piece tests
    /// only the points in its bounds (grown by the reach), so a point far from every piece
    /// costs nothing: the same answers as asking `near` point by point, for a fraction of
    /// the work in a region of many pieces.
    pub fn near_mask(&self) -> Vec<bool> {
        let g = &self.grid;
        let reach = g.cell * 1.75;
        let [nx, ny, nz] = g.points;
        if g.point_count() == 0 {
            return Vec::new();
        }
        // Per piece, the index range its grown bounds cover (one point of slack each way:
        // the test below decides).
        let ranges: Vec<(&Zone, [std::ops::RangeInclusive<usize>; 3])> = self
            .region
            .iter()
            .filter_map(|z| {
                let b = z.bounds();
                let axis = |lo: f64, hi: f64, o: f64, n: usize| {
                    let first = ((lo - reach - o) / g.cell).floor() - 1.0;
                    let last = ((hi + reach - o) / g.cell).ceil() + 1.0;
                    (last >= 0.0 && first <= (n - 1) as f64 && first.is_finite() && last.is_finite())
                        .then(|| first.max(0.0) as usize..=(last as usize).min(n - 1))
                };
                Some((
                    z,
                    [
                        axis(b.min.x, b.max.x, g.origin.x, nx)?,
                        axis(b.min.y, b.max.y, g.origin.y, ny)?,
                        axis(b.min.z, b.max.z, g.origin.z, nz)?,
                    ],
                ))
            })
            .collect();
        let mut mask = vec![false; g.point_count()];
        mask.par_chunks_mut((nx * ny).max(1)).enumerate().for_each(|(k, slab)| {
            for (z, [ri, rj, rk]) in &ranges {
                if !rk.contains(&k) {
                    continue;
                }
                let row = RowDistance::new(z, g.cell);
                for j in rj.clone() {
                    let first = g.position(*ri.start(), j, k);
                    for (n, i) in ri.clone().enumerate() {
                        let m = &mut slab[j * nx + i];
                        if !*m {
                            // A point whose quick distance is within rounding of the reach
                            // is decided by the zone's own test (the mask answers as `near`).
                            let d = row.at(first, n);
                            *m =
                                if (d - reach).abs() > 1e-9 { d < reach } else { z.within(g.position(i, j, k), reach) };
                        }
                    }
                }
            }
        });
        mask
    }
}

/// A zone's signed distance at the points of a grid row (`first` plus `n` cells along x),
/// in the zone's frame stepped cell by cell: cheaper than [`Zone::distance`] at each point,
/// and equal to it to rounding.
enum RowDistance {
    Ball { centre: DVec3, radius: f64, step: DVec3 },
    Box { centre: DVec3, to_local: glam::DMat3, step: DVec3, inner: DVec3, round: f64 },
}

impl RowDistance {
    fn new(z: &Zone, cell: f64) -> RowDistance {
        match *z {
            Zone::Ball { centre, radius } => RowDistance::Ball { centre, radius, step: DVec3::X * cell },
            Zone::Box { centre, rotation, half, round } => {
                let to_local = glam::DMat3::from_quat(rotation.inverse());
                RowDistance::Box {
                    centre,
                    to_local,
                    step: to_local * (DVec3::X * cell),
                    inner: half - DVec3::splat(round),
                    round,
                }
            }
        }
    }

    fn at(&self, first: DVec3, n: usize) -> f64 {
        match *self {
            RowDistance::Ball { centre, radius, step } => (first + step * n as f64 - centre).length() - radius,
            RowDistance::Box { centre, to_local, step, inner, round } => {
                let q = (to_local * (first - centre) + step * n as f64).abs() - inner;
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - round
            }
        }
    }
}

/// The surfaces of a frame's region grids, and the time spent sampling the field.
#[derive(Debug, Clone, Default)]
pub struct Surfaces {
    /// One mesh per grid, in order: closed inside the grid, consistently oriented.
    pub meshes: Vec<TriangleMesh>,
    /// Wall time of the field sampling (included in the total).
    pub field_time: Duration,
    /// Grid points where the field was sampled (a region grid samples only the points near
    /// its region, [`RegionGrid::near_mask`]; a surface kept from the frame before samples
    /// none).
    pub points: usize,
}

/// What samples the field on the region grids and extracts their surfaces: the CPU here
/// ([`CpuSurfaces`]), or the GPU (`vistel_gpu::polygonize::GpuSurfaces`), all grids of a
/// frame at once.
pub trait RegionSurfaces: Sync {
    /// The surface `F = 0` of `posed`'s object in each grid.
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces;

    /// `Some(share)` when the surfaces are made to be drawn with edges under `share` of the
    /// cell collapsed: the retained faces then come from the layout's collapsed
    /// [`Retained::display`] shapes where it was made with that share. `None` (the
    /// default): every retained face of `W`.
    fn display_share(&self) -> Option<f64> {
        None
    }

    /// The surfaces of several bodies' grids — (avatar index, posed body, grids) each —
    /// made together: side by side unless the maker batches them itself (each body is
    /// parallel inside too).
    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        batch.par_iter().map(|(_, posed, grids)| self.surfaces(posed, grids)).collect()
    }
}

impl<S: RegionSurfaces + ?Sized> RegionSurfaces for &S {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        (**self).surfaces(posed, grids)
    }

    fn display_share(&self) -> Option<f64> {
        (**self).display_share()
    }

    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        (**self).surfaces_batch(batch)
    }
}

/// The CPU reference: the posed field (with contact) sampled near each region, marching
/// tetrahedra, every vertex refined onto the field along its grid edge
/// ([`crate::extract_refined`]: secant steps on the straightened field).
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuSurfaces;

impl RegionSurfaces for CpuSurfaces {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        cpu_surfaces(posed, grids, false)
    }
}

/// The region surfaces the meeting draws: marching cubes, each face decided by its own
/// corners ([`crate::extract_cubes_refined`]: a third of marching tetrahedra's vertices, each
/// refined as [`CpuSurfaces`] refines it, to 10 µm); the drawn skin's short edges are then
/// collapsed on the refined vertices ([`crate::polygonize_regions_batch_for_display`]). The
/// reference and the GPU comparison use [`CpuSurfaces`].
#[derive(Debug, Clone, Copy)]
pub struct DrawnSurfaces {
    /// The share of the cell under which the drawn skin's edges collapse
    /// ([`crate::simplify::DEFAULT_SHARE`]): its retained faces come from the layout's display
    /// shapes of that share ([`Layout::display_share`]).
    pub share: f64,
}

impl RegionSurfaces for DrawnSurfaces {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        cpu_surfaces(posed, grids, true)
    }

    fn display_share(&self) -> Option<f64> {
        Some(self.share)
    }
}

/// The CPU surfaces of `grids`: marching tetrahedra refined to 1 µm, or with `drawn`
/// marching cubes refined to 10 µm.
fn cpu_surfaces(posed: &PosedBody, grids: &[RegionGrid], drawn: bool) -> Surfaces {
    let mut out = Surfaces::default();
    // Each object's straightened samples for the first guesses (every segment we build
    // has Wyvill's density; another's would only make those guesses a little worse).
    let straighten: Vec<_> =
        posed.objects().objects().iter().map(|o| ratio_form(vistel_field::Density::Wyvill, o.threshold())).collect();
    for g in grids {
        let Some(straighten) = straighten.get(g.object) else {
            // (No such object: an empty surface keeps the meshes one per grid.)
            out.meshes.push(TriangleMesh::default());
            continue;
        };
        let field = |p: DVec3| posed.field_value(g.object, p);
        let sampling = Instant::now();
        let mask = g.near_mask();
        out.points += mask.iter().filter(|&&m| m).count();
        let values = sample_masked(&g.grid, &field, &mask);
        out.field_time += sampling.elapsed();
        let with_gradient = |p: DVec3| {
            let f = posed.field(g.object, p);
            (f.value, f.gradient)
        };
        out.meshes.push(crate::tetra::extract_refined_as(
            &g.grid,
            &values,
            (&with_gradient, &field),
            straighten,
            drawn,
        ));
    }
    out
}

/// Longest Newton step a region cut's vertex takes onto the surface, in cells
/// ([`onto_surface`]): a chord of a cell's triangle lies far less than that off the skin.
const CUT_STEP_CELLS: f64 = 0.1;

/// `p` moved onto object `object`'s surface by up to three Newton steps along the field's
/// gradient, each at most `max_step` long; where the gradient vanishes, `p` as it is.
fn onto_surface(posed: &PosedBody, object: usize, mut p: DVec3, max_step: f64) -> DVec3 {
    for _ in 0..3 {
        let f = posed.field(object, p);
        let g2 = f.gradient.length_squared();
        if g2.is_nan() || g2 <= 1e-18 || !f.value.is_finite() {
            break;
        }
        let step = -f.gradient * (f.value / g2);
        let len = step.length();
        if len.is_nan() || len <= 1e-7 {
            break;
        }
        p += step * (max_step / len).min(1.0);
    }
    p
}

/// Retained loops: the region each lies on, and its vertices.
type Loops = Vec<(usize, Vec<u32>)>;

/// An attempt before its region surfaces are made: the retained faces and their loops per
/// object, and the region grids to polygonize.
struct Prepared {
    regions: Vec<Vec<Zone>>,
    /// Per object: its retained faces so far, and its loops (region index, vertices).
    objects: Vec<(ShadedMesh, Loops)>,
    /// The region of each grid.
    region_of_grid: Vec<usize>,
    grids: Vec<RegionGrid>,
    /// The grids' cell.
    cell: f64,
    retained_triangles: usize,
    retained_area: f64,
}

/// Pass 1 of an attempt, per object: the retained faces (each segment's W moved with its
/// bone, then cut by the regions) and their loops; and the grids of the regions its surface
/// may enter; the regions grown by `growth` cells of the item's layout (the attempt's).
fn prepare(item: &BatchItem, zones: &[Zone], growth: f64, display: Option<f64>) -> Prepared {
    let cell = item.layout.cell;
    let grazing = posed_skin(item);
    let first = prepare_cut(item, zones, growth, display, &grazing, &[]);
    // A retained loop of a few vertices is where a region's boundary grazes the skin: the
    // region's surface there rarely makes a partner for it (another loop a few centimetres
    // off, or none), and the attempt fails. A ball over each such loop swallows the graze
    // into the region before anything is sampled (cheaper than the next attempt).
    let balls: Vec<Zone> = first
        .objects
        .iter()
        .flat_map(|(out, loops)| {
            loops.iter().filter(|(_, lp)| lp.len() <= SMALL_HOLE).map(|(_, lp)| {
                let pts: Vec<DVec3> = lp.iter().map(|&v| out.mesh.positions[v as usize]).collect();
                let c = pts.iter().sum::<DVec3>() / pts.len().max(1) as f64;
                let r = pts.iter().map(|p| p.distance(c)).fold(0.0, f64::max);
                Zone::ball(c, r + GRAZE_BALL_CELLS * cell)
            })
        })
        .chain(first.objects.iter().flat_map(|(out, loops)| {
            // Necks in each region's cut (see `crate::pinch`).
            (0..first.regions.len()).flat_map(move |ri| {
                let on: Vec<Vec<DVec3>> = loops
                    .iter()
                    .filter(|(reg, _)| *reg == ri)
                    .map(|(_, lp)| lp.iter().map(|&v| out.mesh.positions[v as usize]).collect())
                    .collect();
                crate::pinch::neck_balls(&on, cell)
            })
        }))
        .collect();
    // A retained loop that runs along two regions' boundaries is a band of kept skin between
    // them pinched to nothing somewhere (at fine cells, between the torso's region and the
    // shoulders'): each region's surface leaves a loop along its own side, neither of which
    // lies along the whole retained one, and the attempt fails. The two regions become one,
    // whose surface's boundary runs around the band as the retained loop does. Each pair is
    // named by a point on either boundary (the regions are made anew with the balls).
    let merges: Vec<(DVec3, DVec3)> = first
        .objects
        .iter()
        .flat_map(|(out, loops)| {
            let regions = &first.regions;
            loops.iter().filter_map(move |(reg, lp)| {
                let at = |v: u32| out.mesh.positions[v as usize];
                let other = lp.iter().map(|&v| at(v)).find(|&p| {
                    (0..regions.len())
                        .any(|r| r != *reg && union_distance(&regions[r], p).abs() < MERGE_TOUCH_CELLS * cell)
                })?;
                Some((at(*lp.first()?), other))
            })
        })
        .collect();
    if balls.is_empty() && merges.is_empty() {
        return first;
    }
    let mut more = zones.to_vec();
    more.extend(balls);
    prepare_cut(item, &more, growth, display, &grazing, &merges)
}

/// The posed skin for the faces it grazes (`crate::graze`): each segment's `W` with its
/// normals, moved with its bone (once per attempt: both of its cuts read it).
fn posed_skin(item: &BatchItem) -> Vec<(Aabb, Vec<(DVec3, DVec3)>)> {
    let BatchItem { body, layout, posed, .. } = *item;
    let skin = |bone: Bone, p: DVec3| {
        let (r, t) = posed.skinning(bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
        (r * p + t, r)
    };
    body.segments
        .iter()
        .zip(&layout.retained)
        .filter(|(s, _)| s.layer.is_none())
        .map(|(seg, r)| {
            let (_, rot) = skin(seg.bone, DVec3::ZERO);
            let points: Vec<(DVec3, DVec3)> = seg
                .primitive
                .shape()
                .positions()
                .iter()
                .zip(&r.normals)
                .map(|(&p, &n)| (skin(seg.bone, p).0, rot * n))
                .collect();
            (Aabb::from_points(points.iter().map(|p| p.0)), points)
        })
        .collect()
}

/// How near (cells) a retained loop's vertex must lie to a region's boundary to be on it (a
/// loop's vertices are cut on a boundary's zero set; see [`prepare`]).
const MERGE_TOUCH_CELLS: f64 = 0.01;

/// The regions of `regions` (lists of zones) with the pairs `merges` names — a point on
/// each one's boundary, each taken to the region whose boundary passes nearest — made one.
#[cfg(test)]
fn merge_regions(regions: Vec<Vec<Zone>>, merges: &[(DVec3, DVec3)]) -> Vec<Vec<Zone>> {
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

/// How far past a grazing retained loop the ball that swallows it reaches, in cells (in the
/// bench's 132 seated participant-frames: 12 second attempts without the balls, 8 at one
/// cell, 5 at 1.5 and at 2–3 cells).
const GRAZE_BALL_CELLS: f64 = 1.5;

/// [`prepare`] for one set of zones: the retained faces cut by their regions (those
/// `merges` names made one, see [`merge_regions`]), and the grids.
fn prepare_cut(
    item: &BatchItem,
    zones: &[Zone],
    growth: f64,
    display: Option<f64>,
    grazing: &crate::graze::SkinPatches,
    merges: &[(DVec3, DVec3)],
) -> Prepared {
    let BatchItem { body, layout, posed, .. } = *item;
    let (cell, extra) = (layout.cell, growth * layout.cell);
    // The collapsed retained faces, when the surfaces are drawn at the share they were made for.
    let display = display.is_some_and(|share| (share - layout.display_share).abs() < 1e-12);
    let skin = |bone: Bone, p: DVec3| {
        let (r, t) = posed.skinning(bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
        (r * p + t, r)
    };
    let (mut retained_triangles, mut retained_area) = (0, 0.0);
    let posed_regions = regions_of(zones, extra, REGION_GAP_CELLS * cell, grazing, cell, merges);
    let all_zones: Vec<(Zone, Aabb)> = posed_regions.iter().flatten().map(|z| (*z, z.bounds())).collect();
    let mut objects = Vec::with_capacity(body.objects.len());
    let mut grids: Vec<(usize, RegionGrid)> = Vec::new();
    for (oi, obj) in body.objects.iter().enumerate() {
        let mut out = ShadedMesh { name: obj.name.clone(), ..Default::default() };
        let mut loops: Vec<(usize, Vec<u32>)> = Vec::new();
        for &si in &obj.segments {
            let seg = &body.segments[si];
            if seg.layer.is_some() {
                continue;
            }
            let r = &layout.retained[si];
            let w = seg.primitive.shape();
            let (rest, triangles, of_w) = match r.display.as_ref().filter(|_| display) {
                Some(d) => (&d.positions[..], &d.triangles[..], Some(&d.of_w[..])),
                None => (w.positions(), w.triangles(), None),
            };
            // A vertex's index in W, for its normal and colour.
            let in_w = |v: u32| of_w.map_or(v, |m| m[v as usize]) as usize;
            let moved = TriangleMesh {
                positions: rest.iter().map(|&p| skin(seg.bone, p).0).collect(),
                triangles: triangles.to_vec(),
            };
            let (_, rot) = skin(seg.bone, DVec3::ZERO);
            // Only the pieces that can reach this segment cut it.
            let reach = Aabb::from_points(moved.positions.iter().copied()).expanded(1e-6);
            let near: Vec<Zone> =
                all_zones.iter().filter(|(_, b)| !b.intersection(reach).is_empty()).map(|(z, _)| *z).collect();
            let kept = clip_signed_sided(&moved, &|p| union_contains(&near, p), &|p| union_distance(&near, p), false);
            let base = out.mesh.positions.len() as u32;
            for (&p, o) in kept.mesh.positions.iter().zip(&kept.origin) {
                out.mesh.positions.push(p);
                let (n, c) = match *o {
                    crate::clip::Origin::Vertex(v) => (rot * r.normals[in_w(v)], r.colors[in_w(v)]),
                    crate::clip::Origin::Cut(a, b, t) => {
                        let (a, b) = (in_w(a), in_w(b));
                        (
                            (rot * r.normals[a].lerp(r.normals[b], t)).normalize_or(DVec3::Y),
                            r.colors[a].lerp(r.colors[b], t),
                        )
                    }
                };
                out.normals.push(n);
                out.colors.push(c);
            }
            out.mesh.triangles.extend(kept.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
            retained_triangles += kept.mesh.triangles.len();
            retained_area += kept.mesh.area();
            for lp in &kept.loops {
                // A loop runs along one region's boundary: the region whose boundary passes
                // through its first vertex (every other one is off it).
                let p = lp.first().map_or(DVec3::ZERO, |&v| kept.mesh.positions[v as usize]);
                let off = |ri: usize| union_distance(&posed_regions[ri], p).abs();
                let reg = (0..posed_regions.len()).min_by(|&x, &y| off(x).total_cmp(&off(y))).unwrap_or(0);
                loops.push((reg, lp.iter().map(|v| v + base).collect()));
            }
        }
        for (ri, region) in posed_regions.iter().enumerate() {
            let bounds = region.iter().fold(Aabb::EMPTY, |bx, z| bx.union(z.bounds()));
            // Only where this object can have surface.
            let bounds = bounds.intersection(posed.objects().objects()[oi].bounds());
            if !bounds.is_empty() {
                // Half a cell off the bounds: a box's face on a grid plane would put the
                // extracted vertices exactly on the cut (zero-area triangles).
                let grid = Grid::covering(bounds.min - DVec3::splat(0.5 * cell), bounds.max, cell);
                grids.push((ri, RegionGrid { object: oi, grid, region: region.clone() }));
            }
        }
        objects.push((out, loops));
    }
    let (region_of_grid, grids) = grids.into_iter().unzip();
    Prepared { regions: posed_regions, objects, region_of_grid, grids, cell, retained_triangles, retained_area }
}

/// Pass 2 of an attempt, per object: each region's surface (`meshes`, one per grid of
/// `prep`) cut to the region and zippered to the retained loops that lie on that region's
/// boundary; and per object the region vertices, not shaded yet (their normals and colours
/// zero until then).
fn finish(prep: Prepared, meshes: Vec<TriangleMesh>, posed: &PosedBody) -> (Polygonized, Vec<Vec<u32>>) {
    let Prepared { regions: posed_regions, objects, region_of_grid, grids, cell, retained_triangles, retained_area } =
        prep;
    let mut result = Polygonized { retained_triangles, retained_area, ..Default::default() };
    let mut unshaded = Vec::with_capacity(objects.len());
    for (oi, (mut out, loops)) in objects.into_iter().enumerate() {
        let mut pending = Vec::new();
        let mut unmatched: Vec<Vec<u32>> = Vec::new();
        for ((&ri, job), mt) in region_of_grid.iter().zip(&grids).zip(&meshes).filter(|((_, g), _)| g.object == oi) {
            let has_loops = loops.iter().any(|(reg, _)| *reg == ri);
            if mt.triangles.is_empty() && !has_loops {
                continue;
            }
            result.cells += job.grid.cell_count();
            let zones = &posed_regions[ri];
            let mut piece = clip_signed_sided(mt, &|p| union_contains(zones, p), &|p| union_distance(zones, p), true);
            // A cut vertex lies on a chord of the region's surface: onto the surface.
            let cuts: Vec<usize> =
                (0..piece.origin.len()).filter(|&v| matches!(piece.origin[v], crate::clip::Origin::Cut(..))).collect();
            let step = CUT_STEP_CELLS * cell;
            let moved: Vec<DVec3> =
                cuts.par_iter().map(|&v| onto_surface(posed, oi, piece.mesh.positions[v], step)).collect();
            for (&v, p) in cuts.iter().zip(moved) {
                piece.mesh.positions[v] = p;
            }
            let base = out.mesh.positions.len() as u32;
            pending.extend(base..base + piece.mesh.positions.len() as u32);
            out.mesh.positions.extend_from_slice(&piece.mesh.positions);
            out.normals.resize(out.mesh.positions.len(), DVec3::ZERO);
            out.colors.resize(out.mesh.positions.len(), DVec4::ZERO);
            out.mesh.triangles.extend(piece.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
            result.generated_triangles += piece.mesh.triangles.len();
            // Match retained loops of this region with the piece's loops by centroid.
            let centroid = |pts: &[DVec3]| pts.iter().sum::<DVec3>() / pts.len().max(1) as f64;
            let mut piece_loops: Vec<(DVec3, Vec<u32>)> = piece
                .loops
                .iter()
                .map(|lp| {
                    let pts: Vec<DVec3> = lp.iter().map(|&v| piece.mesh.positions[v as usize]).collect();
                    (centroid(&pts), lp.iter().map(|v| v + base).collect())
                })
                .collect();
            for (_, lp) in loops.iter().filter(|(reg, _)| *reg == ri) {
                let pts: Vec<DVec3> = lp.iter().map(|&v| out.mesh.positions[v as usize]).collect();
                let c = centroid(&pts);
                let Some(best) = (0..piece_loops.len())
                    .min_by(|&a, &b| (piece_loops[a].0 - c).length().total_cmp(&(piece_loops[b].0 - c).length()))
                else {
                    unmatched.push(lp.clone());
                    continue;
                };
                // The nearest loop must lie along this one (both run on the same region
                // boundary over the same surface): zipping loops apart would bridge empty
                // space with a strip that is closed but wrong.
                let gap = pts
                    .iter()
                    .map(|p| {
                        piece_loops[best]
                            .1
                            .iter()
                            .map(|&v| (out.mesh.positions[v as usize] - *p).length())
                            .fold(f64::INFINITY, f64::min)
                    })
                    .fold(0.0, f64::max);
                if gap > SEAM_REACH_CELLS * job.grid.cell {
                    unmatched.push(lp.clone());
                    continue;
                }
                let (_, other) = piece_loops.swap_remove(best);
                let pos = |v: u32| out.mesh.positions[v as usize];
                let strip = zip(lp, &pos, &other, &pos);
                result.generated_triangles += strip.len();
                out.mesh.triangles.extend(strip.into_iter().map(|t| {
                    t.map(|s| match s {
                        Side::A(v) | Side::B(v) => v,
                    })
                }));
            }
            unmatched.extend(piece_loops.into_iter().map(|(_, lp)| lp));
        }
        // A loop left without a partner bounds a sliver where the region's boundary grazes
        // the surface (a tiny dome of one side poking across it): drop the sliver. A large
        // component without a partner is a real failure and is counted.
        result.unmatched_loops += drop_slivers(&mut out.mesh, &unmatched, SMALL_HOLE_CELLS * cell);
        mend_flat_triangles(&mut out.mesh, FLAT_COLLAPSE_CELLS * cell);
        out.cells = result.cells;
        result.meshes.push(out);
        unshaded.push(pending);
    }
    (result, unshaded)
}

/// The region pieces in `posed`, which each attempt grows and groups: the layout's pieces
/// moved with their bones; at each joint bent beyond what its box was sized for (a seated
/// hip or knee, an elbow past [`BLEND_RANGE_DEGREES`]), a box in the parent's frame holding
/// every point where the two segments change each other in this very pose — measured as at
/// load time, on the posed `W`s — so the kept faces outside stay exactly on the surface; and
/// a box around where any two segments of one object touch in the pose away from a joint.
/// The new boxes get the margin of the layout's cell, as its pieces did.
pub fn posed_zones(body: &Body, layout: &Layout, posed: &PosedBody) -> Vec<Zone> {
    posed_zones_with(body, layout, posed, true)
}

/// [`posed_zones`]; `skip` false tests every vertex of every `W` instead of skipping those
/// that cannot grow a box (the same zones, for the test that says so).
fn posed_zones_with(body: &Body, layout: &Layout, posed: &PosedBody, skip: bool) -> Vec<Zone> {
    let cell = layout.cell;
    let transform = |bone: Bone| posed.skinning(bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
    let mut zones: Vec<Zone> = layout
        .pieces
        .iter()
        .map(|b| {
            let (r, t) = transform(b.bone);
            b.zone.moved(r, t)
        })
        .collect();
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

/// Whether `p` lies inside one of `zones`: `union_distance(zones, p) < 0`, stopping at the
/// first zone that holds it.
fn union_contains(zones: &[Zone], p: DVec3) -> bool {
    // A zone holding `p` has it inside its bounding ball (as `union_distance` tests).
    zones.iter().any(|z| (p - z.centre()).length() - z.bounding_radius() < 0.0 && z.distance(p) < 0.0)
}

/// Signed distance to the union of `zones` (negative inside; the minimum of theirs).
fn union_distance(zones: &[Zone], p: DVec3) -> f64 {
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
fn find(root: &mut [usize], mut i: usize) -> usize {
    while root[i] != i {
        root[i] = root[root[i]];
        i = root[i];
    }
    i
}

/// Groups of pieces that overlap or come within `gap` of each other (connected components),
/// as indices into `zones`. Kept skin narrower than the gap between two pieces would be a
/// sliver whose seam loops run along both pieces' boundaries, so such pieces share a region.
fn group_overlapping(zones: &[Zone], gap: f64) -> Vec<Vec<usize>> {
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
fn regions_of(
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
struct Found {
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
fn touching(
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

/// Most triangles a grazing sliver may have.
const SLIVER_TRIANGLES: usize = 400;
/// Most vertices of a grazing hole that is capped whatever its size.
const SMALL_HOLE: usize = 12;
/// A hole with more vertices is capped when it spans less than this many cells (its bounding
/// box's diagonal): a boundary grazing the surface along a fold cuts many short edges there.
const SMALL_HOLE_CELLS: f64 = 1.5;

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
fn mend_flat_triangles(mesh: &mut TriangleMesh, max_edge: f64) {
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
fn flip_flat_triangles(mesh: &mut TriangleMesh) -> bool {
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
const FLAT_COLLAPSE_CELLS: f64 = 0.5;

/// The flat triangles a flip cannot mend: where the two loops and the faces beside them all
/// run along one line (CesiumMan's flat chest cut by a box face), the neighbour across the
/// long edge is flat too, and so would both halves be. Such a triangle goes with one of its
/// edges (the shortest first, at most `max_edge` long): the edge's first vertex moves onto
/// the other — along the line, on the surface — and the two triangles on the edge go.
/// Made only where the mesh stays a closed, oriented 2-manifold (the two vertices share
/// exactly the neighbours opposite their edge) and no triangle the move changes turns
/// over or loses its area. The vertex that moved is left unused. A mesh without a flat
/// triangle is left as it is after one pass over its triangles.
fn collapse_flat_triangles(mesh: &mut TriangleMesh, max_edge: f64) {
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
fn drop_slivers(mesh: &mut TriangleMesh, loops: &[Vec<u32>], small: f64) -> usize {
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

/// How far from closed a result is.
struct Defects {
    /// Open seams.
    seams: usize,
    /// Open, non-manifold and misoriented edges over all meshes.
    edges: usize,
    /// Degenerate (zero-area) triangles over all meshes.
    degenerate: usize,
    /// What [`watertight`] says.
    closed: bool,
}

impl Defects {
    /// Open seams first, then bad edges, then degenerate triangles (an attempt that only
    /// degenerates is not closed: a later one without them is better).
    fn rank(&self) -> (usize, usize, usize) {
        (self.seams, self.edges, self.degenerate)
    }
}

/// Checks every mesh of `p` once.
fn defects(p: &Polygonized) -> Defects {
    let stats: Vec<_> = p.meshes.iter().map(|m| check(&m.mesh)).collect();
    Defects {
        seams: p.unmatched_loops,
        edges: stats.iter().map(|s| s.boundary_edges + s.non_manifold_edges + s.misoriented_edges).sum(),
        degenerate: stats.iter().map(|s| s.degenerate_triangles).sum(),
        closed: p.unmatched_loops == 0 && stats.iter().all(|s| s.is_watertight()),
    }
}

impl Polygonized {
    /// The surface area of all its meshes, m².
    pub fn area(&self) -> f64 {
        self.meshes.iter().map(|m| m.mesh.area()).sum()
    }

    /// The share of the surface's area that is retained faces.
    pub fn retained_area_fraction(&self) -> f64 {
        let area = self.area();
        if area > 0.0 { self.retained_area / area } else { 0.0 }
    }
}

/// Convenience: polygonize and check every object; returns the worst stats.
pub fn watertight(p: &Polygonized) -> bool {
    p.unmatched_loops == 0 && p.meshes.iter().all(|m| check(&m.mesh).is_watertight())
}

#[cfg(test)]
mod tests {
    use super::{
        Defects, Layout, collapse_flat_triangles, flip_flat_triangles, merge_regions, posed_zones_with, regions_of,
    };
    use crate::check;
    use crate::tetra::TriangleMesh;
    use crate::zone::Zone;
    use glam::DVec3;

    /// Regions named by a point on either boundary become one, chains of pairs join all
    /// their regions, and a pair naming one region twice changes nothing.
    #[test]
    fn pieces_grown_near_another_region_join_it() {
        // A and B come within the gap of each other and grow until they overlap; B grown
        // comes within the gap of C, which joins their region and grows too.
        let ball = |x: f64| Zone::ball(DVec3::new(x, 0.0, 0.0), 0.05);
        let (cell, gap) = (0.01, 0.02);
        let zones = [ball(0.0), ball(0.115), ball(0.236)];
        let regions = regions_of(&zones, 0.0, gap, &[], cell, &[]);
        assert_eq!(regions.len(), 1, "{regions:?}");
        let r = &regions[0];
        assert!(r[0].near(&r[1], 0.0) && r[1].near(&r[2], 0.0), "{r:?}");
        // Farther apart, C stays a region of its own.
        let regions = regions_of(&[ball(0.0), ball(0.115), ball(0.26)], 0.0, gap, &[], cell, &[]);
        assert_eq!(regions.len(), 2, "{regions:?}");
    }

    #[test]
    fn regions_a_loop_runs_along_are_merged() {
        let ball = |x: f64| Zone::ball(DVec3::new(x, 0.0, 0.0), 0.1);
        let regions = vec![vec![ball(0.0)], vec![ball(1.0)], vec![ball(2.0)], vec![ball(3.0)]];
        let on = |x: f64| DVec3::new(x + 0.1, 0.0, 0.0);
        assert_eq!(merge_regions(regions.clone(), &[]), regions);
        assert_eq!(merge_regions(regions.clone(), &[(on(1.0), DVec3::new(1.0, 0.1, 0.0))]), regions);
        let merged = merge_regions(regions.clone(), &[(on(0.0), on(2.0))]);
        assert_eq!(merged, vec![vec![ball(0.0), ball(2.0)], vec![ball(1.0)], vec![ball(3.0)]]);
        let chained = merge_regions(regions, &[(on(3.0), on(1.0)), (on(1.0), on(0.0))]);
        assert_eq!(chained, vec![vec![ball(0.0), ball(1.0), ball(3.0)], vec![ball(2.0)]]);
    }

    /// A tetrahedron whose face `ADB` is split at the middle `m` of `AB`, the seam closed by
    /// the flat triangle `(A, m, B)` (what the zipper makes where two loops run along one
    /// line): closed and oriented, but degenerate — until the flip, which splits `ABC` at `m`
    /// instead.
    #[test]
    fn a_flat_zipper_triangle_is_flipped_into_its_neighbour() {
        let (a, b, c, d) = (0u32, 1, 2, 3);
        let m = 4;
        let positions = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(0.37, 0.0, 0.0)];
        let triangles = vec![[a, b, c], [a, c, d], [b, d, c], [a, d, m], [m, d, b], [a, m, b]];
        let mut mesh = TriangleMesh { positions, triangles };
        let before = check(&mesh);
        assert_eq!(before.degenerate_triangles, 1, "{before:?}");
        assert_eq!(before.boundary_edges + before.non_manifold_edges + before.misoriented_edges, 0);
        flip_flat_triangles(&mut mesh);
        let after = check(&mesh);
        assert!(after.is_watertight(), "{after:?}");
        assert_eq!(mesh.triangles.len(), 6, "the same triangles, two of them redrawn");
        assert!((after.volume - before.volume).abs() < 1e-15 && (after.area - before.area).abs() < 1e-15);
        // A mesh without a flat triangle is left as it is.
        let kept = mesh.clone();
        flip_flat_triangles(&mut mesh);
        assert_eq!(mesh, kept);
    }

    /// Two flat triangles back to back on one line `p, m, r, q` (what is left where the loops
    /// and the faces beside them all run along that line): no flip mends them — both halves
    /// would be flat — so each goes with its shortest edge, and a tetrahedron is left.
    #[test]
    fn flat_triangles_back_to_back_go_with_their_shortest_edges() {
        let (p, q, m, r, c, d) = (0u32, 1, 2, 3, 4, 5);
        let positions = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.3, 0.0, 0.0),
            DVec3::new(0.6, 0.0, 0.0),
            DVec3::new(0.5, 1.0, 0.2),
            DVec3::new(0.5, -1.0, 0.2),
        ];
        let triangles = vec![[p, q, m], [q, p, r], [p, m, c], [m, q, c], [r, p, d], [q, r, d], [p, c, d], [c, q, d]];
        let mut mesh = TriangleMesh { positions, triangles };
        let before = check(&mesh);
        assert_eq!(before.degenerate_triangles, 2, "{before:?}");
        assert_eq!(before.boundary_edges + before.non_manifold_edges + before.misoriented_edges, 0, "{before:?}");
        let kept = mesh.clone();
        flip_flat_triangles(&mut mesh);
        assert_eq!(mesh, kept, "no flip helps here");
        // Not when the edges are longer than allowed.
        collapse_flat_triangles(&mut mesh, 0.2);
        assert_eq!(mesh, kept);
        collapse_flat_triangles(&mut mesh, 0.5);
        let after = check(&mesh);
        assert!(after.is_watertight(), "{after:?}");
        assert_eq!(mesh.triangles.len(), 4, "a tetrahedron");
        assert!((after.volume.abs() - before.volume.abs()).abs() < 1e-12, "the same solid");
    }

    /// Of two attempts with no open seam and no bad edge, the one without degenerate
    /// triangles is the better: it is closed, the other is not.
    #[test]
    fn a_degenerate_attempt_ranks_below_a_clean_one() {
        let clean = Defects { seams: 0, edges: 0, degenerate: 0, closed: true };
        let sliver = Defects { seams: 0, edges: 0, degenerate: 1, closed: false };
        let open = Defects { seams: 1, edges: 0, degenerate: 0, closed: false };
        assert!(clean.rank() < sliver.rank());
        assert!(sliver.rank() < open.rank(), "an open seam is worse than a sliver");
    }

    /// The posed zones come out bit for bit the same whether the vertices that cannot grow
    /// a box are skipped or every one is tested: at rest, with an arm swung across the chest
    /// (a hand against the body), deep elbow and knee flexion, and a twisted neck, at two
    /// cells.
    #[test]
    fn skipping_the_vertices_inside_a_box_leaves_the_zones_as_they_are() {
        use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
        use vistel_humanoid::{Bone, Motion};
        let body = Body::procedural(BodyParams::default()).expect("default body");
        let poses: Vec<Vec<(Bone, Motion, f32)>> = vec![
            vec![],
            vec![
                (Bone::LeftUpperArm, Motion::Flexion, 90.0),
                (Bone::LeftUpperArm, Motion::Abduction, 30.0),
                (Bone::LeftLowerArm, Motion::Flexion, 130.0),
            ],
            vec![
                (Bone::RightLowerArm, Motion::Flexion, 150.0),
                (Bone::LeftLowerLeg, Motion::Flexion, 140.0),
                (Bone::RightUpperLeg, Motion::Flexion, 90.0),
            ],
            vec![
                (Bone::Neck, Motion::Twist, 40.0),
                (Bone::Head, Motion::Flexion, 30.0),
                (Bone::Spine, Motion::Flexion, 20.0),
            ],
        ];
        let mut grown = 0;
        for cell in [0.02, 0.035] {
            let layout = Layout::new(&body, cell);
            for moves in &poses {
                let mut pose = Pose::rest(glam::Vec3::ZERO);
                for &(b, m, d) in moves {
                    pose.set_motion(b, m, d).expect("in range");
                }
                let posed = PosedBody::new(&body, &pose).expect("poses");
                let (fast, all) =
                    (posed_zones_with(&body, &layout, &posed, true), posed_zones_with(&body, &layout, &posed, false));
                grown += all.len() - layout.pieces.len();
                assert_eq!(fast, all, "{moves:?} at {cell}");
            }
        }
        // The poses grow boxes past the layout's (else nothing was compared).
        assert!(grown >= 8, "{grown} zones grown");
    }
}
