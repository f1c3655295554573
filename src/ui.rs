//! The meeting window's controls (egui): the join dialog, the participant list with each
//! one's ping, loss and bandwidth, stereo and camera settings, gestures, chat, connection
//! state, and a performance overlay plotting frame time per stage.
//!
//! The UI only edits [`UiState`] and queues [`Action`]s; the window loop carries them out.
//! That keeps it testable without a window (`tests/ui.rs`, egui_kittest).

use crate::live::{Connection, JoinRequest, MotionSpec, Snapshot};
use crate::mesher::Skinning;
use std::collections::VecDeque;
use vistel_gpu::StereoMode;
use vistel_scene::{CameraPose, PhysicalScreen, StereoProjection, StereoRig};

/// What the user asked for; the window loop does it.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Join a meeting with these settings.
    Join(JoinRequest),
    /// Leave the meeting.
    Leave,
    /// Wave (W).
    Wave,
    /// Nod (N).
    Nod,
    /// Shake the head (S).
    Shake,
    /// Say something to the room.
    Say(String),
    /// Polygonize the implicit skins' joint regions on the GPU (true) or the CPU.
    Regions(bool),
}

/// The join dialog's fields.
#[derive(Debug, Clone, Default)]
pub struct JoinForm {
    /// `host:port`.
    pub server: String,
    /// Room name.
    pub room: String,
    /// Display name (must match the token's).
    pub name: String,
    /// Room token from the host.
    pub token: String,
    /// The server's certificate fingerprint.
    pub fingerprint: String,
    /// `gestures`, `vmc[:port]` or a BVH file.
    pub motion: String,
    /// `procedural`, a body file or a glTF figure (empty: procedural).
    pub avatar: String,
    /// Why the last attempt failed, shown under the form.
    pub error: Option<String>,
    /// A join is under way.
    pub joining: bool,
}

impl JoinForm {
    /// The request the fields describe, or what is wrong with them.
    pub fn request(&self) -> Result<JoinRequest, String> {
        let need = |v: &str, what: &str| {
            if v.trim().is_empty() { Err(format!("{what} is empty")) } else { Ok(v.trim().to_string()) }
        };
        let server = need(&self.server, "the server address")?;
        if !server.contains(':') {
            return Err(format!("the server address `{server}` needs a port: host:port"));
        }
        let motion_text = if self.motion.trim().is_empty() { "gestures" } else { self.motion.trim() };
        let motion: MotionSpec = motion_text.parse()?;
        let avatar_flag =
            if self.avatar.trim().is_empty() { crate::mesher::DEFAULT_AVATAR } else { self.avatar.trim() };
        let (avatar, _) = crate::mesher::load_avatar(avatar_flag).map_err(|e| format!("{e:#}"))?;
        Ok(JoinRequest {
            server,
            room: need(&self.room, "the room")?,
            fingerprint: need(&self.fingerprint, "the fingerprint")?,
            token: need(&self.token, "the token")?,
            motion,
            hz: 30,
            avatar,
        })
    }
}

/// Stereo display settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoSettings {
    /// Output layout.
    pub mode: StereoMode,
    /// Inter-pupillary distance, millimetres.
    pub ipd_mm: f32,
    /// Physical width of the screen, metres.
    pub screen_width_m: f32,
    /// Distance from the viewer to the screen, metres.
    pub viewer_distance_m: f32,
    /// Off-axis frusta through the physical screen (else parallel axes with a 50° field of
    /// view).
    pub off_axis: bool,
}

impl Default for StereoSettings {
    fn default() -> Self {
        StereoSettings {
            mode: StereoMode::Anaglyph,
            ipd_mm: 63.0,
            screen_width_m: PhysicalScreen::VISTEL_70_INCH.width,
            viewer_distance_m: 1.3,
            off_axis: true,
        }
    }
}

impl StereoSettings {
    /// The stereo rig for `camera` and eye images of `w × h`.
    pub fn rig(&self, camera: CameraPose, w: u32, h: u32) -> StereoRig {
        let aspect = w as f32 / h.max(1) as f32;
        let projection = if self.off_axis {
            StereoProjection::OffAxis(PhysicalScreen::with_aspect(
                self.screen_width_m.clamp(0.1, 20.0),
                aspect,
                self.viewer_distance_m.clamp(0.2, 20.0),
            ))
        } else {
            StereoProjection::Parallel { fov_y: 50f32.to_radians() }
        };
        StereoRig { pose: camera, ipd: self.ipd_mm.clamp(0.0, 100.0) / 1e3, projection, near: 0.05, far: 40.0 }
    }
}

/// Where the camera is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMode {
    /// From your own seat's eyes (your avatar is not drawn).
    Seat,
    /// Orbiting the table (drag with the right mouse button, scroll to zoom).
    Orbit {
        /// Around the vertical axis, radians.
        yaw: f32,
        /// Above the horizon, radians.
        pitch: f32,
        /// From the table's centre, metres.
        distance: f32,
    },
}

impl CameraMode {
    /// The orbit camera's starting place: behind the first seat, like the overview.
    pub const ORBIT: CameraMode = CameraMode::Orbit { yaw: 0.0, pitch: 0.27, distance: 2.6 };

    /// The same mode turned by `yaw` radians about the table (the seat view does not turn).
    pub fn turned(self, by: f32) -> CameraMode {
        match self {
            CameraMode::Orbit { yaw, pitch, distance } => CameraMode::Orbit { yaw: yaw + by, pitch, distance },
            CameraMode::Seat => CameraMode::Seat,
        }
    }

    /// Where the camera is: orbiting, or in the eyes of `me` (our avatar on our seat; the
    /// overview until we have one).
    pub fn pose(self, me: Option<&crate::mesher::Sitter>) -> vistel_scene::CameraPose {
        match (self, me) {
            (CameraMode::Orbit { yaw, pitch, distance }, _) => crate::meeting::orbit_camera(yaw, pitch, distance),
            (CameraMode::Seat, Some(s)) => crate::meeting::seat_camera(s.mesher.body(), &s.pose),
            (CameraMode::Seat, None) => crate::meeting::overview_camera(),
        }
    }
}

/// Per-stage times of one frame, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameSample {
    /// Polygonizing or skinning (the latest mesh batch; on the worker thread).
    pub mesh: f64,
    /// Uploading meshes.
    pub upload: f64,
    /// Shadow and eye passes.
    pub render: f64,
    /// Composing into the window and drawing the controls.
    pub compose: f64,
    /// The whole frame on the window thread.
    pub frame: f64,
}

/// The last frames' timings, for the overlay.
#[derive(Debug, Clone, Default)]
pub struct PerfHistory {
    /// Oldest first, at most [`PerfHistory::LEN`].
    pub frames: VecDeque<FrameSample>,
}

impl PerfHistory {
    /// Frames kept.
    pub const LEN: usize = 120;

    /// Adds a frame.
    pub fn push(&mut self, s: FrameSample) {
        if self.frames.len() == Self::LEN {
            self.frames.pop_front();
        }
        self.frames.push_back(s);
    }

    /// Median frame time (ms).
    pub fn median_frame(&self) -> Option<f64> {
        self.median(|f| f.frame)
    }

    /// Median of one stage's time (ms) over the frames kept.
    pub fn median(&self, stage: fn(&FrameSample) -> f64) -> Option<f64> {
        let mut v: Vec<f64> = self.frames.iter().map(stage).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    }
}

/// Everything the controls show and edit.
#[derive(Debug, Clone)]
pub struct UiState {
    /// The join dialog (shown while not in a meeting).
    pub join: JoinForm,
    /// Whether we are in a meeting.
    pub in_meeting: bool,
    /// The room as last seen.
    pub snapshot: Option<Snapshot>,
    /// Stereo settings.
    pub stereo: StereoSettings,
    /// Camera.
    pub camera: CameraMode,
    /// How skins are made.
    pub skinning: Skinning,
    /// Level of detail by projected size: the largest a participant's cell may appear
    /// (pixels); `None`: every participant at the finest cell.
    pub lod: Option<f32>,
    /// Show the side panel.
    pub show_panel: bool,
    /// Show the performance overlay.
    pub show_perf: bool,
    /// Frame timings.
    pub perf: PerfHistory,
    /// What drives our avatar (one line).
    pub motion: String,
    /// The adapter drawing the room.
    pub adapter: String,
    /// Where the implicit skins' joint regions are polygonized (`CPU`, `GPU (name)`).
    pub regions: String,
    /// Whether that is a GPU (the side panel's choice shows it; choosing queues
    /// [`Action::Regions`]).
    pub regions_on_gpu: bool,
    /// The chat line being typed.
    pub chat_input: String,
    /// Errors and notices, newest last (at most 8).
    pub messages: Vec<String>,
    /// Actions queued for the window loop.
    pub actions: Vec<Action>,
}

impl Default for UiState {
    fn default() -> Self {
        UiState {
            join: JoinForm { motion: "gestures".into(), ..Default::default() },
            in_meeting: false,
            snapshot: None,
            stereo: StereoSettings::default(),
            camera: CameraMode::ORBIT,
            skinning: Skinning::Implicit,
            lod: Some(crate::lod::DEFAULT_MAX_PIXELS),
            show_panel: true,
            show_perf: false,
            perf: PerfHistory::default(),
            motion: String::new(),
            adapter: String::new(),
            regions: String::new(),
            regions_on_gpu: false,
            chat_input: String::new(),
            messages: Vec::new(),
            actions: Vec::new(),
        }
    }
}

impl UiState {
    /// Shows `text` to the user (kept among the last eight).
    pub fn notify(&mut self, text: impl Into<String>) {
        self.messages.push(text.into());
        let excess = self.messages.len().saturating_sub(8);
        self.messages.drain(..excess);
    }

    /// Shows where the joint regions are polygonized now (`regions`, `regions_on_gpu`).
    pub fn show_regions(&mut self, regions: &crate::mesher::Regions) {
        self.regions_on_gpu = matches!(regions, crate::mesher::Regions::Gpu(_));
        self.regions = regions.describe();
    }
}

/// Draws every control into `ui` (the window's root).
pub fn show(ui: &mut egui::Ui, state: &mut UiState) {
    keyboard(ui, state);
    egui::Panel::top("status").show(ui, |ui| status_bar(ui, state));
    if state.show_panel {
        egui::Panel::right("controls").default_size(300.0).resizable(true).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                if state.in_meeting {
                    participants(ui, state);
                    ui.separator();
                    gestures_and_chat(ui, state);
                } else {
                    join_dialog(ui, &mut state.join, &mut state.actions);
                }
                ui.separator();
                stereo_settings(ui, &mut state.stereo);
                ui.separator();
                view_settings(ui, state);
                messages(ui, state);
            });
        });
    }
    if state.show_perf {
        let ctx = ui.ctx().clone();
        egui::Window::new("Frame time").default_pos([12.0, 48.0]).resizable(false).show(&ctx, |ui| {
            perf_overlay(ui, &state.perf);
        });
    }
}

/// Keyboard shortcuts: W wave, N nod, S shake, Tab panel, F1 overlay, 1–7 stereo modes —
/// only while no text field has the focus.
fn keyboard(ui: &mut egui::Ui, state: &mut UiState) {
    if ui.ctx().text_edit_focused() {
        return;
    }
    use egui::Key;
    let pressed = |k: Key| ui.input(|i| i.key_pressed(k));
    if state.in_meeting {
        for (k, a) in [(Key::W, Action::Wave), (Key::N, Action::Nod), (Key::S, Action::Shake)] {
            if pressed(k) {
                state.actions.push(a);
            }
        }
    }
    if pressed(Key::Tab) {
        state.show_panel = !state.show_panel;
    }
    if pressed(Key::F1) {
        state.show_perf = !state.show_perf;
    }
    let keys = [Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6, Key::Num7];
    for (k, (mode, _)) in keys.iter().zip(StereoMode::ALL) {
        if pressed(*k) {
            state.stereo.mode = mode;
        }
    }
}

fn status_bar(ui: &mut egui::Ui, state: &mut UiState) {
    ui.horizontal(|ui| {
        ui.strong("vistel");
        ui.separator();
        match state.snapshot.as_ref().map(|s| &s.connection) {
            _ if !state.in_meeting && state.join.joining => {
                ui.spinner();
                ui.label("joining…");
            }
            _ if !state.in_meeting => {
                ui.label("not in a meeting");
            }
            Some(Connection::Connected { name, rtt_ms, .. }) => {
                ui.colored_label(egui::Color32::from_rgb(90, 190, 110), "connected");
                ui.label(format!("as {name}, {rtt_ms:.0} ms to the server"));
            }
            Some(Connection::Reconnecting { attempt, error }) => {
                ui.colored_label(egui::Color32::from_rgb(230, 170, 60), "reconnecting");
                ui.label(format!("attempt {attempt}: {error}"));
            }
            None => {
                ui.label("connecting…");
            }
        }
        ui.separator();
        let mode = StereoMode::ALL.iter().find(|(m, _)| *m == state.stereo.mode).map_or("?", |(_, n)| n);
        ui.label(format!("stereo: {mode}"));
        if let Some(ms) = state.perf.median_frame() {
            ui.separator();
            ui.label(format!("{ms:.0} ms/frame"));
        }
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            ui.toggle_value(&mut state.show_perf, "Frame time");
            ui.toggle_value(&mut state.show_panel, "Controls");
        });
    });
}

/// A labelled single-line text field (the label names it for screen readers and tests).
fn field(ui: &mut egui::Ui, label: &str, value: &mut String, hint: &str, password: bool) {
    ui.horizontal(|ui| {
        let l = ui.add_sized([80.0, 18.0], egui::Label::new(label));
        ui.add(egui::TextEdit::singleline(value).hint_text(hint).password(password).desired_width(180.0))
            .labelled_by(l.id);
    });
}

/// The join dialog.
pub fn join_dialog(ui: &mut egui::Ui, form: &mut JoinForm, actions: &mut Vec<Action>) {
    ui.heading("Join a meeting");
    field(ui, "Server", &mut form.server, "host:4433", false);
    field(ui, "Room", &mut form.room, "standup", false);
    field(ui, "Name", &mut form.name, "as in your token", false);
    field(ui, "Token", &mut form.token, "from the host", true);
    field(ui, "Fingerprint", &mut form.fingerprint, "the server prints it", false);
    field(ui, "Motion", &mut form.motion, "gestures | vmc[:port] | clip.bvh", false);
    field(ui, "Avatar", &mut form.avatar, "procedural | body.toml", false);
    ui.horizontal(|ui| {
        let join = ui.add_enabled(!form.joining, egui::Button::new("Join"));
        if form.joining {
            ui.spinner();
        }
        if join.clicked() {
            match form.request() {
                Ok(r) => {
                    form.error = None;
                    form.joining = true;
                    actions.push(Action::Join(r));
                }
                Err(e) => form.error = Some(e),
            }
        }
    });
    if let Some(e) = &form.error {
        ui.colored_label(egui::Color32::from_rgb(230, 90, 80), e);
    }
}

/// Bytes per second, readable.
fn rate(bps: f64) -> String {
    if bps >= 1e6 { format!("{:.1} MB/s", bps / 1e6) } else { format!("{:.1} kB/s", bps / 1e3) }
}

/// The participant list.
pub fn participants(ui: &mut egui::Ui, state: &mut UiState) {
    let Some(snap) = &state.snapshot else {
        ui.label("waiting for the room…");
        return;
    };
    ui.heading(format!("Participants ({})", snap.participants.len()));
    egui::Grid::new("participants").striped(true).num_columns(5).show(ui, |ui| {
        for h in ["Name", "Ping", "Loss", "Rate", "Pose"] {
            ui.strong(h);
        }
        ui.end_row();
        for p in &snap.participants {
            let you = p.me && !p.name.eq_ignore_ascii_case("you");
            ui.label(if you { format!("{} (you)", p.name) } else { p.name.clone() });
            ui.label(p.ping_ms.map_or("–".into(), |ms| format!("{ms} ms")));
            if p.me {
                ui.label("–");
                ui.label("–");
                ui.label("local");
            } else {
                ui.label(format!("{:.1}%", 100.0 * p.link.loss()));
                ui.label(rate(p.link.bytes_per_second));
                ui.label(match (p.pose.is_some(), p.playback) {
                    (false, _) => "waiting",
                    (true, Some(vistel_net::SampleKind::Interpolated)) => "smooth",
                    (true, Some(vistel_net::SampleKind::Extrapolated)) => "late",
                    (true, Some(vistel_net::SampleKind::Held)) => "frozen",
                    (true, None) => "latest",
                });
            }
            ui.end_row();
        }
    });
}

fn gestures_and_chat(ui: &mut egui::Ui, state: &mut UiState) {
    ui.horizontal(|ui| {
        for (label, a) in [("Wave (W)", Action::Wave), ("Nod (N)", Action::Nod), ("Shake (S)", Action::Shake)] {
            if ui.button(label).clicked() {
                state.actions.push(a);
            }
        }
    });
    if !state.motion.is_empty() {
        ui.small(format!("you move by {}", state.motion));
    }
    if let Some(s) = &state.snapshot {
        for (who, text) in s.chat.iter().rev().take(6).rev() {
            ui.label(format!("{who}: {text}"));
        }
    }
    ui.horizontal(|ui| {
        let r =
            ui.add(egui::TextEdit::singleline(&mut state.chat_input).hint_text("say something").desired_width(180.0));
        let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if (ui.button("Say").clicked() || enter) && !state.chat_input.trim().is_empty() {
            state.actions.push(Action::Say(std::mem::take(&mut state.chat_input)));
        }
    });
    if ui.button("Leave").clicked() {
        state.actions.push(Action::Leave);
    }
}

/// Stereo settings: mode, eye distance, screen size and viewer distance.
pub fn stereo_settings(ui: &mut egui::Ui, s: &mut StereoSettings) {
    ui.heading("Stereo");
    let current = StereoMode::ALL.iter().find(|(m, _)| *m == s.mode).map_or("?", |(_, n)| n);
    egui::ComboBox::from_label("Mode").selected_text(current).show_ui(ui, |ui| {
        for (m, name) in StereoMode::ALL {
            ui.selectable_value(&mut s.mode, m, name);
        }
    });
    ui.add(egui::Slider::new(&mut s.ipd_mm, 0.0..=80.0).text("Eye distance (mm)"));
    ui.checkbox(&mut s.off_axis, "Off-axis for a physical screen");
    ui.add_enabled(s.off_axis, egui::Slider::new(&mut s.screen_width_m, 0.2..=4.0).text("Screen width (m)"));
    ui.add_enabled(s.off_axis, egui::Slider::new(&mut s.viewer_distance_m, 0.3..=5.0).text("Viewer distance (m)"));
}

fn view_settings(ui: &mut egui::Ui, state: &mut UiState) {
    ui.heading("View");
    ui.horizontal(|ui| {
        let seat = matches!(state.camera, CameraMode::Seat);
        if ui.selectable_label(seat, "Seat").clicked() {
            state.camera = CameraMode::Seat;
        }
        if ui.selectable_label(!seat, "Orbit").clicked() && seat {
            state.camera = CameraMode::ORBIT;
        }
    });
    ui.horizontal(|ui| {
        ui.label("Skin");
        for k in [Skinning::Implicit, Skinning::LinearBlend] {
            ui.selectable_value(&mut state.skinning, k, k.name());
        }
    });
    ui.horizontal(|ui| {
        ui.label("Joint regions");
        for (on_gpu, name) in [(false, "CPU"), (true, "GPU")] {
            if ui
                .selectable_label(state.regions_on_gpu == on_gpu, name)
                .on_hover_text("Where the implicit skins' joint regions are polygonized")
                .clicked()
                && state.regions_on_gpu != on_gpu
            {
                state.actions.push(Action::Regions(on_gpu));
            }
        }
    });
    let mut lod = state.lod.is_some();
    if ui
        .checkbox(&mut lod, "Level of detail")
        .on_hover_text("Participants who appear small are polygonized at a coarser cell")
        .changed()
    {
        state.lod = lod.then_some(crate::lod::DEFAULT_MAX_PIXELS);
    }
    if let Some(px) = &mut state.lod {
        ui.add(egui::Slider::new(px, 2.0..=20.0).text("pixels per cell"));
    }
    if !state.adapter.is_empty() {
        ui.small(format!("drawn by {}", state.adapter));
    }
    if !state.regions.is_empty() {
        ui.small(format!("joint regions polygonized on the {}", state.regions));
    }
}

fn messages(ui: &mut egui::Ui, state: &mut UiState) {
    if state.messages.is_empty() {
        return;
    }
    ui.separator();
    for m in &state.messages {
        ui.colored_label(egui::Color32::from_rgb(230, 170, 60), m);
    }
    if ui.small_button("Clear messages").clicked() {
        state.messages.clear();
    }
}

/// Stage colours of the overlay, with their names.
pub const STAGE_COLOURS: [(&str, [u8; 3]); 4] =
    [("mesh", [230, 140, 60]), ("upload", [200, 200, 80]), ("render", [80, 150, 230]), ("compose", [150, 110, 220])];

/// Frame time per stage as stacked bars, newest right.
pub fn perf_overlay(ui: &mut egui::Ui, perf: &PerfHistory) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(360.0, 120.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_black_alpha(160));
    let max = perf.frames.iter().map(|f| f.frame.max(f.mesh)).fold(33.3, f64::max) * 1.1;
    let bar = rect.width() / PerfHistory::LEN as f32;
    for (i, f) in perf.frames.iter().enumerate() {
        let x = rect.left() + i as f32 * bar;
        let mut y = rect.bottom();
        for (v, (_, c)) in [f.mesh, f.upload, f.render, f.compose].iter().zip(STAGE_COLOURS) {
            let h = (*v / max) as f32 * rect.height();
            let r = egui::Rect::from_min_max(egui::pos2(x, (y - h).max(rect.top())), egui::pos2(x + bar.max(1.0), y));
            painter.rect_filled(r, 0.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
            y -= h;
        }
    }
    // The 30 frames-per-second line.
    let y30 = rect.bottom() - (33.3 / max) as f32 * rect.height();
    painter.hline(rect.x_range(), y30, egui::Stroke::new(1.0, egui::Color32::from_white_alpha(120)));
    ui.horizontal(|ui| {
        for (name, c) in STAGE_COLOURS {
            ui.colored_label(egui::Color32::from_rgb(c[0], c[1], c[2]), name);
        }
        ui.label(format!("(top {max:.0} ms; line 33 ms)"));
    });
    if let Some(last) = perf.frames.back() {
        ui.label(format!(
            "mesh {:.0} · upload {:.1} · render {:.1} · compose {:.1} · frame {:.1} ms",
            last.mesh, last.upload, last.render, last.compose, last.frame
        ));
    }
}
