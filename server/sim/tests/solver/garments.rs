//! Garments (issue 22): a pattern in the GarmentCode format, authored here
//! (`clients/patterns/`), sewn onto the mannequin and checked by geometry
//! the solver does not use: trimesh's signed distance, the body's girth
//! from slicing its mesh, and segment–triangle crossings between panels.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use twill_sim::pattern::{Pattern, parse_pattern};
use twill_sim::*;

use super::bodies::{mannequin_body, trimesh_deepest};
use super::midpoints;

pub(super) fn pattern(name: &str) -> Pattern {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../clients/patterns")
        .join(name);
    parse_pattern(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn on_the_mannequin() -> Scene {
    Scene {
        colliders: vec![Collider::new(Shape::Mesh {
            body: mannequin_body(),
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        })],
        ..Scene::default()
    }
}

/// The girth of the mesh's torso (`|x| < 0.2 m`, clear of the arms) at
/// height `y`: the length of its cross-section there.
fn girth(mesh: &twill_sim::BodyMesh, y: f32) -> f32 {
    let mut length = 0.0;
    for t in &mesh.triangles {
        let v = t.map(|i| mesh.positions[i as usize]);
        let mut cut = Vec::new();
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            if (a.y > y) != (b.y > y) {
                cut.push(a.lerp(b, (y - a.y) / (b.y - a.y)));
            }
        }
        if let [p, q] = cut[..]
            && p.x.abs() < 0.2
            && q.x.abs() < 0.2
        {
            length += p.distance(q);
        }
    }
    length
}

/// Whether segment `p`–`q` crosses triangle `abc` (Möller–Trumbore).
fn crosses(p: Vec3, q: Vec3, [a, b, c]: [Vec3; 3]) -> bool {
    let d = q - p;
    let (e1, e2) = (b - a, c - a);
    let h = d.cross(e2);
    let det = e1.dot(h);
    if det.abs() < 1e-12 {
        return false;
    }
    let f = 1.0 / det;
    let s = p - a;
    let u = f * s.dot(h);
    let qv = s.cross(e1);
    let v = f * d.dot(qv);
    let t = f * e2.dot(qv);
    (0.0..=1.0).contains(&u) && v >= 0.0 && u + v <= 1.0 && (0.0..=1.0).contains(&t)
}

/// The two-panel skirt sewn onto the mannequin and settled for 5 s: every
/// stitch closed, nothing inside the body, resting where its girth meets
/// the body's, front and back apart at the sides, the warp
/// hanging along the grain.
#[test]
fn a_two_panel_skirt_is_sewn_onto_the_mannequin_and_rests_at_its_waist() {
    let pattern = pattern("skirt-2panel.json");
    let spacing = 0.01;
    let spec = pattern
        .garment(&preset("cotton-plain").unwrap(), spacing)
        .unwrap();
    let garment = spec.garment.clone().unwrap();
    assert_eq!(garment.seams.len(), 4);
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::faithful()).unwrap();
    solver
        .set_contact(Some(Contact::for_fabric(
            spec.yarn_diameter_m,
            spacing,
            true,
        )))
        .unwrap();
    let scene = on_the_mannequin();
    let body = mannequin_body();
    let absent = solver.absent_points().to_vec();
    let m = spec.warp_count;
    let panel_of = |i: usize| garment.panel_of(i % m).name.clone();
    let present = |pts: &[Vec3]| -> Vec<Vec3> {
        (pts.iter().zip(&absent))
            .filter(|(_, a)| !**a)
            .map(|(p, _)| *p)
            .collect()
    };
    let centroid = |pts: &[Vec3]| pts.iter().sum::<Vec3>() / pts.len() as f32;
    let placed = centroid(&present(&midpoints(&solver)));
    let open = solver.seam_gaps();
    assert!(
        open.iter().all(|&g| g > 0.2),
        "the panels start apart (a seam opens {:.3} m)",
        open.iter().cloned().fold(f32::INFINITY, f32::min)
    );
    let t0 = std::time::Instant::now();
    let ticks = (5.0 * SimParams::faithful().rate_hz) as usize;
    let mut last = StepReport::default();
    for _ in 0..ticks {
        last = solver.tick(&scene);
        assert!(!last.restored, "rolled back at tick {}", last.tick);
        assert!(
            last.torn.is_empty(),
            "tore {:?} at tick {}",
            last.torn,
            last.tick
        );
    }
    let wall = t0.elapsed().as_secs_f32();
    let points = midpoints(&solver);
    let worn = present(&points);
    let gap = solver.seam_gaps().into_iter().fold(0.0, f32::max);
    let mesh = body.mesh();
    let deepest = trimesh_deepest(&mesh.positions, &mesh.triangles, &worn);
    // Where it should rest: lowered until its girth (both panels' widths,
    // as cut) at some height first meets the body's there, the body grown
    // by what the fabric keeps off it (the collider's thickness and the
    // pair's clearance; a convex section's girth grows by 2π per metre).
    let keep_off = scene.colliders[0].thickness_m + spec.yarn_diameter_m;
    let body_girth = |y: f32| girth(mesh, y) + std::f32::consts::TAU * keep_off;
    let width = |panel: &str, h: f64| {
        let ring = (pattern
            .panel(panel)
            .unwrap()
            .outline(pattern.units_in_meter))
        .ring();
        let xs: Vec<f64> = (0..ring.len())
            .filter_map(|k| {
                let (a, b) = (ring[k], ring[(k + 1) % ring.len()]);
                ((a[1] > h) != (b[1] > h))
                    .then(|| a[0] + (h - a[1]) / (b[1] - a[1]) * (b[0] - a[0]))
            })
            .collect();
        xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - xs.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let (hem, waist) = (0.46f32, 1.06f32);
    let skirt_girth =
        |y: f32| (width("front", (y - hem) as f64) + width("back", (y - hem) as f64)) as f32;
    let drop = (0..=300)
        .map(|k| k as f32 * 5e-4)
        .find(|&d| {
            (0..100).any(|j| {
                let y = 0.92 + j as f32 * 0.0015;
                y + d < waist && skirt_girth(y + d) <= body_girth(y)
            })
        })
        .expect("the skirt catches within 15 cm");
    let expected = Vec3::new(0.0, placed.y - drop, 0.0);
    let resting = centroid(&worn);
    // Front against back near the sides: no link of one crosses a cell of
    // the other (those touching a sewn point excepted).
    let sewn: std::collections::BTreeSet<u32> = garment.stitches().flatten().collect();
    let conn = solver.connectivity();
    let near_seam = |i: usize| {
        let (s, t) = ((i % m) as i64, (i / m) as i64);
        (-1..=1).any(|ds| {
            (-1..=1).any(|dt| {
                let (s, t) = (s + ds, t + dt);
                s >= 0
                    && t >= 0
                    && (s as usize) < m
                    && sewn.contains(&((t as usize * m + s as usize) as u32))
            })
        })
    };
    let side = |p: Vec3| p.x.abs() > 0.08;
    let mut back_cells = Vec::new();
    for t in 0..spec.weft_count - 1 {
        for s in 0..m - 1 {
            let i = t * m + s;
            if conn.cell_intact(s, t) && panel_of(i) == "back" {
                let q = [i, i + 1, i + m, i + m + 1];
                if q.iter().any(|&j| near_seam(j)) || !q.iter().any(|&j| side(points[j])) {
                    continue;
                }
                let [a, b, c, d] = q.map(|j| points[j]);
                back_cells.push([a, b, d]);
                back_cells.push([a, d, c]);
            }
        }
    }
    let mut crossings = 0;
    for t in 0..spec.weft_count {
        for s in 0..m {
            let i = t * m + s;
            if absent[i] || panel_of(i) != "front" || near_seam(i) || !side(points[i]) {
                continue;
            }
            for (j, linked) in [(i + 1, conn.weft(s, t)), (i + m, conn.warp(s, t))] {
                if linked && !near_seam(j) {
                    crossings += (back_cells.iter())
                        .filter(|tri| crosses(points[i], points[j], **tri))
                        .count();
                }
            }
        }
    }
    // The grain hangs plumb: each panel's warp, summed and seen from the
    // front (in the x–y plane it was placed in), against the vertical.
    let mut warp = [Vec3::ZERO; 2];
    for t in 0..spec.weft_count - 1 {
        for s in 0..m {
            if conn.warp(s, t) {
                let k = usize::from(garment.panel_of(s).name == "back");
                warp[k] += points[(t + 1) * m + s] - points[t * m + s];
            }
        }
    }
    let grain = warp.map(|w| w.x.abs().atan2(w.y.abs()).to_degrees());
    let near_body = (worn.iter())
        .filter(|p| body.exact_distance(**p).0 < 0.01)
        .count();
    eprintln!(
        "skirt: {} weave points, {} stitches; 5 s in {wall:.1} s wall; seam gap max {:.2} mm; deepest {:.2} mm (trimesh); centroid {resting:.3} (placed {placed:.3}, expected {expected:.3}: lowered {:.1} cm to meet the body); {crossings} front–back crossings; warp {:.2}° and {:.2}° off grain; {near_body} points within 1 cm of the body; KE {:.1e} J",
        worn.len(),
        garment.stitch_count(),
        1e3 * gap,
        1e3 * deepest,
        100.0 * drop,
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
        resting.distance(expected) <= 0.02,
        "rests at {resting}, expected {expected}"
    );
    assert_eq!(crossings, 0, "front and back cross at the sides");
    assert!(
        grain.iter().all(|&g| g <= 2.0),
        "warp off grain: {grain:?}°"
    );
    assert!(near_body > 200, "{near_body} points rest on the body");
}
