//! Polyblobs `⟨V, s, f⟩` (paper §2.1).

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::density::Density;
use crate::error::Result;
use crate::mesh::TriMesh;
use crate::poly::Poly;
use crate::primitive::{FieldSample, Piece, Primitive};
use crate::radial::{RadialHit, RadialMesh};
use glam::DVec3;
use std::sync::Arc;

/// Everything a polyblob evaluation yields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolyblobSample {
    /// `f(g(P))`.
    pub value: f64,
    /// Analytic gradient of the value.
    pub gradient: DVec3,
    /// The distance ratio `g(P) = min(1, |sP|/|sP'|)`.
    pub g: f64,
    /// Defining triangle of `P`.
    pub triangle: u32,
    /// Barycentric coordinates of `P'` in the defining triangle.
    pub barycentric: [f64; 3],
}

/// A polyblob: closed mesh `V`, skeletal point `s` inside it (V star-shaped from s) and a
/// density `f`. Its isolated surface at threshold `T` is `V` scaled about `s` by `f⁻¹(T)`.
#[derive(Debug, Clone)]
pub struct Polyblob {
    shape: Arc<RadialMesh>,
    centre: DVec3,
    density: Density,
    bounds: Aabb,
}

impl Polyblob {
    /// Validates that `volume` is star-shaped from `centre` and builds its BVH.
    pub fn new(volume: TriMesh, centre: DVec3, density: Density) -> Result<Self> {
        volume.check_star_shaped(centre, 0)?;
        let bounds = volume.bounds();
        Ok(Polyblob { shape: Arc::new(RadialMesh::with_centres(volume, &[centre])), centre, density, bounds })
    }

    /// The bounding volume `V`.
    pub fn volume(&self) -> &TriMesh {
        self.shape.mesh()
    }

    /// The skeletal point `s`.
    pub fn centre(&self) -> DVec3 {
        self.centre
    }

    /// The density `f`.
    pub fn density(&self) -> Density {
        self.density
    }

    /// Full evaluation through the BVH.
    pub fn sample_detailed(&self, p: DVec3) -> PolyblobSample {
        self.finish(self.shape.query(self.centre, p))
    }

    /// Full evaluation testing every triangle (reference and benchmark baseline).
    pub fn sample_brute_force(&self, p: DVec3) -> PolyblobSample {
        self.finish(self.shape.query_brute_force(self.centre, p))
    }

    fn finish(&self, h: RadialHit) -> PolyblobSample {
        let g = h.ratio.clamp(0.0, 1.0);
        let (value, gradient) = if h.ratio >= 1.0 {
            (0.0, DVec3::ZERO)
        } else {
            let (v, d) = self.density.value_and_derivative(g);
            (v, h.gradient * d)
        };
        PolyblobSample { value, gradient, g, triangle: h.triangle, barycentric: h.barycentric }
    }
}

impl Primitive for Polyblob {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.bounds.contains(p) {
            return FieldSample::default();
        }
        let s = self.sample_detailed(p);
        FieldSample { value: s.value, gradient: s.gradient }
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        let s = self.sample_detailed(p);
        self.shape.mesh().attributes_at(s.triangle as usize, s.barycentric)
    }

    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        let density = self.density.poly_in_g();
        let spans = defining_spans(&self.shape, self.centre, o, d, t0, t1);
        let mut out = Vec::with_capacity(spans.len() + 2);
        for sp in spans {
            // ratio(t) = a + b (t − sp.t0) on this span; the value is f(ratio) while ratio < 1.
            push_clamped(&mut out, sp, 1.0, |a, b| density.compose_linear(a, b));
        }
        Some(out)
    }
}

/// A span of the ray with one defining triangle: `ratio(t) = a + b (t − t0)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Span {
    pub t0: f64,
    pub t1: f64,
    pub a: f64,
    pub b: f64,
}

/// Splits `[t0, t1]` of the ray `o + t d` into spans of constant defining triangle, seen from
/// `s`: the ray stays in a triangle's cone (three planes through `s` and the edges) until it
/// crosses one of them, so each span end is found exactly, and the next triangle is the
/// neighbour across that edge.
pub(crate) fn defining_spans(shape: &RadialMesh, s: DVec3, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Vec<Span> {
    let mesh = shape.mesh();
    let mut out = Vec::new();
    if t0 >= t1 || t0.is_nan() || t1.is_nan() {
        return out;
    }
    let scale = (t1 - t0).max(1e-12);
    let mut t = t0;
    let mut tri = shape.query(s, o + d * (t + 1e-9 * scale)).triangle as usize;
    let limit = 4 * mesh.triangles().len() + 16;
    for _ in 0..limit {
        let [va, vb, vc] = mesh.corners(tri);
        let n = mesh.face_normal(tri).normalize();
        let denom = n.dot(va - s);
        let a = n.dot(o + d * t - s) / denom;
        let b = n.dot(d) / denom;
        // Edge planes through s; inward normals (positive inside the cone).
        let corners = [va, vb, vc];
        let mut exit = (f64::INFINITY, usize::MAX, 0usize);
        for k in 0..3 {
            let (p, q) = (corners[(k + 1) % 3] - s, corners[(k + 2) % 3] - s);
            let en = p.cross(q); // points toward corner k for an outward-facing triangle
            let rate = en.dot(d);
            if rate < 0.0 {
                let te = -en.dot(o - s) / rate;
                if te > t + 1e-12 * scale {
                    if (te - exit.0).abs() <= 1e-12 * scale {
                        exit.2 += 1;
                    } else if te < exit.0 {
                        exit = (te, k, 1);
                    }
                }
            }
        }
        let end = exit.0.min(t1);
        out.push(Span { t0: t, t1: end, a, b });
        if end >= t1 {
            break;
        }
        t = end;
        tri = if exit.2 == 1 {
            mesh.neighbour(tri, exit.1)
        } else {
            // Leaving through a vertex (or through s itself): ask the BVH.
            shape.query(s, o + d * (t + 1e-9 * scale)).triangle as usize
        };
    }
    out
}

/// Pushes the polynomial pieces of `f(ratio)` for one span, cutting where `ratio` crosses
/// `limit` (beyond it the value is 0). `make(a, b)` builds the polynomial in `τ` for
/// `ratio(τ) = a + b τ`.
pub(crate) fn push_clamped(out: &mut Vec<Piece>, sp: Span, limit: f64, make: impl Fn(f64, f64) -> Poly) {
    let cut = if sp.b != 0.0 { sp.t0 + (limit - sp.a) / sp.b } else { f64::NAN };
    let inside_at = |t: f64| sp.a + sp.b * (t - sp.t0) < limit;
    let mut bounds = vec![sp.t0];
    if cut > sp.t0 && cut < sp.t1 {
        bounds.push(cut);
    }
    bounds.push(sp.t1);
    for w in bounds.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let poly =
            if inside_at(0.5 * (lo + hi)) { make(sp.a + sp.b * (lo - sp.t0), sp.b) } else { Poly::constant(0.0) };
        out.push(Piece::polynomial(lo, hi, poly));
    }
}

impl Polyblob {
    /// The GPU-ready form: a radial cube map of `V` from `s` at `resolution` texels per face
    /// edge.
    pub fn radial_form(&self, resolution: usize) -> crate::cubemap::RadialCubeMap {
        crate::cubemap::RadialCubeMap::bake(&self.shape, self.centre, resolution)
    }
}
