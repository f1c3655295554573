//! Primitives under the skin (paper Fig. 4): dummy joint primitives, bones near the skin,
//! a biceps that bulges as the elbow flexes, veins — each measured on the exact posed field
//! against the same body built without them, and bad layer descriptions refused.

use glam::{DVec3, Vec3};
use vistel_avatar::body::PROCEDURAL_TOML;
use vistel_avatar::{Body, BodyParams, LayerKind, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};

/// The default body, and the same description without its `[[layer]]` entries.
fn bodies() -> (Body, Body) {
    let with = Body::procedural(BodyParams::default()).expect("builds");
    let skin_only = PROCEDURAL_TOML.split("# Under the skin").next().expect("text");
    let without = Body::from_toml("no layers", skin_only, BodyParams::default()).expect("builds");
    (with, without)
}

/// Distance from `axis_point` (inside the body) to the skin along `dir` (rest-frame
/// vectors, carried by `bone`'s pose transform): where the exact posed field first turns
/// negative going out, by 0.5 mm steps and then bisection.
fn skin_distance(body: &Body, pose: &Pose, bone: Bone, axis_point: DVec3, dir: DVec3) -> f64 {
    let posed = PosedBody::new(body, pose).expect("poses");
    let (r, t) = posed.skinning(bone.index()).expect("bone");
    let (p, d) = (r * axis_point + t, r * dir.normalize());
    let object = body.segments.iter().find(|s| s.bone == bone).expect("segment").object;
    let f = |x: f64| posed.field(object, p + d * x).value;
    assert!(f(0.0) > 0.0, "starts inside");
    let mut lo = 0.0;
    while f(lo + 5e-4) > 0.0 {
        lo += 5e-4;
        assert!(lo < 0.3, "leaves the body");
    }
    let mut hi = lo + 5e-4;
    for _ in 0..40 {
        let m = 0.5 * (lo + hi);
        if f(m) > 0.0 { lo = m } else { hi = m }
    }
    lo
}

fn joint(body: &Body, bone: Bone) -> DVec3 {
    let rest = body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &[]);
    DVec3::from(Vec3::from(rest[bone.index()].translation))
}

fn flexed(bone: Bone, degrees: f32) -> Pose {
    let mut p = Pose::rest(Vec3::new(0.0, 1.0, 0.0));
    p.set_motion(bone, Motion::Flexion, degrees).expect("in range");
    p
}

#[test]
fn every_kind_of_layer_is_there_mirrored_and_reaches_the_skin() {
    let (body, _) = bodies();
    for kind in [LayerKind::Dummy, LayerKind::Bone, LayerKind::Muscle, LayerKind::Vein] {
        let n = body.segments.iter().filter(|s| s.layer.is_some_and(|l| l.kind == kind)).count();
        assert!(n >= 2 && n % 2 == 0, "{n} {kind:?} layers");
    }
    for (i, s) in body.segments.iter().enumerate().filter(|(_, s)| s.layer.is_some()) {
        let layer = s.layer.expect("layer");
        let under = &body.segments[layer.under];
        assert!(under.layer.is_none() && under.object == s.object, "{} lies under skin of its object", s.name);
        let reach = body.layer_reach(i);
        assert!(!reach.is_empty(), "{} changes no skin", s.name);
        for b in &reach {
            let size = b.size().max_element();
            assert!(size > 0.003 && size < 0.15 && b.center().is_finite(), "{}: reach {b:?}", s.name);
        }
        let twin = s.name.replace(".L", ".R");
        if twin != s.name {
            let other = body.segments.iter().position(|t| t.name == twin).expect("mirrored");
            let mirrored = body.layer_reach(other);
            assert_eq!(mirrored.len(), reach.len(), "{twin} mirrors {}", s.name);
            for b in &reach {
                let flip = |p: DVec3| DVec3::new(-p.x, p.y, p.z);
                let twin_box = vistel_field::Aabb::new(flip(b.min), flip(b.max));
                let found =
                    mirrored.iter().any(|m| (m.min - twin_box.min).length() + (m.max - twin_box.max).length() < 1e-6);
                assert!(found, "{twin} mirrors {}", s.name);
            }
        }
    }
}

#[test]
fn the_biceps_bulges_as_the_elbow_flexes_and_only_there() {
    let (body, plain) = bodies();
    let (shoulder, elbow) = (joint(&body, Bone::LeftUpperArm), joint(&body, Bone::LeftLowerArm));
    let belly = shoulder.lerp(elbow, 0.58);
    let front =
        |b: &Body, deg: f32| skin_distance(b, &flexed(Bone::LeftLowerArm, deg), Bone::LeftUpperArm, belly, DVec3::Z);
    let (rest, bent) = (front(&body, 0.0), front(&body, 120.0));
    let (plain_rest, plain_bent) = (front(&plain, 0.0), front(&plain, 120.0));
    eprintln!("biceps front: {rest:.4} m at 0°, {bent:.4} m at 120°; without layers {plain_rest:.4} / {plain_bent:.4}");
    assert!(bent - rest > 0.003, "flexing the elbow bulges the biceps: {rest} → {bent}");
    assert!((plain_bent - plain_rest).abs() < 1e-4, "without the muscle nothing bulges");
    // The back of the arm (triceps side) does not bulge.
    let back = |deg: f32| skin_distance(&body, &flexed(Bone::LeftLowerArm, deg), Bone::LeftUpperArm, belly, -DVec3::Z);
    assert!((back(120.0) - back(0.0)).abs() < 1e-3, "the back of the arm stays");
    // Activation follows the joint angle through its range (elbow: 0–150°).
    let biceps = body.segments.iter().find(|s| s.name == "biceps.L").expect("biceps");
    let a = biceps.layer.and_then(|l| l.actuation).expect("actuated");
    let folded = body.fold_pose(&flexed(Bone::LeftLowerArm, 75.0));
    assert!((a.activation(&folded) - 0.5).abs() < 1e-3, "{}", a.activation(&folded));
    assert_eq!(a.activation(&body.fold_pose(&flexed(Bone::LeftUpperLeg, 60.0))), 0.0);
}

#[test]
fn bones_and_veins_raise_the_skin_above_them_and_nowhere_else() {
    let (body, plain) = bodies();
    let rest = Pose::rest(Vec3::new(0.0, 1.0, 0.0));
    let d = |b: &Body, bone: Bone, at: DVec3, dir: DVec3| skin_distance(b, &rest, bone, at, dir);
    let (elbow, wrist, knee, hip) = (
        joint(&body, Bone::LeftLowerArm),
        joint(&body, Bone::LeftHand),
        joint(&body, Bone::LeftLowerLeg),
        joint(&body, Bone::LeftUpperLeg),
    );
    let cases = [
        ("olecranon", Bone::LeftLowerArm, elbow + DVec3::X * 0.004, -DVec3::Z),
        ("patella", Bone::LeftUpperLeg, knee + DVec3::Y * 0.012, DVec3::Z),
        // Between the vein's first two points (8.5 cm and 12 cm down the forearm).
        ("forearm vein", Bone::LeftLowerArm, elbow.lerp(wrist, 0.34) + DVec3::Y * 0.003, DVec3::Z),
    ];
    let lift = |name: &str| {
        let i = body.segments.iter().position(|s| s.name == name).expect("layer");
        body.layer_lift(i)
    };
    for ((what, bone, at, dir), layer) in cases.into_iter().zip(["olecranon.L", "patella.L", "forearmVein.L#0"]) {
        let (raised, flat) = (d(&body, bone, at, dir), d(&plain, bone, at, dir));
        eprintln!("{what}: skin {:.2} mm higher; layer_lift {:.2} mm", (raised - flat) * 1e3, lift(layer) * 1e3);
        assert!(raised - flat > 0.001, "{what} raises the skin: {flat} → {raised}");
        // The lift (the most it raises the skin anywhere, as the polygonizer's level of
        // detail judges it) is at least what one line out of the skin measures, and of its
        // size.
        assert!(lift(layer) > 0.8 * (raised - flat) && lift(layer) < 3.0 * (raised - flat), "{layer}: {}", lift(layer));
        assert!((lift(layer) - lift(&layer.replace(".L", ".R"))).abs() < 1e-6, "{layer} mirrors");
    }
    assert_eq!(body.layer_lift(0), 0.0, "a skin segment lifts nothing");
    // Far from every layer (the middle of the thigh, its outer side) nothing changes.
    let thigh = hip.lerp(knee, 0.45);
    let (a, b) = (d(&body, Bone::LeftUpperLeg, thigh, DVec3::X), d(&plain, Bone::LeftUpperLeg, thigh, DVec3::X));
    assert!((a - b).abs() < 1e-9, "{a} vs {b}");
}

#[test]
fn bad_layers_are_refused_with_their_name() {
    let skin_only = PROCEDURAL_TOML.split("# Under the skin").next().expect("text");
    let layer = |body: &str| format!("{skin_only}\n[[layer]]\nname = \"x.L\"\n{body}\n");
    let ok_shape =
        "shape = { kind = \"ellipsoid\", at = \"leftLowerArm\", offset = [0.0, 0.0, 0.0], radii = [0.02, 0.02, 0.02] }";
    let capsule = "shape = { kind = \"capsule\", from = \"leftUpperArm\", to = \"leftLowerArm\", along = [0.3, 0.8], offset = [0.0, 0.0, 0.02], radius = [0.02, 0.02] }";
    let cases = [
        (format!("kind = \"gland\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{ok_shape}"), "unknown kind"),
        (format!("kind = \"bone\"\nbone = \"leftWing\"\nunder = \"upperArm.L\"\n{ok_shape}"), "unknown bone"),
        (format!("kind = \"bone\"\nbone = \"leftUpperArm\"\nunder = \"tail\"\n{ok_shape}"), "unknown segment"),
        (format!("kind = \"muscle\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{capsule}"), "needs an actuation"),
        (
            format!(
                "kind = \"bone\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{ok_shape}\nactuation = {{ joint = \"leftLowerArm\", motion = \"flexion\", contraction = 0.8 }}"
            ),
            "only a muscle",
        ),
        (
            format!(
                "kind = \"muscle\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{capsule}\nactuation = {{ joint = \"leftLowerArm\", motion = \"flexion\", contraction = 0.05 }}"
            ),
            "contraction",
        ),
        (
            format!(
                "kind = \"muscle\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{capsule}\nactuation = {{ joint = \"leftLowerArm\", motion = \"abduction\", contraction = 0.8 }}"
            ),
            "no motion",
        ),
        (
            format!(
                "kind = \"muscle\"\nbone = \"leftUpperArm\"\nunder = \"upperArm.L\"\n{ok_shape}\nactuation = {{ joint = \"leftLowerArm\", motion = \"flexion\", contraction = 0.8 }}"
            ),
            "must be a capsule",
        ),
        (
            "kind = \"vein\"\nbone = \"leftLowerArm\"\nunder = \"forearm.L\"\nshape = { kind = \"curve\", at = \"leftLowerArm\", points = [[0.1, 0.0, 0.04]], radius = 0.003 }".to_string(),
            "two points",
        ),
        (
            "kind = \"vein\"\nbone = \"leftLowerArm\"\nunder = \"forearm.L\"\nshape = { kind = \"curve\", at = \"leftLowerArm\", points = [[0.1, 0.0, 0.04], [0.1, 0.0, 0.04]], radius = 0.003 }".to_string(),
            "coincide",
        ),
        (
            "kind = \"bone\"\nbone = \"leftLowerArm\"\nunder = \"forearm.L\"\nshape = { kind = \"ellipsoid\", at = \"leftLowerArm\", offset = [0.0, 0.0, 0.0], radii = [0.02, -0.01, 0.02] }".to_string(),
            "positive radii",
        ),
        (
            "kind = \"bone\"\nbone = \"leftLowerArm\"\nunder = \"forearm.L\"\nshape = { kind = \"ellipsoid\", at = \"leftLowerArm\", offset = [0.0, 0.0, nan], radii = [0.02, 0.01, 0.02] }".to_string(),
            "finite",
        ),
    ];
    for (text, says) in cases {
        let e = Body::from_toml("test.toml", &layer(&text), BodyParams::default()).expect_err("refused");
        let msg = e.to_string();
        assert!(msg.contains(says), "{says}: {msg}");
        assert!(msg.contains("test.toml"), "names the file: {msg}");
    }
}

#[test]
fn the_inner_elbow_creases_and_the_outer_side_still_blends() {
    // The skin alone, with and without the wrinkle (the biceps and the elbow's dummy
    // primitive would otherwise shape the inner elbow too).
    let skin = PROCEDURAL_TOML.split("# Under the skin").next().expect("text");
    let wrinkle = PROCEDURAL_TOML.split("# Wrinkles (paper").nth(1).expect("a wrinkle section");
    let body = Body::from_toml("wrinkled", &format!("{skin}\n# Wrinkles (paper{wrinkle}"), BodyParams::default())
        .expect("builds");
    let unwrinkled = Body::from_toml("unwrinkled", skin, BodyParams::default()).expect("builds");
    let default = Body::procedural(BodyParams::default()).expect("builds");
    assert_eq!((body.wrinkles.len(), unwrinkled.wrinkles.len(), default.wrinkles.len()), (2, 0, 2));
    let elbow = joint(&body, Bone::LeftLowerArm);
    for deg in [0.0f32, 60.0, 130.0] {
        let pose = flexed(Bone::LeftLowerArm, deg);
        let (a, b) = (PosedBody::new(&body, &pose).expect("poses"), PosedBody::new(&unwrinkled, &pose).expect("poses"));
        let (r, t) = a.skinning(Bone::LeftUpperArm.index()).expect("bone");
        // A 16 cm cube around the elbow at 2 mm: the volume the crease takes from the blend
        // (inside blended, outside creased) on the inner side, and any change on the outer.
        let (h, n) = (0.002, 80);
        let (mut removed, mut outer_changed, mut added) = (0.0, 0usize, 0usize);
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let local =
                        DVec3::new(i as f64, j as f64, k as f64) * h - DVec3::splat(0.08) + DVec3::splat(h / 2.0);
                    let p = r * (elbow + local) + t;
                    let (fa, fb) = (a.field(0, p).value, b.field(0, p).value);
                    if fa > fb + 1e-12 {
                        added += 1;
                    }
                    if local.z < -0.02 && (fa - fb).abs() > 1e-12 {
                        outer_changed += 1;
                    }
                    if fb > 0.0 && fa <= 0.0 {
                        removed += h * h * h;
                    }
                }
            }
        }
        eprintln!("elbow {deg}°: the crease takes {:.3} cm³ of blend from the inner elbow", removed * 1e6);
        assert_eq!(added, 0, "a crease only takes away");
        assert_eq!(outer_changed, 0, "the outer side blends as before");
        if deg == 0.0 {
            // The wrinkle deepens with the elbow's flexion: a straight arm blends as before.
            assert_eq!(removed, 0.0, "a straight elbow does not crease");
        } else {
            assert!(removed > 0.05e-6, "the inner elbow creases: {removed} m³");
        }
    }
}
