//! Strip tear onset: the tensile strip drawn at three rates spanning 20×
//! (1, 4.5 and 20 %/s) until links first break; the force per width
//! through the middle section at that tick, for each rate. A solver that
//! tears by strength breaks at the same force whatever the rate; one that
//! tears when a projection fails to converge does not. The presets carry no
//! breaking force yet, so there is no target; the note gives the spread.

use super::tensile::draw;
use super::{Case, LabResult, MakeSolver};
use crate::error::SpecResult;

/// The draw rates, strain per second.
pub const TEAR_RATES_PER_S: [f32; 3] = [0.01, 0.045, 0.2];

/// The strain a draw gives up at: every woven fabric has broken by then.
const GIVE_UP_STRAIN: f32 = 0.6;

/// Mean force per width at first break, N/cm, over the three rates.
pub fn tear(case: &Case, make: &MakeSolver) -> SpecResult<LabResult> {
    let mut curve = Vec::new();
    let mut strains = Vec::new();
    let mut last = None;
    for rate in TEAR_RATES_PER_S {
        let d = draw(case, make, rate, GIVE_UP_STRAIN)?;
        if let Some(i) = d.tore_at {
            curve.push([rate, d.curve[i][1] / 100.0]);
            strains.push(100.0 * d.curve[i][0]);
        }
        last = Some(d);
    }
    let d = last.expect("three rates");
    let (measured, note) = if curve.len() < TEAR_RATES_PER_S.len() {
        (
            None,
            format!(
                "no break by {:.0} % strain at {} of the 3 rates",
                100.0 * GIVE_UP_STRAIN,
                TEAR_RATES_PER_S.len() - curve.len()
            ),
        )
    } else {
        let forces: Vec<f32> = curve.iter().map(|c| c[1]).collect();
        let mean = forces.iter().sum::<f32>() / forces.len() as f32;
        let (lo, hi) = forces
            .iter()
            .fold((f32::INFINITY, 0.0f32), |(a, b), &f| (a.min(f), b.max(f)));
        let spread = if mean > 0.0 {
            (hi - lo) / mean
        } else {
            f32::INFINITY
        };
        (
            Some(mean),
            format!(
                "onset at 1/4.5/20 %/s: {:.2e} / {:.2e} / {:.2e} N/cm (spread {:.0} % of the \
                 mean), strain {:.2} / {:.2} / {:.2} %",
                forces[0],
                forces[1],
                forces[2],
                100.0 * spread,
                strains[0],
                strains[1],
                strains[2]
            ),
        )
    };
    Ok(LabResult {
        test: "tear",
        preset: case.preset.name.to_owned(),
        direction: case.direction.name(),
        spacing_mm: case.spacing_mm(),
        measured,
        target: None,
        unit: "N/cm",
        model: case.model.name(),
        backend: d.backend,
        method: d.params.method.name(),
        note,
        curve_axes: ["draw rate (1/s)", "force per width at first break (N/cm)"],
        curve,
        shape: d.shape,
    })
}
