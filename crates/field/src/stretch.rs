//! A primitive stretched along one axis and scaled across it about a centre: how a muscle
//! contracts (shorter and thicker, paper §3: muscle primitives actuated by joint angles).
//! The map is linear, so a ray stays a ray with the same parameter and the inner
//! primitive's exact ray pieces carry over.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{FieldError, Result};
use crate::primitive::{FieldSample, Piece, Primitive};
use glam::DVec3;
use std::sync::Arc;

/// The scaling of a shape about `centre`: `axial` along the unit `axis`, `radial` across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxialScale {
    /// Fixed point of the scaling.
    pub centre: DVec3,
    /// Unit axis.
    pub axis: DVec3,
    /// Scale along the axis (`< 1` shortens).
    pub axial: f64,
    /// Scale across the axis (`> 1` thickens).
    pub radial: f64,
}

impl AxialScale {
    /// The identity.
    pub const IDENTITY: AxialScale = AxialScale { centre: DVec3::ZERO, axis: DVec3::X, axial: 1.0, radial: 1.0 };

    /// Checks the parameters: finite, a non-zero axis (normalised), positive factors.
    pub fn new(centre: DVec3, axis: DVec3, axial: f64, radial: f64) -> Result<Self> {
        if !(centre.is_finite() && axis.is_finite() && axis.length_squared() > 1e-18) {
            let value = if centre.is_finite() { axis.length() } else { f64::NAN };
            return Err(FieldError::InvalidParameter {
                name: "axial scale centre/axis",
                value,
                reason: "must be finite, the axis non-zero",
            });
        }
        for (name, value) in [("axial scale", axial), ("radial scale", radial)] {
            if !(value.is_finite() && value > 1e-3) {
                return Err(FieldError::InvalidParameter { name, value, reason: "must be finite and positive" });
            }
        }
        Ok(AxialScale { centre, axis: axis.normalize(), axial, radial })
    }

    /// Volume-preserving contraction: `axial` along the axis, `1/√axial` across it.
    pub fn volume_preserving(centre: DVec3, axis: DVec3, axial: f64) -> Result<Self> {
        Self::new(centre, axis, axial, 1.0 / axial.max(1e-3).sqrt())
    }

    /// The point of the unscaled shape that `p` (of the scaled one) comes from.
    pub fn unscale(&self, p: DVec3) -> DVec3 {
        self.centre + self.unscale_vector(p - self.centre)
    }

    /// [`AxialScale::unscale`] for a direction (no centre).
    pub fn unscale_vector(&self, v: DVec3) -> DVec3 {
        let a = self.axis * v.dot(self.axis);
        a / self.axial + (v - a) / self.radial
    }

    /// A point of the unscaled shape, scaled.
    pub fn scale(&self, p: DVec3) -> DVec3 {
        let v = p - self.centre;
        let a = self.axis * v.dot(self.axis);
        self.centre + a * self.axial + (v - a) * self.radial
    }

    /// True for (numerically) the identity map.
    pub fn is_identity(&self) -> bool {
        (self.axial - 1.0).abs() < 1e-12 && (self.radial - 1.0).abs() < 1e-12
    }
}

/// `inner` scaled by an [`AxialScale`].
#[derive(Debug, Clone)]
pub struct Stretched {
    inner: Arc<dyn Primitive>,
    scale: AxialScale,
    bounds: Aabb,
}

impl Stretched {
    /// Scales `inner`.
    pub fn new(inner: Arc<dyn Primitive>, scale: AxialScale) -> Self {
        let b = inner.bounds();
        let bounds = if b.is_empty() {
            b
        } else {
            (0..8).fold(Aabb::EMPTY, |acc, k| {
                let corner = DVec3::new(
                    if k & 1 == 0 { b.min.x } else { b.max.x },
                    if k & 2 == 0 { b.min.y } else { b.max.y },
                    if k & 4 == 0 { b.min.z } else { b.max.z },
                );
                let q = scale.scale(corner);
                acc.union(Aabb::new(q, q))
            })
        };
        Stretched { inner, scale, bounds }
    }
}

impl Primitive for Stretched {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.bounds.contains(p) {
            return FieldSample::default();
        }
        let s = self.inner.sample(self.scale.unscale(p));
        // The map is symmetric, so the gradient maps by the same matrix.
        FieldSample { value: s.value, gradient: self.scale.unscale_vector(s.gradient) }
    }

    fn value(&self, p: DVec3) -> f64 {
        if !self.bounds.contains(p) {
            return 0.0;
        }
        self.inner.value(self.scale.unscale(p))
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        self.inner.attributes(self.scale.unscale(p))
    }

    fn color(&self, p: DVec3) -> glam::DVec4 {
        self.inner.color(self.scale.unscale(p))
    }

    fn value_and_color(&self, p: DVec3, always: bool) -> (f64, Option<glam::DVec4>) {
        if !self.bounds.contains(p) {
            return (0.0, always.then(|| self.color(p)));
        }
        self.inner.value_and_color(self.scale.unscale(p), always)
    }

    fn sample_and_color(&self, p: DVec3, always: bool) -> (FieldSample, Option<glam::DVec4>) {
        if !self.bounds.contains(p) {
            return (FieldSample::default(), always.then(|| self.color(p)));
        }
        let (s, c) = self.inner.sample_and_color(self.scale.unscale(p), always);
        (FieldSample { value: s.value, gradient: self.scale.unscale_vector(s.gradient) }, c)
    }

    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        self.inner.ray_pieces(self.scale.unscale(o), self.scale.unscale_vector(d), t0, t1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Density, Polyblob, shapes};

    fn ball() -> Arc<dyn Primitive> {
        let mesh = shapes::ellipsoid("ball", DVec3::ZERO, DVec3::splat(1.0), 3).unwrap();
        Arc::new(Polyblob::new(mesh, DVec3::ZERO, Density::Wyvill).unwrap())
    }

    #[test]
    fn scaling_moves_the_field_and_keeps_volume() {
        let s = AxialScale::volume_preserving(DVec3::ZERO, DVec3::X, 0.5).unwrap();
        let st = Stretched::new(ball(), s);
        let inner = ball();
        // A point half-way out along the axis of the scaled shape is the unscaled point at 1/2 → 1.
        for p in [DVec3::new(0.25, 0.0, 0.0), DVec3::new(0.0, 0.7, 0.2), DVec3::new(0.1, -0.3, 0.9)] {
            assert!((st.value(p) - inner.value(s.unscale(p))).abs() < 1e-12);
            assert!((s.scale(s.unscale(p)) - p).length() < 1e-12);
        }
        assert!(st.bounds().max.x < 0.51 && st.bounds().max.y > 1.4);
        // Gradient against central differences.
        let p = DVec3::new(0.2, 0.5, 0.3);
        let h = 1e-6;
        let g = st.sample(p).gradient;
        let fd = DVec3::new(
            st.value(p + DVec3::X * h) - st.value(p - DVec3::X * h),
            st.value(p + DVec3::Y * h) - st.value(p - DVec3::Y * h),
            st.value(p + DVec3::Z * h) - st.value(p - DVec3::Z * h),
        ) / (2.0 * h);
        assert!((g - fd).length() < 1e-5 * (1.0 + fd.length()), "{g} vs {fd}");
    }

    #[test]
    fn ray_pieces_follow_the_scaling() {
        let s = AxialScale::new(DVec3::new(0.1, 0.0, 0.0), DVec3::new(1.0, 1.0, 0.0), 0.7, 1.3).unwrap();
        let st = Stretched::new(ball(), s);
        let (o, d) = (DVec3::new(-3.0, 0.2, 0.1), DVec3::new(1.0, 0.05, 0.0).normalize());
        let pieces = st.ray_pieces(o, d, 0.0, 6.0).expect("a polyblob has pieces");
        for t in [2.1, 2.5, 3.0, 3.4] {
            let exact = st.value(o + d * t);
            let piece = pieces.iter().find(|p| p.t0 <= t && t <= p.t1).map(|p| p.eval(t)).unwrap_or(0.0);
            assert!((exact - piece).abs() < 1e-9, "t {t}: {exact} vs {piece}");
        }
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(AxialScale::new(DVec3::ZERO, DVec3::ZERO, 1.0, 1.0).is_err());
        assert!(AxialScale::new(DVec3::ZERO, DVec3::X, 0.0, 1.0).is_err());
        assert!(AxialScale::new(DVec3::ZERO, DVec3::X, f64::NAN, 1.0).is_err());
        assert!(AxialScale::new(DVec3::splat(f64::INFINITY), DVec3::X, 1.0, 1.0).is_err());
    }
}
