//! What one client can make the server hold or spend, end to end: the real
//! server in this process, real sockets. Each test is a way a client tried
//! to exhaust the server (issue 24) and the bound that now holds. Memory is
//! this process's resident set (the server runs in it); the tests run one
//! at a time so that one's memory and CPU do not land in another's figures.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use tokio::sync::Mutex;
use twill_client::{Command, cmd};
use twill_e2e::{config, editor, start, url, viewer};
use twill_proto::v1 as pb;

static SERIAL: Mutex<()> = Mutex::const_new(());

/// This process's resident memory, bytes.
fn rss() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: u64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse().ok())
        .unwrap_or(0);
    pages * 4096
}

fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
        .unwrap_or(0.0)
}

fn code(e: &pb::Error) -> pb::ErrorCode {
    pb::ErrorCode::try_from(e.code).unwrap_or(pb::ErrorCode::Unspecified)
}

const MIB: f64 = 1024.0 * 1024.0;

/// A viewer floods `Unsubscribe` with ids of fabrics that do not exist:
/// before, every id was kept (~920 MB in 10 s); now each is refused by
/// name and the server's memory stays flat.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsubscribe_flood_keeps_memory_bounded() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let server = start(config()).await?;
    let mut v = viewer(&server, "flood").await?;
    v.ok(cmd::subscribe_all(1.0)).await?;
    let before = rss();
    // 10 million ids in 200 messages of 200 kB: within the message size and
    // the default rate limit (burst 400).
    let mut sent = 0;
    for k in 0..200u32 {
        let ids: Vec<u32> = (0..50_000).map(|i| 1000 + k * 50_000 + i).collect();
        let seq = v
            .send(Command::Unsubscribe(pb::Unsubscribe { fabric_ids: ids }))
            .await?;
        if k % 20 == 19 || k == 199 {
            // Answers in order: wait for this one now and then.
            let _ = v.answer(seq).await?;
        }
        sent += 1;
    }
    let grown = rss().saturating_sub(before) as f64 / MIB;
    eprintln!("{sent} Unsubscribe of 50 000 ids each: resident memory grew {grown:.1} MiB");
    let e = v
        .request(Command::Unsubscribe(pb::Unsubscribe {
            fabric_ids: vec![999],
        }))
        .await?
        .err()
        .context("an unknown fabric id was accepted")?;
    ensure!(
        code(&e) == pb::ErrorCode::NotFound && e.field == "unsubscribe.fabric_ids",
        "{e:?}"
    );
    // 10 M ids kept would be ≥ 40 MiB even as a flat array (a set: ~400).
    ensure!(grown < 32.0, "memory grew {grown:.1} MiB");
    server.shutdown().await
}

/// A custom weave of `n`×`n` cells, a byte each.
fn big_weave(fabric: u32, n: u32, k: u32) -> Command {
    let warp_up: Vec<u8> = (0..n * n)
        .map(|i| ((i / n + i % n + k) % 2) as u8)
        .collect();
    Command::EditWeave(pb::EditWeave {
        fabric_id: fabric,
        edit: Some(pb::edit_weave::Edit::Weave(pb::Weave {
            kind: pb::WeaveKind::Custom as i32,
            custom: Some(pb::Draft {
                ends: n,
                picks: n,
                warp_up,
                ..Default::default()
            }),
            ..Default::default()
        })),
    })
}

/// A viewer that reads nothing while an editor makes large edits: each
/// edit's event (~512 kB) waits in the viewer's control queue. Before, the
/// queue was bounded by count only (8192 events: 4 GB); now by bytes
/// (`limits.control_queue_bytes`): the viewer is disconnected, its slot
/// freed, and the server's memory stays near the bound.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_viewer_is_disconnected_not_buffered() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let server = start(config()).await?;
    let fabric = server_fabric(&server).await?;
    // A viewer that connects and never reads again.
    let (stalled, _) = tokio_tungstenite::connect_async(url(&server, twill_e2e::VIEWER, "stalled"))
        .await
        .context("connecting the stalled viewer")?;
    let mut e = editor(&server, "weaver").await?;
    let clients_before = metric(&server.metrics(), "twill_clients");
    let before = rss();
    let mut peak = 0u64;
    // 400 edits of 256 kB, each acked before the next (the editor keeps
    // nothing): 400 events of ~512 kB (the command and the fabric's new
    // draft) for the stalled viewer, 200 MiB.
    for k in 0..400 {
        if let Err(err) = e.request(big_weave(fabric, 512, k)).await? {
            bail!("edit {k} refused: {err:?}");
        }
        if k % 8 == 7 {
            peak = peak.max(rss());
        }
    }
    let grown = peak.saturating_sub(before) as f64 / MIB;
    let m = server.metrics();
    eprintln!(
        "400 edits of 256 kB with a stalled viewer: peak resident growth {grown:.1} MiB; \
         clients too slow {}",
        metric(&m, "twill_clients_too_slow_total")
    );
    ensure!(
        metric(&m, "twill_clients_too_slow_total") >= 1.0,
        "the stalled viewer was never disconnected:\n{m}"
    );
    ensure!(
        metric(&m, "twill_clients") <= clients_before - 1.0,
        "its slot was not freed: {} clients, {clients_before} before",
        metric(&m, "twill_clients")
    );
    // The bound is 16 MiB of queue plus the socket's buffers and the
    // messages in flight; 200 MiB of events are not held.
    ensure!(grown < 64.0, "memory grew {grown:.1} MiB");
    drop(stalled);
    server.shutdown().await
}

/// The demo fabric's id, as the editor's Welcome lists it.
async fn server_fabric(server: &twill_server::serve::Running) -> Result<u32> {
    let c = editor(server, "probe").await?;
    let id = c
        .fabrics
        .keys()
        .next()
        .copied()
        .context("the demo has no fabric")?;
    c.close().await?;
    Ok(id)
}

/// A scribble of `n` points over a square of side `side` at the origin of
/// the XY plane, doubling back on itself as a hand's would.
fn scribble(n: usize, side: f32) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            let u = i as f32 / (n - 1) as f32;
            let x = side * (0.1 + 0.8 * u);
            let y = side * (0.5 + 0.4 * (u * 60.0).sin());
            [x, y, 0.0]
        })
        .collect()
}

/// Four 4096-point cuts over a 128² fabric, sent at once, while a watcher
/// counts frames. Before, each cut tested every link against every segment
/// (134 M tests, ~180 ms here; the four stalled the session ~0.7 s, a 512²
/// fabric seconds); now a grid finds each link's nearby segments, and a
/// cut past `limits.max_cut_work` is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_cuts_keep_the_watchers_frame_rate() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let server = start(config()).await?;
    let mut e = editor(&server, "cutter").await?;
    let n = 128u32;
    let spacing = 0.004;
    let side = n as f32 * spacing;
    // Hanging from its pinned top edge: weave point (s, t) rests near
    // (s·spacing, side − t·spacing, 0), inside the square the scribble covers.
    let ack = e
        .ok(Command::CreateFabric(pb::CreateFabric {
            name: "swatch".into(),
            warp_count: n,
            weft_count: n,
            preset: "cotton-plain".into(),
            spacing_m: spacing,
            placement: Some(pb::Placement {
                kind: pb::PlacementKind::Hanging as i32,
                origin: cmd::v3(0.0, side, 0.0),
                rotation: None,
            }),
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        }))
        .await?;
    let fabric = ack.outcome.context("no outcome")?.fabric_id;
    let mut w = viewer(&server, "watcher").await?;
    w.ok(Command::Subscribe(pb::Subscribe {
        fabric_ids: vec![fabric],
        ..Default::default()
    }))
    .await?;
    w.next_frame(fabric).await?;
    let stroke = scribble(4096, side);
    let watch = tokio::spawn(async move {
        let mut gaps = Vec::new();
        let mut last = Instant::now();
        let end = last + Duration::from_secs(4);
        while Instant::now() < end {
            if w.next_frame(fabric).await.is_err() {
                break;
            }
            let now = Instant::now();
            gaps.push(now - last);
            last = now;
        }
        gaps
    });
    tokio::time::sleep(Duration::from_millis(1000)).await;
    // Sent at once, so that all four land in one tick.
    let mut seqs = Vec::new();
    for _ in 0..4 {
        seqs.push(e.send(cmd::cut(fabric, &stroke)).await?);
    }
    let mut torn = 0;
    for seq in seqs {
        let ack = match e.answer(seq).await? {
            Ok(ack) => ack,
            Err(err) => bail!("a cut was refused: {err:?}"),
        };
        torn += ack
            .outcome
            .and_then(|o| o.torn)
            .map_or(0, |t| t.weft.len() + t.warp.len());
    }
    let gaps = watch.await?;
    let worst = gaps.iter().max().copied().unwrap_or_default();
    let mut sorted = gaps.clone();
    sorted.sort();
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or_default();
    eprintln!(
        "4 cuts of 4096 points tore {torn} links; {} frames in 4 s, median gap {:.0} ms, worst {:.0} ms",
        gaps.len(),
        median.as_secs_f64() * 1e3,
        worst.as_secs_f64() * 1e3
    );
    ensure!(torn > 0, "the scribble tore nothing: it missed the fabric");
    ensure!(gaps.len() > 20, "{} frames in 4 s", gaps.len());
    ensure!(
        worst < Duration::from_millis(400),
        "the watcher waited {:.0} ms for a frame",
        worst.as_secs_f64() * 1e3
    );
    // A stroke folded on itself thousands of times, corner to corner,
    // costs more than a cut may: refused whole, nothing torn.
    let zigzag: Vec<[f32; 3]> = (0..4096)
        .map(|i| {
            if i % 2 == 0 {
                [0.0, 0.0, 0.0]
            } else {
                [side, side, 0.0]
            }
        })
        .collect();
    let err = e
        .request(cmd::cut(fabric, &zigzag))
        .await?
        .err()
        .context("a cut past its budget was accepted")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded && err.field == "tear.cut.points",
        "{err:?}"
    );
    server.shutdown().await
}

/// Cuts are rate-limited by what they cost (every link of their fabric),
/// not only by count: a client cannot stall a session with 200 cuts a
/// second of a large fabric.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cuts_are_rate_limited_by_their_cost() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.cut_links_per_second = 100;
    let server = start(config).await?;
    let mut e = editor(&server, "cutter").await?;
    let fabric = e.fabrics.keys().next().copied().context("no demo fabric")?;
    // The demo's 16² fabric: 512 links a cut. Two seconds' budget (200)
    // lets one through, into debt (−312); the next finds it spent, for
    // three seconds.
    let stroke = [[-1.0, 1.45, 0.0], [1.0, 1.45, 0.0]];
    e.ok(cmd::cut(fabric, &stroke)).await?;
    let err = e
        .request(cmd::cut(fabric, &stroke))
        .await?
        .err()
        .context("a second cut")?;
    ensure!(
        code(&err) == pb::ErrorCode::RateLimited
            && err.message.contains("limits.cut_links_per_second"),
        "{err:?}"
    );
    // Other commands are not held back.
    e.ok(Command::Pause(pb::Pause {})).await?;
    server.shutdown().await
}

/// Sockets that upgrade and then say nothing (not even a pong) fill a
/// session's slots; the idle timeout frees them, a new client joins, and
/// a client that reads (answering pings) stays.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sockets_are_dropped_and_a_new_client_joins() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.max_clients_per_session = 4;
    config.limits.idle_timeout_s = 1.0;
    let server = start(config).await?;
    // A live client that keeps reading: it answers the server's pings.
    let mut live = viewer(&server, "live").await?;
    // Raw sockets: a WebSocket client library would answer pings.
    let mut idle = Vec::new();
    for i in 0..3 {
        idle.push(raw_upgrade(server.addr, &format!("idle{i}"))?);
    }
    match tokio_tungstenite::connect_async(url(&server, twill_e2e::VIEWER, "late")).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) if r.status() == 503 => {}
        other => bail!("a fifth client was not refused as the session is full: {other:?}"),
    }
    // The live one reads through three idle timeouts.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(3) {
        live.next_within(Duration::from_millis(200)).await?;
    }
    let late = viewer(&server, "late")
        .await
        .context("no room after the idle timeout")?;
    ensure!(
        metric(&server.metrics(), "twill_clients_idle_total") == 3.0,
        "{}",
        server.metrics()
    );
    // The idle ones were told why, in a close frame, then closed.
    let mut told = 0;
    for mut s in idle {
        let mut bytes = Vec::new();
        s.set_read_timeout(Some(Duration::from_secs(2)))?;
        let _ = s.read_to_end(&mut bytes);
        let text = String::from_utf8_lossy(&bytes);
        told += usize::from(text.contains("idle: no message or pong"));
    }
    ensure!(told == 3, "{told} of 3 idle sockets got a close frame");
    live.ok(cmd::subscribe_all(1.0)).await?;
    late.close().await?;
    server.shutdown().await
}

/// A WebSocket upgrade by hand to the demo session as a viewer: the
/// socket, past the handshake, that never reads or answers.
fn raw_upgrade(addr: std::net::SocketAddr, name: &str) -> Result<std::net::TcpStream> {
    let mut s = std::net::TcpStream::connect(addr)?;
    write!(
        s,
        "GET /v1/sessions/demo/ws?token={}&name={name} HTTP/1.1\r\nHost: {addr}\r\n\
         Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n",
        twill_e2e::VIEWER
    )?;
    let mut head = [0u8; 12];
    s.read_exact(&mut head)?;
    ensure!(
        head.starts_with(b"HTTP/1.1 101"),
        "{}",
        String::from_utf8_lossy(&head)
    );
    Ok(s)
}

/// Half-sent requests are closed after the header timeout; past the
/// connection cap new connections are closed at once; once the slow ones
/// go, the server answers again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_headers_are_closed_and_connections_capped() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.header_read_timeout_s = 0.5;
    config.limits.max_connections = 8;
    let server = start(config).await?;
    let addr = server.addr;
    let outcome = tokio::task::spawn_blocking(move || -> Result<()> {
        let mut slow = Vec::new();
        for _ in 0..8 {
            let mut s = std::net::TcpStream::connect(addr)?;
            s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")?;
            slow.push(s);
        }
        std::thread::sleep(Duration::from_millis(100));
        // The ninth: over the cap, closed without an answer.
        let mut over = std::net::TcpStream::connect(addr)?;
        over.set_read_timeout(Some(Duration::from_secs(2)))?;
        let _ = over.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n");
        let mut buf = [0u8; 256];
        let n = over.read(&mut buf).unwrap_or(0);
        ensure!(
            !String::from_utf8_lossy(&buf[..n]).contains("200 OK"),
            "a connection over the cap was served"
        );
        // The slow ones are closed by the header timeout.
        let t0 = Instant::now();
        for s in &mut slow {
            s.set_read_timeout(Some(Duration::from_secs(3)))?;
            // To the end: the server may answer 408 first, then closes.
            match s.read_to_end(&mut Vec::new()) {
                Ok(_) => {}
                Err(e) => bail!(
                    "a slow request was still open after {:?}: {e}",
                    t0.elapsed()
                ),
            }
        }
        ensure!(
            t0.elapsed() < Duration::from_secs(2),
            "closed after {:?}",
            t0.elapsed()
        );
        drop(slow);
        std::thread::sleep(Duration::from_millis(100));
        let mut ok = std::net::TcpStream::connect(addr)?;
        ok.set_read_timeout(Some(Duration::from_secs(3)))?;
        ok.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")?;
        let mut text = String::new();
        ok.read_to_string(&mut text)?;
        ensure!(text.contains("200 OK"), "{text}");
        Ok(())
    })
    .await?;
    outcome?;
    server.shutdown().await
}

/// The rate limit belongs to the session, role and address, not the
/// connection: reconnecting does not refill it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reconnecting_does_not_refill_the_rate_limit() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.commands_per_second = 2;
    config.limits.command_burst = 10;
    let server = start(config).await?;
    let mut refused = 0;
    let mut acked = 0;
    for round in 0..10 {
        let mut e = editor(&server, &format!("round{round}")).await?;
        for _ in 0..10 {
            match e.request(Command::Pause(pb::Pause {})).await? {
                Ok(_) => acked += 1,
                Err(err) if code(&err) == pb::ErrorCode::RateLimited => refused += 1,
                Err(err) => bail!("{err:?}"),
            }
        }
        e.close().await?;
    }
    eprintln!("100 commands over 10 connections: {acked} acked, {refused} rate limited");
    // The address's bucket holds four clients' worth: a burst of 40 and
    // 8/s over the second or two this takes, ~50; were it refilled by
    // each reconnect, all 100 would pass (each connection's own burst).
    ensure!(
        acked <= 64,
        "{acked} acked: reconnecting refilled the bucket"
    );
    ensure!(refused >= 36, "{refused} refused");
    server.shutdown().await
}

/// Counts per session and per fabric, each refused by name at its limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pins_colliders_fabrics_and_drafts_have_limits() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.max_fabrics_per_session = 2;
    config.limits.max_pins_per_fabric = 3;
    config.limits.max_colliders_per_session = 2;
    config.limits.max_draft_cells = 64 * 64;
    let server = start(config).await?;
    let mut e = editor(&server, "limits").await?;
    let small = |name: &str| {
        Command::CreateFabric(pb::CreateFabric {
            name: name.into(),
            warp_count: 8,
            weft_count: 8,
            preset: "cotton-plain".into(),
            spacing_m: 0.01,
            ..Default::default()
        })
    };
    // The demo fabric is one; a second fits, a third does not.
    let second = e
        .ok(small("second"))
        .await?
        .outcome
        .context("outcome")?
        .fabric_id;
    let err = e
        .request(small("third"))
        .await?
        .err()
        .context("a third fabric")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded
            && err.message.contains("limits.max_fabrics_per_session"),
        "{err:?}"
    );
    for s in 0..3 {
        e.ok(cmd::pin(second, s, 7, None)).await?;
    }
    let err = e
        .request(cmd::pin(second, 3, 7, None))
        .await?
        .err()
        .context("a fourth pin")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded
            && err.message.contains("limits.max_pins_per_fabric"),
        "{err:?}"
    );
    let sphere = || {
        Command::AddCollider(pb::AddCollider {
            collider: Some(pb::Collider {
                shape: Some(pb::collider::Shape::Sphere(pb::Sphere {
                    center: cmd::v3(0.0, -5.0, 0.0),
                    radius: 0.1,
                })),
                ..Default::default()
            }),
        })
    };
    // The demo's floor is one.
    ensure!(e.welcome.colliders.len() == 1, "{:?}", e.welcome.colliders);
    e.ok(sphere()).await?;
    let err = e
        .request(sphere())
        .await?
        .err()
        .context("a third collider")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded
            && err.message.contains("limits.max_colliders_per_session"),
        "{err:?}"
    );
    e.ok(big_weave(second, 64, 0)).await?;
    let err = e
        .request(big_weave(second, 65, 0))
        .await?
        .err()
        .context("a 65² repeat")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded
            && err.message.contains("limits.max_draft_cells"),
        "{err:?}"
    );
    server.shutdown().await
}

/// A viewer's 1 MiB WIF is refused for the viewer's role before it is
/// parsed (garbage that would not parse gets PermissionDenied, not a
/// parse error), and the health check answers meanwhile.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewers_wif_is_refused_before_parsing() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let server = start(config()).await?;
    let mut v = viewer(&server, "guest").await?;
    let junk = "[WIF]\n".to_owned() + &"x=".repeat(500_000);
    let fabric = v.fabrics.keys().next().copied().unwrap_or(1);
    let edit = || {
        Command::EditWeave(pb::EditWeave {
            fabric_id: fabric,
            edit: Some(pb::edit_weave::Edit::Weave(pb::Weave {
                kind: pb::WeaveKind::Wif as i32,
                wif: junk.clone(),
                ..Default::default()
            })),
        })
    };
    for _ in 0..20 {
        let err = v
            .request(edit())
            .await?
            .err()
            .context("a viewer's edit was accepted")?;
        ensure!(code(&err) == pb::ErrorCode::PermissionDenied, "{err:?}");
    }
    // An editor's copy of the same junk is parsed, off the runtime, and
    // refused for what it is.
    let mut e = editor(&server, "weaver").await?;
    let err = e
        .request(edit())
        .await?
        .err()
        .context("junk WIF accepted")?;
    ensure!(code(&err) == pb::ErrorCode::InvalidArgument, "{err:?}");
    server.shutdown().await
}

/// Many large commands at once: past `limits.inbox_bytes` waiting for
/// the tick, a command is refused as busy rather than queued.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_inbox_refuses_as_busy() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.max_message_bytes = 64 << 10;
    config.limits.inbox_bytes = 64 << 10;
    config.limits.control_queue_bytes = 128 << 10;
    let server = start(config).await?;
    let mut e = editor(&server, "busy").await?;
    let unpin = || {
        Command::Unpin(pb::Unpin {
            fabric_id: 1,
            pin_ids: (1_000_000..1_012_000).collect(),
        })
    };
    let mut seqs = Vec::new();
    for _ in 0..40 {
        seqs.push(e.send(unpin()).await?);
    }
    let mut busy = 0;
    for seq in seqs {
        match e.answer(seq).await? {
            Err(err)
                if code(&err) == pb::ErrorCode::RateLimited && err.message.contains("busy") =>
            {
                busy += 1
            }
            Err(err) if code(&err) == pb::ErrorCode::NotFound => {}
            other => bail!("{other:?}"),
        }
    }
    eprintln!("40 commands of ~50 kB sent at once: {busy} refused as busy");
    ensure!(busy >= 1, "nothing was refused as busy");
    ensure!(busy < 40, "everything was refused");
    // The session goes on.
    e.ok(Command::Pause(pb::Pause {})).await?;
    server.shutdown().await
}

/// The server-wide particle limit holds across sessions' fabrics: past it
/// a fabric is refused, naming the limit, and removing one makes room.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_servers_particle_limit_holds() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    // The demo's 16² pair fabric is 512 particles; room for one 20² more.
    config.limits.max_particles_per_server = 512 + 2 * 20 * 20;
    let server = start(config).await?;
    let mut e = editor(&server, "big").await?;
    let fabric = |n: u32| {
        Command::CreateFabric(pb::CreateFabric {
            warp_count: n,
            weft_count: n,
            preset: "cotton-plain".into(),
            ..Default::default()
        })
    };
    let first = e
        .ok(fabric(20))
        .await?
        .outcome
        .context("outcome")?
        .fabric_id;
    let err = e
        .request(fabric(4))
        .await?
        .err()
        .context("a fabric past the server limit")?;
    ensure!(
        code(&err) == pb::ErrorCode::LimitExceeded && err.message.contains("server limit of 1312"),
        "{err:?}"
    );
    e.ok(Command::RemoveFabric(pb::RemoveFabric { fabric_id: first }))
        .await?;
    e.ok(fabric(20))
        .await
        .context("the removed fabric's particles did not come back")?;
    server.shutdown().await
}

/// A client that keeps sending what is refused is disconnected after
/// `limits.max_refusals_in_a_row`, told why; one accepted command between
/// resets the count.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusals_in_a_row_end_the_connection() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let mut config = config();
    config.limits.max_refusals_in_a_row = 5;
    let server = start(config).await?;
    let mut e = editor(&server, "noisy").await?;
    for _ in 0..4 {
        e.send_raw(vec![0xff, 0xff, 0xff]).await?;
    }
    e.ok(Command::Pause(pb::Pause {}))
        .await
        .context("the count did not reset")?;
    for _ in 0..6 {
        e.send_raw(vec![0xff, 0xff, 0xff]).await?;
    }
    let (code, reason) = e.closed().await?;
    ensure!(
        code == 1008 && reason.contains("5 refused messages in a row"),
        "{code} {reason}"
    );
    server.shutdown().await
}

/// `Subscribe.rate_hz` thins the frames: at 10 Hz a 60 Hz session sends a
/// sixth of them, each six ticks apart.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscription_rate_sends_fewer_frames() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let server = start(config()).await?;
    let mut v = viewer(&server, "slow").await?;
    let fabric = v.fabrics.keys().next().copied().context("no demo fabric")?;
    v.ok(cmd::subscribe_all(10.0)).await?;
    let first = v.next_frame(fabric).await?;
    let mut ticks = vec![first];
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        ticks.push(v.next_frame(fabric).await?);
    }
    let gaps: Vec<u64> = ticks.windows(2).map(|w| w[1] - w[0]).collect();
    eprintln!(
        "at 10 Hz: {} frames in 2 s, tick gaps {gaps:?}",
        ticks.len() - 1
    );
    ensure!(gaps.iter().all(|&g| g == 6), "{gaps:?}");
    ensure!(
        (18..=22).contains(&(ticks.len() - 1)),
        "{} frames in 2 s",
        ticks.len() - 1
    );
    server.shutdown().await
}
