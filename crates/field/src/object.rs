//! Implicit objects (blend groups, `F = Σ fᵢ − T`) and their exact ray intersection (paper §4).

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{Result, check_threshold};
use crate::poly::Poly;
use crate::primitive::{FieldSample, Piece, Primitive};
use glam::DVec3;
use std::sync::Arc;

/// A ray hit on an implicit surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// The hit point.
    pub point: DVec3,
    /// Outward unit normal (`−∇F / |∇F|`).
    pub normal: DVec3,
    /// True when the exact piecewise-polynomial solver found it; false for the sampled
    /// fallback (objects with primitives that have no polynomial form along rays).
    pub exact: bool,
}

/// A blend group: primitives whose densities add; the surface is `F = Σ fᵢ − T = 0`,
/// inside where `F > 0`. Objects never blend with each other (they interact by contact).
#[derive(Debug, Clone)]
pub struct ImplicitObject {
    name: String,
    threshold: f64,
    primitives: Vec<Arc<dyn Primitive>>,
    /// Each primitive's bounds, tested before it is asked anything (most points lie outside
    /// most primitives of a body).
    prim_bounds: Vec<Aabb>,
    bounds: Aabb,
}

/// An object's colour mixed from its primitives', met in order: weighted by their positive
/// values; where none is positive, the first one's (whose colour is asked for whatever its
/// value: [`ColorMix::wants_first`]).
#[derive(Default)]
struct ColorMix {
    first: Option<glam::DVec4>,
    sum: f64,
    acc: glam::DVec4,
}

impl ColorMix {
    /// Whether the next primitive is the first (its colour is wanted whatever its value).
    fn wants_first(&self) -> bool {
        self.first.is_none()
    }

    /// A primitive's value and colour (none where it was not wanted).
    fn add(&mut self, v: f64, c: Option<glam::DVec4>) {
        if self.first.is_none() {
            self.first = c;
        }
        if let (true, Some(c)) = (v > 0.0, c) {
            self.sum += v;
            self.acc += c * v;
        }
    }

    /// The mixed colour; `none` where no primitive was met.
    fn finish(self, none: impl FnOnce() -> glam::DVec4) -> glam::DVec4 {
        if self.sum > 0.0 { self.acc / self.sum } else { self.first.unwrap_or_else(none) }
    }
}

impl ImplicitObject {
    /// An empty object with threshold `T ∈ (0, 1)`.
    pub fn new(name: impl Into<String>, threshold: f64) -> Result<Self> {
        check_threshold(threshold)?;
        Ok(ImplicitObject {
            name: name.into(),
            threshold,
            primitives: Vec::new(),
            prim_bounds: Vec::new(),
            bounds: Aabb::EMPTY,
        })
    }

    /// Adds a primitive to the blend group.
    pub fn push(&mut self, p: Arc<dyn Primitive>) {
        let b = p.bounds();
        self.bounds = self.bounds.union(b);
        self.prim_bounds.push(b);
        self.primitives.push(p);
    }

    /// Builder form of [`ImplicitObject::push`].
    pub fn with(mut self, p: Arc<dyn Primitive>) -> Self {
        self.push(p);
        self
    }

    /// Object name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The threshold `T`.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The primitives of the group.
    pub fn primitives(&self) -> &[Arc<dyn Primitive>] {
        &self.primitives
    }

    /// Box outside which `F = −T`.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// `F(P)` and its gradient.
    pub fn sample(&self, p: DVec3) -> FieldSample {
        let mut s = FieldSample { value: -self.threshold, gradient: DVec3::ZERO };
        for prim in self.near(p) {
            let q = prim.sample(p);
            s.value += q.value;
            s.gradient += q.gradient;
        }
        s
    }

    /// The primitives whose bounds hold `p`.
    fn near(&self, p: DVec3) -> impl Iterator<Item = &Arc<dyn Primitive>> {
        let n = if self.bounds.contains(p) { self.primitives.len() } else { 0 };
        self.primitives[..n].iter().zip(&self.prim_bounds[..n]).filter(move |(_, b)| b.contains(p)).map(|(q, _)| q)
    }

    /// `F(P)` only.
    pub fn value(&self, p: DVec3) -> f64 {
        self.near(p).map(|q| q.value(p)).sum::<f64>() - self.threshold
    }

    /// Attributes at `P`: the contributing primitives' attributes weighted by their values.
    pub fn attributes(&self, p: DVec3) -> Attributes {
        let live: Vec<_> = self.near(p).map(|q| (q.value(p), q)).collect();
        let fallback = live
            .first()
            .map(|(_, q)| q.attributes(p))
            .or_else(|| self.primitives.first().map(|q| q.attributes(p)))
            .unwrap_or_default();
        Attributes::weighted_mix(live.iter().filter(|(v, _)| *v > 0.0).map(|(v, q)| (*v, q.attributes(p))), fallback)
    }

    /// The colour of [`ImplicitObject::attributes`], mixed the same way from the primitives'
    /// [`Primitive::color`]s.
    pub fn color(&self, p: DVec3) -> glam::DVec4 {
        let mut mix = ColorMix::default();
        for q in self.near(p) {
            let (v, c) = q.value_and_color(p, mix.wants_first());
            mix.add(v, c);
        }
        mix.finish(|| self.primitives.first().map(|q| q.color(p)).unwrap_or_default())
    }

    /// [`ImplicitObject::sample`] and [`ImplicitObject::color`] together, each primitive
    /// asked once.
    pub fn sample_and_color(&self, p: DVec3) -> (FieldSample, glam::DVec4) {
        let mut s = FieldSample { value: -self.threshold, gradient: DVec3::ZERO };
        let mut mix = ColorMix::default();
        for q in self.near(p) {
            let (f, c) = q.sample_and_color(p, mix.wants_first());
            s.value += f.value;
            s.gradient += f.gradient;
            mix.add(f.value, c);
        }
        (s, mix.finish(|| self.primitives.first().map(|q| q.color(p)).unwrap_or_default()))
    }

    /// First intersection of the ray `o + t d`, `t ∈ [tmin, tmax]`, with the surface `F = 0`.
    /// Exact (piecewise polynomial, paper §4) when every primitive the ray meets offers
    /// [`Primitive::ray_pieces`]; otherwise sampled at 1/512 of the object's size and refined
    /// by bisection.
    pub fn intersect_ray(&self, o: DVec3, d: DVec3, tmin: f64, tmax: f64) -> Option<SurfaceHit> {
        if !o.is_finite() || !d.is_finite() || d.length_squared() == 0.0 || tmin.is_nan() || tmax.is_nan() {
            return None;
        }
        let (t0, t1) = self.bounds.ray_interval(o, d, tmin, tmax)?;
        match self.exact_root(o, d, t0, t1) {
            Some(found) => found.map(|t| self.hit(o, d, t, true)),
            None => self.sampled_root(o, d, t0, t1).map(|t| self.hit(o, d, t, false)),
        }
    }

    fn hit(&self, o: DVec3, d: DVec3, t: f64, exact: bool) -> SurfaceHit {
        let point = o + d * t;
        let g = self.sample(point).gradient;
        let normal = if g.length_squared() > 0.0 { -g.normalize() } else { -d.normalize() };
        SurfaceHit { t, point, normal, exact }
    }

    /// `Some(root)` when solved exactly, `None` when some primitive has no pieces.
    fn exact_root(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Option<f64>> {
        let mut all: Vec<Vec<Piece>> = Vec::new();
        let mut cuts = vec![t0, t1];
        for prim in &self.primitives {
            let Some((a, b)) = prim.bounds().ray_interval(o, d, t0, t1) else {
                continue;
            };
            let pieces = prim.ray_pieces(o, d, a, b)?;
            cuts.extend(pieces.iter().flat_map(|p| [p.t0, p.t1]));
            all.push(pieces);
        }
        cuts.retain(|c| *c >= t0 && *c <= t1);
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        for w in cuts.windows(2) {
            let (lo, hi) = (w[0], w[1]);
            if hi <= lo {
                continue;
            }
            let mid = 0.5 * (lo + hi);
            // N = Σ numᵢ Πⱼ≠ᵢ denⱼ − T Π den over the live pieces, in τ = t − lo.
            let live: Vec<(Poly, Poly)> = all
                .iter()
                .filter_map(|ps| ps.iter().find(|p| mid >= p.t0 && mid <= p.t1))
                .map(|p| (p.num.shifted(lo - p.t0), p.den.shifted(lo - p.t0)))
                .collect();
            let mut num = Poly::constant(-self.threshold);
            let mut den = Poly::constant(1.0);
            for (n, dd) in &live {
                num = num.mul(dd).add(&n.mul(&den));
                den = den.mul(dd);
            }
            if let Some(r) = num.roots_in(0.0, hi - lo).into_iter().find(|&r| {
                // Entering the surface: F goes from ≤ 0 to ≥ 0 (or the ray starts inside).
                let eps = 1e-9 * (hi - lo);
                r <= eps || num.eval((r - eps).max(0.0)) <= 0.0
            }) {
                return Some(Some(lo + r));
            }
        }
        Some(None)
    }

    fn sampled_root(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<f64> {
        let step = (self.bounds.diagonal() / 512.0 / d.length()).max((t1 - t0) * 1e-6);
        let mut a = t0;
        let mut fa = self.value(o + d * a);
        if fa >= 0.0 {
            return Some(a);
        }
        while a < t1 {
            let b = (a + step).min(t1);
            let fb = self.value(o + d * b);
            if fb >= 0.0 {
                let (mut lo, mut hi) = (a, b);
                for _ in 0..60 {
                    let m = 0.5 * (lo + hi);
                    if self.value(o + d * m) >= 0.0 { hi = m } else { lo = m }
                }
                return Some(hi);
            }
            a = b;
            fa = fb;
        }
        let _ = fa;
        None
    }
}
