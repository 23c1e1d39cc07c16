//! The browser viewer in a real browser: Debian's Chromium driven by
//! playwright-core (`tests/web/viewer.mjs`) against the real server, which
//! serves the built viewer (`clients/web/dist`, built by `scripts/test`).
//! The script checks the page; this test checks what the server saw.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use twill_client::{Body, cmd};
use twill_e2e::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_draws_pins_drags_cuts_and_keeps_viewers_read_only() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned();
    let mut config = config();
    config.demo.size = 24;
    // The watcher below reads nothing while the browser works (a minute
    // or two on a busy machine), so it answers no pings; a client that
    // silent is idle by the server's rule, closed after idle_timeout_s.
    config.limits.idle_timeout_s = 900.0;
    ensure!(
        config.web_root.join("index.html").is_file(),
        "the viewer is not built: scripts/test builds it (npm run build in clients/web)"
    );
    let server = start(config).await?;
    let mut watcher = editor(&server, "watcher").await?;
    let demo = watcher.welcome.fabrics[0].fabric_id;
    let pins_before = watcher.welcome.fabrics[0].pins.len();

    let shots = root.join("docs/screenshots");
    std::fs::create_dir_all(&shots)?;
    let http = format!("http://{}", server.addr);
    let script = root.join("tests/web/viewer.mjs");
    let out = tokio::task::spawn_blocking(move || {
        Command::new("node")
            .arg(&script)
            .current_dir(script.parent().unwrap())
            .env("TWILL_HTTP", http)
            .env("TWILL_EDITOR", EDITOR)
            .env("TWILL_VIEWER", VIEWER)
            .env("TWILL_SIZE", "24")
            .env("TWILL_SHOTS", shots)
            .output()
    })
    .await?
    .context("running node tests/web/viewer.mjs")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "viewer.mjs failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .with_context(|| format!("result line in {stdout}"))?;
    let (s, t) = (
        r["pinned"]["s"].as_u64().unwrap() as u32,
        r["pinned"]["t"].as_u64().unwrap() as u32,
    );
    let drag = [
        r["drag"]["x"].as_f64().unwrap() as f32,
        r["drag"]["y"].as_f64().unwrap() as f32,
        r["drag"]["z"].as_f64().unwrap() as f32,
    ];

    the_watcher_heard_the_designer_only(&mut watcher).await?;
    the_pin_holds_where_the_drag_left_it(&server, demo, pins_before, (s, t), drag, &r).await?;
    server.shutdown().await
}

/// The watcher heard the browser's edits as events naming it, and none from
/// the read-only page.
async fn the_watcher_heard_the_designer_only(watcher: &mut twill_client::Client) -> Result<()> {
    let mut heard = Vec::new();
    while let Some(m) = watcher.next_within(Duration::from_millis(200)).await? {
        if let Some(Body::Event(e)) = m.body
            && let Some(twill_proto::v1::event::What::Command(c)) = e.what
        {
            heard.push((e.client_name, c.command));
        }
    }
    assert!(
        heard
            .iter()
            .any(|(n, c)| n == "designer" && matches!(c, Some(twill_client::Command::Pin(_)))),
        "{heard:?}"
    );
    assert!(
        heard
            .iter()
            .any(|(n, c)| n == "designer" && matches!(c, Some(twill_client::Command::Tear(_))))
    );
    assert!(
        heard.iter().all(|(n, _)| n != "guest"),
        "the viewer page changed nothing: {heard:?}"
    );
    Ok(())
}

/// A fresh client: one new pin, at the clicked point, held where it was
/// dragged; the stroke's tear, known the same to both browsers.
async fn the_pin_holds_where_the_drag_left_it(
    server: &twill_server::serve::Running,
    demo: u32,
    pins_before: usize,
    (s, t): (u32, u32),
    drag: [f32; 3],
    r: &serde_json::Value,
) -> Result<()> {
    let mut check = viewer(server, "check").await?;
    let f = check
        .welcome
        .fabrics
        .iter()
        .find(|f| f.fabric_id == demo)
        .unwrap()
        .clone();
    assert_eq!(
        f.pins.len(),
        pins_before + 1,
        "exactly the browser's pin was added"
    );
    let pin = f
        .pins
        .iter()
        .find(|p| (p.s, p.t) == (s, t))
        .context("the clicked point is pinned")?;
    let target = pin.target.unwrap();
    assert!(
        dist([target.x, target.y, target.z], drag) < 1e-4,
        "the pin is where the drag left it"
    );
    let torn = f.torn.unwrap();
    assert!(torn.warp.len() >= 12, "the stroke tore the row: {torn:?}");
    assert_eq!(
        r["tornB"].as_u64(),
        r["tornA"].as_u64(),
        "both browsers knew the same tear"
    );
    check.ok(cmd::subscribe_all(0.0)).await?;
    // Frames from the tick this client joined at (a late joiner's first
    // keyframe may be up to a second older).
    check.frame_at(demo, check.welcome.tick).await?;
    let mut worst = 0.0f32;
    for _ in 0..30 {
        check.next_frame(demo).await?;
        // Pieces cut loose fall without a floor, so the frame's grid box (and
        // the quantization step) grows: compare against the frame's bound.
        let fr = check.fabrics[&demo].last_frame.as_ref().unwrap();
        let v3 =
            |v: &Option<twill_proto::v1::Vec3>| v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
        let bound = twill_proto::codec::Grid {
            min: v3(&fr.grid_min),
            max: v3(&fr.grid_max),
        }
        .error_bound();
        let slack = (bound[0].powi(2) + bound[1].powi(2) + bound[2].powi(2)).sqrt();
        worst = worst.max(dist(check.fabrics[&demo].point(s, t).unwrap(), drag) - slack);
    }
    let metrics = server.metrics();
    let rollbacks = metrics
        .lines()
        .find_map(|l| l.strip_prefix("twill_rollbacks_total "))
        .unwrap_or("?")
        .trim()
        .to_owned();
    eprintln!(
        "pinned point within {worst} m (beyond the quantization bound) of the drag target over 30 frames; rollbacks so far: {rollbacks}"
    );
    assert!(
        worst < 1e-4,
        "the pinned point holds where it was dragged: {worst} m off beyond the frame's error bound (rollbacks so far: {rollbacks})"
    );
    Ok(())
}
