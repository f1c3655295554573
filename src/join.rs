//! `vistel join`: take part in a meeting. Today headless (bots, scripts): it joins, sends
//! its pose, logs who it sees, and exits non-zero with a clear message when refused.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, BodyParams, BvhClip, Gestures, Pose, Retarget};
use vistel_net::{QuantPose, Session, SessionState, decode, encode_full};

/// Options of `vistel join`.
#[derive(Debug, Args)]
pub struct JoinArgs {
    /// Server address, `host:port`.
    pub server: String,
    /// Room to join.
    #[arg(long)]
    pub room: String,
    /// Your display name (the server uses the one in the token; this must match it).
    #[arg(long)]
    pub name: Option<String>,
    /// Room token from the host (`vistel token`).
    #[arg(long)]
    pub token: String,
    /// The server's certificate fingerprint, as `vistel server` prints it.
    #[arg(long)]
    pub fingerprint: String,
    /// Where your pose comes from: `gestures` (procedural), or a BVH file.
    #[arg(long, default_value = "gestures")]
    pub motion: String,
    /// Poses sent per second.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(1..=120))]
    pub hz: u32,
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

/// `vistel join`.
pub fn run(args: &JoinArgs) -> Result<()> {
    if !args.headless {
        bail!("the meeting window is not built yet: use --headless");
    }
    let addr: SocketAddr = args
        .server
        .to_socket_addrs()
        .with_context(|| format!("cannot resolve the server address `{}` (expected host:port)", args.server))?
        .next()
        .with_context(|| format!("`{}` resolves to no address", args.server))?;
    let body = Body::procedural(BodyParams::default())?;
    let source = if args.motion == "gestures" {
        Source::Gestures(Gestures::new(std::process::id()), Box::default())
    } else {
        let clip = BvhClip::load(&PathBuf::from(&args.motion))?;
        let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)?;
        Source::Clip(Box::new(clip), Box::new(rt))
    };
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(async {
        let session = Session::join(addr, &args.fingerprint, &args.room, &args.token)
            .await
            .with_context(|| format!("joining room `{}` at {addr}", args.room))?;
        let Some(first) = session.client().await else { bail!("lost the connection right after joining") };
        if let Some(n) = &args.name
            && n != &first.name
        {
            tracing::warn!("the token names you `{}`, not `{n}`; others see `{}`", first.name, first.name);
        }
        println!("joined `{}` as `{}` (id {})", args.room, first.name, first.id);
        let mut was_connected = true;
        let start = Instant::now();
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / args.hz as f64));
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
                        let moving = view.poses.get(i).and_then(|b| decode(b, None).ok()).is_some();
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
