//! Importing skinned glTF figures: CesiumMan from `../shared/assets`, and broken copies of it.

use glam::{DVec3, Quat, Vec3};
use serde_json::Value;
use std::path::{Path, PathBuf};
use vistel_avatar::{AvatarError, Body, Pose, PosedBody, Repair};
use vistel_field::Primitive;
use vistel_humanoid::{Bone, Motion};

fn cesium_man() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/avatars/CesiumMan.gltf");
    assert!(
        p.exists(),
        "{} is missing: these tests need the shared assets (../shared/assets beside the repository)",
        p.display()
    );
    p
}

/// A copy of CesiumMan's JSON, changed by `edit`, written to a temporary file.
fn broken(name: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut doc: Value = serde_json::from_str(&std::fs::read_to_string(cesium_man()).expect("reads")).expect("JSON");
    edit(&mut doc);
    let dir = std::env::temp_dir().join(format!("vistel-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_string(&doc).expect("JSON")).expect("writes");
    path
}

fn import_error(path: &Path) -> AvatarError {
    match Body::from_gltf(path) {
        Ok(_) => panic!("{} should be refused", path.display()),
        Err(e) => e,
    }
}

#[test]
fn cesium_man_maps_by_topology_onto_the_canonical_skeleton() {
    let imported = Body::from_gltf(&cesium_man()).expect("CesiumMan imports");
    let r = &imported.report;
    // Its 19 joints are unnamed: all are matched by the hierarchy's shape.
    assert_eq!(r.mapped_by, "topology");
    assert_eq!(r.mapping.len(), 19);
    assert!(r.mapping.iter().all(|(_, b)| b.is_some()), "{:?}", r.mapping);
    let bones: Vec<Bone> = r.mapping.iter().filter_map(|(_, b)| *b).collect();
    for b in [
        Bone::Hips,
        Bone::Spine,
        Bone::Chest,
        Bone::Neck,
        Bone::Head,
        Bone::LeftUpperArm,
        Bone::LeftLowerArm,
        Bone::LeftHand,
        Bone::RightUpperArm,
        Bone::RightLowerArm,
        Bone::RightHand,
        Bone::LeftUpperLeg,
        Bone::LeftLowerLeg,
        Bone::LeftFoot,
        Bone::LeftToes,
        Bone::RightUpperLeg,
        Bone::RightLowerLeg,
        Bone::RightFoot,
        Bone::RightToes,
    ] {
        assert_eq!(bones.iter().filter(|&&x| x == b).count(), 1, "{} mapped once", b.name());
    }
    // The T-pose: facing +Z, left on +X, arms level with the shoulders, feet on the floor.
    let body = &imported.body;
    let fk = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
    let at = |b: Bone| fk[b.index()].translation;
    assert!(at(Bone::LeftHand).x > 0.4 && at(Bone::RightHand).x < -0.4, "arms out sideways");
    assert!((at(Bone::LeftHand).y - at(Bone::LeftUpperArm).y).abs() < 0.01, "arms level");
    assert!(at(Bone::LeftUpperLeg).x > 0.0 && at(Bone::RightUpperLeg).x < 0.0);
    assert!(at(Bone::LeftToes).z > at(Bone::LeftFoot).z, "toes forward (+Z)");
    assert!((at(Bone::LeftFoot).x - at(Bone::LeftUpperLeg).x).abs() < 0.01, "legs straight down");
    let floor = body.segments.iter().map(|s| s.primitive.shape().bounds().min.y).fold(f64::MAX, f64::min);
    assert!(floor.abs() < 1e-9, "feet on the floor, lowest point {floor}");
    assert!((r.height - 1.55).abs() < 0.05, "height {}", r.height);
}

#[test]
fn cesium_man_parts_are_closed_star_shaped_and_keep_uvs_and_texture() {
    let imported = Body::from_gltf(&cesium_man()).expect("CesiumMan imports");
    let (body, r) = (&imported.body, &imported.report);
    assert_eq!(body.segments.len(), 19, "one part per bone with skin");
    assert_eq!(r.parts.len(), 19);
    // Every part passed the field core's checks (closed, manifold, star-shaped from every
    // centre); most keep the skin's own triangles.
    let kept = r.parts.iter().filter(|p| p.repair != Repair::Remeshed).count();
    assert!(kept >= 9, "{kept} parts kept as cut: {:?}", r.parts);
    for (s, p) in body.segments.iter().zip(&r.parts) {
        for c in s.primitive.centre_positions() {
            s.primitive.shape().check_star_shaped(c, 0).expect("star-shaped from its centre");
        }
        if p.repair != Repair::Remeshed {
            assert!(p.cap_triangles > 0 || p.bone == Bone::Head, "{} capped", s.name);
        }
    }
    // UVs inside the texture, and colours from it: CesiumMan's suit is white with blue and
    // green stripes, so both white and coloured vertices appear.
    let attrs: Vec<_> = body.segments.iter().flat_map(|s| s.primitive.shape().attributes().to_vec()).collect();
    assert!(attrs.iter().all(|a| (0.0..=1.0).contains(&a.uv.x) && (0.0..=1.0).contains(&a.uv.y)));
    let white = attrs.iter().filter(|a| a.color.x > 0.8 && a.color.y > 0.8 && a.color.z > 0.8).count();
    let blue = attrs.iter().filter(|a| a.color.z > a.color.x + 0.2).count();
    assert!(white > attrs.len() / 4 && blue > 20, "{white} white and {blue} blue of {}", attrs.len());
    // One blend group with a joint for every parent–child pair of parts.
    assert_eq!(body.objects.len(), 1);
    assert_eq!(body.joints.len(), 18);
}

#[test]
fn cesium_man_poses_like_the_procedural_body() {
    let body = Body::from_gltf(&cesium_man()).expect("CesiumMan imports").body;
    let mut pose = Pose::rest(Vec3::ZERO);
    pose.set_motion(Bone::LeftLowerArm, Motion::Flexion, 120.0).expect("in range");
    let posed = PosedBody::new(&body, &pose).expect("poses");
    let fk = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &pose.rotations);
    let (elbow, wrist) = (fk[Bone::LeftLowerArm.index()].translation, fk[Bone::LeftHand.index()].translation);
    // Inside the flexed forearm, halfway to the wrist, and nothing where it was.
    let mid = DVec3::from(Vec3::from((elbow + wrist) * 0.5));
    assert!(posed.field(0, mid).value > body.threshold, "the forearm moved with its bone");
    let rest_fk = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
    let old_mid = DVec3::from(Vec3::from(
        (rest_fk[Bone::LeftLowerArm.index()].translation + rest_fk[Bone::LeftHand.index()].translation) * 0.5,
    ));
    assert!(posed.field(0, old_mid).value < body.threshold, "and left its rest place");
    assert!(body.segments.iter().all(|s| s.primitive.bounds().volume() > 0.0));
}

#[test]
fn unusable_gltf_files_get_typed_errors() {
    // Missing file.
    let e = import_error(Path::new("/no/such/figure.gltf"));
    assert!(matches!(e, AvatarError::Import { .. }), "{e}");
    // No skin, and rigid parts that are no humanoid: a chair.
    let chair = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/assets/room/chair.glb");
    let e = import_error(&chair);
    eprintln!("chair: {e}");
    assert!(matches!(e, AvatarError::MissingJoints(_) | AvatarError::Import { .. }), "{e}");
    // No mesh at all.
    let p = broken("no-mesh", |d| {
        d["nodes"][1] = serde_json::json!({});
    });
    let e = import_error(&p);
    assert!(e.to_string().contains("no skinned mesh"), "{e}");
    // A cycle in the node hierarchy (the head's node parents the root).
    let p = broken("cycle", |d| d["nodes"][20]["children"] = serde_json::json!([2]));
    let e = import_error(&p);
    assert!(e.to_string().contains("cycle") || e.to_string().contains("parent"), "{e}");
    // A leg cut off the hips: the joints form two trees.
    let p = broken("two-trees", |d| d["nodes"][2]["children"] = serde_json::json!([11, 7]));
    let e = import_error(&p);
    assert!(e.to_string().contains("trees"), "{e}");
    // Arms without elbows: the topology cannot be mapped.
    let p = broken("no-elbows", |d| {
        d["nodes"][13]["children"] = serde_json::json!([]);
        d["nodes"][16]["children"] = serde_json::json!([]);
        d["nodes"][12]["children"] = serde_json::json!([19, 16, 13, 14, 17]);
    });
    let e = import_error(&p);
    assert!(matches!(e, AvatarError::MissingJoints(_) | AvatarError::Import { .. }), "{e}");
    // A NaN in a joint's transform.
    let p = broken("nan", |d| d["nodes"][2]["translation"] = serde_json::json!([0.0, "NaN", 0.0]));
    assert!(Body::from_gltf(&p).is_err());
    let p = broken("nan-matrix", |d| d["nodes"][0]["matrix"][12] = serde_json::json!(1e308 * 10.0));
    let _ = Body::from_gltf(&p); // no panic either way
    // Fewer joints than the weights name.
    let p = broken("few-joints", |d| {
        let joints = d["skins"][0]["joints"].as_array().expect("joints")[..10].to_vec();
        d["skins"][0]["joints"] = Value::Array(joints);
    });
    assert!(Body::from_gltf(&p).is_err());
    // Zero-length bones (an elbow on its shoulder): refused or imported, never a panic.
    let p = broken("zero-bone", |d| d["nodes"][14]["translation"] = serde_json::json!([0.0, 0.0, 0.0]));
    let _ = Body::from_gltf(&p);
}

#[test]
fn joint_names_are_used_when_they_cover_the_body() {
    // Name CesiumMan's joints the Mixamo way: the mapping then comes from the names.
    let names = [
        (2, "mixamorig:Hips"),
        (11, "mixamorig:Spine"),
        (12, "mixamorig:Spine1"),
        (19, "mixamorig:Neck"),
        (20, "mixamorig:Head"),
        (16, "mixamorig:LeftArm"),
        (17, "mixamorig:LeftForeArm"),
        (18, "mixamorig:LeftHand"),
        (13, "mixamorig:RightArm"),
        (14, "mixamorig:RightForeArm"),
        (15, "mixamorig:RightHand"),
        (7, "mixamorig:LeftUpLeg"),
        (8, "mixamorig:LeftLeg"),
        (9, "mixamorig:LeftFoot"),
        (10, "mixamorig:LeftToeBase"),
        (3, "mixamorig:RightUpLeg"),
        (4, "mixamorig:RightLeg"),
        (5, "mixamorig:RightFoot"),
        (6, "mixamorig:RightToeBase"),
    ];
    let p = broken("named", |d| {
        for (n, name) in names {
            d["nodes"][n]["name"] = Value::String(name.into());
        }
    });
    let named = Body::from_gltf(&p).expect("imports");
    let by_shape = Body::from_gltf(&cesium_man()).expect("imports");
    assert_eq!(named.report.mapped_by, "joint names");
    let bones = |r: &vistel_avatar::ImportReport| r.mapping.iter().map(|(_, b)| *b).collect::<Vec<_>>();
    // Spine1 is the chest in Mixamo's naming, as the topology found.
    let nb = bones(&named.report);
    let tb = bones(&by_shape.report);
    let differ: Vec<_> = nb.iter().zip(&tb).filter(|(a, b)| a != b).collect();
    assert!(differ.iter().all(|(a, _)| **a == Some(Bone::UpperChest) || **a == Some(Bone::Chest)), "{differ:?}");
    // Both face +Z with the same limbs in the same places.
    let at =
        |b: &Body, bone: Bone| b.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[])[bone.index()].translation;
    for bone in [Bone::LeftHand, Bone::RightHand, Bone::LeftToes, Bone::Head] {
        let (a, b) = (at(&named.body, bone), at(&by_shape.body, bone));
        assert!((a - b).length() < 1e-4, "{}: {a:?} vs {b:?}", bone.name());
    }
}

#[test]
fn cesium_man_walks_its_own_clip() {
    // The file's walk, played on the imported body: at every keyframe each joint lands where
    // the glTF scene graph (its keyframe values composed here from the raw channels) puts it.
    let path = cesium_man();
    let imported = Body::from_gltf(&path).expect("imports");
    let clip = imported.clip(0).expect("the walk loads");
    assert!(clip.frame_count() > 40 && clip.duration() > 1.0, "{} keys over {} s", clip.frame_count(), clip.duration());
    let (doc, buffers, _) = gltf::import(&path).expect("reads");
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| &d.0[..]);
    let anim = doc.animations().next().expect("an animation");
    let n = doc.nodes().len();
    let mut parent = vec![None; n];
    for node in doc.nodes() {
        for c in node.children() {
            parent[c.index()] = Some(node.index());
        }
    }
    let mut worst: f32 = 0.0;
    for k in (0..clip.frame_count()).step_by(4) {
        // Local TRS at key k: defaults, then each channel's k-th value (CesiumMan keys every
        // channel at the same times).
        let mut trs: Vec<(Vec3, Quat, Vec3)> = doc
            .nodes()
            .map(|n| {
                let (t, r, s) = n.transform().decomposed();
                (Vec3::from(t), Quat::from_array(r), Vec3::from(s))
            })
            .collect();
        for ch in anim.channels() {
            let r = ch.reader(get);
            let node = ch.target().node().index();
            match r.read_outputs().expect("values") {
                gltf::animation::util::ReadOutputs::Translations(v) => {
                    trs[node].0 = Vec3::from(v.clone().nth(k).expect("key"))
                }
                gltf::animation::util::ReadOutputs::Rotations(v) => {
                    trs[node].1 = Quat::from_array(v.into_f32().nth(k).expect("key"))
                }
                gltf::animation::util::ReadOutputs::Scales(v) => {
                    trs[node].2 = Vec3::from(v.clone().nth(k).expect("key"))
                }
                _ => {}
            }
        }
        fn world(i: usize, parent: &[Option<usize>], trs: &[(Vec3, Quat, Vec3)]) -> glam::Mat4 {
            let m = glam::Mat4::from_scale_rotation_translation(trs[i].2, trs[i].1, trs[i].0);
            parent[i].map_or(m, |p| world(p, parent, trs) * m)
        }
        let pose = clip.pose(k).expect("key");
        let fk = imported.body.skeleton.forward_kinematics(pose.root_position, pose.root_rotation, &pose.rotations);
        for b in vistel_humanoid::ALL {
            let Some(node) = imported.rig.nodes[b.index()] else { continue };
            let expected = imported.rig.frame.as_mat4().transform_point3(world(node, &parent, &trs).w_axis.truncate());
            let got = Vec3::from(fk[b.index()].translation);
            worst = worst.max((got - expected).length());
        }
    }
    // The walk also animates the joints' translations by about a millimetre each (rigid
    // bones cannot stretch), so the chains drift by a few millimetres (3.99 mm measured).
    eprintln!("joints off the clip by up to {worst} m");
    assert!(worst < 0.005, "joints off the clip by up to {worst} m");
}

/// The procedural body written as a glTF of rigid parts: a node per canonical bone (VRM
/// names, rest offsets) and each segment's `W` as a mesh on its bone's node, in the bone's
/// frame; buffers in a side-car `.bin`.
fn rigid_parts_gltf(body: &Body, name: &str) -> PathBuf {
    let rest = body.skeleton.forward_kinematics(Vec3::ZERO, Quat::IDENTITY, &[]);
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut meshes) = (Vec::new(), Vec::new(), Vec::new());
    let mut nodes: Vec<Value> = vistel_humanoid::ALL
        .iter()
        .map(|b| {
            let o = body.skeleton.joints()[b.index()].offset;
            serde_json::json!({ "name": b.name(), "translation": [o.x, o.y, o.z], "children": [] })
        })
        .collect();
    for b in vistel_humanoid::ALL {
        if let Some(p) = b.parent() {
            nodes[p.index()]["children"].as_array_mut().expect("array").push(Value::from(b.index()));
        }
    }
    // The skin's parts (the primitives under the skin are not parts of a rigid-part figure).
    for s in body.segments.iter().filter(|s| s.layer.is_none()) {
        let w = s.primitive.shape();
        let at = DVec3::from(Vec3::from(rest[s.bone.index()].translation));
        let start = bin.len();
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        for p in w.positions() {
            let q = (*p - at).as_vec3().to_array();
            for k in 0..3 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
            bin.extend(q.iter().flat_map(|x| x.to_le_bytes()));
        }
        views.push(serde_json::json!({ "buffer": 0, "byteOffset": start, "byteLength": bin.len() - start }));
        accessors.push(serde_json::json!({ "bufferView": views.len() - 1, "componentType": 5126, "count": w.positions().len(), "type": "VEC3", "min": lo, "max": hi }));
        let start = bin.len();
        bin.extend(w.triangles().iter().flatten().flat_map(|i| i.to_le_bytes()));
        views.push(serde_json::json!({ "buffer": 0, "byteOffset": start, "byteLength": bin.len() - start }));
        accessors.push(serde_json::json!({ "bufferView": views.len() - 1, "componentType": 5125, "count": w.triangles().len() * 3, "type": "SCALAR" }));
        meshes.push(serde_json::json!({ "name": s.name, "primitives": [{ "attributes": { "POSITION": accessors.len() - 2 }, "indices": accessors.len() - 1 }] }));
        nodes.push(serde_json::json!({ "name": format!("{} mesh", s.name), "mesh": meshes.len() - 1 }));
        let me = nodes.len() - 1;
        nodes[s.bone.index()]["children"].as_array_mut().expect("array").push(Value::from(me));
    }
    let dir = std::env::temp_dir().join(format!("vistel-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    std::fs::write(dir.join(format!("{name}.bin")), &bin).expect("writes");
    let doc = serde_json::json!({
        "asset": { "version": "2.0" }, "scene": 0, "scenes": [{ "nodes": [0] }], "nodes": nodes,
        "meshes": meshes, "accessors": accessors, "bufferViews": views,
        "buffers": [{ "uri": format!("{name}.bin"), "byteLength": bin.len() }],
    });
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_string(&doc).expect("JSON")).expect("writes");
    path
}

#[test]
fn a_body_of_rigid_parts_on_joint_nodes_imports_as_its_parts() {
    let procedural = Body::procedural(vistel_avatar::BodyParams::default()).expect("builds");
    let path = rigid_parts_gltf(&procedural, "rigid");
    let imported = Body::from_gltf(&path).expect("the rigid-part body imports");
    let (body, r) = (&imported.body, &imported.report);
    assert_eq!(r.mapped_by, "joint names");
    assert!(r.notes.iter().any(|n| n.contains("rigid parts")), "{:?}", r.notes);
    // One part per segment, on the same bone, the same closed shape: nothing to cap (the parts
    // are closed), the volume unchanged by the 2 cm refinement, and in the same place (the
    // imported figure stands on the floor, the procedural one a little above or below it).
    assert_eq!(body.segments.len(), procedural.skin_segments().count());
    let floor = |b: &Body| b.segments.iter().map(|s| s.primitive.shape().bounds().min.y).fold(f64::MAX, f64::min);
    let lift = floor(&procedural) - floor(body);
    for p in procedural.segments.iter().filter(|s| s.layer.is_none()) {
        let s = body.segments.iter().find(|s| s.bone == p.bone).unwrap_or_else(|| panic!("a part for {}", p.name));
        let part = r.parts.iter().find(|x| x.bone == p.bone).expect("reported");
        assert_eq!(part.cap_triangles, 0, "{} is closed", p.name);
        assert_ne!(part.repair, Repair::Remeshed, "{} is convex", p.name);
        let (a, b) = (p.primitive.shape(), s.primitive.shape());
        assert!((a.volume() - b.volume()).abs() < 1e-6 * a.volume(), "{}: {} vs {}", p.name, a.volume(), b.volume());
        let (ba, bb) = (a.bounds(), b.bounds());
        assert!((ba.min - bb.min - DVec3::Y * lift).abs().max_element() < 1e-5, "{}: {ba:?} vs {bb:?}", p.name);
    }
    // Joints: the procedural body's blend joints are among the imported ones.
    for j in &procedural.joints {
        assert!(body.joints.iter().any(|k| k.bone == j.bone), "{} joint", j.bone.name());
    }
}

#[test]
fn cesium_man_keeps_its_skin_and_weights_for_the_skinning_baselines() {
    let imported = Body::from_gltf(&cesium_man()).expect("imports");
    let skin = imported.body.skin.as_ref().expect("an imported figure keeps its skin");
    assert_eq!(skin.positions.len(), 2338, "the welded skin");
    assert_eq!(skin.triangles.len(), 4672);
    assert!(skin.weights.iter().all(|w| (w.iter().sum::<f32>() - 1.0).abs() < 1e-4));
    // In the T-pose, like the parts: the skin's bounds within 3 cm of the parts'.
    let parts =
        imported.body.segments.iter().fold(vistel_field::Aabb::EMPTY, |b, s| b.union(s.primitive.shape().bounds()));
    let own = vistel_field::Aabb::from_points(skin.positions.iter().copied());
    assert!(
        (own.min - parts.min).abs().max_element() < 0.03 && (own.max - parts.max).abs().max_element() < 0.03,
        "{own:?} vs {parts:?}"
    );
    // The procedural body has none: its weights are made from its segments.
    assert!(Body::procedural(vistel_avatar::BodyParams::default()).expect("builds").skin.is_none());
}
