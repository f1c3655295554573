//! The body's links in its blend graph: the shoulders blend only near their joints, and arms,
//! hands and thighs meet the torso and head by contact. At rest nothing changes; with an arm
//! down beside the chest the web of skin under the armpit goes and the skin swells where the
//! two press together.

use glam::{DVec3, Quat, Vec3};
use vistel_avatar::{Body, BodyParams, Pose, PosedBody, body::PROCEDURAL_TOML};
use vistel_humanoid::{Bone, Motion};

/// What of the body's links a test keeps.
#[derive(Clone, Copy, PartialEq)]
enum Links {
    None,
    Reach,
    All,
}

/// The procedural body with its reaches and segment contacts, or without some.
fn body(links: Links) -> Body {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    match links {
        Links::All => body,
        Links::Reach => Body { segment_contacts: Vec::new(), ..body },
        Links::None => body.without_links(),
    }
}

#[test]
fn the_procedural_body_names_its_contacts_on_both_sides() {
    let (linked, plain) = (body(Links::All), body(Links::None));
    assert!(plain.segment_contacts.is_empty() && plain.joints.iter().all(|j| j.reach.is_none()));
    let s = |n: &str| linked.segments.iter().position(|x| x.name == n).unwrap_or_else(|| panic!("{n}"));
    for (a, b) in [("hand.L", "head"), ("hand.R", "head"), ("upperArm.R", "chest"), ("forearm.L", "thigh.L")] {
        let key = (s(a).min(s(b)), s(a).max(s(b)));
        assert!(linked.segment_contacts.contains(&key), "{a} against {b}");
    }
    assert_eq!(linked.segment_contacts.len(), 14, "seven pairs, mirrored");
    let shoulders: Vec<_> = linked.joints.iter().filter(|j| j.reach.is_some()).collect();
    assert_eq!(shoulders.len(), 2);
    assert!(
        shoulders
            .iter()
            .all(|j| (j.reach.unwrap_or(0.0) - 0.12 * f64::from(BodyParams::default().height) / 1.70).abs() < 1e-12)
    );
}

/// A 5 mm grid around the left shoulder.
fn around_the_shoulder() -> impl Iterator<Item = DVec3> {
    let rest = body(Links::None).skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
    let shoulder = DVec3::from(Vec3::from(rest[Bone::LeftUpperArm.index()].translation));
    let n = 60;
    let f = move |t: usize| t as f64 / n as f64;
    (0..n * n * n).map(move |t| {
        let (i, j, k) = (t / (n * n), t / n % n, t % n);
        shoulder + DVec3::new(-0.15 + 0.3 * f(i), -0.4 + 0.5 * f(j), -0.15 + 0.3 * f(k))
    })
}

/// Points of the grid inside `a` only and inside `b` only.
fn compare(pose: &Pose, a: Links, b: Links) -> (usize, usize) {
    let (a, b) = (body(a), body(b));
    let (a, b) = (PosedBody::new(&a, pose).expect("poses"), PosedBody::new(&b, pose).expect("poses"));
    let (mut only_a, mut only_b) = (0, 0);
    for q in around_the_shoulder() {
        match (a.field_value(0, q) > 0.0, b.field_value(0, q) > 0.0) {
            (true, false) => only_a += 1,
            (false, true) => only_b += 1,
            _ => {}
        }
    }
    (only_a, only_b)
}

fn arm_down() -> Pose {
    let mut down = Pose::rest(Vec3::ZERO);
    down.set_motion(Bone::LeftUpperArm, Motion::Abduction, 5.0).expect("motion");
    down
}

#[test]
fn the_rest_pose_is_unchanged_and_an_arm_down_loses_its_web() {
    assert_eq!(compare(&Pose::rest(Vec3::ZERO), Links::None, Links::All), (0, 0), "the rest pose's shoulder changed");
    // The web under the armpit goes (the bulge is under the grid's 5 mm).
    let (lost, gained) = compare(&arm_down(), Links::None, Links::All);
    assert!(lost > 10 && gained == 0, "lost {lost}, gained {gained}");
}

#[test]
fn an_arm_pressed_against_the_chest_swells_it_and_loses_nothing() {
    let pose = arm_down();
    let (reach, all) = (body(Links::Reach), body(Links::All));
    let near = -0.2 * all.threshold;
    let (reach, all) = (PosedBody::new(&reach, &pose).expect("poses"), PosedBody::new(&all, &pose).expect("poses"));
    let mut swollen = 0;
    for q in around_the_shoulder() {
        let (before, after) = (reach.field_value(0, q), all.field_value(0, q));
        // The union is kept: nothing inside without the contacts is outside with them.
        assert!(before <= 0.0 || after > 0.0, "at {q}: {before} → {after}");
        if after > before + 1e-6 && after > near {
            swollen += 1;
        }
    }
    eprintln!("{swollen} points nearer the surface");
    assert!(swollen > 100, "only {swollen} points nearer the surface");
}

#[test]
fn bad_links_in_a_body_file_are_refused_with_a_reason() {
    let p = BodyParams::default();
    let hand_head = "[[contact]]\nsegments = [\"hand.L\", \"head\"]\n";
    assert!(PROCEDURAL_TOML.contains(hand_head) && PROCEDURAL_TOML.contains("reach = 0.12"));
    let both = "[[contact]]\nobjects = [\"eye.L\", \"body\"]\nsegments = [\"hand.L\", \"head\"]\n";
    for (from, to, says) in [
        ("reach = 0.12", "reach = 0.0", "reach 0"),
        ("reach = 0.12", "reach = 2.0", "reach 2"),
        ("reach = 0.12", "reach = nan", "reach NaN"),
        (hand_head, "[[contact]]\nsegments = [\"eye.L\", \"head\"]\n", "two different segments of one object"),
        (hand_head, "[[contact]]\nsegments = [\"hand.L\", \"hand.L\"]\n", "two different segments of one object"),
        (hand_head, "[[contact]]\nsegments = [\"hand.L\", \"tail\"]\n", "unknown segment `tail`"),
        (hand_head, "[[contact]]\n", "either `objects` or `segments`"),
        (hand_head, both, "either `objects` or `segments`"),
    ] {
        let e = Body::from_toml("test", &PROCEDURAL_TOML.replacen(from, to, 1), p).expect_err(to);
        assert!(e.to_string().contains(says), "{to}: {e}");
    }
}

#[test]
fn an_elbow_that_blends_only_near_its_joint_keeps_its_wrinkle_local_too() {
    // The body file allows a reach on any joint; at the elbow, which also wrinkles, the
    // crease's groove must fade with the blend it carves, or where the blend has faded it
    // would cut into the union of the arm's parts. So every point is at least as deep as in
    // its deepest part: F ≥ maxᵢ fᵢ − T (no contacts here, whose law may take from a sum).
    let text = PROCEDURAL_TOML.replace(
        "segments = [\"upperArm.L\", \"forearm.L\"]\nbone = \"leftLowerArm\"\n",
        "segments = [\"upperArm.L\", \"forearm.L\"]\nbone = \"leftLowerArm\"\nreach = 0.1\n",
    );
    let mut reaching = Body::from_toml("elbow", &text, BodyParams::default()).expect("builds");
    reaching.segment_contacts.clear();
    assert_eq!(reaching.joints.iter().filter(|j| j.reach.is_some()).count(), 4, "shoulders and elbows reach");
    let plain = body(Links::None);
    for flexion in [0.0, 90.0, 150.0] {
        let mut pose = Pose::rest(Vec3::ZERO);
        pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, flexion).expect("motion");
        let (a, b) = (PosedBody::new(&plain, &pose).expect("poses"), PosedBody::new(&reaching, &pose).expect("poses"));
        let object = &b.objects().objects()[0];
        let c = b.joint_centre(Bone::LeftLowerArm);
        let (mut below, mut lost, mut changed) = (0, 0, 0);
        let n = 40;
        for t in 0..n * n * n {
            let f = DVec3::new((t / (n * n)) as f64, (t / n % n) as f64, (t % n) as f64) / (n - 1) as f64;
            let q = c + (f - 0.5) * 0.3;
            let deepest = object.primitives().iter().map(|p| p.value(q)).fold(0.0, f64::max) - object.threshold();
            let (x, y) = (a.field_value(0, q), b.field_value(0, q));
            below += usize::from(y < deepest - 1e-9);
            lost += usize::from(x > 0.0 && y <= 0.0);
            changed += usize::from((x - y).abs() > 1e-6);
        }
        eprintln!("elbow flexed {flexion}°: {below} below their deepest part, {lost} points lost, {changed} changed");
        assert_eq!(below, 0, "elbow flexed {flexion}°: {below} points below their deepest part");
        // Straight or at a right angle the skin is the same; bent far, the web inside the
        // elbow beyond the reach goes.
        if flexion < 100.0 {
            assert_eq!(lost, 0, "elbow flexed {flexion}°");
        } else {
            assert!(changed > 100, "elbow flexed {flexion}°: only {changed} points changed");
        }
    }
}
