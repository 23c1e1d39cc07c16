//! `twill export` checked by real readers: the Khronos glTF validator (npm
//! `gltf-validator`) for `.glb`, trimesh (PyPI) for `.obj`. Both are
//! installed by `scripts/test`.

use std::path::PathBuf;
use std::process::Command;

fn checks_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/export")
}

/// The Khronos validator's report on the `.glb` at `path`, which must have
/// neither error nor warning.
fn validated(path: &std::path::Path) -> serde_json::Value {
    let report = json_lines(
        Command::new("node")
            .arg(checks_dir().join("validate.mjs"))
            .arg(path),
        "node (gltf-validator)",
    );
    let r = report[0].clone();
    assert_eq!(r["numErrors"], 0, "{r}");
    assert_eq!(r["numWarnings"], 0, "{r}");
    r
}

/// `twill ARGS… OUT`, which must succeed: its stdout.
fn twill(args: &[&str], out: &std::path::Path) -> String {
    let output = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args(args)
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

/// Run `twill export` and return (triangles, strips, vertices) it reports.
fn export(scale: &str, out: &std::path::Path) -> (usize, usize, usize) {
    let stdout = twill(&["export", "--scale", scale, "--size", "16", "--out"], out);
    // "wrote PATH: T triangles, S line strips, V vertices"
    let numbers: Vec<usize> = stdout
        .rsplit(':')
        .next()
        .unwrap()
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    (numbers[0], numbers[1], numbers[2])
}

/// What `twill export --size 16` must hold at `scale`, worked out here
/// from the documented tessellation (`tessellate::Options` defaults: 4
/// curve samples a link along a yarn, 6 sides a tube, 8 fibers a yarn of
/// 8 samples a link) over the untorn 16×16 pair fabric, not read from the
/// tool: (triangles, line strips, vertices).
fn expected(scale: &str) -> (usize, usize, usize) {
    let (m, links) = (16, 15);
    let yarns = 2 * m; // 16 weft and 16 warp
    match scale {
        // A vertex per weave point, two triangles per cell.
        "panel" => (2 * links * links, 0, m * m),
        // Per yarn 15·4 + 1 samples of 6 vertices, 60 segments of 12 triangles.
        "yarn" => (yarns * 60 * 12, 0, yarns * (links * 4 + 1) * 6),
        // Per yarn 8 fiber strips of 15·8 + 1 vertices.
        "fiber" => (0, yarns * 8, yarns * 8 * (links * 8 + 1)),
        _ => unreachable!("{scale}"),
    }
}

fn json_lines(cmd: &mut Command, what: &str) -> Vec<serde_json::Value> {
    let output = cmd.output().unwrap_or_else(|e| {
        panic!("{what} did not start ({e}); run scripts/test, which installs it")
    });
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{what} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn glb_exports_pass_the_khronos_validator_at_every_scale() {
    let dir = std::env::temp_dir().join(format!("twill-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    assert!(
        checks_dir().join("node_modules/gltf-validator").exists(),
        "the glTF validator is not installed: run scripts/test"
    );
    for scale in ["panel", "yarn", "fiber"] {
        let path = dir.join(format!("{scale}.glb"));
        let (triangles, strips, vertices) = expected(scale);
        assert_eq!(
            export(scale, &path),
            (triangles, strips, vertices),
            "{scale}: what the tool says it wrote"
        );
        let report = json_lines(
            Command::new("node")
                .arg(checks_dir().join("validate.mjs"))
                .arg(&path),
            "node (gltf-validator)",
        );
        assert_eq!(report.len(), 1);
        let r = &report[0];
        assert_eq!(r["numErrors"], 0, "{scale}: {r}");
        assert_eq!(r["numWarnings"], 0, "{scale}: {r}");
        assert_eq!(
            r["totalVertexCount"].as_u64().unwrap() as usize,
            vertices,
            "{scale}: {r}"
        );
        assert_eq!(
            r["totalTriangleCount"].as_u64().unwrap() as usize,
            triangles,
            "{scale}: {r}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn obj_exports_load_in_trimesh() {
    let dir = std::env::temp_dir().join(format!("twill-export-obj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for scale in ["panel", "yarn"] {
        let path = dir.join(format!("{scale}.obj"));
        let (triangles, strips, vertices) = expected(scale);
        assert_eq!(
            export(scale, &path),
            (triangles, strips, vertices),
            "{scale}: what the tool says it wrote"
        );
        let report = json_lines(
            Command::new("python3")
                .arg(checks_dir().join("check_obj.py"))
                .arg(&path),
            "python3 (trimesh)",
        );
        assert_eq!(
            report[0]["faces"].as_u64().unwrap() as usize,
            triangles,
            "{scale}: {}",
            report[0]
        );
        assert_eq!(
            report[0]["vertices"].as_u64().unwrap() as usize,
            vertices,
            "{scale}: {}",
            report[0]
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn export_refuses_unknown_formats_and_scenarios() {
    let out = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args(["export", "--out", "/tmp/fabric.stl"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("use .glb or .obj"));
    let out = Command::new(env!("CARGO_BIN_EXE_twill"))
        .args([
            "export",
            "no-such-scenario.toml",
            "--out",
            "/tmp/fabric.glb",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-scenario.toml"));
}

/// `twill export server/scenarios/NAME --scale panel --out PATH`, which
/// must succeed: its standard output.
fn export_scenario(name: &str, path: &std::path::Path) -> String {
    export_scenario_file(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
        path,
    )
}

/// `twill export SCENARIO --scale panel --out PATH`, its stdout.
fn export_scenario_file(scenario: &std::path::Path, path: &std::path::Path) -> String {
    let scenario = scenario.to_str().expect("a UTF-8 path");
    twill(&["export", scenario, "--scale", "panel", "--out"], path)
}

#[test]
fn a_scenario_exports_every_fabric_at_its_end() {
    let path = std::env::temp_dir().join(format!("twill-tie-{}.glb", std::process::id()));
    let stdout = export_scenario("tie.toml", &path);
    // Both blades, whole: 2·17·79 + 2·9·69 triangles, 18·80 + 10·70 vertices.
    assert!(
        stdout.contains("3928 triangles") && stdout.contains("2140 vertices"),
        "{stdout}"
    );
    assert_eq!(&std::fs::read(&path).unwrap()[..4], b"glTF");
    std::fs::remove_file(&path).ok();
}

#[test]
fn a_try_on_scenario_exports_the_body_as_its_own_node() {
    let dir = std::env::temp_dir().join(format!("twill-tryon-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tryon.glb");
    let stdout = export_scenario("square.toml", &path);
    assert!(stdout.contains("1 bodies"), "{stdout}");
    // The Khronos validator reads it whole.
    let report = Command::new("node")
        .arg(checks_dir().join("validate.mjs"))
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stdout)
    );
    // Two named nodes: the fabric and the mannequin, the mannequin's mesh
    // the one `twill body --mannequin` builds.
    let glb = gltf::Gltf::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let names: Vec<_> = glb
        .nodes()
        .map(|n| n.name().unwrap_or("").to_owned())
        .collect();
    assert_eq!(names, ["fabrics", "mannequin"]);
    let body = glb.nodes().nth(1).unwrap().mesh().unwrap();
    let tris = body.primitives().next().unwrap().indices().unwrap().count() / 3;
    let mannequin = twill_sim::body::mannequin::mesh(twill_sim::body::mannequin::CELL_M).unwrap();
    assert_eq!(tris, mannequin.triangles.len());
    std::fs::remove_dir_all(&dir).ok();
}

/// `twill body --mannequin --out F.glb` writes the mannequin skinned
/// (JOINTS_0, WEIGHTS_0, a node per joint, inverse bind matrices), and
/// the Khronos validator finds neither error nor warning in it.
#[test]
fn the_skinned_mannequin_passes_the_khronos_validator() {
    let dir = std::env::temp_dir().join(format!("twill-skinned-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mannequin.glb");
    let stdout = twill(
        &[
            "body",
            "--mannequin",
            "--mannequin-cell-m",
            "0.012",
            "--json",
            "--out",
        ],
        &path,
    );
    let info: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(info["joints"].as_array().unwrap().len(), 17, "{info}");
    validated(&path);
    // Read back, it is skinned with the same joints.
    let (_, _, _, skin) =
        twill_server::body::read_skinned_body(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(skin.unwrap().joints.len(), 17);
    std::fs::remove_dir_all(&dir).ok();
}

/// A scenario that poses its body (`PoseBody` by joint rotation, the
/// mannequin's own skin) exports the body as posed: the left arm raised
/// 90° reaches out past the rest pose's hand.
#[test]
fn a_posed_body_is_exported_as_posed() {
    let dir = std::env::temp_dir().join(format!("twill-posed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("raised.toml");
    std::fs::write(
        &scenario,
        r#"name = "raised arm"
seconds = 0.1

[[body]]
name = "mannequin"
mannequin = true

[[command]]
add_collider = { collider = { mesh = { body = "mannequin" }, thickness_m = 0.001, friction = 0.5 } }

[[command]]
pose_body = { collider_id = 1, joints = { joints = [ { joint = "upper_arm.L", rotation = { x = 0.0, y = 0.0, z = 0.70710677, w = 0.70710677 } } ] } }

[[command]]
create_fabric = { name = "square", warp_count = 16, weft_count = 16, spacing_m = 0.01, placement = { kind = "PLACEMENT_KIND_FLAT", origin = { x = -0.08, y = 1.8, z = 0.08 } } }
"#,
    )
    .unwrap();
    let path = dir.join("raised.glb");
    export_scenario_file(&scenario, &path);
    let glb = gltf::Gltf::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let node = glb.nodes().find(|n| n.name() == Some("mannequin")).unwrap();
    let prim = node.mesh().unwrap().primitives().next().unwrap();
    let blob = glb.blob.as_deref();
    let reader = prim.reader(|_| blob);
    let reach = reader
        .read_positions()
        .unwrap()
        .map(|p| p[0])
        .fold(f32::NEG_INFINITY, f32::max);
    let rest = twill_sim::body::mannequin::mesh(twill_sim::body::mannequin::CELL_M).unwrap();
    let rest_reach = rest
        .positions
        .iter()
        .map(|p| p.x)
        .fold(f32::NEG_INFINITY, f32::max);
    assert!(
        reach > rest_reach + 0.3,
        "the left hand reaches x {reach} m posed, {rest_reach} m at rest"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `twill pattern --out` writes the pattern's panels flat where it places
/// them, each cut to its outline: the Khronos validator finds nothing
/// wrong, and there are two triangles for each intact cell of the panels'
/// lattices (the skirt's curved waist followed, nothing past it drawn).
#[test]
fn pattern_panels_export_cut_to_their_outlines() {
    let skirt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/sim/tests/data/patterns/skirt.json"
    );
    let dir = std::env::temp_dir().join(format!("twill-panels-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("skirt.glb");
    twill(&["pattern", skirt, "--spacing-mm", "5", "--out"], &path);
    let r = validated(&path);
    let pattern =
        twill_sim::pattern::parse_pattern(&std::fs::read_to_string(skirt).unwrap()).unwrap();
    let cotton = twill_sim::preset("cotton-plain").unwrap();
    let cells: u64 = (pattern.panels.iter())
        .map(|p| {
            let spec = p.fabric(pattern.units_in_meter, &cotton, 5e-3).unwrap();
            let (m, n) = (spec.warp_count, spec.weft_count);
            let solver =
                twill_sim::CpuSolver::new(spec, twill_sim::Model::Pair, Default::default())
                    .unwrap();
            let conn = twill_sim::Solver::connectivity(&solver);
            (0..n - 1)
                .flat_map(|t| (0..m - 1).map(move |s| (s, t)))
                .filter(|&(s, t)| conn.cell_intact(s, t))
                .count() as u64
        })
        .sum();
    assert!(cells > 0 && cells < 2 * 100 * 120, "{cells} cells");
    assert_eq!(r["totalTriangleCount"].as_u64(), Some(2 * cells), "{r}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `twill drape` writes the sewn skirt with its fit map: the Khronos
/// validator passes it (fit attributes and all), and reading it back with
/// the gltf crate gives one value of each attribute per vertex, the same
/// as the `--json` figures' extremes.
#[test]
fn a_draped_garment_exports_its_fit_map_as_vertex_attributes() {
    let skirt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../clients/patterns/skirt-2panel.json"
    );
    let dir = std::env::temp_dir().join(format!("twill-drape-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("skirt.glb");
    let stdout = twill(
        &[
            "drape",
            skirt,
            "--mannequin",
            "--seconds",
            "1.5",
            "--json",
            "--out",
        ],
        &path,
    );
    let figures: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    for key in [
        "panels",
        "seams",
        "particles",
        "seconds_simulated",
        "wall_s",
        "seam_gap_max_m",
        "penetration_max_m",
        "kinetic_energy_j",
    ] {
        assert!(figures[key].is_number(), "{key} missing: {figures}");
    }
    assert_eq!(
        (figures["panels"].as_u64(), figures["seams"].as_u64()),
        (Some(2), Some(4))
    );
    assert!(figures["penetration_max_m"].as_f64().unwrap() >= 0.0);
    let r = validated(&path);
    assert_eq!(r["numWarnings"].as_u64(), Some(0), "{r}");
    let doc = gltf::Gltf::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let blob = doc.blob.clone().expect("a GLB's binary chunk");
    let garment = doc.meshes().next().unwrap().primitives().next().unwrap();
    let vertices = garment.get(&gltf::Semantic::Positions).unwrap().count();
    assert_eq!(vertices as u64, figures["weave_points"].as_u64().unwrap());
    let read = |name: &str| -> Vec<f32> {
        let a = garment
            .get(&gltf::Semantic::Extras(name.into()))
            .unwrap_or_else(|| panic!("no _{name}"));
        let view = a.view().unwrap();
        let bytes = &blob[view.offset() + a.offset()..][..4 * a.count()];
        bytemuck::pod_collect_to_vec(bytes)
    };
    for name in [
        "STRAIN_WARP",
        "STRAIN_WEFT",
        "STRAIN_BIAS",
        "PRESSURE",
        "GAP",
    ] {
        assert_eq!(read(name).len(), vertices, "_{name}");
    }
    let max = |v: Vec<f32>| v.into_iter().fold(0.0f32, f32::max) as f64;
    let close =
        |a: f64, b: &serde_json::Value| (a - b.as_f64().unwrap()).abs() < 1e-6 * a.abs().max(1.0);
    assert!(close(max(read("STRAIN_WEFT")), &figures["strain_weft_max"]));
    assert!(close(max(read("PRESSURE")), &figures["pressure_max_pa"]));
    // Worn on the body: much of it touching, pressed where it touches.
    let gap = read("GAP");
    let touching = gap.iter().filter(|&&g| g < 1e-3).count();
    assert!(
        touching > vertices / 10,
        "{touching} of {vertices} touch the body"
    );
    assert!(max(read("PRESSURE")) > 0.0);
    std::fs::remove_dir_all(&dir).ok();
}
