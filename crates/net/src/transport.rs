//! QUIC transport (quinn): a room server and a client. Poses travel as unreliable datagrams,
//! control (join, welcome, refusals, participant changes) on one reliable stream per
//! connection. The server pins nothing; clients pin the server's certificate by its SHA-256
//! fingerprint, which the server prints.
//!
//! Fan-out: every tick the server sends each member the latest pose packet of every other
//! member that changed since the last tick, packed several to a datagram
//! (`[sender id u16][length u16][packet]…`), each packet a delta against the pose that
//! receiver last acknowledged from that sender where that is shorter (`relay`). Identity is
//! bound to the connection: the server stamps the sender id itself, so no client can move
//! another participant's avatar.

use crate::codec::{MAX_PACKET, PosePacket, QuantPose, decode, encode_delta, encode_full};
use crate::jitter::{JitterBuffer, JitterConfig, PoseSample, SampleKind};
use crate::relay::{AckQueue, Baselines, decode_acks, decode_relayed, is_ack};
use crate::token::{self, TokenError};
use quinn::crypto::rustls::{QuicClientConfig, QuicServerConfig};
use rustls::pki_types::{CertificateDer, PrivatePkcs8KeyDer, ServerName, UnixTime};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::sync::Mutex;

/// Control messages on the reliable stream (JSON, u16 length prefix).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Client → server: join `room` with `token`.
    Join {
        /// Room name.
        room: String,
        /// Room token from `vistel token`.
        token: String,
    },
    /// Server → client: admitted.
    Welcome {
        /// Your participant id.
        id: u16,
        /// Your display name (from the token).
        name: String,
        /// Everyone already in the room.
        participants: Vec<(u16, String)>,
        /// The avatar descriptions they have published.
        #[serde(default)]
        avatars: Vec<(u16, String)>,
    },
    /// Client → server: say something to the room.
    Say {
        /// The message (at most [`MAX_CHAT`] bytes).
        text: String,
    },
    /// Server → clients: someone said something (the server stamps who).
    Chat {
        /// Who said it.
        from: u16,
        /// What they said.
        text: String,
    },
    /// Client → server: publish your avatar description (a preset name or a body file's
    /// text, at most [`MAX_AVATAR`] bytes).
    SetAvatar {
        /// The description.
        description: String,
    },
    /// Server → clients: a participant's avatar description.
    Avatar {
        /// Whose.
        id: u16,
        /// The description.
        description: String,
    },
    /// Server → client: refused, and why.
    Refused {
        /// Human-readable reason.
        reason: String,
    },
    /// Server → client: someone joined.
    Joined {
        /// Their id.
        id: u16,
        /// Their name.
        name: String,
    },
    /// Server → client: someone left or timed out.
    Left {
        /// Their id.
        id: u16,
    },
    /// Server → clients, about once a second: each member's round-trip time to the server
    /// (milliseconds), so that everyone can show everyone's ping.
    Pings {
        /// (id, round-trip time in ms).
        pings: Vec<(u16, u32)>,
    },
}

/// Errors of the transport.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// Socket or endpoint trouble.
    #[error("network: {0}")]
    Io(#[from] std::io::Error),
    /// QUIC connection failed or closed.
    #[error("connection: {0}")]
    Connection(String),
    /// The server refused to admit us.
    #[error("the server refused to join: {0}")]
    Refused(String),
    /// A control message could not be read or written.
    #[error("control stream: {0}")]
    Control(String),
    /// TLS setup failed.
    #[error("TLS: {0}")]
    Tls(String),
}

const MAX_CONTROL: usize = 16 * 1024;

/// Longest chat message, bytes.
pub const MAX_CHAT: usize = 2000;
/// Longest avatar description, bytes.
pub const MAX_AVATAR: usize = 8 * 1024;
/// Chat messages a client keeps in its view.
const CHAT_HISTORY: usize = 100;

/// Shortest time between two ack datagrams from a client.
pub(crate) const ACK_INTERVAL: Duration = Duration::from_millis(8);

/// Expression id of the speaking (mouth-open) weight: speakers are relayed first when a
/// receiver's bandwidth is short.
pub const SPEAKING: u8 = 0;

/// A control message as it goes on the stream: u16 length, then the JSON.
fn control_frame(msg: &Control) -> Result<Vec<u8>, NetError> {
    let body = serde_json::to_vec(msg).map_err(|e| NetError::Control(e.to_string()))?;
    if body.len() > MAX_CONTROL {
        return Err(NetError::Control("message too large".into()));
    }
    let mut frame = Vec::with_capacity(2 + body.len());
    frame.extend((body.len() as u16).to_be_bytes());
    frame.extend(body);
    Ok(frame)
}

async fn write_control(send: &mut quinn::SendStream, msg: &Control) -> Result<(), NetError> {
    let frame = control_frame(msg)?;
    send.write_all(&frame).await.map_err(|e| NetError::Control(e.to_string()))
}

pub(crate) async fn read_control(recv: &mut quinn::RecvStream) -> Result<Control, NetError> {
    let mut len = [0u8; 2];
    recv.read_exact(&mut len).await.map_err(|e| NetError::Control(e.to_string()))?;
    let n = u16::from_be_bytes(len) as usize;
    if n > MAX_CONTROL {
        return Err(NetError::Control("message too large".into()));
    }
    let mut body = vec![0u8; n];
    recv.read_exact(&mut body).await.map_err(|e| NetError::Control(e.to_string()))?;
    serde_json::from_slice(&body).map_err(|e| NetError::Control(format!("bad message: {e}")))
}

/// The `ring` crypto provider. (rustls marks it deprecated for lacking post-quantum key
/// exchange; the alternative, aws-lc-rs, needs a C/CMake build we keep out of the project.)
#[allow(deprecated)]
fn ring_provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// SHA-256 of a certificate, as lowercase hex: what clients pin.
pub fn fingerprint(cert: &[u8]) -> String {
    Sha256::digest(cert).iter().map(|b| format!("{b:02x}")).collect()
}

/// Limits and timing of a [`RoomServer`].
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// The secret tokens are checked against.
    pub secret: Vec<u8>,
    /// Most participants per room.
    pub capacity: usize,
    /// Fan-out period.
    pub tick: Duration,
    /// A client silent this long is dropped.
    pub idle_timeout: Duration,
    /// Most pose datagrams per second accepted from one connection.
    pub max_packets_per_second: u32,
    /// Most pose bytes per second accepted from one connection.
    pub max_bytes_per_second_per_sender: u32,
    /// A certificate chain and private key (PEM files) to serve instead of a fresh
    /// self-signed certificate.
    pub certificate: Option<(std::path::PathBuf, std::path::PathBuf)>,
    /// Most pose bytes per second sent to one receiver; when the room's poses exceed it, the
    /// participants nearest the receiver are sent first and the rest wait for later ticks.
    pub max_bytes_per_second_per_receiver: u32,
}

impl ServerConfig {
    /// Defaults: 16 per room, fan-out every 2 ms (a pose waits at most that long before it
    /// is relayed: `vistel loadtest --tick-ms` on a 2-core machine, 100 participants at
    /// 60 Hz, gave relay latency p99 under 5 ms at 2 ms and about 10 ms at 4 ms; a tick
    /// with no new pose sends nothing, so a quiet room costs little), 5 s timeout, 240
    /// packets and 64 kB per second from each client, 5 Mbit/s to each receiver.
    pub fn new(secret: Vec<u8>) -> Self {
        ServerConfig {
            secret,
            capacity: 16,
            tick: Duration::from_millis(2),
            idle_timeout: Duration::from_secs(5),
            max_packets_per_second: 240,
            max_bytes_per_second_per_sender: 64_000,
            max_bytes_per_second_per_receiver: 625_000,
            certificate: None,
        }
    }
}

/// Counters the server keeps.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ServerStats {
    /// Pose packets accepted.
    pub poses: u64,
    /// Datagrams dropped as malformed.
    pub malformed: u64,
    /// Datagrams dropped by the rate limit.
    pub rate_limited: u64,
    /// Joins refused.
    pub refused: u64,
    /// Datagrams sent by the fan-out.
    pub sent: u64,
    /// Poses held back a tick by a receiver's bandwidth cap.
    pub deferred: u64,
    /// Poses relayed as deltas against a receiver's acknowledged baseline.
    pub relayed_delta: u64,
    /// Poses relayed as full packets.
    pub relayed_full: u64,
    /// Pose bytes relayed (packets, without the per-pose id and length).
    pub relayed_bytes: u64,
    /// Ack datagrams accepted.
    pub acks: u64,
    /// Chat messages relayed.
    pub chats: u64,
    /// Control messages refused (too long, empty, or not for a client to send).
    pub bad_control: u64,
    /// Poses replaced by a newer one from the same sender before any fan-out relayed them
    /// (a sender faster than the tick, or a burst after a stall): never relayed.
    pub superseded: u64,
}

impl ServerStats {
    /// What was counted since `before` (an earlier reading of the same server).
    pub fn since(&self, before: &ServerStats) -> ServerStats {
        ServerStats {
            poses: self.poses.saturating_sub(before.poses),
            malformed: self.malformed.saturating_sub(before.malformed),
            rate_limited: self.rate_limited.saturating_sub(before.rate_limited),
            refused: self.refused.saturating_sub(before.refused),
            sent: self.sent.saturating_sub(before.sent),
            deferred: self.deferred.saturating_sub(before.deferred),
            relayed_delta: self.relayed_delta.saturating_sub(before.relayed_delta),
            relayed_full: self.relayed_full.saturating_sub(before.relayed_full),
            relayed_bytes: self.relayed_bytes.saturating_sub(before.relayed_bytes),
            acks: self.acks.saturating_sub(before.acks),
            chats: self.chats.saturating_sub(before.chats),
            bad_control: self.bad_control.saturating_sub(before.bad_control),
            superseded: self.superseded.saturating_sub(before.superseded),
        }
    }
}

struct Member {
    name: String,
    conn: quinn::Connection,
    control: Arc<Mutex<quinn::SendStream>>,
    /// Latest pose: version, packet, root position and speaking weight (decoded once on
    /// arrival).
    latest: Option<(u64, bytes::Bytes, glam::Vec3, f32)>,
    /// Version of each sender's packet this member last received.
    seen: BTreeMap<u16, u64>,
    /// Whether the next fan-out must look at every sender's latest pose for this member,
    /// not only the poses that arrived since the last tick: a new member (full state at
    /// once), or one whose bandwidth cap held poses back.
    catch_up: bool,
    /// This member's recent poses as a sender (baselines for deltas), latest last.
    history: Baselines,
    /// Per sender: the latest sequence this member acknowledged decoding.
    acked: BTreeMap<u16, u16>,
    /// The avatar description this member published.
    avatar: Option<String>,
    /// Bytes this member may still receive (token bucket refilled each tick).
    budget: f64,
}

/// The rooms and their members: all the state fan-out needs, behind one interface (a
/// multi-server deployment would put this behind a message bus).
#[derive(Default)]
struct Rooms {
    rooms: BTreeMap<String, BTreeMap<u16, Member>>,
    next_id: u16,
    version: u64,
    /// `version` at the last fan-out: poses newer than it are the ones to relay.
    fanned: u64,
    stats: ServerStats,
}

/// A running room server.
pub struct RoomServer {
    endpoint: quinn::Endpoint,
    fingerprint: String,
    rooms: Arc<Mutex<Rooms>>,
}

impl RoomServer {
    /// Binds `addr` with a fresh self-signed certificate and starts serving (on the current
    /// tokio runtime).
    pub fn bind(addr: SocketAddr, config: ServerConfig) -> Result<RoomServer, NetError> {
        let (chain, key): (Vec<CertificateDer<'static>>, rustls::pki_types::PrivateKeyDer<'static>) =
            match &config.certificate {
                Some((cert_path, key_path)) => {
                    use rustls::pki_types::pem::PemObject;
                    let chain = CertificateDer::pem_file_iter(cert_path)
                        .and_then(|it| it.collect::<Result<Vec<_>, _>>())
                        .map_err(|e| NetError::Tls(format!("certificate {}: {e}", cert_path.display())))?;
                    if chain.is_empty() {
                        return Err(NetError::Tls(format!(
                            "certificate {}: no certificate in the file",
                            cert_path.display()
                        )));
                    }
                    let key = rustls::pki_types::PrivateKeyDer::from_pem_file(key_path)
                        .map_err(|e| NetError::Tls(format!("private key {}: {e}", key_path.display())))?;
                    (chain, key)
                }
                None => {
                    let cert = rcgen::generate_simple_self_signed(vec!["vistel".into()])
                        .map_err(|e| NetError::Tls(e.to_string()))?;
                    (
                        vec![CertificateDer::from(cert.cert)],
                        PrivatePkcs8KeyDer::from(cert.signing_key.serialize_der()).into(),
                    )
                }
            };
        let fp = fingerprint(&chain[0]);
        let provider = ring_provider();
        let tls = rustls::ServerConfig::builder_with_provider(provider)
            .with_protocol_versions(&[&rustls::version::TLS13])
            .map_err(|e| NetError::Tls(e.to_string()))?
            .with_no_client_auth()
            .with_single_cert(chain, key)
            .map_err(|e| NetError::Tls(e.to_string()))?;
        let mut tls = tls;
        tls.alpn_protocols = vec![b"vistel/1".to_vec()];
        let qtls = QuicServerConfig::try_from(tls).map_err(|e| NetError::Tls(e.to_string()))?;
        let mut sc = quinn::ServerConfig::with_crypto(Arc::new(qtls));
        let mut transport = quinn::TransportConfig::default();
        transport.max_idle_timeout(Some(
            config.idle_timeout.try_into().map_err(|_| NetError::Tls("idle timeout too long".into()))?,
        ));
        transport.datagram_receive_buffer_size(Some(1 << 20));
        transport.ack_frequency_config(Some(sparse_acks()));
        sc.transport_config(Arc::new(transport));
        let endpoint = endpoint_on(addr, Some(sc))?;
        let rooms = Arc::new(Mutex::new(Rooms::default()));
        let config = Arc::new(config);
        let (ep, r, c) = (endpoint.clone(), rooms.clone(), config.clone());
        tokio::spawn(async move {
            while let Some(incoming) = ep.accept().await {
                let (r, c) = (r.clone(), c.clone());
                tokio::spawn(async move {
                    if let Ok(conn) = incoming.await {
                        serve(conn, r, c).await;
                    }
                });
            }
        });
        let r = rooms.clone();
        tokio::spawn(async move {
            let mut interval = tokio::time::interval(PING_INTERVAL);
            loop {
                interval.tick().await;
                // Gathered under the rooms' lock, written after it is released: a hundred
                // stream writes must not hold up the poses (they did, by ~10 ms a second).
                let sends: Vec<(Vec<Arc<Mutex<quinn::SendStream>>>, Control)> = {
                    let g = r.lock().await;
                    g.rooms
                        .values()
                        .map(|members| {
                            let pings = members
                                .iter()
                                .map(|(id, m)| (*id, m.conn.rtt().as_millis().min(u32::MAX as u128) as u32));
                            (
                                members.values().map(|m| m.control.clone()).collect(),
                                Control::Pings { pings: pings.collect() },
                            )
                        })
                        .collect()
                };
                for (streams, msg) in sends {
                    let Ok(frame) = control_frame(&msg) else { continue };
                    for s in streams {
                        let _ = s.lock().await.write_all(&frame).await;
                    }
                }
            }
        });
        let (r, c) = (rooms.clone(), config.clone());
        tokio::spawn(async move {
            let mut interval = tokio::time::interval(c.tick);
            loop {
                interval.tick().await;
                fan_out(&r, &c).await;
            }
        });
        Ok(RoomServer { endpoint, fingerprint: fp, rooms })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> Result<SocketAddr, NetError> {
        Ok(self.endpoint.local_addr()?)
    }

    /// SHA-256 fingerprint of its certificate (what clients pin).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// Its counters.
    pub async fn stats(&self) -> ServerStats {
        self.rooms.lock().await.stats.clone()
    }

    /// Who is in `room`.
    pub async fn participants(&self, room: &str) -> Vec<(u16, String)> {
        self.rooms
            .lock()
            .await
            .rooms
            .get(room)
            .map(|m| m.iter().map(|(id, m)| (*id, m.name.clone())).collect())
            .unwrap_or_default()
    }

    /// Stops accepting and closes every connection.
    pub fn close(&self) {
        self.endpoint.close(0u32.into(), b"server shutting down");
    }
}

async fn broadcast(rooms: &Rooms, room: &str, except: u16, msg: &Control) {
    if let Some(members) = rooms.rooms.get(room) {
        for (id, m) in members {
            if *id != except {
                let mut s = m.control.lock().await;
                let _ = write_control(&mut s, msg).await;
            }
        }
    }
}

async fn serve(conn: quinn::Connection, rooms: Arc<Mutex<Rooms>>, config: Arc<ServerConfig>) {
    let Ok(Ok((mut send, mut recv))) = tokio::time::timeout(Duration::from_secs(5), conn.accept_bi()).await else {
        return;
    };
    let Ok(Ok(Control::Join { room, token: tok })) =
        tokio::time::timeout(Duration::from_secs(5), read_control(&mut recv)).await
    else {
        let _ = write_control(&mut send, &Control::Refused { reason: "expected a join request".into() }).await;
        return;
    };
    let now = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let grant = match token::verify(&config.secret, Some(&tok), &room, now) {
        Ok(g) => g,
        Err(e) => {
            rooms.lock().await.stats.refused += 1;
            let _ = write_control(&mut send, &Control::Refused { reason: e.to_string() }).await;
            let _ = send.finish();
            tokio::time::sleep(Duration::from_millis(100)).await;
            conn.close(1u32.into(), b"refused");
            return;
        }
    };
    let control = Arc::new(Mutex::new(send));
    let id = {
        let mut g = rooms.lock().await;
        let full = g.rooms.get(&room).is_some_and(|m| m.len() >= config.capacity);
        if full {
            g.stats.refused += 1;
            let _ = write_control(
                &mut *control.lock().await,
                &Control::Refused { reason: format!("room `{room}` is full") },
            )
            .await;
            return;
        }
        g.next_id = g.next_id.wrapping_add(1).max(1);
        let id = g.next_id;
        let participants: Vec<(u16, String)> =
            g.rooms.get(&room).map(|m| m.iter().map(|(i, m)| (*i, m.name.clone())).collect()).unwrap_or_default();
        let avatars: Vec<(u16, String)> = g
            .rooms
            .get(&room)
            .map(|m| m.iter().filter_map(|(i, m)| m.avatar.clone().map(|a| (*i, a))).collect())
            .unwrap_or_default();
        let welcome = Control::Welcome { id, name: grant.name.clone(), participants, avatars };
        if write_control(&mut *control.lock().await, &welcome).await.is_err() {
            return;
        }
        broadcast(&g, &room, id, &Control::Joined { id, name: grant.name.clone() }).await;
        g.rooms.entry(room.clone()).or_default().insert(
            id,
            Member {
                name: grant.name.clone(),
                conn: conn.clone(),
                control: control.clone(),
                latest: None,
                seen: BTreeMap::new(),
                catch_up: true,
                history: Baselines::default(),
                acked: BTreeMap::new(),
                avatar: None,
                budget: config.max_bytes_per_second_per_receiver as f64 * config.tick.as_secs_f64(),
            },
        );
        id
    };
    // Datagrams until the connection goes (closed, timed out or reset).
    // Packets and bytes received in the current one-second window.
    let mut window = (Instant::now(), 0u32, 0usize);
    // Acks are counted apart from poses (a receiver in a full room acks often).
    let mut ack_window = (Instant::now(), 0u32);
    // Control messages from the client, until it closes its stream (or the connection goes)
    // when it leaves.
    let (control_tx, mut control_rx) = tokio::sync::mpsc::channel::<Result<Control, NetError>>(16);
    tokio::spawn(async move {
        loop {
            let msg = read_control(&mut recv).await;
            let end = msg.is_err();
            if control_tx.send(msg).await.is_err() || end {
                break;
            }
        }
    });
    loop {
        tokio::select! {
            d = conn.read_datagram() => {
                let Ok(bytes) = d else { break };
                let mut g = rooms.lock().await;
                if is_ack(&bytes) {
                    if ack_window.0.elapsed() >= Duration::from_secs(1) {
                        ack_window = (Instant::now(), 0);
                    }
                    ack_window.1 += 1;
                    if ack_window.1 > config.max_packets_per_second {
                        g.stats.rate_limited += 1;
                        continue;
                    }
                    let Some(acks) = decode_acks(&bytes) else {
                        g.stats.malformed += 1;
                        continue;
                    };
                    g.stats.acks += 1;
                    // Only about current members (so a client cannot grow the server's state).
                    if let Some(members) = g.rooms.get_mut(&room) {
                        let known: Vec<(u16, u16)> =
                            acks.into_iter().filter(|(sender, _)| *sender != id && members.contains_key(sender)).collect();
                        if let Some(me) = members.get_mut(&id) {
                            me.acked.extend(known);
                        }
                    }
                    continue;
                }
                if window.0.elapsed() >= Duration::from_secs(1) {
                    window = (Instant::now(), 0, 0);
                }
                window.1 += 1;
                window.2 += bytes.len();
                if window.1 > config.max_packets_per_second || window.2 > config.max_bytes_per_second_per_sender as usize {
                    g.stats.rate_limited += 1;
                    continue;
                }
                let packet = match (bytes.len() <= MAX_PACKET).then(|| decode(&bytes, None)) {
                    Some(Ok(p)) => p,
                    _ => {
                        g.stats.malformed += 1;
                        continue;
                    }
                };
                let root = packet.pose.root_position();
                let speaking = packet.pose.expression_weights().iter().find(|(k, _)| *k == SPEAKING).map_or(0.0, |e| e.1);
                g.stats.poses += 1;
                g.version += 1;
                let (v, fanned) = (g.version, g.fanned);
                if let Some(m) = g.rooms.get_mut(&room).and_then(|r| r.get_mut(&id)) {
                    // The previous pose was never relayed when no fan-out came since it.
                    let replaced = m.latest.replace((v, bytes, root, speaking)).is_some_and(|l| l.0 > fanned);
                    m.history.insert(packet.sequence, packet.timestamp_ms, Arc::new(packet.pose));
                    g.stats.superseded += u64::from(replaced);
                }
            }
            msg = control_rx.recv() => {
                let Some(Ok(msg)) = msg else { break };
                let mut g = rooms.lock().await;
                let reply = match msg {
                    Control::Say { text } if !text.trim().is_empty() && text.len() <= MAX_CHAT => {
                        g.stats.chats += 1;
                        Some(Control::Chat { from: id, text })
                    }
                    Control::SetAvatar { description } if description.len() <= MAX_AVATAR => {
                        if let Some(me) = g.rooms.get_mut(&room).and_then(|r| r.get_mut(&id)) {
                            me.avatar = Some(description.clone());
                        }
                        Some(Control::Avatar { id, description })
                    }
                    _ => {
                        g.stats.bad_control += 1;
                        None
                    }
                };
                if let Some(reply) = reply {
                    // Chat goes to everyone, the sender included (it confirms); avatars to
                    // the others.
                    let except = if matches!(reply, Control::Chat { .. }) { 0 } else { id };
                    broadcast(&g, &room, except, &reply).await;
                }
            }
        }
    }
    let mut g = rooms.lock().await;
    if let Some(r) = g.rooms.get_mut(&room) {
        r.remove(&id);
        for m in r.values_mut() {
            m.acked.remove(&id);
            m.seen.remove(&id);
        }
        if r.is_empty() {
            g.rooms.remove(&room);
        }
    }
    broadcast(&g, &room, id, &Control::Left { id }).await;
}

/// A sender's latest pose as the fan-out sees it.
struct Latest {
    sender: u16,
    version: u64,
    full: bytes::Bytes,
    root: glam::Vec3,
    speaking: f32,
    /// Sequence and sender time of the pose, and the pose.
    coded: Option<(u16, u32, Arc<QuantPose>)>,
}

/// One fan-out tick: each member gets the poses that arrived since the last tick (all the
/// latest poses when it is catching up), each as a delta against the pose it acknowledged
/// where that is shorter, packed into datagrams of at most 1,200 bytes. Each delta is coded
/// once per tick however many receivers share its baseline; the packets are shared, not
/// copied. The work is proportional to the poses relayed, not to the room's size squared.
async fn fan_out(rooms: &Arc<Mutex<Rooms>>, config: &ServerConfig) {
    let mut g = rooms.lock().await;
    let g = &mut *g;
    let (mut sent, mut deferred) = (0, 0);
    let (mut n_delta, mut n_full, mut bytes_out) = (0, 0, 0);
    let per_tick = config.max_bytes_per_second_per_receiver as f64 * config.tick.as_secs_f64();
    let fanned = std::mem::replace(&mut g.fanned, g.version);
    for members in g.rooms.values_mut() {
        let latest: Vec<Latest> = members
            .iter()
            .filter_map(|(id, m)| {
                let (v, b, r, sp) = m.latest.as_ref()?;
                let coded = m.history.last().map(|(q, t, p)| (q, t, p.clone()));
                Some(Latest { sender: *id, version: *v, full: b.clone(), root: *r, speaking: *sp, coded })
            })
            .collect();
        let fresh: Vec<usize> = (0..latest.len()).filter(|&i| latest[i].version > fanned).collect();
        let all: Vec<usize> = (0..latest.len()).collect();
        let due = |id: u16, m: &Member| -> Vec<usize> {
            let from = if m.catch_up { &all } else { &fresh };
            from.iter()
                .copied()
                .filter(|&i| latest[i].sender != id && m.seen.get(&latest[i].sender) != Some(&latest[i].version))
                .collect()
        };
        // What each member is due this tick (in member order), and the deltas that needs,
        // each coded once: (sender, acknowledged baseline).
        let dues: Vec<Vec<usize>> = members.iter().map(|(&id, m)| due(id, m)).collect();
        let mut deltas: std::collections::HashMap<(u16, u16), Option<bytes::Bytes>> = std::collections::HashMap::new();
        for (m, due) in members.values().zip(&dues) {
            for &i in due {
                let l = &latest[i];
                let (Some((seq, ts, pose)), Some(&base)) = (&l.coded, m.acked.get(&l.sender)) else { continue };
                if base == *seq {
                    continue;
                }
                deltas.entry((l.sender, base)).or_insert_with(|| {
                    let b = members.get(&l.sender)?.history.get(base)?;
                    let d = encode_delta(*seq, *ts, base, b, pose);
                    (d.len() < l.full.len()).then(|| d.into())
                });
            }
        }
        for ((&id, m), mut order) in members.iter_mut().zip(dues) {
            // Refill the bucket (at most one second's worth banked).
            m.budget = (m.budget + per_tick).min(per_tick / config.tick.as_secs_f64().max(1e-6));
            m.catch_up = false;
            // Only when the cap binds: speaking and nearer participants first (a speaker
            // counts as four times nearer; a receiver that has not sent a pose yet stands at
            // the origin).
            if order.iter().map(|&i| latest[i].full.len() as f64).sum::<f64>() > m.budget {
                let me = latest.iter().find(|l| l.sender == id).map_or(glam::Vec3::ZERO, |l| l.root);
                let key = |i: usize| (me - latest[i].root).length() / (1.0 + 3.0 * latest[i].speaking.clamp(0.0, 1.0));
                order.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
            }
            let limit = m.conn.max_datagram_size().unwrap_or(1200).min(1200);
            let mut datagram = Vec::with_capacity(limit);
            for i in order {
                let l = &latest[i];
                let delta = m.acked.get(&l.sender).and_then(|&base| deltas.get(&(l.sender, base))).cloned().flatten();
                let bytes = delta.as_ref().unwrap_or(&l.full);
                if m.budget < bytes.len() as f64 {
                    deferred += 1;
                    m.catch_up = true;
                    continue;
                }
                if datagram.len() + 4 + bytes.len() > limit && !datagram.is_empty() {
                    let full = std::mem::replace(&mut datagram, Vec::with_capacity(limit));
                    let _ = m.conn.send_datagram(full.into());
                    sent += 1;
                }
                m.budget -= bytes.len() as f64;
                if delta.is_some() {
                    n_delta += 1;
                } else {
                    n_full += 1;
                }
                bytes_out += bytes.len() as u64;
                datagram.extend(l.sender.to_be_bytes());
                datagram.extend((bytes.len() as u16).to_be_bytes());
                datagram.extend_from_slice(bytes);
                m.seen.insert(l.sender, l.version);
            }
            if !datagram.is_empty() {
                let _ = m.conn.send_datagram(datagram.into());
                sent += 1;
            }
        }
    }
    g.stats.sent += sent;
    g.stats.deferred += deferred;
    g.stats.relayed_delta += n_delta;
    g.stats.relayed_full += n_full;
    g.stats.relayed_bytes += bytes_out;
}

/// Pins one server certificate by fingerprint.
#[derive(Debug)]
struct Pinned {
    fingerprint: String,
    provider: Arc<rustls::crypto::CryptoProvider>,
}

impl rustls::client::danger::ServerCertVerifier for Pinned {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp: &[u8],
        _now: UnixTime,
    ) -> Result<rustls::client::danger::ServerCertVerified, rustls::Error> {
        if fingerprint(end_entity) == self.fingerprint {
            Ok(rustls::client::danger::ServerCertVerified::assertion())
        } else {
            Err(rustls::Error::General("server certificate does not match the pinned fingerprint".into()))
        }
    }
    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &rustls::DigitallySignedStruct,
    ) -> Result<rustls::client::danger::HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.provider.signature_verification_algorithms)
    }
    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &rustls::DigitallySignedStruct,
    ) -> Result<rustls::client::danger::HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.provider.signature_verification_algorithms)
    }
    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.provider.signature_verification_algorithms.supported_schemes()
    }
}

/// How long a client waits for the server to answer a connection attempt.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// How often the server tells everyone everyone's round-trip time.
pub const PING_INTERVAL: Duration = Duration::from_secs(1);

/// What this client receives from one other participant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkStats {
    /// Pose packets received.
    pub received: u64,
    /// Sequence numbers skipped between received packets (lost somewhere on the way, or
    /// dropped by the server's bandwidth cap).
    pub lost: u64,
    /// Bytes of pose data received.
    pub bytes: u64,
    /// Highest sequence number seen.
    last_sequence: Option<u16>,
    /// Bytes received in the current one-second window, and when it began (seconds since
    /// the client started).
    window: (f64, u64),
    /// Bytes per second over the last complete window.
    pub bytes_per_second: f64,
}

impl LinkStats {
    /// Records a packet of sequence `seq` and `bytes` wire bytes arriving at `t` seconds.
    pub fn record(&mut self, seq: u16, bytes: usize, t: f64) {
        self.received += 1;
        self.bytes += bytes as u64;
        match self.last_sequence {
            // A newer packet (wrapping): the sequences between were lost.
            Some(last) if seq.wrapping_sub(last) != 0 && seq.wrapping_sub(last) < 0x8000 => {
                self.lost += (seq.wrapping_sub(last) - 1) as u64;
                self.last_sequence = Some(seq);
            }
            // A late or duplicated packet: it fills no gap we counted, keep the newest.
            Some(_) => {}
            None => self.last_sequence = Some(seq),
        }
        if t - self.window.0 >= 1.0 {
            self.bytes_per_second = self.window.1 as f64 / (t - self.window.0);
            self.window = (t, 0);
        }
        self.window.1 += bytes as u64;
    }

    /// The fraction of packets lost, 0 to 1.
    pub fn loss(&self) -> f64 {
        let total = self.received + self.lost;
        if total == 0 { 0.0 } else { self.lost as f64 / total as f64 }
    }
}

/// What a client knows about the room.
#[derive(Debug, Clone, Default)]
pub struct RoomView {
    /// Other participants: id → name.
    pub participants: BTreeMap<u16, String>,
    /// Latest pose of each, decoded (deltas from the server against their baselines);
    /// shared with the [`Arrival`]s of [`Client::subscribe`].
    pub poses: BTreeMap<u16, Arc<PosePacket>>,
    /// Datagrams that could not be unpacked.
    pub malformed: u64,
    /// Deltas that arrived against a baseline this client no longer held (dropped).
    pub missing_baseline: u64,
    /// The last chat messages: (who, what), oldest first; our own come back too.
    pub chat: Vec<(u16, String)>,
    /// Avatar descriptions the others published.
    pub avatars: BTreeMap<u16, String>,
    /// What we receive from each of the others.
    pub links: BTreeMap<u16, LinkStats>,
    /// Everyone's round-trip time to the server (ms), ours included, as the server last
    /// reported it.
    pub pings: BTreeMap<u16, u32>,
}

/// Socket buffers asked for (the kernel caps them at `net.core.rmem_max` / `wmem_max`): a
/// server relaying a full room, or one endpoint carrying many simulated participants,
/// receives tens of thousands of datagrams a second, and the default ~200 kB buffer
/// overflows (lost poses) whenever its task is a millisecond late.
const SOCKET_BUFFER: usize = 4 << 20;

/// A QUIC endpoint bound to `addr` with large socket buffers; a server when `server` is
/// given.
fn endpoint_on(addr: SocketAddr, server: Option<quinn::ServerConfig>) -> Result<quinn::Endpoint, NetError> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    if addr.is_ipv6() {
        // Dual-stack where the platform allows it, as `quinn::Endpoint::client` does.
        let _ = socket.set_only_v6(false);
    }
    // Best effort: a smaller buffer still works.
    let _ = socket.set_recv_buffer_size(SOCKET_BUFFER);
    let _ = socket.set_send_buffer_size(SOCKET_BUFFER);
    socket.bind(&addr.into())?;
    let runtime = quinn::default_runtime().ok_or_else(|| NetError::Connection("no async runtime".into()))?;
    Ok(quinn::Endpoint::new(quinn::EndpointConfig::default(), server, socket.into(), runtime)?)
}

/// How often a peer is asked to acknowledge QUIC packets: poses travel as datagrams, which
/// are never retransmitted, so acknowledgements serve only congestion control and loss
/// detection; by default a peer acknowledges every other packet, and in a full room those
/// acknowledgements were a third of all packets on the wire. One acknowledgement per 16
/// packets, or within 25 ms (the QUIC acknowledgement-frequency extension; a peer without
/// it keeps its default).
fn sparse_acks() -> quinn::AckFrequencyConfig {
    let mut c = quinn::AckFrequencyConfig::default();
    c.ack_eliciting_threshold(quinn::VarInt::from_u32(16)).max_ack_delay(Some(Duration::from_millis(25)));
    c
}

/// A client-side QUIC endpoint on an ephemeral port of the address family of `server`.
pub fn client_endpoint(server: SocketAddr) -> Result<quinn::Endpoint, NetError> {
    let bind: SocketAddr = if server.is_ipv6() { "[::]:0".parse() } else { "0.0.0.0:0".parse() }
        .map_err(|_| NetError::Connection("bind address".into()))?;
    endpoint_on(bind, None)
}

/// A connection that has joined a room: what [`handshake`] gives back.
pub(crate) struct Joined {
    pub(crate) conn: quinn::Connection,
    pub(crate) send: quinn::SendStream,
    pub(crate) recv: quinn::RecvStream,
    pub(crate) id: u16,
    pub(crate) name: String,
    pub(crate) participants: Vec<(u16, String)>,
    pub(crate) avatars: Vec<(u16, String)>,
}

/// Connects to `server` over `endpoint` (pinning `fingerprint`), opens the control stream
/// and joins `room` with `token`: the part every kind of participant shares.
pub(crate) async fn handshake(
    endpoint: &quinn::Endpoint,
    server: SocketAddr,
    fingerprint: &str,
    room: &str,
    token: &str,
) -> Result<Joined, NetError> {
    let provider = ring_provider();
    let mut tls = rustls::ClientConfig::builder_with_provider(provider.clone())
        .with_protocol_versions(&[&rustls::version::TLS13])
        .map_err(|e| NetError::Tls(e.to_string()))?
        .dangerous()
        .with_custom_certificate_verifier(Arc::new(Pinned { fingerprint: fingerprint.to_lowercase(), provider }))
        .with_no_client_auth();
    tls.alpn_protocols = vec![b"vistel/1".to_vec()];
    let qtls = QuicClientConfig::try_from(tls).map_err(|e| NetError::Tls(e.to_string()))?;
    let mut client_config = quinn::ClientConfig::new(Arc::new(qtls));
    // Keep the connection alive while we only listen: the server drops silent clients.
    let mut transport = quinn::TransportConfig::default();
    transport.keep_alive_interval(Some(Duration::from_millis(400)));
    transport.ack_frequency_config(Some(sparse_acks()));
    client_config.transport_config(Arc::new(transport));
    let connecting =
        endpoint.connect_with(client_config, server, "vistel").map_err(|e| NetError::Connection(e.to_string()))?;
    let conn = tokio::time::timeout(CONNECT_TIMEOUT, connecting)
        .await
        .map_err(|_| {
            NetError::Connection(format!(
                "no answer from {server} within {} s: is the server running there, and its UDP port open?",
                CONNECT_TIMEOUT.as_secs()
            ))
        })?
        .map_err(|e| NetError::Connection(e.to_string()))?;
    let (mut send, mut recv) = conn.open_bi().await.map_err(|e| NetError::Connection(e.to_string()))?;
    write_control(&mut send, &Control::Join { room: room.into(), token: token.into() }).await?;
    match read_control(&mut recv).await? {
        Control::Welcome { id, name, participants, avatars } => {
            Ok(Joined { conn, send, recv, id, name, participants, avatars })
        }
        Control::Refused { reason } => Err(NetError::Refused(reason)),
        other => Err(NetError::Control(format!("unexpected {other:?}"))),
    }
}

/// The packets of a relayed datagram (`[sender id u16][length u16][packet]…`), in order;
/// `Err(())` once for a datagram cut short (the rest is unreadable).
pub(crate) fn relayed_packets(d: &[u8]) -> impl Iterator<Item = Result<(u16, &[u8]), ()>> + '_ {
    let mut i = 0;
    std::iter::from_fn(move || {
        if i + 4 > d.len() {
            return None;
        }
        let sender = u16::from_be_bytes([d[i], d[i + 1]]);
        let n = u16::from_be_bytes([d[i + 2], d[i + 3]]) as usize;
        if i + 4 + n > d.len() {
            i = d.len();
            return Some(Err(()));
        }
        i += 4 + n;
        Some(Ok((sender, &d[i - n..i])))
    })
}

/// A connected participant.
pub struct Client {
    /// Our id in the room.
    pub id: u16,
    /// Our display name (from the token).
    pub name: String,
    conn: quinn::Connection,
    _endpoint: quinn::Endpoint,
    control: Arc<Mutex<quinn::SendStream>>,
    view: Arc<Mutex<RoomView>>,
    feed: Feed,
    playback: Playback,
    playback_on: Arc<std::sync::atomic::AtomicBool>,
    epoch: Instant,
}

/// One jitter buffer per remote participant.
type Playback = Arc<std::sync::Mutex<BTreeMap<u16, JitterBuffer>>>;

type Feed = Arc<std::sync::Mutex<Option<tokio::sync::mpsc::UnboundedSender<Arrival>>>>;

/// One pose packet as it arrived at a client.
#[derive(Debug, Clone)]
pub struct Arrival {
    /// Sender's participant id (stamped by the server).
    pub sender: u16,
    /// The pose, decoded (a delta against its baseline); the same one the room view holds.
    pub pose: Arc<PosePacket>,
    /// Bytes it took on the wire (fewer than a full packet when it came as a delta).
    pub wire_bytes: usize,
    /// When it arrived.
    pub at: Instant,
}

impl Arrival {
    /// The pose as a self-contained packet (what a full update of it would be).
    pub fn packet(&self) -> Vec<u8> {
        encode_full(self.pose.sequence, self.pose.timestamp_ms, &self.pose.pose)
    }
}

impl Client {
    /// Connects to `server` (pinning `fingerprint`) and joins `room` with `token`.
    pub async fn join(server: SocketAddr, fingerprint: &str, room: &str, token: &str) -> Result<Client, NetError> {
        let endpoint = client_endpoint(server)?;
        Client::join_via(&endpoint, server, fingerprint, room, token).await
    }

    /// [`Client::join`] over an endpoint of the caller's (see [`client_endpoint`]), which
    /// several clients may share: one socket and one receive loop for all of them (what a
    /// load generator simulating many participants on one machine wants).
    pub async fn join_via(
        endpoint: &quinn::Endpoint,
        server: SocketAddr,
        fingerprint: &str,
        room: &str,
        token: &str,
    ) -> Result<Client, NetError> {
        let Joined { conn, send, mut recv, id, name, participants, avatars } =
            handshake(endpoint, server, fingerprint, room, token).await?;
        let view = Arc::new(Mutex::new(RoomView {
            participants: participants.into_iter().collect(),
            avatars: avatars.into_iter().collect(),
            ..Default::default()
        }));
        let send = Arc::new(Mutex::new(send));
        let v = view.clone();
        let playback: Playback = Arc::default();
        let epoch = Instant::now();
        let pbl = playback.clone();
        let keep = send.clone();
        tokio::spawn(async move {
            let _keep = keep; // closing it tells the server we left
            while let Ok(msg) = read_control(&mut recv).await {
                let mut g = v.lock().await;
                match msg {
                    Control::Joined { id, name } => {
                        g.participants.insert(id, name);
                    }
                    Control::Chat { from, text } => {
                        g.chat.push((from, text));
                        let excess = g.chat.len().saturating_sub(CHAT_HISTORY);
                        g.chat.drain(..excess);
                    }
                    Control::Avatar { id, description } => {
                        g.avatars.insert(id, description);
                    }
                    Control::Pings { pings } => {
                        g.pings = pings.into_iter().collect();
                    }
                    Control::Left { id } => {
                        g.participants.remove(&id);
                        g.poses.remove(&id);
                        g.avatars.remove(&id);
                        g.links.remove(&id);
                        if let Ok(mut b) = pbl.lock() {
                            b.remove(&id);
                        }
                    }
                    _ => {}
                }
            }
        });
        let (c, v) = (conn.clone(), view.clone());
        let feed: Feed = Arc::default();
        let f = feed.clone();
        let pb = playback.clone();
        let playback_on = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let on = playback_on.clone();
        tokio::spawn(async move {
            // Each sender's recent poses (baselines of the server's deltas), and the
            // acknowledgements not yet sent.
            let mut baselines: BTreeMap<u16, Baselines> = BTreeMap::new();
            let mut acks = AckQueue::new(ACK_INTERVAL);
            while let Ok(d) = c.read_datagram().await {
                let at = Instant::now();
                let mut g = v.lock().await;
                for packet in relayed_packets(&d) {
                    let Ok((sender, wire)) = packet else {
                        g.malformed += 1;
                        break;
                    };
                    let n = wire.len();
                    if !g.participants.contains_key(&sender) {
                        continue;
                    }
                    let p = match decode_relayed(wire, baselines.entry(sender).or_insert_with(Baselines::anchors)) {
                        Ok(p) => p,
                        Err(crate::error::DecodeError::MissingBaseline { .. }) => {
                            g.missing_baseline += 1;
                            continue;
                        }
                        Err(_) => {
                            g.malformed += 1;
                            continue;
                        }
                    };
                    let p = Arc::new(p);
                    acks.heard(sender, p.sequence);
                    if let Ok(guard) = f.lock()
                        && let Some(tx) = guard.as_ref()
                    {
                        let _ = tx.send(Arrival { sender, pose: p.clone(), wire_bytes: n, at });
                    }
                    let arrival = at.duration_since(epoch).as_secs_f64();
                    if on.load(std::sync::atomic::Ordering::Relaxed)
                        && let Ok(mut buffers) = pb.lock()
                    {
                        let pose = PoseSample {
                            root_position: p.pose.root_position(),
                            root_rotation: p.pose.root_rotation.to_quat(),
                            rotations: p.pose.rotations(),
                        };
                        buffers.entry(sender).or_insert_with(|| JitterBuffer::new(JitterConfig::default())).push(
                            p.timestamp_ms as f64 / 1e3,
                            arrival,
                            pose,
                        );
                    }
                    g.links.entry(sender).or_default().record(p.sequence, n, arrival);
                    g.poses.insert(sender, p);
                }
                drop(g);
                // Acknowledge what was decoded, at most every few milliseconds.
                if let Some(datagram) = acks.due() {
                    let _ = c.send_datagram(datagram.into());
                }
            }
        });
        Ok(Client {
            id,
            name,
            conn,
            _endpoint: endpoint.clone(),
            control: send,
            view,
            feed,
            playback,
            playback_on,
            epoch,
        })
    }

    /// Sends one pose packet (from the codec) as a datagram.
    pub fn send_pose(&self, packet: &[u8]) -> Result<(), NetError> {
        self.conn.send_datagram(packet.to_vec().into()).map_err(|e| NetError::Connection(e.to_string()))
    }

    /// Says `text` to the room (reliable; at most [`MAX_CHAT`] bytes, not empty).
    pub async fn say(&self, text: &str) -> Result<(), NetError> {
        if text.trim().is_empty() || text.len() > MAX_CHAT {
            return Err(NetError::Control(format!("a chat message must have 1 to {MAX_CHAT} bytes")));
        }
        write_control(&mut *self.control.lock().await, &Control::Say { text: text.into() }).await
    }

    /// Publishes our avatar description to the room (at most [`MAX_AVATAR`] bytes); late
    /// joiners get it in their welcome.
    pub async fn set_avatar(&self, description: &str) -> Result<(), NetError> {
        if description.len() > MAX_AVATAR {
            return Err(NetError::Control(format!("an avatar description has at most {MAX_AVATAR} bytes")));
        }
        write_control(&mut *self.control.lock().await, &Control::SetAvatar { description: description.into() }).await
    }

    /// Sends a raw control message (for tests of the server's defences).
    pub async fn send_control(&self, msg: &Control) -> Result<(), NetError> {
        write_control(&mut *self.control.lock().await, msg).await
    }

    /// Sends raw bytes as a datagram (for tests of the server's defences).
    pub fn send_raw(&self, bytes: &[u8]) -> Result<(), NetError> {
        self.send_pose(bytes)
    }

    /// A copy of what we know about the room.
    pub async fn view(&self) -> RoomView {
        self.view.lock().await.clone()
    }

    /// Every pose packet from now on, as it arrives (replacing an earlier subscription).
    /// Packets queue until read: drop the receiver when done.
    pub fn subscribe(&self) -> tokio::sync::mpsc::UnboundedReceiver<Arrival> {
        let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
        if let Ok(mut g) = self.feed.lock() {
            *g = Some(tx);
        }
        rx
    }

    /// Starts (or stops) feeding every arriving pose into a jitter buffer per participant,
    /// for [`Client::sample`]. Off by default: decoding every pose costs CPU a relay-only
    /// client (a load test, a bot) does not need.
    pub fn play_back(&self, on: bool) {
        self.playback_on.store(on, std::sync::atomic::Ordering::Relaxed);
        if !on && let Ok(mut b) = self.playback.lock() {
            b.clear();
        }
    }

    /// Every remote participant's pose at `now`, played back smoothly through its jitter
    /// buffer (interpolated a little behind, extrapolated briefly when packets are late);
    /// needs [`Client::play_back`] on.
    pub fn sample(&self, now: Instant) -> BTreeMap<u16, (PoseSample, SampleKind)> {
        let t = now.saturating_duration_since(self.epoch).as_secs_f64();
        let Ok(mut buffers) = self.playback.lock() else { return BTreeMap::new() };
        buffers.iter_mut().filter_map(|(id, b)| b.sample(t).map(|s| (*id, s))).collect()
    }

    /// The current round-trip time to the server.
    pub fn rtt(&self) -> Duration {
        self.conn.rtt()
    }

    /// Leaves the room.
    pub fn leave(&self) {
        self.conn.close(0u32.into(), b"bye");
    }
}

impl From<TokenError> for NetError {
    fn from(e: TokenError) -> Self {
        NetError::Refused(e.to_string())
    }
}

impl Client {
    /// Resolves when the connection is gone (closed by either side, timed out, or reset).
    pub async fn closed(&self) {
        self.conn.closed().await;
    }
}

/// Where a [`Session`] stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SessionState {
    /// In the room.
    Connected,
    /// The server went away; trying again (attempt number, last error).
    Reconnecting {
        /// Attempts so far.
        attempt: u32,
        /// Why the last attempt failed.
        last_error: String,
    },
}

/// A participant that stays in the room: when the server goes away it joins again (with
/// growing pauses, 0.2 s up to 5 s) until the server is back, pinning the same certificate.
pub struct Session {
    current: Arc<Mutex<Option<Arc<Client>>>>,
    state: Arc<Mutex<SessionState>>,
    task: tokio::task::JoinHandle<()>,
}

impl Session {
    /// Joins like [`Client::join`] (failing the same way the first time), then keeps the
    /// connection up.
    pub async fn join(server: SocketAddr, fingerprint: &str, room: &str, token: &str) -> Result<Session, NetError> {
        let first = Arc::new(Client::join(server, fingerprint, room, token).await?);
        let current = Arc::new(Mutex::new(Some(first.clone())));
        let state = Arc::new(Mutex::new(SessionState::Connected));
        let (c, st) = (current.clone(), state.clone());
        let (fp, room, token) = (fingerprint.to_string(), room.to_string(), token.to_string());
        let task = tokio::spawn(async move {
            let mut client = first;
            loop {
                client.closed().await;
                *c.lock().await = None;
                let mut attempt = 0u32;
                let mut pause = Duration::from_millis(200);
                client = loop {
                    attempt += 1;
                    match Client::join(server, &fp, &room, &token).await {
                        Ok(k) => break Arc::new(k),
                        Err(e) => {
                            *st.lock().await = SessionState::Reconnecting { attempt, last_error: e.to_string() };
                            tokio::time::sleep(pause).await;
                            pause = (pause * 2).min(Duration::from_secs(5));
                        }
                    }
                };
                *c.lock().await = Some(client.clone());
                *st.lock().await = SessionState::Connected;
            }
        });
        Ok(Session { current, state, task })
    }

    /// The connected client, if connected now.
    pub async fn client(&self) -> Option<Arc<Client>> {
        self.current.lock().await.clone()
    }

    /// Where the session stands.
    pub async fn state(&self) -> SessionState {
        self.state.lock().await.clone()
    }

    /// Sends a pose if connected (dropped while reconnecting: poses are not queued).
    pub async fn send_pose(&self, packet: &[u8]) -> bool {
        match self.client().await {
            Some(c) => c.send_pose(packet).is_ok(),
            None => false,
        }
    }

    /// Leaves for good.
    pub async fn leave(self) {
        self.task.abort();
        if let Some(c) = self.current.lock().await.take() {
            c.leave();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::LinkStats;

    #[test]
    fn link_stats_count_gaps_across_the_wrap_and_ignore_late_packets() {
        let mut l = LinkStats::default();
        for (k, seq) in [65534u16, 65535, 2, 1, 2, 3].into_iter().enumerate() {
            l.record(seq, 10, k as f64 * 0.5);
        }
        // 65535 → 2 skips 0 and 1; the late 1 and the duplicate 2 fill no new gap.
        assert_eq!((l.received, l.lost, l.bytes), (6, 2, 60));
        assert!((l.loss() - 0.25).abs() < 1e-12);
        // Windows of one second: 20 bytes in [0, 1), then 20 in [1, 2).
        assert!((l.bytes_per_second - 20.0).abs() < 1e-9, "{}", l.bytes_per_second);
        assert_eq!(LinkStats::default().loss(), 0.0);
    }
}
