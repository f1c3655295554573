//! Baked joint grids against the exact field they were baked from.

use glam::{DVec3, DVec4, Vec3};
use std::sync::Mutex;
use vistel_avatar::{AvatarError, BakedBody, Body, BodyParams, BoxRole, GridSettings, GridTexel, Pose, PosedBody};
use vistel_field::Primitive;
use vistel_humanoid::{Bone, Motion};

fn body() -> Body {
    Body::procedural(BodyParams::default()).expect("the procedural body builds")
}

fn bake(body: &Body) -> BakedBody {
    BakedBody::bake(body, &GridSettings::default(), &|_, _| {}).expect("the default grids bake")
}

/// A deterministic low-discrepancy sequence in [0, 1).
fn halton(i: usize, base: usize) -> f64 {
    let (mut f, mut r, mut i) = (1.0, 0.0, i);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

#[test]
fn every_joint_and_contact_has_its_boxes_and_the_default_fits_the_budget() {
    let body = body();
    let baked = bake(&body);
    let rest = body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &[]);
    for j in &body.joints {
        let centre = DVec3::from(Vec3::from(rest[j.bone.index()].translation));
        for (segment, role) in [(j.parent, BoxRole::JointParent(j.bone)), (j.child, BoxRole::JointChild(j.bone))] {
            let b = baked
                .boxes
                .iter()
                .find(|b| b.segment == segment && b.roles.contains(&role))
                .unwrap_or_else(|| panic!("{} has no {role:?} box", body.segments[segment].name));
            assert!(b.bounds.contains(centre), "{role:?} box of {} misses the joint", body.segments[segment].name);
            // A box is part of its segment's support, not all of it for a limb's far end.
            let support = body.segments[segment].primitive.bounds();
            assert!(support.expanded(1e-9).contains(b.bounds.min) && support.expanded(1e-9).contains(b.bounds.max));
        }
    }
    for &(a, b) in &body.contacts {
        let touches = |o: usize| {
            body.objects[o].segments.iter().any(|s| {
                baked.boxes.iter().any(|x| x.segment == *s && x.roles.iter().any(|r| matches!(r, BoxRole::Contact(_))))
            })
        };
        assert!(touches(a) && touches(b), "contact {}–{} has no boxes", body.objects[a].name, body.objects[b].name);
    }
    let planned: usize = baked.boxes.iter().map(|b| b.bytes()).sum();
    assert_eq!(planned, baked.bytes());
    assert!(baked.bytes() <= vistel_avatar::bake::DEFAULT_GRID_BUDGET, "{} bytes", baked.bytes());
    // The boxes hold far less than the whole body's supports would.
    let whole: f64 = body.segments.iter().map(|s| s.primitive.bounds().volume()).sum();
    let boxed: f64 = baked.boxes.iter().map(|b| b.bounds.volume()).sum();
    eprintln!(
        "{} boxes, {} bytes, {:.0} ms; boxed volume {:.1}% of the supports'",
        baked.boxes.len(),
        baked.bytes(),
        baked.bake_time.as_secs_f64() * 1e3,
        100.0 * boxed / whole
    );
}

#[test]
fn baked_lookups_match_the_exact_field_inside_every_box() {
    let body = body();
    let baked = bake(&body);
    let (mut errors, mut turned, mut steep) = (Vec::new(), 0, 0);
    for b in &baked.boxes {
        let exact = &body.segments[b.segment].primitive;
        let grid = &baked.segments[b.segment];
        let layer = body.segments[b.segment].layer.is_some();
        for i in 1..200 {
            let u = DVec3::new(halton(i, 2), halton(i, 3), halton(i, 5));
            let p = b.bounds.min + u * b.bounds.size();
            let (e, g) = (exact.sample(p), grid.sample(p));
            if layer {
                // Its surface is checked in metres by the surface-error test: a few
                // millimetres across, its field is too steep for value errors to mean much.
                continue;
            }
            errors.push((e.value - g.value).abs());
            if e.gradient.length() > 2.0 {
                steep += 1;
                // Across the creases of a polyblob's radial function (W's edges) the
                // gradient turns within a cell; the interpolated one is the average there.
                if e.gradient.normalize().dot(g.gradient.normalize()) < 0.9 {
                    turned += 1;
                }
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let n = errors.len();
    let mean = errors.iter().sum::<f64>() / n as f64;
    let (p99, max) = (errors[n * 99 / 100], errors[n - 1]);
    eprintln!(
        "value error over {n} points: mean {mean:.5}, p99 {p99:.4}, max {max:.4}; gradients turned by > 25°: {turned} of {steep}"
    );
    assert!(mean < 5e-3 && p99 < 0.05 && max < 0.12, "mean {mean} p99 {p99} max {max}");
    assert!(turned * 50 < steep, "{turned} of {steep} gradients turned");
    assert_eq!(baked.fallbacks(), 0, "points inside boxes were evaluated exactly");
}

#[test]
fn the_baked_surface_lies_within_a_millimetre_of_the_exact_one() {
    // W is where the isolated primitive's field equals T: the baked field's distance from
    // T there, over the gradient, is how far the baked surface is from the exact one.
    let body = body();
    let baked = bake(&body);
    let e = baked.surface_error(&body);
    eprintln!(
        "baked surface vs exact over {} vertices: mean {:.3} mm, p99 {:.3} mm, max {:.3} mm",
        e.vertices,
        e.mean * 1e3,
        e.p99 * 1e3,
        e.max * 1e3
    );
    assert!(e.vertices > 5000, "{} vertices in boxes", e.vertices);
    assert!(e.mean < 1e-3 && e.p99 < 4e-3 && e.max < 1e-2, "{e:?}");
}

#[test]
fn a_child_grid_follows_its_bone_when_the_joint_turns() {
    let body = body();
    let baked = bake(&body);
    let mut pose = Pose::rest(Vec3::new(0.0, 1.0, 0.0));
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 120.0).expect("in range");
    pose.set_motion(Bone::LeftUpperLeg, Motion::Flexion, 90.0).expect("in range");
    let exact = PosedBody::new(&body, &pose).expect("poses");
    let looked_up = PosedBody::with_grids(&body, &baked, &pose).expect("poses");
    let layer_boxes: Vec<vistel_field::Aabb> = body
        .segments
        .iter()
        .enumerate()
        .filter(|(_, s)| s.layer.is_some())
        .map(|(i, s)| {
            let (r, t) = exact.skinning(s.bone.index()).expect("bone");
            vistel_field::Stretched::new(s.primitive.clone(), exact.scaling(i)).bounds().transformed(r, t)
        })
        .collect();
    for bone in [Bone::LeftLowerArm, Bone::LeftUpperLeg] {
        let (r, t) = exact.skinning(bone.index()).expect("bone");
        let rest = body.skeleton.forward_kinematics(Vec3::ZERO, glam::Quat::IDENTITY, &[]);
        let centre = r * DVec3::from(Vec3::from(rest[bone.index()].translation)) + t;
        let mut errors = Vec::new();
        for i in 1..400 {
            let u = DVec3::new(halton(i, 2), halton(i, 3), halton(i, 5)) * 2.0 - DVec3::ONE;
            let p = centre + u * 0.08;
            // Away from the primitives under the skin (steep, millimetres across: their
            // surfaces are checked in metres by the surface-error test), in field units.
            if layer_boxes.iter().any(|b| b.contains(p)) {
                continue;
            }
            for o in 0..body.objects.len() {
                errors.push((exact.field(o, p).value - looked_up.field(o, p).value).abs());
            }
        }
        errors.sort_by(f64::total_cmp);
        let n = errors.len();
        let mean = errors.iter().sum::<f64>() / n as f64;
        let (p99, max) = (errors[n * 99 / 100], errors[n - 1]);
        eprintln!("{}: field error around the bent joint: mean {mean:.5}, p99 {p99:.4}, max {max:.4}", bone.name());
        assert!(n > 300, "{n} points away from the layers");
        assert!(mean < 6e-3 && p99 < 0.07 && max < 0.15, "{}: mean {mean} p99 {p99} max {max}", bone.name());
    }
    assert_eq!(baked.fallbacks(), 0, "the bent joints stayed inside their boxes");
}

#[test]
fn points_outside_every_box_are_evaluated_exactly_and_counted() {
    let body = body();
    // Segments baked only where they meet others (by default most are baked whole).
    let settings = GridSettings { whole_share: 2.0, ..Default::default() };
    let baked = BakedBody::bake(&body, &settings, &|_, _| {}).expect("bakes");
    // A vertex of some W that no box of its segment holds.
    let (si, p) = body
        .segments
        .iter()
        .enumerate()
        .find_map(|(si, s)| {
            s.primitive
                .shape()
                .positions()
                .iter()
                .find(|&&w| baked.segments[si].grids().iter().all(|g| g.sample(w).is_none()))
                .map(|&w| (si, w * 0.999 + s.primitive.centre_positions().next().unwrap_or(w) * 0.001))
        })
        .expect("some skin lies outside the boxes");
    baked.reset_fallbacks();
    let got = baked.segments[si].sample(p);
    assert_eq!(got, body.segments[si].primitive.sample(p));
    assert_eq!(baked.fallbacks(), 1);
    // Outside the support nothing is evaluated at all.
    assert_eq!(baked.segments[si].sample(DVec3::splat(1e3)).value, 0.0);
    assert_eq!(baked.fallbacks(), 1);
    baked.reset_fallbacks();
    assert_eq!(baked.fallbacks(), 0);
    // By default every skin segment of this body is baked whole: no vertex of any `W` lies
    // outside its grids.
    let whole = bake(&body);
    for (si, s) in body.segments.iter().enumerate().filter(|(_, s)| s.layer.is_none()) {
        let outside = s
            .primitive
            .shape()
            .positions()
            .iter()
            .filter(|&&w| whole.segments[si].grids().iter().all(|g| g.sample(w).is_none()))
            .count();
        assert_eq!(outside, 0, "{}: {outside} vertices outside its grids", s.name);
    }
    assert!(
        whole.bytes() > baked.bytes() && whole.bytes() < baked.bytes() * 21 / 20,
        "{} vs {}",
        whole.bytes(),
        baked.bytes()
    );
}

#[test]
fn bad_settings_are_refused_before_any_work() {
    let body = body();
    let calls = Mutex::new(0);
    let progress = |_: usize, _: usize| *calls.lock().expect("lock") += 1;
    for cell in [f64::NAN, 0.0, -0.01, 1e-4, 0.5, f64::INFINITY] {
        let e = BakedBody::bake(&body, &GridSettings { cell, ..Default::default() }, &progress).expect_err("refused");
        assert!(matches!(e, AvatarError::GridCell(_)), "{cell}: {e}");
    }
    let e = BakedBody::bake(&body, &GridSettings { budget: 4096, ..Default::default() }, &progress)
        .expect_err("over budget");
    match &e {
        AvatarError::GridBudget { bytes, budget, .. } => assert!(*bytes > *budget && *budget == 4096),
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("coarser cell"), "{e}");
    assert_eq!(*calls.lock().expect("lock"), 0, "progress reported for refused settings");
    // Grids of another body are refused when posing.
    let other = BakedBody {
        boxes: Vec::new(),
        segments: Vec::new(),
        settings: GridSettings::default(),
        bake_time: Default::default(),
    };
    assert!(PosedBody::with_grids(&body, &other, &Pose::rest(Vec3::ZERO)).is_err());
}

#[test]
fn progress_is_reported_for_every_box() {
    let body = body();
    let seen = Mutex::new(Vec::new());
    let baked =
        BakedBody::bake(&body, &GridSettings::default(), &|done, total| seen.lock().expect("lock").push((done, total)))
            .expect("bakes");
    let mut seen = seen.into_inner().expect("lock");
    seen.sort();
    let n = baked.boxes.len();
    assert_eq!(seen, (1..=n).map(|d| (d, n)).collect::<Vec<_>>());
}

#[test]
fn texels_keep_gradient_and_colour() {
    let t = GridTexel::new(0.25, DVec3::new(-3.5, 12.25, 0.001), DVec4::new(0.8, 0.05, 0.3, 1.0));
    assert_eq!(t.value, 0.25);
    let g = t.gradient();
    assert!((g - DVec3::new(-3.5, 12.25, 0.001)).length() < 0.02, "{g}");
    let c = t.linear_color();
    assert!((c - DVec4::new(0.8, 0.05, 0.3, 1.0)).abs().max_element() < 0.01, "{c}");
    // Out-of-range colours clamp, NaN gradients do not panic.
    let t = GridTexel::new(f64::NAN, DVec3::splat(f64::NAN), DVec4::splat(7.0));
    assert_eq!(t.linear_color(), DVec4::ONE);
    assert_eq!(bytemuck::bytes_of(&t).len(), 16);
}

#[test]
fn a_broken_pose_through_the_grids_is_repaired_not_a_panic() {
    let body = body();
    let baked = bake(&body);
    let mut pose = Pose::rest(Vec3::new(f32::NAN, 1.0, 0.0));
    pose.rotations[3] = glam::Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    pose.rotations[7] = glam::Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    pose.root_rotation = glam::Quat::from_xyzw(f32::INFINITY, 0.0, 0.0, 1.0);
    let posed = PosedBody::with_grids(&body, &baked, &pose).expect("repaired");
    assert!(posed.fixed_values() >= 3, "{} values repaired", posed.fixed_values());
    for i in 0..200 {
        let p = DVec3::new(halton(i, 2), halton(i, 3) * 1.8, halton(i, 5)) - DVec3::new(0.5, 0.0, 0.5);
        for o in 0..body.objects.len() {
            let f = posed.field(o, p);
            assert!(f.value.is_finite() && f.gradient.is_finite(), "object {o} at {p}: {f:?}");
        }
    }
}

/// The cheaper paths a frame takes — the field's value alone, a colour mixed from one
/// lookup per primitive, the field and colour of a vertex together — agree with the full
/// sample and with each primitive's own value and colour, exactly and through the grids,
/// around bent joints and out past the skin.
#[test]
fn value_alone_and_mixed_colours_agree_with_the_full_lookups() {
    let body = body();
    let baked = bake(&body);
    let mut pose = Pose::rest(Vec3::new(0.0, 1.0, 0.0));
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 110.0).expect("in range");
    pose.set_motion(Bone::RightUpperLeg, Motion::Flexion, 80.0).expect("in range");
    for posed in [PosedBody::new(&body, &pose), PosedBody::with_grids(&body, &baked, &pose)] {
        let posed = posed.expect("poses");
        let set = posed.objects();
        let mut mixed = 0;
        let centres = [Bone::LeftLowerArm, Bone::RightUpperLeg, Bone::Spine].map(|b| posed.joint_centre(b));
        for i in 1..3000 {
            let u = DVec3::new(halton(i, 2), halton(i, 3), halton(i, 5)) * 2.0 - DVec3::ONE;
            let p = centres[i % 3] + u * 0.15;
            for (o, obj) in set.objects().iter().enumerate() {
                let full = posed.field(o, p).value;
                assert!((posed.field_value(o, p) - full).abs() < 1e-12, "{p}: {} vs {full}", posed.field_value(o, p));
                // The colour as the value-weighted mean of the primitives' own, the first
                // primitive's where none is positive.
                let near: Vec<_> = obj.primitives().iter().filter(|q| q.bounds().contains(p)).collect();
                let weighted: Vec<(f64, DVec4)> =
                    near.iter().map(|q| (q.value(p), q.color(p))).filter(|(v, _)| *v > 0.0).collect();
                let sum: f64 = weighted.iter().map(|(v, _)| v).sum();
                let expected = if sum > 0.0 {
                    mixed += 1;
                    weighted.iter().map(|(v, c)| *c * *v).sum::<DVec4>() / sum
                } else {
                    near.first().map_or(obj.color(p), |q| q.color(p))
                };
                assert!((obj.color(p) - expected).abs().max_element() < 1e-9, "{p}: {} vs {expected}", obj.color(p));
                let (shaded, color) = posed.shade(o, p);
                let sample = posed.field(o, p);
                assert!(
                    (shaded.value - sample.value).abs() < 1e-12 && (shaded.gradient - sample.gradient).length() < 1e-9
                );
                assert!((color - expected).abs().max_element() < 1e-9, "{p}: shaded {color} vs {expected}");
                for q in &near {
                    let (v, c) = q.value_and_color(p, true);
                    assert!(
                        (v - q.value(p)).abs() < 1e-12 && (c.expect("asked") - q.color(p)).abs().max_element() < 1e-9
                    );
                }
            }
        }
        assert!(mixed > 300, "{mixed} points where colours mix");
    }
}

/// A grid's value alone (the lookup that does not list its corners first) is, bit for bit,
/// the value of its full sample and of its value with colour, inside every grid and on its
/// faces (the last node row belongs to the cell before), and nothing outside.
#[test]
fn a_grids_value_alone_is_its_full_samples_value_exactly() {
    let body = body();
    let baked = bake(&body);
    let mut inside = 0;
    for grid in baked.segments.iter().flat_map(|s| s.grids()) {
        let b = grid.bounds();
        for i in 0..400 {
            // Spread over the box grown by a tenth, so some fall outside; every tenth on a
            // corner or face of the box itself (the last node row belongs to the cell before).
            let u = DVec3::new(halton(i, 2), halton(i, 3), halton(i, 5));
            let p = if i % 10 == 0 {
                DVec3::new(if u.x < 0.5 { b.min.x } else { b.max.x }, b.min.y + u.y * b.size().y, b.max.z)
            } else {
                b.min - b.size() * 0.05 + u * b.size() * 1.1
            };
            let (alone, full, with_color) = (grid.value(p), grid.sample(p), grid.value_and_color(p, true));
            if !b.expanded(1e-9).contains(p) {
                assert!(alone.is_none(), "{p} outside {b:?}");
            }
            assert_eq!(alone.map(f64::to_bits), full.map(|s| s.value.to_bits()), "{p}");
            assert_eq!(alone.map(f64::to_bits), with_color.map(|(v, _)| v.to_bits()), "{p}");
            inside += usize::from(alone.is_some());
        }
    }
    assert!(inside > 1000, "only {inside} lookups fell inside a grid");
}
