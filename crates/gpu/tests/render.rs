//! Headless rendering on lavapipe: reference images of the room in every stereo layout, the
//! GPU composition against its CPU reference, stereo disparity, and bad input.
//!
//! References live in `assets/reference/`. On a mismatch the test writes
//! `<name>-actual.png` and `<name>-diff.png` beside the reference. Regenerate with
//! `VISTEL_BLESS=1 cargo test -p vistel-gpu --test render` (then look at every image).

use glam::Vec3;
use std::path::PathBuf;
use vistel_gpu::compose_cpu;
use vistel_gpu::reference::{self, difference as diff, stats};
use vistel_gpu::{AdapterPreference, GpuContext, Image, SceneRenderer, StereoMode};
use vistel_scene::{CameraPose, PhysicalScreen, StereoProjection, StereoRig, meeting_room};

const W: u32 = 192;
const H: u32 = 108;

fn context() -> GpuContext {
    GpuContext::headless(AdapterPreference::Cpu).unwrap_or_else(|e| panic!("GPU tests need an adapter: {e}"))
}

fn rig() -> StereoRig {
    StereoRig {
        pose: CameraPose::look_at(Vec3::new(0.0, 1.45, 2.4), Vec3::new(0.0, 0.72, -0.4)),
        ipd: 0.063,
        projection: StereoProjection::OffAxis(PhysicalScreen::with_aspect(1.55, W as f32 / H as f32, 1.3)),
        near: 0.05,
        far: 40.0,
    }
}

fn reference_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/reference"))
}

fn check_reference(name: &str, img: &Image) {
    if let Err(e) = reference::check(&reference_dir(), name, img) {
        panic!("{e}");
    }
}

fn render(ctx: &GpuContext, r: &mut SceneRenderer, mode: StereoMode) -> Vec<Image> {
    r.render(ctx, &rig(), mode, W, H).expect("renders").0
}

#[test]
fn room_in_every_layout_matches_its_reference() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(4)).expect("uploads");
    for (mode, name) in StereoMode::ALL {
        let imgs = render(&ctx, &mut r, mode);
        if mode == StereoMode::Separate {
            assert_eq!(imgs.len(), 2);
            check_reference("room-separate-left", &imgs[0]);
            check_reference("room-separate-right", &imgs[1]);
        } else {
            assert_eq!(imgs.len(), 1);
            let (ow, oh) = mode.output_size(W, H);
            assert_eq!((imgs[0].width, imgs[0].height), (ow, oh), "{name}");
            check_reference(&format!("room-{name}"), &imgs[0]);
        }
    }
}

#[test]
fn gpu_composition_matches_the_cpu_reference() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(4)).expect("uploads");
    let eyes = render(&ctx, &mut r, StereoMode::Separate);
    // Both ways the renderer composes headless frames: the eyes copied into place (mono,
    // side by side, top-bottom) and the compose shader (every mode, as in a window).
    for by_copy in [true, false] {
        r.set_compose_by_copy(by_copy);
        for mode in [
            StereoMode::SideBySide,
            StereoMode::SideBySideHalf,
            StereoMode::TopBottom,
            StereoMode::Anaglyph,
            StereoMode::Interleaved,
        ] {
            let gpu = render(&ctx, &mut r, mode).remove(0);
            let cpu = compose_cpu::compose(mode, &eyes[0], &eyes[1]);
            assert_eq!((gpu.width, gpu.height), (cpu.width, cpu.height));
            let (mean, p99) = stats(&diff(&gpu, &cpu));
            assert!(
                mean < 0.6 && p99 <= 3,
                "{} (by copy: {by_copy}): GPU vs CPU composition mean {mean:.3}, p99 {p99}",
                mode.name()
            );
        }
    }
    // Mono draws a centre eye: the copied frame is the shader's.
    r.set_compose_by_copy(true);
    let copied = render(&ctx, &mut r, StereoMode::Mono).remove(0);
    r.set_compose_by_copy(false);
    let shaded = render(&ctx, &mut r, StereoMode::Mono).remove(0);
    let (mean, p99) = stats(&diff(&copied, &shaded));
    assert!(mean < 0.6 && p99 <= 3, "mono: copied vs composed mean {mean:.3}, p99 {p99}");
}

fn luminance(img: &Image) -> Vec<f64> {
    img.rgba.chunks(4).map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64).collect()
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt().max(1e-12)
}

#[test]
fn anaglyph_takes_red_from_the_left_eye_and_cyan_from_the_right() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(4)).expect("uploads");
    let eyes = render(&ctx, &mut r, StereoMode::Separate);
    let ana = render(&ctx, &mut r, StereoMode::Anaglyph).remove(0);
    let channel = |k: usize| ana.rgba.chunks(4).map(|p| p[k] as f64).collect::<Vec<_>>();
    let (l, rr) = (luminance(&eyes[0]), luminance(&eyes[1]));
    let (red, green, blue) = (channel(0), channel(1), channel(2));
    let (rl, rrr) = (correlation(&red, &l), correlation(&red, &rr));
    let (gl, gr) = (correlation(&green, &l), correlation(&green, &rr));
    let (bl, br) = (correlation(&blue, &l), correlation(&blue, &rr));
    eprintln!("corr red: L {rl:.3} R {rrr:.3}; green: L {gl:.3} R {gr:.3}; blue: L {bl:.3} R {br:.3}");
    assert!(rl > rrr, "red follows the left eye");
    assert!(gr > gl && br > bl, "green and blue follow the right eye");
}

/// Horizontal shift (pixels) that best aligns `b` to `a` over rows `y0..y1`.
fn best_shift(a: &Image, b: &Image, y0: u32, y1: u32) -> i32 {
    let (la, lb) = (luminance(a), luminance(b));
    let w = a.width as i32;
    (-24..=24)
        .min_by(|&s, &t| {
            let cost = |s: i32| {
                let mut sum = 0.0;
                let mut n = 0;
                for y in y0..y1 {
                    for x in 30..w - 30 {
                        let (i, j) = ((y as i32 * w + x) as usize, (y as i32 * w + x + s) as usize);
                        sum += (la[i] - lb[j]).abs();
                        n += 1;
                    }
                }
                sum / n as f64
            };
            cost(s).total_cmp(&cost(t))
        })
        .unwrap_or(0)
}

#[test]
fn eye_views_differ_by_the_expected_disparity() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(4)).expect("uploads");
    let (wide_w, wide_h) = (480, 270);
    let rig = StereoRig {
        projection: StereoProjection::OffAxis(PhysicalScreen::with_aspect(1.55, wide_w as f32 / wide_h as f32, 1.3)),
        ..rig()
    };
    let (eyes, _) = r.render(&ctx, &rig, StereoMode::Separate, wide_w, wide_h).expect("renders");
    assert_ne!(eyes[0].rgba, eyes[1].rgba, "the eyes must see different images");
    // The back wall's window sits about 4.9 m from the viewer: beyond the 1.3 m screen, so it
    // appears shifted right in the right eye by ipd (1 − D/d) on the screen.
    let Some(ndc) = rig.eye(vistel_scene::Eye::Centre, 1.0).project(Vec3::new(0.0, 1.55, -2.5)) else {
        panic!("window in view")
    };
    let row = ((0.5 - 0.5 * ndc.y) * wide_h as f32) as u32;
    let d = 2.4 + 2.5;
    let expected_m = 0.063 * (1.0 - 1.3 / d);
    let expected_px = expected_m / 1.55 * wide_w as f32;
    let measured = best_shift(&eyes[0], &eyes[1], row.saturating_sub(12), (row + 12).min(wide_h));
    eprintln!("window disparity: expected {expected_px:.2} px, measured {measured} px");
    assert!((measured as f32 - expected_px).abs() <= 1.5, "disparity {measured} px vs expected {expected_px:.2}");
}

#[test]
fn bad_sizes_and_modes_are_refused() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(2)).expect("uploads");
    assert!(r.render(&ctx, &rig(), StereoMode::Mono, 0, 10).is_err());
    let max = ctx.device.limits().max_texture_dimension_2d;
    let e = r.render(&ctx, &rig(), StereoMode::SideBySide, max, 16).unwrap_err();
    assert!(e.to_string().contains("outside"), "{e}");
    assert!("3d".parse::<StereoMode>().unwrap_err().contains("anaglyph"));
    for (m, n) in StereoMode::ALL {
        assert_eq!(n.parse::<StereoMode>(), Ok(m));
    }
}

#[test]
fn frame_timings_come_from_the_gpu_where_it_can_tell() {
    let ctx = context();
    let mut r = SceneRenderer::new(&ctx, &meeting_room(4)).expect("uploads");
    let (_, t) = r.render(&ctx, &rig(), StereoMode::SideBySide, W, H).expect("renders");
    assert!(t.render_ms > 0.0 && t.compose_ms > 0.0);
    if ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
        let g = t.gpu_render_ms.expect("timestamps are supported");
        assert!(g > 0.0 && g < 10.0 * t.render_ms + 50.0, "GPU {g} ms vs CPU {} ms", t.render_ms);
    } else {
        assert!(t.gpu_render_ms.is_none());
    }
}

/// The room with one extra mesh on the table: `big` a tall ellipsoid, else a small box.
fn room_with_prop(big: bool) -> vistel_scene::Scene {
    use vistel_scene::{Material, MeshBuilder};
    let mut scene = meeting_room(2);
    let mut b = MeshBuilder::new();
    if big {
        b.ellipsoid(Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.15, 0.3, 0.15), 24, 32, glam::Vec4::new(0.9, 0.2, 0.1, 1.0));
    } else {
        b.cuboid(Vec3::new(0.3, 0.8, 0.0), Vec3::splat(0.1), glam::Quat::IDENTITY, glam::Vec4::ONE);
    }
    let mesh = scene.add_mesh(b.finish());
    let material = scene.add_material(Material::matte("prop", Vec3::ONE));
    scene.place(mesh, material, glam::Mat4::IDENTITY);
    scene
}

#[test]
fn replacing_a_mesh_renders_like_a_scene_built_with_it() {
    let ctx = context();
    let (small, big) = (room_with_prop(false), room_with_prop(true));
    let prop = small.meshes.len() - 1;
    let mut r = SceneRenderer::new(&ctx, &small).expect("uploads");
    // A replaced mesh seen small may be vertex-lit (see the test below); a scene built
    // with it never is.
    r.set_vertex_lighting(None);
    let before = render(&ctx, &mut r, StereoMode::Mono);
    // Grows the buffers (the ellipsoid has more vertices than the box) ...
    r.set_mesh(&ctx, prop, &big.meshes[prop]).expect("replaces");
    let grown = render(&ctx, &mut r, StereoMode::Mono);
    let mut fresh = SceneRenderer::new(&ctx, &big).expect("uploads");
    let expected = render(&ctx, &mut fresh, StereoMode::Mono);
    assert_ne!(before[0].rgba, expected[0].rgba, "the two props must look different");
    assert_eq!(grown[0].rgba, expected[0].rgba, "grown in place");
    // ... and writes the smaller one into them in place.
    r.set_mesh(&ctx, prop, &small.meshes[prop]).expect("replaces");
    let shrunk = render(&ctx, &mut r, StereoMode::Mono);
    assert_eq!(shrunk[0].rgba, before[0].rgba, "rewritten in place");
    // Bad replacements are refused.
    let mut broken = small.meshes[prop].clone();
    broken.indices.push(broken.vertices.len() as u32);
    assert!(r.set_mesh(&ctx, prop, &broken).is_err(), "index out of range");
    broken.indices.pop();
    broken.indices.pop();
    assert!(r.set_mesh(&ctx, prop, &broken).is_err(), "not whole triangles");
    assert!(r.set_mesh(&ctx, small.meshes.len(), &small.meshes[prop]).is_err(), "no such mesh");
}

/// A replaced mesh whose triangles appear a few pixels long is drawn with its colour computed
/// at the vertices: the same picture as per-pixel lighting within a few levels where it
/// shows (its lit, shadowed and highlighted sides), and exactly per-pixel lighting when the
/// triangles appear longer than the limit or the limit is off.
#[test]
fn vertex_lighting_matches_per_pixel_lighting_where_triangles_are_small() {
    let ctx = context();
    let scene = room_with_prop(true);
    let prop = scene.meshes.len() - 1;
    let frame = |max_px: Option<f32>| {
        let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
        r.set_mesh(&ctx, prop, &scene.meshes[prop]).expect("replaces");
        r.set_vertex_lighting(max_px);
        render(&ctx, &mut r, StereoMode::SideBySide).remove(0)
    };
    let per_pixel = frame(None);
    let vertex_lit = frame(Some(vistel_gpu::vertex_lit::DEFAULT_MAX_PIXELS));
    // The ellipsoid (24 × 32 facets, 0.6 m tall) has 2–3 cm edges: about 1.5 px here.
    assert_ne!(per_pixel.rgba, vertex_lit.rgba, "the prop must be vertex-lit");
    assert_eq!(frame(Some(0.5)).rgba, per_pixel.rgba, "edges longer than the limit: per pixel");
    // Compared where the prop shows (it and its shadow: where the room alone differs).
    let mut room = SceneRenderer::new(&ctx, &meeting_room(2)).expect("uploads");
    let plain = render(&ctx, &mut room, StereoMode::SideBySide).remove(0);
    let shown: Vec<bool> = diff(&plain, &per_pixel).iter().map(|&d| d > 0).collect();
    let prop_diff = reference::difference_where(&per_pixel, &vertex_lit, &shown);
    assert!(prop_diff.len() > 500, "the prop covers {} pixels", prop_diff.len());
    let (mean, p99) = stats(&prop_diff);
    assert!(mean < 1.5 && p99 < 12, "vertex-lit against per-pixel over the prop: mean {mean:.2}, p99 {p99}");
    // Nothing outside the prop changes.
    let outside = diff(&per_pixel, &vertex_lit).into_iter().zip(&shown).filter(|&(d, &s)| !s && d > 0).count();
    assert_eq!(outside, 0, "pixels changed away from the prop");
}

/// Back faces are culled, except for double-sided materials: a quad turned away from the
/// camera disappears unless its material is double-sided; turned towards it, it shows
/// either way.
#[test]
fn back_faces_are_culled_unless_the_material_is_double_sided() {
    use vistel_scene::{Material, MeshBuilder};
    let ctx = context();
    let room = meeting_room(2);
    let plain = render(&ctx, &mut SceneRenderer::new(&ctx, &room).expect("uploads"), StereoMode::Mono);
    let with_quad = |towards_camera: bool, double_sided: bool| {
        let mut scene = meeting_room(2);
        let (l, r) = (Vec3::new(-0.3, 1.0, 0.8), Vec3::new(0.3, 1.0, 0.8));
        let up = Vec3::Y * 0.4;
        let mut b = MeshBuilder::new();
        // Counter-clockwise seen from +Z (the camera's side) when turned towards it.
        if towards_camera {
            b.quad(l, r, r + up, l + up, glam::Vec4::ONE, glam::Vec2::ONE);
        } else {
            b.quad(r, l, l + up, r + up, glam::Vec4::ONE, glam::Vec2::ONE);
        }
        let mesh = scene.add_mesh(b.finish());
        let material =
            scene.add_material(Material { double_sided, ..Material::matte("quad", Vec3::new(0.9, 0.1, 0.1)) });
        scene.place(mesh, material, glam::Mat4::IDENTITY);
        render(&ctx, &mut SceneRenderer::new(&ctx, &scene).expect("uploads"), StereoMode::Mono)
    };
    let differs = |a: &[Image]| a[0].rgba != plain[0].rgba;
    assert!(!differs(&with_quad(false, false)), "a one-sided quad seen from behind is culled");
    assert!(differs(&with_quad(false, true)), "a double-sided one is drawn from behind");
    assert!(differs(&with_quad(true, false)), "a one-sided quad seen from the front is drawn");
    assert!(differs(&with_quad(true, true)));
}

/// The room layer (the static scene kept while the view stays put): frames drawn from it
/// are the frames drawn directly, as a participant moves and its shadow moves over the
/// room, for both eyes; a changed view draws directly and builds the layer again.
#[test]
fn the_room_layer_gives_the_directly_drawn_frame() {
    use vistel_gpu::RoomDraw;
    let ctx = context();
    let scene = room_with_prop(true);
    let prop = scene.meshes.len() - 1;
    // The ellipsoid at x, lifted by y: its shadow falls on the table, then the floor.
    let at = |x: f32, y: f32| {
        let mut m = scene.meshes[prop].clone();
        for v in &mut m.vertices {
            v.position[0] += x;
            v.position[1] += y;
        }
        m
    };
    let mut kept = SceneRenderer::new(&ctx, &scene).expect("uploads");
    let mut direct = SceneRenderer::new(&ctx, &scene).expect("uploads");
    direct.set_room_layer(false);
    let mode = StereoMode::SideBySide;
    let frame = |kept: &mut SceneRenderer, direct: &mut SceneRenderer, rig: &StereoRig, mesh: vistel_scene::Mesh| {
        kept.set_mesh(&ctx, prop, &mesh).expect("replaces");
        direct.set_mesh(&ctx, prop, &mesh).expect("replaces");
        let (a, t) = kept.render(&ctx, rig, mode, W, H).expect("renders");
        let (b, u) = direct.render(&ctx, rig, mode, W, H).expect("renders");
        assert_eq!(u.room, RoomDraw::Direct);
        let d = diff(&a[0], &b[0]);
        let (off, max) = (d.iter().filter(|&&v| v > 0).count(), d.iter().copied().max().unwrap_or(0));
        assert!(
            off <= d.len() / 1000 && max <= 2,
            "{:?}: {off} pixels off, by up to {max}, from the direct frame",
            t.room
        );
        (a.into_iter().next().expect("one image"), t.room)
    };
    let positions = [(0.0, 0.0), (0.0, 0.0), (0.25, 0.0), (-0.4, 0.1), (0.9, -0.3), (0.9, -0.3)];
    let mut images = Vec::new();
    let mut draws = Vec::new();
    for (x, y) in positions {
        let (img, how) = frame(&mut kept, &mut direct, &rig(), at(x, y));
        images.push(img);
        draws.push(how);
    }
    use RoomDraw::{Direct, LayerBuilt, LayerReused};
    assert_eq!(draws, [Direct, LayerBuilt, LayerReused, LayerReused, LayerReused, LayerReused]);
    // The frames differ beyond the prop itself: its shadow moved over the room.
    let changed = |a: &Image, b: &Image| diff(a, b).iter().filter(|&&v| v > 8).count();
    assert!(changed(&images[1], &images[2]) > 200, "{}", changed(&images[1], &images[2]));
    assert!(changed(&images[3], &images[4]) > 200, "{}", changed(&images[3], &images[4]));
    // A moved camera draws directly, then keeps the room for the new view.
    let mut moved = rig();
    moved.pose = CameraPose::look_at(Vec3::new(0.6, 1.6, 2.2), Vec3::new(0.0, 0.7, -0.2));
    let mut how = Vec::new();
    for (x, y) in [(0.1, 0.0), (0.2, 0.0), (0.3, 0.05)] {
        how.push(frame(&mut kept, &mut direct, &moved, at(x, y)).1);
    }
    assert_eq!(how, [Direct, LayerBuilt, LayerReused]);
    // A participant whose shadows may fall over most of the image: drawing the room again
    // there would cost more than drawing it, so those frames are drawn directly; the layer
    // is used again once the region is small.
    // (A blob 9 m across over the room: its shadow falls on all of it.)
    let mut big = at(0.0, 0.0);
    for v in &mut big.vertices {
        v.position = (Vec3::from_array(v.position) * Vec3::new(30.0, 1.0, 30.0) + Vec3::Y * 2.5).to_array();
    }
    let mut how = Vec::new();
    for mesh in [big.clone(), big, at(0.3, 0.05)] {
        how.push(frame(&mut kept, &mut direct, &moved, mesh).1);
    }
    assert_eq!(how, [Direct, Direct, LayerReused]);
    // Another layout (one eye instead of two) is another view.
    let (_, t) = kept.render(&ctx, &moved, StereoMode::Mono, W, H).expect("renders");
    assert_eq!(t.room, Direct);
}

/// A surface turned away from the key light gets no highlight from it: a black quad facing
/// the camera, lit from just behind its plane (the half vector between the light and the
/// eye still faces its normal, and nothing shadows it), stays black — only the specular
/// term could light it, and Blinn–Phong has none where `n · l ≤ 0`.
#[test]
fn no_highlight_on_a_side_turned_away_from_the_light() {
    use vistel_scene::{Lighting, Material, MeshBuilder};
    let ctx = context();
    let mut scene = vistel_scene::Scene {
        lighting: Lighting {
            key_direction: Vec3::new(0.95, 0.25, -0.06).normalize(),
            fill_color: Vec3::ZERO,
            sky_ambient: Vec3::ZERO,
            ground_ambient: Vec3::ZERO,
            ..Lighting::default()
        },
        ..Default::default()
    };
    let (l, r) = (Vec3::new(-1.5, 0.0, 0.5), Vec3::new(1.5, 0.0, 0.5));
    let up = Vec3::Y * 2.0;
    let mut b = MeshBuilder::new();
    b.quad(l, r, r + up, l + up, glam::Vec4::ONE, glam::Vec2::ONE);
    let mesh = scene.add_mesh(b.finish());
    // Rough: a broad highlight, the one a missing n · l test would show.
    let material = scene.add_material(Material { roughness: 0.8, ..Material::matte("black quad", Vec3::ZERO) });
    scene.place(mesh, material, glam::Mat4::IDENTITY);
    let img = &render(&ctx, &mut SceneRenderer::new(&ctx, &scene).expect("uploads"), StereoMode::Mono)[0];
    // The quad covers the middle of the view.
    let mut brightest = 0u8;
    for y in H / 4..3 * H / 4 {
        for x in W / 4..3 * W / 4 {
            let i = 4 * (y * W + x) as usize;
            brightest = brightest.max(img.rgba[i..i + 3].iter().copied().max().unwrap_or(0));
        }
    }
    assert!(brightest <= 1, "a highlight of {brightest}/255 on the side away from the light");
}
