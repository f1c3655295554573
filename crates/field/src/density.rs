//! Density functions `f : [0,1] → [0,1]` (paper Fig. 1).
//!
//! Every density has `f(0) = 1`, `f(1) = 0`, `f'(1) = 0`, is monotone decreasing, and has an
//! exact inverse. All of them are polynomials in `g`, which is what makes the exact ray
//! intersection of paper §4 possible.

use crate::error::{FieldError, Result};
use crate::poly::Poly;

/// Shape parameter of the [`Density::Shaped`] family, validated to keep the density monotone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape(f64);

impl Shape {
    /// Smallest allowed shape value: `(1 − g²)³`, the softest member.
    pub const MIN: f64 = -1.0;
    /// Largest allowed shape value: the stiffest member.
    pub const MAX: f64 = 2.0;

    /// A shape parameter `c ∈ [−1, 2]`; outside that range the density is not monotone.
    pub fn new(c: f64) -> Result<Self> {
        if c.is_finite() && (Self::MIN..=Self::MAX).contains(&c) {
            Ok(Shape(c))
        } else {
            Err(FieldError::InvalidParameter {
                name: "shape",
                value: c,
                reason: "the shaped density family needs c in [-1, 2] to stay monotone",
            })
        }
    }

    /// The parameter value.
    pub fn get(self) -> f64 {
        self.0
    }
}

/// A density function of the distance ratio `g`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Density {
    /// Wyvill's soft object `1 − 4/9 g⁶ + 17/9 g⁴ − 22/9 g²` (which factors as
    /// `(1 − g²)² (1 − 4/9 g²)`: the shaped family at `c = −4/9`).
    Wyvill,
    /// `(1 − g)²`.
    Quadratic,
    /// `(1 − g²)²`.
    Quartic,
    /// `(1 − g²)² (1 + c g²)`, `c ∈ [−1, 2]`: one family with a stiffness parameter, used for
    /// stiffness variation, muscle actuation and directional blends. `c = −1` is the soft
    /// `(1 − g²)³`, `c = 0` is [`Density::Quartic`], larger `c` keeps the value high longer
    /// and then falls steeply (a stiffer layer).
    Shaped(Shape),
}

/// Coefficients in `u = g²` (ascending) for the even densities.
fn u_coeffs(d: Density) -> Option<[f64; 4]> {
    match d {
        Density::Wyvill => Some([1.0, -22.0 / 9.0, 17.0 / 9.0, -4.0 / 9.0]),
        Density::Quartic => Some([1.0, -2.0, 1.0, 0.0]),
        Density::Shaped(Shape(c)) => Some([1.0, c - 2.0, 1.0 - 2.0 * c, c]),
        Density::Quadratic => None,
    }
}

impl Density {
    /// The shaped family member with parameter `c` (see [`Density::Shaped`]).
    pub fn shaped(c: f64) -> Result<Self> {
        Ok(Density::Shaped(Shape::new(c)?))
    }

    /// `f(g)`, with `g` clamped to `[0, 1]`.
    pub fn value(self, g: f64) -> f64 {
        let g = g.clamp(0.0, 1.0);
        match u_coeffs(self) {
            Some(c) => {
                let u = g * g;
                (((c[3] * u + c[2]) * u + c[1]) * u + c[0]).clamp(0.0, 1.0)
            }
            None => (1.0 - g) * (1.0 - g),
        }
    }

    /// `f'(g)`; zero outside `[0, 1]` (the field is constant there).
    pub fn derivative(self, g: f64) -> f64 {
        if !(0.0..=1.0).contains(&g) {
            return 0.0;
        }
        match u_coeffs(self) {
            Some(c) => {
                let u = g * g;
                2.0 * g * ((3.0 * c[3] * u + 2.0 * c[2]) * u + c[1])
            }
            None => -2.0 * (1.0 - g),
        }
    }

    /// `f(g)` and `f'(g)` together.
    pub fn value_and_derivative(self, g: f64) -> (f64, f64) {
        (self.value(g), self.derivative(g))
    }

    /// The exact inverse: the `g ∈ [0, 1]` with `f(g) = t`, for `t ∈ [0, 1]` (clamped).
    pub fn inverse(self, t: f64) -> f64 {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self {
            Density::Quadratic => 1.0 - t.sqrt(),
            Density::Quartic => (1.0 - t.sqrt()).max(0.0).sqrt(),
            Density::Wyvill => solve_shaped(-4.0 / 9.0, t).sqrt(),
            Density::Shaped(Shape(c)) => solve_shaped(c, t).sqrt(),
        }
    }

    /// `f` as a polynomial in `g` (ascending coefficients).
    pub fn poly_in_g(self) -> Poly {
        match u_coeffs(self) {
            Some(c) => Poly::new(vec![c[0], 0.0, c[1], 0.0, c[2], 0.0, c[3]]),
            None => Poly::new(vec![1.0, -2.0, 1.0]),
        }
    }

    /// `f` as a polynomial in `u = g²`, for the even densities (all but `Quadratic`).
    pub fn poly_in_u(self) -> Option<Poly> {
        u_coeffs(self).map(|c| Poly::new(c.to_vec()))
    }

    /// Every density this crate offers, with sample shape parameters (for tests and tools).
    pub fn catalogue() -> Vec<Density> {
        let mut v = vec![Density::Wyvill, Density::Quadratic, Density::Quartic];
        for c in [-1.0, -0.5, 0.5, 1.0, 2.0] {
            v.push(Density::Shaped(Shape(c)));
        }
        v
    }
}

/// Solves `(1 − u)² (1 + c u) = t` for the unique `u ∈ [0,1]`. With `v = 1 − u` this is
/// `v² (1 + c − c v) = t`, well conditioned near `v = 0` (where `f` is flat); safeguarded
/// Newton from `v₀ = √(t / (1 + c))` converges to full `f64` precision in a few steps.
fn solve_shaped(c: f64, t: f64) -> f64 {
    let h = |v: f64| v * v * (1.0 + c - c * v) - t;
    let dh = |v: f64| v * (2.0 * (1.0 + c) - 3.0 * c * v);
    if t <= 0.0 {
        return 1.0;
    }
    if t >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut v = (t / (1.0 + c).max(1e-12)).sqrt().clamp(0.0, 1.0);
    for _ in 0..100 {
        let r = h(v);
        if r == 0.0 {
            break;
        }
        if r < 0.0 {
            lo = lo.max(v)
        } else {
            hi = hi.min(v)
        }
        let d = dh(v);
        let mut next = if d > 0.0 { v - r / d } else { f64::NAN };
        if !(next >= lo && next <= hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - v).abs() <= 4.0 * f64::EPSILON * v.max(1e-300) {
            v = next;
            break;
        }
        v = next;
    }
    1.0 - v
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLES: usize = 20_001;

    fn grid() -> impl Iterator<Item = f64> {
        (0..SAMPLES).map(|i| i as f64 / (SAMPLES - 1) as f64)
    }

    #[test]
    fn endpoint_identities_hold() {
        for d in Density::catalogue() {
            assert!((d.value(0.0) - 1.0).abs() < 1e-15, "{d:?} f(0)");
            assert!(d.value(1.0).abs() < 1e-15, "{d:?} f(1)");
            assert!(d.derivative(1.0).abs() < 1e-14, "{d:?} f'(1)");
        }
    }

    #[test]
    fn densities_are_monotone_and_in_range() {
        for d in Density::catalogue() {
            let mut prev = f64::INFINITY;
            for g in grid() {
                let v = d.value(g);
                assert!((0.0..=1.0).contains(&v), "{d:?} f({g}) = {v}");
                assert!(v <= prev + 1e-15, "{d:?} not monotone at {g}");
                assert!(d.derivative(g) <= 1e-12, "{d:?} f'({g}) > 0");
                prev = v;
            }
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let h = 1e-6;
        for d in Density::catalogue() {
            for g in grid().step_by(97).filter(|g| *g > h && *g < 1.0 - h) {
                let fd = (d.value(g + h) - d.value(g - h)) / (2.0 * h);
                assert!((fd - d.derivative(g)).abs() < 1e-7, "{d:?} at {g}");
            }
        }
    }

    #[test]
    fn inverse_is_exact() {
        for d in Density::catalogue() {
            for t in grid().step_by(7) {
                let g = d.inverse(t);
                assert!((0.0..=1.0).contains(&g), "{d:?} inverse({t}) = {g}");
                assert!((d.value(g) - t).abs() < 1e-12, "{d:?} f(f⁻¹({t})) = {}", d.value(g));
            }
            for g in grid().step_by(7).filter(|g| *g > 1e-3 && *g < 0.999) {
                let back = d.inverse(d.value(g));
                assert!((back - g).abs() < 1e-8, "{d:?} f⁻¹(f({g})) = {back}");
            }
        }
    }

    #[test]
    fn polynomial_forms_agree_with_value() {
        for d in Density::catalogue() {
            let p = d.poly_in_g();
            for g in grid().step_by(101) {
                assert!((p.eval(g) - d.value(g)).abs() < 1e-14);
            }
            if let Some(pu) = d.poly_in_u() {
                for g in grid().step_by(101) {
                    assert!((pu.eval(g * g) - d.value(g)).abs() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn shape_outside_range_is_refused() {
        for c in [-1.5, 2.5, f64::NAN, f64::INFINITY] {
            assert!(Density::shaped(c).is_err(), "{c}");
        }
        assert!(Density::shaped(1.0).is_ok());
    }

    #[test]
    fn bad_inverse_inputs_are_clamped() {
        let d = Density::Wyvill;
        assert_eq!(d.inverse(f64::NAN), 1.0);
        assert_eq!(d.inverse(2.0), 0.0);
        assert_eq!(d.inverse(-1.0), 1.0);
    }
}
