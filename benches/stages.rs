//! The stages of a participant's frame, one criterion benchmark each, on the seated meeting
//! pose at the meeting's 2 cm cells: posing (joint rotations from the CMU clip and the
//! gestures, then forward kinematics and the posed field objects), the skin by linear-blend
//! and dual-quaternion skinning (the baselines), by the paper's region polygonization
//! (field sampling and extraction together) and by the naive one-grid polygonization.
//! Rendering and composition are timed by `benches/render.rs`; the whole frame by
//! `vistel bench`.
//!
//! Run: `cargo bench --bench stages`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vistel::meeting::{PARTICIPANT_CELL, seated_pose, with_upper_body};
use vistel_avatar::{Body, BodyParams, BvhClip, Gestures, Pose, PosedBody, Retarget};
use vistel_polygonize::{Layout, SkinnedMesh, bone_transforms, polygonize_one_grid, polygonize_regions_posed};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

fn bench(c: &mut Criterion) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let room = vistel_scene::meeting_room(1);
    let seated = seated_pose(&body, &room.seats[0], 0, &[]).expect("seated");
    let clip = BvhClip::load(std::path::Path::new(CMU))
        .unwrap_or_else(|e| panic!("{e}: install assimp-testmodels (scripts/ensure-deps.sh)"));
    let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y).expect("retargets");
    let gestures = Gestures::new(1);
    let pose_at = |t: f32| -> Pose {
        let upper = rt.pose_at_time(&clip, t).expect("clip pose");
        gestures.apply(&with_upper_body(&seated, &upper), t)
    };
    let pose = pose_at(1.0);
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let skin = SkinnedMesh::new(&body, PARTICIPANT_CELL);
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let transforms = bone_transforms(&body, &pose);

    let mut g = c.benchmark_group("participant_stage");
    g.sample_size(10);
    g.bench_function("pose_joint_rotations", |b| b.iter(|| black_box(pose_at(black_box(1.0)))));
    g.bench_function("pose_field_objects", |b| b.iter(|| black_box(PosedBody::new(&body, &pose).expect("poses"))));
    g.bench_function("pose_bone_transforms", |b| b.iter(|| black_box(bone_transforms(&body, &pose))));
    g.bench_function("skin_linear_blend", |b| b.iter(|| black_box(skin.skin(&transforms))));
    g.bench_function("skin_dual_quaternion", |b| b.iter(|| black_box(skin.skin_dual_quaternion(&transforms))));
    g.bench_function("polygonize_regions_2cm", |b| {
        b.iter(|| black_box(polygonize_regions_posed(&body, &layout, &posed, PARTICIPANT_CELL)))
    });
    g.bench_function("polygonize_one_grid_2cm", |b| {
        b.iter(|| black_box(polygonize_one_grid(&posed, PARTICIPANT_CELL)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
