//! A meeting from the command line: `vistel server`, tokens from `vistel token`, two
//! headless `vistel join` bots that see each other; a refused token exits non-zero with a
//! clear message.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn vistel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vistel"))
}

#[test]
fn two_bots_meet_through_a_server() {
    let dir = std::env::temp_dir().join(format!("vistel-meeting-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let secret = dir.join("secret");
    std::fs::write(&secret, "meeting-cli-test-secret-123456").expect("writes");
    let s = secret.to_str().expect("utf-8");
    let mut server = vistel()
        .args(["server", "--bind", "127.0.0.1:0", "--secret-file", s, "--seconds", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("starts the server");
    let mut lines = BufReader::new(server.stdout.take().expect("stdout")).lines();
    let addr = lines.next().expect("a line").expect("utf-8").rsplit(' ').next().expect("address").to_string();
    let fp = lines.next().expect("a line").expect("utf-8").rsplit(' ').next().expect("fingerprint").to_string();
    let token = |name: &str, room: &str| {
        let out = vistel().args(["token", "--secret-file", s, "--room", room, "--name", name]).output().expect("token");
        String::from_utf8(out.stdout).expect("utf-8").trim().to_string()
    };
    // `vistel join` into the standup room with `tok`, for `seconds`.
    let join = |tok: &str, seconds: &str| {
        let mut c = vistel();
        c.args([
            "join",
            &addr,
            "--room",
            "standup",
            "--token",
            tok,
            "--fingerprint",
            &fp,
            "--headless",
            "--seconds",
            seconds,
        ]);
        c
    };
    let bot = |name: &str, tok: String| {
        join(&tok, "3")
            .arg("--name")
            .arg(name)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts a bot")
    };
    let a = bot("Ada", token("Ada", "standup"));
    let b = bot("Grace", token("Grace", "standup"));
    let (a, b) = (a.wait_with_output().expect("ada"), b.wait_with_output().expect("grace"));
    let (ta, tb) = (String::from_utf8_lossy(&a.stdout), String::from_utf8_lossy(&b.stdout));
    assert!(
        a.status.success() && b.status.success(),
        "{ta}\n{}\n{tb}\n{}",
        String::from_utf8_lossy(&a.stderr),
        String::from_utf8_lossy(&b.stderr)
    );
    assert!(ta.contains("joined `standup` as `Ada`"), "{ta}");
    assert!(ta.contains("Grace") && tb.contains("Ada"), "they see each other:\n{ta}\n{tb}");
    assert!(ta.contains("saw poses from 1 participant") || tb.contains("saw poses from 1 participant"), "{ta}\n{tb}");
    // Refused: a token for another room.
    let refused = join(&token("Eve", "retro"), "1").output().expect("runs");
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "a wrong-room token must fail");
    assert!(err.contains("refused") && err.contains("retro"), "{err}");
    // A wrong address fails quickly with a message.
    let bad = vistel()
        .args(["join", "no-such-host.invalid:1", "--headless", "--room", "r", "--token", "t", "--fingerprint", "00"])
        .output()
        .expect("runs");
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("cannot resolve"));
    let _ = server.kill();
    let _ = server.wait();
    let _ = std::fs::remove_dir_all(&dir);
}
