//! `vistel raytrace`: an exact ray trace of the posed avatar or of a blended arm (paper §4).

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::{DQuat, DVec3, DVec4};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use vistel_avatar::{Pose, PosedBody};
use vistel_field::{Attributes, BlendCentre, Density, ImplicitObject, ModifiedPolyblob, PointOffset, TriMesh, shapes};
use vistel_humanoid::{Bone, Motion};
use vistel_raytrace::Traceable;

/// What the demo shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Subject {
    /// The avatar of `--avatar`, posed (its left elbow flexed by `--flex`).
    Avatar,
    /// A single blended arm (upper arm, forearm and an elbow bone).
    Arm,
}

/// Options of `vistel raytrace`.
#[derive(Debug, Args)]
pub struct RaytraceArgs {
    /// Output PNG file.
    #[arg(long, default_value = "vistel-raytrace.png")]
    pub out: PathBuf,
    /// Image size as WxH.
    #[arg(long, default_value = "480x360", value_parser = crate::parse_size)]
    pub size: (u32, u32),
    /// Elbow flexion in degrees (0 = straight arm, at most 150).
    #[arg(long, default_value_t = 100.0)]
    pub flex: f64,
    /// What to ray-trace.
    #[arg(long, value_enum, default_value_t = Subject::Avatar)]
    pub subject: Subject,
    /// The avatar of `--subject avatar`: `procedural`, a body TOML file, or a skinned glTF
    /// figure (.gltf/.glb).
    #[arg(long, default_value = "procedural")]
    pub avatar: String,
    /// Frame a close-up of one joint of the posed avatar instead of the whole subject: a bone
    /// name (`leftLowerArm` is the left elbow, `leftUpperArm` the left shoulder).
    #[arg(long, value_parser = parse_bone)]
    pub focus: Option<Bone>,
    /// Width of the close-up's view at the joint, metres.
    #[arg(long, default_value_t = 0.4, requires = "focus")]
    pub focus_size: f64,
}

fn parse_bone(s: &str) -> std::result::Result<Bone, String> {
    Bone::from_name(s).ok_or_else(|| format!("unknown bone `{s}` (VRM humanoid names, e.g. leftLowerArm)"))
}

const THRESHOLD: f64 = 0.5;

/// A limb of `length` and radius `r` from `from` along `dir`, coloured `color`, as a modified
/// polyblob with centres at a quarter and three quarters of its length.
fn limb(name: &str, from: DVec3, dir: DVec3, length: f64, r: f64, color: DVec4) -> Result<ModifiedPolyblob> {
    let base = shapes::limb(name, length, r, 4)?;
    let rot = DQuat::from_rotation_arc(DVec3::Y, dir.normalize());
    let pos: Vec<DVec3> = base.positions().iter().map(|&p| from + rot * p).collect();
    let attrs: Vec<Attributes> = base.attributes().iter().map(|a| Attributes { color, ..*a }).collect();
    let w = TriMesh::with_attributes(name, pos, base.triangles().to_vec(), attrs)?;
    let centres =
        [0.25, 0.75].map(|k| BlendCentre { position: from + dir.normalize() * (k * length), density: Density::Wyvill });
    Ok(ModifiedPolyblob::new(w, &centres, THRESHOLD, 0.2 * length)?)
}

/// The arm: upper arm (sleeve blue) and forearm (skin) blending at the elbow, with the
/// olecranon as a bone primitive near the skin.
pub fn arm(flex_degrees: f64) -> Result<ImplicitObject> {
    if !(0.0..=150.0).contains(&flex_degrees) {
        bail!("--flex {flex_degrees} is outside the elbow's range 0..=150 degrees");
    }
    let elbow = DVec3::ZERO;
    let upper_dir = DVec3::X;
    let flex = flex_degrees.to_radians();
    let fore_dir = DVec3::new(flex.cos(), flex.sin(), 0.0);
    let upper = limb("upper arm", elbow - upper_dir * 0.30, upper_dir, 0.30, 0.055, DVec4::new(0.18, 0.30, 0.62, 1.0))?;
    let fore = limb("forearm", elbow, fore_dir, 0.27, 0.045, DVec4::new(0.87, 0.64, 0.52, 1.0))?;
    let bone_at = elbow - (upper_dir + fore_dir).normalize_or(DVec3::NEG_Y) * 0.035;
    let bone =
        PointOffset::new(bone_at, 0.06, Density::Wyvill, Attributes::with_color(DVec4::new(0.9, 0.7, 0.6, 1.0)))?;
    Ok(ImplicitObject::new("arm", THRESHOLD)?.with(Arc::new(upper)).with(Arc::new(fore)).with(Arc::new(bone)))
}

/// A camera in front (+Z, slightly right and above) that frames `b` in a 35° view.
fn framing(b: vistel_field::Aabb, width: u32, height: u32) -> vistel_scene::EyeView {
    let fov = 35f32.to_radians();
    let aspect = width as f32 / height as f32;
    let tan_half = (0.5 * fov).tan() as f64;
    let size = b.size();
    let fit = (0.5 * size.y).max(0.5 * size.x / aspect as f64) / tan_half + 0.5 * size.z;
    let target = b.center();
    let eye = target + DVec3::new(0.15, 0.12, 1.0).normalize() * fit * 1.1;
    let rig = vistel_scene::StereoRig {
        pose: vistel_scene::CameraPose::look_at(eye.as_vec3(), target.as_vec3()),
        ipd: 0.0,
        projection: vistel_scene::StereoProjection::Parallel { fov_y: fov },
        near: 0.05,
        far: 100.0,
    };
    rig.eye(vistel_scene::Eye::Centre, aspect)
}

/// `vistel raytrace`.
pub fn run(args: &RaytraceArgs) -> Result<()> {
    let (w, h) = args.size;
    let start = Instant::now();
    if !(args.focus_size.is_finite() && args.focus_size > 0.01 && args.focus_size < 10.0) {
        bail!("--focus-size {} must lie between 0.01 and 10 metres", args.focus_size);
    }
    if args.focus.is_some() && args.subject == Subject::Arm {
        bail!("--focus frames a joint of the avatar (`--subject avatar`)");
    }
    let mut focus = None;
    let subject: Box<dyn Traceable> = match args.subject {
        Subject::Arm => Box::new(arm(args.flex)?),
        Subject::Avatar => {
            let body = crate::avatar_cmd::load_body(&args.avatar)?;
            let mut pose = Pose::rest(glam::Vec3::ZERO);
            pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, args.flex as f32)?;
            pose.set_motion(Bone::RightUpperArm, Motion::Abduction, 20.0)?;
            pose.set_motion(Bone::LeftUpperArm, Motion::Abduction, 60.0)?;
            let posed = PosedBody::new(&body, &pose)?;
            if let Some(bone) = args.focus {
                let at = posed.joint_centre(bone);
                let half = DVec3::splat(0.5 * args.focus_size);
                focus = Some(vistel_field::Aabb::new(at - half, at + half));
            }
            Box::new(posed)
        }
    };
    let build = start.elapsed();
    let eye = framing(focus.unwrap_or_else(|| subject.bounds()), w, h);
    let sky = glam::Vec3::new(0.80, 0.84, 0.90);
    let px = vistel_raytrace::trace(subject.as_ref(), &eye, w, h, &vistel_scene::Lighting::default(), 0.6, sky).rgba;
    let traced = start.elapsed() - build;
    image::save_buffer(&args.out, &px, w, h, image::ColorType::Rgba8)
        .with_context(|| format!("writing {}", args.out.display()))?;
    tracing::info!(
        "wrote {} ({w}x{h}): built in {:.1} ms, exact ray trace in {:.2} s on {} threads",
        args.out.display(),
        build.as_secs_f64() * 1e3,
        traced.as_secs_f64(),
        rayon::current_num_threads()
    );
    Ok(())
}
