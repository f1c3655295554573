//! The pose packet decoder on arbitrary bytes, alone and with a baseline; whatever decodes
//! must re-encode to a packet that decodes to the same pose, and its header must peek
//! (`peek_header`, what the load test's probes read) as the decoder read it.
#![no_main]
use libfuzzer_sys::fuzz_target;
use vistel_humanoid::BONE_COUNT;
use vistel_net::{QuantPose, decode, encode_full, peek_header};

fuzz_target!(|data: &[u8]| {
    let header = peek_header(data);
    let base = QuantPose::new(glam::Vec3::ZERO, glam::Quat::IDENTITY, &[glam::Quat::IDENTITY; BONE_COUNT], &[]);
    for baseline in [None, Some((0u16, &base)), Some((7u16, &base))] {
        if let Ok(p) = decode(data, baseline) {
            let again =
                decode(&encode_full(p.sequence, p.timestamp_ms, &p.pose), None).expect("re-encoded packet decodes");
            assert_eq!(again.pose, p.pose);
            let h = header.as_ref().expect("a packet that decodes has a header");
            assert_eq!((h.delta, h.sequence, h.timestamp_ms), (p.baseline.is_some(), p.sequence, p.timestamp_ms));
        }
    }
});
