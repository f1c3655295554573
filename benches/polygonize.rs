//! Per-frame polygonization of a meeting's avatars (1, 4 and 16, seated, each with its own
//! gestures) at the meeting's 2 cm cells, three ways in the same run:
//!
//! - `gpu`: the paper's polygonization with every avatar's region grids evaluated from the
//!   baked joint grids and extracted on the GPU in one batch per attempt
//!   (`polygonize_regions_batch` + `GpuSurfaces`; lavapipe here), cutting and zippering on
//!   the CPU;
//! - `cpu`: the same on the CPU (baked field, Newton-refined vertices; `CpuSurfaces`), avatars
//!   side by side;
//! - `naive`: each whole body on one grid at the same cell size (`polygonize_one_grid`,
//!   exact field), avatars in parallel;
//! - `gpu_drawn`, `cpu_drawn`, `naive_drawn`: the same three made to be drawn as the meeting
//!   draws them — marching cubes (`GpuSurfaces::drawn`, `DrawnSurfaces`,
//!   `polygonize_one_grid_for_display`), the skins' short edges collapsed and their vertices
//!   shaded after (`polygonize_regions_batch_for_display`).
//!
//! After the timings it prints, per avatar count and method, the cells (and the grid points
//! where the field was sampled), the triangles produced and (GPU) the bytes moved per frame.
//!
//! Run: `cargo bench --bench polygonize`.

use criterion::{Criterion, criterion_group, criterion_main};
use rayon::prelude::*;
use std::hint::black_box;
use vistel::meeting::{PARTICIPANT_CELL, seated_pose};
use vistel_avatar::{BakedBody, Body, BodyParams, Gestures, GridSettings, PosedBody};
use vistel_gpu::field_grid::ResidentGrids;
use vistel_gpu::polygonize::GpuSurfaces;
use vistel_polygonize::{
    BatchItem, CpuSurfaces, DrawnSurfaces, Layout, Polygonized, RegionSurfaces, polygonize_one_grid,
    polygonize_one_grid_for_display, polygonize_regions_batch, polygonize_regions_batch_for_display,
    simplify::DEFAULT_SHARE,
};

fn bench(c: &mut Criterion) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let ctx = vistel_gpu::GpuContext::headless(vistel_gpu::AdapterPreference::HighPerformance).ok();
    let resident = ctx.as_ref().map(|ctx| ResidentGrids::new(ctx, &[&baked]).expect("uploads"));
    let gpu = match (&ctx, &resident) {
        (Some(ctx), Some(r)) => Some(GpuSurfaces::new(ctx, &[&body], r).expect("pipelines")),
        _ => None,
    };
    let gpu_drawn = match (&ctx, &resident) {
        (Some(ctx), Some(r)) => Some(GpuSurfaces::drawn(ctx, &[&body], r, DEFAULT_SHARE).expect("pipelines")),
        _ => None,
    };
    let cpu_drawn = DrawnSurfaces { share: DEFAULT_SHARE };
    match &ctx {
        Some(ctx) => eprintln!("GPU path on {}", ctx.describe()),
        None => eprintln!("no GPU adapter: the GPU path is not measured"),
    }
    let mut report = Vec::new();
    for n in [1usize, 4, 16] {
        let room = vistel_scene::meeting_room(n);
        let posed: Vec<(PosedBody, PosedBody)> = room
            .seats
            .iter()
            .take(n)
            .enumerate()
            .map(|(k, seat)| {
                let seated = seated_pose(&body, seat, k, &[]).expect("seated");
                let pose = Gestures::new(k as u32 + 1).apply(&seated, 1.0 + 0.37 * k as f32);
                (
                    PosedBody::with_grids(&body, &baked, &pose).expect("poses"),
                    PosedBody::new(&body, &pose).expect("poses"),
                )
            })
            .collect();
        let items: Vec<BatchItem> =
            posed.iter().map(|(p, _)| BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 }).collect();
        let mut g = c.benchmark_group(format!("polygonize_meeting_{n}"));
        g.sample_size(10);
        if let Some(gpu) = &gpu {
            g.bench_function("gpu", |b| b.iter(|| black_box(polygonize_regions_batch(&items, gpu))));
        }
        g.bench_function("cpu", |b| b.iter(|| black_box(polygonize_regions_batch(&items, &CpuSurfaces))));
        g.bench_function("naive", |b| {
            b.iter(|| {
                black_box(posed.par_iter().map(|(_, p)| polygonize_one_grid(p, PARTICIPANT_CELL)).collect::<Vec<_>>())
            })
        });
        if let Some(gpu) = &gpu_drawn {
            g.bench_function("gpu_drawn", |b| {
                b.iter(|| black_box(polygonize_regions_batch_for_display(&items, gpu, DEFAULT_SHARE)))
            });
        }
        g.bench_function("cpu_drawn", |b| {
            b.iter(|| black_box(polygonize_regions_batch_for_display(&items, &cpu_drawn, DEFAULT_SHARE)))
        });
        g.bench_function("naive_drawn", |b| {
            b.iter(|| {
                black_box(
                    posed
                        .par_iter()
                        .map(|(_, p)| polygonize_one_grid_for_display(p, PARTICIPANT_CELL, DEFAULT_SHARE))
                        .collect::<Vec<_>>(),
                )
            })
        });
        g.finish();
        // What one frame does, per method.
        let sum = |r: &[Polygonized]| {
            (
                r.iter().map(|p| p.cells).sum::<usize>(),
                r.iter().map(|p| p.retained_triangles + p.generated_triangles).sum::<usize>(),
                r.iter().map(|p| p.unmatched_loops).sum::<usize>(),
                r.iter().map(|p| p.points_sampled).sum::<usize>(),
            )
        };
        let cpu: Vec<Polygonized> = polygonize_regions_batch(&items, &CpuSurfaces);
        let (cells, triangles, open, points) = sum(&cpu);
        report.push(format!(
            "{n:>2} avatars, cpu: cells {cells} ({points} points sampled), triangles {triangles}, open seams {open}"
        ));
        let drawn: Vec<Polygonized> = polygonize_regions_batch_for_display(&items, &cpu_drawn, DEFAULT_SHARE);
        let (cells, triangles, open, points) = sum(&drawn);
        report.push(format!(
            "{n:>2} avatars, cpu_drawn: cells {cells} ({points} points sampled), triangles {triangles}, open seams {open}"
        ));
        for (name, gpu) in [("gpu", &gpu), ("gpu_drawn", &gpu_drawn)] {
            let Some(gpu) = gpu else { continue };
            let before = gpu.stats();
            let r = match gpu.display_share() {
                Some(share) => polygonize_regions_batch_for_display(&items, gpu, share),
                None => polygonize_regions_batch(&items, gpu),
            };
            let after = gpu.stats();
            let batches = (after.batches - before.batches).max(1) as u64;
            let (cells, triangles, open, _) = sum(&r);
            report.push(format!(
                "{n:>2} avatars, {name}: cells {cells}, triangles {triangles}, open seams {open}; per frame {} GPU \
                 batches, {} grid points, {} triangles extracted, {} bytes up, {} bytes down, {} texel bytes \
                 resident, {:.1} ms GPU",
                batches,
                after.points - before.points,
                after.triangles - before.triangles,
                after.bytes_up - before.bytes_up,
                after.bytes_down - before.bytes_down,
                resident.as_ref().map_or(0, |r| r.bytes()),
                (after.gpu_time - before.gpu_time).as_secs_f64() * 1e3
            ));
        }
        for (name, drawn) in [("naive", false), ("naive_drawn", true)] {
            let naive: Vec<_> = posed
                .iter()
                .map(|(_, p)| {
                    if drawn {
                        polygonize_one_grid_for_display(p, PARTICIPANT_CELL, DEFAULT_SHARE)
                    } else {
                        polygonize_one_grid(p, PARTICIPANT_CELL)
                    }
                })
                .collect();
            report.push(format!(
                "{n:>2} avatars, {name}: cells {} ({} points sampled), triangles {}",
                naive.iter().map(|m| m.mesh.cells).sum::<usize>(),
                naive.iter().map(|m| m.points).sum::<usize>(),
                naive.iter().map(|m| m.mesh.mesh.triangles.len()).sum::<usize>()
            ));
        }
    }
    for line in report {
        eprintln!("{line}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
