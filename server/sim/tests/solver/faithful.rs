//! The faithful solver (`Method::Faithful`) against the presets' own
//! measured properties, through the fabric lab: the figures the capped
//! solver misses by orders of magnitude (docs/lab.md), held here within
//! bounds a little wider than measured.

use twill_sim::lab::{self, Case, Direction, LabTest};

use super::*;

fn cpu(spec: FabricSpec, model: Model, params: SimParams) -> SpecResult<Box<dyn Solver>> {
    Ok(Box::new(CpuSolver::new(spec, model, params)?))
}

fn case(preset: &Preset, direction: Direction, spacing_m: f32) -> Case<'_> {
    Case {
        preset,
        direction,
        spacing_m,
        model: Model::Pair,
        method: Method::Faithful,
    }
}

fn ratio(test: LabTest, c: &Case) -> f32 {
    let r = lab::run(test, c, &cpu).unwrap();
    assert_eq!(r.method, "faithful");
    r.ratio().unwrap_or_else(|| {
        panic!(
            "{} {} {}: no figure ({})",
            r.test, r.preset, r.direction, r.note
        )
    })
}

/// Strain at 500 gf/cm within 8 % of each preset's EMT in both yarn
/// directions (0.99–1.057 measured at 10 mm; the capped solver's springs
/// carry 3e-5–3.5e-3 N/cm there and never reach the load).
#[test]
fn the_strip_tensile_test_reads_each_presets_emt() {
    for name in ["cotton-plain", "denim-twill", "silk-satin", "canvas-basket"] {
        let p = preset(name).unwrap();
        for dir in Direction::BOTH {
            let x = ratio(LabTest::Tensile, &case(&p, dir, 10e-3));
            assert!((0.92..=1.08).contains(&x), "{name} {}: {x}", dir.name());
        }
    }
}

/// Bending lengths in the order of the presets' own `(B/W)^(1/3)` and
/// within 35 % of it at 5 mm (0.76–0.85 measured; 0.87 at 2.5 mm for
/// denim: the shortfall shrinks with refinement). The capped solver's strips fold
/// past 41.5° at two weave points of overhang at every spacing.
#[test]
fn cantilever_lengths_follow_the_presets_bending_lengths() {
    let names = ["cotton-plain", "denim-twill", "canvas-basket"];
    let mut measured = Vec::new();
    for name in names {
        let p = preset(name).unwrap();
        let r = lab::run(LabTest::Cantilever, &case(&p, Direction::Warp, 5e-3), &cpu).unwrap();
        let x = r.ratio().unwrap_or_else(|| panic!("{name}: {}", r.note));
        assert!((0.65..=1.1).contains(&x), "{name}: {x}");
        measured.push((r.measured.unwrap(), r.target.unwrap()));
    }
    for pair in measured.windows(2) {
        assert!(pair[0].1 < pair[1].1, "targets ordered: {measured:?}");
        assert!(
            pair[0].0 < pair[1].0,
            "lengths ordered as targets: {measured:?}"
        );
    }
}

/// Cusick drape coefficients in the order the textiles drape (silk satin <
/// cotton shirting < denim < canvas), spread at least 0.25 across them
/// (0.287 / 0.458 / 0.632 / 0.804 measured at 10 mm; the capped solver
/// reads 0.11–0.14 there, a spread of 0.03, and out of order at 5 mm).
#[test]
fn cusick_drape_orders_the_presets_as_the_textiles() {
    let dc: Vec<f32> = ["silk-satin", "cotton-plain", "denim-twill", "canvas-basket"]
        .iter()
        .map(|name| {
            let p = preset(name).unwrap();
            let r = lab::run(LabTest::Drape, &case(&p, Direction::Weft, 10e-3), &cpu).unwrap();
            r.measured.unwrap_or_else(|| panic!("{name}: {}", r.note))
        })
        .collect();
    assert!(dc.windows(2).all(|w| w[0] < w[1]), "{dc:?}");
    assert!(dc[3] - dc[0] >= 0.25, "{dc:?}");
}

/// The seed's claim on the faithful solver too: hung by two and by three
/// pins for 4 s, the pair model's midpoints and the single model's
/// particles (each weave point weighing the same) end where each other
/// are, as fractions of the fabric's size. Measured: two pins 1.09 % mean,
/// 4.72 % at most (the free fold; the capped solver 0.19 / 0.61 %), three
/// 0.29 / 0.77 % (capped 0.51 / 5.73 %). With the interlace still a capped
/// spring two pins read 4.96 / 19.5 %: the warp columns slid down the weft.
#[test]
fn pair_and_single_models_drape_alike_on_the_faithful_solver() {
    for (pins, mean_bound, max_bound) in [
        (vec![(0, 0), (47, 0)], 0.015, 0.06),
        (vec![(0, 0), (47, 0), (24, 0)], 0.005, 0.015),
    ] {
        let (mean, max) = pair_single_gap(SimParams::faithful(), &pins);
        eprintln!("{} pins: mean {mean:.4}, max {max:.4}", pins.len());
        assert!(
            mean < mean_bound && max < max_bound,
            "{} pins: mean {mean}, max {max}",
            pins.len()
        );
    }
}
