//! Participants' skins per frame: the implicit model (retained faces plus polygonized joint
//! regions) or the linear-blend-skinning baseline, on the calling thread or on a worker
//! thread that always takes the newest poses (a window keeps drawing while it works).

use anyhow::{Context, Result, bail};
use std::collections::HashMap;
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;
use vistel_avatar::{BakedBody, Body, GridSettings, Pose, PosedBody};
use vistel_gpu::GpuContext;
use vistel_gpu::field_grid::ResidentGrids;
use vistel_gpu::polygonize::GpuSurfaces;
use vistel_polygonize::{
    BatchItem, DrawnSurfaces, FrameStore, Layout, RegionGrid, RegionSurfaces, ReusedSurfaces, SkinnedMesh, Surfaces,
    bone_transforms, polygonize_regions_batch_for_display,
};
use vistel_scene::Mesh;

/// How participants' skins are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Skinning {
    /// The paper's implicit muscle-and-skin surface, polygonized at the joints.
    #[default]
    Implicit,
    /// Linear-blend skinning of the rest-pose mesh (the fast baseline).
    LinearBlend,
}

impl Skinning {
    /// Name for menus and logs.
    pub fn name(self) -> &'static str {
        match self {
            Skinning::Implicit => "implicit surface",
            Skinning::LinearBlend => "linear-blend skinning",
        }
    }
}

/// Where the implicit skins' joint regions are polygonized, as a client is asked to
/// (`--polygonizer`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum PolygonizerChoice {
    /// On a hardware GPU when there is one, otherwise on the CPU (a software adapter such as
    /// lavapipe evaluates the field slower than the CPU path does).
    #[default]
    Auto,
    /// On the CPU, each participant's regions in parallel.
    Cpu,
    /// On the GPU (a software adapter if that is all there is): every participant of an
    /// avatar in one batch of dispatches per attempt; cutting and zipping on the CPU.
    Gpu,
}

/// Where a client's implicit skins are polygonized: the choice made
/// ([`PolygonizerChoice::resolve`]).
#[derive(Debug, Clone, Default)]
pub enum Regions {
    /// On the CPU.
    #[default]
    Cpu,
    /// On this GPU (a context of the client's own, beside the renderer's).
    Gpu(Arc<GpuContext>),
}

impl PolygonizerChoice {
    /// The polygonizer this choice gives on this machine: `auto` takes the GPU only when the
    /// best adapter is a hardware one; `gpu` fails when there is no adapter at all.
    pub fn resolve(self) -> Result<Regions> {
        let gpu = || GpuContext::headless(vistel_gpu::AdapterPreference::HighPerformance);
        Ok(match self {
            PolygonizerChoice::Cpu => Regions::Cpu,
            PolygonizerChoice::Gpu => {
                Regions::Gpu(Arc::new(gpu().context("--polygonizer gpu: no GPU adapter to polygonize on")?))
            }
            PolygonizerChoice::Auto => match gpu() {
                Ok(ctx) if is_hardware(ctx.info.device_type) => Regions::Gpu(Arc::new(ctx)),
                _ => Regions::Cpu,
            },
        })
    }
}

/// True for an adapter that is a real GPU (not a software rasterizer).
pub fn is_hardware(t: wgpu::DeviceType) -> bool {
    use wgpu::DeviceType::*;
    matches!(t, DiscreteGpu | IntegratedGpu | VirtualGpu)
}

impl Regions {
    /// For logs and the side panel: `CPU`, or `GPU (adapter)`.
    pub fn describe(&self) -> String {
        match self {
            Regions::Cpu => "CPU".into(),
            Regions::Gpu(ctx) => format!("GPU ({})", ctx.info.name),
        }
    }
}

/// The region surfaces a [`Mesher`] draws: marching cubes on the CPU, or the same on the GPU.
enum SkinSurfaces {
    Cpu(DrawnSurfaces),
    Gpu(Box<GpuSurfaces<'static>>),
}

impl SkinSurfaces {
    fn as_dyn(&self) -> &dyn RegionSurfaces {
        match self {
            SkinSurfaces::Cpu(s) => s,
            SkinSurfaces::Gpu(s) => s.as_ref(),
        }
    }
}

impl RegionSurfaces for SkinSurfaces {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        self.as_dyn().surfaces(posed, grids)
    }

    fn display_share(&self) -> Option<f64> {
        self.as_dyn().display_share()
    }

    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        self.as_dyn().surfaces_batch(batch)
    }
}

/// The meshes of one frame.
#[derive(Debug, Clone, Default)]
pub struct MeshFrame {
    /// Which submission they answer.
    pub generation: u64,
    /// One mesh per pose submitted, in order.
    pub meshes: Vec<Mesh>,
    /// Wall time spent making them (milliseconds).
    pub ms: f64,
    /// Triangles in all.
    pub triangles: usize,
    /// Region seams that did not close (implicit model only; 0 is watertight).
    pub open_seams: usize,
    /// Skins handed back from the frame before: their participant's pose, skinning and level
    /// of detail were exactly the same.
    pub kept: usize,
}

/// A participant's skin as [`Mesher::mesh_batch`] hands it back: the mesh, the seams it
/// left open, whether it was kept from the frame before.
type Made = (Mesh, usize, bool);

/// The avatar preset every client has.
pub const DEFAULT_AVATAR: &str = "procedural";

/// The body an avatar description names: the preset `procedural`, a body description (the
/// TOML of `assets/body/procedural.toml`'s form) as text, or a glTF figure by content,
/// `gltf <sha256> <file name>`, found among the files this process loaded and the avatar
/// directories ([`avatar_dirs`]).
pub fn body_from_description(description: &str) -> Result<Body> {
    let params = vistel_avatar::BodyParams::default();
    if description.trim() == DEFAULT_AVATAR {
        return Ok(Body::procedural(params)?);
    }
    if let Some(rest) = description.trim().strip_prefix("gltf ") {
        let (hash, name) = rest.split_once(' ').unwrap_or((rest, ""));
        let path = find_gltf(hash, name)?;
        return Ok(Body::from_gltf(&path)?.body);
    }
    Ok(Body::from_toml("avatar description", description, params)?)
}

/// Largest glTF avatar file read, bytes.
const MAX_GLTF_AVATAR: u64 = 64 << 20;

/// glTF avatars this process has read, by the SHA-256 of their file.
static KNOWN_GLTF: std::sync::Mutex<Vec<(String, std::path::PathBuf)>> = std::sync::Mutex::new(Vec::new());

/// Where glTF avatars published by others are looked for: `VISTEL_AVATAR_DIR` (a
/// colon-separated list) and `<config dir>/vistel/avatars`.
pub fn avatar_dirs() -> Vec<std::path::PathBuf> {
    let mut dirs: Vec<std::path::PathBuf> =
        std::env::var_os("VISTEL_AVATAR_DIR").map(|v| std::env::split_paths(&v).collect()).unwrap_or_default();
    if let Some(c) = dirs::config_dir() {
        dirs.push(c.join("vistel").join("avatars"));
    }
    dirs
}

/// The SHA-256 of a file, hex.
fn file_hash(path: &std::path::Path) -> Result<String> {
    use sha2::Digest;
    let size = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?.len();
    if size > MAX_GLTF_AVATAR {
        bail!("{} has {size} bytes; a glTF avatar may have at most {MAX_GLTF_AVATAR}", path.display());
    }
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(sha2::Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}

/// The glTF file with content `hash`: one this process read, or one in the avatar
/// directories (by `name` first, then any `.gltf`/`.glb` there).
fn find_gltf(hash: &str, name: &str) -> Result<std::path::PathBuf> {
    find_gltf_in(hash, name, &avatar_dirs())
}

/// [`find_gltf`] over the directories `dirs`.
fn find_gltf_in(hash: &str, name: &str, dirs: &[std::path::PathBuf]) -> Result<std::path::PathBuf> {
    if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
        bail!("a glTF avatar description needs a SHA-256 (64 hex digits), got `{hash}`");
    }
    let known = KNOWN_GLTF.lock().map(|k| k.iter().find(|(h, _)| h == hash).map(|(_, p)| p.clone())).ok().flatten();
    if let Some(p) = known {
        return Ok(p);
    }
    let safe_name = std::path::Path::new(name).file_name().map(std::path::PathBuf::from);
    for dir in dirs {
        let mut candidates: Vec<std::path::PathBuf> = safe_name.iter().map(|n| dir.join(n)).collect();
        if let Ok(entries) = std::fs::read_dir(dir) {
            let mut others: Vec<std::path::PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| vistel_avatar::gltf_skin::is_gltf_path(p))
                .collect();
            others.sort();
            candidates.extend(others);
        }
        for c in candidates {
            if c.is_file() && file_hash(&c).is_ok_and(|h| h == hash) {
                if let Ok(mut k) = KNOWN_GLTF.lock() {
                    k.push((hash.to_string(), c.clone()));
                }
                return Ok(c);
            }
        }
    }
    let shown: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    bail!("the glTF avatar `{name}` (sha256 {hash}) is not here: put the same file in one of {}", shown.join(", "))
}

/// Reads an `--avatar` flag: the preset name, a body file, or a glTF figure, checked by
/// building the body; returns the description to publish (the preset name, the body file's
/// text, or `gltf <sha256> <file name>` — the others need the same file in an avatar
/// directory) and the body.
pub fn load_avatar(flag: &str) -> Result<(String, Body)> {
    if flag == DEFAULT_AVATAR {
        return Ok((flag.to_string(), body_from_description(flag)?));
    }
    let path = std::path::Path::new(flag);
    if vistel_avatar::gltf_skin::is_gltf_path(path) {
        let hash = file_hash(path).with_context(|| format!("reading the avatar {flag}"))?;
        let body = Body::from_gltf(path).with_context(|| format!("the avatar {flag} is not a usable body"))?.body;
        if let Ok(mut k) = KNOWN_GLTF.lock()
            && !k.iter().any(|(h, _)| *h == hash)
        {
            k.push((hash.clone(), path.to_path_buf()));
        }
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("avatar.gltf").replace(char::is_whitespace, "_");
        return Ok((format!("gltf {hash} {name}"), body));
    }
    let text = std::fs::read_to_string(flag).with_context(|| {
        format!("reading the avatar {flag} (use `{DEFAULT_AVATAR}`, a body TOML file, or a .gltf/.glb figure)")
    })?;
    if text.len() > vistel_net::MAX_AVATAR {
        bail!(
            "the avatar {flag} has {} bytes; a published description has at most {}",
            text.len(),
            vistel_net::MAX_AVATAR
        );
    }
    let body = body_from_description(&text).with_context(|| format!("the avatar {flag} is not a usable body"))?;
    Ok((text, body))
}

/// Makes skins for one body.
pub struct Mesher {
    body: Arc<Body>,
    /// The regions' layout per level of detail (`crate::lod::STEPS`): the finest made at
    /// once, the others when a participant first needs them.
    layouts: Vec<std::sync::OnceLock<Layout>>,
    grids: BakedBody,
    skin: SkinnedMesh,
    cell: f64,
    /// The implicit skins' region surfaces, those of the frame before kept: a seated
    /// participant's knees and feet are not polygonized again while they keep still; and
    /// where they are made. Swapped whole by [`Mesher::set_regions`] (a batch under way
    /// keeps the ones it started with).
    surfaces: std::sync::RwLock<(Arc<ReusedSurfaces<SkinSurfaces>>, Regions)>,
    /// Whole skins of this frame and the one before (each with the seams it left open), by
    /// the exact bits of what made them: a participant who keeps still (no motion source,
    /// gestures off, a stalled stream) is not skinned again.
    made: Mutex<FrameStore<(Mesh, usize)>>,
}

/// Most bytes of whole skins a [`Mesher`] keeps: a skin at 2 cm cells is about half a
/// megabyte, so two frames of a 16-person meeting on one avatar fit several times over.
const MAX_MADE_SKIN_BYTES: usize = 64 << 20;

/// The exact bits a skin depends on besides the body: the pose, the skinning, the level.
fn skin_key(pose: &Pose, skinning: Skinning, level: usize) -> Vec<u64> {
    let bits = |x: f32| u64::from(x.to_bits());
    let mut k = Vec::with_capacity(2 + 3 + 4 * (1 + pose.rotations.len()));
    k.extend([skinning as u64, level as u64]);
    k.extend(pose.root_position.to_array().map(bits));
    k.extend(pose.root_rotation.to_array().map(bits));
    for r in &pose.rotations {
        k.extend(r.to_array().map(bits));
    }
    k
}

/// The region surfaces of `body` made where `regions` says, and where that turned out to be:
/// the CPU where the GPU cannot take the avatar (its grids do not upload, its pipelines do
/// not build), with a warning.
fn skin_surfaces(
    body: &Arc<Body>,
    grids: &BakedBody,
    regions: &Regions,
) -> (Arc<ReusedSurfaces<SkinSurfaces>>, Regions) {
    let share = vistel_polygonize::simplify::DEFAULT_SHARE;
    let (surfaces, regions) = match regions {
        Regions::Cpu => (SkinSurfaces::Cpu(DrawnSurfaces { share }), Regions::Cpu),
        Regions::Gpu(ctx) => {
            let made = ResidentGrids::new(ctx, &[grids]).and_then(|resident| {
                GpuSurfaces::drawn_shared(ctx.clone(), vec![body.clone()], Arc::new(resident), share)
            });
            match made {
                Ok(gpu) => (SkinSurfaces::Gpu(Box::new(gpu)), Regions::Gpu(ctx.clone())),
                Err(e) => {
                    tracing::warn!("the GPU cannot polygonize this avatar ({e}); its regions are made on the CPU");
                    (SkinSurfaces::Cpu(DrawnSurfaces { share }), Regions::Cpu)
                }
            }
        }
    };
    (Arc::new(ReusedSurfaces::new(surfaces)), regions)
}

impl Mesher {
    /// Prepares the body's retained faces and skinning mesh for cells of `cell` metres, its
    /// regions polygonized on the CPU.
    pub fn new(body: Arc<Body>, cell: f64) -> Result<Self> {
        Self::with_regions(body, cell, &Regions::Cpu)
    }

    /// [`Mesher::new`] with the regions polygonized where `regions` says. Where the GPU
    /// cannot take the avatar (its grids do not upload, its pipelines do not build), the
    /// regions are made on the CPU, with a warning.
    pub fn with_regions(body: Arc<Body>, cell: f64, regions: &Regions) -> Result<Self> {
        if !(cell.is_finite() && (0.004..=0.1).contains(&cell)) {
            bail!("grid cell {cell} m is outside 0.004..=0.1");
        }
        let layouts: Vec<std::sync::OnceLock<Layout>> =
            crate::lod::STEPS.iter().map(|_| std::sync::OnceLock::new()).collect();
        let _ = layouts[0].set(Layout::new(&body, cell));
        let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {})?;
        // The skinning mode draws the rest polygonization with its short edges collapsed, as
        // the implicit skins are drawn (an imported figure's own mesh as it is).
        let skin = SkinnedMesh::for_display(&body, cell, vistel_polygonize::simplify::DEFAULT_SHARE);
        let surfaces = skin_surfaces(&body, &grids, regions);
        Ok(Mesher {
            body,
            layouts,
            grids,
            skin,
            cell,
            surfaces: std::sync::RwLock::new(surfaces),
            made: Mutex::new(FrameStore::default()),
        })
    }

    /// Where this mesher's regions are polygonized.
    pub fn regions(&self) -> Regions {
        self.surfaces.read().map(|s| s.1.clone()).unwrap_or_default()
    }

    /// From the next batch on, the regions are polygonized where `regions` says (on the CPU
    /// where the GPU cannot take the avatar, with a warning); the skins and surfaces kept
    /// from before are dropped, so the next frame shows the new path's.
    pub fn set_regions(&self, regions: &Regions) {
        let made = skin_surfaces(&self.body, &self.grids, regions);
        if let Ok(mut s) = self.surfaces.write() {
            *s = made;
        }
        if let Ok(mut m) = self.made.lock() {
            *m = FrameStore::default();
        }
    }

    /// The region surfaces in use.
    fn surfaces(&self) -> Option<Arc<ReusedSurfaces<SkinSurfaces>>> {
        self.surfaces.read().ok().map(|s| s.0.clone())
    }

    /// The cell of level of detail `level` (the finest past the last level).
    pub fn cell_at(&self, level: usize) -> f64 {
        crate::lod::cell_of(self.cell, level)
    }

    /// The regions' layout of `level` (the finest past the last level).
    fn layout(&self, level: usize) -> &Layout {
        let level = if level < self.layouts.len() { level } else { 0 };
        self.layouts[level].get_or_init(|| Layout::new(&self.body, self.cell_at(level)))
    }

    /// The body.
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// Starts a frame: the skins and region surfaces the frame that just ended did not ask
    /// for are dropped.
    fn next_frame(&self) {
        if let Some(s) = self.surfaces() {
            s.next_frame();
        }
        if let Ok(mut m) = self.made.lock() {
            m.next_frame();
        }
    }

    /// The skins of `jobs` (a pose and a level of detail each) made with `skinning`: each
    /// handed back where exactly the same skin was made in this frame or the one before, the
    /// others made together (the implicit ones in one batch: on the GPU one set of
    /// dispatches per attempt). Per job: the mesh, the seams it left open, whether it was
    /// kept.
    fn mesh_batch(&self, jobs: &[(&Pose, usize)], skinning: Skinning) -> Result<Vec<Made>> {
        let keys: Vec<Vec<u64>> = jobs.iter().map(|&(pose, level)| skin_key(pose, skinning, level)).collect();
        let mut out: Vec<Option<Made>> = match self.made.lock() {
            Ok(mut m) => keys.iter().map(|k| m.get(k).map(|(mesh, open)| (mesh, open, true))).collect(),
            Err(_) => vec![None; jobs.len()],
        };
        let missing: Vec<usize> = (0..jobs.len()).filter(|&i| out[i].is_none()).collect();
        let made = self.make(&missing.iter().map(|&i| jobs[i]).collect::<Vec<_>>(), skinning)?;
        if made.len() != missing.len() {
            bail!("{} skins asked of the batch, {} made", missing.len(), made.len());
        }
        let mut store = self.made.lock().ok();
        for (i, (mesh, open)) in missing.into_iter().zip(made) {
            if let Some(m) = store.as_mut() {
                let bytes =
                    std::mem::size_of_val(mesh.vertices.as_slice()) + std::mem::size_of_val(mesh.indices.as_slice());
                m.put(keys[i].clone(), (mesh.clone(), open), bytes, MAX_MADE_SKIN_BYTES);
            }
            out[i] = Some((mesh, open, false));
        }
        Ok(out.into_iter().flatten().collect())
    }

    /// The skins of `jobs` made with `skinning`, each with the seams it left open (the
    /// implicit model only; 0 is watertight).
    fn make(&self, jobs: &[(&Pose, usize)], skinning: Skinning) -> Result<Vec<(Mesh, usize)>> {
        use rayon::prelude::*;
        match skinning {
            Skinning::LinearBlend => Ok(jobs
                .par_iter()
                .map(|&(pose, _)| {
                    let (p, n) = self.skin.skin(&bone_transforms(&self.body, pose));
                    (crate::meeting::render_vertices(&p, &n, &self.skin.colors, &self.skin.triangles), 0)
                })
                .collect()),
            Skinning::Implicit => {
                let posed: Vec<PosedBody> = jobs
                    .par_iter()
                    .map(|&(pose, _)| PosedBody::with_grids(&self.body, &self.grids, pose))
                    .collect::<Result<_, _>>()?;
                let items: Vec<BatchItem> = posed
                    .iter()
                    .zip(jobs)
                    .map(|(posed, &(_, level))| BatchItem {
                        body: &self.body,
                        layout: self.layout(level),
                        posed,
                        avatar: 0,
                    })
                    .collect();
                // Shaded after the collapse (the vertices it removes are never shaded): the
                // same skins as `simplify::for_display` of the regions' polygonization.
                let surfaces = self.surfaces().context("the mesher's region surfaces are poisoned")?;
                let made = polygonize_regions_batch_for_display(
                    &items,
                    surfaces.as_ref(),
                    vistel_polygonize::simplify::DEFAULT_SHARE,
                );
                Ok(made.into_iter().map(|m| (crate::meeting::participant_mesh(&m.meshes), m.unmatched_loops)).collect())
            }
        }
    }

    /// One skin, made afresh; its open seams are added to `open_seams`.
    #[cfg(test)]
    fn mesh(&self, pose: &Pose, skinning: Skinning, level: usize, open_seams: &mut usize) -> Result<Mesh> {
        let (mesh, open) = self.make(&[(pose, level)], skinning)?.pop().context("one skin asked, none made")?;
        *open_seams += open;
        Ok(mesh)
    }
}

/// A participant to skin: whose body, in which pose, at which level of detail.
#[derive(Clone)]
pub struct Sitter {
    /// The participant's avatar.
    pub mesher: Arc<Mesher>,
    /// Their pose on their seat.
    pub pose: Pose,
    /// Level of detail (index into `crate::lod::STEPS`; 0, the finest, unless
    /// [`set_levels`] chose another).
    pub level: usize,
}

impl Sitter {
    /// `mesher`'s avatar in `pose` at the finest level.
    pub fn new(mesher: Arc<Mesher>, pose: Pose) -> Self {
        Sitter { mesher, pose, level: 0 }
    }
}

/// Each sitter's level of detail as `view` shows them, the sitter on seat `k` keeping
/// `levels[k]` (the level it had) near a level's limit
/// ([`crate::lod::LodView::level_after`]); `levels` becomes the levels chosen.
pub fn set_levels(sitters: &mut [Sitter], view: &crate::lod::LodView, levels: &mut Vec<usize>) {
    for (k, s) in sitters.iter_mut().enumerate() {
        let at = crate::lod::participant_centre(s.mesher.body(), &s.pose);
        s.level = view.level_after(s.mesher.cell, at, levels.get(k).copied());
    }
    *levels = sitters.iter().map(|s| s.level).collect();
}

/// The skins of several participants, each with its own body.
/// (Side by side: each skin is parallel inside too, but not throughout.)
pub fn mesh_all(sitters: &[Sitter], skinning: Skinning, generation: u64) -> Result<MeshFrame> {
    use rayon::prelude::*;
    let start = Instant::now();
    let mut out = MeshFrame { generation, ..Default::default() };
    // Each avatar's participants in one batch; the avatars side by side.
    let mut groups: Vec<(&Arc<Mesher>, Vec<usize>)> = Vec::new();
    for (k, s) in sitters.iter().enumerate() {
        match groups.iter_mut().find(|(m, _)| Arc::ptr_eq(m, &s.mesher)) {
            Some((_, ks)) => ks.push(k),
            None => groups.push((&s.mesher, vec![k])),
        }
    }
    // A new frame for each avatar's kept skins and surfaces (once per mesher, however many
    // sit).
    for (m, _) in &groups {
        m.next_frame();
    }
    let batches: Vec<(Vec<usize>, Vec<Made>)> = groups
        .into_par_iter()
        .map(|(m, ks)| {
            let jobs: Vec<(&Pose, usize)> = ks.iter().map(|&k| (&sitters[k].pose, sitters[k].level)).collect();
            m.mesh_batch(&jobs, skinning).map(|made| (ks, made))
        })
        .collect::<Result<_>>()?;
    let mut made: Vec<Option<Made>> = vec![None; sitters.len()];
    for (ks, batch) in batches {
        for (k, m) in ks.into_iter().zip(batch) {
            made[k] = Some(m);
        }
    }
    let made = made.into_iter().flatten();
    for (mesh, open, kept) in made {
        out.open_seams += open;
        out.kept += usize::from(kept);
        out.triangles += mesh.triangle_count();
        out.meshes.push(mesh);
    }
    out.ms = start.elapsed().as_secs_f64() * 1e3;
    Ok(out)
}

/// Every avatar of a meeting: a [`Mesher`] per avatar description, made when first seen
/// (its regions polygonized where the default avatar's are).
/// A description that does not make a usable body (corrupt, hostile, too big) falls back to
/// the default avatar, with one warning.
pub struct Avatars {
    cell: f64,
    default: Arc<Mesher>,
    made: HashMap<String, Arc<Mesher>>,
    warnings: Vec<String>,
}

impl Avatars {
    /// With the default avatar's mesher.
    pub fn new(default: Arc<Mesher>, cell: f64) -> Self {
        Avatars { cell, default, made: HashMap::new(), warnings: Vec::new() }
    }

    /// The mesher for `description` (`None`: not published yet → the default).
    pub fn get(&mut self, who: &str, description: Option<&str>) -> Arc<Mesher> {
        let Some(d) = description.filter(|d| d.trim() != DEFAULT_AVATAR) else { return self.default.clone() };
        if let Some(m) = self.made.get(d) {
            return m.clone();
        }
        let made = body_from_description(d)
            .and_then(|b| Mesher::with_regions(Arc::new(b), self.cell, &self.default.regions()));
        let m = match made {
            Ok(m) => Arc::new(m),
            Err(e) => {
                self.warnings.push(format!("{who}'s avatar is unusable ({e:#}); showing the default body"));
                self.default.clone()
            }
        };
        self.made.insert(d.to_string(), m.clone());
        m
    }

    /// Every avatar's regions polygonized where `regions` says from the next batch on (and
    /// those of avatars seen later).
    pub fn set_regions(&mut self, regions: &Regions) {
        self.default.set_regions(regions);
        for m in self.made.values() {
            if !Arc::ptr_eq(m, &self.default) {
                m.set_regions(regions);
            }
        }
    }

    /// Where the default avatar's regions are polygonized (and so every other's).
    pub fn regions(&self) -> Regions {
        self.default.regions()
    }

    /// Warnings since the last call.
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }
}

struct Job {
    generation: u64,
    sitters: Vec<Sitter>,
    skinning: Skinning,
}

/// Pending job (newest wins) and whether to stop.
type Slot = Arc<(Mutex<(Option<Job>, bool)>, Condvar)>;

/// [`mesh_all`] on its own thread. [`MeshWorker::submit`] replaces any job not yet started,
/// so a slow polygonization never queues up stale frames.
pub struct MeshWorker {
    slot: Slot,
    done: mpsc::Receiver<Result<MeshFrame, String>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MeshWorker {
    /// Starts the worker thread.
    pub fn new() -> Result<Self> {
        let slot: Slot = Arc::new((Mutex::new((None, false)), Condvar::new()));
        let (tx, done) = mpsc::channel();
        let s = slot.clone();
        let thread = std::thread::Builder::new().name("vistel-mesher".into()).spawn(move || {
            loop {
                let job = {
                    let (lock, cv) = &*s;
                    let Ok(mut g) = lock.lock() else { return };
                    loop {
                        if g.1 {
                            return;
                        }
                        if let Some(j) = g.0.take() {
                            break j;
                        }
                        g = match cv.wait(g) {
                            Ok(g) => g,
                            Err(_) => return,
                        };
                    }
                };
                let r = mesh_all(&job.sitters, job.skinning, job.generation).map_err(|e| format!("{e:#}"));
                if tx.send(r).is_err() {
                    return;
                }
            }
        })?;
        Ok(MeshWorker { slot, done, thread: Some(thread) })
    }

    /// Asks for the skins of `sitters` (replacing a job not yet started).
    pub fn submit(&self, sitters: Vec<Sitter>, skinning: Skinning, generation: u64) {
        let (lock, cv) = &*self.slot;
        if let Ok(mut g) = lock.lock() {
            g.0 = Some(Job { generation, sitters, skinning });
            cv.notify_one();
        }
    }

    /// The newest finished frame, if one finished since the last call.
    pub fn take(&self) -> Option<Result<MeshFrame, String>> {
        self.done.try_iter().last()
    }
}

impl Drop for MeshWorker {
    fn drop(&mut self) {
        let (lock, cv) = &*self.slot;
        if let Ok(mut g) = lock.lock() {
            g.1 = true;
            cv.notify_one();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_mesher() -> Arc<Mesher> {
        let body = Arc::new(body_from_description(DEFAULT_AVATAR).expect("the preset builds"));
        Arc::new(Mesher::new(body, 0.03).expect("mesher"))
    }

    #[test]
    fn unusable_avatar_descriptions_fall_back_to_the_default_with_one_warning() {
        let default = default_mesher();
        let mut avatars = Avatars::new(default.clone(), 0.03);
        assert!(Arc::ptr_eq(&avatars.get("Ada", None), &default));
        assert!(Arc::ptr_eq(&avatars.get("Ada", Some("procedural")), &default));
        for bad in ["[not toml", "segments = 3", "\u{0}\u{1}binary"] {
            assert!(Arc::ptr_eq(&avatars.get("Eve", Some(bad)), &default), "{bad:?}");
            // Asked again: the same fallback, no second warning.
            assert!(Arc::ptr_eq(&avatars.get("Eve", Some(bad)), &default));
        }
        let w = avatars.take_warnings();
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(w.iter().all(|w| w.starts_with("Eve's avatar is unusable")), "{w:?}");
        assert!(avatars.take_warnings().is_empty());
        // A real body file builds its own mesher.
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/body/procedural.toml"))
            .expect("the body file");
        let m = avatars.get("Grace", Some(&text));
        assert!(!Arc::ptr_eq(&m, &default));
        assert!(avatars.take_warnings().is_empty());
    }

    #[test]
    fn a_participant_who_keeps_still_is_not_skinned_again() {
        let m = default_mesher();
        let mut moving = Pose::rest(glam::Vec3::ZERO);
        moving.set_motion(vistel_humanoid::Bone::LeftLowerArm, vistel_humanoid::Motion::Flexion, 40.0).expect("flexes");
        let still = Pose::rest(glam::Vec3::new(1.0, 0.0, 0.0));
        let sitters = |p: &Pose| vec![Sitter::new(m.clone(), *p), Sitter::new(m.clone(), still)];
        let first = mesh_all(&sitters(&moving), Skinning::Implicit, 1).expect("skins");
        assert_eq!(first.kept, 0);
        // The same poses again: both skins handed back, exactly as made.
        let again = mesh_all(&sitters(&moving), Skinning::Implicit, 2).expect("skins");
        assert_eq!(again.kept, 2);
        assert_eq!(again.meshes, first.meshes);
        // One participant moves: their skin is made again (as a fresh one), the other's kept.
        moving.set_motion(vistel_humanoid::Bone::LeftLowerArm, vistel_humanoid::Motion::Flexion, 60.0).expect("flexes");
        let moved = mesh_all(&sitters(&moving), Skinning::Implicit, 3).expect("skins");
        assert_eq!(moved.kept, 1);
        assert_eq!(moved.meshes[1], first.meshes[1]);
        assert_ne!(moved.meshes[0], first.meshes[0]);
        let mut open = 0;
        assert_eq!(moved.meshes[0], m.mesh(&moving, Skinning::Implicit, 0, &mut open).expect("skin"));
        // Another skinning of the same pose is another skin.
        let lbs = mesh_all(&sitters(&moving), Skinning::LinearBlend, 4).expect("skins");
        assert_eq!(lbs.kept, 0);
    }

    /// The volume a closed render mesh encloses (its triangles' signed tetrahedra).
    fn volume(m: &Mesh) -> f64 {
        let p = |i: u32| glam::DVec3::from(m.vertices[i as usize].position.map(f64::from));
        m.indices.chunks_exact(3).map(|t| p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0).sum()
    }

    #[test]
    fn the_gpu_skins_a_meeting_as_the_cpu_does() {
        // Three participants of one avatar, two levels of detail, polygonized on lavapipe in
        // one batch: every seam closes, and each skin matches the CPU's. Not bit for bit: the
        // GPU refines its vertices in f32 (and where an edge crosses the surface twice may
        // settle on the other crossing). Before it refined them it placed them linearly on
        // the field's ratio form, about 1 mm out at 3 cm cells (2.6% of the volume, 0.2–0.4%
        // at 2 cm).
        let body = Arc::new(body_from_description(DEFAULT_AVATAR).expect("the preset builds"));
        let regions = PolygonizerChoice::Gpu.resolve().expect("lavapipe");
        assert!(matches!(regions, Regions::Gpu(_)));
        let gpu = Arc::new(Mesher::with_regions(body.clone(), 0.02, &regions).expect("mesher"));
        assert!(gpu.regions().describe().starts_with("GPU ("), "{}", gpu.regions().describe());
        let cpu = Arc::new(Mesher::new(body, 0.02).expect("mesher"));
        let rest = Pose::rest(glam::Vec3::ZERO);
        let mut elbow = Pose::rest(glam::Vec3::new(1.0, 0.0, 0.0));
        elbow.set_motion(vistel_humanoid::Bone::LeftLowerArm, vistel_humanoid::Motion::Flexion, 120.0).expect("flexes");
        let mut knee = Pose::rest(glam::Vec3::new(-1.0, 0.0, 0.0));
        knee.set_motion(vistel_humanoid::Bone::RightLowerLeg, vistel_humanoid::Motion::Flexion, 90.0).expect("flexes");
        let sitters = |m: &Arc<Mesher>| {
            let mut s: Vec<Sitter> = [rest, elbow, knee].into_iter().map(|p| Sitter::new(m.clone(), p)).collect();
            s[2].level = 1;
            s
        };
        let on_gpu = mesh_all(&sitters(&gpu), Skinning::Implicit, 1).expect("GPU skins");
        let on_cpu = mesh_all(&sitters(&cpu), Skinning::Implicit, 1).expect("CPU skins");
        assert_eq!((on_gpu.open_seams, on_cpu.open_seams), (0, 0));
        assert_eq!(on_gpu.meshes.len(), 3);
        for (k, (g, c)) in on_gpu.meshes.iter().zip(&on_cpu.meshes).enumerate() {
            let (tg, tc) = (g.triangle_count() as f64, c.triangle_count() as f64);
            assert!((tg / tc - 1.0).abs() < 0.005, "participant {k}: {tg} triangles on the GPU, {tc} on the CPU");
            let (vg, vc) = (volume(g), volume(c));
            eprintln!("participant {k}: {tg} and {tc} triangles, {vg} and {vc} m³");
            let tolerance = 0.001;
            assert!(
                vc > 0.03 && (vg / vc - 1.0).abs() < tolerance,
                "participant {k}: {vg} m³ on the GPU, {vc} m³ on the CPU"
            );
        }
        // The GPU made them: its stats count one batch per attempt, all three bodies' grids.
        let gpu_stats = || {
            let surfaces = gpu.surfaces().expect("surfaces");
            let SkinSurfaces::Gpu(s) = surfaces.inner() else { panic!("the GPU mesher polygonizes on the GPU") };
            s.stats()
        };
        let stats = gpu_stats();
        assert!(stats.batches >= 1 && stats.points > 0 && stats.cpu_fallbacks == 0, "{stats:?}");
        // A second avatar's mesher polygonizes where the default one does.
        let mut avatars = Avatars::new(gpu.clone(), 0.02);
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/body/procedural.toml"))
            .expect("the body file");
        let grace = avatars.get("Grace", Some(&text));
        assert!(matches!(grace.regions(), Regions::Gpu(_)));
        // Switched at run time (the side panel's choice): every avatar on the CPU, and back;
        // the next frame is made afresh where asked, not handed back from before.
        avatars.set_regions(&Regions::Cpu);
        assert!(matches!((avatars.regions(), grace.regions()), (Regions::Cpu, Regions::Cpu)));
        let switched = mesh_all(&sitters(&gpu), Skinning::Implicit, 2).expect("CPU skins");
        assert_eq!((switched.kept, switched.open_seams), (0, 0));
        assert_eq!(switched.meshes, on_cpu.meshes, "the CPU's skins, as the CPU mesher made them");
        avatars.set_regions(&regions);
        assert!(matches!(grace.regions(), Regions::Gpu(_)));
        let back = mesh_all(&sitters(&gpu), Skinning::Implicit, 3).expect("GPU skins");
        assert_eq!(back.kept, 0);
        assert_eq!(back.meshes, on_gpu.meshes, "the GPU's skins again");
        assert!(gpu_stats().batches >= 1);
    }

    #[test]
    fn auto_polygonizes_on_a_hardware_gpu_only() {
        use wgpu::DeviceType::*;
        assert!(is_hardware(DiscreteGpu) && is_hardware(IntegratedGpu) && is_hardware(VirtualGpu));
        assert!(!is_hardware(Cpu) && !is_hardware(Other));
        // Here: the CPU where the best adapter is a software one (lavapipe in CI).
        let best = GpuContext::headless(vistel_gpu::AdapterPreference::HighPerformance).expect("an adapter");
        let auto = PolygonizerChoice::Auto.resolve().expect("resolves");
        assert_eq!(matches!(auto, Regions::Gpu(_)), is_hardware(best.info.device_type), "{}", best.describe());
        assert!(matches!(PolygonizerChoice::Cpu.resolve().expect("resolves"), Regions::Cpu));
    }

    #[test]
    fn both_skinning_modes_draw_lean_skins() {
        // The live client's two modes draw skins of about the same size: the implicit one
        // collapsed every frame, the skinning one's rest mesh collapsed once.
        let m = default_mesher();
        let pose = Pose::rest(glam::Vec3::ZERO);
        let mut open = 0;
        let implicit = m.mesh(&pose, Skinning::Implicit, 0, &mut open).expect("implicit skin");
        let lbs = m.mesh(&pose, Skinning::LinearBlend, 0, &mut open).expect("skinned");
        assert_eq!(open, 0);
        let full = SkinnedMesh::new(m.body(), 0.03).triangles.len();
        let (a, b) = (implicit.triangle_count(), lbs.triangle_count());
        assert!(b * 10 < full * 9, "LBS draws {b} of its rest mesh's {full} triangles");
        assert!(b * 2 > a && a * 2 > b, "implicit {a} and LBS {b} triangles");
    }

    #[test]
    fn far_participants_are_skinned_at_coarser_levels() {
        // Seen from 12 m a participant's cell appears a pixel or so: the coarsest level, a
        // closed skin of far fewer triangles; from 1.5 m, the finest.
        let m = default_mesher();
        let pose = Pose::rest(glam::Vec3::ZERO);
        let rig = |z: f32| vistel_scene::StereoRig {
            pose: vistel_scene::CameraPose::look_at(glam::Vec3::new(0.0, 1.2, z), glam::Vec3::new(0.0, 1.2, 0.0)),
            ipd: 0.063,
            projection: vistel_scene::StereoProjection::Parallel { fov_y: 50f32.to_radians() },
            near: 0.05,
            far: 50.0,
        };
        let mut sitters = vec![Sitter::new(m.clone(), pose), Sitter::new(m.clone(), pose)];
        let near = crate::lod::LodView::of_rig(&rig(1.5), 640, 360, 8.0);
        let far = crate::lod::LodView::of_rig(&rig(12.0), 640, 360, 8.0);
        set_levels(&mut sitters[..1], &near, &mut Vec::new());
        set_levels(&mut sitters[1..], &far, &mut Vec::new());
        assert_eq!((sitters[0].level, sitters[1].level), (0, crate::lod::STEPS.len() - 1));
        let frame = mesh_all(&sitters, Skinning::Implicit, 1).expect("skins");
        assert_eq!(frame.open_seams, 0);
        let (fine, coarse) = (frame.meshes[0].triangle_count(), frame.meshes[1].triangle_count());
        assert!(coarse * 2 < fine, "{coarse} triangles at the coarsest level, {fine} at the finest");
        assert!((m.cell_at(2) / m.cell_at(0) - crate::lod::STEPS[2]).abs() < 1e-12);
        assert_eq!(m.cell_at(99), m.cell_at(0), "past the last level: the finest");
    }

    #[test]
    fn avatar_flags_are_checked_before_joining() {
        let e = load_avatar("/no/such/body.toml").expect_err("missing file refused");
        assert!(format!("{e:#}").contains("reading the avatar"), "{e:#}");
        let dir = std::env::temp_dir().join(format!("vistel-avatar-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let big = dir.join("big.toml");
        std::fs::write(&big, "#".repeat(vistel_net::MAX_AVATAR + 1)).expect("writes");
        let e = load_avatar(big.to_str().expect("utf-8")).expect_err("too big refused");
        assert!(format!("{e:#}").contains("at most"), "{e:#}");
        let corrupt = dir.join("corrupt.toml");
        std::fs::write(&corrupt, "[[segment]]\nname = 3\n").expect("writes");
        let e = load_avatar(corrupt.to_str().expect("utf-8")).expect_err("corrupt refused");
        assert!(format!("{e:#}").contains("not a usable body"), "{e:#}");
        let (d, _) = load_avatar(DEFAULT_AVATAR).expect("the preset");
        assert_eq!(d, DEFAULT_AVATAR);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn gltf_avatars_are_published_by_content_and_found_by_others() {
        let cesium = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/assets/avatars/CesiumMan.gltf");
        assert!(
            std::path::Path::new(cesium).exists(),
            "{cesium} is missing: the shared assets must sit beside the repository"
        );
        let (d, body) = load_avatar(cesium).expect("CesiumMan");
        // A short description: the file's SHA-256 and its name.
        let parts: Vec<&str> = d.split(' ').collect();
        assert_eq!(parts.len(), 3, "{d}");
        assert_eq!((parts[0], parts[1].len(), parts[2]), ("gltf", 64, "CesiumMan.gltf"));
        assert!(d.len() <= vistel_net::MAX_AVATAR);
        assert_eq!(body.segments.len(), 19);
        // This process loaded it, so the description resolves here.
        assert_eq!(body_from_description(&d).expect("resolves").segments.len(), 19);
        // Another file's hash is not found, and says where it was looked for.
        let other = format!("gltf {} CesiumMan.gltf", "0".repeat(64));
        let e = body_from_description(&other).expect_err("unknown content");
        assert!(format!("{e:#}").contains("is not here"), "{e:#}");
        let e = body_from_description("gltf nothex CesiumMan.gltf").expect_err("bad hash");
        assert!(format!("{e:#}").contains("64 hex digits"), "{e:#}");
        // A participant whose glTF avatar is missing here is shown with the default body.
        let default = Arc::new(
            Mesher::new(Arc::new(body_from_description(DEFAULT_AVATAR).expect("preset")), 0.02).expect("mesher"),
        );
        let mut avatars = Avatars::new(default.clone(), 0.02);
        let m = avatars.get("Heidi", Some(&other));
        assert!(Arc::ptr_eq(&m, &default));
        assert!(avatars.take_warnings().iter().any(|w| w.contains("Heidi")));
        // Someone else's copy in an avatar directory is found by its content, whatever its
        // name; a name with a path in it reads nothing outside the directory.
        let dir = std::env::temp_dir().join(format!("vistel-avatars-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let mut text = std::fs::read_to_string(cesium).expect("reads");
        text.push('\n'); // other bytes, the same figure
        let copy = dir.join("cesium-copy.gltf");
        std::fs::write(&copy, &text).expect("writes");
        let hash = file_hash(&copy).expect("hashes");
        assert_ne!(hash, parts[1]);
        let found =
            find_gltf_in(&hash, "../../etc/CesiumMan.gltf", std::slice::from_ref(&dir)).expect("found by content");
        assert_eq!(found, copy);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
