//! A primitive moved by a rigid transform (rotation + translation): how a segment follows
//! its bone. Values, gradients, attributes and exact ray pieces all carry over, because a
//! rigid map preserves distances and the ray parameter.

use crate::aabb::Aabb;
use crate::attributes::Attributes;
use crate::primitive::{FieldSample, Piece, Primitive};
use glam::{DMat3, DQuat, DVec3};
use std::sync::Arc;

/// `inner` placed by `x ↦ rotation · x + translation`.
#[derive(Debug, Clone)]
pub struct Rigid {
    inner: Arc<dyn Primitive>,
    rotation: DQuat,
    translation: DVec3,
    bounds: Aabb,
    /// The rotation and its inverse as matrices (a point is carried into the rest frame
    /// for every value asked: a matrix product is cheaper than a quaternion's).
    to_world: DMat3,
    to_rest: DMat3,
}

impl Rigid {
    /// Places `inner`; `rotation` is normalised (a non-finite one becomes the identity).
    pub fn new(inner: Arc<dyn Primitive>, rotation: DQuat, translation: DVec3) -> Self {
        let rotation = if rotation.is_finite() && rotation.length_squared() > 1e-12 {
            rotation.normalize()
        } else {
            DQuat::IDENTITY
        };
        let translation = if translation.is_finite() { translation } else { DVec3::ZERO };
        let bounds = inner.bounds().transformed(rotation, translation);
        let to_world = DMat3::from_quat(rotation);
        Rigid { inner, rotation, translation, bounds, to_world, to_rest: to_world.transpose() }
    }

    fn to_local(&self, p: DVec3) -> DVec3 {
        self.to_rest * (p - self.translation)
    }
}

impl Primitive for Rigid {
    fn sample(&self, p: DVec3) -> FieldSample {
        if !self.bounds.contains(p) {
            return FieldSample::default();
        }
        let s = self.inner.sample(self.to_local(p));
        FieldSample { value: s.value, gradient: self.to_world * s.gradient }
    }

    fn value(&self, p: DVec3) -> f64 {
        if !self.bounds.contains(p) {
            return 0.0;
        }
        self.inner.value(self.to_local(p))
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn attributes(&self, p: DVec3) -> Attributes {
        self.inner.attributes(self.to_local(p))
    }

    fn color(&self, p: DVec3) -> glam::DVec4 {
        self.inner.color(self.to_local(p))
    }

    fn value_and_color(&self, p: DVec3, always: bool) -> (f64, Option<glam::DVec4>) {
        if !self.bounds.contains(p) {
            return (0.0, always.then(|| self.color(p)));
        }
        self.inner.value_and_color(self.to_local(p), always)
    }

    fn sample_and_color(&self, p: DVec3, always: bool) -> (FieldSample, Option<glam::DVec4>) {
        if !self.bounds.contains(p) {
            return (FieldSample::default(), always.then(|| self.color(p)));
        }
        let (s, c) = self.inner.sample_and_color(self.to_local(p), always);
        (FieldSample { value: s.value, gradient: self.to_world * s.gradient }, c)
    }

    fn ray_pieces(&self, o: DVec3, d: DVec3, t0: f64, t1: f64) -> Option<Vec<Piece>> {
        self.inner.ray_pieces(self.to_local(o), self.rotation.inverse() * d, t0, t1)
    }
}
