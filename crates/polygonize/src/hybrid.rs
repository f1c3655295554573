//! The paper's hybrid model (Fig. 10) on the skinned rest mesh: free-form deformation
//! animates the torso, the right elbow bends by a joint-local deformation, the left elbow by
//! the implicit model; everything else is linear-blend skinned. [`Hybrid::deform`] moves the
//! skinned mesh (FFD, joint-local deformation, skinning); [`Hybrid::mesh`] makes the whole
//! surface, the implicit elbow included.
//!
//! - **Torso, FFD** (Sederberg & Parry): a Bernstein lattice of 2 × 4 × 2 control points
//!   around the torso; each layer of four follows the spine bone at its height. The part of a
//!   vertex's skin weight on the spine chain moves it by the lattice, the rest by its bones.
//!   A lattice moved rigidly moves the torso rigidly (linear precision of Bernstein bases).
//! - **Right elbow, joint-local deformation** (after Magnenat-Thalmann et al.): the part of a
//!   vertex's weight on the upper arm and forearm turns it about the elbow centre by a
//!   fraction of the elbow's rotation that rises smoothly along the limb across the joint,
//!   instead of blending two rigid positions: every vertex keeps its distance to the joint
//!   centre, so the elbow does not collapse onto the bone.
//! - **Left elbow, the implicit model**: inside a ball around the elbow the surface is the
//!   posed implicit field polygonized (contact included, so the fold does not pass through
//!   itself), zippered to the deformed skin along the ball's boundary — the paper's
//!   intersection box (§6) on a hybrid body. (Moving the skinned vertices onto the implicit
//!   surface instead was tried and measured: in a deep fold neighbouring vertices land on
//!   different sheets and the skin folds through itself.)

use crate::clip::{Clipped, Origin, Side, clip, zip};
use crate::skin::{SkinnedMesh, bone_transforms};
use crate::tetra::{Grid, TriangleMesh, extract, sample_where};
use glam::{DQuat, DVec3, DVec4, Quat, Vec3};
use std::sync::Arc;
use vistel_avatar::{Body, Pose};
use vistel_field::{Aabb, ImplicitObject, Primitive, Rigid};
use vistel_humanoid::Bone;

/// The spine chain the lattice follows, bottom to top.
const SPINE: [Bone; 4] = [Bone::Hips, Bone::Spine, Bone::Chest, Bone::UpperChest];
/// Half-width of the joint-local transition along the limb (metres).
const JLD_HALF_WIDTH: f64 = 0.07;
/// Radius of the implicit elbow's ball (metres): big enough to hold the fold of the arm
/// flexed to its limit, where forearm and upper arm press on each other.
const IMPLICIT_RADIUS: f64 = 0.2;

/// What the hybrid needs besides the skinned mesh: the lattice box and the joint centres.
#[derive(Debug, Clone)]
pub struct Hybrid {
    /// Lattice box of the torso (rest coordinates).
    lattice_min: DVec3,
    lattice_max: DVec3,
    /// Rest heights of the four lattice layers and the spine bone each follows.
    layers: [(f64, Bone); 4],
    /// Rest positions of every canonical bone's joint.
    joints: Vec<DVec3>,
    /// The object holding the left forearm (whose field the implicit elbow projects onto).
    left_arm_object: Option<usize>,
}

/// Cubic Bernstein basis at `u`.
fn bernstein3(u: f64) -> [f64; 4] {
    let v = 1.0 - u;
    [v * v * v, 3.0 * u * v * v, 3.0 * u * u * v, u * u * u]
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Hybrid {
    /// Fits the lattice around the torso vertices of `skin` (made from `body`).
    pub fn new(body: &Body, skin: &SkinnedMesh) -> Hybrid {
        let rest = Pose::rest(Vec3::ZERO);
        let joints: Vec<DVec3> = body
            .skeleton
            .forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &rest.rotations)
            .iter()
            .map(|a| Vec3::from(a.translation).as_dvec3())
            .collect();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for (i, p) in skin.positions.iter().enumerate() {
            if spine_weight(skin, i) > 0.0 {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        if !lo.is_finite() || !hi.is_finite() {
            (lo, hi) = (DVec3::splat(-0.5), DVec3::splat(0.5));
        }
        let (lo, hi) = (lo - DVec3::splat(0.01), hi + DVec3::splat(0.01));
        // Layers evenly spaced in height; each follows the highest spine bone whose joint lies
        // at or below it (the hips below the spine's joint, and so on up).
        let layers = std::array::from_fn(|k| {
            let y = lo.y + (hi.y - lo.y) * k as f64 / 3.0;
            let bone = SPINE
                .iter()
                .rev()
                .find(|b| joints.get(b.index()).is_some_and(|j| j.y <= y))
                .copied()
                .unwrap_or(Bone::Hips);
            (y, bone)
        });
        let left_arm_object = body.objects.iter().position(|o| {
            o.segments.iter().any(|&s| body.segments.get(s).is_some_and(|seg| seg.bone == Bone::LeftLowerArm))
        });
        Hybrid { lattice_min: lo, lattice_max: hi, layers, joints, left_arm_object }
    }

    /// The torso lattice at `pose`: the rest lattice point at layer `k` (height) moved by its
    /// spine bone's transform. Returns `FFD(p)`.
    fn ffd(&self, p: DVec3, t: &[(DQuat, DVec3)]) -> DVec3 {
        let size = (self.lattice_max - self.lattice_min).max(DVec3::splat(1e-9));
        let s = (p - self.lattice_min) / size;
        let by = bernstein3(s.y);
        let mut out = DVec3::ZERO;
        for (k, &(y, bone)) in self.layers.iter().enumerate() {
            let (r, d) = t.get(bone.index()).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
            for (i, bx) in [1.0 - s.x, s.x].into_iter().enumerate() {
                for (j, bz) in [1.0 - s.z, s.z].into_iter().enumerate() {
                    let x = if i == 0 { self.lattice_min.x } else { self.lattice_max.x };
                    let z = if j == 0 { self.lattice_min.z } else { self.lattice_max.z };
                    out += (r * DVec3::new(x, y, z) + d) * (bx * by[k] * bz);
                }
            }
        }
        out
    }

    /// Joint-local deformation of rest point `p` about the right elbow: where along the limb
    /// `p` lies sets the fraction of the elbow's rotation it turns by.
    fn jld(&self, p: DVec3, t: &[(DQuat, DVec3)]) -> DVec3 {
        let joint = |b: Bone| self.joints.get(b.index()).copied().unwrap_or_default();
        let (e, hand) = (joint(Bone::RightLowerArm), joint(Bone::RightHand));
        let axis = (hand - e).normalize_or(DVec3::NEG_X);
        let along = (p - e).dot(axis);
        let alpha = smoothstep(-JLD_HALF_WIDTH, JLD_HALF_WIDTH, along);
        let id = (DQuat::IDENTITY, DVec3::ZERO);
        let (ru, du) = t.get(Bone::RightUpperArm.index()).copied().unwrap_or(id);
        let (rl, _) = t.get(Bone::RightLowerArm.index()).copied().unwrap_or(id);
        let relative = ru.inverse() * rl;
        let turn = DQuat::IDENTITY.slerp(relative, alpha);
        ru * (e + turn * (p - e)) + du
    }

    /// Positions and normals of `skin` (made from `body`, as was `self`) in `pose`.
    pub fn deform(&self, body: &Body, skin: &SkinnedMesh, pose: &Pose) -> (Vec<DVec3>, Vec<DVec3>) {
        self.deform_by(skin, &bone_transforms(body, pose))
    }

    /// [`Hybrid::deform`] by the bones' skinning transforms `t`.
    fn deform_by(&self, skin: &SkinnedMesh, t: &[(DQuat, DVec3)]) -> (Vec<DVec3>, Vec<DVec3>) {
        let id = (DQuat::IDENTITY, DVec3::ZERO);
        let positions: Vec<DVec3> = (0..skin.positions.len())
            .map(|i| {
                let p = skin.positions[i];
                let mut out = DVec3::ZERO;
                let (mut spine, mut arm) = (0.0, 0.0);
                for k in 0..4 {
                    let w = skin.weights[i][k] as f64;
                    let j = skin.joints[i][k] as usize;
                    if w == 0.0 {
                        continue;
                    }
                    if SPINE.iter().any(|b| b.index() == j) {
                        spine += w;
                    } else if j == Bone::RightUpperArm.index() || j == Bone::RightLowerArm.index() {
                        arm += w;
                    } else {
                        let (r, d) = t.get(j).copied().unwrap_or(id);
                        out += (r * p + d) * w;
                    }
                }
                if spine > 0.0 {
                    out += self.ffd(p, t) * spine;
                }
                if arm > 0.0 {
                    out += self.jld(p, t) * arm;
                }
                out
            })
            .collect();
        let normals = vertex_normals(&positions, &skin.triangles);
        (positions, normals)
    }

    /// The whole hybrid surface in `pose`: the deformed skin outside a ball around the left
    /// elbow, the polygonized implicit surface (grid of `cell`) inside it, zippered along the
    /// ball's boundary like the retained faces of [`crate::polygonize_regions`].
    pub fn mesh(&self, body: &Body, skin: &SkinnedMesh, pose: &Pose, cell: f64) -> HybridMesh {
        let t = bone_transforms(body, pose);
        let (positions, normals) = self.deform_by(skin, &t);
        let deformed = TriangleMesh { positions, triangles: skin.triangles.clone() };
        let (r, d) = t.get(Bone::LeftLowerArm.index()).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
        let elbow = r * self.joints.get(Bone::LeftLowerArm.index()).copied().unwrap_or_default() + d;
        // The region: the ball, on the arm's side of the skeleton (nearer to the arm's bones
        // than to any other), so torso skin the ball reaches stays the deformed skin's.
        let posed_joint = |b: Bone| {
            let (r, d) = t.get(b.index()).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
            r * self.joints.get(b.index()).copied().unwrap_or_default() + d
        };
        let bones: Vec<(DVec3, DVec3, bool)> = vistel_humanoid::ALL
            .iter()
            .filter_map(|&b| b.parent().map(|parent| (posed_joint(parent), posed_joint(b), arm_bone(b))))
            .collect();
        let arm_side = |p: DVec3| {
            let (mut arm, mut other) = (f64::INFINITY, f64::INFINITY);
            for &(a, b, is_arm) in &bones {
                let d = distance_to_segment(p, a, b);
                if is_arm { arm = arm.min(d) } else { other = other.min(d) }
            }
            arm < other
        };
        let inside = |p: DVec3| p.distance(elbow) < IMPLICIT_RADIUS && arm_side(p);
        let mut out = HybridMesh::default();
        // Outside the ball: the deformed skin, its normals and colours carried through the cut.
        let kept = clip(&deformed, &inside, false);
        for (&p, o) in kept.mesh.positions.iter().zip(&kept.origin) {
            let (n, c) = match *o {
                Origin::Vertex(v) => (normals[v as usize], skin.colors[v as usize]),
                Origin::Cut(a, b, f) => {
                    let (a, b) = (a as usize, b as usize);
                    (normals[a].lerp(normals[b], f).normalize_or(DVec3::Y), skin.colors[a].lerp(skin.colors[b], f))
                }
            };
            out.mesh.positions.push(p);
            out.normals.push(n);
            out.colors.push(c);
        }
        out.mesh.triangles = kept.mesh.triangles.clone();
        let outer_loops = kept.loops.clone();
        // Inside: the implicit model of the arm (its segments moved with their bones, blended).
        let Some(arm) = self.arm_object(body, &t) else {
            out.unmatched_loops = outer_loops.len();
            return out;
        };
        let ball = Aabb::new(elbow - DVec3::splat(IMPLICIT_RADIUS), elbow + DVec3::splat(IMPLICIT_RADIUS));
        let bounds = ball.intersection(arm.bounds());
        let field = |p: DVec3| arm.value(p);
        let mut piece = Clipped::default();
        if !bounds.is_empty() {
            let grid = Grid::covering(bounds.min, bounds.max, cell);
            let reach = IMPLICIT_RADIUS + 1.75 * cell;
            let values = sample_where(&grid, &field, &|p| p.distance(elbow) < reach);
            piece = clip(&extract(&grid, &values, &field), &inside, true);
        }
        let base = out.mesh.positions.len() as u32;
        for &p in &piece.mesh.positions {
            let g = arm.sample(p).gradient;
            out.mesh.positions.push(p);
            out.normals.push(crate::outward_normal(g));
            out.colors.push(arm.attributes(p).color);
        }
        out.mesh.triangles.extend(piece.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
        // Zip each outer loop to the nearest inner loop (both lie on the ball's boundary).
        let centroid = |m: &TriangleMesh, lp: &[u32]| {
            lp.iter().map(|&v| m.positions[v as usize]).sum::<DVec3>() / lp.len().max(1) as f64
        };
        let mut inner: Vec<(DVec3, Vec<u32>)> = piece
            .loops
            .iter()
            .map(|lp| {
                (
                    centroid(&out.mesh, &lp.iter().map(|v| v + base).collect::<Vec<_>>()),
                    lp.iter().map(|v| v + base).collect(),
                )
            })
            .collect();
        let mut leftover = Vec::new();
        for lp in &outer_loops {
            let c = centroid(&out.mesh, lp);
            let Some(best) =
                (0..inner.len()).min_by(|&a, &b| inner[a].0.distance(c).total_cmp(&inner[b].0.distance(c)))
            else {
                leftover.push(lp.clone());
                continue;
            };
            let (_, other) = inner.swap_remove(best);
            let pos = |v: u32| out.mesh.positions[v as usize];
            let strip = zip(lp, &pos, &other, &pos);
            out.mesh.triangles.extend(strip.into_iter().map(|t| {
                t.map(|s| match s {
                    Side::A(v) | Side::B(v) => v,
                })
            }));
        }
        // Seams without a partner stay open and are counted (where the arm hangs against the
        // torso the arm's implicit surface and the skinned torso meet the region's boundary
        // in different places).
        out.unmatched_loops += leftover.len() + inner.len();
        out
    }
}

impl Hybrid {
    /// The left arm's segments (upper arm, forearm, hand and fingers) as one implicit
    /// object in the pose given by the skinning transforms `t`.
    fn arm_object(&self, body: &Body, t: &[(DQuat, DVec3)]) -> Option<ImplicitObject> {
        let object = body.objects.get(self.left_arm_object?)?;
        let mut arm = ImplicitObject::new("left arm", body.threshold).ok()?;
        for &s in &object.segments {
            let seg = body.segments.get(s)?;
            if matches!(seg.bone, Bone::LeftUpperArm) || arm_bone(seg.bone) {
                let (r, d) = t.get(seg.bone.index()).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
                arm.push(Arc::new(Rigid::new(seg.primitive.clone() as Arc<dyn Primitive>, r, d)));
            }
        }
        Some(arm)
    }
}

/// Whether the bone from `b`'s parent joint to `b`'s joint is part of the left arm below the
/// shoulder: the upper arm (ending at the elbow), the forearm, the hand's and fingers' bones.
fn arm_bone(b: Bone) -> bool {
    let name = b.name();
    matches!(b, Bone::LeftLowerArm | Bone::LeftHand)
        || (name.starts_with("left") && ["Thumb", "Index", "Middle", "Ring", "Little"].iter().any(|f| name.contains(f)))
}

/// Distance from `p` to the segment `[a, b]`.
fn distance_to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + ab * t)
}

/// The hybrid's surface in one pose.
#[derive(Debug, Clone, Default)]
pub struct HybridMesh {
    /// Geometry (closed when every seam found its partner).
    pub mesh: TriangleMesh,
    /// Unit normals per vertex.
    pub normals: Vec<DVec3>,
    /// Linear RGBA colours per vertex.
    pub colors: Vec<DVec4>,
    /// Seams around the implicit elbow left without a partner (0 when closed).
    pub unmatched_loops: usize,
}

/// Share of vertex `i`'s skin weight on the spine chain.
fn spine_weight(skin: &SkinnedMesh, i: usize) -> f64 {
    (0..4)
        .filter(|&k| SPINE.iter().any(|b| b.index() == skin.joints[i][k] as usize))
        .map(|k| skin.weights[i][k] as f64)
        .sum()
}

/// Area-weighted vertex normals of a triangle mesh (outward for counter-clockwise faces).
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut n = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let Some([a, b, c]) = t
            .iter()
            .map(|&v| positions.get(v as usize).copied())
            .collect::<Option<Vec<_>>>()
            .and_then(|v| <[DVec3; 3]>::try_from(v).ok())
        else {
            continue;
        };
        let face = (b - a).cross(c - a);
        for &v in t {
            n[v as usize] += face;
        }
    }
    n.into_iter().map(|v| v.normalize_or(DVec3::Y)).collect()
}
