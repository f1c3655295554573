//! Surface attributes carried by primitives and mixed on blended surfaces (paper §2.1).

use glam::{DVec2, DVec4};
use std::ops::{Add, Mul};

/// Per-vertex (and per-point) surface attributes.
///
/// They are interpolated barycentrically over a polyblob's defining polygon, and on a blended
/// surface mixed with the contributing primitives' field values as weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attributes {
    /// Texture coordinates.
    pub uv: DVec2,
    /// Linear RGBA colour.
    pub color: DVec4,
    /// Tissue stiffness (1 = nominal); scales the density gradient in physical models.
    pub stiffness: f64,
    /// Directional blend factor: 1 blends smoothly with neighbours, 0 meets them by contact.
    pub blend: f64,
    /// Four generic blend weights (e.g. skinning weights for the linear-blend baseline).
    pub weights: [f64; 4],
}

impl Default for Attributes {
    fn default() -> Self {
        Attributes { uv: DVec2::ZERO, color: DVec4::ONE, stiffness: 1.0, blend: 1.0, weights: [0.0; 4] }
    }
}

impl Attributes {
    /// All-zero attributes: the neutral element for weighted sums.
    pub const ZERO: Attributes =
        Attributes { uv: DVec2::ZERO, color: DVec4::ZERO, stiffness: 0.0, blend: 0.0, weights: [0.0; 4] };

    /// Attributes with the given colour and defaults elsewhere.
    pub fn with_color(color: DVec4) -> Self {
        Attributes { color, ..Default::default() }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.uv.is_finite()
            && self.color.is_finite()
            && self.stiffness.is_finite()
            && self.blend.is_finite()
            && self.weights.iter().all(|w| w.is_finite())
    }

    /// Barycentric interpolation of three vertex records.
    pub fn barycentric(a: &Attributes, b: &Attributes, c: &Attributes, w: [f64; 3]) -> Self {
        *a * w[0] + *b * w[1] + *c * w[2]
    }

    /// Weighted mix `Σ wᵢ aᵢ / Σ wᵢ`; `fallback` when the weights sum to zero.
    pub fn weighted_mix(items: impl IntoIterator<Item = (f64, Attributes)>, fallback: Attributes) -> Self {
        let (sum, acc) = items.into_iter().fold((0.0, Attributes::ZERO), |(s, acc), (w, a)| (s + w, acc + a * w));
        if sum > 0.0 { acc * (1.0 / sum) } else { fallback }
    }
}

impl Add for Attributes {
    type Output = Attributes;
    fn add(self, o: Attributes) -> Attributes {
        Attributes {
            uv: self.uv + o.uv,
            color: self.color + o.color,
            stiffness: self.stiffness + o.stiffness,
            blend: self.blend + o.blend,
            weights: std::array::from_fn(|i| self.weights[i] + o.weights[i]),
        }
    }
}

impl Mul<f64> for Attributes {
    type Output = Attributes;
    fn mul(self, s: f64) -> Attributes {
        Attributes {
            uv: self.uv * s,
            color: self.color * s,
            stiffness: self.stiffness * s,
            blend: self.blend * s,
            weights: self.weights.map(|w| w * s),
        }
    }
}
