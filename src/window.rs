//! The meeting window: winit + a wgpu surface, the room rendered in the chosen stereo layout
//! and composed into the window, the egui controls drawn over it. Skins are made on a worker
//! thread (the newest poses each time it is free), so the window keeps its frame rate while
//! the implicit surfaces are polygonized.

use anyhow::{Context, Result};
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use vistel::live::{DemoOptions, JoinRequest, LiveMeeting};
use vistel::mesher::{Avatars, MeshWorker, Mesher, PolygonizerChoice, Regions, Sitter};
use vistel::stage::Stage;
use vistel::ui::{self, Action, CameraMode, FrameSample, UiState};
use vistel_avatar::Body;
use vistel_gpu::{AdapterPreference, GpuContext, StereoMode};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

/// How the window starts.
pub enum Start {
    /// The demo meeting (in-process server and bots).
    Demo(DemoOptions),
    /// Join straight away.
    Join(JoinRequest),
    /// Show the join dialog, filled from the settings.
    Dialog(ui::JoinForm),
}

/// Options of the window.
pub struct WindowOptions {
    /// How it starts.
    pub start: Start,
    /// Initial UI state (stereo settings from the config).
    pub ui: UiState,
    /// Inner size in pixels.
    pub size: (u32, u32),
    /// Grid cell of the implicit skins (metres).
    pub cell: f64,
    /// Close after this long (tests, scripted screenshots).
    pub seconds: Option<f64>,
    /// Adapter preference.
    pub adapter: AdapterPreference,
    /// Where the implicit skins' regions are polygonized.
    pub polygonizer: vistel::mesher::PolygonizerChoice,
}

struct Gfx {
    window: Arc<Window>,
    ctx: GpuContext,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    /// The format the room is drawn in (the sRGB view of the surface's format).
    view_format: wgpu::TextureFormat,
    /// The format egui draws in (the non-sRGB view: egui blends in gamma space).
    ui_format: wgpu::TextureFormat,
    egui: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
}

struct App {
    opts: WindowOptions,
    body: Arc<Body>,
    gfx: Option<Gfx>,
    meeting: Option<LiveMeeting>,
    joining: Option<mpsc::Receiver<Result<LiveMeeting>>>,
    stage: Option<Stage>,
    avatars: Avatars,
    worker: MeshWorker,
    /// Our avatar and pose on our seat, for the seat camera.
    me: Option<Sitter>,
    /// Each seat's level of detail in the last job (kept near a level's limit).
    levels: Vec<usize>,
    /// Generation of the job in flight and the names it was made for.
    in_flight: Option<(u64, Vec<String>)>,
    generation: u64,
    last_mesh_ms: f64,
    ui: UiState,
    drag: Option<(f64, f64)>,
    orbiting: bool,
    started: Instant,
    announced: bool,
    error: Option<anyhow::Error>,
    /// The join dialog's fields of the join under way, remembered in the settings once it
    /// succeeds.
    joined_from_dialog: Option<ui::JoinForm>,
}

/// Opens the window and runs until it is closed (or `seconds` pass).
pub fn run(opts: WindowOptions) -> Result<()> {
    let body = Arc::new(Body::procedural(vistel_avatar::BodyParams::default())?);
    let mesher = Arc::new(Mesher::with_regions(body.clone(), opts.cell, &opts.polygonizer.resolve()?)?);
    let regions = mesher.regions();
    tracing::info!("the joint regions are polygonized on the {}", regions.describe());
    let avatars = Avatars::new(mesher, opts.cell);
    let worker = MeshWorker::new()?;
    let event_loop = EventLoop::new().context(
        "cannot open a window: no display (set DISPLAY or WAYLAND_DISPLAY, or run under Xvfb); \
         without a display use --headless",
    )?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut ui = opts.ui.clone();
    ui.show_regions(&regions);
    if let Start::Dialog(form) = &opts.start {
        ui.join = form.clone();
    }
    let mut app = App {
        opts,
        body,
        gfx: None,
        meeting: None,
        joining: None,
        stage: None,
        avatars,
        worker,
        me: None,
        levels: Vec::new(),
        in_flight: None,
        generation: 0,
        last_mesh_ms: 0.0,
        ui,
        drag: None,
        orbiting: false,
        started: Instant::now(),
        announced: false,
        error: None,
        joined_from_dialog: None,
    };
    let initial_stereo = app.ui.stereo;
    event_loop.run_app(&mut app).context("the window's event loop failed")?;
    if let Some(summary) = summary(&app.ui.perf) {
        println!("{summary}");
    }
    // Stereo settings changed in the window are kept for the next run.
    if app.ui.stereo != initial_stereo {
        crate::config::remember(|s| crate::config::with_stereo(s, &app.ui.stereo));
    }
    if let Some(m) = app.meeting.take() {
        m.leave();
    }
    match app.error.take() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// One line about the last frames' timings (medians per stage), for the log at exit.
fn summary(perf: &ui::PerfHistory) -> Option<String> {
    let median = |f: fn(&FrameSample) -> f64| perf.median(f);
    Some(format!(
        "last {} frames, medians: frame {:.1} ms, render {:.1} ms, compose and controls {:.1} ms, upload {:.1} ms; \
         skins {:.0} ms per batch (worker thread)",
        perf.frames.len(),
        median(|f| f.frame)?,
        median(|f| f.render)?,
        median(|f| f.compose)?,
        median(|f| f.upload)?,
        median(|f| f.mesh)?,
    ))
}

impl App {
    fn open(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let (w, h) = self.opts.size;
        let attrs = Window::default_attributes()
            .with_title("vistel — meeting")
            .with_inner_size(winit::dpi::PhysicalSize::new(w, h));
        let window = Arc::new(el.create_window(attrs).context("creating the window")?);
        let (ctx, surface) = GpuContext::for_window(self.opts.adapter, window.clone())?;
        let caps = surface.get_capabilities(&ctx.adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .context("the window's surface offers no texture format")?;
        let view_format = format.add_srgb_suffix();
        let ui_format = format.remove_srgb_suffix();
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: [view_format, ui_format].into_iter().filter(|&f| f != format).collect(),
        };
        surface.configure(&ctx.device, &config);
        let egui = egui::Context::default();
        let max_side = ctx.device.limits().max_texture_dimension_2d as usize;
        let egui_state = egui_winit::State::new(
            egui.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(max_side),
        );
        let egui_renderer = egui_wgpu::Renderer::new(&ctx.device, ui_format, egui_wgpu::RendererOptions::default());
        self.ui.adapter = ctx.describe();
        tracing::info!("window {}x{} on {}", config.width, config.height, ctx.describe());
        self.gfx = Some(Gfx { window, ctx, surface, config, view_format, ui_format, egui, egui_state, egui_renderer });
        match &self.opts.start {
            Start::Demo(d) => {
                let m = LiveMeeting::demo(d, &self.body)?;
                self.enter(m);
            }
            Start::Join(r) => {
                self.ui.join.joining = true;
                self.begin_join(r.clone());
            }
            Start::Dialog(_) => {}
        }
        Ok(())
    }

    fn enter(&mut self, m: LiveMeeting) {
        self.ui.motion = m.motion().describe();
        self.ui.in_meeting = true;
        self.ui.join.joining = false;
        println!("joined room `{}` at {}", m.room, m.address);
        self.meeting = Some(m);
    }

    fn begin_join(&mut self, req: JoinRequest) {
        let (tx, rx) = mpsc::channel();
        let body = self.body.clone();
        std::thread::spawn(move || {
            let _ = tx.send(LiveMeeting::join(&req, &body));
        });
        self.joining = Some(rx);
    }

    fn act(&mut self) {
        for a in std::mem::take(&mut self.ui.actions) {
            match a {
                Action::Join(r) => {
                    self.joined_from_dialog = Some(self.ui.join.clone());
                    self.begin_join(r)
                }
                Action::Leave => {
                    if let Some(m) = self.meeting.take() {
                        m.leave();
                    }
                    self.ui.in_meeting = false;
                    self.ui.snapshot = None;
                    self.stage = None;
                    self.in_flight = None;
                    self.me = None;
                }
                Action::Wave | Action::Nod | Action::Shake => {
                    if let Some(m) = &mut self.meeting {
                        let t = m.time();
                        let motion = m.motion_mut();
                        match a {
                            Action::Wave => motion.wave(t),
                            Action::Nod => motion.nod(t),
                            _ => motion.shake(t),
                        }
                    }
                }
                Action::Say(text) => {
                    if let Some(m) = &self.meeting
                        && let Err(e) = m.say(&text)
                    {
                        self.ui.notify(format!("chat: {e:#}"));
                    }
                }
                Action::Regions(on_gpu) => self.set_regions(on_gpu),
            }
        }
    }

    /// The joint regions polygonized on the GPU or the CPU from the next batch on (the side
    /// panel's choice); a GPU that cannot be had is said in the window.
    fn set_regions(&mut self, on_gpu: bool) {
        let choice = if on_gpu { PolygonizerChoice::Gpu } else { PolygonizerChoice::Cpu };
        match choice.resolve() {
            Ok(regions) => {
                self.avatars.set_regions(&regions);
                let now = self.avatars.regions();
                if on_gpu && !matches!(now, Regions::Gpu(_)) {
                    self.ui.notify("the GPU cannot polygonize the avatars; their regions stay on the CPU");
                }
                tracing::info!("the joint regions are polygonized on the {}", now.describe());
                self.ui.show_regions(&now);
            }
            Err(e) => self.ui.notify(format!("{e:#}")),
        }
    }

    /// Advances the meeting: joins that finished, poses, new meshes.
    fn advance(&mut self) -> Result<f64> {
        if let Some(rx) = &self.joining
            && let Ok(r) = rx.try_recv()
        {
            self.joining = None;
            let form = self.joined_from_dialog.take();
            match r {
                Ok(m) => {
                    if let Some(form) = form {
                        crate::config::remember(|s| crate::config::with_join(s, &form));
                    }
                    self.enter(m)
                }
                Err(e) => {
                    self.ui.join.joining = false;
                    self.ui.join.error = Some(format!("{e:#}"));
                    eprintln!("could not join: {e:#}");
                }
            }
        }
        let Some(gfx) = &self.gfx else { return Ok(0.0) };
        let Some(m) = &mut self.meeting else { return Ok(0.0) };
        let snap = m.step(Instant::now());
        let ctx = &gfx.ctx;
        match &mut self.stage {
            Some(s) => {
                if s.follow(ctx, &snap)? {
                    self.in_flight = None;
                    self.levels.clear();
                }
            }
            None => self.stage = Some(Stage::new(ctx, &snap.names())?),
        }
        let stage = self.stage.as_mut().expect("made above");
        let mut upload = 0.0;
        if let Some(done) = self.worker.take() {
            let frame = done.map_err(anyhow::Error::msg)?;
            self.last_mesh_ms = frame.ms;
            let current = self.in_flight.take();
            if current.is_some_and(|(g, names)| g == frame.generation && names == stage.names()) {
                let t = Instant::now();
                stage.apply(ctx, &frame, self.ui.camera == CameraMode::Seat)?;
                upload = t.elapsed().as_secs_f64() * 1e3;
                if stage.complete() && !self.announced {
                    self.announced = true;
                    println!("drew the room with {} participants: {}", stage.names().len(), stage.names().join(", "));
                }
            }
        }
        if self.in_flight.is_none() {
            self.generation += 1;
            let mut sitters = stage.sitters(&mut self.avatars, &snap)?;
            // Levels of detail as this frame's camera shows the participants.
            if let (Some(px), Some(gfx)) = (self.ui.lod, &self.gfx) {
                let (ew, eh) = self.ui.stereo.mode.eye_size(gfx.config.width, gfx.config.height);
                let rig = self.ui.stereo.rig(self.ui.camera.pose(sitters.first()), ew, eh);
                let view = vistel::lod::LodView::of_rig(&rig, ew, eh, px);
                vistel::mesher::set_levels(&mut sitters, &view, &mut self.levels);
            }
            for w in self.avatars.take_warnings() {
                tracing::warn!("{w}");
                self.ui.notify(w);
            }
            self.me = sitters.first().cloned();
            self.worker.submit(sitters, self.ui.skinning, self.generation);
            self.in_flight = Some((self.generation, stage.names().to_vec()));
        }
        self.ui.snapshot = Some(snap);
        Ok(upload)
    }

    fn frame(&mut self) -> Result<()> {
        let start = Instant::now();
        self.act();
        let upload = self.advance()?;
        let camera = self.ui.camera.pose(self.me.as_ref());
        let Some(gfx) = &mut self.gfx else { return Ok(()) };
        let (w, h) = (gfx.config.width, gfx.config.height);
        let mode = self.ui.stereo.mode;
        let (ew, eh) = mode.eye_size(w, h);
        let mut sample = FrameSample { mesh: self.last_mesh_ms, upload, ..Default::default() };
        let frame = match gfx.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            other => {
                tracing::debug!("surface not ready ({other:?}); reconfiguring");
                gfx.surface.configure(&gfx.ctx.device, &gfx.config);
                return Ok(());
            }
        };
        let view = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor { format: Some(gfx.view_format), ..Default::default() });
        let ui_view = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor { format: Some(gfx.ui_format), ..Default::default() });
        let composed = match &mut self.stage {
            Some(stage) => {
                let rig = self.ui.stereo.rig(camera, ew, eh);
                let eye_mode = if mode == StereoMode::Separate { StereoMode::Mono } else { mode };
                let t = stage.renderer.render_eyes(&gfx.ctx, &rig, eye_mode, ew, eh)?;
                sample.render = t.render_ms;
                stage.renderer.compose_into(&gfx.ctx, eye_mode, &view, gfx.view_format, w, h)?;
                true
            }
            None => false,
        };
        let c = Instant::now();
        let raw = gfx.egui_state.take_egui_input(&gfx.window);
        let state = &mut self.ui;
        let mut out = gfx.egui.run_ui(raw, |ui| ui::show(ui, state));
        let mut textures = std::mem::take(&mut out.textures_delta);
        gfx.egui_state.handle_platform_output(&gfx.window, out.platform_output);
        let jobs = gfx.egui.tessellate(out.shapes, out.pixels_per_point);
        for (id, deltas) in &textures.set {
            for delta in deltas {
                gfx.egui_renderer.update_texture(&gfx.ctx.device, &gfx.ctx.queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor { size_in_pixels: [w, h], pixels_per_point: out.pixels_per_point };
        let mut enc = gfx.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("egui") });
        let mut cmds = gfx.egui_renderer.update_buffers(&gfx.ctx.device, &gfx.ctx.queue, &mut enc, &jobs, &screen);
        {
            let load = if composed {
                wgpu::LoadOp::Load
            } else {
                wgpu::LoadOp::Clear(wgpu::Color { r: 0.08, g: 0.09, b: 0.11, a: 1.0 })
            };
            let pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("egui"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &ui_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load, store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            gfx.egui_renderer.render(&mut pass.forget_lifetime(), &jobs, &screen);
        }
        cmds.push(enc.finish());
        gfx.ctx.queue.submit(cmds);
        for id in &textures.free {
            gfx.egui_renderer.free_texture(id);
        }
        textures.clear();
        gfx.window.pre_present_notify();
        gfx.ctx.queue.present(frame);
        sample.compose = c.elapsed().as_secs_f64() * 1e3;
        sample.frame = start.elapsed().as_secs_f64() * 1e3;
        self.ui.perf.push(sample);
        Ok(())
    }

    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        self.error = Some(e);
        el.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.gfx.is_none()
            && let Err(e) = self.open(el)
        {
            self.fail(el, e);
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(gfx) = &mut self.gfx else { return };
        let used = gfx.egui_state.on_window_event(&gfx.window, &event).consumed;
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => {
                gfx.config.width = size.width.max(1);
                gfx.config.height = size.height.max(1);
                gfx.surface.configure(&gfx.ctx.device, &gfx.config);
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.frame() {
                    // A failing frame is reported once in the window, and the loop goes on
                    // unless the device itself is gone.
                    let text = format!("{e:#}");
                    tracing::error!("frame failed: {text}");
                    if self.ui.messages.last() != Some(&text) {
                        self.ui.notify(text);
                    }
                    if format!("{e:?}").contains("Device") {
                        self.fail(el, e);
                    }
                }
                if self.opts.seconds.is_some_and(|s| self.started.elapsed() >= Duration::from_secs_f64(s)) {
                    el.exit();
                }
            }
            WindowEvent::MouseInput { state, button: MouseButton::Right | MouseButton::Middle, .. } if !used => {
                self.orbiting = state == ElementState::Pressed;
                self.drag = None;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if self.orbiting
                    && let CameraMode::Orbit { yaw, pitch, .. } = &mut self.ui.camera
                {
                    if let Some((x, y)) = self.drag {
                        *yaw -= ((position.x - x) * 0.008) as f32;
                        *pitch = (*pitch + ((position.y - y) * 0.006) as f32).clamp(-0.2, 1.45);
                    }
                    self.drag = Some((position.x, position.y));
                }
            }
            WindowEvent::MouseWheel { delta, .. } if !used => {
                if let CameraMode::Orbit { distance, .. } = &mut self.ui.camera {
                    let lines = match delta {
                        MouseScrollDelta::LineDelta(_, y) => y,
                        MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                    };
                    *distance = (*distance * (1.0 - 0.1 * lines)).clamp(0.5, 8.0);
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _el: &ActiveEventLoop) {
        if let Some(g) = &self.gfx {
            g.window.request_redraw();
        }
    }
}
