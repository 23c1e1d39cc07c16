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
use twill_proto::v1 as pb;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_control_of_the_viewer_reaches_the_server_and_viewers_send_nothing() -> Result<()> {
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

    let shots = root.join("docs/screenshots");
    std::fs::create_dir_all(&shots)?;
    let r = node(
        &root.join("tests/web/viewer.mjs"),
        &[
            ("TWILL_HTTP", format!("http://{}", server.addr)),
            ("TWILL_EDITOR", EDITOR.into()),
            ("TWILL_VIEWER", VIEWER.into()),
            ("TWILL_SIZE", "24".into()),
            ("TWILL_SHOTS", shots.display().to_string()),
        ],
    )
    .await?;
    let num = |v: &serde_json::Value| v.as_u64().context("a number in the result line");
    let fabric = num(&r["fabric"])? as u32;
    let (s, t) = (
        num(&r["pinned"]["s"])? as u32,
        num(&r["pinned"]["t"])? as u32,
    );
    let drag = [
        r["drag"]["x"].as_f64().unwrap() as f32,
        r["drag"]["y"].as_f64().unwrap() as f32,
        r["drag"]["z"].as_f64().unwrap() as f32,
    ];
    // The stroke along the gap between rows `row` and `row + 1`, past both
    // edges: every warp link there, and nothing else, torn on both pages.
    let row = num(&r["row"])? as u32;
    let want: Vec<u64> = (0..24).map(|s| (row * 24 + s) as u64).collect();
    let links = |v: &serde_json::Value| -> Vec<u64> {
        v.as_array()
            .map_or(vec![], |a| a.iter().filter_map(|x| x.as_u64()).collect())
    };
    assert_eq!(links(&r["tornA"]["warp"]), want, "{}", r["tornA"]);
    assert!(links(&r["tornA"]["weft"]).is_empty(), "{}", r["tornA"]);
    assert_eq!(r["tornB"], r["tornA"], "both browsers knew the same tear");

    let most_torn = the_watcher_heard_the_designer_only(&mut watcher, fabric).await?;
    assert_eq!(
        most_torn,
        want.len(),
        "the server tore what the pages showed"
    );
    the_pin_holds_where_the_drag_left_it(
        &server,
        fabric,
        num(&r["pinsBefore"])? as usize,
        (s, t),
        drag,
    )
    .await?;
    the_controls_reached_the_server(&server, fabric, &r, &root).await?;
    server.shutdown().await
}

/// Runs a browser script of `tests/web` with `env`; the JSON of its last
/// line.
async fn node(script: &Path, env: &[(&str, String)]) -> Result<serde_json::Value> {
    let mut command = Command::new("node");
    command
        .arg(script)
        .current_dir(script.parent().unwrap())
        .envs(env.iter().map(|(k, v)| (k, v)));
    let out = tokio::task::spawn_blocking(move || command.output())
        .await?
        .with_context(|| format!("running node {}", script.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "{} failed:\n{stdout}\n{}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .with_context(|| format!("result line in {stdout}"))
}

/// A body placed in the session is drawn by a viewer's page: its mesh
/// fetched from the server as GLB, every triangle of it rendered. Posed
/// (its skin's left upper arm turned 2.6 rad, the hand above the head),
/// the page draws the pose, and so does a page that joins after it: the
/// drawn mesh's box is the pose's own, computed here from the same skin.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_placed_body_is_drawn_by_the_viewer_at_rest_and_posed() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut config = config();
    config.limits.idle_timeout_s = 900.0;
    let server = start(config).await?;
    let mut c = editor(&server, "tailor").await?;
    let mesh = twill_sim::body::mannequin::mesh(20e-3)?;
    let skin = twill_sim::body::mannequin::skin(&mesh)?;
    let glb = twill_server::gltf_out::skinned_body_glb(&mesh, &skin)?;
    c.ok(twill_client::Command::AddBody(pb::AddBody {
        name: "mannequin".into(),
        data: glb,
        cell_m: 0.02,
    }))
    .await?;
    let id = c
        .ok(twill_client::Command::AddCollider(pb::AddCollider {
            collider: Some(pb::Collider {
                shape: Some(pb::collider::Shape::Mesh(pb::BodyPlacement {
                    body: "mannequin".into(),
                    translation: cmd::v3(0.0, 0.0, -0.6),
                    rotation: None,
                })),
                thickness_m: 0.0,
                friction: 0.5,
            }),
        }))
        .await?
        .outcome
        .context("collider id")?
        .collider_id;
    let shots = root.join("docs/screenshots");
    std::fs::create_dir_all(&shots)?;
    let signal = std::env::temp_dir().join(format!("twill-body-{}", std::process::id()));
    let _ = std::fs::remove_file(&signal);
    let script = root.join("tests/web/body.mjs");
    let env = [
        ("TWILL_HTTP", format!("http://{}", server.addr)),
        ("TWILL_VIEWER", VIEWER.into()),
        ("TWILL_SHOTS", shots.display().to_string()),
        ("TWILL_SIGNAL", signal.display().to_string()),
    ];
    let page = tokio::spawn(async move { node(&script, &env).await });
    while !signal.exists() && !page.is_finished() {
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let _ = std::fs::remove_file(&signal);
    let arm = glam::Quat::from_rotation_z(2.6);
    c.ok(twill_client::Command::PoseBody(pb::PoseBody {
        collider_id: id,
        pose: Some(pb::pose_body::Pose::Joints(pb::JointPose {
            joints: vec![pb::JointRotation {
                joint: "upper_arm.L".into(),
                rotation: Some(pb::Quat {
                    x: arm.x,
                    y: arm.y,
                    z: arm.z,
                    w: arm.w,
                }),
            }],
        })),
    }))
    .await?;
    let r = page.await??;
    let triangles = mesh.triangles.len() as u64;
    assert_eq!(r["bodies"][0]["name"], "mannequin", "{r}");
    assert_eq!(r["bodies"][0]["triangles"].as_u64(), Some(triangles), "{r}");
    let drawn = r["drawn"]["triangles"].as_u64().unwrap_or(0);
    assert!(
        drawn >= triangles,
        "rendered {drawn} triangles, the body has {triangles}: {r}"
    );
    let upper_arm = skin
        .joint("upper_arm.L")
        .context("the mannequin's left upper arm")?;
    let posed = skin.pose(&[(upper_arm, arm)]);
    let box_of = |p: &[glam::Vec3]| {
        let (lo, hi) = (p.iter()).fold((glam::Vec3::MAX, glam::Vec3::MIN), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        [lo.to_array(), hi.to_array()]
    };
    let drawn_box = |v: &serde_json::Value| -> Option<[[f32; 3]; 2]> {
        let corner = |c: &serde_json::Value| -> Option<[f32; 3]> {
            let a = c.as_array()?;
            Some([0, 1, 2].map(|k| a.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN) as f32))
        };
        Some([corner(&v["min"])?, corner(&v["max"])?])
    };
    let near = |a: [[f32; 3]; 2], b: [[f32; 3]; 2]| {
        (a.iter().flatten().zip(b.iter().flatten())).all(|(x, y)| (x - y).abs() < 1e-4)
    };
    let (rest, want) = (box_of(&mesh.positions), box_of(&posed));
    assert!(
        want[1][1] > rest[1][1] + 0.2,
        "the pose lifts the hand over the head: {want:?}"
    );
    assert_eq!(r["bodies"][0]["pose"], 0, "{r}");
    let at_rest = drawn_box(&r["bodies"][0]).context("the rest box")?;
    assert!(
        near(at_rest, rest),
        "drawn at rest {at_rest:?}, the mesh's box {rest:?}"
    );
    for page in ["posed", "joined"] {
        let b = &r[page][0];
        assert_ne!(b["pose"], 0, "{page}: {r}");
        assert_eq!(b["shown"], b["pose"], "{page}: {r}");
        let got = drawn_box(b).context("the posed box")?;
        assert!(
            near(got, want),
            "{page}: drew {got:?}, the pose's box is {want:?}"
        );
    }
    server.shutdown().await
}

/// A panel cut to an outline (an upside-down house, its gable's corners
/// outside) with one real tear: the viewer's page draws exactly its intact
/// cells, as this client counts them from the links it knows torn, and of
/// its severed links only the tear.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panel_is_drawn_cut_to_its_outline() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut config = config();
    config.limits.idle_timeout_s = 900.0;
    let server = start(config).await?;
    let mut c = editor(&server, "cutter").await?;
    let m = 24u32;
    let house = vec![0.0, 0.0, 0.23, 0.0, 0.23, 0.12, 0.115, 0.23, 0.0, 0.12];
    let id = c
        .ok(twill_client::Command::CreateFabric(pb::CreateFabric {
            name: "house".into(),
            spacing_m: 0.01,
            outline: house,
            ..cmd::hanging(m, [0.3, 1.5, 0.0])
        }))
        .await?
        .outcome
        .context("fabric id")?
        .fabric_id;
    let weft = |s: u32, t: u32| t * (m - 1) + s;
    c.ok(twill_client::Command::Tear(pb::Tear {
        fabric_id: id,
        how: Some(pb::tear::How::Links(pb::Links {
            weft: vec![weft(5, 5)],
            warp: vec![],
            seam: vec![],
        })),
    }))
    .await?;
    c.ok(cmd::subscribe_all(0.0)).await?;
    let t0 = c.next_frame(id).await?;
    c.frame_at(id, t0 + 2).await?;
    let f = &c.fabrics[&id];
    let intact = |s: u32, t: u32| {
        !f.torn_weft.contains(&weft(s, t))
            && !f.torn_weft.contains(&weft(s, t + 1))
            && !f.torn_warp.contains(&(t * m + s))
            && !f.torn_warp.contains(&(t * m + s + 1))
    };
    let cells = (0..m - 1)
        .flat_map(|t| (0..m - 1).map(move |s| (s, t)))
        .filter(|&(s, t)| intact(s, t))
        .count() as u64;
    let severed = (f.torn_weft.len() + f.torn_warp.len()) as u64;
    assert!(
        severed > 20 && cells < 23 * 23,
        "{severed} severed, {cells} cells"
    );
    let shots = root.join("docs/screenshots");
    std::fs::create_dir_all(&shots)?;
    let r = node(
        &root.join("tests/web/panel.mjs"),
        &[
            ("TWILL_HTTP", format!("http://{}", server.addr)),
            ("TWILL_VIEWER", VIEWER.into()),
            ("TWILL_PANEL", id.to_string()),
            ("TWILL_SHOTS", shots.display().to_string()),
        ],
    )
    .await?;
    assert_eq!(r["triangles"].as_u64(), Some(2 * cells), "{r}");
    assert_eq!(
        r["tears"].as_u64(),
        Some(1),
        "only the real tear drawn: {r}"
    );
    server.shutdown().await
}

/// A garment sewn live (the authored two-panel skirt), paused once sewn:
/// the page draws two triangles per intact cell of its panels and no
/// tear, though every link of a point outside its panels reads as torn.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_garment_is_drawn_as_its_panels_without_tears() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut config = config();
    config.limits.idle_timeout_s = 900.0;
    let server = start(config).await?;
    let mut c = editor(&server, "tailor").await?;
    let pattern = std::fs::read_to_string(root.join("clients/patterns/skirt-2panel.json"))?;
    let outcome = c
        .ok(twill_client::Command::CreateGarment(pb::CreateGarment {
            name: "skirt".into(),
            pattern_json: pattern,
            // Coarse: the faithful solver shares two cores with the suite.
            spacing_m: 0.02,
            ..Default::default()
        }))
        .await?
        .outcome
        .context("the garment's outcome")?;
    let id = outcome.fabric_id;
    c.ok(cmd::subscribe_all(0.0)).await?;
    let t0 = c.next_frame(id).await?;
    // Sewn in its first second (weightless), then held there.
    c.frame_at(id, t0.max(66)).await?;
    c.ok(twill_client::Command::Pause(pb::Pause {})).await?;
    let f = &c.fabrics[&id];
    let m = f.info.warp_count;
    let n = f.info.weft_count;
    let weft = |s: u32, t: u32| t * (m - 1) + s;
    let intact = |s: u32, t: u32| {
        !f.torn_weft.contains(&weft(s, t))
            && !f.torn_weft.contains(&weft(s, t + 1))
            && !f.torn_warp.contains(&(t * m + s))
            && !f.torn_warp.contains(&(t * m + s + 1))
    };
    let cells = (0..n - 1)
        .flat_map(|t| (0..m - 1).map(move |s| (s, t)))
        .filter(|&(s, t)| intact(s, t))
        .count() as u64;
    assert!(
        cells > 300 && f.torn_weft.len() > 30,
        "{cells} cells, {} severed weft links",
        f.torn_weft.len()
    );
    // Where it hangs: the mean of the weave points at its cells' corners.
    let drawn: Vec<[f32; 3]> = (0..n - 1)
        .flat_map(|t| (0..m - 1).map(move |s| (s, t)))
        .filter(|&(s, t)| intact(s, t))
        .filter_map(|(s, t)| f.point(s, t))
        .collect();
    let at: Vec<String> = (0..3)
        .map(|k| (drawn.iter().map(|p| p[k]).sum::<f32>() / drawn.len() as f32).to_string())
        .collect();
    let shots = root.join("docs/screenshots");
    std::fs::create_dir_all(&shots)?;
    let r = node(
        &root.join("tests/web/garment.mjs"),
        &[
            ("TWILL_HTTP", format!("http://{}", server.addr)),
            ("TWILL_VIEWER", VIEWER.into()),
            ("TWILL_GARMENT", id.to_string()),
            ("TWILL_AT", at.join(",")),
            ("TWILL_SHOTS", shots.display().to_string()),
        ],
    )
    .await?;
    assert_eq!(r["triangles"].as_u64(), Some(2 * cells), "{r}");
    assert_eq!(r["tears"].as_u64(), Some(0), "no tear drawn: {r}");
    // Its seams: each stitch's thread, and a segment between each two
    // stitches of a seam (none torn).
    let seams = &f.info.garment.as_ref().unwrap().seams;
    let stitches: usize = seams.iter().map(|s| s.ends.len() / 2).sum();
    let along: usize = seams.iter().map(|s| s.ends.len() / 2 - 1).sum();
    assert_eq!(r["seams"].as_u64(), Some((stitches + along) as u64), "{r}");
    // Its fit map: the page's legend reads the range this client decodes
    // (the session is paused, so every fit frame is the same), and its
    // colours vary over the garment.
    c.ok(twill_client::Command::Subscribe(pb::Subscribe {
        rate_hz: 10.0,
        fit_map: true,
        ..Default::default()
    }))
    .await?;
    let weft = loop {
        c.next().await?;
        if let Some((_, planes)) = &c.fabrics[&id].fit {
            break planes[1].clone();
        }
    };
    // The frame's range is its plane's, every weave point's.
    let lo = weft.iter().cloned().fold(f32::INFINITY, f32::min);
    let hi = weft.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let fit = &r["fit"];
    assert_eq!(fit["plane"].as_u64(), Some(1), "{r}");
    let near = |v: &serde_json::Value, want: f32| {
        (v.as_f64().unwrap() as f32 - want).abs() <= 1e-6 + 1e-4 * want.abs()
    };
    assert!(
        near(&fit["min"], lo) && near(&fit["max"], hi),
        "the legend reads {}..{}, the client decodes {lo}..{hi}",
        fit["min"],
        fit["max"]
    );
    let legend = &r["legend"];
    assert_eq!(legend["visible"].as_bool(), Some(true), "{r}");
    assert_eq!(
        legend["title"].as_str(),
        Some("strain along the weft (%)"),
        "{r}"
    );
    assert_eq!(
        legend["max"].as_str(),
        Some(format!("{:.2}", 100.0 * hi).as_str()),
        "{r}"
    );
    server.shutdown().await
}

/// Every command the designer's controls send, in the order the script
/// uses them.
const DESIGNER_SENT: [&str; 11] = [
    "RemoveFabric",
    "CreateFabric",
    "SetWind",
    "Pause",
    "Step",
    "Resume",
    "EditWeave",
    "Tear",
    "Reset",
    "Pin",
    "MovePin",
];

/// The watcher heard the browser's edits as events naming it, every
/// control's command among them, and none from the read-only page; it
/// also followed the tear. Returns the most links it knew torn at once.
async fn the_watcher_heard_the_designer_only(
    watcher: &mut twill_client::Client,
    fabric: u32,
) -> Result<usize> {
    let mut heard = Vec::new();
    let mut most_torn = 0;
    while let Some(m) = watcher.next_within(Duration::from_millis(200)).await? {
        if let Some(f) = watcher.fabrics.get(&fabric) {
            most_torn = most_torn.max(f.torn_warp.len() + f.torn_weft.len());
        }
        if let Some(Body::Event(e)) = m.body
            && let Some(twill_proto::v1::event::What::Command(c)) = e.what
            && let Some(command) = c.command
        {
            let name = format!("{command:?}");
            let name = name.split('(').next().unwrap_or_default().to_owned();
            heard.push((e.client_name, name));
        }
    }
    for command in DESIGNER_SENT {
        assert!(
            heard.iter().any(|(n, c)| n == "designer" && c == command),
            "no {command} from the designer: {heard:?}"
        );
    }
    assert!(
        heard.iter().all(|(n, _)| n != "guest"),
        "the viewer page changed nothing: {heard:?}"
    );
    Ok(most_torn)
}

/// What the controls set, as a client joining now sees it: the breeze of
/// the sliders, the denim preset, the WIF's draft as the importer reads
/// the same file, running (not paused), nothing torn after the reset.
async fn the_controls_reached_the_server(
    server: &twill_server::serve::Running,
    fabric: u32,
    r: &serde_json::Value,
    root: &Path,
) -> Result<()> {
    let check = viewer(server, "controls").await?;
    let w = &check.welcome;
    assert!(!w.paused, "resumed");
    let wind = w.wind.context("the wind")?;
    let v = wind.velocity.context("the wind's velocity")?;
    // 0.5 m/s from 90°: along +x.
    assert!(
        (v.x - 0.5).abs() < 1e-6 && v.y == 0.0 && v.z.abs() < 1e-6,
        "{v:?}"
    );
    assert!((wind.gust_amplitude - 0.2).abs() < 1e-6, "{wind:?}");
    let f = w
        .fabrics
        .iter()
        .find(|f| f.fabric_id == fabric)
        .context("the browser's fabric")?;
    assert_eq!(f.preset, "denim-twill");
    assert_eq!(w.fabrics.len(), 1, "the old fabric was removed");
    let text = std::fs::read_to_string(root.join("server/sim/tests/data/wif/over-counts.wif"))?;
    let wif = twill_sim::import_wif(&text)?;
    assert!(!wif.warnings.is_empty(), "the file is read leniently");
    let d = f.draft.as_ref().context("the draft")?;
    assert_eq!(
        (d.ends as usize, d.picks as usize),
        (wif.draft.ends(), wif.draft.picks())
    );
    assert_eq!(
        (r["draft"]["ends"].as_u64(), r["draft"]["picks"].as_u64()),
        (Some(d.ends as u64), Some(d.picks as u64))
    );
    let torn = f.torn.clone().unwrap_or_default();
    assert!(
        torn.warp.is_empty() && torn.weft.is_empty(),
        "reset: {torn:?}"
    );
    Ok(())
}

/// A fresh client: one new pin, at the clicked point, held where it was
/// dragged.
async fn the_pin_holds_where_the_drag_left_it(
    server: &twill_server::serve::Running,
    fabric: u32,
    pins_before: usize,
    (s, t): (u32, u32),
    drag: [f32; 3],
) -> Result<()> {
    let mut check = viewer(server, "check").await?;
    let f = check
        .welcome
        .fabrics
        .iter()
        .find(|f| f.fabric_id == fabric)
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
    check.ok(cmd::subscribe_all(0.0)).await?;
    // Frames from the tick this client joined at (a late joiner's first
    // keyframe may be up to a second older).
    check.frame_at(fabric, check.welcome.tick).await?;
    let mut worst = 0.0f32;
    for _ in 0..30 {
        check.next_frame(fabric).await?;
        // Pieces cut loose fall without a floor, so the frame's grid box (and
        // the quantization step) grows: compare against the frame's bound.
        let fr = check.fabrics[&fabric].last_frame.as_ref().unwrap();
        let v3 =
            |v: &Option<twill_proto::v1::Vec3>| v.as_ref().map_or([0.0; 3], |v| [v.x, v.y, v.z]);
        let bound = twill_proto::codec::Grid {
            min: v3(&fr.grid_min),
            max: v3(&fr.grid_max),
        }
        .error_bound();
        let slack = (bound[0].powi(2) + bound[1].powi(2) + bound[2].powi(2)).sqrt();
        worst = worst.max(dist(check.fabrics[&fabric].point(s, t).unwrap(), drag) - slack);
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
