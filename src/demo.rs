//! `vistel demo`: a meeting that needs nothing but the program — an in-process room server
//! on loopback, three bots that talk, nod, wave and (every other one) play the CMU clip's
//! upper body, and you; in a window, or headless writing the frames as PNG.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use vistel::live::{DemoOptions, LiveMeeting};
use vistel::mesher::{Avatars, Mesher, PolygonizerChoice, Skinning, mesh_all};
use vistel::stage::Stage;
use vistel::ui::{CameraMode, UiState};
use vistel_avatar::{Body, BodyParams};
use vistel_gpu::{AdapterPreference, GpuContext, StereoMode};

/// Options of `vistel demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Bots in the room besides you (0–15).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(0..=15))]
    pub bots: u8,
    /// Your display name.
    #[arg(long, default_value = "You")]
    pub name: String,
    /// Where your pose comes from: `gestures`, `vmc[:port]` (VSeeFace or any VMC sender),
    /// or a BVH file (default: the `motion` setting, else gestures).
    #[arg(long)]
    pub motion: Option<String>,
    /// Your avatar: `procedural`, a body description file (TOML, like
    /// assets/body/procedural.toml), or a glTF figure; others see it too (a glTF figure
    /// when they have the same file in an avatar directory).
    /// (default: the `avatar` setting, else `procedural`)
    #[arg(long)]
    pub avatar: Option<String>,
    /// The bots' motion clip (every other bot plays its upper body).
    #[arg(long, default_value = "/usr/share/assimp/models/BVH/01_01.bvh")]
    pub bot_clip: PathBuf,
    /// Stereo layout (switch at run time with the keys 1–7): mono, sbs, sbs-half,
    /// top-bottom, anaglyph, interleaved, separate (default: the `stereo` setting, else
    /// anaglyph).
    #[arg(long, value_parser = crate::render::parse_mode)]
    pub stereo: Option<StereoMode>,
    /// Window size; with --headless, each eye's image size (as `vistel render`).
    #[arg(long, value_parser = crate::parse_size)]
    pub size: Option<(u32, u32)>,
    /// How skins are made: `implicit` (the paper's model) or `lbs` (linear-blend skinning).
    #[arg(long, default_value = "implicit", value_parser = parse_skinning)]
    pub skinning: Skinning,
    /// Grid cell of the implicit skins, metres.
    #[arg(long, default_value_t = vistel::meeting::PARTICIPANT_CELL)]
    pub cell: f64,
    /// Level of detail by projected size: each participant's implicit skin at the coarsest of
    /// 1, 1.5 and 2 cells whose cell appears no larger than this many pixels.
    #[arg(long, default_value_t = vistel::lod::DEFAULT_MAX_PIXELS, value_parser = vistel::lod::parse_max_pixels)]
    pub lod: f32,
    /// Every participant at `--cell`, however small they appear.
    #[arg(long)]
    pub no_lod: bool,
    /// Skins whose edges appear at most this many pixels long are lit at their vertices
    /// (on a software rasterizer most of their cost), `off` for per-pixel lighting always.
    #[arg(long, default_value_t = vistel::lod::VertexLighting::default(), value_parser = vistel::lod::parse_vertex_lighting)]
    pub vertex_lighting: vistel::lod::VertexLighting,
    /// Where the implicit skins' joint regions are polygonized: `auto` (a hardware GPU when
    /// there is one, else the CPU), `cpu` or `gpu` (a software adapter if that is all).
    #[arg(long, value_enum, default_value_t = PolygonizerChoice::Auto)]
    pub polygonizer: PolygonizerChoice,
    /// Camera: `orbit` (around the table) or `seat` (from your eyes).
    #[arg(long, default_value = "orbit", value_parser = ["orbit", "seat"])]
    pub camera: String,
    /// Leave after this many seconds (default: stay until the window closes).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// No window: write `--frames` frames as PNG into `--out`.
    #[arg(long)]
    pub headless: bool,
    /// Frames to write (with --headless).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// Frames per second of meeting time between written frames (with --headless).
    #[arg(long, default_value_t = 5.0)]
    pub fps: f64,
    /// Folder for the frames (with --headless): frame-0000.png, … (-left/-right with
    /// `separate`).
    #[arg(long, default_value = "vistel-demo")]
    pub out: PathBuf,
}

/// Parses a skinning method name.
pub(crate) fn parse_skinning(s: &str) -> Result<Skinning, String> {
    match s {
        "implicit" => Ok(Skinning::Implicit),
        "lbs" => Ok(Skinning::LinearBlend),
        _ => Err(format!("`{s}`: use implicit or lbs")),
    }
}

fn check(args: &DemoArgs) -> Result<()> {
    if !(args.cell.is_finite() && (0.004..=0.1).contains(&args.cell)) {
        bail!("--cell {} is outside 0.004..=0.1 m", args.cell);
    }
    if args.headless {
        if args.frames == 0 {
            bail!("--frames must be at least 1");
        }
        if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 120.0) {
            bail!("--fps {} must be in (0, 120]", args.fps);
        }
    }
    if args.seconds.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        bail!("--seconds must be a positive number");
    }
    Ok(())
}

/// `vistel demo`.
pub fn run(args: &DemoArgs) -> Result<()> {
    check(args)?;
    let settings = crate::config::load()?;
    let motion = crate::config::motion(args.motion.as_deref(), &settings)?;
    let (avatar, _) = vistel::mesher::load_avatar(&crate::config::avatar(args.avatar.as_deref(), &settings))?;
    let opts = DemoOptions {
        avatar,
        bots: args.bots as usize,
        name: args.name.clone(),
        motion,
        bot_clip: Some(args.bot_clip.clone()),
        hz: settings.hz.unwrap_or(30),
    };
    let mut stereo = crate::config::stereo_settings(&settings);
    if let Some(m) = args.stereo {
        stereo.mode = m;
    }
    if args.headless {
        return headless(args, &opts, stereo);
    }
    let ui = UiState {
        stereo,
        skinning: args.skinning,
        camera: if args.camera == "seat" { CameraMode::Seat } else { CameraMode::ORBIT },
        lod: (!args.no_lod).then_some(args.lod),
        ..Default::default()
    };
    crate::window::run(crate::window::WindowOptions {
        start: crate::window::Start::Demo(opts),
        ui,
        size: args.size.unwrap_or((1280, 720)),
        cell: args.cell,
        seconds: args.seconds,
        adapter: AdapterPreference::HighPerformance,
        polygonizer: args.polygonizer,
    })
}

/// The demo without a window: frames through the same network path, written as PNG.
fn headless(args: &DemoArgs, opts: &DemoOptions, stereo: vistel::ui::StereoSettings) -> Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let (w, h) = args.size.unwrap_or((640, 360));
    let body = Arc::new(Body::procedural(BodyParams::default())?);
    let ctx = GpuContext::headless(AdapterPreference::Cpu)?;
    let mesher = Arc::new(Mesher::with_regions(body.clone(), args.cell, &args.polygonizer.resolve()?)?);
    let regions = mesher.regions().describe();
    tracing::info!("the joint regions are polygonized on the {regions}");
    let mut avatars = Avatars::new(mesher, args.cell);
    let mut live = LiveMeeting::demo(opts, &body)?;
    // Wait (at most 10 s) until every bot's pose has arrived, so the first frame shows all.
    let want = opts.bots + 1;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut snap = live.step(Instant::now());
    while Instant::now() < deadline
        && !(snap.participants.len() == want && snap.participants.iter().all(|p| p.pose.is_some()))
    {
        std::thread::sleep(Duration::from_millis(30));
        snap = live.step(Instant::now());
    }
    if snap.participants.len() < want {
        tracing::warn!("only {} of {want} participants arrived in 10 s", snap.participants.len());
    }
    let mut stage = Stage::new(&ctx, &snap.names())?;
    stage.set_vertex_lighting(args.vertex_lighting.0);
    let start = Instant::now();
    let seat_view = args.camera == "seat";
    let mut written = Vec::new();
    let mut frame_ms = Vec::new();
    let mut open_seams = 0;
    // Each seat's level of detail in the frame before.
    let mut levels: Vec<usize> = Vec::new();
    for f in 0..args.frames {
        let due = start + Duration::from_secs_f64(f as f64 / args.fps);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let t = Instant::now();
        let snap = live.step(Instant::now());
        if stage.follow(&ctx, &snap)? {
            levels.clear();
        }
        let mut sitters = stage.sitters(&mut avatars, &snap)?;
        for w in avatars.take_warnings() {
            tracing::warn!("{w}");
        }
        // The orbit camera's start turns a little each frame.
        let mode = if seat_view { CameraMode::Seat } else { CameraMode::ORBIT.turned(0.05 * f as f32) };
        let camera = mode.pose(sitters.first());
        let rig = stereo.rig(camera, w, h);
        if !args.no_lod {
            vistel::mesher::set_levels(&mut sitters, &vistel::lod::LodView::of_rig(&rig, w, h, args.lod), &mut levels);
        }
        let meshes = mesh_all(&sitters, args.skinning, f as u64)?;
        stage.apply(&ctx, &meshes, seat_view)?;
        let (images, _) = stage.renderer.render(&ctx, &rig, stereo.mode, w, h)?;
        let base = args.out.join(format!("frame-{f:04}"));
        let paths = crate::render::save_images(&images, &base.with_extension("png"))?;
        frame_ms.push(t.elapsed().as_secs_f64() * 1e3);
        open_seams += meshes.open_seams;
        tracing::info!(
            "frame {f}: {} participants, {} triangles, open seams {}, {} skins kept from the frame before, {:.0} ms",
            snap.participants.len(),
            meshes.triangles,
            meshes.open_seams,
            meshes.kept,
            frame_ms.last().copied().unwrap_or(0.0)
        );
        written.extend(paths);
    }
    let names = stage.names().join(", ");
    live.leave();
    frame_ms.sort_by(f64::total_cmp);
    println!(
        "wrote {} image(s) to {} — {} participants ({names}), frame p50 {:.0} ms on {}; joint regions \
         polygonized on the {}, {open_seams} seams left open",
        written.len(),
        args.out.display(),
        stage.names().len(),
        frame_ms[frame_ms.len() / 2],
        ctx.describe(),
        regions
    );
    Ok(())
}
