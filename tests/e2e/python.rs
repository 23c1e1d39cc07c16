//! The Python client (Google's protobuf runtime and the `websockets`
//! package, its own frame decoder) against the real server: a second
//! protobuf implementation checks our wire format and our frame encoding.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, ensure};
use twill_e2e::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_python_example_pins_tears_and_decodes_frames() -> Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned();
    let python = root.join("clients/python");
    let generate = Command::new("python3")
        .arg(python.join("generate.py"))
        .status()
        .context("running python3 (scripts/test installs clients/python/requirements.txt)")?;
    ensure!(generate.success(), "generate.py failed");

    let server = start(config()).await?;
    let url = url(&server, EDITOR, "py");
    let out = tokio::task::spawn_blocking(move || {
        Command::new("python3")
            .arg(python.join("example.py"))
            .arg(&url)
            .args(["--seconds", "2", "--json"])
            .output()
    })
    .await??;
    let stdout = String::from_utf8_lossy(&out.stdout);
    ensure!(
        out.status.success(),
        "example.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .with_context(|| format!("summary line in {stdout}"))?;
    let num = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    // At 30 Hz for 2 s.
    assert!(num("frames") >= 40.0, "{summary}");
    assert!(num("keyframes") >= 1.0, "{summary}");
    // Python decoded the corner where the pin holds it: within the last
    // frame's grid error (half a 16-bit step per axis, µm over the demo's
    // box) and 1e-5 m the solver may leave a pinned pair of particles
    // (measured: none beyond the grid's).
    assert!(
        num("pinned_corner_error_m") < num("grid_error_bound_m") + 1e-5,
        "{summary}"
    );
    assert!(
        num("torn_by_cut") >= 16.0,
        "the cut crosses the 16-wide demo fabric: {summary}"
    );
    assert!(
        num("torn_known") >= num("torn_by_cut"),
        "LinkEdits followed: {summary}"
    );
    assert!(num("last_tick") > num("pin_ack_tick"), "{summary}");
    let metrics = server.metrics();
    assert!(
        metrics.contains("twill_commands_rejected_total 0"),
        "the Python client's commands were all accepted:\n{metrics}"
    );
    server.shutdown().await
}
