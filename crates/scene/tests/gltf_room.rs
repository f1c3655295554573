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
