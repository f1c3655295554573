//! Control messages (JSON on the reliable stream) on arbitrary bytes: what parses
//! serializes back and parses to the same message.
#![no_main]
use libfuzzer_sys::fuzz_target;
use vistel_net::Control;

fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = serde_json::from_slice::<Control>(data) {
        let back: Control = serde_json::from_slice(&serde_json::to_vec(&msg).expect("serializes")).expect("parses");
        assert_eq!(back, msg);
    }
});
