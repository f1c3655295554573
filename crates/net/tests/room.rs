//! A loopback meeting through the QUIC room server: joins with tokens, fan-out of poses with
//! identities stamped by the server, every refusal, malformed datagrams, and leaving.

use glam::{Quat, Vec3};
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use vistel_humanoid::BONE_COUNT;
use vistel_net::token::{Grant, issue};
use vistel_net::{Client, NetError, QuantPose, RoomServer, ServerConfig, decode, encode_full};

const SECRET: &[u8] = b"loopback-test-secret-0123456789";

fn token(room: &str, name: &str, expires: u64) -> String {
    issue(SECRET, &Grant { room: room.into(), name: name.into(), expires }).expect("issues")
}

fn future() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock").as_secs() + 3600
}

fn pose(k: f32) -> QuantPose {
    let mut rots = [Quat::IDENTITY; BONE_COUNT];
    rots[5] = Quat::from_rotation_y(0.3 * k);
    QuantPose::new(Vec3::new(k, 0.0, 0.0), Quat::from_rotation_y(k), &rots, &[])
}

async fn wait_for(mut f: impl AsyncFnMut() -> bool) -> bool {
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if f().await {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_loopback_meeting() {
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let addr: SocketAddr = server.local_addr().expect("addr");
    let fp = server.fingerprint().to_string();
    let names = ["Ada", "Grace", "Alan"];
    let mut clients = Vec::new();
    for n in names {
        let c = Client::join(addr, &fp, "standup", &token("standup", n, future())).await.expect("joins");
        assert_eq!(c.name, n, "the name comes from the token");
        clients.push(c);
    }
    // Everyone sees the other two.
    for c in &clients {
        assert!(
            wait_for(async || c.view().await.participants.len() == 2).await,
            "{} sees {:?}",
            c.name,
            c.view().await.participants
        );
    }
    // Each sends its own pose; each receives the others', stamped with their ids.
    clients[0].play_back(true);
    let t0 = Instant::now();
    for step in 0..8u16 {
        let ms = t0.elapsed().as_millis() as u32;
        for (k, c) in clients.iter().enumerate() {
            c.send_pose(&encode_full(step, ms, &pose(k as f32))).expect("sends");
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    for c in &clients {
        assert!(
            wait_for(async || c.view().await.poses.len() == 2).await,
            "{} got {} poses",
            c.name,
            c.view().await.poses.len()
        );
        let v = c.view().await;
        for (id, p) in &v.poses {
            let sender = clients.iter().position(|o| o.id == *id).expect("a known participant");
            assert_eq!(p.pose, pose(sender as f32));
        }
    }
    // Link statistics per sender: every received packet counted, none lost on loopback
    // (8 sequences sent, so at most 7 could be skipped), and everyone's ping from the server.
    for c in &clients {
        let v = c.view().await;
        for (id, link) in &v.links {
            assert!(link.received >= 1 && link.bytes > 0, "{} from {id}: {link:?}", c.name);
            assert!(link.received + link.lost <= 8 && link.loss() <= 1.0, "{link:?}");
        }
        assert_eq!(v.links.len(), 2, "{} has links for both others", c.name);
        assert!(
            wait_for(async || c.view().await.pings.len() == 3).await,
            "{} hears everyone's ping: {:?}",
            c.name,
            c.view().await.pings
        );
        assert!(c.view().await.pings.values().all(|&ms| ms < 1000), "loopback pings are short");
        assert!(c.rtt() < Duration::from_secs(1));
    }
    // Smooth playback through the per-participant jitter buffers.
    let played = clients[0].sample(Instant::now());
    assert_eq!(played.len(), 2, "poses of both others play back");
    for (id, (p, _kind)) in &played {
        let sender = clients.iter().position(|o| o.id == *id).expect("known");
        assert!((p.root_position.x - sender as f32).abs() < 1e-3);
    }
    // Garbage datagrams are dropped and counted, and reach nobody.
    clients[0].send_raw(b"definitely not a pose").expect("sends");
    assert!(wait_for(async || server.stats().await.malformed >= 1).await);
    // Leaving: the others see it, the server holds no ghost.
    clients[2].leave();
    for c in &clients[..2] {
        assert!(wait_for(async || c.view().await.participants.len() == 1).await, "{} still sees a ghost", c.name);
    }
    assert!(wait_for(async || server.participants("standup").await.len() == 2).await);
    let stats = server.stats().await;
    assert!(stats.poses >= 15 && stats.sent > 0, "{stats:?}");
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_bad_token_is_refused() {
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let forged = issue(
        b"some-other-secret-0123456789",
        &Grant { room: "standup".into(), name: "Eve".into(), expires: future() },
    )
    .expect("issues");
    for (tok, says) in [
        (String::new(), "no room token"),
        (token("standup", "Old", 1), "expired"),
        (forged, "signature does not match"),
        (token("retro", "Bob", future()), "is for room `retro`"),
        ("garbage".to_string(), "malformed"),
    ] {
        match Client::join(addr, &fp, "standup", &tok).await {
            Err(NetError::Refused(reason)) => assert!(reason.contains(says), "{reason}"),
            other => panic!("expected a refusal containing `{says}`, got {:?}", other.map(|c| c.name)),
        }
    }
    assert!(server.stats().await.refused >= 5);
    // A client pinning another certificate does not connect at all.
    let e = Client::join(addr, &"00".repeat(32), "standup", &token("standup", "Ada", future()))
        .await
        .err()
        .expect("refused");
    assert!(matches!(e, NetError::Connection(_)), "{e}");
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bandwidth_cap_serves_the_nearest_first() {
    let mut config = ServerConfig::new(SECRET.to_vec());
    // Small enough to bind although the relay sends deltas (a few bytes for a still pose).
    config.max_bytes_per_second_per_receiver = 1_000;
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let receiver = Client::join(addr, &fp, "cap", &token("cap", "listener", future())).await.expect("joins");
    let mut senders = Vec::new();
    for k in 1..=4 {
        senders.push(Client::join(addr, &fp, "cap", &token("cap", &format!("s{k}"), future())).await.expect("joins"));
    }
    assert!(wait_for(async || receiver.view().await.participants.len() == 4).await);
    let mut feed = receiver.subscribe();
    let start = Instant::now();
    let mut step = 0u16;
    while start.elapsed() < Duration::from_millis(1500) {
        receiver.send_pose(&encode_full(step, 0, &pose(0.0))).expect("sends");
        for (k, s) in senders.iter().enumerate() {
            // Sender k stands k + 1 metres from the listener.
            s.send_pose(&encode_full(step, 0, &pose(k as f32 + 1.0))).expect("sends");
        }
        step += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let secs = start.elapsed().as_secs_f64();
    let (mut per_sender, mut bytes) = (std::collections::BTreeMap::new(), 0usize);
    while let Ok(a) = feed.try_recv() {
        *per_sender.entry(a.sender).or_insert(0usize) += 1;
        bytes += a.wire_bytes;
    }
    let count = |c: &Client| per_sender.get(&c.id).copied().unwrap_or(0);
    let counts: Vec<usize> = senders.iter().map(count).collect();
    eprintln!(
        "poses received per sender (nearest first): {counts:?}; {:.0} B/s; deferred {}",
        bytes as f64 / secs,
        server.stats().await.deferred
    );
    assert!(counts[0] > counts[3], "the nearest is served more often: {counts:?}");
    assert!(bytes as f64 / secs < 1_000.0 * 1.3, "the cap holds: {} B/s on the wire", bytes as f64 / secs);
    assert!(server.stats().await.deferred > 0);
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_client_times_out_and_leaves_no_ghost() {
    let mut config = ServerConfig::new(SECRET.to_vec());
    config.idle_timeout = Duration::from_secs(1);
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let watcher = Client::join(addr, &fp, "quiet", &token("quiet", "watcher", future())).await.expect("joins");
    // A client on its own runtime, which then stops dead: no close, no more packets.
    let (fp2, tok) = (fp.clone(), token("quiet", "ghost", future()));
    std::thread::spawn(move || {
        let rt = tokio::runtime::Runtime::new().expect("runtime");
        let ghost = rt.block_on(Client::join(addr, &fp2, "quiet", &tok)).expect("joins");
        std::mem::forget(ghost); // never closed
        rt.shutdown_background();
    })
    .join()
    .expect("ghost thread");
    assert!(wait_for(async || watcher.view().await.participants.len() == 1).await, "the ghost is seen first");
    let start = Instant::now();
    assert!(wait_for(async || watcher.view().await.participants.is_empty()).await, "the silent client is dropped");
    assert!(start.elapsed() < Duration::from_secs(4));
    assert!(server.participants("quiet").await.len() == 1, "only the watcher remains");
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_provided_certificate_is_served_and_pinned() {
    let dir = std::env::temp_dir().join(format!("vistel-cert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cert = rcgen::generate_simple_self_signed(vec!["meet.example".into()]).expect("cert");
    let (cert_path, key_path) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_path, cert.cert.pem()).expect("writes");
    std::fs::write(&key_path, cert.signing_key.serialize_pem()).expect("writes");
    let mut config = ServerConfig::new(SECRET.to_vec());
    config.certificate = Some((cert_path.clone(), key_path.clone()));
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config).expect("binds");
    assert_eq!(server.fingerprint(), vistel_net::transport::fingerprint(cert.cert.der()));
    let c = Client::join(server.local_addr().expect("addr"), server.fingerprint(), "r", &token("r", "Ada", future()))
        .await
        .expect("joins");
    assert_eq!(c.name, "Ada");
    // Unreadable files are refused with the path.
    let mut bad = ServerConfig::new(SECRET.to_vec());
    bad.certificate = Some((dir.join("missing.pem"), key_path));
    let e = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), bad).err().expect("refused");
    assert!(e.to_string().contains("missing.pem"), "{e}");
    server.close();
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flooding_client_is_limited_and_the_others_do_not_notice() {
    let mut config = ServerConfig::new(SECRET.to_vec());
    config.max_bytes_per_second_per_sender = 3_000;
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let flood = Client::join(addr, &fp, "f", &token("f", "flood", future())).await.expect("joins");
    let calm = Client::join(addr, &fp, "f", &token("f", "calm", future())).await.expect("joins");
    let listener = Client::join(addr, &fp, "f", &token("f", "listener", future())).await.expect("joins");
    assert!(wait_for(async || listener.view().await.participants.len() == 2).await);
    for k in 0..400u16 {
        let _ = flood.send_pose(&encode_full(k, 0, &pose(9.0)));
        if k % 40 == 0 {
            calm.send_pose(&encode_full(k, 0, &pose(1.0))).expect("sends");
        }
        tokio::task::yield_now().await;
    }
    assert!(wait_for(async || server.stats().await.rate_limited > 0).await, "{:?}", server.stats().await);
    assert!(
        wait_for(async || listener.view().await.poses.contains_key(&calm.id)).await,
        "the calm participant still gets through"
    );
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_a_cap_the_speaker_goes_first() {
    let mut config = ServerConfig::new(SECRET.to_vec());
    config.max_bytes_per_second_per_receiver = 600;
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let listener = Client::join(addr, &fp, "s", &token("s", "listener", future())).await.expect("joins");
    let quiet = Client::join(addr, &fp, "s", &token("s", "quiet", future())).await.expect("joins");
    let talker = Client::join(addr, &fp, "s", &token("s", "talker", future())).await.expect("joins");
    assert!(wait_for(async || listener.view().await.participants.len() == 2).await);
    let mut feed = listener.subscribe();
    let at = |speaking: f32| {
        let mut rots = [Quat::IDENTITY; BONE_COUNT];
        rots[5] = Quat::from_rotation_y(0.2);
        QuantPose::new(Vec3::new(2.0, 0.0, 0.0), Quat::IDENTITY, &rots, &[(vistel_net::transport::SPEAKING, speaking)])
    };
    let start = Instant::now();
    let mut k = 0u16;
    while start.elapsed() < Duration::from_millis(1200) {
        listener.send_pose(&encode_full(k, 0, &pose(0.0))).expect("sends");
        quiet.send_pose(&encode_full(k, 0, &at(0.0))).expect("sends");
        talker.send_pose(&encode_full(k, 0, &at(1.0))).expect("sends");
        k += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut got = std::collections::BTreeMap::new();
    while let Ok(a) = feed.try_recv() {
        *got.entry(a.sender).or_insert(0usize) += 1;
    }
    let (q, t) = (got.get(&quiet.id).copied().unwrap_or(0), got.get(&talker.id).copied().unwrap_or(0));
    eprintln!("equally far: talker {t} poses, quiet {q}");
    assert!(t > q, "the speaker is served first: talker {t}, quiet {q}");
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_rejoins_when_the_server_comes_back() {
    use vistel_net::{Session, SessionState};
    // A persistent certificate, so the restarted server has the same fingerprint.
    let dir = std::env::temp_dir().join(format!("vistel-reconnect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cert = rcgen::generate_simple_self_signed(vec!["vistel".into()]).expect("cert");
    let (cp, kp) = (dir.join("c.pem"), dir.join("k.pem"));
    std::fs::write(&cp, cert.cert.pem()).expect("writes");
    std::fs::write(&kp, cert.signing_key.serialize_pem()).expect("writes");
    let config = || {
        let mut c = ServerConfig::new(SECRET.to_vec());
        c.certificate = Some((cp.clone(), kp.clone()));
        c
    };
    let server = RoomServer::bind("127.0.0.1:0".parse().expect("addr"), config()).expect("binds");
    let addr = server.local_addr().expect("addr");
    let fp = server.fingerprint().to_string();
    let session = Session::join(addr, &fp, "r", &token("r", "Ada", future())).await.expect("joins");
    assert_eq!(session.state().await, SessionState::Connected);
    server.close();
    drop(server);
    assert!(wait_for(async || session.client().await.is_none()).await, "notices the server is gone");
    assert!(!session.send_pose(&encode_full(0, 0, &pose(1.0))).await, "nothing is sent while away");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let again = RoomServer::bind(addr, config()).expect("the same port again");
    assert!(
        wait_for(async || session.state().await == SessionState::Connected && session.client().await.is_some()).await,
        "rejoins: {:?}",
        session.state().await
    );
    assert!(wait_for(async || again.participants("r").await.len() == 1).await);
    assert!(session.send_pose(&encode_full(1, 0, &pose(1.0))).await);
    session.leave().await;
    again.close();
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_relay_sends_deltas_against_acknowledged_baselines_and_they_decode_exactly() {
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let mut clients = Vec::new();
    for n in ["Ada", "Grace", "Alan"] {
        clients.push(Client::join(addr, &fp, "delta", &token("delta", n, future())).await.expect("joins"));
    }
    for c in &clients {
        assert!(wait_for(async || c.view().await.participants.len() == 2).await);
    }
    let mut feeds: Vec<_> = clients.iter().map(|c| c.subscribe()).collect();
    // A slowly moving pose per sender and step, as a tracker would send.
    let moving = |k: usize, step: u16| {
        let t = step as f32 * 0.02;
        let mut rots = [Quat::IDENTITY; BONE_COUNT];
        for (j, r) in rots.iter_mut().enumerate().skip(1).take(20) {
            *r = Quat::from_rotation_x(0.3 * (t + j as f32 + k as f32).sin());
        }
        QuantPose::new(Vec3::new(k as f32, 0.9, 0.01 * t), Quat::from_rotation_y(0.1 * t), &rots, &[])
    };
    let full_len = encode_full(0, 0, &moving(0, 0)).len();
    for step in 0..80u16 {
        for (k, c) in clients.iter().enumerate() {
            c.send_pose(&encode_full(step, step as u32 * 10, &moving(k, step))).expect("sends");
        }
        tokio::time::sleep(Duration::from_millis(12)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (mut arrivals, mut wire, mut handed) = (0usize, 0usize, 0usize);
    for (r, feed) in feeds.iter_mut().enumerate() {
        while let Ok(a) = feed.try_recv() {
            let sender = clients.iter().position(|c| c.id == a.sender).expect("a known sender");
            assert_ne!(sender, r, "nobody receives their own pose");
            // Handed out self-contained, and exactly the pose sent with that sequence.
            // Decoded exactly to the pose sent with that sequence; as a full packet it
            // decodes on its own.
            let p = &a.pose;
            assert_eq!(p.pose, moving(sender, p.sequence), "pose {} of {sender}", p.sequence);
            assert_eq!(decode(&a.packet(), None).expect("a full packet").pose, p.pose);
            assert!(a.wire_bytes <= a.packet().len());
            arrivals += 1;
            wire += a.wire_bytes;
            handed += a.packet().len();
        }
    }
    let stats = server.stats().await;
    eprintln!(
        "{arrivals} poses relayed: {:.1} bytes on the wire per pose vs {full_len} full ({:.0}%); {stats:?}",
        wire as f64 / arrivals as f64,
        100.0 * wire as f64 / handed as f64
    );
    assert!(arrivals > 6 * 60, "most poses arrive: {arrivals}");
    assert!(stats.acks > 0 && stats.relayed_delta > 4 * stats.relayed_full, "{stats:?}");
    assert!((wire as f64) < 0.7 * handed as f64, "deltas save bytes: {wire} on the wire for {handed}");
    for c in &clients {
        assert_eq!(c.view().await.missing_baseline, 0, "every delta found its baseline");
    }
    // A malformed ack (its count does not match its length) is dropped and counted; acks
    // about strangers are ignored.
    clients[0].send_raw(&[0x41, 0x4B, 1, 5, 0, 0]).expect("sends");
    clients[0].send_raw(&vistel_net::relay::encode_acks(&[(999, 8), (1000, 16)])).expect("sends");
    assert!(wait_for(async || server.stats().await.malformed >= 1).await, "{:?}", server.stats().await);
    server.close();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn chat_and_avatar_descriptions_travel_on_the_control_stream() {
    use vistel_net::Control;
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let (addr, fp) = (server.local_addr().expect("addr"), server.fingerprint().to_string());
    let ada = Client::join(addr, &fp, "chat", &token("chat", "Ada", future())).await.expect("joins");
    let bob = Client::join(addr, &fp, "chat", &token("chat", "Bob", future())).await.expect("joins");
    assert!(wait_for(async || ada.view().await.participants.len() == 1).await);
    ada.set_avatar("procedural height=1.62").await.expect("publishes");
    assert!(
        wait_for(async || bob.view().await.avatars.get(&ada.id).map(String::as_str) == Some("procedural height=1.62"))
            .await
    );
    ada.say("hello, room").await.expect("says");
    bob.say("hi Ada").await.expect("says");
    for c in [&ada, &bob] {
        assert!(wait_for(async || c.view().await.chat.len() == 2).await, "{} got {:?}", c.name, c.view().await.chat);
        let chat = c.view().await.chat;
        // The server stamps who spoke.
        assert!(
            chat.contains(&(ada.id, "hello, room".into())) && chat.contains(&(bob.id, "hi Ada".into())),
            "{chat:?}"
        );
    }
    // A late joiner gets the avatars at once, in its welcome.
    let cy = Client::join(addr, &fp, "chat", &token("chat", "Cy", future())).await.expect("joins");
    assert_eq!(cy.view().await.avatars.get(&ada.id).map(String::as_str), Some("procedural height=1.62"));
    // Bad control messages are refused and counted; the connection stays.
    assert!(bob.say("").await.is_err() && bob.say(&"x".repeat(5000)).await.is_err(), "checked before sending");
    bob.send_control(&Control::Say { text: "y".repeat(3000) }).await.expect("sends");
    bob.send_control(&Control::Chat { from: ada.id, text: "I am Ada".into() }).await.expect("sends");
    bob.send_control(&Control::SetAvatar { description: "z".repeat(9000) }).await.expect("sends");
    assert!(wait_for(async || server.stats().await.bad_control >= 3).await, "{:?}", server.stats().await);
    bob.say("still here").await.expect("says");
    assert!(wait_for(async || ada.view().await.chat.iter().any(|m| m == &(bob.id, "still here".to_string()))).await);
    assert!(!ada.view().await.chat.iter().any(|(_, t)| t == "I am Ada"), "no one speaks for another");
    assert_eq!(server.stats().await.chats, 3);
    server.close();
}

/// A load-test probe hears every relayed pose's header as a full client decodes it, and its
/// acknowledged anchors make the server relay deltas to it as to any participant.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_probe_hears_the_headers_and_gets_deltas() {
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let addr = server.local_addr().expect("addr");
    let fp = server.fingerprint().to_string();
    let endpoint = vistel_net::client_endpoint(addr).expect("endpoint");
    let sender = Client::join_via(&endpoint, addr, &fp, "r", &token("r", "speaker", future())).await.expect("joins");
    let probe =
        vistel_net::Probe::join_via(&endpoint, addr, &fp, "r", &token("r", "probe", future())).await.expect("joins");
    let mut heard = probe.subscribe();
    assert!(wait_for(async || sender.view().await.participants.len() == 1).await);
    let mut sent = Vec::new();
    for s in 0..48u16 {
        let pkt = encode_full(s, 1000 + 7 * s as u32, &pose(s as f32 * 0.01));
        sender.send_pose(&pkt).expect("sends");
        sent.push((s, 1000 + 7 * s as u32));
        tokio::time::sleep(Duration::from_millis(12)).await;
    }
    let mut got = Vec::new();
    while let Ok(Some(h)) = tokio::time::timeout(Duration::from_millis(500), heard.recv()).await {
        assert_eq!(h.sender, sender.id);
        got.push((h.header.sequence, h.header.timestamp_ms));
    }
    // Every pose reaches it on loopback (the tick is shorter than the send interval).
    assert_eq!(got, sent);
    assert_eq!(probe.malformed(), 0);
    let stats = server.stats().await;
    assert!(stats.relayed_delta > 0, "the probe's anchors were acknowledged: {stats:?}");
    probe.leave();
    sender.leave();
}

/// A late joiner gets everyone's latest pose at once, even from a participant who has gone
/// quiet (the fan-out otherwise relays only what arrived since its last tick).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_joiner_gets_the_latest_poses_at_once() {
    let server =
        RoomServer::bind("127.0.0.1:0".parse().expect("addr"), ServerConfig::new(SECRET.to_vec())).expect("binds");
    let addr = server.local_addr().expect("addr");
    let fp = server.fingerprint().to_string();
    let early = Client::join(addr, &fp, "r", &token("r", "early", future())).await.expect("joins");
    let still = pose(0.7);
    early.send_pose(&encode_full(41, 5, &still)).expect("sends");
    // Long after that pose was relayed (to nobody), someone joins.
    tokio::time::sleep(Duration::from_millis(200)).await;
    let late = Client::join(addr, &fp, "r", &token("r", "late", future())).await.expect("joins");
    let joined = Instant::now();
    assert!(wait_for(async || late.view().await.poses.contains_key(&early.id)).await, "no pose for the late joiner");
    assert!(joined.elapsed() < Duration::from_secs(1), "took {:?}", joined.elapsed());
    let got = late.view().await.poses[&early.id].clone();
    assert_eq!((got.sequence, &got.pose), (41, &still));
    early.leave();
    late.leave();
}
