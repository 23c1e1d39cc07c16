//! `twill-client`: the command-line client.
//!
//! - `twill-client watch URL`: join a session, subscribe, print once a second
//!   what arrives (frames, bytes, ticks, events).
//! - `twill-client load`: the load benchmark. Starts a real `twill serve`
//!   process on loopback with a demo fabric of the given size, connects N
//!   viewers that each subscribe at 60 Hz, and reports frames per client per
//!   second, drops, tick duration and interval (p50/p99, from the server's
//!   histograms), server CPU and memory, and bytes per particle per frame.

use std::time::{Duration, Instant};

use anyhow::Result;
use clap::{Parser, Subcommand};
use prost::Message as _;
use twill_client::{Body, Client, cmd};
use twill_proto::v1 as pb;

mod load;

use load::LoadArgs;

#[derive(Parser)]
#[command(
    name = "twill-client",
    version,
    about = "Command-line client of the twill server"
)]
struct Cli {
    #[command(subcommand)]
    command: Sub,
}

#[derive(Subcommand)]
enum Sub {
    /// Join a session and print what arrives, once a second.
    Watch {
        /// ws://HOST:PORT/v1/sessions/SESSION/ws?token=TOKEN
        url: String,
        /// Frames per second to ask for (0: every tick).
        #[arg(long, default_value_t = 30.0)]
        rate: f32,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// The load benchmark (see the module doc).
    Load(LoadArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    match cli.command {
        Sub::Watch { url, rate, seconds } => rt.block_on(watch(url, rate, seconds)),
        Sub::Load(args) => load::load(&rt, args),
    }
}

async fn watch(url: String, rate: f32, seconds: Option<f64>) -> Result<()> {
    let mut c = Client::connect(&url).await?;
    let w = &c.welcome;
    println!(
        "joined session {:?} as client {} ({:?}), tick {} at {} Hz, {} fabric(s)",
        w.session,
        w.client_id,
        pb::Role::try_from(w.role).unwrap_or_default(),
        w.tick,
        w.tick_rate_hz,
        w.fabrics.len()
    );
    c.ok(cmd::subscribe_all(rate)).await?;
    let start = Instant::now();
    let mut last = Instant::now();
    let (mut frames, mut bytes, mut events, mut tick) = (0u64, 0usize, 0u64, 0u64);
    loop {
        let Some(m) = c.next_within(Duration::from_millis(200)).await? else {
            continue;
        };
        match &m.body {
            Some(Body::Frame(f)) => {
                frames += 1;
                bytes += f.encoded_len();
                tick = f.tick;
            }
            Some(Body::Event(e)) => {
                events += 1;
                println!(
                    "  event from {} ({}): {:?}",
                    e.client_name,
                    e.client_id,
                    e.what
                        .as_ref()
                        .map(|w| format!("{w:?}").chars().take(100).collect::<String>())
                );
            }
            _ => {}
        }
        if last.elapsed() >= Duration::from_secs(1) {
            let s = last.elapsed().as_secs_f64();
            println!(
                "tick {tick}: {:.1} frames/s, {:.1} kB/s, {events} events, undecodable {}",
                frames as f64 / s,
                bytes as f64 / s / 1e3,
                c.undecodable_frames
            );
            (frames, bytes, events) = (0, 0, 0);
            last = Instant::now();
        }
        if seconds.is_some_and(|s| start.elapsed().as_secs_f64() >= s) {
            return Ok(());
        }
    }
}
