//! Per-frame polygonization of the default avatar at 1 cm cells: the paper's way (retained
//! faces + interaction regions, `polygonize_regions`) against the naive baseline (marching
//! tetrahedra over each object's whole box, `polygonize_body`), same pose, same cell size.
//!
//! Run: `cargo bench --bench polygonize`.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::Vec3;
use std::hint::black_box;
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{Layout, polygonize_body, polygonize_regions};

const CELL: f64 = 0.01;

fn pose() -> Pose {
    let mut p = Pose::rest(Vec3::ZERO);
    p.set_motion(Bone::LeftLowerArm, Motion::Flexion, 30.0).expect("range");
    p.set_motion(Bone::RightUpperArm, Motion::Abduction, 60.0).expect("range");
    p
}

fn bench(c: &mut Criterion) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, CELL);
    let pose = pose();
    let mut g = c.benchmark_group("polygonize_avatar_1cm");
    g.sample_size(10);
    g.bench_function("regions_retained_faces", |b| {
        b.iter(|| black_box(polygonize_regions(&body, &layout, &pose, CELL)))
    });
    g.bench_function("naive_whole_boxes", |b| {
        b.iter(|| {
            let posed = PosedBody::new(&body, &pose).expect("poses");
            black_box(polygonize_body(&posed, CELL))
        })
    });
    g.finish();
    let r = polygonize_regions(&body, &layout, &pose, CELL);
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let naive = polygonize_body(&posed, CELL);
    let naive_cells: usize = naive.iter().map(|m| m.cells).sum();
    let naive_tris: usize = naive.iter().map(|m| m.mesh.triangles.len()).sum();
    eprintln!(
        "regions: {} cells, {} retained + {} generated triangles; naive: {naive_cells} cells, {naive_tris} triangles",
        r.cells, r.retained_triangles, r.generated_triangles
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
