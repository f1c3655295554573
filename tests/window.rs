//! The real meeting window under Xvfb: start `vistel join` (window mode) against a loopback
//! server with a bot in the room, take a screenshot of the X display with `xwd`, and check
//! that the room and the participants are drawn — the screenshot's view of the room is
//! compared with a headless render of the same room and camera without participants: it
//! matches where nobody sits, and differs where the two participants sit.
//!
//! Needs Debian's `xvfb` and `x11-apps` (xwd); `scripts/test.sh` installs them.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use vistel::live::{JoinRequest, LiveMeeting, MotionSpec};
use vistel_avatar::{Body, BodyParams};
use vistel_gpu::{AdapterPreference, GpuContext, SceneRenderer, StereoMode};
use vistel_net::token::{Grant, issue};
use vistel_net::{RoomServer, ServerConfig};

const SECRET: &[u8] = b"window-test-secret-0123456789abcdef";
const W: u32 = 800;
const H: u32 = 500;

/// Kills the child when dropped (a failing assertion must not leave Xvfb running).
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn need(tool: &str, package: &str) {
    let found =
        Command::new("sh").arg("-c").arg(format!("command -v {tool}")).output().is_ok_and(|o| o.status.success());
    assert!(found, "`{tool}` is missing: install Debian's {package} (scripts/test.sh installs it)");
}

/// Starts Xvfb on a free display number; returns it with its guard.
fn xvfb() -> (String, Guard) {
    need("Xvfb", "xvfb");
    for n in (90 + std::process::id() % 50)..200 {
        if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() || Path::new(&format!("/tmp/.X{n}-lock")).exists() {
            continue;
        }
        let child = Command::new("Xvfb")
            .args([format!(":{n}").as_str(), "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb starts");
        let guard = Guard(child);
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
                return (format!(":{n}"), guard);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    panic!("Xvfb did not come up on any display :90..:200");
}

/// The X display's contents as RGB rows (xwd's ZPixmap, 24-bit depth in 32-bit pixels).
fn screenshot(display: &str) -> (u32, u32, Vec<[u8; 3]>) {
    need("xwd", "x11-apps");
    let out = Command::new("xwd").args(["-root", "-silent", "-display", display]).output().expect("xwd runs");
    assert!(out.status.success(), "xwd failed: {}", String::from_utf8_lossy(&out.stderr));
    let d = out.stdout;
    let word = |i: usize| u32::from_be_bytes([d[4 * i], d[4 * i + 1], d[4 * i + 2], d[4 * i + 3]]);
    let (header, w, h, byte_order, bpp, bpl, ncolors) =
        (word(0), word(4), word(5), word(7), word(11), word(12), word(19));
    assert_eq!(bpp, 32, "expected 32 bits per pixel from xwd");
    let start = header as usize + 12 * ncolors as usize;
    let mut px = Vec::with_capacity((w * h) as usize);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let p = &d[start + y * bpl as usize + 4 * x..][..4];
            // LSB first: B, G, R, pad; MSB first: pad, R, G, B.
            px.push(if byte_order == 0 { [p[2], p[1], p[0]] } else { [p[1], p[2], p[3]] });
        }
    }
    (w, h, px)
}

#[test]
fn the_window_joins_a_loopback_meeting_and_draws_the_room_and_participants() {
    let (display, _x) = xvfb();
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    let server = rt
        .block_on(async { RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())) })
        .expect("server binds");
    let addr = server.local_addr().expect("addr").to_string();
    let fp = server.fingerprint().to_string();
    let expires = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_secs() + 3600;
    let token =
        |name: &str| issue(SECRET, &Grant { room: "window".into(), name: name.into(), expires }).expect("token");
    // A bot already in the room, publishing an avatar description that is no body at all.
    let body = Body::procedural(BodyParams::default()).expect("body");
    let request = JoinRequest {
        server: addr.clone(),
        room: "window".into(),
        fingerprint: fp.clone(),
        token: token("Bot"),
        motion: MotionSpec::Gestures,
        hz: 30,
        avatar: "[this is not\n a body".into(),
    };
    let mut bot = LiveMeeting::join(&request, &body).expect("the bot joins");
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s = stop.clone();
    let bot_thread = std::thread::spawn(move || {
        while !s.load(std::sync::atomic::Ordering::Relaxed) {
            bot.step(Instant::now());
            std::thread::sleep(Duration::from_millis(30));
        }
        bot.leave();
    });

    let config = std::env::temp_dir().join(format!("vistel-window-test-{}.toml", std::process::id()));
    let _ = std::fs::remove_file(&config);
    let child = Command::new(env!("CARGO_BIN_EXE_vistel"))
        .args(["join", &addr, "--room", "window", "--fingerprint", &fp, "--token", &token("Tester")])
        .args(["--stereo", "mono", "--size", &format!("{W}x{H}"), "--seconds", "150"])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .env("VISTEL_CONFIG", &config)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vistel starts");
    let mut app = Guard(child);
    let stdout = app.0.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    // Wait for the window to say it drew everyone.
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut lines = Vec::new();
    while Instant::now() < deadline {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(l) => {
                let done = l.starts_with("drew the room with 2 participants");
                lines.push(l);
                if done {
                    break;
                }
            }
            Err(_) => {
                if let Ok(Some(status)) = app.0.try_wait() {
                    let mut err = String::new();
                    if let Some(mut e) = app.0.stderr.take() {
                        let _ = std::io::Read::read_to_string(&mut e, &mut err);
                    }
                    panic!("vistel exited ({status}) before drawing:\n{}\n{err}", lines.join("\n"));
                }
            }
        }
    }
    assert!(
        lines.iter().any(|l| l.starts_with("drew the room with 2 participants: Tester, Bot")),
        "the window never drew both participants:\n{}",
        lines.join("\n")
    );
    // A few more frames so the newest meshes are on screen, then the screenshot.
    std::thread::sleep(Duration::from_secs(3));
    let (sw, sh, shot) = screenshot(&display);
    assert!(sw >= W && sh >= H, "screen {sw}x{sh}");

    // The same room, camera and size rendered headless, without participants.
    let ctx = GpuContext::headless(AdapterPreference::Cpu).expect("lavapipe");
    let names = vec!["Tester".to_string(), "Bot".to_string()];
    let room = vistel::meeting::room_scene(&names);
    let mut renderer = SceneRenderer::new(&ctx, &room.scene).expect("renderer");
    let ui = vistel::ui::UiState::default();
    let vistel::ui::CameraMode::Orbit { yaw, pitch, distance } = ui.camera else { panic!("orbit by default") };
    let rig = ui.stereo.rig(vistel::meeting::orbit_camera(yaw, pitch, distance), W, H);
    let (images, _) = renderer.render(&ctx, &rig, StereoMode::Mono, W, H).expect("renders");
    let empty = &images[0];

    // Compare the part of the window the controls leave free (below the status bar, left
    // of the side panel).
    let (x0, x1, y0, y1) = (0u32, W - 340, 40u32, H);
    let (mut same, mut differ, mut total) = (0usize, 0usize, 0usize);
    let mut diffs = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            let a = shot[(y * sw + x) as usize];
            let i = ((y * W + x) * 4) as usize;
            let b = [empty.rgba[i], empty.rgba[i + 1], empty.rgba[i + 2]];
            let d = (0..3).map(|c| (a[c] as i32 - b[c] as i32).abs()).max().unwrap_or(0);
            diffs.push(d);
            total += 1;
            if d <= 8 {
                same += 1;
            } else if d >= 40 {
                differ += 1;
            }
        }
    }
    diffs.sort_unstable();
    let median = diffs[diffs.len() / 2];
    let (same_f, differ_f) = (same as f64 / total as f64, differ as f64 / total as f64);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let save = |name: &str, w: u32, h: u32, rgb: Vec<u8>| {
        let _ = image::save_buffer(dir.join(name), &rgb, w, h, image::ColorType::Rgb8);
    };
    let ok = median <= 4 && same_f >= 0.5 && differ_f >= 0.03;
    if !ok {
        save("window-actual.png", sw, sh, shot.iter().flatten().copied().collect());
        save("window-empty-room.png", W, H, empty.rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect());
    }
    println!(
        "window vs headless empty room: median difference {median}, {:.1}% of pixels the same, {:.1}% clearly \
         different (the participants)",
        100.0 * same_f,
        100.0 * differ_f
    );
    assert!(ok, "median {median}, same {same_f:.3}, different {differ_f:.3}; images in {}", dir.display());

    // The server goes away: the window keeps running (reconnecting).
    server.close();
    std::thread::sleep(Duration::from_secs(2));
    assert!(app.0.try_wait().expect("waits").is_none(), "the window must survive the server going away");
    let _ = app.0.kill();
    let _ = app.0.wait();
    let mut err = String::new();
    if let Some(mut e) = app.0.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    assert!(err.contains("Bot's avatar is unusable"), "the corrupt avatar is reported: {err}");
    assert!(!err.contains("panicked"), "{err}");
    drop(app);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = bot_thread.join();
}
