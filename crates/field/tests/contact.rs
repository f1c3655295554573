//! Contact between objects (Gascuel): no penetration, coincident contact surfaces, C¹ at the
//! region borders, volume kept by the bulge, contact force.

mod common;
use common::*;
use glam::DVec3;
use std::sync::Arc;
use vistel_field::{ContactLaw, Density, ImplicitObject, ObjectSet, PointOffset, Polyblob};

const T: f64 = 0.5;

fn sphere(name: &str, c: DVec3) -> ImplicitObject {
    ImplicitObject::new(name, T)
        .expect("T")
        .with(Arc::new(PointOffset::new(c, 1.0, Density::Wyvill, Default::default()).expect("valid")))
}

/// Two spheres of radius f⁻¹(T) ≈ 0.47 whose centres are 0.7 apart: they overlap.
fn pair() -> ObjectSet {
    let mut s = ObjectSet::new();
    let a = s.add(sphere("a", DVec3::new(-0.35, 0.0, 0.0)));
    let b = s.add(sphere("b", DVec3::new(0.35, 0.0, 0.0)));
    s.add_contact(a, b, ContactLaw::new(0.2, 2.0).expect("law")).expect("pair");
    s
}

/// Points of the deformed surface of object `i` found by bisection along rays from its centre.
fn surface_points(set: &ObjectSet, i: usize, centre: DVec3, n: usize, seed: u64) -> Vec<DVec3> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let d = rng.unit();
            let (mut lo, mut hi) = (0.0, 1.5);
            for _ in 0..100 {
                let m = 0.5 * (lo + hi);
                if set.deformed(i, centre + d * m).value > 0.0 { lo = m } else { hi = m }
            }
            centre + d * lo
        })
        .collect()
}

#[test]
fn deformed_surfaces_never_penetrate_and_meet_on_the_contact_surface() {
    let mut set = pair();
    set.calibrate_contact(0, 48).expect("calibrates");
    let ca = DVec3::new(-0.35, 0.0, 0.0);
    let mut on_contact = 0;
    for p in surface_points(&set, 0, ca, 3000, 21) {
        let other = set.deformed(1, p).value;
        assert!(other <= 1e-6, "point {p} of a's surface is inside b by {other}");
        // In the interpenetration region a's surface is b's surface too.
        if set.undeformed(1, p).value > 1e-6 {
            on_contact += 1;
            assert!(other.abs() <= 1e-6, "contact surfaces differ at {p}: F_b' = {other}");
            let (fa, fb) = (set.undeformed(0, p).value, set.undeformed(1, p).value);
            assert!((fa - fb).abs() < 1e-6, "contact surface is F_a = F_b: {fa} vs {fb}");
        }
    }
    assert!(on_contact > 100, "the sample must cover the contact region ({on_contact})");
}

#[test]
fn deformed_field_is_c1_at_the_region_borders() {
    let set = pair();
    let law = set.contacts()[0].law;
    // Walk along the axis through b's field levels 0 and −w; check value and slope continuity.
    let cb = DVec3::new(0.35, 0.0, 0.0);
    let level = |x: f64| {
        // Point on the ray from b's centre towards -X where F_b = x.
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..200 {
            let m = 0.5 * (lo + hi);
            if set.undeformed(1, cb + DVec3::new(-m, 0.2, 0.1)).value > x { lo = m } else { hi = m }
        }
        cb + DVec3::new(-0.5 * (lo + hi), 0.2, 0.1)
    };
    for x in [0.0, -law.width()] {
        let p = level(x);
        let dir = (p - cb).normalize();
        for eps in [1e-6, 1e-7] {
            let (l, r) = (set.deformed(0, p - dir * eps), set.deformed(0, p + dir * eps));
            assert!((l.value - r.value).abs() < 10.0 * eps, "value jump at level {x}");
            assert!(
                (l.gradient - r.gradient).length() < 1e-4,
                "gradient jump {} at level {x}",
                (l.gradient - r.gradient).length()
            );
        }
    }
    // And the law itself is C¹ in x.
    for x in [0.0, -law.width()] {
        let (g0, d0) = law.term(x - 1e-9);
        let (g1, d1) = law.term(x + 1e-9);
        assert!((g0 - g1).abs() < 1e-8 && (d0 - d1).abs() < 1e-6, "law not C1 at {x}: {d0} vs {d1}");
    }
}

#[test]
fn bulge_keeps_the_volume_within_five_percent() {
    let mut set = pair();
    let region = set.objects()[0].bounds().union(set.objects()[1].bounds()).expanded(0.1);
    let n = 72;
    let before = set.volume(0, false, region, n) + set.volume(1, false, region, n);
    // Without any bulge (tiny width) the overlap is simply lost.
    set = {
        let mut s = ObjectSet::new();
        let a = s.add(sphere("a", DVec3::new(-0.35, 0.0, 0.0)));
        let b = s.add(sphere("b", DVec3::new(0.35, 0.0, 0.0)));
        s.add_contact(a, b, ContactLaw::new(1e-4, 0.0).expect("law")).expect("pair");
        s
    };
    let flat = set.volume(0, true, region, n) + set.volume(1, true, region, n);
    let err = set.calibrate_contact(0, 48).expect("calibrates");
    let after = set.volume(0, true, region, n) + set.volume(1, true, region, n);
    let rel = (after - before).abs() / before;
    println!(
        "undeformed sum {before:.5}, no bulge {flat:.5} ({:+.2}%), calibrated w = {:.4}: {after:.5} ({:+.2}%, calibration grid {:+.2}%)",
        100.0 * (flat / before - 1.0),
        set.contacts()[0].law.width(),
        100.0 * (after / before - 1.0),
        100.0 * err
    );
    assert!(flat < before * 0.97, "the test needs a real overlap to compensate");
    assert!(rel < 0.05, "volume changed by {:.2}%", 100.0 * rel);
}

#[test]
fn contact_force_pushes_objects_apart_and_grows_with_penetration() {
    let force_at = |gap: f64| {
        let mut s = ObjectSet::new();
        let a = s.add(sphere("a", DVec3::new(-gap, 0.0, 0.0)));
        let b = s.add(sphere("b", DVec3::new(gap, 0.0, 0.0)));
        s.add_contact(a, b, ContactLaw::new(0.1, 2.0).expect("law")).expect("pair");
        (s.contact_force(0, 48).expect("pair"), s.contact_pressure(0, DVec3::ZERO).expect("pair"))
    };
    let (light, p_light) = force_at(0.42);
    let (hard, p_hard) = force_at(0.3);
    let (none, p_none) = force_at(0.6);
    assert!(light.x < 0.0 && hard.x < light.x, "force on a points to -X and grows: {light} {hard}");
    assert_eq!(none, DVec3::ZERO);
    assert!(p_hard > p_light && p_light > 0.0 && p_none == 0.0);
}

#[test]
fn contact_works_between_polyblob_objects() {
    let mut s = ObjectSet::new();
    let ball = |c: DVec3| {
        let mesh = bumpy(c, &[(DVec3::Y, 0.2)], 3);
        ImplicitObject::new("ball", T)
            .expect("T")
            .with(Arc::new(Polyblob::new(mesh, c, Density::Quartic).expect("valid")))
    };
    let a = s.add(ball(DVec3::new(-0.3, 0.0, 0.0)));
    let b = s.add(ball(DVec3::new(0.3, 0.0, 0.0)));
    s.add_contact(a, b, ContactLaw::new(0.15, 2.0).expect("law")).expect("pair");
    for p in surface_points(&s, 0, DVec3::new(-0.3, 0.0, 0.0), 800, 22) {
        assert!(s.deformed(1, p).value <= 1e-6);
    }
}

#[test]
fn bad_contact_parameters_are_refused() {
    assert!(ContactLaw::new(0.0, 1.0).is_err());
    assert!(ContactLaw::new(f64::NAN, 1.0).is_err());
    assert!(ContactLaw::new(0.1, 2.5).is_err());
    let mut s = ObjectSet::new();
    let a = s.add(sphere("a", DVec3::ZERO));
    let law = ContactLaw::new(0.1, 1.0).expect("law");
    assert!(s.add_contact(a, a, law).is_err());
    assert!(s.add_contact(a, 7, law).is_err());
    assert!(s.contact_force(3, 8).is_err());
}
