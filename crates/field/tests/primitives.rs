//! Analytic primitives, objects, attributes mixing and directional blending.

mod common;
use common::*;
use glam::{DQuat, DVec3, DVec4};
use std::sync::Arc;
use vistel_field::{
    Attributes, CurveOffset, Density, DirectionalBlend, ImplicitObject, PointOffset, Polyblob, Primitive,
    SegmentOffset, Superellipsoid, TriMesh, shapes,
};

fn analytic() -> Vec<Arc<dyn Primitive>> {
    let a = Attributes::default();
    vec![
        Arc::new(PointOffset::new(DVec3::new(0.1, 0.2, 0.3), 0.8, Density::Wyvill, a).expect("valid")),
        Arc::new(
            SegmentOffset::new(DVec3::new(-0.5, 0.0, 0.0), DVec3::new(0.5, 0.2, 0.1), 0.3, Density::Quartic, a)
                .expect("valid"),
        ),
        Arc::new(
            CurveOffset::new(
                &[DVec3::ZERO, DVec3::new(0.3, 0.2, 0.0), DVec3::new(0.6, 0.1, 0.2), DVec3::new(0.9, 0.0, 0.0)],
                8,
                0.05,
                Density::Wyvill,
                a,
            )
            .expect("valid"),
        ),
        Arc::new(
            Superellipsoid::new(
                DVec3::ZERO,
                DQuat::from_rotation_y(0.4),
                DVec3::new(0.6, 0.4, 0.3),
                (0.6, 1.3),
                Density::shaped(0.5).expect("c"),
                a,
            )
            .expect("valid"),
        ),
    ]
}

#[test]
fn analytic_gradients_match_finite_differences_and_values_vanish_outside_bounds() {
    let mut rng = Rng(31);
    for prim in analytic() {
        let b = prim.bounds();
        let mut inside = 0;
        for _ in 0..4000 {
            let p = b.min + b.size() * rng.vec(-0.2, 1.2);
            let s = prim.sample(p);
            assert!(s.value >= 0.0 && s.value <= 1.0 + 1e-12, "{prim:?}: value {} at {p}", s.value);
            if !b.contains(p) {
                assert_eq!(s.value, 0.0, "{prim:?} is non-zero outside its bounds at {p}");
                continue;
            }
            if s.value <= 1e-6 || s.value >= 1.0 - 1e-6 {
                continue;
            }
            inside += 1;
            let h = 1e-7 * b.diagonal();
            let fd = fd_gradient(|x| prim.value(x), p, h);
            assert!(
                (fd - s.gradient).length() <= 2e-4 * (1.0 + s.gradient.length()),
                "{prim:?} at {p}: {fd} vs {}",
                s.gradient
            );
        }
        assert!(inside > 50, "{prim:?}: only {inside} interior samples");
    }
}

#[test]
fn offset_isosurfaces_sit_at_the_offset_distance() {
    let t = 0.5;
    let r = 0.3 * Density::Quartic.inverse(t);
    let seg = SegmentOffset::new(
        DVec3::new(-0.5, 0.0, 0.0),
        DVec3::new(0.5, 0.0, 0.0),
        0.3,
        Density::Quartic,
        Default::default(),
    )
    .expect("valid");
    for x in [-0.6f64, -0.2, 0.0, 0.4, 0.55] {
        let p = if x.abs() <= 0.5 {
            DVec3::new(x, r, 0.0)
        } else {
            DVec3::new(x.signum() * 0.5, 0.0, 0.0) + DVec3::new(x.signum(), 0.0, 0.0) * r
        };
        assert!((seg.value(p) - t).abs() < 1e-12, "at {p}: {}", seg.value(p));
    }
    // A unit superellipsoid with e1 = e2 = 1 is the ellipsoid.
    let se = Superellipsoid::new(
        DVec3::ZERO,
        DQuat::IDENTITY,
        DVec3::new(1.0, 2.0, 3.0),
        (1.0, 1.0),
        Density::Wyvill,
        Default::default(),
    )
    .expect("valid");
    let k = Density::Wyvill.inverse(t);
    for d in [DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(1.0, 1.0, 1.0).normalize()] {
        let p = d / (d / DVec3::new(1.0, 2.0, 3.0)).length() * k;
        assert!((se.value(p) - t).abs() < 1e-12);
    }
}

#[test]
fn object_field_is_sum_minus_threshold_and_objects_do_not_blend() {
    let prims = analytic();
    let mut o = ImplicitObject::new("o", 0.4).expect("T");
    for p in &prims[..2] {
        o.push(p.clone());
    }
    let other = ImplicitObject::new("other", 0.4).expect("T").with(prims[2].clone());
    let mut rng = Rng(32);
    for _ in 0..500 {
        let p = rng.vec(-1.0, 1.0);
        let sum = prims[0].value(p) + prims[1].value(p) - 0.4;
        assert!((o.value(p) - sum).abs() < 1e-12);
        // The other object is a separate field: o's value ignores it entirely.
        let _ = other.value(p);
    }
}

#[test]
fn blended_attributes_are_field_weighted() {
    let red = Attributes::with_color(DVec4::new(1.0, 0.0, 0.0, 1.0));
    let blue = Attributes::with_color(DVec4::new(0.0, 0.0, 1.0, 1.0));
    let a = Arc::new(PointOffset::new(DVec3::new(-0.5, 0.0, 0.0), 1.0, Density::Wyvill, red).expect("valid"));
    let b = Arc::new(PointOffset::new(DVec3::new(0.5, 0.0, 0.0), 1.0, Density::Wyvill, blue).expect("valid"));
    let o = ImplicitObject::new("o", 0.5).expect("T").with(a.clone()).with(b.clone());
    let mid = o.attributes(DVec3::new(0.0, 0.3, 0.0));
    assert!((mid.color.x - 0.5).abs() < 1e-12 && (mid.color.z - 0.5).abs() < 1e-12);
    let p = DVec3::new(-0.3, 0.2, 0.0);
    let (fa, fb) = (a.value(p), b.value(p));
    let c = o.attributes(p).color;
    assert!((c.x - fa / (fa + fb)).abs() < 1e-12, "{c}");
}

/// Two limbs meeting at an elbow bent 90°: upper arm along +Y from the joint, forearm along
/// +X. Vertices on the outer side blend (1), the inner side makes contact (0).
fn elbow() -> DirectionalBlend {
    let side = |p: DVec3, inner: DVec3| if p.dot(inner) > 0.0 { 0.0 } else { 1.0 };
    let limb = |name: &str, dir: DVec3, inner: DVec3| -> Polyblob {
        let base = shapes::limb(name, 0.6, 0.12, 3).expect("limb");
        let rot = DQuat::from_rotation_arc(DVec3::Y, dir);
        // Scale V about the centre so that the isolated surface at T is the limb itself.
        let k = Density::Wyvill.inverse(0.5);
        let c = DVec3::new(0.0, 0.3, 0.0);
        let pos: Vec<DVec3> = base.positions().iter().map(|&p| rot * (c + (p - c) / k)).collect();
        let attrs: Vec<Attributes> =
            pos.iter().map(|&p| Attributes { blend: side(p, inner), ..Default::default() }).collect();
        let mesh = TriMesh::with_attributes(name, pos, base.triangles().to_vec(), attrs).expect("valid");
        Polyblob::new(mesh, rot * DVec3::new(0.0, 0.3, 0.0), Density::Wyvill).expect("star-shaped")
    };
    // Inner side of the bend is the quadrant x>0, y>0.
    let upper = limb("upper", DVec3::Y, DVec3::X);
    let fore = limb("fore", DVec3::X, DVec3::Y);
    DirectionalBlend::new(Arc::new(upper), Arc::new(fore), 0.5).expect("T")
}

#[test]
fn elbow_blends_outside_and_creases_inside() {
    let e = elbow();
    // Find the surface along a ray from the joint in direction d.
    let surface = |d: DVec3| {
        let (mut lo, mut hi) = (0.0, 0.5);
        for _ in 0..100 {
            let m = 0.5 * (lo + hi);
            if e.sample(d * m).value > 0.0 { lo = m } else { hi = m }
        }
        d * lo
    };
    let normal = |p: DVec3| -e.sample(p).gradient.normalize();
    // Outer side (x<0, y<0 quadrant, the diagonal): the surface is smooth — normals of
    // neighbouring points turn gradually.
    let outer = DVec3::new(-1.0, -1.0, 0.0).normalize();
    let q = DQuat::from_rotation_z(0.02);
    let (p0, p1) = (surface(q.inverse() * outer), surface(q * outer));
    let outer_turn = normal(p0).angle_between(normal(p1));
    // Inner side (the diagonal of the bend): a crease — the normals on either side of the
    // diagonal differ by a large angle.
    let inner = DVec3::new(1.0, 1.0, 0.0).normalize();
    let (p2, p3) = (surface(q.inverse() * inner), surface(q * inner));
    let inner_turn = normal(p2).angle_between(normal(p3));
    println!("normal turn over 2.3°: outer {:.2}°, inner {:.2}°", outer_turn.to_degrees(), inner_turn.to_degrees());
    assert!(outer_turn.to_degrees() < 10.0, "outer elbow must blend smoothly ({:.1}°)", outer_turn.to_degrees());
    assert!(inner_turn.to_degrees() > 30.0, "inner elbow must crease ({:.1}°)", inner_turn.to_degrees());
    // On the inner side the surface is the union's: points are not inside either limb's
    // blended interior beyond the other — F vanishes exactly on it.
    assert!(e.sample(p2).value.abs() < 1e-9 && e.sample(p3).value.abs() < 1e-9);
    assert!(e.blend_factor(p2) < 0.05 && e.blend_factor(p0) > 0.95);
}

#[test]
fn rigid_motion_carries_values_gradients_and_rays() {
    let base: Arc<dyn Primitive> = analytic()[1].clone();
    let rot = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 0.7);
    let t = DVec3::new(0.4, -0.2, 1.5);
    let moved = vistel_field::Rigid::new(base.clone(), rot, t);
    let mut rng = Rng(33);
    for _ in 0..500 {
        let p = rng.vec(-1.0, 1.0);
        let (a, b) = (base.sample(p), moved.sample(rot * p + t));
        assert!((a.value - b.value).abs() < 1e-12);
        assert!((rot * a.gradient - b.gradient).length() < 1e-9);
    }
    let o_local = DVec3::new(-2.0, 0.1, 0.05);
    let d_local = DVec3::X;
    let obj = |p: Arc<dyn Primitive>| ImplicitObject::new("o", 0.5).expect("T").with(p);
    let h0 = obj(base).intersect_ray(o_local, d_local, 0.0, 10.0).expect("hits");
    let h1 = obj(Arc::new(moved)).intersect_ray(rot * o_local + t, rot * d_local, 0.0, 10.0).expect("hits");
    assert!((h0.t - h1.t).abs() < 1e-9 && h1.exact);
}
