//! The rasterized, polygonized avatar against the ray-traced exact implicit surface, same
//! pose, camera and lighting: silhouette IoU ≥ 0.98 and a bounded mean colour difference.
//! On failure both images and their difference are written to `target/raster-vs-raytrace/`.

use glam::{Mat4, Vec3};
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_gpu::{AdapterPreference, GpuContext, SceneRenderer, StereoMode};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::polygonize_body;
use vistel_scene::{CameraPose, Eye, Lighting, Material, Mesh, Scene, StereoProjection, StereoRig, Vertex};

const W: u32 = 160;
const H: u32 = 200;
const ROUGHNESS: f32 = 0.7;

fn posed() -> PosedBody {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 110.0).expect("range");
    pose.set_motion(Bone::LeftUpperArm, Motion::Abduction, 50.0).expect("range");
    pose.set_motion(Bone::RightUpperArm, Motion::Abduction, 30.0).expect("range");
    pose.set_motion(Bone::Head, Motion::Twist, 20.0).expect("range");
    PosedBody::new(&body, &pose).expect("poses")
}

fn scene_of(body: &PosedBody, cell: f64) -> Scene {
    let mut s = Scene { lighting: Lighting::default(), ..Default::default() };
    let m = s.add_material(Material { roughness: ROUGHNESS, ..Material::matte("avatar", Vec3::ONE) });
    for o in polygonize_body(body, cell) {
        let vertices = o
            .mesh
            .positions
            .iter()
            .zip(&o.normals)
            .zip(&o.colors)
            .map(|((p, n), c)| Vertex {
                position: p.as_vec3().to_array(),
                normal: n.as_vec3().to_array(),
                uv: [0.0; 2],
                color: c.as_vec4().to_array(),
            })
            .collect();
        let mesh = s.add_mesh(Mesh { vertices, indices: o.mesh.triangles.iter().flatten().copied().collect() });
        s.place(mesh, m, Mat4::IDENTITY);
    }
    s
}

fn save(path: &std::path::Path, w: u32, h: u32, rgba: &[u8]) {
    let _ = std::fs::create_dir_all(path.parent().expect("has a parent"));
    image::save_buffer(path, rgba, w, h, image::ColorType::Rgba8).expect("writes");
}

#[test]
fn rasterized_avatar_matches_the_ray_traced_implicit_surface() {
    let body = posed();
    let rig = StereoRig {
        pose: CameraPose::look_at(Vec3::new(0.35, 1.45, 1.9), Vec3::new(0.15, 1.2, 0.0)),
        ipd: 0.0,
        projection: StereoProjection::Parallel { fov_y: 38f32.to_radians() },
        near: 0.05,
        far: 20.0,
    };
    let eye = rig.eye(Eye::Centre, W as f32 / H as f32);
    let background = Vec3::new(1.0, 0.0, 1.0);
    let traced = vistel_raytrace::trace(&body, &eye, W, H, &Lighting::default(), ROUGHNESS as f64, background);

    let ctx = GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"));
    let mut r = SceneRenderer::new(&ctx, &scene_of(&body, 0.01)).expect("uploads");
    r.set_clear_color(background);
    let (imgs, _) = r.render(&ctx, &rig, StereoMode::Mono, W, H).expect("renders");
    let raster = &imgs[0];
    let raster_mask: Vec<bool> = raster.rgba.chunks(4).map(|p| !(p[0] > 200 && p[1] < 60 && p[2] > 200)).collect();

    let inter = raster_mask.iter().zip(&traced.mask).filter(|(a, b)| **a && **b).count();
    let union = raster_mask.iter().zip(&traced.mask).filter(|(a, b)| **a || **b).count();
    let iou = inter as f64 / union.max(1) as f64;
    let (mut sum, mut n) = (0.0, 0);
    let mut diff = vec![0u8; raster.rgba.len()];
    for (i, (a, b)) in raster.rgba.chunks(4).zip(traced.rgba.chunks(4)).enumerate() {
        let d = (0..3).map(|k| a[k].abs_diff(b[k]) as f64).sum::<f64>() / 3.0;
        diff[i * 4] = (d * 4.0).min(255.0) as u8;
        diff[i * 4 + 3] = 255;
        if raster_mask[i] && traced.mask[i] {
            sum += d;
            n += 1;
        }
    }
    let mean = sum / n.max(1) as f64;
    eprintln!("silhouette IoU {iou:.4} over {union} pixels; mean colour difference {mean:.2}/255 on {n} shared pixels");
    let ok = iou >= 0.98 && mean <= 12.0;
    if !ok || std::env::var_os("VISTEL_KEEP_IMAGES").is_some() {
        let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("raster-vs-raytrace");
        save(&dir.join("raster-actual.png"), W, H, &raster.rgba);
        save(&dir.join("raytrace-actual.png"), W, H, &traced.rgba);
        save(&dir.join("raster-raytrace-diff.png"), W, H, &diff);
        eprintln!("images in {}", dir.display());
    }
    assert!(iou >= 0.98, "silhouette IoU {iou:.4} < 0.98");
    assert!(mean <= 12.0, "mean colour difference {mean:.2} > 12");
}
