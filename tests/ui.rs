//! The meeting window's controls, driven through their accessibility tree with egui_kittest:
//! the join dialog, the participant list, stereo settings and keyboard shortcuts.

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use vistel::live::{Connection, MotionSpec, Participant, Snapshot};
use vistel::ui::{Action, UiState};
use vistel_gpu::StereoMode;
use vistel_net::{LinkStats, SampleKind};

/// Focuses the text field labelled `label` and types `text` into it.
/// (The token is a password field.)
fn type_into(h: &mut Harness<'static, UiState>, label: &str, text: &str) {
    let role = if label == "Token" { Role::PasswordInput } else { Role::TextInput };
    h.get_by_role_and_label(role, label).focus();
    h.run();
    h.get_by_role_and_label(role, label).type_text(text);
    h.run();
}

fn harness(state: UiState) -> Harness<'static, UiState> {
    Harness::builder().with_size([1000.0, 700.0]).build_ui_state(|ui, s: &mut UiState| vistel::ui::show(ui, s), state)
}

#[test]
fn the_join_dialog_checks_its_fields_and_queues_a_join() {
    let mut h = harness(UiState::default());
    h.run();
    // Nothing filled in: a message, no join.
    h.get_by_label("Join").click();
    h.run();
    assert!(h.state().actions.is_empty());
    h.get_by_label_contains("the server address is empty");
    // A server without a port is refused with a hint.
    type_into(&mut h, "Server", "example.org");
    h.get_by_label("Join").click();
    h.run();
    h.get_by_label_contains("needs a port");
    assert!(h.state().actions.is_empty());
    // Everything filled in: the join is queued with what was typed.
    type_into(&mut h, "Server", ":4433");
    for (field, text) in [("Room", "standup"), ("Name", "Ada"), ("Token", "tok-123"), ("Fingerprint", "ab:cd")] {
        type_into(&mut h, field, text);
    }
    h.get_by_label("Join").click();
    // (A spinner turns while joining, so the UI never settles: step a few frames.)
    h.run_steps(3);
    let s = h.state();
    assert_eq!(s.actions.len(), 1, "{:?}", s.actions);
    let Action::Join(r) = &s.actions[0] else { panic!("{:?}", s.actions) };
    assert_eq!(
        (r.server.as_str(), r.room.as_str(), r.token.as_str(), r.fingerprint.as_str()),
        ("example.org:4433", "standup", "tok-123", "ab:cd")
    );
    assert_eq!(r.motion, MotionSpec::Gestures);
    assert!(s.join.joining && s.join.error.is_none());
}

#[test]
fn a_bad_motion_source_is_refused_in_the_dialog() {
    let mut state = UiState::default();
    state.join.server = "127.0.0.1:4433".into();
    state.join.room = "r".into();
    state.join.token = "t".into();
    state.join.fingerprint = "f".into();
    state.join.motion = "vmc:notaport".into();
    let mut h = harness(state);
    h.run();
    h.get_by_label("Join").click();
    h.run();
    h.get_by_label_contains("the VMC port must be a number");
    assert!(h.state().actions.is_empty());
}

fn participant(id: u16, name: &str, me: bool) -> Participant {
    Participant {
        id,
        name: name.into(),
        me,
        pose: Some(Default::default()),
        playback: Some(SampleKind::Interpolated),
        link: LinkStats::default(),
        ping_ms: Some(12),
        avatar: None,
    }
}

#[test]
fn the_participant_list_shows_ping_loss_rate_and_playback() {
    let mut grace = participant(7, "Grace", false);
    grace.ping_ms = Some(42);
    // Sequences 1 and 11 arrive: 9 lost of 11.
    grace.link.record(1, 100, 0.0);
    grace.link.record(11, 100, 0.1);
    grace.link.bytes_per_second = 2500.0;
    grace.playback = Some(SampleKind::Held);
    let mut alan = participant(9, "Alan", false);
    alan.pose = None;
    let state = UiState {
        in_meeting: true,
        snapshot: Some(Snapshot {
            connection: Connection::Connected { id: 3, name: "Ada".into(), rtt_ms: 12.0 },
            participants: vec![participant(3, "Ada", true), grace, alan],
            chat: vec![("Grace".into(), "hello everyone".into())],
            time: 10.0,
        }),
        ..Default::default()
    };
    let mut h = harness(state);
    h.run();
    h.get_by_label("Participants (3)");
    h.get_by_label("Ada (you)");
    h.get_by_label("Grace");
    h.get_by_label("42 ms");
    h.get_by_label("81.8%");
    h.get_by_label("2.5 kB/s");
    h.get_by_label("frozen");
    h.get_by_label("waiting");
    h.get_by_label("Grace: hello everyone");
    h.get_by_label_contains("as Ada, 12 ms to the server");
    // Reconnecting shows in the status bar.
    h.state_mut().snapshot.as_mut().expect("snapshot").connection =
        Connection::Reconnecting { attempt: 3, error: "timed out".into() };
    h.run();
    h.get_by_label("reconnecting");
    h.get_by_label_contains("attempt 3: timed out");
    // Leave, chat and gestures become actions.
    h.get_by_label("Wave (W)").click();
    h.run();
    h.get_by_label("Leave").click();
    h.run();
    assert_eq!(h.state().actions, vec![Action::Wave, Action::Leave]);
}

#[test]
fn stereo_settings_change_the_mode_and_the_projection() {
    let mut h = harness(UiState::default());
    h.run();
    assert_eq!(h.state().stereo.mode, StereoMode::Anaglyph);
    h.get_by_label("Mode").click();
    h.run();
    h.get_by_label("sbs-half").click();
    h.run();
    assert_eq!(h.state().stereo.mode, StereoMode::SideBySideHalf);
    h.get_by_label_contains("stereo: sbs-half");
    // Off-axis off: parallel axes, and the screen sliders are disabled.
    h.get_by_label("Off-axis for a physical screen").click();
    h.run();
    assert!(!h.state().stereo.off_axis);
    let rig = h.state().stereo.rig(vistel::meeting::overview_camera(), 640, 360);
    assert!(matches!(rig.projection, vistel_scene::StereoProjection::Parallel { .. }));
    assert!((rig.ipd - 0.063).abs() < 1e-6);
    // Keys 1–7 pick modes (no text field has the focus).
    h.key_press(egui::Key::Num2);
    h.run();
    assert_eq!(h.state().stereo.mode, StereoMode::SideBySide);
    h.key_press(egui::Key::Num1);
    h.run();
    assert_eq!(h.state().stereo.mode, StereoMode::Mono);
}

#[test]
fn level_of_detail_is_switched_and_tuned_in_the_view_settings() {
    let mut h = harness(UiState::default());
    h.run();
    assert_eq!(h.state().lod, Some(vistel::lod::DEFAULT_MAX_PIXELS));
    h.get_by_role_and_label(Role::Slider, "pixels per cell");
    h.get_by_label("Level of detail").click();
    h.run();
    assert_eq!(h.state().lod, None);
    assert!(h.query_by_role_and_label(Role::Slider, "pixels per cell").is_none(), "no slider while it is off");
    h.get_by_label("Level of detail").click();
    h.run();
    assert_eq!(h.state().lod, Some(vistel::lod::DEFAULT_MAX_PIXELS));
}

#[test]
fn the_joint_regions_are_moved_between_the_cpu_and_the_gpu_in_the_view_settings() {
    let mut h = harness(UiState { regions: "CPU".into(), ..UiState::default() });
    h.run();
    h.get_by_label_contains("joint regions polygonized on the CPU");
    // The one in use asks for nothing; the other queues the move (the window makes it and
    // says where they went).
    h.get_by_label("CPU").click();
    h.run();
    assert!(h.state().actions.is_empty());
    h.get_by_label("GPU").click();
    h.run();
    assert!(matches!(h.state().actions.as_slice(), [Action::Regions(true)]), "{:?}", h.state().actions);
    h.state_mut().actions.clear();
    h.state_mut().regions_on_gpu = true;
    h.run();
    h.get_by_label("CPU").click();
    h.run();
    assert!(matches!(h.state().actions.as_slice(), [Action::Regions(false)]), "{:?}", h.state().actions);
}

#[test]
fn keyboard_gestures_only_in_a_meeting_and_tab_hides_the_controls() {
    let mut h = harness(UiState::default());
    h.run();
    h.key_press(egui::Key::W);
    h.run();
    assert!(h.state().actions.is_empty(), "no gestures before joining");
    h.state_mut().in_meeting = true;
    for k in [egui::Key::W, egui::Key::N, egui::Key::S] {
        h.key_press(k);
        h.run();
    }
    assert_eq!(h.state().actions, vec![Action::Wave, Action::Nod, Action::Shake]);
    h.key_press(egui::Key::Tab);
    h.run();
    assert!(!h.state().show_panel);
    assert!(h.query_by_label("Stereo").is_none(), "the side panel is hidden");
    h.key_press(egui::Key::F1);
    h.run();
    assert!(h.state().show_perf);
    assert_eq!(h.query_all_by_label("Frame time").count(), 2, "the toggle and the overlay's title");
    h.get_by_label_contains("line 33 ms");
}
