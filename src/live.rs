//! A live meeting as one participant's client sees it: the network session, where our own
//! pose comes from, a demo's in-process server and bots, and everyone's pose on a seat.
//!
//! Seating is local: every client seats itself first and the others by participant id, and
//! takes only the body's joints from the wire (the upper body, see
//! [`crate::meeting::with_upper_body`]): everyone sits, whatever the sender's root or legs
//! do. Senders start from a seated pose so that arms rest on the lap between gestures.

use crate::meeting;
use anyhow::{Context, Result, bail};
use std::hash::{BuildHasher, Hasher};
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::str::FromStr;
use std::time::{Duration, Instant};
use vistel_avatar::{Body, BvhClip, Gestures, Pose, Retarget};
use vistel_net::token::{Grant, issue};
use vistel_net::{LinkStats, QuantPose, RoomServer, SampleKind, ServerConfig, Session, SessionState, VmcReceiver};

/// The default VMC port (VSeeFace and other senders use it).
pub const VMC_PORT: u16 = 39539;

/// Where a participant's own pose comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MotionSpec {
    /// Procedural meeting gestures (breathing, nods, talking hands; waves on request).
    Gestures,
    /// A BVH clip (the CMU skeleton), looped, its upper body on the seated pose.
    Clip(PathBuf),
    /// A VMC sender (VSeeFace, …) on this UDP port.
    Vmc(u16),
}

impl FromStr for MotionSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "" => Err("empty motion: use gestures, vmc, vmc:PORT or a BVH file".into()),
            "gestures" => Ok(MotionSpec::Gestures),
            "vmc" => Ok(MotionSpec::Vmc(VMC_PORT)),
            _ => match s.strip_prefix("vmc:") {
                Some(p) => p
                    .parse::<u16>()
                    .map(MotionSpec::Vmc)
                    .map_err(|_| format!("`{s}`: the VMC port must be a number 0..=65535, e.g. vmc:39539")),
                None => Ok(MotionSpec::Clip(PathBuf::from(s))),
            },
        }
    }
}

impl std::fmt::Display for MotionSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MotionSpec::Gestures => write!(f, "gestures"),
            MotionSpec::Clip(p) => write!(f, "{}", p.display()),
            MotionSpec::Vmc(p) => write!(f, "vmc:{p}"),
        }
    }
}

enum Source {
    Gestures,
    Clip(Box<BvhClip>, Box<Retarget>),
    Vmc(VmcReceiver),
}

/// Our own motion: a source, the seated base pose, and gestures requested from the keyboard.
pub struct LocalMotion {
    source: Source,
    base: Pose,
    gestures: Gestures,
}

/// The pose a sender starts from: seated on a reference chair (receivers re-seat it).
pub fn sender_base(body: &Body) -> Result<Pose> {
    let seat = vistel_scene::room::seats(1)[0];
    meeting::seated_pose(body, &seat, 0, &[])
}

impl LocalMotion {
    /// The motion `spec` describes for `body`; `seed` varies the gestures between people.
    pub fn new(spec: &MotionSpec, body: &Body, seed: u32) -> Result<Self> {
        let source = match spec {
            MotionSpec::Gestures => Source::Gestures,
            MotionSpec::Clip(path) => {
                if !path.exists() {
                    bail!(
                        "motion clip {} not found: pass a BVH file, `gestures` or `vmc` (the CMU clips come \
                         with Debian's assimp-testmodels: /usr/share/assimp/models/BVH/01_01.bvh)",
                        path.display()
                    );
                }
                let clip = BvhClip::load(path)?;
                let rt = Retarget::cmu(&clip, &body.params.bone_directions(), body.params.offsets()[0].y)?;
                Source::Clip(Box::new(clip), Box::new(rt))
            }
            MotionSpec::Vmc(port) => Source::Vmc(VmcReceiver::bind(&format!("0.0.0.0:{port}")).with_context(|| {
                format!("cannot listen for VMC on UDP port {port} (another program has it? try vmc:PORT)")
            })?),
        };
        Ok(LocalMotion { source, base: sender_base(body)?, gestures: Gestures::new(seed) })
    }

    /// The pose at meeting time `t` (seconds).
    pub fn pose(&self, t: f32) -> Result<Pose> {
        Ok(match &self.source {
            Source::Gestures => self.gestures.apply(&self.base, t),
            Source::Clip(clip, rt) => {
                let clip_pose = rt.pose_at_time(clip, t % clip.duration().max(1e-3))?;
                self.gestures.apply(&meeting::with_upper_body(&self.base, &clip_pose), t)
            }
            // The tracker is the truth: no procedural motion on top.
            // Bones the tracker has not sent keep the seated pose.
            Source::Vmc(rx) => {
                let s = rx.state();
                let mut tracked = self.base;
                for (k, q) in s.rotations.iter().enumerate() {
                    if s.sent[k] {
                        tracked.rotations[k] = *q;
                    }
                }
                meeting::with_upper_body(&self.base, &tracked)
            }
        })
    }

    /// Starts a wave at `t`.
    pub fn wave(&mut self, t: f32) {
        self.gestures.wave(t);
    }

    /// Starts a nod at `t`.
    pub fn nod(&mut self, t: f32) {
        self.gestures.nod(t);
    }

    /// Starts a head shake at `t`.
    pub fn shake(&mut self, t: f32) {
        self.gestures.shake(t);
    }

    /// The UDP port a VMC source listens on.
    pub fn vmc_port(&self) -> Option<u16> {
        match &self.source {
            Source::Vmc(rx) => Some(rx.port()),
            _ => None,
        }
    }

    /// One line for the window: what drives us, and for VMC what the sender has done.
    pub fn describe(&self) -> String {
        match &self.source {
            Source::Gestures => "procedural gestures".into(),
            Source::Clip(c, _) => format!("BVH clip {}", c.name()),
            Source::Vmc(rx) => {
                let s = rx.state();
                format!(
                    "VMC on UDP {}: {} messages applied, {} ignored, {} dropped",
                    rx.port(),
                    s.applied,
                    s.ignored,
                    s.dropped
                )
            }
        }
    }
}

/// What `vistel join` (or the join dialog) asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct JoinRequest {
    /// Server address, `host:port`.
    pub server: String,
    /// Room name.
    pub room: String,
    /// The server's certificate fingerprint.
    pub fingerprint: String,
    /// Room token.
    pub token: String,
    /// Where our pose comes from.
    pub motion: MotionSpec,
    /// Poses sent per second.
    pub hz: u32,
    /// Our avatar description (the preset `procedural`, a body file's text, or
    /// `gltf <sha256> <file name>`).
    pub avatar: String,
}

/// Resolves `host:port`.
pub fn resolve(server: &str) -> Result<SocketAddr> {
    server
        .to_socket_addrs()
        .with_context(|| format!("cannot resolve the server address `{server}` (expected host:port)"))?
        .next()
        .with_context(|| format!("`{server}` resolves to no address"))
}

/// Where the connection stands.
#[derive(Debug, Clone, PartialEq)]
pub enum Connection {
    /// In the room as `name` (id `id`), `rtt_ms` from the server.
    Connected {
        /// Our id.
        id: u16,
        /// Our name (from the token).
        name: String,
        /// Round-trip time to the server.
        rtt_ms: f64,
    },
    /// The server went away; the session is trying again.
    Reconnecting {
        /// Attempts so far.
        attempt: u32,
        /// Why the last one failed.
        error: String,
    },
}

/// Someone in the room.
#[derive(Debug, Clone)]
pub struct Participant {
    /// Participant id (0 for ourselves while reconnecting).
    pub id: u16,
    /// Display name.
    pub name: String,
    /// Whether this is us.
    pub me: bool,
    /// The body pose to seat (joints only), if one has arrived.
    pub pose: Option<Pose>,
    /// How the pose was played back (interpolated, extrapolated, held).
    pub playback: Option<SampleKind>,
    /// What we receive from them.
    pub link: LinkStats,
    /// Their round-trip time to the server, as the server reported it.
    pub ping_ms: Option<u32>,
    /// Their avatar description, once published (`None`: the default body).
    pub avatar: Option<String>,
}

/// The room at one moment: ourselves first, then the others by id.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The connection.
    pub connection: Connection,
    /// Everyone, ourselves first.
    pub participants: Vec<Participant>,
    /// The last chat lines: (name, text).
    pub chat: Vec<(String, String)>,
    /// Meeting time (seconds since we joined).
    pub time: f32,
}

impl Snapshot {
    /// Names in seating order (changes when someone joins or leaves).
    pub fn names(&self) -> Vec<String> {
        self.participants.iter().map(|p| p.name.clone()).collect()
    }
}

/// A running meeting from our side.
pub struct LiveMeeting {
    rt: tokio::runtime::Runtime,
    session: Option<Session>,
    server: Option<RoomServer>,
    bots: Vec<tokio::task::JoinHandle<()>>,
    motion: LocalMotion,
    start: Instant,
    seq: u16,
    next_send: Instant,
    interval: Duration,
    last_pose: Pose,
    /// Our avatar description, and the client id it was last published to.
    avatar: (String, Option<u16>),
    /// Room name.
    pub room: String,
    /// Server address.
    pub address: SocketAddr,
}

/// Options of the demo meeting.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Bots besides us (0–15).
    pub bots: usize,
    /// Our display name.
    pub name: String,
    /// Our motion.
    pub motion: MotionSpec,
    /// The bots' clip for every other bot (the rest use gestures), if present.
    pub bot_clip: Option<PathBuf>,
    /// Poses sent per second by everyone.
    pub hz: u32,
    /// Our avatar description (the bots use the preset).
    pub avatar: String,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            bots: 3,
            name: "You".into(),
            motion: MotionSpec::Gestures,
            bot_clip: Some(PathBuf::from("/usr/share/assimp/models/BVH/01_01.bvh")),
            hz: 30,
            avatar: crate::mesher::DEFAULT_AVATAR.into(),
        }
    }
}

/// A fresh random secret for an in-process server (std's randomly keyed hasher).
fn random_secret() -> Vec<u8> {
    (0..4)
        .flat_map(|k| {
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u64(k);
            h.finish().to_le_bytes()
        })
        .collect()
}

/// Encodes `pose` as a full packet.
fn packet(seq: u16, t: f32, pose: &Pose) -> Vec<u8> {
    let q = QuantPose::new(pose.root_position, pose.root_rotation, &pose.rotations, &[]);
    vistel_net::encode_full(seq, (t * 1e3) as u32, &q)
}

impl LiveMeeting {
    /// Joins a meeting on a server (blocks until joined or refused).
    pub fn join(req: &JoinRequest, body: &Body) -> Result<LiveMeeting> {
        let address = resolve(&req.server)?;
        let motion = LocalMotion::new(&req.motion, body, std::process::id())?;
        let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
        let session = rt
            .block_on(Session::join(address, &req.fingerprint, &req.room, &req.token))
            .with_context(|| format!("joining room `{}` at {address}", req.room))?;
        let mut m = Self::assemble(rt, session, None, Vec::new(), motion, req.hz, req.room.clone(), address);
        m.avatar.0 = req.avatar.clone();
        Ok(m)
    }

    /// The demo: an in-process server on loopback, `opts.bots` bots that talk, nod, wave and
    /// (every other one) play the CMU clip's upper body, and us.
    pub fn demo(opts: &DemoOptions, body: &Body) -> Result<LiveMeeting> {
        if opts.bots > 15 {
            bail!("at most 15 bots (the room seats 16)");
        }
        let secret = random_secret();
        let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
        let room = "demo".to_string();
        let server = rt
            .block_on(async {
                RoomServer::bind("127.0.0.1:0".parse().expect("literal address"), ServerConfig::new(secret.clone()))
            })
            .context("starting the in-process room server")?;
        let address = server.local_addr()?;
        let fp = server.fingerprint().to_string();
        let expires =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
                + 24 * 3600;
        let token = |name: &str| issue(&secret, &Grant { room: room.clone(), name: name.into(), expires });
        let clip = opts.bot_clip.as_ref().filter(|p| p.exists());
        if opts.bot_clip.is_some() && clip.is_none() {
            tracing::warn!("the bots' clip is missing (install assimp-testmodels); all bots use gestures");
        }
        let mut bots = Vec::new();
        for k in 0..opts.bots {
            let name = meeting::NAMES[(k + 1) % meeting::NAMES.len()];
            let spec = match clip {
                Some(c) if k % 2 == 1 => MotionSpec::Clip(c.clone()),
                _ => MotionSpec::Gestures,
            };
            let mut motion = LocalMotion::new(&spec, body, k as u32 + 1)?;
            let tok = token(name)?;
            let (fp, room, hz) = (fp.clone(), room.clone(), opts.hz);
            let session =
                rt.block_on(Session::join(address, &fp, &room, &tok)).with_context(|| format!("bot {name}"))?;
            bots.push(rt.spawn(async move {
                let start = Instant::now();
                let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz.max(1) as f64));
                let mut seq = 0u16;
                // Each bot waves, nods or shakes its head now and then, at its own times.
                let period = 9.0 + 2.0 * k as f32;
                let mut next_gesture = 1.5 + 1.3 * k as f32;
                loop {
                    tick.tick().await;
                    let t = start.elapsed().as_secs_f32();
                    if t >= next_gesture {
                        match (next_gesture / period) as u32 % 3 {
                            0 => motion.wave(t),
                            1 => motion.nod(t),
                            _ => motion.shake(t),
                        }
                        next_gesture += period;
                    }
                    let Ok(pose) = motion.pose(t) else { continue };
                    seq = seq.wrapping_add(1);
                    session.send_pose(&packet(seq, t, &pose)).await;
                }
            }));
        }
        let motion = LocalMotion::new(&opts.motion, body, 0)?;
        let session =
            rt.block_on(Session::join(address, &fp, &room, &token(&opts.name)?)).context("joining the demo room")?;
        let mut m = Self::assemble(rt, session, Some(server), bots, motion, opts.hz, room, address);
        m.avatar.0 = opts.avatar.clone();
        Ok(m)
    }

    #[allow(clippy::too_many_arguments)]
    fn assemble(
        rt: tokio::runtime::Runtime,
        session: Session,
        server: Option<RoomServer>,
        bots: Vec<tokio::task::JoinHandle<()>>,
        motion: LocalMotion,
        hz: u32,
        room: String,
        address: SocketAddr,
    ) -> LiveMeeting {
        if let Some(c) = rt.block_on(session.client()) {
            c.play_back(true);
        }
        let now = Instant::now();
        LiveMeeting {
            rt,
            session: Some(session),
            server,
            bots,
            start: now,
            seq: 0,
            next_send: now,
            interval: Duration::from_secs_f64(1.0 / hz.clamp(1, 120) as f64),
            last_pose: motion.base,
            motion,
            avatar: (crate::mesher::DEFAULT_AVATAR.into(), None),
            room,
            address,
        }
    }

    /// Meeting time: seconds since we joined.
    pub fn time(&self) -> f32 {
        self.start.elapsed().as_secs_f32()
    }

    /// Our motion (to wave, nod or shake from the keyboard).
    pub fn motion_mut(&mut self) -> &mut LocalMotion {
        &mut self.motion
    }

    /// Our motion.
    pub fn motion(&self) -> &LocalMotion {
        &self.motion
    }

    /// Whether this meeting runs its own server (the demo).
    pub fn hosts_server(&self) -> bool {
        self.server.is_some()
    }

    /// Sends our pose when one is due, and returns the room now.
    pub fn step(&mut self, now: Instant) -> Snapshot {
        let t = now.saturating_duration_since(self.start).as_secs_f32();
        match self.motion.pose(t) {
            Ok(p) => self.last_pose = p,
            Err(e) => tracing::warn!("our motion failed: {e:#}"),
        }
        let Some(session) = &self.session else {
            return Snapshot {
                connection: Connection::Reconnecting { attempt: 0, error: "left the meeting".into() },
                participants: Vec::new(),
                chat: Vec::new(),
                time: t,
            };
        };
        let due = now >= self.next_send;
        if due {
            self.seq = self.seq.wrapping_add(1);
            self.next_send = (self.next_send + self.interval).max(now);
        }
        let (seq, pose) = (self.seq, self.last_pose);
        let avatar = &mut self.avatar;
        let me = |id: u16, name: String, ping_ms: Option<u32>, avatar: &str| Participant {
            id,
            name,
            me: true,
            pose: Some(pose),
            playback: None,
            link: LinkStats::default(),
            ping_ms,
            avatar: Some(avatar.to_string()),
        };
        self.rt.block_on(async {
            let client = session.client().await;
            let Some(client) = client else {
                let (attempt, error) = match session.state().await {
                    SessionState::Reconnecting { attempt, last_error } => (attempt, last_error),
                    SessionState::Connected => (0, "reconnecting".into()),
                };
                return Snapshot {
                    connection: Connection::Reconnecting { attempt, error },
                    participants: vec![me(0, "you".into(), None, &avatar.0)],
                    chat: Vec::new(),
                    time: t,
                };
            };
            // A reconnected client starts with playback off, and without our avatar.
            client.play_back(true);
            if avatar.1 != Some(client.id) {
                match client.set_avatar(&avatar.0).await {
                    Ok(()) => avatar.1 = Some(client.id),
                    Err(e) => tracing::warn!("publishing our avatar failed: {e}"),
                }
            }
            if due {
                let _ = client.send_pose(&packet(seq, t, &pose));
            }
            let view = client.view().await;
            let played = client.sample(now);
            let mut participants =
                vec![me(client.id, client.name.clone(), view.pings.get(&client.id).copied(), &avatar.0)];
            for (id, name) in &view.participants {
                let (pose, playback) = match played.get(id) {
                    Some((s, kind)) => (Some(Pose { rotations: s.rotations, ..Default::default() }), Some(*kind)),
                    None => {
                        let latest = view.poses.get(id);
                        (latest.map(|p| Pose { rotations: p.pose.rotations(), ..Default::default() }), None)
                    }
                };
                participants.push(Participant {
                    id: *id,
                    name: name.clone(),
                    me: false,
                    pose,
                    playback,
                    link: view.links.get(id).copied().unwrap_or_default(),
                    ping_ms: view.pings.get(id).copied(),
                    avatar: view.avatars.get(id).cloned(),
                });
            }
            let name_of = |id: u16| {
                if id == client.id {
                    client.name.clone()
                } else {
                    view.participants.get(&id).cloned().unwrap_or_else(|| format!("#{id}"))
                }
            };
            let chat = view.chat.iter().map(|(id, text)| (name_of(*id), text.clone())).collect();
            Snapshot {
                connection: Connection::Connected {
                    id: client.id,
                    name: client.name.clone(),
                    rtt_ms: client.rtt().as_secs_f64() * 1e3,
                },
                participants,
                chat,
                time: t,
            }
        })
    }

    /// Says something to the room.
    pub fn say(&self, text: &str) -> Result<()> {
        let Some(session) = &self.session else { bail!("not in a meeting") };
        self.rt.block_on(async {
            match session.client().await {
                Some(c) => Ok(c.say(text).await?),
                None => bail!("not connected right now"),
            }
        })
    }

    /// Stops the in-process server (tests: the client then reconnects when it is back).
    pub fn stop_server(&mut self) {
        if let Some(s) = self.server.take() {
            s.close();
        }
    }

    /// Leaves the meeting (and stops a demo's bots and server).
    pub fn leave(mut self) {
        for b in self.bots.drain(..) {
            b.abort();
        }
        if let Some(s) = self.session.take() {
            self.rt.block_on(async {
                s.leave().await;
                tokio::time::sleep(Duration::from_millis(50)).await;
            });
        }
        if let Some(s) = self.server.take() {
            s.close();
        }
    }
}

/// A participant's pose on `seat` (seat index `k`): the seated legs and root, the joints of
/// the upper body from `remote`.
/// Without a pose yet, the seated pose itself.
pub fn on_seat(body: &Body, seat: &vistel_scene::Seat, k: usize, remote: Option<&Pose>) -> Result<Pose> {
    let seated = meeting::seated_pose(body, seat, k, &[])?;
    Ok(match remote {
        Some(r) => meeting::with_upper_body(&seated, r),
        None => seated,
    })
}
