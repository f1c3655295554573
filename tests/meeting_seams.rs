//! The skins of a 16-person meeting close in the frames that once left seams open: bots on
//! even seats play the CMU clip's upper body (arms that hang and rest against the torso),
//! every seat has its own gestures — the poses `vistel bench` renders.

use vistel::meeting::{PARTICIPANT_CELL, seated_pose, with_upper_body};
use vistel_avatar::{BakedBody, Body, BodyParams, BvhClip, Gestures, GridSettings, PosedBody, Retarget};
use vistel_polygonize::{Layout, check, polygonize_regions_posed};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

/// An `n`-person meeting's seated poses, each seat with its own gestures (the polygonize
/// benchmark's poses).
fn meeting_poses(body: &Body, n: usize) -> Vec<vistel_avatar::Pose> {
    let room = vistel_scene::meeting_room(n);
    room.seats
        .iter()
        .enumerate()
        .map(|(k, seat)| {
            let seated = seated_pose(body, seat, k, &[]).expect("seated");
            Gestures::new(k as u32 + 1).apply(&seated, 1.0 + 0.37 * k as f32)
        })
        .collect()
}

/// The pose at meeting time `t` of the bench's seat 1 of 4, which waves once (as
/// `vistel bench`'s odd seats do), without the clip.
fn waving_seat(body: &Body, t: f32) -> vistel_avatar::Pose {
    let (room, seat) = (vistel_scene::meeting_room(4), 1);
    let mut gestures = Gestures::new(seat as u32 + 1);
    gestures.wave(0.4 * seat as f32);
    gestures.apply(&seated_pose(body, &room.seats[seat], seat, &[]).expect("seated"), t)
}

/// The body, its layout and the 16-person meeting's poses on the default baked grids.
fn sixteen_seated() -> (Body, Layout, Vec<PosedBody>) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let posed = meeting_poses(&body, 16)
        .iter()
        .map(|pose| PosedBody::with_grids(&body, &baked, pose).expect("poses"))
        .collect();
    (body, layout, posed)
}

#[test]
fn arms_resting_against_the_torso_leave_no_seam_open() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let clip = BvhClip::load(std::path::Path::new(CMU))
        .unwrap_or_else(|e| panic!("{e}: install assimp-testmodels (scripts/ensure-deps.sh)"));
    let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y).expect("retargets");
    let room = vistel_scene::meeting_room(16);
    // (seat, frame at 30 Hz): each left one or two seams open when retries stopped early.
    for (k, f) in [(2usize, 0u32), (4, 4), (6, 3), (8, 28), (10, 28)] {
        let base = seated_pose(&body, &room.seats[k], k, &[]).expect("seated");
        let t = f as f32 / 30.0;
        let upper = rt.pose_at_time(&clip, (t + 1.7 * k as f32) % clip.duration()).expect("clip pose");
        let pose = Gestures::new(k as u32 + 1).apply(&with_upper_body(&base, &upper), t);
        let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
        let r = polygonize_regions_posed(&body, &layout, &posed);
        assert_eq!(r.unmatched_loops, 0, "seat {k}, frame {f}: open seams after {} attempts", r.attempts);
        for m in &r.meshes {
            let s = check(&m.mesh);
            assert!(s.boundary_edges == 0 && s.misoriented_edges == 0, "seat {k}, frame {f}, {}: {s:?}", m.name);
        }
    }
}

/// The GPU path on seated poses closes every seam at the first attempt. With segments baked
/// only where they meet others, seated, some grid points fall outside the baked boxes (a
/// bent neck, hands in the lap); the GPU used to read them as outside the segment, and the
/// dents left seams open for three or four more attempts. They are now evaluated again on
/// the CPU and patched before extraction. (By default those segments are baked whole, and
/// nothing is missed; the points in contact between objects are patched either way.)
#[test]
fn the_gpu_path_closes_seated_skins_at_the_first_attempt() {
    use vistel_gpu::field_grid::ResidentGrids;
    use vistel_gpu::polygonize::GpuSurfaces;
    use vistel_polygonize::joints::watertight;
    use vistel_polygonize::{BatchItem, polygonize_regions_batch};
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let partial = GridSettings { whole_share: 2.0, ..Default::default() };
    let baked = BakedBody::bake(&body, &partial, &|_, _| {}).expect("bakes");
    let ctx = vistel_gpu::GpuContext::headless(vistel_gpu::AdapterPreference::Cpu)
        .unwrap_or_else(|e| panic!("{e}: install mesa-vulkan-drivers (scripts/ensure-deps.sh)"));
    let poses = meeting_poses(&body, 4);
    // The four polygonized on the GPU from `grids`, and what the GPU path did.
    let polygonize = |grids: &BakedBody| {
        let resident = ResidentGrids::new(&ctx, &[grids]).expect("uploads");
        let gpu = GpuSurfaces::new(&ctx, &[&body], &resident).expect("pipelines");
        let posed: Vec<PosedBody> =
            poses.iter().map(|pose| PosedBody::with_grids(&body, grids, pose).expect("poses")).collect();
        let items: Vec<BatchItem> =
            posed.iter().map(|p| BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 }).collect();
        (polygonize_regions_batch(&items, &gpu), gpu.stats())
    };
    let (results, stats) = polygonize(&baked);
    assert_eq!(stats.cpu_fallbacks, 0, "{stats:?}");
    assert_eq!(stats.batches, 1, "one batch for all four: {stats:?}");
    assert!(
        stats.misses > 0 && stats.patched > stats.contact_points,
        "these poses reach outside the baked boxes: {stats:?}"
    );
    for (k, r) in results.iter().enumerate() {
        assert_eq!(r.attempts, 1, "seat {k}");
        assert!(watertight(r), "seat {k}: {} open seams", r.unmatched_loops);
    }
    // Baked by default, the same poses miss nothing and close alike.
    let whole = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let (results, stats) = polygonize(&whole);
    // (Only the points in contact between objects, the eyes, are patched then.)
    assert!(stats.misses == 0 && stats.patched == stats.contact_points && stats.batches == 1, "{stats:?}");
    for (k, r) in results.iter().enumerate() {
        assert!(r.attempts == 1 && watertight(r), "seat {k}, baked whole: {} attempts", r.attempts);
    }
}

/// A 16-person meeting's seated, gesturing skins (the polygonize benchmark's poses) all close
/// at the first attempt on the CPU path. Three did not: a region boundary grazing a fold left
/// a 2 cm hole of 20 cut vertices (capped now: it spans under 1.5 cells), and the zipper ran
/// a five-vertex loop all against one vertex of its partner (an edge with four triangles).
#[test]
fn a_sixteen_person_meeting_closes_at_the_first_attempt() {
    use vistel_polygonize::joints::watertight;
    use vistel_polygonize::{BatchItem, CpuSurfaces, polygonize_regions_batch};
    let (body, layout, posed) = sixteen_seated();
    let items: Vec<BatchItem> =
        posed.iter().map(|p| BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 }).collect();
    for (k, r) in polygonize_regions_batch(&items, &CpuSurfaces).iter().enumerate() {
        assert!(
            r.attempts == 1 && watertight(r),
            "seat {k}: {} attempts, {} open seams",
            r.attempts,
            r.unmatched_loops
        );
    }
}

/// The skins as the meeting draws them — each region by marching cubes, its vertices refined
/// (`DrawnSurfaces`), then the zippered skin's short edges collapsed (`for_display`) —
/// close like the reference's on the 16-person meeting's poses, with fewer than half the
/// triangles, the same volume to a percent (0.76–0.80% less: marching cubes' facets are
/// longer than the reference's marching tetrahedra's, so their chords cut further into the
/// convex skin; the collapse takes another 0.07%) and the vertices about as near the surface.
#[test]
fn the_skins_as_drawn_close_alike() {
    use vistel_polygonize::joints::watertight;
    use vistel_polygonize::{BatchItem, CpuSurfaces, DrawnSurfaces, polygonize_regions_batch, simplify};
    let (body, layout, posed) = sixteen_seated();
    let items: Vec<BatchItem> =
        posed.iter().map(|p| BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 }).collect();
    let reference = polygonize_regions_batch(&items, &CpuSurfaces);
    let drawn = polygonize_regions_batch(&items, &DrawnSurfaces { share: simplify::DEFAULT_SHARE });
    let attempts: usize = drawn.iter().map(|r| r.attempts).sum();
    assert!(attempts <= 17, "{attempts} attempts for 16 skins");
    for (k, (r, d)) in reference.iter().zip(&drawn).enumerate() {
        assert!(watertight(d), "seat {k}: {} attempts, {} open seams", d.attempts, d.unmatched_loops);
        let shown = simplify::for_display(&d.meshes, PARTICIPANT_CELL, simplify::DEFAULT_SHARE);
        let (before, after) = (check(&r.meshes[0].mesh), check(&shown[0].mesh));
        assert!(after.is_watertight(), "seat {k}: {after:?}");
        assert!(after.triangles * 2 < before.triangles, "seat {k}: {} of {}", after.triangles, before.triangles);
        assert!(
            (after.volume / before.volume - 1.0).abs() < 0.01,
            "seat {k}: volume {} → {}",
            before.volume,
            after.volume
        );
        // The vertices lie on the surface as the reference's do (the region vertices refined
        // onto it; cut and retained vertices within a fraction of a millimetre).
        let off = |meshes: &[vistel_polygonize::ShadedMesh]| -> (f64, f64) {
            let mut d: Vec<f64> = meshes
                .iter()
                .flat_map(|m| {
                    let obj = posed[k].objects().objects().iter().position(|o| o.name() == m.name).unwrap_or(0);
                    m.mesh.positions.iter().map(move |p| (obj, *p))
                })
                .map(|(obj, p)| {
                    let f = posed[k].field(obj, p);
                    f.value.abs() / f.gradient.length().max(1e-9)
                })
                .collect();
            d.sort_by(f64::total_cmp);
            (d[(d.len() - 1) * 99 / 100], d.last().copied().unwrap_or(0.0))
        };
        let ((p0, w0), (p1, w1)) = (off(&r.meshes), off(&shown));
        // (The reference: p99 about 0.5 mm, the worst 3.9 mm — a retained vertex where the
        // blend starts; the cut vertices are moved onto the surface; drawn: p99 about 0.9 mm,
        // the worst alike.)
        assert!(p1 <= p0 + 5e-4, "seat {k}: p99 {:.2} mm off the surface, the reference's {:.2}", p1 * 1e3, p0 * 1e3);
        assert!(w1 <= w0 + 2e-3, "seat {k}: a vertex {:.2} mm off, the reference's worst {:.2}", w1 * 1e3, w0 * 1e3);
    }
}

/// A waving hand near the lap (the bench's seat 1 of 4, frames 18–27) once left a retained
/// loop of a few vertices where a region's boundary grazed the skin, and the first attempt
/// failed; the graze is now swallowed into the region before sampling, and these frames close
/// at once.
#[test]
fn a_hand_waving_near_the_lap_closes_at_the_first_attempt() {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let layout = Layout::new(&body, PARTICIPANT_CELL);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    for f in [18u32, 19, 20, 25, 26, 27] {
        let pose = waving_seat(&body, f as f32 / 30.0);
        let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
        let r = polygonize_regions_posed(&body, &layout, &posed);
        assert_eq!((r.attempts, r.unmatched_loops), (1, 0), "frame {f}: attempts, open seams");
        assert!(r.meshes.iter().all(|m| check(&m.mesh).is_watertight()), "frame {f}");
    }
}

/// Level of detail: the meeting's skins as drawn at the coarser cells (`vistel::lod::STEPS`)
/// close like the finest, with far fewer triangles and about the same volume.
#[test]
fn the_skins_as_drawn_close_at_every_level_of_detail() {
    use vistel_polygonize::joints::watertight;
    use vistel_polygonize::{BatchItem, DrawnSurfaces, polygonize_regions_batch, simplify};
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let posed: Vec<PosedBody> =
        meeting_poses(&body, 4).iter().map(|p| PosedBody::with_grids(&body, &baked, p).expect("poses")).collect();
    let mut finest: Vec<(usize, f64)> = Vec::new();
    for (level, step) in vistel::lod::STEPS.iter().enumerate() {
        let cell = PARTICIPANT_CELL * step;
        let layout = Layout::new(&body, cell);
        let items: Vec<BatchItem> =
            posed.iter().map(|p| BatchItem { body: &body, layout: &layout, posed: p, avatar: 0 }).collect();
        let drawn = polygonize_regions_batch(&items, &DrawnSurfaces { share: simplify::DEFAULT_SHARE });
        for (k, d) in drawn.iter().enumerate() {
            assert!(
                watertight(d),
                "level {level}, seat {k}: {} attempts, {} open seams",
                d.attempts,
                d.unmatched_loops
            );
            assert!(d.attempts <= 2, "level {level}, seat {k}: {} attempts", d.attempts);
            let shown = simplify::for_display(&d.meshes, cell, simplify::DEFAULT_SHARE);
            let s = check(&shown[0].mesh);
            assert!(s.is_watertight(), "level {level}, seat {k}: {s:?}");
            if level == 0 {
                finest.push((s.triangles, s.volume));
            } else {
                let (t0, v0) = finest[k];
                assert!(
                    s.triangles * 10 < t0 * 8,
                    "level {level}, seat {k}: {} triangles, {t0} at the finest",
                    s.triangles
                );
                // (About −2.3% at 1.5 cells, −5.2% to −5.9% at 2: the facets' chords cut
                // further into the convex skin the longer they are, and marching cubes' facets
                // are longer than marching tetrahedra's, which lost −1.4% and −3.4%.)
                eprintln!(
                    "level {level}, seat {k}: {} triangles ({t0}), volume {:+.2}%",
                    s.triangles,
                    100.0 * (s.volume / v0 - 1.0)
                );
                assert!(
                    (s.volume / v0 - 1.0).abs() < 0.07,
                    "level {level}, seat {k}: volume {} against {v0}",
                    s.volume
                );
            }
        }
    }
}

/// An eye's contact with its socket stays inside the regions when the head turns. The eye's
/// ball grows the head's box at rest, but that box moves with the neck and the eye with the
/// head: with the head turned by a seated participant's gestures, the ball now goes with the
/// eye, where before the box's face cut through the socket and left retained faces of the
/// head's `W` inside the eye's contact, far off the skin. At 5 mm (the waving seat of four,
/// at the start) the seam there took three attempts; now one, with every vertex near the eye
/// on the skin.
#[test]
fn an_eye_socket_stays_in_its_region_when_the_head_turns() {
    use vistel_polygonize::joints::watertight;
    use vistel_polygonize::{BatchItem, DrawnSurfaces, polygonize_regions_batch, simplify};
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let cell = 0.005;
    let layout = Layout::new(&body, cell);
    let baked = BakedBody::bake(&body, &GridSettings::default(), &|_, _| {}).expect("bakes");
    let pose = waving_seat(&body, 0.0);
    let posed = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
    let items = [BatchItem { body: &body, layout: &layout, posed: &posed, avatar: 0 }];
    let r = &polygonize_regions_batch(&items, &DrawnSurfaces { share: simplify::DEFAULT_SHARE })[0];
    assert!(r.attempts == 1 && watertight(r), "{} attempts, {} open seams", r.attempts, r.unmatched_loops);
    let objects = posed.objects().objects();
    let body_object = objects.iter().position(|o| o.name() == "body").expect("the body object");
    let eye = objects.iter().find(|o| o.name() == "eye.L").expect("the left eye").bounds().center();
    let skin = r.meshes.iter().find(|m| m.name == "body").expect("the body's skin");
    let mut near = 0;
    for &p in skin.mesh.positions.iter().filter(|p| p.distance(eye) < 0.03) {
        let f = posed.field(body_object, p);
        let off = f.value.abs() / f.gradient.length().max(1e-9);
        assert!(
            off < 0.002,
            "a vertex {:.1} mm from the eye lies {:.1} mm off the skin",
            p.distance(eye) * 1e3,
            off * 1e3
        );
        near += 1;
    }
    assert!(near > 50, "{near} vertices near the eye");
}
