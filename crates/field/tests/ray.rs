//! Exact ray intersection (paper §4) against dense sampling with bisection on random rays.

mod common;
use common::*;
use glam::DVec3;
use std::sync::Arc;
use vistel_field::{
    BlendCentre, Density, ImplicitObject, ModifiedPolyblob, PointOffset, Polyblob, SegmentOffset, Superellipsoid,
};

/// First root of `F` along the ray by sampling at `n` steps and bisecting.
fn dense_root(o: &ImplicitObject, org: DVec3, d: DVec3, t0: f64, t1: f64, n: usize) -> Option<f64> {
    let step = (t1 - t0) / n as f64;
    let mut a = t0;
    if o.value(org + d * a) >= 0.0 {
        return Some(a);
    }
    for i in 1..=n {
        let b = t0 + step * i as f64;
        if o.value(org + d * b) >= 0.0 {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..80 {
                let m = 0.5 * (lo + hi);
                if o.value(org + d * m) >= 0.0 { hi = m } else { lo = m }
            }
            return Some(hi);
        }
        a = b;
    }
    None
}

fn check_object(o: &ImplicitObject, seed: u64, rays: usize) -> (usize, usize) {
    let mut rng = Rng(seed);
    let b = o.bounds();
    let (c, r) = (b.center(), b.diagonal());
    let (mut hits, mut exact) = (0, 0);
    for _ in 0..rays {
        let org = c + rng.unit() * r;
        let target = c + rng.vec(-0.12, 0.12) * r;
        let d = (target - org).normalize();
        let found = o.intersect_ray(org, d, 0.0, 3.0 * r);
        let dense = dense_root(o, org, d, 0.0, 3.0 * r, 6000);
        match (found, dense) {
            (Some(h), Some(t)) => {
                hits += 1;
                exact += usize::from(h.exact);
                // The exact solver may find a thin first crossing the sampling stepped over;
                // never a later one.
                assert!(h.t <= t + 1e-7 * r, "exact root {} after dense root {t}", h.t);
                if (h.t - t).abs() > 1e-7 * r {
                    assert!(o.value(h.point).abs() < 1e-9, "exact root off the surface: F = {}", o.value(h.point));
                }
                // Normal points outward: against the field gradient, and roughly against the ray.
                assert!(h.normal.dot(o.sample(h.point).gradient) <= 0.0);
            }
            (None, Some(t)) => panic!("exact solver missed a surface found at t = {t}"),
            (Some(h), None) => assert!(o.value(h.point).abs() < 1e-9, "spurious hit: F = {}", o.value(h.point)),
            (None, None) => {}
        }
    }
    (hits, exact)
}

#[test]
fn polyblob_rays_match_dense_bisection() {
    let mesh = bumpy(DVec3::ZERO, &[(DVec3::X, 0.3), (DVec3::new(0.0, 1.0, 1.0), -0.2)], 3);
    let blob = Polyblob::new(mesh, DVec3::new(0.05, 0.0, -0.05), Density::Wyvill).expect("valid");
    let o = ImplicitObject::new("blob", 0.5).expect("T").with(Arc::new(blob));
    let (hits, exact) = check_object(&o, 11, 300);
    assert!(hits > 100, "too few hits: {hits}");
    assert_eq!(hits, exact, "every polyblob hit must come from the exact solver");
}

#[test]
fn modified_polyblob_rays_match_dense_bisection() {
    let mesh = bumpy(DVec3::ZERO, &[(DVec3::X, 0.6)], 3);
    let centres = [
        BlendCentre { position: DVec3::new(-0.4, 0.0, 0.0), density: Density::Wyvill },
        BlendCentre { position: DVec3::new(0.4, 0.05, 0.0), density: Density::shaped(1.5).expect("c") },
        BlendCentre { position: DVec3::new(0.0, 0.3, 0.1), density: Density::Quartic },
    ];
    let m = ModifiedPolyblob::new(mesh, &centres, 0.5, 0.15).expect("valid");
    let o = ImplicitObject::new("mp", 0.5).expect("T").with(Arc::new(m));
    let (hits, exact) = check_object(&o, 12, 200);
    assert!(hits > 60, "too few hits: {hits}");
    assert_eq!(hits, exact);
}

#[test]
fn blended_object_of_polyblobs_and_offsets_is_solved_exactly() {
    let a = Polyblob::new(
        bumpy(DVec3::new(-0.5, 0.0, 0.0), &[(DVec3::Y, 0.2)], 3),
        DVec3::new(-0.5, 0.0, 0.0),
        Density::Wyvill,
    )
    .expect("valid");
    let b = PointOffset::new(DVec3::new(0.6, 0.0, 0.0), 0.9, Density::Quartic, Default::default()).expect("valid");
    let c = SegmentOffset::new(
        DVec3::new(0.0, -0.8, 0.0),
        DVec3::new(0.0, 0.8, 0.3),
        0.4,
        Density::Wyvill,
        Default::default(),
    )
    .expect("valid");
    let o = ImplicitObject::new("blend", 0.5).expect("T").with(Arc::new(a)).with(Arc::new(b)).with(Arc::new(c));
    let (hits, exact) = check_object(&o, 13, 200);
    assert!(hits > 60);
    assert_eq!(hits, exact);
}

#[test]
fn objects_without_polynomial_pieces_fall_back_to_sampling() {
    let s = Superellipsoid::new(
        DVec3::ZERO,
        glam::DQuat::IDENTITY,
        DVec3::new(1.0, 0.6, 0.8),
        (0.5, 1.0),
        Density::Wyvill,
        Default::default(),
    )
    .expect("valid");
    let o = ImplicitObject::new("super", 0.5).expect("T").with(Arc::new(s));
    let (hits, exact) = check_object(&o, 14, 100);
    assert!(hits > 30);
    assert_eq!(exact, 0);
}

#[test]
fn degenerate_rays_are_refused_quietly() {
    let o = ImplicitObject::new("p", 0.5)
        .expect("T")
        .with(Arc::new(PointOffset::new(DVec3::ZERO, 1.0, Density::Wyvill, Default::default()).expect("valid")));
    assert!(o.intersect_ray(DVec3::splat(f64::NAN), DVec3::X, 0.0, 1.0).is_none());
    assert!(o.intersect_ray(DVec3::new(-3.0, 0.0, 0.0), DVec3::ZERO, 0.0, 10.0).is_none());
    assert!(o.intersect_ray(DVec3::new(-3.0, 0.0, 0.0), DVec3::X, 0.0, f64::NAN).is_none());
    let hit = o.intersect_ray(DVec3::new(-3.0, 0.0, 0.0), DVec3::X, 0.0, 10.0).expect("hits the blob");
    let r = Density::Wyvill.inverse(0.5);
    assert!((hit.t - (3.0 - r)).abs() < 1e-12, "t = {}", hit.t);
    let _ = hit.normal;
}

#[test]
fn objects_with_restricted_blending_are_solved_exactly_off_their_creases() {
    // A chain a – b – c bent so that a and c (not partners) overlap away from b.
    let blob = |c: DVec3| {
        Arc::new(Polyblob::new(bumpy(c, &[(DVec3::Y, 0.1)], 3), c, Density::Wyvill).expect("valid"))
            as Arc<dyn vistel_field::Primitive>
    };
    let mut o = ImplicitObject::new("chain", 0.3)
        .expect("T")
        .with(blob(DVec3::new(-0.9, 0.0, 0.0)))
        .with(blob(DVec3::new(0.0, 1.2, 0.0)))
        .with(blob(DVec3::new(-0.2, 0.2, 0.1)));
    o.restrict_blending(&[(0, 1), (1, 2)]).expect("graph");
    let (hits, exact) = check_object(&o, 14, 300);
    assert!(hits > 100, "too few hits: {hits}");
    assert!(exact * 10 >= hits * 8, "only {exact} of {hits} hits exact");
}
