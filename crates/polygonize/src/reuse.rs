//! Region surfaces kept from one frame to the next.
//!
//! A region grid's surface is a function of the grid, its region's pieces and the field
//! inside it — and the field there is made only by the pieces of the posed body whose bounds
//! meet the grid ([`PosedBody::state_within`]). A seated participant's knees and feet keep
//! their pose while the upper body talks and gestures (and a participant whose pose stops
//! changing keeps all of it), so their grids are, bit for bit, what they were a frame before;
//! [`ReusedSurfaces`] hands back the surface made then instead of sampling and extracting it
//! again. The key is the exact bits of everything the surface depends on, compared whole
//! (never a hash alone), so a reused surface is exactly the surface that would have been
//! made. (The grid that holds a seated body's hips also holds its chest and shoulders, so it
//! changes every frame: in `vistel bench`'s meeting about a third of the grids are reused.)

use crate::joints::{RegionGrid, RegionSurfaces, Surfaces};
use crate::tetra::TriangleMesh;
use rustc_hash::FxHashMap;
use std::hash::{Hash, Hasher};
use std::sync::Mutex;
use vistel_avatar::PosedBody;
use vistel_field::Aabb;

/// Most bytes of surfaces kept (vertices, triangles, keys): a participant's region surfaces
/// at 2 cm cells take about 1 MB a frame, so two frames of a 16-person meeting about a tenth
/// of it; past it new surfaces are made but not kept.
pub const MAX_KEPT_BYTES: usize = 256 << 20;

/// How many reuses a [`ReusedSurfaces`] has made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReuseStats {
    /// Region grids asked for.
    pub grids: u64,
    /// Of them, surfaces handed back from an earlier frame.
    pub reused: u64,
}

#[derive(Debug)]
struct Kept<V> {
    key: Vec<u64>,
    value: V,
    bytes: usize,
    /// The frame it was last asked for in.
    frame: u64,
}

/// Values kept by their exact keys (the bits of everything they were made from) for the
/// frame they were asked for in and the next; a hash picks the bucket, the whole key
/// decides. What [`ReusedSurfaces`] keeps its surfaces in, and the live mesher its skins.
#[derive(Debug)]
pub struct FrameStore<V> {
    frame: u64,
    kept: FxHashMap<u64, Vec<Kept<V>>>,
    /// Bytes kept (values and keys).
    bytes: usize,
}

impl<V> Default for FrameStore<V> {
    fn default() -> Self {
        FrameStore { frame: 0, kept: FxHashMap::default(), bytes: 0 }
    }
}

impl<V: Clone> FrameStore<V> {
    /// Starts a frame: what the frame that just ended did not ask for is dropped.
    pub fn next_frame(&mut self) {
        self.frame += 1;
        let keep_from = self.frame.saturating_sub(1);
        self.kept.retain(|_, list| {
            list.retain(|k| k.frame >= keep_from);
            !list.is_empty()
        });
        self.bytes = self.kept.values().flatten().map(|k| k.bytes).sum();
    }

    /// The value kept under `key`, marked as asked for in this frame.
    pub fn get(&mut self, key: &[u64]) -> Option<V> {
        let frame = self.frame;
        let hit = self.kept.get_mut(&hash_of(key)).and_then(|list| list.iter_mut().find(|e| e.key == key));
        hit.map(|e| {
            e.frame = frame;
            e.value.clone()
        })
    }

    /// Keeps `value` (`bytes` large) under `key`, unless that would pass `max` bytes or it is
    /// kept already (two asks of one batch may be the same).
    pub fn put(&mut self, key: Vec<u64>, value: V, bytes: usize, max: usize) {
        let bytes = bytes + 8 * key.len();
        if self.bytes + bytes > max {
            return;
        }
        let frame = self.frame;
        let list = self.kept.entry(hash_of(&key)).or_default();
        if !list.iter().any(|e| e.key == key) {
            list.push(Kept { key, value, bytes, frame });
            self.bytes += bytes;
        }
    }
}

/// A hash of an exact key.
fn hash_of(key: &[u64]) -> u64 {
    let mut h = rustc_hash::FxHasher::default();
    key.hash(&mut h);
    h.finish()
}

/// Another maker of region surfaces (`inner`), with the surfaces of the frame before kept:
/// a grid whose key — the avatar, the object, the grid, the region's pieces and the state of
/// every piece of the field that reaches it — equals one made in this frame or the one
/// before gets that surface back. Call [`ReusedSurfaces::next_frame`] once per frame.
///
/// The state says how a body is posed, not which body it is: keep one per avatar (as the
/// live mesher does), or give each avatar of a batch its own index (`BatchItem::avatar`);
/// [`RegionSurfaces::surfaces`] counts as one avatar of its own.
#[derive(Debug)]
pub struct ReusedSurfaces<S> {
    inner: S,
    cache: Mutex<(FrameStore<TriangleMesh>, ReuseStats)>,
}

/// The exact bits a grid's surface depends on.
fn key(avatar: usize, posed: &PosedBody, g: &RegionGrid) -> Vec<u64> {
    let grid = &g.grid;
    let mut k = Vec::with_capacity(256);
    k.extend([avatar as u64, g.object as u64]);
    k.extend([grid.origin.x, grid.origin.y, grid.origin.z, grid.cell].map(f64::to_bits));
    k.extend(grid.points.map(|n| n as u64));
    k.push(g.region.len() as u64);
    for z in &g.region {
        z.push_words(&mut k);
    }
    // Every sample and every refined vertex lies in the grid's box; a cell more on each side
    // is margin for rounding.
    let extent = grid.points.map(|n| n.saturating_sub(1) as f64 * grid.cell);
    let max = grid.origin + glam::DVec3::from_array(extent);
    posed.state_within(Aabb::new(grid.origin, max).expanded(grid.cell), &mut k);
    k
}

impl<S: RegionSurfaces> ReusedSurfaces<S> {
    /// `inner`, with nothing kept yet.
    pub fn new(inner: S) -> Self {
        ReusedSurfaces { inner, cache: Mutex::new((FrameStore::default(), ReuseStats::default())) }
    }

    /// The maker of new surfaces.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// Starts a frame: surfaces not asked for in the frame that just ended are dropped.
    pub fn next_frame(&self) {
        self.cache.lock().unwrap_or_else(|e| e.into_inner()).0.next_frame();
    }

    /// Reuses so far.
    pub fn stats(&self) -> ReuseStats {
        self.cache.lock().unwrap_or_else(|e| e.into_inner()).1
    }
}

impl<S: RegionSurfaces> RegionSurfaces for ReusedSurfaces<S> {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        self.surfaces_batch(&[(usize::MAX, posed, grids)]).pop().unwrap_or_default()
    }

    fn display_share(&self) -> Option<f64> {
        self.inner.display_share()
    }

    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        use rayon::prelude::*;
        let keys: Vec<Vec<Vec<u64>>> = batch
            .par_iter()
            .map(|(avatar, posed, grids)| grids.iter().map(|g| key(*avatar, posed, g)).collect())
            .collect();
        // What is kept, and which grids are new.
        let mut found: Vec<Vec<Option<TriangleMesh>>> = Vec::with_capacity(batch.len());
        {
            let (store, stats) = &mut *self.cache.lock().unwrap_or_else(|e| e.into_inner());
            for body in &keys {
                let row: Vec<Option<TriangleMesh>> = body.iter().map(|k| store.get(k)).collect();
                stats.grids += body.len() as u64;
                stats.reused += row.iter().filter(|m| m.is_some()).count() as u64;
                found.push(row);
            }
        }
        let missing: Vec<Vec<RegionGrid>> = batch
            .iter()
            .zip(&found)
            .map(|((_, _, grids), row)| {
                grids.iter().zip(row).filter(|(_, m)| m.is_none()).map(|(g, _)| g.clone()).collect()
            })
            .collect();
        let asks: Vec<(usize, &PosedBody, &[RegionGrid])> =
            batch.iter().zip(&missing).map(|(&(a, p, _), m)| (a, p, m.as_slice())).collect();
        let made = if missing.iter().all(Vec::is_empty) {
            vec![Surfaces::default(); batch.len()]
        } else {
            self.inner.surfaces_batch(&asks)
        };
        let (store, _) = &mut *self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let mut out = Vec::with_capacity(batch.len());
        for ((row, body_keys), new) in found.into_iter().zip(keys).zip(made) {
            let mut new_meshes = new.meshes.into_iter();
            let mut meshes = Vec::with_capacity(row.len());
            for (kept, k) in row.into_iter().zip(body_keys) {
                match kept {
                    Some(m) => meshes.push(m),
                    None => {
                        let m = new_meshes.next().unwrap_or_default();
                        let bytes = m.positions.len() * std::mem::size_of::<glam::DVec3>()
                            + m.triangles.len() * std::mem::size_of::<[u32; 3]>();
                        store.put(k, m.clone(), bytes, MAX_KEPT_BYTES);
                        meshes.push(m);
                    }
                }
            }
            out.push(Surfaces { meshes, field_time: new.field_time, points: new.points });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_store_keeps_a_frame_and_the_next_within_its_bytes() {
        let mut s: FrameStore<u32> = FrameStore::default();
        let key = |v: u64| vec![v, 7];
        s.put(key(1), 10, 100, 1000);
        assert_eq!(s.get(&key(1)), Some(10));
        // Another key: not found (the whole key decides).
        assert_eq!(s.get(&key(2)), None);
        // Past the byte limit: not kept.
        s.put(key(2), 20, 950, 1000);
        assert_eq!(s.get(&key(2)), None);
        // Asked for in the next frame: kept; not asked for in a whole frame: dropped.
        s.next_frame();
        assert_eq!(s.get(&key(1)), Some(10));
        s.next_frame();
        s.next_frame();
        assert_eq!(s.get(&key(1)), None);
        assert_eq!(s.bytes, 0);
        // Kept once however often it is put.
        s.put(key(3), 30, 10, 1000);
        s.put(key(3), 31, 10, 1000);
        assert_eq!(s.get(&key(3)), Some(30));
        assert_eq!(s.bytes, 10 + 16);
    }
}
