//! The reference polygonizer: watertight, on the exact surface, correct volume; and the
//! posed procedural avatar stays watertight across joint sweeps.

use glam::DVec3;
use std::sync::Arc;
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_field::{Density, ImplicitObject, PointOffset, Polyblob, shapes};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{Grid, check, extract, polygonize, polygonize_body, polygonize_one_grid, sample, sample_where};

#[test]
fn a_sphere_is_watertight_on_the_surface_with_the_right_volume() {
    let o = ImplicitObject::new("ball", 0.5).expect("T").with(Arc::new(
        PointOffset::new(DVec3::new(0.1, -0.2, 0.3), 1.0, Density::Wyvill, Default::default()).expect("valid"),
    ));
    let field = |p: DVec3| o.value(p);
    let (mesh, _) = polygonize(&field, o.bounds(), 0.05);
    let s = check(&mesh);
    assert!(s.is_watertight(), "{s:?}");
    let r = Density::Wyvill.inverse(0.5);
    let exact = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!((s.volume - exact).abs() / exact < 0.01, "volume {} vs {exact}", s.volume);
    for p in &mesh.positions {
        // On the surface to rounding, or within 1e-6 of an edge from a grid point.
        assert!(o.value(*p).abs() < 1e-6, "vertex off the surface by {}", o.value(*p));
    }
}

#[test]
fn a_bumpy_polyblob_and_two_blobs_are_watertight() {
    let mesh = shapes::radial_mesh("b", DVec3::ZERO, 3, |d| 1.0 + 0.3 * d.x * d.x - 0.25 * d.y * d.z).expect("mesh");
    let b = Polyblob::new(mesh, DVec3::ZERO, Density::Quartic).expect("valid");
    let o = ImplicitObject::new("o", 0.5).expect("T").with(Arc::new(b)).with(Arc::new(
        PointOffset::new(DVec3::new(0.9, 0.0, 0.0), 0.8, Density::Wyvill, Default::default()).expect("valid"),
    ));
    for cell in [0.1, 0.037, 0.02] {
        let field = |p: DVec3| o.value(p);
        let (m, _) = polygonize(&field, o.bounds(), cell);
        let s = check(&m);
        assert!(s.is_watertight(), "cell {cell}: {s:?}");
        assert!(s.volume > 0.0);
    }
}

#[test]
fn empty_and_degenerate_inputs_give_empty_meshes() {
    let nothing = |_: DVec3| -1.0;
    let (m, _) = polygonize(&nothing, vistel_field::Aabb::new(DVec3::ZERO, DVec3::ONE), 0.1);
    assert!(m.triangles.is_empty());
    let nan = |_: DVec3| f64::NAN;
    let (m, _) = polygonize(&nan, vistel_field::Aabb::new(DVec3::ZERO, DVec3::ONE), 0.1);
    assert!(m.triangles.is_empty());
    let (m, _) = polygonize(&nothing, vistel_field::Aabb::EMPTY, 0.1);
    assert!(m.triangles.is_empty());
    let (m, _) = polygonize(&nothing, vistel_field::Aabb::new(DVec3::ZERO, DVec3::ONE), f64::NAN);
    assert!(m.triangles.is_empty());
}

#[test]
fn the_posed_avatar_stays_watertight_across_joint_sweeps() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let mut checked = 0;
    let steps = |to: f32, step: f32| (0..=(to / step) as usize).map(move |k| (k as f32 * step).min(to));
    for (bone, motion, angles) in [
        (Bone::LeftLowerArm, Motion::Flexion, steps(150.0, 25.0).collect::<Vec<_>>()),
        (Bone::LeftLowerLeg, Motion::Flexion, steps(140.0, 20.0).collect()),
        (Bone::LeftUpperArm, Motion::Abduction, steps(170.0, 34.0).collect()),
    ] {
        for &a in &angles {
            let mut pose = Pose::rest(glam::Vec3::ZERO);
            pose.set_motion(bone, motion, a).expect("in range");
            let posed = PosedBody::new(&body, &pose).expect("poses");
            for m in polygonize_body(&posed, 0.02) {
                let s = check(&m.mesh);
                assert!(s.is_watertight(), "{} at {} {a}°: {s:?}", m.name, bone.name());
                // The eyes show only their caps outside the sockets (contact): at 2 cm cells
                // they may fall between samples; the body never does.
                if m.name == "body" {
                    assert!(s.triangles > 0 && s.volume > 0.0, "{} is empty", m.name);
                }
                assert_eq!(m.normals.len(), m.mesh.positions.len());
                checked += 1;
            }
        }
    }
    // Elbow 0–150° by 25°, knee 0–140° by 20°, shoulder 0–170° by 34°; three objects each
    // (body, two eyes).
    assert_eq!(checked, (7 + 8 + 6) * 3);
}

#[test]
fn the_posed_avatar_stays_watertight_over_the_cmu_clip() {
    const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
    let clip = vistel_avatar::BvhClip::load(std::path::Path::new(CMU))
        .unwrap_or_else(|e| panic!("{e}: install assimp-testmodels (scripts/ensure-deps.sh)"));
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let rt = vistel_avatar::Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)
        .expect("retargets");
    let mut frames = 0;
    for frame in (0..clip.frame_count()).step_by(50) {
        let pose = rt.pose(&clip, frame).expect("pose");
        let posed = PosedBody::new(&body, &pose).expect("poses");
        for m in polygonize_body(&posed, 0.03) {
            let s = check(&m.mesh);
            assert!(s.is_watertight(), "{} at frame {frame}: {s:?}", m.name);
            if m.name == "body" {
                assert!(s.volume > 0.04, "frame {frame}: body volume {}", s.volume);
            }
        }
        frames += 1;
    }
    assert!(frames > 40, "{frames} frames of the clip checked");
}

mod regions {
    use super::*;
    use std::time::Instant;
    use vistel_avatar::{BakedBody, GridSettings};
    use vistel_polygonize::joints::BLEND_RANGE_DEGREES;
    use vistel_polygonize::{Layout, polygonize_regions, polygonize_regions_posed};

    /// The seated meeting pose with the elbows at `elbow`° and the knees at `knee`°.
    fn seated(elbow: f32, knee: f32) -> Pose {
        let mut pose = Pose::rest(glam::Vec3::ZERO);
        for (b, m, d) in [
            (Bone::LeftUpperLeg, Motion::Flexion, 88.0),
            (Bone::RightUpperLeg, Motion::Flexion, 88.0),
            (Bone::LeftLowerLeg, Motion::Flexion, knee),
            (Bone::RightLowerLeg, Motion::Flexion, knee),
            (Bone::LeftUpperArm, Motion::Abduction, 12.0),
            (Bone::RightUpperArm, Motion::Abduction, 12.0),
            (Bone::LeftUpperArm, Motion::Flexion, 30.0),
            (Bone::RightUpperArm, Motion::Flexion, 20.0),
            (Bone::LeftLowerArm, Motion::Flexion, elbow),
            (Bone::RightLowerArm, Motion::Flexion, elbow),
            (Bone::Head, Motion::Twist, 15.0),
        ] {
            pose.set_motion(b, m, d).expect("range");
        }
        pose
    }

    #[test]
    fn the_region_masks_want_the_points_near_their_regions_and_no_others() {
        // `near_mask` tests each piece only over its bounds; it must answer as `near` does
        // point by point, for the many pieces of a seated body's merged region.
        let body = Body::procedural(BodyParams::default()).expect("builds");
        let cell = 0.02;
        let layout = Layout::new(&body, cell);
        let posed = PosedBody::new(&body, &seated(100.0, 85.0)).expect("poses");
        let item = vistel_polygonize::BatchItem { body: &body, layout: &layout, posed: &posed, avatar: 0 };
        let grids = vistel_polygonize::region_grids(&item);
        let pieces = grids.iter().map(|g| g.region.len()).max().unwrap_or(0);
        assert!(pieces > 10, "the seated body's largest region has {pieces} pieces");
        let mut wanted = 0;
        for g in &grids {
            let mask = g.near_mask();
            assert_eq!(mask.len(), g.grid.point_count());
            let [nx, ny, nz] = g.grid.points;
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        let p = g.grid.position(i, j, k);
                        assert_eq!(mask[(k * ny + j) * nx + i], g.near(p), "grid of object {} at {p}", g.object);
                    }
                }
            }
            wanted += mask.iter().filter(|&&m| m).count();
        }
        let all: usize = grids.iter().map(|g| g.grid.point_count()).sum();
        assert!(wanted > 0 && wanted < all, "{wanted} of {all} points wanted");
        // A grid with no points wants none (and does not panic).
        let empty = vistel_polygonize::RegionGrid {
            object: 0,
            grid: Grid { origin: DVec3::ZERO, cell, points: [0, 4, 4] },
            region: grids[0].region.clone(),
        };
        assert!(empty.near_mask().is_empty());
    }

    #[test]
    fn a_batch_holds_bodies_at_different_levels_of_detail() {
        // Two seated bodies in one batch, one with the 2 cm layout and one with the 4 cm one
        // (a near and a far participant): each comes out as it does alone, gridded at its own
        // layout's cell.
        let body = Body::procedural(BodyParams::default()).expect("builds");
        let (near, far) = (Layout::new(&body, 0.02), Layout::new(&body, 0.04));
        let a = PosedBody::new(&body, &seated(100.0, 85.0)).expect("poses");
        let b = PosedBody::new(&body, &seated(70.0, 90.0)).expect("poses");
        let item = |layout, posed| vistel_polygonize::BatchItem { body: &body, layout, posed, avatar: 0 };
        let cpu = vistel_polygonize::CpuSurfaces;
        let together = vistel_polygonize::polygonize_regions_batch(&[item(&near, &a), item(&far, &b)], &cpu);
        let alone = [polygonize_regions_posed(&body, &near, &a), polygonize_regions_posed(&body, &far, &b)];
        assert_eq!(together.len(), 2);
        for (k, (t, s)) in together.iter().zip(&alone).enumerate() {
            assert_eq!(t.attempts, s.attempts, "body {k}");
            assert_eq!(t.unmatched_loops, 0, "body {k}");
            for (mt, ms) in t.meshes.iter().zip(&s.meshes) {
                assert_eq!(mt.mesh, ms.mesh, "body {k}, {}", mt.name);
                assert_eq!(mt.normals, ms.normals, "body {k}, {}", mt.name);
            }
        }
        // The far body's regions were gridded at 4 cm: far fewer triangles than the near
        // one's, in cells of that size.
        let tris = |p: &vistel_polygonize::Polygonized| p.meshes.iter().map(|m| m.mesh.triangles.len()).sum::<usize>();
        assert!(tris(&together[1]) * 2 < tris(&together[0]), "{} vs {}", tris(&together[1]), tris(&together[0]));
        let far_grids = vistel_polygonize::region_grids(&item(&far, &b));
        assert!(!far_grids.is_empty() && far_grids.iter().all(|g| g.grid.cell == 0.04));
    }

    #[test]
    fn seated_poses_beyond_the_blend_range_close_their_seams_at_once() {
        // Seated: hips at 88°, knees and elbows bent well past the 45° the load-time regions
        // are sized for; the regions grow to the pose, so the seams close at the first try —
        // but for one pose on the baked field, where a zipper folds one edge onto a fourth
        // triangle and the second try (boundaries a third of a cell out) closes it.
        let body = Body::procedural(BodyParams::default()).expect("builds");
        let cell = 0.02;
        let layout = Layout::new(&body, cell);
        let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
        for ((elbow, knee), field) in [(70.0, 85.0), (100.0, 85.0), (130.0, 110.0), (150.0, 140.0)]
            .into_iter()
            .flat_map(|a| [(a, None), (a, Some(&grids))])
        {
            let t = Instant::now();
            let r = polygonize_regions_posed(&body, &layout, &posed(&body, field, &seated(elbow, knee)));
            eprintln!(
                "seated ({}), elbows {elbow}°, knees {knee}°: {} attempts, {} open seams, {} cells, {:.0} ms",
                if field.is_some() { "baked" } else { "exact" },
                r.attempts,
                r.unmatched_loops,
                r.cells,
                t.elapsed().as_secs_f64() * 1e3
            );
            let tries = if field.is_some() && elbow == 70.0 { 2 } else { 1 };
            assert!(
                r.attempts <= tries && r.unmatched_loops == 0,
                "elbows {elbow}°, knees {knee}°: {} attempts",
                r.attempts
            );
            for m in &r.meshes {
                let s = check(&m.mesh);
                assert!(
                    s.boundary_edges == 0 && s.non_manifold_edges == 0 && s.misoriented_edges == 0 && s.volume > 0.0,
                    "{} (elbows {elbow}°, knees {knee}°): {s:?}",
                    m.name
                );
            }
            // Both timers filled (which one is larger depends on the field and the load: no
            // speed is asserted here).
            assert!(r.field_time > std::time::Duration::ZERO && r.extract_time > std::time::Duration::ZERO);
        }
    }

    #[test]
    fn limbs_that_meet_away_from_a_joint_grow_no_web_and_stay_closed() {
        // Standing (blend = "joints", the body file's default): the left forearm across the
        // belly, the hand pressed into the chest; and the left hand raised against the face.
        // Neither blends with what it meets: no joint joins them.
        let mut body = Body::procedural(BodyParams::default()).expect("builds");
        assert_eq!(body.blending, vistel_avatar::Blending::Joints);
        let cell = 0.02;
        let layout = Layout::new(&body, cell);
        let grids = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
        type Moves = [(Bone, Motion, f32); 4];
        let cases: [(&str, Moves); 2] = [
            (
                "forearm across the belly",
                [
                    (Bone::LeftUpperArm, Motion::Twist, 90.0),
                    (Bone::LeftUpperArm, Motion::Abduction, 20.0),
                    (Bone::LeftLowerArm, Motion::Flexion, 120.0),
                    (Bone::RightUpperArm, Motion::Abduction, 0.0),
                ],
            ),
            (
                "hand against the face",
                [
                    (Bone::LeftUpperArm, Motion::Twist, -60.0),
                    (Bone::LeftUpperArm, Motion::Abduction, 70.0),
                    (Bone::LeftUpperArm, Motion::Flexion, 150.0),
                    (Bone::LeftLowerArm, Motion::Flexion, 120.0),
                ],
            ),
        ];
        for (what, moves) in cases {
            let mut pose = Pose::rest(glam::Vec3::ZERO);
            for (b, m, d) in moves {
                pose.set_motion(b, m, d).expect("range");
            }
            body.blending = vistel_avatar::Blending::Joints;
            // The web is the blend graph's; the contacts (which swell the skin where the
            // two press together) are left out of the comparison.
            let mut unlinked = body.clone();
            unlinked.segment_contacts.clear();
            let restricted = posed(&unlinked, None, &pose);
            body.blending = vistel_avatar::Blending::All;
            let plain = posed(&body, None, &pose);
            body.blending = vistel_avatar::Blending::Joints;
            // Around the wrist the plain blend has a web of skin where the arm meets the body:
            // points inside it and outside every neighbourhood; the restricted field is never
            // inside where the plain one is not.
            let hand = restricted.joint_centre(Bone::LeftHand);
            let (mut web, mut inside) = (0, 0);
            for k in 0..60 {
                for j in 0..60 {
                    for i in 0..60 {
                        let f = DVec3::new(i as f64, j as f64, k as f64) / 59.0;
                        let p = hand + (f - 0.5) * 0.3;
                        let (a, b) = (plain.field_value(0, p), restricted.field_value(0, p));
                        assert!(b <= a + 1e-9, "{what}, at {p}: restricted {b} above plain {a}");
                        web += usize::from(a > 0.0 && b < 0.0);
                        inside += usize::from(b > 0.0);
                    }
                }
            }
            eprintln!("{what}: {web} web points, {inside} inside");
            assert!(web > 25 && web * 20 < inside, "{what}: {web} web points, {inside} inside");
            // Polygonized the paper's way (exact and baked), the crease closes like any seam.
            for field in [None, Some(&grids)] {
                let r = polygonize_regions_posed(&body, &layout, &posed(&body, field, &pose));
                let how = format!("{what}, {}", if field.is_some() { "baked" } else { "exact" });
                assert_eq!(assert_closed(&r, &how), 0, "{how}: non-manifold edges");
                // The skin drawn is the restricted surface: along the crease its vertices lie
                // well inside the plain blend's surface.
                let body_mesh = r.meshes.iter().find(|m| m.name == "body").expect("the body");
                let crease = body_mesh.mesh.positions.iter().filter(|&&v| plain.field_value(0, v) > 0.003).count();
                eprintln!("{how}: {crease} crease vertices of {}", body_mesh.mesh.positions.len());
                assert!(crease > 10, "{how}: only {crease} vertices inside the plain blend");
            }
        }
    }

    /// Every mesh of `r` is closed (no open edge, every seam matched) and consistently
    /// oriented; returns its non-manifold edges.
    fn assert_closed(r: &vistel_polygonize::Polygonized, what: &str) -> usize {
        assert_eq!(r.unmatched_loops, 0, "{what}: open seams");
        let mut non_manifold = 0;
        for m in &r.meshes {
            let s = check(&m.mesh);
            assert!(s.boundary_edges == 0 && s.misoriented_edges == 0, "{} at {what}: {s:?}", m.name);
            // No zero-area triangle either (the zipper's flat ones are flipped away).
            assert_eq!(s.degenerate_triangles, 0, "{} at {what}: {s:?}", m.name);
            if m.name == "body" {
                assert!(s.volume > 0.04, "{what}: body volume {}", s.volume);
            }
            non_manifold += s.non_manifold_edges;
        }
        non_manifold
    }

    /// No part of the skin hangs in the air: of every 7th triangle, those whose centroid lies
    /// outside every segment's support make up under 2% of the sampled area. (A strip zipped
    /// between loops that do not belong together once made 13% of CesiumMan's; flat 2 cm
    /// triangles across a crease between two parts make a few tenths of a percent.)
    fn assert_on_the_body(r: &vistel_polygonize::Polygonized, exact: &PosedBody, what: &str) {
        for (oi, m) in r.meshes.iter().enumerate() {
            let (mut all, mut far) = (0.0, 0.0);
            for t in m.mesh.triangles.iter().step_by(7) {
                let [a, b, c] = t.map(|v| m.mesh.positions[v as usize]);
                let area = 0.5 * (b - a).cross(c - a).length();
                all += area;
                if exact.field(oi, (a + b + c) / 3.0).gradient.length_squared() == 0.0 {
                    far += area;
                }
            }
            assert!(far <= 0.02 * all, "{what}, {}: {far:.4} of {all:.4} m² sampled lies off the body", m.name);
        }
    }

    /// `body` in `pose`, its field exact (`grids` none) or looked up in baked grids.
    fn posed(body: &Body, grids: Option<&BakedBody>, pose: &Pose) -> PosedBody {
        match grids {
            Some(g) => PosedBody::with_grids(body, g, pose).expect("poses"),
            None => PosedBody::new(body, pose).expect("poses"),
        }
    }

    /// CesiumMan, from the shared assets beside the repository.
    fn cesium_man() -> Body {
        let path =
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/avatars/CesiumMan.gltf");
        assert!(path.exists(), "{} is missing: the shared assets must sit beside the repository", path.display());
        Body::from_gltf(&path).expect("CesiumMan imports").body
    }

    /// At 1 cm (`vistel mesh`'s cell) the rest pose, bent elbows and knees and a raised arm
    /// close at the first attempt. A band of kept skin between two regions (across the chest,
    /// between the torso's region and the shoulders') pinched to nothing somewhere, so one
    /// retained loop ran along both regions' boundaries and matched neither region's loop:
    /// every pose here but one took a second attempt, the raised arm six. The two regions are
    /// now made one before anything is sampled.
    #[test]
    fn at_one_centimetre_a_band_pinched_between_two_regions_closes_at_the_first_attempt() {
        closes_at_the_first_attempt(
            0.01,
            &[
                (Bone::LeftLowerArm, 0.0),
                (Bone::LeftLowerArm, 45.0),
                (Bone::LeftLowerArm, 150.0),
                (Bone::LeftLowerLeg, 110.0),
                (Bone::LeftUpperArm, 170.0),
            ],
        );
    }

    /// The default body polygonized at `cell` with each of `flexions` (a bone flexed by so
    /// many degrees, the rest at rest): every seam closed at the first attempt, every mesh
    /// watertight.
    fn closes_at_the_first_attempt(cell: f64, flexions: &[(Bone, f32)]) {
        let body = Body::procedural(BodyParams::default()).expect("builds");
        let layout = Layout::new(&body, cell);
        for &(bone, angle) in flexions {
            let mut pose = Pose::rest(glam::Vec3::ZERO);
            pose.set_motion(bone, Motion::Flexion, angle).expect("in range");
            let r = polygonize_regions(&body, &layout, &pose);
            let what = format!("{} {angle}° at {cell} m", bone.name());
            assert_eq!(r.unmatched_loops, 0, "{what}");
            assert_eq!(r.attempts, 1, "{what}: {} attempts", r.attempts);
            for m in &r.meshes {
                assert!(check(&m.mesh).is_watertight(), "{what}, {}", m.name);
            }
        }
    }

    /// At 7.5 mm four of these poses took four attempts each and the rest pose as many:
    /// where two pieces of a region met, their rounded edges left a groove around the limb
    /// within a millimetre or two of the skin; the growth that joins a region's pieces
    /// brought a forearm piece 3 mm from the wrist's box of another region; the wrist box's
    /// side lay along the forearm. Each time `W`'s cut was one loop where the grid surface's
    /// was two. The pieces now reach into each other past their roundings, regions that come
    /// near each other after growing are joined, grazing faces move out and necks in the cut
    /// get a ball.
    #[test]
    fn at_seven_and_a_half_millimetres_grooves_grazes_and_necks_close_at_the_first_attempt() {
        closes_at_the_first_attempt(
            0.0075,
            &[
                (Bone::LeftLowerArm, 0.0),
                (Bone::LeftLowerLeg, 70.0),
                (Bone::LeftLowerLeg, 140.0),
                (Bone::LeftUpperArm, 30.0),
            ],
        );
    }

    /// At 5 mm the elbow at 45° and 90° and the shoulder raised to 120° took three or four
    /// attempts: the kept skin between the forearm's vein box and the wrist's box, a band
    /// two cells wide, lay across one facet of the forearm's `W` (its edges up to 2.7 cm),
    /// whose edges ran from inside one box to inside the other. `W`'s cut missed the band
    /// (one loop), the grid's surface did not (two). The retained faces' long edges near a
    /// boundary are now split before the cut (`vistel_polygonize::split`).
    #[test]
    fn at_five_millimetres_bands_narrower_than_a_facet_close_at_the_first_attempt() {
        closes_at_the_first_attempt(
            0.005,
            &[(Bone::LeftLowerArm, 45.0), (Bone::LeftLowerArm, 90.0), (Bone::LeftUpperArm, 120.0)],
        );
    }

    #[test]
    fn the_paper_polygonization_stays_closed_across_the_full_joint_sweeps_and_the_clip() {
        sweep_and_clip(&Body::procedural(BodyParams::default()).expect("builds"), "procedural");
    }

    #[test]
    fn cesium_man_stays_closed_across_the_full_joint_sweeps_and_the_clip() {
        sweep_and_clip(&cesium_man(), "CesiumMan");
    }

    /// Where a retained loop and the region's loop run along one straight line — CesiumMan's
    /// flat chest cut by a box face — the zipper made triangles without area (at 1 cm every
    /// pose of a ten-pose sweep had some, 125 in all, before the flat ones were flipped into
    /// their neighbours or, where the faces beside them lie on the line too, collapsed). At
    /// 1 cm and 3 cm, at rest and bent, the skin is closed, manifold and free of them; at
    /// 1 cm CesiumMan needs one or two attempts and keeps more than two fifths of its rest
    /// surface as retained faces.
    #[test]
    fn fine_and_coarse_cells_leave_no_zero_area_triangle() {
        let cesium = cesium_man();
        let procedural = Body::procedural(BodyParams::default()).expect("builds");
        let cases: [(&Body, &str, f64, Option<Bone>, f32); 7] = [
            (&cesium, "CesiumMan", 0.01, None, 0.0),
            (&cesium, "CesiumMan", 0.01, Some(Bone::LeftLowerArm), 150.0),
            (&cesium, "CesiumMan", 0.01, Some(Bone::LeftLowerLeg), 140.0),
            (&cesium, "CesiumMan", 0.03, None, 0.0),
            (&cesium, "CesiumMan", 0.03, Some(Bone::LeftLowerArm), 90.0),
            (&procedural, "procedural", 0.01, Some(Bone::LeftUpperArm), 170.0),
            (&procedural, "procedural", 0.01, Some(Bone::LeftLowerLeg), 140.0),
        ];
        for (body, name, cell, bone, degrees) in cases {
            let layout = Layout::new(body, cell);
            let mut pose = Pose::rest(glam::Vec3::ZERO);
            if let Some(b) = bone {
                pose.set_motion(b, Motion::Flexion, degrees).expect("in range");
            }
            let what = format!("{name} at {cell} m, {} {degrees}°", bone.map_or("rest", |b| b.name()));
            let r = polygonize_regions(body, &layout, &pose);
            assert_eq!(assert_closed(&r, &what), 0, "{what}: non-manifold edges");
            if name == "CesiumMan" && cell == 0.01 {
                assert!(r.attempts <= 2, "{what}: {} attempts", r.attempts);
                if bone.is_none() {
                    assert!(r.retained_area_fraction() > 0.4, "{what}: {:.3} retained", r.retained_area_fraction());
                }
            }
        }
    }

    /// The sweeps (elbow 0–150°, knee 0–140°, shoulder abduction 0–170°) and every
    /// 50th frame of the CMU clip, through retained faces, regions and zippers; with the exact
    /// field and with the baked joint grids the app uses.
    fn sweep_and_clip(body: &Body, name: &str) {
        let cell = 0.02;
        let layout = Layout::new(body, cell);
        let grids = BakedBody::bake(body, &GridSettings::default(), &|_, _| {}).expect("bakes");
        const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
        let clip = vistel_avatar::BvhClip::load(std::path::Path::new(CMU))
            .unwrap_or_else(|e| panic!("{e}: install assimp-testmodels (scripts/ensure-deps.sh)"));
        let rt = vistel_avatar::Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)
            .expect("retargets");
        let steps = |to: f32, step: f32| (0..=(to / step) as usize).map(move |k| (k as f32 * step).min(to));
        for field in [None, Some(&grids)] {
            let kind = if field.is_some() { "baked" } else { "exact" };
            let mut poses = 0;
            for (bone, motion, angles) in [
                (Bone::LeftLowerArm, Motion::Flexion, steps(150.0, 25.0).collect::<Vec<_>>()),
                (Bone::LeftLowerLeg, Motion::Flexion, steps(140.0, 20.0).collect()),
                (Bone::LeftUpperArm, Motion::Abduction, steps(170.0, 34.0).collect()),
            ] {
                for a in angles {
                    let mut pose = Pose::rest(glam::Vec3::ZERO);
                    pose.set_motion(bone, motion, a).expect("in range");
                    let what = format!("{name} {kind} {} {a}°", bone.name());
                    let r = polygonize_regions_posed(body, &layout, &posed(body, field, &pose));
                    assert_eq!(assert_closed(&r, &what), 0, "{what}");
                    assert_on_the_body(&r, &posed(body, None, &pose), &what);
                    poses += 1;
                }
            }
            // Every frame closed and manifold (frame 1750, the right arm hanging against the
            // torso, once had a few edges shared by four triangles, from a zipper that started
            // wherever its loop began).
            let mut non_manifold = Vec::new();
            for frame in (0..clip.frame_count()).step_by(50) {
                let pose = rt.pose(&clip, frame).expect("pose");
                let r = polygonize_regions_posed(body, &layout, &posed(body, field, &pose));
                let what = format!("{name} {kind} clip frame {frame}");
                let n = assert_closed(&r, &what);
                assert_on_the_body(&r, &posed(body, None, &pose), &what);
                if n > 0 {
                    non_manifold.push((frame, n));
                }
                poses += 1;
            }
            assert!(poses > 60, "{poses} poses checked");
            assert!(non_manifold.is_empty(), "{name} {kind}: non-manifold edges (frame, edges): {non_manifold:?}");
        }
    }

    #[test]
    fn region_polygonization_is_closed_and_manifold_within_the_blend_range() {
        let body = Body::procedural(BodyParams::default()).expect("builds");
        let t = Instant::now();
        let layout = Layout::new(&body, 0.01);
        eprintln!(
            "layout in {:.0} ms: {} balls, {} regions, {:.1}% of {} triangles retained whole",
            t.elapsed().as_secs_f64() * 1e3,
            layout.pieces.len(),
            layout.regions.len(),
            100.0 * layout.retained_fraction(),
            layout.total_triangles,
        );
        assert!(layout.retained_fraction() > 0.25);
        let lim = BLEND_RANGE_DEGREES;
        for (bone, motion, angles) in [
            (Bone::LeftLowerArm, Motion::Flexion, vec![0.0, lim * 0.5, lim]),
            (Bone::LeftLowerLeg, Motion::Flexion, vec![0.0, lim]),
            (Bone::LeftUpperArm, Motion::Abduction, vec![90.0 - lim, 90.0 + lim]),
            (Bone::Head, Motion::Twist, vec![lim]),
        ] {
            for a in angles {
                let mut pose = Pose::rest(glam::Vec3::ZERO);
                pose.set_motion(bone, motion, a).expect("in range");
                let p = polygonize_regions(&body, &layout, &pose);
                assert_eq!(p.unmatched_loops, 0, "{} {a}°: unmatched seams", bone.name());
                for m in &p.meshes {
                    let s = check(&m.mesh);
                    let bad: Vec<_> = vistel_polygonize::check::non_manifold_edges(&m.mesh)
                        .into_iter()
                        .map(|((a, b), n)| (m.mesh.positions[a as usize], m.mesh.positions[b as usize], n))
                        .collect();
                    assert!(
                        s.boundary_edges == 0
                            && s.non_manifold_edges == 0
                            && s.misoriented_edges == 0
                            && s.degenerate_triangles == 0,
                        "{} at {} {a}°: {s:?} {bad:?}",
                        m.name,
                        bone.name()
                    );
                    assert!(s.volume > 0.0);
                }
            }
        }
    }
}

#[test]
fn masked_sampling_extracts_exactly_the_cells_it_was_asked_for() {
    let o = ImplicitObject::new("ball", 0.5)
        .expect("T")
        .with(Arc::new(PointOffset::new(DVec3::ZERO, 1.0, Density::Wyvill, Default::default()).expect("valid")));
    let field = |p: DVec3| o.value(p);
    let b = o.bounds();
    let cell = 0.04;
    let grid = Grid::covering(b.min, b.max, cell);
    let full = extract(&grid, &sample(&grid, &field), &field);
    // A ball on the surface; points within a cell diagonal of it are sampled.
    let (c, r) = (DVec3::new(Density::Wyvill.inverse(0.5), 0.0, 0.0), 0.15);
    let values = sample_where(&grid, &field, &|p| (p - c).length() < r + 1.75 * cell);
    let evaluated = values.iter().filter(|v| !v.is_nan()).count();
    assert!(evaluated * 4 < values.len(), "most of the grid is skipped ({evaluated} of {})", values.len());
    let part = extract(&grid, &values, &field);
    assert!(!part.triangles.is_empty());
    // Same vertices where both have them (bitwise: same edges, same refinement) ...
    let key = |p: DVec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let known: std::collections::HashSet<_> = full.positions.iter().map(|&p| key(p)).collect();
    assert!(part.positions.iter().all(|&p| known.contains(&key(p))), "a vertex the full grid does not have");
    // ... and every triangle of the full mesh inside the ball is in the part.
    let tri = |m: &vistel_polygonize::TriangleMesh, t: &[u32; 3]| {
        let mut k = t.map(|v| key(m.positions[v as usize]));
        k.sort();
        k
    };
    let have: std::collections::HashSet<_> = part.triangles.iter().map(|t| tri(&part, t)).collect();
    let inside = full.triangles.iter().filter(|t| t.iter().all(|&v| (full.positions[v as usize] - c).length() < r));
    let mut n = 0;
    for t in inside {
        assert!(have.contains(&tri(&full, t)), "a triangle inside the ball is missing");
        n += 1;
    }
    assert!(n > 20, "the ball holds {n} triangles");
}

#[test]
fn the_one_grid_baseline_is_closed_and_holds_the_whole_body() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let mut pose = Pose::rest(glam::Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 60.0).expect("range");
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let cell = 0.03;
    let one = polygonize_one_grid(&posed, cell);
    let s = check(&one.mesh.mesh);
    assert!(s.is_watertight(), "{s:?}");
    assert_eq!(one.mesh.normals.len(), one.mesh.mesh.positions.len());
    assert_eq!(one.mesh.colors.len(), one.mesh.mesh.positions.len());
    assert!(one.mesh.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-9));
    // The objects do not overlap (contact keeps them apart), so the union holds the volume of
    // all of them, polygonized one by one.
    let separate: f64 = polygonize_body(&posed, cell).iter().map(|m| check(&m.mesh).volume).sum();
    assert!((s.volume - separate).abs() / separate < 0.01, "one grid {} vs objects {separate}", s.volume);
    assert!(one.field_time > std::time::Duration::ZERO && one.extract_time > std::time::Duration::ZERO);
}

/// Layers under the skin that lift it by less than a quarter of a cell get no region at that
/// cell (the grid cannot show them); at a fine cell every one that lifts it visibly does.
#[test]
fn layers_too_small_for_the_grid_get_no_region() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let name = |l: usize| body.segments[l].name.clone();
    let coarse = vistel_polygonize::Layout::new(&body, 0.02);
    let skipped: Vec<String> = coarse.coarse_layers.iter().map(|&(l, _)| name(l)).collect();
    assert!(skipped.iter().any(|n| n.starts_with("forearmVein")), "{skipped:?}");
    for &(l, lift) in &coarse.coarse_layers {
        assert!(lift < 0.005 && (body.layer_lift(l) - lift).abs() < 1e-12, "{}: {lift}", name(l));
    }
    // Regions over the layers kept: every layer not skipped has a piece.
    let fine = vistel_polygonize::Layout::new(&body, 0.005);
    for &(l, lift) in &fine.coarse_layers {
        assert!(lift < 0.25 * 0.005, "{} skipped at 5 mm with a lift of {lift}", name(l));
    }
    assert!(!fine.coarse_layers.iter().any(|&(l, _)| name(l).starts_with("forearmVein")));
    for (l, seg) in body.segments.iter().enumerate().filter(|(_, s)| s.layer.is_some()) {
        let kept = !coarse.coarse_layers.iter().any(|&(c, _)| c == l);
        let has_piece = coarse.pieces.iter().any(|p| p.joint.is_none() && p.segments.first() == Some(&l));
        assert_eq!(kept, has_piece, "{}", seg.name);
    }
}

/// `Layout::coverage` accounts for the rest pose's visible skin: without pieces all of it is
/// retained; dropping one piece retains exactly what it alone held; and the retained share
/// of the visible faces agrees with the retained share of the polygonized rest surface (a
/// different count: the mesh's own faces and area).
#[test]
fn each_pieces_coverage_is_what_the_retained_faces_lose_to_it() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = vistel_polygonize::Layout::new(&body, 0.02);
    let all = layout.coverage(&body);
    assert_eq!(all.pieces.len(), layout.pieces.len());
    assert!(all.visible > 1.0 && all.visible < 2.5, "{} m² visible", all.visible);
    assert!(all.retained > 0.0 && all.retained < all.visible);
    for c in &all.pieces {
        assert!(c.alone >= 0.0 && c.alone <= c.area + 1e-12, "{c:?}");
    }
    // A face held by several pieces counts for each: together at least what is lost.
    let held: f64 = all.pieces.iter().map(|c| c.area).sum();
    assert!(held >= all.visible - all.retained - 1e-9);

    let mut bare = layout.clone();
    bare.pieces.clear();
    let none = bare.coverage(&body);
    assert!((none.visible - all.visible).abs() < 1e-12 && (none.retained - none.visible).abs() < 1e-12);

    // The five pieces holding most skin alone, each dropped in turn.
    let mut order: Vec<_> = all.pieces.clone();
    order.sort_by(|a, b| b.alone.total_cmp(&a.alone));
    for c in order.iter().take(5) {
        assert!(c.alone > 0.0, "{c:?}");
        let mut without = layout.clone();
        without.pieces.remove(c.piece);
        let gained = without.coverage(&body).retained - all.retained;
        assert!((gained - c.alone).abs() < 1e-9, "piece {}: {gained} gained, {} alone", c.piece, c.alone);
    }

    let rest = vistel_polygonize::polygonize_regions(&body, &layout, &Pose::rest(glam::Vec3::ZERO));
    let (by_faces, by_mesh) = (all.retained / all.visible, rest.retained_area_fraction());
    assert!((by_faces - by_mesh).abs() < 0.01, "retained {by_faces:.4} of the visible faces, {by_mesh:.4} of the mesh");
}
