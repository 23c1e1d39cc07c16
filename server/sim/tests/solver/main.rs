//! The solver against what docs/model.md and the simulation-core issue
//! require: hanging, energy, crimp, pair vs single, tearing, cuts,
//! determinism, state round trips and bad input. One test binary; a file
//! per concern: `rest.rs`, `tearing.rs`, `state.rs`, `refusals.rs`, `wind.rs`,
//! `simd.rs`, `hostile.rs` (NaN, ±∞ and subnormals in every float field),
//! `lab.rs` (the fabric lab's machinery), `faithful.rs` (the faithful
//! solver against the presets' measured properties), `bodies.rs` (mesh
//! colliders and moving ones), `posed.rs` (a body posed under cloth),
//! `panels.rs` (panels cut to an outline).

mod bodies;
mod contact;
mod faithful;
mod fit;
mod garments;
mod hostile;
mod lab;
mod panels;
mod posed;
mod refusals;
mod rest;
mod simd;
mod state;
mod tearing;
mod tshirt;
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

/// Pair midpoints of every weave point, row-major.
fn midpoints(solver: &CpuSolver) -> Vec<Vec3> {
    let p = solver.particles();
    (0..p.n)
        .flat_map(|t| (0..p.m).map(move |s| (s, t)))
        .map(|(s, t)| p.point(s, t))
        .collect()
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

/// A 48² cotton panel hung by `pins` for 4 s on each model: the mean and
/// largest distance between the pair midpoints and the single particles,
/// as fractions of the panel's size (the seed's "drape alike" claim).
fn pair_single_gap(params: SimParams, pins: &[(usize, usize)]) -> (f32, f32) {
    let points: Vec<Vec<Vec3>> = [Model::Pair, Model::Single]
        .into_iter()
        .map(|model| {
            let spec = spec(
                "cotton-plain",
                48,
                48,
                Placement::hanging(Vec3::new(0.0, 1.0, 0.0)),
            );
            let mut s = CpuSolver::new(spec, model, params).unwrap();
            for &(ps, pt) in pins {
                s.pin(Pin::at(ps, pt)).unwrap();
            }
            run(&mut s, &Scene::default(), 240);
            let p = s.particles();
            (0..48 * 48).map(|i| p.point(i % 48, i / 48)).collect()
        })
        .collect();
    let size_m = 47.0 * SPACING_M;
    let d: Vec<f32> = points[0]
        .iter()
        .zip(&points[1])
        .map(|(a, b)| a.distance(*b) / size_m)
        .collect();
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    (mean, d.iter().copied().fold(0.0, f32::max))
}
