//! `vistel` — the command-line entry point.
//!
//! `demo` and `join` open the meeting window (or run headless); `server` and `token` host
//! meetings; `render`, `raytrace`, `mesh`, `avatar`, `skin-report` and `bench` work on the
//! model headless.

mod avatar_cmd;
mod bench;
mod config;
mod demo;
mod join;
mod loadtest;
mod mesh_cmd;
mod raytrace;
mod render;
mod server;
mod skin_report;
mod token;
mod window;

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
    /// A meeting that needs nothing but the program: an in-process server, three bots that
    /// talk, nod, wave and play the CMU clip, and you — in a window (stereo switchable with
    /// the keys 1–7), or headless writing the frames as PNG.
    Demo(demo::DemoArgs),
    /// Ray-trace the exact implicit surface (paper §4) of the posed avatar, or of a single
    /// blended arm, and write it as a PNG.
    Raytrace(raytrace::RaytraceArgs),
    /// Render the meeting room headless to a PNG, in mono or any stereo layout.
    Render(render::RenderArgs),
    /// Make a room token (HMAC-SHA256 over room, display name and expiry) for someone to
    /// join a room hosted with the same secret.
    Token(token::TokenArgs),
    /// Host meetings: a QUIC room server that admits holders of tokens made with the same
    /// secret and relays their poses. Prints its certificate fingerprint for clients to pin.
    Server(server::ServerArgs),
    /// Load-test a room server with many simulated participants (starts its own server
    /// unless `--server` is given): delivery, relay latency, bandwidth, CPU time.
    Loadtest(loadtest::LoadtestArgs),
    /// Inspect avatars.
    Avatar(avatar_cmd::AvatarArgs),
    /// Join a meeting: connect to a room server with a token, send your pose (procedural
    /// gestures, a VMC tracker or a BVH clip), see everyone in the meeting window (or log
    /// them with --headless). Flags left out come from the settings (`vistel config`).
    Join(join::JoinArgs),
    /// Polygonize a posed avatar and write it as OBJ or GLB, with mesh statistics.
    Mesh(mesh_cmd::MeshArgs),
    /// Compare the implicit skin with linear-blend and dual-quaternion skinning and the
    /// paper's hybrid model, on the same body, over a sweep of joint angles or the frames of
    /// a clip: volume, self-overlap, penetration depth, area, creases, closedness.
    SkinReport(skin_report::SkinReportArgs),
    /// Time a headless meeting frame by frame — the implicit model, linear-blend skinning
    /// and naive whole-body polygonization on the same frames — per stage, with ratios, as
    /// JSON and a plot.
    Bench(bench::BenchArgs),
    /// Show or change the settings remembered between runs (your name, the server, room and
    /// fingerprint, motion source, stereo settings), kept in the user's config directory.
    Config(config::ConfigArgs),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let result = match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Raytrace(args) => raytrace::run(&args),
        Command::Render(args) => render::run(&args),
        Command::Token(args) => token::run(&args),
        Command::Server(args) => server::run(&args),
        Command::Loadtest(args) => loadtest::run(&args),
        Command::Avatar(args) => avatar_cmd::run(&args),
        Command::Join(args) => join::run(&args),
        Command::Mesh(args) => mesh_cmd::run(&args),
        Command::SkinReport(args) => skin_report::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Config(args) => config::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // The whole cause chain on one line, without a backtrace: this is for people.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Checks that `path` can be written (creating it, leaving any content) before work starts.
pub(crate) fn writable(path: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map(|_| ())
        .with_context(|| format!("{} cannot be written", path.display()))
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
