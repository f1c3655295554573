//! Bodies: the muscle-and-skin layer as modified polyblobs over the skeleton, arranged in
//! blend groups and contact pairs by a data file (paper Fig. 4). The default avatar is the
//! procedural human of `assets/body/procedural.toml`.

use crate::error::{AvatarError, Result};
use crate::layers::{Actuation, Layer, LayerKind};
use crate::proportions::BodyParams;
use crate::skeleton::Pose;
use crate::skeleton::Skeleton;
use glam::{DVec3, DVec4, Quat, Vec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use vistel_field::{Attributes, BlendCentre, Density, ModifiedPolyblob, Primitive, TriMesh, shapes};
use vistel_humanoid::{ALL, BONE_COUNT, Bone, Motion};

/// The built-in description of the procedural human.
pub const PROCEDURAL_TOML: &str = include_str!("../../../assets/body/procedural.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    threshold: f64,
    blend_width: f64,
    #[serde(default)]
    blend: Blending,
    colours: BTreeMap<String, [f64; 3]>,
    segment: Vec<SegmentSpec>,
    object: Vec<ObjectSpec>,
    #[serde(default)]
    joint: Vec<JointSpec>,
    #[serde(default)]
    contact: Vec<ContactSpec>,
    #[serde(default)]
    layer: Vec<LayerSpec>,
    #[serde(default)]
    wrinkle: Vec<WrinkleSpec>,
}

/// Which segments of an object blend (the body file's `blend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Blending {
    /// Only the two segments of a blend joint (and what lies under each of them) blend; any
    /// other two meet without blending — a hand on a thigh, a forearm across the chest, a
    /// hand at the face keep their own shapes (`vistel_field::BlendGraph`).
    #[default]
    Joints,
    /// Every segment of an object blends with every other (the plain sum `Σ f − T`).
    All,
}

/// A wrinkle by directional blending at a joint (see [`Wrinkle`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WrinkleSpec {
    /// The joint's bone (a `[[joint]]` of the file).
    joint: String,
    /// Direction of the crease side in the rest pose.
    side: [f64; 3],
    /// Half-width of the band between blend and crease, metres.
    width: f64,
}

/// A primitive under the skin (see [`crate::layers`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerSpec {
    name: String,
    kind: String,
    bone: String,
    /// The skin segment it lies under and blends with.
    under: String,
    #[serde(default)]
    colour: Option<String>,
    shape: LayerShapeSpec,
    #[serde(default)]
    actuation: Option<ActuationSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum LayerShapeSpec {
    /// A tapered capsule between the points at fractions `along` of the line from joint
    /// `from` to joint `to`, moved by `offset`.
    Capsule { from: String, to: String, along: [f64; 2], offset: [f64; 3], radius: [f64; 2] },
    /// An ellipsoid at joint `at` plus `offset`.
    Ellipsoid { at: String, offset: [f64; 3], radii: [f64; 3] },
    /// A tube of `radius` along the polyline of `points` (offsets from joint `at`), one
    /// capsule per span.
    Curve { at: String, points: Vec<[f64; 3]>, radius: f64 },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuationSpec {
    joint: String,
    motion: String,
    contraction: f64,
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
    /// Metres from the joint's centre within which the two blend (absent: everywhere).
    #[serde(default)]
    reach: Option<f64>,
}

/// Two objects in contact, or two segments of one object.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactSpec {
    #[serde(default)]
    objects: Option<[String; 2]>,
    #[serde(default)]
    segments: Option<[String; 2]>,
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
    /// `Some` for a primitive under the skin (muscle, bone, dummy joint, vein), which keeps no
    /// faces of its own.
    pub layer: Option<Layer>,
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
    /// What the joint's region must hold besides where the two fields change each other
    /// (rest coordinates; empty: nothing more). An imported body's parts are closed by caps
    /// across their cuts; the caps are not skin, so its joints' regions hold them.
    pub cover: vistel_field::Aabb,
    /// Where blending is restricted to the joints: the distance from the joint's centre
    /// within which the two blend (`vistel_field::LocalBlend`; `None`: wherever they
    /// reach each other). An upper arm hanging beside the chest meets it below the shoulder
    /// without a web of skin between them.
    pub reach: Option<f64>,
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
    /// Segment pairs of one object in contact where they do not blend (arms against the
    /// torso, a hand against the face or a thigh; `vistel_field::GraphContact`): the skin
    /// swells around where one presses into the other. Only where blending is restricted
    /// to the joints ([`Blending::Joints`]).
    pub segment_contacts: Vec<(usize, usize)>,
    /// Joints that wrinkle on one side (directional blending).
    pub wrinkles: Vec<Wrinkle>,
    /// Which segments of an object blend.
    pub blending: Blending,
    /// The skin an imported figure came with, in the rest pose, with its own weights (the
    /// skinning baselines use it; `None` for the procedural body, whose weights are made
    /// from its segments).
    pub skin: Option<Arc<BodySkin>>,
}

/// A wrinkle (paper §3.1, Fig. 11): at blend joint `joint`, the two segments blend on one
/// side and meet by union — a crease — on the side `side` points to (the inner elbow).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrinkle {
    /// Index into [`Body::joints`].
    pub joint: usize,
    /// Unit direction of the crease side, in the rest pose, turning with the parent segment.
    pub side: DVec3,
    /// Half-width of the band between blend and crease, metres.
    pub width: f64,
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

/// Two segment names, each mirrored to the right where it is a left one.
fn mirror_pair(pair: &[String; 2]) -> [String; 2] {
    pair.clone().map(|n| mirror_name(&n).unwrap_or(n))
}

fn mirror_bone_name(n: &str) -> String {
    Bone::from_name(n).map_or_else(|| n.to_string(), |b| b.mirror().name().to_string())
}

/// An offset mirrored across the YZ plane (left ↔ right).
fn flip_x(v: [f64; 3]) -> [f64; 3] {
    [-v[0], v[1], v[2]]
}

fn mirror_segment(s: &SegmentSpec) -> Option<SegmentSpec> {
    let name = mirror_name(&s.name)?;
    let flip = flip_x;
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

fn mirror_layer(l: &LayerSpec) -> Option<LayerSpec> {
    let name = mirror_name(&l.name)?;
    let flip = flip_x;
    let shape = match &l.shape {
        LayerShapeSpec::Capsule { from, to, along, offset, radius } => LayerShapeSpec::Capsule {
            from: mirror_bone_name(from),
            to: mirror_bone_name(to),
            along: *along,
            offset: flip(*offset),
            radius: *radius,
        },
        LayerShapeSpec::Ellipsoid { at, offset, radii } => {
            LayerShapeSpec::Ellipsoid { at: mirror_bone_name(at), offset: flip(*offset), radii: *radii }
        }
        LayerShapeSpec::Curve { at, points, radius } => LayerShapeSpec::Curve {
            at: mirror_bone_name(at),
            points: points.iter().copied().map(flip).collect(),
            radius: *radius,
        },
    };
    let actuation = l.actuation.clone().map(|a| ActuationSpec { joint: mirror_bone_name(&a.joint), ..a });
    Some(LayerSpec {
        name,
        kind: l.kind.clone(),
        bone: mirror_bone_name(&l.bone),
        under: mirror_name(&l.under).unwrap_or_else(|| l.under.clone()),
        colour: l.colour.clone(),
        shape,
        actuation,
    })
}

fn field_error(segment: &str) -> impl Fn(vistel_field::FieldError) -> AvatarError + '_ {
    move |source| AvatarError::Field { segment: segment.to_string(), source }
}

/// A closed tapered capsule around `[a, b]`, as a radial mesh from its middle.
fn capsule_mesh(name: &str, a: DVec3, b: DVec3, ra: f64, rb: f64) -> Result<TriMesh> {
    let c = 0.5 * (a + b);
    shapes::radial_mesh(name, c, 3, |w| capsule_radius(c, w, a, b, ra, rb)).map_err(field_error(name))
}

/// A closed tapered capsule for a small primitive under the skin: thin and long, so its
/// directions are spread along its axis (a plain radial mesh would leave its sides a few
/// long slivers).
fn layer_capsule_mesh(name: &str, a: DVec3, b: DVec3, ra: f64, rb: f64) -> Result<TriMesh> {
    let c = 0.5 * (a + b);
    let aspect = ((b - a).length() + ra + rb) / (ra + rb);
    shapes::radial_mesh_along(name, c, b - a, aspect, 3, |w| capsule_radius(c, w, a, b, ra, rb))
        .map_err(field_error(name))
}

/// A closed ellipsoid of semi-axes `r` around `c`.
fn ellipsoid_mesh(name: &str, c: DVec3, r: DVec3) -> Result<TriMesh> {
    shapes::radial_mesh(name, c, 3, |w| 1.0 / (w / r).length()).map_err(field_error(name))
}

/// A segment's modified polyblob: `mesh` coloured by `attr` (its UVs kept), blending through
/// `centres` with a blend width of `blend_width` times its size.
fn polyblob(
    name: &str,
    mesh: &TriMesh,
    centres: &[DVec3],
    attr: Attributes,
    threshold: f64,
    blend_width: f64,
) -> Result<ModifiedPolyblob> {
    let attrs: Vec<Attributes> = mesh.attributes().iter().map(|m| Attributes { uv: m.uv, ..attr }).collect();
    let mesh = TriMesh::with_attributes(name, mesh.positions().to_vec(), mesh.triangles().to_vec(), attrs)
        .map_err(field_error(name))?;
    let length = mesh.bounds().size().max_element();
    let blend = centres.iter().map(|&position| BlendCentre { position, density: Density::Wyvill }).collect::<Vec<_>>();
    ModifiedPolyblob::new(mesh, &blend, threshold, blend_width * length).map_err(field_error(name))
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

/// One segment of a layer: name, shape, blend centres, and a capsule's ends (a muscle's axis).
type LayerPart = (String, TriMesh, Vec<DVec3>, Option<(DVec3, DVec3)>);

/// What building a layer needs from the body being built.
struct LayerContext<'a> {
    source: &'a str,
    spec: &'a FileSpec,
    joint_pos: &'a dyn Fn(&str) -> Result<DVec3>,
    scale: f64,
    girth: f64,
}

impl LayerContext<'_> {
    /// The segments of layer `l` (one, or one per span of a curve), lying under segment
    /// `under` of `segments`.
    fn build(&self, l: &LayerSpec, under: usize, segments: &[Segment]) -> Result<Vec<Segment>> {
        let source = self.source;
        let fail = |what: String| bad(format!("{source}: layer `{}`: {what}", l.name));
        let kind = LayerKind::parse(&l.kind)
            .ok_or_else(|| fail(format!("unknown kind `{}` (dummy, bone, muscle or vein)", l.kind)))?;
        let bone = Bone::from_name(&l.bone).ok_or_else(|| fail(format!("unknown bone `{}`", l.bone)))?;
        let colour = match &l.colour {
            Some(c) => {
                let c = self.spec.colours.get(c).ok_or_else(|| fail(format!("unknown colour `{c}`")))?;
                DVec4::new(c[0], c[1], c[2], 1.0)
            }
            // The skin's own colour at its middle.
            None => segments[under].primitive.attributes(segments[under].primitive.bounds().center()).color,
        };
        let attr = Attributes { color: colour, ..Default::default() };
        let numbers: Vec<f64> = match &l.shape {
            LayerShapeSpec::Capsule { along, offset, radius, .. } => [&along[..], &offset[..], &radius[..]].concat(),
            LayerShapeSpec::Ellipsoid { offset, radii, .. } => [&offset[..], &radii[..]].concat(),
            LayerShapeSpec::Curve { points, radius, .. } => points.iter().flatten().copied().chain([*radius]).collect(),
        };
        if numbers.iter().any(|x| !x.is_finite()) {
            return Err(fail("every number of its shape must be finite".into()));
        }
        let (s, g) = (self.scale, self.scale * self.girth);
        let mut parts: Vec<LayerPart> = Vec::new();
        match &l.shape {
            LayerShapeSpec::Capsule { from, to, along, offset, radius } => {
                let (p0, p1) = ((self.joint_pos)(from)?, (self.joint_pos)(to)?);
                let off = DVec3::from_array(*offset) * s;
                let (a, b) = (p0 + (p1 - p0) * along[0] + off, p0 + (p1 - p0) * along[1] + off);
                if (b - a).length() < 1e-4 || radius.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
                    return Err(fail("a capsule needs two distinct ends and positive radii".into()));
                }
                let mesh = layer_capsule_mesh(&l.name, a, b, radius[0] * g, radius[1] * g)?;
                parts.push((l.name.clone(), mesh, vec![a.lerp(b, 0.25), a.lerp(b, 0.75)], Some((a, b))));
            }
            LayerShapeSpec::Ellipsoid { at, offset, radii } => {
                let c = (self.joint_pos)(at)? + DVec3::from_array(*offset) * s;
                if radii.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
                    return Err(fail("an ellipsoid needs positive radii".into()));
                }
                parts.push((l.name.clone(), ellipsoid_mesh(&l.name, c, DVec3::from_array(*radii) * g)?, vec![c], None));
            }
            LayerShapeSpec::Curve { at, points, radius } => {
                let base = (self.joint_pos)(at)?;
                let pts: Vec<DVec3> = points.iter().map(|p| base + DVec3::from_array(*p) * s).collect();
                if pts.len() < 2 || !(radius.is_finite() && *radius > 0.0) {
                    return Err(fail("a curve needs two points or more and a positive radius".into()));
                }
                for (k, w) in pts.windows(2).enumerate() {
                    if (w[1] - w[0]).length() < 1e-4 {
                        return Err(fail(format!("points {k} and {} coincide", k + 1)));
                    }
                    let name = format!("{}#{k}", l.name);
                    let mesh = layer_capsule_mesh(&name, w[0], w[1], radius * g, radius * g)?;
                    parts.push((name, mesh, vec![w[0].lerp(w[1], 0.25), w[0].lerp(w[1], 0.75)], None));
                }
            }
        }
        let actuation = match (&l.actuation, kind) {
            (Some(a), LayerKind::Muscle) => {
                let joint =
                    Bone::from_name(&a.joint).ok_or_else(|| fail(format!("actuation: unknown bone `{}`", a.joint)))?;
                let motion = Motion::parse(&a.motion)
                    .filter(|m| joint.axis(*m).is_some())
                    .ok_or_else(|| fail(format!("actuation: `{}` has no motion `{}`", a.joint, a.motion)))?;
                if !(a.contraction.is_finite() && a.contraction > 0.2 && a.contraction <= 1.0) {
                    return Err(fail(format!("actuation: contraction {} must lie in (0.2, 1]", a.contraction)));
                }
                let Some((_, _, _, Some((p, q)))) = parts.first() else {
                    return Err(fail("a muscle must be a capsule (its axis runs from end to end)".into()));
                };
                Some(Actuation {
                    joint,
                    motion,
                    contraction: a.contraction,
                    centre: 0.5 * (*p + *q),
                    axis: (*q - *p).normalize(),
                })
            }
            (None, LayerKind::Muscle) => return Err(fail("a muscle needs an actuation".into())),
            (Some(_), _) => return Err(fail("only a muscle takes an actuation".into())),
            (None, _) => None,
        };
        parts
            .into_iter()
            .map(|(name, mesh, centres, _)| {
                let primitive = polyblob(&name, &mesh, &centres, attr, self.spec.threshold, self.spec.blend_width)?;
                Ok(Segment {
                    name,
                    bone,
                    object: usize::MAX,
                    primitive: Arc::new(primitive),
                    layer: Some(Layer { kind, under, actuation }),
                })
            })
            .collect()
    }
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
            let (mesh, centres): (TriMesh, Vec<DVec3>) = match &s.shape {
                ShapeSpec::Limb { from, to, radius, extend } => {
                    let (p0, p1) = (joint_pos(from)?, joint_pos(to)?);
                    let axis = (p1 - p0).normalize_or_zero();
                    if axis == DVec3::ZERO {
                        return Err(bad(format!("{source}: segment `{}` has zero length", s.name)));
                    }
                    let (a, b) = (p0 - axis * extend[0] * scale, p1 + axis * extend[1] * scale);
                    let (ra, rb) = (radius[0] * scale * girth, radius[1] * scale * girth);
                    let mesh = capsule_mesh(&s.name, a, b, ra, rb)?;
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
                    let mesh = ellipsoid_mesh(&s.name, c, r)?;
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
            let primitive = polyblob(&s.name, &mesh, &centres, attr, spec.threshold, spec.blend_width)?;
            segments.push(Segment {
                name: s.name.clone(),
                bone,
                object: usize::MAX,
                primitive: Arc::new(primitive),
                layer: None,
            });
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
        joint_specs.extend(spec.joint.iter().filter(|j| j.segments.iter().any(|n| n.ends_with(".L"))).map(|j| {
            JointSpec { segments: mirror_pair(&j.segments), bone: mirror_bone_name(&j.bone), reach: j.reach }
        }));
        let mut joints = Vec::new();
        for j in &joint_specs {
            let (p, c) = (find(&j.segments[0])?, find(&j.segments[1])?);
            let bone =
                Bone::from_name(&j.bone).ok_or_else(|| bad(format!("{source}: joint: unknown bone `{}`", j.bone)))?;
            if segments[p].object != segments[c].object {
                return Err(bad(format!("{source}: joint {:?} joins segments of different objects", j.segments)));
            }
            let reach = match j.reach {
                None => None,
                Some(r) if r.is_finite() && r > 0.0 && r < 1.0 => Some(r * scale),
                Some(r) => {
                    return Err(bad(format!("{source}: joint {:?}: reach {r} must lie in (0, 1) metres", j.segments)));
                }
            };
            joints.push(BlendJoint { parent: p, child: c, bone, cover: vistel_field::Aabb::EMPTY, reach });
        }
        let find_obj = |n: &str| {
            objects
                .iter()
                .position(|o: &BodyObject| o.name == n)
                .ok_or_else(|| bad(format!("{source}: unknown object `{n}`")))
        };
        let mut contacts = Vec::new();
        let mut segment_contacts = Vec::new();
        for c in &spec.contact {
            match (&c.objects, &c.segments) {
                (Some([a, b]), None) => contacts.push((find_obj(a)?, find_obj(b)?)),
                (None, Some(pair)) => {
                    for [a, b] in [pair.clone(), mirror_pair(pair)] {
                        let (ia, ib) = (find(&a)?, find(&b)?);
                        if ia == ib || segments[ia].object != segments[ib].object {
                            return Err(bad(format!(
                                "{source}: contact {:?}: two different segments of one object (objects in contact are named by `objects`)",
                                [a, b]
                            )));
                        }
                        let key = (ia.min(ib), ia.max(ib));
                        if !segment_contacts.contains(&key) {
                            segment_contacts.push(key);
                        }
                    }
                }
                _ => {
                    return Err(bad(format!(
                        "{source}: a [[contact]] names either `objects` or `segments`, not {c:?}"
                    )));
                }
            }
        }
        let mut layer_specs = spec.layer.clone();
        layer_specs.extend(spec.layer.iter().filter_map(mirror_layer));
        let ctx = LayerContext { source, spec: &spec, joint_pos: &joint_pos, scale, girth };
        for l in &layer_specs {
            let under = find(&l.under)?;
            for seg in ctx.build(l, under, &segments)? {
                if segments.iter().any(|s| s.name == seg.name) {
                    return Err(bad(format!("{source}: layer `{}` is defined twice", seg.name)));
                }
                objects[segments[under].object].segments.push(segments.len());
                segments.push(Segment { object: segments[under].object, ..seg });
            }
        }
        let mut wrinkle_specs = spec.wrinkle.clone();
        wrinkle_specs.extend(spec.wrinkle.iter().filter_map(|w| {
            let mirrored = mirror_bone_name(&w.joint);
            (mirrored != w.joint).then(|| WrinkleSpec { joint: mirrored, side: flip_x(w.side), ..*w })
        }));
        let mut wrinkles = Vec::new();
        for w in &wrinkle_specs {
            let fail = |what: &str| bad(format!("{source}: wrinkle at `{}`: {what}", w.joint));
            let bone = Bone::from_name(&w.joint).ok_or_else(|| fail("unknown bone"))?;
            let joint = joints.iter().position(|j| j.bone == bone).ok_or_else(|| fail("no such [[joint]]"))?;
            let side = DVec3::from_array(w.side);
            if !(side.is_finite() && side.length() > 1e-6) {
                return Err(fail("side must be a finite, non-zero direction"));
            }
            if !(w.width.is_finite() && w.width > 0.0 && w.width < 0.5) {
                return Err(fail("width must lie in (0, 0.5) metres"));
            }
            wrinkles.push(Wrinkle { joint, side: side.normalize(), width: w.width * scale });
        }
        Ok(Body {
            params,
            skeleton,
            threshold: spec.threshold,
            segments,
            objects,
            joints,
            contacts,
            segment_contacts,
            wrinkles,
            blending: spec.blend,
            skin: None,
        })
    }

    /// The same body without its blend graph's links: every joint blends wherever its two
    /// ends reach each other ([`BlendJoint::reach`] cleared) and no segments of one object
    /// meet by contact ([`Body::segment_contacts`] cleared). For comparisons.
    pub fn without_links(&self) -> Body {
        let mut body = self.clone();
        body.segment_contacts.clear();
        for j in &mut body.joints {
            j.reach = None;
        }
        body
    }

    /// Whether segments `a` and `b` (of one object) blend: always under [`Blending::All`];
    /// under [`Blending::Joints`] when they are one segment or a blend joint's two ends, a
    /// layer counting as the segment it lies under.
    pub fn blends(&self, a: usize, b: usize) -> bool {
        let unit = |s: usize| self.segments.get(s).map(|seg| seg.layer.as_ref().map_or(s, |l| l.under));
        let (Some(ua), Some(ub)) = (unit(a), unit(b)) else { return false };
        self.blending == Blending::All
            || ua == ub
            || self.joints.iter().any(|j| (j.parent, j.child) == (ua, ub) || (j.parent, j.child) == (ub, ua))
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

    /// Total surface triangles of all skin segments (layers have no faces of their own).
    pub fn triangle_count(&self) -> usize {
        self.skin_segments().map(|s| self.segments[s].primitive.shape().triangles().len()).sum()
    }
}
