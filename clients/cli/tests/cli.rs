//! `twill-client`, the command-line client, run as a process: `watch`
//! against a `twill serve` started here, `load` with the server it starts
//! itself. Both need the `twill` binary next to this package's (`cargo
//! test --workspace` builds both).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command as Process, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use twill_client::{Client, cmd, session_url};

const BIN: &str = env!("CARGO_BIN_EXE_twill-client");

/// The `twill` server binary, built beside this one.
fn twill() -> Result<PathBuf> {
    let bin = PathBuf::from(BIN).with_file_name("twill");
    ensure!(
        bin.is_file(),
        "{} is not built (cargo test --workspace builds it)",
        bin.display()
    );
    Ok(bin)
}

/// `twill serve` on a free loopback port with a 16² demo fabric.
struct Server {
    child: Child,
    addr: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve() -> Result<Server> {
    let mut child = Process::new(twill()?)
        .args(["serve", "--addr", "127.0.0.1:0", "--demo-size", "16"])
        .args(["--editor-token", "ed", "--viewer-token", "vw"])
        .env("TWILL_LOG", "warn")
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .stdout(Stdio::piped())
        .spawn()?;
    let mut lines = BufReader::new(child.stdout.take().context("piped")?).lines();
    let first = lines.next().context("the server printed nothing")??;
    let addr = first
        .strip_prefix("twill listening on http://")
        .with_context(|| format!("unexpected first line {first:?}"))?
        .to_owned();
    std::thread::spawn(move || for _ in lines {});
    Ok(Server { child, addr })
}

/// `watch` joins, says who it is, prints a line a second with the frame
/// rate it asked for, and prints the events other clients cause.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watch_prints_frames_and_events() -> Result<()> {
    let server = serve()?;
    let watch = Process::new(BIN)
        .args(["watch", &session_url(&server.addr, "demo", "ed", "watcher")])
        .args(["--rate", "10", "--seconds", "3.5"])
        .stdout(Stdio::piped())
        .spawn()?;
    // Someone else edits while it watches: a pin.
    let mut c = Client::connect(&session_url(&server.addr, "demo", "ed", "pinner")).await?;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let fabric = c.welcome.fabrics[0].fabric_id;
    c.ok(cmd::pin(fabric, 3, 3, None)).await?;
    let out = tokio::task::spawn_blocking(move || watch.wait_with_output()).await??;
    let text = String::from_utf8(out.stdout)?;
    ensure!(out.status.success(), "watch failed:\n{text}");
    let first = text.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("joined session \"demo\" as client") && first.contains("(Editor)"),
        "{text}"
    );
    let rates: Vec<f64> = text
        .lines()
        .filter_map(|l| {
            l.split_once(": ")?
                .1
                .split_once(" frames/s")?
                .0
                .parse()
                .ok()
        })
        .collect();
    assert!(rates.len() >= 2, "a line a second:\n{text}");
    // 10 Hz asked, of a session ticking at 60 Hz.
    assert!(
        rates.iter().all(|&r| (4.0..=11.0).contains(&r)),
        "frame rates {rates:?}:\n{text}"
    );
    assert!(text.contains("event from pinner"), "{text}");
    assert!(text.contains("undecodable 0"), "{text}");
    Ok(())
}

/// `load` starts its own `twill serve`, connects viewers and prints one
/// JSON object of what it measured; the figures checked against what was
/// asked for, not against the tool's own arithmetic.
#[test]
fn load_reports_its_viewers_frames_as_json() -> Result<()> {
    let out = Process::new(BIN)
        .args(["load", "--size", "16", "--clients", "3", "--seconds", "2"])
        .args(["--rate", "20", "--baseline-seconds", "1", "--json"])
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()?;
    let text = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "load failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_str(text.trim()).context("one JSON object")?;
    assert_eq!(r["clients"], 3, "{r}");
    assert_eq!(r["size"], 16, "{r}");
    let num = |k: &str| r[k].as_f64().with_context(|| format!("no {k} in {r}"));
    // 20 Hz asked of a 60 Hz session; a busy machine may tick slower.
    let fps = num("frames_per_client_per_s_mean")?;
    assert!((8.0..=21.0).contains(&fps), "{fps} frames/s per viewer");
    assert!(num("frames_per_client_per_s_min")? <= fps);
    let seconds = num("seconds")?;
    assert!((1.9..10.0).contains(&seconds), "{seconds} s measured");
    // Every viewer got what it asked for over the measured seconds.
    let sent = num("frames_sent")?;
    let asked = 3.0 * 20.0 * seconds;
    assert!(
        (0.5 * asked..=1.05 * asked).contains(&sent),
        "{sent} frames sent, {asked} asked for"
    );
    // Whole messages per particle: a 16² pair fabric's 512 particles at
    // 3 coordinates × 2 bytes quantized (deflated, so less), plus the
    // frame's own fields (16 pins, the floor, the wind, stats: a few
    // hundred bytes, under 2 a particle). A figure per frame (~2.6 kB)
    // or per byte of payload only would fall outside.
    for k in ["bytes_per_particle_key", "bytes_per_particle_delta"] {
        let b = num(k)?;
        assert!(b > 0.5 && b <= 8.0, "{k} = {b}");
    }
    assert!(num("baseline_tick_rate_hz")? > 10.0, "{r}");
    Ok(())
}
