//! Contact between implicit objects (Gascuel 1993; paper §3.1).
//!
//! Objects never blend; where two interpenetrate, each one's field gets a deformation term
//! driven by the other's field value `x = Fⱼ(P)`:
//!
//! * interpenetration (`x > 0`): `G = −x`, so both surfaces lie exactly on `Fᵢ = Fⱼ`;
//! * propagation (`−w < x ≤ 0`): `G = h(x) = w·φ(u)`, `u = −x/w`,
//!   `φ(u) = u(1−u)² + k u²(1−u)²`, a bulge just outside the contact;
//! * elsewhere `G = 0`.
//!
//! `h(0) = 0`, `h'(0) = −1` and `h(−w) = h'(−w) = 0`, so `G` is C¹ in `x` and the deformed
//! field is C¹ wherever `Fⱼ` is. For `k ∈ [0, 2]`, `φ(u) ≤ u`, which guarantees that no
//! point of one deformed surface lies inside the other deformed object (the two bulges never
//! cross). **Volume law**: `k = 2` (the fullest bulge that keeps that guarantee) and the
//! propagation width `w` is chosen by [`ObjectSet::calibrate_contact`] so that the deformed
//! pair's total volume equals the undeformed sum, measured on a grid.
//!
//! The contact force on object `i` is `−∫ ∇Fⱼ dV` over the interpenetration region: it points
//! away from `j` and grows with the penetration (the size of the deformation).

use crate::aabb::Aabb;
use crate::error::{FieldError, Result};
use crate::object::ImplicitObject;
use crate::primitive::FieldSample;
use glam::DVec3;

/// Parameters of the contact deformation law (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    width: f64,
    bulge: f64,
}

impl ContactLaw {
    /// A law with propagation width `w > 0` (field units) and bulge shape `k ∈ [0, 2]`.
    pub fn new(width: f64, bulge: f64) -> Result<Self> {
        if !(width.is_finite() && width > 0.0) {
            return Err(FieldError::InvalidParameter { name: "contact width", value: width, reason: "must be > 0" });
        }
        if !(bulge.is_finite() && (0.0..=2.0).contains(&bulge)) {
            return Err(FieldError::InvalidParameter {
                name: "bulge",
                value: bulge,
                reason: "must lie in [0, 2] so deformed surfaces cannot interpenetrate",
            });
        }
        Ok(ContactLaw { width, bulge })
    }

    /// Propagation width `w`.
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Bulge shape `k`.
    pub fn bulge(&self) -> f64 {
        self.bulge
    }

    /// The deformation term `G(x)` and `dG/dx` for the other object's value `x`.
    pub fn term(&self, x: f64) -> (f64, f64) {
        let w = self.width;
        if x > 0.0 {
            (-x, -1.0)
        } else if x > -w {
            let u = -x / w;
            let k = self.bulge;
            let om = 1.0 - u;
            let phi = u * om * om + k * u * u * om * om;
            let dphi = om * om - 2.0 * u * om + k * (2.0 * u * om * om - 2.0 * u * u * om);
            (w * phi, -dphi)
        } else {
            (0.0, 0.0)
        }
    }
}

/// Two objects that interact by contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPair {
    /// Index of the first object.
    pub a: usize,
    /// Index of the second object.
    pub b: usize,
    /// The deformation law.
    pub law: ContactLaw,
}

/// A set of objects and the contact pairs between them.
#[derive(Debug, Clone, Default)]
pub struct ObjectSet {
    objects: Vec<ImplicitObject>,
    contacts: Vec<ContactPair>,
}

impl ObjectSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an object and returns its index.
    pub fn add(&mut self, o: ImplicitObject) -> usize {
        self.objects.push(o);
        self.objects.len() - 1
    }

    /// Objects in the set.
    pub fn objects(&self) -> &[ImplicitObject] {
        &self.objects
    }

    /// Contact pairs.
    pub fn contacts(&self) -> &[ContactPair] {
        &self.contacts
    }

    /// Declares that objects `a` and `b` interact by contact; returns the pair's index.
    pub fn add_contact(&mut self, a: usize, b: usize, law: ContactLaw) -> Result<usize> {
        let count = self.objects.len();
        for i in [a, b] {
            if i >= count {
                return Err(FieldError::NoSuchItem { what: "object", index: i, count });
            }
        }
        if a == b {
            return Err(FieldError::InvalidParameter {
                name: "contact pair",
                value: a as f64,
                reason: "an object cannot contact itself",
            });
        }
        self.contacts.push(ContactPair { a, b, law });
        Ok(self.contacts.len() - 1)
    }

    fn pair(&self, pair: usize) -> Result<ContactPair> {
        self.contacts.get(pair).copied().ok_or(FieldError::NoSuchItem {
            what: "contact pair",
            index: pair,
            count: self.contacts.len(),
        })
    }

    /// The undeformed field of object `i`.
    pub fn undeformed(&self, i: usize, p: DVec3) -> FieldSample {
        self.objects.get(i).map(|o| o.sample(p)).unwrap_or_default()
    }

    /// The deformed field of object `i`: `Fᵢ + Σⱼ G(Fⱼ)` over its contact partners.
    pub fn deformed(&self, i: usize, p: DVec3) -> FieldSample {
        let mut s = self.undeformed(i, p);
        self.add_contacts(i, p, &mut s);
        s
    }

    /// [`ObjectSet::deformed`] with object `i`'s colour ([`ImplicitObject::color`]).
    pub fn deformed_and_color(&self, i: usize, p: DVec3) -> (FieldSample, glam::DVec4) {
        let Some(obj) = self.objects.get(i) else { return (FieldSample::default(), glam::DVec4::ZERO) };
        let (mut s, color) = obj.sample_and_color(p);
        self.add_contacts(i, p, &mut s);
        (s, color)
    }

    /// The value of [`ObjectSet::deformed`] alone.
    pub fn deformed_value(&self, i: usize, p: DVec3) -> f64 {
        let Some(obj) = self.objects.get(i) else { return 0.0 };
        obj.value(p) + self.partners(i).map(|(law, other)| law.term(self.objects[other].value(p)).0).sum::<f64>()
    }

    /// Adds the contact terms `G(Fⱼ)` of object `i`'s partners at `p` to `s`.
    fn add_contacts(&self, i: usize, p: DVec3, s: &mut FieldSample) {
        for (law, other) in self.partners(i) {
            let o = self.objects[other].sample(p);
            let (g, dg) = law.term(o.value);
            s.value += g;
            s.gradient += o.gradient * dg;
        }
    }

    /// Object `i`'s contact partners, with each pair's law.
    fn partners(&self, i: usize) -> impl Iterator<Item = (&ContactLaw, usize)> {
        self.contacts.iter().filter_map(move |c| match (c.a == i, c.b == i) {
            (true, _) => Some((&c.law, c.b)),
            (_, true) => Some((&c.law, c.a)),
            _ => None,
        })
    }

    /// Contact pressure at `p` for a pair: the deformation size `min(Fₐ, F_b)` where both
    /// objects overlap, 0 elsewhere.
    pub fn contact_pressure(&self, pair: usize, p: DVec3) -> Result<f64> {
        let c = self.pair(pair)?;
        let (fa, fb) = (self.objects[c.a].value(p), self.objects[c.b].value(p));
        Ok(fa.min(fb).max(0.0))
    }

    fn pair_box(&self, c: &ContactPair) -> Aabb {
        self.objects[c.a].bounds().union(self.objects[c.b].bounds())
    }

    /// Contact force on object `a` of the pair (see module documentation), integrated on a
    /// `resolution³` grid over the pair's bounds.
    pub fn contact_force(&self, pair: usize, resolution: usize) -> Result<DVec3> {
        let c = self.pair(pair)?;
        let (a, b) = (&self.objects[c.a], &self.objects[c.b]);
        let bx = a.bounds().intersection(b.bounds());
        if bx.is_empty() {
            return Ok(DVec3::ZERO);
        }
        let mut force = DVec3::ZERO;
        grid(bx, resolution, |p, dv| {
            if a.value(p) > 0.0 {
                let sb = b.sample(p);
                if sb.value > 0.0 {
                    force -= sb.gradient * dv;
                }
            }
        });
        Ok(force)
    }

    /// Volume of object `i` (deformed or not) on a `resolution³` grid over `region`.
    pub fn volume(&self, i: usize, deformed: bool, region: Aabb, resolution: usize) -> f64 {
        let mut v = 0.0;
        grid(region, resolution, |p, dv| {
            let f = if deformed { self.deformed(i, p).value } else { self.undeformed(i, p).value };
            if f > 0.0 {
                v += dv;
            }
        });
        v
    }

    /// Chooses the pair's propagation width (with `k = 2`) so that the total volume of the
    /// two deformed objects matches the undeformed sum; returns the relative volume error
    /// reached (negative: volume lost). `resolution` is the grid used to measure volumes.
    pub fn calibrate_contact(&mut self, pair: usize, resolution: usize) -> Result<f64> {
        let c = self.pair(pair)?;
        let region = self.pair_box(&c).expanded(0.05 * self.pair_box(&c).diagonal());
        let target = self.volume(c.a, false, region, resolution) + self.volume(c.b, false, region, resolution);
        if target <= 0.0 {
            return Ok(0.0);
        }
        let t_max = self.objects[c.a].threshold().min(self.objects[c.b].threshold());
        let measure = |set: &mut ObjectSet, w: f64| -> Result<f64> {
            set.contacts[pair].law = ContactLaw::new(w, 2.0)?;
            let v = set.volume(c.a, true, region, resolution) + set.volume(c.b, true, region, resolution);
            Ok(v / target - 1.0)
        };
        let (mut lo, mut hi) = (1e-4 * t_max, t_max);
        let err_hi = measure(self, hi)?;
        if err_hi <= 0.0 {
            return Ok(err_hi); // even the widest bulge cannot restore the volume
        }
        let mut best = (hi, err_hi);
        for _ in 0..24 {
            let m = (lo * hi).sqrt();
            let e = measure(self, m)?;
            if e.abs() < best.1.abs() {
                best = (m, e);
            }
            if e > 0.0 { hi = m } else { lo = m }
        }
        self.contacts[pair].law = ContactLaw::new(best.0, 2.0)?;
        Ok(best.1)
    }
}

/// Calls `f(cell centre, cell volume)` over a `n³` grid covering `b`.
pub(crate) fn grid(b: Aabb, n: usize, mut f: impl FnMut(DVec3, f64)) {
    let n = n.clamp(1, 1024);
    let cell = b.size() / n as f64;
    let dv = cell.x * cell.y * cell.z;
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = b.min + cell * DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5);
                f(p, dv);
            }
        }
    }
}
