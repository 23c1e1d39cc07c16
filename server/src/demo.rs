//! The demo fabric: the commands that set up the server's demo session, and
//! `twill demo`, the same fabric stepped headless in real time with a status
//! line each second (no server, no clients).

use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Args;
use glam::Vec3;
use twill_proto::v1 as pb;
use twill_sim::{Edge, FabricSpec, Model, Placement, Scene, SimParams, Solver, Wind, preset};

use crate::backend::Backend;

#[derive(Args, Debug, Default)]
pub struct DemoArgs {
    /// Weave points per side.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Stop after this many simulated seconds (default: run until killed).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Solver backend: auto, cpu or gpu (as for `twill serve`).
    #[arg(long, default_value = "auto")]
    pub backend: crate::backend::BackendKind,
}

/// The demo fabric: a `size`² cotton plain-weave curtain hung by its top
/// edge, and the gusting breeze it hangs in.
pub fn demo_fabric(backend: &Backend, size: usize) -> Result<(Box<dyn Solver>, Scene)> {
    let cotton = preset("cotton-plain").ok_or_else(|| anyhow::anyhow!("cotton preset missing"))?;
    let spec = FabricSpec::panel(&cotton, size, size, 5e-3)
        .with_placement(Placement::hanging(Vec3::new(-0.16, 1.5, 0.0)));
    let mut solver = backend.solver(spec, Model::Pair, SimParams::default())?;
    // Hung along its top edge, like a curtain on a rod.
    solver.pin_edge(Edge::First)?;
    let scene = Scene {
        wind: Wind {
            velocity: Vec3::new(0.0, 0.0, 1.5),
            gust_amplitude: 0.5,
            gust_frequency_hz: 0.4,
            turbulence: 0.3,
            turbulence_scale_m: 0.2,
        },
        colliders: Vec::new(),
    };
    Ok((solver, scene))
}

/// The demo session's setup, as the API commands a client would send: a
/// `size`² cotton plain-weave curtain (5 mm weave points) hung by its top edge
/// in a gusting 1.5 m/s breeze, over a floor at y = 0 (where the viewer draws
/// its ground grid) that catches pieces cut loose.
pub fn demo_commands(size: u32) -> Vec<pb::ClientMessage> {
    use pb::client_message::Command as C;
    let spacing = 5e-3;
    let half_width = (size.max(1) - 1) as f32 * spacing / 2.0;
    vec![
        pb::ClientMessage {
            seq: 1,
            command: Some(C::CreateFabric(pb::CreateFabric {
                name: "demo curtain".into(),
                warp_count: size,
                weft_count: size,
                preset: "cotton-plain".into(),
                spacing_m: spacing,
                placement: Some(pb::Placement {
                    kind: pb::PlacementKind::Hanging as i32,
                    origin: Some(pb::Vec3 {
                        x: -half_width,
                        y: 1.5,
                        z: 0.0,
                    }),
                    rotation: None,
                }),
                model: pb::Model::Pair as i32,
                pin_edge: pb::Edge::Top as i32,
                ..Default::default()
            })),
        },
        pb::ClientMessage {
            seq: 2,
            command: Some(C::SetWind(pb::SetWind {
                wind: Some(pb::Wind {
                    velocity: Some(pb::Vec3 {
                        x: 0.0,
                        y: 0.0,
                        z: 1.5,
                    }),
                    gust_amplitude: 0.5,
                    gust_frequency_hz: 0.4,
                    turbulence: 0.3,
                    turbulence_scale_m: 0.2,
                }),
            })),
        },
        pb::ClientMessage {
            seq: 3,
            command: Some(C::AddCollider(pb::AddCollider {
                collider: Some(floor()),
            })),
        },
    ]
}

/// The demo's floor: the plane y = 0.
pub fn floor() -> pb::Collider {
    pb::Collider {
        shape: Some(pb::collider::Shape::Plane(pb::Plane {
            point: Some(pb::Vec3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            }),
            normal: Some(pb::Vec3 {
                x: 0.0,
                y: 1.0,
                z: 0.0,
            }),
        })),
        thickness_m: 0.001,
        friction: 0.6,
    }
}

pub fn run(args: DemoArgs) -> Result<()> {
    let size = if args.size == 0 { 64 } else { args.size };
    let backend = Backend::select(args.backend)?;
    let (mut solver, scene) = demo_fabric(&backend, size)?;
    let params = *solver.params();
    println!(
        "twill demo: {size}×{size} cotton plain weave, pair model, {} backend, {} Hz × {} substeps",
        backend.describe(),
        params.rate_hz,
        params.substeps
    );
    println!("(headless: the simulation core alone; `twill serve` runs it behind the API)");
    let tick = Duration::from_secs_f32(params.tick_secs());
    let start = Instant::now();
    let mut next = start;
    let mut busy = Duration::ZERO;
    loop {
        let t0 = Instant::now();
        let report = solver.tick(&scene);
        busy += t0.elapsed();
        if report.tick % params.rate_hz as u64 == 0 {
            let p = solver.particles();
            println!(
                "t={:>6.1}s  kinetic={:.2e} J  max strain weft/warp={:.3}/{:.3}  torn links={}  bottom centre={:.3}  cpu {:.0}% of real time",
                report.time_s,
                report.kinetic_energy_j,
                report.max_strain[0],
                report.max_strain[1],
                solver.connectivity().broken().len(),
                p.point(size / 2, size - 1),
                100.0 * busy.as_secs_f64() / start.elapsed().as_secs_f64().max(1e-9)
            );
        }
        if args.seconds.is_some_and(|s| report.time_s >= s) {
            return Ok(());
        }
        // Fixed rate: sleep to the next tick, never run ahead to catch up
        // more than one tick.
        next += tick;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}
