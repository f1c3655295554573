//! Imported bodies: a skinned glTF figure split by dominant joint weight into one rigid part
//! per bone (or a body of rigid meshes on joint nodes, taken part by part), each cut capped
//! and made star-shaped, the limbs straightened into the canonical T-pose, and the parts
//! blended at the joints like the procedural body (paper §3: digitised parts fitted to a
//! skeleton).

use crate::body::{BlendJoint, Body, BodyObject, Segment};
use crate::error::{AvatarError, Result};
use crate::gltf_skin::SkinnedFigure;
use crate::parts;
use crate::proportions::{BodyParams, primary_child};
use crate::skeleton::canonical;
use glam::{DMat3, DMat4, DQuat, DVec3, Vec3};
use std::path::Path;
use std::sync::Arc;
use vistel_field::{Aabb, Attributes, BlendCentre, Density, ModifiedPolyblob};
use vistel_humanoid::{ALL, BONE_COUNT, Bone, Side};

/// Threshold `T` of imported bodies (as the procedural body's data file).
const THRESHOLD: f64 = 0.03;
/// Blend width relative to a part's length (as the procedural body's data file).
const BLEND_WIDTH: f64 = 0.25;
/// Longest edge of a part's faces, metres (the procedural body's are about as long).
const MAX_EDGE: f64 = 0.02;
/// How far a joint's region reaches past its cuts, metres.
const CUT_MARGIN: f64 = 0.01;
/// Icosphere subdivisions of a part rebuilt radially (642 vertices).
const REPAIR_SUBDIVISIONS: u32 = 3;

/// How a part was made acceptable to the field core.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Repair {
    /// Star-shaped from points on its bone as cut: kept as is.
    None,
    /// Star-shaped as cut, but only from a point off its bone (found by projection onto the
    /// faces' half-spaces): kept as is, one centre there.
    CentreMoved,
    /// Not star-shaped from any point: rebuilt radially from its centre, concavities filled.
    Remeshed,
}

/// One part of an imported body.
#[derive(Debug, Clone)]
pub struct PartReport {
    /// Its bone.
    pub bone: Bone,
    /// Skin triangles it kept.
    pub skin_triangles: usize,
    /// Triangles added to close its cuts.
    pub cap_triangles: usize,
    /// Blend centres it got.
    pub centres: usize,
    /// What was done to make it star-shaped.
    pub repair: Repair,
}

/// What the import found and did.
#[derive(Debug, Clone)]
pub struct ImportReport {
    /// The file.
    pub source: String,
    /// `"joint names"` or `"topology"`: how joints were matched to canonical bones.
    pub mapped_by: &'static str,
    /// Each skin joint (its name, or `#index` when unnamed) and the bone it became.
    pub mapping: Vec<(String, Option<Bone>)>,
    /// Parts, one per bone that owns skin.
    pub parts: Vec<PartReport>,
    /// Triangles moved from stray islands to their neighbours.
    pub islands_moved: usize,
    /// Standing height in the T-pose, metres.
    pub height: f64,
    /// Other notes (welding, missing textures, …).
    pub notes: Vec<String>,
}

/// How the figure's bind pose relates to the canonical T-pose: enough to turn the file's
/// animations into canonical poses.
#[derive(Debug, Clone)]
pub struct GltfRig {
    /// glTF node of each canonical bone that has one.
    pub nodes: [Option<usize>; BONE_COUNT],
    /// Bind-pose world transform (glTF world) of each mapped bone's node.
    pub bind: [DMat4; BONE_COUNT],
    /// Straightening rotation of each bone (bind → T-pose, in the figure's frame).
    pub straighten: [DQuat; BONE_COUNT],
    /// glTF world → the figure's frame (facing +Z, origin on the floor below the hips).
    pub frame: DMat4,
}

/// An imported body with its report and rig.
#[derive(Debug, Clone)]
pub struct ImportedBody {
    /// The body.
    pub body: Body,
    /// What was done.
    pub report: ImportReport,
    /// Bind pose ↔ canonical pose.
    pub rig: GltfRig,
    /// The file's animations, as canonical poses of this body (or why one is unusable).
    animations: Vec<Result<crate::GltfClip>>,
}

impl ImportedBody {
    /// The file's animation `index`, as canonical poses of this body.
    pub fn clip(&self, index: usize) -> Result<crate::GltfClip> {
        self.animations.get(index).cloned().unwrap_or_else(|| {
            Err(err(&self.report.source, format!("no animation {index} (the file has {})", self.animations.len())))
        })
    }
}

fn err(source: &str, message: impl Into<String>) -> AvatarError {
    AvatarError::Import { source_name: source.to_string(), message: message.into() }
}

/// Joint indices of a chain: from `start`, on while a joint has exactly one child; the joint
/// that ends it is included.
fn chain(children: &[Vec<usize>], start: usize) -> Vec<usize> {
    let mut out = vec![start];
    let mut at = start;
    while children[at].len() == 1 {
        at = children[at][0];
        out.push(at);
    }
    out
}

fn subtree(children: &[Vec<usize>], j: usize) -> Vec<usize> {
    let mut out = vec![j];
    let mut i = 0;
    while i < out.len() {
        out.extend(children[out[i]].iter().copied());
        i += 1;
    }
    out
}

/// Matches skin joints to canonical bones: by name when the names cover the body, else by
/// the hierarchy's shape (hips: the first joint with three branches; spine: the branch that
/// reaches highest; legs: the two lowest; arms: the widest branches of the spine's fork;
/// left is the figure's left as it faces `forward`).
fn map_joints(fig: &SkinnedFigure) -> Result<(Vec<Option<Bone>>, &'static str, DVec3)> {
    let n = fig.joints.len();
    let pos: Vec<DVec3> = fig.joints.iter().map(|j| j.bind.w_axis.truncate()).collect();
    let required = {
        use Bone::*;
        [
            Hips,
            Head,
            LeftUpperArm,
            LeftLowerArm,
            LeftHand,
            RightUpperArm,
            RightLowerArm,
            RightHand,
            LeftUpperLeg,
            LeftLowerLeg,
            LeftFoot,
            RightUpperLeg,
            RightLowerLeg,
            RightFoot,
        ]
    };
    let by_name: Vec<Option<Bone>> = fig.joints.iter().map(|j| Bone::from_gltf_name(&j.name)).collect();
    let unique = ALL.iter().all(|b| by_name.iter().filter(|m| **m == Some(*b)).count() <= 1);
    if unique && required.iter().all(|b| by_name.contains(&Some(*b))) {
        let at = |b: Bone| pos[by_name.iter().position(|m| *m == Some(b)).expect("required")];
        let left = at(Bone::LeftUpperLeg) - at(Bone::RightUpperLeg);
        let forward = DVec3::new(-left.z, 0.0, left.x).normalize_or(DVec3::Z); // left × up
        return Ok((by_name, "joint names", forward));
    }
    let mut children = vec![Vec::new(); n];
    for (i, j) in fig.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let source = &fig.source;
    let missing = |what: &str| AvatarError::MissingJoints(vec![format!("{source}: {what}")]);
    let mut hips = 0;
    while children[hips].len() < 3 {
        match children[hips].as_slice() {
            [c] => hips = *c,
            _ => return Err(missing("no joint with a spine and two legs (hips)")),
        }
    }
    let top = |j: usize| subtree(&children, j).iter().map(|&k| pos[k].y).fold(f64::MIN, f64::max);
    let bottom = |j: usize| subtree(&children, j).iter().map(|&k| pos[k].y).fold(f64::MAX, f64::min);
    let mut kids = children[hips].clone();
    kids.sort_by(|a, b| top(*b).total_cmp(&top(*a)));
    let spine = kids[0];
    let mut legs: Vec<usize> = kids[1..].to_vec();
    legs.sort_by(|a, b| bottom(*a).total_cmp(&bottom(*b)));
    let legs = [legs[0], legs[1]];
    let leg_chains = legs.map(|l| chain(&children, l));
    if leg_chains.iter().any(|c| c.len() < 3) {
        return Err(missing("a leg has fewer than three joints (upper leg, lower leg, foot)"));
    }
    // Facing: along the feet (foot → toes) when there are toes, else glTF's +Z.
    let mut forward = DVec3::ZERO;
    for c in &leg_chains {
        if c.len() >= 4 {
            forward += (pos[c[3]] - pos[c[2]]) * DVec3::new(1.0, 0.0, 1.0);
        }
    }
    let forward = forward.normalize_or(DVec3::Z);
    let left_dir = DVec3::Y.cross(forward);
    let lateral = |j: usize| (pos[j] - pos[hips]).dot(left_dir);
    let mut map = vec![None; n];
    map[hips] = Some(Bone::Hips);
    let (l, r) = if lateral(legs[0]) >= lateral(legs[1]) { (0, 1) } else { (1, 0) };
    {
        use Bone::*;
        for (c, bones) in [
            (&leg_chains[l], [LeftUpperLeg, LeftLowerLeg, LeftFoot, LeftToes]),
            (&leg_chains[r], [RightUpperLeg, RightLowerLeg, RightFoot, RightToes]),
        ] {
            for (j, b) in c.iter().zip(bones) {
                map[*j] = Some(b);
            }
        }
    }
    let spine_chain = chain(&children, spine);
    let fork = *spine_chain.last().expect("chains are never empty");
    if children[fork].len() < 3 {
        return Err(missing("the spine does not fork into a neck and two arms"));
    }
    let torso: &[Bone] = match spine_chain.len() {
        1 => &[Bone::Chest],
        2 => &[Bone::Spine, Bone::Chest],
        _ => &[Bone::Spine, Bone::Chest],
    };
    for (j, b) in spine_chain.iter().zip(torso) {
        map[*j] = Some(*b);
    }
    if spine_chain.len() >= 3 {
        map[fork] = Some(Bone::UpperChest);
    }
    let mut branches = children[fork].clone();
    branches.sort_by(|a, b| top(*b).total_cmp(&top(*a)));
    let neck = branches.remove(0);
    let width = |j: usize| subtree(&children, j).iter().map(|&k| lateral(k).abs()).fold(0.0, f64::max);
    branches.sort_by(|a, b| width(*b).total_cmp(&width(*a)));
    let arms = [branches[0], branches[1]];
    let (la, ra) = if lateral(arms[0]) >= lateral(arms[1]) { (arms[0], arms[1]) } else { (arms[1], arms[0]) };
    {
        use Bone::*;
        for (start, side) in [
            (la, [LeftShoulder, LeftUpperArm, LeftLowerArm, LeftHand]),
            (ra, [RightShoulder, RightUpperArm, RightLowerArm, RightHand]),
        ] {
            let c = chain(&children, start);
            let bones: &[Bone] = match c.len() {
                0..=2 => return Err(missing("an arm has fewer than three joints (upper arm, lower arm, hand)")),
                3 => &side[1..],
                _ => &side,
            };
            for (j, b) in c.iter().zip(bones) {
                map[*j] = Some(*b);
            }
        }
    }
    let neck_chain = chain(&children, neck);
    let bones: &[Bone] = if neck_chain.len() == 1 { &[Bone::Head] } else { &[Bone::Neck, Bone::Head] };
    for (j, b) in neck_chain.iter().zip(bones) {
        map[*j] = Some(*b);
    }
    Ok((map, "topology", forward))
}

/// Shortest rotation taking direction `from` to `to`.
fn arc(from: DVec3, to: DVec3) -> DQuat {
    let (f, t) = (from.normalize_or_zero(), to.normalize_or_zero());
    if f == DVec3::ZERO || t == DVec3::ZERO { DQuat::IDENTITY } else { DQuat::from_rotation_arc(f, t) }
}

impl Body {
    /// Imports a glTF figure: a skinned mesh (e.g. CesiumMan), or a body of rigid meshes
    /// attached to joint nodes; see [`ImportedBody`].
    pub fn from_gltf(path: &Path) -> Result<ImportedBody> {
        let source = path.display().to_string();
        let (doc, buffers, images) = gltf::import(path).map_err(|e| err(&source, e.to_string()))?;
        let mut imported = import(SkinnedFigure::from_document(&source, &doc, &buffers, &images)?)?;
        let hips = imported.body.skeleton.joints()[0].offset;
        imported.animations = (0..doc.animations().len())
            .map(|i| crate::GltfClip::from_document(&source, &doc, &buffers, &imported.rig, hips, i))
            .collect();
        Ok(imported)
    }
}

/// Centroid of the volume a closed mesh encloses.
fn volume_centroid(mesh: &vistel_field::TriMesh) -> DVec3 {
    let (mut sum, mut vol) = (DVec3::ZERO, 0.0);
    for t in 0..mesh.triangles().len() {
        let [a, b, c] = mesh.corners(t);
        let v = a.dot(b.cross(c)) / 6.0;
        sum += (a + b + c) / 4.0 * v;
        vol += v;
    }
    if vol.abs() > 1e-18 { sum / vol } else { mesh.bounds().center() }
}

/// Builds a body from a loaded skinned figure.
pub fn import(fig: SkinnedFigure) -> Result<ImportedBody> {
    let source = fig.source.clone();
    let (map, mapped_by, forward) = map_joints(&fig)?;
    // Nearest mapped ancestor of every joint (a joint maps to itself when it is mapped).
    let mut owner_joint = vec![usize::MAX; fig.joints.len()];
    for (i, j) in fig.joints.iter().enumerate() {
        owner_joint[i] = if map[i].is_some() { i } else { j.parent.map_or(usize::MAX, |p| owner_joint[p]) };
    }
    let hips_joint = map.iter().position(|m| *m == Some(Bone::Hips)).expect("mapping always finds the hips");
    owner_joint.iter_mut().filter(|o| **o == usize::MAX).for_each(|o| *o = hips_joint);
    // The mapped hierarchy must agree with the canonical one.
    let mut joint_of: [Option<usize>; BONE_COUNT] = [None; BONE_COUNT];
    for (i, m) in map.iter().enumerate() {
        if let Some(b) = m {
            joint_of[b.index()] = Some(i);
        }
    }
    let mapped_parent = |b: Bone| {
        let mut p = b.parent();
        while let Some(q) = p {
            if joint_of[q.index()].is_some() {
                return Some(q);
            }
            p = q.parent();
        }
        None
    };
    for (i, m) in map.iter().enumerate() {
        let Some(b) = m else { continue };
        let src_parent = fig.joints[i].parent.map(|p| owner_joint[p]).and_then(|p| map[p]);
        if *b != Bone::Hips && src_parent != mapped_parent(*b) {
            return Err(err(
                &source,
                format!(
                    "joint {i} maps to {} under {:?}, but the canonical skeleton puts it under {:?}",
                    b.name(),
                    src_parent.map(Bone::name),
                    mapped_parent(*b).map(Bone::name)
                ),
            ));
        }
    }

    // glTF world → the figure's frame: turn about +Y to face +Z.
    let yaw = forward.x.atan2(forward.z);
    let turn = DMat4::from_rotation_y(-yaw);
    let bind_pos = |b: Bone| -> Option<DVec3> {
        joint_of[b.index()].map(|j| turn.transform_point3(fig.joints[j].bind.w_axis.truncate()))
    };
    // Straighten the limbs into the T-pose: each limb bone turns (shortest arc) from its bind
    // direction to the canonical one; tips follow their parent.
    let canon_dir = BodyParams::default().bone_directions();
    let mut straighten = [DQuat::IDENTITY; BONE_COUNT];
    let mut rest_pos = [DVec3::ZERO; BONE_COUNT];
    for b in ALL {
        let Some(p) = bind_pos(b) else { continue };
        let parent = mapped_parent(b);
        let inherited = parent.map_or(DQuat::IDENTITY, |q| straighten[q.index()]);
        straighten[b.index()] = if b.side() == Side::Centre {
            DQuat::IDENTITY
        } else {
            match primary_child(b).and_then(bind_pos) {
                Some(cp) => arc(cp - p, canon_dir[b.index()].as_dvec3()),
                None => inherited,
            }
        };
        rest_pos[b.index()] = match parent {
            Some(q) => rest_pos[q.index()] + straighten[q.index()] * (p - bind_pos(q).expect("mapped")),
            None => p,
        };
    }
    // Parts: each vertex goes to the bone with most of its (normalised) weight; triangles
    // between bones are cut on the line of equal weight; stray islands join a neighbour.
    let bone_weights: Vec<[(usize, f64); 4]> = fig
        .weights
        .iter()
        .map(|w| {
            let mut acc = [(usize::MAX, 0.0); 4];
            for &(j, x) in w {
                if x > 0.0 {
                    let b = map[owner_joint[j as usize]].expect("owners are mapped").index();
                    if let Some(slot) = acc.iter_mut().find(|s| s.0 == b || s.0 == usize::MAX) {
                        slot.0 = b;
                        slot.1 += f64::from(x);
                    }
                }
            }
            acc
        })
        .collect();
    let vertex_bone: Vec<usize> = bone_weights
        .iter()
        .map(|w| {
            w.iter()
                .filter(|s| s.0 != usize::MAX)
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
                .map_or(0, |s| s.0)
        })
        .collect();
    let attributes: Vec<Attributes> =
        fig.uvs.iter().zip(&fig.colors).map(|(&uv, &color)| Attributes { uv, color, ..Default::default() }).collect();
    let turned: Vec<DVec3> = fig.positions.iter().map(|&p| turn.transform_point3(p)).collect();
    let cut = parts::split_by_labels(&turned, &attributes, &fig.triangles, &vertex_bone, |v, b| {
        bone_weights[v as usize].iter().find(|s| s.0 == b).map_or(0.0, |s| s.1)
    });
    let mut tri_bone = cut.labels.clone();
    let islands_moved = parts::merge_islands(&cut.triangles, &mut tri_bone);
    let (positions, attributes) = (cut.positions, cut.attributes);
    // Floor: the lowest point of the straightened parts; origin below the hips.
    let to_rest = |b: Bone, x: DVec3| rest_pos[b.index()] + straighten[b.index()] * (x - bind_pos(b).expect("mapped"));
    let mut floor = f64::MAX;
    let mut top = f64::MIN;
    for (t, tri) in cut.triangles.iter().enumerate() {
        let b = ALL[tri_bone[t]];
        for &v in tri {
            let y = to_rest(b, positions[v as usize]).y;
            floor = floor.min(y);
            top = top.max(y);
        }
    }
    let hips_rest = rest_pos[Bone::Hips.index()];
    let shift = DVec3::new(-hips_rest.x, -floor, -hips_rest.z);
    let height = top - floor;
    let params = BodyParams { height: height as f32, ..BodyParams::default() };
    params.validate().map_err(|e| err(&source, format!("the figure is {height:.3} m tall in its T-pose: {e}")))?;

    // The canonical skeleton: mapped bones at their straightened joints, bones between mapped
    // ones collapsed onto their parent, the rest (fingers, eyes) at the proportions' offsets.
    let defaults = params.offsets();
    let mut offsets = [Vec3::ZERO; BONE_COUNT];
    let mut feeds = [false; BONE_COUNT];
    for b in ALL.iter().rev() {
        if let Some(p) = b.parent()
            && (feeds[b.index()] || joint_of[b.index()].is_some())
        {
            feeds[p.index()] = true;
        }
    }
    for b in ALL {
        offsets[b.index()] = if joint_of[b.index()].is_some() {
            let here = rest_pos[b.index()] + shift;
            let from = mapped_parent(b).map_or(DVec3::ZERO, |q| rest_pos[q.index()] + shift);
            (here - from).as_vec3()
        } else if feeds[b.index()] {
            Vec3::ZERO
        } else {
            defaults[b.index()]
        };
    }
    let skeleton = canonical(&offsets)?;

    let mut segments = Vec::new();
    let mut reports = Vec::new();
    let mut cuts: Vec<Vec<Vec<DVec3>>> = Vec::new();
    for b in ALL {
        let tris: Vec<[u32; 3]> =
            cut.triangles.iter().zip(&tri_bone).filter(|(_, o)| **o == b.index()).map(|(t, _)| *t).collect();
        if tris.is_empty() {
            continue;
        }
        let rest: Vec<DVec3> = positions.iter().map(|&x| to_rest(b, x) + shift).collect();
        let name = b.name();
        let field_err = |e| AvatarError::Field { segment: name.to_string(), source: e };
        let (mesh, caps, cut_loops) = parts::close(name, &rest, &attributes, &tris).map_err(field_err)?;
        cuts.push(cut_loops);
        let (mesh, caps) = if mesh.volume() < 0.0 {
            // Inside-out winding in the file: flip the part.
            let flipped: Vec<[u32; 3]> = mesh.triangles().iter().map(|t| [t[0], t[2], t[1]]).collect();
            (
                vistel_field::TriMesh::with_attributes(
                    name,
                    mesh.positions().to_vec(),
                    flipped,
                    mesh.attributes().to_vec(),
                )
                .map_err(field_err)?,
                caps,
            )
        } else {
            (mesh, caps)
        };
        // Centres on the bone (joint → next joint) within the part's extent along it, kept
        // where the part is star-shaped from them; else its centroid, else a kernel point.
        let joint = rest_pos[b.index()] + shift;
        let next = primary_child(b).filter(|c| joint_of[c.index()].is_some()).map(|c| rest_pos[c.index()] + shift);
        let centroid = volume_centroid(&mesh);
        let size = mesh.bounds().size();
        let (along, stretch): (Vec<DVec3>, DMat3) = match next {
            Some(e) => {
                let axis = (e - joint).normalize_or(DVec3::Y);
                let (lo, hi) = mesh
                    .positions()
                    .iter()
                    .map(|p| (p - joint).dot(axis))
                    .fold((f64::MAX, f64::MIN), |(lo, hi), s| (lo.min(s), hi.max(s)));
                let radius = mesh
                    .positions()
                    .iter()
                    .map(|p| ((p - joint) - axis * (p - joint).dot(axis)).length())
                    .fold(0.0, f64::max);
                let turn = DMat3::from_quat(DQuat::from_rotation_arc(DVec3::Y, axis));
                let stretch =
                    turn * DMat3::from_diagonal(DVec3::new(radius, 0.5 * (hi - lo), radius).max(DVec3::splat(1e-3)));
                ([0.3, 0.5, 0.7].iter().map(|f| joint + axis * (lo + (hi - lo) * f)).collect(), stretch)
            }
            None => (vec![centroid], DMat3::from_diagonal(size.max(DVec3::splat(1e-3)))),
        };
        let on_bone: Vec<DVec3> = along.iter().copied().filter(|c| mesh.check_star_shaped(*c, 0).is_ok()).collect();
        let (mesh, centres, repair) = if !on_bone.is_empty() {
            (mesh, on_bone, Repair::None)
        } else if mesh.check_star_shaped(centroid, 0).is_ok() {
            (mesh, vec![centroid], Repair::CentreMoved)
        } else if let Some(c) = parts::kernel_point(&mesh, centroid) {
            (mesh, vec![c], Repair::CentreMoved)
        } else {
            let c = if mesh.winding_number(centroid) > 0.5 { centroid } else { along[along.len() / 2] };
            let repaired = parts::radial_repair(&mesh, c, REPAIR_SUBDIVISIONS, stretch).map_err(field_err)?;
            (repaired, vec![c], Repair::Remeshed)
        };
        // Small triangles, so joint regions crossing a part are resolved by its faces.
        let mesh = parts::refine(&mesh, MAX_EDGE).map_err(field_err)?;
        let blend: Vec<BlendCentre> =
            centres.iter().map(|&position| BlendCentre { position, density: Density::Wyvill }).collect();
        let length = mesh.bounds().size().max_element();
        let skin_triangles = tris.len();
        let cap_triangles = if repair == Repair::Remeshed { 0 } else { caps };
        let primitive = ModifiedPolyblob::new(mesh, &blend, THRESHOLD, BLEND_WIDTH * length).map_err(field_err)?;
        reports.push(PartReport { bone: b, skin_triangles, cap_triangles, centres: blend.len(), repair });
        segments.push(Segment {
            name: name.to_string(),
            bone: b,
            object: 0,
            primitive: Arc::new(primitive),
            layer: None,
        });
    }
    if segments.len() < 2 {
        return Err(err(&source, "the skin gives fewer than two parts"));
    }
    let seg_of = |b: Bone| segments.iter().position(|s| s.bone == b);
    let mut joints = Vec::new();
    for (k, s) in segments.iter().enumerate() {
        let mut p = s.bone.parent();
        while let Some(q) = p {
            if let Some(pi) = seg_of(q) {
                joints.push(BlendJoint { parent: pi, child: k, bone: s.bone, cover: Aabb::EMPTY, reach: None });
                break;
            }
            p = q.parent();
        }
    }
    // Each cut loop belongs to the nearest joint of its part; the joint's region holds the
    // loop (plus a centimetre), so no cap is ever kept as skin.
    let centre = |j: &BlendJoint| rest_pos[j.bone.index()] + shift;
    for (si, loops) in cuts.iter().enumerate() {
        for lp in loops {
            let mid = lp.iter().sum::<DVec3>() / lp.len().max(1) as f64;
            let own = (0..joints.len()).filter(|&j| joints[j].parent == si || joints[j].child == si);
            if let Some(j) =
                own.min_by(|&a, &b| (centre(&joints[a]) - mid).length().total_cmp(&(centre(&joints[b]) - mid).length()))
            {
                joints[j].cover = joints[j].cover.union(Aabb::from_points(lp.iter().copied()).expanded(CUT_MARGIN));
            }
        }
    }
    let objects = vec![BodyObject { name: "body".into(), segments: (0..segments.len()).collect() }];
    let mapping = fig
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| (if j.name.is_empty() { format!("#{}", j.node) } else { j.name.clone() }, map[i]))
        .collect();
    let mut nodes = [None; BONE_COUNT];
    let mut bind = [DMat4::IDENTITY; BONE_COUNT];
    for b in ALL {
        if let Some(j) = joint_of[b.index()] {
            nodes[b.index()] = Some(fig.joints[j].node);
            bind[b.index()] = fig.joints[j].bind;
        }
    }
    let frame = DMat4::from_translation(shift) * turn;
    // The file's own skin in the T-pose (each vertex carried by its weights' blend of the
    // bones' straightening: linear-blend skinning from the bind pose), for the baselines.
    let skin = {
        let n = fig.positions.len();
        let mut positions = Vec::with_capacity(n);
        let mut joints_of = Vec::with_capacity(n);
        let mut weights_of = Vec::with_capacity(n);
        for (v, w) in bone_weights.iter().enumerate() {
            let mut p = DVec3::ZERO;
            let (mut js, mut ws) = ([0u16; 4], [0f32; 4]);
            let total: f64 = w.iter().filter(|s| s.0 != usize::MAX).map(|s| s.1).sum();
            for (k, &(b, x)) in w.iter().enumerate() {
                if b == usize::MAX || total <= 0.0 {
                    continue;
                }
                p += to_rest(ALL[b], turned[v]) * (x / total);
                js[k] = b as u16;
                ws[k] = (x / total) as f32;
            }
            positions.push(p + shift);
            joints_of.push(js);
            weights_of.push(ws);
        }
        crate::body::BodySkin {
            positions,
            colors: fig.colors.clone(),
            triangles: fig.triangles.clone(),
            joints: joints_of,
            weights: weights_of,
        }
    };
    let body = Body {
        params,
        skeleton,
        threshold: THRESHOLD,
        segments,
        objects,
        joints,
        contacts: Vec::new(),
        segment_contacts: Vec::new(),
        wrinkles: Vec::new(),
        blending: crate::body::Blending::Joints,
        skin: Some(Arc::new(skin)),
    };
    Ok(ImportedBody {
        body,
        report: ImportReport { source, mapped_by, mapping, parts: reports, islands_moved, height, notes: fig.notes },
        rig: GltfRig { nodes, bind, straighten, frame },
        animations: Vec::new(),
    })
}
