//! `vistel bench`: frame timing of a headless meeting, the implicit model against its
//! baselines on the same frames.
//!
//! Every frame, for each method in turn, the bots' poses are computed (the CMU clip's upper
//! body on even seats, procedural gestures on all), the participants' skins are made, the
//! skins' short edges collapsed for drawing (their vertices shaded after it), the meshes
//! uploaded and the room rendered and composed in the stereo layout, then read back:
//! - `implicit` — the paper's model: retained faces plus the polygonized interaction regions
//!   ([`polygonize_regions_batch_for_display`], the meeting's bodies together;
//!   [`polygonize_regions_batch`] with `--collapse 0`);
//! - `lbs` — linear-blend skinning of the rest-pose mesh of the same body (the baseline the
//!   frame-cost target is measured against);
//! - `naive` — the whole body polygonized on one grid at the same cell size each frame (the
//!   baseline of the "box polygonization ≥ 20× faster" target).
//!
//! Every method makes the participants' skins side by side (rayon); each skin is parallel
//! inside too. The field and surface columns split the skins' wall time.
//!
//! With `--pipeline` a frame is timed as the window client runs it (`mesher::MeshWorker`):
//! its skins were made on a worker while the frame before rendered, and the next frame's
//! are made while this one renders, so the frame costs its upload plus the longer of the two
//! (on a machine whose GPU is its CPU — lavapipe — they share the same cores).

mod plot;
mod stats;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Duration;
use std::time::Instant;
use vistel::meeting::{self, PARTICIPANT_CELL};
use vistel_avatar::{BakedBody, Blending, Body, BvhClip, Gestures, GridSettings, Pose, PosedBody, Retarget};
use vistel_gpu::field_grid::ResidentGrids;
use vistel_gpu::polygonize::GpuSurfaces;
use vistel_gpu::{AdapterPreference, GpuContext, SceneRenderer, StereoMode};
use vistel_polygonize::{
    BatchItem, CpuSurfaces, DrawnSurfaces, Layout, RegionSurfaces, ReusedSurfaces, ShadedMesh, SkinnedMesh,
    bone_transforms, polygonize_one_grid_for_display, polygonize_one_grid_with, polygonize_regions_batch,
    polygonize_regions_batch_for_display, simplify,
};
use vistel_scene::{Mesh, Scene, StereoRig};

pub use stats::{MethodRun, STAGES};

/// The CMU clip of Debian's `assimp-testmodels`.
pub const CMU_CLIP: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

/// The methods compared, in the order they run each frame.
pub const METHODS: [&str; 3] = ["implicit", "lbs", "naive"];

/// Where the model's region grids are evaluated and extracted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Polygonizer {
    /// On the CPU (baked field, vertices refined onto it), the participants side by side.
    Cpu,
    /// On the GPU adapter the bench renders with: all participants' region grids in one batch
    /// per attempt (vertices placed linearly); cutting and zippering on the CPU.
    Gpu,
}

/// Options of `vistel bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Participant counts to measure, comma-separated (1–16 each).
    #[arg(long, value_delimiter = ',', default_value = "1,4,16")]
    pub participants: Vec<usize>,
    /// Output layout: mono, sbs, sbs-half, top-bottom, anaglyph, interleaved, separate.
    #[arg(long, default_value = "sbs", value_parser = crate::render::parse_mode)]
    pub stereo: StereoMode,
    /// Size of one eye's image, WxH.
    #[arg(long, default_value = "640x360", value_parser = crate::parse_size)]
    pub size: (u32, u32),
    /// Every participant's avatar: `procedural`, a body file (TOML), or a glTF figure.
    #[arg(long, default_value = "procedural")]
    pub avatar: String,
    /// Which segments of the avatar blend, overriding its file: `joints` (restricted
    /// blending) or `all` (the plain blend); the avatar's own when not given.
    #[arg(long, value_parser = parse_blending)]
    pub blend: Option<vistel_avatar::Blending>,
    /// Drop the avatar's blend-graph links (joints that blend only near their centre,
    /// segments of one object in contact), to measure what they cost.
    #[arg(long)]
    pub no_links: bool,
    /// Frames measured per participant count (each frame runs every method).
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
    /// Frames run first and not measured.
    #[arg(long, default_value_t = 3)]
    pub warmup: usize,
    /// Grid cell of the polygonizations (metres), the same for the model and the naive
    /// baseline.
    #[arg(long, default_value_t = PARTICIPANT_CELL)]
    pub cell: f64,
    /// Edges of the polygonized skins (the model's and the naive baseline's) shorter than this
    /// share of the cell are collapsed before drawing (as `simplify::for_display` does; the
    /// `simplify` stage, which also shades the vertices the collapse keeps); 0 draws them as
    /// polygonized.
    #[arg(long, default_value_t = simplify::DEFAULT_SHARE)]
    pub collapse: f64,
    /// Level of detail by projected size: each participant (with every method: the model,
    /// the skinning baseline's rest mesh and the naive grid) at the coarsest of 1, 1.5 and 2
    /// cells whose cell appears no larger than this many pixels in the left eye; off when not
    /// given (every participant at `--cell`).
    #[arg(long, value_parser = vistel::lod::parse_max_pixels)]
    pub lod: Option<f32>,
    /// Skins (every method's) whose edges appear at most this many pixels long are lit at
    /// their vertices, `off` for per-pixel lighting always.
    #[arg(long, default_value_t = vistel::lod::VertexLighting::default(), value_parser = vistel::lod::parse_vertex_lighting)]
    pub vertex_lighting: vistel::lod::VertexLighting,
    /// Where the model's region grids are made: `cpu`, or `gpu` (the rendering adapter).
    #[arg(long, value_enum, default_value_t = Polygonizer::Cpu)]
    pub polygonizer: Polygonizer,
    /// Polygonize every region grid every frame. Without it, a grid whose field is made by
    /// exactly the same pieces in exactly the same states as in the frame before (a seated
    /// participant's knees and feet) gets that frame's surface back, as the live client does
    /// (`vistel_polygonize::ReusedSurfaces`).
    #[arg(long)]
    pub no_reuse: bool,
    /// Cell of the field grids baked in the joint boxes (metres), which the model's
    /// polygonization reads.
    #[arg(long, default_value_t = vistel_avatar::bake::DEFAULT_GRID_CELL)]
    pub grid_cell: f64,
    /// Seconds of meeting time between frames (the bots move this much per frame).
    #[arg(long, default_value_t = 1.0 / 30.0)]
    pub step: f32,
    /// The BVH clip the bots on even seats play (upper body), or `gestures` for procedural
    /// gestures only.
    #[arg(long, default_value = CMU_CLIP)]
    pub motion: String,
    /// Adapter: `cpu` (lavapipe, reproducible), `gpu` (a discrete GPU if any) or
    /// `low-power`. `VISTEL_ADAPTER=<name>` picks one by name.
    #[arg(long, default_value = "cpu", value_parser = parse_adapter)]
    pub adapter: AdapterPreference,
    /// Make each frame's skins on a worker thread while the frame before renders, as the
    /// window client does: a frame then costs its upload plus the longer of rendering and
    /// making the next skins (which compete for the same cores), and the skins drawn are
    /// one frame old. Without it every stage runs in turn.
    #[arg(long)]
    pub pipeline: bool,
    /// Where to write the results (JSON).
    #[arg(long)]
    pub json: PathBuf,
    /// A plot of the frame times (PNG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// `--blend` values: `joints`, `all`.
fn parse_blending(s: &str) -> Result<vistel_avatar::Blending, String> {
    match s {
        "joints" => Ok(vistel_avatar::Blending::Joints),
        "all" => Ok(vistel_avatar::Blending::All),
        _ => Err(format!("`{s}` is not a blending (joints, all)")),
    }
}

/// `--adapter` values: `cpu`, `gpu` (or `high-performance`), `low-power`.
pub(crate) fn parse_adapter(s: &str) -> Result<AdapterPreference, String> {
    match s {
        "cpu" => Ok(AdapterPreference::Cpu),
        "gpu" | "high-performance" => Ok(AdapterPreference::HighPerformance),
        "low-power" => Ok(AdapterPreference::LowPower),
        _ => Err(format!("`{s}` is not an adapter choice (cpu, gpu, low-power)")),
    }
}

/// Checks the options and that the outputs can be written, before any work.
fn check(args: &BenchArgs) -> Result<()> {
    if args.participants.is_empty() {
        bail!("--participants: give at least one count");
    }
    if let Some(&n) = args.participants.iter().find(|&&n| !(1..=16).contains(&n)) {
        bail!("--participants {n}: the room seats 1 to 16");
    }
    if args.frames == 0 {
        bail!("--frames 0: measure at least one frame");
    }
    if !(args.cell.is_finite() && (0.005..=0.1).contains(&args.cell)) {
        bail!("--cell {}: use 0.005 to 0.1 m", args.cell);
    }
    if !(args.collapse.is_finite() && (0.0..=1.0).contains(&args.collapse)) {
        bail!("--collapse {}: use 0 (off) to 1 (edges shorter than the cell)", args.collapse);
    }
    if !(args.grid_cell.is_finite() && (0.001..=0.1).contains(&args.grid_cell)) {
        bail!("--grid-cell {}: use 0.001 to 0.1 m", args.grid_cell);
    }
    if !(args.step.is_finite() && args.step >= 0.0 && args.step <= 10.0) {
        bail!("--step {}: use 0 to 10 seconds", args.step);
    }
    crate::writable(&args.json)?;
    if let Some(p) = &args.plot {
        crate::writable(p)?;
    }
    Ok(())
}

/// The bots: a seated pose per seat, gestures, and the clip for even seats.
struct Bots<'a> {
    base: Vec<Pose>,
    gestures: Vec<Gestures>,
    clip: Option<&'a (BvhClip, Retarget)>,
}

impl<'a> Bots<'a> {
    fn new(body: &Body, scene: &Scene, clip: Option<&'a (BvhClip, Retarget)>) -> Result<Self> {
        let seats = &scene.seats;
        let base =
            seats.iter().enumerate().map(|(k, s)| meeting::seated_pose(body, s, k, &[])).collect::<Result<Vec<_>>>()?;
        let gestures = (0..seats.len())
            .map(|k| {
                let mut g = Gestures::new(k as u32 + 1);
                if k % 2 == 1 {
                    // Odd seats wave once, at staggered times.
                    g.wave(0.4 * k as f32);
                }
                g
            })
            .collect();
        Ok(Bots { base, gestures, clip })
    }

    /// Participant `k`'s pose at meeting time `t`.
    fn pose(&self, k: usize, t: f32) -> Result<Pose> {
        let mut pose = self.base[k];
        if k.is_multiple_of(2)
            && let Some((clip, rt)) = self.clip
        {
            let offset = 1.7 * k as f32;
            let clip_pose = rt.pose_at_time(clip, (t + offset) % clip.duration().max(1e-3))?;
            pose = meeting::with_upper_body(&pose, &clip_pose);
        }
        Ok(self.gestures[k].apply(&pose, t))
    }
}

/// Everything a frame needs that is made once.
struct Harness<'a> {
    body: &'a Body,
    /// The regions' layout per level of detail (one without `--lod`).
    layouts: &'a [Layout],
    grids: &'a BakedBody,
    /// The model's region surfaces (CPU, collapsed or not, or `--polygonizer gpu`), with the
    /// surfaces of the frame before kept.
    surfaces: &'a ReusedSurfaces<&'a (dyn RegionSurfaces + 'a)>,
    /// False with `--no-reuse`: every grid made anew.
    reuse: bool,
    /// The skinning baseline's rest mesh per level of detail.
    skins: &'a [SkinnedMesh],
    bots: Bots<'a>,
    /// The finest cell (`--cell`).
    cell: f64,
    /// Where the participants are seen from, with `--lod`.
    lod: Option<vistel::lod::LodView>,
    /// `--collapse`.
    collapse: f64,
    /// Scene mesh index of each participant's skin.
    slots: Vec<usize>,
}

/// A participant's skin as made.
#[derive(Clone)]
struct Skin {
    /// Its meshes.
    meshes: Vec<ShadedMesh>,
    /// Time of sampling the field, of the rest of polygonization and of the collapse for
    /// drawing.
    times: [Duration; 3],
    /// Grid points where the field was sampled.
    points: usize,
}

/// Milliseconds since `t`.
fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Harness<'_> {
    /// The level of detail of a participant in `pose` (0 without `--lod`).
    fn level(&self, pose: &vistel_avatar::Pose) -> usize {
        let top = self.layouts.len().min(self.skins.len()).saturating_sub(1);
        self.lod.map_or(0, |v| v.level(self.cell, vistel::lod::participant_centre(self.body, pose))).min(top)
    }

    /// The cell of level `level`.
    fn cell_at(&self, level: usize) -> f64 {
        vistel::lod::cell_of(self.cell, level)
    }

    /// The participants' skins of `method` at meeting time `t`, ready to upload; the pose,
    /// field, surface and simplify stages (and the level, seam and reuse counts) go to `run`.
    /// Touches no GPU state, so it can run on a worker while a frame renders.
    fn make(&self, method: &str, t: f32, run: &mut MethodRun) -> Result<Made> {
        let [mut pose, mut field, mut surface, mut simplified, mut upload, mut cells, mut points] = [0.0; 7];
        let start = Instant::now();
        let poses = (0..self.slots.len()).map(|k| self.bots.pose(k, t)).collect::<Result<Vec<_>>>()?;
        let levels: Vec<usize> = poses.iter().map(|p| self.level(p)).collect();
        for &l in &levels {
            run.levels[l.min(run.levels.len() - 1)] += 1;
        }
        // Every method makes the participants' skins side by side (each skin is parallel
        // inside too, but not throughout).
        let meshes: Vec<Mesh> = match method {
            "lbs" => {
                let transforms: Vec<_> = poses.iter().map(|p| bone_transforms(self.body, p)).collect();
                pose += ms(start);
                let s = Instant::now();
                let skinned: Vec<_> =
                    transforms.par_iter().zip(&levels).map(|(tr, &l)| (self.skins[l].skin(tr), l)).collect();
                surface += ms(s);
                let s = Instant::now();
                let m = skinned
                    .iter()
                    .map(|((p, n), l)| {
                        meeting::render_vertices(p, n, &self.skins[*l].colors, &self.skins[*l].triangles)
                    })
                    .collect();
                upload += ms(s);
                m
            }
            _ => {
                // The paper's polygonization reads the baked joint grids; the naive baseline
                // has no boxes, so it evaluates the field itself.
                let naive = method == "naive";
                let posed = poses
                    .par_iter()
                    .map(|p| {
                        if naive {
                            PosedBody::new(self.body, p)
                        } else {
                            PosedBody::with_grids(self.body, self.grids, p)
                        }
                    })
                    .collect::<std::result::Result<Vec<_>, _>>()?;
                pose += ms(start);
                let s = Instant::now();
                // With `--collapse`, the regions (and the naive grid) are made to be drawn: by
                // marching cubes, their short edges collapsed after refinement (the GPU's by
                // marching cubes too, placed linearly and collapsed the same way).
                let collapse = (self.collapse > 0.0).then_some(self.collapse);
                // Per participant: the meshes, and the time of sampling, of the rest of
                // polygonization and of the collapse for drawing (with `--collapse`, both
                // methods' skins come collapsed, shaded once the collapse has kept their
                // vertices).
                let skins: Vec<Skin> = if naive {
                    posed
                        .par_iter()
                        .zip(&levels)
                        .map(|(p, &l)| {
                            let cell = self.cell_at(l);
                            let g = match collapse {
                                Some(share) => polygonize_one_grid_for_display(p, cell, share),
                                None => polygonize_one_grid_with(p, cell, false),
                            };
                            Skin {
                                meshes: vec![g.mesh],
                                times: [g.field_time, g.extract_time, g.display_time],
                                points: g.points,
                            }
                        })
                        .collect()
                } else {
                    // Every participant in one batch, each at its level of detail's layout (on
                    // the GPU, all region grids in one batch per attempt), as the live client
                    // makes them side by side: levels in turn would leave a core idle while a
                    // level's one body is cut and zipped.
                    // A new frame: what the last one did not ask for is dropped.
                    self.surfaces.next_frame();
                    let items: Vec<BatchItem> = posed
                        .iter()
                        .zip(&levels)
                        .map(|(p, &l)| BatchItem { body: self.body, layout: &self.layouts[l], posed: p, avatar: 0 })
                        .collect();
                    let surfaces: &dyn RegionSurfaces = if self.reuse { self.surfaces } else { self.surfaces.inner() };
                    let before = self.surfaces.stats();
                    let results = match collapse {
                        Some(share) => polygonize_regions_batch_for_display(&items, surfaces, share),
                        None => polygonize_regions_batch(&items, surfaces),
                    };
                    let after = self.surfaces.stats();
                    run.reused.0 += after.grids - before.grids;
                    run.reused.1 += after.reused - before.reused;
                    results
                        .into_iter()
                        .map(|r| {
                            run.unmatched_seams += r.unmatched_loops;
                            run.attempts.push(r.attempts as f64);
                            Skin {
                                meshes: r.meshes,
                                times: [r.field_time, r.extract_time, r.display_time],
                                points: r.points_sampled,
                            }
                        })
                        .collect()
                };
                // The wall time of the skins, split between field, surface and simplify as
                // the participants' own timers split theirs (which overlap).
                let wall = ms(s);
                let secs = |d: &Duration| d.as_secs_f64();
                let [f, e, d] = skins.iter().fold([0.0; 3], |[f, e, d], s| {
                    [f + secs(&s.times[0]), e + secs(&s.times[1]), d + secs(&s.times[2])]
                });
                points = skins.iter().map(|s| s.points as f64).sum();
                let all = f + e + d;
                if all > 0.0 {
                    field += wall * f / all;
                    surface += wall * e / all;
                    simplified += wall * d / all;
                }
                let s = Instant::now();
                let m = skins
                    .iter()
                    .map(|Skin { meshes: objects, .. }| {
                        cells += objects.iter().map(|m| m.cells).max().unwrap_or(0) as f64;
                        meeting::participant_mesh(objects)
                    })
                    .collect();
                upload += ms(s);
                m
            }
        };
        for (name, v) in [("pose", pose), ("field", field), ("surface", surface), ("simplify", simplified)] {
            run.push_stage(name, v);
        }
        run.cells.push(cells);
        run.points.push(points);
        Ok(Made { meshes, convert_ms: upload })
    }

    /// Hands `made`'s meshes to the renderer (the upload stage: their conversion to render
    /// meshes and the upload; the triangle count).
    fn upload(&self, made: &Made, ctx: &GpuContext, renderer: &mut SceneRenderer, run: &mut MethodRun) -> Result<()> {
        let mut upload = made.convert_ms;
        let mut triangles = 0.0;
        for (&slot, mesh) in self.slots.iter().zip(&made.meshes) {
            let s = Instant::now();
            triangles += mesh.triangle_count() as f64;
            renderer.set_mesh(ctx, slot, mesh)?;
            upload += ms(s);
        }
        run.push_stage("upload", upload);
        run.triangles.push(triangles);
        Ok(())
    }
}

/// One frame's skins, made and not yet uploaded.
struct Made {
    /// One render mesh per participant.
    meshes: Vec<Mesh>,
    /// Time spent converting the skins to render meshes (part of the upload stage).
    convert_ms: f64,
}

/// Results of one participant count.
struct CountRun {
    participants: usize,
    methods: Vec<MethodRun>,
}

/// Loads the bots' clip, or none for `gestures`.
fn load_clip(motion: &str, body: &Body) -> Result<Option<(BvhClip, Retarget)>> {
    if motion == "gestures" {
        return Ok(None);
    }
    let path = Path::new(motion);
    if !path.exists() {
        bail!(
            "motion clip {motion} not found: install Debian's assimp-testmodels (scripts/ensure-deps.sh does), \
             pass another BVH file with --motion, or --motion gestures"
        );
    }
    let clip = BvhClip::load(path)?;
    let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)?;
    Ok(Some((clip, rt)))
}

/// `vistel bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    check(args)?;
    let mut body = crate::avatar_cmd::load_body(&args.avatar)?;
    if let Some(b) = args.blend {
        body.blending = b;
    }
    if args.no_links {
        body = body.without_links();
    }
    let clip = load_clip(&args.motion, &body)?;
    let ctx = GpuContext::headless(args.adapter)?;
    let (w, h) = args.size;
    let rig: StereoRig = meeting::overview_rig(w, h);
    let layout_start = Instant::now();
    // The retained faces drawn from W collapsed at the bench's share (made once, as the
    // baseline's rest mesh below).
    let levels = if args.lod.is_some() { vistel::lod::STEPS.len() } else { 1 };
    let cells: Vec<f64> = vistel::lod::STEPS[..levels].iter().map(|s| args.cell * s).collect();
    let layouts: Vec<Layout> = cells
        .iter()
        .map(|&cell| {
            let layout = Layout::new(&body, cell);
            if args.collapse > 0.0 && args.collapse != layout.display_share {
                layout.with_display_share(&body, args.collapse)
            } else {
                layout
            }
        })
        .collect();
    let layout = &layouts[0];
    // The skinning baseline draws the same simplification of its rest mesh, made once per
    // level (its triangles never change); an imported figure's own mesh is drawn as it is.
    let skins: Vec<SkinnedMesh> =
        cells.iter().map(|&cell| SkinnedMesh::for_display(&body, cell, args.collapse)).collect();
    let skin = &skins[0];
    let grids = BakedBody::bake(&body, &GridSettings { cell: args.grid_cell, ..Default::default() }, &|_, _| {})?;
    let resident = match args.polygonizer {
        Polygonizer::Gpu => Some(ResidentGrids::new(&ctx, &[&grids])?),
        Polygonizer::Cpu => None,
    };
    // The GPU's skins made to be drawn as the CPU's are (marching cubes, collapsed after
    // zipping) wherever `--collapse` draws them collapsed.
    let gpu = resident
        .as_ref()
        .map(|r| {
            if args.collapse > 0.0 {
                GpuSurfaces::drawn(&ctx, &[&body], r, args.collapse)
            } else {
                GpuSurfaces::new(&ctx, &[&body], r)
            }
        })
        .transpose()?;
    let inner: Box<dyn RegionSurfaces + '_> = match (&gpu, args.collapse > 0.0) {
        (Some(gpu), _) => Box::new(gpu),
        (None, true) => Box::new(DrawnSurfaces { share: args.collapse }),
        (None, false) => Box::new(CpuSurfaces),
    };
    let surfaces = ReusedSurfaces::new(inner.as_ref());
    tracing::info!(
        "field grids baked in {:.0} ms: {} boxes, {:.2} MiB",
        grids.bake_time.as_secs_f64() * 1e3,
        grids.boxes.len(),
        grids.bytes() as f64 / (1 << 20) as f64
    );
    tracing::info!(
        "avatar prepared in {:.2} s: {:.1}% of the skin retained, LBS mesh {} triangles",
        layout_start.elapsed().as_secs_f64(),
        100.0 * layout.retained_fraction(),
        skin.triangles.len()
    );
    let per_count = (args.warmup + args.frames) as u64;
    let bar = ProgressBar::new(per_count * args.participants.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut runs = Vec::new();
    for &n in &args.participants {
        bar.set_prefix(format!("{n:>2} participant(s)"));
        let names: Vec<String> = (0..n).map(|k| meeting::NAMES[k % meeting::NAMES.len()].to_string()).collect();
        let meeting::RoomScene { scene, slots, .. } = meeting::room_scene(&names);
        let bots = Bots::new(&body, &scene, clip.as_ref())?;
        let mut renderer = SceneRenderer::new(&ctx, &scene)?;
        renderer.set_vertex_lighting(args.vertex_lighting.0);
        let harness = Harness {
            body: &body,
            layouts: &layouts,
            grids: &grids,
            surfaces: &surfaces,
            reuse: !args.no_reuse,
            skins: &skins,
            bots,
            cell: args.cell,
            lod: args.lod.map(|px| vistel::lod::LodView::of_rig(&rig, w, h, px)),
            collapse: args.collapse,
            slots,
        };
        let mut methods = vec![MethodRun::default(); METHODS.len()];
        // With `--pipeline`, per method: the skins of the coming frame, made while the frame
        // before rendered, and what making them measured.
        let mut next: Vec<Option<(Made, MethodRun)>> = (0..METHODS.len()).map(|_| None).collect();
        for f in 0..args.warmup + args.frames {
            let t = f as f32 * args.step;
            for (mi, method) in METHODS.iter().enumerate() {
                let mut run = MethodRun::default();
                if args.pipeline && next[mi].is_none() {
                    // The first frame's skins, made before its clock starts, as the worker's
                    // would have been.
                    let mut measured = MethodRun::default();
                    next[mi] = Some((harness.make(method, t, &mut measured)?, measured));
                }
                let start = Instant::now();
                let made = match next[mi].take() {
                    Some((made, measured)) => {
                        merge(&mut run, measured);
                        made
                    }
                    None => harness.make(method, t, &mut run)?,
                };
                harness.upload(&made, &ctx, &mut renderer, &mut run)?;
                let timings = if args.pipeline {
                    // The window client's way (`mesher::MeshWorker`): the next frame's skins
                    // are made on a worker while this one renders.
                    let t_next = (f + 1) as f32 * args.step;
                    let (rendered, made_next) = std::thread::scope(|s| {
                        let worker = s.spawn(|| {
                            let mut measured = MethodRun::default();
                            harness.make(method, t_next, &mut measured).map(|m| (m, measured))
                        });
                        let rendered = renderer.render(&ctx, &rig, args.stereo, w, h);
                        (rendered, worker.join())
                    });
                    let made_next = made_next.map_err(|_| anyhow::anyhow!("the skin worker panicked"))??;
                    next[mi] = Some(made_next);
                    rendered?.1
                } else {
                    renderer.render(&ctx, &rig, args.stereo, w, h)?.1
                };
                run.frame.push(ms(start));
                run.layer_frames += usize::from(timings.room == vistel_gpu::RoomDraw::LayerReused);
                for (name, v) in
                    [("render", timings.render_ms), ("compose", timings.compose_ms), ("readback", timings.readback_ms)]
                {
                    run.push_stage(name, v);
                }
                if f >= args.warmup {
                    merge(&mut methods[mi], run);
                }
            }
            bar.inc(1);
        }
        summarize(n, &methods);
        runs.push(CountRun { participants: n, methods });
    }
    bar.finish_and_clear();
    let mut report = report(args, &ctx, clip.is_some(), (layout, &grids), &runs);
    if let Some(g) = &gpu {
        report["gpu_polygonizer"] = gpu_run_json(&g.stats());
    }
    let text = serde_json::to_string_pretty(&report)?;
    std::fs::write(&args.json, text + "\n").with_context(|| format!("writing {}", args.json.display()))?;
    tracing::info!("wrote {}", args.json.display());
    if let Some(p) = &args.plot {
        plot::frame_times(p, &runs.iter().map(|r| (r.participants, &r.methods[..])).collect::<Vec<_>>())?;
        tracing::info!("wrote {}", p.display());
    }
    Ok(())
}

/// What the GPU polygonizer did, for a JSON report (`vistel bench`, `vistel mesh`).
pub(crate) fn gpu_run_json(s: &vistel_gpu::polygonize::GpuRunStats) -> Value {
    json!({
        "batches": s.batches, "extractions": s.extractions, "grid_points": s.points, "triangles_extracted": s.triangles,
        "grid_misses": s.misses, "points_patched": s.patched, "contact_points": s.contact_points,
        "contact_vertices_refined": s.contact_refined, "gpu_ms": stats::round(s.gpu_time.as_secs_f64() * 1e3),
        "field_ms": stats::round(s.field_time.as_secs_f64() * 1e3),
        "extract_ms": stats::round(s.extract_time.as_secs_f64() * 1e3),
        "refine_ms": stats::round(s.refine_time.as_secs_f64() * 1e3), "vertices_missed_refined": s.missed_refined,
        "read_ms": stats::round(s.read_time.as_secs_f64() * 1e3),
        "weld_ms": stats::round(s.weld_time.as_secs_f64() * 1e3),
        "bytes_up": s.bytes_up, "bytes_down": s.bytes_down, "cpu_fallbacks": s.cpu_fallbacks,
        "gave_up": s.gave_up,
    })
}

/// Appends one frame's samples to the totals.
fn merge(total: &mut MethodRun, frame: MethodRun) {
    total.frame.0.extend(frame.frame.0);
    for (a, b) in total.stages.iter_mut().zip(frame.stages) {
        a.0.extend(b.0);
    }
    total.triangles.0.extend(frame.triangles.0);
    total.cells.0.extend(frame.cells.0);
    total.points.0.extend(frame.points.0);
    total.unmatched_seams += frame.unmatched_seams;
    total.layer_frames += frame.layer_frames;
    total.attempts.0.extend(frame.attempts.0);
    total.reused.0 += frame.reused.0;
    total.reused.1 += frame.reused.1;
    for (a, b) in total.levels.iter_mut().zip(frame.levels) {
        *a += b;
    }
}

/// One line per method on the log.
fn summarize(n: usize, methods: &[MethodRun]) {
    for (name, m) in METHODS.iter().zip(methods) {
        tracing::info!(
            "{n} participant(s), {name}: frame p50 {:.1} ms p95 {:.1} p99 {:.1}; geometry p50 {:.1} ms, skins as drawn {:.1} ms; {:.0} triangles; {} of {} frames drew the room from its layer{}",
            m.frame.percentile(0.5),
            m.frame.percentile(0.95),
            m.frame.percentile(0.99),
            m.geometry().percentile(0.5),
            m.skins().percentile(0.5),
            m.triangles.mean(),
            m.layer_frames,
            m.frame.0.len(),
            if m.attempts.0.is_empty() {
                String::new()
            } else {
                format!(
                    "; {:.2} attempts per participant, {} seams left open; {} of {} region grids kept from the frame before",
                    m.attempts.mean(),
                    m.unmatched_seams,
                    m.reused.1,
                    m.reused.0
                )
            }
        );
        if m.levels.iter().skip(1).any(|&n| n > 0) {
            tracing::info!(
                "{n} participant(s), {name}: participant-frames at 1 / 1.5 / 2 cells: {}",
                m.levels.iter().map(usize::to_string).collect::<Vec<_>>().join(" / ")
            );
        }
    }
}

/// The JSON report.
fn report(
    args: &BenchArgs,
    ctx: &GpuContext,
    clip: bool,
    (layout, grids): (&Layout, &BakedBody),
    runs: &[CountRun],
) -> Value {
    let runs: Vec<Value> = runs
        .iter()
        .map(|r| {
            let [implicit, lbs, naive] = [0, 1, 2].map(|i| &r.methods[i]);
            let p50 = |m: &MethodRun| m.frame.percentile(0.5);
            let g50 = |m: &MethodRun| m.geometry().percentile(0.5);
            let s50 = |m: &MethodRun| m.skins().percentile(0.5);
            json!({
                "participants": r.participants,
                "methods": METHODS.iter().zip(&r.methods).map(|(n, m)| (n.to_string(), m.to_json()))
                    .collect::<serde_json::Map<_, _>>(),
                "ratios": {
                    "implicit_over_lbs_frame_p50": stats::ratio(p50(implicit), p50(lbs)),
                    "naive_over_implicit_frame_p50": stats::ratio(p50(naive), p50(implicit)),
                    "naive_over_implicit_polygonization_p50": stats::ratio(g50(naive), g50(implicit)),
                    "naive_over_implicit_skins_p50": stats::ratio(s50(naive), s50(implicit)),
                    // The field samples each takes, per frame (means).
                    "naive_over_implicit_points_sampled": stats::ratio(naive.points.mean(), implicit.points.mean()),
                },
            })
        })
        .collect();
    json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "adapter": ctx.describe(),
        "avatar": args.avatar,
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "os": std::env::consts::OS,
        "stereo": args.stereo.name(),
        "eye_size": [args.size.0, args.size.1],
        "frames": args.frames,
        "warmup": args.warmup,
        "step_s": args.step,
        "cell_m": args.cell,
        "collapse_share": args.collapse,
        "lod_max_pixels": args.lod,
        "vertex_lighting_max_pixels": args.vertex_lighting.0,
        // `--blend`; null: the avatar's own.
        "blend": args.blend.map(|b| match b {
            Blending::Joints => "joints",
            Blending::All => "all",
        }),
        "links": !args.no_links,
        "lod_cells_m": vistel::lod::STEPS.iter().map(|s| args.cell * s).collect::<Vec<_>>(),
        "polygonizer": format!("{:?}", args.polygonizer).to_lowercase(),
        // Skins made on a worker while the frame before renders (`--pipeline`).
        "pipeline": args.pipeline,
        // Region surfaces kept from the frame before where nothing in their grid changed.
        "reuse": !args.no_reuse,
        "motion": if clip { args.motion.as_str() } else { "gestures" },
        "retained_fraction": stats::round(layout.retained_fraction()),
        "retained_area_fraction": stats::round(layout.retained_area_fraction()),
        "field_grids": {
            "cell_m": grids.settings.cell,
            "boxes": grids.boxes.len(),
            "bytes": grids.bytes(),
            "bake_ms": stats::round(grids.bake_time.as_secs_f64() * 1e3),
            // Field lookups outside every box (evaluated exactly), per avatar and frame.
            "exact_fallbacks_per_avatar_frame": stats::round(
                grids.fallbacks() as f64
                    / args.participants.iter().map(|&n| n * (args.warmup + args.frames)).sum::<usize>().max(1) as f64
            ),
        },
        "stages": STAGES,
        "methods": METHODS,
        "runs": runs,
    })
}
