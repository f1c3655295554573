//! The pieces regions are made of: balls, and boxes that turn with a bone (the paper's
//! intersection boxes, §4). A joint between two wide segments — the torso's — changes the
//! skin in a thin slab across the body; a ball holding that slab holds the whole torso,
//! a box holds the slab.

use glam::{DQuat, DVec3};
use vistel_field::Aabb;

/// One piece of a region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Zone {
    /// Everything within `radius` of `centre`.
    Ball {
        /// Centre.
        centre: DVec3,
        /// Radius.
        radius: f64,
    },
    /// A box with rounded edges: the points `centre + rotation * l` within `round` of the
    /// box `|l.x| ≤ half.x − round`, `|l.y| ≤ half.y − round`, `|l.z| ≤ half.z − round`.
    /// (Rounded, because a sharp edge crossing the surface gathers the cut vertices of many
    /// triangles onto one line: zero-area triangles.)
    Box {
        /// Centre.
        centre: DVec3,
        /// Local axes to world (unit).
        rotation: DQuat,
        /// Half extents along the local axes.
        half: DVec3,
        /// Radius of its edges and corners (at most the smallest half extent).
        round: f64,
    },
}

/// How a box meets another zone (`Zone::meeting`): the box's axis on which the two overlap
/// least, that overlap, the area of the box's section across the axis, and whether the other
/// lies towards the axis's + side.
#[derive(Debug, Clone, Copy)]
struct Meeting {
    axis: usize,
    overlap: f64,
    section: f64,
    ahead: bool,
}

impl Zone {
    /// Appends the zone's exact bits (kind, then every number) to `out`: equal words, equal
    /// zones.
    pub fn push_words(&self, out: &mut Vec<u64>) {
        let v = |out: &mut Vec<u64>, v: DVec3| out.extend([v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]);
        match *self {
            Zone::Ball { centre, radius } => {
                out.push(0);
                v(out, centre);
                out.push(radius.to_bits());
            }
            Zone::Box { centre, rotation, half, round } => {
                out.push(1);
                v(out, centre);
                out.extend([rotation.x, rotation.y, rotation.z, rotation.w].map(f64::to_bits));
                v(out, half);
                out.push(round.to_bits());
            }
        }
    }

    /// A ball.
    pub fn ball(centre: DVec3, radius: f64) -> Zone {
        Zone::Ball { centre, radius }
    }

    /// The box `bounds` (axis-aligned), turned by nothing, its edges rounded by `round`
    /// (clamped to the smallest half extent).
    pub fn aabb(bounds: Aabb, round: f64) -> Zone {
        let half = 0.5 * bounds.size();
        Zone::Box {
            centre: bounds.center(),
            rotation: DQuat::IDENTITY,
            half,
            round: round.clamp(0.0, half.min_element()),
        }
    }

    /// Signed distance from `p` to the zone's boundary (negative inside; exact outside, the
    /// distance to the nearest face inside).
    pub fn distance(&self, p: DVec3) -> f64 {
        match *self {
            Zone::Ball { centre, radius } => (p - centre).length() - radius,
            Zone::Box { centre, rotation, half, round } => {
                let q = (rotation.inverse() * (p - centre)).abs() - (half - DVec3::splat(round));
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - round
            }
        }
    }

    /// Whether `p` lies within `reach` of the zone (`distance(p) < reach`, with the bounding
    /// ball tested first: most points tested are far from most zones).
    pub fn within(&self, p: DVec3, reach: f64) -> bool {
        let r = self.bounding_radius() + reach;
        (p - self.centre()).length_squared() < r * r && self.distance(p) < reach
    }

    /// Whether `p` lies inside.
    pub fn contains(&self, p: DVec3) -> bool {
        match *self {
            Zone::Ball { centre, radius } => (p - centre).length_squared() < radius * radius,
            // Most points tested are far from most zones: the bounding ball first.
            Zone::Box { centre, half, .. } => {
                (p - centre).length_squared() < half.length_squared() && self.distance(p) < 0.0
            }
        }
    }

    /// The zone with its boundary moved out by `d`.
    pub fn grown(&self, d: f64) -> Zone {
        match *self {
            Zone::Ball { centre, radius } => Zone::Ball { centre, radius: radius + d },
            Zone::Box { centre, rotation, half, round } => {
                Zone::Box { centre, rotation, half: half + DVec3::splat(d), round: (round + d).max(0.0) }
            }
        }
    }

    /// The box's axis on which it overlaps `other` least (in its own frame, `other` taken
    /// by its bounds there), that overlap, and the area of the box's section across that
    /// axis; `None` where either is a ball.
    fn meeting(&self, other: &Zone) -> Option<Meeting> {
        let Zone::Box { centre, rotation, half, .. } = *self else { return None };
        if let Zone::Ball { .. } = other {
            return None;
        }
        let e = other.extent_in(centre, rotation);
        let overlap = |k: usize| e.max[k].min(half[k]) - e.min[k].max(-half[k]);
        let axis = (0..3).min_by(|&x, &y| overlap(x).total_cmp(&overlap(y)))?;
        Some(Meeting {
            axis,
            overlap: overlap(axis),
            section: 4.0 * half[(axis + 1) % 3] * half[(axis + 2) % 3],
            ahead: e.center()[axis] >= 0.0,
        })
    }

    /// The area of the box's section across the axis it meets `other` on (see
    /// [`Zone::reaching_into`]); `None` where either is a ball.
    pub fn meeting_section(&self, other: &Zone) -> Option<f64> {
        self.meeting(other).map(|m| m.section)
    }

    /// A box that meets `other` with its face towards it moved in by `share` of what the two
    /// lack, along the box's axis on which they overlap least, to overlap by both roundings
    /// and `depth`; `None` where either is a ball or nothing moves.
    pub fn reaching_into(&self, other: &Zone, depth: f64, share: f64) -> Option<Zone> {
        let Zone::Box { centre, rotation, half, round } = *self else { return None };
        let Zone::Box { round: theirs, .. } = *other else { return None };
        let Meeting { axis, overlap, ahead, .. } = self.meeting(other)?;
        let short = share * (round + theirs + depth - overlap);
        if short.is_nan() || short <= 1e-9 {
            return None;
        }
        let mut l = Aabb::new(-half, half);
        // Towards the other's middle along that axis.
        if ahead {
            l.max[axis] += short;
        } else {
            l.min[axis] -= short;
        }
        Some(Zone::Box { centre: centre + rotation * l.center(), rotation, half: 0.5 * l.size(), round })
    }

    /// The zone carried by the rigid motion `p ↦ r p + t`.
    pub fn moved(&self, r: DQuat, t: DVec3) -> Zone {
        match *self {
            Zone::Ball { centre, radius } => Zone::Ball { centre: r * centre + t, radius },
            Zone::Box { centre, rotation, half, round } => {
                Zone::Box { centre: r * centre + t, rotation: (r * rotation).normalize(), half, round }
            }
        }
    }

    /// Its centre.
    pub fn centre(&self) -> DVec3 {
        match *self {
            Zone::Ball { centre, .. } | Zone::Box { centre, .. } => centre,
        }
    }

    /// Radius of the smallest ball about [`Zone::centre`] holding it.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Zone::Ball { radius, .. } => radius,
            Zone::Box { half, .. } => half.length(),
        }
    }

    /// Its axis-aligned bounds.
    pub fn bounds(&self) -> Aabb {
        match *self {
            Zone::Ball { centre, radius } => Aabb::new(centre - DVec3::splat(radius), centre + DVec3::splat(radius)),
            Zone::Box { centre, rotation, half, .. } => {
                let m = glam::DMat3::from_quat(rotation);
                let extent = m.x_axis.abs() * half.x + m.y_axis.abs() * half.y + m.z_axis.abs() * half.z;
                Aabb::new(centre - extent, centre + extent)
            }
        }
    }

    /// Its volume (a box's counted sharp).
    pub fn volume(&self) -> f64 {
        match *self {
            Zone::Ball { radius, .. } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
            Zone::Box { half, .. } => 8.0 * half.x * half.y * half.z,
        }
    }

    /// Whether every number in it is finite.
    pub fn is_finite(&self) -> bool {
        match *self {
            Zone::Ball { centre, radius } => centre.is_finite() && radius.is_finite(),
            Zone::Box { centre, rotation, half, round } => {
                centre.is_finite() && rotation.is_finite() && half.is_finite() && round.is_finite()
            }
        }
    }

    /// The bounds, in the frame of a box at `centre` turned by `rotation`, of this zone's
    /// sharp box (a ball: its cube, which turns with any frame).
    pub fn extent_in(&self, centre: DVec3, rotation: DQuat) -> Aabb {
        let inv = rotation.inverse();
        match *self {
            Zone::Ball { centre: c, radius } => {
                let l = inv * (c - centre);
                Aabb::new(l - DVec3::splat(radius), l + DVec3::splat(radius))
            }
            Zone::Box { centre: c, rotation: r, half, .. } => {
                Aabb::from_points(box_corners(c, r, half).map(|p| inv * (p - centre)))
            }
        }
    }

    /// How much rounder (as a box, in [`Zone::extent_in`]) this zone is than one rounded by
    /// `round` and turned by `rotation` that is to hold it: the rounded box holds it when
    /// its sharp box holds this one's grown by that much (a ball is a box rounded all the
    /// way; a box turned otherwise needs the whole rounding).
    fn rounding_gap(&self, rotation: DQuat, round: f64) -> f64 {
        match *self {
            Zone::Ball { radius, .. } => (round - radius).max(0.0),
            Zone::Box { rotation: r, round: theirs, .. } if turned_alike(r, rotation) => (round - theirs).max(0.0),
            Zone::Box { .. } => round,
        }
    }

    /// Box form: centre, rotation, half extents (a ball is its bounding cube; a rounded box
    /// its sharp one).
    fn as_box(&self) -> (DVec3, DQuat, DVec3) {
        match *self {
            Zone::Ball { centre, radius } => (centre, DQuat::IDENTITY, DVec3::splat(radius)),
            Zone::Box { centre, rotation, half, .. } => (centre, rotation, half),
        }
    }

    /// Whether the two come within `gap` of each other. Never false when they do; may be
    /// true for a box and a ball or two boxes that come a little further apart (boxes grown
    /// by `gap` are tested, a superset of the points within `gap`).
    pub fn near(&self, other: &Zone, gap: f64) -> bool {
        match (*self, *other) {
            (Zone::Ball { centre: a, radius: ra }, Zone::Ball { centre: b, radius: rb }) => {
                (a - b).length() < ra + rb + gap
            }
            (Zone::Ball { centre, radius }, b @ Zone::Box { .. })
            | (b @ Zone::Box { .. }, Zone::Ball { centre, radius }) => b.distance(centre) < radius + gap,
            (a, b) => {
                let (ca, ra, ha) = a.as_box();
                let (cb, rb, hb) = b.as_box();
                let ha = ha + DVec3::splat(gap);
                // Boxes whose bounding balls are apart are (most pairs of a body's pieces).
                let reach = ha.length() + hb.length();
                (ca - cb).length_squared() <= reach * reach && boxes_overlap((ca, ra, ha), (cb, rb, hb))
            }
        }
    }

    /// Whether `other` lies wholly inside (never true when it does not; may be false for a
    /// turned box that does).
    pub fn holds(&self, other: &Zone) -> bool {
        match (*self, *other) {
            (_, Zone::Ball { centre, radius }) => self.distance(centre) <= -radius,
            (Zone::Box { centre, rotation, half, round }, Zone::Box { rotation: r, .. })
                if turned_alike(r, rotation) =>
            {
                // Turned alike: its sharp box, grown by how much less round it is, inside
                // this sharp box.
                let theirs = other.extent_in(centre, rotation).expanded(other.rounding_gap(rotation, round));
                (theirs.min.abs().max(theirs.max.abs()) - half).max_element() <= 1e-12
            }
            _ => {
                let (c, r, h) = other.as_box();
                box_corners(c, r, h).iter().all(|&p| self.distance(p) <= 0.0)
            }
        }
    }

    /// A zone of this one's kind and orientation that holds both this and `other` (the
    /// smallest such, but for a box's rounding).
    pub fn enclosing(&self, other: &Zone) -> Zone {
        match *self {
            Zone::Ball { centre, radius } => {
                let (oc, or) = (other.centre(), other.bounding_radius());
                let d = (oc - centre).length();
                if d + or <= radius {
                    return *self;
                }
                if d + radius <= or {
                    return Zone::Ball { centre: oc, radius: or };
                }
                let r = 0.5 * (d + or + radius);
                let c = if d > 1e-12 { centre + (oc - centre) / d * (r - radius) } else { centre };
                Zone::Ball { centre: c, radius: r }
            }
            Zone::Box { centre, rotation, half, round } => {
                let theirs = other.extent_in(centre, rotation).expanded(other.rounding_gap(rotation, round));
                let both = theirs.union(Aabb::new(-half, half));
                Zone::Box { centre: centre + rotation * both.center(), rotation, half: 0.5 * both.size(), round }
            }
        }
    }
}

/// Whether two rotations turn a box alike (either sign of the quaternion).
pub fn turned_alike(a: DQuat, b: DQuat) -> bool {
    a.dot(b).abs() > 1.0 - 1e-12
}

/// The eight corners of a box.
fn box_corners(c: DVec3, r: DQuat, h: DVec3) -> [DVec3; 8] {
    Aabb::new(-h, h).corners().map(|l| c + r * l)
}

/// Separating-axis test of two oriented boxes (centre, rotation, half extents).
fn boxes_overlap((ca, ra, ha): (DVec3, DQuat, DVec3), (cb, rb, hb): (DVec3, DQuat, DVec3)) -> bool {
    let (ma, mb) = (glam::DMat3::from_quat(ra), glam::DMat3::from_quat(rb));
    let a = [ma.x_axis, ma.y_axis, ma.z_axis];
    let b = [mb.x_axis, mb.y_axis, mb.z_axis];
    let d = cb - ca;
    let separated = |axis: DVec3| {
        let len = axis.length();
        if len < 1e-9 {
            return false;
        }
        let axis = axis / len;
        let pa = ha.x * a[0].dot(axis).abs() + ha.y * a[1].dot(axis).abs() + ha.z * a[2].dot(axis).abs();
        let pb = hb.x * b[0].dot(axis).abs() + hb.y * b[1].dot(axis).abs() + hb.z * b[2].dot(axis).abs();
        d.dot(axis).abs() > pa + pb
    };
    // The fifteen candidate axes of the separating-axis test, on the stack (this runs for
    // every pair of pieces while a frame's regions are grouped).
    let axes: [DVec3; 15] = std::array::from_fn(|k| match k {
        0..3 => a[k],
        3..6 => b[k - 3],
        _ => a[(k - 6) / 3].cross(b[(k - 6) % 3]),
    });
    !axes.into_iter().any(separated)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn turned() -> Zone {
        Zone::Box {
            centre: DVec3::new(1.0, 0.0, 0.0),
            rotation: DQuat::from_rotation_z(0.5),
            half: DVec3::new(0.3, 0.1, 0.2),
            round: 0.0,
        }
    }

    #[test]
    fn distance_and_contains_agree() {
        let rounded = match turned() {
            Zone::Box { centre, rotation, half, .. } => Zone::Box { centre, rotation, half, round: 0.05 },
            z => z,
        };
        let zones = [turned(), rounded, Zone::ball(DVec3::ONE, 0.4)];
        for z in zones {
            for i in 0..2000 {
                let t = i as f64 * 0.618;
                let p = z.centre() + DVec3::new(t.sin(), (1.3 * t).cos(), (0.7 * t).sin()) * (0.6 * (t * 0.1).fract());
                assert_eq!(z.contains(p), z.distance(p) < 0.0, "{p}");
                assert!(z.bounds().expanded(1e-12).contains(p) || !z.contains(p));
            }
        }
    }

    #[test]
    fn box_distance_is_exact_outside() {
        let z = turned();
        let r = DQuat::from_rotation_z(0.5);
        // Straight out from the +x face, and out past a corner.
        let p = DVec3::new(1.0, 0.0, 0.0) + r * DVec3::new(0.5, 0.0, 0.0);
        assert!((z.distance(p) - 0.2).abs() < 1e-12);
        let q = DVec3::new(1.0, 0.0, 0.0) + r * DVec3::new(0.6, 0.5, 0.2);
        assert!((z.distance(q) - (0.3f64.powi(2) + 0.4f64.powi(2)).sqrt()).abs() < 1e-12);
        assert!((z.distance(DVec3::new(1.0, 0.0, 0.0)) + 0.1).abs() < 1e-12);
    }

    #[test]
    fn near_is_never_false_for_touching_zones() {
        let a = turned();
        for i in 0..400 {
            let t = i as f64 * 0.37;
            let dir = DVec3::new(t.cos() * (0.5 * t).sin(), (0.5 * t).cos(), t.sin() * (0.5 * t).sin());
            // A point on `a`'s boundary along `dir`, and zones that touch it from outside.
            let mut s = 0.0;
            while a.contains(a.centre() + dir * s) {
                s += 1e-3;
            }
            let p = a.centre() + dir * s;
            let ball = Zone::ball(p + dir * 0.05, 0.05);
            assert!(a.near(&ball, 0.001) && ball.near(&a, 0.001));
            let boxed = Zone::Box {
                centre: p + dir * 0.05,
                rotation: DQuat::from_rotation_x(t),
                half: DVec3::splat(0.05),
                round: 0.01,
            };
            assert!(a.near(&boxed, 0.001), "{i}");
        }
        let far = Zone::ball(DVec3::new(3.0, 0.0, 0.0), 0.1);
        assert!(!a.near(&far, 0.1) && !far.near(&Zone::ball(DVec3::ZERO, 0.1), 0.1));
    }

    #[test]
    fn enclosing_holds_both() {
        let a = turned();
        for b in
            [Zone::ball(DVec3::new(1.5, 0.3, 0.0), 0.1), Zone::aabb(Aabb::new(DVec3::ZERO, DVec3::splat(0.2)), 0.0)]
        {
            for z in [a.enclosing(&b), b.enclosing(&a)] {
                assert!(z.grown(1e-9).holds(&a) && z.grown(1e-9).holds(&b));
            }
        }
        let inside = Zone::ball(DVec3::new(1.0, 0.0, 0.0), 0.05);
        assert_eq!(a.enclosing(&inside), a);
    }

    #[test]
    fn enclosing_rounded_boxes_holds_every_point_of_both() {
        let tilt = DQuat::from_rotation_y(0.3);
        let rounded = |c: DVec3, h: DVec3, round: f64| Zone::Box { centre: c, rotation: tilt, half: h, round };
        let a = rounded(DVec3::ZERO, DVec3::new(0.1, 0.05, 0.08), 0.02);
        for b in [
            rounded(DVec3::new(0.12, 0.03, 0.0), DVec3::new(0.06, 0.06, 0.06), 0.01),
            rounded(DVec3::new(0.12, 0.03, 0.0), DVec3::new(0.06, 0.06, 0.06), 0.04),
            Zone::Box {
                centre: DVec3::new(0.0, 0.1, 0.0),
                rotation: DQuat::from_rotation_z(0.7),
                half: DVec3::splat(0.04),
                round: 0.0,
            },
            Zone::ball(DVec3::new(-0.1, 0.0, 0.05), 0.005),
        ] {
            let z = a.enclosing(&b);
            assert!(z.holds(&a), "{z:?} holds {a:?}");
            for i in 0..20000 {
                let t = i as f64 * 0.7548776662;
                let p = DVec3::new((t * 1.1).sin(), (t * 0.9).cos(), (t * 1.7).sin()) * 0.25;
                if a.contains(p) || b.contains(p) {
                    assert!(z.distance(p) < 1e-12, "{p} escapes {z:?}");
                }
                if z.holds(&b) && b.contains(p) {
                    assert!(z.contains(p), "{z:?} claims to hold {b:?}");
                }
            }
        }
    }

    #[test]
    fn boxes_reaching_into_each_other_leave_no_groove_where_they_meet() {
        let tilt = DQuat::from_rotation_y(0.2);
        let boxed = |x: f64| Zone::Box {
            centre: tilt * DVec3::new(x, 0.0, 0.0),
            rotation: tilt,
            half: DVec3::new(0.05, 0.03, 0.03),
            round: 0.01,
        };
        let (a, b) = (boxed(-0.05), boxed(0.05));
        let union = |z: &[Zone], p: DVec3| z.iter().map(|z| z.distance(p)).fold(f64::INFINITY, f64::min);
        // A millimetre under the top faces, where the two meet: outside both before (in the
        // groove their rounded edges leave), inside after.
        let p = tilt * DVec3::new(0.0, 0.029, 0.0);
        assert!(union(&[a, b], p) > 0.0);
        let depth = 0.005;
        let (na, nb) =
            (a.reaching_into(&b, depth, 0.5).expect("a box"), b.reaching_into(&a, depth, 0.5).expect("a box"));
        assert!(union(&[na, nb], p) < -0.0009);
        // Only the faces towards each other moved, each by half of both roundings and the
        // depth (12.5 mm: the box 12.5 mm longer, its middle 6.25 mm further along).
        let Zone::Box { half, rotation, .. } = na else { panic!("a box stays a box") };
        assert!((half - DVec3::new(0.05 + 0.00625, 0.03, 0.03)).abs().max_element() < 1e-12);
        assert!(turned_alike(rotation, tilt) && na.holds(&a) && nb.holds(&b));
        assert!(!na.contains(tilt * DVec3::new(-0.101, 0.0, 0.0)));
        // One box reaching the whole way closes the groove as well.
        let whole = a.reaching_into(&b, depth, 1.0).expect("a box");
        assert!(union(&[whole, b], p) < -0.0009);
        assert!((a.meeting_section(&b).expect("boxes") - 0.06 * 0.06).abs() < 1e-12);
        // Boxes that overlap deeply enough, and balls, stay.
        assert_eq!(na.reaching_into(&nb, depth, 0.5), None);
        assert_eq!(whole.reaching_into(&b, depth, 1.0), None);
        assert_eq!(a.reaching_into(&Zone::ball(DVec3::ZERO, 0.05), depth, 1.0), None);
        assert_eq!(Zone::ball(DVec3::ZERO, 0.05).reaching_into(&a, depth, 1.0), None);
        assert_eq!(Zone::ball(DVec3::ZERO, 0.05).meeting_section(&a), None);
    }

    #[test]
    fn moved_boxes_keep_their_shape() {
        let z = turned();
        let (r, t) = (DQuat::from_rotation_y(1.1), DVec3::new(0.2, -0.4, 0.9));
        let m = z.moved(r, t);
        for l in [DVec3::new(0.29, 0.09, 0.19), DVec3::new(0.31, 0.0, 0.0)] {
            let p = z.centre() + DQuat::from_rotation_z(0.5) * l;
            assert_eq!(z.contains(p), m.contains(r * p + t));
        }
    }
}
