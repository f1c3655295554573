//! `vistel join`: take part in a meeting — in the meeting window, or headless (bots,
//! scripts): join, send your pose, log who you see, exit non-zero with a clear message when
//! refused, ride out server restarts.

use anyhow::{Context, Result};
use clap::Args;
use std::time::{Duration, Instant};
use vistel::live::{Connection, JoinRequest, LiveMeeting};
use vistel::ui::{JoinForm, UiState};
use vistel_avatar::{Body, BodyParams};
use vistel_gpu::AdapterPreference;

/// Options of `vistel join`. Server, room, fingerprint, name, motion and rate left out are
/// taken from the settings (`vistel config set …`).
#[derive(Debug, Args)]
pub struct JoinArgs {
    /// Server address, `host:port` (default: the `server` setting).
    pub server: Option<String>,
    /// Room to join (default: the `room` setting).
    #[arg(long)]
    pub room: Option<String>,
    /// Your display name (the server uses the one in the token; this must match it).
    #[arg(long)]
    pub name: Option<String>,
    /// Room token from the host (`vistel token`). Without it the window opens its join
    /// dialog.
    #[arg(long)]
    pub token: Option<String>,
    /// The server's certificate fingerprint, as `vistel server` prints it (default: the
    /// `fingerprint` setting).
    #[arg(long)]
    pub fingerprint: Option<String>,
    /// Where your pose comes from: `gestures` (procedural), `vmc[:port]` (VSeeFace or any
    /// VMC sender, default port 39539), or a BVH file (default: the `motion` setting, else
    /// gestures).
    #[arg(long)]
    pub motion: Option<String>,
    /// Your avatar: `procedural`, a body description file (TOML), or a glTF figure; others
    /// see it too (a glTF figure when they have the same file in `VISTEL_AVATAR_DIR` or
    /// `<config dir>/vistel/avatars`).
    /// (default: the `avatar` setting, else `procedural`)
    #[arg(long)]
    pub avatar: Option<String>,
    /// Poses sent per second (default: the `hz` setting, else 30).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=120))]
    pub hz: Option<u32>,
    /// Run without a window: log the participants on stdout.
    #[arg(long)]
    pub headless: bool,
    /// Leave after this many seconds (default: stay until Ctrl-C or the window closes).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Window size.
    #[arg(long, default_value = "1280x720", value_parser = crate::parse_size)]
    pub size: (u32, u32),
    /// Stereo layout in the window (switch at run time with the keys 1–7; default: the
    /// `stereo` setting, else anaglyph).
    #[arg(long, value_parser = crate::render::parse_mode)]
    pub stereo: Option<vistel_gpu::StereoMode>,
    /// Where the implicit skins' joint regions are polygonized in the window: `auto` (a
    /// hardware GPU when there is one, else the CPU), `cpu` or `gpu`.
    #[arg(long, value_enum, default_value_t = vistel::mesher::PolygonizerChoice::Auto)]
    pub polygonizer: vistel::mesher::PolygonizerChoice,
}

/// The join request with the settings filling what the flags left out.
fn request(args: &JoinArgs, s: &crate::config::Settings, token: &str) -> Result<JoinRequest> {
    let need = |flag: Option<&String>, saved: Option<String>, what: &str, how: &str| -> Result<String> {
        flag.cloned()
            .or(saved)
            .with_context(|| format!("no {what} given: pass {how}, or remember one with `vistel config set {what} …`"))
    };
    let motion = crate::config::motion(args.motion.as_deref(), s)?;
    Ok(JoinRequest {
        server: need(args.server.as_ref(), s.server.clone(), "server", "it as `vistel join HOST:PORT`")?,
        room: need(args.room.as_ref(), s.room.clone(), "room", "--room")?,
        fingerprint: need(args.fingerprint.as_ref(), s.fingerprint.clone(), "fingerprint", "--fingerprint")?,
        token: token.to_string(),
        motion,
        avatar: vistel::mesher::load_avatar(&crate::config::avatar(args.avatar.as_deref(), s))?.0,
        hz: args.hz.or(s.hz).unwrap_or(30),
    })
}

/// `vistel join`.
pub fn run(args: &JoinArgs) -> Result<()> {
    let settings = crate::config::load()?;
    if args.seconds.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        anyhow::bail!("--seconds must be a positive number");
    }
    if !args.headless {
        let mut ui = UiState { stereo: crate::config::stereo_settings(&settings), ..Default::default() };
        if let Some(m) = args.stereo {
            ui.stereo.mode = m;
        }
        let start = match &args.token {
            Some(t) => crate::window::Start::Join(request(args, &settings, t)?),
            None => crate::window::Start::Dialog(JoinForm {
                server: args.server.clone().or(settings.server.clone()).unwrap_or_default(),
                room: args.room.clone().or(settings.room.clone()).unwrap_or_default(),
                name: args.name.clone().or(settings.name.clone()).unwrap_or_default(),
                fingerprint: args.fingerprint.clone().or(settings.fingerprint.clone()).unwrap_or_default(),
                motion: args.motion.clone().or(settings.motion.clone()).unwrap_or_else(|| "gestures".into()),
                avatar: crate::config::avatar(args.avatar.as_deref(), &settings),
                ..Default::default()
            }),
        };
        return crate::window::run(crate::window::WindowOptions {
            start,
            ui,
            size: args.size,
            cell: vistel::meeting::PARTICIPANT_CELL,
            seconds: args.seconds,
            adapter: AdapterPreference::HighPerformance,
            polygonizer: args.polygonizer,
        });
    }
    let token = args.token.as_deref().context("--headless needs --token (from the host's `vistel token`)")?;
    let req = request(args, &settings, token)?;
    let body = Body::procedural(BodyParams::default())?;
    let mut live = LiveMeeting::join(&req, &body)?;
    let first = live.step(Instant::now());
    if let Connection::Connected { id, name, .. } = &first.connection {
        if let Some(n) = args.name.as_ref().or(settings.name.as_ref())
            && n != name
        {
            tracing::warn!("the token names you `{name}`, not `{n}`; others see `{name}`");
        }
        println!("joined `{}` as `{name}` (id {id})", req.room);
    }
    let start = Instant::now();
    let mut was_connected = true;
    let mut seen: Vec<(u16, String, bool)> = Vec::new();
    let mut posed = 0;
    while args.seconds.is_none_or(|s| start.elapsed().as_secs_f64() < s) {
        std::thread::sleep(Duration::from_secs_f64(1.0 / req.hz as f64));
        let snap = live.step(Instant::now());
        match &snap.connection {
            Connection::Reconnecting { attempt, error } => {
                if was_connected {
                    println!("the server went away; reconnecting…");
                    was_connected = false;
                }
                tracing::debug!("reconnect attempt {attempt}: {error}");
                continue;
            }
            Connection::Connected { id, .. } => {
                if !was_connected {
                    println!("reconnected as id {id}");
                    was_connected = true;
                    seen.clear();
                }
            }
        }
        let others: Vec<(u16, String, bool)> =
            snap.participants.iter().filter(|p| !p.me).map(|p| (p.id, p.name.clone(), p.pose.is_some())).collect();
        posed = others.iter().filter(|o| o.2).count();
        // Log membership changes (and a first pose arriving), not every frame.
        let names = |v: &[(u16, String, bool)]| v.iter().map(|(i, n, _)| (*i, n.clone())).collect::<Vec<_>>();
        if names(&others) != names(&seen) || others.iter().zip(&seen).any(|(a, b)| a.2 && !b.2) {
            let list: Vec<String> =
                others.iter().map(|(_, n, p)| format!("{n}{}", if *p { "" } else { " (no pose yet)" })).collect();
            println!("participants: {}", if list.is_empty() { "nobody else".to_string() } else { list.join(", ") });
            seen = others;
        }
    }
    println!("leaving; saw poses from {posed} participant(s)");
    live.leave();
    Ok(())
}
