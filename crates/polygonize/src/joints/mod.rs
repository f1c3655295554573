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
//!
//! **The code.** This module runs the attempts (`prepare`, the surfaces, `finish`);
//! `layout` sizes the rest-pose pieces and keeps the retained faces outside them; `regions`
//! poses the pieces, adds those measured in the pose and groups them into regions; `grids`
//! holds the region grids and what makes their surfaces; `mend` drops grazing slivers and
//! mends flat triangles after the zipper.

use crate::clip::{Side, clip_signed_sided, zip};
use crate::tetra::{Grid, TriangleMesh};
use crate::zone::Zone;
use crate::{ShadedMesh, check};
use glam::{DVec3, DVec4};
use rayon::prelude::*;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, Pose, PosedBody};
use vistel_field::Aabb;
use vistel_humanoid::Bone;

mod grids;
mod layout;
mod mend;
mod regions;

pub use grids::{CpuSurfaces, DrawnSurfaces, RegionGrid, RegionSurfaces, Surfaces};
pub use layout::{
    BLEND_RANGE_DEGREES, Coverage, DisplayShape, LAYER_DETAIL_CELLS, Layout, Piece, PieceCoverage, Retained,
};
use mend::{FLAT_COLLAPSE_CELLS, SMALL_HOLE, SMALL_HOLE_CELLS, drop_slivers, mend_flat_triangles};
pub use regions::posed_zones;
use regions::{regions_of, union_contains, union_distance};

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

/// Longest edge of the retained faces, in cells, that a region's boundary may cross
/// (longer ones near a boundary are split first, [`crate::split`]: `W`'s facets are 2–7 cm
/// across, wider than a band of kept skin a few fine cells wide). Measured over the ten
/// poses of `docs/results.md` at 5 mm (attempts 14, 10, 10, 10 at 1, 1.5, 2, 3 cells) and
/// the four-participant meeting at 1 cm, 7.5 mm and 5 mm (1.00, 1.00, 1.33 attempts a
/// participant at 1.5 cells; 1.21, 1.04, 1.33 at 2; 1.21, 1.04, 1.38 at 3). At 2 cm it
/// splits almost nothing (five more triangles in the meeting's four participants).
const SPLIT_CELLS: f64 = 1.5;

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
    /// Segments whose cut was taken from the first cut of the attempt (see [`SegmentCut`]).
    #[cfg_attr(not(test), expect(dead_code, reason = "what the tests see of the reuse"))]
    reused_cuts: usize,
}

/// Pass 1 of an attempt, per object: the retained faces (each segment's W moved with its
/// bone, then cut by the regions) and their loops; and the grids of the regions its surface
/// may enter; the regions grown by `growth` cells of the item's layout (the attempt's).
fn prepare(item: &BatchItem, zones: &[Zone], growth: f64, display: Option<f64>) -> Prepared {
    let cell = item.layout.cell;
    let grazing = posed_skin(item);
    let (first, cuts) = prepare_cut(item, zones, growth, display, &grazing, &[], Vec::new());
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
    prepare_cut(item, &more, growth, display, &grazing, &merges, cuts).0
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

/// How far past a grazing retained loop the ball that swallows it reaches, in cells (in the
/// bench's 132 seated participant-frames: 12 second attempts without the balls, 8 at one
/// cell, 5 at 1.5 and at 2–3 cells).
const GRAZE_BALL_CELLS: f64 = 1.5;

/// One segment's retained faces cut by the regions near it (in the pose), with the zones
/// that cut it: a second cut of the same attempt whose zones near the segment are the same
/// takes it as it is (the cut is a function of the moved `W` and those zones alone).
struct SegmentCut {
    /// The zones that reach the segment, in the order they were tested.
    near: Vec<Zone>,
    /// The kept faces, their normals (posed) and colours.
    mesh: ShadedMesh,
    /// Its loops, as vertex indices of `mesh`.
    loops: Vec<Vec<u32>>,
    /// Area of the kept faces, m².
    area: f64,
}

/// [`prepare`] for one set of zones: the retained faces cut by their regions (those
/// `merges` names made one, see [`merge_regions`]), and the grids; with each segment's cut,
/// by segment index, for a second call. `earlier` holds the cuts of a first call (or
/// nothing): a segment whose near zones are the same is not cut again.
fn prepare_cut(
    item: &BatchItem,
    zones: &[Zone],
    growth: f64,
    display: Option<f64>,
    grazing: &crate::graze::SkinPatches,
    merges: &[(DVec3, DVec3)],
    mut earlier: Vec<Option<SegmentCut>>,
) -> (Prepared, Vec<Option<SegmentCut>>) {
    let BatchItem { body, layout, posed, .. } = *item;
    let (cell, extra) = (layout.cell, growth * layout.cell);
    // The collapsed retained faces, when the surfaces are drawn at the share they were made for.
    let display = display.is_some_and(|share| (share - layout.display_share).abs() < 1e-12);
    let (mut retained_triangles, mut retained_area) = (0, 0.0);
    let posed_regions = regions_of(zones, extra, REGION_GAP_CELLS * cell, grazing, cell, merges);
    let all_zones: Vec<(Zone, Aabb)> = posed_regions.iter().flatten().map(|z| (*z, z.bounds())).collect();
    let mut cuts: Vec<Option<SegmentCut>> = (0..body.segments.len()).map(|_| None).collect();
    let mut reused_cuts = 0;
    let mut objects = Vec::with_capacity(body.objects.len());
    let mut grids: Vec<(usize, RegionGrid)> = Vec::new();
    for (oi, obj) in body.objects.iter().enumerate() {
        let mut out = ShadedMesh { name: obj.name.clone(), ..Default::default() };
        let mut loops: Vec<(usize, Vec<u32>)> = Vec::new();
        for &si in &obj.segments {
            if body.segments.get(si).is_none_or(|s| s.layer.is_some()) {
                continue;
            }
            let (moved, triangles, of_w) = moved_faces(item, si, display);
            // Only the pieces that can reach this segment cut it.
            let reach = Aabb::from_points(moved.iter().copied()).expanded(1e-6);
            let near: Vec<Zone> =
                all_zones.iter().filter(|(_, b)| !b.intersection(reach).is_empty()).map(|(z, _)| *z).collect();
            let cut = match earlier.get_mut(si).and_then(Option::take) {
                Some(c) if c.near == near => {
                    reused_cuts += 1;
                    c
                }
                _ => {
                    cut_segment(item, si, TriangleMesh { positions: moved, triangles: triangles.to_vec() }, of_w, near)
                }
            };
            let base = out.mesh.positions.len() as u32;
            out.mesh.positions.extend_from_slice(&cut.mesh.mesh.positions);
            out.normals.extend_from_slice(&cut.mesh.normals);
            out.colors.extend_from_slice(&cut.mesh.colors);
            out.mesh.triangles.extend(cut.mesh.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
            retained_triangles += cut.mesh.mesh.triangles.len();
            retained_area += cut.area;
            for lp in &cut.loops {
                // A loop runs along one region's boundary: the region whose boundary passes
                // through its first vertex (every other one is off it).
                let p = lp.first().map_or(DVec3::ZERO, |&v| cut.mesh.mesh.positions[v as usize]);
                let off = |ri: usize| union_distance(&posed_regions[ri], p).abs();
                let reg = (0..posed_regions.len()).min_by(|&x, &y| off(x).total_cmp(&off(y))).unwrap_or(0);
                loops.push((reg, lp.iter().map(|v| v + base).collect()));
            }
            cuts[si] = Some(cut);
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
    let prepared = Prepared {
        regions: posed_regions,
        objects,
        region_of_grid,
        grids,
        cell,
        retained_triangles,
        retained_area,
        reused_cuts,
    };
    (prepared, cuts)
}

/// Segment `si`'s faces to be cut in the pose (its `W`, or its display shape where
/// `display`: the surfaces are drawn at the share the layout collapsed them for): the
/// positions moved with its bone, the triangles, and per vertex its index in `W` (none: the
/// same).
fn moved_faces<'a>(item: &BatchItem<'a>, si: usize, display: bool) -> (Vec<DVec3>, &'a [[u32; 3]], Option<&'a [u32]>) {
    let BatchItem { body, layout, posed, .. } = *item;
    let seg = &body.segments[si];
    let w = seg.primitive.shape();
    let (rest, triangles, of_w) = match layout.retained[si].display.as_ref().filter(|_| display) {
        Some(d) => (&d.positions[..], &d.triangles[..], Some(&d.of_w[..])),
        None => (w.positions(), w.triangles(), None),
    };
    let (r, t) = posed.skinning(seg.bone.index()).unwrap_or((glam::DQuat::IDENTITY, DVec3::ZERO));
    (rest.iter().map(|&p| r * p + t).collect(), triangles, of_w)
}

/// Segment `si`'s faces `moved` into the pose ([`moved_faces`]; `of_w` their `W` indices)
/// cut by the zones `near` it: what stays outside them, shaded, and its loops.
fn cut_segment(
    item: &BatchItem,
    si: usize,
    mut moved: TriangleMesh,
    of_w: Option<&[u32]>,
    near: Vec<Zone>,
) -> SegmentCut {
    let BatchItem { body, layout, posed, .. } = *item;
    let seg = &body.segments[si];
    let r = &layout.retained[si];
    let cell = layout.cell;
    let rot = posed.skinning(seg.bone.index()).map_or(glam::DQuat::IDENTITY, |(r, _)| r);
    // A vertex's index in W, for its normal and colour.
    let in_w = |v: u32| of_w.map_or(v, |m| m[v as usize]) as usize;
    // Each vertex's normal (rest frame) and colour: W's for its own vertices, and for the
    // midpoints of the edges split where the cut may cross them twice (`crate::split`) their
    // parents' means, kept in `added`.
    let own = moved.positions.len();
    let attribute = |added: &[(DVec3, DVec4)], v: u32| match (v as usize).checked_sub(own) {
        None => (r.normals[in_w(v)], r.colors[in_w(v)]),
        Some(i) => added[i],
    };
    let split = crate::split::split_near(&mut moved, SPLIT_CELLS * cell, &|p| union_distance(&near, p));
    let mut added: Vec<(DVec3, DVec4)> = Vec::with_capacity(split.len());
    for (a, b) in split {
        let ((na, ca), (nb, cb)) = (attribute(&added, a), attribute(&added, b));
        added.push(((na + nb).normalize_or(na), 0.5 * (ca + cb)));
    }
    let attributes = |v: u32| attribute(&added, v);
    let kept = clip_signed_sided(&moved, &|p| union_contains(&near, p), &|p| union_distance(&near, p), false);
    let mut mesh = ShadedMesh::default();
    for o in &kept.origin {
        let (n, c) = match *o {
            crate::clip::Origin::Vertex(v) => {
                let (n, c) = attributes(v);
                (rot * n, c)
            }
            crate::clip::Origin::Cut(a, b, t) => {
                let ((na, ca), (nb, cb)) = (attributes(a), attributes(b));
                ((rot * na.lerp(nb, t)).normalize_or(DVec3::Y), ca.lerp(cb, t))
            }
        };
        mesh.normals.push(n);
        mesh.colors.push(c);
    }
    let area = kept.mesh.area();
    mesh.mesh = kept.mesh;
    SegmentCut { near, mesh, loops: kept.loops, area }
}

/// Pass 2 of an attempt, per object: each region's surface (`meshes`, one per grid of
/// `prep`) cut to the region and zippered to the retained loops that lie on that region's
/// boundary; and per object the region vertices, not shaded yet (their normals and colours
/// zero until then).
fn finish(prep: Prepared, meshes: Vec<TriangleMesh>, posed: &PosedBody) -> (Polygonized, Vec<Vec<u32>>) {
    let mut result = Polygonized {
        retained_triangles: prep.retained_triangles,
        retained_area: prep.retained_area,
        ..Default::default()
    };
    let Prepared { regions: posed_regions, objects, region_of_grid, grids, cell, .. } = prep;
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
    use super::mend::{collapse_flat_triangles, flip_flat_triangles};
    use super::regions::{merge_regions, posed_zones_with};
    use super::{Defects, Layout, regions_of};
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
                grown += all.len() - super::regions::moved_pieces(&layout, &posed).len();
                assert_eq!(fast, all, "{moves:?} at {cell}");
            }
        }
        // The poses grow boxes past the layout's (else nothing was compared).
        assert!(grown >= 8, "{grown} zones grown");
    }

    /// A second cut of an attempt hands back, as they were, the cuts of the segments whose
    /// near zones did not change, and cuts the others again: the same retained faces and
    /// loops as cutting every segment afresh.
    #[test]
    fn a_second_cut_recuts_only_the_segments_its_new_zones_reach() {
        use super::{BatchItem, posed_skin, prepare_cut};
        use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
        use vistel_humanoid::{Bone, Motion};
        let body = Body::procedural(BodyParams::default()).expect("default body");
        let layout = Layout::new(&body, 0.02);
        let mut pose = Pose::rest(glam::Vec3::ZERO);
        pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 60.0).expect("in range");
        pose.set_motion(Bone::RightLowerLeg, Motion::Flexion, 80.0).expect("in range");
        let posed = PosedBody::new(&body, &pose).expect("poses");
        let item = BatchItem { body: &body, layout: &layout, posed: &posed, avatar: 0 };
        let zones = super::regions::posed_zones(&body, &layout, &posed);
        let grazing = posed_skin(&item);
        let (_, cuts) = prepare_cut(&item, &zones, 0.0, None, &grazing, &[], Vec::new());
        // A ball over the left hand: the hand's and forearm's cuts change, the legs' do not.
        let hand = body.segments.iter().find(|s| s.bone == Bone::LeftHand && s.layer.is_none()).expect("a hand");
        let (r, t) = posed.skinning(Bone::LeftHand.index()).expect("posed");
        let hand = r * vistel_field::Primitive::bounds(hand.primitive.as_ref()).center() + t;
        let mut more = zones.clone();
        more.push(Zone::ball(hand, 0.06));
        let (again, _) = prepare_cut(&item, &more, 0.0, None, &grazing, &[], cuts);
        let (fresh, _) = prepare_cut(&item, &more, 0.0, None, &grazing, &[], Vec::new());
        let skin = body.segments.iter().filter(|s| s.layer.is_none()).count();
        assert!(again.reused_cuts > skin / 2 && again.reused_cuts < skin, "{} of {skin} reused", again.reused_cuts);
        assert_eq!(fresh.reused_cuts, 0);
        assert_eq!(again.objects.len(), fresh.objects.len());
        for ((a, la), (f, lf)) in again.objects.iter().zip(&fresh.objects) {
            assert_eq!(a.mesh, f.mesh, "{}", a.name);
            assert_eq!((&a.normals, &a.colors), (&f.normals, &f.colors), "{}", a.name);
            assert_eq!(la, lf, "{}", a.name);
        }
        assert_eq!(again.retained_triangles, fresh.retained_triangles);
        assert_eq!(again.retained_area.to_bits(), fresh.retained_area.to_bits());
    }
}
