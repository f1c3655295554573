//! `vistel render`: a headless image of the meeting room.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};
use vistel_gpu::{AdapterPreference, GpuContext, Image, SceneRenderer, StereoMode};
use vistel_scene::{PhysicalScreen, StereoProjection, StereoRig, meeting_room};

/// Projection of the two eyes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Projection {
    /// Asymmetric frusta through a physical screen's edges (zero parallax at the screen).
    OffAxis,
    /// Parallel eye axes (zero parallax at infinity).
    Parallel,
}

/// Skinning methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Skinning {
    /// Implicit muscle and skin, polygonized each frame.
    Implicit,
    /// Linear-blend skinning (baseline).
    Lbs,
    /// Dual-quaternion skinning (baseline).
    Dqs,
}

/// Options of `vistel render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The participants' avatar: `procedural` (the built-in human), a body description file
    /// (TOML), or a skinned glTF figure (.gltf/.glb, e.g. CesiumMan).
    #[arg(long, default_value = "procedural")]
    pub avatar: String,
    /// Number of participants around the table (0–16).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(0..=16))]
    pub participants: u32,
    /// Display names for the seats, comma-separated (defaults fill the rest).
    #[arg(long, value_delimiter = ',')]
    pub names: Vec<String>,
    /// Pose the first participant's joints: `<joint>[.<motion>]=<degrees>`, e.g.
    /// `leftElbow=120`, `rightShoulder=150`, `head.twist=30` (repeatable).
    #[arg(long = "flex", value_name = "JOINT=DEGREES")]
    pub flex: Vec<String>,
    /// Time in seconds: into `--motion` for the first participant, and into the meeting for
    /// everyone's procedural gestures (breathing, looking around, nods, talking hands).
    #[arg(long, conflicts_with = "frame")]
    pub time: Option<f32>,
    /// Seats (0-based, comma-separated) that wave at `--time`.
    #[arg(long, value_delimiter = ',', requires = "time")]
    pub wave: Vec<usize>,
    /// A motion clip whose upper body the first participant takes: BVH (e.g. the CMU clips in
    /// /usr/share/assimp/models/BVH/) or a glTF file's animation (e.g. CesiumMan's walk).
    #[arg(long)]
    pub motion: Option<PathBuf>,
    /// Frame of `--motion` to show (instead of `--time`).
    #[arg(long, requires = "motion")]
    pub frame: Option<usize>,
    /// Output layout: mono, sbs, sbs-half, top-bottom, anaglyph, interleaved, separate.
    #[arg(long, default_value = "mono", value_parser = parse_mode)]
    pub stereo: StereoMode,
    /// Size of one eye's image, WxH.
    #[arg(long, default_value = "640x360", value_parser = crate::parse_size)]
    pub size: (u32, u32),
    /// Eye projection.
    #[arg(long, value_enum, default_value_t = Projection::OffAxis)]
    pub projection: Projection,
    /// Inter-pupillary distance in metres.
    #[arg(long, default_value_t = 0.063)]
    pub ipd: f32,
    /// Physical screen width in metres (off-axis projection).
    #[arg(long, default_value_t = PhysicalScreen::VISTEL_70_INCH.width)]
    pub screen_width: f32,
    /// Viewer distance from the screen in metres (off-axis projection; VISTEL viewed its
    /// 70-inch screen from about 2 m, 1.3 m gives a wider view of the room).
    #[arg(long, default_value_t = 1.3)]
    pub viewer_distance: f32,
    /// Vertical field of view in degrees (parallel projection).
    #[arg(long, default_value_t = 50.0)]
    pub fov: f32,
    /// How participants' skin is made: `implicit` (the paper's model, polygonized), `lbs`
    /// (linear-blend skinning of the rest-pose mesh, the familiar baseline) or `dqs`
    /// (dual-quaternion skinning of the same mesh).
    #[arg(long, value_enum, default_value_t = Skinning::Implicit)]
    pub skinning: Skinning,
    /// Level of detail by projected size (polygonized skins): each participant at the
    /// coarsest of 1, 1.5 and 2 cells whose cell appears no larger than this many pixels in
    /// the left eye; off when not given.
    #[arg(long, value_parser = vistel::lod::parse_max_pixels)]
    pub lod: Option<f32>,
    /// A room assembled from glTF pieces by a layout file (e.g. assets/room/kenney.json,
    /// which uses the Kenney kit in ../shared/assets/room) instead of the built-in room.
    #[arg(long)]
    pub room: Option<PathBuf>,
    /// Output PNG; with `--stereo separate`, `<name>-left.png` and `<name>-right.png`.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses a stereo layout name (for clap).
pub(crate) fn parse_mode(s: &str) -> Result<StereoMode, String> {
    s.parse()
}

/// Builds the stereo rig from the options, checking them.
pub fn rig(args: &RenderArgs) -> Result<StereoRig> {
    let (w, h) = args.size;
    if !(args.ipd.is_finite() && (0.0..=0.2).contains(&args.ipd)) {
        bail!("--ipd {} must be between 0 and 0.2 m", args.ipd);
    }
    let projection = match args.projection {
        Projection::OffAxis => {
            if !(args.screen_width.is_finite()
                && args.screen_width > 0.01
                && args.viewer_distance.is_finite()
                && args.viewer_distance > 0.05)
            {
                bail!("--screen-width and --viewer-distance must be positive distances in metres");
            }
            StereoProjection::OffAxis(PhysicalScreen::with_aspect(
                args.screen_width,
                w as f32 / h as f32,
                args.viewer_distance,
            ))
        }
        Projection::Parallel => {
            if !(args.fov.is_finite() && (1.0..=170.0).contains(&args.fov)) {
                bail!("--fov {} must be between 1 and 170 degrees", args.fov);
            }
            StereoProjection::Parallel { fov_y: args.fov.to_radians() }
        }
    };
    Ok(StereoRig { pose: vistel::meeting::overview_camera(), ipd: args.ipd, projection, near: 0.05, far: 40.0 })
}

/// Writes an image as PNG.
pub fn save(img: &Image, path: &Path) -> Result<()> {
    image::save_buffer(path, &img.rgba, img.width, img.height, image::ColorType::Rgba8)
        .with_context(|| format!("writing {}", path.display()))
}

/// `<stem>-left.png` / `<stem>-right.png` next to `out`.
pub fn eye_path(out: &Path, eye: &str) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "frame".into());
    out.with_file_name(format!("{stem}-{eye}.png"))
}

/// Writes a frame's image(s): one to `out`, or two (separate eyes) beside it as
/// `<stem>-left.png` and `<stem>-right.png`; returns the paths written.
pub fn save_images(images: &[Image], out: &Path) -> Result<Vec<PathBuf>> {
    let paths: Vec<PathBuf> =
        if images.len() == 2 { vec![eye_path(out, "left"), eye_path(out, "right")] } else { vec![out.to_path_buf()] };
    for (img, p) in images.iter().zip(&paths) {
        save(img, p)?;
    }
    Ok(paths)
}

/// `vistel render`.
pub fn run(args: &RenderArgs) -> Result<()> {
    let rig = rig(args)?;
    let (w, h) = args.size;
    let ctx = GpuContext::headless(AdapterPreference::Cpu)?;
    let flex = args.flex.iter().map(|f| vistel_avatar::parse_flex(f)).collect::<Result<Vec<_>, _>>()?;
    let base = match &args.room {
        Some(layout) => {
            let mut room = vistel_scene::load_room(layout)?;
            room.seats.truncate(args.participants.max(1) as usize);
            Some(room)
        }
        None => None,
    };
    let scene = if args.participants == 0 {
        base.unwrap_or_else(|| meeting_room(1))
    } else {
        let body = crate::avatar_cmd::load_body(&args.avatar)?;
        let first_upper_body = match &args.motion {
            Some(path) => {
                let motion = crate::avatar_cmd::MotionFile::load(path, &body)?;
                Some(match (args.frame, args.time) {
                    (Some(f), _) => motion.pose(f)?,
                    (None, Some(t)) => motion.pose_at_time(t)?,
                    (None, None) => motion.pose(0)?,
                })
            }
            None => None,
        };
        if let Some(&bad) = args.wave.iter().find(|&&k| k >= args.participants as usize) {
            bail!("--wave {bad}: there are only {} seats (0-based)", args.participants);
        }
        let lbs = (args.skinning != Skinning::Implicit).then(|| {
            std::sync::Arc::new(vistel_polygonize::SkinnedMesh::new(&body, vistel::meeting::PARTICIPANT_CELL))
        });
        let live = vistel::meeting::Liveliness {
            time: args.time,
            waving: args.wave.clone(),
            first_upper_body,
            lbs,
            dual_quaternion: args.skinning == Skinning::Dqs,
            lod: args.lod.map(|px| vistel::lod::LodView::of_rig(&rig, w, h, px)),
        };
        match base {
            Some(mut room) => {
                vistel::meeting::populate(&mut room, &body, &args.names, &flex, &live)?;
                room
            }
            None => vistel::meeting::meeting_at(&body, args.participants as usize, &args.names, &flex, &live)?,
        }
    };
    let mut renderer = SceneRenderer::new(&ctx, &scene)?;
    let (images, t) = renderer.render(&ctx, &rig, args.stereo, w, h)?;
    let paths = save_images(&images, &args.out)?;
    tracing::info!(
        "wrote {} on {}: render {:.1} ms, compose {:.1} ms, read-back {:.1} ms",
        paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
        ctx.describe(),
        t.render_ms,
        t.compose_ms,
        t.readback_ms
    );
    Ok(())
}
