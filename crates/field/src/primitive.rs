//! The one interface every implicit primitive shares.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::poly::Poly;
use glam::DVec3;

/// A field value and its gradient at a point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FieldSample {
    /// The value (a primitive's density `f ∈ [0, 1]`, or an object's `F = Σ f − T`).
    pub value: f64,
    /// The analytic gradient of the value.
    pub gradient: DVec3,
}

/// One piece of a field along a ray: on `[t0, t1]` the value is `num(τ) / den(τ)` with the
/// local parameter `τ = t − t0` (`den > 0` on the piece; usually the constant 1).
#[derive(Debug, Clone, PartialEq)]
pub struct Piece {
    /// Start of the piece (ray parameter).
    pub t0: f64,
    /// End of the piece.
    pub t1: f64,
    /// Numerator polynomial in `τ = t − t0`.
    pub num: Poly,
    /// Denominator polynomial in `τ`, positive on the piece.
    pub den: Poly,
}

impl Piece {
    /// A polynomial piece.
    pub fn polynomial(t0: f64, t1: f64, num: Poly) -> Self {
        Piece { t0, t1, num, den: Poly::constant(1.0) }
    }

    /// Value at ray parameter `t`.
    pub fn eval(&self, t: f64) -> f64 {
        self.num.eval(t - self.t0) / self.den.eval(t - self.t0)
    }
}

/// An implicit primitive: a bounded density field with attributes.
pub trait Primitive: Send + Sync + std::fmt::Debug {
    /// Value and analytic gradient at `p` (value 0 outside the primitive's volume).
    fn sample(&self, p: DVec3) -> FieldSample;

    /// Value only (may be faster than [`Primitive::sample`]).
    fn value(&self, p: DVec3) -> f64 {
        self.sample(p).value
    }

    /// Box outside which the value is zero.
    fn bounds(&self) -> Aabb;

    /// Surface attributes associated with `p`.
    fn attributes(&self, p: DVec3) -> Attributes;

    /// The colour of [`Primitive::attributes`] alone (a primitive with precomputed colours
    /// answers it without the rest).
    fn color(&self, p: DVec3) -> glam::DVec4 {
        self.attributes(p).color
    }

    /// The value at `p` and, where it is positive or when `always`, the colour: what mixing
    /// an object's colour asks of each primitive (one lookup where both are precomputed).
    fn value_and_color(&self, p: DVec3, always: bool) -> (f64, Option<glam::DVec4>) {
        let v = self.value(p);
        (v, (always || v > 0.0).then(|| self.color(p)))
    }

    /// [`Primitive::sample`] and, where the value is positive or when `always`, the colour
    /// (what shading a vertex asks of each primitive).
    fn sample_and_color(&self, p: DVec3, always: bool) -> (FieldSample, Option<glam::DVec4>) {
        let s = self.sample(p);
        (s, (always || s.value > 0.0).then(|| self.color(p)))
    }

    /// The value along the ray `o + t d` on `[t0, t1]` as exact polynomial (or rational)
    /// pieces covering the interval in order, when the primitive admits it.
    fn ray_pieces(&self, _o: DVec3, _d: DVec3, _t0: f64, _t1: f64) -> Option<Vec<Piece>> {
        None
    }
}
