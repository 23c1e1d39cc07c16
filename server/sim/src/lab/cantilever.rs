//! Cantilever bending (ASTM D1388, option A; the Shirley stiffness tester):
//! a 2.5 cm × 20 cm strip lies on a horizontal platform under a ruler and is
//! slid over its edge until the line from the edge to the tip makes 41.5°
//! with the platform; the bending length is half the overhang then,
//! `c = l/2`, and the target is the preset's own `c = (B/W)^(1/3)`.
//!
//! Sliding is done as overhangs tried one by one, each settled from flat: a
//! strip pushed slowly settles to the same shape at the same overhang, and
//! the search converges to the angle without the lag of a moving tip. The
//! ruler is a row of pins over the strip from 1 cm behind the edge; in front
//! of it the strip rests on a box collider with low friction, free to lift.

use glam::{Quat, Vec3};

use super::{Case, LabResult, MakeSolver, Strip, lab_params};
use crate::error::SpecResult;
use crate::scene::{Collider, Scene, Shape};
use crate::solver::Pin;

/// The tip chord angle at which the overhang is twice the bending length.
pub const CANTILEVER_ANGLE_DEG: f32 = 41.5;

const LENGTH_M: f32 = 0.20;
const WIDTH_M: f32 = 0.025;
/// The ruler's front edge, behind the platform's edge, m.
const RULER_BACK_M: f32 = 0.01;
/// Settling time per overhang, s.
const SETTLE_S: f32 = 2.0;
/// Longest overhang tried, m: three quarters of the strip.
const MAX_OVERHANG_M: f32 = 0.75 * LENGTH_M;
/// Halvings of the overhang's bracket: at most 7.5 cm / 2⁷ ≈ 0.6 mm.
const HALVINGS: usize = 7;

/// The platform: its top face at y = 0, its edge at x = 0.
fn platform() -> Collider {
    Collider {
        shape: Shape::Box {
            center: Vec3::new(-0.25, -0.025, 0.0),
            half_extents: Vec3::new(0.25, 0.025, 0.25),
            rotation: Quat::IDENTITY,
        },
        thickness_m: 0.5e-3,
        friction: 0.1,
    }
}

/// The tip chord angle, degrees, of `case`'s strip settled at `overhang_m`.
pub fn cantilever_tip_angle(case: &Case, make: &MakeSolver, overhang_m: f32) -> SpecResult<f32> {
    Ok(settle(case, make, overhang_m)?.0)
}

/// One overhang settled: the tip chord angle, degrees, the centre line and
/// the backend's name.
fn settle(
    case: &Case,
    make: &MakeSolver,
    overhang_m: f32,
) -> SpecResult<(f32, Vec<[f32; 2]>, &'static str)> {
    let collider = platform();
    let rest_y = collider.thickness_m + case.preset.yarn_diameter_m;
    let probe = Strip::new(case, LENGTH_M, WIDTH_M, Vec3::ZERO);
    let start = Vec3::new(overhang_m - probe.length_m(), rest_y, 0.0);
    let strip = Strip::new(case, LENGTH_M, WIDTH_M, start);
    let params = lab_params(case, Vec3::new(0.0, -9.81, 0.0));
    let mut solver = make(strip.spec.clone(), case.model, params)?;
    for i in 0..strip.along {
        if start.x + i as f32 * strip.spacing_m > -RULER_BACK_M {
            break;
        }
        for j in 0..strip.across {
            let (s, t) = strip.point(i, j);
            solver
                .pin(Pin::at(s, t))
                .map_err(|e| crate::error::SpecError::field("lab.pin", e.to_string()))?;
        }
    }
    let scene = Scene {
        colliders: vec![collider],
        ..Scene::default()
    };
    let ticks = (SETTLE_S * params.rate_hz) as usize;
    for _ in 0..ticks {
        solver.tick(&scene);
    }
    let p = solver.particles();
    let tip = strip.row_mean(&p, strip.along - 1);
    let angle = (rest_y - tip.y).atan2(tip.x).to_degrees();
    Ok((angle, strip.centre_line(&p), solver.backend()))
}

/// Bending length of `case`, cm: the overhang doubled from two weave
/// points until the tip chord passes 41.5°, then halved into that bracket.
/// (Below two weave points the angle is the edge's rounding, not bending.)
pub fn cantilever(case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    let dir = case.direction.of(case.preset);
    let target_m = case.preset.material.bending_length_m(dir);
    let mut curve = Vec::new();
    let mut note = String::new();
    let first = 2.0 * case.spacing_m;
    let (mut lo, mut hi) = (0.0f32, first);
    let (mut angle, mut shape, backend) = settle(case, make, hi)?;
    curve.push([hi, angle]);
    while angle < CANTILEVER_ANGLE_DEG && hi < MAX_OVERHANG_M {
        lo = hi;
        hi = (2.0 * hi).min(MAX_OVERHANG_M);
        (angle, shape, _) = settle(case, make, hi)?;
        curve.push([hi, angle]);
    }
    let measured = if angle < CANTILEVER_ANGLE_DEG {
        note = format!(
            "the tip chord reached only {angle:.1}° at {:.0} cm overhang",
            hi * 100.0
        );
        None
    } else if lo == 0.0 {
        note = format!(
            "c < {:.2} cm: past 41.5° ({angle:.0}°) already at two weave points' overhang, \
             less than this spacing resolves",
            50.0 * first
        );
        None
    } else {
        for _ in 0..HALVINGS {
            let mid = 0.5 * (lo + hi);
            let (angle, line, _) = settle(case, make, mid)?;
            curve.push([mid, angle]);
            if angle < CANTILEVER_ANGLE_DEG {
                lo = mid;
            } else {
                hi = mid;
                shape = line;
            }
        }
        Some(0.5 * 0.5 * (lo + hi) * 100.0)
    };
    curve.sort_by(|a, b| a[0].total_cmp(&b[0]));
    Ok(LabResult {
        test: "cantilever",
        preset: case.preset.name.to_owned(),
        direction: case.direction.name(),
        spacing_mm: case.spacing_mm(),
        measured,
        target: Some(target_m * 100.0),
        unit: "cm",
        model: case.model.name(),
        backend,
        method: case.method.name(),
        note,
        curve_axes: ["overhang (m)", "tip chord angle (°)"],
        curve,
        shape,
    })
}
