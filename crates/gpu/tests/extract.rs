//! GPU marching tetrahedra and marching cubes (`shaders/extract.wgsl`) against their CPU
//! references (`vistel_polygonize::extract_linear`, `extract_linear_cubes`) on lavapipe: the
//! same triangles, closed once welded, the overflow path, masked samples, bad input; and
//! against the exact CPU polygonizer on a posed avatar's elbow.

use glam::{DVec3, Vec3};
use std::collections::HashMap;
use vistel_gpu::extract::{Cells, ExtractStage, SampledGrid};
use vistel_gpu::{AdapterPreference, GpuContext};
use vistel_polygonize::{
    Grid, TriangleMesh, check, extract, extract_linear, extract_linear_as, extract_linear_cubes, sample, sample_where,
};

fn context() -> GpuContext {
    GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"))
}

/// Samples as the GPU takes them: f32, the sign kept for values too small for f32.
fn to_f32(values: &[f64]) -> Vec<f32> {
    values
        .iter()
        .map(|&v| {
            if v.is_nan() {
                f32::NAN
            } else if v > 0.0 {
                (v as f32).max(f32::MIN_POSITIVE)
            } else {
                (v as f32).min(-f32::MIN_POSITIVE)
            }
        })
        .collect()
}

fn sampled(grid: &Grid, values: &[f32]) -> SampledGrid {
    SampledGrid {
        origin: grid.origin.as_vec3().to_array(),
        cell: grid.cell as f32,
        points: grid.points.map(|n| n as u32),
        values: values.to_vec(),
        color: [0.8, 0.6, 0.5, 1.0],
    }
}

/// Every GPU triangle of grid `g` matches one CPU triangle (same vertex order) within `tol`.
fn assert_same(gpu: &[([[f32; 3]; 3], u32)], g: u32, cpu: &[[DVec3; 3]], tol: f32) {
    let gpu: Vec<[Vec3; 3]> = gpu.iter().filter(|t| t.1 == g).map(|t| t.0.map(Vec3::from)).collect();
    assert_eq!(gpu.len(), cpu.len(), "grid {g}: triangle counts differ");
    let key = |c: Vec3| (c / 1e-3).floor().as_ivec3();
    let mut buckets: HashMap<glam::IVec3, Vec<usize>> = HashMap::new();
    for (i, t) in cpu.iter().enumerate() {
        let c = (t[0] + t[1] + t[2]).as_vec3() / 3.0;
        buckets.entry(key(c)).or_default().push(i);
    }
    let mut used = vec![false; cpu.len()];
    for t in &gpu {
        let k = key((t[0] + t[1] + t[2]) / 3.0);
        let found = (-1..=1)
            .flat_map(|x| (-1..=1).flat_map(move |y| (-1..=1).map(move |z| glam::IVec3::new(x, y, z))))
            .filter_map(|d| buckets.get(&(k + d)))
            .flatten()
            .copied()
            .find(|&i| !used[i] && (0..3).all(|v| t[v].distance(cpu[i][v].as_vec3()) < tol));
        let i = found.unwrap_or_else(|| panic!("grid {g}: GPU triangle {t:?} has no CPU twin"));
        used[i] = true;
    }
}

/// The soup welded by exact vertex bits (shared edges give identical points).
fn weld(soup: &[([[f32; 3]; 3], u32)]) -> TriangleMesh {
    let mut ids: HashMap<[u32; 3], u32> = HashMap::new();
    let mut mesh = TriangleMesh::default();
    for (t, _) in soup {
        let tri = t.map(|p| {
            *ids.entry(p.map(f32::to_bits)).or_insert_with(|| {
                mesh.positions.push(Vec3::from(p).as_dvec3());
                mesh.positions.len() as u32 - 1
            })
        });
        mesh.triangles.push(tri);
    }
    mesh
}

fn ball(centre: DVec3, r: f64) -> impl Fn(DVec3) -> f64 + Sync {
    move |p: DVec3| r * r - (p - centre).length_squared()
}

#[test]
fn gpu_extraction_matches_the_cpu_reference_on_several_grids_at_once() {
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let a = ball(DVec3::new(0.1, 0.2, 0.3), 0.31);
    let b = |p: DVec3| ball(DVec3::new(2.0, 0.0, 0.0), 0.2)(p).max(ball(DVec3::new(2.25, 0.1, 0.0), 0.15)(p));
    let ga = Grid::covering(DVec3::splat(-0.3), DVec3::splat(0.7), 0.037);
    let gb = Grid::covering(DVec3::new(1.7, -0.3, -0.3), DVec3::new(2.5, 0.3, 0.3), 0.021);
    let (va, vb) = (to_f32(&sample(&ga, &a)), to_f32(&sample(&gb, &b)));
    // Start far too small: the overflow flag makes the stage grow the output and retry.
    let out = stage.run(&ctx, &[sampled(&ga, &va), sampled(&gb, &vb)], 16).expect("extracts");
    assert!(out.attempts >= 2, "{} attempts", out.attempts);
    assert_same(&out.triangles, 0, &extract_linear(&ga, &va), 1e-5);
    assert_same(&out.triangles, 1, &extract_linear(&gb, &vb), 1e-5);
    assert_eq!(out.draw_args, [3 * out.triangles.len() as u32, 1, 0, 0], "indirect draw arguments");
    // Welded, each grid's surface is closed and consistently oriented (outward: positive volume).
    for g in 0..2 {
        let part: Vec<_> = out.triangles.iter().filter(|t| t.1 == g).cloned().collect();
        let s = check(&weld(&part));
        assert!(s.is_watertight() && s.volume > 0.0, "grid {g}: {s:?}");
    }
    // Enough room from the start: one dispatch.
    let again = stage.run(&ctx, &[sampled(&ga, &va)], 100_000).expect("extracts");
    assert_eq!(again.attempts, 1);
}

#[test]
fn masked_samples_skip_their_cells_as_on_the_cpu() {
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let f = ball(DVec3::ZERO, 0.4);
    let g = Grid::covering(DVec3::splat(-0.5), DVec3::splat(0.5), 0.04);
    let near = |p: DVec3| (p - DVec3::new(0.4, 0.0, 0.0)).length() < 0.2;
    let v = to_f32(&sample_where(&g, &f, &near));
    assert!(v.iter().any(|x| x.is_nan()));
    let out = stage.run(&ctx, &[sampled(&g, &v)], 1024).expect("extracts");
    let cpu = extract_linear(&g, &v);
    assert!(!cpu.is_empty());
    assert_same(&out.triangles, 0, &cpu, 1e-5);
}

#[test]
fn gpu_marching_cubes_match_their_cpu_reference_with_a_third_of_the_vertices() {
    let ctx = context();
    let cubes = ExtractStage::with_cells(&ctx, Cells::Cubes).expect("pipelines");
    let tetrahedra = ExtractStage::new(&ctx).expect("pipelines");
    assert_eq!(cubes.cells(), Cells::Cubes);
    let a = ball(DVec3::new(0.1, 0.2, 0.3), 0.31);
    let b = |p: DVec3| ball(DVec3::new(2.0, 0.0, 0.0), 0.2)(p).max(ball(DVec3::new(2.25, 0.1, 0.0), 0.15)(p));
    let ga = Grid::covering(DVec3::splat(-0.3), DVec3::splat(0.7), 0.037);
    let gb = Grid::covering(DVec3::new(1.7, -0.3, -0.3), DVec3::new(2.5, 0.3, 0.3), 0.021);
    // Signs at random inside a border left outside: every sign case, the ambiguous faces
    // and cells among them, and still a closed surface.
    let gc = Grid { origin: DVec3::new(-3.0, 0.0, 0.0), cell: 0.05, points: [14, 13, 12] };
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let vc: Vec<f32> = (0..gc.point_count())
        .map(|n| {
            let [nx, ny, nz] = gc.points;
            let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let r = (state >> 40) as f32 / (1u64 << 24) as f32;
            let border = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
            if border { -0.5 } else { r - 0.5 }
        })
        .collect();
    let (va, vb) = (to_f32(&sample(&ga, &a)), to_f32(&sample(&gb, &b)));
    let grids = [sampled(&ga, &va), sampled(&gb, &vb), sampled(&gc, &vc)];
    // Start far too small: the overflow path as for marching tetrahedra.
    let out = cubes.run(&ctx, &grids, 16).expect("extracts");
    assert!(out.attempts >= 2, "{} attempts", out.attempts);
    let by_tetrahedra = tetrahedra.run(&ctx, &grids, 1 << 16).expect("extracts");
    for (g, (grid, values)) in [(&ga, &va), (&gb, &vb), (&gc, &vc)].into_iter().enumerate() {
        let g = g as u32;
        assert_same(&out.triangles, g, &extract_linear_cubes(grid, values), 1e-5);
        let part = |soup: &[([[f32; 3]; 3], u32)]| -> TriangleMesh {
            weld(&soup.iter().filter(|t| t.1 == g).cloned().collect::<Vec<_>>())
        };
        let (mc, mt) = (part(&out.triangles), part(&by_tetrahedra.triangles));
        let s = check(&mc);
        assert!(s.is_watertight() && s.volume > 0.0, "grid {g}: {s:?}");
        // Marching cubes cuts the axis edges alone; marching tetrahedra three times as many.
        let ratio = mc.positions.len() as f64 / mt.positions.len() as f64;
        assert!(ratio < 0.45, "grid {g}: {} vertices against {} ({ratio:.2})", mc.positions.len(), mt.positions.len());
    }
    assert_eq!(out.draw_args, [3 * out.triangles.len() as u32, 1, 0, 0], "indirect draw arguments");
    // Masked samples skip their cells as on the CPU.
    let f = ball(DVec3::ZERO, 0.4);
    let g = Grid::covering(DVec3::splat(-0.5), DVec3::splat(0.5), 0.04);
    let v = to_f32(&sample_where(&g, &f, &|p: DVec3| (p - DVec3::new(0.4, 0.0, 0.0)).length() < 0.2));
    let masked = cubes.run(&ctx, &[sampled(&g, &v)], 1024).expect("extracts");
    let cpu = extract_linear_cubes(&g, &v);
    assert!(!cpu.is_empty());
    assert_same(&masked.triangles, 0, &cpu, 1e-5);
}

#[test]
fn clamped_samples_do_not_pull_vertices_out_of_the_support() {
    // A ball in a ratio form: g = |p − c| / 0.3 (the support's radius), the value g* − g
    // with g* = 0.9 (the surface at 0.27), clamped to g* − 1 beyond the support, 3 cm out
    // (a low threshold leaves the support as near the skin as this). The linear zero of an
    // edge to a clamped sample lies 12.5 mm out by tetrahedra, 2.4 mm by cubes; the zero
    // extrapolated from the inside is nearer.
    let ctx = context();
    let c = DVec3::new(0.013, -0.021, 0.007);
    let field = |p: DVec3| 0.9 - ((p - c).length() / 0.3).min(1.0);
    let g = Grid::covering(DVec3::splat(-0.4), DVec3::splat(0.4), 0.05);
    let v = to_f32(&sample(&g, &field));
    for (cells, most) in [(Cells::Tetrahedra, 0.006), (Cells::Cubes, 0.0015)] {
        let stage = ExtractStage::with_cells(&ctx, cells).expect("pipelines");
        let out = stage.run(&ctx, &[sampled(&g, &v)], 1 << 14).expect("extracts");
        assert_same(&out.triangles, 0, &extract_linear_as(&g, &v, cells), 1e-5);
        // How far the vertices lie off the sphere, and the farthest out.
        let radii: Vec<f64> =
            out.triangles.iter().flat_map(|t| t.0).map(|p| (Vec3::from(p).as_dvec3() - c).length()).collect();
        let off = radii.iter().map(|r| (r - 0.27).abs()).fold(0.0, f64::max);
        let out_to = radii.iter().copied().fold(0.0, f64::max);
        assert!(off < most && out_to < 0.3, "{cells:?}: {off} off the sphere, out to {out_to}");
        let welded = check(&weld(&out.triangles));
        assert!(welded.is_watertight(), "{cells:?}: {welded:?}");
    }
}

#[test]
fn an_avatar_elbow_matches_the_exact_polygonizer() {
    use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
    use vistel_humanoid::{Bone, Motion};
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 90.0).expect("range");
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let (r, d) = posed.skinning(Bone::LeftLowerArm.index()).expect("bone");
    let rest = body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &Pose::rest(Vec3::ZERO).rotations);
    let elbow = r * Vec3::from(rest[Bone::LeftLowerArm.index()].translation).as_dvec3() + d;
    let field = |p: DVec3| posed.field(0, p).value;
    let cell = 0.015;
    let g = Grid::covering(elbow - DVec3::splat(0.1), elbow + DVec3::splat(0.1), cell);
    let values = sample(&g, &field);
    let exact = extract(&g, &values, &field);
    let out = stage.run(&ctx, &[sampled(&g, &to_f32(&values))], 4096).expect("extracts");
    // Same cells, same edges: the same triangles, the GPU's vertices interpolated where the
    // CPU's are refined onto the exact surface. Linear interpolation of this field along a
    // cell diagonal can miss by most of a cell (refining on the GPU needs the field there, the
    // radial cube maps of `shaders/radial_map.wgsl`); measured: 3.9 mm on average, 15.4 mm at
    // most, at 15 mm cells (12.6 mm before the elbow's small primitives under the skin and its
    // crease, whose fields are steeper and kinked).
    assert_eq!(out.triangles.len(), exact.triangles.len());
    assert!(out.triangles.len() > 200, "{} triangles", out.triangles.len());
    let near = |p: Vec3| exact.positions.iter().map(|q| q.as_vec3().distance(p)).fold(f32::INFINITY, f32::min);
    let gaps: Vec<f32> = out.triangles.iter().flat_map(|t| t.0).map(|p| near(Vec3::from(p))).collect();
    let worst = gaps.iter().copied().fold(0.0f32, f32::max);
    let mean = gaps.iter().sum::<f32>() / gaps.len() as f32;
    eprintln!(
        "GPU vertices vs exact CPU vertices: mean {:.2} mm, max {:.2} mm (cell {cell} m)",
        mean * 1e3,
        worst * 1e3
    );
    assert!(worst < 1.25 * cell as f32, "a GPU vertex is {worst} m from the exact surface's vertices");
    assert!(mean < 0.4 * cell as f32, "GPU vertices are {mean} m from the exact ones on average");
    // Open only where the surface leaves the box; the CPU's mesh is open in the same places.
    let (gs, cs) = (check(&weld(&out.triangles)), check(&exact));
    assert_eq!(gs.boundary_edges, cs.boundary_edges, "{gs:?} vs {cs:?}");
    assert_eq!((gs.non_manifold_edges, gs.misoriented_edges), (0, 0), "{gs:?}");
}

#[test]
fn bad_grids_are_refused_and_empty_input_is_empty() {
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let ok = SampledGrid { origin: [0.0; 3], cell: 0.1, points: [2, 2, 2], values: vec![-1.0; 8], color: [1.0; 4] };
    assert!(stage.run(&ctx, &[], 10).expect("nothing to do").triangles.is_empty());
    assert!(stage.run(&ctx, std::slice::from_ref(&ok), 10).expect("all outside").triangles.is_empty());
    for bad in [
        SampledGrid { values: vec![1.0; 7], ..ok.clone() },
        SampledGrid { points: [1, 2, 2], values: vec![1.0; 4], ..ok.clone() },
        SampledGrid { cell: 0.0, ..ok.clone() },
        SampledGrid { origin: [f32::NAN, 0.0, 0.0], ..ok.clone() },
    ] {
        assert!(stage.run(&ctx, &[ok.clone(), bad.clone()], 10).is_err(), "{bad:?}");
    }
}

#[test]
fn gpu_normals_follow_the_field_gradient() {
    // For r² − |p − c|² the gradient is linear, so differences and interpolation are exact:
    // every normal must point straight out of the ball.
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let c = DVec3::new(0.05, -0.02, 0.01);
    let g = Grid::covering(DVec3::splat(-0.4), DVec3::splat(0.4), 0.045);
    let out = stage.run(&ctx, &[sampled(&g, &to_f32(&sample(&g, &ball(c, 0.3))))], 1 << 14).expect("extracts");
    assert_eq!(out.vertices.len(), 3 * out.triangles.len());
    let worst = out
        .vertices
        .iter()
        .map(|v| {
            let radial = (Vec3::from(v.position) - c.as_vec3()).normalize();
            Vec3::from(v.normal).angle_between(radial).to_degrees()
        })
        .fold(0.0f32, f32::max);
    assert!(worst < 0.5, "a normal is {worst}° off the radial direction");
    assert!(out.vertices.iter().all(|v| v.color == [0.8, 0.6, 0.5, 1.0] && v.uv == [0.0, 0.0]));
}

#[test]
fn gpu_made_geometry_is_drawn_indirectly_without_a_trip_through_the_cpu() {
    use vistel_gpu::{SceneRenderer, StereoMode};
    use vistel_scene::{CameraPose, Material, Mesh, StereoProjection, StereoRig, meeting_room};
    let ctx = context();
    let stage = ExtractStage::new(&ctx).expect("pipelines");
    let c = DVec3::new(0.0, 1.0, 0.0);
    let g = Grid::covering(c - DVec3::splat(0.25), c + DVec3::splat(0.25), 0.03);
    let grids = [sampled(&g, &to_f32(&sample(&g, &ball(c, 0.2))))];
    let on_gpu = stage.run_on_gpu(&ctx, &grids, 1 << 14).expect("extracts").expect("cells");
    let read = stage.run(&ctx, &grids, 1 << 14).expect("extracts");
    // The same scene twice: an empty mesh slot that then takes the GPU buffers (drawn
    // indirectly), and the read-back copy uploaded as an ordinary mesh.
    let scene_with = |mesh: Mesh| {
        let mut scene = meeting_room(1);
        let m = scene.add_material(Material::matte("ball", Vec3::ONE));
        let id = scene.add_mesh(mesh);
        scene.place(id, m, glam::Mat4::IDENTITY);
        (scene, id)
    };
    let cpu_mesh = Mesh { vertices: read.vertices.clone(), indices: (0..read.vertices.len() as u32).collect() };
    let (slot_scene, id) = scene_with(Mesh::default());
    let (reference, _) = scene_with(cpu_mesh);
    let rig = StereoRig {
        pose: CameraPose::look_at(Vec3::new(0.0, 1.2, 1.2), Vec3::new(0.0, 1.0, 0.0)),
        ipd: 0.0,
        projection: StereoProjection::Parallel { fov_y: 40f32.to_radians() },
        near: 0.05,
        far: 20.0,
    };
    let mut direct = SceneRenderer::new(&ctx, &slot_scene).expect("uploads");
    let empty = direct.render(&ctx, &rig, StereoMode::Mono, 96, 72).expect("renders").0.remove(0);
    direct.set_gpu_mesh(id, &on_gpu.vertices, &on_gpu.draw).expect("takes the GPU mesh");
    let drawn = direct.render(&ctx, &rig, StereoMode::Mono, 96, 72).expect("renders").0.remove(0);
    let mut copy = SceneRenderer::new(&ctx, &reference).expect("uploads");
    let expected = copy.render(&ctx, &rig, StereoMode::Mono, 96, 72).expect("renders").0.remove(0);
    assert_ne!(empty.rgba, expected.rgba, "the ball must show");
    let differing = drawn.rgba.chunks(4).zip(expected.rgba.chunks(4)).filter(|(a, b)| a != b).count();
    assert!(differing < 20, "{differing} pixels differ between the indirect draw and the uploaded copy");
    // Buffers without the needed usage are refused.
    let plain = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 64,
        usage: wgpu::BufferUsages::STORAGE,
        mapped_at_creation: false,
    });
    assert!(direct.set_gpu_mesh(id, &plain, &on_gpu.draw).is_err());
    assert!(direct.set_gpu_mesh(99, &on_gpu.vertices, &on_gpu.draw).is_err());
}
