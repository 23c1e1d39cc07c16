//! The vector builds of the kernels (`simd_dispatch!`: baseline SSE2,
//! AVX2, AVX-512) give the same bits: the same gusting, colliding, torn
//! fabric run on each build this CPU has, every position compared with
//! the baseline's. Rust fuses no multiply-add on its own and never
//! reorders float sums, so they must; a kernel written to depend on the
//! lane count would break it.

use glam::Vec3;
use twill_sim::simd::{self, Simd};
use twill_sim::*;

/// 60 ticks of a 40×32 pair fabric in gusts and turbulence, over a
/// sphere, pinned at two corners, cut at tick 20.
fn run(model: Model) -> Vec<u32> {
    let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), 40, 32, 4e-3)
        .with_placement(Placement::hanging(Vec3::new(0.0, 1.0, 0.0)));
    let mut s = CpuSolver::new(spec, model, SimParams::default()).unwrap();
    s.pin(Pin::at(0, 0)).unwrap();
    s.pin(Pin::at(39, 0)).unwrap();
    let scene = Scene {
        wind: Wind {
            velocity: Vec3::new(0.3, 0.0, 2.5),
            gust_amplitude: 0.4,
            gust_frequency_hz: 1.5,
            turbulence: 0.3,
            turbulence_scale_m: 0.05,
        },
        colliders: vec![Collider::new(Shape::Sphere {
            center: Vec3::new(0.08, 0.93, 0.04),
            radius: 0.03,
        })],
        motions: Vec::new(),
        poses: Vec::new(),
    };
    for tick in 0..60 {
        if tick == 20 {
            let cut = Cut {
                direction: Some(Vec3::Z),
                ..Cut::segment(Vec3::new(0.06, 1.01, 0.0), Vec3::new(0.06, 0.95, 0.0))
            };
            assert!(!s.cut(&cut).unwrap().is_empty());
        }
        s.tick(&scene);
    }
    s.save().positions.iter().map(|p| p.to_bits()).collect()
}

#[test]
fn every_vector_build_gives_the_baselines_bits() {
    let builds = simd::available();
    eprintln!("builds on this CPU: {builds:?}");
    for model in [Model::Pair, Model::Single] {
        simd::cap(Simd::Baseline);
        let t = std::time::Instant::now();
        let baseline = run(model);
        eprintln!(
            "{model:?}: baseline {:.0} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
        for &build in &builds[1..] {
            simd::cap(build);
            let t = std::time::Instant::now();
            let got = run(model);
            eprintln!(
                "{model:?}: {build:?} {:.0} ms",
                t.elapsed().as_secs_f64() * 1e3
            );
            if let Some(i) = (0..baseline.len()).find(|&i| baseline[i] != got[i]) {
                panic!(
                    "{model:?} on {build:?}: position component {i} is {} (baseline {})",
                    f32::from_bits(got[i]),
                    f32::from_bits(baseline[i])
                );
            }
        }
        simd::cap(Simd::Avx512);
    }
}
