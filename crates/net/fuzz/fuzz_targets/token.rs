//! Room token verification on arbitrary strings: refusals only, never a panic, and never
//! accepted without the secret.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let r = vistel_net::token::verify(b"fuzzing-secret-0123456789abcdef", Some(&text), "room", 1_000);
    assert!(r.is_err(), "a random string passed as a token: {text:?}");
});
