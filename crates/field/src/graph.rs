//! Restricted blending: an object's blend graph (paper Fig. 4).
//!
//! In a body every segment is in one object, but a segment should blend only with the ones a
//! joint joins it to (and what lies under them): a hand resting on a thigh, a forearm across
//! the chest or a hand at the face must not grow a web of skin towards it. With a graph, the
//! object's field is
//!
//! `F(P) = max(0, maxᵢ Sᵢ(P)) − T`, `Sᵢ = fᵢ + w(fᵢ) · Σ fⱼ` over `i`'s partners `j ≠ i`,
//!
//! `i` running over the primitives near `P` and `w(f) = smoothstep(0, T/4, f)`. A primitive
//! takes its partners in whole where its own value reaches a quarter of the threshold and
//! not at all where it is zero, so `F` stays continuous where a point leaves a primitive's
//! support (`Sᵢ → 0` there) and where partners of a primitive that is not there meet (the two
//! thighs below the pelvis). Where no two non-partners reach a point, the zero set is the plain
//! blend's `Σ f = T` wherever at most four primitives make up the value (the largest of them
//! then reaches `T/4`); where non-partners overlap it is the union of their neighbourhoods'
//! surfaces, with a crease where they meet.

use crate::error::{FieldError, Result};
use crate::primitive::FieldSample;

/// Most primitives an object with a blend graph may hold (one bit each).
pub const MAX_GRAPH_PRIMITIVES: usize = 64;

/// Per primitive, the primitives it blends with.
#[derive(Debug, Clone, PartialEq)]
pub struct BlendGraph {
    /// Bit `j` of entry `i`: primitive `i` blends with primitive `j` (its own bit is set).
    partners: Vec<u64>,
    /// Own value at which a primitive takes its partners in whole (`T/4`).
    reach: f64,
}

impl BlendGraph {
    /// The graph of `count` primitives of object `object` (threshold `threshold`) from its
    /// blending pairs; each primitive also blends with itself. Pairs are symmetric.
    pub fn new(object: &str, threshold: f64, count: usize, pairs: &[(usize, usize)]) -> Result<Self> {
        let bad = |reason: String| FieldError::BlendGraph { object: object.to_string(), reason };
        if count > MAX_GRAPH_PRIMITIVES {
            return Err(bad(format!("{count} primitives, at most {MAX_GRAPH_PRIMITIVES} can have a graph")));
        }
        let mut partners: Vec<u64> = (0..count).map(|i| 1u64 << i).collect();
        for &(a, b) in pairs {
            if a >= count || b >= count {
                return Err(bad(format!("pair ({a}, {b}) names a primitive past the {count} there are")));
            }
            partners[a] |= 1 << b;
            partners[b] |= 1 << a;
        }
        Ok(BlendGraph { partners, reach: 0.25 * threshold })
    }

    /// The own value at which a primitive takes its partners in whole (`T/4`).
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// Primitives the graph describes.
    pub fn len(&self) -> usize {
        self.partners.len()
    }

    /// Whether the graph describes no primitive.
    pub fn is_empty(&self) -> bool {
        self.partners.is_empty()
    }

    /// The primitives `i` blends with, as a bit mask (0 past the end).
    pub fn partners(&self, i: usize) -> u64 {
        self.partners.get(i).copied().unwrap_or(0)
    }

    /// Whether `a` and `b` blend.
    pub fn blends(&self, a: usize, b: usize) -> bool {
        b < 64 && self.partners(a) & (1 << b) != 0
    }

    /// The weight `w(f)` of a primitive's partners at its own value `f`, and `dw/df`.
    pub fn weight(&self, f: f64) -> (f64, f64) {
        if f <= 0.0 {
            return (0.0, 0.0);
        }
        if f >= self.reach {
            return (1.0, 0.0);
        }
        let s = f / self.reach;
        (s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s) / self.reach)
    }

    /// `max(0, maxᵢ Sᵢ)` over the near primitives `near` (index, value), and the winner's
    /// position in `near` (`None` where no `Sᵢ` is positive).
    pub fn combine(&self, near: &[(usize, f64)]) -> (f64, Option<usize>) {
        let mut best = (0.0, None);
        for (k, &(i, fi)) in near.iter().enumerate() {
            let mask = self.partners(i);
            let rest: f64 = near
                .iter()
                .enumerate()
                .filter(|&(m, &(j, _))| m != k && j < 64 && mask & (1 << j) != 0)
                .map(|(_, &(_, fj))| fj)
                .sum();
            let s = fi + self.weight(fi).0 * rest;
            if s > best.0 {
                best = (s, Some(k));
            }
        }
        best
    }

    /// [`BlendGraph::combine`] with the gradient; the winner is a position in `near`.
    pub fn combine_samples(&self, near: &[(usize, FieldSample)]) -> (FieldSample, Option<usize>) {
        let mut best = (FieldSample::default(), None);
        for (k, &(i, si)) in near.iter().enumerate() {
            let mask = self.partners(i);
            let mut rest = FieldSample::default();
            for (m, &(j, sj)) in near.iter().enumerate() {
                if m != k && j < 64 && mask & (1 << j) != 0 {
                    rest.value += sj.value;
                    rest.gradient += sj.gradient;
                }
            }
            let (w, dw) = self.weight(si.value);
            let s = si.value + w * rest.value;
            if s > best.0.value {
                let gradient = si.gradient * (1.0 + dw * rest.value) + rest.gradient * w;
                best = (FieldSample { value: s, gradient }, Some(k));
            }
        }
        best
    }

    /// The weight each near primitive has in the winner's sum (1 for the winner, `w` of its
    /// value for its partners, 0 for the rest), for mixing attributes.
    pub fn shares<'a>(&self, near: &'a [(usize, f64)], winner: usize) -> impl Iterator<Item = f64> + 'a {
        let (wi, fi) = near.get(winner).copied().unwrap_or((usize::MAX, 0.0));
        let mask = self.partners(wi);
        let w = self.weight(fi).0;
        near.iter().enumerate().map(move |(m, &(j, _))| {
            if m == winner {
                1.0
            } else if j < 64 && mask & (1 << j) != 0 {
                w
            } else {
                0.0
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partners_are_symmetric_and_bad_graphs_are_refused() {
        let g = BlendGraph::new("o", 0.2, 3, &[(0, 1)]).unwrap();
        assert!(g.blends(0, 1) && g.blends(1, 0) && g.blends(2, 2));
        assert!(!g.blends(0, 2) && !g.blends(1, 2));
        assert!(BlendGraph::new("o", 0.2, 3, &[(0, 3)]).is_err());
        assert!(BlendGraph::new("o", 0.2, 65, &[]).is_err());
    }

    #[test]
    fn partners_add_and_others_take_the_larger() {
        let g = BlendGraph::new("o", 0.2, 3, &[(0, 1)]).unwrap();
        // 0 and 1 blend: their sum; 2 meets them as a union.
        let (v, win) = g.combine(&[(0, 0.3), (1, 0.2), (2, 0.4)]);
        assert!((v - 0.5).abs() < 1e-12 && win == Some(0));
        let (v, win) = g.combine(&[(0, 0.1), (2, 0.4)]);
        assert!((v - 0.4).abs() < 1e-12 && win == Some(1));
        // Below a quarter of the threshold a primitive takes its partners only in part.
        let (v, _) = g.combine(&[(0, 0.025), (1, 0.025)]);
        assert!(v > 0.025 && v < 0.05);
        assert_eq!(g.combine(&[]).0, 0.0);
    }

    #[test]
    fn the_combined_gradient_is_the_winners_derivative() {
        let g = BlendGraph::new("o", 0.2, 2, &[(0, 1)]).unwrap();
        // Values linear in x: f0 = 0.01 + 0.1x, f1 = 0.3 − 0.2x; at small x f1 wins.
        let at = |x: f64| {
            let s0 = FieldSample { value: 0.01 + 0.1 * x, gradient: glam::DVec3::X * 0.1 };
            let s1 = FieldSample { value: 0.3 - 0.2 * x, gradient: glam::DVec3::X * -0.2 };
            g.combine_samples(&[(0, s0), (1, s1)]).0
        };
        let (x, h) = (0.1, 1e-6);
        let fd = (at(x + h).value - at(x - h).value) / (2.0 * h);
        assert!((at(x).gradient.x - fd).abs() < 1e-6, "{} vs {fd}", at(x).gradient.x);
        let shares: Vec<f64> = g.shares(&[(0, 0.02), (1, 0.28)], 1).collect();
        assert_eq!(shares, vec![1.0, 1.0]);
    }
}
