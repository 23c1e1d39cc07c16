//! How long a tick takes right after a cut, when the tethers' geodesics are
//! recomputed: `cargo run --release -p twill-sim --example tear_cost`.
use glam::Vec3;
use std::time::Instant;
use twill_sim::*;

fn main() {
    for size in [64usize, 128, 256] {
        let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), size, size, 4e-3)
            .with_placement(Placement::hanging(Vec3::new(0.0, 2.0, 0.0)));
        let mut s = CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap();
        s.pin_edge(Edge::First).unwrap();
        for _ in 0..5 {
            s.tick(&Scene::default());
        }
        let t0 = Instant::now();
        s.tick(&Scene::default());
        let plain = t0.elapsed();
        let x = size as f32 * 4e-3 * 0.5;
        s.cut(&Cut {
            points: vec![
                Vec3::new(x, 2.1, 0.0),
                Vec3::new(x, 2.0 - size as f32 * 2e-3, 0.0),
            ],
            direction: Some(Vec3::Z),
        })
        .unwrap();
        let t1 = Instant::now();
        s.tick(&Scene::default());
        let after_cut = t1.elapsed();
        println!(
            "{size}²: tick {:.1} ms, first tick after a cut {:.1} ms",
            plain.as_secs_f64() * 1e3,
            after_cut.as_secs_f64() * 1e3
        );
    }
}
