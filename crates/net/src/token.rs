//! Room tokens: who may join which room until when, signed with HMAC-SHA256 by the room
//! server's secret. Format: `base64url(payload) "." base64url(mac)`, payload =
//! version (1) · room length · room · name length · name · expiry (u64 BE, Unix seconds).

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use hmac::{Hmac, Mac};
use sha2::Sha256;

type HmacSha256 = Hmac<Sha256>;

/// Longest room or display name, in bytes.
pub const MAX_NAME_BYTES: usize = 64;
/// Shortest accepted secret, in bytes.
pub const MIN_SECRET_BYTES: usize = 16;

/// What a token grants.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grant {
    /// Room name.
    pub room: String,
    /// Display name of the participant.
    pub name: String,
    /// Expiry, Unix seconds.
    pub expires: u64,
}

/// Why a token was refused (or could not be made).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TokenError {
    /// No token given.
    #[error("no room token given: ask the host for one (`vistel token`)")]
    Missing,
    /// Not a token.
    #[error("malformed room token: {0}")]
    Malformed(&'static str),
    /// The signature does not match the server's secret.
    #[error("room token signature does not match this server (forged, or made with another secret)")]
    Forged,
    /// Past its expiry.
    #[error("room token expired {0} s ago: ask the host for a new one")]
    Expired(u64),
    /// For a different room.
    #[error("room token is for room `{token}`, not `{wanted}`")]
    WrongRoom {
        /// Room in the token.
        token: String,
        /// Room asked for.
        wanted: String,
    },
    /// A name that cannot be carried.
    #[error("{what} must be 1 to {MAX_NAME_BYTES} bytes of text without control characters")]
    BadName {
        /// Which name.
        what: &'static str,
    },
    /// A secret too short to be safe.
    #[error("the secret must be at least {MIN_SECRET_BYTES} bytes")]
    WeakSecret,
}

fn check_name(s: &str, what: &'static str) -> Result<(), TokenError> {
    if s.is_empty() || s.len() > MAX_NAME_BYTES || s.chars().any(char::is_control) {
        Err(TokenError::BadName { what })
    } else {
        Ok(())
    }
}

fn mac(secret: &[u8]) -> Result<HmacSha256, TokenError> {
    if secret.len() < MIN_SECRET_BYTES {
        return Err(TokenError::WeakSecret);
    }
    HmacSha256::new_from_slice(secret).map_err(|_| TokenError::WeakSecret)
}

/// Makes a token for `grant`.
pub fn issue(secret: &[u8], grant: &Grant) -> Result<String, TokenError> {
    check_name(&grant.room, "room name")?;
    check_name(&grant.name, "display name")?;
    let mut payload = vec![1u8, grant.room.len() as u8];
    payload.extend(grant.room.as_bytes());
    payload.push(grant.name.len() as u8);
    payload.extend(grant.name.as_bytes());
    payload.extend(grant.expires.to_be_bytes());
    let mut m = mac(secret)?;
    m.update(&payload);
    let sig = m.finalize().into_bytes();
    Ok(format!("{}.{}", URL_SAFE_NO_PAD.encode(&payload), URL_SAFE_NO_PAD.encode(sig)))
}

/// Checks a token against the secret, the room and the time `now` (Unix seconds).
pub fn verify(secret: &[u8], token: Option<&str>, room: &str, now: u64) -> Result<Grant, TokenError> {
    let token = token.map(str::trim).filter(|t| !t.is_empty()).ok_or(TokenError::Missing)?;
    if token.len() > 1024 {
        return Err(TokenError::Malformed("too long"));
    }
    let (p, s) = token.split_once('.').ok_or(TokenError::Malformed("no signature part"))?;
    let payload = URL_SAFE_NO_PAD.decode(p).map_err(|_| TokenError::Malformed("payload is not base64url"))?;
    let sig = URL_SAFE_NO_PAD.decode(s).map_err(|_| TokenError::Malformed("signature is not base64url"))?;
    let mut m = mac(secret)?;
    m.update(&payload);
    m.verify_slice(&sig).map_err(|_| TokenError::Forged)?;
    // Signed by us: parse (still defensively).
    let take = |i: &mut usize, n: usize| -> Result<Vec<u8>, TokenError> {
        let v = payload.get(*i..*i + n).ok_or(TokenError::Malformed("payload too short"))?.to_vec();
        *i += n;
        Ok(v)
    };
    let mut i = 0;
    if take(&mut i, 1)? != [1] {
        return Err(TokenError::Malformed("unknown token version"));
    }
    let rl = take(&mut i, 1)?[0] as usize;
    let token_room = String::from_utf8(take(&mut i, rl)?).map_err(|_| TokenError::Malformed("room is not UTF-8"))?;
    let nl = take(&mut i, 1)?[0] as usize;
    let name = String::from_utf8(take(&mut i, nl)?).map_err(|_| TokenError::Malformed("name is not UTF-8"))?;
    let e = take(&mut i, 8)?;
    let expires = u64::from_be_bytes(e.try_into().map_err(|_| TokenError::Malformed("expiry"))?);
    if i != payload.len() {
        return Err(TokenError::Malformed("trailing bytes"));
    }
    if token_room != room {
        return Err(TokenError::WrongRoom { token: token_room, wanted: room.to_string() });
    }
    if now >= expires {
        return Err(TokenError::Expired(now - expires));
    }
    Ok(Grant { room: token_room, name, expires })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SECRET: &[u8] = b"0123456789abcdef-room-secret";

    fn grant() -> Grant {
        Grant { room: "standup".into(), name: "Ada Lovelace".into(), expires: 1_000 }
    }

    #[test]
    fn a_valid_token_is_accepted() {
        let t = issue(SECRET, &grant()).expect("issues");
        assert_eq!(verify(SECRET, Some(&t), "standup", 999), Ok(grant()));
    }

    #[test]
    fn every_refusal_is_typed() {
        let t = issue(SECRET, &grant()).expect("issues");
        assert_eq!(verify(SECRET, None, "standup", 0), Err(TokenError::Missing));
        assert_eq!(verify(SECRET, Some("  "), "standup", 0), Err(TokenError::Missing));
        assert_eq!(verify(SECRET, Some(&t), "standup", 1_000), Err(TokenError::Expired(0)));
        assert!(matches!(verify(SECRET, Some(&t), "retro", 0), Err(TokenError::WrongRoom { .. })));
        assert_eq!(verify(b"another-secret-of-16+", Some(&t), "standup", 0), Err(TokenError::Forged));
        // Forged: change the name in the payload and keep the old signature.
        let (p, s) = t.split_once('.').expect("two parts");
        let mut payload = URL_SAFE_NO_PAD.decode(p).expect("base64");
        let last = payload.len() - 9;
        payload[last] ^= 1;
        let forged = format!("{}.{s}", URL_SAFE_NO_PAD.encode(payload));
        assert_eq!(verify(SECRET, Some(&forged), "standup", 0), Err(TokenError::Forged));
        assert!(matches!(verify(SECRET, Some("abc"), "standup", 0), Err(TokenError::Malformed(_))));
        assert!(matches!(verify(SECRET, Some("!!.??"), "standup", 0), Err(TokenError::Malformed(_))));
        assert!(matches!(verify(SECRET, Some(&"a".repeat(5000)), "standup", 0), Err(TokenError::Malformed(_))));
        assert_eq!(issue(b"short", &grant()), Err(TokenError::WeakSecret));
        let long = Grant { name: "x".repeat(65), ..grant() };
        assert!(matches!(issue(SECRET, &long), Err(TokenError::BadName { .. })));
        let ctl = Grant { name: "a\u{7}b".into(), ..grant() };
        assert!(matches!(issue(SECRET, &ctl), Err(TokenError::BadName { .. })));
    }
}
