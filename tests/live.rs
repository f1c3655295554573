//! A live meeting from the client's side: our avatar driven by a real VMC sender
//! (python-osc), poses re-seated, avatars and link statistics through a loopback server.

use std::process::Command;
use std::time::{Duration, Instant};
use vistel::live::{DemoOptions, JoinRequest, LiveMeeting, LocalMotion, MotionSpec, sender_base};
use vistel_avatar::{Body, BodyParams};
use vistel_humanoid::Bone;

const SENDER: &str = r#"
import sys, time
from pythonosc import udp_client
c = udp_client.SimpleUDPClient("127.0.0.1", int(sys.argv[1]))
for _ in range(20):
    c.send_message("/VMC/Ext/OK", 1)
    # Unity quaternion (x, y, z, w): the left elbow bent, as a tracker reports it.
    c.send_message("/VMC/Ext/Bone/Pos", ["LeftLowerArm", 0.0, 0.1, 0.0, 0.0, 0.0, 0.6, 0.8])
    c.send_message("/VMC/Ext/Bone/Pos", ["Tail", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    time.sleep(0.01)
"#;

#[test]
fn a_vmc_sender_drives_our_avatar_and_untracked_bones_stay_seated() {
    let body = Body::procedural(BodyParams::default()).expect("body");
    let motion = LocalMotion::new(&MotionSpec::Vmc(0), &body, 1).expect("listens");
    let port = motion.vmc_port().expect("a VMC source");
    let status = Command::new("python3").args(["-c", SENDER, &port.to_string()]).status().expect("python3 runs");
    assert!(status.success(), "the python-osc sender failed: is python-osc installed? (scripts/test.sh installs it)");
    let deadline = Instant::now() + Duration::from_secs(5);
    let base = sender_base(&body).expect("seated");
    let elbow = Bone::LeftLowerArm.index();
    let pose = loop {
        let p = motion.pose(1.0).expect("pose");
        if p.rotations[elbow].angle_between(base.rotations[elbow]) > 0.1 || Instant::now() > deadline {
            break p;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let want = vistel_net::vmc::rotation_from_unity(0.0, 0.0, 0.6, 0.8);
    assert!(pose.rotations[elbow].angle_between(want) < 1e-5, "the tracked elbow follows the sender");
    // Bones the sender never mentioned keep the seated pose (no T-pose arm, legs seated).
    for b in [Bone::RightLowerArm, Bone::RightUpperArm, Bone::LeftUpperLeg, Bone::Head] {
        assert_eq!(pose.rotations[b.index()], base.rotations[b.index()], "{b:?}");
    }
    assert!(motion.describe().contains("dropped"), "{}", motion.describe());
}

#[test]
fn the_demo_room_relays_everyone_with_avatars_links_and_pings() {
    let body = Body::procedural(BodyParams::default()).expect("body");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/body/procedural.toml"))
        .expect("the body file");
    let opts = DemoOptions { bots: 2, bot_clip: None, avatar: text.clone(), ..Default::default() };
    let mut demo = LiveMeeting::demo(&opts, &body).expect("the demo starts");
    assert!(demo.hosts_server());
    let deadline = Instant::now() + Duration::from_secs(10);
    let snap = loop {
        let s = demo.step(Instant::now());
        let ready = s.participants.len() == 3
            && s.participants.iter().all(|p| p.pose.is_some())
            && s.participants.iter().filter(|p| !p.me).all(|p| p.link.received > 3 && p.ping_ms.is_some());
        if ready || Instant::now() > deadline {
            break s;
        }
        std::thread::sleep(Duration::from_millis(30));
    };
    assert_eq!(snap.names(), vec!["You", "Grace", "Alan"], "{:?}", snap.participants);
    assert!(snap.participants[0].me && snap.participants.iter().skip(1).all(|p| !p.me));
    for p in &snap.participants[1..] {
        assert!(p.pose.is_some() && p.link.received > 3 && p.ping_ms.is_some(), "{p:?}");
        assert!(p.link.bytes_per_second > 0.0 || p.link.bytes > 0);
    }
    // Our avatar description is the body file's text (what the others are sent).
    assert_eq!(snap.participants[0].avatar.as_deref(), Some(text.as_str()));
    // Poses are re-seated: each participant's root is on their own chair.
    let seats = vistel_scene::room::seats(3);
    let poses: Vec<_> = snap
        .participants
        .iter()
        .zip(&seats)
        .enumerate()
        .map(|(k, (p, seat))| vistel::live::on_seat(&body, seat, k, p.pose.as_ref()).expect("seated"))
        .collect();
    for (p, seat) in poses.iter().zip(&seats) {
        let hips = p.root_position + p.root_rotation * body.skeleton.joints()[0].offset;
        assert!((hips - seat.hips).length() < 0.1, "hips {hips} vs seat {}", seat.hips);
    }
    demo.leave();
    // A refused join says why.
    let bad = JoinRequest {
        server: "127.0.0.1:9".into(),
        room: "r".into(),
        fingerprint: "00".into(),
        token: "not-a-token".into(),
        motion: MotionSpec::Gestures,
        hz: 30,
        avatar: "procedural".into(),
    };
    let t = Instant::now();
    let e = LiveMeeting::join(&bad, &body).err().map(|e| format!("{e:#}")).unwrap_or_default();
    assert!(e.contains("joining room `r`") && e.contains("no answer from 127.0.0.1:9"), "{e}");
    assert!(t.elapsed() < Duration::from_secs(8), "a dead address fails within the connect timeout");
}
