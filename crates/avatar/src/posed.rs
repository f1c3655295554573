//! CPU evaluation of a posed avatar: every segment moved rigidly with its bone (a muscle
//! contracted first by its joint's angle), grouped into its implicit object, wrinkled where
//! the body file asks (directional blending at the inner elbow), with contact between
//! objects. The reference that GPU output and the polygonizer are compared with.

use crate::bake::BakedBody;
use crate::body::{Blending, Body};
use crate::error::{AvatarError, Result};
use crate::layers::motion_fraction;
use crate::skeleton::Pose;
use glam::{DQuat, DVec3, Quat, Vec3};
use std::sync::Arc;
use vistel_field::{
    Aabb, Attributes, AxialScale, ContactLaw, Crease, CreasePlane, FieldSample, GraphContact, ImplicitObject,
    LocalBlend, ObjectSet, Primitive, Rigid, Stretched, SurfaceHit,
};
use vistel_humanoid::{BONE_COUNT, Bone, Motion};

/// Propagation width of the contact law between body objects (field units).
const CONTACT_WIDTH: f64 = 0.05;

/// A body in a pose.
#[derive(Debug, Clone)]
pub struct PosedBody {
    set: ObjectSet,
    skinning: [(DQuat, DVec3); BONE_COUNT],
    /// Every joint's centre in the pose.
    joints: [DVec3; BONE_COUNT],
    /// Per segment: its contraction in the pose (identity but for muscles).
    scalings: Vec<AxialScale>,
    /// Wrinkles: (object, parent segment, child segment, crease plane in the pose).
    creases: Vec<(usize, usize, usize, CreasePlane)>,
    fixed: usize,
    /// What makes the field, piece by piece, with where each piece can weigh in
    /// ([`PosedBody::state_within`]).
    states: Vec<PieceState>,
}

/// One piece of a posed body's field — a segment placed with its bone, a crease, a local
/// blend's centre — as exact bits, and the box outside which it has no value.
#[derive(Debug, Clone)]
struct PieceState {
    bounds: Aabb,
    words: Vec<u64>,
}

impl PieceState {
    /// The piece's state `words`, its bounds' bits appended (they also tell most bodies of
    /// one skeleton apart).
    fn new(bounds: Aabb, mut words: Vec<u64>) -> PieceState {
        push_vec(&mut words, bounds.min);
        push_vec(&mut words, bounds.max);
        PieceState { bounds, words }
    }
}

/// Appends the bits of `v`'s coordinates.
fn push_vec(out: &mut Vec<u64>, v: DVec3) {
    out.extend([v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]);
}

/// The blending pairs of an object's primitives — its segments `segments` in order, then
/// its creases `creases` (segment pairs) — for `vistel_field::ImplicitObject::restrict_blending`:
/// segments that [`Body::blends`], and a crease with every segment that blends with both of
/// its own.
fn blend_pairs(body: &Body, segments: &[usize], creases: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for (i, &a) in segments.iter().enumerate() {
        for (j, &b) in segments.iter().enumerate().skip(i + 1) {
            if body.blends(a, b) {
                pairs.push((i, j));
            }
        }
        for (k, &(ca, cb)) in creases.iter().enumerate() {
            if body.blends(a, ca) && body.blends(a, cb) {
                pairs.push((i, segments.len() + k));
            }
        }
    }
    pairs
}

/// The local blends and contacts of an object's graph (its segments `segments`, then its
/// creases `creases`, blending `pairs` as [`blend_pairs`] numbers them) with the joints'
/// centres `joints` in the pose: each pair whose units are the two ends of a joint with a
/// reach blends only within it (a layer counting as the segment it lies under, a crease as
/// its joint's two ends: its groove fades with the blend it carves), and each of
/// [`Body::segment_contacts`] in the object meets by contact with `law`.
fn links(
    body: &Body,
    segments: &[usize],
    creases: &[(usize, usize)],
    pairs: &[(usize, usize)],
    joints: &[DVec3; BONE_COUNT],
    law: ContactLaw,
) -> (Vec<LocalBlend>, Vec<GraphContact>) {
    let unit = |s: usize| body.segments[s].layer.as_ref().map_or(s, |l| l.under);
    let joint_of = |a: usize, b: usize| {
        body.joints.iter().find(|jt| (jt.parent, jt.child) == (a, b) || (jt.parent, jt.child) == (b, a))
    };
    let mut local = Vec::new();
    for &(i, j) in pairs {
        let Some(&a) = segments.get(i) else { continue };
        let joint = match segments.get(j) {
            Some(&b) => joint_of(unit(a), unit(b)),
            None => creases.get(j - segments.len()).and_then(|&(ca, cb)| joint_of(ca, cb)),
        };
        if let Some(jt) = joint
            && let Some(reach) = jt.reach
        {
            local.push(LocalBlend { a: i, b: j, centre: joints[jt.bone.index()], reach });
        }
    }
    let at = |s: usize| segments.iter().position(|&x| x == s);
    let contacts =
        body.segment_contacts.iter().filter_map(|&(a, b)| Some(GraphContact { a: at(a)?, b: at(b)?, law })).collect();
    (local, contacts)
}

impl PosedBody {
    /// Poses `body`. A pose with NaN or non-unit rotations is sanitised first (see
    /// [`PosedBody::fixed_values`]).
    pub fn new(body: &Body, pose: &Pose) -> Result<Self> {
        Self::build(body, pose, body.segments.iter().map(|s| s.primitive.clone() as Arc<dyn Primitive>).collect())
    }

    /// Poses `body` with its field looked up in `grids` (baked from the same body) where
    /// they cover a point, exact elsewhere. A `grids` baked from another body (a different
    /// segment count) is refused.
    pub fn with_grids(body: &Body, grids: &BakedBody, pose: &Pose) -> Result<Self> {
        if grids.segments.len() != body.segments.len() {
            return Err(AvatarError::Skeleton(format!(
                "field grids of {} segments given for a body of {}",
                grids.segments.len(),
                body.segments.len()
            )));
        }
        Self::build(body, pose, grids.segments.iter().map(|s| s.clone() as Arc<dyn Primitive>).collect())
    }

    fn build(body: &Body, pose: &Pose, segments: Vec<Arc<dyn Primitive>>) -> Result<Self> {
        let mut pose = *pose;
        let fixed = pose.sanitize();
        let pose = body.fold_pose(&pose);
        let rest = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
        let posed = body.skeleton.forward_kinematics(pose.root_position, pose.root_rotation, &pose.rotations);
        let mut skinning = [(DQuat::IDENTITY, DVec3::ZERO); BONE_COUNT];
        let mut joints = [DVec3::ZERO; BONE_COUNT];
        for (k, (r, p)) in rest.iter().zip(&posed).enumerate().take(BONE_COUNT) {
            let rot = Quat::from_mat3a(&p.matrix3).normalize().as_dquat();
            let rest_pos = DVec3::from(Vec3::from(r.translation));
            let pos = DVec3::from(Vec3::from(p.translation));
            skinning[k] = (rot, pos - rot * rest_pos);
            joints[k] = pos;
        }
        let scalings: Vec<AxialScale> = (0..body.segments.len()).map(|s| body.segment_scaling(s, &pose)).collect();
        let mut states = Vec::new();
        let placed: Vec<Arc<dyn Primitive>> = body
            .segments
            .iter()
            .enumerate()
            .map(|(s, seg)| {
                let (rot, t) = skinning[seg.bone.index()];
                let prim = if scalings[s].is_identity() {
                    segments[s].clone()
                } else {
                    Arc::new(Stretched::new(segments[s].clone(), scalings[s]))
                };
                Arc::new(Rigid::new(prim, rot, t)) as Arc<dyn Primitive>
            })
            .collect();
        for (s, seg) in body.segments.iter().enumerate() {
            let (rot, t) = skinning[seg.bone.index()];
            let sc = scalings[s];
            let mut words = vec![0, s as u64, rot.x.to_bits(), rot.y.to_bits(), rot.z.to_bits(), rot.w.to_bits()];
            push_vec(&mut words, t);
            push_vec(&mut words, joints[seg.bone.index()]);
            push_vec(&mut words, sc.centre);
            push_vec(&mut words, sc.axis);
            words.extend([sc.axial.to_bits(), sc.radial.to_bits()]);
            states.push(PieceState::new(placed[s].bounds(), words));
        }
        // Wrinkles: the crease plane through the posed joint centre, turned with the parent,
        // deepening with the joint's flexion through its range.
        let mut creases = Vec::new();
        for w in &body.wrinkles {
            let Some(j) = body.joints.get(w.joint) else { continue };
            let (rp, _) = skinning[body.segments[j.parent].bone.index()];
            let depth = motion_fraction(&pose, j.bone, Motion::Flexion);
            let field_err = |source| AvatarError::Field { segment: body.segments[j.parent].name.clone(), source };
            let plane = CreasePlane::new(joints[j.bone.index()], rp * w.side, w.width, depth).map_err(field_err)?;
            creases.push((body.segments[j.parent].object, j.parent, j.child, plane));
        }
        // One contact law for the objects in contact and the segments of one object.
        let contact_err = |source| AvatarError::Field { segment: "contact".into(), source };
        let law = ContactLaw::new(CONTACT_WIDTH.min(body.threshold), 2.0).map_err(contact_err)?;
        let mut set = ObjectSet::new();
        for (oi, o) in body.objects.iter().enumerate() {
            let mut obj = ImplicitObject::new(o.name.clone(), body.threshold)
                .map_err(|source| AvatarError::Field { segment: o.name.clone(), source })?;
            for &s in &o.segments {
                obj.push(placed[s].clone());
            }
            let mine: Vec<(usize, usize)> = creases.iter().filter(|c| c.0 == oi).map(|c| (c.1, c.2)).collect();
            for &(_, a, b, plane) in creases.iter().filter(|c| c.0 == oi) {
                let crease = Arc::new(Crease::new(placed[a].clone(), placed[b].clone(), plane));
                let mut words = vec![1, a as u64, b as u64];
                push_vec(&mut words, plane.centre);
                push_vec(&mut words, plane.normal);
                words.extend([plane.width.to_bits(), plane.depth.to_bits()]);
                states.push(PieceState::new(crease.bounds(), words));
                obj.push(crease);
            }
            if body.blending == Blending::Joints && o.segments.len() > 1 {
                let pairs = blend_pairs(body, &o.segments, &mine);
                let (local, contacts) = links(body, &o.segments, &mine, &pairs, &joints, law);
                for l in &local {
                    // Where both partners reach (a crease partner: its own segments'
                    // bounds hold it).
                    let of = |i: usize| o.segments.get(i).map(|&s| placed[s].bounds());
                    let (Some(a), b) = (of(l.a), of(l.b)) else { continue };
                    let mut words = vec![2, oi as u64, l.a as u64, l.b as u64, l.reach.to_bits()];
                    push_vec(&mut words, l.centre);
                    states.push(PieceState::new(b.map_or(a, |b| a.intersection(b)), words));
                }
                obj.restrict_blending_with(&pairs, &local, &contacts)
                    .map_err(|source| AvatarError::Field { segment: o.name.clone(), source })?;
            }
            set.add(obj);
        }
        for &(a, b) in &body.contacts {
            set.add_contact(a, b, law).map_err(contact_err)?;
        }
        Ok(PosedBody { set, skinning, joints, scalings, creases, fixed, states })
    }

    /// Appends to `out` the exact state — bone placement, muscle scaling, crease plane, local
    /// blend centre, as bits — of every piece of the field that can weigh in inside `region`
    /// (its bounds meet it), each tagged with what it is. The field anywhere in `region` is a
    /// function of these words and the body alone, so two poses of one body that append the
    /// same words have the same field there: what the polygonizer's surface reuse keys on.
    pub fn state_within(&self, region: Aabb, out: &mut Vec<u64>) {
        for st in &self.states {
            if !st.bounds.intersection(region).is_empty() {
                out.push(st.words.len() as u64);
                out.extend_from_slice(&st.words);
            }
        }
    }

    /// How many pose values had to be repaired (NaN, zero or non-unit quaternions).
    pub fn fixed_values(&self) -> usize {
        self.fixed
    }

    /// The objects and their contacts.
    pub fn objects(&self) -> &ObjectSet {
        &self.set
    }

    /// The rigid transform `x ↦ R x + t` that carries bone `index`'s rest geometry into the pose.
    pub fn skinning(&self, index: usize) -> Option<(DQuat, DVec3)> {
        self.skinning.get(index).copied()
    }

    /// The centre of `bone`'s joint in the pose.
    pub fn joint_centre(&self, bone: Bone) -> DVec3 {
        self.joints[bone.index()]
    }

    /// How segment `s` is scaled in its rest frame before its bone's transform (a contracted
    /// muscle; the identity for every other segment).
    pub fn scaling(&self, s: usize) -> AxialScale {
        self.scalings.get(s).copied().unwrap_or(AxialScale::IDENTITY)
    }

    /// The segments scaled in the pose (contracted muscles): (segment index, scaling).
    pub fn stretches(&self) -> Vec<(usize, AxialScale)> {
        self.scalings.iter().enumerate().filter(|(_, sc)| !sc.is_identity()).map(|(s, sc)| (s, *sc)).collect()
    }

    /// The wrinkles of object `object` in the pose: (segment, segment, crease plane), each a
    /// directional blend of the two segments (`vistel_field::Crease`).
    pub fn creases(&self, object: usize) -> Vec<(usize, usize, CreasePlane)> {
        self.creases.iter().filter(|c| c.0 == object).map(|&(_, a, b, p)| (a, b, p)).collect()
    }

    /// The contact-deformed field of object `object` at `p`.
    pub fn field(&self, object: usize, p: DVec3) -> FieldSample {
        self.set.deformed(object, p)
    }

    /// [`PosedBody::field`] and [`PosedBody::color`] at once (cheaper than both).
    pub fn shade(&self, object: usize, p: DVec3) -> (FieldSample, glam::DVec4) {
        self.set.deformed_and_color(object, p)
    }

    /// The value of [`PosedBody::field`] alone.
    pub fn field_value(&self, object: usize, p: DVec3) -> f64 {
        self.set.deformed_value(object, p)
    }

    /// Attributes of object `object` at `p` (field-weighted over its segments).
    pub fn attributes(&self, object: usize, p: DVec3) -> Attributes {
        self.set.objects().get(object).map(|o| o.attributes(p)).unwrap_or_default()
    }

    /// The colour of [`PosedBody::attributes`] alone (looked up in baked grids when posed
    /// with them).
    pub fn color(&self, object: usize, p: DVec3) -> glam::DVec4 {
        self.set.objects().get(object).map(|o| o.color(p)).unwrap_or_default()
    }

    /// The nearest hit of a ray on any object's (undeformed) surface, with its object index;
    /// exact where the primitives allow (paper §4).
    pub fn intersect_ray(&self, o: DVec3, d: DVec3, tmax: f64) -> Option<(usize, SurfaceHit)> {
        self.set
            .objects()
            .iter()
            .enumerate()
            .filter_map(|(i, obj)| obj.intersect_ray(o, d, 0.0, tmax).map(|h| (i, h)))
            .min_by(|a, b| a.1.t.total_cmp(&b.1.t))
    }
}
