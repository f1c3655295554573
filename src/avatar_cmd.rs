//! `vistel avatar inspect`: what an avatar is made of.

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::Instant;
use vistel_avatar::{Body, BodyParams};
use vistel_field::Primitive;
use vistel_polygonize::Layout;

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
        /// `procedural`, or a body description file (TOML, like assets/body/procedural.toml).
        avatar: String,
        /// Write the description as JSON here instead of printing a table.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Grid cell the regions are sized for, metres.
        #[arg(long, default_value_t = vistel::meeting::PARTICIPANT_CELL)]
        cell: f64,
    },
}

/// The avatar named by an `--avatar` flag: `procedural`, or a body description file (TOML).
pub fn load_body(avatar: &str) -> Result<Body> {
    if avatar == "procedural" {
        return Ok(Body::procedural(BodyParams::default())?);
    }
    let text = std::fs::read_to_string(avatar)
        .map_err(|e| anyhow::anyhow!("reading {avatar}: {e} (use `procedural`, or a body TOML file)"))?;
    Ok(Body::from_toml(avatar, &text, BodyParams::default())?)
}

/// Runs `vistel avatar …`.
pub fn run(args: &AvatarArgs) -> Result<()> {
    let AvatarCommand::Inspect { avatar, json, cell } = &args.command;
    if !(cell.is_finite() && *cell > 0.001 && *cell < 0.2) {
        bail!("--cell {cell} must be between 0.001 and 0.2 m");
    }
    let t = Instant::now();
    let body = load_body(avatar)?;
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let layout = Layout::new(&body, *cell);
    let layout_ms = t.elapsed().as_secs_f64() * 1e3;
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
            })
        })
        .collect();
    let regions: Vec<_> = layout
        .regions
        .iter()
        .map(|r| {
            let balls: Vec<_> = r
                .iter()
                .map(|&b| {
                    let x = &layout.balls[b];
                    serde_json::json!({ "bone": x.bone.name(), "centre_m": x.centre.to_array(), "radius_m": x.radius })
                })
                .collect();
            let cells: f64 = r.iter().map(|&b| (2.0 * layout.balls[b].radius / cell).powi(3)).sum();
            serde_json::json!({ "balls": balls, "grid_cells_upper_bound": cells.round() })
        })
        .collect();
    let report = serde_json::json!({
        "avatar": avatar,
        "threshold": body.threshold,
        "segments": segments,
        "objects": body.objects.iter().map(|o| serde_json::json!({ "name": o.name, "segments": o.segments.iter().map(|&s| body.segments[s].name.clone()).collect::<Vec<_>>() })).collect::<Vec<_>>(),
        "blend_joints": body.joints.iter().map(|j| serde_json::json!({ "bone": j.bone.name(), "parent": body.segments[j.parent].name, "child": body.segments[j.child].name })).collect::<Vec<_>>(),
        "contacts": body.contacts.iter().map(|&(a, b)| [body.objects[a].name.clone(), body.objects[b].name.clone()]).collect::<Vec<_>>(),
        "regions": regions,
        "triangles": layout.total_triangles,
        "retained_fraction": layout.retained_fraction(),
        "build_ms": build_ms,
        "layout_ms": layout_ms,
        "grid_memory_bytes": 0,
        "notes": ["field grids are not baked yet: regions are evaluated from the exact field each frame"],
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
                "{:<12} {:<22} {:<6} {:>9} {:>8} {:>9}",
                "segment", "bone", "object", "triangles", "centres", "retained"
            );
            for (s, r) in body.segments.iter().zip(&layout.retained) {
                println!(
                    "{:<12} {:<22} {:<6} {:>9} {:>8} {:>9}",
                    s.name,
                    s.bone.name(),
                    body.objects[s.object].name,
                    s.primitive.shape().triangles().len(),
                    s.primitive.centre_count(),
                    r.kept_whole
                );
            }
            println!(
                "blend joints: {}",
                body.joints
                    .iter()
                    .map(|j| format!("{}–{}", body.segments[j.parent].name, body.segments[j.child].name))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!(
                "contacts: {}",
                body.contacts
                    .iter()
                    .map(|&(a, b)| format!("{}–{}", body.objects[a].name, body.objects[b].name))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            for (k, r) in layout.regions.iter().enumerate() {
                let desc: Vec<String> = r
                    .iter()
                    .map(|&b| format!("{} r={:.3} m", layout.balls[b].bone.name(), layout.balls[b].radius))
                    .collect();
                println!("region {k}: {}", desc.join(", "));
            }
            println!("retained whole: {:.1}% of the skin's triangles", 100.0 * layout.retained_fraction());
        }
    }
    Ok(())
}
