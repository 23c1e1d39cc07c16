//! Bias extension (Harrison et al. 2004; Cao et al. 2008): a 5 cm × 10 cm
//! sample with its yarns at ±45° to the pull, clamped 1 cm deep at both
//! ends in zero gravity, the far clamp drawn at 2 %/s of the free length.
//! The central zone shears at `γ = π/2 − 2·acos((D + d)/(√2·D))` under pure
//! trellising (`D = H − W`, `d` the draw); the measured angle is the one
//! between the yarns at the centre. The shear force per length is
//! `F_sh = F·(H/W − 1)·(cos γ/2 − sin γ/2)/(2H − 3W)` (the energy method's
//! first term; the second, of the half-sheared zones, is small below 20°),
//! with `F` the clamp force from the work it does on the springs, `dE/dd`
//! (a force a constraint carries without storing energy, like a yarn held
//! inextensible, does no work and counts for nothing, as it should). The
//! measured rigidity is `F_sh/γ` fitted below 20°, against the preset's G.
//!
//! The sample is a square lattice turned 45° in its plane, cut to the
//! rectangle with the cut tool (what lies outside floats free).

use glam::{Quat, Vec3};

use super::{Case, LabResult, MakeSolver, lab_params};
use crate::cut::Cut;
use crate::error::{SpecError, SpecResult};
use crate::scene::Scene;
use crate::solver::{Particles, Pin, Solver};
use crate::spec::{FabricSpec, Placement};

const WIDTH_M: f32 = 0.05;
/// Free length between the clamps, `H`.
const LENGTH_M: f32 = 0.10;
const CLAMP_M: f32 = 0.01;
const RATE_PER_S: f32 = 0.02;
/// The draw stops where pure shear would reach this, degrees.
const MAX_SHEAR_DEG: f32 = 30.0;
/// Shear angles the rigidity is fitted over, degrees.
const FIT_DEG: std::ops::Range<f32> = 1.0..20.0;

/// The sample, cut and clamped, ready to draw.
struct Sample {
    solver: Box<dyn Solver>,
    params: crate::params::SimParams,
    rest: Particles,
    /// The weave points inside the rectangle.
    points: Vec<(usize, usize)>,
    /// The far clamp's pins and where each started.
    drawn: Vec<(crate::solver::PinId, Vec3)>,
    /// The centre's yarn crossings: points within 1 cm of it with all four
    /// neighbours in the sample.
    near: Vec<(usize, usize)>,
}

fn command(e: crate::error::CommandError) -> SpecError {
    SpecError::field("lab.bias", e.to_string())
}

/// A square lattice turned 45° under the 5 cm × 12 cm rectangle (with
/// its clamps), cut to it, clamped.
fn sample(case: &Case, make: &MakeSolver) -> SpecResult<Sample> {
    let l = case.spacing_m;
    let total = LENGTH_M + 2.0 * CLAMP_M;
    let side = (total + WIDTH_M) / std::f32::consts::SQRT_2 + 2.0 * l;
    let count = (side / l).ceil() as usize + 1;
    let centre = Vec3::new(0.5 * total, 0.0, 0.0);
    let rotation =
        Quat::from_rotation_y(std::f32::consts::FRAC_PI_4) * Placement::flat(Vec3::ZERO).rotation;
    let half = 0.5 * (count - 1) as f32 * l;
    let spec = FabricSpec::panel(case.preset, count, count, l).with_placement(Placement {
        translation: centre - rotation * Vec3::new(half, half, 0.0),
        rotation,
    });
    let params = lab_params(case, Vec3::ZERO);
    let mut solver = make(spec, case.model, params)?;
    let rest = solver.particles();
    let inside = |s: usize, t: usize| {
        let p = rest.point(s, t);
        (0.0..=total).contains(&p.x) && p.z.abs() <= 0.5 * WIDTH_M
    };
    let (w, x1) = (0.5 * WIDTH_M, total);
    let outline = [(0.0, -w), (x1, -w), (x1, w), (0.0, w), (0.0, -w)];
    solver
        .cut(&Cut {
            points: outline.iter().map(|&(x, z)| Vec3::new(x, 0.0, z)).collect(),
            direction: Some(Vec3::Y),
            max_work: None,
        })
        .map_err(command)?;
    let points: Vec<(usize, usize)> = (0..count)
        .flat_map(|t| (0..count).map(move |s| (s, t)))
        .filter(|&(s, t)| inside(s, t))
        .collect();
    let mut drawn = Vec::new();
    for &(s, t) in &points {
        let x = rest.point(s, t).x;
        if x <= CLAMP_M {
            solver.pin(Pin::at(s, t)).map_err(command)?;
        } else if x >= total - CLAMP_M {
            drawn.push((
                solver.pin(Pin::at(s, t)).map_err(command)?,
                rest.point(s, t),
            ));
        }
    }
    let near: Vec<(usize, usize)> = points
        .iter()
        .copied()
        .filter(|&(s, t)| {
            rest.point(s, t).distance(centre) < 0.01
                && s > 0
                && t > 0
                && inside(s - 1, t)
                && inside(s + 1, t)
                && inside(s, t - 1)
                && inside(s, t + 1)
        })
        .collect();
    Ok(Sample {
        solver,
        params,
        rest,
        points,
        drawn,
        near,
    })
}

/// In-plane shear rigidity from bias extension, N/m per radian.
pub fn bias(case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    let l = case.spacing_m;
    let Sample {
        mut solver,
        params,
        rest,
        points,
        drawn,
        near,
    } = sample(case, make)?;
    let d_zone = LENGTH_M - WIDTH_M;
    let kinematic = |d: f32| {
        std::f32::consts::FRAC_PI_2
            - 2.0
                * ((d_zone + d) / (std::f32::consts::SQRT_2 * d_zone))
                    .min(1.0)
                    .acos()
    };
    let dt = params.tick_s();
    let scene = Scene::default();
    // Per tick: the draw, the central shear and the elastic energy.
    let mut samples: Vec<(f32, f32, f64)> = Vec::new();
    let mut note = String::new();
    for tick in 1.. {
        let d = RATE_PER_S * LENGTH_M * tick as f32 * dt;
        if kinematic(d).to_degrees() > MAX_SHEAR_DEG {
            break;
        }
        for &(id, at) in &drawn {
            solver.move_pin(id, at + Vec3::X * d).map_err(command)?;
        }
        let report = solver.tick(&scene);
        let gamma = shear_at(&solver.particles(), &near);
        samples.push((d, gamma, solver.energy().elastic));
        if !report.torn.is_empty() {
            note = format!("links tore at {:.1}° shear; ", gamma.to_degrees());
            break;
        }
    }
    // The clamp force from the work it does, F = dE/dd, over ±5 ticks.
    let w = 5;
    let curve: Vec<[f32; 2]> = (w..samples.len().saturating_sub(w))
        .map(|i| {
            let (a, b) = (samples[i - w], samples[i + w]);
            let f = ((b.2 - a.2) / (b.0 - a.0) as f64) as f32;
            let gamma = samples[i].1;
            let f_sh = f * (LENGTH_M / WIDTH_M - 1.0) * ((0.5 * gamma).cos() - (0.5 * gamma).sin())
                / (2.0 * LENGTH_M - 3.0 * WIDTH_M);
            [gamma.to_degrees(), f_sh]
        })
        .collect();
    let last = samples.last().map_or((0.0, 0.0), |s| {
        (s.1.to_degrees(), kinematic(s.0).to_degrees())
    });
    let fit: Vec<[f32; 2]> = curve
        .iter()
        .copied()
        .filter(|c| FIT_DEG.contains(&c[0]))
        .collect();
    let g = (fit.len() >= 3).then(|| {
        let (fg, gg) = fit.iter().fold((0.0f32, 0.0f32), |(a, b), c| {
            let gamma = c[0].to_radians();
            (a + c[1] * gamma, b + gamma * gamma)
        });
        fg / gg
    });
    note += &format!(
        "central shear {:.1}° against {:.1}° of pure shear at the end",
        last.0, last.1
    );
    let m = &case.preset.material;
    let p = solver.particles();
    Ok(LabResult {
        test: "bias",
        preset: case.preset.name.to_owned(),
        direction: "none",
        spacing_mm: case.spacing_mm(),
        measured: g,
        target: Some(0.5 * (m.weft.shear_rigidity_n_per_m + m.warp.shear_rigidity_n_per_m)),
        unit: "N/m",
        model: case.model.name(),
        backend: solver.backend(),
        method: solver.params().method.name(),
        note,
        curve_axes: ["central shear angle (°)", "shear force per length (N/m)"],
        curve,
        shape: points
            .iter()
            .filter(|&&(s, t)| rest.point(s, t).z.abs() < 0.5 * l)
            .map(|&(s, t)| {
                let q = p.point(s, t);
                [q.x, q.z]
            })
            .collect(),
    })
}

/// The mean shear angle at `near`, radians: how far the angle between the
/// weft and warp yarns through each point has turned from a right angle.
fn shear_at(p: &Particles, near: &[(usize, usize)]) -> f32 {
    let sum: f32 = near
        .iter()
        .map(|&(s, t)| {
            let weft = p.point(s + 1, t) - p.point(s - 1, t);
            let warp = p.point(s, t + 1) - p.point(s, t - 1);
            (std::f32::consts::FRAC_PI_2 - weft.angle_between(warp)).abs()
        })
        .sum();
    sum / near.len().max(1) as f32
}
