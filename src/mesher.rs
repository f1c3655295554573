//! Participants' skins per frame: the implicit model (retained faces plus polygonized joint
//! regions) or the linear-blend-skinning baseline, on the calling thread or on a worker
//! thread that always takes the newest poses (a window keeps drawing while it works).

use anyhow::{Result, bail};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;
use vistel_avatar::{Body, Pose, PosedBody};
use vistel_polygonize::{Layout, SkinnedMesh, bone_transforms, polygonize_regions_posed};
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
}

/// Makes skins for one body.
pub struct Mesher {
    body: Arc<Body>,
    layout: Layout,
    skin: SkinnedMesh,
    cell: f64,
}

impl Mesher {
    /// Prepares the body's retained faces and skinning mesh for cells of `cell` metres.
    pub fn new(body: Arc<Body>, cell: f64) -> Result<Self> {
        if !(cell.is_finite() && (0.004..=0.1).contains(&cell)) {
            bail!("grid cell {cell} m is outside 0.004..=0.1");
        }
        let layout = Layout::new(&body, cell);
        let skin = SkinnedMesh::new(&body, cell);
        Ok(Mesher { body, layout, skin, cell })
    }

    /// The skins of `poses` as render meshes.
    pub fn meshes(&self, poses: &[Pose], skinning: Skinning, generation: u64) -> Result<MeshFrame> {
        let start = Instant::now();
        let mut out = MeshFrame { generation, ..Default::default() };
        for pose in poses {
            let mesh = match skinning {
                Skinning::LinearBlend => {
                    let (p, n) = self.skin.skin(&bone_transforms(&self.body, pose));
                    crate::meeting::render_vertices(&p, &n, &self.skin.colors, &self.skin.triangles)
                }
                Skinning::Implicit => {
                    let posed = PosedBody::new(&self.body, pose)?;
                    let r = polygonize_regions_posed(&self.body, &self.layout, &posed, self.cell);
                    out.open_seams += r.unmatched_loops;
                    crate::meeting::participant_mesh(&r.meshes)
                }
            };
            out.triangles += mesh.triangle_count();
            out.meshes.push(mesh);
        }
        out.ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }
}

struct Job {
    generation: u64,
    poses: Vec<Pose>,
    skinning: Skinning,
}

/// Pending job (newest wins) and whether to stop.
type Slot = Arc<(Mutex<(Option<Job>, bool)>, Condvar)>;

/// A [`Mesher`] on its own thread. [`MeshWorker::submit`] replaces any job not yet started,
/// so a slow polygonization never queues up stale frames.
pub struct MeshWorker {
    slot: Slot,
    done: mpsc::Receiver<Result<MeshFrame, String>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MeshWorker {
    /// Starts the worker thread.
    pub fn new(mesher: Mesher) -> Result<Self> {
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
                let r = mesher.meshes(&job.poses, job.skinning, job.generation).map_err(|e| format!("{e:#}"));
                if tx.send(r).is_err() {
                    return;
                }
            }
        })?;
        Ok(MeshWorker { slot, done, thread: Some(thread) })
    }

    /// Asks for the skins of `poses` (replacing a job not yet started).
    pub fn submit(&self, poses: Vec<Pose>, skinning: Skinning, generation: u64) {
        let (lock, cv) = &*self.slot;
        if let Ok(mut g) = lock.lock() {
            g.0 = Some(Job { generation, poses, skinning });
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
