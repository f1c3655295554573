//! The blend graph's links: partners that blend only near a joint, and contact between two
//! primitives of one object. Each is checked against the field it must reduce to (the plain
//! partner sum, the union, the contact law) and for continuity and an analytic gradient.

mod common;
use common::*;
use glam::DVec3;
use std::sync::Arc;
use vistel_field::{
    ContactLaw, Density, GraphContact, ImplicitObject, LOCAL_FADE_START, LocalBlend, Polyblob, Primitive,
};

const T: f64 = 0.1;

fn blob(c: DVec3, r: f64) -> Arc<dyn Primitive> {
    let mesh = vistel_field::shapes::ellipsoid("ball", c, DVec3::splat(r), 3).expect("mesh");
    Arc::new(Polyblob::new(mesh, c, Density::Wyvill).expect("blob"))
}

/// Two balls side by side, `gap` apart, whose fields overlap between them: a "chest" (0)
/// and an "arm" (1) hanging beside it. (Each field reaches 0.5 from its centre, its surface
/// about 0.395.)
fn pair(gap: f64) -> ImplicitObject {
    ImplicitObject::new("pair", T).expect("T").with(blob(DVec3::ZERO, 0.5)).with(blob(DVec3::X * gap, 0.5))
}

/// Balls that blend into a web between them, with no point inside both.
const APART: f64 = 0.8;
/// Balls that interpenetrate.
const PRESSED: f64 = 0.7;

/// Points around the pair.
fn around(rng: &mut Rng) -> DVec3 {
    rng.vec(-0.5, 0.5) * DVec3::new(1.0, 0.8, 0.8) + DVec3::X * 0.4
}

/// The joint the two blend at, above the middle of their shared side, and its reach.
const CENTRE: DVec3 = DVec3::new(0.4, 0.15, 0.0);
const REACH: f64 = 0.2;

fn local() -> LocalBlend {
    LocalBlend { a: 0, b: 1, centre: CENTRE, reach: REACH }
}

fn law() -> ContactLaw {
    ContactLaw::new(T, 2.0).expect("law")
}

#[test]
fn a_local_blend_is_the_sum_near_its_centre_and_the_union_beyond_its_reach() {
    let mut linked = pair(APART);
    linked.restrict_blending_with(&[(0, 1)], &[local()], &[]).expect("graph");
    let mut blended = pair(APART);
    blended.restrict_blending(&[(0, 1)]).expect("graph");
    let mut apart = pair(APART);
    apart.restrict_blending(&[]).expect("graph");
    let mut rng = Rng(11);
    let (mut near, mut far, mut between) = (0, 0, 0);
    for _ in 0..10000 {
        let x = around(&mut rng);
        let r = (x - CENTRE).length();
        let v = linked.value(x);
        if r <= LOCAL_FADE_START * REACH {
            assert!((v - blended.value(x)).abs() < 1e-12, "at {x}: {v} vs {}", blended.value(x));
            near += 1;
        } else if r >= REACH {
            assert!((v - apart.value(x)).abs() < 1e-12, "at {x}: {v} vs {}", apart.value(x));
            far += 1;
        } else {
            between += 1;
        }
        // A local blend only takes from a sum: between the union and the full blend.
        assert!(v <= blended.value(x) + 1e-12 && v >= apart.value(x) - 1e-12, "at {x}");
        assert!((linked.sample(x).value - v).abs() < 1e-12, "at {x}");
    }
    assert!(near > 30 && far > 1000 && between > 50, "{near} near, {far} far, {between} between");
    // Below the joint the plain blend webs the two together; the local blend does not.
    let gap = DVec3::new(0.4, -0.1, 0.0);
    assert!(blended.value(gap) > 0.0 && linked.value(gap) < 0.0, "{} / {}", blended.value(gap), linked.value(gap));
}

#[test]
fn a_contact_keeps_the_union_and_swells_only_where_the_other_reaches() {
    let (mut bulge, mut both) = (0, 0);
    for gap in [APART, PRESSED] {
        let mut touching = pair(gap);
        touching.restrict_blending_with(&[], &[], &[GraphContact { a: 0, b: 1, law: law() }]).expect("graph");
        let mut union = pair(gap);
        union.restrict_blending(&[]).expect("graph");
        let mut rng = Rng(12);
        for _ in 0..10000 {
            let x = around(&mut rng);
            let f: Vec<f64> = touching.primitives().iter().map(|q| q.value(x)).collect();
            let (c, u) = (touching.value(x), union.value(x));
            // Nothing of the union is lost: where they interpenetrate, `T + |N₀ − N₁|`.
            if u >= 0.0 {
                assert!(c >= -1e-12, "at {x}: union {u}, contact {c}");
            }
            if f[0] >= T && f[1] >= T {
                let expected = T + (f[0] - f[1]).abs() - T;
                assert!((c - expected).abs() < 1e-12, "at {x}: {c} vs {expected}");
                both += 1;
            }
            // Where neither reaches the other's bulge zone, the union unchanged.
            if f[0] <= 0.0 || f[1] <= 0.0 || (f[0] < T - law().width() + 1e-9 && f[1] < T - law().width() + 1e-9) {
                assert!((c - u).abs() < 1e-12, "at {x}: {c} vs {u}");
            }
            if c > 0.0 && u < 0.0 {
                // A bulge point lies beside one and within the other's field, outside both.
                assert!(f.iter().any(|&v| v > T - law().width()) && f.iter().all(|&v| v < T), "at {x}: {f:?}");
                bulge += 1;
            }
        }
    }
    assert!(bulge > 20 && both > 20, "only {bulge} points of bulge, {both} inside both");
}

#[test]
fn linked_fields_are_continuous_with_analytic_gradients() {
    let contact = GraphContact { a: 0, b: 1, law: law() };
    let mut both = pair(APART);
    both.restrict_blending_with(&[(0, 1)], &[local()], &[contact]).expect("graph");
    let mut touching = pair(PRESSED);
    touching.restrict_blending_with(&[], &[], &[contact]).expect("graph");
    let mut rng = Rng(13);
    let h = 1e-6;
    for o in [&both, &touching] {
        let mut checked = 0;
        for _ in 0..1500 {
            let a = around(&mut rng);
            let d = rng.unit();
            let mut prev = o.value(a);
            for k in 1..100 {
                let v = o.value(a + d * (k as f64 * 1e-3));
                assert!((v - prev).abs() < 0.02, "jump {prev} → {v} near {}", a + d * (k as f64 * 1e-3));
                prev = v;
            }
            // Off the crease, where two sums tie and the central differences at two steps
            // disagree, the gradient is the central difference.
            let fd = fd_gradient(|x| o.value(x), a, h);
            if o.value(a) <= -T || (fd - fd_gradient(|x| o.value(x), a, 4.0 * h)).length() > 1e-6 * (1.0 + fd.length())
            {
                continue;
            }
            let s = o.sample(a);
            assert!((s.gradient - fd).length() < 1e-4 * (1.0 + fd.length()), "at {a}: {} vs {fd}", s.gradient);
            checked += 1;
        }
        assert!(checked > 300, "only {checked} gradients checked");
    }
}

#[test]
fn a_ray_finds_the_bulge_of_a_contact() {
    let mut touching = pair(APART);
    touching.restrict_blending_with(&[], &[], &[GraphContact { a: 0, b: 1, law: law() }]).expect("graph");
    let mut rng = Rng(14);
    let mut hits = 0;
    for _ in 0..100 {
        // Rays down through the gap between the two, where the bulge is.
        let o = DVec3::new(rng.range(0.3, 0.5), 2.0, rng.range(-0.2, 0.2));
        let d = DVec3::new(rng.range(-0.1, 0.1), -1.0, rng.range(-0.1, 0.1)).normalize();
        let hit = touching.intersect_ray(o, d, 0.0, 4.0);
        // The first sign change along the ray, by fine steps.
        let mut first = None;
        let mut t = 0.0;
        while t < 4.0 {
            if touching.value(o + d * t) >= 0.0 {
                first = Some(t);
                break;
            }
            t += 5e-4;
        }
        match (hit, first) {
            (Some(h), Some(f)) => {
                assert!((h.t - f).abs() < 1e-3, "ray {o} {d}: hit at {} vs {f}", h.t);
                hits += 1;
            }
            (None, None) => {}
            (h, f) => panic!("ray {o} {d}: hit {:?} vs first crossing {f:?}", h.map(|h| h.t)),
        }
    }
    assert!(hits > 50, "only {hits} hits");
}

#[test]
fn bad_links_are_refused() {
    let mut o = pair(APART);
    let bad_local = [
        LocalBlend { reach: 0.0, ..local() },
        LocalBlend { reach: f64::NAN, ..local() },
        LocalBlend { centre: DVec3::new(f64::INFINITY, 0.0, 0.0), ..local() },
        LocalBlend { b: 5, ..local() },
        LocalBlend { b: 0, ..local() },
    ];
    for l in bad_local {
        let e = o.restrict_blending_with(&[(0, 1)], &[l], &[]).expect_err("refused");
        assert!(e.to_string().contains("pair"), "{e}");
    }
    // Not partners: nothing to blend locally.
    assert!(o.restrict_blending_with(&[], &[local()], &[]).is_err());
    assert!(o.restrict_blending_with(&[(0, 1)], &[local(), local()], &[]).is_err());
    let c = GraphContact { a: 0, b: 1, law: law() };
    let wide = GraphContact { law: ContactLaw::new(2.0 * T, 2.0).expect("law"), ..c };
    for bad in [
        vec![GraphContact { b: 0, ..c }],
        vec![GraphContact { b: 7, ..c }],
        vec![wide],
        vec![c, GraphContact { a: 1, b: 0, ..c }],
    ] {
        let e = o.restrict_blending_with(&[], &[], &bad).expect_err("refused");
        assert!(e.to_string().contains("pair"), "{e}");
    }
    // A refusal leaves the object as it was.
    assert!(o.blend_graph().is_none());
}
