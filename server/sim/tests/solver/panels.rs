//! Panels cut to an outline (issue 22, `twill_sim::clip`): a 30 cm disc
//! from a pattern file, its weave points, links and border against what
//! this file computes itself; what is outside neither moves nor links nor
//! takes a pin; a panel placed as its pattern places it; bad outlines
//! refused by field.

use glam::{Vec2, Vec3};
use twill_sim::pattern::parse_pattern;
use twill_sim::*;

use super::midpoints;

const PATTERN: &str = include_str!("../data/patterns/disc.json");
const SPACING_M: f32 = 5e-3;
const RADIUS_M: f32 = 0.15;
/// How far inside its circle the flattened rim may lie
/// (`pattern::FLATTEN_TOLERANCE_M`), with rounding.
const FLAT_M: f32 = 6e-5;

fn disc() -> FabricSpec {
    let p = parse_pattern(PATTERN).unwrap();
    let panel = p.panel("disc").unwrap();
    panel
        .fabric(
            p.units_in_meter,
            &preset("cotton-plain").unwrap(),
            SPACING_M,
        )
        .unwrap()
}

/// The test's own rule, written apart from the crate's: a point exists
/// where it is inside the polygon (even–odd crossings) or nearer than half
/// a spacing to one of its edges.
fn present_by_hand(outline: &[[f32; 2]], p: Vec2, half: f32) -> bool {
    let v: Vec<Vec2> = outline.iter().map(|q| Vec2::from_array(*q)).collect();
    let mut inside = false;
    let mut nearest = f32::INFINITY;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[(i + 1) % v.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
        let ab = b - a;
        let u = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
        nearest = nearest.min((a + ab * u).distance(p));
    }
    inside || nearest < half
}

/// Weave point `(s,t)` of `spec` in its own plane.
fn at(spec: &FabricSpec, s: usize, t: usize) -> Vec2 {
    Vec2::new(
        s as f32 * spec.warp_spacing_m,
        t as f32 * spec.weft_spacing_m,
    )
}

#[test]
fn a_disc_panel_keeps_the_points_and_links_inside_its_circle() {
    let spec = disc();
    let (m, n) = (spec.warp_count, spec.weft_count);
    assert_eq!((m, n), (61, 61), "30 cm at 5 mm, both edges included");
    let solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::default()).unwrap();
    let conn = solver.connectivity();
    let outline = spec.outline.clone().unwrap();
    let present: Vec<bool> = (0..m * n)
        .map(|i| present_by_hand(&outline, at(&spec, i % m, i / m), 0.5 * SPACING_M))
        .collect();
    let here = |s: usize, t: usize| s < m && t < n && present[t * m + s];
    // The disc's centre in the lattice's plane: the outline's middle.
    let (lo, hi) = outline.iter().fold((Vec2::MAX, Vec2::MIN), |(lo, hi), q| {
        (lo.min(Vec2::from_array(*q)), hi.max(Vec2::from_array(*q)))
    });
    let centre = 0.5 * (lo + hi);
    // Links: exactly those between two present points.
    let (mut weft, mut warp, mut cells) = (0, 0, 0);
    for t in 0..n {
        for s in 0..m {
            let w = here(s, t) && here(s + 1, t);
            let c = here(s, t) && here(s, t + 1);
            assert_eq!(conn.weft(s, t), w, "weft link ({s},{t})");
            assert_eq!(conn.warp(s, t), c, "warp link ({s},{t})");
            weft += w as usize;
            warp += c as usize;
            if s + 1 < m && t + 1 < n {
                let cell = here(s, t) && here(s + 1, t) && here(s, t + 1) && here(s + 1, t + 1);
                assert_eq!(conn.cell_intact(s, t), cell, "cell ({s},{t})");
                cells += cell as usize;
            }
        }
    }
    // Points: between the counts for the circle and for the flattened rim
    // just inside it, as π(r + l/2)²/l² says to a rim's worth.
    let points = present.iter().filter(|p| **p).count();
    let count = |r: f32| {
        (0..m * n)
            .filter(|&i| at(&spec, i % m, i / m).distance(centre) < r + 0.5 * SPACING_M)
            .count()
    };
    assert!(
        (count(RADIUS_M - FLAT_M)..=count(RADIUS_M)).contains(&points),
        "{points} points, {}..={} by the circle",
        count(RADIUS_M - FLAT_M),
        count(RADIUS_M)
    );
    let area = std::f32::consts::PI * (RADIUS_M + 0.5 * SPACING_M).powi(2) / SPACING_M.powi(2);
    assert!((points as f32 - area).abs() < 2.0 * std::f32::consts::PI * RADIUS_M / SPACING_M);
    // The border follows the circle within half a spacing.
    let mut border = 0;
    for t in 0..n {
        for s in 0..m {
            let edge = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(ds, dt)| {
                let (s2, t2) = (s as isize + ds, t as isize + dt);
                s2 < 0 || t2 < 0 || !here(s2 as usize, t2 as usize)
            });
            if here(s, t) && edge {
                border += 1;
                let off = at(&spec, s, t).distance(centre) - RADIUS_M;
                assert!(
                    off.abs() <= 0.5 * SPACING_M + FLAT_M,
                    "border point ({s},{t}) is {:.2} mm off the circle",
                    off * 1e3
                );
            }
        }
    }
    println!(
        "disc r = {RADIUS_M} m at {SPACING_M} m: {points} points ({border} on the border), {weft} weft and {warp} warp links, {cells} cells of {m}×{n}"
    );
    assert!(border > 100);
}

#[test]
fn outside_the_outline_nothing_moves_links_or_takes_a_pin() {
    let spec = disc();
    let (m, n) = (spec.warp_count, spec.weft_count);
    let mut solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::default()).unwrap();
    let rest = solver.particles();
    let absent: Vec<(usize, usize)> = (0..n)
        .flat_map(|t| (0..m).map(move |s| (s, t)))
        .filter(|&(s, t)| {
            !present_by_hand(
                spec.outline.as_ref().unwrap(),
                at(&spec, s, t),
                0.5 * SPACING_M,
            )
        })
        .collect();
    assert!(absent.len() > 500, "{} absent", absent.len());
    // Clamped at its centre, with a sphere over a corner of its square
    // (where there is no fabric): a small drape.
    for t in 25..=35 {
        for s in 25..=35 {
            solver.pin(Pin::at(s, t)).unwrap();
        }
    }
    let corner = rest.point(0, 0);
    let scene = Scene {
        colliders: vec![Collider::new(Shape::Sphere {
            center: corner,
            radius: 0.03,
        })],
        ..Scene::default()
    };
    let torn_before = solver.connectivity().broken().len();
    for _ in 0..120 {
        assert!(!solver.tick(&scene).restored);
    }
    let now = solver.particles();
    for &(s, t) in &absent {
        let i = t * m + s;
        let bits = |p: &Particles| [p.weft[i], p.warp[i]].map(|v| v.to_array().map(f32::to_bits));
        assert_eq!(bits(&now), bits(&rest), "({s},{t}) moved");
    }
    let rim = midpoints(&solver)[30 * m].y;
    assert!(
        rim < rest.point(0, 30).y - 0.01,
        "the rim did not fall: {rim}"
    );
    assert_eq!(solver.connectivity().broken().len(), torn_before);
    // No pin, no mend, and a reset does not bring them back.
    let (s, t) = absent[0];
    let e = solver.pin(Pin::at(s, t)).unwrap_err();
    assert!(e.to_string().contains("outside the panel's outline"), "{e}");
    let e = solver.mend_links(&[LinkId::weft(s, t)]).unwrap_err();
    assert!(matches!(e, CommandError::Absent { .. }), "{e}");
    let pinned = solver.pin_edge(Edge::First).unwrap();
    assert!(
        !pinned.is_empty() && pinned.len() < m,
        "{} of {m} pinned",
        pinned.len()
    );
    let cut = solver.connectivity().clone();
    solver.reset();
    assert_eq!(solver.connectivity(), &cut);
}

#[test]
fn a_panel_lies_where_its_pattern_places_it() {
    let p = parse_pattern(PATTERN).unwrap();
    let panel = p.panel("tilted").unwrap();
    let spec = panel
        .fabric(p.units_in_meter, &preset("denim-twill").unwrap(), 4e-3)
        .unwrap();
    let solver = CpuSolver::new(spec.clone(), Model::Pair, SimParams::default()).unwrap();
    let mids = midpoints(&solver);
    let ring = panel.outline(p.units_in_meter).ring();
    let lo = ring.iter().fold([f64::INFINITY; 2], |lo, q| {
        [lo[0].min(q[0]), lo[1].min(q[1])]
    });
    let m = spec.warp_count;
    let mut worst = 0.0f32;
    for t in (0..spec.weft_count).step_by(3) {
        for s in (0..m).step_by(3) {
            let q = [lo[0] + s as f64 * 4e-3, lo[1] + t as f64 * 4e-3];
            let want = Vec3::from_array(panel.to_world(q, p.units_in_meter).map(|c| c as f32));
            worst = worst.max(mids[t * m + s].distance(want));
        }
    }
    assert!(
        worst < 1e-5,
        "a weave point {worst} m from where the pattern puts it"
    );
    // The warp (t) runs along the panel's y axis, its grain line.
    let a = Vec3::from_array(
        panel
            .to_world([0.0, 0.0], p.units_in_meter)
            .map(|c| c as f32),
    );
    let b = Vec3::from_array(
        panel
            .to_world([0.0, 1.0], p.units_in_meter)
            .map(|c| c as f32),
    );
    let warp = (mids[m] - mids[0]).normalize();
    assert!(warp.dot((b - a).normalize()) > 1.0 - 1e-5, "{warp}");
}

#[test]
fn bad_outlines_are_refused_naming_the_field() {
    let square = FabricSpec::panel(&preset("cotton-plain").unwrap(), 20, 20, 5e-3);
    let bad = [
        vec![[0.0, 0.0], [0.05, 0.0]],
        vec![[0.0, 0.0], [0.09, 0.09], [0.09, 0.0], [0.0, 0.09]],
        vec![[0.0, 0.0], [f32::NAN, 0.0], [0.09, 0.09]],
        vec![[5.0, 5.0], [5.1, 5.0], [5.1, 5.1]],
    ];
    for outline in bad {
        let e = square
            .clone()
            .with_outline(outline.clone())
            .validate()
            .unwrap_err();
        assert_eq!(e.field, "outline", "{outline:?}: {e:?}");
    }
    square
        .with_outline(vec![[0.0, 0.0], [0.09, 0.0], [0.09, 0.09]])
        .validate()
        .unwrap();
}
