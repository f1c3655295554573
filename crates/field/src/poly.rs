//! Dense univariate polynomials with exact real-root isolation on an interval.
//!
//! Along a ray, every field piece of a polyblob is a polynomial in the ray parameter
//! (paper §4); this module composes and solves those pieces. Roots are isolated between the
//! roots of the derivative (recursively), so each sub-interval is monotone and bisection
//! converges to the root at full `f64` precision.

/// A polynomial `Σ cₖ xᵏ` stored by ascending power.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Poly {
    coeffs: Vec<f64>,
}

impl Poly {
    /// The polynomial with the given coefficients, lowest power first.
    pub fn new(coeffs: Vec<f64>) -> Self {
        let mut p = Poly { coeffs };
        p.trim();
        p
    }

    /// The constant polynomial `c`.
    pub fn constant(c: f64) -> Self {
        Poly::new(vec![c])
    }

    /// `a + b x`.
    pub fn linear(a: f64, b: f64) -> Self {
        Poly::new(vec![a, b])
    }

    /// Coefficients, lowest power first (never empty).
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// Degree after trimming exact zero leading coefficients (a constant has degree 0).
    pub fn degree(&self) -> usize {
        self.coeffs.len().saturating_sub(1)
    }

    fn trim(&mut self) {
        while self.coeffs.len() > 1 && self.coeffs.last() == Some(&0.0) {
            self.coeffs.pop();
        }
        if self.coeffs.is_empty() {
            self.coeffs.push(0.0);
        }
    }

    /// Value at `x` (Horner).
    pub fn eval(&self, x: f64) -> f64 {
        self.coeffs.iter().rev().fold(0.0, |acc, &c| acc * x + c)
    }

    /// The derivative polynomial.
    pub fn derivative(&self) -> Poly {
        if self.coeffs.len() <= 1 {
            return Poly::constant(0.0);
        }
        Poly::new(self.coeffs.iter().enumerate().skip(1).map(|(k, &c)| c * k as f64).collect())
    }

    /// `self + other`.
    pub fn add(&self, other: &Poly) -> Poly {
        let n = self.coeffs.len().max(other.coeffs.len());
        Poly::new(
            (0..n)
                .map(|k| self.coeffs.get(k).copied().unwrap_or(0.0) + other.coeffs.get(k).copied().unwrap_or(0.0))
                .collect(),
        )
    }

    /// `s · self`.
    pub fn scale(&self, s: f64) -> Poly {
        Poly::new(self.coeffs.iter().map(|c| c * s).collect())
    }

    /// `self · other`.
    pub fn mul(&self, other: &Poly) -> Poly {
        let mut out = vec![0.0; self.coeffs.len() + other.coeffs.len() - 1];
        for (i, a) in self.coeffs.iter().enumerate() {
            for (j, b) in other.coeffs.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        Poly::new(out)
    }

    /// `self(a + b x)`: substitution of a linear map.
    pub fn compose_linear(&self, a: f64, b: f64) -> Poly {
        let lin = Poly::linear(a, b);
        self.coeffs.iter().rev().fold(Poly::constant(0.0), |acc, &c| acc.mul(&lin).add(&Poly::constant(c)))
    }

    /// `self(inner(x))`: general composition.
    pub fn compose(&self, inner: &Poly) -> Poly {
        self.coeffs.iter().rev().fold(Poly::constant(0.0), |acc, &c| acc.mul(inner).add(&Poly::constant(c)))
    }

    /// `self(x + shift)`: the same polynomial expressed around a new origin.
    pub fn shifted(&self, shift: f64) -> Poly {
        self.compose_linear(shift, 1.0)
    }

    /// Largest absolute coefficient (a scale for tolerances).
    fn magnitude(&self) -> f64 {
        self.coeffs.iter().fold(0.0, |m, c| m.max(c.abs()))
    }

    /// All real roots in `[lo, hi]`, ascending. Roots where the polynomial only touches zero
    /// are reported when the touching value is zero to rounding.
    pub fn roots_in(&self, lo: f64, hi: f64) -> Vec<f64> {
        let mut out = Vec::new();
        if lo > hi || !lo.is_finite() || !hi.is_finite() {
            return out;
        }
        self.collect_roots(lo, hi, &mut out);
        out
    }

    fn collect_roots(&self, lo: f64, hi: f64, out: &mut Vec<f64>) {
        let mag = self.magnitude();
        if mag == 0.0 {
            return; // identically zero: no isolated roots
        }
        // Drop leading coefficients that are negligible over the interval.
        let span = lo.abs().max(hi.abs()).max(1.0);
        let mut p = self.clone();
        while p.coeffs.len() > 1 {
            let k = p.coeffs.len() - 1;
            let lead = p.coeffs[k].abs() * span.powi(k as i32);
            if lead <= mag * 1e-15 {
                p.coeffs.pop();
            } else {
                break;
            }
        }
        let tiny = mag * 1e-14;
        match p.degree() {
            0 => {}
            1 => {
                let r = -p.coeffs[0] / p.coeffs[1];
                if r >= lo && r <= hi {
                    out.push(r);
                }
            }
            _ => {
                let crit = p.derivative().roots_in(lo, hi);
                let mut knots = Vec::with_capacity(crit.len() + 2);
                knots.push(lo);
                knots.extend(crit.iter().copied().filter(|&c| c > lo && c < hi));
                knots.push(hi);
                let mut prev: Option<f64> = None;
                let mut push = |r: f64, out: &mut Vec<f64>| {
                    if prev.is_none_or(|q| (r - q).abs() > 1e-13 * span) {
                        out.push(r);
                        prev = Some(r);
                    }
                };
                for w in knots.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    let (fa, fb) = (p.eval(a), p.eval(b));
                    if fa.abs() <= tiny {
                        push(a, out);
                        continue;
                    }
                    if fa.signum() != fb.signum() && fb.abs() > tiny {
                        push(bisect(&p, a, b, fa), out);
                    }
                }
                if p.eval(hi).abs() <= tiny {
                    push(hi, out);
                }
            }
        }
    }
}

/// Bisection on a monotone bracket `[a, b]` with `p(a) = fa` of the opposite sign to `p(b)`.
fn bisect(p: &Poly, mut a: f64, mut b: f64, fa: f64) -> f64 {
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = p.eval(m);
        if fm == 0.0 {
            return m;
        }
        if fm.signum() == fa.signum() {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_a_product_are_found_in_order() {
        // (x-0.1)(x-0.5)(x-0.9)(x+2)
        let p = Poly::linear(-0.1, 1.0)
            .mul(&Poly::linear(-0.5, 1.0))
            .mul(&Poly::linear(-0.9, 1.0))
            .mul(&Poly::linear(2.0, 1.0));
        let r = p.roots_in(0.0, 1.0);
        assert_eq!(r.len(), 3, "{r:?}");
        for (got, want) in r.iter().zip([0.1, 0.5, 0.9]) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn double_root_is_reported_once() {
        let p = Poly::linear(-0.3, 1.0).mul(&Poly::linear(-0.3, 1.0));
        let r = p.roots_in(0.0, 1.0);
        assert_eq!(r.len(), 1, "{r:?}");
        assert!((r[0] - 0.3).abs() < 1e-7);
    }

    #[test]
    fn compose_linear_matches_evaluation() {
        let p = Poly::new(vec![1.0, -2.0, 0.5, 3.0]);
        let q = p.compose_linear(0.25, -1.5);
        for x in [-1.0, 0.0, 0.3, 2.0] {
            assert!((q.eval(x) - p.eval(0.25 - 1.5 * x)).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_intervals_give_no_roots() {
        let p = Poly::linear(-0.5, 1.0);
        assert!(p.roots_in(1.0, 0.0).is_empty());
        assert!(p.roots_in(f64::NAN, 1.0).is_empty());
        assert!(Poly::constant(0.0).roots_in(0.0, 1.0).is_empty());
    }
}
