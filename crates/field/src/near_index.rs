//! Which primitives of an object may hold a point: per axis, a row of bins over the object's
//! bounds with one bit per primitive in each bin, built once per object (a posed body builds
//! its objects per pose). A point's candidates are the primitives whose bounds reach its bin
//! on all three axes — the primitives whose bounds meet the point's cell of a fine grid (64³
//! cells for three rows of 64 masks). A body object has about forty primitives and a point
//! lies inside the bounds of two to five of them, so testing every primitive's bounds was
//! most of a cheap field lookup's cost, and a coarse grid (8³ cells, tried first) still left
//! a handful of candidates per point whose bounds do not hold it.

use crate::aabb::Aabb;
use glam::DVec3;

/// Bins per axis.
const BINS: usize = 64;

/// Primitives an index can hold (one bit each in a bin's mask).
pub(crate) const MAX_INDEXED: usize = 64;

/// The rows: per axis and bin, the mask of the primitives whose bounds reach into it.
#[derive(Debug, Clone)]
pub(crate) struct NearIndex {
    min: DVec3,
    /// Bins per metre on each axis (0 on an axis of no extent: one bin).
    scale: DVec3,
    masks: [[u64; BINS]; 3],
}

impl NearIndex {
    /// The index of `prims` (each primitive's bounds) over `bounds`, their union; `None` with
    /// more than [`MAX_INDEXED`] primitives or bounds that are not finite.
    pub(crate) fn new(bounds: Aabb, prims: &[Aabb]) -> Option<NearIndex> {
        if prims.len() > MAX_INDEXED || bounds.is_empty() || !bounds.min.is_finite() || !bounds.max.is_finite() {
            return None;
        }
        let size = bounds.size();
        let per = |e: f64| if e > 0.0 { BINS as f64 / e } else { 0.0 };
        let mut index = NearIndex {
            min: bounds.min,
            scale: DVec3::new(per(size.x), per(size.y), per(size.z)),
            masks: [[0; BINS]; 3],
        };
        for (i, b) in prims.iter().enumerate() {
            if b.is_empty() {
                continue;
            }
            let (lo, hi) = (index.coords(b.min), index.coords(b.max));
            for axis in 0..3 {
                for bin in &mut index.masks[axis][lo[axis]..=hi[axis]] {
                    *bin |= 1 << i;
                }
            }
        }
        Some(index)
    }

    /// The bins of `p`, clamped into the rows. Monotone in each coordinate, so a point inside
    /// a primitive's bounds lies in bins between those of the bounds' corners.
    fn coords(&self, p: DVec3) -> [usize; 3] {
        let c = (p - self.min) * self.scale;
        [c.x, c.y, c.z].map(|v| if v > 0.0 { (v as usize).min(BINS - 1) } else { 0 })
    }

    /// The primitives whose bounds may hold `p` (a superset of those that do), as a mask.
    pub(crate) fn candidates(&self, p: DVec3) -> u64 {
        let [x, y, z] = self.coords(p);
        self.masks[0][x] & self.masks[1][y] & self.masks[2][z]
    }
}

/// Candidate primitive indices, lowest first: the set bits of an index's mask, or every
/// index of an object without one.
#[derive(Debug, Clone)]
pub(crate) enum Candidates {
    /// The set bits of a mask.
    Bits(u64),
    /// Every index in the range.
    All(std::ops::Range<usize>),
}

impl Iterator for Candidates {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        match self {
            Candidates::Bits(mask) => {
                if *mask == 0 {
                    return None;
                }
                let i = mask.trailing_zeros() as usize;
                *mask &= *mask - 1;
                Some(i)
            }
            Candidates::All(r) => r.next(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_candidates_hold_every_primitive_whose_bounds_hold_the_point() {
        let prims: Vec<Aabb> = (0..40)
            .map(|i| {
                let c = DVec3::new((i % 5) as f64 * 0.2, (i / 5) as f64 * 0.25, ((i * 7) % 3) as f64 * 0.1);
                Aabb { min: c - DVec3::splat(0.12), max: c + DVec3::new(0.15, 0.3, 0.1) }
            })
            .chain([Aabb { min: DVec3::new(0.3, 0.5, 0.0), max: DVec3::new(0.3, 0.9, 0.0) }])
            .collect();
        let bounds = prims.iter().fold(Aabb::EMPTY, |a, b| a.union(*b));
        let index = NearIndex::new(bounds, &prims).expect("40 primitives");
        let mut state = 7u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pruned = 0;
        for k in 0..20000 {
            let p = if k % 10 == 0 {
                // On a primitive's faces and corners.
                let b = prims[k % prims.len()];
                DVec3::new(if next() < 0.5 { b.min.x } else { b.max.x }, b.min.y, b.max.z)
            } else {
                bounds.min - DVec3::splat(0.05)
                    + (bounds.size() + DVec3::splat(0.1)) * DVec3::new(next(), next(), next())
            };
            let mask = index.candidates(p);
            for (i, b) in prims.iter().enumerate() {
                if b.contains(p) {
                    assert!(mask & (1 << i) != 0, "primitive {i} holds {p} but is not a candidate");
                }
            }
            pruned += prims.len() - mask.count_ones() as usize;
        }
        assert!(pruned > 20000 * 20, "the index prunes little: {pruned}");
        assert_eq!(Candidates::Bits(0b1010_0101).collect::<Vec<_>>(), vec![0, 2, 5, 7]);
        assert_eq!(Candidates::All(3..6).collect::<Vec<_>>(), vec![3, 4, 5]);
    }

    #[test]
    fn too_many_primitives_or_unbounded_objects_get_no_index() {
        let b = Aabb { min: DVec3::ZERO, max: DVec3::ONE };
        assert!(NearIndex::new(b, &vec![b; MAX_INDEXED + 1]).is_none());
        assert!(NearIndex::new(Aabb { min: DVec3::ZERO, max: DVec3::splat(f64::INFINITY) }, &[b]).is_none());
        assert!(NearIndex::new(Aabb::EMPTY, &[]).is_none());
        // A flat object (no extent on an axis) is one cell thick there.
        let flat = Aabb { min: DVec3::ZERO, max: DVec3::new(1.0, 0.0, 1.0) };
        let index = NearIndex::new(flat, &[flat]).expect("one primitive");
        assert_eq!(index.candidates(DVec3::new(0.5, 0.0, 0.5)), 1);
    }
}
