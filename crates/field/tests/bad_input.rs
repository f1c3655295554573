//! Every kind of bad input gets a typed error that says what and where — never a panic.

use glam::{DQuat, DVec3};
use vistel_field::{
    BlendCentre, CurveOffset, Density, FieldError, ImplicitObject, ModifiedPolyblob, PointOffset, Polyblob,
    SegmentOffset, Superellipsoid, TriMesh, shapes,
};

fn tet() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    (
        vec![
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.0, -1.0, -1.0),
            DVec3::new(-1.0, 1.0, -1.0),
            DVec3::new(-1.0, -1.0, 1.0),
        ],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    )
}

#[test]
fn empty_meshes_are_refused() {
    let e = TriMesh::new("empty", vec![], vec![]).unwrap_err();
    assert!(matches!(e, FieldError::EmptyMesh { .. }), "{e}");
    assert!(e.to_string().contains("empty"));
}

#[test]
fn open_meshes_name_their_boundary_edges() {
    let (p, mut t) = tet();
    t.pop();
    let e = TriMesh::new("open", p, t).unwrap_err();
    let FieldError::OpenMesh { edges, .. } = &e else { panic!("{e}") };
    assert_eq!(edges.0.len(), 3);
    assert!(e.to_string().contains("1-2"), "{e}");
}

#[test]
fn non_manifold_meshes_are_refused() {
    let (mut p, mut t) = tet();
    // A second tetrahedron sharing edge 0-1 with the first: that edge has four triangles.
    p.push(DVec3::new(3.0, 0.0, 0.0));
    p.push(DVec3::new(3.0, 1.0, 1.0));
    t.extend([[0, 1, 4], [1, 0, 5], [0, 4, 5], [1, 5, 4]]);
    let e = TriMesh::new("bowtie", p, t).unwrap_err();
    assert!(matches!(e, FieldError::NonManifold { .. }), "{e}");
}

#[test]
fn inconsistent_orientation_is_refused() {
    let (p, mut t) = tet();
    t[0] = [0, 2, 1];
    let e = TriMesh::new("flipped", p, t).unwrap_err();
    assert!(matches!(e, FieldError::InconsistentOrientation { .. }), "{e}");
}

#[test]
fn degenerate_triangles_are_named() {
    let p = vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0, DVec3::Y];
    let t = vec![[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]];
    let e = TriMesh::new("flat", p, t).unwrap_err();
    let FieldError::DegenerateTriangles { triangles, .. } = &e else { panic!("{e}") };
    assert_eq!(triangles.0, vec![0]);
}

#[test]
fn nan_and_infinite_coordinates_are_refused() {
    let (mut p, t) = tet();
    p[2].y = f64::NAN;
    let e = TriMesh::new("nan", p.clone(), t.clone()).unwrap_err();
    assert!(matches!(e, FieldError::NonFinite { index: 2, .. }), "{e}");
    p[2].y = f64::INFINITY;
    assert!(TriMesh::new("inf", p, t).is_err());
    let (p, t) = tet();
    let m = TriMesh::new("tet", p, t).expect("valid");
    let e = Polyblob::new(m, DVec3::new(f64::NAN, 0.0, 0.0), Density::Wyvill).unwrap_err();
    assert!(matches!(e, FieldError::NonFinite { what: "centre", .. }), "{e}");
    assert!(PointOffset::new(DVec3::splat(f64::INFINITY), 1.0, Density::Wyvill, Default::default()).is_err());
}

#[test]
fn out_of_range_indices_are_refused() {
    let (p, mut t) = tet();
    t[1] = [0, 9, 1];
    let e = TriMesh::new("idx", p, t).unwrap_err();
    assert!(matches!(e, FieldError::IndexOutOfRange { triangle: 1, vertex: 9, .. }), "{e}");
}

#[test]
fn centre_outside_and_non_star_shaped_volumes_are_refused() {
    let (p, t) = tet();
    let m = TriMesh::new("tet", p, t).expect("valid");
    let e = Polyblob::new(m.clone(), DVec3::new(5.0, 0.0, 0.0), Density::Wyvill).unwrap_err();
    assert!(matches!(e, FieldError::CentreOutside { .. }), "{e}");
    // A star with deep notches: seen from an off-centre point some faces face it.
    let spiky = shapes::radial_mesh("spiky", DVec3::ZERO, 2, |d| 1.0 + 0.9 * (8.0 * d.x).sin().abs()).expect("mesh");
    let e = Polyblob::new(spiky.clone(), DVec3::new(0.6, 0.3, 0.0), Density::Wyvill).unwrap_err();
    let FieldError::NotStarShaped { triangles, .. } = &e else { panic!("{e}") };
    assert!(!triangles.0.is_empty());
    assert!(e.to_string().contains("not star-shaped"), "{e}");
    // The same failure for one of a modified polyblob's centres names that centre.
    let c = [
        BlendCentre { position: DVec3::ZERO, density: Density::Wyvill },
        BlendCentre { position: DVec3::new(0.6, 0.3, 0.0), density: Density::Wyvill },
    ];
    let e = ModifiedPolyblob::new(spiky, &c, 0.5, 0.1).unwrap_err();
    assert!(
        matches!(e, FieldError::NotStarShaped { index: 1, .. } | FieldError::CentreOutside { index: 1, .. }),
        "{e}"
    );
}

#[test]
fn inside_out_meshes_are_refused() {
    let (p, t) = tet();
    let t = t.into_iter().map(|[a, b, c]| [a, c, b]).collect();
    let m = TriMesh::new("inverted", p, t).expect("closed and consistent");
    let e = Polyblob::new(m, DVec3::ZERO, Density::Wyvill).unwrap_err();
    assert!(matches!(e, FieldError::InsideOut { .. }), "{e}");
}

#[test]
fn thresholds_outside_the_open_unit_interval_are_refused() {
    let m = shapes::ellipsoid("e", DVec3::ZERO, DVec3::ONE, 1).expect("mesh");
    let c = [BlendCentre { position: DVec3::ZERO, density: Density::Wyvill }];
    for t in [0.0, 1.0, -0.5, 1.5, f64::NAN] {
        assert!(matches!(ModifiedPolyblob::new(m.clone(), &c, t, 0.1), Err(FieldError::InvalidThreshold(_))), "{t}");
        assert!(ImplicitObject::new("o", t).is_err());
    }
    assert!(ModifiedPolyblob::new(m.clone(), &c, 0.5, -1.0).is_err());
    assert!(ModifiedPolyblob::new(m.clone(), &[], 0.5, 0.1).is_err());
    let same = [c[0], c[0]];
    assert!(ModifiedPolyblob::new(m, &same, 0.5, 0.1).is_err());
}

#[test]
fn bad_analytic_parameters_are_refused() {
    let a = Default::default();
    assert!(PointOffset::new(DVec3::ZERO, 0.0, Density::Wyvill, a).is_err());
    assert!(PointOffset::new(DVec3::ZERO, f64::NAN, Density::Wyvill, a).is_err());
    assert!(SegmentOffset::new(DVec3::ZERO, DVec3::ZERO, 1.0, Density::Wyvill, a).is_err());
    assert!(CurveOffset::new(&[DVec3::ZERO], 4, 0.1, Density::Wyvill, a).is_err());
    assert!(CurveOffset::new(&[DVec3::ZERO, DVec3::ZERO], 4, 0.1, Density::Wyvill, a).is_err());
    assert!(Superellipsoid::new(DVec3::ZERO, DQuat::IDENTITY, DVec3::ONE, (3.0, 1.0), Density::Wyvill, a).is_err());
    assert!(
        Superellipsoid::new(
            DVec3::ZERO,
            DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            DVec3::ONE,
            (1.0, 1.0),
            Density::Wyvill,
            a
        )
        .is_err()
    );
    assert!(
        Superellipsoid::new(DVec3::ZERO, DQuat::IDENTITY, DVec3::new(1.0, -1.0, 1.0), (1.0, 1.0), Density::Wyvill, a)
            .is_err()
    );
}

#[test]
fn evaluation_at_nan_points_does_not_panic() {
    let m = shapes::ellipsoid("e", DVec3::ZERO, DVec3::ONE, 2).expect("mesh");
    let b = Polyblob::new(m.clone(), DVec3::ZERO, Density::Wyvill).expect("valid");
    let nan = DVec3::splat(f64::NAN);
    let _ = vistel_field::Primitive::sample(&b, nan);
    let _ = b.sample_detailed(nan);
    let c = [
        BlendCentre { position: DVec3::ZERO, density: Density::Wyvill },
        BlendCentre { position: DVec3::X * 0.2, density: Density::Quartic },
    ];
    let mp = ModifiedPolyblob::new(m, &c, 0.5, 0.1).expect("valid");
    let _ = mp.sample_detailed(nan);
    let _ = vistel_field::Primitive::attributes(&mp, nan);
    let _ = b.radial_form(4).ratio(nan);
}
