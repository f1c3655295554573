//! The procedural body: built from its data file, every segment a valid modified polyblob,
//! deterministic, fast to build, and bad descriptions refused.

use std::time::Instant;
use vistel_avatar::{Body, BodyParams};
use vistel_field::Primitive;

#[test]
fn procedural_body_builds_quickly_and_deterministically() {
    let t = Instant::now();
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let took = t.elapsed();
    eprintln!(
        "procedural body: {} segments, {} triangles, built in {:.1} ms",
        body.segments.len(),
        body.triangle_count(),
        took.as_secs_f64() * 1e3
    );
    assert_eq!(body.skin_segments().count(), 19);
    // Under the skin, a side: two dummies, three bones (the clavicle in four spans), the
    // biceps, three vein spans.
    assert_eq!(body.segments.len(), 19 + 2 * 12, "twelve layer segments under the skin a side");
    assert_eq!(body.objects.len(), 3);
    assert_eq!(body.joints.len(), 16);
    assert_eq!(body.contacts.len(), 2);
    let again = Body::procedural(BodyParams::default()).expect("builds");
    for (a, b) in body.segments.iter().zip(&again.segments) {
        assert_eq!(a.primitive.shape().positions(), b.primitive.shape().positions());
    }
    // Every segment's isolated surface is its shape W: the field is T on W.
    for s in &body.segments {
        let p = s.primitive.shape().positions()[7];
        assert!((s.primitive.value(p) - body.threshold).abs() < 1e-9, "{}", s.name);
    }
    // The hands have thumb and forefinger centres.
    let hand = body.segments.iter().find(|s| s.name == "hand.R").expect("mirrored hand");
    assert_eq!(hand.primitive.centre_count(), 2);
    let (l, r) = (
        body.segments.iter().find(|s| s.name == "hand.L").expect("left hand").primitive.shape().bounds().center(),
        hand.primitive.shape().bounds().center(),
    );
    assert!((l.x + r.x).abs() < 1e-9 && l.x > 0.5, "hands mirror: {l} {r}");
}

#[test]
fn proportions_change_the_body() {
    let tall = Body::procedural(BodyParams { height: 1.9, build: 1.2, ..Default::default() }).expect("builds");
    let base = Body::procedural(BodyParams::default()).expect("builds");
    let top = |b: &Body| b.segments.iter().map(|s| s.primitive.shape().bounds().max.y).fold(0.0, f64::max);
    assert!(top(&tall) > top(&base) + 0.15);
    assert!((top(&base) - 1.70).abs() < 0.05, "the default figure is about 1.70 m tall: {}", top(&base));
}

#[test]
fn bad_descriptions_are_refused_with_a_reason() {
    let p = BodyParams::default();
    let text = vistel_avatar::body::PROCEDURAL_TOML;
    for (from, to, says) in [
        ("threshold = 0.03", "threshold = 1.5", "threshold"),
        ("bone = \"leftLowerArm\"", "bone = \"leftTentacle\"", "unknown bone"),
        ("colour = \"shoes\"", "colour = \"plaid\"", "unknown colour"),
        ("segments = [\"eye.L\"]", "segments = [\"eye.X\"]", "unknown segment"),
        ("objects = [\"eye.L\", \"body\"]", "objects = [\"eye.L\", \"nobody\"]", "unknown object"),
        ("kind = \"limb\"", "kind = \"blob\"", "blob"),
        ("blend = \"joints\"", "blend = \"some\"", "some"),
    ] {
        assert!(text.contains(from), "{from}");
        let e = Body::from_toml("test", &text.replacen(from, to, 1), p).expect_err(to);
        assert!(e.to_string().contains(says), "{to}: {e}");
    }
    assert!(Body::from_toml("test", "not toml [", p).is_err());
    // Blending restricted to the joints unless the file says otherwise.
    let all = Body::from_toml("test", &text.replacen("blend = \"joints\"", "blend = \"all\"", 1), p).expect("builds");
    assert_eq!(all.blending, vistel_avatar::Blending::All);
    let unset = Body::from_toml("test", &text.replacen("blend = \"joints\"", "", 1), p).expect("builds");
    assert_eq!(unset.blending, vistel_avatar::Blending::Joints);
}

#[test]
fn segments_blend_with_their_joints_partners_and_what_lies_under_them() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let s = |n: &str| body.segments.iter().position(|x| x.name == n).unwrap_or_else(|| panic!("{n}"));
    assert!(body.blends(s("forearm.L"), s("hand.L")) && body.blends(s("hand.L"), s("forearm.L")));
    assert!(body.blends(s("chest"), s("upperArm.L")));
    // A layer blends as the segment it lies under: the biceps with the forearm too.
    assert!(body.blends(s("biceps.L"), s("forearm.L")) && body.blends(s("biceps.L"), s("upperArm.L")));
    for (a, b) in [("hand.L", "thigh.L"), ("hand.L", "head"), ("forearm.L", "abdomen"), ("thigh.L", "thigh.R")] {
        assert!(!body.blends(s(a), s(b)), "{a} and {b} must not blend");
    }
    assert!(!body.blends(s("hand.L"), 10_000), "no such segment");
}

#[test]
fn the_posed_state_near_a_box_changes_exactly_when_the_field_there_can() {
    use vistel_avatar::PosedBody;
    use vistel_field::Aabb;
    use vistel_humanoid::{Bone, Motion};
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let rest = glam::Vec3::ZERO;
    let posed = |moves: &[(Bone, Motion, f32)]| {
        let mut p = vistel_avatar::Pose::rest(rest);
        for &(b, m, d) in moves {
            p.set_motion(b, m, d).expect("in range");
        }
        PosedBody::new(&body, &p).expect("poses")
    };
    let words = |p: &PosedBody, b: Aabb| {
        let mut out = Vec::new();
        p.state_within(b, &mut out);
        out
    };
    let joint = |p: &PosedBody, bone: Bone| p.joint_centre(bone);
    let a = posed(&[(Bone::LeftLowerArm, Motion::Flexion, 20.0)]);
    let b = posed(&[(Bone::LeftLowerArm, Motion::Flexion, 35.0)]);
    let around = |c: glam::DVec3, r: f64| Aabb::new(c - glam::DVec3::splat(r), c + glam::DVec3::splat(r));
    // Around the right knee nothing changed; around the left elbow the forearm turned.
    let knee = around(joint(&a, Bone::RightLowerLeg), 0.1);
    assert!(!words(&a, knee).is_empty());
    assert_eq!(words(&a, knee), words(&b, knee));
    let elbow = around(joint(&a, Bone::LeftLowerArm), 0.05);
    assert_ne!(words(&a, elbow), words(&b, elbow));
    // Mid upper arm: the bone did not move, but the biceps contracts with the elbow.
    let mid = (joint(&a, Bone::LeftUpperArm) + joint(&a, Bone::LeftLowerArm)) * 0.5;
    let upper_arm = around(mid, 0.01);
    assert_ne!(words(&a, upper_arm), words(&b, upper_arm), "the muscle's contraction is part of the state");
    // The same pose twice: the same words everywhere.
    let again = posed(&[(Bone::LeftLowerArm, Motion::Flexion, 20.0)]);
    let all = around(glam::DVec3::ZERO, 10.0);
    assert_eq!(words(&a, all), words(&again, all));
    // Nowhere near the body: nothing.
    assert!(words(&a, around(glam::DVec3::splat(50.0), 0.1)).is_empty());
    // A stouter body on the same skeleton, posed alike: other words (its pieces' bounds).
    let stout = Body::procedural(BodyParams { build: 1.3, ..Default::default() }).expect("builds");
    let mut p = vistel_avatar::Pose::rest(rest);
    p.set_motion(Bone::LeftLowerArm, Motion::Flexion, 20.0).expect("in range");
    let s = PosedBody::new(&stout, &p).expect("poses");
    assert_ne!(words(&a, knee), words(&s, knee));
}
