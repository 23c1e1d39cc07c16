//! Garments (issue 22): patterns in the GarmentCode format sewn on the
//! mannequin.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use twill_sim::pattern::parse_pattern;
use twill_sim::*;

use super::bodies::mannequin_body;
use super::midpoints;

fn pattern(name: &str) -> twill_sim::pattern::Pattern {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../clients/patterns")
        .join(name);
    parse_pattern(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn explore_skirt() {
    let body = mannequin_body();
    let spec = pattern("skirt-2panel.json")
        .garment(&preset("cotton-plain").unwrap(), 0.01)
        .unwrap();
    let g = spec.garment.clone().unwrap();
    eprintln!(
        "lattice {}x{}, stitches {}",
        spec.warp_count,
        spec.weft_count,
        g.stitch_count()
    );
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::faithful()).unwrap();
    solver
        .set_contact(Some(Contact::for_fabric(spec.yarn_diameter_m, 0.01, true)))
        .unwrap();
    let scene = Scene {
        colliders: vec![Collider::new(Shape::Mesh {
            body: body.clone(),
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        })],
        ..Scene::default()
    };
    let absent = solver.absent_points().to_vec();
    let t0 = std::time::Instant::now();
    for k in 0..300 {
        let r = solver.tick(&scene);
        if k % 15 == 14 || !r.torn.is_empty() {
            let gaps = solver.seam_gaps();
            let pts = midpoints(&solver);
            let present: Vec<Vec3> = pts
                .iter()
                .zip(&absent)
                .filter(|(_, a)| !**a)
                .map(|(p, _)| *p)
                .collect();
            let c = present.iter().sum::<Vec3>() / present.len() as f32;
            let deepest = present
                .iter()
                .map(|&p| -body.exact_distance(p).0)
                .fold(0.0f32, f32::max);
            eprintln!(
                "t {:.2}s gap max {:.1} mm mean {:.1} mm; deepest {:.1} mm; centroid {c:.3}; KE {:.2e}; restored {} torn {}; wall {:.1}s",
                (k + 1) as f32 / 60.0,
                1e3 * gaps.iter().cloned().fold(0.0, f32::max),
                1e3 * gaps.iter().sum::<f32>() / gaps.len() as f32,
                1e3 * deepest,
                r.kinetic_energy_j,
                r.restored,
                r.torn
                    .iter()
                    .take(4)
                    .map(|l| l.to_string())
                    .collect::<Vec<_>>()
                    .join(" "),
                t0.elapsed().as_secs_f32()
            );
        }
    }
}
