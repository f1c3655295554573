//! Axis-aligned bounding boxes in `f64`.

use glam::DVec3;

/// An axis-aligned box; empty when `min > max` on any axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (identity of [`Aabb::union`]).
    pub const EMPTY: Aabb = Aabb { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) };

    /// The box spanned by two corners (in any order).
    pub fn new(a: DVec3, b: DVec3) -> Self {
        Aabb { min: a.min(b), max: a.max(b) }
    }

    /// The smallest box holding all points.
    pub fn from_points(points: impl IntoIterator<Item = DVec3>) -> Self {
        points.into_iter().fold(Aabb::EMPTY, |b, p| b.include(p))
    }

    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// This box grown to hold `p`.
    pub fn include(self, p: DVec3) -> Self {
        Aabb { min: self.min.min(p), max: self.max.max(p) }
    }

    /// The smallest box holding both.
    pub fn union(self, o: Aabb) -> Self {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }

    /// The common part (possibly empty) — the paper's intersection box.
    pub fn intersection(self, o: Aabb) -> Self {
        Aabb { min: self.min.max(o.min), max: self.max.min(o.max) }
    }

    /// The box grown by `margin` on every side.
    pub fn expanded(self, margin: f64) -> Self {
        Aabb { min: self.min - DVec3::splat(margin), max: self.max + DVec3::splat(margin) }
    }

    /// True when `p` lies in the closed box.
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Edge lengths.
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Length of the diagonal (0 for an empty box).
    pub fn diagonal(&self) -> f64 {
        if self.is_empty() { 0.0 } else { self.size().length() }
    }

    /// Volume (0 for an empty box).
    pub fn volume(&self) -> f64 {
        let s = self.size().max(DVec3::ZERO);
        s.x * s.y * s.z
    }

    /// The eight corners, x varying fastest, then y, then z.
    pub fn corners(&self) -> [DVec3; 8] {
        std::array::from_fn(|k| {
            DVec3::new(
                if k & 1 == 0 { self.min.x } else { self.max.x },
                if k & 2 == 0 { self.min.y } else { self.max.y },
                if k & 4 == 0 { self.min.z } else { self.max.z },
            )
        })
    }

    /// The box holding this one carried by `x ↦ rotation · x + translation` (empty stays
    /// empty).
    pub fn transformed(&self, rotation: glam::DQuat, translation: DVec3) -> Self {
        if self.is_empty() {
            return *self;
        }
        Aabb::from_points(self.corners().map(|c| rotation * c + translation))
    }

    /// The box scaled by `k` about `c`.
    pub fn scaled_about(self, c: DVec3, k: f64) -> Self {
        Aabb::new(c + (self.min - c) * k, c + (self.max - c) * k)
    }

    /// Parameter interval `[t0, t1]` where the ray `o + t d` is inside the box, clipped to
    /// `[tmin, tmax]`; `None` when it misses.
    pub fn ray_interval(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (tmin, tmax);
        for k in 0..3 {
            if d[k] == 0.0 {
                if o[k] < self.min[k] || o[k] > self.max[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d[k];
            let (mut a, mut b) = ((self.min[k] - o[k]) * inv, (self.max[k] - o[k]) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
        }
        (t0 <= t1).then_some((t0, t1))
    }
}
