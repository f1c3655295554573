//! Frame timing of the meeting renderer: 2 × 640×360 stereo (side by side) with 1 and 4
//! participants, per stage (render = shadow map + both eyes, compose, read-back), p50 and
//! p99 over the frames. Participants are polygonized once (the CPU reference path), so this
//! measures rendering alone.
//!
//! Run: `cargo bench --bench render` (`VISTEL_FRAMES` frames, default 40;
//! `VISTEL_PARTICIPANTS` counts, default `1,4`; 0 renders the empty room).

use std::time::Instant;
use vistel_avatar::{Body, BodyParams};
use vistel_gpu::{AdapterPreference, FrameTimings, GpuContext, SceneRenderer, StereoMode};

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
    let counts: Vec<usize> = std::env::var("VISTEL_PARTICIPANTS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 4]);
    for n in counts {
        let scene = if n == 0 {
            vistel_scene::meeting_room(1)
        } else {
            vistel::meeting::meeting(&body, n, &[], &[]).expect("meeting")
        };
        let mut r = SceneRenderer::new(&ctx, &scene).expect("uploads");
        // The participants' skins, replaced every frame as in a live meeting (so their
        // shadows are drawn every frame; the room's shadow map is drawn once).
        let skins: Vec<usize> =
            scene.instances.iter().filter(|i| scene.materials[i.material].name == "avatar").map(|i| i.mesh).collect();
        let replace = |r: &mut SceneRenderer| {
            for &m in &skins {
                r.set_mesh(&ctx, m, &scene.meshes[m]).expect("replaces");
            }
        };
        // Warm-up.
        for _ in 0..3 {
            replace(&mut r);
            r.render(&ctx, &rig, StereoMode::SideBySide, w, h).expect("renders");
        }
        let mut t: Vec<FrameTimings> = Vec::new();
        let mut total = Vec::new();
        for _ in 0..frames {
            let start = Instant::now();
            replace(&mut r);
            let (_, timings) = r.render(&ctx, &rig, StereoMode::SideBySide, w, h).expect("renders");
            total.push(start.elapsed().as_secs_f64() * 1e3);
            t.push(timings);
        }
        let col = |f: fn(&FrameTimings) -> f64| {
            let mut v: Vec<f64> = t.iter().map(f).collect();
            (percentile(&mut v, 0.5), percentile(&mut v, 0.99))
        };
        let (r50, r99) = col(|t| t.render_ms);
        let (c50, c99) = col(|t| t.compose_ms);
        let (b50, b99) = col(|t| t.readback_ms);
        let (g50, g99) = col(|t| t.gpu_render_ms.unwrap_or(f64::NAN));
        let (t50, t99) = (percentile(&mut total.clone(), 0.5), percentile(&mut total, 0.99));
        println!(
            "{n} participant(s), {} triangles, 2×{w}×{h} sbs, {frames} frames: total p50 {t50:.1} ms p99 {t99:.1} ms | render p50 {r50:.1} p99 {r99:.1} | compose p50 {c50:.1} p99 {c99:.1} | read-back p50 {b50:.1} p99 {b99:.1} | GPU timestamps, render p50 {g50:.1} p99 {g99:.1}",
            scene.triangle_count()
        );
    }
}
