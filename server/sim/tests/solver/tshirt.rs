//! The T-shirt (issue 22): front, back and two two-piece sleeves from
//! `clients/patterns/tshirt.json` (12 seams: sides, shoulders, armholes,
//! over- and underarm), sewn onto the mannequin in its try-on pose (arms
//! 42° out) and checked by geometry the solver does not use: trimesh's
//! signed distance, a vertical probe of the body for where its shoulders
//! are, segment–triangle crossings between front and back.
//!
//! The pattern keeps every seam's two edges on weave points that meet
//! (each panel's grain on the pattern's y axis, corners on whole
//! centimetres): stitches between lattices whose points fall up to half a
//! spacing apart along a seam (a sleeve's grain turned 42° down its arm)
//! pulled those points together and tore the fabric around them as the
//! seams closed.

use std::sync::{Arc, OnceLock};

use glam::Vec3;
use twill_sim::body::{Body, DEFAULT_CELL_M, mannequin};
use twill_sim::*;

use super::bodies::trimesh_deepest;
use super::garments::{grain_off, pattern, present, settle, sewn_solver, side_crossings, wearing};
use super::midpoints;

/// The mannequin with its arms in the try-on pose.
fn tryon_body() -> Arc<Body> {
    static BODY: OnceLock<Arc<Body>> = OnceLock::new();
    BODY.get_or_init(|| {
        let mesh = mannequin::mesh_with_arms(mannequin::CELL_M, mannequin::TRYON_ARMS_DEG);
        Arc::new(Body::new("mannequin", mesh.unwrap(), DEFAULT_CELL_M).unwrap())
    })
    .clone()
}

/// The highest y below `from` at which a vertical line through `(x, z)`
/// comes within `keep_off` of the body, probed down in 0.5 mm steps.
fn body_top(body: &Body, x: f32, from: f32, z: f32, keep_off: f32) -> f32 {
    let mut y = from;
    while y > 0.0 && body.exact_distance(Vec3::new(x, y, z)).0 > keep_off {
        y -= 5e-4;
    }
    y
}

/// How high each shoulder seam rests over the body's top under it (the
/// body grown by `keep_off`, what the fabric keeps off it): each seam's
/// lowest stitch, and the highest of both. Its lowest touches; the rest
/// arch over where the stiff cotton bridges.
fn shoulder_heights(
    body: &Body,
    garment: &Garment,
    points: &[Vec3],
    keep_off: f32,
) -> (Vec<f32>, f32) {
    let shoulders = [
        "front.edges[3]–back.edges[5]",
        "front.edges[5]–back.edges[3]",
    ];
    let over: Vec<Vec<f32>> = (garment.seams.iter())
        .filter(|s| shoulders.contains(&s.name.as_str()))
        .map(|s| {
            (s.stitches.iter())
                .map(|st| {
                    let mid = (points[st[0] as usize] + points[st[1] as usize]) / 2.0;
                    mid.y - body_top(body, mid.x, mid.y + 0.04, mid.z, keep_off)
                })
                .collect()
        })
        .collect();
    assert_eq!(over.len(), 2, "two shoulder seams");
    let lowest = (over.iter())
        .map(|o| o.iter().cloned().fold(f32::INFINITY, f32::min))
        .collect();
    let highest = (over.iter().flatten()).cloned().fold(0.0, f32::max);
    (lowest, highest)
}

#[test]
fn a_t_shirt_is_sewn_onto_the_mannequin_and_hangs_from_its_shoulders() {
    let (spec, mut solver) = sewn_solver(&pattern("tshirt.json"), 0.01);
    let garment = spec.garment.clone().unwrap();
    assert_eq!(garment.panels.len(), 6);
    assert_eq!(garment.seams.len(), 12);
    let body = tryon_body();
    let scene = wearing(body.clone());
    let absent = solver.absent_points().to_vec();
    let present = |pts: &[Vec3]| present(pts, &absent);
    let centroid = |pts: &[Vec3]| pts.iter().sum::<Vec3>() / pts.len() as f32;
    let placed = centroid(&present(&midpoints(&solver)));
    let open = solver.seam_gaps();
    assert!(
        open.iter().cloned().fold(0.0, f32::max) > 0.3,
        "front and back start apart"
    );
    let (last, wall) = settle(&mut solver, &scene, 5.0);
    let points = midpoints(&solver);
    let worn = present(&points);
    let gap = solver.seam_gaps().into_iter().fold(0.0, f32::max);
    let mesh = body.mesh();
    let deepest = trimesh_deepest(&mesh.positions, &mesh.triangles, &worn);
    // Where it should rest: its shoulder seams on the body's shoulders.
    let keep_off = scene.colliders[0].thickness_m + spec.yarn_diameter_m;
    let (lowest, highest) = shoulder_heights(&body, &garment, &points, keep_off);
    let resting = centroid(&worn);
    // The torso's middle at the chest, from the body's own bounds there.
    let chest = (mesh.positions.iter())
        .filter(|p| (p.y - 1.25).abs() < 0.01 && p.x.abs() < 0.12)
        .map(|p| p.z)
        .fold([f32::INFINITY, f32::NEG_INFINITY], |[lo, hi], z| {
            [lo.min(z), hi.max(z)]
        });
    let axis = Vec3::new(0.0, resting.y, (chest[0] + chest[1]) / 2.0);
    let crossings = side_crossings(&solver, &points);
    let grain = grain_off(&solver, &points, &["front", "back"]);
    eprintln!(
        "t-shirt: {} weave points, {} stitches; 5 s in {wall:.1} s wall; seam gap max {:.2} mm; deepest {:.2} mm (trimesh); shoulder seams {:.1} and {:.1} mm over the shoulders at their lowest, {:.1} mm at most; centroid {resting:.3} (laid at {placed:.3}; the torso's axis at z {:.3}); {crossings} front–back crossings; warp {:.2}° and {:.2}° off grain; KE {:.1e} J",
        worn.len(),
        garment.stitch_count(),
        1e3 * gap,
        1e3 * deepest,
        1e3 * lowest[0],
        1e3 * lowest[1],
        1e3 * highest,
        axis.z,
        grain[0],
        grain[1],
        last.kinetic_energy_j
    );
    assert!(gap <= 2e-3, "a seam is {gap} m open");
    assert!(
        deepest <= 1e-3,
        "a weave point is {deepest} m inside the body"
    );
    assert!(
        lowest.iter().all(|&l| (-2e-3..=3e-3).contains(&l)),
        "the shoulder seams rest {lowest:?} m over the shoulders at their lowest"
    );
    assert!(
        resting.distance(axis) <= 0.02,
        "rests at {resting}, off the body's axis {axis}"
    );
    assert!(
        (resting.y - placed.y).abs() <= 0.05,
        "moved {} m from where it was laid",
        resting.y - placed.y
    );
    assert_eq!(crossings, 0, "front and back cross at the sides");
    assert!(
        grain.iter().all(|&g| g <= 2.0),
        "warp off grain: {grain:?}°"
    );
    assert!(
        last.kinetic_energy_j < 1e-3,
        "still moving: {} J",
        last.kinetic_energy_j
    );
}
