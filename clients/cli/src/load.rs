//! `twill-client load`: the load benchmark. A real `twill serve` process on
//! loopback, its demo session alone first (the baseline), then N viewers
//! subscribed at 60 Hz; the figures come from the server's `/metrics`
//! histograms, `/proc`, and what the viewers received.

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command as Proc, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use tokio_tungstenite::tungstenite::Message;
use twill_client::Command;
use twill_proto::v1 as pb;

#[derive(clap::Args, Clone)]
pub struct LoadArgs {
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

pub fn load(rt: &tokio::runtime::Runtime, args: LoadArgs) -> Result<()> {
    let server = spawn_server(&args)?;
    let baseline = measure_baseline(&server.addr, &args)?;
    let run = measure_viewers(rt, &server, &args)?;
    let figures = LoadFigures::of(&run);
    let report = figures.to_json(&args, baseline.as_ref());
    if args.json {
        println!("{report}");
    } else {
        figures.print(&args, baseline.as_ref());
    }
    Ok(())
}

/// The demo session alone, after the same 3 s of warm-up the viewers get
/// (none with `--baseline-seconds 0`).
fn measure_baseline(addr: &str, args: &LoadArgs) -> Result<Option<TickWindow>> {
    if args.baseline_seconds <= 0.0 {
        return Ok(None);
    }
    std::thread::sleep(Duration::from_secs(3));
    let m0 = http_get(addr, "/metrics")?;
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(args.baseline_seconds));
    let m1 = http_get(addr, "/metrics")?;
    Ok(Some(TickWindow::between(
        &m0,
        &m1,
        t0.elapsed().as_secs_f64(),
    )))
}

/// What a measured stretch with the viewers connected saw.
struct LoadRun {
    stats: Vec<Arc<ViewerStats>>,
    /// `/metrics` at its start and end.
    metrics: [String; 2],
    wall: f64,
    /// Server CPU seconds at its start and end.
    cpu: [f64; 2],
    rss_mb: f64,
}

/// Connects the viewers, warms up 3 s, counts for `args.seconds`, and
/// stops them.
fn measure_viewers(
    rt: &tokio::runtime::Runtime,
    server: &ServerProc,
    args: &LoadArgs,
) -> Result<LoadRun> {
    let pid = server.child.id();
    let url = twill_client::session_url(&server.addr, "demo", "load-viewer", "load");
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
    Ok(LoadRun {
        stats,
        metrics: [m0, m1],
        wall,
        cpu: [cpu0, cpu1],
        rss_mb,
    })
}

/// The figures a load run reports.
struct LoadFigures {
    wall: f64,
    realtime: bool,
    ticks: TickWindow,
    encode_ms: f64,
    mean_fps: f64,
    min_fps: f64,
    sent: f64,
    dropped: f64,
    cpu_percent: f64,
    rss_mb: f64,
    /// Bytes per particle per frame: keyframes, deltas, all.
    bpp: [f64; 3],
}

impl LoadFigures {
    fn of(run: &LoadRun) -> LoadFigures {
        let [m0, m1] = &run.metrics;
        let wall = run.wall;
        let per_client: Vec<f64> = run
            .stats
            .iter()
            .map(|s| s.frames.load(Ordering::Relaxed) as f64 / wall)
            .collect();
        let sum = |f: fn(&ViewerStats) -> &AtomicU64| {
            run.stats
                .iter()
                .map(|s| f(s).load(Ordering::Relaxed))
                .sum::<u64>() as f64
        };
        let delta = |name: &str| counter(m1, name) - counter(m0, name);
        LoadFigures {
            wall,
            realtime: counter(m1, "twill_tick_realtime") == 1.0,
            ticks: TickWindow::between(m0, m1, wall),
            encode_ms: 1e3
                * quantile(
                    &histogram(m0, "twill_frame_encode_seconds"),
                    &histogram(m1, "twill_frame_encode_seconds"),
                    0.5,
                ),
            mean_fps: per_client.iter().sum::<f64>() / per_client.len().max(1) as f64,
            min_fps: per_client.iter().copied().fold(f64::INFINITY, f64::min),
            sent: delta("twill_frames_sent_total"),
            dropped: delta("twill_frames_dropped_total"),
            cpu_percent: 100.0 * (run.cpu[1] - run.cpu[0]) / wall,
            rss_mb: run.rss_mb,
            bpp: [
                sum(|s| &s.key_bytes) / sum(|s| &s.key_particles).max(1.0),
                sum(|s| &s.delta_bytes) / sum(|s| &s.delta_particles).max(1.0),
                (sum(|s| &s.key_bytes) + sum(|s| &s.delta_bytes))
                    / (sum(|s| &s.key_particles) + sum(|s| &s.delta_particles)).max(1.0),
            ],
        }
    }

    /// One JSON object (`--json`).
    fn to_json(&self, args: &LoadArgs, baseline: Option<&TickWindow>) -> serde_json::Value {
        let ticks = &self.ticks;
        let mut report = serde_json::json!({
            "size": args.size,
            "tick_realtime": self.realtime,
            "clients": args.clients,
            "seconds": self.wall,
            "rate_hz": args.rate,
            "tick_rate_hz": ticks.rate_hz,
            "tick_duration_ms_p50": ticks.duration_ms[0],
            "tick_duration_ms_p99": ticks.duration_ms[1],
            "frame_encode_ms_p50": self.encode_ms,
            "tick_interval_ms_p50": ticks.interval_ms[0],
            "tick_interval_ms_p99": ticks.interval_ms[1],
            "frames_per_client_per_s_mean": self.mean_fps,
            "frames_per_client_per_s_min": self.min_fps,
            "frames_sent": self.sent,
            "frames_dropped": self.dropped,
            "server_cpu_percent": self.cpu_percent,
            "server_peak_rss_mb": self.rss_mb,
            "bytes_per_particle_key": self.bpp[0],
            "bytes_per_particle_delta": self.bpp[1],
            "bytes_per_particle_mean": self.bpp[2],
        });
        if let Some(b) = baseline {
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
        report
    }

    /// The table a person reads.
    fn print(&self, args: &LoadArgs, baseline: Option<&TickWindow>) {
        let ticks = &self.ticks;
        println!(
            "load: {}² fabric ({} particles), {} viewers at {} Hz, {:.1} s measured",
            args.size,
            2 * args.size * args.size,
            args.clients,
            args.rate,
            self.wall
        );
        let threads = if self.realtime {
            "SCHED_FIFO"
        } else {
            "normal priority"
        };
        println!("  tick threads          {threads}");
        println!("  ticks/s               {:.1} (nominal 60)", ticks.rate_hz);
        println!(
            "  tick duration  p50/p99 {:.2} / {:.2} ms",
            ticks.duration_ms[0], ticks.duration_ms[1]
        );
        println!(
            "  frame encode   p50     {:.2} ms (once per fabric per tick, shared by all viewers)",
            self.encode_ms
        );
        println!(
            "  tick interval  p50/p99 {:.2} / {:.2} ms (nominal 16.67; 0.5 ms histogram buckets)",
            ticks.interval_ms[0], ticks.interval_ms[1]
        );
        println!(
            "  frames/client/s       mean {:.1}, min {:.1}",
            self.mean_fps, self.min_fps
        );
        println!("  frames sent / dropped {} / {}", self.sent, self.dropped);
        println!(
            "  server CPU            {:.0}% of one core, peak RSS {:.0} MB",
            self.cpu_percent, self.rss_mb
        );
        println!(
            "  bytes/particle/frame  keyframes {:.2}, deltas {:.2}, all {:.2} (whole WebSocket payload)",
            self.bpp[0], self.bpp[1], self.bpp[2]
        );
        if let Some(b) = baseline {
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
}
