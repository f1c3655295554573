//! GPU linear-blend skinning (`shaders/skin.wgsl`) against its CPU reference
//! (`SkinnedMesh::skin`), on lavapipe, for a flexed pose of the procedural avatar.

use glam::Vec3;
use vistel_avatar::{Body, BodyParams, Pose};
use vistel_gpu::skin::{SkinBone, SkinStage, SkinVertex};
use vistel_gpu::{AdapterPreference, GpuContext};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{SkinnedMesh, bone_transforms};

#[test]
fn gpu_skinning_matches_the_cpu_reference() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let skin = SkinnedMesh::new(&body, 0.03);
    assert!(skin.positions.len() > 1000);
    for w in &skin.weights {
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-4, "weights sum to 1: {w:?}");
    }
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 120.0).expect("range");
    pose.set_motion(Bone::RightLowerLeg, Motion::Flexion, 60.0).expect("range");
    pose.set_motion(Bone::Head, Motion::Twist, 30.0).expect("range");
    let transforms = bone_transforms(&body, &pose);
    let (cpu, _) = skin.skin(&transforms);
    let rest: Vec<SkinVertex> = (0..skin.positions.len())
        .map(|i| SkinVertex {
            position: skin.positions[i].as_vec3().extend(1.0).to_array(),
            normal: skin.normals[i].as_vec3().extend(0.0).to_array(),
            color: skin.colors[i].as_vec4().to_array(),
            joints: skin.joints[i].map(u32::from),
            weights: skin.weights[i],
        })
        .collect();
    let bones: Vec<SkinBone> = transforms
        .iter()
        .map(|(r, t)| SkinBone { rotation: r.as_quat().to_array(), translation: t.as_vec3().extend(0.0).to_array() })
        .collect();
    let ctx = GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"));
    let gpu = SkinStage::new(&ctx).expect("pipeline").run(&ctx, &rest, &bones).expect("runs");
    assert_eq!(gpu.len(), cpu.len());
    let worst =
        gpu.iter().zip(&cpu).map(|(g, c)| (Vec3::from(g.position).as_dvec3() - *c).length()).fold(0.0, f64::max);
    eprintln!("{} vertices; max GPU–CPU position difference {worst:.2e} m", gpu.len());
    assert!(worst < 1e-5, "GPU and CPU skinning differ by {worst} m");
    // The flexed forearm moved: the skin is not the rest pose.
    let moved = cpu.iter().zip(&skin.positions).filter(|(a, b)| (**a - **b).length() > 0.05).count();
    assert!(moved > 100);
    assert!(SkinStage::new(&ctx).expect("pipeline").run(&ctx, &[], &bones).expect("empty").is_empty());
    assert!(SkinStage::new(&ctx).expect("pipeline").run(&ctx, &rest, &[]).is_err());
}
