//! Saved sessions, through the real binary: an edit that was acked survives
//! `kill -9`, and SIGTERM drains (saves, then closes clients with a reason).

mod support;

use support::*;

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{Context, Result};
use twill_client::{Body, Client, Command as Cmd, cmd, session_url};
use twill_proto::v1 as pb;

/// `twill serve` of the demo (16², tokens `ed` and `vi`) with `config`.
fn twill(state: &Path, config: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_twill"));
    c.args(["serve", "--addr", "127.0.0.1:0", "--demo-size", "16"])
        .args(["--editor-token", "ed", "--viewer-token", "vi"])
        .arg("--config")
        .arg(config)
        .arg("--state-dir")
        .arg(state)
        .env("TWILL_LOG", "error");
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_edits_survive_kill_9() -> Result<()> {
    let dir = state_dir("kill");
    let mut s = serve(&dir)?;
    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "a")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let wind = pb::Wind {
        velocity: cmd::v3(-0.5, 0.0, 0.8),
        ..Default::default()
    };
    c.ok(Cmd::SetWind(pb::SetWind { wind: Some(wind) })).await?;
    let pin = c
        .ok(cmd::pin(demo, 3, 15, cmd::v3(0.02, 1.45, 0.03)))
        .await?;
    let sphere = pb::Collider {
        shape: Some(pb::collider::Shape::Sphere(pb::Sphere {
            center: cmd::v3(0.0, 1.2, 0.1),
            radius: 0.05,
        })),
        thickness_m: 0.0,
        friction: 0.3,
    };
    c.ok(Cmd::AddCollider(pb::AddCollider {
        collider: Some(sphere.clone()),
    }))
    .await?;
    let y = 1.4875;
    let stroke = pb::Cut {
        points: vec![
            pb::Vec3 { x: -0.1, y, z: 0.0 },
            pb::Vec3 { x: 0.1, y, z: 0.0 },
        ],
        direction: cmd::v3(0.0, 0.0, 1.0),
    };
    let cut = c
        .ok(Cmd::Tear(pb::Tear {
            fabric_id: demo,
            how: Some(pb::tear::How::Cut(stroke)),
        }))
        .await?;
    let mut torn = cut.outcome.unwrap().torn.unwrap().warp;
    torn.sort();
    assert!(!torn.is_empty());
    // Acked: now the process dies without a chance to save.
    s.child.kill()?;
    s.child.wait()?;

    let mut s2 = serve(&dir)?;
    let c2 = Client::connect(&session_url(&s2.addr, "demo", "ed", "b")).await?;
    let w = &c2.welcome;
    assert!(
        w.tick >= cut.tick - 1,
        "restored at tick {} (the cut was acked for {})",
        w.tick,
        cut.tick
    );
    assert_eq!(w.wind, Some(wind));
    // The demo's floor, then ours.
    assert_eq!(w.colliders.len(), 2);
    assert_eq!(w.colliders[1].collider, Some(sphere));
    let f = w
        .fabrics
        .iter()
        .find(|f| f.fabric_id == demo)
        .context("the demo fabric")?;
    let p = f
        .pins
        .iter()
        .find(|p| p.pin_id == pin.outcome.as_ref().unwrap().pin_ids[0])
        .context("the pin")?;
    assert_eq!((p.s, p.t, p.target), (3, 15, cmd::v3(0.02, 1.45, 0.03)));
    let mut got = f.torn.clone().unwrap().warp;
    got.sort();
    // Strain may have torn more since; every link the cut tore is still torn.
    assert!(
        torn.iter().all(|l| got.contains(l)),
        "cut {torn:?}, restored {got:?}"
    );
    s2.child.kill()?;
    s2.child.wait()?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_saves_the_session_and_closes_clients_with_a_reason() -> Result<()> {
    let dir = state_dir("term");
    let mut s = serve(&dir)?;
    let mut c = Client::connect(&session_url(&s.addr, "demo", "vi", "watcher")).await?;
    c.ok(cmd::subscribe_all(10.0)).await?;
    let t0 = c.next_frame(c.welcome.fabrics[0].fabric_id).await?;
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(
        Command::new("kill")
            .args(["-TERM", &s.child.id().to_string()])
            .status()?
            .success()
    );
    let mut closing = None;
    let err = loop {
        match c.next().await {
            Ok(m) => {
                if let Some(Body::Closing(r)) = m.body {
                    closing = Some(r.reason);
                }
            }
            Err(e) => break format!("{e:#}"),
        }
    };
    assert_eq!(closing.as_deref(), Some("server shutting down"));
    assert!(err.contains("Away"), "closed with 1001: {err}");
    assert!(s.child.wait()?.success(), "exit 0");
    assert!(dir.join("demo/snapshot.bin").is_file());
    assert_eq!(
        std::fs::metadata(dir.join("demo/journal.bin"))?.len(),
        0,
        "the final snapshot holds everything"
    );

    // The restart continues from where it stopped.
    let mut s2 = serve(&dir)?;
    let c2 = Client::connect(&session_url(&s2.addr, "demo", "vi", "again")).await?;
    assert!(
        c2.welcome.tick > t0,
        "restored at tick {} after frame {t0}",
        c2.welcome.tick
    );
    assert_eq!(c2.welcome.fabrics.len(), 1);
    s2.child.kill()?;
    s2.child.wait()?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn post_session(addr: &str, admin: &str, body: &str) -> Result<(u16, String)> {
    http(
        addr,
        &format!(
            "POST /v1/sessions HTTP/1.0\r\nHost: {addr}\r\nAuthorization: Bearer {admin}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        ),
    )
}

/// An instance that leaves (SIGTERM) hands its sessions to another: the
/// second instance, sharing the state directory, restores a session on its
/// first connection.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_created_session_moves_to_another_instance() -> Result<()> {
    let dir = state_dir("move");
    let mut a = serve_with(&dir, &["--no-demo", "--admin-token", "adm"])?;
    assert_eq!(
        post_session(&a.addr, "wrong", r#"{"name":"atelier"}"#)?.0,
        401
    );
    assert_eq!(post_session(&a.addr, "adm", r#"{"name":"../etc"}"#)?.0, 400);
    let (status, body) = post_session(
        &a.addr,
        "adm",
        r#"{"name":"atelier","editor_token":"ed-a"}"#,
    )?;
    assert_eq!(status, 201, "{body}");
    assert!(body.contains("\"editor_token\":\"ed-a\""), "{body}");
    assert_eq!(
        post_session(&a.addr, "adm", r#"{"name":"atelier"}"#)?.0,
        409
    );

    let mut c = Client::connect(&session_url(&a.addr, "atelier", "ed-a", "designer")).await?;
    assert!(c.welcome.fabrics.is_empty());
    let made = c
        .ok(Cmd::CreateFabric(pb::CreateFabric {
            warp_count: 12,
            weft_count: 10,
            preset: "denim-twill".into(),
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        }))
        .await?;
    let id = made.outcome.unwrap().fabric_id;
    c.ok(cmd::pin(id, 5, 9, None)).await?;
    assert!(
        Command::new("kill")
            .args(["-TERM", &a.child.id().to_string()])
            .status()?
            .success()
    );
    assert!(a.child.wait()?.success());

    let mut b = serve_with(&dir, &["--no-demo"])?;
    assert_eq!(
        sessions_of(&b.addr)?,
        "[]",
        "nothing runs until a client asks"
    );
    let c2 = Client::connect(&session_url(&b.addr, "atelier", "ed-a", "designer")).await?;
    let f = c2
        .welcome
        .fabrics
        .iter()
        .find(|f| f.fabric_id == id)
        .context("the fabric moved")?;
    assert_eq!(
        (f.warp_count, f.weft_count, f.preset.as_str()),
        (12, 10, "denim-twill")
    );
    assert_eq!(f.pins.len(), 13, "the top edge and the extra pin");
    b.child.kill()?;
    b.child.wait()?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

// The journal's crash cases, each through the real process. Each failed on
// the build before the journal was framed, checksummed and synced.

/// A config file for `--config`: snapshots only when this test says so.
fn config_file(dir: &Path, snapshot_interval_s: f32) -> Result<std::path::PathBuf> {
    std::fs::create_dir_all(dir)?;
    let path = dir.with_extension("toml");
    std::fs::write(
        &path,
        format!("snapshot_interval_s = {snapshot_interval_s}\n"),
    )?;
    Ok(path)
}

fn serve_configured(state: &Path, config: &Path) -> Result<Server> {
    spawn(&mut twill(state, config))
}

/// Pins at `(s, 15)` for each `s`, each acked; their ids.
async fn pin_row(c: &mut Client, fabric: u32, ss: std::ops::Range<u32>) -> Result<Vec<u32>> {
    let mut ids = Vec::new();
    for s in ss {
        let ack = c.ok(cmd::pin(fabric, s, 15, None)).await?;
        ids.extend(ack.outcome.context("pin outcome")?.pin_ids);
    }
    Ok(ids)
}

/// The demo fabric's pins as a restarted server has them.
async fn pins_after_restart(addr: &str) -> Result<Vec<(u32, u32, u32)>> {
    let c = Client::connect(&session_url(addr, "demo", "ed", "check")).await?;
    let f = &c.welcome.fabrics[0];
    Ok(f.pins.iter().map(|p| (p.pin_id, p.s, p.t)).collect())
}

/// Regression: the restart kept a torn record at the journal's end and
/// appended behind it; the next crash lost every edit acked in between
/// (20 of 20).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_torn_tail_then_more_edits_then_another_crash_loses_nothing() -> Result<()> {
    let dir = state_dir("torn");
    let config = config_file(&dir, 3600.0)?;
    let s = serve_configured(&dir, &config)?;
    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "a")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let first = pin_row(&mut c, demo, 0..5).await?;
    kill(s)?;
    // The crash cut a record short: its length says 60, 7 bytes made it.
    let journal = dir.join("demo/journal.bin");
    let mut f = std::fs::OpenOptions::new().append(true).open(&journal)?;
    std::io::Write::write_all(&mut f, &[60, 0, 0, 0, 9, 9, 9, 9, 1, 2, 3])?;
    drop(f);

    let s = serve_configured(&dir, &config)?;
    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "b")).await?;
    let second = pin_row(&mut c, demo, 5..10).await?;
    kill(s)?;

    let s = serve_configured(&dir, &config)?;
    let pins = pins_after_restart(&s.addr).await?;
    for id in first.iter().chain(&second) {
        assert!(
            pins.iter().any(|p| p.0 == *id),
            "acked pin {id} lost; restored {pins:?}"
        );
    }
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Regression: with the disk full, edits were acked although the journal
/// write failed, and the partial record hid every later one (10 of 10
/// lost). The file-size limit (RLIMIT_FSIZE) stands in for a full disk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_edits_and_loses_none_it_acked() -> Result<()> {
    use std::os::unix::process::CommandExt;
    let dir = state_dir("full");
    let config = config_file(&dir, 3600.0)?;
    // A first start writes the demo's snapshot and setup records.
    let s = serve_configured(&dir, &config)?;
    let c = Client::connect(&session_url(&s.addr, "demo", "ed", "a")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    drop(c);
    kill(s)?;
    let journal = std::fs::metadata(dir.join("demo/journal.bin"))?.len();
    let snapshot = std::fs::metadata(dir.join("demo/snapshot.bin"))?.len();
    // Room for the files as they are and about twenty pin records more.
    let limit = journal.max(snapshot) + 1500;

    let mut command = twill(&dir, &config);
    // Each refused edit logs an error: expected here.
    command.stderr(Stdio::null());
    // SAFETY: setrlimit is async-signal-safe; the closure allocates nothing.
    unsafe {
        command.pre_exec(move || {
            let rl = libc::rlimit {
                rlim_cur: limit as libc::rlim_t,
                rlim_max: limit as libc::rlim_t,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &rl) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let s = spawn(&mut command)?;

    let mut c = Client::connect(&session_url(&s.addr, "demo", "ed", "b")).await?;
    let (mut acked, mut refused) = (Vec::new(), 0);
    for i in 0..80u32 {
        match c
            .request(cmd::pin(demo, i % 16, 14 - (i / 16), None))
            .await?
        {
            Ok(ack) => acked.extend(ack.outcome.context("pin outcome")?.pin_ids),
            Err(e) => {
                assert_eq!(e.code, pb::ErrorCode::Internal as i32, "{e:?}");
                assert!(e.message.contains("could not be saved"), "{}", e.message);
                refused += 1;
            }
        }
    }
    assert!(
        !acked.is_empty() && refused > 0,
        "the limit must fill: {} acked, {refused} refused",
        acked.len()
    );
    // Refused edits did not happen: the live session has only the acked pins.
    let live = pins_after_restart(&s.addr).await?;
    let live_ids: Vec<u32> = live.iter().map(|p| p.0).collect();
    assert!(acked.iter().all(|id| live_ids.contains(id)));
    assert_eq!(
        live.len(),
        16 + acked.len(),
        "the demo's edge pins and the acked ones"
    );
    kill(s)?;

    let s = serve_configured(&dir, &config)?;
    let restored = pins_after_restart(&s.addr).await?;
    assert_eq!(restored, live, "every acked pin, and nothing refused");
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Regression: a crash between the snapshot's rename and the journal's
/// truncation replayed the journal on a snapshot that already held it
/// (fabrics, colliders and pins doubled). `TWILL_FAULT` aborts the process
/// at exactly that point of its second snapshot (the first is the empty
/// session's, at start).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_crash_between_snapshot_and_journal_cut_doubles_nothing() -> Result<()> {
    let dir = state_dir("gen");
    let config = config_file(&dir, 1.0)?;
    let mut command = twill(&dir, &config);
    command
        .env("TWILL_FAULT", "snapshot-renamed:2")
        .stderr(Stdio::null());
    let Server { mut child, addr } = spawn(&mut command)?;
    let mut c = Client::connect(&session_url(&addr, "demo", "ed", "a")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let pins = pin_row(&mut c, demo, 0..3).await?;
    c.ok(Cmd::AddCollider(pb::AddCollider {
        collider: Some(pb::Collider {
            shape: Some(pb::collider::Shape::Sphere(pb::Sphere {
                center: cmd::v3(0.0, 1.2, 0.1),
                radius: 0.05,
            })),
            thickness_m: 0.0,
            friction: 0.3,
        }),
    }))
    .await?;
    // The snapshot within a second aborts the process after its rename.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            anyhow::bail!("no snapshot aborted the process within 30 s");
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    };
    assert!(!status.success(), "the fault point aborted it: {status:?}");

    let s = serve_configured(&dir, &config)?;
    let c = Client::connect(&session_url(&s.addr, "demo", "ed", "check")).await?;
    let w = &c.welcome;
    assert_eq!(w.fabrics.len(), 1, "the demo fabric once");
    assert_eq!(w.colliders.len(), 2, "the floor and ours, once each");
    let restored: Vec<u32> = w.fabrics[0].pins.iter().map(|p| p.pin_id).collect();
    assert_eq!(restored.len(), 16 + pins.len(), "{restored:?}");
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Regression: a corrupt snapshot of the demo session stopped the whole
/// server from starting.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_snapshot_is_set_aside_and_the_server_starts() -> Result<()> {
    let dir = state_dir("corrupt");
    let s = serve(&dir)?;
    kill(s)?;
    let path = dir.join("demo/snapshot.bin");
    let mut raw = std::fs::read(&path)?;
    for b in raw.iter_mut().take(64) {
        *b ^= 0x5a;
    }
    std::fs::write(&path, &raw)?;
    let s = serve(&dir)?;
    let c = Client::connect(&session_url(&s.addr, "demo", "ed", "a")).await?;
    assert_eq!(c.welcome.fabrics.len(), 1, "a fresh demo session");
    let aside: Vec<_> = std::fs::read_dir(dir.join("demo"))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("snapshot.bin.corrupt-"))
        .collect();
    assert_eq!(aside.len(), 1, "the corrupt snapshot is kept aside");
    assert_eq!(std::fs::read(dir.join("demo").join(&aside[0]))?, raw);
    let (code, metrics) = http(
        &s.addr,
        "GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
    )?;
    assert_eq!(code, 200);
    assert!(
        metrics.contains("twill_state_quarantined_total 2"),
        "the snapshot and its journal counted"
    );
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The sessions an instance runs (`GET /v1/sessions`).
fn sessions_of(addr: &str) -> Result<String> {
    let (_, list) = http(
        addr,
        &format!("GET /v1/sessions HTTP/1.0\r\nHost: {addr}\r\n\r\n"),
    )?;
    Ok(list.trim().to_owned())
}

/// Starts an instance with an admin token and creates session `atelier`
/// (editor token `ed-a`) on it.
fn instance_with_atelier(dir: &Path) -> Result<Server> {
    let a = serve_with(dir, &["--no-demo", "--admin-token", "adm"])?;
    let (status, body) = post_session(
        &a.addr,
        "adm",
        r#"{"name":"atelier","editor_token":"ed-a"}"#,
    )?;
    anyhow::ensure!(status == 201, "{status}: {body}");
    Ok(a)
}

/// Regression: two instances sharing a state directory both wrote a
/// session, and one's acked edits vanished (30 of 30).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_instances_on_one_directory_do_not_both_run_a_session() -> Result<()> {
    let dir = state_dir("owners");
    let a = instance_with_atelier(&dir)?;
    let mut c = Client::connect(&session_url(&a.addr, "atelier", "ed-a", "designer")).await?;
    let made = c
        .ok(Cmd::CreateFabric(pb::CreateFabric {
            warp_count: 16,
            weft_count: 16,
            pin_edge: pb::Edge::Top as i32,
            ..Default::default()
        }))
        .await?;
    let id = made.outcome.context("outcome")?.fabric_id;
    let mut pins = pin_row(&mut c, id, 0..3).await?;

    let b = serve_with(&dir, &["--no-demo"])?;
    let refused = match Client::connect(&session_url(&b.addr, "atelier", "ed-a", "intruder")).await
    {
        Ok(_) => anyhow::bail!("the second instance ran a session the first owns"),
        Err(e) => format!("{e:#}"),
    };
    assert!(refused.contains("409"), "{refused}");
    assert_eq!(sessions_of(&b.addr)?, "[]");
    // The owner goes on; then it dies, and the other may take over.
    pins.extend(pin_row(&mut c, id, 3..6).await?);
    kill(a)?;
    let c2 = Client::connect(&session_url(&b.addr, "atelier", "ed-a", "designer")).await?;
    let f = c2
        .welcome
        .fabrics
        .iter()
        .find(|f| f.fabric_id == id)
        .context("the fabric moved")?;
    for pin in &pins {
        assert!(
            f.pins.iter().any(|p| p.pin_id == *pin),
            "acked pin {pin} lost in the move"
        );
    }
    let lock = std::fs::read_to_string(dir.join("atelier/owner.lock"))?;
    assert!(lock.contains("epoch 2"), "the second owner: {lock}");
    kill(b)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Regression: a WebSocket upgrade without any token made an instance
/// restore (and run) a saved session before the token was checked.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upgrade_without_the_token_restores_nothing() -> Result<()> {
    let dir = state_dir("tokenless");
    let mut a = instance_with_atelier(&dir)?;
    assert!(
        Command::new("kill")
            .args(["-TERM", &a.child.id().to_string()])
            .status()?
            .success()
    );
    a.child.wait()?;
    let b = serve_with(&dir, &["--no-demo"])?;
    for token in ["", "wrong"] {
        let refused = match Client::connect(&session_url(&b.addr, "atelier", token, "x")).await {
            Ok(_) => anyhow::bail!("joined with token {token:?}"),
            Err(e) => format!("{e:#}"),
        };
        assert!(refused.contains("401"), "{refused}");
        assert_eq!(
            sessions_of(&b.addr)?,
            "[]",
            "nothing restored for {token:?}"
        );
    }
    let c = Client::connect(&session_url(&b.addr, "atelier", "ed-a", "designer")).await?;
    assert_eq!(c.welcome.session, "atelier");
    assert!(sessions_of(&b.addr)?.contains("atelier"));
    kill(b)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A panic applying a command (a bug, injected by `TWILL_FAULT`) stops
/// that session alone: the sender hears its command failed, every client
/// gets `Closing` with the reason, and the next connection restores the
/// session from its journal without the failed command (marked refused),
/// its particle budget counted once. Before, the session thread died and
/// left a session that accepted upgrades and never answered.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panicking_command_stops_its_session_which_restores() -> Result<()> {
    let dir = state_dir("panic");
    let config = config_file(&dir, 3600.0)?;
    let mut command = twill(&dir, &config);
    command.env("TWILL_FAULT", "apply:4").stderr(Stdio::null());
    let s = spawn(&mut command)?;
    let url = |name: &str| session_url(&s.addr, "demo", "ed", name);
    let mut c = Client::connect(&url("a")).await?;
    let mut watcher = Client::connect(&session_url(&s.addr, "demo", "vi", "w")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let before = c.welcome.fabrics[0].pins.len();
    let kept = pin_row(&mut c, demo, 0..3).await?;
    let e = c
        .request(cmd::pin(demo, 3, 15, None))
        .await?
        .err()
        .context("the panicking command was acked")?;
    assert_eq!(e.code, pb::ErrorCode::Internal as i32, "{e:?}");
    assert!(e.message.contains("failed inside the server"), "{e:?}");
    let (code, reason) = c.closed().await?;
    assert_eq!(code, 1011, "{reason}");
    assert!(reason.contains("stopped"), "{reason}");
    let mut told = false;
    while let Ok(m) = watcher.next().await {
        if let Some(Body::Closing(cl)) = m.body {
            assert!(cl.reason.contains("restore"), "{cl:?}");
            told = true;
            break;
        }
    }
    assert!(told, "the watcher was not told");

    // The reconnect gets a Welcome: a join that reached the stopped
    // session's handle once waited for one forever.
    let mut c = tokio::time::timeout(
        std::time::Duration::from_secs(30),
        Client::connect(&url("b")),
    )
    .await
    .context("no Welcome in 30 s: the reconnect joined the stopped session")??;
    let pins: Vec<(u32, u32)> = c.welcome.fabrics[0]
        .pins
        .iter()
        .map(|p| (p.s, p.t))
        .collect();
    assert_eq!(pins.len(), before + kept.len(), "{pins:?}");
    assert!(
        !pins.contains(&(3, 15)),
        "the failed command was kept: {pins:?}"
    );
    c.ok(cmd::subscribe_all(60.0)).await?;
    c.next_frame(demo).await?;
    let (_, metrics) = http(
        &s.addr,
        &format!("GET /metrics HTTP/1.0\r\nHost: {}\r\n\r\n", s.addr),
    )?;
    let value = |name: &str| {
        metrics
            .lines()
            .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse::<f64>().ok())
    };
    assert_eq!(
        value("twill_session_failures_total"),
        Some(1.0),
        "{metrics}"
    );
    // The demo's 16² pair fabric, counted once: the failed session's
    // budget went back.
    assert_eq!(
        value("twill_particles"),
        Some(2.0 * 16.0 * 16.0),
        "{metrics}"
    );
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// The GPU device lost mid-run (destroyed by `TWILL_FAULT=lose-gpu:N`, as
/// a driver reset would): the session stops with `Closing` naming it, and
/// the next connection restores it from its snapshot and journal on the
/// CPU, the acked pins kept. Needs a Vulkan adapter (llvmpipe will do);
/// skipped without one unless `TWILL_REQUIRE_GPU` is set.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_gpu_device_moves_the_session_to_the_cpu() -> Result<()> {
    let dir = state_dir("gpu-lost");
    let config = config_file(&dir, 3600.0)?;
    let mut command = twill(&dir, &config);
    command
        .args(["--backend", "gpu"])
        .env("TWILL_FAULT", "lose-gpu:90")
        .stderr(Stdio::null());
    let s = match spawn(&mut command) {
        Ok(s) => s,
        Err(e) if std::env::var_os("TWILL_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: no GPU backend here ({e:#})");
            return Ok(());
        }
        Err(e) => return Err(e),
    };
    let url = |name: &str| session_url(&s.addr, "demo", "ed", name);
    let mut c = Client::connect(&url("a")).await?;
    let demo = c.welcome.fabrics[0].fabric_id;
    let before = c.welcome.fabrics[0].pins.len();
    let kept = pin_row(&mut c, demo, 0..2).await?;
    let mut closing = None;
    while let Ok(m) = c.next().await {
        if let Some(Body::Closing(cl)) = m.body {
            closing = Some(cl.reason);
            break;
        }
    }
    let reason = closing.context("no Closing after the device was lost")?;
    assert!(reason.contains("GPU device was lost"), "{reason}");

    let mut c = Client::connect(&url("b")).await?;
    assert_eq!(c.welcome.fabrics[0].pins.len(), before + kept.len());
    c.ok(cmd::subscribe_all(60.0)).await?;
    let first = c.next_frame(demo).await?;
    let later = c.frame_at(demo, first + 30).await?;
    assert!(later >= first + 30);
    let (_, metrics) = http(
        &s.addr,
        &format!("GET /metrics HTTP/1.0\r\nHost: {}\r\n\r\n", s.addr),
    )?;
    assert!(metrics.contains("twill_gpu_lost_total 1"), "{metrics}");
    kill(s)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
