//! The `twill` binary's benchmark and demo commands, run as a user runs them.

use std::process::Command;

fn twill(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args(args)
        .output()
        .expect("run twill");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `--json` output: one object per line.
fn json_lines(stdout: &str) -> Vec<serde_json::Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON object per line"))
        .collect()
}

#[test]
fn bench_json_prints_one_object_per_measurement_with_the_documented_fields() {
    let (ok, stdout, stderr) = twill(&[
        "bench",
        "--sizes",
        "8,12",
        "--models",
        "pair,single",
        "--threads",
        "1,2",
        "--seconds",
        "0.05",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let rows = json_lines(&stdout);
    assert_eq!(rows.len(), 2 * 2 * 2, "sizes × threads × models:\n{stdout}");
    for row in &rows {
        for field in [
            "model",
            "backend",
            "size",
            "threads",
            "substeps_per_s",
            "particle_updates_per_s",
            "pair_single_ratio",
        ] {
            assert!(row.get(field).is_some(), "{field} missing in {row}");
        }
        let species = if row["model"] == "pair" { 2.0 } else { 1.0 };
        let size = row["size"].as_f64().unwrap();
        let substeps = row["substeps_per_s"].as_f64().unwrap();
        assert!(substeps > 0.0);
        let updates = row["particle_updates_per_s"].as_f64().unwrap();
        assert!(
            (updates - substeps * species * size * size).abs() <= 1e-6 * updates,
            "updates = substeps × particles: {row}"
        );
    }
}

/// The bench's documented setup, built here: a `size`² cotton curtain,
/// 4 mm, hanging from its top edge, untearable, in a gusting 2 m/s wind.
fn bench_setup(size: usize) -> (twill_sim::FabricSpec, twill_sim::Scene) {
    use twill_sim::*;
    let mut spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), size, size, 4e-3)
        .with_placement(Placement::hanging(glam::Vec3::new(0.0, 2.0, 0.0)));
    spec.material.weft.tear_strain = f32::INFINITY;
    spec.material.warp.tear_strain = f32::INFINITY;
    let scene = Scene {
        wind: Wind {
            velocity: glam::Vec3::new(0.0, 0.0, 2.0),
            gust_amplitude: 0.5,
            gust_frequency_hz: 0.5,
            turbulence: 0.2,
            turbulence_scale_m: 0.3,
        },
        colliders: Vec::new(),
        motions: Vec::new(),
        poses: Vec::new(),
    };
    (spec, scene)
}

/// Substeps per second of `s` in `scene`, by the test's own clock: 5
/// ticks of warm-up, then at least 10 ticks and 0.3 s.
fn own_rate(s: &mut dyn twill_sim::Solver, scene: &twill_sim::Scene) -> f64 {
    s.pin_edge(twill_sim::Edge::First).unwrap();
    for _ in 0..5 {
        s.tick(scene);
    }
    let start = std::time::Instant::now();
    let mut ticks = 0;
    while ticks < 10 || start.elapsed().as_secs_f64() < 0.3 {
        s.tick(scene);
        ticks += 1;
    }
    ticks as f64 * s.params().substeps as f64 / start.elapsed().as_secs_f64()
}

/// The pair model on the CPU, on `threads` threads, timed here.
fn own_substeps_per_s(size: usize, threads: usize) -> f64 {
    let (spec, scene) = bench_setup(size);
    let mut s =
        twill_sim::CpuSolver::new(spec, twill_sim::Model::Pair, Default::default()).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| own_rate(&mut s, &scene))
}

/// Whether `bench` (the tool's figure) is within 5× either way of `own`
/// (the test's timing of the same work): a shared 2-core machine is
/// noisy, and a bench that counted ticks as substeps, or timed its
/// warm-up, is 8× or more off.
fn agrees(bench: f64, own: f64) -> bool {
    (0.2..5.0).contains(&(bench / own))
}

/// The bench's one-thread figure against the test's own timing of the
/// same work.
#[test]
fn bench_figures_match_a_timing_taken_here() {
    let (ok, stdout, stderr) = twill(&[
        "bench",
        "--sizes",
        "24",
        "--models",
        "pair",
        "--threads",
        "1",
        "--seconds",
        "0.3",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let row: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    let bench = row["substeps_per_s"].as_f64().unwrap();
    let own = own_substeps_per_s(24, 1);
    assert!(
        agrees(bench, own),
        "the bench says {bench:.0} substeps/s, timed here {own:.0}"
    );
}

#[test]
fn bench_refuses_what_it_cannot_run() {
    let (ok, _, stderr) = twill(&["bench", "--models", "triple", "--seconds", "0.01"]);
    assert!(!ok);
    assert!(stderr.contains("unknown model"), "{stderr}");
    let (ok, _, stderr) = twill(&["bench", "--backend", "tpu", "--seconds", "0.01"]);
    assert!(!ok);
    assert!(stderr.contains("expected cpu or gpu"), "{stderr}");
}

/// `--backend gpu` (llvmpipe here): a GPU row and the CPU row run
/// alongside it, per model, with their ratio.
#[test]
fn bench_runs_the_gpu_backend_against_the_cpu_alongside() {
    let (ok, stdout, stderr) = twill(&[
        "bench",
        "--backend",
        "gpu",
        "--sizes",
        "16",
        "--seconds",
        "0.05",
        "--json",
    ]);
    if !ok && stderr.contains("reports none") && std::env::var_os("TWILL_REQUIRE_GPU").is_none() {
        eprintln!("skipped: {stderr}");
        return;
    }
    assert!(ok, "{stderr}");
    let rows: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 4, "pair and single, gpu and cpu: {stdout}");
    for pair in rows.chunks(2) {
        let (gpu, cpu) = (&pair[0], &pair[1]);
        assert_eq!(gpu["backend"], "gpu");
        assert_eq!(cpu["backend"], "cpu");
        assert_eq!(gpu["model"], cpu["model"]);
        let (g, c) = (
            gpu["substeps_per_s"].as_f64().unwrap(),
            cpu["substeps_per_s"].as_f64().unwrap(),
        );
        let ratio = gpu["gpu_cpu_ratio"].as_f64().unwrap();
        assert!((ratio - g / c).abs() <= 1e-9 * ratio, "{gpu}");
        if gpu["model"] != "pair" {
            continue;
        }
        // Each side of the ratio against the same work timed here: the
        // GPU solver on the same adapter, the CPU one on every core.
        let (spec, scene) = bench_setup(16);
        let ctx = twill_sim::GpuContext::new(twill_sim::AdapterPolicy::AllowSoftware).unwrap();
        let mut s =
            twill_sim::GpuSolver::new(ctx, spec, twill_sim::Model::Pair, Default::default())
                .unwrap();
        let own_gpu = own_rate(&mut s, &scene);
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let own_cpu = own_substeps_per_s(16, cores);
        assert!(
            agrees(g, own_gpu),
            "GPU: the bench says {g:.0} substeps/s, timed here {own_gpu:.0}"
        );
        assert!(
            agrees(c, own_cpu),
            "CPU: the bench says {c:.0} substeps/s, timed here {own_cpu:.0}"
        );
    }
    // llvmpipe has timestamp queries: GPU time per substep is reported.
    assert!(
        rows[0]["gpu_ms_per_substep"]
            .as_f64()
            .is_some_and(|ms| ms > 0.0),
        "{}",
        rows[0]
    );
}

/// `twill wif` prints a lenient file's drawdown and each of its warnings,
/// writes the PNG, reads Latin-1, and refuses what has no reading by
/// section and key with exit status 1.
#[test]
fn wif_prints_the_drawdown_and_warnings_and_refuses_by_section() {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/sim/tests/data/wif");
    let dir = std::env::temp_dir().join(format!("twill-wif-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("over.png");
    let (ok, stdout, stderr) = twill(&[
        "wif",
        &format!("{data}/over-counts.wif"),
        "--png",
        png.to_str().unwrap(),
        "--cell",
        "3",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("6 ends × 6 picks, tie-up and treadling (3 warnings)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("warning: [WEAVING] Shafts: 4, but the file uses 6: read as 6"),
        "{stdout}"
    );
    // A 3/3 twill: pick 1 lifts shafts 1-3, so ends 1-3 are up.
    assert!(stdout.contains("\n###...\n.###..\n"), "{stdout}");
    let decoded = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()))
        .read_info()
        .unwrap();
    assert_eq!((decoded.info().width, decoded.info().height), (18, 18));

    // The same file in Latin-1, with an accented note.
    let mut latin = b"; tiss\xe9 par un m\xe9tier\n".to_vec();
    latin.extend(std::fs::read(format!("{data}/over-counts.wif")).unwrap());
    let latin_path = dir.join("latin.wif");
    std::fs::write(&latin_path, latin).unwrap();
    let (ok, stdout, stderr) = twill(&["wif", latin_path.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("warning: not UTF-8: read as Latin-1"),
        "{stdout}"
    );

    let (ok, _, stderr) = twill(&["wif", &format!("{data}/no-drive.wif")]);
    assert!(!ok);
    assert!(
        stderr.contains("refused: WIF [TREADLING]: missing"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn demo_runs_for_a_simulated_second() {
    let (ok, stdout, stderr) = twill(&["demo", "--size", "16", "--seconds", "1"]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("t=   1.0s"), "{stdout}");
}

#[test]
fn render_draws_the_swatch_at_three_scales() {
    let dir = std::env::temp_dir().join(format!("twill-render-{}", std::process::id()));
    let (ok, stdout, stderr) = twill(&[
        "render",
        "--out-dir",
        dir.to_str().unwrap(),
        "--width",
        "160",
        "--height",
        "120",
    ]);
    assert!(ok, "{stderr}");
    for name in ["panel", "yarn", "fiber"] {
        let bytes = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}.png is a PNG");
        // "wrote DIR/NAME.png (P% covered)": the fabric fills part of the frame.
        let line = stdout
            .lines()
            .find(|l| l.contains(&format!("{name}.png")))
            .unwrap();
        let covered: f32 = line
            .rsplit('(')
            .next()
            .unwrap()
            .trim_end_matches("% covered)")
            .parse()
            .unwrap();
        assert!(
            covered > 10.0,
            "{name}: only {covered}% of the picture is fabric"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `twill serve` on port 0: prints its address and the demo tokens, answers
/// /healthz and /metrics, and exits cleanly on SIGTERM.
#[test]
fn serve_prints_its_address_and_stops_on_sigterm() {
    use std::io::{BufRead, BufReader, Read, Write};
    let mut child = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--demo-size",
            "8",
            "--editor-token",
            "e1",
            "--viewer-token",
            "v1",
        ])
        .env("TWILL_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start twill serve");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = first
        .strip_prefix("twill listening on http://")
        .unwrap_or_else(|| panic!("first line {first:?}"))
        .to_owned();
    let second = lines.next().unwrap().unwrap();
    assert!(
        second.contains("viewer token v1") && second.contains("editor token e1"),
        "{second}"
    );
    let get = |path: &str| {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        out
    };
    assert!(get("/healthz").ends_with("ok\n"));
    // The demo session ticks at 60 Hz.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let metrics = get("/metrics");
    for name in [
        "twill_sessions 1",
        "twill_particles 128",
        "twill_tick_duration_seconds_bucket",
        "twill_frames_dropped_total",
        "twill_bytes_out_total",
        "twill_commands_accepted_total 3",
    ] {
        assert!(metrics.contains(name), "{name} missing from\n{metrics}");
    }
    let ticks: f64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("twill_ticks_total "))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(ticks >= 15.0, "{ticks} ticks in 0.5 s");
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status}");
}

#[test]
fn serve_refuses_a_bad_config_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("twill-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "tick_rate_hz = 1000.0\n").unwrap();
    let (ok, _, err) = twill(&[
        "serve",
        "--addr",
        "127.0.0.1:0",
        "--config",
        path.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("tick_rate_hz"), "{err}");
}

#[test]
fn lab_prints_a_json_line_per_preset_direction_and_spacing() {
    let (ok, stdout, stderr) = twill(&[
        "lab",
        "--preset",
        "silk-satin,denim-twill",
        "--test",
        "tensile",
        "--spacing-mm",
        "10",
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let rows = json_lines(&stdout);
    assert_eq!(rows.len(), 2 * 2, "presets × directions:\n{stdout}");
    let mut seen = Vec::new();
    for row in &rows {
        assert_eq!(row["test"], "tensile");
        assert_eq!(row["unit"], "%");
        assert_eq!(row["model"], "pair");
        assert_eq!(row["backend"], "cpu");
        assert_eq!(row["spacing_mm"], 10.0);
        assert!(row.get("measured").is_some(), "{row}");
        let preset = twill_sim::preset(row["preset"].as_str().unwrap()).unwrap();
        let dir = match row["direction"].as_str().unwrap() {
            "weft" => preset.material.weft,
            "warp" => preset.material.warp,
            d => panic!("direction {d}"),
        };
        // The target is the preset's EMT: 500 gf/cm over its tensile stiffness.
        let target = row["target"].as_f64().unwrap();
        let emt = 100.0 * 490.3 / dir.tensile_stiffness_n_per_m as f64;
        assert!((target - emt).abs() < 1e-3 * emt, "{target} vs {emt}");
        assert!(!row["curve"].as_array().unwrap().is_empty());
        seen.push((row["preset"].clone(), row["direction"].clone()));
    }
    seen.dedup();
    assert_eq!(seen.len(), 4, "{seen:?}");

    // The table names the test and each preset; --plot draws each result.
    let plots = std::env::temp_dir().join(format!("twill-lab-plots-{}", std::process::id()));
    let (ok, table, stderr) = twill(&[
        "lab",
        "--preset",
        "canvas-basket",
        "--test",
        "cantilever",
        "--spacing-mm",
        "10",
        "--direction",
        "warp",
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let svg = std::fs::read_to_string(plots.join("cantilever-canvas-basket-warp-10mm.svg"))
        .expect("the plot");
    assert!(svg.starts_with("<svg") && svg.contains("cantilever canvas-basket warp 10 mm"));
    assert!(
        svg.contains("<polyline"),
        "the curve and the shape are drawn"
    );
    let _ = std::fs::remove_dir_all(&plots);
    let row: Vec<&str> = table.lines().nth(1).unwrap().split_whitespace().collect();
    assert_eq!(
        row[..4],
        ["cantilever", "canvas-basket", "warp", "10.0mm"],
        "{table}"
    );

    for (args, named) in [
        (["lab", "--preset", "tweed"], "tweed"),
        (["lab", "--test", "drop"], "drop"),
        (["lab", "--spacing-mm", "0"], "--spacing-mm 0"),
    ] {
        let (ok, _, stderr) = twill(&args);
        assert!(!ok && stderr.contains(named), "{args:?}: {stderr}");
    }
}

#[test]
fn pattern_prints_panels_and_stitches_and_refuses_by_field() {
    let skirt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/sim/tests/data/patterns/skirt.json"
    );
    let (ok, stdout, stderr) = twill(&["pattern", skirt, "--json"]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["units_in_meter"], 100.0);
    let panels = v["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 2);
    assert_eq!(panels[0]["name"], "front");
    let area = panels[0]["area_m2"].as_f64().unwrap();
    assert!((area - 0.267333).abs() < 1e-4, "{area}");
    // Cut from a 5 mm lattice: 50 × 60 cm (and a curved waist) in 101 × 121
    // weave points, about the area's worth inside it.
    assert_eq!(panels[0]["lattice"], serde_json::json!([101, 121]));
    let points = panels[0]["weave_points"].as_f64().unwrap();
    assert!(
        (points - area / 25e-6).abs() < 0.05 * points,
        "{points} weave points"
    );
    assert_eq!(v["stitches"][1]["right_wrong"], true);
    assert_eq!(v["stitches"][0]["a"], "front[1]");

    let bad = std::env::temp_dir().join(format!("twill-bad-pattern-{}.json", std::process::id()));
    let text = std::fs::read_to_string(skirt)
        .unwrap()
        .replacen("\"edge\": 3", "\"edge\": 7", 1);
    std::fs::write(&bad, text).unwrap();
    let (ok, _, stderr) = twill(&["pattern", bad.to_str().unwrap()]);
    let _ = std::fs::remove_file(&bad);
    assert!(!ok && stderr.contains("stitches[0][1].edge"), "{stderr}");
}
