//! `vistel join`: take part in a meeting. Today headless (bots, scripts): it joins, sends
//! its pose, logs who it sees, and exits non-zero with a clear message when refused.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, BodyParams, BvhClip, Gestures, Pose, Retarget};
use vistel_net::{QuantPose, Session, SessionState, encode_full};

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
    /// Room token from the host (`vistel token`).
    #[arg(long)]
    pub token: String,
    /// The server's certificate fingerprint, as `vistel server` prints it (default: the
    /// `fingerprint` setting).
    #[arg(long)]
    pub fingerprint: Option<String>,
    /// Where your pose comes from: `gestures` (procedural), or a BVH file (default: the
    /// `motion` setting, else gestures).
    #[arg(long)]
    pub motion: Option<String>,
    /// Poses sent per second (default: the `hz` setting, else 30).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=120))]
    pub hz: Option<u32>,
    /// Run without a window (the only mode so far).
    #[arg(long, default_value_t = true)]
    pub headless: bool,
    /// Leave after this many seconds (default: stay until Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
}

enum Source {
    Gestures(Gestures, Box<Pose>),
    Clip(Box<BvhClip>, Box<Retarget>),
}

/// The join request with the settings filling what the flags left out.
struct Request {
    server: String,
    room: String,
    fingerprint: String,
    name: Option<String>,
    motion: String,
    hz: u32,
}

fn request(args: &JoinArgs) -> Result<Request> {
    let s = crate::config::load()?;
    let need = |flag: Option<&String>, saved: Option<String>, what: &str, how: &str| -> Result<String> {
        flag.cloned()
            .or(saved)
            .with_context(|| format!("no {what} given: pass {how}, or remember one with `vistel config set {what} …`"))
    };
    Ok(Request {
        server: need(args.server.as_ref(), s.server, "server", "it as `vistel join HOST:PORT`")?,
        room: need(args.room.as_ref(), s.room, "room", "--room")?,
        fingerprint: need(args.fingerprint.as_ref(), s.fingerprint, "fingerprint", "--fingerprint")?,
        name: args.name.clone().or(s.name),
        motion: args.motion.clone().or(s.motion).unwrap_or_else(|| "gestures".into()),
        hz: args.hz.or(s.hz).unwrap_or(30),
    })
}

/// `vistel join`.
pub fn run(args: &JoinArgs) -> Result<()> {
    if !args.headless {
        bail!("the meeting window is not built yet: use --headless");
    }
    let req = request(args)?;
    let addr: SocketAddr = req
        .server
        .to_socket_addrs()
        .with_context(|| format!("cannot resolve the server address `{}` (expected host:port)", req.server))?
        .next()
        .with_context(|| format!("`{}` resolves to no address", req.server))?;
    let body = Body::procedural(BodyParams::default())?;
    let source = if req.motion == "gestures" {
        Source::Gestures(Gestures::new(std::process::id()), Box::default())
    } else {
        let clip = BvhClip::load(&PathBuf::from(&req.motion))?;
        let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)?;
        Source::Clip(Box::new(clip), Box::new(rt))
    };
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(async {
        let session = Session::join(addr, &req.fingerprint, &req.room, &args.token)
            .await
            .with_context(|| format!("joining room `{}` at {addr}", req.room))?;
        let Some(first) = session.client().await else { bail!("lost the connection right after joining") };
        if let Some(n) = &req.name
            && n != &first.name
        {
            tracing::warn!("the token names you `{}`, not `{n}`; others see `{}`", first.name, first.name);
        }
        println!("joined `{}` as `{}` (id {})", req.room, first.name, first.id);
        let mut was_connected = true;
        let start = Instant::now();
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / req.hz as f64));
        let mut seen: Vec<(u16, String)> = Vec::new();
        let mut seq = 0u16;
        loop {
            tick.tick().await;
            let t = start.elapsed().as_secs_f32();
            if args.seconds.is_some_and(|s| t as f64 >= s) {
                break;
            }
            let pose = match &source {
                Source::Gestures(g, base) => g.apply(base, t),
                Source::Clip(clip, rt) => rt.pose_at_time(clip, t)?,
            };
            let q = QuantPose::new(pose.root_position, pose.root_rotation, &pose.rotations, &[]);
            seq = seq.wrapping_add(1);
            // While the server is away, keep trying (the session rejoins by itself).
            let Some(client) = session.client().await else {
                if was_connected {
                    println!("the server went away; reconnecting…");
                    was_connected = false;
                }
                if let SessionState::Reconnecting { attempt, last_error } = session.state().await {
                    tracing::debug!("reconnect attempt {attempt}: {last_error}");
                }
                continue;
            };
            if !was_connected {
                println!("reconnected as id {}", client.id);
                was_connected = true;
                seen.clear();
            }
            let _ = client.send_pose(&encode_full(seq, (t * 1e3) as u32, &q));
            let view = client.view().await;
            let now: Vec<(u16, String)> = view.participants.iter().map(|(i, n)| (*i, n.clone())).collect();
            if now != seen {
                let with_pose: Vec<String> = now
                    .iter()
                    .map(|(i, n)| {
                        let moving = view.poses.contains_key(i);
                        format!("{n}{}", if moving { "" } else { " (no pose yet)" })
                    })
                    .collect();
                println!(
                    "participants: {}",
                    if with_pose.is_empty() { "nobody else".to_string() } else { with_pose.join(", ") }
                );
                seen = now;
            }
        }
        let seen_poses = match session.client().await {
            Some(c) => c.view().await.poses.len(),
            None => 0,
        };
        println!("leaving; saw poses from {seen_poses} participant(s)");
        session.leave().await;
        tokio::time::sleep(Duration::from_millis(100)).await;
        Ok(())
    })
}
