//! The Kenney room assembled from ../shared/assets/room by assets/room/kenney.json, and bad
//! layouts and pieces refused with a reason.

use std::path::{Path, PathBuf};
use vistel_scene::gltf_room::{RoomError, load_piece};
use vistel_scene::load_room;

fn layout() -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/room/kenney.json"));
    let shared = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/assets/room"));
    assert!(
        shared.join("tableRound.glb").exists(),
        "{} is missing: these tests read the shared Kenney pieces (do not copy them here)",
        shared.display()
    );
    p
}

#[test]
fn the_kenney_room_assembles() {
    let scene = load_room(&layout()).expect("assembles");
    assert_eq!(scene.seats.len(), 4);
    let (lo, hi) = scene.bounds().expect("non-empty");
    assert!(lo.x < -2.9 && hi.x > 2.9 && lo.z < -2.9, "floor spans the room: {lo} {hi}");
    assert!(hi.y > 2.0 && hi.y < 3.2, "walls about 2.6 m high: {hi}");
    assert!(scene.instances.len() >= 9 + 3 + 6 + 7);
    assert!(scene.triangle_count() > 1000);
}

#[test]
fn bad_layouts_and_pieces_are_refused() {
    let dir = std::env::temp_dir().join(format!("vistel-room-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let write = |name: &str, text: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("writes");
        p
    };
    assert!(matches!(load_room(Path::new("/nonexistent/layout.json")), Err(RoomError::Io { .. })));
    let bad = write("bad.json", b"{ \"assets\": \".\", \"pieces\": [ { \"file\": 3 } ] }");
    assert!(matches!(load_room(&bad), Err(RoomError::Layout { .. })));
    let missing = write("missing.json", b"{ \"assets\": \".\", \"pieces\": [ { \"file\": \"nothing.glb\" } ] }");
    assert!(matches!(load_room(&missing), Err(RoomError::Gltf { .. })));
    write("junk.glb", b"glTF\x02\x00\x00\x00garbage-that-is-not-a-model");
    let junk = write("junk.json", b"{ \"assets\": \".\", \"pieces\": [ { \"file\": \"junk.glb\" } ] }");
    let e = load_room(&junk).expect_err("refused");
    assert!(e.to_string().contains("junk.glb"), "{e}");
    let nan = write("nan.json", b"{ \"assets\": \".\", \"pieces\": [ { \"file\": \"junk.glb\", \"scale\": -1 } ] }");
    assert!(matches!(load_room(&nan), Err(RoomError::Layout { .. })));
    assert!(load_piece(&dir.join("junk.glb")).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A piece's meshes keep their material's `doubleSided`, and a mirrored node's triangles are
/// wound back (glTF: a negative determinant makes clockwise faces the front), so back-face
/// culling sees the front of both.
#[test]
fn mirrored_nodes_keep_their_front_and_double_sided_materials_are_marked() {
    let dir = std::env::temp_dir().join(format!("vistel-mirror-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    // One triangle, counter-clockwise seen from +Z; indices 0 1 2 (u16).
    let mut bin: Vec<u8> = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        .iter()
        .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    bin.extend([0u16, 1, 2].iter().flat_map(|i| i.to_le_bytes()));
    std::fs::write(dir.join("tri.bin"), &bin).expect("writes");
    let gltf = r#"{
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"mesh": 1, "scale": [-1, 1, 1], "translation": [3, 0, 0]}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]},
            {"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 1}]}
        ],
        "materials": [{"doubleSided": true}, {}],
        "buffers": [{"uri": "tri.bin", "byteLength": 42}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ]
    }"#;
    std::fs::write(dir.join("tri.gltf"), gltf).expect("writes");
    let pieces = load_piece(&dir.join("tri.gltf")).expect("loads");
    assert_eq!(pieces.len(), 2);
    for piece in &pieces {
        let p = |k: usize| glam::Vec3::from(piece.mesh.vertices[piece.mesh.indices[k] as usize].position);
        let facing = (p(1) - p(0)).cross(p(2) - p(0));
        let mirrored = p(0).x > 1.5;
        assert!(facing.z > 0.0, "the front faces +Z (mirrored: {mirrored}): {facing}");
        assert_eq!(piece.double_sided, !mirrored, "the first mesh's material is double-sided");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
