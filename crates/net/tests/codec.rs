//! The pose codec measured on the CMU clip (ground truth): bytes per joint for full and
//! delta packets, and the rotation error after a round trip; bad packets refused.

use glam::{Quat, Vec3};
use proptest::prelude::*;
use std::path::Path;
use vistel_avatar::{BodyParams, BvhClip, Retarget};
use vistel_humanoid::BONE_COUNT;
use vistel_net::{DecodeError, QuantPose, decode, encode_delta, encode_full, peek_header};

const CMU: &str = "/usr/share/assimp/models/BVH/01_01.bvh";

fn clip_poses(step: usize) -> Vec<vistel_avatar::Pose> {
    assert!(Path::new(CMU).exists(), "{CMU} is missing: install Debian's assimp-testmodels (scripts/test.sh does)");
    let clip = BvhClip::load(Path::new(CMU)).expect("parses");
    let body = BodyParams::default();
    let rt = Retarget::cmu(&clip, &body.bone_directions(), body.offsets()[0].y).expect("maps");
    (0..clip.frame_count()).step_by(step).map(|f| rt.pose(&clip, f).expect("frame")).collect()
}

fn quantize(p: &vistel_avatar::Pose) -> QuantPose {
    QuantPose::new(p.root_position, p.root_rotation, &p.rotations, &[])
}

/// Largest rotation error (degrees, measured in f64).
fn max_error(p: &vistel_avatar::Pose, q: &QuantPose) -> f64 {
    let r = q.rotations();
    let angle = |a: Quat, b: Quat| a.as_dquat().angle_between(b.as_dquat()).to_degrees();
    let joints = (0..BONE_COUNT).map(|i| angle(p.rotations[i], r[i])).fold(0.0, f64::max);
    joints.max(angle(p.root_rotation, q.root_rotation.to_quat()))
}

#[test]
fn full_packets_round_trip_within_a_tenth_of_a_degree() {
    let poses = clip_poses(1);
    let (mut worst, mut bytes, mut present) = (0.0f64, 0usize, 0usize);
    let mut worst_pos = 0.0f32;
    for (k, p) in poses.iter().enumerate() {
        let q = quantize(p);
        let pkt = encode_full(k as u16, k as u32 * 8, &q);
        let back = decode(&pkt, None).expect("decodes");
        assert_eq!(back.pose, q);
        worst = worst.max(max_error(p, &back.pose));
        worst_pos = worst_pos.max((back.pose.root_position() - p.root_position).abs().max_element());
        bytes += pkt.len();
        present += q.joints.iter().filter(|j| j.is_some()).count() + 1;
    }
    let n = poses.len() as f64;
    eprintln!(
        "full: {:.1} bytes/packet over {} frames; {:.3} bytes per canonical joint ({BONE_COUNT}), {:.3} bytes per non-identity joint ({:.1}/frame); max rotation error {worst:.4}°, max root position error {:.2} mm",
        bytes as f64 / n,
        poses.len(),
        bytes as f64 / n / BONE_COUNT as f64,
        bytes as f64 / present as f64,
        present as f64 / n,
        worst_pos * 1e3
    );
    assert!(worst <= 0.1, "rotation error {worst}°");
    assert!(bytes as f64 / n / BONE_COUNT as f64 <= 4.0);
}

#[test]
fn delta_packets_at_60_hz_are_small_and_exact_to_the_quantization() {
    let poses = clip_poses(2); // the clip is 120 Hz: every second frame is a 60 Hz stream
    let mut base = quantize(&poses[0]);
    let mut base_seq = 0u16;
    let (mut bytes, mut worst) = (0usize, 0.0f64);
    for (k, p) in poses.iter().enumerate().skip(1) {
        let q = quantize(p);
        let pkt = encode_delta(k as u16, 0, base_seq, &base, &q);
        let back = decode(&pkt, Some((base_seq, &base))).expect("decodes");
        assert_eq!(back.pose, q, "the delta reproduces the full quantization exactly");
        worst = worst.max(max_error(p, &back.pose));
        bytes += pkt.len();
        base = back.pose;
        base_seq = k as u16;
    }
    let per_joint = bytes as f64 / (poses.len() - 1) as f64 / BONE_COUNT as f64;
    eprintln!(
        "delta at 60 Hz: {:.1} bytes/packet, {per_joint:.3} bytes per canonical joint; max error {worst:.4}°",
        bytes as f64 / (poses.len() - 1) as f64
    );
    assert!(per_joint <= 2.0);
    assert!(worst <= 0.1);
}

#[test]
fn bad_packets_are_refused_with_a_reason() {
    let q = QuantPose::new(
        Vec3::new(0.1, 0.9, -0.2),
        Quat::from_rotation_y(0.4),
        &[Quat::from_rotation_x(0.3); BONE_COUNT],
        &[(3, 0.5)],
    );
    let pkt = encode_full(7, 99, &q);
    assert_eq!(decode(&pkt, None).expect("valid").pose, q);
    for cut in [0, 1, 3, 10, pkt.len() - 1] {
        assert!(matches!(decode(&pkt[..cut], None), Err(DecodeError::Truncated { .. })), "cut at {cut}");
    }
    let mut bad = pkt.clone();
    bad[0] ^= 0xff;
    assert!(matches!(decode(&bad, None), Err(DecodeError::BadMagic(_))));
    let mut v2 = pkt.clone();
    v2[2] = 2;
    assert!(matches!(decode(&v2, None), Err(DecodeError::Version(2))));
    let mut long = pkt.clone();
    long.extend([0u8; 4]);
    assert!(matches!(decode(&long, None), Err(DecodeError::Trailing(4))));
    assert!(matches!(decode(&vec![0u8; 5000], None), Err(DecodeError::TooLarge(5000))));
    let d = encode_delta(8, 100, 7, &q, &q);
    assert!(matches!(decode(&d, None), Err(DecodeError::MissingBaseline { wanted: 7, held: None })));
    assert!(matches!(decode(&d, Some((6, &q))), Err(DecodeError::MissingBaseline { wanted: 7, held: Some(6) })));
    // NaN, zero and non-unit rotations are sent as valid rotations.
    let mut rots = [Quat::IDENTITY; BONE_COUNT];
    rots[1] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
    rots[2] = Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    rots[3] = Quat::from_xyzw(0.0, 3.0, 0.0, 3.0);
    let odd = QuantPose::new(Vec3::splat(f32::NAN), Quat::IDENTITY, &rots, &[(1, f32::NAN), (2, 7.0)]);
    let back = decode(&encode_full(0, 0, &odd), None).expect("decodes");
    assert!(back.pose.rotations().iter().all(|q| q.is_finite() && q.is_normalized()));
    assert_eq!(back.pose.root_position(), Vec3::ZERO);
    assert_eq!(back.pose.expression_weights(), vec![(1, 0.0), (2, 1.0)]);
}

#[test]
fn headers_peek_what_the_decoder_reads_and_refuse_the_same_way() {
    let q = QuantPose::new(Vec3::new(0.1, 0.9, -0.2), Quat::from_rotation_y(0.4), &[Quat::IDENTITY; BONE_COUNT], &[]);
    let full = encode_full(65535, 4_000_000_000, &q);
    let delta = encode_delta(9, 123, 8, &q, &q);
    let h = peek_header(&full).expect("full");
    let p = decode(&full, None).expect("full");
    assert_eq!((h.delta, h.sequence, h.timestamp_ms), (false, p.sequence, p.timestamp_ms));
    // A delta's header reads without its baseline.
    assert_eq!(peek_header(&delta).expect("delta"), vistel_net::Header { delta: true, sequence: 9, timestamp_ms: 123 });
    for cut in [0, 1, 3, 9] {
        assert!(matches!(peek_header(&full[..cut]), Err(DecodeError::Truncated { .. })), "cut at {cut}");
    }
    let mut bad = full.clone();
    bad[0] ^= 0xff;
    assert!(matches!(peek_header(&bad), Err(DecodeError::BadMagic(_))));
    let mut v2 = full.clone();
    v2[2] = 2;
    assert!(matches!(peek_header(&v2), Err(DecodeError::Version(2))));
    let mut kind = full.clone();
    kind[3] |= 0x80;
    assert!(matches!(peek_header(&kind), Err(DecodeError::Malformed { .. })));
    assert!(matches!(peek_header(&vec![0u8; 5000]), Err(DecodeError::TooLarge(5000))));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random bytes, and valid packets with random corruption, never panic the decoder.
    #[test]
    fn the_decoder_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400), flip in any::<usize>(), bit in 0u8..8) {
        let _ = decode(&bytes, None);
        let q = QuantPose::new(Vec3::ONE, Quat::from_rotation_z(1.0), &[Quat::from_rotation_y(-0.7); BONE_COUNT], &[]);
        let _ = decode(&bytes, Some((0, &q)));
        let mut pkt = encode_delta(1, 2, 0, &q, &QuantPose::new(Vec3::ZERO, Quat::IDENTITY, &[Quat::IDENTITY; BONE_COUNT], &[]));
        if !pkt.is_empty() {
            let i = flip % pkt.len();
            pkt[i] ^= 1 << bit;
        }
        let _ = decode(&pkt, Some((0, &q)));
        let _ = peek_header(&bytes);
        let _ = peek_header(&pkt);
    }

    /// Every unit quaternion survives quantization within 0.1° (12 bits per component: each
    /// of the three off by at most 1.7e-4, the dropped one by up to three times that when
    /// all four are equal: about 0.07° worst case). Measured in f64: f32's acos near 1 is
    /// itself off by ~0.02°.
    #[test]
    fn quantization_error_is_bounded(x in -1.0f32..1.0, y in -1.0f32..1.0, z in -1.0f32..1.0, w in -1.0f32..1.0) {
        let q = Quat::from_xyzw(x, y, z, w);
        prop_assume!(q.length() > 0.1);
        let q = q.normalize();
        let back = vistel_net::QuantQuat::new(q).to_quat();
        let err = q.as_dquat().angle_between(back.as_dquat()).to_degrees();
        prop_assert!(err < 0.1, "{err}°");
    }
}
