//! Modified polyblobs `⟨W, S, F, T⟩` (paper §2.2, Fig. 7).
//!
//! `W` is the shape wanted for the isolated primitive at threshold `T`; each blend centre
//! `sᵢ` with density `fᵢ` defines the polyblob `⟨Vᵢ, sᵢ, fᵢ⟩` with
//! `Vᵢ = sᵢ + (W − sᵢ) / fᵢ⁻¹(T)`. The value at `P` is that of the nearest centre's polyblob,
//! blended across the Voronoi boundaries over a width `R` with C¹ weights:
//!
//! `ŵᵢ = Πⱼ≠ᵢ σ(hᵢⱼ)`, `wᵢ = ŵᵢ / Σ ŵ`, `F = Σ wᵢ fᵢ(gᵢ)`,
//!
//! where `hᵢⱼ` is the signed distance from `P` to the bisector plane of `sᵢ, sⱼ` (positive on
//! `sᵢ`'s side) and `σ` the cubic smoothstep from 0 at `−R` to 1 at `+R`. The nearest centre
//! always has `ŵ ≥ 2^{1−n}`, so the normalisation is safe. On `W` every `fᵢ(gᵢ) = T`, so the
//! blend leaves the isolated isosurface exactly on `W` for any `R`.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::cubemap::RadialCubeMap;
use crate::density::Density;
use crate::error::{FieldError, Result, check_finite, check_threshold};
use crate::mesh::TriMesh;
use crate::poly::Poly;
use crate::polyblob::{Span, defining_spans};
use crate::primitive::{FieldSample, Piece, Primitive};
use crate::radial::{RadialHit, RadialMesh};
use glam::DVec3;
use std::sync::Arc;

/// Most blend centres one modified polyblob may have.
pub const MAX_CENTRES: usize = 8;

/// A blend centre of a modified polyblob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendCentre {
    /// Position (typically a joint centre).
    pub position: DVec3,
    /// Density used by this centre's polyblob.
    pub density: Density,
}

#[derive(Debug, Clone, Copy)]
struct Centre {
    position: DVec3,
    density: Density,
    /// `fᵢ⁻¹(T)`: `gᵢ = g_star · |sP| / |sP'_W|`.
    g_star: f64,
}

/// A modified polyblob; see the module documentation.
#[derive(Debug, Clone)]
pub struct ModifiedPolyblob {
    shape: Arc<RadialMesh>,
    centres: Vec<Centre>,
    threshold: f64,
    width: f64,
    bounds: Aabb,
}

/// Per-evaluation detail: the value, its gradient, and each centre's weight and radial hit.
#[derive(Debug, Clone, Copy)]
pub struct ModifiedSample {
    /// `F(P) = Σ wᵢ fᵢ(gᵢ)`.
    pub value: f64,
    /// Analytic gradient.
    pub gradient: DVec3,
    /// Index of the nearest centre.
    pub nearest: usize,
    weights: [f64; MAX_CENTRES],
    hits: [Option<RadialHit>; MAX_CENTRES],
}

impl ModifiedPolyblob {
    /// Builds the primitive. `shape` must be star-shaped from every centre; `threshold ∈ (0,1)`;
    /// `width ≥ 0` is the blend width `R` (0: pure nearest-centre rule, discontinuous).
    pub fn new(shape: TriMesh, centres: &[BlendCentre], threshold: f64, width: f64) -> Result<Self> {
        check_threshold(threshold)?;
        check_finite("blend width", width)?;
        if width < 0.0 {
            return Err(FieldError::InvalidParameter { name: "blend width", value: width, reason: "must be >= 0" });
        }
        if centres.is_empty() {
            return Err(FieldError::Empty("blend centres"));
        }
        if centres.len() > MAX_CENTRES {
            return Err(FieldError::InvalidParameter {
                name: "centre count",
                value: centres.len() as f64,
                reason: "at most 8 blend centres per modified polyblob",
            });
        }
        for (i, c) in centres.iter().enumerate() {
            shape.check_star_shaped(c.position, i)?;
            for (j, o) in centres.iter().enumerate().take(i) {
                if (o.position - c.position).length() <= 1e-12 * shape.bounds().diagonal() {
                    return Err(FieldError::InvalidParameter {
                        name: "centre spacing",
                        value: j as f64,
                        reason: "two blend centres coincide",
                    });
                }
            }
        }
        let wb = shape.bounds();
        let centres: Vec<Centre> = centres
            .iter()
            .map(|c| Centre { position: c.position, density: c.density, g_star: c.density.inverse(threshold) })
            .collect();
        if let Some(c) = centres.iter().find(|c| c.g_star <= 1e-9) {
            return Err(FieldError::InvalidParameter {
                name: "threshold",
                value: threshold,
                reason: if c.g_star.is_nan() {
                    "density inverse undefined"
                } else {
                    "f⁻¹(T) is 0: the volume would be infinite"
                },
            });
        }
        let bounds = centres.iter().fold(Aabb::EMPTY, |b, c| b.union(wb.scaled_about(c.position, 1.0 / c.g_star)));
        let positions: Vec<DVec3> = centres.iter().map(|c| c.position).collect();
        let shape = Arc::new(RadialMesh::with_centres(shape, &positions));
        Ok(ModifiedPolyblob { shape, centres, threshold, width, bounds })
    }

    /// The isolated shape `W`.
    pub fn shape(&self) -> &TriMesh {
        self.shape.mesh()
    }

    /// The threshold `T` the primitive was built for.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The blend width `R`.
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Blend centre positions.
    pub fn centre_positions(&self) -> impl Iterator<Item = DVec3> + '_ {
        self.centres.iter().map(|c| c.position)
    }

    /// Number of blend centres.
    pub fn centre_count(&self) -> usize {
        self.centres.len()
    }

    /// The density of centre `i`.
    pub fn density(&self, i: usize) -> Option<Density> {
        self.centres.get(i).map(|c| c.density)
    }

    /// The scale `1 / fᵢ⁻¹(T)` taking `W` to `Vᵢ` about centre `i`.
    pub fn volume_scale(&self, i: usize) -> Option<f64> {
        self.centres.get(i).map(|c| 1.0 / c.g_star)
    }

    fn sigma(&self, h: f64) -> (f64, f64) {
        let r = self.width;
        if r == 0.0 {
            return (
                if h > 0.0 {
                    1.0
                } else if h < 0.0 {
                    0.0
                } else {
                    0.5
                },
                0.0,
            );
        }
        let x = (h + r) / (2.0 * r);
        if x <= 0.0 {
            (0.0, 0.0)
        } else if x >= 1.0 {
            (1.0, 0.0)
        } else {
            (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x) / (2.0 * r))
        }
    }

    /// Signed distance to the bisector of centres `k, j` (positive on `k`'s side) and its
    /// gradient.
    fn bisector(&self, k: usize, j: usize, p: DVec3) -> (f64, DVec3) {
        let (sk, sj) = (self.centres[k].position, self.centres[j].position);
        let axis = sk - sj;
        let len = axis.length();
        (((p - sj).length_squared() - (p - sk).length_squared()) / (2.0 * len), axis / len)
    }

    /// Normalised blend weights `wᵢ` and their gradients at `p`, and the nearest centre.
    fn weights(&self, p: DVec3) -> ([f64; MAX_CENTRES], [DVec3; MAX_CENTRES], usize) {
        let n = self.centres.len();
        let mut raw = [0.0; MAX_CENTRES];
        let mut raw_grad = [DVec3::ZERO; MAX_CENTRES];
        let mut nearest = 0;
        let mut best = f64::INFINITY;
        for (k, c) in self.centres.iter().enumerate() {
            let d = (p - c.position).length_squared();
            if d < best {
                best = d;
                nearest = k;
            }
        }
        for k in 0..n {
            let mut w = 1.0;
            let mut grad = DVec3::ZERO;
            for j in (0..n).filter(|&j| j != k) {
                let (h, dh) = self.bisector(k, j, p);
                let (s, ds) = self.sigma(h);
                // Product rule, incrementally: ∇(w·s) = ∇w·s + w·∇s.
                grad = grad * s + dh * (w * ds);
                w *= s;
                if w == 0.0 && grad == DVec3::ZERO {
                    break;
                }
            }
            raw[k] = w;
            raw_grad[k] = grad;
        }
        let sum: f64 = raw[..n].iter().sum();
        let sum_grad: DVec3 = raw_grad[..n].iter().copied().sum();
        let mut w = [0.0; MAX_CENTRES];
        let mut dw = [DVec3::ZERO; MAX_CENTRES];
        for k in 0..n {
            w[k] = raw[k] / sum;
            dw[k] = (raw_grad[k] * sum - sum_grad * raw[k]) / (sum * sum);
        }
        (w, dw, nearest)
    }

    /// `F = Σ wᵢ fᵢ(gᵢ)` with its gradient, given each centre's radial ratio `|sP|/|sP'_W|`
    /// and gradient from `ratio(k)` (exact BVH query or cube map). Returns the weights too.
    fn combine(
        &self,
        p: DVec3,
        mut ratio: impl FnMut(usize) -> (f64, DVec3),
    ) -> (f64, DVec3, [f64; MAX_CENTRES], usize) {
        let (w, dw, nearest) = self.weights(p);
        let mut value = 0.0;
        let mut gradient = DVec3::ZERO;
        for (k, c) in self.centres.iter().enumerate() {
            if w[k] == 0.0 && dw[k] == DVec3::ZERO {
                continue;
            }
            let (r, dr) = ratio(k);
            let g = c.g_star * r;
            let (v, dv) = if g >= 1.0 {
                (0.0, DVec3::ZERO)
            } else {
                let (f, df) = c.density.value_and_derivative(g.max(0.0));
                (f, dr * (c.g_star * df))
            };
            value += w[k] * v;
            gradient += dw[k] * v + dv * w[k];
        }
        (value, gradient, w, nearest)
    }

    /// Full evaluation with per-centre detail, through the BVH.
    pub fn sample_detailed(&self, p: DVec3) -> ModifiedSample {
        let mut hits = [None; MAX_CENTRES];
        let (value, gradient, weights, nearest) = self.combine(p, |k| {
            let h = self.shape.query(self.centres[k].position, p);
            hits[k] = Some(h);
            (h.ratio, h.gradient)
        });
        ModifiedSample { value, gradient, nearest, weights, hits }
    }

    /// The GPU-ready form: one radial cube map per centre at `resolution` texels per face
    /// edge, evaluated with the same blend.
    pub fn radial_form(&self, resolution: usize) -> RadialModifiedPolyblob {
        let maps = self.centres.iter().map(|c| RadialCubeMap::bake(&self.shape, c.position, resolution)).collect();
        RadialModifiedPolyblob { exact: self.clone(), maps }
    }

    /// The polynomial pieces (rational where three or more centres blend) along a ray.
    fn pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Vec<Piece> {
        let n = self.centres.len();
        let spans: Vec<Vec<Span>> =
            self.centres.iter().map(|c| defining_spans(&self.shape, c.position, o, d, t0, t1)).collect();
        // Bisector distances are linear in t: h_kj(t) = hk + hs t.
        let mut lines = Vec::new();
        for k in 0..n {
            for j in (k + 1)..n {
                let (h0, dh) = self.bisector(k, j, o);
                lines.push((k, j, h0, dh.dot(d)));
            }
        }
        let mut cuts: Vec<f64> = vec![t0, t1];
        for (k, sp) in spans.iter().enumerate() {
            let gs = self.centres[k].g_star;
            for s in sp {
                cuts.push(s.t1);
                if s.b != 0.0 {
                    cuts.push(s.t0 + (1.0 / gs - s.a) / s.b);
                }
            }
        }
        for &(_, _, h0, hs) in &lines {
            if hs != 0.0 {
                for target in [-self.width, 0.0, self.width] {
                    cuts.push((target - h0) / hs);
                }
            }
        }
        cuts.retain(|c| c.is_finite() && *c >= t0 && *c <= t1);
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|a, b| (*a - *b).abs() <= 1e-13 * (t1 - t0).abs().max(1e-300));
        let mut out = Vec::with_capacity(cuts.len());
        for w in cuts.windows(2) {
            let (lo, hi) = (w[0], w[1]);
            if hi <= lo {
                continue;
            }
            let mid = 0.5 * (lo + hi);
            // σ for every ordered pair, as polynomials in τ = t − lo.
            let sigma_poly = |k: usize, j: usize| -> Poly {
                let (a, b, flip) = lines
                    .iter()
                    .find_map(|&(lk, lj, h0, hs)| {
                        if lk == k && lj == j {
                            Some((h0, hs, false))
                        } else if lk == j && lj == k {
                            Some((h0, hs, true))
                        } else {
                            None
                        }
                    })
                    .unwrap_or((0.0, 0.0, false));
                let (ha, hb) = if flip { (-(a + b * lo), -b) } else { (a + b * lo, b) };
                let hm = ha + hb * (mid - lo);
                let r = self.width;
                if r == 0.0 || hm >= r {
                    Poly::constant(if r == 0.0 && hm < 0.0 { 0.0 } else { 1.0 })
                } else if hm <= -r {
                    Poly::constant(0.0)
                } else {
                    // x = (h + R)/(2R); σ = 3x² − 2x³.
                    let smooth = Poly::new(vec![0.0, 0.0, 3.0, -2.0]);
                    smooth.compose_linear((ha + r) / (2.0 * r), hb / (2.0 * r))
                }
            };
            let mut num = Poly::constant(0.0);
            let mut den = Poly::constant(0.0);
            for (k, (c, centre_spans)) in self.centres.iter().zip(&spans).enumerate() {
                let mut wk = Poly::constant(1.0);
                for j in (0..n).filter(|&j| j != k) {
                    wk = wk.mul(&sigma_poly(k, j));
                    if wk.coeffs().iter().all(|c| *c == 0.0) {
                        break;
                    }
                }
                if wk.coeffs().iter().all(|c| *c == 0.0) {
                    continue;
                }
                let Some(sp) = centre_spans.iter().find(|s| mid >= s.t0 && mid <= s.t1) else {
                    continue;
                };
                let ratio_lo = sp.a + sp.b * (lo - sp.t0);
                let g_mid = c.g_star * (sp.a + sp.b * (mid - sp.t0));
                let v = if g_mid < 1.0 {
                    c.density.poly_in_g().compose_linear(c.g_star * ratio_lo, c.g_star * sp.b)
                } else {
                    Poly::constant(0.0)
                };
                num = num.add(&wk.mul(&v));
                den = den.add(&wk);
            }
            if den.coeffs().iter().all(|c| *c == 0.0) {
                den = Poly::constant(1.0);
            }
            out.push(Piece { t0: lo, t1: hi, num, den });
        }
        out
    }
}

impl Primitive for ModifiedPolyblob {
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

    /// `Σ wᵢ · attributes(P'ᵢ)`: each centre's defining-polygon attributes, blended with the
    /// same weights as the values.
    fn attributes(&self, p: DVec3) -> Attributes {
        let s = self.sample_detailed(p);
        let mesh = self.shape.mesh();
        Attributes::weighted_mix(
            (0..self.centres.len()).filter_map(|k| {
                s.hits[k].map(|h| (s.weights[k], mesh.attributes_at(h.triangle as usize, h.barycentric)))
            }),
            Attributes::default(),
        )
    }

    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        Some(self.pieces(o, d, t0, t1))
    }
}

/// A modified polyblob evaluated from radial cube maps instead of BVH queries (the form the
/// GPU polygonizer uploads).
#[derive(Debug, Clone)]
pub struct RadialModifiedPolyblob {
    exact: ModifiedPolyblob,
    maps: Vec<RadialCubeMap>,
}

impl RadialModifiedPolyblob {
    /// One map per blend centre.
    pub fn maps(&self) -> &[RadialCubeMap] {
        &self.maps
    }

    /// The exact primitive this form approximates.
    pub fn exact(&self) -> &ModifiedPolyblob {
        &self.exact
    }
}

impl Primitive for RadialModifiedPolyblob {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.exact.bounds.contains(p) {
            return FieldSample::default();
        }
        let (value, gradient, _, _) = self.exact.combine(p, |k| self.maps[k].ratio(p));
        FieldSample { value, gradient }
    }

    fn bounds(&self) -> Aabb {
        self.exact.bounds
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        let (w, _, _) = self.exact.weights(p);
        Attributes::weighted_mix(
            self.maps.iter().enumerate().map(|(k, m)| (w[k], m.attributes(p))),
            Attributes::default(),
        )
    }
}
