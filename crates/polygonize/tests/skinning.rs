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

#[test]
fn an_imported_figure_is_skinned_with_its_own_mesh_and_weights() {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/avatars/CesiumMan.gltf");
    assert!(path.exists(), "{} is missing: the shared assets must sit beside the repository", path.display());
    let body = Body::from_gltf(&path).expect("CesiumMan imports").body;
    let own = body.skin.as_ref().expect("its skin");
    let skin = SkinnedMesh::new(&body, 0.02);
    assert_eq!(skin.positions, own.positions);
    assert_eq!(skin.weights, own.weights);
    // Closed, so the baselines' volumes mean something; the rest pose reproduces it.
    let s = check(&TriangleMesh { positions: skin.positions.clone(), triangles: skin.triangles.clone() });
    assert!(s.boundary_edges == 0 && s.volume > 0.04, "{s:?}");
    let rest = bone_transforms(&body, &Pose::rest(Vec3::ZERO));
    let (p, _) = skin.skin(&rest);
    assert!(p.iter().zip(&skin.positions).all(|(a, b)| (*a - *b).length() < 1e-5));
    // Its elbow at 150°: linear blending loses volume, dual quaternions keep it better.
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 150.0).expect("in range");
    let t = bone_transforms(&body, &pose);
    let (l, _) = skin.skin(&t);
    let (d, _) = skin.skin_dual_quaternion(&t);
    let (vl, vd) = (volume(l, &skin), volume(d, &skin));
    assert!(vl < s.volume && (vd - s.volume).abs() < (vl - s.volume).abs(), "rest {} lbs {vl} dqs {vd}", s.volume);
}
