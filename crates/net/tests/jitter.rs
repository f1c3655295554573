//! A sender streams the CMU clip at 60 Hz through a simulated network (latency, 50 ms
//! jitter, 10% loss, duplicates, reordering) into the codec and the jitter buffer; the
//! played-back poses are compared with the ground-truth clip at the played-back time.

use std::path::Path;
use vistel_avatar::{BodyParams, BvhClip, Retarget};
use vistel_humanoid::BONE_COUNT;
use vistel_net::{JitterBuffer, JitterConfig, PoseSample, QuantPose, SampleKind, decode, encode_full};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

mod common;
use common::Rng;

#[test]
fn playback_under_loss_and_jitter_tracks_the_clip() {
    assert!(Path::new(CMU).exists(), "{CMU} is missing: install Debian's assimp-testmodels (scripts/test.sh does)");
    let clip = BvhClip::load(Path::new(CMU)).expect("parses");
    let body = BodyParams::default();
    let rt = Retarget::cmu(&clip, &body.bone_directions(), body.offsets()[0].y).expect("maps");
    let truth = |t: f64| rt.pose_at_time(&clip, t as f32).expect("clip time");
    let rate = 60.0;
    let duration = 20.0;
    let clock_offset = 1234.5; // receiver clock minus sender clock
    let mut rng = Rng(0x5eed);
    // Sender → network: (arrival time on the receiver clock, sent time, bytes).
    let mut arrivals: Vec<(f64, f64, Vec<u8>)> = Vec::new();
    let (mut lost, mut sent_count) = (0, 0);
    for k in 0..(duration * rate) as usize {
        let sent = k as f64 / rate;
        let p = truth(sent);
        let q = QuantPose::new(p.root_position, p.root_rotation, &p.rotations, &[]);
        let bytes = encode_full(k as u16, (sent * 1e3) as u32, &q);
        sent_count += 1;
        if rng.next() < 0.10 {
            lost += 1;
            continue;
        }
        let copies = if rng.next() < 0.02 { 2 } else { 1 };
        for _ in 0..copies {
            let delay = 0.020 + 0.050 * rng.next();
            arrivals.push((sent + clock_offset + delay, sent, bytes.clone()));
        }
    }
    arrivals.sort_by(|a, b| a.0.total_cmp(&b.0)); // reordering falls out of the jitter
    let mut jb = JitterBuffer::new(JitterConfig::default());
    let mut next = 0;
    let mut errors: Vec<f32> = Vec::new();
    let (mut held_run, mut worst_held, mut frames) = (0usize, 0usize, 0usize);
    let mut delays = Vec::new();
    let frame = 1.0 / 60.0;
    let mut now = clock_offset + 0.5;
    while now < clock_offset + duration - 0.2 {
        while next < arrivals.len() && arrivals[next].0 <= now {
            let (arrival, sent, ref bytes) = arrivals[next];
            let pkt = decode(bytes, None).expect("valid packet");
            let pose = PoseSample {
                root_position: pkt.pose.root_position(),
                root_rotation: pkt.pose.root_rotation.to_quat(),
                rotations: pkt.pose.rotations(),
            };
            jb.push(sent, arrival, pose);
            next += 1;
        }
        if let Some((pose, kind)) = jb.sample(now) {
            let t = jb.playback_time(now).expect("has a clock");
            if t > 0.0 {
                let g = truth(t);
                for k in 0..BONE_COUNT {
                    errors.push(pose.rotations[k].angle_between(g.rotations[k]).to_degrees());
                }
                frames += 1;
            }
            held_run = if kind == SampleKind::Held { held_run + 1 } else { 0 };
            worst_held = worst_held.max(held_run);
            delays.push(jb.delay());
        }
        now += frame;
    }
    errors.sort_by(f32::total_cmp);
    let p95 = errors[errors.len() * 95 / 100];
    let p99 = errors[errors.len() * 99 / 100];
    let delay = delays.iter().sum::<f64>() / delays.len() as f64;
    eprintln!(
        "{sent_count} sent, {lost} lost, {} duplicates dropped; {frames} frames played; joint error p95 {p95:.3}° p99 {p99:.3}° max {:.2}°; mean delay {:.1} ms; longest freeze {worst_held} frames",
        jb.dropped,
        errors.last().copied().unwrap_or(0.0),
        delay * 1e3
    );
    assert!(p95 <= 2.0, "p95 error {p95}°");
    assert!((worst_held as f64) * frame <= delay, "a freeze of {worst_held} frames is longer than the buffer delay");
    assert!(jb.dropped > 0, "the duplicates must be recognised");
}

#[test]
fn bad_times_are_ignored() {
    let mut jb = JitterBuffer::new(JitterConfig::default());
    let p = PoseSample {
        root_position: glam::Vec3::ZERO,
        root_rotation: glam::Quat::IDENTITY,
        rotations: [glam::Quat::IDENTITY; BONE_COUNT],
    };
    assert!(jb.sample(0.0).is_none());
    jb.push(f64::NAN, 1.0, p);
    jb.push(0.0, f64::INFINITY, p);
    assert_eq!(jb.dropped, 2);
    jb.push(0.0, 1.0, p);
    assert!(jb.sample(10.0).is_some());
}
