//! `vistel server`: host meetings.

use anyhow::{Context, Result};
use clap::Args;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use vistel_net::{RoomServer, ServerConfig};

/// Options of `vistel server`.
#[derive(Debug, Args)]
pub struct ServerArgs {
    /// Address and UDP port to listen on.
    #[arg(long, default_value = "0.0.0.0:4433")]
    pub bind: SocketAddr,
    /// File holding the secret room tokens are signed with (see `vistel token`).
    #[arg(long)]
    pub secret_file: PathBuf,
    /// Most participants per room.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub capacity: u32,
    /// Serve this certificate chain (PEM) instead of a fresh self-signed one; needs `--key`.
    #[arg(long, requires = "key")]
    pub cert: Option<PathBuf>,
    /// Private key (PEM) of `--cert`.
    #[arg(long, requires = "cert")]
    pub key: Option<PathBuf>,
    /// Fan-out tick, milliseconds: a pose waits up to one tick to be relayed; shorter ticks
    /// cost more datagrams and CPU (2 ms: relay p99 about 4 ms for 100 participants at 60 Hz
    /// on 2 cores; `docs/protocol.md`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub tick_ms: u32,
    /// Stop after this many seconds (for scripts and tests); runs until Ctrl-C otherwise.
    #[arg(long)]
    pub seconds: Option<u64>,
}

/// `vistel server`.
pub fn run(args: &ServerArgs) -> Result<()> {
    let secret = crate::token::read_secret(&args.secret_file)?;
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(async {
        let mut config = ServerConfig::new(secret);
        config.capacity = args.capacity as usize;
        config.tick = std::time::Duration::from_millis(args.tick_ms as u64);
        config.certificate = args.cert.clone().zip(args.key.clone());
        let server = RoomServer::bind(args.bind, config).with_context(|| format!("listening on {}", args.bind))?;
        let addr = server.local_addr()?;
        println!("vistel room server on {addr}");
        println!("certificate fingerprint (clients pin it): {}", server.fingerprint());
        match args.seconds {
            Some(s) => tokio::time::sleep(Duration::from_secs(s)).await,
            None => loop {
                tokio::time::sleep(Duration::from_secs(10)).await;
                let st = server.stats().await;
                tracing::info!(
                    "poses {} relayed in {} datagrams; refused {}, malformed {}, rate-limited {}",
                    st.poses,
                    st.sent,
                    st.refused,
                    st.malformed,
                    st.rate_limited
                );
            },
        }
        server.close();
        Ok(())
    })
}
