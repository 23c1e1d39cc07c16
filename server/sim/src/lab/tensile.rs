//! Strip tensile (ISO 13934-1 geometry, read as KES-F EMT): a 5 cm × 20 cm
//! strip in zero gravity, one end held, the other drawn at a constant 2 %/s
//! of the length. The strain is the middle half's (a gauge away from the
//! clamps); the force per width is what the links crossing the middle
//! section carry along the strip, from the solver's own spring constants and
//! rest lengths. EMT is the strain at 500 gf/cm (4.9 N/cm); its target is
//! the preset's `load / tensile stiffness`.
//!
//! What a strain limiter or another constraint carries is not a spring's
//! force and is not counted: a solver that holds a strip by projection
//! reads as one that never reaches the load, and the note says so.

use glam::Vec3;

use super::{Case, LabResult, MakeSolver, Strip, lab_params};
use crate::error::{SpecError, SpecResult};
use crate::params::SimParams;
use crate::solver::coefficients::Coefficients;
use crate::solver::cpu::groups;
use crate::solver::lattice::GroupKind;
use crate::solver::{Model, Particles, Pin};
use crate::spec::FabricSpec;

/// 500 gf/cm, the load KES-F reports EMT at, N per metre of width.
pub const EMT_LOAD_N_PER_M: f32 = 490.3;

const LENGTH_M: f32 = 0.20;
const WIDTH_M: f32 = 0.05;
/// Draw rate, strain per second.
const RATE_PER_S: f32 = 0.02;
/// The draw stops here at the latest (strain of the clamp distance).
const MAX_STRAIN: f32 = 0.25;

/// A strip drawn at a constant rate: its force–strain curve (strain of the
/// gauge, tension per width through the middle section, N/m) and where it
/// first tore.
pub(crate) struct Draw {
    pub params: SimParams,
    pub curve: Vec<[f32; 2]>,
    /// The curve's index of the tick in which links first tore.
    pub tore_at: Option<usize>,
    pub shape: Vec<[f32; 2]>,
    pub backend: &'static str,
}

/// Draws `case`'s 5 cm × 20 cm strip at `rate_per_s` (strain per second of
/// the clamp distance) to `stop_strain`, or to its first tear.
pub(crate) fn draw(
    case: &Case,
    make: &MakeSolver,
    rate_per_s: f32,
    stop_strain: f32,
) -> SpecResult<Draw> {
    let strip = Strip::new(case, LENGTH_M, WIDTH_M, Vec3::ZERO);
    let params = lab_params(case, Vec3::ZERO);
    let mut solver = make(strip.spec.clone(), case.model, params)?;
    let rest = solver.particles();
    // Midway between the middle two rows.
    let c = (strip.along - 1) / 2;
    let x_mid = 0.5 * (strip.row_mean(&rest, c).x + strip.row_mean(&rest, c + 1).x);
    let section = Section::across(&strip.spec, case.model, &params, &rest, x_mid, &|_, _| true);
    let pin_err = |e: crate::error::CommandError| SpecError::field("lab.pin", e.to_string());
    let mut drawn = Vec::new();
    for j in 0..strip.across {
        let (s, t) = strip.point(0, j);
        solver.pin(Pin::at(s, t)).map_err(pin_err)?;
        let (s, t) = strip.point(strip.along - 1, j);
        let id = solver.pin(Pin::at(s, t)).map_err(pin_err)?;
        drawn.push((id, rest.point(s, t)));
    }
    let (g0, g1) = (strip.along / 4, 3 * strip.along / 4);
    let gauge = strip.row_mean(&rest, g1).x - strip.row_mean(&rest, g0).x;
    let dt = params.tick_s();
    let ticks = (stop_strain / rate_per_s / dt).ceil() as usize;
    let mut curve = Vec::with_capacity(ticks);
    let mut tore_at = None;
    let scene = crate::scene::Scene::default();
    for tick in 1..=ticks {
        let pull = Vec3::X * (rate_per_s * strip.length_m() * tick as f32 * dt);
        for &(id, at) in &drawn {
            solver
                .move_pin(id, at + pull)
                .map_err(|e| SpecError::field("lab.move_pin", e.to_string()))?;
        }
        let report = solver.tick(&scene);
        let p = solver.particles();
        let strain = (strip.row_mean(&p, g1).x - strip.row_mean(&p, g0).x) / gauge - 1.0;
        curve.push([strain, section.force(&rest, &p) / strip.width_m()]);
        if !report.torn.is_empty() {
            tore_at = Some(curve.len() - 1);
            break;
        }
    }
    Ok(Draw {
        shape: strip.centre_line(&solver.particles()),
        params,
        curve,
        tore_at,
        backend: solver.backend(),
    })
}

/// Strain at 500 gf/cm, percent.
pub fn tensile(case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    let dir = case.direction.of(case.preset);
    let target = case.preset.material.strain_at_load(dir, EMT_LOAD_N_PER_M);
    // Far enough past the target to see the curve bend, never past 25 %.
    let d = draw(
        case,
        make,
        RATE_PER_S,
        (2.0 * target + 0.02).min(MAX_STRAIN),
    )?;
    let (curve, params) = (&d.curve, d.params);
    let mut note = match d.tore_at {
        Some(i) => format!("links tore at {:.2} % strain; ", 100.0 * curve[i][0]),
        None => String::new(),
    };
    let measured = crossing(curve, EMT_LOAD_N_PER_M);
    if measured.is_none() {
        let (peak, at) = curve.iter().fold((0.0f32, 0.0f32), |(f, e), c| {
            if c[1] > f { (c[1], c[0]) } else { (f, e) }
        });
        note += &format!(
            "500 gf/cm not reached: the springs carry at most {:.2e} N/cm (at {:.2} % strain); \
             the strain limit is {:.1} %",
            peak / 100.0,
            100.0 * at,
            100.0 * params.strain_limit
        );
    }
    Ok(LabResult {
        test: "tensile",
        preset: case.preset.name.to_owned(),
        direction: case.direction.name(),
        spacing_mm: case.spacing_mm(),
        measured: measured.map(|e| 100.0 * e),
        target: Some(100.0 * target),
        unit: "%",
        model: case.model.name(),
        backend: d.backend,
        method: d.params.method.name(),
        note: note.trim_end_matches("; ").to_owned(),
        curve_axes: ["strain", "force per width (N/m)"],
        curve: d.curve,
        shape: d.shape,
    })
}

/// The strain where the curve first reaches `load`, interpolated.
fn crossing(curve: &[[f32; 2]], load: f32) -> Option<f32> {
    let mut prev = [0.0f32, 0.0];
    for &c in curve {
        if c[1] >= load {
            let f = (load - prev[1]) / (c[1] - prev[1]);
            return Some(prev[0] + f * (c[0] - prev[0]));
        }
        prev = c;
    }
    None
}

/// The links that cross a section of a fabric across world x, with their
/// spring constants in tension and in compression.
pub(crate) struct Section {
    links: Vec<SectionLink>,
    /// The pull direction, world.
    axis: Vec3,
}

struct SectionLink {
    /// Ends as (species, s, t).
    a: (usize, usize, usize),
    b: (usize, usize, usize),
    /// +1 where `a` lies before the section, −1 after.
    sign: f32,
    k: f32,
    k_compressed: f32,
}

impl Section {
    /// The spring links (stretch, bend, shear) whose rest ends lie on either
    /// side of the plane `x = x_m`, both ends among the points `keep` holds.
    pub fn across(
        spec: &FabricSpec,
        model: Model,
        params: &SimParams,
        rest: &Particles,
        x_m: f32,
        keep: &dyn Fn(usize, usize) -> bool,
    ) -> Section {
        let coeff = Coefficients::new(spec, params);
        let (m, n) = (spec.warp_count as isize, spec.weft_count as isize);
        let mut links = Vec::new();
        for g in groups(model, &coeff) {
            // The faithful solver bends by hinges, which carry no tension
            // along a flat strip.
            if g.kind == GroupKind::Interlace || (g.solved && matches!(g.kind, GroupKind::Bend(_)))
            {
                continue;
            }
            for t in 0..n {
                for s in 0..m {
                    let (s2, t2) = (s + g.ds, t + g.dt as isize);
                    if !(0..m).contains(&s2) || !(0..n).contains(&t2) {
                        continue;
                    }
                    let (a, b) = ((s as usize, t as usize), (s2 as usize, t2 as usize));
                    if !keep(a.0, a.1) || !keep(b.0, b.1) {
                        continue;
                    }
                    let (xa, xb) = (rest.point(a.0, a.1).x, rest.point(b.0, b.1).x);
                    if (xa < x_m) == (xb < x_m) {
                        continue;
                    }
                    links.push(SectionLink {
                        a: (g.from, a.0, a.1),
                        b: (g.to, b.0, b.1),
                        sign: if xa < xb { 1.0 } else { -1.0 },
                        k: g.coeff.k,
                        k_compressed: g.coeff.k * g.coeff.compression_ratio,
                    });
                }
            }
        }
        Section {
            links,
            axis: Vec3::X,
        }
    }

    /// Tension through the section along the pull, N: each link's spring
    /// force (stiffness times extension from its rest length) projected on
    /// the strip's axis.
    pub fn force(&self, rest: &Particles, now: &Particles) -> f32 {
        let at = |p: &Particles, (sp, s, t): (usize, usize, usize)| {
            let i = t * p.m + s;
            if sp == 0 { p.weft[i] } else { p.warp[i] }
        };
        self.links
            .iter()
            .map(|l| {
                let l0 = (at(rest, l.b) - at(rest, l.a)).length();
                let d = at(now, l.b) - at(now, l.a);
                let len = d.length();
                let e = len - l0;
                let k = if e < 0.0 { l.k_compressed } else { l.k };
                l.sign * k * e * d.dot(self.axis) / len.max(1e-12)
            })
            .sum()
    }
}
