//! How long a tick takes right after a cut, when the tethers' geodesics are
//! recomputed, and what a long cut stroke costs (the crossing tests behind
//! `cut::MAX_CUT_WORK`): `cargo run --release -p twill-sim --example tear_cost`.
use glam::Vec3;
use std::time::Instant;
use twill_sim::*;

fn main() {
    long_strokes();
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
            max_work: None,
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

/// A 4096-point stroke across fabrics of growing size, and a stroke folded
/// on itself, which is refused once it has spent its budget.
fn long_strokes() {
    for size in [256usize, 512] {
        let spec = FabricSpec::panel(&preset("cotton-plain").unwrap(), size, size, 4e-3);
        let side = size as f32 * 4e-3;
        let stroke: Vec<Vec3> = (0..cut::MAX_CUT_POINTS)
            .map(|i| {
                let u = i as f32 / (cut::MAX_CUT_POINTS - 1) as f32;
                Vec3::new(u * side, side * (0.5 + 0.3 * (u * 20.0).sin()), 0.0)
            })
            .collect();
        let t = Instant::now();
        let reference = every_segment(
            &CpuSolver::new(spec.clone(), Model::Pair, SimParams::default())
                .unwrap()
                .particles(),
            &stroke,
        );
        let reference_ms = t.elapsed().as_secs_f64() * 1e3;
        let mut s = CpuSolver::new(spec.clone(), Model::Pair, SimParams::default()).unwrap();
        let t = Instant::now();
        let torn = s
            .cut(&Cut {
                points: stroke,
                direction: Some(Vec3::Z),
                max_work: Some(u64::MAX),
            })
            .unwrap()
            .len();
        let ms = t.elapsed().as_secs_f64() * 1e3;
        println!(
            "{size}²: a {}-point stroke tears {torn} links in {ms:.1} ms; every link against every segment (the cut before the grid): {reference} links in {reference_ms:.0} ms, {:.0}× slower",
            cut::MAX_CUT_POINTS,
            reference_ms / ms
        );
        let mut s = CpuSolver::new(spec.clone(), Model::Pair, SimParams::default()).unwrap();
        let t = Instant::now();
        let torn = s
            .cut(&Cut::segment(
                Vec3::new(0.0, side * 0.5, 0.0),
                Vec3::new(side, side * 0.5 + 1e-3, 0.0),
            ))
            .unwrap()
            .len();
        println!(
            "{size}²: a 2-point stroke tears {torn} links in {:.1} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
        let zigzag: Vec<Vec3> = (0..cut::MAX_CUT_POINTS)
            .map(|i| {
                if i % 2 == 0 {
                    Vec3::ZERO
                } else {
                    Vec3::new(side, side, 0.0)
                }
            })
            .collect();
        let mut s = CpuSolver::new(spec, Model::Pair, SimParams::default()).unwrap();
        let t = Instant::now();
        let refused = s.cut(&Cut {
            points: zigzag,
            direction: Some(Vec3::Z),
            max_work: None,
        });
        println!(
            "{size}²: a stroke folded {} times, corner to corner: {} after {:.1} ms ({} tests allowed)",
            cut::MAX_CUT_POINTS,
            match refused {
                Ok(t) => format!("tore {}", t.len()),
                Err(e) => format!("refused ({e})"),
            },
            t.elapsed().as_secs_f64() * 1e3,
            cut::MAX_CUT_WORK
        );
    }
}

/// The reference: each link tested against every segment of the stroke
/// (with a bounding-box test first), as cuts were computed before the
/// grid; blade direction +z, links between the pair midpoints. Returns the
/// links it severs.
fn every_segment(p: &Particles, stroke: &[Vec3]) -> usize {
    let flat = |v: Vec3| glam::Vec2::new(v.x, v.y);
    let left = |a: glam::Vec2, b: glam::Vec2, q: glam::Vec2| (b - a).perp_dot(q - a) >= 0.0;
    let segments: Vec<_> = stroke
        .windows(2)
        .map(|w| (flat(w[0]), flat(w[1])))
        .collect();
    let mut severed = 0;
    for t in 0..p.n {
        for s in 0..p.m {
            for (ds, dt) in [(1, 0), (0, 1)] {
                if s + ds >= p.m || t + dt >= p.n {
                    continue;
                }
                let (a, b) = (flat(p.point(s, t)), flat(p.point(s + ds, t + dt)));
                let (lo, hi) = (a.min(b), a.max(b));
                severed += usize::from(segments.iter().any(|&(c, d)| {
                    let (slo, shi) = (c.min(d), c.max(d));
                    hi.x >= slo.x
                        && lo.x <= shi.x
                        && hi.y >= slo.y
                        && lo.y <= shi.y
                        && left(c, d, a) != left(c, d, b)
                        && left(a, b, c) != left(a, b, d)
                }));
            }
        }
    }
    severed
}
