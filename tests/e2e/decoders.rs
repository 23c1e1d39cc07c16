//! The three frame decoders agree value for value. Frames of a real fabric
//! (denim twill, 70 × 64 weave points, hung from two corners, cut half way
//! across, then stepped), coded by the Rust codec as keyframe and delta with
//! every predictor, with planes long enough to be deflated in parallel
//! parts and short ones coded in one piece, and with rows that do not divide
//! a plane, are decoded by
//! the Python client (`clients/python/twill_client.py`) and by the browser
//! viewer's decoder (`clients/web/src/net.ts`, bundled for Node by the
//! viewer's own esbuild): each must give the values the Rust side coded.
//! The server sends one predictor; the others are in the contract too.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, ensure};
use glam::Vec3;
use serde_json::{Value, json};
use twill_proto::codec::{self, Grid};
use twill_sim::{
    CpuSolver, Cut, FabricSpec, Model, Pin, Placement, Scene, SimParams, Solver, preset,
};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// One case: (name, values, plane length, row length, predictor).
type Case = (String, Vec<i32>, usize, usize, u32);

fn cases() -> Result<Vec<Case>> {
    let (m, n) = (70, 64);
    let spec = FabricSpec::panel(&preset("denim-twill").unwrap(), m, n, 0.01)
        .with_placement(Placement::hanging(Vec3::new(-0.35, 1.2, 0.0)));
    let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::default())?;
    solver.pin(Pin::at(0, 0))?;
    solver.pin(Pin::at(m - 1, 0))?;
    let scene = Scene::default();
    let points = |s: &CpuSolver| -> Vec<[f32; 3]> {
        let p = s.particles();
        p.weft.iter().chain(&p.warp).map(|v| v.to_array()).collect()
    };
    for _ in 0..20 {
        solver.tick(&scene);
    }
    let y = solver.particles().point(m / 2, n / 2).y;
    solver.cut(&Cut::segment(
        Vec3::new(-0.3, y, 0.0),
        Vec3::new(0.0, y, 0.0),
    ))?;
    for _ in 0..10 {
        solver.tick(&scene);
    }
    let key_points = points(&solver);
    let grid = Grid::around(&key_points, 0.05);
    let key = grid.quantize(&key_points).context("key quantizes")?;
    for _ in 0..15 {
        solver.tick(&scene);
    }
    let now = grid.quantize(&points(&solver)).context("delta quantizes")?;
    let delta: Vec<i32> = now
        .iter()
        .zip(&key)
        .map(|(&a, &b)| a as i32 - b as i32)
        .collect();
    ensure!(
        delta.iter().any(|&d| d < 0) && delta.iter().any(|&d| d > 0),
        "the fabric moved both ways"
    );
    let key: Vec<i32> = key.iter().map(|&q| q as i32).collect();
    let mut out = Vec::new();
    for predictor in 1..=4 {
        for (kind, values) in [("key", &key), ("delta", &delta)] {
            out.push((
                format!("{kind} predictor {predictor}"),
                values.clone(),
                m * n,
                m,
                predictor,
            ));
        }
        // Rows of 11 do not divide the 4480-value planes: the general path.
        out.push((
            format!("delta predictor {predictor} rows of 11"),
            delta.clone(),
            m * n,
            11,
            predictor,
        ));
        // Planes too short for parallel parts: one deflate stream.
        out.push((
            format!("delta predictor {predictor} in 851-value planes"),
            delta[..6 * 851].to_vec(),
            851,
            37,
            predictor,
        ));
    }
    Ok(out)
}

fn check(who: &str, decoded: &Value, cases: &[Case]) -> Result<()> {
    let decoded = decoded.as_array().context("an array of cases")?;
    ensure!(
        decoded.len() == cases.len(),
        "{who} decoded {} cases of {}",
        decoded.len(),
        cases.len()
    );
    for ((name, values, ..), got) in cases.iter().zip(decoded) {
        let got: Vec<i64> = got
            .as_array()
            .context("values")?
            .iter()
            .map(|v| v.as_i64().unwrap_or(i64::MIN))
            .collect();
        let want: Vec<i64> = values.iter().map(|&v| v as i64).collect();
        let first = got.iter().zip(&want).position(|(a, b)| a != b);
        ensure!(
            got.len() == want.len() && first.is_none(),
            "{who}, {name}: {} values, first difference at {first:?}",
            got.len()
        );
    }
    Ok(())
}

#[test]
fn python_and_the_browser_decode_every_predictor_as_rust_codes_it() -> Result<()> {
    let cases = cases()?;
    let frames: Vec<Value> = cases
        .iter()
        .map(|(name, values, plane, row, predictor)| {
            json!({
                "name": name,
                "data": codec::encode_values(values, *plane, *row, *predictor, 1),
                "count": values.len(),
                "plane": plane,
                "row": row,
                "predictor": predictor,
            })
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("twill-decoders-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join("frames.json");
    std::fs::write(&file, serde_json::to_string(&frames)?)?;
    let run = |cmd: &mut Command, who: &str| -> Result<Value> {
        let out = cmd.output().with_context(|| format!("running {who}"))?;
        ensure!(
            out.status.success(),
            "{who} failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).with_context(|| format!("{who}'s output"))
    };

    // Python: the client's decoder (scripts/test generates its protobuf code).
    let python = run(
        Command::new("python3").arg("-c").arg(
            "import json, sys\n\
             sys.path.insert(0, sys.argv[1])\n\
             from twill_client import decode_values\n\
             cases = json.load(open(sys.argv[2]))\n\
             print(json.dumps([decode_values(bytes(c['data']), c['count'], c['plane'], c['row'], c['predictor']) for c in cases]))",
        )
        .arg(root().join("clients/python"))
        .arg(&file),
        "python3 (the Python client)",
    )?;
    check("Python", &python, &cases)?;

    // The viewer's decoder, bundled with its generated protobuf code for Node.
    let web = root().join("clients/web");
    let esbuild = web.join("node_modules/.bin/esbuild");
    ensure!(
        esbuild.is_file(),
        "{} is missing: scripts/test installs the viewer's packages",
        esbuild.display()
    );
    let bundle = dir.join("decode.mjs");
    let built = Command::new(&esbuild)
        .arg(root().join("tests/web/decode.ts"))
        .args([
            "--bundle",
            "--platform=node",
            "--format=esm",
            "--log-level=error",
        ])
        .arg(format!("--outfile={}", bundle.display()))
        .status()?;
    ensure!(
        built.success(),
        "esbuild could not bundle tests/web/decode.ts"
    );
    let node = run(
        Command::new("node").arg(&bundle).arg(&file),
        "node (the viewer's decoder)",
    )?;
    check("The viewer", &node, &cases)?;
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
