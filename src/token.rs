//! `vistel token`: room tokens for participants.

use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use vistel_net::token::{Grant, issue};

/// Options of `vistel token`.
#[derive(Debug, Args)]
pub struct TokenArgs {
    /// File holding the room server's secret (at least 16 bytes; surrounding whitespace is
    /// ignored). Make one with e.g. `head -c 32 /dev/urandom | base64 > secret`.
    #[arg(long)]
    pub secret_file: PathBuf,
    /// Room the token admits to.
    #[arg(long)]
    pub room: String,
    /// Display name of the participant.
    #[arg(long)]
    pub name: String,
    /// How long the token stays valid, e.g. `90m`, `1h`, `2d`.
    #[arg(long, default_value = "1h", value_parser = humantime::parse_duration)]
    pub ttl: Duration,
}

/// Reads a secret file.
pub fn read_secret(path: &PathBuf) -> Result<Vec<u8>> {
    let raw = std::fs::read(path).with_context(|| format!("reading the secret file {}", path.display()))?;
    let s = raw.trim_ascii().to_vec();
    if s.len() < vistel_net::token::MIN_SECRET_BYTES {
        bail!(
            "the secret in {} is {} bytes; use at least {}",
            path.display(),
            s.len(),
            vistel_net::token::MIN_SECRET_BYTES
        );
    }
    Ok(s)
}

/// `vistel token`.
pub fn run(args: &TokenArgs) -> Result<()> {
    let secret = read_secret(&args.secret_file)?;
    if args.ttl.is_zero() || args.ttl > Duration::from_secs(366 * 86_400) {
        bail!("--ttl must be between 1 s and a year");
    }
    let now = SystemTime::now().duration_since(UNIX_EPOCH).context("the system clock is before 1970")?;
    let grant = Grant { room: args.room.clone(), name: args.name.clone(), expires: (now + args.ttl).as_secs() };
    println!("{}", issue(&secret, &grant)?);
    Ok(())
}
