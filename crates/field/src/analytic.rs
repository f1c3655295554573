//! Analytic primitives (paper §3.3): offset surfaces around a point, a segment and a
//! Catmull–Rom curve (veins, bones, bumps, scars), and a superellipsoid. Each is a radial
//! distance ratio `g` fed to a density, like a polyblob with an analytic volume.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::density::Density;
use crate::error::{FieldError, Result, check_finite};
use crate::poly::Poly;
use crate::primitive::{FieldSample, Piece, Primitive};
use glam::{DQuat, DVec2, DVec3};

fn check_point(what: &'static str, p: DVec3, index: usize) -> Result<()> {
    if p.is_finite() { Ok(()) } else { Err(FieldError::NonFinite { mesh: "analytic primitive".into(), what, index }) }
}

fn check_radius(r: f64) -> Result<()> {
    check_finite("radius", r)?;
    if r > 0.0 { Ok(()) } else { Err(FieldError::InvalidParameter { name: "radius", value: r, reason: "must be > 0" }) }
}

/// `f(g)` and its gradient for `g = dist / r` given `dist` and `∇dist`.
fn radial_sample(density: Density, dist: f64, grad_dist: DVec3, r: f64) -> FieldSample {
    let g = dist / r;
    if g >= 1.0 {
        return FieldSample::default();
    }
    let (v, d) = density.value_and_derivative(g);
    FieldSample { value: v, gradient: grad_dist * (d / r) }
}

/// Pieces of `f(√u(τ))` for a quadratic `u` (squared distance ratio) on `[lo, hi]`, cut where
/// `u = 1`; needs an even density.
fn quadratic_pieces(density: Density, u: &Poly, lo: f64, hi: f64, out: &mut Vec<Piece>) -> Option<()> {
    let fu = density.poly_in_u()?;
    let mut cuts = vec![lo];
    cuts.extend(u.add(&Poly::constant(-1.0)).roots_in(0.0, hi - lo).into_iter().map(|r| lo + r));
    cuts.push(hi);
    cuts.sort_by(f64::total_cmp);
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let local = u.shifted(a - lo);
        let poly = if local.eval(0.5 * (b - a)) < 1.0 { fu.compose(&local) } else { Poly::constant(0.0) };
        out.push(Piece::polynomial(a, b, poly));
    }
    Some(())
}

/// Squared distance ratio `|o + (lo+τ) d − c|² / r²` as a polynomial in `τ`.
fn sq_dist_poly(o: DVec3, d: DVec3, c: DVec3, r: f64, lo: f64) -> Poly {
    let q = o + d * lo - c;
    Poly::new(vec![q.length_squared(), 2.0 * q.dot(d), d.length_squared()]).scale(1.0 / (r * r))
}

/// Offset surface around a point: a blob of radius `radius`.
#[derive(Debug, Clone)]
pub struct PointOffset {
    centre: DVec3,
    radius: f64,
    density: Density,
    attributes: Attributes,
}

impl PointOffset {
    /// A point blob.
    pub fn new(centre: DVec3, radius: f64, density: Density, attributes: Attributes) -> Result<Self> {
        check_point("centre", centre, 0)?;
        check_radius(radius)?;
        Ok(PointOffset { centre, radius, density, attributes })
    }
}

impl Primitive for PointOffset {
    fn sample(&self, p: DVec3) -> FieldSample {
        let v = p - self.centre;
        let dist = v.length();
        let grad = if dist > 0.0 { v / dist } else { DVec3::ZERO };
        radial_sample(self.density, dist, grad, self.radius)
    }
    fn bounds(&self) -> Aabb {
        Aabb::new(self.centre - DVec3::splat(self.radius), self.centre + DVec3::splat(self.radius))
    }
    fn attributes(&self, _p: DVec3) -> Attributes {
        self.attributes
    }
    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        let mut out = Vec::new();
        quadratic_pieces(self.density, &sq_dist_poly(o, d, self.centre, self.radius, t0), t0, t1, &mut out)?;
        Some(out)
    }
}

/// Closest point of segment `[a, b]` to `p`: the parameter in `[0, 1]`.
fn segment_param(a: DVec3, b: DVec3, p: DVec3) -> f64 {
    let e = b - a;
    ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0)
}

/// Offset surface around a segment (a capsule): bones near the skin, scars.
#[derive(Debug, Clone)]
pub struct SegmentOffset {
    a: DVec3,
    b: DVec3,
    radius: f64,
    density: Density,
    attributes: Attributes,
}

impl SegmentOffset {
    /// A capsule of radius `radius` around `[a, b]` (`a ≠ b`).
    pub fn new(a: DVec3, b: DVec3, radius: f64, density: Density, attributes: Attributes) -> Result<Self> {
        check_point("segment end", a, 0)?;
        check_point("segment end", b, 1)?;
        check_radius(radius)?;
        if (b - a).length() <= 1e-12 * radius {
            return Err(FieldError::InvalidParameter {
                name: "segment length",
                value: (b - a).length(),
                reason: "segment ends coincide: use a point offset",
            });
        }
        Ok(SegmentOffset { a, b, radius, density, attributes })
    }
}

impl Primitive for SegmentOffset {
    fn sample(&self, p: DVec3) -> FieldSample {
        let s = segment_param(self.a, self.b, p);
        let v = p - self.a.lerp(self.b, s);
        let dist = v.length();
        let grad = if dist > 0.0 { v / dist } else { DVec3::ZERO };
        radial_sample(self.density, dist, grad, self.radius)
    }
    fn bounds(&self) -> Aabb {
        Aabb::new(self.a, self.b).union(Aabb::new(self.b, self.a)).expanded(self.radius)
    }
    fn attributes(&self, p: DVec3) -> Attributes {
        Attributes { uv: DVec2::new(segment_param(self.a, self.b, p), 0.0), ..self.attributes }
    }
    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        // Projection parameter s(t) is linear; regions s<0, 0≤s≤1, s>1 each have a quadratic
        // squared distance.
        let e = self.b - self.a;
        let l2 = e.length_squared();
        let (s0, s1) = ((o - self.a).dot(e) / l2, d.dot(e) / l2);
        let mut cuts = vec![t0, t1];
        if s1 != 0.0 {
            cuts.extend([(0.0 - s0) / s1, (1.0 - s0) / s1]);
        }
        cuts.retain(|c| c.is_finite() && *c >= t0 && *c <= t1);
        cuts.sort_by(f64::total_cmp);
        let mut out = Vec::new();
        let r2 = self.radius * self.radius;
        for w in cuts.windows(2) {
            let (lo, hi) = (w[0], w[1]);
            if hi <= lo {
                continue;
            }
            let sm = s0 + s1 * 0.5 * (lo + hi);
            let u = if sm < 0.0 {
                sq_dist_poly(o, d, self.a, self.radius, lo)
            } else if sm > 1.0 {
                sq_dist_poly(o, d, self.b, self.radius, lo)
            } else {
                // |q|² − (q·ê)² with q = o + t d − a.
                let q = o + d * lo - self.a;
                let en = e / l2.sqrt();
                let (qe, de) = (q.dot(en), d.dot(en));
                Poly::new(vec![q.length_squared() - qe * qe, 2.0 * (q.dot(d) - qe * de), d.length_squared() - de * de])
                    .scale(1.0 / r2)
            };
            quadratic_pieces(self.density, &u, lo, hi, &mut out)?;
        }
        Some(out)
    }
}

/// Offset surface around a Catmull–Rom curve through control points (veins): the curve is
/// sampled into a polyline, the value uses the distance to the nearest polyline point.
#[derive(Debug, Clone)]
pub struct CurveOffset {
    points: Vec<DVec3>,
    /// Cumulative arc length at each polyline point, normalised to `[0, 1]`.
    arc: Vec<f64>,
    radius: f64,
    density: Density,
    attributes: Attributes,
    bounds: Aabb,
}

impl CurveOffset {
    /// A tube of radius `radius` around the Catmull–Rom spline through `control` (≥ 2
    /// points), sampled with `samples_per_span` segments between control points.
    pub fn new(
        control: &[DVec3],
        samples_per_span: usize,
        radius: f64,
        density: Density,
        attributes: Attributes,
    ) -> Result<Self> {
        if control.len() < 2 {
            return Err(FieldError::InvalidParameter {
                name: "control points",
                value: control.len() as f64,
                reason: "a curve needs at least 2 control points",
            });
        }
        for (i, p) in control.iter().enumerate() {
            check_point("control point", *p, i)?;
        }
        check_radius(radius)?;
        let m = samples_per_span.clamp(1, 64);
        let n = control.len();
        let at = |i: isize| control[i.clamp(0, n as isize - 1) as usize];
        let mut points = vec![control[0]];
        for i in 0..n - 1 {
            let (p0, p1, p2, p3) = (at(i as isize - 1), at(i as isize), at(i as isize + 1), at(i as isize + 2));
            for k in 1..=m {
                let t = k as f64 / m as f64;
                let (t2, t3) = (t * t, t * t * t);
                points.push(
                    0.5 * ((2.0 * p1)
                        + (p2 - p0) * t
                        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
                        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3),
                );
            }
        }
        points.dedup_by(|a, b| (*a - *b).length() <= 1e-12 * radius);
        if points.len() < 2 {
            return Err(FieldError::InvalidParameter {
                name: "curve length",
                value: 0.0,
                reason: "all control points coincide",
            });
        }
        let mut arc = vec![0.0];
        for w in points.windows(2) {
            arc.push(arc.last().copied().unwrap_or(0.0) + (w[1] - w[0]).length());
        }
        let total = arc.last().copied().unwrap_or(1.0).max(1e-300);
        arc.iter_mut().for_each(|a| *a /= total);
        let bounds = Aabb::from_points(points.iter().copied()).expanded(radius);
        Ok(CurveOffset { points, arc, radius, density, attributes, bounds })
    }

    /// The sampled polyline.
    pub fn polyline(&self) -> &[DVec3] {
        &self.points
    }

    /// Nearest polyline point: (distance vector from it to `p`, arc parameter).
    fn nearest(&self, p: DVec3) -> (DVec3, f64) {
        let mut best = (DVec3::splat(f64::INFINITY), 0.0);
        for (i, w) in self.points.windows(2).enumerate() {
            let s = segment_param(w[0], w[1], p);
            let v = p - w[0].lerp(w[1], s);
            if v.length_squared() < best.0.length_squared() {
                best = (v, self.arc[i] + s * (self.arc[i + 1] - self.arc[i]));
            }
        }
        best
    }
}

impl Primitive for CurveOffset {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.bounds.contains(p) {
            return FieldSample::default();
        }
        let (v, _) = self.nearest(p);
        let dist = v.length();
        let grad = if dist > 0.0 { v / dist } else { DVec3::ZERO };
        radial_sample(self.density, dist, grad, self.radius)
    }
    fn bounds(&self) -> Aabb {
        self.bounds
    }
    fn attributes(&self, p: DVec3) -> Attributes {
        Attributes { uv: DVec2::new(self.nearest(p).1, 0.0), ..self.attributes }
    }
}

/// A superellipsoid with semi-axes `radii`, east-west exponent `e1` and north-south `e2`
/// (Barr), rotated and placed: `g` is its homogeneous inside-outside function of degree 1, so
/// the isolated shape at threshold `T` is the superellipsoid scaled by `f⁻¹(T)`.
#[derive(Debug, Clone)]
pub struct Superellipsoid {
    centre: DVec3,
    rotation: DQuat,
    radii: DVec3,
    e1: f64,
    e2: f64,
    density: Density,
    attributes: Attributes,
}

impl Superellipsoid {
    /// Builds the primitive; exponents must lie in `(0, 2]` (convex to star-like shapes with
    /// a bounded gradient), radii positive.
    pub fn new(
        centre: DVec3,
        rotation: DQuat,
        radii: DVec3,
        exponents: (f64, f64),
        density: Density,
        attributes: Attributes,
    ) -> Result<Self> {
        check_point("centre", centre, 0)?;
        if !rotation.is_finite() || rotation.length() < 1e-9 {
            return Err(FieldError::InvalidParameter {
                name: "rotation",
                value: rotation.length(),
                reason: "must be a finite non-zero quaternion",
            });
        }
        for r in radii.to_array() {
            check_radius(r)?;
        }
        for (name, e) in [("exponent e1", exponents.0), ("exponent e2", exponents.1)] {
            check_finite(name, e)?;
            if !(e > 0.05 && e <= 2.0) {
                return Err(FieldError::InvalidParameter { name, value: e, reason: "must lie in (0.05, 2]" });
            }
        }
        Ok(Superellipsoid {
            centre,
            rotation: rotation.normalize(),
            radii,
            e1: exponents.0,
            e2: exponents.1,
            density,
            attributes,
        })
    }

    /// The inside-outside function `g` and its gradient in world space.
    fn ratio(&self, p: DVec3) -> (f64, DVec3) {
        let l = self.rotation.inverse() * (p - self.centre) / self.radii;
        let (q, r) = (2.0 / self.e2, 2.0 / self.e1);
        let (ax, ay, az) = (l.x.abs(), l.y.abs(), l.z.abs());
        let a = ax.powf(q) + ay.powf(q);
        let ea = self.e2 / self.e1;
        let b = a.powf(ea) + az.powf(r);
        if b <= 0.0 {
            return (0.0, DVec3::ZERO);
        }
        let g = b.powf(self.e1 / 2.0);
        let dg_db = (self.e1 / 2.0) * g / b;
        let db_da = if a > 0.0 { ea * a.powf(ea - 1.0) } else { 0.0 };
        let dpow = |x: f64, k: f64| if x > 0.0 { k * x.powf(k - 1.0) } else { 0.0 };
        let local = DVec3::new(
            dg_db * db_da * dpow(ax, q) * l.x.signum(),
            dg_db * db_da * dpow(ay, q) * l.y.signum(),
            dg_db * dpow(az, r) * l.z.signum(),
        ) / self.radii;
        (g, self.rotation * local)
    }
}

impl Primitive for Superellipsoid {
    fn sample(&self, p: DVec3) -> FieldSample {
        let (g, grad) = self.ratio(p);
        if g >= 1.0 {
            return FieldSample::default();
        }
        let (v, d) = self.density.value_and_derivative(g);
        FieldSample { value: v, gradient: grad * d }
    }
    fn bounds(&self) -> Aabb {
        // The rotated box of the radii.
        let corners = (0..8).map(|i| {
            let s = DVec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            self.centre + self.rotation * (s * self.radii)
        });
        Aabb::from_points(corners)
    }
    fn attributes(&self, _p: DVec3) -> Attributes {
        self.attributes
    }
}
