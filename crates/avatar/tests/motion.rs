//! Skeleton, forward kinematics, flex requests, and the CMU BVH clip retargeted onto the
//! canonical skeleton, compared with the clip itself (the ground truth).

use glam::{Quat, Vec3};
use std::path::Path;
use vistel_avatar::{AvatarError, BodyParams, BvhClip, Joint, Pose, Retarget, Skeleton, parse_flex};
use vistel_humanoid::{Bone, Motion};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

fn cmu() -> BvhClip {
    assert!(Path::new(CMU).exists(), "{CMU} is missing: install Debian's assimp-testmodels (scripts/test.sh does)");
    BvhClip::load(Path::new(CMU)).expect("the CMU clip parses")
}

#[test]
fn cmu_clip_parses_with_its_hierarchy() {
    let c = cmu();
    assert_eq!(c.skeleton().joints().len(), 31);
    assert_eq!(c.frame_count(), 2752);
    assert!((c.frame_time() - 0.008_333_3).abs() < 1e-6);
    assert!(c.skeleton().find("LeftForeArm").is_some());
}

#[test]
fn retargeted_limbs_point_where_the_clip_points() {
    let clip = cmu();
    let body = BodyParams::default();
    let skel = body.skeleton().expect("valid body");
    let dirs = body.bone_directions();
    let offsets = body.offsets();
    let rt = Retarget::cmu(&clip, &dirs, offsets[Bone::Hips.index()].y).expect("maps");
    let limbs = [
        (Bone::LeftUpperArm, "LeftArm"),
        (Bone::LeftLowerArm, "LeftForeArm"),
        (Bone::RightUpperArm, "RightArm"),
        (Bone::RightLowerArm, "RightForeArm"),
        (Bone::LeftUpperLeg, "LeftUpLeg"),
        (Bone::LeftLowerLeg, "LeftLeg"),
        (Bone::RightUpperLeg, "RightUpLeg"),
        (Bone::RightLowerLeg, "RightLeg"),
        (Bone::Chest, "Spine"),
    ];
    let mut worst = 0.0f32;
    for frame in (0..clip.frame_count()).step_by(50) {
        let pose = rt.pose(&clip, frame).expect("frame exists");
        let world = skel.forward_kinematics(pose.root_position, pose.root_rotation, &pose.rotations);
        let truth = clip.world(frame).expect("frame exists");
        for (bone, joint) in limbs {
            let j = clip.skeleton().find(joint).expect("joint exists");
            let want = (truth[j].matrix3 * glam::Vec3A::from(clip.rest_direction(j))).normalize();
            let got = (world[bone.index()].matrix3 * glam::Vec3A::from(dirs[bone.index()])).normalize();
            worst = worst.max(want.angle_between(got).to_degrees());
        }
    }
    eprintln!("worst limb direction error over every 50th frame: {worst:.4}°");
    assert!(worst < 0.05, "retargeted limbs deviate by {worst}°");
}

#[test]
fn interpolated_time_sampling_stays_between_frames() {
    let clip = cmu();
    let body = BodyParams::default();
    let rt = Retarget::cmu(&clip, &body.bone_directions(), body.offsets()[0].y).expect("maps");
    let (a, b) = (rt.pose(&clip, 10).expect("f"), rt.pose(&clip, 11).expect("f"));
    let mid = rt.pose_at_time(&clip, 10.5 * clip.frame_time()).expect("t");
    let k = Bone::LeftLowerArm.index();
    let (da, db) = (a.rotations[k].angle_between(mid.rotations[k]), b.rotations[k].angle_between(mid.rotations[k]));
    assert!((da - db).abs() < 1e-3, "{da} vs {db}");
    assert!(rt.pose_at_time(&clip, f32::NAN).is_ok());
    assert!(matches!(rt.pose(&clip, 99_999), Err(AvatarError::FrameOutOfRange { .. })));
}

#[test]
fn flexing_the_elbow_moves_the_hand_forward() {
    let body = BodyParams::default();
    let skel = body.skeleton().expect("valid");
    let mut pose = Pose::rest(Vec3::ZERO);
    let (bone, motion, deg) = parse_flex("leftElbow=90").expect("parses");
    assert_eq!((bone, motion, deg), (Bone::LeftLowerArm, Motion::Flexion, 90.0));
    pose.set_motion(bone, motion, deg).expect("in range");
    let w = skel.forward_kinematics(pose.root_position, pose.root_rotation, &pose.rotations);
    let (elbow, hand): (Vec3, Vec3) =
        (w[Bone::LeftLowerArm.index()].translation.into(), w[Bone::LeftHand.index()].translation.into());
    let d = (hand - elbow).normalize();
    assert!((d - Vec3::Z).length() < 1e-4, "forearm points {d}");
    assert!(matches!(pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 170.0), Err(AvatarError::OutOfRange { .. })));
    assert!(matches!(pose.set_motion(Bone::LeftLowerLeg, Motion::Twist, 10.0), Err(AvatarError::NoSuchMotion { .. })));
    assert!(parse_flex("leftUpperArm.abduct=170").is_ok());
    assert!(matches!(parse_flex("leftElbow"), Err(AvatarError::FlexSyntax(_))));
    assert!(matches!(parse_flex("tail=3"), Err(AvatarError::UnknownJoint(_))));
    assert!(matches!(parse_flex("leftElbow=abc"), Err(AvatarError::FlexSyntax(_))));
}

#[test]
fn bad_poses_are_sanitized() {
    let mut p = Pose::default();
    p.rotations[3] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    p.rotations[4] = Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    p.rotations[5] = Quat::from_xyzw(0.0, 0.0, 0.0, 3.0);
    p.root_position = Vec3::splat(f32::INFINITY);
    assert_eq!(p.sanitize(), 4);
    assert!(p.rotations.iter().all(|q| q.is_normalized()));
}

#[test]
fn malformed_bvh_gets_errors_with_line_numbers() {
    let good = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n";
    assert!(BvhClip::parse("good", good).is_ok());
    for (bad, line) in [
        ("", 0),
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 nan 0\n", 4),
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 9 Xposition\n", 5),
        (&good.replace("0 0 0 0 0 0\n", "0 0 0\n"), 14),
        (&good.replace("Frames: 1", "Frames: -4"), 12),
        (&good.replace("Frame Time: 0.1", "Frame Time: 0"), 13),
        (&good.replace("Zrotation Yrotation", "Wobble Yrotation"), 5),
        (&format!("{good} 7"), 14),
    ] {
        match BvhClip::parse("bad", bad) {
            Err(AvatarError::Bvh { line: l, .. }) => {
                assert!(l == line || (line == 0 && l <= 1), "line {l} expected {line} for {bad:?}")
            }
            other => panic!("expected a BVH error for {bad:?}, got {other:?}"),
        }
    }
}

#[test]
fn cyclic_or_rootless_skeletons_are_refused() {
    let j = |name: &str, parent| Joint { name: name.into(), parent, offset: Vec3::Y };
    assert!(Skeleton::new(vec![j("a", Some(1)), j("b", None)]).is_err());
    assert!(Skeleton::new(vec![j("a", None), j("b", None)]).is_err());
    assert!(Skeleton::new(vec![]).is_err());
    assert!(Skeleton::new(vec![Joint { name: "a".into(), parent: None, offset: Vec3::NAN }]).is_err());
    assert!(BodyParams { height: 3.0, ..Default::default() }.skeleton().is_err());
}
