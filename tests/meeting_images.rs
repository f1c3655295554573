//! End-to-end image tests of the meeting: four seated participants in the room and an elbow
//! close-up, rendered headless on lavapipe through the whole pipeline (pose → posed body →
//! CPU polygonizer → renderer), compared with committed references in `assets/reference/`
//! (tolerance: mean ≤ 1.5 and 99th percentile ≤ 16 of 255 per pixel). On a mismatch,
//! `<name>-actual.png` and `<name>-diff.png` are written beside the reference;
//! `VISTEL_BLESS=1 cargo test --test meeting_images` regenerates them.

use glam::Vec3;
use std::path::PathBuf;
use vistel::meeting::{add_participant, meeting};
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_gpu::{AdapterPreference, GpuContext, Image, SceneRenderer, StereoMode};
use vistel_humanoid::{Bone, Motion};
use vistel_scene::{CameraPose, Lighting, Material, Scene, StereoProjection, StereoRig};

fn context() -> GpuContext {
    GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"))
}

fn reference_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/reference"))
}

fn check_reference(name: &str, img: &Image) {
    if let Err(e) = vistel_gpu::reference::check(&reference_dir(), name, img) {
        panic!("{e}");
    }
}

#[test]
fn four_participants_in_the_room() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let scene = meeting(&body, 4, &[], &[]).expect("builds the meeting");
    // The room (3 k triangles) and four skins of about 10.5 k each (polygonized, short edges
    // collapsed for drawing).
    assert!(scene.triangle_count() > 40_000, "{} triangles", scene.triangle_count());
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
    let (w, h) = (256, 144);
    let rig = vistel::meeting::overview_rig(w, h);
    let (img, _) = r.render(&ctx, &rig, StereoMode::Mono, w, h).expect("renders");
    check_reference("meeting-four", &img[0]);
}

/// The room layer with a live meeting: four seated participants, their skins replaced every
/// frame as they move (vertex-lit, as in the live meeting), and the room's triangles their
/// shadows can reach (floor, rug, table, chairs) drawn again, the skins' triangles the room
/// hides left out — each frame byte for byte the directly drawn one, feet on the rug and
/// thighs on the chairs included.
#[test]
fn the_room_layer_draws_a_live_meeting_as_drawn_directly() {
    use vistel_gpu::RoomDraw;
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let at = |t: f32| {
        let live = vistel::meeting::Liveliness { time: Some(t), ..Default::default() };
        vistel::meeting::meeting_at(&body, 4, &[], &[], &live).expect("builds the meeting")
    };
    let scenes: Vec<Scene> = [0.0, 0.7, 1.4, 2.1].into_iter().map(at).collect();
    let skins: Vec<usize> = scenes[0]
        .instances
        .iter()
        .filter(|i| scenes[0].materials[i.material].name == "avatar")
        .map(|i| i.mesh)
        .collect();
    // (Each participant: the skin and two eyes.)
    assert_eq!(skins.len(), 12);
    let ctx = context();
    let mut kept = SceneRenderer::new(&ctx, &scenes[0]).expect("uploads");
    let mut direct = SceneRenderer::new(&ctx, &scenes[0]).expect("uploads");
    direct.set_room_layer(false);
    let (w, h) = (320, 180);
    let rig = vistel::meeting::overview_rig(w, h);
    let (mut how, mut shares, mut hidden) = (Vec::new(), Vec::new(), Vec::new());
    for scene in scenes.iter().chain(scenes.iter().rev()) {
        for r in [&mut kept, &mut direct] {
            for &m in &skins {
                r.set_mesh(&ctx, m, &scene.meshes[m]).expect("replaces");
            }
        }
        let (a, t) = kept.render(&ctx, &rig, StereoMode::SideBySide, w, h).expect("renders");
        let (b, _) = direct.render(&ctx, &rig, StereoMode::SideBySide, w, h).expect("renders");
        assert!(t.vertex_lit_draws >= 4, "{} draws vertex-lit", t.vertex_lit_draws);
        let d = vistel_gpu::reference::difference(&a[0], &b[0]);
        let (off, max) = (d.iter().filter(|&&v| v > 0).count(), d.iter().copied().max().unwrap_or(0));
        assert!(off == 0, "{:?}: {off} pixels off, by up to {max}", t.room);
        how.push(t.room);
        shares.push(t.relit_share.unwrap_or(f64::NAN));
        hidden.push(t.hidden_triangles);
    }
    // The first frame keeps the view, the second builds the layer, the rest reuse it — and
    // draw again less of it once its depths tell what the room hides (the building frame
    // does not know them yet).
    assert_eq!(how[..2], [RoomDraw::Direct, RoomDraw::LayerBuilt]);
    assert!(how[2..].iter().all(|&r| r == RoomDraw::LayerReused), "{how:?}");
    assert!(shares[2..].iter().all(|&s| s < shares[1] && s < 0.55), "relit shares {shares:?}");
    // ... and leave out the participants' triangles the room hides (behind the chairs' backs
    // and the table): thousands of the skins' triangles, the frames still the same.
    assert!(hidden[..2].iter().all(|&n| n == 0) && hidden[2..].iter().all(|&n| n > 1000), "hidden {hidden:?}");
}

#[test]
fn elbow_close_up() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 120.0).expect("range");
    pose.set_motion(Bone::LeftUpperArm, Motion::Abduction, 90.0).expect("range");
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let mut scene = Scene { lighting: Lighting::default(), ..Default::default() };
    let m = scene.add_material(Material { roughness: 0.7, ..Material::matte("avatar", Vec3::ONE) });
    add_participant(&mut scene, &posed, m);
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
    r.set_clear_color(Vec3::new(0.55, 0.6, 0.68));
    // Looking at the left elbow (at x ≈ 0.46, y ≈ 1.42) from the front and a little above.
    let elbow = Vec3::new(0.46, 1.42, 0.0);
    let rig = StereoRig {
        pose: CameraPose::look_at(elbow + Vec3::new(0.05, 0.12, 0.55), elbow + Vec3::new(0.0, 0.0, 0.08)),
        ipd: 0.0,
        projection: StereoProjection::Parallel { fov_y: 35f32.to_radians() },
        near: 0.02,
        far: 10.0,
    };
    let (img, _) = r.render(&ctx, &rig, StereoMode::Mono, 192, 144).expect("renders");
    check_reference("elbow-close-up", &img[0]);
}

#[test]
fn the_kenney_room_from_shared_gltf_pieces() {
    let layout = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/room/kenney.json"));
    assert!(
        std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/assets/room/wall.glb")).exists(),
        "../shared/assets/room is missing: this test reads the shared Kenney pieces"
    );
    let scene = vistel_scene::load_room(layout).expect("assembles");
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
    let (w, h) = (256, 144);
    let rig = vistel::meeting::overview_rig(w, h);
    let (img, _) = r.render(&ctx, &rig, StereoMode::Mono, w, h).expect("renders");
    check_reference("kenney-room", &img[0]);
}
