//! The hybrid model (paper Fig. 10): FFD torso, joint-local right elbow, implicit left elbow,
//! on one skinned mesh.

use glam::{DVec3, Quat, Vec3};
use vistel_avatar::{Body, BodyParams, Pose, PosedBody};
use vistel_humanoid::{Bone, Motion};
use vistel_polygonize::{Hybrid, SkinnedMesh, bone_transforms, check};

const CELL: f64 = 0.03;

fn setup() -> (Body, SkinnedMesh, Hybrid) {
    let body = Body::procedural(BodyParams::default()).expect("builds");
    let skin = SkinnedMesh::new(&body, CELL);
    let hybrid = Hybrid::new(&body, &skin);
    (body, skin, hybrid)
}

fn max_gap(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p.distance(*q)).fold(0.0, f64::max)
}

fn rest_joint(body: &Body, bone: Bone) -> DVec3 {
    let rest = Pose::rest(Vec3::ZERO);
    Vec3::from(body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &rest.rotations)[bone.index()].translation)
        .as_dvec3()
}

#[test]
fn at_rest_and_under_rigid_motion_the_hybrid_is_the_rigid_mesh() {
    let (body, skin, hybrid) = setup();
    let (rest, normals) = hybrid.deform(&body, &skin, &Pose::rest(Vec3::ZERO));
    assert!(max_gap(&rest, &skin.positions) < 1e-4, "moved at rest by {}", max_gap(&rest, &skin.positions));
    assert!(normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-9));
    // The whole body turned and moved: every part, lattice included, moves rigidly.
    let mut pose = Pose::rest(Vec3::new(0.3, 0.1, -2.0));
    pose.root_rotation = Quat::from_rotation_y(0.7);
    let (moved, _) = hybrid.deform(&body, &skin, &pose);
    let (lbs, _) = skin.skin(&bone_transforms(&body, &pose));
    assert!(max_gap(&moved, &lbs) < 1e-4, "differs from the rigid motion by {}", max_gap(&moved, &lbs));
}

#[test]
fn the_joint_local_elbow_keeps_each_vertex_at_its_distance_from_the_joint() {
    let (body, skin, hybrid) = setup();
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::RightLowerArm, Motion::Flexion, 120.0).expect("range");
    let (out, _) = hybrid.deform(&body, &skin, &pose);
    let t = bone_transforms(&body, &pose);
    let e = rest_joint(&body, Bone::RightLowerArm);
    let (r, d) = t[Bone::RightLowerArm.index()];
    let e_posed = r * e + d;
    let arm = [Bone::RightUpperArm.index() as u16, Bone::RightLowerArm.index() as u16];
    let mut checked = 0;
    let (lbs, _) = skin.skin(&t);
    let mut lbs_shrink: f64 = 0.0;
    for i in 0..skin.positions.len() {
        let whole =
            (0..4).filter(|&k| arm.contains(&skin.joints[i][k])).map(|k| skin.weights[i][k] as f64).sum::<f64>();
        if whole < 0.9999 || skin.positions[i].distance(e) > 0.1 {
            continue;
        }
        let (before, after) = (skin.positions[i].distance(e), out[i].distance(e_posed));
        // (The weights are f32: a ten-thousandth of a vertex's weight may lie elsewhere.)
        assert!((before - after).abs() < 1e-5, "vertex {i}: {before} → {after}");
        lbs_shrink = lbs_shrink.max(before - lbs[i].distance(e_posed));
        checked += 1;
    }
    assert!(checked > 50, "{checked} vertices around the elbow");
    assert!(lbs_shrink > 0.01, "linear blending pulls the elbow towards the joint ({lbs_shrink} m)");
}

#[test]
fn the_ffd_torso_bends_smoothly_and_keeps_its_volume() {
    let (body, skin, hybrid) = setup();
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::Spine, Motion::Flexion, 20.0).expect("range");
    pose.set_motion(Bone::Chest, Motion::Flexion, 15.0).expect("range");
    pose.set_motion(Bone::UpperChest, Motion::Abduction, 10.0).expect("range");
    let (out, _) = hybrid.deform(&body, &skin, &pose);
    assert!(out.iter().all(|p| p.is_finite()));
    let mesh = vistel_polygonize::TriangleMesh { positions: out.clone(), triangles: skin.triangles.clone() };
    let rest = vistel_polygonize::TriangleMesh { positions: skin.positions.clone(), triangles: skin.triangles.clone() };
    let (s, r) = (check(&mesh), check(&rest));
    assert!(s.is_watertight(), "{s:?}");
    // A lattice bent over the torso's height shrinks it a little (3.7% here: the interior
    // layers are blends of turned ones); it must not fold.
    assert!((s.volume / r.volume - 1.0).abs() < 0.05, "volume {} vs rest {}", s.volume, r.volume);
    // No tearing: every edge stretches by a bounded factor.
    let worst = skin
        .triangles
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .map(|(a, b)| {
            let (a, b) = (a as usize, b as usize);
            out[a].distance(out[b]) / skin.positions[a].distance(skin.positions[b]).max(1e-9)
        })
        .fold(0.0, f64::max);
    assert!(worst < 2.0, "an edge stretched {worst}×");
}

#[test]
fn the_implicit_elbow_is_the_implicit_surface_zipped_into_the_skin() {
    let (body, skin, hybrid) = setup();
    for deg in [0.0, 90.0, 150.0] {
        let mut pose = Pose::rest(Vec3::ZERO);
        pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, deg).expect("range");
        let h = hybrid.mesh(&body, &skin, &pose, CELL);
        let s = check(&h.mesh);
        assert_eq!(h.unmatched_loops, 0, "{deg}°");
        assert!(s.is_watertight(), "{deg}°: {s:?}");
        assert_eq!((h.normals.len(), h.colors.len()), (h.mesh.positions.len(), h.mesh.positions.len()));
        let posed = PosedBody::new(&body, &pose).expect("poses");
        let t = bone_transforms(&body, &pose);
        let (r, d) = t[Bone::LeftLowerArm.index()];
        let elbow = r * rest_joint(&body, Bone::LeftLowerArm) + d;
        let object = body
            .objects
            .iter()
            .position(|o| o.segments.iter().any(|&s| body.segments[s].bone == Bone::LeftLowerArm))
            .expect("the forearm's object");
        // Well inside the ball every vertex is on the implicit surface.
        let near: Vec<&DVec3> = h.mesh.positions.iter().filter(|p| p.distance(elbow) < 0.15).collect();
        assert!(near.len() > 100, "{deg}°: {} vertices near the elbow", near.len());
        // In metres (the primitives under the skin are steep, millimetres across). The
        // vertices the polygonizer made are on it; those where a region was cut (the balls of
        // the primitives under the skin meet here) lie on chords of it, a little inside.
        let off: Vec<f64> = near
            .iter()
            .map(|p| {
                let f = posed.field(object, **p);
                f.value.abs() / f.gradient.length().max(1e-9)
            })
            .collect();
        let on = off.iter().filter(|&&d| d < 1e-6).count();
        let worst = off.iter().copied().fold(0.0, f64::max);
        // (Measured at 0°: 314 of 399 within a micrometre.)
        assert!(on * 100 >= off.len() * 75, "{deg}°: {on} of {} vertices on the implicit surface", off.len());
        assert!(worst < 0.1 * CELL, "{deg}°: a vertex {worst} m off the implicit surface");
        // Away from it the skin is the deformed mesh's.
        let (far, _) = hybrid.deform(&body, &skin, &pose);
        let right_hand = far[skin
            .positions
            .iter()
            .enumerate()
            .fold(0, |best, (i, p)| if p.x < skin.positions[best].x { i } else { best })];
        assert!(h.mesh.positions.iter().any(|p| p.distance(right_hand) < 1e-12), "{deg}°: the far side is kept");
    }
}

#[test]
fn open_seams_are_counted_not_hidden() {
    let (body, skin, hybrid) = setup();
    // The arm hanging by the torso, and lifted away from it.
    for (abduction, flexion) in [(10.0, 90.0), (10.0, 30.0), (60.0, 120.0), (90.0, 45.0)] {
        let mut pose = Pose::rest(Vec3::ZERO);
        pose.set_motion(Bone::LeftUpperArm, Motion::Abduction, abduction).expect("range");
        pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, flexion).expect("range");
        let h = hybrid.mesh(&body, &skin, &pose, CELL);
        let s = check(&h.mesh);
        assert_eq!(
            h.unmatched_loops == 0,
            s.boundary_edges == 0,
            "abduction {abduction}°, flexion {flexion}°: {} open seams reported, {s:?}",
            h.unmatched_loops
        );
        if h.unmatched_loops == 0 {
            assert!(s.is_watertight(), "no seam reported open, yet {s:?}");
        }
    }
}
