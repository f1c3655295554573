//! GPU field evaluation from the baked joint grids (`shaders/field_grid.wgsl`) against its CPU
//! reference and against the posed avatar's own baked field, on lavapipe; then the values
//! extracted on the GPU without a read-back, against the CPU extraction of the same values.

use glam::{DVec3, Vec3};
use vistel_avatar::{BakedBody, Body, BodyParams, GridSettings, Pose, PosedBody};
use vistel_gpu::extract::{ExtractOutput, ExtractStage, GridShape, SampledGrid};
use vistel_gpu::field_grid::{FieldForm, FieldJob, FieldStage, FieldValues, ResidentGrids, evaluate_cpu};
use vistel_gpu::{AdapterPreference, GpuContext};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{Grid, Zone, extract_linear};

fn context() -> GpuContext {
    GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"))
}

/// A lavapipe context and the default avatar, baked and uploaded.
fn setup() -> (GpuContext, Body, BakedBody, ResidentGrids) {
    let ctx = context();
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let grids = ResidentGrids::new(&ctx, &[&baked]).expect("uploads");
    (ctx, body, baked, grids)
}

fn pose() -> Pose {
    let mut p = Pose::rest(Vec3::new(0.1, 0.9, -0.2));
    p.root_rotation = glam::Quat::from_rotation_y(0.7);
    for (b, m, d) in [
        (Bone::LeftLowerArm, Motion::Flexion, 110.0),
        (Bone::RightUpperArm, Motion::Abduction, 40.0),
        (Bone::LeftUpperLeg, Motion::Flexion, 85.0),
        (Bone::LeftLowerLeg, Motion::Flexion, 90.0),
        (Bone::Head, Motion::Twist, 30.0),
    ] {
        p.set_motion(b, m, d).expect("in range");
    }
    p
}

/// One job per blend joint: a `size` box at `cell` around the posed joint, over the whole
/// object the joint belongs to.
fn joint_jobs(body: &Body, posed: &PosedBody, avatar: usize, size: f64, cell: f64) -> Vec<FieldJob> {
    let rest = body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &[]);
    let n = (size / cell).round() as u32 + 1;
    body.joints
        .iter()
        .map(|j| {
            let (r, t) = posed.skinning(j.bone.index()).expect("bone");
            let centre = r * DVec3::from(Vec3::from(rest[j.bone.index()].translation)) + t;
            let object = body.segments[j.parent].object;
            let segments = body.objects[object]
                .segments
                .iter()
                .map(|&s| {
                    let (r, t) = posed.skinning(body.segments[s].bone.index()).expect("bone");
                    (s, r, t)
                })
                .collect();
            FieldJob {
                stretches: posed.stretches(),
                creases: posed.creases(object),
                blends: posed.objects().objects()[object].blend_graph().cloned(),
                origin: centre - DVec3::splat(size / 2.0),
                cell,
                points: [n, n, n],
                threshold: body.threshold,
                avatar,
                segments,
                form: FieldForm::Field,
                density: body.segments[j.parent].primitive.density(0).expect("density"),
                near: Vec::new(),
            }
        })
        .collect()
}

#[test]
fn the_gpu_field_matches_its_cpu_reference_and_the_posed_baked_avatar() {
    let (ctx, body, baked, grids) = setup();
    // The GPU holds each node's distance ratio alone: 4 of the 20 bytes it takes on the CPU
    // (its texel, and the ratio once more for the value lookups).
    assert_eq!(grids.bytes() as usize * vistel_avatar::bake::NODE_BYTES, 4 * baked.bytes());
    let pose = pose();
    let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
    let jobs = joint_jobs(&body, &posed, 0, 0.2, 0.01);
    let stage = FieldStage::new(&ctx).expect("pipeline");
    let gpu = stage.evaluate(&ctx, &grids, &jobs).expect("evaluates");
    let cpu = evaluate_cpu(&[&baked], &jobs);
    // Each brick of a job's grid places only the segments whose support reaches it (the CPU
    // reference looks at all of them): what is compared below is that culling too.
    let listed = jobs.iter().map(|j| j.segments.len()).sum::<usize>() / jobs.len();
    let on_gpu = stage.evaluate_on_gpu(&ctx, &grids, &jobs).expect("evaluates").expect("points");
    let per_brick = on_gpu.placed as f64 / on_gpu.bricks as f64;
    eprintln!("{} bricks, {per_brick:.1} of a job's {listed} segments placed per brick", on_gpu.bricks);
    assert!(on_gpu.bricks as usize > 8 * jobs.len(), "{} bricks for {} jobs", on_gpu.bricks, jobs.len());
    assert!(per_brick > 0.5 && per_brick < listed as f64 / 4.0, "{per_brick:.1} of {listed} placed per brick");
    // A segment's placement goes up once per grid, whatever the number of its bricks.
    assert!(on_gpu.placements < on_gpu.placed / 4, "{} placements for {} listings", on_gpu.placements, on_gpu.placed);
    assert!(on_gpu.placements as usize <= listed * jobs.len());
    assert_eq!(gpu.values.len(), jobs.iter().map(FieldJob::point_count).sum::<usize>());
    assert_eq!(gpu.values.len(), cpu.values.len());
    assert_eq!(gpu.misses, cpu.misses, "misses");
    assert_eq!(gpu.missed_points, cpu.missed_points, "the points that missed, listed alike");
    let worst = gpu.values.iter().zip(&cpu.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let inside = gpu.values.iter().filter(|v| **v > 0.0).count();
    eprintln!("{} points, {inside} inside, {} misses; GPU vs CPU: max {worst:e}", gpu.values.len(), gpu.misses);
    assert!(worst < 2e-4, "GPU and CPU differ by {worst}");
    assert!(inside > 1000 && inside < gpu.values.len(), "{inside} points inside");
    // The pose bends segments that do not blend into each other's reach: the restricted
    // blend is what was compared.
    let plain: Vec<FieldJob> = jobs.iter().map(|j| FieldJob { blends: None, ..j.clone() }).collect();
    let summed = evaluate_cpu(&[&baked], &plain);
    let restricted = summed.values.iter().zip(&cpu.values).filter(|(a, b)| (*a - *b).abs() > 1e-6).count();
    eprintln!("{restricted} points where restricted blending differs from the plain sum");
    assert!(restricted > 100, "only {restricted} points where the blend graph matters");
    // The reference is the avatar's own baked field (objects without contact deformation);
    // a miss — a point of a segment's support outside its boxes — is evaluated exactly there
    // and read as outside the segment here, so only those points may differ.
    baked.reset_fallbacks();
    let mut k = 0;
    let (mut worst_posed, mut differing) = (0.0f64, 0);
    for job in &jobs {
        let object = body.segments[job.segments[0].0].object;
        let [nx, ny, nz] = job.points;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let d =
                        (posed.objects().undeformed(object, job.position(x, y, z)).value - cpu.values[k] as f64).abs();
                    if d > 1e-5 {
                        differing += 1;
                    } else {
                        worst_posed = worst_posed.max(d);
                    }
                    k += 1;
                }
            }
        }
    }
    assert_eq!(baked.fallbacks(), cpu.misses as usize, "the avatar fell back where the reference missed");
    assert!(differing <= cpu.misses, "{differing} points differ from PosedBody's baked field, {} misses", cpu.misses);
}

#[test]
fn the_gpu_evaluates_local_blends_and_contacts_like_the_cpu() {
    let (ctx, body, baked, grids) = setup();
    // Arms down beside the chest, sitting with the hands on the thighs: the shoulders blend
    // only near their joints, the arms press the torso, the hands the thighs.
    let mut pose = Pose::rest(Vec3::ZERO);
    for (b, m, d) in [
        (Bone::LeftUpperArm, Motion::Abduction, 5.0),
        (Bone::RightUpperArm, Motion::Abduction, 8.0),
        (Bone::LeftLowerArm, Motion::Flexion, 60.0),
        (Bone::LeftUpperLeg, Motion::Flexion, 85.0),
        (Bone::RightUpperLeg, Motion::Flexion, 85.0),
    ] {
        pose.set_motion(b, m, d).expect("in range");
    }
    let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
    let jobs = joint_jobs(&body, &posed, 0, 0.24, 0.012);
    assert!(jobs.iter().any(|j| j.blends.as_ref().is_some_and(|g| g.has_links())), "no job has links");
    let stage = FieldStage::new(&ctx).expect("pipeline");
    let gpu = stage.evaluate(&ctx, &grids, &jobs).expect("evaluates");
    let cpu = evaluate_cpu(&[&baked], &jobs);
    assert_eq!(gpu.misses, cpu.misses, "misses");
    let worst = gpu.values.iter().zip(&cpu.values).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 2e-4, "GPU and CPU differ by {worst}");
    // The links are what was compared: without them the field differs.
    let unlinked: Vec<FieldJob> =
        jobs.iter().map(|j| FieldJob { blends: j.blends.as_ref().map(|g| g.without_links()), ..j.clone() }).collect();
    let plain = evaluate_cpu(&[&baked], &unlinked);
    let linked = plain.values.iter().zip(&cpu.values).filter(|(a, b)| (*a - *b).abs() > 1e-5).count();
    eprintln!("{} points; GPU vs CPU max {worst:e}; {linked} points where the links matter", gpu.values.len());
    assert!(linked > 100, "only {linked} points where the links matter");
}

/// The test pose's joint jobs (20 cm, 1 cm cells), each masked by the zones `zones` gives
/// for its centre and in `form`, evaluated on the GPU and by the CPU reference: the jobs,
/// the GPU's values, the CPU's, and the baked body.
fn masked_jobs(
    zones: impl Fn(DVec3) -> Vec<Zone>,
    form: FieldForm,
) -> (Vec<FieldJob>, FieldValues, FieldValues, BakedBody) {
    let (ctx, body, baked, grids) = setup();
    let posed = PosedBody::with_grids(&body, &baked, &pose()).expect("poses");
    let mut jobs = joint_jobs(&body, &posed, 0, 0.2, 0.01);
    for j in &mut jobs {
        j.near = zones(j.origin + DVec3::splat(0.1));
        j.form = form;
    }
    let gpu = FieldStage::new(&ctx).expect("pipeline").evaluate(&ctx, &grids, &jobs).expect("evaluates");
    let cpu = evaluate_cpu(&[&baked], &jobs);
    (jobs, gpu, cpu, baked)
}

#[test]
fn a_masked_job_evaluates_only_the_points_near_its_zones() {
    // A ball, and a turned box (the GPU and the CPU must skip the same points of both).
    let zones = |centre: DVec3| {
        let turned = Zone::Box {
            centre: centre + DVec3::new(-0.04, 0.03, 0.0),
            rotation: glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.4, -0.3, 0.7),
            half: DVec3::new(0.03, 0.012, 0.02),
            round: 0.005,
        };
        vec![Zone::ball(centre, 0.03), turned, Zone::ball(centre + DVec3::X * 0.05, 0.02)]
    };
    let (jobs, gpu, cpu, baked) = masked_jobs(zones, FieldForm::Ratio);
    let skipped = gpu.values.iter().filter(|v| v.is_nan()).count();
    assert!(skipped > gpu.values.len() / 2 && skipped < gpu.values.len(), "{skipped} of {} skipped", gpu.values.len());
    let (mut worst, mut worst_near) = (0.0f32, 0.0f32);
    for (k, (a, b)) in gpu.values.iter().zip(&cpu.values).enumerate() {
        assert_eq!(a.is_nan(), b.is_nan(), "point {k}: GPU {a}, CPU {b}");
        if !a.is_nan() {
            worst = worst.max((a - b).abs());
            if b.abs() < 0.2 {
                worst_near = worst_near.max((a - b).abs());
            }
        }
    }
    // The ratio form: g* − f⁻¹(Σf), by Newton's method in f32 on the GPU, exact on the CPU. Deep
    // inside (Σf near 1, g near 0) f⁻¹ is ill-conditioned in f32; near the surface, where
    // the extraction places vertices, the two agree closely.
    // (5e-4 of a distance ratio is 25 µm on a 5 cm limb.)
    eprintln!("ratio forms differ by {worst_near} near the surface, {worst} anywhere");
    assert!(worst_near < 5e-4 && worst < 2e-3, "ratio forms differ by {worst_near} near the surface, {worst} anywhere");
    // The same sign as the field itself wherever both are defined.
    let plain: Vec<FieldJob> = jobs.iter().map(|j| FieldJob { form: FieldForm::Field, ..j.clone() }).collect();
    let f = evaluate_cpu(&[&baked], &plain);
    let disagree = f.values.iter().zip(&cpu.values).filter(|(a, b)| !a.is_nan() && (**a > 0.0) != (**b > 0.0)).count();
    assert_eq!(disagree, 0, "the ratio form changes the inside");
}

#[test]
fn bricks_held_by_a_zone_or_beyond_all_skip_the_same_points_as_the_cpu() {
    // A ball large enough to hold whole bricks (1 cm cells, bricks 7 cm across): those are
    // evaluated without a test per point, the bricks beyond every zone left out, the rest
    // tested point by point — the CPU tests every point.
    let zones = |centre: DVec3| {
        vec![Zone::ball(centre + DVec3::splat(0.02), 0.075), Zone::ball(centre - DVec3::splat(0.07), 0.01)]
    };
    let (_, gpu, cpu, _) = masked_jobs(zones, FieldForm::Field);
    let skipped = gpu.values.iter().filter(|v| v.is_nan()).count();
    assert!(skipped > gpu.values.len() / 4 && skipped < 3 * gpu.values.len() / 4, "{skipped} of {}", gpu.values.len());
    let mut worst = 0.0f32;
    for (k, (a, b)) in gpu.values.iter().zip(&cpu.values).enumerate() {
        assert_eq!(a.is_nan(), b.is_nan(), "point {k}: GPU {a}, CPU {b}");
        if !a.is_nan() {
            worst = worst.max((a - b).abs());
        }
    }
    assert!(worst < 2e-3, "fields differ by {worst}");
}

#[test]
fn gpu_values_are_extracted_on_the_gpu_like_the_cpu_extracts_them() {
    let (ctx, body, baked, grids) = setup();
    let posed = PosedBody::with_grids(&body, &baked, &pose()).expect("poses");
    let jobs = joint_jobs(&body, &posed, 0, 0.24, 0.012);
    let field = FieldStage::new(&ctx).expect("pipeline");
    let extract = ExtractStage::new(&ctx).expect("pipeline");
    let on_gpu = field.evaluate_on_gpu(&ctx, &grids, &jobs).expect("evaluates").expect("points");
    let shapes: Vec<GridShape> = jobs.iter().map(|j| j.shape([0.8, 0.6, 0.5, 1.0])).collect();
    let surface =
        extract.run_with_values(&ctx, &shapes, &on_gpu.values, 1024, ExtractOutput::Drawable).expect("extracts");
    let got = extract.read_back(&ctx, surface).expect("reads back");
    // CPU: the reference values, extracted by the CPU reference.
    let cpu = evaluate_cpu(&[&baked], &jobs);
    let mut offset = 0;
    let mut expected = 0;
    for (g, job) in jobs.iter().enumerate() {
        let n = job.point_count();
        let grid = Grid { origin: job.origin, cell: job.cell, points: job.points.map(|p| p as usize) };
        let tris = extract_linear(&grid, &cpu.values[offset..offset + n]);
        let on_grid = got.triangles.iter().filter(|t| t.1 == g as u32).count();
        // f32 rounding may flip a sample lying on the surface; allow a handful of triangles.
        assert!(on_grid.abs_diff(tris.len()) <= 4, "job {g}: GPU {on_grid} triangles, CPU {}", tris.len());
        expected += tris.len();
        offset += n;
    }
    assert!(expected > 1000, "{expected} triangles");
    assert_eq!(got.draw_args[0] as usize, 3 * got.triangles.len());
    // The same values through the CPU-side upload path give the same surface.
    let sampled: Vec<SampledGrid> = jobs
        .iter()
        .scan(0, |off, j| {
            let n = j.point_count();
            let s = SampledGrid {
                origin: j.origin.as_vec3().to_array(),
                cell: j.cell as f32,
                points: j.points,
                values: cpu.values[*off..*off + n].to_vec(),
                color: [0.8, 0.6, 0.5, 1.0],
            };
            *off += n;
            Some(s)
        })
        .collect();
    let uploaded = extract.run(&ctx, &sampled, 1024).expect("extracts");
    assert!(uploaded.triangles.len().abs_diff(got.triangles.len()) <= 4 * jobs.len());
    // For welding: the same triangles at the same positions (the append order differs from
    // run to run), each with where it came from (its cell and place in it: no two alike),
    // and no render vertices — from a buffer far too small at first, grown until all fit.
    let welding = extract.run_with_values(&ctx, &shapes, &on_gpu.values, 16, ExtractOutput::Welding).expect("extracts");
    let welding = extract.read_back(&ctx, welding).expect("reads back");
    assert!(welding.attempts > 1, "the buffer for 16 triangles was grown");
    let sorted = |t: &[([[f32; 3]; 3], u32)]| {
        let mut k: Vec<_> = t.iter().map(|(v, g)| (*g, v.map(|p| p.map(f32::to_bits)))).collect();
        k.sort_unstable();
        k
    };
    assert_eq!(sorted(&welding.triangles), sorted(&got.triangles), "the same triangles");
    assert!(welding.vertices.is_empty() && got.keys.is_empty());
    let mut keys = welding.keys.clone();
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), welding.triangles.len(), "a key per triangle, no two alike");
}

#[test]
fn bad_jobs_are_refused_and_empty_frames_are_empty() {
    let (ctx, body, _, grids) = setup();
    let stage = FieldStage::new(&ctx).expect("pipeline");
    assert_eq!(stage.evaluate(&ctx, &grids, &[]).expect("nothing to do").values.len(), 0);
    let good = FieldJob {
        blends: None,
        origin: DVec3::ZERO,
        cell: 0.01,
        points: [4, 4, 4],
        threshold: body.threshold,
        avatar: 0,
        segments: vec![(0, glam::DQuat::IDENTITY, DVec3::ZERO)],
        form: FieldForm::Field,
        density: vistel_field::Density::Wyvill,
        near: Vec::new(),
        stretches: Vec::new(),
        creases: Vec::new(),
    };
    assert_eq!(stage.evaluate(&ctx, &grids, std::slice::from_ref(&good)).expect("evaluates").values.len(), 64);
    let cases: Vec<(FieldJob, &str)> = vec![
        (FieldJob { avatar: 3, ..good.clone() }, "avatar"),
        (FieldJob { segments: vec![(999, glam::DQuat::IDENTITY, DVec3::ZERO)], ..good.clone() }, "segment"),
        (FieldJob { points: [1, 4, 4], ..good.clone() }, "points"),
        (
            FieldJob {
                blends: Some(vistel_field::BlendGraph::new("o", body.threshold, 3, &[(0, 1)]).expect("graph")),
                ..good.clone()
            },
            "blend graph of 3 primitives",
        ),
        (FieldJob { segments: vec![(0, glam::DQuat::IDENTITY, DVec3::ZERO); 65], ..good.clone() }, "at most 64"),
        (FieldJob { cell: f64::NAN, ..good.clone() }, "finite"),
        (FieldJob { origin: DVec3::splat(f64::INFINITY), ..good.clone() }, "finite"),
        (
            FieldJob { segments: vec![(0, glam::DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0), DVec3::ZERO)], ..good.clone() },
            "rotation",
        ),
        (FieldJob { points: [100_000, 100_000, 100], ..good.clone() }, "points"),
        (FieldJob { near: vec![Zone::ball(DVec3::splat(f64::NAN), 0.1)], ..good.clone() }, "finite"),
        (
            FieldJob {
                stretches: vec![(
                    0,
                    vistel_field::AxialScale { centre: DVec3::NAN, ..vistel_field::AxialScale::IDENTITY },
                )],
                ..good.clone()
            },
            "scaling",
        ),
        (
            FieldJob {
                creases: vec![(5, 0, vistel_field::CreasePlane::new(DVec3::ZERO, DVec3::Z, 0.02, 1.0).expect("plane"))],
                ..good.clone()
            },
            "crease segment",
        ),
    ];
    for (job, says) in cases {
        let e = stage.evaluate(&ctx, &grids, &[job]).expect_err("refused");
        assert!(e.to_string().contains(says), "{e}");
    }
    // A value buffer too small for the grids is refused by the extraction.
    let extract = ExtractStage::new(&ctx).expect("pipeline");
    let values = stage.evaluate_on_gpu(&ctx, &grids, &[good]).expect("evaluates").expect("points");
    let shape = GridShape { origin: [0.0; 3], cell: 0.01, points: [5, 5, 5], color: [1.0; 4] };
    assert!(extract.run_with_values(&ctx, &[shape], &values.values, 16, ExtractOutput::Drawable).is_err());
}
