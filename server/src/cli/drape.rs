//! `twill drape`: a sewing pattern (GarmentCode JSON) made one garment
//! fabric (`Pattern::garment`), sewn and settled on a body offline, its fit
//! figures printed and the draped garment written with the body.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use glam::{Quat, Vec3};
use serde::Serialize;
use twill_sim::body::{Body, DEFAULT_CELL_M, mannequin};
use twill_sim::pattern::parse_pattern;
use twill_sim::{Collider, Contact, CpuSolver, Model, Scene, Shape, SimParams, Solver};

use super::export::Placed;
use twill_server::gltf_out::glb_with_attributes;

/// Kinetic energy under which a garment counts as at rest, J, for this
/// many ticks in a row.
pub const REST_J: f64 = 1e-3;
pub const REST_TICKS: u32 = 30;

#[derive(Args, Debug)]
pub struct DrapeArgs {
    /// The pattern file (GarmentCode / sewing-pattern JSON), in its own units.
    pub pattern: PathBuf,
    /// The body, `.glb`, `.gltf` or `.obj`, in metres, y up.
    #[arg(long, required_unless_present = "mannequin")]
    pub body: Option<PathBuf>,
    /// Drape on twill's own mannequin instead of a body file.
    #[arg(long, conflicts_with = "body")]
    pub mannequin: bool,
    /// The mannequin's arms, degrees out from straight down (its own pose
    /// about 13°; the T-shirt wants the try-on pose, 42).
    #[arg(long, requires = "mannequin", value_parser = arms_in_range)]
    pub arms_deg: Option<f32>,
    #[arg(long, default_value = "cotton-plain")]
    pub preset: String,
    /// Weave-point spacing, mm.
    #[arg(long, default_value_t = 10.0)]
    pub spacing_mm: f32,
    /// Simulated seconds (sewing included).
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f32,
    /// The solver: `faithful` (real stiffness) or `capped`.
    #[arg(long, default_value = "faithful")]
    pub method: String,
    /// Solver threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to write the draped garment (its weave points, with the fit
    /// map as `_STRAIN_WARP`, `_STRAIN_WEFT`, `_STRAIN_BIAS`, `_PRESSURE`,
    /// `_GAP` per vertex) and the body (`.glb`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// One JSON object instead of lines, and no progress bar.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Figures {
    panels: usize,
    seams: usize,
    stitches: usize,
    particles: usize,
    weave_points: usize,
    seconds_simulated: f64,
    wall_s: f64,
    /// Simulated seconds until the kinetic energy fell under [`REST_J`] to
    /// stay there [`REST_TICKS`] ticks, after the seams closed, and the
    /// wall time to get there.
    rest_s: Option<f64>,
    rest_wall_s: Option<f64>,
    seam_gap_max_m: f32,
    /// Deepest weave point (pair midpoint) inside the body, ≥ 0.
    penetration_max_m: f32,
    kinetic_energy_j: f64,
    /// The fit map's extremes over the weave points.
    strain_warp_max: f32,
    strain_weft_max: f32,
    pressure_max_pa: f32,
    torn: usize,
    ticks_per_s: f64,
}

pub fn run(args: DrapeArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.pattern)
        .with_context(|| format!("reading {}", args.pattern.display()))?;
    let pattern = parse_pattern(&text).map_err(|e| anyhow!("{}: {e}", args.pattern.display()))?;
    let preset = twill_sim::preset(&args.preset)
        .ok_or_else(|| anyhow!("--preset: no preset {:?}", args.preset))?;
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        bail!("--seconds: {} is outside 0..=600", args.seconds);
    }
    let spacing = args.spacing_mm * 1e-3;
    let spec = pattern
        .garment(&preset, spacing)
        .map_err(|e| anyhow!("{}: {}: {}", args.pattern.display(), e.field, e.message))?;
    let garment = spec.garment.clone().expect("a garment");
    let body = Arc::new(load_body(args.body.as_deref(), args.arms_deg)?);
    let params = match args.method.as_str() {
        "faithful" => SimParams::faithful(),
        "capped" => SimParams::default(),
        other => bail!("--method: {other:?} is not faithful or capped"),
    };
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, params)?;
    solver.set_contact(Some(Contact::for_fabric(
        spec.yarn_diameter_m,
        spacing,
        true,
    )))?;
    let scene = Scene {
        colliders: vec![Collider::new(Shape::Mesh {
            body: body.clone(),
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        })],
        ..Scene::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()?;
    let ticks = (args.seconds * params.rate_hz).ceil() as u64;
    let bar = super::bake::tick_bar(ticks, args.json, "draping".into());
    let sewn_tick = (garment.sew_seconds * params.rate_hz).ceil() as u64;
    let t0 = Instant::now();
    let mut last = twill_sim::StepReport::default();
    let (mut rest_s, mut rest_wall_s, mut torn) = (None, None, 0);
    let mut calm: Option<(f64, f64, u32)> = None;
    pool.install(|| {
        for k in 1..=ticks {
            last = solver.tick(&scene);
            torn += last.torn.len();
            // At rest once it stays under REST_J for REST_TICKS ticks (the
            // tick gravity comes on, a sewn garment has not yet moved).
            if k <= sewn_tick || last.kinetic_energy_j >= REST_J {
                calm = None;
            } else if rest_s.is_none() {
                let (since, wall, ticks) =
                    calm.unwrap_or((last.time_s, t0.elapsed().as_secs_f64(), 0));
                calm = Some((since, wall, ticks + 1));
                if ticks + 1 >= REST_TICKS {
                    (rest_s, rest_wall_s) = (Some(since), Some(wall));
                }
            }
            bar.inc(1);
        }
    });
    bar.finish_and_clear();
    let wall_s = t0.elapsed().as_secs_f64();
    let particles = solver.particles();
    let absent = solver.absent_points();
    let points: Vec<Vec3> = (0..particles.n)
        .flat_map(|t| (0..particles.m).map(move |s| (s, t)))
        .filter(|&(s, t)| !absent.get(t * particles.m + s).copied().unwrap_or(false))
        .map(|(s, t)| particles.point(s, t))
        .collect();
    let penetration = (points.iter())
        .map(|&p| -body.exact_distance(p).0)
        .fold(0.0f32, f32::max);
    let fit = solver.fit(&scene);
    let figures = Figures {
        panels: garment.panels.len(),
        seams: garment.seams.len(),
        stitches: garment.stitch_count(),
        particles: points.len() * Model::Pair.species(),
        weave_points: points.len(),
        seconds_simulated: last.time_s,
        wall_s,
        rest_s,
        rest_wall_s,
        seam_gap_max_m: solver.seam_gaps().into_iter().fold(0.0, f32::max),
        penetration_max_m: penetration,
        kinetic_energy_j: last.kinetic_energy_j,
        strain_warp_max: fit.strain_warp.iter().cloned().fold(0.0, f32::max),
        strain_weft_max: fit.strain_weft.iter().cloned().fold(0.0, f32::max),
        pressure_max_pa: fit.pressure_pa.iter().cloned().fold(0.0, f32::max),
        torn,
        ticks_per_s: ticks as f64 / wall_s,
    };
    if let Some(out) = &args.out {
        write_glb(&solver, &fit, &body, out)?;
        if !args.json {
            println!(
                "wrote {} (the garment with its fit map, and the body)",
                out.display()
            );
        }
    }
    if args.json {
        println!("{}", serde_json::to_string(&figures)?);
        return Ok(());
    }
    print(&figures);
    Ok(())
}

fn print(f: &Figures) {
    println!(
        "{} panels, {} seams ({} stitches), {} weave points; {:.2} s simulated in {:.1} s wall ({:.1} ticks/s)",
        f.panels, f.seams, f.stitches, f.weave_points, f.seconds_simulated, f.wall_s, f.ticks_per_s
    );
    match (f.rest_s, f.rest_wall_s) {
        (Some(s), Some(w)) => {
            println!("at rest (KE < {REST_J} J) at {s:.2} s simulated, {w:.1} s wall")
        }
        _ => println!("not at rest (KE < {REST_J} J) by the end"),
    }
    println!(
        "seam gap max {:.2} mm; deepest inside the body {:.2} mm; KE {:.2e} J; {} links torn",
        1e3 * f.seam_gap_max_m,
        1e3 * f.penetration_max_m,
        f.kinetic_energy_j,
        f.torn
    );
}

/// `--arms-deg`, within [`mannequin::ARMS_RANGE_DEG`].
fn arms_in_range(s: &str) -> std::result::Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("{e}"))?;
    mannequin::ARMS_RANGE_DEG
        .contains(&v)
        .then_some(v)
        .ok_or_else(|| format!("{v} is outside 0..=90 degrees"))
}

/// The body file at `path` (the mannequin, its arms `arms_deg` out, where
/// there is none).
fn load_body(path: Option<&std::path::Path>, arms_deg: Option<f32>) -> Result<Body> {
    Ok(match path {
        None => Body::new(
            "mannequin",
            mannequin::mesh_with_arms(mannequin::CELL_M, arms_deg.unwrap_or(mannequin::ARMS_DEG))?,
            DEFAULT_CELL_M,
        )?,
        Some(path) => {
            let bytes =
                std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
            let (mesh, _, _, _) = twill_server::body::read_skinned_body(&bytes)
                .with_context(|| format!("{}", path.display()))?;
            Body::new("body", mesh, DEFAULT_CELL_M)?
        }
    })
}

/// The garment with its fit map per vertex, and the body, as `.glb`.
fn write_glb(
    solver: &CpuSolver,
    fit: &twill_sim::FitMap,
    body: &Body,
    out: &std::path::Path,
) -> Result<()> {
    let (geometry, planes) = twill_server::fit_out::fit_mesh(solver, fit);
    let attributes: Vec<(&str, &[f32])> = (twill_server::fit_out::FIT_ATTRIBUTES.iter())
        .zip(&planes)
        .map(|(name, plane)| (*name, plane.as_slice()))
        .collect();
    let placed = Placed {
        name: body.name.clone(),
        geometry: twill_server::gltf_out::body_geometry(body.mesh()),
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    };
    std::fs::write(out, glb_with_attributes(&geometry, &attributes, &[placed])?)
        .with_context(|| format!("writing {}", out.display()))
}
