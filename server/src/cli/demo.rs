//! `twill demo`: the demo fabric stepped headless in real time with a
//! status line each second (no server, no clients).

use std::time::{Duration, Instant};

use anyhow::Result;
use clap::Args;
use twill_server::backend::Backend;
use twill_server::demo::demo_fabric;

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
    pub backend: twill_server::backend::BackendKind,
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
    let tick = Duration::from_secs_f32(params.tick_s());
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
