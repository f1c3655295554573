//! Field evaluation benchmarks (issue: implicit field core).
//!
//! * polyblob value + gradient through the BVH vs brute force over all triangles, ~1,000
//!   triangles, same points;
//! * the GPU-ready radial cube-map form vs the exact (BVH) modified polyblob, same points;
//! * the posed body's field around a shoulder with the arm down beside the chest, with the
//!   blend graph's links (the shoulder's local blend, the arm's contacts with the torso) and
//!   without them, same points.
//!
//! Run: `cargo bench --bench field`. Throughput is reported in evaluations per second.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;
use vistel_field::{BlendCentre, Density, ModifiedPolyblob, Polyblob, Primitive, RadialCubeMap, shapes};

/// Deterministic points in and around the primitive's box.
fn points(b: vistel_field::Aabb, n: usize) -> Vec<DVec3> {
    let mut s = 0x1234_5678_u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| b.min + b.size() * DVec3::new(next(), next(), next()) * 1.1 - b.size() * 0.05).collect()
}

/// A bumpy, 1,280-triangle (subdivision 3) star-shaped volume.
fn volume() -> vistel_field::TriMesh {
    shapes::radial_mesh("bench", DVec3::ZERO, 3, |d| 0.1 * (1.0 + 0.3 * d.x * d.x - 0.2 * d.y * d.z))
        .expect("valid mesh")
}

fn polyblob(c: &mut Criterion) {
    let mesh = volume();
    let tris = mesh.triangles().len();
    let blob = Polyblob::new(mesh, DVec3::ZERO, Density::Wyvill).expect("valid");
    let pts = points(blob.volume().bounds(), 4096);
    let mut g = c.benchmark_group(format!("polyblob_{tris}_tris"));
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function(BenchmarkId::new("value_gradient", "exact"), |b| {
        b.iter(|| pts.iter().map(|&p| blob.sample_detailed(black_box(p)).value).sum::<f64>())
    });
    g.bench_function(BenchmarkId::new("value_gradient", "brute_force"), |b| {
        b.iter(|| pts.iter().map(|&p| blob.sample_brute_force(black_box(p)).value).sum::<f64>())
    });
    // The radial query alone, from the direction table (the default) and through the BVH.
    let radial = vistel_field::RadialMesh::with_centres(blob.volume().clone(), &[blob.centre()]);
    let s = blob.centre();
    g.bench_function(BenchmarkId::new("radial_query", "direction_table"), |b| {
        b.iter(|| pts.iter().map(|&p| radial.query(s, black_box(p)).ratio).sum::<f64>())
    });
    g.bench_function(BenchmarkId::new("radial_query", "bvh"), |b| {
        b.iter(|| pts.iter().map(|&p| radial.query_bvh(s, black_box(p)).ratio).sum::<f64>())
    });
    let map = blob.radial_form(RadialCubeMap::DEFAULT_RESOLUTION);
    g.bench_function(BenchmarkId::new("value_gradient", "radial_cube_map"), |b| {
        b.iter(|| pts.iter().map(|&p| map.ratio(black_box(p)).0).sum::<f64>())
    });
    g.finish();
}

fn modified(c: &mut Criterion) {
    let centres = [
        BlendCentre { position: DVec3::new(-0.03, 0.0, 0.0), density: Density::Wyvill },
        BlendCentre { position: DVec3::new(0.03, 0.0, 0.0), density: Density::Quartic },
    ];
    let m = ModifiedPolyblob::new(volume(), &centres, 0.5, 0.01).expect("valid");
    let form = m.radial_form(RadialCubeMap::DEFAULT_RESOLUTION);
    let pts = points(m.bounds(), 4096);
    let mut g = c.benchmark_group("modified_polyblob_2_centres");
    g.throughput(Throughput::Elements(pts.len() as u64));
    g.bench_function("exact", |b| b.iter(|| pts.iter().map(|&p| m.sample(black_box(p)).value).sum::<f64>()));
    g.bench_function("radial_cube_map", |b| {
        b.iter(|| pts.iter().map(|&p| form.sample(black_box(p)).value).sum::<f64>())
    });
    g.finish();
}

fn links(c: &mut Criterion) {
    use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
    use vistel_humanoid::{Bone, Motion};
    let p = BodyParams::default();
    let linked = Body::procedural(p).expect("builds");
    let unlinked = linked.without_links();
    let mut pose = Pose::rest(glam::Vec3::ZERO);
    pose.set_motion(Bone::LeftUpperArm, Motion::Abduction, 5.0).expect("in range");
    let rest = linked.skeleton.forward_kinematics(glam::Vec3::ZERO, glam::Quat::IDENTITY, &[]);
    let shoulder = DVec3::from(glam::Vec3::from(rest[Bone::LeftUpperArm.index()].translation));
    // 30 × 50 × 30 cm from the shoulder down beside the chest.
    let region =
        vistel_field::Aabb::new(shoulder - DVec3::new(0.15, 0.4, 0.15), shoulder + DVec3::new(0.15, 0.1, 0.15));
    let pts = points(region, 4096);
    let mut g = c.benchmark_group("body_field_beside_the_chest");
    g.throughput(Throughput::Elements(pts.len() as u64));
    for (name, body) in [("with_links", &linked), ("without_links", &unlinked)] {
        let posed = PosedBody::new(body, &pose).expect("poses");
        g.bench_function(name, |b| b.iter(|| pts.iter().map(|&q| posed.field_value(0, black_box(q))).sum::<f64>()));
    }
    g.finish();
}

criterion_group!(benches, polyblob, modified, links);
criterion_main!(benches);
