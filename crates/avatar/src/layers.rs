//! Primitives under the skin (paper Fig. 4): dummy joint primitives that keep a bent elbow
//! or knee from thinning, bone primitives near the skin (the tip of the elbow, the knee cap,
//! the clavicle), muscles that contract with a joint's angle (flexing the elbow bulges the
//! biceps) and veins, offset surfaces around curves on the forearm and the back of the
//! hand. Each is a small modified polyblob attached to a bone and blended into the object
//! of the skin it lies under (`[[layer]]` in the body file). It is never seen itself — only
//! the blended skin above it — so it keeps no faces of its own: the polygonizer gives it a
//! region ([`Body::layer_reach`]) and polygonizes the skin it changes there.

use crate::body::Body;
use crate::skeleton::Pose;
use glam::DVec3;
use rayon::prelude::*;
use vistel_field::{Aabb, AxialScale, Primitive};
use vistel_humanoid::{Bone, Motion};

/// What a layer primitive stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerKind {
    /// A dummy joint primitive at a joint centre (elbow, knee).
    Dummy,
    /// A bone near the skin (olecranon, patella, clavicle).
    Bone,
    /// A muscle, contracting with a joint's angle.
    Muscle,
    /// A vein: part of an offset surface around a curve.
    Vein,
}

impl LayerKind {
    /// Parses the body file's `kind`.
    pub fn parse(s: &str) -> Option<LayerKind> {
        Some(match s {
            "dummy" => LayerKind::Dummy,
            "bone" => LayerKind::Bone,
            "muscle" => LayerKind::Muscle,
            "vein" => LayerKind::Vein,
            _ => return None,
        })
    }

    /// The body file's name of the kind.
    pub fn name(self) -> &'static str {
        match self {
            LayerKind::Dummy => "dummy",
            LayerKind::Bone => "bone",
            LayerKind::Muscle => "muscle",
            LayerKind::Vein => "vein",
        }
    }
}

/// How a muscle follows a joint: along its axis it shortens to `contraction` of its length
/// as the joint goes from the start to the end of its range (`[max(0, min), max]`), and
/// thickens across so that its volume stays the same.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// The joint whose angle drives it.
    pub joint: Bone,
    /// Which of the joint's motions.
    pub motion: Motion,
    /// Length at the end of the range relative to rest, in `(0, 1]`.
    pub contraction: f64,
    /// The muscle's centre, rest coordinates (fixed by the contraction).
    pub centre: DVec3,
    /// The muscle's unit axis, rest coordinates.
    pub axis: DVec3,
}

/// How far through `motion`'s range (0 to 1, from `max(0, min)` to `max`) `joint` is in
/// `pose` (the body's folded pose): the angle of the joint's local rotation about the
/// motion's axis (its twist in a swing-twist decomposition). 0 for a joint without the motion.
pub fn motion_fraction(pose: &Pose, joint: Bone, motion: Motion) -> f64 {
    let (Some(axis), Some((lo, hi))) = (joint.axis(motion), joint.range(motion)) else {
        return 0.0;
    };
    let q = pose.rotation(joint);
    let q = if q.is_finite() && q.length_squared() > 1e-12 { q.normalize() } else { glam::Quat::IDENTITY };
    let along = glam::Vec3::new(q.x, q.y, q.z).dot(axis);
    let mut angle = 2.0 * along.atan2(q.w).to_degrees();
    if angle > 180.0 {
        angle -= 360.0;
    } else if angle < -180.0 {
        angle += 360.0;
    }
    let start = lo.max(0.0);
    if hi <= start {
        return 0.0;
    }
    f64::from(((angle - start) / (hi - start)).clamp(0.0, 1.0))
}

impl Actuation {
    /// How far through its range (0 to 1) the joint is in `pose` (the body's folded pose),
    /// see [`motion_fraction`].
    pub fn activation(&self, pose: &Pose) -> f64 {
        motion_fraction(pose, self.joint, self.motion)
    }

    /// The muscle's scaling (rest coordinates of its bone) at `activation` ∈ [0, 1].
    pub fn scaling(&self, activation: f64) -> AxialScale {
        let axial = 1.0 - activation.clamp(0.0, 1.0) * (1.0 - self.contraction);
        AxialScale::volume_preserving(self.centre, self.axis, axial).unwrap_or(AxialScale::IDENTITY)
    }
}

/// A segment's role under the skin: `None` on a skin segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer {
    /// What it stands for.
    pub kind: LayerKind,
    /// The skin segment it was declared under (its object is the layer's).
    pub under: usize,
    /// How it contracts, for a muscle.
    pub actuation: Option<Actuation>,
}

impl Layer {
    /// The shapes a layer takes: at rest and, for a muscle, fully contracted.
    fn extreme_scalings(&self) -> Vec<AxialScale> {
        match self.actuation {
            Some(a) => vec![a.scaling(0.0), a.scaling(1.0)],
            None => vec![AxialScale::IDENTITY],
        }
    }
}

/// Sample points of `prim`'s wanted shape (vertices and face centroids).
fn surface_points(body: &Body, segment: usize, scale: AxialScale) -> Vec<DVec3> {
    let w = body.segments[segment].primitive.shape();
    let p = w.positions();
    p.iter()
        .copied()
        .chain(w.triangles().iter().map(|t| (p[t[0] as usize] + p[t[1] as usize] + p[t[2] as usize]) / 3.0))
        .map(|x| scale.scale(x))
        .collect()
}

impl Body {
    /// The skin segments (those that are not [`Layer`]s).
    pub fn skin_segments(&self) -> impl Iterator<Item = usize> + '_ {
        self.segments.iter().enumerate().filter(|(_, s)| s.layer.is_none()).map(|(i, _)| i)
    }

    /// The blended field of the skin segments `skins` at `p` (rest coordinates).
    fn skin_value(&self, skins: &[usize], p: DVec3) -> f64 {
        skins.iter().map(|&s| self.segments[s].primitive.value(p)).sum()
    }

    /// The scaling of segment `s` in `pose` (the body's folded pose): a contracting muscle's,
    /// else the identity.
    pub fn segment_scaling(&self, s: usize, pose: &Pose) -> AxialScale {
        match self.segments.get(s).and_then(|seg| seg.layer).and_then(|l| l.actuation) {
            Some(a) => a.scaling(a.activation(pose)),
            None => AxialScale::IDENTITY,
        }
    }

    /// How far layer segment `layer` lifts the skin, metres: along lines out of the skin
    /// through the points of the layer's shape, the largest distance between where the skin
    /// alone and the skin blended with the layer reach the threshold — at rest and, for a
    /// muscle, fully contracted. 0 for a skin segment or a layer away from all skin.
    pub fn layer_lift(&self, layer: usize) -> f64 {
        let Some(seg) = self.segments.get(layer) else { return 0.0 };
        let Some(l) = seg.layer else { return 0.0 };
        // Only the skin near the layer (within the 5 cm searched along each line) counts.
        let near = seg.primitive.bounds().expanded(0.06);
        let skins: Vec<usize> = self.objects[seg.object]
            .segments
            .iter()
            .copied()
            .filter(|&s| {
                let skin = &self.segments[s];
                skin.layer.is_none() && !skin.primitive.bounds().intersection(near).is_empty()
            })
            .collect();
        let skin_field = |p: DVec3| self.skin_value(&skins, p);
        let skin_gradient =
            |p: DVec3| skins.iter().map(|&s| self.segments[s].primitive.sample(p).gradient).sum::<DVec3>();
        // Where `f` falls to the threshold along `o + t d`, t in [−5, 5] cm (the fields fall
        // outwards; none found: the nearer end).
        let crossing = |f: &dyn Fn(DVec3) -> f64, o: DVec3, d: DVec3| {
            let (mut lo, mut hi) = (-0.05, 0.05);
            // (2⁻¹⁶ of 10 cm: 1.5 µm.)
            for _ in 0..16 {
                let m = 0.5 * (lo + hi);
                if f(o + d * m) >= self.threshold { lo = m } else { hi = m }
            }
            0.5 * (lo + hi)
        };
        let mut lift: f64 = 0.0;
        for sc in l.extreme_scalings() {
            let prim = vistel_field::Stretched::new(seg.primitive.clone(), sc);
            let blended = |p: DVec3| skin_field(p) + prim.value(p);
            // The shape's vertices (its face centres add nothing a bisection on 5 cm lines
            // would see), in parallel.
            let points = seg.primitive.shape().positions().iter().map(|&x| sc.scale(x)).collect::<Vec<_>>();
            let most = points
                .par_iter()
                .map(|&q| {
                    let g = skin_gradient(q);
                    if g.length_squared() == 0.0 {
                        return 0.0;
                    }
                    let d = -g.normalize();
                    crossing(&blended, q, d) - crossing(&skin_field, q, d)
                })
                .reduce(|| 0.0, f64::max);
            lift = lift.max(most);
        }
        lift
    }

    /// Where layer segment `layer` changes the skin, rest coordinates: boxes holding every
    /// point of the skin of its object that its field reaches, and every point of its own
    /// shape that pokes out of that skin — at rest and, for a muscle, fully contracted. A long
    /// layer (a muscle, a vein) gets a chain of boxes, each at most [`REACH_CHUNK`] long,
    /// which hug it far more closely than one box would. Empty for a skin segment, or a layer
    /// that reaches no skin.
    pub fn layer_reach(&self, layer: usize) -> Vec<Aabb> {
        let Some(seg) = self.segments.get(layer) else { return Vec::new() };
        let Some(l) = seg.layer else { return Vec::new() };
        let object = &self.objects[seg.object];
        let skins: Vec<usize> = object.segments.iter().copied().filter(|&s| self.segments[s].layer.is_none()).collect();
        let mut points = Vec::new();
        for sc in l.extreme_scalings() {
            let prim = vistel_field::Stretched::new(seg.primitive.clone(), sc);
            let reach = prim.bounds();
            for &s in &skins {
                if self.segments[s].primitive.bounds().intersection(reach).is_empty() {
                    continue;
                }
                points
                    .extend(surface_points(self, s, AxialScale::IDENTITY).into_iter().filter(|&p| prim.value(p) > 0.0));
            }
            points.extend(
                surface_points(self, layer, sc).into_iter().filter(|&p| self.skin_value(&skins, p) < self.threshold),
            );
        }
        if points.is_empty() {
            return Vec::new();
        }
        // Chunks along the points' longest extent.
        let bounds = Aabb::from_points(points.iter().copied());
        let (lo, size) = (bounds.min, bounds.size());
        let axis = if size.x >= size.y && size.x >= size.z {
            DVec3::X
        } else if size.y >= size.z {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let length = size.dot(axis);
        let chunks = ((length / REACH_CHUNK).ceil() as usize).max(1);
        let mut groups: Vec<Vec<DVec3>> = vec![Vec::new(); chunks];
        for p in points {
            let k = (((p - lo).dot(axis) / length.max(1e-12)) * chunks as f64) as usize;
            groups[k.min(chunks - 1)].push(p);
        }
        groups.into_iter().filter(|g| !g.is_empty()).map(Aabb::from_points).collect()
    }
}

/// Longest stretch of a layer one box of its reach covers, metres.
pub const REACH_CHUNK: f64 = 0.05;
