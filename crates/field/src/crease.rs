//! Wrinkles by directional blending (paper §3.1, Fig. 11) with a blend factor set by
//! position: two primitives of one object blend smoothly on one side of a joint and meet by
//! union — a crease — on the other (the inner elbow).
//!
//! Added to an object that holds `a` and `b`, a [`Crease`] contributes
//! `−(1 − β) min(fₐ, f_b)`, which turns the object's `fₐ + f_b − T` into the directional
//! blend `β (fₐ + f_b − T) + (1 − β) (max(fₐ, f_b) − T)` (as [`crate::DirectionalBlend`]),
//! since `fₐ + f_b − min = max`. Here `β` comes from the side of a plane through the joint:
//! with `s = clamp((n·(P − c) + w) / 2w, 0, 1)`, `β = 1 − (3s² − 2s³)`: 1 (blend) on the outer
//! side, 0 (crease) on the side `n` points to, smooth across a band of half-width `w`; a depth
//! `d ∈ [0, 1]` scales the term (`−d (1 − β) min`), so a wrinkle can deepen as its joint bends.
//! Its value is ≤ 0 and non-zero only where both primitives are, so it has no colour of its
//! own, and it has no polynomial form along rays (an object holding it is ray-traced by
//! sampling where the ray meets its box).

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{FieldError, Result};
use crate::primitive::{FieldSample, Primitive};
use glam::DVec3;
use std::sync::Arc;

/// Where and how a crease forms: the plane through `centre` facing `normal` (the crease
/// side), blending over a band of half-width `width`, to `depth` ∈ [0, 1] (0: no crease, the
/// plain blend; 1: the union on the crease side) — a wrinkle deepens as its joint bends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CreasePlane {
    /// A point of the plane (the joint centre).
    pub centre: DVec3,
    /// Unit normal pointing to the crease side.
    pub normal: DVec3,
    /// Half-width of the transition band, metres.
    pub width: f64,
    /// How deep the crease is, 0 to 1.
    pub depth: f64,
}

impl CreasePlane {
    /// Checks the plane: finite, a non-zero normal (normalised), a positive width, a depth in
    /// [0, 1].
    pub fn new(centre: DVec3, normal: DVec3, width: f64, depth: f64) -> Result<Self> {
        if !(centre.is_finite() && normal.is_finite() && normal.length_squared() > 1e-18) {
            return Err(FieldError::InvalidParameter {
                name: "crease plane",
                value: normal.length(),
                reason: "centre and normal must be finite, the normal non-zero",
            });
        }
        if !(width.is_finite() && width > 0.0) {
            return Err(FieldError::InvalidParameter {
                name: "crease width",
                value: width,
                reason: "must be finite and positive",
            });
        }
        if !(0.0..=1.0).contains(&depth) {
            return Err(FieldError::InvalidParameter {
                name: "crease depth",
                value: depth,
                reason: "must lie in [0, 1]",
            });
        }
        Ok(CreasePlane { centre, normal: normal.normalize(), width, depth })
    }

    /// The blend factor `β(P)` and its gradient, before the depth (see [`CreasePlane::weight`]).
    pub fn beta(&self, p: DVec3) -> (f64, DVec3) {
        let s = (self.normal.dot(p - self.centre) + self.width) / (2.0 * self.width);
        if s <= 0.0 {
            return (1.0, DVec3::ZERO);
        }
        if s >= 1.0 {
            return (0.0, DVec3::ZERO);
        }
        let beta = 1.0 - s * s * (3.0 - 2.0 * s);
        let dbeta_ds = -6.0 * s * (1.0 - s);
        (beta, self.normal * (dbeta_ds / (2.0 * self.width)))
    }

    /// The crease's weight `depth · (1 − β(P))` and its gradient: the term is `−weight · min`.
    pub fn weight(&self, p: DVec3) -> (f64, DVec3) {
        let (beta, dbeta) = self.beta(p);
        (self.depth * (1.0 - beta), -dbeta * self.depth)
    }
}

/// The crease term of two primitives; see the module documentation.
#[derive(Debug, Clone)]
pub struct Crease {
    a: Arc<dyn Primitive>,
    b: Arc<dyn Primitive>,
    plane: CreasePlane,
    bounds: Aabb,
}

impl Crease {
    /// The crease between `a` and `b` (both also in the object) across `plane`.
    pub fn new(a: Arc<dyn Primitive>, b: Arc<dyn Primitive>, plane: CreasePlane) -> Self {
        let bounds = a.bounds().intersection(b.bounds());
        Crease { a, b, plane, bounds }
    }
}

impl Primitive for Crease {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.bounds.contains(p) {
            return FieldSample::default();
        }
        let (w, dw) = self.plane.weight(p);
        if w <= 0.0 {
            return FieldSample::default();
        }
        let (sa, sb) = (self.a.sample(p), self.b.sample(p));
        let m = if sa.value <= sb.value { sa } else { sb };
        FieldSample { value: -w * m.value, gradient: -dw * m.value - m.gradient * w }
    }

    fn value(&self, p: DVec3) -> f64 {
        if !self.bounds.contains(p) {
            return 0.0;
        }
        let (w, _) = self.plane.weight(p);
        if w <= 0.0 {
            return 0.0;
        }
        -w * self.a.value(p).min(self.b.value(p))
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        self.a.attributes(p)
    }

    fn color(&self, p: DVec3) -> glam::DVec4 {
        self.a.color(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Density, ImplicitObject, Polyblob, shapes};

    fn ball(c: DVec3) -> Arc<dyn Primitive> {
        let mesh = shapes::ellipsoid("ball", c, DVec3::splat(1.0), 3).unwrap();
        Arc::new(Polyblob::new(mesh, c, Density::Wyvill).unwrap())
    }

    #[test]
    fn the_crease_side_is_a_union_the_other_a_blend() {
        let (a, b) = (ball(DVec3::new(-0.7, 0.0, 0.0)), ball(DVec3::new(0.7, 0.0, 0.0)));
        let plane = CreasePlane::new(DVec3::ZERO, DVec3::Y, 0.1, 1.0).unwrap();
        let t = 0.3;
        let obj = ImplicitObject::new("pair", t).unwrap().with(a.clone()).with(b.clone()).with(Arc::new(Crease::new(
            a.clone(),
            b.clone(),
            plane,
        )));
        for p in [
            DVec3::new(0.05, 0.6, 0.1),
            DVec3::new(-0.1, 0.9, 0.0),
            DVec3::new(0.0, -0.7, 0.2),
            DVec3::new(0.3, 0.0, 0.5),
        ] {
            let (fa, fb) = (a.value(p), b.value(p));
            let (beta, _) = plane.beta(p);
            let directional = beta * (fa + fb - t) + (1.0 - beta) * (fa.max(fb) - t);
            assert!((obj.value(p) - directional).abs() < 1e-12, "{p}");
        }
        // Above the band: exactly the union; below: exactly the blend.
        let up = DVec3::new(0.0, 0.5, 0.0);
        assert!((obj.value(up) - (a.value(up).max(b.value(up)) - t)).abs() < 1e-12);
        let down = DVec3::new(0.0, -0.5, 0.0);
        assert!((obj.value(down) - (a.value(down) + b.value(down) - t)).abs() < 1e-12);
        // The gradient inside the band against central differences.
        let c = Crease::new(a, b, plane);
        let p = DVec3::new(0.02, 0.03, 0.1);
        let h = 1e-6;
        let fd = DVec3::new(
            c.value(p + DVec3::X * h) - c.value(p - DVec3::X * h),
            c.value(p + DVec3::Y * h) - c.value(p - DVec3::Y * h),
            c.value(p + DVec3::Z * h) - c.value(p - DVec3::Z * h),
        ) / (2.0 * h);
        assert!((c.sample(p).gradient - fd).length() < 1e-5 * (1.0 + fd.length()));
    }

    #[test]
    fn bad_planes_are_refused() {
        assert!(CreasePlane::new(DVec3::ZERO, DVec3::ZERO, 0.1, 1.0).is_err());
        assert!(CreasePlane::new(DVec3::NAN, DVec3::Y, 0.1, 1.0).is_err());
        assert!(CreasePlane::new(DVec3::ZERO, DVec3::Y, 0.0, 1.0).is_err());
        assert!(CreasePlane::new(DVec3::ZERO, DVec3::Y, 0.1, 1.5).is_err());
        // No depth, no crease.
        let flat = CreasePlane::new(DVec3::ZERO, DVec3::Y, 0.1, 0.0).unwrap();
        assert_eq!(flat.weight(DVec3::new(0.0, 0.5, 0.0)).0, 0.0);
    }
}
