//! The paper's polygonization with the region grids evaluated and extracted on the GPU
//! (lavapipe), against the CPU reference for the same poses: closed, the same surface within
//! what linear vertex placement allows, the same retained faces — by marching tetrahedra
//! against `CpuSurfaces`, and the skins made to be drawn by marching cubes against
//! `DrawnSurfaces`.

use glam::Vec3;
use vistel_avatar::{BakedBody, Body, BodyParams, GridSettings, Pose, PosedBody};
use vistel_gpu::field_grid::ResidentGrids;
use vistel_gpu::polygonize::GpuSurfaces;
use vistel_gpu::{AdapterPreference, GpuContext};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{
    BatchItem, DrawnSurfaces, Layout, RegionSurfaces, check, polygonize_regions_batch, polygonize_regions_posed,
    polygonize_regions_with, region_grids, simplify,
};

fn context() -> GpuContext {
    GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"))
}

/// The default avatar baked and uploaded, its layout at the meeting's 2 cm.
struct Fixture {
    ctx: GpuContext,
    body: Body,
    baked: BakedBody,
    grids: ResidentGrids,
    layout: Layout,
}

impl Fixture {
    fn new() -> Self {
        Self::with_body(Body::procedural(BodyParams::default()).expect("builds"))
    }

    /// CesiumMan, imported from the shared assets.
    fn cesium_man() -> Self {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/avatars/CesiumMan.gltf");
        assert!(path.exists(), "{} is missing: the shared assets must sit beside the repository", path.display());
        Self::with_body(Body::from_gltf(&path).expect("CesiumMan imports").body)
    }

    fn with_body(body: Body) -> Self {
        let ctx = context();
        let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
        let grids = ResidentGrids::new(&ctx, &[&baked]).expect("uploads");
        let cell = 0.02;
        let layout = Layout::new(&body, cell);
        Fixture { ctx, body, baked, grids, layout }
    }

    fn gpu(&self) -> GpuSurfaces<'_> {
        GpuSurfaces::new(&self.ctx, &[&self.body], &self.grids).expect("pipelines")
    }

    /// The GPU's surfaces made to be drawn (marching cubes), at the layout's display share.
    fn gpu_drawn(&self) -> GpuSurfaces<'_> {
        GpuSurfaces::drawn(&self.ctx, &[&self.body], &self.grids, simplify::DEFAULT_SHARE).expect("pipelines")
    }
}

fn posed(moves: &[(Bone, Motion, f32)]) -> Pose {
    let mut p = Pose::rest(Vec3::ZERO);
    for &(b, m, d) in moves {
        p.set_motion(b, m, d).expect("in range");
    }
    p
}

#[test]
fn gpu_region_surfaces_close_like_the_cpu_ones() {
    compare_with_cpu(&Fixture::new(), "procedural", false);
}

#[test]
fn gpu_region_surfaces_close_like_the_cpu_ones_for_cesium_man() {
    compare_with_cpu(&Fixture::cesium_man(), "CesiumMan", false);
}

#[test]
fn gpu_drawn_region_surfaces_close_like_the_cpu_drawn_ones() {
    compare_with_cpu(&Fixture::new(), "procedural", true);
}

#[test]
fn gpu_drawn_region_surfaces_close_like_the_cpu_drawn_ones_for_cesium_man() {
    compare_with_cpu(&Fixture::cesium_man(), "CesiumMan", true);
}

/// The GPU path against the CPU reference for the same poses and grids: closed, the same
/// retained faces and generated triangles, the vertices where the CPU's are. With `drawn`,
/// the skins made to be drawn (marching cubes, the retained faces' display shapes) on both.
fn compare_with_cpu(f: &Fixture, name: &str, drawn: bool) {
    let (body, baked, layout) = (&f.body, &f.baked, &f.layout);
    let gpu = if drawn { f.gpu_drawn() } else { f.gpu() };
    let cpu_drawn = DrawnSurfaces { share: simplify::DEFAULT_SHARE };
    let seated = [
        (Bone::LeftUpperLeg, Motion::Flexion, 88.0),
        (Bone::RightUpperLeg, Motion::Flexion, 88.0),
        (Bone::LeftLowerLeg, Motion::Flexion, 85.0),
        (Bone::RightLowerLeg, Motion::Flexion, 85.0),
        (Bone::LeftLowerArm, Motion::Flexion, 100.0),
        (Bone::RightLowerArm, Motion::Flexion, 70.0),
        (Bone::Head, Motion::Twist, 15.0),
    ];
    for (what, pose) in [
        ("rest", posed(&[])),
        ("elbow 120°", posed(&[(Bone::LeftLowerArm, Motion::Flexion, 120.0)])),
        ("shoulder 140°", posed(&[(Bone::LeftUpperArm, Motion::Abduction, 140.0)])),
        ("seated", posed(&seated)),
        // A forearm across the belly: segments no joint joins meet in a crease (restricted
        // blending, evaluated by the GPU's field shader as by the CPU's).
        (
            "forearm across the body",
            posed(&[
                (Bone::LeftUpperArm, Motion::Twist, 90.0),
                (Bone::LeftUpperArm, Motion::Abduction, 20.0),
                (Bone::LeftLowerArm, Motion::Flexion, 120.0),
            ]),
        ),
    ] {
        let what = format!("{name} {what}");
        let p = PosedBody::with_grids(body, baked, &pose).expect("poses");
        let on_gpu = polygonize_regions_with(body, layout, &p, &gpu);
        let on_cpu = if drawn {
            polygonize_regions_with(body, layout, &p, &cpu_drawn)
        } else {
            polygonize_regions_posed(body, layout, &p)
        };
        assert_eq!(on_gpu.unmatched_loops, 0, "{what}: open seams on the GPU path");
        for m in &on_gpu.meshes {
            let s = check(&m.mesh);
            assert!(s.boundary_edges == 0 && s.misoriented_edges == 0, "{what}, {}: {s:?}", m.name);
        }
        // The same surface: the same attempts, retained faces and generated triangles, the
        // vertices refined onto the same field (the GPU's in f32) — nearly all within 20 µm
        // of the CPU's nearest, the volume within 0.05% (0.011% at most here: CesiumMan's
        // bent elbow, where a few edges cross the surface twice). Before the GPU refined its
        // vertices, linear placement left them a little outside: +0.4% to +1.1% volume.
        let vol = |r: &vistel_polygonize::Polygonized| r.meshes.iter().map(|m| check(&m.mesh).volume).sum::<f64>();
        assert_eq!(on_gpu.attempts, on_cpu.attempts, "{what}: attempts");
        assert_eq!(on_gpu.retained_triangles, on_cpu.retained_triangles, "{what}: retained triangles");
        assert_eq!(on_gpu.generated_triangles, on_cpu.generated_triangles, "{what}: generated triangles");
        assert!(
            (vol(&on_gpu) / vol(&on_cpu) - 1.0).abs() < 5e-4,
            "{what}: volume {} vs {}",
            vol(&on_gpu),
            vol(&on_cpu)
        );
        // (Where the field crosses zero more than once along an edge the two may settle on
        // different crossings: a vertex far from the CPU's is then on the surface as well.)
        let (share, off) = vertices_apart(&on_gpu, &on_cpu, &p);
        assert!(share < 1e-3, "{what}: {:.3}% of the GPU's vertices over 20 µm from the CPU's", share * 100.0);
        assert!(off < 50e-6, "{what}: a GPU vertex {:.1} µm from the CPU's nearest and the surface", off * 1e6);
        eprintln!(
            "{what}: GPU {} + {} triangles ({} attempts), CPU {} + {} ({}); volume {:.6} vs {:.6} m³; {:.3}% of \
             the GPU's vertices over 20 µm from the CPU's nearest, none over {:.1} µm from it and the surface",
            on_gpu.retained_triangles,
            on_gpu.generated_triangles,
            on_gpu.attempts,
            on_cpu.retained_triangles,
            on_cpu.generated_triangles,
            on_cpu.attempts,
            vol(&on_gpu),
            vol(&on_cpu),
            share * 100.0,
            off * 1e6
        );
    }
    let s = gpu.stats();
    assert!(s.batches >= 5 && s.cpu_fallbacks == 0 && s.points > 0 && s.triangles > 0, "{s:?}");
}

/// How far the vertices of `a`'s meshes lie from `b`'s (the mesh of the same name): the
/// share of them over 20 µm from `b`'s nearest vertex, and the largest distance of one from
/// `b`'s nearest vertex or from the surface of `posed` (its field over its gradient),
/// whichever is nearer.
fn vertices_apart(
    a: &vistel_polygonize::Polygonized,
    b: &vistel_polygonize::Polygonized,
    posed: &PosedBody,
) -> (f64, f64) {
    let cell = 0.001;
    let key = |q: glam::DVec3| (q / cell).floor().as_ivec3();
    let (mut far, mut all, mut worst) = (0usize, 0usize, 0.0f64);
    for m in &a.meshes {
        let Some(other) = b.meshes.iter().find(|o| o.name == m.name) else { return (1.0, f64::INFINITY) };
        let object = posed.objects().objects().iter().position(|o| o.name() == m.name);
        let mut buckets: std::collections::HashMap<glam::IVec3, Vec<glam::DVec3>> = Default::default();
        for q in &other.mesh.positions {
            buckets.entry(key(*q)).or_default().push(*q);
        }
        for q in &m.mesh.positions {
            let k = key(*q);
            let nearest = (-1..=1)
                .flat_map(|x| (-1..=1).flat_map(move |y| (-1..=1).map(move |z| glam::IVec3::new(x, y, z))))
                .filter_map(|d| buckets.get(&(k + d)))
                .flatten()
                .map(|r| r.distance(*q))
                .fold(f64::INFINITY, f64::min);
            all += 1;
            if nearest > 20e-6 {
                far += 1;
                let to_surface = object.map_or(f64::INFINITY, |o| {
                    let f = posed.field(o, *q);
                    f.value.abs() / f.gradient.length().max(1e-9)
                });
                worst = worst.max(nearest.min(to_surface));
            } else {
                worst = worst.max(nearest);
            }
        }
    }
    (far as f64 / all.max(1) as f64, worst)
}

#[test]
fn a_meeting_is_polygonized_in_one_gpu_batch_per_attempt() {
    let f = Fixture::new();
    let (body, baked, layout) = (&f.body, &f.baked, &f.layout);
    let gpu = f.gpu();
    let poses: Vec<PosedBody> = [30.0, 75.0, 120.0]
        .iter()
        .map(|&a| {
            let p = posed(&[(Bone::LeftLowerArm, Motion::Flexion, a), (Bone::RightUpperLeg, Motion::Flexion, a * 0.7)]);
            PosedBody::with_grids(body, baked, &p).expect("poses")
        })
        .collect();
    let items: Vec<BatchItem> = poses.iter().map(|p| BatchItem { body, layout, posed: p, avatar: 0 }).collect();
    let before = gpu.stats();
    let together = polygonize_regions_batch(&items, &gpu);
    let most_attempts = together.iter().map(|r| r.attempts).max().unwrap_or(0);
    let after = gpu.stats();
    assert_eq!(after.batches - before.batches, most_attempts, "one GPU batch per attempt for the whole meeting");
    // The triangle buffer is sized from the batch before (and the first from a generous
    // guess): no batch extracts twice.
    assert_eq!(after.extractions - before.extractions, most_attempts, "{after:?}");
    for (r, p) in together.iter().zip(&poses) {
        let alone = polygonize_regions_with(body, layout, p, &gpu);
        assert_eq!(r.unmatched_loops, 0);
        assert_eq!(
            (r.retained_triangles, r.generated_triangles, r.attempts),
            (alone.retained_triangles, alone.generated_triangles, alone.attempts)
        );
    }
    // An item naming an avatar the GPU does not hold: that batch is made on the CPU instead,
    // counted, never a panic.
    let stray = [BatchItem { avatar: 7, ..items[0] }];
    let r = polygonize_regions_batch(&stray, &gpu);
    assert_eq!(r.len(), 1);
    let s = gpu.stats();
    assert!(s.cpu_fallbacks >= 1 && s.last_error.as_deref().is_some_and(|e| e.contains("avatar 7")), "{s:?}");
    assert!(s.bytes_up > 0 && s.bytes_down > 144 * 1000, "{s:?}");
    // A batch the GPU makes resets the count of failures; only so many in a row make it
    // give up, after which even a good batch is made on the CPU (a lost device is not
    // asked again every frame), with the same surfaces.
    let grids = vistel_polygonize::region_grids(&items[0]);
    let good = [(0, &poses[0], &grids[..])];
    let stray_batch = [(7, &poses[0], &grids[..])];
    let on_gpu = gpu.surfaces_batch(&good);
    assert!(!gpu.stats().gave_up);
    for k in 1..vistel_gpu::polygonize::GIVE_UP_AFTER {
        gpu.surfaces_batch(&stray_batch);
        assert!(!gpu.stats().gave_up, "gave up after {k} failures");
    }
    gpu.surfaces_batch(&stray_batch);
    let s = gpu.stats();
    assert!(s.gave_up, "{s:?}");
    let on_cpu = gpu.surfaces_batch(&good);
    let after = gpu.stats();
    assert_eq!((after.batches, after.cpu_fallbacks), (s.batches, s.cpu_fallbacks + 1), "{after:?}");
    assert_eq!(on_cpu.len(), 1);
    assert_eq!(on_cpu[0].meshes.len(), on_gpu[0].meshes.len());
    assert!(on_cpu[0].meshes.iter().any(|m| !m.triangles.is_empty()));
}

#[test]
fn gpu_region_surfaces_match_their_cpu_reference_grid_by_grid() {
    // The GPU's field jobs and extraction against the same jobs on the CPU
    // (`field_grid::evaluate_cpu`, `extract_linear`, the same welding): for every region grid
    // of two seated participants, the same triangles within f32 rounding, closed alike.
    let f = Fixture::new();
    match_reference_grid_by_grid(&f, &f.gpu(), 20_000);
}

#[test]
fn gpu_drawn_region_surfaces_match_their_cpu_reference_grid_by_grid() {
    // As above by marching cubes (`extract_linear_cubes`): fewer triangles, the same checks.
    let f = Fixture::new();
    match_reference_grid_by_grid(&f, &f.gpu_drawn(), 8_000);
}

/// `gpu`'s surfaces against its CPU reference for every region grid of two seated
/// participants (at least `least` triangles in all).
fn match_reference_grid_by_grid(f: &Fixture, gpu: &GpuSurfaces<'_>, least: usize) {
    let (body, baked, layout) = (&f.body, &f.baked, &f.layout);
    let poses: Vec<PosedBody> = [
        posed(&[(Bone::LeftUpperLeg, Motion::Flexion, 88.0), (Bone::LeftLowerArm, Motion::Flexion, 95.0)]),
        posed(&[(Bone::RightUpperArm, Motion::Abduction, 120.0), (Bone::Head, Motion::Twist, 25.0)]),
    ]
    .iter()
    .map(|p| PosedBody::with_grids(body, baked, p).expect("poses"))
    .collect();
    let region: Vec<Vec<vistel_polygonize::RegionGrid>> =
        poses.iter().map(|p| region_grids(&BatchItem { body, layout, posed: p, avatar: 0 })).collect();
    let batch: Vec<(usize, &PosedBody, &[vistel_polygonize::RegionGrid])> =
        poses.iter().zip(&region).map(|(p, g)| (0, p, &g[..])).collect();
    let on_gpu = gpu.surfaces_batch(&batch);
    let reference = gpu.reference(&[baked], &batch).expect("reference");
    let (mut grids_checked, mut triangles, mut stray) = (0, 0, 0usize);
    for (item_gpu, item_ref) in on_gpu.iter().zip(&reference) {
        assert_eq!(item_gpu.meshes.len(), item_ref.len());
        for (a, b) in item_gpu.meshes.iter().zip(item_ref) {
            // f32 rounding may flip a sample lying on the surface: a handful of triangles.
            assert!(
                a.triangles.len().abs_diff(b.triangles.len()) <= 4,
                "{} vs {}",
                a.triangles.len(),
                b.triangles.len()
            );
            let (sa, sb) = (check(a), check(b));
            assert_eq!(sa.misoriented_edges, 0);
            assert!(sa.boundary_edges.abs_diff(sb.boundary_edges) <= 8, "{sa:?} vs {sb:?}");
            // Every GPU vertex has a reference vertex within f32 rounding: placed and refined
            // onto the field the same way (10 µm keys; refinement moves vertices by up to a
            // millimetre on 2 cm cells).
            let mut keys: Vec<[i64; 3]> =
                b.positions.iter().map(|p| (*p * 1e5).round().as_i64vec3().to_array()).collect();
            keys.sort_unstable();
            for p in &a.positions {
                let k = (*p * 1e5).round().as_i64vec3();
                let near = (-1..=1).any(|dx| {
                    (-1..=1).any(|dy| {
                        (-1..=1).any(|dz| keys.binary_search(&(k + glam::I64Vec3::new(dx, dy, dz)).to_array()).is_ok())
                    })
                });
                stray += usize::from(!near);
            }
            triangles += a.triangles.len();
            grids_checked += 1;
        }
    }
    assert!(grids_checked > 10 && triangles > least, "{grids_checked} grids, {triangles} triangles");
    // (As many as the triangles a sample flipped by rounding may move.)
    eprintln!(
        "{grids_checked} grids, {triangles} triangles, {stray} GPU vertices without a reference vertex within 10 µm"
    );
    assert!(stray <= 4, "{stray} GPU vertices without a reference vertex within 10 µm");
}

#[test]
fn gpu_region_surfaces_are_the_same_every_run() {
    // The extraction appends triangles in whatever order the GPU's invocations reach the
    // counter; welding restores one order (each triangle's cell and place in it), so the
    // meshes — and the cutting and zippering after them — are the same bits every run.
    let f = Fixture::new();
    let (body, baked, layout) = (&f.body, &f.baked, &f.layout);
    let gpu = f.gpu();
    let pose = posed(&[(Bone::LeftUpperLeg, Motion::Flexion, 88.0), (Bone::LeftLowerArm, Motion::Flexion, 95.0)]);
    let p = PosedBody::with_grids(body, baked, &pose).expect("poses");
    let grids = region_grids(&BatchItem { body, layout, posed: &p, avatar: 0 });
    let runs: Vec<Vec<vistel_polygonize::TriangleMesh>> =
        (0..3).map(|_| gpu.surfaces_batch(&[(0, &p, &grids[..])]).remove(0).meshes).collect();
    let triangles: usize = runs[0].iter().map(|m| m.triangles.len()).sum();
    assert!(triangles > 10_000, "{triangles} triangles");
    for run in &runs[1..] {
        assert_eq!(run.len(), runs[0].len());
        for (a, b) in run.iter().zip(&runs[0]) {
            assert!(a.triangles == b.triangles, "not the same triangles in the same order");
            assert!(
                a.positions.iter().zip(&b.positions).all(|(x, y)| x.to_array() == y.to_array()),
                "bit-equal vertices"
            );
            assert_eq!(a.positions.len(), b.positions.len());
        }
    }
}

#[test]
fn gpu_drawn_skins_are_shaded_like_the_cpu_ones() {
    // Vertices placed from samples can lie beyond every support, where the field has no
    // gradient: shaded from the field alone they faced straight up, bright patches at the
    // inner elbow (up to 179° from the CPU skin's normal there). Every GPU vertex's normal
    // within 20 cm of the elbow stays near the nearest CPU vertex's.
    let f = Fixture::new();
    let (body, baked, layout) = (&f.body, &f.baked, &f.layout);
    let pose = posed(&[(Bone::LeftLowerArm, Motion::Flexion, 120.0), (Bone::LeftUpperArm, Motion::Abduction, 90.0)]);
    let p = PosedBody::with_grids(body, baked, &pose).expect("poses");
    let elbow = {
        let (r, t) = p.skinning(Bone::LeftLowerArm.index()).expect("the bone");
        let rest =
            body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &Pose::rest(Vec3::ZERO).rotations);
        r * Vec3::from(rest[Bone::LeftLowerArm.index()].translation).as_dvec3() + t
    };
    let on_gpu = polygonize_regions_with(body, layout, &p, &f.gpu_drawn());
    let on_cpu = polygonize_regions_with(body, layout, &p, &DrawnSurfaces { share: simplify::DEFAULT_SHARE });
    let key = |q: glam::DVec3| (q / 0.01).floor().as_ivec3();
    let mut buckets: std::collections::HashMap<glam::IVec3, Vec<(glam::DVec3, glam::DVec3)>> = Default::default();
    for m in &on_cpu.meshes {
        for (q, n) in m.mesh.positions.iter().zip(&m.normals) {
            buckets.entry(key(*q)).or_default().push((*q, *n));
        }
    }
    let (mut worst, mut checked) = (0.0f64, 0usize);
    for m in &on_gpu.meshes {
        for (q, n) in m.mesh.positions.iter().zip(&m.normals).filter(|(q, _)| q.distance(elbow) < 0.2) {
            let k = key(*q);
            let nearest = (-1..=1)
                .flat_map(|x| (-1..=1).flat_map(move |y| (-1..=1).map(move |z| glam::IVec3::new(x, y, z))))
                .filter_map(|d| buckets.get(&(k + d)))
                .flatten()
                .min_by(|a, b| a.0.distance(*q).total_cmp(&b.0.distance(*q)));
            if let Some((_, cpu_normal)) = nearest {
                let a = n.dot(*cpu_normal).clamp(-1.0, 1.0).acos().to_degrees();
                worst = worst.max(a);
                checked += 1;
            }
        }
    }
    eprintln!("{checked} vertices, the worst normal {worst:.0}° from the CPU skin's");
    assert!(checked > 200, "{checked}");
    assert!(worst < 60.0, "a GPU vertex's normal {worst:.0}° from the CPU skin's nearest");
}

/// The eyes meet their sockets by contact (`[[contact]] objects = ["eye.L", "body"]`): each
/// surface gives way to the other, so no eye vertex lies inside the contact-deformed skin.
/// The field shader leaves contact between objects out; the points within a partner's bounds
/// are evaluated on the CPU and patched, and the vertices there moved onto the deformed
/// field. Without that the GPU's eyes were the undeformed spheres, sunk into the head.
#[test]
fn gpu_eyes_meet_their_sockets_by_contact_as_the_cpu_ones_do() {
    let f = Fixture::new();
    let (body, baked) = (&f.body, &f.baked);
    // An eye (2.4 cm across) needs cells finer than the meeting's 2 cm to show at all.
    let layout = &Layout::new(body, 0.007);
    let pose = posed(&[(Bone::Head, Motion::Twist, 15.0), (Bone::Head, Motion::Flexion, 10.0)]);
    let p = PosedBody::with_grids(body, baked, &pose).expect("poses");
    let gpu = f.gpu();
    let on_gpu = polygonize_regions_with(body, layout, &p, &gpu);
    let on_cpu = polygonize_regions_posed(body, layout, &p);
    let skin = p.objects().objects().iter().position(|o| o.name() == "body").expect("the skin object");
    let eye_mesh = |r: &vistel_polygonize::Polygonized, eye: &str| {
        r.meshes.iter().find(|m| m.name == eye).unwrap_or_else(|| panic!("no {eye} mesh")).mesh.clone()
    };
    for eye in ["eye.L", "eye.R"] {
        let (g, c) = (eye_mesh(&on_gpu, eye), eye_mesh(&on_cpu, eye));
        for m in [&g, &c] {
            let s = check(m);
            assert!(m.positions.len() > 20, "{eye}: {} vertices", m.positions.len());
            assert!(s.boundary_edges == 0 && s.misoriented_edges == 0, "{eye}: {s:?}");
        }
        // The skin's contact-deformed field at the eye's vertices: at most zero where the
        // eye gives way to the skin (the field is ~5 per metre here: 0.005 is a millimetre).
        let inside = |m: &vistel_polygonize::TriangleMesh| {
            m.positions.iter().map(|&q| p.field(skin, q).value).fold(f64::NEG_INFINITY, f64::max)
        };
        // Each GPU vertex's distance to the CPU eye's nearest vertex.
        let off = g
            .positions
            .iter()
            .map(|q| c.positions.iter().map(|r| r.distance(*q)).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max);
        let (ig, ic) = (inside(&g), inside(&c));
        eprintln!(
            "{eye}: {} and {} vertices; the skin's field at most {ig:.2e} at the GPU eye's, {ic:.2e} at the CPU \
             eye's; a GPU vertex at most {:.2} mm from the CPU's nearest",
            g.positions.len(),
            c.positions.len(),
            off * 1e3
        );
        assert!(ic < 5e-3, "{eye}: the CPU path's eye inside the skin ({ic})");
        assert!(ig < 5e-3, "{eye}: the GPU path's eye inside the skin ({ig})");
        assert!(off < 1.5e-3, "{eye}: a GPU vertex {off} m from the CPU eye's nearest");
    }
    let s = gpu.stats();
    assert!(s.contact_points > 0 && s.patched >= s.contact_points && s.contact_refined > 0, "{s:?}");
}
