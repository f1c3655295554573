//! Restricted blending (the blend graph): partners blend as before, others meet as a union,
//! the field stays continuous and its gradient analytic.

mod common;
use common::*;
use glam::DVec3;
use std::sync::Arc;
use vistel_field::{Density, ImplicitObject, Polyblob, Primitive};

/// The threshold: low, so that the fields reach far past the surfaces and the plain blend
/// webs.
const T: f64 = 0.1;

fn blob(c: DVec3, r: f64) -> Arc<dyn Primitive> {
    let mesh = vistel_field::shapes::ellipsoid("ball", c, DVec3::splat(r), 3).expect("mesh");
    Arc::new(Polyblob::new(mesh, c, Density::Wyvill).expect("blob"))
}

/// A hand (0) on an arm (1), and a thigh (2) the hand rests on, partner of neither.
fn lap(restricted: bool) -> ImplicitObject {
    let mut o = ImplicitObject::new("lap", T)
        .expect("T")
        .with(blob(DVec3::new(0.0, 0.4, 0.0), 0.5))
        .with(blob(DVec3::new(0.0, 1.25, 0.0), 0.5))
        .with(blob(DVec3::new(0.0, -0.35, 0.0), 0.5));
    if restricted {
        o.restrict_blending(&[(0, 1)]).expect("graph");
    }
    o
}

#[test]
fn non_partners_meet_as_a_union_and_grow_no_web() {
    let (plain, graph) = (lap(false), lap(true));
    let p = |q: &ImplicitObject, x: DVec3| q.primitives().iter().map(|s| s.value(x)).collect::<Vec<_>>();
    let mut webbed = 0;
    let mut rng = Rng(5);
    for _ in 0..4000 {
        let x = rng.vec(-0.8, 0.8) + DVec3::Y * 0.2;
        let f = p(&graph, x);
        let expected = (f[0] + f[1]).max(f[2]).max(0.0) - T;
        // Where the hand's value reaches a quarter of T it takes the arm in whole.
        if f[0] >= 0.25 * T || f[0] == 0.0 {
            assert!((graph.value(x) - expected).abs() < 1e-12, "at {x}: {} vs {expected}", graph.value(x));
        }
        // The object's value and its sample both equal the graph's full comparison.
        let g = graph.blend_graph().expect("restricted");
        let near: Vec<(usize, f64)> = f.iter().copied().enumerate().filter(|&(_, v)| v != 0.0).collect();
        assert!((graph.value(x) - (g.combine(x, &near).0 - T)).abs() < 1e-12, "at {x}");
        assert!((graph.sample(x).value - graph.value(x)).abs() < 1e-12, "at {x}");
        // Only a union: no point is inside the graph's object but outside every neighbourhood.
        assert!(graph.value(x) <= plain.value(x) + 1e-12);
    }
    for _ in 0..2000 {
        // Around where the hand meets the thigh.
        let x = rng.vec(-0.4, 0.4) * DVec3::new(1.0, 0.3, 1.0) + DVec3::Y * 0.02;
        if plain.value(x) > 0.0 && graph.value(x) < 0.0 {
            webbed += 1;
        }
    }
    // Between the hand and the thigh the plain blend grew a web the graph does not have.
    assert!(webbed > 20, "only {webbed} points of web");
}

#[test]
fn partners_blend_exactly_as_the_plain_sum() {
    // Every pair a partner: the graph's zero set is the plain blend's.
    let mut all = lap(false);
    all.restrict_blending(&[(0, 1), (0, 2), (1, 2)]).expect("graph");
    let plain = lap(false);
    let mut rng = Rng(6);
    for _ in 0..4000 {
        let x = rng.vec(-0.9, 0.9) + DVec3::Y * 0.5;
        let (a, b) = (plain.value(x), all.value(x));
        assert_eq!(a > 0.0, b > 0.0, "at {x}: plain {a}, graph {b}");
    }
}

#[test]
fn the_restricted_field_is_continuous_with_its_analytic_gradient() {
    let graph = lap(true);
    let mut rng = Rng(7);
    let h = 1e-5;
    for _ in 0..400 {
        let a = rng.vec(-0.8, 0.8) + DVec3::Y * 0.2;
        let d = rng.unit();
        // No jumps along a segment: each step changes F by at most a Lipschitz bound.
        let mut prev = graph.value(a);
        for k in 1..200 {
            let v = graph.value(a + d * (k as f64 * 1e-3));
            assert!((v - prev).abs() < 0.02, "jump {prev} → {v} near {}", a + d * (k as f64 * 1e-3));
            prev = v;
        }
        // The gradient against central differences where F is smooth (off the crease).
        let s = graph.sample(a);
        let fd = fd_gradient(|x| graph.value(x), a, h);
        let crease = {
            let f: Vec<f64> = graph.primitives().iter().map(|q| q.value(a)).collect();
            ((f[0] + f[1]) - f[2]).abs() < 1e-3
        };
        if !crease {
            assert!((s.gradient - fd).length() < 1e-4 * (1.0 + fd.length()), "at {a}: {} vs {fd}", s.gradient);
        }
        assert!((s.value - graph.value(a)).abs() < 1e-12);
    }
}

#[test]
fn colours_come_from_the_winning_neighbourhood() {
    let graph = lap(true);
    // Deep inside the thigh, under the hand's reach: the thigh's colour alone, as its own
    // neighbourhood wins.
    let x = DVec3::new(0.3, -0.35, 0.0);
    let (_, c) = graph.sample_and_color(x);
    assert_eq!(c, graph.primitives()[2].color(x));
    assert_eq!(graph.color(x), c);
}

/// Outside an object's bounds its value and sample are −T (no gradient) without looking at
/// its primitives, bit for bit what the blend forms give where no primitive is near (inside
/// the bounds, between the primitives'), with and without restricted blending.
#[test]
fn outside_the_bounds_the_value_is_minus_the_threshold_exactly() {
    for restricted in [false, true] {
        let o = lap(restricted);
        let b = o.bounds();
        let mut rng = Rng(11);
        let mut outside = 0;
        for _ in 0..3000 {
            let x = b.center() + rng.vec(-1.0, 1.0) * b.size();
            let (v, s) = (o.value(x), o.sample(x).value);
            assert_eq!(v.to_bits(), s.to_bits(), "at {x}: {v} vs {s}");
            if !b.contains(x) {
                assert_eq!(v.to_bits(), (-T).to_bits(), "at {x}");
                assert_eq!(o.sample(x).gradient, DVec3::ZERO, "at {x}");
                outside += 1;
            } else if o.primitives().iter().all(|q| !q.bounds().contains(x)) {
                // Inside the bounds but near no primitive: the blend forms' own −T.
                assert_eq!(v.to_bits(), (-T).to_bits(), "at {x}");
                assert_eq!(o.sample(x).gradient, DVec3::ZERO, "at {x}");
            }
        }
        for x in [DVec3::splat(f64::NAN), DVec3::splat(f64::INFINITY), b.max + DVec3::X * 1e-9] {
            assert_eq!(o.value(x).to_bits(), (-T).to_bits(), "at {x}");
        }
        assert!(outside > 1000, "{outside} points outside");
    }
}
