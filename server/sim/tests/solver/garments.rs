//! Garments (issue 22): a pattern in the GarmentCode format, authored here
//! (`clients/patterns/`), sewn onto the mannequin and checked by geometry
//! the solver does not use: trimesh's signed distance, the body's girth
//! from slicing its mesh, and segment–triangle crossings between panels.

use std::path::PathBuf;

use glam::{Quat, Vec3};
use twill_sim::pattern::{Pattern, parse_pattern};
use twill_sim::*;

use super::bodies::{mannequin_body, trimesh_deepest};
use super::contact::segment_hits;
use super::midpoints;

pub(super) fn pattern(name: &str) -> Pattern {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../clients/patterns")
        .join(name);
    parse_pattern(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A scene of `body` alone, where it was built.
pub(super) fn wearing(body: std::sync::Arc<twill_sim::Body>) -> Scene {
    Scene {
        colliders: vec![Collider::new(Shape::Mesh {
            body,
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
        })],
        ..Scene::default()
    }
}

/// `pattern` as cotton at `spacing` on the faithful solver, with
/// self-contact: its spec and its solver.
pub(super) fn sewn_solver(pattern: &Pattern, spacing: f32) -> (FabricSpec, CpuSolver) {
    let spec = pattern
        .garment(&preset("cotton-plain").unwrap(), spacing)
        .unwrap();
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::faithful()).unwrap();
    solver
        .set_contact(Some(Contact::for_fabric(
            spec.yarn_diameter_m,
            spacing,
            true,
        )))
        .unwrap();
    (spec, solver)
}

/// `seconds` simulated of `solver` in `scene`, neither rolling back nor
/// tearing a link: the last tick's report and the wall time, s.
pub(super) fn settle(solver: &mut CpuSolver, scene: &Scene, seconds: f32) -> (StepReport, f32) {
    let t0 = std::time::Instant::now();
    let ticks = (seconds * SimParams::faithful().rate_hz) as usize;
    let mut last = StepReport::default();
    for _ in 0..ticks {
        last = solver.tick(scene);
        assert!(!last.restored, "rolled back at tick {}", last.tick);
        assert!(
            last.torn.is_empty(),
            "tore {:?} at tick {}",
            last.torn,
            last.tick
        );
    }
    (last, t0.elapsed().as_secs_f32())
}

/// The points of `points` whose weave points are not `absent`.
pub(super) fn present(points: &[Vec3], absent: &[bool]) -> Vec<Vec3> {
    (points.iter().zip(absent))
        .filter(|(_, a)| !**a)
        .map(|(p, _)| *p)
        .collect()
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

/// The two-panel skirt sewn onto the mannequin and settled for 5 s: every
/// stitch closed, nothing inside the body, resting where its girth meets
/// the body's, front and back apart at the sides, the warp
/// hanging along the grain.
#[test]
fn a_two_panel_skirt_is_sewn_onto_the_mannequin_and_rests_at_its_waist() {
    let pattern = pattern("skirt-2panel.json");
    let (spec, mut solver) = sewn_solver(&pattern, 0.01);
    let garment = spec.garment.clone().unwrap();
    assert_eq!(garment.seams.len(), 4);
    let body = mannequin_body();
    let scene = wearing(body.clone());
    let absent = solver.absent_points().to_vec();
    let present = |pts: &[Vec3]| present(pts, &absent);
    let centroid = |pts: &[Vec3]| pts.iter().sum::<Vec3>() / pts.len() as f32;
    let placed = centroid(&present(&midpoints(&solver)));
    let open = solver.seam_gaps();
    assert!(
        open.iter().all(|&g| g > 0.2),
        "the panels start apart (a seam opens {:.3} m)",
        open.iter().cloned().fold(f32::INFINITY, f32::min)
    );
    let (last, wall) = settle(&mut solver, &scene, 5.0);
    let points = midpoints(&solver);
    let worn = present(&points);
    let gaps = solver.seam_gaps();
    let gap = gaps.iter().cloned().fold(0.0, f32::max);
    let mut sorted = gaps.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    let mesh = body.mesh();
    let deepest = trimesh_deepest(&mesh.positions, &mesh.triangles, &worn);
    let keep_off = scene.colliders[0].thickness_m + spec.yarn_diameter_m;
    let drop = resting_drop(&pattern, mesh, keep_off);
    let expected = Vec3::new(0.0, placed.y - drop, 0.0);
    let resting = centroid(&worn);
    let crossings = side_crossings(&solver, &points);
    let grain = grain_off(&solver, &points, &["front", "back"]);
    let near_body = (worn.iter())
        .filter(|p| body.exact_distance(**p).0 < 0.01)
        .count();
    eprintln!(
        "skirt: {} weave points, {} stitches; 5 s in {wall:.1} s wall; seam gap max {:.2} mm (median {:.3}); deepest {:.2} mm (trimesh); centroid {resting:.3} (placed {placed:.3}, expected {expected:.3}: lowered {:.1} cm to meet the body); {crossings} front–back crossings; warp {:.2}° and {:.2}° off grain; {near_body} points within 1 cm of the body; KE {:.1e} J",
        worn.len(),
        garment.stitch_count(),
        1e3 * gap,
        1e3 * median,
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

/// How far the skirt should sink from where it is placed: until its girth
/// (both panels' widths, as cut) at some height first meets the body's
/// there, the body grown by what the fabric keeps off it (`keep_off`: a
/// convex section's girth grows by 2π per metre).
fn resting_drop(pattern: &Pattern, mesh: &twill_sim::BodyMesh, keep_off: f32) -> f32 {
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
    (0..=300)
        .map(|k| k as f32 * 5e-4)
        .find(|&d| {
            (0..100).any(|j| {
                let y = 0.92 + j as f32 * 0.0015;
                y + d < waist && skirt_girth(y + d) <= body_girth(y)
            })
        })
        .expect("the skirt catches within 15 cm")
}

/// Front against back near the sides: the links of one that cross a cell
/// of the other (those touching a sewn point excepted).
pub(super) fn side_crossings(solver: &CpuSolver, points: &[Vec3]) -> usize {
    let spec = solver.spec();
    let garment = spec.garment.as_ref().unwrap();
    let m = spec.warp_count;
    let absent = solver.absent_points();
    let panel_of = |i: usize| garment.panel_of(i % m).name.clone();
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
                        .filter(|tri| segment_hits(points[i], points[j], **tri))
                        .count();
                }
            }
        }
    }
    crossings
}

/// Each named panel's warp, summed and seen from the front (in the x–y
/// plane it was placed in), against the vertical, degrees: the grain
/// hangs plumb.
pub(super) fn grain_off(solver: &CpuSolver, points: &[Vec3], panels: &[&str]) -> Vec<f32> {
    let spec = solver.spec();
    let garment = spec.garment.as_ref().unwrap();
    let m = spec.warp_count;
    let conn = solver.connectivity();
    let mut warp = vec![Vec3::ZERO; panels.len()];
    for t in 0..spec.weft_count - 1 {
        for s in 0..m {
            let name = garment.panel_of(s).name.as_str();
            if let Some(k) = panels.iter().position(|p| *p == name)
                && conn.warp(s, t)
            {
                warp[k] += points[(t + 1) * m + s] - points[t * m + s];
            }
        }
    }
    (warp.iter())
        .map(|w| w.x.abs().atan2(w.y.abs()).to_degrees())
        .collect()
}

/// Two 10 cm squares side by side in the x–y plane, `gap` cm apart, the
/// left's right edge sewn to the right's left edge (`right_wrong`: start
/// to start).
fn two_squares(gap: f64, right_wrong: bool) -> Pattern {
    let square = |x: f64| {
        serde_json::json!({
            "vertices": [[0, 0], [10, 0], [10, 10], [0, 10]],
            "edges": [{"endpoints": [0, 1]}, {"endpoints": [1, 2]}, {"endpoints": [2, 3]}, {"endpoints": [3, 0]}],
            "translation": [x, 100, 0],
            "rotation": [0, 0, 0]
        })
    };
    let mut stitch =
        serde_json::json!([{"panel": "left", "edge": 1}, {"panel": "right", "edge": 3}]);
    if right_wrong {
        stitch.as_array_mut().unwrap().push("right_wrong".into());
    }
    let text = serde_json::json!({
        "pattern": {
            "panels": {"left": square(0.0), "right": square(10.0 + gap)},
            "panel_order": ["left", "right"],
            "stitches": [stitch]
        },
        "properties": {"units_in_meter": 100}
    });
    parse_pattern(&text.to_string()).unwrap()
}

fn squares_solver(gap: f64, right_wrong: bool) -> CpuSolver {
    let spec = two_squares(gap, right_wrong)
        .garment(&preset("cotton-plain").unwrap(), 0.01)
        .unwrap();
    CpuSolver::new(spec, Model::Pair, SimParams::faithful()).unwrap()
}

/// Where each stitch's two points start, by number.
fn stitch_ends(solver: &CpuSolver) -> Vec<[Vec3; 2]> {
    let points = midpoints(solver);
    (solver.connectivity().seam_ends().iter())
        .map(|st| st.map(|i| points[i as usize]))
        .collect()
}

#[test]
fn a_seam_pairs_its_edges_by_arc_length_in_either_direction_and_closes() {
    // 10 cm edges at 1 cm: a stitch per weave point along them, 11.
    for right_wrong in [false, true] {
        let mut solver = squares_solver(4.0, right_wrong);
        let ends = stitch_ends(&solver);
        assert_eq!(ends.len(), 11, "right_wrong {right_wrong}");
        for (k, [a, b]) in ends.iter().enumerate() {
            // Each end on its own edge: x = 0.10 m and x = 0.14 m.
            assert!(
                (a.x - 0.10).abs() < 1e-3 && (b.x - 0.14).abs() < 1e-3,
                "{a} {b}"
            );
            // By arc length: the default meets the end of the left's edge
            // (its top) with the start of the right's (its top, the edge
            // runs down); `right_wrong` meets start with start.
            let up = 1.0 + 0.01 * k as f32;
            let down = 1.1 - 0.01 * k as f32;
            let (ya, yb) = (up, if right_wrong { down } else { up });
            assert!(
                (a.y - ya).abs() < 1e-4 && (b.y - yb).abs() < 1e-4,
                "stitch {k}: {a} {b}"
            );
        }
        // Weightless while sewing, closed by the sewing time's end.
        let sew = (two_squares(4.0, right_wrong).garment(&preset("cotton-plain").unwrap(), 0.01))
            .unwrap()
            .garment
            .unwrap()
            .sew_seconds;
        let ticks = (sew * SimParams::faithful().rate_hz).ceil() as usize;
        let scene = Scene::default();
        let before = midpoints(&solver);
        for _ in 0..ticks {
            assert!(!solver.tick(&scene).restored);
        }
        let after = midpoints(&solver);
        let sag = (before.iter().zip(&after))
            .map(|(a, b)| (a.y - b.y).abs())
            .fold(0.0f32, f32::max);
        for _ in 0..6 {
            assert!(!solver.tick(&scene).restored);
        }
        let gap = solver.seam_gaps().into_iter().fold(0.0, f32::max);
        if right_wrong {
            // Twisted: the right square turns over to meet the left.
            assert!(gap < 5e-3, "twisted seam still {gap} m open");
        } else {
            assert!(gap < 1e-4, "seam still {gap} m open");
            assert!(sag < 1e-3, "fell {sag} m while sewn");
        }
    }
}

#[test]
fn stitches_tear_cut_mend_and_restore_as_links() {
    let scene = Scene::default();
    let mut solver = squares_solver(2.0, false);
    let seams = solver.connectivity().seam_count();
    // Half sewn, saved, and run on beside its restored copy: the same bits.
    for _ in 0..30 {
        solver.tick(&scene);
    }
    let state = solver.save();
    assert!(state.sewing_from_s == 0.0 && state.time_s > 0.4);
    let mut copy = squares_solver(2.0, false);
    copy.load(&state).unwrap();
    for _ in 0..60 {
        solver.tick(&scene);
        copy.tick(&scene);
    }
    assert_eq!(
        solver.save(),
        copy.save(),
        "restored mid-sewing, it ran apart"
    );
    // Torn by number, the panels part under gravity at the seam.
    let all: Vec<LinkId> = (0..seams).map(LinkId::seam).collect();
    assert_eq!(solver.tear_links(&all).unwrap().len(), seams);
    assert_eq!(
        solver.connectivity().broken().len(),
        all.len() + {
            let mut fresh = squares_solver(2.0, false);
            fresh.tear_links(&[]).unwrap();
            fresh.connectivity().broken().len()
        }
    );
    let pin = |solver: &mut CpuSolver| {
        // The left square held by its top row.
        let m = solver.spec().warp_count;
        for s in 0..m {
            let left = solver.spec().garment.as_ref().unwrap().panel_of(s).name == "left";
            if left && !solver.absent_points()[10 * m + s] {
                solver.pin(Pin::at(s, 10)).unwrap();
            }
        }
    };
    pin(&mut solver);
    for _ in 0..30 {
        solver.tick(&scene);
    }
    let open = solver.seam_gaps().into_iter().fold(0.0, f32::max);
    assert!(open > 0.03, "torn, the right square hung on: {open} m");
    // Mended, they hold again; a cut across the seam cuts its stitches.
    assert_eq!(solver.mend_links(&all).unwrap().len(), seams);
    let cut = Cut {
        points: vec![Vec3::new(0.05, 1.055, 0.0), Vec3::new(0.17, 1.055, 0.0)],
        direction: Some(Vec3::Z),
        max_work: None,
    };
    let mut fresh = squares_solver(2.0, false);
    // Sewn, not yet fallen (weightless until the tick after).
    for _ in 0..60 {
        fresh.tick(&scene);
    }
    let severed = fresh.cut(&cut).unwrap();
    let stitches: Vec<&LinkId> = severed.iter().filter(|l| l.dir == LinkDir::Seam).collect();
    assert!(
        !stitches.is_empty() && stitches.len() <= 2,
        "a cut across the seam cut {} stitches",
        stitches.len()
    );
    assert!(severed.iter().any(|l| l.dir != LinkDir::Seam));
}

#[test]
fn bad_garments_are_refused_naming_the_field() {
    let spec = two_squares(4.0, false)
        .garment(&preset("cotton-plain").unwrap(), 0.01)
        .unwrap();
    let refused = |edit: &dyn Fn(&mut Garment)| {
        let mut bad = spec.clone();
        edit(bad.garment.as_mut().unwrap());
        CpuSolver::new(bad, Model::Pair, SimParams::faithful())
            .expect_err("refused")
            .field
    };
    let m = spec.warp_count as u32;
    // Column 11 and 12 lie between the squares: no weave point there.
    assert_eq!(
        refused(&|g| g.seams[0].stitches[0] = [0, 11]),
        "garment.seams.left.edges[1]–right.edges[3].stitches[0]"
    );
    assert_eq!(
        refused(&|g| g.seams[0].stitches[0] = [0, m * 99]),
        "garment.seams.left.edges[1]–right.edges[3].stitches[0]"
    );
    assert_eq!(
        refused(&|g| g.panels[1].first_column = 5),
        "garment.panels.right.columns"
    );
    assert_eq!(
        refused(&|g| g.panels[0].outline[1][0] = f32::NAN),
        "garment.panels.left.outline"
    );
    assert_eq!(refused(&|g| g.sew_seconds = -1.0), "garment.sew_seconds");
    assert_eq!(
        refused(&|g| g.seam_stiffness_n_per_m = 0.0),
        "garment.seam_stiffness_n_per_m"
    );
    assert_eq!(
        refused(&|g| g.seam_strength_n = f32::NAN),
        "garment.seam_strength_n"
    );
    let mut both = spec.clone();
    both.outline = Some(vec![[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]);
    assert_eq!(both.validate().unwrap_err().field, "outline");
}

#[test]
fn a_seam_pulled_apart_tears_at_its_stitches() {
    let scene = Scene::default();
    // A basting seam: its stitches break at 2 N, far under the cloth.
    let mut spec = two_squares(2.0, false)
        .garment(&preset("cotton-plain").unwrap(), 0.01)
        .unwrap();
    spec.garment.as_mut().unwrap().seam_strength_n = 2.0;
    let mut solver = CpuSolver::new(spec, Model::Pair, SimParams::faithful()).unwrap();
    for _ in 0..60 {
        solver.tick(&scene);
    }
    let m = solver.spec().warp_count;
    let g = solver.spec().garment.clone().unwrap();
    let absent = solver.absent_points().to_vec();
    let mut pulled = Vec::new();
    for t in 0..solver.spec().weft_count {
        for s in 0..m {
            let edge = s == 0 || s + 1 == m;
            if edge && !absent[t * m + s] {
                let id = solver.pin(Pin::at(s, t)).unwrap();
                if g.panel_of(s).name == "right" {
                    pulled.push((
                        id,
                        solver.pins().iter().find(|p| p.0 == id).unwrap().1.target,
                    ));
                }
            }
        }
    }
    let mut torn = Vec::new();
    for k in 1..=60 {
        for (id, at) in &pulled {
            let at = at.unwrap() + Vec3::X * (0.002 * k as f32);
            solver.move_pin(*id, at).unwrap();
        }
        torn.extend(solver.tick(&scene).torn);
    }
    let stitches = torn.iter().filter(|l| l.dir == LinkDir::Seam).count();
    eprintln!(
        "pulled 12 cm apart: {stitches} stitches and {} links tore",
        torn.len() - stitches
    );
    assert_eq!(stitches, g.stitch_count(), "every stitch tears: {torn:?}");
}
