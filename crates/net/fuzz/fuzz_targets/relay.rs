//! Ack datagrams and relayed packets on arbitrary bytes: acks that decode re-encode to the
//! same bytes; relayed packets never panic, whatever baselines are held.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::Arc;
use vistel_humanoid::BONE_COUNT;
use vistel_net::QuantPose;
use vistel_net::relay::{Baselines, decode_acks, decode_relayed, encode_acks};

fuzz_target!(|data: &[u8]| {
    if let Some(acks) = decode_acks(data) {
        assert_eq!(encode_acks(&acks), data);
    }
    let mut b = Baselines::default();
    let base = QuantPose::new(glam::Vec3::ZERO, glam::Quat::IDENTITY, &[glam::Quat::IDENTITY; BONE_COUNT], &[]);
    b.insert(0, 0, Arc::new(base.clone()));
    b.insert(8, 0, Arc::new(base));
    let _ = decode_relayed(data, &mut b);
});
