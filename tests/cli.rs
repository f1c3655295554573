//! The `vistel` command line: tokens made by `vistel token` verify; bad flags and inputs get
//! clear errors (non-zero exit, a message on stderr), never a panic.

use std::process::Command;

fn vistel(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vistel")).args(args).output().expect("runs vistel")
}

#[test]
fn token_round_trip() {
    let dir = std::env::temp_dir().join(format!("vistel-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let secret = dir.join("secret");
    std::fs::write(&secret, "  a-long-enough-room-secret\n").expect("writes");
    let out = vistel(&[
        "token",
        "--secret-file",
        secret.to_str().expect("utf-8"),
        "--room",
        "standup",
        "--name",
        "Grace",
        "--ttl",
        "2h",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let token = String::from_utf8(out.stdout).expect("utf-8");
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_secs();
    let g =
        vistel_net::token::verify(b"a-long-enough-room-secret", Some(token.trim()), "standup", now).expect("verifies");
    assert_eq!(g.name, "Grace");
    assert!(g.expires > now + 7000 && g.expires <= now + 7200);
    std::fs::write(&secret, "short").expect("writes");
    let out = vistel(&["token", "--secret-file", secret.to_str().expect("utf-8"), "--room", "r", "--name", "n"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least 16"));
    let out = vistel(&["token", "--secret-file", "/nonexistent/secret", "--room", "r", "--name", "n"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("reading the secret file"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_flags_get_clear_errors() {
    for (args, says) in [
        (&["render", "--out", "x.png", "--size", "0x10"][..], "between 1x1"),
        (&["render", "--out", "x.png", "--size", "wide"][..], "not WxH"),
        (&["render", "--out", "x.png", "--stereo", "3d"][..], "unknown stereo mode"),
        (&["render", "--out", "x.png", "--participants", "40"][..], "40"),
        (&["render", "--out", "x.png", "--flex", "leftElbow=170"][..], "outside the joint's range"),
        (&["render", "--out", "x.png", "--flex", "tail=3"][..], "unknown joint"),
        (&["raytrace", "--flex", "200", "--out", "x.png"][..], "outside the joint's range"),
        (&["raytrace", "--subject", "arm", "--flex", "200", "--out", "x.png"][..], "outside the elbow's range"),
        (&["raytrace", "--focus", "leftWing", "--out", "x.png"][..], "unknown bone `leftWing`"),
        (&["raytrace", "--subject", "arm", "--focus", "leftLowerArm", "--out", "x.png"][..], "--subject avatar"),
        (&["raytrace", "--focus", "leftLowerArm", "--focus-size", "0", "--out", "x.png"][..], "--focus-size"),
        (&["token", "--room", "r"][..], "--secret-file"),
        (&["render", "--out", "x.png", "--participants", "2", "--time", "3", "--wave", "5"][..], "only 2 seats"),
        (&["render", "--out", "x.png", "--motion", "/nonexistent.bvh"][..], "cannot read"),
        (&["render", "--out", "x.png", "--frame", "3"][..], "--motion"),
        (&["render", "--out", "x.png", "--skinning", "spline"][..], "spline"),
        (&["render", "--out", "x.png", "--lod", "0"][..], "pixels"),
        (&["bench", "--json", "x.json", "--lod", "NaN"][..], "pixels"),
        (&["bench", "--json", "x.json", "--blend", "some"][..], "not a blending"),
        (&["demo", "--headless", "--lod=-2"][..], "pixels"),
        (&["server", "--secret-file", "/nonexistent/secret"][..], "reading the secret file"),
        (&["server", "--secret-file", "/dev/null", "--bind", "nowhere"][..], "invalid"),
    ] {
        let out = vistel(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}

#[test]
fn raytrace_frames_a_close_up_of_a_joint() {
    // The left elbow at the middle of a 20 cm view: the centre is skin or sleeve, the corners
    // (well away from the arm, abducted 60° and bent) partly sky; the whole body's view puts
    // the elbow elsewhere.
    let dir = std::env::temp_dir().join(format!("vistel-rt-focus-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = dir.join("elbow.png");
    let run = vistel(&[
        "raytrace",
        "--flex",
        "90",
        "--focus",
        "leftLowerArm",
        "--focus-size",
        "0.2",
        "--size",
        "48x36",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let img = image::open(&out).expect("a PNG").to_rgba8();
    let sky = image::Rgba([0u8, 0, 0, 0]);
    let centre = *img.get_pixel(24, 18);
    let is_sky = |p: &image::Rgba<u8>| p[2] > p[0] && p[2] >= 200 && p[0] >= 170;
    assert!(!is_sky(&centre) && centre != sky, "the elbow fills the centre: {centre:?}");
    let sky_pixels = img.pixels().filter(|p| is_sky(p)).count();
    assert!(sky_pixels > 0 && sky_pixels < img.pixels().len(), "{sky_pixels} sky pixels");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_server_starts_and_prints_its_fingerprint() {
    let secret = std::env::temp_dir().join(format!("vistel-server-secret-{}", std::process::id()));
    std::fs::write(&secret, "server-secret-for-the-cli-test").expect("writes");
    let out = vistel(&[
        "server",
        "--bind",
        "127.0.0.1:0",
        "--secret-file",
        secret.to_str().expect("utf-8"),
        "--seconds",
        "1",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let fp = text
        .lines()
        .find_map(|l| l.strip_prefix("certificate fingerprint (clients pin it): "))
        .expect("prints the fingerprint");
    assert_eq!(fp.len(), 64);
    assert!(fp.chars().all(|c| c.is_ascii_hexdigit()));
    let _ = std::fs::remove_file(&secret);
}

#[test]
fn loadtest_reports_delivery_latency_and_bandwidth() {
    let json = std::env::temp_dir().join(format!("vistel-loadtest-{}.json", std::process::id()));
    let out = vistel(&[
        "loadtest",
        "--clients",
        "4",
        "--hz",
        "30",
        "--seconds",
        "1",
        "--json",
        json.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("report written")).expect("JSON");
    assert_eq!(report["clients"], 4);
    assert_eq!(report["full_clients"], 2, "{report}");
    assert_eq!(report["decode_errors"], 0, "every delta decoded: {report}");
    assert!(report["sent"].as_u64().unwrap_or(0) >= 100, "{report}");
    assert!(report["delivered_fraction"].as_f64().unwrap_or(0.0) > 0.8, "{report}");
    assert!(report["relay_latency_ms"]["p99"].as_f64().is_some_and(|v| v > 0.0 && v < 1000.0), "{report}");
    assert!(report["bytes_per_second_per_client"]["down"].as_f64().unwrap_or(0.0) > 0.0);
    // The in-process server's CPU time, apart from the clients' (Linux /proc; counted in
    // 10 ms ticks, so a load this light may read 0).
    let (server, all) = (report["server_cpu_seconds"].as_f64(), report["process_cpu_seconds"].as_f64());
    assert!(
        server.zip(all).is_some_and(|(s, a)| s >= 0.0 && s <= a + 0.02),
        "server {server:?} of {all:?} CPU seconds: {report}"
    );
    let _ = std::fs::remove_file(&json);
}

#[test]
fn avatar_inspect_reports_an_imported_figure_and_mesh_plays_its_walk() {
    let cesium = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/assets/avatars/CesiumMan.gltf");
    assert!(
        std::path::Path::new(cesium).exists(),
        "{cesium} is missing: the shared assets must sit beside the repository"
    );
    let dir = std::env::temp_dir().join(format!("vistel-cesium-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let json = dir.join("inspect.json");
    let out = vistel(&["avatar", "inspect", cesium, "--json", json.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("written")).expect("JSON");
    assert_eq!(v["import"]["mapped_by"], "topology");
    assert_eq!(v["import"]["parts"].as_array().map(Vec::len), Some(19));
    assert!(v["retained_area_fraction"].as_f64().is_some_and(|f| f > 0.0 && f < 1.0));
    assert!(v["grid_memory_bytes"].as_u64().is_some_and(|b| b > 0 && b <= 8 << 20));
    // Its own walk, polygonized on the CPU at a keyframe: closed.
    let (mesh, stats) = (dir.join("walk.obj"), dir.join("walk.json"));
    let out = vistel(&[
        "mesh",
        "--cpu",
        "--avatar",
        cesium,
        "--motion",
        cesium,
        "--frame",
        "20",
        "--out",
        mesh.to_str().expect("utf-8"),
        "--stats-json",
        stats.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).expect("written")).expect("JSON");
    assert_eq!(s["objects"][0]["watertight"], true, "{s}");
    let bad = vistel(&["mesh", "--cpu", "--motion", cesium, "--frame", "9999", "--out", mesh.to_str().expect("utf-8")]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("outside the clip"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn avatar_inspect_describes_the_procedural_body() {
    let json = std::env::temp_dir().join(format!("vistel-inspect-{}.json", std::process::id()));
    let out = vistel(&["avatar", "inspect", "procedural", "--json", json.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("written")).expect("JSON");
    let segments = v["segments"].as_array().expect("segments");
    assert_eq!(segments.iter().filter(|s| s["layer"].is_null()).count(), 19, "skin segments");
    let biceps = segments.iter().find(|s| s["name"] == "biceps.L").expect("the biceps is listed");
    assert_eq!(biceps["layer"]["kind"], "muscle");
    assert_eq!(biceps["layer"]["actuation"]["joint"], "leftLowerArm");
    assert_eq!(v["wrinkles"].as_array().map(Vec::len), Some(2), "both inner elbows wrinkle");
    assert_eq!(v["contacts"].as_array().map(Vec::len), Some(2));
    let inside = v["segment_contacts"].as_array().expect("segment contacts");
    assert_eq!(inside.len(), 14, "seven pairs, mirrored");
    assert!(inside.iter().any(|c| c.to_string().contains("hand.R") && c.to_string().contains("head")), "{inside:?}");
    let joints = v["blend_joints"].as_array().expect("blend joints");
    assert_eq!(joints.iter().filter(|j| j["reach_m"].as_f64().is_some_and(|r| r > 0.1 && r < 0.14)).count(), 2);
    assert_eq!(v["blending"], "joints");
    assert!(v["retained_fraction"].as_f64().is_some_and(|f| f > 0.0 && f < 1.0));
    // Where the skin that is not retained is held: every piece listed, largest first, the
    // retained share of the visible faces near that of the polygonized rest surface.
    let cover = &v["coverage"];
    let held = cover["pieces"].as_array().expect("coverage pieces");
    assert_eq!(
        held.len(),
        v["regions"].as_array().map_or(0, |r| r.iter().map(|x| x["pieces"].as_array().map_or(0, Vec::len)).sum())
    );
    let shares: Vec<f64> = held.iter().map(|c| c["share"].as_f64().unwrap_or(-1.0)).collect();
    assert!(shares.windows(2).all(|w| w[0] >= w[1]) && shares[0] > 0.05, "{shares:?}");
    assert!(held.iter().any(|c| c["kind"] == "under the skin" && c["what"] == "biceps.L"), "{held:?}");
    let (faces, mesh) =
        (cover["retained_share"].as_f64().unwrap_or(0.0), v["surface_retained_area_fraction"].as_f64().unwrap_or(1.0));
    assert!((faces - mesh).abs() < 0.01, "{faces} of the faces, {mesh} of the mesh");
    // The baked joint grids: within the 8 MiB budget, a box at every joint side, measured.
    let bytes = v["grid_memory_bytes"].as_u64().unwrap_or(0);
    assert!(bytes > 0 && bytes <= 8 << 20, "{bytes} bytes of grids");
    let boxes = v["boxes"].as_array().expect("boxes");
    assert!(boxes.iter().any(|b| b["for"].to_string().contains("leftLowerArm (child side)")), "{boxes:?}");
    assert_eq!(boxes.iter().map(|b| b["bytes"].as_u64().unwrap_or(0)).sum::<u64>(), bytes);
    assert!(v["bake_ms"].as_f64().is_some_and(|ms| ms > 0.0));
    assert!(v["surface_error"]["mean_mm"].as_f64().is_some_and(|mm| mm > 0.0 && mm < 1.0));
    let table = vistel(&["avatar", "inspect", "procedural", "--grid-sweep", "0.02,0.01"]);
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(text.contains("hand.L") && text.contains("field grids:") && text.contains("bake ms"), "{text}");
    assert!(text.contains("where the rest is held") && text.contains("leftUpperLeg (joint)"), "{text}");
    assert!(text.contains("chest–upperArm.L (within 0.12 m)") && text.contains("contacts inside an object:"), "{text}");
    let bad = vistel(&["avatar", "inspect", "/nonexistent.toml"]);
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("reading"));
    // Grids over the budget and unusable cells are refused with what to do.
    for (args, says) in [
        (&["--grid-budget-mib", "0.5"][..], "coarser cell"),
        (&["--grid-cell", "0"][..], "grid cell"),
        (&["--grid-sweep", "0.01,nan"][..], "grid cell"),
        (&["--grid-budget-mib=-1"][..], "--grid-budget-mib"),
    ] {
        let out = vistel(&[&["avatar", "inspect", "procedural"][..], args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{args:?}: {err}");
    }
    let _ = std::fs::remove_file(&json);
}

#[test]
fn mesh_export_is_readable_by_a_gltf_importer_and_watertight() {
    let dir = std::env::temp_dir().join(format!("vistel-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (glb, stats) = (dir.join("a.glb"), dir.join("a.json"));
    let out = vistel(&[
        "mesh",
        "--cpu",
        "--cell",
        "0.02",
        "--flex",
        "leftElbow=30",
        "--out",
        glb.to_str().expect("utf-8"),
        "--stats-json",
        stats.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (doc, buffers, _) = gltf::import(&glb).expect("a third-party glTF reader loads it");
    let mut vertices = 0;
    for mesh in doc.meshes() {
        for p in mesh.primitives() {
            let r = p.reader(|b| Some(&buffers[b.index()]));
            vertices += r.read_positions().expect("positions").count();
            assert!(r.read_normals().is_some() && r.read_colors(0).is_some() && r.read_indices().is_some());
        }
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("JSON");
    assert!(vertices > 1000);
    for o in s["objects"].as_array().expect("objects") {
        assert_eq!(o["watertight"], true, "{o}");
    }
    // What the paper's polygonization did: its attempts, no seam left open, and the share of
    // the surface that is retained faces (the body's `W`s as they are).
    let r = &s["regions"];
    assert!(r["attempts"].as_u64().is_some_and(|a| (1..=6).contains(&a)), "{r}");
    assert_eq!(r["open_seams"], 0, "{r}");
    assert!(r["points_sampled"].as_u64().is_some_and(|n| n > 1000), "{r}");
    assert!(r["retained_area_fraction"].as_f64().is_some_and(|f| f > 0.05 && f < 1.0), "{r}");
    let obj = dir.join("a.obj");
    assert!(
        vistel(&["mesh", "--cpu", "--cell", "0.03", "--method", "naive", "--out", obj.to_str().expect("utf-8")])
            .status
            .success()
    );
    assert!(std::fs::read_to_string(&obj).expect("obj").lines().any(|l| l.starts_with("f ")));
    // The default path: region grids evaluated from the baked field and extracted on the
    // GPU (lavapipe here), still closed.
    let gpu_stats = dir.join("gpu.json");
    let out = vistel(&[
        "mesh",
        "--adapter",
        "cpu",
        "--cell",
        "0.02",
        "--flex",
        "leftElbow=100",
        "--out",
        dir.join("gpu.obj").to_str().expect("utf-8"),
        "--stats-json",
        gpu_stats.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&gpu_stats).expect("stats")).expect("JSON");
    assert_eq!(s["path"], "gpu", "{s}");
    assert_eq!(s["gpu"]["cpu_fallbacks"], 0, "{s}");
    assert!(s["gpu"]["grid_points"].as_u64().unwrap_or(0) > 10_000, "{s}");
    for o in s["objects"].as_array().expect("objects") {
        assert_eq!(o["watertight"], true, "{o}");
    }
    let bad_grid =
        vistel(&["mesh", "--adapter", "cpu", "--grid-cell", "0", "--out", dir.join("g.glb").to_str().expect("utf-8")]);
    assert!(!bad_grid.status.success() && String::from_utf8_lossy(&bad_grid.stderr).contains("grid cell"));
    let bad_adapter = vistel(&["mesh", "--adapter", "quantum", "--out", "x.glb"]);
    assert!(String::from_utf8_lossy(&bad_adapter.stderr).contains("not an adapter choice"));
    let bad_ext = vistel(&["mesh", "--cpu", "--out", "x.stl"]);
    assert!(String::from_utf8_lossy(&bad_ext.stderr).contains(".obj or .glb"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn skin_report_shows_linear_blending_collapse_beside_the_implicit_model() {
    let dir = std::env::temp_dir().join(format!("vistel-skin-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let json = dir.join("report.json");
    let md = dir.join("report.md");
    let (json_s, md_s) = (json.to_str().expect("utf-8"), md.to_str().expect("utf-8"));
    let out = vistel(&[
        "skin-report",
        "--joints",
        "leftLowerArm",
        "--angles",
        "0:150:150",
        "--json",
        json_s,
        "--markdown",
        md_s,
        "--thumbnails",
        dir.join("thumbs").to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let row = |method: &str, deg: f64| {
        report["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .find(|r| r["method"] == method && r["degrees"].as_f64() == Some(deg))
            .cloned()
            .unwrap_or_else(|| panic!("no {method} row at {deg}°"))
    };
    let num = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} missing"));
    let (lbs, implicit) = (row("lbs", 150.0), row("implicit", 150.0));
    // The implicit model keeps the elbow's volume and never passes through itself ...
    // (Near the joint the contact bulge partly leaves the measuring ball, hence a few percent.)
    assert!(num(&implicit, "near_joint_volume_change_percent").abs() < 10.0, "{implicit}");
    assert!(num(&implicit, "volume_change_percent").abs() < 3.0, "{implicit}");
    assert_eq!(num(&implicit, "self_overlap_m3"), 0.0, "{implicit}");
    assert_eq!(num(&implicit, "penetration_depth_m"), 0.0, "{implicit}");
    assert_eq!(implicit["closed_manifold"], true);
    // ... while linear blending collapses the elbow into itself.
    assert!(num(&lbs, "near_joint_volume_change_percent") < -15.0, "{lbs}");
    assert!(
        num(&lbs, "near_joint_volume_change_percent")
            < 3.0 * num(&implicit, "near_joint_volume_change_percent").min(-1.0),
        "{lbs} vs {implicit}"
    );
    assert!(num(&lbs, "self_overlap_m3") > 1e-5, "{lbs}");
    // The forearm sinks centimetres into the upper arm (at most the arm's thickness).
    assert!((0.01..0.15).contains(&num(&lbs, "penetration_depth_m")), "{lbs}");
    assert_eq!(num(&row("lbs", 0.0), "penetration_depth_m"), 0.0, "nothing overlaps at rest");
    // LBS folds the skin at the crease; the implicit surface stays smooth there.
    assert!(
        num(&lbs, "largest_crease_degrees") > 2.0 * num(&implicit, "largest_crease_degrees"),
        "{lbs} vs {implicit}"
    );
    assert_eq!(num(&row("dqs", 0.0), "near_joint_volume_change_percent"), 0.0);
    // The hybrid's left elbow is the implicit model's: no collapse into itself there.
    let hybrid = row("hybrid", 150.0);
    assert!(num(&hybrid, "self_overlap_m3") < 0.5 * num(&lbs, "self_overlap_m3"), "{hybrid} vs {lbs}");
    assert!(num(&hybrid, "near_joint_volume_change_percent") > num(&lbs, "near_joint_volume_change_percent"));
    assert_eq!(hybrid["closed_manifold"], true);
    // One close-up per angle: LBS | DQS | hybrid | implicit, each showing the body, not alike.
    let img = image::open(dir.join("thumbs/leftLowerArm-150.png")).expect("thumbnail").to_rgba8();
    assert_eq!(img.dimensions(), (4 * 192, 144));
    let img = &img;
    let panel = |k: u32| -> Vec<u8> {
        (0..144u32).flat_map(|y| (0..192u32).flat_map(move |x| img.get_pixel(k * 192 + x, y).0)).collect()
    };
    let (l, i) = (panel(0), panel(3));
    let background = image::Rgba([l[0], l[1], l[2], l[3]]);
    let covered = l.chunks(4).filter(|p| *p != background.0).count();
    assert!(covered > 192 * 144 / 10, "the close-up shows little of the body: {covered} pixels");
    let differing = l.chunks(4).zip(i.chunks(4)).filter(|(a, b)| a != b).count();
    assert!(differing > 100, "LBS and implicit close-ups are nearly identical ({differing} pixels differ)");
    let table = std::fs::read_to_string(&md).expect("markdown");
    assert_eq!(table.lines().count(), 2 + 2 * 4, "{table}");

    // Bad requests are refused before any work, with the reason.
    for (args, want) in [
        (vec!["--joints", "leftElbowz"], "unknown joint"),
        (vec!["--joints", "leftLowerLeg", "--angles", "0:150:10"], "outside leftLowerLeg's flexion range"),
        (vec!["--angles", "0:90"], "FROM:TO:STEP"),
        (vec!["--angles", "0:90:0"], "STEP must be positive"),
    ] {
        let mut a = vec!["skin-report", "--json", json_s];
        a.extend(args);
        let out = vistel(&a);
        assert!(!out.status.success());
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(want),
            "{want}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = vistel(&["skin-report", "--joints", "leftLowerArm", "--json", "/nonexistent/dir/report.json"]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot be written"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn skin_report_over_a_motion_clip() {
    const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
    assert!(std::path::Path::new(CMU).exists(), "{CMU} is missing: install assimp-testmodels (scripts/ensure-deps.sh)");
    let json = std::env::temp_dir().join(format!("vistel-skin-motion-{}.json", std::process::id()));
    let json_s = json.to_str().expect("utf-8");
    let out =
        vistel(&["skin-report", "--motion", CMU, "--every", "1000", "--joints", "leftLowerArm", "--json", json_s]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    let rows = report["rows"].as_array().expect("rows");
    let frames: std::collections::BTreeSet<u64> = rows.iter().filter_map(|r| r["frame"].as_u64()).collect();
    assert_eq!(frames.into_iter().collect::<Vec<_>>(), vec![0, 1000, 2000]);
    assert_eq!(rows.len(), 3 * 4);
    for r in rows.iter().filter(|r| r["method"] == "implicit") {
        assert_eq!(r["self_overlap_m3"].as_f64(), Some(0.0), "{r}");
        assert!(r["volume_change_percent"].as_f64().expect("volume").abs() < 3.0, "{r}");
    }
    let out = vistel(&["skin-report", "--motion", CMU, "--every", "0", "--json", json_s]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--every 0"));
    let out = vistel(&["skin-report", "--motion", "/nonexistent.bvh", "--json", json_s]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/nonexistent.bvh"));
    let _ = std::fs::remove_file(&json);
}

/// `vistel bench` with `args` on tiny eyes (64×36) and coarse cells (4 cm), its report
/// written to `json` and read back (the run must succeed).
fn small_bench(args: &[&str], json: &std::path::Path) -> serde_json::Value {
    let path = json.to_str().expect("utf-8");
    let out = vistel(&[&["bench"][..], args, &["--size", "64x36", "--cell", "0.04", "--json", path]].concat());
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_str(&std::fs::read_to_string(json).expect("json")).expect("parses")
}

#[test]
fn bench_times_the_model_and_its_baselines_on_the_same_frames() {
    const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
    assert!(std::path::Path::new(CMU).exists(), "{CMU} is missing: install assimp-testmodels (scripts/ensure-deps.sh)");
    let dir = std::env::temp_dir().join(format!("vistel-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (json, plot) = (dir.join("bench.json"), dir.join("bench.png"));
    let (json_s, plot_s) = (json.to_str().expect("utf-8"), plot.to_str().expect("utf-8"));
    let r = small_bench(&["--participants", "1,2", "--frames", "2", "--warmup", "1", "--plot", plot_s], &json);
    assert!(r["adapter"].as_str().is_some_and(|a| !a.is_empty()));
    assert_eq!(r["motion"], CMU);
    assert_eq!(r["stereo"], "sbs");
    assert_eq!(r["links"], true);
    assert_eq!(r["reuse"], true, "region surfaces are kept unless --no-reuse");
    let runs = r["runs"].as_array().expect("runs");
    assert_eq!(runs.iter().map(|x| x["participants"].as_u64()).collect::<Vec<_>>(), vec![Some(1), Some(2)]);
    for run in runs {
        let n = run["participants"].as_f64().expect("n");
        for method in ["implicit", "lbs", "naive"] {
            let m = &run["methods"][method];
            let f = &m["frame_ms"];
            let q = |k: &str| f[k].as_f64().unwrap_or_else(|| panic!("{method} {k}: {m}"));
            assert!(0.0 < q("p50") && q("p50") <= q("p95") && q("p95") <= q("p99"), "{method}: {f}");
            assert_eq!(m["frames_ms"].as_array().map(Vec::len), Some(2), "{method}: two measured frames");
            // How many of them drew the room from the renderer's kept layer.
            assert!(m["room_layer_frames"].as_u64().is_some_and(|k| k <= 2), "{method}: {m}");
            // The stages add up to no more than the frame.
            let stages: f64 = ["pose", "field", "surface", "simplify", "upload", "render", "compose", "readback"]
                .iter()
                .map(|s| m["stages_ms"][s]["mean"].as_f64().unwrap_or_else(|| panic!("{method} {s}")))
                .sum();
            assert!(stages <= q("mean") * 1.01 + 0.1, "{method}: stages {stages} vs frame {}", q("mean"));
            assert!(m["stages_ms"]["render"]["p50"].as_f64() > Some(0.0));
            let tris = m["triangles"].as_f64().expect("triangles");
            assert!(tris > 2000.0 * n, "{method}: {tris} triangles for {n}");
        }
        let attempts = run["methods"]["implicit"]["attempts"].as_f64().expect("attempts");
        assert!((1.0..=6.0).contains(&attempts), "{attempts} attempts per participant");
        // The region grids asked for, and how many came back from the frame before.
        let grids = run["methods"]["implicit"]["region_grids"].as_u64().expect("region grids");
        let reused = run["methods"]["implicit"]["region_grids_reused"].as_u64().expect("reused");
        assert!(grids > 0 && reused <= grids, "{reused} of {grids} grids reused");
        // Skinning evaluates no field; the polygonizers do.
        assert_eq!(run["methods"]["lbs"]["stages_ms"]["field"]["p50"].as_f64(), Some(0.0));
        for method in ["implicit", "naive"] {
            assert!(run["methods"][method]["stages_ms"]["field"]["p50"].as_f64() > Some(0.0));
            assert!(run["methods"][method]["cells"].as_f64() > Some(0.0));
        }
        // The field samples: the naive grid's every point, the regions' only near them.
        let points = |m: &str| run["methods"][m]["points_sampled"].as_f64().unwrap_or_else(|| panic!("{m}: {run}"));
        assert!(points("naive") >= run["methods"]["naive"]["cells"].as_f64().unwrap_or(f64::MAX), "{run}");
        assert!(0.0 < points("implicit") && points("implicit") < points("naive"), "{run}");
        assert_eq!(points("lbs"), 0.0);
        for k in [
            "implicit_over_lbs_frame_p50",
            "naive_over_implicit_frame_p50",
            "naive_over_implicit_polygonization_p50",
            "naive_over_implicit_skins_p50",
        ] {
            assert!(run["ratios"][k].as_f64().is_some_and(|v| v > 0.0), "{k}: {}", run["ratios"]);
        }
        // The skins as drawn cost their geometry and the collapse for drawing.
        for method in ["implicit", "naive"] {
            let m = &run["methods"][method];
            let p = |k: &str| m[k]["mean"].as_f64().unwrap_or_else(|| panic!("{method} {k}"));
            let simplify = m["stages_ms"]["simplify"]["mean"].as_f64().expect("simplify");
            assert!((p("skins_ms") - p("geometry_ms") - simplify).abs() < 0.01, "{method}: {m}");
        }
    }
    let png = image::open(&plot).expect("the plot is a PNG").to_rgb8();
    assert_eq!(png.dimensions(), (2 * 520, 360), "one panel per participant count");
    // Drawn: the three methods' colours appear.
    for c in [[200u8, 60, 40], [40, 110, 200], [120, 120, 120]] {
        assert!(png.pixels().any(|p| p.0 == c), "no line of colour {c:?}");
    }
    // The model's region grids on the GPU (lavapipe here): the same report, and what the GPU did.
    let g = small_bench(
        &["--polygonizer", "gpu", "--no-links", "--participants", "2", "--frames", "1", "--warmup", "0"],
        &dir.join("gpu.json"),
    );
    assert_eq!(g["polygonizer"], "gpu");
    assert_eq!(g["links"], false, "--no-links");
    assert!(g["gpu_polygonizer"]["batches"].as_u64() >= Some(1), "{}", g["gpu_polygonizer"]);
    // At least one extraction per batch (more only where a batch outgrew its buffer).
    assert!(g["gpu_polygonizer"]["extractions"].as_u64() >= g["gpu_polygonizer"]["batches"].as_u64());
    assert_eq!(g["gpu_polygonizer"]["cpu_fallbacks"], 0);
    assert!(g["runs"][0]["methods"]["implicit"]["triangles"].as_f64() > Some(4000.0));
    assert_eq!(r["polygonizer"], "cpu");
    assert_eq!(r["pipeline"], false, "every stage in turn unless --pipeline");
    // The window client's way: the next frame's skins made on a worker while this one
    // renders. The frame still holds its render (and the upload); the skins overlap it.
    let p = small_bench(
        &["--pipeline", "--participants", "1", "--frames", "2", "--warmup", "1"],
        &dir.join("pipeline.json"),
    );
    assert_eq!(p["pipeline"], true);
    for method in ["implicit", "lbs", "naive"] {
        let m = &p["runs"][0]["methods"][method];
        assert_eq!(m["frames_ms"].as_array().map(Vec::len), Some(2), "{method}: {m}");
        let mean = |k: &str| m["stages_ms"][k]["mean"].as_f64().unwrap_or_else(|| panic!("{method} {k}: {m}"));
        let frame = m["frame_ms"]["mean"].as_f64().expect("frame");
        assert!(frame * 1.01 + 0.1 >= mean("render") + mean("upload"), "{method}: {m}");
        assert!(m["triangles"].as_f64() > Some(2000.0), "{method}: the skins made on the worker are drawn");
    }
    assert!(p["runs"][0]["methods"]["implicit"]["stages_ms"]["field"]["p50"].as_f64() > Some(0.0));
    // Bad input: a clear error before any work.
    let nowhere = "/nonexistent/dir/bench.json";
    for (args, says) in [
        (&["bench", "--frames", "0", "--json", json_s][..], "--frames 0"),
        (&["bench", "--participants", "0", "--json", json_s][..], "1 to 16"),
        (&["bench", "--participants", "4,17", "--json", json_s][..], "--participants 17"),
        (&["bench", "--participants", "x", "--json", json_s][..], "invalid"),
        (&["bench", "--cell", "0", "--json", json_s][..], "--cell"),
        (&["bench", "--grid-cell", "0.5", "--json", json_s][..], "--grid-cell"),
        (&["bench", "--json", nowhere][..], nowhere),
        (&["bench", "--json", json_s, "--plot", "/nonexistent/plot.png"][..], "/nonexistent/plot.png"),
        (&["bench", "--json", json_s, "--motion", "/nonexistent.bvh"][..], "/nonexistent.bvh"),
        (&["bench", "--json", json_s, "--stereo", "holo"][..], "holo"),
        (&["bench", "--json", json_s, "--adapter", "tpu"][..], "tpu"),
        (&["bench", "--json", json_s, "--polygonizer", "abacus"][..], "abacus"),
        (&["bench", "--size", "0x3", "--json", json_s][..], "between 1x1"),
    ] {
        let out = vistel(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn settings_persist_in_the_config_file_and_bad_ones_are_explained() {
    let dir = std::env::temp_dir().join(format!("vistel-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("settings").join("config.toml");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_vistel")).args(args).env("VISTEL_CONFIG", &file).output().expect("runs")
    };
    let text = |o: &std::process::Output| {
        format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
    };
    let out = run(&["config", "path"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), file.to_str().expect("utf-8"));
    for (k, v) in [("room", "standup"), ("ipd", "0.065"), ("server", "127.0.0.1:1"), ("stereo", "anaglyph")] {
        let out = run(&["config", "set", k, v]);
        assert!(out.status.success(), "{k}: {}", text(&out));
    }
    let shown = text(&run(&["config", "show"]));
    assert!(shown.contains("room = \"standup\"") && shown.contains("ipd = 0.065"), "{shown}");
    assert!(std::fs::read_to_string(&file).expect("written").contains("stereo = \"anaglyph\""));
    for (args, says) in [
        (&["config", "set", "ipd", "wide"][..], "not a number"),
        (&["config", "set", "hz", "500"][..], "outside"),
        (&["config", "set", "colour", "red"][..], "the settings are: name, server"),
        (&["config", "set", "stereo", "holo"][..], "holo"),
    ] {
        let out = run(args);
        assert!(!out.status.success(), "{args:?}");
        assert!(text(&out).contains(says), "{args:?}: {}", text(&out));
    }
    // A remembered avatar is used when --avatar is not given (here one that does not exist).
    assert!(run(&["config", "set", "avatar", "/nonexistent/me.toml"]).status.success());
    let out = run(&["demo", "--headless", "--frames", "1", "--out", dir.join("frames").to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(text(&out).contains("reading the avatar /nonexistent/me.toml"), "{}", text(&out));
    assert!(run(&["config", "unset", "avatar"]).status.success());
    assert!(run(&["config", "unset", "room"]).status.success());
    assert!(!text(&run(&["config", "show"])).contains("room"));
    // `join` takes what its flags leave out from the settings: here the room is missing.
    let out = run(&["join", "--token", "t", "--fingerprint", "00", "--seconds", "1"]);
    assert!(!out.status.success());
    assert!(text(&out).contains("no room given") && text(&out).contains("vistel config set room"), "{}", text(&out));
    // A broken file is named, with what to do; nothing panics.
    std::fs::write(&file, "room = [\n").expect("writes");
    for args in [&["config", "show"][..], &["join", "--token", "t"][..]] {
        let out = run(args);
        assert!(!out.status.success(), "{args:?}");
        let t = text(&out);
        assert!(t.contains("is not valid") && t.contains(file.to_str().expect("utf-8")), "{args:?}: {t}");
        assert!(!t.contains("panicked"), "{t}");
    }
    std::fs::write(&file, "ipd = 3.0\n").expect("writes");
    assert!(text(&run(&["config", "show"])).contains("outside"));
    // Without VISTEL_CONFIG the file lives in the user's config directory.
    let out = Command::new(env!("CARGO_BIN_EXE_vistel"))
        .args(["config", "path"])
        .env_remove("VISTEL_CONFIG")
        .env("XDG_CONFIG_HOME", &dir)
        .output()
        .expect("runs");
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), dir.join("vistel/config.toml").to_str().expect("utf-8"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_command_and_flag_is_documented_in_help() {
    let help = |args: &[&str]| String::from_utf8(vistel(args).stdout).expect("utf-8");
    let commands: Vec<String> = help(&["-h"])
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    assert!(commands.len() >= 11, "{commands:?}");
    let mut pages = vec![vec![]];
    for c in &commands {
        pages.push(vec![c.clone()]);
        // Nested commands (avatar, config) list their own.
        let text = help(&[c.as_str(), "-h"]);
        if text.contains("Commands:") {
            for l in
                text.lines().skip_while(|l| !l.starts_with("Commands:")).skip(1).take_while(|l| l.starts_with("  "))
            {
                if let Some(sub) = l.split_whitespace().next().filter(|s| *s != "help") {
                    pages.push(vec![c.clone(), sub.to_string()]);
                }
            }
        }
    }
    let mut checked = 0;
    for page in &pages {
        let mut args: Vec<&str> = page.iter().map(String::as_str).collect();
        args.push("-h");
        let text = help(&args);
        assert!(text.contains("Usage:"), "{args:?}: {text}");
        let lines: Vec<&str> = text.lines().collect();
        let mut section = "";
        for (i, line) in lines.iter().enumerate() {
            if !line.starts_with(' ') {
                section = line;
                continue;
            }
            let indent = line.len() - line.trim_start().len();
            let t = line.trim_start();
            let is_entry = match section {
                "Options:" => t.starts_with('-'),
                "Arguments:" => t.starts_with('[') || t.starts_with('<'),
                "Commands:" => indent == 2,
                _ => false,
            };
            if !is_entry {
                continue;
            }
            // `  --flag <VALUE>  what it does`, or the description on the next, deeper line.
            let inline = t.split_once("  ").is_some_and(|(_, d)| !d.trim().is_empty());
            let below = lines.get(i + 1).is_some_and(|n| {
                let ni = n.len() - n.trim_start().len();
                ni > indent && !n.trim().is_empty() && !n.trim_start().starts_with('-')
            });
            assert!(inline || below, "`vistel {}`: `{t}` has no description", page.join(" "));
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} options and commands checked");
}

/// `vistel demo --headless --frames 2 --fps 10` with `args`, its frames in a fresh folder
/// `vistel-<name>-<pid>` (settings beside it): the folder and what the demo printed, after
/// checking it succeeded.
fn headless_demo(name: &str, args: &[&str]) -> (std::path::PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("vistel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_vistel"))
        .args(["demo", "--headless", "--frames", "2", "--fps", "10", "--out", dir.to_str().expect("utf-8")])
        .args(args)
        .env("VISTEL_CONFIG", dir.with_extension("toml"))
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    (dir, stdout)
}

#[test]
fn the_demo_runs_headless_through_the_network_and_writes_its_frames() {
    let (dir, stdout) = headless_demo("demo", &["--skinning", "lbs", "--size", "192x108", "--stereo", "separate"]);
    // Everyone arrived through the in-process server: you and three bots.
    assert!(stdout.contains("4 participants (You, Grace, Alan, Edsger)"), "{stdout}");
    for f in ["frame-0000-left.png", "frame-0000-right.png", "frame-0001-left.png", "frame-0001-right.png"] {
        let img = image::open(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")).to_rgb8();
        assert_eq!(img.dimensions(), (192, 108), "{f}");
    }
    // The two eyes differ (stereo), and the frames differ (the bots move, the camera orbits).
    let px = |f: &str| image::open(dir.join(f)).expect("reads").to_rgb8().into_raw();
    assert_ne!(px("frame-0000-left.png"), px("frame-0000-right.png"));
    assert_ne!(px("frame-0000-left.png"), px("frame-0001-left.png"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_demo_polygonizes_its_joint_regions_on_the_gpu_when_asked() {
    // `--polygonizer gpu` on lavapipe (`auto` picks the CPU there): the skins' regions made
    // on the GPU, every seam closed, the frames drawn.
    let (dir, stdout) = headless_demo("demo-gpu", &["--polygonizer", "gpu", "--size", "160x90", "--stereo", "mono"]);
    assert!(
        stdout.contains("joint regions polygonized on the GPU (") && stdout.contains(", 0 seams left open"),
        "{stdout}"
    );
    for f in ["frame-0000.png", "frame-0001.png"] {
        let img = image::open(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")).to_rgb8();
        assert_eq!(img.dimensions(), (160, 90), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn window_commands_without_a_display_say_what_to_do() {
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_vistel"))
            .args(args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .env("VISTEL_CONFIG", std::env::temp_dir().join("vistel-no-display.toml"))
            .output()
            .expect("runs")
    };
    for args in [&["demo", "--seconds", "1"][..], &["join", "127.0.0.1:9", "--room", "r", "--fingerprint", "f"]] {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail without a display");
        assert!(err.contains("--headless") && !err.contains("panicked"), "{args:?}: {err}");
    }
    // Bad demo flags are refused before anything starts.
    for (args, says) in [
        (&["demo", "--headless", "--frames", "0"][..], "--frames"),
        (&["demo", "--headless", "--fps", "0"], "--fps"),
        (&["demo", "--bots", "16"], "16"),
        (&["demo", "--cell", "2"], "--cell"),
        (&["demo", "--skinning", "magic"], "implicit or lbs"),
        (&["demo", "--motion", "vmc:x"], "VMC port"),
        (&["demo", "--polygonizer", "quantum"], "auto, cpu, gpu"),
        (&["join", "--headless", "127.0.0.1:9", "--room", "r", "--fingerprint", "f"], "--token"),
    ] {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
