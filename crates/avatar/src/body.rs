//! Bodies: the muscle-and-skin layer as modified polyblobs over the skeleton, arranged in
//! blend groups and contact pairs by a data file (paper Fig. 4). The default avatar is the
//! procedural human of `assets/body/procedural.toml`.

use crate::error::{AvatarError, Result};
use crate::proportions::BodyParams;
use crate::skeleton::Pose;
use crate::skeleton::Skeleton;
use glam::{DVec3, DVec4, Quat, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use vistel_field::{Attributes, BlendCentre, Density, ModifiedPolyblob, TriMesh, shapes};
use vistel_humanoid::{ALL, BONE_COUNT, Bone};

/// The built-in description of the procedural human.
pub const PROCEDURAL_TOML: &str = include_str!("../../../assets/body/procedural.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    threshold: f64,
    blend_width: f64,
    colours: BTreeMap<String, [f64; 3]>,
    segment: Vec<SegmentSpec>,
    object: Vec<ObjectSpec>,
    #[serde(default)]
    joint: Vec<JointSpec>,
    #[serde(default)]
    contact: Vec<ContactSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SegmentSpec {
    name: String,
    bone: String,
    colour: String,
    shape: ShapeSpec,
    #[serde(default)]
    centres: Option<CentresSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum ShapeSpec {
    Limb { from: String, to: String, radius: [f64; 2], extend: [f64; 2] },
    Ellipsoid { at: String, offset: [f64; 3], radii: [f64; 3] },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum CentresSpec {
    Along(Vec<f64>),
    Offsets(Vec<[f64; 3]>),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectSpec {
    name: String,
    segments: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointSpec {
    segments: [String; 2],
    bone: String,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactSpec {
    objects: [String; 2],
}

/// One part of the body: a modified polyblob rigidly attached to a bone, in the rest pose.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Name (`forearm.L`).
    pub name: String,
    /// The bone it moves with.
    pub bone: Bone,
    /// Index of its blend group in [`Body::objects`].
    pub object: usize,
    /// The primitive, in avatar coordinates of the rest pose.
    pub primitive: Arc<ModifiedPolyblob>,
}

/// A blend group.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyObject {
    /// Name.
    pub name: String,
    /// Indices into [`Body::segments`].
    pub segments: Vec<usize>,
}

/// Two segments of one object that blend at a joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendJoint {
    /// Parent-side segment.
    pub parent: usize,
    /// Child-side segment.
    pub child: usize,
    /// The joint's bone (the child side rotates about this joint).
    pub bone: Bone,
    /// The joint's region reaches at least this far from the joint centre (metres; 0: as
    /// far as the two fields change each other). An imported body's parts are closed by caps
    /// across their cuts; the caps are not skin, so its joints reach over them.
    pub reach: f64,
}

/// The layered figure: skeleton plus muscle-and-skin segments.
#[derive(Debug, Clone)]
pub struct Body {
    /// Proportions it was built with.
    pub params: BodyParams,
    /// The canonical skeleton (rest pose).
    pub skeleton: Skeleton,
    /// Threshold `T` of every object.
    pub threshold: f64,
    /// Segments.
    pub segments: Vec<Segment>,
    /// Blend groups.
    pub objects: Vec<BodyObject>,
    /// Blending joints (where intersection boxes go).
    pub joints: Vec<BlendJoint>,
    /// Object pairs in contact.
    pub contacts: Vec<(usize, usize)>,
    /// The skin an imported figure came with, in the rest pose, with its own weights (the
    /// skinning baselines use it; `None` for the procedural body, whose weights are made
    /// from its segments).
    pub skin: Option<Arc<BodySkin>>,
}

/// A skinned mesh of the body in its rest pose, weighted to canonical bones.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BodySkin {
    /// Rest-pose positions.
    pub positions: Vec<DVec3>,
    /// Linear RGBA colour per vertex.
    pub colors: Vec<DVec4>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Up to four canonical bone indices per vertex.
    pub joints: Vec<[u16; 4]>,
    /// Their weights (sum 1).
    pub weights: Vec<[f32; 4]>,
}

fn bad(what: impl Into<String>) -> AvatarError {
    AvatarError::Skeleton(what.into())
}

fn mirror_name(n: &str) -> Option<String> {
    n.strip_suffix(".L").map(|b| format!("{b}.R"))
}

fn mirror_bone_name(n: &str) -> String {
    Bone::from_name(n).map_or_else(|| n.to_string(), |b| b.mirror().name().to_string())
}

fn mirror_segment(s: &SegmentSpec) -> Option<SegmentSpec> {
    let name = mirror_name(&s.name)?;
    let flip = |v: [f64; 3]| [-v[0], v[1], v[2]];
    let shape = match &s.shape {
        ShapeSpec::Limb { from, to, radius, extend } => {
            ShapeSpec::Limb { from: mirror_bone_name(from), to: mirror_bone_name(to), radius: *radius, extend: *extend }
        }
        ShapeSpec::Ellipsoid { at, offset, radii } => {
            ShapeSpec::Ellipsoid { at: mirror_bone_name(at), offset: flip(*offset), radii: *radii }
        }
    };
    let centres = s.centres.clone().map(|c| match c {
        CentresSpec::Offsets(v) => CentresSpec::Offsets(v.into_iter().map(flip).collect()),
        other => other,
    });
    Some(SegmentSpec { name, bone: mirror_bone_name(&s.bone), colour: s.colour.clone(), shape, centres })
}

/// Radius of a tapered capsule around `[a, b]` in direction `w` from `c` (bisection on its
/// inside test; the shape is convex, so the answer is unique).
fn capsule_radius(c: DVec3, w: DVec3, a: DVec3, b: DVec3, ra: f64, rb: f64) -> f64 {
    let inside = |p: DVec3| {
        let e = b - a;
        let s = ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        (p - (a + e * s)).length() <= ra + (rb - ra) * s
    };
    let (mut lo, mut hi) = (0.0, (b - a).length() + ra.max(rb) * 2.0);
    for _ in 0..48 {
        let m = 0.5 * (lo + hi);
        if inside(c + w * m) { lo = m } else { hi = m }
    }
    lo
}

impl Body {
    /// The default procedural human with the given proportions.
    pub fn procedural(params: BodyParams) -> Result<Body> {
        Self::from_toml("procedural.toml", PROCEDURAL_TOML, params)
    }

    /// Builds a body from a hierarchy description (see `assets/body/procedural.toml`).
    pub fn from_toml(source: &str, text: &str, params: BodyParams) -> Result<Body> {
        let spec: FileSpec = toml::from_str(text).map_err(|e| bad(format!("{source}: {e}")))?;
        let skeleton = params.skeleton()?;
        if !(spec.threshold > 0.0 && spec.threshold < 1.0) {
            return Err(bad(format!("{source}: threshold {} must lie in (0, 1)", spec.threshold)));
        }
        let rest = skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
        let joint_pos = |name: &str| -> Result<DVec3> {
            let b = Bone::from_name(name).ok_or_else(|| bad(format!("{source}: unknown bone `{name}`")))?;
            Ok(DVec3::from(Vec3::from(rest[b.index()].translation)))
        };
        let girth = params.build as f64;
        let scale = params.height as f64 / 1.70;
        let mut specs = spec.segment.clone();
        specs.extend(spec.segment.iter().filter_map(mirror_segment));
        let mut segments: Vec<Segment> = Vec::new();
        for (i, s) in specs.iter().enumerate() {
            if specs[..i].iter().any(|o| o.name == s.name) {
                return Err(bad(format!(
                    "{source}: segment `{}` is defined twice (`.R` twins of `.L` segments are made automatically)",
                    s.name
                )));
            }
            let bone = Bone::from_name(&s.bone)
                .ok_or_else(|| bad(format!("{source}: segment `{}`: unknown bone `{}`", s.name, s.bone)))?;
            let colour = spec
                .colours
                .get(&s.colour)
                .ok_or_else(|| bad(format!("{source}: segment `{}`: unknown colour `{}`", s.name, s.colour)))?;
            let attr = Attributes { color: DVec4::new(colour[0], colour[1], colour[2], 1.0), ..Default::default() };
            let field_err = |e| AvatarError::Field { segment: s.name.clone(), source: e };
            let (mesh, centres): (TriMesh, Vec<DVec3>) = match &s.shape {
                ShapeSpec::Limb { from, to, radius, extend } => {
                    let (p0, p1) = (joint_pos(from)?, joint_pos(to)?);
                    let axis = (p1 - p0).normalize_or_zero();
                    if axis == DVec3::ZERO {
                        return Err(bad(format!("{source}: segment `{}` has zero length", s.name)));
                    }
                    let (a, b) = (p0 - axis * extend[0] * scale, p1 + axis * extend[1] * scale);
                    let (ra, rb) = (radius[0] * scale * girth, radius[1] * scale * girth);
                    let c = 0.5 * (a + b);
                    let mesh = shapes::radial_mesh(&s.name, c, 3, |w| capsule_radius(c, w, a, b, ra, rb))
                        .map_err(field_err)?;
                    let fr = match &s.centres {
                        Some(CentresSpec::Along(v)) => v.clone(),
                        None => vec![0.5],
                        Some(CentresSpec::Offsets(_)) => {
                            return Err(bad(format!("{source}: limb `{}` takes centres as fractions", s.name)));
                        }
                    };
                    (mesh, fr.iter().map(|f| p0 + (p1 - p0) * *f).collect())
                }
                ShapeSpec::Ellipsoid { at, offset, radii } => {
                    let c = joint_pos(at)? + DVec3::from_array(*offset) * scale;
                    let r = DVec3::from_array(*radii) * scale * girth;
                    let mesh = shapes::radial_mesh(&s.name, c, 3, |w| 1.0 / (w / r).length()).map_err(field_err)?;
                    let centres = match &s.centres {
                        Some(CentresSpec::Offsets(v)) => v.iter().map(|o| c + DVec3::from_array(*o) * scale).collect(),
                        None => vec![c],
                        Some(CentresSpec::Along(_)) => {
                            return Err(bad(format!("{source}: ellipsoid `{}` takes centres as offsets", s.name)));
                        }
                    };
                    (mesh, centres)
                }
            };
            let attrs = vec![attr; mesh.positions().len()];
            let uv_attrs: Vec<Attributes> =
                mesh.attributes().iter().zip(attrs).map(|(m, a)| Attributes { uv: m.uv, ..a }).collect();
            let mesh =
                TriMesh::with_attributes(&s.name, mesh.positions().to_vec(), mesh.triangles().to_vec(), uv_attrs)
                    .map_err(field_err)?;
            let length = mesh.bounds().size().max_element();
            let blend =
                centres.iter().map(|&position| BlendCentre { position, density: Density::Wyvill }).collect::<Vec<_>>();
            let primitive =
                ModifiedPolyblob::new(mesh, &blend, spec.threshold, spec.blend_width * length).map_err(field_err)?;
            segments.push(Segment { name: s.name.clone(), bone, object: usize::MAX, primitive: Arc::new(primitive) });
        }
        let names: Vec<String> = segments.iter().map(|s| s.name.clone()).collect();
        let find =
            |n: &str| names.iter().position(|s| s == n).ok_or_else(|| bad(format!("{source}: unknown segment `{n}`")));
        let mut objects = Vec::new();
        for (k, o) in spec.object.iter().enumerate() {
            let idx = o.segments.iter().map(|n| find(n)).collect::<Result<Vec<_>>>()?;
            objects.push(BodyObject { name: o.name.clone(), segments: idx.clone() });
            for i in idx {
                if segments[i].object != usize::MAX {
                    return Err(bad(format!("{source}: segment `{}` is in two objects", segments[i].name)));
                }
                segments[i].object = k;
            }
        }
        if let Some(s) = segments.iter().find(|s| s.object == usize::MAX) {
            return Err(bad(format!("{source}: segment `{}` belongs to no object", s.name)));
        }
        let mut joint_specs = spec.joint.clone();
        joint_specs.extend(spec.joint.iter().filter_map(|j| {
            let m = |n: &String| mirror_name(n).unwrap_or_else(|| n.clone());
            (j.segments.iter().any(|n| n.ends_with(".L"))).then(|| JointSpec {
                segments: [m(&j.segments[0]), m(&j.segments[1])],
                bone: mirror_bone_name(&j.bone),
            })
        }));
        let mut joints = Vec::new();
        for j in &joint_specs {
            let (p, c) = (find(&j.segments[0])?, find(&j.segments[1])?);
            let bone =
                Bone::from_name(&j.bone).ok_or_else(|| bad(format!("{source}: joint: unknown bone `{}`", j.bone)))?;
            if segments[p].object != segments[c].object {
                return Err(bad(format!("{source}: joint {:?} joins segments of different objects", j.segments)));
            }
            joints.push(BlendJoint { parent: p, child: c, bone, reach: 0.0 });
        }
        let find_obj = |n: &str| {
            objects
                .iter()
                .position(|o: &BodyObject| o.name == n)
                .ok_or_else(|| bad(format!("{source}: unknown object `{n}`")))
        };
        let contacts = spec
            .contact
            .iter()
            .map(|c| Ok((find_obj(&c.objects[0])?, find_obj(&c.objects[1])?)))
            .collect::<Result<Vec<_>>>()?;
        Ok(Body { params, skeleton, threshold: spec.threshold, segments, objects, joints, contacts, skin: None })
    }

    /// The pose this body actually takes: bones that carry no segment but sit between
    /// segments (upper chest, clavicles of the procedural human) have their rotation folded
    /// into their children, so every segment moves with exactly one bone and every joint
    /// centre stays fixed relative to both segments that meet there. World orientations of
    /// all bones are unchanged; only the joints below a folded bone shift a little.
    pub fn fold_pose(&self, pose: &Pose) -> Pose {
        let mut has_segment = [false; BONE_COUNT];
        for s in &self.segments {
            has_segment[s.bone.index()] = true;
        }
        // Bones with a segment somewhere below them (children come after parents).
        let mut feeds = has_segment;
        for b in ALL.iter().rev() {
            if let Some(p) = b.parent()
                && feeds[b.index()]
            {
                feeds[p.index()] = true;
            }
        }
        let mut out = *pose;
        for b in ALL {
            if has_segment[b.index()] || !feeds[b.index()] || b.parent().is_none() {
                continue;
            }
            let q = out.rotations[b.index()];
            out.rotations[b.index()] = Quat::IDENTITY;
            for c in ALL.iter().filter(|c| c.parent() == Some(b)) {
                out.rotations[c.index()] = (q * out.rotations[c.index()]).normalize();
            }
        }
        out
    }

    /// Total surface triangles of all segments.
    pub fn triangle_count(&self) -> usize {
        self.segments.iter().map(|s| s.primitive.shape().triangles().len()).sum()
    }
}
