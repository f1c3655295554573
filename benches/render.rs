//! Frame timing of the meeting renderer: 2 × 640×360 stereo (side by side) with 1 and 4
//! participants, per stage (render = shadow map + both eyes, compose, read-back), p50 and
//! p99 over the frames. Participants are polygonized once (the CPU reference path), so this
//! measures rendering alone; each at the level of detail the live meeting gives it at this
//! image size (`vistel demo`'s default `--lod 8`: the largest a cell may appear, in pixels),
//! or at the finest cell with `VISTEL_LOD=off`.
//!
//! Each count is rendered four ways in the same run, taking turns frame by frame: every
//! frame drawn in full with every skin lit per pixel (the baseline: the room layer and the
//! vertex lighting off), drawn in full with the renderer's default vertex lighting of skins
//! seen small, with the room layer as well and a fixed view (a meeting watched from one
//! place), and with the room layer while the view moves a little every frame (the layer
//! never applies: what a moving viewer pays).
//!
//! Run: `cargo bench --bench render` (`VISTEL_FRAMES` frames, default 40;
//! `VISTEL_PARTICIPANTS` counts, default `1,4`; 0 renders the empty room; `VISTEL_WAYS`,
//! e.g. `0,1`, only those ways).

use std::time::Instant;
use vistel_avatar::{Body, BodyParams};
use vistel_gpu::{AdapterPreference, FrameTimings, GpuContext, RoomDraw, SceneRenderer, StereoMode};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let frames: usize = std::env::var("VISTEL_FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(40);
    let ctx = GpuContext::headless(AdapterPreference::Cpu).expect("an adapter (install mesa-vulkan-drivers)");
    println!("adapter: {}", ctx.describe());
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let (w, h) = (640, 360);
    let rig = vistel::meeting::overview_rig(w, h);
    let lod = match std::env::var("VISTEL_LOD").ok().as_deref() {
        Some("off") => None,
        Some(px) => Some(vistel::lod::parse_max_pixels(px).expect("VISTEL_LOD: pixels, or off")),
        None => Some(vistel::lod::DEFAULT_MAX_PIXELS),
    };
    println!(
        "level of detail: {}",
        lod.map_or("off (the finest cell)".to_string(), |px| format!("cells up to {px} px"))
    );
    let live = vistel::meeting::Liveliness {
        lod: lod.map(|px| vistel::lod::LodView::of_rig(&rig, w, h, px)),
        ..Default::default()
    };
    let counts: Vec<usize> = std::env::var("VISTEL_PARTICIPANTS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 4]);
    let chosen_ways: Option<Vec<usize>> =
        std::env::var("VISTEL_WAYS").ok().map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect());
    for n in counts {
        let scene = if n == 0 {
            vistel_scene::meeting_room(1)
        } else {
            vistel::meeting::meeting_at(&body, n, &[], &[], &live).expect("meeting")
        };
        // The participants' skins, replaced every frame as in a live meeting (so their
        // shadows are drawn every frame; the room's shadow map is drawn once).
        let skins: Vec<usize> =
            scene.instances.iter().filter(|i| scene.materials[i.material].name == "avatar").map(|i| i.mesh).collect();
        let replace = |r: &mut SceneRenderer| {
            for &m in &skins {
                r.set_mesh(&ctx, m, &scene.meshes[m]).expect("replaces");
            }
        };
        // (name, room layer, moving view, vertex lighting)
        let ways = [
            ("drawn in full, lit per pixel", false, false, false),
            ("drawn in full", false, false, true),
            ("room layer", true, false, true),
            ("room layer, moving view", true, true, true),
        ];
        let chosen = |j: usize| chosen_ways.as_ref().is_none_or(|w| w.contains(&j));
        let ways: Vec<_> = ways.into_iter().enumerate().filter(|&(j, _)| chosen(j)).map(|(_, w)| w).collect();
        let mut renderers: Vec<SceneRenderer> = ways
            .iter()
            .map(|&(_, layer, _, vertex_lit)| {
                let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
                r.set_room_layer(layer);
                if !vertex_lit {
                    r.set_vertex_lighting(None);
                }
                r
            })
            .collect();
        // A view a millimetre further along each frame when it moves.
        let view = |k: usize, moving: bool| {
            let mut v = rig;
            if moving {
                v.pose.position.x += 0.001 * k as f32;
            }
            v
        };
        // The ways take turns frame by frame, so a slow phase of the machine falls on all.
        let mut t: Vec<Vec<FrameTimings>> = vec![Vec::new(); ways.len()];
        let mut total: Vec<Vec<f64>> = vec![Vec::new(); ways.len()];
        let mut reused = vec![0; ways.len()];
        for k in 0..frames + 3 {
            for (j, (r, &(_, _, moving, _))) in renderers.iter_mut().zip(&ways).enumerate() {
                let start = Instant::now();
                replace(r);
                let (_, timings) = r.render(&ctx, &view(k, moving), StereoMode::SideBySide, w, h).expect("renders");
                // (The first three frames warm up.)
                if k >= 3 {
                    total[j].push(start.elapsed().as_secs_f64() * 1e3);
                    reused[j] += usize::from(timings.room == RoomDraw::LayerReused);
                    t[j].push(timings);
                }
            }
        }
        let mut baseline = f64::NAN;
        for (j, &(how, ..)) in ways.iter().enumerate() {
            let col = |f: fn(&FrameTimings) -> f64| {
                let mut v: Vec<f64> = t[j].iter().map(f).collect();
                (percentile(&mut v, 0.5), percentile(&mut v, 0.99))
            };
            let (r50, r99) = col(|t| t.render_ms);
            let (c50, c99) = col(|t| t.compose_ms);
            let (b50, b99) = col(|t| t.readback_ms);
            let (g50, g99) = col(|t| t.gpu_render_ms.unwrap_or(f64::NAN));
            let (s50, _) = col(|t| t.relit_share.unwrap_or(f64::NAN));
            let (hidden, _) = col(|t| t.hidden_triangles as f64);
            let (t50, t99) = (percentile(&mut total[j].clone(), 0.5), percentile(&mut total[j], 0.99));
            if j == 0 {
                baseline = t50;
            }
            println!(
                "{n} participant(s), {how} ({}/{frames} frames from the layer; total p50 {:.2}× as fast as the first way), {} triangles, 2×{w}×{h} sbs, {frames} frames: total p50 {t50:.1} ms p99 {t99:.1} ms | render p50 {r50:.1} p99 {r99:.1} | compose p50 {c50:.1} p99 {c99:.1} | read-back p50 {b50:.1} p99 {b99:.1} | GPU timestamps, render p50 {g50:.1} p99 {g99:.1} | relit share p50 {s50:.2} | skins' triangles the room hides p50 {hidden:.0}",
                reused[j],
                baseline / t50,
                scene.triangle_count()
            );
        }
        if n > 0 && std::env::var_os("VISTEL_QUALITY").is_some() {
            vertex_lighting_quality(&ctx, &scene, &skins);
        }
    }
}

/// What vertex lighting changes in the picture: the meeting at three image sizes (the skins'
/// edges about half, once and twice as long on screen as at 640×360), mono, each frame lit per
/// pixel against vertex-lit with the default limit and with every skin vertex-lit; the
/// difference (largest channel, levels of 255) over the pixels the participants change
/// (they and their shadows: where the room without them differs).
fn vertex_lighting_quality(ctx: &GpuContext, scene: &vistel_scene::Scene, skins: &[usize]) {
    use vistel_gpu::reference::{difference, difference_where, stats};
    for (w, h) in [(320, 180), (640, 360), (1280, 720)] {
        let rig = vistel::meeting::overview_rig(w, h);
        let frame = |limit: Option<f32>, empty: bool| {
            let mut r = SceneRenderer::new(ctx, scene).expect("uploads");
            r.set_vertex_lighting(limit);
            for &m in skins {
                let mesh = if empty { vistel_scene::Mesh::default() } else { scene.meshes[m].clone() };
                r.set_mesh(ctx, m, &mesh).expect("replaces");
            }
            let (mut images, t) = r.render(ctx, &rig, StereoMode::Mono, w, h).expect("renders");
            (images.remove(0), t.vertex_lit_draws)
        };
        let (per_pixel, _) = frame(None, false);
        let (room, _) = frame(None, true);
        let shown: Vec<bool> = difference(&room, &per_pixel).iter().map(|&d| d > 0).collect();
        let over_participants = |img: &vistel_gpu::Image| {
            let d = difference_where(&per_pixel, img, &shown);
            let (mean, p99) = stats(&d);
            (mean, p99, d.iter().copied().max().unwrap_or(0))
        };
        let limit = vistel_gpu::vertex_lit::DEFAULT_MAX_PIXELS;
        let (default, lit) = frame(Some(limit), false);
        let (all, all_lit) = frame(Some(1000.0), false);
        let (m1, p1, x1) = over_participants(&default);
        let (m2, p2, x2) = over_participants(&all);
        println!(
            "  vertex lighting at {w}×{h} ({} participant pixels): limit {limit} px — {lit} of {all_lit} skin draws vertex-lit, mean {m1:.2} p99 {p1} max {x1}; every skin vertex-lit — mean {m2:.2} p99 {p2} max {x2}",
            shown.iter().filter(|&&s| s).count()
        );
    }
}
