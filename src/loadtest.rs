//! `vistel loadtest`: many simulated participants in one room.

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::{Quat, Vec3};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use vistel_humanoid::BONE_COUNT;
use vistel_net::token::{Grant, issue};
use vistel_net::{Client, Probe, QuantPose, RoomServer, ServerConfig, encode_full};

/// Options of `vistel loadtest`.
#[derive(Debug, Args)]
pub struct LoadtestArgs {
    /// Server to test; without it an in-process server on loopback is started.
    #[arg(long)]
    pub server: Option<SocketAddr>,
    /// The server's certificate fingerprint (with `--server`).
    #[arg(long, requires = "server")]
    pub fingerprint: Option<String>,
    /// The server's secret, to make tokens (with `--server`).
    #[arg(long, requires = "server")]
    pub secret_file: Option<PathBuf>,
    /// Room to fill.
    #[arg(long, default_value = "loadtest")]
    pub room: String,
    /// Simulated participants.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(2..=1000))]
    pub clients: u32,
    /// Poses per second each sends.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..=240))]
    pub hz: u32,
    /// Duration of the measurement, seconds.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=3600))]
    pub seconds: u32,
    /// Per-receiver bandwidth cap of the in-process server, kB/s (default: the server's 625).
    #[arg(long)]
    pub receiver_cap_kbytes: Option<u32>,
    /// Fan-out tick of the in-process server, milliseconds (default: the server's 2): a
    /// pose waits up to one tick to be relayed.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub tick_ms: Option<u32>,
    /// How many of the participants are full clients that decode every pose (the rest are
    /// probes that read only headers; see the report's `client_note`).
    #[arg(long, default_value_t = 2)]
    pub full_clients: u32,
    /// Where to write the JSON report.
    #[arg(long)]
    pub json: PathBuf,
}

/// How long after the end of sending the participants still listen (poses in flight).
const DRAIN: Duration = Duration::from_millis(250);

/// A simulated participant.
#[derive(Clone)]
enum Bot {
    /// Decodes every pose (the app's client).
    Full(Arc<Client>),
    /// Reads headers only (see `vistel_net::Probe`).
    Probe(Arc<Probe>),
}

impl Bot {
    fn send_pose(&self, packet: &[u8]) -> bool {
        match self {
            Bot::Full(c) => c.send_pose(packet).is_ok(),
            Bot::Probe(p) => p.send_pose(packet).is_ok(),
        }
    }

    fn leave(&self) {
        match self {
            Bot::Full(c) => c.leave(),
            Bot::Probe(p) => p.leave(),
        }
    }
}

/// Latency histogram in 0.1 ms buckets up to 2 s.
struct Histogram(Vec<AtomicU64>);

impl Histogram {
    fn new() -> Self {
        Histogram((0..20_000).map(|_| AtomicU64::new(0)).collect())
    }
    fn add(&self, ms: f64) {
        let i = ((ms.max(0.0) * 10.0) as usize).min(self.0.len() - 1);
        self.0[i].fetch_add(1, Ordering::Relaxed);
    }
    fn percentile(&self, p: f64) -> f64 {
        let total: u64 = self.0.iter().map(|c| c.load(Ordering::Relaxed)).sum();
        let want = (total as f64 * p).ceil() as u64;
        let mut acc = 0;
        for (i, c) in self.0.iter().enumerate() {
            acc += c.load(Ordering::Relaxed);
            if acc >= want.max(1) {
                return (i as f64 + 0.5) / 10.0;
            }
        }
        f64::NAN
    }
}

/// User + system CPU seconds in a `/proc/…/stat` line (utime and stime, at 100 ticks a
/// second); 0 when it cannot be read.
fn stat_cpu_seconds(stat: &str) -> f64 {
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// CPU time of this process (user + system), seconds (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat").map_or(0.0, |s| stat_cpu_seconds(&s))
}

/// Threads of the in-process server's own runtime are named this (so its CPU time can be
/// told from the simulated clients').
const SERVER_THREAD: &str = "vistel-server";

/// CPU time (user + system, seconds) of this process's threads named `name` (Linux; 0
/// elsewhere).
fn thread_cpu_seconds(name: &str) -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return 0.0 };
    let mut total = 0.0;
    for t in tasks.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !comm.trim_end().starts_with(name) {
            continue;
        }
        total += std::fs::read_to_string(t.path().join("stat")).map_or(0.0, |s| stat_cpu_seconds(&s));
    }
    total
}

/// `vistel loadtest`. An in-process server runs on a runtime of its own (one worker thread
/// per core, named [`SERVER_THREAD`]), so that its CPU time is measured apart from the
/// simulated clients' — which still share the machine's cores with it.
pub fn run(args: &LoadtestArgs) -> Result<()> {
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    let server_rt = match args.server {
        Some(_) => None,
        None => Some(
            tokio::runtime::Builder::new_multi_thread()
                .thread_name(SERVER_THREAD)
                .enable_all()
                .build()
                .context("starting the server's runtime")?,
        ),
    };
    rt.block_on(run_async(args, server_rt.as_ref().map(|r| r.handle().clone())))
}

async fn run_async(args: &LoadtestArgs, server_rt: Option<tokio::runtime::Handle>) -> Result<()> {
    let (addr, fingerprint, secret, server) = match args.server {
        Some(addr) => {
            let (Some(fp), Some(path)) = (&args.fingerprint, &args.secret_file) else {
                bail!("--server needs --fingerprint and --secret-file");
            };
            (addr, fp.clone(), crate::token::read_secret(path)?, None)
        }
        None => {
            let secret: Vec<u8> = (0..32).map(|i| (i * 37 + 11) as u8).collect();
            let mut config = ServerConfig::new(secret.clone());
            config.capacity = args.clients as usize;
            if let Some(k) = args.receiver_cap_kbytes {
                config.max_bytes_per_second_per_receiver = k.saturating_mul(1000);
            }
            if let Some(t) = args.tick_ms {
                config.tick = Duration::from_millis(t as u64);
            }
            // Bound inside the server's runtime: its endpoint and tasks run there.
            let inside = server_rt.as_ref().map(|h| h.enter());
            let s = RoomServer::bind("127.0.0.1:0".parse()?, config)?;
            drop(inside);
            (s.local_addr()?, s.fingerprint().to_string(), secret, Some(s))
        }
    };
    let expires = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.as_secs() + 3600;
    // The simulated participants share one client endpoint: one socket and one receive loop
    // for all (each still has its own QUIC connection and TLS session). Most are probes —
    // they speak the whole protocol (join, poses, acknowledged anchors, so the server makes
    // the same deltas) but read only each pose's header — and `--full-clients` of them are
    // full clients that decode every pose into their room view, which checks the deltas end
    // to end.
    let endpoint = vistel_net::client_endpoint(addr)?;
    let full = args.full_clients.min(args.clients);
    let mut bots = Vec::new();
    for k in 0..args.clients {
        let t = issue(&secret, &Grant { room: args.room.clone(), name: format!("bot-{k}"), expires })?;
        let joined = if k < full {
            Client::join_via(&endpoint, addr, &fingerprint, &args.room, &t).await.map(|c| Bot::Full(Arc::new(c)))
        } else {
            Probe::join_via(&endpoint, addr, &fingerprint, &args.room, &t).await.map(|p| Bot::Probe(Arc::new(p)))
        };
        bots.push(joined.with_context(|| format!("participant {k} joining"))?);
    }
    // Let everyone see everyone.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let start = Instant::now();
    let cpu0 = cpu_seconds();
    let server_cpu0 = thread_cpu_seconds(SERVER_THREAD);
    let stats0 = match &server {
        Some(s) => Some(s.stats().await),
        None => None,
    };
    let hist = Arc::new(Histogram::new());
    let (sent, sent_bytes, delivered, recv_bytes) = (
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
    );
    let end = start + Duration::from_secs(args.seconds as u64);
    // Poses sent just before the end are still listened for.
    let listen_until = end + DRAIN;
    let mut tasks = Vec::new();
    for (k, bot) in bots.iter().enumerate() {
        let (h, d, rb) = (hist.clone(), delivered.clone(), recv_bytes.clone());
        let record = move |at: Instant, timestamp: u32, bytes: usize| {
            let now_ms = at.duration_since(start).as_secs_f64() * 1e3;
            h.add(now_ms - timestamp as f64 / 10.0);
            d.fetch_add(1, Ordering::Relaxed);
            rb.fetch_add(bytes as u64, Ordering::Relaxed);
        };
        match bot {
            Bot::Full(c) => {
                let mut feed = c.subscribe();
                tasks.push(tokio::spawn(async move {
                    while let Ok(Some(a)) = tokio::time::timeout_at(listen_until.into(), feed.recv()).await {
                        record(a.at, a.pose.timestamp_ms, a.wire_bytes);
                    }
                }));
            }
            Bot::Probe(p) => {
                let mut feed = p.subscribe();
                tasks.push(tokio::spawn(async move {
                    while let Ok(Some(a)) = tokio::time::timeout_at(listen_until.into(), feed.recv()).await {
                        record(a.at, a.header.timestamp_ms, a.wire_bytes);
                    }
                }));
            }
        }
        let (bot, s, sb) = (bot.clone(), sent.clone(), sent_bytes.clone());
        let (hz, n) = (args.hz, args.clients);
        tasks.push(tokio::spawn(async move {
            // Participants' clocks are not in step: each sends at its own phase of the
            // period, spread evenly (a room of senders all firing at once would measure
            // the burst, not the relay).
            let period = Duration::from_secs_f64(1.0 / hz as f64);
            let phase = period.mul_f64(k as f64 / n as f64);
            let mut tick = tokio::time::interval_at((Instant::now() + phase).into(), period);
            let mut seq = 0u16;
            loop {
                tick.tick().await;
                if Instant::now() >= end {
                    break;
                }
                let t = start.elapsed().as_secs_f32();
                let mut rots = [Quat::IDENTITY; BONE_COUNT];
                rots[5] = Quat::from_rotation_y((t * 2.0 + k as f32).sin() * 0.5);
                let q = QuantPose::new(Vec3::new(k as f32, 0.0, 0.0), Quat::IDENTITY, &rots, &[]);
                // Timestamps in 0.1 ms so the latency resolution is fine on loopback.
                let pkt = encode_full(seq, (start.elapsed().as_secs_f64() * 1e4) as u32, &q);
                seq = seq.wrapping_add(1);
                if bot.send_pose(&pkt) {
                    s.fetch_add(1, Ordering::Relaxed);
                    sb.fetch_add(pkt.len() as u64, Ordering::Relaxed);
                }
            }
        }));
    }
    for t in tasks {
        let _ = t.await;
    }
    let secs = start.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - cpu0;
    let server_cpu = server.as_ref().map(|_| thread_cpu_seconds(SERVER_THREAD) - server_cpu0);
    let n = args.clients as f64;
    let expected = sent.load(Ordering::Relaxed) as f64 * (n - 1.0);
    let stats = match (&server, stats0) {
        (Some(s), Some(before)) => Some(s.stats().await.since(&before)),
        _ => None,
    };
    // Decoding trouble the participants met: full clients' malformed packets and deltas
    // without their baseline (both must be 0), probes' unreadable headers.
    let mut decode_errors = 0;
    for bot in &bots {
        decode_errors += match bot {
            Bot::Full(c) => {
                let v = c.view().await;
                v.malformed + v.missing_baseline
            }
            Bot::Probe(p) => p.malformed(),
        };
    }
    let report = serde_json::json!({
        "clients": args.clients,
        "full_clients": full,
        "client_note": "full clients decode every pose into their room view; the others are probes, which speak the whole protocol but read only each pose's header (the relay's work is the same)",
        "decode_errors": decode_errors,
        "hz": args.hz,
        "seconds": secs,
        "sent": sent.load(Ordering::Relaxed),
        "delivered": delivered.load(Ordering::Relaxed),
        "expected_deliveries": expected,
        "delivered_fraction": delivered.load(Ordering::Relaxed) as f64 / expected.max(1.0),
        "relay_latency_ms": { "p50": hist.percentile(0.5), "p99": hist.percentile(0.99), "max_bucket": hist.percentile(1.0) },
        "bytes_per_second_per_client": { "up": sent_bytes.load(Ordering::Relaxed) as f64 / secs / n, "down": recv_bytes.load(Ordering::Relaxed) as f64 / secs / n },
        "process_cpu_seconds": cpu,
        "server_cpu_seconds": server_cpu,
        "cpu_note": if server.is_some() { "in-process server: process_cpu_seconds covers the server and all simulated clients, server_cpu_seconds the server's own runtime threads" } else { "clients only (the server runs elsewhere)" },
        "server_stats": stats.map(|s| serde_json::json!({ "poses": s.poses, "sent_datagrams": s.sent, "deferred_by_cap": s.deferred, "malformed": s.malformed, "rate_limited": s.rate_limited, "refused": s.refused, "relayed_delta": s.relayed_delta, "relayed_full": s.relayed_full, "relayed_bytes": s.relayed_bytes, "acks": s.acks, "superseded": s.superseded })),
    });
    std::fs::write(&args.json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", args.json.display()))?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    for bot in &bots {
        bot.leave();
    }
    if let Some(s) = server {
        s.close();
    }
    Ok(())
}
