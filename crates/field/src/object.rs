//! Implicit objects (blend groups, `F = Σ fᵢ − T`) and their exact ray intersection (paper §4).

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{Result, check_threshold};
use crate::graph::{BlendGraph, GraphContact, LocalBlend};
use crate::near_index::{Candidates, NearIndex};
use crate::poly::Poly;
use crate::primitive::{FieldSample, Piece, Primitive};
use glam::DVec3;
use smallvec::SmallVec;
use std::sync::{Arc, OnceLock};

/// The primitives near a point with something of theirs (their value, sample, colour).
type Near<T> = SmallVec<[(usize, T); 12]>;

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
/// With a blend graph ([`ImplicitObject::restrict_blending`]) a primitive blends only with
/// its partners and meets the others as a union ([`crate::graph`]).
#[derive(Debug, Clone)]
pub struct ImplicitObject {
    name: String,
    threshold: f64,
    primitives: Vec<Arc<dyn Primitive>>,
    /// Each primitive's bounds, tested before it is asked anything (most points lie outside
    /// most primitives of a body).
    prim_bounds: Vec<Aabb>,
    bounds: Aabb,
    /// Which primitives blend with which; `None`: all of them (the plain sum).
    graph: Option<BlendGraph>,
    /// Which primitives' bounds reach each cell of a coarse grid over `bounds`, made at the
    /// first lookup after the last push (`None` inside: too many primitives to index).
    near_index: OnceLock<Option<NearIndex>>,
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

/// The intervals, in order, on which a primitive's pieces reach at least `level`.
fn windows(pieces: &[Piece], level: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for p in pieces {
        let len = p.t1 - p.t0;
        if len <= 0.0 {
            continue;
        }
        let mut cuts = vec![0.0, len];
        cuts.extend(p.num.add(&p.den.scale(-level)).roots_in(0.0, len));
        cuts.sort_by(f64::total_cmp);
        for w in cuts.windows(2) {
            let (a, b) = (p.t0 + w[0], p.t0 + w[1]);
            if b > a && p.eval(0.5 * (a + b)) >= level {
                match out.last_mut() {
                    Some(last) if last.1 >= a => last.1 = b,
                    _ => out.push((a, b)),
                }
            }
        }
    }
    out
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
            graph: None,
            near_index: OnceLock::new(),
        })
    }

    /// Adds a primitive to the blend group.
    pub fn push(&mut self, p: Arc<dyn Primitive>) {
        let b = p.bounds();
        self.bounds = self.bounds.union(b);
        self.prim_bounds.push(b);
        self.primitives.push(p);
        self.near_index = OnceLock::new();
    }

    /// Builder form of [`ImplicitObject::push`].
    pub fn with(mut self, p: Arc<dyn Primitive>) -> Self {
        self.push(p);
        self
    }

    /// Restricts blending to `pairs` of primitive indices (each primitive blends with itself
    /// as well); any other two primitives meet as a union ([`crate::graph`]). Call it once the
    /// primitives are pushed: one pushed later blends with none. At most
    /// [`crate::MAX_GRAPH_PRIMITIVES`] primitives.
    pub fn restrict_blending(&mut self, pairs: &[(usize, usize)]) -> Result<()> {
        self.restrict_blending_with(pairs, &[], &[])
    }

    /// [`ImplicitObject::restrict_blending`], with some partners blending only near a point
    /// (`local`) and some pairs meeting by contact (`contacts`; [`crate::graph`]).
    pub fn restrict_blending_with(
        &mut self,
        pairs: &[(usize, usize)],
        local: &[LocalBlend],
        contacts: &[GraphContact],
    ) -> Result<()> {
        let mut g = BlendGraph::new(&self.name, self.threshold, self.primitives.len(), pairs)?;
        for &l in local {
            g = g.with_local(&self.name, l)?;
        }
        for &c in contacts {
            g = g.with_contact(&self.name, c)?;
        }
        self.graph = Some(g);
        Ok(())
    }

    /// The blend graph, when blending is restricted.
    pub fn blend_graph(&self) -> Option<&BlendGraph> {
        self.graph.as_ref()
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
        // As in `value`: −T and no gradient wherever no primitive is near.
        if !self.bounds.contains(p) {
            return FieldSample { value: -self.threshold, gradient: DVec3::ZERO };
        }
        if let Some(g) = &self.graph {
            // (A primitive of value 0 has no gradient either: its density is C¹ at its edge.)
            let near: Near<FieldSample> =
                self.near_indexed(p).map(|(i, q)| (i, q.sample(p))).filter(|(_, s)| s.value != 0.0).collect();
            let (mut s, _) = g.combine_samples(p, &near);
            s.value -= self.threshold;
            return s;
        }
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
        self.near_indexed(p).map(|(_, q)| q)
    }

    /// [`ImplicitObject::near`] with each primitive's index.
    fn near_indexed(&self, p: DVec3) -> impl Iterator<Item = (usize, &Arc<dyn Primitive>)> {
        let candidates = if !self.bounds.contains(p) {
            Candidates::Bits(0)
        } else {
            match self.near_index.get_or_init(|| NearIndex::new(self.bounds, &self.prim_bounds)) {
                Some(index) => Candidates::Bits(index.candidates(p)),
                None => Candidates::All(0..self.primitives.len()),
            }
        };
        candidates.filter_map(move |i| {
            let q = self.primitives.get(i)?;
            self.prim_bounds.get(i)?.contains(p).then_some((i, q))
        })
    }

    /// `F(P)` only.
    pub fn value(&self, p: DVec3) -> f64 {
        // Outside the bounds no primitive is near, and either form below gives −T: most
        // lookups of a small object (an eye, asked at every point of the body beside it for
        // its contact term) end here.
        if !self.bounds.contains(p) {
            return -self.threshold;
        }
        if let Some(g) = &self.graph {
            // Primitives of value 0 neither win nor add; most near ones are (loose bounds).
            let mut near: Near<f64> = SmallVec::new();
            for (i, q) in self.near_indexed(p) {
                let v = q.value(p);
                if v != 0.0 {
                    near.push((i, v));
                }
            }
            return g.combine(p, &near).0 - self.threshold;
        }
        self.near(p).map(|q| q.value(p)).sum::<f64>() - self.threshold
    }

    /// Each near primitive's weight in the value at `p` (1 in a plain blend; with a graph,
    /// its share in the winning neighbourhood's sum) beside the primitive.
    fn weighted_near(&self, p: DVec3) -> Near<(f64, &Arc<dyn Primitive>)> {
        let near: Near<f64> = self.near_indexed(p).map(|(i, q)| (i, q.value(p))).collect();
        let shares: SmallVec<[f64; 12]> = match &self.graph {
            None => near.iter().map(|_| 1.0).collect(),
            Some(g) => match g.combine(p, &near).1 {
                Some(w) => g.shares(p, &near, w).collect(),
                None => near.iter().map(|_| 1.0).collect(),
            },
        };
        near.iter().zip(shares).map(|(&(i, v), w)| (i, (v * w, &self.primitives[i]))).collect()
    }

    /// Attributes at `P`: the contributing primitives' attributes weighted by their values.
    pub fn attributes(&self, p: DVec3) -> Attributes {
        let live: Vec<_> = self.weighted_near(p).into_iter().map(|(_, vq)| vq).collect();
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
        if self.graph.is_some() {
            let mut mix = ColorMix::default();
            for (_, (v, q)) in self.weighted_near(p) {
                let c = (mix.wants_first() || v > 0.0).then(|| q.color(p));
                mix.add(v, c);
            }
            return mix.finish(|| self.primitives.first().map(|q| q.color(p)).unwrap_or_default());
        }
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
        if let Some(g) = &self.graph {
            let mut colors: SmallVec<[Option<glam::DVec4>; 12]> = SmallVec::new();
            let near: Near<FieldSample> = self
                .near_indexed(p)
                .map(|(i, q)| {
                    // The first primitive's colour is the fallback; the others' are wanted
                    // where they add to the value.
                    let (f, c) = q.sample_and_color(p, colors.is_empty());
                    colors.push(c);
                    (i, f)
                })
                .collect();
            let (mut s, winner) = g.combine_samples(p, &near);
            s.value -= self.threshold;
            let values: Near<f64> = near.iter().map(|&(i, f)| (i, f.value)).collect();
            let mut mix = ColorMix::default();
            match winner {
                Some(w) => {
                    for ((&(_, v), share), c) in values.iter().zip(g.shares(p, &values, w)).zip(&colors) {
                        mix.add(v * share, if mix.wants_first() || v * share > 0.0 { *c } else { None });
                    }
                }
                None => {
                    for (&(_, v), c) in values.iter().zip(&colors) {
                        mix.add(v, *c);
                    }
                }
            }
            return (s, mix.finish(|| self.primitives.first().map(|q| q.color(p)).unwrap_or_default()));
        }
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

    /// `Some(root)` when solved exactly, `None` when some primitive has no pieces (or, with a
    /// blend graph, when the root found does not lie on the graph's surface).
    fn exact_root(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Option<f64>> {
        let mut all: Vec<(usize, Vec<Piece>)> = Vec::new();
        for (i, prim) in self.primitives.iter().enumerate() {
            let Some((a, b)) = prim.bounds().ray_interval(o, d, t0, t1) else {
                continue;
            };
            all.push((i, prim.ray_pieces(o, d, a, b)?));
        }
        let Some(g) = &self.graph else {
            let pieces: Vec<&[Piece]> = all.iter().map(|(_, p)| p.as_slice()).collect();
            return Some(self.first_root(&pieces, t0, t1));
        };
        // A contact's bulge can put the surface before every neighbourhood's own root: where
        // the ray meets both primitives of a contact, it is sampled. (A local blend only
        // lowers a sum, so a neighbourhood's first root that lies on the graph's surface is
        // still the first.)
        let met = |i: usize| all.iter().any(|(j, _)| *j == i);
        if g.contacts().iter().any(|c| met(c.a) && met(c.b)) {
            return None;
        }
        // Where a primitive's own value reaches the graph's reach, its neighbourhood's value
        // is the plain sum of it and its partners; the first root of those sums over the
        // primitives, each within its own windows, is the surface's when the graph's field
        // vanishes there (elsewhere the ray is sampled).
        let first = all
            .iter()
            .filter_map(|(i, own)| {
                let mask = g.partners(*i);
                let pieces: Vec<&[Piece]> =
                    all.iter().filter(|(j, _)| *j < 64 && mask & (1 << j) != 0).map(|(_, p)| p.as_slice()).collect();
                windows(own, g.reach()).into_iter().find_map(|(a, b)| self.first_root(&pieces, a, b))
            })
            .min_by(f64::total_cmp);
        match first {
            None => Some(None),
            Some(t) if self.value(o + d * t).abs() <= 1e-6 * self.threshold.max(1e-3) => Some(Some(t)),
            Some(_) => None,
        }
    }

    /// The first root on `[t0, t1]` of the plain sum of `all`'s fields less `T`, entering.
    fn first_root(&self, all: &[&[Piece]], t0: f64, t1: f64) -> Option<f64> {
        let mut cuts = vec![t0, t1];
        cuts.extend(all.iter().flat_map(|ps| ps.iter().flat_map(|p| [p.t0, p.t1])));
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
                return Some(lo + r);
            }
        }
        None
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
