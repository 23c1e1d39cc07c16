//! The solver against what docs/model.md and the simulation-core issue
//! require: hanging, energy, crimp, pair vs single, tearing, cuts,
//! determinism, state round trips and bad input. One test binary; a file
//! per concern: `rest.rs`, `tearing.rs`, `state.rs`, `refusals.rs`, `wind.rs`,
//! `simd.rs`, `hostile.rs` (NaN, ±∞ and subnormals in every float field),
//! `lab.rs` (the fabric lab's machinery), `faithful.rs` (the faithful
//! solver against the presets' measured properties).

mod faithful;
mod hostile;
mod lab;
mod refusals;
mod rest;
mod simd;
mod state;
mod tearing;
mod wind;

use glam::Vec3;
use twill_sim::*;

const SPACING_M: f32 = 4e-3;

fn spec(preset_name: &str, m: usize, n: usize, placement: Placement) -> FabricSpec {
    FabricSpec::panel(&preset(preset_name).unwrap(), m, n, SPACING_M).with_placement(placement)
}

fn solver(spec: FabricSpec, model: Model) -> CpuSolver {
    CpuSolver::new(spec, model, SimParams::default()).unwrap()
}

fn run(solver: &mut CpuSolver, scene: &Scene, ticks: usize) -> Vec<StepReport> {
    (0..ticks).map(|_| solver.tick(scene)).collect()
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}
