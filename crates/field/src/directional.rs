//! Directional blending (paper §3.1, Fig. 11): a joint where two primitives blend smoothly
//! on one side and meet by contact (a crease) on the other — the elbow.
//!
//! The blend factor `β(P) ∈ [0, 1]` comes from the primitives' `blend` vertex attributes,
//! mixed by field value like any attribute. The field is
//!
//! `F = β (fₐ + f_b − T) + (1 − β) max(fₐ − T, f_b − T)`.
//!
//! Where `β = 1` this is the ordinary blend; where `β = 0` it is the union of the two
//! objects, whose outer boundary is exactly that of the two contact-deformed objects
//! (`Fᵢ − Fⱼ` inside the overlap): the surfaces meet along their intersection, a crease with
//! no overlap. `F` is continuous everywhere; its gradient uses the analytic gradients of
//! both fields and a central difference of `β` (only where `0 < β < 1`).

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::error::{Result, check_threshold};
use crate::primitive::{FieldSample, Primitive};
use glam::DVec3;
use std::sync::Arc;

/// A directionally blended pair of primitives; see the module documentation.
#[derive(Debug, Clone)]
pub struct DirectionalBlend {
    a: Arc<dyn Primitive>,
    b: Arc<dyn Primitive>,
    threshold: f64,
}

impl DirectionalBlend {
    /// Pairs `a` and `b` with threshold `T ∈ (0,1)`.
    pub fn new(a: Arc<dyn Primitive>, b: Arc<dyn Primitive>, threshold: f64) -> Result<Self> {
        check_threshold(threshold)?;
        Ok(DirectionalBlend { a, b, threshold })
    }

    /// The blend factor `β(P)`.
    pub fn blend_factor(&self, p: DVec3) -> f64 {
        let (fa, fb) = (self.a.value(p), self.b.value(p));
        let sum = fa + fb;
        let (ba, bb) = (self.a.attributes(p).blend, self.b.attributes(p).blend);
        if sum > 0.0 { ((fa * ba + fb * bb) / sum).clamp(0.0, 1.0) } else { 0.5 * (ba + bb).clamp(0.0, 2.0) }
    }

    /// `F(P)` and its gradient.
    pub fn sample(&self, p: DVec3) -> FieldSample {
        let (sa, sb) = (self.a.sample(p), self.b.sample(p));
        let t = self.threshold;
        let blend = FieldSample { value: sa.value + sb.value - t, gradient: sa.gradient + sb.gradient };
        let union = if sa.value >= sb.value {
            FieldSample { value: sa.value - t, gradient: sa.gradient }
        } else {
            FieldSample { value: sb.value - t, gradient: sb.gradient }
        };
        let beta = self.blend_factor(p);
        let mut grad = blend.gradient * beta + union.gradient * (1.0 - beta);
        if beta > 0.0 && beta < 1.0 {
            let h = 1e-6 * self.bounds().diagonal().max(1e-9);
            let db = DVec3::new(
                self.blend_factor(p + DVec3::X * h) - self.blend_factor(p - DVec3::X * h),
                self.blend_factor(p + DVec3::Y * h) - self.blend_factor(p - DVec3::Y * h),
                self.blend_factor(p + DVec3::Z * h) - self.blend_factor(p - DVec3::Z * h),
            ) / (2.0 * h);
            grad += db * (blend.value - union.value);
        }
        FieldSample { value: beta * blend.value + (1.0 - beta) * union.value, gradient: grad }
    }

    /// Box outside which `F = −T`.
    pub fn bounds(&self) -> Aabb {
        self.a.bounds().union(self.b.bounds())
    }

    /// Field-weighted attributes of the two primitives.
    pub fn attributes(&self, p: DVec3) -> Attributes {
        let (fa, fb) = (self.a.value(p), self.b.value(p));
        Attributes::weighted_mix([(fa, self.a.attributes(p)), (fb, self.b.attributes(p))], self.a.attributes(p))
    }
}
