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
//!
//! Two refinements, both optional ([`BlendGraph::with_local`], [`BlendGraph::with_contact`]):
//!
//! * **Local blending.** A pair of partners may blend only near a point (their joint's
//!   centre `c`): partner `j` enters `i`'s sum as `λᵢⱼ(P) fⱼ`, `λ = 1 − smoothstep(0.6 r, r,
//!   |P − c|)`. An upper arm hanging beside the chest blends with it at the shoulder and
//!   meets it as a union further down, instead of growing a web of skin along its length.
//! * **Contact inside an object** (paper Fig. 4: arms against the torso, a hand against the
//!   face; Gascuel's law of [`crate::ContactLaw`]). With `Nᵢ` the neighbourhood sum above,
//!   `Sᵢ = Nᵢ + Σ κᵢⱼ G(Nⱼ − T)` over `i`'s contact pairs, `κ = 1` for two that do not blend,
//!   `1 − λ` for local partners (contact where they stop blending), 0 for partners that blend
//!   everywhere. Where the two interpenetrate `G = −(Nⱼ − T)` and the union's surface is
//!   unchanged (`max(Sᵢ, Sⱼ) = T + |Nᵢ − Nⱼ| ≥ T`); just outside the other, `G` is the
//!   law's bulge, so the skin swells around where it is pressed. The law's width is at most
//!   `T`, so `G(−T) = 0`: the term vanishes where `j` has no value, and `F` stays continuous.

use crate::contact::ContactLaw;
use crate::error::{FieldError, Result};
use crate::primitive::FieldSample;
use glam::DVec3;
use smallvec::SmallVec;

/// Most primitives an object with a blend graph may hold (one bit each).
pub const MAX_GRAPH_PRIMITIVES: usize = 64;

/// Where, between the centre and `reach`, a local blend starts to fade (a share of `reach`).
pub const LOCAL_FADE_START: f64 = 0.6;

/// Two partners that blend only near `centre` (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalBlend {
    /// One primitive.
    pub a: usize,
    /// The other.
    pub b: usize,
    /// Where they blend in whole (a joint's centre, in the object's coordinates).
    pub centre: DVec3,
    /// Distance from `centre` beyond which they do not blend at all.
    pub reach: f64,
}

impl LocalBlend {
    /// `λ(P)` and its gradient.
    pub fn weight(&self, p: DVec3) -> (f64, DVec3) {
        let d = p - self.centre;
        let r = d.length();
        let (lo, hi) = (LOCAL_FADE_START * self.reach, self.reach);
        if r <= lo {
            return (1.0, DVec3::ZERO);
        }
        if r >= hi {
            return (0.0, DVec3::ZERO);
        }
        let s = (r - lo) / (hi - lo);
        let ds = 6.0 * s * (1.0 - s) / (hi - lo);
        (1.0 - s * s * (3.0 - 2.0 * s), -ds * d / r)
    }
}

/// Two primitives of one object that meet by contact (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphContact {
    /// One primitive.
    pub a: usize,
    /// The other.
    pub b: usize,
    /// The deformation law (its width at most the object's threshold).
    pub law: ContactLaw,
}

/// Per primitive, the primitives it blends with.
#[derive(Debug, Clone, PartialEq)]
pub struct BlendGraph {
    /// Bit `j` of entry `i`: primitive `i` blends with primitive `j` (its own bit is set).
    partners: Vec<u64>,
    /// Own value at which a primitive takes its partners in whole (`T/4`).
    reach: f64,
    /// The object's threshold `T`.
    threshold: f64,
    /// Partners that blend only near a point.
    local: Vec<LocalBlend>,
    /// Pairs in contact.
    contacts: Vec<GraphContact>,
    /// Per primitive, those it has a local blend with (one bit each).
    local_mask: Vec<u64>,
    /// Per primitive, those it is in contact with.
    contact_mask: Vec<u64>,
}

/// Whether `pair` joins `a` and `b`, either way round.
fn same_pair(pair: (usize, usize), a: usize, b: usize) -> bool {
    pair == (a, b) || pair == (b, a)
}

/// Per near primitive: its neighbourhood sum `N` and gradient (see [`BlendGraph::sums`]).
type Sums = SmallVec<[FieldSample; 12]>;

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
        Ok(BlendGraph {
            partners,
            reach: 0.25 * threshold,
            threshold,
            local: Vec::new(),
            contacts: Vec::new(),
            local_mask: vec![0; count],
            contact_mask: vec![0; count],
        })
    }

    /// Makes partners `a` and `b` blend only within `reach` of `centre` (fading from
    /// [`LOCAL_FADE_START`] of it). They must be partners; `centre` finite, `reach` positive.
    pub fn with_local(mut self, object: &str, local: LocalBlend) -> Result<Self> {
        let bad = |reason: String| FieldError::BlendGraph { object: object.to_string(), reason };
        let LocalBlend { a, b, centre, reach } = local;
        if a == b || !self.blends(a, b) || a >= self.len() || b >= self.len() {
            return Err(bad(format!("a local blend of ({a}, {b}), which are not two partners")));
        }
        if !(centre.is_finite() && reach.is_finite() && reach > 0.0) {
            return Err(bad(format!(
                "a local blend of ({a}, {b}) at {centre} within {reach}: must be finite, positive"
            )));
        }
        if self.local_of(a, b).is_some() {
            return Err(bad(format!("two local blends of ({a}, {b})")));
        }
        self.local.push(local);
        self.local_mask[a] |= 1 << b;
        self.local_mask[b] |= 1 << a;
        Ok(self)
    }

    /// Makes `a` and `b` meet by contact with `law` (its width at most the threshold, so that
    /// the term vanishes where one has no value). Two partners that blend everywhere never
    /// feel it.
    pub fn with_contact(mut self, object: &str, contact: GraphContact) -> Result<Self> {
        let bad = |reason: String| FieldError::BlendGraph { object: object.to_string(), reason };
        let GraphContact { a, b, law } = contact;
        if a == b || a >= self.len() || b >= self.len() {
            return Err(bad(format!("a contact of ({a}, {b}) among {} primitives", self.len())));
        }
        if law.width() > self.threshold {
            return Err(bad(format!(
                "a contact of ({a}, {b}) {} wide, more than the threshold {}",
                law.width(),
                self.threshold
            )));
        }
        if self.contact_mask[a] & (1 << b) != 0 {
            return Err(bad(format!("two contacts of ({a}, {b})")));
        }
        self.contacts.push(contact);
        self.contact_mask[a] |= 1 << b;
        self.contact_mask[b] |= 1 << a;
        Ok(self)
    }

    /// The own value at which a primitive takes its partners in whole (`T/4`).
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// The object's threshold `T`.
    pub fn threshold(&self) -> f64 {
        self.threshold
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

    /// The local blends.
    pub fn local_blends(&self) -> &[LocalBlend] {
        &self.local
    }

    /// The contacts.
    pub fn contacts(&self) -> &[GraphContact] {
        &self.contacts
    }

    /// The same partners without local blends or contacts (each neighbourhood its plain sum).
    pub fn without_links(&self) -> BlendGraph {
        let none = vec![0; self.len()];
        BlendGraph {
            local: Vec::new(),
            contacts: Vec::new(),
            local_mask: none.clone(),
            contact_mask: none,
            ..self.clone()
        }
    }

    /// Whether the graph has local blends or contacts (its field is then more than each
    /// neighbourhood's plain sum).
    pub fn has_links(&self) -> bool {
        !(self.local.is_empty() && self.contacts.is_empty())
    }

    /// Whether a local blend or a contact joins two of `near` (else each neighbourhood's
    /// value is its plain sum).
    fn links_among(&self, near: impl Iterator<Item = usize>) -> bool {
        if !self.has_links() {
            return false;
        }
        let (mut mask, mut linked) = (0u64, 0u64);
        for i in near.filter(|&i| i < self.len()) {
            mask |= 1 << i;
            linked |= self.local_mask[i] | self.contact_mask[i];
        }
        mask & linked != 0
    }

    fn local_of(&self, a: usize, b: usize) -> Option<&LocalBlend> {
        if a >= self.len() || b >= 64 || self.local_mask[a] & (1 << b) == 0 {
            return None;
        }
        self.local.iter().find(|l| same_pair((l.a, l.b), a, b))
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

    /// How much of partner `b` enters `a`'s sum at `p` (`λ`, 1 unless local; 0 for
    /// non-partners), and its gradient.
    pub fn share_of(&self, a: usize, b: usize, p: DVec3) -> (f64, DVec3) {
        if !self.blends(a, b) {
            return (0.0, DVec3::ZERO);
        }
        match self.local_of(a, b) {
            Some(l) if a != b => l.weight(p),
            _ => (1.0, DVec3::ZERO),
        }
    }

    /// Each near primitive's neighbourhood sum `Nᵢ = fᵢ + w(fᵢ) Σ λᵢⱼ fⱼ` with its gradient.
    fn sums(&self, p: DVec3, near: &[(usize, FieldSample)]) -> Sums {
        near.iter()
            .enumerate()
            .map(|(k, &(i, si))| {
                let mut rest = FieldSample::default();
                for (m, &(j, sj)) in near.iter().enumerate() {
                    if m == k {
                        continue;
                    }
                    let (l, dl) = self.share_of(i, j, p);
                    if l > 0.0 || dl != DVec3::ZERO {
                        rest.value += l * sj.value;
                        rest.gradient += l * sj.gradient + sj.value * dl;
                    }
                }
                let (w, dw) = self.weight(si.value);
                FieldSample {
                    value: si.value + w * rest.value,
                    gradient: si.gradient * (1.0 + dw * rest.value) + rest.gradient * w,
                }
            })
            .collect()
    }

    /// The contact weight `κ` of `a` against `b` at `p` and its gradient, with the law; `None`
    /// where they are not in contact.
    fn contact_of(&self, a: usize, b: usize, p: DVec3) -> Option<(f64, DVec3, ContactLaw)> {
        if a >= self.len() || b >= 64 || self.contact_mask[a] & (1 << b) == 0 {
            return None;
        }
        let c = self.contacts.iter().find(|c| same_pair((c.a, c.b), a, b))?;
        let (l, dl) = self.share_of(a, b, p);
        Some((1.0 - l, -dl, c.law))
    }

    /// The winner over the sums with the contact terms: (`max(0, maxᵢ Sᵢ)` with gradient,
    /// its position).
    fn best(&self, p: DVec3, near: &[(usize, FieldSample)], sums: &Sums) -> (FieldSample, Option<usize>) {
        let mut best = (FieldSample::default(), None);
        for (k, &(i, _)) in near.iter().enumerate() {
            let mut s = sums[k];
            if !self.contacts.is_empty() {
                for (m, &(j, _)) in near.iter().enumerate() {
                    if m == k {
                        continue;
                    }
                    let Some((kappa, dkappa, law)) = self.contact_of(i, j, p) else { continue };
                    let (g, dg) = law.term(sums[m].value - self.threshold);
                    s.value += kappa * g;
                    s.gradient += kappa * dg * sums[m].gradient + g * dkappa;
                }
            }
            if s.value > best.0.value {
                best = (s, Some(k));
            }
        }
        best
    }

    /// `max(0, maxᵢ Sᵢ)` at `p` over the near primitives `near` (index, value), and the
    /// winner's position in `near` (`None` where no `Sᵢ` is positive).
    pub fn combine(&self, p: DVec3, near: &[(usize, f64)]) -> (f64, Option<usize>) {
        if !self.links_among(near.iter().map(|&(i, _)| i)) {
            // The plain neighbourhood sums, without gradients.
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
            return best;
        }
        let samples: SmallVec<[(usize, FieldSample); 12]> =
            near.iter().map(|&(i, v)| (i, FieldSample { value: v, gradient: DVec3::ZERO })).collect();
        let sums = self.sums(p, &samples);
        let (s, k) = self.best(p, &samples, &sums);
        (s.value, k)
    }

    /// [`BlendGraph::combine`] with the gradient; the winner is a position in `near`.
    pub fn combine_samples(&self, p: DVec3, near: &[(usize, FieldSample)]) -> (FieldSample, Option<usize>) {
        let sums = self.sums(p, near);
        self.best(p, near, &sums)
    }

    /// The weight each near primitive has in the winner's sum at `p` (1 for the winner,
    /// `w λ` of its value for its partners, 0 for the rest), for mixing attributes.
    pub fn shares<'a>(&'a self, p: DVec3, near: &'a [(usize, f64)], winner: usize) -> impl Iterator<Item = f64> + 'a {
        let (wi, fi) = near.get(winner).copied().unwrap_or((usize::MAX, 0.0));
        let w = self.weight(fi).0;
        near.iter().enumerate().map(move |(m, &(j, _))| if m == winner { 1.0 } else { w * self.share_of(wi, j, p).0 })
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
        let (v, win) = g.combine(DVec3::ZERO, &[(0, 0.3), (1, 0.2), (2, 0.4)]);
        assert!((v - 0.5).abs() < 1e-12 && win == Some(0));
        let (v, win) = g.combine(DVec3::ZERO, &[(0, 0.1), (2, 0.4)]);
        assert!((v - 0.4).abs() < 1e-12 && win == Some(1));
        // Below a quarter of the threshold a primitive takes its partners only in part.
        let (v, _) = g.combine(DVec3::ZERO, &[(0, 0.025), (1, 0.025)]);
        assert!(v > 0.025 && v < 0.05);
        assert_eq!(g.combine(DVec3::ZERO, &[]).0, 0.0);
    }

    #[test]
    fn the_combined_gradient_is_the_winners_derivative() {
        let g = BlendGraph::new("o", 0.2, 2, &[(0, 1)]).unwrap();
        // Values linear in x: f0 = 0.01 + 0.1x, f1 = 0.3 − 0.2x; at small x f1 wins.
        let at = |x: f64| {
            let s0 = FieldSample { value: 0.01 + 0.1 * x, gradient: glam::DVec3::X * 0.1 };
            let s1 = FieldSample { value: 0.3 - 0.2 * x, gradient: glam::DVec3::X * -0.2 };
            g.combine_samples(DVec3::ZERO, &[(0, s0), (1, s1)]).0
        };
        let (x, h) = (0.1, 1e-6);
        let fd = (at(x + h).value - at(x - h).value) / (2.0 * h);
        assert!((at(x).gradient.x - fd).abs() < 1e-6, "{} vs {fd}", at(x).gradient.x);
        let shares: Vec<f64> = g.shares(DVec3::ZERO, &[(0, 0.02), (1, 0.28)], 1).collect();
        assert_eq!(shares, vec![1.0, 1.0]);
    }
}
