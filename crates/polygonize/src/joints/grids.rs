//! The region grids of a frame and what makes their surfaces (`RegionSurfaces`: the CPU
//! here, the GPU in `vistel_gpu`).

use crate::tetra::{Grid, TriangleMesh, ratio_form, sample_masked};
use crate::zone::Zone;
use glam::DVec3;
use rayon::prelude::*;
use std::time::{Duration, Instant};
use vistel_avatar::PosedBody;

/// One grid of a frame's regions: an object sampled over (part of) one region.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionGrid {
    /// The object sampled.
    pub object: usize,
    /// The grid.
    pub grid: Grid,
    /// The region's pieces: only cells that can meet them matter.
    pub region: Vec<Zone>,
}

impl RegionGrid {
    /// True when `p` is within a cell diagonal of the region (its cells can meet it).
    pub fn near(&self, p: DVec3) -> bool {
        let reach = self.grid.cell * 1.75;
        self.region.iter().any(|z| z.within(p, reach))
    }

    /// [`RegionGrid::near`] at every grid point, in the grid's point order. Each piece tests
    /// only the points in its bounds (grown by the reach), so a point far from every piece
    /// costs nothing: the same answers as asking `near` point by point, for a fraction of
    /// the work in a region of many pieces.
    pub fn near_mask(&self) -> Vec<bool> {
        let g = &self.grid;
        let reach = g.cell * 1.75;
        let [nx, ny, nz] = g.points;
        if g.point_count() == 0 {
            return Vec::new();
        }
        // Per piece, the index range its grown bounds cover (one point of slack each way:
        // the test below decides).
        let ranges: Vec<(&Zone, [std::ops::RangeInclusive<usize>; 3])> = self
            .region
            .iter()
            .filter_map(|z| {
                let b = z.bounds();
                let axis = |lo: f64, hi: f64, o: f64, n: usize| {
                    let first = ((lo - reach - o) / g.cell).floor() - 1.0;
                    let last = ((hi + reach - o) / g.cell).ceil() + 1.0;
                    (last >= 0.0 && first <= (n - 1) as f64 && first.is_finite() && last.is_finite())
                        .then(|| first.max(0.0) as usize..=(last as usize).min(n - 1))
                };
                Some((
                    z,
                    [
                        axis(b.min.x, b.max.x, g.origin.x, nx)?,
                        axis(b.min.y, b.max.y, g.origin.y, ny)?,
                        axis(b.min.z, b.max.z, g.origin.z, nz)?,
                    ],
                ))
            })
            .collect();
        let mut mask = vec![false; g.point_count()];
        mask.par_chunks_mut((nx * ny).max(1)).enumerate().for_each(|(k, slab)| {
            for (z, [ri, rj, rk]) in &ranges {
                if !rk.contains(&k) {
                    continue;
                }
                let row = RowDistance::new(z, g.cell);
                for j in rj.clone() {
                    let first = g.position(*ri.start(), j, k);
                    for (n, i) in ri.clone().enumerate() {
                        let m = &mut slab[j * nx + i];
                        if !*m {
                            // A point whose quick distance is within rounding of the reach
                            // is decided by the zone's own test (the mask answers as `near`).
                            let d = row.at(first, n);
                            *m =
                                if (d - reach).abs() > 1e-9 { d < reach } else { z.within(g.position(i, j, k), reach) };
                        }
                    }
                }
            }
        });
        mask
    }
}

/// A zone's signed distance at the points of a grid row (`first` plus `n` cells along x),
/// in the zone's frame stepped cell by cell: cheaper than [`Zone::distance`] at each point,
/// and equal to it to rounding.
enum RowDistance {
    Ball { centre: DVec3, radius: f64, step: DVec3 },
    Box { centre: DVec3, to_local: glam::DMat3, step: DVec3, inner: DVec3, round: f64 },
}

impl RowDistance {
    fn new(z: &Zone, cell: f64) -> RowDistance {
        match *z {
            Zone::Ball { centre, radius } => RowDistance::Ball { centre, radius, step: DVec3::X * cell },
            Zone::Box { centre, rotation, half, round } => {
                let to_local = glam::DMat3::from_quat(rotation.inverse());
                RowDistance::Box {
                    centre,
                    to_local,
                    step: to_local * (DVec3::X * cell),
                    inner: half - DVec3::splat(round),
                    round,
                }
            }
        }
    }

    fn at(&self, first: DVec3, n: usize) -> f64 {
        match *self {
            RowDistance::Ball { centre, radius, step } => (first + step * n as f64 - centre).length() - radius,
            RowDistance::Box { centre, to_local, step, inner, round } => {
                let q = (to_local * (first - centre) + step * n as f64).abs() - inner;
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - round
            }
        }
    }
}

/// The surfaces of a frame's region grids, and the time spent sampling the field.
#[derive(Debug, Clone, Default)]
pub struct Surfaces {
    /// One mesh per grid, in order: closed inside the grid, consistently oriented.
    pub meshes: Vec<TriangleMesh>,
    /// Wall time of the field sampling (included in the total).
    pub field_time: Duration,
    /// Grid points where the field was sampled (a region grid samples only the points near
    /// its region, [`RegionGrid::near_mask`]; a surface kept from the frame before samples
    /// none).
    pub points: usize,
}

/// What samples the field on the region grids and extracts their surfaces: the CPU here
/// ([`CpuSurfaces`]), or the GPU (`vistel_gpu::polygonize::GpuSurfaces`), all grids of a
/// frame at once.
pub trait RegionSurfaces: Sync {
    /// The surface `F = 0` of `posed`'s object in each grid.
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces;

    /// `Some(share)` when the surfaces are made to be drawn with edges under `share` of the
    /// cell collapsed: the retained faces then come from the layout's collapsed
    /// [`Retained::display`](super::Retained::display) shapes where it was made with that share. `None` (the
    /// default): every retained face of `W`.
    fn display_share(&self) -> Option<f64> {
        None
    }

    /// The surfaces of several bodies' grids — (avatar index, posed body, grids) each —
    /// made together: side by side unless the maker batches them itself (each body is
    /// parallel inside too).
    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        batch.par_iter().map(|(_, posed, grids)| self.surfaces(posed, grids)).collect()
    }
}

impl<S: RegionSurfaces + ?Sized> RegionSurfaces for &S {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        (**self).surfaces(posed, grids)
    }

    fn display_share(&self) -> Option<f64> {
        (**self).display_share()
    }

    fn surfaces_batch(&self, batch: &[(usize, &PosedBody, &[RegionGrid])]) -> Vec<Surfaces> {
        (**self).surfaces_batch(batch)
    }
}

/// The CPU reference: the posed field (with contact) sampled near each region, marching
/// tetrahedra, every vertex refined onto the field along its grid edge
/// ([`crate::extract_refined`]: secant steps on the straightened field).
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuSurfaces;

impl RegionSurfaces for CpuSurfaces {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        cpu_surfaces(posed, grids, false)
    }
}

/// The region surfaces the meeting draws: marching cubes, each face decided by its own
/// corners ([`crate::extract_cubes_refined`]: a third of marching tetrahedra's vertices, each
/// refined as [`CpuSurfaces`] refines it, to 10 µm); the drawn skin's short edges are then
/// collapsed on the refined vertices ([`crate::polygonize_regions_batch_for_display`]). The
/// reference and the GPU comparison use [`CpuSurfaces`].
#[derive(Debug, Clone, Copy)]
pub struct DrawnSurfaces {
    /// The share of the cell under which the drawn skin's edges collapse
    /// ([`crate::simplify::DEFAULT_SHARE`]): its retained faces come from the layout's display
    /// shapes of that share ([`Layout::display_share`](super::Layout::display_share)).
    pub share: f64,
}

impl RegionSurfaces for DrawnSurfaces {
    fn surfaces(&self, posed: &PosedBody, grids: &[RegionGrid]) -> Surfaces {
        cpu_surfaces(posed, grids, true)
    }

    fn display_share(&self) -> Option<f64> {
        Some(self.share)
    }
}

/// The CPU surfaces of `grids`: marching tetrahedra refined to 1 µm, or with `drawn`
/// marching cubes refined to 10 µm.
fn cpu_surfaces(posed: &PosedBody, grids: &[RegionGrid], drawn: bool) -> Surfaces {
    let mut out = Surfaces::default();
    // Each object's straightened samples for the first guesses (every segment we build
    // has Wyvill's density; another's would only make those guesses a little worse).
    let straighten: Vec<_> =
        posed.objects().objects().iter().map(|o| ratio_form(vistel_field::Density::Wyvill, o.threshold())).collect();
    for g in grids {
        let Some(straighten) = straighten.get(g.object) else {
            // (No such object: an empty surface keeps the meshes one per grid.)
            out.meshes.push(TriangleMesh::default());
            continue;
        };
        let field = |p: DVec3| posed.field_value(g.object, p);
        let sampling = Instant::now();
        let mask = g.near_mask();
        out.points += mask.iter().filter(|&&m| m).count();
        let values = sample_masked(&g.grid, &field, &mask);
        out.field_time += sampling.elapsed();
        let with_gradient = |p: DVec3| {
            let f = posed.field(g.object, p);
            (f.value, f.gradient)
        };
        out.meshes.push(crate::tetra::extract_refined_as(
            &g.grid,
            &values,
            (&with_gradient, &field),
            straighten,
            drawn,
        ));
    }
    out
}
