//! `vistel` — the command-line entry point.
//!
//! Today: `demo` (an exact ray trace, paper §4, of a blended arm) and `render` (the meeting
//! room, headless, mono or stereo). The meeting commands (`join`, `server`, …) arrive with
//! their issues.

mod demo;
mod meeting;
mod render;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Real-time teleconferencing avatars built from implicit muscle-and-skin surfaces.
#[derive(Debug, Parser)]
#[command(name = "vistel", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Ray-trace the exact implicit surface of a blended arm (upper arm, forearm and elbow
    /// bone as modified polyblobs and an offset point) and write it as a PNG.
    Demo(demo::DemoArgs),
    /// Render the meeting room headless to a PNG, in mono or any stereo layout.
    Render(render::RenderArgs),
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Render(args) => render::run(&args),
    }
}

/// Parses `WxH` (both at least 1).
pub(crate) fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}` is not WxH (e.g. 640x360)"))?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("`{v}` in `{s}` is not a whole number"));
    let (w, h) = (parse(w)?, parse(h)?);
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(format!("size {w}x{h} must be between 1x1 and 8192x8192"));
    }
    Ok((w, h))
}
