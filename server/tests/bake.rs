//! `twill bake`: the shipped scenarios recorded to `.rrd`, each checked by
//! Rerun's own tools: `rerun rrd verify` (the CLI of `rerun-sdk`, the same
//! version as our `rerun` crate) and a summary read with the Python SDK
//! (`tests/rerun/summarize_rrd.py`), against the fabrics the scenarios make.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// The `rerun` binary inside the `rerun-sdk` wheel (scripts/test installs it).
fn rerun_cli() -> PathBuf {
    let out = Command::new("python3")
        .args(["-c", "import rerun, pathlib; print(pathlib.Path(rerun.__file__).parent.parent / 'rerun_cli' / 'rerun')"])
        .output()
        .expect("python3 (scripts/test installs rerun-sdk)");
    assert!(
        out.status.success(),
        "rerun-sdk is not installed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

fn bake(scenario: &str, out: &Path, extra: &[&str]) -> String {
    bake_file(&root().join("server/scenarios").join(scenario), out, extra)
}

fn bake_file(scenario: &Path, out: &Path, extra: &[&str]) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_twill"))
        .arg("bake")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra)
        .output()
        .expect("run twill bake");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(
        run.status.success(),
        "twill bake {} failed:\n{stdout}\n{}",
        scenario.display(),
        String::from_utf8_lossy(&run.stderr)
    );
    stdout
}

fn verify(rrd: &Path) {
    let out = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .expect("run rerun rrd verify");
    assert!(
        out.status.success(),
        "rerun rrd verify {}:\n{}\n{}",
        rrd.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn summary(rrd: &Path) -> Value {
    let out = Command::new("python3")
        .arg(root().join("tests/rerun/summarize_rrd.py"))
        .arg(rrd)
        .output()
        .expect("run summarize_rrd.py");
    assert!(
        out.status.success(),
        "summarize_rrd.py {}:\n{}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("summary JSON")
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("twill-bake-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `(rows, min instances, max instances)` of one component of one entity.
fn column(s: &Value, entity: &str, component: &str) -> (u64, u64, u64) {
    let e = &s["entities"][entity];
    assert!(
        e.is_object(),
        "no entity {entity} in {}",
        s["entities"]
            .as_object()
            .map(|o| o.keys().cloned().collect::<Vec<_>>().join(", "))
            .unwrap_or_default()
    );
    let c = &e["columns"][component];
    assert!(c.is_object(), "{entity} has no {component}: {e}");
    (
        c["rows"].as_u64().unwrap(),
        c["min"].as_u64().unwrap(),
        c["max"].as_u64().unwrap(),
    )
}

#[test]
fn the_flag_recording_has_every_entity_with_its_counts() {
    let d = dir("flag");
    let rrd = d.join("flag.rrd");
    let glb = d.join("flag.glb");
    let stdout = bake("flag.toml", &rrd, &["--glb", glb.to_str().unwrap()]);
    assert!(stdout.contains("240 ticks"), "{stdout}");
    verify(&rrd);
    let s = summary(&rrd);
    assert_eq!(
        s["recordings"][0]["application_id"], "twill",
        "{}",
        s["recordings"]
    );

    // 48×32 pair fabric, 4 s at 60 Hz: every tick logged.
    let (ticks, points) = (240, 48 * 32);
    let (index_rows, _, _) = column(&s, "/world/fabrics/1/mesh", "Mesh3D:triangle_indices");
    for species in ["weft", "warp"] {
        assert_eq!(
            column(
                &s,
                &format!("/world/fabrics/1/{species}"),
                "Points3D:positions"
            ),
            (ticks, points, points),
            "{species}"
        );
        // Yarn colours with the topology only (the start, the cut).
        assert_eq!(
            column(
                &s,
                &format!("/world/fabrics/1/{species}"),
                "Points3D:colors"
            ),
            (index_rows, points, points),
            "{species}"
        );
    }
    let e = &s["entities"]["/world/fabrics/1/weft"];
    assert_eq!(e["ticks"], serde_json::json!([1, 240]), "{e}");
    assert_eq!(
        e["timelines"],
        serde_json::json!(["sim_time", "tick"]),
        "{e}"
    );

    // Panel mesh: a vertex per weave point; positions every tick, indices
    // only when the topology changes (the start, then the cut).
    let (rows, lo, hi) = column(&s, "/world/fabrics/1/mesh", "Mesh3D:vertex_positions");
    assert_eq!((rows, lo, hi), (ticks, points, points));
    let (_, _, full) = column(&s, "/world/fabrics/1/mesh", "Mesh3D:triangle_indices");
    assert!(
        (2..=10).contains(&index_rows),
        "topology logged {index_rows} times"
    );
    assert_eq!(full, 2 * 47 * 31, "triangles of the intact fabric");
    assert_eq!(
        column(&s, "/world/fabrics/1/mesh", "Mesh3D:vertex_normals").0,
        ticks
    );

    // Pinned left edge: 32 weave points.
    assert_eq!(
        column(&s, "/world/fabrics/1/pins", "Points3D:positions"),
        (ticks, 32, 32)
    );
    // The slit at 1 s: nothing torn before, the cut's links after.
    let (torn_rows, torn_min, torn_max) =
        column(&s, "/world/fabrics/1/torn", "LineStrips3D:strips");
    assert_eq!(
        (torn_rows, torn_min),
        (ticks, 0),
        "every tick, none torn before the cut"
    );
    assert!(
        torn_max >= 10,
        "the cut crosses the flag's weft links: {torn_max}"
    );
    let (_, cut_triangles, _) = column(&s, "/world/fabrics/1/mesh", "Mesh3D:triangle_indices");
    assert!(
        cut_triangles < 2 * 47 * 31,
        "no triangle spans a cut link: {cut_triangles}"
    );

    // The pole, the wind, the per-tick scalars.
    assert_eq!(
        column(&s, "/world/colliders/1", "Capsules3D:lengths").0,
        1,
        "logged once, never moved"
    );
    assert_eq!(column(&s, "/world/wind", "Arrows3D:vectors"), (ticks, 1, 1));
    for scalar in [
        "/stats/fabrics/1/kinetic_energy",
        "/stats/fabrics/1/max_strain/weft",
        "/stats/fabrics/1/max_strain/warp",
        "/stats/fabrics/1/links_torn",
        "/stats/tick_ms",
        "/stats/substep_ms",
    ] {
        assert_eq!(
            column(&s, scalar, "Scalars:scalars"),
            (ticks, 1, 1),
            "{scalar}"
        );
    }
    assert_eq!(
        s["entities"]["/world"]["static_rows"], 1,
        "view coordinates"
    );

    // The last frame as glTF.
    let bytes = std::fs::read(&glb).unwrap();
    assert_eq!(&bytes[..4], b"glTF");
}

#[test]
fn the_drape_and_tie_scenarios_record_their_colliders_and_both_pieces() {
    let d = dir("drape-tie");
    let drape = d.join("drape.rrd");
    bake(
        "drape.toml",
        &drape,
        &["--scale", "yarn", "--color-by", "strain", "--every", "2"],
    );
    verify(&drape);
    let s = summary(&drape);
    // 3 s at 60 Hz, every second tick; yarn scale: 64 weft + 64 warp runs.
    assert_eq!(
        column(&s, "/world/fabrics/1/weft", "Points3D:positions"),
        (90, 4096, 4096)
    );
    assert_eq!(
        column(&s, "/world/fabrics/1/weft", "Points3D:colors").0,
        90,
        "strain colours change every frame"
    );
    assert_eq!(
        column(&s, "/world/fabrics/1/yarns", "LineStrips3D:strips"),
        (90, 128, 128)
    );
    assert!(
        s["entities"]["/world/fabrics/1/mesh"].is_null(),
        "no mesh at yarn scale"
    );
    assert_eq!(
        column(&s, "/world/colliders/1", "Ellipsoids3D:half_sizes").0,
        1
    );
    assert_eq!(
        column(&s, "/world/colliders/2", "Boxes3D:half_sizes").0,
        1,
        "the floor"
    );

    let tie = d.join("tie.rrd");
    // Fiber scale is some 3 MB a frame: every 20th tick.
    bake("tie.toml", &tie, &["--scale", "fiber", "--every", "20"]);
    verify(&tie);
    let s = summary(&tie);
    assert_eq!(
        column(&s, "/world/fabrics/1/weft", "Points3D:positions"),
        (9, 18 * 80, 18 * 80)
    );
    assert_eq!(
        column(&s, "/world/fabrics/2/weft", "Points3D:positions"),
        (9, 10 * 70, 10 * 70)
    );
    // Fiber scale: 8 fibers per yarn, per yarn run.
    assert_eq!(
        column(&s, "/world/fabrics/1/fibers", "LineStrips3D:strips"),
        (9, 8 * (18 + 80), 8 * (18 + 80))
    );
    assert_eq!(
        column(&s, "/world/fabrics/2/fibers", "LineStrips3D:strips"),
        (9, 8 * (10 + 70), 8 * (10 + 70))
    );
    assert_eq!(column(&s, "/world/colliders/1", "Boxes3D:half_sizes").0, 1);
}

#[test]
fn bake_refuses_bad_scenarios_with_the_command_and_field() {
    let d = dir("bad");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "name = \"bad\"\nseconds = 1.0\n[[command]]\ncreate_fabric = { warp_count = 2, weft_count = 8 }\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_twill"))
        .arg("bake")
        .arg(&bad)
        .arg("--out")
        .arg(d.join("bad.rrd"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("command[0]") && stderr.contains("warp_count"),
        "{stderr}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_twill"))
        .arg("bake")
        .arg(root().join("server/scenarios/flag.toml"))
        .arg("--out")
        .arg(d.join("flag.txt"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains(".rrd"));
}

#[test]
fn single_model_particles_and_a_removed_fabric_are_recorded() {
    let d = dir("single");
    // JSON this time: the same ClientMessage mapping as TOML.
    let scenario = d.join("single.json");
    std::fs::write(
        &scenario,
        r#"{
            "name": "single and removal",
            "seconds": 1.0,
            "command": [
                {"create_fabric": {"warp_count": 12, "weft_count": 10, "placement": {"kind": "PLACEMENT_KIND_FLAT"}}},
                {"createFabric": {"warpCount": 8, "weftCount": 8, "model": "MODEL_SINGLE"}},
                {"at_s": 0.5, "remove_fabric": {"fabric_id": 1}}
            ]
        }"#,
    )
    .unwrap();
    let rrd = d.join("single.rrd");
    bake_file(&scenario, &rrd, &[]);
    verify(&rrd);
    let s = summary(&rrd);
    // The single model has one particle per weave point, on its own path.
    assert_eq!(
        column(&s, "/world/fabrics/2/particles", "Points3D:positions"),
        (60, 64, 64)
    );
    assert!(s["entities"]["/world/fabrics/2/weft"].is_null());
    // Fabric 1 is logged until it is removed at 0.5 s (the end of tick 30,
    // so before tick 31 is stepped), then cleared.
    let (rows, _, _) = column(&s, "/world/fabrics/1/weft", "Points3D:positions");
    assert_eq!(rows, 30, "ticks 1..=30");
    assert_eq!(column(&s, "/world/fabrics/1", "Clear:is_recursive").0, 1);
    assert_eq!(column(&s, "/stats/fabrics/1", "Clear:is_recursive").0, 1);
}

/// Every `REFRESH_FRAMES` (600) frames everything is logged again, so a
/// viewer that joins late or drops data gets the topology back: 1260
/// ticks of a fabric that never tears log its triangle indices, yarn
/// colours and collider at frames 1, 601 and 1201 (a count that does not
/// come from the recorder), positions every tick.
#[test]
fn everything_is_logged_again_every_600_frames() {
    let d = dir("refresh");
    let scenario = d.join("refresh.json");
    std::fs::write(
        &scenario,
        r#"{
            "name": "refresh",
            "seconds": 21.0,
            "command": [
                {"create_fabric": {"warp_count": 8, "weft_count": 8, "pin_edge": "EDGE_TOP",
                  "placement": {"kind": "PLACEMENT_KIND_HANGING", "origin": {"y": 1.0}}}},
                {"add_collider": {"collider": {"sphere": {"center": {"y": 0.3}, "radius": 0.1}}}}
            ]
        }"#,
    )
    .unwrap();
    let rrd = d.join("refresh.rrd");
    bake_file(&scenario, &rrd, &[]);
    verify(&rrd);
    let s = summary(&rrd);
    let mesh = "/world/fabrics/1/mesh";
    assert_eq!(column(&s, mesh, "Mesh3D:vertex_positions").0, 1260);
    assert_eq!(column(&s, mesh, "Mesh3D:triangle_indices").0, 3);
    assert_eq!(column(&s, "/world/fabrics/1/weft", "Points3D:colors").0, 3);
    assert_eq!(
        column(&s, "/world/colliders/1", "Ellipsoids3D:half_sizes").0,
        3
    );
}
