//! `twill-client`: the command-line client.
//!
//! - `twill-client watch URL`: join a session, subscribe, print once a second
//!   what arrives (frames, bytes, ticks, events).
//! - `twill-client load`: the load benchmark. Starts a real `twill serve`
//!   process on loopback with a demo fabric of the given size, connects N
//!   viewers that each subscribe at 60 Hz, and reports frames per client per
//!   second, drops, tick duration and interval (p50/p99, from the server's
//!   histograms), server CPU and memory, and bytes per particle per frame.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command as Proc, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use tokio_tungstenite::tungstenite::Message;
use twill_client::{Body, Client, Command, cmd};
use twill_proto::v1 as pb;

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

#[derive(clap::Args, Clone)]
struct LoadArgs {
    /// The server binary [default: `twill` next to this binary].
    #[arg(long)]
    server: Option<std::path::PathBuf>,
    /// Weave points per side of the session's fabric.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Viewer clients.
    #[arg(long, default_value_t = 100)]
    clients: usize,
    /// Measured seconds (after a 3 s warm-up).
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Frames per second each viewer asks for.
    #[arg(long, default_value_t = 60.0)]
    rate: f32,
    /// The server's `--tick-priority` (realtime or normal) [default: the server's].
    #[arg(long)]
    tick_priority: Option<String>,
    /// Seconds of a baseline before the viewers connect: the same session
    /// ticking with no viewer (so no frame is coded or sent), for the
    /// ratio of tick times with and without them; 0 skips it.
    #[arg(long, default_value_t = 10.0)]
    baseline_seconds: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    match cli.command {
        Sub::Watch { url, rate, seconds } => rt.block_on(watch(url, rate, seconds)),
        Sub::Load(args) => load(&rt, args),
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

struct ServerProc {
    child: Child,
    addr: String,
}

impl Drop for ServerProc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn_server(args: &LoadArgs) -> Result<ServerProc> {
    let bin = match &args.server {
        Some(p) => p.clone(),
        None => std::env::current_exe()?.with_file_name("twill"),
    };
    let mut child = Proc::new(&bin)
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--demo-size",
            &args.size.to_string(),
            "--viewer-token",
            "load-viewer",
            "--editor-token",
            "load-editor",
        ])
        .args(
            args.tick_priority
                .iter()
                .flat_map(|p| ["--tick-priority", p.as_str()]),
        )
        .env("TWILL_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {}", bin.display()))?;
    let mut lines = BufReader::new(child.stdout.take().expect("piped")).lines();
    let first = lines.next().context("server printed nothing")??;
    let addr = first
        .strip_prefix("twill listening on http://")
        .with_context(|| format!("unexpected first line {first:?}"))?
        .to_owned();
    // Keep draining its stdout so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    Ok(ServerProc { child, addr })
}

fn http_get(addr: &str, path: &str) -> Result<String> {
    let mut s = std::net::TcpStream::connect(addr)?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n")?;
    let mut out = String::new();
    s.read_to_string(&mut out)?;
    Ok(out
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_owned())
        .unwrap_or_default())
}

/// Cumulative bucket counts `(upper bound, count)` of a histogram and its total.
fn histogram(metrics: &str, name: &str) -> Vec<(f64, f64)> {
    let prefix = format!("{name}_bucket{{le=\"");
    metrics
        .lines()
        .filter_map(|l| l.strip_prefix(&prefix))
        .filter_map(|rest| {
            let (le, count) = rest.split_once("\"} ")?;
            let le = if le == "+Inf" {
                f64::INFINITY
            } else {
                le.parse().ok()?
            };
            Some((le, count.trim().parse().ok()?))
        })
        .collect()
}

fn counter(metrics: &str, name: &str) -> f64 {
    metrics
        .lines()
        .find_map(|l| {
            l.strip_prefix(name)
                .and_then(|r| r.strip_prefix(' '))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(0.0)
}

/// Quantile from the difference of two cumulative histograms, interpolated
/// linearly inside the bucket.
fn quantile(before: &[(f64, f64)], after: &[(f64, f64)], q: f64) -> f64 {
    let diff: Vec<(f64, f64)> = after
        .iter()
        .zip(before)
        .map(|(&(le, a), &(_, b))| (le, a - b))
        .collect();
    let total = diff.last().map_or(0.0, |d| d.1);
    if total == 0.0 {
        return f64::NAN;
    }
    let want = q * total;
    let mut prev = (0.0, 0.0);
    for &(le, c) in &diff {
        if c >= want {
            if le.is_infinite() {
                return prev.0;
            }
            let frac = if c > prev.1 {
                (want - prev.1) / (c - prev.1)
            } else {
                1.0
            };
            return prev.0 + frac * (le - prev.0);
        }
        prev = (le, c);
    }
    prev.0
}

/// utime + stime of a process, seconds.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the parenthesised command name.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // utime, stime are fields 14, 15 of stat: 11, 12 after the name.
    (ticks(11) + ticks(12)) / 100.0
}

fn status_kb(pid: u32, key: &str) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0.0)
}

/// The head of a `ServerMessage` holding a `Frame`: the fields the load
/// benchmark counts, decoded without copying the position data (prost skips
/// the fields a message type does not declare), so that 100 viewers in one
/// process cost the machine little besides reading their sockets.
#[derive(Clone, PartialEq, prost::Message)]
struct FrameHead {
    #[prost(enumeration = "pb::FrameKind", tag = "4")]
    kind: i32,
    #[prost(uint32, tag = "8")]
    point_count: u32,
    #[prost(uint32, tag = "9")]
    particles_per_point: u32,
}

#[derive(Clone, PartialEq, prost::Message)]
struct ServerHead {
    #[prost(message, optional, tag = "5")]
    frame: Option<FrameHead>,
}

#[derive(Default)]
struct ViewerStats {
    frames: AtomicU64,
    key_frames: AtomicU64,
    key_bytes: AtomicU64,
    key_particles: AtomicU64,
    delta_bytes: AtomicU64,
    delta_particles: AtomicU64,
}

async fn viewer(
    url: String,
    rate: f32,
    stats: Arc<ViewerStats>,
    counting: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
) -> Result<()> {
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await?;
    let sub = pb::ClientMessage {
        seq: 1,
        command: Some(Command::Subscribe(pb::Subscribe {
            fabric_ids: vec![],
            rate_hz: rate,
            ..Default::default()
        })),
    };
    ws.send(Message::Binary(sub.encode_to_vec().into())).await?;
    while !stop.load(Ordering::Relaxed) {
        let Ok(Some(msg)) = tokio::time::timeout(Duration::from_millis(500), ws.next()).await
        else {
            continue;
        };
        let Message::Binary(b) = msg? else { continue };
        if !counting.load(Ordering::Relaxed) {
            continue;
        }
        let m = ServerHead::decode(b.as_ref())?;
        if let Some(f) = m.frame {
            let particles = f.point_count as u64 * f.particles_per_point as u64;
            stats.frames.fetch_add(1, Ordering::Relaxed);
            // The whole WebSocket payload counts, not only the position data.
            if f.kind == pb::FrameKind::Key as i32 {
                stats.key_frames.fetch_add(1, Ordering::Relaxed);
                stats.key_bytes.fetch_add(b.len() as u64, Ordering::Relaxed);
                stats.key_particles.fetch_add(particles, Ordering::Relaxed);
            } else {
                stats
                    .delta_bytes
                    .fetch_add(b.len() as u64, Ordering::Relaxed);
                stats
                    .delta_particles
                    .fetch_add(particles, Ordering::Relaxed);
            }
        }
    }
    let _ = ws.close(None).await;
    Ok(())
}

/// Tick figures over a stretch of a load run, from two `/metrics` scrapes.
struct TickWindow {
    rate_hz: f64,
    duration_ms: [f64; 2],
    interval_ms: [f64; 2],
}

impl TickWindow {
    fn between(m0: &str, m1: &str, wall: f64) -> TickWindow {
        let q = |name: &str, p: f64| 1e3 * quantile(&histogram(m0, name), &histogram(m1, name), p);
        let ticks = counter(m1, "twill_ticks_total") - counter(m0, "twill_ticks_total");
        TickWindow {
            rate_hz: ticks / wall,
            duration_ms: [0.5, 0.99].map(|p| q("twill_tick_duration_seconds", p)),
            interval_ms: [0.5, 0.99].map(|p| q("twill_tick_interval_seconds", p)),
        }
    }
}

fn load(rt: &tokio::runtime::Runtime, args: LoadArgs) -> Result<()> {
    let server = spawn_server(&args)?;
    let pid = server.child.id();
    let url = twill_client::session_url(&server.addr, "demo", "load-viewer", "load");
    // The baseline: the demo session alone, after the same 3 s of warm-up.
    let baseline = if args.baseline_seconds > 0.0 {
        std::thread::sleep(Duration::from_secs(3));
        let m0 = http_get(&server.addr, "/metrics")?;
        let t0 = Instant::now();
        std::thread::sleep(Duration::from_secs_f64(args.baseline_seconds));
        let m1 = http_get(&server.addr, "/metrics")?;
        Some(TickWindow::between(&m0, &m1, t0.elapsed().as_secs_f64()))
    } else {
        None
    };
    let stats: Vec<Arc<ViewerStats>> = (0..args.clients)
        .map(|_| Arc::new(ViewerStats::default()))
        .collect();
    let counting = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let tasks: Vec<_> = stats
        .iter()
        .map(|s| {
            rt.spawn(viewer(
                url.clone(),
                args.rate,
                s.clone(),
                counting.clone(),
                stop.clone(),
            ))
        })
        .collect();
    std::thread::sleep(Duration::from_secs(3));
    let m0 = http_get(&server.addr, "/metrics")?;
    let cpu0 = cpu_seconds(pid);
    let t0 = Instant::now();
    counting.store(true, Ordering::SeqCst);
    std::thread::sleep(Duration::from_secs_f64(args.seconds));
    counting.store(false, Ordering::SeqCst);
    let wall = t0.elapsed().as_secs_f64();
    let cpu1 = cpu_seconds(pid);
    let m1 = http_get(&server.addr, "/metrics")?;
    let rss_mb = status_kb(pid, "VmHWM:") / 1024.0;
    stop.store(true, Ordering::SeqCst);
    for t in tasks {
        match rt.block_on(t) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => bail!("a viewer failed: {e:#}"),
            Err(e) => bail!("a viewer panicked: {e}"),
        }
    }
    let per_client: Vec<f64> = stats
        .iter()
        .map(|s| s.frames.load(Ordering::Relaxed) as f64 / wall)
        .collect();
    let min_fps = per_client.iter().copied().fold(f64::INFINITY, f64::min);
    let mean_fps = per_client.iter().sum::<f64>() / per_client.len().max(1) as f64;
    let sum = |f: fn(&ViewerStats) -> &AtomicU64| {
        stats
            .iter()
            .map(|s| f(s).load(Ordering::Relaxed))
            .sum::<u64>() as f64
    };
    let key_bpp = sum(|s| &s.key_bytes) / sum(|s| &s.key_particles).max(1.0);
    let delta_bpp = sum(|s| &s.delta_bytes) / sum(|s| &s.delta_particles).max(1.0);
    let all_bpp = (sum(|s| &s.key_bytes) + sum(|s| &s.delta_bytes))
        / (sum(|s| &s.key_particles) + sum(|s| &s.delta_particles)).max(1.0);
    let ticks = TickWindow::between(&m0, &m1, wall);
    let encode_ms = 1e3
        * quantile(
            &histogram(&m0, "twill_frame_encode_seconds"),
            &histogram(&m1, "twill_frame_encode_seconds"),
            0.5,
        );
    let dropped =
        counter(&m1, "twill_frames_dropped_total") - counter(&m0, "twill_frames_dropped_total");
    let sent = counter(&m1, "twill_frames_sent_total") - counter(&m0, "twill_frames_sent_total");
    let realtime = counter(&m1, "twill_tick_realtime") == 1.0;
    let mut report = serde_json::json!({
        "size": args.size,
        "tick_realtime": realtime,
        "clients": args.clients,
        "seconds": wall,
        "rate_hz": args.rate,
        "tick_rate_hz": ticks.rate_hz,
        "tick_duration_ms_p50": ticks.duration_ms[0],
        "tick_duration_ms_p99": ticks.duration_ms[1],
        "frame_encode_ms_p50": encode_ms,
        "tick_interval_ms_p50": ticks.interval_ms[0],
        "tick_interval_ms_p99": ticks.interval_ms[1],
        "frames_per_client_per_s_mean": mean_fps,
        "frames_per_client_per_s_min": min_fps,
        "frames_sent": sent,
        "frames_dropped": dropped,
        "server_cpu_percent": 100.0 * (cpu1 - cpu0) / wall,
        "server_peak_rss_mb": rss_mb,
        "bytes_per_particle_key": key_bpp,
        "bytes_per_particle_delta": delta_bpp,
        "bytes_per_particle_mean": all_bpp,
    });
    if let Some(b) = &baseline {
        let fields = serde_json::json!({
            "baseline_seconds": args.baseline_seconds,
            "baseline_tick_rate_hz": b.rate_hz,
            "baseline_tick_duration_ms_p50": b.duration_ms[0],
            "baseline_tick_duration_ms_p99": b.duration_ms[1],
            "baseline_tick_interval_ms_p99": b.interval_ms[1],
            "tick_duration_p50_ratio_to_baseline": ticks.duration_ms[0] / b.duration_ms[0],
        });
        if let (Some(r), serde_json::Value::Object(f)) = (report.as_object_mut(), fields) {
            r.extend(f);
        }
    }
    if args.json {
        println!("{report}");
    } else {
        println!(
            "load: {}² fabric ({} particles), {} viewers at {} Hz, {:.1} s measured",
            args.size,
            2 * args.size * args.size,
            args.clients,
            args.rate,
            wall
        );
        println!(
            "  tick threads          {}",
            if realtime {
                "SCHED_FIFO"
            } else {
                "normal priority"
            }
        );
        println!("  ticks/s               {:.1} (nominal 60)", ticks.rate_hz);
        println!(
            "  tick duration  p50/p99 {:.2} / {:.2} ms",
            ticks.duration_ms[0], ticks.duration_ms[1]
        );
        println!(
            "  frame encode   p50     {encode_ms:.2} ms (once per fabric per tick, shared by all viewers)"
        );
        println!(
            "  tick interval  p50/p99 {:.2} / {:.2} ms (nominal 16.67; 0.5 ms histogram buckets)",
            ticks.interval_ms[0], ticks.interval_ms[1]
        );
        println!("  frames/client/s       mean {mean_fps:.1}, min {min_fps:.1}");
        println!("  frames sent / dropped {sent} / {dropped}");
        println!(
            "  server CPU            {:.0}% of one core, peak RSS {rss_mb:.0} MB",
            100.0 * (cpu1 - cpu0) / wall
        );
        println!(
            "  bytes/particle/frame  keyframes {key_bpp:.2}, deltas {delta_bpp:.2}, all {all_bpp:.2} (whole WebSocket payload)"
        );
        if let Some(b) = &baseline {
            println!(
                "  baseline, no viewers  {:.1} ticks/s, tick duration p50/p99 {:.2} / {:.2} ms, interval p99 {:.2} ms ({:.0} s before they connected)",
                b.rate_hz,
                b.duration_ms[0],
                b.duration_ms[1],
                b.interval_ms[1],
                args.baseline_seconds
            );
            println!(
                "  with viewers / alone  {:.2}× the tick duration (p50)",
                ticks.duration_ms[0] / b.duration_ms[0]
            );
        }
    }
    Ok(())
}
