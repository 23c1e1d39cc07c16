//! `twill bench --contact`: a square draped on twill's mannequin (its GLB
//! read back as an upload would be), ticks per second with the body as a
//! collider, without and with self-contact, beside the same fabric in the
//! same state with no collider and no contact, measured alternately in one
//! run; and the body's upload-to-first-tick time (read, repair, BVH and
//! distance grid, one tick). A posed row raises the mannequin's left arm
//! as it is measured (skinned each tick from its GLB's skin, 1.7° a tick,
//! about the raised-arm test's fastest): the posed path's cost
//! (`twill_sim::body::pose`) against the static body's row above it, and
//! what a client streaming those poses sends: the mean `PoseBody` message
//! of the measured poses as DELTA-coded vertices (each one journaled until
//! the next snapshot).

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Result, bail};
use glam::{Quat, Vec3};
use serde::Serialize;
use twill_sim::body::{Body, DEFAULT_CELL_M, PoseMotion, mannequin};
use twill_sim::{
    Collider, CpuSolver, FabricSpec, Model, Placement, Scene, Shape, SimParams, Solver, preset,
};

use super::bench::BenchArgs;

#[derive(Serialize)]
struct Row {
    body_triangles: usize,
    /// Self-contact on (`twill_sim::contact`, its default thickness).
    self_contact: bool,
    /// The body posed each tick (its arm rising), skinning included.
    posed: bool,
    method: &'static str,
    size: usize,
    threads: usize,
    ticks_per_s: f64,
    /// The same fabric in the same state with no collider, measured alongside.
    no_body_ticks_per_s: f64,
    ratio: f64,
    /// Simulated seconds it settled on the body before it was measured.
    settled_s: f64,
    /// Its kinetic energy where measuring starts, J.
    kinetic_energy_j: f64,
    /// Body bytes in, to the first tick stepped with it: read, repaired,
    /// BVH, distance grid, one tick.
    upload_to_first_tick_s: f64,
    /// Posed rows: the mean `ClientMessage` of one streamed pose (vertices
    /// as a DELTA from rest, 16-bit on a box 1 m past the body), bytes.
    pose_message_bytes: Option<usize>,
}

pub fn run(args: &BenchArgs, threads: &[usize]) -> Result<()> {
    let (params, method) = match args.method.as_str() {
        "capped" => (SimParams::default(), "capped"),
        "faithful" => (SimParams::faithful(), "faithful"),
        m => bail!("no method {m:?} (capped, faithful)"),
    };
    // The mannequin as the GLB a client would upload.
    let glb = super::body::mannequin_glb(mannequin::CELL_M)?;
    if !args.json {
        println!(
            "twill bench --contact: a cotton square dropped over the mannequin ({} KiB GLB), settled {} s, {method} solver; ticks/s with the body vs none",
            glb.len() >> 10,
            args.settle
        );
        println!(
            "{:>6} {:>7} {:>10} {:>5} {:>6} {:>10} {:>10} {:>7} {:>8} {:>14} {:>8}",
            "size",
            "threads",
            "triangles",
            "self",
            "posed",
            "body t/s",
            "none t/s",
            "ratio",
            "KE J",
            "upload→tick s",
            "pose B"
        );
    }
    for &size in &args.sizes {
        for &t in threads {
            for (self_contact, posed) in [(false, false), (true, false), (false, true)] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build()?;
                let row = pool.install(|| {
                    let run = Run {
                        size,
                        threads: t,
                        params,
                        method,
                        seconds: args.seconds,
                        settle: args.settle,
                        self_contact,
                        posed,
                    };
                    measure(&glb, &run)
                })?;
                if args.json {
                    println!("{}", serde_json::to_string(&row)?);
                } else {
                    println!(
                        "{:>5}² {:>7} {:>10} {:>5} {:>6} {:>10.1} {:>10.1} {:>7.2} {:>8.1e} {:>14.2} {:>8}",
                        row.size,
                        row.threads,
                        row.body_triangles,
                        if row.self_contact { "on" } else { "off" },
                        if row.posed { "arm" } else { "-" },
                        row.ticks_per_s,
                        row.no_body_ticks_per_s,
                        row.ratio,
                        row.kinetic_energy_j,
                        row.upload_to_first_tick_s,
                        row.pose_message_bytes
                            .map_or("-".to_owned(), |b| b.to_string())
                    );
                }
            }
        }
    }
    Ok(())
}

/// One row's fabric and how it is run.
struct Run {
    size: usize,
    threads: usize,
    params: SimParams,
    method: &'static str,
    seconds: f64,
    settle: f64,
    self_contact: bool,
    posed: bool,
}

fn measure(glb: &[u8], run: &Run) -> Result<Row> {
    let &Run {
        size,
        threads,
        params,
        method,
        seconds,
        settle,
        self_contact,
        posed,
    } = run;
    let extent = 1.2;
    let spacing = extent / (size - 1) as f32;
    let corner = Vec3::new(-extent / 2.0, mannequin::HEIGHT_M + 0.05, extent / 2.0);
    let spec = FabricSpec::panel(
        &preset("cotton-plain").expect("preset"),
        size,
        size,
        spacing,
    )
    .with_placement(Placement::flat(corner));
    let contact =
        self_contact.then(|| twill_sim::Contact::for_fabric(spec.yarn_diameter_m, spacing, true));
    let mut solver = CpuSolver::new(spec, Model::Pair, params)?;

    let t0 = Instant::now();
    let (mesh, _, _, skin) = twill_server::body::read_skinned_body(glb)?;
    let triangles = mesh.triangles.len();
    let body = Arc::new(Body::new("mannequin", mesh, DEFAULT_CELL_M)?);
    let mut body_collider = Collider::new(Shape::Mesh {
        body,
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    });
    // A skin-like grip: at the colliders' default 0.5 the capped solver's
    // square slides off the shoulders within the settling time.
    body_collider.friction = 1.0;
    let mut with_body = Scene {
        colliders: vec![body_collider],
        ..Scene::default()
    };
    solver.tick(&with_body);
    let upload_to_first_tick_s = t0.elapsed().as_secs_f64();

    // Settled onto the head and shoulders (self-contact on for the last
    // half second only: settling is not what is measured), then both
    // scenes from the same state, in alternating slices so both see the
    // same machine.
    let ticks_in = |s: f64| (s.max(0.0) * params.rate_hz as f64).round() as usize;
    for k in 0..ticks_in(settle) {
        if k == ticks_in(settle - 0.5) {
            solver.set_contact(contact)?;
        }
        solver.tick(&with_body);
    }
    solver.set_contact(contact)?;
    let kinetic_energy_j = solver.energy().kinetic;
    let state = solver.save();
    let mut none = Scene::default();
    let skin = skin.filter(|_| posed);
    let arm = match &skin {
        Some(s) => s.joint("upper_arm.L"),
        None if posed => bail!("the mannequin's GLB read back without its skin"),
        None => None,
    };
    let rest: Arc<[Vec3]> = with_body_rest(&with_body);
    let pose_message_bytes = skin
        .as_ref()
        .zip(arm)
        .map(|(skin, arm)| streamed_bytes(skin, arm, &rest));
    let (mut body_s, mut none_s, mut ticks) = (0.0, 0.0, 0u64);
    let start = Instant::now();
    while ticks < 10 || start.elapsed().as_secs_f64() < 2.0 * seconds {
        for (scene, total, contact) in [
            (&mut with_body, &mut body_s, contact),
            (&mut none, &mut none_s, None),
        ] {
            solver.set_contact(contact)?;
            solver.load(&state)?;
            let mut from = rest.clone();
            let t = Instant::now();
            for k in 1..=5 {
                if let (Some(skin), Some(arm), false) = (&skin, arm, scene.colliders.is_empty()) {
                    let turn = Quat::from_rotation_z(0.03 * k as f32);
                    let to: Arc<[Vec3]> = skin.pose(&[(arm, turn)]).into();
                    scene.poses = vec![Some(PoseMotion {
                        from: std::mem::replace(&mut from, to.clone()),
                        to,
                    })];
                }
                solver.tick(scene);
            }
            *total += t.elapsed().as_secs_f64();
        }
        ticks += 5;
    }
    let (with, without) = (ticks as f64 / body_s, ticks as f64 / none_s);
    Ok(Row {
        body_triangles: triangles,
        self_contact,
        posed,
        method,
        size,
        threads,
        ticks_per_s: with,
        no_body_ticks_per_s: without,
        ratio: with / without,
        settled_s: settle,
        kinetic_energy_j,
        upload_to_first_tick_s,
        pose_message_bytes,
    })
}

/// The mean size of the measured poses (the arm turned 0.03 rad a tick,
/// five ticks) streamed as `PoseBody` DELTA vertices from `rest`.
fn streamed_bytes(skin: &twill_sim::body::Skin, arm: u32, rest: &[Vec3]) -> usize {
    use prost::Message;
    use twill_proto::v1 as pb;
    let (lo, hi) = (rest.iter()).fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
        (lo.min(*p), hi.max(*p))
    });
    let grid = twill_proto::codec::Grid {
        min: (lo - Vec3::ONE).to_array(),
        max: (hi + Vec3::ONE).to_array(),
    };
    let rest: Vec<[f32; 3]> = rest.iter().map(|p| p.to_array()).collect();
    let sizes: Vec<usize> = (1..=5)
        .filter_map(|k| {
            let posed = skin.pose(&[(arm, Quat::from_rotation_z(0.03 * k as f32))]);
            let posed: Vec<[f32; 3]> = posed.iter().map(|p| p.to_array()).collect();
            let vertices = twill_server::api::encode_vertices(&posed, grid, Some(&rest))?;
            let msg = pb::ClientMessage {
                seq: k,
                command: Some(pb::client_message::Command::PoseBody(pb::PoseBody {
                    collider_id: 1,
                    pose: Some(pb::pose_body::Pose::Vertices(vertices)),
                })),
            };
            Some(msg.encoded_len())
        })
        .collect();
    sizes.iter().sum::<usize>() / sizes.len().max(1)
}

/// The body's vertices at rest in `scene` (its one collider).
fn with_body_rest(scene: &Scene) -> Arc<[Vec3]> {
    match scene.colliders.first().map(|c| &c.shape) {
        Some(Shape::Mesh { body, .. }) => body.mesh().positions.clone().into(),
        _ => Arc::from(Vec::new()),
    }
}
