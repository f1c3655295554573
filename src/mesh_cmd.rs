//! `vistel mesh`: polygonize a posed avatar and write it as OBJ or GLB with statistics.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use glam::Vec3;
use std::path::PathBuf;
use std::time::Instant;
use vistel_avatar::{BakedBody, GridSettings, Pose, PosedBody, parse_flex};
use vistel_gpu::field_grid::ResidentGrids;
use vistel_gpu::polygonize::GpuSurfaces;
use vistel_polygonize::{Layout, ShadedMesh, check, polygonize_body, polygonize_regions, polygonize_regions_with};

/// How the surface is polygonized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// The paper's way: retained faces plus polygonized interaction regions.
    Regions,
    /// Marching tetrahedra over each object's whole box (the baseline).
    Naive,
}

/// Options of `vistel mesh`.
#[derive(Debug, Args)]
pub struct MeshArgs {
    /// `procedural`, a body description file (TOML), or a skinned glTF figure (.gltf/.glb).
    #[arg(long, default_value = "procedural")]
    pub avatar: String,
    /// A motion to pose the avatar with: a BVH clip, or a glTF file's animation.
    #[arg(long)]
    pub motion: Option<PathBuf>,
    /// Frame of `--motion`.
    #[arg(long, default_value_t = 0, requires = "motion")]
    pub frame: usize,
    /// Joint requests, `<joint>[.<motion>]=<degrees>` (repeatable).
    #[arg(long = "flex", value_name = "JOINT=DEGREES")]
    pub flex: Vec<String>,
    /// Output file: `.obj` or `.glb`.
    #[arg(long)]
    pub out: PathBuf,
    /// Where to write the statistics (JSON).
    #[arg(long)]
    pub stats_json: Option<PathBuf>,
    /// Polygonize on the CPU: the reference path (field evaluated exactly, vertices refined
    /// onto it). Without it the joint regions' grids are evaluated from the baked field
    /// grids, extracted and their vertices refined onto that field on the GPU (welding,
    /// cutting and zippering stay on the CPU, and the eyes' contact with their sockets).
    #[arg(long)]
    pub cpu: bool,
    /// GPU adapter for the GPU path: `gpu` (a discrete GPU if any), `low-power` or `cpu`
    /// (lavapipe). `VISTEL_ADAPTER=<name>` picks one by name.
    #[arg(long, default_value = "gpu", value_parser = crate::bench::parse_adapter)]
    pub adapter: vistel_gpu::AdapterPreference,
    /// Polygonization method.
    #[arg(long, value_enum, default_value_t = Method::Regions)]
    pub method: Method,
    /// Grid cell, metres.
    #[arg(long, default_value_t = 0.01)]
    pub cell: f64,
    /// Cell of the field grids baked in the joint boxes for the GPU path, metres.
    #[arg(long, default_value_t = vistel_avatar::bake::DEFAULT_GRID_CELL)]
    pub grid_cell: f64,
}

fn write_obj(meshes: &[ShadedMesh]) -> String {
    let mut s = String::from("# vistel polygonized avatar\n");
    let mut base = 1;
    for m in meshes {
        s.push_str(&format!("o {}\n", m.name));
        for (p, c) in m.mesh.positions.iter().zip(&m.colors) {
            s.push_str(&format!("v {:.6} {:.6} {:.6} {:.4} {:.4} {:.4}\n", p.x, p.y, p.z, c.x, c.y, c.z));
        }
        for n in &m.normals {
            s.push_str(&format!("vn {:.5} {:.5} {:.5}\n", n.x, n.y, n.z));
        }
        for t in &m.mesh.triangles {
            let [a, b, c] = t.map(|v| v as usize + base);
            s.push_str(&format!("f {a}//{a} {b}//{b} {c}//{c}\n"));
        }
        base += m.mesh.positions.len();
    }
    s
}

fn write_glb(meshes: &[ShadedMesh]) -> Result<Vec<u8>> {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut primitives = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, bytes: &[u8], target: u32| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(
            serde_json::json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target }),
        );
        bin.extend_from_slice(bytes);
        views.len() - 1
    };
    for m in meshes.iter().filter(|m| !m.mesh.triangles.is_empty()) {
        let pos: Vec<f32> = m.mesh.positions.iter().flat_map(|p| p.as_vec3().to_array()).collect();
        let nor: Vec<f32> = m.normals.iter().flat_map(|n| n.as_vec3().to_array()).collect();
        let col: Vec<f32> = m.colors.iter().flat_map(|c| c.as_vec4().to_array()).collect();
        let idx: Vec<u32> = m.mesh.triangles.iter().flatten().copied().collect();
        let (lo, hi) =
            m.mesh.positions.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), p| {
                (a.min(p.as_vec3()), b.max(p.as_vec3()))
            });
        let n = m.mesh.positions.len();
        let pv = push_view(&mut bin, bytemuck_f32(&pos), 34962);
        let nv = push_view(&mut bin, bytemuck_f32(&nor), 34962);
        let cv = push_view(&mut bin, bytemuck_f32(&col), 34962);
        let iv = push_view(&mut bin, &idx.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(), 34963);
        let a0 = accessors.len();
        accessors.push(serde_json::json!({ "bufferView": pv, "componentType": 5126, "count": n, "type": "VEC3", "min": lo.to_array(), "max": hi.to_array() }));
        accessors.push(serde_json::json!({ "bufferView": nv, "componentType": 5126, "count": n, "type": "VEC3" }));
        accessors.push(serde_json::json!({ "bufferView": cv, "componentType": 5126, "count": n, "type": "VEC4" }));
        accessors
            .push(serde_json::json!({ "bufferView": iv, "componentType": 5125, "count": idx.len(), "type": "SCALAR" }));
        primitives.push(serde_json::json!({ "attributes": { "POSITION": a0, "NORMAL": a0 + 1, "COLOR_0": a0 + 2 }, "indices": a0 + 3, "mode": 4 }));
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let json = serde_json::json!({
        "asset": { "version": "2.0", "generator": "vistel mesh" },
        "scene": 0, "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0, "name": "avatar" }],
        "meshes": [{ "name": "avatar", "primitives": primitives }],
        "buffers": [{ "byteLength": bin.len() }], "bufferViews": views, "accessors": accessors,
    });
    let mut j = serde_json::to_vec(&json)?;
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    Ok(out)
}

fn bytemuck_f32(v: &[f32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// `vistel mesh`.
pub fn run(args: &MeshArgs) -> Result<()> {
    if !(args.cell.is_finite() && args.cell >= 0.002 && args.cell <= 0.1) {
        bail!("--cell {} must be between 0.002 and 0.1 m", args.cell);
    }
    let ext = args.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("obj" | "glb")) {
        bail!("--out {}: use a .obj or .glb file name", args.out.display());
    }
    let body = crate::avatar_cmd::load_body(&args.avatar)?;
    let mut pose = match &args.motion {
        Some(p) => {
            let mut pose = crate::avatar_cmd::MotionFile::load(p, &body)?.pose(args.frame)?;
            pose.root_position = Vec3::ZERO; // at the origin, upright where the clip is
            pose
        }
        None => Pose::rest(Vec3::ZERO),
    };
    for f in &args.flex {
        let (b, m, d) = parse_flex(f)?;
        pose.set_motion(b, m, d)?;
    }
    if let Some(p) = &args.stats_json {
        crate::writable(p)?;
    }
    crate::writable(&args.out)?;
    let gpu = args.method == Method::Regions && !args.cpu;
    let ctx = if gpu {
        Some(
            vistel_gpu::GpuContext::headless(args.adapter)
                .map_err(|e| anyhow::anyhow!("{e} (or add --cpu to polygonize on the CPU)"))?,
        )
    } else {
        None
    };
    let t = Instant::now();
    let mut gpu_stats = serde_json::Value::Null;
    // Per method: the meshes, retained and generated triangles, cells, and (regions only)
    // the attempts, the seams left open and the share of the surface's area that is
    // retained faces.
    let (meshes, retained, generated, cells, regions) = match args.method {
        Method::Regions => {
            let layout = Layout::new(&body, args.cell);
            let p = match &ctx {
                Some(ctx) => {
                    let settings = GridSettings { cell: args.grid_cell, ..Default::default() };
                    let baked = BakedBody::bake(&body, &settings, &|_, _| {})?;
                    let grids = ResidentGrids::new(ctx, &[&baked])?;
                    let surfaces = GpuSurfaces::new(ctx, &[&body], &grids)?;
                    let posed = PosedBody::with_grids(&body, &baked, &pose)?;
                    let p = polygonize_regions_with(&body, &layout, &posed, &surfaces);
                    let s = surfaces.stats();
                    if let Some(e) = &s.last_error {
                        tracing::warn!("the GPU failed ({e}); its regions were made on the CPU");
                    }
                    gpu_stats = crate::bench::gpu_run_json(&s);
                    gpu_stats["adapter"] = ctx.describe().into();
                    gpu_stats["field_grid_bytes"] = grids.bytes().into();
                    gpu_stats["grid_cell_m"] = args.grid_cell.into();
                    gpu_stats["bake_ms"] = (baked.bake_time.as_secs_f64() * 1e3).into();
                    p
                }
                None => polygonize_regions(&body, &layout, &pose),
            };
            if p.unmatched_loops > 0 {
                tracing::warn!(
                    "{} seams could not be matched (a pose beyond the blend range?): the mesh has holes there",
                    p.unmatched_loops
                );
            }
            let regions = serde_json::json!({
                "attempts": p.attempts, "open_seams": p.unmatched_loops, "points_sampled": p.points_sampled,
                "retained_area_fraction": p.retained_area_fraction(),
            });
            (p.meshes, p.retained_triangles, p.generated_triangles, p.cells, regions)
        }
        Method::Naive => {
            let m = polygonize_body(&PosedBody::new(&body, &pose)?, args.cell);
            let n = m.iter().map(|m| m.mesh.triangles.len()).sum();
            let c = m.iter().map(|m| m.cells).sum();
            (m, 0, n, c, serde_json::Value::Null)
        }
    };
    let ms = t.elapsed().as_secs_f64() * 1e3;
    match ext.as_deref() {
        Some("obj") => std::fs::write(&args.out, write_obj(&meshes)),
        _ => std::fs::write(&args.out, write_glb(&meshes)?),
    }
    .with_context(|| format!("writing {}", args.out.display()))?;
    let per_object: Vec<_> = meshes
        .iter()
        .map(|m| {
            let s = check(&m.mesh);
            serde_json::json!({ "name": m.name, "triangles": s.triangles, "vertices": s.vertices, "boundary_edges": s.boundary_edges,
                "non_manifold_edges": s.non_manifold_edges, "misoriented_edges": s.misoriented_edges, "degenerate_triangles": s.degenerate_triangles,
                "volume_m3": s.volume, "area_m2": s.area, "watertight": s.is_watertight() })
        })
        .collect();
    let stats = serde_json::json!({
        "method": format!("{:?}", args.method).to_lowercase(), "path": if gpu { "gpu" } else { "cpu" }, "gpu": gpu_stats,
        "cell_m": args.cell, "milliseconds": ms, "cells": cells,
        "triangles": retained + generated, "retained_triangles": retained, "generated_triangles": generated, "objects": per_object,
        // The paper's polygonization only (null for the naive one).
        "regions": regions,
    });
    if let Some(p) = &args.stats_json {
        std::fs::write(p, serde_json::to_string_pretty(&stats)?).with_context(|| format!("writing {}", p.display()))?;
    }
    println!(
        "wrote {} ({} triangles in {ms:.0} ms, {})",
        args.out.display(),
        retained + generated,
        if gpu { "regions on the GPU" } else { "on the CPU" }
    );
    Ok(())
}
