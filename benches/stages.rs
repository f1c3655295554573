//! The stages of a participant's frame, one criterion benchmark each, on the seated meeting
//! pose at the meeting's 2 cm cells: posing (joint rotations from the CMU clip and the
//! gestures, then forward kinematics and the posed field objects), the skin by linear-blend
//! and dual-quaternion skinning (the baselines), by the paper's region polygonization
//! (field sampling and extraction together) and by the naive one-grid polygonization, and
//! the short-edge collapse that makes the polygonized skin ready to draw.
//! Then surface extraction alone on a sampled grid around the elbow: the exact CPU
//! extraction (vertices refined on the field), its linear CPU reference, and the GPU stage
//! (`shaders/extract.wgsl`, on whatever adapter `GpuContext::headless` finds — lavapipe here).
//! The paper's polygonization is timed with the field exact, looked up in the baked joint
//! grids (what the app does), and with the region grids on the GPU; baking itself (the
//! procedural body and CesiumMan from `../shared/assets`) is the group `avatar_bake`.
//! Rendering and composition are timed by `benches/render.rs`; the whole frame by
//! `vistel bench`.
//!
//! Run: `cargo bench --bench stages`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vistel::meeting::{PARTICIPANT_CELL, seated_pose, with_upper_body};
use vistel_avatar::{BakedBody, Body, BodyParams, BvhClip, Gestures, GridSettings, Pose, PosedBody, Retarget};
use vistel_polygonize::{
    Grid, Layout, SkinnedMesh, bone_transforms, extract, extract_linear, polygonize_one_grid, polygonize_regions_posed,
    sample, simplify,
};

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
    let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let baked = PosedBody::with_grids(&body, &grids, &pose).expect("poses");
    let transforms = bone_transforms(&body, &pose);

    let mut g = c.benchmark_group("avatar_bake");
    g.sample_size(10);
    g.bench_function("bake_procedural_1cm", |b| {
        b.iter(|| black_box(BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes")))
    });
    let cesium = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets/avatars/CesiumMan.gltf");
    let cesium = Body::from_gltf(&cesium)
        .unwrap_or_else(|e| panic!("{e}: the shared assets (../shared/assets) must sit beside the repository"))
        .body;
    g.bench_function("bake_cesium_man_1cm", |b| {
        b.iter(|| black_box(BakedBody::bake(&cesium, &GridSettings::default(), &|_, _| {}).expect("bakes")))
    });
    g.finish();
    let cesium_grids = BakedBody::bake(&cesium, &GridSettings::default(), &|_, _| {}).expect("bakes");
    for (name, g) in [("procedural", &grids), ("CesiumMan", &cesium_grids)] {
        eprintln!(
            "baked grids of {name}: {} boxes, {} bytes ({:.2} MiB) at {} m",
            g.boxes.len(),
            g.bytes(),
            g.bytes() as f64 / (1 << 20) as f64,
            g.settings.cell
        );
    }

    let mut g = c.benchmark_group("participant_stage");
    g.sample_size(10);
    g.bench_function("pose_joint_rotations", |b| b.iter(|| black_box(pose_at(black_box(1.0)))));
    g.bench_function("pose_field_objects", |b| b.iter(|| black_box(PosedBody::new(&body, &pose).expect("poses"))));
    g.bench_function("pose_bone_transforms", |b| b.iter(|| black_box(bone_transforms(&body, &pose))));
    g.bench_function("skin_linear_blend", |b| b.iter(|| black_box(skin.skin(&transforms))));
    g.bench_function("skin_dual_quaternion", |b| b.iter(|| black_box(skin.skin_dual_quaternion(&transforms))));
    g.bench_function("polygonize_regions_2cm", |b| {
        b.iter(|| black_box(polygonize_regions_posed(&body, &layout, &posed)))
    });
    g.bench_function("polygonize_regions_2cm_baked", |b| {
        b.iter(|| black_box(polygonize_regions_posed(&body, &layout, &baked)))
    });
    g.bench_function("polygonize_one_grid_2cm", |b| {
        b.iter(|| black_box(polygonize_one_grid(&posed, PARTICIPANT_CELL)))
    });
    // Short edges collapsed for drawing, on the baked polygonization's meshes.
    let made = polygonize_regions_posed(&body, &layout, &baked);
    g.bench_function("simplify_for_display", |b| {
        b.iter(|| black_box(simplify::for_display(&made.meshes, PARTICIPANT_CELL, simplify::DEFAULT_SHARE)))
    });
    g.finish();
    gpu_regions(c, &body, &layout, &grids, &baked);
    extraction(c, &body, &posed);
}

/// The paper's polygonization with the region grids evaluated and extracted on the GPU
/// (whatever adapter is found: lavapipe here), cutting and zippering on the CPU.
fn gpu_regions(c: &mut Criterion, body: &Body, layout: &Layout, grids: &BakedBody, baked: &PosedBody) {
    let ctx = match vistel_gpu::GpuContext::headless(vistel_gpu::AdapterPreference::HighPerformance) {
        Ok(ctx) => ctx,
        Err(e) => return eprintln!("no GPU adapter, GPU polygonization not measured: {e}"),
    };
    eprintln!("GPU polygonization on {}", ctx.describe());
    let resident = vistel_gpu::field_grid::ResidentGrids::new(&ctx, &[grids]).expect("uploads");
    let surfaces = vistel_gpu::polygonize::GpuSurfaces::new(&ctx, &[body], &resident).expect("pipelines");
    let mut g = c.benchmark_group("participant_stage");
    g.sample_size(10);
    g.bench_function("polygonize_regions_2cm_gpu", |b| {
        b.iter(|| black_box(vistel_polygonize::polygonize_regions_with(body, layout, baked, &surfaces)))
    });
    g.finish();
    let s = surfaces.stats();
    eprintln!(
        "GPU: {} batches, {:.1} ms GPU time per batch, {} points and {} triangles per batch, {} misses",
        s.batches,
        s.gpu_time.as_secs_f64() * 1e3 / s.batches.max(1) as f64,
        s.points / s.batches.max(1) as u64,
        s.triangles / s.batches.max(1) as u64,
        s.misses
    );
}

/// Extraction alone, on the field sampled once in a 24 cm box around the left elbow at 1 cm.
fn extraction(c: &mut Criterion, body: &Body, posed: &PosedBody) {
    use vistel_humanoid::Bone;
    let (r, d) = posed.skinning(Bone::LeftLowerArm.index()).expect("bone");
    let rest = body.skeleton.forward_kinematics(
        glam::Vec3::ZERO,
        glam::Quat::IDENTITY,
        &Pose::rest(glam::Vec3::ZERO).rotations,
    );
    let elbow = r * glam::Vec3::from(rest[Bone::LeftLowerArm.index()].translation).as_dvec3() + d;
    let grid = Grid::covering(elbow - glam::DVec3::splat(0.12), elbow + glam::DVec3::splat(0.12), 0.01);
    let field = |p: glam::DVec3| posed.field(0, p).value;
    let values = sample(&grid, &field);
    // As the GPU takes them: f32, the sign kept for values too small for f32.
    let values32: Vec<f32> = values
        .iter()
        .map(|&v| if v > 0.0 { (v as f32).max(f32::MIN_POSITIVE) } else { (v as f32).min(-f32::MIN_POSITIVE) })
        .collect();
    let mut g = c.benchmark_group("extract_elbow_1cm");
    g.sample_size(10);
    g.bench_function("cpu_exact_refined", |b| b.iter(|| black_box(extract(&grid, &values, &field))));
    g.bench_function("cpu_linear_reference", |b| b.iter(|| black_box(extract_linear(&grid, &values32))));
    g.bench_function("cpu_linear_reference_cubes", |b| {
        b.iter(|| black_box(vistel_polygonize::extract_linear_cubes(&grid, &values32)))
    });
    match vistel_gpu::GpuContext::headless(vistel_gpu::AdapterPreference::HighPerformance) {
        Ok(ctx) => {
            eprintln!("GPU extraction on {}", ctx.describe());
            let stage = vistel_gpu::extract::ExtractStage::new(&ctx).expect("pipelines");
            let cubes = vistel_gpu::extract::ExtractStage::with_cells(&ctx, vistel_gpu::extract::Cells::Cubes)
                .expect("pipelines");
            let input = [vistel_gpu::extract::SampledGrid {
                origin: grid.origin.as_vec3().to_array(),
                cell: grid.cell as f32,
                points: grid.points.map(|n| n as u32),
                values: values32.clone(),
                color: [1.0; 4],
            }];
            g.bench_function("gpu_with_upload_and_readback", |b| {
                b.iter(|| black_box(stage.run(&ctx, &input, 1 << 16).expect("extracts")))
            });
            g.bench_function("gpu_cubes_with_upload_and_readback", |b| {
                b.iter(|| black_box(cubes.run(&ctx, &input, 1 << 16).expect("extracts")))
            });
        }
        Err(e) => eprintln!("no GPU adapter, GPU extraction not measured: {e}"),
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
