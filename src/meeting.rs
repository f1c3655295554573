//! The meeting scene: the room, and a participant seated on each chair.
//!
//! Participants are an avatar in a seated pose, polygonized on the CPU the paper's way
//! (retained faces, joint regions from the baked grids, zippered seams), as the live
//! meeting's mesher does; `add_participant` is the whole-object reference polygonization.

use anyhow::{Context, Result};
use glam::{DVec3, DVec4, Quat, Vec3};
use std::time::Instant;
use vistel_avatar::gestures::WAVE_SECONDS;
use vistel_avatar::{BakedBody, Body, Gestures, GridSettings, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{DrawnSurfaces, Layout, ShadedMesh, polygonize_body, simplify};
use vistel_scene::{Material, Mesh, Scene, Seat, Vertex, add_name_card, meeting_room};

/// The overview camera: standing behind the first seat, looking at the table.
pub fn overview_camera() -> vistel_scene::CameraPose {
    vistel_scene::CameraPose::look_at(Vec3::new(0.0, 1.45, 2.4), Vec3::new(0.0, 0.72, -0.4))
}

/// The default stereo rig for eye images of `w × h`: the overview camera, 63 mm between the
/// eyes, off-axis through a 70-inch screen (VISTEL's) viewed from 1.3 m.
pub fn overview_rig(w: u32, h: u32) -> vistel_scene::StereoRig {
    use vistel_scene::{PhysicalScreen, StereoProjection};
    let screen = PhysicalScreen::with_aspect(PhysicalScreen::VISTEL_70_INCH.width, w as f32 / h.max(1) as f32, 1.3);
    vistel_scene::StereoRig {
        pose: overview_camera(),
        ipd: 0.063,
        projection: StereoProjection::OffAxis(screen),
        near: 0.05,
        far: 40.0,
    }
}

/// Default display names of the seats.
pub const NAMES: [&str; 16] = [
    "Ada", "Grace", "Alan", "Edsger", "Barbara", "Donald", "Frances", "Ken", "Margaret", "Dennis", "Radia", "John",
    "Hedy", "Niklaus", "Karen", "Tim",
];

/// Grid cell of the CPU reference polygonization of participants (metres).
pub const PARTICIPANT_CELL: f64 = 0.02;

/// A relaxed seated pose on `seat`, varied a little by `k`, with extra `flex` requests.
pub fn seated_pose(body: &Body, seat: &Seat, k: usize, flex: &[(Bone, Motion, f32)]) -> Result<Pose> {
    let hips = body.skeleton.joints()[0].offset;
    let mut pose = Pose::default();
    let yaw = seat.facing.x.atan2(seat.facing.z);
    pose.root_rotation = Quat::from_rotation_y(yaw);
    // Hips just above the cushion.
    pose.root_position = seat.hips + Vec3::Y * 0.03 - pose.root_rotation * hips;
    let wobble = (k as f32 * 1.7).sin();
    for (bone, motion, deg) in [
        (Bone::LeftUpperLeg, Motion::Flexion, 88.0),
        (Bone::RightUpperLeg, Motion::Flexion, 88.0),
        (Bone::LeftLowerLeg, Motion::Flexion, 85.0),
        (Bone::RightLowerLeg, Motion::Flexion, 85.0),
        (Bone::LeftUpperArm, Motion::Abduction, 12.0),
        (Bone::RightUpperArm, Motion::Abduction, 12.0),
        (Bone::LeftUpperArm, Motion::Flexion, 30.0 + 10.0 * wobble),
        (Bone::RightUpperArm, Motion::Flexion, 30.0 - 10.0 * wobble),
        (Bone::LeftLowerArm, Motion::Flexion, 70.0),
        (Bone::RightLowerArm, Motion::Flexion, 70.0),
        (Bone::Head, Motion::Twist, 15.0 * wobble),
        (Bone::Neck, Motion::Flexion, 8.0),
    ] {
        pose.set_motion(bone, motion, deg)?;
    }
    for &(bone, motion, deg) in flex {
        pose.set_motion(bone, motion, deg)?;
    }
    Ok(pose)
}

/// A posed body polygonized the paper's way and made ready to draw, as the meeting draws
/// it: each region by marching cubes, its vertices refined ([`DrawnSurfaces`]), then the
/// zippered skin's short edges collapsed ([`simplify::for_display`]); and how many seams
/// stayed open.
pub fn skin_for_display(body: &Body, layout: &Layout, posed: &PosedBody) -> (Vec<ShadedMesh>, usize) {
    // Shaded after the collapse (the vertices it removes are never shaded): the same skin
    // as `simplify::for_display` of `polygonize_regions_with`'s. (The live client makes its
    // participants' skins in batches, `crate::mesher`.)
    let item = vistel_polygonize::BatchItem { body, layout, posed, avatar: 0 };
    let surfaces = DrawnSurfaces { share: simplify::DEFAULT_SHARE };
    let made = vistel_polygonize::polygonize_regions_batch_for_display(&[item], &surfaces, simplify::DEFAULT_SHARE)
        .pop()
        .unwrap_or_default();
    (made.meshes, made.unmatched_loops)
}

/// Converts a polygonized object into a render mesh.
pub fn render_mesh(m: &ShadedMesh) -> Mesh {
    render_vertices(&m.mesh.positions, &m.normals, &m.colors, &m.mesh.triangles)
}

/// All objects of a polygonized participant as one render mesh (per frame: no transform,
/// the vertices are converted once).
pub fn participant_mesh(objects: &[ShadedMesh]) -> Mesh {
    let mut out = Mesh::default();
    for m in objects {
        let part = render_mesh(m);
        let base = out.vertices.len() as u32;
        out.vertices.extend(part.vertices);
        out.indices.extend(part.indices.iter().map(|i| i + base));
    }
    out
}

/// A render mesh (f32, no texture coordinates) from per-vertex positions, normals, colours.
pub fn render_vertices(positions: &[DVec3], normals: &[DVec3], colors: &[DVec4], triangles: &[[u32; 3]]) -> Mesh {
    let vertices = positions
        .iter()
        .zip(normals)
        .zip(colors)
        .map(|((p, n), c)| Vertex {
            position: p.as_vec3().to_array(),
            normal: n.as_vec3().to_array(),
            uv: [0.0, 0.0],
            color: c.as_vec4().to_array(),
        })
        .collect();
    Mesh { vertices, indices: triangles.iter().flatten().copied().collect() }
}

/// Polygonizes a posed body whole (each object on one grid over its bounds: the reference,
/// used for close-ups) and places its objects in `scene`.
pub fn add_participant(scene: &mut Scene, posed: &PosedBody, material: usize) -> usize {
    let meshes = polygonize_body(posed, PARTICIPANT_CELL);
    let mut triangles = 0;
    for m in &meshes {
        triangles += m.mesh.triangles.len();
        let mesh = scene.add_mesh(render_mesh(m));
        scene.place(mesh, material, glam::Mat4::IDENTITY);
    }
    triangles
}

/// How the participants move.
#[derive(Debug, Clone, Default)]
pub struct Liveliness {
    /// Time into the meeting (seconds) for the procedural gestures; `None` for still poses.
    pub time: Option<f32>,
    /// Participants (by seat) waving at that time.
    pub waving: Vec<usize>,
    /// An upper-body pose from a motion clip for the first participant.
    pub first_upper_body: Option<Pose>,
    /// Skin participants by skinning this rest-pose mesh (the baselines) instead of
    /// polygonizing the implicit surface.
    pub lbs: Option<std::sync::Arc<vistel_polygonize::SkinnedMesh>>,
    /// With `lbs`: blend dual quaternions instead of matrices.
    pub dual_quaternion: bool,
    /// Level of detail by projected size (the polygonized skins only): each participant at
    /// the coarsest cell of [`crate::lod::STEPS`] that this view shows small enough.
    pub lod: Option<crate::lod::LodView>,
}

/// A skinned participant (linear-blend, or dual-quaternion when `dual`) as a render mesh.
pub fn skinned_mesh(body: &Body, skin: &vistel_polygonize::SkinnedMesh, pose: &Pose, dual: bool) -> Mesh {
    let t = vistel_polygonize::bone_transforms(body, pose);
    let (pos, nor) = if dual { skin.skin_dual_quaternion(&t) } else { skin.skin(&t) };
    render_vertices(&pos, &nor, &skin.colors, &skin.triangles)
}

/// The upper body (spine, arms, head) of `clip_pose` on the seated `pose`.
pub fn with_upper_body(pose: &Pose, clip_pose: &Pose) -> Pose {
    use vistel_humanoid::ALL;
    let mut out = *pose;
    for b in ALL {
        let upper = matches!(b, Bone::Spine | Bone::Chest | Bone::UpperChest | Bone::Neck | Bone::Head)
            || b.name().contains("Arm")
            || b.name().contains("Shoulder")
            || b.name().contains("Hand");
        if upper {
            out.rotations[b.index()] = clip_pose.rotations[b.index()];
        }
    }
    out
}

/// The room with `n` seated participants, names from `names` (defaults after them), and
/// extra `flex` requests applied to the first participant.
pub fn meeting(body: &Body, n: usize, names: &[String], flex: &[(Bone, Motion, f32)]) -> Result<Scene> {
    meeting_at(body, n, names, flex, &Liveliness::default())
}

/// [`meeting`] with gestures, waves and motion-clip playback.
pub fn meeting_at(
    body: &Body,
    n: usize,
    names: &[String],
    flex: &[(Bone, Motion, f32)],
    live: &Liveliness,
) -> Result<Scene> {
    let mut scene = meeting_room(n);
    populate(&mut scene, body, names, flex, live)?;
    Ok(scene)
}

/// Seats a participant on every seat of `scene` (with a name card each).
pub fn populate(
    scene: &mut Scene,
    body: &Body,
    names: &[String],
    flex: &[(Bone, Motion, f32)],
    live: &Liveliness,
) -> Result<()> {
    let n = scene.seats.len();
    let skin = scene.add_material(Material { roughness: 0.7, ..Material::matte("avatar", Vec3::ONE) });
    let t = Instant::now();
    let mut triangles = 0;
    let mut open_seams = 0;
    // The paper's polygonization, as the live meeting makes it: each segment's own faces
    // moved with its bone, the joint regions polygonized from the field baked once into the
    // joint boxes, and the two zippered together.
    let grids = match &live.lbs {
        Some(_) => None,
        None => Some(BakedBody::bake(body, &GridSettings::default(), &|_, _| {})?),
    };
    // The regions' layout per level of detail, made when a participant first needs it.
    let mut layouts: Vec<Option<Layout>> = vec![None; crate::lod::STEPS.len()];
    for (k, seat) in scene.seats.clone().iter().enumerate() {
        let extra = if k == 0 { flex } else { &[] };
        let mut pose = seated_pose(body, seat, k, extra).with_context(|| format!("posing participant {k}"))?;
        if k == 0
            && let Some(clip) = &live.first_upper_body
        {
            pose = with_upper_body(&pose, clip);
        }
        if let Some(t) = live.time {
            let mut g = Gestures::new(k as u32 + 1);
            if live.waving.contains(&k) {
                g.wave(t - WAVE_SECONDS / 2.0);
            }
            pose = g.apply(&pose, t);
        }
        match &live.lbs {
            Some(lbs) => {
                let mesh = skinned_mesh(body, lbs, &pose, live.dual_quaternion);
                triangles += mesh.triangle_count();
                let id = scene.add_mesh(mesh);
                scene.place(id, skin, glam::Mat4::IDENTITY);
            }
            None => {
                let grids = grids.as_ref().expect("baked without lbs");
                let level =
                    live.lod.map_or(0, |v| v.level(PARTICIPANT_CELL, crate::lod::participant_centre(body, &pose)));
                let cell = crate::lod::cell_of(PARTICIPANT_CELL, level);
                let layout = layouts[level].get_or_insert_with(|| Layout::new(body, cell));
                let posed = PosedBody::with_grids(body, grids, &pose)?;
                let (shown, open) = skin_for_display(body, layout, &posed);
                open_seams += open;
                for m in &shown {
                    triangles += m.mesh.triangles.len();
                    let mesh = scene.add_mesh(render_mesh(m));
                    scene.place(mesh, skin, glam::Mat4::IDENTITY);
                }
            }
        }
        let name = names.get(k).map(String::as_str).unwrap_or(NAMES[k % NAMES.len()]);
        add_name_card(scene, seat, name);
    }
    let how = match (&live.lbs, live.dual_quaternion) {
        (Some(_), false) => "linear-blend skinned",
        (Some(_), true) => "dual-quaternion skinned",
        (None, _) => "polygonized",
    };
    tracing::info!("{n} participants {how} on the CPU in {:.2} s ({triangles} triangles)", t.elapsed().as_secs_f64());
    if open_seams > 0 {
        tracing::warn!("{open_seams} region seams did not close: the skins have holes there");
    }
    Ok(())
}

/// The meeting room seating `names` (in order), each seat with its name card and an empty
/// mesh slot for the participant's skin, filled per frame with
/// `SceneRenderer::set_mesh(slots[k], …)`.
pub struct RoomScene {
    /// The scene.
    pub scene: Scene,
    /// Scene mesh index of each seat's participant.
    pub slots: Vec<usize>,
    /// Who sits where.
    pub names: Vec<String>,
}

/// Builds a [`RoomScene`] for `names` (at least one seat, at most 16).
pub fn room_scene(names: &[String]) -> RoomScene {
    let n = names.len().clamp(1, 16);
    let mut scene = meeting_room(n);
    let material = scene.add_material(Material { roughness: 0.7, ..Material::matte("avatar", Vec3::ONE) });
    let mut slots = Vec::new();
    for (k, seat) in scene.seats.clone().iter().enumerate() {
        let id = scene.add_mesh(Mesh::default());
        scene.place(id, material, glam::Mat4::IDENTITY);
        slots.push(id);
        let name = names.get(k).map(String::as_str).unwrap_or(NAMES[k % NAMES.len()]);
        add_name_card(&mut scene, seat, name);
    }
    RoomScene { scene, slots, names: names.iter().take(n).cloned().collect() }
}

/// Height of the table top's centre, where the cameras look.
const TABLE_TARGET: Vec3 = Vec3::new(0.0, 0.8, 0.0);

/// The view from the eyes of someone seated in `pose`: between the eyes, looking at the
/// table's centre.
pub fn seat_camera(body: &Body, pose: &Pose) -> vistel_scene::CameraPose {
    let joints = body.skeleton.forward_kinematics(pose.root_position, pose.root_rotation, &pose.rotations);
    let head = joints[Bone::Head.index()];
    let facing = (pose.root_rotation * Vec3::Z).normalize_or(Vec3::Z);
    let eye = Vec3::from(head.translation) + Vec3::Y * 0.09 + facing * 0.1;
    let target = Vec3::new(TABLE_TARGET.x, eye.y - 0.25, TABLE_TARGET.z);
    vistel_scene::CameraPose::look_at(eye, target)
}

/// An orbit camera around the table: `yaw` and `pitch` in radians (yaw 0 looks along −Z
/// from the +Z side, like [`overview_camera`]), `distance` in metres.
pub fn orbit_camera(yaw: f32, pitch: f32, distance: f32) -> vistel_scene::CameraPose {
    let pitch = pitch.clamp(-0.2, 1.45);
    let d = distance.clamp(0.5, 8.0);
    let offset = Vec3::new(yaw.sin() * pitch.cos(), pitch.sin(), yaw.cos() * pitch.cos()) * d;
    vistel_scene::CameraPose::look_at(TABLE_TARGET + offset, TABLE_TARGET)
}
