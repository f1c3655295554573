//! `vistel avatar inspect`: what an avatar is made of.

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::Instant;
use vistel_avatar::{BakedBody, Body, BodyParams, BoxRole, GridSettings, ImportReport, Repair, SurfaceError};
use vistel_field::Primitive;
use vistel_polygonize::{Layout, Zone};

/// `vistel avatar …`.
#[derive(Debug, Args)]
pub struct AvatarArgs {
    #[command(subcommand)]
    command: AvatarCommand,
}

#[derive(Debug, Subcommand)]
enum AvatarCommand {
    /// Describe an avatar: segments, blend groups, contacts, interaction regions, retained
    /// faces and build times. `procedural` is the built-in human.
    Inspect {
        /// `procedural`, a body description file (TOML, like assets/body/procedural.toml), or
        /// a skinned glTF figure (.gltf/.glb).
        avatar: String,
        /// Write the description as JSON here instead of printing a table.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Grid cell the regions are sized for, metres.
        #[arg(long, default_value_t = vistel::meeting::PARTICIPANT_CELL)]
        cell: f64,
        /// Cell of the baked field grids in the joint boxes, metres.
        #[arg(long, default_value_t = vistel_avatar::bake::DEFAULT_GRID_CELL)]
        grid_cell: f64,
        /// Most memory the baked grids may take, MiB.
        #[arg(long, default_value_t = (vistel_avatar::bake::DEFAULT_GRID_BUDGET >> 20) as f64)]
        grid_budget_mib: f64,
        /// Also bake at each of these grid cells (metres, comma-separated) and report memory,
        /// bake time and surface error against the exact field for each: how the default
        /// grid cell was chosen.
        #[arg(long, value_delimiter = ',')]
        grid_sweep: Vec<f64>,
    },
}

/// The avatar named by an `--avatar` flag: `procedural`, a body description file (TOML), or
/// a skinned glTF figure (`.gltf`/`.glb`, e.g. CesiumMan), imported by
/// [`Body::from_gltf`].
pub fn load_body(avatar: &str) -> Result<Body> {
    Ok(load_body_reported(avatar)?.0)
}

/// [`load_body`], with the import report of a glTF figure.
pub fn load_body_reported(avatar: &str) -> Result<(Body, Option<ImportReport>)> {
    if avatar == "procedural" {
        return Ok((Body::procedural(BodyParams::default())?, None));
    }
    if vistel_avatar::gltf_skin::is_gltf_path(std::path::Path::new(avatar)) {
        let imported = Body::from_gltf(std::path::Path::new(avatar))?;
        return Ok((imported.body, Some(imported.report)));
    }
    let text = std::fs::read_to_string(avatar).map_err(|e| {
        anyhow::anyhow!("reading {avatar}: {e} (use `procedural`, a body TOML file, or a skinned .gltf/.glb)")
    })?;
    Ok((Body::from_toml(avatar, &text, BodyParams::default())?, None))
}

/// A motion file for `--motion`: a BVH clip (retargeted onto the canonical skeleton) or a
/// glTF file's first animation (its skin imported to learn how its joints map), played as
/// canonical poses on any body.
pub enum MotionFile {
    /// A BVH clip and its retargeting.
    Bvh(Box<(vistel_avatar::BvhClip, vistel_avatar::Retarget)>),
    /// A glTF animation.
    Gltf(Box<vistel_avatar::GltfClip>),
}

impl MotionFile {
    /// Loads `path` to drive `body`.
    pub fn load(path: &std::path::Path, body: &Body) -> Result<MotionFile> {
        if vistel_avatar::gltf_skin::is_gltf_path(path) {
            let clip = Body::from_gltf(path)?.clip(0)?.with_hips_offset(body.skeleton.joints()[0].offset);
            return Ok(MotionFile::Gltf(Box::new(clip)));
        }
        let clip = vistel_avatar::BvhClip::load(path)?;
        let rt = vistel_avatar::Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)?;
        Ok(MotionFile::Bvh(Box::new((clip, rt))))
    }

    /// Frames in the clip (a glTF clip's frames are its keyframes).
    pub fn frame_count(&self) -> usize {
        match self {
            MotionFile::Bvh(b) => b.0.frame_count(),
            MotionFile::Gltf(clip) => clip.frame_count(),
        }
    }

    /// The pose at frame `frame` (a glTF clip's frames are its keyframes).
    pub fn pose(&self, frame: usize) -> Result<vistel_avatar::Pose> {
        Ok(match self {
            MotionFile::Bvh(b) => b.1.pose(&b.0, frame)?,
            MotionFile::Gltf(clip) => clip.pose(frame)?,
        })
    }

    /// The pose at `t` seconds.
    pub fn pose_at_time(&self, t: f32) -> Result<vistel_avatar::Pose> {
        Ok(match self {
            MotionFile::Bvh(b) => b.1.pose_at_time(&b.0, t)?,
            MotionFile::Gltf(clip) => clip.pose_at_time(t),
        })
    }
}

/// A progress bar on a terminal (hidden otherwise).
fn progress_bar() -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("baking field grids [{bar:30}] {pos}/{len} boxes")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

/// Runs `vistel avatar …`.
pub fn run(args: &AvatarArgs) -> Result<()> {
    let AvatarCommand::Inspect { avatar, json, cell, grid_cell, grid_budget_mib, grid_sweep } = &args.command;
    if !(cell.is_finite() && *cell > 0.001 && *cell < 0.2) {
        bail!("--cell {cell} must be between 0.001 and 0.2 m");
    }
    if !(grid_budget_mib.is_finite() && *grid_budget_mib > 0.0 && *grid_budget_mib <= 4096.0) {
        bail!("--grid-budget-mib {grid_budget_mib} must be between 0 and 4096");
    }
    let settings =
        GridSettings { cell: *grid_cell, budget: (grid_budget_mib * (1 << 20) as f64) as usize, ..Default::default() };
    for &c in grid_sweep.iter().chain([grid_cell]) {
        if !(c.is_finite() && (0.001..=0.1).contains(&c)) {
            bail!("grid cell {c} must be between 0.001 and 0.1 m");
        }
    }
    if let Some(p) = json {
        crate::writable(p)?;
    }
    let t = Instant::now();
    let (body, import) = load_body_reported(avatar)?;
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let layout = Layout::new(&body, *cell);
    let layout_ms = t.elapsed().as_secs_f64() * 1e3;
    // The share of the body's surface (rest pose, polygonized at `cell`) that is retained
    // faces: the segments' shapes hidden inside their neighbours are not surface.
    let rest = vistel_polygonize::polygonize_regions(&body, &layout, &vistel_avatar::Pose::rest(glam::Vec3::ZERO));
    let surface_retained = rest.retained_area_fraction();
    // Which pieces hold the skin that is not retained, largest first.
    let coverage = layout.coverage(&body);
    let mut by_area: Vec<_> = coverage.pieces.clone();
    by_area.sort_by(|a, b| b.area.total_cmp(&a.area));
    let share = |a: f64| if coverage.visible > 0.0 { a / coverage.visible } else { 0.0 };
    let bar = progress_bar();
    let baked = BakedBody::bake(&body, &settings, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let error = baked.surface_error(&body);
    let sweep = grid_sweep
        .iter()
        .map(|&c| {
            let s = GridSettings { cell: c, budget: usize::MAX, ..Default::default() };
            let b = BakedBody::bake(&body, &s, &|_, _| {})?;
            Ok((c, b.boxes.len(), b.bytes(), b.bake_time.as_secs_f64() * 1e3, b.surface_error(&body)))
        })
        .collect::<Result<Vec<_>>>()?;
    let mm = |e: &SurfaceError| serde_json::json!({ "vertices": e.vertices, "mean_mm": e.mean * 1e3, "p99_mm": e.p99 * 1e3, "max_mm": e.max * 1e3 });
    let role = |r: &BoxRole| match *r {
        BoxRole::JointParent(b) => format!("{} (parent side)", b.name()),
        BoxRole::JointChild(b) => format!("{} (child side)", b.name()),
        BoxRole::Contact(s) => format!("contact with {}", body.segments.get(s).map_or("?", |x| x.name.as_str())),
        BoxRole::Layer(s) => format!("under-skin {}", body.segments.get(s).map_or("?", |x| x.name.as_str())),
        BoxRole::Whole => "the rest of the segment".to_string(),
    };
    let support: f64 = body.segments.iter().map(|s| s.primitive.bounds().volume()).sum();
    let boxed: f64 = baked.boxes.iter().map(|b| b.bounds.volume()).sum();
    let mut warnings = Vec::new();
    if boxed > 0.8 * support {
        warnings.push(format!(
            "the joint boxes, swept over each joint's whole range of motion, hold {:.0}% of the segments' supports: \
             nearly all of the body is baked",
            100.0 * boxed / support
        ));
    }
    let segments: Vec<_> = body
        .segments
        .iter()
        .zip(&layout.retained)
        .map(|(s, r)| {
            let b = s.primitive.shape().bounds();
            serde_json::json!({
                "name": s.name, "bone": s.bone.name(), "object": body.objects[s.object].name,
                "triangles": s.primitive.shape().triangles().len(), "centres": s.primitive.centre_count(),
                "size_m": [b.size().x, b.size().y, b.size().z], "support_bounds_m": { "min": s.primitive.bounds().min.to_array(), "max": s.primitive.bounds().max.to_array() },
                "retained_whole": r.kept_whole,
                "layer": s.layer.map(|l| serde_json::json!({
                    "kind": l.kind.name(), "under": body.segments[l.under].name,
                    "actuation": l.actuation.map(|a| serde_json::json!({
                        "joint": a.joint.name(), "motion": format!("{:?}", a.motion).to_lowercase(), "contraction": a.contraction,
                    })),
                })),
            })
        })
        .collect();
    let regions: Vec<_> = layout
        .regions
        .iter()
        .map(|r| {
            let pieces: Vec<_> = r
                .iter()
                .map(|&b| {
                    let x = &layout.pieces[b];
                    let shape = match x.zone {
                        Zone::Ball { centre, radius } => {
                            serde_json::json!({ "ball": { "centre_m": centre.to_array(), "radius_m": radius } })
                        }
                        Zone::Box { centre, rotation, half, round } => serde_json::json!({ "box": {
                            "centre_m": centre.to_array(), "rotation_xyzw": rotation.to_array(), "size_m": (2.0 * half).to_array(), "edge_radius_m": round,
                        } }),
                    };
                    serde_json::json!({ "bone": x.bone.name(), "joint": x.joint.map(|j| j.name()), "zone": shape })
                })
                .collect();
            let cells: f64 = r.iter().map(|&b| layout.pieces[b].zone.bounds().volume() / cell.powi(3)).sum();
            serde_json::json!({ "pieces": pieces, "grid_cells_upper_bound": cells.round() })
        })
        .collect();
    let report = serde_json::json!({
        "avatar": avatar,
        "threshold": body.threshold,
        "segments": segments,
        "objects": body.objects.iter().map(|o| serde_json::json!({ "name": o.name, "segments": o.segments.iter().map(|&s| body.segments[s].name.clone()).collect::<Vec<_>>() })).collect::<Vec<_>>(),
        "blend_joints": body.joints.iter().map(|j| serde_json::json!({ "bone": j.bone.name(), "parent": body.segments[j.parent].name, "child": body.segments[j.child].name, "reach_m": j.reach })).collect::<Vec<_>>(),
        "contacts": body.contacts.iter().map(|&(a, b)| [body.objects[a].name.clone(), body.objects[b].name.clone()]).collect::<Vec<_>>(),
        "segment_contacts": body.segment_contacts.iter().map(|&(a, b)| [body.segments[a].name.clone(), body.segments[b].name.clone()]).collect::<Vec<_>>(),
        "blending": blending_name(&body),
        "wrinkles": body.wrinkles.iter().map(|w| serde_json::json!({ "joint": body.joints[w.joint].bone.name(), "side": w.side.to_array(), "width_m": w.width })).collect::<Vec<_>>(),
        "regions": regions,
        "triangles": layout.total_triangles,
        "retained_fraction": layout.retained_fraction(),
        "retained_area_fraction": layout.retained_area_fraction(),
        "surface_retained_area_fraction": surface_retained,
        "coverage": {
            "visible_area_m2": coverage.visible,
            "retained_area_m2": coverage.retained,
            "retained_share": share(coverage.retained),
            "pieces": by_area.iter().map(|c| {
                let (kind, what) = piece_label(&body, &layout, c.piece);
                serde_json::json!({
                    "kind": kind, "what": what, "area_m2": c.area, "share": share(c.area),
                    "alone_m2": c.alone, "alone_share": share(c.alone),
                })
            }).collect::<Vec<_>>(),
        },
        "layers_below_the_grid": layout.coarse_layers.iter().map(|&(l, lift)| serde_json::json!({ "segment": body.segments[l].name, "lift_m": lift })).collect::<Vec<_>>(),
        "build_ms": build_ms,
        "layout_ms": layout_ms,
        "grid_cell_m": settings.cell,
        "grid_budget_bytes": settings.budget,
        "grid_memory_bytes": baked.bytes(),
        "bake_ms": baked.bake_time.as_secs_f64() * 1e3,
        "boxes": baked.boxes.iter().map(|b| serde_json::json!({
            "segment": body.segments[b.segment].name, "for": b.roles.iter().map(role).collect::<Vec<_>>(),
            "min_m": b.bounds.min.to_array(), "max_m": b.bounds.max.to_array(), "cell_m": b.cell,
            "nodes": b.dims, "bytes": b.bytes(),
        })).collect::<Vec<_>>(),
        "surface_error": mm(&error),
        "grid_sweep": sweep.iter().map(|(c, n, bytes, ms, e)| serde_json::json!({
            "cell_m": c, "boxes": n, "bytes": bytes, "bake_ms": ms, "surface_error": mm(e),
        })).collect::<Vec<_>>(),
        "warnings": warnings,
        "import": import.as_ref().map(import_json),
    });
    match json {
        Some(p) => std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?,
        None => {
            println!(
                "avatar `{avatar}`: {} segments, {} triangles, threshold {}; built in {build_ms:.0} ms, regions in {layout_ms:.0} ms",
                body.segments.len(),
                layout.total_triangles,
                body.threshold
            );
            println!(
                "{:<16} {:<22} {:<6} {:>9} {:>8} {:>9}  under the skin",
                "segment", "bone", "object", "triangles", "centres", "retained"
            );
            for (s, r) in body.segments.iter().zip(&layout.retained) {
                let layer = s.layer.map_or(String::new(), |l| {
                    let act = l.actuation.map_or(String::new(), |a| {
                        format!(", contracts to {:.0}% with {} {:?}", a.contraction * 100.0, a.joint.name(), a.motion)
                    });
                    format!("{} under {}{act}", l.kind.name(), body.segments[l.under].name)
                });
                println!(
                    "{:<16} {:<22} {:<6} {:>9} {:>8} {:>9}  {layer}",
                    s.name,
                    s.bone.name(),
                    body.objects[s.object].name,
                    s.primitive.shape().triangles().len(),
                    s.primitive.centre_count(),
                    r.kept_whole
                );
            }
            if !body.wrinkles.is_empty() {
                println!(
                    "wrinkles: {}",
                    body.wrinkles
                        .iter()
                        .map(|w| format!(
                            "{} (crease towards {:?})",
                            body.joints[w.joint].bone.name(),
                            w.side.to_array()
                        ))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            println!(
                "blend joints: {}",
                body.joints
                    .iter()
                    .map(|j| match j.reach {
                        Some(r) => format!(
                            "{}–{} (within {r:.2} m)",
                            body.segments[j.parent].name, body.segments[j.child].name
                        ),
                        None => format!("{}–{}", body.segments[j.parent].name, body.segments[j.child].name),
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!("blending: {}", blending_text(&body));
            let pairs = |pairs: &[(usize, usize)], name: &dyn Fn(usize) -> String| {
                pairs.iter().map(|&(a, b)| format!("{}–{}", name(a), name(b))).collect::<Vec<_>>().join(", ")
            };
            println!("contacts: {}", pairs(&body.contacts, &|o| body.objects[o].name.clone()));
            if !body.segment_contacts.is_empty() {
                let inside = pairs(&body.segment_contacts, &|s| body.segments[s].name.clone());
                println!("contacts inside an object: {inside}");
            }
            for (k, r) in layout.regions.iter().enumerate() {
                let desc: Vec<String> = r
                    .iter()
                    .map(|&b| {
                        let x = &layout.pieces[b];
                        let what = x.joint.map_or_else(|| x.bone.name().to_string(), |j| format!("{} joint", j.name()));
                        match x.zone {
                            Zone::Ball { radius, .. } => format!("{what} ball r={radius:.3} m"),
                            Zone::Box { half, .. } => {
                                format!("{what} box {:.3}×{:.3}×{:.3} m", 2.0 * half.x, 2.0 * half.y, 2.0 * half.z)
                            }
                        }
                    })
                    .collect();
                println!("region {k}: {}", desc.join(", "));
            }
            if !layout.coarse_layers.is_empty() {
                let list: Vec<String> = layout
                    .coarse_layers
                    .iter()
                    .map(|&(l, lift)| format!("{} ({:.1} mm)", body.segments[l].name, lift * 1e3))
                    .collect();
                println!(
                    "layers that lift the skin by less than {} of a {cell} m cell, left to the exact field and finer cells: {}",
                    vistel_polygonize::joints::LAYER_DETAIL_CELLS,
                    list.join(", ")
                );
            }
            println!(
                "retained whole: {:.1}% of the segments' triangles, {:.1}% of their area; \
                 {:.1}% of the body's surface at rest is retained faces",
                100.0 * layout.retained_fraction(),
                100.0 * layout.retained_area_fraction(),
                100.0 * surface_retained
            );
            println!(
                "where the rest is held ({:.2} m² of the segments' faces are visible, {:.1}% of it retained whole; \
                 a face with a corner in several pieces counts for each, `alone` where no other holds it):",
                coverage.visible,
                100.0 * share(coverage.retained)
            );
            for c in by_area.iter().filter(|c| share(c.area) >= 0.005) {
                let (kind, what) = piece_label(&body, &layout, c.piece);
                println!(
                    "  {:<34} {:>5.1}%  ({:>4.1}% alone)",
                    format!("{what} ({kind})"),
                    100.0 * share(c.area),
                    100.0 * share(c.alone)
                );
            }
            println!(
                "field grids: {} boxes at a {} m cell, {:.2} MiB (budget {:.0} MiB), baked in {:.0} ms; \
                 surface vs exact: mean {:.2} mm, p99 {:.2} mm, max {:.2} mm",
                baked.boxes.len(),
                settings.cell,
                baked.bytes() as f64 / (1 << 20) as f64,
                settings.budget as f64 / (1 << 20) as f64,
                baked.bake_time.as_secs_f64() * 1e3,
                error.mean * 1e3,
                error.p99 * 1e3,
                error.max * 1e3
            );
            println!("{:<12} {:>8} {:>10} {:>6}  box for", "segment", "cell mm", "nodes", "KiB");
            for b in &baked.boxes {
                println!(
                    "{:<12} {:>8.1} {:>10} {:>6.0}  {}",
                    body.segments[b.segment].name,
                    b.cell * 1e3,
                    format!("{}×{}×{}", b.dims[0], b.dims[1], b.dims[2]),
                    b.bytes() as f64 / 1024.0,
                    b.roles.iter().map(role).collect::<Vec<_>>().join(", ")
                );
            }
            if !sweep.is_empty() {
                println!(
                    "{:>8} {:>6} {:>9} {:>8} {:>9} {:>8} {:>8}",
                    "cell mm", "boxes", "MiB", "bake ms", "mean mm", "p99 mm", "max mm"
                );
                for (c, n, bytes, ms, e) in &sweep {
                    println!(
                        "{:>8.1} {:>6} {:>9.2} {:>8.0} {:>9.3} {:>8.3} {:>8.3}",
                        c * 1e3,
                        n,
                        *bytes as f64 / (1 << 20) as f64,
                        ms,
                        e.mean * 1e3,
                        e.p99 * 1e3,
                        e.max * 1e3
                    );
                }
            }
            if let Some(r) = &import {
                print_import(r);
            }
            for w in &warnings {
                println!("warning: {w}");
            }
        }
    }
    Ok(())
}

/// A region piece's kind (`joint`, `contact`, `under the skin`) and what it is for.
fn piece_label(body: &Body, layout: &Layout, piece: usize) -> (&'static str, String) {
    let Some(x) = layout.pieces.get(piece) else { return ("piece", format!("#{piece}")) };
    match (x.joint, x.zone) {
        (Some(j), _) => ("joint", j.name().to_string()),
        (None, Zone::Ball { .. }) => {
            let names: Vec<&str> = x.segments.iter().map(|&s| body.segments[s].name.as_str()).take(2).collect();
            ("contact", names.join("–"))
        }
        (None, Zone::Box { .. }) => {
            ("under the skin", x.segments.first().map_or_else(String::new, |&s| body.segments[s].name.clone()))
        }
    }
}

fn repair_name(r: Repair) -> &'static str {
    match r {
        Repair::None => "none (star-shaped from its bone)",
        Repair::CentreMoved => "centre moved off the bone",
        Repair::Remeshed => "rebuilt radially (concavities filled)",
    }
}

fn import_json(r: &ImportReport) -> serde_json::Value {
    serde_json::json!({
        "source": r.source,
        "mapped_by": r.mapped_by,
        "mapping": r.mapping.iter().map(|(j, b)| serde_json::json!({ "joint": j, "bone": b.map(|b| b.name()) })).collect::<Vec<_>>(),
        "parts": r.parts.iter().map(|p| serde_json::json!({
            "bone": p.bone.name(), "skin_triangles": p.skin_triangles, "cap_triangles": p.cap_triangles,
            "centres": p.centres, "repair": repair_name(p.repair),
        })).collect::<Vec<_>>(),
        "islands_moved_triangles": r.islands_moved,
        "height_m": r.height,
        "notes": r.notes,
    })
}

fn print_import(r: &ImportReport) {
    println!("imported from {} ({:.2} m tall), joints matched by {}:", r.source, r.height, r.mapped_by);
    let shown: Vec<String> =
        r.mapping.iter().map(|(j, b)| format!("{j}→{}", b.map_or("(folded)", |b| b.name()))).collect();
    println!("  {}", shown.join(", "));
    println!("{:<16} {:>9} {:>5} {:>8}  star-shape repair", "part", "skin tris", "caps", "centres");
    for p in &r.parts {
        println!(
            "{:<16} {:>9} {:>5} {:>8}  {}",
            p.bone.name(),
            p.skin_triangles,
            p.cap_triangles,
            p.centres,
            repair_name(p.repair)
        );
    }
    if r.islands_moved > 0 {
        println!("{} stray skin triangles joined a neighbouring part", r.islands_moved);
    }
    for n in &r.notes {
        println!("note: {n}");
    }
}

/// The body's blending as the JSON report names it.
fn blending_name(body: &Body) -> &'static str {
    match body.blending {
        vistel_avatar::Blending::Joints => "joints",
        vistel_avatar::Blending::All => "all",
    }
}

/// The body's blending in a sentence, for the table.
fn blending_text(body: &Body) -> &'static str {
    match body.blending {
        vistel_avatar::Blending::Joints => {
            "joints (a segment blends with the segments a blend joint joins it to; the others meet it in a crease)"
        }
        vistel_avatar::Blending::All => "all (every segment of an object blends with every other)",
    }
}
