//! The skinning baselines: linear-blend and dual-quaternion skinning of the procedural body,
//! against the rest pose and the implicit model, at a strongly flexed elbow.

use glam::{DQuat, DVec3, Vec3};
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{SkinnedMesh, TriangleMesh, bone_transforms, check, polygonize_body};

fn volume(positions: Vec<DVec3>, skin: &SkinnedMesh) -> f64 {
    check(&TriangleMesh { positions, triangles: skin.triangles.clone() }).volume
}

#[test]
fn dual_quaternions_are_rigid_for_one_bone_and_keep_volume_better_than_linear_blending() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let skin = SkinnedMesh::new(&body, 0.02);
    // One rigid transform for every bone: both methods reproduce it exactly.
    let rigid = (DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(-0.3), DVec3::new(0.3, -0.1, 2.0));
    let all = vec![rigid; vistel_humanoid::BONE_COUNT];
    let (l, _) = skin.skin(&all);
    let (d, _) = skin.skin_dual_quaternion(&all);
    for (i, p) in skin.positions.iter().enumerate() {
        let want = rigid.0 * *p + rigid.1;
        // Linear blending is exact only up to the f32 weights' rounding; DQS normalises.
        assert!((l[i] - want).length() < 1e-5, "LBS off by {}", (l[i] - want).length());
        assert!((d[i] - want).length() < 1e-9, "DQS off by {}", (d[i] - want).length());
    }
    let rest_volume = volume(skin.positions.clone(), &skin);
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 150.0).expect("range");
    pose.set_motion(Bone::LeftLowerArm, Motion::Twist, 80.0).expect("range");
    let t = bone_transforms(&body, &pose);
    let lbs = volume(skin.skin(&t).0, &skin);
    let dqs = volume(skin.skin_dual_quaternion(&t).0, &skin);
    let implicit: f64 = polygonize_body(&PosedBody::new(&body, &pose).expect("poses"), 0.02)
        .iter()
        .map(|m| check(&m.mesh).volume)
        .sum();
    let rel = |v: f64| 100.0 * (v / rest_volume - 1.0);
    eprintln!(
        "volume vs rest at elbow 150° + 80° twist: LBS {:+.3}%, DQS {:+.3}%, implicit {:+.3}% (rest {rest_volume:.5} m³)",
        rel(lbs),
        rel(dqs),
        rel(implicit)
    );
    assert!((dqs - rest_volume).abs() < (lbs - rest_volume).abs(), "DQS keeps the volume better than LBS");
}
