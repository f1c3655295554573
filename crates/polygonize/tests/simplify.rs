//! Short-edge collapse for drawing (`simplify`): a seated body keeps its closed surface, its
//! vertices and its volume with far fewer triangles; an open mesh stays as open as it was;
//! bad input comes back untouched.

use glam::{DVec3, DVec4};
use std::collections::HashSet;
use std::sync::Arc;
use vistel_avatar::{BakedBody, Body, BodyParams, GridSettings, Pose, PosedBody};
use vistel_field::{Density, ImplicitObject, PointOffset};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::simplify::{self, DEFAULT_SHARE, TOLERANCE, collapse, collapse_short_edges, for_display};
use vistel_polygonize::{Layout, ShadedMesh, SkinnedMesh, TriangleMesh, check, polygonize, polygonize_regions_posed};

const CELL: f64 = 0.02;

/// The seated meeting pose (hips and knees bent, an elbow flexed, the head turned).
fn seated() -> Pose {
    let mut pose = Pose::rest(glam::Vec3::ZERO);
    for (b, m, d) in [
        (Bone::LeftUpperLeg, Motion::Flexion, 88.0),
        (Bone::RightUpperLeg, Motion::Flexion, 88.0),
        (Bone::LeftLowerLeg, Motion::Flexion, 85.0),
        (Bone::RightLowerLeg, Motion::Flexion, 85.0),
        (Bone::LeftLowerArm, Motion::Flexion, 100.0),
        (Bone::Head, Motion::Twist, 15.0),
    ] {
        pose.set_motion(b, m, d).expect("within range");
    }
    pose
}

fn key(p: DVec3) -> [u64; 3] {
    p.to_array().map(f64::to_bits)
}

/// Each triangle centre's distance from the surface (|F| / |∇F|), sorted.
fn centre_distances(m: &TriangleMesh, posed: &PosedBody) -> Vec<f64> {
    let mut d: Vec<f64> = m
        .triangles
        .iter()
        .map(|t| {
            let c = t.iter().map(|&v| m.positions[v as usize]).sum::<DVec3>() / 3.0;
            let f = posed.field(0, c);
            (f.value / f.gradient.length().max(1e-9)).abs()
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d
}

#[test]
fn a_seated_body_keeps_its_closed_surface_with_far_fewer_triangles() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let posed = PosedBody::with_grids(&body, &grids, &seated()).expect("poses");
    let made = polygonize_regions_posed(&body, &Layout::new(&body, CELL), &posed);
    assert_eq!(made.unmatched_loops, 0, "the seated body closes");
    let shown = for_display(&made.meshes, CELL, DEFAULT_SHARE);
    assert_eq!(shown.len(), made.meshes.len());
    for (before, after) in made.meshes.iter().zip(&shown) {
        let (b, a) = (check(&before.mesh), check(&after.mesh));
        assert!(a.is_watertight(), "{}: {a:?}", after.name);
        assert_eq!((after.normals.len(), after.colors.len()), (a.vertices, a.vertices));
        // Every vertex is one the polygonizer placed on the surface, with its shading.
        let placed: std::collections::HashMap<[u64; 3], (DVec3, DVec4)> = before
            .mesh
            .positions
            .iter()
            .zip(before.normals.iter().zip(&before.colors))
            .map(|(p, (n, c))| (key(*p), (*n, *c)))
            .collect();
        for (p, (n, c)) in after.mesh.positions.iter().zip(after.normals.iter().zip(&after.colors)) {
            assert_eq!(placed.get(&key(*p)), Some(&(*n, *c)), "{}: a vertex not placed by the polygonizer", after.name);
        }
        if before.mesh.triangles.len() < simplify::MIN_TRIANGLES {
            assert_eq!(after.mesh.triangles, before.mesh.triangles, "{}: small objects are drawn as made", after.name);
            continue;
        }
        assert!(
            a.triangles * 2 < b.triangles,
            "{}: {} of {} triangles left: at least half should go",
            after.name,
            a.triangles,
            b.triangles
        );
        assert!((a.volume / b.volume - 1.0).abs() < 0.005, "{}: volume {} → {}", after.name, b.volume, a.volume);
        // The triangles between the vertices stay near the surface.
        let (d0, d1) = (centre_distances(&before.mesh, &posed), centre_distances(&after.mesh, &posed));
        let p99 = |d: &[f64]| d[(d.len() - 1) * 99 / 100];
        let p50 = |d: &[f64]| d[(d.len() - 1) / 2];
        assert!(p50(&d1) < 0.001, "median centre off the surface by {:.2} mm", p50(&d1) * 1e3);
        assert!(p99(&d1) < p99(&d0) + 0.001, "p99 {:.2} mm, polygonized {:.2} mm", p99(&d1) * 1e3, p99(&d0) * 1e3);
    }
    // The skinning baseline's rest mesh, simplified once, keeps its weights per vertex.
    let skin = SkinnedMesh::new(&body, CELL);
    let lean = skin.simplified(CELL, DEFAULT_SHARE);
    let n = lean.positions.len();
    assert!(lean.triangles.len() * 2 < skin.triangles.len(), "{} of {}", lean.triangles.len(), skin.triangles.len());
    assert_eq!([lean.normals.len(), lean.colors.len(), lean.joints.len(), lean.weights.len()], [n; 4]);
    assert!(lean.triangles.iter().flatten().all(|&v| (v as usize) < n));
    let rest: HashSet<[u64; 3]> = skin.positions.iter().map(|p| key(*p)).collect();
    assert!(lean.positions.iter().all(|p| rest.contains(&key(*p))));
}

/// A ball polygonized at a fine cell, as a shaded mesh.
fn ball() -> (ShadedMesh, ImplicitObject) {
    let o = ImplicitObject::new("ball", 0.5)
        .expect("T")
        .with(Arc::new(PointOffset::new(DVec3::ZERO, 0.3, Density::Wyvill, Default::default()).expect("valid")));
    let (mesh, _) = polygonize(&|p| o.value(p), o.bounds(), 0.03);
    let n = mesh.positions.len();
    let normals = mesh.positions.iter().map(|p| p.normalize()).collect();
    (ShadedMesh { name: "ball".into(), mesh, normals, colors: vec![DVec4::ONE; n], cells: 0 }, o)
}

#[test]
fn a_ball_stays_closed_with_its_vertices_on_the_surface() {
    let (m, o) = ball();
    let (out, stats) = collapse_short_edges(&m, DEFAULT_SHARE * 0.03, TOLERANCE * 0.03);
    let s = check(&out.mesh);
    assert!(s.is_watertight(), "{s:?}");
    assert!(stats.collapses > 0 && stats.triangles_after < stats.triangles_before * 4 / 5, "{stats:?}");
    assert_eq!(stats.triangles_after, s.triangles);
    for p in &out.mesh.positions {
        assert!(o.value(*p).abs() < 1e-6, "a vertex off the surface by {}", o.value(*p));
    }
    // Nothing to collapse: the mesh comes back as it was.
    let (same, none) = collapse_short_edges(&m, 1e-9, TOLERANCE * 0.03);
    assert_eq!((none.collapses, &same.mesh.triangles), (0, &m.mesh.triangles));
}

#[test]
fn an_open_mesh_stays_as_open_as_it_was() {
    let (mut m, _) = ball();
    m.mesh.triangles.drain(0..6);
    let before = check(&m.mesh);
    assert!(before.boundary_edges > 0);
    let (out, stats) = collapse_short_edges(&m, DEFAULT_SHARE * 0.03, TOLERANCE * 0.03);
    let after = check(&out.mesh);
    assert!(stats.collapses > 0);
    assert_eq!(after.boundary_edges, before.boundary_edges, "the hole's rim is kept");
    // ... vertex for vertex.
    let rim = |mesh: &TriangleMesh| -> HashSet<[u64; 3]> {
        let mut uses = std::collections::HashMap::<(u32, u32), usize>::new();
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        uses.iter()
            .filter(|(_, n)| **n == 1)
            .flat_map(|((a, b), _)| [*a, *b])
            .map(|v| key(mesh.positions[v as usize]))
            .collect()
    };
    assert_eq!(rim(&out.mesh), rim(&m.mesh));
    assert_eq!((after.non_manifold_edges, after.misoriented_edges, after.degenerate_triangles), (0, 0, 0));
}

#[test]
fn a_closed_tetrahedron_is_left_alone() {
    let p = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z].map(|v| v * 1e-3);
    let t = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let c = collapse(&p, &t, 1.0, 1.0);
    assert_eq!(c.triangles.len(), 4);
    assert_eq!(c.stats.collapses, 0);
}

#[test]
fn bad_input_comes_back_untouched() {
    let (m, _) = ball();
    let p = &m.mesh.positions;
    // Indices past the vertices, limits that are not positive or not numbers.
    let mut broken = m.mesh.triangles.clone();
    broken.push([0, 1, p.len() as u32]);
    for (tris, max, tol) in [
        (&broken, 0.01, 0.001),
        (&m.mesh.triangles, f64::NAN, 0.001),
        (&m.mesh.triangles, -1.0, 0.001),
        (&m.mesh.triangles, 0.01, f64::NAN),
    ] {
        let c = collapse(p, tris, max, tol);
        assert_eq!(&c.triangles, tris);
        assert_eq!(c.kept.len(), p.len());
        assert_eq!(c.stats.collapses, 0);
    }
    // Shading that does not match the vertices; an empty mesh.
    let mut odd = m.clone();
    odd.normals.pop();
    assert_eq!(collapse_short_edges(&odd, 0.01, 0.001).0.mesh.triangles, m.mesh.triangles);
    let empty = collapse(&[], &[], 0.01, 0.001);
    assert!(empty.triangles.is_empty() && empty.kept.is_empty());
}

#[test]
fn the_drawn_surface_of_a_ball_is_closed_on_the_surface_with_fewer_triangles() {
    use vistel_polygonize::{Grid, extract_cubes_refined, extract_refined, ratio_form, sample};
    let o = ImplicitObject::new("ball", 0.5)
        .expect("T")
        .with(Arc::new(PointOffset::new(DVec3::ZERO, 0.3, Density::Wyvill, Default::default()).expect("valid")));
    let b = o.bounds();
    let grid = Grid::covering(b.min, b.max, 0.03);
    let value = |p: DVec3| o.value(p);
    let values = sample(&grid, &value);
    let field = |p: DVec3| {
        let s = o.sample(p);
        (s.value, s.gradient)
    };
    let straighten = ratio_form(Density::Wyvill, 0.5);
    let full = extract_refined(&grid, &values, &field, &value, &straighten);
    // Marching cubes against the reference's marching tetrahedra: half the triangles or
    // fewer, the same volume to about a percent on a ball five cells in radius (its chords
    // are longer: 0.96% less).
    let lean = extract_cubes_refined(&grid, &values, (&field, &value), &straighten);
    let (a, b) = (check(&full), check(&lean));
    assert!(b.is_watertight(), "{b:?}");
    assert!(b.triangles * 2 < a.triangles, "{} of {} triangles", b.triangles, a.triangles);
    assert!((b.volume / a.volume - 1.0).abs() < 0.0125, "volume {} → {}", a.volume, b.volume);
    for p in &lean.positions {
        assert!(o.value(*p).abs() < 1e-6, "a vertex off the surface by {}", o.value(*p));
    }
    // Each vertex is one the full extraction refined (the same edge), to within a tenth of a
    // micrometre: the surfaces made to be drawn stop at 10 µm steps, the reference at 1 µm,
    // and both land far closer to the surface than their last step (0.02 µm apart here).
    let mut near: std::collections::HashMap<[i64; 3], Vec<DVec3>> = Default::default();
    let cell = |p: DVec3| (p / 1e-3).floor().as_i64vec3().to_array();
    for &p in &full.positions {
        near.entry(cell(p)).or_default().push(p);
    }
    let offset = |p: DVec3| {
        let c = cell(p);
        let mut best = f64::INFINITY;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    for q in near.get(&[c[0] + dx, c[1] + dy, c[2] + dz]).into_iter().flatten() {
                        best = best.min(p.distance(*q));
                    }
                }
            }
        }
        best
    };
    let worst = lean.positions.iter().map(|&p| offset(p)).fold(0.0, f64::max);
    assert!(worst < 1e-7, "a vertex {worst} m from the full extraction's");
}

#[test]
fn the_retained_faces_drawn_come_from_each_segments_collapsed_shape() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, CELL);
    assert_eq!(layout.display_share, DEFAULT_SHARE);
    let (mut before, mut after) = (0, 0);
    for r in &layout.retained {
        let seg = &body.segments[r.segment];
        let Some(d) = &r.display else {
            assert!(seg.layer.is_some(), "{} has faces but no display shape", seg.name);
            continue;
        };
        let w = seg.primitive.shape();
        // Every vertex kept is one of W's, where W has it.
        assert_eq!(d.positions.len(), d.of_w.len());
        for (p, &v) in d.positions.iter().zip(&d.of_w) {
            assert_eq!(key(*p), key(w.positions()[v as usize]), "{}", seg.name);
        }
        let mesh = TriangleMesh { positions: d.positions.clone(), triangles: d.triangles.clone() };
        let s = check(&mesh);
        assert!(s.is_watertight(), "{}: {s:?}", seg.name);
        before += w.triangles().len();
        after += d.triangles.len();
    }
    assert!(after * 10 < before * 9, "the shapes kept {after} of {before} triangles");

    // The collapsed surfaces cut their retained faces from those shapes; the reference
    // surfaces from W itself. Both close the seated body.
    let posed = PosedBody::new(&body, &seated()).expect("poses");
    let item = vistel_polygonize::BatchItem { body: &body, layout: &layout, posed: &posed, avatar: 0 };
    let cut = |s: &dyn vistel_polygonize::RegionSurfaces| {
        let r = vistel_polygonize::polygonize_regions_batch(&[item], s).remove(0);
        assert_eq!(r.unmatched_loops, 0);
        assert!(r.meshes.iter().all(|m| check(&m.mesh).is_watertight()));
        r.retained_triangles
    };
    let (full, drawn) =
        (cut(&vistel_polygonize::CpuSurfaces), cut(&vistel_polygonize::DrawnSurfaces { share: DEFAULT_SHARE }));
    assert!(drawn * 10 < full * 9, "{drawn} retained triangles drawn, {full} in W");
    // Another share than the layout's: W's own faces.
    let other = cut(&vistel_polygonize::DrawnSurfaces { share: 0.3 });
    assert_eq!(other, full);
    // A layout without display shapes (share 0) keeps W's faces as well.
    let plain = layout.clone().with_display_share(&body, 0.0);
    let plain_triangles: usize =
        plain.retained.iter().filter_map(|r| r.display.as_ref()).map(|d| d.triangles.len()).sum();
    assert_eq!(plain_triangles, before);
}

#[test]
fn skins_shaded_after_their_display_collapse_equal_the_collapse_of_shaded_skins() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let layout = Layout::new(&body, CELL);
    let mut raised = seated();
    raised.set_motion(Bone::RightUpperArm, Motion::Abduction, 60.0).expect("within range");
    let posed: Vec<PosedBody> =
        [seated(), raised].iter().map(|p| PosedBody::with_grids(&body, &grids, p).expect("poses")).collect();
    let items: Vec<vistel_polygonize::BatchItem> = posed
        .iter()
        .map(|p| vistel_polygonize::BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 })
        .collect();
    let surfaces = vistel_polygonize::DrawnSurfaces { share: DEFAULT_SHARE };
    let shaded = vistel_polygonize::polygonize_regions_batch(&items, &surfaces);
    let deferred = vistel_polygonize::polygonize_regions_batch_for_display(&items, &surfaces, DEFAULT_SHARE);
    assert_eq!(deferred.len(), 2);
    let bits = |v: &[DVec3]| v.iter().map(|p| key(*p)).collect::<Vec<_>>();
    let colour_bits = |v: &[DVec4]| v.iter().map(|c| c.to_array().map(f64::to_bits)).collect::<Vec<_>>();
    for (s, d) in shaded.iter().zip(&deferred) {
        assert_eq!(s.unmatched_loops, d.unmatched_loops);
        assert_eq!(s.attempts, d.attempts);
        assert!(d.display_time > std::time::Duration::ZERO);
        let shown = for_display(&s.meshes, CELL, DEFAULT_SHARE);
        assert_eq!(shown.len(), d.meshes.len());
        for (a, b) in shown.iter().zip(&d.meshes) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.mesh.triangles, b.mesh.triangles, "{}", a.name);
            assert_eq!(bits(&a.mesh.positions), bits(&b.mesh.positions), "{}", a.name);
            assert_eq!(bits(&a.normals), bits(&b.normals), "{}: normals", a.name);
            assert_eq!(colour_bits(&a.colors), colour_bits(&b.colors), "{}: colours", a.name);
            // Every vertex is shaded: every normal is a unit vector (the retained faces' to f32).
            let odd: Vec<f64> = b.normals.iter().map(|n| n.length()).filter(|l| (l - 1.0).abs() >= 1e-6).collect();
            assert!(
                odd.is_empty(),
                "{}: {} of {} normals not unit, {:?}",
                a.name,
                odd.len(),
                b.normals.len(),
                &odd[..odd.len().min(5)]
            );
        }
    }
}

#[test]
fn the_naive_grid_shaded_after_its_display_collapse_equals_the_collapse_of_the_shaded_grid() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let posed = PosedBody::new(&body, &seated()).expect("poses");
    let shaded = vistel_polygonize::polygonize_one_grid_with(&posed, CELL, true);
    let shown = for_display(std::slice::from_ref(&shaded.mesh), CELL, DEFAULT_SHARE).remove(0);
    let deferred = vistel_polygonize::polygonize_one_grid_for_display(&posed, CELL, DEFAULT_SHARE);
    let d = &deferred.mesh;
    assert!(d.mesh.triangles.len() * 10 < shaded.mesh.mesh.triangles.len() * 9, "the collapse removed little");
    assert_eq!(shown.mesh.triangles, d.mesh.triangles);
    let bits = |v: &[DVec3]| v.iter().map(|p| key(*p)).collect::<Vec<_>>();
    assert_eq!(bits(&shown.mesh.positions), bits(&d.mesh.positions));
    assert_eq!(bits(&shown.normals), bits(&d.normals));
    let colour_bits = |v: &[DVec4]| v.iter().map(|c| c.to_array().map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(colour_bits(&shown.colors), colour_bits(&d.colors));
    assert!(deferred.display_time > std::time::Duration::ZERO && shaded.display_time.is_zero());
}
