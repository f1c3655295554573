//! The OSC decoder and the VMC receiver's state machine on arbitrary UDP payloads.
#![no_main]
use libfuzzer_sys::fuzz_target;
use vistel_net::VmcState;

fuzz_target!(|data: &[u8]| {
    let _ = vistel_net::osc::decode_packet(data);
    let mut s = VmcState::default();
    s.apply_packet(data);
    s.apply_packet(data);
});
