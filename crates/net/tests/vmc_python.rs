//! The VMC receiver driven by a real third-party peer: Python's `python-osc` sends what a
//! tracker sends (status, time, root, bones in a bundle, blend shapes) plus garbage.

use glam::{Quat, Vec3};
use std::process::Command;
use std::time::{Duration, Instant};
use vistel_humanoid::Bone;
use vistel_net::VmcReceiver;
use vistel_net::vmc::rotation_from_unity;

const SENDER: &str = r#"
import sys
from pythonosc import udp_client, osc_bundle_builder, osc_message_builder
c = udp_client.SimpleUDPClient("127.0.0.1", int(sys.argv[1]))
c.send_message("/VMC/Ext/OK", 1)
c.send_message("/VMC/Ext/T", 12.5)
c.send_message("/VMC/Ext/Root/Pos", ["root", 0.1, 0.9, 0.3, 0.0, 0.38268343, 0.0, 0.92387953])
b = osc_bundle_builder.OscBundleBuilder(osc_bundle_builder.IMMEDIATELY)
for name, q in [("LeftLowerArm", (0.0, 0.0, 0.6, 0.8)), ("Head", (0.1, 0.2, 0.3, 0.9273618))]:
    m = osc_message_builder.OscMessageBuilder(address="/VMC/Ext/Bone/Pos")
    m.add_arg(name)
    for v in (0.0, 0.1, 0.0) + q:
        m.add_arg(float(v))
    b.add_content(m.build())
c.send(b.build())
c.send_message("/VMC/Ext/Blend/Val", ["A", 0.7])
c.send_message("/VMC/Ext/Blend/Apply", [])
# Garbage: integers where floats belong, an unknown bone, an address we do not use.
c.send_message("/VMC/Ext/Bone/Pos", ["Hips", 1, 2, 3, 4, 5, 6, 7])
c.send_message("/VMC/Ext/Bone/Pos", ["Tail", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
c.send_message("/VMC/Ext/Cam", ["cam", 0.0])
c.send_message("/VMC/Ext/OK", "fine")
"#;

#[test]
fn python_osc_drives_the_receiver() {
    let rx = VmcReceiver::bind("127.0.0.1:0").expect("binds a UDP port");
    let status = Command::new("python3")
        .args(["-c", SENDER, &rx.port().to_string()])
        .status()
        .unwrap_or_else(|e| panic!("python3 is needed for this test ({e}); scripts/test.sh installs python-osc"));
    assert!(
        status.success(),
        "the python-osc sender failed: is python-osc installed? (pip install python-osc; scripts/test.sh does)"
    );
    let deadline = Instant::now() + Duration::from_secs(5);
    let s = loop {
        let s = rx.state();
        if s.applied + s.ignored + s.dropped >= 11 || Instant::now() > deadline {
            break s;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(s.ok, Some(1));
    assert_eq!(s.time, Some(12.5));
    assert_eq!(s.applied, 7, "{s:?}");
    assert_eq!(s.ignored, 1);
    assert_eq!(s.dropped, 3);
    assert!((s.root_position - Vec3::new(0.1, 0.9, -0.3)).length() < 1e-6);
    // Unity yaw of +45° about Y becomes −45° about Y after the Z mirror.
    let yaw = s.root_rotation * Vec3::Z;
    assert!((yaw - Quat::from_rotation_y(-45f32.to_radians()) * Vec3::Z).length() < 1e-5, "{yaw}");
    let elbow = s.rotations[Bone::LeftLowerArm.index()];
    assert!(elbow.angle_between(rotation_from_unity(0.0, 0.0, 0.6, 0.8)) < 1e-6);
    assert!(elbow.angle_between(Quat::IDENTITY) > 1.0);
    assert!((s.blend.get("A").copied().unwrap_or(0.0) - 0.7).abs() < 1e-6);
    assert_eq!(s.rotations[Bone::Hips.index()], Quat::IDENTITY, "the integer-typed message was dropped");
    let sent: Vec<Bone> = vistel_humanoid::ALL.into_iter().filter(|b| s.sent[b.index()]).collect();
    assert_eq!(sent, vec![Bone::Head, Bone::LeftLowerArm], "only the bones sent are marked");
}

#[test]
fn garbage_datagrams_are_counted_not_fatal() {
    let mut s = vistel_net::VmcState::default();
    for bytes in [&b""[..], b"hello", b"/VMC", b"#bundle\0\0\0\0\0\0\0\0\0\0\0\0\xff\xff\xff\xff", b"/a\0\0,zz\0"] {
        s.apply_packet(bytes);
    }
    assert_eq!(s.dropped, 5);
    assert_eq!(s.applied, 0);
}
