//! Live Rerun streams against real Rerun software: the `rerun` CLI from the
//! `rerun-sdk` wheel as a headless receiver (`rerun --save F --bind … --port
//! P`), recordings read back with the Python SDK (tests/rerun/summarize_rrd.py).
//! Connect mode (and a viewer that goes away and comes back), serve mode
//! with a viewer joining late, the API's attach/detach, and a stalled viewer
//! that must not touch the tick.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use serde_json::Value;
use twill_client::{Client, Command};
use twill_e2e::*;
use twill_proto::v1 as pb;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// The `rerun` binary inside the `rerun-sdk` wheel: started directly (not
/// through the Python wrapper) so that a signal reaches it.
fn rerun_cli() -> Result<PathBuf> {
    let out = Process::new("python3")
        .args(["-c", "import rerun, pathlib; print(pathlib.Path(rerun.__file__).parent.parent / 'rerun_cli' / 'rerun')"])
        .output()
        .context("python3 (scripts/test installs rerun-sdk)")?;
    ensure!(
        out.status.success(),
        "rerun-sdk is not installed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("twill-rerun-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A headless Rerun receiver writing what it gets to `save`.
struct Receiver {
    child: Child,
    save: PathBuf,
}

impl Receiver {
    /// The CLI with `args`, saving what it receives to `save`.
    fn spawn(args: &[&str], save: &Path) -> Result<Receiver> {
        let child = Process::new(rerun_cli()?)
            .args(args)
            .arg("--save")
            .arg(save)
            .env("RERUN_ANALYTICS", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting rerun")?;
        Ok(Receiver {
            child,
            save: save.to_owned(),
        })
    }

    /// Listens on `port` for SDKs that connect.
    fn listen(port: u16, save: &Path) -> Result<Receiver> {
        let r = Receiver::spawn(&["--bind", "127.0.0.1", "--port", &port.to_string()], save)?;
        wait_listening(port)?;
        Ok(r)
    }

    /// Joins a gRPC server (`serve` mode) as a viewer does. It also hosts a
    /// gRPC server of its own: on a free port, not 9876.
    fn join(url: &str, save: &Path) -> Result<Receiver> {
        Receiver::spawn(
            &[
                "--bind",
                "127.0.0.1",
                "--port",
                &free_port().to_string(),
                url,
            ],
            save,
        )
    }

    /// SIGTERM, then the summary of what it saved. (Not SIGINT: a process
    /// started from a shell's background job inherits SIGINT ignored, and
    /// the CLI then keeps running.)
    fn stop(mut self) -> Result<Value> {
        Process::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()?;
        let deadline = Instant::now() + Duration::from_secs(20);
        while self.child.try_wait()?.is_none() {
            ensure!(Instant::now() < deadline, "rerun did not exit on SIGTERM");
            std::thread::sleep(Duration::from_millis(50));
        }
        summary(&self.save)
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn wait_listening(port: u16) -> Result<()> {
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        ensure!(Instant::now() < deadline, "nothing listens on {port}");
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

fn summary(rrd: &Path) -> Result<Value> {
    let out = Process::new("python3")
        .arg(root().join("tests/rerun/summarize_rrd.py"))
        .arg(rrd)
        .output()?;
    ensure!(
        out.status.success(),
        "summarize_rrd.py {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(serde_json::from_slice(&out.stdout)?)
}

/// Rows of `component` logged for `entity` (0 if none).
fn rows(s: &Value, entity: &str, component: &str) -> u64 {
    s["entities"][entity]["columns"][component]["rows"]
        .as_u64()
        .unwrap_or(0)
}

/// `rerun rrd verify` passes on the recording at `path`.
fn verify(path: &Path) -> Result<()> {
    let out = Process::new(rerun_cli()?)
        .args(["rrd", "verify"])
        .arg(path)
        .output()?;
    if !out.status.success() {
        bail!("rerun rrd verify: {}", String::from_utf8_lossy(&out.stderr));
    }
    Ok(())
}

fn first_tick(s: &Value, entity: &str) -> Option<u64> {
    s["entities"][entity]["ticks"][0].as_u64()
}

fn metric(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(name).and_then(|r| r.strip_prefix(' ')))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(f64::NAN)
}

/// These tests run one at a time: each counts ticks or frames against wall
/// time, and the others' receivers and servers would compete for the cores.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

const WEFT: &str = "/world/fabrics/1/weft";
const MESH: &str = "/world/fabrics/1/mesh";

async fn sleep(s: f64) {
    tokio::time::sleep(Duration::from_secs_f64(s)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connect_mode_streams_to_a_viewer_and_reconnects_when_it_comes_back() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let d = temp("connect");
    let port = free_port();
    let first = Receiver::listen(port, &d.join("first.rrd"))?;
    let mut config = config();
    config.rerun.stream = Some(format!("connect:rerun+http://127.0.0.1:{port}/proxy"));
    let server = start(config).await?;
    sleep(3.0).await;
    let s = tokio::task::spawn_blocking(move || first.stop()).await??;
    // 16² demo curtain at 60 Hz for about 3 s.
    let got = rows(&s, WEFT, "Points3D:positions");
    ensure!(got >= 60, "the viewer got {got} frames in 3 s");
    ensure!(
        rows(&s, MESH, "Mesh3D:triangle_indices") >= 1,
        "mesh topology arrived"
    );
    let last_first = s["entities"][WEFT]["ticks"][1].as_u64().unwrap_or(0);

    // The viewer is gone for a second, then back on the same port.
    sleep(1.0).await;
    let second = Receiver::listen(port, &d.join("second.rrd"))?;
    sleep(3.0).await;
    let s = tokio::task::spawn_blocking(move || second.stop()).await??;
    let got = rows(&s, WEFT, "Points3D:positions");
    ensure!(got >= 30, "the returning viewer got {got} frames");
    ensure!(
        first_tick(&s, WEFT).unwrap_or(0) > last_first,
        "new ticks, not a replay: {:?} after {last_first}",
        s["entities"][WEFT]["ticks"]
    );
    // Logged again for it: the mesh topology and the view coordinates.
    ensure!(
        rows(&s, MESH, "Mesh3D:triangle_indices") >= 1,
        "topology resent: {}",
        s["entities"][MESH]
    );
    ensure!(
        s["entities"]["/world"]["static_rows"].as_u64().unwrap_or(0) >= 1,
        "coordinates resent"
    );
    let m = server.metrics();
    ensure!(metric(&m, "twill_rerun_streams") == 1.0, "{m}");
    ensure!(metric(&m, "twill_rerun_frames_total") >= 300.0, "{m}");
    server.shutdown().await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_mode_gives_a_late_viewer_the_history() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let d = temp("serve");
    let port = free_port();
    let mut config = config();
    config.rerun.stream = Some(format!("serve:127.0.0.1:{port}"));
    let server = start(config).await?;
    wait_listening(port)?;
    // Two seconds of ticks before anyone looks.
    sleep(2.0).await;
    let late = Receiver::join(
        &format!("rerun+http://127.0.0.1:{port}/proxy"),
        &d.join("late.rrd"),
    )?;
    sleep(3.0).await;
    let s = tokio::task::spawn_blocking(move || late.stop()).await??;
    ensure!(
        first_tick(&s, WEFT) == Some(1),
        "the late viewer starts from tick 1: {}",
        s["entities"][WEFT]
    );
    let got = rows(&s, WEFT, "Points3D:positions");
    ensure!(got >= 180, "buffered and live frames: {got}");
    ensure!(rows(&s, MESH, "Mesh3D:triangle_indices") >= 1);
    server.shutdown().await
}

/// Accepts connections and never reads from them: a viewer that stalls.
fn stalled_viewer() -> (u16, std::thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let t = std::thread::spawn(move || {
        let mut held = Vec::new();
        for stream in listener.incoming().take(8) {
            match stream {
                Ok(s) => held.push(s),
                Err(_) => break,
            }
        }
        std::thread::sleep(Duration::from_secs(3600));
    });
    (port, t)
}

/// Ticks counted over `secs` of wall time.
async fn ticks_over(server: &twill_server::serve::Running, secs: f64) -> f64 {
    let t0 = metric(&server.metrics(), "twill_ticks_total");
    sleep(secs).await;
    metric(&server.metrics(), "twill_ticks_total") - t0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_viewer_does_not_touch_the_tick() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let (port, _stall) = stalled_viewer();
    let mut config = config();
    // 64²: the tick has room to spare on two cores, so a lower tick count
    // means the tick waited, not that the cores were busy.
    config.demo.size = 64;
    // Clients reach only the viewers the operator lists.
    config.rerun.allow_connect = vec![format!("rerun+http://127.0.0.1:{port}/proxy")];
    let server = start(config).await?;
    let mut editor = editor(&server, "engineer").await?;
    sleep(1.0).await;
    let before = ticks_over(&server, 3.0).await;
    let ack = editor
        .ok(Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::ConnectUrl(format!(
                "rerun+http://127.0.0.1:{port}/proxy"
            ))),
            ..Default::default()
        }))
        .await?;
    ensure!(
        ack.outcome
            .as_ref()
            .is_some_and(|o| o.rerun.contains(&port.to_string())),
        "{ack:?}"
    );
    sleep(1.0).await;
    let during = ticks_over(&server, 3.0).await;
    let m = server.metrics();
    let dropped = metric(&m, "twill_rerun_frames_dropped_total");
    eprintln!(
        "ticks in 3 s: {before} without a stream, {during} with a stalled viewer; {dropped} rerun frames dropped"
    );
    // The stall backed up into the stream's queue (frames dropped) …
    ensure!(
        dropped > 0.0,
        "the stalled viewer never backed up the stream:\n{m}"
    );
    // … and not into the tick: the same tick count, within noise.
    ensure!(
        (during - before).abs() <= 0.1 * before.max(1.0),
        "ticks in 3 s: {before} before, {during} with the stalled viewer"
    );
    editor.ok(Command::DetachRerun(pb::DetachRerun {})).await?;
    server.shutdown().await
}

/// What `AttachRerun` refuses, each by field: a viewer's, bad file names,
/// a port out of range, a bad URL, and (without the operator's
/// allow-lists) a connect_url or serve_port not listed; a detach with no
/// stream.
async fn attaches_refused_by_name(
    editor: &mut Client,
    viewer: &mut Client,
    save: &impl Fn(&str) -> Command,
    port: u16,
) -> Result<()> {
    // Viewers may not; bad names and ports are named.
    let e = viewer
        .request(save("x.rrd"))
        .await?
        .err()
        .context("a viewer attached a stream")?;
    ensure!(e.code == pb::ErrorCode::PermissionDenied as i32, "{e:?}");
    for bad in ["../x.rrd", "x.txt", "", ".rrd", "a/b.rrd"] {
        let e = editor
            .request(save(bad))
            .await?
            .err()
            .with_context(|| format!("{bad:?} accepted"))?;
        ensure!(
            e.code == pb::ErrorCode::InvalidArgument as i32 && e.field == "attach_rerun.save_file",
            "{bad:?}: {e:?}"
        );
    }
    let e = editor
        .request(Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::ServePort(80)),
            ..Default::default()
        }))
        .await?
        .err()
        .context("port 80")?;
    ensure!(
        e.code == pb::ErrorCode::OutOfRange as i32 && e.field == "attach_rerun.serve_port",
        "{e:?}"
    );
    let e = editor
        .request(Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::ConnectUrl(
                "http://nowhere".into(),
            )),
            ..Default::default()
        }))
        .await?
        .err()
        .context("bad url")?;
    ensure!(e.field == "attach_rerun.connect_url", "{e:?}");
    // Without the operator's allow-list a client may neither make the
    // server connect out nor open a listener.
    let other_port = if port == 40_000 { 40_001 } else { 40_000 };
    for (target, field, allow) in [
        (
            pb::attach_rerun::Target::ConnectUrl("rerun+http://127.0.0.1:9/proxy".into()),
            "attach_rerun.connect_url",
            "rerun.allow_connect",
        ),
        (
            pb::attach_rerun::Target::ServePort(other_port),
            "attach_rerun.serve_port",
            "rerun.allow_serve_ports",
        ),
    ] {
        let e = editor
            .request(Command::AttachRerun(pb::AttachRerun {
                target: Some(target),
                ..Default::default()
            }))
            .await?
            .err()
            .with_context(|| format!("{field} off the allow-list was accepted"))?;
        ensure!(
            e.code == pb::ErrorCode::PermissionDenied as i32
                && e.field == field
                && e.message.contains(allow),
            "{e:?}"
        );
    }
    let e = editor
        .request(Command::DetachRerun(pb::DetachRerun {}))
        .await?
        .err()
        .context("detach with no stream")?;
    ensure!(e.code == pb::ErrorCode::FailedPrecondition as i32, "{e:?}");
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_attaches_and_detaches_a_recording() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let d = temp("api");
    let mut config = config();
    config.state_dir = Some(d.clone());
    // A port the operator allows clients to serve on, but which is taken.
    let taken = TcpListener::bind("127.0.0.1:0")?;
    let port = taken.local_addr()?.port();
    config.rerun.allow_serve_ports = vec![port];
    let server = start(config).await?;
    let mut editor = editor(&server, "engineer").await?;
    let mut viewer = viewer(&server, "guest").await?;
    let save = |name: &str| {
        Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::SaveFile(name.into())),
            color_by_strain: true,
            ..Default::default()
        })
    };

    attaches_refused_by_name(&mut editor, &mut viewer, &save, port).await?;

    let ack = editor.ok(save("inspect.rrd")).await?;
    // In the session's own folder, named to the client without the
    // server's absolute path.
    let path = d.join("recordings/demo/inspect.rrd");
    ensure!(
        ack.outcome.as_ref().map(|o| o.rerun.as_str()) == Some("recordings/demo/inspect.rrd"),
        "{ack:?}"
    );
    // A replacement that cannot start (its port is taken) is refused, naming
    // the port, and leaves the recording running (the detach below finds it).
    let e = editor
        .request(Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::ServePort(port as u32)),
            ..Default::default()
        }))
        .await?
        .err()
        .context("a taken port")?;
    ensure!(
        e.code == pb::ErrorCode::FailedPrecondition as i32
            && e.field == "attach_rerun.serve_port"
            && e.message.contains(&port.to_string()),
        "{e:?}"
    );
    // The others hear of it.
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        ensure!(Instant::now() < deadline, "no event for the attach");
        if let Some(twill_client::Body::Event(ev)) = viewer.next().await?.body
            && matches!(ev.what, Some(pb::event::What::Command(ref c)) if matches!(c.command, Some(pb::client_message::Command::AttachRerun(_))))
        {
            ensure!(ev.client_name == "engineer");
            break;
        }
    }
    sleep(1.5).await;
    let detached = editor.ok(Command::DetachRerun(pb::DetachRerun {})).await?;
    // Closed before the ack: complete and readable now.
    let s = summary(&path)?;
    let got = rows(&s, WEFT, "Points3D:positions");
    ensure!(got >= 45, "{got} frames in 1.5 s");
    let last = s["entities"][WEFT]["ticks"][1].as_u64().unwrap_or(0);
    ensure!(
        last <= detached.tick,
        "nothing logged after the detach: {last} > {}",
        detached.tick
    );
    verify(&path)?;
    server.shutdown().await
}

/// A recording stops at `limits.max_recording_bytes`: the file stops
/// growing near the limit, stays a whole recording the CLI verifies, and
/// the session has no stream left to detach.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recording_stops_at_its_size_limit() -> Result<()> {
    let _serial = SERIAL.lock().await;
    let d = temp("size");
    let mut config = config();
    config.state_dir = Some(d.clone());
    config.limits.max_recording_bytes = 2 << 20;
    let server = start(config).await?;
    let mut editor = editor(&server, "engineer").await?;
    editor
        .ok(Command::AttachRerun(pb::AttachRerun {
            target: Some(pb::attach_rerun::Target::SaveFile("big.rrd".into())),
            ..Default::default()
        }))
        .await?;
    let path = d.join("recordings/demo/big.rrd");
    // The 16² demo with its mesh logs tens of kB a frame: past 2 MiB within
    // seconds; the limit is looked at once a second.
    let deadline = Instant::now() + Duration::from_secs(30);
    while metric(&server.metrics(), "twill_rerun_streams") > 0.0 {
        ensure!(Instant::now() < deadline, "the recording never stopped");
        sleep(0.25).await;
    }
    let e = editor
        .request(Command::DetachRerun(pb::DetachRerun {}))
        .await?
        .err()
        .context("a stream was left to detach")?;
    ensure!(e.code == pb::ErrorCode::FailedPrecondition as i32, "{e:?}");
    let size = std::fs::metadata(&path)?.len();
    sleep(1.5).await;
    ensure!(
        std::fs::metadata(&path)?.len() == size,
        "the file grew after the stream stopped"
    );
    eprintln!("a 2 MiB recording limit: the file stopped at {size} bytes");
    // Past the limit by at most a second of frames (the check's period).
    ensure!(
        size > 2 << 20 && size < 8 << 20,
        "stopped at {size} bytes for a 2 MiB limit"
    );
    verify(&path)?;
    server.shutdown().await
}

/// A body collider in a recording: its mesh logged once (shaded, with
/// normals), its pose as the entity's transform each time it moves, its
/// vertices each time it is posed anew, and nothing while it stands
/// still; read back by the Rerun SDK.
#[test]
fn a_body_is_recorded_as_a_mesh_once_and_a_pose_per_move() -> Result<()> {
    use std::sync::Arc;
    use twill_sim::body::{Body, mannequin};
    let body = Arc::new(Body::new("mannequin", mannequin::mesh(20e-3)?, 10e-3)?);
    let triangles = body.mesh().triangles.len() as u64;
    // Posed at ticks 5 and 6 (the body 1 cm, then 2 cm higher), held at 7.
    let raised = |dy: f32| -> Arc<[glam::Vec3]> {
        (body.mesh().positions.iter())
            .map(|p| *p + glam::Vec3::Y * dy)
            .collect()
    };
    let (one, two) = (raised(0.01), raised(0.02));
    let at = |x: f32, pose: Option<&Arc<[glam::Vec3]>>| twill_rerun::ColliderRecord {
        id: 4,
        collider: twill_sim::Collider::new(twill_sim::Shape::Mesh {
            body: body.clone(),
            translation: glam::Vec3::new(x, 0.0, 0.0),
            rotation: glam::Quat::IDENTITY,
        }),
        pose: pose.cloned(),
    };
    let rrd = temp("body").join("body.rrd");
    let stream = twill_rerun::Stream::start(
        twill_rerun::Target::Save { path: rrd.clone() },
        "bodies",
        twill_rerun::Options::default(),
    )?;
    let poses = [None, None, None, None, Some(&one), Some(&two), Some(&two)];
    for (tick, x) in [
        (1, 0.0),
        (2, 0.1),
        (3, 0.1),
        (4, 0.25),
        (5, 0.25),
        (6, 0.25),
        (7, 0.25),
    ] {
        stream.send(twill_rerun::TickRecord {
            tick,
            time_s: tick as f64 / 60.0,
            wind: Default::default(),
            colliders: vec![at(x, poses[tick as usize - 1])],
            fabrics: vec![],
            tick_ms: 0.0,
            substeps: 8,
        });
    }
    stream.finish();
    verify(&rrd)?;
    let s = summary(&rrd)?;
    let e = "/world/colliders/4";
    // The mesh once, then its vertices at each of the two new poses.
    assert_eq!(rows(&s, e, "Mesh3D:vertex_positions"), 3, "{s}");
    assert_eq!(rows(&s, e, "Mesh3D:vertex_normals"), 3, "{s}");
    assert_eq!(rows(&s, e, "Mesh3D:triangle_indices"), 1, "{s}");
    assert_eq!(
        s["entities"][e]["columns"]["Mesh3D:triangle_indices"]["max"].as_u64(),
        Some(triangles)
    );
    // Moved at ticks 1, 2 and 4; still at 3.
    assert_eq!(rows(&s, e, "Transform3D:translation"), 3, "{s}");
    Ok(())
}

/// A garment in a recording: each seam a line of its own colour through
/// its holding stitches, and each stitch's thread between its two points,
/// logged every tick with the fabric; read back by the Rerun SDK.
#[test]
fn a_garment_is_recorded_with_its_seams_and_stitches() -> Result<()> {
    use twill_sim::Solver;
    let text = std::fs::read_to_string(root().join("clients/patterns/skirt-2panel.json"))?;
    let pattern = twill_sim::pattern::parse_pattern(&text)?;
    let spec = pattern.garment(&twill_sim::preset("cotton-plain").unwrap(), 0.02)?;
    let garment = spec.garment.clone().unwrap();
    let mut solver = twill_sim::CpuSolver::new(
        spec,
        twill_sim::Model::Pair,
        twill_sim::SimParams::faithful(),
    )?;
    let rrd = temp("garment").join("garment.rrd");
    let stream = twill_rerun::Stream::start(
        twill_rerun::Target::Save { path: rrd.clone() },
        "garments",
        twill_rerun::Options::default(),
    )?;
    // The first seam's fourth stitch torn after the second tick: its line
    // breaks there.
    for tick in 1..=3u64 {
        if tick == 3 {
            solver.tear_links(&[twill_sim::LinkId::seam(3)])?;
        }
        solver.tick(&twill_sim::Scene::default());
        let record = twill_rerun::FabricRecord::of(1, "skirt", &solver, tick, 0.0, [0.0, 0.0]);
        stream.send(twill_rerun::TickRecord {
            tick,
            time_s: tick as f64 / 60.0,
            wind: Default::default(),
            colliders: vec![],
            fabrics: vec![record],
            tick_ms: 0.0,
            substeps: 8,
        });
    }
    stream.finish();
    verify(&rrd)?;
    let s = summary(&rrd)?;
    let seams = garment.seams.len() as u64;
    let stitches = garment.stitch_count() as u64;
    let e = "/world/fabrics/1/seams";
    assert_eq!(rows(&s, e, "LineStrips3D:strips"), 3, "{s}");
    // A line per seam, one more once a stitch inside the first is torn.
    let lines = &s["entities"][e]["columns"]["LineStrips3D:strips"];
    assert_eq!(lines["min"].as_u64(), Some(seams), "{s}");
    assert_eq!(lines["max"].as_u64(), Some(seams + 1), "{s}");
    assert_eq!(
        s["entities"][e]["columns"]["LineStrips3D:colors"]["max"].as_u64(),
        Some(seams + 1),
        "{s}"
    );
    let t = &s["entities"]["/world/fabrics/1/stitches"]["columns"]["LineStrips3D:strips"];
    assert_eq!(t["max"].as_u64(), Some(stitches), "{s}");
    assert_eq!(t["min"].as_u64(), Some(stitches - 1), "{s}");
    Ok(())
}
