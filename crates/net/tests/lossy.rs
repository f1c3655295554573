//! The whole streaming chain over a bad network: a sender streams the CMU clip at 60 Hz
//! through the QUIC room server to a receiver, both behind a UDP proxy that drops 10% of the
//! packets each way, duplicates 2%, and delays each copy by 20–70 ms (so they also reorder). The receiver's
//! decoded poses — relayed as deltas against acknowledged baselines, with acks lost too —
//! are played back through a jitter buffer and compared with the clip.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use vistel_avatar::{BodyParams, BvhClip, Retarget};
use vistel_humanoid::BONE_COUNT;
use vistel_net::token::{Grant, issue};
use vistel_net::{Client, JitterBuffer, JitterConfig, PoseSample, QuantPose, RoomServer, ServerConfig, encode_full};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
const SECRET: &[u8] = b"lossy-network-test-secret-0123456";
const LOSS: f64 = 0.10;
const DUPLICATES: f64 = 0.02;

mod common;
use common::Rng;

/// Drops, duplicates or delays one datagram, then sends it (each copy) with `send`.
fn impair(rng: &Mutex<Rng>, data: Vec<u8>, send: impl Fn(Vec<u8>) + Send + Sync + 'static) {
    let (drop, copies, delays) = {
        let mut r = rng.lock().expect("rng");
        let drop = r.next() < LOSS;
        let copies = if r.next() < DUPLICATES { 2 } else { 1 };
        (drop, copies, [0.020 + 0.050 * r.next(), 0.020 + 0.050 * r.next()])
    };
    if drop {
        return;
    }
    let send = Arc::new(send);
    for &delay in &delays[..copies] {
        let (data, send) = (data.clone(), send.clone());
        tokio::spawn(async move {
            tokio::time::sleep(Duration::from_secs_f64(delay)).await;
            send(data);
        });
    }
}

/// A UDP proxy in front of `server` that impairs traffic both ways; returns its address.
async fn lossy_proxy(server: SocketAddr) -> SocketAddr {
    let front = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("binds"));
    let addr = front.local_addr().expect("addr");
    let rng = Arc::new(Mutex::new(Rng(0x1057_5eed)));
    tokio::spawn(async move {
        let mut uplinks: HashMap<SocketAddr, Arc<UdpSocket>> = HashMap::new();
        let mut buf = vec![0u8; 65536];
        while let Ok((n, client)) = front.recv_from(&mut buf).await {
            let up = match uplinks.get(&client) {
                Some(u) => u.clone(),
                None => {
                    let u = Arc::new(UdpSocket::bind("127.0.0.1:0").await.expect("binds"));
                    u.connect(server).await.expect("connects");
                    let (down, f, r) = (u.clone(), front.clone(), rng.clone());
                    tokio::spawn(async move {
                        let mut buf = vec![0u8; 65536];
                        while let Ok(n) = down.recv(&mut buf).await {
                            let f = f.clone();
                            impair(&r, buf[..n].to_vec(), move |d| {
                                let f = f.clone();
                                tokio::spawn(async move {
                                    let _ = f.send_to(&d, client).await;
                                });
                            });
                        }
                    });
                    uplinks.insert(client, u.clone());
                    u
                }
            };
            impair(&rng, buf[..n].to_vec(), move |d| {
                let up = up.clone();
                tokio::spawn(async move {
                    let _ = up.send(&d).await;
                });
            });
        }
    });
    addr
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_clip_plays_back_through_quic_over_a_lossy_jittery_network() {
    assert!(Path::new(CMU).exists(), "{CMU} is missing: install Debian's assimp-testmodels (scripts/test.sh does)");
    let clip = BvhClip::load(Path::new(CMU)).expect("parses");
    let body = BodyParams::default();
    let rt = Retarget::cmu(&clip, &body.bone_directions(), body.offsets()[0].y).expect("maps");
    let truth = |t: f64| rt.pose_at_time(&clip, t as f32).expect("clip time");

    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let proxy = lossy_proxy(server.local_addr().expect("addr")).await;
    let fp = server.fingerprint().to_string();
    let expires = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_secs() + 3600;
    let tok = |name: &str| issue(SECRET, &Grant { room: "lossy".into(), name: name.into(), expires }).expect("token");
    let sender = Client::join(proxy, &fp, "lossy", &tok("sender")).await.expect("joins through the proxy");
    let receiver = Client::join(proxy, &fp, "lossy", &tok("receiver")).await.expect("joins through the proxy");
    let deadline = Instant::now() + Duration::from_secs(10);
    while receiver.view().await.participants.is_empty() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut feed = receiver.subscribe();

    let rate = 60.0;
    let seconds = 5.0;
    let start = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate));
    let frames = (seconds * rate) as usize;
    for k in 0..frames {
        tick.tick().await;
        let sent = k as f64 / rate;
        let p = truth(sent);
        let q = QuantPose::new(p.root_position, p.root_rotation, &p.rotations, &[]);
        let _ = sender.send_pose(&encode_full(k as u16, (sent * 1e3) as u32, &q));
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut arrivals = Vec::new();
    while let Ok(a) = feed.try_recv() {
        arrivals.push(a);
    }
    // Play the arrivals back at 60 Hz on the receiver's clock and compare with the clip.
    let mut jb = JitterBuffer::new(JitterConfig::default());
    let mut next = 0;
    let mut errors: Vec<f32> = Vec::new();
    let mut now = 0.3;
    let end = arrivals.last().map_or(0.0, |a| a.at.duration_since(start).as_secs_f64());
    while now < end {
        while next < arrivals.len() && arrivals[next].at.duration_since(start).as_secs_f64() <= now {
            let a = &arrivals[next];
            let p = &a.pose;
            let sample = PoseSample {
                root_position: p.pose.root_position(),
                root_rotation: p.pose.root_rotation.to_quat(),
                rotations: p.pose.rotations(),
            };
            jb.push(p.timestamp_ms as f64 / 1e3, a.at.duration_since(start).as_secs_f64(), sample);
            next += 1;
        }
        if let (Some((pose, _)), Some(t)) = (jb.sample(now), jb.playback_time(now))
            && t > 0.0
        {
            let g = truth(t);
            for k in 0..BONE_COUNT {
                errors.push(pose.rotations[k].angle_between(g.rotations[k]).to_degrees());
            }
        }
        now += 1.0 / rate;
    }
    errors.sort_by(f32::total_cmp);
    let stats = server.stats().await;
    let view = receiver.view().await;
    let wire: usize = arrivals.iter().map(|a| a.wire_bytes).sum();
    let p95 = errors.get(errors.len() * 95 / 100).copied().unwrap_or(f32::NAN);
    let p99 = errors.get(errors.len() * 99 / 100).copied().unwrap_or(f32::NAN);
    eprintln!(
        "{frames} sent, {} received ({:.0}%), {:.1} bytes per pose on the wire; server: {} poses in, {} deltas and {} full out, {} acks; \
         missing baselines {}; playback joint error p95 {p95:.3}° p99 {p99:.3}°, mean delay {:.0} ms",
        arrivals.len(),
        100.0 * arrivals.len() as f64 / frames as f64,
        wire as f64 / arrivals.len().max(1) as f64,
        stats.poses,
        stats.relayed_delta,
        stats.relayed_full,
        stats.acks,
        view.missing_baseline,
        jb.delay() * 1e3
    );
    // 10% lost on the way up; of those that arrive close together (the jitter bunches them)
    // the server relays only the latest each tick; 10% lost on the way down.
    assert!(stats.poses as f64 > 0.8 * frames as f64, "{} of {frames} reached the server", stats.poses);
    assert!(arrivals.len() as f64 > 0.5 * frames as f64, "{} of {frames} arrived", arrivals.len());
    assert!(stats.relayed_delta > stats.relayed_full, "deltas survive lost acks: {stats:?}");
    assert!(
        (view.missing_baseline as f64) < 0.02 * arrivals.len() as f64,
        "{} deltas undecodable",
        view.missing_baseline
    );
    assert!(!errors.is_empty() && p95 <= 2.0, "p95 joint error {p95}°");
    server.close();
}
