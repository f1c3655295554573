//! `vistel skin-report`: the implicit model against linear-blend and dual-quaternion skinning
//! of the same body, and the paper's hybrid (FFD torso, joint-local right elbow, implicit left
//! elbow), joint by joint and angle by angle (volume, closedness, area near the joint,
//! self-overlap, penetration depth, the sharpest crease), as JSON and a Markdown table.

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::{DQuat, DVec3, Quat, Vec3};
use std::path::PathBuf;
use vistel::meeting::{add_participant, skinned_mesh};
use vistel_avatar::{Body, Pose, PosedBody};
use vistel_gpu::{AdapterPreference, GpuContext, Image, SceneRenderer, StereoMode};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{
    Hybrid, SkinnedMesh, TriangleMesh, bone_transforms, check, closest_on_triangle, polygonize_body,
};
use vistel_scene::{CameraPose, Lighting, Material, Scene, StereoProjection, StereoRig};

/// Options of `vistel skin-report`.
#[derive(Debug, Args)]
pub struct SkinReportArgs {
    /// `procedural`, a body description file (TOML), or a glTF figure (.gltf/.glb).
    #[arg(long, default_value = "procedural")]
    pub avatar: String,
    /// Joints to flex (canonical bone names; each is swept in flexion).
    #[arg(long, value_delimiter = ',', default_value = "leftLowerArm,leftLowerLeg,leftUpperArm")]
    pub joints: Vec<String>,
    /// Angles `FROM:TO:STEP` in degrees; every one must lie in each joint's flexion range.
    /// Without it each joint is swept from 0° to its limit in six steps.
    #[arg(long)]
    pub angles: Option<String>,
    /// Grid cell of the rest mesh and of the implicit polygonization, metres.
    #[arg(long, default_value_t = 0.02)]
    pub cell: f64,
    /// Radius around the joint within which the surface area change is measured, metres.
    #[arg(long, default_value_t = 0.12)]
    pub radius: f64,
    /// Where to write the report (JSON).
    #[arg(long)]
    pub json: PathBuf,
    /// Where to write the report as a Markdown table.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// A motion clip to measure instead of the angle sweeps — BVH (CMU skeleton) or a glTF
    /// file's animation: every `--every`-th frame, near each of `--joints`.
    #[arg(long, conflicts_with = "angles")]
    pub motion: Option<PathBuf>,
    /// With `--motion`: measure every N-th frame.
    #[arg(long, default_value_t = 10, requires = "motion")]
    pub every: usize,
    /// A folder for PNG close-ups of the joint, LBS | DQS | hybrid | implicit side by side, one per
    /// joint and angle (rendered headless; needs a Vulkan adapter, lavapipe will do).
    #[arg(long)]
    pub thumbnails: Option<PathBuf>,
}

/// One pose to measure, near some joints.
struct Case {
    pose: Pose,
    bones: Vec<Bone>,
    /// For the table: `150°` or `frame 40`.
    label: String,
    /// For thumbnail names.
    file_label: String,
    /// Fields added to each JSON row.
    json: serde_json::Value,
}

/// Thumbnail size of one method, pixels.
const THUMB: (u32, u32) = (192, 144);

/// The methods compared, in table order.
const METHODS: [&str; 4] = ["lbs", "dqs", "hybrid", "implicit"];

/// Renders a close-up of `joint` on the body skinned by `method` (one of [`METHODS`]).
#[allow(clippy::too_many_arguments)]
fn thumbnail(
    ctx: &GpuContext,
    body: &Body,
    skin: &SkinnedMesh,
    hybrid: &Hybrid,
    cell: f64,
    pose: &Pose,
    bone: Bone,
    joint: Vec3,
    method: &str,
) -> Result<Image> {
    let mut scene = Scene { lighting: Lighting::default(), ..Default::default() };
    let m = scene.add_material(Material { roughness: 0.7, ..Material::matte("avatar", Vec3::ONE) });
    if method == "implicit" {
        add_participant(&mut scene, &PosedBody::new(body, pose)?, m);
    } else if method == "hybrid" {
        let h = hybrid.mesh(body, skin, pose, cell);
        let mesh = scene.add_mesh(vistel::meeting::render_vertices(
            &h.mesh.positions,
            &h.normals,
            &h.colors,
            &h.mesh.triangles,
        ));
        scene.place(mesh, m, glam::Mat4::IDENTITY);
    } else {
        let mesh = scene.add_mesh(skinned_mesh(body, skin, pose, method == "dqs"));
        scene.place(mesh, m, glam::Mat4::IDENTITY);
    }
    let mut r = SceneRenderer::new(ctx, &scene)?;
    r.set_clear_color(Vec3::new(0.55, 0.6, 0.68));
    // Along the flexion axis (the fold is seen edge-on to the bending plane), from outside the
    // body or from above, tilted towards the front so that "up" stays well defined.
    let mut axis = bone.axis(Motion::Flexion).unwrap_or(Vec3::X).normalize_or(Vec3::X);
    if (axis.x.abs() > 0.5 && axis.x * joint.x < 0.0) || (axis.x.abs() <= 0.5 && axis.y < 0.0) {
        axis = -axis;
    }
    let rig = StereoRig {
        pose: CameraPose::look_at(joint + axis * 0.6 + Vec3::new(0.0, 0.0, 0.25), joint),
        ipd: 0.0,
        projection: StereoProjection::Parallel { fov_y: 35f32.to_radians() },
        near: 0.02,
        far: 10.0,
    };
    let (mut img, _) = r.render(ctx, &rig, StereoMode::Mono, THUMB.0, THUMB.1)?;
    img.pop().context("the renderer returned no image")
}

/// The images side by side (all of the same height).
fn side_by_side(images: &[Image]) -> Image {
    let height = images.iter().map(|i| i.height).max().unwrap_or(0);
    let width: u32 = images.iter().map(|i| i.width).sum();
    let mut rgba = Vec::with_capacity((width * height * 4) as usize);
    for y in 0..height as usize {
        for img in images {
            let row = img.width as usize * 4;
            rgba.extend(img.rgba.get(y * row..(y + 1) * row).unwrap_or(&vec![0; row][..]));
        }
    }
    Image { width, height, rgba }
}

/// Parses `FROM:TO:STEP` into the angles it names (TO included when the steps land on it).
fn parse_angles(s: &str) -> Result<Vec<f32>> {
    let parts: Vec<&str> = s.split(':').collect();
    let [from, to, step] = parts.as_slice() else { bail!("--angles `{s}`: use FROM:TO:STEP, e.g. 0:150:10") };
    let num = |v: &str| v.trim().parse::<f32>().ok().filter(|x| x.is_finite());
    let (Some(from), Some(to), Some(step)) = (num(from), num(to), num(step)) else {
        bail!("--angles `{s}`: FROM, TO and STEP must be numbers")
    };
    if step <= 0.0 || to < from {
        bail!("--angles `{s}`: STEP must be positive and TO at least FROM");
    }
    let n = ((to - from) / step + 1e-4).floor() as usize + 1;
    if n > 1000 {
        bail!("--angles `{s}` names {n} angles; at most 1000");
    }
    Ok((0..n).map(|i| from + step * i as f32).collect())
}

/// One method's numbers at one pose.
struct Measure {
    volume: f64,
    near_area: f64,
    near_volume: f64,
    overlap_volume: f64,
    /// Interpenetration depth between body parts near the joint (metres): the thickness of
    /// the thickest doubly covered part, see [`penetration_depth`].
    penetration_depth: f64,
    /// Largest angle between the normals of two edge-adjacent triangles near the joint, degrees.
    crease_degrees: f64,
    closed: bool,
}

/// Area over squared longest edge below which a triangle counts as a sliver (an equilateral
/// triangle has 0.43; a right isosceles one 0.25).
const SLIVER: f64 = 0.05;

/// The largest angle between the normals of edge-adjacent triangles among `near`, slivers
/// left out.
fn largest_crease(mesh: &TriangleMesh, near: &[usize]) -> f64 {
    let mut edges: std::collections::HashMap<(u32, u32), Vec<DVec3>> = std::collections::HashMap::new();
    for &i in near {
        let Some(t) = mesh.triangles.get(i) else { continue };
        let [a, b, c] = t.map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default());
        let cross = (b - a).cross(c - a);
        // Slivers (the thin triangles marching tetrahedra leaves where the surface grazes a
        // cell corner) have arbitrary normals: they would report creases the surface lacks.
        let longest = (b - a).length_squared().max((c - b).length_squared()).max((a - c).length_squared());
        if 0.5 * cross.length() < SLIVER * longest {
            continue;
        }
        let Some(n) = cross.try_normalize() else { continue };
        for k in 0..3 {
            let (p, q) = (t[k], t[(k + 1) % 3]);
            edges.entry((p.min(q), p.max(q))).or_default().push(n);
        }
    }
    edges
        .values()
        .filter(|ns| ns.len() == 2)
        .map(|ns| ns[0].dot(ns[1]).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max)
}

/// How deep body parts pass into each other near the joint: the thickness of the thickest
/// doubly covered part (winding number ≥ 2), estimated as twice the largest distance from a
/// doubly covered grid point to the surface (the centre of an overlap lens is half its
/// thickness from either sheet). 0 when no grid point is covered twice; the grid spacing
/// bounds the resolution.
fn penetration_depth(mesh: &TriangleMesh, near: &[usize], overlapping: &[DVec3]) -> f64 {
    let tris: Vec<[DVec3; 3]> = near
        .iter()
        .filter_map(|&i| mesh.triangles.get(i))
        .map(|t| t.map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default()))
        .collect();
    let deepest = overlapping
        .iter()
        .map(|&p| {
            tris.iter().map(|&[a, b, c]| closest_on_triangle(p, a, b, c).distance(p)).fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    2.0 * deepest
}

/// Winding numbers of `mesh` at the points of a grid of spacing `h` inside the ball
/// (`centre`, `radius`): the signed count of surface crossings on a ray up +z. An outward
/// closed surface gives 1 inside, 0 outside, and 2 where the surface passes through itself.
fn winding_numbers(mesh: &TriangleMesh, centre: DVec3, radius: f64, h: f64) -> Vec<(DVec3, i32)> {
    // Only triangles over the ball's xy square can cross such a ray; bucket them in xy.
    let n = (2.0 * radius / h).ceil() as usize;
    let lo = centre - DVec3::splat(radius);
    let mut buckets: Vec<Vec<[DVec3; 3]>> = vec![Vec::new(); n * n];
    for t in &mesh.triangles {
        let v = t.map(|i| mesh.positions.get(i as usize).copied().unwrap_or_default());
        let (mn, mx) = (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]));
        if mx.z < lo.z {
            continue;
        }
        let cell = |x: f64, o: f64| ((x - o) / h).floor().clamp(-1.0, n as f64) as i64;
        let (x0, x1, y0, y1) = (cell(mn.x, lo.x), cell(mx.x, lo.x), cell(mn.y, lo.y), cell(mx.y, lo.y));
        for y in y0.max(0)..=y1.min(n as i64 - 1) {
            for x in x0.max(0)..=x1.min(n as i64 - 1) {
                buckets[y as usize * n + x as usize].push(v);
            }
        }
    }
    let mut out = Vec::new();
    // Cell centres, nudged by a small irrational offset so that rays miss the edges and
    // vertices of axis-aligned meshes.
    let jitter = DVec3::new(0.031_830_989, 0.014_142_136, 0.017_320_508) * h;
    for j in 0..n {
        for i in 0..n {
            let Some(tris) = buckets.get(j * n + i) else { continue };
            for k in 0..n {
                let p = lo + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h + jitter;
                if p.distance(centre) > radius {
                    continue;
                }
                let mut w = 0;
                for [a, b, c] in tris {
                    let nz = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
                    if nz == 0.0 {
                        continue;
                    }
                    // Barycentrics of p's xy in the triangle's xy projection.
                    let u = ((b.x - p.x) * (c.y - p.y) - (b.y - p.y) * (c.x - p.x)) / nz;
                    let v = ((c.x - p.x) * (a.y - p.y) - (c.y - p.y) * (a.x - p.x)) / nz;
                    let t = 1.0 - u - v;
                    if u < 0.0 || v < 0.0 || t < 0.0 {
                        continue;
                    }
                    if u * a.z + v * b.z + t * c.z > p.z {
                        w += if nz > 0.0 { 1 } else { -1 };
                    }
                }
                out.push((p, w));
            }
        }
    }
    out
}

fn measure(mesh: &TriangleMesh, joint: DVec3, radius: f64) -> Measure {
    let s = check(mesh);
    let mut near = Vec::new();
    let mut near_area = 0.0;
    for (i, t) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = t.map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default());
        if ((a + b + c) / 3.0).distance(joint) <= radius {
            near.push(i);
            near_area += 0.5 * (b - a).cross(c - a).length();
        }
    }
    let crease_degrees = largest_crease(mesh, &near);
    let h = radius / 12.0;
    let w = winding_numbers(mesh, joint, radius, h);
    let cube = h * h * h;
    let near_volume = w.iter().filter(|(_, w)| *w >= 1).count() as f64 * cube;
    let overlapping: Vec<DVec3> = w.iter().filter(|(_, w)| *w >= 2).map(|(p, _)| *p).collect();
    let overlap_volume = overlapping.len() as f64 * cube;
    // The surface nearest to a point inside the ball lies within twice the radius.
    let around: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&i| {
            let [a, b, c] = mesh.triangles[i].map(|v| mesh.positions.get(v as usize).copied().unwrap_or_default());
            closest_on_triangle(joint, a, b, c).distance(joint) <= 2.0 * radius
        })
        .collect();
    let penetration_depth = penetration_depth(mesh, &around, &overlapping);
    Measure {
        volume: s.volume,
        near_area,
        near_volume,
        overlap_volume,
        penetration_depth,
        crease_degrees,
        closed: s.is_watertight(),
    }
}

/// The implicit model's surface: every object polygonized on the grid, merged into one mesh.
fn implicit_mesh(body: &Body, pose: &Pose, cell: f64) -> Result<TriangleMesh> {
    let mut all = TriangleMesh { positions: Vec::new(), triangles: Vec::new() };
    for m in polygonize_body(&PosedBody::new(body, pose)?, cell) {
        let base = all.positions.len() as u32;
        all.positions.extend(&m.mesh.positions);
        all.triangles.extend(m.mesh.triangles.iter().map(|t| t.map(|v| v + base)));
    }
    Ok(all)
}

/// Runs `vistel skin-report`.
pub fn run(args: &SkinReportArgs) -> Result<()> {
    // Everything that can be wrong with the request is reported before any work.
    let mut sweeps = Vec::new();
    for name in &args.joints {
        let bone = Bone::from_name(name.trim()).with_context(|| format!("--joints: unknown joint `{name}`"))?;
        let (min, max) =
            bone.range(Motion::Flexion).with_context(|| format!("--joints: `{name}` has no flexion to sweep"))?;
        let angles = match &args.angles {
            Some(s) => parse_angles(s)?,
            None => (0..=6).map(|i| max.max(0.0) * i as f32 / 6.0).collect(),
        };
        if let Some(a) = angles.iter().find(|a| **a < min || **a > max) {
            bail!("--angles: {a}° is outside {name}'s flexion range {min}°..{max}°");
        }
        sweeps.push((bone, angles));
    }
    if sweeps.is_empty() {
        bail!("--joints: name at least one joint");
    }
    if !(args.cell.is_finite() && (0.004..=0.1).contains(&args.cell)) {
        bail!("--cell {}: use 0.004 to 0.1 m", args.cell);
    }
    if !(args.radius.is_finite() && args.radius > 0.0) {
        bail!("--radius {}: must be positive", args.radius);
    }
    crate::writable(&args.json)?;
    if let Some(p) = &args.markdown {
        crate::writable(p)?;
    }
    let gpu = match &args.thumbnails {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("--thumbnails {} cannot be created", dir.display()))?;
            crate::writable(&dir.join(".vistel-write-test"))?;
            let _ = std::fs::remove_file(dir.join(".vistel-write-test"));
            Some(GpuContext::headless(AdapterPreference::Cpu)?)
        }
        None => None,
    };

    let body = crate::avatar_cmd::load_body(&args.avatar)?;
    let clip = match &args.motion {
        Some(p) => {
            if args.every == 0 {
                bail!("--every 0: sample at least every frame (1)");
            }
            let clip = crate::avatar_cmd::MotionFile::load(p, &body)?;
            if clip.frame_count() == 0 {
                bail!("--motion {}: the clip has no frames", p.display());
            }
            Some((clip, args.every))
        }
        None => None,
    };
    let mut cases = Vec::new();
    match &clip {
        Some((clip, every)) => {
            for frame in (0..clip.frame_count()).step_by(*every) {
                let mut pose = clip.pose(frame)?;
                pose.root_position = Vec3::ZERO;
                pose.root_rotation = Quat::IDENTITY;
                cases.push(Case {
                    bones: sweeps.iter().map(|(b, _)| *b).collect(),
                    label: format!("frame {frame}"),
                    file_label: format!("frame{frame}"),
                    json: serde_json::json!({ "frame": frame }),
                    pose,
                });
            }
        }
        None => {
            for (bone, angles) in &sweeps {
                for &angle in angles {
                    let mut pose = Pose::rest(Vec3::ZERO);
                    pose.set_motion(*bone, Motion::Flexion, angle)?;
                    cases.push(Case {
                        bones: vec![*bone],
                        label: format!("{angle:.0}°"),
                        file_label: format!("{angle:.0}"),
                        json: serde_json::json!({ "motion": "flexion", "degrees": angle }),
                        pose,
                    });
                }
            }
        }
    }
    let skin = SkinnedMesh::new(&body, args.cell);
    let hybrid = Hybrid::new(&body, &skin);
    let rest_mesh = TriangleMesh { positions: skin.positions.clone(), triangles: skin.triangles.clone() };
    let rest_pose = Pose::rest(Vec3::ZERO);
    let rest_joints = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &rest_pose.rotations);
    let rest_implicit = implicit_mesh(&body, &rest_pose, args.cell)?;

    let mut rows = Vec::new();
    let mut md = String::from(
        "| joint | pose | method | volume vs rest | near the joint: volume | area | self-overlap | penetration | largest crease | closed |\n|---|---:|---|---:|---:|---:|---:|---:|---:|:---:|\n",
    );
    // The rest-pose measurements near each joint, made once and shared by all its poses.
    let mut rest = std::collections::HashMap::new();
    for (bone, _) in &sweeps {
        let joint = rest_joints.get(bone.index()).map(|a| Vec3::from(a.translation).as_dvec3()).unwrap_or_default();
        rest.insert(
            *bone,
            (joint, measure(&rest_mesh, joint, args.radius), measure(&rest_implicit, joint, args.radius)),
        );
    }
    for case in &cases {
        let t = bone_transforms(&body, &case.pose);
        let positions = |p: Vec<DVec3>| TriangleMesh { positions: p, triangles: skin.triangles.clone() };
        let meshes = [
            ("lbs", positions(skin.skin(&t).0)),
            ("dqs", positions(skin.skin_dual_quaternion(&t).0)),
            ("hybrid", hybrid.mesh(&body, &skin, &case.pose, args.cell).mesh),
            ("implicit", implicit_mesh(&body, &case.pose, args.cell)?),
        ];
        for bone in &case.bones {
            let Some((joint_rest, rest_skin, rest_imp)) = rest.get(bone) else { continue };
            let (q, d) = t.get(bone.index()).copied().unwrap_or((DQuat::IDENTITY, DVec3::ZERO));
            let joint = q * *joint_rest + d;
            if let (Some(ctx), Some(dir)) = (&gpu, &args.thumbnails) {
                let images = METHODS
                    .iter()
                    .map(|m| thumbnail(ctx, &body, &skin, &hybrid, args.cell, &case.pose, *bone, joint.as_vec3(), m))
                    .collect::<Result<Vec<_>>>()?;
                let name = format!("{}-{}.png", bone.name(), case.file_label);
                crate::render::save(&side_by_side(&images), &dir.join(name))?;
            }
            for (method, mesh) in &meshes {
                let rest = if *method == "implicit" { rest_imp } else { rest_skin };
                let m = measure(mesh, joint, args.radius);
                let vol = 100.0 * (m.volume / rest.volume - 1.0);
                let area = 100.0 * (m.near_area / rest.near_area.max(1e-12) - 1.0);
                let near = 100.0 * (m.near_volume / rest.near_volume.max(1e-12) - 1.0);
                let overlap = m.overlap_volume * 1e6;
                md.push_str(&format!(
                    "| {} | {} | {method} | {vol:+.3}% | {near:+.2}% | {area:+.2}% | {overlap:.1} cm³ | {:.1} cm | {:.0}° | {} |\n",
                    bone.name(),
                    case.label,
                    m.penetration_depth * 100.0,
                    m.crease_degrees,
                    if m.closed { "yes" } else { "no" }
                ));
                let mut row = serde_json::json!({
                    "joint": bone.name(), "method": method,
                    "volume_m3": m.volume, "volume_change_percent": vol,
                    "near_joint_area_m2": m.near_area, "near_joint_area_change_percent": area,
                    "near_joint_volume_m3": m.near_volume, "near_joint_volume_change_percent": near,
                    "self_overlap_m3": m.overlap_volume, "penetration_depth_m": m.penetration_depth,
                    "largest_crease_degrees": m.crease_degrees,
                    "closed_manifold": m.closed,
                });
                if let (Some(obj), serde_json::Value::Object(extra)) = (row.as_object_mut(), &case.json) {
                    obj.extend(extra.clone());
                }
                rows.push(row);
            }
        }
        tracing::info!("{}: measured", case.label);
    }
    let report = serde_json::json!({
        "avatar": args.avatar, "cell_m": args.cell, "radius_m": args.radius,
        "methods": METHODS, "rows": rows,
    });
    std::fs::write(&args.json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", args.json.display()))?;
    if let Some(p) = &args.markdown {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    print!("{md}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{measure, parse_angles};
    use glam::DVec3;
    use vistel_polygonize::TriangleMesh;

    /// The cube [-1, 1]³, outward (counter-clockwise seen from outside).
    fn cube() -> TriangleMesh {
        let positions =
            (0..8).map(|i| DVec3::new([-1.0, 1.0][i & 1], [-1.0, 1.0][(i >> 1) & 1], [-1.0, 1.0][i >> 2])).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let triangles = quads.iter().flat_map(|[a, b, c, d]| [[*a, *b, *c], [*a, *c, *d]]).collect();
        TriangleMesh { positions, triangles }
    }

    #[test]
    fn winding_volumes_match_the_exact_ball_volumes() {
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 0.5f64.powi(3);
        let m = measure(&cube(), DVec3::ZERO, 0.5);
        assert!((m.volume - 8.0).abs() < 1e-12 && m.closed);
        assert!((m.near_volume / ball - 1.0).abs() < 0.03, "{} vs {ball}", m.near_volume);
        assert_eq!((m.overlap_volume, m.penetration_depth), (0.0, 0.0));
        // The cube's edges are right angles; its face diagonals are flat.
        let all: Vec<usize> = (0..12).collect();
        assert!((super::largest_crease(&cube(), &all) - 90.0).abs() < 1e-9);
        assert_eq!(super::largest_crease(&cube(), &[0, 1]), 0.0);
        // Centred on the top face: half the ball is inside.
        let half = measure(&cube(), DVec3::new(0.1, -0.2, 1.0), 0.5);
        assert!((half.near_volume / (ball / 2.0) - 1.0).abs() < 0.06, "{}", half.near_volume);
        // A surface passing through itself (two copies, one shifted) overlaps where both enclose.
        let mut two = cube();
        let shifted: Vec<DVec3> = two.positions.iter().map(|p| *p + DVec3::new(1.0, 0.0, 0.0)).collect();
        two.triangles.extend(cube().triangles.iter().map(|t| t.map(|v| v + 8)));
        two.positions.extend(shifted);
        let m = measure(&two, DVec3::new(0.5, 0.0, 0.0), 0.3);
        let small = 4.0 / 3.0 * std::f64::consts::PI * 0.3f64.powi(3);
        assert!((m.overlap_volume / small - 1.0).abs() < 0.04, "{} vs {small}", m.overlap_volume);
        // The two cubes overlap in the slab 0 ≤ x ≤ 1: one unit deep.
        assert!((m.penetration_depth - 1.0).abs() < 0.05, "depth {}", m.penetration_depth);
        // Shifted by 1.8 they overlap 0.2 deep.
        let mut thin = cube();
        thin.positions.extend(cube().positions.iter().map(|p| *p + DVec3::new(1.8, 0.0, 0.0)));
        thin.triangles.extend(cube().triangles.iter().map(|t| t.map(|v| v + 8)));
        let m = measure(&thin, DVec3::new(0.9, 0.0, 0.0), 0.3);
        assert!((m.penetration_depth - 0.2).abs() < 0.05, "depth {}", m.penetration_depth);
    }

    #[test]
    fn angle_ranges_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_angles("0:150:50").expect("parses"), vec![0.0, 50.0, 100.0, 150.0]);
        assert_eq!(parse_angles("10:10:5").expect("parses"), vec![10.0]);
        for bad in ["0:150", "a:1:1", "0:10:0", "10:0:1", "0:1e9:0.001", "0:nan:1"] {
            assert!(parse_angles(bad).is_err(), "{bad}");
        }
    }
}
