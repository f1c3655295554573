//! Necks in the cut: places where the retained faces' boundary on a region comes close to
//! itself. The retained faces are `W` cut by the region; the region's surface is the field
//! extracted on a grid and cut by the same region. The two meet the region's boundary along
//! nearly the same curves, but not exactly (the grid's surface is a chord of the field's).
//! Where the region's footprint on the skin narrows to a neck a cell or two wide, or two of
//! its holes in the kept skin nearly touch, that small difference decides whether the cut is
//! one loop or two, and the two sides can decide differently: one retained loop then faces
//! two of the region's (or two face one), and the seam cannot close. A ball over each neck,
//! added to the region before anything is sampled, widens it past what the difference can
//! split.

use glam::DVec3;
use std::collections::HashMap;

use crate::zone::Zone;

/// Two stretches of boundary closer than this (cells) form a neck.
pub const NECK_CELLS: f64 = 1.5;

/// How much longer (times their distance) the way along one loop between two of its vertices
/// must be for them to lie on two stretches rather than one (around a circle the ratio is at
/// most π/2).
pub const NECK_ARC_RATIO: f64 = 4.0;

/// How far past a neck the ball over it reaches, in cells.
pub const NECK_BALL_CELLS: f64 = 1.5;

/// Most balls one cut gets (a cut with more necks than this is left to the next attempt).
const MOST_NECKS: usize = 32;

/// Balls over the necks of `loops` (each a closed loop of points, all on one region's
/// boundary; see the module's documentation), for cells of `cell`. A neck is two points
/// closer than [`NECK_CELLS`] cells, on two loops or on one loop with a way between them along
/// it [`NECK_ARC_RATIO`] times as long as their distance and longer than twice the neck
/// distance. Each ball holds both points and reaches [`NECK_BALL_CELLS`] past them.
pub fn neck_balls(loops: &[Vec<DVec3>], cell: f64) -> Vec<Zone> {
    let reach = NECK_CELLS * cell;
    if !(reach.is_finite() && reach > 0.0) {
        return Vec::new();
    }
    // Arc length from each loop's first vertex, and each loop's length.
    let arcs: Vec<(Vec<f64>, f64)> = loops
        .iter()
        .map(|lp| {
            let mut s = Vec::with_capacity(lp.len());
            let mut at = 0.0;
            for (i, p) in lp.iter().enumerate() {
                s.push(at);
                at += p.distance(lp[(i + 1) % lp.len()]);
            }
            (s, at)
        })
        .collect();
    let key = |p: DVec3| {
        let q = (p / reach).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    };
    let mut buckets: HashMap<(i64, i64, i64), Vec<(usize, usize)>> = HashMap::new();
    for (l, lp) in loops.iter().enumerate() {
        for (i, &p) in lp.iter().enumerate() {
            if p.is_finite() {
                buckets.entry(key(p)).or_default().push((l, i));
            }
        }
    }
    let mut balls: Vec<Zone> = Vec::new();
    for (l, lp) in loops.iter().enumerate() {
        for (i, &p) in lp.iter().enumerate() {
            if !p.is_finite() || balls.iter().any(|b| b.contains(p)) {
                continue;
            }
            let (kx, ky, kz) = key(p);
            let mut closest: Option<(f64, DVec3)> = None;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(near) = buckets.get(&(kx + dx, ky + dy, kz + dz)) else { continue };
                        for &(m, j) in near {
                            if (m, j) <= (l, i) {
                                continue;
                            }
                            let q = loops[m][j];
                            let d = p.distance(q);
                            if d >= reach || closest.is_some_and(|(c, _)| c <= d) {
                                continue;
                            }
                            if m == l {
                                let (s, len) = (&arcs[l].0, arcs[l].1);
                                let along = (s[j] - s[i]).abs();
                                let way = along.min(len - along);
                                if way <= NECK_ARC_RATIO * d || way <= 2.0 * reach {
                                    continue;
                                }
                            }
                            closest = Some((d, q));
                        }
                    }
                }
            }
            if let Some((d, q)) = closest {
                balls.push(Zone::ball(0.5 * (p + q), 0.5 * d + NECK_BALL_CELLS * cell));
                if balls.len() >= MOST_NECKS {
                    return balls;
                }
            }
        }
    }
    balls
}

#[cfg(test)]
mod tests {
    use super::*;

    fn circle(c: DVec3, r: f64, n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|k| {
                let t = k as f64 / n as f64 * std::f64::consts::TAU;
                c + DVec3::new(r * t.cos(), r * t.sin(), 0.0)
            })
            .collect()
    }

    #[test]
    fn a_round_loop_has_no_neck_even_when_small() {
        // Opposite points of a 1 cm circle are closer than the neck distance at 1 cm cells.
        assert!(neck_balls(&[circle(DVec3::ZERO, 0.005, 24)], 0.01).is_empty());
        assert!(neck_balls(&[circle(DVec3::ZERO, 0.2, 200)], 0.01).is_empty());
    }

    #[test]
    fn a_loop_pinched_to_a_neck_gets_a_ball_over_it() {
        // A dumbbell: two 10 cm circles joined by a 1 cm wide, 6 cm long channel.
        let mut lp = Vec::new();
        let r = 0.1f64;
        let (half_w, cx) = (0.005, 0.13);
        let start = (half_w / r).asin();
        for k in 0..=100 {
            let t = start + (std::f64::consts::TAU - 2.0 * start) * k as f64 / 100.0;
            lp.push(DVec3::new(-cx + r * t.cos(), r * t.sin(), 0.0));
        }
        // (The right-hand circle, from its lower left round to its upper left.)
        let right: Vec<DVec3> = lp.iter().map(|p| DVec3::new(-p.x, -p.y, 0.0)).collect();
        let mut dumbbell = lp.clone();
        dumbbell.extend(right);
        let balls = neck_balls(&[dumbbell], 0.01);
        assert!(!balls.is_empty());
        for b in &balls {
            // Over the channel, holding both its sides.
            assert!(b.centre().x.abs() < 0.04 && b.centre().y.abs() < 1e-9, "{b:?}");
            assert!(b.contains(b.centre() + DVec3::new(0.0, half_w, 0.0)));
            assert!(b.contains(b.centre() - DVec3::new(0.0, half_w, 0.0)));
        }
    }

    #[test]
    fn two_loops_that_nearly_touch_get_a_ball_between_them() {
        let a = circle(DVec3::new(-0.051, 0.0, 0.0), 0.05, 64);
        let b = circle(DVec3::new(0.051, 0.0, 0.0), 0.05, 64);
        let balls = neck_balls(&[a.clone(), b], 0.01);
        // Over where they touch (and along both sides of it, as far as they stay close).
        assert!(balls.iter().any(|b| b.contains(DVec3::ZERO)), "{balls:?}");
        assert!(balls.iter().all(|b| b.centre().x.abs() < 0.005 && b.centre().y.abs() < 0.03), "{balls:?}");
        let far = circle(DVec3::new(0.2, 0.0, 0.0), 0.05, 64);
        assert!(neck_balls(&[a, far], 0.01).is_empty());
    }

    #[test]
    fn bad_points_and_cells_give_no_balls() {
        let lp = vec![DVec3::NAN, DVec3::ZERO, DVec3::X];
        assert!(neck_balls(std::slice::from_ref(&lp), 0.01).is_empty());
        assert!(neck_balls(&[lp], f64::NAN).is_empty());
        assert!(neck_balls(&[], 0.01).is_empty());
    }
}
