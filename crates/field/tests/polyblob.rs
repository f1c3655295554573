//! Polyblob evaluation: distance ratio, BVH vs brute force, gradient, attributes.

mod common;
use common::*;
use glam::{DVec2, DVec3};
use vistel_field::{Attributes, Density, Polyblob, Primitive, TriMesh, shapes};

fn blob() -> Polyblob {
    let mesh =
        bumpy(DVec3::new(0.1, -0.2, 0.3), &[(DVec3::X, 0.3), (DVec3::new(1.0, 1.0, 0.0), -0.2), (DVec3::Z, 0.15)], 3);
    Polyblob::new(mesh, DVec3::new(0.15, -0.1, 0.25), Density::Wyvill).expect("valid polyblob")
}

#[test]
fn value_is_one_at_the_centre_and_zero_on_and_outside_v() {
    let b = blob();
    assert!((b.value(b.centre()) - 1.0).abs() < 1e-12);
    let mut rng = Rng(1);
    for _ in 0..500 {
        let p = point_on(b.volume(), &mut rng);
        let s = b.sample_detailed(p);
        assert!((s.g - 1.0).abs() < 1e-9, "g on V = {}", s.g);
        assert!(s.value.abs() < 1e-12);
        let outside = b.centre() + (p - b.centre()) * 1.2;
        assert_eq!(b.value(outside), 0.0);
    }
}

#[test]
fn distance_ratio_is_the_length_ratio_along_the_ray() {
    let b = blob();
    let mut rng = Rng(2);
    for _ in 0..500 {
        let q = point_on(b.volume(), &mut rng);
        let k = rng.range(0.01, 0.99);
        let p = b.centre() + (q - b.centre()) * k;
        let s = b.sample_detailed(p);
        assert!((s.g - k).abs() < 1e-9, "g = {} expected {k}", s.g);
        assert!((s.value - Density::Wyvill.value(k)).abs() < 1e-9);
    }
}

#[test]
fn isolated_surface_is_v_scaled_by_the_inverse_density() {
    let b = blob();
    let t = 0.4;
    let k = Density::Wyvill.inverse(t);
    let mut rng = Rng(3);
    for _ in 0..300 {
        let q = point_on(b.volume(), &mut rng);
        let p = b.centre() + (q - b.centre()) * k;
        assert!((b.value(p) - t).abs() < 1e-9);
    }
}

#[test]
fn bvh_and_brute_force_agree() {
    let b = blob();
    let mut rng = Rng(4);
    let bx = b.volume().bounds();
    for _ in 0..3000 {
        let p = bx.min + (bx.max - bx.min) * rng.vec(0.0, 1.0);
        let (fast, slow) = (b.sample_detailed(p), b.sample_brute_force(p));
        assert!((fast.value - slow.value).abs() < 1e-9, "{p}: {} vs {}", fast.value, slow.value);
        assert!((fast.g - slow.g).abs() < 1e-9);
    }
}

#[test]
fn analytic_gradient_matches_finite_differences() {
    let b = blob();
    let mut rng = Rng(5);
    let mut checked = 0;
    for _ in 0..2000 {
        let q = point_on(b.volume(), &mut rng);
        let p = b.centre() + (q - b.centre()) * rng.range(0.2, 0.95);
        let s = b.sample_detailed(p);
        // Stay off defining-polygon boundaries, where the gradient legitimately jumps.
        if s.barycentric.iter().any(|w| *w < 0.02) {
            continue;
        }
        let fd = fd_gradient(|x| b.value(x), p, 1e-7);
        assert!((fd - s.gradient).length() <= 1e-5 * (1.0 + s.gradient.length()), "{p}: {fd} vs {}", s.gradient);
        checked += 1;
    }
    assert!(checked > 500, "too few interior points checked: {checked}");
}

#[test]
fn attributes_interpolate_over_the_defining_polygon() {
    // A tetrahedron with a distinct colour and UV at each vertex.
    let pos = vec![
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, -1.0, -1.0),
        DVec3::new(-1.0, 1.0, -1.0),
        DVec3::new(-1.0, -1.0, 1.0),
    ];
    let tris = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    let attrs: Vec<Attributes> = (0..4)
        .map(|i| Attributes {
            uv: DVec2::new(i as f64, 0.0),
            color: glam::DVec4::new(i as f64, 1.0, 0.0, 1.0),
            ..Default::default()
        })
        .collect();
    let mesh = TriMesh::with_attributes("tet", pos.clone(), tris, attrs).expect("valid tet");
    let b = Polyblob::new(mesh, DVec3::ZERO, Density::Quartic).expect("star-shaped");
    // Halfway to the centroid of face [0,1,2]: P' is that centroid.
    let c = (pos[0] + pos[1] + pos[2]) / 3.0;
    let a = b.attributes(c * 0.5);
    assert!((a.uv.x - 1.0).abs() < 1e-9, "uv {:?}", a.uv);
    assert!((a.color.x - 1.0).abs() < 1e-9);
}

#[test]
fn limb_and_ellipsoid_generators_are_star_shaped() {
    let l = shapes::limb("arm", 0.3, 0.05, 3).expect("limb");
    assert!(l.check_star_shaped(DVec3::new(0.0, 0.15, 0.0), 0).is_ok());
    let e = shapes::ellipsoid("e", DVec3::ONE, DVec3::new(1.0, 2.0, 0.5), 4).expect("ellipsoid");
    let v = e.volume();
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 1.0;
    assert!((v - exact).abs() / exact < 0.015, "volume {v} vs {exact}");
}

#[test]
fn the_direction_table_gives_the_bvh_answer() {
    // Queries from a table's centre start from the table; from any other point they go
    // through the BVH. Both must find a triangle whose cone holds the ray, so the ratio, its
    // gradient (off edges) and the hit point agree with the BVH-only and brute-force queries.
    let mesh =
        bumpy(DVec3::new(0.1, -0.2, 0.3), &[(DVec3::X, 0.35), (DVec3::new(1.0, 1.0, 0.0), -0.25), (DVec3::Z, 0.2)], 4);
    let centres = [DVec3::new(0.15, -0.1, 0.25), DVec3::new(0.05, -0.25, 0.35)];
    let radial = vistel_field::RadialMesh::with_centres(mesh.clone(), &centres);
    assert_eq!(radial.tables().len(), 2);
    let mut rng = Rng(11);
    let bx = mesh.bounds();
    let mut directions: Vec<DVec3> = (0..4000).map(|_| bx.min + (bx.max - bx.min) * rng.vec(-0.2, 1.2)).collect();
    // Along the cube map's axes, face diagonals and corners (its seams), from each centre.
    for c in centres {
        for x in [-1.0, 0.0, 1.0] {
            for y in [-1.0, 0.0, 1.0] {
                for z in [-1.0, 0.0, 1.0] {
                    directions.push(c + DVec3::new(x, y, z) * 0.1);
                }
            }
        }
    }
    let other = DVec3::new(0.12, -0.15, 0.3);
    let mut from_table = 0;
    for &p in &directions {
        assert!(radial.query_table(other, p).is_none(), "no table for {other}");
        for s in centres {
            let hit = radial.query_table(s, p);
            from_table += usize::from(hit.is_some());
            if let Some(hit) = hit {
                assert_eq!(hit, radial.query(s, p));
            }
        }
        for s in centres.into_iter().chain([other]) {
            let (fast, bvh, slow) = (radial.query(s, p), radial.query_bvh(s, p), radial.query_brute_force(s, p));
            for reference in [bvh, slow] {
                assert!((fast.ratio - reference.ratio).abs() <= 1e-12 * (1.0 + reference.ratio), "{s} → {p}");
                let point = |h: vistel_field::RadialHit| {
                    let [a, b, c] = mesh.corners(h.triangle as usize);
                    a * h.barycentric[0] + b * h.barycentric[1] + c * h.barycentric[2]
                };
                assert!((point(fast) - point(reference)).length() < 1e-9, "{s} → {p}");
                if fast.triangle == reference.triangle {
                    assert_eq!(fast.gradient, reference.gradient);
                }
            }
        }
    }
    // The table is what answers (its walk seldom needs the BVH).
    let queries = 2 * directions.len();
    assert!(from_table * 100 >= queries * 99, "{from_table} of {queries} queries answered from the tables");
}
